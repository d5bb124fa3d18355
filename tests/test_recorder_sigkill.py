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
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE,
                            text=True, env=env, cwd=str(ROOT))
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
