"""Valves: ISO 6358 orifice flow, the Festo 3/2 directional valves and the Camozzi proportional valve.

References
----------
ISO 6358-1:2013, *Pneumatic fluid power — Determination of flow-rate
characteristics of components using compressible fluids*: sonic conductance C,
critical pressure ratio b, and the laminar linearisation close to equal pressures.
Thesis §3.2.4 and §3.3.1 for the valve topology and datasheet figures.
"""

from __future__ import annotations

from numba import njit

import math
from dataclasses import dataclass

import numpy as np

from benchctl.sim.gas import RHO0

DM3_S_BAR = 1e-3 / 1e5
"""Unit of sonic conductance in datasheets, dm³/(s·bar), in m³/(s·Pa)."""


@dataclass(frozen=True)
class DirectionalValveParams:
    """Festo MHE3-MS1H-3/2G-M7-K, 3/2 normally closed (thesis §3.3.1).

    Energised: supply → inlet tube. De-energised: inlet tube → vent port, which
    is piped to the exhaust line (thesis §3.2.4, Fig. 3.10), so the unused inlet sits
    at exhaust pressure.
    """

    conductance_dm3_s_bar: float = 0.8
    """C, estimate from the nominal 200 NL/min (thesis §3.3.1)."""
    critical_ratio: float = 0.3
    """b — estimate, typical of small solenoid and proportional valves (ISO 6358 b ≈ 0.2–0.4)."""
    switching_time_s: float = 3e-3
    """Datasheet response time; modelled as a linear ramp of the spool over this time."""


@dataclass(frozen=True)
class ProportionalValveParams:
    """Camozzi LRWA 0–10 V flow-control valve on the exhaust (thesis §3.3.1, §4.2.4).

    Closed at and below 5 V; above 5 V it opens to atmosphere with a conductance
    that is a third-order polynomial of the normalised command
    x = (u − 5 V)/5 V (the datasheet's third-order voltage–flow relation, §4.2.4):
    C(u) = C_max (a₁x + a₂x² + a₃x³)/(a₁ + a₂ + a₃).
    """

    conductance_dm3_s_bar: float = 2.3
    """C_max fully open — estimate from the nominal 610 NL/min (thesis §3.3.1)."""
    critical_ratio: float = 0.3
    """b — estimate, typical of small solenoid and proportional valves (ISO 6358 b ≈ 0.2–0.4)."""
    poly: tuple[float, float, float] = (0.1, 0.3, 0.6)
    """(a₁, a₂, a₃) of the opening characteristic — estimate of the datasheet curve's shape."""
    spool_time_constant_s: float = 10e-3
    """First-order spool lag — estimate (~10 ms for a small proportional spool; not in the datasheet figures the thesis gives)."""
    u_closed_V: float = 5.0
    """Command at which the valve is closed (§3.3.1)."""


LAMINAR_RATIO = 0.999
"""Pressure ratio above which the ISO 6358 curve is replaced by its laminar linearisation."""


@njit(cache=True, error_model="numpy")
def iso6358_flow(p_up, p_dn, C, b):
    """Mass flow through an orifice from ``p_up`` to ``p_dn`` [kg/s], signed (ISO 6358).

    Choked (p_dn/p_up ≤ b): ṁ = C p_up ρ₀ √(T₀/T_up);
    subsonic: ṁ = C p_up ρ₀ √(T₀/T_up) √(1 − ((r − b)/(1 − b))²);
    for r > 0.999 the curve is continued linearly to zero at r = 1 so the flow is
    smooth in the pressure difference. Upstream temperature is T₀ (isothermal
    supply assumption, thesis §3.2.2). Flow reverses sign when ``p_dn > p_up``.
    ``C`` in m³/(s·Pa).

    Parameters
    ----------
    p_up : float
        Pressure on the side the flow is counted from, in Pa, absolute.
    p_dn : float
        Pressure on the other side, in Pa, absolute.
    C : float
        Sonic conductance, in m³/(s·Pa); 0 or less gives no flow.
    b : float
        Critical pressure ratio (dimensionless, between 0 and 1).

    Returns
    -------
    float
        Mass flow, in kg/s: positive from ``p_up`` to ``p_dn``, negative the other way, 0 when the higher
        pressure is not positive.
    """
    sgn = 1.0
    hi, lo = p_up, p_dn
    if p_dn > p_up:
        sgn = -1.0
        hi, lo = p_dn, p_up
    if hi <= 0.0 or C <= 0.0:
        return 0.0
    r = lo / hi
    base = C * hi * RHO0
    if r <= b:
        phi = 1.0
    elif r < LAMINAR_RATIO:
        x = (r - b) / (1.0 - b)
        phi = math.sqrt(1.0 - x * x)
    else:
        x = (LAMINAR_RATIO - b) / (1.0 - b)
        phi = math.sqrt(1.0 - x * x) * (1.0 - r) / (1.0 - LAMINAR_RATIO)
    return sgn * base * phi


@njit(cache=True, error_model="numpy")
def iso6358_flow_slope(p_up, p_dn, C, b, wrt_up):
    """Flow (as :func:`iso6358_flow`) and the magnitude of its derivative [kg/(s Pa)].

    The derivative is taken with respect to ``p_up`` (``wrt_up``) or ``p_dn``,
    analytically on the same three branches (choked, subsonic ellipse, laminar
    continuation): with ṁ = C ρ₀ p_hi φ(r), r = p_lo/p_hi,
    ∂ṁ/∂p_lo = C ρ₀ φ'(r) and ∂ṁ/∂p_hi = C ρ₀ (φ(r) − r φ'(r)).
    The compiled kernel uses it for the linearly implicit valve-end update.

    Parameters
    ----------
    p_up : float
        Pressure on the side the flow is counted from, in Pa, absolute.
    p_dn : float
        Pressure on the other side, in Pa, absolute.
    C : float
        Sonic conductance, in m³/(s·Pa); 0 or less gives no flow and no slope.
    b : float
        Critical pressure ratio (dimensionless, between 0 and 1).
    wrt_up : bool
        True: the derivative with respect to ``p_up``; False: with respect to ``p_dn``.

    Returns
    -------
    f : float
        Mass flow, in kg/s, as :func:`iso6358_flow` (positive from ``p_up`` to ``p_dn``).
    k : float
        Magnitude of the flow's derivative with respect to the chosen pressure, in kg/(s·Pa).

    Examples
    --------
    >>> f, k = iso6358_flow_slope(5e5, 4.9e5, 1e-8, 0.3, False)
    >>> h = 1.0
    >>> round(k / ((iso6358_flow(5e5, 4.9e5, 1e-8, 0.3) - iso6358_flow(5e5, 4.9e5 + h, 1e-8, 0.3)) / h), 4)
    1.0
    """
    sgn = 1.0
    hi, lo = p_up, p_dn
    node_hi = wrt_up
    if p_dn > p_up:
        sgn = -1.0
        hi, lo = p_dn, p_up
        node_hi = not wrt_up
    if hi <= 0.0 or C <= 0.0:
        return 0.0, 0.0
    r = lo / hi
    base = C * RHO0
    if r <= b:
        phi = 1.0
        dphi = 0.0
    elif r < LAMINAR_RATIO:
        x = (r - b) / (1.0 - b)
        phi = math.sqrt(1.0 - x * x)
        dphi = -x / (phi * (1.0 - b))
    else:
        x = (LAMINAR_RATIO - b) / (1.0 - b)
        phil = math.sqrt(1.0 - x * x)
        phi = phil * (1.0 - r) / (1.0 - LAMINAR_RATIO)
        dphi = -phil / (1.0 - LAMINAR_RATIO)
    f = sgn * base * hi * phi
    k = abs(base * (phi - r * dphi)) if node_hi else abs(base * dphi)
    return f, k


U_FULL_V = 10.0
"""The proportional valve's command for full opening to the atmosphere [V]: a 0–10 V input, closed at
5 V, opening proportionally above (Camozzi LRWA0-34-A-10; thesis §3.3.1)."""


@njit(cache=True, error_model="numpy")
def proportional_opening(u_V, poly0, poly1, poly2, u_closed_V=5.0):
    """Normalised conductance 0…1 of the proportional valve at command ``u_V`` (third order).

    Parameters
    ----------
    u_V : float
        Valve command, in V.
    poly0, poly1, poly2 : float
        Coefficients a₁, a₂, a₃ of the opening characteristic (``ProportionalValveParams.poly``).
    u_closed_V : float, optional
        Command at which the valve is closed, in V (default 5 V).

    Returns
    -------
    float
        C/C_max: 0 at and below ``u_closed_V``, 1 at :data:`U_FULL_V` and above, the normalised
        polynomial of x = (u − u_closed)/(U_FULL_V − u_closed) between.
    """
    x = (u_V - u_closed_V) / (U_FULL_V - u_closed_V)
    if x <= 0.0:
        return 0.0
    if x > 1.0:
        x = 1.0
    return (poly0 * x + poly1 * x * x + poly2 * x * x * x) / (poly0 + poly1 + poly2)


def normal_litres_per_min(mdot_kg_s):
    """Mass flow [kg/s] → NL/min at the ISO 6358 reference density.

    Parameters
    ----------
    mdot_kg_s : float or array_like
        Mass flow, in kg/s.

    Returns
    -------
    numpy.ndarray
        Volume flow at the reference conditions (``RHO0``), in NL/min, of the shape of ``mdot_kg_s``
        (0-d for a scalar).
    """
    return np.asarray(mdot_kg_s) / RHO0 * 1000.0 * 60.0
