"""hhr-ik over the real LCM bus (real processes, no mocks).

five_axis: solves every state for the latest target (checked with the
independent numpy forward model), clamps out-of-reach targets, holds on stale
states and malformed targets, reports counters on RIG_STATUS.
single_axis: the gantry position in metres, clamped at the stroke.
"""
from __future__ import annotations

import math
import subprocess
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import hhr.msgs as msgs
from conftest import program
from hhr.bus import Bus
from hhr.process import stop_child
from hhr.kinematics import FiveAxisGeometry, five_axis_forward

J = msgs.joint_cmd2_t

class IkRig:
    def __init__(self, robot: str, lcm_url: str, *extra: str):
        self.proc = subprocess.Popen([program("hhr-ik"), "--robot", robot, "--lcm-url", lcm_url, *extra],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.bus = Bus(lcm_url, name="test")
        self.cmds: dict[int, object] = {}
        self.status: list = []
        self.bus.subscribe("JOINT_CMD", msgs.joint_cmd2_t, lambda m: self.cmds.__setitem__(m.utime, m))
        self.bus.subscribe("RIG_STATUS", msgs.process_status_t, self.status.append)
        self.utime = 1_000_000
        # wait until hhr-ik answers (it subscribes shortly after starting)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            assert self.proc.poll() is None, self.proc.stderr.read()
            s = self.state()
            self.bus.publish("STATE_ROBOT", s)
            if self._wait(s.utime, 0.1):
                return
        raise AssertionError("hhr-ik did not answer")

    def state(self, pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0), status=None, utime=None):
        s = msgs.state2_t()
        self.utime = self.utime + 1000 if utime is None else utime
        s.utime = self.utime
        s.pos, s.quat = list(pos), list(quat)
        s.status = msgs.state2_t.STATUS_OK if status is None else status
        return s

    def _wait(self, utime: int, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        while utime not in self.cmds and time.monotonic() < deadline:
            self.bus.handle(0.02)
        return self.cmds.get(utime)

    def step(self, **kw):
        """Publish one state; the JOINT_CMD solved for it."""
        s = self.state(**kw)
        self.bus.publish("STATE_ROBOT", s)
        cmd = self._wait(s.utime, 3.0)
        assert cmd is not None, f"no JOINT_CMD for utime {s.utime}"
        return cmd

    def target(self, pos, axis, tool_on=True):
        t = msgs.ee_target2_t()
        t.utime = self.utime
        t.pos, t.axis, t.tool_on = list(pos), list(axis), tool_on
        self.bus.publish("EE_TARGET", t)
        time.sleep(0.02)  # the target and the next state travel on different channels

    def counters(self) -> dict:
        assert self.status, "no RIG_STATUS seen"
        m = self.status[-1]
        return dict(zip(m.counter_name, m.counter_value))

    def close(self):
        stop_child(self.proc)


@pytest.fixture
def rig(lcm_url):
    r = IkRig("five_axis", lcm_url)
    yield r
    r.close()


@pytest.fixture
def geom(repo):
    return FiveAxisGeometry.from_toml(repo / "config/robots/five_axis.toml")


def world_tip(geom, cmd, pos, quat_wxyz):
    tip_d, axis_d = five_axis_forward(cmd.angle, geom)
    w, x, y, z = quat_wxyz
    R_wb = Rotation.from_quat([x, y, z, w]).as_matrix()
    T = geom.T_body_delta
    return pos + R_wb @ (T[:3, :3] @ tip_d + T[:3, 3]), R_wb @ T[:3, :3] @ axis_d


def test_tracks_the_target_in_the_world_as_the_body_moves(rig, geom):
    # no target yet: rest pose, flagged
    c = rig.step()
    assert c.status == J.STATUS_HOLD_NO_TARGET and c.n == 5 and not c.tool_on
    # given a target 0.27 m ahead, pen pointing forward and a little down
    tip = np.array([0.27, 0.01, -0.03])
    axis = np.array([1.0, 0.0, -0.2]) / np.linalg.norm([1.0, 0.0, -0.2])
    rig.target(tip, axis)
    rng = np.random.default_rng(0)
    for _ in range(20):
        # when the hand wobbles by a few cm and degrees
        pos = rng.normal(0, 0.01, 3)
        q = Rotation.from_rotvec(rng.normal(0, 0.05, 3)).as_quat()
        quat = (q[3], q[0], q[1], q[2])
        c = rig.step(pos=pos, quat=quat)
        # then the tip stays on the target, exactly
        assert c.status == J.STATUS_OK and c.reachable and c.tool_on and c.clamp_dist_m == 0
        got_tip, got_axis = world_tip(geom, c, pos, quat)
        np.testing.assert_allclose(got_tip, tip, atol=1e-9)
        np.testing.assert_allclose(got_axis, axis, atol=1e-9)


def test_out_of_reach_is_clamped_and_reported(rig, geom):
    rig.target([0.6, 0.0, 0.0], [1.0, 0.0, 0.0])
    c = rig.step()
    assert c.status == J.STATUS_OK and not c.reachable
    got_tip, _ = world_tip(geom, c, np.zeros(3), (1, 0, 0, 0))
    assert c.clamp_dist_m == pytest.approx(np.linalg.norm(got_tip - [0.6, 0, 0]), abs=1e-9)
    assert c.clamp_dist_m > 0.2


def test_malformed_targets_and_stale_states_hold_the_last_command(rig):
    rig.target([0.27, 0.0, -0.02], [1.0, 0.0, 0.0])
    good = rig.step()
    assert good.status == J.STATUS_OK
    rig.target([math.nan, 0.0, 0.0], [1.0, 0.0, 0.0])
    rig.target([0.27, 0.0, 0.0], [0.0, 0.0, 0.0])
    held = rig.step(pos=(0.0, 0.01, 0.0))
    assert held.status == J.STATUS_HOLD_INVALID and not held.tool_on
    assert list(held.angle) == list(good.angle)
    rig.target([0.27, 0.0, -0.02], [1.0, 0.0, 0.0])
    stale = rig.step(pos=(0.0, 0.02, 0.0), status=msgs.state2_t.STATUS_INITIALISING)
    assert stale.status == J.STATUS_HOLD_STALE and list(stale.angle) == list(good.angle)
    nan_state = rig.step(pos=(math.nan, 0.0, 0.0))
    assert nan_state.status == J.STATUS_HOLD_STALE and all(math.isfinite(a) for a in nan_state.angle)
    assert rig.step().status == J.STATUS_OK
    # a second of bus time later, RIG_STATUS carries the counters
    for _ in range(3):
        rig.step(utime=rig.utime + 600_000)
    rig.bus.drain(0.2)
    k = rig.counters()
    assert k["target_rejected"] == 2
    assert k["hold_invalid"] >= 1 and k["hold_stale"] >= 2 and k["guard_tripped"] == 0
    assert k["cmd_out"] == k["state_in"]


def test_help_and_bad_config(tmp_path):
    p = subprocess.run([program("hhr-ik"), "--help"], capture_output=True, text=True)
    assert p.returncode == 0 and "--robot" in p.stdout
    p = subprocess.run([program("hhr-ik"), "--robot", "five_axis", "--set", "delta.forearm_m=-0.1"],
                       capture_output=True, text=True, timeout=10)
    assert p.returncode == 2 and "delta.forearm_m: must be > 0" in p.stderr  # config error: 2, as hhr-eskf
    p = subprocess.run([program("hhr-ik"), "--robot", "three_axis"], capture_output=True, text=True, timeout=10)
    assert p.returncode == 2 and "five_axis or single_axis" in p.stderr


@pytest.fixture
def single(lcm_url, repo):
    r = IkRig("single_axis", lcm_url, "--config", str(repo / "config/robots/single_axis.toml"),
              "--set", "nozzle.translation_m=[0.1, 0.0, 0.0]", "--set", "nozzle.rpy_deg=[0.0, 0.0, 0.0]")
    yield r
    r.close()


def test_single_axis_gantry_follows_the_target_height_and_clamps_at_the_stroke(single):
    single.target([0.1, 0.0, 0.05], [1.0, 0.0, 0.0])
    c = single.step()
    assert c.n == 1 and c.status == J.STATUS_OK and c.reachable
    assert c.angle[0] == pytest.approx(0.05, abs=1e-12)
    # the body rises 30 mm: the nozzle goes down by as much
    c = single.step(pos=(0.0, 0.0, 0.03))
    assert c.angle[0] == pytest.approx(0.02, abs=1e-12)
    # beyond the 200 mm stroke, and 10 mm to the side: clamped, distance reported
    single.target([0.1, 0.01, 0.3], [1.0, 0.0, 0.0])
    c = single.step()
    assert c.angle[0] == pytest.approx(0.1) and not c.reachable
    assert c.clamp_dist_m == pytest.approx((0.2 ** 2 + 0.01 ** 2) ** 0.5, abs=1e-12)


def test_never_publishes_nan_or_out_of_limit_whatever_it_receives(rig, repo):
    import tomllib
    cfg = tomllib.loads((repo / "config/robots/five_axis.toml").read_text())
    lo = [math.radians(cfg["delta"]["alpha_min_deg"])] * 3 + [math.radians(cfg["tool"]["pitch_min_deg"]),
                                                               math.radians(cfg["tool"]["yaw_min_deg"])]
    hi = [math.radians(cfg["delta"]["alpha_max_deg"])] * 3 + [math.radians(cfg["tool"]["pitch_max_deg"]),
                                                               math.radians(cfg["tool"]["yaw_max_deg"])]
    rng = np.random.default_rng(3)
    specials = [math.nan, math.inf, -math.inf, 1e300, 0.0]

    def val(scale):
        return float(rng.choice(specials)) if rng.random() < 0.15 else float(rng.normal(0, scale))

    cmds = []
    for i in range(150):
        if rng.random() < 0.4:
            rig.target([val(0.3) for _ in range(3)], [val(1) for _ in range(3)], tool_on=bool(rng.random() < 0.5))
        if i % 25 == 0:  # garbage bytes on both channels
            rig.bus.lc.publish("EE_TARGET", bytes(rng.integers(0, 256, 30, dtype=np.uint8)))
            rig.bus.lc.publish("STATE_ROBOT", b"\x00\x01junk")
        s_pos = [val(0.05) for _ in range(3)]
        quat = [val(1) for _ in range(4)]
        cmds.append(rig.step(pos=s_pos, quat=quat, status=int(rng.integers(0, 4))))
    for c in cmds:
        assert c.n == 5 and len(c.angle) == 5
        assert all(math.isfinite(a) and l - 1e-12 <= a <= h + 1e-12 for a, l, h in zip(c.angle, lo, hi)), c.angle
        assert math.isfinite(c.clamp_dist_m)
    rig.step(utime=rig.utime + 1_100_000)
    rig.bus.drain(0.2)
    k = rig.counters()
    assert k["guard_tripped"] == 0
    assert k["state_undecodable"] == 6 and k["target_undecodable"] == 6
    assert k["target_rejected"] > 0 and k["state_rejected"] > 0
    assert {c.status for c in cmds} >= {J.STATUS_OK, J.STATUS_HOLD_STALE}


def test_numbers_joint_cmd_and_counts_what_it_missed_of_its_inputs(rig):
    """JOINT_CMD carries seq 0, 1, 2, ... and hhr-ik counts the STATE_ROBOT numbers it never got."""
    first = rig.step()
    seqs = [first.seq] + [rig.step().seq for _ in range(3)]
    assert seqs == list(range(seqs[0], seqs[0] + 4)), seqs
    # states numbered by hand (past the Bus, which numbers for itself): 5 never sent
    base = rig.bus._published["STATE_ROBOT"]   # go on from the Bus's own numbering
    for k in (0, 1, 2, 8, 9):
        s = rig.state()
        s.seq = base + k
        rig.bus.lc.publish("STATE_ROBOT", s.encode())
        assert rig._wait(s.utime, 3.0) is not None
    rig.bus._published["STATE_ROBOT"] = base + 10
    for _ in range(3):           # a second of bus time later, RIG_STATUS carries the counters
        rig.step(utime=rig.utime + 600_000)
    rig.bus.drain(0.2)
    k = rig.counters()
    assert k["missed:STATE_ROBOT"] == 5, k
    assert "missed:EE_TARGET" in k


def test_a_lost_pose_retracts_the_tool_by_the_drives_clock_and_resumes_only_on_a_fresh_target(rig, geom):
    """No STATE_ROBOT for process.pose_timeout_s (0.15 s) of JOINT_STATE time: hhr-ik answers the drives'
    feedback with a command that draws the tool back along its own axis (the platform to
    workspace.retract_m), tool off; the old target is not solved again when the pose comes back."""
    tip = np.array([0.255, 0.0, -0.02])          # pen down at a point 0.255 m ahead of the body
    rig.target(tip, [1.0, 0.0, 0.0])
    down = rig.step()
    assert down.status == J.STATUS_OK and down.tool_on
    last_state = rig.utime

    def clock(utime):
        js = msgs.joint_state2_t()
        js.utime, js.n, js.angle, js.vel = utime, 5, list(down.angle), [0.0] * 5
        rig.bus.publish("JOINT_STATE", js)
        return rig._wait(utime, 0.5)

    # the drives' feedback within the timeout (timed from its first message after the last state): nothing
    assert clock(last_state + 20_000) is None
    assert clock(last_state + 170_000) is None
    # past it: a retract command at the clock's time, for as long as the pose stays away
    a, b = clock(last_state + 180_000), clock(last_state + 190_000)
    assert a is not None and b is not None, "no command for the lost pose"
    for c in (a, b):
        assert c.status == J.STATUS_HOLD_STALE and not c.tool_on and list(c.angle) == list(a.angle)
    got_tip, got_axis = world_tip(geom, a, np.zeros(3), (1, 0, 0, 0))
    np.testing.assert_allclose(got_axis, [1.0, 0.0, 0.0], atol=1e-9)   # tool straight along the body's x
    assert tip[0] - got_tip[0] > 0.05, ("the tool was not drawn back from the work", got_tip)
    # the pose comes back: the old target is not solved again (the tool stays retracted) ...
    back = rig.step(utime=last_state + 200_000)
    assert back.status == J.STATUS_HOLD_NO_TARGET and not back.tool_on and list(back.angle) == list(a.angle)
    # ... until the planner sends a target for the new pose
    rig.target(tip, [1.0, 0.0, 0.0])
    again = rig.step()
    assert again.status == J.STATUS_OK and again.tool_on
    np.testing.assert_allclose(world_tip(geom, again, np.zeros(3), (1, 0, 0, 0))[0], tip, atol=1e-9)
    for _ in range(2):            # a second of bus time later, RIG_STATUS carries the counters
        rig.step(utime=rig.utime + 600_000)
    rig.bus.drain(0.2)
    k = rig.counters()
    assert k["pose_lost"] == 1 and k["retract_out"] == 2, k
    assert any("pose lost: no STATE_ROBOT" in m.message for m in rig.status), [m.message for m in rig.status]
