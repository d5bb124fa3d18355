"""Prediction-error method (PEM) for ARMAX, OE and BJ models.

The quadratic criterion ``V_N(θ) = 1/N Σ ε(t,θ)²`` with
``ε = D/C (A y - B/F u)`` (Ljung 1999, §7.2) is minimised by
Levenberg–Marquardt (:func:`scipy.optimize.least_squares`, ``method='lm'``)
using the analytic gradient ``ψ = -∂ε/∂θ`` obtained by filtering
(Ljung 1999, §10.3, eqs. 10.52–10.55)::

    ∂ε/∂a_k =  D/C          y(t-k)
    ∂ε/∂b_k = -D/(C F)      u(t-nk-k+1)
    ∂ε/∂c_k = -1/C          ε(t-k)
    ∂ε/∂d_k =  1/C          v(t-k),       v = A y - B/F u
    ∂ε/∂f_k =  D/(C F)      w(t-k),       w = B/F u

Stability: the predictor filters 1/C and 1/F must be stable; during the
search unstable C, F, D are replaced by their root-reflected versions
(:func:`~benchctl.models.polynomial.stabilize`, as MATLAB), and the final
estimate is reflected and re-polished.

Initial values (Ljung 1999, §10.4): ARMAX by Hannan–Rissanen (high-order
ARX → innovations → linear regression), OE by Steiglitz–McBride iterations,
BJ by an OE fit followed by a Hannan–Rissanen ARMA fit of the output error.

Covariance: ``cov = σ² (JᵀJ)⁻¹`` with ``σ² = ε'ε/(N-d)`` (Ljung 1999,
§9.2, eq. 9.18).  ``cov_type='hac'`` gives a Newey–West sandwich estimate
that stays valid when the residual is coloured (e.g. OE with coloured noise,
Ljung 1999 §9.3 eq. 9.42).  Initial conditions are zero.
"""

from __future__ import annotations

import warnings
from typing import Optional

import numpy as np
from numpy.polynomial import polynomial as P
from scipy.optimize import least_squares
from scipy.signal import lfilter

from .data import IOData
from benchctl.models.polynomial import STRUCTURES, PolyModel, stabilize

from .arx_ls import arx, arx_regressor

__all__ = ["pem", "armax", "oe", "bj"]


def _shift(x: np.ndarray, k: int) -> np.ndarray:
    if k == 0:
        return x
    out = np.zeros_like(x)
    out[k:] = x[:-k]
    return out


class _Spec:
    def __init__(self, structure, orders):
        o = dict(zip(STRUCTURES[structure], orders))
        self.structure, self.orders = structure, tuple(orders)
        self.na, self.nb, self.nc = o.get("na", 0), o["nb"], o.get("nc", 0)
        self.nd, self.nf, self.nk = o.get("nd", 0), o.get("nf", 0), o["nk"]
        self.idx = np.cumsum([0, self.na, self.nb, self.nc, self.nd, self.nf])

    def polys(self, th, stab=True):
        i = self.idx
        A = np.r_[1.0, th[i[0] : i[1]]]
        B = np.r_[np.zeros(self.nk), th[i[1] : i[2]]]
        C = np.r_[1.0, th[i[2] : i[3]]]
        D = np.r_[1.0, th[i[3] : i[4]]]
        F = np.r_[1.0, th[i[4] : i[5]]]
        if stab:
            C, D, F = stabilize(C), stabilize(D), stabilize(F)
        return A, B, C, D, F

    def theta(self, A, B, C, D, F):
        return np.r_[A[1:], B[self.nk : self.nk + self.nb], C[1:], D[1:], F[1:]]


def _res_jac(th, spec: _Spec, y, u, want_jac=True):
    A, B, C, D, F = spec.polys(th)
    w = lfilter(B, F, u)
    v = lfilter(A, [1.0], y) - w
    e = lfilter(D, C, v)
    if not want_jac:
        return e, None
    cols = []
    if spec.na:
        ya = lfilter(D, C, y)
        cols += [_shift(ya, k) for k in range(1, spec.na + 1)]
    CF = P.polymul(C, F)
    if spec.nb:
        ub = -lfilter(D, CF, u)
        cols += [_shift(ub, spec.nk + j) for j in range(spec.nb)]
    if spec.nc:
        ec = -lfilter([1.0], C, e)
        cols += [_shift(ec, k) for k in range(1, spec.nc + 1)]
    if spec.nd:
        vc = lfilter([1.0], C, v)
        cols += [_shift(vc, k) for k in range(1, spec.nd + 1)]
    if spec.nf:
        wf = lfilter(D, CF, w)
        cols += [_shift(wf, k) for k in range(1, spec.nf + 1)]
    return e, np.column_stack(cols)


def _hac(J, e, lags: Optional[int] = None):
    """Newey–West long-run covariance of the scores ``J_t e_t``."""
    N = len(e)
    L = int(lags if lags is not None else np.ceil(4 * (N / 100.0) ** (2 / 9)))
    S = J * e[:, None]
    Om = S.T @ S
    for k in range(1, L + 1):
        G = S[k:].T @ S[:-k]
        Om += (1 - k / (L + 1)) * (G + G.T)
    return Om


def pem(data: IOData, init: PolyModel, maxiter: int = 100, tol: float = 1e-10, cov_type: str = "white") -> PolyModel:
    """Refine a polynomial model by prediction-error minimisation.

    Parameters
    ----------
    data : IOData
        SISO estimation data (detrended).
    init : PolyModel
        Initial model; its structure and orders are kept.
    maxiter : int
        Maximum Levenberg–Marquardt iterations (function evaluations ≈ iterations).
    tol : float
        ``ftol = xtol = gtol`` of :func:`scipy.optimize.least_squares`.
    cov_type : {'white', 'hac'}
        ``'white'``: ``σ²(JᵀJ)⁻¹`` (MATLAB); ``'hac'``: sandwich
        ``(JᵀJ)⁻¹ Ω (JᵀJ)⁻¹`` with Newey–West Ω, robust to coloured residuals.

    Returns
    -------
    PolyModel
        With ``cov``, ``noise_variance = ε'ε/(N-d)`` and ``report`` (loss
        ``V = ε'ε/N``, iterations, status).

    Raises
    ------
    ValueError
        ``data`` is not SISO, or ``cov_type`` is neither ``'white'`` nor
        ``'hac'``.

    Warns
    -----
    RuntimeWarning
        The Levenberg–Marquardt search ended with a non-positive status.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> u = rng.standard_normal(1500)
    >>> y = lfilter([0, 0.5], [1, -0.8], u) + 0.05 * rng.standard_normal(1500)
    >>> d = IOData(y, u, 1.0)
    >>> m = pem(d, PolyModel("oe", (1, 1, 1), 1.0, B=[0, 0.3], F=[1, -0.5]))
    >>> np.round(m.F, 2).tolist(), np.round(m.B, 2).tolist()
    ([1.0, -0.8], [0.0, 0.5])
    """
    if not data.is_siso():
        raise ValueError("PEM polynomial models are SISO")
    spec = _Spec(init.structure, init.orders)
    y, u = data.y1, data.u1
    th0 = spec.theta(init.A, init.B, stabilize(init.C), stabilize(init.D), stabilize(init.F))
    d = len(th0)
    nfev_total = 0
    if d:
        cache = {}

        def fun(th):
            e, J = _res_jac(th, spec, y, u)
            cache["J"] = (th.copy(), J)
            return e

        def jac(th):
            th_c, J = cache.get("J", (None, None))
            if th_c is None or not np.array_equal(th_c, th):
                J = _res_jac(th, spec, y, u)[1]
            return J

        th = th0
        for _ in range(3):  # re-polish after reflecting unstable roots
            sol = least_squares(
                fun, th, jac=jac, method="lm", ftol=tol, xtol=tol, gtol=tol, max_nfev=maxiter * (d + 1), x_scale="jac"
            )
            nfev_total += sol.nfev
            th_new = spec.theta(*spec.polys(sol.x, stab=True))
            if np.allclose(th_new, sol.x, rtol=0, atol=1e-12):
                th = sol.x
                break
            th = th_new
        status = sol.status
    else:
        th, status = th0, 1
    e, J = _res_jac(th, spec, y, u)
    N = len(e)
    V = float(e @ e / N)
    sigma2 = float(e @ e / max(N - d, 1))
    cov = None
    if d:
        JtJinv = np.linalg.pinv(J.T @ J)
        if cov_type == "white":
            cov = sigma2 * JtJinv
        elif cov_type == "hac":
            cov = JtJinv @ _hac(J, e) @ JtJinv * N / max(N - d, 1)
        else:
            raise ValueError("cov_type must be 'white' or 'hac'")
    if status <= 0:
        warnings.warn(f"PEM did not converge (status {status})", RuntimeWarning)
    A, B, C, D, F = spec.polys(th)
    return PolyModel(
        init.structure,
        init.orders,
        data.Ts,
        A=A,
        B=B,
        C=C,
        D=D,
        F=F,
        cov=cov,
        noise_variance=sigma2,
        report={"method": "pem-lm", "loss": V, "N": N, "nfev": nfev_total, "status": int(status), "cov_type": cov_type},
    )


# ---------------------------------------------------------------------------
# initial estimates
def _hannan_rissanen(v, u, na, nb, nc, nk, L=None):
    """Linear regression ``A v = B u + C ê`` with ê from a long ARX/AR fit."""
    N = len(v)
    L = L or int(min(max(20, 3 * (na + nb + nc)), N // 10))
    if u is None:
        Phi, tgt = arx_regressor(v, np.zeros_like(v), L, 0, 1)
    else:
        Phi, tgt = arx_regressor(v, u, L, L, nk)
    th, *_ = np.linalg.lstsq(Phi, tgt, rcond=None)
    ehat = np.zeros(N)
    ehat[N - len(tgt) :] = tgt - Phi @ th
    t0 = max(L, na, nc, nk + nb - 1)
    t = np.arange(t0, N)
    cols = [-v[t - i] for i in range(1, na + 1)]
    if u is not None:
        cols += [u[t - nk - j] for j in range(nb)]
    cols += [ehat[t - i] for i in range(1, nc + 1)]
    th2, *_ = np.linalg.lstsq(np.column_stack(cols), v[t], rcond=None)
    a = np.r_[1.0, th2[:na]]
    b = th2[na : na + (nb if u is not None else 0)]
    c = stabilize(np.r_[1.0, th2[len(th2) - nc :]] if nc else np.r_[1.0])
    return a, b, c


def _steiglitz_mcbride(data: IOData, nb, nf, nk, iters=8):
    y, u = data.y1, data.u1
    m = arx(data, nf, nb, nk)
    F, B = stabilize(m.A), m.B
    for _ in range(iters):
        yf, uf = lfilter([1.0], F, y), lfilter([1.0], F, u)
        m = arx(IOData(yf, uf, data.Ts), nf, nb, nk)
        F_new, B = stabilize(m.A), m.B
        if np.allclose(F_new, F, atol=1e-8):
            F = F_new
            break
        F = F_new
    return B, F


def armax(data: IOData, na: int, nb: int, nc: int, nk: int = 1, **kw) -> PolyModel:
    """ARMAX ``A y = B u + C e`` by PEM (Ljung 1999, §4.2 eq. 4.15, §10.2).

    Initialised by Hannan–Rissanen.  Extra keyword arguments go to :func:`pem`.

    Parameters
    ----------
    data : IOData
        SISO estimation data (detrended).
    na : int
        Order of A.
    nb : int
        Number of B coefficients.
    nc : int
        Order of C (noise numerator).
    nk : int, optional
        Input delay in samples (default 1).
    **kw
        ``maxiter``, ``tol``, ``cov_type`` of :func:`pem`.

    Returns
    -------
    PolyModel
        The PEM estimate returned by :func:`pem` (structure ``'armax'``,
        orders ``(na, nb, nc, nk)``, ``Ts = data.Ts``).

    Raises
    ------
    ValueError
        ``data`` is not single-input single-output.

    Examples
    --------
    >>> rng = np.random.default_rng(2)
    >>> u, e = rng.standard_normal(3000), 0.1 * rng.standard_normal(3000)
    >>> y = lfilter([0, 1.0], [1, -0.7], u) + lfilter([1, 0.5], [1, -0.7], e)
    >>> m = armax(IOData(y, u, 1.0), 1, 1, 1, 1)
    >>> np.round(m.A, 1).tolist(), np.round(m.C, 1).tolist()
    ([1.0, -0.7], [1.0, 0.5])
    """
    a, b, c = _hannan_rissanen(data.y1, data.u1, na, nb, nc, nk)
    init = PolyModel("armax", (na, nb, nc, nk), data.Ts, A=a, B=np.r_[np.zeros(nk), b], C=c)
    return pem(data, init, **kw)


def oe(data: IOData, nb: int, nf: int, nk: int = 1, **kw) -> PolyModel:
    """Output-error model ``y = B/F u + e`` by PEM (Ljung 1999, §4.2 eq. 4.25).

    Initialised by Steiglitz–McBride iterations (Söderström & Stoica 1989, §7.4).

    Parameters
    ----------
    data : IOData
        SISO estimation data (detrended).
    nb : int
        Number of B coefficients.
    nf : int
        Order of F (denominator of the input transfer function).
    nk : int, optional
        Input delay in samples (default 1).
    **kw
        ``maxiter``, ``tol``, ``cov_type`` of :func:`pem`.

    Returns
    -------
    PolyModel
        The PEM estimate returned by :func:`pem` (structure ``'oe'``,
        orders ``(nb, nf, nk)``, ``Ts = data.Ts``).

    Raises
    ------
    ValueError
        ``data`` is not single-input single-output.

    Examples
    --------
    >>> rng = np.random.default_rng(3)
    >>> u = rng.standard_normal(2000)
    >>> y = lfilter([0, 0, 0.4, 0.2], [1, -1.2, 0.5], u) + 0.1 * rng.standard_normal(2000)
    >>> m = oe(IOData(y, u, 1.0), nb=2, nf=2, nk=2)
    >>> np.round(m.F, 1).tolist()
    [1.0, -1.2, 0.5]
    """
    B, F = _steiglitz_mcbride(data, nb, nf, nk)
    init = PolyModel("oe", (nb, nf, nk), data.Ts, B=B, F=F)
    return pem(data, init, **kw)


def bj(data: IOData, nb: int, nc: int, nd: int, nf: int, nk: int = 1, **kw) -> PolyModel:
    """Box–Jenkins model ``y = B/F u + C/D e`` by PEM (Ljung 1999, §4.2 eq. 4.31).

    Initialised by an OE fit for ``B/F`` and a Hannan–Rissanen ARMA(nd, nc)
    fit of its output error for ``C/D``.

    Parameters
    ----------
    data : IOData
        SISO estimation data (detrended).
    nb : int
        Number of B coefficients.
    nc : int
        Order of C (noise numerator).
    nd : int
        Order of D (noise denominator).
    nf : int
        Order of F (input denominator).
    nk : int, optional
        Input delay in samples (default 1).
    **kw
        ``maxiter``, ``tol``, ``cov_type`` of the final :func:`pem` run (the
        initial OE fit uses ``maxiter=30`` and the other defaults).

    Returns
    -------
    PolyModel
        The PEM estimate returned by :func:`pem` (structure ``'bj'``,
        orders ``(nb, nc, nd, nf, nk)``, ``Ts = data.Ts``).

    Raises
    ------
    ValueError
        ``data`` is not single-input single-output.

    Examples
    --------
    >>> rng = np.random.default_rng(4)
    >>> u, e = rng.standard_normal(3000), 0.1 * rng.standard_normal(3000)
    >>> y = lfilter([0, 0.5], [1, -0.8], u) + lfilter([1.0], [1, -0.9], e)
    >>> m = bj(IOData(y, u, 1.0), 1, 0, 1, 1, 1)
    >>> np.round(m.F, 1).tolist(), np.round(m.D, 1).tolist()
    ([1.0, -0.8], [1.0, -0.9])
    """
    m0 = oe(data, nb, nf, nk, maxiter=30)
    v = data.y1 - m0.simulate(data.u1)
    dpoly, _, c = _hannan_rissanen(v, None, nd, 0, nc, 1)
    init = PolyModel("bj", (nb, nc, nd, nf, nk), data.Ts, B=m0.B, F=m0.F, C=c, D=stabilize(dpoly))
    return pem(data, init, **kw)
