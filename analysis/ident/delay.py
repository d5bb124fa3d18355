"""Dead-time (input delay) estimation.

* :func:`delayest` — MATLAB ``delayest``: fit ARX(na, nb, nk) for every nk and
  return the one with the smallest loss, all fits evaluated on the same
  samples (Ljung 1999, §16.3; MATLAB ``arxstruc``/``selstruc``).
* :func:`impulse_estimate` — correlation analysis (MATLAB ``cra``): prewhiten
  the input with an AR filter, then ``ĝ(k) = R_{y_f u_f}(k)/R_{u_f}(0)``
  (Ljung 1999, §6.1, eq. 6.11); the delay is the first lag whose impulse
  coefficient exceeds its confidence bound.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np
from scipy import stats
from scipy.signal import lfilter

from .data import IOData
from .arx_ls import arx_regressor

__all__ = ["delayest", "impulse_estimate", "ImpulseEstimate"]


def delayest(data: IOData, na: int = 2, nb: int = 2, nk_range: Iterable[int] = range(0, 30)) -> int:
    """Delay (samples) minimising the ARX(na, nb, nk) loss over ``nk_range``.

    Parameters
    ----------
    data : IOData
        SISO data (first output and first input).
    na : int, optional
        Order of A of the trial ARX models (default 2).
    nb : int, optional
        Number of B coefficients of the trial ARX models (default 2).
    nk_range : iterable of int, optional
        Candidate delays in samples (default 0..29). All fits use the same
        samples, those valid for the largest candidate.

    Returns
    -------
    int
        The candidate ``nk`` with the smallest residual sum of squares (the
        first one on ties).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(2000)
    >>> y = lfilter(np.r_[np.zeros(7), 1.0, 0.5], [1, -0.6], u) + 0.1 * rng.standard_normal(2000)
    >>> delayest(IOData(y, u, 0.002))
    7
    """
    nks = [int(k) for k in nk_range]
    T0 = max(max(na, k + nb - 1, 0) for k in nks)
    best, best_v = None, np.inf
    for nk in nks:
        t0 = max(na, nk + nb - 1, 0)
        d = data[T0 - t0 :]
        Phi, tgt = arx_regressor(d.y1, d.u1, na, nb, nk)
        th, *_ = np.linalg.lstsq(Phi, tgt, rcond=None)
        r = tgt - Phi @ th
        v = float(r @ r)
        if v < best_v:
            best, best_v = nk, v
    return int(best)


@dataclass
class ImpulseEstimate:
    """Impulse response estimate ``g`` at ``lags`` (0..n-1) with a symmetric
    confidence ``bound`` and the estimated ``delay`` (first significant lag)."""

    lags: np.ndarray
    g: np.ndarray
    bound: float
    delay: int


def impulse_estimate(data: IOData, n: int = 50, prewhiten: int = 10, confidence: float = 0.99) -> ImpulseEstimate:
    """Impulse response by prewhitened correlation analysis (MATLAB ``cra``).

    Parameters
    ----------
    data : IOData
        SISO data; means are removed here.
    n : int, optional
        Number of impulse coefficients, lags 0..n-1 samples (default 50).
    prewhiten : int, optional
        Order of the AR model of ``u`` whose inverse filters both signals
        (default 10); the first ``prewhiten`` filtered samples are dropped.
        0 uses the signals as they are.
    confidence : float, optional
        Level of the symmetric bound on ``ĝ(k)`` under ``g(k) = 0``
        (default 0.99).

    Returns
    -------
    ImpulseEstimate
        ``lags``, ``g`` (output unit per input unit, per sample), ``bound`` and
        ``delay``: the first lag with ``|ĝ| > bound``, or -1 if there is none.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> u = lfilter([1.0], [1, -0.7], rng.standard_normal(4000))
    >>> y = np.r_[np.zeros(5), 2.0 * u[:-5]] + 0.1 * rng.standard_normal(4000)
    >>> ie = impulse_estimate(IOData(y, u, 1.0), n=20)
    >>> ie.delay, round(float(ie.g[5]), 1)
    (5, 2.0)
    """
    y, u = data.y1 - data.y1.mean(), data.u1 - data.u1.mean()
    if prewhiten > 0:
        Phi, tgt = arx_regressor(u, np.zeros_like(u), prewhiten, 0, 1)
        a, *_ = np.linalg.lstsq(Phi, tgt, rcond=None)
        Au = np.r_[1.0, a]
        uf, yf = lfilter(Au, [1.0], u), lfilter(Au, [1.0], y)
    else:
        uf, yf = u, y
    s = max(prewhiten, 0)
    uf, yf = uf[s:], yf[s:]
    N = len(uf)
    Ru0 = uf @ uf / N
    g = np.array([yf[k:] @ uf[: N - k] / N for k in range(n)]) / Ru0
    # under g(k) = 0 with white u_f: var ĝ(k) ≈ R_yf(0) / (N R_uf(0)) (Ljung 1999, eq. 6.13)
    sig = np.sqrt((yf @ yf / N) / (N * Ru0))
    bound = float(stats.norm.ppf(0.5 + confidence / 2) * sig)
    sig_lags = np.nonzero(np.abs(g) > bound)[0]
    return ImpulseEstimate(np.arange(n), g, bound, int(sig_lags[0]) if len(sig_lags) else -1)
