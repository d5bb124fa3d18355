"""The ADS contract between benchctl and the bench PLC, as data (``docs/plc-contract.md`` explains it).

One table, :data:`SYMBOLS`, names every PLC symbol benchctl touches, with its
IEC 61131-3 type, direction and unit. The rig backend (:mod:`benchctl.backends.rig`),
the emulator (:mod:`benchctl.backends.plc_emulator`), the Structured Text under
``plc/`` and the document all follow it; ``tests/test_rig_contract.py`` checks
that the ST global variable list declares the same symbols.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

#: Bumped whenever a symbol, type, code or semantics below changes.
CONTRACT_VERSION = 4  # 2: nCtrlKind selector and the brake controller's parameters (fBrk*/nBrk*)
#                       3: state-feedback controller (nCtrlKind 2): host-designed matrices aSf*, nSfStates, fSf*
#                       4: the brake controller's online learning (bBrkLearnDelay, nBrkStallMs, fBrkStallRampVps,
#                          nBrkStillMs)

#: The standard ADS/AMS TCP port of a TwinCAT router.
ADS_TCP_PORT = 48898
#: AMS port of the first TwinCAT 3 PLC runtime.
PLC_AMS_PORT = 851

GVL = "GVL_Bench"

# ---------------------------------------------------------------------------- ring buffers
#: Samples per log / input block (one ADS symbol each).
BLOCK_LEN = 100
#: Blocks in the sample log ring: 50 x 100 = 5 s at 1 kHz.
LOG_BLOCKS = 50
LOG_CAPACITY = BLOCK_LEN * LOG_BLOCKS
#: Columns of one logged sample (``aLog[b].aVal[i, c]``), in order. Every value is an LREAL.
LOG_COLUMNS: tuple[str, ...] = (
    "n",  # global sample index since RESET_LOG (identifies the sample)
    "trial",  # trial / sequence index written in nTrialIndex
    "t",  # time since the start of the trial or sequence [s]
    "phi",  # encoder angle [rad]
    "phi_ref",  # set-point [rad] (NaN in open loop)
    "u_prop",  # proportional valve command [V]
    "dir",  # directional valves: +1 A, -1 B, 0 both off
    "brake",  # 1 engaged, 0 released
    "p_supply",  # [Pa] absolute
    "p_a",  # [Pa] absolute, motor inlet A
    "p_b",  # [Pa] absolute, motor inlet B
    "p_exhaust",  # [Pa] absolute, motor exhaust
    "torque",  # load cell [N m]
    "torque_drive",  # external drive torque command [N m] (open loop; 0 otherwise)
    "p_a_valve",  # [Pa] absolute, valve end of tube A (NaN where no sensor is fitted)
    "p_b_valve",  # [Pa] absolute, valve end of tube B
    "p_exhaust_valve",  # [Pa] absolute, valve end of the exhaust tube
)
LOG_COL = {name: i for i, name in enumerate(LOG_COLUMNS)}
N_LOG_COLS = len(LOG_COLUMNS)

#: Open-loop input ring: 50 x 100 samples, columns in this order.
OL_BLOCKS = 50
OL_CAPACITY = BLOCK_LEN * OL_BLOCKS
OL_COLUMNS: tuple[str, ...] = ("u_prop", "dir", "brake", "torque_drive", "phi_drive")
N_OL_COLS = len(OL_COLUMNS)

#: Signals delivered to the recorder per step kind (same sets as the simulator backend).
CLOSED_LOOP_SIGNALS = ("phi", "phi_ref", "u_prop", "dir", "brake", "p_supply", "p_a", "p_b", "p_exhaust", "torque")
OPEN_LOOP_SIGNALS = (
    "phi",
    "u_prop",
    "dir",
    "brake",
    "p_supply",
    "p_a",
    "p_b",
    "p_exhaust",
    "torque",
    "torque_drive",
    "p_a_valve",
    "p_b_valve",
    "p_exhaust_valve",
)


def log_block(b: int) -> str:
    """Symbol path of one block of the sample log ring.

    Parameters
    ----------
    b : int
        Block index, 0 to ``LOG_BLOCKS - 1`` (not checked).

    Returns
    -------
    str
        ``GVL_Bench.aLog[b].aVal``: ``BLOCK_LEN`` samples of ``N_LOG_COLS`` LREAL columns.
    """
    return f"{GVL}.aLog[{b}].aVal"


def ol_block(b: int) -> str:
    """Symbol path of one block of the open-loop input ring.

    Parameters
    ----------
    b : int
        Block index, 0 to ``OL_BLOCKS - 1`` (not checked).

    Returns
    -------
    str
        ``GVL_Bench.aOlIn[b].aVal``: ``BLOCK_LEN`` samples of ``N_OL_COLS`` LREAL columns.
    """
    return f"{GVL}.aOlIn[{b}].aVal"


# ---------------------------------------------------------------------------- codes
class State(IntEnum):
    """``nState`` (E_BenchState)."""

    IDLE = 0  # outputs safe, waiting for a command
    PRIMING = 1  # trial start: lines vented, encoder preset, inlet filling until the shaft stalls
    RUNNING = 2  # closed-loop trial: controller FB at 1 kHz, samples logged
    OPEN_LOOP = 3  # open-loop sequence: inputs from aOlIn at 1 kHz, samples logged
    HOLD = 4  # trial / sequence finished: last outputs held (for start: previous)
    FAULT = 5  # safe state forced; nError says why; RESET_FAULT leaves it


class Command(IntEnum):
    """``nCommand`` (E_BenchCommand); executed when ``nCommandSeq`` changes."""

    NONE = 0
    CONFIGURE = 1  # latch set-up and controller parameters, check limits
    START_TRIAL = 2  # closed-loop trial with the nTrial* parameters
    START_OPEN_LOOP = 3  # open-loop sequence with the nOl* parameters and aOlIn
    STOP = 4  # end any trial, outputs safe, state IDLE
    RESET_FAULT = 5  # FAULT -> IDLE if the cause is gone (bHostSafe FALSE, E-stop released)
    RESET_LOG = 6  # nWriteIdx := 0 (only in IDLE / HOLD)


class Error(IntEnum):
    """``nError`` / ``nCommandResult`` (E_BenchError)."""

    NONE = 0
    WATCHDOG = 1  # benchctl's heartbeat stale for nWatchdogMs
    SUPPLY_OVERPRESSURE = 2  # measured supply above SUPPLY_TRIP_BAR gauge
    LIMIT_REJECTED = 3  # a parameter or input outside its limits (command refused)
    RING_OVERRUN = 4  # the log lapped nReadIdx: samples would be lost
    OL_UNDERRUN = 5  # open-loop input not written in time
    ESTOP = 6  # emergency stop pressed
    IO_FAULT = 7  # an EtherCAT terminal left OP / sensor out of range
    BAD_COMMAND = 8  # command not allowed in this state, or unknown
    HOST_SAFE = 9  # benchctl set bHostSafe
    NOT_CONFIGURED = 10  # START before CONFIGURE


ERROR_TEXT = {
    Error.NONE: "no error",
    Error.WATCHDOG: "benchctl heartbeat stale: PLC watchdog forced the safe state",
    Error.SUPPLY_OVERPRESSURE: "supply pressure above the trip limit",
    Error.LIMIT_REJECTED: "parameter or input outside its limits",
    Error.RING_OVERRUN: "sample log overrun (benchctl did not read in time)",
    Error.OL_UNDERRUN: "open-loop input underrun (benchctl did not write in time)",
    Error.ESTOP: "emergency stop pressed",
    Error.IO_FAULT: "I/O fault (EtherCAT terminal or sensor)",
    Error.BAD_COMMAND: "command not allowed in this state",
    Error.HOST_SAFE: "safe state requested by benchctl",
    Error.NOT_CONFIGURED: "trial started before CONFIGURE",
}


def error_text(code: int) -> str:
    """Readable text of a PLC error code (``nError`` / ``nCommandResult``).

    Parameters
    ----------
    code : int
        An :class:`Error` value.

    Returns
    -------
    str
        ``"PLC error <code> <NAME>: <text>"``, or ``"PLC error <code> (unknown code)"``.
    """
    try:
        e = Error(code)
    except ValueError:
        return f"PLC error {code} (unknown code)"
    return f"PLC error {int(e)} {e.name}: {ERROR_TEXT[e]}"


# ---------------------------------------------------------------------------- limits and safe state
SUPPLY_MAX_BAR = 6.0  # set-point limit, gauge
SUPPLY_TRIP_BAR = 6.5  # measured supply above this (gauge) trips SUPPLY_OVERPRESSURE
U_MIN_V, U_MAX_V = 0.0, 10.0
WATCHDOG_MS_DEFAULT = 1000
WATCHDOG_MS_MIN, WATCHDOG_MS_MAX = 50, 5000

#: Safe outputs: both directional valves off, proportional valve closed (5 V), brake engaged.
SAFE_DIR, SAFE_U_PROP_V, SAFE_BRAKE = 0, 5.0, 1

#: Start modes (nStartMode): closed loop 0 random (vent, preset encoder to fPhi0Rad, prime), 1 previous;
#: open loop (nOlInitial) 0 primed, 1 vented, 2 continue.
START_RANDOM, START_PREVIOUS = 0, 1
OL_PRIMED, OL_VENTED, OL_CONTINUE = 0, 1, 2
#: Controller kinds (nCtrlKind, latched by CONFIGURE): the ``kind`` of the protocol's ``controller:`` section.
CTRL_PID, CTRL_BRAKE, CTRL_STATE_FEEDBACK = 0, 1, 2
CTRL_KIND = {"pid": CTRL_PID, "brake": CTRL_BRAKE, "state_feedback": CTRL_STATE_FEEDBACK}
#: Largest observer state (model + input-delay states) the state-feedback symbols hold.
SF_MAX_STATES = 8
CTRL_KIND_NAME = {v: k for k, v in CTRL_KIND.items()}
#: Reference modes (nRefMode): 0 absolute fPhiRefRad, 1 fMoveRad relative to the angle after priming.
REF_ABSOLUTE, REF_RELATIVE = 0, 1


# ---------------------------------------------------------------------------- symbol table
@dataclass(frozen=True)
class Sym:
    name: str  # without the GVL prefix
    iec: str  # IEC 61131-3 type
    direction: str  # "plc->host" (status, benchctl only reads) or "host->plc" (benchctl writes)
    unit: str
    doc: str
    default: float | int | str = 0

    @property
    def path(self) -> str:
        return f"{GVL}.{self.name}"


_R, _W = "plc->host", "host->plc"

SYMBOLS: tuple[Sym, ...] = (
    # identification and status
    Sym("nContractVersion", "UDINT", _R, "-", "contract version implemented by the PLC program", CONTRACT_VERSION),
    Sym("nState", "INT", _R, "-", "E_BenchState"),
    Sym("nError", "UDINT", _R, "-", "E_BenchError of the active fault (0: none)"),
    Sym("nPlcHeartbeat", "UDINT", _R, "cycles", "+1 every 1 ms PLC cycle"),
    Sym("nCommandAck", "UDINT", _R, "-", "nCommandSeq of the last command executed"),
    Sym("nCommandResult", "UDINT", _R, "-", "E_BenchError of that command (0: accepted)"),
    Sym(
        "nWriteIdx",
        "UDINT",
        _R,
        "samples",
        "samples logged since RESET_LOG; sample n is in aLog[(n/100) MOD 50].aVal[n MOD 100, *]",
    ),
    Sym("nTrialFirstSample", "UDINT", _R, "samples", "nWriteIdx when the current trial / sequence started logging"),
    Sym("fPrimingS", "LREAL", _R, "s", "duration of the last priming"),
    Sym("nOlReadIdx", "UDINT", _R, "samples", "open-loop input samples consumed"),
    Sym("nOutDir", "INT", _R, "-", "directional valve outputs: +1 A, -1 B, 0 both off"),
    Sym("fOutUProp", "LREAL", _R, "V", "proportional valve output"),
    Sym("bOutBrake", "BOOL", _R, "-", "brake output (TRUE engaged)"),
    Sym("bSafe", "BOOL", _R, "-", "outputs are in the safe state"),
    # heartbeat, watchdog, safe state, commands
    Sym("nHostHeartbeat", "UDINT", _W, "-", "benchctl increments it at least every 100 ms"),
    Sym("nWatchdogMs", "UDINT", _W, "ms", "watchdog timeout on nHostHeartbeat (clamped 50..5000)", WATCHDOG_MS_DEFAULT),
    Sym("bHostSafe", "BOOL", _W, "-", "TRUE: force the safe state now (state FAULT, nError HOST_SAFE)"),
    Sym("nCommand", "UDINT", _W, "-", "E_BenchCommand"),
    Sym("nCommandSeq", "UDINT", _W, "-", "a change executes nCommand once"),
    Sym("nReadIdx", "UDINT", _W, "samples", "benchctl has read every sample below this index"),
    # set-up (latched by CONFIGURE)
    Sym("fSupplyBar", "LREAL", _W, "bar gauge", "supply pressure of the run (0 < p <= 6)"),
    Sym(
        "sSetupJson",
        "STRING(2047)",
        _W,
        "-",
        "the run's BenchSetup as JSON (SI), kept with the PLC log; the emulator builds its plant from it",
        "",
    ),
    # PID (latched by CONFIGURE), benchctl.control.pid.PidConfig
    Sym("fPidKp", "LREAL", _W, "V/deg", "kp_V_per_deg"),
    Sym("fPidKi", "LREAL", _W, "V/(deg s)", "ki_V_per_deg_s"),
    Sym("fPidKd", "LREAL", _W, "V s/deg", "kd_V_s_per_deg"),
    Sym("fPidDFilterHz", "LREAL", _W, "Hz", "derivative_filter_hz", 50.0),
    Sym("fPidILimitV", "LREAL", _W, "V", "integral_limit_V", 1.0),
    Sym("fPidIZoneDeg", "LREAL", _W, "deg", "integral_zone_deg (integrator cleared while |error| >= this)", 1e9),
    Sym("fPidUOpenV", "LREAL", _W, "V", "u_open_V"),
    Sym("fPidUMaxV", "LREAL", _W, "V", "u_max_V", 10.0),
    Sym("fPidHystDeg", "LREAL", _W, "deg", "hysteresis_deg", 0.1),
    Sym("fPidDeadbandDeg", "LREAL", _W, "deg", "deadband_deg"),
    # controller selector (latched by CONFIGURE)
    Sym(
        "nCtrlKind",
        "INT",
        _W,
        "-",
        "closed-loop controller: 0 PID (FB_Pid), 1 brake (FB_Brake), 2 state feedback (FB_StateFeedback)",
        CTRL_PID,
    ),
    # brake controller (latched by CONFIGURE), benchctl.control.brake.BrakeConfig
    Sym("fBrkTolDeg", "LREAL", _W, "deg", "tolerance_deg", 0.5),
    Sym("fBrkUFastV", "LREAL", _W, "V", "u_fast_V", 5.3),
    Sym("fBrkUSlowV", "LREAL", _W, "V", "u_slow_V", 5.2),
    Sym("fBrkApproachDeg", "LREAL", _W, "deg", "approach_deg", 30.0),
    Sym("fBrkDelayS", "LREAL", _W, "s", "brake_delay_s", 0.015),
    Sym("fBrkDecelRadS2", "LREAL", _W, "rad/s^2", "brake_decel_rad_s2", 4.0e4),
    Sym("nBrkSpeedWinMs", "UDINT", _W, "ms", "speed_window_ms (1..100)", 5),
    Sym("fBrkStopMarginDeg", "LREAL", _W, "deg", "stop_margin_deg", 2.0),
    Sym("nBrkSettleMs", "UDINT", _W, "ms", "settle_ms", 30),
    Sym("fBrkUCreepV", "LREAL", _W, "V", "u_creep_V", 6.0),
    Sym("nBrkCatchMs", "UDINT", _W, "ms", "catch_ms"),
    Sym("nBrkAfterMs", "UDINT", _W, "ms", "brake_after_ms"),
    Sym("nBrkReapproachMs", "UDINT", _W, "ms", "reapproach_timeout_ms", 3000),
    Sym("bBrkLearnDelay", "BOOL", _W, "-", "learn_delay: time the brake at every stop from speed, predict with it"),
    Sym(
        "nBrkStallMs", "UDINT", _W, "ms", "stall_ms: approach without an encoder count this long opens further (0 off)"
    ),
    Sym("fBrkStallRampVps", "LREAL", _W, "V/s", "stall_ramp_V_per_s"),
    Sym(
        "nBrkStillMs", "UDINT", _W, "ms", "still_ms: judge a stop only after this long without an encoder count (0 off)"
    ),
    # state-feedback controller (latched by CONFIGURE), benchctl.control.state_feedback: designed on the
    # host (runtime_gains); N = nSfStates, entries beyond N are written as 0 and ignored
    Sym("nSfStates", "UDINT", _W, "-", "N, observer states (1..8)"),
    Sym("aSfA", "ARRAY [0..7,0..7] OF LREAL", _W, "-", "observer / model A (N x N, row i, column j at [i, j])"),
    Sym("aSfB", "ARRAY [0..7] OF LREAL", _W, "rad/V", "model B (N x 1)"),
    Sym("aSfC", "ARRAY [0..7] OF LREAL", _W, "-", "model C (1 x N), output angle [rad]"),
    Sym("aSfL", "ARRAY [0..7] OF LREAL", _W, "-", "Kalman gain L (N x 1)"),
    Sym("aSfK", "ARRAY [0..7] OF LREAL", _W, "V", "state gain K_x (1 x N)"),
    Sym("aSfNx", "ARRAY [0..7] OF LREAL", _W, "1/rad", "equilibrium state per unit angle n_x (N)"),
    Sym("fSfKi", "LREAL", _W, "V/(rad s)", "integral gain K_i"),
    Sym("fSfIZoneDeg", "LREAL", _W, "deg", "integral_zone_deg", 5.0),
    Sym("fSfILimitV", "LREAL", _W, "V", "integral_limit_V", 0.3),
    Sym("fSfUOpenV", "LREAL", _W, "V", "u_open_V"),
    Sym("fSfUMaxV", "LREAL", _W, "V", "u_max_V", 5.7),
    Sym("fSfHystDeg", "LREAL", _W, "deg", "hysteresis_deg", 0.1),
    Sym("fSfDeadbandDeg", "LREAL", _W, "deg", "deadband_deg", 0.3),
    # trial (read at START_TRIAL / START_OPEN_LOOP)
    Sym("nTrialIndex", "DINT", _W, "-", "trial / sequence index, logged in column 'trial'"),
    Sym("nTrialSamples", "UDINT", _W, "samples", "samples to log (timeout / 1 ms, or open-loop length)"),
    Sym("nStartMode", "INT", _W, "-", "closed loop: 0 random (vent, preset encoder, prime), 1 previous"),
    Sym("fPhi0Rad", "LREAL", _W, "rad", "encoder preset at a random start"),
    Sym("nRefMode", "INT", _W, "-", "0 absolute fPhiRefRad, 1 fMoveRad relative to the angle after priming"),
    Sym("fPhiRefRad", "LREAL", _W, "rad", "absolute set-point"),
    Sym("fMoveRad", "LREAL", _W, "rad", "relative move"),
    Sym("nDir0", "INT", _W, "-", "side energised while priming (+1 A, -1 B)", 1),
    Sym("nSeed", "UDINT", _W, "-", "trial seed (the PLC ignores it; the emulator seeds its sensor noise)"),
    Sym("nOlInitial", "INT", _W, "-", "open loop: 0 primed, 1 vented, 2 continue"),
    Sym("nOlLength", "UDINT", _W, "samples", "open-loop sequence length"),
    Sym("nOlInWriteIdx", "UDINT", _W, "samples", "open-loop input samples written to aOlIn so far"),
)
SYM = {s.name: s for s in SYMBOLS}

#: Read every poll, in one sum read.
STATUS_NAMES = (
    "nState",
    "nError",
    "nPlcHeartbeat",
    "nCommandAck",
    "nCommandResult",
    "nWriteIdx",
    "nTrialFirstSample",
    "fPrimingS",
    "nOlReadIdx",
    "nOutDir",
    "fOutUProp",
    "bOutBrake",
    "bSafe",
)


#: BrakeConfig field -> contract symbol (benchctl.control.brake.BrakeConfig).
BRAKE_FIELDS = {
    "tolerance_deg": "fBrkTolDeg",
    "u_fast_V": "fBrkUFastV",
    "u_slow_V": "fBrkUSlowV",
    "approach_deg": "fBrkApproachDeg",
    "brake_delay_s": "fBrkDelayS",
    "brake_decel_rad_s2": "fBrkDecelRadS2",
    "speed_window_ms": "nBrkSpeedWinMs",
    "stop_margin_deg": "fBrkStopMarginDeg",
    "settle_ms": "nBrkSettleMs",
    "u_creep_V": "fBrkUCreepV",
    "catch_ms": "nBrkCatchMs",
    "brake_after_ms": "nBrkAfterMs",
    "reapproach_timeout_ms": "nBrkReapproachMs",
    "learn_delay": "bBrkLearnDelay",
    "stall_ms": "nBrkStallMs",
    "stall_ramp_V_per_s": "fBrkStallRampVps",
    "still_ms": "nBrkStillMs",
}
#: PidConfig field -> contract symbol (benchctl.control.pid.PidConfig).
PID_FIELDS = {
    "kp_V_per_deg": "fPidKp",
    "ki_V_per_deg_s": "fPidKi",
    "kd_V_s_per_deg": "fPidKd",
    "derivative_filter_hz": "fPidDFilterHz",
    "integral_limit_V": "fPidILimitV",
    "integral_zone_deg": "fPidIZoneDeg",
    "u_open_V": "fPidUOpenV",
    "u_max_V": "fPidUMaxV",
    "hysteresis_deg": "fPidHystDeg",
    "deadband_deg": "fPidDeadbandDeg",
}
#: StateFeedbackConfig run-time field -> contract symbol (benchctl.control.state_feedback).
SF_FIELDS = {
    "integral_zone_deg": "fSfIZoneDeg",
    "integral_limit_V": "fSfILimitV",
    "u_open_V": "fSfUOpenV",
    "u_max_V": "fSfUMaxV",
    "hysteresis_deg": "fSfHystDeg",
    "deadband_deg": "fSfDeadbandDeg",
}
#: StateFeedbackConfig fields used only by the host-side design; they reach the PLC as the matrices.
SF_DESIGN_FIELDS = (
    "model_file",
    "design",
    "q_angle",
    "q_speed",
    "q_integral",
    "r_input",
    "poles_hz",
    "process_noise",
    "input_delay_ms",
)
#: Matrix symbol -> key of benchctl.control.state_feedback.runtime_gains (flattened row-major).
SF_MATRICES = {"aSfA": "A", "aSfB": "B", "aSfC": "C", "aSfL": "L", "aSfK": "K", "aSfNx": "nx"}


def array_shape(iec: str) -> tuple[int, ...] | None:
    """``(8, 8)`` for ``ARRAY [0..7,0..7] OF LREAL``; None for a scalar type.

    Parameters
    ----------
    iec : str
        An IEC 61131-3 type as in :data:`SYMBOLS` (``"LREAL"``, ``"STRING(2047)"``,
        ``"ARRAY [0..7] OF LREAL"``...).

    Returns
    -------
    tuple of int or None
        The length of each dimension (``upper - lower + 1``), or None for a type that is not an ARRAY
        (a STRING included).
    """
    if not iec.startswith("ARRAY"):
        return None
    dims = iec[iec.index("[") + 1 : iec.index("]")].split(",")
    return tuple(int(d.split("..")[1]) - int(d.split("..")[0]) + 1 for d in dims)
