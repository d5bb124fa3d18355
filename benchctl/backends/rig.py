"""The rig backend: runs plan steps on the bench PLC (Beckhoff TwinCAT) over ADS with ``pyads``.

On the rig the 1 kHz loop runs in the PLC. This backend implements the host
side of ``docs/plc-contract.md`` (symbols in :mod:`benchctl.backends.plc_contract`):

* before a run: the PLC is in RUN, its task runs (heartbeat advances), its
  contract version is ours, and the set-up and every input are inside the
  bench's limits; a latched PLC fault is reset (and the run refused if it
  cannot be);
* per step: set-up, controller kind (``nCtrlKind``: PID, brake or state feedback) and that
  controller's parameters are written and latched (``CONFIGURE``), each trial's parameters written and the trial started
  (``START_TRIAL`` / ``START_OPEN_LOOP``, a sequence-number handshake); open-loop
  inputs are streamed into the PLC's input ring ahead of its read index;
* while a trial runs, one poll every ``poll_s``: a sum write (host heartbeat,
  read acknowledgement) and sum reads (status; the log blocks holding the new
  samples). Every logged sample carries its global index, checked on arrival,
  so a sample lost or read twice is a fault, never a silent gap;
* on any fault (ADS error or timeout, PLC error code or FAULT state, PLC leaves
  RUN, PLC heartbeat stale, a limit exceeded in the logged data, Ctrl-C) the
  backend writes ``bHostSafe := TRUE`` (the PLC's safe state: both directional
  valves off, proportional valve 5 V, brake engaged) where the link allows,
  records a ``safe_state`` event and raises :class:`~benchctl.backends.BackendFault`
  (Ctrl-C: re-raises ``KeyboardInterrupt``). If benchctl dies, the PLC watchdog
  on ``nHostHeartbeat`` does the same on its own.

Connection settings, first found wins: keyword arguments, the protocol's
``rig:`` section (``rig=`` dict: ``ip``, ``ams_net_id``, ``port``, ``timeout_s``,
``tcp_port``), the environment (``BENCHCTL_RIG_IP``, ``BENCHCTL_RIG_AMS_NET_ID``,
``BENCHCTL_RIG_PORT``, ``BENCHCTL_RIG_TCP_PORT``, ``BENCHCTL_RIG_TIMEOUT_S``), the
defaults (127.0.0.1, 127.0.0.1.1.1, AMS port 851, TCP port 48898, 2 s). ``port``
is the AMS port of the PLC runtime; ``tcp_port`` the ADS router's TCP port
(only the emulator uses another one).
"""

from __future__ import annotations

import getpass
import ipaddress
import math
import os
import sys
import time
from datetime import datetime, timezone
from typing import Any, Callable, Mapping

import numpy as np
import pydantic

from benchctl.backends import BackendFault
from benchctl.backends import plc_contract as K
from benchctl.backends.plc_contract import Command, State
from benchctl.plan import BenchSetup, ClosedLoopTrials, OpenLoopSequence, OperatorStep, Plan
from benchctl.signals import P_ATM_PA, SAMPLE_PERIOD_S

_OL_DEFAULTS = {"u_prop": 5.0, "dir": 1.0, "brake": 0.0, "torque_drive": 0.0, "phi_drive": np.nan}
_OL_PAD = (K.SAFE_U_PROP_V, K.SAFE_DIR, K.SAFE_BRAKE, 0.0, np.nan)


class _Fault(Exception):
    """A condition that must end the step in the safe state."""


class _Link(Exception):
    """The ADS link failed (error, timeout, connection lost)."""


def settings(options: Mapping[str, Any] | None = None, rig: Mapping[str, Any] | None = None) -> dict:
    """Resolve the connection settings (keyword options > ``rig:`` section > environment > defaults).

    Parameters
    ----------
    options : mapping, optional
        Keyword options (``ip``, ``ams_net_id``, ``port``, ``tcp_port``, ``timeout_s``); a value of None
        counts as not given. Default None: none.
    rig : mapping, optional
        The protocol's ``rig:`` section, same keys; None values count as not given. Default None: none.

    Returns
    -------
    dict
        ``ip`` (a numeric IP address, str), ``ams_net_id`` (six dot-separated bytes), ``port`` (AMS port of
        the PLC runtime, int), ``tcp_port`` (ADS router TCP port, int) and ``timeout_s`` (ADS timeout,
        float, in s). An environment variable that is empty counts as not set.

    Raises
    ------
    BackendFault
        If a port or the timeout is not a number, ``ip`` is not an IP address, ``ams_net_id`` is not an
        AMS Net ID, or ``timeout_s`` is outside (0, 60] s.
    """
    options, rig = dict(options or {}), dict(rig or {})
    env = {
        "ip": "BENCHCTL_RIG_IP",
        "ams_net_id": "BENCHCTL_RIG_AMS_NET_ID",
        "port": "BENCHCTL_RIG_PORT",
        "tcp_port": "BENCHCTL_RIG_TCP_PORT",
        "timeout_s": "BENCHCTL_RIG_TIMEOUT_S",
    }
    defaults = {
        "ip": "127.0.0.1",
        "ams_net_id": "127.0.0.1.1.1",
        "port": K.PLC_AMS_PORT,
        "tcp_port": K.ADS_TCP_PORT,
        "timeout_s": 2.0,
    }
    out = {}
    for key, d in defaults.items():
        v = options.get(key)
        if v is None:
            v = rig.get(key)
        if v is None:
            v = os.environ.get(env[key]) or None
        out[key] = d if v is None else v
    try:
        out["port"], out["tcp_port"], out["timeout_s"] = int(out["port"]), int(out["tcp_port"]), float(out["timeout_s"])
        ipaddress.ip_address(out["ip"])
    except ValueError as e:
        raise BackendFault(f"rig connection settings: {e}") from None
    parts = str(out["ams_net_id"]).split(".")
    if len(parts) != 6 or not all(p.isdigit() and int(p) <= 255 for p in parts):
        raise BackendFault(f"rig connection settings: {out['ams_net_id']!r} is not an AMS Net ID")
    if not (0 < out["timeout_s"] <= 60):
        raise BackendFault(f"rig connection settings: timeout_s {out['timeout_s']} must be in (0, 60] s")
    return out


def check_setup(setup: BenchSetup) -> None:
    """The set-up inside the bench's limits (raises BackendFault).

    Parameters
    ----------
    setup : BenchSetup
        The set-up; its ``p_supply_pa`` (in Pa, absolute) is checked as gauge pressure,
        ``(p_supply_pa - P_ATM_PA) / 1e5`` in bar, against ``0 < bar <= SUPPLY_MAX_BAR``.

    Raises
    ------
    BackendFault
        If the supply pressure is outside that range.
    """
    bar = (setup.p_supply_pa - P_ATM_PA) / 1e5
    if not (0 < bar <= K.SUPPLY_MAX_BAR + 1e-9):
        raise BackendFault(
            f"supply {bar:g} bar gauge is outside 0-{K.SUPPLY_MAX_BAR:g} bar: refused before anything moved"
        )


def check_controller(controller: Mapping[str, Any]):
    """The protocol's controller as a validated config of a kind the PLC implements (raises BackendFault).

    Parameters
    ----------
    controller : mapping
        The protocol's ``controller:`` section: ``kind`` (``pid``, the default, ``brake`` or
        ``state_feedback``) and that controller's parameters, with the units their names carry
        (``kp_V_per_deg``, ``tolerance_deg``, ``u_max_V``...).

    Returns
    -------
    PidConfig or BrakeConfig or StateFeedbackConfig
        The validated config.

    Raises
    ------
    BackendFault
        If the kind has no PLC controller, a parameter is outside its limits, a parameter the contract has
        no symbol for is set to other than its default, a valve voltage (``u_max_V``, ``u_fast_V``,
        ``u_slow_V``, ``u_creep_V``) is above ``U_MAX_V`` (10 V), or the state-feedback design fails, has
        more than ``SF_MAX_STATES`` states or non-finite gains.
    """
    from benchctl.control.brake import BrakeConfig
    from benchctl.control.pid import PidConfig
    from benchctl.control.state_feedback import StateFeedbackConfig

    kind = controller.get("kind", "pid")
    model = {"pid": PidConfig, "brake": BrakeConfig, "state_feedback": StateFeedbackConfig}.get(kind)
    if model is None:
        raise BackendFault(
            f"the PLC implements the {', '.join(K.CTRL_KIND)} controllers (contract version "
            f"{K.CONTRACT_VERSION}), not {kind!r}"
        )
    try:
        cfg = model.model_validate(dict(controller))
    except pydantic.ValidationError as e:
        raise BackendFault(f"controller parameters outside their limits: {e}") from None
    mapped = _FIELDS[kind]
    host_side = K.SF_DESIGN_FIELDS if kind == "state_feedback" else ()
    extra = [
        f
        for f in type(cfg).model_fields
        if f != "kind"
        and f not in mapped
        and f not in host_side
        and getattr(cfg, f) != type(cfg).model_fields[f].default
    ]
    if extra:  # a parameter the PLC has no symbol for would be silently dropped: refuse instead
        raise BackendFault(f"{kind} parameters {extra} are not in PLC contract version {K.CONTRACT_VERSION}")
    for name in ("u_max_V", "u_fast_V", "u_slow_V", "u_creep_V"):
        v = getattr(cfg, name, None)
        if v is not None and v > K.U_MAX_V:
            raise BackendFault(f"{name} {v} V above the valve's {K.U_MAX_V} V")
    if kind == "state_feedback":
        _sf_gains(cfg)  # designs it: a model too large for the PLC's arrays is refused here
    return cfg


_FIELDS = {"pid": K.PID_FIELDS, "brake": K.BRAKE_FIELDS, "state_feedback": K.SF_FIELDS}


def _sf_gains(cfg) -> dict:
    """The host-side state-feedback design (:func:`runtime_gains`), checked against the PLC's array sizes."""
    from benchctl.control.state_feedback import runtime_gains

    try:
        g = runtime_gains(cfg)
    except Exception as e:
        raise BackendFault(f"state-feedback design failed: {e}") from None
    N = g["A"].shape[0]
    if not 1 <= N <= K.SF_MAX_STATES:
        raise BackendFault(
            f"state-feedback model has {N} states (model + input_delay_ms); the PLC holds at most "
            f"{K.SF_MAX_STATES} (contract version {K.CONTRACT_VERSION})"
        )
    if not all(np.isfinite(np.asarray(g[k], float)).all() for k in (*K.SF_MATRICES.values(), "Ki")):
        raise BackendFault("state-feedback design gave non-finite gains: refused")
    return g


check_pid = check_controller  # the name of contract version 1


def controller_symbols(cfg) -> dict[str, Any]:
    """``nCtrlKind`` and the parameter symbols of ``cfg`` (PidConfig, BrakeConfig or StateFeedbackConfig),
    as written at CONFIGURE; state feedback also gets its host-designed matrices (``aSf*``, ``nSfStates``, ``fSfKi``).

    Parameters
    ----------
    cfg : PidConfig or BrakeConfig or StateFeedbackConfig
        A validated config (:func:`check_controller`); each field mapped in ``plc_contract`` is written
        in the unit its name carries (V, deg, s, ms...).

    Returns
    -------
    dict of str to int or float or list of float
        Symbol name without the GVL prefix -> value: bool for BOOL, int for UDINT/DINT/INT symbols, float for the
        others; each ``aSf*`` matrix as a flat row-major list of the full PLC array (``8 x 8`` or 8 entries),
        zero beyond the ``nSfStates`` used.

    Raises
    ------
    BackendFault
        If the state-feedback design fails or does not fit the PLC's arrays.
    """
    fields = _FIELDS[cfg.kind]
    out: dict[str, Any] = {"nCtrlKind": K.CTRL_KIND[cfg.kind]}
    for f, name in fields.items():
        v = getattr(cfg, f)
        iec = K.SYM[name].iec
        out[name] = bool(v) if iec == "BOOL" else int(v) if iec in ("UDINT", "DINT", "INT") else float(v)
    if cfg.kind == "state_feedback":
        g = _sf_gains(cfg)
        N = g["A"].shape[0]
        out["nSfStates"] = int(N)
        out["fSfKi"] = float(g["Ki"])
        for name, key in K.SF_MATRICES.items():
            shape = K.array_shape(K.SYM[name].iec)
            a = np.zeros(shape)
            m = np.asarray(g[key], float)
            if len(shape) == 2:
                a[:N, :N] = m
            else:
                a[:N] = m.reshape(N)
            out[name] = [float(x) for x in a.ravel()]
    return out


def ol_matrix(inputs: Mapping[str, np.ndarray]) -> np.ndarray:
    """Open-loop inputs as an ``(n, 5)`` array in :data:`plc_contract.OL_COLUMNS` order, limits checked.

    Parameters
    ----------
    inputs : mapping of str to array_like
        Input name -> 1-D sequence, all of the same length ``n``: ``u_prop`` (in V, default 5 V),
        ``dir`` (+1, -1 or 0, default +1), ``brake`` (0 or 1, default 0), ``torque_drive`` (in N m,
        default 0) and ``phi_drive`` (in rad, NaN where free, the default); a missing input takes its
        default.

    Returns
    -------
    numpy.ndarray
        Float array of shape ``(n, 5)``, columns ``u_prop, dir, brake, torque_drive, phi_drive``;
        ``(0, 5)`` for no inputs.

    Raises
    ------
    BackendFault
        If an input is not in the contract, ``u_prop`` is non-finite or outside ``U_MIN_V``-``U_MAX_V``
        (0-10 V), ``dir`` is not -1/0/1, ``brake`` not 0/1, or ``torque_drive`` is non-finite.
    """
    arrs = {k: np.asarray(v, float) for k, v in inputs.items()}
    unknown = set(arrs) - set(K.OL_COLUMNS)
    if unknown:
        raise BackendFault(f"open-loop inputs {sorted(unknown)} are not in the PLC contract")
    n = len(next(iter(arrs.values()))) if arrs else 0
    m = np.empty((n, K.N_OL_COLS))
    for j, name in enumerate(K.OL_COLUMNS):
        m[:, j] = arrs.get(name, np.full(n, _OL_DEFAULTS[name]))
    u, d, b, tq = m[:, 0], m[:, 1], m[:, 2], m[:, 3]
    if not np.all(np.isfinite(u)) or u.min(initial=5) < K.U_MIN_V or u.max(initial=5) > K.U_MAX_V:
        raise BackendFault(f"open-loop u_prop outside {K.U_MIN_V:g}-{K.U_MAX_V:g} V: refused before anything moved")
    if not np.all(np.isin(d, (-1, 0, 1))) or not np.all(np.isin(b, (0, 1))) or not np.all(np.isfinite(tq)):
        raise BackendFault("open-loop dir must be -1/0/1, brake 0/1, torque_drive finite: refused")
    return m


class RigBackend:
    """Runs plans on the bench PLC over ADS (see the module docstring and ``docs/plc-contract.md``)."""

    name = "rig"

    def __init__(
        self,
        rig: Mapping[str, Any] | None = None,
        *,
        ip: str | None = None,
        ams_net_id: str | None = None,
        port: int | None = None,
        tcp_port: int | None = None,
        timeout_s: float | None = None,
        poll_s: float = 0.02,
        watchdog_ms: int = K.WATCHDOG_MS_DEFAULT,
        heartbeat_stale_s: float | None = None,
        stall_s: float = 10.0,
        confirm: Callable[[str], bool] | None = None,
        **_ignored,
    ):
        self.cfg = settings(dict(ip=ip, ams_net_id=ams_net_id, port=port, tcp_port=tcp_port, timeout_s=timeout_s), rig)
        self.poll_s, self.watchdog_ms = poll_s, int(watchdog_ms)
        self.heartbeat_stale_s = heartbeat_stale_s or max(1.0, self.cfg["timeout_s"])
        self.stall_s = stall_s
        self.confirm = confirm
        self.conn = None
        self.setup: BenchSetup | None = None
        self._seq = 0
        self._hb = 0
        self._R = 0
        self._plc_hb: int | None = None
        self._plc_hb_t = 0.0
        self._state_t = 0.0
        self._pid = None
        self._ol_prev = False
        self._open_offset = 0.0
        self._safe_done = False
        self._cur = None
        self.stats = {"samples": 0, "sum_reads": 0, "read_s": 0.0, "bytes": 0}

    # ------------------------------------------------------------------ plan hook
    @staticmethod
    def check_plan(plan: Plan, *, unattended: bool) -> None:
        """Refuse, before anything moves, a plan that needs a person when nobody can answer.

        Also checks every closed-loop controller (:func:`check_controller`), every open-loop input
        sequence (:func:`ol_matrix`) and every set-up (:func:`check_setup`) of the plan.

        Parameters
        ----------
        plan : Plan
            The plan to run.
        unattended : bool
            True for a run nobody attends (``--yes``, ``--quiet``); a run counts as unattended also when
            ``CI`` is set or stdin is not a terminal.

        Raises
        ------
        BackendFault
            If the plan has an operator step and the run is unattended, or a step's controller, inputs
            or set-up is refused.
        """
        ops = [s for s in plan.steps if isinstance(s, OperatorStep)]
        if ops and _unattended(unattended):
            raise BackendFault(_unattended_msg(ops[0]))
        for s in plan.steps:
            if isinstance(s, ClosedLoopTrials):
                check_controller(s.controller)
            elif isinstance(s, OpenLoopSequence):
                ol_matrix(s.inputs)
                if s.setup is not None:
                    check_setup(s.setup)
        check_setup(plan.setup)

    # ------------------------------------------------------------------ ADS plumbing
    def _ads(self, fn, *a, **kw):
        import pyads

        try:
            return fn(*a, **kw)
        except pyads.ADSError as e:
            raise _Link(f"ADS error {getattr(e, 'err_code', '?')}: {getattr(e, 'msg', e)}") from None
        except (OSError, RuntimeError) as e:
            raise _Link(f"{type(e).__name__}: {e}") from None

    def _read(self, names: list[str]) -> dict:
        res = self._ads(self.conn.read_list_by_name, names)
        for n in names:
            if isinstance(res.get(n), str):
                raise _Link(f"reading {n}: {res[n]}")
        return res

    def _write(self, values: dict[str, Any]) -> None:
        res = self._ads(self.conn.write_list_by_name, values)
        bad = {k: v for k, v in (res or {}).items() if v not in ("no error", None, 0)}
        if bad:
            raise _Link(f"writing {sorted(bad)}: {next(iter(bad.values()))}")

    def _wr(self, **short) -> None:
        self._write({K.SYM[k].path: v for k, v in short.items()})

    def _connect(self) -> None:
        import pyads

        c = self.cfg
        host = c["ip"] if c["tcp_port"] == K.ADS_TCP_PORT else f"{c['ip']}:{c['tcp_port']}"
        self.conn = pyads.Connection(c["ams_net_id"], c["port"], host)
        self._ads(self.conn.open)
        self._ads(self.conn.set_timeout, int(c["timeout_s"] * 1000))

    def _where(self) -> str:
        c = self.cfg
        return f"{c['ip']}:{c['tcp_port']} AMS {c['ams_net_id']}:{c['port']}"

    # ------------------------------------------------------------------ status, heartbeat, checks
    def _status(self) -> dict:
        names = [K.SYM[n].path for n in K.STATUS_NAMES]
        r = self._read(names)
        return {n: r[K.SYM[n].path] for n in K.STATUS_NAMES}

    def _poll(self, check: bool = True) -> dict:
        import pyads

        self._hb = (self._hb + 1) & 0xFFFFFFFF
        self._wr(nHostHeartbeat=self._hb, nReadIdx=self._R)
        st = self._status()
        now = time.monotonic()
        if st["nPlcHeartbeat"] != self._plc_hb:
            self._plc_hb, self._plc_hb_t = st["nPlcHeartbeat"], now
        elif now - self._plc_hb_t > self.heartbeat_stale_s:
            raise _Fault(
                f"PLC heartbeat stale: nPlcHeartbeat stuck at {self._plc_hb} for "
                f"{now - self._plc_hb_t:.2f} s (PLC task not running)"
            )
        if now - self._state_t > 0.25:
            self._state_t = now
            ads_state = self._ads(self.conn.read_state)[0]
            if ads_state != pyads.ADSSTATE_RUN:
                raise _Fault(f"PLC left RUN (ADS state {_ads_state_name(ads_state)})")
        if check and (st["nError"] or st["nState"] == State.FAULT):
            raise _Fault(K.error_text(st["nError"]) + f" (PLC state {_state_name(st['nState'])})")
        return st

    def _command(self, cmd: Command, check: bool = True) -> dict:
        self._seq = (self._seq + 1) & 0xFFFFFFFF or 1
        self._wr(nCommand=int(cmd), nCommandSeq=self._seq)
        wait_s = max(2.0, 4 * self.cfg["timeout_s"])
        t_end = time.monotonic() + wait_s
        while True:
            st = self._poll(check=False)
            if st["nCommandAck"] == self._seq:
                if st["nCommandResult"]:
                    why = f"PLC refused {cmd.name}: {K.error_text(st['nCommandResult'])}"
                    if st["nState"] == State.FAULT and st["nError"] and st["nError"] != st["nCommandResult"]:
                        # refused because a fault latched first (e.g. between two trials): that fault is the cause
                        why += f"; the PLC is in FAULT with {K.error_text(st['nError'])}"
                    raise _Fault(why)
                if check and (st["nError"] or st["nState"] == State.FAULT):
                    raise _Fault(K.error_text(st["nError"]))
                return st
            if time.monotonic() > t_end:
                raise _Fault(f"PLC did not acknowledge {cmd.name} within {wait_s:.1f} s")
            time.sleep(0.002)

    # ------------------------------------------------------------------ safe state and guarding
    def _go_safe(self, sink, reason: str, attempts: int = 3) -> bool:
        ok, err = False, None
        if self.conn is not None:
            for _ in range(attempts):
                try:
                    self._wr(bHostSafe=True)
                    ok = True
                    break
                except _Link as e:  # try again, then report
                    err = e
        self._safe_done = True
        detail = {
            "reason": reason,
            "written": ok,
            "outputs": {"dir": K.SAFE_DIR, "u_prop": K.SAFE_U_PROP_V, "brake": K.SAFE_BRAKE},
        }
        if not ok:
            detail["error"] = str(err) if err else "not connected"
        try:
            sink.event("safe_state", **detail)
        except (OSError, ValueError) as e:  # the recorder cannot take it: the outputs are safe all the same
            print(f"warning: the safe_state event could not be recorded: {e}", file=sys.stderr)
        return ok

    def _drain(self) -> None:
        """After the safe state: fetch what the PLC logged before the fault (best effort, link permitting)."""
        trial, deliver = self._cur
        self._cur = None
        try:
            rows = self._read_new(self._status(), limit=K.LOG_CAPACITY)
            if rows is not None:
                deliver(rows[rows[:, K.LOG_COL["trial"]] == trial])
        except (_Link, _Fault, OSError, ValueError) as e:  # the link that failed may fail again
            print(f"warning: the samples logged before the fault could not be fetched: {e}", file=sys.stderr)

    def _guard(self, sink, fn):
        try:
            return fn()
        except KeyboardInterrupt:
            self._go_safe(sink, "interrupted (Ctrl-C)", attempts=2)
            raise
        except (_Fault, _Link) as e:
            kind = "ADS link lost" if isinstance(e, _Link) else "fault"
            ok = self._go_safe(sink, f"{kind}: {e}")
            if ok and self._cur is not None:
                self._drain()
            tail = (
                "safe state commanded"
                if ok
                else f"safe state could not be written ({self._where()} unreachable); the PLC watchdog forces it "
                f"after {self.watchdog_ms} ms without heartbeat"
            )
            raise BackendFault(f"{kind} ({self._where()}): {e}; {tail}") from None

    # ------------------------------------------------------------------ Backend protocol
    def configure(self, setup: BenchSetup) -> None:
        """Check the set-up, connect to the PLC if not connected, and run the pre-flight checks.

        The pre-flight: the PLC is in RUN, implements :data:`~benchctl.backends.plc_contract.CONTRACT_VERSION`,
        its heartbeat advances; the watchdog is armed, a latched fault reset, the PLC stopped (IDLE) and
        its log reset.

        Parameters
        ----------
        setup : BenchSetup
            The physical set-up of the run (SI units); written to the PLC with each step's configuration.

        Raises
        ------
        BackendFault
            If the set-up is outside the bench's limits, the PLC cannot be reached, or a pre-flight check
            fails (the safe state is then commanded).
        """
        check_setup(setup)
        self.setup = setup
        if self.conn is None:
            try:
                self._connect()
            except _Link as e:
                raise BackendFault(f"cannot reach the PLC at {self._where()}: {e}") from None
        self._guard(_NullSink(), self._preflight)

    def _preflight(self) -> None:
        import pyads

        ads_state = self._ads(self.conn.read_state)[0]
        if ads_state != pyads.ADSSTATE_RUN:
            raise _Fault(f"PLC is not in RUN (ADS state {_ads_state_name(ads_state)}); start the PLC first")
        ver = self._ads(self.conn.read_by_name, K.SYM["nContractVersion"].path, pyads.PLCTYPE_UDINT)
        if ver != K.CONTRACT_VERSION:
            raise _Fault(
                f"PLC implements contract version {ver}, benchctl needs {K.CONTRACT_VERSION}: "
                f"load the matching PLC program (plc/)"
            )
        st = self._status()
        self._seq = st["nCommandAck"]
        hb0 = st["nPlcHeartbeat"]
        time.sleep(0.05)
        if self._status()["nPlcHeartbeat"] == hb0:
            raise _Fault("PLC heartbeat does not advance: its task is not running")
        self._wr(nWatchdogMs=self.watchdog_ms, bHostSafe=False, nHostHeartbeat=self._hb)
        st = self._poll(check=False)
        if st["nError"] or st["nState"] == State.FAULT:
            self._command(Command.RESET_FAULT, check=False)
            st = self._poll(check=False)
            if st["nError"] or st["nState"] == State.FAULT:
                raise _Fault(f"PLC fault could not be reset: {K.error_text(st['nError'])}")
        if st["nState"] != State.IDLE:
            self._command(Command.STOP)
        self._command(Command.RESET_LOG)
        self._R = 0
        self._safe_done = False

    def _apply_config(self, setup: BenchSetup, ctrl) -> None:
        """Set-up, controller kind and that controller's parameters in one sum write, then CONFIGURE."""
        import dataclasses
        import json

        check_setup(setup)
        self._wr(
            fSupplyBar=(setup.p_supply_pa - P_ATM_PA) / 1e5,
            sSetupJson=json.dumps(dataclasses.asdict(setup)),
            **controller_symbols(ctrl),
        )
        self._command(Command.CONFIGURE)

    # ------------------------------------------------------------------ reading the log
    def _read_new(self, st: dict, limit: int = 2000) -> np.ndarray | None:
        W, R = st["nWriteIdx"], self._R
        if W - R > K.LOG_CAPACITY:
            raise _Fault(f"PLC log overrun: {W - R} unread samples exceed the ring's {K.LOG_CAPACITY}")
        if W < R:
            raise _Fault(f"PLC write index went back from {R} to {W} (log reset behind benchctl's back)")
        n = min(W - R, limit)
        if n <= 0:
            return None
        b0, b1 = R // K.BLOCK_LEN, (R + n - 1) // K.BLOCK_LEN
        names = [K.log_block(b % K.LOG_BLOCKS) for b in range(b0, b1 + 1)]
        t = time.perf_counter()
        res = self._read(names)
        self.stats["read_s"] += time.perf_counter() - t
        self.stats["sum_reads"] += 1
        rows = np.concatenate([np.asarray(res[nm], float).reshape(K.BLOCK_LEN, K.N_LOG_COLS) for nm in names])
        self.stats["bytes"] += rows.nbytes
        i0 = R - b0 * K.BLOCK_LEN
        rows = rows[i0 : i0 + n]
        idx = rows[:, 0]
        if not np.array_equal(idx, np.arange(R, R + n, dtype=float)):
            bad = int(np.argmax(idx != np.arange(R, R + n)))
            raise _Fault(f"PLC log sample index mismatch at {R + bad}: found {idx[bad]:.0f} (samples lost or lapped)")
        self._R = R + n
        self.stats["samples"] += n
        return rows

    def _check_limits(self, rows: np.ndarray) -> None:
        c = K.LOG_COL
        u = rows[:, c["u_prop"]]
        if np.any(u < K.U_MIN_V - 1e-9) or np.any(u > K.U_MAX_V + 1e-9):
            raise _Fault(f"limit exceeded: u_prop {float(u.max()):.3g} V outside {K.U_MIN_V:g}-{K.U_MAX_V:g} V")
        ps = (np.nanmax(rows[:, c["p_supply"]]) - P_ATM_PA) / 1e5
        if ps > K.SUPPLY_TRIP_BAR:
            raise _Fault(f"limit exceeded: supply {ps:.2f} bar gauge above {K.SUPPLY_TRIP_BAR:g} bar")

    def _collect(self, n_total: int, trial: int, deliver: Callable[[np.ndarray], None], on_poll=None) -> None:
        got = 0
        self._cur = (trial, deliver)
        t_progress = time.monotonic()
        while got < n_total:
            st = self._poll()
            if on_poll:
                on_poll(st)
            rows = self._read_new(st, limit=min(2000, n_total - got))
            if rows is not None:
                if np.any(rows[:, K.LOG_COL["trial"]] != trial):
                    raise _Fault(f"PLC logged trial {rows[0, K.LOG_COL['trial']]:.0f}, expected {trial}")
                self._check_limits(rows)
                deliver(rows)
                got += len(rows)
                t_progress = time.monotonic()
                if len(rows) >= 1000:
                    continue
            elif time.monotonic() - t_progress > self.stall_s:
                raise _Fault(f"PLC logged no sample for {self.stall_s:g} s (state {_state_name(st['nState'])})")
            time.sleep(self.poll_s)
        self._cur = None

    @staticmethod
    def _signals(rows: np.ndarray, names) -> dict[str, np.ndarray]:
        s = {"t": rows[:, K.LOG_COL["t"]].copy()}
        for n in names:
            s[n] = rows[:, K.LOG_COL[n]].copy()
        return s

    # ------------------------------------------------------------------ closed loop
    def run_closed_loop(self, step: ClosedLoopTrials, sink, progress) -> None:
        """Configure the step's controller on the PLC, run its trials there and deliver the logged samples.

        Each trial is delivered with the time offset of the trials before it in the step (the sum of their
        ``timeout_s``), a ``trial_start`` event (detail ``phi_ref``, in rad) before its first samples, a
        ``trial_end`` event after its last; a ``rig_stats`` event ends the step.

        Parameters
        ----------
        step : ClosedLoopTrials
            The trials and the protocol's controller section (:func:`check_controller`).
        sink : Sink
            Receives the samples (:data:`~benchctl.backends.plc_contract.CLOSED_LOOP_SIGNALS`, SI: ``t`` in
            s since the trial start, angles in rad, ``u_prop`` in V, pressures in Pa absolute, ``torque`` in
            N m) and the events, including a ``safe_state`` event on a fault.
        progress : callable
            Called with the bench seconds (in s) delivered since the last call.

        Raises
        ------
        BackendFault
            On any fault (ADS error or timeout, PLC fault or refusal, PLC left RUN, stale heartbeat, a limit
            exceeded in the log, lost samples), after the safe state was commanded.
        KeyboardInterrupt
            Re-raised after the safe state was commanded.
        AssertionError
            If :meth:`configure` was not called first.
        """
        assert self.setup is not None, "configure() first"
        self._guard(sink, lambda: self._closed(step, sink, progress))

    def _closed(self, step: ClosedLoopTrials, sink, progress) -> None:
        self._pid = check_controller(step.controller)
        self._apply_config(self.setup, self._pid)
        offset = 0.0
        for spec in step.trials:
            n = int(round(spec.timeout_s / SAMPLE_PERIOD_S))
            move = spec.move_rad or 0.0
            absolute = spec.phi_ref_rad is not None
            self._wr(
                nTrialIndex=spec.index,
                nTrialSamples=n,
                nStartMode=K.START_RANDOM if spec.start == "random" else K.START_PREVIOUS,
                fPhi0Rad=float(spec.phi0_rad or 0.0),
                nRefMode=K.REF_ABSOLUTE if absolute else K.REF_RELATIVE,
                fPhiRefRad=float(spec.phi_ref_rad or 0.0),
                fMoveRad=float(move),
                nDir0=1 if move >= 0 else -1,
                nSeed=int(spec.seed) & 0xFFFFFFFF,
            )
            self._command(Command.START_TRIAL)
            first = [True]
            off = offset
            self._last_t = 0.0  # a trial's own end time, not the previous trial's

            def deliver(rows, idx=spec.index, off=off):
                s = self._signals(rows, K.CLOSED_LOOP_SIGNALS)
                if first[0]:
                    sink.event("trial_start", 0.0, idx, off, phi_ref=float(s["phi_ref"][0]))
                    first[0] = False
                sink.samples(idx, s, off)
                progress(len(rows) * SAMPLE_PERIOD_S)
                self._last_t = float(s["t"][-1])

            self._collect(n, spec.index, deliver)
            sink.event("trial_end", self._last_t, spec.index, off)
            offset += spec.timeout_s
        self._stats_event(sink)

    # ------------------------------------------------------------------ open loop
    def run_open_loop(self, step: OpenLoopSequence, sink, progress) -> None:
        """Stream the step's input sequence into the PLC's input ring, run it and deliver the logged samples.

        The PLC is configured with the step's set-up (or the run's) and the last closed-loop controller
        (a zero-gain PID before any); a ``primed`` start records a ``primed`` event (detail ``duration_s``,
        in s). A ``continue`` start continues only after a previous open-loop sequence and without its own
        set-up; otherwise it starts primed. A ``rig_stats`` event ends the step.

        Parameters
        ----------
        step : OpenLoopSequence
            The sequence; its ``inputs`` are checked by :func:`ol_matrix` before anything moves.
        sink : Sink
            Receives the samples (:data:`~benchctl.backends.plc_contract.OPEN_LOOP_SIGNALS`, SI, at the
            time offset of the open-loop sequences run before) and the events.
        progress : callable
            Called with the bench seconds (in s) delivered since the last call.

        Raises
        ------
        BackendFault
            If the inputs are refused, or on any fault while it runs (after the safe state was commanded).
        KeyboardInterrupt
            Re-raised after the safe state was commanded.
        AssertionError
            If :meth:`configure` was not called first.
        """
        assert self.setup is not None, "configure() first"
        m = ol_matrix(step.inputs)
        self._guard(sink, lambda: self._open(step, m, sink, progress))

    def _open(self, step: OpenLoopSequence, m: np.ndarray, sink, progress) -> None:
        from benchctl.control.pid import PidConfig

        n = len(m)
        setup = step.setup or self.setup
        self._apply_config(setup, self._pid or PidConfig(kp_V_per_deg=0.0))
        if step.initial == "continue" and self._ol_prev and step.setup is None:
            initial = K.OL_CONTINUE
        else:
            initial = K.OL_VENTED if step.initial == "vented" else K.OL_PRIMED
        self._wr(
            nTrialIndex=step.trial,
            nOlLength=n,
            nOlInitial=initial,
            fPhi0Rad=float(step.phi0_rad),
            nDir0=1 if step.dir0 >= 0 else -1,
            nSeed=int(step.seed) & 0xFFFFFFFF,
            nOlInWriteIdx=0,
        )
        written = [0]

        def top_up(read_idx: int) -> None:
            w = written[0]
            blocks = {}
            while w < n and w + K.BLOCK_LEN - read_idx <= K.OL_CAPACITY and len(blocks) < 8:
                blk = np.tile(np.array(_OL_PAD), (K.BLOCK_LEN, 1))
                chunk = m[w : w + K.BLOCK_LEN]
                blk[: len(chunk)] = chunk
                blocks[K.ol_block((w // K.BLOCK_LEN) % K.OL_BLOCKS)] = blk.ravel().tolist()
                w += len(chunk)
            if blocks:
                self._write(blocks)
                self._wr(nOlInWriteIdx=w)  # after the data, in its own write
                written[0] = w

        while written[0] < min(n, K.OL_CAPACITY):
            top_up(0)
        self._command(Command.START_OPEN_LOOP)
        first = [True]

        def deliver(rows):
            if first[0]:
                if initial == K.OL_PRIMED:
                    st = self._status()
                    sink.event("primed", 0.0, step.trial, duration_s=float(st["fPrimingS"]))
                first[0] = False
            s = self._signals(rows, K.OPEN_LOOP_SIGNALS)
            sink.samples(step.trial, s, self._open_offset)
            progress(len(rows) * SAMPLE_PERIOD_S)

        self._collect(n, step.trial, deliver, on_poll=lambda st: top_up(st["nOlReadIdx"]))
        self._ol_prev = True
        self._open_offset += n * SAMPLE_PERIOD_S
        self._stats_event(sink)

    # ------------------------------------------------------------------ operator
    def operator(self, step: OperatorStep, sink, *, unattended: bool) -> None:
        """Stop the PLC (safe outputs), ask the operator to do the manual step and record the confirmation.

        Records an ``operator_prompt`` event, then an ``operator_step`` event with the user name and the
        UTC time of the confirmation.

        Parameters
        ----------
        step : OperatorStep
            The step; its ``message`` is shown to the operator.
        sink : Sink
            Receives the events.
        unattended : bool
            True for a run nobody attends; also true when ``CI`` is set or stdin is not a terminal. An
            unattended run is refused unless the backend was given a ``confirm`` callback.

        Raises
        ------
        BackendFault
            If the run is unattended without ``confirm``, stopping the PLC fails, or the operator does not
            confirm (an end of input counts as no).
        """
        if _unattended(unattended) and self.confirm is None:
            raise BackendFault(_unattended_msg(step))
        if self.conn is not None:
            self._guard(sink, lambda: self._command(Command.STOP))  # safe outputs while a person works on the rig
        sink.event("operator_prompt", message=step.message)
        ask = self.confirm or _ask
        try:
            ok = ask(step.message)
        except (EOFError, OSError):
            ok = False
        if not ok:
            raise BackendFault(f"operator did not confirm the manual step: {step.message}")
        sink.event(
            "operator_step",
            0.0,
            None,
            message=step.message,
            confirmed_by="operator",
            user=_user(),
            confirmed_at=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        )

    # ------------------------------------------------------------------ end
    def _stats_event(self, sink) -> None:
        s = self.stats
        rate = s["samples"] / s["read_s"] if s["read_s"] > 0 else float("nan")
        sink.event(
            "rig_stats",
            samples=s["samples"],
            sum_reads=s["sum_reads"],
            read_s=round(s["read_s"], 4),
            bytes=s["bytes"],
            samples_per_s_read=round(rate, 1) if math.isfinite(rate) else None,
        )

    def close(self) -> None:
        if self.conn is None:
            return
        try:
            if not self._safe_done:
                self._command(Command.STOP, check=False)  # trials done: outputs to the safe state, IDLE
        except (_Link, _Fault):
            try:
                self._wr(bHostSafe=True)
            except _Link as e:  # unreachable: the PLC watchdog forces the safe state without heartbeat
                print(
                    f"warning: safe state not written at close ({self._where()}): {e}; the PLC watchdog "
                    f"forces it after {self.watchdog_ms} ms",
                    file=sys.stderr,
                )
        finally:
            try:
                self._ads(self.conn.close)
            except _Link:  # the link is already gone: nothing to close
                pass
            self.conn = None


class _NullSink:
    def samples(self, *a, **k):
        pass

    def event(self, *a, **k):
        pass


def _unattended(flag: bool) -> bool:
    return bool(flag) or bool(os.environ.get("CI")) or not (sys.stdin and sys.stdin.isatty())


def _unattended_msg(step: OperatorStep) -> str:
    return (
        f"this protocol needs a person at the rig ({step.message!r}); an unattended run (--yes, --quiet, CI "
        f"or no terminal) cannot confirm it, so nothing was moved: run it at the rig without --yes"
    )


def _ask(message: str) -> bool:
    import typer

    return typer.confirm(f"\nOPERATOR, at the rig: {message}\nDone", default=False)


def _user() -> str:
    try:
        return getpass.getuser()
    except (OSError, KeyError):  # no login name, no passwd entry (containers)
        return "?"


def _state_name(v: int) -> str:
    try:
        return State(v).name
    except ValueError:
        return str(v)


def _ads_state_name(v: int) -> str:
    import pyads

    names = {getattr(pyads, n): n[9:] for n in dir(pyads) if n.startswith("ADSSTATE_")}
    return names.get(v, str(v))
