"""Shaft mechanics: true stick below break-away, torque ripple with the vane pitch (eqs. 3.15–3.17)."""

import numpy as np
import pytest

from benchctl.plan import BenchSetup
from benchctl.sim import Simulator
from benchctl.sim import model as M
from benchctl.sim.friction import karnopp_step
from benchctl.sim.gas import P_ATM

SETUP = BenchSetup(4e5 + P_ATM, 0.7, 0.7, 0.7, 2.5e-3, 7.32e-3, 5.37e-3)


def test_stuck_shaft_stays_exactly_still_below_break_away_torque():
    sim = Simulator(SETUP, 1)
    sim.reset(np.array([1.0]), P_ATM, np.array([0]))
    phi0 = sim.X[0, M.S_PHI]
    f_static = 7.32e-3 + sim.params.mechanics.dry_friction_Nm
    for _ in range(500):
        sim.step(np.array([0]), np.array([5.0]), torque_ext=np.array([0.95 * f_static]))
    assert sim.X[0, M.S_PHI] == phi0  # not creeping: exactly the same angle


def test_shaft_breaks_away_above_static_friction_and_accelerates():
    sim = Simulator(SETUP, 1)
    sim.reset(np.array([1.0]), P_ATM, np.array([0]))
    f_static = 7.32e-3 + sim.params.mechanics.dry_friction_Nm
    for _ in range(100):  # lines vented and the exhaust open: the motor pumps freely
        out = sim.step(np.array([0]), np.array([10.0]), torque_ext=np.array([2.0 * f_static]))
    assert out["omega"][0] > 1.0


def test_karnopp_step_stops_at_zero_instead_of_reversing_when_friction_exceeds_drive():
    w, stuck = karnopp_step(0.01, False, 0.0, 8e-3, 6e-3, 0.0, 1e-5, 1e-3)
    assert w == 0.0 and stuck


def test_sliding_speed_settles_where_drive_equals_kinetic_plus_viscous_friction():
    sim = Simulator(SETUP, 1)
    sim.reset(np.array([0.0]), P_ATM, np.array([0]))
    m = sim.params.mechanics
    tk = 5.37e-3 + m.dry_friction_Nm
    T = tk + 8e-3
    w, tp = [], []
    for k in range(6000):  # vented, exhaust open: the chambers only pump air through
        out = sim.step(np.array([0]), np.array([10.0]), torque_ext=np.array([T]))
        if k >= 5000:  # J/c < 1 s: steady after 5 s; average over the last second
            w.append(out["omega"][0])
            tp.append(out["torque_pneumatic"][0])
    expected = (T - tk + np.mean(tp)) / m.viscous_Nm_s
    assert np.mean(w) > 0
    assert np.mean(w) == pytest.approx(expected, rel=0.05)


def test_stall_torque_repeats_every_72_degrees():
    # shaft held by the drive at each angle, inlet A at supply, exhaust open: the torque
    # the brake must hold is periodic with the vane pitch 360/5 = 72 deg (thesis §4.3.1)
    angles = np.radians(np.arange(0.0, 360.0, 2.0))
    n = len(angles)
    sim = Simulator(SETUP, n)
    sim.reset(angles, P_ATM, np.ones(n))
    for _ in range(400):
        out = sim.step(np.ones(n), np.full(n, 10.0), phi_drive=angles)
    T = out["torque_pneumatic"]
    shift = 36  # 72 deg in 2-deg steps
    assert np.corrcoef(T, np.roll(T, -shift))[0, 1] > 0.99
    assert np.allclose(T, np.roll(T, -shift), atol=0.02 * np.ptp(T))
    assert T.min() > 0  # drives forward at every angle with inlet A supplied
