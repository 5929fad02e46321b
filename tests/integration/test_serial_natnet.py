"""hhr-natnet against a synthesised NatNet stream over real UDP, on the real bus.

(Named test_serial_* with the serial bridge tests: both are this module's hardware bridges.)
"""
import os
import socket
import subprocess
import time

import pytest
from conftest import Heard, program

from hhr import msgs
from hhr.bridges.codecs import natnet as nn
from hhr.bridges.sims.motive_sim import MotiveSim, SimBody
from hhr.process import stop_child
from hhr.sim.devices import free_udp_port   # what hhr-sim-hw gives its simulated Motive


def run_natnet(lcm_url, port, *args):
    return subprocess.Popen([program("hhr-natnet"), "--set", 'multicast_group=""', "--set", f"data_port={port}",
                             "--set", 'interface="127.0.0.1"', "--set", "command_retry_s=0.2", *args],
                            env=dict(os.environ, LCM_DEFAULT_URL=lcm_url), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_rigid_bodies_reach_the_bus_in_the_hhr_frame_with_capture_and_receive_times(lcm_url):
    port = free_udp_port()
    proc = run_natnet(lcm_url, port, "--set", "fixed_latency_us=1000")
    try:
        assert "listening" in proc.stdout.readline()
        heard = Heard(lcm_url, MOCAP_ROBOT=msgs.rigid_body_t)
        got, lc, counters = heard.got, heard.lc, heard.counters
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # Motive: robot 1.5 m up (y), 10 ms from exposure to transmit at the 10 MHz clock; an unknown body 9
        bodies = [nn.RigidBody(1, (0.2, 1.5, -0.1), (0, 0, 0, 1), 0.0003, True),
                  nn.RigidBody(9, (0, 0, 0), (0, 0, 0, 1), 0.0, True)]
        sent = []
        end = time.monotonic() + 20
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
        stop_child(proc)


def stream_until(motive, lc, bodies, until, timeout_s: float = 20.0) -> bool:
    """Send frames with these bodies from the simulated Motive until ``until()`` holds (or the deadline)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not until():
        motive.send_frame(bodies)
        lc.handle_timeout(10)
    return until()


def pytest_approx(x):
    import pytest
    return pytest.approx(x, abs=1e-6)


def test_body_names_and_clock_rate_come_from_the_server_over_the_command_channel(lcm_url):
    port = free_udp_port()
    # Motive 3.1 (NatNet 4.1) with a 1 MHz clock, 5 ms from exposure to transmit
    motive = MotiveSim(("127.0.0.1", port), (4, 1), clock_hz=1_000_000, latency_s=0.005).start()
    motive.set_bodies([SimBody(7, "Robot", 4), SimBody(12, "Wand", 3)])
    # the config names the robot by its Motive name, not its id; the clock rate in the config is wrong
    proc = run_natnet(lcm_url, port, "--set", 'server_address="127.0.0.1"',
                      "--set", f"command_port={motive.command_port}",
                      "--set", "hires_clock_hz=1e9", "--set", 'bodies={"Robot" = "ROBOT"}')
    try:
        assert "commands to 127.0.0.1" in proc.stdout.readline()
        heard = Heard(lcm_url, MOCAP_ROBOT=msgs.rigid_body_t, MOCAP_WAND=msgs.rigid_body_t)
        got, lc, counters = heard.got, heard.lc, heard.counters

        def stream(bodies, until):
            return stream_until(motive, lc, bodies, until)

        bodies = [nn.RigidBody(7, (0.2, 1.5, -0.1), (0, 0, 0, 1), 0.0003, True),
                  nn.RigidBody(12, (0.0, 1.0, 0.0), (0, 0, 0, 1), 0.0002, True)]
        assert stream(bodies, lambda: got["MOCAP_ROBOT"] and got["MOCAP_WAND"]), \
            f"no named bodies from the server's model definitions: {counters()} {motive.requests}"
        assert nn.NAT_CONNECT in motive.requests and nn.NAT_REQUEST_MODELDEF in motive.requests
        rb = got["MOCAP_ROBOT"][-1]
        assert rb.body == "ROBOT" and list(rb.pos) == [pytest_approx(-0.1), pytest_approx(0.2), pytest_approx(1.5)]
        assert rb.utime_recv - rb.utime == 5_000  # the server's 1 MHz clock, not the config's 1 GHz
        assert got["MOCAP_WAND"][-1].body == "WAND"  # a body only the server names goes out under its name

        # Motive renumbers the robot and flags it in the next frames: the bridge asks again and follows
        motive.set_bodies([SimBody(3, "Robot", 4)])
        n_before = len(got["MOCAP_ROBOT"])
        moved = [nn.RigidBody(3, (0.5, 1.5, 0.0), (0, 0, 0, 1), 0.0003, True)]
        assert stream(moved, lambda: any(m.pos[1] == pytest_approx(0.5) for m in got["MOCAP_ROBOT"][n_before:])), \
            f"the renumbered robot never came through: {counters()}"
        end = time.monotonic() + 20

        def asked_again(c):   # for the flag, or (the flagged frames lost over UDP) for the unknown body
            return c.get("models_changed", 0) + c.get("models_unknown_body", 0) >= 1

        def answered(c):      # RIG_STATUS is a snapshot a second apart: the answer may come in the next one
            return asked_again(c) and c.get("model_defs", 0) >= 2 and c.get("server_info", 0) >= 1
        while time.monotonic() < end and not answered(counters()):
            lc.handle_timeout(50)
        c = counters()
        assert answered(c), c
    finally:
        stop_child(proc, 5)
        motive.close()
    assert proc.returncode == 0, proc.stderr.read()


def test_a_renumbered_body_is_followed_even_when_every_frame_flagging_the_change_is_lost(lcm_url):
    """Motive flags a model change in the params of a few frames only; UDP may lose them all. A body
    that the definitions do not name must make the bridge ask for them again."""
    port = free_udp_port()
    motive = MotiveSim(("127.0.0.1", port), (3, 0)).start()
    motive.set_bodies([SimBody(7, "Robot", 4)])
    proc = run_natnet(lcm_url, port, "--set", 'server_address="127.0.0.1"',
                      "--set", f"command_port={motive.command_port}", "--set", 'bodies={"Robot" = "ROBOT"}')
    try:
        assert "commands to 127.0.0.1" in proc.stdout.readline()
        heard = Heard(lcm_url, MOCAP_ROBOT=msgs.rigid_body_t)
        got, lc, counters = heard.got, heard.lc, heard.counters

        def stream(bodies, until):
            return stream_until(motive, lc, bodies, until)

        assert stream([nn.RigidBody(7, (0.2, 1.5, -0.1), (0, 0, 0, 1), 0.0003, True)],
                      lambda: got["MOCAP_ROBOT"]), counters()
        motive.set_bodies([SimBody(3, "Robot", 4)])
        motive._changed_frames = 0           # the frames that flag the change: all lost on the way
        n_before = len(got["MOCAP_ROBOT"])
        assert stream([nn.RigidBody(3, (0.5, 1.5, 0.0), (0, 0, 0, 1), 0.0003, True)],
                      lambda: any(m.pos[1] == pytest_approx(0.5) for m in got["MOCAP_ROBOT"][n_before:])), \
            f"the renumbered robot never came through: {counters()}"
        end = time.monotonic() + 10
        # RIG_STATUS is a snapshot a second apart: the definitions' answer may come in the next one
        while time.monotonic() < end and (counters().get("models_unknown_body", 0) < 1
                                          or counters().get("model_defs", 0) < 2):
            lc.handle_timeout(50)
        c = counters()
        assert c.get("models_changed", 0) == 0 and c["models_unknown_body"] >= 1 and c["model_defs"] >= 2, c
    finally:
        stop_child(proc)
        motive.close()
    assert proc.returncode == 0, proc.stderr.read()


@pytest.mark.parametrize("version", [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)])
def test_the_robot_comes_through_from_a_motive_streaming_labeled_markers_in_each_natnet_version(lcm_url, version):
    """The simulated Motive streams as Motive does by default (a marker set and labeled markers per body,
    stray unlabeled markers); the bridge takes the version from the server info and gives the robot's
    world pose."""
    port = free_udp_port()
    motive = MotiveSim(("127.0.0.1", port), version).start()
    motive.set_bodies([SimBody(1, "Robot", 5), SimBody(2, "Headset", 3)])
    proc = run_natnet(lcm_url, port, "--set", 'server_address="127.0.0.1"', "--set",
                      f"command_port={motive.command_port}")
    try:
        assert "commands to" in proc.stdout.readline()
        heard = Heard(lcm_url, MOCAP_ROBOT=msgs.rigid_body_t)
        got = heard.got
        pose = ((0.4, -0.2, 1.1), (0.9238795, 0.0, 0.0, 0.38268343))   # 45 deg about hhr's z
        end = time.monotonic() + 20
        while time.monotonic() < end and len(got["MOCAP_ROBOT"]) < 5:
            motive.send_world({1: pose, 2: ((0, 0, 1.7), (1, 0, 0, 0))})
            heard.handle(10)
        c = heard.counters()
        assert len(got["MOCAP_ROBOT"]) >= 5, f"no robot from a NatNet {version} Motive: {c}"
        rb = got["MOCAP_ROBOT"][-1]
        assert list(rb.pos) == [pytest_approx(x) for x in pose[0]]
        assert list(rb.quat) == [pytest_approx(x) for x in pose[1]]
        assert not any(k.startswith("bad_packets") for k in c), c
    finally:
        stop_child(proc)
        motive.close()
    assert proc.returncode == 0, proc.stderr.read()


def test_frames_in_another_versions_layout_are_counted_by_reason_and_never_published(lcm_url):
    port = free_udp_port()
    motive = MotiveSim(("127.0.0.1", port), (4, 1))
    motive.set_bodies([SimBody(1, "Robot", 4)])
    # no command channel; the operator forces 3.1 while Motive streams 4.1
    proc = run_natnet(lcm_url, port, "--natnet-version", "3.1")
    try:
        assert "listening" in proc.stdout.readline()
        heard = Heard(lcm_url, MOCAP_ROBOT=msgs.rigid_body_t)
        got, lc, counters = heard.got, heard.lc, heard.counters
        end = time.monotonic() + 20
        while time.monotonic() < end and counters().get("bad_packets", 0) < 20:
            motive.send_world({1: ((0, 0, 1), (1, 0, 0, 0))})
            lc.handle_timeout(10)
        c = counters()
        assert c.get("bad_packets", 0) >= 20, c
        assert sum(v for k, v in c.items() if k.startswith("bad_packets:")) == c["bad_packets"], c
        assert "NatNet 3.1 packet not read" in got["RIG_STATUS"][-1].message
        assert got["MOCAP_ROBOT"] == [] and "frames_in" not in c
    finally:
        stop_child(proc)
        motive.close()
    assert proc.returncode == 0, proc.stderr.read()


def test_an_unsupported_natnet_version_is_refused_at_start():
    r = subprocess.run([program("hhr-natnet"), "--natnet-version", "2.9"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "NatNet 2.9 is not supported" in r.stderr, r.stderr
    r = subprocess.run([program("hhr-natnet"), "--set", 'natnet_version="5.0"'], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "natnet_version" in r.stderr, r.stderr
