"""Rigid shaft with dry friction and true stick, integrated event by event.

Equation of motion (one rigid body on the motor shaft)::

    J φ̈ = T_drive(t) + T_pos(φ) − F(φ, φ̇) − c φ̇ − k_√ sign(φ̇) |φ̇|^½

``T_pos`` collects the torques that depend on the angle only (a constant offset, the NPS spring
pre-load, angle-periodic torques); ``F`` is the dry friction of the motor, the Prony brake and the
NPS load with the effects that modify it (a static excess, a Stribeck excess decaying with speed,
an angle modulation, a direction asymmetry).

Integration: the *switch model* of non-smooth mechanics (Leine, van Campen, de Kraker and van den
Steen, "Stick-slip vibrations induced by alternate friction models", Nonlinear Dynamics 16, 1998,
41–54; Leine and Nijmeijer, *Dynamics and Bifurcations of Non-Smooth Mechanical Systems*, Springer
2004, ch. 2): the motion is a sequence of phases, each a smooth ODE.

- **slip** in direction ``d = ±1``: ``scipy.integrate.solve_ivp`` (DOP853) with ``d`` fixed, so the
  friction's sign never chatters, and a terminal event on ``φ̇ = 0``. At that instant the shaft
  either sticks (the applied torque ``T_drive + T_pos`` is within the static level of the
  direction it pushes towards) or slips on in the direction of the applied torque (a reversal);
- **stick**: ``φ`` is held exactly and ``φ̇ = 0``; the phase ends at the first instant the applied
  torque exceeds the static level in either direction, found on the continuous-time drive
  (:class:`independent.drive.Drive`) by a scan at :data:`SCAN_S` and ``scipy.optimize.brentq``
  in the first bracket.

Within a slip phase ``φ`` is monotonic, which the encoder-wheel backlash uses (:func:`wheel_angle`).
No time grid is involved: the samples are read off the phases' dense output afterwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

#: scan step of the break-away search in a stick phase [s]; the drive's band limit (3 ms edges) makes
#: a sign change of (applied − static) that opens and closes within one step impossible for its steps
SCAN_S = 2.5e-4
#: integrator tolerances (relative; absolute on φ [rad] and φ̇ [rad/s]); the angles are accurate to
#: far below an encoder count (3e-3 rad at 2000 counts/rev)
RTOL = 1e-9
ATOL = (1e-11, 1e-9)
#: longest integrator step [s]: shorter than the shortest pulse (12 ms) and the drive's edges
MAX_STEP_S = 2e-3


@dataclass(frozen=True)
class Shaft:
    """Parameters of the shaft [SI]. Dry-friction levels are positive magnitudes.

    ``prony_*`` the Prony brake (static ≥ kinetic), ``nps_*`` the NPS-like load (its own dry friction
    and a spring pre-load that acts as a constant torque −``nps_preload_Nm``).
    """

    J: float
    c: float
    f: float
    prony_static_Nm: float = 0.0
    prony_kinetic_Nm: float = 0.0
    nps_preload_Nm: float = 0.0
    nps_static_Nm: float = 0.0
    nps_kinetic_Nm: float = 0.0

    @property
    def static_Nm(self) -> float:
        """Break-away torque of the clean shaft."""
        return self.f + self.prony_static_Nm + self.nps_static_Nm

    @property
    def kinetic_Nm(self) -> float:
        """Sliding dry friction of the clean shaft."""
        return self.f + self.prony_kinetic_Nm + self.nps_kinetic_Nm


@dataclass(frozen=True)
class Effects:
    """Physics beyond ``J φ̈ = T − F − c φ̇`` [SI]; zero / empty: off.

    ``periodic``: tuples ``(amplitude_Nm, harmonic per rev, phase_rad)`` of ``A sin(n φ + ψ)``;
    ``pos_friction``: ``(a, n, ψ)``, every dry-friction level times ``1 + a cos(n φ + ψ)``;
    ``asym_rel``: every dry-friction level times ``1 + asym_rel`` when moving (or pushed) towards +φ;
    ``sqrt_coef``: ``k_√`` [N m (rad/s)^-½]; ``backlash_rad``: play between shaft and encoder wheel.
    """

    offset_Nm: float = 0.0
    static_excess_Nm: float = 0.0
    stribeck_excess_Nm: float = 0.0
    stribeck_speed_rad_s: float = 1.0
    periodic: tuple = field(default_factory=tuple)
    pos_friction: tuple | None = None
    asym_rel: float = 0.0
    sqrt_coef: float = 0.0
    backlash_rad: float = 0.0


@dataclass
class Phase:
    """One phase of the motion: ``kind`` 'stick' (``phi0`` held) or 'slip' (``sol`` dense output, ``d``)."""

    kind: str
    t0: float
    t1: float
    phi0: float
    d: int = 0
    sol: object = None


class Model:
    """The right-hand side, friction levels and switching conditions of one shaft."""

    def __init__(self, shaft: Shaft, effects: Effects, drive):
        self.s, self.e, self.drive = shaft, effects, drive

    def t_pos(self, phi):
        """Angle-dependent applied torque [N m]: offset, NPS pre-load, periodic torques."""
        T = self.e.offset_Nm - self.s.nps_preload_Nm
        for A, n, ps in self.e.periodic:
            T = T + A * np.sin(n * phi + ps)
        return T

    def _mod(self, phi, d):
        m = 1.0
        if self.e.pos_friction is not None:
            a, n, ps = self.e.pos_friction
            m = 1.0 + a * np.cos(n * phi + ps)
        if d > 0:
            m = m * (1.0 + self.e.asym_rel)
        return m

    def static(self, phi, d):
        """Break-away level towards direction ``d`` at angle ``phi`` [N m]."""
        e = self.e
        return (self.s.static_Nm + e.static_excess_Nm + e.stribeck_excess_Nm) * self._mod(phi, d)

    def kinetic(self, phi, omega, d):
        """Sliding friction magnitude in direction ``d`` at speed ``omega`` [N m].

        The Stribeck excess decays as ``exp(−(φ̇/v_s)²)`` (the Gaussian Stribeck curve of
        Armstrong-Hélouvry, Dupont and Canudas de Wit, "A survey of models, analysis tools and
        compensation methods for the control of machines with friction", Automatica 30(7), 1994),
        equal to the static excess at rest, so the friction is continuous at break-away.
        """
        e = self.e
        level = self.s.kinetic_Nm
        if e.stribeck_excess_Nm:
            level = level + e.stribeck_excess_Nm * math.exp(-((omega / e.stribeck_speed_rad_s) ** 2))
        return level * self._mod(phi, d)

    def applied(self, t, phi):
        return self.drive(t) + self.t_pos(phi)

    def rhs(self, d):
        s, e, kin = self.s, self.e, self.kinetic
        drive, t_pos = self.drive.value, self.t_pos

        def f(t, y):
            phi, om = y
            T = drive(t) + t_pos(phi) - d * kin(phi, om, d) - s.c * om
            if e.sqrt_coef:
                T -= d * e.sqrt_coef * math.sqrt(abs(om))
            return [om, T / s.J]

        return f

    def slip_direction(self, t, phi) -> int:
        """0 if the shaft at rest at ``phi`` stays stuck at ``t``, else the direction it breaks away to."""
        Ta = float(self.applied(t, phi))
        if Ta > self.static(phi, 1):
            return 1
        if -Ta > self.static(phi, -1):
            return -1
        return 0


def _break_away(model: Model, t0: float, phi: float, t_end: float, rearm: bool = False):
    """First instant after ``t0`` at which the shaft stuck at ``phi`` breaks away, and the direction.

    ``rearm``: the shaft came to rest at ``t0`` with the applied torque at its break-away level to
    rounding (a shaft whose static and kinetic levels are equal, decelerated to rest by a falling
    drive): it stays stuck until the torque has first fallen below the level and then crosses it.
    """
    sp, sm = model.static(phi, 1), model.static(phi, -1)
    tp = float(model.t_pos(phi))

    def g(t):
        Ta = model.drive(t) + tp
        return np.maximum(Ta - sp, -Ta - sm)

    a = t0
    if rearm:
        while a < t_end:
            b = min(a + 0.25, t_end)
            grid = np.linspace(a, b, max(2, int(math.ceil((b - a) / SCAN_S)) + 1))
            below = np.nonzero(g(grid) <= 0)[0]
            if len(below):
                a = float(grid[below[0]])
                break
            a = b
        else:
            return t_end, 0
    chunk = 0.25
    while a < t_end:
        b = min(a + chunk, t_end)
        grid = np.linspace(a, b, max(2, int(math.ceil((b - a) / SCAN_S)) + 1))
        gv = g(grid)
        hit = np.nonzero(gv > 0)[0]
        if len(hit):
            k = int(hit[0])
            if k == 0:
                return grid[0], model.slip_direction(grid[0], phi)
            lo, hi = grid[k - 1], grid[k]
            tb = brentq(lambda t: float(g(np.array([t]))[0]), lo, hi, xtol=1e-12, rtol=1e-14)
            # step just past the root, where the applied torque exceeds the static level
            while model.slip_direction(tb, phi) == 0 and tb < hi:
                tb = min(hi, tb + 1e-12 + 1e-12 * tb)
            return tb, model.slip_direction(tb, phi)
        a = b
    return t_end, 0


def simulate(shaft: Shaft, effects: Effects, drive, t_end: float, phi0: float = 0.0) -> list[Phase]:
    """Phases of the motion from rest at ``phi0`` (t = 0) to ``t_end`` [s]."""
    model = Model(shaft, effects, drive)
    phases: list[Phase] = []
    t, phi = 0.0, float(phi0)
    d = model.slip_direction(0.0, phi)
    rearm = False
    while t < t_end:
        if d == 0:
            tb, d = _break_away(model, t, phi, t_end, rearm)
            phases.append(Phase("stick", t, tb, phi))
            t, rearm = tb, False
            continue
        ev = lambda tt, y: y[1]  # noqa: E731
        ev.terminal = True
        ev.direction = -d
        sol = solve_ivp(
            model.rhs(d),
            (t, t_end),
            [phi, 0.0],
            method="DOP853",
            rtol=RTOL,
            atol=ATOL,
            max_step=MAX_STEP_S,
            events=ev,
            dense_output=True,
        )
        if sol.status == -1:
            raise RuntimeError(f"integration failed at t = {sol.t[-1]:.6f} s: {sol.message}")
        t1 = float(sol.t[-1])
        phases.append(Phase("slip", t, t1, phi, d, sol.sol))
        phi = float(sol.y[0, -1])
        if sol.status == 1:
            nd = model.slip_direction(t1, phi)
            if nd == d and t1 - t < 1e-9:
                # at rest with the torque at the break-away level to rounding (static = kinetic): the
                # shaft is stuck until the torque crosses the level again
                nd, rearm = 0, True
            d = nd
        t = t1
    return phases


def shaft_angle(phases: list[Phase], times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shaft angle [rad] and speed [rad/s] at ``times`` (sorted, within the simulated span)."""
    times = np.asarray(times, float)
    phi = np.empty_like(times)
    om = np.zeros_like(times)
    starts = np.array([p.t0 for p in phases])
    idx = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(phases) - 1)
    for i in np.unique(idx):
        m = idx == i
        p = phases[i]
        if p.kind == "stick":
            phi[m] = p.phi0
        else:
            y = p.sol(np.clip(times[m], p.t0, p.t1))
            phi[m], om[m] = y[0], y[1]
    return phi, om


def wheel_angle(phases: list[Phase], times: np.ndarray, gap_rad: float, wheel0: float | None = None) -> np.ndarray:
    """Angle of the encoder wheel behind a coupling with play ``gap_rad`` (massless wheel).

    The wheel stays where it is while the shaft moves within the play and is pushed along at the
    play's ends: ``w ← clip(w, φ − g/2, φ + g/2)``. Within a slip phase φ is monotonic, so the clip of
    the phase's starting wheel angle at the current φ is exact at any instant. ``wheel0`` defaults to
    the shaft's starting angle (the play centred).
    """
    times = np.asarray(times, float)
    phi, _ = shaft_angle(phases, times)
    if gap_rad <= 0:
        return phi
    h = 0.5 * gap_rad
    w = phases[0].phi0 if wheel0 is None else wheel0
    out = np.empty_like(times)
    starts = np.array([p.t0 for p in phases])
    idx = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(phases) - 1)
    for i, p in enumerate(phases):
        m = idx == i
        if p.kind == "stick":
            out[m] = w
            continue
        if m.any():
            out[m] = np.maximum(w, phi[m] - h) if p.d > 0 else np.minimum(w, phi[m] + h)
        end = float(p.sol(p.t1)[0])
        w = max(w, end - h) if p.d > 0 else min(w, end + h)
    return out
