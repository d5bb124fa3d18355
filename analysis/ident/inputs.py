"""Input design: PRBS, chirp and multisine (MATLAB ``idinput``, ``chirp``).

* PRBS — maximum-length sequence of a Fibonacci linear-feedback shift register
  with primitive feedback polynomial (period ``2^n - 1``); each bit is held for
  ``clock`` samples, so the spectrum is flat up to about ``fs/(2·clock)``
  (Ljung 1999, §13.3; Söderström & Stoica 1989, §5.2; Pintelon & Schoukens
  2012, §5.3).
* Chirp — linear or logarithmic swept sine (``scipy.signal.chirp``) with rest
  periods between repetitions (thesis §4.2.4: ten chirps with 5 s rests).
* Multisine — sum of sines with Schroeder phases for a low crest factor.
"""

from __future__ import annotations

from typing import Sequence, Tuple

import numpy as np
from scipy import signal

__all__ = ["prbs", "mls", "chirp", "multisine", "LFSR_TAPS"]

#: feedback taps (1-based register positions) of primitive polynomials
#: x^n + ... (Xilinx XAPP 052 table), giving maximal period 2^n - 1.
LFSR_TAPS = {
    2: (2, 1),
    3: (3, 2),
    4: (4, 3),
    5: (5, 3),
    6: (6, 5),
    7: (7, 6),
    8: (8, 6, 5, 4),
    9: (9, 5),
    10: (10, 7),
    11: (11, 9),
    12: (12, 6, 4, 1),
    13: (13, 4, 3, 1),
    14: (14, 5, 3, 1),
    15: (15, 14),
    16: (16, 15, 13, 4),
    17: (17, 14),
    18: (18, 11),
    19: (19, 6, 2, 1),
    20: (20, 17),
    21: (21, 19),
    22: (22, 21),
    23: (23, 18),
    24: (24, 23, 22, 17),
    25: (25, 22),
    26: (26, 6, 2, 1),
    27: (27, 5, 2, 1),
    28: (28, 25),
    29: (29, 27),
    30: (30, 6, 4, 1),
    31: (31, 28),
    32: (32, 22, 2, 1),
}


def mls(n_bits: int, state: int = 1) -> np.ndarray:
    """One period (``2^n - 1`` bits, values 0/1) of a maximum-length sequence.

    Parameters
    ----------
    n_bits : int
        Register length n, 2..32 (feedback taps from :data:`LFSR_TAPS`).
    state : int, optional
        Initial register content (default 1); only its low ``n`` bits are
        used and they must not all be zero. A different state gives a
        cyclic shift of the same sequence.

    Returns
    -------
    ndarray of int8, shape (2^n - 1,)
        The output bits (most significant register bit first).

    Raises
    ------
    ValueError
        ``n_bits`` outside 2..32, or the masked ``state`` is zero.

    Examples
    --------
    >>> mls(3).tolist()
    [0, 0, 1, 0, 1, 1, 1]
    """
    n = int(n_bits)
    if n not in LFSR_TAPS:
        raise ValueError(f"n_bits must be in 2..32, got {n}")
    taps = LFSR_TAPS[n]
    mask = 0
    for t in taps:
        mask |= 1 << (t - 1)
    s = int(state) & ((1 << n) - 1)
    if s == 0:
        raise ValueError("LFSR state must be non-zero")
    P = (1 << n) - 1
    out = np.empty(P, dtype=np.int8)
    top = n - 1
    for i in range(P):
        out[i] = (s >> top) & 1
        fb = bin(s & mask).count("1") & 1
        s = ((s << 1) | fb) & P
    return out


def prbs(
    n_bits: int, clock: int = 1, amplitude: float = 1.0, offset: float = 0.0, n_periods: int = 1, state: int = 1
) -> np.ndarray:
    """PRBS with levels ``offset ± amplitude`` (MATLAB ``idinput(.., 'prbs')``).

    Parameters
    ----------
    n_bits : int
        Register length n (period ``2^n - 1`` clock periods).
    clock : int
        Samples per bit (MATLAB band ``[0, 1/clock]``).
    amplitude, offset : float
        Levels ``offset - amplitude`` and ``offset + amplitude``.
    n_periods : int
        Number of repeated periods.
    state : int
        Initial LFSR state, see :func:`mls`.

    Returns
    -------
    ndarray, shape (n_periods * clock * (2^n - 1),)
        The PRBS samples (float).

    Examples
    --------
    >>> u = prbs(4, clock=2, amplitude=0.5, offset=7.5)
    >>> len(u), sorted(set(u.tolist()))
    (30, [7.0, 8.0])
    """
    bits = mls(n_bits, state).astype(float) * 2 - 1
    u = np.repeat(bits, int(clock))
    return offset + amplitude * np.tile(u, int(n_periods))


def chirp(
    f0: float,
    f1: float,
    duration: float,
    Ts: float,
    method: str = "linear",
    amplitude: float = 1.0,
    offset: float = 0.0,
    rest: float = 0.0,
    repeats: int = 1,
) -> Tuple[np.ndarray, np.ndarray]:
    """Swept sine from ``f0`` to ``f1`` Hz, optional rests and repetitions.

    Parameters
    ----------
    f0 : float
        Start frequency in Hz.
    f1 : float
        Frequency in Hz reached at the end of the sweep.
    duration : float
        Length of one sweep in s.
    Ts : float
        Sample time in s.
    method : {'linear', 'logarithmic'}
        Frequency law of the sweep (:func:`scipy.signal.chirp`).
    amplitude : float
        Amplitude of the sweep around ``offset`` (default 1); the sweep starts
        at ``offset`` (sine phase).
    offset : float
        Level the sweep oscillates about and the value during the rests
        (default 0).
    rest : float
        Seconds at ``offset`` after each sweep.
    repeats : int
        Number of sweep-plus-rest periods (default 1).

    Returns
    -------
    t, u : ndarray
        Sample times in s (from 0, step ``Ts``) and the input samples.

    Raises
    ------
    ValueError
        ``method`` is neither ``'linear'`` nor ``'logarithmic'``.

    Examples
    --------
    >>> t, u = chirp(0.5, 20, 10.0, 0.002, rest=5.0, repeats=2, offset=7.5)
    >>> len(u), float(u[-1])
    (15000, 7.5)
    """
    if method not in ("linear", "logarithmic"):
        raise ValueError("method must be 'linear' or 'logarithmic'")
    ns = int(round(duration / Ts))
    tt = np.arange(ns) * Ts
    sweep = amplitude * signal.chirp(tt, f0, duration, f1, method=method, phi=-90)
    one = np.r_[sweep, np.zeros(int(round(rest / Ts)))]
    u = offset + np.tile(one, int(repeats))
    return np.arange(len(u)) * Ts, u


def multisine(
    freqs: Sequence[float],
    duration: float,
    Ts: float,
    amplitude: float = 1.0,
    offset: float = 0.0,
    phases: str = "schroeder",
) -> Tuple[np.ndarray, np.ndarray]:
    """Sum of equal-amplitude sines at ``freqs`` Hz (Schroeder or zero phases),
    scaled so the peak is ``amplitude``.

    Parameters
    ----------
    freqs : sequence of float
        Frequencies of the sines in Hz.
    duration : float
        Signal length in s (``round(duration / Ts)`` samples).
    Ts : float
        Sample time in s.
    amplitude : float, optional
        Peak of ``|u - offset|`` over the signal (default 1).
    offset : float, optional
        Constant added to the sum (default 0).
    phases : str, optional
        ``'schroeder'`` (default): Schroeder phases ``-pi k (k-1)/K`` for a low
        crest factor; any other value gives zero phases.

    Returns
    -------
    t, u : ndarray
        Sample times in s (from 0, step ``Ts``) and the input samples.

    Examples
    --------
    >>> t, u = multisine([1, 2, 3], 1.0, 0.001)
    >>> round(float(np.max(np.abs(u))), 6)
    1.0
    """
    f = np.asarray(freqs, dtype=float)
    K = len(f)
    k = np.arange(1, K + 1)
    ph = -np.pi * k * (k - 1) / K if phases == "schroeder" else np.zeros(K)
    t = np.arange(int(round(duration / Ts))) * Ts
    s = np.sin(2 * np.pi * np.outer(t, f) + ph).sum(axis=1)
    return t, offset + amplitude * s / np.max(np.abs(s))
