"""Re-initialise simulator rows from a measured bench state (multiple-shooting replay).

Calibration replays measured valve commands through :class:`benchctl.sim.Simulator`
on short windows, each started from the state measured at its first sample:
shaft angle (encoder), speed (encoder difference), the three motor-port pressures
(``p_a``, ``p_exhaust``, ``p_b``) and the valve states implied by the command
history. :func:`init_from_measurement` writes such a state into rows of the
simulator, consistent with the kernel's state layout (:mod:`benchctl.sim.model`):

* motor port nodes at the measured pressures, chambers open to a port at that
  port's pressure, a sealed chamber at the pressure of the port it last left
  (looking back against the direction of motion), masses p V / (R T);
* tube segments on a linear profile from the valve-end pressure (if measured,
  else the motor-end pressure) to the motor-end pressure, interface flows zero;
* shaft at rest and stuck when the measured speed is zero;
* directional spools, proportional spool position and brake as given.
"""

from __future__ import annotations

import math

import numpy as np

from benchctl.sim import model as _m

__all__ = ["init_from_measurement"]


def _sealed_source(phi: float, k: int, P: np.ndarray, back: float) -> int:
    """Port a sealed chamber k came from: step its angle back against the motion until it overlaps a port."""
    g = P[_m.P_GAMMA]
    for i in range(1, 73):
        th = phi + g * k + back * i * (g / 24.0)
        o = _m._port_of(th, g, P[_m.P_WA0], P[_m.P_WA1], P[_m.P_WE0], P[_m.P_WE1], P[_m.P_WB0], P[_m.P_WB1])
        if o >= 0:
            return int(o)
    return -1


def init_from_measurement(
    sim,
    phi,
    omega,
    p_a,
    p_exhaust,
    p_b,
    spool_a,
    spool_b,
    u_eff,
    brake=None,
    phi_wheel=None,
    direction=None,
    p_valve=None,
    p_supply=None,
    rows=None,
) -> None:
    """Write a measured state into rows of ``sim`` (all rows, or ``rows``); every argument has one value per row.

    ``phi`` motor shaft angle [rad]; ``phi_wheel`` encoder-wheel angle (default ``phi``; differs only with
    backlash); ``omega`` [rad/s] (0 → at rest, stuck); ``p_a``, ``p_exhaust``, ``p_b`` motor-end port
    pressures [Pa abs]; ``spool_a``/``spool_b`` directional spool positions 0..1; ``u_eff`` the
    proportional valve's effective command [V]; ``brake`` 0/1; ``direction`` sign of the last motion
    (for sealed chambers; default sign(omega)); ``p_valve`` optional (n, 3) valve-end pressures
    (A, E, B); ``p_supply`` optional supply pressure (default the set point).

    Parameters
    ----------
    sim : Simulator
        The kernel simulator (:class:`benchctl.sim.Simulator`); its state ``sim.X`` is written in place
        (parameters ``sim.P`` and geometry table ``sim.G`` are read).
    phi : float or array_like
        Motor shaft angle, in rad; one value per row (a scalar is broadcast).
    omega : float or array_like
        Shaft speed, in rad/s; 0 puts the shaft at rest and stuck.
    p_a, p_exhaust, p_b : float or array_like
        Motor-end pressures of inlet A, the exhaust and inlet B, in Pa, absolute; the port nodes, the
        chambers open to them and the motor ends of the tubes take them.
    spool_a, spool_b : float or array_like
        Directional spool positions, 0 (vented) to 1 (open to supply).
    u_eff : float or array_like
        Proportional valve's effective (spool-lagged) command, in V.
    brake : float or array_like, optional
        Brake state, engaged above 0.5 (command and state alike, no switch pending); ``None`` releases it.
    phi_wheel : float or array_like, optional
        Encoder-wheel angle, in rad; ``None`` takes ``phi``.
    direction : float or array_like, optional
        Sign of the last motion; a sealed chamber takes the pressure of the port it last left looking
        back against it, and with 0 the mean of ``p_a`` and ``p_b``. ``None`` takes sign(``omega``).
    p_valve : numpy.ndarray, optional
        Valve-end pressures of tubes A, E and B, in Pa, absolute, shape (len(rows), 3); each tube's
        segments lie on a linear profile from it to the motor-end pressure. ``None``: every segment at the
        motor-end pressure.
    p_supply : numpy.ndarray, optional
        Supply pressure, in Pa, absolute, one value per row (indexed, not broadcast); ``None`` takes the
        set point of the parameter vector.
    rows : sequence of int, optional
        Simulator rows to write; ``None`` writes all ``sim.n`` rows.

    Raises
    ------
    ValueError
        If the sum of the written rows' states before the tube slots (shaft, valves, supply, chambers,
        port nodes) is NaN; the rows have been written by then.
    """
    rows = np.arange(sim.n) if rows is None else np.asarray(rows)
    n = len(rows)

    def col(a, default=None):
        if a is None:
            return None if default is None else np.broadcast_to(np.asarray(default, float), (n,))
        return np.broadcast_to(np.asarray(a, float), (n,))

    phi = col(phi)
    omega = col(omega)
    pa = col(p_a)
    pe = col(p_exhaust)
    pb = col(p_b)
    sa = col(spool_a)
    sb = col(spool_b)
    ue = col(u_eff)
    br = col(brake, 0.0)
    phw = col(phi_wheel) if phi_wheel is not None else phi
    dirn = col(direction) if direction is not None else np.sign(omega)
    X, P, G = sim.X, sim.P, sim.G
    for j, i in enumerate(rows):
        Pi = P[i]
        x = X[i]
        _m.init_state(x, Pi, G, float(phi[j]), float(pa[j]), 0)
        RT = Pi[_m.P_RT]
        pn = (float(pa[j]), float(pe[j]), float(pb[j]))
        vport = (Pi[_m.P_VPORT_A], Pi[_m.P_VPORT_E], Pi[_m.P_VPORT_B])
        for t in range(3):
            x[_m.S_ND_P + t] = pn[t]
            x[_m.S_ND_M + t] = pn[t] * vport[t] / RT
        for k in range(_m.NV):
            o = int(x[_m.S_CH_O + k])
            V = x[_m.S_CH_V + k]
            if o >= 0:
                p = pn[o]
                x[_m.S_ND_M + o] += p * V / RT
            else:
                src = _sealed_source(float(phi[j]), k, Pi, -1.0 if dirn[j] >= 0 else 1.0) if dirn[j] != 0 else -1
                p = pn[src] if src >= 0 else 0.5 * (pn[0] + pn[2])
            x[_m.S_CH_P + k] = p
            x[_m.S_CH_M + k] = p * V / RT
        area = Pi[_m.P_AREA]
        nsegs = (int(Pi[_m.P_NSEG_A]), int(Pi[_m.P_NSEG_E]), int(Pi[_m.P_NSEG_B]))
        dxs = (Pi[_m.P_DX_A], Pi[_m.P_DX_E], Pi[_m.P_DX_B])
        for t in range(3):
            base = _m.S_TUBE + t * 3 * _m.NMAX
            p0 = float(p_valve[j, t]) if p_valve is not None else pn[t]
            ns = nsegs[t]
            for s in range(ns):
                w = (s + 0.5) / ns
                p = (1.0 - w) * p0 + w * pn[t]
                x[base + s] = p
                x[base + _m.NMAX + s] = p * area * dxs[t] / RT
                x[base + 2 * _m.NMAX + s] = 0.0
        x[_m.S_OMEGA] = float(omega[j])
        x[_m.S_STUCK] = 1.0 if omega[j] == 0.0 else 0.0
        x[_m.S_PHIW] = float(phw[j])
        x[_m.S_SA] = float(sa[j])
        x[_m.S_SB] = float(sb[j])
        x[_m.S_UEFF] = float(ue[j])
        b = 1.0 if br[j] > 0.5 else 0.0
        x[_m.S_BRAKE] = b
        x[_m.S_BCMD] = b
        x[_m.S_BTIMER] = 1.0
        x[_m.S_PSUP] = float(p_supply[j]) if p_supply is not None else Pi[_m.P_P_SET]
    if math.isnan(float(np.sum(X[rows, : _m.S_TUBE]))):
        raise ValueError("non-finite measured state")
