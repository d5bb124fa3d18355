"""The linear-regression ARX estimator (Ljung 1999, §7.3).

The ARX least-squares estimator uses only samples ``t >= max(na, nk+nb-1)`` for
which the whole regressor is measured (no assumption on the past), as MATLAB
``arx``. The model class is :class:`benchctl.models.polynomial.PolyModel`.
"""

from __future__ import annotations

import numpy as np

from benchctl.models.polynomial import PolyModel

from .data import IOData

__all__ = ["arx", "arx_regressor"]


def arx_regressor(y, u, na: int, nb: int, nk: int):
    """Regressor matrix ``Φ`` and target for ARX least squares.

    Row for time ``t`` is ``[-y(t-1) .. -y(t-na), u(t-nk) .. u(t-nk-nb+1)]``;
    rows start at ``t0 = max(na, nk+nb-1)`` so no unmeasured sample is used
    (Ljung 1999, §7.3, eq. 7.32).

    Parameters
    ----------
    y : array_like, shape (N,)
        Output samples (flattened).
    u : array_like, shape (N,)
        Input samples (flattened), same length as ``y``.
    na : int
        Number of past outputs (order of A).
    nb : int
        Number of input coefficients (order of B).
    nk : int
        Input delay in samples (``nk = 0``: direct feedthrough).

    Returns
    -------
    Phi : ndarray, shape (N - t0, na + nb)
        Regressor rows for ``t = t0 .. N-1``.
    target : ndarray, shape (N - t0,)
        ``y(t)`` for the same ``t``.
    """
    y = np.asarray(y, dtype=float).ravel()
    u = np.asarray(u, dtype=float).ravel()
    N = len(y)
    t0 = max(na, nk + nb - 1, 0)
    t = np.arange(t0, N)
    cols = [-y[t - i] for i in range(1, na + 1)] + [u[t - nk - j] for j in range(nb)]
    Phi = np.column_stack(cols) if cols else np.zeros((len(t), 0))
    return Phi, y[t]


def arx(data: IOData, na: int, nb: int, nk: int = 1) -> PolyModel:
    """ARX model by linear least squares (Ljung 1999, §7.3; Söderström & Stoica 1989, §4).

    Solves ``min_θ Σ (y(t) - φ(t)ᵀθ)²`` with :func:`numpy.linalg.lstsq` on the
    regressor of :func:`arx_regressor`.  Covariance ``σ²(ΦᵀΦ)⁻¹`` with
    ``σ² = ε'ε/(N₀ - d)``; ``noise_variance`` is that σ², ``report['loss']``
    is ``V = ε'ε/N₀``.

    Parameters
    ----------
    data : IOData
        SISO estimation data (usually detrended).
    na : int
        Order of A (number of past outputs).
    nb : int
        Order of B (number of input coefficients).
    nk : int, optional
        Input delay in samples (default 1: no direct feedthrough).

    Returns
    -------
    PolyModel
        ARX model with orders ``(na, nb, nk)`` and ``data.Ts``; ``cov`` is the
        parameter covariance, ``noise_variance`` σ², ``report`` holds
        ``method``, ``loss`` (V) and ``N`` (N₀, the number of regression rows).

    Raises
    ------
    ValueError
        ``data`` is not single-input single-output.

    Examples
    --------
    >>> from scipy.signal import lfilter
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(2000)
    >>> y = lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + 0.01 * rng.standard_normal(2000)
    >>> m = arx(IOData(y, u, Ts=0.002), na=2, nb=2, nk=1)
    >>> np.round(m.A, 2).tolist(), np.round(m.B, 2).tolist()
    ([1.0, -1.5, 0.7], [0.0, 1.0, 0.5])
    """
    if not data.is_siso():
        raise ValueError("polynomial models are SISO; select one channel")
    na, nb, nk = int(na), int(nb), int(nk)
    Phi, target = arx_regressor(data.y1, data.u1, na, nb, nk)
    theta, *_ = np.linalg.lstsq(Phi, target, rcond=None)
    eps = target - Phi @ theta
    N0, d = len(target), len(theta)
    V = float(eps @ eps / N0)
    sigma2 = float(eps @ eps / max(N0 - d, 1))
    cov = sigma2 * np.linalg.pinv(Phi.T @ Phi)
    m = PolyModel.from_theta(
        "arx",
        (na, nb, nk),
        data.Ts,
        theta,
        cov=cov,
        noise_variance=sigma2,
        report={"method": "arx-lstsq", "loss": V, "N": N0},
    )
    return m
