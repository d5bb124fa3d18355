"""Torque–speed analysis (thesis §4.2.2 / §4.3.2, Fig. 4.8) and free-running air consumption.

Per loaded run: steady speed (least-squares slope of the encoder angle over the
last ``average_ms``) and the mean load-cell torque over the same window. Per
supply pressure a straight line torque = T_stall + slope · speed is fitted
(``stall_torque_Nm`` its intercept, ``no_load_speed_rpm`` where it crosses zero,
``r2``). Free runs: speed as above and air consumption from the supply
totaliser ``m_supply_cum`` over the same window, in NL/min at the ISO 6358
reference density ρ₀ = 1.185 kg/m³.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from benchctl.signals import P_ATM_PA
from analysis import stats
from analysis.experiments import _thesis as H

KIND = "torque_speed"
FIGURES = ("figures/torque_speed.png", "figures/free_running.png")
THESIS_REFERENCE = (
    "Thesis §4.3.2 (Fig. 4.8): torque against speed at 3 and 4 bar is roughly linear, with "
    "scattered data. NSK EX-203c datasheet: 22 000 rpm and 42 NL/min at 0.25 MPa, "
    "27 000 rpm and 72 NL/min at 0.4 MPa."
)
RPM = 60.0 / (2.0 * math.pi)
RHO0 = 1.185  # ISO 6358 reference density [kg/m^3] (benchctl.sim.gas.RHO0)


def linear_fit(speed_rpm, torque_Nm) -> dict[str, float]:
    """torque = stall + slope · speed; returns stall torque, slope [N m/rpm], no-load speed, r².

    Parameters
    ----------
    speed_rpm : array_like
        Steady speeds in rpm.
    torque_Nm : array_like
        Torques in N m at those speeds.

    Returns
    -------
    dict
        ``stall_torque_Nm`` (intercept, N m), ``slope`` (N m/rpm),
        ``no_load_speed_rpm`` (zero crossing, rpm) and ``r2``; all NaN for
        fewer than two points or no spread in speed (``no_load_speed_rpm``
        also for a zero slope, ``r2`` for constant torque).
    """
    x, y = np.asarray(speed_rpm, float), np.asarray(torque_Nm, float)
    if x.size < 2 or np.ptp(x) == 0:
        return {"stall_torque_Nm": math.nan, "slope": math.nan, "no_load_speed_rpm": math.nan, "r2": math.nan}
    slope, icpt = np.polyfit(x, y, 1)
    res = y - (icpt + slope * x)
    ss = float(np.sum((y - y.mean()) ** 2))
    return {
        "stall_torque_Nm": float(icpt),
        "slope": float(slope),
        "no_load_speed_rpm": float(-icpt / slope) if slope != 0 else math.nan,
        "r2": 1.0 - float(np.sum(res**2)) / ss if ss > 0 else math.nan,
    }


def analyse(run, *, figures: bool = True) -> dict[str, Any]:
    """Torque–speed lines per supply pressure and free-running speed and air consumption of a run.

    Trials are numbered in protocol order: the loaded runs (supplies, brake
    settings and repeats, nested in that order), then one free run per
    ``free_running.supplies_MPa``. The averaging windows are the last
    ``average_ms`` of a trial (turned into samples at the trial's own sample rate).

    Parameters
    ----------
    run : analysis.runs.RunData
        Needs ``.samples`` (``t`` in s, ``phi`` in rad, ``torque`` in N m,
        ``p_supply`` in Pa absolute, optional ``m_supply_cum`` in kg),
        ``.manifest`` (the resolved protocol under ``"protocol"``;
        ``torque_speed``, ``free_running`` and ``acceptance`` override the
        defaults) and ``.path``.
    figures : bool, optional
        Write the two PNGs of :data:`FIGURES` into ``run.path`` (default True).

    Returns
    -------
    dict
        ``results`` (JSON-safe: ``points``, ``fits`` per supply in bar (see
        :func:`linear_fit`), ``free_running`` with ``speed_rpm``,
        ``air_NL_min`` and ``p_supply_bar`` (gauge), ``acceptance``),
        ``rows`` (one per loaded or free trial) and ``figures`` (paths
        relative to ``run.path``).
    """
    proto = (run.manifest or {}).get("protocol") or {}
    ts = {
        "supplies_bar": [3.0, 4.0],
        "brake_kinetic_mNm": [0.5, 6, 12, 18, 24],
        "repeats": 5,
        "average_ms": 800,
        **(proto.get("torque_speed") or {}),
    }
    fr = {"supplies_MPa": [0.25, 0.4], "average_ms": 1000, **(proto.get("free_running") or {})}
    acc = proto.get("acceptance") or {}
    tr = H.trials(run.samples)
    notes: list[str] = []
    rows = []
    i = 0
    for p in ts["supplies_bar"]:
        for j, k in enumerate(ts["brake_kinetic_mNm"]):
            for r in range(int(ts["repeats"])):
                c = tr.get(i)
                if c is not None:
                    w = slice(max(0, c["t"].size - H.samples_in(ts["average_ms"], H.sample_rate_hz(c["t"]))), None)
                    rows.append(
                        {
                            "trial": i,
                            "kind": "loaded",
                            "supply_bar": p,
                            "setting": j,
                            "repeat": r,
                            "brake_nominal_mNm": k,
                            "speed_rpm": H.speed_rad_s(c["t"][w], c["phi"][w]) * RPM,
                            "torque_Nm": float(np.mean(c["torque"][w])),
                        }
                    )
                i += 1
    n_loaded = i
    fits = []
    for p in ts["supplies_bar"]:
        pts = [r for r in rows if r["supply_bar"] == p]
        fit = linear_fit([r["speed_rpm"] for r in pts], [r["torque_Nm"] for r in pts])
        fits.append({"supply_bar": p, **fit, "n_points": len(pts)})
    free = []
    for j, pm in enumerate(fr["supplies_MPa"]):
        c = tr.get(n_loaded + j)
        if c is None:
            notes.append(f"free run at {pm:g} MPa not recorded")
            continue
        w = slice(max(0, c["t"].size - H.samples_in(fr["average_ms"], H.sample_rate_hz(c["t"]))), None)
        tt = c["t"][w]
        air = math.nan
        if "m_supply_cum" in c:
            mdot = float(np.polyfit(tt - tt[0], c["m_supply_cum"][w], 1)[0])
            air = mdot / RHO0 * 1000.0 * 60.0
        else:
            notes.append("no m_supply_cum signal (supply flow totaliser): air consumption unknown")
        row = {
            "trial": n_loaded + j,
            "kind": "free",
            "supply_MPa": pm,
            "speed_rpm": H.speed_rad_s(tt, c["phi"][w]) * RPM,
            "air_NL_min": air,
            "p_supply_bar": float((np.mean(c["p_supply"][w]) - P_ATM_PA) / 1e5),
        }
        free.append({k: row[k] for k in ("supply_MPa", "speed_rpm", "air_NL_min", "p_supply_bar")})
        rows.append(row)
    crit = []
    if acc.get("negative_slope", True):
        for f in fits:
            crit.append(H.criterion(f"slope_{f['supply_bar']:g}bar", f["slope"], "<", 0.0, "N m/rpm"))
    targets = acc.get("free_running")
    if targets is None:
        targets = [
            {"supply_MPa": 0.25, "speed_rpm": 22000, "speed_tolerance": 0.15, "air_NL_min": 42, "air_tolerance": 0.2},
            {"supply_MPa": 0.4, "speed_rpm": 27000, "speed_tolerance": 0.15, "air_NL_min": 72, "air_tolerance": 0.2},
        ]
    for tg in targets:
        got = next((f for f in free if abs(f["supply_MPa"] - tg["supply_MPa"]) < 1e-9), None)
        sp = got["speed_rpm"] if got else math.nan
        ai = got["air_NL_min"] if got else math.nan
        st, at = tg.get("speed_tolerance", 0.15), tg.get("air_tolerance", 0.2)
        crit.append(
            H.criterion(
                f"free_speed_{tg['supply_MPa']:g}MPa_rpm",
                sp,
                "within",
                [tg["speed_rpm"] * (1 - st), tg["speed_rpm"] * (1 + st)],
                "rpm",
            )
        )
        crit.append(
            H.criterion(
                f"free_air_{tg['supply_MPa']:g}MPa_NL_min",
                ai,
                "within",
                [tg["air_NL_min"] * (1 - at), tg["air_NL_min"] * (1 + at)],
                "NL/min",
            )
        )
    results = {
        "experiment": KIND,
        "protocol": proto.get("name"),
        "points": len([r for r in rows if r["kind"] == "loaded"]),
        "fits": fits,
        "free_running": free,
        "acceptance": H.acceptance(crit),
        "thesis_reference": THESIS_REFERENCE,
        "notes": notes,
    }
    results = stats.json_safe(results)
    rows = [stats.json_safe(r) for r in rows]
    written = _plot(run.path, rows, results) if figures and rows else []
    return {"results": results, "rows": rows, "figures": written}


def _plot(run_path, rows, r) -> list[str]:
    from analysis import figures as F

    out = []
    fig, ax = F.new_figure(figsize=(7.0, 4.5))
    with F.styled():
        for f, col in zip(r["fits"], ("#0072B2", "#D55E00", "#009E73", "#CC79A7")):
            pts = [x for x in rows if x["kind"] == "loaded" and x["supply_bar"] == f["supply_bar"]]
            if not pts:
                continue
            sp = np.array([x["speed_rpm"] for x in pts])
            tq = np.array([x["torque_Nm"] for x in pts])
            ax.plot(sp, tq * 1e3, "o", ms=3.5, color=col, label=f"{f['supply_bar']:g} bar")
            if f["slope"] is not None:
                xx = np.linspace(0, max(sp.max(), f["no_load_speed_rpm"] or sp.max()), 50)
                ax.plot(
                    xx,
                    (f["stall_torque_Nm"] + f["slope"] * xx) * 1e3,
                    "-",
                    color=col,
                    lw=0.9,
                    label=f"fit: {f['stall_torque_Nm'] * 1e3:.1f} mN·m stall, {f['no_load_speed_rpm']:.0f} rpm, "
                    f"r²={f['r2']:.2f}",
                )
        ax.set_xlabel("steady speed [rpm]")
        ax.set_ylabel("Prony-brake torque [mN·m]")
        ax.set_title("Torque against speed (markers: runs, lines: linear fit per pressure)")
        ax.set_ylim(bottom=0)
        ax.set_xlim(left=0)
        ax.legend()
    out.append(H.save(F, fig, run_path, FIGURES[0]))
    fig, (a1, a2) = F.new_figure(1, 2, figsize=(8.0, 3.8))
    with F.styled():
        fr = r["free_running"]
        x = [f["supply_MPa"] for f in fr]
        a1.plot(x, [f["speed_rpm"] for f in fr], "o-", color=F.COLORS["data"], label="simulated")
        a2.plot(x, [f["air_NL_min"] for f in fr], "o-", color=F.COLORS["data"], label="simulated")
        for tgt, ax, key, tol in (
            (((0.25, 22000), (0.4, 27000)), a1, "speed", 0.15),
            (((0.25, 42), (0.4, 72)), a2, "air", 0.2),
        ):
            ax.errorbar(
                [p for p, _ in tgt],
                [v for _, v in tgt],
                yerr=[v * tol for _, v in tgt],
                fmt="s",
                color=F.COLORS["reference"],
                capsize=3,
                label=f"datasheet ±{tol * 100:.0f} %",
            )
            ax.set_xlabel("drive pressure [MPa gauge]")
            ax.legend()
        a1.set_ylabel("free-running speed [rpm]")
        a2.set_ylabel("air consumption [NL/min]")
    out.append(H.save(F, fig, run_path, FIGURES[1]))
    return out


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
        The section in ``ctx``'s format (see :func:`analysis.experiments._thesis.section`).
    """
    r = ctx.results or {}
    rows = []
    for f in r.get("fits") or []:
        g = lambda k, s=1.0, d=1: "–" if f.get(k) is None else f"{f[k] * s:.{d}f}"  # noqa: E731
        rows.append(
            [
                f"fit at {f['supply_bar']:g} bar",
                f"stall {g('stall_torque_Nm', 1e3)} mN·m, no-load {g('no_load_speed_rpm', 1, 0)} rpm, "
                f"slope {g('slope', 1e6, 3)} µN·m/rpm, r² {g('r2', 1, 2)}",
            ]
        )
    for f in r.get("free_running") or []:
        rows.append(
            [
                f"free running at {f['supply_MPa']:g} MPa",
                f"{f['speed_rpm']:.0f} rpm, {f['air_NL_min']:.1f} NL/min"
                if f.get("air_NL_min") is not None
                else f"{f['speed_rpm']:.0f} rpm",
            ]
        )
    return H.section(ctx, "Motor speed and torque (§4.2.2)", rows, KIND, FIGURES)
