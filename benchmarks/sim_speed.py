"""Simulator speed: the compiled kernel against the solve_ivp reference (issues 2 and 8).

A script, not a test. In one run it measures

1. the real-time factor (bench seconds of trials per wall second) of ``--trials``
   trials × ``--timeout`` s of the 5 m positioning campaign
   (``protocols/positioning_5m.yaml``) through :class:`benchctl.backends.sim.SimBackend`
   with a dummy sink, in one process (``realtime_factor_single``) and with
   ``--workers`` processes (``realtime_factor``, aggregate over all cores);
   the wall time includes each trial's priming, which is not bench time of
   the trial;
2. the real-time factor of :class:`benchctl.sim.reference.ReferenceSimulator`
   (plain ``scipy.integrate.solve_ivp`` on the same equations) on the first
   ``--ref-trials`` trials, run trial by trial through the same controller code,
   and the ratio of the two (``speedup_vs_solve_ivp`` uses the single-process
   kernel figure, so it compares integrators, not core counts);
3. the agreement of the final angles of kernel and reference on those trials
   (issue 8 asks for 0.05°).

The last line is JSON. ``--quick`` runs a small version (20 trials × 2 s, one
reference trial of 0.5 s).

    python benchmarks/sim_speed.py [--quick] [--trials 1000] [--workers 2]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchctl import experiments  # noqa: E402
from benchctl.backends.sim import SimBackend, simulate_trials  # noqa: E402
from benchctl.protocol import load_protocol  # noqa: E402
from benchctl.sim import Simulator  # noqa: E402
from benchctl.sim.reference import ReferenceSimulator  # noqa: E402


def counting(cls):
    """``cls`` that counts the trial-milliseconds it is stepped (priming included)."""
    class Counting(cls):
        ms = 0

        def step(self, *a, **k):
            Counting.ms += self.n
            return super().step(*a, **k)
    return Counting


class NullSink:
    def __init__(self):
        self.final = {}

    def samples(self, trial, samples, t_offset_s):
        self.final[trial] = float(samples["phi"][-1])

    def event(self, *a, **k):
        pass


def campaign(trials: int, timeout: float):
    within = min(10.0, timeout)
    m = load_protocol(ROOT / "protocols" / "positioning_5m.yaml",
                      [f"trials.count={trials}", f"trials.timeout_s={timeout}",
                       f"positioning.within_s={within}"]).model
    return experiments.get(m.experiment).plan(m)


def kernel_rtf(plan, workers: int, executor: str = "local", batch_size: int = 10):
    bk = SimBackend(workers=workers, executor=executor, batch_size=batch_size)
    bk.configure(plan.setup)
    sink = NullSink()
    step = plan.steps[0]
    t0, c0 = time.perf_counter(), _cpu()
    bk.run_closed_loop(step, sink, lambda dt: None)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    bench = sum(t.timeout_s for t in step.trials)
    return bench / wall, wall, sink.final, bench / cpu


def _cpu():
    """CPU seconds of this process and its finished children (local worker processes)."""
    import resource

    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small version (20 trials x 2 s, 1 reference trial of 0.5 s)")
    ap.add_argument("--trials", type=int, default=None, help="kernel trials (default 100)")
    ap.add_argument("--timeout", type=float, default=None, help="bench seconds per trial (default 10)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes for the all-cores figure")
    ap.add_argument("--executor", default="local", choices=("local", "dask"))
    ap.add_argument("--batch-size", type=int, default=10)
    ap.add_argument("--ref-trials", type=int, default=None, help="reference trials (default 2)")
    ap.add_argument("--ref-timeout", type=float, default=None, help="bench seconds per reference trial (default 4; --quick 0.5)")
    a = ap.parse_args(argv)
    trials = a.trials or (20 if a.quick else 100)
    timeout = a.timeout or (2.0 if a.quick else 10.0)
    ref_trials = a.ref_trials or (1 if a.quick else 2)
    ref_timeout = a.ref_timeout or (0.5 if a.quick else min(4.0, timeout))

    plan = campaign(trials, timeout)
    # JIT warm-up (compiled kernel cached on disk; first call still loads it)
    warm = campaign(1, 0.05)
    list(simulate_trials(warm.setup, warm.steps[0].controller, warm.steps[0].trials))

    print(f"kernel: {trials} trials x {timeout:g} s of positioning_5m", flush=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"  (load average {load:.2f} on {os.cpu_count()} cores: wall-clock figures suffer when the machine is shared;"
          " the *_cpu figures are per CPU second)", flush=True)
    rtf1, wall1, final1, cpu1 = kernel_rtf(plan, 1, batch_size=a.batch_size)
    print(f"  single process: {wall1:8.2f} s wall  ->  {rtf1:8.2f}x real time ({cpu1:.2f}x per CPU second)", flush=True)
    rtfn, walln, finaln, cpun = kernel_rtf(plan, a.workers, a.executor, batch_size=a.batch_size)
    print(f"  {a.workers} workers ({a.executor}): {walln:8.2f} s wall  ->  {rtfn:8.2f}x real time "
          f"({cpun:.2f}x per CPU second, local workers only)", flush=True)
    same = all(final1[i] == finaln[i] for i in final1)
    print(f"  final angles identical single vs {a.workers} workers: {same}", flush=True)

    # reference, trial by trial, on the first trials of the same campaign
    rplan = campaign(trials, ref_timeout) if ref_timeout != timeout else plan
    rtrials = rplan.steps[0].trials[:ref_trials]
    ctrl = rplan.steps[0].controller
    print(f"reference (solve_ivp BDF): {ref_trials} trial(s) x {ref_timeout:g} s", flush=True)
    fin_ref, fin_ker = {}, {}
    RefC, KerC = counting(ReferenceSimulator), counting(Simulator)
    t0, c0 = time.perf_counter(), _cpu()
    for t in rtrials:
        for idx, s in simulate_trials(rplan.setup, ctrl, [t], sim_factory=RefC):
            fin_ref[idx] = float(s["phi"][-1])
    wall_ref, cpu_ref = time.perf_counter() - t0, _cpu() - c0
    t0, c0 = time.perf_counter(), _cpu()
    for t in rtrials:
        for idx, s in simulate_trials(rplan.setup, ctrl, [t], sim_factory=KerC):
            fin_ker[idx] = float(s["phi"][-1])
    wall_ker, cpu_ker = time.perf_counter() - t0, _cpu() - c0
    rtf_ref = ref_trials * ref_timeout / wall_ref
    # per simulated millisecond, priming included (the same trials, one at a time, both integrators)
    sim_rtf_ref = RefC.ms * 1e-3 / wall_ref
    sim_rtf_ker = KerC.ms * 1e-3 / wall_ker
    cpu_rtf_ref = RefC.ms * 1e-3 / cpu_ref
    cpu_rtf_ker = KerC.ms * 1e-3 / cpu_ker
    priming_share = 1.0 - ref_trials * ref_timeout / (KerC.ms * 1e-3)
    diffs = [abs(math.degrees(fin_ker[i] - fin_ref[i])) for i in fin_ref]
    print(f"  {wall_ref:8.2f} s wall  ->  {rtf_ref:8.4f}x real time", flush=True)
    for i in fin_ref:
        print(f"  trial {i}: final angle kernel {math.degrees(fin_ker[i]):10.3f} deg, reference "
              f"{math.degrees(fin_ref[i]):10.3f} deg (encoder readings), diff {diffs[list(fin_ref).index(i)]:.3f} deg")
    speedup = rtf1 / rtf_ref
    print(f"  per simulated second incl. priming, same trials one at a time: reference {sim_rtf_ref:.4f}x, "
          f"kernel {sim_rtf_ker:.2f}x -> {sim_rtf_ker / sim_rtf_ref:.0f}x; per CPU second: reference "
          f"{cpu_rtf_ref:.4f}x, kernel {cpu_rtf_ker:.2f}x -> {cpu_rtf_ker / cpu_rtf_ref:.0f}x "
          f"(priming is {100 * priming_share:.0f} % of these trials' simulated time)", flush=True)
    print(f"speed-up of the kernel (campaign, one process) over solve_ivp: {speedup:.0f}x", flush=True)
    out = {
        "realtime_factor": rtfn,
        "realtime_factor_single": rtf1,
        "reference_realtime_factor": rtf_ref,
        "speedup_vs_solve_ivp": speedup,
        "speedup_vs_solve_ivp_same_trials": sim_rtf_ker / sim_rtf_ref,
        "speedup_vs_solve_ivp_cpu": cpu_rtf_ker / cpu_rtf_ref,
        "realtime_factor_single_cpu": cpu1,
        "realtime_factor_cpu": cpun,
        "reference_realtime_factor_cpu": cpu_rtf_ref,
        "load_average": load,
        "final_angle_max_diff_deg": max(diffs) if diffs else None,
        "final_angle_tolerance_deg": 0.05,
        "final_angles_identical_across_workers": same,
        "trials": trials,
        "timeout_s": timeout,
        "reference_trials": ref_trials,
        "reference_timeout_s": ref_timeout,
        "cores": os.cpu_count(),
        "workers": a.workers,
        "executor": a.executor,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
