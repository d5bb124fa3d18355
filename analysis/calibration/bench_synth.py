"""Synthetic full-bench runs for the tests and the benchmark: open-loop valve sequences through the
simulator backend (``SimBackend.run_open_loop``: primed start, pressure-sensor noise, encoder
quantisation, the ``transport_delay`` effect applied to the commands) with library effects switched on.

Excitation: a random staircase of exhaust commands ``u_prop`` in 5.2–5.8 V (0–350 rad/s free-running; faster shafts cost sub-steps) (dwell 60–250 ms,
a closed-valve dwell now and then so the shaft stops and restarts) with a direction reversal
every 2–5 s; 0.7 m tubes.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from analysis.calibration.synth import SynthRun
from benchctl.protocol.common import BenchConfig


U_LO, U_HI = 5.2, 5.8


def bench_inputs(seed: int, duration_s: float) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * 1000))
    u = np.full(n, 5.0)
    d = np.ones(n)
    k = 100
    while k < n:
        L = int(rng.integers(60, 250))
        u[k:k + L] = 5.0 if rng.random() < 0.15 else rng.uniform(U_LO, U_HI)
        k += L
    k, s = 0, 1.0
    while k < n:
        L = int(rng.integers(2000, 5000))
        d[k:k + L] = s
        s = -s
        k += L
    return {"dir": d, "u_prop": u, "brake": np.zeros(n)}


class _Sink:
    def __init__(self):
        self.parts = []

    def samples(self, trial, s, t_offset_s=0.0):
        df = pd.DataFrame(s)
        df["t"] = df["t"] + t_offset_s
        df["trial"] = trial
        self.parts.append(df)

    def event(self, *a, **k):
        pass


def bench_run(effects: dict | None = None, seed: int = 3, duration_s: float = 24.0, tube_m: float = 0.7,
              supply_bar: float = 4.0) -> SynthRun:
    """An open-loop bench record with ``effects`` on (a ``RunData``-like object)."""
    from benchctl.backends.sim import SimBackend
    from benchctl.plan import OpenLoopSequence

    cfg = BenchConfig(supply_bar=supply_bar, tubes={"inlet_a_m": tube_m, "inlet_b_m": tube_m, "exhaust_m": tube_m},
                      effects=effects or {})
    setup = cfg.to_setup()
    be = SimBackend(workers=1)
    be.configure(setup)
    sink = _Sink()
    inp = bench_inputs(seed, duration_s)
    be.run_open_loop(OpenLoopSequence("calibration excitation", inp, phi0_rad=0.3 * seed, seed=seed,
                                      dir0=int(inp["dir"][0])), sink, lambda *_: None)
    df = pd.concat(sink.parts, ignore_index=True)
    keep = ["trial", "t", "phi", "dir", "u_prop", "brake", "p_a", "p_b", "p_exhaust", "p_supply"]
    manifest = {"run_id": f"synth-bench-{seed}", "status": "complete", "backend": "sim",
                "protocol": {"experiment": "open_loop", "bench": cfg.model_dump(mode="json")}}
    return SynthRun(Path("."), manifest, df[keep])
