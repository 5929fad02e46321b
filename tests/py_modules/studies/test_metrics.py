"""Metrics against hand-computed cases."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hhr.studies import metrics as m


def straight(offset=(0.0, 0.0, 0.05), speed=0.3, rate=100.0, length=0.6):
    """A straight sweep along +y at `speed`, displaced by `offset` from the line y-axis at x=0.5, z=1."""
    n = int(round(length / speed * rate)) + 1
    t = np.arange(n) / rate
    pos = np.column_stack([np.full(n, 0.5), -0.3 + speed * t, np.full(n, 1.0)]) + np.asarray(offset)
    return t, pos


def yaw_quat(yaw, n):
    return np.tile([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], (n, 1))


def test_eq_5_1_distance_from_line():
    # S=(0,0,0), E=(2,0,0): the point (1, 3, 4) is 5 from the line
    assert m.line_distance([[1.0, 3.0, 4.0], [5.0, 0.0, 0.0]], [0, 0, 0], [2, 0, 0]) == pytest.approx([5.0, 0.0])
    with pytest.raises(ValueError, match="same point"):
        m.line_distance([[1.0, 0, 0]], [0, 0, 0], [0, 0, 0])


def test_straight_trajectory_at_known_offset_and_speed():
    t, pos = straight(offset=(0.0, 0.0, 0.05), speed=0.25)
    q = yaw_quat(0.0, len(t))
    dut = m.compliance_metrics(t, pos, q, [0.5, -0.3, 1.0], [0.5, 0.3, 1.0], 0.3, [1, 0, 0], window_s=0.1)
    assert dut["abs_position_mm"] == pytest.approx(50.0)
    assert dut["rel_position_mm"] == pytest.approx(0.0, abs=1e-6)   # it is straight
    assert dut["trajectory_speed_mm_s"] == pytest.approx(50.0)     # 250 vs 300 mm/s
    assert dut["instant_speed_mm_s"] == pytest.approx(50.0)
    assert dut["abs_orientation_rad"] == pytest.approx(0.0, abs=1e-9)
    assert dut["rel_orientation_rad"] == pytest.approx(0.0, abs=1e-9)  # x axis orthogonal to +y travel


def test_relative_error_of_a_bent_path():
    # two points at +-d off the best-fit line... a zig-zag of amplitude 1 cm around y-axis
    y = np.linspace(0, 1, 101)
    x = np.where(np.arange(101) % 2 == 0, 0.01, -0.01)
    pos = np.column_stack([x, y, np.zeros(101)])
    assert m.rel_position_error(pos) == pytest.approx(0.01, rel=1e-3)
    c, d = m.best_fit_line(pos)
    assert abs(d[1]) == pytest.approx(1.0, abs=1e-3)


def test_speed_errors_eq_5_2_and_5_3_differ_for_varying_speed():
    # half the time at 0.2, half at 0.4 m/s: mean speed is on target (eq 5.2 = 0)
    # but every instant is 0.1 m/s off (eq 5.3 = 0.1)
    dt = 0.01
    v = np.r_[np.full(100, 0.2), np.full(100, 0.4)]
    y = np.r_[0.0, np.cumsum(v * dt)]
    t = np.arange(len(y)) * dt
    pos = np.column_stack([np.zeros_like(y), y, np.zeros_like(y)])
    assert m.trajectory_speed_error(t, pos, 0.3) == pytest.approx(0.0, abs=1e-12)
    assert m.instant_speed_error(t, pos, 0.3) == pytest.approx(0.1)


def test_orientation_errors():
    t, pos = straight(offset=(0, 0, 0))
    q = yaw_quat(0.2, len(t))        # tool x axis yawed 0.2 rad from the requested +x
    assert m.abs_orientation_error(q, [1, 0, 0], [1, 0, 0]) == pytest.approx(0.2)
    # travel along +y: the x axis yawed by 0.2 is 0.2 rad off orthogonal
    assert m.rel_orientation_error(t, pos, q, [1, 0, 0]) == pytest.approx(0.2)
    # pitch does not change the relative error about the travel direction... a roll about y does not either
    roll_y = np.tile([math.cos(0.1), 0.0, math.sin(0.1), 0.0], (len(t), 1))
    assert m.rel_orientation_error(t, pos, roll_y, [1, 0, 0]) == pytest.approx(0.0, abs=1e-9)
    assert m.abs_orientation_error(roll_y, [1, 0, 0], [1, 0, 0]) == pytest.approx(0.2)


def test_clip_to_line_ignores_the_lead_in():
    t, pos = straight(offset=(0, 0, 0.02))
    # a lead-in far away before the line start (projection < 0) must not count
    lead_t = np.arange(-50, 0) / 100.0
    lead = np.tile([0.5, -0.5, 1.3], (50, 1))
    tt, pp = np.r_[lead_t, t], np.r_[lead, pos]
    dut = m.compliance_metrics(tt, pp, yaw_quat(0, len(tt)), [0.5, -0.3, 1.0], [0.5, 0.3, 1.0], 0.3, [1, 0, 0])
    assert dut["abs_position_mm"] == pytest.approx(20.0)


def test_metric_inputs_are_checked():
    with pytest.raises(ValueError, match=r"pos: expected shape \(N, 3\)"):
        m.abs_position_error(np.zeros((4, 2)), [0, 0, 0], [1, 0, 0])
    with pytest.raises(ValueError, match="times must increase"):
        m.speeds([0, 0, 1], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        m.rel_position_error([[0, 0, 0], [np.nan, 0, 0]])


def test_cell_mse_in_bounding_box():
    centroids = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [5, 0, 0]], float)
    required = np.array([1.0, 0.0, 1.0, 0.0])   # targets at x=0 and x=2: box x in [0, 2]
    paint = np.array([0.5, 0.3, 1.0, 2.0])      # the far cell (x=5) is outside the box
    box = m.bbox_mask(centroids, required)
    assert box.tolist() == [True, True, True, False]
    assert m.cell_mse(paint, required, box) == pytest.approx((0.25 + 0.09 + 0.0) / 3)
    assert m.cell_mse(paint, required) == pytest.approx((0.25 + 0.09 + 0 + 4) / 4)


def test_completion_time_10_to_90_percent():
    t = np.array([0.0, 10.0, 20.0, 30.0, 40.0])
    score = np.array([0.0, 0.0, 50.0, 100.0, 100.0])
    # 10 at t=12, 90 at t=28
    assert m.completion_time(t, score) == pytest.approx(16.0)
    assert math.isnan(m.completion_time(t, np.full(5, 3.0)))


def test_finish_time_and_preferences():
    tp = [10.0, 20.0, 25.0, 40.0, 41.0]
    ids = [0, 1, 0, 2, 2]
    done = [True, False, False, True, True]
    assert math.isnan(m.finish_time(5.0, tp, ids, done))       # line 1 never completed
    assert m.finish_time(5.0, tp + [60.0], ids + [1], done + [True]) == pytest.approx(55.0)
    assert m.preference_counts(["a", "b", "a"], ["a", "b", "c"]) == {"a": 2, "b": 1, "c": 0}
    with pytest.raises(ValueError):
        m.preference_counts(["d"], ["a"])
    assert m.rating_summary([4, 5, 5, 5]) == pytest.approx((4.75, 0.5))


def test_pass_window():
    u = np.array([-0.1, 0.05, -0.02, 0.1, 0.5, 0.9, 1.01, 1.2, 0.98])
    assert m.pass_window(u) == (2, 6)
    assert m.pass_window(np.array([0.1, 0.5, 0.8, 0.7])) == (0, 2)   # stopped short of the end
