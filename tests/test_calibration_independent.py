"""Calibration judged on records that benchctl's equations did not make.

The records come from :mod:`independent.mechanics` (its own event-driven integrator, friction code,
drive design, noise and quantiser; no code shared with ``benchctl.sim`` or the calibration's shaft
model) and enter as a user's would: a CSV and a set-up YAML through ``benchctl import --setup``. Each
property is asserted over several seeds as a floor; the rates over many seeds, scales, rates and effect
sizes are measured by ``python benchmarks/calibration_detection.py --independent`` (docs/calibration.md).
"""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from analysis.calibration import calibrate
from benchctl.cli import app
from independent.mechanics import make_record, write_record

runner = CliRunner()


def _imported(tmp_path, name, **kw):
    """An independent record imported as a user would: its run folder and the generator's truth."""
    cols, setup, truth = make_record(**kw)
    paths = write_record(tmp_path, name, cols, setup, truth)
    res = runner.invoke(
        app,
        ["import", str(paths["csv"]), "--setup", str(paths["setup"]), "--out", str(tmp_path / "runs"), "--name", name],
    )
    assert res.exit_code == 0, res.output
    (run,) = [p for p in (tmp_path / "runs").iterdir() if p.is_dir() and name in p.name]
    return run, truth


def _calibrate(tmp_path, name, effects=None, max_rounds=None, **kw):
    run, truth = _imported(tmp_path, name, **kw)
    return calibrate(run, effects, write=False, max_rounds=max_rounds), truth


def _rel(r, truth, k):
    return r["final"]["params"][k]["value"] / truth["shaft"][k] - 1.0


@pytest.mark.parametrize("scale,prony", [(1e4, True), (100.0, False)])
def test_a_clean_shaft_gets_nothing_added_and_its_own_J_and_f_at_any_scale(tmp_path, scale, prony):
    # start values and bounds come from the data (IDIM-LS), so a shaft 10^4 times the thesis' is read as
    # the thesis shaft is: no parameter on a bound, nothing added, J and f within 5 / 10 %
    r, truth = _calibrate(tmp_path, "clean", scale=scale, seed=11, prony=prony, max_rounds=1)
    assert r["added"] == [] and r["warnings"] == []
    assert abs(_rel(r, truth, "J")) < 0.05
    assert abs(_rel(r, truth, "f")) < 0.10


def test_a_torque_periodic_at_3_per_rev_is_found_from_the_spectrum_over_angle(tmp_path):
    # not a library effect: the signature analysis finds the harmonic, proposes periodic_torque there and
    # the shooting fit sizes it; two seeds, both must hold
    for seed in (12, 13):
        r, truth = _calibrate(
            tmp_path / str(seed),
            "p3",
            effect="periodic_torque",
            harmonic=3,
            seed=seed,
            effects=["periodic_torque", "torque_ripple", "torque_offset"],
            max_rounds=1,
        )
        assert r["added"] == ["periodic_torque"], r["verdict"]
        fit = r["final"]["effects"]["periodic_torque"]
        assert fit["harmonic_per_rev"]["value"] == 3
        assert fit["amplitude_Nm"]["value"] == pytest.approx(truth["effect_params"]["amplitude_Nm"], rel=0.15)


def test_a_torque_offset_is_named_from_the_constant_signature_and_sized(tmp_path):
    for seed in (14, 15):
        r, truth = _calibrate(
            tmp_path / str(seed),
            "off",
            effect="torque_offset",
            seed=seed,
            effects=["torque_offset", "torque_ripple", "coulomb_friction"],
            max_rounds=2,
        )
        assert r["added"] == ["torque_offset"], r["verdict"]
        assert r["signatures"]["nominal"]["significant"][0] == "constant"
        got = r["final"]["effects"]["torque_offset"]["torque_Nm"]["value"]
        assert got == pytest.approx(truth["effect_params"]["torque_Nm"], rel=0.15)


def test_structure_no_candidate_models_is_reported_as_unexplained(tmp_path):
    # a friction growing with the square root of the speed: no candidate has that shape
    r, _ = _calibrate(
        tmp_path,
        "sq",
        effect="sqrt_friction",
        size=2.0,
        seed=16,
        effects=["torque_offset", "torque_ripple"],
        max_rounds=1,
    )
    assert r["added"] == []
    assert any("speed" in u["signature"] for u in r["unexplained"]), r["unexplained"]
    json.dumps(r["unexplained"])


@pytest.mark.parametrize("rate_hz", [200.0, 10_000.0])
def test_any_uniform_rate_from_200_hz_to_10_khz(tmp_path, rate_hz):
    r, truth = _calibrate(
        tmp_path, "rate", seed=17, rate_hz=rate_hz, duration_s=20.0, effects=["torque_offset"], max_rounds=1
    )
    assert r["setup"]["sample_rate_hz"] == pytest.approx(rate_hz)
    assert r["added"] == [] and r["warnings"] == []
    assert abs(_rel(r, truth, "J")) < 0.05 and abs(_rel(r, truth, "f")) < 0.10


def test_the_wrong_set_up_gives_no_conclusion_instead_of_an_effect(tmp_path):
    # the record's shaft had no brake, the declared set-up says it had one: the model cannot fit (its
    # friction is 7 mN m too high at rest and in every slide), and calibration says so instead of adding
    # whatever candidate bends the misfit most
    cols, setup, truth = make_record(seed=18, prony=False)
    setup["bench"]["prony_brake"] = {"static_mNm": 7.32, "kinetic_mNm": 5.37}
    paths = write_record(tmp_path, "wrong", cols, setup, truth)
    res = runner.invoke(
        app,
        [
            "import",
            str(paths["csv"]),
            "--setup",
            str(paths["setup"]),
            "--out",
            str(tmp_path / "runs"),
            "--name",
            "wrong",
        ],
    )
    assert res.exit_code == 0
    (run,) = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
    r = calibrate(run, ["torque_ripple", "torque_offset"], write=False, max_rounds=1)
    assert r["warnings"], r["verdict"]
    assert r["verdict"].startswith("no conclusion") and r["added"] == []


def _problem_and_truth(tmp_path, name, **kw):
    """An independent record imported as a user would, as the mechanics calibration's problem, and its truth."""
    from analysis.calibration.data import prepare
    from analysis.calibration.mechanics_problem import MechanicsProblem
    from analysis.runs import load_run

    run, truth = _imported(tmp_path, name, **kw)
    return MechanicsProblem(prepare(load_run(run))), truth


def _problem(tmp_path, name, **kw):
    return _problem_and_truth(tmp_path, name, **kw)[0]


def test_a_friction_stronger_one_way_is_a_candidate_only_where_break_away_tells_it_from_an_offset(tmp_path):
    # with the Prony brake (static above kinetic) the constant torque of the slides proposes the asymmetry;
    # without a load of its own the shaft's asymmetry is exactly an offset and is not proposed
    braked = _problem(tmp_path / "b", "asym_b", effect="asymmetric_friction", seed=21, prony=True, duration_s=20.0)
    assert "asymmetric_friction" in braked.candidates()
    free = _problem(tmp_path / "f", "asym_f", effect="asymmetric_friction", seed=22, prony=False, duration_s=20.0)
    assert "asymmetric_friction" not in free.candidates()
    assert "same model as torque_offset" in free.not_applicable()["asymmetric_friction"]


def test_an_asymmetric_friction_breaks_away_later_towards_plus_phi_by_its_factor():
    """The shaft model's asymmetry scales every dry level towards +φ, static ones and the brake's included:
    a slow ramp breaks the shaft away at (f + brake)(1 + excess/kinetic) one way and at f + brake the other."""
    import numpy as np

    from analysis.calibration.mechanics import MechData, Windows, _predict, kernel_rows

    n, dt = 2001, 1e-3
    ramp = np.linspace(0.0, 0.02, n)
    fr = {"prony_s": 7e-3, "prony_k": 5e-3}
    win = Windows(np.array([0]), np.array([n - 1]), np.array([0.0]), np.array([0.0]), np.array([True]), np.array([0.0]))
    f, excess = 1e-3, 1.8e-3
    theta = np.array([1e-5, 1e-5, f, excess])
    levels = {}
    for sign in (1.0, -1.0):
        md = MechData(np.arange(n) * dt, sign * ramp, np.zeros(n), 1e-4, fr, win, win, nsub=10, dt=dt)
        phi = _predict(md, kernel_rows(theta, ("asymmetric_friction",), fr), win, np.zeros((1, 1)))[0]
        k = int(np.argmax(np.abs(np.nan_to_num(phi)) > 0))
        levels[sign] = ramp[k]
    rel = excess / (f + fr["prony_k"])
    assert levels[1.0] == pytest.approx((f + fr["prony_s"]) * (1 + rel), abs=2e-5)
    assert levels[-1.0] == pytest.approx(f + fr["prony_s"], abs=2e-5)


@pytest.mark.parametrize("seed", [11, 23])
def test_a_declared_spring_preload_leaves_no_constant_torque_in_the_equation_error(tmp_path, seed):
    # the NPS load's spring acts as a constant torque −preload on the shaft; declared with the record, the
    # IDIM-LS and the signature analysis take it off the drive, so nothing constant is left to report
    from analysis.calibration.data import prepare
    from analysis.calibration.mechanics_problem import MechanicsProblem
    from analysis.runs import load_run

    run, truth = _imported(tmp_path, "nps", effect="clean", size=0.0, seed=seed, prony=False, nps=True, duration_s=20.0)
    problem = MechanicsProblem(prepare(load_run(run), None))
    sig = problem.signatures_nominal
    assert "constant" not in sig["significant"], sig["families"]["constant"]
    assert abs(problem.idim.offset) < 0.2 * truth["shaft"]["nps_preload_Nm"]


def test_a_shooting_inertia_far_from_the_equation_error_inertia_is_noted(tmp_path):
    # the two estimates read the record differently (the torque's course between samples, or only its
    # integral over each slide); beyond 5 % and twice the fit's σ apart, the user is told
    from analysis.calibration.data import prepare
    from analysis.calibration.mechanics_problem import J_AGREEMENT, MechanicsProblem
    from analysis.runs import load_run

    run, _ = _imported(tmp_path, "j", effect="clean", size=0.0, seed=11, duration_s=20.0)
    problem = MechanicsProblem(prepare(load_run(run), None))
    Ji = problem.idim.J

    def note(rel, se_rel):
        return problem.inertia_note({"params": {"J": {"value": Ji * (1 + rel), "se": Ji * se_rel}}})

    off = 2 * J_AGREEMENT
    assert note(-off, 0.01) and "below" in note(-off, 0.01)[0]
    assert note(off, 0.01) and "above" in note(off, 0.01)[0]
    assert note(0.5 * J_AGREEMENT, 0.001) == []  # within the agreement
    assert note(-off, off) == []  # within twice the fit's own σ


def test_a_record_logged_in_degrees_and_millinewton_metres_reads_as_its_si_twin(tmp_path):
    # units at the edge: phi_deg and torque_drive_mNm are converted at import, the manifest says how,
    # and the calibration sees the same record as the one logged in rad and N m
    import math

    import numpy as np

    from analysis.calibration.data import prepare
    from analysis.calibration.mechanics_problem import MechanicsProblem
    from analysis.runs import load_run

    cols, setup, truth = make_record(effect="clean", size=0.0, seed=11, duration_s=20.0)
    si = write_record(tmp_path / "si", "si", cols, setup, truth)
    other = {"t": cols["t"], "phi_deg": np.degrees(cols["phi"]), "torque_drive_mNm": 1e3 * cols["torque_drive"]}
    od = write_record(tmp_path / "od", "od", other, setup, truth)
    runs = []
    for p, name in ((si, "si"), (od, "od")):
        res = runner.invoke(
            app,
            [
                "import",
                str(p["csv"]),
                "--setup",
                str(p["setup"]),
                "--out",
                str(tmp_path / "runs" / name),
                "--name",
                name,
            ],
        )
        assert res.exit_code == 0, res.output
        runs.append(next((tmp_path / "runs" / name).iterdir()))
    assert "converted: phi [rad] = phi_deg" in res.output
    manifest = json.loads((runs[1] / "manifest.json").read_text())
    assert set(manifest["protocol"]["converted"]) == {"phi_deg", "torque_drive_mNm"}
    a, b = (load_run(r).samples for r in runs)
    assert list(b.columns) == list(a.columns)
    assert np.allclose(b["phi"], a["phi"], rtol=0, atol=1e-9 * math.pi)
    assert np.allclose(b["torque_drive"], a["torque_drive"], rtol=1e-6, atol=1e-12)
    Ja, Jb = (MechanicsProblem(prepare(load_run(r), None)).idim.J for r in runs)
    assert abs(Jb / Ja - 1) < 1e-4


def test_a_signal_given_in_two_units_is_refused_at_import(tmp_path):
    f = tmp_path / "two.csv"
    f.write_text("t,phi,phi_deg\n0,0,0\n0.001,0.1,5.7\n")
    res = runner.invoke(app, ["import", str(f), "--out", str(tmp_path / "runs")])
    assert res.exit_code == 2
    assert "'phi' and 'phi_deg' both give phi" in res.output


def test_a_one_degree_play_is_found_and_sized_within_two_encoder_counts(tmp_path):
    # the fit's cost is flat in the width between count edges, so the play is started at several widths
    # and judged where it shows, in the first milliseconds after a reversal (the weighted estimation
    # cost); three seeds, all must hold. The rate at 0.5° (2.8 counts, near what the windows resolve) is
    # measured by the benchmark's matrix.
    for seed in (41, 42, 43):
        r, truth = _calibrate(
            tmp_path / str(seed),
            "play",
            effect="backlash",
            size=1.0,
            seed=seed,
            duration_s=20.0,
            effects=["backlash", "torque_offset"],
            max_rounds=1,
        )
        assert r["added"] == ["backlash"], (seed, r["verdict"])
        gap_deg = r["final"]["effects"]["backlash"]["gap_deg"]["value"]
        counts = abs(gap_deg - truth["effect_params"]["gap_deg"]) / (360.0 / truth["encoder_cpr"])
        assert counts <= 2.0, (seed, gap_deg)


def test_a_logged_record_with_jitter_dropped_samples_empty_cells_and_a_pause_keeps_its_verdict(tmp_path):
    # the logger's faults (40 µs jitter, 0.3 % dropped samples, empty torque cells, a 0.4 s pause) put
    # on a grid by the calibration: the offset is still found and sized, J still read, for two seeds
    import numpy as np

    for seed in (14, 15):
        cols, setup, truth = make_record(effect="torque_offset", seed=seed, duration_s=20.0)
        rng = np.random.default_rng(seed)
        n = len(cols["t"])
        keep = rng.random(n) > 0.003
        keep[8000:8400] = False
        t = cols["t"] + rng.normal(0.0, 40e-6, n)
        torque = np.where(rng.random(n) < 0.001, np.nan, cols["torque_drive"])
        logged = {"t": t[keep], "phi": cols["phi"][keep], "torque_drive": torque[keep]}
        paths = write_record(tmp_path / str(seed), "logged", logged, setup, truth)
        res = runner.invoke(
            app,
            [
                "import",
                str(paths["csv"]),
                "--setup",
                str(paths["setup"]),
                "--out",
                str(tmp_path / str(seed) / "runs"),
                "--name",
                "logged",
            ],
        )
        assert res.exit_code == 0, res.output
        (run,) = (tmp_path / str(seed) / "runs").iterdir()
        r = calibrate(run, ["torque_offset", "torque_ripple", "coulomb_friction"], write=False, max_rounds=2)
        assert r["added"] == ["torque_offset"], r["verdict"]
        got = r["final"]["effects"]["torque_offset"]["torque_Nm"]["value"]
        assert got == pytest.approx(truth["effect_params"]["torque_Nm"], rel=0.15)
        assert abs(_rel(r, truth, "J")) < 0.05
        notes = " ".join(r["notes"])
        assert "interpolated" in notes and "cut into segments at 1 longer gap" in notes and "jitter" in notes


def test_a_torque_counted_against_the_angle_is_refused_with_the_mend_and_the_mend_works(tmp_path):
    # a load cell mounted the other way round: no positive J, c, f fits, and calibrate says which column
    # to negate instead of a "no conclusion" that leaves the user guessing
    from analysis.calibration.data import prepare
    from analysis.calibration.mechanics_problem import MechanicsProblem
    from analysis.runs import load_run

    cols, setup, truth = make_record(effect="clean", size=0.0, seed=11, duration_s=20.0)
    flipped = dict(cols, torque_drive=-cols["torque_drive"])
    p = write_record(tmp_path, "flipped", flipped, setup, truth)
    runs = []
    for name, extra in (("as_logged", []), ("negated", ["--negate", "torque_drive"])):
        res = runner.invoke(
            app,
            [
                "import",
                str(p["csv"]),
                "--setup",
                str(p["setup"]),
                "--out",
                str(tmp_path / name),
                "--name",
                name,
                *extra,
            ],
        )
        assert res.exit_code == 0, res.output
        runs.append(next((tmp_path / name).iterdir()))
    res = runner.invoke(app, ["calibrate", str(runs[0])])
    assert res.exit_code == 2 and "--negate torque_drive" in res.output, res.output
    est = MechanicsProblem(prepare(load_run(runs[1]), None)).idim
    assert abs(est.J / truth["shaft"]["J"] - 1) < 0.05
    manifest = json.loads((runs[1] / "manifest.json").read_text())
    assert "torque_drive (negated)" in manifest["protocol"]["converted"]


def test_a_low_passed_torque_sensor_is_compensated_and_J_still_read(tmp_path):
    # a load cell behind a 30 Hz first-order filter (time constant 5.3 ms): the recorded torque lags the
    # shaft by five samples; taken for a shift, J came out 9-12 % low and the model did not fit
    import numpy as np
    from scipy.signal import lfilter

    for seed in (21, 22):
        cols, setup, truth = make_record(effect="clean", size=0.0, seed=seed, duration_s=20.0)
        a = np.exp(-2 * np.pi * 30.0 * 1e-3)
        T = lfilter([1 - a], [1, -a], cols["torque_drive"], zi=[a * cols["torque_drive"][0]])[0]
        paths = write_record(tmp_path / str(seed), "lp", dict(cols, torque_drive=T), setup, truth)
        res = runner.invoke(
            app,
            [
                "import",
                str(paths["csv"]),
                "--setup",
                str(paths["setup"]),
                "--out",
                str(tmp_path / str(seed) / "runs"),
                "--name",
                "lp",
            ],
        )
        assert res.exit_code == 0, res.output
        (run,) = (tmp_path / str(seed) / "runs").iterdir()
        r = calibrate(run, ["torque_offset"], write=False, max_rounds=1)
        assert r["warnings"] == [] and r["added"] == [], r["verdict"]
        assert abs(_rel(r, truth, "J")) < 0.05
        note = next(n for n in r["notes"] if "low-pass" in n)
        tau_ms = float(note.split("time constant ")[1].split(" ms")[0])
        assert 4.0 < tau_ms < 5.5  # the discrete filter's 4.8 ms


@pytest.mark.parametrize("drive", ["sine", "multisine", "prbs"])
def test_a_clean_shaft_driven_by_a_signal_generator_gets_nothing_added_and_its_own_J_c_f(tmp_path, drive):
    # the start values, windows and scores do not assume the friction test's pulses and rests: a sine
    # (sticking at each reversal), a sum of sines and a random three-level sequence are read the same way
    for seed in (1, 2):
        r, truth = _calibrate(
            tmp_path / str(seed),
            f"{drive}{seed}",
            ["torque_offset", "coulomb_friction"],
            max_rounds=1,
            effect="clean",
            size=0.0,
            seed=seed,
            duration_s=20.0,
            drive=drive,
        )
        assert r["warnings"] == [] and r["added"] == [], (seed, r["verdict"])
        assert abs(_rel(r, truth, "J")) < 0.05 and abs(_rel(r, truth, "f")) < 0.10, seed


def test_a_slow_sinusoid_through_break_away_is_judged_by_the_spread_its_noise_causes(tmp_path):
    # a 0.5 Hz sine crosses a raised break-away level near its crest, where it is slow: the torque
    # sensor's noise moves the instant of each start by tens of ms and the slide after it by tens of
    # degrees. The Monte-Carlo term of the sensors' floor measures that (10-14° here, against the 1°
    # of a 250 ms random walk); judged by the random walk alone the right model was "no conclusion"
    for seed in (1, 2):
        r, truth = _calibrate(
            tmp_path / str(seed),
            f"sine{seed}",
            ["coulomb_friction", "torque_offset"],
            max_rounds=1,
            effect="coulomb_friction",
            size=1.0,
            seed=seed,
            duration_s=20.0,
            drive="sine",
        )
        assert r["warnings"] == [] and r["added"] == ["coulomb_friction"], (seed, r["verdict"])
        assert abs(_rel(r, truth, "J")) < 0.05, seed


@pytest.mark.parametrize(
    "effect,seed,drive",
    [
        ("torque_ripple", 41, "multisine"),
        ("torque_ripple", 42, "friction_test"),
        ("periodic_torque", 43, "friction_test"),
    ],
)
def test_a_periodic_torque_candidate_starts_at_the_amplitude_and_phase_the_equation_error_holds(
    tmp_path, effect, seed, drive
):
    # the shooting fit of a sine/cosine pair started at zero amplitude has every phase equally near, and the
    # stick-slip cost leads it into the basin of a wrong one; the equation error's linear estimate of the
    # harmonic is the start, so it must be near the truth: amplitude within 25 %, phase within 25 degrees
    import math

    pb, truth = _problem_and_truth(
        tmp_path, f"{effect}_{seed}", effect=effect, seed=seed, prony=False, drive=drive, duration_s=20.0
    )
    assert effect in pb.candidates()
    nominal = pb.fit(())
    g_sin, g_cos = pb._guess(effect, nominal)
    truth = truth["effect_params"]
    assert abs(math.hypot(g_sin, g_cos) / truth["amplitude_Nm"] - 1) < 0.25
    miss = (math.degrees(math.atan2(g_cos, g_sin)) - truth["phase_deg"] + 180) % 360 - 180
    assert abs(miss) < 25
