"""``benchctl import FILE.csv``: measured data (the CSV of ``docs/architecture.md``) → a run folder.

CSV: a header row, one row per sample; ``t`` is required and must increase
strictly (a repeated time stamp is refused at its line); columns named as in
:data:`benchctl.signals.SIGNALS` carry those meanings and units, any other
column is kept as a signal of that name (``trial`` is reserved); a column
``<signal>_<unit>`` in another unit (``phi_deg``, ``torque_drive_mNm``,
``p_a_bar``: :data:`benchctl.signals.UNIT_SUFFIXES`) is converted to SI at
import and kept as ``<signal>`` (the manifest says how). ``t`` is in
seconds or, with ``--time-unit`` or recognised by its size, in epoch milli-,
micro- or nanoseconds; it is re-based to start at 0 and the original start is
kept in the manifest (``protocol.time_base``). Time may be non-uniform or have
gaps: it is recorded as is (identification resamples, or refuses a record it
cannot put on a uniform grid). The run
is of kind ``imported`` (trial 0), so ``benchctl report`` and
``benchctl identify`` work on it.

Bad files exit 2 with ``file:line: message`` (no ``t`` column, non-monotonic
time, a non-numeric cell, a ragged row, an empty file).
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from benchctl.exitcodes import ExitCode
from benchctl.commands.common import RUNS_ROOT, app, bad_input, console, err


class CsvProblem(ValueError):
    """A problem in a CSV file; ``str()`` is ``file:line: message``."""


#: Column names the run folder uses itself: ``trial`` is the trial index of every sample.
RESERVED_COLUMNS = {"trial": "the trial index every recorded sample carries"}
#: Largest CSV read [bytes]; a measured record of a few hundred signals at 1 kHz for minutes is far below.
MAX_CSV_BYTES = 2_000_000_000
#: Seconds per unit of the ``t`` column, for ``--time-unit``.
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: Start times at or above this many seconds are taken for epoch time stamps in a finer unit (``auto``):
#: 1e11 s is the year 5138 in epoch seconds; epoch ms, µs and ns of today are 1.7e12, 1.7e15, 1.7e18.
EPOCH_SECONDS_MAX = 1e11
#: Lines before the header that start with one of these are comments (a logger's or scope's preamble).
COMMENT_PREFIXES = ("#", "%", "//")
#: A ``t`` cell that is a date-time (ISO 8601, ``T`` or a space between date and time, an optional fraction
#: and zone): the column is read as seconds since its first stamp, the first stamp kept in the manifest.
ISO_TIME = re.compile(r"^\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}(:\d{2}([.,]\d+)?)?\s*(Z|[+-]\d{2}(:?\d{2})?)?$")
#: Delimiters a measured CSV may use; the one the header line holds most of is taken (``,`` on a tie).
DELIMITERS = (",", ";", "\t")


def _short(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else f"{text[:limit]}...({len(text)} characters)"


def read_csv(path: Path, columns: dict[str, str] | None = None) -> tuple[list[str], dict[str, np.ndarray], dict]:
    """Columns of a measured-data CSV, checked (raises :class:`CsvProblem`).

    Every problem is ``file:line: message``: an unreadable, empty or binary
    file, a header without ``t``, an empty, duplicate or reserved
    (:data:`RESERVED_COLUMNS`) column name, a ragged row, a cell of the time or a signal that is not a
    number, a non-finite or repeated or decreasing time. Other columns may
    hold ``nan`` or an empty cell (a missing sample).

    The dialect is read from the file as a lab's logger or spreadsheet writes it: comment lines before
    the header (:data:`COMMENT_PREFIXES`) are skipped; the delimiter is the one of ``,``, ``;`` and tab
    the header line holds most of; with ``;`` or tab, a decimal comma (``0,125``) is read as a point.
    Units written in the header (``phi [deg]``, ``t (ms)``) are renamed to benchctl's suffixes
    (:func:`benchctl.commands.columns.header_units`), and a ``time`` column is ``t``. A ``t`` of ISO 8601
    date-times (:data:`ISO_TIME`, ``2026-12-25 10:00:00.125``) is read as seconds since its first stamp.

    Parameters
    ----------
    path : Path
        The CSV file: UTF-8 text (a byte-order mark is dropped), at most :data:`MAX_CSV_BYTES` bytes, a
        header row and one row per sample; rows whose cells are all blank are skipped.
    columns : dict of str to str, optional
        Signal name to the header column that holds it, for a logger's own names (``{"phi": "Angle [deg]"}``,
        :func:`benchctl.commands.columns.column_map`); applied before the units are read.

    Returns
    -------
    header : list of str
        The column names of the header row, stripped of surrounding white space and renamed as above, in
        file order.
    columns : dict of str to numpy.ndarray
        Each column's values as a float array, one per sample row; ``t`` in the file's unit (not converted).
    dialect : dict
        How the file was read: ``delimiter``, ``decimal`` (``"."`` or ``","``), ``comment_lines`` skipped,
        ``renamed`` (original header name to the name used), ``time_unit`` (from the header, or None; ``"s"``
        for date-time stamps, which are read as seconds since the first) and, for those, ``time_start_iso``.

    Raises
    ------
    CsvProblem
        For any of the problems above, as ``file:line: message``.
    """
    name = str(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_CSV_BYTES + 1)
    except OSError as e:
        raise CsvProblem(f"{name}:1: cannot read: {e.strerror or e}") from None
    if len(raw) > MAX_CSV_BYTES:
        raise CsvProblem(f"{name}:1: larger than {MAX_CSV_BYTES / 1e9:g} GB; split the record")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise CsvProblem(f"{name}:{line}: not a UTF-8 text file ({e.reason} at byte {e.start})") from None
    if "\x00" in text:
        line = text[: text.index("\x00")].count("\n") + 1
        raise CsvProblem(f"{name}:{line}: a NUL byte: this is not a text CSV file")
    lines = text.splitlines()
    skip = 0
    while skip < len(lines) and (not lines[skip].strip() or lines[skip].lstrip().startswith(COMMENT_PREFIXES)):
        skip += 1
    comments = sum(1 for ln in lines[:skip] if ln.strip())
    first = lines[skip] if skip < len(lines) else ""
    delimiter = max(DELIMITERS, key=lambda d: (first.count(d), d == ","))
    rows: list[tuple[int, list[str]]] = []
    reader = csv.reader(lines[skip:], delimiter=delimiter)
    start = skip + 1  # a quoted field may span lines: each record is named by the file line it starts on
    try:
        for r in reader:
            if r and any(c.strip() for c in r):
                rows.append((start, r))
            start = skip + reader.line_num + 1
    except csv.Error as e:
        raise CsvProblem(f"{name}:{skip + reader.line_num}: not a readable CSV file ({e})") from None
    if not rows:
        raise CsvProblem(f"{name}:1: empty file: expected a header row with a 't' column and one row per sample")
    hline, header = rows[0]
    from benchctl.commands.columns import column_map, header_units
    from benchctl.signals import SIGNALS, UNIT_SUFFIXES

    header = [h.strip() for h in header]
    mapped: dict[str, str] = {}
    if columns:
        try:
            header, mapped = column_map(header, columns, SIGNALS, UNIT_SUFFIXES)
        except ValueError as e:
            raise CsvProblem(f"{name}:{hline}: {e}") from None
    header, renamed, time_unit = header_units(header, SIGNALS, UNIT_SUFFIXES, TIME_UNITS)
    renamed = {orig: renamed.get(new, new) for orig, new in mapped.items()} | {
        k: v for k, v in renamed.items() if k not in mapped.values()
    }
    if "t" not in header:
        shown = ", ".join(_short(h, 30) for h in header[:20]) + (
            f", ... ({len(header)} columns)" if len(header) > 20 else ""
        )
        raise CsvProblem(f"{name}:{hline}: no 't' column (time [s] is required); columns: {shown}")
    for h in header:
        if not h:
            raise CsvProblem(f"{name}:{hline}: empty column name in the header")
        if h in RESERVED_COLUMNS:
            raise CsvProblem(
                f"{name}:{hline}: column '{h}' is reserved ({RESERVED_COLUMNS[h]}); rename it, e.g. to '{h}_measured'"
            )
    seen: set[str] = set()
    dup = sorted({h for h in header if h in seen or seen.add(h)})
    if dup:
        raise CsvProblem(f"{name}:{hline}: duplicate column(s) {', '.join(_short(d, 30) for d in dup[:10])}")
    data = rows[1:]
    if not data:
        raise CsvProblem(f"{name}:{hline}: no samples after the header")
    for ln, row in data:
        if len(row) != len(header):
            raise CsvProblem(f"{name}:{ln}: {len(row)} cells, the header has {len(header)} columns")
    decimal = "."
    if delimiter != "," and any("," in cell for _, row in data[:1000] for cell in row):
        decimal = ","
        data = [(ln, [cell.replace(",", ".") for cell in row]) for ln, row in data]
    ti = header.index("t")
    t_iso = None
    if ISO_TIME.match(data[0][1][ti].strip()):  # date-time stamps (a logger's wall clock): seconds since the first
        import pandas as pd

        cells = [row[ti].strip() for _, row in data]
        try:
            stamps = pd.to_datetime(cells, format="ISO8601", utc=True)
        except (ValueError, TypeError) as e:
            bad_at = next((k for k, c in enumerate(cells) if not ISO_TIME.match(c)), 0)
            raise CsvProblem(
                f"{name}:{data[bad_at][0]}: column 't': {_short(repr(cells[bad_at]))} is not a date-time "
                f"like the first one ({e})"
            ) from None
        ns = np.asarray(stamps.tz_convert(None).values.astype("datetime64[ns]").astype(np.int64))
        t_iso = (stamps[0].isoformat(), (ns - ns[0]) * 1e-9)
        data = [(ln, row[:ti] + ["0"] + row[ti + 1 :]) for ln, row in data]
    text_columns: dict[str, str] = {}
    try:  # fast path: every cell a number (2000 columns x 200 rows in ~0.1 s)
        vals = np.array([row for _, row in data], dtype=float)
    except ValueError:
        vals = np.empty((len(data), len(header)))
        for r, (ln, row) in enumerate(data):
            for c, cell in enumerate(row):
                if header[c] in text_columns:
                    continue
                cell = cell.strip()
                if not cell and header[c] != "t":  # an empty cell: a sample the logger did not take
                    vals[r, c] = np.nan
                    continue
                try:
                    vals[r, c] = float(cell)
                except ValueError:
                    if not _is_signal_column(header[c], SIGNALS):  # a logger's status or comment column
                        text_columns[header[c]] = f"line {ln}: {_short(repr(cell))}"
                        continue
                    raise CsvProblem(
                        f"{name}:{ln}: column '{_short(header[c], 30)}': {_short(repr(cell))} is not a number"
                    ) from None
    if t_iso is not None:
        vals[:, ti] = t_iso[1]
    t = vals[:, ti]
    nonfinite = np.nonzero(~np.isfinite(t))[0]
    if len(nonfinite):
        k = int(nonfinite[0])
        raise CsvProblem(f"{name}:{data[k][0]}: column 't': {_short(repr(data[k][1][ti]))} is not a finite time")
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if len(bad):
        k = int(bad[0]) + 1
        what = "a repeated time stamp" if t[k] == t[k - 1] else "time goes back"
        raise CsvProblem(
            f"{name}:{data[k][0]}: time does not increase ({what}): t = {t[k]:.10g} after "
            f"t = {t[k - 1]:.10g} (line {data[k - 1][0]}); sort the rows or drop the duplicates"
        )
    if t_iso is not None:
        time_unit = "s"
    dialect = {
        "delimiter": delimiter,
        "decimal": decimal,
        "comment_lines": comments,
        "renamed": renamed,
        "time_unit": time_unit,
        **({"time_start_iso": t_iso[0]} if t_iso is not None else {}),
    }
    if text_columns:
        dialect["text_columns"] = text_columns
    keep = [i for i, h in enumerate(header) if h not in text_columns]
    return [header[i] for i in keep], {header[i]: vals[:, i] for i in keep}, dialect


def _is_signal_column(column: str, signals) -> bool:
    """Whether a column names the time or a signal, in its SI unit or with a unit suffix (``phi_deg``)."""
    return column == "t" or column in signals or column.rpartition("_")[0] in signals


def si_columns(header: list[str], cols: dict[str, np.ndarray], where: str) -> tuple[list[str], dict, dict, list[str]]:
    """Columns named ``<signal>_<suffix>`` (:data:`benchctl.signals.UNIT_SUFFIXES`) converted to
    ``<signal>`` in SI: ``(header, cols, conversions, notes)``, ``conversions`` mapping each converted
    column to what was done, ``notes`` naming columns that look like a signal in an unknown unit (kept
    under their own name). Raises :class:`CsvProblem` when a signal is given twice (``phi`` and
    ``phi_deg``).

    Parameters
    ----------
    header : list of str
        The column names, in file order (:func:`read_csv`).
    cols : dict of str to numpy.ndarray
        The columns' values by name.
    where : str
        Where the columns come from, put before the message of a :class:`CsvProblem` (e.g. ``file.csv:1``).

    Returns
    -------
    header : list of str
        The column names in the same order, a converted column under its signal's name.
    cols : dict of str to numpy.ndarray
        The values by those names; a converted column in the signal's SI unit (rad, N*m, Pa, V, ...), as
        ``value * scale + offset`` (a gauge pressure such as ``p_a_barg`` becomes absolute Pa).
    conversions : dict of str to str
        Each converted column's original name and the conversion as text, e.g.
        ``'phi [rad] = phi_deg × 0.0174533'``.
    notes : list of str
        One sentence per column kept under its own name although it starts with a signal's name and ends in
        a suffix that is not a unit of that signal.

    Raises
    ------
    CsvProblem
        When a signal is given by two columns (``phi`` and ``phi_deg``, or ``phi_deg`` and ``phi_rev``).

    Examples
    --------
    >>> import numpy as np
    >>> h, c, conv, _ = si_columns(["t", "phi_deg"], {"t": np.r_[0.0], "phi_deg": np.r_[180.0]}, "x.csv")
    >>> h, round(float(c["phi"][0]), 6), conv["phi_deg"]
    (['t', 'phi'], 3.141593, 'phi [rad] = phi_deg × 0.0174533')
    """
    from benchctl.signals import SIGNALS, UNIT_SUFFIXES

    out_h, out_c, conv, notes = [], {}, {}, []
    for h in header:
        sig, _, suffix = h.rpartition("_")
        if h in SIGNALS or not sig or sig not in SIGNALS or sig == "t":
            out_h.append(h)
            out_c[h] = cols[h]
            continue
        unit = SIGNALS[sig][0]
        table = UNIT_SUFFIXES.get(unit, {})
        if suffix not in table:
            if table:
                notes.append(
                    f"column '{h}' kept as it is: '{suffix}' is not a unit of {sig} "
                    f"(converted from {', '.join(table)} to {unit})"
                )
            out_h.append(h)
            out_c[h] = cols[h]
            continue
        if sig in header or sig in out_c:
            raise CsvProblem(f"{where}: columns '{sig}' and '{h}' both give {sig}; keep one")
        scale, offset = table[suffix]
        out_h.append(sig)
        out_c[sig] = cols[h] * scale + offset
        conv[h] = f"{sig} [{unit}] = {h} × {scale:.6g}" + (f" + {offset:.6g}" if offset else "")
    return out_h, out_c, conv, notes


def time_base(t: np.ndarray, unit: str = "auto", where: str = "t") -> tuple[np.ndarray, dict]:
    """Time since the first sample [s] from a CSV's ``t`` column, and how it was read.

    ``unit`` is one of :data:`TIME_UNITS` or ``"auto"``: seconds, unless the first
    time stamp is at or above :data:`EPOCH_SECONDS_MAX` s, where it is read as
    epoch milli-, micro- or nanoseconds by its magnitude. Any start is re-based
    to 0 (epoch seconds recorded as nanosecond log times would overflow
    64 bits); the start is kept in the returned info (``t0``, in the file's unit).
    Gaps and a non-uniform step are kept (identification resamples or refuses).
    Raises :class:`CsvProblem` when the re-based times do not resolve the steps
    (more than 15 significant digits between start and step).

    Parameters
    ----------
    t : numpy.ndarray
        The ``t`` column as read (strictly increasing, at least one sample), in the unit of ``unit``.
    unit : str, optional
        ``"s"``, ``"ms"``, ``"us"``, ``"ns"`` or ``"auto"`` (default): the ``--time-unit`` option.
    where : str, optional
        Where ``t`` comes from, put before the message of a :class:`CsvProblem` (default ``"t"``).

    Returns
    -------
    t : numpy.ndarray
        Time since the first sample [s], float, starting at 0.
    info : dict
        ``unit`` (the unit ``t`` was read in), ``unit_guessed`` (``True`` for ``"auto"``) and ``t0`` (the first
        time stamp as given, in that unit).

    Raises
    ------
    CsvProblem
        If ``unit`` is not one of these (the message names ``--time-unit``), if the re-based times do not
        increase in double precision, or if the record spans more than 1e9 s (about 31.7 years).

    Examples
    --------
    >>> ts, info = time_base(np.array([1.7e12, 1.7e12 + 1, 1.7e12 + 2]))
    >>> ts.tolist(), info["unit"], info["unit_guessed"]
    ([0.0, 0.001, 0.002], 'ms', True)
    """
    t = np.asarray(t, dtype=float)
    guessed = unit == "auto"
    if guessed:
        t0 = abs(float(t[0]))
        unit = "s" if t0 < EPOCH_SECONDS_MAX else "ms" if t0 < 1e14 else "us" if t0 < 1e17 else "ns"
    if unit not in TIME_UNITS:
        raise CsvProblem(f"--time-unit {unit}: choose auto, {', '.join(TIME_UNITS)}")
    rel = (t - t[0]) * TIME_UNITS[unit]
    if len(rel) > 1 and not np.all(np.diff(rel) > 0):
        raise CsvProblem(
            f"{where}: the time stamps (start {t[0]:.17g} {unit}) are too large for their steps to be "
            f"told apart in double precision"
        )
    if len(rel) and rel[-1] > 1e9:
        raise CsvProblem(f"{where}: the record spans {rel[-1]:.3g} s (more than 30 years): is --time-unit right?")
    return rel, {"unit": unit, "unit_guessed": guessed, "t0": float(t[0])}


@app.command("import")
def import_(
    file: Path = typer.Argument(..., help="measured data: CSV with a header row, 't' [s] required"),
    name: Optional[str] = typer.Option(None, "--name", help="run name (default: the file name)"),
    out: Path = typer.Option(RUNS_ROOT, "--out", help="folder the run folder is written into"),
    setup: Optional[Path] = typer.Option(
        None,
        "--setup",
        help="the set-up the record was measured on: a YAML file with a bench: section as in a "
        "protocol (prony_brake required: its levels, or null for none)",
    ),
    sets: list[str] = typer.Option([], "--set", help="override a set-up key, e.g. --set bench.prony_brake=null"),
    time_unit: str = typer.Option(
        "auto",
        "--time-unit",
        help="unit of the t column: s | ms | us | ns | auto "
        "(seconds, or epoch ms/us/ns recognised by their size); t is re-based to start at 0",
    ),
    column: list[str] = typer.Option(
        [],
        "--column",
        help="SIGNAL=HEADER: the file's column HEADER holds SIGNAL, "
        "e.g. --column phi='Angle [deg]' (a unit beside the name is read) or "
        "--column torque_drive_mNm=M2",
    ),
    counts_per_rev: Optional[int] = typer.Option(
        None,
        "--counts-per-rev",
        min=1,
        help="encoder counts per revolution, for an angle logged in counts (phi [counts], phi_cnt)",
    ),
    negate: list[str] = typer.Option(
        [],
        "--negate",
        help="a signal counted the other way round (e.g. --negate "
        "torque_drive when the load cell's positive turns the shaft towards -phi)",
    ),
):
    """Turn a measured-data CSV into a run folder (exit 0 ok, 2 bad file).

    The set-up (``--setup``, ``--set bench.KEY=VALUE``) is stored in the manifest; ``benchctl calibrate``
    fits the model of that set-up and refuses a record that has none.
    """
    from benchctl.recording import Recorder, finish_manifest, new_run_dir, start_manifest
    from benchctl.signals import SIGNALS

    measured = None
    if setup is not None or sets:
        from benchctl.protocol.errors import ProtocolError
        from benchctl.protocol.setup import load_setup

        try:
            measured = load_setup(setup, sets)
        except ProtocolError as e:
            raise bad_input(str(e))
    from benchctl.commands.columns import count_column, unwrap_angle

    names: dict[str, str] = {}
    for opt in column:
        sig, eq, col = opt.partition("=")
        if not eq or not sig.strip() or not col.strip():
            raise bad_input(f"--column {opt}: write SIGNAL=HEADER, e.g. --column phi='Angle [deg]'")
        if sig.strip() in names:
            raise bad_input(f"--column {opt}: {sig.strip()} is given twice")
        names[sig.strip()] = col
    try:
        header, cols, dialect = read_csv(file, names)
        if dialect["time_unit"] is not None:
            if time_unit not in ("auto", dialect["time_unit"]):
                raise CsvProblem(
                    f"{file}:1: the header gives t in {dialect['time_unit']}, --time-unit says {time_unit}: drop one"
                )
            time_unit = dialect["time_unit"]
        cols["t"], tbase = time_base(cols["t"], time_unit, where=f"{file}: column 't'")
        counted = count_column(header)
        count_note = None
        if counted is not None:
            i, unit = counted
            if counts_per_rev is None:
                raise CsvProblem(
                    f"{file}:1: column '{header[i]}' gives the angle in encoder {unit}: say how many "
                    "make a revolution with --counts-per-rev N"
                )
            if "phi" in header:
                raise CsvProblem(f"{file}:1: columns 'phi' and '{header[i]}' both give phi; keep one")
            cols["phi"] = cols.pop(header[i]) * (2 * math.pi / counts_per_rev)
            count_note = (header[i], f"phi [rad] = {header[i]} × 2π / {counts_per_rev} (--counts-per-rev)")
            header[i] = "phi"
        header, cols, converted, unit_notes = si_columns(header, cols, where=f"{file}:1")
        if count_note is not None:
            converted[count_note[0]] = count_note[1]
    except CsvProblem as e:
        raise bad_input(str(e))
    for sig in negate:
        if sig not in cols or sig == "t":
            raise bad_input(
                f"--negate {sig}: the file has no signal {sig!r} (signals: {', '.join(h for h in header if h != 't')})"
            )
        cols[sig] = -cols[sig]
        converted[f"{sig} (negated)"] = f"{sig} = -({sig} as logged): counted the other way round (--negate)"
    read_notes = []
    if dialect["comment_lines"]:
        read_notes.append(f"skipped {dialect['comment_lines']} comment line(s) before the header")
    if dialect["delimiter"] != "," or dialect["decimal"] != ".":
        read_notes.append(f"read with delimiter {dialect['delimiter']!r} and decimal {dialect['decimal']!r}")
    for old_name, new_name in dialect["renamed"].items():
        read_notes.append(f"column '{old_name}' read as '{new_name}'")
    for col, where in dialect.get("text_columns", {}).items():
        read_notes.append(f"column '{col}' holds text ({where}) and is not a signal: not imported")
    for h in header:
        missing = int(np.count_nonzero(~np.isfinite(cols[h]))) if h != "t" else 0
        if missing:
            read_notes.append(f"column '{h}': {missing} empty or NaN cell(s), kept as missing samples")
    unwrapped = 0
    if "phi" in cols:
        cols["phi"], unwrapped = unwrap_angle(cols["phi"])
        if unwrapped:
            converted["phi (unwrapped)"] = (
                f"phi read modulo one revolution: {unwrapped} step(s) of more than half "
                "a turn between two samples taken for wraps and undone"
            )
    from benchctl.commands.common import check_out_dir

    check_out_dir(out)
    run_name = name or re.sub(r"[^A-Za-z0-9_.-]+", "-", file.stem).strip("-._") or "imported"
    if not re.match(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", run_name):
        raise bad_input(f"--name {run_name!r}: use letters, digits, '_', '.', '-' (it names the run folder)")
    t = cols["t"]
    dt = np.diff(t)
    protocol = {
        "name": run_name,
        "experiment": "imported",
        "source_file": str(file.resolve()),
        "columns": header,
        "known_signals": [h for h in header if h in SIGNALS and h != "t"],
        "other_signals": [h for h in header if h not in SIGNALS],
        "time_base": tbase,
        "dialect": dialect,
        **({"converted": converted} if converted else {}),
    }
    if measured is not None:
        protocol["bench"] = measured.data
        protocol["setup_source"] = measured.source
    run_dir = new_run_dir(out, run_name)
    start_manifest(
        run_dir,
        protocol=protocol,
        protocol_path=None,
        backend="import",
        seed=0,
        argv=["benchctl", "import", str(file)]
        + (["--name", name] if name else [])
        + (["--setup", str(setup)] if setup else [])
        + [a for o in sets for a in ("--set", o)]
        + [a for o in column for a in ("--column", o)]
        + (["--counts-per-rev", str(counts_per_rev)] if counts_per_rev else [])
        + [a for o in negate for a in ("--negate", o)],
    )
    try:
        with Recorder(
            run_dir / "run.mcap", metadata={"run_id": run_dir.name, "protocol": run_name, "source_file": str(file)}
        ) as rec:
            n = rec.write_samples(0, {h: cols[h] for h in header}, 0.0)
    except Exception as e:  # a folder is never left at 'running'
        finish_manifest(run_dir, "failed", reason=f"{type(e).__name__}: {e}")
        err.print(
            f"import failed while recording: {type(e).__name__}: {e} (run folder {run_dir} marked failed)",
            markup=False,
            soft_wrap=True,
        )
        raise typer.Exit(ExitCode.INCOMPLETE)
    finish_manifest(
        run_dir,
        "complete",
        samples=n,
        duration_s=float(t[-1] - t[0]),
        sample_period_median_s=float(np.median(dt)) if len(dt) else None,
    )
    try:
        from analysis.pipeline import analyse_run

        analyse_run(run_dir)
    except Exception as e:  # the data are on disk whatever the summary does
        err.print(f"summary failed: {type(e).__name__}: {e}", markup=False)
    for note in read_notes:
        console.print(f"read: {note}", markup=False)
    for c in converted.values():
        console.print(f"converted: {c}", markup=False)
    for note in unit_notes:
        console.print(f"note: {note}", markup=False)
    console.print(
        f"imported {n} samples of {len(header) - 1} signal(s) ({', '.join(h for h in header if h != 't')})",
        markup=False,
    )
    if "phi" not in header:
        console.print(
            "note: no column is the shaft angle phi (calibrate and the analyses need it; the signals are "
            "tabled in docs/architecture.md): import again naming the logger's columns, e.g. "
            "--column phi='Angle [deg]' --column torque_drive='Torque [N*m]'",
            markup=False,
        )
    if measured is None:
        console.print(
            "no set-up declared: `benchctl calibrate` needs one (import again with --setup SETUP.yaml "
            "or --set bench.prony_brake=null ...)",
            markup=False,
        )
    else:
        console.print(f"set-up: {measured.source}", markup=False)
    console.print(f"run folder: {run_dir}", markup=False)
