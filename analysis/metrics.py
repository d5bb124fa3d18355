"""Run metrics for the nightly job, in github-action-benchmark's custom JSON.

github-action-benchmark (``tool: customBiggerIsBetter`` / ``customSmallerIsBetter``)
reads a list ``[{"name", "unit", "value", "range", "extra"}]``. Each analysed
run contributes, under ``<protocol>/``:

==========================  =====  ==========  =========================================
name                        unit   direction   confidence
==========================  =====  ==========  =========================================
``success_rate``            %      bigger      Wilson 95 % interval (``successes``/``trials``)
``final_error_mean_deg``    deg    smaller     ± 1.96 standard errors (from trials.csv)
``final_error_p95_deg``     deg    smaller     —
``time_to_tolerance_median_s``  s  smaller     —
``sim_realtime_factor``     x      bigger      — (bench seconds recorded / wall seconds; sim runs)
==========================  =====  ==========  =========================================

``range`` is the human-readable interval; ``extra`` carries machine-readable
``key=value`` tokens (``direction``, ``kind``, ``successes``, ``trials``,
``ci_lo``, ``ci_hi``, ``sem``, ``n``) that :mod:`analysis.compare` uses, so one
file serves both the action and ``benchctl compare``.

:func:`write_benchmark_json` writes ``benchmark.json`` (all metrics) plus
``benchmark-bigger.json`` / ``benchmark-smaller.json`` (one per action tool).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

from analysis import stats
from benchctl.signals import SAMPLE_PERIOD_S

BENCHMARK_NAME = "benchmark.json"


def _extra(**kv) -> str:
    return " ".join(f"{k}={v}" for k, v in kv.items() if v is not None)


def parse_extra(extra: str | None) -> dict[str, Any]:
    """``"a=1 b=x"`` -> ``{"a": 1.0, "b": "x"}`` (numbers as float).

    Parameters
    ----------
    extra : str or None
        Space-separated ``key=value`` tokens (the ``extra`` field of a metric); tokens without ``=`` are
        ignored. None counts as empty.

    Returns
    -------
    dict of str to Any
        Values that parse as float are floats, the others strings.
    """
    out: dict[str, Any] = {}
    for tok in (extra or "").split():
        if "=" not in tok:
            continue
        k, v = tok.split("=", 1)
        try:
            out[k] = float(v)
        except ValueError:
            out[k] = v
    return out


def _metric(name, unit, value, direction, kind, range_="", **extra) -> dict[str, Any]:
    return {
        "name": name,
        "unit": unit,
        "value": value,
        "range": range_,
        "extra": _extra(direction=direction, kind=kind, **extra),
    }


def _final_errors(run_dir: Path) -> list[float]:
    p = run_dir / "trials.csv"
    if not p.exists():
        return []
    vals = []
    with open(p, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            if str(row.get("complete", "True")).lower() in ("false", "0"):
                continue
            try:
                v = float(row.get("final_error_deg", "nan"))
            except ValueError:
                continue
            if math.isfinite(v):
                vals.append(v)
    return vals


def run_metrics(run_dir: Path | str, name: str | None = None) -> list[dict[str, Any]]:
    """The metrics of one analysed run folder (empty if it has no ``results.json``).

    Parameters
    ----------
    run_dir : Path or str
        The run folder (``results.json``, optional ``manifest.json`` and ``trials.csv``).
    name : str, optional
        Prefix of the metric names. Default: the results' ``protocol``, else the manifest protocol
        name, else the folder name.

    Returns
    -------
    list of dict
        Metrics in github-action-benchmark's format (``name``, ``unit``, ``value``, ``range``, ``extra``), the
        ones of the module table for which the run has data: the success rate in percent, the mean final error
        in deg over the complete trials of ``trials.csv``, the p95 final error in deg, the median time to
        tolerance in s, and (``sim`` backend only) the real-time factor (manifest ``samples`` at 1 ms each over
        ``wall_s``).
    """
    d = Path(run_dir)
    try:
        results = json.loads((d / "results.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    try:
        manifest = json.loads((d / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        manifest = {}
    proto = name or results.get("protocol") or (manifest.get("protocol") or {}).get("name") or d.name
    out = []
    k, n = results.get("successes"), results.get("trials")
    if isinstance(k, (int, float)) and isinstance(n, (int, float)) and n:
        lo, hi = stats.wilson_interval(int(k), int(n))
        out.append(
            _metric(
                f"{proto}/success_rate",
                "%",
                round(100.0 * k / n, 4),
                "bigger",
                "rate",
                f"95% CI {100 * lo:.1f}-{100 * hi:.1f}",
                successes=int(k),
                trials=int(n),
                ci_lo=round(lo, 6),
                ci_hi=round(hi, 6),
            )
        )
    fe = _final_errors(d)
    if fe:
        m = sum(fe) / len(fe)
        sem = (math.sqrt(sum((x - m) ** 2 for x in fe) / (len(fe) - 1)) / math.sqrt(len(fe))) if len(fe) > 1 else 0.0
        out.append(
            _metric(
                f"{proto}/final_error_mean_deg",
                "deg",
                round(m, 6),
                "smaller",
                "precision",
                f"± {1.96 * sem:.3g}",
                sem=round(sem, 8),
                n=len(fe),
            )
        )
    fed = results.get("final_error_deg") or {}
    if isinstance(fed, dict) and isinstance(fed.get("p95"), (int, float)):
        out.append(_metric(f"{proto}/final_error_p95_deg", "deg", fed["p95"], "smaller", "info"))
    ttt = results.get("time_to_tolerance_s") or {}
    if isinstance(ttt, dict) and isinstance(ttt.get("median"), (int, float)):
        out.append(_metric(f"{proto}/time_to_tolerance_median_s", "s", ttt["median"], "smaller", "info"))
    samples, wall = manifest.get("samples"), manifest.get("wall_s")
    if (
        manifest.get("backend") == "sim"
        and isinstance(samples, (int, float))
        and isinstance(wall, (int, float))
        and wall > 0
    ):
        out.append(
            _metric(f"{proto}/sim_realtime_factor", "x", round(samples * SAMPLE_PERIOD_S / wall, 4), "bigger", "speed")
        )
    return out


def metrics_for_runs(run_dirs: Iterable[Path | str]) -> list[dict[str, Any]]:
    """Metrics of several runs; a protocol seen twice gets ``#2``, ``#3`` … in its name.

    Parameters
    ----------
    run_dirs : iterable of Path or str
        Run folders, in order; folders without metrics are skipped.

    Returns
    -------
    list of dict
        The metrics of every run (see :func:`run_metrics`), concatenated.
    """
    out, seen = [], {}
    for d in run_dirs:
        ms = run_metrics(d)
        if not ms:
            continue
        proto = ms[0]["name"].split("/")[0]
        seen[proto] = seen.get(proto, 0) + 1
        if seen[proto] > 1:
            for m in ms:
                m["name"] = m["name"].replace(f"{proto}/", f"{proto}#{seen[proto]}/", 1)
        out.extend(ms)
    return out


def write_benchmark_json(
    run_dirs: Sequence[Path | str], out_dir: Path | str, extra_metrics: Sequence[dict] = ()
) -> Path:
    """Write ``benchmark.json`` (+ ``-bigger``/``-smaller`` splits) into ``out_dir``; returns the main file.

    Parameters
    ----------
    run_dirs : sequence of Path or str
        Run folders (see :func:`metrics_for_runs`).
    out_dir : Path or str
        The folder to write into (created if needed).
    extra_metrics : sequence of dict, optional
        Further metrics appended after those of the runs (e.g. from :func:`speed_metric`). Default: none.

    Returns
    -------
    Path
        ``out_dir/benchmark.json``. Metrics whose value is None (or non-finite) are left out of all files.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ms = stats.json_safe(metrics_for_runs(run_dirs) + list(extra_metrics))
    ms = [m for m in ms if m.get("value") is not None]
    main = out_dir / BENCHMARK_NAME
    main.write_text(json.dumps(ms, indent=2) + "\n", encoding="utf-8")
    for direction in ("bigger", "smaller"):
        part = [m for m in ms if parse_extra(m.get("extra")).get("direction") == direction]
        (out_dir / f"benchmark-{direction}.json").write_text(json.dumps(part, indent=2) + "\n", encoding="utf-8")
    return main


def speed_metric(name: str, realtime_factor: float) -> dict[str, Any]:
    """A speed metric (bigger is better) for ``benchmarks/sim_speed.py`` results.

    Parameters
    ----------
    name : str
        The metric name.
    realtime_factor : float
        Bench seconds simulated per wall-clock second.

    Returns
    -------
    dict
        A metric with unit ``x``, ``direction=bigger`` and ``kind=speed``.
    """
    return _metric(name, "x", realtime_factor, "bigger", "speed")
