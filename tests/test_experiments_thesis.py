"""Thesis identification experiments: protocol validation and end-to-end runs on reduced sizes.

Each end-to-end test runs a protocol through plan → sim backend → recorder →
analysis, as ``benchctl run`` does, and asserts the physics of the result.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from analysis import targets
from analysis.experiments import get as get_analysis
from analysis.runs import load_run
from benchctl import experiments
from benchctl.protocol import ProtocolError, load_protocol
from benchctl.runner import execute

ROOT = Path(__file__).resolve().parents[1]
PROTOCOLS = ROOT / "protocols"
KINDS = ("torque_angle", "torque_speed", "tube_fill", "exhaust_downstream")


def _record(tmp_path, name, overrides=()):
    lp = load_protocol(PROTOCOLS / f"{name}.yaml", overrides)
    plan = experiments.get(lp.model.experiment).plan(lp.model)
    out = execute(
        plan,
        protocol=lp.model.model_dump(mode="json"),
        protocol_path=str(lp.path),
        backend="sim",
        runs_root=tmp_path,
        seed=lp.model.seed,
    )
    assert out.status == "complete", out.reason
    return load_run(out.run_dir)


def _run(tmp_path, name, overrides=()):
    run = _record(tmp_path, name, overrides)
    return get_analysis(run.manifest["protocol"]["experiment"]).analyse(run)


def _every(run, k: int):
    """The run as if it had been logged at 1/k of its rate: every k-th sample of each trial."""
    s = run.samples
    return dataclasses.replace(run, samples=s[s.groupby("trial").cumcount() % k == 0].reset_index(drop=True))


@pytest.mark.parametrize("kind", KINDS)
def test_protocol_file_validates_and_kind_is_registered(kind):
    lp = load_protocol(PROTOCOLS / f"{kind}.yaml")
    assert lp.model.experiment == kind
    assert kind in experiments.kinds()
    plan = experiments.get(kind).plan(lp.model)
    assert plan.experiment == kind and plan.steps


def test_torque_angle_rejects_a_brake_below_stall_torque():
    with pytest.raises(ProtocolError) as e:
        load_protocol(
            PROTOCOLS / "torque_angle.yaml", ["bench.prony_brake.static_mNm=7.32", "bench.prony_brake.kinetic_mNm=5.37"]
        )
    assert "stall torque" in str(e.value)


def test_torque_speed_rejects_settings_not_loose_to_tight():
    with pytest.raises(ProtocolError) as e:
        load_protocol(PROTOCOLS / "torque_speed.yaml", ["torque_speed.brake_kinetic_mNm=[10, 5, 20]"])
    assert "loose to tight" in str(e.value)


def test_unknown_effect_is_reported_at_its_line_with_a_suggestion(tmp_path):
    text = (
        (PROTOCOLS / "tube_fill.yaml")
        .read_text()
        .replace("  effects: {}", "  effects:\n    vane_leakge: {conductance_kg_s_Pa: 1.0e-10}")
    )
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ProtocolError) as e:
        load_protocol(p)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "vane_leakge" in s)
    msg = str(e.value)
    assert f"bad.yaml:{line}:" in msg and "did you mean 'vane_leakage'" in msg


def test_unknown_effect_parameter_is_an_error():
    with pytest.raises(ProtocolError) as e:
        load_protocol(PROTOCOLS / "tube_fill.yaml", ["bench.effects.backlash.gap_dg=1.0"])
    assert "gap_deg" in str(e.value)


def test_torque_angle_finds_the_72_degree_period(tmp_path):
    out = _run(
        tmp_path,
        "torque_angle",
        ["torque_angle.dwell_ms=12", "torque_angle.settle_ms=4", "torque_angle.pressurise_ms=300"],
    )
    r = out["results"]
    assert r["period_deg"] == pytest.approx(72.0, abs=2.0)
    assert r["drop_spacing_deg"] == pytest.approx(72.0, abs=3.0)
    # stall torque: tens of mN m at 4 bar and above the Prony break-away of 7.32 mN m
    assert 7.32e-3 < r["torque_mean_Nm"] < 0.1
    assert r["torque_min_Nm"] < r["torque_mean_Nm"] < r["torque_max_Nm"]
    assert r["acceptance"]["passed"]
    assert all((Path(tmp_path).glob(f"*/{f}")) for f in out["figures"])


def test_torque_angle_windows_are_times_so_a_250_Hz_log_finds_the_same_steps(tmp_path):
    run = _record(
        tmp_path,
        "torque_angle",
        [
            "torque_angle.dwell_ms=12",
            "torque_angle.settle_ms=4",
            "torque_angle.pressurise_ms=300",
            "torque_angle.turns=0.5",
        ],
    )
    ana = get_analysis("torque_angle")
    full = ana.analyse(run, figures=False)["results"]
    slow = ana.analyse(_every(run, 4), figures=False)["results"]
    # a step averaged over its last 4 ms is one 250 Hz sample: the same steps, the same settled torque
    assert slow["n_angles"] == full["n_angles"] == 181
    assert slow["torque_mean_Nm"] == pytest.approx(full["torque_mean_Nm"], rel=0.03)


def test_tube_delay_grows_with_length_and_is_near_L_over_c_for_every_length(tmp_path):
    r = _run(tmp_path, "tube_fill", ["tube_fill.pressurise_ms=300", "tube_fill.release_ms=150"])["results"]
    tubes = sorted(r["tubes"], key=lambda t: t["length_m"])
    assert [t["length_m"] for t in tubes] == [1.0, 2.0, 5.0]
    d = [t["delay_ms"] for t in tubes]
    assert d == sorted(d) and d[0] < d[-1]
    for t in tubes:  # short tubes too: their fronts must not run ahead of L/c by more than 15 %
        assert t["delay_ms"] == pytest.approx(t["length_m"] / 343.2 * 1e3, rel=0.15), t
    assert tubes[-1]["t90_ms"] > tubes[0]["t90_ms"]  # longer tubes take longer to follow
    assert r["acceptance"]["passed"]
    rows = targets.compare("tube_fill", r)
    assert len(rows) == 3 and all(x["passed"] for x in rows), rows


def test_torque_speed_slope_is_negative_and_free_running_is_fast(tmp_path):
    out = _run(
        tmp_path,
        "torque_speed",
        [
            "torque_speed.supplies_bar=[4.0]",
            "torque_speed.brake_kinetic_mNm=[2.0, 20.0]",
            "torque_speed.repeats=2",
            "torque_speed.run_ms=1500",
            "torque_speed.average_ms=300",
            "free_running.supplies_MPa=[0.25]",
            "free_running.run_ms=1500",
            "free_running.average_ms=300",
        ],
    )
    r = out["results"]
    (fit,) = r["fits"]
    assert fit["slope"] < 0 and fit["n_points"] == 4
    assert 7.32e-3 < fit["stall_torque_Nm"] < 0.1
    (free,) = r["free_running"]
    # not yet at steady state after 1.5 s, but already running fast and consuming air
    assert free["speed_rpm"] > 10000 and free["air_NL_min"] > 15
    loaded = sorted(out["rows"][:4], key=lambda x: x["brake_nominal_mNm"])
    assert loaded[0]["speed_rpm"] > loaded[-1]["speed_rpm"]  # a tighter brake runs slower


def test_torque_speed_averages_the_same_time_window_at_any_sample_rate(tmp_path):
    run = _record(
        tmp_path,
        "torque_speed",
        [
            "torque_speed.supplies_bar=[4.0]",
            "torque_speed.brake_kinetic_mNm=[2.0, 20.0]",
            "torque_speed.repeats=1",
            "torque_speed.run_ms=1500",
            "torque_speed.average_ms=300",
            "free_running.supplies_MPa=[0.25]",
            "free_running.run_ms=1500",
            "free_running.average_ms=300",
        ],
    )
    ana = get_analysis("torque_speed")
    full = ana.analyse(run, figures=False)
    slow = ana.analyse(_every(run, 5), figures=False)  # 200 Hz: 300 ms are 60 samples, not 300
    for a, b in zip(full["rows"], slow["rows"]):
        assert b["speed_rpm"] == pytest.approx(a["speed_rpm"], rel=0.02)
    assert slow["results"]["free_running"][0]["speed_rpm"] == pytest.approx(
        full["results"]["free_running"][0]["speed_rpm"], rel=0.02
    )


def test_downstream_port_follows_the_exhaust_a_flow_driven_drop_above_it(tmp_path):
    r = _run(
        tmp_path,
        "exhaust_downstream",
        ["chirp.duration_s=1.5", "chirp.lead_in_s=0.5", "chirp.f0_Hz=1.0", "chirp.f1_Hz=5.0"],
    )["results"]
    assert r["coherence_mean"] > 0.9  # the two ports move together ...
    assert r["rms_difference_bar"] >= 0 and r["max_difference_bar"] >= r["rms_difference_bar"]
    # ... inlet B sits above the exhaust (the motor pumps air into it, which flows back through
    # the tube), but far below what a sealed downstream port would reach (eq. 3.8)
    assert 0 < r["downstream_excess_bar"] < r["sealed_port_excess_bar"]
    assert r["excess_fraction"] == pytest.approx(r["downstream_excess_bar"] / r["sealed_port_excess_bar"])
    assert 1.0 < r["land_compression_ratio"] < 3.0
    assert r["rms_difference_band_bar"] <= r["rms_difference_bar"]  # the vane pulsation is above the band
    assert r["pressures_equal"] == (r["excess_fraction"] <= 0.5 and r["coherence_mean"] >= 0.9)


def test_targets_table_reads_results():
    res = {"free_running": [{"supply_MPa": 0.25, "speed_rpm": 21000.0, "air_NL_min": 30.0}]}
    rows = {x["figure"]: x for x in targets.compare("torque_speed", res)}
    assert rows["free-running speed at 0.25 MPa"]["passed"]
    assert not rows["air consumption at 0.25 MPa"]["passed"]
    assert rows["free-running speed at 0.4 MPa"]["simulated"] is None
    assert math.isclose(targets.TARGETS[-1]["target"], 14.57, abs_tol=0.05)
