"""The independent generator of mechanics records (``independent/``): its physics, sensors and files.

It judges ``benchctl calibrate``, so it must be right on its own terms: true stick, break-away at
the static level, momentum and energy balances of a slide, the encoder's floor quantiser, exact
scale invariance, rate handling and the backlash wheel; and it must share no code with benchctl.
"""

from __future__ import annotations

import ast
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from independent import drive as dr
from independent import sensors
from independent.mechanics import make_record, main as gen_main
from independent.shaft import Effects, Shaft, shaft_angle, simulate, wheel_angle

ROOT = Path(__file__).resolve().parents[1]
SHAFT = Shaft(J=1e-5, c=0.0, f=1e-3)


def _ramp(T_max, t_ramp, t_end, edge=dr.EDGE_S):
    return dr.Drive(np.array([0.0, t_ramp, t_end]), np.array([0.0, T_max, T_max]), edge)


def test_shaft_sticks_exactly_while_the_torque_is_below_the_static_level_and_breaks_away_where_it_crosses():
    # ramp 0 → 2 mN m over 1 s; the moving average of a ramp is the ramp delayed by half the edge,
    # so T(t) = 1 mN m (= f) at t = 0.5 s + w/2
    shaft = Shaft(J=1e-5, c=1e-5, f=1e-3, prony_static_Nm=0.5e-3, prony_kinetic_Nm=0.3e-3)
    d = _ramp(2e-3, 1.0, 2.0)
    ph = simulate(shaft, Effects(), d, 1.2, phi0=0.3)
    t_cross = 1.5e-3 / 2e-3 * 1.0 + 0.5 * dr.EDGE_S
    assert ph[0].kind == "stick" and ph[1].kind == "slip"
    assert ph[0].t1 == pytest.approx(t_cross, abs=1e-9)
    t = np.arange(0, 1.2, 1e-3)
    phi, om = shaft_angle(ph, t)
    assert np.all(phi[t < ph[0].t1] == 0.3) and np.all(om[t < ph[0].t1] == 0.0)
    # sampled at 1 kHz, the shaft has moved at the first sample after the break-away and not before
    first = int(np.nonzero(phi != 0.3)[0][0])
    assert t[first - 1] <= t_cross < t[first]


def test_the_prony_load_cell_reads_the_brake_kinetic_level_while_sliding_and_its_share_while_stuck():
    from independent.mechanics import _brake_torque

    shaft = Shaft(J=1e-5, c=1e-5, f=1e-3, prony_static_Nm=3e-3, prony_kinetic_Nm=2e-3)
    d = dr.Drive(np.array([0.0, 0.1, 0.1, 0.13, 0.13, 1.0]), np.array([2e-3, 2e-3, 8e-3, 8e-3, -2e-3, -2e-3]))
    ph = simulate(shaft, Effects(), d, 1.0)
    t = np.arange(0, 1.0, 1e-3)
    T = _brake_torque(ph, t, shaft, Effects(), d)
    _, om = shaft_angle(ph, t)
    assert np.allclose(T[om > 0], -2e-3) and np.any(om > 0)
    # stuck at 2 mN m applied: the brake holds 3/4 of it (static levels 3 and 1 mN m)
    assert T[50] == pytest.approx(-0.75 * 2e-3) and T[-1] == pytest.approx(0.75 * 2e-3)


def test_a_rest_torque_below_break_away_never_moves_the_shaft_even_with_angle_dependent_effects():
    eff = Effects(offset_Nm=0.2e-3, periodic=((0.2e-3, 3, 0.4),), pos_friction=(0.3, 2, 1.0))
    d = dr.Drive(np.array([0.0, 10.0]), np.array([0.25e-3, 0.25e-3]))
    ph = simulate(SHAFT, eff, d, 10.0, phi0=1.0)
    assert len(ph) == 1 and ph[0].kind == "stick"


def test_a_free_slide_keeps_the_impulse_and_energy_balance():
    # pulse of 3 mN m for 20 ms on J = 1e-5, f = 1 mN m, c = 0: impulse ∫(T − f) dt over the slip = 0
    # (starts and ends at rest), and after the drive is off ½ J ω² = f · (remaining travel)
    d = dr.Drive(np.array([0.0, 0.1, 0.1, 0.12, 0.12, 1.0]), np.array([0, 0, 3e-3, 3e-3, 0, 0]), 1e-3)
    ph = simulate(SHAFT, Effects(), d, 1.0)
    slips = [p for p in ph if p.kind == "slip"]
    assert len(slips) == 1
    p = slips[0]
    tt = np.linspace(p.t0, p.t1, 200001)
    Tt = d(tt)
    impulse = np.trapezoid(Tt - SHAFT.f, tt)
    assert abs(impulse) < 1e-4 * 3e-3 * 0.02
    t_off = 0.12 + d.edge_s  # the band-limited drive is zero from here on
    phi_off, om_off = shaft_angle(ph, np.array([t_off]))
    assert 0.5 * SHAFT.J * om_off[0] ** 2 == pytest.approx(SHAFT.f * (float(p.sol(p.t1)[0]) - phi_off[0]), rel=1e-6)


def test_a_driven_reversal_passes_through_zero_speed_without_sticking():
    d = dr.Drive(
        np.array([0.0, 0.05, 0.05, 0.08, 0.08, 0.2, 0.2, 1.0]), np.array([0, 0, 3e-3, 3e-3, -3e-3, -3e-3, 0, 0])
    )
    ph = simulate(SHAFT, Effects(), d, 1.0)
    kinds = [(p.kind, p.d) for p in ph]
    assert kinds[:3] == [("stick", 0), ("slip", 1), ("slip", -1)]


def test_the_encoder_reads_the_floor_of_counts():
    q = 2 * math.pi / 2000
    theta = np.array([0.0, 0.999999 * q, q, 2.5 * q, -0.1 * q, -q, -1.000001 * q])
    assert np.array_equal(np.round(sensors.encoder(theta, 2000) / q), [0, 0, 1, 2, -1, -1, -2])
    assert sensors.encoder(np.array([1.0]), 500)[0] == pytest.approx(
        math.floor(1.0 / (2 * math.pi / 500)) * 2 * math.pi / 500
    )


def test_a_scaled_shaft_moves_through_the_same_angles():
    # J, c, f, brake, drive and effects all × 1e4: the equation of motion divided by 1e4 is unchanged;
    # the adaptive steps differ at rounding level, which moves the angles far below an encoder count.
    # (An angle-periodic torque makes stick–slip sensitive to the angle a slide stops at: a 1e-7 rad
    # change grows to 1e-2 rad within 10 s, in the physics, whatever the integrator; so none here.)
    from dataclasses import asdict

    s1 = Shaft(J=1.1e-5, c=9e-6, f=1.3e-3, prony_static_Nm=7e-3, prony_kinetic_Nm=5.2e-3)
    d1 = dr.friction_test(s1.static_Nm, s1.kinetic_Nm, 10.0, np.random.default_rng(4))
    e1 = Effects(static_excess_Nm=1e-3, offset_Nm=0.5e-3)
    k = 1e4
    s2 = Shaft(**{n: v * k for n, v in asdict(s1).items()})
    d2 = dr.Drive(d1.knots_t, d1.knots_T * k)
    e2 = Effects(static_excess_Nm=1e-3 * k, offset_Nm=0.5e-3 * k)
    p1, p2 = simulate(s1, e1, d1, 10.0), simulate(s2, e2, d2, 10.0)
    assert [p.kind for p in p1] == [p.kind for p in p2] and len(p1) > 25
    t = np.arange(0, 10, 1e-3)
    assert np.max(np.abs(shaft_angle(p1, t)[0] - shaft_angle(p2, t)[0])) < 1e-4  # a count is 3.1e-3 rad


def test_a_scaled_record_has_the_same_counts_and_scaled_torques():
    a, _, ta = make_record("coulomb_friction", 1.0, 1.0, seed=4, duration_s=20.0)
    b, sb, tb = make_record("coulomb_friction", 1.0, 1e4, seed=4, duration_s=20.0)
    q = 2 * math.pi / sensors.CPR
    dc = np.round((a["phi"] - b["phi"]) / q)
    # a shaft resting within 1e-4 rad of a count edge may read the neighbouring count
    assert np.mean(dc == 0) > 0.98 and np.max(np.abs(dc)) <= 1
    assert np.allclose(b["torque_drive"], 1e4 * a["torque_drive"], rtol=1e-9, atol=0)
    assert tb["shaft"]["J"] == pytest.approx(1e4 * ta["shaft"]["J"])
    assert sb["bench"]["prony_brake"]["static_mNm"] == pytest.approx(1e4 * 7.0)


def test_the_logger_rate_sets_the_sample_instants_and_not_the_motion():
    lo, _, tlo = make_record("clean", seed=2, rate_hz=200.0, duration_s=20.0, prony=False)
    hi, _, thi = make_record("clean", seed=2, rate_hz=10_000.0, duration_s=20.0, prony=False)
    assert tlo["samples"] == 4001 and thi["samples"] == 200_001
    assert np.allclose(np.diff(lo["t"]), 5e-3) and np.allclose(np.diff(hi["t"]), 1e-4)
    assert np.array_equal(hi["phi"][::50], lo["phi"])
    with pytest.raises(ValueError, match="rate"):
        make_record("clean", rate_hz=100.0)


def test_the_backlash_wheel_follows_the_shaft_only_at_the_ends_of_the_play():
    gap = math.radians(2.0)
    d = dr.Drive(
        np.array([0.0, 0.05, 0.05, 0.075, 0.075, 0.4, 0.4, 0.425, 0.425, 1.0]),
        np.array([0, 0, 3e-3, 3e-3, 0, 0, -3e-3, -3e-3, 0, 0]),
    )
    ph = simulate(SHAFT, Effects(backlash_rad=gap), d, 1.0)
    t = np.arange(0, 1.0, 1e-4)
    phi, _ = shaft_angle(ph, t)
    w = wheel_angle(ph, t, gap)
    assert np.all(np.abs(w - phi) <= 0.5 * gap + 1e-12)
    dw = np.diff(w)
    inside = np.abs(w[1:] - phi[1:]) < 0.5 * gap - 1e-9
    assert np.all(dw[inside] == 0.0)  # within the play the wheel does not move
    assert np.ptp(w) < np.ptp(phi)  # the reversal is taken up by the play first
    # without play the wheel is the shaft
    assert np.array_equal(wheel_angle(ph, t, 0.0), phi)


def test_the_drive_is_band_limited_and_its_rests_stay_below_break_away():
    rng = np.random.default_rng(0)
    d = dr.friction_test(8e-3, 6e-3, 30.0, rng)
    t = np.arange(0, 30, 1e-4)
    T = d(t)
    # a step rises over the edge: slope ≤ (largest level jump) / edge
    assert np.max(np.abs(np.diff(T))) / 1e-4 <= 2 * 2.5 * 8e-3 / dr.EDGE_S * 1.001
    # rest levels (held at least REST_MIN_S) are within ±REST_REL·T_s
    kt, ku = d.knots_t, d.knots_T
    held = [(ku[i]) for i in range(len(kt) - 1) if kt[i + 1] - kt[i] >= dr.REST_MIN_S and ku[i] == ku[i + 1]]
    assert len(held) > 20 and max(abs(x) for x in held) <= dr.REST_REL * 8e-3


def test_the_command_line_writes_csv_setup_and_truth(tmp_path):
    rc = gen_main(
        [
            "--out",
            str(tmp_path),
            "--effect",
            "periodic_torque",
            "--harmonic",
            "7",
            "--size",
            "0.5",
            "--scale",
            "100",
            "--seed",
            "3",
            "--duration-s",
            "20",
            "--no-prony",
            "--name",
            "rec",
        ]
    )
    assert rc == 0
    head = (tmp_path / "rec.csv").read_text().splitlines()[:2]
    assert head[0] == "t,phi,torque_drive" and len(head[1].split(",")) == 3
    setup = yaml.safe_load((tmp_path / "rec.setup.yaml").read_text())
    assert setup["bench"]["prony_brake"] is None and setup["bench"]["supply_bar"] == 4.0
    truth = json.loads((tmp_path / "rec.truth.json").read_text())
    assert truth["effect_params"]["harmonic"] == 7 and truth["seed"] == 3 and truth["scale"] == 100
    assert truth["effect_params"]["amplitude_Nm"] == pytest.approx(0.5 * 0.25 * truth["T_ref_Nm"])


def test_bad_arguments_exit_2_with_a_message():
    p = subprocess.run(
        [sys.executable, "-m", "independent.mechanics", "--out", "/nonexistent/x", "--rate-hz", "50"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "rate 50 Hz outside" in p.stderr


def test_the_generator_imports_nothing_from_benchctl_or_analysis():
    for path in (ROOT / "independent").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            for n in names:
                assert n.split(".")[0] in {
                    "independent",
                    "numpy",
                    "scipy",
                    "pandas",
                    "yaml",
                    "__future__",
                    "argparse",
                    "json",
                    "math",
                    "sys",
                    "dataclasses",
                    "pathlib",
                    "bisect",
                }, (path, n)


@pytest.mark.parametrize("drive", ["sine", "multisine", "prbs"])
def test_a_signal_generator_drive_starts_and_ends_at_rest_and_turns_the_shaft_both_ways(drive):
    cols, _, truth = make_record(effect="clean", size=0.0, seed=3, duration_s=20.0, drive=drive)
    T, phi = cols["torque_drive"], cols["phi"]
    assert truth["drive"] == drive
    assert (
        abs(np.median(T[:100])) < 0.3 * truth["break_away_Nm"]
        and abs(np.median(T[-100:])) < 0.3 * truth["break_away_Nm"]
    )
    steps = np.diff(phi)
    assert (steps > 0).sum() > 500 and (steps < 0).sum() > 500  # driven both ways, many counts each
    assert truth["breakaways"] >= 1 and truth["travel_rad"] > 4 * math.pi


def test_an_unknown_drive_is_refused():
    with pytest.raises(ValueError, match="unknown drive"):
        make_record(drive="square")


def test_a_shaft_without_a_stiction_gap_comes_to_rest_at_its_break_away_level_and_sticks():
    # no brake: the shaft's static and kinetic levels are equal, and a three-level drive falling off a step
    # brought it to rest with the torque at that level to rounding; the integrator then restarted a slide
    # of zero length and gave up. It holds the shaft until the torque crosses the level again.
    cols, _, truth = make_record(effect="torque_ripple", size=1.0, seed=60, prony=False, drive="prbs", duration_s=20.0)
    assert truth["shaft"]["prony_static_Nm"] == 0 and truth["break_away_Nm"] == truth["T_ref_Nm"]
    assert truth["breakaways"] > 10 and np.all(np.isfinite(cols["phi"]))
