"""Both tactical planners' choices on hand-made layouts (thesis Figures 8.2, 8.3),
and Algorithm 6: transit pen up, draw at the fixed speed, split and re-enter."""
import numpy as np
import pytest

from hhr.drawing.planner import Phase, PlannerConfig, TacticalPlanner, bias_points_plane, choose
from hhr.drawing.store import LineStore
from hhr.drawing.task import Line, Task

Z = 0.0


def w(x, y):
    return np.array([x, y, Z])


def seg(a, b):
    return Line("line", [a, b])


def layout(*ends, far=(0.3, 0.3)):
    """Lines whose first end is given and whose other end is far away (so only the given end competes)."""
    return LineStore(Task([seg(e, far) for e in ends]))


def test_user_control_figure_8_2_weights_reach_centre_against_end_effector():
    # E at the origin, C 30 mm to the right; P2 near E but away from C, P1 between E and C
    store = layout((-0.010, 0.0), (0.020, 0.005))
    E, C = w(0, 0), w(0.03, 0)
    cfg = PlannerConfig(mode="user", reach_radius_m=0.2, f_user=0.5)
    assert choose(store, cfg, E, C) == (1, True)        # P1: nearer C
    cfg.f_user = 0.0
    assert choose(store, cfg, E, C) == (0, True)        # pure nearest to the pen: P2


def test_user_control_prefers_lines_inside_the_reach():
    # D is nearer by eq. 8.1 but outside the reach sphere; A is inside
    store = layout((0.06, 0.0), (-0.03, 0.0))
    E, C = w(0.035, 0), w(0, 0)
    cfg = PlannerConfig(mode="user", reach_radius_m=0.04, f_user=0.5)
    assert choose(store, cfg, E, C) == (1, True)
    # with nothing reachable left, the nearest by the metric is taken
    store.take(1)
    assert choose(store, cfg, E, C) == (0, True)


def test_robot_control_figure_8_3_bias_points_at_the_right():
    # W_1..W_7 on a vertical line at x = 0.3; P1 next to E, P2 further right
    store = LineStore(Task([seg((0.01, 0.0), (0.01, -0.3)), seg((0.15, 0.0), (0.15, -0.3))]))
    W = np.column_stack([np.full(7, 0.3), np.linspace(-0.1, 0.1, 7), np.zeros(7)])
    E = w(0, 0)
    cfg = PlannerConfig(mode="robot", f_robot=0.9)
    assert choose(store, cfg, E, E, W) == (1, True)     # strict right to left: P2
    cfg.f_robot = 0.05
    assert choose(store, cfg, E, E, W) == (0, True)     # mostly local: P1


def test_built_in_bias_layouts():
    store = LineStore(Task([seg((0, 0), (0.2, 0.1))]))
    cfg = PlannerConfig(bias="right_to_left", n_bias=7, bias_margin_m=0.05)
    W = bias_points_plane(store, cfg)
    assert W.shape == (7, 2) and np.allclose(W[:, 0], 0.25, atol=1e-3)
    assert W[:, 1].min() == pytest.approx(0, abs=1e-3) and W[:, 1].max() == pytest.approx(0.1, abs=1e-3)
    cfg = PlannerConfig(bias="ring", n_bias=12)
    R = np.linalg.norm(bias_points_plane(store, cfg) - [0.1, 0.05], axis=1)
    assert np.allclose(R, R[0]) and R[0] > np.hypot(0.1, 0.05)
    with pytest.raises(ValueError):
        PlannerConfig(bias="points").validate()
    with pytest.raises(ValueError):
        PlannerConfig(mode="both").validate()


def test_ring_bias_works_outside_in():
    # a line at the centre and one at the edge of the design; pen at the centre
    store = LineStore(Task([seg((0.1, 0.1), (0.11, 0.1)), seg((0.0, 0.0), (0.01, 0.0)),
                            seg((0.2, 0.2), (0.19, 0.2))]))
    cfg = PlannerConfig(mode="robot", bias="ring", n_bias=12, f_robot=0.8)
    W = store.task.plane.to_world(bias_points_plane(store, cfg))
    line, _ = choose(store, cfg, w(0.1, 0.1), w(0.1, 0.1), W)
    assert line in (1, 2)
    # eq. 8.2's mean over a ring is smallest at the ring's centre: inside out
    cfg.bias_metric = "mean"
    assert choose(store, cfg, w(0.1, 0.1), w(0.1, 0.1), W)[0] == 0


def run(planner, centre_at, t_end, dt=0.01, until=lambda: False):
    """Drive the planner with an ideal tip that reaches the target inside the reach sphere."""
    R = planner.cfg.reach_radius_m
    tip = planner.pen.copy()
    log = []
    t = 0.0
    while t <= t_end and planner.phase != Phase.DONE and not until():
        C = centre_at(t)
        out = planner.step(t, tip, C)
        d = out.pos - C
        n = np.linalg.norm(d)
        tip = out.pos if n <= R else C + d * (R / n)
        log.append((t, out, planner.phase))
        t += dt
    return log


def test_algorithm_6_splits_a_line_leaving_the_reach_and_re_enters_it():
    # one 60 mm line; the reach (r = 20 mm) first covers only its left part
    store = LineStore(Task([seg((-0.01, 0.0), (0.05, 0.0))]))
    cfg = PlannerConfig(mode="user", reach_radius_m=0.02, reach_margin_m=0.002, f_user=0.0, join_m=0.003)
    dut = TacticalPlanner(store, cfg, start_pos=w(-0.01, 0.0))
    log = run(dut, lambda t: w(0.0, 0.0), t_end=5.0, until=lambda: dut.n_reentries > 0)
    # drawn from the start up to the reach boundary at x = 0.018: s = 28 / 60
    p = store.progress[0]
    assert p.s == pytest.approx(0.028 / 0.06, abs=1e-4) and p.e == 0.0 and not p.completed
    assert dut.n_reentries == 1 and dut.phase == Phase.SELECT
    # the remaining part was re-entered with its own ends
    assert 0 in store.tree and 1 in store.tree
    assert store.tree.position(0) == pytest.approx(w(0.018, 0.0), abs=1e-6)
    assert store.tree.position(1) == pytest.approx(w(0.05, 0.0), abs=1e-12)
    # progress events only ever grow
    s = [e[1] for _, out, _ in log for e in out.events]
    assert s == sorted(s) and len(s) > 10
    # with the hand still, the line left at the reach boundary is not taken and dropped
    # again every step (hysteresis): the planner waits, pen up, above its entry
    wait = run(dut, lambda t: w(0.0, 0.0), t_end=3.0)
    assert dut.n_reentries == 1 and dut.phase == Phase.TRANSIT and not wait[-1][1].tool_on
    # the hand moves right: the line is taken again and completed
    dut2_log = run(dut, lambda t: w(0.033, 0.0), t_end=10.0)
    assert dut.phase == Phase.DONE and store.progress[0].completed
    assert dut2_log[-1][1].events[-1][3] is True


def test_drawing_speed_pen_down_and_transit_pen_up():
    store = LineStore(Task([seg((0.0, 0.0), (0.02, 0.0)), seg((0.03, 0.01), (0.05, 0.01))]))
    cfg = PlannerConfig(mode="user", reach_radius_m=0.1, draw_speed_mps=0.01, transit_speed_mps=0.1,
                        lift_m=0.005, f_user=0.0)
    dut = TacticalPlanner(store, cfg, start_pos=w(0.0, 0.0))
    log = run(dut, lambda t: w(0.025, 0.0), t_end=20.0)
    assert dut.phase == Phase.DONE
    draw = [(t, o) for t, o, ph in log if o.tool_on]
    # pen-down moves at the drawing speed (10 mm/s at 100 Hz: 0.1 mm per step)
    steps = [np.linalg.norm(b.pos - a.pos) for (_, a), (_, b) in zip(draw, draw[1:])]
    assert np.median(steps) == pytest.approx(1e-4, rel=1e-3)
    # the transit between the two lines is pen up and lifted off the plane
    up = [o for _, o, ph in log if ph == Phase.TRANSIT]
    assert up and not any(o.tool_on for o in up)
    assert max(o.pos[2] for o in up) == pytest.approx(0.005)
    assert all(np.allclose(o.axis, [0, 0, -1]) for _, o, _ in log)
    # finish time = lower bound (40 mm at 10 mm/s) + a transit of about 0.02 m + 2 lifts
    t_done = log[-1][0]
    assert 4.0 < t_done < 4.0 + 0.5
    assert dut.n_transits == 2   # to the first line, then to the second


def follow(planner, t0, t_end, ready, tip=None, dt=0.01):
    """Steps from t0 with the tip following the target one step behind (or fixed at ``tip``);
    ``ready(t)`` says whether the robot reports ready."""
    log, t = [], t0
    ee = planner.pen.copy() if tip is None else np.asarray(tip, float)
    while t <= t_end and planner.phase != Phase.DONE:
        out = planner.step(t, ee, w(0.0, 0.0), ready(t))
        if tip is None:
            ee = out.pos
        log.append((t, out, planner.phase))
        t += dt
    return log, t


def test_the_pen_is_lowered_only_with_the_robot_ready_and_the_tip_over_the_entry():
    store = LineStore(Task([seg((0.0, 0.0), (0.02, 0.0))]))
    cfg = PlannerConfig(mode="user", reach_radius_m=0.1, draw_speed_mps=0.01, transit_speed_mps=0.1,
                        lift_m=0.005, tip_tol_m=0.003)
    dut = TacticalPlanner(store, cfg, start_pos=w(0.01, 0.01))
    # not ready: it goes over the entry pen up and waits there
    log, t = follow(dut, 0.0, 2.0, lambda t: False)
    assert not any(o.tool_on for _, o, _ in log) and dut.phase == Phase.TRANSIT
    assert log[-1][1].pos == pytest.approx(w(0.0, 0.0) + [0, 0, 0.005])
    assert dut.waits_to_lower > 100 and not store.progress[0].s
    # ready, but the tip is stuck 10 mm away: still not lowered
    log, t = follow(dut, t, 4.0, lambda t: True, tip=w(0.01, 0.0) + [0, 0, 0.005])
    assert not any(o.tool_on for _, o, _ in log) and dut.phase == Phase.TRANSIT
    # ready with the tip following: lowered, drawn, done
    log, t = follow(dut, t, 10.0, lambda t: True)
    assert dut.phase == Phase.DONE and store.progress[0].completed
    first_down = next(o for _, o, _ in log if o.tool_on)
    assert first_down.pos == pytest.approx(w(0.0, 0.0), abs=1e-9)


def test_not_ready_while_drawing_holds_the_line_then_lifts_off_it_and_lowers_again_when_ready():
    store = LineStore(Task([seg((0.0, 0.0), (0.02, 0.0))]))
    cfg = PlannerConfig(mode="user", reach_radius_m=0.1, draw_speed_mps=0.01, transit_speed_mps=0.1,
                        lift_m=0.005, lift_after_s=0.25)
    dut = TacticalPlanner(store, cfg, start_pos=w(0.0, 0.0))
    log, t = follow(dut, 0.0, 0.6, lambda t: True)
    s0 = store.progress[0].s
    assert dut.phase == Phase.DRAW and 0 < s0 < 1
    # not ready: no progress; pen down on the line until lift_after_s, then up over the same point
    log, t = follow(dut, t, t + 1.0, lambda t: False)
    assert store.progress[0].s == s0 and not any(o.events for _, o, _ in log)
    held = [o for tt, o, _ in log if tt < log[0][0] + 0.24]
    assert held and all(o.tool_on for o in held)
    assert dut.n_lifts == 1 and dut.phase == Phase.TRANSIT and not log[-1][1].tool_on
    p = store.point_world(0, s0)
    assert log[-1][1].pos == pytest.approx(p + [0, 0, 0.005], abs=1e-9)
    # ready again: lowered onto the same point and the same line goes on (not re-entered)
    log, t = follow(dut, t, t + 10.0, lambda t: True)
    assert dut.phase == Phase.DONE and store.progress[0].completed and dut.n_reentries == 0
    assert next(o for _, o, _ in log if o.tool_on).pos == pytest.approx(p, abs=1e-9)
