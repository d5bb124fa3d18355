"""Synthetic full-bench runs for the tests and the benchmark: open-loop valve sequences through the
simulator backend (``SimBackend.run_open_loop``: primed start, pressure-sensor noise, encoder
quantisation, the ``transport_delay`` effect applied to the commands) with library effects switched on.

Excitation (an identification experiment for the pneumatics *and* the friction): phases of about
1.2–2.2 s alternate between

* a random staircase of exhaust commands ``u_prop`` in 5.2–5.8 V (70–350 rad/s free running; faster
  shafts cost sub-steps; dwell 60–250 ms, a closed-valve dwell now and then), which shows the valves,
  tubes, leakage and supply, and
* two slow moves, one each way: the exhaust valve closed for 150–300 ms (the shaft stops and the
  pressures settle; the direction is reversed as the valve closes before the second move, and with
  probability 1/2 before the first), then ``u_prop`` ramped from 5 V through
  break-away to 5.03–5.12 V over 0.3–0.7 s and held for 0.2–0.6 s (stick–slip, a few vane pitches
  at a time), which shows the break-away torque, the rest positions within a vane pitch and the play
  at reversals.

0.7 m tubes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from analysis.calibration.synth import SynthRun
from benchctl.protocol.common import BenchConfig


U_LO, U_HI = 5.2, 5.8
#: top of the slow ramps [V]: at 4 bar and 0.7 m tubes the shaft breaks away near 5.03 V and creeps
#: in stick–slip up to about 5.1 V (≈ 15–30 rad/s mean)
U_SLOW = (5.03, 5.12)


def bench_inputs(seed: int, duration_s: float) -> dict[str, np.ndarray]:
    """Valve commands ``dir``, ``u_prop``, ``brake`` (1 ms samples) of the excitation described above.

    Parameters
    ----------
    seed : int
        Seed of the random generator (phase lengths, levels, directions).
    duration_s : float
        Length of the sequence, in s.

    Returns
    -------
    dict of str to numpy.ndarray
        ``dir`` (direction command, +1 or -1), ``u_prop`` (exhaust valve command, in V; 5 V closed) and
        ``brake`` (all 0), each of ``round(duration_s * 1000)`` samples.
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * 1000))
    u = np.full(n + 5000, 5.0)
    d = np.ones(n + 5000)
    k, s, phase = 100, 1.0, 0
    while k < n:
        if phase % 2 == 0:  # fast staircase
            end = k + int(rng.integers(1200, 2200))
            while k < end:
                L = int(rng.integers(60, 250))
                u[k : k + L] = 5.0 if rng.random() < 0.15 else rng.uniform(U_LO, U_HI)
                d[k : k + L] = s
                k += L
        else:  # two slow moves from rest
            for m in range(2):
                # the pair turns both ways (the second reverses): a load torque and a friction excess are
                # told apart only by moves in both directions
                if rng.random() < 0.5 or m == 1:
                    s = -s
                L0, Lr, Lh = int(rng.integers(150, 300)), int(rng.integers(300, 700)), int(rng.integers(200, 600))
                top = rng.uniform(*U_SLOW)
                d[k : k + L0 + Lr + Lh] = s
                u[k : k + L0] = 5.0
                u[k + L0 : k + L0 + Lr] = np.linspace(5.0, top, Lr)
                u[k + L0 + Lr : k + L0 + Lr + Lh] = top
                k += L0 + Lr + Lh
            if rng.random() < 0.5:
                s = -s
        phase += 1
    return {"dir": d[:n], "u_prop": u[:n], "brake": np.zeros(n)}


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


def bench_run(
    effects: dict | None = None,
    seed: int = 3,
    duration_s: float = 24.0,
    tube_m: float = 0.7,
    supply_bar: float = 4.0,
    inputs: dict | None = None,
) -> SynthRun:
    """An open-loop bench record with ``effects`` on (a ``RunData``-like object); ``inputs`` replaces
    the excitation (:func:`bench_inputs`) with given command arrays.

    Parameters
    ----------
    effects : dict, optional
        Simulator library effects switched on: effect name to its parameter dict (``{}`` for the library
        defaults), as in ``BenchConfig.effects``. None: no effects (the thesis model).
    seed : int, optional
        Seed of the excitation and of the sensor noise; also sets the initial angle, ``0.3 * seed`` rad.
    duration_s : float, optional
        Length of the record, in s (ignored with ``inputs``).
    tube_m : float, optional
        Length of each of the three tubes (inlet A, inlet B, exhaust), in m.
    supply_bar : float, optional
        Supply pressure, in bar (gauge).
    inputs : dict of str to numpy.ndarray, optional
        Command arrays ``dir``, ``u_prop`` [V], ``brake`` at 1 ms samples that replace the excitation;
        None generates it with :func:`bench_inputs`.

    Returns
    -------
    SynthRun
        One trial: samples ``trial``, ``t`` [s], ``phi`` [rad], ``dir``, ``u_prop`` [V], ``brake``, ``p_a``,
        ``p_b``, ``p_exhaust``, ``p_supply`` [Pa, absolute], and a manifest of an open-loop run whose
        protocol holds the bench set-up.
    """
    from benchctl.backends.sim import SimBackend
    from benchctl.plan import OpenLoopSequence

    cfg = BenchConfig(
        supply_bar=supply_bar,
        tubes={"inlet_a_m": tube_m, "inlet_b_m": tube_m, "exhaust_m": tube_m},
        effects=effects or {},
    )
    setup = cfg.to_setup()
    be = SimBackend(workers=1)
    be.configure(setup)
    sink = _Sink()
    inp = inputs if inputs is not None else bench_inputs(seed, duration_s)
    be.run_open_loop(
        OpenLoopSequence("calibration excitation", inp, phi0_rad=0.3 * seed, seed=seed, dir0=int(inp["dir"][0])),
        sink,
        lambda *_: None,
    )
    df = pd.concat(sink.parts, ignore_index=True)
    keep = ["trial", "t", "phi", "dir", "u_prop", "brake", "p_a", "p_b", "p_exhaust", "p_supply"]
    manifest = {
        "run_id": f"synth-bench-{seed}",
        "status": "complete",
        "backend": "sim",
        "protocol": {"experiment": "open_loop", "bench": cfg.model_dump(mode="json")},
    }
    return SynthRun(Path("."), manifest, df[keep])
