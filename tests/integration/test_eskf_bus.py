"""hhr-eskf over the real LCM bus.

A hand-held recording of hhr-sim's world (its simulated person waving the
robot, ground truth kept from its TRUTH_ROBOT) is published as IMU and
MOCAP_ROBOT (13 ms late, marker constellation offset from the IMU); the real
hhr-eskf process must track it and report its counters on RIG_STATUS. A second
test throws malformed and nonsensical messages at it and checks it survives
and counts them.
"""
from __future__ import annotations

import math
import subprocess
import time

import numpy as np
import pytest

import hhr.msgs as msgs
from conftest import read_until, program
from hhr.bus import Bus

MARKER = np.array([0.02, -0.01, 0.05])      # marker-frame origin in the IMU frame, m


# --- the recording: hhr-sim's world, the simulated person waving the robot ---------------------

def make_recording(duration_s=4.0, latency_us=13000, seed=3):
    """(deliveries in arrival order, truth by utime). Deliveries are (channel, message).

    The world of hhr-sim (hhr.sim.world, its person in hhr.sim.person's module
    family: the wander path plus the human error of ch. 5 and tremor), with
    truth at every IMU tick, IMU noise and biases of a hobby-grade IMU, and the
    marker constellation offset (no rotation) from the IMU."""
    from hhr.config import from_dict
    from hhr.sim.world import SimConfig, World
    cfg = from_dict(SimConfig, {
        "seed": seed, "start_utime": 10_000_000, "truth_rate_hz": 1000.0,   # the bus clock need not start at 0
        "hand": {"path": "wander", "centre": [0.3, 0.0, 1.0]},
        "imu": {"accel_noise": 0.063, "gyro_noise": 0.0063,
                "accel_bias_init": [0.04, -0.06, 0.03], "gyro_bias_init": [0.004, -0.003, 0.005]},
        "mocap": {"latency_ms": latency_us / 1000.0, "marker_offset_m": list(MARKER), "marker_rpy": [0.0, 0.0, 0.0],
                  "pos_noise_m": 2e-4, "rot_noise_rad": 1e-3},
    })
    w = World(cfg)
    out, truth = [], {}
    for _ in range(int(duration_s * cfg.imu.rate_hz)):
        for ch, m in w.step():
            if ch == "TRUTH_ROBOT":
                truth[m.utime] = m
            else:
                out.append((ch, m))
    return out, truth


# --- the process under test ---------------------------------------------------------------------

class Eskf:
    """hhr-eskf as a subprocess, started on the test's private bus."""

    def __init__(self, repo, url: str, *sets: str):
        args = [program("hhr-eskf"), "--config", str(repo / "config/eskf.toml"), "--lcm-url", url,
                "--set", f"mocap.marker_pos_m=[{MARKER[0]}, {MARKER[1]}, {MARKER[2]}]"]
        for s in sets:
            args += ["--set", s]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # Ready when it says it is listening (its subscriptions exist from then on; it may
        # first say what real-time priority it got).
        try:
            read_until(self.proc.stderr, "listening", timeout_s=20)
        except AssertionError:
            self.proc.kill()
            raise

    def stop(self) -> str:
        self.proc.terminate()
        try:
            _, err = self.proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        return err


class Listener:
    def __init__(self, bus: Bus):
        self.states: dict[int, msgs.state2_t] = {}
        self.status: list[msgs.process_status_t] = []
        bus.subscribe("STATE_ROBOT", msgs.state2_t, lambda m: self.states.__setitem__(m.utime, m))
        bus.subscribe("RIG_STATUS", msgs.process_status_t,
                      lambda m: self.status.append(m) if m.process == "hhr-eskf" else None)

    def counters(self) -> dict[str, int]:
        assert self.status, "no RIG_STATUS from hhr-eskf"
        last = self.status[-1]
        return dict(zip(last.counter_name, last.counter_value))


def publish_paced(bus: Bus, deliveries, every=10, pause_s=0.003):
    """Publish in short bursts with pauses (so no socket buffer overflows), draining replies."""
    for i, (ch, m) in enumerate(deliveries):
        bus.publish(ch, m)
        if i % every == every - 1:
            time.sleep(pause_s)
            bus.drain(0)


def wait_for(bus: Bus, cond, timeout_s=20.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not cond():
        bus.drain(0.05)
    return cond()


def big_buffers(url: str) -> str:
    """The URL with 4 MB socket receive buffers: the machine is shared, a process may be
    descheduled for tens of ms, and 1 kHz IMU + its STATE echo must not overflow meanwhile."""
    return url + ("&" if "?" in url else "?") + "recv_buf_size=4194304"


def _rot_err(q1, q2):
    d = abs(float(np.dot(q1, q2)))
    return 2 * math.acos(min(1.0, d))


def _run_recording(url, repo, deliveries, truth, method):
    bus = Bus(url, name="test")
    rx = Listener(bus)
    dut = Eskf(repo, url, f"delay.method={method}")
    try:
        publish_paced(bus, deliveries)
        last = max(truth)
        # the report covering the end (RIG_STATUS is sent each 1 s of bus time)
        assert wait_for(bus, lambda: rx.status and rx.status[-1].utime >= last - 1_000_000)
        wait_for(bus, lambda: last in rx.states, timeout_s=1.0)
    finally:
        err = dut.stop()
    assert dut.proc.returncode == 0, err
    return rx


@pytest.mark.parametrize("method", ["replay", "nearest"])
def test_eskf_tracks_a_hand_held_recording_over_the_bus(lcm_url, repo, method):
    deliveries, truth = make_recording()
    n_imu = sum(1 for ch, _ in deliveries if ch == "IMU")
    n_mocap = len(deliveries) - n_imu
    url = big_buffers(lcm_url)
    # UDP on a shared, loaded machine can lose datagrams (the process counts them as
    # imu_dropped, and a hole > 50 ms resets the filter, as it should). Prefer a
    # lossless run (up to three tries on a fresh process); if none is, check the
    # best one with the losses accounted for instead of ignoring them.
    best = None
    for attempt in range(3):
        rx = _run_recording(url, repo, deliveries, truth, method)
        c = rx.counters()
        lossless = c["imu_dropped"] == 0 and c["imu_gaps"] == 0 and len(rx.states) >= 0.98 * n_imu
        if best is None or len(rx.states) > len(best[0].states):
            best = (rx, c, lossless)
        if lossless:
            break
    rx, c, lossless = best
    assert len(rx.states) >= 0.5 * n_imu, f"the bus lost most datagrams: {len(rx.states)} of {n_imu}"

    # Every accepted IMU sample produced a state, and every sample up to the last
    # report was either received or counted as dropped (a seq gap): exact counts.
    assert c["state_out"] == c["imu_in"] - c["imu_bad"] - c["imu_out_of_range"] - c["imu_out_of_order"]
    t_report = rx.status[-1].utime
    assert c["imu_in"] + c["imu_dropped"] == sum(1 for t in truth if t <= t_report)
    assert c["imu_malformed"] == 0 and c["mocap_late"] == 0   # 13 ms is within late_after_s
    assert c["replays"] == (c["mocap_fused"] if method == "replay" else 0)
    early = [rx.states[t] for t in sorted(truth)[:10] if t in rx.states]
    assert early and all(m.status == msgs.state2_t.STATUS_INITIALISING for m in early)

    # After 1 s (and 0.3 s after any lost-data reset) the estimate is sub-millimetre.
    t0 = min(truth) + 1_000_000
    settled, not_ok_until = [], 0
    for t in sorted(truth):
        if t not in rx.states:
            continue
        if rx.states[t].status != msgs.state2_t.STATUS_OK:
            not_ok_until = t + 300_000
        elif t >= t0 and t >= not_ok_until:
            settled.append(t)
    expected = sum(1 for t in truth if t >= t0)
    assert len(settled) >= (0.95 if lossless else 0.5) * expected, (len(settled), expected, c)
    pos_err = [np.linalg.norm(np.subtract(rx.states[t].pos, truth[t].pos)) for t in settled]
    rot_err = [_rot_err(rx.states[t].quat, truth[t].quat) for t in settled]
    assert np.mean(pos_err) < 0.5e-3, np.mean(pos_err)
    assert np.max(pos_err) < 2e-3, np.max(pos_err)
    assert np.mean(rot_err) < 2e-3, np.mean(rot_err)
    # the reported uncertainty is honest: errors mostly within 3 sigma
    sig = [np.linalg.norm(rx.states[t].pos_std) for t in settled]
    assert np.mean(np.array(pos_err) < 3 * np.array(sig)) > 0.9
    if method == "replay":
        assert abs(rx.states[settled[-1]].clock_offset_s) < 1e-3
    else:
        assert rx.states[settled[-1]].clock_offset_s == 0.0   # only replay estimates it
    if lossless:
        assert c["mocap_gated"] == 0 and c["resets"] == 0
        assert c["mocap_fused"] >= 0.95 * (n_mocap - 2 - 100)   # less the 2 init poses and the last second


def test_eskf_survives_and_counts_malformed_messages(lcm_url, repo):
    deliveries, truth = make_recording(duration_s=2.5)
    url = big_buffers(lcm_url)
    bus = Bus(url, name="test")
    rx = Listener(bus)
    dut = Eskf(repo, url)
    try:
        good = deliveries[0][1]
        # Garbage, a truncated payload, and a message of the wrong type on each input channel.
        for ch in ("IMU", "MOCAP_ROBOT"):
            bus.lc.publish(ch, b"\x00\x01garbage")
            bus.lc.publish(ch, good.encode()[:20] if ch == "IMU" else b"")
            bus.publish(ch, msgs.trigger2_t())
        # Well-formed but nonsensical: NaN and out-of-range IMU samples, NaN and non-unit mocap poses.
        nan_imu = msgs.imu_t()
        nan_imu.utime, nan_imu.accel = 10_000_000, [float("nan"), 0.0, 9.81]
        huge_imu = msgs.imu_t()
        huge_imu.utime, huge_imu.gyro = 10_000_000, [0.0, 1e4, 0.0]
        bad_pose = msgs.rigid_body_t()
        bad_pose.utime, bad_pose.tracked, bad_pose.quat = 9_990_000, True, [0.0, 0.0, 0.0, 0.0]
        nan_pose = msgs.rigid_body_t()
        nan_pose.utime, nan_pose.tracked, nan_pose.quat = 9_990_000, True, [1.0, 0.0, 0.0, 0.0]
        nan_pose.pos = [0.0, float("inf"), 0.0]
        for ch, m in (("IMU", nan_imu), ("IMU", huge_imu), ("MOCAP_ROBOT", bad_pose), ("MOCAP_ROBOT", nan_pose)):
            bus.publish(ch, m)
        bus.drain(0.1)
        publish_paced(bus, deliveries)
        last = max(truth)
        assert wait_for(bus, lambda: rx.status and rx.status[-1].utime >= last - 1_000_000)
        wait_for(bus, lambda: last in rx.states, timeout_s=1.0)
        assert dut.proc.poll() is None, "hhr-eskf died"
    finally:
        err = dut.stop()
    assert dut.proc.returncode == 0, err
    assert "malformed" in err

    c = rx.counters()
    assert c["imu_malformed"] == 3
    assert c["mocap_malformed"] == 3
    assert c["imu_bad"] == 1
    assert c["imu_out_of_range"] == 1
    assert c["mocap_bad"] == 2
    # and it still tracks
    t_end = max(t for t in truth if t in rx.states)
    assert t_end > last - 100_000
    s = rx.states[t_end]
    assert s.status == msgs.state2_t.STATUS_OK
    assert np.linalg.norm(np.subtract(s.pos, truth[t_end].pos)) < 2e-3
    assert "last error" in rx.status[-1].message


@pytest.mark.parametrize("args", [["--set", "delay.method=sideways"], ["--set", "nope.key=1"],
                                  ["--config", "/nonexistent/eskf.toml"]])
def test_eskf_rejects_bad_configuration_with_a_clear_message(args, repo):
    r = subprocess.run([program("hhr-eskf"), *args], capture_output=True, text=True, timeout=10)
    assert r.returncode == 2
    assert "bad configuration" in r.stderr


def test_eskf_help():
    r = subprocess.run([program("hhr-eskf"), "--help"], capture_output=True, text=True, timeout=10)
    assert r.returncode == 0 and "STATE_ROBOT" in r.stdout
