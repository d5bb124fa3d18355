"""Compare analysis.ident with Python peers (SIPPY ``sippy-unipi``, ``nfoursid``).

A script, not a test: prints parameter estimates, validation fit % and
eigenvalues for the same simulated data sets.  Peers are optional; a missing
one is reported and skipped.

    PYTHONPATH=. python benchmarks/ident_vs_peers.py

Order conventions: SIPPY's delay ``theta`` puts the first B coefficient at
``q^-(theta+1)``, i.e. ``theta = nk - 1`` (checked empirically with sippy-unipi
1.0.1).  SIPPY order vectors: ARX ``[na, nb, theta]``, ARMAX
``[na, nb, nc, theta]``, OE ``[nb, nf, theta]``, BJ ``[nb, nc, nd, nf, theta]``.
SIPPY's θ printed here holds only the G parameters (its noise polynomials are
not compared); polynomial fits use zero initial state for both libraries.
"""

from __future__ import annotations

import contextlib
import io
import time
import warnings

import numpy as np
from scipy.signal import lfilter

from analysis.ident import IOData, armax, arx, bj, compare, fit_percent, n4sid, oe

warnings.filterwarnings("ignore")

try:
    from sippy_unipi import system_identification as sippy_id
except Exception as exc:  # pragma: no cover - optional
    sippy_id = None
    print(f"sippy-unipi not available: {exc}")
try:
    import pandas as pd
    from nfoursid.nfoursid import NFourSID
except Exception as exc:  # pragma: no cover - optional
    NFourSID = None
    print(f"nfoursid not available: {exc}")


def _quiet(fn, *a, **k):
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*a, **k)


def _sippy_G(model):
    """SIPPY's ``G`` (python-control tf, descending z) → equal-length q^-1 arrays."""
    num = np.atleast_1d(np.asarray(model.G.num[0][0], dtype=float))
    den = np.atleast_1d(np.asarray(model.G.den[0][0], dtype=float))
    n = max(len(num), len(den))
    return np.r_[np.zeros(n - len(num)), num], np.r_[den, np.zeros(n - len(den))]


def _row(name, theta, fit, dt):
    print(f"  {name:<14s} fit_val={fit:7.3f}%  t={dt * 1e3:7.1f} ms  θ={np.round(theta, 4).tolist()}")


def make(seed, b, f, noise_num, noise_den, sigma, N=4000, a=None):
    rng = np.random.default_rng(seed)
    u = np.sign(rng.standard_normal(N))
    e = sigma * rng.standard_normal(N)
    den_g = f if a is None else np.convolve(a, f)
    y = lfilter(b, den_g, u) + lfilter(noise_num, noise_den if a is None else np.convolve(a, noise_den), e)
    return IOData(y, u, 0.002).split(0.7)


def poly_case(title, structure, orders, est, val, truth, sippy_kw):
    print(f"\n== {title}: {structure.upper()}{tuple(orders)}  true θ={truth}")
    fn = {"arx": arx, "armax": armax, "oe": oe, "bj": bj}[structure]
    t0 = time.perf_counter()
    m = fn(est, *orders)
    dt = time.perf_counter() - t0
    # zero initial state, as lfilter on the SIPPY transfer function below
    _row("analysis.ident", m.theta(), compare(m, val, initial="zero")["fit_sim_pct"], dt)
    print(f"  {'':<14s} std={np.round(np.sqrt(np.diag(m.cov)), 4).tolist()}")
    if sippy_id is not None:
        t0 = time.perf_counter()
        try:
            sm = _quiet(sippy_id, est.y1, est.u1, structure.upper(), tsample=est.Ts, **sippy_kw)
            dt = time.perf_counter() - t0
            num, den = _sippy_G(sm)
            fit = fit_percent(val.y1, lfilter(num, den, val.u1))
            bs = num[np.nonzero(num)[0][0] :][: orders[0] if structure in ("oe", "bj") else orders[1]]
            th_s = np.r_[bs, den[1:]] if structure in ("oe", "bj") else np.r_[den[1:], bs]
            _row("sippy-unipi", th_s, fit, dt)  # G parameters only
            print(f"  {'':<14s} sippy G: num={np.round(num, 4).tolist()} den={np.round(den, 4).tolist()}")
        except Exception as exc:  # pragma: no cover
            print(f"  sippy-unipi failed: {exc!r}")


def ss_case():
    poles = np.array([0.95, 0.7 + 0.4j, 0.7 - 0.4j])
    den = np.real(np.poly(poles))
    rng = np.random.default_rng(7)
    N = 5000
    u = np.sign(rng.standard_normal(N))
    y = lfilter([0, 0.2, -0.1, 0.05], den, u) + lfilter([1, 0.3], [1, -0.8], 0.02 * rng.standard_normal(N))
    est, val = IOData(y, u, 0.002).split(0.7)
    srt = lambda p: np.array(sorted(np.asarray(p), key=lambda z: (round(z.real, 6), z.imag)))
    print(f"\n== n4sid, 3rd-order plant + coloured noise; true poles {np.round(srt(poles), 4).tolist()}")
    t0 = time.perf_counter()
    m = n4sid(est, 3)
    dt = time.perf_counter() - t0
    print(
        f"  analysis.ident  eig={np.round(srt(m.pole()), 4).tolist()}  "
        f"fit_val={compare(m, val)['fit_sim_pct']:.3f}%  t={dt * 1e3:.1f} ms"
    )
    if sippy_id is not None:
        for meth in ("N4SID", "MOESP", "CVA"):
            t0 = time.perf_counter()
            sm = _quiet(sippy_id, est.y1, est.u1, meth, SS_fixed_order=3, tsample=est.Ts)
            dt = time.perf_counter() - t0
            from analysis.ident import SSModel

            pm = SSModel(sm.A, sm.B, sm.C, sm.D, Ts=est.Ts)
            print(
                f"  sippy {meth:<8s} eig={np.round(srt(np.linalg.eigvals(sm.A)), 4).tolist()}  "
                f"fit_val={compare(pm, val)['fit_sim_pct']:.3f}%  t={dt * 1e3:.1f} ms"
            )
    if NFourSID is not None:
        df = pd.DataFrame({"u": est.u1, "y": est.y1})
        t0 = time.perf_counter()
        nf = NFourSID(df, output_columns=["y"], input_columns=["u"], num_block_rows=10)
        nf.subspace_identification()
        ssm, _ = nf.system_identification(rank=3)
        dt = time.perf_counter() - t0
        from analysis.ident import SSModel

        pm = SSModel(ssm.a, ssm.b, ssm.c, ssm.d, Ts=est.Ts)
        print(
            f"  nfoursid        eig={np.round(srt(np.linalg.eigvals(ssm.a)), 4).tolist()}  "
            f"fit_val={compare(pm, val)['fit_sim_pct']:.3f}%  t={dt * 1e3:.1f} ms"
        )


def main():
    b, f = [0, 0.5, 0.3], [1, -1.5, 0.7]
    est, val = make(1, b, [1.0], [1.0], [1.0], 0.3, a=f)
    poly_case("ARX system", "arx", (2, 2, 1), est, val, [-1.5, 0.7, 0.5, 0.3], dict(ARX_orders=[2, 2, 0]))
    est, val = make(2, b, [1.0], [1, 0.6, 0.2], [1.0], 0.3, a=f)
    poly_case(
        "ARMAX system",
        "armax",
        (2, 2, 2, 1),
        est,
        val,
        [-1.5, 0.7, 0.5, 0.3, 0.6, 0.2],
        dict(ARMAX_orders=[2, 2, 2, 0]),
    )
    est, val = make(3, b, f, [1.0], [1, -0.8], 0.2)
    poly_case("OE, coloured noise", "oe", (2, 2, 1), est, val, [0.5, 0.3, -1.5, 0.7], dict(OE_orders=[2, 2, 0]))
    est, val = make(4, b, f, [1, 0.5], [1, -0.85], 0.2)
    poly_case(
        "BJ system", "bj", (2, 1, 1, 2, 1), est, val, [0.5, 0.3, 0.5, -0.85, -1.5, 0.7], dict(BJ_orders=[2, 1, 1, 2, 0])
    )
    ss_case()


if __name__ == "__main__":
    main()
