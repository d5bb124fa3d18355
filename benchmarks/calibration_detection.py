"""Regenerate the detection table of docs/calibration.md.

Each case: a synthetic run with one (or two) library effects switched on at the library's default
size (plus load-cell noise and encoder quantisation), calibrated with the nominal model and every
applicable candidate. Usage: ``python benchmarks/calibration_detection.py [--write]``.
"""
from __future__ import annotations

import math
import re
import sys
import time
from pathlib import Path

from analysis.calibration import calibrate, synth

CASES = [
    ("mechanics", {}),
    ("mechanics", {"torque_offset": {}}),
    ("mechanics", {"coulomb_friction": {}}),
    ("mechanics", {"stribeck_friction": {}}),
    ("mechanics", {"torque_ripple": {}}),
    ("mechanics", {"backlash": {}}),
    ("mechanics", {"viscous_friction": {}}),
    ("mechanics", {"torque_offset": {}, "torque_ripple": {}}),
    ("mechanics", {"torque_offset": {"torque_Nm": 5e-5}}),
    ("mechanics", {"torque_offset": {"torque_Nm": 2.5e-5}}),
    ("mechanics", {"torque_offset": {"torque_Nm": 1e-5}}),
]
DOC = Path(__file__).resolve().parents[1] / "docs" / "calibration.md"
BEGIN, END = "<!-- detection-table:begin -->", "<!-- detection-table:end -->"


def row(kind, eff, seed=3):
    run = synth.mechanics_run(eff, seed=seed)
    t = time.process_time()
    r = calibrate(run, write=False)
    e0 = math.degrees(r["nominal"]["validation_error"]["rms"]["phi"])
    e1 = math.degrees(r["final"]["validation_error"]["rms"]["phi"])
    name = " + ".join(f"{k}" + (f" ({', '.join(f'{a}={b:g}' for a, b in v.items())})" if v else "") for k, v in eff.items()) or "none (clean)"
    want = list(eff)
    if not want:
        ok = "yes (nothing added)" if not r["added"] else "FALSE ALARM"
    elif set(want) <= set(r["added"][:len(want)]):
        ok = "yes"
    elif "viscous_friction" in want:
        ok = "no: absorbed by c (same term), c = %.3g N m s" % r["final"]["params"]["c"]["value"]
    else:
        ok = "no"
    return (f"| {kind} | {name} | {ok} | {', '.join(r['added']) or '-'} | "
            f"{r['diagnosis'][0]['effect'] if r['diagnosis'] else '-'} | {e0:.3f}° → {e1:.3f}° | "
            f"{time.process_time() - t:.0f} s |")


def main(argv):
    lines = ["| data | effect in the data (default size unless given, SI) | detected | added | ranked first | "
             "validation RMS before → after | CPU |", "|---|---|---|---|---|---|---|"]
    for kind, eff in CASES:
        lines.append(row(kind, eff))
        print(lines[-1], flush=True)
    if "--write" in argv:
        text = DOC.read_text()
        table = BEGIN + "\n" + "\n".join(lines) + "\n" + END
        text = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda m: table, text, flags=re.S)
        DOC.write_text(text)


if __name__ == "__main__":
    main(sys.argv[1:])
