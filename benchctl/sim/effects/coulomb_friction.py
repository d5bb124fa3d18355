"""Coulomb friction: extra dry friction with separate static (break-away) and kinetic (sliding)
levels, as a seal or a bearing adds; its residual signature is the equation error ∝ sign(φ̇)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import FRICTION_LEVEL, Effect, FitParam, kernel_term

P_FX_COUL_S = 47
"""Kernel slot: the extra break-away level [N m]."""
P_FX_COUL_K = 48
"""Kernel slot: the extra sliding level [N m]."""

KINETIC_NOTE = "not separable from f (kinetic level counted in f)"
"""Why a calibration reports no kinetic level of its own: a sliding level is the same term as f."""


@dataclass(frozen=True)
class CoulombFriction(Effect):
    """Extra dry friction with separate static and kinetic levels; signature: residual ∝ sign(φ̇).

    Defaults: 4 / 3 mN m, *estimate* of a realistic size on this bench: a few times the motor's own dry
    friction (:class:`benchctl.sim.friction.MechanicsParams`), the break-away a third above the sliding
    level."""

    static_Nm: float = 4e-3
    kinetic_Nm: float = 3e-3

    name: ClassVar[str] = "coulomb_friction"
    bounds: ClassVar = {"static_Nm": FRICTION_LEVEL, "kinetic_Nm": FRICTION_LEVEL}
    slots: ClassVar = {"fx_coul_s": P_FX_COUL_S, "fx_coul_k": P_FX_COUL_K}
    # the kinetic level of extra dry friction is the same term as f (not separable): fit the static excess
    fit: ClassVar = (FitParam("static_Nm", 0.0, 0.05, 1e-3, 2e-4),)
    starts: ClassVar = ((0.0,), (0.5e-3,), (1e-3,), (2e-3,), (4e-3,))
    null: ClassVar = (0.0,)
    size_param: ClassVar = "static_Nm"
    signatures: ClassVar = {"sign_speed": 1, "low_speed": 2}
    families: ClassVar = ("low speed",)
    evidence: ClassVar = "held_torque"
    mechanical: ClassVar = True

    @classmethod
    def from_fit(cls, values) -> dict[str, float]:
        """The fitted static excess, with a kinetic level of 0 (counted in f).

        Parameters
        ----------
        values : sequence of float
            ``(static_Nm,)`` [N m].

        Returns
        -------
        dict of str to float
            ``static_Nm`` and ``kinetic_Nm`` [N m].
        """
        return {"static_Nm": float(values[0]), "kinetic_Nm": 0.0}

    @classmethod
    def report(cls, values, se) -> dict:
        """The static excess with its σ, and ``kinetic_Nm`` 0 with a note (:data:`KINETIC_NOTE`).

        Parameters
        ----------
        values : sequence of float
            ``(static_Nm,)`` [N m].
        se : sequence of float
            Its standard error [N m].

        Returns
        -------
        dict
            ``static_Nm`` and ``kinetic_Nm``, each ``{"value", "se"}``.
        """
        return {
            "static_Nm": {"value": float(values[0]), "se": float(se[0])},
            "kinetic_Nm": {"value": 0.0, "se": None, "note": KINETIC_NOTE},
        }

    @classmethod
    def guess(cls, torque: float = 1.0, speed: float = 1.0) -> list[float]:
        """A static excess of 1 mN m × ``torque``.

        Parameters
        ----------
        torque : float, optional
            The record's torque unit over the thesis shaft's.
        speed : float, optional
            Unused.

        Returns
        -------
        list of float
            ``[static_Nm]`` [N m].
        """
        return [1e-3 * torque]


@kernel_term
def coulomb_levels(P):
    """The effect's extra break-away and sliding levels [N m] (0, 0 when off).

    Parameters
    ----------
    P : numpy.ndarray
        The simulator's parameter vector (:func:`benchctl.sim.model.pack`).

    Returns
    -------
    static : float
        Extra break-away level [N m].
    kinetic : float
        Extra sliding level [N m].
    """
    return P[P_FX_COUL_S], P[P_FX_COUL_K]
