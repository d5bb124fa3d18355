"""The calibration's residual figures draw each residual at its own sample: the record's time at the
record's rate, and the angle of the very sample the residual belongs to."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.calibration import report


class _Problem:
    """A problem whose validation samples are every other sample, with a known angle per sample."""

    def __init__(self, phi: np.ndarray, mask: np.ndarray):
        self.phi, self.mask = phi, mask

    def regressors(self, fr):
        return {"mask": self.mask, "phi": self.phi[self.mask]}


def _figure(monkeypatch, tmp_path, fr, problem, dt_s):
    figs = []
    monkeypatch.setattr(report.F, "save", lambda fig, path: figs.append(fig) or path)
    report.residual_figure(tmp_path / "r.png", problem, fr, "t", dt_s=dt_s)
    return figs[0].axes


@pytest.mark.parametrize("rate_hz", [200.0, 1000.0, 10000.0])
def test_time_axis_spans_the_record_at_its_own_sample_rate(monkeypatch, tmp_path, rate_hz):
    n = 4000
    e = np.full(n, np.nan)
    e[n // 2 :] = 1e-3
    phi = np.linspace(0, 20, n)
    axes = _figure(monkeypatch, tmp_path, {"resid_val_full": {"phi": e}}, _Problem(phi, np.isfinite(e)), 1.0 / rate_hz)
    t = axes[0].lines[0].get_xdata()
    assert t[0] == pytest.approx((n // 2) / rate_hz)
    assert t[-1] == pytest.approx((n - 1) / rate_hz)


def test_speed_residual_is_drawn_against_the_angle_of_its_own_samples(monkeypatch, tmp_path):
    """A speed residual exists at a subset of the angle's samples (the ends of the shooting blocks); each
    point's angle must be that sample's angle, not the n-th validation angle."""
    n = 1000
    pitch = 2 * math.pi / 5
    phi = np.linspace(0.0, 3 * pitch, n)
    mask = np.zeros(n, bool)
    mask[n // 2 :] = True
    e_phi = np.where(mask, 0.0, np.nan)
    e_om = np.full(n, np.nan)
    ends = np.arange(n // 2 + 19, n, 20)
    e_om[ends] = np.mod(phi[ends], pitch)  # a residual equal to the angle within the pitch
    fr = {"resid_val_full": {"phi": e_phi, "omega": e_om}}
    axes = _figure(monkeypatch, tmp_path, fr, _Problem(phi, mask), 1e-3)
    x, y = axes[3].lines[0].get_xdata(), axes[3].lines[0].get_ydata()
    assert len(x) == len(ends)
    np.testing.assert_allclose(np.radians(x), y, atol=1e-12)
