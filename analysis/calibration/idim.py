"""Start values from the data: the inverse dynamic model's least-squares estimate (IDIM-LS).

The shaft's equation of motion (thesis §3.2.1, eq. 3.15) is linear in its parameters,

    T_drive − T_load = J φ̈ + c φ̇ + f sign(φ̇)            (while the shaft slides),

with ``T_load`` what the declared set-up puts on the shaft (the Prony brake's and the NPS load's sliding
friction, the spring pre-load). With φ̇ and φ̈ from the encoder by a zero-phase differentiator, the
equation written at every sliding sample is an over-determined linear system in (J, c, f): the IDIM-LS
estimate of robotics (M. Gautier and W. Khalil, "Exciting trajectories for the identification of base
inertial parameters of robots", Int. J. Robotics Research 11(4):362–375, 1992; A. Janot, P.-O.
Vandanjon and M. Gautier, "A generic instrumental variable approach for industrial robot
identification", IEEE Trans. Control Systems Technology 22(1):132–145, 2014). As there, the whole
equation is filtered by the same low-pass (*parallel filtering*), so that the torque and the derivatives
keep the same phase, and only samples well inside sliding phases are used (around a reversal or a
stop the sign is undefined and the static level applies).

It needs no start value and no knowledge of the scale: it is what makes calibration work on shafts whose
J, c, f are 10⁻² … 10⁴ times the thesis' values. The estimate is biased by the derivatives' noise and by
effects the equation lacks; the shooting fit (:mod:`.mechanics`) refines it, within bounds set
relative to it (:func:`fit_scales`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal
from scipy.optimize import lsq_linear

__all__ = ["Idim", "idim_ls", "zero_phase_derivatives", "sliding_mask", "CUTOFF_S", "GUARD_S"]

CUTOFF_S = 0.02
"""Time constant of the differentiator's low-pass [s]: a 4th-order Butterworth at 1/(2π·20 ms) ≈ 8 Hz,
run forwards and backwards (zero phase). The thesis shaft stops within 10–30 ms after a pulse; slower
than this the acceleration of a pulse is lost, faster the encoder quantisation (one count over one
sample is 3 rad/s at 1 kHz) swamps φ̈. The same filter is applied to the torque."""

GUARD_S = 0.03
"""Samples closer than this to a stop or a reversal [s] are left out: the filtered speed there mixes
stick and slip, and sign(φ̇) is undefined."""


@dataclass
class Idim:
    """The IDIM-LS estimate and what it was computed from."""

    J: float
    c: float
    f: float
    se: np.ndarray  # 1σ of (J, c, f, offset) (white-noise least-squares formula)
    mask: np.ndarray  # sliding samples used
    omega: np.ndarray  # filtered speed [rad/s], whole record
    alpha: np.ndarray  # filtered acceleration [rad/s²], whole record
    torque: np.ndarray  # filtered drive torque minus the declared load [N m], whole record
    residual: np.ndarray  # equation error on the sliding samples [N m]
    omega_ref: float  # median |φ̇| while sliding [rad/s]
    torque_ref: float  # the record's torque unit [N m] (see :func:`torque_reference`)
    offset: float = 0.0  # a constant torque on the shaft [N m] (an asymmetry of the dry friction)
    slides: int = 0  # slides from rest the estimate used
    lag_s: float = 0.0  # the drive torque acts this long after its samples [s]

    @property
    def theta(self) -> np.ndarray:
        return np.array([self.J, self.c, self.f])


def zero_phase_derivatives(phi: np.ndarray, dt: float, cutoff_s: float = CUTOFF_S) -> tuple[np.ndarray, ...]:
    """Low-passed angle, speed and acceleration of an encoder record, without phase lag.

    A 4th-order Butterworth low-pass (corner 1/(2π ``cutoff_s``)) applied forwards and backwards
    (``scipy.signal.sosfiltfilt``), then central differences (``numpy.gradient``).

    Parameters
    ----------
    phi : numpy.ndarray
        Encoder angle [rad], uniform samples, shape (N,); a record of 30 samples or fewer is not
        filtered.
    dt : float
        Sample interval [s].
    cutoff_s : float, optional
        Time constant of the low-pass [s] (default :data:`CUTOFF_S`); the corner is at most 0.45 times
        the sample rate.

    Returns
    -------
    tuple of numpy.ndarray
        The low-passed angle [rad], speed [rad/s] and acceleration [rad/s²], each of shape (N,).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 2, 1e-3)
    >>> _, w, a = zero_phase_derivatives(np.sin(2 * t), 1e-3)
    >>> bool(np.allclose(w[200:-200], 2 * np.cos(2 * t[200:-200]), atol=0.02))   # 8 Hz corner: 0.6 % at 0.3 Hz
    True
    """
    fs = 1.0 / dt
    fc = min(0.45 * fs, 1.0 / (2 * math.pi * cutoff_s))
    sos = signal.butter(4, fc, fs=fs, output="sos")
    pf = signal.sosfiltfilt(sos, phi) if len(phi) > 30 else np.asarray(phi, float)
    w = np.gradient(pf, dt)
    return pf, w, np.gradient(w, dt)


def lowpass(x: np.ndarray, dt: float, cutoff_s: float = CUTOFF_S) -> np.ndarray:
    """The same zero-phase low-pass as :func:`zero_phase_derivatives`, for the torque (parallel filtering).

    Parameters
    ----------
    x : numpy.ndarray
        The signal, uniform samples, shape (N,) (the drive torque in N m); a record of 30 samples or
        fewer is returned unfiltered.
    dt : float
        Sample interval [s].
    cutoff_s : float, optional
        Time constant of the low-pass [s] (default :data:`CUTOFF_S`).

    Returns
    -------
    numpy.ndarray
        The filtered signal, in the unit of ``x``, shape (N,).
    """
    fs = 1.0 / dt
    fc = min(0.45 * fs, 1.0 / (2 * math.pi * cutoff_s))
    sos = signal.butter(4, fc, fs=fs, output="sos")
    return signal.sosfiltfilt(sos, x) if len(x) > 30 else np.asarray(x, float)


def sliding_mask(
    omega: np.ndarray, dt: float, q: float, guard_s: float = GUARD_S, cutoff_s: float = CUTOFF_S
) -> np.ndarray:
    """Samples well inside sliding phases: the filtered speed above the encoder's resolution of a speed
    (a few counts per filter time constant) and of one sign over ± ``guard_s``.

    Parameters
    ----------
    omega : numpy.ndarray
        Filtered speed [rad/s], shape (N,) (:func:`zero_phase_derivatives`).
    dt : float
        Sample interval [s].
    q : float
        Encoder quantum [rad].
    guard_s : float, optional
        Half-width [s] of the span over which the speed must keep its sign (default :data:`GUARD_S`).
    cutoff_s : float, optional
        The differentiator's time constant [s] (default :data:`CUTOFF_S`); the speed must exceed
        4 ``q`` / ``cutoff_s`` [rad/s].

    Returns
    -------
    numpy.ndarray
        Boolean mask, shape (N,); samples within ``guard_s`` of the record's ends are never set.
    """
    v_min = 4.0 * q / cutoff_s
    s = np.where(omega > v_min, 1, np.where(omega < -v_min, -1, 0))
    k = max(1, int(round(guard_s / dt)))
    # a sample is kept when every sample within ±k has the same non-zero sign
    pos = np.convolve((s > 0).astype(float), np.ones(2 * k + 1), mode="same") >= 2 * k + 1 - 1e-9
    neg = np.convolve((s < 0).astype(float), np.ones(2 * k + 1), mode="same") >= 2 * k + 1 - 1e-9
    return pos | neg


def torque_reference(f: float, torque: np.ndarray) -> float:
    """The record's torque unit [N m]: the dry friction estimate, or a fiftieth of the drive's p95
    level where friction is tiny. Steps, bounds and start grids of torque parameters are multiples of it,
    so the fit reads a record of any scale alike (at the thesis' scale it is the motor's 1 mN m).

    Parameters
    ----------
    f : float
        Dry friction estimate [N m] (0: the drive's level alone).
    torque : numpy.ndarray
        Drive torque [N m], shape (N,).

    Returns
    -------
    float
        ``max(f, 0.02 · p95(|torque|), 1e-300)`` [N m].
    """
    p95 = float(np.percentile(np.abs(torque), 95)) if len(torque) else 0.0
    return max(f, 0.02 * p95, 1e-300)


REST_S = 0.02
"""A still encoder for this long [s] is a rest: the shaft stands (a slide of the thesis shaft at its
slowest, a few rad/s, moves one count every 1–2 ms)."""

MIN_EPISODE_S = 0.008
"""Slides shorter than this [s] are left out of the estimate (a few samples carry no acceleration phase)."""

NCOL = 5
"""Columns of the regression besides the slides' momenta: J, c, f, a constant torque and the drive's
lag. The constant torque is estimated with them (it is separable from f when the shaft slides both
ways) so that a torque offset or a friction stronger in one direction does not pull f to zero. The lag
τ is the time by which the torque acts after its samples: ∫T(t − τ)dt ≈ ∫T dt − τ (T(t) − T(t₀)); a
record of a torque held between samples (a zero-order hold, as a PLC's output) has τ = dt/2, one of a
torque sampled at its instants τ ≈ 0, a filtered sensor τ > 0."""

SPEED_HALF_S = 0.002
"""Half-width of the central difference that gives the speed at the end of each interval [s]."""


def slide_episodes(
    phi: np.ndarray, dt: float, segments: list[tuple[int, int]], rest_s: float = REST_S, min_s: float = MIN_EPISODE_S
) -> list[tuple[int, int]]:
    """Slides that start from rest: ``(j0, j1)`` sample ranges, ``j0`` the last sample of a rest (the
    encoder still for ``rest_s``), ``j1`` the last encoder change before the shaft next stops or turns
    back. While the shaft slides in one direction the equation of motion holds with one sign of friction.

    Parameters
    ----------
    phi : numpy.ndarray
        Encoder angle [rad], shape (N,), the segments concatenated.
    dt : float
        Sample interval [s].
    segments : list of (int, int)
        Contiguous segments (trials) as sample ranges [start, stop); no slide crosses one.
    rest_s : float, optional
        How long [s] the encoder must be still before a slide (default :data:`REST_S`); a gap between
        encoder changes longer than this also ends a slide.
    min_s : float, optional
        Shortest slide kept [s] (default :data:`MIN_EPISODE_S`).

    Returns
    -------
    list of (int, int)
        ``(j0, j1)`` per slide, sample indices into the whole record, in record order.
    """
    out = []
    k_rest = max(2, int(round(rest_s / dt)))
    k_min = max(3, int(round(min_s / dt)))
    for s0, s1 in segments:
        d = np.diff(phi[s0:s1])
        moving = np.nonzero(d != 0)[0]
        if len(moving) < 2:
            continue
        gaps = np.diff(moving)
        # a slide starts after a still stretch of at least k_rest samples
        starts = [int(moving[0])] if moving[0] >= k_rest else []
        starts += [int(moving[i + 1]) for i in np.nonzero(gaps > k_rest)[0]]
        for j in starts:
            # sample j+1 is the first change: the shaft was still at sample j
            sign = np.sign(d[j])
            pos = np.searchsorted(moving, j)
            end = pos
            while (
                end + 1 < len(moving)
                and moving[end + 1] - moving[end] <= k_rest
                and np.sign(d[moving[end + 1]]) == sign
            ):
                end += 1
            j1 = int(moving[end]) + 1
            if j1 - j >= k_min:
                out.append((s0 + j, s0 + j1))
    return out


def idim_ls(
    phi: np.ndarray,
    torque: np.ndarray,
    dt: float,
    q: float,
    load: dict | None = None,
    segments: list[tuple[int, int]] | None = None,
) -> Idim:
    """IDIM-LS estimate of (J, c, f) from an encoder angle and a drive torque record, integral form.

    Every slide from rest is a run of equations: integrated from the rest at t₀ to each sample t of
    the slide, eq. (3.15) reads

        J φ̇(t) − p₀ + c (φ(t) − φ(t₀)) + (f s − T₀)(t − t₀) = ∫ (T_drive − T_load) dτ,

    linear in (J, c, f), a constant torque T₀ (:data:`NCOL`) and the slide's momentum p₀ at t₀ (the encoder changes only once the shaft
    has turned through what is left of a count, so t₀ is late by up to a few milliseconds: p₀ takes up
    the impulse before it), with φ̇(t) from a central difference of the encoder (zero phase) and the
    torque integrated by the trapezoidal rule. This is the inverse dynamic model of the module
    docstring written as an integral equation (the integral methods of continuous-time identification:
    H. Garnier and L. Wang (eds.), *Identification of Continuous-time Models from Sampled Data*,
    Springer 2008, ch. 1): it needs φ̇ but not φ̈, so a record of short pulses, whose
    acceleration a low-pass would smear, gives as many equations as it has sliding samples, and no
    derivative of a noisy signal is taken.

    Parameters
    ----------
    phi : array
        Encoder angle [rad], uniform samples (one or more contiguous segments).
    torque : array
        Drive torque [N m], same samples.
    dt : float
        Sample interval [s].
    q : float
        Encoder quantum [rad].
    load : dict, optional
        The declared set-up's load on the shaft: ``prony_k``, ``nps_k`` (sliding friction, N m) and
        ``nps_spring`` (pre-load, N m), subtracted before the regression.
    segments : list of (start, stop), optional
        Contiguous segments (trials).

    Returns
    -------
    Idim
        J, c, f ≥ 0 from a bounded linear least squares (``scipy.optimize.lsq_linear``) on
        column-scaled regressors, with standard errors and the filtered signals of the record.

    Examples
    --------
    >>> import numpy as np
    >>> dt, J, c, f = 1e-4, 1e-5, 2e-5, 1e-3
    >>> t = np.arange(0, 20, dt); T = np.where(np.sin(2 * np.pi * 0.5 * t) > 0.3, 6e-3, 0.0)
    >>> T = T * np.sign(np.sin(2 * np.pi * 0.25 * t))
    >>> w = np.zeros_like(t); ph = np.zeros_like(t)
    >>> for k in range(1, len(t)):
    ...     if w[k-1] == 0 and abs(T[k-1]) <= f: w[k] = 0.0
    ...     else:
    ...         wn = w[k-1] + dt * (T[k-1] - c * w[k-1] - f * np.sign(w[k-1] or T[k-1])) / J
    ...         w[k] = 0.0 if w[k-1] * wn < 0 else wn
    ...     ph[k] = ph[k-1] + dt * w[k]
    >>> est = idim_ls(ph[::10], T[::10], 1e-3, 1e-7)
    >>> bool(abs(est.J / J - 1) < 0.1 and abs(est.c / c - 1) < 0.15 and abs(est.f / f - 1) < 0.1)
    True
    """
    load = load or {}
    n = len(phi)
    phi = np.asarray(phi, float)
    torque = np.asarray(torque, float)
    segments = segments or [(0, n)]
    h = max(1, int(round(SPEED_HALF_S / dt)))
    w = np.zeros(n)
    a = np.zeros(n)
    Tf = np.zeros(n)
    for s0, s1 in segments:
        _, w[s0:s1], a[s0:s1] = zero_phase_derivatives(phi[s0:s1], dt)
        Tf[s0:s1] = lowpass(torque[s0:s1], dt)
    kin = load.get("prony_k", 0.0) + load.get("nps_k", 0.0)
    spring = load.get("nps_spring", 0.0)
    rows, rhs, used = [], [], np.zeros(n, bool)
    episodes = slide_episodes(phi, dt, segments)
    for e, (j0, j1) in enumerate(episodes):
        seg_end = next(s1 for s0, s1 in segments if s0 <= j0 < s1)
        idx = np.arange(j0 + 1, j1 + 1)
        lo = np.maximum(idx - h, j0)
        hi = np.minimum(idx + h, seg_end - 1)
        om = (phi[hi] - phi[lo]) / ((hi - lo) * dt)
        s = float(np.sign(phi[j1] - phi[j0]))
        tt = (idx - j0) * dt
        Tint = np.concatenate([[0.0], np.cumsum(0.5 * (torque[j0:j1] + torque[j0 + 1 : j1 + 1]) * dt)])[1:]
        block = np.zeros((len(idx), NCOL + len(episodes)))
        block[:, 0], block[:, 1], block[:, 2], block[:, 3] = om, phi[idx] - phi[j0], s * tt, -tt
        block[:, 4] = torque[idx] - torque[j0]
        block[:, NCOL + e] = -1.0
        rows.append(block)
        rhs.append(Tint - (kin * s + spring) * tt)
        used[idx] = True
    T_ref0 = torque_reference(0.0, torque)
    if not rows or sum(len(r) for r in rows) < 20:
        return Idim(
            float("nan"),
            float("nan"),
            float("nan"),
            np.full(NCOL, np.nan),
            used,
            w,
            a,
            Tf - kin * np.sign(w) - spring,
            np.zeros(0),
            0.0,
            T_ref0,
            float("nan"),
            0,
            0.0,
        )
    A = np.concatenate(rows)
    y = np.concatenate(rhs)
    scale = np.sqrt(np.mean(A**2, axis=0))
    scale[scale == 0] = 1.0
    lo = np.r_[np.zeros(3), np.full(NCOL - 3 + len(episodes), -np.inf)]
    sol = lsq_linear(A / scale, y, bounds=(lo, np.inf), method="trf", lsmr_tol="auto")
    theta = sol.x / scale
    r = y - A @ theta
    dof = max(1, len(y) - len(theta))
    try:
        cov = np.linalg.pinv((A / scale).T @ (A / scale)) * float(r @ r) / dof
        se = (np.sqrt(np.clip(np.diag(cov), 0, None)) / scale)[:NCOL]
    except np.linalg.LinAlgError:
        se = np.full(NCOL, np.nan)
    om_ref = float(np.median(np.abs(A[:, 0])))
    return Idim(
        float(theta[0]),
        float(theta[1]),
        float(theta[2]),
        se,
        used,
        w,
        a,
        Tf - kin * np.sign(w) - spring,
        r,
        om_ref,
        torque_reference(float(theta[2]), torque),
        float(theta[3]),
        len(episodes),
        float(theta[4]),
    )
