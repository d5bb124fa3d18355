"""Held-shaft step control and the clearance leakage it relies on (benchctl.sim.model, docs/simulator.md).

A held bench whose tube waves have died down is stepped at a few sub-steps per 1 ms instead of 20.
These tests pin down when that happens, that it does not move the pressures off the fine steps'
values, and that the slow creep through the vane clearances does not depend on the sub-step.
"""

import dataclasses

import numpy as np
import pytest

from benchctl.backends.sim import Priming, prime, priming_pressure
from benchctl.plan import BenchSetup
from benchctl.sim import SimParams, Simulator
from benchctl.sim import model as M
from benchctl.sim.gas import P_ATM
from benchctl.sim.tubes import TubeDiscretisation

SETUP_5M = BenchSetup(4e5 + P_ATM, 5.0, 5.0, 5.0, 2.5e-3, 7.32e-3, 5.37e-3)
N = 12
PRESSURES = M.PRESSURE_IDX


def _primed(params: SimParams, setup=SETUP_5M, n=N):
    sim = Simulator(setup, n, params)
    sgn = np.where(np.arange(n) % 2 == 0, 1, -1)
    sim.reset(np.linspace(0.0, 1.2, n), p_init=priming_pressure(setup, Priming()), dir0=sgn)
    prime(sim, sgn)
    return sim, sgn


def _hold(sim, sgn, ms, u_V=5.0):
    """Hold the commands (side ``sgn`` energised, exhaust at ``u_V``) for ``ms`` periods; pressures per ms."""
    trace = []
    for _ in range(ms):
        sim.step(sgn, np.full(sim.n, u_V))
        trace.append(sim.X[:, PRESSURES].copy())
    return np.array(trace)


def _calm(sim):
    return sim.X[:, M.S_CALM_DP] < sim.P[:, M.PIDX["calm_dp"]]


def test_held_bench_is_stepped_coarsely_once_its_tube_waves_have_died_and_stays_on_the_fine_pressures():
    coarse, sgn = _primed(SimParams())
    fine = Simulator(SETUP_5M, N, SimParams(calm_dp_pa=0.0))
    fine.X[:] = coarse.X
    a = _hold(coarse, sgn, 2500)
    b = _hold(fine, sgn, 2500)
    held = (coarse.X[:, M.S_STUCK] > 0.5) & (coarse.X[:, M.S_OMEGA] == 0.0)
    assert held.sum() >= N // 2
    # the control engaged: the last periods of every held bench were calm
    assert _calm(coarse)[held].all()
    # and did not move the pressures off the 20-sub-step ones by more than a few pascal (of 5 bar)
    err = np.abs(a - b)[:, held]
    assert err.max() < 10.0
    assert np.array_equal(coarse.X[held, M.S_PHI], fine.X[held, M.S_PHI])


def test_a_line_that_rings_after_the_valves_switch_is_not_stepped_coarsely():
    sim, sgn = _primed(SimParams())
    _hold(sim, sgn, 1500)
    held = (sim.X[:, M.S_STUCK] > 0.5) & _calm(sim)
    assert held.any()
    # the other side is energised: its inlet line fills with a wave that rings for many periods
    sim.step(-sgn, np.full(N, 5.0))
    for _ in range(30):
        sim.step(-sgn, np.full(N, 5.0))
        assert not _calm(sim)[held].any()


def test_leakage_creep_of_a_held_bench_does_not_depend_on_the_sub_step():
    """The clearance flow of a steady pressure difference is taken explicitly (LEAK_EXPLICIT_LIMIT):
    with the linearly implicit limiter 1/(1 + λ dt) on the chamber volumes it had before, the creep
    rates at 4 and at 20 sub-steps differed by up to 3 % (184 of 5600 Pa/s), and a held bench stepped
    coarsely drifted by hundreds of pascal."""
    sim, sgn = _primed(SimParams(calm_dp_pa=0.0))
    _hold(sim, sgn, 2000)  # waves gone, creep left
    rates = {}
    for nsub in (20, 4):
        s = Simulator(SETUP_5M, N, SimParams(min_substeps=nsub, max_step_deg=10.0, calm_dp_pa=0.0))
        s.X[:] = sim.X
        tr = _hold(s, sgn, 400)
        rates[nsub] = (tr[-1] - tr[0]) / 0.4  # Pa/s
    big = np.abs(rates[20]) > 100.0
    assert big.sum() > 10
    assert rates[4][big] == pytest.approx(rates[20][big], rel=0.01)


def test_step_control_uses_enough_sub_steps_for_the_lines_highest_mode_and_is_off_where_it_cannot_check():
    for length_m, sub in ((5.0, 4), (2.0, 7), (0.7, 8)):
        s = dataclasses.replace(SETUP_5M, tube_a_m=length_m, tube_b_m=length_m, tube_exhaust_m=length_m)
        P = M.pack(s)
        n, dp = M.calm_substeps(P, SimParams())
        assert n == sub and dp == SimParams().calm_dp_pa
        assert M.highest_mode_rad_s(P) * 1e-3 / n <= SimParams().calm_omega_dt
    # segments so short that the lines ring above the check's alias limit: no step control
    fine_cut = SimParams(tubes=TubeDiscretisation(min_segment_length_m=0.03, max_segments=24))
    s = dataclasses.replace(SETUP_5M, tube_a_m=0.7, tube_b_m=0.7, tube_exhaust_m=0.7)
    assert M.highest_mode_rad_s(M.pack(s, fine_cut)) / (2 * np.pi) >= M.CALM_ALIAS_HZ
    assert M.calm_substeps(M.pack(s, fine_cut), fine_cut) == (0, 0.0)


def test_a_shaft_held_by_an_external_drive_is_never_stepped_coarsely():
    sim, sgn = _primed(SimParams())
    phi = sim.X[:, M.S_PHI].copy()
    for _ in range(1500):
        sim.step(sgn, np.full(N, 5.0), phi_drive=phi)
    assert not _calm(sim).any()


def test_a_calm_step_beyond_symplectic_eulers_stability_limit_is_refused():
    with pytest.raises(ValueError, match="omega dt < 2"):
        Simulator(SETUP_5M, 1, SimParams(calm_omega_dt=2.5))
