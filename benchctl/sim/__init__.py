"""Nonlinear simulator of the vane-motor bench (thesis §3.2; ``docs/model.md``).

The physics, with the source of every parameter, is in ``docs/model.md`` (the thesis is its
reference [T]); the numerics, accuracy and speed in ``docs/simulator.md``.

One module per physical component, each with its parameter dataclass:
:mod:`geometry` (vane chambers), :mod:`valves`, :mod:`tubes`, :mod:`friction`
(shaft, Karnopp stick, disc brake), :mod:`sensors` (encoder, noise),
:mod:`effects` (the switchable effects library, one module per effect with its
parameters, kernel slots, kernel term and calibration parameters); :mod:`model` assembles them into
the compiled kernel and :mod:`reference` integrates the same equations with
``scipy.integrate.solve_ivp`` for checks and benchmarks.

:class:`Simulator` is the Python face of the kernel: ``n`` trials advanced
together in 1 ms controller periods with zero-order-hold commands.
"""

from __future__ import annotations

import numpy as np

from benchctl.plan import BenchSetup
from benchctl.sim import model as _m
from benchctl.sim.model import SimParams
from benchctl.sim.sensors import quantise_angle

__all__ = ["Simulator", "SimParams", "fill_commands"]


def fill_commands(cmd: np.ndarray, dir, u_prop, brake=None, torque_ext=None, phi_drive=None) -> np.ndarray:
    """Write one period's commands into the (n, N_CMD) array ``cmd``; ``None`` means none
    (brake released, no external torque, shaft free).

    Parameters
    ----------
    cmd : numpy.ndarray
        Command array, shape (n, N_CMD); written in place.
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
    numpy.ndarray
        ``cmd`` itself.
    """
    cmd[:, _m.C_DIR] = dir
    cmd[:, _m.C_U] = u_prop
    cmd[:, _m.C_BRAKE] = 0.0 if brake is None else brake
    cmd[:, _m.C_TEXT] = 0.0 if torque_ext is None else torque_ext
    cmd[:, _m.C_PHIDRIVE] = np.nan if phi_drive is None else phi_drive
    return cmd


class Simulator:
    """``n`` copies of the bench, advanced together.

    Parameters
    ----------
    setups : BenchSetup or sequence of BenchSetup
        One set-up for all trials, or one per trial.
    n : int
        Number of trials (rows).
    params : SimParams, optional
        Model parameters (defaults: the documented nominal values).

    Examples
    --------
    >>> from benchctl.plan import BenchSetup
    >>> s = BenchSetup(5.0e5, 0.7, 0.7, 0.7, 2.5e-3, 7.32e-3, 5.37e-3)
    >>> sim = Simulator(s, n=2)
    >>> sim.reset(np.array([0.0, 1.0]), p_init=s.p_supply_pa, dir0=np.array([1, 1]))
    >>> out = sim.step(dir=np.array([1, 1]), u_prop=np.array([5.0, 5.0]))
    >>> bool(np.all(out["omega"] == 0.0))   # exhaust closed, lines at supply: stays put
    True
    """

    def __init__(self, setups, n: int, params: SimParams | None = None):
        self.params = params or SimParams()
        if isinstance(setups, BenchSetup):
            setups = [setups] * n
        if len(setups) != n:
            raise ValueError("need one set-up per trial")
        self.setups = list(setups)
        self.n = n
        rows = {}
        P = np.empty((n, _m.N_PARAM))
        for i, s in enumerate(self.setups):
            key = id(s)
            if key not in rows:
                rows[key] = _m.pack(s, self.params)
            P[i] = rows[key]
        self.P = P
        self.G = _m.geometry_table(self.params.geometry)
        self.X = np.zeros((n, _m.N_STATE))
        self._out = np.zeros((n, _m.N_OUT))
        self._cmd = np.zeros((n, _m.N_CMD))
        self._max_step = np.radians(self.params.max_step_deg)
        self.cpr = self.params.sensors.encoder_counts_per_rev

    def reset(self, phi0, p_init, dir0, rows=None) -> None:
        """Put trials (all, or ``rows``) at rest at ``phi0`` with every volume at ``p_init`` [Pa].

        Parameters
        ----------
        phi0 : float or array_like
            Shaft angle, in rad: a scalar for every row, one value per trial (length ``n``) or one per
            entry of ``rows``.
        p_init : float or array_like
            Pressure of every chamber, port node and tube segment, in Pa, absolute; laid out as ``phi0``.
        dir0 : int or array_like
            Directional valve energised at the start (positive A, negative B, 0 neither); laid out as
            ``phi0``.
        rows : sequence of int, optional
            Trials to reset; ``None`` resets all. Arrays of length ``n`` are indexed by trial, others by
            position in ``rows``; the length of ``phi0`` alone decides (a scalar counts as length
            ``n``), so a per-row ``p_init`` or ``dir0`` needs a per-row ``phi0``.
        """
        rows = np.arange(self.n) if rows is None else np.asarray(rows)
        phi0 = np.broadcast_to(np.asarray(phi0, float), (self.n,)) if np.ndim(phi0) == 0 else np.asarray(phi0, float)
        p_init = (
            np.broadcast_to(np.asarray(p_init, float), (self.n,)) if np.ndim(p_init) == 0 else np.asarray(p_init, float)
        )
        dir0 = np.broadcast_to(np.asarray(dir0), (self.n,)) if np.ndim(dir0) == 0 else np.asarray(dir0)
        for j, i in enumerate(rows):
            k = i if len(phi0) == self.n else j
            _m.init_state(self.X[i], self.P[i], self.G, float(phi0[k]), float(p_init[k]), int(dir0[k]))

    def step(self, dir, u_prop, brake=None, torque_ext=None, phi_drive=None) -> dict[str, np.ndarray]:
        """Advance one 1 ms period with the commands held; returns true (noise-free) signals.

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
            As :meth:`signals`:
            ``phi_true`` shaft angle and ``phi_wheel`` encoder-wheel angle [rad], ``omega`` [rad/s], ``p_a``,
            ``p_b``, ``p_exhaust`` motor-end and ``p_a_valve``, ``p_b_valve``, ``p_exhaust_valve`` valve-end
            pressures and ``p_supply`` [Pa abs], ``torque`` the load cell's and ``torque_pneumatic`` [N m],
            ``m_supply_cum``, ``m_exhaust_cum`` cumulative air masses [kg]; each of shape (n,).
        """
        c = fill_commands(self._cmd, dir, u_prop, brake, torque_ext, phi_drive)
        _m.advance_ms(self.X, self.P, self.G, c, self.params.min_substeps, self._max_step, self._out)
        return self.signals()

    def signals(self) -> dict[str, np.ndarray]:
        """Current true signals (copies)."""
        o = self._out
        return {
            "phi_true": o[:, _m.O_PHI].copy(),
            "omega": o[:, _m.O_OMEGA].copy(),
            "phi_wheel": o[:, _m.O_PHIW].copy(),
            "p_a": o[:, _m.O_PA].copy(),
            "p_b": o[:, _m.O_PB].copy(),
            "p_exhaust": o[:, _m.O_PE].copy(),
            "p_supply": o[:, _m.O_PSUP].copy(),
            "torque": o[:, _m.O_TORQUE].copy(),
            "torque_pneumatic": o[:, _m.O_TPNEU].copy(),
            "m_supply_cum": o[:, _m.O_MSUP].copy(),
            "m_exhaust_cum": o[:, _m.O_MEXH].copy(),
            "p_a_valve": o[:, _m.O_PA_VALVE].copy(),
            "p_b_valve": o[:, _m.O_PB_VALVE].copy(),
            "p_exhaust_valve": o[:, _m.O_PE_VALVE].copy(),
        }

    def encoder(self) -> np.ndarray:
        """Encoder reading of the wheel angle (2000 counts/rev)."""
        return quantise_angle(self.X[:, _m.S_PHIW], self.cpr)

    def state_signals(self) -> dict[str, np.ndarray]:
        """Signals read straight from the state (valid right after :meth:`reset`, before any step)."""
        X = self.X
        return {
            "phi_wheel": X[:, _m.S_PHIW].copy(),
            "p_a": X[:, _m.S_ND_P + 0].copy(),
            "p_exhaust": X[:, _m.S_ND_P + 1].copy(),
            "p_b": X[:, _m.S_ND_P + 2].copy(),
            "p_supply": X[:, _m.S_PSUP].copy(),
            "p_a_valve": X[:, _m.S_TUBE].copy(),
            "p_exhaust_valve": X[:, _m.S_TUBE + 3 * _m.NMAX].copy(),
            "p_b_valve": X[:, _m.S_TUBE + 6 * _m.NMAX].copy(),
        }

    def total_mass(self) -> np.ndarray:
        """Air mass in each trial's bench [kg] (for conservation checks)."""
        return np.array([_m.total_mass(self.X[i], self.P[i]) for i in range(self.n)])
