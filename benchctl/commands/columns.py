"""Column names of a measured record: units written in the header, and an angle read modulo a turn.

Lab loggers write the unit beside the name (``phi [deg]``, ``torque_drive (mN·m)``, ``t / ms``,
``p_a [bar(g)]``); benchctl's own convention is a suffix (``phi_deg``,
:data:`benchctl.signals.UNIT_SUFFIXES`). :func:`header_units` maps the first onto the second, so
:func:`benchctl.commands.data.si_columns` converts both the same way; a column named ``time`` is ``t``
when there is no ``t``. :func:`unwrap_angle` undoes a single-turn angle reading (an absolute encoder,
or a counter reset every revolution): a step of more than half a turn between two samples is a wrap.
"""

from __future__ import annotations

import math
import re

import numpy as np

__all__ = [
    "header_units",
    "normalise_unit",
    "unwrap_angle",
    "column_map",
    "count_column",
    "TIME_ALIASES",
    "COUNT_UNITS",
]

#: Header names read as the time column ``t`` when the file has no ``t`` (compared in lower case).
TIME_ALIASES = ("time", "timestamp", "zeit")
#: A unit written after the name: ``name [unit]``, ``name (unit)``, ``name {unit}`` or ``name / unit``.
_UNIT_RE = re.compile(
    r"^(?P<name>.*?)\s*(?:\[(?P<b>[^\]]*)\]|\((?P<p>[^)]*)\)|\{(?P<c>[^}]*)\}|\s/\s*(?P<s>\S+))\s*$", re.S
)
#: Spellings of a unit, after :func:`normalise_unit` has removed separators, mapped to benchctl's name.
_SPELLINGS = {
    "°": "deg",
    "degree": "deg",
    "degrees": "deg",
    "Deg": "deg",
    "DEG": "deg",
    "rad": "rad",
    "RAD": "rad",
    "revolutions": "rev",
    "revs": "rev",
    "turns": "rev",
    "turn": "rev",
    "Nm": "N*m",
    "mNm": "mNm",
    "Nmm": "Nmm",
    "Ncm": "Ncm",
    "kNm": "kNm",
    "PA": "Pa",
    "kpa": "kPa",
    "KPa": "kPa",
    "Bar": "bar",
    "BAR": "bar",
    "mBar": "mbar",
    "bara": "bar",
    "bar_a": "bar",
    "barabs": "bar",
    "barg": "barg",
    "bar_g": "barg",
    "barü": "barg",
    "PSI": "psi",
    "psia": "psi",
    "PSIG": "psig",
    "kPag": "kPag",
    "sec": "s",
    "secs": "s",
    "S": "s",
    "msec": "ms",
    "µs": "us",
    "μs": "us",
    "usec": "us",
    "nsec": "ns",
    "volt": "V",
    "Volt": "V",
    "v": "V",
    "mv": "mV",
}


def normalise_unit(unit: str) -> str:
    """A unit as written in a header, in benchctl's spelling (:data:`benchctl.signals.UNIT_SUFFIXES`).

    Separators between unit factors (space, ``*``, ``·``, ``⋅``, ``.``) and parentheses are dropped, then
    common spellings are mapped: ``mN·m`` and ``mN m`` are ``mNm``, ``N·m`` is ``N*m``, ``°`` is ``deg``,
    ``bar(g)`` is ``barg``. A unit it does not know is returned with only the separators dropped.

    Parameters
    ----------
    unit : str
        The unit text between the brackets (or after `` / ``).

    Returns
    -------
    str
        The unit's name as :data:`benchctl.signals.SIGNALS` and :data:`benchctl.signals.UNIT_SUFFIXES` spell it
        (``"rad"``, ``"N*m"``, ``"mNm"``, ``"Pa"``, ``"barg"``, ``"ms"``, ...), or the compacted text.

    Examples
    --------
    >>> [normalise_unit(u) for u in ("mN·m", "N m", "°", "bar(g)", "ms", "kPa")]
    ['mNm', 'N*m', 'deg', 'barg', 'ms', 'kPa']
    """
    u = re.sub(r"[\s*·⋅.()]+", "", unit.strip())
    return _SPELLINGS.get(u, u)


def header_units(
    header: list[str],
    signals: dict[str, tuple[str, str]],
    suffixes: dict[str, dict[str, tuple[float, float]]],
    time_units: dict[str, float],
) -> tuple[list[str], dict[str, str], str | None]:
    """Column names with a unit written beside them, renamed to benchctl's convention.

    ``phi [rad]`` becomes ``phi`` (the signal's SI unit), ``phi [deg]`` becomes ``phi_deg`` (a unit
    :func:`benchctl.commands.data.si_columns` converts), ``t [ms]`` or ``t_ms`` becomes ``t`` and gives
    the time unit; ``time`` (any case, :data:`TIME_ALIASES`) is ``t`` when no column is called ``t``. A
    name whose bracketed unit is not one benchctl converts for that signal is left as it is (it stays a
    signal of its own name, and :func:`~benchctl.commands.data.si_columns` notes it).

    Parameters
    ----------
    header : list of str
        The column names as read, stripped.
    signals : dict
        The known signals, name to ``(SI unit, meaning)`` (:data:`benchctl.signals.SIGNALS`).
    suffixes : dict
        Per SI unit, the other units benchctl converts (:data:`benchctl.signals.UNIT_SUFFIXES`).
    time_units : dict of str to float
        Seconds per unit of the time column (``{"s": 1.0, "ms": 1e-3, ...}``).

    Returns
    -------
    header : list of str
        The names to use, in file order.
    renamed : dict of str to str
        Each renamed column's original name to its new name.
    time_unit : str or None
        The time column's unit, when its header gives one (``t [ms]``, ``t_us``), else None.

    Examples
    --------
    >>> from benchctl.signals import SIGNALS, UNIT_SUFFIXES
    >>> h, renamed, tu = header_units(["time [ms]", "phi (deg)", "torque_drive [mN·m]", "p_a / bar"],
    ...                               SIGNALS, UNIT_SUFFIXES, {"s": 1.0, "ms": 1e-3})
    >>> h, tu
    (['t', 'phi_deg', 'torque_drive_mNm', 'p_a_bar'], 'ms')
    """
    out: list[str] = []
    renamed: dict[str, str] = {}
    time_unit: str | None = None
    has_t = any(_split(h)[0] == "t" or h == "t" for h in header)
    for h in header:
        name, unit = _split(h)
        new = h
        if not has_t and name.lower() in TIME_ALIASES:
            name = new = "t"
        if name == "t" and unit is not None:
            u = normalise_unit(unit)
            if u in time_units:
                new, time_unit = "t", u
        elif unit is None and h.startswith("t_") and h[2:] in time_units and "t" not in header:
            new, time_unit = "t", h[2:]
        elif name in signals and unit is not None:
            si = signals[name][0]
            u = normalise_unit(unit)
            if u == si or (si == "-" and u in ("", "-", "1")):
                new = name
            elif u in suffixes.get(si, {}):
                new = f"{name}_{u}"
        if new != h:
            renamed[h] = new
        out.append(new)
    return out, renamed, time_unit


def column_map(
    header: list[str],
    names: dict[str, str],
    signals: dict[str, tuple[str, str]],
    suffixes: dict[str, dict[str, tuple[float, float]]],
) -> tuple[list[str], dict[str, str]]:
    """A logger's own column names given benchctl's signal names (``import --column phi="Angle [deg]"``).

    Each header named in ``names`` (exactly, else ignoring case and surrounding blanks) is renamed to its
    signal. A unit written beside the logger's name is kept, so ``Angle [deg]`` given as ``phi`` becomes
    ``phi [deg]`` and :func:`header_units` converts it; a signal given with a unit suffix (``phi_deg``,
    ``torque_drive_mNm``) names the unit of a header that carries none.

    Parameters
    ----------
    header : list of str
        The column names as read, stripped.
    names : dict of str to str
        Signal (``t``, a :data:`benchctl.signals.SIGNALS` name, or one with a unit suffix) to the header
        column that holds it.
    signals : dict
        The known signals, name to ``(SI unit, meaning)``.
    suffixes : dict
        Per SI unit, the other units benchctl converts.

    Returns
    -------
    header : list of str
        The names to use, in file order.
    renamed : dict of str to str
        Each renamed column's original name to its new name.

    Raises
    ------
    ValueError
        When a signal is not one benchctl knows, a header is not in the file, or a column is named twice.

    Examples
    --------
    >>> from benchctl.signals import SIGNALS, UNIT_SUFFIXES
    >>> column_map(["Zeit [ms]", "Angle [deg]", "M"], {"t": "zeit [ms]", "phi": "Angle [deg]",
    ...            "torque_drive_mNm": "M"}, SIGNALS, UNIT_SUFFIXES)[0]
    ['t [ms]', 'phi [deg]', 'torque_drive_mNm']
    """
    out = list(header)
    renamed: dict[str, str] = {}
    for sig, col in names.items():
        base, _, suffix = sig.rpartition("_")
        with_unit = base in signals and (
            suffix in suffixes.get(signals[base][0], {}) or (base == "phi" and suffix.lower() in COUNT_UNITS)
        )
        if sig != "t" and sig not in signals and not with_unit:
            raise ValueError(
                f"--column {sig}={col}: {sig!r} is not a signal benchctl knows (t, "
                f"{', '.join(k for k in signals if k != 't')}, or one with a unit suffix such as phi_deg)"
            )
        hits = [i for i, h in enumerate(header) if h == col.strip()] or [
            i for i, h in enumerate(header) if h.lower() == col.strip().lower()
        ]
        if len(hits) != 1:
            what = "no column" if not hits else f"{len(hits)} columns"
            raise ValueError(
                f"--column {sig}={col}: the header has {what} {col.strip()!r} (columns: "
                f"{', '.join(repr(h) for h in header[:20])})"
            )
        i = hits[0]
        if header[i] in renamed:
            raise ValueError(f"--column: column {header[i]!r} is named twice")
        _, unit = _split(header[i])
        new = f"{sig} [{unit}]" if unit is not None and sig in signals else sig
        renamed[header[i]] = new
        out[i] = new
    return out, renamed


#: Units of an angle logged as encoder counts (compared after :func:`normalise_unit`).
COUNT_UNITS = ("counts", "count", "cnt", "cts", "inc", "incr", "increments", "ticks")


def count_column(header: list[str]) -> tuple[int, str] | None:
    """The column that gives the shaft angle in encoder counts (``phi [counts]``, ``phi_cnt``), if any.

    Parameters
    ----------
    header : list of str
        The column names after :func:`header_units`.

    Returns
    -------
    (int, str) or None
        The column's index and its unit as written, or None when no ``phi`` column is in counts.

    Examples
    --------
    >>> count_column(["t", "phi [counts]", "torque_drive"]), count_column(["t", "phi_deg"])
    ((1, 'counts'), None)
    """
    for i, h in enumerate(header):
        name, unit = _split(h)
        if unit is None and "_" in h:
            name, _, unit = h.rpartition("_")
        if name == "phi" and unit is not None and normalise_unit(unit).lower() in COUNT_UNITS:
            return i, unit
    return None


def _split(h: str) -> tuple[str, str | None]:
    m = _UNIT_RE.match(h)
    if not m or not m.group("name").strip():
        return h, None
    unit = next(g for g in (m.group("b"), m.group("p"), m.group("c"), m.group("s")) if g is not None)
    return m.group("name").strip(), unit


def unwrap_angle(phi: np.ndarray, period: float = 2 * math.pi) -> tuple[np.ndarray, int]:
    """An angle read modulo ``period``, made continuous: every step of more than half a period between
    two finite samples is taken for a wrap and the later samples are shifted by whole periods.

    A shaft would have to turn half a revolution between two samples to make such a step (15 000 rpm at
    1 kHz, 3000 rpm at 200 Hz), far beyond the vane motor's speed; at that speed the record could not tell
    the direction anyway (a sampled rotation aliases beyond half a turn per sample).

    Parameters
    ----------
    phi : numpy.ndarray
        The angle samples, in rad; NaN samples are kept as NaN and skipped.
    period : float, optional
        The reading's period, in rad (default one revolution).

    Returns
    -------
    phi : numpy.ndarray
        The continuous angle (a copy), in rad.
    wraps : int
        How many wraps were undone (0: the input is returned unchanged).

    Examples
    --------
    >>> import numpy as np
    >>> a, n = unwrap_angle(np.mod(np.linspace(0, 20, 400), 2 * np.pi))
    >>> n, round(float(a[-1]), 9)
    (3, 20.0)
    """
    phi = np.array(phi, dtype=float)
    ok = np.nonzero(np.isfinite(phi))[0]
    if len(ok) < 2:
        return phi, 0
    d = np.diff(phi[ok])
    jumps = np.abs(d) > period / 2
    if not jumps.any():
        return phi, 0
    shift = -np.round(d / period) * period * jumps
    phi[ok[1:]] += np.cumsum(shift)
    return phi, int(np.count_nonzero(jumps))
