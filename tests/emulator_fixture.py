"""The PLC emulator as a test fixture: ``benchctl emulate-plc`` on a free loopback port."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHCTL = [sys.executable, "-c", "from benchctl.cli import main; main()"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Emulator:
    def __init__(self, tmp: Path, *args: str):
        self.port = _free_port()
        self.record = tmp / f"emu-{self.port}.jsonl"
        self.proc = subprocess.Popen(
            BENCHCTL
            + ["emulate-plc", "--port", str(self.port), "--record", str(self.record), "--exit-with-parent", *args],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end:
            if self.record.exists() and '"start"' in self.record.read_text():
                return
            if self.proc.poll() is not None:
                raise RuntimeError(f"emulator exited: {self.proc.stderr.read().decode()}")
            time.sleep(0.05)
        raise RuntimeError("emulator did not start")

    def events(self) -> list[dict]:
        return [json.loads(line) for line in self.record.read_text().splitlines() if line.strip()]

    def writes(self, name: str) -> list:
        return [e["value"] for e in self.events() if e["kind"] == "write" and e["name"] == name]

    def safe_states(self) -> list[dict]:
        return [e for e in self.events() if e["kind"] == "safe_state"]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def emulator(tmp_path):
    started = []

    def start(*args):
        e = Emulator(tmp_path, *args)
        started.append(e)
        return e

    yield start
    for e in started:
        e.stop()
