"""The single-axis spray robot's gantry map in numpy (same model as hhr-ik's).

Nozzle frame N (see c_modules/ik/README.md): origin at the nozzle with the
gantry at mid-stroke, +x the spray direction, +z the gantry's travel, +y left.
For planners that work in Python (ch. 6): where the gantry must go for a world
point, and what the user has to correct.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hhr.rotation import rpy_deg_to_matrix


@dataclass
class GantryMap:
    pos_m: np.ndarray           # (N,) gantry positions, clamped to the stroke
    out_of_plane_m: np.ndarray  # (N, 2) target minus nozzle line along (x_N, y_N): the user's part
    along_clamp_m: np.ndarray   # (N,) how far beyond the stroke along z_N (0 inside)
    clamp_dist_m: np.ndarray    # (N,) |target - achieved nozzle position|


def load_T_body_nozzle(path: str | Path) -> tuple[np.ndarray, float]:
    """(4, 4) T_body_nozzle and the stroke (m) from config/robots/single_axis.toml."""
    d = tomllib.loads(Path(path).read_text())
    T = np.eye(4)
    T[:3, :3] = rpy_deg_to_matrix(d["nozzle"]["rpy_deg"])
    T[:3, 3] = d["nozzle"]["translation_m"]
    return T, float(d["gantry"]["stroke_m"])


def gantry_map(T_world_nozzle: np.ndarray, targets_world, stroke_m: float) -> GantryMap:
    """Targets (N, 3) or (3,) in the world -> gantry positions and the residuals."""
    p = np.atleast_2d(np.asarray(targets_world, dtype=float))
    if p.shape[1] != 3:
        raise ValueError(f"targets must be (N, 3), got {p.shape}")
    R, t = T_world_nozzle[:3, :3], T_world_nozzle[:3, 3]
    q = (p - t) @ R  # into N: R^T (p - t), row-wise
    half = 0.5 * stroke_m
    s = np.clip(q[:, 2], -half, half)
    achieved = np.column_stack([np.zeros_like(s), np.zeros_like(s), s])
    return GantryMap(pos_m=s, out_of_plane_m=q[:, :2].copy(), along_clamp_m=q[:, 2] - s,
                     clamp_dist_m=np.linalg.norm(q - achieved, axis=1))
