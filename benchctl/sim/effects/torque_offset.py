"""Torque offset: a constant load torque on the shaft (spring pre-load, gravity on an unbalanced
load, a load-cell bias); its residual signature is the equation error's mean."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import TORQUE_MAX_NM, Bound, Effect, FitParam, kernel_term

P_FX_OFFSET = 46
"""Kernel slot: the offset torque [N m], positive towards +φ."""


@dataclass(frozen=True)
class TorqueOffset(Effect):
    """Constant load torque (spring pre-load, gravity, sensor bias); signature: residual mean.

    Default: 2 mN m, *estimate* of a realistic size on this bench: twice the motor's own dry friction
    (:class:`benchctl.sim.friction.MechanicsParams`)."""

    torque_Nm: float = 2e-3

    name: ClassVar[str] = "torque_offset"
    bounds: ClassVar = {
        "torque_Nm": Bound(
            -TORQUE_MAX_NM, TORQUE_MAX_NM, "N·m", "a load torque of either sign within the bench's 2 N·m"
        )
    }
    slots: ClassVar = {"fx_offset": P_FX_OFFSET}
    fit: ClassVar = (FitParam("torque_Nm", -0.05, 0.05, 1e-3, 2e-4),)
    starts: ClassVar = ((-2e-3,), (1e-3,), (2e-3,))
    null: ClassVar = (0.0,)
    size_param: ClassVar = "torque_Nm"
    signatures: ClassVar = {"mean": 1, "sign_speed": 2}
    families: ClassVar = ("constant",)
    evidence: ClassVar = "family"
    mechanical: ClassVar = True


@kernel_term
def offset_torque(P):
    """The offset torque [N m] towards +φ (0 when the effect is off).

    Parameters
    ----------
    P : numpy.ndarray
        The simulator's parameter vector (:func:`benchctl.sim.model.pack`).

    Returns
    -------
    float
        ``P[P_FX_OFFSET]``.
    """
    return P[P_FX_OFFSET]
