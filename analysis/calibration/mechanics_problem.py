"""Mechanics-only calibration: the problem the round loop (:mod:`.rounds`) works on.

It holds a record cut into shooting windows (:mod:`.mechanics`), the data's own start values and units
(:mod:`.idim`), the residual's signatures (:mod:`.signatures`), and answers the round loop's questions:
which candidates, a fit of a set of effects, whether a candidate is consistent with the data and called
for by its structure, and what the sensors resolve.
"""

from __future__ import annotations

import math

import numpy as np

from benchctl.sim.effects import EFFECTS as LIBRARY
from analysis.calibration.mechanics import (
    ALL_EFFECTS,
    GENERIC_EFFECTS,
    KP,
    MECH_ABSORBED,
    MECH_EFFECTS,
    MECH_NOT_APPLICABLE,
    SUBSTEP_S,
    THESIS_SPEED_RAD_S,
    MechData,
    Scales,
    effect_report,
    fit,
    make_windows,
    on_bound,
)

ZOH_TOLERANCE = 0.15
"""A record whose drive lags its samples by half a sample within this many samples is taken as held
between samples (zero-order hold), not interpolated: a PLC writes its torque command once a cycle and
holds it, and the equation-error estimate of the lag finds 0.5 for such records."""

STATIC_EVIDENCE = 0.05
"""A static friction excess is supported when the shaft held a net torque at least this many torque units
(:func:`.idim.torque_reference`: the sliding friction) above the static level of the sliding friction
(:meth:`MechanicsProblem.held_torque`). The held maximum is the static level less what a ramp adds in the
20 ms before the encoder moves, so it errs low, never high beyond the median-filtered torque's noise
(≈ 0.04 mN m at the thesis' scale). Measured with the simulator's shaft model (seeds 3, 4): clean records
0.48–0.67 units below, the library's Coulomb excess (1 mN m over a 4 mN m sliding level) +0.10 and
+0.14, its Stribeck excess +0.8 and +0.9; the independent generator's clean records 0.2 below."""

HELD_NOISE_SIGMAS = 5.0
"""The held torque's maximum must exceed the static level by this many standard deviations of the held
torque's noise (:meth:`MechanicsProblem._held_noise`) besides :data:`STATIC_EVIDENCE`: the largest of a few
thousand noisy samples lies about 4 σ above their level, 5 keeps a margin. Independent generator, clean
records without a brake (white + AR(1) noise of 0.1 mN m on a 1.3 mN m friction): the maximum alone stood
0.05–0.11 torque units above the static level, against 0.13 needed at 4 σ; its records with half the
default static excess +0.22–0.69; the simulator's shaft model's Coulomb records +0.10 and +0.14 against
0.07 needed."""

HELD_SMOOTH_S = 0.051
"""Window of the running median that takes the drive's own course (rest levels, ramps) off the held
torque before its noise is measured [s]: five times the 11 ms median the torque went through."""

MAX_LAG_SAMPLES = 3.0
"""The drive's estimated lag is held within this many samples either way: more is not a lag of the
torque's measurement but a missing term (reported by :mod:`.signatures` as such)."""

SENSOR_TAU_MAX_S = 0.05
"""Largest torque-sensor time constant compensated [s]: a 3 Hz filter, slower than any load cell's
amplifier or an analogue terminal's filter setting; beyond it the torque record no longer shows the
drive's pulses (~15 ms) at all."""


def lead_compensate(T: np.ndarray, tau_s: float, dt: float, segments: list[tuple[int, int]]) -> np.ndarray:
    """The torque a first-order sensor of time constant ``tau_s`` saw, from what it recorded: ``T + τ dT/dt``.

    A load cell behind an amplifier's or an analogue terminal's low-pass records ``τ Ṫ_rec + T_rec = T``,
    so the torque that acted is ``T_rec + τ Ṫ_rec`` exactly. Integrated over a slide the lead term is
    ``τ ΔT_rec``, the form of the lag column of the IDIM-LS regression (:data:`.idim.NCOL`), which is what
    estimates τ; the shaft integrates the compensated torque, so the derivative's noise enters the
    predicted angle only as ``τ`` times the torque noise at a window's ends.

    Parameters
    ----------
    T : numpy.ndarray
        The recorded (denoised) drive torque [N m], the segments concatenated.
    tau_s : float
        The sensor's time constant [s].
    dt : float
        Sample interval [s].
    segments : list of (int, int)
        Contiguous segments as sample ranges [start, stop); the derivative does not cross them.

    Returns
    -------
    numpy.ndarray
        The compensated torque [N m], same shape.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> t = np.arange(4000) * 1e-3; T = np.sin(2 * np.pi * 2 * t)
    >>> a = np.exp(-1e-3 / 0.01); rec = lfilter([1 - a], [1, -a], T)
    >>> tau = 1e-3 * a / (1 - a)                      # the discrete filter's time constant
    >>> bool(np.max(np.abs(lead_compensate(rec, tau, 1e-3, [(0, 4000)])[100:] - T[100:])) < 2e-3)
    True
    """
    out = np.array(T, dtype=float)
    for a, b in segments:
        if b - a >= 2:
            out[a:b] = T[a:b] + tau_s * np.gradient(T[a:b], dt)
    return out


def estimation_bic(fr: dict, base: dict) -> float:
    """ΔBIC of fit ``fr`` against ``base`` on the estimation part (in-sample; Schwarz 1978):
    ``N_eff ln(SSE_fr / SSE_base) + (k_fr − k_base) ln N_eff`` with ``N_eff`` = the estimation sample
    count over the integrated correlation time of ``base``'s estimation residual
    (:func:`.residuals.correlation_time`, as :class:`.rounds.Scorer` does for the validation part).

    Parameters
    ----------
    fr : dict
        The fit judged, a result of :meth:`MechanicsProblem.fit`: its estimation angle residual [rad]
        under ``resid_est_score`` (weighted by :func:`score_weights`) or ``resid_est_full`` (unweighted),
        each ``{"phi": array}`` with NaN outside the windows, and ``n_params``.
    base : dict
        The fit it is compared with, the same keys. The weighted residuals are used when both fits
        have them, else the unweighted ones.

    Returns
    -------
    float
        ΔBIC (dimensionless); negative when ``fr`` describes the estimation part better.

    Examples
    --------
    >>> import numpy as np
    >>> e = np.sin(np.arange(4000) / 7.0) * 1e-3            # a smooth residual: few independent samples
    >>> base = {"resid_est_full": {"phi": e}, "n_params": 3}
    >>> better = {"resid_est_full": {"phi": 0.5 * e}, "n_params": 4}
    >>> estimation_bic(better, base) < -10
    True
    """
    from analysis.calibration.residuals import correlation_time

    key = "resid_est_score" if "resid_est_score" in base and "resid_est_score" in fr else "resid_est_full"
    eb = base[key]["phi"]
    ef = fr[key]["phi"]
    eb = eb[np.isfinite(eb)]
    ef = ef[np.isfinite(ef)]
    n_eff = max(10.0, len(eb) / correlation_time(eb))
    ratio = max(float(ef @ ef), 1e-300) / max(float(eb @ eb), 1e-300)
    return float(n_eff * math.log(ratio) + (fr["n_params"] - base["n_params"]) * math.log(n_eff))


# ------------------------------------------------------------------ adapter for the round loop
FORMULATION = (
    "multiple shooting: windows of at least {w} ms, cut where the shaft is at rest, re-initialised "
    "from the measured angle; a window that starts at rest starts stuck (true-stick Karnopp model, so stick phases are predicted as stick), "
    "one that starts in motion gets its initial speed as a nuisance parameter; "
    "estimation on the first {e:.0%} of the record, validation on the rest"
)


J_AGREEMENT = 0.05
"""The shooting fit's J and the IDIM-LS estimate's J agree when they differ by less than this fraction or
by less than two of the fit's σ; otherwise :meth:`MechanicsProblem.inertia_note` says so. The two read the
record differently: the equation error integrates the drive torque over each slide and frees each
slide's momentum, the shooting fit follows the torque's course between samples. Where the drive's edges
are faster than the sample interval, the course between samples is not in the record: on the
independent generator's clean records at 200 Hz (3 ms edges, 5 ms samples, no sensor noise) the
shooting J is 5–10 % low and the IDIM-LS J within 2 %, and with the same angles at 1 kHz and only the
torque sampled at 200 Hz the shooting J is 8.5 % low (docs/calibration.md)."""

NOISE_FLOOR_DRAWS = 3
"""Noise draws of :meth:`MechanicsProblem.resolution`'s Monte-Carlo term: each a validation of the fitted
model on the recorded torque plus a fresh white-noise record of the torque sensor's level (fixed seeds, so
a result is reproducible). Measured against 30 draws on two independent records (a sine drive through a
raised break-away, spread 19.8°; a friction test with a ripple, 0.38°): the three-draw estimate scatters by
17–25 % (1σ) and lies within 0.64–1.44 times the 30-draw value, fine for a gate of twenty times the floor
(:data:`analysis.calibration.MISFIT_FACTOR`)."""

TORQUE_MEDIAN_SAMPLES = 11
"""Running-median length [samples of 1 ms] applied to the recorded drive torque before it drives the
model. The load cell's noise enters a stick–slip model as an errors-in-variables bias: fed the raw
torque, the model shaft breaks away at the first noise peak on a ramp, which the fit answers with a
higher static level, and later rounds with a spurious ~0.1 mN m Coulomb or Stribeck excess. A running
median keeps what the drive does (steps, ramps, pulses of 6 ms and longer pass unchanged) and takes
white noise down to ≈ 0.38 σ (1.2533/√11). Scanned on synthetic records (seeds 3-6, five effects,
clean data, offset + ripple, a 0.05 mN m offset: 32 cases): without it 18 right, with 7 samples 24,
with 11 samples 25 (with `scipy.signal.medfilt`). A drive pulse shorter than 6 ms would be cut: lower this for
such records."""


def denoise_torque(T: np.ndarray, n: int = TORQUE_MEDIAN_SAMPLES) -> np.ndarray:
    """The recorded drive torque through a running median of ``n`` samples (odd; ``n`` ≤ 1: unchanged),
    ends padded with the end values so that a record's first and last samples keep their level.

    Parameters
    ----------
    T : numpy.ndarray
        Recorded drive torque [N m], shape (N,).
    n : int, optional
        Median length [samples] (default :data:`TORQUE_MEDIAN_SAMPLES`); an even ``n`` is raised to the
        next odd number. ``n`` ≤ 1 or a record shorter than ``n`` returns ``T`` itself.

    Returns
    -------
    numpy.ndarray
        The filtered torque [N m], shape (N,).

    Examples
    --------
    >>> import numpy as np
    >>> T = np.r_[np.zeros(20), np.full(8, 0.01), np.zeros(20)]   # an 8 ms pulse survives
    >>> bool(np.allclose(denoise_torque(T), T))
    True
    """
    from scipy.ndimage import median_filter

    if n <= 1 or len(T) < n:
        return T
    return median_filter(T, size=n | 1, mode="nearest")


def noise_growth_time(J: float, sigma_T_Nm: float, dt: float, q: float) -> float:
    """Time [s] after the shaft starts moving in a shooting window at which the drive torque's white noise,
    integrated twice through the shaft, has moved the predicted angle as far as the encoder's quantisation.

    A torque error of variance σ_T² per sample of ``dt`` is a random-walk impulse: the speed error's
    variance grows as σ_T² dt t / J², the angle error's as its integral, σ_φ²(t) = σ_T² dt t³ / (3 J²)
    (Jazwinski, *Stochastic Processes and Filtering Theory*, 1970, §7: the doubly integrated white
    noise). It equals the quantisation's σ_q² = q²/12 at ``t* = (3 J² σ_q² / (σ_T² dt))^(1/3)``
    (inf without torque noise).

    Parameters
    ----------
    J : float
        Shaft inertia [kg m²].
    sigma_T_Nm : float
        Standard deviation of the drive torque's white noise per sample [N m].
    dt : float
        Sample interval [s].
    q : float
        Encoder quantum [rad].

    Returns
    -------
    float
        ``t*`` [s]; ``math.inf`` when ``sigma_T_Nm`` or ``J`` is not positive.

    Examples
    --------
    >>> round(noise_growth_time(1.1e-5, 1e-4, 1e-3, 2 * 3.14159 / 2000) * 1e3)   # thesis shaft: ms
    31
    """
    if not (sigma_T_Nm > 0 and J > 0):
        return math.inf
    return (3.0 * J**2 * (q**2 / 12.0) / (sigma_T_Nm**2 * dt)) ** (1.0 / 3.0)


def score_weights(phi: np.ndarray, win, t_star: float, dt: float) -> np.ndarray:
    """Per-sample weights of the shooting residual for scoring (NaN outside the windows): the inverse of
    its expected spread relative to the encoder's quantisation, ``1/√(1 + (t/t*)³)``, with t the time since
    the encoder first moved in the window (since the window's start for a window that starts in motion)
    and ``t*`` from :func:`noise_growth_time`. A shooting residual is the sum of the angle a missing
    term moves and the twice-integrated torque noise; unweighted, its sum of squares is carried by the
    last few hundred ms of the longest slides, where the noise has grown to degrees, and an effect that
    shows at the start of a motion (a play taken up at a reversal, a break-away) is lost in it.
    Weighted, each sample counts by what it can tell (Aitken's generalised least squares, with the
    diagonal of the residual's covariance).

    Parameters
    ----------
    phi : numpy.ndarray
        Measured encoder angle [rad], shape (N,).
    win : Windows
        The shooting windows (:class:`.mechanics.Windows`) whose predicted samples get weights.
    t_star : float
        The noise growth time [s] (:func:`noise_growth_time`); ``math.inf`` gives every sample weight 1.
    dt : float
        Sample interval [s].

    Returns
    -------
    numpy.ndarray
        Weights (dimensionless, in (0, 1]), shape (N,), NaN outside the windows.
    """
    w = np.full(len(phi), np.nan)
    moved = np.diff(phi, prepend=phi[0]) != 0
    for s, L, rest in zip(win.start, win.length, win.rest):
        k = np.arange(s + 1, s + L + 1)
        k0 = s
        if rest:
            mv = np.nonzero(moved[s + 1 : s + L + 1])[0]
            k0 = s + 1 + int(mv[0]) if len(mv) else s + L + 1
        t = np.maximum(0.0, (k - k0) * dt)
        w[k] = 1.0 / np.sqrt(1.0 + (t / t_star) ** 3) if math.isfinite(t_star) else 1.0
    return w


BACKLASH_START_COUNTS = (1.5, 4.0, 6.0, 10.0, 15.0)
"""Further start values of a play's width, in encoder counts (at 2000 counts/rev: 0.27° … 2.7°), besides
the library's half a degree (2.8 counts there). The play's cost is flat in the width between count edges,
so each start ends near where it began: together they are a coarse search over the width, and the fit
kept is the one with the lowest *weighted* estimation cost (:func:`score_weights`): the play shows in the
first tens of milliseconds after a reversal, which the unweighted cost, carried by the twice-integrated
torque noise late in the long slides, does not see (a 0.5° play fitted at 0.12°, below one count)."""


SIGN_EVIDENCE = 0.25
"""A record is taken for one whose drive torque is counted the other way round than its angle when the
equation error of eq. (3.15) fitted to the negated torque is below this fraction of the one fitted to the
torque as recorded (RMS, IDIM-LS). A record of the right sign leaves a negated torque no way to
explain the slides: on 200 records of the independent generator (every effect, with and without the
Prony brake and the NPS load, 200 Hz to 10 kHz) the negated torque's equation error is 4.9 to several
hundred times the recorded one's, on the simulator's records 22–27 times; a record counted the other
way round shows the inverse (1/59 on the torque-offset record of seed 71, scale 3)."""


def _check_sign_convention(as_recorded, negated) -> None:
    """Refuse, saying how to mend it, a record whose torque turns the shaft against its angle's sense.

    benchctl counts ``torque_drive`` positive in the sense ``phi`` increases (eq. 3.15); a logger whose
    load cell or encoder counts the other way gives a record no positive J, c, f can fit. The IDIM-LS
    estimate of both signs tells which one the record holds (:data:`SIGN_EVIDENCE`).
    """
    from analysis.calibration.data import CalibrationDataError

    rms = lambda e: float(np.sqrt(np.mean(np.square(e.residual)))) if len(e.residual) else math.inf  # noqa: E731
    r_rec, r_neg = rms(as_recorded), rms(negated)
    if np.isfinite(negated.J) and negated.J > 0 and r_neg < SIGN_EVIDENCE * r_rec:
        raise CalibrationDataError(
            f"the drive torque turns the shaft against the sense its angle is counted in: with torque_drive negated "
            f"eq. (3.15) fits the slides with J {negated.J:.4g} kg m2 and an equation error of {r_neg:.3g} N m RMS, "
            f"as recorded only with J {as_recorded.J:.3g} kg m2 and {r_rec:.3g} N m. benchctl counts torque_drive "
            "positive where phi increases: import the record again with `--negate torque_drive` (or `--negate phi`)"
        )


class MechanicsProblem:
    """Mechanics-only calibration problem: (3.15) + mechanical effects on drive-torque data."""

    kind = "mechanics"
    outputs = ("phi",)
    refit_base = True
    """Every round first refits the current model from its own starting points (the current fit and the
    data's IDIM-LS J, c, f): a candidate's fit starts from both, so without this a 0.02 mN m Coulomb excess
    or a 0.1° play scored ΔBIC −21 / −16 only because its J, c, f had left the current model's local optimum."""
    pair_search = True
    """Fits are cheap here (seconds): a round without a significant single effect tries pairs
    (:func:`.rounds._best_pair`)."""

    def __init__(self, prep, window_ms: int = 250, est_fraction: float = 2 / 3):
        from analysis.calibration import idim, signatures
        from analysis.calibration.data import CalibrationDataError

        dt = float(getattr(prep, "dt_s", 1e-3))
        q = float(getattr(prep, "q_rad", 2 * math.pi / 2000))
        nmed = max(1, int(round(TORQUE_MEDIAN_SAMPLES * 1e-3 / dt))) | 1
        segs, Traw, phi, t = [], [], [], []
        n0 = 0
        for g in prep.trials:
            n = len(g)
            Tr = g["torque_drive"].to_numpy(float)
            Traw.append(Tr)
            phi.append(g["phi"].to_numpy(float))
            t.append(g["t"].to_numpy(float))
            segs.append((n0, n0 + n))
            n0 += n
        phi = np.concatenate(phi)
        Traw = np.concatenate(Traw)
        self._Traw, self._nmed, self._dt, self.segments = Traw, nmed, dt, segs
        wins = make_windows(phi, segs, q, window_ms, dt=dt)
        cut = int(round(est_fraction * n0))
        s = prep.setup
        nps = s.nps_load or {}
        fr = {
            "prony_s": s.prony_static_Nm,
            "prony_k": s.prony_kinetic_Nm,
            "nps_s": nps.get("static_Nm", 0.0),
            "nps_k": nps.get("kinetic_Nm", 0.0),
            "nps_spring": nps.get("spring_preload_Nm", 0.0),
        }
        est = idim.idim_ls(phi, Traw, dt, q, fr, segs)
        _check_sign_convention(est, idim.idim_ls(phi, -Traw, dt, q, fr, segs))
        if not (np.isfinite(est.J) and est.J > 0):
            raise CalibrationDataError(
                f"the record has {est.slides} slide(s) from rest to estimate the shaft's inertia from: the drive "
                "must start the shaft from rest several times (pulses or ramps through break-away, both ways)"
            )
        self.idim = est
        self.scales = Scales(est.J, est.c, est.f, est.torque_ref, max(est.omega_ref, 1e-9))
        nsub = max(1, int(math.ceil(dt / SUBSTEP_S - 1e-9)))
        self.sensor_tau_s = 0.0
        if est.lag_s < -MAX_LAG_SAMPLES * dt:  # the recorded torque lags the shaft: a filtered sensor
            self.sensor_tau_s = float(min(-est.lag_s, SENSOR_TAU_MAX_S))
            self.lag_s = 0.0
        else:
            self.lag_s = float(np.clip(est.lag_s, -MAX_LAG_SAMPLES * dt, MAX_LAG_SAMPLES * dt))
        self.md = MechData(
            np.concatenate(t),
            self.model_torque(Traw),
            phi,
            q,
            fr,
            wins.take(wins.start < cut),
            wins.take(wins.start >= cut),
            nsub=nsub,
            dt=dt,
            scales=self.scales,
            harmonics={},
            lag_s=self.lag_s,
            zoh=bool(abs(self.lag_s / dt - 0.5) < ZOH_TOLERANCE),
        )
        self.formulation = FORMULATION.format(w=window_ms, e=est_fraction)
        self.notes = [
            f"start values from the data (IDIM-LS on {est.slides} slides from rest): J {est.J:.4g} kg m2, "
            f"c {est.c:.4g} N m s, f {est.f:.4g} N m; bounds relative to them",
            f"the drive torque acts {self.lag_s * 1e3:.3g} ms after its samples (estimated with J, c, f: "
            f"{self.lag_s / dt:.2f} samples): "
            + ("held between samples (zero-order hold)" if self.md.zoh else "interpolated between samples"),
        ]
        if self.sensor_tau_s:
            self.notes[-1] = (
                f"the recorded drive torque lags the shaft by {-est.lag_s * 1e3:.3g} ms (IDIM-LS, "
                f"{-est.lag_s / dt:.2f} samples, beyond the {MAX_LAG_SAMPLES:g} samples of a sampling "
                f"offset): taken for the torque sensor's low-pass filter, time constant "
                f"{self.sensor_tau_s * 1e3:.3g} ms, and compensated (T + τ dT/dt; a pure delay of the "
                f"torque is compensated by the same term to first order)"
            )
        if s.prony_static_Nm or s.prony_kinetic_Nm or nps:
            self.notes.append("the Prony brake / NPS load of the set-up is part of the model (known, not fitted)")
        if self.md.est.n < 5 or self.md.val.n < 3:
            raise CalibrationDataError("too little data for an estimation and a validation part")
        # the residual's structure before any candidate: which generic candidates to propose, at which harmonic
        self.signatures_nominal = signatures.analyse(self, None)
        # how far the drive torque's noise carries the predicted angle: the weights of the scored residuals
        # (the recorded torque's white noise, robustly from its second differences — a drive's steps do not
        # count —, before the running median: the median keeps the noise's low frequencies, which are what
        # the shaft integrates, and takes the high ones the differences would see)
        d2 = np.diff(Traw, 2)
        self.torque_noise_Nm = (
            float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0)) if len(d2) > 10 else 0.0
        )
        self.t_star_s = noise_growth_time(est.J, self.torque_noise_Nm, dt, q)
        self._w_est = score_weights(phi, self.md.est, self.t_star_s, dt)
        self._w_val = score_weights(phi, self.md.val, self.t_star_s, dt)
        self.md.harmonics.update(signatures.harmonics_for(self.signatures_nominal))

    def candidates(self) -> list[str]:
        from analysis.calibration.signatures import proposals

        props = [e for e in proposals(self.signatures_nominal) if e not in self.not_applicable()]
        return list(MECH_EFFECTS) + [e for e in GENERIC_EFFECTS if e in self.md.harmonics] + props

    def _load_has_static_excess(self) -> bool:
        """Does the declared set-up hold the shaft harder at rest than it brakes it sliding (a Prony brake or
        NPS load whose static level is above its kinetic one)?"""
        fr = self.md.setup_friction
        return fr.get("prony_s", 0.0) > fr.get("prony_k", 0.0) or fr.get("nps_s", 0.0) > fr.get("nps_k", 0.0)

    def not_applicable(self) -> dict[str, str]:
        out = {e: "acts on the pneumatics: not visible on mechanics-only data" for e in MECH_NOT_APPLICABLE}
        out.update(
            {
                e: f"same term as {p} of (3.15) on this data: absorbed by the fit of {p}"
                for e, p in MECH_ABSORBED.items()
            }
        )
        if not self._load_has_static_excess():
            # f scales by 1 + a one way: f(1 + a/2) both ways and a constant torque −a f/2, at rest and sliding
            out["asymmetric_friction"] = (
                "same model as torque_offset on this set-up (no load whose static level "
                "exceeds its sliding one): a friction stronger one way is an offset plus "
                "a symmetric friction, at rest and sliding"
            )
        return out

    def fit(self, effects: tuple[str, ...], start=None) -> dict:
        """Fit J, c, f and ``effects`` on the estimation windows (:func:`.mechanics.fit`), for the round loop.

        From ``start``, the fit is also run from the data's own J, c, f and the lower cost kept; a newly
        added Stribeck friction is also started at a slow and a fast Stribeck speed, a newly added play at
        :data:`BACKLASH_START_COUNTS` (the lowest weighted estimation cost kept).

        Parameters
        ----------
        effects : tuple of str
            The model's effects; when ``start`` is given, its effects must be the leading ones.
        start : dict, optional
            A fit result of this method (``effects``, ``theta``) to start from: its values for its own
            parameters, :meth:`_guess` for the new effects' ones. None: :meth:`.mechanics.MechData.start`.

        Returns
        -------
        dict
            ``effects``, ``theta``, ``params`` (J [kg m2], c [N m s], f [N m]: value, se, unit),
            ``effect_params`` (:func:`.mechanics.effect_report` of each effect), ``n_params``, ``cost_est``
            (the estimation sum of squares [rad²]), ``on_bound`` (:func:`.mechanics.on_bound`), and the
            angle residuals [rad] as ``{"phi": array}``: ``resid_val`` and ``y_val`` (the measured angle
            increment since each validation window's start) on the validation samples, ``resid_score``
            (weighted by :func:`score_weights`), ``resid_est_score`` (weighted) and ``resid_est_full``,
            ``resid_val_full`` over the whole record (NaN outside the windows).
        """
        md = self.md
        theta0 = None
        if start is not None:
            theta0 = np.concatenate(
                [
                    start["theta"][: 3 + sum(len(ALL_EFFECTS[e]) for e in start["effects"])],
                    [g for e in effects[len(start["effects"]) :] for g in self._guess(e, start)],
                ]
            )
        f = fit(md, tuple(effects), theta0)
        if theta0 is not None:
            # also from the data's own J, c, f: an effect the current model lacks may have pulled its J and f
            # into a local optimum the candidate's fit cannot leave from there (offset + ripple, seed 5:
            # J at half its value, f 2.5x, and neither candidate significant from that start)
            t1 = theta0.copy()
            t1[:3] = [self.scales.J, self.scales.c, self.scales.f]
            g = fit(md, tuple(effects), t1)
            if g.cost < f.cost:
                f = g
        if "stribeck_friction" in effects[len(start["effects"]) if start else 0 :]:
            # the Stribeck speed makes the cost multi-modal: try a slow and a fast start as well
            j = 3 + sum(len(ALL_EFFECTS[e]) for e in effects[: effects.index("stribeck_friction")])
            ks = self.scales.speed / THESIS_SPEED_RAD_S
            for vs in (1.0 * ks, 20.0 * ks):
                t0 = f.theta.copy()
                t0[j + 1] = vs
                g = fit(md, tuple(effects), t0)
                if g.cost < f.cost:
                    f = g
        if "backlash" in effects[len(start["effects"]) if start else 0 :]:
            # the play's cost is flat in the gap over the encoder counts the shaft turns within it: a start
            # settles wherever the nearest count edge leaves it; the starts are a search over the width,
            # judged where the play shows (BACKLASH_START_COUNTS)
            j = 3 + sum(len(ALL_EFFECTS[e]) for e in effects[: effects.index("backlash")])
            base = f
            best = self._weighted_est_cost(f)
            for counts in BACKLASH_START_COUNTS:
                t0 = base.theta.copy()
                t0[j] = math.degrees(counts * md.q)
                g = fit(md, tuple(effects), t0)
                wg = self._weighted_est_cost(g)
                if wg < best:
                    f, best = g, wg
        th, se = f.theta, f.se
        params = {
            "J": {"value": th[0], "se": se[0], "unit": "kg m2"},
            "c": {"value": th[1], "se": se[1], "unit": "N m s"},
            "f": {"value": th[2], "se": se[2], "unit": "N m"},
        }
        eff = {}
        j = 3
        for e in effects:
            k = len(ALL_EFFECTS[e])
            eff[e] = effect_report(e, th[j : j + k], se[j : j + k], md.harmonics.get(e))
            j += k
        vm = np.isfinite(f.resid_val)
        y = md.phi_mid
        # fit % on the angle increment within each window (the absolute angle would flatter the fit)
        start_val = np.full(len(y), np.nan)
        for s, L in zip(md.val.start, md.val.length):
            start_val[s + 1 : s + L + 1] = y[s]
        return {
            "effects": tuple(effects),
            "theta": th,
            "params": params,
            "effect_params": eff,
            "n_params": f.n_params,
            "cost_est": f.cost,
            "on_bound": on_bound(
                md.specs(tuple(effects)),
                th,
                ["J", "c", "f"] + [f"{e}.{q.name}" for e in effects for q in ALL_EFFECTS[e]],
            ),
            "resid_val": {"phi": f.resid_val[vm]},
            "y_val": {"phi": (y - start_val)[vm]},
            "resid_score": {"phi": (f.resid_val * self._w_val)[vm]},
            "resid_est_score": {"phi": f.resid_est * self._w_est},
            "resid_est_full": {"phi": f.resid_est},
            "resid_val_full": {"phi": f.resid_val},
        }

    def _weighted_est_cost(self, f) -> float:
        """Sum of squares of a low-level fit's estimation residual weighted by :func:`score_weights` [rad²]."""
        return float(np.nansum((f.resid_est * self._w_est) ** 2))

    def fit_without(self, fit: dict, effect: str) -> dict:
        """``fit``'s model without ``effect``, refitted from ``fit``'s other parameters (and, as every fit,
        from the data's own J, c, f): the backward step of :func:`.rounds.run_rounds`.

        Parameters
        ----------
        fit : dict
            A fit result of :meth:`fit` (``effects``, ``theta``).
        effect : str
            The effect to leave out, one of ``fit["effects"]``.

        Returns
        -------
        dict
            The refitted model, as :meth:`fit` returns it.
        """
        effects = tuple(e for e in fit["effects"] if e != effect)
        keep, j = [0, 1, 2], 3
        for e in fit["effects"]:
            k = len(ALL_EFFECTS[e])
            if e != effect:
                keep += range(j, j + k)
            j += k
        return self.fit(effects, start={"effects": effects, "theta": np.asarray(fit["theta"])[keep]})

    def _guess(self, effect: str, base: dict | None) -> list[float]:
        """Start values of an effect's parameters: the scaled library guess, and for a static friction
        excess the excess the data show at rest over ``base`` (:meth:`held_torque`; a ramp's last 20 ms
        make it err low), at least a tenth of the torque unit. A harmonic effect (the ripple, a periodic
        torque, a friction varying with the angle) starts at the sine/cosine pair the equation error of
        ``base`` shows at its harmonic (:func:`.signatures.analyse`: a linear least-squares estimate, so
        the shooting fit starts in the basin of the phase the data hold rather than at zero amplitude,
        where every phase is equally near and the stick–slip cost leads the fit to the wrong one)."""
        g = list(self.scales.guess(effect))
        if effect in ("coulomb_friction", "stribeck_friction"):
            g[0] = max(self.held_torque(base)["excess_Nm"], 0.1 * self.scales.torque)
        fam = self._signature_family(effect)
        if fam is not None:
            row = self._signatures(base)["families"].get(fam)
            if row and len(row.get("coef", ())) == 2:
                # a torque periodic in the angle is missing as -coef (the family's columns enter the
                # equation error with the sign of the drive's impulse); a dry friction varying with it
                # opposes the motion, so its sine/cosine pair is +coef
                sign = 1.0 if fam.startswith("friction harmonic ") else -1.0
                g = [sign * row["coef"][0], sign * row["coef"][1]]
        return g

    def _signature_family(self, effect: str) -> str | None:
        """The sine/cosine signature family whose equation-error coefficients estimate a harmonic effect's
        pair (the start of its shooting fit): a library effect's own harmonic family
        (:attr:`~benchctl.sim.effects.base.Effect.families`, ``harmonic 5`` for the ripple), a generic
        one's at the harmonic the signatures found (``periodic_torque``, ``position_friction``); None for
        the other effects."""
        if effect in LIBRARY:
            fams = [f for f in LIBRARY[effect].families if f.startswith(("harmonic ", "friction harmonic "))]
            return fams[0] if len(fams) == 1 else None
        k = (self.md.harmonics or {}).get(effect)
        if not k:
            return None
        return {"periodic_torque": f"harmonic {k}", "position_friction": f"friction harmonic {k}"}.get(effect)

    def _signatures(self, fit: dict | None) -> dict:
        """:func:`.signatures.analyse` of a fit's equation error (cached per fitted model)."""
        from analysis.calibration import signatures

        if fit is None or not fit.get("effects"):
            return self.signatures_nominal
        key = (tuple(fit["effects"]), np.asarray(fit["theta"]).tobytes())
        cache = self.__dict__.setdefault("_sig_cache", {})
        if key not in cache:
            cache[key] = signatures.analyse(self, fit)
        return cache[key]

    def held_torque(self, fit: dict | None) -> dict:
        """Static friction seen at rest: the largest net torque the shaft held without moving (the drive,
        through the running median, plus the fit's torques at the rest angle — offset, ripple, periodic
        torque — minus the NPS spring), against the
        static level of the fit's model. A shaft at rest holds any torque up to its static level and
        breaks away above it, so on a ramp through break-away this maximum *is* the static level; a
        static friction above the sliding level (a Coulomb or Stribeck excess) shows as a held torque
        above the static level of the sliding friction measured on the slides (the IDIM-LS f: a fit's own
        f may have risen to mimic the excess) plus the set-up's static levels and the fit's excess. Samples count as held when the encoder stands still 40 ms
        before and 20 ms after them (after a break-away the shaft crosses a count within ~13 ms on the
        slowest ramps of a friction test, so these samples precede it).

        Parameters
        ----------
        fit : dict or None
            A fit result of :meth:`fit` (``effects``, ``theta``); None: the nominal model at the data's
            IDIM-LS J, c, f.

        Returns
        -------
        dict
            ``held_Nm``: the held net torque's magnitude at the sample where it most exceeds the static
            level [N m]; ``static_model_Nm``: that static level there [N m]; ``excess_Nm``: their difference
            [N m]; ``noise_Nm``: the held torque's noise (:meth:`_held_noise`) [N m]. The first three are
            NaN (and the noise 0) when no sample is held.
        """
        md = self.md
        n = len(md.phi)
        kb, ka = max(2, int(round(0.04 / md.dt))), max(1, int(round(0.02 / md.dt)))
        d = np.diff(md.phi, prepend=md.phi[0]) != 0
        cm = np.concatenate([[0], np.cumsum(d)])
        idx = np.arange(n)
        still = (cm[np.minimum(n, idx + ka + 1)] - cm[np.maximum(0, idx - kb) + 1] == 0) & (idx >= kb)
        P = md.rows(
            fit["theta"] if fit else np.array([self.scales.J, self.scales.c, self.scales.f]),
            tuple(fit["effects"]) if fit else (),
        )[0]
        from analysis.calibration.signatures import model_torque

        if not still.any():
            return {
                "held_Nm": float("nan"),
                "static_model_Nm": float("nan"),
                "excess_Nm": float("nan"),
                "noise_Nm": 0.0,
            }
        ph = md.phi[still]
        # the fit's torques at the rest angle (offset, ripple, periodic torque) act on the held shaft too
        net = md.torque[still] + model_torque(self, fit, ph, np.zeros_like(ph)) - P[KP["nps_spring"]]
        # the sliding level from the slides (the IDIM-LS f, estimated with a constant torque: neither the
        # static behaviour nor an offset biases it; for a fit with effects, the slides' f with the fit's
        # effect torques taken off, which a ripple would otherwise bias), plus what the set-up and the
        # model add at rest
        f_slide = self.idim.f
        if fit is not None and fit.get("effects"):
            f_slide = self._signatures(fit).get("baseline", {}).get("f", f_slide)
        ts = (
            f_slide
            + P[KP["coul_s"]]
            + P[KP["str_s"]]
            + P[KP["prony_s"]]
            + P[KP["nps_s"]]
            + (P[KP["pf_s"]] * np.sin(P[KP["pf_n"]] * ph) + P[KP["pf_c"]] * np.cos(P[KP["pf_n"]] * ph))
        )
        # a dry friction stronger towards +φ holds more torque pushing that way
        tk0 = P[KP["f"]] + P[KP["coul_k"]] + P[KP["str_k"]] + P[KP["prony_k"]] + P[KP["nps_k"]]
        if P[KP["asym"]] and tk0 > 0:
            ts = ts * np.where(net > 0, 1.0 + P[KP["asym"]] / tk0, 1.0)
        ts = np.broadcast_to(ts, net.shape)
        k = int(np.argmax(np.abs(net) - ts))
        return {
            "held_Nm": float(abs(net[k])),
            "static_model_Nm": float(ts[k]),
            "excess_Nm": float(abs(net[k]) - ts[k]),
            "noise_Nm": self._held_noise(still),
        }

    def _held_noise(self, still: np.ndarray) -> float:
        """The noise of the (median-filtered) drive torque while the shaft is held: the torque less its
        running median over :data:`HELD_SMOOTH_S` (which follows rests and ramps alike), 1.4826 × the median
        absolute deviation over the held samples. The maximum of the held torque carries this noise's
        largest excursion (about 4 σ over a few thousand samples; more than a white load cell's when
        its noise is coloured and passes the median)."""
        from scipy.ndimage import median_filter

        md = self.md
        if still.sum() < 20:
            return 0.0
        k = max(3, int(round(HELD_SMOOTH_S / md.dt))) | 1
        r = (md.torque - median_filter(md.torque, size=k, mode="nearest"))[still]
        return float(1.4826 * np.median(np.abs(r - np.median(r))))

    def support(self, effect: str, base: dict | None) -> dict:
        """Does the data's own structure call for ``effect`` on top of ``base``? The signature of the
        effect in ``base``'s equation error (:mod:`.signatures`), or for a static friction excess the
        held torque above ``base``'s static level (:meth:`held_torque`, at least
        :data:`STATIC_EVIDENCE` torque units); the play has no sliding signature and is judged by the
        shooting fit alone.

        Parameters
        ----------
        effect : str
            The candidate effect.
        base : dict or None
            The fit it would be added to (a result of :meth:`fit`); None: the nominal model.

        Returns
        -------
        dict
            ``supported`` (bool) and ``evidence`` (str: the signature's share of the equation error and its
            p-value, or the held torque against the static level). An effect without a signature test
            (the play, ...) is supported.
        """
        sig = self._signatures(base)
        fam = sig.get("families", {})
        h = self.md.harmonics.get(effect)
        lib = LIBRARY.get(effect)
        if lib is not None:
            evidence = lib.evidence
            wanted = list(lib.families) if evidence == "family" else None
        else:  # the generic candidates: each is called for by its own family
            evidence = "family"
            wanted = {
                "asymmetric_friction": ["constant"],
                "periodic_torque": [f"harmonic {h}"],
                "position_friction": [f"friction harmonic {h}"],
            }.get(effect)
        if wanted is not None:
            hit = [k for k in wanted if fam.get(k, {}).get("significant")]
            if hit:
                v = fam[hit[0]]
                return {
                    "supported": True,
                    "evidence": f"{hit[0]}: {100 * v['share']:.0f} % of the equation error, p {v['p']:.1g}",
                }
            v = fam.get(wanted[0], {})
            return {
                "supported": False,
                "evidence": f"{wanted[0]} not in the equation error (share "
                f"{100 * v.get('share', 0.0):.1f} %, p {v.get('p', 1.0):.2g})",
            }
        if evidence == "held_torque":
            ht = self.held_torque(base)
            need = STATIC_EVIDENCE * self.scales.torque + HELD_NOISE_SIGMAS * ht["noise_Nm"]
            ok = ht["excess_Nm"] > need
            txt = (
                f"held torque {ht['held_Nm']:.4g} N m against a static level of {ht['static_model_Nm']:.4g} N m "
                f"({ht['excess_Nm'] / self.scales.torque:+.2f} torque units; needs {need / self.scales.torque:.2f}: "
                f"{HELD_NOISE_SIGMAS:g} σ of the held torque's noise and {STATIC_EVIDENCE:g})"
            )
            # a friction excess that decays with speed shows in the slides as the low-speed family; a friction
            # growing as |φ̇|^½ (the speed^0.5 family) is the opposite curvature and calls for no Stribeck term
            if effect == "stribeck_friction" and not ok and fam.get("low speed", {}).get("significant"):
                return {"supported": True, "evidence": f"low speed in the equation error; {txt}"}
            return {"supported": bool(ok), "evidence": txt}
        return {"supported": True, "evidence": "no signature in the sliding equation: judged by the shooting fit"}

    def inertia_note(self, fit: dict) -> list[str]:
        """A note when the fit's J and the data's IDIM-LS J disagree (:data:`J_AGREEMENT`), else nothing.

        Parameters
        ----------
        fit : dict
            A fit result of :meth:`fit`; its ``params["J"]`` value [kg m²] and standard error are read.

        Returns
        -------
        list of str
            One note, or an empty list when they agree or either J is not finite (or the IDIM-LS J not
            positive).
        """
        J = fit["params"]["J"]["value"]
        se = fit["params"]["J"].get("se") or 0.0
        Ji = self.idim.J
        if not (np.isfinite(J) and np.isfinite(Ji) and Ji > 0):
            return []
        d = J / Ji - 1.0
        if abs(d) < J_AGREEMENT or abs(J - Ji) < 2.0 * se:
            return []
        return [
            f"J from the shooting fit ({J:.4g} kg m2) is {100 * abs(d):.0f} % {'below' if d < 0 else 'above'} the "
            f"equation-error estimate ({Ji:.4g} kg m2), more than twice its σ ({se:.2g}): where the drive torque "
            f"changes faster than the {self.md.dt * 1e3:.3g} ms between its samples, its course between them is "
            "not in the record and the shooting fit's J errs; record faster, or read J from both"
        ]

    def model_torque(self, T_raw: np.ndarray) -> np.ndarray:
        """The torque the shaft model is driven by, from a recorded one: the running median of each segment
        (:func:`denoise_torque`) and, for a low-passed sensor, its compensation (:func:`lead_compensate`).

        Parameters
        ----------
        T_raw : numpy.ndarray
            A drive torque record [N m] of the record's length, the segments concatenated.

        Returns
        -------
        numpy.ndarray
            The model's drive torque [N m], same shape.
        """
        T = np.concatenate([denoise_torque(T_raw[a:b], self._nmed) for a, b in self.segments])
        if self.sensor_tau_s:
            T = lead_compensate(T, self.sensor_tau_s, self._dt, self.segments)
        return T

    def resolution(self, fit: dict | None = None, draws: int = NOISE_FLOOR_DRAWS) -> dict:
        """What the sensors explain of an angle error [rad]: the largest of the encoder's quantisation
        (q/√12), the drive torque's noise carried through the shaft over a window (σ_T·t_w²/(2J)·1/√(t_w/dt),
        the angle of a random-walk torque impulse, t_w = 0.25 s) and, given a fitted model, the spread that
        noise causes in this record's validation (Monte Carlo).

        σ_T is the recorded torque's white noise per sample (``torque_noise_Nm``: 1.4826 × the median absolute
        deviation of its second differences over √6, so that the drive's own steps and ramps do not count).
        The random walk is the spread of a slide; where the drive passes slowly through break-away (a slow
        sinusoid near its crest) the noise moves the instant the model breaks away and the whole slide after
        it, which only a simulation measures: the model is validated ``draws`` times on the recorded torque
        plus fresh white noise of σ_T, through the same median and compensation (:meth:`model_torque`), and
        the RMS of the predicted angle's change over the validation samples is the spread (a model that
        fits leaves an error of about that size: the recorded torque's own noise moved it the same way).

        Parameters
        ----------
        fit : dict, optional
            A fit result of :meth:`fit` (``theta``, ``effects``); None leaves out the Monte-Carlo term.
        draws : int, optional
            Noise draws of the Monte-Carlo term (default :data:`NOISE_FLOOR_DRAWS`).

        Returns
        -------
        dict
            ``angle_rad`` (the floor), ``quantisation_rad``, ``random_walk_rad``, ``noise_spread_rad`` (NaN
            without a fit) [rad] and ``torque_noise_Nm``.
        """
        md = self.md
        sig_T = self.torque_noise_Nm
        tw = 0.25
        from_torque = sig_T * math.sqrt(tw * md.dt) * tw / (2 * max(self.scales.J, 1e-300))
        spread = float("nan")
        if fit is not None and sig_T > 0 and draws > 0:
            import dataclasses

            from analysis.calibration.mechanics import validate

            pred0 = fit["resid_val_full"]["phi"] + md.phi_mid  # the fit's own validation, predicted
            sq, n = 0.0, 0
            for k in range(draws):
                noise = np.random.default_rng(1000 + k).standard_normal(len(self._Traw)) * sig_T
                mdk = dataclasses.replace(md, torque=self.model_torque(self._Traw + noise))
                _, pk = validate(mdk, fit["theta"], tuple(fit["effects"]))
                d = (pk - pred0)[np.isfinite(pk) & np.isfinite(pred0)]
                sq += float(np.sum(d**2))
                n += len(d)
            spread = math.sqrt(sq / n) if n else float("nan")
        floor = max(md.q / math.sqrt(12.0), from_torque, spread if math.isfinite(spread) else 0.0)
        return {
            "angle_rad": floor,
            "quantisation_rad": md.q / math.sqrt(12.0),
            "random_walk_rad": from_torque,
            "noise_spread_rad": spread,
            "torque_noise_Nm": sig_T,
        }

    def consistent(self, fr: dict, current: dict, effect: str, scale: dict) -> dict:
        """Tests besides the validation score, all required:

        * **Most windows** (:func:`.rounds.window_verdict` on the angle-error sum of squares of each
          validation window): a missing effect shows in every window that exercises it.
        * **The estimation part agrees** (:func:`estimation_bic`): the candidate must also be significant
          in-sample, by the same BIC criterion (ΔBIC < −``rounds.DELTA_MIN``) on the estimation windows
          it was fitted to, with N_eff from the correlation time of the compared model's estimation
          residual. A real effect improves the fit of the data it was fitted to; a chance gain on the
          validation part from a refit whose stick–slip timing happens to suit it does not. On synthetic
          records (seeds 3–7) judged without this test, every effect added after the right one has an
          estimation cost ratio of 0.64–1.16 (six of seven above 0.92: ΔBIC_est > −5), every effect in
          the data 0.0001–0.71.
        * **A play is resolved**: its fitted width exceeds one encoder count.

        Parameters
        ----------
        fr : dict
            The candidate's fit (a result of :meth:`fit`).
        current : dict
            The fit it is compared with, the same keys.
        effect : str
            The candidate effect.
        scale : dict
            Output name to the nominal model's validation RMS (:attr:`.rounds.Scorer.scale`); not used by
            this problem.

        Returns
        -------
        dict
            :func:`.rounds.window_verdict`'s ``windows_better``, ``windows_worse``, ``windows``;
            ``delta_score_est`` (:func:`estimation_bic`); ``consistent`` (bool, all tests passed); for the
            play also ``size`` (its fitted gap [deg]), ``resolution`` (one encoder count [deg]) and
            ``size_unit``.
        """
        from analysis.calibration.rounds import DELTA_MIN, window_verdict

        def costs(f):
            e = f["resid_val_full"]["phi"]
            return np.array(
                [np.nansum(e[a + 1 : a + L + 1] ** 2) for a, L in zip(self.md.val.start, self.md.val.length)]
            )

        out = window_verdict(costs(fr), costs(current))
        d = estimation_bic(fr, current)
        out.update({"delta_score_est": d, "consistent": out["consistent"] and d < -DELTA_MIN})
        if effect == "backlash":
            # a play narrower than one encoder count is not resolved: it only moves where the count edges
            # fall at a reversal, the quantisation's phase (simulator record, offset + ripple: a 0.08° play
            # scored ΔBIC −24 on the weighted residual, 12 windows better and 12 worse)
            gap = abs(float(fr["effect_params"]["backlash"]["gap_deg"]["value"]))
            res = math.degrees(self.md.q)
            out.update({"size": gap, "resolution": res, "size_unit": "deg"})
            out["consistent"] = out["consistent"] and gap > res
        return out

    def regressors(self, fitres) -> dict:
        """Signals on the validation samples for the diagnosis (speed from the model prediction).

        Parameters
        ----------
        fitres : dict
            A fit result of :meth:`fit`; its ``resid_val_full["phi"]`` marks the validation samples.

        Returns
        -------
        dict
            ``mask``: the validation samples (bool, shape (N,)); on them ``omega``: the speed [rad/s] as the
            gradient of the measured angle after a ±10 ms running mean; ``phi``: the measured angle [rad];
            ``input``: ``{"torque_drive": ...}`` the drive torque through the running median [N m].
        """
        md = self.md
        m = np.isfinite(fitres["resid_val_full"]["phi"])
        k = max(1, int(round(0.01 / md.dt)))
        sm = np.convolve(md.phi, np.ones(2 * k + 1) / (2 * k + 1), mode="same")
        om = np.gradient(sm, md.dt)
        return {"mask": m, "omega": om[m], "phi": md.phi[m], "input": {"torque_drive": md.torque[m]}}
