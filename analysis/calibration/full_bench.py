"""Full-bench calibration, split into the two subsystems of the bench.

The motor-end port pressures are measured, so full-bench data can be cut where the thesis cuts the
model (§3.2: pneumatics → torque → shaft) and each half judged on the data that shows it:

* **Mechanics** (eq. 3.15 with the torque of eq. 3.17 from the *measured* pressures,
  :mod:`.shaft`): the motor dry friction ``f`` and viscous ``c`` and the mechanical effects
  (``torque_offset``, ``coulomb_friction``, ``stribeck_friction``, ``torque_ripple``, ``backlash``) are
  fitted on shaft windows — slow moves from rest, the break-aways, creep and stops — by bounded least
  squares of the angle error (Cauchy-transformed at ``SHAFT_SCALE_RAD``, weighted by the encoder's
  quantisation). Tubes, valves and supply do not enter, so a stall is predicted from the torque
  that was there, not from an approximate tube state. In a closed-loop campaign each trial meets the
  Prony brake at its own level: the levels are random effects of the shaft fit, estimation and
  validation trials alike (:mod:`.shaft_fit`, which holds the shaft half: windows, fits, brake levels).
* **Pneumatics** (multiple shooting through the whole simulator, :mod:`.bench`): the sonic
  conductances ``c_dir``, ``c_prop`` and the pneumatic effects (``valve_deadband``,
  ``transport_delay``, ``vane_leakage``, ``supply_droop``), with the mechanics held at the shaft fit.

One model, one parameter vector, one score (BIC over every validation output, :mod:`.rounds`). A
mechanical candidate is refitted on the shaft windows only and the shooting residuals of the
current model are carried over unchanged: the shooting windows cannot judge a mechanical effect —
whether a slow shaft stalls in a window hangs on its approximate initial state, and adding the
*true* torque ripple made their block speed worse (``docs/calibration.md``) — and each candidate's
improvement is measured on the outputs of its own subsystem (:meth:`FullBenchProblem.outputs_for`).
Once an effect is added, the next round (and the final result) evaluates the whole model again.

A record without rests (no shaft windows: a chirp that never stops) falls back to judging the
mechanical effects by the shooting windows, with a note.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from analysis.calibration import bench as _b
from analysis.calibration.bench import BENCH_EFFECTS, NOMINAL, BenchProblem, effect_report
from analysis.calibration.data import Q_ENCODER
from analysis.calibration.mechanics import on_bound
from analysis.calibration.rounds import window_verdict
from analysis.calibration.shaft import torque_resolution
from analysis.calibration.shaft_fit import MECH, SHAFT_MS, ShaftFit
from benchctl.sim.effects import EFFECTS as LIBRARY

#: the parameter that sizes each mechanical effect and its unit (compared with the data's resolution:
#: the torque of one sample of pressure noise, or one encoder count of play)
SIZE = {
    n: (c.size_param, "deg" if c.size_param.endswith("_deg") else "N m")
    for n, c in LIBRARY.items()
    if c.size_param and n in BENCH_EFFECTS
}
#: the value of each effect's fitted parameters at which it is absent (a Stribeck excess of 0 makes its
#: speed irrelevant, as a droop resistance of 0 its time constant; the ripple's sine and cosine parts)
NULL = {n: c.null for n, c in LIBRARY.items() if n in BENCH_EFFECTS}
SHAFT_SCORED = ("phi_shaft", "omega_shaft")
#: the shooting windows' outputs that judge a pneumatic candidate: block speed and pressures (their
#: rest angles and break-away times are reported; the mechanics are judged on the shaft windows)
SHOOT_SCORED = ("omega",) + _b.P_OUT


#: largest estimation cost ratio (candidate / compared model) of a candidate: it must fit the data it
#: was fitted to at least 5 % better, as it must lower the validation error by MIN_IMPROVEMENT_PCT = 5 %.
#: The effects in the scanned data had 0.009–0.62 (seed 3, each effect alone); on clean
#: data a valve dead band of 8.5 mV had 0.989 with a 6.0 % validation gain from 16 of 26 windows
#: (seed 3, explicit clearance leakage), chance candidates 0.59–1.39
MAX_ESTIMATION_COST_RATIO = 0.95

#: fewest validation windows a candidate must improve: a positioning campaign with the brake's
#: trial-to-trial friction scatter got a 0.27° backlash from one window better and none worse
#: (ΔBIC −14); the effects in the scanned data improved 4–27 windows (seeds 3–5)
MIN_WINDOWS_BETTER = 3


class FullBenchProblem(ShaftFit):
    """The round-loop problem for full-bench data (see the module docstring)."""

    kind = "bench"
    refit_base = True
    outputs = BenchProblem.outputs + ("phi_shaft", "omega_shaft")
    units = {
        **BenchProblem.units,
        "phi_shaft": "rad (angle error of the shaft driven by the measured port pressures, slow moves from rest)",
        "omega_shaft": "rad/s (mean speed error over 20 ms blocks of the shaft windows)",
    }

    def __init__(self, prep, est_fraction: float = 2 / 3, **kw):
        self.pneu = BenchProblem(prep, est_fraction=est_fraction, **kw)
        self.model = self.pneu.model
        bd = self.bd = self.pneu.bd
        e, v = self._init_shaft(bd, prep, est_fraction)
        self.torque_resolution_Nm = torque_resolution(bd.p, self.model.setup, self.model.params, self.G)
        self.notes = list(self.pneu.notes)
        if self.split:
            self.formulation = (
                f"split by subsystem. Mechanics: the shaft of eq. (3.15) driven by the torque of eq. (3.17) from the "
                f"measured port pressures (sealed chambers p V^n = const with the clearance leakage), {int(e.sum())} "
                f"estimation and {int(v.sum())} validation windows of up to {SHAFT_MS} ms from rest (slow motion, below "
                f"30 rad/s), angle error Cauchy-transformed at 1°; bounded least squares of f, c and the mechanical "
                f"effects. Pneumatics: " + self.pneu.formulation + ", with f, c and the mechanical effects held at "
                "the shaft fit; a mechanical candidate is judged on the shaft windows, a pneumatic one on the "
                "shooting windows"
            )
            if self.n_re:
                self.formulation += (
                    f"; each closed-loop trial's Prony brake level is a random effect of the shaft fit "
                    f"({self.n_slots['est']} estimation and {self.n_slots['val']} validation trials, prior "
                    f"N(1, {self.scatter:.0%}), centred on the set-up's level)"
                )
        else:
            self.formulation = self.pneu.formulation
            self.notes.append(
                f"only {int(e.sum())} + {int(v.sum())} slow moves from rest: the mechanics are fitted "
                "and judged by the shooting windows alone (weak for the mechanical effects)"
            )

    # ---------------------------------------------------------------- round-loop interface
    def candidates(self) -> list[str]:
        return self.pneu.candidates()

    def not_applicable(self) -> dict[str, str]:
        return self.pneu.not_applicable()

    @property
    def subsystems(self) -> dict[str, tuple[str, ...]]:
        """Outputs of each subsystem (the error drop of the final model is also reported per subsystem)."""
        return {"mechanics": SHAFT_SCORED, "pneumatics": SHOOT_SCORED} if self.split else {}

    @property
    def judged_outputs(self) -> tuple[str, ...]:
        """The validation outputs that judge candidates (the headline error drop is taken over these; the
        shooting windows' rest angles and break-away times are reported beside them, not judged)."""
        return SHOOT_SCORED + (SHAFT_SCORED if self.split else ())

    def outputs_for(self, effect: str) -> tuple[str, ...]:
        """The validation outputs that measure an effect's improvement: those of its own subsystem.

        Parameters
        ----------
        effect : str
            Candidate effect name.

        Returns
        -------
        tuple of str
            The shaft windows' outputs (:data:`SHAFT_SCORED`) for a mechanical effect, the shooting windows'
            (:data:`SHOOT_SCORED`) for a pneumatic one; :data:`SHOOT_SCORED` for every effect when the record
            has too few shaft windows (no split).
        """
        if not self.split:
            return SHOOT_SCORED
        return SHAFT_SCORED if effect in MECH else SHOOT_SCORED

    def baseline(self, effect: str, fr: dict, current: dict) -> dict:
        """What a candidate is compared with: for a mechanical one, its twin (the candidate's fit with the
        effect held at its null value, from the same starting points, or the candidate's own parameters
        with the effect removed, whichever fits better) when that fits the estimation shaft windows better
        than the current model does. The shaft cost is rough: a refit from more starting
        points finds another optimum of f and c, whose validation score differs by chance (on clean
        data by up to ΔBIC −27 at seed 5); the twin has the same luck, so the difference is the effect's.

        For a pneumatic candidate the twin (the candidate's parameters with the effect at its null value)
        is used when its estimation cost is below the current model's.

        Parameters
        ----------
        effect : str
            Candidate effect name.
        fr : dict
            The candidate's fit result (:meth:`fit`), with its ``twin`` where it has one.
        current : dict
            The current model's fit result.

        Returns
        -------
        dict
            The twin or ``current``: ``current`` when ``fr`` has no twin.
        """
        tw = fr.get("twin")
        if tw is None:
            return current
        if effect in MECH:
            return tw if tw["cost_shaft"] < current.get("cost_shaft", math.inf) else current
        return tw if tw["cost_est"] < current["cost_est"] else current

    def estimation_cost(self, fr: dict, effect: str) -> float:
        """The estimation cost that judges ``effect``: the shaft windows' for a mechanical one (its shooting
        part is the current model's), the whole model's for a pneumatic one.

        Parameters
        ----------
        fr : dict
            A fit result (:meth:`fit`).
        effect : str
            The effect being judged.

        Returns
        -------
        float
            ``fr['cost_shaft']`` for a mechanical effect when the record is split, else ``fr['cost_est']``
            (dimensionless sums of squared weighted residuals); NaN when the key is missing.
        """
        if effect in MECH and self.split:
            return float(fr.get("cost_shaft", math.nan))
        return float(fr.get("cost_est", math.nan))

    def window_costs(self, fr: dict, effect: str, scale: dict) -> np.ndarray:
        """Validation cost per window of the outputs that judge ``effect`` (each output normalised by
        ``scale``, the nominal model's RMS): shaft windows for a mechanical effect, shooting windows
        for a pneumatic one.

        Parameters
        ----------
        fr : dict
            A fit result (:meth:`fit`); its ``resid_score`` is used.
        effect : str
            The effect being judged.
        scale : dict of str to float
            Output name to the nominal model's RMS of its scored residual (:attr:`.rounds.Scorer.scale`).

        Returns
        -------
        numpy.ndarray
            One dimensionless cost per validation window: for a mechanical effect (split record) the mean
            squared scored ``phi_shaft`` error of each shaft window over ``scale['phi_shaft'] ** 2``; otherwise,
            per shooting window, the sum over :data:`SHOOT_SCORED` of the mean squared scored residual over
            its scale squared.
        """
        sc = fr["resid_score"]
        if effect in MECH and self.split:
            e, out, j = sc["phi_shaft"], [], 0
            for L in self.sh["val"][1]:
                out.append(np.mean(e[j : j + L] ** 2) / scale["phi_shaft"] ** 2)
                j += L
            return np.array(out)
        W = self.bd.val.n
        return sum(np.mean(sc[o].reshape(W, -1) ** 2, axis=1) / scale[o] ** 2 for o in SHOOT_SCORED)

    def consistent(self, fr: dict, current: dict, effect: str, scale: dict) -> dict:
        """Does the candidate improve most validation windows it changes? A missing effect shows in every
        window that exercises it; a lucky parameter that flips the break-away of one or two windows
        (stick–slip timing is that sensitive) lowers the total while most windows get worse. Test: the
        median over the changed windows (|ln ratio| > 0.01) of the log cost ratio is negative, and at
        least :data:`MIN_WINDOWS_BETTER` windows are better.

        And the candidate must fit the data it was fitted to better than what it is compared with
        (``fits_estimation``: estimation cost ratio below :data:`MAX_ESTIMATION_COST_RATIO`; the effect
        at its null value is the compared model, so a fit that ends worse found a worse optimum, and
        what it gains on the validation part is chance). An identification record with a valve dead
        band got a 0.66 ms transport delay in round 2 with an estimation cost ratio of 1.20 (ΔBIC −160 on
        the validation part); the effects that were in the data had 0.01–0.59 (scan at seeds 3–5).

        And, with a split record, a mechanical effect of :data:`SIZE` must be larger than the data resolve:
        its size parameter above the torque of the pressure noise (:func:`.shaft.torque_resolution`, in N m)
        or one encoder count (in deg, for the backlash).

        Parameters
        ----------
        fr : dict
            The candidate's fit result (:meth:`fit`).
        current : dict
            The fit result it is compared with (:meth:`baseline`).
        effect : str
            The candidate effect name.
        scale : dict of str to float
            Output name to the nominal model's RMS of its scored residual (see :meth:`window_costs`).

        Returns
        -------
        dict
            The counts of :func:`.rounds.window_verdict` (``windows_better``, ``windows_worse``, ``windows``)
            and ``consistent``, the verdict of all tests; with a finite positive compared estimation cost,
            ``fits_estimation``; for an effect of :data:`SIZE` on a split record, ``size``, ``resolution``
            and ``size_unit`` (N m or deg).
        """
        out = window_verdict(self.window_costs(fr, effect, scale), self.window_costs(current, effect, scale))
        out["consistent"] = out["consistent"] and out["windows_better"] >= MIN_WINDOWS_BETTER
        c_fr, c_base = self.estimation_cost(fr, effect), self.estimation_cost(current, effect)
        if c_base > 0 and math.isfinite(c_base):
            out["fits_estimation"] = bool(c_fr < MAX_ESTIMATION_COST_RATIO * c_base)
            out["consistent"] = out["consistent"] and out["fits_estimation"]
        if effect in SIZE and self.split:
            # an effect below what the sensors resolve is not one: stick–slip timing is so sensitive that a
            # 1 µN m offset can move a validation score by ΔBIC −14 (clean data, seed 4)
            key, unit = SIZE[effect]
            size = abs(float(fr["effect_params"][effect][key]["value"]))
            res = self.torque_resolution_Nm if unit == "N m" else math.degrees(Q_ENCODER)
            out.update({"size": size, "resolution": res, "size_unit": unit})
            out["consistent"] = out["consistent"] and size > res
        return out

    def error_summary(self, fr: dict) -> dict:
        """Validation RMS and fit % per output (:meth:`.bench.BenchProblem.error_summary`).

        Parameters
        ----------
        fr : dict
            A fit result (:meth:`fit`).

        Returns
        -------
        dict
            ``rms`` and ``fit_pct``: output name to its RMS validation error (in the output's unit, see
            :attr:`units`) and to its fit %, the shaft outputs included.
        """
        return self.pneu.error_summary(fr)

    def regressors(self, fitres) -> dict:
        """Signals at the shooting windows' validation samples for the residual diagnosis.

        Parameters
        ----------
        fitres : dict
            A fit result (:meth:`fit`).

        Returns
        -------
        dict
            As :meth:`.bench.BenchProblem.regressors`: ``mask``, ``omega`` [rad/s], ``phi`` [rad], ``dp`` [Pa],
            ``flow`` and ``input``.
        """
        return self.pneu.regressors(fitres)

    # ---------------------------------------------------------------- fits
    def fit(self, effects: tuple[str, ...], start=None) -> dict:
        """Fit the model with ``effects``: the mechanics on the shaft windows, the pneumatics by shooting.

        Without a split (too few shaft windows) the whole model is fitted by shooting
        (:meth:`.bench.BenchProblem.fit`). With a split: a candidate whose new effects are all mechanical
        is refitted on the shaft windows only and carries the shooting residuals of ``start``
        (``stale``); a pneumatic candidate has the mechanics held at ``start``'s values and the
        pneumatics fitted by shooting; both get a ``twin`` (see :meth:`baseline`). The nominal model, or a
        refit of the current one, fits the shaft first and then the pneumatics with the mechanics held.

        Parameters
        ----------
        effects : tuple of str
            Effect names (keys of :data:`.bench.BENCH_EFFECTS`) in the model.
        start : dict, optional
            The current model's fit result (its ``effects`` a prefix of ``effects``) the fit starts from;
            None fits the nominal model from the thesis values.

        Returns
        -------
        dict
            The fit result of :meth:`.bench.BenchProblem.fit`; with a split, also the shaft outputs
            (``phi_shaft``, ``omega_shaft``) in its residuals, ``cost_shaft`` (the shaft windows' estimation
            cost, included in ``cost_est``), ``on_bound``, ``brake_u``/``brake_v`` (the trials' brake
            levels, or None) and, with random effects, ``random_effects``; a candidate's result also has
            ``twin``.
        """
        effects = tuple(effects)
        if not self.split:
            return self.pneu.fit(effects, start)
        new = effects[len(start["effects"]) :] if start is not None else effects
        if start is not None and new and all(e in MECH for e in new):
            cands = self._shaft_cands(effects, start)
            u_start = start.get("brake_u")
            th, se, cost, u = self._shaft_fit(effects, cands, u0=u_start)
            fr = self._mech_candidate(effects, start, th, se, cost, u)
            # its twin: the same fit from the same starting points with the new effects held at their null
            # value: the current model as well optimised as the candidate (see baseline())
            j0 = len(start["theta"])
            null = {j0 + i: v for i, v in enumerate(v for e in new for v in NULL[e])}
            th0, se0, cost0, u0 = self._shaft_fit(effects, cands, fixed=null, u0=u_start)
            # ... or the candidate's own f, c with the effect removed (a candidate whose effect came out
            # at its null value is a refit of the current model, not an effect)
            th1 = th.copy()
            for i, v in null.items():
                th1[i] = v
            cost1 = float(
                np.sum(self._weighted(self.shaft_error(th1, effects, "est", self.brake_scale(u, "est"))) ** 2)
                + (np.sum(u**2) if u is not None else 0.0)
            )
            if cost1 < cost0:
                th0, cost0, u0 = th1, cost1, u
            fr["twin"] = self._mech_candidate(effects, start, th0, se0, cost0, u0)
            return fr
        if start is not None and new:
            # a pneumatic candidate: the mechanics as they are, the pneumatics fitted by shooting
            mi = self._mech_index(effects[: len(start["effects"])])
            fixed = {int(i): float(start["theta"][i]) for i in mi}
            pf = self.pneu.fit(effects, start, fixed=fixed)
            se_mech = np.full(len(pf["theta"]), np.nan)
            se_mech[mi] = self._se_of(start, len(pf["theta"]))[mi]
            fr = self._merge(
                pf, effects, se_mech, start.get("cost_shaft", 0.0), start.get("brake_u"), start.get("brake_v")
            )
            # its twin: the candidate's parameters with the new effect removed (see baseline())
            th1 = fr["theta"].copy()
            j0 = len(start["theta"])
            for i, v in enumerate(v for e in new for v in NULL[e]):
                th1[j0 + i] = v
            tw = self._merge(
                self.pneu._result(effects, th1, fr["se_theta"], len(th1)),
                effects,
                se_mech,
                start.get("cost_shaft", 0.0),
                start.get("brake_u"),
                start.get("brake_v"),
            )
            fr["twin"] = tw
            return fr
        # the nominal model, or a refit of the current one: shaft first, then the pneumatics around it
        th, se, cost, u = self._shaft_fit(
            effects, self._shaft_cands(effects, start), u0=None if start is None else start.get("brake_u")
        )
        mi = self._mech_index(effects)
        fixed = {int(i): float(th[i]) for i in mi}
        pf = self.pneu.fit(effects, start, fixed=fixed)
        return self._merge(pf, effects, se, cost, u, None if start is None else start.get("brake_v"))

    @staticmethod
    def _se_of(fr, p):
        se = np.full(p, np.nan)
        s = fr.get("se_theta")
        if s is not None:
            se[: len(s)] = s
        return se

    def _merge(self, pf: dict, effects, se_mech, cost_shaft, u=None, v0=None) -> dict:
        fr = pf
        th = fr["theta"]
        se = np.where(np.isnan(se_mech), fr["se_theta"], se_mech)
        fr["se_theta"] = se
        self._report_params(fr, effects, th, se)
        self._shaft_parts(fr, effects, th, u, v0)
        fr["cost_shaft"] = cost_shaft
        fr["cost_est"] = fr["cost_est"] + cost_shaft
        return fr

    def _report_params(self, fr, effects, th, se) -> None:
        fr["params"] = {
            q.name: {"value": float(v), "se": float(s), "unit": _b.UNITS[q.name]} for q, v, s in zip(NOMINAL, th, se)
        }
        specs = list(NOMINAL) + [q for e in effects for q in BENCH_EFFECTS[e]]
        fr["on_bound"] = on_bound(
            specs,
            np.asarray(th, float)[: len(specs)],
            [q.name for q in NOMINAL] + [f"{e}.{q.name}" for e in effects for q in BENCH_EFFECTS[e]],
        )
        j = len(NOMINAL)
        eff = {}
        for e in effects:
            k = len(BENCH_EFFECTS[e])
            if e in MECH or e not in fr["effect_params"]:
                eff[e] = effect_report(e, th[j : j + k], se[j : j + k])
            else:
                eff[e] = fr["effect_params"][e]
            j += k
        fr["effect_params"] = eff

    def _mech_candidate(self, effects, start, th, se, cost, u=None) -> dict:
        """A mechanical candidate: the shaft part refitted, the shooting residuals of ``start`` carried over."""
        fr = {k: (copy.copy(v) if isinstance(v, dict) else v) for k, v in start.items()}
        for key in ("resid_val", "resid_score", "y_val", "resid_val_full", "resid_est_full"):
            fr[key] = dict(start[key])
        fr["effects"] = effects
        fr["theta"] = th
        fr["n_params"] = len(th)
        se_full = self._se_of(start, len(th))
        mi = self._mech_index(effects)
        se_full[mi] = se[mi]
        fr["se_theta"] = se_full
        fr["effect_params"] = dict(start["effect_params"])
        self._report_params(fr, effects, th, se_full)
        self._shaft_parts(fr, effects, th, u, start.get("brake_v"))
        fr["cost_shaft"] = cost
        # the shooting part is the current model's: never preferred to a consistent refit of this model
        fr["cost_est"] = math.inf
        fr["stale"] = True
        return fr

    #: the outputs whose share explained (fit %) says whether the model fits the record at all: the block
    #: speed and the three port pressures of the shooting windows, the shaft driven by the measured pressures
    FIT_OUTPUTS = ("omega",) + _b.P_OUT + ("phi_shaft",)

    def misfit(self, fr: dict, min_fit_pct: float) -> list[str]:
        """The outputs ``fr`` explains less than ``min_fit_pct`` of (fit % on the validation part). On the
        simulator's records a fitting model explains 92–95 % of each; a set-up that is not the record's,
        or a bench far from the thesis scale, leaves one or more far below.

        Parameters
        ----------
        fr : dict
            A fit result (:meth:`fit`), normally the final model's.
        min_fit_pct : float
            Lowest fit %, in %, an output of :attr:`FIT_OUTPUTS` must reach.

        Returns
        -------
        list of str
            ``"<output> <fit> %"`` for each output of :attr:`FIT_OUTPUTS` with a finite fit % below
            ``min_fit_pct``; empty when all fit.
        """
        from analysis.calibration.rounds import error_summary

        fit = error_summary(fr)["fit_pct"]
        return [
            f"{o} {fit[o]:.0f} %"
            for o in self.FIT_OUTPUTS
            if o in fit and math.isfinite(fit[o]) and fit[o] < min_fit_pct
        ]

    def finalize(self, fr: dict) -> dict:
        """The whole model evaluated at ``fr``'s parameters (a mechanical candidate carries the shooting
        residuals of the model before it).

        Parameters
        ----------
        fr : dict
            A fit result (:meth:`fit`).

        Returns
        -------
        dict
            ``fr`` itself unless it is ``stale``; else a new fit result at ``fr``'s parameters: the shooting
            residuals evaluated again, the shaft outputs from its brake levels.
        """
        if not fr.get("stale"):
            return fr
        effects = tuple(fr["effects"])
        return self._merge(
            self.pneu._result(effects, fr["theta"], fr["se_theta"], len(fr["theta"])),
            effects,
            fr["se_theta"],
            fr["cost_shaft"],
            fr.get("brake_u"),
            fr.get("brake_v"),
        )
