"""Small, dependency-light statistics used by the experiment analyses and the report.

Everything here is a pure function of plain numbers or arrays. Conventions:

* Binomial success rates carry a Wilson score interval (Wilson 1927), which,
  unlike the normal ("Wald") interval, stays inside [0, 1] and behaves at
  k = 0 and k = n, the usual case on a bench that succeeds in 100 % of trials.
* Quantiles use numpy's default method (``method="linear"``, Hyndman & Fan
  1996 definition 7: linear interpolation between the order statistics at
  ``(n - 1) q``), the same as ``pandas.Series.quantile``. NaNs are dropped
  before computing; an empty sample gives NaN.
* Results meant for ``results.json`` pass through :func:`json_safe`, which
  turns NaN/inf into ``None`` (JSON ``null``) and numpy scalars into Python ones.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from scipy.special import ndtri

__all__ = [
    "wilson_interval",
    "success_rates_differ",
    "quantile",
    "summary",
    "empirical_cdf",
    "json_safe",
]


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion.

    Parameters
    ----------
    k : int
        Number of successes, ``0 <= k <= n``.
    n : int
        Number of trials, ``n >= 0``.
    confidence : float, optional
        Two-sided confidence level in (0, 1), default 0.95.

    Returns
    -------
    (lo, hi) : tuple of float
        Interval bounds, ``0 <= lo <= k/n <= hi <= 1``. With ``n = 0`` nothing is
        known and the interval is ``(0.0, 1.0)``.

    Notes
    -----
    With :math:`\\hat p = k/n` and :math:`z` the standard normal quantile at
    :math:`1 - (1 - c)/2`, the interval is (Wilson 1927)

    .. math::

        \\frac{\\hat p + z^2/(2n) \\pm z\\sqrt{\\hat p(1-\\hat p)/n + z^2/(4n^2)}}
             {1 + z^2/n}.

    At ``k = 0`` the lower bound is exactly 0 and at ``k = n`` the upper bound is
    exactly 1 (the closed form gives these up to rounding; they are set exactly).

    References
    ----------
    E. B. Wilson, "Probable inference, the law of succession, and statistical
    inference", J. Am. Stat. Assoc. 22 (158), 209-212, 1927.
    A. Agresti and B. A. Coull, "Approximate is better than 'exact' for interval
    estimation of binomial proportions", Am. Stat. 52 (2), 119-126, 1998.

    Examples
    --------
    >>> lo, hi = wilson_interval(9, 10)
    >>> round(lo, 4), round(hi, 4)
    (0.5958, 0.9821)
    """
    k = int(k)
    n = int(n)
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if n == 0:
        return (0.0, 1.0)
    z = float(ndtri(1.0 - (1.0 - confidence) / 2.0))  # the standard normal quantile
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2.0 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, min(p, centre - half))
    hi = 1.0 if k == n else min(1.0, max(p, centre + half))
    return (lo, hi)


def success_rates_differ(k1: int, n1: int, k2: int, n2: int, confidence: float = 0.95) -> bool:
    """Whether two success rates differ, judged by non-overlapping Wilson intervals.

    Parameters
    ----------
    k1, n1 : int
        Successes and trials of the first run.
    k2, n2 : int
        Successes and trials of the second run.
    confidence : float, optional
        Confidence level of each interval, default 0.95.

    Returns
    -------
    bool
        True if the two Wilson intervals (:func:`wilson_interval`) do not overlap.

    Notes
    -----
    Non-overlap of two 95 % intervals is a conservative test (its false-positive
    rate is well below 5 %; Schenker & Gentleman 2001): "differ" is trustworthy,
    "do not differ" may hide a real but small difference. A run with no trials
    has the interval [0, 1] and never differs from anything.

    References
    ----------
    N. Schenker and J. F. Gentleman, "On judging the significance of differences
    by examining the overlap between confidence intervals", Am. Stat. 55 (3),
    182-186, 2001.
    """
    lo1, hi1 = wilson_interval(k1, n1, confidence)
    lo2, hi2 = wilson_interval(k2, n2, confidence)
    return hi1 < lo2 or hi2 < lo1


def _finite(values: Iterable[float] | np.ndarray) -> np.ndarray:
    a = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=float).ravel()
    return a[~np.isnan(a)]


def quantile(values: Sequence[float] | np.ndarray, q: float) -> float:
    """Sample quantile with numpy's default linear interpolation, NaNs dropped.

    Parameters
    ----------
    values : array_like
        Sample; NaNs are ignored.
    q : float
        Probability in [0, 1] (0.5 median, 0.9 p90, 0.95 p95).

    Returns
    -------
    float
        ``numpy.quantile(values, q, method="linear")`` (Hyndman & Fan 1996,
        definition 7), or NaN for an empty sample.

    References
    ----------
    R. J. Hyndman and Y. Fan, "Sample quantiles in statistical packages",
    Am. Stat. 50 (4), 361-365, 1996.
    """
    a = _finite(values)
    if a.size == 0:
        return float("nan")
    return float(np.quantile(a, q, method="linear"))


def summary(
    values: Sequence[float] | np.ndarray, stats: Sequence[str] = ("n", "mean", "median", "p90", "p95", "max")
) -> dict[str, float]:
    """Named summary statistics of a sample (NaNs dropped).

    Parameters
    ----------
    values : array_like
        Sample.
    stats : sequence of str
        Any of ``n``, ``mean``, ``median``, ``p90``, ``p95``, ``min``, ``max``,
        ``std`` (sample standard deviation, ``ddof=1``).

    Returns
    -------
    dict
        ``name -> value``; NaN where the sample is too small (``n`` is an int).
        Percentiles follow :func:`quantile` (numpy default linear method).
    """
    a = _finite(values)
    out: dict[str, float] = {}
    for s in stats:
        if s == "n":
            out[s] = int(a.size)
        elif a.size == 0:
            out[s] = float("nan")
        elif s == "mean":
            out[s] = float(np.mean(a))
        elif s == "median":
            out[s] = quantile(a, 0.5)
        elif s.startswith("p") and s[1:].isdigit():
            out[s] = quantile(a, int(s[1:]) / 100.0)
        elif s == "min":
            out[s] = float(np.min(a))
        elif s == "max":
            out[s] = float(np.max(a))
        elif s == "std":
            out[s] = float(np.std(a, ddof=1)) if a.size > 1 else float("nan")
        else:
            raise ValueError(f"unknown statistic {s!r}")
    return out


def empirical_cdf(values: Sequence[float] | np.ndarray, n_total: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Empirical distribution function as step points.

    Parameters
    ----------
    values : array_like
        Observed values; NaN and +inf count as "never happened" (they are not
        plotted but stay in the denominator).
    n_total : int, optional
        Denominator; defaults to ``len(values)`` including NaN/inf.

    Returns
    -------
    x, F : ndarray
        Sorted finite values and ``F[i] = (i + 1) / n_total``, so the curve
        plateaus at the fraction of observations that happened at all.
    """
    a = np.asarray(values, dtype=float).ravel()
    n = a.size if n_total is None else int(n_total)
    x = np.sort(a[np.isfinite(a)])
    if n == 0:
        return x, np.zeros(0)
    return x, np.arange(1, x.size + 1) / n


def json_safe(obj: Any) -> Any:
    """Recursively convert to JSON-ready Python: numpy -> builtin, NaN/inf -> None.

    Tuples become lists and mapping keys become strings.

    Parameters
    ----------
    obj : Any
        Nested mappings, lists, tuples, numpy arrays and scalars; other objects are returned unchanged.

    Returns
    -------
    Any
        The converted object.
    """
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [json_safe(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj
