"""Run folders: ``runs/<YYYYmmdd-HHMMSS>-<protocol-name>-<6 hex>/`` and their manifest.

The contract (``docs/architecture.md``, "Run folder")::

    manifest.json   protocol as run (resolved), backend, seed, package version, git commit,
                    start/end time, status: running | complete | aborted | failed
    run.mcap        every sampled signal and every event
    results.json    the experiment's figures and the acceptance verdict
    trials.csv      one row per trial
    figures/        PNG plots

The manifest is always replaced atomically (temporary file + ``os.replace``), so a
crash leaves either the old or the new manifest, never a partial one.
"""

from __future__ import annotations

import json
import os
import platform
import re
import secrets
import socket
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from benchctl import __version__
from benchctl.recording.recorder import jsonable

__all__ = [
    "MANIFEST_NAME",
    "MCAP_NAME",
    "RESULTS_NAME",
    "TRIALS_NAME",
    "FIGURES_DIR",
    "RUN_STATUSES",
    "FINAL_STATUSES",
    "RUN_ID_RE",
    "new_run_dir",
    "write_manifest",
    "read_manifest",
    "start_manifest",
    "finish_manifest",
    "write_json_atomic",
    "git_commit",
    "utc_now_iso",
]

MANIFEST_NAME = "manifest.json"
MCAP_NAME = "run.mcap"
RESULTS_NAME = "results.json"
TRIALS_NAME = "trials.csv"
FIGURES_DIR = "figures"

RUN_STATUSES = ("running", "complete", "aborted", "failed")
FINAL_STATUSES = ("complete", "aborted", "failed")

#: ``<YYYYmmdd-HHMMSS>-<protocol-name>-<6 hex>``
RUN_ID_RE = re.compile(r"^(?P<stamp>\d{8}-\d{6})-(?P<protocol>.+)-(?P<hex>[0-9a-f]{6})$")


def _slug(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._-]+", "-", str(name)).strip("-._")
    return s or "run"


def utc_now_iso() -> str:
    """Current time, ISO 8601 UTC with milliseconds (``2024-05-01T12:00:00.123+00:00``)."""
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def new_run_dir(runs_root: Path | str, protocol_name: str, now: datetime | None = None) -> Path:
    """Create and return ``runs_root/<YYYYmmdd-HHMMSS>-<protocol-name>-<6 hex>/`` with
    ``figures/`` inside. ``now`` defaults to the local time; ``runs_root`` is created
    if missing. The protocol name is made filesystem-safe (``[A-Za-z0-9._-]``).

    Parameters
    ----------
    runs_root : path-like
        Folder that holds the run folders.
    protocol_name : str
        Name of the protocol; runs of other characters become ``-``, leading and trailing ``-._`` are
        dropped, and an empty result becomes ``run``.
    now : datetime, optional
        Time stamp of the folder name; default None: the current local time.

    Returns
    -------
    pathlib.Path
        The new, empty run folder (with ``figures/``).

    Raises
    ------
    RuntimeError
        If 100 random suffixes all name existing folders.
    """
    runs_root = Path(runs_root)
    runs_root.mkdir(parents=True, exist_ok=True)
    now = now or datetime.now()
    stem = f"{now:%Y%m%d-%H%M%S}-{_slug(protocol_name)}"
    for _ in range(100):
        run_dir = runs_root / f"{stem}-{secrets.token_hex(3)}"
        try:
            run_dir.mkdir()
        except FileExistsError:
            continue
        (run_dir / FIGURES_DIR).mkdir()
        return run_dir
    raise RuntimeError(f"could not create a unique run folder under {runs_root}")


def write_json_atomic(path: Path | str, obj: Any) -> Path:
    """Write ``obj`` as JSON (indent 2, NaN/inf -> null, numpy -> Python) to ``path``
    atomically: temporary file in the same folder, fsync, ``os.replace``.

    Parameters
    ----------
    path : path-like
        The file to (re)write; its folder must exist.
    obj : object
        The value, converted with :func:`~benchctl.recording.recorder.jsonable`.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OSError
        If the file cannot be written (the temporary file is removed).
    """
    path = Path(path)
    text = json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n"
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(2)}")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    try:  # make the rename itself durable; not possible everywhere
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass
    return path


def write_manifest(run_dir: Path | str, manifest: dict) -> Path:
    """Atomically (re)write ``run_dir/manifest.json``.

    Parameters
    ----------
    run_dir : path-like
        The run folder.
    manifest : dict
        The whole manifest (:func:`write_json_atomic` converts it).

    Returns
    -------
    pathlib.Path
        The manifest's path.
    """
    return write_json_atomic(Path(run_dir) / MANIFEST_NAME, manifest)


def read_manifest(run_dir: Path | str) -> dict:
    """Read ``run_dir/manifest.json`` (``FileNotFoundError`` if there is none).

    Parameters
    ----------
    run_dir : path-like
        The run folder.

    Returns
    -------
    dict
        The manifest.

    Raises
    ------
    FileNotFoundError
        If the folder has no manifest.
    json.JSONDecodeError
        If the manifest is not valid JSON.
    """
    with open(Path(run_dir) / MANIFEST_NAME, encoding="utf-8") as f:
        return json.load(f)


def git_commit(start: Path | str | None = None) -> str | None:
    """Commit hash of the git work tree containing ``start`` (default: cwd), or ``None``
    if it is not in a git repository, has no commit, or git is unavailable. Never raises.

    Parameters
    ----------
    start : path-like, optional
        A file or folder; a file, or a path that does not exist, is replaced by its nearest existing
        parent folder. Default None: the current working directory.

    Returns
    -------
    str or None
        The full hash of ``HEAD``, or None.
    """
    try:
        where = Path(start) if start is not None else Path.cwd()
        if where.is_file() or not where.exists():
            where = where.parent
        while not where.exists():
            where = where.parent
        out = subprocess.run(
            ["git", "-C", str(where), "rev-parse", "--verify", "-q", "HEAD"], capture_output=True, text=True, timeout=5
        )
        commit = out.stdout.strip()
        return commit if out.returncode == 0 and commit else None
    except (OSError, subprocess.SubprocessError):  # no git, not executable, timed out
        return None


def start_manifest(
    run_dir: Path | str, *, protocol: dict, protocol_path: str | None, backend: str, seed: int, argv: list[str] | None
) -> dict:
    """Write the initial manifest (``status: "running"``) and return it.

    Parameters
    ----------
    run_dir : path-like
        The run folder (:func:`new_run_dir`); its name is the ``run_id``.
    protocol : dict
        The protocol as run (resolved).
    protocol_path : str or None
        Path of the protocol file, or None; the ``git_commit`` is that of the work tree holding this
        file (the current directory's when None).
    backend : str
        Name of the backend (``sim`` or ``rig``).
    seed : int
        The run's seed.
    argv : list of str or None
        The command line, or None.

    Returns
    -------
    dict
        The manifest as written (plain JSON types), with ``end_time`` None; also the package version,
        host, Python and platform, and ``start_time`` (ISO 8601 UTC).
    """
    run_dir = Path(run_dir)
    manifest = {
        "run_id": run_dir.name,
        "status": "running",
        "protocol": protocol,
        "protocol_path": None if protocol_path is None else str(protocol_path),
        "backend": backend,
        "seed": seed,
        "argv": None if argv is None else list(argv),
        "benchctl_version": __version__,
        "git_commit": git_commit(protocol_path if protocol_path else None),
        "host": socket.gethostname(),
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "platform": sys.platform,
        "start_time": utc_now_iso(),
        "end_time": None,
    }
    write_manifest(run_dir, manifest)
    return jsonable(manifest)


def finish_manifest(run_dir: Path | str, status: str, **extra: Any) -> dict:
    """Set the final ``status`` (complete | aborted | failed) and ``end_time``, merge
    ``extra`` (e.g. ``reason="interrupted by Ctrl-C"``), rewrite atomically, return it.

    Parameters
    ----------
    run_dir : path-like
        The run folder; without a manifest a new one with only ``run_id`` is started.
    status : str
        ``"complete"``, ``"aborted"`` or ``"failed"``.
    **extra
        Further keys merged into the manifest before ``status`` and ``end_time`` are set.

    Returns
    -------
    dict
        The manifest as written (plain JSON types).

    Raises
    ------
    ValueError
        If ``status`` is not a final status.
    """
    if status not in FINAL_STATUSES:
        raise ValueError(f"status must be one of {', '.join(FINAL_STATUSES)}, not {status!r}")
    run_dir = Path(run_dir)
    try:
        manifest = read_manifest(run_dir)
    except FileNotFoundError:
        manifest = {"run_id": run_dir.name}
    manifest.update(extra)
    manifest["status"] = status
    manifest["end_time"] = utc_now_iso()
    write_manifest(run_dir, manifest)
    return jsonable(manifest)
