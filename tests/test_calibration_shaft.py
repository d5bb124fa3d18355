"""The shaft driven by measured port pressures (analysis.calibration.shaft) against the compiled kernel:
fed with the kernel's own (noise-free) port pressures and angle, the sealed chambers follow the kernel's
and the shaft follows the kernel's shaft; break-away timing in slow creep is the one sensitive part."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.calibration import shaft as sh
from analysis.calibration.bench_synth import bench_inputs
from benchctl.backends.sim import Priming, prime, priming_pressure
from benchctl.protocol.common import BenchConfig
from benchctl.sim import Simulator
from benchctl.sim import model as _m
from benchctl.sim.model import SimParams

Q = 2 * math.pi / 2000


@pytest.fixture(scope="module")
def kernel_record():
    """10 s of the calibration excitation through the kernel: true angle, port-node pressures, states."""
    cfg = BenchConfig(supply_bar=4.0, tubes={"inlet_a_m": 0.7, "inlet_b_m": 0.7, "exhaust_m": 0.7})
    setup = cfg.to_setup()
    inp = bench_inputs(3, 10.0)
    sim = Simulator(setup, 1, SimParams())
    d0 = np.array([int(inp["dir"][0])])
    sim.reset(np.array([0.9]), p_init=priming_pressure(setup, Priming()), dir0=d0)
    prime(sim, d0)
    n = len(inp["dir"])
    X = np.empty((n + 1, sim.X.shape[1]))
    X[0] = sim.X[0]
    for k in range(n):
        sim.step(np.array([inp["dir"][k]]), np.array([inp["u_prop"][k]]), np.array([0.0]))
        X[k + 1] = sim.X[0]
    pm = np.ascontiguousarray(X[:, [_m.S_ND_P, _m.S_ND_P + 1, _m.S_ND_P + 2]])
    return {"X": X, "pm": pm, "phi": X[:, _m.S_PHI].copy(), "P": sim.P.copy(), "G": sim.G}


def test_sealed_chamber_pressure_follows_the_kernel_along_the_true_angle_in_slow_motion(kernel_record):
    X, pm, phi, P, G = (kernel_record[k] for k in ("X", "pm", "phi", "P", "G"))
    V = np.empty(5)
    dV = np.empty(5)
    port = np.empty(5, np.int64)
    Vn = np.empty(5)
    dVn = np.empty(5)
    portn = np.empty(5, np.int64)
    ps = X[1000, _m.S_CH_P : _m.S_CH_P + 5].copy()
    _m.chamber_geometry(phi[1000], P[0], G, V, dV, port)
    pp = np.empty(3)
    errs = []
    # slow: below OMEGA_MAX over the last 200 ms (a chamber's whole sealed passage), where the shaft model is used
    slow = np.zeros(len(phi), bool)
    slow[200:] = [np.max(np.abs(np.diff(phi[j - 200 : j + 1]))) < sh.OMEGA_MAX * 1e-3 for j in range(200, len(phi))]
    for j in range(1000, 9000):
        for i in range(20):
            fr = (i + 1.0) / 20
            pp[:] = pm[j] + fr * (pm[j + 1] - pm[j])
            sh._chambers_step(phi[j] + fr * (phi[j + 1] - phi[j]), P[0], G, V, dV, port, Vn, dVn, portn, ps, pp, 5e-5)
        for k in range(5):
            if port[k] < 0 and X[j + 1, _m.S_CH_O + k] < 0 and slow[j + 1]:
                errs.append(abs(ps[k] - X[j + 1, _m.S_CH_P + k]))
    # the kernel's port-node pressure within a millisecond is interpolated linearly here: where a
    # chamber is sealed in the millisecond a port pressure jumps, its start is off (up to 0.1 bar at
    # 40-50 rad/s); measured: median 7 Pa, 90 % below 200 Pa over 3834 sealed-chamber samples
    assert len(errs) > 1000
    assert np.median(errs) < 50.0
    assert np.percentile(errs, 90) < 500.0


def test_shaft_driven_by_the_kernels_pressures_follows_the_kernels_shaft(kernel_record):
    pm, phi, P, G = (kernel_record[k] for k in ("pm", "phi", "P", "G"))
    n = len(phi)
    enc = np.floor(phi / Q) * Q
    st, ln, sd = sh.shaft_windows(enc, np.zeros(n, np.int64), np.full(n, n, np.int64), Q, 300)
    assert len(st) >= 5
    out = np.full((1, n), np.nan)
    sh.simulate_shaft(P, G, pm, phi, st, ln, sd, sh.BURN_MS, 20, out, np.ones((1, len(st))))
    rms = np.array(
        [np.sqrt(np.mean((out[0, a + 1 : a + L + 1] - phi[a + 1 : a + L + 1]) ** 2)) for a, L in zip(st, ln)]
    )
    # most windows to a fraction of an encoder count; a break-away in slow creep may come a few ms
    # early or late (the pressure between samples), which shows as degrees in that window
    assert np.median(np.degrees(rms)) < 0.3
    assert np.mean(np.degrees(rms) < 1.0) >= 0.6


def test_windows_start_at_rest_and_stay_slow(kernel_record):
    phi = kernel_record["phi"]
    n = len(phi)
    enc = np.floor(phi / Q) * Q
    st, ln, _ = sh.shaft_windows(enc, np.zeros(n, np.int64), np.full(n, n, np.int64), Q, 300)
    for a, L in zip(st, ln):
        assert np.ptp(enc[a - sh.REST_MS + 1 : a + 1]) == 0.0  # still before the start
        seg = enc[a : a + L + 1]
        assert np.max(np.abs(seg[10:] - seg[:-10])) <= sh.OMEGA_MAX * 10e-3 + 1e-12  # never fast
    assert np.all(st[1:] >= st[:-1] + ln[:-1])  # no overlap


def test_wrong_friction_shows_in_the_shaft_error(kernel_record):
    """The sub-model is sensitive to what it is for: twice the motor's dry friction changes the predicted
    break-aways and stops by far more than the nominal error."""
    pm, phi, P, G = (kernel_record[k] for k in ("pm", "phi", "P", "G"))
    n = len(phi)
    enc = np.floor(phi / Q) * Q
    st, ln, sd = sh.shaft_windows(enc, np.zeros(n, np.int64), np.full(n, n, np.int64), Q, 300)
    P2 = np.vstack([P, P])
    P2[1, _m.P_F_MOTOR] *= 2.0
    out = np.full((2, n), np.nan)
    sh.simulate_shaft(P2, G, pm, phi, st, ln, sd, sh.BURN_MS, 20, out, np.ones((2, len(st))))
    e = out - phi
    med = np.nanmedian(np.abs(e), axis=1)
    assert med[1] > 5 * med[0]
