"""The round loop's selection rules, on a problem whose residuals are made to order: alternative
shapes of one friction term are not stacked, and two effects that only together explain the data
are found as a pair."""

from __future__ import annotations

import numpy as np

from analysis.calibration import rounds

RNG = np.random.default_rng(0)
NOISE = RNG.normal(0.0, 1.0, 2000)
"""Validation noise shared by every model (the part no effect explains)."""


class MadeToOrder:
    """``error(effects)`` sets the validation residual: the noise plus whatever structure the model's
    effects leave unexplained. Candidates: the four of ``candidates``."""

    kind = "test"
    outputs = ("phi",)

    def __init__(self, error, pair_search=False):
        self.error = error
        self.pair_search = pair_search
        self.fitted = []

    def candidates(self):
        return ["coulomb_friction", "stribeck_friction", "torque_offset", "torque_ripple"]

    def not_applicable(self):
        return {}

    def fit(self, effects, start=None):
        effects = tuple(effects)
        self.fitted.append(effects)
        e = NOISE + self.error(set(effects))
        k = 3 + 2 * len(effects)
        return {
            "effects": effects,
            "params": {},
            "effect_params": {x: {} for x in effects},
            "n_params": k,
            "cost_est": float(e @ e),
            "resid_val": {"phi": e},
            "y_val": {"phi": 10 * NOISE},
        }


STRUCTURE = 3.0 * np.sin(np.arange(2000) / 40.0)


def test_friction_shapes_are_alternatives_not_stacked():
    # Coulomb explains most of the excess, Stribeck on top would explain the rest: one friction law, one shape
    def error(eff):
        if "coulomb_friction" in eff and "stribeck_friction" in eff:
            return 0.0 * STRUCTURE
        if "coulomb_friction" in eff:
            return 0.5 * STRUCTURE
        if "stribeck_friction" in eff:
            return 0.6 * STRUCTURE
        return STRUCTURE

    p = MadeToOrder(error)
    res = rounds.run_rounds(p)
    assert res["added"] == ["coulomb_friction"]
    assert ("coulomb_friction", "stribeck_friction") not in p.fitted
    assert "stribeck_friction" in res["rounds"][1]["excluded"]


def test_two_effects_that_only_together_explain_the_data_are_added_as_a_pair():
    def error(eff):
        if {"torque_offset", "torque_ripple"} <= eff:
            return 0.0 * STRUCTURE
        return (0.9 if eff & {"torque_offset", "torque_ripple"} else 1.0) * STRUCTURE  # each alone: a little

    res = rounds.run_rounds(MadeToOrder(error, pair_search=True))
    assert not any(c["significant"] for c in res["rounds"][0]["candidates"])
    assert set(res["added"]) == {"torque_offset", "torque_ripple"}
    assert res["rounds"][0]["pair"]["delta_score"] < -rounds.DELTA_MIN


def test_without_pair_search_forward_selection_misses_such_a_pair():
    def error(eff):
        return 0.0 * STRUCTURE if {"torque_offset", "torque_ripple"} <= eff else STRUCTURE

    assert rounds.run_rounds(MadeToOrder(error))["added"] == []


def test_pair_search_adds_nothing_when_nothing_is_missing():
    res = rounds.run_rounds(MadeToOrder(lambda eff: 0.0 * STRUCTURE, pair_search=True))
    assert res["added"] == []


def test_a_pair_is_found_even_when_one_of_its_effects_alone_ranks_last():
    # a large offset left unexplained makes a ripple fit alone worse than nothing (seed 7, offset + ripple):
    # the best single candidate is paired with every other one, not only with the next best two
    def error(eff):
        if {"torque_offset", "torque_ripple"} <= eff:
            return 0.0 * STRUCTURE
        if "torque_offset" in eff:
            return 0.9 * STRUCTURE
        if "torque_ripple" in eff:
            return 1.05 * STRUCTURE
        return (0.95 if eff else 1.0) * STRUCTURE

    p = MadeToOrder(error, pair_search=True)
    res = rounds.run_rounds(p)
    ranked = [c["effect"] for c in sorted(res["rounds"][0]["candidates"], key=lambda c: c["score"])]
    assert ranked[-1] == "torque_ripple"
    assert set(res["added"]) == {"torque_offset", "torque_ripple"}


class FailsAgainstNominal(MadeToOrder):
    """A per-window test that the Stribeck fit fails against the nominal model and passes against any
    other base (the stick–slip luck of a few windows, seed 6)."""

    def consistent(self, fr, base, effect, scale):
        return {"consistent": not (effect == "stribeck_friction" and base["effects"] == ())}


def test_stribeck_is_added_instead_of_coulomb_when_it_is_significant_against_the_coulomb_fit():
    def error(eff):
        return {"stribeck_friction": 0.1, "coulomb_friction": 0.6}.get(next(iter(eff), ""), 1.0) * STRUCTURE

    res = rounds.run_rounds(FailsAgainstNominal(error))
    assert res["added"] == ["stribeck_friction"]
    row = res["rounds"][0]["candidates"][0]
    assert row["over"]["effect"] == "coulomb_friction" and row["over"]["significant"]


def test_coulomb_stays_when_stribeck_does_not_beat_it_by_the_tests():
    # Stribeck a little better than Coulomb (less than its extra parameter's worth): Coulomb is kept
    def error(eff):
        return {"stribeck_friction": 0.499, "coulomb_friction": 0.5}.get(next(iter(eff), ""), 1.0) * STRUCTURE

    res = rounds.run_rounds(FailsAgainstNominal(error))
    assert res["added"] == ["coulomb_friction"]
    assert not res["rounds"][0]["candidates"][1]["significant"]


class WithBackwardStep(MadeToOrder):
    """The same, with the refit of the current model without one of its effects."""

    def fit_without(self, fit, effect):
        return self.fit(tuple(e for e in fit["effects"] if e != effect))


S2 = 3.0 * np.cos(np.arange(2000) / 13.0)
"""A second structure, independent of the first."""


def _offset_explains_what_coulomb_stood_in_for(eff):
    # the data hold an offset (STRUCTURE) and a ripple (S2); a Coulomb term explains half of each, more
    # than either alone, and is added first; once the offset and the ripple are in it explains nothing more
    c = 0.5 if "coulomb_friction" in eff else 1.0
    return (0.0 if "torque_offset" in eff else c) * STRUCTURE + (0.0 if "torque_ripple" in eff else c) * S2


def test_an_effect_made_redundant_by_later_ones_is_removed_in_the_final_check():
    first = rounds.run_rounds(MadeToOrder(_offset_explains_what_coulomb_stood_in_for))
    assert first["added"][0] == "coulomb_friction" and "torque_offset" in first["added"]
    res = rounds.run_rounds(WithBackwardStep(_offset_explains_what_coulomb_stood_in_for))
    assert set(res["added"]) == {"torque_offset", "torque_ripple"}
    assert [e["effect"] for e in res["eliminated"]] == ["coulomb_friction"]
    assert res["eliminated"][0]["delta_score"] < rounds.DELTA_REMOVE
    assert res["final"]["effects"] == tuple(x for x in first["added"] if x != "coulomb_friction")


def test_the_final_check_keeps_every_effect_the_data_need():
    def error(eff):
        return (0.0 if "torque_offset" in eff else 1.0) * STRUCTURE + (0.0 if "torque_ripple" in eff else 0.7) * S2

    res = rounds.run_rounds(WithBackwardStep(error))
    assert set(res["added"]) == {"torque_offset", "torque_ripple"} and res["eliminated"] == []


class RefitLosesIt(WithBackwardStep):
    """A torque offset that fits well from the nominal model's start and, restarted from its own fit in
    the next round (``refit_base``), ends in a basin that fits the estimation part better and the
    validation part no better than the nominal model (a stick–slip cost's other basin)."""

    refit_base = True

    def __init__(self):
        super().__init__(self._error)
        self._refit = False

    def _error(self, eff):
        return (1.0 if (self._refit or "torque_offset" not in eff) else 0.5) * STRUCTURE

    def fit(self, effects, start=None):
        # a restart of the same model lands in the other basin, and fits started there stay in it
        restart = bool(effects) and start is not None and tuple(start["effects"]) == tuple(effects)
        self._refit = restart or bool(start and start.get("other_basin") and "torque_offset" in effects)
        out = super().fit(effects, start)
        if self._refit:
            out["cost_est"] *= 0.1
            out["other_basin"] = True
        return out


def test_a_lone_effect_that_its_refit_made_no_better_than_the_nominal_model_is_removed():
    res = rounds.run_rounds(RefitLosesIt())
    assert res["rounds"][0]["added"] == "torque_offset"  # it entered on its first fit
    assert res["added"] == [] and res["final"]["effects"] == ()
    (gone,) = res["eliminated"]
    assert gone["effect"] == "torque_offset" and gone["against_nominal"]
    assert gone["delta_score"] < 0  # the nominal model scores better: the same error, fewer parameters


def test_a_lone_effect_the_data_need_survives_the_check_against_the_nominal_model():
    def error(eff):
        return (0.5 if "torque_offset" in eff else 1.0) * STRUCTURE

    res = rounds.run_rounds(WithBackwardStep(error))
    assert res["added"] == ["torque_offset"] and res["eliminated"] == []


def _equivalent_rows(offset_val, offset_est, asym_val, asym_est):
    """Candidate rows of a torque offset and an asymmetric friction, both significant, sorted as the round
    loop sorts them (by validation score)."""
    rows = [
        {
            "effect": "torque_offset",
            "significant": True,
            "score": offset_val,
            "delta_score": offset_val,
            "delta_score_est": offset_est,
        },
        {
            "effect": "asymmetric_friction",
            "significant": True,
            "score": asym_val,
            "delta_score": asym_val,
            "delta_score_est": asym_est,
        },
    ]
    return sorted(rows, key=lambda r: r["score"])


def test_an_asymmetry_that_fits_the_break_aways_far_better_wins_over_an_offset_the_validation_prefers():
    # the two are one model while sliding; only break-aways tell them apart and most lie in the
    # estimation part: validation favours the offset by 43, the whole record the asymmetry by 295
    rows = rounds._prefer_library(_equivalent_rows(-350.7, -715.8, -308.0, -1054.1))
    assert rows[0]["effect"] == "asymmetric_friction"


def test_an_offset_stays_first_when_the_whole_record_favours_it():
    rows = rounds._prefer_library(_equivalent_rows(-469.3, -997.6, -81.8, -394.2))
    assert rows[0]["effect"] == "torque_offset"


def test_the_library_offset_is_named_when_the_pooled_evidence_is_within_the_margin():
    # the asymmetry ahead on validation and by 5 on the whole record: not enough to prefer it
    rows = rounds._prefer_library(_equivalent_rows(-300.0, -600.0, -303.0, -602.0))
    assert rows[0]["effect"] == "torque_offset"


def test_without_estimation_evidence_the_validation_score_alone_decides():
    rows = [
        {"effect": "asymmetric_friction", "significant": True, "score": -320.0, "delta_score": -320.0},
        {"effect": "torque_offset", "significant": True, "score": -300.0, "delta_score": -300.0},
    ]
    assert rounds._prefer_library(rows)[0]["effect"] == "asymmetric_friction"
    rows[0]["score"] = rows[0]["delta_score"] = -305.0
    assert rounds._prefer_library(rows)[0]["effect"] == "torque_offset"


def test_a_third_effect_ranked_first_is_not_displaced_by_the_equivalent_pair():
    rows = [{"effect": "torque_ripple", "significant": True, "score": -900.0, "delta_score": -900.0}]
    rows += _equivalent_rows(-350.7, -715.8, -308.0, -1054.1)
    assert rounds._prefer_library(rows)[0]["effect"] == "torque_ripple"
