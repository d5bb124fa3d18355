"""The assembled nonlinear bench model and its compiled, trial-vectorised integrator.

Topology (thesis §3.2.4, Fig. 3.11; ``docs/model.md``)::

    supply ─► valve A (3/2 NC) ─ tube A ─► inlet-A node ┐
    supply ─► valve B (3/2 NC) ─ tube B ─► inlet-B node ┤ 5 vane chambers ── shaft
              exhaust node ─ tube E ─► proportional valve ─► atmosphere
    valve A/B vent ports ─► valve end of tube E (the exhaust line)

State per trial (one row of ``X``): shaft angle and speed with a stick flag,
valve spool states, brake state, supply pressure, the five chambers (pressure,
mass, volume, which port they are open to), the three motor port nodes
(pressure and mass, each lumped with the chambers open to it), and per tube the
segment pressures, masses and interface mass flows.

Numerics: fixed sub-steps inside each 1 ms controller period (zero-order hold on
the commands), at least ``min_substeps`` and more when the shaft turns fast so
that no step moves a vane by more than ``max_step_deg``; fewer in a *calm* period
of a held shaft, whose tube waves have died down (``SimParams.calm_dp_pa``,
:func:`_held_calm`). Tube interface flows
use symplectic Euler with the resistance implicit; orifice flows (ISO 6358)
are integrated linearly implicitly, which keeps the
stiff laminar region stable at any step (a linearly implicit solve of the three
valve-end nodes); sealed chambers follow p Vⁿ = const
exactly. Every mass exchange is written once with opposite signs, so the
total mass is conserved to rounding (see ``tests/test_physics_*``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from benchctl.plan import BenchSetup
from benchctl.sim import effects as fx
from benchctl.sim.effects.backlash import encoder_wheel
from benchctl.sim.effects.coulomb_friction import coulomb_levels
from benchctl.sim.effects.stribeck_friction import stribeck_excess, stribeck_levels
from benchctl.sim.effects.supply_droop import droop
from benchctl.sim.effects.torque_offset import offset_torque
from benchctl.sim.effects.torque_ripple import ripple_torque
from benchctl.sim.effects.valve_deadband import spool_command
from benchctl.sim.effects.vane_leakage import leak_conductance
from benchctl.sim.effects.viscous_friction import viscous_coefficient
from benchctl.sim.friction import DiscBrakeParams, MechanicsParams, karnopp_step
from benchctl.sim.gas import KAPPA, MU_AIR, N_POLY, P_ATM, R_AIR, T0
from benchctl.sim.geometry import N_VANES, VaneMotorGeometry, cumulative_volume, vane_area_moment
from benchctl.sim.sensors import SensorParams
from benchctl.sim.tubes import (
    TubeDiscretisation,
    laminar_resistance,
    n_segments,
    resistance_per_length,
    reynolds_per_flow,
    turbulent_coefficient,
)
from benchctl.sim.valves import (
    DM3_S_BAR,
    DirectionalValveParams,
    ProportionalValveParams,
    iso6358_flow,
    iso6358_flow_slope,
    proportional_opening,
)

NV = N_VANES
NMAX = 24
# ---- state layout -------------------------------------------------------------------------
S_PHI, S_OMEGA, S_STUCK, S_UEFF, S_SA, S_SB, S_BRAKE, S_BTIMER, S_BCMD, S_PSUP, S_PHIW = range(11)
S_MSUP_CUM, S_MEXH_CUM = 11, 12
S_CH_P = 13
S_CH_M = S_CH_P + NV
S_CH_V = S_CH_M + NV
S_CH_O = S_CH_V + NV
S_ND_P = S_CH_O + NV  # nodes: 0 = inlet A, 1 = exhaust, 2 = inlet B (window order)
S_ND_M = S_ND_P + 3
S_TUBE = S_ND_M + 3  # tube t (0=A, 1=E, 2=B): p[NMAX], m[NMAX], q[NMAX]
# step control: how far the pressures bent off a straight line in the last held periods [Pa] and the
# commands of the last period (see :func:`_held_calm`, :func:`_bend`)
S_CALM_DP = S_TUBE + 3 * 3 * NMAX  # the larger of the last two periods' bends
S_CALM_BEND = S_CALM_DP + 1  # the last period's
S_CMD_PREV = S_CALM_BEND + 1  # C_DIR, C_U, C_BRAKE, C_TEXT
N_STATE = S_CMD_PREV + 4
PRESSURE_IDX = np.array(
    list(range(S_CH_P, S_CH_P + NV))
    + list(range(S_ND_P, S_ND_P + 3))
    + [S_TUBE + t * 3 * NMAX + i for t in range(3) for i in range(NMAX)]
)
"""State slots of every pressure: the chambers (a chamber open to a port keeps its last sealed value),
the motor nodes, and every tube's segments (the unused ones stay 0)."""
N_PRESSURES = len(PRESSURE_IDX)

# ---- outputs per ms -------------------------------------------------------------------------
O_PHI, O_OMEGA, O_PA, O_PE, O_PB, O_PSUP, O_TORQUE, O_PHIW, O_MSUP, O_MEXH, O_TPNEU, O_UEFF = range(12)
O_PA_VALVE, O_PE_VALVE, O_PB_VALVE = 12, 13, 14
N_OUT = 15

# ---- command columns --------------------------------------------------------------------------
C_DIR, C_U, C_BRAKE, C_TEXT, C_PHIDRIVE = range(5)
N_CMD = 5

# ---- parameter vector ---------------------------------------------------------------------------
# One slot per name, written out so that every slot can be found by name; _PNAMES lists them in order
# (tests/test_sim_reference.py checks that the two agree).
P_STATOR_R = 0
P_ECC = 1
P_MOTOR_L = 2
P_GAMMA = 3
P_WA0 = 4
P_WA1 = 5
P_WE0 = 6
P_WE1 = 7
P_WB0 = 8
P_WB1 = 9
P_VPORT_A = 10
P_VPORT_E = 11
P_VPORT_B = 12
P_J = 13
P_F_MOTOR = 14
P_C_VISC = 15
P_PRONY_S = 16
P_PRONY_K = 17
P_NPS_S = 18
P_NPS_K = 19
P_NPS_SPRING = 20
P_BRAKE_DELAY = 21
P_BRAKE_HOLD = 22
P_P_SET = 23
P_P_ATM = 24
P_C_DIR = 25
P_B_DIR = 26
P_T_SWITCH = 27
P_C_PROP = 28
P_B_PROP = 29
P_POLY0 = 30
P_POLY1 = 31
P_POLY2 = 32
P_TAU_SPOOL = 33
P_U_CLOSED = 34
P_TUBE_D = 35
P_AREA = 36
P_NSEG_A = 37
P_NSEG_E = 38
P_NSEG_B = 39
P_DX_A = 40
P_DX_E = 41
P_DX_B = 42
P_N_POLY = 43
P_KAPPA = 44
P_RT = 45
# effects (zero = off): each effect writes out its own slots in its module under benchctl/sim/effects/
# (P_FX_OFFSET = 46 in torque_offset.py … P_FX_BACKLASH = 59 in backlash.py); a new effect takes the next
# free index, N_PARAM
# numerics: held-shaft step control (calm_dp = 0: off)
P_CALM_DP = 60
P_CALM_SUB = 61
P_CALM_DU = 62
_BASE_NAMES = {
    "stator_r": P_STATOR_R,
    "ecc": P_ECC,
    "motor_l": P_MOTOR_L,
    "gamma": P_GAMMA,
    "wa0": P_WA0,
    "wa1": P_WA1,
    "we0": P_WE0,
    "we1": P_WE1,
    "wb0": P_WB0,
    "wb1": P_WB1,
    "vport_a": P_VPORT_A,
    "vport_e": P_VPORT_E,
    "vport_b": P_VPORT_B,
    "J": P_J,
    "f_motor": P_F_MOTOR,
    "c_visc": P_C_VISC,
    "prony_s": P_PRONY_S,
    "prony_k": P_PRONY_K,
    "nps_s": P_NPS_S,
    "nps_k": P_NPS_K,
    "nps_spring": P_NPS_SPRING,
    "brake_delay": P_BRAKE_DELAY,
    "brake_hold": P_BRAKE_HOLD,
    "p_set": P_P_SET,
    "p_atm": P_P_ATM,
    "c_dir": P_C_DIR,
    "b_dir": P_B_DIR,
    "t_switch": P_T_SWITCH,
    "c_prop": P_C_PROP,
    "b_prop": P_B_PROP,
    "poly0": P_POLY0,
    "poly1": P_POLY1,
    "poly2": P_POLY2,
    "tau_spool": P_TAU_SPOOL,
    "u_closed": P_U_CLOSED,
    "tube_d": P_TUBE_D,
    "area": P_AREA,
    "nseg_a": P_NSEG_A,
    "nseg_e": P_NSEG_E,
    "nseg_b": P_NSEG_B,
    "dx_a": P_DX_A,
    "dx_e": P_DX_E,
    "dx_b": P_DX_B,
    "n_poly": P_N_POLY,
    "kappa": P_KAPPA,
    "RT": P_RT,
    "calm_dp": P_CALM_DP,
    "calm_sub": P_CALM_SUB,
    "calm_du": P_CALM_DU,
}


def _slot_names() -> list[str]:
    """The parameter vector's slot names by index: the thesis model's and step control's
    (:data:`_BASE_NAMES`) and every effect's (:data:`benchctl.sim.effects.EFFECT_SLOTS`); two names on
    one index, or an index without a name, is an error at import."""
    at: dict[int, str] = {}
    for name, idx in list(_BASE_NAMES.items()) + list(fx.EFFECT_SLOTS.items()):
        if idx in at:
            raise RuntimeError(f"parameter slots '{at[idx]}' and '{name}' share index {idx}")
        at[idx] = name
    missing = sorted(set(range(len(at))) - set(at))
    if missing:
        raise RuntimeError(f"parameter slots {missing} have no name")
    return [at[i] for i in range(len(at))]


_PNAMES = _slot_names()
PIDX = {n: i for i, n in enumerate(_PNAMES)}
N_PARAM = len(_PNAMES)


@dataclass(frozen=True)
class SimParams:
    """Every physical parameter of the simulator, one dataclass per component.

    Each default is documented where it is defined, with its source (thesis
    section, datasheet, or *estimate*). Calibration replaces them with fitted
    values; :mod:`benchctl.sim.calibration_record` lists which were set to meet
    which figure.
    """

    geometry: VaneMotorGeometry = field(default_factory=VaneMotorGeometry)
    mechanics: MechanicsParams = field(default_factory=MechanicsParams)
    brake: DiscBrakeParams = field(default_factory=DiscBrakeParams)
    directional: DirectionalValveParams = field(default_factory=DirectionalValveParams)
    proportional: ProportionalValveParams = field(default_factory=ProportionalValveParams)
    tubes: TubeDiscretisation = field(default_factory=TubeDiscretisation)
    sensors: SensorParams = field(default_factory=SensorParams)
    min_substeps: int = 20
    """Sub-steps per 1 ms controller period (dt = 50 µs)."""
    max_step_deg: float = 0.5
    """Largest shaft rotation per sub-step; more sub-steps are taken at high speed."""
    calm_dp_pa: float = 1.0
    """Held-shaft step control [Pa]; 0 turns it off. A period is *calm* — and takes only the sub-steps
    the tube waves' stability needs (``calm_omega_dt``) instead of ``min_substeps`` — when the shaft
    stood still through the two periods before it under the same commands, the valves had settled,
    and in both no pressure of the bench bent away from a straight line by this much (the check of
    ``benchctl.sim.model._bend``: a steady creep through the vane clearances passes at any rate, a
    wave still ringing in a tube does not).

    *Estimate*, set by measurement (``docs/simulator.md``, "Step control"): on 40 benches held for
    3 s after priming, calm stepping at 4 sub-steps stayed within 2.3 Pa of the 20-sub-step
    pressures at 1 Pa and within 6.7 Pa at 3 Pa, but went 360 Pa off at 10 Pa (it entered the long
    step while a wave still rang). At 1 Pa two thirds of the 5 m campaign's periods are calm."""
    calm_du_V: float = 0.01
    """Largest change of the proportional valve's command between two calm periods [V]. A PID's
    integral ramps a stuck shaft's command by ≈ 2e-5 V per period; the spool's first-order lag is
    integrated exactly at any step, and a change that stirs the pressures shows in the next check."""
    calm_omega_dt: float = 1.1
    """ω·dt of the lines' highest mode in a calm period's sub-step (``benchctl.sim.model.highest_mode_rad_s``;
    symplectic Euler is stable up to 2). 5 m tubes: 4 sub-steps; 2 m: 7; 0.7 m: 8."""


def pack(setup: BenchSetup, params: SimParams | None = None) -> np.ndarray:
    """Flatten a bench set-up and the model parameters into the kernel's parameter vector.

    Parameters
    ----------
    setup : BenchSetup
        Physical set-up of the bench: supply pressure (in Pa, absolute), tube lengths and inner
        diameter (in m), Prony brake and NPS load torques (in N m) and the switched effects
        (validated by :func:`benchctl.sim.effects.resolve_effects`).
    params : SimParams, optional
        Model parameters; ``None`` uses the documented defaults (``SimParams()``).

    Returns
    -------
    numpy.ndarray
        Parameter vector of shape (N_PARAM,), one slot per name of ``_PNAMES`` (index it with
        :data:`PIDX` or the ``P_*`` constants), in SI units: lengths in m, volumes in m^3, angles in rad,
        torques in N m, pressures in Pa (absolute), conductances in m^3/(s·Pa), times in s. Effects that
        are off leave their slots at 0.

    Raises
    ------
    ValueError
        If the port layout lets a chamber bridge two ports or the eccentricity is out of range
        (:meth:`VaneMotorGeometry.check`), the motor does not have 5 vanes, a tube needs more than
        ``NMAX`` segments, ``setup.effects`` is invalid, or step control is on with
        ``params.calm_omega_dt`` of 2 or more (:func:`calm_substeps`).
    """
    p = params or SimParams()
    g = p.geometry
    g.check()
    wa, we, wb = g.windows_rad()
    P = np.zeros(N_PARAM)

    def s(name, v):
        P[PIDX[name]] = float(v)

    s("stator_r", g.stator_radius_m)
    s("ecc", g.eccentricity_m)
    s("motor_l", g.length_m)
    s("gamma", 2 * math.pi / g.n_vanes)
    if g.n_vanes != NV:
        raise ValueError("the compiled model is built for 5 vanes")
    s("wa0", wa[0])
    s("wa1", wa[1])
    s("we0", we[0])
    s("we1", we[1])
    s("wb0", wb[0])
    s("wb1", wb[1])
    s("vport_a", g.port_volume_inlet_m3)
    s("vport_b", g.port_volume_inlet_m3)
    s("vport_e", g.port_volume_exhaust_m3)
    m = p.mechanics
    s("J", m.inertia_kgm2)
    s("f_motor", m.dry_friction_Nm)
    s("c_visc", m.viscous_Nm_s)
    s("prony_s", setup.prony_static_Nm)
    s("prony_k", setup.prony_kinetic_Nm)
    nps = setup.nps_load or {}
    s("nps_s", nps.get("static_Nm", 0.0))
    s("nps_k", nps.get("kinetic_Nm", 0.0))
    s("nps_spring", nps.get("spring_preload_Nm", 0.0))
    s("brake_delay", p.brake.delay_s)
    s("brake_hold", p.brake.holding_Nm)
    s("p_set", setup.p_supply_pa)
    s("p_atm", P_ATM)
    dv = p.directional
    s("c_dir", dv.conductance_dm3_s_bar * DM3_S_BAR)
    s("b_dir", dv.critical_ratio)
    s("t_switch", dv.switching_time_s)
    pv = p.proportional
    s("c_prop", pv.conductance_dm3_s_bar * DM3_S_BAR)
    s("b_prop", pv.critical_ratio)
    s("poly0", pv.poly[0])
    s("poly1", pv.poly[1])
    s("poly2", pv.poly[2])
    s("tau_spool", pv.spool_time_constant_s)
    s("u_closed", pv.u_closed_V)
    D = setup.tube_inner_diameter_m
    s("tube_d", D)
    s("area", 0.25 * math.pi * D * D)
    for key, L in (("a", setup.tube_a_m), ("e", setup.tube_exhaust_m), ("b", setup.tube_b_m)):
        n = n_segments(L, p.tubes)
        if n > NMAX:
            raise ValueError(
                f"{n} segments for a {L:g} m tube, but the kernel's state holds at most NMAX = {NMAX} "
                f"per tube (TubeDiscretisation.max_segments = {p.tubes.max_segments})"
            )
        s("nseg_" + key, n)
        s("dx_" + key, max(L, p.tubes.min_length_m) / n)
    s("n_poly", N_POLY)
    s("kappa", KAPPA)
    s("RT", R_AIR * T0)
    s("fx_leak", g.clearance_leakage_kg_s_Pa)
    for e in fx.resolve_effects(setup.effects).values():
        e.write(P, PIDX)
    n_calm, dp_calm = calm_substeps(P, p)
    s("calm_sub", n_calm)
    s("calm_dp", dp_calm)
    s("calm_du", p.calm_du_V)
    return P


CALM_ALIAS_HZ = 2000.0
"""Frequency below which the calm check cannot be fooled [Hz]. A held period's pressures are checked
part-way (after sub-step ``n // 2`` of ``n``: between a third and a half of the period) against the
straight line from its start to its end (:func:`_bend`); a tone passes unseen only if its frequency is
a multiple of 1/(that time) ≥ 2 kHz. Step control is only used when the lumped lines' highest mode
(:func:`highest_mode_rad_s`) is below this."""


def highest_mode_rad_s(P: np.ndarray) -> float:
    """Highest natural angular frequency of the lumped tube lines and motor nodes [rad/s].

    Between two segments (capacities A Δx / (κ R T), inertance Δx / A) the lumped line's highest mode is
    ω = 2 c / Δx. The half interface into a motor node (inertance Δx / 2A) between the last segment and
    the node (capacity V_node / (n R T)) rings at ω² = 2 c² / Δx² · (1 + C_seg / C_node); the node is
    taken at its port volume alone (no chamber open to it), the smallest it gets.

    Parameters
    ----------
    P : numpy.ndarray
        Parameter vector of one set-up, shape (N_PARAM,), as made by :func:`pack`.

    Returns
    -------
    float
        The largest, over the three tubes, of the segment-to-segment mode 2 c / Δx and the mode of the
        half interface into the motor node, in rad/s.

    Examples
    --------
    >>> from benchctl.plan import BenchSetup
    >>> round(highest_mode_rad_s(pack(BenchSetup(5.0e5, 5.0, 5.0, 5.0, 2.5e-3, 7.32e-3, 5.37e-3))))
    4253
    """
    c = math.sqrt(P[PIDX["kappa"]] * P[PIDX["RT"]])
    area = P[PIDX["area"]]
    v_node = min(P[PIDX["vport_a"]], P[PIDX["vport_e"]], P[PIDX["vport_b"]])
    w = 0.0
    for key in ("a", "e", "b"):
        dx = P[PIDX["dx_" + key]]
        ratio = area * dx * P[PIDX["n_poly"]] / (P[PIDX["kappa"]] * v_node)
        w = max(w, 2.0 * c / dx, c / dx * math.sqrt(2.0 * (1.0 + ratio)))
    return w


def calm_substeps(P: np.ndarray, params: SimParams) -> tuple[int, float]:
    """Sub-steps of a calm held period and its threshold [Pa] for one parameter vector; ``(0, 0.0)`` = off.

    The count is the fewest that keep ω·dt of the highest mode (:func:`highest_mode_rad_s`) at
    ``params.calm_omega_dt`` or below (symplectic Euler is stable to 2); the control is off when that
    mode is too fast for the check (:data:`CALM_ALIAS_HZ`) or the count would not be below
    ``min_substeps``.

    Parameters
    ----------
    P : numpy.ndarray
        Parameter vector of one set-up, shape (N_PARAM,), as made by :func:`pack` (which calls this with
        its own, still incomplete vector: only the tube, port-volume and gas slots are read).
    params : SimParams
        Model parameters; ``calm_dp_pa`` (in Pa; 0 or less turns step control off), ``calm_omega_dt``
        (0 or less also turns it off) and ``min_substeps`` are used.

    Returns
    -------
    n_sub : int
        Sub-steps of a calm held period (at least 2), or 0 when step control is off.
    dp_pa : float
        The calm threshold ``params.calm_dp_pa``, in Pa, or 0.0 when step control is off.

    Raises
    ------
    ValueError
        If ``params.calm_omega_dt`` is 2 or more while ``params.calm_dp_pa`` is positive.

    Examples
    --------
    >>> from benchctl.plan import BenchSetup
    >>> s = BenchSetup(5.0e5, 5.0, 5.0, 5.0, 2.5e-3, 7.32e-3, 5.37e-3)
    >>> calm_substeps(pack(s), SimParams())
    (4, 1.0)
    >>> calm_substeps(pack(s), SimParams(calm_dp_pa=0.0))
    (0, 0.0)
    >>> calm_substeps(pack(s), SimParams(calm_omega_dt=2.5))
    Traceback (most recent call last):
    ...
    ValueError: SimParams.calm_omega_dt = 2.5: a calm period's sub-step would be unstable for the lines' highest mode (symplectic Euler needs omega dt < 2)
    """
    if params.calm_dp_pa <= 0.0 or params.calm_omega_dt <= 0.0:
        return 0, 0.0
    if params.calm_omega_dt >= 2.0:
        raise ValueError(
            f"SimParams.calm_omega_dt = {params.calm_omega_dt:g}: a calm period's sub-step would be "
            "unstable for the lines' highest mode (symplectic Euler needs omega dt < 2)"
        )
    w = highest_mode_rad_s(P)
    if w / (2.0 * math.pi) >= CALM_ALIAS_HZ:
        return 0, 0.0
    n = max(2, math.ceil(1e-3 * w / params.calm_omega_dt))
    if n >= params.min_substeps:
        return 0, 0.0
    return n, float(params.calm_dp_pa)


def transport_delay_ms(setup: BenchSetup) -> int:
    """Extra command delay of the ``transport_delay`` effect, in whole controller periods.

    Parameters
    ----------
    setup : BenchSetup
        Bench set-up whose ``effects`` may switch on ``transport_delay``.

    Returns
    -------
    int
        The effect's ``delay_s`` rounded to whole 1 ms periods; 0 when the effect is off.

    Raises
    ------
    ValueError
        If ``setup.effects`` is invalid (:func:`benchctl.sim.effects.resolve_effects`).
    """
    eff = fx.resolve_effects(setup.effects).get("transport_delay")
    return 0 if eff is None else eff.delay_periods(1e-3)


# =====================================================================================
# compiled kernel
# =====================================================================================
_jit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
_jit_sub = nb.njit(cache=True, fastmath=False, nogil=True, _nrt=False, error_model="numpy")
_jit_inl = nb.njit(cache=True, fastmath=False, nogil=True, _nrt=False, error_model="numpy", inline="always")
"""The per-sub-step functions are compiled without numba's reference-counted runtime (NRT):
with it, every call that passes an array increments and decrements its reference count
atomically, which took 22 % of the kernel's time (``perf record``: ``NRT_incref``/
``NRT_decref``). They allocate nothing; their callers pass the scratch arrays."""

_iso = iso6358_flow
_iso_k = iso6358_flow_slope
_popen = proportional_opening
_cumv = cumulative_volume
_vam = vane_area_moment
_rt = resistance_per_length
_RE_LAMINAR = 2000.0
"""Reynolds number below which :func:`benchctl.sim.tubes.resistance_per_length` is laminar."""


@_jit_inl
def _port_of_mod(a, gamma, wa0, wa1, we0, we1, wb0, wb1):
    """As :func:`_port_of` for a leading-vane angle ``a`` already in [0, 2π)."""
    b = a + gamma
    two_pi = 2.0 * math.pi
    if (b > wa0 and a < wa1) or (b > wa0 + two_pi and a < wa1 + two_pi):
        return 0
    if (b > we0 and a < we1) or (b > we0 + two_pi and a < we1 + two_pi):
        return 1
    if (b > wb0 and a < wb1) or (b > wb0 + two_pi and a < wb1 + two_pi):
        return 2
    return -1


@_jit_sub
def _port_of(theta, gamma, wa0, wa1, we0, we1, wb0, wb1):
    """Port a chamber spanning [theta, theta+gamma] is open to: 0 A, 1 E, 2 B, -1 sealed."""
    two_pi = 2.0 * math.pi
    return _port_of_mod(theta - two_pi * math.floor(theta / two_pi), gamma, wa0, wa1, we0, we1, wb0, wb1)


NTAB = 7200
"""Points per revolution of the geometry table (0.05°)."""


def geometry_table(g: VaneMotorGeometry) -> np.ndarray:
    """Eq. (3.3) chamber volume and eq. (3.17) torque arm over one revolution, shape (2, NTAB + 1).

    Row 0: the volume of one chamber as a function of its leading vane angle θ,
    V(θ + γ) − V(θ) with V the cumulative volume of eq. (3.3); row 1: its torque
    arm dV/dφ, the same difference of eq. (3.17)'s dV_α/dα (γ = 2π/5, every
    chamber is the same function of its own angle). The kernel interpolates
    linearly in this table instead of evaluating asin/sin/sqrt for ten vane
    positions per sub-step; the relative error is below 1e-6 of the chamber
    volume (checked in the tests).

    Parameters
    ----------
    g : VaneMotorGeometry
        Motor geometry: stator radius, eccentricity and axial length (in m) and the number of vanes.

    Returns
    -------
    numpy.ndarray
        Shape (2, NTAB + 1), sampled at θ = 2π i / NTAB (in rad) for i = 0 .. NTAB: row 0 the chamber
        volume in m^3, row 1 the torque arm dV/dφ in m^3/rad (torque in N m per Pa of pressure).
    """
    a = np.linspace(0.0, 2 * math.pi, NTAB + 1)
    R, d, L = g.stator_radius_m, g.eccentricity_m, g.length_m
    gamma = 2 * math.pi / g.n_vanes
    cv, vm = cumulative_volume(a, R, d, L), vane_area_moment(a, R, d, L)
    cv1, vm1 = cumulative_volume(a + gamma, R, d, L), vane_area_moment(a + gamma, R, d, L)
    return np.vstack([cv1 - cv, vm1 - vm])


@_jit_inl
def chamber_geometry(phi, P, G, V, dVdphi, port):
    """Volume, torque arm and port of each chamber at shaft angle ``phi`` (:func:`geometry_table`).

    Parameters
    ----------
    phi : float
        Shaft angle, in rad; any value (each chamber's angle is taken modulo 2π). Chamber k is looked up
        at ``phi + k γ``.
    P : numpy.ndarray
        Parameter vector, shape (N_PARAM,) (:func:`pack`); the vane pitch and the port windows are read.
    G : numpy.ndarray
        Geometry table, shape (2, NTAB + 1) (:func:`geometry_table`), interpolated linearly.
    V : numpy.ndarray
        Output, shape (NV,): the volume of each chamber, in m^3; written in place.
    dVdphi : numpy.ndarray
        Output, shape (NV,): the torque arm dV/dφ of each chamber, in m^3/rad; written in place.
    port : numpy.ndarray
        Output, integer, shape (NV,): the port each chamber is open to (0 inlet A, 1 exhaust, 2 inlet B,
        -1 sealed); written in place.
    """
    g = P[P_GAMMA]
    two_pi = 2.0 * math.pi
    scale = NTAB / two_pi
    wa0 = P[P_WA0]
    wa1 = P[P_WA1]
    we0 = P[P_WE0]
    we1 = P[P_WE1]
    wb0 = P[P_WB0]
    wb1 = P[P_WB1]
    for k in range(NV):
        th = phi + g * k
        a = th - two_pi * math.floor(th / two_pi)  # θ mod 2π in [0, 2π)
        x = a * scale
        i = int(x)
        if i >= NTAB:
            i = NTAB - 1
        w = x - i
        V[k] = G[0, i] + w * (G[0, i + 1] - G[0, i])
        dVdphi[k] = G[1, i] + w * (G[1, i + 1] - G[1, i])
        port[k] = _port_of_mod(a, g, wa0, wa1, we0, we1, wb0, wb1)


@_jit_inl
def _pow1p(x, n):
    """(1 + x)ⁿ: the binomial series to x⁸ for |x| < 0.01 (truncation < 1e-18), else ``**``.

    Sealed chambers and port nodes follow p Vⁿ = const over each sub-step, where
    the volume ratio is within 1 % of unity; the series is exact to rounding there
    and costs a few multiplications instead of a ``pow`` call.
    """
    if abs(x) >= 0.01:
        return (1.0 + x) ** n
    s = 1.0
    c = 1.0
    xk = 1.0
    for k in range(8):  # c_k+1 = c_k (n - k) / (k + 1)
        c *= (n - k) * _RECIPROCALS[k]
        xk *= x
        s += c * xk
    return s


_RECIPROCALS = (1.0, 0.5, 1.0 / 3.0, 0.25, 0.2, 1.0 / 6.0, 1.0 / 7.0, 0.125)
"""1/(k + 1) for the binomial coefficients of :func:`_pow1p` (no division per term)."""


@_jit
def init_state(X, P, G, phi0, p_init, dir0):
    """Shaft at rest at ``phi0``, every volume at ``p_init`` [Pa abs], proportional valve closed.

    ``dir0`` (+1, -1 or 0) is the directional valve energised at the start. A
    bench that has been holding position sits with one side energised and the
    exhaust closed, so every line is at supply pressure (``p_init = p_supply``);
    a bench that was vented sits at atmospheric pressure.

    Parameters
    ----------
    X : numpy.ndarray
        State row of one trial, shape (N_STATE,); overwritten in place (the supply at the set point,
        the shaft stuck, no held period seen yet for the step control).
    P : numpy.ndarray
        Parameter vector of the trial, shape (N_PARAM,) (:func:`pack`).
    G : numpy.ndarray
        Geometry table, shape (2, NTAB + 1) (:func:`geometry_table`).
    phi0 : float
        Initial shaft angle, in rad; the encoder wheel starts there too.
    p_init : float
        Initial pressure of every chamber, port node and tube segment, in Pa, absolute.
    dir0 : int
        Directional valve energised at the start: positive valve A, negative valve B, 0 neither.
    """
    X[:] = 0.0
    if dir0 > 0:
        X[S_SA] = 1.0
    elif dir0 < 0:
        X[S_SB] = 1.0
    X[S_PHI] = phi0
    X[S_STUCK] = 1.0
    X[S_UEFF] = P[P_U_CLOSED]
    X[S_PSUP] = P[P_P_SET]
    X[S_PHIW] = phi0
    X[S_CALM_DP] = math.inf  # no held period seen yet
    X[S_CALM_BEND] = math.inf
    for j in range(4):
        X[S_CMD_PREV + j] = math.nan
    RT = P[P_RT]
    pa = p_init
    V = np.zeros(NV)
    dV = np.zeros(NV)
    port = np.zeros(NV, np.int64)
    chamber_geometry(phi0, P, G, V, dV, port)
    vport = (P[P_VPORT_A], P[P_VPORT_E], P[P_VPORT_B])
    for j in range(3):
        X[S_ND_P + j] = pa
        X[S_ND_M + j] = pa * vport[j] / RT
    for k in range(NV):
        X[S_CH_P + k] = pa
        X[S_CH_V + k] = V[k]
        X[S_CH_M + k] = pa * V[k] / RT
        X[S_CH_O + k] = port[k]
        if port[k] >= 0:
            X[S_ND_M + port[k]] += pa * V[k] / RT
    area = P[P_AREA]
    nsegs = (P[P_NSEG_A], P[P_NSEG_E], P[P_NSEG_B])
    dxs = (P[P_DX_A], P[P_DX_E], P[P_DX_B])
    for t in range(3):
        base = S_TUBE + t * 3 * NMAX
        for i in range(int(nsegs[t])):
            X[base + i] = pa
            X[base + NMAX + i] = pa * area * dxs[t] / RT


@_jit_inl
def friction_levels(P, omega, brake_on):
    """Total break-away and sliding dry-friction torque at speed ``omega``.

    Parameters
    ----------
    P : numpy.ndarray
        Parameter vector, shape (N_PARAM,) (:func:`pack`).
    omega : float
        Shaft speed, in rad/s; only the Stribeck term depends on it.
    brake_on : bool
        Whether the disc brake grips: adds its holding torque to the break-away level and 0.8 of it to
        the sliding level.

    Returns
    -------
    T_static : float
        Break-away torque, in N m: the motor's own friction, the Prony brake, the NPS load and the static
        levels of the Coulomb and Stribeck effects (plus the brake).
    T_kinetic : float
        Sliding torque at ``omega``, in N m: the same sources' kinetic levels, plus
        (F_s − F_c) exp(−(ω/v_s)²) when the Stribeck effect is on (plus the brake).
    """
    coul_s, coul_k = coulomb_levels(P)
    str_s, str_k = stribeck_levels(P)
    Ts = P[P_F_MOTOR] + P[P_PRONY_S] + P[P_NPS_S] + coul_s + str_s
    Tk = P[P_F_MOTOR] + P[P_PRONY_K] + P[P_NPS_K] + coul_k + str_k
    Tk += stribeck_excess(P, omega)
    if brake_on:
        Ts += P[P_BRAKE_HOLD]
        Tk += 0.8 * P[P_BRAKE_HOLD]
    return Ts, Tk


@_jit_inl
def _n_not_laminar(q, ns, q_lam):
    """How many of the interface flows ``q[:ns]`` of a tube are not laminar (|q| > q_lam, Re > 2000)."""
    m = 0
    for i in range(ns):
        m += abs(q[i]) > q_lam
    return m


@_jit_inl
def _interfaces_laminar(p, q, n, ca, c_lam):
    """Interface flows ``i -> i+1`` for ``i < n`` of a tube whose flows are all laminar.

    The same symplectic-Euler update as the general loop of :func:`_substep` with
    ``R_t`` the laminar constant (``c_lam`` = 2 dt R T R_lam), with no branch in the
    loop, so that it compiles to packed (SIMD) arithmetic: bit-identical results.
    """
    for i in range(n):
        pl = p[i]
        pr = p[i + 1]
        ps = pl + pr
        q[i] = (q[i] + ca * (pl - pr)) * ps / (ps + c_lam)


@_jit_inl
def _interface_flow(q, pl, pr, c, two_dt_rt, q_lam, r_lam, D):
    """One tube interface's symplectic-Euler update, q ← (q + c Δp) · ps/(ps + 2 dt R T R_t) with
    ps = pl + pr (c = dt A/l) and R_t of :func:`benchctl.sim.tubes.resistance_per_length`,
    the square roots only for a flow that is not laminar."""
    Rt = r_lam if abs(q) <= q_lam else _rt(q, D)
    ps = pl + pr
    return (q + c * (pl - pr)) * ps / (ps + two_dt_rt * Rt)


TURBULENT_PACKED = 2
"""A tube's interface loop takes the branch-free (packed) form of :func:`_interfaces_general` when at
least one interface in ``TURBULENT_PACKED`` is not laminar, else the scalar form that evaluates the
square roots only where needed. Measured on this machine (ns per sub-step, held / throttled /
free-running bench): 2 gave 155 / 242 / 448, 4 gave 155 / 250 / 448, always packed 155 / 275 / 446.
The results are bit-identical either way."""


@_jit_inl
def _interfaces_general(p, q, n, ca, two_dt_rt, q_lam, r_lam, D):
    """Interface flows ``i -> i+1`` for ``i < n`` of a tube with laminar, transitional or turbulent flows.

    The symplectic-Euler update of :func:`_substep` with ``R_t`` of
    :func:`benchctl.sim.tubes.resistance_per_length` (laminar for Re ≤ 2000, Re^0.75
    for Re ≥ 4000, linear blend between; the same expressions, so the same values),
    evaluated for every interface and the branch taken by selection, so that the
    loop compiles to packed arithmetic. Re = |q| D/(A μ) needs no density, which
    leaves one division and two square roots per interface.
    """
    re_q = reynolds_per_flow(D)
    c_t = turbulent_coefficient(D)
    for i in range(n):
        pl = p[i]
        pr = p[i + 1]
        qi = q[i]
        Re = abs(qi) * re_q
        sr = math.sqrt(Re)
        turb = c_t * (sr * math.sqrt(sr))
        w = (Re - 2000.0) * (1.0 / 2000.0)
        blend = r_lam + w * (turb - r_lam)
        r_t = turb if Re >= 4000.0 else blend
        r_t = r_lam if Re <= 2000.0 else r_t
        Rt = r_lam if abs(qi) <= q_lam else r_t
        ps = pl + pr
        q[i] = (qi + ca * (pl - pr)) * ps / (ps + two_dt_rt * Rt)


@_jit_inl
def _segment_masses(p, m, q, ns, dt, a_seg):
    """Mass ``m`` and pressure ``p`` of segments ``1 .. ns-1``, fed by the interface flow ``q`` from the
    segment before."""
    for i in range(1, ns):
        dm = dt * (q[i - 1] - q[i])
        m[i] += dm
        pnew = p[i] + a_seg * dm
        p[i] = pnew if pnew >= 1.0 else 1.0


K_RATE, K_SPOOL, K_CA, K_KA, K_ASEG, K_QLAM, K_RLAM, K_LEAK_OK, K_LEAK = 0, 1, 2, 5, 8, 11, 12, 13, 14
LEAK_EXPLICIT_LIMIT = 0.5
"""λ·dt up to which a vane's leakage flow g Δp is taken explicitly (λ = g n R T (1/V₁ + 1/V₂), the
relaxation rate of the two volumes it joins). Explicit, the flow of a steady pressure difference is
exact at any step, so the slow creep of a held bench does not depend on the sub-step; the pair is
stable up to λ dt = 2 and the ring of five vanes (each unit between two vanes) up to 1. Beyond the limit
the flow is divided by 1 + (λ dt − limit): stable for any volume and conductance."""


@_jit_inl
def leak_divisor(c, inv_v1, inv_v2):
    """Divisor of a vane's leakage flow g Δp over a sub-step: 1 while λ dt ≤ :data:`LEAK_EXPLICIT_LIMIT`,
    1 + (λ dt − limit) beyond; ``c`` = dt g n R T, ``inv_v1``, ``inv_v2`` the reciprocal volumes of the two
    sides (a port node's for an open chamber), so λ dt = c (1/V₁ + 1/V₂).

    Parameters
    ----------
    c : float
        dt g n R T, in m^3 (sub-step dt in s, vane conductance g in kg/(s·Pa), polytropic index n).
    inv_v1, inv_v2 : float
        Reciprocal volumes of the two sides of the vane, in 1/m^3.

    Returns
    -------
    float
        The divisor, 1 or more (dimensionless).
    """
    return 1.0 + max(0.0, c * (inv_v1 + inv_v2) - LEAK_EXPLICIT_LIMIT)


@_jit_inl
def port_node_volume(v_port, V, port, j):
    """Volume of motor node ``j``: its port volume ``v_port`` and the chamber volumes ``V`` open to it.

    Parameters
    ----------
    v_port : float
        Volume of node ``j``'s port passage and fitting, in m^3.
    V : numpy.ndarray
        Chamber volumes, shape (NV,), in m^3.
    port : numpy.ndarray
        Integer, shape (NV,): the port each chamber is open to (0 inlet A, 1 exhaust, 2 inlet B, -1 sealed).
    j : int
        The node: 0 inlet A, 1 exhaust, 2 inlet B.

    Returns
    -------
    float
        The node's volume, in m^3.
    """
    v = v_port
    for k in range(NV):
        if port[k] == j:
            v += V[k]
    return v


K_VEN_OK = K_LEAK + NV
K_VEN = K_VEN_OK + 1
N_K = K_VEN + 3
"""Slots of the per-period constants: valve spool travel per step, proportional spool's lag factor, per tube
the interface coefficient dt A/dx, the valve-end nodes' dt κRT/V and the segments' κRT/V, the laminar flow
limit and resistance of the tubes; and the clearance-leakage denominators of the chambers (``K_LEAK``, valid
while ``K_LEAK_OK`` is 1: they depend on dt and the chamber volumes, which do not change while the shaft
stands still); likewise the volumes of the three motor nodes (``K_VEN``, valid while ``K_VEN_OK`` is 1)."""


@_jit_sub
def _period_constants(P, dt, K):
    """What a sub-step of ``dt`` uses that depends on the parameters and ``dt`` alone (the same expressions
    the sub-step evaluated before, computed once per 1 ms period)."""
    RT = P[P_RT]
    kap = P[P_KAPPA]
    area = P[P_AREA]
    K[K_RATE] = dt / P[P_T_SWITCH]
    K[K_SPOOL] = 1.0 - math.exp(-dt / P[P_TAU_SPOOL])
    dxs = (P[P_DX_A], P[P_DX_E], P[P_DX_B])
    for t in range(3):
        K[K_CA + t] = dt * area / dxs[t]
        K[K_ASEG + t] = kap * RT / (area * dxs[t])
        K[K_KA + t] = dt * K[K_ASEG + t]
    D = P[P_TUBE_D]
    K[K_QLAM] = _RE_LAMINAR * area * MU_AIR / D
    K[K_RLAM] = laminar_resistance(D)
    K[K_LEAK_OK] = 0.0
    K[K_VEN_OK] = 0.0


@_jit_inl
def _valves_stage(X, P, cmd, dt, K):
    """The 3/2 valves' spools towards their command at the switching rate, the proportional valve's
    spool (first order, with its dead band), and the brake after its delay. Returns the proportional
    valve's open fraction and whether the brake grips."""
    dirc = cmd[C_DIR]
    tgt_a = 1.0 if dirc > 0.5 else 0.0
    tgt_b = 1.0 if dirc < -0.5 else 0.0
    rate = K[K_RATE]
    for idx, tgt in ((S_SA, tgt_a), (S_SB, tgt_b)):
        s = X[idx]
        if s < tgt:
            s = min(tgt, s + rate)
        elif s > tgt:
            s = max(tgt, s - rate)
        X[idx] = s
    X[S_UEFF] += K[K_SPOOL] * (cmd[C_U] - X[S_UEFF])
    u = spool_command(P, X[S_UEFF], P[P_U_CLOSED])
    open_frac = _popen(u, P[P_POLY0], P[P_POLY1], P[P_POLY2], P[P_U_CLOSED])
    # brake with its delay
    bc = 1.0 if cmd[C_BRAKE] > 0.5 else 0.0
    if bc != X[S_BCMD]:
        X[S_BCMD] = bc
        X[S_BTIMER] = 0.0
    else:
        X[S_BTIMER] += dt
    if X[S_BTIMER] >= P[P_BRAKE_DELAY]:
        X[S_BRAKE] = X[S_BCMD]
    brake_on = X[S_BRAKE] > 0.5
    return open_frac, brake_on


@_jit_inl
def _shaft_stage(X, P, cmd, dt, last, dV, port, out, pch, brake_on):
    """The chambers' effective pressures, the pneumatic torque (eq. 3.17), external torques and the
    shaft's Karnopp step (eq. 3.15); on the period's last sub-step the load cell. Returns the angle
    before the step."""
    for k in range(NV):
        o = port[k]
        pch[k] = X[S_ND_P + o] if o >= 0 else X[S_CH_P + k]
    Tp = 0.0
    for k in range(NV):
        Tp += pch[k] * dV[k]
    phi = X[S_PHI]
    omega = X[S_OMEGA]
    Text = cmd[C_TEXT] + offset_torque(P) - P[P_NPS_SPRING]
    Text += ripple_torque(P, phi)
    Tdrive = Tp + Text
    Ts, Tk = friction_levels(P, omega, brake_on)
    c = P[P_C_VISC] + viscous_coefficient(P)
    J = P[P_J]
    phid = cmd[C_PHIDRIVE]
    if not math.isnan(phid):
        # shaft positioned by an external drive (torque-angle experiment): held still there
        w_new = 0.0
        stuck = True
        X[S_PHI] = phid
    else:
        w_new, stuck = karnopp_step(omega, X[S_STUCK] > 0.5, Tdrive, Ts, Tk, c, J, dt)
        X[S_PHI] = phi + dt * w_new
    X[S_OMEGA] = w_new
    X[S_STUCK] = 1.0 if stuck else 0.0
    # load cell: the Prony brake's share of the friction reaction
    if last:
        if stuck:
            out[O_TORQUE] = Tdrive * P[P_PRONY_S] / Ts if Ts > 0.0 else 0.0
        else:
            out[O_TORQUE] = P[P_PRONY_K] * (1.0 if w_new > 0.0 else -1.0)
        out[O_TPNEU] = Tp

    return phi


@_jit_inl
def _tubes_stage(X, P, dt, K, open_frac, node_in):
    """Orifice flows of the valves, the tubes' interface flows and segment masses, the supply; ``node_in``
    gets each tube's mass flow into its motor node."""
    RT = P[P_RT]
    D = P[P_TUBE_D]
    nsegs = (int(P[P_NSEG_A]), int(P[P_NSEG_E]), int(P[P_NSEG_B]))
    psup = X[S_PSUP]
    patm = P[P_P_ATM]
    # valve-end segments: 0 of each tube
    bA = S_TUBE
    bE = S_TUBE + 3 * NMAX
    bB = S_TUBE + 6 * NMAX
    pA0 = X[bA]
    pE0 = X[bE]
    pB0 = X[bB]
    cdir = P[P_C_DIR]
    bdir = P[P_B_DIR]
    # orifice flows (positive in the direction named) and slopes |dm/dΔp|
    # (the vent slopes are taken at the exhaust end: the 3x3 solve couples A0-E0 and B0-E0
    # through them, symmetric in the two nodes to first order)
    f_sa, k_sa = _iso_k(psup, pA0, cdir * X[S_SA], bdir, False)
    f_sb, k_sb = _iso_k(psup, pB0, cdir * X[S_SB], bdir, False)
    f_ve_a, k_ve_a = _iso_k(pA0, pE0, cdir * (1.0 - X[S_SA]), bdir, False)
    f_ve_b, k_ve_b = _iso_k(pB0, pE0, cdir * (1.0 - X[S_SB]), bdir, False)
    cp = P[P_C_PROP] * open_frac
    f_ex, k_ex = _iso_k(pE0, patm, cp, P[P_B_PROP], True)
    # interface flows of every tube first (symplectic Euler: momentum from the old pressures)
    # laminar resistance (Re <= 2000) needs no Reynolds number: Re = |q| D / (A mu) does not
    # depend on the density, so the branch is a comparison of |q| with a constant
    q_lam = K[K_QLAM]
    r_lam = K[K_RLAM]
    two_dt_rt = 2.0 * dt * RT
    for t in range(3):
        base = S_TUBE + t * 3 * NMAX
        qb = base + 2 * NMAX
        ns = nsegs[t]
        ca = K[K_CA + t]
        # interface flows: i -> i+1 for i < ns-1 (length dx), and ns-1 -> motor node (dx/2);
        # q <- (q + dt A dp / l) / (1 + dt R_t / rho) with rho = (pl + pr) / (2 R T)
        m_turb = _n_not_laminar(X[qb : qb + NMAX], ns - 1, q_lam)
        if m_turb == 0:
            _interfaces_laminar(X[base : base + NMAX], X[qb : qb + NMAX], ns - 1, ca, two_dt_rt * r_lam)
        elif TURBULENT_PACKED * m_turb >= ns - 1:
            _interfaces_general(X[base : base + NMAX], X[qb : qb + NMAX], ns - 1, ca, two_dt_rt, q_lam, r_lam, D)
        else:  # a few non-laminar interfaces: one at a time, the square roots only where needed
            for i in range(ns - 1):
                X[qb + i] = _interface_flow(X[qb + i], X[base + i], X[base + i + 1], ca, two_dt_rt, q_lam, r_lam, D)
        # the motor-end half interface (length dx/2) into the motor node
        X[qb + ns - 1] = _interface_flow(
            X[qb + ns - 1], X[base + ns - 1], X[S_ND_P + t], 2.0 * ca, two_dt_rt, q_lam, r_lam, D
        )
    # Linearly implicit (Rosenbrock-Euler) step of the three valve-end nodes A0, E0, B0 and
    # the five orifices between them, the supply and the atmosphere: solve
    # (I - dt diag(a) dm/dp) dp = dt a (m_dot(p) - q0), then use the linearised flows
    # f + (df/dp) dp on both sides of each orifice, so mass stays exactly conserved and the
    # stiff laminar region (|df/dp| dt a >> 1) is stable without cutting the flows.
    q0A = X[bA + 2 * NMAX]
    q0E = X[bE + 2 * NMAX]
    q0B = X[bB + 2 * NMAX]
    ka = K[K_KA]
    ke = K[K_KA + 1]
    kb = K[K_KA + 2]
    m11 = 1.0 + ka * (k_sa + k_ve_a)
    m12 = -ka * k_ve_a
    m21 = -ke * k_ve_a
    m22 = 1.0 + ke * (k_ve_a + k_ve_b + k_ex)
    m23 = -ke * k_ve_b
    m32 = -kb * k_ve_b
    m33 = 1.0 + kb * (k_sb + k_ve_b)
    r1 = ka * (f_sa - f_ve_a - q0A)
    r2 = ke * (f_ve_a + f_ve_b - f_ex - q0E)
    r3 = kb * (f_sb - f_ve_b - q0B)
    # tridiagonal-like 3x3 (m13 = m31 = 0): eliminate A and B into E
    den = m22 - m21 * m12 / m11 - m23 * m32 / m33
    dpE = (r2 - m21 * r1 / m11 - m23 * r3 / m33) / den
    dpA = (r1 - m12 * dpE) / m11
    dpB = (r3 - m32 * dpE) / m33
    f_sa -= k_sa * dpA
    f_sb -= k_sb * dpB
    f_ve_a += k_ve_a * (dpA - dpE)
    f_ve_b += k_ve_b * (dpB - dpE)
    f_ex += k_ex * dpE
    # supply droop: regulator/line sag with flow (effect)
    msup = f_sa + f_sb
    target, tau = droop(P, P[P_P_SET], msup)
    if tau > 0.0:
        X[S_PSUP] += (1.0 - math.exp(-dt / tau)) * (target - X[S_PSUP])
    X[S_MSUP_CUM] += dt * msup
    X[S_MEXH_CUM] += dt * f_ex
    # external mass inflow into the valve-end segment of each tube
    ext_in = (f_sa - f_ve_a, f_ve_a + f_ve_b - f_ex, f_sb - f_ve_b)
    for t in range(3):
        base = S_TUBE + t * 3 * NMAX
        qb = base + 2 * NMAX
        ns = nsegs[t]
        a_seg = K[K_ASEG + t]
        dm = dt * (ext_in[t] - X[qb])
        X[base + NMAX] += dm
        pnew = X[base] + a_seg * dm
        X[base] = pnew if pnew >= 1.0 else 1.0
        _segment_masses(X[base : base + NMAX], X[base + NMAX : base + 2 * NMAX], X[qb : qb + NMAX], ns, dt, a_seg)
        node_in[t] = X[qb + ns - 1]


@_jit_inl
def _leakage_stage(X, P, dt, K, V, port, pch, leak_node, leak_ch):
    """Vane leakage between neighbouring chambers (effect): the mass flows into the motor nodes
    (``leak_node``) and into the sealed chambers (``leak_ch``)."""
    RT = P[P_RT]
    n = P[P_N_POLY]
    vport = (P[P_VPORT_A], P[P_VPORT_E], P[P_VPORT_B])
    if K[K_VEN_OK] == 0.0:
        # volumes of the three motor nodes, summed once while the shaft stands still
        for j in range(3):
            K[K_VEN + j] = port_node_volume(vport[j], V, port, j)
        K[K_VEN_OK] = 1.0
    gl = leak_conductance(P)
    for j in range(3):
        leak_node[j] = 0.0
    for k in range(NV):
        leak_ch[k] = 0.0
    if gl > 0.0:
        if K[K_LEAK_OK] == 0.0:
            # each vane's exchange relaxes at λ = g n R T (1/V_behind + 1/V_ahead), the volumes being the
            # nodes' for open chambers; explicit up to λ dt = LEAK_EXPLICIT_LIMIT, limited beyond
            c = dt * gl * n * RT
            o = port[NV - 1]
            inv_m = 1.0 / (K[K_VEN + o] if o >= 0 else V[NV - 1])  # the unit behind vane 0
            for k in range(NV):
                o = port[k]
                inv_k = 1.0 / (K[K_VEN + o] if o >= 0 else V[k])
                K[K_LEAK + k] = leak_divisor(c, inv_m, inv_k)
                inv_m = inv_k
            K[K_LEAK_OK] = 1.0
        for k in range(NV):
            km = k - 1 if k > 0 else NV - 1  # chamber behind vane k
            ql = gl * (pch[km] - pch[k]) / K[K_LEAK + k]
            if port[km] >= 0:
                leak_node[port[km]] -= ql
            else:
                leak_ch[km] -= ql
            if port[k] >= 0:
                leak_node[port[k]] += ql
            else:
                leak_ch[k] += ql


@_jit_inl
def _chambers_stage(X, P, G, dt, K, phi, V, dV, port, Vn, dVn, portn, node_in, leak_node, leak_ch):
    """Chambers and motor nodes with the new angle: the nodes' and sealed chambers' masses and
    pressures (polytropic compression, eq. 3.9), and the chambers that leave or reach a port."""
    RT = P[P_RT]
    n = P[P_N_POLY]
    vport = (P[P_VPORT_A], P[P_VPORT_E], P[P_VPORT_B])
    if X[S_PHI] == phi:
        # shaft did not move (stuck): same volumes and ports, (V/V)^n = 1 exactly
        for j in range(3):
            dm = dt * (node_in[j] + leak_node[j])
            X[S_ND_M + j] += dm
            pj = X[S_ND_P + j] + n * RT * dm / K[K_VEN + j]
            X[S_ND_P + j] = pj if pj >= 1.0 else 1.0
        for k in range(NV):
            if port[k] < 0:
                dm = dt * leak_ch[k]
                X[S_CH_M + k] += dm
                X[S_CH_P + k] = X[S_CH_P + k] + n * RT * dm / V[k]
        return
    chamber_geometry(X[S_PHI], P, G, Vn, dVn, portn)
    K[K_LEAK_OK] = 0.0  # the volumes change
    K[K_VEN_OK] = 0.0
    for j in range(3):
        veo = K[K_VEN + j]
        ven = port_node_volume(vport[j], Vn, port, j)  # the same chambers, compressed
        dm = dt * (node_in[j] + leak_node[j])
        X[S_ND_M + j] += dm
        pj = X[S_ND_P + j] * _pow1p((veo - ven) / ven, n)
        pj += n * RT * dm / ven
        X[S_ND_P + j] = pj if pj >= 1.0 else 1.0
    for k in range(NV):
        if port[k] < 0:
            dm = dt * leak_ch[k]
            X[S_CH_M + k] += dm
            pk = X[S_CH_P + k] * _pow1p((V[k] - Vn[k]) / Vn[k], n)
            X[S_CH_P + k] = pk + n * RT * dm / Vn[k]
    # connectivity changes: chambers leaving a port take their share; chambers reaching one mix in
    for k in range(NV):
        o_old = port[k]
        o_new = portn[k]
        if o_old == o_new:
            continue
        if o_old >= 0:
            ve = vport[o_old]
            for kk in range(NV):
                if port[kk] == o_old:
                    ve += Vn[kk]
            share = X[S_ND_M + o_old] * Vn[k] / ve
            X[S_CH_M + k] = share
            X[S_ND_M + o_old] -= share
            X[S_CH_P + k] = X[S_ND_P + o_old]
            port[k] = -1
        if o_new >= 0:
            ve = vport[o_new]
            for kk in range(NV):
                if port[kk] == o_new:
                    ve += Vn[kk]
            X[S_ND_P + o_new] = (X[S_ND_P + o_new] * ve + X[S_CH_P + k] * Vn[k]) / (ve + Vn[k])
            X[S_ND_M + o_new] += X[S_CH_M + k]
            port[k] = o_new
    for k in range(NV):
        X[S_CH_V + k] = Vn[k]
        X[S_CH_O + k] = portn[k]
        V[k] = Vn[k]
        dV[k] = dVn[k]
        port[k] = portn[k]


@_jit_inl
def _substep(X, P, G, cmd, dt, K, last, V, dV, port, Vn, dVn, portn, out, pch, node_in, leak_node, leak_ch):
    """One sub-step of ``dt`` in its stages: valves, shaft, tubes, leakage, chambers. ``K`` holds the
    period's constants (:func:`_period_constants`), ``last`` marks the period's last sub-step (the
    load-cell torque is only computed there)."""
    open_frac, brake_on = _valves_stage(X, P, cmd, dt, K)
    phi = _shaft_stage(X, P, cmd, dt, last, dV, port, out, pch, brake_on)
    _tubes_stage(X, P, dt, K, open_frac, node_in)
    _leakage_stage(X, P, dt, K, V, port, pch, leak_node, leak_ch)
    _chambers_stage(X, P, G, dt, K, phi, V, dV, port, Vn, dVn, portn, node_in, leak_node, leak_ch)


@_jit_inl
def _copy_pressures(X, ps, o):
    """Every pressure of the state (:data:`PRESSURE_IDX`) into ``ps[o:o + N_PRESSURES]``."""
    for i in range(N_PRESSURES):
        ps[o + i] = X[PRESSURE_IDX[i]]


@_jit_inl
def _bend(X, ps, tau):
    """Largest departure of the pressures from a straight line over the period [Pa].

    ``ps[:N_PRESSURES]`` holds the pressures at the period's start, ``ps[N_PRESSURES:]`` at the fraction
    ``tau`` of it, ``X`` at its end: |p(τ) − p(0) − τ (p(1) − p(0))|. A steady creep gives 0 whatever its
    rate; a wave still ringing in a tube does not (see :data:`CALM_ALIAS_HZ`)."""
    d = 0.0
    for i in range(N_PRESSURES):
        p0 = ps[i]
        d = max(d, abs(ps[N_PRESSURES + i] - p0 - tau * (X[PRESSURE_IDX[i]] - p0)))
    return d


@_jit_inl
def _held_calm(X, P, cmd):
    """Whether the coming period of a held shaft is *calm* (see ``SimParams.calm_dp_pa``).

    Calm: the last two periods each ended with the shaft stuck after a whole period of standing and
    no pressure bent away from a straight line by ``calm_dp`` or more in them (``S_CALM_DP``, see
    :func:`_bend`); the commands are the last period's (the proportional valve's within ``calm_du``),
    the directional spools have reached their positions and the brake has no switch pending. Then no
    valve moves and the shaft stays put unless the slowly creeping pressures break it away, and the
    fast dynamics — the tube waves — have died down to below the threshold; the sub-step only needs
    to stay stable for them (``calm_sub``). A break-away inside a calm period is resolved to its
    coarser sub-step, at zero speed; the next period is not calm.
    """
    if X[S_CALM_DP] >= P[P_CALM_DP]:
        return False
    if cmd[C_DIR] != X[S_CMD_PREV + C_DIR] or cmd[C_BRAKE] != X[S_CMD_PREV + C_BRAKE]:
        return False
    if cmd[C_TEXT] != X[S_CMD_PREV + C_TEXT] or not abs(cmd[C_U] - X[S_CMD_PREV + C_U]) <= P[P_CALM_DU]:
        return False
    dirc = cmd[C_DIR]
    if X[S_SA] != (1.0 if dirc > 0.5 else 0.0) or X[S_SB] != (1.0 if dirc < -0.5 else 0.0):
        return False
    bc = 1.0 if cmd[C_BRAKE] > 0.5 else 0.0
    return X[S_BCMD] == bc and X[S_BRAKE] == bc


@_jit_sub
def _advance_one(
    X, P, G, cmd, min_sub, max_step_rad, out, K, V, dV, port, Vn, dVn, portn, pch, node_in, leak_node, leak_ch, ps
):
    chamber_geometry(X[S_PHI], P, G, V, dV, port)
    for k in range(NV):
        port[k] = int(X[S_CH_O + k])
    nsub = min_sub
    need = int(math.ceil(abs(X[S_OMEGA]) * 1e-3 / max_step_rad))
    if need > nsub:
        nsub = need
    if nsub > 4000:
        nsub = 4000
    # held-shaft step control: track the pressures of a period that starts with the shaft standing
    track = P[P_CALM_DP] > 0.0 and X[S_OMEGA] == 0.0 and X[S_STUCK] > 0.5 and math.isnan(cmd[C_PHIDRIVE])
    if track and _held_calm(X, P, cmd):
        nsub = int(P[P_CALM_SUB])
    for j in range(4):
        X[S_CMD_PREV + j] = cmd[j]
    if track:
        _copy_pressures(X, ps, 0)
    mid = nsub // 2 - 1
    dt = 1e-3 / nsub
    _period_constants(P, dt, K)
    for i in range(nsub):
        _substep(X, P, G, cmd, dt, K, i == nsub - 1, V, dV, port, Vn, dVn, portn, out, pch, node_in, leak_node, leak_ch)
        if track and i == mid:
            _copy_pressures(X, ps, N_PRESSURES)
    # the check of this period and of the one before: both must be calm
    bend = _bend(X, ps, (mid + 1) / nsub) if track and mid >= 0 and X[S_OMEGA] == 0.0 and X[S_STUCK] > 0.5 else math.inf
    X[S_CALM_DP] = max(bend, X[S_CALM_BEND])
    X[S_CALM_BEND] = bend
    # encoder wheel behind the coupling play (backlash effect)
    X[S_PHIW] = encoder_wheel(P, X[S_PHIW], X[S_PHI])
    out[O_PHI] = X[S_PHI]
    out[O_OMEGA] = X[S_OMEGA]
    out[O_PA] = X[S_ND_P + 0]
    out[O_PE] = X[S_ND_P + 1]
    out[O_PB] = X[S_ND_P + 2]
    out[O_PSUP] = X[S_PSUP]
    out[O_PHIW] = X[S_PHIW]
    out[O_MSUP] = X[S_MSUP_CUM]
    out[O_MEXH] = X[S_MEXH_CUM]
    out[O_UEFF] = X[S_UEFF]
    out[O_PA_VALVE] = X[S_TUBE]
    out[O_PE_VALVE] = X[S_TUBE + 3 * NMAX]
    out[O_PB_VALVE] = X[S_TUBE + 6 * NMAX]


@_jit_sub
def _advance_rows(
    X, P, G, cmd, min_sub, max_step_rad, out, K, V, dV, port, Vn, dVn, portn, pch, node_in, leak_node, leak_ch, ps
):
    for i in range(X.shape[0]):
        _advance_one(
            X[i],
            P[i],
            G,
            cmd[i],
            min_sub,
            max_step_rad,
            out[i],
            K,
            V,
            dV,
            port,
            Vn,
            dVn,
            portn,
            pch,
            node_in,
            leak_node,
            leak_ch,
            ps,
        )


@_jit
def advance_ms(X, P, G, cmd, min_sub, max_step_rad, out):
    """Advance every trial (rows of ``X``) by one 1 ms controller period.

    ``P`` is (n_trials, N_PARAM) so that trials may differ in set-up; ``G`` the
    shared geometry table; ``cmd`` is (n_trials, N_CMD), held constant over the
    period (zero-order hold); ``out`` (n_trials, N_OUT) receives the signals at
    the end of the period. Trials run one after another in this call (the GIL is
    released); spreading over cores is done across processes.

    Parameters
    ----------
    X : numpy.ndarray
        States, shape (n_trials, N_STATE); advanced in place.
    P : numpy.ndarray
        Parameter vectors, shape (n_trials, N_PARAM) (:func:`pack`).
    G : numpy.ndarray
        Geometry table, shape (2, NTAB + 1) (:func:`geometry_table`), shared by all trials.
    cmd : numpy.ndarray
        Commands, shape (n_trials, N_CMD): ``C_DIR`` the directional valves (above 0.5 energises A,
        below -0.5 B), ``C_U`` the proportional valve's command in V, ``C_BRAKE`` the brake (above 0.5
        engaged), ``C_TEXT`` an external torque on the shaft in N m, ``C_PHIDRIVE`` a shaft angle imposed
        by an external drive in rad (NaN: shaft free).
    min_sub : int
        Fewest sub-steps per period (``SimParams.min_substeps``); a calm held period takes the parameter
        vector's ``calm_sub`` instead.
    max_step_rad : float
        Largest shaft rotation per sub-step, in rad; a fast shaft takes more sub-steps (at most 4000 per
        period).
    out : numpy.ndarray
        Output, shape (n_trials, N_OUT): the signals at the end of the period in the ``O_*`` columns
        (angles in rad, speed in rad/s, pressures in Pa absolute, torques in N m, cumulative masses in
        kg, the valve command in V); written in place.
    """
    V = np.empty(NV)
    dV = np.empty(NV)
    port = np.empty(NV, np.int64)
    Vn = np.empty(NV)
    dVn = np.empty(NV)
    portn = np.empty(NV, np.int64)
    pch = np.empty(NV)
    node_in = np.empty(3)
    leak_node = np.empty(3)
    leak_ch = np.empty(NV)
    K = np.empty(N_K)
    ps = np.empty(2 * N_PRESSURES)
    _advance_rows(
        X, P, G, cmd, min_sub, max_step_rad, out, K, V, dV, port, Vn, dVn, portn, pch, node_in, leak_node, leak_ch, ps
    )


@_jit
def total_mass(X, P):
    """Air mass held by one trial's state (chambers, port nodes, tube segments) [kg].

    Parameters
    ----------
    X : numpy.ndarray
        State row of one trial, shape (N_STATE,).
    P : numpy.ndarray
        The trial's parameter vector, shape (N_PARAM,); gives the tubes' segment counts.

    Returns
    -------
    float
        Mass of the port nodes (each lumped with the chambers open to it), the sealed chambers and the
        tube segments, in kg.
    """
    m = 0.0
    for j in range(3):
        m += X[S_ND_M + j]
    for k in range(NV):
        if X[S_CH_O + k] < 0:
            m += X[S_CH_M + k]
    nsegs = (int(P[P_NSEG_A]), int(P[P_NSEG_E]), int(P[P_NSEG_B]))
    for t in range(3):
        base = S_TUBE + t * 3 * NMAX
        for i in range(nsegs[t]):
            m += X[base + NMAX + i]
    return m
