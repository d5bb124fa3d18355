"""Vane-motor chamber geometry (thesis §3.2.2, eqs. 3.1–3.5).

Angles are measured at the rotor centre from the line of closest approach of
rotor and stator ("top dead centre", where a chamber has its smallest volume), in
the direction the shaft turns when inlet A is supplied (``dir = +1``).

The functions use only numpy ufuncs so that they work on scalars and arrays and
compile unchanged inside the numba kernel of :mod:`benchctl.sim.model`.
"""

from __future__ import annotations

from numba import njit

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi


N_VANES = 5
"""The motor's vane count, N_v (NSK EX-203c, thesis §3.3.1): the compiled kernel is built for it, the
torque ripple repeats at it per revolution."""


@dataclass(frozen=True)
class VaneMotorGeometry:
    """Internal dimensions and port layout of the NSK EX-203c vane motor.

    The datasheet publishes no internal dimensions; the defaults are *estimates*
    for a dental motor of this housing (18.8 cm³, thesis Table 2.1): R 5–7 mm, d 0.7–1.5 mm,
    L 10–20 mm, chosen so that the displacement per revolution matches the
    rated air consumption (≈ 0.5 cm³/rev intake at supply pressure: 42 NL/min at
    22 000 rpm and 0.25 MPa, 72 NL/min at 27 000 rpm and 0.4 MPa).

    Port windows (degrees, from top dead centre) are *estimates* of a
    reversible motor's layout: inlet A and inlet B symmetric about top dead
    centre, the exhaust at bottom dead centre, every land between windows wider
    than the vane pitch γ = 72° so that no chamber ever connects two ports.
    The land between the end of inlet A and the exhaust makes the sealed
    expansion of Fig. 3.7 (b→c); the land between the exhaust and inlet B the
    compression (d→e).
    """

    stator_radius_m: float = 6.5e-3
    """R, stator radius — estimate (range 5–7 mm, ``docs/model.md``)."""
    eccentricity_m: float = 1.0e-3
    """d = R − r — estimate (range 0.7–1.5 mm, ``docs/model.md``)."""
    length_m: float = 16.5e-3
    """L, axial length — estimate, set to meet the datasheet air consumption (42 NL/min at
    0.25 MPa, 72 NL/min at 0.4 MPa, free running) in ``protocols/torque_speed.yaml``
    (:mod:`benchctl.sim.calibration_record` has the figures)."""
    n_vanes: int = N_VANES
    """N_v, NSK EX-203c has five vanes (thesis §3.3.1)."""
    inlet_a_deg: tuple[float, float] = (37.0, 57.0)
    """Inlet A window [start, end] — estimate."""
    exhaust_deg: tuple[float, float] = (157.0, 203.0)
    """Exhaust window — estimate (symmetric about bottom dead centre)."""
    inlet_b_deg: tuple[float, float] = (303.0, 323.0)
    """Inlet B window — mirror image of inlet A."""
    port_volume_inlet_m3: float = 0.3e-6
    """Lumped volume of each inlet port passage and fitting (§3.2.2 Fig. 3.8) — estimate."""
    port_volume_exhaust_m3: float = 0.4e-6
    """Lumped volume of the exhaust port passage and fitting — estimate."""
    clearance_leakage_kg_s_Pa: float = 2e-11
    """Flow conductance across each vane tip and the rotor ends of a new motor — estimate.

    The thesis model assumes zero losses (eq. 3.14). With perfectly sealing
    vanes the chamber sealed between the exhaust and the downstream inlet keeps
    whatever pressure it had when it was sealed, across every stop; a chamber
    sealed at supply pressure there leaves the motor with less net torque than
    the Prony brake's break-away at some angles, for ever. No real vane motor
    does that: the clearances bleed a sealed chamber towards its neighbours in
    tens of milliseconds (here τ ≈ V_chamber/(2 n R T g) ≈ 20 ms) while costing
    about 1 NL/min at 4 bar, 2 % of the rated consumption. The
    ``vane_leakage`` effect adds wear leakage on top of this.
    """

    @property
    def rotor_radius_m(self) -> float:
        return self.stator_radius_m - self.eccentricity_m

    @property
    def vane_pitch_rad(self) -> float:
        """γ = 2π / N_v (thesis §3.2.2)."""
        return TWO_PI / self.n_vanes

    def windows_rad(self) -> np.ndarray:
        """Port windows as a (3, 2) array [A, E, B] in radians."""
        return np.radians(np.array([self.inlet_a_deg, self.exhaust_deg, self.inlet_b_deg], dtype=float))

    def check(self) -> None:
        """Raise ``ValueError`` if the layout lets a chamber bridge two ports."""
        starts = sorted([tuple(x) for x in np.degrees(self.windows_rad())])
        pitch = 360.0 / self.n_vanes
        for (s0, e0), (s1, _e1) in zip(starts, starts[1:] + [(starts[0][0] + 360.0, 0.0)]):
            if s1 - e0 <= pitch:
                raise ValueError(
                    f"land {e0:.1f}°..{s1:.1f}° is not wider than the vane pitch {pitch:.1f}°: "
                    "a chamber would connect two ports"
                )
        if not 0 < self.eccentricity_m < self.stator_radius_m:
            raise ValueError("eccentricity must be between 0 and the stator radius")


@njit(cache=True, error_model="numpy")
def stator_angle(alpha, R, d):
    """β = α − asin(d sin α / R): stator-centre angle of the vane tip (eq. 3.1).

    Parameters
    ----------
    alpha : float or numpy.ndarray
        Rotor-centre angle of the vane from top dead centre, in rad.
    R : float
        Stator radius, in m.
    d : float
        Eccentricity R − r, in m.

    Returns
    -------
    float or numpy.ndarray
        β, in rad, of the shape of ``alpha``.
    """
    return alpha - np.arcsin(d * np.sin(alpha) / R)


@njit(cache=True, error_model="numpy")
def working_radius(alpha, R, d):
    """x_p = √(d² sin²β + (R − d cos β)²): rotor centre to vane tip (eq. 3.2).

    Parameters
    ----------
    alpha : float or numpy.ndarray
        Rotor-centre angle of the vane from top dead centre, in rad.
    R : float
        Stator radius, in m.
    d : float
        Eccentricity R − r, in m.

    Returns
    -------
    float or numpy.ndarray
        x_p, in m, of the shape of ``alpha``.
    """
    beta = stator_angle(alpha, R, d)
    return np.sqrt(d * d * np.sin(beta) ** 2 + (R - d * np.cos(beta)) ** 2)


@njit(cache=True, error_model="numpy")
def cumulative_volume(alpha, R, d, L):
    """V_α = L/2 (R² β − r² α − d R sin β): volume between top dead centre and α (eq. 3.3).

    Valid for 0 ≤ α ≤ 2π; extended periodically with V(α + 2π) = V(α) + V(2π) so
    that chamber volumes are differences of this function (eq. 3.4–3.5).

    Parameters
    ----------
    alpha : float or numpy.ndarray
        Angle from top dead centre, in rad; any value (reduced to [0, 2π) plus whole turns).
    R : float
        Stator radius, in m.
    d : float
        Eccentricity R − r, in m.
    L : float
        Axial length of the motor, in m.

    Returns
    -------
    float or numpy.ndarray
        V_α, in m³, of the shape of ``alpha``.
    """
    r = R - d
    k = np.floor(alpha / TWO_PI)
    a = alpha - k * TWO_PI
    beta = stator_angle(a, R, d)
    v = 0.5 * L * (R * R * beta - r * r * a - d * R * np.sin(beta))
    return v + k * (math.pi * L * (R * R - r * r))


@njit(cache=True, error_model="numpy")
def vane_area_moment(alpha, R, d, L):
    """dV_α/dα = L (x_p² − r²)/2: torque per unit pressure difference on one vane (eq. 3.17).

    Force (ΔP)(x_p − r)L acting at the mid-height (x_p + r)/2 of the exposed vane;
    equal to the derivative of eq. 3.3, so pressure work and torque agree exactly.

    Parameters
    ----------
    alpha : float or numpy.ndarray
        Rotor-centre angle of the vane from top dead centre, in rad.
    R : float
        Stator radius, in m.
    d : float
        Eccentricity R − r, in m.
    L : float
        Axial length of the motor, in m.

    Returns
    -------
    float or numpy.ndarray
        dV_α/dα, in m³/rad (torque in N m per Pa of pressure difference), of the shape of ``alpha``.
    """
    r = R - d
    xp = working_radius(alpha, R, d)
    return 0.5 * L * (xp * xp - r * r)


def chamber_volumes(phi, R, d, L, n_vanes):
    """Volumes of the N_v chambers at shaft angle φ (eq. 3.4).

    Chamber k lies between vane k at θ_k = φ + kγ (trailing) and vane k+1 at
    θ_k + γ (leading).

    Parameters
    ----------
    phi : float
        Shaft angle φ, in rad.
    R : float
        Stator radius, in m.
    d : float
        Eccentricity R − r, in m.
    L : float
        Axial length of the motor, in m.
    n_vanes : int
        Number of vanes N_v (γ = 2π/N_v).

    Returns
    -------
    numpy.ndarray
        Shape (n_vanes,): the chamber volumes, in m³.
    """
    gamma = TWO_PI / n_vanes
    theta = phi + gamma * np.arange(n_vanes)
    return cumulative_volume(theta + gamma, R, d, L) - cumulative_volume(theta, R, d, L)


def displacement_per_rev(g: VaneMotorGeometry) -> dict[str, float]:
    """Filled, expanded and dead volumes per chamber and per revolution (Fig. 3.6).

    ``fill`` is the chamber volume when its trailing vane leaves inlet A (the
    chamber is sealed at supply pressure), ``expanded`` when its leading vane
    reaches the exhaust, ``dead`` the smallest chamber volume. The intake per
    revolution at supply pressure is ``N_v · fill``.

    Parameters
    ----------
    g : VaneMotorGeometry
        Motor geometry and port windows.

    Returns
    -------
    dict of str to float
        ``fill_m3``, ``expanded_m3`` and ``dead_m3`` (per chamber, in m³), ``expansion_ratio``
        (expanded / fill, dimensionless), ``intake_per_rev_m3`` (N_v · fill, in m³) and ``total_m3``
        (π L (R² − r²), the whole space between rotor and stator, in m³).
    """
    R, d, L, n = g.stator_radius_m, g.eccentricity_m, g.length_m, g.n_vanes
    gamma = TWO_PI / n
    wa, we, _ = g.windows_rad()
    fill = float(cumulative_volume(wa[1] + gamma, R, d, L) - cumulative_volume(wa[1], R, d, L))
    expanded = float(cumulative_volume(we[0], R, d, L) - cumulative_volume(we[0] - gamma, R, d, L))
    dead = float(cumulative_volume(gamma / 2, R, d, L) - cumulative_volume(-gamma / 2, R, d, L))
    return {
        "fill_m3": fill,
        "expanded_m3": expanded,
        "dead_m3": dead,
        "expansion_ratio": expanded / fill,
        "intake_per_rev_m3": n * fill,
        "total_m3": float(math.pi * L * (R * R - (R - d) ** 2)),
    }
