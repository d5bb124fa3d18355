"""The independent generator's LuGre shaft (``independent/lugre.py``): bristle friction on its own terms.

At rest below break-away the bristles hold the shaft within their presliding deflection; in steady
sliding the friction is the static map g(φ̇) + c φ̇; a shaft whose every torque, inertia and
stiffness is scaled moves through the same angles; and records are refused for effects the bristle
model does not carry.
"""

from __future__ import annotations

import numpy as np
import pytest

from independent import drive as dr
from independent import lugre
from independent.mechanics import make_record
from independent.shaft import Effects, Shaft


def _hold(T, t_end, t_ramp=0.05):
    return dr.Drive(np.array([0.0, t_ramp, t_end]), np.array([0.0, T, T]))


def test_below_the_sliding_level_the_bristles_carry_the_held_torque_and_the_shaft_rests():
    shaft = Shaft(J=1e-5, c=1e-5, f=1e-3, prony_static_Nm=4e-3, prony_kinetic_Nm=3e-3)
    T = 0.9 * shaft.kinetic_Nm
    t = np.linspace(0.0, 0.4, 401)
    out = lugre.simulate_lugre(shaft, Effects(), _hold(T, 0.4), t, phi0=1.0)
    # at rest F = σ₀ z: the deflection is the held torque over the bristle stiffness
    assert out["z"][-1] == pytest.approx(T / out["sigma0_Nm_per_rad"], rel=1e-4)
    assert abs(out["omega"][-1]) < 1e-6
    # the shaft moved a few bristle deflections (part of the presliding motion is plastic in LuGre)
    assert np.abs(out["phi"] - 1.0).max() < 3 * lugre.PRESLIDING_RAD


def test_between_the_sliding_and_the_static_level_the_shaft_creeps_less_than_an_encoder_count_and_rests():
    # once the bristles creep, the friction falls towards its sliding level and the shaft slips a
    # little before they catch it again: true stick to the encoder, not to the bristles
    shaft = Shaft(J=1e-5, c=1e-5, f=1e-3, prony_static_Nm=4e-3, prony_kinetic_Nm=3e-3)
    T = 0.9 * shaft.static_Nm
    assert T > shaft.kinetic_Nm
    t = np.linspace(0.0, 0.4, 401)
    out = lugre.simulate_lugre(shaft, Effects(), _hold(T, 0.4), t, phi0=1.0)
    count = 2 * np.pi / 2000
    assert np.abs(out["phi"] - 1.0).max() < count
    assert np.abs(out["omega"][-100:]).max() < 1e-4


def test_in_steady_sliding_the_friction_is_the_dry_level_plus_viscous():
    shaft = Shaft(J=1e-5, c=1e-4, f=1e-3, prony_static_Nm=2e-3, prony_kinetic_Nm=1.5e-3)
    T = shaft.static_Nm + 1e-3
    t = np.linspace(0.0, 1.2, 121)  # J/c = 0.1 s: twelve time constants
    out = lugre.simulate_lugre(shaft, Effects(), _hold(T, 1.2), t)
    omega_ss = (T - shaft.kinetic_Nm) / shaft.c
    assert out["omega"][-1] == pytest.approx(omega_ss, rel=1e-4)
    # the bristles sit at their steady deflection g/σ₀ in the direction of motion
    assert out["z"][-1] == pytest.approx(shaft.kinetic_Nm / out["sigma0_Nm_per_rad"], rel=1e-3)


def test_a_stribeck_excess_lowers_the_friction_only_near_rest():
    shaft = Shaft(J=1e-5, c=1e-4, f=1e-3)
    eff = Effects(stribeck_excess_Nm=5e-4, stribeck_speed_rad_s=2.0)
    m = lugre.LuGre(shaft, eff, _hold(0.0, 1.0))
    assert m.g(0.0)[0] == pytest.approx(1e-3 + 5e-4)
    assert m.g(20.0)[0] == pytest.approx(1e-3, abs=1e-12)
    # the analytic Jacobian matches finite differences of the right-hand side
    y = np.array([0.3, 1.5, 0.5 * m.Fs / m.sigma0])
    Jan = m.jac(0.2, y)
    h = np.array([1e-7, 1e-6, 1e-9])
    Jfd = np.column_stack(
        [
            (np.array(m.rhs(0.2, y + h[i] * np.eye(3)[i])) - np.array(m.rhs(0.2, y - h[i] * np.eye(3)[i]))) / (2 * h[i])
            for i in range(3)
        ]
    )
    np.testing.assert_allclose(Jan, Jfd, rtol=1e-5, atol=1e-6 * np.abs(Jfd).max())


def test_a_scaled_lugre_shaft_moves_through_the_same_angles():
    base = Shaft(J=1e-5, c=1e-5, f=1e-3, prony_static_Nm=3e-3, prony_kinetic_Nm=2.5e-3)
    T = 1.3 * base.static_Nm
    t = np.linspace(0.0, 0.3, 301)
    a = lugre.simulate_lugre(base, Effects(offset_Nm=2e-4), _hold(T, 0.3), t)
    k = 100.0
    big = Shaft(**{f: v * k for f, v in base.__dict__.items()})
    b = lugre.simulate_lugre(big, Effects(offset_Nm=2e-4 * k), _hold(T * k, 0.3), t)
    assert np.abs(a["phi"]).max() > 0.1  # it slides
    np.testing.assert_allclose(b["phi"], a["phi"], atol=1e-6)


@pytest.mark.parametrize("effect", ["backlash", "position_friction", "asymmetric_friction", "sqrt_friction"])
def test_effects_the_bristle_model_does_not_carry_are_refused(effect):
    with pytest.raises(ValueError, match="LuGre"):
        make_record(effect, 1.0, 1.0, 0, 1000.0, True, duration_s=20.0, friction="lugre")


def test_an_unknown_friction_law_is_refused():
    with pytest.raises(ValueError, match="friction law"):
        make_record("clean", 0.0, 1.0, 0, 1000.0, True, duration_s=20.0, friction="dahl")
