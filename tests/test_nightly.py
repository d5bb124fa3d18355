"""``benchctl nightly``: the protocol set on the simulator, a report and the metrics file, with exit
codes a scheduler can act on."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from typer.testing import CliRunner

from benchctl.cli import app

ROOT = Path(__file__).resolve().parents[1]


def _set(tmp_path: Path, *names: str) -> Path:
    d = tmp_path / "protocols"
    d.mkdir()
    for n in names:
        shutil.copy(ROOT / "protocols" / n, d / n)
    return d


def test_nightly_runs_the_set_and_writes_report_and_metrics(tmp_path):
    d = _set(tmp_path, "positioning_5m.yaml")
    r = CliRunner().invoke(
        app,
        [
            "nightly",
            "--protocols",
            str(d),
            "--trials",
            "2",
            "--workers",
            "1",
            "--runs",
            str(tmp_path / "runs"),
            "--report-dir",
            str(tmp_path / "rep"),
        ],
    )
    assert r.exit_code == 0, r.output
    (run,) = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["status"] == "complete"
    assert (tmp_path / "rep" / "report.html").stat().st_size > 1000
    bench = json.loads((tmp_path / "rep" / "benchmark.json").read_text())
    assert bench and all("name" in b and "value" in b for b in bench)


def test_a_bad_protocol_anywhere_in_the_set_is_refused_before_the_first_run(tmp_path):
    """The set is sorted positioning first: a broken protocol late in the set must not cost the
    campaigns before it their hours and then exit 2 anyway."""
    d = _set(tmp_path, "positioning_5m.yaml")
    (d / "zz_broken.yaml").write_text("name: broken\nexperiment: positioning\ntrials:\n  count: -3\n")
    r = CliRunner().invoke(
        app,
        [
            "nightly",
            "--protocols",
            str(d),
            "--trials",
            "2",
            "--workers",
            "1",
            "--runs",
            str(tmp_path / "runs"),
            "--report-dir",
            str(tmp_path / "rep"),
        ],
    )
    assert r.exit_code == 2, r.output
    assert "zz_broken.yaml:" in r.output
    runs = tmp_path / "runs"
    assert not runs.exists() or not [p for p in runs.iterdir() if p.is_dir()]


def test_an_interrupted_run_stops_the_nightly_set_with_exit_3(tmp_path, monkeypatch):
    import benchctl.runner as runner

    real = runner.execute
    calls = []

    def interrupted(*a, **kw):
        out = real(*a, **kw)
        calls.append(out.run_dir)
        out.status, out.reason = "aborted", "interrupted (SIGTERM)"
        return out

    monkeypatch.setattr(runner, "execute", interrupted)
    d = _set(tmp_path, "positioning_5m.yaml", "positioning_0.7m.yaml")
    r = CliRunner().invoke(
        app,
        [
            "nightly",
            "--protocols",
            str(d),
            "--trials",
            "1",
            "--workers",
            "1",
            "--runs",
            str(tmp_path / "runs"),
            "--report-dir",
            str(tmp_path / "rep"),
        ],
    )
    assert r.exit_code == 3, r.output
    assert len(calls) == 1 and "stops here" in r.output
