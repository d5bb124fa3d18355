"""Properties of air used throughout the simulator (SI).

Sources: ISO 6358-1:2013 reference conditions for ``RHO0``/``T0``; ideal-gas
constant of dry air; dynamic viscosity of air at 20 °C (VDI Heat Atlas). The
polytropic index of the vane chambers is the thesis' value (§3.2.2, eq. 3.7); the
tube gas follows the isentropic index so that pressure waves travel at the
speed of sound, as §3.2.3 assumes for the tube delay L/c.
"""

from __future__ import annotations

import math

from benchctl.signals import P_ATM_PA

R_AIR = 287.05
"""Specific gas constant of dry air [J/(kg K)]."""
T0 = 293.15
"""Reference (and supply) temperature [K], ISO 6358 ANR conditions."""
P_ATM = P_ATM_PA
"""Atmospheric pressure [Pa] (:data:`benchctl.signals.P_ATM_PA`)."""
RHO0 = 1.185
"""Air density at the ISO 6358 reference conditions used here (1 atm, 20 °C, 65 % RH) [kg/m^3]."""
MU_AIR = 1.81e-5
"""Dynamic viscosity of air at 20 °C [Pa s]."""
N_POLY = 1.3
"""Polytropic index of the vane chambers (thesis §3.2.2, eq. 3.7: 'typically taken to be 1.3')."""
KAPPA = 1.4
"""Isentropic index of air; sets the wave speed in the tubes."""
SPEED_OF_SOUND = math.sqrt(KAPPA * R_AIR * T0)
"""Speed of sound at T0 [m/s] (≈ 343 m/s; thesis §3.2.3 uses it for the delay L/c)."""
NL_PER_KG = 1.0 / RHO0 * 1000.0
"""Normal litres per kg of air at the reference conditions [NL/kg]."""


def bar_gauge_to_pa(p_bar_gauge: float) -> float:
    """Gauge pressure in bar → absolute pressure in Pa.

    Parameters
    ----------
    p_bar_gauge : float
        Pressure above atmosphere, in bar (gauge).

    Returns
    -------
    float
        Absolute pressure, in Pa (``P_ATM`` added).
    """
    return p_bar_gauge * 1e5 + P_ATM


def pa_to_bar_gauge(p_pa: float) -> float:
    """Absolute pressure in Pa → gauge pressure in bar.

    Parameters
    ----------
    p_pa : float
        Pressure, in Pa, absolute.

    Returns
    -------
    float
        Pressure above atmosphere (``P_ATM``), in bar (gauge).
    """
    return (p_pa - P_ATM) / 1e5
