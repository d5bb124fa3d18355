"""The rig backend against the emulated PLC over real ADS on 127.0.0.1.

Each test starts ``benchctl emulate-plc`` in a subprocess on a free loopback
port (``--record`` keeps what benchctl wrote and every safe-state change) and
runs ``benchctl run ... --backend rig`` against it with a short protocol.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

pytest.importorskip("pyads")

ROOT = Path(__file__).resolve().parents[1]
from emulator_fixture import BENCHCTL, _free_port

PROTOCOL = str(ROOT / "protocols" / "positioning_5m.yaml")


#: ADS timeout of the runs [s]: short, so that the link-loss tests end quickly
ADS_TIMEOUT_S = 1.0
#: ADS timeout of the runs that must complete [s]: a loaded CI machine can hold the emulator's reply back
#: for more than a second (a run aborted with ADS error 1861 while four test processes shared two cores)
ADS_TIMEOUT_COMPLETE_S = 10.0


def _argv(emu, tmp_path, count=2, timeout_s=1.0, extra=(), ads_timeout_s=ADS_TIMEOUT_S):
    return BENCHCTL + [
        "run",
        PROTOCOL,
        "--backend",
        "rig",
        "-q",
        "--out",
        str(tmp_path / "runs"),
        "--set",
        f"trials.count={count}",
        "--set",
        f"trials.timeout_s={timeout_s}",
        "--set",
        f"positioning.within_s={timeout_s}",
        "--set",
        f"rig.timeout_s={ads_timeout_s}",
        *extra,
    ]


def _env(emu):
    return {**os.environ, "BENCHCTL_RIG_TCP_PORT": str(emu.port), "PYTHONUNBUFFERED": "1"}


def _run(emu, tmp_path, **kw):
    return subprocess.run(
        _argv(emu, tmp_path, **kw), cwd=ROOT, env=_env(emu), capture_output=True, text=True, timeout=90
    )


def _run_dir(tmp_path) -> Path:
    (d,) = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
    return d


def _manifest(tmp_path) -> dict:
    return json.loads((_run_dir(tmp_path) / "manifest.json").read_text())


def _events(tmp_path) -> list[dict]:
    from analysis.runs import load_run

    ev = load_run(_run_dir(tmp_path)).events
    return [{"kind": k, **(d or {})} for k, d in zip(ev["kind"], ev["detail"])]


def _assert_aborted(r, tmp_path, min_samples=1, max_samples=None):
    assert r.returncode == 3, r.stdout + r.stderr
    m = _manifest(tmp_path)
    assert m["status"] == "aborted", r.stderr
    assert m["samples"] >= min_samples, r.stderr
    if max_samples is not None:
        assert m["samples"] < max_samples, r.stderr
    return m


# ------------------------------------------------------------------------- end to end
def test_end_to_end_run_over_ads(emulator, tmp_path):
    emu = emulator("--fast")
    r = _run(emu, tmp_path, count=2, timeout_s=1.0, ads_timeout_s=ADS_TIMEOUT_COMPLETE_S)
    assert r.returncode in (0, 1), r.stdout + r.stderr  # the run completed (acceptance is the protocol's business)
    m = _manifest(tmp_path)
    assert m["status"] == "complete" and m["backend"] == "rig" and m["samples"] == 2000
    d = _run_dir(tmp_path)
    assert (d / "run.mcap").exists() and (d / "results.json").exists() and (d / "trials.csv").exists()
    # the protocol's controller parameters went over ADS, then CONFIGURE, two trials, STOP
    from benchctl.protocol import load_protocol

    pid = load_protocol(ROOT / "protocols/positioning_5m.yaml").model.controller
    assert emu.writes("fPidKp") == [pid.kp_V_per_deg] and emu.writes("fPidKd") == [pid.kd_V_s_per_deg]
    cmds = [e["command"] for e in emu.events() if e["kind"] == "command"]
    assert cmds.count("START_TRIAL") == 2 and "CONFIGURE" in cmds and cmds[-1] == "STOP"
    stats = [e for e in _events(tmp_path) if e["kind"] == "rig_stats"]
    assert stats and stats[-1]["samples"] == 2000
    assert not emu.safe_states()


def test_wrong_ams_port_is_a_clear_fault(emulator, tmp_path):
    emu = emulator("--fast")
    r = _run(emu, tmp_path, extra=("--set", "rig.port=852"))
    assert r.returncode == 3
    assert "852" in r.stderr and "PLC" in r.stderr


# ------------------------------------------------------------------------- faults
# Each fault fires once benchctl has acknowledged reading 0.5 s of log (nReadIdx >= 500), so
# every one of those 500 samples is in benchctl's hands and must be in the run folder.
def test_emulator_killed_mid_run(emulator, tmp_path):
    emu = emulator("--fast", "--fault", "kill@0.5")
    r = _run(emu, tmp_path, count=2, timeout_s=1.0)
    _assert_aborted(r, tmp_path, min_samples=500, max_samples=2000)
    assert "ADS link lost" in r.stderr
    (safe,) = [e for e in _events(tmp_path) if e["kind"] == "safe_state"]
    assert safe["written"] is False  # nobody left to write to: the PLC watchdog's job


def test_link_frozen(emulator, tmp_path):
    emu = emulator("--fast", "--fault", "freeze=2.5@0.5")
    r = _run(emu, tmp_path, count=2, timeout_s=1.0)
    _assert_aborted(r, tmp_path, min_samples=500, max_samples=2000)
    assert "ADS link lost" in r.stderr
    time.sleep(0.5)
    causes = [e["cause"] for e in emu.safe_states()]
    assert causes[0] == "WATCHDOG"  # the PLC went safe on its own while the link was frozen
    assert True in emu.writes("bHostSafe")  # and benchctl's safe-state write got through once it thawed


def test_plc_error_code(emulator, tmp_path):
    emu = emulator("--fast", "--fault", "error=7@0.5")
    r = _run(emu, tmp_path, count=2, timeout_s=1.0)
    _assert_aborted(r, tmp_path, min_samples=500, max_samples=2000)
    assert "IO_FAULT" in r.stderr
    assert True in emu.writes("bHostSafe")
    assert emu.safe_states()[0]["outputs"] == {"dir": 0, "u_prop": 5.0, "brake": 1}


def test_stale_plc_heartbeat(emulator, tmp_path):
    emu = emulator("--fast", "--fault", "stale@0.5")
    r = _run(emu, tmp_path, count=2, timeout_s=1.0)
    _assert_aborted(r, tmp_path, min_samples=500, max_samples=2000)
    assert "heartbeat stale" in r.stderr
    assert True in emu.writes("bHostSafe")


def test_plc_leaves_run(emulator, tmp_path):
    emu = emulator("--fast", "--fault", "stop@0.5")
    r = _run(emu, tmp_path, count=2, timeout_s=1.0)
    _assert_aborted(r, tmp_path, min_samples=500, max_samples=2000)
    assert "left RUN" in r.stderr
    assert True in emu.writes("bHostSafe")


def _start_and_wait(emu, tmp_path):
    p = subprocess.Popen(
        _argv(emu, tmp_path, count=1, timeout_s=4.0),
        cwd=ROOT,
        env=_env(emu),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t_end = time.monotonic() + 30
    while not any(e["kind"] == "command" and e["command"] == "START_TRIAL" for e in emu.events()):
        assert time.monotonic() < t_end and p.poll() is None, "the run did not start a trial"
        time.sleep(0.05)
    time.sleep(0.8)
    return p


def test_ctrl_c_writes_the_safe_state(emulator, tmp_path):
    emu = emulator("--speed", "1")
    p = _start_and_wait(emu, tmp_path)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 3, out + err
    m = _manifest(tmp_path)
    assert m["status"] == "aborted" and m["samples"] > 0 and "interrupted" in m["reason"]
    assert True in emu.writes("bHostSafe")


def test_watchdog_when_benchctl_dies(emulator, tmp_path):
    emu = emulator("--speed", "1")
    p = _start_and_wait(emu, tmp_path)
    p.kill()  # SIGKILL: benchctl cannot write anything any more
    p.wait(10)
    time.sleep(2.0)  # > nWatchdogMs (1000 ms)
    (safe,) = emu.safe_states()
    assert safe["cause"] == "WATCHDOG" and safe["outputs"] == {"dir": 0, "u_prop": 5.0, "brake": 1}
    assert True not in emu.writes("bHostSafe")


# ------------------------------------------------------------------------- no PLC needed
def test_unattended_run_refuses_operator_steps():
    from benchctl.backends import BackendFault
    from benchctl.backends.rig import RigBackend
    from benchctl.plan import OperatorStep, Plan
    from benchctl.protocol.common import BenchConfig

    bk = RigBackend(tcp_port=_free_port())
    step = OperatorStep("turn the shaft by hand to the mark")
    plan = Plan("torque_angle", BenchConfig(supply_bar=4.0).to_setup(), (step,))
    with pytest.raises(BackendFault, match="needs a person at the rig"):
        bk.check_plan(plan, unattended=True)
    with pytest.raises(BackendFault, match="needs a person at the rig"):
        bk.operator(step, sink=None, unattended=True)

    from fakes import ListSink

    sink = ListSink()
    events = sink.events
    asked = []
    bk = RigBackend(tcp_port=_free_port(), confirm=lambda msg: asked.append(msg) or True)
    bk.operator(step, sink, unattended=False)
    assert asked == [step.message]
    assert events[-1][0] == "operator_step" and events[-1][1]["confirmed_by"] == "operator"


def test_limits_refused_before_anything_moves():
    import numpy as np

    from benchctl.backends import BackendFault
    from benchctl.backends.rig import RigBackend, check_pid, ol_matrix
    from benchctl.plan import BenchSetup

    with pytest.raises(BackendFault, match="supply"):
        RigBackend(tcp_port=_free_port()).configure(
            BenchSetup(
                p_supply_pa=8e5 + 101325.0,
                tube_a_m=1,
                tube_b_m=1,
                tube_exhaust_m=1,
                tube_inner_diameter_m=0.0025,
                prony_static_Nm=0.007,
                prony_kinetic_Nm=0.005,
            )
        )
    with pytest.raises(BackendFault, match="u_prop"):
        ol_matrix({"u_prop": np.array([5.0, 11.0])})
    with pytest.raises(BackendFault):
        check_pid({"kind": "pid", "kp_V_per_deg": 0.5, "u_max_V": 12.0})


def test_settings_precedence(monkeypatch):
    from benchctl.backends.rig import settings

    monkeypatch.setenv("BENCHCTL_RIG_PORT", "852")
    monkeypatch.setenv("BENCHCTL_RIG_TCP_PORT", "49000")
    s = settings({}, None)
    assert (s["ip"], s["port"], s["tcp_port"]) == ("127.0.0.1", 852, 49000)
    s = settings({"port": 853}, {"port": 851, "ip": "127.0.0.1"})
    assert s["port"] == 853
    assert settings({}, {"port": 851})["port"] == 851
