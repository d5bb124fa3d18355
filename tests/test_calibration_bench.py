"""Full-bench calibration (valve commands in; angle and port pressures out) on open-loop sequences
from the simulator backend: clean data gets nothing added; pneumatic effects are named first and lower
the validation error of the shooting windows; mechanical effects are named first and lower the error of
the shaft driven by the measured pressures. The candidate sets are one subsystem's and one round only
(CPU); the full candidate set is run by ``benchmarks/calibration_detection.py``."""

from __future__ import annotations

import pytest

from analysis.calibration import CalibrationDataError, calibrate
from analysis.calibration.bench_synth import bench_run
from analysis.calibration.data import prepare

CANDS = ["valve_deadband", "transport_delay", "vane_leakage", "supply_droop"]
MECH = ["torque_offset", "coulomb_friction", "stribeck_friction", "torque_ripple", "backlash"]


#: The records the detection cases calibrate. Detection on full-bench records is a rate, not a property of
#: one record: whether a break-away or a stall lands in a window hangs on the record's stick–slip history.
#: Over these two seeds a supply droop (seed 3: 0.9 % better), a Stribeck size (seed 3: 2.3 mN m for 4)
#: and a 1° play (seed 3: 3 windows better, 7 worse) fail once each; the tests assert the floors of
#: those rates (the benchmark measures them over more seeds: docs/calibration.md).
SEEDS = (3, 4)


def _cal(effects, seed=SEEDS[1]):
    return calibrate(bench_run(effects, seed=seed, duration_s=20), CANDS, write=False, max_rounds=1)


def test_clean_bench_data_adds_nothing():
    r = _cal({})
    assert r["kind"] == "bench"
    assert r["added"] == [] and r["warnings"] == []
    assert set(r["nominal"]["params"]) == {"f", "c", "c_dir", "c_prop"}
    assert {"phi", "omega", "p_a", "p_b", "p_exhaust"} <= set(r["nominal"]["validation_error"]["rms"])
    assert "multiple shooting" in r["formulation"]


def test_pneumatic_effects_are_named_first_on_at_least_7_of_8_records():
    right = []
    for seed in SEEDS:
        for effect in ["valve_deadband", "transport_delay", "supply_droop", "vane_leakage"]:
            r = _cal({effect: {}}, seed)
            right.append(r["diagnosis"][0]["effect"] == effect and r["added"] == [effect] and r["improvement_pct"] > 5)
    assert sum(right) >= 7, right


@pytest.mark.parametrize("wrong", ["supply", "brake"])
def test_a_set_up_the_bench_record_was_not_made_on_gives_no_conclusion(wrong):
    """Declared 2.5 bar for a 4 bar record, or a Prony brake three times the record's: the pneumatics (or
    the shaft) cannot be fitted, and the verdict says so instead of naming an effect."""
    run = bench_run({}, seed=SEEDS[0], duration_s=20)
    bench = run.manifest["protocol"]["bench"]
    if wrong == "supply":
        bench["supply_bar"] = 2.5
    else:
        bench["prony_brake"] = {
            **bench["prony_brake"],
            "static_mNm": 3 * bench["prony_brake"]["static_mNm"],
            "kinetic_mNm": 3 * bench["prony_brake"]["kinetic_mNm"],
        }
    r = calibrate(run, CANDS[:1], write=False, max_rounds=1)
    assert r["verdict"].startswith("no conclusion"), r["verdict"]
    assert r["added"] == []
    assert any("does not fit the record" in w for w in r["warnings"])


def test_bench_data_without_pressures_is_refused():
    run = bench_run({}, seed=3, duration_s=5)
    run.samples = run.samples.drop(columns=["p_exhaust"])
    with pytest.raises(CalibrationDataError, match="p_exhaust"):
        calibrate(run, write=False)
    run = bench_run({}, seed=3, duration_s=5)
    run.samples["u_prop"] = 5.0
    with pytest.raises(CalibrationDataError, match="excitation"):
        prepare(run)


# mechanical effects on full-bench data: judged on the shaft driven by the measured port pressures
# (analysis.calibration.full_bench), where a stall is predicted from the torque that was there
def test_clean_bench_data_adds_no_mechanical_effect():
    r = calibrate(bench_run({}, seed=SEEDS[1], duration_s=20), MECH, write=False, max_rounds=1)
    assert r["added"] == []
    assert r["nominal"]["params"]["f"]["value"] == pytest.approx(1e-3, rel=0.1)  # the thesis' f is in the data


#: (effect, fitted parameter, true value, tolerance): the library's default sizes
TRUTH = [
    ("torque_offset", "torque_Nm", 2e-3, 0.3e-3),
    ("coulomb_friction", "static_Nm", 1e-3, 0.4e-3),
    ("stribeck_friction", "static_Nm", 4e-3, 1.5e-3),
    ("torque_ripple", "amplitude_Nm", 2e-3, 0.4e-3),
    ("backlash", "gap_deg", 1.0, 0.3),
]

#: Validation phi_shaft RMS after / before adding the effect must be below this. The ratio depends on the
#: record's stick-slip history, not only on the fit: over seeds 3-6 of this record, measured with the
#: kernel's clearance leakage implicit, it was torque_offset 0.02-0.14, stribeck 0.03-0.18, ripple 0.02-0.03,
#: backlash 0.06-0.85; coulomb_friction, the weakest (1 mN m on top of the motor's own 1 mN m), 0.09-0.72
#: while its fitted size was within 0.07 mN m every time (0.14-0.50 with a kernel that differs at
#: rounding level).
IMPROVEMENT = {"coulomb_friction": 0.8}


def test_mechanical_effects_are_named_first_with_their_size_on_at_least_8_of_10_records():
    right = []
    for seed in SEEDS:
        for effect, param, true, tol in TRUTH:
            r = calibrate(bench_run({effect: {}}, seed=seed, duration_s=20), MECH, write=False, max_rounds=1)
            before = r["nominal"]["validation_error"]["rms"]["phi_shaft"]
            after = r["final"]["validation_error"]["rms"]["phi_shaft"]
            right.append(
                r["diagnosis"][0]["effect"] == effect
                and r["added"] == [effect]
                and r["diagnosis"][0]["windows_better"] > r["diagnosis"][0]["windows_worse"]
                and abs(r["final"]["effects"][effect][param]["value"] - true) <= tol
                and after < IMPROVEMENT.get(effect, 0.5) * before
            )
    assert sum(right) >= 8, right


def test_record_without_slow_moves_falls_back_to_the_shooting_windows_and_says_so():
    """A record that never stops (a staircase of fast runs) has no shaft windows: the mechanics are fitted
    and judged by the shooting windows, and the result says so."""
    import numpy as np

    from analysis.calibration.full_bench import FullBenchProblem

    rng = np.random.default_rng(1)
    n = 8000
    u = np.repeat(rng.uniform(5.3, 5.8, n // 200), 200)
    run = bench_run({}, inputs={"dir": np.ones(n), "u_prop": u, "brake": np.zeros(n)})
    pb = FullBenchProblem(prepare(run))
    assert not pb.split
    assert any("slow moves from rest" in note for note in pb.notes)
    r = calibrate(run, ["valve_deadband"], write=False, max_rounds=1)
    assert "phi_shaft" not in r["nominal"]["validation_error"]["rms"]
    assert any("slow moves from rest" in note for note in r["notes"])
