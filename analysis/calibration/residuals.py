"""Residual diagnostics: where the structure in a validation residual points.

All tests are computed on the *speed residual* ε = d e/dt of the validation
residual e (smoothed over 20 ms, inside shooting windows), which is local in
time (the angle residual itself integrates everything since the window start).
Bounds are 99 % bounds for zero correlation, 2.576/√N_eff with N_eff the
sample count divided by the residual's integrated correlation time.

* linear: mean; correlation with sign(φ̇), φ̇, a low-speed indicator
  exp(−(φ̇/2 rad/s)²)·sign(φ̇); with sin/cos(5φ) (period 72°); cross-correlation
  with each input over lags 0..100 ms; with Δp = p_a − p_b and a flow proxy
  (bench data); the dominant frequency of the spectrum;
* higher order (S. A. Billings & W. S. F. Voon, "Correlation based model
  validity tests for non-linear models", Int. J. Control 44(1):235-244, 1986):
  φ_εε(τ) = δ(τ), φ_uε(τ) = 0, φ_{u²'ε}(τ) = 0, φ_{u²'ε²}(τ) = 0,
  φ_{ε(εu)}(τ) = 0, with u²' = u² − mean(u²); bound 1.96/√N (95 %).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

from benchctl.signals import SAMPLE_PERIOD_S
from benchctl.sim.effects import residual_signatures

SIGNATURES = residual_signatures()
"""Residual test → the library effects it points at, first suspect first (each effect declares its
tests and its rank among their suspects: :attr:`benchctl.sim.effects.base.Effect.signatures`)."""


def correlation_time(e: np.ndarray, max_lag: int = 2000) -> float:
    """Integrated correlation time (samples) of ``e``: 1 + 2 Σ ρ_k up to the first ρ_k < 0.05.

    Parameters
    ----------
    e : numpy.ndarray
        The residual (any unit), shape (n,); NaN samples are dropped, the mean removed.
    max_lag : int, optional
        Longest lag summed [samples] (default 2000), at most a quarter of the finite samples.

    Returns
    -------
    float
        The correlation time [samples], at least 1; 1 for fewer than 10 finite samples or a zero
        residual.
    """
    e = np.asarray(e, float)
    e = e[np.isfinite(e)] - np.nanmean(e)
    n = len(e)
    if n < 10 or e @ e == 0:
        return 1.0
    L = min(max_lag, n // 4)
    f = np.fft.rfft(e, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[: L + 1]
    ac /= ac[0]
    below = np.nonzero(ac[1:] < 0.05)[0]
    k = below[0] + 1 if len(below) else L
    return float(max(1.0, 1.0 + 2.0 * ac[1:k].sum()))


def _corr(a, b) -> float:
    a = a - a.mean()
    b = b - b.mean()
    d = math.sqrt((a @ a) * (b @ b))
    return float(a @ b / d) if d > 0 else 0.0


def _nccf(a, b, lags) -> np.ndarray:
    """Normalised cross-correlation E[a(t) b(t−τ)] for τ in lags (both demeaned)."""
    a = a - a.mean()
    b = b - b.mean()
    n = len(a)
    d = math.sqrt((a @ a) * (b @ b))
    if d == 0:
        return np.zeros(len(lags))
    return np.array([(a[tau:] @ b[: n - tau]) / d if tau >= 0 else (a[: n + tau] @ b[-tau:]) / d for tau in lags])


def billings_voon(eps: np.ndarray, u: np.ndarray, max_lag: int = 20) -> dict:
    """The five higher-order correlation tests; each: max |φ| over the lags, bound, passed.

    Parameters
    ----------
    eps : numpy.ndarray
        The (speed) residual, shape (n,).
    u : numpy.ndarray
        The input, same samples, shape (n,).
    max_lag : int, optional
        Largest lag [samples] (default 20); the tests with u run over lags −``max_lag`` … ``max_lag``.

    Returns
    -------
    dict
        ``phi_ee``, ``phi_ue``, ``phi_u2e``, ``phi_u2e2``, ``phi_e_eu`` -> ``{"max_abs", "bound",
        "passed"}`` with the bound 1.96/√n.
    """
    eps = eps - eps.mean()
    u = u - u.mean()
    n = len(eps)
    bound = 1.96 / math.sqrt(n)
    u2 = u**2 - np.mean(u**2)
    lags = np.arange(0, max_lag + 1)
    tests = {
        "phi_ee": _nccf(eps, eps, lags)[1:],
        "phi_ue": _nccf(eps, u, np.arange(-max_lag, max_lag + 1)),
        "phi_u2e": _nccf(eps, u2, np.arange(-max_lag, max_lag + 1)),
        "phi_u2e2": _nccf(eps**2 - np.mean(eps**2), u2, np.arange(-max_lag, max_lag + 1)),
        "phi_e_eu": _nccf(eps, np.concatenate([[0.0], (eps * u)[:-1]]), lags),
    }
    return {
        k: {"max_abs": float(np.max(np.abs(v))), "bound": bound, "passed": bool(np.max(np.abs(v)) <= bound)}
        for k, v in tests.items()
    }


def diagnose(resid_full: np.ndarray, reg: dict, decimate: int = 10, dt_s: float = SAMPLE_PERIOD_S) -> dict:
    """Structure in a validation residual (angle, full length with NaN outside windows).

    Parameters
    ----------
    resid_full : numpy.ndarray
        Validation angle residual [rad] over the whole record, shape (N,), NaN outside the windows.
    reg : dict
        The problem's regressors (``regressors`` of the problem): ``mask`` (bool, shape (N,), the
        validation samples), and on them ``omega`` [rad/s], ``phi`` [rad], ``input`` (name -> signal),
        optionally ``dp`` (p_a − p_b, in Pa) and ``flow`` (an exhaust flow proxy).
    decimate : int, optional
        The Billings–Voon tests use every ``decimate``-th sample (default 10).
    dt_s : float, optional
        The record's sample period [s] (default the bench's 1 ms); the smoothing (±10 ms), the edge trim
        (15 ms), the reversal window (50 ms), the input lags (0–100 ms by 5 ms) and the spectrum are in time.

    Returns
    -------
    dict
        ``n``, ``n_eff``, ``bound``, ``resid_mean_deg`` and ``resid_rms_deg`` [deg], ``spectrum_peak_hz``
        [Hz], ``tests`` (name -> {value, flagged}), ``input_lag`` (the strongest input cross-correlation,
        its input and lag [ms]), ``billings_voon`` and ``billings_voon_input`` when there is an input,
        ``flagged`` (the tests beyond the bound) and ``suggests`` (effects of :data:`SIGNATURES` behind
        them, strongest first).
    """
    m = reg["mask"]
    e = resid_full[m]
    # speed residual inside windows: derivative of the smoothed residual, window edges dropped
    k = max(1, int(round(0.010 / dt_s)))
    es = np.convolve(np.nan_to_num(resid_full), np.ones(2 * k + 1) / (2 * k + 1), mode="same")
    de_full = np.gradient(es, dt_s)
    trim = max(1, int(round(0.015 / dt_s)))
    ok_full = m & np.roll(m, trim) & np.roll(m, -trim)
    de = de_full[m]
    ok = ok_full[m]
    de, om, ph = de[ok], reg["omega"][ok], reg["phi"][ok]
    n = len(de)
    tau = correlation_time(de)
    neff = max(10.0, n / tau)
    bound = 2.576 / math.sqrt(neff)
    out: dict = {
        "n": int(n),
        "n_eff": float(neff),
        "bound": float(bound),
        "resid_mean_deg": float(np.degrees(np.mean(e))),
        "resid_rms_deg": float(np.degrees(np.sqrt(np.mean(e**2)))),
    }
    tests = {}
    moving = np.abs(om) > 0.5
    tests["mean"] = float(np.mean(de) / (np.std(de) + 1e-300))
    tests["sign_speed"] = _corr(de, np.sign(om))
    tests["speed"] = _corr(de, om)
    tests["low_speed"] = _corr(de, np.exp(-((om / 2.0) ** 2)) * np.sign(om))
    r72 = (
        math.hypot(_corr(de[moving], np.sin(5 * ph[moving])), _corr(de[moving], np.cos(5 * ph[moving])))
        if moving.sum() > 50
        else 0.0
    )
    tests["ripple_72deg"] = r72
    dsign = np.abs(np.diff(np.sign(om), prepend=np.sign(om[:1])))
    rev = np.convolve((dsign > 0).astype(float), np.ones(max(1, int(round(0.050 / dt_s)))), mode="same") > 0
    tests["reversal"] = _corr(np.abs(de), rev.astype(float))
    lags = np.arange(0, int(round(0.100 / dt_s)) + 1, max(1, int(round(0.005 / dt_s))))
    best = {"value": 0.0}
    for name, u in reg.get("input", {}).items():
        uu = u[ok]
        c = _nccf(de, uu, lags)
        i = int(np.argmax(np.abs(c)))
        if abs(c[i]) > abs(best["value"]):
            best = {"value": float(c[i]), "input": name, "lag_ms": float(lags[i] * dt_s * 1e3)}
    tests["input_lag"] = best["value"]
    if "dp" in reg:
        tests["pressure_difference"] = _corr(de, reg["dp"][ok])
    if "flow" in reg:
        tests["flow"] = _corr(de, reg["flow"][ok])
    f, pxx = signal.welch(np.nan_to_num(de), fs=1.0 / dt_s, nperseg=min(1024, n))
    out["spectrum_peak_hz"] = float(f[1 + int(np.argmax(pxx[1:]))]) if len(f) > 1 else None
    flagged = [k for k, v in tests.items() if abs(v) > bound]
    out["tests"] = {k: {"value": float(v), "flagged": abs(v) > bound} for k, v in tests.items()}
    out["input_lag"] = best
    if reg.get("input"):
        name, u = next(iter(reg["input"].items()))
        step = max(1, int(decimate))
        out["billings_voon"] = billings_voon(de[::step], u[ok][::step])
        out["billings_voon_input"] = name
    hints = []
    for k in sorted(flagged, key=lambda k: -abs(tests[k])):
        for e in SIGNATURES.get(k, []):
            if e not in hints:
                hints.append(e)
    out["flagged"] = flagged
    out["suggests"] = hints
    return out
