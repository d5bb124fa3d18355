"""Helpers shared by the thesis identification analyses (torque_angle, torque_speed, tube_fill,
exhaust_downstream). Private: not an experiment kind itself."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np


def trials(samples) -> dict[int, dict[str, np.ndarray]]:
    """``{trial: {column: array}}`` of a run's samples, each trial sorted by time.

    Parameters
    ----------
    samples : pandas.DataFrame or None
        A run's samples with columns ``trial`` and ``t`` (s) plus the signals
        (SI units, pressures in Pa absolute).

    Returns
    -------
    dict of int to dict of str to ndarray
        Per trial number, every column except ``trial`` as a float array,
        sorted by ``t`` (stable); empty for ``None`` or an empty frame.
    """
    out: dict[int, dict[str, np.ndarray]] = {}
    if samples is None or len(samples) == 0:
        return out
    for tid, g in samples.groupby("trial", sort=True):
        g = g.sort_values("t", kind="stable")
        out[int(tid)] = {c: g[c].to_numpy(dtype=float) for c in g.columns if c != "trial"}
    return out


def criterion(name: str, value, op: str, threshold, unit: str = "") -> dict[str, Any]:
    """One acceptance criterion; ``op`` is ``>=``, ``<=``, ``within`` (threshold = [lo, hi]) or ``is``.

    Parameters
    ----------
    name : str
        Criterion name in ``results.json``.
    value : float, bool or None
        Measured value; ``None`` or NaN fails the criterion.
    op : str
        ``'>='``, ``'<='``, ``'<'``, ``'within'`` (inclusive range) or ``'is'``
        (equality); any other string fails the criterion.
    threshold : float, bool or sequence of two floats
        Limit to compare ``value`` with, ``[lo, hi]`` for ``'within'``.
    unit : str, optional
        Unit of ``value`` and ``threshold``, recorded only when non-empty.

    Returns
    -------
    dict
        ``name``, ``value``, ``op``, ``threshold``, ``passed`` (bool) and,
        when given, ``unit``.
    """
    ok = False
    if value is not None and not (isinstance(value, float) and math.isnan(value)):
        if op == ">=":
            ok = value >= threshold
        elif op == "<=":
            ok = value <= threshold
        elif op == "<":
            ok = value < threshold
        elif op == "within":
            ok = threshold[0] <= value <= threshold[1]
        elif op == "is":
            ok = value == threshold
    c = {"name": name, "value": value, "op": op, "threshold": threshold, "passed": bool(ok)}
    if unit:
        c["unit"] = unit
    return c


def acceptance(criteria: Iterable[dict]) -> dict[str, Any]:
    """Overall verdict of a list of criteria.

    Parameters
    ----------
    criteria : iterable of dict
        Criteria as returned by :func:`criterion` (each with ``passed``).

    Returns
    -------
    dict
        ``passed``: True when there is at least one criterion and all passed;
        ``criteria``: the criteria as a list.
    """
    crit = list(criteria)
    return {"passed": bool(crit) and all(c["passed"] for c in crit), "criteria": crit}


def speed_rad_s(t: np.ndarray, phi: np.ndarray) -> float:
    """Mean speed over a window from the encoder angle: least-squares slope of φ(t).

    Parameters
    ----------
    t : ndarray
        Sample times in s.
    phi : ndarray
        Shaft angle in rad at those times.

    Returns
    -------
    float
        Speed in rad/s; NaN for fewer than two samples.
    """
    if t.size < 2:
        return math.nan
    return float(np.polyfit(t - t[0], phi, 1)[0])


def sample_rate_hz(t: np.ndarray) -> float:
    """Sample rate of a uniformly sampled trial: the reciprocal of the median sample interval.

    The analyses take their windows (``average_ms``, ``dwell_ms``, ...) in time and turn them into sample
    counts with this rate, so a record logged at another rate than the bench's 1 kHz is windowed right.

    Parameters
    ----------
    t : ndarray
        Sample times in s (at least two, increasing).

    Returns
    -------
    float
        Rate in Hz; NaN for fewer than two samples or no positive interval.

    Examples
    --------
    >>> round(sample_rate_hz(np.arange(5) * 0.004), 6)
    250.0
    """
    d = np.diff(np.asarray(t, dtype=float))
    d = d[d > 0]
    return float(1.0 / np.median(d)) if d.size else math.nan


def samples_in(ms: float, rate_hz: float) -> int:
    """Number of samples a window of ``ms`` milliseconds spans at ``rate_hz``.

    Parameters
    ----------
    ms : float
        Window length, in ms.
    rate_hz : float
        Sample rate, in Hz (:func:`sample_rate_hz`).

    Returns
    -------
    int
        The window's length in samples, rounded to the nearest whole sample.

    Examples
    --------
    >>> samples_in(800, 1000.0), samples_in(800, 250.0)
    (800, 200)
    """
    return int(round(float(ms) * 1e-3 * rate_hz))


def save(F, fig, run_path, rel: str) -> str:
    """Save ``fig`` under the run folder with ``F.save``.

    Parameters
    ----------
    F : module
        :mod:`analysis.figures` (passed in so that it is imported lazily).
    fig : matplotlib.figure.Figure
        The figure to write.
    run_path : str or pathlib.Path
        Run folder.
    rel : str
        Path of the image relative to ``run_path`` (e.g. ``"figures/x.png"``).

    Returns
    -------
    str
        ``rel``, for the list of written figures.
    """
    F.save(fig, Path(run_path) / rel)
    return rel


def section(ctx, title: str, rows: list[list[str]], kind: str, figures: Iterable[str]) -> str:
    """Report section: key figures, the simulated-vs-target table, the notes, the figures.

    Parameters
    ----------
    ctx : analysis.report.SectionContext
        The run and the format-aware building blocks.
    title : str
        Section heading.
    rows : list of list of str
        ``[key figure, value]`` rows; no table when empty.
    kind : str
        Experiment kind, to look up the targets with
        :func:`analysis.targets.compare`.
    figures : iterable of str
        Figure paths relative to the run folder.

    Returns
    -------
    str
        The section in ``ctx``'s format.
    """
    from analysis import targets

    r = ctx.results or {}
    out = [ctx.heading(title, 3)]
    if rows:
        out.append(ctx.table(rows, header=["key figure", "value"]))
    trows = targets.compare(kind, r)
    if trows:
        out.append(ctx.heading("Simulated figures against their targets", 4))
        out.append(
            ctx.table(
                [[t["figure"], t["source"], t["target"], t["value"], "pass" if t["passed"] else "FAIL"] for t in trows],
                header=["figure", "source", "target", "this run", "result"],
            )
        )
    if r.get("thesis_reference"):
        out.append(ctx.paragraph(r["thesis_reference"]))
    out.append(ctx.notes_and_figures(r.get("notes"), figures))
    return "".join(out)
