"""Positioning experiment (thesis ch. 5-6): closed-loop trials to random or listed set-points.

Each trial moves the shaft under the protocol's controller and is judged a
success when the angle error stays within ``positioning.tolerance_deg`` and is
reached within ``positioning.within_s``. The thesis reports, for valves close
to the motor (0.7 m tubes), 0.5 deg in 100 % of cases in most scenarios, and
with 5 m tubes 1 deg within 10 s in 90 % of cases.

This module has two parts: the protocol model (what a positioning YAML file
may say) and the plan (how it drives the bench).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Optional

import numpy as np

from pydantic import ConfigDict, Field, model_validator

from benchctl.control import ControllerConfig
from benchctl.plan import ClosedLoopTrials, Plan, TrialSpec
from benchctl.protocol.common import (
    ANGLE_MAX_DEG,
    Hint,
    ProtocolBase,
    StrictModel,
    cross_field_error,
    effects_json_schema,
)

KIND = "positioning"

# ============================================================================ protocol model

_DEG = Hint(unit="deg")


class RangeDeg(StrictModel):
    """A range of move sizes ``[min, max]`` in degrees of motor shaft angle."""

    min: Annotated[float, _DEG] = Field(..., gt=0, le=ANGLE_MAX_DEG, description="smallest move [deg], > 0")
    max: Annotated[float, _DEG] = Field(..., gt=0, le=ANGLE_MAX_DEG, description="largest move [deg], >= min")

    @model_validator(mode="after")
    def _ordered(self) -> "RangeDeg":
        if self.max < self.min:
            raise cross_field_error("max", f"max = {self.max:g} deg is below min = {self.min:g} deg")
        return self


class TrialsConfig(StrictModel):
    """Section ``trials``: how many trials, where they start and where they go.

    Give exactly one of ``move_deg`` and ``setpoints_deg``:

    * ``move_deg``: each trial moves by a size drawn uniformly from
      ``[min, max]``, in the sense given by ``direction``;
    * ``setpoints_deg``: the set-points (absolute shaft angles) are taken from
      the list in turn, cycling if ``count`` is larger.

    ``start: random`` starts each trial at rest at a random angle with the lines
    vented; ``start: previous`` continues from the state the previous trial
    left, pressures included.
    """

    model_config = ConfigDict(
        extra="forbid",
        allow_inf_nan=False,
        json_schema_extra={"oneOf": [{"required": ["move_deg"]}, {"required": ["setpoints_deg"]}]},
    )

    count: int = Field(..., ge=1, le=100_000, description="number of trials")
    start: Literal["random", "previous"] = Field(
        "random",
        description="'random': at rest at a random angle, lines vented; "
        "'previous': continue from where the previous trial ended",
    )
    move_deg: Optional[RangeDeg] = Field(None, description="range of move sizes [deg]; exclusive with setpoints_deg")
    setpoints_deg: Optional[list[Annotated[float, _DEG, Field(ge=-ANGLE_MAX_DEG, le=ANGLE_MAX_DEG)]]] = Field(
        None,
        min_length=1,
        description="explicit set-points (shaft angles) [deg], used in turn; exclusive with move_deg",
    )
    direction: Literal["both", "positive", "negative"] = Field(
        "both", description="sense of the moves drawn from move_deg: 'both' (random sign), 'positive' or 'negative'"
    )
    timeout_s: Annotated[
        float, Hint(unit="s", range="a trial's timeout must be greater than 0 s and at most 600 s")
    ] = Field(..., gt=0, le=600, description="duration of each trial [s]; the trial ends after this time")

    @model_validator(mode="after")
    def _one_target(self) -> "TrialsConfig":
        if self.move_deg is None and self.setpoints_deg is None:
            raise cross_field_error(
                "", "needs one of 'move_deg' (range of move sizes) or 'setpoints_deg' (list of set-points)"
            )
        if self.move_deg is not None and self.setpoints_deg is not None:
            raise cross_field_error("setpoints_deg", "give either 'move_deg' or 'setpoints_deg', not both")
        return self


class PositioningSettings(StrictModel):
    """Section ``positioning``: what counts as a successful trial."""

    tolerance_deg: Annotated[
        float,
        Hint(
            unit="deg",
            below="{value} deg: the positioning tolerance must be at least {limit} deg (the encoder resolves 0.18 deg)",
            above="{value} deg: the positioning tolerance must be at most {limit} deg",
        ),
    ] = Field(..., ge=0.01, le=45, description="allowed |final error| [deg], 0.01 <= tol <= 45 (thesis: 0.5 and 1)")
    within_s: Annotated[float, Hint(unit="s")] = Field(
        ..., gt=0, le=600, description="time by which the error must be within tolerance [s], at most trials.timeout_s"
    )


class PositioningAcceptance(StrictModel):
    """Section ``acceptance``: the run's verdict (exit code 0 if met, 1 if not)."""

    min_success_rate: Annotated[
        float, Hint(unit="", range="a success rate is a fraction between 0 and 1 (0.9 means 90 %)")
    ] = Field(..., ge=0, le=1, description="fraction of trials that must succeed, 0-1 (0.9 = 90 %)")
    max_time_to_tolerance_p90_s: Optional[Annotated[float, Hint(unit="s")]] = Field(
        None,
        gt=0,
        le=600,
        description="optional: 90th percentile of the time to reach tolerance must not exceed this [s]",
    )
    max_final_error_p95_deg: Optional[Annotated[float, Hint(unit="deg")]] = Field(
        None,
        gt=0,
        le=ANGLE_MAX_DEG,
        description="optional: 95th percentile of |final error| must not exceed this [deg]",
    )


class PronySetting(StrictModel):
    """One Prony brake setting of a sweep."""

    static_mNm: float = Field(..., ge=0, le=1000, description="break-away torque [mN m]")
    kinetic_mNm: float = Field(..., ge=0, le=1000, description="sliding torque [mN m]")


class BenchVariation(StrictModel):
    """One named bench of a sweep's ``variations``: the protocol's bench with only the keys given changed.

    ``effects`` is added to the protocol's own effects (an effect named in both takes these parameters).
    """

    name: str = Field(..., pattern=r"^[A-Za-z][A-Za-z0-9_.+]*$", description="scenario label (letters, digits, _ . +)")
    tube_length_m: Optional[Annotated[float, Field(gt=0, le=20)]] = Field(
        None, description="tube length [m], applied to the three tubes"
    )
    supply_bar: Optional[Annotated[float, Field(gt=0, le=6)]] = Field(None, description="supply pressure [bar gauge]")
    prony_brake: Optional[PronySetting] = Field(None, description="Prony brake setting")
    effects: dict[str, dict[str, float]] = Field(
        default_factory=dict,
        description="simulator effects switched on in this scenario, name -> {parameter: value}",
        json_schema_extra=lambda schema: effects_json_schema(schema),
    )

    @model_validator(mode="after")
    def _known_effects(self) -> "BenchVariation":
        from benchctl.sim import effects as fx

        for name, params in self.effects.items():
            try:
                fx.resolve_effects({name: params})
            except ValueError as exc:
                raise cross_field_error(f"effects.{name}", str(exc)) from None
        return self


class SweepConfig(StrictModel):
    """Section ``sweep`` (optional): the scenarios of a campaign.

    The product of the lists given expands into scenarios (an absent list keeps
    the protocol's own value). ``variations`` is one axis of that product whose
    entries are whole benches, each differing from the protocol's in the keys it
    names: the one-at-a-time design of a robustness campaign (thesis model, then
    each effect or setting alone). Each scenario is run as its own run folder, with
    its own ``results.json``, under one campaign folder (``benchctl campaign``);
    ``benchctl run`` ignores the sweep and runs the protocol as written.
    """

    tube_length_m: Optional[list[Annotated[float, Field(gt=0, le=20)]]] = Field(
        None, min_length=1, description="tube lengths [m], applied to the three tubes"
    )
    supply_bar: Optional[list[Annotated[float, Field(gt=0, le=6)]]] = Field(
        None, min_length=1, description="supply pressures [bar gauge]"
    )
    prony_brake: Optional[list[PronySetting]] = Field(None, min_length=1, description="Prony brake settings")
    variations: Optional[list[BenchVariation]] = Field(
        None, min_length=1, description="named benches, each the protocol's bench with the keys given changed"
    )
    controller: Optional[list[ControllerConfig]] = Field(
        None, min_length=1, description="controllers (each a full controller section)"
    )
    controller_names: Optional[list[Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_.+]*$")]]] = Field(
        None,
        description="labels of the controllers in the scenario names, one per entry of 'controller' "
        "(default: the kind, numbered when a kind appears twice)",
    )

    @model_validator(mode="after")
    def _labels(self) -> "SweepConfig":
        if self.controller_names is not None:
            if self.controller is None or len(self.controller_names) != len(self.controller):
                raise cross_field_error(
                    "controller_names",
                    f"{len(self.controller_names)} names for "
                    f"{len(self.controller or [])} controllers: give one name per controller",
                )
            if len(set(self.controller_names)) != len(self.controller_names):
                raise cross_field_error("controller_names", "controller names must differ")
        if self.variations is not None:
            names = [v.name for v in self.variations]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise cross_field_error("variations", f"variation names must differ: {', '.join(dup)} repeated")
        return self


class ProtocolModel(ProtocolBase):
    """A positioning protocol (``experiment: positioning``)."""

    experiment: Literal["positioning"] = Field(..., description="experiment kind: positioning")
    controller: ControllerConfig = Field(..., description="closed-loop controller; 'kind' selects which")
    trials: TrialsConfig = Field(..., description="number, start and targets of the trials")
    positioning: PositioningSettings = Field(..., description="success criterion of one trial")
    acceptance: PositioningAcceptance = Field(..., description="acceptance criterion of the run")
    sweep: Optional[SweepConfig] = Field(None, description="optional: scenarios of a campaign (benchctl campaign)")

    @model_validator(mode="after")
    def _judged_before_timeout(self) -> "ProtocolModel":
        if self.positioning.within_s > self.trials.timeout_s:
            raise cross_field_error(
                "positioning.within_s",
                f"{self.positioning.within_s:g} s is longer than trials.timeout_s = {self.trials.timeout_s:g} s: "
                f"a trial ends before it could be judged",
            )
        return self


# ============================================================================ scenarios


def _fmt(x: float) -> str:
    return f"{x:g}".replace(".", "p")


def scenarios(protocol: ProtocolModel) -> list[tuple[str, ProtocolModel]]:
    """Expand ``protocol.sweep`` into ``[(scenario_name, protocol_without_sweep), ...]``.

    Order: tube length, supply, Prony setting, variation, controller (the last
    varies fastest). Without a sweep: one scenario, the protocol itself.

    Parameters
    ----------
    protocol : ProtocolModel
        A validated positioning protocol, with or without a ``sweep`` section.

    Returns
    -------
    list of tuple of (str, ProtocolModel)
        The scenario name (the axis labels joined by ``-``: ``L<tube>m``, ``<supply>bar``,
        ``prony<static mN m>``, the variation name, the controller label; ``.`` written as ``p``) and a copy
        of the protocol with that bench and controller, named ``<protocol name>-<scenario name>`` and without
        ``sweep``.

    Examples
    --------
    >>> from benchctl.protocol import load_protocol
    >>> m = load_protocol("protocols/positioning_5m.yaml").model
    >>> m = m.model_copy(update={"sweep": SweepConfig(tube_length_m=[0.7, 5.0], supply_bar=[3.0, 4.0])})
    >>> [name for name, _ in scenarios(m)]
    ['L0p7m-3bar', 'L0p7m-4bar', 'L5m-3bar', 'L5m-4bar']
    """
    import itertools

    sw = protocol.sweep
    base = protocol.model_copy(update={"sweep": None})
    if sw is None:
        return [(protocol.name, base)]
    axes = []
    if sw.tube_length_m:
        axes.append([("L" + _fmt(v) + "m", ("tube", v)) for v in sw.tube_length_m])
    if sw.supply_bar:
        axes.append([(_fmt(v) + "bar", ("supply", v)) for v in sw.supply_bar])
    if sw.prony_brake:
        axes.append([("prony" + _fmt(p.static_mNm), ("prony", p)) for p in sw.prony_brake])
    if sw.variations:
        axes.append([(v.name, ("variation", v)) for v in sw.variations])
    if sw.controller:
        kinds = [c.kind for c in sw.controller]
        labels = sw.controller_names or [
            c.kind if kinds.count(c.kind) == 1 else f"{c.kind}{i}" for i, c in enumerate(sw.controller)
        ]
        axes.append([(label, ("controller", c)) for label, c in zip(labels, sw.controller)])
    out = []
    for combo in itertools.product(*axes):
        bench = base.bench.model_copy(deep=True)
        ctrl = base.controller
        for _, (what, v) in combo:
            if what == "tube":
                bench = _with_tubes(bench, v)
            elif what == "supply":
                bench = bench.model_copy(update={"supply_bar": v})
            elif what == "prony":
                bench = _with_prony(bench, v)
            elif what == "variation":
                bench = _with_variation(bench, v)
            else:
                ctrl = v
        name = "-".join(label for label, _ in combo)
        out.append(
            (name, base.model_copy(update={"bench": bench, "controller": ctrl, "name": f"{protocol.name}-{name}"}))
        )
    return out


def _with_tubes(bench, length_m: float):
    return bench.model_copy(
        update={
            "tubes": bench.tubes.model_copy(
                update={"inlet_a_m": length_m, "inlet_b_m": length_m, "exhaust_m": length_m}
            )
        }
    )


def _with_prony(bench, p: PronySetting):
    return bench.model_copy(
        update={
            "prony_brake": bench.prony_brake.model_copy(
                update={"static_mNm": p.static_mNm, "kinetic_mNm": p.kinetic_mNm}
            )
        }
    )


def _with_variation(bench, v: BenchVariation):
    """``bench`` with the keys ``v`` names changed (see :class:`BenchVariation`)."""
    if v.tube_length_m is not None:
        bench = _with_tubes(bench, v.tube_length_m)
    if v.supply_bar is not None:
        bench = bench.model_copy(update={"supply_bar": v.supply_bar})
    if v.prony_brake is not None:
        bench = _with_prony(bench, v.prony_brake)
    if v.effects:
        bench = bench.model_copy(update={"effects": {**bench.effects, **{k: dict(p) for k, p in v.effects.items()}}})
    return bench


# ============================================================================ plan


def plan(protocol: ProtocolModel) -> Plan:
    """The trials of a positioning campaign, drawn from the protocol's seed.

    Pure: the same protocol gives the same plan on every backend. Each trial
    gets its own seed (``numpy.random.SeedSequence(seed).spawn``) for the
    backend's per-trial randomness (sensor noise), so results do not depend on
    how trials are batched or distributed.

    Parameters
    ----------
    protocol : ProtocolModel
        A validated positioning protocol (its ``sweep``, if any, is not expanded here; see :func:`scenarios`).

    Returns
    -------
    Plan
        Experiment ``positioning``, the bench set-up in SI units and one :class:`ClosedLoopTrials` step of
        ``trials.count`` trials: a start angle drawn uniformly in [0, 2 pi) rad, then either the set-point of
        ``trials.setpoints_deg`` (cycled; converted to rad) or a move drawn uniformly between
        ``move_deg.min`` and ``move_deg.max`` degrees in the configured direction (converted to rad). The
        first trial always starts ``random``.

    Examples
    --------
    >>> from benchctl.protocol import load_protocol
    >>> p = plan(load_protocol("protocols/positioning_5m.yaml").model)
    >>> p.n_trials() == 200 and p.steps[0].trials[0].start == "random"
    True
    """
    tr = protocol.trials
    rng = np.random.default_rng(np.random.SeedSequence([protocol.seed, 0x5E7]))
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(protocol.seed).spawn(tr.count)]
    specs = []
    for i in range(tr.count):
        phi0 = float(rng.uniform(0.0, 2.0 * math.pi))
        if tr.setpoints_deg is not None:
            ref = math.radians(tr.setpoints_deg[i % len(tr.setpoints_deg)])
            move = None
            sign = 1.0
        else:
            size = float(rng.uniform(tr.move_deg.min, tr.move_deg.max))
            sign = {"positive": 1.0, "negative": -1.0}.get(tr.direction) or float(rng.choice([-1.0, 1.0]))
            move = math.radians(size) * sign
            ref = None
        start = tr.start if i > 0 else "random"
        specs.append(
            TrialSpec(
                index=i,
                start=start,
                timeout_s=tr.timeout_s,
                phi0_rad=phi0,
                phi_ref_rad=ref,
                move_rad=move,
                seed=seeds[i],
            )
        )
    controller = protocol.controller.model_dump(mode="json")
    return Plan(
        experiment=KIND,
        setup=protocol.bench.to_setup(),
        steps=(ClosedLoopTrials(trials=tuple(specs), controller=controller),),
    )
