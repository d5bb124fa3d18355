"""Positioning experiment (thesis ch. 5-6): closed-loop set-point trials.

Each trial starts with a set-point ``phi_ref`` (fixed from the trial's first
sample on) and runs for the protocol's ``trials.timeout_s``. A trial succeeds
when the position error ``e = phi_ref - phi`` enters the tolerance band
``|e| <= positioning.tolerance_deg`` no later than ``positioning.within_s`` and
stays inside it to the end of the trial. The run's success rate carries a Wilson
95 % interval (:func:`analysis.stats.wilson_interval`), because the thesis'
claims ("0.5 deg in 100 % of cases", "1 deg within 10 s in 90 % of cases") are
binomial proportions over a few dozen trials.

Public API
----------
``trial_metrics(t, phi, phi_ref, tolerance_rad, within_s)``  pure, one trial
``analyse(run, *, figures=True)``                            results + rows + figures
``analyse_and_write(run)``                                   also writes results.json, trials.csv
``render_section(ctx)``                                 report section
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from analysis import stats

KIND = "positioning"

#: What the thesis reports for positioning (abstract; ch. 5-6), shown next to the run's figures.
THESIS_REFERENCE = (
    "Thesis (ch. 5-6): with the valves close to the motor (0.7 m tubes) a precision of "
    "0.5\u00b0 is achieved in 100 % of cases in most scenarios, 1\u00b0 in the others; with "
    "5 m tubes between valves and motor, 1\u00b0 precision is achieved within 10 s in 90 % of cases."
)

#: Figure files written by :func:`analyse`, relative to the run folder.
FIGURES = ("figures/trajectories.png", "figures/error_histogram.png", "figures/time_to_tolerance_cdf.png")

#: Plot every n-th sample of a trajectory (plots only; metrics use every sample).
PLOT_DECIMATION = 10

#: Fixed subplot margins of the figures (fractions of the figure; :func:`analysis.figures.new_figure`): their
#: labels differ little from run to run (symlog degrees, volts up to 10, trial counts, fractions), and a
#: fixed layout saves the constrained layout's extra drawing pass (the tests check that nothing drawn
#: reaches outside the picture).
MARGINS = {
    "trajectories": dict(left=0.095, right=0.91, bottom=0.075, top=0.955, hspace=0.1),
    "small": dict(left=0.115, right=0.97, bottom=0.12, top=0.925),
}

#: Trials whose control signals are drawn in the second panel of trajectories.png.
N_CONTROL_TRACES = 3

_ACCEPTANCE = {
    # protocol key: (criterion name, results getter, operator)
    "min_success_rate": ("success_rate", lambda r: r["success_rate"], ">="),
    "max_time_to_tolerance_p90_s": ("time_to_tolerance_p90_s", lambda r: r["time_to_tolerance_s"]["p90"], "<="),
    "max_final_error_p95_deg": ("final_error_p95_deg", lambda r: r["final_error_deg"]["p95"], "<="),
}

ROW_COLUMNS = (
    "trial",
    "move_deg",
    "final_error_deg",
    "final_error_signed_deg",
    "t_first_in_s",
    "t_settle_s",
    "overshoot_deg",
    "success",
    "complete",
    "n_samples",
)


def _sample_period_s() -> float:
    try:
        from benchctl.signals import SAMPLE_PERIOD_S

        return float(SAMPLE_PERIOD_S)
    except ImportError:  # analysis must work on a bare checkout of the analysis side
        return 1e-3


# --------------------------------------------------------------------------- one trial


def trial_metrics(t, phi, phi_ref, tolerance_rad: float, within_s: float) -> dict[str, Any]:
    """Positioning figures of merit of one trial.

    Parameters
    ----------
    t : array_like
        Sample times since the start of the trial [s], increasing.
    phi : array_like
        Shaft angle [rad].
    phi_ref : array_like or float
        Set-point [rad]. It may only change at t = 0; the value at the first
        sample is the trial's set-point.
    tolerance_rad : float
        Half-width of the tolerance band [rad]; inside means ``|e| <= tolerance``.
    within_s : float
        Deadline for settling [s since trial start].

    Returns
    -------
    dict
        ``move_deg``
            Initial error ``phi_ref - phi[0]`` [deg], signed: the commanded move.
        ``final_error_deg`` / ``final_error_signed_deg``
            ``|phi_ref - phi|`` / ``phi_ref - phi`` at the last sample [deg].
        ``t_first_in_s``
            First time ``|e| <= tol`` [s]; NaN if never.
        ``t_settle_s``
            Time of the last entry into the band: from this sample to the end of
            the trial ``|e| <= tol`` holds. NaN if the trial ends outside.
        ``overshoot_deg``
            Largest excursion past the set-point in the direction of the move
            [deg], >= 0 (0 if the shaft never crossed it). With no commanded
            move (initial error exactly 0) every excursion counts: max ``|e|``.
        ``success``
            ``t_settle_s <= within_s``: inside the band by the deadline and
            still inside at the end of the trial.

    Notes
    -----
    The metric is evaluated on every sample; a trial that exits the band for
    a single sample after ``within_s`` is not a success, which is the
    conservative reading of the thesis' "1 deg within 10 s" (the brake and the
    directional valves may kick the shaft after a first entry).
    """
    t = np.asarray(t, dtype=float).ravel()
    phi = np.asarray(phi, dtype=float).ravel()
    ref = np.asarray(phi_ref, dtype=float).ravel()
    if t.size == 0 or phi.size != t.size:
        raise ValueError(f"need equal, non-empty t and phi (got {t.size} and {phi.size} samples)")
    if ref.size not in (1, t.size):
        raise ValueError("phi_ref must be a scalar or have one value per sample")
    if not tolerance_rad > 0:
        raise ValueError(f"tolerance must be positive, got {tolerance_rad}")
    setpoint = float(ref[0])
    e = setpoint - phi
    ae = np.abs(e)
    # Encoder angles are multiples of 2 pi / 2000 and tolerances are round degrees:
    # a sample exactly on the band edge must count as inside despite rounding.
    inside = ae <= tolerance_rad * (1.0 + 1e-9)

    t_first = float(t[np.argmax(inside)]) if inside.any() else math.nan
    if inside[-1]:
        outside_idx = np.flatnonzero(~inside)
        t_settle = float(t[outside_idx[-1] + 1]) if outside_idx.size else float(t[0])
    else:
        t_settle = math.nan

    direction = np.sign(e[0])
    if direction == 0:
        overshoot = float(ae.max())
    else:
        # past the set-point in the move direction <=> the error changed sign
        overshoot = max(0.0, float(np.max(-direction * e)))

    return {
        "move_deg": math.degrees(float(e[0])),
        "final_error_deg": math.degrees(float(ae[-1])),
        "final_error_signed_deg": math.degrees(float(e[-1])),
        "t_first_in_s": t_first,
        "t_settle_s": t_settle,
        "overshoot_deg": math.degrees(overshoot),
        "success": bool(not math.isnan(t_settle) and t_settle <= within_s),
    }


# --------------------------------------------------------------------------- a run


def _split_trials(samples) -> list[tuple[Any, dict[str, np.ndarray]]]:
    """``[(trial_id, {column: array})]`` in trial order, without a pandas groupby per column."""
    if samples is None or len(samples) == 0:
        return []
    trial = samples["trial"].to_numpy()
    order = np.argsort(trial, kind="stable")
    if not np.all(order == np.arange(order.size)):
        samples = samples.iloc[order]
        trial = trial[order]
    cols = {c: samples[c].to_numpy() for c in samples.columns if c != "trial"}
    ids, starts = np.unique(trial, return_index=True)
    bounds = list(starts) + [trial.size]
    out = []
    for i, tid in enumerate(ids):
        sl = slice(bounds[i], bounds[i + 1])
        out.append((tid.item() if hasattr(tid, "item") else tid, {c: a[sl] for c, a in cols.items()}))
    return out


def _criteria(acceptance: Mapping[str, Any] | None, results: dict, notes: list[str]) -> dict:
    criteria = []
    for key, threshold in (acceptance or {}).items():
        if threshold is None:
            continue
        if key not in _ACCEPTANCE:
            notes.append(f"acceptance criterion {key!r} is not known to the positioning analysis and was ignored")
            continue
        name, getter, op = _ACCEPTANCE[key]
        value = getter(results)
        ok = (
            value is not None
            and not (isinstance(value, float) and math.isnan(value))
            and (value >= threshold if op == ">=" else value <= threshold)
        )
        criteria.append({"name": name, "value": value, "op": op, "threshold": threshold, "passed": bool(ok)})
    passed = all(c["passed"] for c in criteria) and results["trials"] > 0
    if results["trials"] == 0:
        notes.append("no complete trial: acceptance cannot be met")
    return {"passed": bool(passed), "criteria": criteria}


def analyse(run, *, figures: bool = True) -> dict[str, Any]:
    """Positioning statistics of a run.

    Parameters
    ----------
    run : RunData-like
        Needs ``.path``, ``.manifest`` (with the resolved protocol under
        ``"protocol"``) and ``.samples`` (columns ``trial, t, phi, phi_ref``;
        ``u_prop`` and ``dir`` are plotted when present).
    figures : bool
        Write the PNGs into ``run.path / "figures"`` (default True).

    Returns
    -------
    dict
        ``{"results": dict for results.json (JSON-safe: NaN -> None),
        "rows": list of dicts for trials.csv, "figures": [paths relative to run.path]}``.

    Notes
    -----
    A trial with fewer samples than ``trials.timeout_s`` at 1 kHz (one sample of
    slack) is incomplete (the run was interrupted during it): it is listed in
    ``rows`` with ``complete: False`` and ``success: None`` and left out of every
    statistic; ``trials_excluded`` counts them. ``trials`` counts the complete
    trials the statistics are over. ``time_to_tolerance_s`` is over the
    successful trials only (it is the settling time *given* success; the
    success rate says how often that happens).
    """
    manifest = run.manifest or {}
    proto = manifest.get("protocol") or {}
    pos = proto.get("positioning") or {}
    tcfg = proto.get("trials") or {}
    if "tolerance_deg" not in pos or "within_s" not in pos:
        raise ValueError("protocol.positioning needs tolerance_deg and within_s")
    tol_deg = float(pos["tolerance_deg"])
    within_s = float(pos["within_s"])
    timeout_s = tcfg.get("timeout_s")
    planned = tcfg.get("count")
    dt = _sample_period_s()
    min_samples = None if timeout_s is None else int(round(float(timeout_s) / dt)) - 1

    rows: list[dict[str, Any]] = []
    traces: list[dict[str, Any]] = []
    for tid, cols in _split_trials(run.samples):
        m = trial_metrics(cols["t"], cols["phi"], cols["phi_ref"], math.radians(tol_deg), within_s)
        n = int(cols["t"].size)
        complete = min_samples is None or n >= min_samples
        row = {
            "trial": tid,
            **{k: m[k] for k in ROW_COLUMNS if k in m},
            "success": m["success"] if complete else None,
            "complete": bool(complete),
            "n_samples": n,
        }
        rows.append({k: row[k] for k in ROW_COLUMNS})
        traces.append({"trial": tid, "cols": cols, "complete": complete, "success": m["success"] and complete})

    done = [r for r in rows if r["complete"]]
    n_done = len(done)
    n_excl = len(rows) - n_done
    k = sum(1 for r in done if r["success"])
    lo, hi = stats.wilson_interval(k, n_done)
    settle_ok = [r["t_settle_s"] for r in done if r["success"]]
    abs_final = [r["final_error_deg"] for r in done]
    overshoot = [r["overshoot_deg"] for r in done]

    notes: list[str] = []
    status = manifest.get("status")
    if n_excl:
        notes.append(
            f"{n_excl} incomplete trial(s) (fewer samples than the {timeout_s} s timeout) excluded from the statistics"
        )
    if planned is not None and len(rows) < int(planned):
        notes.append(f"{len(rows)} of {planned} planned trials recorded")
    if status not in (None, "complete"):
        notes.append(f"run status is {status!r}: statistics are over the trials recorded before it stopped")

    results: dict[str, Any] = {
        "experiment": KIND,
        "protocol": proto.get("name"),
        "run_status": status,
        "trials": n_done,
        "trials_excluded": n_excl,
        "trials_recorded": len(rows),
        "trials_planned": planned,
        "tolerance_deg": tol_deg,
        "within_s": within_s,
        "successes": k,
        "success_rate": (k / n_done) if n_done else math.nan,
        "success_ci95": [lo, hi],
        "time_to_tolerance_s": stats.summary(settle_ok, ("median", "p90", "max")),
        "final_error_deg": stats.summary(abs_final, ("mean", "p95", "max")),
        "overshoot_deg": stats.summary(overshoot, ("median", "max")),
    }
    results["acceptance"] = _criteria(proto.get("acceptance"), results, notes)
    results["thesis_reference"] = THESIS_REFERENCE
    results["notes"] = notes
    results = stats.json_safe(results)
    rows = [stats.json_safe(r) for r in rows]

    written: list[str] = []
    if figures:
        written = _plot(Path(run.path), traces, rows, results)
    return {"results": results, "rows": rows, "figures": written}


def analyse_and_write(run) -> dict[str, Any]:
    """:func:`analyse`, then write ``results.json`` and ``trials.csv`` into the run folder.

    Parameters
    ----------
    run : RunData-like
        As for :func:`analyse`; figures are written too.

    Returns
    -------
    dict
        What :func:`analyse` returns.
    """
    from analysis.runs import write_results, write_trials_csv  # lazy: colleague's module

    out = analyse(run)
    write_results(run.path, out["results"])
    write_trials_csv(run.path, out["rows"])
    return out


# --------------------------------------------------------------------------- figures


def _plot(run_path: Path, traces: list[dict], rows: list[dict], results: dict) -> list[str]:
    from matplotlib.collections import LineCollection

    from analysis import figures as F

    tol = results["tolerance_deg"]
    within = results["within_s"]
    written = []

    # trajectories: error vs time, all trials; control signals of a few
    fig, (ax, axu) = F.new_figure(
        2,
        1,
        sharex=True,
        figsize=(8.0, 6.0),
        margins=MARGINS["trajectories"],
        gridspec_kw={"height_ratios": [2.2, 1.0]},
    )
    with F.styled():
        groups = {"success": [], "fail": [], "incomplete": []}
        for tr in traces:
            c = tr["cols"]
            tt = F.decimate(c["t"], PLOT_DECIMATION)
            ee = np.degrees(float(c["phi_ref"][0]) - F.decimate(c["phi"], PLOT_DECIMATION))
            key = "incomplete" if not tr["complete"] else ("success" if tr["success"] else "fail")
            groups[key].append(np.column_stack([tt, ee]))
        colours = {"success": F.COLORS["data"], "fail": F.COLORS["limit"], "incomplete": F.COLORS["muted"]}
        for key, segs in groups.items():
            if segs:
                ax.add_collection(
                    LineCollection(segs, colors=colours[key], linewidths=0.7, alpha=0.6, label=f"{key} ({len(segs)})")
                )
        ax.autoscale_view()
        ax.set_yscale("symlog", linthresh=tol)
        ax.axhspan(-tol, tol, color=F.COLORS["tolerance"], alpha=0.15, lw=0, label=f"\u00b1{tol:g}\u00b0 tolerance")
        ax.axvline(within, color=F.COLORS["reference"], ls="--", lw=0.8, label=f"within {within:g} s")
        ax.set_ylabel("error \u03c6_ref \u2212 \u03c6 [deg] (symlog)")
        ax.set_title(f"Positioning trajectories ({len(traces)} trials)")
        ax.legend(loc="upper right")
        shown = traces[:N_CONTROL_TRACES]
        axd = axu.twinx()
        for tr in shown:
            c = tr["cols"]
            tt = F.decimate(c["t"], PLOT_DECIMATION)
            if "u_prop" in c:
                (line,) = axu.plot(
                    tt, F.decimate(c["u_prop"], PLOT_DECIMATION), lw=0.8, label=f"u_prop, trial {tr['trial']}"
                )
                if "dir" in c:
                    axd.step(
                        tt, F.decimate(c["dir"], PLOT_DECIMATION), where="post", lw=0.6, ls=":", color=line.get_color()
                    )
        axu.axhline(5.0, color=F.COLORS["muted"], lw=0.6)
        axu.set_ylabel("u_prop [V] (5 V closed)")
        axd.set_ylabel("dir (dotted)")
        axd.set_ylim(-1.3, 1.3)
        axd.set_yticks([-1, 0, 1])
        axd.grid(False)
        axu.set_xlabel("time since trial start [s]")
        if shown:
            axu.legend(loc="upper right")
    written.append(_save(F, fig, run_path, FIGURES[0]))

    done = [r for r in rows if r["complete"]]

    # histogram of |final error|
    fig, ax = F.new_figure(figsize=(6.0, 4.0), margins=MARGINS["small"])
    with F.styled():
        errs = np.array([r["final_error_deg"] for r in done], dtype=float)
        if errs.size:
            hi = max(float(errs.max()), 2 * tol)
            ax.hist(
                errs,
                bins=np.linspace(0.0, hi, min(40, max(10, errs.size // 2)) + 1),
                color=F.COLORS["data"],
                edgecolor="white",
            )
        else:
            ax.text(0.5, 0.5, "no complete trial", ha="center", va="center", transform=ax.transAxes)
        ax.axvline(tol, color=F.COLORS["tolerance"], lw=1.2, label=f"tolerance {tol:g}\u00b0")
        ax.set_xlabel("|final error| [deg]")
        ax.set_ylabel("trials")
        ax.set_title(f"Final error ({len(done)} complete trials)")
        ax.legend()
    written.append(_save(F, fig, run_path, FIGURES[1]))

    # empirical CDF of settling time
    fig, ax = F.new_figure(figsize=(6.0, 4.0), margins=MARGINS["small"])
    with F.styled():
        ts = np.array([np.nan if r["t_settle_s"] is None else r["t_settle_s"] for r in done], dtype=float)
        x, cdf = stats.empirical_cdf(ts, n_total=len(done))
        if x.size:
            ax.step(
                np.concatenate([[0.0], x]),
                np.concatenate([[0.0], cdf]),
                where="post",
                color=F.COLORS["data"],
                label="settled (any time)",
            )
        ax.axvline(within, color=F.COLORS["reference"], ls="--", lw=0.8, label=f"within {within:g} s")
        k, n = results["successes"], results["trials"]
        lo, hi = results["success_ci95"]
        if n:
            ax.axhline(
                k / n,
                color=F.COLORS["limit"],
                lw=0.8,
                label=f"success {k}/{n} = {100 * k / n:.0f} % (95 % CI {100 * lo:.0f}\u2013{100 * hi:.0f} %)",
            )
            ax.axhspan(lo, hi, color=F.COLORS["limit"], alpha=0.1, lw=0)
        ax.set_ylim(0.0, 1.05)
        ax.set_xlim(left=0.0)
        ax.set_xlabel(f"time to tolerance (\u00b1{tol:g}\u00b0, for good) [s]")
        ax.set_ylabel("fraction of complete trials")
        ax.set_title("Time to tolerance, empirical CDF")
        ax.legend(loc="lower right")
    written.append(_save(F, fig, run_path, FIGURES[2]))
    return written


def _save(F, fig, run_path: Path, rel: str) -> str:
    F.save(fig, run_path / rel)
    return rel


# --------------------------------------------------------------------------- report section


def _pct(x) -> str:
    return "\u2013" if x is None else f"{100 * x:.1f} %"


def _num(x, unit: str = "", digits: int = 3) -> str:
    if x is None:
        return "\u2013"
    return f"{x:.{digits}g}{(' ' + unit) if unit else ''}"


def render_section(ctx) -> str:
    """Report section for this experiment, any format (``ctx``: :class:`analysis.report.SectionContext`).

    Parameters
    ----------
    ctx : analysis.report.SectionContext
        The run (its ``results.json`` as written by :func:`analyse`, or None)
        and the format-aware building blocks.

    Returns
    -------
    str
        The section in ``ctx``'s format; only the heading when the run has
        no results.
    """
    r = ctx.results
    out = [ctx.heading("Positioning", 3)]
    if r is None:
        return "".join(out)
    lo, hi = r.get("success_ci95") or [None, None]
    ttt = r.get("time_to_tolerance_s") or {}
    fe = r.get("final_error_deg") or {}
    ov = r.get("overshoot_deg") or {}
    rows = [
        ["tolerance", f"\u00b1{_num(r.get('tolerance_deg'), 'deg')} within {_num(r.get('within_s'), 's')}"],
        ["trials analysed", f"{r.get('trials')} (excluded as incomplete: {r.get('trials_excluded', 0)})"],
        [
            "success rate",
            f"{r.get('successes')}/{r.get('trials')} = {_pct(r.get('success_rate'))} "
            f"(95 % Wilson CI {_pct(lo)} \u2013 {_pct(hi)})",
        ],
        [
            "time to tolerance (successful trials)",
            f"median {_num(ttt.get('median'), 's')}, p90 {_num(ttt.get('p90'), 's')}",
        ],
        [
            "|final error|",
            f"mean {_num(fe.get('mean'), 'deg')}, p95 {_num(fe.get('p95'), 'deg')}, max {_num(fe.get('max'), 'deg')}",
        ],
        ["overshoot", f"median {_num(ov.get('median'), 'deg')}, max {_num(ov.get('max'), 'deg')}"],
    ]
    out.append(ctx.table(rows, header=["key figure", "value"]))
    out.append(ctx.paragraph(r.get("thesis_reference") or THESIS_REFERENCE))
    out.append(ctx.notes_and_figures(r.get("notes"), FIGURES))
    return "".join(out)
