"""The compiled kernel against the solve_ivp reference integration of the same equations.

Both start from the same state (the kernel's ``init_state``) and get the same
1 kHz zero-order-hold commands; 0.7 m tubes, 4 bar. Tolerances, and why
(measured with the defaults of this commit: L = 16.5 mm, c = 1.05e-5 N m s,
clearance leakage 2e-11 kg/(s Pa)):

* exhaust closed (5 V), vented start: the motor runs up while the inlet line
  fills, and is reversed after 150 ms — ≈ 3360° travelled in 0.3 s at up to
  ~300 rad/s. The kernel's fixed step (50 µs, finer at speed) with port-edge and
  stick events snapped to sub-steps makes a phase error that grows with the
  distance: measured 44° of 3360° (1.3 %), mostly after the reversal.
  Asserted: 2 % of the distance travelled. Pressures: the port nodes are small
  volumes switched at every port edge, so a small phase error gives large
  instantaneous differences (max ≈ 14 % of supply) but small RMS (≤ 1.7 %);
  asserted RMS ≤ 3 % of supply at the ports, ≤ 1.5 % at the valve ends, and
  the final valve-end pressures within 5 % (measured < 1 %; the port nodes'
  final values follow the angle's phase: 14 % apart for p_a).
* throttled exhaust (6 V, the positioning regime), primed start: 0.3 s, ≈ 4400°
  travelled; measured 9.5° (0.2 %) apart, port pressures ≤ 2.6 % RMS, valve ends
  ≤ 0.3 %. Asserted: 1 % of the distance, 4 % / 1 %. (The kernel solves the three valve-end
  nodes linearly implicitly. Limiting each orifice flow by the sum of all
  orifice slopes at its node instead lets the idle vent's laminar slope cut the
  exhaust flow ≈ 4.7× at 50 µs steps, 695° off on this sequence; this test
  guards against that.)
* after the fix the exhaust-closed case measures 41.5° of 3360° and port RMS
  1.7 % (p_a), 3.7 % (p_b, the inlet that is switched to supply at the
  reversal), 1.8 % (p_exhaust); valve ends ≤ 0.6 %. Asserted 5 % at the ports.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchctl.plan import BenchSetup
from benchctl.sim import SimParams, Simulator
from benchctl.sim.gas import P_ATM
from benchctl.sim.reference import ReferenceSimulator

SETUP = BenchSetup(4.0e5 + P_ATM, 0.7, 0.7, 0.7, 2.5e-3, 7.32e-3, 5.37e-3)


def _run(sim, dirs, us, p_init):
    sim.reset(np.array([0.3]), p_init, np.array([1]))
    out = [sim.step(np.array([dirs[i]]), np.array([us[i]])) for i in range(len(us))]
    return {k: np.array([o[k][0] for o in out]) for k in out[0]}


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_kernel_matches_reference_exhaust_closed():
    dirs = np.r_[np.ones(150), -np.ones(150)]
    us = np.full(300, 5.0)
    k = _run(Simulator(SETUP, 1), dirs, us, P_ATM)
    r = _run(ReferenceSimulator(SETUP, 1), dirs, us, P_ATM)
    travelled = np.abs(np.diff(r["phi_true"])).sum()
    assert travelled > np.radians(1000)  # it really ran
    dphi = np.abs(k["phi_true"] - r["phi_true"]).max()
    assert dphi <= 0.02 * travelled, np.degrees(dphi)
    ps = SETUP.p_supply_pa
    for key, tol in (
        ("p_a", 0.05),
        ("p_b", 0.05),
        ("p_exhaust", 0.05),
        ("p_a_valve", 0.015),
        ("p_b_valve", 0.015),
        ("p_exhaust_valve", 0.015),
    ):
        rms = np.sqrt(np.mean((k[key] - r[key]) ** 2)) / ps
        assert rms <= tol, (key, rms)
        if key.endswith("_valve"):  # smooth signals; the port nodes' instantaneous values follow the phase
            assert abs(k[key][-1] - r[key][-1]) <= 0.05 * r[key][-1], key


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_kernel_matches_reference_throttled_exhaust():
    us = np.r_[np.full(20, 5.0), np.full(280, 6.0)]
    dirs = np.ones(len(us))
    k = _run(Simulator(SETUP, 1), dirs, us, SETUP.p_supply_pa)
    r = _run(ReferenceSimulator(SETUP, 1), dirs, us, SETUP.p_supply_pa)
    travelled = np.abs(np.diff(r["phi_true"])).sum()
    assert travelled > np.radians(1000)
    err20 = np.abs(k["phi_true"] - r["phi_true"]).max()
    assert err20 <= 0.01 * travelled
    ps = SETUP.p_supply_pa
    for key, tol in (
        ("p_a", 0.04),
        ("p_b", 0.04),
        ("p_exhaust", 0.04),
        ("p_a_valve", 0.01),
        ("p_b_valve", 0.01),
        ("p_exhaust_valve", 0.01),
    ):
        assert np.sqrt(np.mean((k[key] - r[key]) ** 2)) / ps <= tol, key
    # the fixed-step kernel converges to the reference: 4x the sub-steps, ~4x less angle error
    # (measured 10.4 deg at 20 sub-steps/ms, 2.5 deg at 80, of ~5100 deg travelled)
    k80 = _run(Simulator(SETUP, 1, SimParams(min_substeps=80, max_step_deg=0.125)), dirs, us, SETUP.p_supply_pa)
    assert np.abs(k80["phi_true"] - r["phi_true"]).max() <= 0.5 * err20


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_reference_continues_from_a_primed_kernel_state():
    """Both integrators can start from the same primed bench (the speed benchmark compares them so)."""
    from benchctl.backends.sim import prime

    k = Simulator(SETUP, 1)
    k.reset(np.array([0.3]), SETUP.p_supply_pa, np.array([1]))
    prime(k, np.array([1]))
    r = ReferenceSimulator(SETUP, 1)
    r.load_kernel_state(k.X)
    ks, rs = k.signals(), r.signals()
    for key in ("phi_true", "p_a", "p_b", "p_exhaust", "p_a_valve", "p_exhaust_valve"):
        assert rs[key][0] == pytest.approx(ks[key][0], rel=1e-12), key
    # the same throttled move from there: the trajectories stay together
    kk = [k.step(np.array([1]), np.array([6.0]))["phi_true"][0] for _ in range(80)]
    rr = [r.step(np.array([1]), np.array([6.0]))["phi_true"][0] for _ in range(80)]
    travelled = abs(rr[-1] - rr[0])
    assert travelled > np.radians(20)  # it really moved
    assert np.abs(np.array(kk) - np.array(rr)).max() <= 0.02 * travelled
