"""``benchctl history [PROTOCOL]``: a metric over the runs in runs/, as a table and a PNG plot."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from benchctl.exitcodes import ExitCode
from benchctl.commands.common import RUNS_ROOT, app, console, err


@app.command()
def history(
    protocol: Optional[str] = typer.Argument(None, help="protocol name (default: every run)"),
    metric: str = typer.Option(
        "success_rate",
        "--metric",
        help="results.json key (dots for nested, e.g. time_to_tolerance_s.median) or realtime_factor",
    ),
    runs: Path = typer.Option(RUNS_ROOT, "--runs", help="runs folder"),
    plot: Optional[Path] = typer.Option(
        None, "--plot", help="PNG to write (default: <runs>/history-<protocol>-<metric>.png)"
    ),
    no_plot: bool = typer.Option(False, "--no-plot", help="table only"),
):
    """Show a metric over the runs (oldest first) and plot it."""
    from analysis.history import history as _history, plot_history

    if not runs.is_dir():
        err.print(f"{runs}: no runs folder", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    if plot is not None and not no_plot:
        from benchctl.commands.common import check_out_file

        check_out_file(plot, "--plot")
    rows = _history(runs, protocol, metric)
    t = Table(title=f"{metric} — {protocol or 'all protocols'} ({len(rows)} runs)")
    t.add_column("run", no_wrap=True, min_width=max([len(r["run"]) for r in rows] + [3]))
    for c in ("protocol", "status", metric, "95 % CI"):
        t.add_column(c)
    for r in rows:
        v = "—" if r["value"] is None else f"{r['value']:.4g}"
        ci = "" if r["ci_lo"] is None else f"[{r['ci_lo']:.3g}, {r['ci_hi']:.3g}]"
        t.add_row(r["run"], r["protocol"], str(r["status"]), v, ci)
    console.print(t)
    if not rows:
        return
    if not no_plot:
        import re

        stem = re.sub(r"[^A-Za-z0-9_-]+", "_", f"{protocol or 'all'}-{metric}")
        target = plot or (runs / f"history-{stem}.png")
        plot_history(rows, metric, target, title=f"{protocol or 'all protocols'}: {metric}")
        console.print(f"plot: {target}", markup=False)
