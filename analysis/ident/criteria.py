"""Information criteria and order scans (MATLAB ``aic``, ``fpe``, ``arxstruc``).

With ``V = det(1/N Σ ε εᵀ)`` the loss of the one-step prediction errors,
``d`` free parameters and ``N`` samples (Ljung 1999, §16.4, eqs. 16.33, 16.42;
MATLAB ``aic`` documentation)::

    raw AIC  = N log V + 2d + N (ny (log 2π + 1))      (MATLAB 'aic', default)
    nAIC     = log V + 2d/N                             (MATLAB 'nAIC')
    AICc     = raw AIC + 2d(d+1)/(N-d-1)
    BIC      = N log V + d log N + N (ny (log 2π + 1))
    FPE      = V (1 + d/N) / (1 - d/N)                  (Akaike's final prediction error)

The constant ``N ny (log 2π + 1)`` (Gaussian likelihood) does not change
rankings; it is included to match MATLAB numbers.
"""

from __future__ import annotations

import itertools
from typing import Dict, Iterable, Optional

import numpy as np
import pandas as pd

from .compare import fit_percent
from .data import IOData

__all__ = ["loss", "aic", "fpe", "bic", "order_scan"]


def loss(model, data: Optional[IOData] = None) -> tuple:
    """``(V, N)``: determinant of the residual covariance and sample count.

    Without ``data`` the estimation loss in ``model.report['loss']`` is used.

    Parameters
    ----------
    model : IdModel
        Identified model; without ``data`` its ``report`` must hold ``loss``
        and ``N``.
    data : IOData, optional
        Data on which the one-step prediction errors (zero initial
        conditions, :meth:`predict` with ``k=1``) are computed; default: use
        the estimation loss stored in the model.

    Returns
    -------
    V : float
        ``det(1/N Σ ε εᵀ)`` (for one output the mean squared prediction error).
    N : int
        Number of samples ``V`` is averaged over.
    """
    if data is None:
        return float(model.report["loss"]), int(model.report["N"])
    y = data.y1 if data.ny == 1 else data.y
    eps = np.asarray(y) - np.asarray(model.predict(y, data.u, 1))
    eps = eps.reshape(data.N, -1)
    return float(np.linalg.det(eps.T @ eps / data.N)), data.N


def aic(model, data: Optional[IOData] = None, kind: str = "aic") -> float:
    """Akaike information criterion (``kind`` in 'aic', 'naic', 'aicc', 'bic').

    Parameters
    ----------
    model : IdModel
        Identified model (``n_params`` is ``d``).
    data : IOData, optional
        Data for the loss, see :func:`loss`; default: the estimation loss in
        ``model.report``.
    kind : {'aic', 'naic', 'aicc', 'bic'}, optional
        Criterion as in the module docstring (case-insensitive); default raw
        ``'aic'``.

    Returns
    -------
    float
        The criterion value (smaller is better).

    Raises
    ------
    ValueError
        Unknown ``kind``.

    Examples
    --------
    >>> from benchctl.models.polynomial import PolyModel
    >>> m = PolyModel("arx", (1, 1, 1), 1.0, A=[1, -0.5], B=[0, 1], report={"loss": 1.0, "N": 100})
    >>> round(aic(m, kind="naic"), 6)
    0.04
    """
    V, N = loss(model, data)
    d = model.n_params
    ny = 1 if np.ndim(model.noise_variance) == 0 else np.shape(model.noise_variance)[0]
    const = N * ny * (np.log(2 * np.pi) + 1)
    kind = kind.lower()
    if kind == "aic":
        return float(N * np.log(V) + 2 * d + const)
    if kind == "naic":
        return float(np.log(V) + 2.0 * d / N)
    if kind == "aicc":
        return float(N * np.log(V) + 2 * d + const + 2.0 * d * (d + 1) / (N - d - 1))
    if kind == "bic":
        return float(N * np.log(V) + d * np.log(N) + const)
    raise ValueError("kind must be 'aic', 'naic', 'aicc' or 'bic'")


def bic(model, data: Optional[IOData] = None) -> float:
    """Bayesian (Schwarz) information criterion, see :func:`aic`.

    Parameters
    ----------
    model : IdModel
        Identified model.
    data : IOData, optional
        Data for the loss, see :func:`loss`; default: the estimation loss.

    Returns
    -------
    float
        ``N log V + d log N + N ny (log 2π + 1)``.
    """
    return aic(model, data, "bic")


def fpe(model, data: Optional[IOData] = None) -> float:
    """Akaike's final prediction error ``V (1 + d/N)/(1 - d/N)``.

    Parameters
    ----------
    model : IdModel
        Identified model (``n_params`` is ``d``).
    data : IOData, optional
        Data for the loss, see :func:`loss`; default: the estimation loss.

    Returns
    -------
    float
        FPE, in the squared unit of the output.
    """
    V, N = loss(model, data)
    d = model.n_params
    return float(V * (1 + d / N) / (1 - d / N))


def order_scan(
    data: IOData, structure: str, ranges: Dict[str, Iterable[int]], validation: Optional[IOData] = None, **kw
) -> pd.DataFrame:
    """Estimate every order combination and tabulate criteria (MATLAB ``arxstruc``
    / ``selstruc`` generalised to all structures).

    Parameters
    ----------
    data : IOData
        Estimation data.
    structure : str
        'arx', 'armax', 'oe', 'bj' or 'n4sid'.
    ranges : dict
        Order name → iterable, names as in the MATLAB order vector
        (e.g. ``{'na': range(1, 4), 'nb': [2], 'nk': [1]}``; ``{'nx': ...}``
        for n4sid).  Missing names are an error.
    validation : IOData, optional
        If given, loss and fit % are also computed on it (cross-validation,
        Ljung 1999 §16.4).
    **kw
        Passed to :func:`analysis.ident.estimate.estimate` for every model.

    Returns
    -------
    pandas.DataFrame
        One row per model: orders, ``n_params``, ``loss``, ``aic``, ``naic``,
        ``bic``, ``fpe``, ``fit_1step_pct``, ``fit_sim_pct`` (estimation data)
        and ``val_loss``, ``val_fit_sim_pct`` when ``validation`` is given;
        sorted by ``aic``. A combination whose estimation raised
        ``ValueError`` or ``LinAlgError`` gives a row with its orders and an
        ``error`` message instead.

    Raises
    ------
    ValueError
        ``ranges`` lacks an order name of ``structure``.

    Examples
    --------
    >>> from scipy.signal import lfilter
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(2000)
    >>> y = lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + 0.1 * rng.standard_normal(2000)
    >>> df = order_scan(IOData(y, u, 1.0), "arx", {"na": [1, 2, 3], "nb": [2], "nk": [1]})
    >>> int(df.iloc[0]["na"]) in (2, 3), len(df)
    (True, 3)
    """
    from .estimate import ORDER_NAMES, estimate

    names = ORDER_NAMES[structure.lower()]
    missing = [n for n in names if n not in ranges]
    if missing:
        raise ValueError(f"ranges lacks {missing}")
    rows = []
    for combo in itertools.product(*[list(ranges[n]) for n in names]):
        try:
            m = estimate(data, structure, combo, **kw)
        except (ValueError, np.linalg.LinAlgError) as exc:
            rows.append({**dict(zip(names, combo)), "error": str(exc)})
            continue
        y = data.y1
        row = {**dict(zip(names, combo)), "n_params": m.n_params}
        row["loss"], _ = loss(m, data)
        row.update(
            aic=aic(m, data),
            naic=aic(m, data, "naic"),
            bic=bic(m, data),
            fpe=fpe(m, data),
            fit_1step_pct=fit_percent(y, m.predict(y, data.u, 1)),
            fit_sim_pct=fit_percent(y, m.simulate(data.u)),
        )
        if validation is not None:
            row["val_loss"], _ = loss(m, validation)
            row["val_fit_sim_pct"] = fit_percent(validation.y1, m.simulate(validation.u))
        rows.append(row)
    df = pd.DataFrame(rows)
    if "aic" in df:
        df = df.sort_values("aic", kind="stable").reset_index(drop=True)
    return df
