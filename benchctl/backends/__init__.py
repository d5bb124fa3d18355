"""Backends: the bench as the experiments see it.

Both backends present the same small interface (a :class:`typing.Protocol`, as
Bluesky describes devices): configure the physical set-up, execute the steps of
a :class:`~benchctl.plan.Plan`, and deliver sampled signals on the fixed 1 kHz
clock to a :class:`Sink`. An experiment never knows which backend it runs on.
"""

from __future__ import annotations

from typing import Callable, Mapping, Protocol, runtime_checkable

import numpy as np

from benchctl.plan import BenchSetup, ClosedLoopTrials, OpenLoopSequence, OperatorStep


class Sink(Protocol):
    """Where a backend delivers what it measured (the recorder, in a run)."""

    def samples(self, trial: int, samples: Mapping[str, np.ndarray], t_offset_s: float) -> None:
        """Take the next samples of one trial or open-loop sequence.

        Parameters
        ----------
        trial : int
            Index of the trial or sequence the samples belong to.
        samples : mapping of str to numpy.ndarray
            ``t`` (time since the start of the trial or sequence, in s) and one 1-D array of the same
            length per signal, SI units (:data:`benchctl.signals.SIGNALS`: angles in rad, ``u_prop`` in V,
            pressures in Pa absolute, torques in N m).
        t_offset_s : float
            Start of the trial or sequence within the run, in s; a sample's time in the run is
            ``t_offset_s + t``.
        """
        ...

    def event(self, kind: str, t: float = 0.0, trial: int | None = None, t_offset_s: float = 0.0, **detail) -> None:
        """Take one discrete event.

        Parameters
        ----------
        kind : str
            Event kind (``trial_start``, ``trial_end``, ``primed``, ``safe_state``, ``operator_step``...).
        t : float, optional
            Time of the event since the start of the trial or sequence, in s; default 0.
        trial : int or None, optional
            Index of the trial or sequence; default None: outside any trial.
        t_offset_s : float, optional
            Start of the trial or sequence within the run, in s; default 0.
        **detail
            Event-specific data (JSON-able values).
        """
        ...

    # Optional (the recorder's sink has them): ``state_encoder(names)`` gives a picklable encoder with which
    # worker processes encode and compress their trials themselves, ``chunks(chunks, samples)`` takes the result.


Progress = Callable[[float], None]
"""Called with bench seconds completed since the last call."""


class BackendFault(RuntimeError):
    """The backend could not complete a step (link lost, PLC fault, limit exceeded)."""


@runtime_checkable
class Backend(Protocol):
    name: str

    def configure(self, setup: BenchSetup) -> None:
        """Set up the bench for the run's steps.

        Parameters
        ----------
        setup : BenchSetup
            The physical set-up of the run (SI units).

        Raises
        ------
        BackendFault
            If the bench cannot be set up.
        """
        ...

    def run_closed_loop(self, step: ClosedLoopTrials, sink: Sink, progress: Progress) -> None:
        """Run the step's trials under its controller, delivering samples and events to ``sink``.

        Parameters
        ----------
        step : ClosedLoopTrials
            The trials and the controller.
        sink : Sink
            Receives the samples and events.
        progress : Progress
            Called with the bench seconds (in s) completed since the last call.

        Raises
        ------
        BackendFault
            If the step cannot be completed.
        """
        ...

    def run_open_loop(self, step: OpenLoopSequence, sink: Sink, progress: Progress) -> None:
        """Apply the step's input sequence open loop, delivering samples and events to ``sink``.

        Parameters
        ----------
        step : OpenLoopSequence
            The input sequence (1 kHz, zero-order hold) and its start state.
        sink : Sink
            Receives the samples and events.
        progress : Progress
            Called with the bench seconds (in s) completed since the last call.

        Raises
        ------
        BackendFault
            If the step cannot be completed.
        """
        ...

    def operator(self, step: OperatorStep, sink: Sink, *, unattended: bool) -> None:
        """Carry out a step that needs a person on the rig.

        Parameters
        ----------
        step : OperatorStep
            The step and its message to the operator.
        sink : Sink
            Receives the step's events.
        unattended : bool
            True for a run nobody attends (nobody can confirm the step).

        Raises
        ------
        BackendFault
            If the step cannot be carried out (on the rig: unattended, or not confirmed).
        """
        ...

    def close(self) -> None: ...


def get_backend(name: str, **options) -> Backend:
    """Backend by name: ``sim`` (default) or ``rig``.

    Parameters
    ----------
    name : str
        ``"sim"`` (:class:`benchctl.backends.sim.SimBackend`) or ``"rig"``
        (:class:`benchctl.backends.rig.RigBackend`).
    **options
        Keyword arguments of the backend's constructor (e.g. ``workers``, ``executor`` for the simulator;
        ``rig``, ``ip``, ``timeout_s`` for the rig).

    Returns
    -------
    Backend
        A new backend instance.

    Raises
    ------
    BackendFault
        If the rig backend cannot be imported.
    ValueError
        If ``name`` is neither ``"sim"`` nor ``"rig"``.
    """
    if name == "sim":
        from benchctl.backends.sim import SimBackend

        return SimBackend(**options)
    if name == "rig":
        try:
            from benchctl.backends.rig import RigBackend
        except ImportError as e:  # pragma: no cover - depends on the rig issue
            raise BackendFault(f"the rig backend is not available: {e}") from e
        return RigBackend(**options)
    raise ValueError(f"unknown backend {name!r} (choose sim or rig)")
