"""Live view: what the recorder writes, served over the Foxglove WebSocket protocol on 127.0.0.1.

``benchctl run PROTOCOL --live [PORT]`` starts a :class:`LiveServer` (foxglove-sdk's
server, ``pip install -e ".[live]"``) and hands it to the
:class:`~benchctl.recording.Recorder`: every channel the recorder registers is
advertised with the same schema (``/bench/state`` as ``ros2msg``/``cdr``,
``/bench/events`` as JSON) and every message it writes is published with the
same payload and log time. Foxglove connects to ``ws://127.0.0.1:PORT``
(*Open connection* → *Foxglove WebSocket*).

Nothing is published on a channel no client subscribes to (``Channel.has_sinks``),
so a live view nobody watches costs a check per write; without ``--live`` there is
no server at all.
"""

from __future__ import annotations

import numpy as np
import zstandard

from benchctl.recording.cdr import RECORD_HEADER_BYTES

__all__ = ["LiveServer", "DEFAULT_PORT"]

DEFAULT_PORT = 8765
"""The Foxglove WebSocket protocol's usual port (Foxglove's connection dialog proposes it)."""


class LiveServer:
    """A Foxglove WebSocket server on ``host:port`` (``port=0``: any free port, see :attr:`port`)."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1", name: str = "benchctl"):
        try:
            import foxglove
        except ImportError as e:  # pragma: no cover - optional dependency
            raise RuntimeError('--live needs foxglove-sdk (pip install -e ".[live]")') from e
        self._fg = foxglove
        self._ctx = foxglove.Context()
        self._server = foxglove.start_server(host=host, port=port, context=self._ctx, name=name)
        self.host = host
        self._channels: dict[int, object] = {}

    @property
    def port(self) -> int:
        return self._server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def add_channel(
        self, cid: int, topic: str, message_encoding: str, schema_name: str, schema_encoding: str, schema_data: bytes
    ) -> None:
        """Advertise the recorder's channel ``cid``.

        Parameters
        ----------
        cid : int
            The recorder's channel id; later messages name it.
        topic : str
            The topic (``/bench/state``, ``/bench/events``).
        message_encoding : str
            ``cdr`` or ``json``.
        schema_name : str
            The schema's name.
        schema_encoding : str
            ``ros2msg`` or ``jsonschema``.
        schema_data : bytes
            The schema text.
        """
        schema = self._fg.Schema(name=schema_name, encoding=schema_encoding, data=schema_data)
        self._channels[cid] = self._fg.Channel(
            topic, message_encoding=message_encoding, schema=schema, context=self._ctx
        )

    def log(self, cid: int, data: bytes, log_time: int) -> None:
        """Publish one message of channel ``cid``.

        Parameters
        ----------
        cid : int
            The recorder's channel id; a channel not advertised, or without subscribers, is skipped.
        data : bytes
            The message payload.
        log_time : int
            Log time, in ns since the Unix epoch.
        """
        ch = self._channels.get(cid)
        if ch is not None and ch.has_sinks():
            ch.log(data, log_time=int(log_time))

    def log_records(self, cid: int, records: np.ndarray) -> None:
        """Publish fixed-size message records (a structured array with ``log_time``, see :mod:`.cdr`).

        Parameters
        ----------
        cid : int
            The recorder's channel id; a channel not advertised, or without subscribers, is skipped.
        records : numpy.ndarray
            Whole MCAP message records (:attr:`~benchctl.recording.cdr.StateLayout.record_dtype`); each
            is published with the payload after its record header, at its ``log_time`` (in ns).
        """
        ch = self._channels.get(cid)
        if ch is None or not ch.has_sinks() or not len(records):
            return
        rows = records.view(np.uint8).reshape(len(records), -1)[:, RECORD_HEADER_BYTES:]
        log = ch.log
        for lt, row in zip(records["log_time"].tolist(), rows):
            log(row.tobytes(), log_time=lt)

    def log_chunk(self, chunk, layouts: dict) -> None:
        """Publish the messages of an encoded chunk of one state channel (what a worker handed back).

        Parameters
        ----------
        chunk : EncodedChunk
            The chunk; decompressed only for a channel that has subscribers.
        layouts : dict of int to StateLayout
            The recorder's state channels, channel id -> layout; a chunk channel without one is skipped.
        """
        for cid, ix in chunk.index.items():
            ch = self._channels.get(cid)
            layout = layouts.get(cid)
            if ch is None or layout is None or not ch.has_sinks():
                continue
            raw = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
            records = np.frombuffer(raw, dtype=layout.record_dtype)
            self.log_records(cid, records[records["channel"] == cid])

    def close(self) -> None:
        """Stop serving."""
        self._server.stop()  # foxglove-sdk's stop is idempotent
