"""``benchctl history`` lists the runs of a protocol with the metric, and plots it."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from analysis.history import history
from benchctl.cli import app

runner = CliRunner()


def _run(root, stamp, proto, k, n):
    d = root / f"{stamp}-{proto}-abcdef"
    d.mkdir(parents=True)
    (d / "manifest.json").write_text(
        json.dumps(
            {"status": "complete", "backend": "sim", "samples": 5000, "wall_s": 1.0, "protocol": {"name": proto}}
        )
    )
    (d / "results.json").write_text(
        json.dumps(
            {
                "protocol": proto,
                "successes": k,
                "trials": n,
                "success_rate": k / n,
                "time_to_tolerance_s": {"median": 1.0 + k},
            }
        )
    )
    return d


def test_history_lists_runs_and_plots(tmp_path):
    _run(tmp_path, "20260101-010000", "positioning_5m", 9, 10)
    _run(tmp_path, "20260102-010000", "positioning_5m", 7, 10)
    _run(tmp_path, "20260102-020000", "positioning_0.7m", 10, 10)
    rows = history(tmp_path, "positioning_5m")
    assert [r["value"] for r in rows] == [0.9, 0.7]
    assert rows[0]["ci_lo"] < 0.9 < rows[0]["ci_hi"]
    assert [r["value"] for r in history(tmp_path, None, "time_to_tolerance_s.median")] == [10.0, 8.0, 11.0]
    png = tmp_path / "h.png"
    r = runner.invoke(app, ["history", "positioning_5m", "--runs", str(tmp_path), "--plot", str(png)])
    assert r.exit_code == 0, r.output
    assert "20260101-010000-positioning_5m-abcdef" in r.output and "20260102-010000" in r.output
    assert "positioning_0.7m" not in r.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = runner.invoke(app, ["history", "--runs", str(tmp_path), "--metric", "realtime_factor", "--no-plot"])
    assert r.exit_code == 0 and "5" in r.output
