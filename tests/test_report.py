"""Reports: self-contained HTML, Markdown with links, JSON for machines, side by side."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis import report
from analysis.experiments import positioning


@dataclass
class FakeRun:
    path: Path
    manifest: dict
    samples: pd.DataFrame | None = None


def _manifest(name="positioning-close-valves", status="complete"):
    return {
        "run_id": None,
        "protocol": {
            "name": name,
            "experiment": "positioning",
            "seed": 7,
            "trials": {"count": 0, "timeout_s": 2.0},
            "positioning": {"tolerance_deg": 0.5, "within_s": 2.0},
            "acceptance": {"min_success_rate": 0.9},
        },
        "backend": "sim",
        "status": status,
        "seed": 7,
        "start_time": "2026-01-02T03:04:05Z",
        "end_time": "2026-01-02T03:05:00Z",
        "version": "0.1.0",
        "git_commit": "abc1234",
    }


def positioning_run(folder: Path, successes: int, n: int, name="positioning-close-valves") -> FakeRun:
    """A run folder analysed by the real positioning analysis: ``successes`` of ``n`` trials settle."""
    t = np.arange(2000) * 1e-3
    frames = []
    for i in range(n):
        phi = -np.radians(10.0) * np.exp(-t / 0.2)
        if i >= successes:
            phi = np.minimum(phi, -np.radians(1.0))  # stalled 1 deg short
        frames.append(pd.DataFrame({"trial": i, "t": t, "phi": phi, "phi_ref": 0.0, "u_prop": 5.0, "dir": 1}))
    man = _manifest(name)
    man["protocol"]["trials"]["count"] = n
    folder.mkdir(parents=True, exist_ok=True)
    run = FakeRun(folder, man, pd.concat(frames, ignore_index=True))
    out = positioning.analyse(run)
    (folder / "results.json").write_text(json.dumps(out["results"]))
    (folder / "manifest.json").write_text(json.dumps(man))
    return run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs")
    return {
        "good": positioning_run(base / "20260101-000000-close-aaaaaa", 20, 20),
        "poor": positioning_run(base / "20260101-010000-5m-tubes-bbbbbb", 5, 20, name="positioning-5m-tubes"),
        "similar": positioning_run(base / "20260101-020000-close-cccccc", 19, 20),
    }


def test_report_html_embeds_figures_and_verdict(runs):
    page = report.render([runs["good"]], "html")
    assert page.startswith("<!DOCTYPE html>")
    assert page.count('src="data:image/png;base64,') == 3  # self-contained: all three figures
    assert not re.search(r'src="(?!data:)', page)  # nothing fetched from disk or net
    assert 'class="verdict pass">Acceptance: PASSED' in page
    for field in (
        "positioning-close-valves",
        "positioning",
        "sim",
        "complete",
        "abc1234",
        "0.1.0",
        "2026-01-02T03:04:05Z",
    ):
        assert field in page
    assert "Wilson" in page and "Thesis" in page  # kind-specific section


def test_report_html_shows_failed_acceptance_in_red(runs):
    page = report.render([runs["poor"]], "html")
    assert 'class="verdict fail">Acceptance: FAILED' in page
    assert '<td class="fail">FAIL</td>' in page


def test_report_html_escapes_text_from_the_run(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    man = _manifest(name="<script>alert('x')</script>")
    man["protocol"]["experiment"] = "unregistered_kind"
    (folder / "results.json").write_text(json.dumps({"experiment": "unregistered_kind", "note": "a < b & c"}))
    page = report.render([FakeRun(folder, man)], "html")
    assert "<script>alert" not in page
    assert "&lt;script&gt;alert" in page
    assert "a &lt; b &amp; c" in page


def test_report_side_by_side_flags_significant_difference(runs):
    page = report.render([runs["good"], runs["poor"]], "html")
    assert "Side-by-side comparison" in page
    assert "differ significantly" in page and "do not differ" not in page
    doc = json.loads(report.render([runs["good"], runs["poor"]], "json"))
    (test,) = doc["comparison"]["success_rate_tests"]
    assert test["significant"] is True
    assert doc["comparison"]["metrics"]["success_rate"] == [1.0, 0.25]
    assert doc["comparison"]["metrics"]["success_ci95"][0] == pytest.approx([0.8389, 1.0], abs=1e-4)


def test_report_side_by_side_does_not_flag_a_difference_within_noise(runs):
    md = report.render([runs["good"], runs["similar"]], "md")
    assert "do not differ significantly" in md
    # one column per run in the comparison table
    header = next(line for line in md.splitlines() if line.startswith("| metric |") and "cccccc" in line)
    assert "aaaaaa" in header and "cccccc" in header


def test_report_of_run_without_results_says_so_instead_of_crashing(tmp_path):
    folder = tmp_path / "20260101-000000-aborted-dddddd"
    folder.mkdir()
    (folder / "manifest.json").write_text(json.dumps(_manifest(status="aborted")))
    for fmt in ("html", "md"):
        text = report.render([folder], fmt)
        assert "results.json missing" in text and "aborted" in text
    doc = json.loads(report.render([folder], "json"))
    assert doc["runs"][0]["results"] is None
    assert "missing" in doc["runs"][0]["results_error"]


def test_report_markdown_links_figures_relative_to_the_report(runs, tmp_path):
    run = runs["good"]
    md = report.render([run], "md", base_dir=run.path.parent)
    assert "base64" not in md
    assert f"]({run.path.name}/figures/trajectories.png)" in md
    assert "**Acceptance: PASSED**" in md


def test_report_json_is_strict_and_lists_runs_with_manifest_summary(runs):
    text = report.render([runs["good"]], "json")
    doc = json.loads(text)
    assert "NaN" not in text
    (entry,) = doc["runs"]
    assert entry["run_id"] == runs["good"].path.name
    assert entry["manifest"]["protocol"] == "positioning-close-valves"
    assert entry["manifest"]["backend"] == "sim" and entry["manifest"]["seed"] == 7
    assert entry["results"]["successes"] == 20
    assert "figures/trajectories.png" in entry["figures"]
    assert "comparison" not in doc


def test_unknown_kind_gets_generic_section_with_every_scalar_and_figure(tmp_path):
    from analysis import figures

    folder = tmp_path / "run"
    fig, ax = figures.new_figure()
    ax.plot([0, 1], [0, 1])
    figures.save(fig, folder / "figures" / "fill.png")
    results = {
        "experiment": "unregistered_kind",
        "fill_time_s": {"tube_0.7m": 0.12, "tube_5m": 1.9},
        "acceptance": {"passed": True, "criteria": []},
    }
    (folder / "results.json").write_text(json.dumps(results))
    man = {"protocol": {"name": "tube-fill", "experiment": "unregistered_kind"}, "status": "complete"}
    page = report.render([FakeRun(folder, man)], "html")
    assert "fill_time_s.tube_0.7m" in page and "1.9" in page
    assert page.count("data:image/png;base64,") == 1
    md = report.render([FakeRun(folder, man)], "md")
    assert "| fill_time_s.tube_5m | 1.9 |" in md and "fill.png)" in md


def test_kind_specific_section_that_crashes_falls_back_to_generic(tmp_path, monkeypatch):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "results.json").write_text(json.dumps({"experiment": "positioning", "x": 1}))

    def broken(ctx):
        raise RuntimeError("boom")

    monkeypatch.setattr(positioning, "render_section", broken)
    page = report.render([FakeRun(folder, {"protocol": {"experiment": "positioning"}})], "html")
    assert "boom" in page and "<td>x</td>" in page


def test_unknown_format_is_rejected(runs):
    with pytest.raises(ValueError):
        report.render([runs["good"]], "pdf")


def test_write_report_picks_format_from_suffix(runs, tmp_path):
    out = report.write_report([runs["good"]], tmp_path / "out" / "report.md")
    assert out.read_text().startswith("# benchctl report")
    out = report.write_report([runs["good"]], tmp_path / "report.json")
    assert json.loads(out.read_text())["runs"]
