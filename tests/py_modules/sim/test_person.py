"""The simulated person (hhr.sim.person) in hhr-sim's world: who chooses the path.

Closed loop without a bus: hhr-sim's World (the person moving the body) and the
real TacticalPlanner, joined as the drawing-sim rig joins them (EE_TARGET and
LINE_PROGRESS to the world, the reach centre from the body pose to the
planner), with an ideal tip clamped to the reach. Five strokes lie in a row,
wider apart than the reach, so the order they are finished in says whose
tactical plan was drawn (thesis ch. 8.2.3 vs 8.2.4).
"""
import numpy as np
import pytest

from hhr import msgs
from hhr import rotation as rot
from hhr.config import ConfigError, from_dict, load
from hhr.drawing.planner import Phase, TacticalPlanner
from hhr.drawing.config import load_config
from hhr.drawing.planner import clamp_to_reach
from hhr.drawing.store import LineStore
from hhr.sim import person
from hhr.sim.world import SimConfig, World

XS_MM = (0, 50, 100, 150, 200)   # the strokes' plane x (left to right), 20 mm tall each


def _design(tmp_path):
    lines = "\n".join(f'<line x1="{x}" y1="10" x2="{x}" y2="30" stroke="black"/>' for x in XS_MM)
    p = tmp_path / "row.svg"
    p.write_text(f'<svg xmlns="http://www.w3.org/2000/svg" width="220mm" height="40mm" viewBox="0 0 220 40">'
                 f'{lines}</svg>')
    return [f'task.svg="{p}"', "task.svg_m_per_unit=0.001"]


def _run(repo, tmp_path, planner_mode, hand, t_max=120.0):
    """Completion order (line ids) of the closed loop, and the world."""
    drawing_set = _design(tmp_path)
    # eq. 8.2 near strict: the robot keeps to its right-to-left order over nearby lines
    dcfg = load_config(repo / "config/drawing.toml", drawing_set + ["planner.f_robot=0.95"])
    task = dcfg.build_task(repo)
    store = LineStore(task)
    pcfg = dcfg.planner_for(planner_mode)
    # a 200 Hz IMU tick is enough for the hand (2.5 Hz arm) and five times cheaper
    over = ["robot.kind=\"none\"", f"hand.path=\"{hand.get('path', 'steer')}\"", "imu.rate_hz=200.0"]
    cfg = load(SimConfig, repo / "config/sim/drawing.toml", over)
    if cfg.hand.path == "user":
        cfg.hand.user = person.UserPlan(drawing="config/drawing.toml", drawing_set=drawing_set,
                                        order=hand.get("order", "left_to_right"), pen_weight=hand.get("pen_weight", 0.0))
    # start above the middle stroke
    mid = task.plane.to_world(np.array([0.1, -0.02]))
    off = rot.qrotate(rot.quat_from_euler_zyx(*cfg.hand.attitude_rpy[::-1]), cfg.hand.steer_offset)
    cfg.hand.centre = tuple(float(m - o) for m, o in zip(mid, off))
    w = World(cfg)

    def centre():
        return np.add(w.pos, rot.qrotate(w.quat, dcfg.reach.body_to_centre_m))

    planner = TacticalPlanner(store, pcfg, start_pos=centre() + pcfg.lift_m * task.plane.normal)
    tip = planner.pen.copy()
    order = []
    every = round(cfg.imu.rate_hz / 100.0)          # the planner at 100 Hz
    while w.t < t_max and planner.phase != Phase.DONE:
        w.step()
        if w.tick % every:
            continue
        c = centre()
        out = planner.step(w.t, tip, c)
        tip = clamp_to_reach(out.pos, c, pcfg.reach_radius_m)
        target = msgs.ee_target2_t()
        target.utime, target.pos, target.axis, target.tool_on = w.utime, list(out.pos), list(out.axis), out.tool_on
        w.on_ee_target(target)
        for line, s, e, done in out.events:
            p = msgs.line_progress2_t()
            p.utime, p.line_id, p.start_completion, p.end_completion, p.completed = w.utime, line, s, e, done
            p.n_lines, p.n_completed = store.n, store.n_completed
            w.on_line_progress(p)
            if done and line not in order:
                order.append(line)
    assert planner.phase == Phase.DONE, f"not done in {t_max} s: {order}"
    print(f"{planner_mode} {hand}: {_line_x(order)} in {w.t:.1f} s")
    return order, w


def _line_x(order):
    return [XS_MM[i] for i in order]


def test_under_robot_control_the_planner_chooses_right_to_left(repo, tmp_path):
    order, _ = _run(repo, tmp_path, "robot", {"path": "steer"})
    assert _line_x(order) == sorted(XS_MM, reverse=True)


@pytest.mark.parametrize("rule", ["left_to_right", "right_to_left"])
def test_under_user_control_the_person_chooses_the_order(repo, tmp_path, rule):
    """The same planner (eq. 8.1, user mode), two people: each one's own order is drawn."""
    order, w = _run(repo, tmp_path, "user", {"path": "user", "order": rule})
    assert _line_x(order) == sorted(XS_MM, reverse=(rule == "right_to_left"))
    assert w.counters["line_progress"] > 0 and w.counters["bad_line_progress"] == 0
    assert w.person.all_done          # the person saw the whole design drawn


def test_the_user_control_person_does_not_follow_the_pen_target(repo, tmp_path):
    """Told by EE_TARGET to go right, a left-to-right person still goes to the leftmost work."""
    drawing_set = _design(tmp_path)
    cfg = load(SimConfig, repo / "config/sim/drawing.toml",
               ["robot.kind=\"none\"", "hand.path=\"user\"", "hand.error.pos_dev_m=0.0", "hand.error.rot_dev_rad=0.0"])
    cfg.hand.user = person.UserPlan(drawing_set=drawing_set)
    w = World(cfg)
    plane = w.person.plane
    target = msgs.ee_target2_t()
    target.pos, target.axis = list(plane.to_world(np.array([0.2, -0.02]))), [0, 0, -1]
    for _ in range(4000):
        w.on_ee_target(target)
        w.step()
    reach2, _ = plane.to_plane(np.add(w.pos, rot.qrotate(w.quat, cfg.hand.steer_offset)))
    assert abs(reach2[0] - 0.0) < 0.045, reach2      # over the leftmost stroke's region
    assert abs(reach2[0] - 0.2) > 0.1


def test_work_goal_orders():
    pts = np.array([[0.0, 0.0], [0.01, 0.0], [0.2, 0.0]])
    assert person.work_goal(pts, [0.2, 0.0], 0.04, "nearest") == pytest.approx([0.2, 0.0])
    assert person.work_goal(pts, [0.2, 0.0], 0.04, "left_to_right") == pytest.approx([0.005, 0.0])
    # a long line: its left end stays in the inner half of the reach
    line = np.column_stack([np.linspace(0.0, 0.1, 101), np.zeros(101)])
    assert person.work_goal(line, [0.1, 0.0], 0.04, "left_to_right") == pytest.approx([0.02, 0.0])
    assert person.work_goal(pts, [0.0, 0.0], 0.04, "right_to_left") == pytest.approx([0.2, 0.0])
    assert person.work_goal(np.zeros((0, 2)), [0.1, 0.1], 0.04) == pytest.approx([0.1, 0.1])


def test_bad_user_plans_and_progress_are_refused(repo, tmp_path):
    with pytest.raises(ConfigError, match=r"config.hand.user: order 'zigzag'"):
        from_dict(SimConfig, {"hand": {"path": "user", "user": {"order": "zigzag"}}})
    with pytest.raises(ConfigError, match="hand.user.drawing 'nope.toml'"):
        World(from_dict(SimConfig, {"hand": {"path": "user", "user": {"drawing": "nope.toml"}}}))
    cfg = from_dict(SimConfig, {"hand": {"path": "user", "user": {"drawing_set": _design(tmp_path)}}})
    w = World(cfg)
    p = msgs.line_progress2_t()
    p.line_id, p.n_lines, p.start_completion, p.end_completion = 7, 5, 0.5, 0.0   # no line 7 in the design
    w.on_line_progress(p)
    p.line_id, p.start_completion = 1, float("nan")
    w.on_line_progress(p)
    assert w.counters["bad_line_progress"] == 2 and w.person.store.n_completed == 0
