"""The live view: a Foxglove WebSocket client on loopback subscribes to what the recorder writes and
receives it with the recorded schema — samples written in-process and chunks a worker encoded alike."""

from __future__ import annotations

import asyncio
import json
import struct

import numpy as np
import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from benchctl.recording import Recorder  # noqa: E402
from benchctl.recording.cdr import StateLayout  # noqa: E402
from benchctl.recording.live import LiveServer  # noqa: E402
from benchctl.signals import EVENT_TOPIC, STATE_TOPIC  # noqa: E402

NAMES = ("phi", "u_prop", "p_a")


def _samples(n, k0=0):
    t = (k0 + np.arange(n)) * 1e-3
    return {"t": t, "phi": np.sin(t), "u_prop": np.full(n, 5.0), "p_a": 4e5 + t}


async def _client(url, ready: asyncio.Event, want: int):
    """Subscribe to every advertised channel; collect (topic, payload) of ``want`` messages."""
    got, channels = [], {}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]) as ws:
        sub = 0
        while len(got) < want:
            msg = await asyncio.wait_for(ws.recv(), 20)
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "advertise":
                    subs = []
                    for ch in m["channels"]:
                        sub += 1
                        channels[sub] = ch
                        subs.append({"id": sub, "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    if {c["topic"] for c in channels.values()} >= {STATE_TOPIC, EVENT_TOPIC}:
                        ready.set()
                continue
            if msg[0] == 0x01:  # message data: subscription id, log time, payload
                sid, log_time = struct.unpack_from("<IQ", msg, 1)
                got.append((channels[sid], log_time, bytes(msg[13:])))
    return got


def test_a_client_subscribes_and_receives_samples_and_events_in_the_recorded_schema(tmp_path):
    server = LiveServer(port=0)
    try:
        rec = Recorder(tmp_path / "run.mcap", live=server)

        async def main():
            ready = asyncio.Event()
            client = asyncio.create_task(_client(server.url, ready, 200))
            with rec:
                rec.write_samples(
                    0, {"t": [0.0], "phi": [0.0], "u_prop": [5.0], "p_a": [4e5]}
                )  # advertises the channel
                await asyncio.wait_for(ready.wait(), 20)
                await asyncio.sleep(0.3)  # the subscription reaches the server
                rec.write_event("trial_start", 0.0, 1)
                rec.write_samples(1, _samples(100))
                enc = rec.state_encoder(NAMES)  # as a worker process would
                stream = enc.stream(2)
                stream.add(10.0, _samples(99))
                rec.write_chunks(stream.finish(), 99)
                return await client

        got = asyncio.run(main())
    finally:
        server.close()
    states = [(ch, lt, p) for ch, lt, p in got if ch["topic"] == STATE_TOPIC]
    events = [(ch, lt, p) for ch, lt, p in got if ch["topic"] == EVENT_TOPIC]
    assert len(states) == 199 and len(events) == 1
    ch = states[0][0]
    assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg" and "float64 phi" in ch["schema"]
    assert json.loads(events[0][2])["kind"] == "trial_start"
    dtype = StateLayout(NAMES).payload_dtype
    rows = np.frombuffer(b"".join(p for _, _, p in states), dtype=dtype)
    assert rows["trial"].tolist() == [1] * 100 + [2] * 99
    s1, s2 = _samples(100), _samples(99)
    np.testing.assert_array_equal(rows["phi"], np.concatenate([s1["phi"], s2["phi"]]))
    np.testing.assert_array_equal(rows["p_a"], np.concatenate([s1["p_a"], s2["p_a"]]))
    lts = [lt for _, lt, _ in states]
    assert lts[1] - lts[0] == 1_000_000 and lts[100] - lts[0] == 10_000_000_000


def test_without_a_subscriber_nothing_is_published(tmp_path, monkeypatch):
    server = LiveServer(port=0)
    calls = []
    try:
        with Recorder(tmp_path / "run.mcap", live=server) as rec:
            for ch in server._channels.values():
                monkeypatch.setattr(type(ch), "log", lambda self, *a, **k: calls.append(a), raising=True)
            rec.write_samples(0, _samples(50))
            rec.write_event("x")
    finally:
        server.close()
    assert calls == []


def test_run_with_live_serves_during_the_run_and_says_where(tmp_path):
    from typer.testing import CliRunner

    from benchctl.cli import app

    r = CliRunner().invoke(
        app,
        [
            "run",
            "protocols/positioning_0.7m.yaml",
            "--set",
            "trials.count=1",
            "--set",
            "trials.timeout_s=0.5",
            "--set",
            "positioning.within_s=0.5",
            "--quiet",
            "--out",
            str(tmp_path),
            "--live",
            "0",
        ],
    )
    assert r.exit_code in (0, 1), r.output
    assert "live view on ws://127.0.0.1:" in r.output
