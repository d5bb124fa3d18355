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
        assert brake.max() == 1.0          # the brake is commanded
        assert brake[-1] == 1.0            # and holds at the end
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
