"""Effect candidates, ranking by BIC on the validation part, and the round loop.

Score of a fitted model on the validation part (Schwarz's BIC with an effective
sample count): ``S = Σ_o N_eff,o ln(SSE_o / N_o) + k ln(N_eff)``, where
``N_eff,o`` is the validation sample count of output o divided by the nominal
residual's integrated correlation time (shooting residuals are strongly
correlated within a window; counting every millisecond as independent would
make any tiny improvement "significant") and k the number of fitted model
parameters. A candidate is **added** only if it lowers the score by more than
``DELTA_MIN`` (10: "very strong" on Kass & Raftery's scale) *and* lowers the
validation error by at least ``MIN_IMPROVEMENT_PCT`` (*and*, for a problem that
gives ``consistent``, improves most of the validation windows it changes). The
candidates are ranked significant ones first, each group by score; the first is
added if it is significant. Otherwise the model is
reported as adequate ("no significant deficiency").

A problem may give ``resid_score`` (robustly transformed validation residuals) besides ``resid_val``:
the score then uses those. A problem with ``refit_base`` has its current model refitted from its own
starting points before the nominal score and before every later round (kept only if the estimation
cost drops), so that candidates are compared with an equally well optimised base. A problem may give
``outputs_for(effect)``: a candidate's improvement is then measured on those outputs only (the outputs
of the subsystem the effect acts on, :mod:`.full_bench`); ``baseline(effect, fit, current)``: the
fit a candidate is compared with instead of the current model (the current model refitted from the
candidate's own starting points); and ``finalize(fit)``: applied to the final model (a candidate fit
may carry parts of the model before it).
"""

from __future__ import annotations

import math

import numpy as np

from analysis.calibration.residuals import correlation_time

DELTA_MIN = 10.0
MIN_IMPROVEMENT_PCT = 5.0
MAX_ROUNDS = 3


def error_summary(fr: dict) -> dict:
    """RMS validation error and fit % of each output of a fit result.

    Parameters
    ----------
    fr : dict
        A fit result with ``resid_val`` (output name to its validation residual array) and ``y_val`` (output
        name to the measured values the fit % is taken against).

    Returns
    -------
    dict
        ``rms``: output name to the RMS of its raw validation residual, in the output's unit; ``fit_pct``:
        output name to ``100 (1 - |e| / |y - mean(y)|)``, in %. NaN for an output without samples (and a
        fit % of NaN for a constant measured output).
    """
    rms, fit = {}, {}
    for o, e in fr["resid_val"].items():
        y = fr["y_val"][o]
        if not len(e):
            rms[o], fit[o] = float("nan"), float("nan")
            continue
        rms[o] = float(np.sqrt(np.mean(e**2)))
        d = np.linalg.norm(y - y.mean())
        fit[o] = float(100.0 * (1.0 - np.linalg.norm(e) / d)) if d > 0 else float("nan")
    return {"rms": rms, "fit_pct": fit}


class Scorer:
    def __init__(self, nominal: dict):
        # the correlation time of the residual itself (not its increments) is what makes samples dependent
        self.tau = {o: correlation_time(e) for o, e in _scored(nominal).items()}
        self.scale = {o: float(np.sqrt(np.mean(e**2))) or 1.0 for o, e in _scored(nominal).items()}

    def n_eff(self, o, n):
        """Effective sample count of output ``o``.

        Parameters
        ----------
        o : str
            Output name (scored by the nominal model).
        n : int
            Number of validation samples of the output.

        Returns
        -------
        float
            ``n`` divided by the nominal residual's integrated correlation time (in samples), at least 10.
        """
        return max(10.0, n / self.tau[o])

    def score(self, fr: dict) -> float:
        """BIC of a fit on the validation part (module docstring); lower is better.

        Parameters
        ----------
        fr : dict
            A fit result with ``resid_score`` or ``resid_val`` and ``n_params``.

        Returns
        -------
        float
            ``sum_o N_eff,o ln(SSE_o / N_o) + n_params ln(sum_o N_eff,o)`` over the scored outputs with samples.
        """
        s = 0.0
        ntot = 0.0
        for o, e in _scored(fr).items():
            n = len(e)
            ne = self.n_eff(o, n)
            s += ne * math.log(max(float(e @ e) / n, 1e-300))
            ntot += ne
        return s + fr["n_params"] * math.log(ntot)

    def combined_rms(self, fr: dict, outputs=None) -> float:
        """Validation error over all outputs (or ``outputs``), each normalised by the nominal model's RMS.

        Parameters
        ----------
        fr : dict
            A fit result with ``resid_score`` or ``resid_val``.
        outputs : collection of str, optional
            Outputs to include; None includes every scored output with samples.

        Returns
        -------
        float
            Dimensionless: the square root of the mean, over the outputs, of each output's mean squared
            scored residual over the nominal model's (1 for the nominal model itself).
        """
        return float(
            np.sqrt(
                np.mean(
                    [
                        np.mean(e**2) / self.scale[o] ** 2
                        for o, e in _scored(fr).items()
                        if outputs is None or o in outputs
                    ]
                )
            )
        )


def window_verdict(costs: np.ndarray, base_costs: np.ndarray) -> dict:
    """Does a candidate improve most of the validation windows it changes? ``costs``/``base_costs``: one
    cost per window for the candidate and for what it is compared with. Consistent when the median,
    over the windows whose cost changes (|ln ratio| > 0.01), of the log cost ratio is negative.

    Parameters
    ----------
    costs : numpy.ndarray
        Validation cost per window of the candidate (non-negative, dimensionless).
    base_costs : numpy.ndarray
        Validation cost per window of the fit it is compared with, same windows.

    Returns
    -------
    dict
        ``consistent`` (bool; False when no window changes), ``windows_better`` and ``windows_worse`` (the
        changed windows whose cost drops or rises) and ``windows`` (all windows).
    """
    r = np.log(np.maximum(costs, 1e-300) / np.maximum(base_costs, 1e-300))
    ch = r[np.abs(r) > 0.01]
    return {
        "consistent": bool(len(ch) and np.median(ch) < 0.0),
        "windows_better": int(np.sum(ch < 0)),
        "windows_worse": int(np.sum(ch > 0)),
        "windows": int(len(r)),
    }


def _scored(fr: dict) -> dict:
    """The validation residuals the score uses: ``resid_score`` where the problem gives one (a robust
    transform of heavy-tailed outputs), else the raw ``resid_val``; outputs without samples left out."""
    # an output with no validation samples (no rests in the record: no rest angles or break-aways) is not scored
    return {o: e for o, e in (fr.get("resid_score") or fr["resid_val"]).items() if len(e)}


def run_rounds(problem, allowed: list[str] | None = None, max_rounds: int = MAX_ROUNDS, log=None) -> dict:
    """Fit the nominal model, then add the most significant effect per round while one is significant.

    Parameters
    ----------
    problem : object
        The round-loop problem (:class:`.full_bench.FullBenchProblem`,
        :class:`.mechanics_problem.MechanicsProblem`): ``fit``, ``candidates``, ``not_applicable``, and the
        optional hooks the module docstring lists.
    allowed : list of str, optional
        Effects that may be tried; a name that is not a candidate of the problem is reported in
        ``skipped``. None tries every candidate.
    max_rounds : int, optional
        Largest number of forward rounds; default :data:`MAX_ROUNDS`.
    log : callable, optional
        Called with a progress message (str) before each fit; None logs nothing.

    Returns
    -------
    dict
        ``nominal`` and ``final`` (fit results), ``added`` (effect names in the final model, in the order
        added), ``rounds`` (per round: ``round``, ``base``, the ranked ``candidates`` rows, ``added``,
        ``excluded`` and a ``pair`` where one was added), ``scorer`` (the :class:`Scorer`), ``skipped``
        (effect to the reason it was not tried), ``nominal_score`` and ``eliminated`` (effects removed by
        the backward elimination, with their score change).
    """
    log = log or (lambda msg: None)
    log("fitting the nominal model")
    nominal = _refit(problem, (), problem.fit(()))
    sc = Scorer(nominal)
    cands = problem.candidates()
    skipped = dict(problem.not_applicable())
    if allowed is not None:
        for a in allowed:
            if a not in cands and a not in skipped:
                skipped[a] = "not a candidate on this kind of data"
        cands = [c for c in cands if c in allowed]
    current = nominal
    s_cur = sc.score(nominal)
    added: list[str] = []
    rounds = []
    for r in range(max_rounds):
        if r > 0:
            current = _refit(problem, tuple(added), current)
            s_cur = sc.score(current)
        rows = []
        excluded = {}
        for e in cands:
            if e in added:
                continue
            other = _alternative_in(e, added)
            if other:
                excluded[e] = f"an alternative shape of the same term as {other}, already in the model"
                continue
            log(f"round {r + 1}: candidate {e}")
            fr = problem.fit(tuple(added + [e]), start=current)
            outs = problem.outputs_for(e) if hasattr(problem, "outputs_for") else None
            base = problem.baseline(e, fr, current) if hasattr(problem, "baseline") else current
            s_base = s_cur if base is current else sc.score(base)
            rows.append({"effect": e, **_judge(problem, sc, fr, base, s_base, e, outs)})
        if not rows:
            break
        # the significant candidates first, each group by score: a candidate that fails a test (a tiny
        # score gain without an error drop, say) must not hide a significant one behind it
        rows.sort(key=lambda x: (not x["significant"], x["score"]))
        rows = _prefer_library(_prefer_nested(rows, sc, problem))
        best = rows[0]
        sig = best["significant"]
        pair = None
        if not sig and getattr(problem, "pair_search", False):
            pair = _best_pair(problem, rows, added, current, s_cur, sc, log)
        rounds.append(
            {
                "round": r + 1,
                "base": list(added),
                "candidates": rows,
                "added": best["effect"] if sig else (" + ".join(pair["effects"]) if pair else None),
                "excluded": excluded,
                **({"pair": pair} if pair else {}),
            }
        )
        if pair:
            added.extend(pair["effects"])
            current = pair["fit"]
            s_cur = pair["score"]
            continue
        if not sig:
            break
        added.append(best["effect"])
        current = best["fit"]
        s_cur = best["score"]
    eliminated: list[dict] = []
    if hasattr(problem, "fit_without"):
        current = _eliminate(problem, sc, added, current, s_cur, eliminated, log, nominal)
    if hasattr(problem, "finalize"):
        current = problem.finalize(current)
    return {
        "nominal": nominal,
        "final": current,
        "added": added,
        "rounds": rounds,
        "scorer": sc,
        "skipped": skipped,
        "nominal_score": sc.score(nominal),
        "eliminated": eliminated,
    }


DELTA_REMOVE = 6.0
"""An effect added in an earlier round stays in the final model only while removing it raises the score
by at least this much (ΔBIC 6: the lower edge of "strong" evidence on Kass & Raftery's scale, below the
``DELTA_MIN`` a candidate needs to enter, so that an effect is not added and removed by the same margin)."""


def _eliminate(
    problem, sc, added: list[str], current: dict, s_cur: float, eliminated: list[dict], log, nominal: dict
) -> dict:
    """Backward elimination after the forward rounds (Efroymson's stepwise regression, 1960): with two or
    more effects in the model, refit it without each one (:meth:`fit_without`, from the current fit's
    other parameters) and remove the one whose removal costs least if that is under ``DELTA_REMOVE``;
    repeat. A term added early can be made redundant by a later one that describes the data better
    (simulator record, offset + ripple at seed 5: a Coulomb excess added first, for the held torque the
    offset leaves at rest, shrank to 2 % of its size once the offset and the ripple were in).

    The last effect is checked against the nominal model itself (the model without it needs no refit):
    the refits of later rounds start the current model from its own and the data's starting points,
    and the one effect left can end where it no longer earns its place (independent record, a 0.5°
    play at 100× without the brake: the play entered at ΔBIC −10.8, a Stribeck friction after it was
    removed in this check, and the play left refitted to 1.4·10⁻⁴° with a validation error 0.6 % above
    the nominal model's). Returns the final fit; ``added`` and ``eliminated`` are updated in place."""
    while len(added) >= 2:
        trials = []
        for e in added:
            log(f"final check: without {e}")
            fr = problem.fit_without(current, e)
            trials.append((sc.score(fr) - s_cur, e, fr))
        d, e, fr = min(trials, key=lambda x: x[0])
        if d >= DELTA_REMOVE:
            break
        eliminated.append({"effect": e, "delta_score": float(d)})
        added.remove(e)
        current, s_cur = fr, s_cur + d
    if len(added) == 1:
        log(f"final check: without {added[0]}")
        d = sc.score(nominal) - s_cur
        if d < DELTA_REMOVE:
            eliminated.append({"effect": added.pop(), "delta_score": float(d), "against_nominal": True})
            current = nominal
    return current


PAIR_FROM = 3
"""A round without a significant single candidate tries the pairs of its ``PAIR_FROM`` best-scored ones."""


def _best_pair(problem, rows: list[dict], added: list[str], current: dict, s_cur: float, sc, log) -> dict | None:
    """Two effects that only together are significant (forward selection's blind spot: each alone leaves
    the other's error, which a fit of the current parameters partly absorbs, and neither passes).
    For a problem with ``pair_search``: the pairs of the ``PAIR_FROM`` best single candidates and the
    best one with each of the others, fitted together, held to the same tests as a single candidate
    (BIC with both effects' parameters, error drop, the problem's own tests); the best significant
    pair, better-scored single first, or None."""
    ranked = [x["effect"] for x in sorted(rows, key=lambda x: x["score"])]
    top = ranked[:PAIR_FROM]
    pairs = [(a, b) for i, a in enumerate(top) for b in top[i + 1 :]]
    # the best-scored single with every other one: a large effect the current model lacks can leave a
    # second one scoring badly alone (offset + ripple, seed 7: the ripple alone ranked fifth)
    pairs += [(ranked[0], b) for b in ranked[PAIR_FROM:]]
    best = None
    for a, b in pairs:
        if _alternative_in(b, [a]):
            continue
        log(f"pair {a} + {b}")
        fr = problem.fit(tuple(added + [a, b]), start=current)
        row = {"effects": [a, b], **_judge(problem, sc, fr, current, s_cur, a, also=(b,))}
        if row["significant"] and (best is None or row["score"] < best["score"]):
            best = row
    return best


def _judge(problem, sc, fr: dict, base: dict, s_base: float, effect: str, outputs=None, also: tuple = ()) -> dict:
    """A candidate fit against what it is compared with: score, ΔBIC, error drop (on ``outputs``, or all),
    the problem's per-window test, the support of the data's own signature for the effect (a problem with
    ``support(effect, base)``: the residual of ``base`` must show the structure the effect explains, see
    :mod:`.signatures`; every effect of a pair, ``also``), and whether all of them pass (``significant``)."""
    s = sc.score(fr)
    row = {
        "fit": fr,
        "score": s,
        "delta_score": s - s_base,
        "improvement_pct": 100.0 * (1.0 - sc.combined_rms(fr, outputs) / sc.combined_rms(base, outputs)),
    }
    cost = getattr(problem, "estimation_cost", None) or (lambda f, e: f.get("cost_est", math.nan))
    c_fr, c_base = cost(fr, effect), cost(base, effect)
    if c_base > 0 and math.isfinite(c_base):
        row["est_cost_ratio"] = float(c_fr / c_base)  # the fit of the data it was fitted to, candidate / base
    if hasattr(problem, "consistent"):
        row.update(problem.consistent(fr, base, effect, sc.scale))
    supported = True
    if hasattr(problem, "support"):
        sup = [problem.support(e, base) for e in (effect, *also)]
        row["support"] = "; ".join(x["evidence"] for x in sup)
        supported = all(x["supported"] for x in sup)
        row["supported"] = supported
    row["significant"] = bool(
        row["delta_score"] < -DELTA_MIN
        and row["improvement_pct"] >= MIN_IMPROVEMENT_PCT
        and row.get("consistent", True)
        and supported
    )
    return row


def _refit(problem, effects: tuple, fit: dict) -> dict:
    """For a problem with ``refit_base``: the fit of the same model restarted from ``fit`` and from the
    problem's other starting points, kept if its estimation cost is lower (never the validation part)."""
    if not getattr(problem, "refit_base", False):
        return fit
    alt = problem.fit(effects, start=fit)
    return alt if alt["cost_est"] < fit["cost_est"] else fit


#: Candidates that are alternative shapes of one physical term: once one of a group is in the model the
#: others are not tried on top of it. Coulomb and Stribeck friction both describe the break-away excess
#: of the motor's one dry-friction law (thesis §3.2.1: a static level above the sliding level; Stribeck
#: adds its decay with speed); stacking them fits a friction curve of two steps, which on
#: mechanics-only data happened in 3 of 32 scanned cases (seeds 3-6: the second shape added after
#: the first, an excess the data do not contain). Which shape fits better is decided within a round
#: (:data:`NESTED`). A torque offset and a dry friction stronger in one direction are the same term
#: while the shaft slides (:data:`EQUIVALENT`).
ALTERNATIVES = [("coulomb_friction", "stribeck_friction"), ("torque_offset", "asymmetric_friction")]


def _alternative_in(effect: str, added: list[str]) -> str | None:
    for group in ALTERNATIVES:
        if effect in group:
            for a in added:
                if a in group and a != effect:
                    return a
    return None


#: (general, special case, test on the general fit that says the data cannot tell them apart)
NESTED = [
    ("stribeck_friction", "coulomb_friction", lambda p: (p.get("stribeck_speed_rad_s") or {}).get("value", 1e9) < 1.0)
]


#: (library effect, generic effect that equals it on part of the data). A dry friction stronger towards
#: +φ is, while the shaft slides, a constant torque plus a symmetric friction; only break-away, where a
#: load's static level exceeds its sliding one, tells them apart (without such a load the mechanics
#: problem does not propose the asymmetry at all: the two are the same model there).
EQUIVALENT = [("torque_offset", "asymmetric_friction")]


def pooled_score(row: dict) -> float:
    """The evidence of a candidate row on all the data: its validation ΔBIC plus, where the problem gives
    one, its estimation ΔBIC (``delta_score_est``, :func:`.mechanics_problem.estimation_bic`).

    Parameters
    ----------
    row : dict
        A candidate row of :func:`run_rounds` (``delta_score``, optionally ``delta_score_est``).

    Returns
    -------
    float
        The sum of the two ΔBICs against the same base (dimensionless; lower is better).
    """
    return float(row["delta_score"] + row.get("delta_score_est", 0.0))


def _prefer_library(rows: list[dict]) -> list[dict]:
    """Choose between a library effect and a generic one that equals it while the shaft slides
    (:data:`EQUIVALENT`), when both are significant.

    The two have the same number of parameters, so the comparison between them needs no guard against
    the extra freedom of one: it is a likelihood ratio, and the more data it uses the better. The data
    that tell them apart are the break-aways, spread over the record, and the validation part holds a
    third of them: on 16 records of an asymmetric friction with the Prony brake (independent generator,
    seeds 0–7, sizes 0.5 and 1, scales 1, 100, 10⁴) the validation score alone named the offset on 7,
    while the validation and estimation ΔBICs together (:func:`pooled_score`) favour the asymmetry on
    all 16 by 75–657, and the offset on all 16 offset records of the same seeds and sizes by 108–991.
    So the one with the lower pooled score is ranked first, the library effect when they are within
    ``DELTA_MIN`` of each other."""
    for lib, gen in EQUIVALENT:
        names = [r["effect"] for r in rows]
        if lib not in names or gen not in names:
            continue
        b, g = rows[names.index(lib)], rows[names.index(gen)]
        # by identity: comparing rows by value would compare their fits
        if not (b["significant"] and g["significant"]) or (rows[0] is not b and rows[0] is not g):
            continue
        first = g if pooled_score(g) < pooled_score(b) - DELTA_MIN else b
        rows.remove(first)
        rows.insert(0, first)
    return rows


def _prefer_nested(rows: list[dict], sc, problem=None) -> list[dict]:
    """Choose between a general shape and its special case when the data may not tell them apart.

    * Coulomb friction is Stribeck friction with v_s → 0. When both are significant, Stribeck is ranked
      first only if it scores better than Coulomb by more than ``DELTA_MIN`` (the nested-model test: its
      extra parameter must earn more than a candidate's margin; docs/calibration.md says where, on the
      independent generator's records, a Coulomb excess still scores better as a Stribeck decay of
      2.9 rad/s, one encoder count per millisecond). When the best Stribeck fit has v_s below 1 rad/s (a
      jump, at the speed resolution of the encoder) the simpler Coulomb model is ranked first if it is
      significant too, or else if it scores within one parameter's penalty of it: a decay below 1 rad/s
      can smooth break-away against what is left of the load cell's noise and score lower than the
      Coulomb fit by more than the penalty (a synthetic Coulomb record, seed 3: v_s = 0.12 rad/s, 27
      lower).
    * The other way round: when the special case (Coulomb) is first and significant and the general one
      (Stribeck, v_s ≥ 1 rad/s) scores better but failed a test against the current model, the general
      one is judged against the special one's fit as its base, by every test of :func:`_judge` (a nested
      model test: the extra parameter must earn its penalty on the validation part and on the
      estimation part, and improve most windows); if it passes, it is added instead (``over`` in its
      row). The case it serves: a Stribeck fit that scores far better than the Coulomb fit (ΔBIC −199
      against −41) but improves only 9 of 18 validation windows over the nominal model, while against the
      Coulomb fit it improves 11 and scores ΔBIC −158.
    """
    names = [r["effect"] for r in rows]
    for big, small, same in NESTED:
        if names and names[0] == big and small in names:
            b = rows[0]
            s = rows[names.index(small)]
            pen = math.log(sum(sc.n_eff(o, len(e)) for o, e in _scored(b["fit"]).items()))
            # the nested test: the general shape must score better than its significant special case by
            # more than the margin a candidate needs against the current model
            nested_gain = s["significant"] and b["significant"] and s["score"] - b["score"] <= DELTA_MIN
            if nested_gain or (
                same(b["fit"]["effect_params"].get(big, {}))
                and s["significant"] == b["significant"]
                and (s["significant"] or s["score"] - b["score"] < 2 * pen)
            ):
                rows.remove(s)
                rows.insert(0, s)
        elif problem is not None and names and names[0] == small and big in names and rows[0]["significant"]:
            s = rows[0]
            b = rows[names.index(big)]
            if b["significant"] or b["score"] >= s["score"] or same(b["fit"]["effect_params"].get(big, {})):
                continue
            outs = problem.outputs_for(big) if hasattr(problem, "outputs_for") else None
            vs = _judge(problem, sc, b["fit"], s["fit"], s["score"], big, outs)
            b["over"] = {"effect": small, **{k: v for k, v in vs.items() if k not in ("fit", "score")}}
            if vs["significant"]:
                b["significant"] = True
                rows.remove(b)
                rows.insert(0, b)
        names = [r["effect"] for r in rows]
    return rows
