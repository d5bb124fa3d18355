"""``benchctl compare BASELINE CURRENT``: metric changes with confidence intervals; exit 1 on a regression."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer
from rich.table import Table

from benchctl.exitcodes import ExitCode
from benchctl.commands.common import app, console, err


@app.command()
def compare(
    baseline: Path = typer.Argument(..., help="run folder, nightly report folder, runs folder or benchmark.json"),
    current: Path = typer.Argument(..., help="the same kinds of input"),
    speed_threshold: float = typer.Option(
        0.2, "--speed-threshold", help="relative slow-down that counts as a regression (0.2 = 20 %)"
    ),
    precision_floor_deg: float = typer.Option(
        0.05, "--precision-floor-deg", help="smallest growth of the mean final error that can count [deg]"
    ),
    fmt: str = typer.Option("table", "--format", help="table | json"),
):
    """Compare metrics (exit 0 no regression, 1 a metric got significantly worse, 2 bad input).

    A success rate regresses when its 95 % Wilson interval separates from the
    baseline's; a speed when it is more than --speed-threshold slower; the mean
    final error when it grew by more than 1.96 combined standard errors (and
    the floor).
    """
    from analysis.compare import BadInput, as_rows, compare as _compare, load_metrics

    if fmt not in ("table", "json"):
        err.print(f"--format {fmt}: choose table or json", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    if not 0 < speed_threshold < 10:
        err.print("--speed-threshold must be in (0, 10)", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    try:
        b = load_metrics(baseline)
        c = load_metrics(current)
    except BadInput as e:
        err.print(str(e), markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    res = _compare(b, c, speed_threshold=speed_threshold, precision_floor_deg=precision_floor_deg)
    if not res.changes:
        err.print(f"no metric in common between {baseline} and {current}", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    if fmt == "json":
        sys.stdout.write(
            json.dumps(
                {
                    "changes": [dict(vars(ch), delta=ch.delta) for ch in res.changes],
                    "only_baseline": res.only_baseline,
                    "only_current": res.only_current,
                    "regressions": [ch.name for ch in res.regressions],
                },
                indent=2,
            )
            + "\n"
        )
    else:
        t = Table(title=f"{baseline} -> {current}")
        t.add_column("metric", no_wrap=True)
        for col in ("baseline", "current", "change", "verdict", "confidence"):
            t.add_column(col)
        for row in as_rows(res):
            style = {"regression": "red", "improvement": "green"}.get(row[4])
            t.add_row(*row, style=style)
        console.print(t)
        for name in res.only_baseline:
            console.print(f"only in baseline: {name}", markup=False)
        for name in res.only_current:
            console.print(f"new: {name}", markup=False)
        if res.regressions:
            console.print(
                f"{len(res.regressions)} regression(s): " + ", ".join(ch.name for ch in res.regressions), markup=False
            )
        else:
            console.print("no significant regression", markup=False)
    raise typer.Exit(ExitCode.verdict(not res.regressions))
