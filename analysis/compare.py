"""Baseline against current metrics: what changed, with confidence, and whether it is a regression.

Inputs (:func:`load_metrics`): a run folder (its ``results.json``/``trials.csv``/
``manifest.json``), a folder holding ``benchmark.json`` (a nightly report
folder), a folder of run folders (the latest run of each protocol), or a
metrics file (``benchmark.json`` in github-action-benchmark's custom format, as
:mod:`analysis.metrics` writes it).

Verdicts (:func:`compare`), per metric present on both sides:

* ``kind=rate`` (success rates): **regression** when the current rate is lower
  and the two 95 % Wilson intervals do not overlap
  (:func:`analysis.stats.success_rates_differ`, conservative); improvement
  the other way;
* ``kind=speed`` (real-time factors): regression when the current value is
  more than ``speed_threshold`` (default 20 %) below the baseline;
* ``kind=precision`` (mean final error): regression when it grew by more than
  ``z`` (1.96) combined standard errors *and* by more than
  ``precision_floor_deg`` (default 0.05°, below encoder resolution);
* anything else is reported, never a regression.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from analysis import stats
from analysis.metrics import BENCHMARK_NAME, metrics_for_runs, parse_extra, run_metrics


class BadInput(ValueError):
    """An input that is neither a run folder nor a metrics file."""


def _from_list(obj: Any, src: str) -> dict[str, dict]:
    if not isinstance(obj, list) or not all(isinstance(m, dict) and "name" in m and "value" in m for m in obj):
        raise BadInput(f"{src}: not a metrics list [{{name, unit, value, ...}}]")
    return {m["name"]: m for m in obj}


def load_metrics(path: str | Path) -> dict[str, dict]:
    """``name -> metric`` from a run folder, report folder, runs folder or metrics file.

    Parameters
    ----------
    path : str or Path
        A run folder, a ``results.json`` (its run folder is used), a folder holding ``benchmark.json``, a folder
        of run folders (for each protocol, the last run in name order) or a metrics JSON file.

    Returns
    -------
    dict of str to dict
        Metric name to metric (see :func:`analysis.metrics.run_metrics`).

    Raises
    ------
    BadInput
        If the path does not exist, a file is not JSON or not a metrics list, a run folder's results hold no
        metrics, or a folder is none of the kinds above.
    """
    p = Path(path)
    if not p.exists():
        raise BadInput(f"{p}: no such file or folder")
    if p.is_file():
        try:
            obj = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise BadInput(f"{p}: not JSON ({e})") from e
        if isinstance(obj, dict) and "successes" in obj:  # a results.json
            return {m["name"]: m for m in run_metrics(p.parent)}
        return _from_list(obj, str(p))
    if (p / "results.json").exists():
        ms = run_metrics(p)
        if not ms:
            raise BadInput(f"{p}: results.json holds no metrics")
        return {m["name"]: m for m in ms}
    if (p / BENCHMARK_NAME).exists():
        return load_metrics(p / BENCHMARK_NAME)
    runs = sorted(d for d in p.iterdir() if d.is_dir() and (d / "results.json").exists())
    if runs:
        latest: dict[str, Path] = {}
        for d in runs:  # run ids start with a timestamp: the last one per protocol wins
            ms = run_metrics(d)
            if ms:
                latest[ms[0]["name"].split("/")[0]] = d
        return {m["name"]: m for m in metrics_for_runs(latest.values())}
    raise BadInput(f"{p}: neither a run folder, a folder of runs nor a folder with {BENCHMARK_NAME}")


@dataclass
class Change:
    name: str
    unit: str
    baseline: float
    current: float
    kind: str
    direction: str
    verdict: str  # regression | improvement | unchanged | info
    detail: str = ""

    @property
    def delta(self) -> float:
        return self.current - self.baseline


@dataclass
class Comparison:
    changes: list[Change] = field(default_factory=list)
    only_baseline: list[str] = field(default_factory=list)
    only_current: list[str] = field(default_factory=list)

    @property
    def regressions(self) -> list[Change]:
        return [c for c in self.changes if c.verdict == "regression"]


def _ci_text(m: dict, x: dict) -> str:
    if "ci_lo" in x and "ci_hi" in x:
        return f"[{100 * x['ci_lo']:.1f}, {100 * x['ci_hi']:.1f}] %"
    if "sem" in x:
        return f"± {1.96 * x['sem']:.3g}"
    return m.get("range") or ""


def compare(
    base: dict[str, dict],
    cur: dict[str, dict],
    *,
    speed_threshold: float = 0.2,
    precision_floor_deg: float = 0.05,
    z: float = 1.96,
) -> Comparison:
    """Compare the metrics present in both ``base`` and ``cur`` (verdicts as in the module docstring).

    Parameters
    ----------
    base, cur : dict of str to dict
        Baseline and current metrics by name (see :func:`load_metrics`). ``kind`` and ``direction`` are read
        from the ``extra`` tokens, the current side first (defaults ``info`` and ``bigger``).
    speed_threshold : float, optional
        Relative change of a ``speed`` metric (fraction, 0.2 = 20 %) beyond which it is a regression or an
        improvement. Default 0.2.
    precision_floor_deg : float, optional
        Smallest change of a ``precision`` metric (in deg) that can count as significant. Default 0.05.
    z : float, optional
        Number of combined standard errors a ``precision`` metric must change by. Default 1.96.

    Returns
    -------
    Comparison
        One :class:`Change` per common metric, in the order of ``cur``, plus the sorted names found on only one side.
    """
    out = Comparison(only_baseline=sorted(set(base) - set(cur)), only_current=sorted(set(cur) - set(base)))
    for name in [n for n in cur if n in base]:
        b, c = base[name], cur[name]
        xb, xc = parse_extra(b.get("extra")), parse_extra(c.get("extra"))
        kind = str(xc.get("kind") or xb.get("kind") or "info")
        direction = str(xc.get("direction") or xb.get("direction") or "bigger")
        vb, vc = float(b["value"]), float(c["value"])
        verdict, detail = "info", ""
        if kind == "rate" and all(k in x for x in (xb, xc) for k in ("successes", "trials")):
            kb, nb, kc, nc = int(xb["successes"]), int(xb["trials"]), int(xc["successes"]), int(xc["trials"])
            lo_b, hi_b = stats.wilson_interval(kb, nb)
            lo_c, hi_c = stats.wilson_interval(kc, nc)
            differ = stats.success_rates_differ(kb, nb, kc, nc)
            verdict = ("regression" if kc / nc < kb / nb else "improvement") if differ else "unchanged"
            detail = (
                f"{kb}/{nb} CI [{100 * lo_b:.1f}, {100 * hi_b:.1f}] % -> {kc}/{nc} CI "
                f"[{100 * lo_c:.1f}, {100 * hi_c:.1f}] %: intervals {'separate' if differ else 'overlap'}"
            )
        elif kind == "speed":
            if vb > 0:
                rel = vc / vb - 1.0
                worse = -rel if direction == "bigger" else rel
                verdict = (
                    "regression"
                    if worse > speed_threshold
                    else ("improvement" if -worse > speed_threshold else "unchanged")
                )
                detail = f"{100 * rel:+.1f} % (threshold {100 * speed_threshold:.0f} % slower)"
        elif kind == "precision" and "sem" in xb and "sem" in xc:
            se = math.hypot(xb["sem"], xc["sem"])
            d = vc - vb
            worse = d if direction == "smaller" else -d
            sig = abs(d) > z * se and abs(d) > precision_floor_deg
            verdict = ("regression" if worse > 0 else "improvement") if sig else "unchanged"
            detail = (
                f"{d:+.3g} {c.get('unit', '')} vs ± {z * se:.3g} ({z:g} combined s.e.), floor {precision_floor_deg:g}"
            )
        else:
            detail = (
                f"base {_ci_text(b, xb)} cur {_ci_text(c, xc)}".strip() if (b.get("range") or c.get("range")) else ""
            )
        out.changes.append(Change(name, str(c.get("unit", "")), vb, vc, kind, direction, verdict, detail))
    return out


def as_rows(cmp: Comparison) -> list[list[str]]:
    """Table rows of a comparison.

    Parameters
    ----------
    cmp : Comparison
        The result of :func:`compare`.

    Returns
    -------
    list of list of str
        Per change: name, baseline and current (``%.4g``), the signed delta with unit, verdict and detail.
    """
    rows = []
    for c in cmp.changes:
        rows.append(
            [c.name, f"{c.baseline:.4g}", f"{c.current:.4g}", f"{c.delta:+.3g} {c.unit}".strip(), c.verdict, c.detail]
        )
    return rows
