"""Brake positioning controller (thesis §5.2.3), with brake-pulse re-approach.

Physics that shapes it
----------------------
* The disc brake (Huco M.1701.2121) is the only actuator that is **not behind
  the tubes**: it is switched electrically, acts after a fixed delay
  ``brake_delay_s`` (≈ 15 ms) and then holds 0.5 N m — ten times the motor's
  stall torque (30–60 mN m at 4 bar). Once engaged the shaft stops within about
  a millisecond (0.4 N m sliding / 9.6e-6 kg m² ≈ 4e4 rad/s²) and stays put
  whatever the pneumatics do. The valves, in contrast, act through 0.7–5 m of
  tube (5 m: 14.6 ms transport delay plus the refill of ≈ 2×25 cm³ on the
  exhaust side), so stopping pneumatically at 5 m is slow and overshoots.
* Coarse approach: the valves drive the shaft toward the set-point with the
  exhaust throttled to ``u_fast_V`` (``u_slow_V`` in the last ``approach_deg``).
  The brake is commanded when the *predicted stopping distance*
  ``ω·(t_d + T/2) + ω²/(2 a_b)`` (speed ω from the encoder over
  ``speed_window_ms``, brake delay t_d, braking deceleration a_b, half a sample
  T/2 for the decision grid) reaches the remaining distance less
  ``stop_margin_deg``: the margin makes the coarse stop fall short, so the
  correction goes on in the same direction with the pneumatic torque already
  built up.
* Re-approach (stopped out of ``tolerance_deg``): under the brake the side
  toward the set-point is supplied and the exhaust opened (``u_pulse_V``) for
  ``pressurise_ms``, so the pneumatic torque T sits near stall. The brake is
  then released for a window τ; since release and engagement share the same
  delay, the shaft runs free for exactly τ with acceleration
  α = (T − T_friction)/J and travels ½ α τ². τ = sqrt(2·|e|·pulse_fraction/α̂) with
  α̂ the running estimate, updated after each pulse from the travel measured
  (α̂ ← 2·travel/τ²). Stick-slip of the pneumatic loop (slips of several
  degrees at 5 m) never enters: the shaft only moves while the brake is off.
* Done: inside tolerance the brake stays engaged and the exhaust is closed.

Vectorised over ``n`` trials; one 1 ms tick per :meth:`BrakeController.step`.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from benchctl.signals import SAMPLE_PERIOD_S

U_CLOSED_V = 5.0

APPROACH, SETTLE, PRESSURISE, PULSE, DONE = 0, 1, 2, 3, 4


class BrakeConfig(BaseModel):
    """Protocol section ``controller:`` for ``kind: brake``."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["brake"] = "brake"
    tolerance_deg: float = Field(0.25, gt=0, le=10, description="|error| at which the controller stops correcting [deg]")
    u_fast_V: float = Field(5.3, gt=5, le=10, description="exhaust command while far from the set-point [V]")
    u_slow_V: float = Field(5.2, gt=5, le=10, description="exhaust command within approach_deg [V]")
    approach_deg: float = Field(30.0, ge=0, description="distance below which u_slow_V is used [deg]")
    brake_delay_s: float = Field(0.015, ge=0, le=0.2, description="brake engage delay used in the prediction [s]")
    brake_decel_rad_s2: float = Field(4.0e4, gt=0, description="deceleration once engaged [rad/s^2]")
    speed_window_ms: int = Field(5, ge=1, le=100, description="window of the encoder speed estimate [ms]")
    stop_margin_deg: float = Field(2.0, ge=0, le=90, description="aim the coarse stop this far short of the set-point [deg]")
    settle_ms: int = Field(25, ge=1, le=2000, description="wait after commanding the brake before judging the stop [ms]")
    pressurise_ms: int = Field(60, ge=0, le=5000, description="torque build-up under the brake before a pulse [ms]")
    u_pulse_V: float = Field(10.0, gt=5, le=10, description="exhaust command while pressurising and pulsing [V]")
    accel_guess_rad_s2: float = Field(3000.0, gt=0, description="initial estimate of the free acceleration in a pulse [rad/s^2]")
    pulse_fraction: float = Field(0.7, gt=0, le=1.5, description="fraction of the remaining distance a pulse aims at")
    pulse_max_ms: int = Field(20, ge=1, le=500, description="longest brake release of a pulse [ms]")

    @model_validator(mode="after")
    def _slow_below_fast(self) -> "BrakeConfig":
        if self.u_slow_V > self.u_fast_V:
            raise ValueError(f"u_slow_V={self.u_slow_V} is above u_fast_V={self.u_fast_V}")
        return self


class BrakeController:
    """Vectorised brake controller.

    Examples
    --------
    >>> import numpy as np
    >>> c = BrakeController(BrakeConfig(), n=1)
    >>> d, u, b = c.step(np.array([0.0]), np.radians([90.0]))
    >>> int(d[0]), float(u[0]), int(b[0])          # far away, at rest: drive, brake off
    (1, 5.3, 0)
    >>> d, u, b = c.step(np.radians([90.0]), np.radians([90.0]))  # there: brake
    >>> int(b[0])
    1
    """

    def __init__(self, cfg: BrakeConfig, n: int, dt_s: float = SAMPLE_PERIOD_S):
        self.cfg = cfg
        self.n = n
        self.dt = dt_s
        w = cfg.speed_window_ms
        self._hist = np.zeros((w + 1, n))
        self._k = 0
        self._mode = np.zeros(n, dtype=np.int8)
        self._timer = np.zeros(n, dtype=int)
        self._dir = np.ones(n, dtype=np.int8)
        self._alpha = np.full(n, cfg.accel_guess_rad_s2)
        self._tau = np.zeros(n, dtype=int)
        self._e_before = np.zeros(n)
        self._primed = np.zeros(n, dtype=bool)
        self.reset(np.ones(n, dtype=bool))

    def reset(self, mask: np.ndarray, phi_meas: np.ndarray | None = None) -> None:
        mask = np.asarray(mask, bool)
        self._mode[mask] = APPROACH
        self._timer[mask] = 0
        self._alpha[mask] = self.cfg.accel_guess_rad_s2
        self._tau[mask] = 0
        self._primed[mask] = False
        if phi_meas is not None:
            self._hist[:, mask] = phi_meas[mask]
            self._primed[mask] = True

    def step(self, phi_meas: np.ndarray, phi_ref: np.ndarray):
        c = self.cfg
        phi = np.asarray(phi_meas, float)
        fresh = ~self._primed
        if fresh.any():
            self._hist[:, fresh] = phi[fresh]
            self._primed |= fresh
        self._hist = np.roll(self._hist, 1, axis=0)
        self._hist[0] = phi
        w = c.speed_window_ms
        omega = (self._hist[0] - self._hist[w]) / (w * self.dt)
        e = phi_ref - phi
        ae = np.abs(e)
        sgn = np.where(e >= 0, 1, -1).astype(np.int8)
        tol = math.radians(c.tolerance_deg)
        mode = self._mode
        self._timer += 1

        dir_out = self._dir.copy()
        u = np.full(self.n, U_CLOSED_V)
        brake = np.zeros(self.n, dtype=np.int8)

        # ---- coarse approach
        ap = mode == APPROACH
        if ap.any():
            toward = omega * sgn  # speed toward the set-point (>0 approaching)
            v = np.maximum(toward, 0.0)
            d_stop = v * (c.brake_delay_s + 0.5 * self.dt) + v * v / (2 * c.brake_decel_rad_s2)
            margin = math.radians(c.stop_margin_deg)
            fire = ap & ((ae <= d_stop + margin) | (ae <= tol))
            drive = ap & ~fire
            dir_out = np.where(drive, sgn, dir_out)
            u = np.where(drive, np.where(ae > math.radians(c.approach_deg), c.u_fast_V, c.u_slow_V), u)
            self._dir = np.where(drive, sgn, self._dir).astype(np.int8)
            brake = np.where(fire, 1, brake)
            u = np.where(fire, c.u_pulse_V, u)
            dir_out = np.where(fire, self._dir, dir_out)
            mode[fire] = SETTLE
            self._timer[fire] = 0
        # ---- pulse running: brake released for tau ms
        pu = mode == PULSE
        if pu.any():
            end = pu & (self._timer >= self._tau)
            brake = np.where(pu & ~end, 0, brake)
            brake = np.where(end, 1, brake)
            u = np.where(pu, c.u_pulse_V, u)
            mode[end] = SETTLE
            self._timer[end] = 0
        # ---- settle under the brake, then judge
        st = mode == SETTLE
        if st.any():
            brake = np.where(st, 1, brake)
            u = np.where(st, c.u_pulse_V, u)
            judge = st & (self._timer >= c.settle_ms)
            if judge.any():
                # learn the pulse acceleration from the travel of the last pulse
                had = judge & (self._tau > 0)
                travel = np.abs(self._e_before - e) * (np.sign(self._e_before) == np.sign(e)) \
                    + np.where(np.sign(self._e_before) != np.sign(e), np.abs(self._e_before) + ae, 0.0)
                tau_s = self._tau * self.dt
                with np.errstate(divide="ignore", invalid="ignore"):
                    a_meas = np.where(tau_s > 0, 2.0 * travel / np.maximum(tau_s, 1e-9) ** 2, self._alpha)
                lo = 0.05 * c.accel_guess_rad_s2
                a_new = np.where(travel < 1e-4, self._alpha * 0.5, np.clip(a_meas, lo, 20 * c.accel_guess_rad_s2))
                self._alpha = np.where(had, a_new, self._alpha)
                ok = judge & (ae <= tol)
                mode[ok] = DONE
                redo = judge & ~ok
                same = redo & (sgn == self._dir)
                self._dir = np.where(redo, sgn, self._dir).astype(np.int8)
                mode[redo] = PRESSURISE
                # same side: the torque is already there, a short wait suffices
                self._timer[redo] = np.where(same[redo], max(0, c.pressurise_ms - c.settle_ms), 0)
        # ---- build the torque under the brake
        pr = mode == PRESSURISE
        if pr.any():
            brake = np.where(pr, 1, brake)
            u = np.where(pr, c.u_pulse_V, u)
            dir_out = np.where(pr, self._dir, dir_out)
            go = pr & (self._timer >= c.pressurise_ms)
            if go.any():
                tau = np.sqrt(2.0 * ae * c.pulse_fraction / self._alpha) / self.dt
                self._tau = np.where(go, np.clip(np.round(tau), 1, c.pulse_max_ms), self._tau).astype(int)
                self._e_before = np.where(go, e, self._e_before)
                mode[go] = PULSE
                self._timer[go] = 0
                brake = np.where(go, 0, brake)
        # ---- done: hold
        dn = mode == DONE
        brake = np.where(dn, 1, brake)
        u = np.where(dn, U_CLOSED_V, u)
        reopen = dn & (ae > 2 * tol)
        mode[reopen] = SETTLE
        self._timer[reopen] = 0
        dir_out = np.where(mode == APPROACH, dir_out, self._dir)
        self._mode = mode
        return dir_out.astype(np.int8), u, brake.astype(np.int8)
