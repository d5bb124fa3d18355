"""``benchctl campaign PROTOCOL``: run a positioning protocol's ``sweep:`` scenarios side by side.

Run-folder contract: the campaign is a folder ``RUNS/<stamp>-<name>-campaign/``
holding one ordinary run folder per scenario (manifest, run.mcap,
``results.json``, trials.csv — each readable by ``benchctl show/report``) and
``campaign.json`` / ``campaign.md``: one row per scenario with its parameters,
success rate, Wilson 95 % interval, median and p90 time to tolerance, p95 final
error and the thesis figure for that set-up, and ``heatmap.png``: the success
rate of each controller (rows) in each bench scenario (columns).
``benchctl report CAMPAIGN`` shows the table, the heat map and the scenarios'
full sections side by side.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Optional

import typer

from benchctl.exitcodes import ExitCode
from benchctl.commands.common import RUNS_ROOT, app, console, err

#: What the thesis reports (abstract), by tube length.
THESIS = {0.7: "0.5 deg in 100 % (most scenarios)", 5.0: "1 deg within 10 s in 90 %"}


def campaign_row(
    name: str, model, results: dict, controller_label: str | None = None, bench_label: str | None = None
) -> dict:
    """One row of the campaign table from a scenario's protocol model and results.

    Parameters
    ----------
    name : str
        The scenario name (:func:`benchctl.experiments.positioning.scenarios`), e.g. ``L0p7m-3bar``.
    model : ProtocolModel
        The scenario's positioning protocol (without ``sweep``): its bench, controller and success criterion.
    results : dict
        The scenario run's results (:func:`analysis.pipeline.analyse_run`): ``trials_recorded``, ``successes``,
        ``success_rate``, ``success_ci95``, ``time_to_tolerance_s`` (``median``, ``p90``) and
        ``final_error_deg`` (``p95``); a missing key gives ``None`` in the row.
    controller_label : str or None, optional
        The controller's label (heat-map row); default: the controller kind.
    bench_label : str or None, optional
        The bench scenario's label (heat-map column); default: ``name``.

    Returns
    -------
    dict
        ``scenario``, ``bench_label``, ``controller_label``; the set-up: ``tube_m`` (exhaust tube length [m]),
        ``supply_bar`` (supply pressure [bar gauge]), ``prony_static_mNm`` (static Prony-brake torque
        [mN m]), ``effects`` (sorted effect names), ``controller`` (kind), ``tolerance_deg`` [deg] and
        ``within_s`` [s]; the outcome: ``n`` (trials recorded), ``successes``, ``success_rate``, ``ci95``
        (Wilson 95 % interval as ``[low, high]``, ``[None, None]`` if the results have none), ``median_s`` and
        ``p90_s`` (time to tolerance [s]), ``final_error_p95_deg`` [deg]; and ``thesis``, the figure of
        :data:`THESIS` for the exhaust tube length rounded to 0.1 m (``"-"`` for other lengths).
    """
    b = model.bench
    L = b.tubes.exhaust_m
    ci = results.get("success_ci95") or [None, None]
    ttt = results.get("time_to_tolerance_s") or {}
    fe = results.get("final_error_deg") or {}
    return {
        "scenario": name,
        "bench_label": bench_label or name,
        "controller_label": controller_label or model.controller.kind,
        "tube_m": L,
        "supply_bar": b.supply_bar,
        "prony_static_mNm": b.prony_brake.static_mNm,
        "effects": sorted(b.effects),
        "controller": model.controller.kind,
        "tolerance_deg": model.positioning.tolerance_deg,
        "within_s": model.positioning.within_s,
        "n": results.get("trials_recorded"),
        "successes": results.get("successes"),
        "success_rate": results.get("success_rate"),
        "ci95": list(ci) if ci else None,
        "median_s": ttt.get("median"),
        "p90_s": ttt.get("p90"),
        "final_error_p95_deg": fe.get("p95"),
        "thesis": THESIS.get(round(L, 1), "-"),
    }


def labels(model, name: str) -> tuple[str, str]:
    """``(controller_label, bench_label)`` of a scenario name: the controller axis is the last part of the
    name when the sweep lists controllers (labels hold no '-').

    Parameters
    ----------
    model : ProtocolModel
        The campaign's positioning protocol, with its ``sweep`` section (or none).
    name : str
        A scenario name of that sweep (:func:`benchctl.experiments.positioning.scenarios`).

    Returns
    -------
    tuple of (str, str)
        ``(controller_label, bench_label)``: when the sweep lists controllers, the part of ``name`` after
        its last ``-`` and the part before it, or ``(name, "protocol")`` for a name without ``-`` (only
        controllers swept); otherwise the protocol's controller kind and ``name``.
    """
    sw = model.sweep
    if sw is not None and sw.controller and "-" in name:
        bench, ctrl = name.rsplit("-", 1)
        return ctrl, bench
    if sw is not None and sw.controller:
        return name, "protocol"
    return model.controller.kind, name


def table_md(rows: list[dict]) -> str:
    """The campaign table (Markdown), see :func:`analysis.campaign.table_md`.

    Parameters
    ----------
    rows : list of dict
        The campaign rows (:func:`campaign_row`, each with the ``run`` folder name added), in campaign order.

    Returns
    -------
    str
        The Markdown table: header line, separator line and one line per row, each ending in a newline.
    """
    from analysis.campaign import table_md as md

    return md(rows)


@app.command()
def campaign(
    protocol: Path = typer.Argument(..., help="positioning protocol with a sweep: section"),
    set_: list[str] = typer.Option([], "--set", help="override a protocol key, e.g. --set trials.count=20"),
    out: Path = typer.Option(RUNS_ROOT, "--out", help="folder the campaign folder is written into"),
    workers: Optional[int] = typer.Option(1, "--workers", help="simulator processes"),
    dry_run: bool = typer.Option(False, "--dry-run", help="list the scenarios and stop"),
) -> None:
    """Run every scenario of a positioning sweep; one run folder each plus a campaign table."""
    from benchctl.commands.common import load_protocol_or_exit
    from benchctl.experiments.positioning import plan, scenarios

    loaded = load_protocol_or_exit(protocol, list(set_))
    model = loaded.model
    if model.experiment != "positioning":
        err.print(f"{protocol}: campaigns are for positioning protocols, not {model.experiment}", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    scs = scenarios(model)
    if dry_run:
        for name, _ in scs:
            console.print(name, markup=False)
        return
    from benchctl.commands.common import bad_input, check_out_dir

    if workers is not None and workers < 1:
        raise bad_input(f"--workers {workers}: must be at least 1")
    check_out_dir(Path(out))
    from analysis.pipeline import analyse_run
    from benchctl.runner import execute

    stem = f"{time.strftime('%Y%m%d-%H%M%S')}-{model.name}"
    for k in range(1, 1000):  # two campaigns started in the same second get folders of their own
        folder = Path(out) / (f"{stem}-campaign" if k == 1 else f"{stem}-{k}-campaign")
        try:
            folder.mkdir(parents=True)
            break
        except FileExistsError:
            continue
    else:
        raise bad_input(f"--out {out}: no free campaign folder name for {stem}")
    rows = []
    stopped: str | None = None
    for name, m in scs:
        data = m.model_dump(mode="json", exclude_none=True)
        outcome = execute(
            plan(m),
            protocol=data,
            protocol_path=str(protocol),
            backend=m.backend,
            backend_options={"workers": workers} if m.backend == "sim" else {},
            runs_root=folder,
            seed=m.seed,
            argv=["benchctl"] + sys.argv[1:],
            unattended=True,
        )
        res = analyse_run(outcome.run_dir)
        res = res.get("results", res) if isinstance(res, dict) else {}
        row = campaign_row(name, m, res, *labels(model, name))
        row["run"] = outcome.run_dir.name
        row["status"] = outcome.status
        acc = res.get("acceptance") if isinstance(res, dict) else None
        row["acceptance_passed"] = acc.get("passed") if isinstance(acc, dict) else None
        rows.append(row)
        console.print(
            f"{name}: {row['successes']}/{row['n']}  CI {row['ci95']}  median {row['median_s']}  "
            f"p90 {row['p90_s']}  final error p95 {row['final_error_p95_deg']}",
            markup=False,
        )
        if outcome.status != "complete":  # Ctrl-C, SIGTERM or a backend fault: the later scenarios are not run
            stopped = f"scenario {name} {outcome.status}: {outcome.reason}"
            break
    summary = {
        "protocol": str(protocol),
        "status": "complete" if stopped is None else "incomplete",
        "scenarios_planned": len(scs),
        "scenarios": rows,
    }
    if stopped is not None:
        summary["reason"] = stopped
    (folder / "campaign.json").write_text(json.dumps(summary, indent=2))
    from analysis.campaign import HEATMAP, heatmap

    heatmap(rows, folder / HEATMAP)
    head = f"# campaign {model.name}\n\n"
    if stopped is not None:
        head += f"**Incomplete**: {stopped}; {len(rows)} of {len(scs)} scenarios recorded.\n\n"
    (folder / "campaign.md").write_text(head + table_md(rows) + f"\n![heat map]({HEATMAP})\n")
    console.print(f"campaign folder: {folder}")
    raise typer.Exit(campaign_exit_code(rows, stopped is not None))


def campaign_exit_code(rows: list[dict], stopped: bool) -> ExitCode:
    """The campaign's exit status: incomplete over a verdict, a verdict over success.

    Parameters
    ----------
    rows : list of dict
        One row per scenario run, with ``acceptance_passed`` (True, False, or None for a protocol
        without acceptance criteria).
    stopped : bool
        Whether a scenario ended interrupted or failed, so that the campaign stopped there.

    Returns
    -------
    ExitCode
        ``INCOMPLETE`` (3) if the campaign stopped, else ``ACCEPTANCE_FAILED`` (1) if any scenario's
        acceptance criteria failed, else ``OK`` (0).

    Examples
    --------
    >>> int(campaign_exit_code([{"acceptance_passed": True}, {"acceptance_passed": None}], False))
    0
    >>> int(campaign_exit_code([{"acceptance_passed": True}, {"acceptance_passed": False}], False))
    1
    >>> int(campaign_exit_code([{"acceptance_passed": False}], True))
    3
    """
    if stopped:
        return ExitCode.INCOMPLETE
    return ExitCode.verdict(all(r.get("acceptance_passed") is not False for r in rows))
