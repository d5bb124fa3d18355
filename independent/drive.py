"""Continuous-time drive torque of a friction test: pulses, slow ramps, reversals and rests.

The design is that of a lab engineer who knows the shaft's break-away torque ``T_s`` and kinetic
friction ``T_k`` (both from the declared set-up) and wants stick–slip in both directions:

- **pulses** ``±L`` with ``L/T_s`` in [1.3, 2.5], long enough to break away, short enough that the
  shaft stops again within :data:`STOP_BUDGET_S` once the drive falls back to a rest level;
- **slow ramps** from the rest level through break-away to ``±P`` with ``P/T_s`` in [1.1, 1.6],
  then back down: the shaft starts where the ramp passes the static level;
- **reversals**: a pulse one way followed at once by one the other way, so that the shaft passes
  through zero speed while driven (it must not stick there);
- **rests** at a level ``|T| ≤`` :data:`REST_REL` ``· T_s`` for at least :data:`REST_MIN_S`, long
  enough for the shaft to stop and stay stuck.

Every level is relative to ``T_s``/``T_k``, so the same design gives the same angles at any scale.

Besides that programme (:func:`friction_test`), a lab drives a shaft with what its signal generator
makes: a sine (:func:`sine`), a sum of sines (:func:`multisine`), a random three-level sequence
(:func:`prbs`); :data:`PROGRAMMES` names them all.

Band limit: the drive has a finite bandwidth. The piecewise-linear programme ``u(t)`` (pulses
are steps, ramps are lines) is passed through a moving-average filter of width
:data:`EDGE_S`, ``T(t) = (1/w) ∫_{t−w}^{t} u(τ) dτ``, evaluated exactly from the piecewise-quadratic
antiderivative of ``u``: a continuous, piecewise-quadratic, C¹-almost-everywhere torque whose steps
rise linearly over ``w`` (first spectral null at ``1/w``). It can be evaluated at any instant,
which the integrator's break-away root search needs.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

#: width of the drive's moving-average band limit [s]; *chosen*: a current-controlled drive with
#: ≈ 150 Hz torque bandwidth rises in ≈ 3 ms
EDGE_S = 3e-3
#: rest levels are uniform in ±REST_REL · T_s (below break-away with margin for the effects' torques)
REST_REL = 0.3
#: shortest rest [s]: the encoder must be still long enough for the shaft to be seen stuck
REST_MIN_S = 0.20
#: longest rest [s]
REST_MAX_S = 0.45
#: a pulse or ramp is sized so that the shaft stops within this time after the drive falls back to a
#: rest level (friction minus the largest rest level decelerates it) [s]; REST_MIN_S leaves ≥ 100 ms still
STOP_BUDGET_S = 0.12
#: a block pushes in the current sweep direction with this probability, and the sweep direction flips
#: after a geometric number of blocks (mean :data:`SWEEP_BLOCKS`): the shaft wanders over several
#: revolutions instead of dithering about one angle, so angle-periodic effects are sampled over their period
SWEEP_P = 0.75
SWEEP_BLOCKS = 10
#: probabilities of the three blocks (pulse, ramp, reversal)
BLOCK_P = (0.45, 0.35, 0.20)


@dataclass(frozen=True)
class Drive:
    """A band-limited piecewise-linear torque programme; call it with times [s] to get torques [N m].

    ``knots_t`` (non-decreasing; equal times are steps) and ``knots_T`` define ``u(t)``, constant
    before the first and after the last knot; ``edge_s`` the moving-average width.
    """

    knots_t: np.ndarray
    knots_T: np.ndarray
    edge_s: float = EDGE_S

    def __post_init__(self):
        t, u = np.asarray(self.knots_t, float), np.asarray(self.knots_T, float)
        if t.ndim != 1 or t.shape != u.shape or len(t) < 2 or np.any(np.diff(t) < 0):
            raise ValueError("knots_t must be non-decreasing and match knots_T (at least two knots)")
        area = 0.5 * np.diff(t) * (u[1:] + u[:-1])
        object.__setattr__(self, "_F", np.concatenate([[0.0], np.cumsum(area)]))
        span = np.diff(t)
        slope = np.where(span > 0, np.diff(u) / np.where(span > 0, span, 1.0), 0.0)
        # plain lists for the scalar path the integrator calls at every stage
        object.__setattr__(self, "_lists", (t.tolist(), u.tolist(), self._F.tolist(), slope.tolist() + [0.0]))

    def _antiderivative(self, t: np.ndarray) -> np.ndarray:
        """∫_{t0}^{t} u dτ, exact (u piecewise linear; constant outside the knots)."""
        kt, ku, F = self.knots_t, self.knots_T, self._F
        t = np.asarray(t, float)
        k = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 1)
        t0 = kt[k]
        nxt = np.minimum(k + 1, len(kt) - 1)
        span = kt[nxt] - t0
        slope = np.where(span > 0, (ku[nxt] - ku[k]) / np.where(span > 0, span, 1.0), 0.0)
        dt = t - t0
        inside = (t >= kt[0]) & (k < len(kt) - 1)
        val = F[k] + ku[k] * dt + np.where(inside, 0.5 * slope * dt * dt, 0.0)
        before = t < kt[0]
        return np.where(before, ku[0] * (t - kt[0]), val)

    def _antiderivative_scalar(self, t: float) -> float:
        kt, ku, F, slope = self._lists
        if t < kt[0]:
            return ku[0] * (t - kt[0])
        k = bisect_right(kt, t) - 1
        dt = t - kt[k]
        return F[k] + ku[k] * dt + 0.5 * slope[k] * dt * dt

    def value(self, t: float) -> float:
        """``self(t)`` for one time (the integrator's fast path)."""
        w = self.edge_s
        return (self._antiderivative_scalar(t) - self._antiderivative_scalar(t - w)) / w

    def __call__(self, t):
        t = np.asarray(t, float)
        w = self.edge_s
        if w <= 0:
            return np.interp(t, self.knots_t, self.knots_T)
        return (self._antiderivative(t) - self._antiderivative(t - w)) / w

    def raw(self, t):
        """The programme ``u(t)`` before the band limit (for tests and plots)."""
        return np.interp(np.asarray(t, float), self.knots_t, self.knots_T)


def friction_test(T_s: float, T_k: float, duration_s: float, rng: np.random.Generator) -> Drive:
    """Random friction-test programme for a shaft of break-away ``T_s`` and kinetic friction ``T_k`` [N m].

    ``T_k`` ≤ ``T_s``; both > 0. The programme starts and ends at rest.
    """
    if not (T_s > 0 and 0 < T_k <= T_s * (1 + 1e-12)):
        raise ValueError(f"need 0 < T_k <= T_s, got T_s={T_s!r}, T_k={T_k!r}")
    decel = T_k - REST_REL * T_s  # worst-case net torque that stops the shaft during a rest
    t = [0.0]
    u = [0.0]

    def hold(level, dur):
        t.extend([t[-1], t[-1] + dur])
        u.extend([level, level])

    def pulse_duration(L):
        # impulse above kinetic friction (L − T_k)·D stops within STOP_BUDGET_S at decel
        d_max = STOP_BUDGET_S * decel / (L - T_k)
        return float(max(0.012, rng.uniform(0.3, 1.0) * d_max))

    hold(rng.uniform(-REST_REL, REST_REL) * T_s, 0.3)
    sweep = float(rng.choice([-1.0, 1.0]))
    while t[-1] < duration_s - 1.2:
        kind = rng.choice(3, p=BLOCK_P)
        if rng.random() < 1.0 / SWEEP_BLOCKS:
            sweep = -sweep
        sgn = sweep if rng.random() < SWEEP_P else -sweep
        if kind == 0:
            L = rng.uniform(1.3, 2.5) * T_s
            hold(sgn * L, pulse_duration(L))
        elif kind == 1:
            P = rng.uniform(1.1, 1.6) * T_s
            # time above T_s: the excess (P − T_s)/2 + (T_s − T_k) integrates to the speed; size the ramp
            # so that impulse stops within the budget: R (1 − T_s/P) ((P − T_s)/2 + T_s − T_k) ≤ budget·decel
            frac = 1.0 - T_s / P
            r_max = STOP_BUDGET_S * decel / (frac * (0.5 * (P - T_s) + (T_s - T_k)))
            R = float(min(rng.uniform(0.15, 0.6), rng.uniform(0.5, 1.0) * r_max))
            t.append(t[-1] + R)
            u.append(sgn * P)
        else:
            L1, L2 = rng.uniform(1.3, 2.0) * T_s, rng.uniform(1.3, 2.0) * T_s
            hold(sgn * L1, pulse_duration(L1))
            # the opposite push first brakes the shaft, then drives it back: twice the budget of the second
            hold(-sgn * L2, pulse_duration(L2) + (L1 - T_k) / (L2 + T_k) * (t[-1] - t[-2]))
        hold(rng.uniform(-REST_REL, REST_REL) * T_s, rng.uniform(REST_MIN_S, REST_MAX_S))
    hold(u[-1], max(0.0, duration_s - t[-1]))
    return Drive(np.array(t), np.array(u))


#: sinusoid of a function generator: frequency [Hz] and amplitude relative to ``T_s`` (through
#: break-away near each crest, where the drive is slow: the start's instant is sensitive to the level)
SINE_HZ, SINE_REL = 0.5, 1.6
#: random three-level sequence: levels ``{-1, 0, +1}·PRBS_REL·T_s``, each held for a uniform time in
#: PRBS_HOLD_S (a random binary sequence with rests, as a lab's signal generator makes one)
PRBS_REL, PRBS_HOLD_S = 1.7, (0.04, 0.25)
#: sum of sines: frequencies [Hz], each of amplitude MULTISINE_REL·T_s, random phases
MULTISINE_HZ, MULTISINE_REL = (0.3, 0.7, 1.3, 2.1), 0.8
#: the sampled programmes (sine, multisine) are piecewise-linear through knots this far apart [s]
KNOT_S = 1e-3
#: the periodic programmes fade in and out over this time [s], so that the record starts and ends at rest
FADE_S = 0.3


def _faded(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    fade = np.clip(np.minimum(t, t[-1] - t) / FADE_S, 0.0, 1.0)
    return u * fade


def sine(T_s: float, T_k: float, duration_s: float, rng: np.random.Generator) -> Drive:
    """A sinusoidal drive of :data:`SINE_HZ` and :data:`SINE_REL` ``· T_s``, faded in and out (``rng`` sets the
    phase). The shaft sticks at every reversal and breaks away near each crest."""
    t = np.arange(0.0, duration_s + KNOT_S, KNOT_S)
    return Drive(t, _faded(t, SINE_REL * T_s * np.sin(2 * np.pi * SINE_HZ * t + rng.uniform(0, 2 * np.pi))))


def multisine(T_s: float, T_k: float, duration_s: float, rng: np.random.Generator) -> Drive:
    """A sum of sines (:data:`MULTISINE_HZ`, each :data:`MULTISINE_REL` ``· T_s``, random phases), faded in and out."""
    t = np.arange(0.0, duration_s + KNOT_S, KNOT_S)
    u = sum(MULTISINE_REL * T_s * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f in MULTISINE_HZ)
    return Drive(t, _faded(t, u))


def prbs(T_s: float, T_k: float, duration_s: float, rng: np.random.Generator) -> Drive:
    """A random three-level sequence: ``{-1, 0, +1} · PRBS_REL · T_s``, each level held for a uniform time in
    :data:`PRBS_HOLD_S`, starting and ending at zero."""
    t, u = [0.0, 0.3], [0.0, 0.0]
    while t[-1] < duration_s - 0.5:
        level = float(rng.choice([-1.0, 0.0, 1.0])) * PRBS_REL * T_s
        hold = float(rng.uniform(*PRBS_HOLD_S))
        t.extend([t[-1], t[-1] + hold])
        u.extend([level, level])
    t.extend([t[-1], duration_s + 1.0])
    u.extend([0.0, 0.0])
    return Drive(np.array(t), np.array(u))


#: the drive programmes by name (``make_record(drive=...)``, ``--drive``)
PROGRAMMES = {"friction_test": friction_test, "sine": sine, "multisine": multisine, "prbs": prbs}
