"""Backlash: play in the coupling between the motor shaft and the encoder wheel, a dead band in the
measured angle at every reversal; its residual signature is an error concentrated after reversals."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import Bound, Effect, FitParam, kernel_term

P_FX_BACKLASH = 59
"""Kernel slot: the coupling's total play [rad]; 0: none."""


@dataclass(frozen=True)
class Backlash(Effect):
    """Play in the shaft coupling between motor and encoder wheel: a dead band at reversals.

    Default: 1°, *estimate*: a worn coupling (5.6 counts of the 2000-count encoder)."""

    gap_deg: float = 1.0

    name: ClassVar[str] = "backlash"
    bounds: ClassVar = {"gap_deg": Bound(0.0, 30.0, "deg", "play in a coupling is not negative and far below a turn")}
    slots: ClassVar = {"fx_backlash": P_FX_BACKLASH}
    fit: ClassVar = (FitParam("gap_deg", 0.0, 20.0, 0.5, 0.1, "angle"),)
    starts: ClassVar = ((0.0,), (0.3,), (1.0,), (2.0,))
    null: ClassVar = (0.0,)
    size_param: ClassVar = "gap_deg"
    signatures: ClassVar = {"reversal": 1}
    mechanical: ClassVar = True

    def slot_values(self) -> dict[str, float]:
        """The play in rad.

        Returns
        -------
        dict of str to float
            ``fx_backlash`` [rad].
        """
        return {"fx_backlash": math.radians(self.gap_deg)}

    @classmethod
    def guess(cls, torque: float = 1.0, speed: float = 1.0) -> list[float]:
        """A play of 0.5° (an angle: not scaled).

        Parameters
        ----------
        torque : float, optional
            Unused.
        speed : float, optional
            Unused.

        Returns
        -------
        list of float
            ``[gap_deg]``.
        """
        return [0.5]


@kernel_term
def coupling_play(wheel, phi, gap):
    """Encoder-wheel angle behind a coupling with play ``gap`` [rad].

    The wheel stays where it is while the shaft angle ``phi`` moves within ±gap/2 of it and is dragged
    along at the edge of the play; without play it is the shaft angle.

    Parameters
    ----------
    wheel : float
        Encoder-wheel angle before the update, in rad.
    phi : float
        Shaft angle, in rad.
    gap : float
        Total play of the coupling, in rad (``P[P_FX_BACKLASH]``); 0 or less means none.

    Returns
    -------
    float
        The new encoder-wheel angle, in rad, within ``phi ± gap/2``.

    Examples
    --------
    >>> coupling_play(0.0, 0.3, 0.0), coupling_play(0.0, 0.3, 1.0), coupling_play(0.0, 0.8, 1.0)
    (0.3, 0.0, 0.30000000000000004)
    """
    if gap <= 0.0:
        return phi
    lo = phi - 0.5 * gap
    hi = phi + 0.5 * gap
    if wheel < lo:
        return lo
    if wheel > hi:
        return hi
    return wheel


@kernel_term
def encoder_wheel(P, wheel, phi):
    """The encoder wheel's angle behind the effect's play (the shaft angle when off).

    Parameters
    ----------
    P : numpy.ndarray
        The simulator's parameter vector (:func:`benchctl.sim.model.pack`).
    wheel : float
        Encoder-wheel angle before the update [rad].
    phi : float
        Shaft angle [rad].

    Returns
    -------
    float
        :func:`coupling_play` with the play in ``P[P_FX_BACKLASH]`` [rad].
    """
    return coupling_play(wheel, phi, P[P_FX_BACKLASH])
