"""``benchctl`` command line (typer).

Exit codes (``docs/architecture.md``): 0 acceptance met / success, 1 acceptance failed,
2 bad input (protocol, options, data), 3 run did not complete (interrupted,
backend fault). Bad input never prints a traceback.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import List, Optional

import typer
from typer.core import TyperCommand
from rich.table import Table

from benchctl import __version__
from benchctl.commands.common import (
    RUNS_ROOT,
    app,
    bad_input,
    check_out_dir,
    check_out_file,
    console,
    dask_available,
    err,
    load_protocol_or_exit,
    resolve_run_or_exit,
    write_text,
)
from benchctl.exitcodes import ExitCode


@app.command()
def version():
    """Print the benchctl version."""
    console.print(__version__)


@app.command()
def validate(files: List[Path] = typer.Argument(..., help="protocol YAML files")):
    """Check protocol files without running anything (exit 0 valid, 2 invalid)."""
    from benchctl.protocol import validate_files

    problems = validate_files(files)
    for p in problems:
        err.print(str(p), markup=False)
    if problems:
        raise typer.Exit(ExitCode.BAD_INPUT)
    for f in files:
        console.print(f"{f}: ok", markup=False)


@app.command()
def schema(out: Optional[Path] = typer.Option(None, "--out", help="write to this file instead of stdout")):
    """Print the JSON Schema (draft-07) of protocol files, for YAML editors."""
    from benchctl.protocol import json_schema

    if out:
        check_out_file(out)
    text = json.dumps(json_schema(), indent=2)
    if out:
        write_text(out, text + "\n")
    else:
        sys.stdout.write(text + "\n")


class _RunCommand(TyperCommand):
    """``run``: ``--live`` without a port (no number after it) serves on the default port."""

    def parse_args(self, ctx, args):
        """Rewrite a bare ``--live`` (last, or not followed by a port) to ``--live=8765``, then parse as usual.

        A number after ``--live`` is its port unless it names an existing file (a protocol saved as
        ``2024``, say): then it is the protocol, and ``--live=PORT`` gives a port explicitly.

        Parameters
        ----------
        ctx : click.Context
            The command's context.
        args : list of str
            The command-line arguments of ``run``; those after ``--`` are left alone.

        Returns
        -------
        list of str
            What :meth:`TyperCommand.parse_args` returns: the arguments it did not consume.
        """
        args = list(args)
        for i, a in enumerate(args):
            if a == "--":
                break
            if a == "--live" and (i + 1 == len(args) or not args[i + 1].isdigit() or Path(args[i + 1]).is_file()):
                args[i] = "--live=8765"
        return super().parse_args(ctx, args)


@app.command(cls=_RunCommand)
def run(
    protocol: Path = typer.Argument(..., help="protocol YAML file"),
    backend: Optional[str] = typer.Option(None, "--backend", help="sim | rig (default: the protocol's backend)"),
    set_: List[str] = typer.Option([], "--set", help="override a protocol key, e.g. --set trials.count=20"),
    seed: Optional[int] = typer.Option(None, "--seed", help="override the protocol's seed"),
    out: Path = typer.Option(RUNS_ROOT, "--out", help="folder the run folder is written into"),
    workers: Optional[int] = typer.Option(None, "--workers", help="simulator processes (default: all cores)"),
    executor: Optional[str] = typer.Option(
        None,
        "--executor",
        help="local | dask (default: dask if DASK_SCHEDULER_ADDRESS is set, else local; dask without an address starts a LocalCluster)",
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar (for CI)"),
    yes: bool = typer.Option(False, "--yes", "-y", help="unattended: never prompt an operator"),
    dry_run: bool = typer.Option(False, "--dry-run", help="print the plan and stop"),
    live: Optional[int] = typer.Option(
        None,
        "--live",
        show_default=False,
        metavar="[PORT]",
        help="serve the samples and events as they are recorded over the Foxglove "
        "WebSocket protocol on 127.0.0.1:PORT (PORT 8765 if left out)",
    ),
):
    """Run a protocol, write a run folder, print the summary (exit 0 met, 1 not met, 2 bad input, 3 incomplete)."""
    overrides = list(set_)
    if seed is not None:
        overrides.append(f"seed={seed}")
    if backend is not None:
        if backend not in ("sim", "rig"):
            raise bad_input(f"--backend {backend}: choose sim or rig")
        overrides.append(f"backend={backend}")
    if workers is not None and workers < 1:
        raise bad_input(f"--workers {workers}: must be at least 1")
    if live is not None and not 0 <= live <= 65535:
        raise bad_input(f"--live {live}: a port is 0-65535")
    if executor is not None and executor not in ("local", "dask"):
        raise bad_input(f"--executor {executor}: choose local or dask")
    loaded = load_protocol_or_exit(protocol, overrides)
    model = loaded.model
    from benchctl import experiments

    plan = experiments.get(model.experiment).plan(model)
    if dry_run:
        _print_plan(plan)
        return
    if model.backend == "sim":
        from benchctl.backends.executors import resolve_kind

        if resolve_kind(executor) == "dask" and not dask_available():
            raise bad_input(
                "--executor dask: dask.distributed is not installed; install it with "
                'pip install -e ".[dask]" (or run with --executor local)'
            )
    check_out_dir(out)
    from benchctl.runner import execute

    opts = {}
    if model.backend == "sim":
        opts = {"workers": workers, "executor": executor}
    elif model.rig is not None:
        opts = {"rig": model.rig.model_dump()}
    total = plan.simulated_seconds()
    argv = ["benchctl"] + sys.argv[1:]
    live_server = _live_server(live) if live is not None else None
    warm = lambda: _import_in_background(model.experiment)  # noqa: E731
    if quiet or not sys.stdout.isatty() and os.environ.get("CI"):
        outcome = execute(
            plan,
            protocol=loaded.data,
            protocol_path=str(protocol),
            backend=model.backend,
            backend_options=opts,
            runs_root=out,
            seed=model.seed,
            argv=argv,
            unattended=yes or quiet,
            live=live_server,
            on_workers_started=warm,
        )
    else:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        with Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.completed:.0f}/{task.total:.0f} bench s"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=err,
        ) as prog:
            task = prog.add_task(f"{model.name} on {model.backend}", total=max(total, 1e-9))
            outcome = execute(
                plan,
                protocol=loaded.data,
                protocol_path=str(protocol),
                backend=model.backend,
                backend_options=opts,
                runs_root=out,
                seed=model.seed,
                argv=argv,
                progress=lambda dt: prog.advance(task, dt),
                unattended=yes,
                live=live_server,
                on_workers_started=warm,
            )
    if live_server is not None:
        live_server.close()
    from analysis.pipeline import analyse_run

    results = None
    try:
        results = analyse_run(outcome.run_dir)
    except Exception as e:  # analysis must not hide that the run itself is on disk
        err.print(f"analysis failed: {type(e).__name__}: {e}", markup=False)
    _print_summary(outcome, results)
    if outcome.status != "complete":
        err.print(
            f"run {outcome.status}: {outcome.reason}; {outcome.samples} samples kept in {outcome.run_dir}", markup=False
        )
        raise typer.Exit(ExitCode.INCOMPLETE)
    if results is None:
        raise typer.Exit(ExitCode.INCOMPLETE)
    passed = (results.get("acceptance") or {}).get("passed")
    raise typer.Exit(ExitCode.verdict(passed))


def _import_in_background(experiment: str) -> None:
    """Import the analysis (pandas, scipy.stats, matplotlib: seconds) in a thread while the simulator's
    workers run, instead of after the run; called once the workers exist, so no fork follows a thread."""
    import importlib
    import threading

    def work():
        try:
            importlib.import_module("analysis.pipeline")
            importlib.import_module(f"analysis.experiments.{experiment}")
            importlib.import_module("analysis.figures")
        except ImportError:  # the analysis imports again after the run and reports the problem there
            return

    threading.Thread(target=work, name="benchctl-import-analysis", daemon=True).start()


def _live_server(port: int):
    """The ``--live`` server on 127.0.0.1:``port`` (exit 2 if it cannot serve there)."""
    from benchctl.recording.live import LiveServer

    try:
        server = LiveServer(port)
    except Exception as e:  # port taken, foxglove-sdk missing
        raise bad_input(f"--live {port}: cannot serve: {e}")
    err.print(
        f"live view on {server.url}: in Foxglove, Open connection -> Foxglove WebSocket -> {server.url}", markup=False
    )
    return server


def _print_plan(plan) -> None:
    t = Table(title=f"plan: {plan.experiment}")
    t.add_column("step")
    t.add_column("what")
    for i, s in enumerate(plan.steps):
        if hasattr(s, "trials"):
            t.add_row(
                str(i),
                f"{len(s.trials)} closed-loop trials, {sum(x.timeout_s for x in s.trials):.1f} bench s, controller {s.controller.get('kind')}",
            )
        elif hasattr(s, "inputs"):
            n = len(next(iter(s.inputs.values()))) if s.inputs else 0
            t.add_row(str(i), f"open-loop sequence '{s.name}', {n} samples ({', '.join(s.inputs)})")
        else:
            t.add_row(str(i), f"operator: {s.message}")
    console.print(t)
    console.print(f"set-up: {plan.setup}", markup=False)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v):
        return f"[{v[0]:.3g}, {v[1]:.3g}]"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_fmt(x)}" for k, x in v.items() if not isinstance(x, (dict, list)))
    return str(v)


def _print_summary(outcome, results) -> None:
    t = Table(title=f"run {outcome.run_dir.name}")
    t.add_column("figure")
    t.add_column("value")
    t.add_row("status", outcome.status)
    t.add_row("samples", str(outcome.samples))
    t.add_row("wall time", f"{outcome.wall_s:.1f} s")
    if results:
        for key in ("trials", "success_rate", "success_ci95", "time_to_tolerance_s", "final_error_deg"):
            if key in results:
                t.add_row(key, _fmt(results[key]))
        for key, v in results.items():
            if key in ("trials", "success_rate", "success_ci95", "time_to_tolerance_s", "final_error_deg"):
                continue
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                t.add_row(key, _fmt(v))
        acc = results.get("acceptance") or {}
        for c in acc.get("criteria", []):
            t.add_row(
                f"criterion {c.get('name')}",
                f"{_fmt(c.get('value'))} {c.get('op')} {c.get('threshold')}: {'pass' if c.get('passed') else 'FAIL'}",
            )
        if acc:
            t.add_row("acceptance", "[green]passed[/green]" if acc.get("passed") else "[red]failed[/red]")
    console.print(t)
    console.print(f"run folder: {outcome.run_dir}", markup=False)


@app.command("list")
def list_(
    runs: Path = typer.Option(RUNS_ROOT, "--runs", help="runs folder"),
    fmt: str = typer.Option("table", "--format", help="table | json"),
):
    """List the runs in runs/ (a damaged run folder is reported on stderr and left out)."""
    from analysis.runs import DamagedRun, read_json_file, read_run_manifest, list_runs

    if fmt not in ("table", "json"):
        raise bad_input(f"--format {fmt}: choose table or json")
    damaged: list = []
    rows = []
    for d in list_runs(runs, damaged):
        try:
            m = read_run_manifest(d)
        except (FileNotFoundError, DamagedRun):
            m = {}
        verdict = ""
        rp = d / "results.json"
        if rp.exists():
            try:
                acc = read_json_file(rp).get("acceptance") or {}
                verdict = "passed" if isinstance(acc, dict) and acc.get("passed") else ("failed" if acc else "")
            except (OSError, DamagedRun):
                verdict = "?"
        proto = m.get("protocol") if isinstance(m.get("protocol"), dict) else {}
        rows.append(
            {
                "run": d.name,
                "experiment": str(proto.get("experiment", "")),
                "backend": str(m.get("backend", "")),
                "status": str(m.get("status", "")),
                "start": str(m.get("start_time", "")),
                "verdict": verdict,
            }
        )
    for d, problem in damaged:
        err.print(f"{problem} (run folder {d.name} skipped)", markup=False, soft_wrap=True)
    if fmt == "json":
        sys.stdout.write(
            json.dumps({"runs": rows, "damaged": [{"run": d.name, "problem": p} for d, p in damaged]}, indent=2) + "\n"
        )
        return
    t = Table(title=str(runs))
    for c in ("run", "experiment", "backend", "status", "start", "verdict"):
        t.add_column(c, no_wrap=True, min_width=max([len(r[c]) for r in rows] + [len(c)]) if c == "run" else None)
    for r in rows:
        t.add_row(*(r[c] for c in ("run", "experiment", "backend", "status", "start", "verdict")))
    console.print(t)


@app.command()
def show(
    run: str = typer.Argument("latest", help="run folder, run id or 'latest'"),
    runs: Path = typer.Option(RUNS_ROOT, "--runs", help="runs folder"),
):
    """Print one run's manifest and results."""
    d = resolve_run_or_exit(run, runs)
    from analysis.runs import DamagedRun, read_json_file, read_run_manifest

    try:
        try:
            manifest = read_run_manifest(d)
        except FileNotFoundError:
            raise bad_input(f"{d / 'manifest.json'}: no manifest in this run folder")
        rp = d / "results.json"
        results = read_json_file(rp, "JSON object (the run's results)") if rp.exists() else None
    except DamagedRun as e:
        raise bad_input(str(e))
    sys.stdout.write(json.dumps({"manifest": manifest, "results": results}, indent=2) + "\n")


@app.command()
def report(
    run: List[str] = typer.Argument(
        None, help="runs (folders, ids, 'latest' or a campaign folder); default: the latest"
    ),
    out: Optional[Path] = typer.Option(None, "--out", help="output file (default: report.<fmt> in the run folder)"),
    fmt: str = typer.Option("html", "--format", help="html | md | json"),
    runs: Path = typer.Option(RUNS_ROOT, "--runs", help="runs folder"),
):
    """Render a report of one run, or of several runs side by side."""
    if fmt not in ("html", "md", "json"):
        raise bad_input(f"--format {fmt}: choose html, md or json")
    if out is not None:
        check_out_file(out)
    dirs = []
    for r in run or ["latest"]:
        camp = Path(r)
        if (camp / "campaign.json").is_file():  # a campaign folder: its scenarios side by side
            scen = sorted(d for d in camp.iterdir() if (d / "manifest.json").is_file())
            if not scen:
                raise bad_input(f"{camp}: a campaign folder without any scenario run folder")
            dirs += scen
        else:
            dirs.append(resolve_run_or_exit(r, runs))
    from analysis.pipeline import analyse_run
    from analysis.report import render, write_report
    from analysis.runs import DamagedRun

    for d in dirs:
        if not (d / "results.json").exists():
            try:
                analyse_run(d)
            except DamagedRun as e:
                raise bad_input(str(e))
            except Exception as e:
                err.print(f"{d.name}: could not analyse: {type(e).__name__}: {e}", markup=False)
    if fmt == "json":  # the metrics also go to benchmark.json (github-action-benchmark), next to the report
        from analysis.metrics import write_benchmark_json

        bench = write_benchmark_json(dirs, out.parent if out is not None else dirs[-1])
        err.print(f"metrics: {bench}", markup=False)
    if fmt == "json" and out is None:
        sys.stdout.write(render(dirs, "json") + "\n")
        return
    target = out or (dirs[-1] / f"report.{fmt}")
    try:
        write_report(dirs, target, fmt)
    except OSError as e:
        raise bad_input(f"{target}: cannot write the report: {e.strerror or e}")
    console.print(f"report: {target}", markup=False)


from benchctl.commands import register_all as _register_all  # noqa: E402

_register_all()


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
