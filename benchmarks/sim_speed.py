"""Simulator speed and accuracy: the compiled kernel against the solve_ivp reference (``docs/simulator.md``).

A script, not a test. In one run it measures

1. **Campaign speed**: the real-time factor (bench seconds of trials per wall
   second) of ``--trials`` trials × ``--timeout`` s of the 5 m positioning
   campaign (``protocols/positioning_5m.yaml``) through
   :class:`benchctl.backends.sim.SimBackend` with a dummy sink, in one process
   (``realtime_factor_single``) and with ``--workers`` processes
   (``realtime_factor``, aggregate over all cores). The wall time includes each
   trial's priming, which is not bench time of the trial. ``*_cpu`` figures
   divide by CPU seconds instead (robust to a shared machine).
2. **Against the reference** (:class:`benchctl.sim.reference.ReferenceSimulator`,
   plain ``scipy.integrate.solve_ivp`` on the same equations), on the first
   ``--ref-trials`` trials, each primed once by the kernel and then continued
   from that same state by

   a. the kernel and the reference in closed loop (same controller, same
      sensor-noise seeds): speed ratio and final encoder angles;
   b. the kernel in closed loop from the same state with the shaft angle moved
      by ``--perturb-rad`` (1e-9 rad): the *conditioning floor* of (a) — how far
      final angles move when nothing but a rounding-level difference separates
      two runs (the closed loop quantises the angle to encoder counts and takes
      discrete decisions on them, so any difference can end a count apart);
   c. the reference driven open loop by the command sequence the kernel's
      controller produced in (a): the integration error itself, as the largest
      and the final difference of the true shaft angle, with no feedback to
      hide or amplify it; and the same commands through the kernel at other
      sub-step counts (``--substeps``, the held-shaft step control scaled alike), to show the error
      against the cost; and at the default count with every period at that count (no step control).

The last line is JSON. ``--quick`` runs a small version (20 trials × 2 s, one
reference trial of 0.5 s). The reference runs in ``--workers`` processes.

    python benchmarks/sim_speed.py [--quick] [--trials 1000] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchctl import experiments  # noqa: E402
from benchctl.backends.sim import SimBackend, prime, priming_pressure, Priming, simulate_trials  # noqa: E402
from benchctl.protocol import load_protocol  # noqa: E402
from benchctl.sim import SimParams, Simulator, fill_commands  # noqa: E402
from benchctl.sim import model as _m  # noqa: E402
from benchctl.sim.reference import ReferenceSimulator  # noqa: E402

PERTURB_RAD = 1e-9
"""Shaft-angle perturbation of the conditioning-floor run [rad] (far below the encoder's 3.1e-3 rad)."""


class NullSink:
    def __init__(self):
        self.final = {}

    def samples(self, trial, samples, t_offset_s):
        self.final[trial] = float(samples["phi"][-1])

    def event(self, *a, **k):
        pass


def campaign(trials: int, timeout: float):
    within = min(10.0, timeout)
    m = load_protocol(
        ROOT / "protocols" / "positioning_5m.yaml",
        [f"trials.count={trials}", f"trials.timeout_s={timeout}", f"positioning.within_s={within}"],
    ).model
    return experiments.get(m.experiment).plan(m)


def kernel_rtf(plan, workers: int, executor: str = "local", batch_size: int | None = None):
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


# ------------------------------------------------------------------ kernel vs reference
class Recording:
    """Wraps a simulator; records every command row it is stepped with."""

    def __init__(self, sim):
        self.sim = sim
        self.cmds = []

    def __getattr__(self, name):
        return getattr(self.sim, name)

    def step(self, dir, u_prop, brake=None, torque_ext=None, phi_drive=None):
        self.cmds.append(
            fill_commands(np.zeros((self.sim.n, _m.N_CMD)), dir, u_prop, brake, torque_ext, phi_drive).copy()
        )
        return self.sim.step(dir, u_prop, brake, torque_ext, phi_drive)


def primed_state(setup, trial, params=None) -> np.ndarray:
    """The kernel's primed bench for ``trial`` (one state row), as the campaign primes it."""
    sim = Simulator(setup, 1, params)
    sgn = np.array([1 if (trial.move_rad or 0.0) >= 0 else -1])
    sim.reset(np.array([trial.phi0_rad or 0.0]), p_init=priming_pressure(setup, Priming()), dir0=sgn)
    prime(sim, sgn)
    return sim.X[0].copy()


def closed_loop_from(setup, ctrl, trial, X0, kind: str):
    """One closed-loop trial continued from state ``X0`` by the kernel or the reference.

    Returns (final encoder angle, final true angle, commands [n_ms, N_CMD], CPU seconds).
    """
    if kind == "reference":
        core = ReferenceSimulator(setup, 1)
        core.load_kernel_state(X0)
    else:
        core = Simulator(setup, 1)
        core.X[0] = X0
        if kind == "perturbed":
            core.X[0, _m.S_PHI] += PERTURB_RAD
            core.X[0, _m.S_PHIW] += PERTURB_RAD
    sim = Recording(core)
    c0 = time.process_time()
    last = None
    gen = simulate_trials(setup, ctrl, [trial], carry=sim)
    for _idx, s in gen:
        last = s
    cpu = time.process_time() - c0
    return float(last["phi"][-1]), float(core.signals()["phi_true"][0]), np.array([c[0] for c in sim.cmds]), cpu


def scaled_params(substeps: int, step_control: bool = True) -> SimParams:
    """The simulator at ``substeps`` per period, the speed limit on a step scaled alike, and the sub-steps of a
    calm held period (``calm_omega_dt``) scaled alike for finer steps (for coarser ones the default's: a
    calm step must stay stable); ``step_control=False`` takes every period at ``substeps``."""
    d = SimParams()
    r = d.min_substeps / substeps
    return SimParams(
        min_substeps=substeps,
        max_step_deg=d.max_step_deg * r,
        calm_omega_dt=d.calm_omega_dt * min(1.0, r),
        calm_dp_pa=d.calm_dp_pa if step_control else 0.0,
    )


def replay(setup, X0, cmds, kind: str, params: SimParams | None = None):
    """True shaft angle after each period when ``cmds`` are applied open loop from ``X0``; CPU seconds."""
    if kind == "reference":
        sim = ReferenceSimulator(setup, 1)
        sim.load_kernel_state(X0)
    else:
        sim = Simulator(setup, 1, params)
        sim.X[0] = X0
    phi = np.empty(len(cmds))
    c0 = time.process_time()
    for k, c in enumerate(cmds):
        out = sim.step(np.array([c[_m.C_DIR]]), np.array([c[_m.C_U]]), np.array([c[_m.C_BRAKE]]))
        phi[k] = out["phi_true"][0]
    return phi, time.process_time() - c0


def _reference_job(args):
    setup, ctrl, trial, X0, cmds = args
    cl = closed_loop_from(setup, ctrl, trial, X0, "reference")
    ol = replay(setup, X0, cmds, "reference")
    return cl, ol


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small version (20 trials x 2 s, 1 reference trial of 0.5 s)")
    ap.add_argument("--trials", type=int, default=None, help="kernel trials (default 1000)")
    ap.add_argument("--timeout", type=float, default=None, help="bench seconds per trial (default 10)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes for the all-cores figure")
    ap.add_argument("--executor", default="local", choices=("local", "dask"))
    ap.add_argument(
        "--batch-size", type=int, default=None, help="trials per batch (default: SimBackend's automatic size)"
    )
    ap.add_argument("--ref-trials", type=int, default=None, help="reference trials (default 2)")
    ap.add_argument(
        "--ref-timeout", type=float, default=None, help="bench seconds per reference trial (default 10; --quick 0.5)"
    )
    ap.add_argument("--substeps", default="10,20,40,80", help="kernel sub-step counts for the open-loop error table")
    a = ap.parse_args(argv)
    trials = a.trials or (20 if a.quick else 1000)
    timeout = a.timeout or (2.0 if a.quick else 10.0)
    ref_trials = a.ref_trials or (1 if a.quick else 2)
    ref_timeout = a.ref_timeout or (0.5 if a.quick else min(10.0, timeout))

    plan = campaign(trials, timeout)
    # JIT warm-up (compiled kernel cached on disk; first call still loads it)
    warm = campaign(1, 0.05)
    list(simulate_trials(warm.setup, warm.steps[0].controller, warm.steps[0].trials))

    print(f"kernel: {trials} trials x {timeout:g} s of positioning_5m", flush=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"  (load average {load:.2f} on {os.cpu_count()} cores: wall-clock figures suffer when the machine is shared;"
        " the *_cpu figures are per CPU second)",
        flush=True,
    )
    rtf1, wall1, final1, cpu1 = kernel_rtf(plan, 1, batch_size=a.batch_size)
    print(f"  single process: {wall1:8.2f} s wall  ->  {rtf1:8.2f}x real time ({cpu1:.2f}x per CPU second)", flush=True)
    rtfn, walln, finaln, cpun = kernel_rtf(plan, a.workers, a.executor, batch_size=a.batch_size)
    print(
        f"  {a.workers} workers ({a.executor}): {walln:8.2f} s wall  ->  {rtfn:8.2f}x real time "
        f"({cpun:.2f}x per CPU second, local workers only)",
        flush=True,
    )
    same = all(final1[i] == finaln[i] for i in final1)
    print(f"  final angles identical single vs {a.workers} workers: {same}", flush=True)

    # ---- against the reference, from the same primed bench
    rplan = campaign(trials, ref_timeout)
    rtrials = rplan.steps[0].trials[:ref_trials]
    ctrl = rplan.steps[0].controller
    setup = rplan.setup
    print(
        f"reference (solve_ivp BDF): {ref_trials} trial(s) x {ref_timeout:g} s from the kernel's primed bench",
        flush=True,
    )
    X0s = [primed_state(setup, t) for t in rtrials]
    ker = [closed_loop_from(setup, ctrl, t, x, "kernel") for t, x in zip(rtrials, X0s)]
    per = [closed_loop_from(setup, ctrl, t, x, "perturbed") for t, x in zip(rtrials, X0s)]
    jobs = [(setup, ctrl, t, x, k[2]) for t, x, k in zip(rtrials, X0s, ker)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, min(a.workers, len(jobs)))) as ex:
        refs = list(ex.map(_reference_job, jobs))
    print(f"  ({time.perf_counter() - t0:.0f} s wall for the reference runs)", flush=True)
    subs = [int(x) for x in a.substeps.split(",") if x]
    rows = []
    for i, (t, x, k, p, (rcl, rol)) in enumerate(zip(rtrials, X0s, ker, per, refs)):
        cmds = k[2]
        phi_ref = rol[0]
        travelled = float(np.abs(np.diff(np.r_[x[_m.S_PHI], phi_ref])).sum())
        row = {
            "trial": t.index,
            "travelled_deg": math.degrees(travelled),
            "closed_loop_final_encoder_deg": {
                "kernel": math.degrees(k[0]),
                "reference": math.degrees(rcl[0]),
                "kernel_perturbed": math.degrees(p[0]),
            },
            "closed_loop_final_diff_deg": abs(math.degrees(k[0] - rcl[0])),
            "conditioning_floor_deg": abs(math.degrees(k[0] - p[0])),
            "cpu_s": {"kernel": k[3], "reference": rcl[3]},
            "open_loop": {},
        }
        for ns in subs:
            phi_k, cpu_k = replay(setup, x, cmds, "kernel", scaled_params(ns))
            d = np.degrees(np.abs(phi_k - phi_ref))
            row["open_loop"][ns] = {"final_diff_deg": float(d[-1]), "max_diff_deg": float(d.max()), "cpu_s": cpu_k}
        # the default sub-steps without the held-shaft step control: what the control itself changes
        phi_k, cpu_k = replay(setup, x, cmds, "kernel", scaled_params(SimParams().min_substeps, step_control=False))
        d = np.degrees(np.abs(phi_k - phi_ref))
        row["open_loop_fixed_step"] = {"final_diff_deg": float(d[-1]), "max_diff_deg": float(d.max()), "cpu_s": cpu_k}
        row["open_loop_reference_cpu_s"] = rol[1]
        rows.append(row)
        print(f"  trial {t.index}: {row['travelled_deg']:.0f} deg travelled after priming", flush=True)
        print(
            f"    closed loop, final encoder angle: kernel {row['closed_loop_final_encoder_deg']['kernel']:.3f}, "
            f"reference {row['closed_loop_final_encoder_deg']['reference']:.3f} -> {row['closed_loop_final_diff_deg']:.3f} deg apart; "
            f"kernel with the angle moved by {PERTURB_RAD:g} rad: {row['conditioning_floor_deg']:.3f} deg from the kernel",
            flush=True,
        )
        for ns, r in row["open_loop"].items():
            print(
                f"    open loop, same commands, kernel at {ns:3d} sub-steps/ms: final true angle {r['final_diff_deg']:.4f} deg "
                f"from the reference (max over the trial {r['max_diff_deg']:.4f}), {r['cpu_s']:.3f} s CPU",
                flush=True,
            )
        r = row["open_loop_fixed_step"]
        print(
            f"    open loop, same commands, kernel at {SimParams().min_substeps:3d} sub-steps/ms in every period (no held-shaft "
            f"step control): final true angle {r['final_diff_deg']:.4f} deg (max {r['max_diff_deg']:.4f}), "
            f"{r['cpu_s']:.3f} s CPU",
            flush=True,
        )
        print(f"    reference: {rcl[3]:.1f} s CPU closed loop, {rol[1]:.1f} s open loop", flush=True)
    ker_cpu = sum(r["cpu_s"]["kernel"] for r in rows)
    ref_cpu = sum(r["cpu_s"]["reference"] for r in rows)
    same_trials = ref_cpu / ker_cpu if ker_cpu > 0 else float("nan")
    cpu_rtf_ref = ref_trials * ref_timeout / ref_cpu
    speedup = cpu1 / cpu_rtf_ref
    print(
        f"  closed loop, same trials one at a time, per CPU second: kernel {ref_trials * ref_timeout / ker_cpu:.1f}x, "
        f"reference {cpu_rtf_ref:.4f}x real time -> {same_trials:.0f}x",
        flush=True,
    )
    print(f"speed-up of the kernel (campaign, one process, per CPU second) over solve_ivp: {speedup:.0f}x", flush=True)
    default = SimParams().min_substeps
    ol = [r["open_loop"][default]["final_diff_deg"] for r in rows if default in r["open_loop"]]
    out = {
        "realtime_factor": rtfn,
        "realtime_factor_single": rtf1,
        "realtime_factor_single_cpu": cpu1,
        "realtime_factor_cpu": cpun,
        "reference_realtime_factor_cpu": cpu_rtf_ref,
        "speedup_vs_solve_ivp": speedup,
        "speedup_vs_solve_ivp_same_trials": same_trials,
        "load_average": load,
        "closed_loop_final_angle_max_diff_deg": max(r["closed_loop_final_diff_deg"] for r in rows),
        "conditioning_floor_max_deg": max(r["conditioning_floor_deg"] for r in rows),
        "open_loop_final_angle_max_diff_deg": max(ol) if ol else None,
        "final_angle_tolerance_deg": 0.05,
        "final_angles_identical_across_workers": same,
        "reference_trials_detail": rows,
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
