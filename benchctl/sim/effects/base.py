"""What every library effect declares: its parameters' physical ranges, its kernel slots, its
calibration parameters and the residual signatures that point at it.

An effect is a frozen dataclass of its parameters (SI, or the unit its name carries) that subclasses
:class:`Effect` and fills in the class attributes below; its kernel term is a small numba function in
the same module, compiled with :data:`kernel_term` so that the compiled kernel
(:mod:`benchctl.sim.model`), the reference integrator (:mod:`benchctl.sim.reference`) and the
calibration's shaft model inline the same code. ``docs/internals.md`` ("Adding an effect") walks
through one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import ClassVar, Mapping

import numba as nb
import numpy as np

kernel_term = nb.njit(cache=True, fastmath=False, nogil=True, _nrt=False, error_model="numpy", inline="always")  # type: ignore[call-overload]
"""Decorator of an effect's kernel term: inlined into its callers at numba's IR level, compiled without
the reference-counted runtime (the terms take the parameter vector and scalars and allocate nothing),
``fastmath`` off so that the kernel's trajectories do not depend on where a term is written."""

#: The motor's torque scale: the bench's brakes and loads are declared up to 2000 mN·m
#: (:class:`benchctl.protocol.common.PronyBrakeConfig`); the motor's stall torque is about 0.03 N·m.
TORQUE_MAX_NM = 2.0
#: Longest delay an effect may add [s]: 1000 control periods of the 1 kHz loop (the thesis' delays are ms).
DELAY_MAX_S = 1.0


@dataclass(frozen=True)
class Bound:
    """Physical range of one effect parameter, ``lo <= value <= hi``, in the parameter's SI unit."""

    lo: float
    hi: float
    unit: str
    why: str


FRICTION_LEVEL = Bound(0.0, TORQUE_MAX_NM, "N·m", "a friction level is not negative (friction never drives the shaft)")
"""The range of every dry-friction level of the library."""


@dataclass(frozen=True)
class FitParam:
    """One fitted parameter of a calibration: its report name, bounds, typical size and step."""

    name: str
    lo: float
    hi: float
    typ: float
    step: float = 0.0
    """Finite-difference step (0: 1 % of ``typ``). Levels that set a break-away get steps of a few
    tenths of a mN m: the stick/slip switch happens on the 1 ms grid, so the residual is piecewise
    constant in them at smaller steps."""
    kind: str = "torque"
    """What the parameter measures: ``torque`` [N m], ``speed`` [rad/s], ``angle`` [deg] — how
    :meth:`scaled` carries it to a record of another scale."""

    def scaled(self, torque: float, speed: float) -> "FitParam":
        """The parameter for a record whose torque unit is ``torque`` times and whose speed unit is
        ``speed`` times the thesis shaft's (``analysis.calibration.mechanics.THESIS_TORQUE_NM`` and
        ``THESIS_SPEED_RAD_S``).

        Parameters
        ----------
        torque : float
            The record's torque unit over the thesis shaft's (dimensionless); the factor on the bounds,
            typical size and step of a parameter of kind ``torque``.
        speed : float
            The record's speed unit over the thesis shaft's (dimensionless); the factor on those of a
            parameter of kind ``speed``.

        Returns
        -------
        FitParam
            A new parameter with the same name and kind and its bounds, typical size and step scaled; a
            parameter of any other kind (``angle``, ``J``, ``c``) is returned with the same values.
        """
        k = {"torque": torque, "speed": speed}.get(self.kind, 1.0)
        return FitParam(self.name, self.lo * k, self.hi * k, self.typ * k, self.step * k, self.kind)


class Effect:
    """Base of a library effect (subclassed by a frozen dataclass of the effect's parameters).

    Class attributes a subclass sets
    --------------------------------
    name
        The stable identifier used in protocols (``bench.effects``), the CLI and JSON.
    bounds
        Parameter name → :class:`Bound`, one per dataclass field.
    slots
        Kernel slot name → index in the simulator's parameter vector (:func:`benchctl.sim.model.pack`);
        the module writes each index out as a ``P_FX_*`` constant. Indices not used by the thesis model
        or another effect (``tests/test_effects_registry.py`` checks it).
    fit
        The parameters a calibration fits for it (:class:`FitParam`, in the order of a fit vector); empty:
        the effect is not a calibration candidate.
    starts
        Start points of the full-bench calibration's fit (:mod:`analysis.calibration.bench`), each in
        the order and units of ``fit``: geometric grids over the plausible range, and for a mechanical
        effect its absence, so that a fit never starts between two grid points it cannot leave.
    null
        The fit vector at which the effect is absent (a Stribeck excess of 0 makes its speed irrelevant).
    size_param
        The fit parameter that sizes the effect (compared with the data's resolution), or None.
    signatures
        Residual test (:mod:`analysis.calibration.residuals`) → the effect's rank among the causes that
        test points at (1: the first suspect).
    families
        The equation-error signatures (:mod:`analysis.calibration.signatures`: ``constant``,
        ``harmonic 5``, ``low speed``, ...) the effect accounts for.
    evidence
        How the mechanics calibration asks whether a record calls for the effect
        (``analysis.calibration.mechanics_problem``): ``family`` — one of its :attr:`families` is
        significant in the equation error; ``held_torque`` — the torque the shaft held at rest exceeds the
        model's break-away level; ``shooting`` — it has no sliding signature and is judged by the
        shooting fit alone.
    mechanical
        Whether the effect acts on the shaft alone (visible on mechanics-only records) rather than
        through the pneumatics.
    absorbed_by
        On mechanics-only data, the nominal parameter that is the same term (``viscous_friction``: ``c``).
    """

    name: ClassVar[str]
    bounds: ClassVar[Mapping[str, Bound]]
    slots: ClassVar[Mapping[str, int]] = {}
    fit: ClassVar[tuple[FitParam, ...]] = ()
    starts: ClassVar[tuple[tuple[float, ...], ...]] = ()
    null: ClassVar[tuple[float, ...]] = ()
    size_param: ClassVar[str | None] = None
    signatures: ClassVar[Mapping[str, int]] = {}
    families: ClassVar[tuple[str, ...]] = ()
    evidence: ClassVar[str] = "shooting"
    mechanical: ClassVar[bool] = False
    absorbed_by: ClassVar[str | None] = None

    def write(self, P: np.ndarray, pidx: Mapping[str, int] | None = None) -> None:
        """Write the effect's parameters into the kernel's parameter vector (its :attr:`slots`).

        The default writes each slot's value from :meth:`slot_values`; an effect that adds to a slot of
        the thesis model (``vane_leakage`` on the clearance leakage) or replaces one (``brake_delay``)
        overrides it.

        Parameters
        ----------
        P : numpy.ndarray
            Parameter vector of shape (N_PARAM,), SI units, written in place.
        pidx : mapping, optional
            Slot name → index of the whole parameter vector (:data:`benchctl.sim.model.PIDX`), for an
            effect that writes a slot of the thesis model; the default ignores it.
        """
        vals = self.slot_values()
        for slot, idx in self.slots.items():
            P[idx] = float(vals[slot])

    def slot_values(self) -> dict[str, float]:
        """The value of each kernel slot (SI: angles in rad), by slot name.

        Returns
        -------
        dict of str to float
            Slot name (a key of :attr:`slots`) → value. The default maps the dataclass fields onto the
            slots in declaration order, unconverted.
        """
        return {s: float(getattr(self, f.name)) for s, f in zip(self.slots, fields(self))}  # type: ignore[arg-type]

    @classmethod
    def from_fit(cls, values) -> dict[str, float]:
        """The library parameters of a calibration's fit vector (for :func:`resolve_effects`).

        Parameters
        ----------
        values : sequence of float
            The effect's fitted values, in the order and units of :attr:`fit`.

        Returns
        -------
        dict of str to float
            Library parameter name → value. The default maps the fit parameters by name.
        """
        return {p.name: float(v) for p, v in zip(cls.fit, values)}

    @classmethod
    def report(cls, values, se) -> dict:
        """The fitted parameters under the library's parameter names, with their standard errors.

        Parameters
        ----------
        values : sequence of float
            The effect's fitted values, in the order and units of :attr:`fit`.
        se : sequence of float
            Their standard errors (1σ), same order and units.

        Returns
        -------
        dict
            Parameter name → ``{"value", "se"}`` (plus ``"note"`` where a value is not fitted). The
            default reports each fit parameter under its name.
        """
        return {p.name: {"value": float(v), "se": float(s)} for p, v, s in zip(cls.fit, values, se)}

    @classmethod
    def guess(cls, torque: float = 1.0, speed: float = 1.0) -> list[float]:
        """Start values of the mechanics calibration for a record ``torque``/``speed`` times the thesis'
        scale.

        Parameters
        ----------
        torque : float, optional
            The record's torque unit over the thesis shaft's (dimensionless).
        speed : float, optional
            The record's speed unit over the thesis shaft's (dimensionless).

        Returns
        -------
        list of float
            One start value per :attr:`fit` parameter; the default is the effect's absence (zeros).
        """
        return [0.0] * len(cls.fit)


def sin_cos_report(values, se) -> dict:
    """A sine/cosine pair ``a sin kφ + b cos kφ`` reported as amplitude and phase of ``A sin(kφ + phase)``.

    Parameters
    ----------
    values : sequence of float
        ``(a, b)`` [N m].
    se : sequence of float
        Their standard errors (1σ) [N m].

    Returns
    -------
    dict
        ``amplitude_Nm`` [N m] and ``phase_deg`` [deg], each ``{"value", "se"}`` (first-order error
        propagation; the phase's σ is NaN at zero amplitude).
    """
    a, b = float(values[0]), float(values[1])
    amp = math.hypot(a, b)
    ph = math.degrees(math.atan2(b, a))
    # A sin(kφ + ph) = A cos(ph) sin kφ + A sin(ph) cos kφ
    s_amp = math.hypot(a * se[0], b * se[1]) / amp if amp > 0 else float(np.hypot(*se))
    s_ph = math.degrees(math.hypot(b * se[0], a * se[1]) / amp**2) if amp > 0 else float("nan")
    return {"amplitude_Nm": {"value": amp, "se": s_amp}, "phase_deg": {"value": ph, "se": s_ph}}
