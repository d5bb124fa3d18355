"""The residual tests of a calibration read time in seconds, whatever the record's sample rate."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.calibration.residuals import diagnose


@pytest.mark.parametrize("rate_hz", [200.0, 1000.0, 5000.0])
def test_an_input_that_acts_30_ms_late_is_found_30_ms_late_at_any_rate(rate_hz):
    dt = 1.0 / rate_hz
    rng = np.random.default_rng(1)
    n = int(60.0 / dt)
    # a slowly varying input (steps held 0.2 s) and a residual whose rate follows it 30 ms later
    u = np.repeat(rng.standard_normal(n // int(0.2 / dt) + 1), int(0.2 / dt))[:n]
    lag = int(round(0.030 / dt))
    rate = np.concatenate([np.zeros(lag), u[:-lag]]) + 0.05 * rng.standard_normal(n)
    resid = np.cumsum(rate) * dt * 1e-3
    mask = np.ones(n, bool)
    mask[: n // 10] = False
    full = np.where(mask, resid, np.nan)
    t = np.arange(n) * dt
    reg = {"mask": mask, "omega": np.sin(t)[mask] * 3.0, "phi": (3.0 * t)[mask], "input": {"u_prop": u[mask]}}
    out = diagnose(full, reg, dt_s=dt)
    assert out["input_lag"]["input"] == "u_prop"
    assert out["input_lag"]["lag_ms"] == pytest.approx(30.0, abs=5.0)
    assert out["tests"]["input_lag"]["flagged"]
