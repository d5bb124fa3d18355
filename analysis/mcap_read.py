"""Reading ``run.mcap``: the samples and events of a run, in either encoding the recorder writes.

Samples are read in CDR (``ros2msg`` schema, :mod:`benchctl.recording.cdr`: a chunk of fixed-size
records viewed as one structured array) or JSON (one object per sample, parsed a batch of messages at
a time). The record loop is tolerant: a file whose writer was killed (no summary/footer, a truncated
last record, a chunk that does not decompress) is read up to the damage and flagged ``recovered=True``;
everything before is kept. Format: the MCAP specification (https://mcap.dev/spec).
"""

from __future__ import annotations

import io
import json
import math
import os
import struct
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from benchctl.recording.cdr import MESSAGE_ENCODING, RECORD_HEADER_BYTES, SCHEMA_ENCODING, parse_ros2msg, payload_dtype
from benchctl.recording.runfolder import MCAP_NAME
from benchctl.signals import EVENT_TOPIC, STATE_TOPIC

try:
    import zstandard
except ImportError:  # pragma: no cover
    zstandard = None
try:
    import lz4.frame as _lz4  # type: ignore
except ImportError:
    _lz4 = None

__all__ = ["MAGIC", "McapContents", "read_mcap", "read_samples", "read_events", "samples_frame", "events_frame"]

MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_METADATA = 0x02, 0x03, 0x04, 0x05, 0x06, 0x0C
_REC_HDR = struct.Struct("<BQ")
_MSG_HDR = struct.Struct("<HIQQ")
_CHUNK_HDR = struct.Struct("<QQQI")


class _Corrupt(Exception):
    pass


# --------------------------------------------------------------------------- MCAP
@dataclass
class McapContents:
    """Raw contents of one MCAP file: messages grouped by channel."""

    channels: dict[int, tuple[str, str, int]] = field(default_factory=dict)  # id -> topic, enc, schema
    channel_metadata: dict[int, dict[str, str]] = field(default_factory=dict)
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)  # id -> name, enc, data
    messages: dict[int, tuple[list[int], list[bytes]]] = field(default_factory=dict)  # id -> log_times, datas
    #: id -> chunks of fixed-size message records on one channel, each an (n, record bytes) uint8 array
    blocks: dict[int, list[np.ndarray]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    recovered: bool = False
    #: why the file was recovered (``None`` if it ended with a valid footer)
    problem: str | None = None


def _str(buf, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise _Corrupt("string past end of record")
    return bytes(buf[pos : pos + n]).decode("utf-8"), pos + n


def _map(buf, pos: int) -> tuple[dict[str, str], int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    pos += 4
    end = pos + n
    out = {}
    while pos < end:
        k, pos = _str(buf, pos)
        v, pos = _str(buf, pos)
        out[k] = v
    return out, end


def _records(
    buf, pos: int, end: int, out: McapContents, in_chunk: bool, chunks: list | None = None
) -> tuple[int, bool]:
    """Parse records in ``buf[pos:end]`` into ``out``. Returns (stop position, footer seen).
    Stops (without raising) at a record that runs past ``end``; raises _Corrupt on
    malformed content. With ``chunks`` a chunk is decompressed in a thread and its future
    appended there (the caller adds its records, in order), else decompressed and added now."""
    unpack_rec = _REC_HDR.unpack_from
    unpack_msg = _MSG_HDR.unpack_from
    messages = out.messages
    while pos + 9 <= end:
        op, length = unpack_rec(buf, pos)
        body = pos + 9
        rec_end = body + length
        if rec_end > end:
            if in_chunk:
                raise _Corrupt("record runs past the end of its chunk")
            return pos, False
        if op == _OP_MESSAGE:
            if length < 22:
                raise _Corrupt("short message record")
            cid, _seq, log_time, _pub = unpack_msg(buf, body)
            entry = messages.get(cid)
            if entry is None:
                entry = messages[cid] = ([], [])
            entry[0].append(log_time)
            entry[1].append(bytes(buf[body + 22 : rec_end]))
        elif op == _OP_CHUNK:
            if chunks is None:
                _add_chunk(_inflate(buf, body, rec_end), out)
            else:
                chunks.append(_pool().submit(_inflate, buf, body, rec_end))
        elif op == _OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", buf, body)
            name, p = _str(buf, body + 2)
            enc, p = _str(buf, p)
            (n,) = struct.unpack_from("<I", buf, p)
            out.schemas.setdefault(sid, (name, enc, bytes(buf[p + 4 : p + 4 + n])))
        elif op == _OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", buf, body)
            topic, p = _str(buf, body + 4)
            enc, p = _str(buf, p)
            meta, _ = _map(buf, p)
            out.channels.setdefault(cid, (topic, enc, sid))
            out.channel_metadata.setdefault(cid, meta)
        elif op == _OP_METADATA:
            name, p = _str(buf, body)
            meta, _ = _map(buf, p)
            out.metadata.setdefault(name, meta)
        elif op == _OP_FOOTER and not in_chunk:
            return rec_end, True
        pos = rec_end
    return pos, False


_POOL = None


def _pool():
    """Threads that decompress chunks while the file is scanned (zstd and crc32 release the GIL)."""
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(
            max_workers=max(1, min(4, os.cpu_count() or 1)), thread_name_prefix="benchctl-mcap-read"
        )
    return _POOL


def _inflate(buf, body: int, rec_end: int) -> bytes:
    """The checked, decompressed records of the chunk record at ``body``; raises _Corrupt."""
    _start, _end, usize, crc = _CHUNK_HDR.unpack_from(buf, body)
    comp, p = _str(buf, body + 28)
    (rlen,) = struct.unpack_from("<Q", buf, p)
    p += 8
    if p + rlen > rec_end:
        raise _Corrupt("chunk records run past the chunk")
    data = buf[p : p + rlen]
    try:
        if comp == "zstd":
            if zstandard is None:
                raise _Corrupt("zstd chunk but the zstandard package is not installed")
            data = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        elif comp == "lz4":
            if _lz4 is None:
                raise _Corrupt("lz4 chunk but the lz4 package is not installed")
            data = _lz4.decompress(bytes(data))
        elif comp == "":
            data = bytes(data)
        else:
            raise _Corrupt(f"unknown chunk compression {comp!r}")
    except _Corrupt:
        raise
    except Exception as exc:
        raise _Corrupt(f"chunk does not decompress: {exc}") from exc
    if len(data) != usize or (crc and zlib.crc32(data) != crc):
        raise _Corrupt("chunk size or CRC mismatch")
    return data


def _add_chunk(data: bytes, out: McapContents) -> None:
    """Add the records of a decompressed chunk to ``out``; raises _Corrupt (adding nothing) if malformed."""
    # Parse into a scratch object first so a corrupt chunk adds nothing half-way.
    scratch = McapContents(
        channels=out.channels, schemas=out.schemas, metadata=out.metadata, channel_metadata=out.channel_metadata
    )
    if _fixed_records(data, scratch):
        for cid, blocks in scratch.blocks.items():
            out.blocks.setdefault(cid, []).extend(blocks)
        return
    _chunk_records(data, scratch)
    for cid, (lts, datas) in scratch.messages.items():
        entry = out.messages.get(cid)
        if entry is None:
            out.messages[cid] = (lts, datas)
        else:
            entry[0].extend(lts)
            entry[1].extend(datas)


_REC_MSG = struct.Struct("<BQHIQQ")
_REC_HEAD = {"names": ["op", "length", "cid"], "formats": ["u1", "<u8", "<u2"], "offsets": [0, 1, 9]}


def _fixed_records(data: bytes, out: McapContents) -> bool:
    """A chunk of same-size message records on one ``cdr`` channel (what the recorder writes for samples) is
    kept as one array, without a Python object per message. ``False`` (nothing added) for any other chunk."""
    end = len(data)
    if end < 31:
        return False
    op, length, cid, _seq, _lt, _pub = _REC_MSG.unpack_from(data, 0)
    size = 9 + length
    if op != _OP_MESSAGE or length < 22 or end % size or out.channels.get(cid, ("", ""))[1] != MESSAGE_ENCODING:
        return False
    head = np.frombuffer(data, dtype=np.dtype({**_REC_HEAD, "itemsize": size}))
    if not ((head["op"] == _OP_MESSAGE).all() and (head["length"] == length).all() and (head["cid"] == cid).all()):
        return False
    out.blocks.setdefault(cid, []).append(np.frombuffer(data, dtype=np.uint8).reshape(-1, size))
    return True


def _chunk_records(data: bytes, out: McapContents) -> None:
    """Hot loop over a decompressed chunk: messages inline, anything else via _records."""
    unpack = _REC_MSG.unpack_from
    end = len(data)
    pos = 0
    last_cid = None
    lts_append = datas_append = None
    messages = out.messages
    while pos + 31 <= end:
        op, length, cid, _seq, log_time, _pub = unpack(data, pos)
        rec_end = pos + 9 + length
        if op != _OP_MESSAGE:
            nxt, _ = _records(data, pos, min(end, rec_end), out, in_chunk=True)
            if nxt != rec_end:
                raise _Corrupt("record runs past the end of its chunk")
            pos = rec_end
            continue
        if rec_end > end or length < 22:
            raise _Corrupt("bad message record in chunk")
        if cid != last_cid:
            entry = messages.get(cid)
            if entry is None:
                entry = messages[cid] = ([], [])
            lts_append, datas_append = entry[0].append, entry[1].append
            last_cid = cid
        lts_append(log_time)
        datas_append(data[pos + 31 : rec_end])
        pos = rec_end
    if pos != end:
        nxt, _ = _records(data, pos, end, out, in_chunk=True)
        if nxt != end:
            raise _Corrupt("trailing bytes in chunk")


def read_mcap(path: Path | str) -> McapContents:
    """Read every schema, channel, message and metadata record of an MCAP file,
    tolerating a missing summary, a truncated tail and a corrupt trailing record.

    Parameters
    ----------
    path : Path or str
        The MCAP file.

    Returns
    -------
    McapContents
        Everything read up to the first damage; ``recovered`` is True and ``problem`` says what was wrong
        when the file is empty or cut in the magic, has a corrupt record or chunk, no footer, or no closing magic.

    Raises
    ------
    ValueError
        If the file does not start with the MCAP magic bytes (and is not a prefix of them).
    OSError
        If the file cannot be read.
    """
    path = Path(path)
    buf = memoryview(path.read_bytes())
    out = McapContents()
    if len(buf) < 8 or bytes(buf[:8]) != MAGIC:
        if MAGIC.startswith(bytes(buf[:8])):  # empty or cut inside the magic
            out.recovered, out.problem = True, "file ends before the MCAP header"
            return out
        raise ValueError(f"{path} is not an MCAP file")
    chunks: list = []
    problem = None
    try:
        pos, footer = _records(buf, 8, len(buf), out, in_chunk=False, chunks=chunks)
    except (_Corrupt, struct.error, UnicodeDecodeError) as exc:
        problem = f"corrupt record: {exc}"
    for i, fut in enumerate(chunks):  # in file order, up to the first damaged chunk
        try:
            _add_chunk(fut.result(), out)
        except (_Corrupt, struct.error, UnicodeDecodeError) as exc:
            problem = f"corrupt record: {exc}"
            for f in chunks[i + 1 :]:
                f.cancel()
            break
    if problem is not None:
        out.recovered, out.problem = True, problem
        return out
    if not footer:
        out.recovered = True
        out.problem = ("truncated record at byte %d" % pos) if pos < len(buf) else "no footer"
    elif bytes(buf[pos : pos + 8]) != MAGIC:
        out.recovered, out.problem = True, "no closing magic"
    return out


def _mcap_path(path: Path | str) -> Path:
    path = Path(path)
    return path / MCAP_NAME if path.is_dir() else path


def _json_rows(datas: list[bytes]) -> list[dict]:
    try:
        rows = json.loads(b"[" + b",".join(datas) + b"]")
        if all(type(r) is dict for r in rows):
            return rows
    except ValueError:
        pass
    rows, bad = [], 0
    for d in datas:
        try:
            r = json.loads(d)
        except ValueError:
            bad += 1
            continue
        if type(r) is dict:
            rows.append(r)
        else:
            bad += 1
    if bad:
        warnings.warn(f"skipped {bad} undecodable JSON messages", stacklevel=3)
    return rows


def _channel_ids(mc: McapContents, topic: str, encodings=("json",)) -> list[int]:
    return sorted(
        cid
        for cid, (tp, enc, _s) in mc.channels.items()
        if tp == topic and enc in encodings and (cid in mc.messages or cid in mc.blocks)
    )


def _cdr_pieces(mc: McapContents, cid: int) -> list[dict[str, np.ndarray]]:
    """Columns of a ``cdr`` state channel (:mod:`benchctl.recording.cdr`), one dict per chunk read whole
    and one for messages read one by one; ``[]`` if the schema is not a flat fixed-size ros2msg."""
    _topic, _enc, sid = mc.channels[cid]
    schema = mc.schemas.get(sid)
    if schema is None or schema[1] != SCHEMA_ENCODING:
        return []
    fields = parse_ros2msg(schema[2].decode("utf-8", "replace"))
    if not fields or [f for f, _ in fields[:2]] != ["trial", "t"]:
        return []
    names = [f for f, _ in fields[2:]]
    try:
        sig = json.loads(mc.channel_metadata.get(cid, {}).get("signals", "null"))
        if isinstance(sig, list) and len(sig) == len(names) and all(isinstance(x, str) for x in sig):
            names = sig
    except ValueError:
        pass
    body = payload_dtype(fields)
    size = body.itemsize
    rec = np.dtype(
        {
            "names": list(body.names),
            "formats": [body.fields[n][0] for n in body.names],
            "offsets": [body.fields[n][1] + RECORD_HEADER_BYTES for n in body.names],
            "itemsize": RECORD_HEADER_BYTES + size,
        }
    )
    out = []
    offs = [body.fields[f][1] for f, _ in fields]
    floats = all(ty == "<f8" for _, ty in fields[1:]) and offs[1:] == [offs[1] + 8 * k for k in range(len(fields) - 1)]
    blocks = [b for b in mc.blocks.get(cid, []) if b.shape[1] == rec.itemsize]
    if floats:  # t and the signals are consecutive float64: one strided 2-D view per chunk, no copy yet
        for b in blocks:
            n = b.shape[0]
            v = np.ndarray(
                (n, len(fields) - 1),
                dtype="<f8",
                buffer=b,
                offset=RECORD_HEADER_BYTES + offs[1],
                strides=(rec.itemsize, 8),
            )
            cols = {
                "trial": np.ndarray(
                    (n,), dtype=fields[0][1], buffer=b, offset=RECORD_HEADER_BYTES + offs[0], strides=(rec.itemsize,)
                ),
                "t": v[:, 0],
            }
            for j, name in enumerate(names):
                cols[name] = v[:, j + 1]
            # the whole block as one view too: samples_frame copies it into the frame's columns in one pass
            cols[_BLOCK] = v
            cols[_BLOCK_NAMES] = ("t", *names)
            out.append(cols)
        blocks = []
    arrays = [b.reshape(-1).view(rec) for b in blocks]
    if cid in mc.messages:
        datas = [d for d in mc.messages[cid][1] if len(d) == size]
        if len(datas) != len(mc.messages[cid][1]):
            warnings.warn(
                f"skipped {len(mc.messages[cid][1]) - len(datas)} state messages of the wrong size", stacklevel=3
            )
        if datas:
            arrays.append(np.frombuffer(b"".join(datas), dtype=body))
    for a in arrays:
        cols = {"trial": a["trial"].astype(np.int64), "t": a["t"].astype(np.float64)}
        for name, (f, _ty) in zip(names, fields[2:]):
            cols[name] = a[f].astype(np.float64)
        out.append(cols)
    return out


TRANSPOSE_TILE_ROWS = 1024
"""Rows of a chunk's record block copied per step by :func:`_transpose_into`: a tile of 1024 records
(134 kB of the recorder's 131-byte state records) stays in the cache while its columns are written."""


_BLOCK, _BLOCK_NAMES = "\0block", "\0block_names"  # keys of a CDR piece's whole-block view (not signals)


def _transpose_into(out: np.ndarray, v: np.ndarray) -> None:
    """Copy the columns of a strided ``(n, m)`` view of fixed-size records into ``out`` of shape ``(m, n)``.

    Gathering one column at a time reads the whole record block once per column (a strided pass over
    every cache line for each signal); copying tiles of :data:`TRANSPOSE_TILE_ROWS` records reads it
    once. On 200 blocks of 15 000 records of 22 float64 signals the tiled copy took a quarter of the
    time of the per-column gather and concatenation (0.46 against 1.96 s on a loaded 2-core machine).

    Parameters
    ----------
    out : numpy.ndarray
        Destination, shape ``(m, n)``, written in place.
    v : numpy.ndarray
        2-D view, one row per record, one column per float64 field.
    """
    n = v.shape[0]
    for s in range(0, n, TRANSPOSE_TILE_ROWS):
        out[:, s : s + TRANSPOSE_TILE_ROWS] = v[s : s + TRANSPOSE_TILE_ROWS].T


_FAST_BATCH = 10_000  # messages per vectorised parse batch (bounds memory; measured best)


def _fast_columns(datas: list[bytes], keys: list[str]) -> tuple[dict[str, np.ndarray], list[bytes]] | None:
    """Parse flat JSON objects whose keys are exactly ``keys`` in this order (what the
    Recorder writes) without json.loads: keep the value bytes, let pandas' C CSV parser
    read them. Rows with a different number of keys (a non-finite value left out) are
    returned for the slow path. ``None`` if the layout assumption does not hold."""
    nk = len(keys)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    irregular: list[bytes] = []
    for b0 in range(0, len(datas), _FAST_BATCH):
        batch = datas[b0 : b0 + _FAST_BATCH]
        lengths = np.fromiter(map(len, batch), dtype=np.int64, count=len(batch))
        if lengths.min() < 2:
            return None
        arr = np.frombuffer(b"".join(batch), dtype=np.uint8)
        # Delimiters ':' (value starts after it) and ',' / '}' (value ends here). With
        # keys free of these bytes they strictly alternate, colon first.
        pos = np.flatnonzero((arr == 58) | (arr == 44) | (arr == 125))
        if pos.size % 2:
            return None
        c, e = pos[0::2], pos[1::2]
        if not ((arr[c] == 58).all() and (arr[e] != 58).all()):
            return None
        starts = np.zeros(len(batch), dtype=np.int64)
        np.cumsum(lengths[:-1], out=starts[1:])
        row = np.searchsorted(starts, c, side="right") - 1
        per_row = np.bincount(row, minlength=len(batch))
        regular = per_row == nk
        if not regular.all():
            ok = regular[row]
            c, e = c[ok], e[ok]
            irregular.extend(d for d, good in zip(batch, regular.tolist()) if not good)
        if not regular.any():
            continue
        # bytes c+1 .. e (inclusive: the terminator) of every value, gathered
        span = e - c
        offs = np.cumsum(span) - span
        idx = np.arange(int(span.sum()), dtype=np.int64) + np.repeat(c + 1 - offs, span)
        text = arr[idx]
        text[text == 125] = 10  # '}' -> newline
        try:
            df = pd.read_csv(
                io.BytesIO(text.tobytes()), header=None, names=keys, dtype=np.float64, na_filter=False, engine="c"
            )
        except (ValueError, pd.errors.ParserError):
            return None
        if len(df) != int(regular.sum()):
            return None
        for k in keys:
            parts[k].append(df[k].to_numpy())
    cols = {k: (np.concatenate(v) if v else np.empty(0)) for k, v in parts.items()}
    return cols, irregular


def _rows_to_columns(rows: list[dict], first: list[str] | None = None) -> dict[str, np.ndarray]:
    keys: dict[str, None] = dict.fromkeys(first or [])
    if rows:
        keys.update(dict.fromkeys(rows[0]))
        union = set().union(*rows)  # a message may omit a (non-finite) value
        keys.update(dict.fromkeys(sorted(union - keys.keys())))
    cols = {}
    for k in keys:
        vals = [r.get(k) for r in rows]
        try:
            cols[k] = np.array(vals, dtype=np.float64)  # None -> NaN
        except (TypeError, ValueError):
            cols[k] = np.array(
                [v if isinstance(v, (int, float)) and not isinstance(v, bool) else np.nan for v in vals],
                dtype=np.float64,
            )
    return cols


def _channel_columns(mc: McapContents, cid: int) -> tuple[dict[str, np.ndarray], int]:
    datas = mc.messages[cid][1]
    keys = None
    sig = mc.channel_metadata.get(cid, {}).get("signals")
    if sig:
        try:
            names = json.loads(sig)
            if isinstance(names, list) and all(isinstance(x, str) for x in names):
                keys = ["trial", "t"] + names
        except ValueError:
            keys = None
    fast = _fast_columns(datas, keys) if keys and datas else None
    if fast is None:
        rows = _json_rows(datas)
        return _rows_to_columns(rows, ["trial", "t"]), len(rows)
    cols, irregular = fast
    if irregular:
        rows = _json_rows(irregular)
        extra = _rows_to_columns(rows, keys)
        n0 = len(cols["trial"])
        for k in extra:
            if k not in cols:
                cols[k] = np.full(n0, np.nan)
            cols[k] = np.concatenate([cols[k], extra[k]])
    return cols, len(cols["trial"])


def samples_frame(mc: McapContents) -> pd.DataFrame:
    """The ``/bench/state`` samples of ``mc`` as one frame (CDR and JSON channels alike).

    Parameters
    ----------
    mc : McapContents
        Contents read by :func:`read_mcap`.

    Returns
    -------
    pandas.DataFrame
        Columns ``trial`` (int64; -1 where a sample had none), ``t`` (time in s) and one float column per
        signal (NaN where a message did not carry it), sorted by trial then ``t``. Empty ``trial``/``t``
        columns when there are no samples.
    """
    pieces: list[dict[str, np.ndarray]] = []
    for cid in _channel_ids(mc, STATE_TOPIC, ("json", MESSAGE_ENCODING)):
        if mc.channels[cid][1] == MESSAGE_ENCODING:
            pieces.extend(_cdr_pieces(mc, cid))
        else:
            cols, n = _channel_columns(mc, cid)
            if n:
                pieces.append(cols)
    pieces = [p for p in pieces if len(p["t"])]
    if not pieces:
        return pd.DataFrame({"trial": pd.Series(dtype=np.int64), "t": pd.Series(dtype=np.float64)})
    # chunks hold whole trials or runs of one: in order of their first sample, they are usually in order already
    pieces.sort(key=lambda p: (float(p["trial"][0]) if np.isfinite(p["trial"][0]) else -1.0, float(p["t"][0])))
    names = pieces[0].get(_BLOCK_NAMES)
    if names is not None and all(p.get(_BLOCK_NAMES) == names for p in pieces):
        # one CDR layout throughout (what the recorder writes): every block straight into the columns
        total = sum(len(p["t"]) for p in pieces)
        big = np.empty((len(names), total))
        a = 0
        for p in pieces:
            n = len(p["t"])
            _transpose_into(big[:, a : a + n], p[_BLOCK])
            a += n
        data = {"trial": np.concatenate([p["trial"] for p in pieces]), **dict(zip(names, big))}
    else:
        columns: dict[str, list[np.ndarray]] = {"trial": [], "t": []}
        total = 0
        for cols in pieces:
            n = len(cols["t"])
            keys = [k for k in cols if k not in (_BLOCK, _BLOCK_NAMES)]
            for k in keys:
                if k not in columns:
                    columns[k] = [np.full(total, np.nan)] if total else []
            for k, parts in columns.items():
                parts.append(cols[k] if k in keys else np.full(n, np.nan))
            total += n
        data = {k: np.concatenate(v) for k, v in columns.items()}
    trial = data["trial"]
    data["trial"] = np.where(np.isfinite(trial), trial, -1).astype(np.int64)
    df = pd.DataFrame(data, copy=False)
    trial = data["trial"]
    t = data["t"]
    dtr = np.diff(trial)
    ordered = bool(np.all(dtr >= 0) and np.all((dtr > 0) | (np.diff(t) >= 0)))
    if not ordered:
        df = df.sort_values(["trial", "t"], kind="stable").reset_index(drop=True)
    return df


def events_frame(mc: McapContents) -> pd.DataFrame:
    """The ``/bench/events`` messages of ``mc`` as a frame, in recording (log time) order.

    Parameters
    ----------
    mc : McapContents
        Contents read by :func:`read_mcap`. Messages that are not JSON objects are skipped.

    Returns
    -------
    pandas.DataFrame
        Columns ``trial`` (nullable Int64), ``t`` (float, in s; NaN when absent), ``kind`` and ``detail``
        (a dict, empty when absent).
    """
    trials, ts, kinds, details, lts = [], [], [], [], []
    for cid in _channel_ids(mc, EVENT_TOPIC):
        log_times, datas = mc.messages[cid]
        for lt, d in zip(log_times, datas):
            try:
                r = json.loads(d)
            except ValueError:
                continue
            if type(r) is not dict:
                continue
            trials.append(r.get("trial"))
            t = r.get("t")
            ts.append(math.nan if t is None else float(t))
            kinds.append(r.get("kind"))
            details.append(r.get("detail") or {})
            lts.append(lt)
    df = pd.DataFrame(
        {
            "trial": pd.array(trials, dtype="Int64"),
            "t": np.array(ts, dtype=np.float64),
            "kind": pd.Series(kinds, dtype=object),
            "detail": pd.Series(details, dtype=object),
        }
    )
    if len(df):
        order = np.argsort(np.array(lts, dtype=np.int64), kind="stable")
        df = df.iloc[order].reset_index(drop=True)
    return df


def read_samples(path: Path | str) -> pd.DataFrame:
    """``/bench/state`` of a run folder or MCAP file: columns ``trial, t, <signals>``,
    sorted by trial then t (signals a message did not carry are NaN).

    Parameters
    ----------
    path : Path or str
        A run folder (its ``run.mcap`` is read) or an MCAP file.

    Returns
    -------
    pandas.DataFrame
        See :func:`samples_frame`.
    """
    return samples_frame(read_mcap(_mcap_path(path)))


def read_events(path: Path | str) -> pd.DataFrame:
    """``/bench/events`` of a run folder or MCAP file: columns ``trial`` (nullable
    Int64), ``t``, ``kind``, ``detail`` (dict), in recording order.

    Parameters
    ----------
    path : Path or str
        A run folder (its ``run.mcap`` is read) or an MCAP file.

    Returns
    -------
    pandas.DataFrame
        See :func:`events_frame`.
    """
    return events_frame(read_mcap(_mcap_path(path)))


# --------------------------------------------------------------------------- runs
