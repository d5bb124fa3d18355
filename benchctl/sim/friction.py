"""Shaft mechanics and friction (thesis §3.2.2, eqs. 3.15–3.16; §3.3.1 for the Prony brake).

J φ̈ = T − f S(φ̇) − c φ̇ − T_load, with S the set-valued sign of eq. (3.16).
Dry friction is integrated with **true stick** (a hybrid Karnopp scheme,
D. Karnopp, J. Dyn. Sys. Meas. Control 107:100, 1985): a shaft at rest stays at
rest — exactly, not creeping — while the magnitude of the applied torque is
below the break-away torque; once moving, the kinetic level opposes the motion,
and a velocity that would cross zero inside a step is stopped at zero and the
stick test is made again.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit


@dataclass(frozen=True)
class MechanicsParams:
    """Inertia and the motor's own friction."""

    inertia_wheel_kgm2: float = 9.5e-6
    """Aluminium wheel on the shaft (thesis §3.3.1)."""
    inertia_rotor_kgm2: float = 1.0e-7
    """Rotor and vanes — estimate: a steel rotor of R ≈ 5.5 mm and L ≈ 16 mm is ≈ 1e-7, a hundredth of the wheel."""
    dry_friction_Nm: float = 1.0e-3
    """f of eq. (3.15): vane-tip and bearing friction of the motor — estimate."""
    viscous_Nm_s: float = 1.05e-5
    """c of eq. (3.15) — estimate, set to meet the datasheet free-running speeds (22 000 rpm at
    0.25 MPa, 27 000 rpm at 0.4 MPa) in ``protocols/torque_speed.yaml``
    (:mod:`benchctl.sim.calibration_record` has the figures)."""

    @property
    def inertia_kgm2(self) -> float:
        return self.inertia_wheel_kgm2 + self.inertia_rotor_kgm2


@dataclass(frozen=True)
class DiscBrakeParams:
    """Huco M.1701.2121 FSB001 disc brake (thesis §3.3.1)."""

    delay_s: float = 15e-3
    """Engage/release delay — estimate in 10–20 ms (the thesis gives no delay)."""
    holding_Nm: float = 0.5
    """Holding torque — estimate, 'far above motor stall torque' (≈ 0.03 N m)."""


@njit(cache=True, error_model="numpy")
def karnopp_step(omega, stuck, T_drive, T_static, T_kinetic, c, J, dt):
    """Advance the shaft speed by one step with true stick.

    Parameters
    ----------
    omega : float
        Speed at the start of the step [rad/s].
    stuck : bool
        Whether the shaft is stuck at the start of the step.
    T_drive : float
        Sum of all torques except dry and viscous friction [N m].
    T_static, T_kinetic : float
        Break-away and sliding levels of the total dry friction [N m].
    c, J : float
        Viscous coefficient [N m s] and inertia [kg m²].
    dt : float
        Step [s].

    Returns
    -------
    omega_new : float
        Speed at the end of the step [rad/s]; exactly 0 when stuck.
    stuck_new : bool
        Whether the shaft is stuck at the end of the step.
    """
    if stuck:
        if abs(T_drive) <= T_static:
            return 0.0, True
        s = 1.0 if T_drive > 0.0 else -1.0
        w = dt * (T_drive - s * T_kinetic) / J
        w = w / (1.0 + dt * c / J)
        if w * s <= 0.0:
            return 0.0, True
        return w, False
    s = 1.0 if omega > 0.0 else (-1.0 if omega < 0.0 else (1.0 if T_drive > 0.0 else -1.0))
    w = (omega + dt * (T_drive - s * T_kinetic) / J) / (1.0 + dt * c / J)
    if w * s <= 0.0:
        # the speed reaches zero inside the step: stop and test for stick
        if abs(T_drive) <= T_static:
            return 0.0, True
        s2 = 1.0 if T_drive > 0.0 else -1.0
        w = dt * (T_drive - s2 * T_kinetic) / J / (1.0 + dt * c / J)
        if w * s2 <= 0.0:
            return 0.0, True
        return w, False
    return w, False
