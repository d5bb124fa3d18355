"""Calibration: fit the thesis model to measured data, find the effect it lacks, add it, report before/after.

Public API
----------
``calibrate(run, effects=None, write=True, log=None) -> dict``
    ``run``: a run folder (path) or a ``RunData``-like object. ``effects``: the
    candidate effect names (default: every library effect that applies to the
    data). Returns the JSON document of ``benchctl calibrate --format json``; with
    ``write`` the run folder gets ``calibration.json`` and ``calibration/``.
``CalibrationDataError``
    Raised for data that cannot be calibrated (message says what is missing).

Modules: :mod:`.data` (preparation and checks), :mod:`.mechanics` (eq. 3.15 on
mechanics-only data), :mod:`.full_bench` (full-bench data split by subsystem: the
mechanics by :mod:`.shaft`, the shaft driven by the measured port pressures, the
pneumatics by :mod:`.bench`, multiple shooting through the simulator), :mod:`.residuals`
(diagnostics incl. Billings & Voon), :mod:`.rounds` (candidates, BIC ranking,
round loop), :mod:`.report` (JSON, figures, report section), :mod:`.synth`
(synthetic runs with one effect on, for tests and the benchmark).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from analysis.calibration.data import CalibrationDataError, prepare

__all__ = ["calibrate", "CalibrationDataError", "known_effects"]

#: per-candidate checks besides the score a problem may report (:meth:`.full_bench.FullBenchProblem.consistent`)
CONSISTENCY_KEYS = (
    "windows_better",
    "windows_worse",
    "windows",
    "size",
    "resolution",
    "size_unit",
    "est_cost_ratio",
    "delta_score_est",
    "fits_estimation",
    "over",
    "supported",
    "support",
)


MISFIT_FACTOR = 20.0
"""A model whose validation angle error exceeds this many times what the sensors explain
(:meth:`.mechanics_problem.MechanicsProblem.resolution`: the encoder's q/√12, or the drive torque's noise carried
through the shaft) does not fit the record: its verdict is "no conclusion". Measured on clean records of the
independent generator (0.1 mN m load cell, thesis shaft): the nominal model's error is 0.7 times that floor at
1 kHz (0.68° against 1.04°), 0.8 at 200 Hz, 4.7 at 10 kHz (1.52° against 0.32°: the sensor's drift, which does
not shrink with the sample period); the simulator's clean records give no warning
(tests/test_calibration_mechanics.py). A brake declared for a shaft that had none collapses the data's J and
with it the floor: :data:`MIN_FIT_PCT` catches that."""


MIN_FIT_PCT = 50.0
"""A final model that explains less than this share of the angle's course within the validation windows
(fit % of the angle increments) does not fit the record either: the sensors' floor can be large when the
start values are degenerate (a declared brake that leaves the shaft no friction of its own makes the
IDIM-LS J and f collapse, and with them the torque-noise term of the floor). Fitting models on the
detection benchmark's records explain 95–98 %; a brake declared for a shaft that had none, −3 %."""


def _warnings(problem, res) -> tuple[list[str], list[str]]:
    """Why the result is no conclusion (parameters on a bound of the fit, a model that does not fit the
    record), and the effects the rounds would have added."""
    from analysis.calibration import rounds

    warns = []
    for which in ("nominal", "final"):
        for name in res[which].get("on_bound") or []:
            w = f"{name} of the {which} model ended on a bound of the fit (the model cannot describe the record there)"
            if w not in warns:
                warns.append(w)
    if hasattr(problem, "resolution"):
        floor = problem.resolution(res["final"])["angle_rad"]
        rms = res["final"]["resid_val"][problem.outputs[0]]
        rms = float(np.sqrt(np.mean(rms**2))) if len(rms) else float("nan")
        fit_pct = rounds.error_summary(res["final"])["fit_pct"].get(problem.outputs[0], float("nan"))
        if math.isfinite(rms) and rms > MISFIT_FACTOR * floor:
            warns.append(
                f"the model does not fit the record: validation error {math.degrees(rms):.3g}° RMS, "
                f"{rms / floor:.0f} times what the sensors explain ({math.degrees(floor):.3g}°)"
            )
        elif math.isfinite(fit_pct) and fit_pct < MIN_FIT_PCT:
            warns.append(
                f"the model does not fit the record: it explains {fit_pct:.0f} % of the angle's course "
                f"within the validation windows (a fitting model explains over {MIN_FIT_PCT:.0f} %; is the "
                "declared set-up the record's?)"
            )
    if hasattr(problem, "misfit"):
        low = problem.misfit(res["final"], MIN_FIT_PCT)
        if low:
            warns.append(
                f"the model does not fit the record: it explains {', '.join(low)} of the validation "
                f"part (a fitting model explains over {MIN_FIT_PCT:.0f} % of each; is the declared set-up "
                "the record's?)"
            )
    return warns, (list(res["added"]) if warns else [])


def known_effects() -> list[str]:
    """The simulator's library effects and the generic candidates the signatures propose."""
    from analysis.calibration.mechanics import GENERIC_EFFECTS
    from benchctl.sim.effects import EFFECTS

    return list(EFFECTS) + list(GENERIC_EFFECTS)


def _problem(prep):
    if prep.kind == "mechanics":
        from analysis.calibration.mechanics_problem import MechanicsProblem

        return MechanicsProblem(prep)
    from analysis.calibration.full_bench import FullBenchProblem

    return FullBenchProblem(prep)


def calibrate(
    run,
    effects: list[str] | None = None,
    *,
    write: bool = True,
    log=None,
    kind: str | None = None,
    max_rounds: int | None = None,
) -> dict:
    """Calibrate a run: fit the thesis model, add the effects the rounds find significant, report.

    Parameters
    ----------
    run : str, pathlib.Path or object
        A run folder (loaded with :func:`analysis.runs.load_run`) or a ``RunData``-like object (``samples``,
        ``manifest``, ``path``).
    effects : list of str, optional
        Candidate effect names (library effects and generic candidates, :func:`known_effects`); None tries
        every candidate that applies to the data.
    write : bool, optional
        Write ``calibration.json`` and ``calibration/`` into the run folder (only when it holds a
        ``manifest.json`` or ``run.mcap``). Default True.
    log : callable, optional
        Called with a progress message (str) before each fit; None logs nothing.
    kind : str, optional
        ``"mechanics"`` or ``"bench"``; None detects the kind from the signals (:func:`.data.prepare`).
    max_rounds : int, optional
        Largest number of rounds that add an effect; None uses :data:`.rounds.MAX_ROUNDS`.

    Returns
    -------
    dict
        The JSON document of ``benchctl calibrate --format json``: ``kind``, ``setup``, ``warnings``,
        ``formulation``, ``notes``, ``nominal`` and ``final`` (parameters, effects, validation error),
        ``diagnosis``, ``added``, ``verdict``, ``improvement_pct`` (validation error drop over the judged
        outputs, in %), ``rounds``, ``not_applicable``, ``residual_tests``, ``scoring``, ``units`` and, as
        they apply, ``tentative_added``, ``eliminated``, ``improvement_pct_by_subsystem``, ``signatures``,
        ``unexplained`` and ``files`` (the files written).

    Raises
    ------
    CalibrationDataError
        For an unknown effect name, and for data that cannot be calibrated (:func:`.data.prepare`, the
        problem's own checks).
    """
    from analysis.calibration import report, residuals, rounds

    if isinstance(run, (str, Path)):
        from analysis.runs import load_run

        run = load_run(Path(run))
    if effects is not None:
        unknown = [e for e in effects if e not in known_effects()]
        if unknown:
            import difflib

            hints = [
                f"{u} (did you mean {difflib.get_close_matches(u, known_effects(), 1)[0]}?)"
                if difflib.get_close_matches(u, known_effects(), 1)
                else u
                for u in unknown
            ]
            raise CalibrationDataError(f"unknown effect(s): {', '.join(hints)}; known: {', '.join(known_effects())}")
    prep = prepare(run, kind)
    problem = _problem(prep)
    res = rounds.run_rounds(problem, effects, log=log, **({} if max_rounds is None else {"max_rounds": max_rounds}))
    sc = res["scorer"]
    err_summary = getattr(problem, "error_summary", rounds.error_summary)

    def summary(fr):
        out = {"params": fr["params"], "effects": fr["effect_params"], "validation_error": err_summary(fr)}
        if fr.get("random_effects"):
            out["random_effects"] = fr["random_effects"]
        return out

    def judged(c):
        """A candidate's (or a pair's) fit and the verdict of :func:`.rounds._judge` on it, as JSON."""
        return {
            "params": c["fit"]["effect_params"],
            "validation_error": err_summary(c["fit"]),
            "score": c["score"],
            "delta_score": c["delta_score"],
            "improvement_pct": c["improvement_pct"],
            "significant": c["significant"],
            **{k: c[k] for k in CONSISTENCY_KEYS if k in c},
        }

    rounds_out = []
    for rd in res["rounds"]:
        rounds_out.append(
            {
                "round": rd["round"],
                "base": rd["base"],
                "added": rd["added"],
                "candidates": [
                    {"effect": c["effect"], "model_params": c["fit"]["params"], **judged(c)} for c in rd["candidates"]
                ],
                **({"excluded": rd["excluded"]} if rd.get("excluded") else {}),
                **({"pair": {"effects": rd["pair"]["effects"], **judged(rd["pair"])}} if rd.get("pair") else {}),
            }
        )
    diag = []
    if rounds_out:
        # round 1's candidates, each with its own effect's parameters only
        diag = [
            {**{k: v for k, v in c.items() if k != "model_params"}, "params": c["params"].get(c["effect"], {})}
            for c in rounds_out[0]["candidates"]
        ]
    # the headline error drop: over the outputs that judge the candidates (all, for mechanics data); a
    # full bench's reported-only outputs (rest angles, break-away times of the shooting windows) could
    # otherwise outweigh them (a positioning campaign with vane leakage: every judged output 6-7x better,
    # the break-away times 9 -> 21 ms, and the drop over all outputs -3 %)
    judged_outs = getattr(problem, "judged_outputs", None)
    imp = 100.0 * (1.0 - sc.combined_rms(res["final"], judged_outs) / sc.combined_rms(res["nominal"], judged_outs))
    # per subsystem (full bench: a mechanical effect improves the shaft windows and may worsen the
    # stall-sensitive shooting windows, see docs/calibration.md)
    imp_sub = {
        name: 100.0 * (1.0 - sc.combined_rms(res["final"], outs) / sc.combined_rms(res["nominal"], outs))
        for name, outs in getattr(problem, "subsystems", {}).items()
        if any(o in sc.scale for o in outs)
    }
    warnings, tentative = _warnings(problem, res)
    added = [] if warnings else list(res["added"])
    verdict = (
        ("no conclusion: " + "; ".join(warnings))
        if warnings
        else (("added " + ", ".join(added)) if added else "no significant deficiency")
    )
    out = {
        "kind": prep.kind,
        "setup": {
            "source": prep.setup_source,
            "bench": prep.bench_config,
            "sample_rate_hz": 1.0 / prep.dt_s,
            "angle_resolution_deg": math.degrees(prep.q_rad),
        },
        "warnings": warnings,
        "formulation": problem.formulation,
        "notes": prep.notes
        + list(getattr(problem, "notes", []))
        + (problem.inertia_note(res["final"]) if hasattr(problem, "inertia_note") else []),
        "nominal": summary(res["nominal"]) | {"score": res["nominal_score"]},
        "diagnosis": diag,
        "added": added,
        **({"tentative_added": tentative} if tentative else {}),
        **({"eliminated": res["eliminated"]} if res.get("eliminated") else {}),
        "verdict": verdict,
        "final": summary(res["final"]),
        "improvement_pct": imp,
        **({"improvement_pct_by_subsystem": imp_sub} if imp_sub else {}),
        "rounds": rounds_out,
        "not_applicable": res["skipped"],
        "residual_tests": {
            tag: residuals.diagnose(
                res[tag]["resid_val_full"][problem.outputs[0]], problem.regressors(res[tag]), dt_s=prep.dt_s
            )
            for tag in ("nominal", "final")
        },
        "scoring": {
            "criterion": "BIC on the validation part with N_eff = N / correlation time",
            "correlation_time_samples": sc.tau,
            "delta_min": rounds.DELTA_MIN,
            "min_improvement_pct": rounds.MIN_IMPROVEMENT_PCT,
        },
        "units": {
            "rms": getattr(problem, "units", None)
            or {"phi": "rad", "omega": "rad/s", "p_a": "Pa", "p_b": "Pa", "p_exhaust": "Pa"},
            "params": (
                "SI (J kg m2, c N m s, f N m; valve conductances c_dir, c_prop in dm3/(s bar)); "
                "effect parameters as in benchctl.sim.effects"
            ),
        },
    }
    if hasattr(problem, "signatures_nominal"):
        from analysis.calibration import signatures

        final_sig = signatures.analyse(problem, res["final"])
        out["signatures"] = {"nominal": problem.signatures_nominal, "final": final_sig}
        out["unexplained"] = signatures.unexplained(final_sig, tuple(res["final"]["effects"]), problem.md.harmonics)
    run_dir = Path(getattr(run, "path", "."))
    if write and (run_dir / "manifest.json").exists() or (write and (run_dir / "run.mcap").exists()):
        out["files"] = [str(p) for p in report.write_outputs(run_dir, out, problem, res)]
    return out
