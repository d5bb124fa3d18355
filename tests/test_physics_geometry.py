"""Vane-chamber geometry (thesis §3.2.2, eqs. 3.1–3.5, 3.17)."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from benchctl.sim.geometry import (
    VaneMotorGeometry,
    chamber_volumes,
    cumulative_volume,
    displacement_per_rev,
    vane_area_moment,
    working_radius,
)
from benchctl.sim.model import NTAB, geometry_table

G = VaneMotorGeometry()
R, D, L = G.stator_radius_m, G.eccentricity_m, G.length_m


@pytest.mark.parametrize("phi", np.linspace(0, 2 * math.pi, 13))
def test_chamber_volumes_add_up_to_the_space_between_stator_and_rotor(phi):
    total = math.pi * L * (R**2 - (R - D) ** 2)
    assert chamber_volumes(phi, R, D, L, 5).sum() == pytest.approx(total, rel=1e-12)


def test_cumulative_volume_eq_3_3_equals_the_integral_of_the_vane_area_moment():
    # eq. (3.3) in closed form against a numerical integral of L (x_p^2 - r^2)/2 over alpha
    for a in (0.3, 1.0, 2.5, 4.0, 6.0):
        num, _ = quad(lambda x: vane_area_moment(x, R, D, L), 0.0, a)
        assert cumulative_volume(a, R, D, L) == pytest.approx(num, rel=1e-9)


def test_working_radius_touches_rotor_at_top_and_reaches_r_plus_2d_at_bottom():
    r = R - D
    assert working_radius(0.0, R, D) == pytest.approx(r, abs=1e-15)
    assert working_radius(math.pi, R, D) == pytest.approx(r + 2 * D, rel=1e-12)


def test_each_chamber_volume_repeats_every_72_degrees_for_the_next_chamber():
    v0 = chamber_volumes(0.4, R, D, L, 5)
    v1 = chamber_volumes(0.4 + 2 * math.pi / 5, R, D, L, 5)
    assert np.allclose(np.roll(v0, -1), v1, rtol=1e-12)


def test_kernel_torque_arm_table_is_accurate_to_a_millionth_of_its_range():
    """Row 1 of the kernel table: one chamber's dV/dφ by its leading vane angle (eq. 3.17)."""
    tab = geometry_table(G)
    a = np.random.default_rng(0).uniform(0, 2 * math.pi, 200)
    x = a * NTAB / (2 * math.pi)
    i = np.floor(x).astype(int)
    w = x - i
    arm = tab[1, i] + w * (tab[1, i + 1] - tab[1, i])
    gamma = 2 * math.pi / 5
    exact = vane_area_moment(a + gamma, R, D, L) - vane_area_moment(a, R, D, L)
    assert np.max(np.abs(arm - exact)) < 1e-6 * np.ptp(tab[1])


def test_port_lands_are_wider_than_the_vane_pitch_so_no_chamber_bridges_two_ports():
    G.check()
    bad = VaneMotorGeometry(inlet_a_deg=(37.0, 100.0))
    with pytest.raises(ValueError, match="vane pitch"):
        bad.check()


def test_displacement_matches_rated_air_consumption_order_of_magnitude():
    # NSK EX-203c: 42 NL/min at 22 000 rpm and 0.25 MPa -> ~0.5 cm3/rev intake at supply pressure
    d = displacement_per_rev(G)
    assert 0.3e-6 < d["intake_per_rev_m3"] < 1.5e-6
    assert d["expansion_ratio"] > 1.0  # sealed expansion between inlet and exhaust (Fig. 3.7 b->c)


def test_kernel_chamber_table_gives_each_chamber_volume_to_a_millionth():
    """Row 0 of the kernel table: one chamber's volume by its leading vane angle (eq. 3.3)."""
    tab = geometry_table(G)
    phi = np.random.default_rng(1).uniform(-20, 20, 50)
    chamber = displacement_per_rev(G)["fill_m3"]
    for p in phi:
        th = np.mod(p + 2 * math.pi / 5 * np.arange(5), 2 * math.pi)
        x = th * NTAB / (2 * math.pi)
        i = np.minimum(np.floor(x).astype(int), NTAB - 1)
        w = x - i
        v = tab[0, i] + w * (tab[0, i + 1] - tab[0, i])
        assert np.max(np.abs(v - chamber_volumes(p, R, D, L, 5))) < 1e-6 * chamber
