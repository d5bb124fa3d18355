"""Subspace identification (N4SID / MOESP), Van Overschee & De Moor 1996.

Algorithm (Van Overschee & De Moor 1996, §4.3 "robust combined" variant,
Fig. 4.8; Ljung 1999 §10.6):

1. Block-Hankel matrices of past/future inputs and outputs with ``i`` block
   rows: ``U_p, U_f, Y_p, Y_f``, ``W_p = [U_p; Y_p]``.
2. Oblique projection ``O_i = Y_f /_{U_f} W_p`` (least squares of ``Y_f`` on
   ``[W_p; U_f]``, keep the ``W_p`` part) — Theorem 2 (VODM 1996, §2.3).
3. Weighted SVD ``W1 O_i W2 = U S Vᵀ``; N4SID: ``W2 = I``, MOESP: ``W2 = Π_{U_f⊥}``
   (VODM 1996, §4.3.1, Table 4.1).  The order ``nx`` is the number of
   retained singular values (``report['singular_values']`` helps choosing it).
4. ``Γ_i = U_1 S_1^{1/2}``; ``C`` = first block row, ``A`` from the shift
   invariance ``Γ̲ A = Γ̄`` (least squares).
5. ``B, D`` (and ``x0``) by linear least squares on the simulated output
   ``y(t) = C A^t x0 + Σ C A^{t-1-τ} B u(τ) + D u(t)`` — unbiased for open-loop
   data whatever the noise colour.
6. Kalman gain: state sequences ``X_i = Γ_i^† O_i``, ``X_{i+1} = Γ_{i-1}^† O_{i+1}``,
   residual covariances ``[Q S; Sᵀ R]`` of ``[X_{i+1}; Y_i] - [A B; C D][X_i; U_i]``,
   then the filter Riccati equation (VODM 1996, §4.3.2, eq. 4.27).
"""

from __future__ import annotations

import warnings
from typing import Optional

import numpy as np
from scipy import linalg

from .data import IOData
from benchctl.models.lti import ss_simulate
from benchctl.models.statespace import SSModel

__all__ = ["n4sid", "block_hankel"]


def block_hankel(x: np.ndarray, start: int, rows: int, cols: int) -> np.ndarray:
    """Block-Hankel matrix with ``rows`` block rows of ``x[start + r + c]``.

    ``x`` is ``(N, channels)``; the result is ``(rows*channels, cols)``.

    Parameters
    ----------
    x : ndarray, shape (N, channels)
        Signal samples, one column per channel.
    start : int
        Sample index of the top-left block.
    rows : int
        Number of block rows.
    cols : int
        Number of columns; ``start + rows - 1 + cols <= N`` is needed for
        full blocks.

    Returns
    -------
    ndarray, shape (rows*channels, cols)
        Block row ``r`` holds ``x[start + r : start + r + cols].T``.
    """
    return np.vstack([x[start + r : start + r + cols].T for r in range(rows)])


def _oblique(Yf, Wp, Uf):
    """``Yf /_{Uf} Wp`` via least squares of Yf on [Wp; Uf]."""
    Z = np.vstack([Wp, Uf])
    Th, *_ = np.linalg.lstsq(Z.T, Yf.T, rcond=None)
    Lw = Th[: Wp.shape[0]].T
    return Lw @ Wp


def _perp(M, Uf):
    """``M Π_{Uf⊥}`` without forming the j×j projector."""
    if Uf.shape[0] == 0:
        return M
    X, *_ = np.linalg.lstsq(Uf.T, M.T, rcond=None)
    return M - (Uf.T @ X).T


def n4sid(
    data: IOData,
    nx: int,
    horizon: Optional[int] = None,
    feedthrough: bool = False,
    weighting: str = "moesp",
    estimate_x0: bool = True,
) -> SSModel:
    """Subspace state-space estimate of order ``nx`` (MATLAB ``n4sid``).

    Parameters
    ----------
    data : IOData
        Estimation data (detrended); MIMO allowed.
    nx : int
        State dimension.
    horizon : int, optional
        Number of block rows ``i`` (past = future horizon); default
        ``max(10, 2*nx + 2)``.
    feedthrough : bool
        Estimate ``D`` (default False: ``D = 0`` as MATLAB's default).
    weighting : {'moesp', 'n4sid'}
        Column weighting ``W2`` of the SVD.
    estimate_x0 : bool
        Estimate the initial state jointly with B, D (stored in ``model.x0``;
        :meth:`SSModel.simulate` still starts from zero unless given ``x0``).

    Returns
    -------
    SSModel
        ``A, B, C, D, K``; ``noise_variance`` is the mean square one-step
        prediction error on the estimation data.

    Raises
    ------
    ValueError
        ``horizon`` does not exceed ``nx / ny``, the data are too short for
        the horizon, or ``weighting`` is unknown.

    Warns
    -----
    RuntimeWarning
        The Kalman gain could not be computed or gave an unstable predictor;
        ``K`` is set to zero.

    Examples
    --------
    >>> from scipy.signal import lfilter
    >>> rng = np.random.default_rng(5)
    >>> u = rng.standard_normal(3000)
    >>> y = lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + 0.05 * rng.standard_normal(3000)
    >>> m = n4sid(IOData(y, u, 1.0), 2)
    >>> np.round(np.sort_complex(m.pole()), 2).tolist()
    [(0.75-0.37j), (0.75+0.37j)]
    """
    y, u = data.y, data.u
    N, l = y.shape
    m = u.shape[1]
    n = int(nx)
    i = int(horizon) if horizon else max(10, 2 * n + 2)
    if i <= n // l:
        raise ValueError("horizon must exceed nx / ny")
    j = N - 2 * i + 1
    if j < 2 * i * (m + l):
        raise ValueError("not enough data for this horizon")
    Up, Uf = block_hankel(u, 0, i, j), block_hankel(u, i, i, j)
    Yp, Yf = block_hankel(y, 0, i, j), block_hankel(y, i, i, j)
    Wp = np.vstack([Up, Yp])
    Oi = _oblique(Yf, Wp, Uf)
    if weighting == "moesp":
        M = _perp(Oi, Uf)
    elif weighting == "n4sid":
        M = Oi
    else:
        raise ValueError("weighting must be 'moesp' or 'n4sid'")
    U_, s, _ = np.linalg.svd(M, full_matrices=False)
    Gam = U_[:, :n] * np.sqrt(s[:n])
    C = Gam[:l]
    A = np.linalg.lstsq(Gam[:-l], Gam[l:], rcond=None)[0]

    # --- B, D, x0 by linear regression on the simulated output ------------
    cols, Z = [], np.zeros((n, m))
    for p in range(n):
        for q in range(m):
            E = Z.copy()
            E[p, q] = 1.0
            cols.append(ss_simulate(A, E, C, np.zeros((l, m)), u).ravel())
    if feedthrough:
        for r in range(l):
            for q in range(m):
                col = np.zeros((N, l))
                col[:, r] = u[:, q]
                cols.append(col.ravel())
    if estimate_x0:
        Ct = np.empty((N, l, n))
        Ak = np.eye(n)
        for t in range(N):
            Ct[t] = C @ Ak
            Ak = A @ Ak
            if not np.all(np.isfinite(Ak)):
                Ak = np.nan_to_num(Ak)
        for p in range(n):
            cols.append(Ct[:, :, p].ravel())
    Phi = np.column_stack(cols)
    th = np.linalg.lstsq(Phi, y.ravel(), rcond=None)[0]
    B = th[: n * m].reshape(n, m)
    k0 = n * m
    D = np.zeros((l, m))
    if feedthrough:
        D = th[k0 : k0 + l * m].reshape(l, m)
        k0 += l * m
    x0 = th[k0 : k0 + n] if estimate_x0 else None

    # --- Kalman gain from the state sequences ------------------------------
    K = np.zeros((n, l))
    try:
        Gi = Gam
        Xi = np.linalg.pinv(Gi) @ Oi
        Wp1 = np.vstack([block_hankel(u, 0, i + 1, j), block_hankel(y, 0, i + 1, j)])
        Oi1 = _oblique(block_hankel(y, i + 1, i - 1, j), Wp1, block_hankel(u, i + 1, i - 1, j))
        Xi1 = np.linalg.pinv(Gam[:-l]) @ Oi1
        Uii, Yii = block_hankel(u, i, 1, j), block_hankel(y, i, 1, j)
        Wres = Xi1 - A @ Xi - B @ Uii
        Vres = Yii - C @ Xi - D @ Uii
        Q, S, R = Wres @ Wres.T / j, Wres @ Vres.T / j, Vres @ Vres.T / j
        Pm = linalg.solve_discrete_are(A.T, C.T, Q, R, s=S)
        K = (A @ Pm @ C.T + S) @ np.linalg.inv(C @ Pm @ C.T + R)
        if np.max(np.abs(np.linalg.eigvals(A - K @ C))) >= 1:
            raise np.linalg.LinAlgError("unstable predictor")
    except (np.linalg.LinAlgError, ValueError) as exc:
        warnings.warn(f"n4sid: Kalman gain set to zero ({exc})", RuntimeWarning)
        K = np.zeros((n, l))

    model = SSModel(
        A,
        B,
        C,
        D,
        K,
        Ts=data.Ts,
        x0=x0,
        feedthrough=feedthrough,
        report={"method": f"n4sid-{weighting}", "horizon": i, "singular_values": s.tolist(), "N": N},
    )
    eps = y - np.atleast_2d(model.predict(y, u, 1)).reshape(N, l)
    lam = eps.T @ eps / N
    model.noise_variance = float(lam[0, 0]) if l == 1 else lam
    model.report["loss"] = float(np.linalg.det(lam))
    return model
