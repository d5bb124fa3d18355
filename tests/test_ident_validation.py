"""compare / fit %, resid bounds and verdicts, AIC and order scans."""

import numpy as np
import pytest
from scipy import stats
from scipy.signal import lfilter

from analysis.ident import IOData, PolyModel, aic, arx, compare, fit_percent, fpe, order_scan, resid, resid_test, oe


def test_fit_percent_hand():
    y = np.array([1.0, 3.0, 2.0, 6.0])
    yhat = np.array([1.5, 2.5, 2.0, 5.0])
    # ||y - yhat|| = sqrt(.25+.25+0+1) ; ybar = 3 ; ||y - ybar|| = sqrt(4+0+1+9)
    hand = 100 * (1 - np.sqrt(1.5) / np.sqrt(14.0))
    assert fit_percent(y, yhat) == pytest.approx(hand, rel=1e-14)
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 3.0)) == pytest.approx(0.0, abs=1e-12)


def test_compare_sim_and_1step():
    rng = np.random.default_rng(30)
    u = rng.standard_normal(2000)
    e = 0.2 * rng.standard_normal(2000)
    m = PolyModel("armax", (1, 1, 1, 1), 1.0, A=[1, -0.9], B=[0, 1.0], C=[1, 0.5])
    y = lfilter([0, 1.0], [1, -0.9], u) + lfilter([1, 0.5], [1, -0.9], e)
    c = compare(m, IOData(y, u, 1.0), initial="zero")
    ysim = lfilter([0, 1.0], [1, -0.9], u)
    assert c["fit_sim_pct"] == pytest.approx(fit_percent(y, ysim), rel=1e-12)
    # true model: one-step errors are the innovations e
    eps = y - c["yhat"][1]
    np.testing.assert_allclose(eps, e, atol=1e-10)
    assert c["fit_1step_pct"] > c["fit_sim_pct"]


def test_compare_estimates_initial_state_integrator():
    """Integrating plant (angle output): validation segment starts away from rest."""
    rng = np.random.default_rng(37)
    N = 3000
    u = rng.standard_normal(N)
    b, a = [0, 0.02, 0.015], np.convolve([1, -1.0], [1, -0.7])
    y = lfilter(b, a, u) + 0.01 * rng.standard_normal(N)
    m = PolyModel("oe", (2, 2, 1), 1.0, B=b, F=a)
    val = IOData(y, u, 1.0)[1500:]
    zero = compare(m, val, initial="zero")
    est = compare(m, val)
    assert zero["fit_sim_pct"] < 50 < 99 < est["fit_sim_pct"]
    assert est["x0"][np.inf].shape == (2,)
    assert resid(m, val).whiteness_passed and not resid(m, val, initial="zero").whiteness_passed
    # k-step prediction with estimated x0 ≈ zero-IC prediction of the full record (x0 fit to noisy y)
    full = m.predict(y, u, 3)[1500:]
    np.testing.assert_allclose(compare(m, val, k=[3])["yhat"][3][50:], full[50:], atol=2e-3)


def test_resid_bounds_and_whiteness():
    N = 4000
    rng = np.random.default_rng(31)
    u = rng.standard_normal(N)
    r = resid_test(rng.standard_normal(N), u, max_lag=25, confidence=0.99)
    z = stats.norm.ppf(0.995)
    assert r.acf_bound == pytest.approx(z / np.sqrt(N), rel=1e-12)
    assert r.acf_bound == pytest.approx(2.58 / np.sqrt(N), rel=2e-3)
    assert r.lags.tolist() == list(range(-25, 26)) and r.acf[25] == pytest.approx(1.0)
    # white input: cross-correlation bound is also ≈ z/√N
    assert r.xcf_bound == pytest.approx(z / np.sqrt(N), rel=0.1)
    assert r.whiteness_passed and r.independence_passed
    ar1 = lfilter([1.0], [1, -0.5], rng.standard_normal(N))
    assert not resid_test(ar1, u).whiteness_passed
    # residual correlated with past input (unmodelled delay-3 dynamics)
    eps = rng.standard_normal(N) + 0.15 * np.r_[np.zeros(3), u[:-3]]
    r2 = resid_test(eps, u)
    assert not r2.independence_passed
    assert abs(r2.xcf[25 + 3]) > r2.xcf_bound


def test_resid_cross_bound_coloured_input():
    """Bound widens by √(Σ ρ_ε ρ_u) when both ε and u are coloured (Ljung eq. 16.66)."""
    N = 5000
    rng = np.random.default_rng(32)
    u = lfilter([1.0], [1, -0.9], rng.standard_normal(N))
    eps = lfilter([1.0], [1, -0.9], rng.standard_normal(N))
    r = resid_test(eps, u)
    P = np.sum(r.acf * (np.correlate(u, u, "full")[N - 26 : N + 25] / (u @ u)))
    assert r.xcf_bound == pytest.approx(2.5758293 * np.sqrt(P) / np.sqrt(N), rel=1e-6)
    assert r.xcf_bound > 2 * r.acf_bound


def test_resid_on_models():
    rng = np.random.default_rng(33)
    N = 3000
    u = rng.standard_normal(N)
    y = lfilter([0, 0.5, 0.3], [1, -1.5, 0.7], u) + 0.1 * rng.standard_normal(N)
    d = IOData(y, u, 1.0)
    good = oe(d, 2, 2, 1)
    assert resid(good, d).whiteness_passed and resid(good, d).independence_passed
    bad = arx(d, 1, 1, 1)
    rb = resid(bad, d)
    assert not rb.whiteness_passed and not rb.independence_passed


def test_aic_matlab_formula():
    rng = np.random.default_rng(34)
    u = rng.standard_normal(1000)
    y = lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + 0.1 * rng.standard_normal(1000)
    d = IOData(y, u, 1.0)
    m = arx(d, 2, 2, 1)
    eps = y - m.predict(y, u, 1)
    V, N, dd = eps @ eps / 1000, 1000, 4
    assert aic(m, d) == pytest.approx(N * np.log(V) + 2 * dd + N * (np.log(2 * np.pi) + 1))
    assert aic(m, d, "naic") == pytest.approx(np.log(V) + 2 * dd / N)
    assert aic(m, d, "bic") == pytest.approx(N * np.log(V) + dd * np.log(N) + N * (np.log(2 * np.pi) + 1))
    assert fpe(m, d) == pytest.approx(V * (1 + dd / N) / (1 - dd / N))


def test_order_scan_picks_true_order():
    rng = np.random.default_rng(35)
    u = rng.standard_normal(3000)
    y = lfilter([0, 0.5, 0.3], [1, -1.5, 0.7], u) + 0.1 * rng.standard_normal(3000)
    est, val = IOData(y, u, 1.0).split(0.6)
    df = order_scan(est, "oe", {"nb": [1, 2, 3], "nf": [1, 2, 3], "nk": [1]}, validation=val)
    assert len(df) == 9 and {"aic", "bic", "fpe", "val_fit_sim_pct"} <= set(df.columns)
    assert int(df.iloc[0]["nf"]) == 2  # AIC may add a B coefficient
    best = df.sort_values("bic").iloc[0]
    assert int(best["nf"]) == 2 and int(best["nb"]) == 2
    best_val = df.sort_values("val_fit_sim_pct").iloc[-1]
    assert int(best_val["nf"]) >= 2
    df2 = order_scan(est, "n4sid", {"nx": [1, 2, 3, 4]})
    assert int(df2.iloc[0]["nx"]) == 2
