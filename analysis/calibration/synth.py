"""Synthetic runs for tests and the detection benchmark: the simulator with one library effect on.

Mechanics-only data: the shaft driven by a measured torque with the air
disconnected, simulated with the simulator's shaft model (Karnopp true stick at
the kernel's 50 µs sub-step, the effects as the kernel applies them, the
encoder quantiser, load-cell noise on the recorded drive torque); see
:func:`mechanics_run` for why not the compiled kernel.

Full-bench data: open-loop valve sequences (``dir``, ``u_prop``) from the primed
state, the ``transport_delay`` effect applied to the commands as the simulator
backend does, pressure noise and encoder quantisation as the backend adds them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from benchctl.backends.sim import prime
from benchctl.protocol.common import BenchConfig
from benchctl.sim import SimParams, Simulator
from benchctl.sim.gas import P_ATM
from benchctl.sim.model import transport_delay_ms
from benchctl.sim.effects import resolve_effects
from benchctl.sim.friction import karnopp_step
from benchctl.sim.sensors import quantise_angle


@dataclass
class SynthRun:
    """A ``RunData``-like in-memory run (``path``, ``manifest``, ``samples``, ``events``)."""

    path: Path
    manifest: dict
    samples: pd.DataFrame
    events: pd.DataFrame = field(default_factory=pd.DataFrame)
    recovered: bool = False


def mechanics_torque(seed: int, duration_s: float = 30.0, level_Nm=(9e-3, 25e-3), rest_Nm=3e-3) -> np.ndarray:
    """Drive-torque pulses (15-33 ms) and slow ramps (0.15-0.4 s) through break-away, random sign and level,
    separated by rests below break-away (stick).

    Parameters
    ----------
    seed : int
        Seed of the random generator.
    duration_s : float, optional
        Record length [s] (default 30), at 1 ms samples.
    level_Nm : tuple of float, optional
        Range [N m] of a pulse's or ramp's peak level, drawn uniformly (default 9–25 mN m).
    rest_Nm : float, optional
        A rest's constant torque is drawn uniformly within ± this [N m] (default 3 mN m).

    Returns
    -------
    T : numpy.ndarray
        Drive torque [N m] per 1 ms sample, shape (n,).
    ramp : numpy.ndarray
        Boolean, shape (n,): the samples of the slow ramps.
    """
    rng = np.random.default_rng(seed)
    n = int(duration_s * 1000)
    T = np.zeros(n)
    ramp = np.zeros(n, bool)
    k = 200
    while k < n:
        level = rng.uniform(*level_Nm)
        sgn = rng.choice([-1, 1])
        if rng.random() < 0.4:
            # slow ramp through break-away: the shaft starts where |T| passes the static level
            L = int(rng.integers(150, 400))
            T[k : k + L] = (sgn * np.linspace(0.0, level, L))[: len(T[k : k + L])]
            ramp[k : k + L] = True
        else:
            L = int(rng.integers(15, max(20, int(0.3e-3 / level * 1000))))  # impulse <= 0.3 mN m s
            T[k : k + L] = sgn * level
        k += L
        R = int(rng.integers(150, 400))
        T[k : k + R] = rng.uniform(-rest_Nm, rest_Nm)
        k += R
    return T, ramp


def bench_config(kind: str, effects: dict | None = None, **kw) -> BenchConfig:
    """The ``bench`` section of a synthetic run, with the simulator effects on.

    Parameters
    ----------
    kind : str
        The kind of run (``"mechanics"``, ``"bench"``); not used.
    effects : dict, optional
        Simulator effects, name -> {parameter: value}; None: none (the thesis model).
    **kw
        Further :class:`benchctl.protocol.common.BenchConfig` fields; ``supply_bar`` (gauge supply
        pressure, in bar) defaults to 4.0.

    Returns
    -------
    BenchConfig
        The validated section.
    """
    return BenchConfig(supply_bar=kw.pop("supply_bar", 4.0), effects=effects or {}, **kw)


def _shaft_record(
    T: np.ndarray,
    setup,
    params: SimParams,
    phi0: float,
    nsub: int = 20,
    ramp: np.ndarray | None = None,
    release_rad: float = 0.05,
) -> np.ndarray:
    """Encoder record of the shaft driven by ``T`` (1 ms ZOH): the simulator's shaft model
    (:func:`benchctl.sim.friction.karnopp_step`, 50 µs sub-steps) with the effects applied exactly as
    the compiled kernel applies them (``benchctl.sim.model._substep`` / ``_advance_one``)."""
    eff = resolve_effects(setup.effects)
    m = params.mechanics
    J, c0, f = m.inertia_kgm2, m.viscous_Nm_s, m.dry_friction_Nm
    nps = setup.nps_load or {}
    Ts = f + setup.prony_static_Nm + nps.get("static_Nm", 0.0)
    Tk0 = f + setup.prony_kinetic_Nm + nps.get("kinetic_Nm", 0.0)
    off = -nps.get("spring_preload_Nm", 0.0)
    c = c0
    vs = dstr = 0.0
    rip_a = rip_ph = gap = 0.0
    if "torque_offset" in eff:
        off += eff["torque_offset"].torque_Nm
    if "coulomb_friction" in eff:
        Ts += eff["coulomb_friction"].static_Nm
        Tk0 += eff["coulomb_friction"].kinetic_Nm
    if "stribeck_friction" in eff:
        e = eff["stribeck_friction"]
        Ts += e.static_Nm
        Tk0 += e.kinetic_Nm
        vs = e.stribeck_speed_rad_s
        dstr = e.static_Nm - e.kinetic_Nm
    if "viscous_friction" in eff:
        c += eff["viscous_friction"].coefficient_Nm_s
    if "torque_ripple" in eff:
        rip_a = eff["torque_ripple"].amplitude_Nm
        rip_ph = np.radians(eff["torque_ripple"].phase_deg)
    if "backlash" in eff:
        gap = np.radians(eff["backlash"].gap_deg)
    dt = 1e-3 / nsub
    phi, wheel, omega, stuck = phi0, phi0, 0.0, True
    out = np.empty(len(T))
    cpr = params.sensors.encoder_counts_per_rev
    T = np.array(T, float)
    ramp_start = None
    for k in range(len(T)):
        out[k] = quantise_angle(wheel, cpr)
        if ramp is not None and ramp[k]:
            # the drive ramps until the shaft has broken away, then releases (a friction test)
            if ramp_start is None or not ramp[k - 1]:
                ramp_start = phi
            if abs(phi - ramp_start) > release_rad:
                T[k] = 0.0
        for _ in range(nsub):
            Td = T[k] + off + (rip_a * np.sin(5 * phi + rip_ph) if rip_a else 0.0)
            Tk = Tk0 + (dstr * np.exp(-((omega / vs) ** 2)) if vs > 0 else 0.0)
            omega, stuck = karnopp_step(omega, stuck, Td, Ts, Tk, c, J, dt)
            phi += dt * omega
        if gap > 0:
            wheel = min(max(wheel, phi - 0.5 * gap), phi + 0.5 * gap)
        else:
            wheel = phi
    return out, T


def mechanics_run(
    effects: dict | None = None, seed: int = 1, duration_s: float = 30.0, torque_noise_Nm: float | None = None, **kw
) -> SynthRun:
    """Mechanics-only run: drive torque in (with load-cell noise), encoder angle out, valves idle.

    The compiled kernel always integrates the vane chambers (a vented motor still pumps and its
    sealed chambers act as air springs, ~5 mN m rms in such a test), so the shaft is simulated with
    the simulator's shaft model alone (:func:`_shaft_record`), as on a rig with the air disconnected.

    Parameters
    ----------
    effects : dict, optional
        Simulator effects, name -> {parameter: value}; None: none (the thesis model).
    seed : int, optional
        Seed of the drive torque (:func:`mechanics_torque`); ``seed + 1000`` seeds the start angle and
        the noise (default 1).
    duration_s : float, optional
        Record length [s] (default 30), at 1 ms samples.
    torque_noise_Nm : float, optional
        Standard deviation of the load-cell noise on the recorded drive torque [N m]; None: the sensors'
        default (:class:`benchctl.sim.sensors.SensorParams`).
    **kw
        Further fields of the ``bench`` section (:func:`bench_config`), e.g. ``prony_brake``, ``nps_load``.

    Returns
    -------
    SynthRun
        One trial: ``t`` [s], the quantised encoder angle ``phi`` [rad], the recorded ``torque_drive``
        [N m] (the torque the shaft was driven with, ramps released after break-away, plus the noise), idle
        valve commands and the port pressures at their idle levels with the sensors' noise [Pa, absolute].
    """
    cfg = bench_config("mechanics", effects, **kw)
    setup = cfg.to_setup()
    params = SimParams()
    T, ramp = mechanics_torque(seed, duration_s)
    n = len(T)
    rng = np.random.default_rng(seed + 1000)
    phi0 = rng.uniform(0, 2 * np.pi)
    phi, T = _shaft_record(T, setup, params, phi0, ramp=ramp)
    sens = params.sensors
    sig = sens.torque_noise_Nm if torque_noise_Nm is None else torque_noise_Nm
    noise = rng.normal(0, sens.pressure_noise_pa, (3, n))
    df = pd.DataFrame(
        {
            "trial": np.zeros(n, np.int64),
            "t": np.arange(n) * 1e-3,
            "phi": phi,
            "u_prop": np.full(n, 10.0),
            "dir": np.zeros(n),
            "brake": np.zeros(n),
            "p_supply": setup.p_supply_pa + noise[0],
            "p_a": P_ATM + noise[1],
            "p_b": P_ATM + noise[2],
            "torque_drive": T + rng.normal(0, sig, n),
        }
    )
    manifest = {
        "run_id": f"synth-mech-{seed}",
        "status": "complete",
        "backend": "sim",
        "protocol": {"experiment": "synthetic_mechanics", "bench": cfg.model_dump(mode="json")},
    }
    return SynthRun(Path("."), manifest, df)


def bench_inputs(seed: int, n_trials: int, trial_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per trial: direction (alternating), and a random staircase of exhaust commands 5-8 V.

    Parameters
    ----------
    seed : int
        Seed of the random generator.
    n_trials : int
        Number of trials.
    trial_s : float
        Length of a trial [s], at 1 ms samples.

    Returns
    -------
    D : numpy.ndarray
        Direction command per trial and sample, shape (n_trials, n): +1 on even trials, −1 on odd ones.
    U : numpy.ndarray
        Proportional valve command [V], shape (n_trials, n): 5 V for the first 50 ms, then steps of 40–200
        ms, each 5 V or (with probability 0.7) uniform in 5.2–8.5 V.
    dirs : numpy.ndarray
        The direction of each trial, shape (n_trials,).
    """
    rng = np.random.default_rng(seed)
    n = int(trial_s * 1000)
    U = np.full((n_trials, n), 5.0)
    D = np.zeros((n_trials, n))
    dirs = np.array([1 if i % 2 == 0 else -1 for i in range(n_trials)])
    for i in range(n_trials):
        k = 50
        while k < n:
            L = int(rng.integers(40, 200))
            U[i, k : k + L] = rng.choice([5.0, rng.uniform(5.2, 8.5)], p=[0.3, 0.7])
            k += L
        D[i] = dirs[i]
    return D, U, dirs


def bench_run(effects: dict | None = None, seed: int = 1, n_trials: int = 8, trial_s: float = 1.5, **kw) -> SynthRun:
    """Full-bench run: the open-loop valve sequences of :func:`bench_inputs` through the simulator.

    Every trial starts primed (:func:`benchctl.backends.sim.prime`) at a random angle; the commands reach
    the valves after the ``transport_delay`` effect's delay.

    Parameters
    ----------
    effects : dict, optional
        Simulator effects, name -> {parameter: value}; None: none (the thesis model).
    seed : int, optional
        Seed of the commands (:func:`bench_inputs`); ``seed + 1000`` seeds the start angles and the
        pressure noise (default 1).
    n_trials : int, optional
        Number of trials (default 8).
    trial_s : float, optional
        Length of a trial [s] (default 1.5), at 1 ms samples.
    **kw
        Further fields of the ``bench`` section (:func:`bench_config`).

    Returns
    -------
    SynthRun
        The trials one after another: ``trial``, ``t`` [s], the encoder angle ``phi`` [rad], the commands
        ``u_prop`` [V] and ``dir``, ``brake`` (0), and ``p_supply``, ``p_a``, ``p_b``, ``p_exhaust``
        [Pa, absolute] with the sensors' noise.
    """
    cfg = bench_config("bench", effects, **kw)
    setup = cfg.to_setup()
    params = SimParams()
    D, U, dirs = bench_inputs(seed, n_trials, trial_s)
    n = D.shape[1]
    rng = np.random.default_rng(seed + 1000)
    phi0 = rng.uniform(0, 2 * np.pi, n_trials)
    sim = Simulator(setup, n_trials, params)
    sim.reset(phi0, p_init=P_ATM, dir0=dirs)
    prime(sim, dirs)
    delay = transport_delay_ms(setup)
    rec = {k: np.empty((n_trials, n)) for k in ("phi", "p_supply", "p_a", "p_b", "p_exhaust")}
    last = sim.state_signals()
    for k in range(n):
        rec["phi"][:, k] = sim.encoder()
        for s in ("p_supply", "p_a", "p_b", "p_exhaust"):
            rec[s][:, k] = last[s]
        j = k - delay
        d = D[:, j] if j >= 0 else np.zeros(n_trials)
        u = U[:, j] if j >= 0 else np.full(n_trials, 5.0)
        last = sim.step(d, u)
    sig = params.sensors.pressure_noise_pa
    frames = []
    for i in range(n_trials):
        cols = {
            "trial": np.full(n, i, np.int64),
            "t": np.arange(n) * 1e-3,
            "phi": rec["phi"][i],
            "u_prop": U[i],
            "dir": D[i],
            "brake": np.zeros(n),
        }
        for s in ("p_supply", "p_a", "p_b", "p_exhaust"):
            cols[s] = rec[s][i] + rng.normal(0, sig, n)
        frames.append(pd.DataFrame(cols))
    manifest = {
        "run_id": f"synth-bench-{seed}",
        "status": "complete",
        "backend": "sim",
        "protocol": {"experiment": "synthetic_bench", "bench": cfg.model_dump(mode="json")},
    }
    return SynthRun(Path("."), manifest, pd.concat(frames, ignore_index=True))
