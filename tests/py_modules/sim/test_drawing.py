"""The closed-loop harness: a simulated hand, an ideal tip and the real planner finish a task."""
import numpy as np
import pytest

from hhr.drawing.planner import PlannerConfig
from hhr.drawing.planner import clamp_to_reach
from hhr.sim.drawing import simulate
from hhr.sim.person import EXPERT, NOVICE
from hhr.drawing.task import text_task


def test_ideal_tip_is_clamped_to_the_reach_sphere():
    c = np.zeros(3)
    assert clamp_to_reach(np.array([0.01, 0, 0]), c, 0.04) == pytest.approx([0.01, 0, 0])
    assert clamp_to_reach(np.array([0.1, 0, 0]), c, 0.04) == pytest.approx([0.04, 0, 0])


@pytest.mark.parametrize("mode", ["robot", "user"])
def test_expert_and_novice_finish_a_short_task_in_both_modes(mode):
    task = text_task("HI", cap_height_m=0.05)        # 5 strokes over ~60 mm: wider than the reach
    cfg = PlannerConfig(mode=mode)
    expert = simulate(task, cfg, EXPERT, seed=3)
    novice = simulate(task, cfg, NOVICE, seed=3)
    assert expert.finish_s is not None and novice.finish_s is not None
    assert expert.finish_s >= expert.lower_bound_s   # nothing beats drawing without a break
    assert expert.finish_s < 1.5 * expert.lower_bound_s
    assert expert.track_mean_m < 1e-3                 # the ideal tip is on the target while drawing
