"""Reference integration of the bench model with ``scipy.integrate.solve_ivp``.

The same equations as the compiled kernel in :mod:`benchctl.sim.model`, written
as a continuous right-hand side in numpy and integrated by a general-purpose
adaptive solver, for checking the kernel and as the yardstick of
``benchmarks/sim_speed.py``:

* chamber volumes and torque arms from the *exact* eqs. 3.3/3.17
  (:func:`benchctl.sim.geometry.cumulative_volume`, :func:`vane_area_moment`),
  not the kernel's lookup table;
* polytropic port nodes (each lumped with the chambers open to it) and sealed
  chambers, ``dp/dt = n (R T ṁ − p dV/dt) / V``;
* tube segments and interface mass flows with the Reynolds-dependent resistance
  (:func:`benchctl.sim.tubes.resistance_per_length`), ISO 6358 orifice flows
  (:func:`benchctl.sim.valves.iso6358_flow`) — *without* the kernel's
  linearly implicit flow limiter, which is a device of its fixed step —,
  the proportional valve's spool lag and the directional valves' linear
  3 ms ramp (exact in time inside a period);
* Karnopp friction with true stick and the chamber connect/split at port-window
  edges as *discrete events*: ``solve_ivp`` terminal events stop the
  integration where the shaft speed reaches zero, where a stuck shaft's drive
  torque reaches break-away, and where a vane edge reaches a port-window edge;
  the state is then updated exactly as the kernel does (stick test; a chamber
  leaving a node takes its volume share of the node's mass at the node's
  pressure, a chamber reaching one mixes in) and the integration restarts.

Commands are held for each 1 ms period (zero-order hold) and every period is
integrated separately. The parameter vector is the kernel's
(:func:`benchctl.sim.model.pack`) and the initial state is made by the kernel's
``init_state``, so both start from the same numbers.

:class:`ReferenceSimulator` has the interface of :class:`benchctl.sim.Simulator`
(``reset``, ``step``, ``encoder``, ``state_signals``), so the simulator backend's
closed-loop code can drive it (``simulate_trials(..., sim_factory=ReferenceSimulator)``).
It is slow by design — a few trials, for checks.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from scipy.integrate import solve_ivp

from benchctl.plan import BenchSetup
from benchctl.sim import fill_commands
from benchctl.sim import model as _m
from benchctl.sim.geometry import cumulative_volume, vane_area_moment
from benchctl.sim.model import SimParams
from benchctl.sim.sensors import quantise_angle
from benchctl.sim.tubes import resistance_per_length
from benchctl.sim.effects.backlash import encoder_wheel
from benchctl.sim.effects.supply_droop import droop
from benchctl.sim.effects.torque_offset import offset_torque
from benchctl.sim.effects.torque_ripple import ripple_torque
from benchctl.sim.effects.valve_deadband import spool_command
from benchctl.sim.effects.vane_leakage import leak_conductance
from benchctl.sim.effects.viscous_friction import viscous_coefficient
from benchctl.sim.valves import iso6358_flow, proportional_opening

__all__ = ["ReferenceSimulator"]

NV = _m.NV
TWO_PI = 2.0 * math.pi

# the same component functions, as numpy ufuncs (identical source, compiled elementwise)
_rt_vec = nb.vectorize(["float64(float64, float64)"])(resistance_per_length.py_func)
_iso_vec = nb.vectorize(["float64(float64, float64, float64, float64)"])(iso6358_flow.py_func)

# ---- reference state layout ------------------------------------------------------------
Y_PHI, Y_OMEGA, Y_UEFF, Y_PSUP, Y_MSUP, Y_MEXH = range(6)
Y_CH_P = 6
Y_CH_M = Y_CH_P + NV
Y_ND_P = Y_CH_M + NV
Y_ND_M = Y_ND_P + 3
Y_TUBE = Y_ND_M + 3


class _Trial:
    """One trial: continuous state ``y`` plus the discrete modes."""

    def __init__(self, P: np.ndarray, rtol: float, method: str):
        self.P = P
        self.rtol = rtol
        self.method = method
        g = _m.PIDX
        self.R, self.d, self.L = P[g["stator_r"]], P[g["ecc"]], P[g["motor_l"]]
        self.gamma = P[g["gamma"]]
        self.win = np.array([[P[g["wa0"]], P[g["wa1"]]], [P[g["we0"]], P[g["we1"]]], [P[g["wb0"]], P[g["wb1"]]]])
        self.vport = np.array([P[g["vport_a"]], P[g["vport_e"]], P[g["vport_b"]]])
        self.nseg = [int(P[g["nseg_a"]]), int(P[g["nseg_e"]]), int(P[g["nseg_b"]])]
        self.dx = [P[g["dx_a"]], P[g["dx_e"]], P[g["dx_b"]]]
        self.area = P[g["area"]]
        self.RT = P[g["RT"]]
        self.n = P[g["n_poly"]]
        self.kap = P[g["kappa"]]
        # tube blocks: (p start, q start) per tube
        self.tp, self.tq = [], []
        k = Y_TUBE
        for ns in self.nseg:
            self.tp.append(k)
            self.tq.append(k + ns)
            k += 2 * ns
        self.ny = k
        self.lx = [np.r_[np.full(ns - 1, dx), 0.5 * dx] for ns, dx in zip(self.nseg, self.dx)]
        # port-window edges as shaft angles (mod 2π): leading vane of chamber k at w0,
        # trailing vane at w1 (the overlap test of model._port_of changes there)
        b = []
        for w0, w1 in self.win:
            for k in range(NV):
                b.append((w0 - (k + 1) * self.gamma) % TWO_PI)
                b.append((w1 - k * self.gamma) % TWO_PI)
        self.edges = np.unique(np.array(b))
        from scipy.optimize._numdiff import group_columns

        self._sparsity = self._jac_sparsity()
        self._groups = group_columns(self._sparsity)
        self._jac_cache = None
        self._jac_fresh_needed = False
        self._atol = self._atol_vector()
        self.t = 0.0
        self.rhs_calls = 0
        self.first_step = 1e-4

    # ------------------------------------------------------------------ set-up
    def _atol_vector(self):
        a = np.empty(self.ny)
        a[Y_PHI] = 1e-9
        a[Y_OMEGA] = 1e-7
        a[Y_UEFF] = 1e-7
        a[Y_PSUP] = 1e-2
        a[Y_MSUP] = a[Y_MEXH] = 1e-12
        a[Y_CH_P : Y_CH_P + NV] = 1e-2
        a[Y_CH_M : Y_CH_M + NV] = 1e-14
        a[Y_ND_P : Y_ND_P + 3] = 1e-2
        a[Y_ND_M : Y_ND_M + 3] = 1e-14
        for t in range(3):
            a[self.tp[t] : self.tp[t] + self.nseg[t]] = 1e-2
            a[self.tq[t] : self.tq[t] + self.nseg[t]] = 1e-10
        return a

    def _jac_sparsity(self):
        """A sound superset of the Jacobian's non-zeros (makes finite-difference Jacobians cheap)."""
        S = np.zeros((self.ny, self.ny), dtype=bool)
        G = np.arange(Y_TUBE)
        ends = [self.tp[t] for t in range(3)] + [self.tq[t] + self.nseg[t] - 1 for t in range(3)]
        S[np.ix_(G, G)] = True
        S[np.ix_(G, ends)] = True
        for t in range(3):
            ns, p0, q0 = self.nseg[t], self.tp[t], self.tq[t]
            S[np.ix_([p0], G)] = True
            S[np.ix_([p0], [self.tp[u] for u in range(3)])] = True
            for i in range(ns):
                S[p0 + i, q0 + i] = True
                if i > 0:
                    S[p0 + i, q0 + i - 1] = True
                S[q0 + i, q0 + i] = S[q0 + i, p0 + i] = True
                if i < ns - 1:
                    S[q0 + i, p0 + i + 1] = True
                else:
                    S[q0 + i, Y_ND_P + t] = True
                    S[Y_ND_P + t, q0 + i] = S[Y_ND_M + t, q0 + i] = True
        return S

    def ports_at(self, phi):
        out = np.empty(NV, np.int64)
        g, w = self.gamma, self.win
        for k in range(NV):
            out[k] = _m._port_of(phi + g * k, g, w[0, 0], w[0, 1], w[1, 0], w[1, 1], w[2, 0], w[2, 1])
        return out

    def bracket(self, phi):
        """Nearest port-window edges (as shaft angles) below/at and above ``phi``."""
        base = math.floor(phi / TWO_PI) * TWO_PI
        e = self.edges
        x = phi - base
        i = int(np.searchsorted(e, x, side="right"))
        lo = e[i - 1] + base if i > 0 else e[-1] + base - TWO_PI
        hi = e[i] + base if i < len(e) else e[0] + base + TWO_PI
        return lo, hi

    def geometry(self, phi):
        th = phi + self.gamma * np.arange(NV)
        a = np.concatenate([th, th + self.gamma])
        cv = cumulative_volume(a, self.R, self.d, self.L)
        vm = vane_area_moment(a, self.R, self.d, self.L)
        return cv[NV:] - cv[:NV], vm[NV:] - vm[:NV]

    # ------------------------------------------------------------------ reset
    def reset(self, phi0, p_init, dir0):
        X = np.zeros(_m.N_STATE)
        G = _m.geometry_table(_geom_from_P(self.P))  # only init_state's sizes use it
        _m.init_state(X, self.P, G, float(phi0), float(p_init), int(dir0))
        y = np.zeros(self.ny)
        y[Y_PHI] = X[_m.S_PHI]
        y[Y_OMEGA] = 0.0
        y[Y_UEFF] = X[_m.S_UEFF]
        y[Y_PSUP] = X[_m.S_PSUP]
        V, _ = self.geometry(float(phi0))
        self.port = self.ports_at(float(phi0))
        for k in range(NV):
            y[Y_CH_P + k] = p_init
            y[Y_CH_M + k] = p_init * V[k] / self.RT
        y[Y_ND_P : Y_ND_P + 3] = X[_m.S_ND_P : _m.S_ND_P + 3]
        # node masses from the exact volumes
        for j in range(3):
            y[Y_ND_M + j] = p_init * (self.vport[j] + V[self.port == j].sum()) / self.RT
        for t in range(3):
            y[self.tp[t] : self.tp[t] + self.nseg[t]] = X[_m.S_TUBE + t * 3 * _m.NMAX :][: self.nseg[t]]
        self.y = y
        self.sA = X[_m.S_SA]
        self.sB = X[_m.S_SB]
        self.stuck = True
        self.slip = 1.0
        self.bcmd = 0.0
        self.brake = 0.0
        self.t_bchange = -np.inf
        self.phiw = float(phi0)
        self.t = 0.0
        self.torque = 0.0
        self.tpneu = 0.0

    def load_kernel_state(self, X):
        """Continue from a state row ``X`` of the compiled kernel (:mod:`benchctl.sim.model` layout).

        Continuous states are copied (shaft angle and speed, spool lag, supply,
        cumulative masses, sealed chambers, port nodes, tube pressures and
        interface flows), and so are the discrete modes (connectivity, stick,
        directional spools, brake, encoder wheel). The node masses are recomputed
        from the node pressures and the *exact* chamber volumes (the kernel's come
        from its lookup table, 1e-6 apart), so the reference starts from a state
        consistent with its own equations. Used to compare both integrators from
        the same primed bench (``benchmarks/sim_speed.py``).
        """
        X = np.asarray(X, float)
        y = np.zeros(self.ny)
        phi = float(X[_m.S_PHI])
        y[Y_PHI] = phi
        y[Y_OMEGA] = X[_m.S_OMEGA]
        y[Y_UEFF] = X[_m.S_UEFF]
        y[Y_PSUP] = X[_m.S_PSUP]
        y[Y_MSUP] = X[_m.S_MSUP_CUM]
        y[Y_MEXH] = X[_m.S_MEXH_CUM]
        V, _ = self.geometry(phi)
        self.port = X[_m.S_CH_O : _m.S_CH_O + NV].astype(np.int64)
        y[Y_CH_P : Y_CH_P + NV] = X[_m.S_CH_P : _m.S_CH_P + NV]
        y[Y_CH_M : Y_CH_M + NV] = X[_m.S_CH_P : _m.S_CH_P + NV] * V / self.RT
        y[Y_ND_P : Y_ND_P + 3] = X[_m.S_ND_P : _m.S_ND_P + 3]
        for j in range(3):
            y[Y_ND_M + j] = X[_m.S_ND_P + j] * (self.vport[j] + V[self.port == j].sum()) / self.RT
        for t in range(3):
            b = _m.S_TUBE + t * 3 * _m.NMAX
            y[self.tp[t] : self.tp[t] + self.nseg[t]] = X[b : b + self.nseg[t]]
            y[self.tq[t] : self.tq[t] + self.nseg[t]] = X[b + 2 * _m.NMAX : b + 2 * _m.NMAX + self.nseg[t]]
        self.y = y
        self.sA = float(X[_m.S_SA])
        self.sB = float(X[_m.S_SB])
        self.stuck = bool(X[_m.S_STUCK] > 0.5)
        self.slip = 1.0 if X[_m.S_OMEGA] >= 0.0 else -1.0
        self.bcmd = float(X[_m.S_BCMD])
        self.brake = float(X[_m.S_BRAKE])
        self.t = 0.0
        self.t_bchange = -float(X[_m.S_BTIMER])
        self.phiw = float(X[_m.S_PHIW])
        self.torque = 0.0
        self.tpneu = 0.0
        self._jac_cache = None
        self._set_bracket(phi)

    # ------------------------------------------------------------------ model
    def _friction(self, omega, brake_on):
        return _m.friction_levels(self.P, float(omega), bool(brake_on))

    def _drive(self, y, cmd, V, dV):
        """Pneumatic torque, total drive torque (all but dry/viscous friction), chamber pressures."""
        P = self.P
        ndp = y[Y_ND_P : Y_ND_P + 3]
        pch = np.where(self.port >= 0, ndp[np.maximum(self.port, 0)], y[Y_CH_P : Y_CH_P + NV])
        Tp = float(pch @ dV)
        Text = cmd[_m.C_TEXT] + offset_torque(P) - P[_m.P_NPS_SPRING]
        Text += ripple_torque(P, y[Y_PHI])
        return Tp, Tp + Text, pch

    def _spool(self, tau):
        rate = tau / self.P[_m.P_T_SWITCH]
        out = []
        for s0, tgt in ((self.sA, self.tgtA), (self.sB, self.tgtB)):
            out.append(min(tgt, s0 + rate) if s0 < tgt else max(tgt, s0 - rate))
        return out

    def rhs(self, t, y):
        self.rhs_calls += 1
        P = self.P
        cmd = self.cmd
        RT, n, kap, area = self.RT, self.n, self.kap, self.area
        dy = np.zeros_like(y)
        sA, sB = self._spool(t - self.t_int0)
        # proportional valve: spool lag, deadband effect, third-order opening
        dy[Y_UEFF] = (cmd[_m.C_U] - y[Y_UEFF]) / P[_m.P_TAU_SPOOL]
        u = y[Y_UEFF]
        uc = P[_m.P_U_CLOSED]
        u = spool_command(P, u, uc)
        open_frac = proportional_opening(u, P[_m.P_POLY0], P[_m.P_POLY1], P[_m.P_POLY2], uc)
        V, dV = self.geometry(y[Y_PHI])
        Tp, Tdrive, pch = self._drive(y, cmd, V, dV)
        omega = y[Y_OMEGA]
        if self.stuck:
            dy[Y_PHI] = 0.0
            dy[Y_OMEGA] = 0.0
            omega = 0.0
        else:
            _, Tk = self._friction(omega, self.brake_on)
            c = P[_m.P_C_VISC] + viscous_coefficient(P)
            dy[Y_PHI] = omega
            dy[Y_OMEGA] = (Tdrive - self.slip * Tk - c * omega) / P[_m.P_J]
        # orifices
        psup = y[Y_PSUP]
        pA0, pE0, pB0 = y[self.tp[0]], y[self.tp[1]], y[self.tp[2]]
        cd, bd = P[_m.P_C_DIR], P[_m.P_B_DIR]
        f = _iso_vec(
            np.array([psup, psup, pA0, pB0, pE0]),
            np.array([pA0, pB0, pE0, pE0, P[_m.P_P_ATM]]),
            np.array([cd * sA, cd * sB, cd * (1.0 - sA), cd * (1.0 - sB), P[_m.P_C_PROP] * open_frac]),
            np.array([bd, bd, bd, bd, P[_m.P_B_PROP]]),
        )
        f_sa, f_sb, f_ve_a, f_ve_b, f_ex = f
        msup = f_sa + f_sb
        target, tau = droop(P, P[_m.P_P_SET], msup)
        if tau > 0.0:
            dy[Y_PSUP] = (target - psup) / tau
        dy[Y_MSUP] = msup
        dy[Y_MEXH] = f_ex
        ext_in = (f_sa - f_ve_a, f_ve_a + f_ve_b - f_ex, f_sb - f_ve_b)
        D = P[_m.P_TUBE_D]
        node_in = np.empty(3)
        for t_ in range(3):
            ns, p0, q0 = self.nseg[t_], self.tp[t_], self.tq[t_]
            p = y[p0 : p0 + ns]
            q = y[q0 : q0 + ns]
            pr = np.empty(ns)
            pr[:-1] = p[1:]
            pr[-1] = y[Y_ND_P + t_]
            rho = 0.5 * (p + pr) / RT
            Rt = _rt_vec(q, D)
            dy[q0 : q0 + ns] = area * (p - pr) / self.lx[t_] - Rt / rho * q
            qin = np.empty(ns)
            qin[0] = ext_in[t_]
            qin[1:] = q[:-1]
            dy[p0 : p0 + ns] = kap * RT * (qin - q) / (area * self.dx[t_])
            node_in[t_] = q[-1]
        # vane leakage (effect)
        leak_node = np.zeros(3)
        leak_ch = np.zeros(NV)
        gl = leak_conductance(P)
        if gl > 0.0:
            for k in range(NV):
                km = (k - 1) % NV
                ql = gl * (pch[km] - pch[k])
                if self.port[km] >= 0:
                    leak_node[self.port[km]] -= ql
                else:
                    leak_ch[km] -= ql
                if self.port[k] >= 0:
                    leak_node[self.port[k]] += ql
                else:
                    leak_ch[k] += ql
        dVdt = dV * omega
        for j in range(3):
            on = self.port == j
            Ve = self.vport[j] + V[on].sum()
            mdot = node_in[j] + leak_node[j]
            dy[Y_ND_M + j] = mdot
            dy[Y_ND_P + j] = n * (RT * mdot - y[Y_ND_P + j] * dVdt[on].sum()) / Ve
        for k in range(NV):
            if self.port[k] < 0:
                dy[Y_CH_M + k] = leak_ch[k]
                dy[Y_CH_P + k] = n * (RT * leak_ch[k] - y[Y_CH_P + k] * dVdt[k]) / V[k]
        return dy

    # ------------------------------------------------------------------ events
    def _events(self):
        ev = []
        if self.stuck:

            def breakaway(t, y):
                V, dV = self.geometry(y[Y_PHI])
                _, Td, _ = self._drive(y, self.cmd, V, dV)
                Ts, _ = self._friction(0.0, self.brake_on)
                return abs(Td) - Ts

            breakaway.terminal = True
            breakaway.direction = 1
            ev.append(("breakaway", breakaway))
        else:

            def stop(t, y):
                return self.slip * y[Y_OMEGA]

            stop.terminal = True
            stop.direction = -1
            ev.append(("stop", stop))
            lo, hi = self._lo, self._hi

            def up(t, y):
                return y[Y_PHI] - hi

            up.terminal = True
            up.direction = 1

            def down(t, y):
                return y[Y_PHI] - lo

            down.terminal = True
            down.direction = -1
            ev.append(("up", up))
            ev.append(("down", down))
        return ev

    def _reconnect(self, y, new_port):
        """Chambers whose port changed: split from / mix into the nodes (as the kernel does)."""
        V, _ = self.geometry(y[Y_PHI])
        port = self.port.copy()
        for k in range(NV):
            o_old, o_new = port[k], new_port[k]
            if o_old == o_new:
                continue
            if o_old >= 0:
                ve = self.vport[o_old] + V[port == o_old].sum()
                share = y[Y_ND_M + o_old] * V[k] / ve
                y[Y_CH_M + k] = share
                y[Y_ND_M + o_old] -= share
                y[Y_CH_P + k] = y[Y_ND_P + o_old]
                port[k] = -1
            if o_new >= 0:
                ve = self.vport[o_new] + V[port == o_new].sum()
                y[Y_ND_P + o_new] = (y[Y_ND_P + o_new] * ve + y[Y_CH_P + k] * V[k]) / (ve + V[k])
                y[Y_ND_M + o_new] += y[Y_CH_M + k]
                port[k] = o_new
        self.port = port

    def _set_bracket(self, phi, exclude=None):
        lo, hi = self.bracket(phi)
        if exclude == "up":  # just crossed an edge upwards: it is now the lower edge
            lo = self._hi
            _, hi = self.bracket(lo + 1e-12)
        elif exclude == "down":
            hi = self._lo
            lo, _ = self.bracket(hi - 1e-12)
        self._lo, self._hi = lo, hi

    def _start_slip(self, y, Td):
        self.stuck = False
        self.slip = 1.0 if Td > 0.0 else -1.0
        y[Y_OMEGA] = 0.0
        self._set_bracket(y[Y_PHI])

    def _check_breakaway(self, y):
        if self.stuck:
            V, dV = self.geometry(y[Y_PHI])
            _, Td, _ = self._drive(y, self.cmd, V, dV)
            Ts, _ = self._friction(0.0, self.brake_on)
            if abs(Td) > Ts:
                self._start_slip(y, Td)

    def _jac(self, t, y):
        """Sparse finite-difference Jacobian, reused across periods while Newton converges.

        The Jacobian only steers the Newton iterations of the implicit method
        (the error control does not use it), so a recent one serves until the
        solver asks twice within one call, which means its iteration failed.
        """
        from scipy.optimize._numdiff import approx_derivative

        if self._jac_cache is not None and not self._jac_fresh_needed:
            self._jac_fresh_needed = True
            return self._jac_cache
        f0 = self.rhs(t, y)
        J = approx_derivative(
            lambda z: self.rhs(t, z), y, method="2-point", f0=f0, sparsity=(self._sparsity, self._groups)
        )
        self._jac_cache = J.tocsc()
        self._jac_fresh_needed = True
        return self._jac_cache

    def _integrate(self, t0, t1):
        y = self.y
        t = t0
        guard = 0
        while t1 - t > 1e-13:
            guard += 1
            if guard > 10000:
                raise RuntimeError("reference integrator: too many events in one period")
            self._check_breakaway(y)
            names, evs = zip(*self._events())
            implicit = self.method in ("BDF", "Radau")
            self._jac_fresh_needed = False
            sol = solve_ivp(
                self.rhs,
                (t, t1),
                y,
                method=self.method,
                events=list(evs),
                rtol=self.rtol,
                atol=self._atol,
                jac=self._jac if implicit else None,
                first_step=min(self.first_step, t1 - t),
            )
            if sol.status == -1:
                raise RuntimeError(f"reference integrator failed: {sol.message}")
            if sol.status == 0:
                y = sol.y[:, -1].copy()
                t = t1
                break
            # the earliest terminal event
            te, i = min((sol.t_events[i][0], i) for i in range(len(evs)) if len(sol.t_events[i]))
            y = sol.y_events[i][0].copy()
            t = te
            name = names[i]
            if name == "breakaway":
                V, dV = self.geometry(y[Y_PHI])
                _, Td, _ = self._drive(y, self.cmd, V, dV)
                self._start_slip(y, Td)
            elif name == "stop":
                y[Y_OMEGA] = 0.0
                V, dV = self.geometry(y[Y_PHI])
                _, Td, _ = self._drive(y, self.cmd, V, dV)
                Ts, _ = self._friction(0.0, self.brake_on)
                if abs(Td) <= Ts:
                    self.stuck = True
                else:
                    self._start_slip(y, Td)
            elif name in ("up", "down"):
                edge = self._hi if name == "up" else self._lo
                y[Y_PHI] = edge
                step = 1e-9 if name == "up" else -1e-9
                self._reconnect(y, self.ports_at(edge + step))
                self._set_bracket(edge, exclude=name)
        self.y = y
        return y

    # ------------------------------------------------------------------ one period
    def step(self, cmd):
        """Advance by one 1 ms period with ``cmd`` (kernel command row) held."""
        P = self.P
        self.cmd = cmd
        dt = 1e-3
        t0 = self.t
        t1 = t0 + dt
        dirc = cmd[_m.C_DIR]
        self.tgtA = 1.0 if dirc > 0.5 else 0.0
        self.tgtB = 1.0 if dirc < -0.5 else 0.0
        self.t_int0 = t0
        bc = 1.0 if cmd[_m.C_BRAKE] > 0.5 else 0.0
        if bc != self.bcmd:
            self.bcmd = bc
            self.t_bchange = t0
        phid = cmd[_m.C_PHIDRIVE]
        if not math.isnan(phid):
            y = self.y
            y[Y_PHI] = phid
            y[Y_OMEGA] = 0.0
            self._reconnect(y, self.ports_at(phid))
            self.stuck = True
        # the brake switches at t_change + delay: split the period there
        t_sw = self.t_bchange + P[_m.P_BRAKE_DELAY]
        cuts = [t0]
        if self.brake != self.bcmd and t0 < t_sw < t1:
            cuts.append(t_sw)
        elif self.brake != self.bcmd and t_sw <= t0:
            self.brake = self.bcmd
        cuts.append(t1)
        for a, b in zip(cuts[:-1], cuts[1:]):
            if a > t0:
                self.brake = self.bcmd
            self.brake_on = self.brake > 0.5
            if math.isnan(phid):
                self._integrate(a, b)
        self.brake_on = self.brake > 0.5
        sA, sB = self._spool(dt)
        self.sA, self.sB = sA, sB
        self.t = t1
        y = self.y
        # encoder wheel behind the coupling play (backlash effect)
        self.phiw = encoder_wheel(P, self.phiw, y[Y_PHI])
        V, dV = self.geometry(y[Y_PHI])
        Tp, Td, _ = self._drive(y, cmd, V, dV)
        Ts, _ = self._friction(y[Y_OMEGA], self.brake_on)
        if self.stuck:
            self.torque = Td * P[_m.P_PRONY_S] / Ts if Ts > 0.0 else 0.0
        else:
            self.torque = P[_m.P_PRONY_K] * (1.0 if y[Y_OMEGA] > 0.0 else -1.0)
        self.tpneu = Tp

    def signals(self):
        y = self.y
        return {
            "phi_true": y[Y_PHI],
            "omega": 0.0 if self.stuck else y[Y_OMEGA],
            "phi_wheel": self.phiw,
            "p_a": y[Y_ND_P],
            "p_b": y[Y_ND_P + 2],
            "p_exhaust": y[Y_ND_P + 1],
            "p_supply": y[Y_PSUP],
            "torque": self.torque,
            "torque_pneumatic": self.tpneu,
            "m_supply_cum": y[Y_MSUP],
            "m_exhaust_cum": y[Y_MEXH],
            "p_a_valve": y[self.tp[0]],
            "p_b_valve": y[self.tp[2]],
            "p_exhaust_valve": y[self.tp[1]],
        }

    def total_mass(self):
        """Air in the nodes and sealed chambers [kg] (tube masses are not states here)."""
        y = self.y
        return float(y[Y_ND_M : Y_ND_M + 3].sum() + y[Y_CH_M : Y_CH_M + NV][self.port < 0].sum())


def _geom_from_P(P):
    from benchctl.sim.geometry import VaneMotorGeometry

    return VaneMotorGeometry(stator_radius_m=P[_m.P_STATOR_R], eccentricity_m=P[_m.P_ECC], length_m=P[_m.P_MOTOR_L])


class ReferenceSimulator:
    """``n`` independent trials integrated by ``solve_ivp``; the interface of :class:`benchctl.sim.Simulator`.

    Parameters
    ----------
    setups, n, params :
        As :class:`~benchctl.sim.Simulator`.
    rtol : float
        Relative tolerance of the solver (absolute tolerances are set per state:
        0.01 Pa, 1e-9 rad, ...).
    method : str
        ``solve_ivp`` method. ``"BDF"`` (default; with a sparse finite-difference
        Jacobian) copes with the stiff laminar orifice region; ``"LSODA"`` and
        ``"RK45"`` work too.
    """

    def __init__(self, setups, n: int, params: SimParams | None = None, rtol: float = 1e-6, method: str = "BDF"):
        self.params = params or SimParams()
        if isinstance(setups, BenchSetup):
            setups = [setups] * n
        self.setups = list(setups)
        self.n = n
        self.trials = [_Trial(_m.pack(s, self.params), rtol, method) for s in self.setups]
        self.cpr = self.params.sensors.encoder_counts_per_rev
        self._cmd = np.zeros((n, _m.N_CMD))

    def reset(self, phi0, p_init, dir0, rows=None) -> None:
        """Put trials (all, or ``rows``) at rest at ``phi0`` with every volume at ``p_init``.

        Parameters
        ----------
        phi0 : float or array_like
            Shaft angle, in rad: a scalar or one value per trial (length ``n``, indexed by trial number
            also when ``rows`` is given).
        p_init : float or array_like
            Pressure of every chamber, port node and tube segment, in Pa, absolute; as ``phi0``.
        dir0 : int or array_like
            Directional valve energised at the start (positive A, negative B, 0 neither); as ``phi0``.
        rows : iterable of int, optional
            Trials to reset; ``None`` resets all.
        """
        rows = range(self.n) if rows is None else rows
        phi0 = np.broadcast_to(np.asarray(phi0, float), (self.n,))
        p_init = np.broadcast_to(np.asarray(p_init, float), (self.n,))
        dir0 = np.broadcast_to(np.asarray(dir0), (self.n,))
        for i in rows:
            self.trials[i].reset(phi0[i], p_init[i], dir0[i])

    def load_kernel_state(self, X) -> None:
        """Start every row from the matching row of a kernel state array (see :meth:`_Trial.load_kernel_state`).

        Parameters
        ----------
        X : numpy.ndarray
            Kernel states (:mod:`benchctl.sim.model` layout), shape (n, N_STATE) with row i for trial i,
            or (N_STATE,) when there is one trial.
        """
        X = np.atleast_2d(X)
        for i, tr in enumerate(self.trials):
            tr.load_kernel_state(X[i])

    def step(self, dir, u_prop, brake=None, torque_ext=None, phi_drive=None) -> dict[str, np.ndarray]:
        """Advance every trial by one 1 ms period with the commands held (zero-order hold).

        Parameters
        ----------
        dir : float or numpy.ndarray
            Directional valves, per trial or one for all: +1 energises valve A (supply to inlet A), -1 valve B,
            0 neither (both inlets vented to the exhaust line); the switch points are +0.5 and -0.5.
        u_prop : float or numpy.ndarray
            Proportional exhaust valve's command, in V (closed at and below 5 V, fully open at 10 V).
        brake : float or numpy.ndarray, optional
            Disc brake command, engaged above 0.5 (the brake follows after its delay); ``None`` releases it.
        torque_ext : float or numpy.ndarray, optional
            External torque on the shaft, in N m, added to the pneumatic torque; ``None`` means 0.
        phi_drive : float or numpy.ndarray, optional
            Shaft angle imposed by an external drive, in rad (the shaft is held there); NaN entries leave
            those trials free, ``None`` leaves every trial free.

        Returns
        -------
        dict of str to numpy.ndarray
            The true (noise-free) signals, with the keys and units of :meth:`benchctl.sim.Simulator.signals`,
            each of shape (n,).

        Raises
        ------
        RuntimeError
            If ``solve_ivp`` fails or a period needs more than 10000 event restarts.
        """
        c = fill_commands(self._cmd, dir, u_prop, brake, torque_ext, phi_drive)
        for i, tr in enumerate(self.trials):
            tr.step(c[i].copy())
        return self.signals()

    def signals(self) -> dict[str, np.ndarray]:
        sig = [tr.signals() for tr in self.trials]
        return {k: np.array([s[k] for s in sig], float) for k in sig[0]}

    def encoder(self) -> np.ndarray:
        return quantise_angle(np.array([tr.phiw for tr in self.trials]), self.cpr)

    def state_signals(self) -> dict[str, np.ndarray]:
        s = self.signals()
        return {
            k: s[k]
            for k in ("phi_wheel", "p_a", "p_exhaust", "p_b", "p_supply", "p_a_valve", "p_exhaust_valve", "p_b_valve")
        }

    @property
    def rhs_calls(self) -> int:
        return sum(tr.rhs_calls for tr in self.trials)


def _step_rows(self, rows, dir, u_prop):
    """Advance only ``rows`` (the others keep their state); ``omega``/``phi_wheel`` of every row."""
    for j, i in enumerate(rows):
        c = np.zeros(_m.N_CMD)
        c[_m.C_DIR] = dir[j]
        c[_m.C_U] = u_prop[j]
        c[_m.C_PHIDRIVE] = np.nan
        self.trials[i].step(c)
    s = self.signals()
    return {"omega": s["omega"], "phi_wheel": s["phi_wheel"]}


ReferenceSimulator.step_rows = _step_rows
