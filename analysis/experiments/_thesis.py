"""Helpers shared by the thesis identification analyses (torque_angle, torque_speed, tube_fill,
exhaust_downstream). Private: not an experiment kind itself."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np


def trials(samples) -> dict[int, dict[str, np.ndarray]]:
    """``{trial: {column: array}}`` of a run's samples, each trial sorted by time."""
    out: dict[int, dict[str, np.ndarray]] = {}
    if samples is None or len(samples) == 0:
        return out
    for tid, g in samples.groupby("trial", sort=True):
        g = g.sort_values("t", kind="stable")
        out[int(tid)] = {c: g[c].to_numpy(dtype=float) for c in g.columns if c != "trial"}
    return out


def criterion(name: str, value, op: str, threshold, unit: str = "") -> dict[str, Any]:
    """One acceptance criterion; ``op`` is ``>=``, ``<=``, ``within`` (threshold = [lo, hi]) or ``is``."""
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
    crit = list(criteria)
    return {"passed": bool(crit) and all(c["passed"] for c in crit), "criteria": crit}


def speed_rad_s(t: np.ndarray, phi: np.ndarray) -> float:
    """Mean speed over a window from the encoder angle: least-squares slope of φ(t)."""
    if t.size < 2:
        return math.nan
    return float(np.polyfit(t - t[0], phi, 1)[0])


def save(F, fig, run_path, rel: str) -> str:
    F.save(fig, Path(run_path) / rel)
    return rel


def section(ctx, title: str, rows: list[list[str]], kind: str, figures: Iterable[str]) -> str:
    """Report section: key figures, the simulated-vs-target table, the notes, the figures."""
    from analysis import targets

    r = ctx.results or {}
    out = [ctx.heading(title, 3)]
    if rows:
        out.append(ctx.table(rows, header=["key figure", "value"]))
    trows = targets.compare(kind, r)
    if trows:
        out.append(ctx.heading("Simulated figures against their targets", 4))
        out.append(ctx.table([[t["figure"], t["source"], t["target"], t["value"], "pass" if t["passed"] else "FAIL"]
                              for t in trows], header=["figure", "source", "target", "this run", "result"]))
    if r.get("thesis_reference"):
        out.append(ctx.paragraph(r["thesis_reference"]))
    out.append(ctx.notes_and_figures(r.get("notes"), figures))
    return "".join(out)
