"""Identified state-space model in innovations form (MATLAB ``idss``).

::

    x(t+1) = A x(t) + B u(t) + K e(t)
    y(t)   = C x(t) + D u(t) + e(t)

(Ljung 1999, §4.3, eq. 4.84.)  Simulation and prediction start from a zero
state unless ``x0`` is given.
"""

from __future__ import annotations

import numpy as np

from .lti import IdModel, ss_predict, ss_simulate

__all__ = ["SSModel"]


class SSModel(IdModel):
    """State-space model ``(A, B, C, D, K)`` with sample time ``Ts``.

    Free parameters (for AIC/FPE and :attr:`params`) are all entries of
    A, B, C, K (and D when ``feedthrough``); this over-counts the
    ``n²`` similarity-transform degrees of freedom exactly as MATLAB does for
    a free ``idss`` parameterisation.  ``cov`` is ``None`` for subspace
    estimates.

    Examples
    --------
    >>> m = SSModel(np.array([[0.5]]), np.array([[1.0]]), np.array([[2.0]]),
    ...             np.zeros((1, 1)), np.zeros((1, 1)), Ts=0.1)
    >>> m.simulate([1.0, 0.0, 0.0]).tolist()
    [0.0, 2.0, 1.0]
    >>> m.orders
    (1,)
    """

    structure = "n4sid"

    def __init__(
        self,
        A,
        B,
        C,
        D=None,
        K=None,
        Ts: float = 1.0,
        x0=None,
        cov=None,
        noise_variance=None,
        report=None,
        feedthrough: bool = False,
        structure: str = "n4sid",
    ):
        A = np.atleast_2d(np.asarray(A, dtype=float))
        B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
        C = np.asarray(C, dtype=float).reshape(-1, A.shape[0])
        D = (
            np.zeros((C.shape[0], B.shape[1]))
            if D is None
            else np.asarray(D, dtype=float).reshape(C.shape[0], B.shape[1])
        )
        K = (
            np.zeros((A.shape[0], C.shape[0]))
            if K is None
            else np.asarray(K, dtype=float).reshape(A.shape[0], C.shape[0])
        )
        super().__init__((A.shape[0],), Ts, cov, noise_variance, report)
        self.structure = structure
        self.A, self.B, self.C, self.D, self.K = A, B, C, D, K
        self.x0 = None if x0 is None else np.asarray(x0, dtype=float).ravel()
        self.feedthrough = bool(feedthrough or np.any(D != 0))

    def ss_data(self):
        return self.A, self.B, self.C, self.D, self.K

    def theta(self) -> np.ndarray:
        parts = [self.A.ravel(), self.B.ravel(), self.C.ravel()]
        if self.feedthrough:
            parts.append(self.D.ravel())
        parts.append(self.K.ravel())
        return np.concatenate(parts)

    def param_names(self) -> list:
        names = []
        mats = [("A", self.A), ("B", self.B), ("C", self.C)]
        if self.feedthrough:
            mats.append(("D", self.D))
        mats.append(("K", self.K))
        for nm, M in mats:
            names += [f"{nm}[{i},{j}]" for i in range(M.shape[0]) for j in range(M.shape[1])]
        return names

    def simulate(self, u, x0=None) -> np.ndarray:
        """Simulated output (zero initial state unless ``x0``); 1-D for one output.

        Parameters
        ----------
        u : array_like
            Input sequence, shape (N, nu), or (N,) for one input.
        x0 : array_like, optional
            Initial state, shape (n,); ``None`` starts from zero (the ``x0`` attribute is not used).

        Returns
        -------
        numpy.ndarray
            Simulated output, shape (N,) for one output, else (N, ny).
        """
        out = ss_simulate(self.A, self.B, self.C, self.D, u, x0)
        return out[:, 0] if out.shape[1] == 1 else out

    def predict(self, y, u, k: int = 1) -> np.ndarray:
        """k-step prediction with the steady-state Kalman predictor (gain K).

        Parameters
        ----------
        y : array_like
            Measured output sequence, shape (N, ny), or (N,) for one output.
        u : array_like
            Input sequence, shape (N, nu), or (N,) for one input.
        k : int or float, optional
            Prediction horizon in samples, 1 or more (default 1); ``numpy.inf`` gives the simulation.
            The predictor starts from a zero state.

        Returns
        -------
        numpy.ndarray
            Predicted output ŷ(t|t-k), shape (N,) for one output, else (N, ny).

        Raises
        ------
        ValueError
            If ``k`` is below 1.
        """
        out = ss_predict(self.A, self.B, self.C, self.D, self.K, y, u, k)
        return out[:, 0] if out.shape[1] == 1 else out

    def residuals(self, y, u) -> np.ndarray:
        """One-step prediction errors ``ε = y - ŷ(t|t-1)``.

        Parameters
        ----------
        y : array_like
            Measured output sequence, shape (N,) for one output, else (N, ny).
        u : array_like
            Input sequence, shape (N, nu), or (N,) for one input.

        Returns
        -------
        numpy.ndarray
            Prediction errors, of the shape of ``y``.
        """
        y = np.asarray(y, dtype=float)
        return y - self.predict(y, u, 1)
