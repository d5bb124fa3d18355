"""Turn a run folder into its figures: ``results.json``, ``trials.csv`` and ``figures/``.

The one entry point the CLI calls after a run (and ``benchctl report`` on runs
that were never analysed). It reads the run folder only.
"""

from __future__ import annotations

from pathlib import Path

from analysis import experiments
from analysis.runs import load_run, write_results, write_trials_csv


def analyse_run(run_dir: str | Path) -> dict:
    """Analyse the run in ``run_dir`` with its experiment's analysis module; returns ``results``.

    Parameters
    ----------
    run_dir : str or Path
        The run folder.

    Returns
    -------
    dict
        The results written to ``results.json`` (with ``run_id``, ``run_status`` and, for a recovered
        ``run.mcap``, a note added when absent). ``trials.csv`` is written when the analysis gives rows.

    Raises
    ------
    analysis.runs.DamagedRun
        If the run folder cannot be read (see :func:`analysis.runs.load_run`).
    """
    run = load_run(Path(run_dir))
    kind = experiments.experiment_of(run.manifest)
    mod = experiments.get(kind)
    out = mod.analyse(run)
    results = out["results"]
    results.setdefault("run_id", Path(run_dir).name)
    results.setdefault("run_status", run.manifest.get("status"))
    if run.recovered:
        results.setdefault("notes", []).append(
            "run.mcap was not finished; samples recovered up to the last flushed chunk"
        )
    write_results(run.path, results)
    if out.get("rows"):
        write_trials_csv(run.path, out["rows"])
    return results
