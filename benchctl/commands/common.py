"""What every ``benchctl`` command shares: the typer application, the consoles, the runs folder, and the
checks that turn bad input into exit 2 with a message naming the file, option or path.

The command modules (``benchctl.cli`` and this package's modules) import from here; none imports another.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import typer
from rich.console import Console

from benchctl.exitcodes import ExitCode

__all__ = [
    "app",
    "console",
    "err",
    "RUNS_ROOT",
    "PIPE_WIDTH",
    "bad_input",
    "check_out_dir",
    "check_out_file",
    "write_text",
    "dask_available",
    "load_protocol_or_exit",
    "resolve_run_or_exit",
]


def _stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Protocols, simulator, recording and analysis for the pneumatic vane-motor servo bench.",
    pretty_exceptions_enable=False,
    # on a pipe or in a CI log a usage error is click's one-line "Error: ..." (rich's box is 80 columns
    # of frame around it); on a terminal, rich's help and error panels
    rich_markup_mode="rich" if _stderr_is_terminal() else None,
)
#: Width of rendered tables when the output is a pipe or a file (CI logs): wide enough that no table is
#: squeezed to the 80 columns rich assumes otherwise; a table is as wide as its content.
PIPE_WIDTH = 10_000


def _make_console(stderr: bool) -> Console:
    """A console that never wraps a message (``file:line:col: ...`` stays one line) and, on a pipe,
    renders tables as wide as their content instead of cutting run ids to 80 columns."""
    stream = sys.stderr if stderr else sys.stdout
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):
        tty = False
    return Console(stderr=stderr, highlight=False, soft_wrap=True, width=None if tty else PIPE_WIDTH)


console = _make_console(stderr=False)
err = _make_console(stderr=True)

RUNS_ROOT = Path(os.environ.get("BENCHCTL_RUNS", "runs"))


def bad_input(msg: str) -> typer.Exit:
    """Print ``msg`` on stderr and return the exit for bad input, for the caller to raise.

    Parameters
    ----------
    msg : str
        The message, printed at once, as is (no rich markup) and unwrapped, so that
        ``file:line: message`` stays on one line.

    Returns
    -------
    typer.Exit
        An exit with code 2 (:attr:`ExitCode.BAD_INPUT`), used as ``raise bad_input(...)``.
    """
    err.print(msg, markup=False, soft_wrap=True)
    return typer.Exit(ExitCode.BAD_INPUT)


def check_out_dir(path: Path, option: str = "--out") -> None:
    """Exit 2 naming ``path`` if the folder cannot be created or written (before anything runs).

    Parameters
    ----------
    path : Path
        The output folder; created, with its parents, if it does not exist.
    option : str, optional
        The command-line option the message names (default ``--out``).

    Raises
    ------
    typer.Exit
        With code 2 (the message on stderr) if the folder cannot be created, or if it is not
        writable or not searchable (no write or execute permission).
    """
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise bad_input(f"{option} {path}: cannot create the folder: {e.strerror or e}")
    if not os.access(path, os.W_OK | os.X_OK):
        raise bad_input(f"{option} {path}: the folder is not writable")


def check_out_file(path: Path, option: str = "--out") -> None:
    """Exit 2 naming ``path`` if a file cannot be written there (its folder is missing or read-only).

    Parameters
    ----------
    path : Path
        The file to be written; it need not exist. Nothing is created.
    option : str, optional
        The command-line option the message names (default ``--out``).

    Raises
    ------
    typer.Exit
        With code 2 (the message on stderr) if ``path`` is a folder, its folder does not exist, the
        folder is not writable or not searchable, or ``path`` exists and is not writable.
    """
    parent = path.parent
    if path.is_dir():
        raise bad_input(f"{option} {path}: is a folder; give a file name")
    if not parent.is_dir():
        raise bad_input(f"{option} {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise bad_input(f"{option} {path}: cannot write there (permission denied)")


def write_text(path: Path, text: str, option: str = "--out") -> None:
    """Write ``text`` to the file ``path`` (UTF-8, replacing it if it exists); exit 2 naming ``path`` if it
    cannot be written.

    Parameters
    ----------
    path : Path
        The file to write; checked first with :func:`check_out_file`.
    text : str
        The whole content of the file.
    option : str, optional
        The command-line option the message names (default ``--out``).

    Raises
    ------
    typer.Exit
        With code 2 (the message on stderr) if :func:`check_out_file` refuses ``path`` or the write fails
        (an ``OSError``, e.g. a full disk).
    """
    check_out_file(path, option)
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as e:
        raise bad_input(f"{option} {path}: cannot write: {e.strerror or e}")


def dask_available() -> bool:
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        return False
    return True


def load_protocol_or_exit(path: Path, overrides: list[str]):
    """Load, override and validate a protocol file; exit 2 listing its problems if it is not valid.

    Parameters
    ----------
    path : Path
        The protocol YAML file.
    overrides : list of str
        ``KEY=VALUE`` strings as given to ``--set`` (``KEY`` a dotted path into the protocol, ``VALUE``
        parsed as YAML), applied in order before validation (see :func:`benchctl.protocol.load_protocol`).

    Returns
    -------
    benchctl.protocol.loader.LoadedProtocol
        The validated protocol: its ``model``, its ``data`` as run (defaults filled in) and its ``path``.

    Raises
    ------
    typer.Exit
        With code 2 if the protocol cannot be loaded or is not valid; every problem is printed on stderr
        first, one per line, as ``file:line:col: message`` (file ``--set`` for an override).
    """
    from benchctl.protocol import ProtocolError, load_protocol

    try:
        return load_protocol(path, overrides)
    except ProtocolError as e:
        for p in e.problems:
            err.print(str(p), markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)


def resolve_run_or_exit(run: str, runs: Path) -> Path:
    """The run folder ``run`` names; exit 2 if there is none or its manifest is damaged (naming the file).

    Parameters
    ----------
    run : str
        A run folder path, an ``.mcap`` file in one, a run id under ``runs`` (or a unique prefix of one), or
        ``latest`` (see :func:`analysis.runs.resolve_run`).
    runs : Path
        The folder holding the run folders (``--runs``).

    Returns
    -------
    Path
        The run folder.

    Raises
    ------
    typer.Exit
        With code 2 (the message on stderr) if nothing matches, a prefix is ambiguous, there is no run for
        ``latest``, or the folder's manifest is damaged or its ``run.mcap`` is not an MCAP file (the message
        names the file; a ``run.mcap`` cut short is readable, not a problem).
    """
    from analysis.runs import RunNotFound, resolve_run, run_problem

    try:
        d = resolve_run(run, runs)
    except RunNotFound as e:
        raise bad_input(str(e))
    problem = run_problem(d)
    if problem is not None:
        raise bad_input(problem)
    return d
