"""The simulator backend: runs plan steps on :class:`benchctl.sim.Simulator`.

The controller runs in Python at the PLC's rate (1 kHz, zero-order hold),
vectorised over the trials of a batch; the plant is the compiled kernel.
Independent trials (``start: random``) are batched and, with ``workers > 1``,
spread over local processes; each trial is seeded by its own seed from the plan
(its sensor noise, and the friction its Prony brake has in that trial:
:func:`trial_setup`, ``bench.prony_brake.trial_scatter_rel``), so results do not
depend on the batching or the worker count. Trials that
continue from the previous one (``start: previous``) run as one chain.

Signals are delivered to the sink in chunks of ``chunk_ms`` bench milliseconds
so that the recorder holds everything up to the last chunk when a run is
interrupted.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from typing import Iterator, Mapping, Sequence

import numpy as np

from benchctl.backends.executors import make_executor, resolve_kind
from benchctl.control import make_controller
from benchctl.plan import BenchSetup, ClosedLoopTrials, OpenLoopSequence, OperatorStep, TrialSpec
from benchctl.sim import SimParams, Simulator
from benchctl.sim import model as _m
from benchctl.sim.model import transport_delay_ms
from benchctl.signals import SAMPLE_PERIOD_S
from benchctl.sim.gas import P_ATM


@dataclass(frozen=True)
class Priming:
    """How an independent trial's bench is brought up before the trial starts.

    1. *Fill*: with ``start="pressurised"`` (default) the bench has been holding:
       every volume at supply pressure, the directional valve of the coming
       move energised, the exhaust closed (5 V); the fill is then only a short
       settling. With ``start="vented"`` every volume starts at atmospheric
       pressure, as when the rig is switched on: supply air fills the inlet line
       and drives the motor (tens of revolutions with 5 m tubes) until the
       exhaust line has filled behind it and the shaft stalls.
    2. *Run-in*: the exhaust is opened (``run_in_u_V``) until the shaft has turned
       by more than a vane pitch (``run_in_deg``), then closed again and the
       bench left to settle until the shaft has stood still for ``still_ms``.
       A chamber sealed between exhaust and downstream inlet at supply pressure
       is a state no running motor leaves behind (in service it holds
       compressed exhaust air); the run-in brings every chamber into the running
       cycle, as the end of a previous move would.

    Not recorded as samples; a ``primed`` event carries its duration.
    """

    start: str = "pressurised"
    """``"pressurised"`` (a bench that was holding) or ``"vented"`` (switched on)."""
    fill_max_s: float = 3.0
    """Upper bound on the fill [s]."""
    still_ms: int = 50
    """Consecutive stuck periods that end the fill."""
    min_ms: int = 100
    """Shortest fill (the inlet line must start filling first)."""
    run_in_u_V: float = 6.0
    """Exhaust command during the run-in [V]."""
    run_in_deg: float = 90.0
    """Rotation of the run-in (more than the vane pitch of 72°)."""
    run_in_max_s: float = 1.5
    """Upper bound on the run-in [s]."""
    hold_s: float = 0.4
    """Shortest settling with the exhaust closed after the run-in [s]."""
    hold_max_s: float = 3.0
    """Longest settling: the run-in ends only once the shaft has been still ``still_ms`` [s]."""


TRIAL_SCATTER_STREAM = 0xF51C
"""Spawn key of a trial's friction-scatter draw, apart from its sensor-noise stream."""


def trial_setup(setup: BenchSetup, seed: int) -> BenchSetup:
    """The bench one independent trial meets: the Prony brake friction scaled by this trial's factor.

    The factor is ``1 + prony_scatter_rel · z`` with ``z`` standard normal drawn
    from the trial's own seed (its own stream, so the sensor noise of the trial
    is unchanged) and clipped to ±3σ; static and kinetic level scale together
    (the plates' normal force varies, see
    :data:`benchctl.protocol.common.PRONY_TRIAL_SCATTER_REL`). A trial has the
    same bench whatever its batch or worker.

    Parameters
    ----------
    setup : BenchSetup
        The run's set-up; its ``prony_scatter_rel`` (relative 1σ, dimensionless) sets the scatter.
    seed : int
        The trial's own seed (:attr:`benchctl.plan.TrialSpec.seed`); the draw uses the stream
        ``[seed, TRIAL_SCATTER_STREAM]``, apart from the sensor-noise stream seeded by ``seed`` alone.

    Returns
    -------
    BenchSetup
        A copy of ``setup`` with ``prony_static_Nm`` and ``prony_kinetic_Nm`` (in N m) multiplied by the
        factor (never below 0); ``setup`` itself when ``prony_scatter_rel`` is 0 or negative.

    Examples
    --------
    >>> s = BenchSetup(5.0e5, 5.0, 5.0, 5.0, 2.5e-3, 7.32e-3, 5.37e-3, prony_scatter_rel=0.08)
    >>> a, b = trial_setup(s, 1), trial_setup(s, 1)
    >>> a == b and a.prony_static_Nm != s.prony_static_Nm
    True
    >>> round(a.prony_static_Nm / a.prony_kinetic_Nm, 6) == round(7.32 / 5.37, 6)
    True
    >>> trial_setup(dataclasses.replace(s, prony_scatter_rel=0.0), 1) is not None
    True
    """
    sig = float(setup.prony_scatter_rel)
    if sig <= 0.0:
        return setup
    z = float(np.random.default_rng(np.random.SeedSequence([int(seed), TRIAL_SCATTER_STREAM])).standard_normal())
    f = max(0.0, 1.0 + sig * min(3.0, max(-3.0, z)))
    return dataclasses.replace(
        setup, prony_static_Nm=setup.prony_static_Nm * f, prony_kinetic_Nm=setup.prony_kinetic_Nm * f
    )


SIGNALS = ("phi", "phi_ref", "u_prop", "dir", "brake", "p_supply", "p_a", "p_b", "p_exhaust", "torque")
"""The signals a closed-loop trial records, in the order its samples carry them."""
PRESSURE_SIGNALS = ("p_supply", "p_a", "p_b", "p_exhaust")


def _noise(rng: np.random.Generator, shape, sigma):
    return rng.normal(0.0, sigma, shape) if sigma > 0 else np.zeros(shape)


def simulate_trials(
    setup: BenchSetup,
    controller_cfg: Mapping,
    trials: Sequence[TrialSpec],
    params: SimParams | None = None,
    chunk_ms: int = 1000,
    priming: Priming = Priming(),
    carry: Simulator | None = None,
    sim_factory=Simulator,
) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    """Simulate trials together; yield ``(trial_index, samples_chunk)`` as bench time advances.

    All trials of one call run simultaneously (one row each); for chained trials
    call once per trial with ``carry`` set to the simulator the previous trial
    left (its state continues).

    Parameters
    ----------
    setup : BenchSetup
        The run's set-up; each trial's plant is built from :func:`trial_setup` of it with the trial's seed
        (not used when ``carry`` is given: the carried simulator keeps its plant).
    controller_cfg : mapping
        The protocol's ``controller:`` section (``kind`` and that controller's parameters), passed to
        :func:`benchctl.control.make_controller`, which runs one controller row per trial.
    trials : sequence of TrialSpec
        The trials, one simulator row each. A trial's ``phi_ref_rad`` (in rad) is its set-point; without
        it the set-point is the encoder angle after priming plus ``move_rad`` (in rad). ``timeout_s``
        (in s) is the trial's length; the call runs until the longest has ended.
    params : SimParams, optional
        Simulator parameters (sensor noise, sub-steps); default ``SimParams()``.
    chunk_ms : int, optional
        Length of the chunks yielded, in 1 ms controller periods (default 1000, i.e. 1 s of bench time).
    priming : Priming, optional
        How a fresh bench is brought up before the trials start (default ``Priming()``: the pressurised
        start). Not used when ``carry`` is given.
    carry : Simulator, optional
        The simulator a previous call returned: its state continues, without reset or priming. Default
        None: a fresh simulator is built, reset and primed.
    sim_factory : callable, optional
        ``sim_factory(setups, n, params)`` builds the simulator from the list of per-trial set-ups and the
        number of rows; default :class:`benchctl.sim.Simulator` (a drop-in such as the reference simulator
        may be passed).

    Yields
    ------
    trial_index : int
        The trial's ``index`` (:attr:`benchctl.plan.TrialSpec.index`).
    samples_chunk : dict of str to numpy.ndarray
        That trial's next samples, one 1-D float array of equal length (at most ``chunk_ms``) per key:
        ``t`` (time since the start of this call, in s), ``phi`` and ``phi_ref`` (in rad), ``u_prop``
        (in V), ``dir`` (+1, -1 or 0), ``brake`` (1 engaged, 0 released), ``p_supply``, ``p_a``, ``p_b``,
        ``p_exhaust`` (in Pa, absolute, with the sensor noise of ``params.sensors``) and ``torque``
        (in N m, with its noise). A trial's samples end at its own ``timeout_s``.

    Returns
    -------
    Simulator
        The simulator at the end of the call (the generator's return value, ``StopIteration.value``),
        to pass as ``carry`` to the next chained trial.
    """
    params = params or SimParams()
    n = len(trials)
    # each independent trial meets its own bench (friction scatter); a chain keeps the bench it started on
    sim = carry if carry is not None else sim_factory([trial_setup(setup, t.seed) for t in trials], n, params)
    rngs = [np.random.default_rng(t.seed) for t in trials]
    sens = params.sensors
    fresh = carry is None
    if fresh:
        phi0 = np.array([t.phi0_rad or 0.0 for t in trials])
        sgn = np.array([1 if (t.move_rad or 0.0) >= 0 else -1 for t in trials])
        sim.reset(phi0, p_init=priming_pressure(setup, priming), dir0=sgn)
        prime(sim, sgn, priming)
    enc = sim.encoder()
    phi_start = enc.copy()
    ref = np.array(
        [
            t.phi_ref_rad if t.phi_ref_rad is not None else phi_start[i] + (t.move_rad or 0.0)
            for i, t in enumerate(trials)
        ]
    )
    ctrl = make_controller(controller_cfg, n)
    ctrl.reset(np.ones(n, dtype=bool), enc)
    delay = transport_delay_ms(setup)
    pending: list[tuple] = []
    n_ms = int(round(max(t.timeout_s for t in trials) / SAMPLE_PERIOD_S))
    last = sim.state_signals()
    torque = np.zeros(n)
    rows = min(chunk_ms, n_ms)
    buf = {key: np.empty((rows, n)) for key in SIGNALS}  # one chunk, filled period by period
    buf["phi_ref"][:] = ref
    t0 = 0
    for k in range(n_ms):
        r = k - t0
        phi_meas = enc
        d, u, b = ctrl.step(phi_meas, ref)
        buf["phi"][r] = phi_meas
        buf["u_prop"][r] = u
        buf["dir"][r] = d
        buf["brake"][r] = b
        for key in PRESSURE_SIGNALS:
            buf[key][r] = last[key]
        buf["torque"][r] = torque
        if delay:
            pending.append((d, u, b))
            d, u, b = pending.pop(0) if len(pending) > delay else (np.zeros(n), np.full(n, 5.0), b * 0)
        out = sim.step(d, u, b)
        last = out
        torque = out["torque"]
        enc = sim.encoder()
        if (k + 1) % chunk_ms == 0 or k + 1 == n_ms:
            yield from _emit(buf, trials, t0, k + 1, rngs, sens)
            t0 = k + 1
    return sim


def priming_pressure(setup: BenchSetup, p: Priming) -> float:
    """Initial pressure of every volume for a priming that starts ``p.start``.

    Parameters
    ----------
    setup : BenchSetup
        The set-up; its ``p_supply_pa`` (supply pressure, in Pa, absolute) is the pressurised start.
    p : Priming
        The priming; only its ``start`` is used.

    Returns
    -------
    float
        ``setup.p_supply_pa`` for ``start="pressurised"``, atmospheric pressure
        (:data:`benchctl.sim.gas.P_ATM`) for ``start="vented"``; in Pa, absolute.

    Raises
    ------
    ValueError
        If ``p.start`` is neither ``"pressurised"`` nor ``"vented"``.
    """
    if p.start not in ("pressurised", "vented"):
        raise ValueError(f"Priming.start must be 'pressurised' or 'vented', not {p.start!r}")
    return setup.p_supply_pa if p.start == "pressurised" else P_ATM


def prime(sim: Simulator, dir0: np.ndarray, p: Priming = Priming()) -> np.ndarray:
    """Run the :class:`Priming` sequence on every row; returns its duration per row [s].

    Every row ends at rest (stuck for ``still_ms``) unless a bound is hit: with
    5 m tubes closing the exhaust does not stop a spinning motor at once (the
    exhaust line has to refill first), so the settling waits for standstill.

    Parameters
    ----------
    sim : Simulator
        The simulator, already reset (:meth:`benchctl.sim.Simulator.reset`); every one of its ``sim.n``
        rows is primed, and a row that has settled keeps its state while the others go on.
    dir0 : numpy.ndarray
        Directional valve command per row during the priming: +1 (inlet A supplied) or -1 (inlet B
        supplied), the side of the coming move; shape ``(sim.n,)`` (a scalar is broadcast).
    p : Priming, optional
        Durations, bounds and the run-in command; default ``Priming()``.

    Returns
    -------
    numpy.ndarray
        Duration of the priming per row, in s (bench time, a multiple of the 1 ms period), shape ``(sim.n,)``.
    """
    n = sim.n
    still = np.zeros(n, dtype=int)
    filled = np.zeros(n, dtype=bool)
    moved = np.zeros(n, dtype=bool)
    settled = np.zeros(n, dtype=bool)
    start = np.zeros(n)
    t_done = np.zeros(n)
    rot = math.radians(p.run_in_deg)
    k_fill_max = int(round(p.fill_max_s / SAMPLE_PERIOD_S))
    k_run_max = int(round(p.run_in_max_s / SAMPLE_PERIOD_S))
    k_hold_min = int(round(p.hold_s / SAMPLE_PERIOD_S))
    k_hold_max = int(round(p.hold_max_s / SAMPLE_PERIOD_S))
    k_run = np.zeros(n, dtype=int)
    k_hold = np.zeros(n, dtype=int)
    for k in range(k_fill_max + k_run_max + k_hold_max + 1):
        running = filled & ~moved
        u = np.where(running, p.run_in_u_V, 5.0)
        # rows that are done keep their state, so a trial's priming does not depend on its batch
        out = sim.step(dir0, u) if not settled.any() else _step_rows(sim, ~settled, dir0, u)
        still = np.where(out["omega"] == 0.0, still + 1, 0)
        newly = ~filled & (((still >= p.still_ms) & (k >= p.min_ms)) | (k >= k_fill_max))
        start = np.where(newly, out["phi_wheel"], start)
        filled |= newly
        k_run = np.where(running, k_run + 1, k_run)
        moved |= running & ((np.abs(out["phi_wheel"] - start) >= rot) | (k_run >= k_run_max))
        holding = moved & ~settled & ~running
        k_hold = np.where(holding, k_hold + 1, k_hold)
        done = holding & (((k_hold >= k_hold_min) & (still >= p.still_ms)) | (k_hold >= k_hold_max))
        t_done = np.where(done, (k + 1) * SAMPLE_PERIOD_S, t_done)
        settled |= done
        if settled.all():
            break
    return t_done


def _step_rows(sim, active: np.ndarray, dir0, u: np.ndarray) -> dict[str, np.ndarray]:
    """Advance only the ``active`` rows by one period (the others keep their state).

    Returns ``omega`` and ``phi_wheel`` for every row (the inactive rows' current values).
    """
    idx = np.flatnonzero(active)
    dir0 = np.broadcast_to(np.asarray(dir0, float), (sim.n,))
    if not isinstance(sim, Simulator):
        return sim.step_rows(idx, dir0[idx], u[idx])
    X = sim.X[idx]
    cmd = np.zeros((len(idx), _m.N_CMD))
    cmd[:, _m.C_DIR] = dir0[idx]
    cmd[:, _m.C_U] = u[idx]
    cmd[:, _m.C_PHIDRIVE] = np.nan
    out = sim._out[idx]
    _m.advance_ms(X, sim.P[idx], sim.G, cmd, sim.params.min_substeps, sim._max_step, out)
    sim.X[idx] = X
    sim._out[idx] = out
    return {"omega": sim._out[:, _m.O_OMEGA].copy(), "phi_wheel": sim._out[:, _m.O_PHIW].copy()}


def _emit(buf, trials, k0, k1, rngs, sens):
    """Yield each trial's samples of periods ``k0 … k1 − 1`` from the chunk buffer (rows = periods), with
    its sensor noise drawn from its own stream."""
    t = np.arange(k0, k1) * SAMPLE_PERIOD_S
    for i, spec in enumerate(trials):
        kmax = int(round(spec.timeout_s / SAMPLE_PERIOD_S))
        m = min(k1, kmax) - k0
        if m <= 0:
            continue
        rng = rngs[i]
        s = {"t": t[:m]}
        for key in SIGNALS:
            v = buf[key][:m, i].copy()
            if key in PRESSURE_SIGNALS:
                v += _noise(rng, m, sens.pressure_noise_pa)
            elif key == "torque":
                v += _noise(rng, m, sens.torque_noise_Nm)
            s[key] = v
        yield spec.index, s


def _batch_worker(setup, controller_cfg, trials, params, chunk_ms, spill_dir=None):
    """Process-pool entry point: the whole batch's chunks as a list, or spilled to a file.

    With ``spill_dir`` (a directory the calling process made, on a RAM disk when the
    machine has one) the chunks are written there as one ``.npy`` array and only its
    name and layout are returned (:class:`SpilledChunks`): a batch of 250 trials × 10 s
    is ~200 MB of samples, which took 0.8 s through the process pool's pipe — time the
    worker stood idle and the caller spent reading, serially, once per batch — against
    well under 0.1 s through the file. The caller reads and deletes the file
    (:func:`unspill`); it alone writes the run folder.
    """
    chunks = list(simulate_trials(setup, controller_cfg, trials, params, chunk_ms))
    if spill_dir is None or not chunks:
        return chunks
    keys = tuple(chunks[0][1].keys())
    layout = [(idx, len(c["t"])) for idx, c in chunks]
    data = np.empty((len(keys), sum(m for _, m in layout)), np.result_type(*(chunks[0][1][k] for k in keys)))
    off = 0
    for (_, c), (_, m) in zip(chunks, layout):
        for j, k in enumerate(keys):
            data[j, off : off + m] = c[k]
        off += m
    path = None
    try:
        fd, path = tempfile.mkstemp(suffix=".npy", dir=spill_dir)
        with os.fdopen(fd, "wb") as f:
            np.save(f, data)
    except OSError:  # no room (a small /dev/shm in a container), or the run was torn down: the pipe
        if path is not None:
            try:
                os.remove(path)
            except OSError:
                pass
        return chunks
    return SpilledChunks(path, keys, layout, tuple(chunks[0][1][k].dtype.str for k in keys))


@dataclass(frozen=True)
class EncodedTrial:
    """One trial of a batch as a worker hands it back when the recorder's encoder was passed
    (:func:`_encoded_batch_worker`): its recorded chunks and what the caller needs for its events."""

    index: int
    samples: int
    t_last: float
    phi_ref0: float
    chunks: list


def _encoded_batch_worker(setup, controller_cfg, trials, params, chunk_ms, encoder, offsets):
    """Process-pool entry point: the batch's trials encoded and compressed for the recorder.

    Each trial's samples go into its own :class:`~benchctl.recording.TrialStream` as the
    simulation produces them (``offsets[i]`` is trial ``i``'s time offset in the run), so at
    the end of the batch only the last second of each trial is left to compress: the finished
    trials are in the caller's file moments later, and compressing runs in parallel in the
    workers, not serially in the caller. Returns ``[EncodedTrial]`` in the batch's order.
    """
    streams = {t.index: encoder.stream(t.index) for t in trials}
    first: dict[int, float] = {}
    last: dict[int, float] = {}
    for idx, s in simulate_trials(setup, controller_cfg, trials, params, chunk_ms):
        if idx not in first:
            first[idx] = float(s["phi_ref"][0])
        last[idx] = float(s["t"][-1])
        streams[idx].add(offsets[idx], s)
    return [
        EncodedTrial(
            t.index,
            streams[t.index].samples,
            last.get(t.index, -1.0),
            first.get(t.index, math.nan),
            streams[t.index].finish(),
        )
        for t in trials
    ]


@dataclass(frozen=True)
class SpilledChunks:
    """A worker's batch of chunks in the ``.npy`` file ``path``: one row per signal ``keys``, the
    chunks one after another, ``layout`` their (trial index, samples) in order, ``dtypes`` each signal's."""

    path: str
    keys: tuple
    layout: list
    dtypes: tuple


def unspill(result) -> list:
    """The chunks of a :func:`_batch_worker` result, reading and deleting a spilled file.

    Parameters
    ----------
    result : list or SpilledChunks
        What :func:`_batch_worker` returned: the list of ``(trial_index, samples)`` chunks itself, or a
        :class:`SpilledChunks` naming the ``.npy`` file that holds them.

    Returns
    -------
    list of tuple
        ``(trial_index, samples)`` per chunk, in the worker's order; ``samples`` maps each signal name to
        its 1-D array, in the dtype the worker produced. A list passed in is returned as it is; a spilled
        file is removed (also when reading it fails).
    """
    if not isinstance(result, SpilledChunks):
        return result
    try:
        data = np.load(result.path)
    finally:
        os.remove(result.path)
    out, off = [], 0
    for idx, m in result.layout:
        out.append(
            (idx, {k: data[j, off : off + m].astype(result.dtypes[j], copy=False) for j, k in enumerate(result.keys)})
        )
        off += m
    return out


SPILL_MIN_FREE_BYTES = 2 * 1024**3
"""Free space ``/dev/shm`` must have to take the spilled batches (two workers' batches of 250 trials
× 10 s are 2 × 200 MB at a time; containers often mount a 64 MB ``/dev/shm``). With less, the temp
directory is used, and a worker whose file does not fit returns its samples through the pipe."""


SPILL_PREFIX = "benchctl-batches-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return pid > 0
    return True


def remove_stale_spill_directories(bases=None) -> list[str]:
    """Remove the spill directories of runs whose process is gone (killed before it could clean up);
    a directory's name carries its run's pid. Returns the directories removed.

    Parameters
    ----------
    bases : iterable of str, optional
        Directories searched for entries named ``SPILL_PREFIX<pid>-...``; default (also for an empty
        iterable) ``/dev/shm`` and :func:`tempfile.gettempdir`. A base that cannot be listed is skipped.

    Returns
    -------
    list of str
        Paths of the directories removed (removal errors are ignored). A directory whose pid is alive, or
        whose pid cannot be checked for lack of permission, is kept.
    """
    removed = []
    for base in bases or ("/dev/shm", tempfile.gettempdir()):
        try:
            names = os.listdir(base)
        except OSError:
            continue
        for name in names:
            if not name.startswith(SPILL_PREFIX):
                continue
            pid = name[len(SPILL_PREFIX) :].split("-", 1)[0]
            if pid.isdigit() and not _pid_alive(int(pid)):
                path = os.path.join(base, name)
                shutil.rmtree(path, ignore_errors=True)
                removed.append(path)
    return removed


def spill_directory() -> str:
    """A fresh directory for spilled batches: on ``/dev/shm`` (memory) where it exists and has
    :data:`SPILL_MIN_FREE_BYTES` free, else in the temp directory; its name carries this process's pid
    (:func:`remove_stale_spill_directories`)."""
    shm = "/dev/shm"
    base = None
    if os.path.isdir(shm) and os.access(shm, os.W_OK):
        try:
            if shutil.disk_usage(shm).free >= SPILL_MIN_FREE_BYTES:
                base = shm
        except OSError:
            pass
    return tempfile.mkdtemp(prefix=f"{SPILL_PREFIX}{os.getpid()}-", dir=base)


MAX_BATCH = 250
"""Largest batch of trials stepped together. The controller and the bookkeeping run in
Python once per 1 ms period for the whole batch, so small batches pay that per few trials:
outside the compiled kernel went 29 % of the wall time at 10 trials per batch, 15 % at 50
and 10 % at 100 (5 m campaign, this machine); 250 made the single-process campaign 5 % faster
than 100. Larger batches only add memory (a batch's samples are returned at once by a worker:
~0.8 MB per trial and 10 s, 200 MB for 250 trials)."""


def auto_batch_size(n_trials: int, workers: int) -> int:
    """Trials per batch: as large as :data:`MAX_BATCH` allows while every worker gets two batches.

    Parameters
    ----------
    n_trials : int
        Number of independent trials of the step.
    workers : int
        Number of workers the batches are spread over; 1 or less: one process, the batch is then only
        bounded by :data:`MAX_BATCH`.

    Returns
    -------
    int
        Trials per batch, between 1 and :data:`MAX_BATCH`: ``ceil(n_trials / (2 * workers))`` for several
        workers.
    """
    if workers <= 1:
        return max(1, min(MAX_BATCH, n_trials))
    return max(1, min(MAX_BATCH, math.ceil(n_trials / (2 * workers))))


class SimBackend:
    """Runs plans on the simulator.

    ``workers`` > 1 spreads batches of independent trials over local processes
    (``executor="local"``) or a Dask cluster (``executor="dask"``; the default
    when ``DASK_SCHEDULER_ADDRESS`` is set). See :mod:`benchctl.backends.executors`.
    """

    name = "sim"

    def __init__(
        self,
        workers: int | None = 1,
        batch_size: int | None = None,
        params: SimParams | None = None,
        chunk_ms: int = 1000,
        executor: str | None = None,
    ):
        self.executor = resolve_kind(executor)
        self.workers = max(1, workers or (os.cpu_count() or 1))
        self.batch_size = batch_size
        self.params = params or SimParams()
        self.chunk_ms = chunk_ms
        self.setup: BenchSetup | None = None
        self._last_open: Simulator | None = None
        self._open_offset = 0.0

    def configure(self, setup: BenchSetup) -> None:
        """Take the run's set-up for the following steps and remove stale spill directories.

        Parameters
        ----------
        setup : BenchSetup
            The physical set-up of the run (SI units); kept until the next call.
        """
        self.setup = setup
        remove_stale_spill_directories()  # of runs killed before they could remove theirs

    # ---------------------------------------------------------------- closed loop
    def run_closed_loop(self, step: ClosedLoopTrials, sink, progress) -> None:
        """Simulate the step's trials under its controller and deliver their samples and events to ``sink``.

        Trials that continue from the previous one (``start: previous``) run one after another as a chain;
        otherwise the trials run in batches (:func:`auto_batch_size` unless ``batch_size`` was given), in
        this process or spread over the executor's workers. Trial ``i`` is delivered with the time offset
        of the trials before it in the step (the sum of their ``timeout_s``), with a ``trial_start`` event
        (detail ``phi_ref``, in rad) before its first samples and a ``trial_end`` event once its last sample
        is delivered.

        Parameters
        ----------
        step : ClosedLoopTrials
            The trials and the protocol's controller section.
        sink : Sink
            Receives ``samples``/``event`` calls; when it has ``state_encoder`` (the recorder's sink), the
            workers encode and compress their trials and the chunks go to ``sink.chunks``. Its optional
            ``workers_started`` is called once the worker processes exist.
        progress : callable
            Called with the bench seconds (in s) delivered since the last call.

        Raises
        ------
        AssertionError
            If :meth:`configure` was not called first.
        """
        assert self.setup is not None, "configure() first"
        trials = list(step.trials)
        offsets = np.concatenate([[0.0], np.cumsum([t.timeout_s for t in trials])])
        off = {t.index: offsets[i] for i, t in enumerate(trials)}

        def deliver(idx, s, t_first):
            if t_first == 0.0:
                sink.event("trial_start", 0.0, idx, off[idx], phi_ref=float(s["phi_ref"][0]))
            sink.samples(idx, s, off[idx])
            progress(len(s["t"]) * SAMPLE_PERIOD_S)
            spec = by_index[idx]
            if abs(s["t"][-1] + SAMPLE_PERIOD_S - spec.timeout_s) < 0.5 * SAMPLE_PERIOD_S:
                sink.event("trial_end", float(s["t"][-1]), idx, off[idx])

        def deliver_encoded(et: EncodedTrial):
            if et.samples == 0:
                return
            sink.event("trial_start", 0.0, et.index, off[et.index], phi_ref=et.phi_ref0)
            sink.chunks(et.chunks, et.samples)
            progress(et.samples * SAMPLE_PERIOD_S)
            if abs(et.t_last + SAMPLE_PERIOD_S - by_index[et.index].timeout_s) < 0.5 * SAMPLE_PERIOD_S:
                sink.event("trial_end", et.t_last, et.index, off[et.index])

        by_index = {t.index: t for t in trials}
        chained = any(t.start == "previous" for t in trials)
        if chained:
            sim = None
            for t in trials:
                if t.start == "random":
                    sim = None
                gen = simulate_trials(self.setup, step.controller, [t], self.params, self.chunk_ms, carry=sim)
                while True:
                    try:
                        idx, s = next(gen)
                    except StopIteration as stop:
                        sim = stop.value
                        break
                    deliver(idx, s, float(s["t"][0]))
            return
        size = self.batch_size or auto_batch_size(
            len(trials), self.workers if self.executor == "local" else 4 * self.workers
        )
        batches = [trials[i : i + size] for i in range(0, len(trials), size)]
        if self.executor == "local" and (self.workers == 1 or len(batches) == 1):
            for b in batches:  # in this process, streaming chunk by chunk
                for idx, s in simulate_trials(self.setup, step.controller, b, self.params, self.chunk_ms):
                    deliver(idx, s, float(s["t"][0]))
            return
        ex = make_executor(self.executor, min(self.workers, len(batches)))
        make_encoder = getattr(sink, "state_encoder", None)
        spill = None
        if make_encoder is not None:  # workers encode for the recorder (see _encoded_batch_worker)
            encoder = make_encoder(SIGNALS)
            args = [
                (
                    self.setup,
                    dict(step.controller),
                    b,
                    self.params,
                    self.chunk_ms,
                    encoder,
                    {t.index: float(off[t.index]) for t in b},
                )
                for b in batches
            ]
            results = ex.map(_encoded_batch_worker, args, started=getattr(sink, "workers_started", None))
        else:
            # local workers hand their samples over through files (see _batch_worker); a Dask cluster may be remote
            spill = spill_directory() if self.executor == "local" else None
            args = [(self.setup, dict(step.controller), b, self.params, self.chunk_ms, spill) for b in batches]
            results = ex.map(_batch_worker, args, started=getattr(sink, "workers_started", None))
        try:  # workers return samples; this process alone writes them
            for _pos, res in results:
                if make_encoder is not None:
                    for et in res:
                        deliver_encoded(et)
                    continue
                for idx, s in unspill(res):
                    deliver(idx, s, float(s["t"][0]))
        finally:  # on Ctrl-C / a fault: cancel what has not finished
            results.close()
            ex.close()
            if spill is not None:
                shutil.rmtree(spill, ignore_errors=True)

    # ---------------------------------------------------------------- open loop
    def run_open_loop(self, step: OpenLoopSequence, sink, progress) -> None:
        """Simulate the step's input sequence open loop (1 kHz, zero-order hold) and deliver its samples.

        A ``primed`` start (and a ``continue`` without a previous sequence, or with its own set-up) runs
        the :class:`Priming` sequence first and records a ``primed`` event (detail ``duration_s``, in s);
        ``vented`` starts with every volume at atmospheric pressure. Samples are delivered in chunks of
        ``chunk_ms`` at the time offset of the open-loop sequences run before on this backend.

        Parameters
        ----------
        step : OpenLoopSequence
            The sequence: ``inputs`` (``u_prop`` in V, default 5 V; ``dir`` +1/-1/0, default +1; ``brake``
            0/1, default 0; ``torque_drive`` in N m, default 0; ``phi_drive`` in rad, NaN where free),
            ``initial``, ``phi0_rad`` (in rad), ``dir0``, ``seed`` (sensor noise), ``trial`` and an optional
            ``setup`` replacing the run's.
        sink : Sink
            Receives the samples (``t`` in s since the start of the sequence, ``phi`` in rad, ``u_prop``
            in V, ``dir``, ``brake``, pressures in Pa absolute at the motor and at the valve ends,
            ``torque`` and ``torque_drive`` in N m, ``m_supply_cum`` the supply air delivered since the
            start, in kg) and the ``primed`` event.
        progress : callable
            Called with the bench seconds (in s) delivered since the last call.

        Raises
        ------
        AssertionError
            If :meth:`configure` was not called first.
        """
        assert self.setup is not None, "configure() first"
        inputs = {k: np.asarray(v, float) for k, v in step.inputs.items()}
        n_ms = len(next(iter(inputs.values())))
        setup = step.setup or self.setup
        if step.initial == "continue" and self._last_open is not None and step.setup is None:
            sim = self._last_open
        else:
            sim = Simulator(setup, 1, self.params)
            vented = step.initial == "vented"
            sim.reset(
                np.array([step.phi0_rad]),
                p_init=P_ATM if vented else priming_pressure(setup, Priming()),
                dir0=np.array([step.dir0]),
            )
            if step.initial != "vented":
                t_prime = prime(sim, np.array([step.dir0]))
                sink.event("primed", 0.0, step.trial, duration_s=float(t_prime[0]))
        self._last_open = sim
        rng = np.random.default_rng(step.seed)
        sens = self.params.sensors
        zeros = np.zeros(n_ms)
        dirs = inputs.get("dir", np.ones(n_ms))
        us = inputs.get("u_prop", np.full(n_ms, 5.0))
        brakes = inputs.get("brake", zeros)
        tq = inputs.get("torque_drive", zeros)
        phid = inputs.get("phi_drive", np.full(n_ms, np.nan))
        keys = (
            "phi",
            "u_prop",
            "dir",
            "brake",
            "p_supply",
            "p_a",
            "p_b",
            "p_exhaust",
            "torque",
            "torque_drive",
            "p_a_valve",
            "p_b_valve",
            "p_exhaust_valve",
            "m_supply_cum",
        )
        rec = {k: np.empty(n_ms) for k in keys}
        last = sim.state_signals()
        # supply air delivered since the sequence started (a flow-meter totaliser), kg
        m_sup0 = float(sim.X[0, _m.S_MSUP_CUM])
        last["m_supply_cum"] = np.array([m_sup0])
        # transport_delay effect: the valve commands take effect ``delay`` periods late;
        # before that the valves hold the state the sequence started from
        delay = transport_delay_ms(setup)
        if delay:
            pad = lambda a, v: np.concatenate([np.full(delay, v, float), a])[:n_ms]  # noqa: E731
            dirs_eff, us_eff, brakes_eff = pad(dirs, step.dir0), pad(us, 5.0), pad(brakes, 0.0)
        else:
            dirs_eff, us_eff, brakes_eff = dirs, us, brakes
        torque = 0.0
        k0 = 0
        for k in range(n_ms):
            rec["phi"][k] = sim.encoder()[0]
            rec["u_prop"][k] = us[k]
            rec["dir"][k] = dirs[k]
            rec["brake"][k] = brakes[k]
            rec["torque_drive"][k] = tq[k]
            for p in ("p_supply", "p_a", "p_b", "p_exhaust", "p_a_valve", "p_b_valve", "p_exhaust_valve"):
                rec[p][k] = last[p][0]
            rec["m_supply_cum"][k] = last["m_supply_cum"][0] - m_sup0
            rec["torque"][k] = torque
            out = sim.step(
                np.array([dirs_eff[k]]),
                np.array([us_eff[k]]),
                np.array([brakes_eff[k]]),
                np.array([tq[k]]),
                np.array([phid[k]]),
            )
            last = out
            torque = out["torque"][0]
            if (k + 1) % self.chunk_ms == 0 or k + 1 == n_ms:
                s = {"t": np.arange(k0, k + 1) * SAMPLE_PERIOD_S}
                for key, a in rec.items():
                    v = a[k0 : k + 1].copy()
                    if key.startswith("p_"):
                        v += _noise(rng, len(v), sens.pressure_noise_pa)
                    elif key == "torque":
                        v += _noise(rng, len(v), sens.torque_noise_Nm)
                    s[key] = v
                sink.samples(step.trial, s, self._open_offset)
                progress(len(s["t"]) * SAMPLE_PERIOD_S)
                k0 = k + 1
        self._open_offset += n_ms * SAMPLE_PERIOD_S

    def operator(self, step: OperatorStep, sink, *, unattended: bool) -> None:
        """Apply an operator step automatically: record an ``operator_step`` event confirmed by the simulator.

        Parameters
        ----------
        step : OperatorStep
            The step; its ``message`` goes into the event.
        sink : Sink
            Receives the event.
        unattended : bool
            Whether nobody can answer; not used (the simulator needs no one).
        """
        sink.event("operator_step", 0.0, None, message=step.message, confirmed_by="simulator (automatic)")

    def close(self) -> None:
        pass
