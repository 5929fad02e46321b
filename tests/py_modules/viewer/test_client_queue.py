"""The per-browser queue: latest wins per key, poses at most pose_hz, events never merged."""
from __future__ import annotations

import asyncio

from hhr.viewer import feed
from hhr.viewer.server import Client, Outgoing


class SlowWs:
    """A WebSocket whose every send takes ``delay_s`` (a browser on a slow link)."""

    def __init__(self, delay_s):
        self.delay_s, self.sent, self.closed = delay_s, [], False

    async def send_str(self, s):
        await asyncio.sleep(self.delay_s)
        self.sent.append(s)

    async def send_bytes(self, b):
        await asyncio.sleep(self.delay_s)
        self.sent.append(b)


def _out(kind, ch, msg, i):
    return Outgoing(ch, kind, msg, i)


def test_slow_client_skips_to_the_newest_not_lags():
    async def run():
        ws = SlowWs(0.02)
        dut = Client(ws, control=False, period_s=0.0)
        task = asyncio.create_task(dut.run())
        for i in range(200):            # 200 line updates of one line, faster than the client takes them
            dut.offer(("LINE_PROGRESS", 1), _out("line", "LINE_PROGRESS", feed.line(i, 1, i / 200, 0, 2, 0), i), False)
            await asyncio.sleep(0.001)
        await asyncio.sleep(0.1)
        ws.closed = True
        dut.wake.set()
        await asyncio.wait_for(task, 1)
        return ws, dut
    ws, dut = asyncio.run(run())
    assert len(ws.sent) < 50 and dut.replaced > 150
    assert '"u":199' in ws.sent[-1]          # the last one always gets through


def test_poses_rate_limited_but_other_keys_not():
    async def run():
        ws = SlowWs(0.0)
        dut = Client(ws, control=False, period_s=0.05)   # 20 Hz
        task = asyncio.create_task(dut.run())
        t0 = asyncio.get_running_loop().time()
        for i in range(100):            # 0.2 s of 500 Hz poses and one trial event per 10 poses
            dut.offer(("STATE_ROBOT",), _out("state", "STATE_ROBOT", feed.state(i, [0, 0, 0]), i), True)
            if i % 10 == 0:
                dut.offer(("TRIAL", i), _out("trial", "TRIAL", feed.trial(i, 1, "t", "c"), i), False)
            await asyncio.sleep(0.002)
        await asyncio.sleep(0.12)
        ws.closed = True
        elapsed = asyncio.get_running_loop().time() - t0
        dut.wake.set()
        await asyncio.wait_for(task, 1)
        return ws, elapsed
    ws, loop_s = asyncio.run(run())   # the time it really took: a loaded machine sleeps longer
    states = [s for s in ws.sent if '"t":"state"' in s]
    trials = [s for s in ws.sent if '"t":"trial"' in s]
    assert len(trials) == 10                      # events are never merged
    assert 2 <= len(states) <= loop_s / 0.05 + 2
    assert '"u":99' in states[-1]                 # the newest pose is sent once its slot comes


def test_page_acks_bound_frames_in_flight():
    """A page that acknowledges gets at most `window` frames ahead; the rest wait here, latest-wins."""
    async def run():
        ws = SlowWs(0.0)
        dut = Client(ws, control=False, period_s=0.0, window=3)
        dut.ack(0)                      # the page acknowledges (it has applied nothing yet)
        task = asyncio.create_task(dut.run())
        for i in range(5):
            dut.offer(("TRIAL", i), _out("trial", "TRIAL", feed.trial(i, 1, "t", "c"), i), False)
        for i in range(5):
            dut.offer(("STATE_ROBOT",), _out("state", "STATE_ROBOT", feed.state(100 + i, [0, 0, 0]), i), True)
        await asyncio.sleep(0.05)
        first = list(ws.sent)
        dut.ack(3)                      # the page drew those three
        await asyncio.sleep(0.05)
        second = list(ws.sent)
        dut.ack(6)
        await asyncio.sleep(0.05)
        ws.closed = True
        dut.wake.set()
        await asyncio.wait_for(task, 1)
        return first, second, list(ws.sent)
    first, second, final = asyncio.run(run())
    assert len(first) == 3 and len(second) == 6
    # 5 events + only the newest of the 5 poses
    assert len(final) == 6 and '"u":104' in final[-1]
