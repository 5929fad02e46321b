"""Rotations and rigid transforms, the one module for them in hhr.

Quaternions are w, x, y, z (Hamilton), mapping body -> world, as in every
``.lcm`` type. Two kinds of helper:

* scalar, on plain tuples (``qmul``, ``qexp``, ``qrotate``, ...): the simulator
  steps one 1 kHz sample at a time, where numpy's per-call overhead would
  dominate;
* numpy, on arrays and batches (``quat_to_matrix``, ``quat_rotate``,
  ``pose_to_matrix`` / ``matrix_to_pose``, ``rpy_deg_to_matrix``): planners,
  reports, calibration and the AR alignment.

4x4 transforms are named by their frames: ``T_a_b`` maps coordinates in frame
b to frame a (``p_a = T_a_b @ p_b``).
"""
from __future__ import annotations

import math

import numpy as np


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def qconj(q):
    return (q[0], -q[1], -q[2], -q[3])


def qnormalize(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def qexp(v):
    """Quaternion of the rotation vector ``v`` (rad)."""
    x, y, z = v
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-12:
        return qnormalize((1.0, 0.5 * x, 0.5 * y, 0.5 * z))
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), x * s, y * s, z * s)


def qlog(q):
    """Rotation vector (rad) of unit quaternion ``q`` (shortest way round)."""
    w, x, y, z = q
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-12:
        return (2 * x, 2 * y, 2 * z)
    a = 2 * math.atan2(n, w) / n
    return (x * a, y * a, z * a)


def qrotate(q, v):
    """Rotate vector ``v`` by ``q`` (body -> world)."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 * cross(q.xyz, v); v' = v + w t + cross(q.xyz, t)
    tx = 2 * (y * vz - z * vy)
    ty = 2 * (z * vx - x * vz)
    tz = 2 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty,
            vy + w * ty + z * tx - x * tz,
            vz + w * tz + x * ty - y * tx)


def qrotate_inv(q, v):
    return qrotate(qconj(q), v)


def qslerp(a, b, t):
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    if d < 0:
        b, d = (-b[0], -b[1], -b[2], -b[3]), -d
    if d > 0.9995:
        return qnormalize(tuple(a[i] + t * (b[i] - a[i]) for i in range(4)))
    th = math.acos(d)
    s = math.sin(th)
    wa, wb = math.sin((1 - t) * th) / s, math.sin(t * th) / s
    return tuple(wa * a[i] + wb * b[i] for i in range(4))


def quat_from_euler_zyx(yaw, pitch, roll):
    return qmul(qmul(qexp((0, 0, yaw)), qexp((0, pitch, 0))), qexp((roll, 0, 0)))


def quat_from_matrix(R) -> tuple:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2 * math.sqrt(tr + 1)
        q = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2 * math.sqrt(1 + m[0, 0] - m[1, 1] - m[2, 2])
        q = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2 * math.sqrt(1 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
    else:
        s = 2 * math.sqrt(1 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    q = qnormalize(q)
    return q if q[0] >= 0 else tuple(-x for x in q)


def angle_between(a, b) -> float:
    """Rotation angle (rad) taking unit quaternion ``a`` to ``b``."""
    # atan2 of the relative rotation's vector and scalar parts: exact near zero,
    # where acos of the dot product loses half the digits
    w, x, y, z = qmul(qconj(a), b)
    return 2 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))


# -- numpy: arrays and batches ------------------------------------------------

def quat_to_matrix(q) -> np.ndarray:
    """Quaternion(s) w, x, y, z, shape (..., 4) -> rotation matrices (..., 3, 3)
    (normalised first, so a message's slightly non-unit quaternion is a rotation)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def quat_rotate(q, v) -> np.ndarray:
    """Rotate vector(s) ``v`` by unit quaternion(s) ``q`` (body -> world).

    ``q`` (4,) and ``v`` (3,) -> (3,), in plain floats (np.cross costs ~20 us a
    call on this path); ``q`` (N, 4) -> (N, 3), each normalised, ``v`` (3,) or (N, 3)."""
    qa = np.asarray(q, dtype=float)
    if qa.shape == (4,):
        return np.array(qrotate(tuple(float(c) for c in qa), tuple(float(c) for c in v)))
    if qa.ndim != 2 or qa.shape[1] != 4:
        raise ValueError(f"quat: expected shape (4,) or (N, 4), got {qa.shape}")
    qa = qa / np.linalg.norm(qa, axis=1, keepdims=True)
    w, u = qa[:, :1], qa[:, 1:]
    va = np.broadcast_to(np.asarray(v, dtype=float), u.shape)
    # v' = v + 2 w (u x v) + 2 u x (u x v)
    c = np.cross(u, va)
    return va + 2 * w * c + 2 * np.cross(u, c)


def _vec3(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be 3 finite numbers, got {v!r}")
    return a


def pose_to_matrix(pos, quat_wxyz) -> np.ndarray:
    """(3,) position and (4,) quaternion w, x, y, z -> (4, 4) transform T_world_body."""
    q = np.asarray(quat_wxyz, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-9:
        raise ValueError(f"quaternion must be 4 finite numbers, not all zero: {quat_wxyz!r}")
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(q)
    T[:3, 3] = _vec3(pos, "position")
    return T


def matrix_to_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(4, 4) -> position (3,), quaternion w, x, y, z (4,) with w >= 0."""
    from scipy.spatial.transform import Rotation
    x, y, z, w = Rotation.from_matrix(np.asarray(T, float)[:3, :3]).as_quat()
    q = np.array([w, x, y, z])
    return np.asarray(T, float)[:3, 3].copy(), q if w >= 0 else -q


def rpy_deg_to_matrix(rpy_deg) -> np.ndarray:
    """Roll, pitch, yaw in degrees -> R = Rz(yaw) Ry(pitch) Rx(roll) (the hhr-ik config convention)."""
    from scipy.spatial.transform import Rotation
    r, p, y = np.radians(_vec3(rpy_deg, "rpy"))
    return Rotation.from_euler("ZYX", [y, p, r]).as_matrix()


def matrix_to_rpy_deg(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rpy_deg_to_matrix`."""
    from scipy.spatial.transform import Rotation
    y, p, r = Rotation.from_matrix(np.asarray(R, float)[:3, :3]).as_euler("ZYX")
    return np.degrees([r, p, y])
