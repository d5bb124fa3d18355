"""Mechanics records of a rotary shaft as a measuring lab logs them: CSV + set-up YAML + truth JSON.

An independent judge of ``benchctl calibrate``: its own physics (:mod:`independent.shaft`, an
event-driven stick–slip integrator, or :mod:`independent.lugre`, LuGre bristle friction), its own
drive (:mod:`independent.drive`), its own sensors (:mod:`independent.sensors`); nothing is imported from ``benchctl`` or ``analysis``.

Usage::

    python -m independent.mechanics --out DIR --effect coulomb_friction --size 1.0 --scale 100 \\
        --seed 3 --rate-hz 1000 [--no-prony] [--nps] [--load-cell] [--harmonic 7] [--drive sine]
        [--friction lugre]

writes ``DIR/<name>.csv`` (``t`` [s], ``phi`` [rad], ``torque_drive`` [N m], with ``--load-cell``
also ``torque``, the Prony brake's load cell [N m]), ``DIR/<name>.setup.yaml`` (a ``bench:``
section as a benchctl protocol declares it) and ``DIR/<name>.truth.json`` (every parameter, the
effect and its size in SI, the seed).

Scale: ``scale`` multiplies J, c, f, the brake and load levels, the drive torque, the effects'
torques and the sensor noise; the equation of motion divided by the scale is unchanged, so a
scaled record has the same angles.

Effect sizes are relative to ``T_ref``, the clean shaft's kinetic dry friction (motor + brake +
load): ``size`` 1 is the nominal size of :data:`EFFECTS` (e.g. a torque offset of 0.3 T_ref).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import yaml

from independent import drive as _drive
from independent import lugre as _lugre
from independent import sensors
from independent.shaft import Effects, Shaft, simulate, wheel_angle

#: the shaft at scale 1: a wheel of ≈ 1e-5 kg m² on a small motor with its own bearings and vanes.
#: *Chosen* near, but not at, the vane-motor bench's documented nominal values, so that a
#: calibration that starts from its own nominal model is tested on its start values too
SHAFT_1 = Shaft(J=1.1e-5, c=9e-6, f=1.3e-3)
#: Prony brake at scale 1 [N m]: static above kinetic, as a band brake on a drum
PRONY_1 = (7.0e-3, 5.2e-3)
#: NPS-like load at scale 1 [N m]: spring pre-load, static and kinetic friction of its worm
NPS_1 = (1.5e-3, 2.5e-3, 2.0e-3)
#: harmonics per revolution of the angle-periodic effects
RIPPLE_HARMONIC = 5
PERIODIC_HARMONIC = 3
POS_FRICTION_HARMONIC = 2
#: reference speed of the √-friction's size [rad/s] (a typical sliding speed in these records)
SQRT_REF_SPEED = 4.0
#: the friction laws of the generator: true stick integrated phase by phase, or LuGre bristles
FRICTION_LAWS = ("switch", "lugre")
#: a LuGre shaft faster than this counts as sliding in the truth's slip fraction and break-aways [rad/s]
#: (the bristles' presliding creep at rest is far slower)
LUGRE_MOVING_RAD_S = 1e-2
#: nominal size of each effect (size 1), relative to T_ref (torques) or absolute (angles, speeds)
EFFECTS = {
    "clean": "nothing beyond J φ̈ = T − F − c φ̇",
    "torque_offset": "constant torque ±0.3 T_ref",
    "coulomb_friction": "static level 0.4 T_ref above the kinetic one (break-away excess)",
    "stribeck_friction": "friction excess 0.5 T_ref at rest, decaying as exp(−(φ̇/2 rad/s)²)",
    "torque_ripple": "0.25 T_ref · sin(5 φ + ψ)",
    "periodic_torque": "0.25 T_ref · sin(n φ + ψ), n = 3 (or --harmonic)",
    "position_friction": "dry friction × (1 + 0.3 cos(n φ + ψ)), n = 2 (or --harmonic)",
    "asymmetric_friction": "dry friction × 1.3 moving towards +φ",
    "backlash": "1° play between shaft and encoder wheel",
    "sqrt_friction": "torque −k sign(φ̇)|φ̇|^½, k·√(4 rad/s) = 0.2 T_ref",
}
RATE_RANGE_HZ = (200.0, 10_000.0)
SCALE_RANGE = (1e-2, 1e4)


def _effects(
    effect: str, size: float, T_ref: float, rng: np.random.Generator, harmonic: int | None
) -> tuple[Effects, dict]:
    """The effect's parameters (SI) and their truth record."""
    psi = float(rng.uniform(0, 2 * math.pi))
    sgn = float(rng.choice([-1.0, 1.0]))
    if effect == "clean":
        return Effects(), {}
    if effect == "torque_offset":
        v = sgn * 0.3 * size * T_ref
        return Effects(offset_Nm=v), {"torque_Nm": v}
    if effect == "coulomb_friction":
        v = 0.4 * size * T_ref
        return Effects(static_excess_Nm=v), {"static_excess_Nm": v}
    if effect == "stribeck_friction":
        v = 0.5 * size * T_ref
        return (
            Effects(stribeck_excess_Nm=v, stribeck_speed_rad_s=2.0),
            {"static_excess_Nm": v, "stribeck_speed_rad_s": 2.0},
        )
    if effect in ("torque_ripple", "periodic_torque"):
        n = RIPPLE_HARMONIC if effect == "torque_ripple" else (harmonic or PERIODIC_HARMONIC)
        A = 0.25 * size * T_ref
        return (Effects(periodic=((A, n, psi),)), {"amplitude_Nm": A, "harmonic": n, "phase_deg": math.degrees(psi)})
    if effect == "position_friction":
        n = harmonic or POS_FRICTION_HARMONIC
        a = 0.3 * size
        return (
            Effects(pos_friction=(a, n, psi)),
            {"rel_amplitude": a, "amplitude_Nm": a * T_ref, "harmonic": n, "phase_deg": math.degrees(psi)},
        )
    if effect == "asymmetric_friction":
        a = 0.3 * size
        return Effects(asym_rel=a), {"rel_excess_positive": a, "excess_Nm": a * T_ref}
    if effect == "backlash":
        g = 1.0 * size
        return Effects(backlash_rad=math.radians(g)), {"gap_deg": g}
    if effect == "sqrt_friction":
        k = 0.2 * size * T_ref / math.sqrt(SQRT_REF_SPEED)
        return Effects(sqrt_coef=k), {"coefficient_Nm_per_sqrt_rad_s": k}
    raise ValueError(f"unknown effect {effect!r}; choose one of {', '.join(EFFECTS)}")


def make_record(
    effect: str = "clean",
    size: float = 1.0,
    scale: float = 1.0,
    seed: int = 0,
    rate_hz: float = 1000.0,
    prony: bool = True,
    nps: bool = False,
    duration_s: float = 30.0,
    cpr: int = sensors.CPR,
    sigma_Nm: float = sensors.TORQUE_SIGMA_NM,
    colored_rel: float = sensors.COLORED_REL,
    load_cell: bool = False,
    harmonic: int | None = None,
    drive: str = "friction_test",
    friction: str = "switch",
) -> tuple[dict, dict, dict]:
    """One record: ``(columns, setup, truth)``; ``columns`` maps CSV column names to arrays.

    ``sigma_Nm`` is the torque sensors' white noise at scale 1 (scaled with ``scale``); ``drive`` names the
    drive programme (:data:`independent.drive.PROGRAMMES`: the friction test, a sine, a sum of sines, a
    random three-level sequence); ``friction`` the friction law and integrator: ``switch`` (true stick,
    :mod:`independent.shaft`) or ``lugre`` (bristles, :mod:`independent.lugre`; the effects of
    :data:`independent.lugre.SUPPORTED`, no load-cell column).
    """
    if not (SCALE_RANGE[0] <= scale <= SCALE_RANGE[1]):
        raise ValueError(f"scale {scale:g} outside {SCALE_RANGE[0]:g} … {SCALE_RANGE[1]:g}")
    if not (RATE_RANGE_HZ[0] <= rate_hz <= RATE_RANGE_HZ[1]):
        raise ValueError(f"rate {rate_hz:g} Hz outside {RATE_RANGE_HZ[0]:g} … {RATE_RANGE_HZ[1]:g} Hz")
    if not (20.0 <= duration_s <= 40.0):
        raise ValueError(f"duration {duration_s:g} s outside 20 … 40 s")
    if size < 0:
        raise ValueError(f"size {size:g} must be >= 0")
    if friction not in FRICTION_LAWS:
        raise ValueError(f"unknown friction law {friction!r}; choose one of {', '.join(FRICTION_LAWS)}")
    if friction == "lugre" and (effect not in _lugre.SUPPORTED or load_cell):
        raise ValueError(f"the LuGre generator makes {', '.join(_lugre.SUPPORTED)} records without a load-cell column")
    if drive not in _drive.PROGRAMMES:
        raise ValueError(f"unknown drive {drive!r}; choose one of {', '.join(_drive.PROGRAMMES)}")
    ss = np.random.SeedSequence(seed)
    r_drive, r_eff, r_noise, r_phi = (np.random.default_rng(s) for s in ss.spawn(4))
    shaft = replace(SHAFT_1)
    if prony:
        shaft = replace(shaft, prony_static_Nm=PRONY_1[0], prony_kinetic_Nm=PRONY_1[1])
    if nps:
        shaft = replace(shaft, nps_preload_Nm=NPS_1[0], nps_static_Nm=NPS_1[1], nps_kinetic_Nm=NPS_1[2])
    shaft = Shaft(**{k: v * scale for k, v in asdict(shaft).items()})
    T_ref = shaft.kinetic_Nm
    eff, eff_truth = _effects(effect, size, T_ref, r_eff, harmonic)
    # the engineer designs the test from the declared set-up (no knowledge of the effect); the NPS
    # pre-load is declared, so the drive is centred on it
    bias = shaft.nps_preload_Nm
    prog = _drive.PROGRAMMES[drive](shaft.static_Nm, shaft.kinetic_Nm, duration_s, r_drive)
    prog = _drive.Drive(prog.knots_t, prog.knots_T + bias, prog.edge_s)
    phi0 = float(r_phi.uniform(0, 2 * math.pi))
    n = int(math.floor(duration_s * rate_hz + 1e-9)) + 1
    t = np.arange(n) / rate_hz
    t_end = float(t[-1]) + 1e-9
    if friction == "lugre":
        lg = _lugre.simulate_lugre(shaft, eff, prog, t, phi0)
        wheel = lg["phi"]
        moving = np.abs(lg["omega"]) > LUGRE_MOVING_RAD_S
        slip_fraction = float(np.mean(moving))
        breakaways = int(np.sum(moving[1:] & ~moving[:-1]))
        n_phases = int(np.sum(moving[1:] != moving[:-1])) + 1
    else:
        phases = simulate(shaft, eff, prog, t_end, phi0)
        wheel = wheel_angle(phases, t, eff.backlash_rad)
        slip_fraction = sum(p.t1 - p.t0 for p in phases if p.kind == "slip") / t_end
        breakaways = sum(1 for a, b in zip(phases, phases[1:]) if a.kind == "stick")
        n_phases = len(phases)
    sig = sigma_Nm * scale
    cols = {
        "t": t,
        "phi": sensors.encoder(wheel, cpr),
        "torque_drive": prog(t) + sensors.torque_noise(n, rate_hz, sig, r_noise, colored_rel),
    }
    if load_cell and prony:
        cols["torque"] = _brake_torque(phases, t, shaft, eff, prog) + sensors.torque_noise(
            n, rate_hz, sig, r_noise, colored_rel
        )
    setup = {
        "bench": {
            "supply_bar": 4.0,
            "prony_brake": (
                {
                    "static_mNm": shaft.prony_static_Nm * 1e3,
                    "kinetic_mNm": shaft.prony_kinetic_Nm * 1e3,
                    "trial_scatter_rel": 0.0,
                }
                if prony
                else None
            ),
            "nps_load": (
                {
                    "spring_preload_mNm": shaft.nps_preload_Nm * 1e3,
                    "static_mNm": shaft.nps_static_Nm * 1e3,
                    "kinetic_mNm": shaft.nps_kinetic_Nm * 1e3,
                }
                if nps
                else None
            ),
        }
    }
    truth = {
        "generator": "independent.mechanics",
        "effect": effect,
        "size": size,
        "effect_params": eff_truth,
        "description": EFFECTS[effect],
        "scale": scale,
        "seed": seed,
        "rate_hz": rate_hz,
        "duration_s": duration_s,
        "samples": n,
        "phi0_rad": phi0,
        "drive": drive,
        "shaft": asdict(shaft),
        "T_ref_Nm": T_ref,
        "break_away_Nm": shaft.static_Nm,
        "prony": prony,
        "nps": nps,
        "encoder_cpr": cpr,
        "torque_sigma_Nm": sig,
        "colored_rel": colored_rel,
        "friction": friction,
        "phases": n_phases,
        "breakaways": breakaways,
        "slip_fraction": slip_fraction,
        "travel_rad": float(np.sum(np.abs(np.diff(wheel)))),
        "expected": expected_fit(effect, eff_truth, shaft, prony or nps),
    }
    return cols, setup, truth


def expected_fit(effect: str, p: dict, shaft: Shaft, external_load: bool) -> dict:
    """What a calibration should name and fit: ``{accepted effect name: {parameter: value}}``.

    A dry-friction asymmetry with static = kinetic (no external load with its own static level) is
    exactly a constant torque −a·T/2 plus a symmetric friction (1 + a/2)·T on a rigid shaft.
    """
    if effect == "clean":
        return {}
    if effect == "torque_offset":
        return {"torque_offset": {"torque_Nm": p["torque_Nm"]}}
    if effect == "coulomb_friction":
        return {"coulomb_friction": {"static_Nm": p["static_excess_Nm"]}}
    if effect == "stribeck_friction":
        return {
            "stribeck_friction": {"static_Nm": p["static_excess_Nm"], "stribeck_speed_rad_s": p["stribeck_speed_rad_s"]}
        }
    if effect == "torque_ripple":
        return {
            "torque_ripple": {"amplitude_Nm": p["amplitude_Nm"]},
            "periodic_torque": {"amplitude_Nm": p["amplitude_Nm"], "harmonic": 5},
        }
    if effect == "periodic_torque":
        return {"periodic_torque": {"amplitude_Nm": p["amplitude_Nm"], "harmonic": p["harmonic"]}}
    if effect == "position_friction":
        return {"position_friction": {"amplitude_Nm": p["amplitude_Nm"], "harmonic": p["harmonic"]}}
    if effect == "asymmetric_friction":
        out = {"asymmetric_friction": {"excess_Nm": p["excess_Nm"]}}
        if not external_load:
            out["torque_offset"] = {"torque_Nm": -0.5 * p["rel_excess_positive"] * shaft.kinetic_Nm}
        return out
    if effect == "backlash":
        return {"backlash": {"gap_deg": p["gap_deg"]}}
    if effect == "sqrt_friction":
        return {}
    raise ValueError(effect)


def _brake_torque(phases, t, shaft: Shaft, eff: Effects, prog) -> np.ndarray:
    """Torque the Prony brake's load cell reads [N m]: its kinetic level against the motion while
    sliding; while stuck, its share of the holding torque in proportion to the static levels (a model
    choice: static friction is indeterminate between two dry contacts in series on one shaft)."""
    from independent.shaft import Model, shaft_angle

    phi, om = shaft_angle(phases, t)
    starts = np.array([p.t0 for p in phases])
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(phases) - 1)
    d = np.array([p.d for p in phases])[idx]
    stuck = d == 0
    held = -Model(shaft, eff, prog).applied(t, phi) * (shaft.prony_static_Nm / shaft.static_Nm)
    return np.where(stuck, held, -d * shaft.prony_kinetic_Nm)


def record_name(effect: str, size: float, scale: float, seed: int, rate_hz: float, prony: bool) -> str:
    return f"{effect}_{size:g}_x{scale:g}_s{seed}_{rate_hz:g}hz" + ("" if prony else "_noprony")


def write_record(out: Path, name: str, cols: dict, setup: dict, truth: dict) -> dict[str, Path]:
    """Write ``name.csv``, ``name.setup.yaml``, ``name.truth.json`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    keys = list(cols)
    fmts = {"t": "%.7f", "phi": "%.9f"}
    arr = np.column_stack([cols[k] for k in keys])
    paths = {"csv": out / f"{name}.csv", "setup": out / f"{name}.setup.yaml", "truth": out / f"{name}.truth.json"}
    np.savetxt(
        paths["csv"], arr, fmt=[fmts.get(k, "%.6e") for k in keys], delimiter=",", header=",".join(keys), comments=""
    )
    paths["setup"].write_text(yaml.safe_dump(setup, sort_keys=False))
    paths["truth"].write_text(json.dumps(truth, indent=2) + "\n")
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m independent.mechanics", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="folder the three files are written into")
    ap.add_argument("--effect", default="clean", choices=list(EFFECTS))
    ap.add_argument("--size", type=float, default=1.0, help="effect size, 1 = the nominal size")
    ap.add_argument("--scale", type=float, default=1.0, help="multiplies J, c, f, loads, drive, effects (1e-2 … 1e4)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate-hz", type=float, default=1000.0, help="logger sample rate (200 … 10000 Hz)")
    ap.add_argument("--duration-s", type=float, default=30.0, help="record length (20 … 40 s)")
    ap.add_argument("--cpr", type=int, default=sensors.CPR, help="encoder counts per revolution")
    ap.add_argument(
        "--sigma-mNm",
        type=float,
        default=sensors.TORQUE_SIGMA_NM * 1e3,
        help="torque sensor white noise at scale 1 [mN m]",
    )
    ap.add_argument(
        "--harmonic", type=int, default=None, help="harmonic per rev of periodic_torque (3 or 7) or position_friction"
    )
    ap.add_argument("--no-prony", action="store_true", help="a shaft without the Prony brake")
    ap.add_argument("--nps", action="store_true", help="add the NPS-like load (spring pre-load + friction)")
    ap.add_argument("--load-cell", action="store_true", help="also log the Prony brake's load cell 'torque'")
    ap.add_argument(
        "--drive",
        default="friction_test",
        choices=list(_drive.PROGRAMMES),
        help="drive programme: the friction test (pulses, ramps, rests), a sine, a sum of sines or a "
        "random three-level sequence",
    )
    ap.add_argument(
        "--friction",
        default="switch",
        choices=list(FRICTION_LAWS),
        help="friction law: true stick, integrated phase by phase (switch), or LuGre bristles (lugre)",
    )
    ap.add_argument("--name", default=None, help="file name stem (default from the parameters)")
    a = ap.parse_args(argv)
    if a.harmonic is not None and a.effect == "periodic_torque" and a.harmonic == RIPPLE_HARMONIC:
        ap.error("--harmonic 5 is the torque_ripple effect; periodic_torque takes another harmonic (3 or 7)")
    if a.cpr < 1:
        ap.error(f"--cpr {a.cpr}: must be >= 1")
    try:
        cols, setup, truth = make_record(
            a.effect,
            a.size,
            a.scale,
            a.seed,
            a.rate_hz,
            not a.no_prony,
            a.nps,
            a.duration_s,
            a.cpr,
            a.sigma_mNm * 1e-3,
            load_cell=a.load_cell,
            harmonic=a.harmonic,
            drive=a.drive,
            friction=a.friction,
        )
    except ValueError as e:
        ap.error(str(e))
    name = a.name or record_name(a.effect, a.size, a.scale, a.seed, a.rate_hz, not a.no_prony)
    paths = write_record(a.out, name, cols, setup, truth)
    print(
        f"{paths['csv']}: {truth['samples']} samples, {truth['breakaways']} break-aways, "
        f"slipping {truth['slip_fraction']:.0%} of the time"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
