"""Regenerate the detection table of docs/calibration.md.

Each case: a synthetic run (mechanics-only, then full bench) with one (or two) library effects switched on at the library's default
size (plus load-cell noise and encoder quantisation), calibrated with the nominal model and every
applicable candidate. Usage: ``python benchmarks/calibration_detection.py [--write] [--bench-only | --mechanics-only]``.
``--independent [options]`` runs :mod:`calibration_independent` instead (records of the independent
generator through ``benchctl import --setup`` and ``benchctl calibrate``).
"""

from __future__ import annotations

import math
import re
import sys
import time
from pathlib import Path

from analysis.calibration import calibrate, synth
from analysis.calibration.bench_synth import bench_run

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
#: full-bench cases: open-loop valve sequences from the simulator backend (20 s, 0.7 m tubes)
BENCH_CASES = [
    ("bench", {}),
    ("bench", {"valve_deadband": {}}),
    ("bench", {"transport_delay": {}}),
    ("bench", {"vane_leakage": {}}),
    ("bench", {"supply_droop": {}}),
    ("bench", {"torque_offset": {}}),
    ("bench", {"coulomb_friction": {}}),
    ("bench", {"stribeck_friction": {}}),
    ("bench", {"torque_ripple": {}}),
    ("bench", {"backlash": {}}),
    # two effects at once: one of each subsystem
    ("bench", {"valve_deadband": {}, "coulomb_friction": {}}),
    # size scans towards the noise floor: a mechanical and a pneumatic effect
    ("bench", {"torque_ripple": {"amplitude_Nm": 1e-3}}),
    ("bench", {"torque_ripple": {"amplitude_Nm": 0.5e-3}}),
    ("bench", {"torque_ripple": {"amplitude_Nm": 0.25e-3}}),
    ("bench", {"transport_delay": {"delay_s": 2e-3}}),
]
BENCH_BEGIN, BENCH_END = "<!-- bench-table:begin -->", "<!-- bench-table:end -->"
DOC = Path(__file__).resolve().parents[1] / "docs" / "calibration.md"
BEGIN, END = "<!-- detection-table:begin -->", "<!-- detection-table:end -->"


def row(kind, eff, seed=3):
    run = synth.mechanics_run(eff, seed=seed)
    t = time.process_time()
    r = calibrate(run, write=False)
    e0 = math.degrees(r["nominal"]["validation_error"]["rms"]["phi"])
    e1 = math.degrees(r["final"]["validation_error"]["rms"]["phi"])
    name = (
        " + ".join(
            f"{k}" + (f" ({', '.join(f'{a}={b:g}' for a, b in v.items())})" if v else "") for k, v in eff.items()
        )
        or "none (clean)"
    )
    want = list(eff)
    if not want:
        ok = "yes (nothing added)" if not r["added"] else "FALSE ALARM"
    elif set(want) <= set(r["added"][: len(want)]):
        ok = "yes"
    elif "viscous_friction" in want:
        ok = "no: absorbed by c (same term), c = %.3g N m s" % r["final"]["params"]["c"]["value"]
    else:
        ok = "no"
    return (
        f"| {kind} | {name} | {ok} | {', '.join(r['added']) or '-'} | "
        f"{r['diagnosis'][0]['effect'] if r['diagnosis'] else '-'} | {e0:.3f}° → {e1:.3f}° | "
        f"{time.process_time() - t:.0f} s |"
    )


def bench_row(eff, seed=3, max_rounds=None):
    max_rounds = max_rounds or (3 if len(eff) > 1 else 2)
    run = bench_run(eff, seed=seed, duration_s=20)
    t = time.process_time()
    r = calibrate(run, write=False, max_rounds=max_rounds)
    v0, v1 = r["nominal"]["validation_error"]["rms"], r["final"]["validation_error"]["rms"]
    name = (
        " + ".join(
            f"{k}" + (f" ({', '.join(f'{a}={b:g}' for a, b in v.items())})" if v else "") for k, v in eff.items()
        )
        or "none (clean)"
    )
    want = list(eff)
    if not want:
        ok = "yes (nothing added)" if not r["added"] else "FALSE ALARM"
    elif set(want) <= set(r["added"][: len(want)]):
        ok = "yes"
    else:
        ok = "no"
    err = (
        f"ω {v0['omega']:.2f} → {v1['omega']:.2f} rad/s; p_a {v0['p_a'] * 1e-5:.3f} → {v1['p_a'] * 1e-5:.3f} bar; "
        f"p_ex {v0['p_exhaust'] * 1e-5:.3f} → {v1['p_exhaust'] * 1e-5:.3f} bar; φ {math.degrees(v0['phi']):.1f}° → "
        f"{math.degrees(v1['phi']):.1f}°; φ_rest {math.degrees(v0['phi_rest']):.2f}° → "
        f"{math.degrees(v1['phi_rest']):.2f}°; t_break {v0['t_break'] * 1e3:.1f} → {v1['t_break'] * 1e3:.1f} ms; "
        + (
            f"shaft φ {math.degrees(v0['phi_shaft']):.2f}° → {math.degrees(v1['phi_shaft']):.2f}°, ω "
            f"{v0['omega_shaft']:.2f} → {v1['omega_shaft']:.2f} rad/s; "
            if "phi_shaft" in v0
            else "shaft: no windows; "
        )
        + f"total {r['improvement_pct']:.1f} %"
        + "".join(f", {k} {v:.1f} %" for k, v in (r.get("improvement_pct_by_subsystem") or {}).items())
    )
    return (
        f"| bench | {name} | {ok} | {', '.join(r['added']) or '-'} | "
        f"{r['diagnosis'][0]['effect'] if r['diagnosis'] else '-'} | {err} | {time.process_time() - t:.0f} s |"
    )


def _replace(text, begin, end, lines):
    table = begin + "\n" + "\n".join(lines) + "\n" + end
    if begin not in text:
        return text + "\n" + table + "\n"
    return re.sub(re.escape(begin) + ".*?" + re.escape(end), lambda m: table, text, flags=re.S)


def main(argv):
    if "--bench-only" not in argv:
        main_mechanics(argv)
    if "--mechanics-only" in argv:
        return
    lines = [
        "| data | effect in the data (default size unless given, SI) | detected | added | ranked first | "
        "validation RMS before → after | CPU |",
        "|---|---|---|---|---|---|---|",
    ]
    for kind, eff in BENCH_CASES:
        lines.append(bench_row(eff))
        print(lines[-1], flush=True)
    if "--write" in argv:
        DOC.write_text(_replace(DOC.read_text(), BENCH_BEGIN, BENCH_END, lines))


def main_mechanics(argv):
    lines = [
        "| data | effect in the data (default size unless given, SI) | detected | added | ranked first | "
        "validation RMS before → after | CPU |",
        "|---|---|---|---|---|---|---|",
    ]
    for kind, eff in CASES:
        lines.append(row(kind, eff))
        print(lines[-1], flush=True)
    if "--write" in argv:
        text = DOC.read_text()
        table = BEGIN + "\n" + "\n".join(lines) + "\n" + END
        text = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda m: table, text, flags=re.S)
        DOC.write_text(text)


if __name__ == "__main__":
    if "--independent" in sys.argv[1:]:
        # records of the independent generator, imported and calibrated through the CLI
        import calibration_independent

        sys.exit(calibration_independent.main([a for a in sys.argv[1:] if a != "--independent"]))
    main(sys.argv[1:])
