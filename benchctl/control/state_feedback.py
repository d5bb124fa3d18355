"""State-feedback positioning controller with a Kalman observer and integral action (thesis §5.2.2).

Design (done once, when the controller is built)
------------------------------------------------
1. **Model.** The linear model identified by ``benchctl identify`` (the file named by
   ``model_file``; the protocol names it, so a run does not depend on what else is in
   ``runs/``): valve command [V] →
   shaft angle [rad], identified on the speed around a turning operating point
   and saved with the integrator. It is brought to the 1 kHz loop rate: a model
   sampled at Ts ≠ 1 ms is converted to continuous time by the matrix logarithm
   and re-discretised with a zero-order hold (``control.c2d``).
2. **Delay.** ``input_delay_ms`` (default 0; ``null`` takes the model's identified
   delay — on the simulator the 0.7 m model shows ≈ 30 ms, mostly the valve's low-opening
   dead zone rather than a dead time, and compensating it degrades the loop) is appended to the model as a chain of unit delays on the input,
   so the observer *predicts* the shaft state at the time the command will act:
   state feedback on the predicted state is the state-space form of a Smith
   predictor (Åström & Hägglund 2006, §7.8) and keeps the designed damping
   despite the dead time.
3. **Integral action.** The model is augmented with ``x_i[k+1] = x_i[k] + T·(r − y)``
   and the gain K = [K_x, K_i] comes from ``control.dlqr`` (weights ``q_angle``,
   ``q_speed``, ``q_integral``, ``r_input``) or ``control.place`` (``poles_hz``,
   mapped to z = exp(−2π f T)).
4. **Observer.** Steady-state Kalman gain from ``control.dlqe`` with process noise
   ``process_noise`` on the input and the encoder's quantisation noise
   (q²/12, q = 0.18°) as the measurement noise.

Mapping onto the valves (as :mod:`benchctl.control.pid`)
-------------------------------------------------------
The control signal v [V] (signed) chooses the side by its sign (hysteresis
``hysteresis_deg`` converted with the position gain) and opens the exhaust by
|v|: u = 5 V + ``u_open_V`` + |v|, saturated at ``u_max_V``; inside
``deadband_deg`` the exhaust is closed and the integrator frozen. The
integrator only runs inside ``integral_zone_deg`` and is clamped to
``integral_limit_V``; the observer is fed the *applied* (saturated) command so
it does not wind up.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from benchctl.signals import SAMPLE_PERIOD_S

U_CLOSED_V = 5.0
ENCODER_Q_RAD = 2 * math.pi / 2000


class StateFeedbackConfig(BaseModel):
    """Protocol section ``controller:`` for ``kind: state_feedback``."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["state_feedback"] = "state_feedback"
    model_file: str = Field(
        ..., description="identified model (model.json written by benchctl identify RUN --save FILE)"
    )
    design: Literal["lqr", "place"] = Field("lqr", description="gain design: 'lqr' (dlqr) or 'place' (pole placement)")
    q_angle: float = Field(1.0, ge=0, le=1e12, description="LQR weight on the angle [1/rad^2]")
    q_speed: float = Field(0.0, ge=0, le=1e12, description="LQR weight on the other model states")
    q_integral: float = Field(10.0, ge=0, le=1e12, description="LQR weight on the integral of the error")
    r_input: float = Field(1.0, ge=1e-12, le=1e12, description="LQR weight on the valve command [1/V^2]")
    poles_hz: Optional[list[Annotated[float, Field(gt=0, le=500)]]] = Field(
        None, description="closed-loop poles for design: place, as bandwidths [Hz] (one per augmented state)"
    )
    process_noise: float = Field(1.0, ge=1e-12, le=1e6, description="Kalman: input-noise variance [V^2]")
    input_delay_ms: Optional[int] = Field(
        0,
        ge=0,
        le=200,
        description="input dead time compensated by prediction [ms]; null: the model's identified delay",
    )
    integral_zone_deg: float = Field(5.0, gt=0, le=1e9, description="integrate only while |error| is below this [deg]")
    integral_limit_V: float = Field(0.3, ge=0, le=5, description="clamp on the integral term [V]")
    u_open_V: float = Field(0.0, ge=0, le=5, description="offset above 5 V applied while moving [V]")
    u_max_V: float = Field(5.7, gt=5, le=10, description="upper limit of the valve command [V]")
    hysteresis_deg: float = Field(0.1, ge=0, le=10, description="side-switching band, in degrees of error")
    deadband_deg: float = Field(0.3, ge=0, le=10, description="|error| below which the exhaust is closed")

    @field_validator("model_file")
    @classmethod
    def _exists(cls, v):
        if not Path(v).is_file():
            raise ValueError(f"model file {v!r} not found (write one with: benchctl identify RUN --save {v})")
        return v

    @model_validator(mode="after")
    def _check(self) -> "StateFeedbackConfig":
        if U_CLOSED_V + self.u_open_V > self.u_max_V:
            raise ValueError(f"u_open_V={self.u_open_V} puts the moving command above u_max_V={self.u_max_V}")
        if self.design == "place":
            if not self.poles_hz:
                raise ValueError("design: place needs poles_hz")
            if any(p <= 0 for p in self.poles_hz):
                raise ValueError("poles_hz must be positive bandwidths [Hz]")
        return self


def _to_1khz(model, dt: float):
    """Discrete model at the loop period ``dt`` (ZOH) and its pure delay [samples of dt].

    Uses :func:`benchctl.models.convert.d2c` (ZOH inverse; a polynomial model's
    ``nk - 1`` pure delay comes back as ``input_delay``), then ``control.c2d``.
    """
    import control
    from benchctl.models.convert import d2c

    if abs(model.Ts - dt) < 1e-12:
        sys = model.to_ss()
        return (np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D)), 0
    cm = d2c(model)
    d = control.c2d(control.ss(cm.A, cm.B, cm.C, cm.D), dt, method="zoh")
    delay = int(round(float(getattr(cm, "input_delay", 0.0) or 0.0) / dt))
    return (np.asarray(d.A), np.asarray(d.B), np.asarray(d.C), np.asarray(d.D)), delay


def design(cfg: StateFeedbackConfig, dt: float = SAMPLE_PERIOD_S) -> dict:
    """Gains of the controller: ``{"A","B","C","K","Ki","L"}`` of the delay-augmented 1 kHz model.

    Parameters
    ----------
    cfg : StateFeedbackConfig
        The controller section; its ``model_file`` is loaded (:func:`benchctl.models.io.load_model`).
    dt : float, optional
        Loop period, in s. Default :data:`benchctl.signals.SAMPLE_PERIOD_S` (1 ms). The input delay is
        appended as ``input_delay_ms`` (or the model's delay) unit delays of one period each.

    Returns
    -------
    dict
        ``A``, ``B``, ``C``: the delay-augmented discrete model (input in V, output the shaft angle in rad);
        ``K``: the state-feedback gain, shape (1, N); ``Ki``: the integral gain (float); ``L``: the steady-state
        Kalman gain, shape (N, 1).
    """
    import control
    from benchctl.models.io import load_model

    path = cfg.model_file
    model = load_model(path)
    (A, B, C, D), model_delay = _to_1khz(model, dt)
    # output in rad (the identified models are saved in the units of the 'phi' column, rad)
    n = A.shape[0]
    d = cfg.input_delay_ms if cfg.input_delay_ms is not None else model_delay
    if d:
        # x+ = A x + B z_d ; z_1+ = u ; z_j+ = z_{j-1}
        Aa = np.zeros((n + d, n + d))
        Aa[:n, :n] = A
        Aa[:n, n + d - 1 : n + d] = B
        for j in range(1, d):
            Aa[n + j, n + j - 1] = 1.0
        Ba = np.zeros((n + d, 1))
        Ba[n, 0] = 1.0
        Ca = np.hstack([C, np.zeros((1, d))])
        A, B, C = Aa, Ba, Ca
    N = A.shape[0]
    # integral augmentation: xi+ = xi - dt*C x  (r enters separately)
    Ai = np.block([[A, np.zeros((N, 1))], [-dt * C, np.ones((1, 1))]])
    Bi = np.vstack([B, [[0.0]]])
    if cfg.design == "lqr":
        Q = np.eye(N + 1) * cfg.q_speed
        # weight the angle output and the integral
        Q += cfg.q_angle * (np.vstack([C.T, [[0.0]]]) @ np.hstack([C, [[0.0]]]))
        Q[-1, -1] = cfg.q_integral
        Q += 1e-9 * np.eye(N + 1)
        K, _, _ = control.dlqr(Ai, Bi, Q, np.array([[cfg.r_input]]))
    else:
        poles = list(cfg.poles_hz)
        if len(poles) < N + 1:
            poles = poles + [poles[-1] * (1.0 + 0.05 * (i + 1)) for i in range(N + 1 - len(poles))]
        zp = [math.exp(-2 * math.pi * f * dt) for f in poles[: N + 1]]
        zp = [z * (1 - 1e-3 * i) for i, z in enumerate(zp)]  # distinct for place
        K = control.place(Ai, Bi, zp)
    K = np.asarray(K, float).reshape(1, -1)
    Rn = ENCODER_Q_RAD**2 / 12.0
    Lk, _, _ = control.dlqe(A, B, C, np.array([[cfg.process_noise]]), np.array([[Rn]]))
    return {"A": A, "B": B, "C": C, "K": K[:, :N], "Ki": float(K[0, N]), "L": np.asarray(Lk, float)}


def equilibrium_direction(A, B, C) -> np.ndarray:
    """Equilibrium state per unit angle: (A - I) x_r + B u_r = 0, C x_r = 1 (u_r = 0 for an
    integrating plant); the reference and the observer's initial state lie along it.

    Parameters
    ----------
    A : numpy.ndarray
        Discrete state matrix, shape (N, N).
    B : numpy.ndarray
        Input matrix, shape (N, 1).
    C : numpy.ndarray
        Output matrix, shape (1, N) (output: the angle in rad).

    Returns
    -------
    numpy.ndarray
        The state x_r, shape (N,), in the least-squares sense.
    """
    N = A.shape[0]
    M = np.block([[A - np.eye(N), B], [C, np.zeros((1, 1))]])
    rhs = np.zeros(N + 1)
    rhs[-1] = 1.0
    sol = np.linalg.lstsq(M, rhs, rcond=None)[0]
    return sol[:N]


def runtime_gains(cfg: StateFeedbackConfig, dt: float = SAMPLE_PERIOD_S) -> dict:
    """Everything the run-time update uses: :func:`design` plus ``nx`` (:func:`equilibrium_direction`).

    The rig path writes these to the PLC (contract version 3); ``StateFeedbackController(cfg, n,
    gains=...)`` rebuilds the controller from them without the model file.

    Parameters
    ----------
    cfg : StateFeedbackConfig
        The controller section (see :func:`design`).
    dt : float, optional
        Loop period, in s. Default :data:`benchctl.signals.SAMPLE_PERIOD_S` (1 ms).

    Returns
    -------
    dict
        The dict of :func:`design` with ``nx``, shape (N,), added.
    """
    g = design(cfg, dt)
    g["nx"] = equilibrium_direction(g["A"], g["B"], g["C"])
    return g


class StateFeedbackController:
    """Vectorised observer-based state feedback with integral action (1 kHz).

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> from benchctl.models.polynomial import PolyModel
    >>> from benchctl.models.io import save_model
    >>> f = os.path.join(tempfile.mkdtemp(), "model.json")
    >>> _ = save_model(f, PolyModel("arx", (2, 1, 1), 0.001, A=[1, -1.9, 0.9], B=[0, 0.001]))
    >>> c = StateFeedbackController(StateFeedbackConfig(model_file=f), n=1)
    >>> d, u, b = c.step(np.array([0.0]), np.radians([30.0]))
    >>> int(d[0]), bool(u[0] > 5.0), int(b[0])
    (1, True, 0)

    ``gains`` (the dict of :func:`runtime_gains`: A, B, C, K, Ki, L and optionally nx) builds the
    controller from already designed matrices instead of designing it from ``cfg.model_file``;
    only the run-time scalars of ``cfg`` are used then.
    """

    def __init__(self, cfg: StateFeedbackConfig, n: int, dt_s: float = SAMPLE_PERIOD_S, gains: Optional[dict] = None):
        self.cfg = cfg
        self.n = n
        self.dt = dt_s
        g = design(cfg, dt_s) if gains is None else gains
        self.A, self.B, self.C = (np.ascontiguousarray(g[k], dtype=float) for k in ("A", "B", "C"))
        self.K, self.L = np.ascontiguousarray(g["K"], dtype=float), np.ascontiguousarray(g["L"], dtype=float)
        self.Ki = float(g["Ki"])
        # angle gain [V/rad] of the law, used to express the hysteresis band in volts
        self._kp = None
        N = self.A.shape[0]
        self._nx = (
            equilibrium_direction(self.A, self.B, self.C)
            if g.get("nx") is None
            else np.ascontiguousarray(g["nx"], dtype=float).reshape(N)
        )
        self._x = np.zeros((n, N))
        self._xi = np.zeros(n)
        self._u_prev = np.zeros(n)
        self._dir = np.zeros(n, dtype=np.int8)
        self._init = np.zeros(n, dtype=bool)

    def reset(self, mask: np.ndarray, phi_meas: np.ndarray | None = None) -> None:
        """Clear the observer, integrator and side choice of the trials in ``mask``.

        Parameters
        ----------
        mask : numpy.ndarray of bool
            Trials to reset, shape (n,).
        phi_meas : numpy.ndarray, optional
            Measured shaft angle of every trial, shape (n,), in rad; the observer of the trials in ``mask`` is put
            at rest on it. Default: none, the next :meth:`step` does that with its measurement.
        """
        mask = np.asarray(mask, bool)
        self._x[mask] = 0.0
        self._xi[mask] = 0.0
        self._u_prev[mask] = 0.0
        self._dir[mask] = 0
        self._init[mask] = False
        if phi_meas is not None:
            self._set_angle(mask, phi_meas)

    def _set_angle(self, mask, phi):
        # put the observer at rest on the measured angle (the equilibrium state with C x = phi)
        self._x[mask] = np.outer(np.asarray(phi, float)[mask], self._nx)
        self._init[mask] = True

    def step(self, phi_meas: np.ndarray, phi_ref: np.ndarray):
        """One controller tick: observer update, control law, then the observer's prediction with the applied command.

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
        phi = np.asarray(phi_meas, float)
        if (~self._init).any():
            self._set_angle(~self._init, phi)
        # observer update with the measurement, then the control law on the estimate
        y_hat = (self._x @ self.C.T)[:, 0]
        self._x += (self.L @ (phi - y_hat)[None, :]).T
        e = phi_ref - phi
        e_deg = np.degrees(e)
        inside = np.abs(e_deg) < c.deadband_deg
        zone = np.abs(e_deg) < c.integral_zone_deg
        Ki = self.Ki
        # integral of the error, in the units of the augmented state (rad s)
        self._xi = np.where(inside, self._xi, self._xi + self.dt * e)
        self._xi = np.where(zone, self._xi, 0.0)
        if Ki != 0:
            lim = c.integral_limit_V / abs(Ki)
            np.clip(self._xi, -lim, lim, out=self._xi)
        # error coordinates: the integrating plant needs no feed-forward; shift the angle by r
        x_err = self._x - np.outer(phi_ref, self._nx)
        v = -(x_err @ self.K.T)[:, 0] - Ki * self._xi  # u = -K [x - x_r; x_i] (dlqr convention)
        v = np.where(np.isfinite(v), v, 0.0)
        if self._kp is None:
            self._kp = abs(float((self.K @ self._nx)[0]))
        band = self._kp * math.radians(c.hysteresis_deg)
        new_dir = np.where(v > band, 1, np.where(v < -band, -1, self._dir)).astype(np.int8)
        new_dir = np.where(new_dir == 0, np.where(e >= 0, 1, -1), new_dir).astype(np.int8)
        self._dir = new_dir
        u = np.minimum(U_CLOSED_V + c.u_open_V + np.abs(v), c.u_max_V)
        u = np.where(inside, U_CLOSED_V, u)
        # the model's input is the signed valve opening actually applied
        applied = np.where(inside, 0.0, new_dir * (u - U_CLOSED_V))
        self._x = (self._x @ self.A.T) + (self.B @ applied[None, :]).T
        return new_dir.copy(), u, np.zeros(self.n, dtype=np.int8)
