"""Stribeck friction: dry friction that rises towards zero speed,
F(ω) = F_c + (F_s − F_c) exp(−(ω/v_s)²) (Armstrong-Hélouvry, Dupont & Canudas de Wit, "A survey of
models, analysis tools and compensation methods for the control of machines with friction",
Automatica 30(7), 1994); its residual signature is an equation error concentrated at low speed."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import FRICTION_LEVEL, Bound, Effect, FitParam, kernel_term
from benchctl.sim.effects.coulomb_friction import KINETIC_NOTE

P_FX_STR_S = 49
"""Kernel slot: the extra level at rest, F_s [N m]."""
P_FX_STR_K = 50
"""Kernel slot: the extra level at high speed, F_c [N m]."""
P_FX_STR_V = 51
"""Kernel slot: the Stribeck speed v_s [rad/s]; 0: the effect is off."""


@dataclass(frozen=True)
class StribeckFriction(Effect):
    """Friction rising towards zero speed: F_c + (F_s − F_c) exp(−(φ̇/v_s)²) (Armstrong-Hélouvry 1994).

    Defaults: 6 / 2 mN m at 5 rad/s, *estimate* of a realistic size on this bench: a break-away three
    times the sliding level, fading over the slow speeds a positioning move crosses."""

    static_Nm: float = 6e-3
    kinetic_Nm: float = 2e-3
    stribeck_speed_rad_s: float = 5.0

    name: ClassVar[str] = "stribeck_friction"
    bounds: ClassVar = {
        "static_Nm": FRICTION_LEVEL,
        "kinetic_Nm": FRICTION_LEVEL,
        "stribeck_speed_rad_s": Bound(
            1e-3, 1e4, "rad/s", "the Stribeck speed is positive and below the motor's free-running speed scale"
        ),
    }
    slots: ClassVar = {"fx_str_s": P_FX_STR_S, "fx_str_k": P_FX_STR_K, "fx_str_v": P_FX_STR_V}
    fit: ClassVar = (
        FitParam("static_Nm", 0.0, 0.05, 1e-3, 2e-4),
        FitParam("stribeck_speed_rad_s", 0.05, 200.0, 5.0, 0.2, "speed"),
    )
    starts: ClassVar = tuple((x, v) for x in (2e-3, 4e-3) for v in (2.0, 5.0, 20.0))
    null: ClassVar = (0.0, 5.0)
    size_param: ClassVar = "static_Nm"
    signatures: ClassVar = {"low_speed": 1}
    families: ClassVar = ("low speed",)
    evidence: ClassVar = "held_torque"
    mechanical: ClassVar = True

    @classmethod
    def from_fit(cls, values) -> dict[str, float]:
        """The fitted excess at rest and Stribeck speed, with a kinetic level of 0 (counted in f).

        Parameters
        ----------
        values : sequence of float
            ``(static_Nm, stribeck_speed_rad_s)`` [N m, rad/s].

        Returns
        -------
        dict of str to float
            ``static_Nm``, ``kinetic_Nm`` [N m] and ``stribeck_speed_rad_s`` [rad/s].
        """
        return {"static_Nm": float(values[0]), "kinetic_Nm": 0.0, "stribeck_speed_rad_s": float(values[1])}

    @classmethod
    def report(cls, values, se) -> dict:
        """The excess at rest and the Stribeck speed with their σ, and ``kinetic_Nm`` 0 with a note.

        Parameters
        ----------
        values : sequence of float
            ``(static_Nm, stribeck_speed_rad_s)``.
        se : sequence of float
            Their standard errors, same units.

        Returns
        -------
        dict
            ``static_Nm``, ``kinetic_Nm``, ``stribeck_speed_rad_s``, each ``{"value", "se"}``.
        """
        return {
            "static_Nm": {"value": float(values[0]), "se": float(se[0])},
            "kinetic_Nm": {"value": 0.0, "se": None, "note": KINETIC_NOTE},
            "stribeck_speed_rad_s": {"value": float(values[1]), "se": float(se[1])},
        }

    @classmethod
    def guess(cls, torque: float = 1.0, speed: float = 1.0) -> list[float]:
        """An excess of 2 mN m × ``torque`` fading at 5 rad/s × ``speed``.

        Parameters
        ----------
        torque : float, optional
            The record's torque unit over the thesis shaft's.
        speed : float, optional
            The record's speed unit over the thesis shaft's.

        Returns
        -------
        list of float
            ``[static_Nm, stribeck_speed_rad_s]``.
        """
        return [2e-3 * torque, 5.0 * speed]


@kernel_term
def stribeck_levels(P):
    """The effect's extra break-away level and its sliding level far from rest [N m].

    Parameters
    ----------
    P : numpy.ndarray
        The simulator's parameter vector (:func:`benchctl.sim.model.pack`).

    Returns
    -------
    static : float
        F_s [N m].
    kinetic : float
        F_c [N m].
    """
    return P[P_FX_STR_S], P[P_FX_STR_K]


@kernel_term
def stribeck_excess(P, omega):
    """The sliding friction's rise at speed ``omega``: (F_s − F_c) exp(−(ω/v_s)²) [N m], 0 when off.

    Parameters
    ----------
    P : numpy.ndarray
        The simulator's parameter vector (:func:`benchctl.sim.model.pack`).
    omega : float
        Shaft speed [rad/s].

    Returns
    -------
    float
        The excess over F_c [N m].
    """
    v = P[P_FX_STR_V]
    if v > 0.0:
        x = omega / v
        return (P[P_FX_STR_S] - P[P_FX_STR_K]) * math.exp(-x * x)
    return 0.0
