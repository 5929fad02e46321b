"""hhr-natnet against a synthesised NatNet stream over real UDP, on the real bus.

(Named test_serial_* with the serial bridge tests: both are this module's hardware bridges.)
"""
import os
import socket
import subprocess
import time

import lcm
from conftest import program

from hhr import msgs
from hhr.bridges import natnet as nn


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_rigid_bodies_reach_the_bus_in_the_hhr_frame_with_capture_and_receive_times(lcm_url):
    port = free_udp_port()
    proc = subprocess.Popen([program("hhr-natnet"), "--set", 'multicast_group=""', "--set", f"data_port={port}",
                             "--set", 'interface="127.0.0.1"', "--set", "fixed_latency_us=1000"],
                            env=dict(os.environ, LCM_DEFAULT_URL=lcm_url), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert "listening" in proc.stdout.readline()
        lc = lcm.LCM(lcm_url)
        got = {"MOCAP_ROBOT": [], "RIG_STATUS": []}
        lc.subscribe("MOCAP_ROBOT", lambda c, d: got[c].append(msgs.rigid_body_t.decode(d)))
        lc.subscribe("RIG_STATUS", lambda c, d: got[c].append(msgs.process_status_t.decode(d)))
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # Motive: robot 1.5 m up (y), 10 ms from exposure to transmit at the 10 MHz clock; an unknown body 9
        bodies = [nn.RigidBody(1, (0.2, 1.5, -0.1), (0, 0, 0, 1), 0.0003, True),
                  nn.RigidBody(9, (0, 0, 0), (0, 0, 0, 1), 0.0, True)]
        sent = []
        end = time.monotonic() + 20

        def counters():
            st = got["RIG_STATUS"][-1] if got["RIG_STATUS"] else None
            return dict(zip(st.counter_name, st.counter_value)) if st else {}

        k = 0
        while time.monotonic() < end and (len(got["MOCAP_ROBOT"]) < 20 or "bad_packets" not in counters()):
            tx.sendto(nn.encode_frame(k, bodies, k / 100, (1_000_000, 1_050_000, 1_100_000)), ("127.0.0.1", port))
            sent.append(time.time_ns() // 1000)
            if k == 5:
                tx.sendto(b"\x07\x00\xff\x00garbage", ("127.0.0.1", port))
            k += 1
            lc.handle_timeout(10)
            time.sleep(0.005)
        rb = got["MOCAP_ROBOT"][-1]
        assert rb.body == "ROBOT" and rb.tracked
        assert list(rb.pos) == [pytest_approx(-0.1), pytest_approx(0.2), pytest_approx(1.5)]
        assert rb.utime_recv - rb.utime == 11_000  # 10 ms inside Motive + the configured 1 ms
        assert sent[0] <= rb.utime_recv
        assert abs(rb.residual_m - 0.0003) < 1e-9
        st = counters()
        assert st["bad_packets"] == 1 and st["unknown_bodies"] >= 1
    finally:
        proc.terminate()
        proc.wait(5)


def pytest_approx(x):
    import pytest
    return pytest.approx(x, abs=1e-6)
