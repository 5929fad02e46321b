"""hhr-foxglove over the real bus, read by a WebSocket client speaking the Foxglove protocol as the
app does: serverInfo, advertise, subscribe, binary messageData; payloads checked against the
advertised schemas (jsonschema, protobuf from the advertised descriptors)."""
from __future__ import annotations

import asyncio
import base64
import json
import ssl
import struct
import subprocess
import threading
import time

import jsonschema
import lcm
import pytest
import websockets

from conftest import program
from hhr import msgs
from hhr.process import stop_child
from integration.fox_util import ProtoDecoder, ts_ns

SUBPROTOCOL = "foxglove.sdk.v1"


def start(lcm_url, tmp_path, *args):
    out = open(tmp_path / "foxglove.stdout", "w+")
    p = subprocess.Popen([program("hhr-foxglove"), "--port", "0", "--lcm-url", lcm_url, *args],
                         stdout=out, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        out.seek(0)
        for line in out.read().splitlines():
            if "serving " in line:
                return p, line.split("serving ", 1)[1].split(" on ")[0]
        if p.poll() is not None:
            pytest.fail(f"hhr-foxglove exited {p.returncode}: {p.stderr.read()}")
        time.sleep(0.2)
    p.kill()
    pytest.fail("hhr-foxglove printed no URL")


def stop(p):
    stop_child(p, 20)


def publisher(lcm_url, n, rate_hz, stop_evt):
    """STATE_ROBOT at rate_hz (bus time: utime += 1 ms per message), as the ESKF publishes it."""
    lc = lcm.LCM(lcm_url)
    t0 = time.monotonic()
    for i in range(n):
        if stop_evt.is_set():
            return
        m = msgs.state2_t()
        m.utime = 5_000_000 + i * 1000
        m.pos = (0.1 + i * 1e-4, -0.2, 0.3)
        m.quat = (0.9238795325112867, 0.0, 0.3826834323650898, 0.0)
        m.status = 1
        lc.publish("STATE_ROBOT", m.encode())
        delay = t0 + (i + 1) / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)


async def collect(url, topics, until, ssl_ctx=None):
    """Subscribe to ``topics`` as the Foxglove app does; return (channels by topic, [(topic, ts, payload)])."""
    got = []
    chans = {}
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], ssl=ssl_ctx, max_size=None,
                                  ping_interval=None) as ws:
        info = json.loads(await ws.recv())
        assert info["op"] == "serverInfo"
        subs = {}
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not until(got):
            try:
                m = await asyncio.wait_for(ws.recv(), 5)
            except asyncio.TimeoutError:
                continue
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "advertise":
                    new = []
                    for c in d["channels"]:
                        if c["topic"] in topics and c["topic"] not in chans:
                            chans[c["topic"]] = c
                            subs[c["id"]] = c["topic"]
                            new.append({"id": c["id"], "channelId": c["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif m[0] == 1:   # messageData: opcode, subscription id (u32), log time (u64 ns), payload
                sid, t = struct.unpack_from("<IQ", m, 1)
                got.append((subs[sid], t, m[13:]))
    return chans, got


def test_live_state_robot_at_the_bus_rate(lcm_url, tmp_path):
    p, url = start(lcm_url, tmp_path)
    evt = threading.Event()
    try:
        assert url.startswith("ws://127.0.0.1:")
        # keep the bus busy until the client has subscribed, then count a run of 3000 at 1 kHz
        warm = threading.Thread(target=publisher, args=(lcm_url, 10 ** 6, 200, evt), daemon=True)
        warm.start()

        seen = [0, 0]   # messages looked at, measured-run STATE_ROBOT among them

        def enough(got):
            for tp, _, d in got[seen[0]:]:
                if tp == "STATE_ROBOT" and json.loads(d)["utime"] >= 20_000_000:
                    seen[1] += 1
            seen[0] = len(got)
            return seen[1] >= 3000

        result = {}
        live = threading.Event()

        def until(g):
            if g:
                live.set()
            return enough(g)

        def run_client():
            result["v"] = asyncio.run(collect(url, {"STATE_ROBOT", "/tf"}, until))
        cl = threading.Thread(target=run_client)
        cl.start()
        # the measured run starts once warm-up messages reach the client (it has subscribed)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and not live.is_set():
            time.sleep(0.2)
        assert live.is_set(), "no STATE_ROBOT reached the client"
        evt.set()
        warm.join()
        lc = lcm.LCM(lcm_url)
        t0 = time.monotonic()
        for i in range(3000):
            m = msgs.state2_t()
            m.utime = 20_000_000 + i * 1000
            m.pos = (0.5, 0.25 + i * 1e-5, 1.0)
            m.quat = (0.9238795325112867, 0.0, 0.0, 0.3826834323650898)
            lc.publish("STATE_ROBOT", m.encode())
            d = t0 + (i + 1) / 1000 - time.monotonic()
            if d > 0:
                time.sleep(d)
        cl.join(90)
        assert "v" in result, "the client got nothing"
        chans, got = result["v"]
    finally:
        evt.set()
        stop(p)
    c = chans["STATE_ROBOT"]
    assert c["encoding"] == "json" and c["schemaName"] == "hhr.state2_t" and c["schemaEncoding"] == "jsonschema"
    v = jsonschema.Draft202012Validator(json.loads(c["schema"]))
    run = [(t, json.loads(d)) for tp, t, d in got if tp == "STATE_ROBOT"]
    run = [(t, d) for t, d in run if d["utime"] >= 20_000_000]
    assert len(run) >= 2900, f"only {len(run)} of 3000 STATE_ROBOT messages arrived"
    wall = time.time_ns()
    for t, d in run:
        v.validate(d)
        assert wall - 600e9 < t <= wall, "message time: when hhr-foxglove received it (wall clock, ns)"
        i = (d["utime"] - 20_000_000) // 1000
        assert d["pos"] == [0.5, 0.25 + i * 1e-5, 1.0]
    assert [t for t, _ in run] == sorted(t for t, _ in run)
    # the bus rate, in bus time: consecutive messages 1 ms apart, nearly none missing
    utimes = [d["utime"] for _, d in run]
    assert utimes == sorted(utimes)
    span_s = (utimes[-1] - utimes[0]) / 1e6
    assert abs((len(utimes) - 1) / span_s - 1000) < 50
    # the same poses as world -> robot transforms, decoded with the advertised protobuf schema
    tc = chans["/tf"]
    assert tc["schemaName"] == "foxglove.FrameTransforms" and tc["encoding"] == "protobuf"
    pd = ProtoDecoder()
    schema = base64.b64decode(tc["schema"])
    tfs = [(ts, pd.decode(tc["schemaName"], schema, d)["transforms"][0]) for tp, ts, d in got if tp == "/tf"]
    tfs = [(ts, t) for ts, t in tfs if t["translation"]["x"] == 0.5]   # the measured run's poses
    assert len(tfs) >= 2900
    want = {d["utime"]: [0.5, d["pos"][1], 1.0] for _, d in run}
    by_time = {t: d["utime"] for t, d in run}
    for ts, t in tfs:
        assert ts_ns(t["timestamp"]) == ts, "stamped with the message time"
        assert t["parent_frame_id"] == "world" and t["child_frame_id"] == "robot"
        if ts in by_time:
            assert [t["translation"][k] for k in "xyz"] == want[by_time[ts]]
        assert [t["rotation"][k] for k in "wxyz"] == [0.9238795325112867, 0.0, 0.0, 0.3826834323650898]


def test_beyond_localhost_needs_the_token(lcm_url, tmp_path):
    r = subprocess.run([program("hhr-foxglove"), "--host", "0.0.0.0", "--lcm-url", lcm_url],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "needs a token" in r.stderr
    p, url = start(lcm_url, tmp_path, "--host", "0.0.0.0", "--token", "s3cret", "--cert-dir", str(tmp_path / "cert"))
    try:
        assert url.startswith("wss://127.0.0.1:") and url.endswith("/?token=s3cret")
        base = url.split("/?")[0] + "/"
        ctx = ssl.create_default_context()
        ctx.check_hostname = False
        ctx.verify_mode = ssl.CERT_NONE

        async def status_of(u):
            try:
                async with websockets.connect(u, subprotocols=[SUBPROTOCOL], ssl=ctx) as ws:
                    return json.loads(await ws.recv())["op"]
            except websockets.exceptions.InvalidStatus as e:
                return e.response.status_code
        assert asyncio.run(status_of(base)) == 403
        assert asyncio.run(status_of(base + "?token=wrong")) == 403
        assert asyncio.run(status_of(url)) == "serverInfo"
        # and data flows through the gate
        evt = threading.Event()
        th = threading.Thread(target=publisher, args=(lcm_url, 10 ** 6, 200, evt), daemon=True)
        th.start()
        try:
            chans, got = asyncio.run(collect(url, {"STATE_ROBOT"}, lambda g: len(g) >= 50, ssl_ctx=ctx))
        finally:
            evt.set()
        assert len(got) >= 50 and json.loads(got[0][2])["quat"][0] == 0.9238795325112867
    finally:
        stop(p)
