"""Synthetic planning scenarios for the benchmark and tests (ch. 6.3.1: "a number of
patches, at various different rotations").

A 0.3 m plate faces the nozzle 0.1 m away; the hand sweeps the robot along the
nozzle frame's z at ``sweep_mps``. Scenario k rotates a pattern of patches (two
strips of different widths and a disc) by k·180°/n about the spray axis and
shifts it by a per-scenario offset, so the paint lies across, along and
diagonal to the gantry.
"""
from __future__ import annotations

import numpy as np

from .mesh import Target, patch_pattern, plane_target
from .planner import Snapshot

STANDOFF_M = 0.10
PLATE_M = 0.30


def plate(edge_m: float = 0.004) -> Target:
    """The plate in world: its face plane at x = STANDOFF_M, centred on y = z = 0."""
    return plane_target(PLATE_M, edge_m).transformed(np.eye(3), np.array([STANDOFF_M, 0.0, 0.0]))


def scenario(k: int, n: int = 32, target: Target | None = None, sweep_mps: float = 0.15):
    """(target with scenario k's required density, snapshot at t = 0, initial paint)."""
    t = plate() if target is None else target
    rng = np.random.default_rng(1000 + k)
    angle = np.pi * k / n
    offset = (rng.uniform(-0.03, 0.03), rng.uniform(0.02, 0.06))
    t = Target(f"plate-{k}", t.vertices, t.faces, patch_pattern(t.centroids[:, 1], t.centroids[:, 2], angle, offset))
    # some of the pattern already painted, unevenly, as mid-task
    paint = np.where(t.required > 0, rng.uniform(0.0, 0.4) * (t.centroids[:, 1] > rng.uniform(-0.1, 0.1)), 0.0)
    g0 = rng.choice([-0.02, 0.0, 0.02])
    snap = Snapshot(pos0=np.array([0.0, 0.0, 0.0]), R=np.eye(3),
                    vel=np.array([0.0, rng.uniform(-0.02, 0.02), sweep_mps]), g0=float(g0), gdot0=0.0)
    return t, snap, paint
