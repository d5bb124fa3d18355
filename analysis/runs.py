"""Finding and reading run folders (the analysis side never drives a backend).

:func:`load_run` reads a run folder: its manifest, and its ``run.mcap`` through
:mod:`analysis.mcap_read` (either encoding the recorder writes; a file whose writer
was killed is read up to the damage and flagged ``recovered=True``).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import pandas as pd

from benchctl.recording.recorder import METADATA_NAME, jsonable
from benchctl.recording.runfolder import (
    MANIFEST_NAME,
    MCAP_NAME,
    RESULTS_NAME,
    RUN_ID_RE,
    TRIALS_NAME,
    write_json_atomic,
)
from analysis.mcap_read import MAGIC, McapContents, events_frame, read_events, read_mcap, read_samples, samples_frame


__all__ = [
    "RunNotFound",
    "DamagedRun",
    "RunData",
    "McapContents",
    "list_runs",
    "resolve_run",
    "load_run",
    "read_run_manifest",
    "read_json_file",
    "run_problem",
    "read_samples",
    "read_events",
    "read_mcap",
    "write_results",
    "write_trials_csv",
]


class RunNotFound(LookupError):
    """No run folder matches the argument (the message lists what is there)."""


class DamagedRun(ValueError):
    """A file of a run folder cannot be read; ``str()`` is ``path: what is wrong``."""


@dataclass
class RunData:
    path: Path
    manifest: dict
    samples: pd.DataFrame
    events: pd.DataFrame
    #: True if run.mcap had no summary/footer (writer killed) or was cut/corrupt.
    recovered: bool
    #: the MCAP ``benchctl.run`` metadata record (``start_time_ns``, run id, ...), if any
    mcap_metadata: dict = field(default_factory=dict)


def read_json_file(path: Path | str, what: str = "JSON object") -> dict:
    """A JSON file of a run folder that must hold a mapping (manifest, results).

    Raises :class:`DamagedRun` naming the file for anything else: unreadable,
    empty, truncated, binary, or JSON that is not a mapping (``[]``).
    ``FileNotFoundError`` passes through (a missing file is not damage).

    Parameters
    ----------
    path : Path or str
        The JSON file.
    what : str, optional
        What the file should hold, used in the error messages. Default ``"JSON object"``.

    Returns
    -------
    dict
        The parsed mapping.

    Raises
    ------
    DamagedRun
        If the file cannot be read, is empty, is not UTF-8, is not valid JSON, is nested too deeply or
        does not hold a mapping.
    FileNotFoundError
        If the file does not exist.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise
    except OSError as e:
        raise DamagedRun(f"{path}: cannot read: {e.strerror or e}") from None
    if not raw.strip():
        raise DamagedRun(f"{path}: the file is empty (expected a {what})")
    try:
        doc = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise DamagedRun(f"{path}: not UTF-8 text (byte {e.start}): a damaged or binary file") from None
    except json.JSONDecodeError as e:
        raise DamagedRun(f"{path}:{e.lineno}:{e.colno}: not valid JSON ({e.msg}); truncated or damaged") from None
    except RecursionError:
        raise DamagedRun(f"{path}: JSON nested too deeply") from None
    if not isinstance(doc, dict):
        raise DamagedRun(f"{path}: expected a {what}, got a JSON {type(doc).__name__}")
    return doc


def read_run_manifest(run_dir: Path | str) -> dict:
    """``manifest.json`` of ``run_dir`` as a mapping; :class:`DamagedRun` naming the file when it is
    damaged (``FileNotFoundError`` when there is none).

    Parameters
    ----------
    run_dir : Path or str
        The run folder.

    Returns
    -------
    dict
        The parsed manifest.

    Raises
    ------
    DamagedRun
        If ``manifest.json`` is damaged (see :func:`read_json_file`).
    FileNotFoundError
        If the folder has no ``manifest.json``.
    """
    return read_json_file(Path(run_dir) / MANIFEST_NAME, "JSON object")


def run_problem(run_dir: Path | str) -> str | None:
    """Why ``run_dir`` cannot be read as a run (its manifest is damaged, or its ``run.mcap`` is not MCAP),
    or ``None`` if it can. A run.mcap cut short or damaged inside is readable (recovered), not a problem.

    Parameters
    ----------
    run_dir : Path or str
        The run folder. A missing manifest or a missing ``run.mcap`` is not a problem.

    Returns
    -------
    str or None
        The problem, as ``path: what is wrong``, or ``None``.
    """
    try:
        read_run_manifest(run_dir)
    except FileNotFoundError:
        pass
    except DamagedRun as e:
        return str(e)
    mpath = Path(run_dir) / MCAP_NAME
    try:
        with open(mpath, "rb") as f:
            head = f.read(len(MAGIC))
    except FileNotFoundError:
        return None
    except OSError as e:
        return f"{mpath}: cannot read: {e.strerror or e}"
    if head != MAGIC and not MAGIC.startswith(head):
        return f"{mpath}: not an MCAP file (it does not start with the MCAP magic bytes)"
    return None


def load_run(run_dir: Path | str) -> RunData:
    """Manifest, samples and events of one run folder. A folder without ``run.mcap``
    (run failed before recording) gives empty frames. A damaged manifest or a file
    that is not MCAP raises :class:`DamagedRun` naming the file.

    Parameters
    ----------
    run_dir : Path or str
        The run folder. A missing manifest gives an empty ``manifest``.

    Returns
    -------
    RunData
        Its manifest, samples and events frames (see :func:`analysis.mcap_read.samples_frame` and
        :func:`analysis.mcap_read.events_frame`), the ``recovered`` flag and the ``benchctl.run`` metadata.

    Raises
    ------
    DamagedRun
        If the manifest is damaged, or ``run.mcap`` cannot be read or is not an MCAP file.
    """
    run_dir = Path(run_dir)
    try:
        manifest = read_run_manifest(run_dir)
    except FileNotFoundError:
        manifest = {}
    mpath = run_dir / MCAP_NAME
    if mpath.exists():
        try:
            mc = read_mcap(mpath)
        except OSError as e:
            raise DamagedRun(f"{mpath}: cannot read: {e.strerror or e}") from None
        except ValueError as e:  # not an MCAP file at all
            raise DamagedRun(str(e) if str(e).startswith(str(mpath)) else f"{mpath}: {e}") from None
    else:
        mc = McapContents()
    return RunData(
        path=run_dir,
        manifest=manifest,
        samples=samples_frame(mc),
        events=events_frame(mc),
        recovered=mc.recovered,
        mcap_metadata=dict(mc.metadata.get(METADATA_NAME, {})),
    )


def _sort_key(run_dir: Path) -> tuple:
    m = RUN_ID_RE.match(run_dir.name)
    stamp = None
    if m:
        try:
            stamp = datetime.strptime(m.group("stamp"), "%Y%m%d-%H%M%S")
        except ValueError:
            stamp = None
    start = ""
    try:
        start = str(read_run_manifest(run_dir).get("start_time") or "")
    except (OSError, DamagedRun):
        pass
    if stamp is None:
        try:  # e.g. a hand-named folder: fall back to the manifest, then the mtime
            stamp = datetime.fromisoformat(start).astimezone().replace(tzinfo=None)
        except (ValueError, OverflowError):
            try:
                stamp = datetime.fromtimestamp(run_dir.stat().st_mtime)
            except (OSError, ValueError, OverflowError):
                stamp = datetime.min
    return (stamp, start, run_dir.name)


def _is_run(d: Path) -> bool:
    return d.is_dir() and not d.name.startswith(".") and ((d / MANIFEST_NAME).is_file() or (d / MCAP_NAME).is_file())


def list_runs(runs_root: Path | str = Path("runs"), damaged: list[tuple[Path, str]] | None = None) -> list[Path]:
    """Run folders under ``runs_root`` (folders holding a manifest or run.mcap),
    oldest to newest (by the timestamp in the name, then the manifest start time).

    A folder whose manifest is damaged is left out (one bad folder never breaks
    the others); pass a list as ``damaged`` to get ``(folder, problem)`` of each.

    Parameters
    ----------
    runs_root : Path or str, optional
        The folder holding the run folders. Default ``runs`` (relative to the working directory); a
        missing or unreadable folder gives no runs. Hidden folders (leading dot) are ignored.
    damaged : list, optional
        If given, ``(folder, problem)`` of each left-out folder (see :func:`run_problem`) is appended to
        it and the list is sorted. Default: damaged folders are only left out.

    Returns
    -------
    list of Path
        The readable run folders, oldest first.
    """
    runs_root = Path(runs_root)
    try:
        entries = list(runs_root.iterdir()) if runs_root.is_dir() else []
    except OSError:
        return []
    good = []
    for d in entries:
        try:
            if not _is_run(d):
                continue
        except OSError:
            continue
        problem = run_problem(d)
        if problem is None:
            good.append(d)
        elif damaged is not None:
            damaged.append((d, problem))
    if damaged is not None:
        damaged.sort()
    return sorted(good, key=_sort_key)


def resolve_run(arg: str | Path, runs_root: Path | str = Path("runs")) -> Path:
    """A run folder from a path, a run id (folder name under ``runs_root``, or a
    unique prefix of one) or ``"latest"``. Raises :class:`RunNotFound`.

    Parameters
    ----------
    arg : str or Path
        An existing folder (returned as is), an ``.mcap`` file (its folder is returned), a folder name under
        ``runs_root``, a unique prefix of the name of a readable run there, or ``"latest"`` (the newest
        readable run, as ordered by :func:`list_runs`).
    runs_root : Path or str, optional
        The folder holding the run folders. Default ``runs``.

    Returns
    -------
    Path
        The run folder.

    Raises
    ------
    RunNotFound
        If nothing matches, the prefix is ambiguous, or there are no runs for ``"latest"``; the message
        lists the candidates.
    """
    runs_root = Path(runs_root)
    s = str(arg)
    if s != "latest":
        p = Path(arg)
        if p.is_file() and p.suffix == ".mcap":
            return p.parent
        if p.is_dir():
            return p
        cand = runs_root / s
        if s and cand.is_dir():
            return cand
    runs = list_runs(runs_root)
    if s == "latest":
        if runs:
            return runs[-1]
        raise RunNotFound(f"no runs under {runs_root}/")
    matches = [r for r in runs if s and "/" not in s and r.name.startswith(s)]
    if len(matches) == 1:
        return matches[0]
    names = [r.name for r in runs]
    if len(matches) > 1:
        raise RunNotFound(
            f"run {s!r} is ambiguous under {runs_root}/; it matches: " + ", ".join(r.name for r in matches)
        )
    if not names:
        raise RunNotFound(f"no run {s!r}: there are no runs under {runs_root}/")
    shown = names[-20:]
    more = f" (and {len(names) - len(shown)} older)" if len(names) > len(shown) else ""
    raise RunNotFound(f"no run {s!r} under {runs_root}/; runs there: " + ", ".join(shown) + more + "; or use 'latest'")


# --------------------------------------------------------------------------- outputs
def write_results(run_dir: Path | str, results: dict) -> Path:
    """Write ``run_dir/results.json`` atomically (indent 2, sorted keys, NaN/inf -> null).

    Parameters
    ----------
    run_dir : Path or str
        The run folder.
    results : dict
        The analysis results (numpy values converted to Python, non-finite floats to null).

    Returns
    -------
    Path
        The written ``results.json``.
    """
    path = Path(run_dir) / RESULTS_NAME
    return write_json_atomic(path, _sorted(jsonable(results)))


def _sorted(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _sorted(obj[k]) for k in sorted(obj)}
    if isinstance(obj, list):
        return [_sorted(v) for v in obj]
    return obj


def write_trials_csv(run_dir: Path | str, rows: list[dict], columns: list[str] | None = None) -> Path:
    """Write ``run_dir/trials.csv``: one row per dict; columns in first-seen order
    (or ``columns``). ``None`` is an empty cell, NaN is ``nan``, floats are repr().

    Parameters
    ----------
    run_dir : Path or str
        The run folder.
    rows : list of dict
        One dict per trial; missing keys give empty cells, dict and list values are written as JSON.
    columns : list of str, optional
        The columns, in this order; keys not listed are left out. Default: every key of ``rows`` in
        first-seen order.

    Returns
    -------
    Path
        The written ``trials.csv`` (written to a temporary file, then renamed over it).
    """
    path = Path(run_dir) / TRIALS_NAME
    cols: dict[str, None] = dict.fromkeys(columns or [])
    if columns is None:
        for r in rows:
            cols.update(dict.fromkeys(r))

    def cell(v: Any) -> Any:
        v = jsonable(v) if not isinstance(v, float) else v
        if v is None:
            return ""
        if isinstance(v, (dict, list)):
            return json.dumps(v)
        if isinstance(v, float):
            return repr(float(v))  # numpy's float64 is a float whose repr names its type
        return v

    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        if cols:
            w.writerow(list(cols))
        for r in rows:
            w.writerow([cell(r.get(c)) for c in cols])
    tmp.replace(path)
    return path
