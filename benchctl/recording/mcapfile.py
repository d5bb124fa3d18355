"""A minimal MCAP writer whose chunks are assembled from whole arrays of message records.

The ``mcap`` package's writer takes one message per Python call (≈ 3 µs each, most of a
recording's cost at 1 kHz × hundreds of trials); here a chunk is built from
structured arrays of fixed-size records (:class:`ChunkBuilder`), compressed once
(:class:`EncodedChunk`, also built in worker processes) and written with its message
indexes by :class:`McapFile`, which writes the rest of the file (header, schemas,
channels, metadata, summary with statistics and chunk indexes, footer) with the
``mcap`` package's record classes. The result is a standard indexed MCAP file.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

__all__ = ["EncodedChunk", "ChunkBuilder", "McapFile", "ZSTD_LEVEL", "MAGIC"]

MAGIC = b"\x89MCAP0\r\n"
ZSTD_LEVEL = -3
"""zstd level of the chunks (a negative level is one of zstd's fast modes; any zstd reader decompresses it).
Measured on the records of 300 000 samples of the 5 m positioning job, CPU time on this machine: level 3
52.2 bytes per sample at 1.20 µs per sample, level 1 54.5 bytes at 0.49 µs, level -3 56.2 bytes at 0.28 µs,
level -5 65.5 bytes at 0.22 µs. The five noisy analogue channels are most of the bytes at any level (7 bytes
each, compressed column by column), so the fastest level that keeps the size is taken: the workers compress
while they simulate, and this is their share of the cost of recording."""
_MSG_HDR = struct.Struct("<BQHIQQ")


@dataclass
class EncodedChunk:
    """A compressed chunk of message records, ready to be written: what a worker process hands back."""

    data: bytes
    uncompressed_size: int
    uncompressed_crc: int
    start_ns: int
    end_ns: int
    #: channel id -> (m, 2) uint64 array of (log_time, offset in the uncompressed records), sorted by log time
    index: dict[int, np.ndarray] = field(default_factory=dict)
    compression: str = "zstd"

    @property
    def message_count(self) -> int:
        return sum(len(v) for v in self.index.values())


class ChunkBuilder:
    """Collects message records (whole arrays of fixed-size ones, or single variable-size ones)
    for one chunk; :meth:`finish` compresses them into an :class:`EncodedChunk`."""

    def __init__(self, level: int = ZSTD_LEVEL):
        self.level = level
        self._parts: list = []
        self._index: dict[int, list[np.ndarray]] = {}
        self.size = 0
        self.count = 0

    def __len__(self) -> int:
        return self.count

    def add_records(self, channel_id: int, records: np.ndarray, log_time: np.ndarray) -> None:
        """Append fixed-size records (a structured array, one message record per element).

        Parameters
        ----------
        channel_id : int
            The channel the records belong to (indexed under it).
        records : numpy.ndarray
            Structured array of whole MCAP message records, header included
            (:attr:`benchctl.recording.cdr.StateLayout.record_dtype`).
        log_time : numpy.ndarray
            Log time of each record, in ns since the Unix epoch (the value in the records), shape
            ``(len(records),)``.
        """
        n = len(records)
        if n == 0:
            return
        item = records.dtype.itemsize
        offs = self.size + np.arange(n, dtype=np.uint64) * np.uint64(item)
        self._index.setdefault(channel_id, []).append(np.stack([np.asarray(log_time, dtype=np.uint64), offs], axis=1))
        self._parts.append(records)
        self.size += n * item
        self.count += n

    def add_message(self, channel_id: int, sequence: int, log_time: int, data: bytes) -> None:
        """Append one message record with payload ``data``.

        Parameters
        ----------
        channel_id : int
            The message's channel.
        sequence : int
            Its sequence number (kept to 32 bits).
        log_time : int
            Its log time, in ns since the Unix epoch; also written as the publish time.
        data : bytes
            The message payload.
        """
        rec = (
            _MSG_HDR.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence & 0xFFFFFFFF, log_time, log_time) + data
        )
        self._index.setdefault(channel_id, []).append(np.array([[log_time, self.size]], dtype=np.uint64))
        self._parts.append(rec)
        self.size += len(rec)
        self.count += 1

    def finish(self) -> EncodedChunk | None:
        """The compressed chunk of everything added (``None`` if nothing was), and start over.

        Returns
        -------
        EncodedChunk or None
            The records zstd-compressed at :attr:`level`, with the per-channel message index sorted by
            log time and the chunk's first and last log times (in ns).
        """
        if not self.count:
            return None
        raw = b"".join(p.view(np.uint8) if isinstance(p, np.ndarray) else p for p in self._parts)
        index = {}
        lo, hi = None, None
        for cid, parts in self._index.items():
            ix = np.concatenate(parts) if len(parts) > 1 else parts[0]
            if len(ix) > 1 and np.any(ix[1:, 0] < ix[:-1, 0]):
                ix = ix[np.argsort(ix[:, 0], kind="stable")]
            index[cid] = ix
            a, b = int(ix[0, 0]), int(ix[-1, 0])
            lo = a if lo is None else min(lo, a)
            hi = b if hi is None else max(hi, b)
        data = zstandard.ZstdCompressor(level=self.level).compress(raw)
        chunk = EncodedChunk(data, len(raw), zlib.crc32(raw), lo, hi, index)
        self._parts, self._index, self.size, self.count = [], {}, 0, 0
        return chunk


class McapFile:
    """Writes an MCAP file to ``stream``: :meth:`schema`, :meth:`channel`, :meth:`metadata` and
    :meth:`chunk` records as they come (each handed to the OS at once), the summary on :meth:`finish`."""

    def __init__(self, stream: BinaryIO, *, profile: str = "", library: str = ""):
        self._f = stream
        self._b = RecordBuilder()
        self._pos = 0
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._start: int | None = None
        self._end = 0
        self._write(MAGIC)
        Header(profile=profile, library=library).write(self._b)
        self._emit()

    def _write(self, data) -> None:
        self._f.write(data)
        self._pos += len(data)

    def _emit(self) -> None:
        self._write(self._b.end())

    def schema(self, name: str, encoding: str, data: bytes) -> int:
        """Write a schema record.

        Parameters
        ----------
        name : str
            Schema name (e.g. ``benchctl/msg/BenchState``).
        encoding : str
            Schema encoding (``ros2msg``, ``jsonschema``).
        data : bytes
            The schema text.

        Returns
        -------
        int
            The schema id, 1 for the first schema, then counting up.
        """
        s = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(s)
        s.write(self._b)
        self._emit()
        return s.id

    def channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str] | None = None) -> int:
        """Write a channel record.

        Parameters
        ----------
        topic : str
            The topic (e.g. ``/bench/state``).
        message_encoding : str
            Message encoding (``cdr``, ``json``).
        schema_id : int
            Id returned by :meth:`schema`.
        metadata : dict of str to str, optional
            Channel metadata; default None: none.

        Returns
        -------
        int
            The channel id, 1 for the first channel, then counting up.
        """
        c = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata or {}),
        )
        self._channels.append(c)
        self._counts.setdefault(c.id, 0)
        c.write(self._b)
        self._emit()
        return c.id

    def metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a metadata record (indexed in the summary).

        Parameters
        ----------
        name : str
            Name of the record.
        data : dict of str to str
            Its key-value pairs.
        """
        start = self._pos
        Metadata(name=name, metadata=data).write(self._b)
        self._emit()
        self._metadata_indexes.append(MetadataIndex(offset=start, length=self._pos - start, name=name))

    def chunk(self, c: EncodedChunk) -> None:
        """Write a chunk record and its message index records.

        Parameters
        ----------
        c : EncodedChunk
            The chunk; its messages count towards the statistics of their channels.
        """
        start = self._pos
        comp = c.compression.encode()
        head = struct.pack(
            "<BQQQQI",
            Opcode.CHUNK,
            8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(c.data),
            c.start_ns,
            c.end_ns,
            c.uncompressed_size,
            c.uncompressed_crc,
        )
        self._write(head + struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(c.data)))
        self._write(c.data)
        chunk_len = self._pos - start
        offsets = {}
        parts = []
        pos = self._pos
        for cid in sorted(c.index):
            ix = np.ascontiguousarray(c.index[cid], dtype="<u8")
            body = ix.tobytes()
            rec = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid, len(body)) + body
            offsets[cid] = pos
            pos += len(rec)
            parts.append(rec)
            self._counts[cid] = self._counts.get(cid, 0) + len(ix)
        self._write(b"".join(parts))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=c.start_ns,
                message_end_time=c.end_ns,
                chunk_start_offset=start,
                chunk_length=chunk_len,
                message_index_offsets=offsets,
                message_index_length=self._pos - start - chunk_len,
                compression=c.compression,
                compressed_size=len(c.data),
                uncompressed_size=c.uncompressed_size,
            )
        )
        self._start = c.start_ns if self._start is None else min(self._start, c.start_ns)
        self._end = max(self._end, c.end_ns)

    def finish(self) -> None:
        """Data end, summary (schemas, channels, statistics, chunk and metadata indexes, offsets), footer, magic."""
        DataEnd(data_section_crc=0).write(self._b)
        self._emit()
        summary_start = self._pos
        groups = []
        sb = RecordBuilder()
        for opcode, records in (
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [self._statistics()]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ):
            if not records:
                continue
            g0 = sb.count
            for r in records:
                r.write(sb)
            groups.append(
                SummaryOffset(group_opcode=opcode, group_start=summary_start + g0, group_length=sb.count - g0)
            )
        offsets_start = summary_start + sb.count
        for g in groups:
            g.write(sb)
        summary = sb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offsets_start), crc)
        self._write(summary)
        Footer(summary_start=summary_start, summary_offset_start=offsets_start, summary_crc=crc).write(self._b)
        self._emit()
        self._write(MAGIC)

    def _statistics(self) -> Statistics:
        return Statistics(
            message_count=sum(self._counts.values()),
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start or 0,
            message_end_time=self._end,
            channel_message_counts=dict(self._counts),
        )
