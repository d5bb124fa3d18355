"""Motor speed and torque (thesis §4.2.2, result §4.3.2 / Fig. 4.8) and the free-running points of the datasheet.

At each supply pressure (thesis: 3 and 4 bar) the Prony brake is set from
loose to tight (thesis: five settings) and the motor runs with the exhaust
open until its speed is steady; each setting is repeated (thesis: five times).
On the rig the bolts are re-tightened by hand for every repeat, so the brake
torque scatters from repeat to repeat: the plan draws that scatter from the
protocol's seed (``repeat_scatter``, relative 1σ), and each repeat starts at a
seeded random shaft angle. Then the brake is taken off and the motor runs free
at the datasheet's drive pressures (NSK EX-203c: 0.25 and 0.4 MPa) while the
supply air is totalised (``m_supply_cum``) for the air consumption.

Trial numbering: loaded runs ``0 … P·S·R − 1`` (pressure, setting, repeat),
free-running runs follow.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from benchctl.plan import OpenLoopSequence, OperatorStep, Plan
from benchctl.protocol.common import P_ATM_PA, SUPPLY_MAX_BAR, ProtocolBase, StrictModel, cross_field_error

KIND = "torque_speed"


class TorqueSpeedSettings(StrictModel):
    """Section ``torque_speed``: the loaded runs."""

    supplies_bar: list[Annotated[float, Field(gt=0, le=SUPPLY_MAX_BAR)]] = Field(
        [3.0, 4.0], min_length=1, description="supply pressures, gauge [bar] (thesis: 3 and 4)"
    )
    brake_kinetic_mNm: list[Annotated[float, Field(ge=0, le=2000)]] = Field(
        [0.5, 6.0, 12.0, 18.0, 24.0],
        min_length=2,
        description="Prony brake settings from loose to tight, sliding torque [mN m] (thesis: 5 settings)",
    )
    static_to_kinetic: float = Field(
        7.32 / 5.37, ge=1.0, le=3.0, description="break-away / sliding torque of the brake (thesis brake: 7.32/5.37)"
    )
    repeats: int = Field(5, ge=1, le=100, description="repeats per setting (thesis: 5)")
    repeat_scatter: float = Field(
        0.08,
        ge=0,
        le=0.5,
        description="relative 1σ of the brake torque from repeat to repeat (bolts re-tightened by hand)",
    )
    run_ms: int = Field(3000, ge=200, le=60000, description="duration of one loaded run [ms]")
    average_ms: int = Field(800, ge=50, le=60000, description="last part of a run averaged for speed and torque [ms]")
    exhaust_u_V: float = Field(10.0, gt=5.0, le=10.0, description="exhaust valve command, open [V]")

    @model_validator(mode="after")
    def _ordered(self) -> "TorqueSpeedSettings":
        if any(b < a for a, b in zip(self.brake_kinetic_mNm, self.brake_kinetic_mNm[1:])):
            raise cross_field_error("brake_kinetic_mNm", "brake settings must go from loose to tight (non-decreasing)")
        if self.average_ms > self.run_ms:
            raise cross_field_error("average_ms", f"{self.average_ms} ms is longer than run_ms = {self.run_ms} ms")
        return self


class FreeRunningSettings(StrictModel):
    """Section ``free_running``: brake off, datasheet drive pressures, air consumption."""

    supplies_MPa: list[Annotated[float, Field(gt=0, le=SUPPLY_MAX_BAR / 10)]] = Field(
        [0.25, 0.4], description="drive pressures, gauge [MPa] (NSK EX-203c datasheet: 0.25 and 0.4)"
    )
    run_ms: int = Field(4000, ge=200, le=60000, description="duration of one free run [ms]")
    average_ms: int = Field(1000, ge=50, le=60000, description="last part averaged for speed and air flow [ms]")

    @model_validator(mode="after")
    def _avg(self) -> "FreeRunningSettings":
        if self.average_ms > self.run_ms:
            raise cross_field_error("average_ms", f"{self.average_ms} ms is longer than run_ms = {self.run_ms} ms")
        return self


class FreeRunningTarget(StrictModel):
    supply_MPa: float = Field(
        ..., gt=0, le=SUPPLY_MAX_BAR / 10, description="drive pressure the target belongs to [MPa gauge]"
    )
    speed_rpm: float = Field(..., gt=0, le=1e5, description="rated speed [rpm]")
    speed_tolerance: float = Field(0.15, gt=0, le=1, description="relative tolerance on speed")
    air_NL_min: float = Field(..., gt=0, le=1e4, description="rated air consumption [NL/min]")
    air_tolerance: float = Field(0.20, gt=0, le=1, description="relative tolerance on air consumption")


class TorqueSpeedAcceptance(StrictModel):
    """Section ``acceptance``: negative torque–speed slopes, free running within the datasheet tolerances."""

    negative_slope: bool = Field(True, description="every torque–speed fit must fall with speed")
    free_running: list[FreeRunningTarget] = Field(
        default_factory=lambda: [
            FreeRunningTarget(supply_MPa=0.25, speed_rpm=22000, air_NL_min=42),
            FreeRunningTarget(supply_MPa=0.4, speed_rpm=27000, air_NL_min=72),
        ],
        description="datasheet free-running figures and tolerances",
    )


class ProtocolModel(ProtocolBase):
    """A torque–speed protocol (``experiment: torque_speed``)."""

    experiment: Literal["torque_speed"] = Field(..., description="experiment kind: torque_speed")
    torque_speed: TorqueSpeedSettings = Field(default_factory=TorqueSpeedSettings, description="loaded runs")
    free_running: FreeRunningSettings = Field(default_factory=FreeRunningSettings, description="free runs")
    acceptance: TorqueSpeedAcceptance = Field(default_factory=TorqueSpeedAcceptance, description="verdict")


def loaded_runs(protocol: ProtocolModel) -> list[dict]:
    """The loaded runs in trial order: supply, nominal and drawn brake torque, start angle, seed.

    Parameters
    ----------
    protocol : ProtocolModel
        A validated torque-speed protocol; its ``seed`` seeds the draws.

    Returns
    -------
    list of dict
        One dict per run (supply, then setting, then repeat, the last varying fastest): ``supply_bar`` (gauge,
        in bar), ``setting`` (index into ``brake_kinetic_mNm``), ``repeat``, ``nominal_kinetic_mNm``,
        ``kinetic_mNm`` (nominal times ``max(0, 1 + repeat_scatter * N(0, 1))``) and ``static_mNm``
        (``kinetic_mNm * static_to_kinetic``), all in mN m, ``phi0_rad`` (uniform in [0, 2 pi), in rad) and ``seed``.
    """
    ts = protocol.torque_speed
    rng = np.random.default_rng(np.random.SeedSequence([protocol.seed, 0x7095]))
    out = []
    for p in ts.supplies_bar:
        for j, k in enumerate(ts.brake_kinetic_mNm):
            for r in range(ts.repeats):
                f = max(0.0, 1.0 + ts.repeat_scatter * float(rng.standard_normal()))
                out.append(
                    {
                        "supply_bar": p,
                        "setting": j,
                        "repeat": r,
                        "nominal_kinetic_mNm": k,
                        "kinetic_mNm": k * f,
                        "static_mNm": k * f * ts.static_to_kinetic,
                        "phi0_rad": float(rng.uniform(0, 2 * math.pi)),
                        "seed": int(rng.integers(2**31)),
                    }
                )
    return out


def plan(protocol: ProtocolModel) -> Plan:
    """Loaded runs at every pressure × setting × repeat, then the free runs.

    Parameters
    ----------
    protocol : ProtocolModel
        A validated torque-speed protocol.

    Returns
    -------
    Plan
        Experiment ``torque_speed``: an operator step at each new supply and brake setting, one
        :class:`OpenLoopSequence` per loaded run (see :func:`loaded_runs`) with its own supply (converted to Pa,
        absolute) and brake torque (converted to N m), then the free runs.

    Examples
    --------
    >>> from benchctl.protocol import load_protocol
    >>> p = plan(load_protocol("protocols/torque_speed.yaml").model)
    >>> sum(1 for s in p.steps if getattr(s, "kind", "") == "open_loop")
    52
    """
    base = protocol.bench.to_setup()
    ts, fr = protocol.torque_speed, protocol.free_running
    steps: list = []
    runs = loaded_runs(protocol)
    n = ts.run_ms
    loaded_in = {"dir": np.ones(n), "u_prop": np.full(n, ts.exhaust_u_V), "brake": np.zeros(n)}
    last = None
    for i, r in enumerate(runs):
        key = (r["supply_bar"], r["setting"])
        if key != last:
            steps.append(
                OperatorStep(
                    f"Supply {r['supply_bar']:g} bar; set the Prony brake to about "
                    f"{r['nominal_kinetic_mNm']:g} mN·m sliding torque; exhaust open"
                )
            )
            last = key
        setup = dataclasses.replace(
            base,
            p_supply_pa=r["supply_bar"] * 1e5 + P_ATM_PA,
            prony_static_Nm=r["static_mNm"] / 1e3,
            prony_kinetic_Nm=r["kinetic_mNm"] / 1e3,
        )
        steps.append(
            OpenLoopSequence(
                name=f"loaded_{r['supply_bar']:g}bar_s{r['setting']}_r{r['repeat']}",
                inputs=loaded_in,
                phi0_rad=r["phi0_rad"],
                seed=r["seed"],
                trial=i,
                initial="vented",
                dir0=1,
                setup=setup,
            )
        )
    steps.append(OperatorStep("Take the Prony brake off (free running); supply air through the flow meter"))
    m = fr.run_ms
    free_in = {"dir": np.ones(m), "u_prop": np.full(m, 10.0), "brake": np.zeros(m)}
    for j, p in enumerate(fr.supplies_MPa):
        setup = dataclasses.replace(base, p_supply_pa=p * 1e6 + P_ATM_PA, prony_static_Nm=0.0, prony_kinetic_Nm=0.0)
        steps.append(
            OpenLoopSequence(
                name=f"free_{p:g}MPa",
                inputs=free_in,
                seed=protocol.seed + 1000 + j,
                trial=len(runs) + j,
                initial="vented",
                dir0=1,
                setup=setup,
            )
        )
    return Plan(experiment=KIND, setup=base, steps=tuple(steps))
