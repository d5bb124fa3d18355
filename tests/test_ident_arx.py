"""ARX estimator equals plain least squares; predictor/representation consistency."""

import numpy as np
import pytest
from scipy.signal import lfilter

from analysis.ident import IOData, PolyModel, arx


def _data(seed=0, N=1500):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(N)
    e = 0.2 * rng.standard_normal(N)
    y = lfilter([0, 0, 0.8, -0.3], [1, -1.3, 0.6], u) + lfilter([1, 0.4], [1, -0.5], e)
    return y, u


@pytest.mark.parametrize("na,nb,nk", [(2, 2, 2), (3, 1, 1), (0, 4, 0), (4, 3, 5), (1, 0, 1)])
def test_arx_equals_lstsq(na, nb, nk):
    y, u = _data()
    N = len(y)
    t0 = max(na, nk + nb - 1, 0)
    rows = []
    for t in range(t0, N):
        rows.append([-y[t - i] for i in range(1, na + 1)] + [u[t - nk - j] for j in range(nb)])
    Phi = np.array(rows).reshape(N - t0, na + nb)
    theta_ref = np.linalg.lstsq(Phi, y[t0:], rcond=None)[0]
    m = arx(IOData(y, u, 0.002), na, nb, nk)
    np.testing.assert_allclose(m.theta(), theta_ref, rtol=1e-10, atol=1e-13)
    # MATLAB layout: B has nk leading zeros
    assert len(m.B) == nk + nb and np.all(m.B[:nk] == 0)
    assert m.A[0] == 1.0 and len(m.A) == na + 1
    # covariance sigma^2 (Phi'Phi)^-1 and noise variance with d.o.f. correction
    r = y[t0:] - Phi @ theta_ref
    s2 = r @ r / (len(r) - na - nb)
    assert m.noise_variance == pytest.approx(s2, rel=1e-10)
    if na + nb:
        np.testing.assert_allclose(m.cov, s2 * np.linalg.inv(Phi.T @ Phi), rtol=1e-8)
    assert m.orders == (na, nb, nk)


def test_noise_free_arx_exact():
    rng = np.random.default_rng(3)
    u = rng.standard_normal(400)
    y = lfilter([0, 0.5, 0.25], [1, -0.9, 0.2], u)
    m = arx(IOData(y, u, 1.0), 2, 2, 1)
    np.testing.assert_allclose(m.A, [1, -0.9, 0.2], atol=1e-10)
    np.testing.assert_allclose(m.B, [0, 0.5, 0.25], atol=1e-10)


def test_predictor_poly_equals_state_space():
    """k-step predictor: polynomial formula vs innovations state space."""
    from benchctl.models.lti import ss_predict

    m = PolyModel("bj", (2, 1, 1, 2, 1), 1.0, B=[0, 0.5, 0.2], C=[1, 0.5], D=[1, -0.7], F=[1, -1.2, 0.5])
    rng = np.random.default_rng(1)
    u, y = rng.standard_normal(300), rng.standard_normal(300)
    A, B, C, D, K = m.ss_data()
    for k in (1, 2, 5):
        np.testing.assert_allclose(m.predict(y, u, k), ss_predict(A, B, C, D, K, y, u, k)[:, 0], atol=1e-9)
    np.testing.assert_allclose(m.simulate(u), lfilter([0, 0.5, 0.2], [1, -1.2, 0.5], u), atol=1e-12)
    # large k tends to simulation
    np.testing.assert_allclose(m.predict(y, u, 200)[250:], m.simulate(u)[250:], atol=1e-6)
    # one-step error equals D/C (y - B/F u) (A = 1)
    eps = lfilter([1, -0.7], [1, 0.5], y - m.simulate(u))
    np.testing.assert_allclose(m.residuals(y, u), eps, atol=1e-10)


def test_freqresp_and_tf():
    pytest.importorskip("control")
    m = PolyModel("oe", (2, 2, 1), 0.01, B=[0, 0.5, 0.2], F=[1, -1.2, 0.5])
    w = np.array([0.5, 5.0, 50.0])
    G = m.freqresp(w)
    Gtf = np.array([complex(m.to_tf()(np.exp(1j * wi * 0.01))) for wi in w])
    Gss = np.array([complex(m.to_ss()(np.exp(1j * wi * 0.01))) for wi in w])
    np.testing.assert_allclose(G, Gtf, rtol=1e-10)
    np.testing.assert_allclose(G, Gss, rtol=1e-10)
    np.testing.assert_allclose(np.sort_complex(m.pole()), np.sort_complex(np.roots([1, -1.2, 0.5])), rtol=1e-12)
