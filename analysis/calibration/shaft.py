"""The shaft driven by the measured port pressures: the mechanics sub-model of full-bench data.

On full-bench data the mechanical effects (extra dry friction, Stribeck friction, torque ripple,
coupling play) act through break-away and stick–slip timing, which a shooting window through the
*whole* simulator predicts only from an approximate initial state of tubes and valves. The motor-end
port pressures are measured, though, and the motor's torque follows from them and the angle alone
(eq. 3.17): each chamber open to a port is at that port's pressure (the kernel lumps it with the port
node, :mod:`benchctl.sim.model`), a sealed chamber follows p Vⁿ = const from the pressure of the port
it left, bled by the vane clearances towards its neighbours. So the shaft of eq. (3.15),

    J φ̈ = Σ_k p_k(φ, t) ∂V_k/∂φ + T_ext − f S(φ̇) − c φ̇ (+ the mechanical effects),

can be simulated with the measured pressures as its input, exactly as on mechanics-only data the
shaft is simulated with the measured drive torque (:mod:`.mechanics`): the tubes, valves and
supply drop out. This is the classical split of a pneumatic actuator into its pneumatic and
mechanical subsystems for identification (the thesis identifies friction separately from the
pneumatics, §3.2.3 and §4.1), written with the simulator's own functions
(:func:`benchctl.sim.model.chamber_geometry`, :func:`benchctl.sim.model.friction_levels`,
:func:`benchctl.sim.friction.karnopp_step`), so that with the measured pressures replaced by the
simulated ones it reproduces the kernel's shaft to the interpolation of the pressures within a
millisecond (checked in ``tests/test_calibration_shaft.py``).

Windows: every end of a rest (encoder still for ``REST_MS``), from up to ``PRE_MS`` before the shaft
moves, for ``length`` samples or until the measured shaft runs faster than ``OMEGA_MAX`` (the
port passages' pressure jumps then come too often for the 1 kHz samples to give the torque).
A window starts stuck at the measured angle; its sealed chamber's pressure is found by running the
chamber model along the *measured* angle over the ``BURN_MS`` before the start (at rest it has relaxed
to the mean of its two neighbours, the steady state of the clearance leakage).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from benchctl.sim import model as _m
from benchctl.sim.effects.backlash import P_FX_BACKLASH, encoder_wheel
from benchctl.sim.effects.torque_offset import offset_torque
from benchctl.sim.effects.torque_ripple import ripple_torque
from benchctl.sim.effects.vane_leakage import leak_conductance
from benchctl.sim.effects.viscous_friction import viscous_coefficient
from benchctl.sim.friction import karnopp_step

NV = _m.NV
P_N_POLY, P_RT = _m.P_N_POLY, _m.P_RT
P_VPORT_A, P_VPORT_E, P_VPORT_B = _m.P_VPORT_A, _m.P_VPORT_E, _m.P_VPORT_B
P_NPS_SPRING, P_C_VISC, P_J = _m.P_NPS_SPRING, _m.P_C_VISC, _m.P_J
P_PRONY_S, P_PRONY_K = _m.P_PRONY_S, _m.P_PRONY_K
chamber_geometry = _m.chamber_geometry
friction_levels = _m.friction_levels

#: rest before a window: the encoder still for at least this many 1 ms samples (slower than one count in
#: 20 ms, 0.16 rad/s: with true stick a shaft that slow is stuck; the sealed chambers' state comes from the
#: burn-in along the measured angle, so the rest need not be long)
REST_MS = 20
#: a window starts up to this many samples before the shaft moves (at least 20 ms into the rest)
PRE_MS = 100
#: the chamber model runs along the measured angle for this long before a window starts [samples]:
#: a chamber sealed throughout (at rest) relaxes by e^-7 (clearance-leakage time constant ≈ 20 ms), one that
#: passes a port starts again from its pressure
BURN_MS = 150
#: window of the Savitzky–Golay smoothing of the measured pressures that drive the shaft [samples]
#: (:func:`smooth_pressure`; 1: none)
PRESSURE_SG = 9
#: a measured pressure is kept unsmoothed where the smoothing's residual is above this many noise σ
#: (RMS over the smoothing window; :func:`smooth_pressure`). *Chosen*: white noise gives ≈ 0.9 σ, a
#: jump of more than ≈ 8 σ (2.4 kPa at the sensors' 300 Pa) exceeds 2 σ
ROUGH_K = 2.0
#: fastest measured shaft speed within a scored window [rad/s]; *chosen*: at 30 rad/s a vane passes a
#: port every 42 ms. Faster, the port pressures jump at every port passage within a few milliseconds,
#: which the 1 kHz samples (and the smoothing, :data:`PRESSURE_SG`) blur into a speed-dependent torque
#: error: with a limit of 60 rad/s a Stribeck term is added to data with a valve dead band or a
#: transport delay (which turn the slow moves into fast break-aways)
OMEGA_MAX = 30.0


@nb.njit(cache=True, nogil=True)
def _side_volume(port, v_chamber, va, ve, vb):
    """Volume on one side of a vane: the chamber's if sealed, else its port node's."""
    if port < 0:
        return v_chamber
    return va if port == 0 else (ve if port == 1 else vb)


@nb.njit(cache=True, nogil=True)
def _chambers_step(phi_new, P, G, V, dV, port, Vn, dVn, portn, ps, pp, dt):
    """Advance the sealed chambers over one sub-step to the angle ``phi_new``.

    ``ps`` holds the sealed chambers' pressures (ignored for open ones), ``pp`` the port pressures
    [A, E, B] over the sub-step. The clearance leakage between neighbours is the kernel's
    (:func:`benchctl.sim.model.leak_divisor`), then p Vⁿ = const with the new volumes; a chamber
    leaving a port starts sealed at that port's pressure. ``V, dV, port`` are updated to the new angle.
    """
    n = P[P_N_POLY]
    RT = P[P_RT]
    gl = leak_conductance(P)
    c = dt * gl * n * RT
    chamber_geometry(phi_new, P, G, Vn, dVn, portn)
    # reciprocal volume of each chamber's side of a vane: a port node's (port volume and the chambers
    # open to it) for an open chamber, as in the kernel
    va = _m.port_node_volume(P[P_VPORT_A], V, port, 0)
    ve = _m.port_node_volume(P[P_VPORT_E], V, port, 1)
    vb = _m.port_node_volume(P[P_VPORT_B], V, port, 2)
    for k in range(NV):
        if port[k] < 0:
            km = k - 1 if k > 0 else NV - 1
            kp = k + 1 if k < NV - 1 else 0
            pk = ps[k]
            pm_ = pp[port[km]] if port[km] >= 0 else ps[km]
            pq = pp[port[kp]] if port[kp] >= 0 else ps[kp]
            inv_k = 1.0 / V[k]
            inv_m = 1.0 / _side_volume(port[km], V[km], va, ve, vb)
            inv_p = 1.0 / _side_volume(port[kp], V[kp], va, ve, vb)
            q1 = gl * (pm_ - pk) / _m.leak_divisor(c, inv_m, inv_k)
            q2 = gl * (pq - pk) / _m.leak_divisor(c, inv_p, inv_k)
            pk = pk * (V[k] / Vn[k]) ** n
            ps[k] = pk + n * RT * dt * (q1 + q2) / Vn[k]
    for k in range(NV):
        if port[k] >= 0 and portn[k] < 0:
            ps[k] = pp[port[k]]
        V[k] = Vn[k]
        dV[k] = dVn[k]
        port[k] = portn[k]


@nb.njit(cache=True, nogil=True)
def simulate_shaft(P, G, pm, phim, wstart, wlen, sdir0, burn, nsub, out, brake_scale):
    """Simulate every window for every parameter row with the measured port pressures as input.

    Parameters
    ----------
    P : (R, N_PARAM) kernel parameter rows (:func:`benchctl.sim.model.pack`).
    G : the kernel's geometry table (:func:`benchctl.sim.model.geometry_table`).
    pm : (N, 3) measured port pressures [A, E, B] per 1 ms sample [Pa abs].
    phim : (N,) measured encoder-wheel angle (+ half a count) [rad].
    wstart, wlen : window start samples and lengths; the shaft is stuck at ``phim[wstart]``.
    sdir0 : side of the coupling play at the start (sign of the last motion).
    burn : samples of the chamber model along the measured angle before each window.
    nsub : sub-steps per 1 ms (the kernel's ``min_substeps``).
    out : (R, N) receives the predicted wheel angle at wstart+1 .. wstart+wlen.
    brake_scale : (R, W) factor on the Prony brake's static and kinetic friction in each window (the
        trial-to-trial scatter of a closed-loop campaign, :func:`benchctl.backends.sim.trial_setup`;
        ones for one brake level).
    """
    R = P.shape[0]
    W = wstart.shape[0]
    dt = 1e-3 / nsub
    V = np.empty(NV)
    dV = np.empty(NV)
    port = np.empty(NV, np.int64)
    Vn = np.empty(NV)
    dVn = np.empty(NV)
    portn = np.empty(NV, np.int64)
    ps = np.empty(NV)
    pp = np.empty(3)
    for r in range(R):
        Pr = P[r]
        gap = Pr[P_FX_BACKLASH]
        c = Pr[P_C_VISC] + viscous_coefficient(Pr)
        J = Pr[P_J]
        off = offset_torque(Pr) - Pr[P_NPS_SPRING]
        for w in range(W):
            s0 = wstart[w]
            shift = sdir0[w] * 0.5 * gap
            ds = (brake_scale[r, w] - 1.0) * Pr[P_PRONY_S]
            dk = (brake_scale[r, w] - 1.0) * Pr[P_PRONY_K]
            a = s0 - burn
            if a < 0:
                a = 0
            # sealed chambers at the start of the burn-in: relaxed to the mean of their neighbours
            chamber_geometry(phim[a] + shift, Pr, G, V, dV, port)
            for k in range(NV):
                if port[k] < 0:
                    km = k - 1 if k > 0 else NV - 1
                    kp = k + 1 if k < NV - 1 else 0
                    s = 0.0
                    cnt = 0
                    if port[km] >= 0:
                        s += pm[a, port[km]]
                        cnt += 1
                    if port[kp] >= 0:
                        s += pm[a, port[kp]]
                        cnt += 1
                    ps[k] = s / cnt if cnt > 0 else pm[a, 1]
            # burn-in along the measured angle (linear between samples)
            for j in range(a, s0):
                for i in range(nsub):
                    fr = (i + 1.0) / nsub
                    for q in range(3):
                        pp[q] = pm[j, q] + fr * (pm[j + 1, q] - pm[j, q])
                    ph = phim[j] + fr * (phim[j + 1] - phim[j]) + shift
                    _chambers_step(ph, Pr, G, V, dV, port, Vn, dVn, portn, ps, pp, dt)
            # the shaft from rest at the measured angle
            phi = phim[s0] + shift
            wheel = phim[s0]
            chamber_geometry(phi, Pr, G, V, dV, port)
            omega = 0.0
            stuck = True
            for k in range(wlen[w]):
                j = s0 + k
                for i in range(nsub):
                    fr = (i + 0.5) / nsub
                    for q in range(3):
                        pp[q] = pm[j, q] + fr * (pm[j + 1, q] - pm[j, q])
                    Tp = 0.0
                    for kk in range(NV):
                        pk = pp[port[kk]] if port[kk] >= 0 else ps[kk]
                        Tp += pk * dV[kk]
                    Td = Tp + off
                    Td += ripple_torque(Pr, phi)
                    Ts, Tk = friction_levels(Pr, omega, False)
                    Ts += ds
                    Tk += dk
                    wn, stuck = karnopp_step(omega, stuck, Td, Ts, Tk, c, J, dt)
                    omega = wn
                    phi += dt * wn
                    _chambers_step(phi, Pr, G, V, dV, port, Vn, dVn, portn, ps, pp, dt)
                wheel = encoder_wheel(Pr, wheel, phi)
                out[r, j + 1] = wheel


def shaft_windows(
    phi: np.ndarray, seg_first: np.ndarray, seg_end: np.ndarray, q: float, length: int, dt: float = 1e-3
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Window starts, lengths and play sides for the shaft sub-model (see the module docstring).

    ``seg_first``/``seg_end`` give, per sample, the first and one-past-last sample of its segment.
    A window starts ``min(PRE_MS, rest − REST_MS)`` samples before the encoder moves after a rest of
    at least ``REST_MS``; it ends after ``length`` samples, where the next window starts (windows do not
    overlap) or where the measured speed over 10 ms first exceeds ``OMEGA_MAX``, and is dropped if
    that leaves less than 50 ms.

    Parameters
    ----------
    phi : numpy.ndarray
        Measured encoder angle [rad], shape (N,), the segments concatenated.
    seg_first : numpy.ndarray
        Per sample, the first sample of its segment (int, shape (N,)).
    seg_end : numpy.ndarray
        Per sample, one past the last sample of its segment (int, shape (N,)).
    q : float
        Encoder quantum [rad]; the angle is read as whole counts of it.
    length : int
        Longest window [samples].
    dt : float, optional
        Sample interval [s] (default 1 ms), for the speed limit; ``REST_MS``, ``PRE_MS``, ``BURN_MS``
        and the 10 ms and 50 ms above are counted in samples. A window also needs ``BURN_MS`` samples of
        its segment before its start.

    Returns
    -------
    starts : numpy.ndarray
        Window start samples (int64); the shaft is at rest there.
    lengths : numpy.ndarray
        Samples predicted per window (int64).
    sides : numpy.ndarray
        Side of the coupling play at each start: the sign of the last encoder change within the 500
        samples before it (0.0 if none).
    """
    cnt = np.round(phi / q).astype(np.int64)
    moved = np.nonzero(np.diff(cnt))[0] + 1
    fast = np.zeros(len(phi), bool)
    fast[10:] = np.abs(phi[10:] - phi[:-10]) > OMEGA_MAX * 10 * dt
    starts, lens, sides = [], [], []
    prev = 0
    for k in moved:
        still = k - 1 - prev
        if seg_first[k] != seg_first[prev]:
            prev = k
            continue
        if still >= REST_MS:
            s = k - 1 - min(PRE_MS, still - REST_MS)
            f0, e0 = seg_first[s], seg_end[s]
            if s - BURN_MS >= f0:
                L = min(length, e0 - 2 - s)
                fz = np.nonzero(fast[s + 1 : s + 1 + L])[0]
                if len(fz):
                    L = int(fz[0])
                if L >= 50:
                    dd = np.diff(phi[max(f0, s - 500) : s + 1])
                    nz = np.nonzero(dd)[0]
                    starts.append(s)
                    lens.append(L)
                    sides.append(float(np.sign(dd[nz[-1]])) if len(nz) else 0.0)
        prev = k
    starts, lens = np.array(starts, np.int64), np.array(lens, np.int64)
    if len(starts) > 1:
        lens[:-1] = np.minimum(lens[:-1], np.diff(starts))
    ok = lens >= 50
    return starts[ok], lens[ok], np.array(sides)[ok]


def torque_resolution(p: dict, setup, params, G) -> float:
    """Torque the pressure sensors resolve in one sample [N m]: σ_p · RMS over a vane pitch of
    √(Σ_ports a_j²), a_j the summed torque arms (eq. 3.17) of the chambers open to port j.

    σ_p is estimated from the record itself (robustly, from the median absolute first difference of
    each port pressure, /0.6745/√2; the mean over the three ports), so a rig's own noise level is used.

    Parameters
    ----------
    p : dict
        Measured pressures [Pa, absolute] by output name; ``p_a``, ``p_exhaust`` and ``p_b`` are used.
    setup : BenchSetup
        The bench set-up (:class:`benchctl.plan.BenchSetup`), for the kernel parameter row.
    params : SimParams
        The simulator parameters, for the kernel parameter row (:func:`benchctl.sim.model.pack`).
    G : numpy.ndarray
        The kernel's geometry table (:func:`benchctl.sim.model.geometry_table`).

    Returns
    -------
    float
        The torque resolution [N m].
    """
    sig = np.mean([np.median(np.abs(np.diff(p[o]))) / (0.6745 * math.sqrt(2.0)) for o in ("p_a", "p_exhaust", "p_b")])
    Prow = _m.pack(setup, params)
    V = np.empty(_m.NV)
    dV = np.empty(_m.NV)
    port = np.empty(_m.NV, np.int64)
    s2 = []
    for phi in np.linspace(0.0, 2 * math.pi / _m.NV, 361):
        _m.chamber_geometry(phi, Prow, G, V, dV, port)
        a = np.zeros(3)
        for k in range(_m.NV):
            if port[k] >= 0:
                a[port[k]] += dV[k]
        s2.append(float(a @ a))
    return float(sig * math.sqrt(np.mean(s2)))


def smooth_pressure(p: np.ndarray, seg_first: np.ndarray) -> np.ndarray:
    """Zero-phase Savitzky–Golay smoothing (quadratic, ``PRESSURE_SG`` samples) of a measured pressure,
    segment by segment, before it drives the shaft.

    White sensor noise in the torque input is not harmless in a stick–slip model: the shaft breaks
    away at the first noise peak above the break-away level, so noisy pressures bias the predicted
    break-away early (on clean data at seed 3 this showed as a 33 µN m "torque offset" with
    ΔBIC −62). A quadratic fit over ±4 ms keeps the slow ramps through break-away and reduces the
    noise by about 2.5× (Savitzky & Golay 1964, Anal. Chem. 36(8)).

    Where the pressure is not smooth on that scale — a valve switching, a vane passing a port edge —
    the quadratic fit would spread the jump over ±4 ms, earlier as well as later, and the predicted
    torque would rise before the measured one did: on a positioning campaign (clean data, a valve
    switch a few milliseconds before most break-aways) that showed as a 0.2° coupling play with
    ΔBIC −164. There the measured samples are kept: a sample is *rough* when the mean square of the
    fit's residual over the ``PRESSURE_SG`` samples around it exceeds ``(ROUGH_K σ)²``, with σ the
    sensor noise estimated from the segment's second differences (median absolute value / 0.6745 / √6,
    robust to the jumps). White noise alone gives a mean square of about 0.8 σ².

    Parameters
    ----------
    p : numpy.ndarray
        Measured pressure [Pa, absolute], shape (N,), the segments concatenated.
    seg_first : numpy.ndarray
        Per sample, the first sample of its segment (int, shape (N,)); segments of ``PRESSURE_SG``
        samples or fewer are left unsmoothed.

    Returns
    -------
    numpy.ndarray
        The smoothed pressure [Pa, absolute], a new float array of shape (N,).
    """
    from scipy.ndimage import uniform_filter1d
    from scipy.signal import savgol_filter

    if PRESSURE_SG <= 1:
        return np.asarray(p, float)
    out = np.asarray(p, float).copy()
    for f in np.unique(seg_first):
        m = np.nonzero(seg_first == f)[0]
        if len(m) > PRESSURE_SG:
            x = out[m]
            s = savgol_filter(x, PRESSURE_SG, 2)
            sigma = np.median(np.abs(np.diff(x, 2))) / 0.6745 / math.sqrt(6.0)
            rough = uniform_filter1d((x - s) ** 2, PRESSURE_SG, mode="nearest") > (ROUGH_K * sigma) ** 2
            out[m] = np.where(rough, x, s)
    return out
