"""Mechanics model of eq. (3.15) and its fit on mechanics-only data (drive torque in, angle out).

J φ̈ = T_drive − f S(φ̇) − c φ̇ (+ the mechanical effects of the library), with
the shaft integrated with true stick (the same Karnopp scheme as
:mod:`benchctl.sim.friction` / the compiled kernel): a shaft at rest stays at
rest while |T| ≤ break-away, so stick phases are predicted as stick, not fitted
as slow motion.

Formulation: **multiple shooting** on short windows. The record is cut into
windows of ``window_ms``; each window is simulated from the measured angle at its
start. A window that starts at rest (encoder still for ``rest_ms``) starts
stuck with zero speed; one that starts in motion gets its initial speed as a
nuisance parameter (fitted with the model, never reported). The residual is the
predicted encoder-wheel angle minus the measured one (+ half a count, the mean
of the floor quantiser). Because windows are independent, the Jacobian columns
of all initial speeds come from **one** perturbed simulation row.

Parameter vector of the kernel (one row per candidate / Jacobian column), see
:data:`KP`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb

from benchctl.sim.effects import EFFECTS as LIBRARY
from benchctl.sim.effects import FitParam, mechanical_effects
from benchctl.sim.effects.base import sin_cos_report
from benchctl.sim.effects.backlash import coupling_play
from benchctl.sim.friction import karnopp_step
import numpy as np
from scipy import sparse
from scipy.optimize import least_squares

_KNAMES = [
    "J",
    "c",
    "f",
    "offset",
    "coul_s",
    "coul_k",
    "str_s",
    "str_k",
    "str_v",
    "visc",
    "rip_s",
    "rip_c",
    "backlash",
    "prony_s",
    "prony_k",
    "nps_s",
    "nps_k",
    "nps_spring",
    "per_s",
    "per_c",
    "per_n",
    "pf_s",
    "pf_c",
    "pf_n",
    "asym",
]
KP = {n: i for i, n in enumerate(_KNAMES)}
NKP = len(_KNAMES)
NV = 5


@nb.njit(cache=True, nogil=True)
def _simulate(P, Tin, wstart, wlen, wheel0, sdir0, omega0, stuck0, nsub, dt_sample, lag_samples, zoh, out):
    """Simulate every window for every parameter row.

    P (R, NKP); Tin (N,) drive torque per sample of ``dt_sample`` [s], linear between samples (a
    sampled torque is the value at the sample's instant: the first-order hold reconstructs it without
    the half-sample lag of a zero-order hold), acting ``lag_samples`` samples after its samples (the
    record's own lag, :attr:`.idim.Idim.lag_s`), or with ``zoh`` held over each sample (a record whose
    lag is half a sample: a torque commanded and held, as a PLC outputs it); windows w start at
    sample ``wstart[w]`` and predict samples wstart+1 .. wstart+wlen; ``wheel0``
    the wheel angle at the start, ``sdir0`` the side of the coupling play (sign of
    the last motion); ``omega0`` (R, W) the initial speed; ``out`` (R, N) gets the
    predicted wheel angle (NaN where not predicted).
    """
    R = P.shape[0]
    W = wstart.shape[0]
    N = Tin.shape[0]
    dt = dt_sample / nsub
    for r in range(R):
        J = P[r, 0]
        c = P[r, 1] + P[r, 9]
        f = P[r, 2]
        Ts = f + P[r, 4] + P[r, 6] + P[r, 13] + P[r, 15]
        Tk0 = f + P[r, 5] + P[r, 7] + P[r, 14] + P[r, 16]
        dstr = P[r, 6] - P[r, 7]
        vs = P[r, 8]
        gap = P[r, 12]
        off = P[r, 3] - P[r, 17]
        rs = P[r, 10]
        rc = P[r, 11]
        ps = P[r, 18]
        pc = P[r, 19]
        pn = P[r, 20]
        fs_ = P[r, 21]
        fc_ = P[r, 22]
        fn = P[r, 23]
        # a dry friction stronger towards +φ: every dry level times (1 + asym/Tk0) in that direction
        arel = P[r, 24] / Tk0 if Tk0 > 0.0 else 0.0
        for w in range(W):
            s0 = wstart[w]
            wheel = wheel0[w]
            phi = wheel + sdir0[w] * 0.5 * gap
            omega = omega0[r, w]
            stuck = stuck0[w] > 0.5 and omega == 0.0
            for k in range(wlen[w]):
                for i in range(nsub):
                    x = s0 + k + (i + 0.5) / nsub - lag_samples
                    j = int(math.floor(x))
                    if zoh:
                        Td = Tin[s0 + k]
                    elif j < 0:
                        Td = Tin[0]
                    elif j >= N - 1:
                        Td = Tin[N - 1]
                    else:
                        Td = Tin[j] + (Tin[j + 1] - Tin[j]) * (x - j)
                    Td += off
                    if rs != 0.0 or rc != 0.0:
                        Td += rs * math.sin(NV * phi) + rc * math.cos(NV * phi)
                    if ps != 0.0 or pc != 0.0:
                        Td += ps * math.sin(pn * phi) + pc * math.cos(pn * phi)
                    Tk = Tk0
                    Tsi = Ts
                    if fs_ != 0.0 or fc_ != 0.0:
                        dfr = fs_ * math.sin(fn * phi) + fc_ * math.cos(fn * phi)
                        Tk = max(0.0, Tk + dfr)
                        Tsi = max(Tk, Ts + dfr)
                    if vs > 0.0:
                        x = omega / vs
                        Tk += dstr * math.exp(-x * x)
                    if arel != 0.0 and (omega > 0.0 or (omega == 0.0 and Td > 0.0)):
                        Tk *= 1.0 + arel
                        Tsi *= 1.0 + arel
                    wn, stuck = karnopp_step(omega, stuck, Td, Tsi, Tk, c, J, dt)
                    phi += dt * wn
                    omega = wn
                wheel = coupling_play(wheel, phi, gap)
                out[r, s0 + k + 1] = wheel


# ------------------------------------------------------------------ parameter spaces
THESIS_TORQUE_NM = 1e-3
"""The torque unit of the thesis shaft [N m]: the vane motor's own dry friction (thesis §3.2.1). The
bounds, steps and start grids of :data:`MECH_EFFECTS` are written for it; a record's own torque unit
(:func:`.idim.torque_reference`) scales them."""
THESIS_SPEED_RAD_S = 7.0
"""The speed unit of the thesis shaft's calibration records [rad/s]: the median sliding speed of the
mechanics excitation (6.3–8.6 rad/s over its seeds), the scale of the Stribeck speed's bounds."""


#: the library's mechanical effects on mechanics-only data and their fitted parameters
#: (:attr:`benchctl.sim.effects.base.Effect.fit`, declared with each effect)
MECH_EFFECTS: dict[str, tuple[FitParam, ...]] = {n: c.fit for n, c in mechanical_effects().items()}
#: candidates outside the simulator's library, proposed from the residual's signatures
#: (:mod:`.signatures`): at the harmonic the spectrum over angle finds, a torque periodic in the angle
#: (an unbalance at 1/rev, a cogging or a gear mesh) and a dry friction that varies with the angle (an
#: eccentric seal or bearing); on a constant torque in the sliding equation, a dry friction stronger in
#: one direction of motion (``excess_Nm``: the sliding level towards +φ minus the one towards −φ; every
#: dry level, static ones and the set-up's load included, scales by the same factor in that direction,
#: as a seal whose lip is pressed harder one way)
GENERIC_EFFECTS: dict[str, tuple[FitParam, ...]] = {
    "periodic_torque": (FitParam("sin_Nm", -0.05, 0.05, 1e-3, 1e-4), FitParam("cos_Nm", -0.05, 0.05, 1e-3, 1e-4)),
    "position_friction": (FitParam("sin_Nm", -0.05, 0.05, 1e-3, 1e-4), FitParam("cos_Nm", -0.05, 0.05, 1e-3, 1e-4)),
    "asymmetric_friction": (FitParam("excess_Nm", -0.05, 0.05, 1e-3, 2e-4),),
}
#: generic candidates without a harmonic, proposed by a signature of their own (:func:`.signatures.proposals`)
UNHARMONIC = ("asymmetric_friction",)
ALL_EFFECTS = {**MECH_EFFECTS, **GENERIC_EFFECTS}
#: effects that are the same term as a nominal parameter on this kind of data
MECH_ABSORBED = {n: c.absorbed_by for n, c in LIBRARY.items() if c.absorbed_by}
#: effects that need the pneumatics (not visible on mechanics-only data)
MECH_NOT_APPLICABLE = tuple(n for n, c in LIBRARY.items() if c.fit and not c.mechanical)


def nominal_values() -> np.ndarray:
    """J, c, f of the documented nominal model (:class:`benchctl.sim.friction.MechanicsParams`)."""
    from benchctl.sim.friction import MechanicsParams

    m = MechanicsParams()
    return np.array([m.inertia_kgm2, m.viscous_Nm_s, m.dry_friction_Nm])


def effect_guess(name: str, torque: float = 1.0, speed: float = 1.0) -> list[float]:
    """Start values of an effect's parameters, for a record ``torque``/``speed`` times the thesis' scale.

    Parameters
    ----------
    name : str
        The effect, a key of :data:`ALL_EFFECTS`.
    torque : float, optional
        The record's torque unit over :data:`THESIS_TORQUE_NM` (dimensionless); the default 1.0 is the
        thesis shaft's scale.
    speed : float, optional
        The record's speed unit over :data:`THESIS_SPEED_RAD_S` (dimensionless); the default 1.0 is the
        thesis shaft's scale.

    Returns
    -------
    list of float
        One start value per parameter of the effect, in the order and units of :data:`ALL_EFFECTS`: a
        library effect's :meth:`~benchctl.sim.effects.base.Effect.guess` (``stribeck_friction`` a static
        excess of 2 mN m × ``torque`` and a Stribeck speed of 5 rad/s × ``speed``, ``coulomb_friction``
        a static excess of 1 mN m × ``torque``, ``backlash`` a gap of 0.5°), a generic one zeros.
    """
    if name in LIBRARY:
        return LIBRARY[name].guess(torque, speed)
    return [0.0] * len(ALL_EFFECTS[name])


def kernel_rows(
    theta: np.ndarray, effects: tuple[str, ...], setup_friction: dict, harmonics: dict | None = None
) -> np.ndarray:
    """Kernel parameter rows from fit vectors ``theta`` (R, p) = [J, c, f, effect params...];
    ``harmonics``: the per-revolution harmonic of each generic effect (:data:`GENERIC_EFFECTS`).

    Parameters
    ----------
    theta : numpy.ndarray
        Fit vectors, shape (R, p), or one vector of shape (p,): J [kg m²], c [N m s], f [N m], then the
        parameters of each effect of ``effects`` in that order, in the units of :data:`ALL_EFFECTS`
        (torques in N m, the Stribeck speed in rad/s, the play's gap in deg).
    effects : tuple of str
        The effects whose parameters follow J, c, f in ``theta``.
    setup_friction : dict
        Kernel slot (a key of :data:`KP`: ``prony_s``, ``prony_k``, ``nps_s``, ``nps_k``, ``nps_spring``)
        to its value [N m]: the declared set-up's known load, written into every row.
    harmonics : dict, optional
        Effect name to its harmonic per revolution (int) for ``periodic_torque`` and
        ``position_friction``; None, or an effect not in it, gives the 1st harmonic.

    Returns
    -------
    numpy.ndarray
        Kernel parameter rows, shape (R, :data:`NKP`), slots as in :data:`KP`; the play's gap converted
        to rad, slots of effects not in ``effects`` zero.
    """
    harmonics = harmonics or {}
    theta = np.atleast_2d(theta)
    R = theta.shape[0]
    P = np.zeros((R, NKP))
    P[:, KP["J"]] = theta[:, 0]
    P[:, KP["c"]] = theta[:, 1]
    P[:, KP["f"]] = theta[:, 2]
    for k, v in setup_friction.items():
        P[:, KP[k]] = v
    j = 3
    for e in effects:
        if e == "torque_offset":
            P[:, KP["offset"]] = theta[:, j]
        elif e == "coulomb_friction":
            P[:, KP["coul_s"]] += theta[:, j]
        elif e == "stribeck_friction":
            P[:, KP["str_s"]] += theta[:, j]
            P[:, KP["str_v"]] = theta[:, j + 1]
        elif e == "torque_ripple":
            P[:, KP["rip_s"]] = theta[:, j]
            P[:, KP["rip_c"]] = theta[:, j + 1]
        elif e == "backlash":
            P[:, KP["backlash"]] = np.radians(theta[:, j])
        elif e == "periodic_torque":
            P[:, KP["per_s"]] = theta[:, j]
            P[:, KP["per_c"]] = theta[:, j + 1]
            P[:, KP["per_n"]] = harmonics.get(e, 1)
        elif e == "position_friction":
            P[:, KP["pf_s"]] = theta[:, j]
            P[:, KP["pf_c"]] = theta[:, j + 1]
            P[:, KP["pf_n"]] = harmonics.get(e, 1)
        elif e == "asymmetric_friction":
            P[:, KP["asym"]] = theta[:, j]
        j += len(ALL_EFFECTS[e])
    return P


def effect_report(name: str, values: np.ndarray, se: np.ndarray, harmonic: int | None = None) -> dict:
    """An effect's fitted parameters under the library's parameter names (with 1σ).

    Parameters
    ----------
    name : str
        The effect, a key of :data:`ALL_EFFECTS`.
    values : numpy.ndarray
        The effect's fitted parameters, in the order and units of :data:`ALL_EFFECTS` (N m, rad/s, deg).
    se : numpy.ndarray
        Their standard errors (1σ), same order and units.
    harmonic : int, optional
        The harmonic per revolution of a generic harmonic effect (``periodic_torque``,
        ``position_friction``), reported with it; None: 1. Ignored for the other effects.

    Returns
    -------
    dict
        Parameter name to ``{"value", "se"}`` (plus ``"note"`` where a value is not fitted). A sine/cosine
        pair (``torque_ripple``, ``periodic_torque``, ``position_friction``) as ``amplitude_Nm`` [N m] and
        ``phase_deg`` [deg] of ``A sin(kφ + phase)``, the generic ones with ``harmonic_per_rev``;
        ``coulomb_friction`` and ``stribeck_friction`` as ``static_Nm`` [N m] (and
        ``stribeck_speed_rad_s`` [rad/s]) with ``kinetic_Nm`` 0 (counted in f); every other effect
        under its :class:`FitParam` names.
    """
    if name in GENERIC_EFFECTS and name not in UNHARMONIC:
        rep = sin_cos_report(values, se)
        rep["harmonic_per_rev"] = {
            "value": int(harmonic or 1),
            "se": None,
            "note": "from the spectrum over angle of the residual (not fitted)",
        }
        return rep
    if name in LIBRARY:
        return LIBRARY[name].report(values, se)
    names = [p.name for p in ALL_EFFECTS[name]]
    return {n: {"value": float(v), "se": float(s)} for n, v, s in zip(names, values, se)}


# ------------------------------------------------------------------ windows and the fit
@dataclass
class Windows:
    """Shooting windows over one or more contiguous segments of a record."""

    start: np.ndarray  # sample index of the window start (input index)
    length: np.ndarray  # samples predicted
    wheel0: np.ndarray  # initial wheel angle [rad] (measured + half a count)
    sdir0: np.ndarray  # side of the coupling play at the start (sign of the last motion)
    rest: np.ndarray  # True: starts at rest (speed 0, stuck, not fitted)
    omega_guess: np.ndarray

    @property
    def n(self) -> int:
        return len(self.start)

    def take(self, mask) -> "Windows":
        """The windows selected by ``mask``.

        Parameters
        ----------
        mask : numpy.ndarray
            Boolean array of length :attr:`n`, or integer indices of windows.

        Returns
        -------
        Windows
            The selected windows, every field indexed alike.
        """
        return Windows(*(getattr(self, f)[mask] for f in ("start", "length", "wheel0", "sdir0", "rest", "omega_guess")))


REST_AHEAD_MS = 20
"""A window that starts at rest starts at least this long [ms] before the encoder next moves. The
encoder sits behind the coupling: with a play in it the shaft turns through the gap before the wheel
does (a 1° gap takes 4 ms under a 24 mN m pulse, 11 ms at 3 mN m above break-away), so a window cut
2 ms before the wheel moved started a shaft that was already turning as stuck (seed 4, 1° play: one
such window carried 12.8 of the estimation cost of 12.9 *at the true parameters*, and the play was
fitted at 0.48°)."""


def make_windows(
    phi: np.ndarray,
    seg_bounds: list[tuple[int, int]],
    q: float,
    window_ms: int = 250,
    rest_ms: int = 40,
    max_ms: int = 1500,
    ahead_ms: int = REST_AHEAD_MS,
    dt: float = 1e-3,
) -> Windows:
    """Cut segments [a, b) into shooting windows of at least ``window_ms``.

    A window ends (and the next starts) preferably where the shaft is at rest —
    the encoder still over the previous ``rest_ms`` samples and the next ``ahead_ms``
    (:data:`REST_AHEAD_MS`) — so that the next window's initial state is known
    exactly (at rest, stuck); if no rest comes within ``max_ms`` the window is cut
    anyway and the next one starts in motion with a fitted initial speed. Durations are in ms, converted
    to samples of ``dt`` [s].

    Parameters
    ----------
    phi : numpy.ndarray
        Measured encoder angle [rad] of the whole record, shape (N,), the segments concatenated.
    seg_bounds : list of (int, int)
        The contiguous segments (trials) as sample ranges [a, b); no window crosses one.
    q : float
        Encoder quantum [rad]; a window's initial wheel angle is the measured angle plus ``q``/2.
    window_ms : int, optional
        Shortest window [ms] (default 250); a window ending within 20 ms of its segment's end is extended
        to that end.
    rest_ms : int, optional
        How long [ms] the encoder must have been still before a sample for it to count as rest
        (default 40).
    max_ms : int, optional
        A rest to end the window is sought until this long [ms] after its start (default 1500);
        without one the window ends after ``window_ms``.
    ahead_ms : int, optional
        How long [ms] the encoder must stay still after a sample for it to count as rest (default
        :data:`REST_AHEAD_MS`).
    dt : float, optional
        Sample interval [s] (default 1 ms). Every duration becomes at least two samples.

    Returns
    -------
    Windows
        The windows of all segments in record order; a window that starts in motion gets as its
        initial speed guess [rad/s] the encoder's angle change over ±10 ms.
    """
    ms = 1e-3 / dt
    window_ms, rest_ms, max_ms, ahead_ms = (max(2, int(round(x * ms))) for x in (window_ms, rest_ms, max_ms, ahead_ms))
    k20, k10 = max(2, int(round(20 * ms))), max(1, int(round(10 * ms)))
    st, ln, w0, sd, rest, og = [], [], [], [], [], []
    dphi = np.diff(phi, prepend=phi[0])
    moving = dphi != 0
    # still[k]: no encoder change in (k - rest_ms, k + ahead_ms]
    cm = np.concatenate([[0], np.cumsum(moving)])
    for a, b in seg_bounds:
        idx = np.arange(a, b)
        lo = np.maximum(a, idx - rest_ms + 1)
        hi = np.minimum(b, idx + 1 + ahead_ms)
        still = (cm[hi] - cm[lo + 1] == 0) & (idx - a >= rest_ms)
        still[0] = not moving[a + 1 : a + rest_ms].any()
        s = a
        while s < b - k20:
            at_rest = bool(still[s - a])
            e = s + window_ms
            if e >= b - k20:
                e = b - 1
            else:
                cand = np.nonzero(still[e - a : min(b - a, s - a + max_ms)])[0]
                e = e + int(cand[0]) if len(cand) else min(s + window_ms, b - 1)
            L = e - s
            if L < k20:
                break
            mv = np.nonzero(dphi[a : s + 1])[0]
            sdir = float(np.sign(dphi[a + mv[-1]])) if len(mv) else 0.0
            k0, k1 = max(a, s - k10), min(b - 1, s + k10)
            om = (phi[k1] - phi[k0]) / ((k1 - k0) * dt) if k1 > k0 else 0.0
            st.append(s)
            ln.append(L)
            w0.append(phi[s] + 0.5 * q)
            sd.append(sdir)
            rest.append(at_rest)
            og.append(0.0 if at_rest else om)
            s = e
    return Windows(
        np.array(st, np.int64), np.array(ln, np.int64), np.array(w0), np.array(sd), np.array(rest, bool), np.array(og)
    )


SUBSTEP_S = 1e-4
"""The shaft model's integration step [s] (at most; a sample is cut into whole sub-steps): a tenth of
the thesis shaft's shortest events, the 1–2 ms of a break-away."""


@dataclass
class Scales:
    """The record's own units, from its IDIM-LS estimate (:mod:`.idim`): the nominal parameters'
    start values and the torque and speed units that scale every bound, step and start grid."""

    J: float
    c: float
    f: float
    torque: float  # [N m]
    speed: float  # [rad/s]

    @classmethod
    def thesis(cls) -> "Scales":
        J, c, f = nominal_values()
        return cls(J, c, f, THESIS_TORQUE_NM, THESIS_SPEED_RAD_S)

    @property
    def c_ref(self) -> float:
        """The viscous coefficient's unit: the estimate, or what makes a tenth of the torque unit at the
        speed unit (slides too slow to resolve c leave the estimate near zero)."""
        return max(self.c, 0.1 * self.torque / self.speed)

    def nominal(self) -> tuple[FitParam, ...]:
        """Bounds of J, c, f relative to the estimate: J within a factor :data:`J_RANGE`, c up to 100
        of its unit, f up to 50 torque units (the thesis shaft: 50 mN m)."""
        return (
            FitParam("J", self.J / J_RANGE, self.J * J_RANGE, self.J, 0.0, "J"),
            FitParam("c", 0.0, 100.0 * self.c_ref, self.c_ref, 0.0, "c"),
            FitParam("f", 0.0, 50.0 * self.torque, self.torque, 0.2 * self.torque),
        )

    def effect(self, name: str) -> tuple[FitParam, ...]:
        """An effect's fitted parameters with bounds, steps and typical sizes in the record's units.

        Parameters
        ----------
        name : str
            The effect, a key of :data:`ALL_EFFECTS`.

        Returns
        -------
        tuple of FitParam
            :data:`ALL_EFFECTS` ``[name]`` scaled by ``torque`` / :data:`THESIS_TORQUE_NM` and ``speed`` /
            :data:`THESIS_SPEED_RAD_S` (:meth:`FitParam.scaled`).
        """
        kt, ks = self.torque / THESIS_TORQUE_NM, self.speed / THESIS_SPEED_RAD_S
        return tuple(p.scaled(kt, ks) for p in ALL_EFFECTS[name])

    def guess(self, name: str) -> list[float]:
        """Start values of an effect's parameters in the record's units (:func:`effect_guess`).

        Parameters
        ----------
        name : str
            The effect, a key of :data:`ALL_EFFECTS`.

        Returns
        -------
        list of float
            One start value per parameter of the effect, in the units of :data:`ALL_EFFECTS`.
        """
        return effect_guess(name, self.torque / THESIS_TORQUE_NM, self.speed / THESIS_SPEED_RAD_S)


J_RANGE = 30.0
"""How far the shooting fit may move J from the data's IDIM-LS estimate (a factor either way). The
estimate is within a few per cent on slides from rest; a fit that ends at this bound does not describe
the record (it is reported)."""


@dataclass
class MechData:
    t: np.ndarray
    torque: np.ndarray
    phi: np.ndarray
    q: float
    setup_friction: dict
    est: Windows
    val: Windows
    nsub: int = 10
    dt: float = 1e-3
    scales: Scales | None = None
    harmonics: dict | None = None
    lag_s: float = 0.0
    zoh: bool = False

    @property
    def phi_mid(self) -> np.ndarray:
        """The measured angle at the middle of its encoder count [rad]: what a predicted angle is compared
        with (a floor-quantised reading lies half a count below the true angle on average)."""
        return self.phi + 0.5 * self.q

    def specs(self, effects: tuple[str, ...]) -> list[FitParam]:
        """The fitted parameters of a model: J, c, f and the effects' parameters, in the data's units.

        Parameters
        ----------
        effects : tuple of str
            The model's effects, in fit-vector order.

        Returns
        -------
        list of FitParam
            :meth:`Scales.nominal` then :meth:`Scales.effect` of each effect, from :attr:`scales` (the thesis
            shaft's, :meth:`Scales.thesis`, when None).
        """
        sc = self.scales or Scales.thesis()
        return list(sc.nominal()) + [p for e in effects for p in sc.effect(e)]

    def start(self, effects: tuple[str, ...]) -> np.ndarray:
        """The default start vector of a fit.

        Parameters
        ----------
        effects : tuple of str
            The model's effects, in fit-vector order.

        Returns
        -------
        numpy.ndarray
            [J kg m², c N m s, f N m] of :attr:`scales` (the thesis shaft's when None), then each effect's
            :meth:`Scales.guess`.
        """
        sc = self.scales or Scales.thesis()
        return np.concatenate([[sc.J, sc.c, sc.f], [g for e in effects for g in sc.guess(e)]])

    def rows(self, theta: np.ndarray, effects: tuple[str, ...]) -> np.ndarray:
        """Kernel parameter rows of fit vectors, with this record's set-up load and harmonics.

        Parameters
        ----------
        theta : numpy.ndarray
            Fit vectors, shape (R, p) or (p,), as in :func:`kernel_rows`.
        effects : tuple of str
            The effects whose parameters follow J, c, f in ``theta``.

        Returns
        -------
        numpy.ndarray
            Shape (R, :data:`NKP`): :func:`kernel_rows` with :attr:`setup_friction` and :attr:`harmonics`.
        """
        return kernel_rows(theta, effects, self.setup_friction, self.harmonics)


def _predict(md: MechData, P: np.ndarray, win: Windows, omega: np.ndarray) -> np.ndarray:
    out = np.full((P.shape[0], len(md.phi)), np.nan)
    _simulate(
        P,
        md.torque,
        win.start,
        win.length,
        win.wheel0,
        win.sdir0,
        np.ascontiguousarray(omega),
        win.rest.astype(np.float64),
        md.nsub,
        md.dt,
        md.lag_s / md.dt,
        md.zoh,
        out,
    )
    return out


def _mask(md: MechData, win: Windows) -> np.ndarray:
    m = np.zeros(len(md.phi), bool)
    for s, L in zip(win.start, win.length):
        m[s + 1 : s + L + 1] = True
    return m


def _win_index(md: MechData, win: Windows) -> np.ndarray:
    idx = np.full(len(md.phi), -1)
    for w, (s, L) in enumerate(zip(win.start, win.length)):
        idx[s + 1 : s + L + 1] = w
    return idx


@dataclass
class MechFit:
    effects: tuple[str, ...]
    theta: np.ndarray
    se: np.ndarray
    names: list[str]
    omega_est: np.ndarray
    resid_est: np.ndarray  # full length, NaN outside estimation windows
    resid_val: np.ndarray  # full length, NaN outside validation windows
    pred_val: np.ndarray
    n_params: int
    cost: float


def fit(md: MechData, effects: tuple[str, ...] = (), theta0: np.ndarray | None = None, max_nfev: int = 40) -> MechFit:
    """Bounded least squares of [J, c, f, effect params] + free initial speeds on the estimation windows.

    Parameters
    ----------
    md : MechData
        The record and its estimation (``md.est``) and validation (``md.val``) windows.
    effects : tuple of str, optional
        The effects fitted with J, c, f; the default () is the nominal model.
    theta0 : numpy.ndarray, optional
        Start vector [J, c, f, effect params...] in the units of :meth:`MechData.specs`, clipped into the
        bounds; None: :meth:`MechData.start`.
    max_nfev : int, optional
        Most residual evaluations of ``scipy.optimize.least_squares`` (default 40).

    Returns
    -------
    MechFit
        The fitted vector and its window-jackknife standard errors (:func:`window_robust_se`), the
        parameter names, the estimation windows' initial speeds [rad/s] (0 for those at rest), the
        estimation and validation angle residuals [rad] over the whole record (NaN outside their
        windows; validation by :func:`validate`), the validation prediction [rad], the number of model
        parameters and the estimation sum of squares [rad²].
    """
    specs = md.specs(effects)
    p = len(specs)
    lo = np.array([s.lo for s in specs])
    hi = np.array([s.hi for s in specs])
    typ = np.array([s.typ for s in specs])
    fd = np.array([s.step or 1e-2 * s.typ for s in specs])
    if theta0 is None:
        theta0 = md.start(effects)
    theta0 = np.clip(theta0, lo + 1e-12 * typ, hi)
    win = md.est
    free = np.nonzero(~win.rest)[0]
    m = _mask(md, win)
    widx = _win_index(md, win)[m]
    y = md.phi_mid[m]
    zs = np.concatenate([typ, np.full(len(free), 1.0)])
    z_lo = np.concatenate([lo, np.full(len(free), -1e4)])
    z_hi = np.concatenate([hi, np.full(len(free), 1e4)])
    z0 = np.concatenate([theta0, win.omega_guess[free]])
    free_pos = np.full(win.n, -1)
    free_pos[free] = np.arange(len(free))
    cache = {}

    def rows(z, with_jac):
        th = z[:p]
        om = np.zeros(win.n)
        om[free] = z[p:]
        h = fd
        ths = [th]
        if with_jac:
            for i in range(p):
                tt = th.copy()
                step = h[i] if th[i] + h[i] <= hi[i] else -h[i]
                tt[i] += step
                ths.append(tt)
        oms = [om] * len(ths)
        if with_jac and len(free):
            om2 = om.copy()
            om2[free] += 1e-2
            ths.append(th)
            oms.append(om2)
        P = md.rows(np.array(ths), effects)
        out = _predict(md, P, win, np.array(oms))[:, m] - y
        return out, ths

    def fun(z):
        key = z.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = rows(z, False)[0][0]
        return cache[key]

    def jac(z):
        out, ths = rows(z, True)
        r0 = out[0]
        nr = len(r0)
        dense = np.empty((nr, p))
        for i in range(p):
            dense[:, i] = (out[1 + i] - r0) / (ths[1 + i][i] - z[i])
        ri = np.repeat(np.arange(nr), p)
        ci = np.tile(np.arange(p), nr)
        vals = [dense.ravel()]
        if len(free):
            d = (out[-1] - r0) / 1e-2
            cols = free_pos[widx]
            ok = np.nonzero(cols >= 0)[0]
            ri = np.concatenate([ri, ok])
            ci = np.concatenate([ci, p + cols[ok]])
            vals.append(d[ok])
        if not len(free):
            return dense
        return sparse.csr_matrix((np.concatenate(vals), (ri, ci)), shape=(nr, len(z)))

    res = least_squares(
        fun,
        z0,
        jac=jac,
        bounds=(z_lo, z_hi),
        x_scale=zs,
        max_nfev=max_nfev,
        method="trf",
        tr_solver="lsmr" if len(free) else "exact",
        xtol=1e-6,
        ftol=1e-8,
    )
    z = res.x
    Jm = jac(z)
    r = fun(z)
    se = window_robust_se(Jm, r, widx)[:p]
    th = z[:p]
    om = np.zeros(win.n)
    om[free] = z[p:]
    P = md.rows(th, effects)
    full = _predict(md, P, win, om[None])[0]
    resid_est = full - md.phi_mid
    vres, vpred = validate(md, th, effects)
    return MechFit(effects, th, se, [s.name for s in specs], om, resid_est, vres, vpred, p, float(r @ r))


def window_robust_se(Jm, r: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Standard errors of a least-squares fit whose residuals are correlated within groups (windows).

    The delete-one-group jackknife of the linearised fit (the cluster-robust "CR3" covariance; B. Efron,
    *The Jackknife, the Bootstrap and Other Resampling Plans*, SIAM 1982, ch. 3; J. G. MacKinnon and
    H. White, "Some heteroskedasticity-consistent covariance matrix estimators with improved finite
    sample properties", J. Econometrics 29:305–325, 1985; R. M. Bell and D. F. McCaffrey, "Bias reduction
    in standard errors for linear regression with multi-stage samples", Survey Methodology 28:169–181,
    2002): for each window g the one Gauss–Newton step that removes it,
    ``d_g = (JᵀJ − J_gᵀJ_g)⁺ J_gᵀ r_g``, and ``V = (G − 1)/G Σ_g (d_g − d̄)(d_g − d̄)ᵀ``.

    Why by group: a shooting window's angle error is an integral of the drive torque's noise, so its
    samples are far from independent (and a torque sensor's drift makes whole windows err together),
    while different windows are nearly so; the white-noise formula ``s² (JᵀJ)⁻¹`` counts every sample as
    new information. Why the jackknife and not the plain sandwich ``B (Σ_g J_gᵀ r_g r_gᵀ J_g) B``: the
    weakly excited viscous coefficient is carried by the few fast windows, and a window that carries a
    parameter also fits its own residual, which the sandwich then reads as small. On a 20 s record of the
    independent generator with the Prony brake (``benchmarks/calibration_spread.py --seed 2``: eight noise
    draws on one trajectory) ``c`` spreads by 15.7 % and the median jackknife σ is 19.7 %; for ``J`` and
    ``f`` it is 0.7 and 1.4 % against spreads of 0.8 and 1.2 % (the sandwich's figures on the same
    records: CHANGELOG). With fewer than three groups the white-noise formula is used.

    Parameters
    ----------
    Jm : numpy.ndarray or scipy.sparse matrix
        Jacobian of the residual at the solution, shape (n, p), dense or sparse.
    r : numpy.ndarray
        The residual at the solution, shape (n,).
    groups : numpy.ndarray
        Group (window) index of each residual row, shape (n,), integers 0 … G−1; a negative index marks
        a row of no window, which counts in ``JᵀJ`` but belongs to no group.

    Returns
    -------
    numpy.ndarray
        Standard errors (1σ) of the p parameters, in their units; all NaN when a linear solve fails.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> x = np.repeat(rng.normal(size=40), 50); g = np.repeat(np.arange(40), 50)
    >>> r = np.repeat(rng.normal(size=40), 50)            # an error shared by each group's samples
    >>> se = window_robust_se(x[:, None], r, g)
    >>> naive = np.sqrt(r @ r / (len(r) - 1) / (x @ x))
    >>> bool(se[0] > 5 * naive)
    True
    """
    Jd = Jm.toarray() if sparse.issparse(Jm) else np.asarray(Jm)
    dof = max(1, len(r) - Jd.shape[1])
    groups = np.asarray(groups)
    ok = groups >= 0
    G = int(groups[ok].max()) + 1 if ok.any() else 0
    A = Jd.T @ Jd
    if G < 3:
        try:
            B = np.linalg.pinv(A)
        except np.linalg.LinAlgError:
            return np.full(Jd.shape[1], np.nan)
        return np.sqrt(np.clip(np.diag(B) * float(r @ r) / dof, 0, None))
    key = np.where(ok, groups, G)  # rows of no window sort last and are left out
    order = np.argsort(key, kind="stable")
    bounds = np.searchsorted(key[order], np.arange(G + 1))
    d = np.zeros((G, Jd.shape[1]))
    for g in range(G):
        rows = order[bounds[g] : bounds[g + 1]]
        if not len(rows):
            continue
        Jg = Jd[rows]
        try:
            d[g] = np.linalg.lstsq(A - Jg.T @ Jg, Jg.T @ r[rows], rcond=None)[0]
        except np.linalg.LinAlgError:
            return np.full(Jd.shape[1], np.nan)
    d -= d.mean(axis=0)
    return np.sqrt((G - 1.0) / G * np.einsum("gi,gi->i", d, d))


def on_bound(specs: list[FitParam], theta: np.ndarray, labels: list[str] | None = None, rel: float = 1e-3) -> list[str]:
    """The parameters of ``theta`` that ended on a bound of their ``specs`` (within ``rel`` of the range).
    A lower bound of zero is a physical null (no viscous friction, no excess, no play), not a bound the
    fit ran into: only the nominal J and the upper bounds count, and the lower bounds that are not zero
    (nor the Stribeck speed's, where the curve becomes Coulomb's jump).

    Parameters
    ----------
    specs : list of FitParam
        The parameters' bounds, in the order of ``theta``.
    theta : numpy.ndarray
        The fitted values, in the units of ``specs``.
    labels : list of str, optional
        Names to report instead of the ``FitParam`` names, in the same order; None: the specs' names.
    rel : float, optional
        Fraction of a parameter's range (hi − lo) within which it counts as on the bound (default 1e-3).

    Returns
    -------
    list of str
        The names (or labels) of the parameters on a bound, in ``specs`` order.

    Examples
    --------
    >>> on_bound([FitParam("J", 1e-7, 1e-3, 1e-5, 0.0, "J"), FitParam("c", 0.0, 1.0, 0.1)], np.array([1e-7, 0.0]))
    ['J']
    """
    out = []
    for i, (p, v) in enumerate(zip(specs, theta)):
        tol = rel * (p.hi - p.lo)
        # a Stribeck speed at its lower bound is Coulomb's jump, the special case the rounds weigh against it
        if v >= p.hi - tol or (p.lo != 0.0 and p.kind != "speed" and v <= p.lo + tol):
            out.append(labels[i] if labels else p.name)
    return out


def sparse_least_squares(fun, x0: np.ndarray, jac, **kw):
    """``scipy.optimize.least_squares`` (trf) with a sparse Jacobian ``jac(x)``: the lsmr trust-region
    solver, or on a single variable the exact one on the dense Jacobian. (trf's lsmr path solves on a
    2-D subspace; with one variable it can index a second column that does not exist — scipy 1.17,
    IndexError, seen on a validation part with one window that starts in motion, seed 6.)

    Parameters
    ----------
    fun : callable
        ``fun(x)``: the residual vector, shape (m,).
    x0 : numpy.ndarray
        Start, shape (n,).
    jac : callable
        ``jac(x)``: the Jacobian as a ``scipy.sparse`` matrix, shape (m, n).
    **kw
        Further keyword arguments of ``least_squares`` (``bounds``, ``max_nfev``, tolerances, ...);
        ``method`` and ``tr_solver`` are set here.

    Returns
    -------
    scipy.optimize.OptimizeResult
        The result of ``least_squares``.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy import sparse
    >>> fun = lambda x: np.array([x[0] - 3.0, 0.5 * (x[0] - 3.0)])
    >>> jac = lambda x: sparse.csr_matrix([[1.0], [0.5]])
    >>> round(float(sparse_least_squares(fun, np.array([0.0]), jac).x[0]), 6)
    3.0
    """
    if len(x0) < 2:
        return least_squares(fun, x0, jac=lambda x: jac(x).toarray(), method="trf", tr_solver="exact", **kw)
    return least_squares(fun, x0, jac=jac, method="trf", tr_solver="lsmr", **kw)


def validate(md: MechData, theta: np.ndarray, effects: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Validation residual with the model fixed; only the initial speeds of windows that start in
    motion are fitted (they are state, not model).

    Parameters
    ----------
    md : MechData
        The record and its validation windows (``md.val``).
    theta : numpy.ndarray
        The model's fit vector [J, c, f, effect params...], as in :func:`kernel_rows`.
    effects : tuple of str
        The model's effects, in fit-vector order.

    Returns
    -------
    residual : numpy.ndarray
        Predicted minus measured (+ half a count) encoder-wheel angle [rad], shape (N,), NaN outside the
        validation windows.
    prediction : numpy.ndarray
        The predicted wheel angle [rad], shape (N,), NaN outside the validation windows.
    """
    win = md.val
    free = np.nonzero(~win.rest)[0]
    m = _mask(md, win)
    widx = _win_index(md, win)[m]
    y = md.phi_mid[m]
    P = md.rows(theta, effects)
    free_pos = np.full(win.n, -1)
    free_pos[free] = np.arange(len(free))

    def sim(oms):
        return _predict(md, np.repeat(P, len(oms), 0), win, np.array(oms))[:, m] - y

    om = np.zeros(win.n)
    om[free] = win.omega_guess[free]
    if len(free):

        def fun(x):
            o = om.copy()
            o[free] = x
            return sim([o])[0]

        def jac(x):
            o = om.copy()
            o[free] = x
            o2 = o.copy()
            o2[free] += 1e-2
            out = sim([o, o2])
            d = (out[1] - out[0]) / 1e-2
            cols = free_pos[widx]
            ok = np.nonzero(cols >= 0)[0]
            return sparse.csr_matrix((d[ok], (ok, cols[ok])), shape=(len(d), len(free)))

        om[free] = sparse_least_squares(fun, om[free], jac, max_nfev=20).x
    pred = _predict(md, P, win, om[None])[0]
    return pred - md.phi_mid, pred
