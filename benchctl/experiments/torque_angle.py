"""Torque–angle relation (thesis §4.2.1, result §4.3.1 / Fig. 4.7).

The Prony brake is tightened above the motor's stall torque so the shaft stays
put, the supply is set to 4 bar with the exhaust open, and the shaft is stepped
by hand through two full turns; the load-cell torque is read at every step once
it has settled. On the simulator the hand is the ``phi_drive`` input (the shaft
is positioned, the chambers follow); on the rig it is an operator step.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from benchctl.plan import OpenLoopSequence, OperatorStep, Plan
from benchctl.protocol.common import ANGLE_MAX_DEG, Hint, ProtocolBase, StrictModel, cross_field_error

KIND = "torque_angle"

#: Smallest Prony break-away torque accepted as "above stall" [mN m] (stall ≈ tens of mN m at 4 bar).
MIN_BRAKE_ABOVE_STALL_MNM = 50.0


class TorqueAngleSettings(StrictModel):
    """Section ``torque_angle``: how the shaft is stepped and read."""

    turns: Annotated[float, Hint(unit="rev")] = Field(
        2.0, gt=0, le=10, description="full turns stepped through (thesis: 2)"
    )
    step_deg: Annotated[
        float, Hint(unit="deg", range="the angle step must be between 0.18 deg (encoder) and 1 deg")
    ] = Field(1.0, ge=0.18, le=1.0, description="angle step [deg], 1 deg or finer")
    dwell_ms: int = Field(40, ge=4, le=5000, description="time at each angle [ms]")
    settle_ms: int = Field(
        20, ge=1, le=5000, description="last part of each dwell averaged for the settled torque [ms], <= dwell_ms"
    )
    pressurise_ms: int = Field(500, ge=10, le=10000, description="time with supply on before the first reading [ms]")
    exhaust_u_V: Annotated[float, Hint(unit="V")] = Field(
        10.0, gt=5.0, le=10.0, description="exhaust valve command (open, > 5 V)"
    )
    phi0_deg: Annotated[float, Hint(unit="deg")] = Field(
        0.0, ge=-ANGLE_MAX_DEG, le=ANGLE_MAX_DEG, description="starting shaft angle [deg]"
    )

    @model_validator(mode="after")
    def _settle_in_dwell(self) -> "TorqueAngleSettings":
        if self.settle_ms > self.dwell_ms:
            raise cross_field_error("settle_ms", f"{self.settle_ms} ms is longer than dwell_ms = {self.dwell_ms} ms")
        return self


class TorqueAngleAcceptance(StrictModel):
    """Section ``acceptance``: the detected period must match the vane pitch (§4.3.1: a drop every 72°)."""

    period_deg: float = Field(72.0, gt=0, le=360, description="expected period [deg] (360°/5 vanes = 72°)")
    period_tolerance_deg: float = Field(5.0, gt=0, le=90, description="allowed |detected − expected| [deg]")
    min_torque_mean_mNm: float = Field(
        7.32, ge=0, le=2000, description="mean stall torque must exceed this [mN m] (Prony break-away 7.32)"
    )


class ProtocolModel(ProtocolBase):
    """A torque–angle protocol (``experiment: torque_angle``)."""

    experiment: Literal["torque_angle"] = Field(..., description="experiment kind: torque_angle")
    torque_angle: TorqueAngleSettings = Field(default_factory=TorqueAngleSettings, description="stepping and reading")
    acceptance: TorqueAngleAcceptance = Field(default_factory=TorqueAngleAcceptance, description="verdict of the run")

    @model_validator(mode="after")
    def _brake_above_stall(self) -> "ProtocolModel":
        if self.bench.prony_brake.static_mNm < MIN_BRAKE_ABOVE_STALL_MNM:
            raise cross_field_error(
                "bench.prony_brake.static_mNm",
                f"{self.bench.prony_brake.static_mNm:g} mN·m: the torque–angle experiment needs the Prony brake "
                f"tightened above the motor's stall torque (at least {MIN_BRAKE_ABOVE_STALL_MNM:g} mN·m)",
            )
        return self


def schedule(cfg: TorqueAngleSettings) -> tuple[int, int]:
    """(number of angle steps, samples before the first step) of the stepping sequence.

    Parameters
    ----------
    cfg : TorqueAngleSettings
        The ``torque_angle`` section (``turns``, ``step_deg`` in degrees, ``pressurise_ms``).

    Returns
    -------
    n_steps : int
        Number of angles visited, ``round(turns * 360 / step_deg) + 1`` (both ends included).
    n_lead : int
        Samples (1 ms each) at the start angle before the first step: ``pressurise_ms``.
    """
    n = int(round(cfg.turns * 360.0 / cfg.step_deg)) + 1
    return n, cfg.pressurise_ms


def plan(protocol: ProtocolModel) -> Plan:
    """Pressurise with the exhaust open, then step the shaft (``phi_drive``) and dwell at each angle.

    Parameters
    ----------
    protocol : ProtocolModel
        A validated torque-angle protocol.

    Returns
    -------
    Plan
        Experiment ``torque_angle``, the bench set-up in SI units, the operator step and one
        :class:`OpenLoopSequence` whose ``phi_drive`` (in rad, one value per 1 ms sample) holds the start
        angle for ``pressurise_ms``, then each angle for ``dwell_ms``; ``dir`` +1, ``u_prop`` at
        ``exhaust_u_V`` (in V), brake off.

    Examples
    --------
    >>> from benchctl.protocol import load_protocol
    >>> p = plan(load_protocol("protocols/torque_angle.yaml").model)
    >>> seq = p.steps[-1]
    >>> len(seq.inputs["phi_drive"]) == 500 + 721 * 40
    True
    """
    cfg = protocol.torque_angle
    n, k0 = schedule(cfg)
    phi0 = math.radians(cfg.phi0_deg)
    angles = phi0 + np.radians(cfg.step_deg) * np.arange(n)
    phi = np.concatenate([np.full(k0, phi0), np.repeat(angles, cfg.dwell_ms)])
    T = phi.size
    inputs = {"dir": np.ones(T), "u_prop": np.full(T, cfg.exhaust_u_V), "brake": np.zeros(T), "phi_drive": phi}
    steps = (
        OperatorStep(
            f"Tighten the Prony brake above stall torque "
            f"({protocol.bench.prony_brake.static_mNm:g} mN·m), supply {protocol.bench.supply_bar:g} bar, "
            f"exhaust open; step the shaft by hand {cfg.step_deg:g}° at a time through {cfg.turns:g} turns"
        ),
        OpenLoopSequence(
            name="torque_angle", inputs=inputs, phi0_rad=phi0, seed=protocol.seed, trial=0, initial="vented", dir0=1
        ),
    )
    return Plan(experiment=KIND, setup=protocol.bench.to_setup(), steps=steps)
