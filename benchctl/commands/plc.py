"""``benchctl emulate-plc``: the bench PLC's ADS contract on loopback, backed by the simulator."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from benchctl.exitcodes import ExitCode
from benchctl.commands.common import app, err


@app.command("emulate-plc")
def emulate_plc(
    port: int = typer.Option(48898, "--port", help="TCP port to serve ADS on (127.0.0.1 only; standard ADS: 48898)"),
    ams_port: int = typer.Option(851, "--ams-port", help="AMS port of the emulated PLC runtime (rig.port)"),
    speed: float = typer.Option(1.0, "--speed", help="pace of the 1 kHz PLC cycle relative to real time"),
    fast: bool = typer.Option(False, "--fast", help="as fast as the simulator runs, with back-pressure on the log"),
    record: Optional[str] = typer.Option(
        None, "--record", help="append every control write and safe-state change here (JSON lines)"
    ),
    fault: List[str] = typer.Option(
        [],
        "--fault",
        help="testing: inject KIND[=ARG] once the host has read SECONDS of bench log "
        "(kill, freeze=S, error=CODE, stale, stop)",
    ),
    exit_with_parent: bool = typer.Option(
        False,
        "--exit-with-parent",
        help="end when the process that started it ends, even by SIGKILL (for test harnesses and scripts)",
    ),
):
    """Serve the PLC contract (docs/plc-contract.md) over ADS on 127.0.0.1, backed by the simulator (Ctrl-C stops)."""
    from benchctl.backends.plc_emulator import PlcEmulator, parse_fault

    if exit_with_parent:
        import os
        import signal

        from benchctl.backends.lifeline import exit_with_parent as _exit_with_parent

        _exit_with_parent(os.getppid(), signal.SIGTERM)

    if not 1 <= port <= 65535:
        err.print(f"--port {port}: must be 1-65535", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    if not 1 <= ams_port <= 65535:
        err.print(f"--ams-port {ams_port}: must be 1-65535", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    if record is not None:
        from benchctl.commands.common import check_out_file

        check_out_file(Path(record), "--record")
    if not fast and speed <= 0:
        err.print(f"--speed {speed}: must be > 0 (or use --fast)", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    try:
        faults = [parse_fault(f) for f in fault]
    except ValueError as e:
        err.print(f"--fault: {e}", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    try:
        emu = PlcEmulator(port=port, ams_port=ams_port, speed=0.0 if fast else speed, record=record, faults=faults)
    except OSError as e:
        err.print(f"cannot serve on 127.0.0.1:{port}: {e}", markup=False)
        raise typer.Exit(ExitCode.BAD_INPUT)
    pace = "as fast as possible" if fast else f"{speed:g}x real time"
    err.print(f"emulated PLC on 127.0.0.1:{port} (AMS port {ams_port}), {pace}; Ctrl-C stops", markup=False)
    try:
        emu.serve_forever()
    except KeyboardInterrupt:
        pass
