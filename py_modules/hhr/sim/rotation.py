"""Quaternion helpers on plain tuples/arrays, w-x-y-z Hamilton, body->world.

Small and scalar on purpose: the simulator steps one 1 kHz sample at a time,
where numpy's per-call overhead would dominate.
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


def quat_to_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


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
