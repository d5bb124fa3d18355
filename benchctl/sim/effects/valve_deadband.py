"""Valve dead band: the proportional valve stays shut for commands up to a threshold above its closed
point and opens over the rest of its range (a spool overlap); its residual signature is an error
correlated with the input at a lag (small commands move nothing)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import Bound, Effect, FitParam, kernel_term
from benchctl.sim.valves import U_FULL_V

P_FX_DEADBAND = 55
"""Kernel slot: the dead band's width above the closed point [V]; 0: the effect is off."""


@dataclass(frozen=True)
class ValveDeadband(Effect):
    """Proportional valve stays shut for |u − 5 V| below ``threshold_V``; opens from there.

    Default: 0.4 V, *estimate*: 8 % of the 5 V opening range, a spool overlap of the size
    proportional valves of this class show."""

    threshold_V: float = 0.4

    name: ClassVar[str] = "valve_deadband"
    bounds: ClassVar = {
        "threshold_V": Bound(0.0, 5.0, "V", "a dead band around the 5 V centre of the 0-10 V valve command")
    }
    slots: ClassVar = {"fx_deadband": P_FX_DEADBAND}
    fit: ClassVar = (FitParam("threshold_V", 0.0, 2.0, 0.3, 0.02),)
    starts: ClassVar = tuple((0.1 * 1.5**k,) for k in range(7))  # 0.1 … 1.14 V
    null: ClassVar = (0.0,)
    signatures: ClassVar = {"input_lag": 2}


@kernel_term
def deadband_command(u_V, u_closed_V, threshold_V):
    """The command the spool acts on with a dead band of ``threshold_V`` above the closed point: shut
    up to ``u_closed_V + threshold_V``, then rising linearly to full opening at
    :data:`benchctl.sim.valves.U_FULL_V`, so that the dead band delays the opening without capping it.

    Parameters
    ----------
    u_V : float
        Valve command, in V.
    u_closed_V : float
        Command at which the valve is closed, in V.
    threshold_V : float
        Width of the dead band above ``u_closed_V``, in V (``P[P_FX_DEADBAND]``); 0 or less leaves the
        command unchanged.

    Returns
    -------
    float
        The command the spool acts on, in V (``u_closed_V`` inside the dead band, and for commands below
        ``u_closed_V`` too).

    Examples
    --------
    >>> deadband_command(7.0, 5.0, 0.0), deadband_command(5.3, 5.0, 0.4), deadband_command(10.0, 5.0, 0.4)
    (7.0, 5.0, 10.0)
    """
    if threshold_V <= 0.0:
        return u_V
    span_V = U_FULL_V - u_closed_V - threshold_V
    if span_V <= 0.0:  # the dead band covers the whole opening range: the valve never opens
        return u_closed_V
    return u_closed_V + max(0.0, u_V - u_closed_V - threshold_V) * (U_FULL_V - u_closed_V) / span_V


@kernel_term
def spool_command(P, u_V, u_closed_V):
    """The command the proportional valve's spool acts on, with the effect's dead band (none when off).

    Parameters
    ----------
    P : numpy.ndarray
        The simulator's parameter vector (:func:`benchctl.sim.model.pack`).
    u_V : float
        Valve command after the spool's lag [V].
    u_closed_V : float
        Command at which the valve is closed [V].

    Returns
    -------
    float
        :func:`deadband_command` of ``u_V`` with the width in ``P[P_FX_DEADBAND]`` [V].
    """
    return deadband_command(u_V, u_closed_V, P[P_FX_DEADBAND])
