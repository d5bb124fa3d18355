"""Common base class for identified discrete-time LTI models.

Every identified model -- polynomial (:class:`~benchctl.models.polynomial.PolyModel`)
or state space (:class:`~benchctl.models.statespace.SSModel`) -- can be written in
the *innovations form* (Ljung 1999, §4.3, eq. 4.84)::

    x(t+1) = A x(t) + B u(t) + K e(t)
    y(t)   = C x(t) + D u(t) + e(t)

with ``e`` white of covariance ``noise_variance``.  This module holds the
state-space simulation / k-step prediction routines shared by all models,
and the observer canonical realisation used to turn polynomials into that form.

References
----------
L. Ljung, *System Identification: Theory for the User*, 2nd ed., Prentice
Hall, 1999 (§3.2 prediction, §4.3 state-space forms).
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

__all__ = ["IdModel", "observer_form", "ss_simulate", "ss_predict"]


def _as2d(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return x.reshape(-1, 1) if x.ndim == 1 else x


def observer_form(den: Sequence[float], nums: Sequence[Sequence[float]]):
    """Observer canonical realisation of ``y = sum_j nums[j](q^-1)/den(q^-1) u_j``.

    Parameters
    ----------
    den : sequence of float
        Monic denominator in powers of ``q^-1`` (``den[0] == 1``).
    nums : sequence of sequences
        One numerator (powers of ``q^-1``) per input channel.

    Returns
    -------
    A, B, C, D : ndarray
        Realisation with ``n = max(len(den), len(num)) - 1`` states
        (Kailath 1980, §2.1 observer form, written in ``q^-1``).

    Raises
    ------
    ValueError
        If ``den[0]`` is 0.

    Examples
    --------
    >>> A, B, C, D = observer_form([1, -0.5], [[0, 2.0]])
    >>> A.tolist(), B.ravel().tolist(), D.ravel().tolist()
    ([[0.5]], [2.0], [0.0])
    """
    den = np.asarray(den, dtype=float)
    if den[0] == 0:
        raise ValueError("denominator must have a non-zero leading coefficient")
    nums = [np.asarray(b, dtype=float) / den[0] for b in nums]
    den = den / den[0]
    n = max([len(den)] + [len(b) for b in nums]) - 1
    a = np.zeros(n + 1)
    a[: len(den)] = den
    A = np.zeros((n, n))
    if n:
        A[:, 0] = -a[1:]
        A[: n - 1, 1:] = np.eye(n - 1)
    B = np.zeros((n, len(nums)))
    D = np.zeros((1, len(nums)))
    for j, b in enumerate(nums):
        bb = np.zeros(n + 1)
        bb[: len(b)] = b
        D[0, j] = bb[0]
        B[:, j] = bb[1:] - a[1:] * bb[0]
    C = np.zeros((1, n))
    if n:
        C[0, 0] = 1.0
    return A, B, C, D


def ss_simulate(A, B, C, D, u, x0=None) -> np.ndarray:
    """Simulate ``x+ = Ax + Bu, y = Cx + Du`` from ``x0`` (zero by default).

    Returns an ``(N, ny)`` array.

    Parameters
    ----------
    A : numpy.ndarray
        State matrix, shape (n, n).
    B : numpy.ndarray
        Input matrix, shape (n, nu).
    C : numpy.ndarray
        Output matrix, shape (ny, n).
    D : numpy.ndarray
        Feedthrough matrix, shape (ny, nu).
    u : array_like
        Input sequence, shape (N, nu), or (N,) for one input; in the units the model was identified in.
    x0 : array_like, optional
        Initial state, shape (n,); ``None`` starts from zero.

    Returns
    -------
    numpy.ndarray
        Output sequence, shape (N, ny); row t is y(t) = C x(t) + D u(t).
    """
    u = _as2d(u)
    N = u.shape[0]
    n = A.shape[0]
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).ravel()
    X = np.empty((N, n))
    Bu = u @ B.T
    for t in range(N):
        X[t] = x
        x = A @ x + Bu[t]
    return X @ C.T + u @ D.T


def ss_predict(A, B, C, D, K, y, u, k: int = 1, x0=None) -> np.ndarray:
    """k-step-ahead predictor of the innovations form (Ljung 1999, §4.3, eq. 4.86).

    The one-step predictor is the steady-state Kalman filter
    ``x̂(t+1) = (A-KC) x̂ + (B-KD) u + K y``; for ``k > 1`` the state estimate
    ``x̂(t-k+1|t-k)`` is propagated ``k-1`` steps with the input only.
    Initial state zero unless ``x0`` is given.  ``k = numpy.inf`` gives the
    pure simulation.

    Parameters
    ----------
    A : numpy.ndarray
        State matrix, shape (n, n).
    B : numpy.ndarray
        Input matrix, shape (n, nu).
    C : numpy.ndarray
        Output matrix, shape (ny, n).
    D : numpy.ndarray
        Feedthrough matrix, shape (ny, nu).
    K : numpy.ndarray
        Innovations (Kalman) gain, shape (n, ny).
    y : array_like
        Measured output sequence, shape (N, ny), or (N,) for one output.
    u : array_like
        Input sequence, shape (N, nu), or (N,) for one input.
    k : int or float, optional
        Prediction horizon in samples, 1 or more (default 1, the one-step predictor); ``numpy.inf``
        gives the simulation. For ``k > 1`` the first ``k - 1`` samples are simulated from ``x0``.
    x0 : array_like, optional
        Initial state estimate, shape (n,); ``None`` starts from zero.

    Returns
    -------
    numpy.ndarray
        Predicted outputs ŷ(t|t-k), shape (N, ny).

    Raises
    ------
    ValueError
        If ``k`` is below 1.
    """
    y = _as2d(y)
    u = _as2d(u)
    if np.isinf(k):
        return ss_simulate(A, B, C, D, u, x0)
    k = int(k)
    if k < 1:
        raise ValueError("k must be >= 1")
    N = u.shape[0]
    n = A.shape[0]
    Acl = A - K @ C
    W = u @ (B - K @ D).T + y @ K.T
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).ravel()
    X1 = np.empty((N, n))  # X1[t] = x̂(t|t-1)
    for t in range(N):
        X1[t] = x
        x = Acl @ x + W[t]
    if k == 1:
        return X1 @ C.T + u @ D.T
    # x̂(t|t-k) for t >= k-1, from x̂(t-k+1|t-k) propagated with input only
    Z = X1[: N - k + 1].copy()
    for i in range(k - 1):
        Z = Z @ A.T + u[i : N - k + 1 + i] @ B.T
    Xk = np.vstack([ss_simulate_states(A, B, u[: k - 1], x0), Z])
    return Xk @ C.T + u @ D.T


def ss_simulate_states(A, B, u, x0=None) -> np.ndarray:
    """State trajectory of ``x+ = Ax + Bu`` (used for the first k-1 samples).

    Parameters
    ----------
    A : numpy.ndarray
        State matrix, shape (n, n).
    B : numpy.ndarray
        Input matrix, shape (n, nu).
    u : array_like
        Input sequence, shape (N, nu), or (N,) for one input.
    x0 : array_like, optional
        Initial state, shape (n,); ``None`` starts from zero.

    Returns
    -------
    numpy.ndarray
        States x(0) .. x(N-1), shape (N, n).
    """
    u = _as2d(u)
    x = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, dtype=float).ravel()
    X = np.empty((u.shape[0], A.shape[0]))
    for t in range(u.shape[0]):
        X[t] = x
        x = A @ x + B @ u[t]
    return X


class IdModel:
    """Base class of an identified discrete-time model (sample time ``Ts``).

    Attributes
    ----------
    structure : str
        ``'arx'``, ``'armax'``, ``'oe'``, ``'bj'`` or ``'n4sid'``.
    orders : tuple of int
        MATLAB order vector, e.g. ``(na, nb, nk)`` for ARX.
    Ts : float
        Sample time in seconds.
    cov : ndarray or None
        Covariance of the free-parameter vector (order as in :meth:`param_names`).
    noise_variance : float or ndarray
        Innovations variance λ estimated from the prediction errors.
    report : dict
        Estimation report (method, loss ``V = ε'ε/N``, iterations, fit %, ...).
    """

    structure: str = ""

    def __init__(
        self, orders: Tuple[int, ...], Ts: float, cov=None, noise_variance=None, report: Optional[Dict[str, Any]] = None
    ):
        self.orders = tuple(int(o) for o in orders)
        self.Ts = float(Ts)
        self.cov = None if cov is None else np.asarray(cov, dtype=float)
        self.noise_variance = noise_variance
        self.report: Dict[str, Any] = dict(report or {})

    # --- to be provided by subclasses -------------------------------------
    def ss_data(self):  # pragma: no cover - abstract
        """Innovations-form matrices ``(A, B, C, D, K)``."""
        raise NotImplementedError

    def theta(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def param_names(self) -> list:  # pragma: no cover - abstract
        raise NotImplementedError

    # --- generic behaviour ------------------------------------------------
    @property
    def n_params(self) -> int:
        """Number of free parameters ``d`` (used by AIC/FPE)."""
        return int(len(self.theta()))

    @property
    def params(self) -> Dict[str, list]:
        """Free parameters grouped by polynomial / matrix name."""
        out: Dict[str, list] = {}
        for name, val in zip(self.param_names(), self.theta()):
            out.setdefault(name.split("[")[0], []).append(float(val))
        return out

    @property
    def std(self) -> Optional[Dict[str, list]]:
        """Standard errors ``sqrt(diag(cov))`` grouped like :attr:`params`."""
        if self.cov is None:
            return None
        s = np.sqrt(np.clip(np.diag(self.cov), 0, None))
        out: Dict[str, list] = {}
        for name, val in zip(self.param_names(), s):
            out.setdefault(name.split("[")[0], []).append(float(val))
        return out

    def simulate(self, u, x0=None) -> np.ndarray:
        """Noise-free simulated output ``ŷ = G(q) u`` (zero initial state).

        Parameters
        ----------
        u : array_like
            Input sequence, shape (N,).
        x0 : array_like, optional
            Initial state of the innovations form :meth:`ss_data`, shape (n,); ``None`` starts from zero.

        Returns
        -------
        numpy.ndarray
            Simulated output, shape (N,) (the first output).
        """
        A, B, C, D, _ = self.ss_data()
        return ss_simulate(A, B, C, D, u, x0)[:, 0]

    def predict(self, y, u, k: int = 1) -> np.ndarray:
        """k-step-ahead prediction ``ŷ(t|t-k)`` (Ljung 1999 §3.2), zero initial state.

        Parameters
        ----------
        y : array_like
            Measured output sequence, shape (N,).
        u : array_like
            Input sequence, shape (N,).
        k : int or float, optional
            Prediction horizon in samples, 1 or more (default 1); ``numpy.inf`` gives the simulation.

        Returns
        -------
        numpy.ndarray
            Predicted output, shape (N,) (the first output).

        Raises
        ------
        ValueError
            If ``k`` is below 1.
        """
        A, B, C, D, K = self.ss_data()
        return ss_predict(A, B, C, D, K, y, u, k)[:, 0]

    def pole(self) -> np.ndarray:
        """Poles (z-plane) of the deterministic part G."""
        return np.linalg.eigvals(self.ss_data()[0])

    def freqresp(self, w) -> np.ndarray:
        """Frequency response ``G(e^{jωTs})`` at ``w`` (rad/s).

        Parameters
        ----------
        w : float or array_like
            Angular frequencies, in rad/s (the response is periodic in 2 pi/Ts).

        Returns
        -------
        numpy.ndarray
            Complex response of the deterministic part from the first input to the first output, one
            value per frequency, shape (len(w),).
        """
        A, B, C, D, _ = self.ss_data()
        w = np.atleast_1d(np.asarray(w, dtype=float))
        z = np.exp(1j * w * self.Ts)
        n = A.shape[0]
        out = np.empty(len(w), dtype=complex)
        for i, zi in enumerate(z):
            out[i] = (C @ np.linalg.solve(zi * np.eye(n) - A, B) + D)[0, 0] if n else D[0, 0]
        return out

    def to_ss(self):
        """Deterministic part as ``control.StateSpace`` (python-control, ``dt = Ts``)."""
        import control

        A, B, C, D, _ = self.ss_data()
        return control.ss(A, B, C, D, self.Ts)

    def to_tf(self):
        """Deterministic part as ``control.TransferFunction`` (``dt = Ts``)."""
        import control

        num, den = self.tf_data()
        return control.tf(num, den, self.Ts)

    def tf_data(self):
        """``(num, den)`` of G in descending powers of z (equal length)."""
        from scipy.signal import ss2tf

        A, B, C, D, _ = self.ss_data()
        if A.shape[0] == 0:
            return np.array([D[0, 0]]), np.array([1.0])
        num, den = ss2tf(A, B, C, D)
        return np.atleast_1d(num[0]), np.atleast_1d(den)

    def __repr__(self) -> str:  # pragma: no cover - cosmetic
        return f"<{type(self).__name__} {self.structure}{self.orders} Ts={self.Ts}>"
