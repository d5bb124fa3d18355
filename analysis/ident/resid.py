"""Residual analysis (MATLAB ``resid``), Ljung 1999 §16.6.

For prediction errors ``ε(t)`` of length N:

* autocorrelation ``ρ_ε(τ) = R_ε(τ)/R_ε(0)``, ``R_ε(τ) = 1/N Σ ε(t+τ) ε(t)``;
  under whiteness ``√N ρ_ε(τ) ~ N(0, 1)``, so the bound at confidence p is
  ``z_p/√N`` (z_{0.99} = 2.576).  Whiteness verdict: portmanteau statistic
  ``N Σ_{τ=1..M} ρ_ε(τ)² ~ χ²(M)`` (Ljung 1999, eq. 16.64).
* cross-correlation ``ρ_εu(τ) = R_εu(τ)/√(R_ε(0)R_u(0))``,
  ``R_εu(τ) = 1/N Σ ε(t+τ) u(t)`` (τ > 0: ε correlated with *past* input —
  unmodelled dynamics; τ < 0: feedback).  Under independence
  ``√N R_εu(τ) ~ N(0, P)``, ``P = Σ_k R_ε(k) R_u(k)`` (eq. 16.66), i.e. the
  normalised bound ``z_p √(Σ_k ρ_ε(k) ρ_u(k)) / √N``, which widens for
  coloured inputs (chirps).  Independence verdict: ``N ρᵀ T⁻¹ ρ ~ χ²(2M+1)``
  with ``T`` the Toeplitz matrix of ``ρ_u`` (eq. 16.67, white ε).

Pointwise "all lags inside the bounds" flags are also returned; with 25 lags
at 99 % they fail by chance ≈ 22 % of the time, hence the χ² verdicts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, stats

from .data import IOData

__all__ = ["ResidResult", "resid", "resid_test", "xcorr"]


def xcorr(a, b, max_lag: int) -> np.ndarray:
    """Biased cross-covariance ``R_ab(τ) = 1/N Σ a(t+τ) b(t)`` for τ = -M..M
    (signals are not demeaned).

    Parameters
    ----------
    a, b : array_like, shape (N,)
        Signals of equal length (flattened).
    max_lag : int
        Largest lag M in samples, ``M < N``.

    Returns
    -------
    ndarray, shape (2 M + 1,)
        ``R_ab(τ)`` for τ = -M..M; index ``M`` is lag 0.
    """
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    N = len(a)
    out = np.empty(2 * max_lag + 1)
    for i, tau in enumerate(range(-max_lag, max_lag + 1)):
        out[i] = (a[tau:] @ b[: N - tau] if tau >= 0 else a[: N + tau] @ b[-tau:]) / N
    return out


@dataclass
class ResidResult:
    """Result of :func:`resid`.

    ``lags`` runs from -M to M; ``acf`` and ``xcf`` are normalised
    correlations at those lags (``acf[M] == 1``).
    """

    lags: np.ndarray
    acf: np.ndarray
    acf_bound: float
    xcf: np.ndarray
    xcf_bound: float
    whiteness_passed: bool
    independence_passed: bool
    whiteness_stat: float
    whiteness_pvalue: float
    independence_stat: float
    independence_pvalue: float
    acf_within: bool
    xcf_within: bool
    N: int
    confidence: float


def resid_test(eps, u, max_lag: int = 25, confidence: float = 0.99) -> ResidResult:
    """Whiteness and independence tests of residuals ``eps`` against input ``u``.

    Parameters
    ----------
    eps : array_like, shape (N,)
        Residuals (prediction errors).
    u : array_like, shape (N,)
        Input samples, same length as ``eps``.
    max_lag : int, optional
        Number of lags M of the correlations and of the χ² statistics
        (default 25); the input autocovariance is used up to 2M.
    confidence : float, optional
        Confidence level p of the bounds and the tests (default 0.99); a test
        passes when its p-value exceeds ``1 - confidence``.

    Returns
    -------
    ResidResult
        Correlations, bounds, χ² statistics with p-values and verdicts.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> r = resid_test(rng.standard_normal(5000), rng.standard_normal(5000))
    >>> r.whiteness_passed, r.independence_passed, round(float(r.acf_bound * np.sqrt(5000)), 3)
    (True, True, 2.576)
    """
    eps = np.asarray(eps, dtype=float).ravel()
    u = np.asarray(u, dtype=float).ravel()
    N, M = len(eps), int(max_lag)
    z = stats.norm.ppf(0.5 + confidence / 2.0)
    lags = np.arange(-M, M + 1)
    Re = xcorr(eps, eps, M)
    Ru2 = xcorr(u, u, 2 * M)
    Ru = Ru2[M : 3 * M + 1]
    acf = Re / Re[M]
    rho_u = Ru / Ru[M]
    xcf = xcorr(eps, u, M) / np.sqrt(Re[M] * Ru[M])
    acf_bound = z / np.sqrt(N)
    Pn = max(float(np.sum(acf * rho_u)), 1.0 / N)
    xcf_bound = z * np.sqrt(Pn) / np.sqrt(N)
    Qw = float(N * np.sum(acf[M + 1 :] ** 2))
    pw = float(stats.chi2.sf(Qw, M))
    T = linalg.toeplitz(Ru2[2 * M :] / Ru2[2 * M])
    sol = np.linalg.lstsq(T, xcf, rcond=1e-8)
    Qi = float(N * xcf @ sol[0])
    dof = int(np.linalg.matrix_rank(T, tol=1e-8 * np.linalg.norm(T, 2)))
    pi = float(stats.chi2.sf(Qi, dof))
    alpha = 1.0 - confidence
    return ResidResult(
        lags,
        acf,
        float(acf_bound),
        xcf,
        float(xcf_bound),
        bool(pw > alpha),
        bool(pi > alpha),
        Qw,
        pw,
        Qi,
        pi,
        bool(np.all(np.abs(acf[M + 1 :]) <= acf_bound)),
        bool(np.all(np.abs(xcf) <= xcf_bound)),
        N,
        float(confidence),
    )


def resid(model, data: IOData, max_lag: int = 25, confidence: float = 0.99, initial: str = "estimate") -> ResidResult:
    """Residual analysis of ``model`` on ``data`` (one-step prediction errors),
    as MATLAB ``resid``.  The initial state is estimated by default
    (``initial='zero'`` to start from rest), see
    :func:`analysis.ident.compare.predict_ic`.

    Parameters
    ----------
    model : IdModel
        Model whose one-step prediction errors are tested.
    data : IOData
        SISO data (first output and first input are used).
    max_lag : int, optional
        Number of lags M (default 25), see :func:`resid_test`.
    confidence : float, optional
        Confidence level of bounds and tests (default 0.99).
    initial : {'estimate', 'zero'}, optional
        Initial state of the predictor: least-squares estimate (default) or
        zero.

    Returns
    -------
    ResidResult
        As :func:`resid_test` on the one-step prediction errors ``ε`` and ``u``.

    Raises
    ------
    ValueError
        ``initial`` is neither ``'estimate'`` nor ``'zero'``.

    Examples
    --------
    >>> from scipy.signal import lfilter
    >>> from analysis.ident.arx_ls import arx
    >>> rng = np.random.default_rng(1)
    >>> u = rng.standard_normal(3000)
    >>> y = lfilter([0, 1.0], [1, -0.8], u) + 0.1 * rng.standard_normal(3000)
    >>> r = resid(arx(IOData(y, u, 1.0), 1, 1, 1), IOData(y, u, 1.0))
    >>> r.whiteness_passed, int(r.lags[0]), int(r.lags[-1])
    (False, -25, 25)
    """
    y, u = data.y1, data.u1
    from .compare import predict_ic

    eps = y - predict_ic(model, y, u, 1, initial)[0]
    return resid_test(eps, u, max_lag, confidence)
