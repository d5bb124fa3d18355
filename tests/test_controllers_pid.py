"""PID positioning on the simulator (benchctl.control.pid) and controller validation at its line."""

import math

import pytest

from benchctl.backends.sim import simulate_trials
from benchctl.experiments.positioning import plan
from benchctl.protocol import ProtocolError, load_protocol


def _run(path, ctrl=None, n=3, timeout=3.0):
    m = load_protocol(path).model
    p = plan(m)
    trials = [t.__class__(**{**t.__dict__, "timeout_s": timeout}) for t in p.steps[0].trials[:n]]
    cfg = ctrl or dict(p.steps[0].controller)
    last = {}
    for idx, s in simulate_trials(p.setup, cfg, trials):
        last[idx] = s
    return {i: (s["phi_ref"][-1] - s["phi"][-1], s) for i, s in last.items()}


def test_pid_reaches_setpoint_0p7m():
    out = _run("protocols/positioning_0.7m.yaml", n=3)
    ok = [abs(math.degrees(e)) <= 0.5 for e, _ in out.values()]
    assert sum(ok) >= 2, [math.degrees(e) for e, _ in out.values()]


def test_negative_gain_is_error_at_its_line(tmp_path):
    src = open("protocols/positioning_0.7m.yaml").read().replace("kp_V_per_deg: 0.1", "kp_V_per_deg: -0.1")
    f = tmp_path / "p.yaml"
    f.write_text(src)
    line = next(i for i, l in enumerate(src.splitlines(), 1) if "kp_V_per_deg: -0.1" in l)
    with pytest.raises(ProtocolError) as ei:
        load_protocol(f)
    assert any(f":{line}:" in str(p) for p in ei.value.problems), [str(p) for p in ei.value.problems]


def test_unknown_controller_kind_is_error(tmp_path):
    src = open("protocols/positioning_0.7m.yaml").read().replace("kind: pid", "kind: fuzzy")
    f = tmp_path / "p.yaml"
    f.write_text(src)
    with pytest.raises(ProtocolError):
        load_protocol(f)
