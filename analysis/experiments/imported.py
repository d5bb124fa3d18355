"""Imported measured data (``benchctl import FILE.csv``): a summary of what is in the run.

Per signal: samples, NaN count, min/mean/max; the sample rate (median step),
non-uniform steps and gaps (steps above 1.5× the median), and one plot of
the signals against time (the first :data:`MAX_PLOTTED_SIGNALS`; a record of
2000 columns would otherwise draw a figure 3200 inches tall).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from analysis import stats

KIND = "imported"
#: Most signals drawn in ``signals.png`` (standard bench signals first, then in column order).
MAX_PLOTTED_SIGNALS = 16


def analyse(run, *, figures: bool = True) -> dict[str, Any]:
    """Summary of an imported record: per-signal statistics, sample rate, gaps and a signal plot.

    Parameters
    ----------
    run : analysis.runs.RunData
        Needs ``.samples`` (a ``t`` column in s, optionally ``trial``, and any
        signals), ``.manifest`` (``protocol.name`` and
        ``protocol.source_file`` are reported) and ``.path``.
    figures : bool, optional
        Write ``figures/signals.png`` into ``run.path`` (default True).

    Returns
    -------
    dict
        ``results`` (JSON-safe: per-signal ``samples``, ``nan``, ``min``,
        ``mean``, ``max``; ``duration_s``, ``sample_period_median_s`` in s,
        ``sample_rate_hz`` in Hz, ``uniform`` (every step within 1 % of the
        median), ``gaps`` (steps above 1.5 times the median), ``largest_step_s``,
        the first 20 ``gap_times_s`` and, when the figure is drawn,
        ``plotted_signals``) and ``figures`` (paths relative to ``run.path``).
    """
    s = run.samples
    proto = (run.manifest or {}).get("protocol") or {}
    t = s["t"].to_numpy(dtype=float) if "t" in s else np.empty(0)
    names = [c for c in s.columns if c not in ("trial", "t")]
    dt = np.diff(t)
    med = float(np.median(dt)) if len(dt) else None
    gaps = np.nonzero(dt > 1.5 * med)[0] if med else np.empty(0, dtype=int)
    sig = {}
    for c in names:
        v = s[c].to_numpy(dtype=float)
        fin = v[np.isfinite(v)]
        sig[c] = {
            "samples": int(v.size),
            "nan": int(v.size - fin.size),
            "min": float(fin.min()) if fin.size else None,
            "mean": float(fin.mean()) if fin.size else None,
            "max": float(fin.max()) if fin.size else None,
        }
    results = {
        "experiment": KIND,
        "protocol": proto.get("name"),
        "source_file": proto.get("source_file"),
        "samples": int(t.size),
        "signals": sig,
        "signal_names": names,
        "duration_s": float(t[-1] - t[0]) if t.size else None,
        "sample_period_median_s": med,
        "sample_rate_hz": (1.0 / med) if med else None,
        "uniform": bool(len(dt) and np.all(np.abs(dt - med) <= 0.01 * med)),
        "gaps": int(len(gaps)),
        "largest_step_s": float(dt.max()) if len(dt) else None,
        "gap_times_s": [float(t[i]) for i in gaps[:20]],
    }
    written = []
    if figures and names and t.size:
        from analysis import figures as F
        from benchctl.signals import SIGNALS

        shown = sorted(names, key=lambda c: (c not in SIGNALS, names.index(c)))[:MAX_PLOTTED_SIGNALS]
        results["plotted_signals"] = shown
        fig, axes = F.new_figure(len(shown), 1, figsize=(8.0, 1.6 * len(shown) + 0.8), sharex=True, squeeze=False)
        step = max(1, t.size // 20000)
        for ax, c in zip(axes[:, 0], shown):
            ax.plot(F.decimate(t, step), F.decimate(s[c].to_numpy(dtype=float), step), color=F.COLORS["data"])
            ax.set_ylabel(c)
        axes[-1, 0].set_xlabel("t [s]")
        F.save(fig, Path(run.path) / "figures" / "signals.png")
        written.append("figures/signals.png")
    return {"results": stats.json_safe(results), "figures": written}


def render_section(ctx) -> str:
    """Report section for this experiment, any format (``ctx``: :class:`analysis.report.SectionContext`).

    Parameters
    ----------
    ctx : analysis.report.SectionContext
        The run (its ``results.json`` as written by :func:`analyse`) and the
        format-aware building blocks.

    Returns
    -------
    str
        The section in ``ctx``'s format.
    """
    r = ctx.results or {}
    out = [ctx.heading("Imported data", 3)]
    out.append(
        ctx.paragraph(
            f"{r.get('samples')} samples from {r.get('source_file')}; median sample rate "
            f"{(r.get('sample_rate_hz') or 0):.4g} Hz, {'uniform' if r.get('uniform') else 'non-uniform'}"
            f" time, {r.get('gaps')} gap(s)."
        )
    )
    rows = [[k, v["samples"], v["nan"], v["min"], v["mean"], v["max"]] for k, v in (r.get("signals") or {}).items()]
    out.append(
        ctx.table(
            [[str(x) if not isinstance(x, float) else f"{x:.4g}" for x in row] for row in rows],
            header=["signal", "samples", "NaN", "min", "mean", "max"],
        )
    )
    out.append(ctx.figure("signals.png"))
    return "".join(out)
