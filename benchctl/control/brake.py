"""Brake positioning controller (thesis §5.2.3), with creep-and-catch re-approach.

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
* Re-approach (stopped out of ``tolerance_deg``): the brake's 15 ms delay and the
  gap between static and sliding friction (7.32 vs 5.37 mN m) make a brake-only
  step from rest at least ½·(ΔT/J)·(15 ms)² ≈ 1.3°. Instead the brake is released
  and the side toward the set-point supplied with the exhaust throttled to
  ``u_creep_V``; at the first encoder count of motion the *other* side is
  supplied for ``catch_ms`` (the reversal stops a shaft that has just broken away
  within a few tenths of a degree on 0.7 m tubes; on 5 m the catch arrives one
  transport delay late) and the brake is commanded ``brake_after_ms`` after the
  break-away to hold what was reached.
* Done: inside tolerance the brake stays engaged and the exhaust is closed.

Measured limits on 5 m (simulator, 4 bar)
-----------------------------------------
* The coarse stop comes at 25–35 rad/s (the exhaust throttle hardly limits the speed:
  the 5 m lines are reservoirs), so 15 ms of brake delay is ≈ 30° of travel and the
  stop scatters over about −10…+18° (median |error| ≈ 6°) despite the margin.
* A re-approach step from rest is never shorter than ≈ 1.3° (stiction gap over the
  brake delay) and is typically 2–4°: when the pneumatic torque held under the brake
  points toward the new direction, releasing the brake lets it act at once (3–8°
  steps). Steps are wider than the 1° band, so landing is a random walk; the failures
  are walks still out of the band at 3 s, e.g. a 2-cycle ±1° with 2° steps.
  A short ``settle_ms`` (≥ brake delay + a few ms) gives more tries within the deadline.

Online learning (off by default; ``protocols/robustness_5m.yaml`` runs it as ``brake_learn``)
-----------------------------------------------------------------------------------------
* ``learn_delay``: a coarse stop from more than 3 encoder counts per period is timed — the
  shaft stops within a period once the brake grips, so the first period without a count
  after the command, less half a period, is the brake's delay on this bench (fieldbus and
  valve-driver delays included). It replaces ``brake_delay_s`` in the prediction and sets
  the judging wait to at least the delay + 5 ms.
* ``stall_ms`` / ``stall_ramp_V_per_s``: a coarse approach that has not produced an
  encoder count for ``stall_ms`` opens the exhaust further at that rate, and keeps the
  extra opening for the trial (a proportional valve with a dead band, which keeps the
  planned 5.3 V shut, is found within the first few hundred ms).
* ``still_ms``: a stop is judged only after the encoder has been still that long. A brake
  slower than ``settle_ms`` whose delay was not timed (a slow coarse stop) is otherwise
  judged while the shaft still turns, released by the next re-approach before it grips,
  and never grips at all.

What learning does not change: a re-approach from rest is a step of about 3° (median;
p90 5°) whatever the error, from the stiction gap acting over the brake's delay, so the
last degree is still a random walk; about one step in five lands in a ±0.5° band, one in
twelve in ±0.25° (recorded thesis-model trials, ``benchmarks/controller_robustness.py
--stops``). Friction with a wider static–kinetic gap, extra command delay and a slower
brake make the steps longer and the walk slower.

Why the step does not shrink (thesis model, 5 m, simulator, learning controller)
-------------------------------------------------------------------------------
* Not by the creep command: the median step is 2.5° at ``u_creep_V`` 5.5–5.7 V, 3.2° at 6 V,
  4.7° at 6.5 V and 7.4° at 7 V, while the break-away takes longer at the low commands
  (median 38 ms at 5.7 V, 18 ms at 7 V). At ±0.25°, 5.7 V and 6.5 V both succeed in 533/600
  trials against 569/600 at 6 V (``protocols/robustness_5m.yaml``'s own controller, plan
  seeds 100–102).
* Not by timing the brake from the port pressures: the torque also comes from the chamber
  sealed between the ports, which relaxes through the vane clearances while the shaft is held
  and which the port sensors do not see. A creep often breaks away while ``p_a − p_b`` is
  flat (in a quarter of the creeps it rises by less than 10 bar/s over the 3 ms before the
  first encoder count), and within one trial and direction the pressure difference at the
  break-away scatters by 0.23 bar (median), about 10 ms of its typical 23 bar/s rise; landing
  in ±0.25° needs the grip within about 2 ms of the planned instant.
* The failed trials are not short of attempts: at ±0.25° (plan seed 300, 200 trials) they made
  32–54 steps in their 3 s against a median of 8 in the successful ones, and their steps kept
  jumping the band.

Vectorised over ``n`` trials; one loop period (``dt_s``, 1 ms by default) per :meth:`BrakeController.step`.
The ``*_ms`` settings are durations: the controller counts them in whole loop periods.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from benchctl.signals import SAMPLE_PERIOD_S

U_CLOSED_V = 5.0
ENCODER_Q = 2 * math.pi / 2000

APPROACH, SETTLE, CREEP, DONE = 0, 1, 2, 3

JUDGE_AFTER_DELAY_MS = 5
"""With ``learn_delay``: a stop is judged no sooner than this long after the learnt brake delay [ms]
(the shaft stops within about a millisecond of the grip, 0.4 N m / 9.6e-6 kg m²)."""
WATCH_GRACE_MS = 200
"""With ``learn_delay``: a stop being timed is judged at the latest this long after ``settle_ms`` [ms]."""
WATCH_MAX_MS = 1000
"""With ``learn_delay``: a stop not timed within this long is not timed [ms]."""


class BrakeConfig(BaseModel):
    """Protocol section ``controller:`` for ``kind: brake``."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["brake"] = "brake"
    tolerance_deg: float = Field(0.5, gt=0, le=10, description="|error| at which the controller stops correcting [deg]")
    u_fast_V: float = Field(5.3, gt=5, le=10, description="exhaust command while far from the set-point [V]")
    u_slow_V: float = Field(5.2, gt=5, le=10, description="exhaust command within approach_deg [V]")
    approach_deg: float = Field(30.0, ge=0, le=36_000, description="distance below which u_slow_V is used [deg]")
    brake_delay_s: float = Field(0.015, ge=0, le=0.2, description="brake engage delay used in the prediction [s]")
    brake_decel_rad_s2: float = Field(4.0e4, gt=0, le=1e7, description="deceleration once engaged [rad/s^2]")
    speed_window_ms: int = Field(5, ge=1, le=100, description="window of the encoder speed estimate [ms]")
    stop_margin_deg: float = Field(
        2.0, ge=0, le=90, description="aim the coarse stop this far short of the set-point [deg]"
    )
    settle_ms: int = Field(
        30, ge=1, le=2000, description="wait after commanding the brake before judging the stop [ms]"
    )
    u_creep_V: float = Field(6.0, gt=5, le=10, description="exhaust command of a re-approach from rest [V]")
    catch_ms: int = Field(
        0, ge=0, le=500, description="re-approach: supply the other side this long once the shaft breaks away [ms]"
    )
    brake_after_ms: int = Field(
        0, ge=0, le=500, description="re-approach: command the brake this long after the break-away [ms]"
    )
    reapproach_timeout_ms: int = Field(
        3000, ge=10, le=60000, description="restart a re-approach that has not broken away after this [ms]"
    )
    # ---- online learning (off by default: the controller as tuned for the thesis model)
    learn_delay: bool = Field(
        False, description="measure the brake's delay at every stop from speed and use it in the predictions"
    )
    stall_ms: int = Field(
        0,
        ge=0,
        le=2000,
        description="coarse approach: without an encoder count for this long, open the exhaust further (0: off) [ms]",
    )
    stall_ramp_V_per_s: float = Field(0.0, ge=0, le=100, description="rate of that opening while stalled [V/s]")
    still_ms: int = Field(
        0,
        ge=0,
        le=100,
        description="judge a stop only once the encoder has not changed for this long, "
        "so a brake slower than settle_ms has gripped (0: off) [ms]",
    )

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
        # the *_ms settings in whole loop periods (at the default 1 ms period, the settings themselves)
        self._w = self._periods(cfg.speed_window_ms, at_least=1)
        self._settle_n = self._periods(cfg.settle_ms)
        self._catch_n = self._periods(cfg.catch_ms)
        self._after_n = self._periods(cfg.brake_after_ms)
        self._timeout_n = self._periods(cfg.reapproach_timeout_ms)
        self._stall_n = self._periods(cfg.stall_ms)
        self._still_n = self._periods(cfg.still_ms)
        self._judge_n = self._periods(JUDGE_AFTER_DELAY_MS)
        self._grace_n = self._periods(WATCH_GRACE_MS)
        self._watch_max_n = self._periods(WATCH_MAX_MS)
        self._hist = np.zeros((self._w + 1, n))
        self._mode = np.zeros(n, dtype=np.int8)
        self._timer = np.zeros(n, dtype=int)
        self._dir = np.ones(n, dtype=np.int8)
        self._t_break = np.full(n, -1)
        self._phi_start = np.zeros(n)
        self._primed = np.zeros(n, dtype=bool)
        # online learning (BrakeConfig.learn_delay, stall_ms)
        self._delay = np.zeros(n)  # brake delay in use [s]
        self._delay_n = np.zeros(n, dtype=int)  # the same in whole periods (the judging wait)
        self._watch = np.zeros(n, dtype=bool)  # a stop from speed is being timed
        self._boost = np.zeros(n)  # extra opening of the coarse approach [V]
        self._still = np.zeros(n, dtype=int)  # periods since the encoder last changed
        self.reset(np.ones(n, dtype=bool))

    def _periods(self, ms: float, at_least: int = 0) -> int:
        """A duration in milliseconds as a whole number of loop periods (at least ``at_least``)."""
        return max(int(round(ms * 1e-3 / self.dt)), at_least)

    def reset(self, mask: np.ndarray, phi_meas: np.ndarray | None = None) -> None:
        """Restart the trials in ``mask`` at the coarse approach, with the learnt delay and stall opening cleared.

        Parameters
        ----------
        mask : numpy.ndarray of bool
            Trials to reset, shape (n,).
        phi_meas : numpy.ndarray, optional
            Measured shaft angle of every trial, shape (n,), in rad; fills the speed-estimate history of the
            trials in ``mask`` (they start at rest). Default: none, the next :meth:`step` fills it with its
            measurement.
        """
        mask = np.asarray(mask, bool)
        self._mode[mask] = APPROACH
        self._timer[mask] = 0
        self._t_break[mask] = -1
        self._primed[mask] = False
        c = self.cfg
        self._delay[mask] = c.brake_delay_s
        self._delay_n[mask] = int(round(c.brake_delay_s / self.dt))
        self._watch[mask] = False
        self._boost[mask] = 0.0
        self._still[mask] = 0
        if phi_meas is not None:
            self._hist[:, mask] = phi_meas[mask]
            self._primed[mask] = True

    def step(self, phi_meas: np.ndarray, phi_ref: np.ndarray):
        """One loop period. Returns ``(dir, u_prop_V, brake)`` arrays.

        Parameters
        ----------
        phi_meas : numpy.ndarray
            Measured shaft angle of each trial, shape (n,), in rad.
        phi_ref : numpy.ndarray
            Set-point of each trial, shape (n,), in rad.

        Returns
        -------
        dir : numpy.ndarray of int8
            Side of the directional valves per trial, shape (n,): +1 supplies the side that turns the shaft toward
            larger angles, -1 the other.
        u_prop_V : numpy.ndarray of float
            Command of the proportional exhaust valve per trial, shape (n,), in V (5 V is closed).
        brake : numpy.ndarray of int8
            Brake command per trial, shape (n,): 1 engaged, 0 released.
        """
        c = self.cfg
        phi = np.asarray(phi_meas, float)
        fresh = ~self._primed
        if fresh.any():
            self._hist[:, fresh] = phi[fresh]
            self._primed |= fresh
        self._hist = np.roll(self._hist, 1, axis=0)
        self._hist[0] = phi
        w = self._w
        omega = (self._hist[0] - self._hist[w]) / (w * self.dt)
        moved1 = np.abs(self._hist[0] - self._hist[1]) > 0.5 * ENCODER_Q  # an encoder count in the last period
        self._still = np.where(moved1, 0, self._still + 1)
        e = phi_ref - phi
        ae = np.abs(e)
        sgn = np.where(e >= 0, 1, -1).astype(np.int8)
        tol = math.radians(c.tolerance_deg)
        mode = self._mode
        self._timer += 1
        dir_out = self._dir.copy()
        u = np.full(self.n, U_CLOSED_V)
        brake = np.zeros(self.n, dtype=np.int8)

        # ---- coarse approach: fire the brake at the predicted stopping distance
        ap = mode == APPROACH
        if ap.any():
            v = np.maximum(omega * sgn, 0.0)  # speed toward the set-point
            d_stop = v * (self._delay + 0.5 * self.dt) + v * v / (2 * c.brake_decel_rad_s2)
            fire = ap & ((ae <= d_stop + math.radians(c.stop_margin_deg)) | (ae <= tol))
            drive = ap & ~fire
            if self._stall_n > 0:  # a valve that does not open at the planned command (dead band): open it further
                self._boost = np.where(
                    drive & (self._still >= self._stall_n),
                    np.minimum(self._boost + c.stall_ramp_V_per_s * self.dt, 10.0 - c.u_fast_V),
                    self._boost,
                )
            self._dir = np.where(drive, sgn, self._dir).astype(np.int8)
            dir_out = np.where(ap, self._dir, dir_out)
            u = np.where(drive, np.where(ae > math.radians(c.approach_deg), c.u_fast_V, c.u_slow_V) + self._boost, u)
            brake = np.where(fire, 1, brake)
            mode[fire] = SETTLE
            self._timer[fire] = 0
            if c.learn_delay:  # time the stop of a shaft fast enough to stop from one period to the next
                self._watch = np.where(fire, np.abs(omega) * self.dt > 3 * ENCODER_Q, self._watch)
        # ---- re-approach from rest: creep until the shaft breaks away, then catch it
        cr = mode == CREEP
        if cr.any():
            moved = cr & ((phi - self._phi_start) * self._dir > 0.5 * ENCODER_Q)
            self._t_break = np.where(moved & (self._t_break < 0), self._timer, self._t_break)
            since = np.where(self._t_break >= 0, self._timer - self._t_break, -1)
            creeping = cr & (self._t_break < 0)
            catching = cr & (since >= 0) & (since < self._catch_n)
            dir_out = np.where(creeping, self._dir, np.where(catching, -self._dir, dir_out))
            u = np.where(creeping, c.u_creep_V, u)
            brake = np.where(cr & (since >= self._after_n), 1, brake)
            stop = cr & (((since >= self._catch_n) & (since >= self._after_n)) | (self._timer >= self._timeout_n))
            mode[stop] = SETTLE
            self._timer[stop] = 0
        # ---- settle under the brake, then judge
        st = (mode == SETTLE) & ~cr
        if st.any():
            brake = np.where(st, 1, brake)
            if c.learn_delay:
                stopped = st & self._watch & ~moved1
                # stopped within the last period: the brake acted (timer - 1) periods after its command
                self._delay = np.where(stopped, np.maximum(self._timer - 1.5, 0.0) * self.dt, self._delay)
                self._delay_n = np.where(stopped, self._timer - 1, self._delay_n)
                self._watch &= ~stopped & (self._timer < self._watch_max_n)
            settle = self._settle_n
            if c.learn_delay:  # judge a stop only once the brake can have acted, and once it was timed
                settle = np.maximum(self._settle_n, self._delay_n + self._judge_n)
            judge = st & (self._timer >= settle) & ~(self._watch & (self._timer < self._settle_n + self._grace_n))
            if self._still_n > 0:  # judged before the brake grips, the stop would be released again: it never grips
                judge &= self._still >= self._still_n
            ok = judge & (ae <= tol)
            mode[ok] = DONE
            redo = judge & ~ok
            if redo.any():
                self._dir = np.where(redo, sgn, self._dir).astype(np.int8)
                mode[redo] = CREEP
                self._timer[redo] = 0
                self._t_break[redo] = -1
                self._phi_start = np.where(redo, phi, self._phi_start)
                brake = np.where(redo, 0, brake)
                dir_out = np.where(redo, self._dir, dir_out)
                u = np.where(redo, c.u_creep_V, u)
        # ---- done: hold on the brake with the exhaust closed
        dn = mode == DONE
        brake = np.where(dn, 1, brake)
        u = np.where(dn, U_CLOSED_V, u)
        self._mode = mode
        return dir_out.astype(np.int8), u, brake.astype(np.int8)
