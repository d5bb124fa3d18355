"""The calibration result as JSON, figures and a report section.

Written into the run folder: ``calibration.json``, ``calibration/candidates.csv``
(the ranked candidate table of every round) and ``calibration/*.png`` (residuals
before and after). :func:`render_section` is the section ``benchctl report``
shows for a run that has a ``calibration.json``.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from analysis import figures as F
from analysis import stats
from analysis.calibration.bench import PITCH as VANE_PITCH

JSON_NAME = "calibration.json"
DIR_NAME = "calibration"


def _v(x):
    if isinstance(x, dict) and "value" in x:
        return x["value"]
    return x


def fmt_param(p: dict) -> str:
    """A parameter as table text: value, standard error and unit.

    Parameters
    ----------
    p : dict
        ``value`` (None shows as ``-``), and optionally ``se`` (1 sigma; None or non-finite is left out)
        and ``unit``.

    Returns
    -------
    str
        ``"<value> ± <se> <unit>"``, the value to 4 and the standard error to 2 significant digits.
    """
    v, se = p.get("value"), p.get("se")
    if v is None:
        return "-"
    s = f"{v:.4g}"
    if se is not None and np.isfinite(se):
        s += f" ± {se:.2g}"
    if p.get("unit"):
        s += f" {p['unit']}"
    return s


def random_effect_rows(result: dict) -> list[list[str]]:
    """Parameter-table rows of the random effects (per-trial brake levels), nominal and final model.

    Parameters
    ----------
    result : dict
        The calibration result (:func:`analysis.calibration.calibrate`); its ``nominal`` and ``final``
        entries may hold ``random_effects`` (name to ``trials``, ``sd`` and ``prior_sd``, the last two
        relative to the set-up's level).

    Returns
    -------
    list of list of str
        One row per random effect, sorted by name: ``"<name> (per trial)"``, then the nominal and the final
        model's cell (trial count, sd and prior sd in %; ``-`` where the model has none).
    """
    rows = []
    names = set((result["nominal"].get("random_effects") or {})) | set((result["final"].get("random_effects") or {}))
    for name in sorted(names):
        cells = []
        for tag in ("nominal", "final"):
            r = (result[tag].get("random_effects") or {}).get(name)
            cells.append(
                "-" if not r else f"{r['trials']} trials, sd {100 * r['sd']:.1f} % (prior {100 * r['prior_sd']:.0f} %)"
            )
        rows.append([f"{name} (per trial)"] + cells)
    return rows


def write_outputs(run_dir: Path, result: dict, problem, res: dict) -> list[Path]:
    """calibration.json, candidates.csv and the residual figures; returns the files written.

    Parameters
    ----------
    run_dir : pathlib.Path
        The run folder; ``calibration.json`` goes into it, the rest into its ``calibration/`` folder
        (created if needed).
    result : dict
        The calibration result (:func:`analysis.calibration.calibrate`), written as JSON; its ``rounds``
        fill candidates.csv.
    problem : object
        The round-loop problem, for the regressors of the residual figures.
    res : dict
        The round loop's output (:func:`.rounds.run_rounds`): its ``nominal`` and ``final`` fit results
        are plotted.

    Returns
    -------
    list of pathlib.Path
        calibration.json, candidates.csv, residuals_nominal.png and residuals_final.png.
    """
    d = Path(run_dir) / DIR_NAME
    d.mkdir(parents=True, exist_ok=True)
    files = []
    with open(d / "candidates.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["round", "rank", "effect", "score", "delta_score", "improvement_pct", "significant", "params"])
        for rd in result["rounds"]:
            for i, c in enumerate(rd["candidates"]):
                w.writerow(
                    [
                        rd["round"],
                        i + 1,
                        c["effect"],
                        f"{c['score']:.2f}",
                        f"{c['delta_score']:.2f}",
                        f"{c['improvement_pct']:.2f}",
                        c["significant"],
                        json.dumps(stats.json_safe(c["params"].get(c["effect"], {}))),
                    ]
                )
    files.append(d / "candidates.csv")
    for tag, fr in (("nominal", res["nominal"]), ("final", res["final"])):
        files.append(
            residual_figure(
                d / f"residuals_{tag}.png",
                problem,
                fr,
                f"validation residual, {tag} model ({', '.join(fr['effects']) or 'thesis model'})",
                dt_s=1.0 / float(result["setup"]["sample_rate_hz"]),
            )
        )
    p = Path(run_dir) / JSON_NAME
    p.write_text(json.dumps(stats.json_safe(result), indent=2, allow_nan=False) + "\n")
    files.insert(0, p)
    return files


def residual_figure(path: Path, problem, fr: dict, title: str, dt_s: float) -> Path:
    """Figure of a fit's validation residuals: per output, over time and against the angle or as a histogram.

    Angle outputs are drawn in degrees, ``omega`` in rad/s, ``t_break`` in ms and the pressures in bar.

    Parameters
    ----------
    path : pathlib.Path
        The PNG file written.
    problem : object
        The round-loop problem (its ``regressors`` give the angle of the validation samples).
    fr : dict
        A fit result; one row of axes per output of its ``resid_val_full``.
    title : str
        Title of each time plot.
    dt_s : float
        The record's sample period [s] (the residual arrays hold one value per record sample).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    outs = list(fr["resid_val_full"])
    fig, axes = F.new_figure(len(outs), 2, figsize=(9, 2.6 * len(outs)), squeeze=False)
    reg = problem.regressors(fr)
    for i, o in enumerate(outs):
        e = fr["resid_val_full"][o]
        m = np.isfinite(e)
        t = np.nonzero(m)[0] * dt_s
        scale, unit = (
            (math.degrees(1), "°")
            if o.startswith("phi")
            else ((1.0, "rad/s") if o == "omega" else ((1e3, "ms") if o == "t_break" else (1e-5, "bar")))
        )
        ax = axes[i][0]
        ax.plot(F.decimate(t, 5), F.decimate(e[m] * scale, 5), lw=0.6)
        ax.set_xlabel("sample time in record [s]")
        ax.set_ylabel(f"{o} residual [{unit}]")
        ax.set_title(title, fontsize=8)
        ax = axes[i][1]
        if o in ("phi", "omega") and "phi" in reg and "mask" in reg and len(reg["mask"]) == len(e):
            # the angle at this output's own residual samples (omega's are a subset of phi's)
            phi = np.full(len(e), np.nan)
            phi[reg["mask"]] = reg["phi"]
            both = m & np.isfinite(phi)
            ax.plot(np.degrees(np.mod(phi[both], VANE_PITCH)), e[both] * scale, ".", ms=1, alpha=0.3)
            ax.set_xlabel(f"φ mod {math.degrees(VANE_PITCH):.0f}° [°]")
        else:
            ax.hist(e[m] * scale, bins=60)
            ax.set_xlabel(f"{o} residual [{unit}]")
    return F.save(fig, path)


def render_section(ctx) -> str:
    """Report section for a run folder holding ``calibration.json`` (any experiment kind).

    Parameters
    ----------
    ctx : analysis.report.SectionContext
        The report's context for the run: its ``run.path`` and the format-aware helpers.

    Returns
    -------
    str
        The section in the report's format: verdict, parameter, validation-error and diagnosis tables and
        the residual figures; a paragraph saying so when calibration.json cannot be read.
    """
    p = Path(ctx.run.path) / JSON_NAME
    try:
        r = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        return ctx.paragraph(f"(calibration.json unreadable: {exc})", css="missing")
    out = [ctx.heading("Calibration", 3)]
    verdict = ("added: " + ", ".join(r["added"])) if r.get("added") else "no significant deficiency: nothing added"
    out.append(
        ctx.paragraph(
            f"Data: {r.get('kind')}. Formulation: {r.get('formulation')}. Result: {verdict}. "
            f"Validation error improvement: {r.get('improvement_pct', 0):.1f} %."
        )
    )
    rows = []
    for name in sorted(set(r["nominal"]["params"]) | set(r["final"]["params"])):
        a = r["nominal"]["params"].get(name)
        b = r["final"]["params"].get(name)
        rows.append([name, fmt_param(a) if a else "-", fmt_param(b) if b else "-"])
    for e, ps in (r["final"].get("effects") or {}).items():
        for k, v in ps.items():
            rows.append([f"{e}.{k}", "-", fmt_param(v)])
    rows += random_effect_rows(r)
    out.append(ctx.table(rows, header=["parameter", "nominal (thesis model)", "final"]))
    erows = []
    for o in r["nominal"]["validation_error"]["rms"]:
        erows.append(
            [
                o,
                f"{r['nominal']['validation_error']['rms'][o]:.4g}",
                f"{r['final']['validation_error']['rms'][o]:.4g}",
                f"{r['nominal']['validation_error']['fit_pct'][o]:.1f}",
                f"{r['final']['validation_error']['fit_pct'][o]:.1f}",
            ]
        )
    out.append(ctx.table(erows, header=["output", "RMS before", "RMS after", "fit % before", "fit % after"]))
    drows = [
        [
            i + 1,
            d["effect"],
            f"{d['score']:.1f}",
            f"{d['delta_score']:.1f}",
            f"{d['improvement_pct']:.1f}",
            "yes" if d["significant"] else "no",
        ]
        for i, d in enumerate(r.get("diagnosis", []))
    ]
    out.append(ctx.table(drows, header=["rank", "candidate", "BIC", "ΔBIC", "error drop %", "significant"]))
    for tag in ("nominal", "final"):
        out.append(ctx.figure(Path(ctx.run.path) / DIR_NAME / f"residuals_{tag}.png", f"validation residual, {tag}"))
    return "".join(out)
