"""The lines of a task with their progress, and the octree of their remaining ends.

Each line ``i`` has two end points in the octree while it has undrawn length:
id ``2 i`` at the start side of its remaining part (fraction ``s``) and id
``2 i + 1`` at the end side (fraction ``1 - e``). A selected line is *taken*
(both ends removed, thesis ch. 8.2.1); a line left incomplete is *put back*
with the ends of its remaining part (split and re-entered); a completed line
never returns. End points are stored in world coordinates, so the metrics of
eq. 8.1/8.2 see the reach centre off the plane as it is.
"""
from __future__ import annotations

import numpy as np

from hhr.octree import Octree
from hhr.drawing.task import Progress, Task

# Resolution of the stepping along lines for the sparse heatmap (ch. 8.3.2): 1 mm
# steps put at most 1 mm of a line in the wrong pixel, against pixels of ~80 mm.
HEATMAP_STEP_M = 1e-3


class LineStore:
    def __init__(self, task: Task, margin_m: float = 0.01, leaf_size: int = 8):
        if not task.lines:
            raise ValueError("task has no lines")
        self.task = task
        self.n = len(task.lines)
        self.progress = [Progress() for _ in task.lines]
        self.lengths = np.array([l.length for l in task.lines])
        # heatmap stepping: per line, segment mid points (plane), lengths, mid fractions
        self._steps = []
        for l in task.lines:
            f = np.linspace(0.0, 1.0, max(2, int(np.ceil(l.length / HEATMAP_STEP_M)) + 1))
            p = l.point_at(f)
            self._steps.append((0.5 * (p[1:] + p[:-1]), np.linalg.norm(np.diff(p, axis=0), axis=1),
                                0.5 * (f[1:] + f[:-1])))
        ends = np.array([[l.start, l.end] for l in task.lines]).reshape(-1, 2)
        allp = np.concatenate([m for m, _, _ in self._steps] + [ends])
        self._lo, self._hi = allp.min(axis=0), allp.max(axis=0)
        # The cube must hold every point of every line (a re-entered end can be
        # anywhere along it, and a curve bulges beyond its ends); queries may lie
        # anywhere. The margin only keeps the root cube from being degenerate.
        box = task.plane.to_world(np.array([[self._lo[0], self._lo[1]], [self._hi[0], self._lo[1]],
                                            [self._lo[0], self._hi[1]], [self._hi[0], self._hi[1]]]))
        self.tree = Octree(box.min(axis=0) - margin_m, box.max(axis=0) + margin_m, 2 * self.n,
                           leaf_size=leaf_size)
        self.tree.insert_many(np.arange(2 * self.n), task.plane.to_world(ends))
        self.taken: set[int] = set()

    # --- queries -----------------------------------------------------------------
    def line_of(self, end_id: int) -> tuple[int, bool]:
        """(line index, True if the id is the start-side end)."""
        return end_id // 2, end_id % 2 == 0

    def end_fraction(self, line: int, start_side: bool) -> float:
        a, b = self.progress[line].remaining
        return a if start_side else b

    def end_world(self, line: int, start_side: bool) -> np.ndarray:
        ln = self.task.lines[line]
        return self.task.plane.to_world(ln.point_at(self.end_fraction(line, start_side)))

    def point_world(self, line: int, frac: float) -> np.ndarray:
        return self.task.plane.to_world(self.task.lines[line].point_at(frac))

    def remaining_length(self, line: int) -> float:
        a, b = self.progress[line].remaining
        return (b - a) * self.lengths[line]

    @property
    def n_completed(self) -> int:
        return sum(p.completed for p in self.progress)

    @property
    def all_done(self) -> bool:
        return self.n_completed == self.n

    # --- take / put back ------------------------------------------------------------
    def take(self, line: int) -> None:
        if line in self.taken or self.progress[line].completed:
            raise ValueError(f"line {line} is not available to take")
        self.tree.remove(2 * line)
        self.tree.remove(2 * line + 1)
        self.taken.add(line)

    def put_back(self, line: int) -> None:
        """Return a taken line: its remaining ends re-enter the octree (nothing if completed)."""
        if line not in self.taken:
            raise ValueError(f"line {line} was not taken")
        self.taken.discard(line)
        if self.progress[line].completed:
            return
        self.tree.insert(2 * line, self.end_world(line, True))
        self.tree.insert(2 * line + 1, self.end_world(line, False))

    # --- sparse heatmap (ch. 8.3.2) -----------------------------------------------------
    def heatmap(self, pixel_m: float, lo=None, hi=None):
        """Undrawn line length (m) per square pixel of side ``pixel_m`` over the task's plane box.

        For each pixel the octree's radius query around the pixel centre finds
        every line that can reach into it (an end within half the pixel
        diagonal plus the longest remaining line), then those lines are
        stepped along and their remaining length inside the pixel summed, so
        any kind of line works. Returns (density (ny, nx), x edges, y edges).
        """
        if pixel_m <= 0:
            raise ValueError("pixel_m must be > 0")
        if lo is None or hi is None:
            lo, hi = self._lo - 0.25 * pixel_m, self._hi + 0.25 * pixel_m
        nx = max(1, int(np.ceil((hi[0] - lo[0]) / pixel_m)))
        ny = max(1, int(np.ceil((hi[1] - lo[1]) / pixel_m)))
        xe = lo[0] + pixel_m * np.arange(nx + 1)
        ye = lo[1] + pixel_m * np.arange(ny + 1)
        out = np.zeros((ny, nx))
        rem = [self.remaining_length(i) if (i not in self.taken and not self.progress[i].completed) else 0.0
               for i in range(self.n)]
        search = 0.5 * np.sqrt(2) * pixel_m + max(rem + [0.0])
        plane = self.task.plane
        for iy in range(ny):
            for ix in range(nx):
                c2 = np.array([xe[ix] + 0.5 * pixel_m, ye[iy] + 0.5 * pixel_m])
                c = plane.to_world(c2)
                lines = np.unique(self.tree.radius(c[0], c[1], c[2], search) // 2)
                total = 0.0
                for i in lines:
                    mid, seg, fm = self._steps[i]
                    a, b = self.progress[i].remaining
                    m = ((fm >= a) & (fm <= b) & (mid[:, 0] >= xe[ix]) & (mid[:, 0] < xe[ix + 1])
                         & (mid[:, 1] >= ye[iy]) & (mid[:, 1] < ye[iy + 1]))
                    total += seg[m].sum()
                out[iy, ix] = total
        return out, xe, ye
