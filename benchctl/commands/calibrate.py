"""``benchctl calibrate RUN``: fit the thesis model, find the effect it lacks, add it, report before/after."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Optional

import typer
from rich.markup import escape
from rich.table import Table

from benchctl.commands.common import RUNS_ROOT, bad_input, resolve_run_or_exit, app, console, err


@app.command()
def calibrate(
    run: str = typer.Argument("latest", help="run folder, run id or 'latest'"),
    effects: Optional[str] = typer.Option(
        None, "--effects", help="candidate effects, comma-separated (default: all that apply)"
    ),
    fmt: str = typer.Option("table", "--format", help="table | json"),
    runs: Path = typer.Option(RUNS_ROOT, "--runs", help="runs folder"),
):
    """Calibrate the model to a run: nominal fit, residual diagnosis, effects ranked by BIC, before/after.

    Writes calibration.json and calibration/ (residual plots, candidates.csv) into the run folder.
    Exit 2 for data that cannot be calibrated (the message says what is missing).
    """
    if fmt not in ("table", "json"):
        raise bad_input(f"--format {fmt}: choose table or json")
    d = resolve_run_or_exit(run, runs)
    from analysis.calibration import CalibrationDataError, calibrate as _cal

    names = [e.strip() for e in effects.split(",") if e.strip()] if effects else None
    try:
        from analysis.runs import load_run

        data = load_run(d)
        log = None if fmt == "json" else (lambda m: err.print(f"[dim]{m}[/dim]"))
        result = _cal(data, names, log=log)
    except CalibrationDataError as e:
        raise bad_input(f"{d.name}: {e}")
    if fmt == "json":
        from analysis import stats

        sys.stdout.write(json.dumps(stats.json_safe(result), indent=2, allow_nan=False) + "\n")
        return
    from analysis.calibration.report import fmt_param, random_effect_rows

    console.print(f"[bold]{d.name}[/bold]: {result['kind']} data; {result['formulation']}")
    su = result.get("setup") or {}
    b = su.get("bench") or {}
    pb = b.get("prony_brake")
    brake = f"Prony brake {pb['static_mNm']:g}/{pb['kinetic_mNm']:g} mN m static/kinetic" if pb else "no Prony brake"
    nps = b.get("nps_load")
    load = (
        f", NPS load {nps['spring_preload_mNm']:g} mN m pre-load, {nps['static_mNm']:g}/{nps['kinetic_mNm']:g} mN m"
        if nps
        else ", no NPS load"
    )
    console.print(
        f"set-up: {brake}{load}; {su.get('sample_rate_hz', 0):.4g} Hz, angle resolution "
        f"{su.get('angle_resolution_deg', 0):.3g}°; from {su.get('source')}",
        markup=False,
    )
    for w in result.get("warnings") or []:
        console.print(f"[bold red]warning: {escape(w)}[/bold red]")
    for n in result["notes"]:
        console.print(f"note: {n}", markup=False)
    t = Table(title="parameters")
    for c in ("parameter", "nominal model", "final model"):
        t.add_column(c)
    for k in result["nominal"]["params"]:
        t.add_row(k, fmt_param(result["nominal"]["params"][k]), fmt_param(result["final"]["params"][k]))
    for e, ps in result["final"]["effects"].items():
        for k, v in ps.items():
            t.add_row(f"{e}.{k}", "-", fmt_param(v))
    for row in random_effect_rows(result):
        t.add_row(*row)
    console.print(t)
    t = Table(title="candidates (round 1, ranked by BIC on the validation part)")
    for c in (
        "rank",
        "effect",
        "ΔBIC",
        "error drop %",
        "windows better/worse",
        "called for by the data",
        "significant",
    ):
        t.add_column(c)
    for i, c in enumerate(result["diagnosis"]):
        wins = f"{c['windows_better']}/{c['windows_worse']}" if "windows_better" in c else "-"
        sup = "-" if "supported" not in c else ("yes" if c["supported"] else "no")
        t.add_row(
            str(i + 1),
            c["effect"],
            f"{c['delta_score']:.1f}",
            f"{c['improvement_pct']:.1f}",
            wins,
            sup,
            "yes" if c["significant"] else "no",
        )
    console.print(t)
    t = Table(title="validation error")
    for c in ("output", "RMS before", "RMS after", "fit % before", "fit % after"):
        t.add_column(c)
    for o, v in result["nominal"]["validation_error"]["rms"].items():
        after = result["final"]["validation_error"]
        conv, unit = (
            (math.degrees(1), "°")
            if o.startswith("phi")
            else ((1.0, "rad/s") if o.startswith("omega") else ((1e3, "ms") if o == "t_break" else (1e-5, "bar")))
        )
        t.add_row(
            o,
            _rms(v, conv, unit),
            _rms(after["rms"][o], conv, unit),
            _pct(result["nominal"]["validation_error"]["fit_pct"][o]),
            _pct(after["fit_pct"][o]),
        )
    console.print(t)
    sig = (result.get("signatures") or {}).get("nominal") or {}
    if sig.get("significant"):
        fam = sig["families"]
        console.print(
            "signatures of the nominal model's equation error: "
            + "; ".join(
                f"{k} ({fam[k]['size']:.3g} {fam[k]['unit']}, {100 * fam[k]['share']:.0f} %)"
                for k in sig["significant"]
            ),
            markup=False,
        )
    for u in result.get("unexplained") or []:
        console.print(f"unexplained: {u['text']}", markup=False)
    for e in result.get("eliminated") or []:
        console.print(
            f"removed in the final check: {e['effect']} (the final model without it scores "
            f"ΔBIC {e['delta_score']:+.1f}: "
            + (
                "no better than the nominal model)"
                if e.get("against_nominal")
                else "no longer needed once the later effects are in)"
            ),
            markup=False,
        )
    if result.get("warnings"):
        verdict = "no conclusion" + (
            f" (the rounds would add {', '.join(result['tentative_added'])})" if result.get("tentative_added") else ""
        )
    else:
        verdict = (
            ("added: " + ", ".join(result["added"])) if result["added"] else "no significant deficiency: nothing added"
        )
    by = result.get("improvement_pct_by_subsystem") or {}
    sub = "".join(f"; {k} {v:.1f} %" for k, v in by.items())
    console.print(
        f"result: {verdict}; improvement {result['improvement_pct']:.1f} % (validation error, judged outputs){sub}",
        markup=False,
    )


def _absent(v) -> bool:
    """No figure: an output without validation samples (no rests in the record), or no fit %."""
    return v is None or (isinstance(v, float) and math.isnan(v))


def _rms(v, conv: float, unit: str) -> str:
    return "-" if _absent(v) else f"{v * conv:.4g} {unit}"


def _pct(v) -> str:
    return "-" if _absent(v) else f"{v:.1f}"
