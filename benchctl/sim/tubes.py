"""Pneumatic tubes as a mass-conserving lumped transmission line (thesis §3.2.3).

A tube of length L and inner diameter D is cut into N segments. Each segment is
a control volume (mass and pressure) and each interface carries a mass flow q
with the momentum balance of the air slug between two segment centres::

    dq/dt = A (p_i − p_{i+1}) / Δx − (R_t / ρ) q,

where R_t is the Reynolds-dependent resistance of §3.2.3 (laminar Re < 2000:
R_t = 32 μ / D²; turbulent Re > 4000: R_t = 0.158 μ Re^¾ / D²; linear blend in
between, Richer & Hurmuzlu 2000, J. Dyn. Sys. Meas. Control 122:416). With the
isentropic segment law dp/dt = κ R T ṁ / V, waves travel at c = √(κRT) so the
far end responds after ≈ L/c, and the flow attenuation ψ = exp(−R_t R T L /
(2 P c)) of eq. (3.19) emerges from the resistance instead of being imposed.
The segments hold the tube volume, whose filling is the low-pass of §4.2.4.
"""

from __future__ import annotations

from numba import njit

import math
from dataclasses import dataclass

from benchctl.sim.gas import MU_AIR, R_AIR, SPEED_OF_SOUND, T0


@dataclass(frozen=True)
class TubeDiscretisation:
    """How finely tubes are cut into segments.

    The number of segments, not their length, sets how early a lumped line's
    wave front shows at the far end: the discrete line spreads a front over a
    number of segments that grows only slowly with their count (≈ N^⅓), so the
    5 % level of the response (``analysis.experiments.tube_fill``) runs ahead of
    L/c by a fraction of the delay that shrinks as N grows. Cut by 0.25 m segments
    alone, a 1 m tube has 4 of them and its far end answers 25 % early (2.18 against
    L/c = 2.91 ms), a 2 m tube 12 % early (8 segments), the 5 m tube (20) 4 % early.
    Hence a minimum count as well as a maximum length, bounded by
    the shortest segment the kernel's step is validated for; the figures on
    ``protocols/tube_fill.yaml`` are in ``docs/simulator.md``.
    """

    segment_length_m: float = 0.25
    """Longest segment; wave fronts are resolved to ≈ Δx / c (0.7 ms at 0.25 m). Tubes of 4 m and
    more are cut by this length (5 m: 20 segments)."""
    min_segments: int = 16
    """Fewest segments of a tube (unless ``min_segment_length_m`` forbids): keeps the early arrival
    of a short tube's front within the ±15 % of L/c the 5 m tube is held to (``protocols/tube_fill.yaml``). With the
    length floor below, 0.7 m tubes get 8 segments, 1 m 11, 2 m 16 (by length alone: 3, 4 and 8)."""
    min_segment_length_m: float = 0.0875
    """Shortest segment — the finest cut the kernel's fixed 50 µs step is validated for. The valve-end
    segment is integrated with its orifices linearly implicitly; the error of that step grows as the
    segment's volume shrinks (stiffer). ``tests/test_sim_reference.py`` holds the kernel to the
    ``solve_ivp`` reference at the valve ends: a 0.7 m tube in 8 segments (8.75 cm) is within its
    tolerances, in 11 (6.4 cm) it is not (1.4 % of supply RMS at valve B against 1 %; with 4× the
    sub-steps 0.8 %). The wave step's stability limit (Courant c·dt/Δx ≤ 1, c·dt = 17 mm) is far below."""
    max_segments: int = 24
    """Upper bound per tube (state size is fixed, ``benchctl.sim.model.NMAX``); longer tubes get
    longer segments."""
    min_length_m: float = 0.05
    """Shortest modelled tube: a valve fitted straight to the motor still has a fitting."""


def n_segments(length_m: float, disc: TubeDiscretisation) -> int:
    """Segments of a tube of ``length_m``: at most ``segment_length_m`` long, at least
    ``min_segments`` of them unless they would be shorter than ``min_segment_length_m``; 2 to
    ``max_segments``.

    Parameters
    ----------
    length_m : float
        Tube length, in m; below ``disc.min_length_m`` the tube is cut as if it had that length.
    disc : TubeDiscretisation
        The segment length, count and length bounds.

    Returns
    -------
    int
        Number of segments, 2 to ``disc.max_segments``.

    Examples
    --------
    >>> d = TubeDiscretisation()
    >>> [n_segments(L, d) for L in (0.05, 0.2, 0.7, 1.0, 2.0, 5.0, 6.0, 20.0)]
    [2, 2, 8, 11, 16, 20, 24, 24]
    """
    L = max(length_m, disc.min_length_m)
    by_length = math.ceil(L / disc.segment_length_m - 1e-9)
    by_count = min(disc.min_segments, math.floor(L / disc.min_segment_length_m + 1e-9))
    return int(min(disc.max_segments, max(2, by_length, by_count)))


@njit(cache=True, error_model="numpy")
def resistance_per_length(q_kg_s, D):
    """R_t [Pa s/m²] of §3.2.3 at mass flow ``q`` through a tube of diameter ``D``.

    Reynolds number Re = ρ|u|D/μ with u = q/(ρA), i.e. Re = |q| D/(A μ): the
    density cancels, so the resistance is a function of the mass flow alone.
    Laminar (Re ≤ 2000): 32 μ/D² (Hagen–Poiseuille); turbulent (Re ≥ 4000):
    0.158 μ Re^0.75/D² (Blasius' friction factor); interpolated linearly
    between (thesis §3.2.3; Re of its eq. 3.18). Written with the constants grouped as
    :func:`benchctl.sim.model._interfaces_general` evaluates them for a whole tube
    at once (one multiplication for Re, no division but the constants'), so both
    give the same value to the last bit.

    Parameters
    ----------
    q_kg_s : float
        Mass flow through the tube, in kg/s; only its magnitude matters.
    D : float
        Inner diameter of the tube, in m.

    Returns
    -------
    float
        The resistance R_t, in Pa s/m².

    Examples
    --------
    >>> D = 2.5e-3
    >>> resistance_per_length(1e-7, D) == laminar_resistance(D)
    True
    >>> resistance_per_length(1e-3, D) > 2 * resistance_per_length(1e-7, D)
    True
    """
    Re = abs(q_kg_s) * reynolds_per_flow(D)
    lam = laminar_resistance(D)
    if Re <= 2000.0:
        return lam
    sr = math.sqrt(Re)
    turb = turbulent_coefficient(D) * (sr * math.sqrt(sr))  # Re^0.75 as two square roots (no pow call)
    if Re >= 4000.0:
        return turb
    w = (Re - 2000.0) * (1.0 / 2000.0)  # linear blend across the transition region
    return lam + w * (turb - lam)


@njit(cache=True, error_model="numpy", inline="always")
def laminar_resistance(D):
    """32 μ/D², the laminar (Hagen–Poiseuille) resistance of :func:`resistance_per_length` [Pa s/m²].

    Parameters
    ----------
    D : float
        Inner diameter of the tube, in m.

    Returns
    -------
    float
        The laminar resistance, in Pa s/m².
    """
    return 32.0 * MU_AIR / (D * D)


@njit(cache=True, error_model="numpy", inline="always")
def reynolds_per_flow(D):
    """Re per unit mass flow, D/(A μ) [s/kg].

    Parameters
    ----------
    D : float
        Inner diameter of the tube, in m (A = pi D²/4).

    Returns
    -------
    float
        The Reynolds number per kg/s of mass flow, in s/kg.
    """
    return D / (0.25 * math.pi * D * D * MU_AIR)


@njit(cache=True, error_model="numpy", inline="always")
def turbulent_coefficient(D):
    """0.158 μ/D² of the turbulent resistance 0.158 μ Re^0.75/D² [Pa s/m²].

    Parameters
    ----------
    D : float
        Inner diameter of the tube, in m.

    Returns
    -------
    float
        The coefficient, in Pa s/m².
    """
    return 0.158 * MU_AIR / (D * D)


def delay_s(length_m: float) -> float:
    """Acoustic delay L/c of §3.2.3 [s].

    Parameters
    ----------
    length_m : float
        Tube length, in m.

    Returns
    -------
    float
        The delay, in s, at the speed of sound at ``T0``.
    """
    return length_m / SPEED_OF_SOUND


def attenuation(length_m: float, D: float, p_pa: float, q_kg_s: float = 0.0) -> float:
    """ψ = exp(−R_t R T L/(2 P c)) of eq. (3.19), for comparison with the simulated line.

    Parameters
    ----------
    length_m : float
        Tube length L, in m.
    D : float
        Inner diameter of the tube, in m.
    p_pa : float
        Line pressure P, in Pa, absolute.
    q_kg_s : float, optional
        Mass flow that sets R_t (:func:`resistance_per_length`), in kg/s; the default 0 gives the
        laminar resistance.

    Returns
    -------
    float
        The attenuation factor ψ, between 0 and 1 (dimensionless).
    """
    Rt = resistance_per_length(q_kg_s, D)
    return math.exp(-Rt * R_AIR * T0 * length_m / (2.0 * p_pa * SPEED_OF_SOUND))
