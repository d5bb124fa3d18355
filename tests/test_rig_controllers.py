"""Controllers other than the PID on the rig path: the brake and state-feedback controllers over real ADS.

The emulated PLC (``benchctl emulate-plc``) runs the controller class selected by the
``nCtrlKind`` benchctl wrote, built from the parameters read back over ADS; the run
must give the same trajectories as the simulator backend for the same plan.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyads")

ROOT = Path(__file__).resolve().parents[1]
from emulator_fixture import BENCHCTL

BRAKE = str(ROOT / "protocols" / "positioning_5m_brake.yaml")
# the emulated PLC's plant is the nominal bench: it has no trial seed to draw the simulator's
# trial-to-trial brake scatter from (a real rig brings its own), so both runs go without it
SHORT = (
    "--set",
    "trials.count=2",
    "--set",
    "trials.timeout_s=1.5",
    "--set",
    "positioning.within_s=1.5",
    "--set",
    "bench.prony_brake.trial_scatter_rel=0",
)


def _run(backend: str, out: Path, env=None):
    argv = BENCHCTL + ["run", BRAKE, "--backend", backend, "-q", "--out", str(out), *SHORT]
    return subprocess.run(
        argv, cwd=ROOT, env={**os.environ, **(env or {})}, capture_output=True, text=True, timeout=120
    )


def _run_dir(out: Path) -> Path:
    (d,) = [p for p in out.iterdir() if p.is_dir()]
    return d


def test_brake_controller_on_the_rig_matches_the_simulator(emulator, tmp_path):
    from analysis.runs import load_run
    from benchctl.backends import plc_contract as K
    from benchctl.protocol import load_protocol

    emu = emulator("--fast")
    r = _run("rig", tmp_path / "rig", env={"BENCHCTL_RIG_TCP_PORT": str(emu.port), "PYTHONUNBUFFERED": "1"})
    assert r.returncode in (0, 1), r.stdout + r.stderr  # completed (the verdict is the protocol's business)
    m = json.loads((_run_dir(tmp_path / "rig") / "manifest.json").read_text())
    assert m["status"] == "complete" and m["backend"] == "rig" and m["samples"] == 3000

    # the kind selector and every BrakeConfig parameter went over ADS, then CONFIGURE
    cfg = load_protocol(BRAKE).model.controller
    assert emu.writes("nCtrlKind") == [K.CTRL_BRAKE]
    for field, sym in K.BRAKE_FIELDS.items():
        assert emu.writes(sym) == [getattr(cfg, field)], sym
    (conf,) = [e for e in emu.events() if e["kind"] == "configured"]
    assert conf["controller"] == "brake" and conf["params"] == cfg.model_dump()
    assert not [e for e in emu.events() if e["kind"] == "safe_state"]

    rig = load_run(_run_dir(tmp_path / "rig")).samples
    assert rig["brake"].max() == 1.0  # the brake was engaged at some point

    # same plan on the simulator backend: identical controller trajectories
    r = _run("sim", tmp_path / "sim")
    assert r.returncode in (0, 1), r.stdout + r.stderr
    sim = load_run(_run_dir(tmp_path / "sim")).samples
    assert len(sim) == len(rig) == 3000
    for col in ("trial", "t", "phi", "dir", "u_prop", "brake"):
        np.testing.assert_array_equal(rig[col].to_numpy(float), sim[col].to_numpy(float), err_msg=col)


LEARN = str(ROOT / "protocols" / "robustness_5m.yaml")  # its own controller: the brake controller with learning


def test_learning_brake_controller_on_the_rig_matches_the_simulator(emulator, tmp_path):
    """The learning brake controller (brake delay timed at the coarse stop, exhaust opened further
    through a 0.4 V valve dead band that shuts its 5.3 V approach) gives the simulator backend's
    trajectory over ADS, its learning parameters written as contract symbols."""
    from analysis.runs import load_run
    from benchctl.backends import plc_contract as K
    from benchctl.protocol import load_protocol

    short = (
        "--set",
        "trials.count=1",
        "--set",
        "trials.timeout_s=2",
        "--set",
        "positioning.within_s=2",
        "--set",
        "bench.prony_brake.trial_scatter_rel=0",
        "--set",
        "bench.effects={valve_deadband: {}}",
    )

    def run(backend, out, env=None):
        argv = BENCHCTL + ["run", LEARN, "--backend", backend, "-q", "--out", str(out), *short]
        return subprocess.run(
            argv, cwd=ROOT, env={**os.environ, **(env or {})}, capture_output=True, text=True, timeout=120
        )

    emu = emulator("--fast")
    r = run("rig", tmp_path / "rig", env={"BENCHCTL_RIG_TCP_PORT": str(emu.port), "PYTHONUNBUFFERED": "1"})
    assert r.returncode in (0, 1), r.stdout + r.stderr
    m = json.loads((_run_dir(tmp_path / "rig") / "manifest.json").read_text())
    assert m["status"] == "complete" and m["samples"] == 2000
    cfg = load_protocol(LEARN).model.controller
    assert cfg.learn_delay and cfg.stall_ms > 0
    for field, sym in K.BRAKE_FIELDS.items():
        assert emu.writes(sym) == [getattr(cfg, field)], sym
    rig = load_run(_run_dir(tmp_path / "rig")).samples
    r = run("sim", tmp_path / "sim")
    assert r.returncode in (0, 1), r.stdout + r.stderr
    sim = load_run(_run_dir(tmp_path / "sim")).samples
    assert len(sim) == len(rig) == 2000
    for col in ("trial", "t", "phi", "dir", "u_prop", "brake"):
        np.testing.assert_array_equal(rig[col].to_numpy(float), sim[col].to_numpy(float), err_msg=col)
    # the dead band shut the planned 5.3 V: the approach opened further before the shaft moved
    assert rig["u_prop"].max() > 5.4 + 0.01 and rig["brake"].max() == 1.0


def test_controller_kinds_the_plc_implements():
    from benchctl.backends import BackendFault
    from benchctl.backends import plc_contract as K
    from benchctl.backends.rig import check_controller, controller_symbols

    cfg = check_controller({"kind": "brake", "tolerance_deg": 0.5, "speed_window_ms": 7})
    sym = controller_symbols(cfg)
    assert sym["nCtrlKind"] == K.CTRL_BRAKE and sym["nBrkSpeedWinMs"] == 7 and isinstance(sym["nBrkSpeedWinMs"], int)
    assert set(sym) == {"nCtrlKind", *K.BRAKE_FIELDS.values()}
    # every value has the Python type of its IEC symbol: a BOOL is written as a bool, not as 1.0
    iec_type = {"BOOL": bool, "UDINT": int, "DINT": int, "INT": int, "REAL": float, "LREAL": float}
    for name, value in sym.items():
        assert type(value) is iec_type[K.SYM[name].iec], (name, K.SYM[name].iec, value)
    learning = controller_symbols(check_controller({"kind": "brake", "learn_delay": True}))
    assert learning["bBrkLearnDelay"] is True
    assert controller_symbols(check_controller({"kind": "pid", "kp_V_per_deg": 0.5}))["nCtrlKind"] == K.CTRL_PID
    with pytest.raises(BackendFault, match="not 'lqg'"):
        check_controller({"kind": "lqg"})
    with pytest.raises(BackendFault, match="limits"):
        check_controller({"kind": "brake", "u_slow_V": 6.0, "u_fast_V": 5.5})


def _sf_protocol(tmp_path: Path) -> tuple[str, str]:
    """The 0.7 m positioning protocol with a state-feedback controller designed from a synthetic model."""
    import yaml

    from benchctl.models.io import save_model
    from benchctl.models.polynomial import PolyModel

    f = tmp_path / "model.json"
    a = 0.98  # angle = integral of a first-order speed response, ~600 rad/s per V (Ts = 2 ms)
    save_model(f, PolyModel("arx", (2, 1, 1), 0.002, A=[1, -(1 + a), a], B=[0, 600 * (1 - a) * 0.002]))
    doc = yaml.safe_load((ROOT / "protocols" / "positioning_0.7m.yaml").read_text())
    doc["controller"] = {"kind": "state_feedback", "model_file": str(f), "q_angle": 30.0}
    p = tmp_path / "positioning_sf.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return str(p), str(f)


def test_state_feedback_on_the_rig_matches_the_simulator(emulator, tmp_path):
    from analysis.runs import load_run
    from benchctl.backends import plc_contract as K
    from benchctl.control.state_feedback import runtime_gains
    from benchctl.protocol import load_protocol

    proto, _ = _sf_protocol(tmp_path)
    emu = emulator("--fast")

    def run(backend, out, env=None):
        argv = BENCHCTL + ["run", proto, "--backend", backend, "-q", "--out", str(out), *SHORT]
        return subprocess.run(
            argv, cwd=ROOT, env={**os.environ, **(env or {})}, capture_output=True, text=True, timeout=120
        )

    r = run("rig", tmp_path / "rig", env={"BENCHCTL_RIG_TCP_PORT": str(emu.port), "PYTHONUNBUFFERED": "1"})
    assert r.returncode in (0, 1), r.stdout + r.stderr
    m = json.loads((_run_dir(tmp_path / "rig") / "manifest.json").read_text())
    assert m["status"] == "complete" and m["backend"] == "rig" and m["samples"] == 3000

    # the kind, the run-time scalars and the host-designed matrices went over ADS, then CONFIGURE
    cfg = load_protocol(proto).model.controller
    g = runtime_gains(cfg)
    N = g["A"].shape[0]
    assert emu.writes("nCtrlKind") == [K.CTRL_STATE_FEEDBACK] and emu.writes("nSfStates") == [N]
    for field, sym in K.SF_FIELDS.items():
        assert emu.writes(sym) == [getattr(cfg, field)], sym
    assert emu.writes("fSfKi") == [g["Ki"]]
    (a,) = emu.writes("aSfA")
    np.testing.assert_array_equal(np.reshape(a, (K.SF_MAX_STATES, K.SF_MAX_STATES))[:N, :N], g["A"])
    for sym, key in K.SF_MATRICES.items():
        if key != "A":
            (v,) = emu.writes(sym)
            np.testing.assert_array_equal(np.asarray(v)[:N], np.ravel(g[key]), err_msg=sym)
            assert not np.any(np.asarray(v)[N:]), sym
    (conf,) = [e for e in emu.events() if e["kind"] == "configured"]
    assert conf["controller"] == "state_feedback"
    assert not [e for e in emu.events() if e["kind"] == "safe_state"]

    rig = load_run(_run_dir(tmp_path / "rig")).samples
    r = run("sim", tmp_path / "sim")
    assert r.returncode in (0, 1), r.stdout + r.stderr
    sim = load_run(_run_dir(tmp_path / "sim")).samples
    assert len(sim) == len(rig) == 3000
    for col in ("trial", "t", "phi", "dir", "brake"):
        np.testing.assert_array_equal(rig[col].to_numpy(float), sim[col].to_numpy(float), err_msg=col)
    # the simulator steps both trials in one matrix product, the PLC one: the command agrees to
    # rounding (~1e-13 V), never enough to change a valve side or an encoder count above
    np.testing.assert_allclose(rig["u_prop"].to_numpy(float), sim["u_prop"].to_numpy(float), rtol=0, atol=1e-9)


def test_state_feedback_symbols(tmp_path):
    from benchctl.backends import BackendFault
    from benchctl.backends import plc_contract as K
    from benchctl.backends.rig import check_controller, controller_symbols

    _, f = _sf_protocol(tmp_path)
    sym = controller_symbols(check_controller({"kind": "state_feedback", "model_file": f, "deadband_deg": 0.2}))
    assert sym["nCtrlKind"] == K.CTRL_STATE_FEEDBACK and sym["fSfDeadbandDeg"] == 0.2
    assert set(sym) == {"nCtrlKind", "nSfStates", "fSfKi", *K.SF_FIELDS.values(), *K.SF_MATRICES}
    assert len(sym["aSfA"]) == K.SF_MAX_STATES**2 and len(sym["aSfB"]) == K.SF_MAX_STATES
    with pytest.raises(BackendFault, match="at most 8"):  # 2 model states + 10 delay states
        check_controller({"kind": "state_feedback", "model_file": f, "input_delay_ms": 10})


IDENT = str(ROOT / "protocols" / "identification_5m.yaml")
#: a short open-loop sequence: start-up, 1 s settle, one 2 s chirp, one short PRBS period
IDENT_SHORT = (
    "--set",
    "operating_point.settle_s=1.0",
    "--set",
    "chirp.f0_hz=1.0",
    "--set",
    "chirp.duration_s=2.0",
    "--set",
    "chirp.rest_s=0.5",
    "--set",
    "chirp.repeats=1",
    "--set",
    "chirp.discard=0",
    "--set",
    "prbs.n_bits=5",
    "--set",
    "prbs.periods=1",
    "--set",
    "prbs.discard=0",
    "--set",
    "prbs.settle_s=0.5",
)


def test_open_loop_sequence_with_a_transport_delay_on_the_rig_matches_the_simulator(emulator, tmp_path):
    """The transport_delay effect belongs to the bench, not to who sends the commands: an open-loop
    sequence over ADS sees its valve commands act as late as on the simulator backend, sample for sample."""
    from analysis.runs import load_run

    sets = (*IDENT_SHORT, "--set", "bench.effects.transport_delay.delay_s=0.01")
    emu = emulator("--fast")
    out = {}
    for backend in ("rig", "sim"):
        argv = BENCHCTL + ["run", IDENT, "--backend", backend, "-q", "--out", str(tmp_path / backend), *sets]
        env = {**os.environ, "BENCHCTL_RIG_TCP_PORT": str(emu.port), "PYTHONUNBUFFERED": "1"}
        r = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode in (0, 1), r.stdout + r.stderr
        out[backend] = load_run(_run_dir(tmp_path / backend)).samples
    rig, sim = out["rig"], out["sim"]
    assert len(rig) == len(sim) > 0
    for col in ("t", "phi", "dir", "u_prop", "brake"):
        np.testing.assert_array_equal(rig[col].to_numpy(float), sim[col].to_numpy(float), err_msg=col)
    # the pressures agree within the sensors' noise, which the emulated PLC draws from its own stream
    from benchctl.sim.sensors import SensorParams

    six_sigma_pa = 6.0 * np.sqrt(2.0) * SensorParams().pressure_noise_pa
    for col in ("p_a", "p_b", "p_exhaust"):
        assert np.max(np.abs(rig[col].to_numpy(float) - sim[col].to_numpy(float))) < six_sigma_pa, col
