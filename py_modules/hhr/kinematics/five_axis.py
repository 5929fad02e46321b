"""Forward kinematics of the five-axis drawing robot in numpy.

An independent implementation (different algebra from c_modules/ik) used by
tests and tools to check the joint commands of ``hhr-ik``; the frames are those
of c_modules/ik/README.md and config/robots/five_axis.toml.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hhr.kinematics.calibration import rpy_deg_to_matrix


@dataclass
class FiveAxisGeometry:
    base_side_m: float = 0.121244
    effector_side_m: float = 0.058095
    upper_arm_m: float = 0.133
    forearm_m: float = 0.135
    platform_to_pitch_m: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.015]))
    pitch_to_yaw_m: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.020]))
    yaw_to_tip_m: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.060]))
    T_body_delta: np.ndarray = field(default_factory=lambda: np.eye(4))

    @classmethod
    def from_toml(cls, path: str | Path) -> "FiveAxisGeometry":
        d = tomllib.loads(Path(path).read_text())
        g = cls(**{k: d["delta"][k] for k in ("base_side_m", "effector_side_m", "upper_arm_m", "forearm_m")})
        for k in ("platform_to_pitch_m", "pitch_to_yaw_m", "yaw_to_tip_m"):
            setattr(g, k, np.asarray(d["tool"][k], dtype=float))
        T = np.eye(4)
        T[:3, :3] = rpy_deg_to_matrix(d["mount"]["rpy_deg"])
        T[:3, 3] = d["mount"]["translation_m"]
        g.T_body_delta = T
        return g


def delta_forward(alpha, g: FiveAxisGeometry) -> np.ndarray:
    """(3,) upper-arm angles, rad -> platform centre (3,) in the delta frame.

    Elimination by subtracting sphere equations, solved with least squares on
    the 2x3 linear system plus its null space (not the C++ circumcentre form).
    """
    rb = g.base_side_m / (2 * np.sqrt(3))
    re = g.effector_side_m / np.sqrt(3)
    phi = np.arange(3) * 2 * np.pi / 3
    u = np.stack([np.cos(phi), np.sin(phi), np.zeros(3)], axis=1)
    a = np.asarray(alpha, dtype=float)
    C = (rb - re + g.upper_arm_m * np.cos(a))[:, None] * u
    C[:, 2] = g.upper_arm_m * np.sin(a)
    # |x - C_i|^2 = L^2 for all i  ->  2 (C_i - C_0) . x = |C_i|^2 - |C_0|^2
    A = 2 * (C[1:] - C[0])
    rhs = np.sum(C[1:] ** 2, axis=1) - np.sum(C[0] ** 2)
    # minimum-norm solution of the 2x3 system, x0 = A^T (A A^T)^-1 rhs (what
    # lstsq returns, without its per-call overhead: the simulator calls this at 200 Hz)
    G = A @ A.T
    det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    y = np.array([G[1, 1] * rhs[0] - G[0, 1] * rhs[1], G[0, 0] * rhs[1] - G[1, 0] * rhs[0]]) / det
    x0 = A.T @ y
    a0, a1 = A[0], A[1]
    n = np.array([a0[1] * a1[2] - a0[2] * a1[1], a0[2] * a1[0] - a0[0] * a1[2], a0[0] * a1[1] - a0[1] * a1[0]])
    n /= np.linalg.norm(n)
    # |x0 + t n - C_0|^2 = L^2
    w = x0 - C[0]
    b = w @ n
    disc = b * b - (w @ w - g.forearm_m ** 2)
    if disc < 0:
        raise ValueError("the forearm spheres do not meet")
    cands = [x0 + (-b + s * np.sqrt(disc)) * n for s in (1.0, -1.0)]
    # the assembly mode with every forearm ahead of its elbow's direction of motion
    wdir = np.column_stack([-np.sin(a)[:, None] * u[:, :2], np.cos(a)])
    return max(cands, key=lambda x: np.min(np.sum((x - C) * wdir, axis=1)))


def five_axis_forward(joints, g: FiveAxisGeometry) -> tuple[np.ndarray, np.ndarray]:
    """(5,) alpha1..3, pitch, yaw (rad) -> tool tip (3,) and unit axis (3,) in the delta frame."""
    j = np.asarray(joints, dtype=float)
    p = delta_forward(j[:3], g)
    cp, sp, cy, sy = np.cos(j[3]), np.sin(j[3]), np.cos(j[4]), np.sin(j[4])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cy, sy], [0, -sy, cy]])  # R_x(-yaw): +yaw turns +z towards +y
    tip = p + g.platform_to_pitch_m + Ry @ (g.pitch_to_yaw_m + Rx @ g.yaw_to_tip_m)
    return tip, Ry @ Rx @ np.array([0.0, 0.0, 1.0])


def tip_in_body(joints, g: FiveAxisGeometry) -> np.ndarray:
    """(5,) joints -> the tool tip (3,) in the body frame (T_body_delta applied)."""
    tip_d, _ = five_axis_forward(joints, g)
    return g.T_body_delta[:3, :3] @ tip_d + g.T_body_delta[:3, 3]
