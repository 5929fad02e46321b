"""hhr.rotation, the one module for rotations: the scalar and the numpy helpers agree with
each other and with scipy (an independent implementation), and reject what is not a rotation."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hhr import rotation as rot


def random_quats(n, seed=0):
    q = Rotation.random(n, random_state=seed).as_quat(scalar_first=True)
    return q * np.where(q[:, :1] < 0, -1, 1)


def test_quat_to_matrix_matches_scipy_single_and_batched():
    q = random_quats(50)
    want = Rotation.from_quat(q, scalar_first=True).as_matrix()
    np.testing.assert_allclose(rot.quat_to_matrix(q), want, atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_matrix(q[3]), want[3], atol=1e-12)
    # a slightly non-unit quaternion (as a message may carry) is still a rotation
    np.testing.assert_allclose(rot.quat_to_matrix(1.001 * q[3]), want[3], atol=1e-12)


def test_quat_rotate_scalar_batched_and_scipy_agree():
    q = random_quats(40, seed=1)
    v = np.array([0.3, -1.2, 0.5])
    want = Rotation.from_quat(q, scalar_first=True).apply(v)
    np.testing.assert_allclose(rot.quat_rotate(q, v), want, atol=1e-12)
    for i in range(5):
        np.testing.assert_allclose(rot.quat_rotate(q[i], v), want[i], atol=1e-12)
        np.testing.assert_allclose(rot.qrotate(tuple(q[i]), tuple(v)), want[i], atol=1e-12)
    with pytest.raises(ValueError, match="expected shape"):
        rot.quat_rotate(np.zeros((3, 3)), v)


def test_pose_matrix_round_trip_and_bad_input():
    q = random_quats(10, seed=2)
    for i in range(10):
        p = np.array([0.1 * i, -0.2, 1.0])
        T = rot.pose_to_matrix(p, q[i])
        p2, q2 = rot.matrix_to_pose(T)
        np.testing.assert_allclose(p2, p, atol=1e-15)
        np.testing.assert_allclose(q2, q[i], atol=1e-12)
        assert q2[0] >= 0
    with pytest.raises(ValueError, match="quaternion"):
        rot.pose_to_matrix([0, 0, 0], [0, 0, 0, 0])
    with pytest.raises(ValueError, match="position"):
        rot.pose_to_matrix([0, math.nan, 0], [1, 0, 0, 0])


def test_rpy_and_quaternion_helpers_agree():
    R = rot.rpy_deg_to_matrix([10.0, -20.0, 30.0])
    np.testing.assert_allclose(R, Rotation.from_euler("ZYX", [30, -20, 10], degrees=True).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_rpy_deg(R), [10.0, -20.0, 30.0], atol=1e-9)
    q = rot.quat_from_euler_zyx(math.radians(30), math.radians(-20), math.radians(10))
    np.testing.assert_allclose(rot.quat_to_matrix(q), R, atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_matrix(rot.quat_from_matrix(R)), R, atol=1e-12)
    a, b = tuple(random_quats(2, seed=3))
    ang = Rotation.from_quat(a, scalar_first=True).inv() * Rotation.from_quat(b, scalar_first=True)
    assert rot.angle_between(tuple(a), tuple(b)) == pytest.approx(ang.magnitude(), abs=1e-12)
    np.testing.assert_allclose(rot.qlog(rot.qexp((0.1, -0.4, 0.2))), (0.1, -0.4, 0.2), atol=1e-12)
