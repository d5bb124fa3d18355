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

import math
from typing import Literal

import numpy as np
from numba import njit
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
        1e9,
        gt=0,
        le=1e9,
        description="integrate only while |error| is below this [deg]; the integrator is cleared outside (conditional integration); 1e9: always",
    )
    u_open_V: float = Field(0.0, ge=0, le=5, description="offset above 5 V applied while moving [V]")
    u_max_V: float = Field(10.0, gt=5, le=10, description="upper limit of the valve command [V]")
    hysteresis_deg: float = Field(
        0.1,
        ge=0,
        le=10,
        description="band of the PID output, in degrees of error, before the directional valves switch side",
    )
    deadband_deg: float = Field(0.0, ge=0, le=10, description="|error| below which the valves are closed")

    @model_validator(mode="after")
    def _offset_below_max(self) -> "PidConfig":
        if U_CLOSED_V + self.u_open_V > self.u_max_V:
            raise ValueError(f"u_open_V={self.u_open_V} puts the moving command above u_max_V={self.u_max_V}")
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
        """Clear integrator and derivative state for the trials in ``mask``.

        Parameters
        ----------
        mask : numpy.ndarray of bool
            Trials to reset, shape (n,). Their side choice is cleared too.
        phi_meas : numpy.ndarray, optional
            Measured shaft angle of every trial, shape (n,), in rad; the trials in ``mask`` take it as the
            previous angle of the derivative. Default: none, the first :meth:`step` uses its own measurement
            (no derivative kick).
        """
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
        """One 1 ms controller tick. Returns ``(dir, u_prop_V, brake)`` arrays.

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
            Brake command per trial, shape (n,); always 0 (this controller does not use the brake).
        """
        c = self.cfg
        e_deg = np.degrees(phi_ref - phi_meas)
        phi_deg = np.degrees(phi_meas)
        # filtered derivative of -phi (derivative on measurement)
        a = self.dt * 2 * np.pi * c.derivative_filter_hz
        a = a / (1.0 + a)
        u = np.empty(self.n)
        _pid_tick(
            e_deg,
            phi_deg,
            self._phi_prev,
            self._d,
            self._i,
            self._dir,
            u,
            self.dt,
            a,
            c.kp_V_per_deg,
            c.ki_V_per_deg_s,
            c.kd_V_s_per_deg,
            c.integral_limit_V,
            c.integral_zone_deg,
            c.u_open_V,
            c.u_max_V,
            c.kp_V_per_deg * c.hysteresis_deg,
            c.deadband_deg,
        )
        return self._dir.copy(), u, np.zeros(self.n, dtype=np.int8)


@njit(cache=True, nogil=True, error_model="numpy")
def _pid_tick(e_deg, phi_deg, phi_prev, d, i, dirs, u, dt, a, kp, ki, kd, i_lim, i_zone, u_open, u_max, band, deadband):
    """The PID law of :meth:`PidController.step` for every trial, updating its state arrays in place.

    A compiled loop over the trials (the same expressions, in the same order, as the array form it
    replaced: identical results, ≈ 20× faster for a 250-trial batch, whose controller tick took 8 % of
    a campaign's time in NumPy).
    """
    for r in range(e_deg.shape[0]):
        e = e_deg[r]
        p = phi_deg[r]
        prev = p if math.isnan(phi_prev[r]) else phi_prev[r]
        phi_prev[r] = p
        dphi = (p - prev) / dt
        d[r] += a * (-dphi - d[r])
        inside = abs(e) < deadband
        if ki > 0:
            if not inside:
                i[r] = i[r] + ki * e * dt
            if not abs(e) < i_zone:
                i[r] = 0.0
            i[r] = min(max(i[r], -i_lim), i_lim)
        v = kp * e + i[r] + kd * d[r]
        nd = 1 if v > band else (-1 if v < -band else dirs[r])
        if nd == 0:  # at the very start (no side chosen yet) take the side of the error
            nd = 1 if e >= 0 else -1
        dirs[r] = nd
        u[r] = U_CLOSED_V if inside else min(U_CLOSED_V + u_open + abs(v), u_max)
