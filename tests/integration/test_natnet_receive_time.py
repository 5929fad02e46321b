"""hhr-natnet stamps a frame with the time it reached the host, not the time the bridge read it.

On a loaded host the bridge's read comes late (the spray-hw bench: p95 23-38 ms, up to 144 ms); a
pose stamped at the read is stamped late, and the ESKF, which places each pose at its capture time,
gates it as inconsistent with the IMU. Here the real hhr-natnet program is stopped (SIGSTOP: the
scheduler gives it no CPU) while a frame arrives from the simulated Motive over real UDP, and let
go a while later; the pose it then publishes must carry the frame's arrival time.
"""
import os
import signal
import subprocess
import time

import pytest
from conftest import Heard, program

from hhr import msgs
from hhr.bridges.codecs import natnet as nn
from hhr.bridges.sims.motive_sim import MotiveSim
from hhr.process import stop_child
from hhr.sim.devices import free_udp_port

HELD_S = 2.0   # the bridge gets no CPU this long after the frame arrived


def run_natnet(lcm_url, port, *args):
    return subprocess.Popen([program("hhr-natnet"), "--set", 'multicast_group=""', "--set", f"data_port={port}",
                             "--set", 'interface="127.0.0.1"', "--set", 'natnet_version="4.1"', *args],
                            env=dict(os.environ, LCM_DEFAULT_URL=lcm_url), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("stamp", ["kernel", "read"])
def test_a_frame_read_late_carries_the_time_it_arrived_not_the_time_it_was_read(lcm_url, stamp):
    port = free_udp_port()
    proc = run_natnet(lcm_url, port, "--set", f'receive_stamp="{stamp}"')
    try:
        assert "listening" in proc.stdout.readline()
        heard = Heard(lcm_url, MOCAP_ROBOT=msgs.rigid_body_t)
        got = heard.got["MOCAP_ROBOT"]
        with MotiveSim(data_address=("127.0.0.1", port), natnet_version=(4, 1), latency_s=0.004) as motive:
            # the bridge is up and publishing (a frame every 10 ms until one comes through)
            end = time.monotonic() + 30
            while time.monotonic() < end and not got:
                motive.send_frame([nn.RigidBody(1, (0.0, 1.0, 0.0), (0, 0, 0, 1), 0.0002, True)])
                heard.handle(10)
            assert got, "hhr-natnet published nothing"
            proc.send_signal(signal.SIGSTOP)
            try:
                time.sleep(0.2)   # frames already on their way are published before the stop takes hold
                sent_us = time.time_ns() // 1000
                motive.send_frame([nn.RigidBody(1, (0.777, 1.0, 0.0), (0, 0, 0, 1), 0.0002, True)])
                time.sleep(HELD_S)
                resumed_us = time.time_ns() // 1000
            finally:
                proc.send_signal(signal.SIGCONT)
            # Motive's x is hhr's y (natnet.to_world)
            late = lambda: [m for m in got if abs(m.pos[1] - 0.777) < 1e-6]  # noqa: E731
            end = time.monotonic() + 30
            while time.monotonic() < end and not (late() and "frames_in" in heard.counters("natnet")):
                heard.handle(10)
            (m,) = late()
        if stamp == "kernel":
            # arrived after it was sent and long before the bridge could read it
            assert sent_us <= m.utime_recv < sent_us + HELD_S * 1e6 / 2, (m.utime_recv - sent_us, resumed_us - sent_us)
            assert m.utime_recv - m.utime == 4000   # capture = arrival - Motive's exposure-to-transmit latency
            end = time.monotonic() + 30
            while time.monotonic() < end and not heard.counters("natnet").get("read_late_10ms"):
                heard.handle(10)
            c = heard.counters("natnet")
            assert c.get("read_late_10ms", 0) >= 1 and "recv_stamp_missing" not in c, c
        else:   # the old way, for comparison: stamped when read, after the bridge was let go
            assert m.utime_recv >= resumed_us, (m.utime_recv - sent_us, resumed_us - sent_us)
    finally:
        stop_child(proc)


def test_receive_stamp_is_checked():
    r = subprocess.run([program("hhr-natnet"), "--set", 'receive_stamp="arrival"'], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode != 0 and "receive_stamp" in r.stderr, (r.returncode, r.stderr)
