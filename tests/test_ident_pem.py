"""PEM (ARMAX, OE, BJ) recovers true polynomials within ~3 standard errors."""

import numpy as np
import pytest
from scipy.signal import lfilter

from analysis.ident import IOData, armax, bj, oe, estimate, pem, PolyModel

B0, F0, A0 = [0, 0.5, 0.3], [1, -1.5, 0.7], [1, -1.5, 0.7]


def _within(model, truth, k=3.5):
    th, sd = model.theta(), np.sqrt(np.diag(model.cov))
    z = (th - np.asarray(truth)) / sd
    assert np.all(np.abs(z) < k), (z, th, truth)
    assert np.all(sd > 0) and np.all(sd < 0.2)
    return z


def test_armax_recovers():
    rng = np.random.default_rng(10)
    N = 3000
    u = np.sign(rng.standard_normal(N))
    e = 0.3 * rng.standard_normal(N)
    C0 = [1, 0.6, 0.2]
    y = lfilter(B0, A0, u) + lfilter(C0, A0, e)
    m = armax(IOData(y, u, 0.002), 2, 2, 2, 1)
    _within(m, [-1.5, 0.7, 0.5, 0.3, 0.6, 0.2])
    assert m.noise_variance == pytest.approx(0.09, rel=0.1)
    assert m.report["status"] > 0


def test_bj_recovers_coloured_noise():
    rng = np.random.default_rng(11)
    N = 4000
    u = rng.standard_normal(N)
    e = 0.2 * rng.standard_normal(N)
    y = lfilter(B0, F0, u) + lfilter([1, 0.5], [1, -0.85], e)
    m = bj(IOData(y, u, 0.002), 2, 1, 1, 2, 1)
    _within(m, [0.5, 0.3, 0.5, -0.85, -1.5, 0.7])
    assert np.all(np.abs(np.roots(m.C)) < 1) and np.all(np.abs(np.roots(m.F)) < 1)
    m2 = estimate(IOData(y, u, 0.002), "bj", (2, 1, 1, 2, 1))
    np.testing.assert_allclose(m2.theta(), m.theta())


def test_oe_coloured_noise_hac():
    """OE is consistent for G with coloured noise; the HAC covariance covers it."""
    rng = np.random.default_rng(12)
    N = 4000
    u = rng.standard_normal(N)
    v = lfilter([1.0], [1, -0.8], 0.1 * rng.standard_normal(N))
    y = lfilter([0, 0, 0.5, 0.3], F0, u) + v
    m = oe(IOData(y, u, 0.002), 2, 2, 2, cov_type="hac")
    _within(m, [0.5, 0.3, -1.5, 0.7])
    assert m.nk == 2 and m.B[:2].tolist() == [0, 0]


def test_oe_std_monte_carlo():
    """Reported σ(θ) agrees with the Monte-Carlo spread over seeds (white noise)."""
    est, sds = [], []
    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        u = rng.standard_normal(1000)
        y = lfilter(B0, F0, u) + 0.3 * rng.standard_normal(1000)
        m = oe(IOData(y, u, 1.0), 2, 2, 1)
        est.append(m.theta())
        sds.append(np.sqrt(np.diag(m.cov)))
    est, sds = np.array(est), np.array(sds)
    ratio = est.std(axis=0, ddof=1) / sds.mean(axis=0)
    assert np.all((ratio > 0.6) & (ratio < 1.6)), ratio
    bias = np.abs(est.mean(axis=0) - [0.5, 0.3, -1.5, 0.7]) / (sds.mean(axis=0) / np.sqrt(20))
    assert np.all(bias < 4), bias


def test_pem_reflects_unstable_start():
    rng = np.random.default_rng(13)
    u = rng.standard_normal(2000)
    y = lfilter([0, 1.0], [1, -0.6], u) + 0.05 * rng.standard_normal(2000)
    init = PolyModel("oe", (1, 1, 1), 1.0, B=[0, 1.0], F=[1, -1.5])  # unstable F
    m = pem(IOData(y, u, 1.0), init)
    assert np.all(np.abs(m.pole()) < 1)
    np.testing.assert_allclose(m.F, [1, -0.6], atol=0.02)
