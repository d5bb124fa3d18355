"""``benchctl compare``: a planted regression exits 1, a noise-level change 0, bad input 2."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from analysis.metrics import run_metrics, write_benchmark_json
from benchctl.cli import app

runner = CliRunner()


def _run_folder(root, name, k, n, wall_s=10.0, errors=(0.3, 0.5, 0.4, 0.6)):
    d = root / name
    d.mkdir(parents=True)
    (d / "manifest.json").write_text(
        json.dumps(
            {
                "status": "complete",
                "backend": "sim",
                "samples": 100_000,
                "wall_s": wall_s,
                "start_time": "2026-01-01T00:00:00+00:00",
                "protocol": {"name": "positioning_5m"},
            }
        )
    )
    (d / "results.json").write_text(
        json.dumps(
            {
                "experiment": "positioning",
                "protocol": "positioning_5m",
                "trials": n,
                "successes": k,
                "success_rate": k / n,
                "final_error_deg": {"mean": 0.5, "p95": 0.9, "max": 1.0},
                "time_to_tolerance_s": {"median": 3.0, "p90": 6.0},
            }
        )
    )
    rows = "trial,final_error_deg,complete\n" + "".join(f"{i},{e},True\n" for i, e in enumerate(errors))
    (d / "trials.csv").write_text(rows)
    return d


def test_metrics_format(tmp_path):
    d = _run_folder(tmp_path, "20260101-000000-positioning_5m-aaaaaa", 19, 20)
    ms = run_metrics(d)
    names = {m["name"] for m in ms}
    assert {
        "positioning_5m/success_rate",
        "positioning_5m/sim_realtime_factor",
        "positioning_5m/final_error_mean_deg",
    } <= names
    for m in ms:
        assert set(m) == {"name", "unit", "value", "range", "extra"}
    p = write_benchmark_json([d], tmp_path / "rep")
    assert json.loads(p.read_text()) == json.loads(json.dumps(ms))
    assert (tmp_path / "rep" / "benchmark-bigger.json").exists()


def test_planted_success_regression_fails(tmp_path):
    b = _run_folder(tmp_path, "b", 19, 20)
    c = _run_folder(tmp_path, "c", 8, 20)  # Wilson [0.22, 0.61] vs [0.76, 0.99]: separate
    r = runner.invoke(app, ["compare", str(b), str(c)])
    assert r.exit_code == 1, r.output
    assert "success_rate" in r.output and "regression" in r.output


def test_noise_level_change_passes(tmp_path):
    b = _run_folder(tmp_path, "b", 18, 20, errors=(0.3, 0.5, 0.4, 0.6))
    c = _run_folder(tmp_path, "c", 17, 20, wall_s=10.5, errors=(0.35, 0.45, 0.5, 0.55))
    write_benchmark_json([b], tmp_path / "base")
    write_benchmark_json([c], tmp_path / "cur")
    r = runner.invoke(app, ["compare", str(tmp_path / "base" / "benchmark.json"), str(tmp_path / "cur")])
    assert r.exit_code == 0, r.output
    assert "no significant regression" in r.output


def test_speed_and_precision_regressions(tmp_path):
    b = _run_folder(tmp_path, "b", 18, 20, wall_s=10.0)
    slow = _run_folder(tmp_path, "slow", 18, 20, wall_s=14.0)  # 29 % slower
    assert runner.invoke(app, ["compare", str(b), str(slow)]).exit_code == 1
    assert runner.invoke(app, ["compare", str(b), str(slow), "--speed-threshold", "0.5"]).exit_code == 0
    worse = _run_folder(tmp_path, "worse", 18, 20, errors=(1.3, 1.5, 1.4, 1.6))
    r = runner.invoke(app, ["compare", str(b), str(worse), "--format", "json"])
    assert r.exit_code == 1
    assert json.loads(r.output)["regressions"] == ["positioning_5m/final_error_mean_deg"]


def test_bad_input_exits_2(tmp_path):
    b = _run_folder(tmp_path, "b", 18, 20)
    (tmp_path / "junk.json").write_text("{not json")
    assert runner.invoke(app, ["compare", str(b), str(tmp_path / "missing")]).exit_code == 2
    assert runner.invoke(app, ["compare", str(b), str(tmp_path / "junk.json")]).exit_code == 2
    (tmp_path / "other.json").write_text(json.dumps([{"name": "x/y", "unit": "s", "value": 1.0}]))
    assert runner.invoke(app, ["compare", str(b), str(tmp_path / "other.json")]).exit_code == 2
