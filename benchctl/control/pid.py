"""PID positioning controller (thesis §5.2.1), sampled at 1 kHz with zero-order hold.

The controller maps the angle error onto the bench's three actuators the way
the thesis' PLC does:

* the **directional valves** choose the side from the sign of the PID output
  ``v``, with a hysteresis band of ``kp · hysteresis_deg`` around zero so that the
  3/2 valves do not chatter. When the derivative term asks to slow down, ``v``
  changes sign before the error does and the other inlet is supplied: that is
  the brake of this valve topology (closing the exhaust alone leaves the motor
  pumping into the exhaust line's compliance);
* the **proportional exhaust valve** throttles the flow: ``u_prop = 5 V + u_open_V
  + |v|``, saturated at ``u_max_V`` (5 V is closed, §3.3.1);
* inside ``deadband_deg`` the exhaust is closed and the integrator frozen while the
  side stays energised, so both motor ports sit at supply pressure — the stiff
  hold of §3.2.4 — and dry friction holds the shaft.

The same parameters are written to the PLC by the rig backend, so the loop is
identical on both backends.
"""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from benchctl.signals import SAMPLE_PERIOD_S

U_CLOSED_V = 5.0
"""Proportional valve command at which the Camozzi LRWA is closed (thesis §3.3.1)."""


class PidConfig(BaseModel):
    """Protocol section ``controller:`` for ``kind: pid``. Gains act on the error in degrees."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["pid"] = "pid"
    kp_V_per_deg: float = Field(..., ge=0, le=100, description="proportional gain [V/deg]")
    ki_V_per_deg_s: float = Field(0.0, ge=0, le=1000, description="integral gain [V/(deg s)]")
    kd_V_s_per_deg: float = Field(0.0, ge=0, le=10, description="derivative gain [V s/deg]")
    derivative_filter_hz: float = Field(50.0, gt=0, le=500, description="first-order filter on the derivative [Hz]")
    integral_limit_V: float = Field(1.0, ge=0, le=5, description="anti-windup clamp on the integral term [V]")
    integral_zone_deg: float = Field(
        1e9, gt=0, description="integrate only while |error| is below this [deg]; the integrator is cleared outside (conditional integration)")
    u_open_V: float = Field(0.0, ge=0, le=5, description="offset above 5 V applied while moving [V]")
    u_max_V: float = Field(10.0, gt=5, le=10, description="upper limit of the valve command [V]")
    hysteresis_deg: float = Field(0.1, ge=0, le=10, description="band of the PID output, in degrees of error, before the directional valves switch side")
    deadband_deg: float = Field(0.0, ge=0, le=10, description="|error| below which the valves are closed")

    @model_validator(mode="after")
    def _offset_below_max(self) -> "PidConfig":
        if U_CLOSED_V + self.u_open_V > self.u_max_V:
            raise ValueError(
                f"u_open_V={self.u_open_V} puts the moving command above u_max_V={self.u_max_V}"
            )
        return self


class PidController:
    """Vectorised discrete PID: one instance drives ``n`` trials at once.

    Discretisation: backward Euler for the integral, a first-order filtered
    derivative (Tustin-free, bilinear-equivalent at 1 kHz) on the measured angle
    so that set-point steps do not kick (Åström & Hägglund, *Advanced PID
    Control*, 2006, §3.3).

    Examples
    --------
    >>> import numpy as np
    >>> c = PidController(PidConfig(kp_V_per_deg=1.0), n=2)
    >>> d, u, b = c.step(np.array([0.0, 0.0]), np.radians([10.0, -10.0]))
    >>> d.tolist(), u.tolist()
    ([1, -1], [10.0, 10.0])
    >>> d, u, b = c.step(np.radians([10.0, -10.0]), np.radians([10.0, -10.0]))  # arrived
    >>> d.tolist(), u.tolist()
    ([1, -1], [5.0, 5.0])
    """

    def __init__(self, cfg: PidConfig, n: int, dt_s: float = SAMPLE_PERIOD_S):
        self.cfg = cfg
        self.n = n
        self.dt = dt_s
        self.reset(np.ones(n, dtype=bool))

    def reset(self, mask: np.ndarray, phi_meas: np.ndarray | None = None) -> None:
        """Clear integrator and derivative state for the trials in ``mask``."""
        if not hasattr(self, "_i"):
            self._i = np.zeros(self.n)
            self._d = np.zeros(self.n)
            self._phi_prev = np.full(self.n, np.nan)
            self._dir = np.zeros(self.n, dtype=np.int8)
        self._i[mask] = 0.0
        self._d[mask] = 0.0
        self._dir[mask] = 0
        self._phi_prev[mask] = np.nan if phi_meas is None else np.degrees(phi_meas[mask])

    def step(self, phi_meas: np.ndarray, phi_ref: np.ndarray):
        """One 1 ms controller tick. Returns ``(dir, u_prop_V, brake)`` arrays."""
        c = self.cfg
        e_deg = np.degrees(phi_ref - phi_meas)
        phi_deg = np.degrees(phi_meas)
        prev = np.where(np.isnan(self._phi_prev), phi_deg, self._phi_prev)
        self._phi_prev = phi_deg.copy()
        # filtered derivative of -phi (derivative on measurement)
        a = self.dt * 2 * np.pi * c.derivative_filter_hz
        a = a / (1.0 + a)
        dphi = (phi_deg - prev) / self.dt
        self._d += a * (-dphi - self._d)

        inside = np.abs(e_deg) < c.deadband_deg
        if c.ki_V_per_deg_s > 0:
            zone = np.abs(e_deg) < c.integral_zone_deg
            self._i = np.where(inside, self._i, self._i + c.ki_V_per_deg_s * e_deg * self.dt)
            self._i = np.where(zone, self._i, 0.0)
            np.clip(self._i, -c.integral_limit_V, c.integral_limit_V, out=self._i)
        v = c.kp_V_per_deg * e_deg + self._i + c.kd_V_s_per_deg * self._d

        band = c.kp_V_per_deg * c.hysteresis_deg
        new_dir = np.where(v > band, 1, np.where(v < -band, -1, self._dir)).astype(np.int8)
        # at the very start (no side chosen yet) take the side of the error
        new_dir = np.where(new_dir == 0, np.where(e_deg >= 0, 1, -1), new_dir).astype(np.int8)
        self._dir = new_dir
        u = np.minimum(U_CLOSED_V + c.u_open_V + np.abs(v), c.u_max_V)
        u = np.where(inside, U_CLOSED_V, u)
        brake = np.zeros(self.n, dtype=np.int8)
        return new_dir.copy(), u, brake
