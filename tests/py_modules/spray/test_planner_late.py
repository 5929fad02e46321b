"""A planner that runs late degrades instead of sending stale commands: no valve event
before the moment of sending, a decision past its own first layer is not sent (the last
plan's next segment is, valve shut), costly decisions shorten the horizon, and every one
of these is counted."""
import numpy as np
import pytest

from hhr.spray import common, config as C
from hhr.spray.planner_process import BusClock, PlannerCore, trim_schedule

Q = (np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0)


@pytest.fixture(scope="module")
def target():
    cfg = C.load(None, ["target.mesh=plate", "target.pos_m=[0.5, 0.0, 1.0]"])
    return common.world_target(cfg)


class FakeClock:
    """Bus time that a decision 'takes': each call after the pose adds ``cost_us``."""

    def __init__(self):
        self.now, self.cost_us, self.calls = 0, 0, 0

    def at(self, utime, cost_us):
        self.now, self.cost_us, self.calls = utime, cost_us, 0

    def __call__(self):
        t = self.now + self.calls * self.cost_us
        self.calls += 1
        return t


def _core(target, clock, **over):
    sets = ["process.mode=auto", "target.mesh=plate"] + [f"{k}={v}" for k, v in over.items()]
    core = PlannerCore(C.load(None, sets), target, clock=clock)
    core.on_trigger(True)
    return core


def _step(core, clock, k, cost_us, y0=0.05):
    now = 1_000_000 + k * 100_000
    core.on_joint(now, 0.0, 0.0)
    clock.at(now, cost_us)
    return now, core.on_pose(now, (0.30, y0 - 0.015 * k, 1.0), Q, (0.0, -0.15, 0.0))


def test_trim_schedule_restates_the_valve_at_the_moment_of_sending():
    assert trim_schedule([100, 300], [200, 400], 250) == ([300], [250, 400], True)
    assert trim_schedule([100], [500], 250) == ([250], [500], True)
    assert trim_schedule([300], [400], 250) == ([300], [400], False)
    assert trim_schedule([], [100], 250) == ([], [250], True)


def test_on_time_decisions_are_not_counted_late(target):
    clock = FakeClock()
    core = _core(target, clock)
    for k in range(6):
        now, (g, arrive, on, off) = _step(core, clock, k, cost_us=2_000)
        assert min(on + off) >= now
    assert core.counters["decisions"] == 6
    for name in ("decisions_late", "decisions_late_dropped", "decisions_skipped_late", "decisions_short_horizon"):
        assert core.counters[name] == 0


def test_a_late_schedule_starts_when_it_is_sent_and_is_counted(target):
    clock = FakeClock()
    core = _core(target, clock)
    for k in range(8):
        now, (g, arrive, on, off) = _step(core, clock, k, cost_us=30_000)   # 30 ms per clock reading
        sent = now + 2 * 30_000           # start, end, then the reading at sending
        assert min(on + off) >= sent      # nothing for a time already past
        assert min(on + off) == sent      # the valve state is restated at that moment
    assert core.counters["decisions_late"] == 8
    assert core.gauges["late_us_last"] == 60_000


def test_a_decision_past_its_first_layer_is_not_sent_and_its_paint_not_predicted(target):
    clock = FakeClock()
    core = _core(target, clock)
    for k in range(3):
        _step(core, clock, k, cost_us=1_000)
    plan = core.last_plan[1]
    paint = core.paint.copy()
    now, (g, arrive, on, off) = _step(core, clock, 3, cost_us=120_000)   # out 120 ms after its pose
    assert on == [] and off and min(off) >= now + 120_000               # shut, not in the past
    assert core.counters["decisions_late_dropped"] == 1
    assert np.array_equal(core.paint, paint)                             # nothing predicted
    assert abs(g) <= 0.07 + 1e-12
    # the next pose, already older than a layer when it is picked up: not decided at all;
    # the carriage goes to the last plan's next point, valve shut
    before = core.counters["decisions"]
    plan = core.last_plan[1]
    now = 1_000_000 + 4 * 100_000
    core.on_joint(now, 0.0, 0.0)
    clock.at(now + 110_000, 1_000)
    g, arrive, on, off = core.on_pose(now, (0.30, 0.05 - 0.06, 1.0), Q, (0.0, -0.15, 0.0))
    assert core.counters["decisions"] == before
    assert core.counters["decisions_skipped_late"] == 1
    assert g == pytest.approx(float(plan[2]))
    assert on == [] and min(off) >= now + 110_000
    # and the next pose on time is decided again (one costly decision does not stop it)
    _, out = _step(core, clock, 5, cost_us=1_000)
    assert core.counters["decisions"] == before + 1 and core.counters["decisions_skipped_late"] == 1


def test_costly_decisions_shorten_the_horizon_and_cheap_ones_restore_it(target):
    clock = FakeClock()
    core = _core(target, clock, **{"process.decision_budget_s": 0.02})
    for k in range(4):
        _step(core, clock, k, cost_us=30_000)            # 30 ms > the 20 ms budget
    assert core.horizon < core.cfg.planner.horizon_steps
    assert core.horizon >= core.cfg.process.min_horizon_steps
    assert core.counters["decisions_short_horizon"] >= 1
    assert len(core.last_decision.levels) == core.horizon < 7      # the last one was planned shorter
    for k in range(4, 30):
        _step(core, clock, k, cost_us=500)
    assert core.horizon == core.cfg.planner.horizon_steps
    assert core.gauges["horizon_steps"] == core.horizon


def test_bus_clock_follows_message_time_at_the_bus_rate():
    wall = [100.0]
    clock = BusClock(wall=lambda: wall[0])
    assert clock() == 0
    clock.saw(5_000_000)
    wall[0] += 0.5
    assert clock() == 5_500_000
    wall[0] += 0.6
    clock.saw(5_000_000 + 2_200_000)          # bus ran at 2x over the last 1.1 s
    assert clock.rate == pytest.approx(2.0)
    wall[0] += 0.1
    assert clock() == 7_400_000
    clock.saw(1)                              # an older message does not move it back
    assert clock() == 7_400_000


def test_config_rejects_bad_lateness_settings():
    with pytest.raises(Exception, match="decision_budget_s"):
        C.load(None, ["process.decision_budget_s=0"])
    with pytest.raises(Exception, match="min_horizon_steps"):
        C.load(None, ["process.min_horizon_steps=0"])


def test_a_carriage_state_gone_stale_holds_the_carriage_with_the_valve_shut(target):
    """The carriage's JOINT_STATE stops (the robot's link is down) while poses still come: after
    process.stale_s the planner decides nothing, holds the carriage where it was last seen and keeps
    the valve shut; a fresh JOINT_STATE resumes the decisions."""
    core = _core(target, None)
    core.on_joint(1_000_000, 0.02, 0.0)
    outs = [(t, core.on_pose(t, (0.30, 0.05, 1.0), Q, (0.0, -0.15, 0.0))) for t in range(1_000_000, 2_000_000, 100_000)]
    stale = [(t, o) for t, o in outs if t - 1_000_000 > core.cfg.process.stale_s * 1e6]
    assert stale and core.counters["held_unsafe"] == len(stale)
    assert all(g == 0.02 and on == [] for _, (g, _, on, off) in stale)
    n = core.counters["decisions"]
    core.on_joint(2_000_000, 0.02, 0.0)
    core.on_pose(2_000_000, (0.30, 0.05, 1.0), Q, (0.0, -0.15, 0.0))
    assert core.counters["decisions"] == n + 1
