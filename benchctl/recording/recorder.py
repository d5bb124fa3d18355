"""Crash-safe MCAP recorder for bench runs.

Samples go to :data:`benchctl.signals.STATE_TOPIC`, one message per sample, as ROS 2
messages in CDR (:mod:`benchctl.recording.cdr`: ``int32 trial, float64 t, float64
<signal>...``), so Foxglove plots ``/bench/state.phi`` without a plug-in; they are
encoded a whole sample array at a time and written as chunks assembled from those
arrays (:mod:`benchctl.recording.mcapfile`). Worker processes may encode and compress
their trials themselves (:class:`StateEncoder`); the recorder then only writes the
chunks (:meth:`Recorder.write_chunks`) and remains the file's one writer. Events go
to :data:`benchctl.signals.EVENT_TOPIC` as JSON (``{"trial", "t", "kind",
"detail"}``, JSON-schema schema): few, and of free form.

Crash safety: whatever has been handed to the recorder is compressed and written to
the OS at least every ``flush_interval_s`` of wall time (from the writes themselves
and from a background thread while the caller is idle), a chunk from a worker at
once, and the file is ``fsync``-ed at most once per second. A ``kill -9`` therefore
loses at most the last ``flush_interval_s`` of samples; the file then has no
summary/footer and is read back by :func:`analysis.runs.read_samples`, which recovers
everything before the cut.

A live view (:mod:`benchctl.recording.live`) can be attached: every message written
is also published to it.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import zstandard

from benchctl import __version__
from benchctl.recording.cdr import MESSAGE_ENCODING, SCHEMA_ENCODING, STATE_SCHEMA_NAME, StateLayout
from benchctl.recording.mcapfile import ZSTD_LEVEL, ChunkBuilder, EncodedChunk, McapFile
from benchctl.signals import EVENT_TOPIC, STATE_TOPIC

__all__ = [
    "Recorder",
    "StateEncoder",
    "TrialStream",
    "STATE_SCHEMA_NAME",
    "EVENT_SCHEMA_NAME",
    "METADATA_NAME",
    "jsonable",
]

EVENT_SCHEMA_NAME = "benchctl.BenchEvent"
#: Name of the MCAP metadata record holding ``start_time_ns`` and the caller's metadata.
METADATA_NAME = "benchctl.run"

_FSYNC_MIN_INTERVAL_S = 1.0
CHUNK_BYTES = 4 * 1024 * 1024
"""Uncompressed size at which a chunk is closed (a trial of 15 s at 1 kHz is 1.9 MB: one chunk)."""


def jsonable(obj: Any) -> Any:
    """Return ``obj`` converted to plain JSON types: numpy scalars/arrays to Python,
    tuples/sets to lists, Paths to str, non-finite floats to ``None``.

    Mappings become dicts with ``str`` keys, pydantic models their ``model_dump()``; values converted
    recursively. Any other object (a dataclass included) becomes ``str(obj)``.

    Parameters
    ----------
    obj : object
        The value to convert.

    Returns
    -------
    object
        A value of ``dict``, ``list``, ``str``, ``int``, ``float``, ``bool`` or ``None``, nested, that
        :func:`json.dumps` takes with ``allow_nan=False``.
    """
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "model_dump"):  # pydantic models
        return jsonable(obj.model_dump())
    return str(obj)


_EVENT_SCHEMA = json.dumps(
    {
        "title": EVENT_SCHEMA_NAME,
        "description": "a discrete bench event",
        "type": "object",
        "properties": {
            "trial": {"type": ["integer", "null"], "description": "trial index, null outside trials"},
            "t": {"type": "number", "description": "[s] time since start of the trial or sequence"},
            "kind": {"type": "string", "description": "event kind"},
            "detail": {"type": "object", "description": "event-specific data"},
        },
        "required": ["t", "kind"],
    }
).encode()


def _log_times(start_time_ns: int, t_offset_s: float, t: np.ndarray) -> np.ndarray:
    return start_time_ns + np.round((float(t_offset_s) + t) * 1e9).astype(np.int64)


def _columns(samples: Mapping[str, Any]) -> tuple[np.ndarray, tuple[str, ...], list[np.ndarray]]:
    """``t``, the signal names and their float64 columns of one write, checked."""
    if "t" not in samples:
        raise ValueError("samples must contain 't'")
    if "trial" in samples:
        raise ValueError("'trial' is passed as an argument, not as a signal")
    t = np.asarray(samples["t"], dtype=np.float64).ravel()
    n = t.shape[0]
    names = tuple(str(k) for k in samples if k != "t")
    cols = []
    for name in names:
        a = np.asarray(samples[name], dtype=np.float64).ravel()
        if a.shape[0] != n:
            raise ValueError(f"signal {name!r} has {a.shape[0]} samples, 't' has {n}")
        cols.append(a)
    if not np.all(np.isfinite(t)):
        raise ValueError("'t' must be finite")
    return t, names, cols


@dataclass(frozen=True)
class StateEncoder:
    """Encodes and compresses samples of one registered ``/bench/state`` channel, anywhere (picklable:
    worker processes use it to hand back finished chunks, see :meth:`Recorder.state_encoder`)."""

    channel_id: int
    names: tuple
    start_time_ns: int
    level: int = ZSTD_LEVEL
    chunk_bytes: int = CHUNK_BYTES

    def stream(self, trial: int) -> "TrialStream":
        """A :class:`TrialStream` for the samples of ``trial``.

        Parameters
        ----------
        trial : int
            Index of the trial, written in every message.

        Returns
        -------
        TrialStream
            An empty stream encoding with this encoder's channel, signals and start time.
        """
        return TrialStream(self, int(trial))


class TrialStream:
    """One trial's samples, encoded and compressed piece by piece as they are produced, so that the
    trial's chunks are ready (:meth:`finish`) moments after its last sample."""

    def __init__(self, encoder: StateEncoder, trial: int):
        self.encoder = encoder
        self.trial = trial
        self.layout = StateLayout(tuple(encoder.names))
        self.samples = 0
        self._chunks: list[EncodedChunk] = []
        self._open()

    def _open(self) -> None:
        self._z = zstandard.ZstdCompressor(level=self.encoder.level).compressobj()
        self._out: list[bytes] = []
        self._index: list[np.ndarray] = []
        self._crc = 0
        self._size = 0

    def add(self, t_offset_s: float, samples: Mapping[str, Any]) -> None:
        """Append the next piece of the trial (``t`` since the trial start, every signal of the channel).

        A chunk is closed whenever the uncompressed records reach the encoder's ``chunk_bytes``.

        Parameters
        ----------
        t_offset_s : float
            Start of the trial within the run, in s; a message's log time is
            ``start_time_ns + (t_offset_s + t) * 1e9`` ns.
        samples : mapping of str to array_like
            ``t`` (time since the trial start, in s, finite) and one 1-D array of the same length per
            signal of the channel, in any order, SI units.

        Raises
        ------
        ValueError
            If ``t`` is missing or not finite, a ``trial`` key is present, the lengths differ, or the
            signals are not those of the channel.
        """
        t, names, cols = _columns(samples)
        if names != self.layout.names:
            if set(names) != set(self.layout.names):
                raise ValueError(f"signals {names} are not the channel's {self.layout.names}")
            order = {nm: i for i, nm in enumerate(names)}
            cols = [cols[order[nm]] for nm in self.layout.names]
        n = len(t)
        if n == 0:
            return
        cid = self.encoder.channel_id
        lt = _log_times(self.encoder.start_time_ns, t_offset_s, t)
        raw = self.layout.records(cid, self.trial, t, cols, lt, self.samples).view(np.uint8)
        item = self.layout.record_dtype.itemsize
        self._index.append(
            np.stack([lt.astype(np.uint64), self._size + np.arange(n, dtype=np.uint64) * np.uint64(item)], axis=1)
        )
        self._crc = zlib.crc32(raw, self._crc)
        self._out.append(self._z.compress(raw))
        self._size += raw.nbytes
        self.samples += n
        if self._size >= self.encoder.chunk_bytes:
            self._close()

    def _close(self) -> None:
        if not self._size:
            return
        self._out.append(self._z.flush())
        ix = np.concatenate(self._index)
        if len(ix) > 1 and np.any(ix[1:, 0] < ix[:-1, 0]):
            ix = ix[np.argsort(ix[:, 0], kind="stable")]
        self._chunks.append(
            EncodedChunk(
                b"".join(self._out),
                self._size,
                self._crc,
                int(ix[:, 0].min()),
                int(ix[:, 0].max()),
                {self.encoder.channel_id: ix},
            )
        )
        self._open()

    def finish(self) -> list[EncodedChunk]:
        """The trial's chunks (the last one closed now).

        Returns
        -------
        list of EncodedChunk
            The chunks closed since the last call, in order (empty if no sample was added); the stream
            starts over empty.
        """
        self._close()
        out, self._chunks = self._chunks, []
        return out


class Recorder:
    """Write one run's samples and events to an MCAP file.

    Use as a context manager, or call :meth:`close` (alias :meth:`finish`) when done;
    closing is idempotent and writes the MCAP summary. If the process dies before
    that, the file is still readable up to the last flush.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        flush_interval_s: float = 0.5,
        metadata: dict | None = None,
        chunk_size: int = CHUNK_BYTES,
        live=None,
    ):
        if not flush_interval_s > 0:
            raise ValueError("flush_interval_s must be > 0")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.flush_interval_s = float(flush_interval_s)
        self.chunk_size = int(chunk_size)
        #: Wall time of the recording start, ns since the Unix epoch; message
        #: ``log_time = start_time_ns + (t_offset_s + t) * 1e9``.
        self.start_time_ns = time.time_ns()
        self._lock = threading.RLock()
        self._closed = False
        self._live = live
        self._file = open(self.path, "wb")
        self._mcap = McapFile(self._file, library=f"benchctl/{__version__}")
        self._layouts: dict[int, StateLayout] = {}
        self._state_channels: dict[frozenset, int] = {}
        self._pending: dict[int, ChunkBuilder] = {}
        self._seq: dict[int, int] = {}
        self.samples_written = 0
        self.events_written = 0

        meta = {"start_time_ns": str(self.start_time_ns), "benchctl_version": __version__}
        for k, v in (metadata or {}).items():
            meta[str(k)] = v if isinstance(v, str) else json.dumps(jsonable(v))
        self._mcap.metadata(METADATA_NAME, meta)

        sid = self._mcap.schema(EVENT_SCHEMA_NAME, "jsonschema", _EVENT_SCHEMA)
        self._event_channel = self._mcap.channel(EVENT_TOPIC, "json", sid)
        if live is not None:
            live.add_channel(self._event_channel, EVENT_TOPIC, "json", EVENT_SCHEMA_NAME, "jsonschema", _EVENT_SCHEMA)

        now = time.monotonic()
        self._last_flush = now
        self._last_fsync = now
        self._dirty = False  # data handed to the recorder but not written to the OS
        self._need_fsync = False  # written to the OS but not fsync-ed
        self.flush(fsync=True)  # header, metadata reach the disk right away

        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name="benchctl-recorder-flush", daemon=True)
        self._flusher.start()

    # ------------------------------------------------------------------ context
    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    # ------------------------------------------------------------------ writing
    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"recorder for {self.path} is closed")

    def _state_channel(self, names: tuple[str, ...]) -> int:
        """The channel of this signal set (in any order), registered on first use."""
        cid = self._state_channels.get(frozenset(names))
        if cid is None:
            layout = StateLayout(names)
            sid = self._mcap.schema(STATE_SCHEMA_NAME, SCHEMA_ENCODING, layout.schema)
            cid = self._mcap.channel(STATE_TOPIC, MESSAGE_ENCODING, sid, metadata={"signals": json.dumps(list(names))})
            self._state_channels[frozenset(names)] = cid
            self._layouts[cid] = layout
            if self._live is not None:
                self._live.add_channel(
                    cid, STATE_TOPIC, MESSAGE_ENCODING, STATE_SCHEMA_NAME, SCHEMA_ENCODING, layout.schema
                )
        return cid

    def state_encoder(self, names: tuple[str, ...]) -> StateEncoder:
        """A :class:`StateEncoder` for samples with the signals ``names`` (the channel is registered now).

        Parameters
        ----------
        names : tuple of str
            The signal names (``t`` excluded); a set already registered in another order reuses its
            channel and that channel's order.

        Returns
        -------
        StateEncoder
            A picklable encoder of that channel with this recorder's start time.

        Raises
        ------
        ValueError
            If the recorder is closed.
        """
        with self._lock:
            self._check_open()
            cid = self._state_channel(tuple(names))
            return StateEncoder(cid, self._layouts[cid].names, self.start_time_ns)

    def write_samples(self, trial: int, samples: Mapping[str, Any], t_offset_s: float = 0.0) -> int:
        """Record one message per sample on ``/bench/state``.

        ``samples["t"]`` is time since the trial start [s]; every other key is a signal
        (standard names from :data:`benchctl.signals.SIGNALS` or any other name, which
        is kept). All arrays must have the same length. Returns the number written.

        Parameters
        ----------
        trial : int
            Index of the trial or sequence, written in every message.
        samples : mapping of str to array_like
            ``t`` (in s, finite) and the signals, each converted to a 1-D float64 array; a channel is
            registered per signal set (in any order).
        t_offset_s : float, optional
            Start of the trial within the run, in s; a message's log time is
            ``start_time_ns + (t_offset_s + t) * 1e9`` ns. Default 0.

        Returns
        -------
        int
            Number of messages (samples) written; 0 for empty arrays.

        Raises
        ------
        ValueError
            If ``t`` is missing or not finite, a ``trial`` key is present, the lengths differ, or the
            recorder is closed (checked only when there are samples).
        """
        t, names, cols = _columns(samples)
        trial = int(trial)
        n = t.shape[0]
        if n == 0:
            return 0
        with self._lock:
            self._check_open()
            cid = self._state_channel(names)
            layout = self._layouts[cid]
            if layout.names != names:  # same signal set, other order
                order = {nm: i for i, nm in enumerate(names)}
                cols = [cols[order[nm]] for nm in layout.names]
            lt = _log_times(self.start_time_ns, t_offset_s, t)
            seq = self._seq.get(cid, 0)
            rec = layout.records(cid, trial, t, cols, lt, seq)
            self._seq[cid] = seq + n
            b = self._pending.setdefault(cid, ChunkBuilder())
            b.add_records(cid, rec, lt)
            if self._live is not None:
                self._live.log_records(cid, rec)
            self.samples_written += n
            self._dirty = True
            if b.size >= self.chunk_size:
                self._write_pending(cid)
            self._maybe_flush()
        return n

    def write_chunks(self, chunks: Iterable[EncodedChunk], samples: int) -> int:
        """Write chunks a :class:`StateEncoder` made (``samples`` messages in all) and hand them to the OS.

        Parameters
        ----------
        chunks : iterable of EncodedChunk
            The chunks (:meth:`TrialStream.finish`), of channels this recorder registered.
        samples : int
            Number of messages in the chunks, added to :attr:`samples_written` as given.

        Returns
        -------
        int
            ``samples``.

        Raises
        ------
        ValueError
            If the recorder is closed.
        """
        with self._lock:
            self._check_open()
            for c in chunks:
                self._mcap.chunk(c)
                if self._live is not None:
                    self._live.log_chunk(c, self._layouts)
            self._file.flush()
            self._need_fsync = True
            self.samples_written += int(samples)
            self._maybe_flush()
        return int(samples)

    def write_event(
        self, kind: str, t: float = 0.0, trial: int | None = None, t_offset_s: float = 0.0, **detail: Any
    ) -> None:
        """Record one event on ``/bench/events``: ``{"trial", "t", "kind", "detail"}``.

        Parameters
        ----------
        kind : str
            Event kind.
        t : float, optional
            Time since the start of the trial or sequence, in s; default 0.
        trial : int or None, optional
            Index of the trial or sequence; default None: outside any trial.
        t_offset_s : float, optional
            Start of the trial within the run, in s (log time ``start_time_ns + (t_offset_s + t) * 1e9``
            ns); default 0.
        **detail
            Event-specific data, converted with :func:`jsonable`.

        Raises
        ------
        ValueError
            If ``t`` is not finite or the recorder is closed.
        """
        msg = {
            "trial": None if trial is None else int(trial),
            "t": float(t),
            "kind": str(kind),
            "detail": jsonable(detail),
        }
        if not math.isfinite(msg["t"]):
            raise ValueError("event t must be finite")
        data = json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
        lt = self.start_time_ns + round((float(t_offset_s) + msg["t"]) * 1e9)
        with self._lock:
            self._check_open()
            cid = self._event_channel
            self._pending.setdefault(cid, ChunkBuilder()).add_message(cid, self.events_written, lt, data)
            if self._live is not None:
                self._live.log(cid, data, lt)
            self.events_written += 1
            self._dirty = True
            self._maybe_flush()

    # ------------------------------------------------------------------ flushing
    def _write_pending(self, cid: int | None = None) -> None:
        for c in [cid] if cid is not None else list(self._pending):
            chunk = self._pending[c].finish()
            if chunk is not None:
                self._mcap.chunk(chunk)
        self._file.flush()

    def flush(self, fsync: bool = False) -> None:
        """Close the chunks in progress and hand everything to the OS now;
        ``fsync=True`` also forces it to disk (ignoring the once-per-second limit).

        Parameters
        ----------
        fsync : bool, optional
            Default False: ``fsync`` only if the last one is at least a second old. Does nothing on a
            closed recorder.
        """
        with self._lock:
            if self._closed:
                return
            self._write_pending()
            self._dirty = False
            self._need_fsync = True
            now = time.monotonic()
            self._last_flush = now
            if fsync or now - self._last_fsync >= _FSYNC_MIN_INTERVAL_S:
                self._fsync(now)

    def _fsync(self, now: float) -> None:
        try:
            os.fsync(self._file.fileno())
        except OSError:
            pass  # e.g. a filesystem without fsync: the OS still has the data
        self._last_fsync = now
        self._need_fsync = False

    def _maybe_flush(self) -> None:
        now = time.monotonic()
        if self._dirty and now - self._last_flush >= self.flush_interval_s:
            self.flush()
        elif self._need_fsync and now - self._last_fsync >= _FSYNC_MIN_INTERVAL_S:
            self._fsync(now)

    def _flush_loop(self) -> None:
        period = min(self.flush_interval_s / 2, 0.25)
        while not self._stop.wait(period):
            with self._lock:
                if self._closed:
                    return
                self._maybe_flush()

    # ------------------------------------------------------------------ closing
    def close(self) -> None:
        """Write the MCAP summary and footer, fsync and close the file. Idempotent."""
        if self._closed:
            return
        self._stop.set()
        if self._flusher.is_alive() and threading.current_thread() is not self._flusher:
            self._flusher.join()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._write_pending()
                self._mcap.finish()
                self._file.flush()
                try:
                    os.fsync(self._file.fileno())
                except OSError:
                    pass
            finally:
                self._file.close()

    finish = close
