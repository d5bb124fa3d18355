"""Calibration on mechanics-only data (drive torque in, angle out): every mechanical effect of the
library is found first and lowers the validation error; clean data gets nothing added."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis.calibration import calibrate, rounds, synth

MECH = ["torque_offset", "coulomb_friction", "stribeck_friction", "torque_ripple", "backlash"]


def _cal(effects, seed=3, **kw):
    return calibrate(synth.mechanics_run(effects, seed=seed, **kw), write=False)


def _rms(r, part):
    return r[part]["validation_error"]["rms"]["phi"]


#: the records the detection cases calibrate: detection is a rate over records (the benchmark measures it
#: over more seeds); on these two, every effect was named first and alone (10 of 10)
SEEDS = (3, 4)


def test_each_mechanical_effect_is_named_first_and_alone_on_at_least_9_of_10_records():
    right = []
    for seed in SEEDS:
        for effect in MECH:
            r = _cal({effect: {}}, seed=seed)
            right.append(
                r["diagnosis"][0]["effect"] == effect
                and r["added"] == [effect]
                and _rms(r, "final") < 0.7 * _rms(r, "nominal")
                and r["improvement_pct"] > 30
            )
    assert sum(right) >= 9, list(zip([(s, e) for s in SEEDS for e in MECH], right))


def test_clean_data_adds_nothing():
    for seed in SEEDS:
        r = _cal({}, seed=seed)
        assert r["added"] == [] and r["warnings"] == []
        assert r["verdict"] == "no significant deficiency"
        p = r["final"]["params"]
        assert p["J"]["value"] == pytest.approx(9.6e-6, rel=0.05)
        assert p["f"]["value"] == pytest.approx(1e-3, abs=3e-4)
        assert set(p) == {"J", "c", "f"}


def test_two_effects_at_once():
    r = _cal({"torque_offset": {}, "torque_ripple": {}})
    assert set(r["added"]) == {"torque_offset", "torque_ripple"}
    off = r["final"]["effects"]["torque_offset"]["torque_Nm"]["value"]
    assert off == pytest.approx(2e-3, rel=0.15)


# The near-noise-floor cases (torque offsets of 0.05, 0.025 and 0.01 mN m) run in
# benchmarks/calibration_detection.py (CPU); their outcome is the detection table of docs/calibration.md.


def test_running_median_keeps_drive_steps_and_cuts_load_cell_noise():
    from analysis.calibration.mechanics_problem import denoise_torque

    rng = np.random.default_rng(1)
    clean = np.r_[
        np.zeros(100), np.linspace(0, 0.02, 300), np.full(50, 0.02), np.zeros(100), np.full(20, -0.015), np.zeros(100)
    ]
    noisy = clean + rng.normal(0, 1e-4, len(clean))
    out = denoise_torque(noisy)
    assert np.std(out - clean) < 0.5 * np.std(noisy - clean)
    # the 20 ms pulse keeps its level and its edges (to a sample)
    assert np.abs(out[560:570] + 0.015).max() < 3e-4
    assert np.abs(denoise_torque(clean) - clean).max() < 1e-12


def test_offset_and_ripple_together_at_another_seed_leave_nothing_spurious_in_the_final_model():
    # seed 5: each effect alone leaves the other's error, which J and f absorb, and a Coulomb excess
    # stands in for the held torque the offset leaves at rest; once both are in, the final check
    # removes whatever they made redundant
    r = _cal({"torque_offset": {}, "torque_ripple": {}}, seed=5)
    assert set(r["added"]) == {"torque_offset", "torque_ripple"}
    assert set(r["final"]["effects"]) == {"torque_offset", "torque_ripple"}
    for e in r.get("eliminated", []):
        assert e["delta_score"] < rounds.DELTA_REMOVE and e["effect"] not in r["added"]
    from analysis.stats import json_safe

    json.dumps(json_safe(r), allow_nan=False)  # as `benchctl calibrate --format json` writes it
    assert r["final"]["effects"]["torque_offset"]["torque_Nm"]["value"] == pytest.approx(2e-3, rel=0.2)


def test_a_one_degree_play_is_found_where_a_rest_window_used_to_start_inside_the_gap():
    # seed 4: with windows cut 2 ms before the wheel moved the play was fitted at 0.48° and not added
    r = _cal({"backlash": {}}, seed=4)
    assert r["added"] == ["backlash"]
    assert r["final"]["effects"]["backlash"]["gap_deg"]["value"] == pytest.approx(1.0, abs=0.35)


def test_initial_speed_fit_on_one_free_window_does_not_hit_the_lsmr_subspace():
    # a validation part with a single window that starts in motion has one free variable; scipy's trf
    # with lsmr fails on it from this start (IndexError, seed 6), the exact solver does not
    from scipy import sparse

    from analysis.calibration.mechanics import sparse_least_squares

    res = sparse_least_squares(
        lambda x: np.array([x[0] - 3.0, 0.5 * (x[0] - 3.0)]),
        np.array([0.0]),
        lambda x: sparse.csr_matrix([[1.0], [0.5]]),
        max_nfev=20,
    )
    assert res.x[0] == pytest.approx(3.0)


def test_the_true_play_fits_better_than_none_because_rest_windows_start_before_the_gap_is_crossed():
    # seed 4, a 1° play: a window cut 2 ms before the encoder wheel moved started a shaft that was
    # already turning through the gap as stuck; at the true parameters it carried 12.8 of the estimation
    # cost of 12.9, and no play fitted better than the true one
    from analysis.calibration.data import prepare
    from analysis.calibration.mechanics import _mask, _predict, kernel_rows, nominal_values
    from analysis.calibration.mechanics_problem import MechanicsProblem

    md = MechanicsProblem(prepare(synth.mechanics_run({"backlash": {}}, seed=4))).md
    m = _mask(md, md.est)

    def cost(gap_deg):
        P = kernel_rows(np.r_[nominal_values(), gap_deg], ("backlash",), md.setup_friction)
        e = _predict(md, P, md.est, np.zeros((1, md.est.n)))[0, m] - (md.phi[m] + 0.5 * md.q)
        return float(e @ e)

    assert cost(1.0) < cost(0.0)
    assert cost(1.0) < 0.5  # noise and quantisation only (0.07)


def test_standard_error_of_a_term_carried_by_three_windows_matches_its_spread():
    """The viscous term is carried by the few fast windows; a window that carries a parameter also fits
    its own residual, which the plain cluster sandwich then reads as small (it gives about 0.6 of the
    spread here). The jackknife over windows must give the spread within 20 %."""
    from analysis.calibration.mechanics import window_robust_se

    rng = np.random.default_rng(1)
    G, n = 40, 50
    g = np.repeat(np.arange(G), n)
    x2 = np.zeros(G * n)
    x2[g < 3] = 5.0 * rng.normal(size=3 * n)
    X = np.column_stack([rng.normal(size=G * n), x2])
    est, se = [], []
    for _ in range(300):
        y = X @ [1.0, 1.0] + np.repeat(rng.normal(size=G), n) + 0.5 * rng.normal(size=G * n)
        b = np.linalg.lstsq(X, y, rcond=None)[0]
        est.append(b)
        se.append(window_robust_se(X, y - X @ b, g))
    ratio = np.median(se, axis=0) / np.std(est, axis=0)
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio
