"""Trials fanned out over executors give identical samples, trial by trial; Ctrl-C aborts cleanly."""

from __future__ import annotations

import numpy as np
import pytest

from benchctl import experiments
from benchctl.backends.executors import make_executor, resolve_kind
from benchctl.backends.sim import SimBackend
from benchctl.protocol import load_protocol


def _plan(n=3, timeout=1.0):
    m = load_protocol(
        "protocols/positioning_0.7m.yaml",
        [f"trials.count={n}", f"trials.timeout_s={timeout}", f"positioning.within_s={timeout}"],
    ).model
    return experiments.get(m.experiment).plan(m), m


class _Collect:
    def __init__(self):
        self.chunks = {}

    def samples(self, trial, samples, t_offset_s):
        self.chunks.setdefault(trial, []).append({k: np.asarray(v).copy() for k, v in samples.items()})

    def event(self, *a, **k):
        pass

    def per_trial(self):
        return {i: {k: np.concatenate([c[k] for c in cs]) for k in cs[0]} for i, cs in self.chunks.items()}


def _run(plan, **kw):
    bk = SimBackend(**kw)
    bk.configure(plan.setup)
    sink = _Collect()
    bk.run_closed_loop(plan.steps[0], sink, lambda dt: None)
    return sink.per_trial()


def _assert_same(a, b):
    assert sorted(a) == sorted(b)
    for i in a:
        assert sorted(a[i]) == sorted(b[i])
        for k in a[i]:
            np.testing.assert_array_equal(a[i][k], b[i][k], err_msg=f"trial {i} signal {k}")


@pytest.fixture(scope="module")
def reference():
    plan, _ = _plan()
    # one process, every trial in one batch
    return plan, _run(plan, workers=1, batch_size=3)


def test_local_batching_and_workers_identical(reference):
    plan, ref = reference
    _assert_same(ref, _run(plan, workers=1, batch_size=1))  # batch composition does not matter
    _assert_same(ref, _run(plan, workers=2, batch_size=1))  # two local processes


def test_local_workers_hand_samples_over_through_files_that_are_then_deleted(reference, tmp_path, monkeypatch):
    import benchctl.backends.sim as bs

    made = []

    def spill_directory():
        d = tmp_path / f"spill{len(made)}"
        d.mkdir()
        made.append(d)
        return str(d)

    seen = []
    unspill = bs.unspill

    def watching_unspill(res):
        seen.append(isinstance(res, bs.SpilledChunks) and __import__("os").path.exists(res.path))
        return unspill(res)

    monkeypatch.setattr(bs, "spill_directory", spill_directory)
    monkeypatch.setattr(bs, "unspill", watching_unspill)
    plan, ref = reference
    _assert_same(ref, _run(plan, workers=2, batch_size=1))
    assert len(made) == 1 and seen and all(seen)  # every batch came through a file ...
    assert not made[0].exists()  # ... and nothing is left behind


def test_a_worker_whose_file_does_not_fit_returns_its_samples_through_the_pipe(reference, tmp_path, monkeypatch):
    import benchctl.backends.sim as bs

    monkeypatch.setattr(bs, "spill_directory", lambda: str(tmp_path / "gone"))  # mkstemp fails there
    plan, ref = reference
    _assert_same(ref, _run(plan, workers=2, batch_size=1))


def test_dask_localcluster_identical(reference, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    plan, ref = reference
    _assert_same(ref, _run(plan, workers=2, batch_size=2, executor="dask"))


def test_executor_selection(monkeypatch):
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    assert resolve_kind(None) == "local"
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:8786")
    assert resolve_kind(None) == "dask"
    assert resolve_kind("local") == "local"
    with pytest.raises(ValueError):
        make_executor("mpi")


def test_interrupt_leaves_run_aborted_and_readable(tmp_path, monkeypatch):
    from analysis.runs import load_run
    from benchctl.recording import read_manifest
    from benchctl.runner import execute

    plan, m = _plan(n=4)
    calls = []

    def progress(dt):
        calls.append(dt)
        if len(calls) == 1:
            raise KeyboardInterrupt

    import benchctl.backends.sim as bs

    spill = tmp_path / "spill"
    monkeypatch.setattr(bs, "spill_directory", lambda: (spill.mkdir(), str(spill))[1])
    out = execute(
        plan,
        protocol=m.model_dump(mode="json"),
        protocol_path=None,
        backend=SimBackend(workers=2, batch_size=1),
        runs_root=tmp_path / "runs",
        progress=progress,
    )
    assert out.status == "aborted"
    assert not spill.exists()  # the batches still in flight leave no files
    assert read_manifest(out.run_dir)["status"] == "aborted"
    run = load_run(out.run_dir)
    assert len(run.samples) > 0


def test_automatic_batches_keep_every_worker_busy_and_are_bounded():
    from benchctl.backends.sim import MAX_BATCH, auto_batch_size

    assert auto_batch_size(1000, 1) == MAX_BATCH
    assert auto_batch_size(7, 1) == 7
    for n, w in ((1000, 2), (50, 2), (9, 4), (1, 2)):
        b = auto_batch_size(n, w)
        assert 1 <= b <= MAX_BATCH
        assert -(-n // b) >= min(n, w)  # no worker idle while there are trials for it
    assert -(-1000 // auto_batch_size(1000, 2)) >= 4  # a large campaign: two batches per worker at least


def test_trials_encoded_by_workers_record_the_same_samples_and_events_as_one_process(tmp_path):
    """Workers that encode and compress their trials themselves (the recorder's encoder) leave the same
    run.mcap contents as the in-process recorder: the samples bit for bit, the same events."""
    from analysis.runs import load_run
    from benchctl.runner import execute

    plan, m = _plan(n=3)
    runs = {}
    for name, bk in (("one", SimBackend(workers=1)), ("pool", SimBackend(workers=2, batch_size=1))):
        out = execute(
            plan, protocol=m.model_dump(mode="json"), protocol_path=None, backend=bk, runs_root=tmp_path / name
        )
        assert out.status == "complete"
        runs[name] = load_run(out.run_dir)
    import pandas as pd

    pd.testing.assert_frame_equal(runs["one"].samples, runs["pool"].samples)
    assert len(runs["one"].samples) == 3 * 1000
    key = lambda ev: sorted(zip(ev.kind, ev.trial.fillna(-1), ev.t))  # noqa: E731
    assert key(runs["one"].events) == key(runs["pool"].events)


def test_a_run_that_cannot_open_its_recording_ends_failed_not_running(tmp_path, monkeypatch):
    """A full disk or a read-only folder at the first write: the manifest says failed and why."""
    import benchctl.runner as runner
    from benchctl.recording import read_manifest

    def no_space(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(runner, "Recorder", no_space)
    plan, m = _plan(n=2)
    out = runner.execute(
        plan, protocol=m.model_dump(mode="json"), protocol_path=None, backend=SimBackend(workers=1), runs_root=tmp_path
    )
    assert out.status == "failed" and "No space left" in out.reason
    man = read_manifest(out.run_dir)
    assert man["status"] == "failed" and "No space left" in man["reason"]
