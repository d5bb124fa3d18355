"""Effects beyond the thesis model (``docs/model.md``, "Effects beyond the thesis model").

The thesis model (§3.2) declares chamber geometry and polytropic pressures,
per-vane torque, port flows, tube resistance/delay/attenuation, one dry-friction
level and viscous friction. Real rigs show more. Each effect is a switchable,
parameterised part of the simulator, **off by default**; the names are stable
identifiers used in protocols (``bench.effects``), the CLI and JSON. Default
parameter values are *estimates* of a realistic size on this bench.

One module per effect holds all of it (:class:`~benchctl.sim.effects.base.Effect`):
the parameter dataclass with its defaults and physical ranges, its kernel slots and
kernel term (used by the compiled kernel, the reference integrator and the
calibration's shaft model), its calibration fit parameters, start grid, report
conversion and residual signatures. :data:`EFFECTS` is the registry the simulator's
``pack``, the calibration's candidate lists and ``benchctl schema`` loop over;
``docs/internals.md`` ("Adding an effect") shows how to add one.

Examples
--------
>>> resolve_effects({"torque_ripple": {"amplitude_Nm": 2e-3}})["torque_ripple"]
TorqueRipple(amplitude_Nm=0.002, phase_deg=0.0)
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

from benchctl.sim.effects.backlash import Backlash
from benchctl.sim.effects.base import DELAY_MAX_S, TORQUE_MAX_NM, Bound, Effect, FitParam
from benchctl.sim.effects.brake_delay import BrakeDelay
from benchctl.sim.effects.coulomb_friction import CoulombFriction
from benchctl.sim.effects.stribeck_friction import StribeckFriction
from benchctl.sim.effects.supply_droop import SupplyDroop
from benchctl.sim.effects.torque_offset import TorqueOffset
from benchctl.sim.effects.torque_ripple import TorqueRipple
from benchctl.sim.effects.transport_delay import TransportDelay
from benchctl.sim.effects.valve_deadband import ValveDeadband
from benchctl.sim.effects.vane_leakage import VaneLeakage
from benchctl.sim.effects.viscous_friction import ViscousFriction

__all__ = [
    "EFFECTS",
    "BOUNDS",
    "EFFECT_SLOTS",
    "Bound",
    "Effect",
    "FitParam",
    "TORQUE_MAX_NM",
    "DELAY_MAX_S",
    "effect_parameters",
    "resolve_effects",
    "mechanical_effects",
    "calibration_effects",
    "residual_signatures",
    "signature_families",
    "Backlash",
    "BrakeDelay",
    "CoulombFriction",
    "StribeckFriction",
    "SupplyDroop",
    "TorqueOffset",
    "TorqueRipple",
    "TransportDelay",
    "ValveDeadband",
    "VaneLeakage",
    "ViscousFriction",
]

EFFECTS: dict[str, type[Effect]] = {
    cls.name: cls
    for cls in (
        TorqueOffset,
        CoulombFriction,
        StribeckFriction,
        ViscousFriction,
        TorqueRipple,
        ValveDeadband,
        TransportDelay,
        VaneLeakage,
        SupplyDroop,
        Backlash,
        BrakeDelay,
    )
}
"""Stable effect names → parameter dataclass (an :class:`Effect`), in the order tables list them."""

BOUNDS: dict[tuple[str, str], Bound] = {(name, k): b for name, cls in EFFECTS.items() for k, b in cls.bounds.items()}
"""Physical range of every effect parameter (checked by :func:`resolve_effects`, shown in ``benchctl schema``).

The ranges are what the simulator runs and the bench can physically show, not
likely values: a protocol at any corner of them validates and runs.
"""

EFFECT_SLOTS: dict[str, int] = {slot: idx for cls in EFFECTS.values() for slot, idx in cls.slots.items()}
"""Kernel slot name → index of every effect's slots (:func:`benchctl.sim.model.pack` places them)."""


def mechanical_effects() -> dict[str, type[Effect]]:
    """The library effects that act on the shaft alone and that a calibration fits.

    Returns
    -------
    dict of str to type
        Name → class of each effect with :attr:`Effect.mechanical` set and :attr:`Effect.fit`
        parameters, in registry order.
    """
    return {n: c for n, c in EFFECTS.items() if c.mechanical and c.fit}


def calibration_effects() -> dict[str, type[Effect]]:
    """The library effects a full-bench calibration can add (every effect with fit parameters).

    Returns
    -------
    dict of str to type
        Name → class, in registry order.
    """
    return {n: c for n, c in EFFECTS.items() if c.fit}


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
    return [f.name for f in dataclasses.fields(EFFECTS[name])]  # type: ignore[arg-type]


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
        raise ValueError(
            f"kinetic_Nm = {params['kinetic_Nm']:g} N·m is above static_Nm = {params['static_Nm']:g} N·m: "
            f"the sliding friction of '{name}' cannot exceed its break-away friction"
        )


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


def residual_signatures() -> dict[str, list[str]]:
    """Residual test → the library effects it points at, first suspect first (:attr:`Effect.signatures`).

    Returns
    -------
    dict of str to list of str
        Test name (``analysis.calibration.residuals``) → effect names ordered by their rank for that
        test, ties in registry order.
    """
    out: dict[str, list[tuple[int, int, str]]] = {}
    for i, (name, cls) in enumerate(EFFECTS.items()):
        for test, rank in cls.signatures.items():
            out.setdefault(test, []).append((rank, i, name))
    return {test: [n for _, _, n in sorted(v)] for test, v in out.items()}


def signature_families() -> dict[str, tuple[str, ...]]:
    """Equation-error signature family → the library effects that account for it (:attr:`Effect.families`).

    Returns
    -------
    dict of str to tuple of str
        Family name (``analysis.calibration.signatures``: ``constant``, ``harmonic 5``, ``low speed``)
        → effect names in registry order.
    """
    out: dict[str, list[str]] = {}
    for name, cls in EFFECTS.items():
        for fam in cls.families:
            out.setdefault(fam, []).append(name)
    return {k: tuple(v) for k, v in out.items()}
