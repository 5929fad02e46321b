"""The simulated person of the spray study (thesis ch. 7.3) in manual mode: when
they press the trigger.

In manual mode the person holds the trigger while they aim at a part of the
pattern that still needs paint, as the AR view shows it (blue areas). The
simulated person is open loop: the sweep they make is the study world's raster
(``hand.waypoints``, config/sim/spray-torso.toml), and they press while the
nozzle's aim point on that raster (the nozzle sprays along +x, so the aim is
the path's (y, z)) lies on the pattern, on their first ``manual_passes``
passes along each row (about three passes fill a cell at the rig's flow; after
that the area looks green and they let go). Each press comes
``trigger_delay_s`` late on average (reaction time: the edge is seen, then
pressed or released) with a spread of ``trigger_sd_s`` per press and release,
scaled by the person's skill (experts err less). Their hand's position error
(hhr-sim's human error model) moves the spray off the planned aim on top of
that. Semi and auto modes hold the trigger as a dead man's switch and the
planner times the valve.

All of it is computed before the trial, from the world config and the target
(the same mesh the paint model loads), as hhr-sim's ``robot.trigger`` schedule.
"""
from __future__ import annotations

import numpy as np

DT_S = 0.005


def aim_track(waypoints, t_end: float):
    """Sample the waypoint path every DT_S: (t, y, z, row) with row = the index of
    the horizontal segment (constant z) the aim is on, or -1 between rows."""
    w = np.asarray(waypoints, float)
    t = np.arange(0.0, min(t_end, w[-1, 0]), DT_S)
    seg = np.clip(np.searchsorted(w[:, 0], t, side="right") - 1, 0, len(w) - 2)
    u = (t - w[seg, 0]) / np.maximum(w[seg + 1, 0] - w[seg, 0], 1e-9)
    y = w[seg, 2] + u * (w[seg + 1, 2] - w[seg, 2])
    z = w[seg, 3] + u * (w[seg + 1, 3] - w[seg, 3])
    horizontal = (np.abs(w[seg + 1, 3] - w[seg, 3]) < 1e-6) & (np.abs(w[seg + 1, 2] - w[seg, 2]) > 1e-6)
    row = np.where(horizontal, seg, -1)
    return t, y, z, row


def pass_counts(w, row: np.ndarray) -> np.ndarray:
    """Per sample: how many earlier passes along the same row height there were."""
    w = np.asarray(w, float)
    count = np.full(len(row), -1)
    seen: dict = {}
    done: dict = {}
    for seg in np.unique(row[row >= 0]):
        zkey = round(float(w[seg, 3]), 4)
        n = seen.get(zkey, 0)
        done[seg] = n
        seen[zkey] = n + 1
    for seg, n in done.items():
        count[row == seg] = n
    return count


def on_pattern(y: np.ndarray, z: np.ndarray, target, radius_m: float) -> np.ndarray:
    """True where the aim (y, z) is within radius_m of a front cell that needs paint."""
    from scipy.spatial import cKDTree
    need = (target.required > 0) & (target.normals[:, 0] < -0.3)
    pts = target.centroids[need][:, 1:3]
    if len(pts) == 0:
        return np.zeros(len(y), bool)
    d, _ = cKDTree(pts).query(np.column_stack([y, z]), k=1)
    return d <= radius_m


def runs(mask: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """[start, end) times of the True runs of mask."""
    m = np.r_[False, mask, False].astype(np.int8)
    d = np.diff(m)
    starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    return [(float(t[a]), float(t[b - 1] + DT_S)) for a, b in zip(starts, ends)]


def manual_trigger(waypoints, target, t_end: float, rng: np.random.Generator, passes: int = 3,
                   delay_s: float = 0.12, sd_s: float = 0.08, skill: float = 1.0,
                   radius_m: float = 0.005) -> list[list[float]]:
    """hhr-sim ``robot.trigger`` intervals [[t_on, t_off], ...] (s of sim time) of a
    person spraying the target's pattern by hand along the waypoint raster."""
    t, y, z, row = aim_track(waypoints, t_end)
    want = on_pattern(y, z, target, radius_m) & (row >= 0) & (pass_counts(waypoints, row) < passes)
    out = []
    for a, b in runs(want, t):
        on = a + delay_s + rng.normal(0.0, sd_s * skill)
        off = b + delay_s + rng.normal(0.0, sd_s * skill)
        on = max(on, 0.0)
        if off - on >= DT_S:
            out.append([round(on, 4), round(off, 4)])
    return out
