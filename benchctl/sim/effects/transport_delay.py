"""Transport delay: the valve commands take effect whole controller periods late (fieldbus cycle,
valve driver); its residual signature is an error correlated with the input at a lag. The backends
apply it to the command stream (:func:`benchctl.sim.model.transport_delay_ms`): it has no kernel slot."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import DELAY_MAX_S, Bound, Effect, FitParam


@dataclass(frozen=True)
class TransportDelay(Effect):
    """Extra pure delay between command and effect (fieldbus, valve driver).

    Default: 5 ms, *estimate*: a few EtherCAT cycles and a valve driver's input filter."""

    delay_s: float = 5e-3

    name: ClassVar[str] = "transport_delay"
    bounds: ClassVar = {
        "delay_s": Bound(0.0, DELAY_MAX_S, "s", "a delay is not negative and at most 1 s (1000 control periods)")
    }
    fit: ClassVar = (FitParam("delay_s", 0.0, 0.03, 5e-3, 1e-3),)
    starts: ClassVar = tuple((1e-3 * 1.7**k,) for k in range(6))  # 1 … 14 ms
    null: ClassVar = (0.0,)
    signatures: ClassVar = {"input_lag": 1}

    def delay_periods(self, period_s: float = 1e-3) -> int:
        """The delay in whole controller periods.

        Parameters
        ----------
        period_s : float, optional
            The controller period [s] (default 1 ms).

        Returns
        -------
        int
            ``delay_s / period_s`` rounded to the nearest integer.
        """
        return int(round(self.delay_s / period_s))
