"""Trial-to-trial scatter of the Prony brake on the simulator (what sets the 5 m PID success rate).

Each independent positioning trial meets the brake at its own friction level (the plates'
normal force is not the same at every stop), drawn from the trial's seed, so the
figures do not depend on batching and the sensor-noise stream is untouched.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from benchctl.backends.sim import simulate_trials, trial_setup
from benchctl.experiments import positioning as P
from benchctl.experiments.torque_speed import TorqueSpeedSettings
from benchctl.plan import BenchSetup
from benchctl.protocol import load_protocol
from benchctl.protocol.common import PRONY_TRIAL_SCATTER_REL
from benchctl.sim.gas import P_ATM

BASE = BenchSetup(4e5 + P_ATM, 5.0, 5.0, 5.0, 2.5e-3, 7.32e-3, 5.37e-3, prony_scatter_rel=0.08)


def test_each_trial_meets_its_own_brake_friction_with_the_stated_spread():
    f_s = np.array([trial_setup(BASE, seed).prony_static_Nm for seed in range(4000)]) / BASE.prony_static_Nm
    f_k = np.array([trial_setup(BASE, seed).prony_kinetic_Nm for seed in range(4000)]) / BASE.prony_kinetic_Nm
    assert f_s.mean() == pytest.approx(1.0, abs=0.005)
    assert f_s.std() == pytest.approx(0.08, rel=0.06)
    np.testing.assert_allclose(f_s, f_k)  # one normal force: static and kinetic scale together
    assert trial_setup(BASE, 7) == trial_setup(BASE, 7)  # the trial's seed fixes its bench
    assert trial_setup(BASE, 7) != trial_setup(BASE, 8)


def test_without_scatter_every_trial_meets_the_nominal_brake():
    s = dataclasses.replace(BASE, prony_scatter_rel=0.0)
    assert all(trial_setup(s, seed) is s for seed in range(20))


def test_protocols_carry_the_same_scatter_estimate_as_the_torque_speed_repeats():
    m = load_protocol("protocols/positioning_5m.yaml").model
    assert m.bench.to_setup().prony_scatter_rel == PRONY_TRIAL_SCATTER_REL
    assert PRONY_TRIAL_SCATTER_REL == TorqueSpeedSettings().repeat_scatter
    off = load_protocol("protocols/positioning_5m.yaml", ["bench.prony_brake.trial_scatter_rel=0"]).model
    assert off.bench.to_setup().prony_scatter_rel == 0.0


def test_a_trial_meets_the_same_bench_alone_or_in_a_batch():
    m = load_protocol(
        "protocols/positioning_0.7m.yaml", ["trials.count=3", "trials.timeout_s=0.3", "positioning.within_s=0.3"]
    ).model
    pl = P.plan(m)
    trials = pl.steps[0].trials
    ctrl = pl.steps[0].controller

    def phi(batch, index):
        return np.concatenate([s["phi"] for i, s in simulate_trials(pl.setup, ctrl, batch) if i == index])

    np.testing.assert_array_equal(phi([trials[2]], 2), phi(list(trials), 2))
