"""``benchctl identify RUN``: LTI models from any run's signals (simulated, recorded on the rig, imported).

Input and output columns default to ``u_prop`` → ``phi`` (the thesis' G = φ/u_p).
The selected trial's samples are put on a uniform grid if needed (an imported
CSV may be non-uniform) and, for identification runs, resampled to the
protocol's ``sampling.resample_hz``. Pre-processing ``auto``: an angle output
``phi`` is differenced (a turning shaft's angle integrates its speed; the
saved model is integrated back), anything else has its mean removed. First
``--split`` of the samples estimates, the rest validates.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.table import Table

from benchctl.exitcodes import ExitCode
from benchctl.commands.common import RUNS_ROOT, app, bad_input, console, err, resolve_run_or_exit

STRUCTURES = ("arx", "armax", "oe", "bj", "n4sid")


@app.command()
def identify(
    run: str = typer.Argument("latest", help="run folder, run id or 'latest'"),
    input_: str = typer.Option("u_prop", "--input", help="input column"),
    output: str = typer.Option("phi", "--output", help="output column"),
    model: Optional[str] = typer.Option(
        None, "--model", help="arx | armax | oe | bj | n4sid (default: the default set)"
    ),
    orders: Optional[str] = typer.Option(
        None,
        "--orders",
        help="MATLAB orders, e.g. arx 2,2,1; armax na,nb,nc,nk; oe nb,nf,nk; bj nb,nc,nd,nf,nk; n4sid nx",
    ),
    split: float = typer.Option(0.5, "--split", help="fraction of the samples used for estimation (0-1)"),
    trial: Optional[int] = typer.Option(None, "--trial", help="trial to use (default: the first)"),
    preprocess: str = typer.Option("auto", "--preprocess", help="auto | mean | linear | diff"),
    resample: Optional[float] = typer.Option(None, "--resample", help="resample to this rate [Hz]"),
    save: Optional[Path] = typer.Option(
        None, "--save", help="where to write the chosen model (default: RUN/model.json)"
    ),
    fmt: str = typer.Option("table", "--format", help="table | json"),
    no_figures: bool = typer.Option(False, "--no-figures", help="do not write figures"),
    runs: Path = typer.Option(RUNS_ROOT, "--runs", help="runs folder"),
):
    """Identify LTI models of a run: fit %, AIC, residual tests, delay; save the chosen model (exit 0, 2 bad input)."""
    if fmt not in ("table", "json"):
        raise bad_input(f"--format {fmt}: choose table or json")
    if model is not None and model.lower() not in STRUCTURES:
        raise bad_input(f"--model {model}: choose one of {', '.join(STRUCTURES)}")
    if orders is not None and model is None:
        raise bad_input("--orders needs --model (the order vector depends on the structure)")
    if not 0.05 <= split <= 0.95:
        raise bad_input(f"--split {split:g}: the estimation fraction must be between 0.05 and 0.95")
    if preprocess not in ("auto", "mean", "linear", "diff"):
        raise bad_input(f"--preprocess {preprocess}: choose auto, mean, linear or diff")
    if resample is not None and not resample > 0:
        raise bad_input(f"--resample {resample:g}: must be a positive rate in Hz")
    if save is not None:
        from benchctl.commands.common import check_out_file

        check_out_file(save, "--save")
    from analysis.experiments import identification as I

    structure = model.lower() if model else None
    spec_orders = None
    if structure and orders is not None:
        try:
            spec_orders = I.parse_orders(structure, orders)
        except ValueError as e:
            raise bad_input(str(e))
    d = resolve_run_or_exit(run, runs)
    from analysis.runs import DamagedRun, load_run

    try:
        r = load_run(d)
    except DamagedRun as e:
        raise bad_input(str(e))
    s = r.samples
    if s.empty:
        raise bad_input(f"{d.name}: the run has no samples")
    trials = sorted(int(x) for x in s["trial"].unique())
    tr = trials[0] if trial is None else trial
    if tr not in trials:
        raise bad_input(f"--trial {tr}: the run has trial(s) {', '.join(map(str, trials))}")
    s = s[s["trial"] == tr]
    cols = [c for c in s.columns if c not in ("trial",)]
    for opt, c in (("--input", input_), ("--output", output)):
        if c not in cols or c == "t":
            names = [x for x in cols if x != "t"]
            avail = ", ".join(names[:20]) + (f", ... ({len(names)} columns)" if len(names) > 20 else "")
            raise bad_input(f"{opt} {c}: no such column in {d.name} (trial {tr}); available: {avail}")
    proto = r.manifest.get("protocol") or {}
    if resample is None and proto.get("experiment") == "identification":
        resample = (proto.get("sampling") or {}).get("resample_hz")
    pp = preprocess if preprocess != "auto" else ("diff" if output == "phi" else "mean")
    sub = s[["t", input_, output]].dropna()
    if proto.get("experiment") == "identification":
        # only the excitation: the start-up (valve reversal, kick) is not part of the linear experiment
        try:
            from benchctl.experiments.identification import ProtocolModel, layout

            lay = [v for v in layout(ProtocolModel.model_validate(proto)).values() if v["trial"] == tr]
            if lay:
                sub = sub[sub["t"] >= lay[0]["start_s"] + lay[0]["discard"] * lay[0]["period_s"]]
        except (ValueError, KeyError, TypeError):  # a protocol without a readable layout: the whole record
            pass
    from analysis.ident.checks import RecordProblem, check_record

    try:
        check_record(
            sub["t"].to_numpy(),
            sub[input_].to_numpy(),
            sub[output].to_numpy(),
            input_name=input_,
            output_name=output,
            resample_hz=resample,
        )
        data, info = I.prepare(
            sub["t"].to_numpy(), sub[input_].to_numpy(), sub[output].to_numpy(), resample_hz=resample, preprocess=pp
        )
        if np.ptp(data.y1) == 0:
            raise RecordProblem(f"{output} after the '{pp}' pre-processing is constant: nothing to identify")
        est, val = data.split(split)
    except ValueError as e:
        raise bad_input(f"{d.name}: {e}")
    specs = None
    if structure:
        if spec_orders is None:
            nk = max(1, I.delay_estimate(est)["delay_samples"])
            spec_orders = I.DEFAULT_SET[structure](nk)
        specs = [(structure, spec_orders)]
    try:
        out = I.identify(est, val, specs)
    except (np.linalg.LinAlgError, FloatingPointError, ValueError) as e:
        raise bad_input(f"{d.name}: the models cannot be fitted to {input_} -> {output}: {type(e).__name__}: {e}")
    figs = []
    if not no_figures and out["fitted"]:
        try:
            figs = I.write_figures(
                d,
                est,
                val,
                out,
                prefix="identify_",
                y_label=output if pp != "diff" else f"d{output}/dt",
                u_label=input_,
            )
        except Exception as e:  # figures are a convenience
            err.print(f"figures failed: {type(e).__name__}: {e}", markup=False)
    ci = out["chosen"]
    saved = None
    if ci is not None:
        saved = save or (d / "model.json")
        I.save_chosen(
            saved,
            out["fitted"][ci],
            integrated_from_rate=(pp == "diff"),
            signals={
                "input": input_,
                "output": output,
                "trial": tr,
                "run_id": d.name,
                "preprocessing": pp,
                "identified_on": f"d{output}/dt, integrated" if pp == "diff" else output,
                "input_mean": info["u_mean"],
                "output_mean": info["y_mean"],
            },
        )
    doc = {
        "run_id": d.name,
        "trial": tr,
        "input": input_,
        "output": output,
        "preprocessing": pp,
        "Ts": est.Ts,
        "fs_hz": 1.0 / est.Ts,
        "uniform_input": info["uniform_input"],
        "estimation_samples": est.N,
        "validation_samples": val.N,
        "split": split,
        "models": out["models"],
        "model_errors": out["errors"],
        **out["delay"],
        "order_scan": out["order_scan"],
        "chosen": ci,
        "chosen_reason": out["chosen_reason"],
        "model_file": None if saved is None else str(saved),
        "figures": figs,
    }
    if fmt == "json":
        from analysis.stats import json_safe

        sys.stdout.write(json.dumps(json_safe(doc), indent=2) + "\n")
    else:
        t = Table(title=f"identify {d.name} trial {tr}: {input_} → {output} ({pp}, {1.0 / est.Ts:.4g} Hz)")
        for h in I.MODEL_HEADER:
            t.add_column(h)
        for row in I.models_table_rows(out["models"], ci):
            t.add_row(*row)
        console.print(t)
        console.print(
            f"delay: {out['delay']['delay_samples']} samples = {out['delay']['delay_s']:.4g} s "
            f"(impulse response: {out['delay']['delay_impulse_samples']} samples)",
            markup=False,
        )
        for e in out["errors"]:
            console.print(f"{e['structure']}{tuple(e['orders'])}: failed: {e['error']}", markup=False)
        console.print(f"chosen: {out['chosen_reason']}" + (f"; saved to {saved}" if saved else ""), markup=False)
    if ci is None:
        raise typer.Exit(ExitCode.BAD_INPUT if structure else ExitCode.ACCEPTANCE_FAILED)
