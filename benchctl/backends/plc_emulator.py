"""A PLC emulator: the bench PLC's ADS contract served on loopback, backed by the simulator.

``benchctl emulate-plc`` runs it. It implements ``docs/plc-contract.md`` the way the
Structured Text under ``plc/`` does (state machine, command handshake, PID and brake FBs,
ring-buffer logger, open-loop input ring, watchdog, safe state), over real ADS
(``pyads.testserver`` on 127.0.0.1), so the rig backend is exercised end to end
without hardware. The plant is :class:`benchctl.sim.Simulator` (one row), the
controller :func:`benchctl.control.make_controller` of the kind selected by
``nCtrlKind`` (PID, brake, or state feedback rebuilt from the designed matrices), built from the parameters
benchctl *wrote over ADS* (not from the protocol), so a wrong or missing
parameter mapping shows up as a different result.

Pacing
------
``speed > 0``: the 1 kHz PLC cycle is paced to the wall clock (``speed=1`` is real
time, as on the rig): the log can be overrun and the open-loop input can run dry,
exactly as on the PLC (``RING_OVERRUN`` / ``OL_UNDERRUN`` faults). ``speed == 0``
(``--fast``): the plant advances as fast as the simulator runs (about 10x real
time here) but never laps the host's read index nor outruns the open-loop input
(back-pressure); the heartbeat, the watchdog and every timeout still use wall
time. Between trials (IDLE, HOLD, FAULT) the simulated plant is frozen, so the
host's latency does not change the physics.

Departures from the real PLC, all documented in the contract: venting at a
random start is instantaneous (``Simulator.reset`` in the simulator backend's
:class:`~benchctl.backends.sim.Priming` start state: the pressurised bench, or atmospheric
pressure for a vented open-loop start) and priming runs in one go with :func:`benchctl.backends.sim.prime` (the simulator
backend's own priming, so both backends start trials from the same state) while
ADS keeps answering; the emulator ignores ``fSupplyBar`` except for its limit
check and builds the plant from ``sSetupJson``; it fills the valve-end pressure
columns, which the bench has no sensors for (NaN on the rig).

Fault injection (for tests): ``faults`` entries ``(kind, at_s, arg)`` fire once
the host has acknowledged reading ``at_s`` bench seconds of log (``nReadIdx``; counting
what was *logged* would make the samples the host holds at the fault depend on how far
the host lags behind the ``--fast`` plant, 40 of 500 on a loaded CI machine; a fault may therefore
fire between two trials, when the plant has logged the whole trial before the host read it, and the
next START_TRIAL is refused with the latched fault named). The trigger is checked after every ADS
request as well as every PLC cycle: checked only in the cycle, a host could acknowledge, then read
the next trial's whole log before the cycle sees the acknowledgement, whenever the ``--fast`` plant
runs a 1 s trial faster than the host polls (1 run in 4 then keeps all 2000 samples).
``kill`` (SIGKILL itself),
``freeze`` (stop answering ADS for ``arg`` s), ``error`` (raise PLC error ``arg``),
``stale`` (the PLC task hangs: heartbeat stops, ADS still answers), ``stop`` (the
runtime leaves RUN). ``record`` (a JSON-lines file) receives every control write
and every safe-state transition, flushed line by line.
"""

from __future__ import annotations

import json
import os
import select
import signal
import struct
import threading
import time
from dataclasses import fields
from typing import Any

import numpy as np
from pyads import constants as C
from pyads.testserver import AdsTestServer, AdvancedHandler, PLCVariable
from pyads.testserver.handler import AmsResponseData
from pyads.testserver.testserver import AdsClientConnection

from benchctl.backends import plc_contract as K
from benchctl.backends.plc_contract import Command, Error, State
from benchctl.plan import BenchSetup
from benchctl.sim import SimParams, Simulator
from benchctl.sim.gas import P_ATM
from benchctl.sim.model import transport_delay_ms

_TYPES = {  # IEC type -> (ADS type, struct format)
    "UDINT": (C.ADST_UINT32, "<I"),
    "DINT": (C.ADST_INT32, "<i"),
    "INT": (C.ADST_INT16, "<h"),
    "LREAL": (C.ADST_REAL64, "<d"),
    "BOOL": (C.ADST_BIT, "<?"),
}
_QUIET_WRITES = {"nHostHeartbeat", "nReadIdx", "nOlInWriteIdx"}  # too chatty for the record
ADSERR_SYMBOLNOTFOUND = 0x710
ADSERR_TARGET_PORT = 0x6


class _Var(PLCVariable):
    def __init__(self, emu: "PlcEmulator", name, value, ads_type, symbol_type):
        super().__init__(name, value, ads_type, symbol_type)
        self._emu = emu

    def write(self, value: bytes, request=None):
        self.value = bytes(value).ljust(self.size, b"\0")[: self.size] if self.size else bytes(value)
        self._emu._on_write(self)


class _Handler(AdvancedHandler):
    """AdvancedHandler that answers errors instead of killing the connection, and checks the AMS port."""

    def __init__(self, emu: "PlcEmulator"):
        super().__init__()
        self.emu = emu

    def handle_request(self, request):
        state = struct.pack("<H", struct.unpack("<H", request.ams_header.state_flags)[0] | 1)
        port = struct.unpack("<H", request.ams_header.target_port)[0]
        if port != self.emu.ams_port:
            return AmsResponseData(state, struct.pack("<I", ADSERR_TARGET_PORT), b"")
        cmd = struct.unpack("<H", request.ams_header.command_id)[0]
        if cmd == C.ADSCOMMAND_READSTATE:
            return AmsResponseData(state, b"\0\0\0\0", struct.pack("<IHH", 0, self.emu.ads_state, 0))
        try:
            return super().handle_request(request)
        except Exception:  # unknown symbol etc.: an ADS error, as TwinCAT answers
            return AmsResponseData(state, b"\0\0\0\0", struct.pack("<II", ADSERR_SYMBOLNOTFOUND, 0))


class _Connection(AdsClientConnection):
    """One client: whole AMS/TCP frames (the stock thread assumes one recv is one frame, at most 4 KiB)."""

    def run(self) -> None:
        buf = b""
        emu: PlcEmulator = self.server.emu
        while self._run:
            ready, _, _ = select.select([self.client], [], [], 0.1)
            if not ready:
                continue
            try:
                data = self.client.recv(1 << 16)
            except OSError:
                data = b""
            if not data:
                self.client.close()
                self._run = False
                return
            buf += data
            while len(buf) >= 6:
                n = struct.unpack_from("<I", buf, 2)[0]
                if len(buf) < 6 + n:
                    break
                frame, buf = buf[: 6 + n], buf[6 + n :]
                while time.monotonic() < emu.frozen_until:  # injected link freeze: answer nothing meanwhile
                    time.sleep(0.01)
                request = self.construct_request(frame)
                with emu.lock:
                    response = self.handler.handle_request(request)
                    # a fault due at the host's read acknowledgement fires before its next request is
                    # answered: the samples it holds are the ones it had acknowledged
                    emu.check_faults(time.monotonic())
                try:
                    self.client.sendall(self.construct_response(response, request))
                except OSError:
                    self._run = False
                    return


class _Server(AdsTestServer):
    def __init__(self, emu: "PlcEmulator", ip: str, port: int):
        self.emu = emu
        super().__init__(handler=_Handler(emu), ip_address=ip, port=port, logging=False)

    def run(self) -> None:
        self._run = True
        self.server.listen(5)
        while self._run:
            try:
                ready, _, _ = select.select([self.server], [], [], 0.1)
            except (OSError, ValueError):
                return
            if ready:
                try:
                    client, address = self.server.accept()
                except OSError:
                    continue
                t = _Connection(handler=self.handler, client=client, address=address, server=self)
                t.daemon = True
                t.start()
                self.clients.append(t)


def setup_from_json(text: str) -> BenchSetup:
    """The :class:`~benchctl.plan.BenchSetup` that ``sSetupJson`` holds.

    Parameters
    ----------
    text : str
        A JSON object of ``BenchSetup`` fields, SI units (as the rig backend writes
        ``dataclasses.asdict(setup)``); keys that are not fields are ignored.

    Returns
    -------
    BenchSetup
        The set-up.

    Raises
    ------
    ValueError
        If ``text`` is not valid JSON (:class:`json.JSONDecodeError`).
    TypeError
        If a required field is missing.
    """
    d = json.loads(text)
    names = {f.name for f in fields(BenchSetup)}
    return BenchSetup(**{k: v for k, v in d.items() if k in names})


class PlcEmulator:
    """The emulated PLC. ``start()`` serves ADS on ``ip:port`` and runs the 1 kHz task in a thread."""

    def __init__(
        self,
        port: int = K.ADS_TCP_PORT,
        ip: str = "127.0.0.1",
        ams_port: int = K.PLC_AMS_PORT,
        speed: float = 1.0,
        record: str | None = None,
        faults=(),
        params: SimParams | None = None,
    ):
        if ip != "127.0.0.1":
            raise ValueError("the emulator serves on 127.0.0.1 only")
        self.ip, self.port, self.ams_port, self.speed = ip, port, ams_port, float(speed)
        self.params = params or SimParams()
        self.lock = threading.RLock()
        self.ads_state = C.ADSSTATE_RUN
        self.frozen_until = 0.0
        self.events: list[dict] = []
        self._rec = open(record, "a", buffering=1) if record else None
        self._faults = [list(f) for f in faults]
        self._stop = threading.Event()
        self._vars: dict[str, _Var] = {}
        self._t0 = time.monotonic()
        self._t_hb = self._t0
        self._hb_frozen: int | None = None
        self._stalled = False
        self._seq_seen = 0
        self.state = State.IDLE
        self.error = Error.NONE
        self.out = (K.SAFE_DIR, K.SAFE_U_PROP_V, K.SAFE_BRAKE)
        self.setup: BenchSetup | None = None
        self.ctrl_cfg = None
        self.ctrl_gains = None
        self.sim: Simulator | None = None
        self.W = 0
        self.log = np.zeros((K.LOG_BLOCKS, K.BLOCK_LEN, K.N_LOG_COLS))
        self._dirty: set[int] = set()
        self.ol_in = np.zeros((K.OL_BLOCKS, K.BLOCK_LEN, K.N_OL_COLS))
        self.steps = 0
        self._prime_job = None
        for s in K.SYMBOLS:
            if s.iec.startswith("STRING"):
                n = int(s.iec[7:-1]) + 1
                self._add(s.path, b"\0" * n, C.ADST_STRING, s.iec)
            elif K.array_shape(s.iec):
                self._add(s.path, np.zeros(K.array_shape(s.iec)).tobytes(), C.ADST_REAL64, s.iec)
            else:
                at, fmt = _TYPES[s.iec]
                self._add(s.path, struct.pack(fmt, s.default), at, s.iec)
        for b in range(K.LOG_BLOCKS):
            self._add(
                K.log_block(b),
                self.log[b].tobytes(),
                C.ADST_REAL64,
                f"ARRAY [0..{K.BLOCK_LEN - 1},0..{K.N_LOG_COLS - 1}] OF LREAL",
            )
        for b in range(K.OL_BLOCKS):
            self._add(
                K.ol_block(b),
                self.ol_in[b].tobytes(),
                C.ADST_REAL64,
                f"ARRAY [0..{K.BLOCK_LEN - 1},0..{K.N_OL_COLS - 1}] OF LREAL",
            )
        self._server: _Server | None = None
        self._thread: threading.Thread | None = None
        self._publish()

    # ------------------------------------------------------------------ symbols
    def _add(self, path, value, ads_type, iec):
        v = _Var(self, path, value, ads_type, iec)
        self._vars[path] = v

    def get(self, name: str):
        """Current value of a contract symbol, as a PLC program would read it.

        Parameters
        ----------
        name : str
            Symbol name without the GVL prefix (a key of :data:`~benchctl.backends.plc_contract.SYM`,
            e.g. ``"nReadIdx"``), in the unit the contract gives it.

        Returns
        -------
        int or float or bool or str or numpy.ndarray
            An int, float or bool for a scalar symbol; the text up to the first NUL for a STRING; a float64
            array of the declared shape (a copy) for an ARRAY.

        Raises
        ------
        KeyError
            If ``name`` is not a contract symbol.
        """
        s = K.SYM[name]
        raw = self._vars[s.path].value
        if s.iec.startswith("STRING"):
            return raw.split(b"\0", 1)[0].decode("utf-8", "replace")
        if K.array_shape(s.iec):
            return np.frombuffer(raw, dtype="<f8").reshape(K.array_shape(s.iec)).copy()
        return struct.unpack(_TYPES[s.iec][1], raw)[0]

    def set(self, name: str, value) -> None:
        """Set a scalar contract symbol, as the PLC program writes its outputs (no write is recorded).

        Parameters
        ----------
        name : str
            Symbol name without the GVL prefix (a key of :data:`~benchctl.backends.plc_contract.SYM`).
        value : int or float or bool
            The value in the contract's unit; converted to int for UDINT (kept to 32 bits), DINT and INT
            symbols.

        Raises
        ------
        KeyError
            If ``name`` is not a contract symbol, or is a STRING or ARRAY symbol.
        struct.error
            If the value does not fit the symbol's type.
        """
        s = K.SYM[name]
        fmt = _TYPES[s.iec][1]
        if fmt in ("<I", "<i", "<h"):
            value = int(value) & 0xFFFFFFFF if fmt == "<I" else int(value)
        self._vars[s.path].value = struct.pack(fmt, value)

    def _on_write(self, var: _Var) -> None:  # called under self.lock from a server thread
        name = var.name[len(K.GVL) + 1 :]
        if name.startswith("aOlIn["):
            b = int(name[6 : name.index("]")])
            self.ol_in[b] = np.frombuffer(var.value, dtype="<f8").reshape(K.BLOCK_LEN, K.N_OL_COLS)
            return
        if name == "nHostHeartbeat":
            self._t_hb = time.monotonic()
        if name in K.SYM and name not in _QUIET_WRITES:
            val = self.get(name)
            if name == "sSetupJson":
                val = f"<{len(val)} chars>"
            elif isinstance(val, np.ndarray):
                val = val.ravel().tolist()
            self.record("write", name=name, value=val)

    def record(self, kind: str, **data) -> None:
        """Add an entry to :attr:`events` and, with a ``record`` file, write it as one JSON line.

        Parameters
        ----------
        kind : str
            Entry kind (``write``, ``command``, ``safe_state``, ``inject``, ``configured``...).
        **data
            Entry fields (JSON-serialisable); the entry also gets ``wall``, the wall-clock time (Unix
            time, in s, rounded to 0.1 ms).
        """
        e = {"wall": round(time.time(), 4), "kind": kind, **data}
        self.events.append(e)
        if self._rec:
            self._rec.write(json.dumps(e) + "\n")

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "PlcEmulator":
        self._server = _Server(self, self.ip, self.port)
        self._server.handler._data = {(v.index_group, v.index_offset): v for v in self._vars.values()}
        self._server.start()
        self._warm_up()
        self._thread = threading.Thread(target=self._task, name="plc-task", daemon=True)
        self._thread.start()
        self.record(
            "start", port=self.port, ams_port=self.ams_port, speed=self.speed, contract_version=K.CONTRACT_VERSION
        )
        return self

    def _warm_up(self) -> None:
        """Load the compiled kernel before the first client (a PLC does not stall 0.5 s on its first trial)."""
        from benchctl.protocol.common import BenchConfig

        sim = Simulator(BenchConfig(supply_bar=4.0).to_setup(), 1, self.params)
        sim.reset(np.array([0.0]), p_init=P_ATM, dir0=np.array([1]))
        for _ in range(3):
            sim.step(np.array([1]), np.array([5.0]))
        sim.encoder()
        sim.state_signals()

    def stop(self) -> None:
        self._stop.set()
        if self._server:
            self._server.close()
        if self._thread:
            self._thread.join(2)
        if self._rec:
            self._rec.close()
            self._rec = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def serve_forever(self) -> None:
        self.start()
        try:
            while not self._stop.wait(0.5):
                pass
        finally:
            self.stop()

    # ------------------------------------------------------------------ the PLC task
    def _task(self) -> None:
        fast = self.speed <= 0
        while not self._stop.is_set():
            now = time.monotonic()
            n = 0
            with self.lock:
                job, self._prime_job = self._prime_job, None
            if job is not None:
                self._prime(job)
            with self.lock:
                self._tick(now)
                if not self._stalled:
                    n = self._steps_due(now, fast)
                    for _ in range(n):
                        if not self._step():
                            break
                self._publish()
            time.sleep(0.0002 if n else 0.0005)

    def _tick(self, now: float) -> None:
        hb = int((now - self._t0) * 1000) & 0xFFFFFFFF
        self.set("nPlcHeartbeat", hb if self._hb_frozen is None else self._hb_frozen)
        self.check_faults(now)
        if self._stalled:
            return
        if self.get("bHostSafe") and self.state != State.FAULT:
            self._fault(Error.HOST_SAFE, "bHostSafe written TRUE")
        seq = self.get("nCommandSeq")
        if seq != self._seq_seen:
            self._seq_seen = seq
            cmd = self.get("nCommand")
            t_cmd = time.monotonic()
            try:
                res = self._command(Command(cmd))
            except ValueError:
                res = Error.BAD_COMMAND
            # the host could not reach us while the command ran: do not count that against its heartbeat
            self._t_hb += time.monotonic() - t_cmd
            self.set("nCommandResult", int(res))
            self.set("nCommandAck", seq)
            self.record(
                "command",
                command=Command(cmd).name if cmd in Command._value2member_map_ else cmd,
                seq=seq,
                result=Error(res).name,
            )
        wd = min(max(self.get("nWatchdogMs"), K.WATCHDOG_MS_MIN), K.WATCHDOG_MS_MAX) / 1000
        if self.state not in (State.IDLE, State.FAULT) and now - self._t_hb > wd:
            self._fault(Error.WATCHDOG, f"host heartbeat unchanged for {now - self._t_hb:.3f} s")

    def check_faults(self, now: float) -> None:
        """Fire the injected faults whose ``at_s`` the host's acknowledged read index has reached (called by
        the PLC task every cycle and by the ADS server after every request, with ``lock`` held).

        A fault's ``at_s`` (in s of bench log) is reached when ``nReadIdx``, counted in 1 ms samples since
        the last RESET_LOG, is at least ``at_s * 1000``; each fault fires once.

        Parameters
        ----------
        now : float
            The current :func:`time.monotonic` time, in s (a ``freeze`` lasts from it).

        Raises
        ------
        ValueError
            If a fault's kind is unknown.
        """
        for f in self._faults:
            kind, at_s, arg = f
            if at_s is not None and self.get("nReadIdx") >= at_s * 1000:
                f[1] = None
                self._inject(kind, arg, now)

    def _inject(self, kind: str, arg, now: float) -> None:
        self.record("inject", fault=kind, arg=arg, at_sample=self.W)
        if kind == "kill":
            if self._rec:
                self._rec.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        elif kind == "freeze":
            self.frozen_until = now + float(arg or 1.5)
        elif kind == "error":
            self._fault(Error(int(arg or Error.IO_FAULT)), "injected")
        elif kind == "stale":
            self._hb_frozen = self.get("nPlcHeartbeat")
            self._stalled = True
        elif kind == "stop":
            self.ads_state = C.ADSSTATE_STOP
            self._stalled = True
            self.out = (K.SAFE_DIR, K.SAFE_U_PROP_V, K.SAFE_BRAKE)
        else:
            raise ValueError(f"unknown fault {kind!r}")

    def _fault(self, err: Error, why: str) -> None:
        prev = self.state
        self.state = State.FAULT
        if self.error == Error.NONE:
            self.error = err
        self.out = (K.SAFE_DIR, K.SAFE_U_PROP_V, K.SAFE_BRAKE)
        self.record(
            "safe_state",
            cause=err.name,
            why=why,
            from_state=prev.name,
            outputs={"dir": self.out[0], "u_prop": self.out[1], "brake": self.out[2]},
        )

    def _safe_idle(self) -> None:
        self.state = State.IDLE
        self.out = (K.SAFE_DIR, K.SAFE_U_PROP_V, K.SAFE_BRAKE)

    # ------------------------------------------------------------------ commands
    def _command(self, cmd: Command) -> Error:
        st = self.state
        if cmd == Command.NONE:
            return Error.NONE
        if cmd == Command.STOP:
            if st != State.FAULT:
                self._safe_idle()
            return Error.NONE
        if cmd == Command.RESET_FAULT:
            if st != State.FAULT:
                return Error.NONE
            if self.get("bHostSafe"):
                return Error.HOST_SAFE
            self.error = Error.NONE
            self._safe_idle()
            return Error.NONE
        if st not in (State.IDLE, State.HOLD):
            return Error.BAD_COMMAND
        if cmd == Command.RESET_LOG:
            self.W = 0
            self.set("nReadIdx", 0)
            return Error.NONE
        if cmd == Command.CONFIGURE:
            return self._configure()
        if self.setup is None or self.ctrl_cfg is None:
            return Error.NOT_CONFIGURED
        if cmd == Command.START_TRIAL:
            return self._start(closed=True)
        if cmd == Command.START_OPEN_LOOP:
            return self._start(closed=False)
        return Error.BAD_COMMAND

    def _configure(self) -> Error:
        """Latch the set-up and the controller selected by ``nCtrlKind``, built from the symbols as written."""
        from benchctl.control.brake import BrakeConfig
        from benchctl.control.pid import PidConfig

        try:
            setup = setup_from_json(self.get("sSetupJson"))
            bar = self.get("fSupplyBar")
            if not (0 < bar <= K.SUPPLY_MAX_BAR) or abs((setup.p_supply_pa - P_ATM) / 1e5 - bar) > 1e-6:
                raise ValueError(f"supply {bar} bar")
            kind = self.get("nCtrlKind")
            if kind == K.CTRL_PID:
                cfg = PidConfig(**{f: self.get(n) for f, n in K.PID_FIELDS.items()})
            elif kind == K.CTRL_BRAKE:
                cfg = BrakeConfig(**{f: self.get(n) for f, n in K.BRAKE_FIELDS.items()})
            elif kind == K.CTRL_STATE_FEEDBACK:
                cfg, gains = self._state_feedback()
            else:
                raise ValueError(f"nCtrlKind {kind} is not a controller of contract version {K.CONTRACT_VERSION}")
        except Exception as e:
            self.record("configure_rejected", why=str(e)[:300])
            return Error.LIMIT_REJECTED
        if setup != self.setup:
            self.sim = None
        self.setup, self.ctrl_cfg = setup, cfg
        self.ctrl_gains = gains if kind == K.CTRL_STATE_FEEDBACK else None
        self.record("configured", controller=cfg.kind, params=cfg.model_dump())
        return Error.NONE

    def _state_feedback(self):
        """StateFeedbackConfig (run-time scalars) and the designed matrices, as written (FB_StateFeedback's inputs).

        The design fields stay at their defaults: the design was done on the host, and only its
        result (``aSf*``, ``fSfKi``) is on the PLC. Limits as FB_StateFeedback checks at CONFIGURE.
        """
        from benchctl.control.state_feedback import StateFeedbackConfig

        N = self.get("nSfStates")
        if not 1 <= N <= K.SF_MAX_STATES:
            raise ValueError(f"nSfStates {N} outside 1..{K.SF_MAX_STATES}")
        p = {f: self.get(n) for f, n in K.SF_FIELDS.items()}
        if not (
            p["integral_zone_deg"] > 0
            and 0 <= p["integral_limit_V"] <= 5
            and 0 <= p["u_open_V"] <= 5
            and 5 < p["u_max_V"] <= K.U_MAX_V
            and 5 + p["u_open_V"] <= p["u_max_V"]
            and 0 <= p["hysteresis_deg"] <= 10
            and 0 <= p["deadband_deg"] <= 10
        ):
            raise ValueError(f"state-feedback parameters outside their limits: {p}")
        g = {"A": self.get("aSfA")[:N, :N], "Ki": self.get("fSfKi")}
        for name, key in K.SF_MATRICES.items():
            if key != "A":
                v = self.get(name)[:N]
                g[key] = v.reshape(N, 1) if key in ("B", "L") else (v.reshape(1, N) if key in ("C", "K") else v)
        if not all(np.isfinite(np.asarray(v, float)).all() for v in g.values()):
            raise ValueError("non-finite state-feedback gains")
        return StateFeedbackConfig.model_construct(**p), g

    def _start(self, closed: bool) -> Error:
        from benchctl.control import make_controller

        self.closed = closed
        self.trial = self.get("nTrialIndex")
        self.n_samples = self.get("nTrialSamples") if closed else self.get("nOlLength")
        self.rng = np.random.default_rng(self.get("nSeed"))
        self.k = 0
        self.dir0 = 1 if self.get("nDir0") >= 0 else -1
        fresh = (self.get("nStartMode") == K.START_RANDOM) if closed else (self.get("nOlInitial") != K.OL_CONTINUE)
        if not fresh and self.sim is None:
            return Error.BAD_COMMAND
        if closed:
            if self.ctrl_gains is not None:  # state feedback: rebuilt from the matrices read back over ADS
                from benchctl.control.state_feedback import StateFeedbackController

                self.ctrl = StateFeedbackController(self.ctrl_cfg, 1, gains=self.ctrl_gains)
            else:
                self.ctrl = make_controller(self.ctrl_cfg, 1)  # the same class the simulator backend runs
        else:
            self.set("nOlReadIdx", 0)
        # the transport_delay effect is the bench's (fieldbus, valve driver), whatever the PLC runs: the
        # commands act ``delay`` periods late; meanwhile a closed loop's valves are off, an open-loop
        # sequence's hold the direction it starts from (as the simulator backend)
        self.delay = transport_delay_ms(self.setup)
        self.hold = (0, 5.0, 0) if closed else (self.dir0, 5.0, 0)
        self.pending: list[tuple] = []
        self.set("fPrimingS", 0.0)
        if fresh:  # primed by the task thread, outside the lock (ADS keeps answering meanwhile)
            vented = (not closed) and self.get("nOlInitial") == K.OL_VENTED
            self._prime_job = (self.setup, self.get("fPhi0Rad"), self.dir0, vented)
            self.state = State.PRIMING
            self.out = (self.dir0, 5.0, 0)
            return Error.NONE
        self._begin_logging()
        return Error.NONE

    def _prime(self, job) -> None:
        """Vent (instantly), preset the angle, prime as the simulator backend does; the plant is frozen meanwhile."""
        from benchctl.backends.sim import Priming, prime, priming_pressure

        setup, phi0, dir0, vented = job
        sim = Simulator(setup, 1, self.params)
        # the simulator backend's start state: vented, or the pressurised bench its Priming assumes
        p_init = P_ATM if vented else priming_pressure(setup, Priming())
        sim.reset(np.array([phi0]), p_init=p_init, dir0=np.array([dir0]))
        t_prime = 0.0 if vented else float(prime(sim, np.array([dir0]))[0])
        with self.lock:
            if self.state == State.PRIMING:
                self.sim = sim
                self.set("fPrimingS", t_prime)
                self._begin_logging()
                self._publish()

    def _begin_logging(self) -> None:
        self.last = self.sim.state_signals()
        self.torque = 0.0
        if self.closed:
            enc = self.sim.encoder()
            self.ctrl.reset(np.ones(1, dtype=bool), enc)
            if self.get("nRefMode") == K.REF_ABSOLUTE:
                self.ref = np.array([self.get("fPhiRefRad")])
            else:
                self.ref = enc + self.get("fMoveRad")
        self.set("nTrialFirstSample", self.W)
        self.state = State.RUNNING if self.closed else State.OPEN_LOOP
        self._t_run0, self._k_run0 = time.monotonic(), self.steps

    # ------------------------------------------------------------------ 1 kHz steps
    def _steps_due(self, now: float, fast: bool) -> int:
        if self.state not in (State.RUNNING, State.OPEN_LOOP):
            return 0
        if fast:
            n = 20
        else:
            n = min(50, int((now - self._t_run0) * 1000 * self.speed) - (self.steps - self._k_run0))
        room = K.LOG_CAPACITY - (self.W - self.get("nReadIdx"))
        if fast:
            n = min(n, room - 1)
            if not self.closed:
                n = min(n, self.get("nOlInWriteIdx") - self.k)
        return max(n, 0)

    def _step(self) -> bool:
        if self.state not in (State.RUNNING, State.OPEN_LOOP):
            return False
        self.steps += 1
        sim = self.sim
        if self.W - self.get("nReadIdx") >= K.LOG_CAPACITY:
            self._fault(Error.RING_OVERRUN, "log full")
            return False
        last, rng = self.last, self.rng
        enc = sim.encoder()
        if self.closed:
            d, u, b = self.ctrl.step(enc, self.ref)
            d, u, b = int(d[0]), float(u[0]), int(b[0])
            tq, phid, ref = 0.0, np.nan, float(self.ref[0])
        else:
            if self.k >= self.get("nOlInWriteIdx"):
                self._fault(Error.OL_UNDERRUN, f"input sample {self.k} not written")
                return False
            row = self.ol_in[(self.k // K.BLOCK_LEN) % K.OL_BLOCKS, self.k % K.BLOCK_LEN]
            u, d, b, tq, phid = float(row[0]), int(row[1]), int(row[2]), float(row[3]), float(row[4])
            ref = np.nan
            if not (K.U_MIN_V <= u <= K.U_MAX_V) or d not in (-1, 0, 1) or b not in (0, 1):
                self._fault(Error.LIMIT_REJECTED, f"open-loop input {self.k} out of range")
                return False
            self.set("nOlReadIdx", self.k + 1)
        sens = self.params.sensors
        pn = rng.normal(0.0, sens.pressure_noise_pa, 7) if sens.pressure_noise_pa > 0 else np.zeros(7)
        tn = rng.normal(0.0, sens.torque_noise_Nm) if sens.torque_noise_Nm > 0 else 0.0
        blk = (self.W // K.BLOCK_LEN) % K.LOG_BLOCKS
        r = self.log[blk, self.W % K.BLOCK_LEN]
        r[:] = (
            self.W,
            self.trial,
            self.k * 1e-3,
            enc[0],
            ref,
            u,
            d,
            b,
            last["p_supply"][0] + pn[0],
            last["p_a"][0] + pn[1],
            last["p_b"][0] + pn[2],
            last["p_exhaust"][0] + pn[3],
            self.torque + tn,
            tq,
            last["p_a_valve"][0] + pn[4],
            last["p_b_valve"][0] + pn[5],
            last["p_exhaust_valve"][0] + pn[6],
        )
        self._dirty.add(blk)
        if self.delay:
            self.pending.append((d, u, b))
            d, u, b = self.pending.pop(0) if len(self.pending) > self.delay else self.hold
        if self.closed:
            out = sim.step(np.array([d]), np.array([u]), np.array([b]))
        else:
            out = sim.step(np.array([d]), np.array([u]), np.array([b]), np.array([tq]), np.array([phid]))
        self.out = (d, u, b)
        self.last = out
        self.torque = float(out["torque"][0])
        if (out["p_supply"][0] - P_ATM) / 1e5 > K.SUPPLY_TRIP_BAR:
            self._fault(Error.SUPPLY_OVERPRESSURE, "measured supply")
        self.W += 1
        self.k += 1
        if self.k >= self.n_samples:
            self.state = State.HOLD
        return True

    def _publish(self) -> None:
        for b in self._dirty:
            self._vars[K.log_block(b)].value = self.log[b].tobytes()
        self._dirty.clear()
        self.set("nState", int(self.state))
        self.set("nError", int(self.error))
        self.set("nWriteIdx", self.W)
        d, u, b = self.out
        self.set("nOutDir", d)
        self.set("fOutUProp", u)
        self.set("bOutBrake", bool(b))
        self.set("bSafe", self.out == (K.SAFE_DIR, K.SAFE_U_PROP_V, K.SAFE_BRAKE))


def parse_fault(spec: str) -> tuple[str, float, Any]:
    """``KIND@SECONDS`` or ``KIND=ARG@SECONDS`` (seconds of logged bench time), e.g. ``error=7@0.5``.

    Parameters
    ----------
    spec : str
        The fault: ``KIND`` one of ``kill``, ``freeze``, ``error``, ``stale``, ``stop``; ``ARG`` (optional)
        the freeze duration in s or the PLC error code; ``SECONDS`` (optional, default 0) the bench
        seconds of log the host must have acknowledged reading (:meth:`PlcEmulator.check_faults`).

    Returns
    -------
    tuple of (str, float, float or None)
        ``(kind, at_s, arg)``: ``at_s`` in s, ``arg`` None when not given.

    Raises
    ------
    ValueError
        If the kind is unknown or ``SECONDS`` or ``ARG`` is not a number.
    """
    what, _, at = spec.partition("@")
    kind, _, arg = what.partition("=")
    if kind not in ("kill", "freeze", "error", "stale", "stop"):
        raise ValueError(f"unknown fault kind {kind!r} (kill, freeze, error, stale, stop)")
    return kind, float(at or 0.0), (float(arg) if arg else None)
