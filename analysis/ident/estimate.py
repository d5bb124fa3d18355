"""Dispatch by structure name (``estimate(data, 'oe', (nb, nf, nk))``)."""

from __future__ import annotations

from typing import Sequence

from .data import IOData
from benchctl.models.lti import IdModel
from .pem import armax, bj, oe
from benchctl.models.polynomial import STRUCTURES

from .arx_ls import arx
from .subspace import n4sid

__all__ = ["estimate", "ORDER_NAMES"]

#: MATLAB order-vector names per structure
ORDER_NAMES = {**STRUCTURES, "n4sid": ("nx",)}
_FUN = {"arx": arx, "armax": armax, "oe": oe, "bj": bj, "n4sid": n4sid}


def estimate(data: IOData, structure: str, orders: Sequence[int], **kw) -> IdModel:
    """Estimate a model of the named structure.

    Parameters
    ----------
    data : IOData
    structure : {'arx', 'armax', 'oe', 'bj', 'n4sid'}
    orders : sequence of int
        MATLAB order vector: arx ``(na, nb, nk)``, armax ``(na, nb, nc, nk)``,
        oe ``(nb, nf, nk)``, bj ``(nb, nc, nd, nf, nk)``, n4sid ``(nx,)``.
    **kw
        Passed to the estimator (e.g. ``cov_type`` for PEM, ``horizon`` for n4sid).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(500); y = np.r_[0, 0.5 * u[:-1]]
    >>> m = estimate(IOData(y, u, 0.002), "arx", [0, 1, 1])
    >>> round(m.params["B"][0], 6)
    0.5
    """
    s = structure.lower()
    if s not in _FUN:
        raise ValueError(f"unknown structure {structure!r}; use one of {sorted(_FUN)}")
    orders = [int(o) for o in orders]
    if len(orders) != len(ORDER_NAMES[s]):
        raise ValueError(f"{s} needs orders {ORDER_NAMES[s]}")
    return _FUN[s](data, *orders, **kw)
