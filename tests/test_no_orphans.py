"""Helper processes die with the process that started them, also when it is killed with SIGKILL:
pool workers, a Dask LocalCluster's workers and the PLC emulator started by a harness.

Each test starts a parent in a fresh interpreter, waits until its helpers run, kills the
parent with SIGKILL and looks for every process that descended from it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DEADLINE_S = 2.0  # a helper must be gone this long after its parent's death

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

HELPER = textwrap.dedent("""
    import os, time
    def work(path, i):
        open(os.path.join(path, str(os.getpid())), "w").close()
        time.sleep(120)
        return i
""")


def _children() -> dict[int, int]:
    """pid -> parent pid of every live (non-zombie) process."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        rest = stat[stat.rindex(")") + 2 :].split()
        if rest[0] != "Z":
            out[int(d)] = int(rest[1])
    return out


def _descendants(pid: int) -> set[int]:
    ppid = _children()
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        for c, pp in ppid.items():
            if pp == p and c not in found:
                found.add(c)
                todo.append(c)
    return found


def _alive(pids) -> set[int]:
    live = _children()
    return {p for p in pids if p in live}


def _kill_parent_and_watch(proc: subprocess.Popen, helpers: set[int]) -> set[int]:
    """SIGKILL the parent; return the helpers still alive ``DEADLINE_S`` later."""
    assert helpers and _alive(helpers) == helpers
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    t_end = time.monotonic() + DEADLINE_S
    while time.monotonic() < t_end and _alive(helpers):
        time.sleep(0.05)
    left = _alive(helpers)
    for p in left:  # do not leave them behind for the next test
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return left


def _start(tmp_path: Path, code: str, env_extra=None) -> subprocess.Popen:
    (tmp_path / "helper_mod.py").write_text(HELPER)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT), os.environ.get("PYTHONPATH", "")]))
    env.update(env_extra or {})
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code), str(tmp_path)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )


def _wait_for_files(d: Path, n: int, proc, timeout_s: float = 60.0) -> set[int]:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        pids = {int(p.name) for p in d.iterdir() if p.name.isdigit()}
        if len(pids) >= n:
            return pids
        assert proc.poll() is None, "parent exited early"
        time.sleep(0.05)
    raise AssertionError("helpers did not start")


def test_pool_workers_end_when_their_parent_is_killed(tmp_path):
    proc = _start(
        tmp_path,
        """
        import sys
        from benchctl.backends.executors import make_executor
        from helper_mod import work
        for _ in make_executor("local", 2).map(work, [(sys.argv[1], 0), (sys.argv[1], 1)]):
            pass
    """,
    )
    try:
        workers = _wait_for_files(tmp_path, 2, proc)
        helpers = _descendants(proc.pid)
        assert workers <= helpers
        assert not _kill_parent_and_watch(proc, helpers)
    finally:
        if proc.poll() is None:
            proc.kill()


def test_dask_localcluster_workers_end_when_their_parent_is_killed(tmp_path):
    pytest.importorskip("distributed")
    proc = _start(
        tmp_path,
        """
        import sys
        from benchctl.backends.executors import make_executor
        from helper_mod import work
        for _ in make_executor("dask", 2).map(work, [(sys.argv[1], 0), (sys.argv[1], 1)]):
            pass
    """,
        {"DASK_SCHEDULER_ADDRESS": ""},
    )
    try:
        workers = _wait_for_files(tmp_path, 2, proc)
        time.sleep(0.2)
        helpers = _descendants(proc.pid)
        assert workers <= helpers
        assert not _kill_parent_and_watch(proc, helpers)
    finally:
        if proc.poll() is None:
            proc.kill()


def test_plc_emulator_started_with_exit_with_parent_ends_with_its_parent(tmp_path):
    proc = _start(
        tmp_path,
        """
        import socket, subprocess, sys, time
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        emu = subprocess.Popen([sys.executable, "-c", "from benchctl.cli import main; main()", "emulate-plc",
                                "--port", str(port), "--exit-with-parent"], stderr=subprocess.PIPE, text=True)
        emu.stderr.readline()  # "emulated PLC on ..." once it serves
        print(emu.pid, flush=True)
        time.sleep(120)
    """,
    )
    try:
        line = proc.stdout.readline()
        assert line.strip().isdigit(), "emulator did not start"
        helpers = _descendants(proc.pid)
        assert int(line) in helpers
        assert not _kill_parent_and_watch(proc, helpers)
    finally:
        if proc.poll() is None:
            proc.kill()
