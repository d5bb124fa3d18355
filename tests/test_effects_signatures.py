"""Each effect of the effects library, switched on, shows its signature (the effects table of docs/model.md).

Effects are switched on the way users do: ``BenchSetup(effects=...)`` (what a
protocol's ``bench.effects`` becomes) or the protocol itself (torque ripple).
Every test compares the same open-loop experiment with and without the effect.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from analysis.experiments import torque_angle as ta_analysis
from benchctl.backends.sim import SimBackend
from benchctl.experiments import torque_angle as ta_exp
from benchctl.plan import BenchSetup, OpenLoopSequence
from benchctl.protocol import load_protocol
from benchctl.sim.gas import P_ATM
from fakes import ListSink

ROOT = Path(__file__).resolve().parents[1]
BASE = BenchSetup(4e5 + P_ATM, 0.7, 0.7, 0.7, 2.5e-3, 7.32e-3, 5.37e-3)
FREE = dataclasses.replace(BASE, p_supply_pa=2.5e5 + P_ATM, prony_static_Nm=0.0, prony_kinetic_Nm=0.0)
COUNT = 2 * math.pi / 2000


def run(setup, inputs, initial="vented", dir0=1, phi0=0.0):
    n = max(np.size(v) for v in inputs.values())
    inputs = {k: np.asarray(v, float) * np.ones(n) for k, v in inputs.items()}
    b = SimBackend()
    b.configure(setup)
    sink = ListSink()
    b.run_open_loop(OpenLoopSequence("t", inputs, phi0_rad=phi0, initial=initial, dir0=dir0), sink, lambda dt: None)
    return sink.arrays()


def with_fx(setup, **effects):
    return dataclasses.replace(setup, effects=effects)


# ----------------------------------------------------------------------------- torque ripple


def _torque_angle(effects_override=()):
    lp = load_protocol(
        ROOT / "protocols" / "torque_angle.yaml",
        [
            "torque_angle.turns=1",
            "torque_angle.dwell_ms=8",
            "torque_angle.settle_ms=3",
            "torque_angle.pressurise_ms=300",
            *effects_override,
        ],
    )
    plan = ta_exp.plan(lp.model)
    seq = plan.steps[-1]
    c = run(plan.setup, seq.inputs, initial=seq.initial, dir0=seq.dir0)
    cfg = lp.model.torque_angle
    n, k0 = ta_exp.schedule(cfg)
    ang, tq = ta_analysis.settled_points(
        c["t"], c["phi"], c["torque"], pressurise_ms=k0, dwell_ms=cfg.dwell_ms, settle_ms=cfg.settle_ms, n_steps=n
    )
    return np.degrees(ang - ang[0]), tq


def _harmonic(deg, tq, k):
    a = np.radians(deg) * k
    c, *_ = np.linalg.lstsq(np.column_stack([np.ones_like(a), np.cos(a), np.sin(a)]), tq, rcond=None)
    return complex(c[1], c[2])


def test_torque_ripple_adds_a_5_per_rev_component_of_its_amplitude():
    a0, t0 = _torque_angle()
    a1, t1 = _torque_angle(
        ["bench.effects.torque_ripple.amplitude_Nm=0.01", "bench.effects.torque_ripple.phase_deg=0.0"]
    )
    h0, h1 = _harmonic(a0, t0, 5), _harmonic(a1, t1, 5)
    assert abs(h1 - h0) == pytest.approx(0.01, rel=0.1)  # the added 5/rev component
    # phase chosen with the motor's own ripple: the 5/rev component gets stronger
    ph = math.degrees(math.atan2(h0.real, h0.imag))  # A sin(5φ + ph) in phase with h0
    a2, t2 = _torque_angle(
        ["bench.effects.torque_ripple.amplitude_Nm=0.01", f"bench.effects.torque_ripple.phase_deg={ph}"]
    )
    assert abs(_harmonic(a2, t2, 5)) > abs(h0) + 0.008
    assert abs(_harmonic(a1, t1, 3) - _harmonic(a0, t0, 3)) < 1e-3  # other orders untouched
    assert ta_analysis.detect_period(a2, t2)["period_deg"] == pytest.approx(72.0, abs=2.0)


# ----------------------------------------------------------------------------- valves


def _fill_then(u_after, n_fill=1500, n_after=600):
    # from a vented bench the fill spins the motor up and the wheel then pumps the closed exhaust
    # side above the supply; the shaft can still slip back a few counts while that decays (up to
    # ~0.9 s), so the command step comes only once the bench is at rest
    u = np.r_[np.full(n_fill, 5.0), np.full(n_after, u_after)]
    return {"dir": 1.0, "u_prop": u, "brake": 0.0}, n_fill


def test_valve_deadband_gives_no_motion_for_small_commands():
    inp, k = _fill_then(5.3)
    moved = lambda c: abs(c["phi"][-1] - c["phi"][k]) / COUNT  # noqa: E731  (encoder counts)
    base = run(BASE, inp)
    dead = run(with_fx(BASE, valve_deadband={"threshold_V": 0.4}), inp)
    assert abs(dead["phi"][k] - dead["phi"][k - 200]) / COUNT == 0  # at rest before the command
    assert moved(base) > 20  # 0.3 V above closed: the shaft turns
    assert moved(dead) == 0  # inside the dead band: not a count
    inp2, _ = _fill_then(6.0)
    assert moved(run(with_fx(BASE, valve_deadband={"threshold_V": 0.4}), inp2)) > 20  # beyond it: moves


def test_transport_delay_makes_the_response_later_by_the_delay():
    inp, k = _fill_then(8.0, n_after=300)

    def start(c):
        m = np.flatnonzero(np.abs(c["phi"][k:] - c["phi"][k]) >= 2 * COUNT)
        return int(m[0])

    t0 = start(run(BASE, inp))
    t1 = start(run(with_fx(BASE, transport_delay={"delay_s": 0.02}), inp))
    assert t1 - t0 == pytest.approx(20, abs=2)


# ----------------------------------------------------------------------------- leakage, supply


def test_vane_leakage_lowers_free_running_speed():
    # 3 s from a vented bench: the free-running speed is a steady value (at 1.5 s the shaft still
    # accelerates: 1790 rad/s there, 2020 at 3 s and 2050 at 4 s with the 0.7 m tubes in 8 segments)
    inp = {"dir": 1.0, "u_prop": np.full(3000, 10.0), "brake": 0.0}
    speed = lambda c: (c["phi"][-1] - c["phi"][-300]) / 0.3  # noqa: E731
    s0 = speed(run(FREE, inp))
    s1 = speed(run(with_fx(FREE, vane_leakage={"conductance_kg_s_Pa": 4e-10}), inp))
    assert s1 < 0.95 * s0


def test_vane_leakage_lets_pressure_decay_across_a_braked_motor():
    n = 1500
    d = np.r_[np.zeros(50), np.ones(n - 50)]
    inp = {"dir": d, "u_prop": 5.0, "brake": 1.0}
    c0 = run(BASE, inp, dir0=0)
    c1 = run(with_fx(BASE, vane_leakage={"conductance_kg_s_Pa": 2e-10}), inp, dir0=0)
    dp0 = c0["p_a"][-100:].mean() - c0["p_exhaust"][-100:].mean()
    dp1 = c1["p_a"][-100:].mean() - c1["p_exhaust"][-100:].mean()
    rise0 = c0["p_exhaust"][-100:].mean() - c0["p_exhaust"][:40].mean()
    rise1 = c1["p_exhaust"][-100:].mean() - c1["p_exhaust"][:40].mean()
    assert dp1 < dp0 - 0.3e5  # worn vanes: the difference decays faster at rest
    assert rise1 > rise0 + 0.3e5  # air crosses the vanes into the closed exhaust side
    assert abs(c1["phi"][-1] - c1["phi"][0]) < 1e-12  # the shaft never moved


def test_supply_droop_dips_the_supply_with_flow():
    inp_run = {"dir": 1.0, "u_prop": np.full(1200, 10.0), "brake": 0.0}
    set_pa = FREE.p_supply_pa
    base = run(FREE, inp_run)
    droop = run(with_fx(FREE, supply_droop={"resistance_Pa_s_kg": 1e8, "time_constant_s": 0.02}), inp_run)
    assert abs(base["p_supply"][-200:].mean() - set_pa) < 2e3
    assert droop["p_supply"][-200:].mean() < set_pa - 0.2e5  # flowing: the supply sags
    held = run(
        with_fx(FREE, supply_droop={"resistance_Pa_s_kg": 1e8, "time_constant_s": 0.02}),
        {"dir": 1.0, "u_prop": 5.0, "brake": 1.0, "phi_drive": np.zeros(1200)},
    )
    assert abs(held["p_supply"][-200:].mean() - set_pa) < 3e3  # no flow: no sag


# ----------------------------------------------------------------------------- backlash


def test_backlash_gives_a_dead_band_at_reversals():
    up = np.linspace(0.0, math.radians(10.0), 500)
    drive = np.r_[up, up[::-1], up]
    inp = {"dir": 0.0, "u_prop": 10.0, "brake": 0.0, "phi_drive": drive}

    def band(c):
        rev = slice(500, 1000)  # after the first reversal: the encoder lags the drive by the play
        return math.degrees(np.max(np.abs(c["phi"][rev] - drive[rev])))

    b0 = band(run(BASE, inp, dir0=0))
    b1 = band(run(with_fx(BASE, backlash={"gap_deg": 2.0}), inp, dir0=0))
    assert b0 < 0.2  # encoder quantisation only
    assert b1 == pytest.approx(1.0, abs=0.2)  # the wheel trails by half the play on either side
    c = run(with_fx(BASE, backlash={"gap_deg": 2.0}), inp, dir0=0)
    up_curve = np.interp(5.0, np.degrees(drive[:500]), np.degrees(c["phi"][:500]))
    down = slice(500, 1000)
    dn_curve = np.interp(5.0, np.degrees(drive[down][::-1]), np.degrees(c["phi"][down][::-1]))
    assert dn_curve - up_curve == pytest.approx(2.0, abs=0.3)  # hysteresis = the full gap
    c = run(with_fx(BASE, backlash={"gap_deg": 2.0}), inp, dir0=0)
    # right after the reversal the encoder does not move while the drive turns back through the gap
    still = np.ptp(c["phi"][500 : 500 + int(500 * 1.6 / 10)])
    assert still <= COUNT * 1.01


# ----------------------------------------------------------------------------- friction family

SPIN = dataclasses.replace(BASE, prony_static_Nm=0.0, prony_kinetic_Nm=0.0)


def _ramp(setup, top=0.01, n=600, hold=2400):
    tq = np.r_[np.linspace(0.0, top, n), np.full(hold, top)]  # ramp, then hold to a steady speed
    c = run(setup, {"dir": 0.0, "u_prop": 10.0, "brake": 0.0, "torque_drive": tq}, dir0=0)
    m = np.flatnonzero(np.abs(c["phi"] - c["phi"][0]) >= 2 * COUNT)
    breakaway = float(tq[m[0]]) if m.size else math.nan
    speed = (c["phi"][-1] - c["phi"][-300]) / 0.3
    return breakaway, speed


def test_torque_offset_shifts_break_away_asymmetrically():
    up0, _ = _ramp(SPIN)
    up1, _ = _ramp(with_fx(SPIN, torque_offset={"torque_Nm": 0.5e-3}))
    dn0, _ = _ramp(SPIN, top=-0.01)
    dn1, _ = _ramp(with_fx(SPIN, torque_offset={"torque_Nm": 0.5e-3}), top=-0.01)
    assert up0 == pytest.approx(-dn0, abs=0.2e-3)  # symmetric without it
    assert up1 == pytest.approx(up0 - 0.5e-3, abs=0.25e-3)  # helped one way ...
    assert dn1 == pytest.approx(dn0 - 0.5e-3, abs=0.25e-3)  # ... hindered the other
    assert (up1 + dn1) == pytest.approx(-1.0e-3, abs=0.3e-3)


def test_coulomb_friction_raises_break_away_and_sliding_torque():
    b0, s0 = _ramp(SPIN)
    b1, s1 = _ramp(with_fx(SPIN, coulomb_friction={"static_Nm": 4e-3, "kinetic_Nm": 3e-3}))
    # break-away at motor friction (1 mN·m) + static level; detection lags by at most a few 0.1 mN·m
    assert 5e-3 <= b1 <= 5.4e-3 and b1 > b0 + 3.5e-3
    assert s1 < s0
    # at speed the shaft lags by the kinetic level: Δω ≈ 3 mN·m / c
    assert (s0 - s1) * 1.05e-5 == pytest.approx(3e-3, rel=0.35)


def test_viscous_friction_lowers_speed_in_proportion_to_speed():
    b0, s0 = _ramp(SPIN)
    b1, s1 = _ramp(with_fx(SPIN, viscous_friction={"coefficient_Nm_s": 1e-5}))
    assert b1 == pytest.approx(b0, abs=0.1e-3)  # no effect at rest
    assert s1 < 0.8 * s0


def test_stribeck_friction_breaks_away_high_and_slides_at_the_kinetic_level():
    b0, s0 = _ramp(SPIN)
    bs, ss = _ramp(
        with_fx(SPIN, stribeck_friction={"static_Nm": 6e-3, "kinetic_Nm": 2e-3, "stribeck_speed_rad_s": 5.0})
    )
    bc, sc = _ramp(with_fx(SPIN, coulomb_friction={"static_Nm": 6e-3, "kinetic_Nm": 2e-3}))
    assert 7e-3 <= bs <= 7.6e-3  # break-away at the static level
    assert ss == pytest.approx(sc, rel=0.05)  # far above v_s: kinetic level only
    assert ss < s0
