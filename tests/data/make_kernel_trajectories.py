"""Write ``kernel_trajectories.npz``: the compiled kernel's outputs on three fixed command sequences.

``tests/test_kernel_trajectories.py`` asserts that the kernel reproduces them bit for bit, so that a
refactoring of the kernel (stages, slots, the effects' terms) is seen to change nothing. Run this
script only when a change of the physics is intended, and say so in the commit.

Usage: ``python tests/data/make_kernel_trajectories.py``
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchctl.plan import BenchSetup
from benchctl.sim import Simulator
from benchctl.sim.gas import P_ATM

OUT = Path(__file__).with_name("kernel_trajectories.npz")
KEYS = ("phi_true", "omega", "p_a", "p_b", "p_exhaust", "p_a_valve", "p_b_valve", "p_exhaust_valve")
#: every effect that acts on the kernel at a size that shows, so that each effect's slots are exercised
EFFECTS = {
    "torque_offset": {},
    "coulomb_friction": {},
    "stribeck_friction": {},
    "torque_ripple": {},
    "valve_deadband": {},
    "vane_leakage": {},
    "supply_droop": {},
    "backlash": {},
}


def cases() -> dict[str, tuple[BenchSetup, np.ndarray, np.ndarray, np.ndarray, float]]:
    """name -> (set-up, dir, u_prop, brake per 1 ms step, initial pressure [Pa]): a run-up from vented
    lines and a reversal with the exhaust closed on 0.7 m tubes, a throttled move with a brake stop on
    5 m tubes from primed lines, the same with the effects on."""
    ps = 4.0e5 + P_ATM
    short = BenchSetup(ps, 0.7, 0.7, 0.7, 2.5e-3, 7.32e-3, 5.37e-3)
    long_ = BenchSetup(ps, 5.0, 5.0, 5.0, 2.5e-3, 7.32e-3, 5.37e-3)
    fx = BenchSetup(ps, 5.0, 5.0, 5.0, 2.5e-3, 7.32e-3, 5.37e-3, effects=EFFECTS)
    n = 400
    d1 = np.r_[np.ones(200), -np.ones(200)]
    u1 = np.full(n, 5.0)
    d2 = np.r_[np.ones(150), np.zeros(100), -np.ones(150)]
    u2 = np.r_[np.full(30, 5.0), np.full(n - 30, 6.5)]
    b2 = np.r_[np.zeros(150), np.ones(100), np.zeros(150)]
    return {
        "closed_0.7m": (short, d1, u1, np.zeros(n), P_ATM),
        "throttled_5m": (long_, d2, u2, b2, ps),
        "effects_5m": (fx, d2, u2, b2, ps),
    }


def run(setup, dirs, us, brake, p_init) -> dict[str, np.ndarray]:
    sim = Simulator(setup, 1)
    sim.reset(np.array([0.3]), p_init, np.array([1]))
    out = [sim.step(np.array([dirs[i]]), np.array([us[i]]), brake=np.array([brake[i]])) for i in range(len(us))]
    return {k: np.array([o[k][0] for o in out]) for k in KEYS if k in out[0]}


def main() -> None:
    arrays = {}
    for name, args in cases().items():
        for k, v in run(*args).items():
            arrays[f"{name}/{k}"] = v
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size / 1e3:.0f} kB, {len(arrays)} arrays)")


if __name__ == "__main__":
    main()
