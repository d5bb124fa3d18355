"""Recorder (MCAP writer), run folders/manifests and the tolerant reader."""

from __future__ import annotations

import json
import math
import os
import re
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.runs import (
    RunNotFound,
    list_runs,
    load_run,
    read_events,
    read_samples,
    resolve_run,
    write_results,
    write_trials_csv,
)
from benchctl import __version__
from benchctl.recording import (
    MANIFEST_NAME,
    MCAP_NAME,
    Recorder,
    finish_manifest,
    new_run_dir,
    read_manifest,
    start_manifest,
    write_manifest,
)
from benchctl.signals import BENCH_SIGNALS, EVENT_TOPIC, STATE_TOPIC


def _trial_samples(n: int, seed: int, names=BENCH_SIGNALS) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    out = {"t": np.arange(n) * 1e-3}
    for name in names:
        out[name] = rng.standard_normal(n) * (1e5 if name.startswith("p_") else 1.0)
    return out


def _record(path: Path, trials: dict[int, dict], events=()) -> None:
    with Recorder(path, metadata={"run_id": "x", "protocol": "step"}) as rec:
        for trial, samples in trials.items():
            rec.write_samples(trial, samples, t_offset_s=trial * 10.0)
        for ev in events:
            rec.write_event(**ev)


# ---------------------------------------------------------------- round trip
def test_round_trip_samples_and_events(tmp_path):
    p = tmp_path / MCAP_NAME
    s0 = _trial_samples(500, 0)
    s1 = _trial_samples(300, 1)
    _record(
        p,
        {0: s0, 1: s1},
        events=[
            dict(kind="trial_start", t=0.0, trial=0, setpoint_rad=1.5),
            dict(kind="fault", t=0.25, trial=1, message="brake", values=np.array([1.0, 2.0])),
            dict(kind="sequence_end", t=3.0),
        ],
    )
    df = read_samples(p)
    assert list(df.columns[:2]) == ["trial", "t"]
    assert set(BENCH_SIGNALS) <= set(df.columns)
    assert len(df) == 800
    assert df["trial"].dtype == np.int64
    for trial, s in ((0, s0), (1, s1)):
        sub = df[df.trial == trial]
        for k, v in s.items():
            np.testing.assert_array_equal(sub[k].to_numpy(), v)  # lossless
    ev = read_events(p)
    assert list(ev.columns) == ["trial", "t", "kind", "detail"]
    assert ev.kind.tolist() == ["trial_start", "fault", "sequence_end"]
    assert ev.trial.iloc[0] == 0 and pd.isna(ev.trial.iloc[2])
    assert ev.detail.iloc[1] == {"message": "brake", "values": [1.0, 2.0]}
    assert ev.detail.iloc[0] == {"setpoint_rad": 1.5}


def test_finished_file_is_standard_mcap_with_ros2_cdr_samples_any_reader_decodes(tmp_path):
    """The file is what a user's tools read: the mcap reader's summary, the ROS 2 decoder for the samples."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    p = tmp_path / MCAP_NAME
    s = _trial_samples(50, 0)
    _record(p, {2: s}, events=[dict(kind="k", t=0.01, trial=2)])
    with open(p, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 51
        assert summary.statistics.channel_message_counts == {
            c.id: (50 if c.topic == STATE_TOPIC else 1) for c in summary.channels.values()
        }
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {STATE_TOPIC, EVENT_TOPIC}
        schema = summary.schemas[topics[STATE_TOPIC].schema_id]
        assert schema.encoding == "ros2msg" and topics[STATE_TOPIC].message_encoding == "cdr"
        assert b"float64 phi" in schema.data and b"int32 trial" in schema.data
        assert summary.schemas[topics[EVENT_TOPIC].schema_id].encoding == "jsonschema"
        assert topics[EVENT_TOPIC].message_encoding == "json"
        decoded = list(reader.iter_decoded_messages(topics=[STATE_TOPIC]))
        ev = list(reader.iter_messages(topics=[EVENT_TOPIC]))
    assert len(decoded) == 50
    first = decoded[0].decoded_message
    assert first.trial == 2 and first.t == 0.0
    np.testing.assert_array_equal([d.decoded_message.phi for d in decoded], s["phi"])
    np.testing.assert_array_equal([d.decoded_message.p_a for d in decoded], s["p_a"])
    assert json.loads(ev[0][2].data)["kind"] == "k"
    # log_time = recording start + t_offset + t
    lt = [d.message.log_time for d in decoded]
    assert lt[1] - lt[0] == 1_000_000
    run = load_run(tmp_path)
    assert not run.recovered
    start_ns = int(run.mcap_metadata["start_time_ns"])
    assert lt[0] == start_ns + 20_000_000_000
    assert run.mcap_metadata["run_id"] == "x" and run.mcap_metadata["protocol"] == "step"


def test_extra_signal_names_and_two_signal_sets(tmp_path):
    p = tmp_path / MCAP_NAME
    a = {"t": np.arange(10) * 1e-3, "phi": np.linspace(0, 1, 10), "u_prop": np.full(10, 5.0)}
    b = {"t": np.arange(5) * 1e-3, "phi": np.ones(5), "my_col [x]": np.arange(5.0), 'we"ird,na:me}': np.arange(5.0) * 2}
    with Recorder(p) as rec:
        rec.write_samples(0, a)
        rec.write_samples(1, b)
        rec.write_samples(2, {k: a[k] for k in ("u_prop", "t", "phi")})  # same set, other order
    df = read_samples(p)
    assert len(df) == 25
    assert {"my_col [x]", 'we"ird,na:me}', "u_prop", "phi"} <= set(df.columns)
    d1 = df[df.trial == 1]
    np.testing.assert_array_equal(d1["my_col [x]"].to_numpy(), np.arange(5.0))
    np.testing.assert_array_equal(d1['we"ird,na:me}'].to_numpy(), np.arange(5.0) * 2)
    assert d1["u_prop"].isna().all()
    assert df[df.trial == 0]["my_col [x]"].isna().all()
    np.testing.assert_array_equal(df[df.trial == 2]["u_prop"].to_numpy(), a["u_prop"])
    from mcap.reader import make_reader

    with open(p, "rb") as f:
        chans = [c for c in make_reader(f).get_summary().channels.values() if c.topic == STATE_TOPIC]
    assert len(chans) == 2  # one channel per signal set, same topic


def test_non_finite_values_are_stored_as_they_are(tmp_path):
    """A sensor that is not fitted reads NaN, an overflow inf: the binary message keeps both."""
    p = tmp_path / MCAP_NAME
    s = _trial_samples(100, 3)
    s["phi"][[3, 50]] = np.nan
    s["torque"][7] = np.inf
    with Recorder(p) as rec:
        rec.write_samples(0, s)
        with pytest.raises(ValueError):
            rec.write_samples(0, {"t": [0.0, np.nan], "phi": [1.0, 2.0]})
        with pytest.raises(ValueError):
            rec.write_samples(0, {"t": [0.0, 1.0], "phi": [1.0]})
    df = read_samples(p)
    assert len(df) == 100
    for k, v in s.items():
        np.testing.assert_array_equal(df[k].to_numpy(), v)


def test_runs_recorded_as_json_still_read():
    """tests/data/json_run.mcap was written by the JSON-encoding recorder (one JSON object per sample,
    a non-finite value left out of its message): it reads into the same frame as ever."""
    data = Path(__file__).parent / "data" / "json_run.mcap"
    df = read_samples(data)
    s0, s1 = _trial_samples(300, 0), _trial_samples(200, 1)
    s1["phi"][5] = np.nan
    assert list(df.columns) == ["trial", "t", *BENCH_SIGNALS]
    assert df["trial"].dtype == np.int64 and all(df[k].dtype == np.float64 for k in df.columns[1:])
    assert df.trial.tolist() == [0] * 300 + [1] * 200
    for trial, s in ((0, s0), (1, s1)):
        sub = df[df.trial == trial]
        for k, v in s.items():
            np.testing.assert_array_equal(sub[k].to_numpy(), v)
    ev = read_events(data)
    assert ev.kind.tolist() == ["run_start", "trial_end"] and ev.detail.iloc[1] == {"note": "x"}


def test_binary_and_json_recordings_of_the_same_samples_read_into_the_same_frame(tmp_path):
    data = Path(__file__).parent / "data" / "json_run.mcap"
    s0, s1 = _trial_samples(300, 0), _trial_samples(200, 1)
    s1["phi"][5] = np.nan
    _record(tmp_path / MCAP_NAME, {0: s0, 1: s1})
    pd.testing.assert_frame_equal(read_samples(tmp_path / MCAP_NAME), read_samples(data))


def test_samples_sorted_by_trial_then_t(tmp_path):
    p = tmp_path / MCAP_NAME
    with Recorder(p) as rec:
        rec.write_samples(3, {"t": [0.0, 0.001], "phi": [3.0, 3.1]})
        rec.write_samples(1, {"t": [0.001, 0.0], "phi": [1.1, 1.0]})
    df = read_samples(p)
    assert df.trial.tolist() == [1, 1, 3, 3]
    assert df.phi.tolist() == [1.0, 1.1, 3.0, 3.1]


def test_close_is_idempotent_and_write_after_close_fails(tmp_path):
    rec = Recorder(tmp_path / MCAP_NAME)
    rec.write_samples(0, {"t": [0.0], "phi": [1.0]})
    rec.close()
    rec.finish()
    with pytest.raises(ValueError):
        rec.write_samples(0, {"t": [0.0], "phi": [1.0]})
    assert not load_run(tmp_path).recovered


# ---------------------------------------------------------------- truncation
def test_truncated_file_is_read_up_to_the_cut(tmp_path):
    p = tmp_path / "full.mcap"
    # small chunks so that cuts fall between and inside many chunks
    with Recorder(p, chunk_size=4096) as rec:
        for trial in range(4):
            rec.write_samples(trial, _trial_samples(400, trial))
        rec.write_event("end", t=1.0)
    data = p.read_bytes()
    full = read_samples(p)
    assert len(full) == 1600
    prev = -1
    for frac in (0.0, 0.001, 0.1, 0.33, 0.5, 0.77, 0.9, 0.97, 0.999):
        cut = int(len(data) * frac)
        q = tmp_path / f"cut{cut}.mcap"
        q.write_bytes(data[:cut])
        df = read_samples(q)
        run_dir = tmp_path / f"run{cut}"
        run_dir.mkdir()
        (run_dir / MCAP_NAME).write_bytes(data[:cut])
        assert load_run(run_dir).recovered
        # every sample read is an exact prefix of what was written
        assert len(df) >= prev
        prev = len(df)
        if len(df):
            pd.testing.assert_frame_equal(df, full.iloc[: len(df)].reset_index(drop=True))
    assert prev > 1000  # most of the file survives a cut near the end
    # garbage after a valid prefix (torn write) is also tolerated
    q = tmp_path / "garbage.mcap"
    q.write_bytes(data[: len(data) // 2] + os.urandom(5000))
    df = read_samples(q)
    assert 0 < len(df) < 1600


def test_not_an_mcap_file(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"hello world, not mcap")
    with pytest.raises(ValueError):
        read_samples(p)


# ---------------------------------------------------------------- run folders
def test_run_id_format(tmp_path):
    d = new_run_dir(tmp_path / "runs", "step response/v2", now=datetime(2024, 5, 1, 13, 2, 3))
    assert d.parent == tmp_path / "runs" and d.is_dir() and (d / "figures").is_dir()
    assert re.fullmatch(r"20240501-130203-step-response-v2-[0-9a-f]{6}", d.name), d.name
    d2 = new_run_dir(tmp_path / "runs", "step response/v2", now=datetime(2024, 5, 1, 13, 2, 3))
    assert d2 != d
    d3 = new_run_dir(tmp_path / "runs", "friction_id")
    assert re.fullmatch(r"\d{8}-\d{6}-friction_id-[0-9a-f]{6}", d3.name)


def test_manifest_lifecycle(tmp_path):
    d = new_run_dir(tmp_path, "step")
    m = start_manifest(
        d,
        protocol={"name": "step", "trials": {"count": 3}},
        protocol_path=str(tmp_path / "step.yaml"),
        backend="sim",
        seed=7,
        argv=["benchctl", "run", "step.yaml"],
    )
    assert m["status"] == "running" and m["end_time"] is None
    assert m["run_id"] == d.name and m["benchctl_version"] == __version__
    assert m["seed"] == 7 and m["backend"] == "sim" and m["protocol"]["trials"]["count"] == 3
    assert "git_commit" in m and (m["git_commit"] is None or re.fullmatch(r"[0-9a-f]{40}", m["git_commit"]))
    assert m["host"] and m["python"]
    assert datetime.fromisoformat(m["start_time"]).utcoffset().total_seconds() == 0
    assert read_manifest(d) == m
    with pytest.raises(ValueError):
        finish_manifest(d, "done")
    with pytest.raises(ValueError):
        finish_manifest(d, "running")
    assert read_manifest(d)["status"] == "running"
    m2 = finish_manifest(d, "aborted", reason="interrupted by Ctrl-C")
    assert m2["status"] == "aborted" and m2["reason"] == "interrupted by Ctrl-C"
    assert datetime.fromisoformat(m2["end_time"]) >= datetime.fromisoformat(m2["start_time"])
    assert read_manifest(d) == m2
    assert finish_manifest(d, "complete")["status"] == "complete"


def test_git_commit_none_outside_repo(tmp_path):
    from benchctl.recording import git_commit

    assert git_commit(tmp_path) is None
    assert git_commit(tmp_path / "does" / "not" / "exist.yaml") is None


def test_manifest_write_is_atomic(tmp_path, monkeypatch):
    write_manifest(tmp_path, {"status": "running", "x": 1})
    import benchctl.recording.runfolder as rf

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(rf.os, "replace", boom)
    with pytest.raises(OSError):
        write_manifest(tmp_path, {"status": "complete", "x": 2})
    monkeypatch.undo()
    assert read_manifest(tmp_path) == {"status": "running", "x": 1}  # old one intact
    assert [p.name for p in tmp_path.iterdir()] == [MANIFEST_NAME]  # no temp file left
    write_manifest(tmp_path, {"v": float("nan"), "a": np.float64(2.5), "n": np.arange(2)})
    assert read_manifest(tmp_path) == {"v": None, "a": 2.5, "n": [0, 1]}


# ---------------------------------------------------------------- resolve_run
def _make_runs(root: Path) -> list[Path]:
    out = []
    for i, (stamp, name) in enumerate(
        [("20240101-100000", "step"), ("20240301-100000", "friction"), ("20240201-100000", "step")]
    ):
        d = new_run_dir(root, name, now=datetime.strptime(stamp, "%Y%m%d-%H%M%S"))
        start_manifest(d, protocol={}, protocol_path=None, backend="sim", seed=i, argv=None)
        out.append(d)
    return out


def test_list_and_resolve_run(tmp_path):
    root = tmp_path / "runs"
    a, b, c = _make_runs(root)
    (root / "not-a-run").mkdir()
    assert list_runs(root) == [a, c, b]
    assert resolve_run("latest", root) == b
    assert resolve_run(a.name, root) == a
    assert resolve_run(str(c), root) == c
    assert resolve_run(c, root) == c
    (c / MCAP_NAME).write_bytes(b"")
    assert resolve_run(c / MCAP_NAME, root) == c
    assert resolve_run("20240301", root) == b  # unique prefix
    with pytest.raises(RunNotFound, match="ambiguous"):
        resolve_run("2024", root)
    with pytest.raises(RunNotFound) as ei:
        resolve_run("nope", root)
    assert a.name in str(ei.value) and b.name in str(ei.value)
    with pytest.raises(RunNotFound):
        resolve_run("latest", tmp_path / "empty")
    assert list_runs(tmp_path / "missing") == []


def test_load_run_and_outputs(tmp_path):
    d = new_run_dir(tmp_path, "step")
    start_manifest(d, protocol={"name": "step"}, protocol_path=None, backend="sim", seed=1, argv=None)
    _record(d / MCAP_NAME, {0: _trial_samples(20, 0)}, events=[dict(kind="x", t=0.0, trial=0)])
    finish_manifest(d, "complete")
    run = load_run(resolve_run("latest", tmp_path))
    assert run.path == d and run.manifest["status"] == "complete"
    assert len(run.samples) == 20 and len(run.events) == 1 and not run.recovered
    write_results(d, {"b": float("nan"), "a": {"tolerance_deg": np.float64(0.5), "ok": np.bool_(True)}})
    res = json.loads((d / "results.json").read_text())
    assert res == {"a": {"ok": True, "tolerance_deg": 0.5}, "b": None}
    write_trials_csv(d, [{"trial": 0, "rise_time_s": 0.1}, {"trial": 1, "rise_time_s": math.nan, "note": "x"}])
    csv = pd.read_csv(d / "trials.csv")
    assert list(csv.columns) == ["trial", "rise_time_s", "note"]
    assert csv.rise_time_s.iloc[0] == 0.1 and np.isnan(csv.rise_time_s.iloc[1])


def test_trials_csv_writes_numpy_floats_as_numbers(tmp_path):
    """Analysis rows hold numpy scalars; numpy 2's repr of a float64 names its type, a CSV cell must not."""
    write_trials_csv(tmp_path, [{"trial": np.int64(0), "final_error_deg": np.float64(0.125)}])
    text = (tmp_path / "trials.csv").read_text()
    assert "np." not in text
    assert pd.read_csv(tmp_path / "trials.csv").final_error_deg.iloc[0] == 0.125


def test_idle_recorder_flushes_in_background(tmp_path):
    import time

    p = tmp_path / MCAP_NAME
    rec = Recorder(p, flush_interval_s=0.2)
    try:
        rec.write_samples(0, {"t": np.arange(50) * 1e-3, "phi": np.arange(50.0)})
        rec.write_event("hello", t=0.05, trial=0)
        time.sleep(0.8)  # no further writes: the background thread must flush
        assert len(read_samples(p)) == 50  # readable while still open
        assert read_events(p).kind.tolist() == ["hello"]
    finally:
        rec.close()
    assert not load_run(tmp_path).recovered
