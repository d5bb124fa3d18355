"""Pressure dynamics of the tubes (thesis §4.2.3, result §4.3.3 / Fig. 4.9).

For every tube length (thesis: 1, 2 and 5 m) the tube between directional
valve A and motor inlet A is pressurised from the supply (exhaust closed, disc
brake on so the shaft stays put), then released at the inlet: valve A is
de-energised, venting the tube's near end into the exhaust line, and the
exhaust valve is opened. Near end = ``p_a_valve`` (valve end of the tube),
far end = ``p_a`` (motor inlet).
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from benchctl.plan import OpenLoopSequence, OperatorStep, Plan
from benchctl.protocol.common import TUBE_MAX_M, ProtocolBase, StrictModel

KIND = "tube_fill"


class TubeFillSettings(StrictModel):
    """Section ``tube_fill``."""

    lengths_m: list[Annotated[float, Field(gt=0, le=TUBE_MAX_M)]] = Field(
        [1.0, 2.0, 5.0], min_length=1, description="tube lengths [m] (thesis: 1, 2, 5)"
    )
    brake_ms: int = Field(50, ge=20, le=1000, description="disc brake engaged before the supply opens [ms]")
    pressurise_ms: int = Field(400, ge=50, le=10000, description="supply on, exhaust closed [ms]")
    release_ms: int = Field(300, ge=50, le=10000, description="after the release at the inlet [ms]")
    threshold: float = Field(
        0.05, gt=0, lt=0.5, description="fraction of the pressure step that marks a response's onset"
    )


class TubeFillAcceptance(StrictModel):
    """Section ``acceptance``: the far-end delay near L/c (§3.2.3) and growing with length."""

    delay_tolerance: float = Field(0.15, gt=0, le=1, description="allowed |delay − L/c| / (L/c)")
    check_lengths_m: list[Annotated[float, Field(gt=0, le=20)]] = Field(
        [1.0, 2.0, 5.0], description="lengths whose delay is held to the tolerance"
    )
    delay_increases_with_length: bool = Field(True, description="delay must grow with tube length")


class ProtocolModel(ProtocolBase):
    """A tube-fill protocol (``experiment: tube_fill``)."""

    experiment: Literal["tube_fill"] = Field(..., description="experiment kind: tube_fill")
    tube_fill: TubeFillSettings = Field(default_factory=TubeFillSettings, description="lengths and timing")
    acceptance: TubeFillAcceptance = Field(default_factory=TubeFillAcceptance, description="verdict")


def plan(protocol: ProtocolModel) -> Plan:
    """One sequence per length: brake, pressurise (dir +1, exhaust closed), release (dir 0, exhaust open).

    Parameters
    ----------
    protocol : ProtocolModel
        A validated tube-fill protocol (``brake_ms``, ``pressurise_ms``, ``release_ms`` in ms, ``lengths_m`` in m).

    Returns
    -------
    Plan
        Experiment ``tube_fill``: per length, an operator step and an :class:`OpenLoopSequence` with the
        inlet-A tube set to that length (seed ``protocol.seed + i`` for the i-th length): the brake engaged
        throughout, ``dir`` 0 and the exhaust closed (5 V) for ``brake_ms``, ``dir`` +1 for
        ``pressurise_ms``, then ``dir`` 0 with the exhaust fully open (10 V) for ``release_ms``.

    Examples
    --------
    >>> from benchctl.protocol import load_protocol
    >>> p = plan(load_protocol("protocols/tube_fill.yaml").model)
    >>> [s.setup.tube_a_m for s in p.steps if getattr(s, "kind", "") == "open_loop"]
    [1.0, 2.0, 5.0]
    """
    cfg = protocol.tube_fill
    base = protocol.bench.to_setup()
    k1, k2 = cfg.brake_ms, cfg.brake_ms + cfg.pressurise_ms
    n = k2 + cfg.release_ms
    d = np.zeros(n)
    d[k1:k2] = 1.0
    u = np.full(n, 5.0)
    u[k2:] = 10.0
    inputs = {"dir": d, "u_prop": u, "brake": np.ones(n)}
    steps: list = []
    for i, L in enumerate(cfg.lengths_m):
        steps.append(OperatorStep(f"Fit a {L:g} m tube between valve A and motor inlet A"))
        steps.append(
            OpenLoopSequence(
                name=f"tube_{L:g}m",
                inputs=inputs,
                seed=protocol.seed + i,
                trial=i,
                initial="vented",
                dir0=0,
                setup=dataclasses.replace(base, tube_a_m=L),
            )
        )
    return Plan(experiment=KIND, setup=base, steps=tuple(steps))
