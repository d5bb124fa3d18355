"""Brake controller (thesis 5.2.3): engages the brake and reaches the set-point on the simulator."""

import math

import numpy as np

from benchctl.backends.sim import simulate_trials
from benchctl.experiments.positioning import plan
from benchctl.protocol import load_protocol


def test_brake_controller_engages_brake_and_reaches_setpoint():
    m = load_protocol("protocols/positioning_0.7m.yaml").model
    p = plan(m)
    trials = [t.__class__(**{**t.__dict__, "timeout_s": 3.0}) for t in p.steps[0].trials[:4]]
    data = {}
    for idx, s in simulate_trials(p.setup, {"kind": "brake"}, trials):
        data.setdefault(idx, []).append(s)
    ok = 0
    for idx, chunks in data.items():
        brake = np.concatenate([c["brake"] for c in chunks])
        e = chunks[-1]["phi_ref"][-1] - chunks[-1]["phi"][-1]
        assert brake.max() == 1.0  # the brake is commanded
        assert brake[-1] == 1.0  # and holds at the end
        ok += abs(math.degrees(e)) <= 0.5
    assert ok >= 3


def test_brake_config_validation():
    import pydantic
    import pytest
    from benchctl.control.brake import BrakeConfig

    with pytest.raises(pydantic.ValidationError):
        BrakeConfig(u_slow_V=6.0, u_fast_V=5.5)
    with pytest.raises(pydantic.ValidationError):
        BrakeConfig(tolerance_deg=-1)


def _trials(protocol: str, n: int, seed: int, timeout_s: float):
    m = load_protocol(
        protocol,
        [f"trials.count={n}", f"seed={seed}", f"trials.timeout_s={timeout_s}", f"positioning.within_s={timeout_s}"],
    ).model
    p = plan(m)
    return m, p.setup, p.steps[0].trials


def _successes(setup, ctrl, trials, tol_deg=0.5):
    from analysis.experiments.positioning import trial_metrics

    cols = {t.index: {"t": [], "phi": [], "phi_ref": []} for t in trials}
    for idx, s in simulate_trials(setup, ctrl, trials):
        for k in cols[idx]:
            cols[idx][k].append(s[k])
    return sum(
        trial_metrics(
            *(np.concatenate(c[k]) for k in ("t", "phi", "phi_ref")), math.radians(tol_deg), trials[0].timeout_s
        )["success"]
        for c in cols.values()
    )


LEARN = {
    "kind": "brake",
    "tolerance_deg": 0.5,
    "settle_ms": 20,
    "learn_delay": True,
    "stall_ms": 50,
    "stall_ramp_V_per_s": 2.0,
    "still_ms": 3,
}


def test_learning_brake_controller_opens_through_a_valve_dead_band():
    """A 0.4 V dead band of the proportional valve keeps the exhaust shut at the planned 5.3 V: the brake
    controller as tuned on the thesis model never moves, the learning one opens further while the encoder
    stands still and lands (floor over two plan seeds; the robustness campaign measures the rate)."""
    import dataclasses

    plain = learned = total = 0
    for seed in (11, 12):
        _, setup, trials = _trials("protocols/positioning_5m_brake.yaml", 6, seed, 3.0)
        setup = dataclasses.replace(setup, effects={"valve_deadband": {}})
        plain += _successes(setup, {"kind": "brake", "tolerance_deg": 0.5, "settle_ms": 20}, trials)
        learned += _successes(setup, LEARN, trials)
        total += len(trials)
    assert plain <= 2 and learned >= total - 3, (plain, learned, total)


def test_learning_brake_controller_times_a_slow_brake(monkeypatch):
    """With the disc brake twice as slow as the 15 ms the controller was told (brake_delay effect, 30 ms),
    the coarse stop from speed shows the delay: the first period without an encoder count after the brake
    command, less half a period."""
    import dataclasses

    from benchctl.backends import sim as simb

    made = []
    real = simb.make_controller

    def capture(cfg, n):
        made.append(real(cfg, n))
        return made[-1]

    monkeypatch.setattr(simb, "make_controller", capture)
    _, setup, trials = _trials("protocols/positioning_5m_brake.yaml", 4, 13, 1.0)
    setup = dataclasses.replace(setup, effects={"brake_delay": {}})
    for _ in simulate_trials(setup, LEARN, trials):
        pass
    (ctrl,) = made
    assert np.all((ctrl._delay > 0.028) & (ctrl._delay < 0.033)), ctrl._delay


def _periods_until_release(dt_s: float, **cfg) -> int:
    """Loop periods from the coarse stop's brake command until a stop 1° short is released again."""
    from benchctl.control.brake import BrakeConfig, BrakeController

    c = BrakeController(BrakeConfig(**cfg), n=1, dt_s=dt_s)
    ref = np.radians([90.0])
    c.reset(np.ones(1, dtype=bool), np.radians([89.0]))
    _, _, b = c.step(np.radians([89.0]), ref)  # 1° short and at rest: inside the stop margin, fire
    assert b[0] == 1
    for k in range(1, 10_000):
        _, _, b = c.step(np.radians([89.0]), ref)
        if b[0] == 0:
            return k
    raise AssertionError("the stop was never judged")


def test_settle_and_still_times_are_durations_at_any_loop_period():
    # the brake grips after a delay in seconds, so the wait before a stop is judged is a time: 20 ms is
    # 20 periods of 1 ms and 10 periods of 2 ms (counted as periods it would be 40 ms at 2 ms)
    assert _periods_until_release(1e-3, settle_ms=20) == 20
    assert _periods_until_release(2e-3, settle_ms=20) == 10
    # the stillness required before judging counts in time as well: 8 ms still, the period of the
    # command included, is 7 periods after it at 1 ms and 3 at 2 ms
    assert _periods_until_release(1e-3, settle_ms=1, still_ms=8) == 7
    assert _periods_until_release(2e-3, settle_ms=1, still_ms=8) == 3
