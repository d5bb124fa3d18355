"""n4sid recovers system eigenvalues; Kalman gain whitens coloured noise."""

import numpy as np
import pytest
from scipy.signal import lfilter

from analysis.ident import IOData, n4sid, resid, compare


def _sorted(p):
    return np.array(sorted(p, key=lambda z: (round(z.real, 6), z.imag)))


@pytest.mark.parametrize("weighting", ["moesp", "n4sid"])
def test_n4sid_second_order(weighting):
    rng = np.random.default_rng(20)
    N = 4000
    u = rng.standard_normal(N)
    y = lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + 0.1 * rng.standard_normal(N)
    m = n4sid(IOData(y, u, 0.002), 2, weighting=weighting)
    true = np.roots([1, -1.5, 0.7])
    np.testing.assert_allclose(_sorted(np.linalg.eigvals(m.A)), _sorted(true), atol=0.01)
    assert compare(m, IOData(y, u, 0.002))["fit_sim_pct"] > 95


def test_n4sid_third_order_coloured_noise():
    rng = np.random.default_rng(21)
    N = 6000
    poles = [0.9, 0.6 + 0.5j, 0.6 - 0.5j]
    den = np.real(np.poly(poles))
    u = rng.standard_normal(N)
    e = 0.1 * rng.standard_normal(N)
    y = lfilter([0, 0.3, 0.2, 0.1], den, u) + lfilter([1, 0.3], [1, -0.8], e)
    m = n4sid(IOData(y, u, 0.002), 4)  # 3 plant states + 1 noise state
    ev = np.linalg.eigvals(m.A)
    for p in poles:
        assert np.min(np.abs(ev - p)) < 0.03, (p, ev)
    # with the identified Kalman gain the one-step residual is white
    r = resid(m, IOData(y, u, 0.002))
    assert r.whiteness_passed and r.independence_passed
    sv = np.array(m.report["singular_values"])
    assert sv[3] / sv[4] > 3  # order gap after 4 states (3 plant + 1 noise)


def test_n4sid_third_order_eigs_nx3():
    rng = np.random.default_rng(22)
    N = 5000
    poles = [0.95, 0.7 + 0.4j, 0.7 - 0.4j]
    den = np.real(np.poly(poles))
    u = np.sign(rng.standard_normal(N))
    y = lfilter([0, 0.2, -0.1, 0.05], den, u) + 0.02 * rng.standard_normal(N)
    m = n4sid(IOData(y, u, 1.0), 3)
    np.testing.assert_allclose(_sorted(m.pole()), _sorted(np.array(poles)), atol=0.01)
