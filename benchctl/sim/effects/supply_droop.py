"""Supply droop: the supply pressure sags with the flow drawn (regulator droop, line resistance) and
recovers with a first-order time constant; its residual signature is an error that grows with the flow."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import Bound, Effect, FitParam, kernel_term

P_FX_DROOP_R = 57
"""Kernel slot: the droop resistance R [Pa s/kg]; 0: the effect is off."""
P_FX_DROOP_TAU = 58
"""Kernel slot: the recovery time constant τ [s]."""


@dataclass(frozen=True)
class SupplyDroop(Effect):
    """Supply pressure sags with flow (regulator droop and line resistance), first-order recovery.

    Defaults: R = 1e8 Pa s/kg (0.1 bar at 0.1 g/s) and τ = 20 ms,
    *estimates* of a small regulator behind a few metres of line."""

    resistance_Pa_s_kg: float = 1.0e8
    time_constant_s: float = 0.02

    name: ClassVar[str] = "supply_droop"
    bounds: ClassVar = {
        "resistance_Pa_s_kg": Bound(
            0.0, 1e10, "Pa·s/kg", "a line resistance is not negative; 1e10 drops 10 bar at 1 g/s"
        ),
        "time_constant_s": Bound(1e-3, 100.0, "s", "a recovery time of at least one 1 ms control period"),
    }
    slots: ClassVar = {"fx_droop_r": P_FX_DROOP_R, "fx_droop_tau": P_FX_DROOP_TAU}
    fit: ClassVar = (
        FitParam("resistance_Pa_s_kg", 0.0, 2e9, 1e8, 5e6),
        FitParam("time_constant_s", 1e-3, 0.5, 0.02, 2e-3),
    )
    starts: ClassVar = tuple((r, tau) for r in (2e7, 6e7, 1.8e8, 5.4e8) for tau in (0.01, 0.04))
    null: ClassVar = (0.0, 0.02)
    signatures: ClassVar = {"flow": 1}


@kernel_term
def droop(P, p_set, m_supply):
    """The supply pressure the regulator relaxes towards, p_set − R ṁ, and its time constant τ.

    Parameters
    ----------
    P : numpy.ndarray
        The simulator's parameter vector (:func:`benchctl.sim.model.pack`).
    p_set : float
        The regulator's set pressure [Pa abs].
    m_supply : float
        Mass flow drawn from the supply [kg/s].

    Returns
    -------
    target : float
        The pressure the supply follows [Pa abs] (``p_set`` when the effect is off).
    tau : float
        Its time constant [s] (at least 1 ms, :attr:`SupplyDroop.bounds`); 0 when the effect is off
        (the resistance is not positive): the supply then holds its pressure.
    """
    r = P[P_FX_DROOP_R]
    if r > 0.0:
        return p_set - r * m_supply, P[P_FX_DROOP_TAU]
    return p_set, 0.0
