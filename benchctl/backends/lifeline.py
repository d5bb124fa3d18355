"""Helper processes end with the process that started them, however it ends.

A pool worker, a Dask worker of a local cluster or the PLC emulator started by a
test has no use once its parent is gone, and a parent killed with SIGKILL cannot
stop them: they would run on, orphaned to PID 1, holding memory and the parent's
pipes. :func:`exit_with_parent` (called in the helper) makes the kernel send the
helper a signal when its parent dies (Linux ``prctl(PR_SET_PDEATHSIG)`` through
ctypes), and starts a thread that also checks every :data:`POLL_S` that the parent
is still alive (other systems, and a parent that died before the call).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading

__all__ = ["exit_with_parent", "POLL_S"]

POLL_S = 0.5
"""Period of the parent-liveness check [s]: with the parent-death signal missing, a helper ends within this."""
_PR_SET_PDEATHSIG = 1
_started = False


def _set_pdeathsig(sig: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else (the pid was reused)
        return False
    return True


def _watch(parent_pid: int, sig: int) -> None:
    ev = threading.Event()
    while not ev.wait(POLL_S):
        if not _alive(parent_pid):
            _end(sig)


def _end(sig: int) -> None:
    try:
        os.kill(os.getpid(), sig)
    finally:
        os._exit(128 + int(sig))


def exit_with_parent(parent_pid: int, sig: int = signal.SIGKILL) -> None:
    """End this process with signal ``sig`` when the process ``parent_pid`` (its parent) dies.

    Call it first thing in the helper process, with the parent's pid as the parent knew it
    (``os.getpid()`` there), so that a parent that died before this call is noticed too. The
    process that forked the helper may be a fork server rather than ``parent_pid``: the signal
    then comes when the fork server ends (it ends with its parent), the check watches ``parent_pid``.

    Parameters
    ----------
    parent_pid : int
        Pid of the process whose end ends this one. A pid that exists but cannot be signalled
        (owned by another user: reused) counts as gone.
    sig : int, optional
        Signal this process sends itself; default ``SIGKILL``. If the process survives it, it exits
        with status ``128 + sig``.

    Notes
    -----
    Does not return when ``parent_pid`` is already gone. The checking thread is started once per
    process: a later call sets the parent-death signal and checks its ``parent_pid`` once, while the
    thread keeps watching the first call's ``parent_pid`` with the first call's ``sig``.
    """
    global _started
    _set_pdeathsig(sig)
    if not _alive(parent_pid):  # the parent is already gone
        _end(sig)
    if not _started:
        _started = True
        threading.Thread(target=_watch, args=(parent_pid, sig), name="benchctl-lifeline", daemon=True).start()
