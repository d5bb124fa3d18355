"""Polynomial (black-box) SISO models.

General family (Ljung 1999, §4.2, eq. 4.33)::

    A(q) y(t) = B(q)/F(q) u(t) + C(q)/D(q) e(t)

with polynomials in the delay operator ``q^-1``.  MATLAB order conventions:

* ARX   ``(na, nb, nk)``:           ``A y = B u + e``
* ARMAX ``(na, nb, nc, nk)``:       ``A y = B u + C e``
* OE    ``(nb, nf, nk)``:           ``y = B/F u + e``
* BJ    ``(nb, nc, nd, nf, nk)``:   ``y = B/F u + C/D e``

``B`` has ``nb`` free coefficients starting at ``q^-nk``; it is stored MATLAB
style with ``nk`` leading zeros (``B = [0]*nk + [b1 ... b_nb]``).  ``A, C, D, F``
are monic.

Initial conditions: all filters (simulation, prediction, PEM residuals) start
from **zero initial conditions**. The estimators are in :mod:`analysis.ident`.
"""

from __future__ import annotations

from typing import Optional

import numpy as np
from numpy.polynomial import polynomial as P

from .lti import IdModel, observer_form

__all__ = ["PolyModel", "stabilize", "STRUCTURES"]

#: order-vector field names for each structure (MATLAB order)
STRUCTURES = {
    "arx": ("na", "nb", "nk"),
    "armax": ("na", "nb", "nc", "nk"),
    "oe": ("nb", "nf", "nk"),
    "bj": ("nb", "nc", "nd", "nf", "nk"),
}


def _lfilter(b, a, x):
    """:func:`scipy.signal.lfilter`, imported on first use (scipy.signal takes a second to import, and a
    run that simulates no polynomial model need not pay it)."""
    from scipy.signal import lfilter

    return lfilter(b, a, x)


def stabilize(p: np.ndarray, radius: float = 1.0) -> np.ndarray:
    """Reflect the roots of a monic ``q^-1`` polynomial into the unit disc (or a smaller one).

    Roots ``r`` with ``|r| > radius`` are replaced by ``radius²/conj(r)``. With the default radius 1
    (``1/conj(r)``) this keeps ``|p(e^{jω})|`` up to a constant, i.e. the spectrum of a noise model
    (Ljung 1999, §10.2 / MATLAB ``polystab``).

    Parameters
    ----------
    p : numpy.ndarray
        Coefficients ``[p0, p1, ..., pn]`` in ascending powers of ``q^-1`` (monic: ``p0 = 1``; another
        ``p0`` is kept as the leading coefficient).
    radius : float, optional
        Roots with a larger magnitude are mirrored into the circle of this radius (default 1, the unit
        circle).

    Returns
    -------
    numpy.ndarray
        The polynomial with the reflected roots, of the length of ``p``; a copy of ``p`` when no root is
        reflected (and for constants).

    Examples
    --------
    >>> stabilize(np.array([1.0, -2.0])).tolist()
    [1.0, -0.5]
    """
    p = np.asarray(p, dtype=float)
    if len(p) <= 1:
        return p.copy()
    r = np.roots(p)
    bad = np.abs(r) > radius
    if not bad.any():
        return p.copy()
    r[bad] = radius**2 / np.conj(r[bad])  # the mirror image in the circle of ``radius``
    return np.real(np.poly(r)) * p[0]


def _full(n: int, coef) -> np.ndarray:
    """Monic polynomial ``[1, c1..cn]``."""
    out = np.ones(n + 1)
    out[1:] = coef
    return out


class PolyModel(IdModel):
    """Identified SISO polynomial model ``A y = B/F u + C/D e``.

    Attributes
    ----------
    A, B, C, D, F : ndarray
        Polynomials in ``q^-1`` (MATLAB layout, ``B`` with ``nk`` leading zeros).
    nk : int
        Input delay in samples.

    Examples
    --------
    >>> m = PolyModel("arx", (1, 1, 1), Ts=0.002, A=[1, -0.9], B=[0, 0.5])
    >>> m.simulate([1.0, 0.0, 0.0]).round(3).tolist()
    [0.0, 0.5, 0.45]
    >>> [round(float(abs(p)), 3) for p in m.pole()]
    [0.9]
    """

    def __init__(
        self,
        structure: str,
        orders,
        Ts: float,
        A=(1.0,),
        B=(0.0,),
        C=(1.0,),
        D=(1.0,),
        F=(1.0,),
        cov=None,
        noise_variance: Optional[float] = None,
        report=None,
    ):
        structure = structure.lower()
        if structure not in STRUCTURES:
            raise ValueError(f"unknown polynomial structure {structure!r}")
        if len(orders) != len(STRUCTURES[structure]):
            raise ValueError(f"{structure} needs orders {STRUCTURES[structure]}")
        super().__init__(orders, Ts, cov, noise_variance, report)
        self.structure = structure
        o = dict(zip(STRUCTURES[structure], self.orders))
        self.na, self.nb, self.nc = o.get("na", 0), o["nb"], o.get("nc", 0)
        self.nd, self.nf, self.nk = o.get("nd", 0), o.get("nf", 0), o["nk"]
        self.A = np.asarray(A, dtype=float)
        self.C = np.asarray(C, dtype=float)
        self.D = np.asarray(D, dtype=float)
        self.F = np.asarray(F, dtype=float)
        self.B = np.asarray(B, dtype=float)
        if len(self.B) != self.nk + self.nb or np.any(self.B[: self.nk] != 0):
            raise ValueError(
                f"B must have nk={self.nk} leading zeros then nb={self.nb} "
                f"coefficients (length {self.nk + self.nb}), got {self.B.tolist()}"
            )
        for name, n in (("A", self.na), ("C", self.nc), ("D", self.nd), ("F", self.nf)):
            p = getattr(self, name)
            if len(p) != n + 1 or p[0] != 1.0:
                raise ValueError(f"{name} must be monic of length {n + 1}")

    # ------------------------------------------------------------------
    @classmethod
    def from_theta(cls, structure, orders, Ts, theta, **kw) -> "PolyModel":
        """Build from the free-parameter vector ``θ = [a, b, c, d, f]``.

        Parameters
        ----------
        structure : str
            ``'arx'``, ``'armax'``, ``'oe'`` or ``'bj'`` (lower case: it is looked up in
            :data:`STRUCTURES` as given).
        orders : sequence of int
            MATLAB order vector of the structure (:data:`STRUCTURES`), e.g. ``(na, nb, nk)`` for ARX.
        Ts : float
            Sample time, in s.
        theta : array_like
            Free parameters: the ``na`` coefficients of A after its leading 1, the ``nb`` of B after its
            ``nk`` zeros, then those of C, D and F after their leading 1 (length na + nb + nc + nd + nf).
        **kw
            Passed on to the constructor (``cov``, ``noise_variance``, ``report``).

        Returns
        -------
        PolyModel
            The model with monic A, C, D, F and B with ``nk`` leading zeros.

        Raises
        ------
        KeyError
            If ``structure`` is not a key of :data:`STRUCTURES` or ``orders`` lacks ``nb`` or ``nk``.
        ValueError
            If the constructor refuses the orders.
        """
        o = dict(zip(STRUCTURES[structure], orders))
        na, nb, nc = o.get("na", 0), o["nb"], o.get("nc", 0)
        nd, nf, nk = o.get("nd", 0), o.get("nf", 0), o["nk"]
        th = np.asarray(theta, dtype=float)
        i = np.cumsum([0, na, nb, nc, nd, nf])
        return cls(
            structure,
            orders,
            Ts,
            A=_full(na, th[i[0] : i[1]]),
            B=np.r_[np.zeros(nk), th[i[1] : i[2]]],
            C=_full(nc, th[i[2] : i[3]]),
            D=_full(nd, th[i[3] : i[4]]),
            F=_full(nf, th[i[4] : i[5]]),
            **kw,
        )

    def theta(self) -> np.ndarray:
        return np.r_[self.A[1:], self.B[self.nk :], self.C[1:], self.D[1:], self.F[1:]]

    def param_names(self) -> list:
        names = [f"A[{i}]" for i in range(1, self.na + 1)]
        names += [f"B[{self.nk + i}]" for i in range(self.nb)]
        for P_, n in (("C", self.nc), ("D", self.nd), ("F", self.nf)):
            names += [f"{P_}[{i}]" for i in range(1, n + 1)]
        return names

    # ------------------------------------------------------------------
    def _G(self):
        return self.B, P.polymul(self.A, self.F)

    def simulate(self, u, x0=None) -> np.ndarray:
        """``ŷ = B/(A F) u`` with zero initial conditions (``lfilter``).

        Parameters
        ----------
        u : array_like
            Input sequence, shape (N,) (flattened).
        x0 : object, optional
            Accepted for the interface of :meth:`IdModel.simulate` and not used: the filter always starts
            from zero initial conditions.

        Returns
        -------
        numpy.ndarray
            Simulated output, shape (N,).
        """
        u = np.asarray(u, dtype=float).ravel()
        num, den = self._G()
        return _lfilter(num, den, u)

    def predict(self, y, u, k: int = 1) -> np.ndarray:
        """k-step predictor ``ŷ = W_k G u + (1 - W_k) y`` with
        ``W_k = H̄_k H^{-1}``, ``H = C/(A D)``, ``H̄_k`` the first k impulse
        coefficients of H (Ljung 1999, §3.2, eq. 3.31).  Zero initial conditions;
        ``k = inf`` is the simulation.

        Parameters
        ----------
        y : array_like
            Measured output sequence, shape (N,) (flattened).
        u : array_like
            Input sequence, shape (N,) (flattened).
        k : int or float, optional
            Prediction horizon in samples, 1 or more (default 1); ``numpy.inf`` gives the simulation.
            Unlike :func:`benchctl.models.lti.ss_predict` the value is not checked; below 1 numpy refuses
            the impulse-response length.

        Returns
        -------
        numpy.ndarray
            Predicted output ŷ(t|t-k), shape (N,).
        """
        y = np.asarray(y, dtype=float).ravel()
        u = np.asarray(u, dtype=float).ravel()
        if np.isinf(k):
            return self.simulate(u)
        k = int(k)
        AD = P.polymul(self.A, self.D)
        Hk = _lfilter(self.C, AD, np.r_[1.0, np.zeros(k - 1)])
        num_u = P.polymul(P.polymul(Hk, self.D), self.B)
        yu = _lfilter(num_u, P.polymul(self.C, self.F), u)
        yy = y - _lfilter(P.polymul(Hk, AD), self.C, y)
        return yu + yy

    def residuals(self, y, u) -> np.ndarray:
        """Prediction errors ``ε = D/C (A y - B/F u)`` (zero initial conditions).

        Parameters
        ----------
        y : array_like
            Measured output sequence, shape (N,) (flattened).
        u : array_like
            Input sequence, shape (N,).

        Returns
        -------
        numpy.ndarray
            One-step prediction errors, shape (N,).
        """
        y = np.asarray(y, dtype=float).ravel()
        return y - self.predict(y, u, 1)

    def ss_data(self):
        """Innovations form of ``[G H]`` over the common denominator ``A F D``."""
        den = P.polymul(P.polymul(self.A, self.F), self.D)
        A, BB, C, DD = observer_form(den, [P.polymul(self.B, self.D), P.polymul(self.C, self.F)])
        return A, BB[:, :1], C, DD[:, :1], BB[:, 1:2]

    def tf_data(self):
        """``(num, den)`` of G = B/(A F) in descending powers of z (equal length)."""
        num, den = self._G()
        n = max(len(num), len(den))
        return np.r_[num, np.zeros(n - len(num))], np.r_[den, np.zeros(n - len(den))]

    def noise_tf_data(self):
        """``(num, den)`` of H = C/(A D) in descending powers of z."""
        num, den = self.C, P.polymul(self.A, self.D)
        n = max(len(num), len(den))
        return np.r_[num, np.zeros(n - len(num))], np.r_[den, np.zeros(n - len(den))]

    def pole(self) -> np.ndarray:
        """Roots of ``A F`` in the z-plane."""
        den = P.polymul(self.A, self.F)
        return np.roots(den) if len(den) > 1 else np.array([])

    def zero(self) -> np.ndarray:
        """Zeros of G in the z-plane (roots of ``B`` after the delay)."""
        b = np.trim_zeros(self.B, "f")
        return np.roots(b) if len(b) > 1 else np.array([])

    def freqresp(self, w) -> np.ndarray:
        """``G(e^{jωTs}) = B/(A F)`` evaluated at ``w`` rad/s.

        Parameters
        ----------
        w : float or array_like
            Angular frequencies, in rad/s (the response is periodic in 2 pi/Ts).

        Returns
        -------
        numpy.ndarray
            Complex frequency response, shape (len(w),).
        """
        zi = np.exp(-1j * np.atleast_1d(np.asarray(w, dtype=float)) * self.Ts)
        num, den = self._G()
        return P.polyval(zi, num) / P.polyval(zi, den)
