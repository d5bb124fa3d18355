"""``benchctl nightly``: the nightly campaign set on the simulator, a report and the metrics file.

Runs every protocol in ``protocols/`` (the positioning campaigns at 0.7 m and
5 m and whatever other protocols exist), on the simulator, with campaigns cut
to ``--trials`` trials (protocols that have ``trials.count``). Run folders go
to ``--runs`` as usual (so ``benchctl history`` sees them); the report
(``report.html``, ``report.json``) and the metrics (``benchmark.json`` for
github-action-benchmark and ``benchctl compare``) go to ``--report-dir``.

Every protocol is validated before the first run starts, so a bad file is
reported (exit 2) before hours of runs rather than after them. Exit 0 when
every run completed, 3 when one did not (the set stops there: an interrupt or a
fault is not followed by more unattended runs). Acceptance verdicts of the
shortened campaigns are in the report; regressions are ``benchctl compare``'s
job.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional

import typer
from rich.table import Table

from benchctl.exitcodes import ExitCode
from benchctl.commands.common import RUNS_ROOT, app, console, err


def campaign_set(protocol_dir: Path) -> list[Path]:
    """The protocols the nightly runs: every ``*.yaml`` in ``protocol_dir``, positioning first.

    Parameters
    ----------
    protocol_dir : Path
        The folder of protocols (``--protocols``); not searched recursively. A missing folder gives no files.

    Returns
    -------
    list of Path
        The ``*.yaml`` files except ``nightly.yaml``: those whose name starts with ``positioning`` first,
        each group in order of file name.
    """
    files = sorted(p for p in protocol_dir.glob("*.yaml") if p.stem != "nightly")
    return sorted(files, key=lambda p: (not p.stem.startswith("positioning"), p.name))


@app.command()
def nightly(
    protocols: Path = typer.Option(Path("protocols"), "--protocols", help="folder of protocols to run"),
    only: List[str] = typer.Option([], "--only", help="run only these protocol files (stems), repeatable"),
    trials: int = typer.Option(20, "--trials", help="trials per campaign (protocols with trials.count)"),
    runs: Path = typer.Option(RUNS_ROOT, "--runs", help="folder the run folders are written into"),
    report_dir: Path = typer.Option(Path("nightly-report"), "--report-dir", help="report and benchmark.json go here"),
    workers: Optional[int] = typer.Option(None, "--workers", help="simulator processes (default: all cores)"),
    executor: Optional[str] = typer.Option(None, "--executor", help="local | dask"),
    set_: List[str] = typer.Option([], "--set", help="extra override for every protocol"),
):
    """Run the nightly campaign set on the simulator and write report + metrics."""
    from analysis.metrics import write_benchmark_json
    from analysis.pipeline import analyse_run
    from analysis.report import write_report
    from benchctl import experiments
    from benchctl.protocol import ProtocolError, load_protocol
    from benchctl.runner import execute

    if trials < 1:
        err.print("--trials must be at least 1", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    if executor is not None and executor not in ("local", "dask"):
        err.print(f"--executor {executor}: choose local or dask", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    if workers is not None and workers < 1:
        err.print(f"--workers {workers}: must be at least 1", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    from benchctl.backends.executors import resolve_kind
    from benchctl.commands.common import bad_input, check_out_dir, dask_available

    if resolve_kind(executor) == "dask" and not dask_available():
        raise bad_input(
            '--executor dask: dask.distributed is not installed; install it with pip install -e ".[dask]" '
            "(or run with --executor local)"
        )
    check_out_dir(runs, "--runs")
    check_out_dir(report_dir, "--report-dir")
    files = campaign_set(protocols)
    if only:
        files = [f for f in files if f.stem in only]
    if not files:
        err.print(f"no protocols to run in {protocols}", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    dirs, table = [], Table(title="nightly")
    for c in ("protocol", "status", "trials", "wall s", "verdict"):
        table.add_column(c)
    loaded_set = []
    for f in files:
        base = ["backend=sim"] + list(set_)
        try:
            first = load_protocol(f, base)
            ov = base + ([f"trials.count={trials}"] if "count" in (first.data.get("trials") or {}) else [])
            loaded_set.append((f, load_protocol(f, ov) if ov != base else first))
        except ProtocolError as e:
            for p in e.problems:
                err.print(str(p), markup=False)
            raise typer.Exit(ExitCode.BAD_INPUT)
    incomplete = False
    for f, loaded in loaded_set:
        model = loaded.model
        plan = experiments.get(model.experiment).plan(model)
        outcome = execute(
            plan,
            protocol=loaded.data,
            protocol_path=str(f),
            backend="sim",
            backend_options={"workers": workers, "executor": executor},
            runs_root=runs,
            seed=model.seed,
            argv=["benchctl"] + sys.argv[1:],
            unattended=True,
        )
        verdict = ""
        try:
            res = analyse_run(outcome.run_dir)
            acc = (res or {}).get("acceptance") or {}
            verdict = "passed" if acc.get("passed") else ("failed" if acc else "")
        except Exception as e:
            verdict = f"analysis failed: {type(e).__name__}: {e}"
        dirs.append(outcome.run_dir)
        table.add_row(model.name, outcome.status, str(plan.n_trials()), f"{outcome.wall_s:.1f}", verdict)
        if outcome.status != "complete":
            incomplete = True
            err.print(f"{f}: run {outcome.status} ({outcome.reason}); the nightly set stops here", markup=False)
            break
    console.print(table)
    report_dir.mkdir(parents=True, exist_ok=True)
    write_report(dirs, report_dir / "report.html", "html")
    write_report(dirs, report_dir / "report.json", "json")
    bench = write_benchmark_json(dirs, report_dir)
    (report_dir / "runs.txt").write_text("".join(f"{d}\n" for d in dirs), encoding="utf-8")
    console.print(f"report: {report_dir / 'report.html'}\nmetrics: {bench}", markup=False)
    raise typer.Exit(ExitCode.INCOMPLETE if incomplete else ExitCode.OK)
