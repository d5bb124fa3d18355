"""Tube pressure dynamics (thesis §4.2.3 / §4.3.3, Fig. 4.9) against the theory of §3.2.3.

For each tube: the near end (``p_a_valve``) and far end (``p_a``) pressures
around the release at the inlet. A response *starts* when it has completed
``threshold`` of its own pressure step (linear interpolation between samples);
``delay_ms`` is far-end start minus near-end start, compared with the acoustic
delay L/c; ``t90_ms`` is the time from the release command until the far end
has completed 90 % of its drop; ``attenuation`` is the far end's steepest
pressure fall relative to the near end's, shown beside ψ of eq. (3.19) (laminar
resistance at the initial pressure; note a closed far end reflects and so
doubles an incident pressure step). The fill (supply on) is measured the same way
(``fill_delay_ms``).

How early a simulated far end may answer: the segmented line of
:mod:`benchctl.sim.tubes` spreads a wave front over a few segments, so its 5 %
level runs ahead of L/c by a share of the delay that shrinks with the number of
segments (hence ``TubeDiscretisation.min_segments``). What remains in the limit
of fine segments (≈ 0.2 ms; 1 m: −7 %, 2 m: −3 %, 5 m: −0.2 % with 128 segments)
belongs to this definition of the delay, not to the model: the closed far end
doubles the incident step, so its 5 % of its own step is the incident wave's
2.5 %, reached earlier on the near end's ramp than the near end's own 5 %. A rig
measured the same way shows the same offset.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from benchctl.signals import P_ATM_PA
from benchctl.sim.gas import R_AIR, SPEED_OF_SOUND, T0
from benchctl.sim.tubes import laminar_resistance
from analysis import stats
from analysis.experiments import _thesis as H

KIND = "tube_fill"
FIGURES = ("figures/tube_fill.png",)
THESIS_REFERENCE = (
    "Thesis §3.2.3: the far end follows after the acoustic delay L/c and attenuated by "
    "ψ = exp(−R_t R T L/(2 P c)); §4.3.3 (Fig. 4.9, 5 m): delay and attenuation grow with length."
)


def onset(t, p, p_from: float, p_to: float, frac: float, t_min: float = -math.inf) -> float:
    """First time after ``t_min`` at which ``p`` has gone ``frac`` of the way from ``p_from`` to ``p_to``.

    Parameters
    ----------
    t : ndarray
        Sample times in s, increasing.
    p : ndarray
        Pressure in Pa (absolute) at those times.
    p_from : float
        Level before the step, in Pa.
    p_to : float
        Level after the step, in Pa; rising or falling steps both work.
    frac : float
        Share of the step, e.g. 0.05 for the start and 0.9 for t90.
    t_min : float, optional
        Earliest time considered, in s (default: the whole record).

    Returns
    -------
    float
        Crossing time in s, linearly interpolated between the bracketing
        samples (the first sample's time when the threshold is already met at
        ``t_min``); NaN if it is never reached.
    """
    thr = p_from + frac * (p_to - p_from)
    s = np.sign(p_to - p_from)
    ok = (s * (p - thr) >= 0) & (t >= t_min)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return math.nan
    i = idx[0]
    if i == 0 or t[i - 1] < t_min:
        return float(t[i])
    p0, p1 = p[i - 1], p[i]
    w = (thr - p0) / (p1 - p0) if p1 != p0 else 1.0
    return float(t[i - 1] + w * (t[i] - t[i - 1]))


def tube_metrics(
    t, near, far, *, t_fill: float, t_release: float, frac: float, length_m: float, diameter_m: float
) -> dict[str, float]:
    """Delay, t90, attenuation and fill delay of one tube against the theory of §3.2.3.

    Levels are the means over the 20 ms before the fill, the 20 ms before
    the release and the last 20 ms of the record.

    Parameters
    ----------
    t : ndarray
        Sample times in s.
    near : ndarray
        Near-end (valve side) pressure in Pa, absolute.
    far : ndarray
        Far-end (motor side) pressure in Pa, absolute.
    t_fill : float
        Time the supply is opened, in s.
    t_release : float
        Time of the release at the inlet, in s.
    frac : float
        Share of its own step at which a response starts (e.g. 0.05).
    length_m : float
        Tube length in m.
    diameter_m : float
        Tube inner diameter in m (for the laminar resistance of ψ).

    Returns
    -------
    dict
        ``length_m``; ``delay_ms``, ``delay_theory_ms`` (L/c), ``t90_ms``,
        ``near_t90_ms``, ``fill_delay_ms`` in ms; ``delay_rel_error``
        (measured over L/c minus 1); ``attenuation`` (far end's steepest fall
        over the near end's, NaN if the near end does not fall) and
        ``attenuation_theory_psi`` (ψ at the near end's initial absolute
        pressure); ``p_initial_bar``, that pressure in bar gauge.
    """
    pre = (t >= t_release - 0.02) & (t < t_release)
    p0n, p0f = float(np.mean(near[pre])), float(np.mean(far[pre]))
    tail = t >= t[-1] - 0.02
    p1n, p1f = float(np.mean(near[tail])), float(np.mean(far[tail]))
    tn = onset(t, near, p0n, p1n, frac, t_release)
    tf = onset(t, far, p0f, p1f, frac, t_release)
    t90 = onset(t, far, p0f, p1f, 0.9, t_release)
    rel = t >= t_release
    dn = np.diff(near[rel]) / np.diff(t[rel])
    df = np.diff(far[rel]) / np.diff(t[rel])
    att = float(np.min(df) / np.min(dn)) if np.min(dn) < 0 else math.nan
    # fill
    pre_fill = (t >= t_fill - 0.02) & (t < t_fill)
    q0n, q0f = float(np.mean(near[pre_fill])), float(np.mean(far[pre_fill]))
    fn = onset(t, near, q0n, p0n, frac, t_fill)
    ff = onset(t, far, q0f, p0f, frac, t_fill)
    theory = length_m / SPEED_OF_SOUND
    Rt = laminar_resistance(diameter_m)
    psi = math.exp(-Rt * R_AIR * T0 * length_m / (2.0 * p0n * SPEED_OF_SOUND)) if p0n > 0 else math.nan
    delay = (tf - tn) * 1e3
    return {
        "length_m": length_m,
        "delay_ms": delay,
        "delay_theory_ms": theory * 1e3,
        "delay_rel_error": delay / (theory * 1e3) - 1.0,
        "t90_ms": (t90 - t_release) * 1e3,
        "near_t90_ms": (onset(t, near, p0n, p1n, 0.9, t_release) - t_release) * 1e3,
        "attenuation": att,
        "attenuation_theory_psi": psi,
        "fill_delay_ms": (ff - fn) * 1e3,
        "p_initial_bar": (p0n - P_ATM_PA) / 1e5,
    }


def analyse(run, *, figures: bool = True) -> dict[str, Any]:
    """Tube delays and attenuation of a run, checked against L/c.

    Parameters
    ----------
    run : analysis.runs.RunData
        Needs ``.samples`` (trial ``i`` for tube ``tube_fill.lengths_m[i]``,
        with ``t`` in s and ``p_a_valve``, ``p_a`` in Pa absolute),
        ``.manifest`` (the resolved protocol under ``"protocol"``;
        ``tube_fill``, ``acceptance`` and ``bench.tubes.inner_diameter_mm``
        override the defaults) and ``.path``.
    figures : bool, optional
        Write ``figures/tube_fill.png`` into ``run.path`` (default True).

    Returns
    -------
    dict
        ``results`` (JSON-safe: ``tubes``, the :func:`tube_metrics` of every
        recorded tube, ``speed_of_sound_m_s``, ``acceptance``, notes),
        ``rows`` (the tube metrics) and ``figures`` (paths relative to
        ``run.path``).
    """
    proto = (run.manifest or {}).get("protocol") or {}
    cfg = {
        "lengths_m": [1.0, 2.0, 5.0],
        "brake_ms": 50,
        "pressurise_ms": 400,
        "release_ms": 300,
        "threshold": 0.05,
        **(proto.get("tube_fill") or {}),
    }
    acc = {
        "delay_tolerance": 0.15,
        "check_lengths_m": [1.0, 2.0, 5.0],
        "delay_increases_with_length": True,
        **(proto.get("acceptance") or {}),
    }
    D = float(((proto.get("bench") or {}).get("tubes") or {}).get("inner_diameter_mm", 2.5)) / 1e3
    tr = H.trials(run.samples)
    t_fill = cfg["brake_ms"] * 1e-3
    t_rel = (cfg["brake_ms"] + cfg["pressurise_ms"]) * 1e-3
    tubes, traces, notes = [], [], []
    for i, L in enumerate(cfg["lengths_m"]):
        c = tr.get(i)
        if c is None or "p_a_valve" not in c:
            notes.append(f"tube {L:g} m: no record with near-end pressure p_a_valve")
            continue
        m = tube_metrics(
            c["t"],
            c["p_a_valve"],
            c["p_a"],
            t_fill=t_fill,
            t_release=t_rel,
            frac=float(cfg["threshold"]),
            length_m=float(L),
            diameter_m=D,
        )
        tubes.append(m)
        traces.append((L, c))
    crit = []
    for L in acc["check_lengths_m"]:
        m = next((x for x in tubes if abs(x["length_m"] - L) < 1e-9), None)
        th = L / SPEED_OF_SOUND * 1e3
        crit.append(
            H.criterion(
                f"delay_{L:g}m_ms",
                m["delay_ms"] if m else math.nan,
                "within",
                [th * (1 - acc["delay_tolerance"]), th * (1 + acc["delay_tolerance"])],
                "ms",
            )
        )
    if acc["delay_increases_with_length"] and len(tubes) > 1:
        srt = sorted(tubes, key=lambda x: x["length_m"])
        inc = all(b["delay_ms"] > a["delay_ms"] for a, b in zip(srt, srt[1:]))
        crit.append(H.criterion("delay_increases_with_length", bool(inc), "is", True))
    results = {
        "experiment": KIND,
        "protocol": proto.get("name"),
        "tubes": tubes,
        "speed_of_sound_m_s": SPEED_OF_SOUND,
        "acceptance": H.acceptance(crit),
        "thesis_reference": THESIS_REFERENCE,
        "notes": notes,
    }
    results = stats.json_safe(results)
    written = _plot(run.path, traces, t_rel, results) if figures and traces else []
    return {"results": results, "rows": [stats.json_safe(x) for x in tubes], "figures": written}


def _plot(run_path, traces, t_rel, r) -> list[str]:
    from analysis import figures as F

    fig, axes = F.new_figure(len(traces), 1, figsize=(7.5, 2.4 * len(traces)), squeeze=False, sharex=True)
    with F.styled():
        for ax, (L, c), m in zip(axes[:, 0], traces, r["tubes"]):
            sel = (c["t"] >= t_rel - 0.01) & (c["t"] <= t_rel + 0.12)
            tt = (c["t"][sel] - t_rel) * 1e3
            ax.plot(tt, (c["p_a_valve"][sel] - P_ATM_PA) / 1e5, color=F.COLORS["reference"], label="near end (valve)")
            ax.plot(tt, (c["p_a"][sel] - P_ATM_PA) / 1e5, color=F.COLORS["data"], label="far end (motor)")
            ax.axvline(m["delay_theory_ms"], color=F.COLORS["limit"], ls="--", lw=0.8, label="L/c after release")
            ax.set_ylabel("p [bar gauge]")
            ax.set_title(
                f"L = {L:g} m: delay {m['delay_ms']:.1f} ms (L/c {m['delay_theory_ms']:.1f} ms), "
                f"t90 {m['t90_ms']:.0f} ms, attenuation {m['attenuation']:.2f}"
            )
            ax.legend(loc="upper right")
        axes[-1, 0].set_xlabel("time since release at the inlet [ms]")
    return [H.save(F, fig, run_path, FIGURES[0])]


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
    rows = [
        [
            f"{m['length_m']:g} m tube",
            f"delay {m['delay_ms']:.1f} ms (L/c {m['delay_theory_ms']:.1f} ms), t90 {m['t90_ms']:.0f} ms, "
            f"attenuation {m['attenuation']:.2f} (ψ {m['attenuation_theory_psi']:.2f}), fill delay {m['fill_delay_ms']:.1f} ms",
        ]
        for m in r.get("tubes") or []
    ]
    return H.section(ctx, "Pressure dynamics of the tubes (§4.2.3)", rows, KIND, FIGURES)
