"""sweep: section expands into the product of scenarios."""

from benchctl.experiments.positioning import SweepConfig, plan, scenarios
from benchctl.protocol import load_protocol


def test_sweep_product():
    m = load_protocol("protocols/positioning_5m.yaml").model
    sw = SweepConfig(
        tube_length_m=[0.7, 5.0],
        supply_bar=[3.0, 4.0],
        prony_brake=[{"static_mNm": 7.32, "kinetic_mNm": 5.37}, {"static_mNm": 12, "kinetic_mNm": 9}],
        controller=[{"kind": "pid", "kp_V_per_deg": 0.1}, {"kind": "brake"}],
    )
    sc = scenarios(m.model_copy(update={"sweep": sw}))
    assert len(sc) == 16
    names = [n for n, _ in sc]
    assert names[0] == "L0p7m-3bar-prony7p32-pid" and names[-1] == "L5m-4bar-prony12-brake"
    _, s = sc[-1]
    assert s.bench.tubes.inlet_a_m == s.bench.tubes.exhaust_m == 5.0
    assert s.bench.supply_bar == 4.0 and s.bench.prony_brake.static_mNm == 12
    assert s.controller.kind == "brake" and s.sweep is None
    assert plan(s).setup.tube_a_m == 5.0


def test_no_sweep_is_one_scenario():
    m = load_protocol("protocols/positioning_5m.yaml").model
    assert [n for n, _ in scenarios(m)] == [m.name]


def test_variations_change_only_their_keys():
    """One-at-a-time benches: each variation is the protocol's bench with the keys it names changed."""
    m = load_protocol("protocols/robustness_5m.yaml").model
    sc = dict(scenarios(m))
    assert len(sc) == 17 * 4
    base = sc["thesis-brake_learn"].bench
    assert base.effects == {} and base.tubes.exhaust_m == 5.0 and base.supply_bar == 4.0
    assert sc["valve_deadband-pid"].bench.effects == {"valve_deadband": {}}
    assert sc["brake_delay_x2-brake"].bench.effects == {"brake_delay": {}}
    assert sc["supply_3bar-brake"].bench.supply_bar == 3.0 and sc["supply_3bar-brake"].bench.effects == {}
    t = sc["tubes_0p7m-brake"].bench.tubes
    assert (t.inlet_a_m, t.inlet_b_m, t.exhaust_m) == (0.7, 0.7, 0.7)
    assert sc["prony_minus20-brake"].bench.prony_brake.static_mNm == 5.856
    assert sc["thesis-brake_learn"].controller.learn_delay and not sc["thesis-brake"].controller.learn_delay
    assert plan(sc["brake_delay_x2-brake"]).setup.effects == {"brake_delay": {}}


def test_sweep_labels_are_checked(tmp_path):
    import pytest

    from benchctl.protocol import ProtocolError

    for bad, why in (
        (["--set", "sweep.controller_names=[a, b]"], "4 controllers"),
        (["--set", "sweep.variations=[{name: x}, {name: x}]"], "x repeated"),
        (["--set", "sweep.variations=[{name: x, effects: {valve_deadbnd: {}}}]"], "valve_deadband"),
    ):
        with pytest.raises(ProtocolError, match=why):
            load_protocol("protocols/robustness_5m.yaml", [bad[1]])


def test_small_campaign_writes_table_heat_map_and_report_section(tmp_path):
    """A 2-bench x 2-controller campaign of 2 trials each: one run folder per scenario, the table with
    Wilson intervals, median / p90 time to tolerance and p95 final error, the heat map, and the
    report's campaign section; exit 1, because the brake controller never opens through the dead band
    and that scenario misses the protocol's 99 % acceptance."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    ctrl = (
        "[{kind: brake, tolerance_deg: 0.5, settle_ms: 20}, {kind: brake, tolerance_deg: 0.5, settle_ms: 20, "
        "learn_delay: true, stall_ms: 50, stall_ramp_V_per_s: 2.0, still_ms: 3}]"
    )
    argv = [
        sys.executable,
        "-c",
        "from benchctl.cli import main; main()",
        "campaign",
        "protocols/robustness_5m.yaml",
        "--out",
        str(tmp_path),
        "--set",
        "trials.count=2",
        "--set",
        "trials.timeout_s=2",
        "--set",
        "positioning.within_s=2",
        "--set",
        "sweep.variations=[{name: thesis}, {name: valve_deadband, effects: {valve_deadband: {}}}]",
        "--set",
        "sweep.controller_names=[brake, brake_learn]",
        "--set",
        f"sweep.controller={ctrl}",
    ]
    r = subprocess.run(argv, cwd=root, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    (camp,) = [p for p in tmp_path.iterdir() if p.name.endswith("-campaign")]
    rows = json.loads((camp / "campaign.json").read_text())["scenarios"]
    assert [(x["bench_label"], x["controller_label"]) for x in rows] == [
        ("thesis", "brake"),
        ("thesis", "brake_learn"),
        ("valve_deadband", "brake"),
        ("valve_deadband", "brake_learn"),
    ]
    for x in rows:
        assert x["n"] == 2 and len(x["ci95"]) == 2 and x["ci95"][0] <= x["success_rate"] <= x["ci95"][1]
        assert "median_s" in x and "p90_s" in x and x["final_error_p95_deg"] is not None
        assert (camp / x["run"] / "results.json").is_file()
    # the brake controller tuned on the thesis model never opens through the dead band
    assert rows[2]["successes"] == 0 and rows[2]["final_error_p95_deg"] > 5
    assert rows[2]["acceptance_passed"] is False and all(x["status"] == "complete" for x in rows)
    assert (camp / "heatmap.png").stat().st_size > 1000
    md = (camp / "campaign.md").read_text()
    assert "| valve_deadband | brake_learn |" in md and "Wilson 95 %" in md and "final error p95 deg" in md
    out = tmp_path / "report.md"
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            "from benchctl.cli import main; main()",
            "report",
            str(camp),
            "--format",
            "md",
            "--out",
            str(out),
        ],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    text = out.read_text()
    assert f"## Campaign {camp.name}" in text and "heatmap.png" in text


def test_two_campaigns_started_in_the_same_second_get_a_folder_each(tmp_path, monkeypatch):
    import time

    from typer.testing import CliRunner

    from benchctl.cli import app

    monkeypatch.setattr(time, "strftime", lambda fmt, *a: "20261224-120000")
    args = [
        "campaign",
        "protocols/robustness_5m.yaml",
        "--out",
        str(tmp_path),
        "--workers",
        "1",
        "--set",
        "trials.count=1",
        "--set",
        "trials.timeout_s=1",
        "--set",
        "positioning.within_s=1",
        "--set",
        "sweep.variations=[{name: thesis}]",
        "--set",
        "sweep.controller_names=[brake]",
        "--set",
        "sweep.controller=[{kind: brake}]",
        "--set",
        "acceptance.min_success_rate=0",
    ]
    for _ in range(2):
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 0, r.output
    names = sorted(p.name for p in tmp_path.iterdir() if p.is_dir())
    assert names == ["20261224-120000-robustness_5m-2-campaign", "20261224-120000-robustness_5m-campaign"]


def test_an_interrupted_scenario_stops_the_campaign_with_exit_3_and_keeps_what_ran(tmp_path, monkeypatch):
    """Ctrl-C (or a rig fault) in one scenario ends the campaign there: the scenarios not yet run would
    otherwise run unattended after the operator asked to stop. The table keeps the scenarios recorded
    and says the campaign is incomplete."""
    import json

    from typer.testing import CliRunner

    import benchctl.runner as runner
    from benchctl.cli import app

    real = runner.execute
    calls = []

    def interrupted_first(*a, **kw):
        out = real(*a, **kw)
        calls.append(out.run_dir)
        if len(calls) == 1:
            out.status, out.reason = "aborted", "interrupted (SIGINT)"
        return out

    monkeypatch.setattr(runner, "execute", interrupted_first)
    args = [
        "campaign",
        "protocols/robustness_5m.yaml",
        "--out",
        str(tmp_path),
        "--workers",
        "1",
        "--set",
        "trials.count=1",
        "--set",
        "trials.timeout_s=1",
        "--set",
        "positioning.within_s=1",
        "--set",
        "sweep.variations=[{name: thesis}, {name: supply_droop, effects: {supply_droop: {}}}]",
        "--set",
        "sweep.controller_names=[brake]",
        "--set",
        "sweep.controller=[{kind: brake}]",
        "--set",
        "acceptance.min_success_rate=0",
    ]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 3, r.output
    assert len(calls) == 1
    (camp,) = [p for p in tmp_path.iterdir() if p.name.endswith("-campaign")]
    summary = json.loads((camp / "campaign.json").read_text())
    assert summary["status"] == "incomplete" and summary["scenarios_planned"] == 2
    assert [x["bench_label"] for x in summary["scenarios"]] == ["thesis"]
    assert "Incomplete" in (camp / "campaign.md").read_text()
