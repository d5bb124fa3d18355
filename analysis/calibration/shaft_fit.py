"""The shaft half of full-bench calibration (:mod:`.full_bench`): the shaft of eq. (3.15) driven by the torque
of eq. (3.17) from the *measured* port pressures (:mod:`.shaft`), on shaft windows — slow moves from rest,
the break-aways, creep and stops — and its fits.

:class:`ShaftFit` is a mixin of :class:`.full_bench.FullBenchProblem`: it cuts the record into shaft windows
(:meth:`ShaftFit._init_shaft`), simulates them for many parameter rows at once, fits the motor dry friction
``f``, the viscous ``c`` and the mechanical effects by bounded least squares of the angle error
(Cauchy-transformed at :data:`SHAFT_SCALE_RAD`, weighted by the encoder's quantisation) and a compass
search, and in a closed-loop campaign fits each trial's Prony brake level as a random effect
(:meth:`ShaftFit._shaft_fit`, :meth:`ShaftFit._shaft_parts`). It needs ``self.model``
(:class:`.bench.BenchModel`) before :meth:`ShaftFit._init_shaft` runs.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from analysis.calibration import bench as _b
from analysis.calibration.bench import BENCH_EFFECTS, NOMINAL, STARTS, cauchy, start_points
from analysis.calibration.data import Q_ENCODER
from analysis.calibration.mechanics import MECH_EFFECTS, window_robust_se
from analysis.calibration.shaft import BURN_MS, shaft_windows, simulate_shaft, smooth_pressure
from benchctl.sim import model as _m

#: longest shaft window [samples]; *chosen*: 150 ms covers the break-away, the first slips and the
#: play at a reversal; longer windows add stick–slip sequences that a tiny torque change re-orders
#: (at 300 ms the clean-data false alarms and misses over seeds 3–6 were 2 and 3 of 24, at 150 ms 0 and 0)
SHAFT_MS = 150
#: most shaft windows per part (evenly spaced over the part's rests); *chosen*: the open-loop excitation
#: has 13–25 estimation and 4–13 validation windows (seeds 3–6), a 5 m positioning campaign (50 trials,
#: stick–slip at every approach) 801 and 395, which made every candidate fit minutes long
MAX_SHAFT_EST, MAX_SHAFT_VAL = 120, 80


#: scale of the Cauchy transform of the shaft-window angle error [rad]; *estimate*: 1°, ten times the
#: median error of the nominal model on clean data (0.1°) and below the median errors of a missing
#: mechanical effect at its default size (1–50°); a break-away mispredicted by a few ms in a slow creep
#: gives errors of tens of degrees, which count about logarithmically
SHAFT_SCALE_RAD = math.radians(1.0)
#: blocks of the shaft-window speed error [samples] and its Cauchy scale [rad/s] (as the shooting
#: windows' block speed, :data:`.bench.OMEGA_SCALE`)
SHAFT_BLOCK = 20
OMEGA_SHAFT_SCALE = 1.0
#: least-squares evaluations of a shaft fit (one evaluation: every window for every Jacobian row)
SHAFT_NFEV = 30
#: iterations of the compass search that follows least squares in a shaft fit (:meth:`ShaftFit._compass`)
COMPASS_ITERS = 10
#: starting values of the motor dry friction for the nominal shaft fit, × the thesis value
F_STARTS = (0.6, 0.8, 1.0, 1.25, 1.5)
#: finer grids than the shooting fit's (a shaft evaluation is cheap): static excess of extra dry
#: friction [N m] and coupling play [°]
SHAFT_STARTS = {
    "coulomb_friction": [[0.0], [0.25e-3], [0.5e-3], [1e-3], [2e-3], [4e-3]],
    "backlash": [[0.0], [0.2], [0.5], [1.0], [2.0], [4.0]],
    "torque_offset": [[-2e-3], [-1e-3], [-0.3e-3], [0.0], [0.3e-3], [1e-3], [2e-3]],
}
MECH = tuple(MECH_EFFECTS)
#: alternations of the trials' brake levels and the mechanics in the nominal shaft fit with random effects
#: (:meth:`ShaftFit._shaft_fit`; a candidate starts from the levels of the model before it and
#: refines them once)
RE_ROUNDS = 2
#: starting points (the best by their cost at the current levels) from which the levels are first searched
RE_STARTS = 5
#: offsets of a trial's standardised brake level tried around its current value (steps of σ/4: 2 % of the
#: brake's friction at the default 8 % scatter, 0.15 mN m of break-away)
RE_GRID = np.linspace(-3.0, 3.0, 25)
#: each further grid of the level search is the previous one shrunk by this factor around each trial's best
#: (step σ/4, σ/32, σ/256: 2 %, 0.25 %, 0.03 % of the brake's friction)
RE_REFINE = 1.0 / 8.0
RE_STAGES = 3


class ShaftFit:
    """The shaft windows of a full-bench record and their fits (see the module docstring)."""

    def _init_shaft(self, bd, prep, est_fraction: float):
        """Cut ``bd`` (:class:`.bench.BenchData`) into estimation and validation shaft windows; returns the masks
        of the windows kept in each part (before the caps)."""
        n = len(bd.phi)
        ends = np.empty(n, np.int64)
        for f in np.unique(bd.seg_first):
            m = bd.seg_first == f
            ends[m] = np.nonzero(m)[0][-1] + 1
        ss, sl, sd = shaft_windows(bd.phi, bd.seg_first, ends, Q_ENCODER, SHAFT_MS)
        keep = np.array([not np.any(bd.brake[max(0, a - BURN_MS) : a + L + 2] > 0.5) for a, L in zip(ss, sl)], bool)
        ss, sl, sd = ss[keep], sl[keep], sd[keep]
        cut = int(round(est_fraction * n))
        e, v = ss + sl < cut, ss >= cut
        e, v = _b.even_subset(e, MAX_SHAFT_EST), _b.even_subset(v, MAX_SHAFT_VAL)
        self.sh = {"est": (ss[e], sl[e], sd[e]), "val": (ss[v], sl[v], sd[v])}
        self.split = bool(e.sum() >= 3 and v.sum() >= 2)
        # the brake level of each trial (random effect, see _shaft_fit and _shaft_parts): one slot per trial
        # with windows in the part, the window's slot in re_slot[part]
        self.scatter = float(getattr(prep, "brake_scatter_rel", 0.0) or 0.0)
        self.re_slot, self.n_slots, self._res_win = {}, {}, {}
        for k in ("est", "val"):
            tr = np.unique(bd.seg_first[self.sh[k][0]])
            self.re_slot[k] = np.searchsorted(tr, bd.seg_first[self.sh[k][0]])
            self.n_slots[k] = int(len(tr)) if self.scatter > 0 and self.split else 0
            self._res_win[k] = np.repeat(np.arange(len(self.sh[k][0])), self.sh[k][1])
        self.n_re = self.n_slots["est"]
        self._idx = {
            k: (
                np.concatenate([np.arange(a + 1, a + L + 1) for a, L in zip(st, ln)])
                if len(st)
                else np.zeros(0, np.int64)
            )
            for k, (st, ln, _) in self.sh.items()
        }
        self.pm = np.ascontiguousarray(
            np.stack([smooth_pressure(bd.p[o], bd.seg_first) for o in ("p_a", "p_exhaust", "p_b")], axis=1)
        )
        self.phim = bd.phi + 0.5 * Q_ENCODER
        self.G = _m.geometry_table(self.model.params.geometry)
        self.sig = Q_ENCODER / math.sqrt(12.0)
        return e, v

    def _mech_index(self, effects) -> np.ndarray:
        idx, j = [0, 1], len(NOMINAL)
        for e in effects:
            k = len(BENCH_EFFECTS[e])
            if e in MECH:
                idx += list(range(j, j + k))
            j += k
        return np.array(idx, np.int64)

    def shaft_error(self, thetas, effects, part: str, brake_scale=None) -> np.ndarray:
        """Raw angle error (R, n) on the shaft windows of ``part`` ('est' or 'val'); ``brake_scale``: the
        Prony brake's factor per row and window (one level if None).

        Parameters
        ----------
        thetas : numpy.ndarray
            Full-bench fit vectors, shape (R, p) or (p,): f [N m], c [N m s], c_dir, c_prop
            [dm3/(s bar)], then the effects' parameters (:meth:`.bench.BenchModel.specs`).
        effects : tuple of str
            The effects whose parameters follow the nominal ones in ``thetas``.
        part : str
            ``'est'`` or ``'val'``.
        brake_scale : numpy.ndarray, optional
            Factor on the Prony brake's static and kinetic friction, broadcastable to (R, W) for the W
            windows of ``part`` (:meth:`brake_scale`); None: 1 (the set-up's level).

        Returns
        -------
        numpy.ndarray
            Predicted minus measured (+ half a count) encoder-wheel angle [rad], shape (R, n), n the
            predicted samples of all windows of ``part`` in window order; shape (R, 0) without windows.
        """
        thetas = np.atleast_2d(thetas)
        st, ln, sd = self.sh[part]
        if not len(st):
            return np.zeros((len(thetas), 0))
        P = np.ascontiguousarray(np.array([self.model.row(th, effects)[0] for th in thetas]))
        out = np.full((len(thetas), len(self.phim)), np.nan)
        bs = (
            np.ones((len(thetas), len(st)))
            if brake_scale is None
            else np.ascontiguousarray(np.broadcast_to(brake_scale, (len(thetas), len(st))), dtype=float)
        )
        simulate_shaft(P, self.G, self.pm, self.phim, st, ln, sd, BURN_MS, self.model.params.min_substeps, out, bs)
        idx = self._sh_index(part)
        return out[:, idx] - self.phim[idx][None, :]

    def _sh_index(self, part):
        """Sample indices of the predicted samples of the shaft windows of ``part``, in window order."""
        return self._idx[part]

    def _block_speed(self, err: np.ndarray, part: str) -> np.ndarray:
        """Mean speed error over consecutive ``SHAFT_BLOCK``-sample blocks of every window [rad/s]: the
        increments of the angle error (the angle error of a shooting window accumulates, its increments
        are nearly independent)."""
        out, j = [], 0
        for L in self.sh[part][1]:
            e = np.concatenate([[0.0], err[j : j + L]])
            nb_ = L // SHAFT_BLOCK
            out.append(np.diff(e[::SHAFT_BLOCK][: nb_ + 1]) / (SHAFT_BLOCK * 1e-3))
            j += L
        return np.concatenate(out) if out else np.zeros(0)

    def _weighted(self, err):
        return cauchy(err, SHAFT_SCALE_RAD) / self.sig

    def brake_scale(self, u, part: str) -> np.ndarray | None:
        """The Prony brake's factor in each window of ``part`` from the standardised levels ``u`` of that
        part's trials (``1 + scatter · u``; ``u`` may have leading axes, one row of levels per parameter
        row), None without random effects.

        Parameters
        ----------
        u : numpy.ndarray or None
            Standardised brake levels (dimensionless), shape (..., trials of ``part`` with windows);
            None: no random effects.
        part : str
            ``'est'`` or ``'val'``.

        Returns
        -------
        numpy.ndarray or None
            The factor per window of ``part`` (dimensionless), shape (..., W); None when ``u`` is None or
            the record has no random effects.
        """
        if u is None or not self.n_re:
            return None
        return 1.0 + self.scatter * np.asarray(u)[..., self.re_slot[part]]

    def _shaft_fit(self, effects, cands: np.ndarray, fixed: dict[int, float] | None = None, u0=None):
        """Fit the mechanical components of theta (but ``fixed``) from the best of ``cands`` (rows of full theta).

        With the brake's trial scatter (closed-loop campaigns), each estimation trial's brake level is fitted
        too: a random effect ``1 + σ u_t`` on the Prony brake's static and kinetic friction, ``σ`` the plan's
        scatter, with the Gaussian prior ``u_t ~ N(0, 1)`` (penalised least squares, the maximum a posteriori
        estimate of a nonlinear mixed-effects model; Pinheiro & Bates 2000, "Mixed-Effects Models in S and
        S-PLUS", §7.1), centred: the levels' mean over the estimation trials is the set-up's level, which
        the nominal model assumes for every trial. One level for every trial biased f high: the trials whose
        brake grips harder stick and slip more often and give more windows from rest (``positioning_5m``,
        true f 1.0 mN m: 1.73 with one level, 1.05 with the levels, 1.00 with each trial's true level, 50
        trials; 1.41 and 1.12 on 16 trials). What is left is the estimation trials' mean deviation from the
        set-up's level, which f takes up (0.07 and 0.15 mN m of static friction on those two campaigns),
        ≈ σ · 7.32 mN m / √trials. Without centring, f and the mean level trade off along a ridge (both add to
        the static and the kinetic friction, 1:1 and 7.32:5.37) that the data hardly resolve: 1.00 on 50
        trials, but 0.6 and 0.8 (the lowest starting points) on 12 and 16.

        A trial's cost is sharp and rough in its level, so the fit alternates (block coordinate descent):
        the levels by a refined grid (:meth:`_brake_levels`), searched from the :data:`RE_STARTS` best
        starting points, then the mechanics with the levels held (:meth:`_mech_fit`), :data:`RE_ROUNDS`
        times; a candidate or refit starts from the levels ``u0`` of the model before it and refines them
        once. Returns theta, its standard errors (with the levels held), the cost (the prior included) and
        ``u`` (None without random effects)."""
        specs = self.model.specs(effects)
        fixed = fixed or {}
        mi = np.array([i for i in self._mech_index(effects) if int(i) not in fixed], np.int64)
        lo = np.array([s.lo for s in specs])
        hi = np.array([s.hi for s in specs])
        cands = np.array(np.atleast_2d(cands), float)
        for i, v in fixed.items():
            cands[:, i] = v
        cands = np.unique(np.clip(cands, lo, hi), axis=0)
        nre = self.n_re
        u = (np.zeros(nre) if u0 is None or len(u0) != nre else np.asarray(u0, float).copy()) if nre else None
        W = self._weighted(self.shaft_error(cands, effects, "est", self.brake_scale(u, "est")))
        c0 = np.sum(W**2, axis=1)
        th = cands[int(np.argmin(c0))].copy()
        rounds = 1
        if nre and u0 is None:
            # the levels fitted to a start's f take up its error: they are searched from several starting
            # points and the best kept, compared after two grids (after the first alone the costs do not yet
            # rank the starts: f 0.6 came out best at seed 0 of 50 trials, 1.0 after two)
            best = None
            for k in np.argsort(c0)[:RE_STARTS]:
                uk, ck = self._brake_levels(cands[k], effects, u, 0, RE_STAGES - 1)
                if best is None or ck < best[2]:
                    best = (cands[k].copy(), uk, ck)
            th = best[0]
            u, _ = self._brake_levels(th, effects, best[1], RE_STAGES - 1)
            rounds = RE_ROUNDS
        elif nre:
            # a candidate or a refit: the levels of the model it starts from, refined
            u, _ = self._brake_levels(th, effects, u, 1)
        for r in range(rounds):
            if r:
                u, _ = self._brake_levels(th, effects, u, 1)
            th, se, cost = self._mech_fit(effects, th, mi, specs, u)
        return th, se, cost, u

    def _brake_levels(
        self, th, effects, u, first: int = 0, last: int = None, part: str = "est"
    ) -> tuple[np.ndarray, float]:
        """Each trial's standardised brake level in ``part`` with the mechanics ``th`` held, centred to mean
        0, and the cost before centring (window costs summed per trial, plus the prior ``u²``).

        A trial's cost is sharp and rough in its level (1 % of the brake's friction moves a break-away by
        milliseconds), so the search is a grid refined around each trial's best point: the offsets of
        :data:`RE_GRID` around ``u``, then that grid shrunk by :data:`RE_REFINE` around the best, and so
        on: grids ``first`` to ``last`` (excluded; default :data:`RE_STAGES`). All trials share each
        evaluation (each window belongs to one trial)."""
        slot, n = self.re_slot[part], self.n_slots[part]
        u = np.asarray(u, float).copy()
        cost = math.nan
        for st in range(first, RE_STAGES if last is None else last):
            grid = np.clip(u[None, :] + RE_GRID[:, None] * RE_REFINE**st, -3.0, 3.0)  # (G, n)
            bs = 1.0 + self.scatter * grid[:, slot]  # (G, windows)
            W = self._weighted(self.shaft_error(np.repeat(th[None], len(grid), 0), effects, part, bs)) ** 2
            per_trial = np.zeros((len(grid), n))
            np.add.at(per_trial.T, slot[self._res_win[part]], W.T)
            per_trial += grid**2
            k = np.argmin(per_trial, axis=0)
            u = grid[k, np.arange(n)]
            cost = float(per_trial[k, np.arange(n)].sum())
        return u - u.mean(), cost

    def _mech_fit(self, effects, th0, mi, specs, u):
        """Least squares then compass search of the mechanical components ``mi`` of theta from ``th0``, the
        trials' brake levels ``u`` held (None: one level). Returns theta, its standard errors and the cost
        (with the levels' prior ``Σ u²``)."""
        lo = np.array([s.lo for s in specs])
        hi = np.array([s.hi for s in specs])
        typ = np.array([s.typ for s in specs])
        h = np.array([s.step or 1e-2 * s.typ for s in specs])
        bs_est = self.brake_scale(u, "est")
        prior = float(np.sum(np.asarray(u) ** 2)) if u is not None else 0.0

        def full(z):
            th = th0.copy()
            th[mi] = z
            return th

        def werr(Z):
            return self._weighted(self.shaft_error(np.array([full(q) for q in Z]), effects, "est", bs_est))

        cache = {}

        def fun(z):
            k = z.tobytes()
            if k not in cache:
                cache.clear()
                cache[k] = werr(z[None])[0]
            return cache[k]

        def jac(z):
            steps = np.where(z + h[mi] <= hi[mi], h[mi], -h[mi])
            Wr = werr(np.vstack([z] + [z + np.eye(len(z))[i] * s for i, s in enumerate(steps)]))
            cache.clear()
            cache[z.tobytes()] = Wr[0]
            return ((Wr[1:] - Wr[0]) / steps[:, None]).T

        res = least_squares(
            fun,
            th0[mi],
            jac=jac,
            bounds=(lo[mi], hi[mi]),
            x_scale=typ[mi],
            method="trf",
            max_nfev=SHAFT_NFEV,
            xtol=1e-4,
            ftol=1e-6,
        )
        z = self._compass(lambda Z: np.sum(werr(Z) ** 2, axis=1), res.x, lo[mi], hi[mi], typ[mi])
        th = full(z)
        r = fun(z)
        Jm = jac(z)
        se = np.full(len(th), np.nan)
        # the delete-one-window jackknife, as on mechanics-only data: a window's angle error integrates the
        # torque's error over the window, so its samples are far from independent
        se[mi] = window_robust_se(Jm, r, self._res_win["est"])
        return th, se, float(r @ r) + prior

    @staticmethod
    def _compass(cost, z, lo, hi, typ, iters: int = COMPASS_ITERS) -> np.ndarray:
        """Compass (pattern) search from ``z``: each iteration tries ±δ along every coordinate (one batch of
        2n rows), moves to the best if it is lower, else halves δ (Kolda, Lewis & Torczon 2003,
        "Optimization by direct search", SIAM Review 45(3)). The shaft cost is piecewise constant at
        small steps (a break-away moves by whole sub-steps), where the trust-region steps of
        least squares end; δ starts at a quarter of each parameter's typical size or value."""
        z = np.asarray(z, float).copy()
        d = np.maximum(0.25 * np.abs(z), 0.25 * typ)
        c0 = float(cost(z[None])[0])
        for _ in range(iters):
            Z = []
            for i in range(len(z)):
                for sgn in (-1.0, 1.0):
                    q = z.copy()
                    q[i] = np.clip(q[i] + sgn * d[i], lo[i], hi[i])
                    Z.append(q)
            c = cost(np.array(Z))
            k = int(np.argmin(c))
            if c[k] < c0:
                z, c0 = Z[k], float(c[k])
            else:
                d *= 0.5
        return z

    def _shaft_cands(self, effects, start) -> np.ndarray:
        """Starting points of a shaft fit: the current fit and the thesis f, c (a grid of f for the nominal
        model), with the new effects' grids (:func:`.bench.start_points`)."""
        thesis = self.model.thesis()
        if start is None:
            base_eff = ()
            bases = [np.concatenate([[thesis[0] * a], thesis[1:]]) for a in F_STARTS]
        else:
            base_eff = tuple(start["effects"])
            bases = [start["theta"], np.concatenate([thesis[:2], start["theta"][2:]])]
        return start_points(bases, effects[len(base_eff) :], {**STARTS, **SHAFT_STARTS})

    def _shaft_parts(self, fr: dict, effects, th, u=None, v0=None) -> None:
        """Add the shaft outputs of parameter vector ``th`` (and the estimation trials' brake levels ``u``)
        to a fit result (in place).

        With random effects, the validation trials' levels are fitted too, with the model held (from
        ``v0``, the levels of the model a candidate starts from, when given): the model is judged on each
        trial up to its brake level, as mechanics-only calibration re-fits the initial speeds of its
        moving validation windows. Centred, as the estimation levels, so that a wrong mean friction still
        shows."""
        v = None
        if u is not None and self.n_slots["val"]:
            v0 = None if v0 is None or len(v0) != self.n_slots["val"] else np.asarray(v0, float)
            v, _ = self._brake_levels(
                th, effects, np.zeros(self.n_slots["val"]) if v0 is None else v0, 0 if v0 is None else 1, part="val"
            )
        ev = self.shaft_error(th, effects, "val", self.brake_scale(v, "val"))[0]
        ee = self.shaft_error(th, effects, "est", self.brake_scale(u, "est"))[0]
        fr["brake_u"] = None if u is None else np.asarray(u, float)
        fr["brake_v"] = v
        if u is not None:
            sc = 1.0 + self.scatter * np.asarray(u, float)
            fr["random_effects"] = {
                "prony_brake_level": {
                    "trials": int(len(sc)),
                    "mean": float(np.mean(sc)),
                    "sd": float(np.std(sc, ddof=1)) if len(sc) > 1 else math.nan,
                    "prior_sd": self.scatter,
                    "validation_trials": self.n_slots["val"],
                    "unit": "x the set-up's Prony brake friction",
                }
            }
        iv, ie = self._sh_index("val"), self._sh_index("est")
        st0 = np.concatenate([np.full(L, a) for a, L in zip(self.sh["val"][0], self.sh["val"][1])])
        fr["resid_val"]["phi_shaft"] = ev
        fr["resid_score"]["phi_shaft"] = cauchy(ev, SHAFT_SCALE_RAD)
        wv = self._block_speed(ev, "val")
        fr["resid_val"]["omega_shaft"] = wv
        fr["resid_score"]["omega_shaft"] = cauchy(wv, OMEGA_SHAFT_SCALE)
        fr["y_val"]["omega_shaft"] = self._block_speed(self.phim[iv] - self.phim[st0], "val")
        fr["y_val"]["phi_shaft"] = self.phim[iv] - self.phim[st0]
        for key, idx, e in (("resid_val_full", iv, ev), ("resid_est_full", ie, ee)):
            a = np.full(len(self.phim), np.nan)
            a[idx] = e
            fr[key]["phi_shaft"] = a
