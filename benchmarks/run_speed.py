"""End-to-end speed of ``benchctl run`` against the simulator kernel alone, on the main job.

A script, not a test. In one process tree it measures, for the trials of
``--protocol`` (default ``protocols/positioning_5m.yaml``: 200 trials × 15 s):

1. **kernel only**: the trials through :class:`benchctl.backends.sim.SimBackend`
   with ``--workers`` processes and a sink that drops the samples (no recording,
   no analysis) — the pace the simulator sets;
2. **end to end**: ``benchctl run PROTOCOL --quiet`` as a user types it, in a
   fresh interpreter (start-up and imports, simulation, recording ``run.mcap``,
   analysis, figures), after one small warm-up run so the numba cache is warm;
3. their **ratio**, the real-time factor of each (bench seconds of trials per
   wall second), the size of ``run.mcap`` per sample, and how long
   :func:`analysis.runs.load_run` takes on it.

Each figure is the best of ``--repeat`` runs. On a shared machine wall time
says little (the load average is printed): the CPU seconds of each process tree
(this process and its workers, ``benchctl run`` and its workers; from
``getrusage``) are printed beside it, and their ratio too. The last line is JSON.

    python benchmarks/run_speed.py [--trials 200] [--workers 2] [--repeat 1] [--profile out.svg]

``--profile FILE`` samples the end-to-end run with py-spy (``pip install py-spy``), its
worker processes included, and writes a flame graph (``.svg``) or a speedscope file (``.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchctl import experiments  # noqa: E402
from benchctl.backends.sim import SimBackend  # noqa: E402
from benchctl.protocol import load_protocol  # noqa: E402

BENCHCTL = [sys.executable, "-c", "from benchctl.cli import main; main()"]


class DropSink:
    """A sink that keeps nothing (it counts the samples)."""

    def __init__(self):
        self.count = 0

    def samples(self, trial, samples, t_offset_s):
        self.count += len(samples["t"])

    def event(self, *a, **k):
        pass


def _cpu() -> float:
    """CPU seconds of this process and of its waited-for descendants."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def kernel_only(protocol: str, overrides: list[str], workers: int) -> tuple[float, int, float, float]:
    m = load_protocol(protocol, overrides).model
    plan = experiments.get(m.experiment).plan(m)
    bench_s = plan.simulated_seconds()
    bk = SimBackend(workers=workers)
    bk.configure(plan.setup)
    sink = DropSink()
    c0, t0 = _cpu(), time.perf_counter()
    for step in plan.steps:
        bk.run_closed_loop(step, sink, lambda dt: None)
    return time.perf_counter() - t0, sink.count, bench_s, _cpu() - c0


def end_to_end(protocol: str, overrides: list[str], workers: int, out: Path, profile: str | None = None):
    cmd = BENCHCTL + ["run", protocol, "--quiet", "--out", str(out), "--workers", str(workers)]
    for o in overrides:
        cmd += ["--set", o]
    if profile:
        fmt = "speedscope" if profile.endswith(".json") else "flamegraph"
        cmd = ["py-spy", "record", "--subprocesses", "--rate", "50", "--format", fmt, "-o", profile, "--"] + cmd
    c0, t0 = _cpu(), time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    if proc.returncode not in (0, 1):
        raise SystemExit(f"benchctl run exited {proc.returncode}:\n{proc.stderr[-3000:]}")
    runs = sorted(d for d in out.iterdir() if d.is_dir())
    return wall, runs[-1], cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--protocol", default="protocols/positioning_5m.yaml")
    ap.add_argument("--trials", type=int, default=None, help="trials.count override (default: the protocol's)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--repeat", type=int, default=1, help="runs of each kind; the best is reported")
    ap.add_argument("--profile", default=None, help="py-spy output file for one more end-to-end run")
    a = ap.parse_args()
    overrides = [f"trials.count={a.trials}"] if a.trials else []
    tmp = Path(tempfile.mkdtemp(prefix="benchctl-run-speed-"))
    try:
        print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores", flush=True)
        end_to_end(
            a.protocol, ["trials.count=2", "trials.timeout_s=1", "positioning.within_s=1"], a.workers, tmp / "warm"
        )  # numba cache, imports in the page cache
        k_walls, e_walls, k_cpus, e_cpus = [], [], [], []
        for _ in range(a.repeat):
            wall, n, bench_s, cpu = kernel_only(a.protocol, overrides, a.workers)
            k_walls.append(wall)
            k_cpus.append(cpu)
            print(
                f"kernel only: {wall:7.2f} s wall  ({bench_s / wall:6.1f}x real time, {n} samples), {cpu:7.2f} CPU s",
                flush=True,
            )
            out = tmp / f"e2e{len(e_walls)}"
            wall, run_dir, cpu = end_to_end(a.protocol, overrides, a.workers, out)
            e_walls.append(wall)
            e_cpus.append(cpu)
            print(
                f"end to end : {wall:7.2f} s wall  ({bench_s / wall:6.1f}x real time), {cpu:7.2f} CPU s "
                f"(load average {os.getloadavg()[0]:.2f})",
                flush=True,
            )
        from analysis.runs import load_run

        mcap = run_dir / "run.mcap"
        t0 = time.perf_counter()
        run = load_run(run_dir)
        t_load = time.perf_counter() - t0
        size = mcap.stat().st_size
        nsamp = len(run.samples)
        k, e = min(k_walls), min(e_walls)
        kc, ec = min(k_cpus), min(e_cpus)
        print(
            f"run.mcap: {size / 1e6:.1f} MB, {size / max(nsamp, 1):.1f} bytes per sample; load_run {t_load:.2f} s",
            flush=True,
        )
        print(
            f"end to end / kernel only: {e / k:.2f} wall, {ec / kc:.2f} CPU  "
            f"(goal <= 1.5; end to end goal >= 250x real time)",
            flush=True,
        )
        if a.profile:
            end_to_end(a.protocol, overrides, a.workers, tmp / "profile", a.profile)
            print(f"profile written to {a.profile}", flush=True)
        print(
            json.dumps(
                {
                    "protocol": a.protocol,
                    "bench_s": bench_s,
                    "workers": a.workers,
                    "samples": nsamp,
                    "kernel_only_s": round(k, 3),
                    "end_to_end_s": round(e, 3),
                    "ratio": round(e / k, 3),
                    "kernel_only_cpu_s": round(kc, 2),
                    "end_to_end_cpu_s": round(ec, 2),
                    "cpu_ratio": round(ec / kc, 3),
                    "realtime_kernel": round(bench_s / k, 1),
                    "realtime_end_to_end": round(bench_s / e, 1),
                    "mcap_bytes": size,
                    "mcap_bytes_per_sample": round(size / max(nsamp, 1), 2),
                    "load_run_s": round(t_load, 3),
                    "load_average": round(os.getloadavg()[0], 2),
                }
            )
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
