"""``benchctl campaign PROTOCOL``: run a positioning protocol's ``sweep:`` scenarios side by side.

Run-folder contract: the campaign is a folder ``RUNS/<stamp>-<name>-campaign/``
holding one ordinary run folder per scenario (manifest, run.mcap,
``results.json``, trials.csv — each readable by ``benchctl show/report``) and
``campaign.json`` / ``campaign.md``: one row per scenario with its parameters,
success rate, Wilson 95 % interval, p90 time to tolerance and the thesis
figure for that set-up. ``benchctl report CAMPAIGN/*/`` shows the scenarios'
full sections side by side.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Optional

import typer

from benchctl.cli import RUNS_ROOT, app, console, err

#: What the thesis reports (abstract), by tube length.
THESIS = {0.7: "0.5 deg in 100 % (most scenarios)", 5.0: "1 deg within 10 s in 90 %"}


def campaign_row(name: str, model, results: dict) -> dict:
    """One row of the campaign table from a scenario's protocol model and results."""
    b = model.bench
    L = b.tubes.exhaust_m
    ci = results.get("success_ci95") or [None, None]
    ttt = results.get("time_to_tolerance_s") or {}
    return {
        "scenario": name, "tube_m": L, "supply_bar": b.supply_bar,
        "prony_static_mNm": b.prony_brake.static_mNm, "controller": model.controller.kind,
        "tolerance_deg": model.positioning.tolerance_deg, "within_s": model.positioning.within_s,
        "n": results.get("trials_recorded"), "successes": results.get("successes"),
        "success_rate": results.get("success_rate"), "ci95": list(ci) if ci else None,
        "p90_s": ttt.get("p90"), "thesis": THESIS.get(round(L, 1), "-"),
    }


def table_md(rows: list[dict]) -> str:
    head = "| scenario | tube m | supply bar | Prony mN m | controller | tol deg / s | success | Wilson 95 % | p90 s | thesis |\n"
    head += "|---|---|---|---|---|---|---|---|---|---|\n"
    f = lambda x, p=2: "-" if x is None else (f"{x:.{p}f}" if isinstance(x, float) else str(x))  # noqa: E731
    for r in rows:
        ci = r["ci95"] or [None, None]
        head += (f"| {r['scenario']} | {r['tube_m']:g} | {r['supply_bar']:g} | {r['prony_static_mNm']:g} | {r['controller']} "
                 f"| {r['tolerance_deg']:g} / {r['within_s']:g} | {r['successes']}/{r['n']} = {f(r['success_rate'])} "
                 f"| [{f(ci[0])}, {f(ci[1])}] | {f(r['p90_s'])} | {r['thesis']} |\n")
    return head


@app.command()
def campaign(
    protocol: Path = typer.Argument(..., help="positioning protocol with a sweep: section"),
    set_: list[str] = typer.Option([], "--set", help="override a protocol key, e.g. --set trials.count=20"),
    out: Path = typer.Option(RUNS_ROOT, "--out", help="folder the campaign folder is written into"),
    workers: Optional[int] = typer.Option(1, "--workers", help="simulator processes"),
    dry_run: bool = typer.Option(False, "--dry-run", help="list the scenarios and stop"),
) -> None:
    """Run every scenario of a positioning sweep; one run folder each plus a campaign table."""
    from benchctl.cli import _load
    from benchctl.experiments.positioning import plan, scenarios

    loaded = _load(protocol, list(set_))
    model = loaded.model
    if model.experiment != "positioning":
        err.print(f"{protocol}: campaigns are for positioning protocols")
        raise typer.Exit(2)
    scs = scenarios(model)
    if dry_run:
        for name, _ in scs:
            console.print(name)
        return
    from analysis.pipeline import analyse_run
    from benchctl.runner import execute

    folder = Path(out) / f"{time.strftime('%Y%m%d-%H%M%S')}-{model.name}-campaign"
    folder.mkdir(parents=True, exist_ok=False)
    rows = []
    for name, m in scs:
        data = m.model_dump(mode="json", exclude_none=True)
        outcome = execute(plan(m), protocol=data, protocol_path=str(protocol), backend=m.backend,
                          backend_options={"workers": workers} if m.backend == "sim" else {},
                          runs_root=folder, seed=m.seed, argv=["benchctl"] + sys.argv[1:], unattended=True)
        res = analyse_run(outcome.run_dir)
        res = res.get("results", res) if isinstance(res, dict) else {}
        row = campaign_row(name, m, res)
        row["run"] = outcome.run_dir.name
        rows.append(row)
        console.print(f"{name}: {row['successes']}/{row['n']}  CI {row['ci95']}  p90 {row['p90_s']}")
    (folder / "campaign.json").write_text(json.dumps({"protocol": str(protocol), "scenarios": rows}, indent=2))
    (folder / "campaign.md").write_text(f"# campaign {model.name}\n\n" + table_md(rows))
    console.print(f"campaign folder: {folder}")
