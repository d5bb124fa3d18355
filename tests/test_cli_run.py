"""`benchctl run` end to end: run folders, exit codes, determinism, interruption."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchctl.cli import app
from analysis.runs import load_run

ROOT = Path(__file__).resolve().parents[1]
SMALL = [
    "--set",
    "trials.count=3",
    "--set",
    "trials.timeout_s=1.5",
    "--set",
    "positioning.within_s=1.5",
    "--quiet",
    "--workers",
    "1",
]
runner = CliRunner()


def _run(tmp_path, *extra, protocol="protocols/positioning_0.7m.yaml"):
    res = runner.invoke(app, ["run", str(ROOT / protocol), "--out", str(tmp_path), *SMALL, *extra])
    dirs = sorted(p for p in tmp_path.iterdir() if p.is_dir())
    return res, dirs


def _stable(results: dict) -> dict:
    return {k: v for k, v in results.items() if k not in ("run_id",)}


def test_small_campaign_writes_the_whole_run_folder_and_exits_by_acceptance(tmp_path):
    res, dirs = _run(tmp_path)
    assert res.exit_code in (0, 1), res.output
    (d,) = dirs
    for f in ("manifest.json", "run.mcap", "results.json", "trials.csv"):
        assert (d / f).exists(), f
    assert {p.name for p in (d / "figures").iterdir()} >= {
        "trajectories.png",
        "error_histogram.png",
        "time_to_tolerance_cdf.png",
    }
    man = json.loads((d / "manifest.json").read_text())
    assert man["status"] == "complete" and man["backend"] == "sim"
    r = json.loads((d / "results.json").read_text())
    for key in (
        "experiment",
        "trials",
        "tolerance_deg",
        "within_s",
        "success_rate",
        "success_ci95",
        "time_to_tolerance_s",
        "final_error_deg",
        "acceptance",
    ):
        assert key in r
    assert r["trials"] == 3
    assert res.exit_code == (0 if r["acceptance"]["passed"] else 1)
    run = load_run(d)
    assert len(run.samples) == 3 * 1500  # every 1 kHz sample of every trial
    assert set(run.events["kind"]) >= {"trial_start", "trial_end", "run_start", "run_end"}


def test_same_seed_gives_identical_results(tmp_path):
    a = tmp_path / "a"
    b = tmp_path / "b"
    a.mkdir()
    b.mkdir()
    _, (da,) = _run(a)
    _, (db,) = _run(b)
    ra = json.loads((da / "results.json").read_text())
    rb = json.loads((db / "results.json").read_text())
    assert _stable(ra) == _stable(rb)
    assert (da / "trials.csv").read_text() == (db / "trials.csv").read_text()


def test_a_different_seed_changes_the_campaign(tmp_path):
    a = tmp_path / "a"
    b = tmp_path / "b"
    a.mkdir()
    b.mkdir()
    _, (da,) = _run(a)
    _, (db,) = _run(b, "--seed", "7")
    assert (da / "trials.csv").read_text() != (db / "trials.csv").read_text()


def test_bad_override_is_exit_2_with_the_override_named_and_no_traceback(tmp_path):
    res = runner.invoke(
        app,
        [
            "run",
            str(ROOT / "protocols/positioning_5m.yaml"),
            "--out",
            str(tmp_path),
            "--set",
            "bench.supply_bar=9",
            "--quiet",
        ],
    )
    assert res.exit_code == 2
    assert "--set bench.supply_bar=9" in res.output and "Traceback" not in res.output
    assert not any(tmp_path.iterdir())  # nothing ran, no run folder


def test_missing_protocol_file_is_exit_2(tmp_path):
    res = runner.invoke(app, ["run", str(tmp_path / "nope.yaml"), "--quiet"])
    assert res.exit_code == 2 and "Traceback" not in res.output


def test_dry_run_prints_the_plan_without_running(tmp_path):
    res = runner.invoke(app, ["run", str(ROOT / "protocols/positioning_5m.yaml"), "--dry-run", "--out", str(tmp_path)])
    assert res.exit_code == 0 and "closed-loop trials" in res.output
    assert not any(tmp_path.iterdir())


def test_a_number_after_live_is_its_port_unless_it_names_the_protocol_file(tmp_path, monkeypatch):
    # `--live` takes an optional port: a protocol saved under an all-digit name is the protocol, not a port
    import shutil

    monkeypatch.chdir(tmp_path)
    shutil.copy(ROOT / "protocols/positioning_5m.yaml", tmp_path / "2024")
    res = runner.invoke(app, ["run", "--dry-run", "--live", "2024", "--out", str(tmp_path / "runs")])
    assert res.exit_code == 0 and "closed-loop trials" in res.output, res.output
    res = runner.invoke(app, ["run", "--dry-run", "--live", "8080", "2024", "--out", str(tmp_path / "runs")])
    assert res.exit_code == 0 and "closed-loop trials" in res.output, res.output
    res = runner.invoke(app, ["run", "--live", "70000", "2024", "--out", str(tmp_path / "runs")])
    assert res.exit_code == 2 and "a port is 0-65535" in res.output


def _spawn(tmp_path, count=2000):
    # long enough (4000 bench seconds, tens of seconds even on a fast simulator) to be still
    # running when the signal comes; it is interrupted after its first recorded chunks
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [
        sys.executable,
        "-m",
        "benchctl.cli",
        "run",
        str(ROOT / "protocols/positioning_0.7m.yaml"),
        "--out",
        str(tmp_path),
        "--quiet",
        "--workers",
        "1",
        "--set",
        f"trials.count={count}",
        "--set",
        "trials.timeout_s=2",
        "--set",
        "positioning.within_s=2",
    ]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_samples(tmp_path, proc, min_bytes=20000, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        dirs = [p for p in tmp_path.iterdir() if p.is_dir()]
        if dirs and (dirs[0] / "run.mcap").exists() and (dirs[0] / "run.mcap").stat().st_size > min_bytes:
            return dirs[0]
        if proc.poll() is not None:
            pytest.fail(f"run ended early: {proc.communicate()}")
        time.sleep(0.2)
    pytest.fail("no samples recorded in time")


def test_ctrl_c_keeps_the_samples_marks_the_run_aborted_and_exits_3(tmp_path):
    proc = _spawn(tmp_path)
    d = _wait_for_samples(tmp_path, proc)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 3, (out, err)
    assert "interrupted" in (out + err)
    man = json.loads((d / "manifest.json").read_text())
    assert man["status"] == "aborted" and "interrupted" in man["reason"]
    run = load_run(d)
    assert len(run.samples) > 0 and not run.recovered
    assert "interrupted" in set(run.events["kind"])


def test_kill_9_mid_run_leaves_a_readable_recording(tmp_path):
    proc = _spawn(tmp_path)
    d = _wait_for_samples(tmp_path, proc)
    time.sleep(1.0)
    proc.kill()
    proc.communicate(timeout=30)
    man = json.loads((d / "manifest.json").read_text())
    assert man["status"] == "running"  # nobody could mark it; readers must cope
    run = load_run(d)
    assert run.recovered and len(run.samples) > 1000
    res = runner.invoke(app, ["report", str(d), "--format", "json"])
    assert res.exit_code == 0, res.output
