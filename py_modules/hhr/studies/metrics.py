"""Study metrics as plain functions over numpy arrays (thesis ch. 5, 7, 8).

Shapes: ``t`` (N,) seconds; ``pos`` (N, 3) m, world; ``quat`` (N, 4) w,x,y,z
body->world. Every function checks its inputs and raises ``ValueError``
naming the argument.
"""
from __future__ import annotations

import numpy as np

from hhr.rotation import quat_rotate

# -- helpers ----------------------------------------------------------------


def _points(pos, name="pos") -> np.ndarray:
    p = np.asarray(pos, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (N, 3), got {p.shape}")
    if len(p) == 0:
        raise ValueError(f"{name}: no samples")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: non-finite values")
    return p


def _times(t, n) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.shape != (n,):
        raise ValueError(f"t: expected shape ({n},), got {t.shape}")
    if n > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("t: times must increase")
    return t


def _vec3(v, name) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {v!r}")
    return v


# -- ch. 5: compliance --------------------------------------------------------


def line_distance(pos, start, end) -> np.ndarray:
    """Eq. 5.1: perpendicular distance of each point P from the line through S and E,
    D = |SE x PS| / |SE|. Returns (N,) m."""
    p = _points(pos)
    s, e = _vec3(start, "start"), _vec3(end, "end")
    se = e - s
    n = np.linalg.norm(se)
    if n == 0:
        raise ValueError("start and end are the same point: no line")
    return np.linalg.norm(np.cross(se, s - p), axis=1) / n


def line_parameter(pos, start, end) -> np.ndarray:
    """Where each point projects along S->E: 0 at S, 1 at E."""
    p = _points(pos)
    s, e = _vec3(start, "start"), _vec3(end, "end")
    se = e - s
    return (p - s) @ se / float(se @ se)


def abs_position_error(pos, start, end) -> float:
    """Mean |distance| from the target line (ch. 5 "absolute position"), m."""
    return float(np.mean(line_distance(pos, start, end)))


def best_fit_line(pos) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line through the points (total least squares, by SVD):
    (centroid, unit direction)."""
    p = _points(pos)
    if len(p) < 2:
        raise ValueError("pos: a best-fit line needs at least two points")
    c = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    return c, vt[0]


def rel_position_error(pos) -> float:
    """Mean distance from the trajectory's own best-fit straight line (ch. 5 "relative"), m."""
    c, d = best_fit_line(pos)
    return float(np.mean(line_distance(pos, c, c + d)))


def speeds(t, pos, window_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Instantaneous speed (m/s) at the midpoints of samples ``window_s`` apart
    (0: consecutive samples). Differencing over a window keeps the mocap's
    position noise from dominating: noise/(window) instead of noise/(1/rate).
    Returns (t_mid, speed)."""
    p = _points(pos)
    t = _times(t, len(p))
    if len(p) < 2:
        raise ValueError("pos: speed needs at least two samples")
    if window_s < 0:
        raise ValueError("window_s must be >= 0")
    j = np.searchsorted(t, t + window_s - 1e-9) if window_s > 0 else np.arange(len(t)) + 1
    i = np.arange(len(t))
    ok = j < len(t)
    i, j = i[ok], j[ok]
    if len(i) == 0:
        raise ValueError(f"trajectory of {t[-1] - t[0]:.3f} s is shorter than window_s = {window_s}")
    d = np.linalg.norm(p[j] - p[i], axis=1)
    return (t[i] + t[j]) / 2, d / (t[j] - t[i])


def trajectory_speed_error(t, pos, target_mps: float, window_s: float = 0.0) -> float:
    """Eq. 5.2: mean speed minus the target speed (signed), m/s. The speeds are
    sampled uniformly in time, so their mean is the trajectory's average speed."""
    _, s = speeds(t, pos, window_s)
    return float(np.mean(s) - target_mps)


def instant_speed_error(t, pos, target_mps: float, window_s: float = 0.0) -> float:
    """Eq. 5.3: mean |s_i - s_target|, m/s."""
    _, s = speeds(t, pos, window_s)
    return float(np.mean(np.abs(s - target_mps)))


def abs_orientation_error(quat, tool_axis_body, target_axis_world) -> float:
    """Mean angle (rad) between the robot's tool axis and the requested one."""
    a = quat_rotate(quat, _vec3(tool_axis_body, "tool_axis_body"))
    g = _vec3(target_axis_world, "target_axis_world")
    g = g / np.linalg.norm(g)
    return float(np.mean(np.arccos(np.clip(a @ g, -1.0, 1.0))))


def rel_orientation_error(t, pos, quat, tool_axis_body, window_s: float = 0.0, min_speed_mps: float = 0.0) -> float:
    """Mean deviation (rad) of the tool axis from orthogonal to the direction of
    travel: |asin(axis . v/|v|)|, where the robot moves faster than ``min_speed_mps``."""
    p = _points(pos)
    t = _times(t, len(p))
    q = np.asarray(quat, dtype=float)
    if q.shape != (len(p), 4):
        raise ValueError(f"quat: expected shape ({len(p)}, 4), got {q.shape}")
    j = np.searchsorted(t, t + window_s - 1e-9) if window_s > 0 else np.arange(len(t)) + 1
    i = np.arange(len(t))
    ok = j < len(t)
    i, j = i[ok], j[ok]
    v = (p[j] - p[i]) / (t[j] - t[i])[:, None]
    sp = np.linalg.norm(v, axis=1)
    moving = sp > max(min_speed_mps, 1e-12)
    if not np.any(moving):
        raise ValueError("the robot never moves faster than min_speed_mps: no direction of travel")
    i, j, v, sp = i[moving], j[moving], v[moving], sp[moving]
    # the body's axis at the midpoint of each difference
    qm = q[i] + q[j] * np.sign(np.sum(q[i] * q[j], axis=1, keepdims=True))
    a = quat_rotate(qm, _vec3(tool_axis_body, "tool_axis_body"))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    c = np.einsum("ij,ij->i", a, v / sp[:, None])
    return float(np.mean(np.abs(np.arcsin(np.clip(c, -1.0, 1.0)))))


def pass_window(u) -> tuple[int, int]:
    """The pass along the line from its parameter u (0 at S, 1 at E) per sample:
    it ends at the first sample reaching u >= 1 (or at the largest u, if the
    person stopped short) and starts after the last sample before that with
    u <= 0 (where the person left the start plane). Returns (first, last) index."""
    u = np.asarray(u, dtype=float)
    if u.ndim != 1 or len(u) == 0:
        raise ValueError("u: expected a non-empty (N,) array")
    reached = np.flatnonzero(u >= 1.0)
    k1 = int(reached[0]) if len(reached) else int(np.argmax(u))
    before = np.flatnonzero(u[:k1 + 1] <= 0.0)
    k0 = int(before[-1]) if len(before) else 0
    return k0, k1


def compliance_metrics(t, pos, quat, line_from, line_to, speed_mps, tool_axis_world,
                       tool_axis_body=(1.0, 0.0, 0.0), window_s: float = 0.1, min_speed_mps: float = 0.05,
                       clip_to_line: bool = True) -> dict:
    """Every ch. 5 metric of one trial, in the units of table 5.1.

    With ``clip_to_line`` only the pass from the start to the end of the line
    counts (see ``pass_window``): the detailed visualisation showed where to
    press and release the trigger, and the hold before and after is no sweep.
    """
    p, q = _points(pos), np.asarray(quat, dtype=float)
    t = _times(t, len(p))
    if clip_to_line:
        k0, k1 = pass_window(line_parameter(p, line_from, line_to))
        if k1 - k0 + 1 < 3:
            raise ValueError("fewer than 3 samples in the pass along the target line")
        t, p, q = t[k0:k1 + 1], p[k0:k1 + 1], q[k0:k1 + 1]
    return {
        "abs_position_mm": 1000 * abs_position_error(p, line_from, line_to),
        "rel_position_mm": 1000 * rel_position_error(p),
        "trajectory_speed_mm_s": 1000 * abs(trajectory_speed_error(t, p, speed_mps, window_s)),
        "instant_speed_mm_s": 1000 * instant_speed_error(t, p, speed_mps, window_s),
        "abs_orientation_rad": abs_orientation_error(q, tool_axis_body, tool_axis_world),
        "rel_orientation_rad": rel_orientation_error(t, p, q, tool_axis_body, window_s, min_speed_mps),
        "samples": int(len(t)),
        "duration_s": float(t[-1] - t[0]),
    }


# -- ch. 7: spraying ----------------------------------------------------------


def bbox_mask(centroids, required, margin: float = 0.0) -> np.ndarray:
    """Cells whose centroid lies in the axis-aligned bounding box of the target
    cells (required > 0), grown by ``margin`` m. centroids (N, 3), required (N,)."""
    c = _points(centroids, "centroids")
    r = np.asarray(required, dtype=float)
    if r.shape != (len(c),):
        raise ValueError(f"required: expected shape ({len(c)},), got {r.shape}")
    target = r > 0
    if not np.any(target):
        raise ValueError("required: no target cells")
    lo, hi = c[target].min(axis=0) - margin, c[target].max(axis=0) + margin
    return np.all((c >= lo) & (c <= hi), axis=1)


def cell_mse(paint, required, mask=None) -> float:
    """Mean squared density error per cell, over the cells in ``mask`` (ch. 7:
    "MSE per pixel in the bounding box surrounding the target patch")."""
    p = np.asarray(paint, dtype=float)
    r = np.asarray(required, dtype=float)
    if p.shape != r.shape or p.ndim != 1:
        raise ValueError(f"paint {p.shape} and required {r.shape}: expected two (N,) arrays")
    m = np.ones(p.shape, bool) if mask is None else np.asarray(mask, dtype=bool)
    if m.shape != p.shape:
        raise ValueError(f"mask: expected shape {p.shape}, got {m.shape}")
    if not np.any(m):
        raise ValueError("mask selects no cells")
    return float(np.mean((p[m] - r[m]) ** 2))


def completion_time(t, score, lo: float = 0.1, hi: float = 0.9) -> float:
    """Time from reaching ``lo`` to reaching ``hi`` of the run's score gain
    (fig. 7.6: 10% to 90% of the maximum score), s. Levels are taken from the
    first score to the maximum; crossings are linearly interpolated. NaN if the
    score never rises."""
    t = _times(t, len(np.asarray(score)))
    s = np.asarray(score, dtype=float)
    if len(s) < 2:
        raise ValueError("score: need at least two samples")
    if not 0 <= lo < hi <= 1:
        raise ValueError("need 0 <= lo < hi <= 1")
    s0, smax = s[0], s.max()
    if smax <= s0:
        return float("nan")

    def first_at(level):
        k = int(np.argmax(s >= level))
        if k == 0:
            return t[0]
        f = (level - s[k - 1]) / (s[k] - s[k - 1])
        return t[k - 1] + f * (t[k] - t[k - 1])

    return float(first_at(s0 + hi * (smax - s0)) - first_at(s0 + lo * (smax - s0)))


# -- ch. 8: drawing -------------------------------------------------------------


def finish_time(t_start: float, t_progress, line_id, completed, n_lines: int | None = None) -> float:
    """Seconds from the trial start until every line of the drawing is completed
    (the last LINE_PROGRESS that completes a line not completed before). NaN if
    some line never completes. ``n_lines``: lines in the drawing (default: every
    line id seen)."""
    tp = np.asarray(t_progress, dtype=float)
    ids = np.asarray(line_id)
    done = np.asarray(completed, dtype=bool)
    if not (tp.shape == ids.shape == done.shape) or tp.ndim != 1:
        raise ValueError("t_progress, line_id, completed: expected three (N,) arrays")
    n = len(set(ids.tolist())) if n_lines is None else n_lines
    if n < 1:
        raise ValueError("no lines")
    first_done = {}
    for ti, li, di in zip(tp, ids.tolist(), done):
        if di and li not in first_done:
            first_done[li] = ti
    if len(first_done) < n:
        return float("nan")
    return float(max(first_done.values()) - t_start)


def preference_counts(choices, options) -> dict:
    """How many participants chose each option (table 8.1's preference column)."""
    out = {o: 0 for o in options}
    for c in choices:
        if c not in out:
            raise ValueError(f"choice {c!r} is not one of {list(options)}")
        out[c] += 1
    return out


def rating_summary(ratings) -> tuple[float, float]:
    """Mean and sample standard deviation of 1-5 ratings (tables 8.2, 8.3)."""
    r = np.asarray(ratings, dtype=float)
    if r.ndim != 1 or len(r) == 0:
        raise ValueError("ratings: expected a non-empty (N,) array")
    if np.any((r < 1) | (r > 5)):
        raise ValueError("ratings must be within 1..5")
    return float(r.mean()), float(r.std(ddof=1)) if len(r) > 1 else 0.0
