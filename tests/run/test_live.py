"""``run --live``: a WebSocket client (the ``websockets`` package, subprotocol
``foxglove.websocket.v1``) connects to the run's Foxglove server on 127.0.0.1, subscribes
to every advertised channel and decodes what it receives with the schemas the server
advertised (protobuf through mcap-protobuf-support, or JSON); every channel arrives, and
the poses received are the rows the same run recorded in its CSV."""

from __future__ import annotations

import asyncio
import base64
import json
import math
import os
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")
pytest.importorskip("mcap_protobuf")

from wmr_hil.run.recording import load_recording  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")


async def _client(url: str, want_end: float) -> tuple[dict, dict]:
    """Subscribe to every channel; -> (channels by id, [(log_time, payload)] by channel id)."""
    got: dict[int, list] = {}
    chans: dict[int, dict] = {}
    # foxglove-sdk 0.30 answers only "foxglove.sdk.v1" (the Foxglove WebSocket protocol's
    # ops and binary frames, renamed); older servers "foxglove.websocket.v1": offer both
    async with websockets.connect(url, subprotocols=list(SUBPROTOCOLS),
                                  max_size=None, open_timeout=10) as ws:
        assert ws.subprotocol in SUBPROTOCOLS
        loop = asyncio.get_running_loop()
        end = loop.time() + want_end
        subscribed = False
        while loop.time() < end:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=max(0.05, end - loop.time()))
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(frame, str):
                doc = json.loads(frame)
                if doc["op"] == "advertise":
                    for c in doc["channels"]:
                        chans[c["id"]] = c
                    if not subscribed and len(chans) >= 15:
                        subscribed = True
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": cid, "channelId": cid} for cid in chans]}))
                continue
            if frame[0] == 0x01:  # message data: sub id u32, log time u64, payload
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                got.setdefault(sub, []).append((log_time, bytes(frame[13:])))
                if any(c["topic"] == "/events" for c in chans.values()):
                    ev = [cid for cid, c in chans.items() if c["topic"] == "/events"][0]
                    if len(got.get(ev, [])) >= 1 and len(got) == len(chans):
                        end = min(end, loop.time() + 1.0)  # the run's end event: drain a little
    return chans, got


def _decode(channel: dict, payload: bytes):
    if channel["encoding"] == "json":
        return json.loads(payload)
    from mcap.records import Schema
    from mcap_protobuf.decoder import DecoderFactory
    schema = Schema(id=channel["id"], name=channel["schemaName"], encoding="protobuf",
                    data=base64.b64decode(channel["schema"]))
    return DecoderFactory().decoder_for("protobuf", schema)(payload)


def test_live_view_serves_every_channel_on_loopback(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "wmr_hil.cli", "run", "case1", "--plant", "reference",
                          "--duration", "0.5", "--record", str(tmp_path), "--live", "--live-port", "0",
                          "--live-wait", "20"], cwd=tmp_path, env=env, stderr=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    try:
        url = None
        for _ in range(50):
            line = p.stderr.readline()
            m = re.search(r"(ws://127\.0\.0\.1:\d+)", line)
            if m:
                url = m.group(1)
                break
            if not line and p.poll() is not None:
                break
        assert url, p.stderr.read()
        chans, got = asyncio.run(asyncio.wait_for(_client(url, 60.0), 90))
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0, err
    topics = {c["topic"] for c in chans.values()}
    assert {"/tf", "/pose/true_frame", "/scene", "/joint_states", "/events", "/errors",
            "/reference"} <= topics
    assert set(got) == set(chans), topics - {chans[c]["topic"] for c in got}
    _, cols = load_recording(tmp_path / "case1_ftc_reference.csv")
    row_of = {}
    for cid, msgs in got.items():
        c = chans[cid]
        decoded = [(lt, _decode(c, data)) for lt, data in msgs]  # every message decodes
        assert decoded
        if c["topic"] == "/pose/true_frame":
            start = None
            for lt, pose in decoded:
                ns = pose.timestamp.seconds * 10**9 + pose.timestamp.nanos
                assert ns == lt
                row_of[lt] = (pose.pose.position.x, pose.pose.position.y)
        if c["topic"] == "/pose/true":  # the JSON twin gives the run time of each log time
            start = {lt - round(d["t_s"] * 1e9) for lt, d in decoded}
            assert len(start) == 1
            t0 = start.pop()
    assert row_of
    from wmr_hil.run.live import LIVE_RATE_HZ
    every = round(1.0 / (LIVE_RATE_HZ * 1e-3))  # case1 runs at 1 kHz
    sent = len(range(0, len(cols["t_s"]), every))
    for cid, msgs in got.items():  # nothing lost on loopback at the live rate
        if chans[cid]["topic"] not in ("/scene", "/events"):
            assert len(msgs) == sent, (chans[cid]["topic"], len(msgs), sent)
    print("live: rows", len(cols["t_s"]), "received per channel:",
          {chans[c]["topic"]: len(m) for c, m in sorted(got.items())})
    by_t = {round(t * 1e9): k for k, t in enumerate(cols["t_s"])}
    for lt, (x, y) in row_of.items():
        k = by_t[lt - t0]
        assert (x, y) == (cols["x_true_m"][k], cols["y_true_m"][k])
    assert math.isfinite(t0)
