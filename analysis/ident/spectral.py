"""Non-parametric frequency-response estimates with coherence.

* :func:`spa` — Blackman–Tukey spectral analysis (MATLAB ``spa``): windowed
  covariance estimates ``R̂_u, R̂_y, R̂_yu`` (Hann lag window of width M,
  default ``min(30, N/10)``), ``Ĝ = Φ̂_yu/Φ̂_u`` (Ljung 1999, §6.4, eq. 6.51).
* :func:`welch_tf` — Welch-averaged H1 estimator ``Ĝ = P_yu/P_uu`` with
  :func:`scipy.signal.csd` (Bendat & Piersol; Ljung 1999 §6.4).
* :func:`etfe` — empirical transfer-function estimate ``Y(ω)/U(ω)``
  (Ljung 1999, §6.3), optionally smoothed by a Hann frequency window.

All return ``(w, G, coherence)`` with ``w`` in rad/s on ``(0, π/Ts]`` and
the squared coherence ``|Φ_yu|²/(Φ_u Φ_y)``.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np
from scipy import signal

from .data import IOData

__all__ = ["FreqEstimate", "spa", "welch_tf", "etfe"]


class FreqEstimate(NamedTuple):
    w: np.ndarray  #: frequencies, rad/s
    G: np.ndarray  #: complex frequency response estimate
    coherence: np.ndarray  #: squared coherence in [0, 1]


def _cov(a, b, M):
    N = len(a)
    return np.array([a[k:] @ b[: N - k] / N for k in range(M + 1)])


def spa(data: IOData, M: Optional[int] = None, w=None) -> FreqEstimate:
    """Blackman–Tukey frequency response with Hann lag window of width ``M``.

    Parameters
    ----------
    data : IOData
        SISO data; means are removed here.
    M : int, optional
        Lag window width in samples (covariances up to lag M are used);
        default ``min(30, N // 10)``.
    w : array_like, optional
        Frequencies in rad/s at which to evaluate; default 128 points spaced
        linearly from ``π/(128 Ts)`` to the Nyquist frequency ``π/Ts``.

    Returns
    -------
    FreqEstimate
        ``w`` (rad/s), ``G`` = Φ̂_yu/Φ̂_u (output unit per input unit) and the
        squared coherence, clipped to [0, 1].

    Examples
    --------
    >>> from scipy.signal import lfilter
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(8000); y = lfilter([0, 0.5], [1, -0.5], u)
    >>> fe = spa(IOData(y, u, 1.0), M=60, w=[0.1])
    >>> round(float(abs(fe.G[0])), 1), round(float(fe.coherence[0]), 1)
    (1.0, 1.0)
    """
    y, u = data.y1 - data.y1.mean(), data.u1 - data.u1.mean()
    N = len(y)
    M = int(M or min(30, N // 10))
    w = np.linspace(np.pi / data.Ts / 128, np.pi / data.Ts, 128) if w is None else np.asarray(w, dtype=float)
    k = np.arange(M + 1)
    win = 0.5 * (1 + np.cos(np.pi * k / M))
    Ruu, Ryy = _cov(u, u, M), _cov(y, y, M)
    Ryu_p, Ryu_n = _cov(y, u, M), _cov(u, y, M)  # R_yu(k), R_yu(-k)
    E = np.exp(-1j * np.outer(w * data.Ts, k))
    Phi_u = np.real(E @ (win * Ruu) * 2 - win[0] * Ruu[0])
    Phi_y = np.real(E @ (win * Ryy) * 2 - win[0] * Ryy[0])
    Phi_yu = E @ (win * Ryu_p) + np.conj(E) @ (win * Ryu_n) - win[0] * Ryu_p[0]
    G = Phi_yu / Phi_u
    coh = np.clip(np.abs(Phi_yu) ** 2 / (Phi_u * Phi_y), 0, 1)
    return FreqEstimate(w, G, coh)


def welch_tf(data: IOData, nperseg: int = 1024, window: str = "hann") -> FreqEstimate:
    """Welch H1 estimate ``P_yu/P_uu`` and magnitude-squared coherence.

    Parameters
    ----------
    data : IOData
        SISO data (first output and first input).
    nperseg : int, optional
        Samples per Welch segment (default 1024; at most ``N``); sets the
        frequency resolution ``1/(nperseg Ts)`` Hz.
    window : str, optional
        Window name for :func:`scipy.signal.welch` / :func:`scipy.signal.csd`
        (default ``'hann'``).

    Returns
    -------
    FreqEstimate
        ``w`` in rad/s on the Welch grid without the zero frequency, up to
        ``π/Ts``; ``G`` and the magnitude-squared coherence there.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(8192); y = 3.0 * u
    >>> fe = welch_tf(IOData(y, u, 0.002), nperseg=256)
    >>> bool(np.allclose(fe.G, 3.0)), bool(np.allclose(fe.coherence, 1.0))
    (True, True)
    """
    fs = 1.0 / data.Ts
    y, u = data.y1, data.u1
    nperseg = min(nperseg, len(y))
    f, Puu = signal.welch(u, fs, window=window, nperseg=nperseg)
    _, Pyu = signal.csd(u, y, fs, window=window, nperseg=nperseg)  # conj(U) Y
    _, Pyy = signal.welch(y, fs, window=window, nperseg=nperseg)
    sl = slice(1, None)
    coh = np.clip(np.abs(Pyu[sl]) ** 2 / (Puu[sl] * Pyy[sl]), 0, 1)
    return FreqEstimate(2 * np.pi * f[sl], Pyu[sl] / Puu[sl], coh)


def etfe(data: IOData, smooth: int = 0) -> FreqEstimate:
    """Empirical transfer-function estimate ``Y(ω)/U(ω)`` on the DFT grid.

    ``smooth`` > 0 applies a Hann frequency window of that half-width to the
    cross/auto periodograms (MATLAB ``etfe(data, M)``); without smoothing the
    coherence is identically 1 and is returned as such.

    Parameters
    ----------
    data : IOData
        SISO data (first output and first input; not demeaned here).
    smooth : int, optional
        Half-width, in DFT bins, of the Hann frequency window; 0 (default)
        means no smoothing.

    Returns
    -------
    FreqEstimate
        ``w = 2π k/(N Ts)`` in rad/s for ``k = 1 .. N//2`` (the zero frequency
        is dropped), ``G`` and the squared coherence. Bins where the input has
        no energy give ``inf``/``nan``.

    Examples
    --------
    >>> u = np.cos(2 * np.pi * np.arange(64) / 8); y = 2.0 * u
    >>> fe = etfe(IOData(y, u, 1.0))
    >>> round(float(abs(fe.G[7])), 6)
    2.0
    """
    y, u = data.y1, data.u1
    N = len(y)
    Y, U = np.fft.rfft(y), np.fft.rfft(u)
    Syu, Suu, Syy = Y * np.conj(U), np.abs(U) ** 2, np.abs(Y) ** 2
    if smooth > 0:
        k = np.arange(-smooth, smooth + 1)
        h = 0.5 * (1 + np.cos(np.pi * k / (smooth + 1)))
        h /= h.sum()
        Syu = np.convolve(Syu, h, mode="same")
        Suu = np.convolve(Suu, h, mode="same")
        Syy = np.convolve(Syy, h, mode="same")
    w = 2 * np.pi * np.fft.rfftfreq(N, data.Ts)
    with np.errstate(divide="ignore", invalid="ignore"):
        G = Syu / Suu
        coh = np.clip(np.abs(Syu) ** 2 / (Suu * Syy), 0, 1)
    return FreqEstimate(w[1:], G[1:], coh[1:])
