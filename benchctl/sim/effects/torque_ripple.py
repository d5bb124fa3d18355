"""Torque ripple: an extra angle-periodic torque A sin(N_v φ + phase) at the vane count N_v = 5 per
revolution (vane wear, cogging: the motor's chambers repeat every 72°, thesis §3.2.1); its residual
signature is the equation error's harmonic 5 over angle."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import TORQUE_MAX_NM, Bound, Effect, FitParam, kernel_term, sin_cos_report
from benchctl.sim.geometry import N_VANES

P_FX_RIPPLE_A = 53
"""Kernel slot: the amplitude A [N m]; 0: the effect is off."""
P_FX_RIPPLE_PH = 54
"""Kernel slot: the phase [rad]."""
N_PER_REV = N_VANES
"""Harmonic per revolution: the motor's vane count (thesis §3.2.1)."""


@dataclass(frozen=True)
class TorqueRipple(Effect):
    """Extra angle-periodic torque A sin(N_v φ + phase), period 360°/N_v = 72° (vane wear, cogging).

    Default: 2 mN m, *estimate* of a realistic size on this bench: twice the motor's own dry friction
    (:class:`benchctl.sim.friction.MechanicsParams`)."""

    amplitude_Nm: float = 2e-3
    phase_deg: float = 0.0

    name: ClassVar[str] = "torque_ripple"
    bounds: ClassVar = {
        "amplitude_Nm": Bound(0.0, TORQUE_MAX_NM, "N·m", "an amplitude is not negative (the phase gives the sign)"),
        "phase_deg": Bound(-360.0, 360.0, "deg", "a phase within one turn"),
    }
    slots: ClassVar = {"fx_ripple_a": P_FX_RIPPLE_A, "fx_ripple_ph": P_FX_RIPPLE_PH}
    # fitted as a sin 5φ + b cos 5φ: linear in the torque, no phase wrap
    fit: ClassVar = (FitParam("sin_Nm", -0.05, 0.05, 1e-3, 1e-4), FitParam("cos_Nm", -0.05, 0.05, 1e-3, 1e-4))
    starts: ClassVar = ((0.0, 0.0),) + tuple(
        (a * math.cos(ph), a * math.sin(ph))
        for a in (1e-3, 2e-3, 4e-3)
        for ph in (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)
    )
    null: ClassVar = (0.0, 0.0)
    size_param: ClassVar = "amplitude_Nm"
    signatures: ClassVar = {"ripple_72deg": 1}
    families: ClassVar = (f"harmonic {N_PER_REV}",)
    evidence: ClassVar = "family"
    mechanical: ClassVar = True

    def slot_values(self) -> dict[str, float]:
        """Amplitude [N m] and phase [rad].

        Returns
        -------
        dict of str to float
            ``fx_ripple_a`` and ``fx_ripple_ph``.
        """
        return {"fx_ripple_a": self.amplitude_Nm, "fx_ripple_ph": math.radians(self.phase_deg)}

    @classmethod
    def from_fit(cls, values) -> dict[str, float]:
        """Amplitude and phase of the fitted sine and cosine parts.

        Parameters
        ----------
        values : sequence of float
            ``(sin_Nm, cos_Nm)`` [N m]: a sin 5φ + b cos 5φ.

        Returns
        -------
        dict of str to float
            ``amplitude_Nm`` [N m] and ``phase_deg`` [deg] of A sin(5φ + phase).
        """
        return {
            "amplitude_Nm": math.hypot(values[0], values[1]),
            "phase_deg": math.degrees(math.atan2(values[1], values[0])),
        }

    @classmethod
    def report(cls, values, se) -> dict:
        """Amplitude and phase with their σ (:func:`benchctl.sim.effects.base.sin_cos_report`).

        Parameters
        ----------
        values : sequence of float
            ``(sin_Nm, cos_Nm)`` [N m].
        se : sequence of float
            Their standard errors [N m].

        Returns
        -------
        dict
            ``amplitude_Nm`` and ``phase_deg``, each ``{"value", "se"}``.
        """
        return sin_cos_report(values, se)


@kernel_term
def ripple_torque(P, phi):
    """The ripple torque A sin(N_v φ + phase) [N m] at shaft angle ``phi`` (0 when off).

    Parameters
    ----------
    P : numpy.ndarray
        The simulator's parameter vector (:func:`benchctl.sim.model.pack`).
    phi : float
        Shaft angle [rad].

    Returns
    -------
    float
        The torque towards +φ [N m].
    """
    a = P[P_FX_RIPPLE_A]
    if a != 0.0:
        return a * math.sin(N_PER_REV * phi + P[P_FX_RIPPLE_PH])
    return 0.0
