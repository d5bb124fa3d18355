"""Brake delay: the disc brake engages and releases later than its nominal delay (a lower coil
voltage, a wider air gap, wear). It replaces the thesis model's brake delay slot; the brake
controller's stops come late."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import DELAY_MAX_S, Bound, Effect


@dataclass(frozen=True)
class BrakeDelay(Effect):
    """The disc brake engages and releases after ``delay_s`` instead of the nominal 15 ms
    (:class:`benchctl.sim.friction.DiscBrakeParams`): a lower coil voltage, a wider air gap or wear.
    Default: twice the nominal delay."""

    delay_s: float = 30e-3

    name: ClassVar[str] = "brake_delay"
    bounds: ClassVar = {
        "delay_s": Bound(0.0, DELAY_MAX_S, "s", "a delay is not negative and at most 1 s (1000 control periods)")
    }

    def write(self, P, pidx=None) -> None:
        """Replace the thesis model's brake delay.

        Parameters
        ----------
        P : numpy.ndarray
            Parameter vector of shape (N_PARAM,).
        pidx : mapping
            Slot name → index of the parameter vector (:data:`benchctl.sim.model.PIDX`): the delay goes
            into ``brake_delay``.
        """
        P[pidx["brake_delay"]] = self.delay_s
