"""ISO 6358 valve flow and the lumped tube (thesis §3.2.3; docs/model.md)."""

import numpy as np
import pytest

from benchctl.plan import BenchSetup
from benchctl.sim import Simulator
from benchctl.sim import model as M
from benchctl.sim.gas import P_ATM, RHO0, SPEED_OF_SOUND
from benchctl.sim.tubes import delay_s, resistance_per_length
from benchctl.sim.valves import DM3_S_BAR, iso6358_flow, proportional_opening

C = 0.8 * DM3_S_BAR


def test_choked_flow_is_C_p_rho0_and_independent_of_downstream_pressure():
    p = 5e5
    assert iso6358_flow(p, 1e5, C, 0.3) == pytest.approx(C * p * RHO0)
    assert iso6358_flow(p, 1.4e5, C, 0.3) == pytest.approx(C * p * RHO0)


def test_flow_is_continuous_and_reverses_sign_with_the_pressure_difference():
    p = np.linspace(3e5, 7e5, 4001)
    f = np.array([iso6358_flow(5e5, x, C, 0.3) for x in p])
    assert f[0] > 0 > f[-1]
    assert np.all(np.diff(f) < 0)  # more back-pressure, less flow, everywhere
    # the laminar continuation meets the ISO curve at r = 0.999 without a step
    r = 0.999
    below = iso6358_flow(5e5, 5e5 * (r - 1e-9), C, 0.3)
    above = iso6358_flow(5e5, 5e5 * (r + 1e-9), C, 0.3)
    assert above == pytest.approx(below, rel=1e-5)
    assert iso6358_flow(5e5, 5e5, C, 0.3) == 0.0
    assert iso6358_flow(4e5, 5e5, C, 0.3) == pytest.approx(-iso6358_flow(5e5, 4e5, C, 0.3))


def test_proportional_valve_is_closed_at_and_below_5V_and_fully_open_at_10V():
    for u in (0.0, 3.0, 5.0):
        assert proportional_opening(u, 0.1, 0.3, 0.6, 5.0) == 0.0
    assert proportional_opening(10.0, 0.1, 0.3, 0.6, 5.0) == pytest.approx(1.0)
    x = np.linspace(5.0, 10.0, 50)
    g = np.array([proportional_opening(u, 0.1, 0.3, 0.6, 5.0) for u in x])
    assert np.all(np.diff(g) > 0)


def test_tube_resistance_is_laminar_32mu_over_D2_at_low_reynolds_and_grows_when_turbulent():
    D = 2.5e-3
    lam = resistance_per_length(1e-7, D)
    assert lam == pytest.approx(32 * 1.81e-5 / D**2)
    assert resistance_per_length(1e-3, D) > 2 * lam


def _closed_bench(L=5.0):
    s = BenchSetup(4e5 + P_ATM, L, L, L, 2.5e-3, 7.32e-3, 5.37e-3)
    sim = Simulator(s, 1)
    sim.reset(np.array([0.1]), P_ATM, np.array([0]))
    return sim


def test_a_closed_bench_conserves_its_air_mass_while_pressures_slosh():
    # inlet valve energised for 30 ms (mass enters), then both vented and exhaust closed:
    # from then on nothing leaves the bench, so the total mass must stay constant
    sim = _closed_bench()
    for _ in range(30):
        sim.step(np.array([1]), np.array([5.0]))
    for _ in range(5):  # the 3/2 valve takes 3 ms to close
        sim.step(np.array([0]), np.array([5.0]))
    m0 = sim.total_mass()[0]
    for _ in range(200):
        sim.step(np.array([0]), np.array([5.0]))
    m1 = sim.total_mass()[0]
    assert m1 == pytest.approx(m0, rel=1e-9)


def test_far_end_of_a_5m_tube_responds_after_about_L_over_c():
    sim = _closed_bench(5.0)
    sim.X[0, M.S_STUCK] = 1.0
    t_resp = None
    p0 = sim.signals()["p_a"][0] if False else P_ATM
    for k in range(60):
        out = sim.step(np.array([1]), np.array([5.0]), phi_drive=np.array([0.1]))
        if t_resp is None and out["p_a"][0] > p0 + 0.05e5:
            t_resp = (k + 1) * 1e-3
    assert t_resp is not None
    assert t_resp == pytest.approx(delay_s(5.0), rel=0.25)
    assert delay_s(5.0) == pytest.approx(5.0 / SPEED_OF_SOUND)
    assert 5.0 / SPEED_OF_SOUND == pytest.approx(14.6e-3, rel=0.02)  # thesis §3.2.3


def test_short_tubes_are_cut_into_enough_segments_and_the_5m_tube_keeps_its_twenty():
    from benchctl.sim.tubes import TubeDiscretisation, n_segments

    d = TubeDiscretisation()
    # the number of segments sets how early a front shows: 1 m and 2 m had 4 and 8 (25 % and 12 % early)
    assert n_segments(1.0, d) >= 11 and n_segments(2.0, d) >= 16
    assert n_segments(5.0, d) == 20  # 0.25 m segments, as before
    # no segment shorter than the kernel's step is validated for (and far from the wave step's
    # stability limit, Courant number c dt / dx <= 1)
    for L in (0.05, 0.1, 0.3, 0.7, 1.0, 2.0, 5.0, 20.0):
        n = n_segments(L, d)
        assert 2 <= n <= M.NMAX
        dx = max(L, d.min_length_m) / n
        assert n == 2 or dx >= d.min_segment_length_m - 1e-12, (L, n)
        assert 343.2 * 1e-3 / 20 / dx <= 1.0 or n == 2, (L, n)


def test_a_discretisation_finer_than_the_kernel_state_is_refused():
    from benchctl.sim.tubes import TubeDiscretisation

    s = BenchSetup(4e5 + P_ATM, 5.0, 5.0, 5.0, 2.5e-3, 7.32e-3, 5.37e-3)
    with pytest.raises(ValueError, match="NMAX"):
        M.pack(s, M.SimParams(tubes=TubeDiscretisation(segment_length_m=0.1, max_segments=100)))


@pytest.mark.parametrize("threshold_V", [4.0, 5.0, 6.0])
def test_a_dead_band_as_wide_as_the_opening_range_keeps_the_valve_shut_not_nan(threshold_V):
    """The valve_deadband bound allows 5 V: from the 5 V closed point to the 10 V end there is then
    nothing left to open over; the spool stays at the closed point (no division by a zero span)."""
    from benchctl.sim.effects.valve_deadband import deadband_command
    from benchctl.sim.valves import U_FULL_V

    u = [deadband_command(v, 5.0, threshold_V) for v in np.linspace(0.0, U_FULL_V, 41)]
    assert np.all(np.isfinite(u))
    if threshold_V >= U_FULL_V - 5.0:
        assert np.all(np.asarray(u) <= 5.0)
    else:
        assert u[-1] == pytest.approx(U_FULL_V)  # full command still opens fully
