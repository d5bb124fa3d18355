"""Calibration of a record as a logger mangles it against the same record complete.

A script, not a test. For each seed, an independent record (:mod:`independent.mechanics`, a torque
offset of the nominal size, 20 s at 1 kHz) is calibrated twice through ``benchctl import`` and
:func:`analysis.calibration.calibrate`: as generated, and with a logger's faults — time stamps jittered
by ``--jitter-us`` (1σ), ``--drop`` of the samples missing at random, ``--empty`` of the torque cells
empty, and a pause of ``--pause-s`` cut out at 8 s. Printed per record: the effects added and the
errors of the offset, J, c and f against the generator's truth, so the two rows of a seed show what
the faults cost (:mod:`analysis.calibration.gaps`).

    PYTHONPATH=. python benchmarks/calibration_logger_faults.py [--seeds 14 15 16]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from typer.testing import CliRunner  # noqa: E402

from analysis.calibration import calibrate  # noqa: E402
from benchctl.cli import app  # noqa: E402
from independent.mechanics import make_record, write_record  # noqa: E402


def mangle(cols: dict, seed: int, jitter_s: float, drop: float, empty: float, pause_s: float) -> dict:
    """The record as a faulty logger writes it (see the module docstring)."""
    rng = np.random.default_rng(seed)
    t = cols["t"]
    n = len(t)
    dt = float(np.median(np.diff(t)))
    keep = rng.random(n) > drop
    a = int(round(8.0 / dt))
    keep[a : a + int(round(pause_s / dt))] = False
    torque = np.where(rng.random(n) < empty, np.nan, cols["torque_drive"])
    return {"t": (t + rng.normal(0.0, jitter_s, n))[keep], "phi": cols["phi"][keep], "torque_drive": torque[keep]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[14, 15, 16])
    ap.add_argument("--jitter-us", type=float, default=40.0)
    ap.add_argument("--drop", type=float, default=0.003)
    ap.add_argument("--empty", type=float, default=0.001)
    ap.add_argument("--pause-s", type=float, default=0.4)
    args = ap.parse_args()
    runner = CliRunner()
    print("| seed | record | added | offset err | J err | c err | f err |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            cols, setup, truth = make_record(effect="torque_offset", seed=seed, duration_s=20.0)
            logged = mangle(cols, seed, args.jitter_us * 1e-6, args.drop, args.empty, args.pause_s)
            for name, c in (("complete", cols), ("logged", logged)):
                d = Path(tmp) / f"{seed}-{name}"
                p = write_record(d, name, c, setup, truth)
                res = runner.invoke(
                    app, ["import", str(p["csv"]), "--setup", str(p["setup"]), "--out", str(d / "runs"), "--name", name]
                )
                if res.exit_code != 0:
                    raise SystemExit(res.output)
                (run,) = (d / "runs").iterdir()
                r = calibrate(run, ["torque_offset", "torque_ripple", "coulomb_friction"], write=False, max_rounds=2)
                fp = r["final"]["params"]
                off = r["final"]["effects"].get("torque_offset", {}).get("torque_Nm", {}).get("value", float("nan"))
                errs = [off / truth["effect_params"]["torque_Nm"] - 1] + [
                    fp[k]["value"] / truth["shaft"][k] - 1 for k in ("J", "c", "f")
                ]
                print(
                    f"| {seed} | {name} | {', '.join(r['added']) or '-'} | "
                    + " | ".join(f"{100 * e:+.2f} %" for e in errs)
                    + " |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
