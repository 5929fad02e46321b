"""The numpy forward model agrees with hand-checked poses."""
from __future__ import annotations

import numpy as np

from hhr.kinematics import FiveAxisGeometry, delta_forward, five_axis_forward


def test_equal_angles_put_the_platform_on_the_axis_at_the_hand_computed_height(repo):
    g = FiveAxisGeometry.from_toml(repo / "config/robots/five_axis.toml")
    a = np.radians(36.6)
    p = delta_forward([a, a, a], g)
    assert abs(p[0]) < 1e-15 and abs(p[1]) < 1e-15
    # (rb - re + LA cos a)^2 + (z - LA sin a)^2 = LB^2
    rb, re = g.base_side_m / (2 * np.sqrt(3)), g.effector_side_m / np.sqrt(3)
    z = g.upper_arm_m * np.sin(a) + np.sqrt(g.forearm_m ** 2 - (rb - re + g.upper_arm_m * np.cos(a)) ** 2)
    assert abs(p[2] - z) < 1e-15 and abs(z - 0.16) < 1e-3


def test_pitch_then_yaw(repo):
    g = FiveAxisGeometry.from_toml(repo / "config/robots/five_axis.toml")
    a = np.radians(36.6)
    tip, axis = five_axis_forward([a, a, a, np.radians(30), np.radians(45)], g)
    np.testing.assert_allclose(axis, [np.cos(np.pi / 4) * 0.5, np.sin(np.pi / 4), np.cos(np.pi / 4) * np.sqrt(3) / 2],
                               atol=1e-15)
    tip0, axis0 = five_axis_forward([a, a, a, 0, 0], g)
    np.testing.assert_allclose(axis0, [0, 0, 1])
    assert abs(tip0[2] - delta_forward([a, a, a], g)[2] - (0.015 + 0.020 + 0.060)) < 1e-15
