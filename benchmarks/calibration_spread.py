"""How far the mechanics fit's J, c, f scatter under the torque sensor's noise, against the σ it reports.

One trajectory of the independent generator (:mod:`independent.mechanics`, a clean shaft) is made
without sensor noise; then ``--draws`` records are made from it, each with a fresh draw of the torque
sensor's noise (:func:`independent.sensors.torque_noise`: white plus, with ``--colored-rel`` > 0, its
slow drift), imported as a user imports a record (``benchctl import --setup``) and fitted with the
nominal model (:func:`analysis.calibration.mechanics.fit`, the fit ``benchctl calibrate`` starts
with). Printed: each draw's errors against the truth and its reported standard errors; then the spread
(standard deviation over the draws) of each error, its mean, the median reported σ and their ratio (1:
the reported σ is the scatter a user should expect). The noise-free record's own errors are the
model's error with no noise at all, beside the IDIM-LS estimate's J (the fit's start value, from the
equation error). ``--torque-rate-hz`` records the drive torque at a lower rate than the angle (sampled
there, linearly interpolated back): the shooting fit's error from a torque whose course between samples
is not in the record, with the angles unchanged. Last line: the summary as JSON.

Usage::

    python benchmarks/calibration_spread.py [--seed 2] [--draws 8] [--no-prony] [--scale 1]
        [--rate-hz 1000] [--torque-rate-hz R] [--sigma-nm 1e-4] [--colored-rel 0.3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from independent import sensors  # noqa: E402
from independent.mechanics import make_record, write_record  # noqa: E402

NAMES = ("J", "c", "f")


def fit_record(csv: Path, setup: Path, runs: Path, benchctl: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Import ``csv`` with its set-up and fit the nominal model: (J, c, f), their reported σ and the IDIM-LS J."""
    from analysis.calibration import mechanics
    from analysis.calibration.data import prepare
    from analysis.calibration.mechanics_problem import MechanicsProblem
    from analysis.runs import load_run

    runs = runs / csv.stem  # one folder per record: its run folder is the only one there
    subprocess.run(
        [benchctl, "import", str(csv), "--setup", str(setup), "--out", str(runs), "--name", csv.stem],
        check=True,
        capture_output=True,
    )
    (run_dir,) = list(runs.iterdir())
    problem = MechanicsProblem(prepare(load_run(run_dir), None))
    fr = mechanics.fit(problem.md, ())
    return np.asarray(fr.theta[:3], float), np.asarray(fr.se[:3], float), float(problem.idim.J)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2, help="the trajectory's seed (default 2)")
    ap.add_argument("--draws", type=int, default=8, help="noise draws (default 8)")
    ap.add_argument("--no-prony", action="store_true", help="a shaft without the Prony brake")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument(
        "--torque-rate-hz",
        type=float,
        default=None,
        help="record the drive torque at this lower rate (linearly interpolated back)",
    )
    ap.add_argument(
        "--sigma-nm", type=float, default=sensors.TORQUE_SIGMA_NM, help="torque sensor's white noise at scale 1 [N m]"
    )
    ap.add_argument(
        "--colored-rel",
        type=float,
        default=sensors.COLORED_REL,
        help="its drift's σ relative to the white σ (0: white only)",
    )
    ap.add_argument("--benchctl", default=None)
    a = ap.parse_args(argv)
    import shutil

    benchctl = a.benchctl or shutil.which("benchctl", path=str(Path(sys.executable).parent)) or shutil.which("benchctl")
    if not benchctl:
        ap.error("no benchctl executable found: pass --benchctl PATH")
    cols, setup, truth = make_record(
        "clean", 0.0, a.scale, a.seed, a.rate_hz, not a.no_prony, duration_s=a.duration_s, sigma_Nm=0.0, colored_rel=0.0
    )
    true = np.array([truth["shaft"][k] for k in NAMES])
    if a.torque_rate_hz:
        every = int(round(a.rate_hz / a.torque_rate_hz))
        if every < 1 or abs(a.rate_hz / every - a.torque_rate_hz) > 1e-9 * a.rate_hz:
            ap.error("--torque-rate-hz must divide --rate-hz")
        t = cols["t"]
        cols = dict(cols)
        cols["torque_drive"] = np.interp(t, t[::every], cols["torque_drive"][::every])
    rng = np.random.default_rng(10_000 + a.seed)
    errs, ses = [], []
    with tempfile.TemporaryDirectory(prefix="calib-spread-") as tmp:
        tmp = Path(tmp)
        paths = write_record(tmp, "noise_free", cols, setup, truth)
        from analysis.calibration.data import CalibrationDataError

        try:
            th, se, j_idim = fit_record(paths["csv"], paths["setup"], tmp / "runs", benchctl)
            free_err = th / true - 1.0
            print(
                "noise free: "
                + "  ".join(f"{k} {100 * e:+.1f} %" for k, e in zip(NAMES, free_err))
                + f"  (IDIM-LS J {100 * (j_idim / true[0] - 1):+.1f} %)",
                flush=True,
            )
        except CalibrationDataError as e:
            # a drive held exactly at its peak, with no noise, reads as a clipped sensor
            free_err = np.full(3, np.nan)
            print(f"noise free: not calibrated ({' '.join(str(e).split())})", flush=True)
        for d in range(a.draws):
            noisy = dict(cols)
            noisy["torque_drive"] = cols["torque_drive"] + sensors.torque_noise(
                len(cols["t"]), a.rate_hz, a.sigma_nm * a.scale, rng, colored_rel=a.colored_rel
            )
            p = write_record(tmp, f"draw{d}", noisy, setup, truth)
            th, se, _ = fit_record(p["csv"], p["setup"], tmp / "runs", benchctl)
            errs.append(th / true - 1.0)
            ses.append(se / true)
            print(
                f"draw {d}: "
                + "  ".join(f"{k} {100 * e:+.1f} % (σ {100 * s:.1f} %)" for k, e, s in zip(NAMES, errs[-1], ses[-1])),
                flush=True,
            )
    E, S = np.array(errs).reshape(-1, 3), np.array(ses).reshape(-1, 3)
    spread = E.std(axis=0, ddof=1) if len(E) > 1 else np.full(3, np.nan)
    med_se = np.median(S, axis=0)
    summary = {
        "seed": a.seed,
        "draws": a.draws,
        "prony": not a.no_prony,
        "scale": a.scale,
        "rate_hz": a.rate_hz,
        "torque_rate_hz": a.torque_rate_hz,
        "sigma_Nm": a.sigma_nm,
        "colored_rel": a.colored_rel,
        "noise_free_err": dict(zip(NAMES, [float(x) if np.isfinite(x) else None for x in free_err])),
        "spread": dict(zip(NAMES, spread.tolist())),
        "mean_err": dict(zip(NAMES, E.mean(axis=0).tolist())),
        "median_reported_se": dict(zip(NAMES, med_se.tolist())),
        "reported_over_spread": dict(zip(NAMES, (med_se / spread).tolist())),
    }
    for k in NAMES:
        print(
            f"{k}: spread {100 * summary['spread'][k]:.1f} %, mean error {100 * summary['mean_err'][k]:+.1f} %, "
            f"median reported σ {100 * summary['median_reported_se'][k]:.1f} % "
            f"(ratio {summary['reported_over_spread'][k]:.2f})"
        )
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
