"""Plans: what an experiment does, as plain, inspectable data.

Following Bluesky's split between a *plan* and the *RunEngine* that executes it,
an experiment module turns a validated protocol into a :class:`Plan` (a tuple of
steps) without touching any backend. :mod:`benchctl.runner` executes the steps on
whichever backend was chosen; a plan can be printed, checked and tested without
running it (``benchctl run --dry-run``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, Mapping, Union

import numpy as np


@dataclass(frozen=True)
class BenchSetup:
    """Physical set-up of the bench for one run, SI units.

    Attributes
    ----------
    p_supply_pa : float
        Regulated supply pressure, absolute [Pa].
    tube_a_m, tube_b_m, tube_exhaust_m : float
        Lengths of the tubes valve A -> inlet A, valve B -> inlet B and motor
        exhaust -> proportional valve [m].
    tube_inner_diameter_m : float
        Inner diameter shared by the three tubes [m].
    prony_static_Nm, prony_kinetic_Nm : float
        Prony brake break-away and sliding torque [N m].
    nps_load : mapping or None
        Optional NPS load (spring pre-load and worm friction at the motor), SI.
    effects : mapping
        Effects-library switches, ``name -> {param: value}`` (empty: thesis model).
    prony_scatter_rel : float
        Relative 1σ of the Prony brake's friction from one independent
        closed-loop trial to the next (0: every trial sees exactly
        ``prony_static_Nm``/``prony_kinetic_Nm``). The simulator backend draws
        each trial's factor from the trial's seed
        (:func:`benchctl.backends.sim.trial_setup`); a rig has its own.
    """

    p_supply_pa: float
    tube_a_m: float
    tube_b_m: float
    tube_exhaust_m: float
    tube_inner_diameter_m: float
    prony_static_Nm: float
    prony_kinetic_Nm: float
    nps_load: Mapping[str, float] | None = None
    effects: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    prony_scatter_rel: float = 0.0


@dataclass(frozen=True)
class TrialSpec:
    """One positioning trial.

    ``start == "random"``: the shaft starts at rest at ``phi0_rad`` (drawn by the
    plan) with the lines vented, and the set-point is ``phi_ref_rad``.
    ``start == "previous"``: the trial continues from the state the previous
    trial left (pressures included); the set-point is the previous set-point
    plus ``move_rad``.
    """

    index: int
    start: Literal["random", "previous"]
    timeout_s: float
    phi0_rad: float | None = None
    phi_ref_rad: float | None = None
    move_rad: float | None = None
    seed: int = 0


@dataclass(frozen=True)
class ClosedLoopTrials:
    """Run trials under a controller sampled at 1 kHz (on the rig: in the PLC)."""

    trials: tuple[TrialSpec, ...]
    controller: Mapping[str, Any]
    kind: Literal["closed_loop"] = "closed_loop"


@dataclass(frozen=True)
class OpenLoopSequence:
    """Apply a sampled input sequence (1 kHz, zero-order hold) open loop.

    ``inputs`` maps command names (``u_prop``, ``dir``, ``brake``,
    ``torque_drive``, ``phi_drive``) to arrays of equal length. ``phi_drive``
    (NaN where free) positions the shaft by hand or by an external drive.

    ``initial``: ``"primed"`` starts from a pressurised, stalled bench (see
    :class:`benchctl.backends.sim.Priming`), ``"vented"`` from every volume at
    atmospheric pressure, ``"continue"`` from the state the previous sequence
    left. ``trial`` numbers the sequence in the recording; ``setup``, when
    given, replaces the run's set-up for this sequence (e.g. another Prony
    brake setting).
    """

    name: str
    inputs: Mapping[str, np.ndarray]
    phi0_rad: float = 0.0
    seed: int = 0
    trial: int = 0
    initial: Literal["primed", "vented", "continue"] = "primed"
    dir0: int = 1
    setup: "BenchSetup | None" = None
    kind: Literal["open_loop"] = "open_loop"


@dataclass(frozen=True)
class OperatorStep:
    """A step that needs a person on the rig (applied automatically on the simulator)."""

    message: str
    kind: Literal["operator"] = "operator"


Step = Union[ClosedLoopTrials, OpenLoopSequence, OperatorStep]


@dataclass(frozen=True)
class Plan:
    """What a protocol does: the set-up and the ordered steps."""

    experiment: str
    setup: BenchSetup
    steps: tuple[Step, ...]

    def n_trials(self) -> int:
        return sum(len(s.trials) for s in self.steps if isinstance(s, ClosedLoopTrials))

    def simulated_seconds(self) -> float:
        """Bench time the plan takes, for progress and ETA."""
        total = 0.0
        for s in self.steps:
            if isinstance(s, ClosedLoopTrials):
                total += sum(t.timeout_s for t in s.trials)
            elif isinstance(s, OpenLoopSequence):
                n = len(next(iter(s.inputs.values()))) if s.inputs else 0
                total += n * 1e-3
        return total
