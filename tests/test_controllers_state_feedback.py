"""State feedback (thesis 5.2.2): designed from an identified model; needs one."""

import math

import numpy as np
import pydantic
import pytest
from pathlib import Path

from benchctl.models.io import save_model
from benchctl.models.polynomial import PolyModel
from benchctl.control.state_feedback import StateFeedbackConfig, StateFeedbackController


def _model(tmp_path):
    # speed model ~ identified one at 0.7 m: first order, ~600 rad/s per V, integrated to angle
    f = tmp_path / "model.json"
    # y[k] = 2 y[k-1] - ... : angle = integral of a first-order speed response (Ts = 2 ms)
    a = 0.98
    b = 600 * (1 - a) * 0.002
    save_model(f, PolyModel("arx", (2, 1, 1), 0.002, A=[1, -(1 + a), a], B=[0, b]))
    return str(f)


def test_the_model_file_is_named_explicitly_never_taken_from_the_runs_folder(tmp_path, monkeypatch):
    """A state-feedback run depends on its protocol only: a model.json lying in runs/ is not picked up."""
    runs = tmp_path / "runs" / "20260101-000000-identification-abcdef"
    runs.mkdir(parents=True)
    (runs / "model.json").write_text(Path(_model(tmp_path)).read_text())
    monkeypatch.setenv("BENCHCTL_RUNS", str(tmp_path / "runs"))
    with pytest.raises(pydantic.ValidationError, match="model_file"):
        StateFeedbackConfig()
    with pytest.raises(pydantic.ValidationError, match="not found"):
        StateFeedbackConfig(model_file=str(tmp_path / "missing.json"))
    with pytest.raises(pydantic.ValidationError):
        StateFeedbackConfig(model_file=_model(tmp_path), q_angle=-1)


def test_regulates_its_linear_model(tmp_path):
    cfg = StateFeedbackConfig(model_file=_model(tmp_path), q_angle=30.0, deadband_deg=0.3)
    c = StateFeedbackController(cfg, 1)
    A, B, C = c.A, c.B, c.C
    x = np.zeros(A.shape[0])
    c.reset(np.ones(1, bool), np.zeros(1))
    for _ in range(3000):
        y = float((C @ x)[0])
        d, u, _b = c.step(np.array([y]), np.radians([30.0]))
        x = A @ x + B[:, 0] * (d[0] * (u[0] - 5.0))
    assert abs(math.degrees(float((C @ x)[0])) - 30.0) < 1.0


def test_reaches_setpoint_on_simulator(tmp_path):
    from benchctl.backends.sim import simulate_trials
    from benchctl.experiments.positioning import plan
    from benchctl.protocol import load_protocol

    p = plan(load_protocol("protocols/positioning_0.7m.yaml").model)
    trials = [t.__class__(**{**t.__dict__, "timeout_s": 3.0}) for t in p.steps[0].trials[:3]]
    cfg = {"kind": "state_feedback", "model_file": _model(tmp_path), "q_angle": 30.0}
    last = {}
    for idx, s in simulate_trials(p.setup, cfg, trials):
        last[idx] = s
    errs = [abs(math.degrees(s["phi_ref"][-1] - s["phi"][-1])) for s in last.values()]
    assert sum(e <= 0.5 for e in errs) >= 2, errs
