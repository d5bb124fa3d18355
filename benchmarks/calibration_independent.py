"""``benchctl calibrate`` judged on records of the independent generator (:mod:`independent.mechanics`).

Each case writes one record (CSV + set-up YAML + truth JSON) and then does what a user does::

    benchctl import REC.csv --setup REC.setup.yaml --out RUNS --name CASE
    benchctl calibrate RUNS/<run folder> --format json

and judges the JSON against the truth:

- a record with an effect is **right** when the effect is the first one added and nothing else is
  added. Accepted names: the effect's own; ``torque_offset`` also for ``asymmetric_friction`` without
  a Prony brake or load (static = kinetic: the asymmetry is exactly a constant torque on a rigid
  shaft); ``torque_ripple`` or ``periodic_torque`` with harmonic 5 for the 5/rev ripple;
  ``periodic_torque`` only with the data's harmonic for 3 or 7/rev; ``sqrt_friction`` (no candidate
  models it) is right when nothing is added *and* the JSON's ``unexplained`` list is not empty;
- a **false alarm** is anything added on a clean record;
- on clean records the fitted ``J``, ``c``, ``f`` are compared with the truth (targets 5 / 10 / 10 %);
- the fitted size of a rightly named effect is compared with the truth.

Usage::

    python benchmarks/calibration_independent.py [--quick] [--seeds 5] [--cases clean,backlash] [--jobs 2]
        [--write] [--benchctl PATH] [--legacy-setup] [--out TABLE.md] [--setups] [--perturb K]
        [--friction lugre]

(``python benchmarks/calibration_detection.py --independent ...`` runs this). ``--legacy-setup``
measures a benchctl without ``import --setup``: the record is imported bare and the set-up written
into the run's ``manifest.json`` under ``protocol.bench`` (no brake: levels 0). The per-case table
goes to stdout, then the summary; the last line is the summary as JSON.

``--perturb K`` measures how much a verdict depends on the record's last digits: every case is
also calibrated on ``K`` copies whose drive torque is multiplied by ``1 + PERTURB_REL · N(0, 1)``
(one noise draw per copy and sample), far below the sensor noise. A copy *agrees* when it adds the
same effects as the unperturbed record; the summary gives the share of cases on which every copy
agrees and the spread of the fitted ``J``.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from independent.lugre import SUPPORTED as LUGRE_EFFECTS  # noqa: E402
from independent.mechanics import EFFECTS, FRICTION_LAWS, make_record, record_name, write_record  # noqa: E402

DOC = ROOT / "docs" / "calibration.md"
BEGIN, END = "<!-- independent-table:begin -->", "<!-- independent-table:end -->"
#: markers of the table of the set-ups outside the matrix (``--setups``)
SETUPS_BEGIN, SETUPS_END = "<!-- independent-setups:begin -->", "<!-- independent-setups:end -->"
SCALES = (1.0, 100.0, 1e4)
SIZES = (0.5, 1.0)
#: record length [s]: the shortest the generator makes (20-40 s), so that 115 cases stay near 40 CPU min
DURATION_S = 20.0
EFFECT_NAMES = [e for e in EFFECTS if e != "clean"]
#: a calibrate ended by a signal (rc < 0: killed from outside, e.g. on a shared machine) is run again this often
SIGNAL_RETRIES = 2
#: targets of the clean records' fitted parameters (relative error)
TARGETS = {"J": 0.05, "c": 0.10, "f": 0.10}
#: an error within this many of the reported standard errors is one the user was told to expect
COVERAGE_SIGMAS = 2.0
#: relative size of ``--perturb``'s change to the drive torque: ``1e-6`` is the last of the seven
#: digits the generator writes and four orders below the torque sensors' noise (0.1 mN m on a few mN m)
PERTURB_REL = 1e-6


def matrix(
    seeds: int,
    quick: bool = False,
    only: set[str] | None = None,
    sizes=SIZES,
    effect_scales=SCALES,
    duration_s: float = DURATION_S,
) -> list[dict]:
    """The case matrix.

    Clean: every scale, ``seeds`` seeds each, with the brake for even ``seed + scale index`` (so both
    set-ups meet every scale and each has at least ``seeds`` records over the scales), and clean 1×
    records at 200 Hz and 10 kHz (brake for even seeds). Effects: each at ``sizes``, ``seeds`` seeds
    each; seed k runs at scale ``effect_scales[k % len]`` and with the brake for even k, so every effect
    meets every scale and both set-ups. ``quick``: clean with and without the brake at every scale,
    one effect size (1.0), the effects at 1×, each seed with and without the brake.
    """
    cases = []

    def case(effect, size, scale, seed, rate, prony):
        cases.append(
            dict(effect=effect, size=size, scale=scale, seed=seed, rate_hz=rate, prony=prony, duration_s=duration_s)
        )

    for i, scale in enumerate(SCALES):
        for s in range(seeds):
            for prony in (True, False) if quick else ((s + i) % 2 == 0,):
                case("clean", 0.0, scale, s, 1000.0, prony)
    for rate in (200.0, 10_000.0):
        for s in range(seeds):
            case("clean", 0.0, 1.0, s, rate, s % 2 == 0)
    for e in EFFECT_NAMES:
        for size in (1.0,) if quick else sizes:
            for s in range(seeds):
                if quick:
                    for prony in (True, False):
                        case(e, size, 1.0, s, 1000.0, prony)
                else:
                    case(e, size, effect_scales[s % len(effect_scales)], s, 1000.0, s % 2 == 0)
    if only:
        cases = [c for c in cases if c["effect"] in only]
    return cases


#: Set-ups and records outside the matrix (``--setups``): the NPS-like load instead of the brake, a
#: load-cell column, other encoders, five times the sensor noise, a longer record, a smaller scale,
#: other harmonics, other rates with an effect, LuGre bristle friction instead of true stick
#: (:mod:`independent.lugre`); one seed each, seeds the matrix does not use.
#: ``(label, case fields, generator options)``
SETUPS = [
    ("NPS load", dict(effect="clean", size=0.0, scale=1.0, seed=11, prony=False), dict(nps=True)),
    ("NPS load", dict(effect="clean", size=0.0, scale=100.0, seed=35, prony=False), dict(nps=True)),
    ("NPS load", dict(effect="torque_offset", size=1.0, scale=1.0, seed=31, prony=False), dict(nps=True)),
    ("NPS load", dict(effect="coulomb_friction", size=1.0, scale=1.0, seed=32, prony=False), dict(nps=True)),
    ("NPS load", dict(effect="torque_ripple", size=1.0, scale=1.0, seed=33, prony=False), dict(nps=True)),
    ("NPS load", dict(effect="asymmetric_friction", size=1.0, scale=1.0, seed=34, prony=False), dict(nps=True)),
    (
        "NPS load, 4/rev",
        dict(effect="position_friction", size=1.0, scale=1.0, seed=21, prony=False),
        dict(nps=True, harmonic=4),
    ),
    ("load cell", dict(effect="clean", size=0.0, scale=1.0, seed=12, prony=True), dict(load_cell=True)),
    ("load cell", dict(effect="clean", size=0.0, scale=100.0, seed=39, prony=True), dict(load_cell=True)),
    ("load cell", dict(effect="stribeck_friction", size=1.0, scale=1000.0, seed=22, prony=True), dict(load_cell=True)),
    ("500 counts/rev", dict(effect="clean", size=0.0, scale=1.0, seed=13, prony=True), dict(cpr=500)),
    ("500 counts/rev", dict(effect="torque_offset", size=1.0, scale=1.0, seed=38, prony=True), dict(cpr=500)),
    ("20000 counts/rev", dict(effect="clean", size=0.0, scale=1.0, seed=14, prony=True), dict(cpr=20000)),
    ("5x torque noise", dict(effect="clean", size=0.0, scale=1.0, seed=15, prony=True), dict(sigma_Nm=5e-4)),
    ("40 s", dict(effect="clean", size=0.0, scale=1.0, seed=16, prony=True, duration_s=40.0), {}),
    ("40 s", dict(effect="backlash", size=1.0, scale=1.0, seed=37, prony=True, duration_s=40.0), {}),
    ("scale 0.01", dict(effect="clean", size=0.0, scale=0.01, seed=18, prony=True), {}),
    ("scale 0.01", dict(effect="torque_ripple", size=1.0, scale=0.01, seed=36, prony=True), {}),
    ("7/rev", dict(effect="periodic_torque", size=1.0, scale=1.0, seed=17, prony=True), dict(harmonic=7)),
    ("1/rev", dict(effect="periodic_torque", size=1.0, scale=1.0, seed=40, prony=True), dict(harmonic=1)),
    ("200 Hz", dict(effect="torque_offset", size=1.0, scale=1.0, seed=19, prony=True, rate_hz=200.0), {}),
    ("10 kHz", dict(effect="torque_ripple", size=1.0, scale=100.0, seed=20, prony=True, rate_hz=10_000.0), {}),
    ("sine drive", dict(effect="clean", size=0.0, scale=1.0, seed=51, prony=True), dict(drive="sine")),
    ("sine drive", dict(effect="coulomb_friction", size=1.0, scale=1.0, seed=52, prony=True), dict(drive="sine")),
    ("sine drive", dict(effect="torque_ripple", size=1.0, scale=100.0, seed=53, prony=True), dict(drive="sine")),
    ("sine drive", dict(effect="asymmetric_friction", size=1.0, scale=1.0, seed=54, prony=False), dict(drive="sine")),
    ("multisine drive", dict(effect="clean", size=0.0, scale=1.0, seed=55, prony=False), dict(drive="multisine")),
    (
        "multisine drive",
        dict(effect="torque_offset", size=1.0, scale=1.0, seed=56, prony=True),
        dict(drive="multisine"),
    ),
    (
        "multisine drive",
        dict(effect="periodic_torque", size=1.0, scale=1.0, seed=57, prony=True),
        dict(drive="multisine", harmonic=3),
    ),
    ("3-level drive", dict(effect="clean", size=0.0, scale=1.0, seed=58, prony=True), dict(drive="prbs")),
    ("3-level drive", dict(effect="coulomb_friction", size=1.0, scale=1.0, seed=59, prony=True), dict(drive="prbs")),
    ("3-level drive", dict(effect="torque_ripple", size=1.0, scale=1.0, seed=60, prony=False), dict(drive="prbs")),
    ("LuGre friction", dict(effect="clean", size=0.0, scale=1.0, seed=61, prony=True), dict(friction="lugre")),
    ("LuGre friction", dict(effect="clean", size=0.0, scale=100.0, seed=62, prony=False), dict(friction="lugre")),
    ("LuGre friction", dict(effect="clean", size=0.0, scale=1.0, seed=63, prony=False), dict(friction="lugre")),
    (
        "LuGre friction",
        dict(effect="coulomb_friction", size=1.0, scale=1.0, seed=64, prony=True),
        dict(friction="lugre"),
    ),
    ("LuGre friction", dict(effect="torque_offset", size=1.0, scale=1.0, seed=65, prony=True), dict(friction="lugre")),
    ("LuGre friction", dict(effect="torque_ripple", size=1.0, scale=1.0, seed=66, prony=False), dict(friction="lugre")),
]


def setup_cases(duration_s: float = DURATION_S) -> list[dict]:
    """The :data:`SETUPS` as cases (``setup`` the label, ``options`` the generator's extra arguments)."""
    return [dict(dict(rate_hz=1000.0, duration_s=duration_s), **c, setup=label, options=o) for label, c, o in SETUPS]


def _cpu() -> float:
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def run_case(case: dict, benchctl: str, legacy: bool, keep: Path | None = None) -> dict:
    """Write the record, import it, calibrate it; the parsed JSON (or the failure) with the truth."""
    c0 = _cpu()
    tmp = Path(tempfile.mkdtemp(prefix="calib-indep-"))
    name = record_name(case["effect"], case["size"], case["scale"], case["seed"], case["rate_hz"], case["prony"])
    if case.get("options"):
        name += "_" + "_".join(
            k if v is True else f"{k}-{v}" if isinstance(v, str) else f"{k}{v:g}"
            for k, v in sorted(case["options"].items())
        )
    out = {"case": case, "name": name}
    try:
        cols, setup, truth = make_record(
            case["effect"],
            case["size"],
            case["scale"],
            case["seed"],
            case["rate_hz"],
            case["prony"],
            duration_s=case.get("duration_s", DURATION_S),
            **case.get("options", {}),
        )
        out["truth"] = truth
        if case.get("perturb"):
            rng = np.random.default_rng(case["perturb"])
            td = np.asarray(cols["torque_drive"], dtype=float)
            cols["torque_drive"] = td * (1.0 + PERTURB_REL * rng.standard_normal(td.size))
            name += f"_p{case['perturb']}"
            out["name"] = name
        paths = write_record(keep or tmp, name, cols, setup, truth)
        runs = tmp / "runs"
        cmd = [
            benchctl,
            "import",
            str(paths["csv"]),
            "--out",
            str(runs),
            "--name",
            re.sub(r"[^A-Za-z0-9_.-]", "-", name),
        ]
        if not legacy:
            cmd[3:3] = ["--setup", str(paths["setup"])]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            out.update(rc=p.returncode, stage="import", error=(p.stderr or p.stdout).strip().splitlines()[:8])
            return out
        run_dir = next(d for d in runs.iterdir() if d.is_dir())
        if legacy:
            _legacy_manifest(run_dir, setup)
        for attempt in range(1 + SIGNAL_RETRIES):
            p = subprocess.run(
                [benchctl, "calibrate", str(run_dir), "--format", "json"], capture_output=True, text=True
            )
            if p.returncode >= 0:
                break
            out["killed"] = attempt + 1  # ended by a signal from outside (a shared machine): run it again
        out["rc"] = p.returncode
        if p.returncode != 0:
            out.update(stage="calibrate", error=(p.stderr or p.stdout).strip().splitlines()[:8])
            return out
        try:
            out["result"] = json.loads(p.stdout)
        except json.JSONDecodeError as e:
            out.update(rc=3, stage="calibrate", error=[f"output is not JSON: {e}", p.stdout[:200]])
        return out
    except Exception as e:  # a case that cannot run is a row of the table, not the end of the benchmark
        out.update(rc=3, stage=out.get("stage", "generate"), error=[f"{type(e).__name__}: {e}"])
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        out["cpu_s"] = _cpu() - c0


def _legacy_manifest(run_dir: Path, setup: dict) -> None:
    """The set-up into ``manifest.json``'s ``protocol.bench`` (a benchctl without ``import --setup``)."""
    mpath = run_dir / "manifest.json"
    m = json.loads(mpath.read_text())
    bench = dict(setup["bench"])
    if bench.get("prony_brake") is None:
        bench["prony_brake"] = {"static_mNm": 0.0, "kinetic_mNm": 0.0, "trial_scatter_rel": 0.0}
    m.setdefault("protocol", {})["bench"] = bench
    mpath.write_text(json.dumps(m, indent=2))


# ------------------------------------------------------------------------------ judging
def _num(v):
    if isinstance(v, dict):
        v = v.get("value")
    return float(v) if isinstance(v, (int, float)) and v is not None else None


def _harmonic(params: dict):
    for k, v in (params or {}).items():
        if "harmonic" in k:
            return _num(v)
    return None


def _accepts(truth: dict, name: str, params: dict) -> bool:
    exp = truth["expected"]
    if name not in exp:
        return False
    want = exp[name].get("harmonic")
    if want is not None and name == "periodic_torque":
        h = _harmonic(params)
        return h is not None and round(h) == want
    return True


def _fitted_size(name: str, params: dict, key: str):
    """The fitted counterpart of the truth's ``key`` in the effect's parameters (None: not reported)."""
    params = params or {}
    if key in params:
        return _num(params[key])
    if key == "amplitude_Nm" and "sin_Nm" in params and "cos_Nm" in params:
        return math.hypot(_num(params["sin_Nm"]), _num(params["cos_Nm"]))
    cand = [k for k in params if "harmonic" not in k and "phase" not in k and "speed" not in k]
    amp = [k for k in cand if "amplitude" in k or "excess" in k]
    if amp:
        return _num(params[amp[0]])
    return _num(params[cand[0]]) if len(cand) == 1 else None


def judge(r: dict) -> dict:
    """Right/wrong, what was added, the fitted parameters' and size's errors."""
    case, truth = r["case"], r.get("truth") or {}
    j = {"right": False, "added": [], "false_alarm": False, "detail": ""}
    if r.get("rc") != 0 or "result" not in r:
        j["detail"] = (
            f"exit {r.get('rc')} at {r.get('stage')}: " + " ".join(x.strip() for x in r.get("error") or [])[:300]
        )
        return j
    res = r["result"]
    added = list(res.get("added") or [])
    effs = (res.get("final") or {}).get("effects") or {}
    j["added"] = added
    j["verdict"] = res.get("verdict")
    j["warnings"] = list(res.get("warnings") or [])
    j["unexplained"] = list(res.get("unexplained") or [])
    params = (res.get("final") or {}).get("params") or {}
    sh = truth["shaft"]
    j["param_err"] = {
        k: (_num(params[k]) / sh[k] - 1.0) if k in params and _num(params[k]) is not None and sh[k] else None
        for k in ("J", "c", "f")
    }
    # the reported 1σ relative to the truth: an error within 2σ is one the user was told to expect
    j["param_se"] = {
        k: (float(params[k]["se"]) / sh[k])
        if isinstance(params.get(k), dict) and params[k].get("se") is not None and sh[k]
        else None
        for k in ("J", "c", "f")
    }
    if case["effect"] == "clean":
        j["false_alarm"] = bool(added)
        j["right"] = not added
    elif case["effect"] == "sqrt_friction":
        j["right"] = not added and bool(j["unexplained"])
    elif added:
        first = added[0]
        j["right"] = len(added) == 1 and _accepts(truth, first, effs.get(first))
        if _accepts(truth, first, effs.get(first)):
            exp = truth["expected"][first]
            key = next(k for k in exp if k not in ("harmonic",))
            fit = _fitted_size(first, effs.get(first), key)
            if fit is not None and exp[key]:
                sign_free = key in ("amplitude_Nm",)
                j["size_err"] = (abs(fit) if sign_free else fit) / (abs(exp[key]) if sign_free else exp[key]) - 1.0
    diag = res.get("diagnosis") or []
    j["ranked_first"] = diag[0].get("effect") if diag and isinstance(diag[0], dict) else None
    return j


# ------------------------------------------------------------------------------ tables
def _pct(x):
    return "-" if x is None else f"{100 * x:+.1f} %"


def _err(j: dict, k: str) -> str:
    """A parameter's error against the truth, with the calibration's own 1σ beside it."""
    e, se = (j.get("param_err") or {}).get(k), (j.get("param_se") or {}).get(k)
    return _pct(e) + (f" (σ {100 * se:.1f} %)" if e is not None and se is not None else "")


def case_row(r: dict, j: dict) -> str:
    c = r["case"]
    ok = "yes" if j["right"] else ("FALSE ALARM" if j["false_alarm"] else "no")
    extra = j["detail"] or "; ".join(
        filter(
            None,
            [
                f"set-up: {c['setup']}" if c.get("setup") else "",
                f"verdict {j.get('verdict')}" if j.get("verdict") else "",
                "unexplained: "
                + "; ".join(u.get("text", str(u)) if isinstance(u, dict) else str(u) for u in j["unexplained"])
                if j.get("unexplained")
                else "",
                f"{len(j.get('warnings') or [])} warning(s)" if j.get("warnings") else "",
            ],
        )
    )
    return (
        f"| {c['effect']} | {c['size']:g} | {c['scale']:g} | {'yes' if c['prony'] else 'no'} | {c['rate_hz']:g} | "
        f"{c['seed']} | {ok} | {', '.join(j['added']) or '-'} | {_err(j, 'J')} | {_err(j, 'c')} | "
        f"{_err(j, 'f')} | {_pct(j.get('size_err'))} | {r.get('cpu_s', 0):.0f} s | {extra[:300]} |"
    )


CASE_HEAD = [
    "| effect | size | scale | brake | rate Hz | seed | right | added | J err | c err | f err | size err | CPU | notes |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
]


def summary(rows: list[tuple[dict, dict]]) -> dict:
    eff = [(r, j) for r, j in rows if r["case"]["effect"] != "clean"]
    clean = [(r, j) for r, j in rows if r["case"]["effect"] == "clean"]
    s = {
        "cases": len(rows),
        "detection_rate": (sum(j["right"] for _, j in eff) / len(eff)) if eff else None,
        "detection_right": sum(j["right"] for _, j in eff),
        "detection_cases": len(eff),
        "false_alarm_rate": (sum(j["false_alarm"] for _, j in clean) / len(clean)) if clean else None,
        "false_alarms": sum(j["false_alarm"] for _, j in clean),
        "clean_cases": len(clean),
        "failed_runs": sum(1 for r, _ in rows if r.get("rc") != 0),
        "cpu_s": sum(r.get("cpu_s", 0) for r, _ in rows),
    }
    per_scale = {}
    for r, j in clean:
        key = f"{r['case']['scale']:g}x"
        for k, v in (j.get("param_err") or {}).items():
            if v is not None:
                per_scale.setdefault(key, {}).setdefault(k, []).append(abs(v))
    s["clean_param_err_max"] = {sc: {k: max(v) for k, v in d.items()} for sc, d in per_scale.items()}
    s["clean_param_err_median"] = {sc: {k: sorted(v)[len(v) // 2] for k, v in d.items()} for sc, d in per_scale.items()}
    s["clean_within_targets"] = (
        sum(
            1
            for _, j in clean
            if j.get("param_err")
            and all(j["param_err"].get(k) is not None and abs(j["param_err"][k]) <= t for k, t in TARGETS.items())
        )
        / len(clean)
        if clean
        else None
    )
    cover = {}
    for _, j in clean:
        for k, e in (j.get("param_err") or {}).items():
            se = (j.get("param_se") or {}).get(k)
            if e is not None and se is not None and math.isfinite(se):
                cover.setdefault(k, []).append(abs(e) <= COVERAGE_SIGMAS * se)
    s["clean_within_2se"] = {k: sum(v) / len(v) for k, v in cover.items()}
    by = defaultdict(list)
    for r, j in eff:
        by[f"{r['case']['effect']}@{r['case']['size']:g}"].append(j)
    s["by_effect"] = {
        k: {
            "right": sum(j["right"] for j in v),
            "n": len(v),
            "added": dict(Counter(a for j in v for a in j["added"])),
            "size_err_median": (
                sorted(abs(j["size_err"]) for j in v if "size_err" in j)[len([j for j in v if "size_err" in j]) // 2]
                if any("size_err" in j for j in v)
                else None
            ),
        }
        for k, v in by.items()
    }
    return s


def group_table(rows: list[tuple[dict, dict]]) -> list[str]:
    """One line per case group (effect, size, brake, scale, rate): rights out of seeds, what was added."""
    g = defaultdict(list)
    for r, j in rows:
        c = r["case"]
        g[(c["effect"], c["size"], c["prony"], c["scale"] if c["effect"] == "clean" else None, c["rate_hz"])].append(
            (r, j)
        )
    lines = [
        "| effect | size | brake | scale | rate Hz | right / seeds | added (count) | max abs J / c / f err | "
        "median abs size err | failed runs |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (e, size, prony, scale, rate), v in g.items():
        added = Counter(a for _, j in v for a in j["added"])
        errs = {
            k: [abs(j["param_err"][k]) for _, j in v if (j.get("param_err") or {}).get(k) is not None]
            for k in ("J", "c", "f")
        }
        pe = " / ".join(f"{100 * max(x):.1f} %" if x else "-" for x in errs.values()) if e == "clean" else "-"
        se = sorted(abs(j["size_err"]) for _, j in v if "size_err" in j)
        scales = sorted({r["case"]["scale"] for r, _ in v})
        lines.append(
            f"| {e} | {size:g} | {'yes' if prony else 'no'} | {', '.join(f'{x:g}' for x in scales)} | {rate:g} | "
            f"{sum(j['right'] for _, j in v)} / {len(v)} | "
            f"{', '.join(f'{a} ({n})' for a, n in added.most_common()) or '-'} | {pe} | "
            f"{f'{100 * se[len(se) // 2]:.0f} %' if se else '-'} | {sum(1 for r, _ in v if r.get('rc') != 0)} |"
        )
    return lines


def summary_lines(s: dict) -> list[str]:
    def rate(a, b):
        return f"{a}/{b} ({100 * a / b:.0f} %)" if b else "-"

    out = [
        f"detection: {rate(s['detection_right'], s['detection_cases'])} right (target ≥ 90 %); "
        f"false alarms on clean records: {rate(s['false_alarms'], s['clean_cases'])} (target 0); "
        f"runs that did not complete: {s['failed_runs']}; CPU {s['cpu_s'] / 60:.1f} min"
    ]
    for sc, d in s["clean_param_err_max"].items():
        out.append(
            f"clean {sc}: max |error| "
            + ", ".join(f"{k} {100 * v:.1f} %" for k, v in d.items())
            + " (targets J 5 %, c 10 %, f 10 %)"
        )
    if s["clean_within_targets"] is not None:
        out.append(f"clean records with J, c, f all within targets: {100 * s['clean_within_targets']:.0f} %")
    if s.get("clean_within_2se"):
        out.append(
            "clean records whose error is within 2 reported σ: "
            + ", ".join(f"{k} {100 * v:.0f} %" for k, v in s["clean_within_2se"].items())
        )
    return out


def perturb_summary(rows: list[tuple[dict, dict]]) -> tuple[list[str], dict]:
    """Per record, the verdicts of its perturbed copies against its own: lines and a JSON summary.

    A copy agrees when it adds the same effects in the same order as copy 0 (the record as written);
    a record is stable when every copy agrees. The ``J`` spread is the range of the copies' fitted
    ``J`` relative to the truth.
    """
    groups: dict[str, list[tuple[dict, dict]]] = defaultdict(list)
    for r, j in rows:
        key = json.dumps({k: v for k, v in r["case"].items() if k != "perturb"}, sort_keys=True, default=str)
        groups[key].append((r, j))
    lines = ["| record | copies | verdicts (added) | agree | J error range |", "|---|---|---|---|---|"]
    stable = 0
    spreads = []
    for members in groups.values():
        members.sort(key=lambda rj: rj[0]["case"].get("perturb", 0))
        ref = members[0][1]
        verdicts = Counter(" + ".join(j["added"]) or ("-" if "result" in r else "failed") for r, j in members)
        agree = sum(j["added"] == ref["added"] for _r, j in members)
        stable += agree == len(members)
        jerr = [j["param_err"]["J"] for _r, j in members if (j.get("param_err") or {}).get("J") is not None]
        if jerr:
            spreads.append(max(jerr) - min(jerr))
        rng = f"{100 * min(jerr):+.1f} … {100 * max(jerr):+.1f} %" if jerr else "-"
        name = members[0][0]["name"]
        vtxt = ", ".join(f"{v} ×{n}" for v, n in verdicts.most_common())
        lines.append(f"| {name} | {len(members)} | {vtxt} | {agree}/{len(members)} | {rng} |")
    n = len(groups)
    lines.append("")
    lines.append(
        f"records whose copies all agree: {stable}/{n}; median J spread "
        f"{100 * float(np.median(spreads)) if spreads else float('nan'):.2f} %, max "
        f"{100 * max(spreads) if spreads else float('nan'):.2f} %"
    )
    return lines, {"records": n, "stable": stable, "J_spread_max": max(spreads) if spreads else None}


def _measured_line(argv, n: int, cpu_s: float, wall_s: float | None) -> str:
    args = " ".join(sys.argv[1:] if argv is None else argv)
    wall = f", {wall_s / 60:.0f} min wall" if wall_s else ""
    return (
        f"Measured with `python benchmarks/calibration_independent.py {args}` on {time.strftime('%Y-%m-%d')}: "
        f"{n} cases, {cpu_s / 60:.0f} CPU min{wall}."
    )


def _tables_from_results(files: list[Path], write: bool, out: Path | None) -> int:
    """The tables of earlier runs' ``--results`` files; a case in a later file replaces the same case in an
    earlier one (a part of the matrix measured again)."""
    by_case: dict[str, tuple[dict, dict]] = {}
    for f in files:
        for line in Path(f).read_text().splitlines():
            if line.strip():
                d = json.loads(line)
                key = json.dumps(d["run"]["case"], sort_keys=True)
                by_case[key] = (d["run"], d["judged"])
    rows = list(by_case.values())
    s = summary(rows)
    if rows and all(r["case"].get("setup") for r, _ in rows):
        return _setups_tables(rows, s, write, out, "--from-results FILE...")
    glines, slines = group_table(rows), summary_lines(s)
    print("\n".join(glines + [""] + slines))
    # what the measuring runs were, from the cases themselves
    seeds = sorted({r["case"]["seed"] for r, _ in rows})
    durations = sorted({f"{r['case']['duration_s']:g}" for r, _ in rows})
    head = (
        f"Built with `python benchmarks/calibration_independent.py --from-results FILE...` from the "
        f"`--results` files of the measuring runs (seeds {seeds[0]}–{seeds[-1]}, {'/'.join(durations)} s "
        f"records): {len(rows)} cases, {s['cpu_s'] / 60:.0f} CPU min, on {time.strftime('%Y-%m-%d')}."
    )
    _write_tables([head, ""] + glines + [""] + slines, rows, out, write)
    print(json.dumps(s, default=float))
    return 0


def _setups_tables(rows: list, s: dict, write: bool, out: Path | None, how: str) -> int:
    """The per-case table of a ``--setups`` run (one record per set-up) and its summary."""
    durations = sorted({r["case"]["duration_s"] for r, _ in rows})
    lines = [
        f"Measured with `python benchmarks/calibration_independent.py --setups` ({how}) on "
        f"{time.strftime('%Y-%m-%d')}: {len(rows)} records of {'/'.join(f'{d:g}' for d in durations)} s, one "
        f"seed each, {s['cpu_s'] / 60:.0f} CPU min.",
        "",
        *CASE_HEAD,
        *[case_row(r, j) for r, j in rows],
        "",
        *summary_lines(s)[:1],
    ]
    print("\n".join(lines))
    _write_tables(lines, rows, out, write, (SETUPS_BEGIN, SETUPS_END), per_case=False)
    print(json.dumps(s, default=float))
    return 0


def _write_tables(
    doc_lines: list[str], rows: list, out: Path | None, write: bool, markers=(BEGIN, END), per_case: bool = True
) -> None:
    """The tables to ``out`` (with the per-case rows unless ``doc_lines`` are those already) and, with
    ``write``, between the ``markers`` of the doc."""
    if out:
        cases = ["", "## Per case", "", *CASE_HEAD, *[case_row(r, j) for r, j in rows]] if per_case else []
        out.write_text("\n".join(["# Independent-generator calibration table", "", *doc_lines, *cases, ""]))
    if write:
        DOC.write_text(_replace(DOC.read_text() if DOC.exists() else "", doc_lines, markers))


def _replace(text: str, lines: list[str], markers=(BEGIN, END)) -> str:
    begin, end = markers
    table = begin + "\n" + "\n".join(lines) + "\n" + end
    if begin not in text:
        return text.rstrip("\n") + "\n\n" + table + "\n"
    return re.sub(re.escape(begin) + ".*?" + re.escape(end), lambda m: table, text, flags=re.S)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="calibration_independent.py", description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds per case (default 5)")
    ap.add_argument("--cases", default=None, help="effects to run, comma-separated (clean and/or effect names)")
    ap.add_argument("--jobs", type=int, default=1, help="cases in parallel")
    ap.add_argument("--quick", action="store_true", help="one effect size; effects at 1x, with and without the brake")
    ap.add_argument(
        "--setups",
        action="store_true",
        help="instead of the matrix, the set-ups and records outside it (SETUPS: an NPS load, a load "
        "cell, other encoders, more noise, other drives, ...), one record each",
    )
    ap.add_argument(
        "--friction",
        default="switch",
        choices=list(FRICTION_LAWS),
        help="the generator's friction law for the matrix: true stick (switch) or LuGre bristles (lugre: "
        "the effects it carries only)",
    )
    ap.add_argument(
        "--label",
        default=None,
        help="with --setups: only the set-ups whose label contains this text (e.g. LuGre)",
    )
    ap.add_argument("--sizes", default=None, help="effect sizes, comma-separated (default 0.5,1)")
    ap.add_argument("--effect-scales", default=None, help="scales the effect cases cycle through (default 1,100,1e4)")
    ap.add_argument("--duration-s", type=float, default=DURATION_S, help="record length (20 … 40 s)")
    ap.add_argument("--write", action="store_true", help="regenerate the marked table in docs/calibration.md")
    ap.add_argument("--benchctl", default=None, help="benchctl executable (default: the one beside this Python)")
    ap.add_argument(
        "--legacy-setup",
        action="store_true",
        help="import without --setup and write the set-up into manifest.json (a benchctl without it)",
    )
    ap.add_argument(
        "--perturb",
        type=int,
        default=0,
        metavar="K",
        help="also calibrate K copies of each record whose drive torque differs in the last digit "
        "(PERTURB_REL) and report whether the verdicts agree",
    )
    ap.add_argument("--out", type=Path, default=None, help="also write the tables (markdown) to this file")
    ap.add_argument("--keep", type=Path, default=None, help="keep the records in this folder")
    ap.add_argument(
        "--results",
        type=Path,
        default=None,
        help="append each case's judgement as a JSON line to this file as it completes",
    )
    ap.add_argument(
        "--from-results",
        type=Path,
        nargs="+",
        default=None,
        metavar="FILE",
        help="build the tables from --results files instead of running (a case in a later file "
        "replaces the same case in an earlier one)",
    )
    a = ap.parse_args(argv)
    if a.from_results:
        return _tables_from_results(a.from_results, a.write, a.out)
    only = set(x.strip() for x in a.cases.split(",")) if a.cases else None
    if only and not only <= set(EFFECTS):
        ap.error(f"--cases: unknown {', '.join(sorted(only - set(EFFECTS)))}; choose from {', '.join(EFFECTS)}")
    if a.seeds < 1 or a.jobs < 1:
        ap.error("--seeds and --jobs must be >= 1")
    benchctl = a.benchctl or shutil.which("benchctl", path=str(Path(sys.executable).parent)) or shutil.which("benchctl")
    if not benchctl:
        ap.error("no benchctl executable found: pass --benchctl PATH")
    try:
        sizes = tuple(float(x) for x in a.sizes.split(",")) if a.sizes else SIZES
        escales = tuple(float(x) for x in a.effect_scales.split(",")) if a.effect_scales else SCALES
    except ValueError as e:
        ap.error(f"--sizes/--effect-scales: {e}")
    if not 20.0 <= a.duration_s <= 40.0:
        ap.error(f"--duration-s {a.duration_s:g}: the generator makes 20 … 40 s records")
    cases = setup_cases(a.duration_s) if a.setups else matrix(a.seeds, a.quick, only, sizes, escales, a.duration_s)
    if a.setups and only:
        cases = [c for c in cases if c["effect"] in only]
    if a.label:
        if not a.setups:
            ap.error("--label selects set-ups: use it with --setups")
        cases = [c for c in cases if a.label.lower() in c["setup"].lower()]
    if a.friction != "switch":
        if a.setups:
            ap.error("--friction applies to the matrix; the set-ups name their own (--label LuGre)")
        cases = [dict(c, options={"friction": a.friction}) for c in cases if c["effect"] in LUGRE_EFFECTS]
    if a.perturb < 0:
        ap.error("--perturb must be >= 0")
    if a.perturb:
        cases = [dict(c, perturb=k) for c in cases for k in range(a.perturb + 1)]
    print(
        f"{len(cases)} cases, benchctl {benchctl}{' (legacy set-up in the manifest)' if a.legacy_setup else ''}",
        flush=True,
    )
    print("\n".join(CASE_HEAD), flush=True)
    t0 = time.time()
    rows = []
    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        futs = [ex.submit(run_case, c, benchctl, a.legacy_setup, a.keep) for c in cases]
        for f in futs:
            r = f.result()
            j = judge(r)
            rows.append((r, j))
            print(case_row(r, j), flush=True)
            if a.results:
                with a.results.open("a") as fh:
                    slim = {k: v for k, v in r.items() if k != "result"}
                    fh.write(json.dumps({"run": slim, "judged": j}, default=float) + "\n")
    if a.perturb:
        plines, pstats = perturb_summary(rows)
        print()
        print("\n".join(plines))
        print(json.dumps(pstats, default=float))
        return 0
    s = summary(rows)
    s["wall_s"] = time.time() - t0
    if a.setups:
        return _setups_tables(rows, s, a.write, a.out, f"{s['wall_s'] / 60:.0f} min wall")
    s["benchctl"] = benchctl
    s["legacy_setup"] = a.legacy_setup
    print()
    glines = group_table(rows)
    print("\n".join(glines))
    print()
    slines = summary_lines(s)
    print("\n".join(slines))
    _write_tables(
        [_measured_line(argv, len(rows), s["cpu_s"], s["wall_s"]), ""] + glines + [""] + slines, rows, a.out, a.write
    )
    print(json.dumps(s, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
