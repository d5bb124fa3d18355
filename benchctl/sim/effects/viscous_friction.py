"""Viscous friction: extra friction ∝ φ̇ (a grease film, a seal); its residual signature is the
equation error ∝ φ̇. On mechanics-only records it is the same term as the nominal ``c``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import Bound, Effect, kernel_term

P_FX_VISC = 52
"""Kernel slot: the extra viscous coefficient [N m s]."""


@dataclass(frozen=True)
class ViscousFriction(Effect):
    """Extra friction ∝ φ̇; signature: residual ∝ φ̇.

    Default: 1e-5 N m s, *estimate*: about the motor's own viscous coefficient
    (:class:`benchctl.sim.friction.MechanicsParams`)."""

    coefficient_Nm_s: float = 1e-5

    name: ClassVar[str] = "viscous_friction"
    bounds: ClassVar = {
        "coefficient_Nm_s": Bound(
            0.0, 0.01, "N·m·s", "viscous friction dissipates (not negative); 0.01 N·m·s is already 2 N·m at 200 rad/s"
        )
    }
    slots: ClassVar = {"fx_visc": P_FX_VISC}
    signatures: ClassVar = {"speed": 1}
    mechanical: ClassVar = True
    absorbed_by: ClassVar = "c"


@kernel_term
def viscous_coefficient(P):
    """The effect's extra viscous coefficient [N m s] (0 when off).

    Parameters
    ----------
    P : numpy.ndarray
        The simulator's parameter vector (:func:`benchctl.sim.model.pack`).

    Returns
    -------
    float
        ``P[P_FX_VISC]``.
    """
    return P[P_FX_VISC]
