"""Execute a plan on a backend and record it: the RunEngine of benchctl.

Data flow: protocol → :func:`plan` → backend → :class:`~benchctl.recording.Recorder`
→ run folder. Analysis happens afterwards, on the run folder only.

Whatever happens, the run folder is left readable: the recorder is closed (or,
on a hard kill, its last flushed chunk survives), and ``manifest.json`` says
``complete``, ``aborted`` (interrupted or a backend fault) or ``failed`` (a bug).
"""

from __future__ import annotations

import signal
import sys
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from benchctl.backends import Backend, BackendFault, get_backend
from benchctl.plan import ClosedLoopTrials, OpenLoopSequence, OperatorStep, Plan
from benchctl.recording import Recorder, finish_manifest, new_run_dir, start_manifest


@dataclass
class RunOutcome:
    run_dir: Path
    status: str  # complete | aborted | failed
    reason: str | None = None
    samples: int = 0
    wall_s: float = 0.0


class _RecorderSink:
    """Adapts the recorder to the backends' :class:`~benchctl.backends.Sink`.

    A recorder write is never cut in half by Ctrl-C or SIGTERM: while a write is in
    progress the signal is only noted, and the interrupt is raised when the write
    has finished (see :func:`_interrupts_between_writes`), so the MCAP file stays
    well-formed and ``close()`` can finish it.
    """

    def __init__(self, rec: Recorder, on_workers_started: Callable[[], None] | None = None):
        self.rec = rec
        self.on_workers_started = on_workers_started
        self.samples_written = 0
        self.writing = False
        self.pending: str | None = None

    def _guarded(self, fn, *a, **kw):
        self.writing = True
        try:
            return fn(*a, **kw)
        finally:
            self.writing = False
            if self.pending is not None:
                reason, self.pending = self.pending, None
                raise KeyboardInterrupt(reason)

    def samples(self, trial, samples, t_offset_s):
        self.samples_written += self._guarded(self.rec.write_samples, trial, samples, t_offset_s)

    def state_encoder(self, names):
        """An encoder for worker processes (:meth:`Recorder.state_encoder`): they hand back finished chunks."""
        return self.rec.state_encoder(tuple(names))

    def workers_started(self):
        """The backend's worker processes are running (called once; no fork follows)."""
        hook, self.on_workers_started = self.on_workers_started, None
        if hook is not None:
            hook()

    def chunks(self, chunks, samples):
        """Chunks a :meth:`state_encoder` made, ``samples`` messages in all."""
        self.samples_written += self._guarded(self.rec.write_chunks, chunks, samples)

    def event(self, kind, t=0.0, trial=None, t_offset_s=0.0, **detail):
        self._guarded(self.rec.write_event, kind, t, trial, t_offset_s, **detail)


@contextmanager
def _interrupts_between_writes(sink: _RecorderSink):
    """Ctrl-C and SIGTERM (CI timeouts, ``kill``) end a run: recorded, marked aborted.

    The interrupt is raised at once, unless the sink is in the middle of a
    recorder write; then it is raised as soon as that write is done.
    """

    def handler(signum, frame):
        reason = "Ctrl-C" if signum == signal.SIGINT else f"signal {signum}"
        if sink.writing:
            sink.pending = reason
            return
        raise KeyboardInterrupt(reason)

    try:
        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not in the main thread
        yield
        return
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def execute(
    plan: Plan,
    *,
    protocol: dict,
    protocol_path: str | None,
    backend: Backend | str = "sim",
    backend_options: dict | None = None,
    runs_root: Path = Path("runs"),
    seed: int = 0,
    argv: list[str] | None = None,
    progress: Callable[[float], None] | None = None,
    unattended: bool = False,
    live=None,
    on_workers_started: Callable[[], None] | None = None,
) -> RunOutcome:
    """Run ``plan`` on ``backend`` and write a run folder under ``runs_root``.

    ``live``: a :class:`benchctl.recording.live.LiveServer` that also gets every message recorded.
    ``on_workers_started``: called once when the backend's worker processes have been started
    (none is forked after it), e.g. to prepare the analysis in a thread while they run.

    Parameters
    ----------
    plan : Plan
        The plan to execute, step after step.
    protocol : dict
        The validated protocol in JSON form, stored in the manifest; its ``name`` names the run folder
        (default: the plan's experiment) and the MCAP metadata.
    protocol_path : str or None
        The protocol file, stored in the manifest.
    backend : Backend or str, optional
        A backend instance, or the name of one (``"sim"`` or ``"rig"``, see
        :func:`benchctl.backends.get_backend`). Default ``"sim"``. It is closed at the end.
    backend_options : dict, optional
        Keyword arguments for the backend's constructor when ``backend`` is a name. Default: none.
    runs_root : Path, optional
        Folder under which the run folder is created. Default ``runs``.
    seed : int, optional
        The run's seed, stored in the manifest (the plan's steps carry their own seeds). Default 0.
    argv : list of str, optional
        The command line, stored in the manifest. Default: none.
    progress : callable, optional
        Called by the backend with each increment of recorded bench time, in s. Default: no reporting.
    unattended : bool, optional
        True when no operator is present: passed to the backend's plan check and operator steps (the rig
        refuses operator steps then). Default False.
    live : LiveServer, optional
        Also gets every recorded message. Default: none.
    on_workers_started : callable, optional
        Called without arguments, at most once. Default: none.

    Returns
    -------
    RunOutcome
        The run folder, the status (``complete``, ``aborted`` after an interrupt or a
        :class:`~benchctl.backends.BackendFault`, ``failed`` after any other exception, whose traceback is
        printed to stderr), the reason, the number of samples written and the wall time in s.
    """
    bk = get_backend(backend, **(backend_options or {})) if isinstance(backend, str) else backend
    run_dir = new_run_dir(Path(runs_root), protocol.get("name", plan.experiment))
    start_manifest(run_dir, protocol=protocol, protocol_path=protocol_path, backend=bk.name, seed=seed, argv=argv)
    prog = progress or (lambda dt: None)
    t0 = time.monotonic()
    outcome = RunOutcome(run_dir, "failed")
    try:
        rec = Recorder(
            run_dir / "run.mcap", metadata={"run_id": run_dir.name, "protocol": protocol.get("name", "")}, live=live
        )
    except OSError as e:  # disk full, no permission: the folder must not stay 'running'
        outcome.reason = f"cannot record: {type(e).__name__}: {e}"
        finish_manifest(run_dir, outcome.status, reason=outcome.reason, samples=0)
        bk.close()
        return outcome
    sink = _RecorderSink(rec, on_workers_started)
    try:
        with _interrupts_between_writes(sink):
            check = getattr(bk, "check_plan", None)
            if check is not None:  # e.g. the rig refuses operator steps when unattended, before anything moves
                check(plan, unattended=unattended)
            bk.configure(plan.setup)
            sink.event("run_start", experiment=plan.experiment, backend=bk.name)
            for step in plan.steps:
                if isinstance(step, ClosedLoopTrials):
                    bk.run_closed_loop(step, sink, prog)
                elif isinstance(step, OpenLoopSequence):
                    bk.run_open_loop(step, sink, prog)
                elif isinstance(step, OperatorStep):
                    bk.operator(step, sink, unattended=unattended)
                else:  # pragma: no cover
                    raise TypeError(f"unknown plan step {step!r}")
            sink.event("run_end")
        outcome.status = "complete"
    except KeyboardInterrupt as e:
        outcome.status = "aborted"
        outcome.reason = f"interrupted ({e or 'Ctrl-C'})"
        _safe_event(sink, "interrupted", reason=outcome.reason)
    except BackendFault as e:
        outcome.status = "aborted"
        outcome.reason = f"backend fault: {e}"
        _safe_event(sink, "fault", reason=str(e))
    except Exception as e:  # a bug: keep the data, say what happened
        outcome.status = "failed"
        outcome.reason = f"{type(e).__name__}: {e}"
        _safe_event(sink, "error", reason=outcome.reason, traceback=traceback.format_exc())
        print(traceback.format_exc(), file=sys.stderr)
    finally:
        try:
            bk.close()
        except Exception as e:  # noqa: BLE001 - a backend that does not close cleanly must not cost the data
            print(f"warning: the {type(bk).__name__} did not close cleanly: {type(e).__name__}: {e}", file=sys.stderr)
        rec.close()
        outcome.samples = sink.samples_written
        outcome.wall_s = time.monotonic() - t0
        extra = {"samples": outcome.samples, "wall_s": round(outcome.wall_s, 3)}
        if outcome.reason:
            extra["reason"] = outcome.reason
        finish_manifest(run_dir, outcome.status, **extra)
    return outcome


def _safe_event(sink, kind, **detail):
    """Record an event of the run's end; a recorder that cannot write it (disk full, file closed) is
    reported on stderr, and the run's outcome still reaches the manifest."""
    try:
        sink.event(kind, **detail)
    except (OSError, ValueError) as e:
        print(f"warning: the {kind!r} event could not be recorded: {type(e).__name__}: {e}", file=sys.stderr)
