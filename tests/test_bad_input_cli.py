"""The CLI on a pipe and with options it cannot honour: one line per problem, whole run ids, exit 2 by name.

Rich renders to 80 columns when stdout/stderr is not a terminal; that once
wrapped 98 % of the problem messages in CI logs (the continuation lines lost
their ``file:line:col``), cut run ids in ``list`` to ``20261221-115…`` and
squeezed ``compare``'s columns to five characters. These tests run the real
``benchctl`` with its output on a pipe.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchctl.commands.common import dask_available
from benchctl.cli import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def benchctl(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "80"}
    env.pop("FORCE_COLOR", None)
    return subprocess.run(
        [sys.executable, "-c", "from benchctl.cli import main; main()", *args],
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        env=env,
        timeout=300,
    )


def test_problem_messages_on_a_pipe_are_one_line_each_with_their_position(tmp_path):
    long_dir = tmp_path / ("a_rather_long_folder_name_" * 4)
    long_dir.mkdir()
    path = long_dir / "protocol.yaml"
    text = (ROOT / "protocols" / "positioning_0.7m.yaml").read_text()
    path.write_text(text.replace("supply_bar: 4.0", "supply_bar: 7.5").replace("count: 200", "count: ten"))
    res = benchctl("validate", str(path))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) >= 1
    for line in lines:
        assert line.startswith(f"{path}:"), line
    assert any("bar gauge is above the 6 bar limit" in line for line in lines)


def test_list_on_a_pipe_prints_whole_run_ids(tmp_path):
    names = [f"20261221-11{i:04d}-positioning_5m_with_a_long_name-abcdef{i}" for i in range(3)]
    for n in names:
        (tmp_path / n).mkdir()
        (tmp_path / n / "manifest.json").write_text(
            json.dumps(
                {
                    "run_id": n,
                    "status": "complete",
                    "backend": "sim",
                    "start_time": "2026-12-21T11:00:00+00:00",
                    "protocol": {"experiment": "positioning"},
                }
            )
        )
    res = benchctl("list", "--runs", str(tmp_path))
    assert res.returncode == 0, res.stderr
    for n in names:
        assert n in res.stdout


def test_compare_on_a_pipe_is_as_wide_as_its_content(tmp_path):
    metric = "positioning_5m_with_a_long_name/success_rate_within_tolerance"
    for side, value in (("a", 0.9), ("b", 0.91)):
        (tmp_path / f"{side}.json").write_text(
            json.dumps([{"name": metric, "unit": "fraction", "value": value, "n": 200}])
        )
    res = benchctl("compare", str(tmp_path / "a.json"), str(tmp_path / "b.json"))
    assert res.returncode in (0, 1), res.stderr
    row = next(line for line in res.stdout.splitlines() if metric in line)
    assert "0.9" in row and "0.91" in row  # one row, every column whole


@pytest.mark.parametrize(
    "args, named",
    [
        (["schema", "--out", "/nonexistent/dir/schema.json"], "--out /nonexistent/dir/schema.json"),
        (["run", "protocols/positioning_0.7m.yaml", "-q", "--out", "/etc/passwd/x"], "--out /etc/passwd/x"),
        (["report", "latest", "--out", "/nonexistent/dir/r.html"], "--out /nonexistent/dir/r.html"),
        (["import", "protocols/../README.md", "--out", "/etc/passwd/x"], "protocols/../README.md:1: no 't' column"),
        (["history", "--plot", "/nonexistent/dir/h.png"], "--plot /nonexistent/dir/h.png"),
        (["identify", "latest", "--save", "/nonexistent/dir/m.json"], "--save /nonexistent/dir/m.json"),
    ],
)
def test_an_output_path_that_cannot_be_written_is_exit_2_naming_it(args, named, monkeypatch):
    monkeypatch.chdir(ROOT)
    res = runner.invoke(app, args)
    assert res.exit_code == 2, (res.exit_code, res.output[-1500:])
    assert res.output.startswith(named) and res.exception is None or isinstance(res.exception, SystemExit)


def test_executor_dask_without_dask_is_exit_2_before_any_run_folder(tmp_path, monkeypatch):
    # dask.distributed made unimportable, as in an install without the [dask] extra
    monkeypatch.setitem(sys.modules, "dask", None)
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    assert dask_available() is False
    res = runner.invoke(
        app,
        ["run", str(ROOT / "protocols" / "positioning_0.7m.yaml"), "--executor", "dask", "--out", str(tmp_path), "-q"],
    )
    assert res.exit_code == 2
    assert 'pip install -e ".[dask]"' in res.output
    assert list(tmp_path.iterdir()) == []


def test_the_dask_extra_is_declared():
    text = (ROOT / "pyproject.toml").read_text()
    assert "\ndask = [" in text


def test_an_unknown_set_key_is_reported_at_the_option(tmp_path):
    res = runner.invoke(
        app, ["run", str(ROOT / "protocols" / "positioning_0.7m.yaml"), "--dry-run", "--set", "bench.supply_barr=4"]
    )
    assert res.exit_code == 2
    assert res.output.startswith(
        "--set:1:1: --set bench.supply_barr=4: unknown key 'supply_barr' in bench (did you mean 'supply_bar'?)"
    )


def test_import_into_an_unwritable_folder_is_exit_2_naming_it(tmp_path):
    csv = tmp_path / "x.csv"
    csv.write_text("t,u_prop\n0,1\n0.001,2\n")
    res = runner.invoke(app, ["import", str(csv), "--out", "/etc/passwd/x"])
    assert res.exit_code == 2 and res.output.startswith("--out /etc/passwd/x: cannot create the folder")


def test_a_usage_error_on_a_pipe_is_one_plain_line_not_a_box():
    # CI logs and pipes: click's "Error: ..." line, not rich's 80-column frame around it
    import subprocess
    import sys as _sys

    res = subprocess.run(
        [_sys.executable, "-c", "from benchctl.cli import main; main()", "run", "--bogus"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2
    assert "Error: No such option: --bogus" in res.stderr
    assert "╭" not in res.stderr and "│" not in res.stderr
