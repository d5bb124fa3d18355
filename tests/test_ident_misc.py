"""Delay estimation, d2c, save/load, input design, data handling, spectral estimates."""

import json

import numpy as np
import pytest
from scipy import signal
from scipy.signal import lfilter

from analysis.ident import (
    IOData,
    average_periods,
    bj,
    chirp,
    d2c,
    delayest,
    etfe,
    impulse_estimate,
    load_model,
    mls,
    multisine,
    n4sid,
    prbs,
    save_model,
    spa,
    welch_tf,
    PolyModel,
)


@pytest.mark.parametrize("delay", [0, 3, 12])
def test_delayest(delay):
    rng = np.random.default_rng(40 + delay)
    u = rng.standard_normal(3000)
    y = lfilter(np.r_[np.zeros(delay), 0.6, 0.3], [1, -1.2, 0.4], u) + 0.2 * rng.standard_normal(3000)
    d = IOData(y, u, 0.002)
    assert delayest(d, 2, 2, range(0, 20)) == delay
    assert impulse_estimate(d, n=30).delay == delay


def test_d2c_inverts_zoh():
    wn, z, K, Ts = 30.0, 0.3, 2.0, 0.002
    num, den = [K * wn**2], [1, 2 * z * wn, wn**2]
    Ac, Bc, Cc, Dc = signal.tf2ss(num, den)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((Ac, Bc, Cc, Dc), Ts, "zoh")
    cm = d2c((Ad, Bd, Cd, Dd), Ts=Ts)
    np.testing.assert_allclose(cm.A, Ac, atol=1e-8)
    np.testing.assert_allclose(cm.B, Bc, atol=1e-8)
    # via an identified polynomial model with an extra 3-sample dead time
    nz, dz = signal.ss2tf(Ad, Bd, Cd, Dd)
    m = PolyModel("oe", (2, 2, 4), Ts, B=np.r_[0, 0, 0, nz[0]], F=dz)
    cm2 = d2c(m)
    n2, d2 = cm2.tf_data()
    np.testing.assert_allclose(d2, den, rtol=1e-6)
    np.testing.assert_allclose(np.trim_zeros(np.round(n2, 9), "f"), num, rtol=1e-6)
    assert cm2.input_delay == pytest.approx(3 * Ts)
    with pytest.raises(ValueError):
        d2c((np.array([[-0.5]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]])), Ts=1)


def test_save_load_roundtrip(tmp_path):
    pytest.importorskip("control")
    rng = np.random.default_rng(41)
    u = rng.standard_normal(2000)
    y = lfilter([0, 0.5, 0.3], [1, -1.5, 0.7], u) + lfilter([1.0], [1, -0.8], 0.1 * rng.standard_normal(2000))
    d = IOData(y, u, 0.002)
    for m in (bj(d, 2, 0, 1, 2, 1), n4sid(d, 3)):
        p = save_model(tmp_path / f"{m.structure}.json", m)
        m2 = load_model(p)
        assert type(m2) is type(m) and m2.orders == m.orders and m2.Ts == m.Ts
        assert np.array_equal(m2.simulate(u), m.simulate(u))
        assert np.array_equal(m2.predict(y, u, 1), m.predict(y, u, 1))
        if m.cov is not None:
            assert np.array_equal(m2.cov, m.cov)
        doc = json.loads(p.read_text())
        assert doc["structure"] == m.structure and doc["Ts"] == 0.002
        # usable by python-control
        ss, tf = m2.to_ss(), m2.to_tf()
        zz = np.exp(1j * 10 * 0.002)
        assert complex(ss(zz)) == pytest.approx(complex(m.freqresp([10.0])[0]), rel=1e-8)
        assert complex(tf(zz)) == pytest.approx(complex(m.freqresp([10.0])[0]), rel=1e-6)


@pytest.mark.parametrize("n", list(range(2, 15)))
def test_prbs_maximum_length(n):
    s = mls(n)
    P = 2**n - 1
    assert len(s) == P
    # every non-zero n-bit window occurs exactly once over one (circular) period
    ext = np.r_[s, s[: n - 1]]
    words = {tuple(ext[i : i + n]) for i in range(P)}
    assert len(words) == P and (0,) * n not in words
    assert s.sum() == 2 ** (n - 1)  # balance: one more 1 than 0


def test_prbs_flat_spectrum_and_levels():
    n = 10
    P = 2**n - 1
    u = prbs(n)
    # two-level circular autocorrelation: P at lag 0, -1 elsewhere ⇒ flat |U(k)|² = P + 1
    U2 = np.abs(np.fft.fft(u)) ** 2
    np.testing.assert_allclose(U2[1:], P + 1, rtol=1e-9)
    assert U2[0] == pytest.approx(1.0)
    u2 = prbs(6, clock=3, amplitude=2.5, offset=7.5, n_periods=2)
    assert len(u2) == 2 * 3 * 63 and set(np.unique(u2)) == {5.0, 10.0}
    assert np.array_equal(u2[:189], u2[189:])


def test_chirp_spans_band():
    Ts, f0, f1 = 0.002, 1.0, 40.0
    for method in ("linear", "logarithmic"):
        t, u = chirp(f0, f1, 20.0, Ts, method=method, rest=5.0, repeats=3, offset=7.5)
        assert len(u) == 3 * int(25.0 / Ts)
        sweep = u[: int(20.0 / Ts)] - 7.5
        assert np.all(u[int(20.0 / Ts) : int(25.0 / Ts)] == 7.5)
        # instantaneous frequency (from zero crossings) follows the sweep law f0 → f1
        i = np.nonzero(np.diff(np.signbit(sweep)))[0]
        zc = i + sweep[i] / (sweep[i] - sweep[i + 1])  # sub-sample crossing times
        zc = zc[1:]  # the sweep starts at 0
        tm = (zc[1:] + zc[:-1]) / 2 * Ts
        finst = 1.0 / (2 * np.diff(zc) * Ts)
        T = 20.0
        law = f0 + (f1 - f0) * tm / T if method == "linear" else f0 * (f1 / f0) ** (tm / T)
        assert np.max(np.abs(finst / law - 1)) < 0.02
        assert tm[0] < 1.5 / f0 and tm[-1] > 19.9  # measured from the start to the end
        assert abs(finst.max() / f1 - 1) < 0.02
        f, Pxx = signal.periodogram(sweep, 1 / Ts)
        inband = (f >= f0) & (f <= f1)
        assert Pxx[inband].sum() / Pxx.sum() > 0.95


def test_multisine_spectrum():
    t, u = multisine([2.0, 5.0, 11.0], 2.0, 0.001)
    U = np.abs(np.fft.rfft(u))
    f = np.fft.rfftfreq(len(u), 0.001)
    top = set(np.round(f[np.argsort(U)[-3:]], 6))
    assert top == {2.0, 5.0, 11.0}


def test_data_resample_and_split():
    Ts = 0.001
    t = np.arange(20000) * Ts
    u = np.sin(2 * np.pi * 5 * t) + np.sin(2 * np.pi * 400 * t)  # 400 Hz aliases at 500 Hz
    d = IOData(u.copy(), u, Ts)
    r = d.resample(500.0)
    assert r.Ts == pytest.approx(0.002) and r.N == 10000
    mid = slice(500, 9500)
    # 5 Hz kept, 400 Hz (above new Nyquist 250 Hz) removed by the anti-alias filter
    np.testing.assert_allclose(r.u1[mid], np.sin(2 * np.pi * 5 * r.t[mid]), atol=2e-3)
    dd = d.decimate(2)
    np.testing.assert_allclose(dd.u1[mid], np.sin(2 * np.pi * 5 * dd.t[mid]), atol=2e-2)
    e, v = IOData(np.arange(10.0) + 3, np.ones(10), 1.0).detrend("linear").split(0.7)
    assert e.N == 7 and v.N == 3 and np.allclose(e.y, 0)


def test_average_periods():
    rng = np.random.default_rng(42)
    base = np.sin(np.linspace(0, 2 * np.pi, 100))
    y = np.tile(base, 10) + 0.1 * rng.standard_normal(1000)
    d = average_periods(IOData(y, np.tile(base, 10), 0.002), 100, discard=2)
    assert d.N == 100
    assert np.std(d.y1 - base) < 0.1 / np.sqrt(8) * 1.5


def test_spectral_estimates_match_true_G():
    rng = np.random.default_rng(43)
    N = 20000
    u = rng.standard_normal(N)
    b, a = [0, 0.4, 0.2], [1, -1.2, 0.5]
    y = lfilter(b, a, u) + 0.05 * rng.standard_normal(N)
    d = IOData(y, u, 0.002)
    true = lambda w: np.polyval(b[::-1], np.exp(-1j * w * 0.002)) / np.polyval(a[::-1], np.exp(-1j * w * 0.002))
    for fe in (spa(d, M=100), welch_tf(d, nperseg=512), etfe(d, smooth=20)):
        sel = (fe.w > 10) & (fe.w < 1000)
        err = np.abs(fe.G[sel] - true(fe.w[sel])) / np.abs(true(fe.w[sel]))
        assert np.median(err) < 0.05
        assert np.median(fe.coherence[sel]) > 0.9


def test_a_model_with_an_undetermined_parameter_is_saved_and_read_back(tmp_path):
    """A covariance with NaN (a parameter the data did not determine) is JSON null on disk, NaN again."""
    cov = np.array([[1e-4, np.nan], [np.nan, np.inf]])
    m = PolyModel("oe", (1, 1, 1), 0.002, B=[0, 0.5], F=[1, -0.9], cov=cov, noise_variance=np.float64(np.nan))
    m2 = load_model(save_model(tmp_path / "m.json", m))
    assert m2.cov[0, 0] == 1e-4 and np.isnan(m2.cov[0, 1]) and np.isnan(m2.cov[1, 1])
    assert json.loads((tmp_path / "m.json").read_text())["cov"][0][1] is None


def test_stabilize_mirrors_roots_into_the_circle_it_is_given():
    from benchctl.models.polynomial import stabilize

    assert stabilize(np.array([1.0, -2.0])).tolist() == [1.0, -0.5]
    r = np.roots(stabilize(np.array([1.0, -0.95]), radius=0.9))
    assert np.all(np.abs(r) <= 0.9 + 1e-12)
