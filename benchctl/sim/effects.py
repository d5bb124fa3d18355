"""Effects beyond the thesis model (``docs/model.md``, "Effects beyond the thesis model").

The thesis model (§3.2) declares chamber geometry and polytropic pressures,
per-vane torque, port flows, tube resistance/delay/attenuation, one dry-friction
level and viscous friction. Real rigs show more. Each effect here is a
switchable, parameterised part of the simulator, **off by default**; the names
are stable identifiers used in protocols (``bench.effects``), the CLI and JSON.
Default parameter values are *estimates* of a realistic size on this bench.

Examples
--------
>>> resolve_effects({"torque_ripple": {"amplitude_Nm": 2e-3}})["torque_ripple"]
TorqueRipple(amplitude_Nm=0.002, phase_deg=0.0)
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Mapping


@dataclass(frozen=True)
class TorqueOffset:
    """Constant load torque (spring pre-load, gravity, sensor bias); signature: residual mean."""

    torque_Nm: float = 2e-3


@dataclass(frozen=True)
class CoulombFriction:
    """Extra dry friction with separate static and kinetic levels; signature: residual ∝ sign(φ̇)."""

    static_Nm: float = 4e-3
    kinetic_Nm: float = 3e-3


@dataclass(frozen=True)
class StribeckFriction:
    """Friction rising towards zero speed: F_c + (F_s − F_c) exp(−(φ̇/v_s)²) (Armstrong-Hélouvry 1994)."""

    static_Nm: float = 6e-3
    kinetic_Nm: float = 2e-3
    stribeck_speed_rad_s: float = 5.0


@dataclass(frozen=True)
class ViscousFriction:
    """Extra friction ∝ φ̇; signature: residual ∝ φ̇."""

    coefficient_Nm_s: float = 1e-5


@dataclass(frozen=True)
class TorqueRipple:
    """Extra angle-periodic torque A sin(N_v φ + phase), period 360°/N_v = 72° (vane wear, cogging)."""

    amplitude_Nm: float = 2e-3
    phase_deg: float = 0.0


@dataclass(frozen=True)
class ValveDeadband:
    """Proportional valve stays shut for |u − 5 V| below ``threshold_V``; opens from there."""

    threshold_V: float = 0.4


@dataclass(frozen=True)
class TransportDelay:
    """Extra pure delay between command and effect (fieldbus, valve driver)."""

    delay_s: float = 5e-3


@dataclass(frozen=True)
class VaneLeakage:
    """Flow across vane tips and rotor ends ∝ pressure difference of neighbouring chambers."""

    conductance_kg_s_Pa: float = 2e-10


@dataclass(frozen=True)
class SupplyDroop:
    """Supply pressure sags with flow (regulator droop and line resistance), first-order recovery."""

    resistance_Pa_s_kg: float = 1.0e8
    time_constant_s: float = 0.02


@dataclass(frozen=True)
class Backlash:
    """Play in the shaft coupling between motor and encoder wheel: a dead band at reversals."""

    gap_deg: float = 1.0


@dataclass(frozen=True)
class BrakeDelay:
    """The disc brake engages and releases after ``delay_s`` instead of the nominal 15 ms
    (:class:`benchctl.sim.friction.DiscBrakeParams`): a lower coil voltage, a wider air gap or wear.
    Default: twice the nominal delay."""

    delay_s: float = 30e-3


EFFECTS: dict[str, type] = {
    "torque_offset": TorqueOffset,
    "coulomb_friction": CoulombFriction,
    "stribeck_friction": StribeckFriction,
    "viscous_friction": ViscousFriction,
    "torque_ripple": TorqueRipple,
    "valve_deadband": ValveDeadband,
    "transport_delay": TransportDelay,
    "vane_leakage": VaneLeakage,
    "supply_droop": SupplyDroop,
    "backlash": Backlash,
    "brake_delay": BrakeDelay,
}
"""Stable effect names → parameter dataclass."""



@dataclass(frozen=True)
class Bound:
    """Physical range of one effect parameter, ``lo <= value <= hi``, in the parameter's SI unit."""

    lo: float
    hi: float
    unit: str
    why: str


#: The motor's torque scale: the bench's brakes and loads are declared up to 2000 mN·m
#: (:class:`benchctl.protocol.common.PronyBrakeConfig`); the motor's stall torque is about 0.03 N·m.
TORQUE_MAX_NM = 2.0
#: Longest delay an effect may add [s]: 1000 control periods of the 1 kHz loop (the thesis' delays are ms).
DELAY_MAX_S = 1.0

BOUNDS: dict[tuple[str, str], Bound] = {
    ("torque_offset", "torque_Nm"): Bound(-TORQUE_MAX_NM, TORQUE_MAX_NM, "N·m", "a load torque of either sign within the bench's 2 N·m"),
    ("coulomb_friction", "static_Nm"): Bound(0.0, TORQUE_MAX_NM, "N·m", "a friction level is not negative (friction never drives the shaft)"),
    ("coulomb_friction", "kinetic_Nm"): Bound(0.0, TORQUE_MAX_NM, "N·m", "a friction level is not negative (friction never drives the shaft)"),
    ("stribeck_friction", "static_Nm"): Bound(0.0, TORQUE_MAX_NM, "N·m", "a friction level is not negative (friction never drives the shaft)"),
    ("stribeck_friction", "kinetic_Nm"): Bound(0.0, TORQUE_MAX_NM, "N·m", "a friction level is not negative (friction never drives the shaft)"),
    ("stribeck_friction", "stribeck_speed_rad_s"): Bound(1e-3, 1e4, "rad/s", "the Stribeck speed is positive and below the motor's free-running speed scale"),
    ("viscous_friction", "coefficient_Nm_s"): Bound(0.0, 0.01, "N·m·s", "viscous friction dissipates (not negative); 0.01 N·m·s is already 2 N·m at 200 rad/s"),
    ("torque_ripple", "amplitude_Nm"): Bound(0.0, TORQUE_MAX_NM, "N·m", "an amplitude is not negative (the phase gives the sign)"),
    ("torque_ripple", "phase_deg"): Bound(-360.0, 360.0, "deg", "a phase within one turn"),
    ("valve_deadband", "threshold_V"): Bound(0.0, 5.0, "V", "a dead band around the 5 V centre of the 0-10 V valve command"),
    ("transport_delay", "delay_s"): Bound(0.0, DELAY_MAX_S, "s", "a delay is not negative and at most 1 s (1000 control periods)"),
    ("vane_leakage", "conductance_kg_s_Pa"): Bound(0.0, 1e-6, "kg/(s·Pa)", "a leak conducts (not negative); 1e-6 leaks 0.1 kg/s at 1 bar, far above what the supply delivers"),
    ("supply_droop", "resistance_Pa_s_kg"): Bound(0.0, 1e10, "Pa·s/kg", "a line resistance is not negative; 1e10 drops 10 bar at 1 g/s"),
    ("supply_droop", "time_constant_s"): Bound(1e-3, 100.0, "s", "a recovery time of at least one 1 ms control period"),
    ("backlash", "gap_deg"): Bound(0.0, 30.0, "deg", "play in a coupling is not negative and far below a turn"),
    ("brake_delay", "delay_s"): Bound(0.0, DELAY_MAX_S, "s", "a delay is not negative and at most 1 s (1000 control periods)"),
}
"""Physical range of every effect parameter (checked by :func:`resolve_effects`, shown in ``benchctl schema``).

The ranges are what the simulator runs and the bench can physically show, not
likely values: a protocol at any corner of them validates and runs.
"""


def effect_parameters(name: str) -> list[str]:
    """Parameter names of effect ``name``.

    Parameters
    ----------
    name : str
        Effect name, a key of :data:`EFFECTS`.

    Returns
    -------
    list of str
        The fields of its parameter dataclass, in declaration order.

    Raises
    ------
    KeyError
        If ``name`` is not a known effect.
    """
    return [f.name for f in dataclasses.fields(EFFECTS[name])]


def _check(name: str, params: Mapping[str, float]) -> None:
    for k, v in params.items():
        b = BOUNDS.get((name, k))
        if b is None:
            raise ValueError(f"effect '{name}' parameter '{k}' has no declared physical range")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"expected a number, got {v!r}"[:120])
        if not (b.lo <= v <= b.hi):  # also refuses nan
            raise ValueError(f"{v:g} {b.unit} is outside {b.lo:g} to {b.hi:g} {b.unit}: {b.why}")
    levels = [k for k in ("static_Nm", "kinetic_Nm") if k in params]
    if len(levels) == 2 and params["kinetic_Nm"] > params["static_Nm"]:
        raise ValueError(f"kinetic_Nm = {params['kinetic_Nm']:g} N·m is above static_Nm = {params['static_Nm']:g} N·m: "
                         f"the sliding friction of '{name}' cannot exceed its break-away friction")


def resolve_effects(spec: Mapping[str, Mapping[str, float]] | None) -> dict[str, object]:
    """Validate an effects mapping (names, parameters, :data:`BOUNDS`) and fill defaults.

    Raises ``ValueError`` naming the problem. A kinetic level above the static
    one is refused only when both are given (the defaults are consistent).

    Parameters
    ----------
    spec : mapping or None
        Effect name → {parameter name: value}, values in the parameter's SI unit (or the unit its name
        carries, e.g. ``phase_deg``, ``gap_deg`` in degrees); ``None`` or an empty mapping switches no
        effect on. An empty or ``None`` parameter mapping switches the effect on with its defaults.

    Returns
    -------
    dict of str to object
        Effect name → instance of its parameter dataclass (:data:`EFFECTS`), the given values as floats,
        the others at their defaults.

    Raises
    ------
    ValueError
        If an effect or parameter name is unknown, a value is not a number (booleans included), a value
        lies outside its :data:`BOUNDS` (NaN included), or both friction levels are given with the
        kinetic above the static one.
    """
    out: dict[str, object] = {}
    for name, params in (spec or {}).items():
        if name not in EFFECTS:
            import difflib

            close = difflib.get_close_matches(name, EFFECTS, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ValueError(f"unknown effect '{name}'{hint}; known: {', '.join(EFFECTS)}")
        cls = EFFECTS[name]
        params = dict(params or {})
        allowed = effect_parameters(name)
        for k in params:
            if k not in allowed:
                raise ValueError(f"effect '{name}' has no parameter '{k}'; it has {', '.join(allowed)}")
        _check(name, params)
        out[name] = cls(**{k: float(v) for k, v in params.items()})
    return out
