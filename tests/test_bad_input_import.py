"""Odd CSVs for ``benchctl import`` and records ``benchctl identify`` cannot fit.

An import either re-bases time (epoch seconds, milli-, micro-, nanoseconds: a
log time in ns of an epoch-millisecond stamp would overflow 64 bits, and a run
folder is never left at ``running``) or is refused with exit 2 at the line,
leaving no run folder. ``identify`` refuses a constant, too short, non-finite,
huge or gapped record with exit 2, naming what is wrong (a constant signal has
nothing to fit, 1e308 overflows the regression, and a gap is not resampled into
gigabytes of samples).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from analysis.runs import load_run
from benchctl.cli import app
from benchctl.commands.data import CsvProblem, read_csv, time_base

runner = CliRunner()
N = 300
T = np.arange(N) * 1e-3
U = np.sign(np.sin(2 * np.pi * 7 * T)) + 0.3 * np.sin(2 * np.pi * 31 * T)
Y = np.cumsum(U) * 1e-3


def write_csv(path: Path, header, columns) -> Path:
    rows = [",".join(header)] + [",".join(repr(float(v)) for v in row) for row in zip(*columns)]
    path.write_text("\n".join(rows) + "\n")
    return path


def do_import(tmp_path, csv_path, *extra):
    out = tmp_path / "runs"
    res = runner.invoke(app, ["import", str(csv_path), "--out", str(out), *extra])
    folders = sorted(p for p in out.iterdir() if p.is_dir()) if out.exists() else []
    return res, folders


@pytest.mark.parametrize("scale, unit", [(1.0, "s"), (1e3, "ms"), (1e6, "us"), (1e9, "ns")])
def test_epoch_time_stamps_in_any_unit_are_re_based_to_seconds_from_zero(tmp_path, scale, unit):
    epoch_s = 1.766e9  # December 2025
    csv = write_csv(tmp_path / "epoch.csv", ["t", "u_prop", "phi"], [(epoch_s + T) * scale, U, Y])
    res, (d,) = do_import(tmp_path, csv)
    assert res.exit_code == 0, res.output
    man = json.loads((d / "manifest.json").read_text())
    assert man["status"] == "complete"
    assert man["protocol"]["time_base"]["unit"] == unit
    assert man["protocol"]["time_base"]["t0"] == pytest.approx(epoch_s * scale)
    t = load_run(d).samples["t"].to_numpy()
    # a double holds an epoch second to 2.4e-7 s: the 1 ms steps come back to within that
    assert t[0] == 0.0 and np.median(np.diff(t)) == pytest.approx(1e-3, abs=5e-7)


def test_an_explicit_time_unit_reads_milliseconds_since_start(tmp_path):
    csv = write_csv(tmp_path / "ms.csv", ["t", "u_prop"], [T * 1e3, U])
    res, (d,) = do_import(tmp_path, csv, "--time-unit", "ms")
    assert res.exit_code == 0, res.output
    assert load_run(d).samples["t"].to_numpy()[-1] == pytest.approx(T[-1])


@pytest.mark.parametrize(
    "header, message",
    [
        (["t", "trial", "u_prop"], "column 'trial' is reserved"),
        (["t", "u_prop", "u_prop"], "duplicate column(s) u_prop"),
        (["clock", "u_prop", "phi"], "no 't' column"),
    ],
)
def test_reserved_duplicate_or_missing_columns_are_refused_leaving_no_folder(tmp_path, header, message):
    csv = write_csv(tmp_path / "bad.csv", header, [T, U, Y])
    res, folders = do_import(tmp_path, csv)
    assert res.exit_code == 2 and message in res.output and folders == []
    assert res.output.startswith(f"{csv}:1: ")


def test_a_repeated_time_stamp_is_refused_at_its_line(tmp_path):
    t = T.copy()
    t[10] = t[9]
    csv = write_csv(tmp_path / "dup.csv", ["t", "u_prop"], [t, U])
    res, folders = do_import(tmp_path, csv)
    assert res.exit_code == 2 and folders == []
    assert res.output.startswith(f"{csv}:12: time does not increase (a repeated time stamp)")


@pytest.mark.parametrize(
    "content, message",
    [
        (b"t,u\n0,1\n\x00\x00\x00", "a NUL byte"),
        (b"\xff\xfe\x00t", "not a UTF-8 text file"),
        (b"", "empty file"),
        (b"t,phi\n0,abc\n", "column 'phi': 'abc' is not a number"),
        (b"t,phi_deg,status\n0,1.5,OK\n0.001,x,OK\n", "column 'phi_deg': 'x' is not a number"),
        (b"t,u\n0,1\n1\n", "1 cells, the header has 2 columns"),
        (b"t,u\n0,1\ninf,2\n", "is not a finite time"),
    ],
)
def test_broken_files_are_refused_with_their_line(tmp_path, content, message):
    path = tmp_path / "x.csv"
    path.write_bytes(content)
    res, folders = do_import(tmp_path, path)
    assert res.exit_code == 2 and message in res.output and folders == [], res.output


def test_a_bad_value_after_a_quoted_field_spanning_lines_is_named_by_its_file_line(tmp_path):
    """A quoted header cell with a line break in it (a spreadsheet export's long column name) takes
    two lines of the file: the bad value on the file's fourth line is line 4, not the third record."""
    path = tmp_path / "quoted.csv"
    path.write_text('t,"u_prop\n(V)"\n0,1\n0.001,abc\n')
    with pytest.raises(CsvProblem) as e:
        read_csv(path)
    assert str(e.value).startswith(f"{path}:4: ") and "'abc' is not a number" in str(e.value)


def test_two_thousand_columns_import_and_read_back(tmp_path):
    rng = np.random.default_rng(0)
    names = [f"s{i}" for i in range(2000)]
    cols = [T[:200]] + list(rng.standard_normal((2000, 200)))
    csv = write_csv(tmp_path / "wide.csv", ["t", *names], cols)
    header, data, _ = read_csv(csv)
    assert len(header) == 2001 and data["s1999"][5] == cols[2000][5]
    res, (d,) = do_import(tmp_path, csv)
    assert res.exit_code == 0, res.output
    samples = load_run(d).samples
    assert samples.shape == (200, 2002)  # t, trial and 2000 signals
    results = json.loads((d / "results.json").read_text())
    assert len(results["plotted_signals"]) == 16


def test_time_stamps_too_large_for_their_steps_are_refused():
    with pytest.raises(CsvProblem, match="too large for their steps"):
        time_base(np.array([1e300, 1e300 + 1e280, 1e300 + 2e280]), "s")


# ----------------------------------------------------------------------------- identify


def _imported(tmp_path, u, y, t=T) -> str:
    csv = write_csv(tmp_path / "rec.csv", ["t", "u_prop", "phi"], [t, u, y])
    res, (d,) = do_import(tmp_path, csv)
    assert res.exit_code == 0, res.output
    return str(d)


@pytest.mark.parametrize(
    "case, message",
    [
        ("constant_input", "u_prop is constant"),
        ("constant_output", "phi is constant"),
        ("huge", "overflow when squared"),
        ("inf", "identification needs finite values"),
        ("gap", "identification needs one sampling interval"),
        ("short", "need at least 50"),
    ],
)
def test_identify_refuses_what_it_cannot_fit_with_exit_2(tmp_path, case, message):
    u, y, t = U.copy(), Y.copy(), T.copy()
    if case == "constant_input":
        u[:] = 1.0
    elif case == "constant_output":
        y[:] = 2.0
    elif case == "huge":
        u *= 1e308
    elif case == "inf":
        u[100] = np.inf
    elif case == "gap":
        t[150:] += 1000.0
    elif case == "short":
        u, y, t = u[:20], y[:20], t[:20]
    d = _imported(tmp_path, u, y, t)
    res = runner.invoke(app, ["identify", d, "--no-figures"])
    assert res.exit_code == 2, (res.exit_code, res.output[-1000:])
    assert message in res.output and "Traceback" not in res.output
