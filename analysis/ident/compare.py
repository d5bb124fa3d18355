"""Model validation by simulation and prediction (MATLAB ``compare``).

Fit is the normalised root-mean-square error measure of MATLAB ``compare``
(Ljung 1999, §16.4 cross-validation)::

    fit = 100 · (1 - ‖y - ŷ‖ / ‖y - mean(y)‖)   [%]

Initial conditions: ``initial='estimate'`` (default, as MATLAB
``compareOptions('InitialCondition','e')``) fits the initial state of the
innovations form by least squares on the free response, which matters for
integrating plants (an angle output starting away from zero);
``initial='zero'`` starts from rest.  ``skip`` samples at the start may be
excluded from the fit to discount the initial transient.
"""

from __future__ import annotations

from typing import Dict, Sequence

import numpy as np

from .data import IOData
from benchctl.models.lti import _as2d

__all__ = ["fit_percent", "compare", "predict_ic"]


def predict_ic(model, y, u, k=np.inf, initial: str = "estimate"):
    """Simulation (``k = inf``) or k-step prediction with zero or estimated
    initial state.

    The output is affine in the initial state ``x0`` of the innovations form:
    ``ŷ = ŷ_0 + C M_t x0`` with ``M_t = A^t`` (simulation) or
    ``M_t = A^{k-1} (A-KC)^{t-k+1}`` (k-step predictor, ``t ≥ k-1``);
    ``x0`` is the least-squares fit of ``y - ŷ_0``.

    Parameters
    ----------
    model : IdModel
        Model with ``simulate``, ``predict`` and ``ss_data`` (innovations form
        ``A, B, C, D, K``).
    y : array_like, shape (N,) or (N, ny)
        Measured output.
    u : array_like, shape (N,) or (N, nu)
        Input.
    k : int or float, optional
        Prediction horizon in samples; ``numpy.inf`` (default) means pure
        simulation.
    initial : {'estimate', 'zero'}, optional
        ``'estimate'`` (default) fits ``x0`` by least squares; ``'zero'``
        starts from rest.

    Returns
    -------
    yhat : ndarray
        Simulated or k-step predicted output, shape (N,) for one output,
        else (N, ny).
    x0 : ndarray
        Estimated (or zero) initial state. Zero as well for a model without
        states, or when the free response overflows (unstable model).

    Raises
    ------
    ValueError
        ``initial`` is neither ``'estimate'`` nor ``'zero'`` (for a model with
        states).
    """
    y2 = _as2d(y)
    base = model.simulate(u) if np.isinf(k) else model.predict(y, u, int(k))
    A, B, C, D, K = model.ss_data()
    n = A.shape[0]
    if initial == "zero" or n == 0:
        return base, np.zeros(n)
    if initial != "estimate":
        raise ValueError("initial must be 'estimate' or 'zero'")
    N, ny = y2.shape
    Acl = A if np.isinf(k) else A - K @ C
    kk = 1 if np.isinf(k) else int(k)
    Ak1 = np.linalg.matrix_power(A, kk - 1)
    Phi = np.empty((N, ny, n))
    Mpre, Mcl = np.eye(n), np.eye(n)
    with np.errstate(all="ignore"):
        for t in range(N):
            if t < kk - 1:
                Phi[t] = C @ Mpre
                Mpre = A @ Mpre
            else:
                Phi[t] = C @ Ak1 @ Mcl
                Mcl = Acl @ Mcl
    if not np.all(np.isfinite(Phi)):
        return base, np.zeros(n)
    Phi = Phi.reshape(N * ny, n)
    r = (y2 - _as2d(base)).ravel()
    x0 = np.linalg.lstsq(Phi, r, rcond=None)[0]
    yhat = _as2d(base) + (Phi @ x0).reshape(N, ny)
    return (yhat[:, 0] if ny == 1 else yhat), x0


def fit_percent(y, yhat) -> float:
    """NRMSE fit in percent, ``100 (1 - ‖y - ŷ‖₂ / ‖y - ȳ‖₂)``.

    Parameters
    ----------
    y : array_like
        Measured output (flattened).
    yhat : array_like
        Model output, same number of samples.

    Returns
    -------
    float
        Fit in %: 100 for a perfect match, 0 for the mean of ``y``, negative
        when worse than the mean; NaN when ``y`` is constant.

    Examples
    --------
    >>> round(fit_percent([1.0, 2.0, 3.0], [1.0, 2.0, 4.0]), 6)   # 100 (1 - 1/sqrt(2))
    29.289322
    """
    y = np.asarray(y, dtype=float).ravel()
    yhat = np.asarray(yhat, dtype=float).ravel()
    den = np.linalg.norm(y - y.mean())
    if den == 0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den))


def compare(model, data: IOData, k: Sequence = (np.inf, 1), skip: int = 0, initial: str = "estimate") -> Dict:
    """Simulated / predicted output and fit % on ``data``.

    Parameters
    ----------
    model : IdModel
        Model to validate.
    data : IOData
        Validation data (ideally not the estimation data).
    k : sequence
        Prediction horizons; ``numpy.inf`` = simulation.
    skip : int
        Samples excluded from the fit (initial transient).
    initial : {'estimate', 'zero'}
        Initial state handling (see :func:`predict_ic`).

    Returns
    -------
    dict
        ``fit_sim_pct``, ``fit_1step_pct`` (when in ``k``), ``fit_pct`` mapping
        each horizon to its fit, ``yhat`` mapping horizon to the prediction and
        ``x0`` mapping horizon to the initial state used.

    Examples
    --------
    >>> from benchctl.models.polynomial import PolyModel
    >>> m = PolyModel("arx", (1, 1, 1), 1.0, A=[1, -0.5], B=[0, 1.0])
    >>> u = np.r_[1.0, np.zeros(9)]; y = m.simulate(u)
    >>> round(compare(m, IOData(y, u, 1.0))["fit_sim_pct"], 6)
    100.0
    """
    y = data.y1 if data.ny == 1 else data.y
    u = data.u
    yhat, fits, x0s = {}, {}, {}
    for kk in k:
        p, x0s[kk] = predict_ic(model, y, u, kk, initial)
        yhat[kk] = p
        fits[kk] = fit_percent(np.asarray(y)[skip:], np.asarray(p)[skip:])
    out = {"fit_pct": fits, "yhat": yhat, "x0": x0s}
    if np.inf in fits:
        out["fit_sim_pct"] = fits[np.inf]
    if 1 in fits:
        out["fit_1step_pct"] = fits[1]
    return out
