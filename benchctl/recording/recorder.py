"""Crash-safe MCAP recorder for bench runs.

One MCAP message per sample on :data:`benchctl.signals.STATE_TOPIC`
(``{"trial": int, "t": float, <signal>: float, ...}``) and one per event on
:data:`benchctl.signals.EVENT_TOPIC` (``{"trial", "t", "kind", "detail"}``), JSON
encoded with JSON-schema schemas so that Foxglove plots ``/bench/state.phi``.

Crash safety: the chunk in progress is closed and written to the OS at least every
``flush_interval_s`` of wall time (from :meth:`Recorder.write_samples` itself and from
a background thread while the caller is idle), and the file is ``fsync``-ed at most
once per second. A ``kill -9`` therefore loses at most the last ``flush_interval_s``
of samples; the file then has no summary/footer and is read back by
:func:`analysis.runs.read_samples`, which recovers everything before the cut.

Non-finite values cannot be represented in JSON: a NaN/inf sample value is left out
of that message (the schema does not require signal fields) and reads back as NaN.
"""
from __future__ import annotations

import json
import math
import os
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from benchctl import __version__
from benchctl.signals import EVENT_TOPIC, SIGNALS, STATE_TOPIC

__all__ = ["Recorder", "STATE_SCHEMA_NAME", "EVENT_SCHEMA_NAME", "METADATA_NAME", "jsonable"]

STATE_SCHEMA_NAME = "benchctl.BenchState"
EVENT_SCHEMA_NAME = "benchctl.BenchEvent"
#: Name of the MCAP metadata record holding ``start_time_ns`` and the caller's metadata.
METADATA_NAME = "benchctl.run"

_RESERVED = ("trial", "t")
_BLOCK = 2048  # rows formatted/added between flush checks
_FSYNC_MIN_INTERVAL_S = 1.0


def jsonable(obj: Any) -> Any:
    """Return ``obj`` converted to plain JSON types: numpy scalars/arrays to Python,
    tuples/sets to lists, Paths to str, non-finite floats to ``None``."""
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


def _state_schema(names: tuple[str, ...]) -> bytes:
    props: dict[str, Any] = {
        "trial": {"type": "integer", "description": "trial index"},
    }
    for name in ("t",) + names:
        unit, meaning = SIGNALS.get(name, ("", "recorded signal (not a standard bench signal)"))
        desc = f"[{unit}] {meaning}" if unit else meaning
        props[name] = {"type": "number", "description": desc}
    schema = {
        "title": STATE_SCHEMA_NAME,
        "description": "one bench sample; a non-finite value is omitted from its message",
        "type": "object",
        "properties": props,
        "required": ["trial", "t"],
    }
    return json.dumps(schema).encode()


_EVENT_SCHEMA = json.dumps({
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
}).encode()


class _StateChannel:
    __slots__ = ("channel_id", "names", "body")

    def __init__(self, channel_id: int, names: tuple[str, ...]):
        self.channel_id = channel_id
        self.names = names
        # b'{"trial":%d,"t":%r,"phi":%r,...}' -- %r on a float is repr(), the shortest
        # round-tripping form, so values are stored losslessly.
        keys = [json.dumps(n).replace("%", "%%") for n in ("t",) + names]
        self.body = (",".join(f"{k}:%r" for k in keys) + "}").encode("ascii")

    def template(self, trial: int) -> bytes:
        return b'{"trial":%d,' % trial + self.body


class Recorder:
    """Write one run's samples and events to an MCAP file.

    Use as a context manager, or call :meth:`close` (alias :meth:`finish`) when done;
    closing is idempotent and writes the MCAP summary. If the process dies before
    that, the file is still readable up to the last flush.
    """

    def __init__(self, path: Path | str, *, flush_interval_s: float = 0.5,
                 metadata: dict | None = None, chunk_size: int = 1024 * 1024):
        if not flush_interval_s > 0:
            raise ValueError("flush_interval_s must be > 0")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.flush_interval_s = float(flush_interval_s)
        #: Wall time of the recording start, ns since the Unix epoch; message
        #: ``log_time = start_time_ns + (t_offset_s + t) * 1e9``.
        self.start_time_ns = time.time_ns()
        self._lock = threading.RLock()
        self._closed = False
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"benchctl/{__version__} {LIBRARY_IDENTIFIER}")
        self._state_channels: dict[frozenset, _StateChannel] = {}
        self._seq = 0
        self.samples_written = 0
        self.events_written = 0

        meta = {"start_time_ns": str(self.start_time_ns), "benchctl_version": __version__}
        for k, v in (metadata or {}).items():
            meta[str(k)] = v if isinstance(v, str) else json.dumps(jsonable(v))
        self._writer.add_metadata(METADATA_NAME, meta)

        sid = self._writer.register_schema(EVENT_SCHEMA_NAME, "jsonschema", _EVENT_SCHEMA)
        self._event_channel = self._writer.register_channel(EVENT_TOPIC, "json", sid)

        now = time.monotonic()
        self._last_flush = now
        self._last_fsync = now
        self._dirty = False  # data handed to the Writer but not flushed to the OS
        self._need_fsync = False  # flushed to the OS but not fsync-ed
        self.flush(fsync=True)  # header, metadata reach the disk right away

        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name="benchctl-recorder-flush",
                                         daemon=True)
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

    def _state_channel(self, names: tuple[str, ...]) -> _StateChannel:
        key = frozenset(names)
        ch = self._state_channels.get(key)
        if ch is None:
            sid = self._writer.register_schema(STATE_SCHEMA_NAME, "jsonschema", _state_schema(names))
            cid = self._writer.register_channel(STATE_TOPIC, "json", sid,
                                                metadata={"signals": json.dumps(list(names))})
            ch = _StateChannel(cid, names)
            self._state_channels[key] = ch
        return ch

    def write_samples(self, trial: int, samples: Mapping[str, Any], t_offset_s: float = 0.0) -> int:
        """Record one message per sample on ``/bench/state``.

        ``samples["t"]`` is time since the trial start [s]; every other key is a signal
        (standard names from :data:`benchctl.signals.SIGNALS` or any other name, which
        is kept). All arrays must have the same length. Returns the number written.
        """
        if "t" not in samples:
            raise ValueError("samples must contain 't'")
        if "trial" in samples:
            raise ValueError("'trial' is passed as an argument, not as a signal")
        trial = int(trial)
        t = np.asarray(samples["t"], dtype=np.float64).ravel()
        n = t.shape[0]
        names = tuple(str(k) for k in samples if k != "t")
        cols = [t]
        for name in names:
            a = np.asarray(samples[name], dtype=np.float64).ravel()
            if a.shape[0] != n:
                raise ValueError(f"signal {name!r} has {a.shape[0]} samples, 't' has {n}")
            cols.append(a)
        if not np.all(np.isfinite(t)):
            raise ValueError("'t' must be finite")
        if n == 0:
            return 0
        with self._lock:
            self._check_open()
            ch = self._state_channel(names)
            if ch.names != names:  # same signal set, different order
                order = {nm: i + 1 for i, nm in enumerate(names)}
                cols = [cols[0]] + [cols[order[nm]] for nm in ch.names]
            log_times = (self.start_time_ns
                         + np.round((float(t_offset_s) + t) * 1e9).astype(np.int64)).tolist()
            finite = np.isfinite(np.vstack(cols)).all(axis=0) if len(cols) > 1 else None
            template = ch.template(trial)
            cid = ch.channel_id
            add = self._writer.add_message
            keys = ("t",) + ch.names
            seq = self._seq
            for start in range(0, n, _BLOCK):
                stop = min(n, start + _BLOCK)
                lists = [c[start:stop].tolist() for c in cols]
                datas = [template % row for row in zip(*lists)]
                if finite is not None and not finite[start:stop].all():
                    for i in np.flatnonzero(~finite[start:stop]).tolist():
                        row = {"trial": trial}
                        for k, c in zip(keys, lists):
                            v = c[i]
                            if math.isfinite(v):
                                row[k] = v
                        datas[i] = json.dumps(row, separators=(",", ":")).encode()
                lts = log_times[start:stop]
                for lt, data in zip(lts, datas):
                    add(cid, lt, data, lt, seq)
                    seq = (seq + 1) & 0xFFFFFFFF
                self._dirty = True
                self._maybe_flush()
            self._seq = seq
            self.samples_written += n
        return n

    def write_event(self, kind: str, t: float = 0.0, trial: int | None = None,
                    t_offset_s: float = 0.0, **detail: Any) -> None:
        """Record one event on ``/bench/events``: ``{"trial", "t", "kind", "detail"}``."""
        msg = {"trial": None if trial is None else int(trial), "t": float(t), "kind": str(kind),
               "detail": jsonable(detail)}
        if not math.isfinite(msg["t"]):
            raise ValueError("event t must be finite")
        data = json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
        lt = self.start_time_ns + round((float(t_offset_s) + msg["t"]) * 1e9)
        with self._lock:
            self._check_open()
            self._writer.add_message(self._event_channel, lt, data, lt, self.events_written & 0xFFFFFFFF)
            self.events_written += 1
            self._dirty = True
            self._maybe_flush()

    # ------------------------------------------------------------------ flushing
    def flush(self, fsync: bool = False) -> None:
        """Close the chunk in progress and hand everything to the OS now;
        ``fsync=True`` also forces it to disk (ignoring the once-per-second limit)."""
        with self._lock:
            if self._closed:
                return
            self._writer.flush()  # finalizes the chunk, writes, flushes the stream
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
                self._writer.finish()
                self._file.flush()
                try:
                    os.fsync(self._file.fileno())
                except OSError:
                    pass
            finally:
                self._file.close()

    finish = close
