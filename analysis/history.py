"""A metric over the runs in ``runs/``: rows for a table and a PNG plot.

The metric is a key of ``results.json`` (nested keys with dots, e.g.
``time_to_tolerance_s.median``) or ``realtime_factor`` (bench seconds recorded
per wall second, from the manifest). Success rates carry their Wilson 95 %
interval, drawn as error bars.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from analysis import stats
from benchctl.signals import SAMPLE_PERIOD_S
from analysis.runs import list_runs


def _get(d: Any, dotted: str):
    for part in dotted.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d


def history(runs_root: Path | str = "runs", protocol: str | None = None, metric: str = "success_rate") -> list[dict]:
    """One row per run (oldest first): run id, protocol, start, status, value, interval.

    Parameters
    ----------
    runs_root : Path or str, optional
        The folder holding the run folders (see :func:`analysis.runs.list_runs`). Default ``runs``.
    protocol : str, optional
        Keep only runs whose manifest protocol name equals this. Default: every run.
    metric : str, optional
        A dotted key of ``results.json``, or ``realtime_factor`` (manifest ``samples`` times 1 ms divided
        by ``wall_s``, i.e. bench seconds per wall second). Default ``success_rate``, which also gets its
        Wilson 95 % interval from ``successes`` and ``trials``.

    Returns
    -------
    list of dict
        Keys ``run``, ``protocol``, ``start``, ``status``, ``backend``, ``value`` (None when missing or not a
        number), ``ci_lo`` and ``ci_hi`` (None unless the metric is ``success_rate``). Runs with an
        unreadable manifest are left out.
    """
    rows = []
    for d in list_runs(runs_root):
        try:
            man = json.loads((d / "manifest.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        name = (man.get("protocol") or {}).get("name") or ""
        if protocol and name != protocol:
            continue
        try:
            res = json.loads((d / "results.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            res = None
        lo = hi = None
        if metric == "realtime_factor":
            s, w = man.get("samples"), man.get("wall_s")
            value = (
                s * SAMPLE_PERIOD_S / w
                if isinstance(s, (int, float)) and isinstance(w, (int, float)) and w > 0
                else None
            )
        else:
            value = _get(res, metric) if res else None
            if metric == "success_rate" and res and isinstance(res.get("successes"), int) and res.get("trials"):
                lo, hi = stats.wilson_interval(res["successes"], res["trials"])
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            value = None
        rows.append(
            {
                "run": d.name,
                "protocol": name,
                "start": man.get("start_time", ""),
                "status": man.get("status", ""),
                "backend": man.get("backend", ""),
                "value": value,
                "ci_lo": lo,
                "ci_hi": hi,
            }
        )
    return rows


def plot_history(rows: list[dict], metric: str, out: Path | str, title: str | None = None) -> Path:
    """Write the history as a PNG (value per run in time order; CI bars where known).

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`history`.
    metric : str
        The metric name, used as the y label (and in the default title).
    out : Path or str
        The PNG to write (parent folders created).
    title : str, optional
        Figure title. Default ``"<metric> over runs"``.

    Returns
    -------
    Path
        The written PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    pts = [(i, r) for i, r in enumerate(rows) if r["value"] is not None]
    fig, ax = plt.subplots(figsize=(max(5.0, 0.5 * len(rows) + 2), 3.5))
    if pts:
        xs = [i for i, _ in pts]
        ys = [r["value"] for _, r in pts]
        ax.plot(xs, ys, "o-", color="C0")
        ci = [(i, r) for i, r in pts if r["ci_lo"] is not None]
        if ci:
            ax.errorbar(
                [i for i, _ in ci],
                [r["value"] for _, r in ci],
                yerr=[[r["value"] - r["ci_lo"] for _, r in ci], [r["ci_hi"] - r["value"] for _, r in ci]],
                fmt="none",
                ecolor="C0",
                alpha=0.5,
                capsize=3,
                label="Wilson 95 %",
            )
            ax.legend(loc="best")
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels([r["run"][:15] for r in rows], rotation=45, ha="right", fontsize=7)
    ax.set_ylabel(metric)
    ax.set_title(title or f"{metric} over runs")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
