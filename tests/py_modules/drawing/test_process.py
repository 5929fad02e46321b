"""hhr-drawing-planner on LCM's in-process bus (memq://: the real liblcm, no multicast): it
takes "now" and the pose from STATE_ROBOT, publishes EE_TARGET per state and LINE_PROGRESS until every line is
completed; bad configs are rejected with a message naming the key."""
import subprocess
import sys
import threading
import time

import numpy as np

from hhr import msgs
from hhr.bus import Bus
from hhr.process import MEMQ_URL
from hhr.drawing.process import DrawingNode, load_config
from hhr.rotation import quat_rotate
from hhr.drawing.task import Line, Task, WorkPlane


def test_quat_rotate():
    q = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]      # 90 deg about z
    assert quat_rotate(q, [1, 0, 0]) == __import__("pytest").approx([0, 1, 0])


def state(utime, pos, status=1):
    m = msgs.state2_t()
    m.utime = utime
    m.pos = list(pos)
    m.quat = [1.0, 0.0, 0.0, 0.0]
    m.status = status
    return m


def test_node_draws_a_task_and_reports_progress_without_a_bus():
    cfg = load_config(None, ["planner.mode=user", "reach.tip_source=target",
                             "reach.body_to_centre_m=[0.0, 0.0, -0.1]"])
    task = Task([Line("line", [[0, 0], [0.02, 0]]), Line("line", [[0.0, 0.01], [0.02, 0.01]])], WorkPlane())
    out = []
    dut = DrawingNode(cfg, task, lambda ch, m: out.append((ch, m)))
    dut.on_state(state(0, [0.01, 0.005, 0.1], status=0))     # initialising: nothing to hold yet
    assert out == []
    bad = state(1000, [np.nan, 0, 0.1])
    dut.on_state(bad)
    assert dut.counters["state_rejected"] == 1 and "not finite" in dut.message
    t = 0
    while not dut.done and t < 10_000_000:
        dut.on_state(state(t, [0.01, 0.005, 0.1]))
        t += 10_000
    assert dut.done
    prog = [m for ch, m in out if ch == "LINE_PROGRESS"]
    assert {m.line_id for m in prog if m.completed} == {0, 1}
    assert prog[-1].n_completed == 2 and prog[-1].n_lines == 2
    targets = [m for ch, m in out if ch == "EE_TARGET"]
    assert len(targets) == dut.counters["state_in"] - dut.counters["held_not_ok"]  # nothing to hold yet
    assert all(m.axis == [0.0, 0.0, -1.0] or np.allclose(m.axis, [0, 0, -1]) for m in targets)
    assert any(m.tool_on for m in targets) and not all(m.tool_on for m in targets)


def test_bad_config_is_rejected_naming_the_key():
    p = subprocess.run([sys.executable, "-m", "hhr.drawing.process", "--set", "planner.f_user=2"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "f_user" in p.stderr
    p = subprocess.run([sys.executable, "-m", "hhr.drawing.process", "--set", "planner.nope=1"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "nope" in p.stderr


def test_planner_process_completes_a_task_over_the_bus():
    """The node test of a whole program, in this process: hhr-drawing-planner's main on one
    in-process bus shared with the test, which plays the estimator (STATE_ROBOT)."""
    from hhr.drawing import process as drawing
    bus = Bus(MEMQ_URL)
    progress, status, targets = [], [], []
    bus.subscribe("EE_TARGET", msgs.ee_target2_t, targets.append)
    bus.subscribe("LINE_PROGRESS", msgs.line_progress2_t, progress.append)
    bus.subscribe("RIG_STATUS", msgs.process_status_t, status.append)
    argv = ["--exit-when-done", "--set", "task.svg=data/svg/two_lines.svg",
            "--set", "plane.origin=[0.0, 0.0, 0.0]", "--set", "plane.ex=[1.0, 0.0, 0.0]",
            "--set", "plane.ey=[0.0, 1.0, 0.0]", "--set", "reach.tip_source=target",
            "--set", "planner.draw_speed_mps=0.05", "--set", "reach.body_to_centre_m=[0.0, 0.0, -0.15]"]
    rc = []
    node = threading.Thread(target=lambda: rc.append(drawing.main(argv, bus)), daemon=True)
    node.start()
    try:
        t, deadline = 0, time.monotonic() + 60
        while node.is_alive() and time.monotonic() < deadline:
            bus.publish("STATE_ROBOT", state(t, [0.02, -0.012, 0.15]))   # 0.15 m above the reach centre
            t += 10_000
            time.sleep(0.002)
        node.join(timeout=10)
        bus.drain(0)         # what it published last (its final report), still in the queue
    finally:
        bus.close()          # ends the program's loop if it is still running
    assert rc == [0]
    assert {p.line_id for p in progress if p.completed} == {0, 1}
    assert progress[-1].n_completed == progress[-1].n_lines == 2
    assert len(targets) > 10 and any(m.tool_on for m in targets)
    counters = dict(zip(status[-1].counter_name, status[-1].counter_value))
    assert status[-1].process == "hhr-drawing-planner" and counters["lines_completed"] == 2
    # it reports what it reads, and reads no ground truth
    assert counters["sub:STATE_ROBOT"] > 0
    assert not [k for k in counters if k.startswith("sub:TRUTH_")]


def tip(utime, pos):
    m = msgs.rigid_body_t()
    m.utime, m.body, m.pos, m.quat, m.tracked = utime, "TIP", list(pos), [1.0, 0, 0, 0], True
    return m


def test_node_uses_the_measured_tip_and_holds_while_it_lags():
    cfg = load_config(None, ["planner.mode=user", "reach.tip_source=truth",
                             "reach.body_to_centre_m=[0.0, 0.0, -0.1]"])
    task = Task([Line("line", [[0, 0], [0.02, 0]])], WorkPlane())
    out = []
    dut = DrawingNode(cfg, task, lambda ch, m: out.append((ch, m)))
    # a tip stuck 10 mm off whatever the target is: the line never progresses
    t = 0
    for _ in range(300):
        dut.on_tip(tip(t, [0.01, 0.01, 0.0]))
        dut.on_state(state(t, [0.01, 0.0, 0.1]))
        t += 10_000
    assert dut.counters["tip_in"] == 300
    assert not [m for ch, m in out if ch == "LINE_PROGRESS"]
    # a stale tip (older than tip_timeout_s) is ignored: the clamped target stands in, drawing proceeds
    while not dut.done and t < 20_000_000:
        dut.on_state(state(t, [0.01, 0.0, 0.1]))
        t += 10_000
    assert dut.done
    last = [m for ch, m in out if ch == "EE_TARGET"][-1]
    assert not last.tool_on and last.pos[2] == __import__("pytest").approx(cfg.planner.lift_m)


def joints(utime, angle):
    m = msgs.joint_state2_t()
    m.utime, m.n, m.angle, m.vel = utime, 5, list(angle), [0.0] * 5
    return m


def test_model_tip_is_the_fk_of_the_robots_joints_composed_with_the_estimated_pose():
    """The default tip: FK of JOINT_STATE in the body frame, placed by STATE_ROBOT;
    a robot whose joints do not follow (stuck) makes no progress; with stale joints
    the robot is not ready: nothing is drawn."""
    from hhr import REPO_ROOT
    from hhr.kinematics.five_axis import FiveAxisGeometry, tip_in_body
    g = FiveAxisGeometry.from_toml(REPO_ROOT / "config/robots/five_axis.toml")
    stuck = [0.5, 0.5, 0.5, 0.0, 0.0]
    tip_b = tip_in_body(stuck, g)
    cfg = load_config(None, ["planner.mode=user"])
    assert cfg.reach.tip_source == "model"          # the default: what a real robot has
    # the reach centre 15 mm off the stuck tip, the line through the centre
    body = [0.0, 0.0, 0.3]
    tip_w = np.array(body) + tip_b
    cfg.reach.body_to_centre_m = list(tip_b + [0.0, 0.015, 0.0])
    c = tip_w + [0.0, 0.015, 0.0]
    task = Task([Line("line", [[c[0] - 0.01, c[1]], [c[0] + 0.01, c[1]]])],
                WorkPlane(origin=[0.0, 0.0, c[2]], ex=[1.0, 0.0, 0.0], ey=[0.0, 1.0, 0.0]))
    out = []
    dut = DrawingNode(cfg, task, lambda ch, m: out.append((ch, m)))
    seen = []
    real_step = dut.planner.step
    dut.planner.step = lambda t, tip, centre, ready: (seen.append(np.array(tip)), real_step(t, tip, centre, ready))[1]
    t = 0
    for _ in range(300):
        dut.on_joint_state(joints(t, stuck))
        dut.on_state(state(t, body))
        t += 10_000
    assert dut.counters["joint_in"] == 300 and dut.counters["tip_from_target"] == 0
    assert np.allclose(seen[-1], tip_w, atol=1e-9)
    assert not [m for ch, m in out if ch == "LINE_PROGRESS" and m.end_completion > m.start_completion]
    dut.on_joint_state(joints(t, [0.5, 0.5, float("nan"), 0.0, 0.0]))
    assert dut.counters["joint_rejected"] == 1 and "JOINT_STATE" in dut.message
    # stale joints: the tip is unknown, so the robot is not ready and nothing is drawn (the old
    # fallback took the target for the tip and drew the line with the arm wherever it was)
    n_prog = len([m for ch, m in out if ch == "LINE_PROGRESS"])
    for _ in range(2000):
        dut.on_state(state(t, body))
        t += 10_000
    assert not dut.done and dut.counters["tip_from_target"] == 0
    assert dut.counters["not_ready_no_joints"] >= 1990   # (after tip_timeout_s)
    assert len([m for ch, m in out if ch == "LINE_PROGRESS"]) == n_prog
    assert not [m for ch, m in out[-1000:] if ch == "EE_TARGET" and m.tool_on]


def test_oracle_tip_is_named():
    cfg = load_config(None, ["reach.tip_source=truth"])
    dut = DrawingNode(cfg, Task([Line("line", [[0, 0], [0.02, 0]])], WorkPlane()), lambda ch, m: None)
    assert dut.counters["oracle_truth_tip"] == 1
    dut.on_tip(tip(0, [0.0, 0.0, 0.0]))
    dut.on_state(state(0, [0.0, 0.0, 0.1]))
    assert dut.counters["tip_in"] == 1 and dut.counters["tip_from_target"] == 0
    p = subprocess.run([sys.executable, "-m", "hhr.drawing.process", "--set", "reach.tip_source=guess"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "tip_source" in p.stderr


def test_the_pen_goes_down_only_after_the_pose_has_settled_and_lifts_when_the_filter_resets():
    """READY needs STATUS_OK for reach.settle_s; a reset mid-line lifts the pen off it."""
    cfg = load_config(None, ["planner.mode=user", "reach.tip_source=truth", "reach.settle_s=0.5",
                             "reach.body_to_centre_m=[0.0, 0.0, -0.1]"])
    task = Task([Line("line", [[0, 0], [0.02, 0]])], WorkPlane())
    out = []
    dut = DrawingNode(cfg, task, lambda ch, m: out.append((ch, m)))

    def run(t, n, status=1):
        for _ in range(n):
            last = [m for ch, m in out if ch == "EE_TARGET"]
            dut.on_tip(tip(t, last[-1].pos if last else [0.01, 0.0, 0.005]))   # a tip that follows
            dut.on_state(state(t, [0.01, 0.0, 0.1], status))
            t += 10_000
        return t
    t = run(0, 10, status=0)                   # initialising
    t = run(t, 45)                             # OK for 0.45 s: not settled
    assert not [m for ch, m in out if ch == "EE_TARGET" and m.tool_on]
    assert dut.counters["not_ready_settling"] == 45
    t = run(t, 100)                            # settled: lowered and drawing
    assert [m for ch, m in out if ch == "EE_TARGET" and m.tool_on]
    assert dut.planner.phase.value == "draw"
    s0 = dut.store.progress[0].s
    t = run(t, 5, status=3)                    # the filter resets: pen up, the line kept
    assert dut.planner.phase.value == "transit" and dut.planner.n_lifts == 1
    t = run(t, 20)                             # OK again but not settled: not lowered, no progress
    assert dut.store.progress[0].s == s0 and not out[-1][1].tool_on
    t = run(t, 100)                            # settled again: drawing
    assert dut.planner.phase.value == "draw" and [m for ch, m in out if ch == "EE_TARGET"][-1].tool_on
    drawn = lambda: dut.store.progress[0].s + dut.store.progress[0].e   # noqa: E731 (from either end)
    s1 = drawn()
    t = run(t, 3, status=2)                    # mocap stale: not ready (IK holds), no progress
    assert drawn() == s1
    t = run(t, 2)                              # OK again: the filter kept its estimate, no new settling
    assert drawn() > s1
    t = run(t, 3000)
    assert dut.done and dut.planner.n_reentries == 0
