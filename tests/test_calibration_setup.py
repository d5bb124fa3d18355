"""The set-up travels with a measured record: declared at import, validated like a protocol's bench
section, stored in the manifest, used by calibration and shown with its source; a record without one is
refused (a default Prony brake assumed for a shaft that had none is a wrong model)."""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

from benchctl.cli import app

runner = CliRunner()


def _csv(tmp_path, n=4000, dt=1e-3):
    t = np.arange(n) * dt
    phi = np.floor(np.cumsum(np.sin(t) * 0.01) / (2 * np.pi / 2000)) * (2 * np.pi / 2000)
    p = tmp_path / "rec.csv"
    p.write_text(
        "t,phi,torque_drive\n"
        + "\n".join(f"{a:.6f},{b:.6f},{c:.6g}" for a, b, c in zip(t, phi, 0.01 * np.sin(3 * t)))
        + "\n"
    )
    return p


def _manifest(tmp_path):
    (d,) = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
    return json.loads((d / "manifest.json").read_text())


def test_setup_file_is_validated_and_stored_with_its_source(tmp_path):
    s = tmp_path / "setup.yaml"
    s.write_text("bench:\n  prony_brake: {static_mNm: 73200, kinetic_mNm: 53700}\n")
    res = runner.invoke(app, ["import", str(_csv(tmp_path)), "--setup", str(s), "--out", str(tmp_path / "runs")])
    assert res.exit_code == 0, res.output
    proto = _manifest(tmp_path)["protocol"]
    # ten thousand times the thesis brake: a declared set-up of another machine, not a protocol bound
    assert proto["bench"]["prony_brake"]["static_mNm"] == 73200
    assert proto["setup_source"] == str(s)


def test_a_shaft_without_the_brake_is_expressible_on_the_command_line(tmp_path):
    res = runner.invoke(
        app, ["import", str(_csv(tmp_path)), "--set", "bench.prony_brake=null", "--out", str(tmp_path / "runs")]
    )
    assert res.exit_code == 0, res.output
    proto = _manifest(tmp_path)["protocol"]
    assert proto["bench"]["prony_brake"] is None and proto["bench"]["nps_load"] is None
    assert "--set bench.prony_brake=null" in proto["setup_source"]


def test_a_wrong_setup_is_reported_at_its_line_and_nothing_is_imported(tmp_path):
    s = tmp_path / "setup.yaml"
    s.write_text("bench:\n  prony_brake: {static_mNm: 7.3, kinetic_mNm: 9.0}\n  tubez: {}\n")
    res = runner.invoke(app, ["import", str(_csv(tmp_path)), "--setup", str(s), "--out", str(tmp_path / "runs")])
    assert res.exit_code == 2
    assert f"{s}:2:" in res.output and "cannot exceed its break-away" in res.output
    assert f"{s}:3:3: unknown key 'tubez'" in res.output
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_the_brake_must_be_declared_not_assumed(tmp_path):
    s = tmp_path / "setup.yaml"
    s.write_text("bench:\n  supply_bar: 4.0\n")
    res = runner.invoke(app, ["import", str(_csv(tmp_path)), "--setup", str(s), "--out", str(tmp_path / "runs")])
    assert res.exit_code == 2 and "prony_brake" in res.output and "null for no brake" in res.output


def test_a_measured_setup_declares_no_simulator_effects(tmp_path):
    res = runner.invoke(
        app,
        [
            "import",
            str(_csv(tmp_path)),
            "--set",
            "bench.prony_brake=null",
            "--set",
            "bench.effects.torque_ripple.amplitude_Nm=0.002",
            "--out",
            str(tmp_path / "runs"),
        ],
    )
    assert res.exit_code == 2 and "declares no simulator effects" in res.output


def test_calibrate_refuses_an_import_without_setup_and_says_how_to_declare_it(tmp_path):
    res = runner.invoke(app, ["import", str(_csv(tmp_path)), "--out", str(tmp_path / "runs")])
    assert res.exit_code == 0 and "no set-up declared" in res.output
    res = runner.invoke(app, ["calibrate", "latest", "--runs", str(tmp_path / "runs")])
    assert res.exit_code == 2
    assert "--setup SETUP.yaml" in res.output and "prony_brake=null" in res.output


def test_the_protocol_a_record_was_run_with_declares_its_set_up(tmp_path):
    # the protocol file a run used carries the bench section the set-up needs; its other sections
    # (controller, trials, ...) say nothing about the shaft and are not read
    from pathlib import Path

    import yaml

    proto = Path(__file__).resolve().parents[1] / "protocols" / "positioning_5m.yaml"
    res = runner.invoke(app, ["import", str(_csv(tmp_path)), "--setup", str(proto), "--out", str(tmp_path / "runs")])
    assert res.exit_code == 0, res.output
    bench = _manifest(tmp_path)["protocol"]["bench"]
    declared = yaml.safe_load(proto.read_text())["bench"]
    assert bench["prony_brake"]["static_mNm"] == declared["prony_brake"]["static_mNm"]
    assert bench["supply_bar"] == declared["supply_bar"]


def test_no_brake_may_be_written_none_as_well_as_null(tmp_path):
    for i, word in enumerate(("none", "None", "no", "null")):
        s = tmp_path / f"setup{i}.yaml"
        s.write_text(f"bench:\n  prony_brake: {word}\n")
        out = tmp_path / f"runs{i}"
        res = runner.invoke(app, ["import", str(_csv(tmp_path)), "--setup", str(s), "--out", str(out)])
        assert res.exit_code == 0, (word, res.output)
        (d,) = [p for p in out.iterdir() if p.is_dir()]
        assert json.loads((d / "manifest.json").read_text())["protocol"]["bench"]["prony_brake"] is None
