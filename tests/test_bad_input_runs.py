"""Damaged run folders: each one is reported by file and skipped; it never breaks the other runs.

A run folder whose ``manifest.json`` is ``[]`` once made ``list``, ``show latest``,
``report latest`` and ``calibrate`` fail with ``AttributeError`` for the whole
runs/ folder; truncated, empty or binary manifests and a corrupt ``results.json``
crashed ``show`` and ``calibrate``. Now: ``list`` and ``latest`` skip such a
folder (``list`` says why on stderr), and a command pointed at it exits 2 naming
the damaged file.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from analysis.runs import DamagedRun, list_runs, load_run, resolve_run
from benchctl.cli import app

runner = CliRunner()

GOOD = "20261221-100009-good-000009"
DAMAGE = {
    "20261221-100001-list-000001": ("manifest.json", b"[]"),
    "20261221-100002-trunc-000002": ("manifest.json", b'{"run_id": "x", "sta'),
    "20261221-100003-empty-000003": ("manifest.json", b""),
    "20261221-100004-binary-000004": ("manifest.json", bytes(range(256))),
    "20261221-100005-notmcap-000005": ("run.mcap", b"this is not an MCAP file at all"),
}
#: newest of all: a damaged folder must not become 'latest'
NEWEST_DAMAGED = "20261221-100010-list-000010"


@pytest.fixture
def runs(tmp_path) -> Path:
    good = tmp_path / GOOD
    good.mkdir()
    (good / "manifest.json").write_text(
        json.dumps({"run_id": GOOD, "status": "complete", "backend": "sim", "protocol": {"experiment": "positioning"}})
    )
    for name, (fname, content) in DAMAGE.items():
        d = tmp_path / name
        d.mkdir()
        if fname != "manifest.json":
            (d / "manifest.json").write_text(json.dumps({"run_id": name, "status": "complete"}))
        (d / fname).write_bytes(content)
    d = tmp_path / NEWEST_DAMAGED
    d.mkdir()
    (d / "manifest.json").write_text("[]")
    return tmp_path


def test_list_runs_skips_damaged_folders_and_reports_each(runs):
    damaged: list = []
    assert [d.name for d in list_runs(runs, damaged)] == [GOOD]
    assert sorted(d.name for d, _ in damaged) == sorted([*DAMAGE, NEWEST_DAMAGED])
    for d, problem in damaged:
        assert problem.startswith(str(d / DAMAGE.get(d.name, ("manifest.json",))[0]) + ":")


def test_latest_is_the_newest_readable_run(runs):
    assert resolve_run("latest", runs).name == GOOD


def test_list_prints_every_run_id_whole_and_names_each_damaged_file(runs):
    res = runner.invoke(app, ["list", "--runs", str(runs)])
    assert res.exit_code == 0, res.output
    assert GOOD in res.output  # the whole id, not '20261221-100…'
    for name in DAMAGE:
        assert f"(run folder {name} skipped)" in res.output


def test_list_as_json(runs):
    res = runner.invoke(app, ["list", "--runs", str(runs), "--format", "json"])
    doc = json.loads(res.stdout[res.stdout.index("{") :])
    assert [r["run"] for r in doc["runs"]] == [GOOD]
    assert len(doc["damaged"]) == len(DAMAGE) + 1


@pytest.mark.parametrize("command", ["show", "report", "calibrate", "identify"])
@pytest.mark.parametrize("name", sorted(DAMAGE))
def test_a_command_on_a_damaged_run_exits_2_naming_the_file(runs, command, name):
    res = runner.invoke(app, [command, name, "--runs", str(runs)])
    assert res.exit_code == 2, (res.exit_code, res.output[-1500:])
    assert str(runs / name / DAMAGE[name][0]) in res.output
    assert "Traceback" not in res.output


def test_show_names_a_corrupt_results_json(runs):
    (runs / GOOD / "results.json").write_text('{"success_rate": 0.9, ')
    res = runner.invoke(app, ["show", GOOD, "--runs", str(runs)])
    assert res.exit_code == 2 and f"{runs / GOOD / 'results.json'}:1:" in res.output


def test_load_run_names_the_damaged_file(runs):
    name = "20261221-100005-notmcap-000005"
    with pytest.raises(DamagedRun, match="run.mcap: not an MCAP file|is not an MCAP file"):
        load_run(runs / name)


def test_a_report_of_a_campaign_folder_without_scenarios_exits_2(tmp_path):
    camp = tmp_path / "20261224-120000-x-campaign"
    camp.mkdir()
    (camp / "campaign.json").write_text('{"scenarios": []}')
    r = runner.invoke(app, ["report", str(camp), "--format", "md"])
    assert r.exit_code == 2 and "without any scenario run folder" in r.output
