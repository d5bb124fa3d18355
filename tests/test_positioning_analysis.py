"""Positioning analysis: what counts as 'within tolerance', and the run's statistics.

Trajectories are synthetic (exponential approach, under-damped overshoot,
sustained oscillation) so the expected metrics are known in closed form.
"""

from __future__ import annotations

import json
import math
import sys
import types
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis import experiments
from analysis.experiments import positioning
from analysis.experiments.positioning import trial_metrics

DT = 1e-3
TOL = math.radians(0.5)


def tgrid(T=10.0):
    return np.arange(int(round(T / DT))) * DT


def exp_approach(move_deg, tau, T=10.0, ref_deg=0.0):
    """First-order approach to the set-point from ``ref - move``."""
    t = tgrid(T)
    ref = math.radians(ref_deg)
    phi = ref - math.radians(move_deg) * np.exp(-t / tau)
    return t, phi, np.full_like(t, ref)


def underdamped(move_deg, zeta, wn, T=10.0):
    t = tgrid(T)
    wd = wn * math.sqrt(1 - zeta**2)
    e = math.radians(move_deg) * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    return t, -e, np.zeros_like(t)  # phi_ref = 0, phi = -e


# ------------------------------------------------------------------ one trial


def test_trial_that_enters_tolerance_and_stays_counts_as_success():
    # 30 deg move, tau 0.5 s: |e| = 30 exp(-t/tau) <= 0.5 at t = tau ln 60 = 2.047 s
    t, phi, ref = exp_approach(30.0, 0.5)
    m = trial_metrics(t, phi, ref, TOL, within_s=10.0)
    assert m["success"] is True
    assert m["t_first_in_s"] == pytest.approx(0.5 * math.log(60), abs=2 * DT)
    assert m["t_settle_s"] == m["t_first_in_s"]
    assert m["move_deg"] == pytest.approx(30.0)
    assert m["final_error_deg"] == pytest.approx(30 * math.exp(-9.999 / 0.5), abs=1e-9)
    assert m["overshoot_deg"] == 0.0  # a first-order approach never crosses


def test_trial_settling_after_the_deadline_is_not_a_success():
    # 5 m tubes are slow: tau 3 s settles at 3 ln 60 = 12.3 s > within 10 s
    t, phi, ref = exp_approach(30.0, 3.0, T=20.0)
    m = trial_metrics(t, phi, ref, TOL, within_s=10.0)
    assert m["t_settle_s"] == pytest.approx(3 * math.log(60), abs=2 * DT)
    assert m["success"] is False


def test_trial_that_leaves_tolerance_again_is_settled_at_the_last_entry():
    # in at 1 s, a valve kick pushes it out from 3.0 s to 3.5 s, back in for good at 3.5 s
    t = tgrid(6.0)
    e_deg = np.where(t < 1.0, 10.0, 0.1)
    e_deg = np.where((t >= 3.0) & (t < 3.5), 2.0, e_deg)
    m = trial_metrics(t, -np.radians(e_deg), np.zeros_like(t), TOL, within_s=5.0)
    assert m["t_first_in_s"] == pytest.approx(1.0)
    assert m["t_settle_s"] == pytest.approx(3.5)
    assert m["success"] is True
    assert trial_metrics(t, -np.radians(e_deg), np.zeros_like(t), TOL, within_s=3.2)["success"] is False


def test_trial_ending_outside_tolerance_has_no_settling_time():
    t = tgrid(4.0)
    e_deg = np.where(t < 3.9, 0.1, 0.8)  # inside most of the time, out at the end
    m = trial_metrics(t, -np.radians(e_deg), np.zeros_like(t), TOL, within_s=10.0)
    assert m["t_first_in_s"] == 0.0
    assert math.isnan(m["t_settle_s"])
    assert m["success"] is False
    assert m["final_error_deg"] == pytest.approx(0.8)
    assert m["final_error_signed_deg"] == pytest.approx(0.8)


def test_sustained_oscillation_around_setpoint_never_settles():
    # limit cycle of the on/off directional valves: +-2 deg around the set-point
    t = tgrid(10.0)
    phi = np.radians(2.0) * np.sin(2 * np.pi * 1.0 * t + 0.3)
    m = trial_metrics(t, phi, np.zeros_like(t), TOL, within_s=10.0)
    assert m["t_first_in_s"] < 1.0
    assert math.isnan(m["t_settle_s"])
    assert m["success"] is False


@pytest.mark.parametrize("move_deg", [20.0, -20.0])
def test_overshoot_measured_past_setpoint_in_move_direction(move_deg):
    # second-order step response: peak overshoot = move * exp(-zeta pi / sqrt(1 - zeta^2))
    zeta, wn = 0.3, 6.0
    t, phi, ref = underdamped(move_deg, zeta, wn)
    m = trial_metrics(t, phi, ref, TOL, within_s=10.0)
    expected = abs(move_deg) * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m["overshoot_deg"] == pytest.approx(expected, rel=1e-3)
    assert m["move_deg"] == pytest.approx(move_deg)
    assert m["success"] is True


def test_falling_short_of_setpoint_is_not_overshoot():
    # a Prony brake stalls the shaft 1 deg before the set-point: under-shoot, not overshoot
    t, phi, ref = exp_approach(20.0, 0.3)
    phi = np.minimum(phi, ref - np.radians(1.0))  # approach from below, stuck short
    m = trial_metrics(t, phi, ref, TOL, within_s=10.0)
    assert m["overshoot_deg"] == 0.0
    assert m["final_error_deg"] == pytest.approx(1.0)
    assert m["success"] is False


def test_setpoint_is_the_value_at_the_first_sample():
    t, phi, _ = exp_approach(10.0, 0.2, T=2.0)
    ref = np.zeros_like(t)
    ref[1:] = 0.0  # the set-point may only change at t = 0
    m = trial_metrics(t, phi, ref, TOL, within_s=2.0)
    m_scalar = trial_metrics(t, phi, 0.0, TOL, within_s=2.0)
    assert m == m_scalar


def test_encoder_count_exactly_on_tolerance_edge_counts_as_inside():
    # 0.18 deg per count: 0.54 deg = 3 counts; a tolerance of exactly 3 counts must accept it
    count = 2 * math.pi / 2000
    t = tgrid(1.0)
    phi = np.full_like(t, 3 * count)
    assert trial_metrics(t, phi, np.zeros_like(t), 3 * count, within_s=1.0)["success"] is True


def test_trial_metrics_rejects_empty_or_mismatched_arrays():
    with pytest.raises(ValueError):
        trial_metrics([], [], [], TOL, 1.0)
    with pytest.raises(ValueError):
        trial_metrics([0, 1], [0.0], [0.0], TOL, 1.0)


@given(
    move=st.floats(-90, 90).filter(lambda m: abs(m) > 0.01),
    tau=st.floats(0.05, 5),
    zeta=st.floats(0.05, 2.0),
    noise=st.floats(0, 1.0),
    seed=st.integers(0, 2**16),
)
@settings(max_examples=60, deadline=None)
def test_metrics_are_consistent_for_any_trajectory(move, tau, zeta, noise, seed):
    rng = np.random.default_rng(seed)
    t = tgrid(3.0)
    if zeta < 1:
        _, phi, ref = underdamped(move, zeta, 3.0 / tau, T=3.0)
    else:
        _, phi, ref = exp_approach(move, tau, T=3.0)
    phi = phi + np.radians(noise) * rng.standard_normal(t.size) * np.exp(-t)
    m = trial_metrics(t, phi, ref, TOL, within_s=2.0)
    assert m["overshoot_deg"] >= 0.0
    assert m["final_error_deg"] == pytest.approx(abs(m["final_error_signed_deg"]))
    if not math.isnan(m["t_settle_s"]):
        assert m["t_first_in_s"] <= m["t_settle_s"]
        assert m["final_error_deg"] <= 0.5 + 1e-6
    if m["success"]:
        assert m["t_settle_s"] <= 2.0


# ------------------------------------------------------------------ a run


@dataclass
class FakeRun:
    path: Path
    manifest: dict
    samples: pd.DataFrame
    events: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=["trial", "t", "kind", "detail"]))
    recovered: bool = False


def protocol(count=10, timeout_s=10.0, tol_deg=0.5, within_s=10.0, **acceptance):
    acc = {"min_success_rate": 0.9, "max_time_to_tolerance_p90_s": None, "max_final_error_p95_deg": None}
    acc.update(acceptance)
    return {
        "name": "positioning-test",
        "experiment": "positioning",
        "seed": 1,
        "bench": {"supply_bar": 6.0},
        "controller": {"kind": "pid"},
        "trials": {
            "count": count,
            "start": "random",
            "move_deg": {"min": 10, "max": 90},
            "direction": "random",
            "timeout_s": timeout_s,
        },
        "positioning": {"tolerance_deg": tol_deg, "within_s": within_s},
        "acceptance": acc,
    }


def make_run(tmp_path, trajectories, proto, status="complete"):
    frames = []
    for i, (t, phi, ref) in enumerate(trajectories):
        frames.append(
            pd.DataFrame(
                {
                    "trial": i,
                    "t": t,
                    "phi": phi,
                    "phi_ref": ref,
                    "u_prop": 5.0 + np.clip(ref - phi, -5, 5),
                    "dir": np.sign(ref - phi),
                    "brake": 0,
                }
            )
        )
    samples = (
        pd.concat(frames, ignore_index=True)
        if frames
        else pd.DataFrame(columns=["trial", "t", "phi", "phi_ref", "u_prop", "dir", "brake"])
    )
    return FakeRun(tmp_path, {"protocol": proto, "status": status, "backend": "sim", "seed": 1}, samples)


def good(i):
    return exp_approach(20.0 + i, 0.4, T=10.0)


def stalled(i):
    t, phi, ref = exp_approach(20.0 + i, 0.4, T=10.0)
    return t, np.minimum(phi, ref - np.radians(2.0)), ref


def test_acceptance_fails_when_success_rate_below_minimum(tmp_path):
    run = make_run(tmp_path, [good(i) for i in range(8)] + [stalled(i) for i in range(2)], protocol())
    res = positioning.analyse(run, figures=False)["results"]
    assert res["successes"] == 8 and res["trials"] == 10
    assert res["success_rate"] == pytest.approx(0.8)
    assert res["acceptance"]["passed"] is False
    (crit,) = res["acceptance"]["criteria"]
    assert crit == {"name": "success_rate", "value": 0.8, "op": ">=", "threshold": 0.9, "passed": False}


def test_acceptance_passes_when_every_criterion_is_met_and_none_thresholds_are_skipped(tmp_path):
    run = make_run(
        tmp_path, [good(i) for i in range(10)], protocol(max_time_to_tolerance_p90_s=5.0, max_final_error_p95_deg=0.5)
    )
    res = positioning.analyse(run, figures=False)["results"]
    names = [c["name"] for c in res["acceptance"]["criteria"]]
    assert names == ["success_rate", "time_to_tolerance_p90_s", "final_error_p95_deg"]
    assert res["acceptance"]["passed"] is True
    run = make_run(tmp_path, [good(i) for i in range(10)], protocol(max_time_to_tolerance_p90_s=1.0))
    res = positioning.analyse(run, figures=False)["results"]
    assert res["acceptance"]["passed"] is False  # settling takes ~ 0.4 ln(40) = 1.5 s


def test_incomplete_trial_excluded_from_success_rate(tmp_path):
    # the run was aborted 3 s into trial 5 (of 10 s): that trial cannot be judged
    t, phi, ref = good(5)
    cut = (t[:3000], phi[:3000], ref[:3000])
    run = make_run(tmp_path, [good(i) for i in range(5)] + [cut], protocol(count=10), status="aborted")
    out = positioning.analyse(run, figures=False)
    res, rows = out["results"], out["rows"]
    assert res["trials"] == 5 and res["trials_excluded"] == 1 and res["trials_recorded"] == 6
    assert res["success_rate"] == 1.0
    assert rows[-1]["complete"] is False and rows[-1]["success"] is None
    assert all(r["complete"] for r in rows[:-1])
    assert any("excluded" in n for n in res["notes"])
    assert any("6 of 10" in n for n in res["notes"])


def test_results_carry_wilson_interval_and_summary_statistics(tmp_path):
    run = make_run(tmp_path, [good(i) for i in range(9)] + [stalled(0)], protocol())
    res = positioning.analyse(run, figures=False)["results"]
    assert res["success_ci95"] == pytest.approx([0.59585, 0.98212], abs=1e-4)
    settle = [0.4 * math.log((20.0 + i) / 0.5) for i in range(9)]
    assert res["time_to_tolerance_s"]["median"] == pytest.approx(np.median(settle), abs=2 * DT)
    assert res["time_to_tolerance_s"]["p90"] == pytest.approx(np.quantile(settle, 0.9), abs=2 * DT)
    assert res["final_error_deg"]["max"] == pytest.approx(2.0)
    assert res["experiment"] == "positioning" and res["protocol"] == "positioning-test"
    assert res["tolerance_deg"] == 0.5 and res["within_s"] == 10.0
    assert "0.5" in res["thesis_reference"] and "90 %" in res["thesis_reference"]


def test_run_without_any_success_writes_null_not_nan(tmp_path):
    run = make_run(tmp_path, [stalled(i) for i in range(3)], protocol(max_time_to_tolerance_p90_s=10.0))
    out = positioning.analyse(run, figures=False)
    text = json.dumps(out["results"], allow_nan=False)  # strict JSON
    assert out["results"]["time_to_tolerance_s"]["median"] is None
    assert out["results"]["acceptance"]["passed"] is False
    json.dumps(out["rows"], allow_nan=False)
    assert "NaN" not in text


def test_run_with_no_trials_fails_acceptance_without_crashing(tmp_path):
    run = make_run(tmp_path, [], protocol(), status="aborted")
    res = positioning.analyse(run)["results"]
    assert res["trials"] == 0 and res["success_rate"] is None
    assert res["success_ci95"] == [0.0, 1.0]
    assert res["acceptance"]["passed"] is False


def test_rows_have_the_trials_csv_columns(tmp_path):
    run = make_run(tmp_path, [good(0), stalled(1)], protocol(count=2))
    rows = positioning.analyse(run, figures=False)["rows"]
    assert [r["trial"] for r in rows] == [0, 1]
    for col in (
        "trial",
        "move_deg",
        "final_error_deg",
        "t_first_in_s",
        "t_settle_s",
        "overshoot_deg",
        "success",
        "complete",
    ):
        assert col in rows[0]
    assert rows[0]["success"] is True and rows[1]["success"] is False


def test_figures_are_written_into_the_run_folder(tmp_path):
    run = make_run(tmp_path, [good(i) for i in range(3)] + [stalled(0)], protocol(count=4))
    figs = positioning.analyse(run)["figures"]
    assert figs == ["figures/trajectories.png", "figures/error_histogram.png", "figures/time_to_tolerance_cdf.png"]
    for f in figs:
        assert (tmp_path / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _on_every_save(monkeypatch, check):
    """Call ``check(fig, file name)`` on each figure the analysis saves, before it is written."""
    from analysis import figures

    save = figures.save

    def spy(fig, path):
        check(fig, Path(path).name)
        return save(fig, path)

    monkeypatch.setattr(figures, "save", spy)


def test_analysis_of_100_trials_of_10_s_judges_every_trial_and_plots_a_decimated_trace(tmp_path, monkeypatch):
    # 1e6 samples: every trial judged, the trajectories figure drawn from every PLOT_DECIMATION-th sample
    from matplotlib.collections import LineCollection

    rng = np.random.default_rng(0)
    trajs = [exp_approach(rng.uniform(-90, 90), rng.uniform(0.2, 4.0)) for _ in range(100)]
    run = make_run(tmp_path, trajs, protocol(count=100))
    drawn = {}
    _on_every_save(
        monkeypatch,
        lambda fig, name: drawn.__setitem__(
            name,
            [
                len(seg)
                for ax in fig.axes
                for c in ax.collections
                if isinstance(c, LineCollection)
                for seg in c.get_segments()
            ],
        ),
    )
    out = positioning.analyse(run)
    assert out["results"]["trials"] == 100
    n = len(trajs[0][0])
    assert drawn["trajectories.png"] and max(drawn["trajectories.png"]) <= n // positioning.PLOT_DECIMATION + 2


def test_the_figures_keep_every_label_inside_the_picture(tmp_path, monkeypatch):
    # the positioning figures use fixed margins (no layout pass): a tick label or axis label cut off at the
    # edge would go unnoticed in a report
    rng = np.random.default_rng(1)
    trajs = [exp_approach(rng.uniform(-300, 300), rng.uniform(0.2, 4.0)) for _ in range(40)] + [stalled(0)]
    run = make_run(tmp_path, trajs, protocol(count=41))
    checked = []

    def inside(fig, name):
        r = fig.canvas.get_renderer()
        fig.draw(r)
        # what is drawn (tick labels within the view, axis labels, titles, legends), in inches
        drawn, box = fig.get_tightbbox(r), fig.bbox_inches
        assert (
            box.x0 - 0.01 <= drawn.x0
            and drawn.x1 <= box.x1 + 0.01
            and box.y0 - 0.01 <= drawn.y0
            and drawn.y1 <= box.y1 + 0.01
        ), f"{name}: the drawing {drawn} reaches outside the figure {box}"
        checked.append(name)

    _on_every_save(monkeypatch, inside)
    positioning.analyse(run)
    assert checked == ["trajectories.png", "error_histogram.png", "time_to_tolerance_cdf.png"]


def test_analyse_and_write_hands_results_to_the_run_folder_writers(tmp_path, monkeypatch):
    calls = {}
    fake = types.ModuleType("analysis.runs")
    fake.write_results = lambda d, r: calls.setdefault("results", (d, r))
    fake.write_trials_csv = lambda d, rows: calls.setdefault("rows", (d, rows))
    monkeypatch.setitem(sys.modules, "analysis.runs", fake)
    run = make_run(tmp_path, [good(0)], protocol(count=1))
    out = positioning.analyse_and_write(run)
    assert calls["results"] == (tmp_path, out["results"])
    assert calls["rows"] == (tmp_path, out["rows"])


# ------------------------------------------------------------------ registry


def test_registry_finds_positioning_by_kind():
    assert experiments.get("positioning") is positioning
    assert "positioning" in experiments.kinds()
    with pytest.raises(KeyError, match="positioning"):
        experiments.get("no_such_kind")


def test_analysing_a_positioning_run_does_not_import_the_other_kinds():
    # the module named after the kind is imported alone: discovering every kind would import the system
    # identification (scipy.signal and its estimators) after every positioning run
    import subprocess

    code = (
        "import sys; from analysis import experiments as E; m = E.get('positioning'); "
        "print(m.KIND, 'analysis.experiments.identification' in sys.modules, 'analysis.ident' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["positioning", "False", "False"]


def test_new_experiment_kind_is_discovered_without_editing_the_registry(tmp_path, monkeypatch):
    (tmp_path / "zz_fake_kind.py").write_text("KIND = 'fake_kind'\ndef analyse(run):\n    return {'ok': 1}\n")
    (tmp_path / "zz_helper.py").write_text("X = 1\n")  # no KIND: not an experiment
    monkeypatch.setattr(experiments, "__path__", list(experiments.__path__) + [str(tmp_path)])
    monkeypatch.setattr(experiments, "_registry", None)
    try:
        assert experiments.get("fake_kind").analyse(None) == {"ok": 1}
        assert "zz_helper" not in experiments.kinds()
        run = types.SimpleNamespace(manifest={"protocol": {"experiment": "fake_kind"}})
        assert experiments.analyse(run) == {"ok": 1}
    finally:
        sys.modules.pop("analysis.experiments.zz_fake_kind", None)
        sys.modules.pop("analysis.experiments.zz_helper", None)
        experiments._registry = None
