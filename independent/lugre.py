"""The shaft with LuGre bristle friction: a second friction law and a second integrator.

:mod:`independent.shaft` treats dry friction as a switch (true stick, then slip with a fixed sign),
as the calibration's own shaft model does. A real contact is not a switch: its asperities deflect
like bristles before they slip, its break-away level depends on how fast the torque rises, and its
friction lags the speed. The LuGre model (C. Canudas de Wit, H. Olsson, K. J. Åström and
P. Lischinsky, "A new model for control of systems with friction", IEEE Transactions on Automatic
Control 40(3), 1995, 419–425) writes this with one internal state, the mean bristle deflection z::

    ż = φ̇ − σ₀ |φ̇| z / g(φ̇)
    F = σ₀ z + σ₁ ż + c φ̇
    J φ̈ = T_drive(t) + T_pos(φ) − F

    g(φ̇) = F_k + Σ_i ΔF_i exp(−(φ̇ / v_i)²)

``F_k`` is the sliding dry friction of motor, Prony brake and NPS load together; each ``ΔF_i`` is
an excess at rest that decays with speed (the brake's static minus kinetic level and the NPS
load's, at :data:`CONTACT_SPEED_RAD_S`; a static excess of the motor at the same speed; a
Stribeck excess at its own speed). In steady sliding z = g/σ₀ sign(φ̇) and the friction is
``g(φ̇) sign(φ̇) + c φ̇``: the same static map as the switch model's, so a record of a clean shaft
is one the calibration's model describes, up to the bristles' dynamics. Under a held torque the
shaft moves a few bristle deflections (z is at most :data:`PRESLIDING_RAD`; part of LuGre's presliding
motion is plastic) and rests, well within one encoder count.

Integration: ``scipy.integrate.solve_ivp`` with the implicit Radau method on the whole record (the
bristle equation is stiff while sliding: its rate σ₀|φ̇|/g ≈ |φ̇|/:data:`PRESLIDING_RAD` is about
3·10⁴ s⁻¹ at 10 rad/s), with an analytic Jacobian; the samples are read at the sample instants.
Nothing here is imported from ``benchctl`` or ``analysis``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from independent.shaft import Effects, Model, Shaft

#: presliding deflection of the bristles under the break-away torque [rad]: σ₀ = F_s / PRESLIDING_RAD.
#: *Chosen* a tenth of an encoder count at 2000 counts/rev (3.1e-3 rad): the compliance of a
#: rubbing contact, invisible to the encoder, as on the bench the data imitate
PRESLIDING_RAD = 3e-4
#: damping ratio of the bristles' presliding oscillation, σ₁ = 2 ζ √(σ₀ J). *Chosen* 0.5, the value
#: of the example in Canudas de Wit et al. 1995 (σ₀ = 10⁵ N/m, σ₁ = √10⁵ N s/m on 1 kg)
BRISTLE_DAMPING_RATIO = 0.5
#: speed over which a dry contact's static excess decays to its sliding level [rad/s]: *chosen* 0.1,
#: below one encoder count per 10 ms, so the declared static and kinetic levels of the brake and load
#: are what the shaft shows at rest and while sliding
CONTACT_SPEED_RAD_S = 0.1
#: integrator tolerances: relative, and absolute on φ [rad], φ̇ [rad/s], z [rad]
RTOL = 1e-8
ATOL = (1e-10, 1e-8, 1e-11)
#: longest integrator step [s]: shorter than the drive's 3 ms edges
MAX_STEP_S = 1e-3

#: the effects this generator models (the others need the switch model's phases: backlash) or
#: modulate the friction levels (position-dependent, asymmetric, √-speed friction)
SUPPORTED = ("clean", "torque_offset", "coulomb_friction", "stribeck_friction", "torque_ripple", "periodic_torque")


class LuGre:
    """The right-hand side and Jacobian of one shaft with LuGre friction.

    Parameters
    ----------
    shaft : Shaft
        Inertia, viscous coefficient and the dry levels of motor, brake and load.
    effects : Effects
        Offset, static and Stribeck excess, periodic torques; the others must be off.
    drive : callable
        Drive torque [N m] at time t (:class:`independent.drive.Drive`).
    """

    def __init__(self, shaft: Shaft, effects: Effects, drive):
        if effects.pos_friction or effects.asym_rel or effects.sqrt_coef or effects.backlash_rad:
            raise ValueError(
                "the LuGre generator models a torque offset, a static or Stribeck excess and periodic torques only"
            )
        self.s, self.drive = shaft, drive
        self._pos = Model(shaft, effects, drive)
        self.Fk = shaft.kinetic_Nm
        excess = shaft.static_Nm - shaft.kinetic_Nm + effects.static_excess_Nm
        self.terms = [(excess, CONTACT_SPEED_RAD_S)]
        if effects.stribeck_excess_Nm:
            self.terms.append((effects.stribeck_excess_Nm, effects.stribeck_speed_rad_s))
        self.Fs = self.Fk + sum(a for a, _ in self.terms)
        self.sigma0 = self.Fs / PRESLIDING_RAD
        self.sigma1 = 2.0 * BRISTLE_DAMPING_RATIO * math.sqrt(self.sigma0 * shaft.J)

    def g(self, om: float) -> tuple[float, float]:
        """The steady-state dry friction at speed ``om`` and its derivative."""
        g, dg = self.Fk, 0.0
        for a, v in self.terms:
            e = a * math.exp(-((om / v) ** 2))
            g += e
            dg += -2.0 * om / (v * v) * e
        return g, dg

    def rhs(self, t: float, y: np.ndarray) -> list[float]:
        phi, om, z = y
        g, _ = self.g(om)
        zd = om - self.sigma0 * abs(om) * z / g
        F = self.sigma0 * z + self.sigma1 * zd + self.s.c * om
        T = self.drive.value(t) + float(self._pos.t_pos(phi)) - F
        return [om, T / self.s.J, zd]

    def jac(self, t: float, y: np.ndarray) -> np.ndarray:
        phi, om, z = y
        g, dg = self.g(om)
        s0, s1, J = self.sigma0, self.sigma1, self.s.J
        sg = 1.0 if om > 0 else -1.0 if om < 0 else 0.0
        # ż = ω − σ₀|ω| z / g(ω)
        dzd_dom = 1.0 - s0 * z * (sg * g - abs(om) * dg) / (g * g)
        dzd_dz = -s0 * abs(om) / g
        h = 1e-7
        dTpos = (float(self._pos.t_pos(phi + h)) - float(self._pos.t_pos(phi - h))) / (2 * h)
        dF_dom = s1 * dzd_dom + self.s.c
        dF_dz = s0 + s1 * dzd_dz
        return np.array(
            [
                [0.0, 1.0, 0.0],
                [dTpos / J, -dF_dom / J, -dF_dz / J],
                [0.0, dzd_dom, dzd_dz],
            ]
        )


def simulate_lugre(shaft: Shaft, effects: Effects, drive, t: np.ndarray, phi0: float = 0.0) -> dict:
    """The shaft angle at the sample instants ``t`` [s], from rest at ``phi0`` with relaxed bristles.

    Parameters
    ----------
    shaft : Shaft
        The shaft (:class:`independent.shaft.Shaft`).
    effects : Effects
        Its effects (:data:`SUPPORTED` only).
    drive : callable
        The drive torque (:class:`independent.drive.Drive`).
    t : numpy.ndarray
        Sample instants [s], increasing, from 0.
    phi0 : float, optional
        Angle at t = 0 [rad].

    Returns
    -------
    dict
        ``phi`` [rad] and ``omega`` [rad/s] at ``t``, the bristle deflection ``z`` [rad], the model's
        ``sigma0_Nm_per_rad`` and ``sigma1_Nm_s_per_rad``, and the right-hand side's evaluations ``nfev``.
    """
    m = LuGre(shaft, effects, drive)
    sol = solve_ivp(
        m.rhs,
        (0.0, float(t[-1]) + 1e-9),
        [float(phi0), 0.0, 0.0],
        method="Radau",
        jac=m.jac,
        t_eval=t,
        rtol=RTOL,
        atol=ATOL,
        max_step=MAX_STEP_S,
    )
    if not sol.success:
        raise RuntimeError(f"LuGre integration failed: {sol.message}")
    return {
        "phi": sol.y[0],
        "omega": sol.y[1],
        "z": sol.y[2],
        "sigma0_Nm_per_rad": m.sigma0,
        "sigma1_Nm_s_per_rad": m.sigma1,
        "nfev": int(sol.nfev),
    }
