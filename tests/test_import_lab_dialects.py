"""A measured record as a lab's logger writes it: its dialect, its units, its angle, its gaps.

Scope and spreadsheet exports put a preamble before the header, use ``;`` with decimal commas, write
the unit beside the name (``phi [deg]``, ``t (ms)``), leave a cell empty where a sample is missing, and
an absolute encoder reads the angle modulo a turn. ``benchctl import`` reads all of these into the same
run folder as the plain SI file; the calibration puts a record with jitter, dropped samples and pauses
on a uniform grid (:mod:`analysis.calibration.gaps`) instead of refusing it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from analysis.calibration.gaps import FILL_MAX_SAMPLES, uniform_segments
from analysis.runs import load_run
from benchctl.cli import app
from benchctl.commands.columns import header_units, normalise_unit, unwrap_angle
from benchctl.signals import SIGNALS, UNIT_SUFFIXES

runner = CliRunner()
Q = 2 * math.pi / 2000


def _record(n=3000, dt=1e-3):
    t = np.arange(n) * dt
    phi = np.floor((1.5 * np.sin(2 * np.pi * 0.4 * t) + 0.2 * t) / Q) * Q + 0.4
    torque = 2e-3 * np.sin(2 * np.pi * 0.4 * t + 0.3)
    return t, phi, torque


def _import(tmp_path, path, *extra):
    out = tmp_path / "runs"
    res = runner.invoke(app, ["import", str(path), "--out", str(out), "--name", path.stem, *extra])
    assert res.exit_code == 0, res.output
    (run,) = [p for p in out.iterdir() if p.is_dir() and path.stem in p.name]
    return run, res.output


def test_a_scope_export_with_preamble_semicolons_decimal_commas_and_bracketed_units_reads_as_its_si_twin(tmp_path):
    t, phi, torque = _record()
    si = tmp_path / "si.csv"
    pd.DataFrame({"t": t, "phi": phi, "torque_drive": torque}).to_csv(si, index=False, float_format="%.10g")
    scope = tmp_path / "scope.csv"
    with open(scope, "w") as fh:
        fh.write("# TwinCAT Scope export\n% sampled every 1 ms\n\n")
        pd.DataFrame({"Time [ms]": t * 1e3, "phi (°)": np.degrees(phi), "torque_drive [mN·m]": torque * 1e3}).to_csv(
            fh, index=False, sep=";", decimal=",", float_format="%.12g"
        )
    a, _ = _import(tmp_path, si)
    b, out = _import(tmp_path, scope)
    assert "skipped 2 comment line(s)" in out and "delimiter ';' and decimal ','" in out
    assert "column 'phi (°)' read as 'phi_deg'" in out
    sa, sb = load_run(a).samples, load_run(b).samples
    assert list(sa.columns) == list(sb.columns) == ["trial", "t", "phi", "torque_drive"]
    assert np.allclose(sb["t"], sa["t"], atol=1e-12)
    assert np.allclose(sb["phi"], sa["phi"], atol=1e-9)
    assert np.allclose(sb["torque_drive"], sa["torque_drive"], rtol=1e-9, atol=1e-15)
    dialect = json.loads((b / "manifest.json").read_text())["protocol"]["dialect"]
    assert dialect["delimiter"] == ";" and dialect["time_unit"] == "ms" and dialect["comment_lines"] == 2


def test_a_single_turn_angle_reading_is_unwrapped_into_the_turns_the_shaft_made(tmp_path):
    t, phi, torque = _record()
    phi = phi + 3.0 * t  # about 1.4 turns over the record
    f = tmp_path / "wrapped.csv"
    pd.DataFrame({"t": t, "phi_deg": np.degrees(np.mod(phi, 2 * np.pi)), "torque_drive": torque}).to_csv(f, index=False)
    run, out = _import(tmp_path, f)
    got = load_run(run).samples["phi"].to_numpy()
    assert np.allclose(got - got[0], phi - phi[0], atol=1e-9)
    assert "step(s) of more than half a turn" in out
    assert "phi (unwrapped)" in json.loads((run / "manifest.json").read_text())["protocol"]["converted"]


def test_an_angle_that_never_jumps_half_a_turn_is_left_as_recorded():
    phi = np.cumsum(np.full(1000, 3.0))  # 3 rad a sample: fast, but less than half a turn
    out, wraps = unwrap_angle(phi)
    assert wraps == 0 and np.array_equal(out, phi)


def test_empty_cells_are_missing_samples_counted_at_import(tmp_path):
    t, phi, torque = _record(300)
    f = tmp_path / "holes.csv"
    lines = ["t,phi,torque_drive"] + [
        f"{a:.6f},{b:.9f},{'' if i in (7, 99) else f'{c:.6e}'}" for i, (a, b, c) in enumerate(zip(t, phi, torque))
    ]
    f.write_text("\n".join(lines) + "\n")
    run, out = _import(tmp_path, f)
    assert "column 'torque_drive': 2 empty or NaN cell(s)" in out
    assert int(load_run(run).samples["torque_drive"].isna().sum()) == 2


def test_a_loggers_status_and_comment_columns_are_left_out_and_named(tmp_path):
    # a logger writes its state beside the samples ("OK", "ALARM", a free comment): such a column is not a
    # signal, so the record imports without it and the note says where its first text cell was
    t, phi, torque = _record(300)
    f = tmp_path / "status.csv"
    lines = ["t,status,phi,temp_C,comment,torque_drive"] + [
        f"{a:.6f},{'ALARM' if i == 50 else 'OK'},{b:.9f},{22.0 if i != 9 else 'n/a'},{'' if i else 'start'},{c:.6e}"
        for i, (a, b, c) in enumerate(zip(t, phi, torque))
    ]
    f.write_text("\n".join(lines) + "\n")
    run, out = _import(tmp_path, f)
    assert "column 'status' holds text (line 2: 'OK') and is not a signal: not imported" in out
    assert "column 'temp_C' holds text (line 11: 'n/a')" in out
    assert "column 'comment' holds text (line 2: 'start')" in out
    samples = load_run(run).samples
    assert "status" not in samples and "comment" not in samples and "temp_C" not in samples
    np.testing.assert_allclose(samples["phi"].to_numpy(), phi, atol=1e-9)
    manifest = json.loads((run / "manifest.json").read_text())
    assert set(manifest["protocol"]["dialect"]["text_columns"]) == {"status", "temp_C", "comment"}


def test_a_time_unit_in_the_header_that_contradicts_the_option_is_refused(tmp_path):
    f = tmp_path / "ms.csv"
    f.write_text("t [ms],phi\n0,0\n1,0.1\n")
    res = runner.invoke(app, ["import", str(f), "--out", str(tmp_path / "runs"), "--time-unit", "s"])
    assert res.exit_code == 2 and "the header gives t in ms, --time-unit says s" in res.output


@pytest.mark.parametrize(
    "name, expected",
    [
        ("phi [rad]", "phi"),
        ("phi [deg]", "phi_deg"),
        ("p_a / kPa", "p_a_kPa"),
        ("p_b [bar(g)]", "p_b_barg"),
        ("torque (N m)", "torque"),
        ("torque_drive [Ncm]", "torque_drive_Ncm"),
        ("dir [-]", "dir"),
        ("phi [furlong]", "phi [furlong]"),
        ("Pressure A [bar]", "Pressure A [bar]"),
        ("t_us", "t"),
    ],
)
def test_a_unit_written_beside_a_signal_becomes_the_suffix_benchctl_converts(name, expected):
    header, _, _ = header_units([name], SIGNALS, UNIT_SUFFIXES, {"s": 1, "ms": 1e-3, "us": 1e-6})
    assert header == [expected]


def test_unit_spellings_of_one_unit_are_one_unit():
    assert {normalise_unit(u) for u in ("mN·m", "mN*m", "mN m", "mNm", "mN.m")} == {"mNm"}
    assert normalise_unit("MPa") == "MPa" and normalise_unit("mbar") == "mbar"  # case carries the prefix


def _frame(t, phi, torque):
    return pd.DataFrame({"trial": 0, "t": t, "phi": phi, "torque_drive": torque})


def test_short_gaps_are_bridged_on_the_encoder_lattice_and_long_ones_cut_the_record():
    t, phi, torque = _record(4000)
    drop = np.r_[100, 700 : 700 + FILL_MAX_SAMPLES, 2000 : 2000 + FILL_MAX_SAMPLES + 1]
    g = _frame(np.delete(t, drop), np.delete(phi, drop), np.delete(torque, drop))
    segs, rep = uniform_segments(g, ["phi", "torque_drive"], Q, True)
    assert rep.filled_gaps == 2 and rep.filled == 1 + FILL_MAX_SAMPLES and rep.cuts == 1
    assert [len(s) for s in segs] == [2000, 4000 - 2000 - FILL_MAX_SAMPLES - 1]
    first = segs[0]["phi"].to_numpy()
    counts = (first - phi[0]) / Q
    assert np.allclose(counts, np.round(counts), atol=1e-6)  # every filled angle a whole count
    assert np.max(np.abs(first - phi[:2000])) <= Q * (1 + 1e-9)  # within a count of the truth
    assert np.allclose(segs[0]["t"].to_numpy(), t[:2000], rtol=0, atol=1e-12)


def test_jittered_time_stamps_of_a_clock_off_its_nominal_rate_are_put_on_its_own_grid():
    rng = np.random.default_rng(4)
    t, phi, torque = _record(3000)
    t_log = t * 1.0004 + rng.normal(0, 40e-6, len(t))  # a logger clock 400 ppm fast, 40 µs jitter
    segs, rep = uniform_segments(_frame(t_log, phi, torque), ["phi", "torque_drive"], Q, True)
    assert len(segs) == 1 and rep.filled == 0
    assert abs(rep.interval_s / 1.0004e-3 - 1) < 1e-5
    assert 30e-6 < rep.jitter_rms_s < 50e-6
    assert np.allclose(np.diff(segs[0]["t"]), rep.interval_s)
    assert any("jitter" in n for n in rep.notes(0))


def test_time_stamps_off_any_uniform_grid_are_refused_not_guessed():
    t, phi, torque = _record(3000)
    t = np.cumsum(np.random.default_rng(2).uniform(0.6e-3, 1.4e-3, len(t)))  # an event-driven logger
    segs, rep = uniform_segments(_frame(t, phi, torque), ["phi", "torque_drive"], Q, True)
    assert segs == [] and "do not sit on a uniform grid" in rep.problem


def test_a_record_already_on_its_grid_is_kept_sample_for_sample():
    t, phi, torque = _record(3000)
    g = _frame(t, phi, torque)
    (seg,), rep = uniform_segments(g, ["phi", "torque_drive"], Q, True)
    assert rep.notes(0) == []
    pd.testing.assert_frame_equal(seg, g)


def test_wall_clock_date_times_are_read_as_seconds_since_the_first_stamp(tmp_path):
    t, phi, torque = _record(500)
    stamps = pd.Timestamp("2026-12-25 10:00:00", tz="+01:00") + pd.to_timedelta(t, unit="s")
    f = tmp_path / "wall.csv"
    pd.DataFrame({"Time": [s.isoformat(sep=" ") for s in stamps], "phi": phi, "torque_drive": torque}).to_csv(
        f, index=False
    )
    run, out = _import(tmp_path, f)
    got = load_run(run).samples["t"].to_numpy()
    assert np.allclose(got, t, rtol=0, atol=1e-9)
    dialect = json.loads((run / "manifest.json").read_text())["protocol"]["dialect"]
    assert dialect["time_start_iso"] == "2026-12-25T09:00:00+00:00"  # kept, in UTC


def test_a_date_time_column_with_a_stamp_that_is_not_one_is_refused_at_its_line(tmp_path):
    f = tmp_path / "bad.csv"
    f.write_text("t,phi\n2026-12-25T10:00:00.000,0\n2026-12-25T10:00:00.001,0\nsoon,0\n")
    res = runner.invoke(app, ["import", str(f), "--out", str(tmp_path / "runs")])
    assert res.exit_code == 2 and res.output.startswith(f"{f}:4: column 't': 'soon' is not a date-time"), res.output


def test_a_loggers_own_column_names_are_given_their_signals_and_their_units_still_read(tmp_path):
    # a logger names its channels as its owner does ("Angle [deg]", "M2"): --column maps each to a signal;
    # the unit beside the logger's name is read, a suffixed signal names the unit of a bare column
    t, phi, torque = _record()
    si = tmp_path / "si.csv"
    pd.DataFrame({"t": t, "phi": phi, "torque_drive": torque}).to_csv(si, index=False, float_format="%.10g")
    own = tmp_path / "own.csv"
    pd.DataFrame({"Zeit [ms]": t * 1e3, "Angle [deg]": np.degrees(phi), "M2": torque * 1e3, "Temp [C]": 21.0}).to_csv(
        own, index=False, float_format="%.12g"
    )
    a, _ = _import(tmp_path, si)
    b, out = _import(
        tmp_path, own, "--column", "t=Zeit [ms]", "--column", "phi=angle [deg]", "--column", "torque_drive_mNm=M2"
    )
    assert "column 'Angle [deg]' read as 'phi_deg'" in out and "column 'M2' read as 'torque_drive_mNm'" in out
    sa, sb = load_run(a).samples, load_run(b).samples
    assert list(sb.columns) == ["trial", "t", "phi", "torque_drive", "Temp [C]"]
    assert np.allclose(sb["t"], sa["t"], atol=1e-12) and np.allclose(sb["phi"], sa["phi"], atol=1e-9)
    assert np.allclose(sb["torque_drive"], sa["torque_drive"], rtol=1e-9)
    manifest = json.loads((b / "manifest.json").read_text())
    assert manifest["argv"].count("--column") == 3


@pytest.mark.parametrize(
    "option,message",
    [
        ("phi=Angel", "the header has no column 'Angel'"),
        ("angle=Angle [deg]", "'angle' is not a signal benchctl knows"),
        ("phi", "write SIGNAL=HEADER"),
    ],
)
def test_a_column_named_wrongly_is_a_clear_error_with_the_columns_there_are(tmp_path, option, message):
    t, phi, torque = _record(n=50)
    own = tmp_path / "own.csv"
    pd.DataFrame({"t": t, "Angle [deg]": np.degrees(phi)}).to_csv(own, index=False)
    res = runner.invoke(app, ["import", str(own), "--out", str(tmp_path / "runs"), "--column", option])
    assert res.exit_code == 2 and message in res.output, res.output
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_an_angle_logged_in_encoder_counts_needs_the_counts_per_rev_and_then_reads_as_radians(tmp_path):
    # an incremental encoder's counter, and a single-turn one that restarts at every revolution
    t, phi, torque = _record()
    counts = np.round((phi - phi[0]) / Q).astype(int)
    si = tmp_path / "si.csv"
    pd.DataFrame({"t": t, "phi": counts * Q, "torque_drive": torque}).to_csv(si, index=False, float_format="%.12g")
    a, _ = _import(tmp_path, si)
    for name, col in (("cnt", counts), ("single", np.mod(counts, 2000))):
        path = tmp_path / f"{name}.csv"
        pd.DataFrame({"t": t, "phi [counts]": col, "torque_drive": torque}).to_csv(
            path, index=False, float_format="%.12g"
        )
        res = runner.invoke(app, ["import", str(path), "--out", str(tmp_path / "refused")])
        assert res.exit_code == 2 and "--counts-per-rev" in res.output, res.output
        b, out = _import(tmp_path, path, "--counts-per-rev", "2000")
        assert "× 2π / 2000" in out
        assert np.allclose(load_run(b).samples["phi"], load_run(a).samples["phi"], atol=1e-9)
    assert counts.min() < 0  # the shaft turns back past its start: the single-turn counter wrapped to 1999


def test_a_record_without_the_angle_says_how_to_name_it_and_calibrate_names_the_mend(tmp_path):
    t, phi, torque = _record(n=4000)
    own = tmp_path / "own.csv"
    pd.DataFrame({"t": t, "Angle [deg]": np.degrees(phi), "torque_drive": torque}).to_csv(own, index=False)
    run, out = _import(tmp_path, own, "--set", "bench.prony_brake=null")
    assert "no column is the shaft angle phi" in out and "--column phi=" in out
    res = runner.invoke(app, ["calibrate", str(run)])
    assert res.exit_code == 2 and "--column phi=HEADER" in res.output and "Angle [deg]" in res.output, res.output
