"""Per-sample bench messages as ROS 2 messages in CDR, encoded and decoded a whole array at a time.

A ``/bench/state`` message is one sample::

    int32 trial
    float64 t
    float64 phi
    float64 phi_ref
    ...

serialised as little-endian CDR (``ros2msg`` schema, ``cdr`` message encoding): a
4-byte encapsulation header, then the fields in schema order, each aligned to its
own size counted from the end of that header. Every field has a fixed size, so a
message is a fixed-size record and a run of samples is one numpy structured array:
:class:`StateLayout` gives its dtype (the MCAP message-record header in front of the
CDR body), :meth:`StateLayout.records` fills it from the sample arrays without a
Python object per sample, and the reader views a chunk's bytes through the same
dtype. Foxglove decodes ``ros2msg``/``cdr`` without a plug-in, and the schema is
the plain-text message definition, readable in ``mcap info`` and in Foxglove.

Why CDR rather than protobuf or flatbuffers: both of those frame each field (a tag
byte, a varint, a vtable), so their messages are not fixed-size and a sample array
cannot be written or read as one structured-array copy; CDR of fixed-size fields is
exactly a C struct. The values are IEEE float64 as the simulator and the PLC
(``LREAL``) produce them: stored losslessly, NaN and ±inf included.

ROS 2 field names are ``[a-z][a-z0-9_]*``; a recorded signal whose name is not (an
imported CSV's ``Pressure A [bar]``) gets a sanitised field name
(:func:`field_names`), and the channel's ``signals`` metadata keeps the names as
recorded, which is what the reader returns.
"""

from __future__ import annotations

import json
import re

import numpy as np

__all__ = [
    "StateLayout",
    "field_names",
    "parse_ros2msg",
    "SCHEMA_ENCODING",
    "MESSAGE_ENCODING",
    "STATE_SCHEMA_NAME",
    "CDR_LE_HEADER",
    "RECORD_HEADER_BYTES",
]

SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
STATE_SCHEMA_NAME = "benchctl/msg/BenchState"
CDR_LE_HEADER = 0x0100
"""The encapsulation header ``00 01 00 00`` (plain CDR, little endian) read as a little-endian uint32."""
RECORD_HEADER_BYTES = 31
"""MCAP message record in front of the payload: opcode, record length, channel id, sequence, log and publish time."""
_OP_MESSAGE = 0x05

_CDR_TYPES = {
    "float64": "<f8",
    "float32": "<f4",
    "int32": "<i4",
    "uint32": "<u4",
    "int64": "<i8",
    "uint64": "<u8",
    "int16": "<i2",
    "uint16": "<u2",
    "int8": "i1",
    "uint8": "u1",
}


def field_names(names: tuple[str, ...]) -> tuple[str, ...]:
    """ROS 2 field names for the signals ``names``: a valid name is kept, any other is lowercased, every
    run of other characters becomes ``_``, a leading digit gets ``s_`` before it, clashes get ``_2``, ``_3``...

    Parameters
    ----------
    names : tuple of str
        The signal names as recorded.

    Returns
    -------
    tuple of str
        One field name per signal, in order, distinct and distinct from ``trial`` and ``t``; a name
        left empty becomes ``signal``.

    Examples
    --------
    >>> field_names(("phi", "Pressure A [bar]", "2nd", "t", "phi"))
    ('phi', 'pressure_a_bar', 's_2nd', 't_2', 'phi_2')
    """
    taken = {"trial", "t"}
    out = []
    for name in names:
        f = re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_") or "signal"
        if not f[0].isalpha():
            f = "s_" + f
        base, k = f, 2
        while f in taken:
            f = f"{base}_{k}"
            k += 1
        taken.add(f)
        out.append(f)
    return tuple(out)


def _cdr_offsets(types: list[str]) -> tuple[list[int], int]:
    """Byte offsets of fixed-size CDR fields after the 4-byte header (each aligned to its size), and the body size."""
    offs, pos = [], 0
    for ty in types:
        size = np.dtype(ty).itemsize
        pos = -(-pos // size) * size
        offs.append(pos)
        pos += size
    return offs, pos


def _payload_fields(field_types: list[tuple[str, str]], base: int) -> tuple[dict, int]:
    offs, size = _cdr_offsets([ty for _, ty in field_types])
    fields = {"names": ["enc"], "formats": ["<u4"], "offsets": [base]}
    for (name, ty), off in zip(field_types, offs):
        fields["names"].append(name)
        fields["formats"].append(ty)
        fields["offsets"].append(base + 4 + off)
    return fields, 4 + size


class StateLayout:
    """The ``/bench/state`` message of one signal set: schema text, field names and record dtypes.

    ``names`` are the signals as recorded (``t`` excluded, ``trial`` not a signal); all are float64.
    """

    def __init__(self, names: tuple[str, ...]):
        self.names = tuple(names)
        self.fields = field_names(self.names)
        types = [("trial", "<i4"), ("t", "<f8")] + [(f, "<f8") for f in self.fields]
        body, self.payload_size = _payload_fields(types, 0)
        self.payload_dtype = np.dtype({**body, "itemsize": self.payload_size})
        rec, _ = _payload_fields(types, RECORD_HEADER_BYTES)
        rec = {
            "names": ["op", "length", "channel", "seq", "log_time", "publish_time"] + rec["names"],
            "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8"] + rec["formats"],
            "offsets": [0, 1, 9, 11, 15, 23] + rec["offsets"],
            "itemsize": RECORD_HEADER_BYTES + self.payload_size,
        }
        #: one MCAP message record (header + CDR payload) per element
        self.record_dtype = np.dtype(rec)

    @property
    def schema(self) -> bytes:
        """The ``ros2msg`` definition, one commented field per line (unit and meaning of standard signals)."""
        from benchctl.signals import SIGNALS

        lines = [
            "# one bench sample (benchctl); field values in SI units",
            "int32 trial  # trial index",
            "float64 t  # [s] time since the start of the trial",
        ]
        for name, f in zip(self.names, self.fields):
            unit, meaning = SIGNALS.get(name, ("", "recorded signal"))
            note = f"[{unit}] {meaning}" if unit else meaning
            if f != name:
                note += f" (recorded as {json.dumps(name)})"
            lines.append(f"float64 {f}  # {note}")
        return ("\n".join(lines) + "\n").encode()

    def records(
        self, channel_id: int, trial: int, t: np.ndarray, cols: list[np.ndarray], log_time: np.ndarray, seq0: int = 0
    ) -> np.ndarray:
        """Message records of one trial's samples (``cols`` in the order of :attr:`names`) as a structured array.

        Parameters
        ----------
        channel_id : int
            The channel id written in every record.
        trial : int
            Index of the trial, the ``trial`` field.
        t : numpy.ndarray
            Time since the start of the trial, in s, shape ``(n,)``.
        cols : list of numpy.ndarray
            The signals, each shape ``(n,)``, SI units.
        log_time : numpy.ndarray
            Log time of each sample, in ns since the Unix epoch, shape ``(n,)``; also the publish time.
        seq0 : int, optional
            Sequence number of the first record (the following count up, kept to 32 bits); default 0.

        Returns
        -------
        numpy.ndarray
            Array of ``n`` records of :attr:`record_dtype`, each a complete MCAP message record.
        """
        n = len(t)
        r = np.empty(n, self.record_dtype)
        r["op"] = _OP_MESSAGE
        r["length"] = self.record_dtype.itemsize - 9
        r["channel"] = channel_id
        r["seq"] = (seq0 + np.arange(n, dtype=np.int64)) & 0xFFFFFFFF
        r["log_time"] = log_time
        r["publish_time"] = log_time
        r["enc"] = CDR_LE_HEADER
        r["trial"] = trial
        r["t"] = t
        for f, c in zip(self.fields, cols):
            r[f] = c
        # the alignment gap between `trial` and `t` is part of the message: zero, not left-over memory
        r.view(np.uint8).reshape(n, -1)[:, RECORD_HEADER_BYTES + 8 : RECORD_HEADER_BYTES + 12] = 0
        return r


def parse_ros2msg(text: str) -> list[tuple[str, str]] | None:
    """``[(field, numpy type)]`` of a flat ros2msg definition of fixed-size numeric fields, else ``None``.

    Parameters
    ----------
    text : str
        The ros2msg definition; comments and blank lines are skipped, and a ``===`` line ends it.

    Returns
    -------
    list of tuple of (str, str) or None
        ``(field name, numpy type string)`` per field, in order; None if the definition is empty or has
        a line that is not ``<numeric type> <name>`` (arrays, strings, nested types, constants).
    """
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith("==="):
            break
        parts = line.split()
        if len(parts) != 2 or parts[0] not in _CDR_TYPES or "=" in line:
            return None
        out.append((parts[1], _CDR_TYPES[parts[0]]))
    return out or None


def payload_dtype(fields: list[tuple[str, str]]) -> np.dtype:
    """The dtype of a CDR (little-endian) payload of the fixed-size ``fields``.

    Parameters
    ----------
    fields : list of tuple of (str, str)
        ``(field name, numpy type string)`` in schema order, as :func:`parse_ros2msg` returns.

    Returns
    -------
    numpy.dtype
        Structured dtype of the whole payload: ``enc`` (the 4-byte encapsulation header) at offset 0,
        then each field at its CDR-aligned offset; the item size is the payload size.
    """
    body, size = _payload_fields(fields, 0)
    return np.dtype({**body, "itemsize": size})
