"""hhr-viewer as a real process on a private bus: frames follow the bus, the
token guards control (HTTP 403, WS refused), binding beyond localhost needs a
token and serves HTTPS with a generated certificate."""
from __future__ import annotations

import asyncio
import json
import ssl
import subprocess
import sys
import threading
import time

import aiohttp
import lcm
import numpy as np
import pytest

from hhr import msgs
from hhr.paint_wire import QUANTUM
from hhr.viewer import decode_paint_frame, example_scene, feed
from hhr.viewer.launch import Viewer


@pytest.fixture
def viewer(lcm_url, tmp_path):
    v = Viewer(lcm_url, example_scene(n_faces=200), tmp_path)
    yield v
    rc, err = v.close()
    assert rc == 0, err


class BusListener:
    """Collects messages of one channel from the real bus in a thread."""

    def __init__(self, url, channel, cls):
        self.lc = lcm.LCM(url)
        self.got = []
        self.lc.subscribe(channel, lambda ch, data: self.got.append(cls.decode(data)))
        self._stop = False
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        while not self._stop:
            self.lc.handle_timeout(50)

    def wait(self, n=1, timeout=20.0):
        deadline = time.monotonic() + timeout
        while len(self.got) < n and time.monotonic() < deadline:
            time.sleep(0.02)
        return self.got

    def close(self):
        self._stop = True
        self.t.join(2)


async def _frames_until(ws, pred, timeout=20.0):
    """Read frames until pred(frame) is true; returns all frames read."""
    got = []
    async with asyncio.timeout(timeout):
        async for msg in ws:
            f = json.loads(msg.data) if msg.type == aiohttp.WSMsgType.TEXT else decode_paint_frame(msg.data)
            got.append(f)
            if pred(f):
                return got
    return got


def test_frames_follow_the_bus(viewer, lcm_url):
    lc = lcm.LCM(lcm_url)
    sc = example_scene(n_faces=200)
    nf = len(sc["meshes"][0]["faces"])

    async def run():
        async with aiohttp.ClientSession() as s, s.ws_connect(viewer.url.rstrip("/") + "/ws") as ws:
            hello = json.loads((await ws.receive()).data)
            assert hello["t"] == "hello" and hello["control"] is False and hello["scene"] is True
            req = np.zeros(nf, np.float32)
            req[: nf // 2] = 1
            paint = np.linspace(0, 2, nf).astype(np.float32)
            lc.publish("PAINT_STATE", feed.paint(1_000_000, "target", paint, req).encode())
            lc.publish("LINE_PROGRESS", feed.line(1_000_100, 3, 0.25, 0.5, 6, 0).encode())
            got = await _frames_until(ws, lambda f: f.get("t") == "line")
            p = [f for f in got if "paint" in f]
            assert p, got
            assert p[0]["mesh"] == "target" and p[0]["u"] == 1_000_000
            # the bus carries paint quantised (hhr.paint_wire): within half a count
            np.testing.assert_allclose(p[0]["paint"], paint, rtol=0, atol=QUANTUM / 2 + 1e-7)
            np.testing.assert_array_equal(p[0]["required"], req)
            line = got[-1]
            assert (line["l"], line["sc"], line["ec"], line["done"]) == (3, 0.25, 0.5, False)
            # a second browser connecting later gets the latest state at once
            async with s.ws_connect(viewer.url.rstrip("/") + "/ws") as ws2:
                got2 = await _frames_until(ws2, lambda f: f.get("t") == "line")
                assert any("paint" in f for f in got2)
    asyncio.run(run())


def test_poses_rate_limited_latest_wins(viewer, lcm_url):
    """1 kHz of STATE_ROBOT for 0.5 s reaches a client at <= 100 Hz and ends on the newest pose."""
    lc = lcm.LCM(lcm_url)

    async def run():
        async with aiohttp.ClientSession() as s, s.ws_connect(viewer.url.rstrip("/") + "/ws") as ws:
            await ws.receive()
            n = 500
            t0 = time.monotonic()
            for i in range(n):
                lc.publish("STATE_ROBOT", feed.state(i, [i * 1e-3, 0, 1]).encode())
                await asyncio.sleep(max(0, t0 + (i + 1) * 1e-3 - time.monotonic()))
            elapsed = time.monotonic() - t0
            got = await _frames_until(ws, lambda f: f.get("t") == "state" and f["u"] == n - 1)
            states = [f for f in got if f.get("t") == "state"]
            assert states[-1]["u"] == n - 1           # the newest pose always arrives
            # at most one frame per 10 ms of the publishing time (+2 for the edges)
            assert len(states) <= elapsed * 100 + 2, (len(states), elapsed)
            assert len(states) < n / 3
            us = [f["u"] for f in states]
            assert us == sorted(us)
    asyncio.run(run())


def test_control_needs_the_token(viewer, lcm_url):
    listener = BusListener(lcm_url, "TRIAL", msgs.trial_event2_t)
    base = viewer.url.rstrip("/")
    start = {"event": "start", "study": "s", "participant": 2, "trial": 1, "task": "sweep-0",
             "condition": "view=basic", "detail": ""}

    async def run():
        async with aiohttp.ClientSession() as s:
            # HTTP: no token / wrong token -> 403, nothing on the bus
            async with s.post(base + "/api/trial", json=start) as r:
                assert r.status == 403
            async with s.post(base + "/api/trial?token=wrong", json=start) as r:
                assert r.status == 403
            # WS with a wrong token: refused at the handshake
            with pytest.raises(aiohttp.WSServerHandshakeError) as e:
                async with s.ws_connect(base + "/ws?token=wrong"):
                    pass
            assert e.value.status == 403
            # WS without a token: read-only, control answered with an error
            async with s.ws_connect(base + "/ws") as ws:
                await ws.receive()
                await ws.send_str(json.dumps({"t": "trial", "ref": 7, **start}))
                got = await _frames_until(ws, lambda f: f.get("t") in ("error", "ok"))
                assert got[-1]["t"] == "error" and got[-1]["ref"] == 7
            await asyncio.sleep(0.3)
            assert listener.got == []
            # with the token: over HTTP and over the WS, each publishes one TRIAL event
            async with s.post(base + "/api/trial", json=start, headers={"Authorization": f"Bearer {viewer.token}"}) as r:
                assert r.status == 200, await r.text()
            async with s.post(base + f"/api/trial?token={viewer.token}", json={"event": "bogus"}) as r:
                assert r.status == 400
            async with s.ws_connect(base + f"/ws?token={viewer.token}") as ws:
                hello = json.loads((await ws.receive()).data)
                assert hello["control"] is True
                await ws.send_str(json.dumps({"t": "trial", "ref": 8, **start, "event": "stop"}))
                got = await _frames_until(ws, lambda f: f.get("t") in ("error", "ok"))
                assert got[-1]["t"] == "ok", got
    asyncio.run(run())
    got = listener.wait(2)
    listener.close()
    assert [m.event for m in got] == [msgs.trial_event2_t.EVENT_START, msgs.trial_event2_t.EVENT_STOP]
    assert (got[0].study, got[0].participant, got[0].trial, got[0].task, got[0].condition) == \
        ("s", 2, 1, "sweep-0", "view=basic")


def test_scene_endpoint_and_status(viewer):
    async def run():
        async with aiohttp.ClientSession() as s:
            async with s.get(viewer.url.rstrip("/") + "/api/scene") as r:
                assert r.status == 200
                sc = await r.json()
            assert sc == json.loads(json.dumps(example_scene(n_faces=200)))
            async with s.get(viewer.url) as r:
                assert r.status == 200 and "viewer.js" in await r.text()
            async with s.get(viewer.url.rstrip("/") + "/static/viewer.js") as r:
                assert r.status == 200 and len(await r.read()) > 100_000   # three.js is bundled in
    asyncio.run(run())


def test_beyond_localhost_needs_token_and_serves_https(lcm_url, tmp_path):
    # refused without a token
    p = subprocess.run([sys.executable, "-m", "hhr.viewer.process", "--host", "0.0.0.0", "--port", "0",
                        "--lcm-url", lcm_url], capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and "needs a token" in p.stderr
    # with --token auto: a generated token, HTTPS with a generated self-signed certificate
    import os
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    v = Viewer(lcm_url, None, tmp_path, "--host", "0.0.0.0", "--token", "auto", env=env)
    try:
        assert v.url.startswith("https://127.0.0.1:") and len(v.token) >= 16
        assert (tmp_path / "cache/hhr/viewer/viewer-cert.pem").exists()
        ctx = ssl.create_default_context(cafile=str(tmp_path / "cache/hhr/viewer/viewer-cert.pem"))

        async def run():
            async with aiohttp.ClientSession(connector=aiohttp.TCPConnector(ssl=ctx)) as s:
                async with s.get(v.url.rstrip("/") + "/api/status") as r:   # the certificate verifies for 127.0.0.1
                    assert r.status == 200
                async with s.post(v.url.rstrip("/") + "/api/trial", json={"event": "start"}) as r:
                    assert r.status == 403
        asyncio.run(run())
    finally:
        rc, err = v.close()
    assert rc == 0, err


def test_bad_scene_and_config_are_named(lcm_url, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"version": 1, "lines": [{"id": 0, "points": [[0, 0, 0]]}]}))
    p = subprocess.run([sys.executable, "-m", "hhr.viewer.process", "--scene", str(bad), "--lcm-url", lcm_url],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and "lines[0].points" in p.stderr
    p = subprocess.run([sys.executable, "-m", "hhr.viewer.process", "--set", "pose_hz=0", "--lcm-url", lcm_url],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and "pose_hz" in p.stderr
    p = subprocess.run([sys.executable, "-m", "hhr.viewer.process", "--help"], capture_output=True, text=True,
                       timeout=30)
    assert p.returncode == 0 and "--token" in p.stdout
