"""Protocol sections shared by every experiment kind: the bench set-up, the rig and the base model.

Units are in the field names (``supply_bar``, ``exhaust_m``, ``static_mNm``);
:meth:`BenchConfig.to_setup` converts to the SI :class:`benchctl.plan.BenchSetup`
the backends use. Every model forbids unknown keys, so a typo in a protocol is
an error rather than a silently ignored setting.

Two helpers let models give the loader physical wording for their errors:

* :class:`Hint`, put in a field's ``Annotated[...]`` metadata, supplies the unit
  and the sentence used when a value is out of range;
* :func:`cross_field_error`, raised from a ``model_validator``, pins an error
  that involves several fields to the one field the user should change.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from typing import Annotated, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from pydantic_core import PydanticCustomError

from benchctl.plan import BenchSetup
from benchctl.signals import P_ATM_PA

#: Upper limit of the regulated supply, gauge [bar] (thesis §3.3.1: supply 2-6 bar gauge).
SUPPLY_MAX_BAR = 6.0
SUPPLY_MIN_BAR = 0.5
"""Lowest supply accepted, gauge [bar] — *estimate*: the regulator's lowest useful setting. The bench runs at
2-6 bar gauge (thesis §3.3.1; §4.2.2 ran 3 and 4 bar); a supply near atmospheric drives nothing, and a
value such as 1e-300 bar would run the bench at exactly atmospheric pressure."""
#: Largest seed [-]: the PLC stores a trial's seed as a UDINT (32-bit unsigned, ``backends/plc_contract.py``).
SEED_MAX = 2**32 - 1
ANGLE_MAX_DEG = 36_000.0
"""Largest shaft angle or move a protocol names [deg]: 100 motor turns, one turn of the needle-positioning
system behind its 1:100 worm (thesis §3.1.1); positioning trials move up to 90 deg."""
#: Longest tube the bench is built for [m] (the thesis used 0.7 m and 5 m; the tube-fill experiment 1, 2, 5 m).
TUBE_MAX_M = 20.0

#: Pattern for effect names and other identifiers.
IDENTIFIER_PATTERN = r"^[a-z][a-z0-9_]*$"


@dataclass(frozen=True)
class Hint:
    """How the loader explains an out-of-range or malformed value of one field.

    Put it in the field's type: ``Annotated[float, Hint(unit="m", range="...")]``.
    Templates may use ``{value}``, ``{unit}`` and ``{limit}``.

    Parameters
    ----------
    unit : str, optional
        Unit printed after numbers; default: derived from the field name suffix.
    range : str, optional
        Sentence appended as ``"{value} {unit}: {range}"`` for any bound violation.
    above, below : str, optional
        Full templates for a value above the maximum / below the minimum
        (take precedence over ``range``).
    pattern : str, optional
        Plain-words explanation used when a string does not match its pattern.
    """

    unit: str | None = None
    range: str | None = None
    above: str | None = None
    below: str | None = None
    pattern: str | None = None


def cross_field_error(at: str, message: str) -> PydanticCustomError:
    """Error for a check that spans several fields, reported at field ``at``.

    ``at`` is a dotted path relative to the model that raises it (``""`` for
    the model's own mapping). ``message`` should name the fields involved.
    Raise the result from a ``model_validator(mode="after")``.

    Parameters
    ----------
    at : str
        Dotted path of the field the error is reported at, relative to the raising model.
    message : str
        The full sentence shown to the user.

    Returns
    -------
    pydantic_core.PydanticCustomError
        An error of type ``cross_field`` carrying ``message`` and ``at`` in its context.
    """
    return PydanticCustomError("cross_field", "{message}", {"message": message, "at": at})


class StrictModel(BaseModel):
    """Base of every protocol section: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


# ----------------------------------------------------------------------------- bench

_TUBE = Hint(unit="m", range=f"tube length must be between 0 and {TUBE_MAX_M:g} m")
_TORQUE = Hint(unit="mN·m", range="friction torque must be between 0 and 2000 mN·m")


class TubesConfig(StrictModel):
    """Section ``bench.tubes``: the three tubes between the valves and the motor (thesis §3.2.3).

    The thesis compared valves close to the motor (0.7 m tubes) with valves
    5 m away, outside the scanner.
    """

    inlet_a_m: Annotated[float, _TUBE] = Field(
        0.7, ge=0, le=TUBE_MAX_M, description="length of the tube from directional valve A to motor inlet A [m]"
    )
    inlet_b_m: Annotated[float, _TUBE] = Field(
        0.7, ge=0, le=TUBE_MAX_M, description="length of the tube from directional valve B to motor inlet B [m]"
    )
    exhaust_m: Annotated[float, _TUBE] = Field(
        0.7, ge=0, le=TUBE_MAX_M, description="length of the tube from the motor exhaust to the proportional valve [m]"
    )
    inner_diameter_mm: Annotated[
        float,
        Hint(
            unit="mm",
            range="tube inner diameter must be between 0.5 and 10 mm (the bench's 4 mm tubes are about 2.5 mm inside)",
        ),
    ] = Field(
        2.5, ge=0.5, le=10, description="inner diameter shared by the three tubes [mm] (estimate for 4 mm OD tube: 2.5)"
    )


def _check_kinetic_not_above_static(static: float, kinetic: float, what: str) -> None:
    if kinetic > static:
        raise cross_field_error(
            "kinetic_mNm",
            f"{kinetic:g} mN·m is above static_mNm = {static:g} mN·m: the sliding (kinetic) friction "
            f"of the {what} cannot exceed its break-away (static) friction",
        )


PRONY_TRIAL_SCATTER_REL = 0.08
"""Trial-to-trial scatter of the Prony brake's friction, relative 1σ — *estimate*.

The brake is two brass plates bolted around the shaft (thesis §3.3.1); its
torque is μ times the plates' normal force, and that force is not the same at
every stop: the shaft's run-out under the plates, the plates' wear track and
their temperature change it with the angle and the history of the shaft, so a
trial ending at a random angle meets a random break-away and sliding level
(both scale with the normal force, so one factor scales both). The thesis
shows the scatter of this brake without a number ("the experimental data is
quite scattered", §4.3.2, Fig. 4.8) and names the friction and the
stick–slip it causes as the first obstacle to positioning a vane motor
(§3.2.1). The value is the project's one estimate of this brake's scatter, the
same 8 % (1σ) that ``protocols/torque_speed.yaml`` draws for its repeats
(``torque_speed.repeat_scatter``); it was not tuned to a positioning figure
(see :mod:`benchctl.sim.calibration_record`).
"""


class PronyBrakeConfig(StrictModel):
    """Section ``bench.prony_brake``: friction torque of the Prony brake on the shaft (thesis §3.3.1).

    The thesis tuned it to the torque of the NPS worm: 7.32 mN·m static,
    5.37 mN·m kinetic (measured with a Maxon RE-max motor). ``trial_scatter_rel``
    is its trial-to-trial scatter (:data:`PRONY_TRIAL_SCATTER_REL`).
    """

    static_mNm: Annotated[float, _TORQUE] = Field(
        7.32, ge=0, le=2000, description="break-away (static) friction torque of the brake [mN m]"
    )
    kinetic_mNm: Annotated[float, _TORQUE] = Field(
        5.37, ge=0, le=2000, description="sliding (kinetic) friction torque of the brake, at most static_mNm [mN m]"
    )
    trial_scatter_rel: float = Field(
        PRONY_TRIAL_SCATTER_REL,
        ge=0,
        le=0.5,
        description="relative 1 sigma of the brake friction (static and kinetic together) from one independent "
        "positioning trial to the next; the simulator draws it from each trial's seed, the rig has its "
        "own (0: the same friction in every trial)",
    )

    @model_validator(mode="after")
    def _kinetic_below_static(self) -> "PronyBrakeConfig":
        _check_kinetic_not_above_static(self.static_mNm, self.kinetic_mNm, "Prony brake")
        return self


class NpsLoadConfig(StrictModel):
    """Section ``bench.nps_load``: the needle-positioning system's load, referred to the motor (thesis §3.1.1).

    The NPS' torsion spring gives at most 300 N mm behind the 1:100 worm, i.e.
    3 mN·m at the motor; the worm friction was measured at 7.32 mN·m static and
    5.5 mN·m kinetic.
    """

    spring_preload_mNm: Annotated[float, _TORQUE] = Field(
        3.0, ge=0, le=2000, description="torsion-spring pre-load torque at the motor [mN m]"
    )
    static_mNm: Annotated[float, _TORQUE] = Field(
        7.32, ge=0, le=2000, description="break-away friction torque of the worm at the motor [mN m]"
    )
    kinetic_mNm: Annotated[float, _TORQUE] = Field(
        5.5, ge=0, le=2000, description="sliding friction torque of the worm at the motor, at most static_mNm [mN m]"
    )

    @model_validator(mode="after")
    def _kinetic_below_static(self) -> "NpsLoadConfig":
        _check_kinetic_not_above_static(self.static_mNm, self.kinetic_mNm, "NPS load")
        return self


EffectName = Annotated[
    str,
    Field(pattern=IDENTIFIER_PATTERN),
    Hint(pattern="effect names are lower-case identifiers such as 'coulomb_friction' (letters, digits, '_')"),
]


def effects_json_schema(schema: dict) -> None:
    """JSON Schema of ``bench.effects``: each effect's parameters with their physical range
    (:data:`benchctl.sim.effects.BOUNDS`), so an editor flags what ``validate`` refuses.

    Parameters
    ----------
    schema : dict
        The JSON Schema pydantic generated for the ``effects`` field; modified in place: its
        ``propertyNames``/``patternProperties`` are replaced by one object per effect of
        :data:`benchctl.sim.effects.EFFECTS` (parameters with minimum, maximum, default and unit) and no
        other keys allowed.

    Returns
    -------
    None
    """
    from benchctl.sim import effects as fx

    props = {}
    for name, cls in fx.EFFECTS.items():
        params = {}
        default = cls()
        for k in fx.effect_parameters(name):
            b = fx.BOUNDS[(name, k)]
            params[k] = {
                "type": "number",
                "minimum": b.lo,
                "maximum": b.hi,
                "default": getattr(default, k),
                "description": f"[{b.unit}] {b.why}",
            }
        props[name] = {
            "type": "object",
            "description": (cls.__doc__ or "").strip().splitlines()[0],
            "properties": params,
            "additionalProperties": False,
        }
    schema.pop("propertyNames", None)
    schema.pop("patternProperties", None)
    schema["properties"] = props
    schema["additionalProperties"] = False


class BenchConfig(StrictModel):
    """Section ``bench``: the physical set-up for the run (supply pressure, tubes, loads, simulator effects)."""

    supply_bar: Annotated[
        float,
        Hint(
            unit="bar gauge",
            above="{value} bar gauge is above the {limit} bar limit of the bench (the regulator and valves are rated for 6 bar gauge)",
            below="{value} bar gauge: the supply must be above atmospheric pressure, at least {limit} bar gauge "
            "(the bench runs at 2-6 bar gauge)",
        ),
    ] = Field(
        ...,
        ge=SUPPLY_MIN_BAR,
        le=SUPPLY_MAX_BAR,
        description="regulated supply pressure, GAUGE (relative to atmosphere) [bar]; 0.5 <= p <= 6",
    )
    tubes: TubesConfig = Field(default_factory=TubesConfig, description="tubes between valves and motor")
    prony_brake: PronyBrakeConfig = Field(
        default_factory=PronyBrakeConfig, description="Prony brake friction on the shaft"
    )
    nps_load: Optional[NpsLoadConfig] = Field(
        None, description="optional NPS load (spring pre-load and worm friction) at the motor; absent: no NPS attached"
    )
    effects: dict[EffectName, dict[str, float]] = Field(
        default_factory=dict,
        description="simulator effects beyond the thesis model, name -> {parameter: value} "
        "(e.g. coulomb_friction, torque_ripple; see docs/model.md); empty: thesis model",
        json_schema_extra=lambda schema: effects_json_schema(schema),
    )

    @field_validator("effects")
    @classmethod
    def _known_effects(cls, v: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
        """Every effect name and parameter must exist in :mod:`benchctl.sim.effects` (did-you-mean otherwise)."""
        from benchctl.sim import effects as fx

        for name, params in v.items():
            try:
                fx.resolve_effects({name: {}})
            except ValueError as exc:
                raise cross_field_error(name, str(exc)) from None
            for key in params:
                if key not in fx.effect_parameters(name):
                    import difflib

                    close = difflib.get_close_matches(key, fx.effect_parameters(name), n=1)
                    hint = f" (did you mean '{close[0]}'?)" if close else ""
                    raise cross_field_error(
                        f"{name}.{key}",
                        f"effect '{name}' has no parameter '{key}'; it has "
                        f"{', '.join(fx.effect_parameters(name))}{hint}",
                    )
                try:
                    fx.resolve_effects({name: {key: params[key]}})
                except ValueError as exc:
                    raise cross_field_error(f"{name}.{key}", str(exc)) from None
            try:  # checks between parameters (kinetic friction not above static)
                fx.resolve_effects({name: params})
            except ValueError as exc:
                raise cross_field_error(f"{name}.kinetic_Nm", str(exc)) from None
        return v

    def to_setup(self) -> BenchSetup:
        """The set-up in SI units: absolute supply pressure [Pa], lengths [m], torques [N m].

        Examples
        --------
        >>> s = BenchConfig(supply_bar=4.0).to_setup()
        >>> s.p_supply_pa, s.tube_inner_diameter_m, s.prony_static_Nm
        (501325.0, 0.0025, 0.00732)
        """
        nps = None
        if self.nps_load is not None:
            nps = {
                "spring_preload_Nm": self.nps_load.spring_preload_mNm / 1e3,
                "static_Nm": self.nps_load.static_mNm / 1e3,
                "kinetic_Nm": self.nps_load.kinetic_mNm / 1e3,
            }
        return BenchSetup(
            p_supply_pa=self.supply_bar * 1e5 + P_ATM_PA,
            tube_a_m=self.tubes.inlet_a_m,
            tube_b_m=self.tubes.inlet_b_m,
            tube_exhaust_m=self.tubes.exhaust_m,
            tube_inner_diameter_m=self.tubes.inner_diameter_mm / 1e3,
            prony_static_Nm=self.prony_brake.static_mNm / 1e3,
            prony_kinetic_Nm=self.prony_brake.kinetic_mNm / 1e3,
            nps_load=nps,
            effects={name: dict(params) for name, params in self.effects.items()},
            prony_scatter_rel=self.prony_brake.trial_scatter_rel,
        )


# ----------------------------------------------------------------------------- rig


class RigConfig(StrictModel):
    """Section ``rig``: how the rig backend reaches the Beckhoff PLC over ADS (defaults: local emulator)."""

    ip: str = Field("127.0.0.1", description="IP address of the PLC (or of `benchctl emulate-plc`)")
    ams_net_id: Annotated[
        str, Hint(pattern="an AMS Net ID is six numbers 0-255 separated by dots, e.g. '5.12.34.56.1.1'")
    ] = Field("127.0.0.1.1.1", pattern=r"^\d{1,3}(\.\d{1,3}){5}$", description="AMS Net ID of the PLC's ADS router")
    port: int = Field(851, ge=1, le=65535, description="ADS port of the PLC runtime (TwinCAT 3: 851)")
    tcp_port: Optional[int] = Field(
        None,
        ge=1,
        le=65535,
        description="TCP port of the ADS router; default $BENCHCTL_RIG_TCP_PORT or 48898 (`benchctl emulate-plc --port`)",
    )
    timeout_s: float = Field(2.0, gt=0, le=60, description="timeout of one ADS request [s]")

    @field_validator("ip")
    @classmethod
    def _valid_ip(cls, v: str) -> str:
        try:
            ipaddress.ip_address(v)
        except ValueError:
            raise ValueError(f"{v!r} is not a valid IP address") from None
        return v

    @field_validator("ams_net_id")
    @classmethod
    def _octets(cls, v: str) -> str:
        if any(int(p) > 255 for p in v.split(".")):
            raise ValueError(f"{v!r} is not an AMS Net ID: each of its six numbers must be 0-255")
        return v


# ----------------------------------------------------------------------------- base


class ProtocolBase(StrictModel):
    """Keys every protocol has, whatever its experiment kind.

    An experiment module subclasses this as its ``ProtocolModel``, narrows
    ``experiment`` to ``Literal[KIND]`` and adds its own sections.
    """

    name: Annotated[
        str,
        Hint(
            pattern="a protocol name starts with a letter or digit and contains only letters, digits, '_', '.' and '-' "
            "(it becomes part of the run folder name)"
        ),
    ] = Field(
        ...,
        pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$",
        max_length=80,
        description="short name, used in the run folder name (letters, digits, '_', '.', '-')",
    )
    experiment: str = Field(..., description="experiment kind; selects the remaining sections")
    description: str = Field("", description="free text: what the protocol is for")
    backend: Literal["sim", "rig"] = Field(
        "sim", description="where to run: 'sim' (simulator) or 'rig' (the PLC); `benchctl run --backend` overrides"
    )
    seed: Annotated[int, Hint(range=f"a seed is an integer from 0 to {SEED_MAX} (32 bits, as the PLC stores it)")] = (
        Field(0, ge=0, le=SEED_MAX, description="random seed; the same seed gives the same trials on both backends")
    )
    bench: BenchConfig = Field(..., description="physical set-up of the bench")
    rig: Optional[RigConfig] = Field(None, description="PLC connection for the rig backend (defaults if absent)")
