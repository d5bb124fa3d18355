"""Full-bench calibration: valve commands in (``dir``, ``u_prop``, ``brake``), angle and port pressures out.

Formulation: **multiple shooting** through the nominal simulator
(:class:`benchctl.sim.Simulator`, the compiled kernel itself). The record is cut
into windows of ``window_ms``; each window is re-initialised from the measured
state at its first sample (:func:`benchctl.sim.replay.init_from_measurement`:
encoder angle + half a count, speed from the encoder difference over ±5 ms, port
pressures averaged over ±2 ms, tube segments at the motor-end pressure, valve
spools from the command history) and the measured commands are replayed with a
1 ms zero-order hold. The first ``burn_ms`` of every window (tube and spool
transients of the approximate initial state) are not scored. Windows: a grid
every ``window_ms`` plus one **break-away window** for every end of a rest (the
encoder still for ``REST_MS``, then moving): it starts at rest, up to ``PRE_MS``
before the shaft moves. Residuals, each weighted by its noise level:

* ``omega``: mean shaft speed over 20 ms blocks (Δφ/20 ms; the angle itself
  drifts in free run), through a Cauchy transform at ``OMEGA_SCALE`` (a window
  whose shaft is predicted to stick where the measured one slips gives errors of
  tens of rad/s); noise: encoder quantisation of a difference, q/√6 over 20 ms;
* ``p_a``, ``p_b``, ``p_exhaust``: 10 ms block means (``pressure_noise_pa``);
* ``phi_rest``: at every block over which the measured encoder did not move, the
  predicted minus measured angle modulo a vane pitch (72°), Cauchy at
  ``REST_SCALE_RAD`` (rest positions within a pitch; noise q/√12);
* ``t_break``: in a break-away window, predicted minus measured break-away time
  (travel of 1.5 counts), Cauchy at ``BREAK_SCALE_S`` (noise ``SIG_BREAK_S``).

The score (BIC, :mod:`.rounds`) uses the same transformed residuals; the
reported RMS of ``omega`` is the raw one. Many rows at once: one row per
(parameter set × window), so the finite-difference Jacobian of all parameters
is one simulator call. Bounded ``scipy.optimize.least_squares`` (trf), standard
errors from the Jacobian at the optimum (white-noise assumption: optimistic).
The cost is rough (slip timing), so the optimiser moves little from its start:
an added effect starts from the best, by estimation cost, of a grid of values
(:data:`STARTS`), and the round loop refits the current model from the same
starting points (``refit_base``) so a candidate is compared with an equally
well optimised base. Estimation on windows of the first 2/3 of the record,
validation on the rest.

Fitted nominal parameters (thesis §3.2 values are the start): motor dry
friction ``f`` and viscous ``c`` (eq. 3.15) and the sonic conductances of the
directional (``c_dir``) and proportional (``c_prop``) valves (ISO 6358). In the
full-bench calibration (:mod:`.full_bench`) this is the pneumatic half: ``f``,
``c`` and the mechanical effects are held (``fit(..., fixed=...)``) at the fit
of the shaft driven by the measured pressures (:mod:`.shaft`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from analysis.calibration.data import DT, Q_ENCODER, CalibrationDataError
from analysis.calibration.mechanics import MECH_ABSORBED, MECH_EFFECTS
from benchctl.sim.effects import EFFECTS as LIBRARY
from benchctl.sim.effects import FitParam, calibration_effects
from benchctl.sim.effects.backlash import P_FX_BACKLASH
from benchctl.sim import Simulator
from benchctl.sim import model as _m
from benchctl.sim.model import SimParams
from benchctl.sim.replay import init_from_measurement

BLOCK = 20
PBLOCK = 10
#: vane pitch 360°/N_v: a stuck shaft's rest angle is compared modulo this (which vane pitch a slip
#: ends in is timing, not position: see :meth:`BenchModel.residuals`)
PITCH = 2 * math.pi / _m.NV
#: scale of the Cauchy (log) transform of the rest-angle residual [rad]; *estimate*: 0.5° ≈ 3 encoder
#: counts, the size of the rest-angle shifts the mechanical effects cause at their default sizes
#: (backlash 1°, a 1 mN m break-away excess); errors well above it (a mispredicted slip) count ~log
REST_SCALE_RAD = math.radians(0.5)
#: scale of the Cauchy transform of the block-speed residual in the fit and the score [rad/s];
#: *estimate*: about the median block-speed error of the nominal fit on clean data; a window whose
#: shaft is predicted to stick where the measured one slips (or the reverse: timing at break-away is
#: sensitive to the approximate initial state) gives errors of 10–40 rad/s that would swamp the rest
OMEGA_SCALE = 1.0
#: break-away windows: the measured encoder still for at least REST_MS (shaft stuck, pressures settled),
#: the window starts up to PRE_MS before it moves (at least 20 ms into the rest)
REST_MS, PRE_MS = 50, 100
#: travel that marks the break-away: 1.5 encoder counts from the start (the measured encoder has moved
#: 2 counts; from an unknown position within a count that is 1–2 counts of travel, 1.5 on average)
BREAK_TRAVEL = 1.5 * Q_ENCODER
#: break-away time residual: noise (sampling: the measured time is known to ±0.5 ms; the start position
#: within a count) and the Cauchy scale [s]; *estimates*: 1 ms and 10 ms (median break-away error of the
#: nominal model on clean data ≈ 5 ms, mispredicted slips give 30–100 ms)
SIG_BREAK_S, BREAK_SCALE_S = 1e-3, 1e-2


def breakaway_starts(phi: np.ndarray, first: int, end: int, length: int) -> tuple[np.ndarray, np.ndarray]:
    """Break-away windows in samples ``first .. end`` of one segment: starts and measured break-away times.

    A break-away is the end of a rest: the encoder count unchanged for at least ``REST_MS`` samples, then
    moving by 2 counts. The window starts ``min(PRE_MS, rest − 20)`` samples before the last still sample,
    so the shaft is at rest (stuck) at its start; the measured break-away time [ms after the start] is the
    first sample with the count 2 away from the start count, minus half a sample.

    Parameters
    ----------
    phi : numpy.ndarray
        Measured shaft (encoder) angle of the record, in rad, one sample per PLC cycle (1 ms).
    first, end : int
        Sample range ``phi[first:end]`` of the segment that is searched (``end`` exclusive).
    length : int
        Window length in samples: a break-away must show within ``length`` samples of the window start, and
        the window must end at least 10 samples before ``end``.

    Returns
    -------
    starts : numpy.ndarray of int64
        Sample index into ``phi`` of each break-away window's initial state.
    t_break : numpy.ndarray of float
        Measured break-away time of each window, in samples (ms at the 1 kHz cycle) after its start.
    """
    cnt = np.round(phi[first:end] / Q_ENCODER).astype(np.int64)
    moved = np.nonzero(np.diff(cnt))[0] + 1  # samples where the count changes
    out_s, out_t = [], []
    prev = 0
    for k in moved:
        still = k - 1 - prev  # samples the count stayed at cnt[prev .. k-1]
        if still >= REST_MS:
            s = k - 1 - min(PRE_MS, still - 20)
            if s >= 50 and s + length + 10 < len(cnt):
                far = np.nonzero(np.abs(cnt[s + 1 : s + 1 + length] - cnt[s]) >= 2)[0]
                if len(far):
                    out_s.append(first + s)
                    out_t.append(far[0] + 0.5)
        prev = k
    return np.array(out_s, np.int64), np.array(out_t, float)


#: largest share of a part's windows that may be still (the encoder moves by less than 10 counts) when the
#: part has windows that turn: a still window shows the pressures settling but says nothing about friction
#: or the motor's torque. *Design choice*: on the open-loop excitation of :mod:`bench_synth` about a tenth
#: of the grid is still, so this leaves its evenly spaced pick unchanged; a positioning campaign (a move of
#: 0.3–0.5 s, then seconds of holding per trial) has 90 % still windows, and an even pick of its
#: validation part can miss every move.
STILL_SHARE = 0.25


def even_pick(a: np.ndarray, k: int) -> np.ndarray:
    """At most ``k`` entries of ``a``, evenly spaced (first and last kept).

    Parameters
    ----------
    a : numpy.ndarray
        1-D array to pick from.
    k : int
        Largest number of entries returned.

    Returns
    -------
    numpy.ndarray
        ``a`` itself when it has at most ``k`` entries, else ``k`` of its entries at evenly spaced (rounded)
        positions.
    """
    if len(a) <= k:
        return a
    return a[np.round(np.linspace(0, len(a) - 1, k)).astype(int)]


def turning(phi: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """Which windows of ``length`` samples from ``starts`` see the encoder move by more than 10 counts.

    Parameters
    ----------
    phi : numpy.ndarray
        Measured shaft angle of the record, in rad.
    starts : numpy.ndarray of int
        First sample index of each window.
    length : int
        Window length in samples.

    Returns
    -------
    numpy.ndarray of bool
        One entry per window: True where the angle's range (max - min) over ``phi[start:start + length]``
        exceeds 10 encoder counts (``10 * Q_ENCODER``).
    """
    return np.array([np.ptp(phi[a : a + length]) > 10 * Q_ENCODER for a in starts], bool)


def even_subset(mask: np.ndarray, k: int) -> np.ndarray:
    """``mask`` with at most ``k`` of its true entries kept, evenly spaced.

    The break-away windows are capped so (at most ``max_break_est``/``max_break_val``): the open-loop
    excitation has 8–14 and 2–8 of them (seeds 3–6), a 5 m positioning campaign of 50 trials, with
    stick–slip at every approach, 703 and 357, which made one candidate fit take minutes.

    Parameters
    ----------
    mask : numpy.ndarray of bool
        1-D mask (the break-away windows of one part of the record).
    k : int
        Largest number of true entries kept.

    Returns
    -------
    numpy.ndarray of bool
        Mask of the same shape with at most ``k`` of the true entries of ``mask`` kept (see :func:`even_pick`).
    """
    out = np.zeros_like(mask)
    out[even_pick(np.nonzero(mask)[0], k)] = True
    return out


def pick_windows(starts: np.ndarray, turns: np.ndarray, budget: int, still_share: float = STILL_SHARE) -> np.ndarray:
    """At most ``budget`` of the window ``starts``, evenly spaced, with at most ``still_share`` still ones.

    The even pick over all windows is kept when its still windows are within the share; otherwise the
    turning windows (``turns``, a mask over ``starts``) fill the budget first, evenly spaced, and still
    windows, evenly spaced, fill ``still_share`` of it (or whatever the turning ones leave).

    Parameters
    ----------
    starts : numpy.ndarray of int
        Candidate window start samples (one part of the record), in increasing order.
    turns : numpy.ndarray of bool
        Mask over ``starts``: True for a window whose encoder moves by more than 10 counts (:func:`turning`).
    budget : int
        Largest number of windows returned.
    still_share : float, optional
        Largest share (0 to 1) of the picked windows that may be still when turning windows are available;
        default :data:`STILL_SHARE`.

    Returns
    -------
    numpy.ndarray of int
        The picked window starts, in increasing order.

    >>> s = np.arange(0, 1000, 10); turn = (s % 100) < 10          # one window in ten turns
    >>> w = pick_windows(s, turn, 12)
    >>> len(w), int(((w % 100) < 10).sum())
    (12, 9)
    """
    pick = even_pick(np.arange(len(starts)), budget)
    if len(starts) <= budget or (~turns[pick]).sum() <= still_share * len(pick):
        return starts[pick]
    moving, still = np.nonzero(turns)[0], np.nonzero(~turns)[0]
    n_still = max(int(still_share * budget), budget - len(moving))
    n_move = budget - n_still
    keep = np.sort(np.concatenate([even_pick(moving, n_move), even_pick(still, n_still)]))
    return starts[keep]


def cauchy(x, scale):
    """Residual transform whose square is the Cauchy loss: ``sign(x) s sqrt(ln(1 + (x/s)²))`` (≈ x for |x| ≪ s).

    Parameters
    ----------
    x : array_like
        Residuals, in any unit.
    scale : float
        Cauchy scale ``s``, in the unit of ``x``.

    Returns
    -------
    numpy.ndarray
        Transformed residuals, same shape and unit as ``x``.
    """
    return np.sign(x) * scale * np.sqrt(np.log1p((x / scale) ** 2))


def _blocks(a: np.ndarray) -> np.ndarray:
    """Means over consecutive PBLOCK-sample blocks of the last axis (the vane-passing pulsation,
    5 × the shaft speed, is phase-sensitive to any angle drift; its block mean is not)."""
    n = a.shape[-1] // PBLOCK * PBLOCK
    return a[..., :n].reshape(a.shape[:-1] + (n // PBLOCK, PBLOCK)).mean(-1)


P_OUT = ("p_a", "p_b", "p_exhaust")

NOMINAL = (
    FitParam("f", 0.0, 0.05, 1e-3, 2e-4),
    FitParam("c", 0.0, 1e-3, 1e-5, 1e-6),
    FitParam("c_dir", 0.05, 5.0, 0.8, 0.01),
    FitParam("c_prop", 0.1, 10.0, 2.3, 0.02),
)
UNITS = {"f": "N m", "c": "N m s", "c_dir": "dm3/(s bar)", "c_prop": "dm3/(s bar)"}

#: effect → fitted parameters (:attr:`benchctl.sim.effects.base.Effect.fit`): the pneumatic effects,
#: then the mechanical ones with the same parameters as on mechanics-only data
BENCH_EFFECTS: dict[str, tuple[FitParam, ...]] = {
    **{n: c.fit for n, c in calibration_effects().items() if not c.mechanical},
    **MECH_EFFECTS,
}
#: starting points tried for an added effect's parameters (the best, by estimation cost, starts the fit):
#: each effect's :attr:`~benchctl.sim.effects.base.Effect.starts`, geometric grids over each parameter's
#: plausible range and, for a mechanical effect, its absence — not through the library defaults: a fit
#: that starts between two grid points can stall there and leave structure a second effect then "explains"
STARTS = {n: [list(x) for x in c.starts] for n, c in calibration_effects().items()}


@dataclass
class Windows:
    start: np.ndarray  # sample index of the window's initial state
    length: int  # samples simulated (predictions at start+1 .. start+length)
    #: measured break-away time [ms after the start] of a break-away window, NaN for a grid window
    t_break: np.ndarray | None = None

    def __post_init__(self):
        if self.t_break is None:
            self.t_break = np.full(len(self.start), np.nan)

    @property
    def n(self):
        return len(self.start)


@dataclass
class BenchData:
    phi: np.ndarray
    dir: np.ndarray
    u: np.ndarray
    brake: np.ndarray
    p: dict  # output name → measured pressure [Pa]
    seg_first: np.ndarray  # first sample of the segment each sample belongs to
    est: Windows
    val: Windows
    burn: int


class BenchModel:
    """Replays windows of a record through the simulator for many parameter vectors at once."""

    def __init__(self, bd: BenchData, setup, params: SimParams | None = None):
        self.bd = bd
        self.setup = dataclasses.replace(setup, effects={})
        self.params = params or SimParams()
        self.sig_p = self.params.sensors.pressure_noise_pa
        self.sig_w = Q_ENCODER / math.sqrt(6.0) / (BLOCK * DT)  # block speed noise [rad/s]
        self.sig_rest = Q_ENCODER / math.sqrt(12.0)  # rest angle: encoder quantisation [rad]

    # ---------------------------------------------------------------- parameters
    def specs(self, effects):
        """The fitted parameters of the nominal model plus ``effects``, in fit-vector order.

        Parameters
        ----------
        effects : sequence of str
            Effect names (keys of :data:`BENCH_EFFECTS`), in the order their parameters follow the nominal ones.

        Returns
        -------
        list of FitParam
            :data:`NOMINAL` (f, c, c_dir, c_prop) followed by each effect's parameters.
        """
        return list(NOMINAL) + [p for e in effects for p in BENCH_EFFECTS[e]]

    def thesis(self) -> np.ndarray:
        """The nominal parameters' values in the model (thesis §3.2): f, c, c_dir, c_prop."""
        p = self.params
        return np.array(
            [
                p.mechanics.dry_friction_Nm,
                p.mechanics.viscous_Nm_s,
                p.directional.conductance_dm3_s_bar,
                p.proportional.conductance_dm3_s_bar,
            ]
        )

    def row(self, th: np.ndarray, effects) -> tuple[np.ndarray, float]:
        """Kernel parameter row (via ``dataclasses.replace`` on the SimParams components and
        ``BenchSetup.effects``) and the command delay [ms] of one fit vector.

        Parameters
        ----------
        th : numpy.ndarray
            Fit vector, laid out as :meth:`specs`: f [N m], c [N m s], c_dir and c_prop [dm3/(s bar)], then
            the parameters of ``effects`` in the units their names give.
        effects : sequence of str
            Effect names whose parameters follow the nominal ones in ``th``. ``transport_delay`` is not put
            in the kernel row but returned as the delay; the torque ripple's sine and cosine parts are
            turned into amplitude and phase; the Coulomb and Stribeck excesses get a kinetic level of 0.

        Returns
        -------
        P : numpy.ndarray
            Kernel parameter row (``benchctl.sim.model.pack`` of the set-up with these effects).
        delay : float
            Command transport delay, in ms (0 without ``transport_delay``).
        """
        p = self.params
        par = dataclasses.replace(
            p,
            mechanics=dataclasses.replace(p.mechanics, dry_friction_Nm=th[0], viscous_Nm_s=th[1]),
            directional=dataclasses.replace(p.directional, conductance_dm3_s_bar=th[2]),
            proportional=dataclasses.replace(p.proportional, conductance_dm3_s_bar=th[3]),
        )
        eff, delay = {}, 0.0
        j = len(NOMINAL)
        for e in effects:
            v = th[j : j + len(BENCH_EFFECTS[e])]
            j += len(v)
            if e == "transport_delay":
                delay = float(v[0]) * 1e3
            else:
                eff[e] = LIBRARY[e].from_fit(v)
        P = _m.pack(dataclasses.replace(self.setup, effects=eff), par)
        return P, delay

    # ---------------------------------------------------------------- commands seen by the valves
    def _delayed(self, d_ms: float):
        bd = self.bd
        n = len(bd.u)
        idx = np.arange(n)
        n0 = int(math.floor(d_ms))
        a = d_ms - n0
        i0 = idx - n0
        i1 = i0 - 1
        # before a segment's first sample the valves hold its first command state (exhaust closed)
        u0 = np.where(i0 >= bd.seg_first, bd.u[np.clip(i0, 0, None)], 5.0)
        u1 = np.where(i1 >= bd.seg_first, bd.u[np.clip(i1, 0, None)], 5.0)
        u = (1 - a) * u0 + a * u1
        ir = idx - int(round(d_ms))
        ok = ir >= bd.seg_first
        dr = np.where(ok, bd.dir[np.clip(ir, 0, None)], bd.dir[bd.seg_first])
        br = np.where(ok, bd.brake[np.clip(ir, 0, None)], 0.0)
        return u, dr, br

    def simulate(self, thetas: np.ndarray, effects, win: Windows):
        """Predicted wheel angle and pressures, each (R, W, L), for parameter rows ``thetas`` (R, p).

        Every window is started from the measured state at its start sample and driven by the measured
        commands (delayed by the row's transport delay), all R x W runs in one simulator call.

        Parameters
        ----------
        thetas : numpy.ndarray
            Fit vectors, shape (R, p), laid out as :meth:`specs` of ``effects``.
        effects : sequence of str
            Effect names whose parameters follow the nominal ones in each row.
        win : Windows
            The windows to simulate (W windows of L samples).

        Returns
        -------
        dict of str to numpy.ndarray
            ``phi_wheel`` (predicted wheel angle, in rad) and ``p_a``, ``p_b``, ``p_exhaust`` (predicted
            motor-end port pressures, in Pa, absolute), each of shape (R, W, L), at samples
            ``start + 1 .. start + L`` of each window.
        """
        bd = self.bd
        R, W, L = len(thetas), win.n, win.length
        rows = [self.row(th, effects) for th in thetas]
        sim = Simulator(self.setup, R * W, self.params)
        sim.P = np.repeat(np.array([r[0] for r in rows]), W, axis=0)
        s = win.start
        # measured initial state per window
        k0, k1 = np.maximum(s - 5, bd.seg_first[s]), s + 5
        om = (bd.phi[k1] - bd.phi[k0]) / ((k1 - k0) * DT)
        pm = {o: np.array([bd.p[o][max(a - 2, f) : a + 3].mean() for a, f in zip(s, bd.seg_first[s])]) for o in P_OUT}
        # sign of the last motion (side of the coupling play, sealed chambers)
        last = np.zeros(W)
        for w, a in enumerate(s):
            f = bd.seg_first[a]
            dd = np.diff(bd.phi[max(f, a - 500) : a + 1])
            nz = np.nonzero(dd)[0]
            last[w] = np.sign(dd[nz[-1]]) if len(nz) else 0.0
        wheel0 = bd.phi[s] + 0.5 * Q_ENCODER
        U = np.empty((R * W, L))
        D = np.empty((R * W, L))
        B = np.empty((R * W, L))
        ue0 = np.empty(R * W)
        sa0 = np.empty(R * W)
        sb0 = np.empty(R * W)
        br0 = np.empty(R * W)
        phi0 = np.empty(R * W)
        for r, (P, d_ms) in enumerate(rows):
            u, dr, br = self._delayed(d_ms)
            a = math.exp(-1e-3 / P[_m.P_TAU_SPOOL])
            ueff = lfilter([1 - a], [1, -a], u - 5.0) + 5.0  # spool position after each sample
            rate = 1e-3 / P[_m.P_T_SWITCH]
            sl = slice(r * W, (r + 1) * W)
            ue0[sl] = np.where(s > bd.seg_first[s], ueff[s - 1], 5.0)
            # directional spools: ramp towards the command of the last few samples
            ta = np.zeros(W)
            tb = np.zeros(W)
            for j in range(8, 0, -1):
                kk = np.maximum(s - j, bd.seg_first[s])
                ta = np.clip(ta + np.where(dr[kk] > 0.5, rate, -rate), 0, 1) if j < 8 else (dr[kk] > 0.5) * 1.0
                tb = np.clip(tb + np.where(dr[kk] < -0.5, rate, -rate), 0, 1) if j < 8 else (dr[kk] < -0.5) * 1.0
            sa0[sl] = ta
            sb0[sl] = tb
            br0[sl] = br[s - 1]
            idx = s[:, None] + np.arange(L)[None, :]
            U[sl] = u[idx]
            D[sl] = dr[idx]
            B[sl] = br[idx]
            phi0[sl] = wheel0 + last * 0.5 * P[P_FX_BACKLASH]
        tile = lambda a: np.tile(a, R)  # noqa: E731
        init_from_measurement(
            sim,
            phi0,
            tile(om),
            tile(pm["p_a"]),
            tile(pm["p_exhaust"]),
            tile(pm["p_b"]),
            sa0,
            sb0,
            ue0,
            br0,
            phi_wheel=tile(wheel0),
            direction=tile(last),
        )
        out = {k: np.empty((R * W, L)) for k in ("phi_wheel",) + P_OUT}
        for k in range(L):
            o = sim.step(D[:, k], U[:, k], B[:, k])
            for key in out:
                out[key][:, k] = o[key]
        return {k: v.reshape(R, W, L) for k, v in out.items()}

    # ---------------------------------------------------------------- residuals
    def measured(self, win: Windows):
        """The measured outputs at the samples the simulation of ``win`` predicts.

        Parameters
        ----------
        win : Windows
            The windows (W windows of L samples).

        Returns
        -------
        dict of str to numpy.ndarray
            ``p_a``, ``p_b``, ``p_exhaust`` (measured port pressures, in Pa, absolute) and ``phi_wheel`` (the
            encoder angle plus half a count, in rad), each of shape (W, L), at samples
            ``start + 1 .. start + L``.
        """
        bd = self.bd
        idx = win.start[:, None] + 1 + np.arange(win.length)[None, :]
        y = {o: bd.p[o][idx] for o in P_OUT}
        y["phi_wheel"] = bd.phi[idx] + 0.5 * Q_ENCODER
        return y

    def residuals(self, pred, win: Windows, y=None):
        """Per output (R, W, n): block speed 'omega' [rad/s], pressures [Pa], and the report-only angle 'phi'.

        Parameters
        ----------
        pred : dict of str to numpy.ndarray
            Predictions of :meth:`simulate` for ``win``, each (R, W, L).
        win : Windows
            The windows that were simulated.
        y : dict of str to numpy.ndarray, optional
            Measured outputs of :meth:`measured` for ``win``; None (or empty) measures them here.

        Returns
        -------
        dict of str to numpy.ndarray
            Predicted minus measured, after the first ``burn`` samples of each window:

            * ``omega``: mean speed error over 20 ms blocks, in rad/s, (R, W, n_blocks);
            * ``p_a``, ``p_b``, ``p_exhaust``: 10 ms block means of the pressure error, in Pa, (R, W, n);
            * ``phi``: angle error relative to the burn-in end, in rad, (R, W, L - burn) (report only);
            * ``t_break``: Cauchy-transformed break-away time error at ``BREAK_SCALE_S``, in s, (R, W, 1),
              0 for a grid window (a prediction without break-away counts as the window end);
            * ``phi_rest``: Cauchy-transformed rest-angle error modulo a vane pitch at ``REST_SCALE_RAD``,
              in rad, (R, W, n_blocks), 0 at blocks where the measured encoder moved.
        """
        y = y or self.measured(win)
        b = self.bd.burn
        edges = np.arange(b, win.length + 1, BLOCK)
        e = pred["phi_wheel"][..., edges - 1] - y["phi_wheel"][:, edges - 1]
        out = {"omega": np.diff(e, axis=-1) / (BLOCK * DT)}
        for o in P_OUT:
            out[o] = _blocks(pred[o][..., b:] - y[o][:, b:])
        ea = pred["phi_wheel"][..., b - 1 :] - y["phi_wheel"][:, b - 1 :]
        out["phi"] = ea[..., 1:] - ea[..., :1]
        # break-away windows: predicted minus measured break-away time [s] (censored at the window end)
        tb = win.t_break
        d = np.abs(pred["phi_wheel"] - self._wheel0(win)[:, None])
        hit = d >= BREAK_TRAVEL
        k = np.argmax(hit, axis=-1)
        dk = np.take_along_axis(d, k[..., None], -1)[..., 0]
        dk1 = np.where(k > 0, np.take_along_axis(d, np.maximum(k - 1, 0)[..., None], -1)[..., 0], 0.0)
        tp = np.where(hit.any(-1), k + (BREAK_TRAVEL - dk1) / np.maximum(dk - dk1, 1e-12), float(win.length))
        out["t_break"] = np.where(np.isfinite(tb), cauchy((tp - np.nan_to_num(tb)) * DT, BREAK_SCALE_S), 0.0)[..., None]
        # rest angle: at the end of every block over which the measured encoder did not move, the predicted
        # wheel angle minus the measured one, wrapped to ±half a vane pitch (a stuck vane motor rests at
        # positions that repeat every pitch; which pitch a slip ends in is slip timing, already in 'omega')
        # and log-transformed (Cauchy) so that a mispredicted slip does not swamp the rest-position shifts
        rest = self.rest_mask(win, y)
        er = (
            np.mod(pred["phi_wheel"][..., edges[1:] - 1] - y["phi_wheel"][:, edges[1:] - 1] + PITCH / 2, PITCH)
            - PITCH / 2
        )
        S = REST_SCALE_RAD
        out["phi_rest"] = np.where(rest, cauchy(er, S), 0.0)
        return out

    def _wheel0(self, win: Windows) -> np.ndarray:
        return self.bd.phi[win.start] + 0.5 * Q_ENCODER

    def rest_mask(self, win: Windows, y=None):
        """(W, n_blocks) True where the measured encoder is still over the whole 20 ms block.

        Parameters
        ----------
        win : Windows
            The windows (blocks of 20 samples after the first ``burn`` samples).
        y : dict of str to numpy.ndarray, optional
            Measured outputs of :meth:`measured` for ``win``; None (or empty) measures them here.

        Returns
        -------
        numpy.ndarray of bool
            Shape (W, n_blocks): True where ``phi_wheel`` does not change over the block (its end sample of
            the previous block included).
        """
        y = y or self.measured(win)
        b = self.bd.burn
        edges = np.arange(b, win.length + 1, BLOCK)
        ph = y["phi_wheel"]
        blk = np.stack([ph[:, a - 1 : c] for a, c in zip(edges[:-1], edges[1:])], axis=1)  # (W, n, BLOCK+1)
        return np.ptp(blk, axis=-1) == 0.0

    def weighted(self, res):
        """Residuals of :meth:`residuals` divided by their noise levels, one row per parameter vector.

        Parameters
        ----------
        res : dict of str to numpy.ndarray
            Residuals of :meth:`residuals` (each with R rows).

        Returns
        -------
        numpy.ndarray
            Shape (R, M), dimensionless: the block speed through the Cauchy transform at ``OMEGA_SCALE``
            over its noise (q/sqrt(6) over 20 ms, in rad/s), the pressure block means over
            ``pressure_noise_pa / sqrt(PBLOCK)``, the rest angles over q/sqrt(12) and the break-away times
            over ``SIG_BREAK_S``, concatenated. Its sum of squares is the fit's cost.
        """
        parts = [cauchy(res["omega"], OMEGA_SCALE).reshape(len(res["omega"]), -1) / self.sig_w]
        parts += [res[o].reshape(len(res[o]), -1) / (self.sig_p / math.sqrt(PBLOCK)) for o in P_OUT]
        parts.append(res["phi_rest"].reshape(len(res["phi_rest"]), -1) / self.sig_rest)
        parts.append(res["t_break"].reshape(len(res["t_break"]), -1) / SIG_BREAK_S)
        return np.concatenate(parts, axis=1)


class BenchProblem:
    kind = "bench"
    #: the round loop refits the current model from the same starting points as the candidates (the
    #: shooting cost is rough: a candidate must beat an equally well optimised base, not a stalled one)
    refit_base = True
    outputs = ("phi", "omega") + P_OUT + ("phi_rest", "t_break")
    units = {
        "phi": "rad (angle error within a window, report only)",
        "omega": "rad/s (mean speed over 20 ms blocks)",
        "p_a": "Pa",
        "p_b": "Pa",
        "p_exhaust": "Pa",
        "phi_rest": "rad (rest-angle error modulo a vane pitch, log-transformed at 0.5°, at blocks where the "
        "measured shaft is still)",
        "t_break": "s (break-away time after a rest, predicted minus measured, log-transformed at 10 ms)",
    }

    def __init__(
        self,
        prep,
        window_ms: int = 200,
        burn_ms: int = 20,
        est_fraction: float = 2 / 3,
        max_est: int = 30,
        max_val: int = 24,
        max_nfev: int = 10,
        cand_nfev: int = 8,
        max_break_est: int = 30,
        max_break_val: int = 24,
    ):
        missing = [c for c in P_OUT if c not in prep.trials[0].columns]
        if missing:
            raise CalibrationDataError(
                f"missing signal(s) {', '.join(missing)}: full-bench calibration needs the three port pressures "
                "'p_a', 'p_b' and 'p_exhaust' (motor end) besides 'phi', 'dir' and 'u_prop'"
            )
        cols = {k: [] for k in ("phi", "dir", "u_prop", "brake") + P_OUT}
        first, starts, brk, tbrk, n0 = [], [], [], [], 0
        for g in prep.trials:
            n = len(g)
            for k in cols:
                cols[k].append(g[k].to_numpy(float) if k in g.columns else np.zeros(n))
            first.append(np.full(n, n0))
            # windows start 50 ms into the segment and leave 10 ms at its end
            starts.append(np.arange(n0 + 50, n0 + n - window_ms - 10, window_ms))
            bs, bt = breakaway_starts(cols["phi"][-1], 0, n, window_ms)
            brk.append(bs + n0)
            tbrk.append(bt)
            n0 += n
        c = {k: np.concatenate(v) for k, v in cols.items()}
        starts = np.concatenate(starts).astype(np.int64)
        if len(starts) < 6:
            raise CalibrationDataError(
                f"too little data: {len(starts)} windows of {window_ms} ms; full-bench "
                "calibration needs at least 6 (about 2 s of record)"
            )
        cut = int(round(est_fraction * n0))
        turns = turning(c["phi"], starts, window_ms)
        est = pick_windows(starts[starts < cut], turns[starts < cut], max_est)
        val = pick_windows(starts[starts >= cut], turns[starts >= cut], max_val)
        # break-away windows (each starts at rest, before the shaft moves again) join the grid windows of
        # their part of the record; a window fully in the estimation part goes there
        brk = np.concatenate(brk)
        tbrk = np.concatenate(tbrk)
        be = even_subset(brk + window_ms < cut, max_break_est)
        bv = even_subset(brk >= cut, max_break_val)

        def wins(grid, bs, bt):
            return Windows(
                np.concatenate([grid, bs]).astype(np.int64), window_ms, np.concatenate([np.full(len(grid), np.nan), bt])
            )

        self.bd = BenchData(
            c["phi"],
            c["dir"],
            c["u_prop"],
            c["brake"],
            {o: c[o] for o in P_OUT},
            np.concatenate(first),
            wins(est, brk[be], tbrk[be]),
            wins(val, brk[bv], tbrk[bv]),
            burn_ms,
        )
        # excitation within the windows: the shaft must turn and the exhaust valve must open
        for name, w in (("estimation", self.bd.est.start), ("validation", self.bd.val.start)):
            moving = int(turning(self.bd.phi, w, window_ms).sum())
            if moving < 2:
                raise CalibrationDataError(
                    f"too little excitation: the shaft turns in only {moving} of the "
                    f"{len(w)} {name} windows; full-bench calibration needs motion"
                )
        self.model = BenchModel(self.bd, prep.setup)
        self.max_nfev, self.cand_nfev = max_nfev, cand_nfev
        self.formulation = (
            f"multiple shooting through the nominal simulator: windows of {window_ms} ms, each re-initialised from "
            "the measured state (encoder angle, speed from the encoder, port pressures; tube segments at the "
            "motor-end pressure; valve spools from the command history), measured commands replayed (1 ms ZOH); "
            f"first {burn_ms} ms of each window not scored; residuals: mean speed over 20 ms blocks and the three "
            f"port pressures as {PBLOCK} ms block means, weighted by their noise levels; bounded least squares (trf) of f, c, c_dir, c_prop "
            f"(+ effect parameters), standard errors from the Jacobian; estimation on {len(est)} windows of the "
            f"first {est_fraction:.0%} of the record, validation on {len(val)} windows of the rest"
        )
        self.notes = [
            "full-bench data: the valve commands are replayed through the simulator; p_supply is not "
            "used (a real rig may not measure it)"
        ]
        self._y = {}

    # ---------------------------------------------------------------- round-loop interface
    def candidates(self) -> list[str]:
        return list(BENCH_EFFECTS)

    def not_applicable(self) -> dict[str, str]:
        return {
            e: f"same term as {p} of (3.15) on this data: absorbed by the fit of {p}" for e, p in MECH_ABSORBED.items()
        }

    def _cost_rows(self, thetas, effects, win):
        key = id(win)
        if key not in self._y:
            self._y[key] = self.model.measured(win)
        pred = self.model.simulate(np.atleast_2d(thetas), effects, win)
        return self.model.residuals(pred, win, self._y[key])

    def fit(self, effects: tuple[str, ...], start=None, fixed: dict[int, float] | None = None) -> dict:
        """Fit the nominal parameters and those of ``effects`` on the estimation windows.

        ``start``: the current fit (its ``effects`` a prefix of ``effects``), or None for the nominal model
        from the thesis values. ``fixed``: parameter index → value held fixed (not fitted; the split
        formulation of :mod:`.full_bench` holds the mechanics found on the shaft windows).

        Parameters
        ----------
        effects : tuple of str
            Effect names (keys of :data:`BENCH_EFFECTS`) whose parameters are fitted besides f, c, c_dir and
            c_prop.
        start : dict, optional
            A fit result of this method (its ``effects`` and ``theta``) the fit starts from; the new effects
            start from the best, by estimation cost, of their :data:`STARTS` grid. None starts the nominal
            parameters from the thesis values.
        fixed : dict of int to float, optional
            Fit-vector index to value held fixed (in the parameter's unit, see :meth:`BenchModel.specs`);
            None fits every parameter. With index 0 (f) held, the friction effects do not also start with a
            lowered f.

        Returns
        -------
        dict
            The fit result: ``effects``, ``theta`` (the fit vector), ``se_theta`` (its standard errors from
            the Jacobian, NaN for a held parameter), ``params`` and ``effect_params`` (value, standard error
            and unit per parameter), ``n_params``, ``cost_est`` (the estimation cost at ``theta``),
            ``resid_val``, ``resid_score`` and ``y_val`` (validation residuals, raw and as scored, and the
            measured outputs, per output), ``phi_val`` and ``resid_val_full``/``resid_est_full`` (residuals
            per record sample, NaN outside the windows).
        """
        effects = tuple(effects)
        fixed = dict(fixed or {})
        specs = self.model.specs(effects)
        p = len(specs)
        lo = np.array([s.lo for s in specs])
        hi = np.array([s.hi for s in specs])
        typ = np.array([s.typ for s in specs])
        h = np.array([s.step or 1e-2 * s.typ for s in specs])
        nb = len(NOMINAL)
        thesis = self.model.thesis()
        if start is None:
            base_eff, bases = (), [thesis]
        else:
            base_eff = tuple(start["effects"])
            # the current fit has bent the nominal parameters to mimic the missing effect: also start the
            # new effect from the thesis values of the nominal parameters
            bases = [start["theta"], np.concatenate([thesis, start["theta"][nb:]])]
        new = effects[len(base_eff) :]
        win = self.bd.est
        # starting points for the new effect parameters: the best of a few, by estimation cost (one call)
        cands = start_points(bases, new, STARTS, lower_f=0 not in fixed)
        for i, v in fixed.items():
            cands[:, i] = v
        cands = np.unique(np.clip(cands, lo, hi), axis=0)
        if len(cands) > 1:
            W = self.model.weighted(self._cost_rows(cands, effects, win))
            th0 = cands[int(np.argmin(np.sum(W**2, axis=1)))]
        else:
            th0 = cands[0]
        free = np.array([i for i in range(p) if i not in fixed], np.int64)
        cache = {}

        def full(z):
            th = th0.copy()
            th[free] = z
            return th

        def fun(z):
            k = z.tobytes()
            if k not in cache:
                cache.clear()
                cache[k] = self.model.weighted(self._cost_rows(full(z)[None], effects, win))[0]
            return cache[k]

        def jac(z):
            th = full(z)
            steps = np.where(th + h <= hi, h, -h)[free]
            T = np.vstack([th] + [th + np.eye(p)[i] * st for i, st in zip(free, steps)])
            Wr = self.model.weighted(self._cost_rows(T, effects, win))
            cache.clear()
            cache[z.tobytes()] = Wr[0]
            return ((Wr[1:] - Wr[0]) / steps[:, None]).T

        res = least_squares(
            fun,
            th0[free],
            jac=jac,
            bounds=(lo[free], hi[free]),
            x_scale=typ[free],
            method="trf",
            max_nfev=self.max_nfev if not new and start is None else self.cand_nfev,
            xtol=1e-4,
            ftol=1e-6,
        )
        th = full(res.x)
        Jm = jac(res.x)
        r = fun(res.x)
        s2 = float(r @ r) / max(1, len(r) - len(free))
        cov = np.linalg.pinv(Jm.T @ Jm) * s2
        se = np.full(p, np.nan)
        se[free] = np.sqrt(np.clip(np.diag(cov), 0, None))
        return self._result(effects, th, se, p)

    def _result(self, effects, th, se, p) -> dict:
        resv = self._cost_rows(th[None], effects, self.bd.val)
        rese = self._cost_rows(th[None], effects, self.bd.est)
        y = self._y[id(self.bd.val)]
        b = self.bd.burn
        edges = np.arange(b, self.bd.val.length + 1, BLOCK)
        yw = y["phi_wheel"]
        yv = {"omega": (np.diff(yw[:, edges - 1], axis=-1) / (BLOCK * DT)).ravel()}
        for o in P_OUT:
            yv[o] = _blocks(y[o][:, b:]).ravel()
        rest = self.model.rest_mask(self.bd.val, y)
        yv["phi_rest"] = (np.mod(yw[:, edges[1:] - 1], PITCH) - PITCH / 2)[rest]
        bmask = np.isfinite(self.bd.val.t_break)
        yv["t_break"] = self.bd.val.t_break[bmask] * DT
        scored = ("omega",) + P_OUT + ("phi_rest", "t_break")
        params = {
            n.name: {"value": float(v), "se": float(s), "unit": UNITS[n.name]} for n, v, s in zip(NOMINAL, th, se)
        }
        eff = {}
        j = len(NOMINAL)
        for e in effects:
            k = len(BENCH_EFFECTS[e])
            eff[e] = effect_report(e, th[j : j + k], se[j : j + k])
            j += k
        return {
            "effects": tuple(effects),
            "theta": th,
            "params": params,
            "effect_params": eff,
            "n_params": p,
            "se_theta": np.asarray(se, float),
            # estimation cost: the fit's objective at th
            "cost_est": float(np.sum(self.model.weighted(rese) ** 2)),
            "resid_val": {
                o: (
                    resv[o][0][rest]
                    if o == "phi_rest"
                    else resv[o][0][bmask, 0]
                    if o == "t_break"
                    else resv[o][0].ravel()
                )
                for o in scored
            },
            "y_val": yv,
            # the score sees the block speed through the same Cauchy transform as the fit
            "resid_score": {
                o: (
                    cauchy(resv[o][0].ravel(), OMEGA_SCALE)
                    if o == "omega"
                    else (
                        resv[o][0][rest]
                        if o == "phi_rest"
                        else resv[o][0][bmask, 0]
                        if o == "t_break"
                        else resv[o][0].ravel()
                    )
                )
                for o in scored
            },
            "phi_val": resv["phi"][0].ravel(),
            "resid_val_full": self._full(resv, self.bd.val),
            "resid_est_full": self._full(rese, self.bd.est),
        }

    def _full(self, res, win: Windows) -> dict:
        n = len(self.bd.phi)
        b = self.bd.burn
        out = {}
        edges = np.arange(b, win.length + 1, BLOCK)
        for o in self.outputs:
            a = np.full(n, np.nan)
            for w, s in enumerate(win.start):
                if o == "omega":
                    a[s + edges[1:]] = res[o][0, w]
                elif o == "t_break":
                    if np.isfinite(win.t_break[w]):
                        a[s + int(win.t_break[w])] = res[o][0, w, 0]
                elif o == "phi_rest":
                    r = self.model.rest_mask(win, self._y[id(win)])[w]
                    a[s + edges[1:][r]] = res[o][0, w][r]
                elif o == "phi":
                    a[s + 1 + b : s + 1 + win.length] = res[o][0, w]
                else:
                    a[s + b + PBLOCK * np.arange(1, res[o].shape[-1] + 1)] = res[o][0, w]
            out[o] = a
        return out

    def error_summary(self, fr: dict) -> dict:
        """Validation RMS and fit % per output (:func:`.rounds.error_summary`), with the window angle 'phi'.

        Parameters
        ----------
        fr : dict
            A fit result of :meth:`fit`.

        Returns
        -------
        dict
            ``rms`` (output to RMS validation error, in the output's unit: rad, rad/s, Pa, s) and ``fit_pct``
            (output to the share of the measured output's variation explained, in %); 'phi' gets the RMS of
            the window angle error and a fit % of NaN.
        """
        from analysis.calibration.rounds import error_summary

        es = error_summary(fr)
        e = fr["phi_val"]
        es["rms"] = {"phi": float(np.sqrt(np.mean(e**2)))} | es["rms"]
        es["fit_pct"] = {"phi": float("nan")} | es["fit_pct"]
        return es

    def regressors(self, fitres) -> dict:
        """Signals at the validation samples for the residual diagnosis (:func:`.residuals.diagnose`).

        Parameters
        ----------
        fitres : dict
            A fit result of :meth:`fit`; its ``resid_val_full['phi']`` marks the validation samples.

        Returns
        -------
        dict
            ``mask`` (bool per record sample: the validation samples), and at those samples ``omega`` (the
            encoder angle smoothed over 21 samples and differentiated, in rad/s), ``phi`` (in rad), ``dp``
            (``p_a - p_b``, in Pa), ``flow`` (an exhaust flow proxy: ``max(u_prop - 5 V, 0)`` times the square
            root of the exhaust gauge pressure in Pa) and ``input`` (the commands ``u_prop`` in V and ``dir``).
        """
        bd = self.bd
        m = np.isfinite(fitres["resid_val_full"]["phi"])
        sm = np.convolve(bd.phi, np.ones(21) / 21, mode="same")
        om = np.gradient(sm, DT)
        dp = bd.p["p_a"] - bd.p["p_b"]
        flow = np.clip(bd.u - 5.0, 0, None) * np.sqrt(np.clip(bd.p["p_exhaust"] - _m.P_ATM, 0, None))
        return {
            "mask": m,
            "omega": om[m],
            "phi": bd.phi[m],
            "dp": dp[m],
            "flow": flow[m],
            "input": {"u_prop": bd.u[m], "dir": bd.dir[m]},
        }


def start_points(bases: list[np.ndarray], new: tuple[str, ...], grids: dict, lower_f: bool = True) -> np.ndarray:
    """Starting points of a fit that adds the effects ``new`` to each base vector: every base with every
    combination of the new effects' grid values (``grids[effect]``: a list of parameter lists). Extra
    dry friction at low speed: the fitted f (slot 0) has absorbed part of it (an average over the
    speeds of the record), so with ``lower_f`` the friction effects also start with f lowered by half
    and by all of their static excess.

    Parameters
    ----------
    bases : list of numpy.ndarray
        Base fit vectors (all of the same length: the current model's parameters).
    new : tuple of str
        Names of the effects added; their parameters follow the base's in each starting point.
    grids : dict
        Effect name to its list of starting parameter lists (as :data:`STARTS`); every effect of ``new``
        must be in it.
    lower_f : bool, optional
        Whether a Coulomb or Stribeck friction effect also starts with f (slot 0, in N m) lowered by half
        and by all of its static excess (clipped at 0). Default True.

    Returns
    -------
    numpy.ndarray
        Starting points, one per row (bases x grid combinations, plus the lowered-f copies).
    """
    combos = [[]]
    for e in new:
        combos = [c + g for c in combos for g in grids[e]]
    cands = [np.concatenate([b, c]) for b in bases for c in combos]
    j = len(bases[0])
    for e in new:
        if lower_f and e in ("coulomb_friction", "stribeck_friction"):
            extra = []
            for c in cands:
                for a in (0.5, 1.0):
                    v = c.copy()
                    v[0] = max(0.0, v[0] - a * v[j])
                    extra.append(v)
            cands += extra
        j += len(BENCH_EFFECTS[e])
    return np.array(cands)


def effect_report(name: str, values, se) -> dict:
    """An effect's fitted parameters under their report names, with standard errors.

    Parameters
    ----------
    name : str
        Effect name (a key of :data:`BENCH_EFFECTS`).
    values : array_like
        The effect's fitted parameters, in the order and units of ``BENCH_EFFECTS[name]``.
    se : array_like
        Their standard errors (1 sigma), same units.

    Returns
    -------
    dict
        Parameter name to ``{"value", "se"}``: the effect's own
        :meth:`~benchctl.sim.effects.base.Effect.report` (the torque ripple's sine and cosine parts as
        ``amplitude_Nm`` and ``phase_deg``; the Coulomb and Stribeck friction with ``kinetic_Nm`` 0 and a
        note, the kinetic level being counted in f).
    """
    return LIBRARY[name].report(np.asarray(values), np.asarray(se))
