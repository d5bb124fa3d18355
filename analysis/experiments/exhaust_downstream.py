"""Exhaust against downstream port pressure under chirp excitation (thesis §4.2.3).

Over the chirp (after the lead-in): difference d = p_exhaust − p_b, its maximum
and RMS, both relative to the exhaust pressure's own swing (its standard
deviation), and the magnitude-squared coherence of the two pressures (Welch,
1 s segments) averaged over the chirp band. The verdict answers the thesis'
question "does the extra tube make them equal?".
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from analysis import stats
from analysis.experiments import _thesis as H

KIND = "exhaust_downstream"
FIGURES = ("figures/exhaust_downstream.png",)
THESIS_REFERENCE = ("Thesis §4.2.3: if the exhaust and downstream pressures are equal, no work is done by "
                    "compression between the exhaust and downstream ports; the extra tube of Fig. 3.10 is meant to "
                    "make them so.")


def compare(p_exh, p_down, fs: float, band: tuple[float, float]) -> dict[str, float]:
    from scipy import signal

    d = np.asarray(p_exh, float) - np.asarray(p_down, float)
    swing = float(np.std(p_exh))
    nper = int(min(len(d), fs))
    f, coh = signal.coherence(p_exh, p_down, fs=fs, nperseg=nper)
    sel = (f >= band[0]) & (f <= band[1])
    return {"max_difference_bar": float(np.max(np.abs(d))) / 1e5, "rms_difference_bar": float(np.sqrt(np.mean(d * d))) / 1e5,
            "mean_difference_bar": float(np.mean(d)) / 1e5, "exhaust_swing_bar": swing / 1e5,
            "rms_difference_relative": float(np.sqrt(np.mean(d * d))) / swing if swing > 0 else math.nan,
            "coherence_mean": float(np.mean(coh[sel])) if sel.any() else math.nan,
            "coherence_min": float(np.min(coh[sel])) if sel.any() else math.nan}


def analyse(run, *, figures: bool = True) -> dict[str, Any]:
    proto = (run.manifest or {}).get("protocol") or {}
    ch = {"f0_Hz": 0.2, "f1_Hz": 10.0, "duration_s": 8.0, "lead_in_s": 0.5, **(proto.get("chirp") or {})}
    acc = {"max_rms_difference_bar": 0.05, "min_coherence": 0.9, **(proto.get("acceptance") or {})}
    tr = H.trials(run.samples)
    if 0 not in tr:
        raise ValueError("exhaust_downstream run has no samples")
    c = tr[0]
    sel = c["t"] >= ch["lead_in_s"]
    m = compare(c["p_exhaust"][sel], c["p_b"][sel], 1000.0, (ch["f0_Hz"], ch["f1_Hz"]))
    crit = [H.criterion("rms_difference_bar", m["rms_difference_bar"], "<=", acc["max_rms_difference_bar"], "bar"),
            H.criterion("coherence_mean", m["coherence_mean"], ">=", acc["min_coherence"])]
    results = {"experiment": KIND, "protocol": proto.get("name"), **m,
               "speed_max_rpm": float(np.max(np.abs(np.gradient(c["phi"], c["t"])))) * 60 / (2 * math.pi),
               "acceptance": H.acceptance(crit), "thesis_reference": THESIS_REFERENCE, "notes": []}
    results["pressures_equal"] = results["acceptance"]["passed"]
    results = stats.json_safe(results)
    written = _plot(run.path, c, sel, results) if figures else []
    return {"results": results, "rows": [], "figures": written}


def _plot(run_path, c, sel, r) -> list[str]:
    from scipy import signal

    from analysis import figures as F

    fig, (a1, a2, a3) = F.new_figure(3, 1, figsize=(8.0, 7.0))
    with F.styled():
        t = c["t"][sel]
        a1.plot(F.decimate(t, 5), (F.decimate(c["p_exhaust"][sel], 5) - 101325) / 1e5, label="exhaust port")
        a1.plot(F.decimate(t, 5), (F.decimate(c["p_b"][sel], 5) - 101325) / 1e5, label="downstream inlet B", alpha=0.8)
        a1.set_ylabel("p [bar gauge]")
        a1.set_title("Exhaust and downstream pressures under the chirp")
        a1.legend()
        a2.plot(F.decimate(t, 5), (F.decimate(c["p_exhaust"][sel] - c["p_b"][sel], 5)) / 1e5, color=F.COLORS["limit"])
        a2.set_ylabel("p_exhaust − p_b [bar]")
        a2.set_xlabel("time [s]")
        f, coh = signal.coherence(c["p_exhaust"][sel], c["p_b"][sel], fs=1000.0, nperseg=int(min(sel.sum(), 1000)))
        a3.semilogx(f[1:], coh[1:], color=F.COLORS["data"])
        a3.set_ylim(0, 1.05)
        a3.set_xlabel("frequency [Hz]")
        a3.set_ylabel("coherence")
    return [H.save(F, fig, run_path, FIGURES[0])]



def render_section(ctx) -> str:
    """Report section for this experiment, any format (``ctx``: :class:`analysis.report.SectionContext`)."""
    r = ctx.results or {}
    g = lambda k, d=3: "–" if r.get(k) is None else f"{r[k]:.{d}f}"  # noqa: E731
    rows = [["max / RMS difference", f"{g('max_difference_bar')} / {g('rms_difference_bar')} bar "
                                     f"(exhaust swing {g('exhaust_swing_bar')} bar)"],
            ["coherence (mean / min over the band)", f"{g('coherence_mean')} / {g('coherence_min')}"],
            ["equal pressures (extra tube works)", "yes" if r.get("pressures_equal") else "no"]]
    return H.section(ctx, "Exhaust and downstream pressures (§4.2.3)", rows, KIND, FIGURES)
