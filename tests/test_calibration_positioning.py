"""Full-bench calibration of a closed-loop positioning campaign (`benchctl run positioning_0.7m`, then
`benchctl calibrate`): each trial moves for a few hundred milliseconds and then holds for seconds, so
most of the record is still. The calibration must find the moves, must not read the valve switches of
the controller as a mechanical effect, and must still name an effect that is in the data."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from analysis.calibration import calibrate
from analysis.calibration.bench import pick_windows, turning
from analysis.calibration.data import _plan_of, prepare
from analysis.calibration.full_bench import FullBenchProblem
from analysis.runs import load_run
from benchctl.backends.sim import trial_setup
from benchctl.cli import app
from benchctl.plan import ClosedLoopTrials

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def _campaign(out: Path, *sets: str, protocol: str = "positioning_0.7m.yaml"):
    args = ["run", str(ROOT / "protocols" / protocol), "--out", str(out), "--quiet", "--workers", "1"]
    for s in sets:
        args += ["--set", s]
    res = runner.invoke(app, args)
    assert res.exit_code in (0, 1), res.output
    (d,) = [p for p in out.iterdir() if p.is_dir()]
    return load_run(d)


def _turning(bd, starts, length=200):
    return int(turning(bd.phi, starts, length).sum())


def test_a_campaign_of_short_moves_and_long_holds_keeps_the_moves_in_both_parts(tmp_path):
    # 50 trials of 10 s, each a 0.3-0.5 s move: an even pick of 24 validation windows out of 850 used to
    # land on holds only ("the shaft turns in only 0 of the 25 validation windows")
    run = _campaign(tmp_path, "trials.count=50")
    pb = FullBenchProblem(prepare(run))
    bd = pb.pneu.bd
    assert _turning(bd, bd.est.start) >= 10
    assert _turning(bd, bd.val.start) >= 10


def test_an_even_pick_that_is_mostly_still_gives_way_to_the_turning_windows():
    starts = np.arange(0, 100_000, 200)
    turning = (starts % 10_000) < 400  # two windows in fifty turn
    w = pick_windows(starts, turning, 24)
    assert len(w) == 24 and np.all(np.diff(w) > 0)
    assert int(((w % 10_000) < 400).sum()) == 18  # three quarters of the budget
    # an excitation that turns most of the time keeps the plain even pick
    busy = (starts % 10_000) >= 1000
    assert np.array_equal(
        pick_windows(starts, busy, 24), starts[np.round(np.linspace(0, len(starts) - 1, 24)).astype(int)]
    )


def test_the_controllers_valve_switches_are_not_read_as_a_coupling_play(tmp_path):
    # the pressures that drive the shaft windows must not be smoothed across the valve switches: smoothed, the
    # predicted torque rises a few milliseconds early, and a 0.2 deg backlash "explains" it (dBIC -164)
    run = _campaign(tmp_path, "trials.count=12", "bench.prony_brake.trial_scatter_rel=0")
    r = calibrate(run, ["backlash", "torque_offset", "coulomb_friction"], write=False, max_rounds=1)
    assert r["added"] == []


def test_the_brakes_trial_to_trial_scatter_is_not_read_as_a_coupling_play(tmp_path):
    # each trial meets the Prony brake at its own friction level (8 % 1 sigma): one window whose trial
    # grips harder fitted a 0.27 deg backlash better (dBIC -14), no other window changed
    run = _campaign(tmp_path, "trials.count=12")
    r = calibrate(run, ["backlash", "torque_offset", "coulomb_friction"], write=False, max_rounds=1)
    assert r["added"] == []


class _Judged(FullBenchProblem):
    """The per-window and estimation tests of :meth:`FullBenchProblem.consistent` on given costs."""

    def __init__(self):
        self.split = False

    def window_costs(self, fr, effect, scale):
        return fr["windows"]

    def estimation_cost(self, fr, effect):
        return fr["est"]


def test_an_effect_must_improve_several_windows_and_fit_its_own_data_better():
    p, base = _Judged(), {"windows": np.ones(12), "est": 1.0}
    good = {"windows": np.r_[np.full(8, 0.5), np.ones(4)], "est": 0.8}
    assert p.consistent(good, base, "transport_delay", {})["consistent"]
    # better on the validation windows, worse on the data it was fitted to: a worse optimum, and luck
    worse_fit = {**good, "est": 1.2}
    v = p.consistent(worse_fit, base, "transport_delay", {})
    assert not v["consistent"] and v["fits_estimation"] is False
    # a fit of its own data hardly better (1 %): a refit that suits the validation part by chance
    v = p.consistent({**good, "est": 0.99}, base, "transport_delay", {})
    assert not v["consistent"] and v["fits_estimation"] is False
    # one lucky window, the others unchanged
    one = {"windows": np.r_[0.1, np.ones(11)], "est": 0.8}
    v = p.consistent(one, base, "transport_delay", {})
    assert v["windows_better"] == 1 and not v["consistent"]


def test_vane_leakage_in_a_positioning_campaign_is_named_and_lowers_the_error(tmp_path):
    run = _campaign(tmp_path, "trials.count=12", 'bench.effects={"vane_leakage": {}}')
    r = calibrate(run, ["vane_leakage", "valve_deadband", "coulomb_friction"], write=False, max_rounds=1)
    assert r["diagnosis"][0]["effect"] == "vane_leakage"
    assert r["added"] == ["vane_leakage"]
    assert r["improvement_pct"] > 20
    g = r["final"]["effects"]["vane_leakage"]["conductance_kg_s_Pa"]["value"]
    assert g == pytest.approx(2e-10, rel=0.1)  # the library's default


def _true_brake_levels(run, prep, pb, part="est"):
    """Each trial's Prony brake factor (the trials with shaft windows in ``part``) as the simulator drew it
    from the trial's seed."""
    seeds = {
        t.index: t.seed for st in _plan_of(run.manifest).steps if isinstance(st, ClosedLoopTrials) for t in st.trials
    }
    first_of = dict(zip(np.unique(pb.bd.seg_first), (int(g["trial"].iloc[0]) for g in prep.trials)))
    trials = [first_of[f] for f in np.unique(pb.bd.seg_first[pb.sh[part][0]])]
    return np.array([trial_setup(prep.setup, seeds[t]).prony_static_Nm / prep.setup.prony_static_Nm for t in trials])


def test_each_trials_brake_level_is_fitted_so_f_is_the_motors_dry_friction(tmp_path):
    # the trials whose brake grips harder stick and slip more often and give more shaft windows: one brake
    # level for all of them read the excess as motor friction (16 trials of positioning_5m: f 1.41 mN m,
    # true 1.0); each trial's level fitted as a random effect leaves the estimation trials' mean deviation
    run = _campaign(tmp_path, "trials.count=16", protocol="positioning_5m.yaml")
    prep = prepare(run)
    pb = FullBenchProblem(prep)
    assert pb.n_re >= 8 and any("its own brake level" in n for n in prep.notes)
    f_true = pb.model.thesis()[0]
    th, _, _, u = pb._shaft_fit((), pb._shaft_cands((), None))
    levels, true = 1.0 + pb.scatter * u, _true_brake_levels(run, prep, pb)
    assert np.corrcoef(levels, true)[0, 1] > 0.9
    assert abs(levels.mean() - 1.0) < 1e-12  # centred: the set-up's level is the estimation trials' mean
    one = FullBenchProblem(dataclasses.replace(prep, brake_scatter_rel=0.0))
    assert one.n_re == 0
    th1, _, _, _ = one._shaft_fit((), one._shaft_cands((), None))
    # what f may keep: the estimation trials' mean deviation, on the static friction, plus a little
    allowed = abs(true.mean() - 1.0) * prep.setup.prony_static_Nm + 0.1 * f_true
    assert abs(th[0] - f_true) < allowed
    assert abs(th1[0] - f_true) > max(allowed, 2 * abs(th[0] - f_true))
    # the validation trials' levels are fitted with the model held: the scatter leaves the validation score
    parts = {k: {} for k in ("resid_val", "resid_score", "y_val", "resid_val_full", "resid_est_full")}
    pb._shaft_parts(parts, (), th, u)
    v = 1.0 + pb.scatter * parts["brake_v"]
    assert np.corrcoef(v, _true_brake_levels(run, prep, pb, "val"))[0, 1] > 0.9
    held = pb.shaft_error(th, (), "val")[0]
    # (16 trials: 0.17 against 0.35 rad)
    assert np.sqrt(np.mean(parts["resid_val"]["phi_shaft"] ** 2)) < 0.7 * np.sqrt(np.mean(held**2))
