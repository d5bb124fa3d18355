"""Controller robustness: success rates of a campaign's controllers on its benches, over several plan seeds.

The benches and controllers are those of a positioning protocol's ``sweep:`` (default
``protocols/robustness_5m.yaml``: the thesis model, each simulator effect alone, supply 3 / 5 bar,
Prony ±20 %, 0.7 m tubes; PID, state feedback, the brake controller as tuned on the thesis model and
the learning brake controller). Trials are simulated in one process without recording (the
simulator backend's ``simulate_trials`` and the analysis' ``trial_metrics``, as a run folder would
judge them), so a design can be checked on many seeds cheaply; ``benchctl campaign`` gives the
recorded, reportable figures.

Each line: successes / trials with the Wilson 95 % interval, per bench and controller, pooled over
the seeds; the last column compares every controller with the first one named by ``--reference``
(difference of success rates, in points).

Run (from the repository root)::

    nice -n 10 python benchmarks/controller_robustness.py --trials 50 --seeds 100,101 \\
        --controllers brake,brake_learn [--benches thesis,valve_deadband] [--tolerance-deg 0.25]

``--stops RUN_OR_CAMPAIGN...`` instead reads recorded brake-controller runs and shows how their trials
end: every stop under the brake (the shaft at rest with the brake engaged for ``STOP_MS``) and its
error, the re-approach steps between consecutive stops (their size, and how often one lands in the
tolerance band), and which failed trials never settled by the deadline though they passed through
the band.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from analysis.experiments.positioning import trial_metrics  # noqa: E402
from analysis.stats import wilson_interval  # noqa: E402
from benchctl.backends.sim import simulate_trials  # noqa: E402
from benchctl.experiments.positioning import plan, scenarios  # noqa: E402
from benchctl.protocol import load_protocol  # noqa: E402


def rate(protocol, tol_deg: float) -> tuple[int, int]:
    """Successes and trials of one scenario protocol (no sweep) on the simulator."""
    p = plan(protocol)
    step = p.steps[0]
    cols = {t.index: {"t": [], "phi": [], "phi_ref": []} for t in step.trials}
    for idx, s in simulate_trials(p.setup, step.controller, step.trials):
        for k in cols[idx]:
            cols[idx][k].append(s[k])
    ok = 0
    for c in cols.values():
        m = trial_metrics(
            np.concatenate(c["t"]),
            np.concatenate(c["phi"]),
            np.concatenate(c["phi_ref"]),
            math.radians(tol_deg),
            protocol.positioning.within_s,
        )
        ok += m["success"]
    return ok, len(cols)


STOP_MS = 5
"""A stop: the brake engaged and the encoder unchanged for this many samples [ms]."""


def stops_of_trial(phi: np.ndarray, brake: np.ndarray, ref: float) -> list[tuple[int, float]]:
    """``(sample, error_deg)`` of every stop under the brake of one recorded trial, in order."""
    out = []
    still = 0
    held = False
    for k in range(1, len(phi)):
        still = still + 1 if (brake[k] > 0.5 and phi[k] == phi[k - 1]) else 0
        if still == STOP_MS and not held:
            out.append((k, math.degrees(ref - phi[k])))
            held = True
        if brake[k] < 0.5:
            held = False
    return out


def stops_report(paths: list[str]) -> int:
    from analysis.runs import load_run

    dirs = []
    for p in map(Path, paths):
        dirs += (
            sorted(d for d in p.iterdir() if (d / "manifest.json").is_file())
            if (p / "campaign.json").is_file()
            else [p]
        )
    print(
        f"{'run':58s} {'fail':>9s} {'steps':>6s} {'|step| median / p90 deg':>24s} {'steps in band':>13s}  failed trials"
    )
    for d in dirs:
        run = load_run(d)
        pos = run.manifest["protocol"]["positioning"]
        tol, within = pos["tolerance_deg"], pos["within_s"]
        if run.manifest["protocol"]["controller"]["kind"] != "brake":
            continue
        steps, hits, fails, n = [], 0, [], 0
        for trial, g in run.samples.groupby("trial"):
            n += 1
            phi, brake, t = g["phi"].to_numpy(), g["brake"].to_numpy(), g["t"].to_numpy()
            st = stops_of_trial(phi, brake, float(g["phi_ref"].iloc[0]))
            for (_, e0), (_, e1) in zip(st, st[1:]):
                steps.append(abs(e1 - e0))
                hits += abs(e1) <= tol
            m = trial_metrics(t, phi, g["phi_ref"].to_numpy(), math.radians(tol), within)
            if not m["success"]:
                kind = (
                    "settled late"
                    if m["t_settle_s"] == m["t_settle_s"]
                    else "passed the band, never settled"
                    if m["t_first_in_s"] == m["t_first_in_s"]
                    else "never in the band"
                )
                fails.append(
                    f"{trial}: {len(st)} stops, last {st[-1][1]:+.2f} deg, {kind}" if st else f"{trial}: no stop"
                )
        a = np.array(steps) if steps else np.array([np.nan])
        print(
            f"{d.name[-58:]:58s} {len(fails):4d}/{n:<4d} {len(steps):6d} {np.median(a):11.2f} / {np.percentile(a, 90):5.2f} "
            f"{(hits / len(steps) if steps else float('nan')):13.2f}  " + "; ".join(fails[:6])
        )
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--protocol", default=str(ROOT / "protocols" / "robustness_5m.yaml"))
    ap.add_argument("--trials", type=int, default=50, help="trials per bench, controller and seed")
    ap.add_argument("--seeds", default="100,101", help="plan seeds, comma-separated")
    ap.add_argument("--controllers", default="brake,brake_learn", help="controller labels of the sweep")
    ap.add_argument("--benches", default="", help="bench labels of the sweep (default: all)")
    ap.add_argument(
        "--tolerance-deg",
        type=float,
        default=None,
        help="success tolerance (default: the protocol's); the controllers' own tolerance_deg is set to it as well",
    )
    ap.add_argument("--reference", default=None, help="controller label compared against (default: the first)")
    ap.add_argument(
        "--stops",
        nargs="+",
        default=None,
        metavar="RUN",
        help="recorded runs or campaign folders: "
        "stops, re-approach steps and failures of their brake-controller runs (no simulation)",
    )
    a = ap.parse_args(argv)
    if a.stops:
        return stops_report(a.stops)
    import os

    os.chdir(ROOT)  # the protocol's state-feedback model file is relative to the repository root
    seeds = [int(s) for s in a.seeds.split(",") if s]
    ctrls = [c for c in a.controllers.split(",") if c]
    benches = [b for b in a.benches.split(",") if b]
    ref = a.reference or ctrls[0]
    overrides = [f"trials.count={a.trials}"]
    if a.tolerance_deg is not None:
        overrides.append(f"positioning.tolerance_deg={a.tolerance_deg}")
    t0 = time.perf_counter()
    table: dict[tuple[str, str], list[int]] = {}
    for seed in seeds:
        model = load_protocol(a.protocol, overrides + [f"seed={seed}"]).model
        for name, sc in scenarios(model):
            bench, ctrl = name.rsplit("-", 1)
            if ctrl not in ctrls or (benches and bench not in benches):
                continue
            if a.tolerance_deg is not None and hasattr(sc.controller, "tolerance_deg"):
                sc = sc.model_copy(
                    update={"controller": sc.controller.model_copy(update={"tolerance_deg": a.tolerance_deg})}
                )
            ok, n = rate(sc, sc.positioning.tolerance_deg)
            acc = table.setdefault((bench, ctrl), [0, 0])
            acc[0] += ok
            acc[1] += n
    tol = a.tolerance_deg if a.tolerance_deg is not None else load_protocol(a.protocol).model.positioning.tolerance_deg
    print(f"success within ±{tol:g} deg, seeds {seeds}, {a.trials} trials each; reference {ref}")
    print(f"{'bench':18s} {'controller':14s} {'success':>12s} {'Wilson 95 %':>17s} {'vs ' + ref:>10s}")
    for (bench, ctrl), (ok, n) in table.items():
        lo, hi = wilson_interval(ok, n)
        r0 = table.get((bench, ref))
        diff = f"{100 * (ok / n - r0[0] / r0[1]):+.1f} pt" if r0 else "-"
        print(f"{bench:18s} {ctrl:14s} {ok:5d}/{n:<5d} [{lo:.3f}, {hi:.3f}] {diff:>10s}")
    print(f"wall time {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
