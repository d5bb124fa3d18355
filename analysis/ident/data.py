"""Input/output data container and pre-processing (MATLAB ``iddata`` analogue).

Pre-processing follows Ljung 1999, §14.1 (drifts and detrending, pre-filtering
and decimation): remove means/linear trends, low-pass and decimate to the
band of interest (the thesis resamples 1 kHz → 500 Hz, §4.2.4), and keep a
separate validation set for cross-validation (§16.4).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from typing import Optional, Tuple

import numpy as np
from scipy import signal

__all__ = ["IOData", "average_periods"]


def _col(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2:
        raise ValueError("signals must be 1-D or (N, channels)")
    return x


@dataclass
class IOData:
    """Sampled input/output record ``(y, u)`` with sample time ``Ts``.

    Parameters
    ----------
    y : array_like, shape (N,) or (N, ny)
        Output samples (e.g. encoder angle φ).
    u : array_like, shape (N,) or (N, nu)
        Input samples (e.g. valve voltage u_p).
    Ts : float
        Sample time in seconds.
    offsets : dict, optional
        Offsets removed by :meth:`detrend` (``'y'``, ``'u'``: one mean per
        channel); empty by default.

    Examples
    --------
    >>> d = IOData(y=[1.0, 2.0, 3.0, 4.0], u=[0.0, 1.0, 0.0, 1.0], Ts=0.001)
    >>> d.N, d.detrend().y.ravel().tolist()
    (4, [-1.5, -0.5, 0.5, 1.5])
    >>> est, val = d.split(0.5); est.N, val.N
    (2, 2)
    """

    y: np.ndarray
    u: np.ndarray
    Ts: float = 1.0
    offsets: dict = field(default_factory=dict)

    def __post_init__(self):
        self.y = _col(self.y)
        self.u = _col(self.u)
        if self.y.shape[0] != self.u.shape[0]:
            raise ValueError(f"y has {self.y.shape[0]} samples, u has {self.u.shape[0]}")
        if not self.Ts > 0:
            raise ValueError("Ts must be positive")
        self.Ts = float(self.Ts)

    # ------------------------------------------------------------------
    @property
    def N(self) -> int:
        """Number of samples."""
        return int(self.y.shape[0])

    @property
    def ny(self) -> int:
        return int(self.y.shape[1])

    @property
    def nu(self) -> int:
        return int(self.u.shape[1])

    @property
    def y1(self) -> np.ndarray:
        """First output channel as a 1-D array (SISO convenience)."""
        return self.y[:, 0]

    @property
    def u1(self) -> np.ndarray:
        """First input channel as a 1-D array (SISO convenience)."""
        return self.u[:, 0]

    @property
    def t(self) -> np.ndarray:
        """Time vector ``k·Ts``."""
        return np.arange(self.N) * self.Ts

    def is_siso(self) -> bool:
        return self.ny == 1 and self.nu == 1

    def __getitem__(self, sl) -> "IOData":
        """Sample slice, e.g. ``data[1000:]``."""
        if not isinstance(sl, slice) or (sl.step not in (None, 1)):
            raise TypeError("IOData supports contiguous slices only")
        return IOData(self.y[sl], self.u[sl], self.Ts, dict(self.offsets))

    # ------------------------------------------------------------------
    def detrend(self, kind: str = "constant") -> "IOData":
        """Remove means (``'constant'``) or least-squares lines (``'linear'``).

        The removed offsets (means) are stored in ``offsets`` so that a model
        can be used on raw signals later (MATLAB ``getTrend``).

        Parameters
        ----------
        kind : {'constant', 'linear'}, optional
            ``'constant'`` (default) subtracts the mean of every channel,
            ``'linear'`` the least-squares straight line of every channel
            (:func:`scipy.signal.detrend`).

        Returns
        -------
        IOData
            A new record with the same ``Ts``; its ``offsets`` hold the channel
            means of this record under ``'y'`` and ``'u'`` (lists, one value per
            channel) unless those keys were already present, which are kept.

        Raises
        ------
        ValueError
            ``kind`` is neither ``'constant'`` nor ``'linear'``.
        """
        if kind not in ("constant", "linear"):
            raise ValueError("kind must be 'constant' or 'linear'")
        off = dict(self.offsets)
        off.setdefault("y", self.y.mean(axis=0).tolist())
        off.setdefault("u", self.u.mean(axis=0).tolist())
        return IOData(
            signal.detrend(self.y, axis=0, type=kind), signal.detrend(self.u, axis=0, type=kind), self.Ts, off
        )

    def resample(self, fs_new: float, padtype: str = "line") -> "IOData":
        """Resample to ``fs_new`` Hz with a polyphase anti-alias FIR.

        Uses :func:`scipy.signal.resample_poly` (Kaiser-windowed FIR with cut-off
        at the lower Nyquist frequency, zero group delay).  ``padtype='line'``
        extends the ends linearly, which avoids edge transients on drifting
        (integrating) outputs such as an angle.

        Parameters
        ----------
        fs_new : float
            Target sample rate in Hz. The rate ratio ``fs_new * Ts`` is
            approximated by a fraction ``up/down`` with denominator at most
            1000, so the resulting rate is ``up/down`` times the current one.
        padtype : str, optional
            End extension passed to :func:`scipy.signal.resample_poly`
            (default ``'line'``; e.g. ``'constant'``, ``'mean'``).

        Returns
        -------
        IOData
            Resampled record with ``Ts = Ts * down / up`` (in s) and the same
            ``offsets``.
        """
        ratio = Fraction(float(fs_new) * self.Ts).limit_denominator(1000)
        up, down = ratio.numerator, ratio.denominator
        y = signal.resample_poly(self.y, up, down, axis=0, padtype=padtype)
        u = signal.resample_poly(self.u, up, down, axis=0, padtype=padtype)
        return IOData(y, u, self.Ts * down / up, dict(self.offsets))

    def decimate(self, q: int) -> "IOData":
        """Integer decimation by ``q`` with a zero-phase FIR anti-alias filter
        (:func:`scipy.signal.decimate`, ``ftype='fir'``).

        Parameters
        ----------
        q : int
            Decimation factor (keep every ``q``-th sample after filtering).

        Returns
        -------
        IOData
            Decimated record with ``Ts * q`` (in s) and the same ``offsets``;
            for ``q == 1`` this record itself (not a copy).
        """
        q = int(q)
        if q == 1:
            return self
        y = signal.decimate(self.y, q, ftype="fir", axis=0, zero_phase=True)
        u = signal.decimate(self.u, q, ftype="fir", axis=0, zero_phase=True)
        return IOData(y, u, self.Ts * q, dict(self.offsets))

    def split(self, fraction: float = 0.5, at: Optional[int] = None) -> Tuple["IOData", "IOData"]:
        """Split into an estimation part (first) and a validation part (rest).

        Parameters
        ----------
        fraction : float, optional
            Share of the samples in the first part (default 0.5); the split
            index is ``round(N * fraction)``. Ignored when ``at`` is given.
        at : int, optional
            Split index in samples: the first part is ``[:at]``, the second
            ``[at:]``.

        Returns
        -------
        est, val : IOData
            The samples before and from the split index, both with this
            record's ``Ts`` and ``offsets``.

        Raises
        ------
        ValueError
            The split index is not strictly between 0 and ``N`` (one part
            would be empty).
        """
        k = int(round(self.N * fraction)) if at is None else int(at)
        if not 0 < k < self.N:
            raise ValueError("split point outside the record")
        return self[:k], self[k:]

    def shift_input(self, nk: int) -> "IOData":
        """Delay the input by ``nk`` samples (drops the first ``nk`` samples);
        useful to absorb a known dead time before :func:`n4sid`.

        Parameters
        ----------
        nk : int
            Shift in samples, ``nk >= 0``: the new record pairs output
            ``y(t + nk)`` with input ``u(t)``, so a dead time of ``d`` samples
            in this record becomes ``d - nk``. Negative values are not checked
            and give a meaningless pairing.

        Returns
        -------
        IOData
            Record of ``N - nk`` samples (the first ``nk`` outputs and the last
            ``nk`` inputs dropped), same ``Ts`` and ``offsets``; for ``nk == 0``
            this record itself.
        """
        nk = int(nk)
        if nk == 0:
            return self
        return IOData(self.y[nk:], self.u[:-nk], self.Ts, dict(self.offsets))


def average_periods(data: IOData, period: int, discard: int = 0, n_periods: Optional[int] = None) -> IOData:
    """Average consecutive periods of a periodic experiment.

    As in the thesis (§4.2.4): ten chirps with rests are run, the first two
    are discarded as transient and the remaining ones averaged, which reduces
    the noise variance by the number of averaged periods (Pintelon &
    Schoukens 2012, §2.4).

    Parameters
    ----------
    data : IOData
        Periodic record; it must start at the beginning of a period.
    period : int
        Samples per period (chirp plus rest).
    discard : int
        Number of leading periods to drop.
    n_periods : int, optional
        Number of periods to average (default: all complete ones left).

    Returns
    -------
    IOData
        One period (``period`` samples) of the averaged outputs and inputs,
        with ``data``'s ``Ts`` and ``offsets``.

    Raises
    ------
    ValueError
        No complete period is left after discarding ``discard`` periods.

    Examples
    --------
    >>> d = IOData(y=np.tile([0., 1., 2.], 4) + np.r_[np.zeros(9), 3, 3, 3], u=np.tile([1., 0., 0.], 4), Ts=1)
    >>> average_periods(d, 3, discard=1, n_periods=2).y.ravel().tolist()
    [0.0, 1.0, 2.0]
    >>> average_periods(d, 3, discard=1).y.ravel().tolist()
    [1.0, 2.0, 3.0]
    """
    total = data.N // period - discard
    n = total if n_periods is None else min(int(n_periods), total)
    if n < 1:
        raise ValueError("no complete period left to average")
    s = discard * period
    Y = data.y[s : s + n * period].reshape(n, period, data.ny).mean(axis=0)
    U = data.u[s : s + n * period].reshape(n, period, data.nu).mean(axis=0)
    return IOData(Y, U, data.Ts, dict(data.offsets))
