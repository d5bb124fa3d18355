"""benchctl calibrate on a run folder: JSON contract, files, report section, bad data → exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from analysis.calibration import CalibrationDataError, synth
from analysis.calibration.data import prepare
from benchctl.cli import app
from benchctl.recording import Recorder
from benchctl.recording.runfolder import write_manifest

ROOT = Path(__file__).resolve().parents[1]


def _write_run(tmp_path, run, name="run1"):
    d = tmp_path / name
    d.mkdir()
    write_manifest(d, run.manifest | {"run_id": name})
    df = run.samples
    with Recorder(d / "run.mcap") as rec:
        for tr, g in df.groupby("trial"):
            rec.write_samples(int(tr), {k: g[k].to_numpy() for k in g.columns if k != "trial"})
    return d


def test_cli_json_files_and_report(tmp_path):
    d = _write_run(tmp_path, synth.mechanics_run({"torque_offset": {}}, seed=4, duration_s=20))
    res = CliRunner().invoke(app, ["calibrate", str(d), "--format", "json", "--effects", "torque_offset,torque_ripple"])
    assert res.exit_code == 0, res.output
    r = json.loads(res.stdout)
    for k in ("nominal", "diagnosis", "added", "final", "improvement_pct", "formulation"):
        assert k in r
    assert set(r["nominal"]["validation_error"]) == {"rms", "fit_pct"}
    assert r["added"] == ["torque_offset"]
    assert [c["effect"] for c in r["diagnosis"]] == ["torque_offset", "torque_ripple"]
    assert {"effect", "params", "validation_error", "score"} <= set(r["diagnosis"][0])
    assert (d / "calibration.json").is_file()
    assert (d / "calibration" / "residuals_nominal.png").is_file()
    assert (d / "calibration" / "candidates.csv").is_file()
    from analysis.report import render

    md = render([d], "md")
    assert "### Calibration" in md and "torque_offset" in md


def _bad(run, msg):
    with pytest.raises(CalibrationDataError, match=msg):
        prepare(run)


def test_bad_data_is_refused_with_a_reason(tmp_path):
    base = synth.mechanics_run({}, seed=5, duration_s=8)
    # a mechanics record's missing angles and pauses are put on a grid (analysis.calibration.gaps); the
    # full bench's commands are replayed cycle by cycle, so there a hole is refused
    r = synth.mechanics_run({}, seed=5, duration_s=8)
    r.samples.loc[100:120, "phi"] = np.nan
    notes = " ".join(prepare(r).notes)
    assert "21 sample(s) with a non-finite angle" in notes and "cut into segments at 1 longer gap" in notes
    r = synth.mechanics_run({}, seed=5, duration_s=8)
    r.samples = r.samples.drop(index=range(2000, 2300))
    assert [len(g) for g in prepare(r).trials] == [2000, 5700]
    r = synth.bench_run({}, seed=5, n_trials=3, trial_s=1.5)
    r.samples.loc[100:120, "p_a"] = np.nan
    _bad(r, "NaN")
    r = synth.bench_run({}, seed=5, n_trials=3, trial_s=1.5)
    r.samples = r.samples.drop(index=range(200, 230))
    _bad(r, "gap")
    r = synth.mechanics_run({}, seed=5, duration_s=8)
    r.samples = r.samples.iloc[::10].reset_index(drop=True)
    _bad(r, "sampled at 100 Hz")  # below the slowest rate that resolves a break-away, not "gaps"
    r = synth.mechanics_run({}, seed=5, duration_s=8)
    r.samples = r.samples.iloc[::2].reset_index(drop=True)
    assert prepare(r).dt_s == pytest.approx(2e-3)  # a uniform 500 Hz mechanics record is taken as it is
    r = synth.mechanics_run({}, seed=5, duration_s=8)
    r.samples["torque_drive"] = np.clip(r.samples["torque_drive"], -0.005, 0.005)
    _bad(r, "clipped")
    r = synth.mechanics_run({}, seed=5, duration_s=8)
    r.samples["torque_drive"] *= 0.05
    r.samples["phi"] = r.samples["phi"].iloc[0]
    _bad(r, "excitation")
    r = synth.mechanics_run({}, seed=5, duration_s=2)
    _bad(r, "at least 3 s")
    r = synth.mechanics_run({}, seed=5, duration_s=8)
    r.samples = r.samples.drop(columns=["torque_drive", "p_a"])
    r.samples["dir"] = 1.0
    _bad(r, "missing signal")
    d = _write_run(tmp_path, base)
    res = CliRunner().invoke(app, ["calibrate", str(d), "--effects", "warp_drive"])
    assert res.exit_code == 2 and "unknown effect" in res.output


def test_a_record_without_a_declared_set_up_is_refused_never_given_a_default_brake():
    # the Prony brake's friction is part of eq. (3.15): a default assumed for a shaft that had no brake
    # made the nominal model 147 deg off and a ripple "73 % better"
    r = synth.mechanics_run({}, seed=6, duration_s=8)
    r.manifest = {"protocol": {"experiment": "imported", "name": "x"}}
    with pytest.raises(CalibrationDataError, match="--setup SETUP.yaml"):
        prepare(r)


def test_a_run_whose_trials_ran_at_set_ups_of_their_own_is_refused():
    # torque_speed sets the supply and the Prony brake per run: one bench model does not fit them all,
    # and the plan, rebuilt from the protocol in the manifest, says which trial ran at which
    from benchctl.protocol import load_protocol

    run = synth.mechanics_run({}, seed=5, duration_s=8)
    run.manifest = {"protocol": load_protocol(ROOT / "protocols" / "torque_speed.yaml").data}
    _bad(run, "set-up of their own")
    run.manifest = {"protocol": load_protocol(ROOT / "protocols" / "positioning_0.7m.yaml").data}
    p = prepare(run)
    assert p.kind == "mechanics"
    # closed-loop trials each meet the brake at its own friction: the mechanics model has one level, and
    # the note says f takes up the scatter (full-bench data get a level per trial)
    assert any("own Prony brake friction (8% 1σ" in n and "takes up" in n for n in p.notes)
    run.manifest = {"protocol": load_protocol(ROOT / "protocols" / "identification_0.7m.yaml").data}
    assert not any("Prony brake friction" in n for n in prepare(run).notes)
