"""Continuous-time equivalents and representation conversions.

Zero-order-hold inverse (MATLAB ``d2c(sys, 'zoh')``): the ZOH discretisation
satisfies ``expm([[Ac, Bc], [0, 0]] Ts) = [[A, B], [0, I]]`` (Franklin, Powell
& Workman 1998, §6.3), so ``[[Ac, Bc], [0, 0]] = logm([[A, B], [0, I]]) / Ts``
with the principal matrix logarithm (:func:`scipy.linalg.logm`).  It exists
and is real only if A has no eigenvalues on the closed negative real axis.
A polynomial model's pure delay of ``nk - 1`` samples (the one-sample delay
is inherent in ZOH) is returned as ``input_delay = (nk - 1)·Ts``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lti import observer_form

# scipy.signal and scipy.linalg are imported in the functions that use them: scipy.signal takes about a
# second to import, which a run that converts no model need not pay

__all__ = ["ContinuousModel", "d2c", "c2d", "bode", "qpoly_to_ss", "ss_to_tf"]


@dataclass
class ContinuousModel:
    """Continuous-time LTI ``ẋ = Ax + Bu(t - input_delay), y = Cx + Du``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    input_delay: float = 0.0

    def tf_data(self):
        """``(num, den)`` in descending powers of s (SISO)."""
        from scipy import signal

        num, den = signal.ss2tf(self.A, self.B, self.C, self.D)
        return np.atleast_1d(num[0]), np.atleast_1d(den)

    def to_ss(self):
        """``control.StateSpace`` (continuous; the delay is not included)."""
        import control

        return control.ss(self.A, self.B, self.C, self.D)

    def to_tf(self):
        """``control.TransferFunction`` (continuous; delay not included —
        multiply by ``control.pade(input_delay)`` if needed)."""
        import control

        num, den = self.tf_data()
        return control.tf(num, den)

    def pole(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)


def qpoly_to_ss(num, den):
    """Realise ``num(q^-1)/den(q^-1)`` (observer form); returns ``(A, B, C, D)``.

    Parameters
    ----------
    num : sequence of float
        Numerator coefficients in ascending powers of ``q^-1``.
    den : sequence of float
        Denominator coefficients in ascending powers of ``q^-1``; normalised by ``den[0]``.

    Returns
    -------
    A, B, C, D : numpy.ndarray
        Single-input, single-output realisation (:func:`benchctl.models.lti.observer_form`).

    Raises
    ------
    ValueError
        If ``den[0]`` is 0.
    """
    return observer_form(den, [num])


def ss_to_tf(A, B, C, D):
    """``(num, den)`` in descending powers of z (or s) via :func:`scipy.signal.ss2tf`.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, discrete or continuous; the transfer function from the first input to the
        first output is returned.

    Returns
    -------
    num : numpy.ndarray
        Numerator coefficients, descending powers.
    den : numpy.ndarray
        Denominator coefficients, descending powers (the characteristic polynomial of A).
    """
    from scipy import signal

    num, den = signal.ss2tf(A, B, C, D)
    return np.atleast_1d(num[0]), np.atleast_1d(den)


def d2c(model, Ts: float = None) -> ContinuousModel:
    """Continuous-time equivalent by inverting the zero-order hold.

    Parameters
    ----------
    model : IdModel or tuple
        An identified model (its deterministic part G is converted), or a
        discrete ``(A, B, C, D)`` tuple together with ``Ts``.
    Ts : float, optional
        Sample time, in s; required with a matrix tuple, ignored for a model (its own ``Ts`` is used).

    Returns
    -------
    ContinuousModel
        The continuous equivalent; for a polynomial model with ``nk > 1`` the extra ``nk - 1`` samples
        of pure delay are its ``input_delay`` (in s).

    Raises
    ------
    ValueError
        If a tuple is given without ``Ts``, A has a real eigenvalue at or below zero, or the matrix
        logarithm is not real.

    Examples
    --------
    >>> from scipy import signal
    >>> Ac, Bc = np.array([[-2.0]]), np.array([[2.0]])
    >>> A, B, C, D, _ = signal.cont2discrete((Ac, Bc, [[1.0]], [[0.0]]), 0.01, "zoh")
    >>> cm = d2c((A, B, C, D), Ts=0.01)
    >>> np.round(cm.A, 8).tolist(), np.round(cm.B, 8).tolist()
    ([[-2.0]], [[2.0]])
    """
    delay = 0.0
    if isinstance(model, tuple):
        if Ts is None:
            raise ValueError("Ts is required with a matrix tuple")
        A, B, C, D = (np.atleast_2d(np.asarray(x, dtype=float)) for x in model)
    elif hasattr(model, "nk") and hasattr(model, "F"):
        Ts = model.Ts
        from numpy.polynomial import polynomial as P

        extra = max(model.nk - 1, 0)
        delay = extra * Ts
        A, B, C, D = observer_form(P.polymul(model.A, model.F), [model.B[extra:]])
    else:
        Ts = model.Ts
        A, B, C, D, _ = model.ss_data()
    n, m = A.shape[0], B.shape[1]
    ev = np.linalg.eigvals(A)
    if np.any((np.abs(ev.imag) < 1e-12) & (ev.real <= 0)):
        raise ValueError("A has eigenvalues on the negative real axis (or zero): no real ZOH continuous equivalent")
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:], M[n:, n:] = A, B, np.eye(m)
    from scipy import linalg

    L = linalg.logm(M) / Ts
    L = np.real_if_close(L, tol=1e6)
    if np.iscomplexobj(L):
        raise ValueError("matrix logarithm is not real")
    return ContinuousModel(L[:n, :n], L[:n, n:], C, D, delay)


def c2d(Ac, Bc, Cc, Dc, Ts: float):
    """ZOH discretisation ``(A, B, C, D)`` (:func:`scipy.signal.cont2discrete`).

    Parameters
    ----------
    Ac, Bc, Cc, Dc : array_like
        Continuous-time state-space matrices.
    Ts : float
        Sample time, in s.

    Returns
    -------
    A, B, C, D : numpy.ndarray
        Discrete-time matrices for a zero-order-hold input.
    """
    from scipy import signal

    A, B, C, D, _ = signal.cont2discrete((Ac, Bc, Cc, Dc), Ts, method="zoh")
    return A, B, C, D


def bode(model, w=None, n: int = 200):
    """Bode data ``(w, magnitude, phase_deg)`` of the deterministic part.

    ``w`` in rad/s; default ``n`` log-spaced points up to Nyquist.  Phase is
    unwrapped.

    Parameters
    ----------
    model : IdModel
        A discrete-time model with ``Ts`` (in s) and :meth:`~benchctl.models.lti.IdModel.freqresp`.
    w : array_like, optional
        Angular frequencies, in rad/s; ``None`` takes ``n`` points log-spaced over the three decades up
        to the Nyquist frequency pi/Ts.
    n : int, optional
        Number of default frequencies (default 200); not used when ``w`` is given.

    Returns
    -------
    w : numpy.ndarray
        The frequencies, in rad/s.
    magnitude : numpy.ndarray
        Gain |G| (linear, not dB).
    phase_deg : numpy.ndarray
        Unwrapped phase, in degrees.

    Examples
    --------
    >>> from benchctl.models.polynomial import PolyModel
    >>> m = PolyModel("oe", (1, 1, 1), 1.0, B=[0, 0.5], F=[1, -0.5])
    >>> w, mag, ph = bode(m, [1e-6]); round(float(mag[0]), 6)
    1.0
    """
    if w is None:
        w = np.logspace(np.log10(np.pi / model.Ts) - 3, np.log10(np.pi / model.Ts), n)
    w = np.asarray(w, dtype=float)
    G = model.freqresp(w)
    return w, np.abs(G), np.degrees(np.unwrap(np.angle(G)))
