"""Torque–angle analysis (thesis §4.2.1 / §4.3.1, Fig. 4.7).

The settled load-cell torque at every shaft angle (mean over the last
``settle_ms`` of each dwell; angle from the encoder), plotted against angle in
polar (like Fig. 4.7) and Cartesian form. The period is *detected*, not assumed:
the peak of the zero-padded amplitude spectrum of torque over angle (searched
from one cycle per revolution up to a quarter of the angle sampling rate,
refined by parabolic interpolation), cross-checked by the first peak of the
autocorrelation. ``results.json``: ``period_deg``, ``torque_mean_Nm``,
``torque_min_Nm``, ``torque_max_Nm`` and the spectrum's amplitude at the vane
frequency.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from analysis import stats
from analysis.experiments import _thesis as H

KIND = "torque_angle"
FIGURES = ("figures/torque_angle_polar.png", "figures/torque_angle.png")
THESIS_REFERENCE = (
    "Thesis §4.3.1 (Fig. 4.7): the torque drops sharply every 72°, the angle between two adjacent vanes (360°/5)."
)


def settled_points(t, phi, torque, *, pressurise_ms: int, dwell_ms: int, settle_ms: int, n_steps: int):
    """Angle [rad] (encoder, median over the window) and settled torque [N m] of every step.

    Step ``i`` is averaged over the time ``pressurise_ms + i*dwell_ms + dwell_ms - settle_ms`` up to
    ``pressurise_ms + (i+1)*dwell_ms`` after the trial's first sample, turned into sample indices at the
    trial's own sample rate (:func:`analysis.experiments._thesis.sample_rate_hz`; at the bench's 1 kHz the
    indices are the milliseconds).

    Parameters
    ----------
    t : ndarray
        Sample times in s (uniformly sampled).
    phi : ndarray
        Encoder shaft angle in rad, one value per sample.
    torque : ndarray
        Load-cell torque in N m, one value per sample.
    pressurise_ms : int
        Time before the first step, in ms.
    dwell_ms : int
        Time per angle step, in ms.
    settle_ms : int
        Time at the end of each dwell that is averaged, in ms.
    n_steps : int
        Number of steps planned; steps beyond the end of the record are left
        out.

    Returns
    -------
    angle : ndarray
        Median angle of each step's window, in rad.
    torque : ndarray
        Mean torque of each step's window, in N m.
    """
    ang: list[float] = []
    tq: list[float] = []
    rate = H.sample_rate_hz(t)
    if not math.isfinite(rate):
        return np.array(ang), np.array(tq)
    for i in range(n_steps):
        a = H.samples_in(pressurise_ms + i * dwell_ms + (dwell_ms - settle_ms), rate)
        b = H.samples_in(pressurise_ms + (i + 1) * dwell_ms, rate)
        if b > torque.size or b <= a:
            break
        ang.append(float(np.median(phi[a:b])))
        tq.append(float(np.mean(torque[a:b])))
    return np.array(ang), np.array(tq)


def amplitude_spectrum(angle_deg, torque, *, pad: int = 32):
    """Zero-padded Hann amplitude spectrum of ``torque(angle)`` on a uniform angle grid.

    Samples are sorted and resampled onto a uniform grid at the median angle step
    (encoder counts make the raw steps uneven). Returns ``(f_cycles_per_deg,
    spectrum, grid_signal, step_deg)``.

    Parameters
    ----------
    angle_deg : array_like
        Shaft angles in degrees (any order; sorted here).
    torque : array_like
        Torque in N m at those angles.
    pad : int, optional
        Zero-padding factor: the FFT length is the next power of two of
        ``pad`` times the number of grid points (default 32).

    Returns
    -------
    f_cycles_per_deg : ndarray
        FFT frequencies in cycles per degree.
    spectrum : ndarray
        Magnitude of the FFT of the Hann-windowed, mean-removed grid signal
        (in N m, not normalised).
    grid_signal : ndarray
        Torque on the uniform grid, mean removed, in N m.
    step_deg : float
        Grid step (median angle step) in degrees.
    """
    a = np.asarray(angle_deg, float)
    y = np.asarray(torque, float)
    order = np.argsort(a)
    a, y = a[order], y[order]
    step = float(np.median(np.diff(a)))
    grid = np.arange(a[0], a[-1] + 0.5 * step, step)
    yg = np.interp(grid, a, y)
    yg = yg - yg.mean()
    nfft = int(2 ** math.ceil(math.log2(yg.size * pad)))
    spec = np.abs(np.fft.rfft(yg * np.hanning(yg.size), nfft))
    return np.fft.rfftfreq(nfft, d=step), spec, yg, step


def detect_period(angle_deg, torque, *, pad: int = 32) -> dict[str, float]:
    """Period of ``torque(angle)`` [deg] from the amplitude spectrum (and the autocorrelation).

    Samples are resampled onto a uniform grid at the median angle step. Returns
    ``period_deg`` (spectrum peak), ``period_acf_deg`` (first autocorrelation
    peak), ``cycles_per_rev`` and ``amplitude_Nm`` (amplitude of that component).

    Parameters
    ----------
    angle_deg : array_like
        Shaft angles in degrees; the record should span more than one
        revolution, since the search starts at one cycle per revolution.
    torque : array_like
        Torque in N m at those angles.
    pad : int, optional
        Zero-padding factor of :func:`amplitude_spectrum` (default 32).

    Returns
    -------
    dict
        ``period_deg`` in degrees, ``period_acf_deg`` in degrees (NaN when
        the autocorrelation has no zero crossing or too short a search
        range), ``cycles_per_rev`` and ``amplitude_Nm`` in N m.

    Examples
    --------
    >>> a = np.arange(0, 720, 1.0)
    >>> round(detect_period(a, 1 + np.sin(np.radians(5 * a)))["period_deg"], 1)
    72.0
    """
    f, spec, yg, step = amplitude_spectrum(angle_deg, torque, pad=pad)  # f in cycles per degree
    n = yg.size
    band = (f >= 1.0 / 360.0 * 0.999) & (f <= 0.25 / step)
    idx = np.flatnonzero(band)
    k = idx[np.argmax(spec[idx])]
    if 0 < k < spec.size - 1:
        l0, l1, l2 = np.log(spec[k - 1 : k + 2] + 1e-300)
        delta = 0.5 * (l0 - l2) / (l0 - 2 * l1 + l2) if (l0 - 2 * l1 + l2) != 0 else 0.0
    else:
        delta = 0.0
    fpk = (k + delta) * (f[1] - f[0])
    # amplitude of that component (Hann window: coherent gain 0.5)
    amp = float(2.0 * spec[k] / (0.5 * n))
    # autocorrelation cross-check: first local maximum after the first zero crossing
    ac = np.correlate(yg, yg, "full")[n - 1 :]
    ac = ac / ac[0] if ac[0] > 0 else ac
    zero = np.flatnonzero(ac < 0)
    per_acf = math.nan
    if zero.size:
        j0 = zero[0]
        seg = ac[j0 : n // 2]
        if seg.size > 2:
            per_acf = float((j0 + int(np.argmax(seg))) * step)
    return {
        "period_deg": float(1.0 / fpk),
        "period_acf_deg": per_acf,
        "cycles_per_rev": float(360.0 * fpk),
        "amplitude_Nm": amp,
    }


def harmonic_amplitude(angle_deg, torque, cycles_per_rev: float) -> float:
    """Least-squares amplitude of the ``cycles_per_rev`` component of torque(angle) [N m].

    Parameters
    ----------
    angle_deg : array_like
        Shaft angles in degrees.
    torque : array_like
        Torque in N m at those angles.
    cycles_per_rev : float
        Harmonic order (cycles per revolution), e.g. 5 for five vanes.

    Returns
    -------
    float
        ``hypot(a, b)`` of the fit ``c + a cos(k x) + b sin(k x)`` (x the angle
        in rad, k ``cycles_per_rev``), in N m.
    """
    a = np.radians(np.asarray(angle_deg, float)) * cycles_per_rev
    A = np.column_stack([np.ones_like(a), np.cos(a), np.sin(a)])
    c, *_ = np.linalg.lstsq(A, np.asarray(torque, float), rcond=None)
    return float(math.hypot(c[1], c[2]))


def sharp_drops(angle_deg, torque, period_deg: float) -> dict[str, float]:
    """Where the torque drops sharply: the steepest fall in each period, and their spacing [deg].

    Parameters
    ----------
    angle_deg : array_like
        Shaft angles in degrees, increasing.
    torque : array_like
        Torque in N m at those angles.
    period_deg : float
        Period in degrees; the record is cut into ``round(span / period_deg)``
        periods from its first angle.

    Returns
    -------
    dict
        ``drop_angles_deg`` (midpoint between the two samples of each
        period's largest fall, in degrees), ``drop_size_Nm`` (that fall, in
        N m, positive for a drop) and ``drop_spacing_deg`` (median spacing of
        the drop angles in degrees, NaN for fewer than two drops).
    """
    a = np.asarray(angle_deg, float)
    d = np.diff(torque)
    n_per = max(1, int(round((a[-1] - a[0]) / period_deg)))
    locs = []
    for i in range(n_per):
        lo, hi = a[0] + i * period_deg, a[0] + (i + 1) * period_deg
        m = np.flatnonzero((a[:-1] >= lo) & (a[:-1] < hi))
        if m.size:
            j = m[np.argmin(d[m])]
            locs.append((0.5 * (a[j] + a[j + 1]), float(d[j])))
    spacing = np.diff([x for x, _ in locs])
    return {
        "drop_angles_deg": [x for x, _ in locs],
        "drop_size_Nm": [-s for _, s in locs],
        "drop_spacing_deg": float(np.median(spacing)) if spacing.size else math.nan,
    }


def analyse(run, *, figures: bool = True) -> dict[str, Any]:
    """Torque against angle of a run: settled points, detected period, sharp drops, acceptance.

    Parameters
    ----------
    run : analysis.runs.RunData
        Needs ``.samples`` (trial 0 with ``t`` in s, ``phi`` in rad, ``torque``
        in N m at 1 kHz), ``.manifest`` (the resolved protocol under
        ``"protocol"``; ``torque_angle`` and ``acceptance`` override the
        defaults) and ``.path``.
    figures : bool, optional
        Write the two PNGs of :data:`FIGURES` into ``run.path`` (default True).

    Returns
    -------
    dict
        ``results`` (JSON-safe, NaN -> None; angles in degrees, torques in
        N m, ``acceptance``), ``rows`` (one per step: ``step``, ``angle_deg``
        from the first step, ``torque_Nm``) and ``figures`` (paths relative to
        ``run.path``).

    Raises
    ------
    ValueError
        The run has no samples of trial 0.
    """
    proto = (run.manifest or {}).get("protocol") or {}
    cfg = {
        "turns": 2.0,
        "step_deg": 1.0,
        "dwell_ms": 40,
        "settle_ms": 20,
        "pressurise_ms": 500,
        **(proto.get("torque_angle") or {}),
    }
    acc = {
        "period_deg": 72.0,
        "period_tolerance_deg": 5.0,
        "min_torque_mean_mNm": 7.32,
        **(proto.get("acceptance") or {}),
    }
    tr = H.trials(run.samples)
    notes: list[str] = []
    n_steps = int(round(cfg["turns"] * 360.0 / cfg["step_deg"])) + 1
    if 0 not in tr:
        raise ValueError("torque_angle run has no samples")
    c = tr[0]
    ang, tq = settled_points(
        c["t"],
        c["phi"],
        c["torque"],
        pressurise_ms=int(cfg["pressurise_ms"]),
        dwell_ms=int(cfg["dwell_ms"]),
        settle_ms=int(cfg["settle_ms"]),
        n_steps=n_steps,
    )
    if ang.size < n_steps:
        notes.append(f"{ang.size} of {n_steps} angle steps recorded")
    deg = np.degrees(ang - ang[0]) if ang.size else ang
    per = (
        detect_period(deg, tq)
        if ang.size > 8
        else {"period_deg": math.nan, "period_acf_deg": math.nan, "cycles_per_rev": math.nan, "amplitude_Nm": math.nan}
    )
    drops = sharp_drops(deg, tq, per["period_deg"]) if ang.size > 8 and math.isfinite(per["period_deg"]) else {}
    results: dict[str, Any] = {
        "experiment": KIND,
        "protocol": proto.get("name"),
        "n_angles": int(ang.size),
        "step_deg": float(cfg["step_deg"]),
        "supply_bar": (proto.get("bench") or {}).get("supply_bar"),
        "period_deg": per["period_deg"],
        "period_acf_deg": per["period_acf_deg"],
        "spectrum_peak_cycles_per_rev": per["cycles_per_rev"],
        "amplitude_at_period_Nm": per["amplitude_Nm"],
        "harmonic_5_per_rev_Nm": harmonic_amplitude(deg, tq, 5.0) if ang.size else math.nan,
        "torque_mean_Nm": float(np.mean(tq)) if tq.size else math.nan,
        "torque_min_Nm": float(np.min(tq)) if tq.size else math.nan,
        "torque_max_Nm": float(np.max(tq)) if tq.size else math.nan,
        "drop_spacing_deg": drops.get("drop_spacing_deg", math.nan),
        "drop_angles_deg": drops.get("drop_angles_deg", []),
    }
    p0, tol = float(acc["period_deg"]), float(acc["period_tolerance_deg"])
    results["acceptance"] = H.acceptance(
        [
            H.criterion("period_deg", results["period_deg"], "within", [p0 - tol, p0 + tol], "deg"),
            H.criterion(
                "torque_mean_mNm", results["torque_mean_Nm"] * 1e3, ">=", float(acc["min_torque_mean_mNm"]), "mN m"
            ),
        ]
    )
    results["thesis_reference"] = THESIS_REFERENCE
    results["notes"] = notes
    results = stats.json_safe(results)
    rows = [{"step": i, "angle_deg": float(a), "torque_Nm": float(t)} for i, (a, t) in enumerate(zip(deg, tq))]
    written = _plot(run.path, deg, tq, results) if figures and ang.size else []
    return {"results": results, "rows": rows, "figures": written}


def _plot(run_path, deg, tq, r) -> list[str]:
    from analysis import figures as F

    out = []
    fig, ax = F.new_figure(figsize=(5.5, 5.5), subplot_kw={"projection": "polar"})
    with F.styled():
        ax.plot(np.radians(deg % 360.0), tq, ".", ms=2.5, color=F.COLORS["data"], label="settled load-cell torque")
        ax.set_title(
            f"Torque against angle (2 turns folded onto 0–360°), radial axis N·m\n"
            f"detected period {r['period_deg']:.1f}°"
        )
        ax.legend(loc="lower left", bbox_to_anchor=(0.0, -0.12))
    out.append(H.save(F, fig, run_path, FIGURES[0]))

    fig, (ax1, ax2) = F.new_figure(2, 1, figsize=(8.0, 6.0))
    with F.styled():
        ax1.plot(deg, tq * 1e3, "-", color=F.COLORS["data"], lw=0.8)
        for a in r.get("drop_angles_deg") or []:
            ax1.axvline(a, color=F.COLORS["limit"], lw=0.6, ls=":")
        ax1.axhline(r["torque_mean_Nm"] * 1e3, color=F.COLORS["muted"], lw=0.8, label="mean")
        ax1.set_xlabel("shaft angle from start [deg]")
        ax1.set_ylabel("torque [mN·m]")
        ax1.set_title(f"Torque against angle; dotted: sharpest drop per period (spacing {r['drop_spacing_deg']:.1f}°)")
        ax1.legend()
        f, spec, _, _ = amplitude_spectrum(deg, tq)
        f = f * 360.0  # cycles per revolution
        m = f <= 30
        ax2.plot(f[m], spec[m] / spec[m].max(), color=F.COLORS["data"])
        ax2.axvline(
            r["spectrum_peak_cycles_per_rev"],
            color=F.COLORS["limit"],
            lw=0.8,
            label=f"peak {r['spectrum_peak_cycles_per_rev']:.2f} /rev = {r['period_deg']:.1f}°",
        )
        ax2.set_xlabel("cycles per revolution")
        ax2.set_ylabel("relative amplitude")
        ax2.legend()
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
    f = lambda v, k=1e3, d=1: "–" if v is None else f"{v * k:.{d}f}"  # noqa: E731
    rows = [
        [
            "detected period (spectrum / autocorrelation)",
            f"{f(r.get('period_deg'), 1)}° / {f(r.get('period_acf_deg'), 1)}°",
        ],
        [
            "torque min / mean / max",
            f"{f(r.get('torque_min_Nm'))} / {f(r.get('torque_mean_Nm'))} / {f(r.get('torque_max_Nm'))} mN·m",
        ],
        ["5/rev amplitude", f"{f(r.get('harmonic_5_per_rev_Nm'), 1e3, 2)} mN·m"],
        ["angles read", str(r.get("n_angles"))],
    ]
    return H.section(ctx, "Torque–angle relation (§4.2.1)", rows, KIND, FIGURES)
