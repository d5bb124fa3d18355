"""A recorder killed with SIGKILL mid-run loses at most the last ~second of samples."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from analysis.runs import load_run, read_samples

ROOT = Path(__file__).resolve().parents[1]

CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    from benchctl.recording import Recorder
    path, rate, block = sys.argv[1], 1000, 100
    with Recorder(path, flush_interval_s=0.5) as rec:
        n = 0
        t0 = time.monotonic()
        while True:
            t = (n + np.arange(block)) / rate
            rec.write_samples(0, {"t": t, "phi": t * 2.0, "u_prop": np.full(block, 5.0)})
            n += block
            print(n, flush=True)
            time.sleep(max(0.0, t0 + n / rate - time.monotonic()))
""")


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_sigkill_loses_at_most_the_last_second(tmp_path):
    path = tmp_path / "run.mcap"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True, env=env, cwd=str(ROOT)
    )
    counts: list[tuple[float, int]] = []
    try:
        deadline = time.monotonic() + 20.0
        first = None
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            now = time.monotonic()
            counts.append((now, int(line)))
            first = first or now
            if now - first >= 2.5:  # ~2.5 s of real-time recording
                break
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert counts, "child produced no output"
    kill_time, written = counts[-1]
    # what the child had written >= 1 s before the kill must all be there
    must_have = max((n for t, n in counts if t <= kill_time - 1.0), default=0)
    assert must_have >= 1000

    df = read_samples(path)
    run = load_run(tmp_path)
    assert run.recovered  # killed: no summary/footer
    assert must_have <= len(df) <= written
    np.testing.assert_array_equal(df["t"].to_numpy(), np.arange(len(df)) / 1000)
    np.testing.assert_array_equal(df["phi"].to_numpy(), np.arange(len(df)) / 1000 * 2.0)


# ---------------------------------------------------------------- a whole run killed at random times
RUN_CHILD = textwrap.dedent("""
    import os, sys, time
    import benchctl.backends.sim as bs
    from benchctl import experiments
    from benchctl.protocol import load_protocol
    from benchctl.runner import execute

    log_path, runs = sys.argv[1], sys.argv[2]
    simulate = bs.simulate_trials

    def logged(setup, ctrl, trials, *a, **k):
        # the worker processes are forked from here: they run this too, and note when a batch's
        # samples are complete (before they are encoded and handed back)
        yield from simulate(setup, ctrl, trials, *a, **k)
        with open(log_path, "a") as f:
            f.write(" ".join(str(t.index) for t in trials) + f" {time.time()!r}\\n")

    bs.simulate_trials = logged
    m = load_protocol("protocols/positioning_5m.yaml", ["trials.count=60", "trials.timeout_s=4",
                                                        "positioning.within_s=4"]).model
    plan = experiments.get(m.experiment).plan(m)
    started = []

    def progress(dt):
        if not started:
            started.append(1)
            print("running", flush=True)

    print("start", flush=True)
    execute(plan, protocol=m.model_dump(mode="json"), protocol_path=None,
            backend=bs.SimBackend(workers=2, batch_size=4), runs_root=runs, progress=progress)
    print("done", flush=True)
""")


def _kill_run_at(tmp_path: Path, delay_s: float) -> dict:
    from test_no_orphans import _alive, _descendants

    log, runs = tmp_path / "done.log", tmp_path / "runs"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-c", RUN_CHILD, str(log), str(runs)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        cwd=str(ROOT),
    )
    try:
        assert proc.stdout.readline().strip() == "start"
        # the delay counts from the first samples ("running"), not from the start: compiling the kernel
        # into a cold numba cache takes from seconds to a minute, depending on what else the machine runs
        assert proc.stdout.readline().strip() == "running", "the run ended before its first samples"
        helpers: set[int] = set()
        t_end = time.monotonic() + delay_s
        while time.monotonic() < t_end and proc.poll() is None:
            helpers |= _descendants(proc.pid)
            time.sleep(0.02)
        helpers |= _descendants(proc.pid)
        kill_time = time.time()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    t_dead = time.monotonic() + 2.0
    while time.monotonic() < t_dead and _alive(helpers):
        time.sleep(0.05)
    left = _alive(helpers)
    for p in left:
        os.kill(p, signal.SIGKILL)
    done = {}
    for line in log.read_text().splitlines() if log.exists() else []:
        *idx, t = line.split()
        for i in idx:
            done[int(i)] = float(t)
    (run_dir,) = list(runs.iterdir())
    df = read_samples(run_dir)
    counts = df.groupby("trial").size().to_dict() if len(df) else {}
    return {
        "killed": proc.returncode == -signal.SIGKILL,
        "left": left,
        "helpers": helpers,
        "must": sorted(i for i, t in done.items() if t < kill_time - 1.0),
        "counts": counts,
        "pid": proc.pid,
    }


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_kill_9_at_random_times_keeps_every_finished_trial_and_leaves_no_process_or_file(tmp_path):
    """A trial whose samples were complete in a worker more than 1 s before the kill is in run.mcap,
    whole; the workers die with the parent; no spill file or directory of the run is left.
    BENCHCTL_KILL_RUNS=N kills N runs instead of 3."""
    import tempfile

    from benchctl.backends.sim import SPILL_PREFIX, remove_stale_spill_directories

    rng = np.random.default_rng()
    n_runs = int(os.environ.get("BENCHCTL_KILL_RUNS", "3"))
    kept, late = 0, 0.0
    for k in range(n_runs + 3):
        if k >= n_runs and kept:
            break
        delay = float(rng.uniform(1.5, 6.0)) + late
        r = _kill_run_at(tmp_path / f"run{k}", delay)
        if not r["killed"]:
            late = 0.0
            continue  # the run finished first
        assert r["helpers"], "the run had no worker processes"
        assert not r["left"], f"workers alive 2 s after the kill at {delay:.2f} s: {r['left']}"
        for i in r["must"]:
            assert r["counts"].get(i) == 4000, (
                f"trial {i} finished > 1 s before the kill at {delay:.2f} s, "
                f"has {r['counts'].get(i, 0)} of 4000 samples"
            )
        kept += len(r["must"])
        late = 0.0 if r["must"] else late + 4.0  # a loaded machine: kill a later one next
        remove_stale_spill_directories()  # what the next run does first
        for base in ("/dev/shm", tempfile.gettempdir()):
            if os.path.isdir(base):
                assert not [n for n in os.listdir(base) if n.startswith(f"{SPILL_PREFIX}{r['pid']}-")]
    assert kept > 0, "no kill came late enough for a finished trial"


def test_stale_spill_directories_of_dead_runs_are_removed_and_live_ones_kept(tmp_path):
    from benchctl.backends.sim import SPILL_PREFIX, remove_stale_spill_directories

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    stale = tmp_path / f"{SPILL_PREFIX}{dead}-abc"
    live = tmp_path / f"{SPILL_PREFIX}{os.getpid()}-def"
    other = tmp_path / "benchctl-something-else"
    for d in (stale, live, other):
        d.mkdir()
        (d / "x.npy").write_bytes(b"0" * 10)
    assert remove_stale_spill_directories([str(tmp_path)]) == [str(stale)]
    assert not stale.exists() and live.exists() and other.exists()


def test_a_new_simulator_run_removes_the_spill_directories_a_killed_run_left(tmp_path):
    import tempfile

    from benchctl import experiments
    from benchctl.backends.sim import SPILL_PREFIX, SimBackend
    from benchctl.protocol import load_protocol

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    stale = Path(tempfile.gettempdir()) / f"{SPILL_PREFIX}{dead}-left"
    stale.mkdir(exist_ok=True)
    (stale / "batch.npy").write_bytes(b"0" * 100)
    m = load_protocol("protocols/positioning_0.7m.yaml", ["trials.count=1"]).model
    SimBackend(workers=2).configure(experiments.get(m.experiment).plan(m).setup)
    assert not stale.exists()
