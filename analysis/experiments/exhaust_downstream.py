"""Exhaust against downstream port pressure under chirp excitation (thesis §4.2.3).

Over the chirp (after the lead-in): difference d = p_exhaust − p_b, its maximum
and RMS, both relative to the exhaust pressure's own swing (its standard
deviation), the same within the chirp band (zero-phase low-pass at the chirp's
top frequency: what is left is the flow-driven drop, without the vane
pulsation each port has of its own), and the magnitude-squared coherence of
the two pressures (Welch, 1 s segments) averaged over the chirp band.

The verdict answers the thesis' question "does the extra tube make them
equal?" in the sense §3.4 gives it — the tubes "decrease negative work": the
downstream port must follow the exhaust (coherence) and its mean excess over
the exhaust, ``excess_fraction``, must be a small part of what a sealed
downstream port would see. That reference is eq. (3.8): a chamber sealed at
exhaust pressure p_e and compressed over the land between the exhaust and
inlet B reaches p_e e_c^n (e_c = V at leaving the exhaust / V at reaching
inlet B, from :class:`benchctl.sim.geometry.VaneMotorGeometry`; n = 1.3), an
excess p_e (e_c^n − 1). See
:class:`benchctl.experiments.exhaust_downstream.ExhaustDownstreamAcceptance`
for why the raw RMS difference is not the criterion.

Note on the large transients (``max_difference_bar``): when the chirp
throttles the exhaust while the shaft turns at 20 000 rpm, the wheel's
kinetic energy (½ J ω² ≈ 20 J against ≈ 2 J of air in the exhaust line) drives
the motor as a compressor: exhaust and inlet B rise above the supply for some
tens of milliseconds until the shaft has slowed down. That is physics of a
positive-displacement motor with a flywheel, not a fault of the model.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from benchctl.signals import P_ATM_PA
from analysis import stats
from analysis.experiments import _thesis as H

KIND = "exhaust_downstream"
FIGURES = ("figures/exhaust_downstream.png",)
THESIS_REFERENCE = (
    "Thesis §4.2.3: if the exhaust and downstream pressures are equal, no work is done by "
    "compression between the exhaust and downstream ports; the extra tube of Fig. 3.10 is meant to "
    "make them so."
)


N_POLY = 1.3
"""Polytropic index of the chamber air (thesis §3.2.2, eq. 3.7/3.8)."""


def land_compression_ratio() -> float:
    """e_c: volume of a chamber as it leaves the exhaust window over its volume as it reaches inlet B.

    From the nominal motor geometry (:class:`benchctl.sim.geometry.VaneMotorGeometry`, eq. 3.3).

    Examples
    --------
    >>> 1.0 < land_compression_ratio() < 3.0
    True
    """
    from benchctl.sim.geometry import VaneMotorGeometry, cumulative_volume

    g = VaneMotorGeometry()
    gam = 2 * math.pi / g.n_vanes
    vol = lambda th: float(
        np.diff(
            cumulative_volume(
                np.array([th, th + gam]),
                g.stator_radius_m,  # noqa: E731
                g.eccentricity_m,
                g.length_m,
            )
        )[0]
    )
    _, e_end = np.radians(g.exhaust_deg)
    b_start, _ = np.radians(g.inlet_b_deg)
    return vol(e_end) / vol(b_start - gam)


def compare(p_exh, p_down, fs: float, band: tuple[float, float]) -> dict[str, float]:
    """Difference, coherence and downstream excess of the exhaust and downstream port pressures.

    Parameters
    ----------
    p_exh : array_like
        Exhaust port pressure in Pa, absolute.
    p_down : array_like
        Downstream port (inlet B) pressure in Pa, absolute, same samples.
    fs : float
        Sample rate in Hz (Welch segments of ``fs`` samples, i.e. 1 s, or the whole record if shorter).
    band : tuple of float
        Chirp band ``(f0, f1)`` in Hz: coherence is averaged over it and the
        band-limited difference is low-passed (2nd-order Butterworth,
        zero-phase) at ``min(f1, 0.45 fs)``.

    Returns
    -------
    dict
        ``max_difference_bar``, ``rms_difference_bar``, ``mean_difference_bar``
        (of ``d = p_exh - p_down``), ``exhaust_swing_bar`` (standard deviation
        of ``p_exh``), ``rms_difference_band_bar``, ``downstream_excess_bar``
        (mean of ``-d``) and ``sealed_port_excess_bar`` (eq. 3.8), all in bar
        (differences, so gauge and absolute agree); ``rms_difference_relative``
        (RMS over swing), ``land_compression_ratio`` (e_c),
        ``excess_fraction`` (excess over the sealed-port excess),
        ``coherence_mean`` and ``coherence_min`` over the band (NaN when no
        Welch bin falls in it).
    """
    from scipy import signal

    p_exh = np.asarray(p_exh, float)
    p_down = np.asarray(p_down, float)
    d = p_exh - p_down
    swing = float(np.std(p_exh))
    nper = int(min(len(d), fs))
    f, coh = signal.coherence(p_exh, p_down, fs=fs, nperseg=nper)
    sel = (f >= band[0]) & (f <= band[1])
    b, a = signal.butter(2, min(band[1], 0.45 * fs), fs=fs)
    d_band = signal.filtfilt(b, a, d) if len(d) > 12 else d
    e_c = land_compression_ratio()
    sealed = float(np.mean(p_exh)) * (e_c**N_POLY - 1.0)  # excess of a sealed downstream port, eq. (3.8)
    excess = -float(np.mean(d))
    return {
        "max_difference_bar": float(np.max(np.abs(d))) / 1e5,
        "rms_difference_bar": float(np.sqrt(np.mean(d * d))) / 1e5,
        "mean_difference_bar": float(np.mean(d)) / 1e5,
        "exhaust_swing_bar": swing / 1e5,
        "rms_difference_relative": float(np.sqrt(np.mean(d * d))) / swing if swing > 0 else math.nan,
        "rms_difference_band_bar": float(np.sqrt(np.mean(d_band * d_band))) / 1e5,
        "downstream_excess_bar": excess / 1e5,
        "sealed_port_excess_bar": sealed / 1e5,
        "land_compression_ratio": e_c,
        "excess_fraction": excess / sealed if sealed > 0 else math.nan,
        "coherence_mean": float(np.mean(coh[sel])) if sel.any() else math.nan,
        "coherence_min": float(np.min(coh[sel])) if sel.any() else math.nan,
    }


def analyse(run, *, figures: bool = True) -> dict[str, Any]:
    """Exhaust against downstream pressure over the chirp of a run, and the verdict.

    Parameters
    ----------
    run : analysis.runs.RunData
        Needs ``.samples`` (trial 0 at 1 kHz with ``t`` in s, ``phi`` in rad
        and ``p_exhaust``, ``p_b`` in Pa absolute), ``.manifest`` (the resolved
        protocol under ``"protocol"``; ``chirp`` and ``acceptance`` override
        the defaults) and ``.path``.
    figures : bool, optional
        Write ``figures/exhaust_downstream.png`` into ``run.path`` (default True).

    Returns
    -------
    dict
        ``results`` (JSON-safe: the :func:`compare` figures of the samples
        after ``chirp.lead_in_s``, ``speed_max_rpm``, ``acceptance`` and
        ``pressures_equal``, its verdict), ``rows`` (empty) and ``figures``
        (paths relative to ``run.path``).

    Raises
    ------
    ValueError
        The run has no samples of trial 0.
    """
    proto = (run.manifest or {}).get("protocol") or {}
    ch = {"f0_Hz": 0.2, "f1_Hz": 10.0, "duration_s": 8.0, "lead_in_s": 0.5, **(proto.get("chirp") or {})}
    acc = {
        "max_rms_difference_bar": None,
        "min_coherence": 0.9,
        "max_excess_fraction": 0.5,
        **(proto.get("acceptance") or {}),
    }
    tr = H.trials(run.samples)
    if 0 not in tr:
        raise ValueError("exhaust_downstream run has no samples")
    c = tr[0]
    sel = c["t"] >= ch["lead_in_s"]
    fs = H.sample_rate_hz(c["t"])
    m = compare(c["p_exhaust"][sel], c["p_b"][sel], fs, (ch["f0_Hz"], ch["f1_Hz"]))
    crit = [
        H.criterion("coherence_mean", m["coherence_mean"], ">=", acc["min_coherence"]),
        H.criterion("excess_fraction", m["excess_fraction"], "<=", acc["max_excess_fraction"]),
    ]
    if acc.get("max_rms_difference_bar") is not None:
        crit.append(
            H.criterion("rms_difference_bar", m["rms_difference_bar"], "<=", acc["max_rms_difference_bar"], "bar")
        )
    results = {
        "experiment": KIND,
        "protocol": proto.get("name"),
        **m,
        "speed_max_rpm": float(np.max(np.abs(np.gradient(c["phi"], c["t"])))) * 60 / (2 * math.pi),
        "acceptance": H.acceptance(crit),
        "thesis_reference": THESIS_REFERENCE,
        "notes": [],
    }
    results["pressures_equal"] = results["acceptance"]["passed"]
    results = stats.json_safe(results)
    written = _plot(run.path, c, sel, results, fs) if figures else []
    return {"results": results, "rows": [], "figures": written}


def _plot(run_path, c, sel, r, fs: float) -> list[str]:
    from scipy import signal

    from analysis import figures as F

    fig, (a1, a2, a3) = F.new_figure(3, 1, figsize=(8.0, 7.0))
    with F.styled():
        t = c["t"][sel]
        a1.plot(F.decimate(t, 5), (F.decimate(c["p_exhaust"][sel], 5) - P_ATM_PA) / 1e5, label="exhaust port")
        a1.plot(
            F.decimate(t, 5), (F.decimate(c["p_b"][sel], 5) - P_ATM_PA) / 1e5, label="downstream inlet B", alpha=0.8
        )
        a1.set_ylabel("p [bar gauge]")
        a1.set_title("Exhaust and downstream pressures under the chirp")
        a1.legend()
        a2.plot(F.decimate(t, 5), (F.decimate(c["p_exhaust"][sel] - c["p_b"][sel], 5)) / 1e5, color=F.COLORS["limit"])
        a2.set_ylabel("p_exhaust − p_b [bar]")
        a2.set_xlabel("time [s]")
        f, coh = signal.coherence(c["p_exhaust"][sel], c["p_b"][sel], fs=fs, nperseg=int(min(sel.sum(), round(fs))))
        a3.semilogx(f[1:], coh[1:], color=F.COLORS["data"])
        a3.set_ylim(0, 1.05)
        a3.set_xlabel("frequency [Hz]")
        a3.set_ylabel("coherence")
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
    g = lambda k, d=3: "–" if r.get(k) is None else f"{r[k]:.{d}f}"  # noqa: E731
    rows = [
        [
            "max / RMS difference",
            f"{g('max_difference_bar')} / {g('rms_difference_bar')} bar (exhaust swing {g('exhaust_swing_bar')} bar)",
        ],
        ["RMS difference within the chirp band", f"{g('rms_difference_band_bar')} bar"],
        ["coherence (mean / min over the band)", f"{g('coherence_mean')} / {g('coherence_min')}"],
        [
            "downstream excess over the exhaust",
            f"{g('downstream_excess_bar')} bar = {g('excess_fraction', 2)} of a "
            f"sealed port's {g('sealed_port_excess_bar')} bar (eq. 3.8)",
        ],
        ["the extra tube removes the end-of-cycle compression", "yes" if r.get("pressures_equal") else "no"],
    ]
    return H.section(ctx, "Exhaust and downstream pressures (§4.2.3)", rows, KIND, FIGURES)
