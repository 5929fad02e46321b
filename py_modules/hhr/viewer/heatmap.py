"""The sparse heatmap (thesis ch. 8.3.2), computed by hhr-viewer with the octree.

For each pixel of the scene's heatmap grid (on the work plane, pixels the size
of the reach), the octree's radius query around the pixel centre returns the
lines whose still-to-draw part can reach into the pixel: the tree holds the two
ends of each line's remaining part (as the drawing planner's
``hhr.drawing.store.LineStore`` does), and the search radius is half the
pixel's diagonal plus the longest remaining part, so no line that has length in
the pixel is missed. Those lines are stepped along (steps of ``cell / 20``,
each step's length added to the pixel its midpoint lies in) and their length
inside the pixel summed, which works for any kind of line.

The stepping of a line is done once per update (the line's remaining part in
equal steps, the same steps as ``scene.heatmap_density``, the brute-force
reference the tests compare with), and binned per pixel; the query decides
which lines each pixel sums. ``LiveHeatmap.frame`` is the page's ``heat`` frame.
"""
from __future__ import annotations

import json
import math

import numpy as np


class LiveHeatmap:
    """The heatmap of a scene's lines, kept up to date from ``LINE_PROGRESS``."""

    def __init__(self, scene: dict, step_m: float | None = None):
        from hhr.octree import Octree   # the C++ octree (c_modules/octree, make build)
        hm, wp = scene["heatmap"], scene["work_plane"]
        self.cell, self.nx, self.ny = float(hm["cell_m"]), int(hm["nx"]), int(hm["ny"])
        self.o = np.asarray(hm["origin"], float)
        self.xa, self.ya = np.asarray(wp["x_axis"], float), np.asarray(wp["y_axis"], float)
        self.step = step_m or self.cell / 20
        self.ids = [int(line["id"]) for line in scene.get("lines", [])]
        self.index = {lid: k for k, lid in enumerate(self.ids)}
        self.pts, self.cum = [], []
        for line in scene.get("lines", []):
            p = np.asarray(line["points"], float)
            self.pts.append(p)
            self.cum.append(np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]))
        self.lengths = np.array([c[-1] for c in self.cum])
        self.progress = {lid: (0.0, 0.0, False) for lid in self.ids}
        # pixel centres in the world, and the half diagonal
        i, j = np.meshgrid(np.arange(self.nx), np.arange(self.ny), indexing="ij")
        self.centres = (self.o + ((i + 0.5) * self.cell)[..., None] * self.xa
                        + ((j + 0.5) * self.cell)[..., None] * self.ya)
        self.half_diag = 0.5 * math.sqrt(2) * self.cell
        n = len(self.ids)
        allp = np.concatenate(self.pts) if self.pts else np.zeros((1, 3))
        lo, hi = allp.min(axis=0) - 0.01, allp.max(axis=0) + 0.01
        self.tree = Octree(lo, hi, max(2, 2 * n), leaf_size=8)
        self._binned: list[np.ndarray | None] = [None] * n      # per line: its remaining length per pixel (nx, ny), or None
        for k in range(n):
            self._place(k)
        self.density = np.zeros((self.nx, self.ny))
        self.queries = 0               # radius queries made (one per pixel per update)
        self.compute()
        self.max = float(self.density.max())   # the whole task's densest pixel: colours fade as lines are drawn

    # -- progress ---------------------------------------------------------------------
    def _remaining(self, k: int) -> tuple[float, float] | None:
        sc, ec, done = self.progress[self.ids[k]]
        a, b = max(0.0, sc), min(1.0, 1.0 - ec)
        return None if done or b <= a else (a, b)

    def _at(self, k: int, frac: float) -> np.ndarray:
        s = frac * self.lengths[k]
        return np.array([np.interp(s, self.cum[k], self.pts[k][:, d]) for d in range(3)])

    def _place(self, k: int):
        """(Re)insert the ends of line k's remaining part in the tree; step along it once."""
        for e in (2 * k, 2 * k + 1):
            if e in self.tree:
                self.tree.remove(e)
        rem = self._remaining(k)
        if rem is None:
            self._binned[k] = None
            return
        a, b = rem
        self.tree.insert(2 * k, self._at(k, a))
        self.tree.insert(2 * k + 1, self._at(k, b))
        la, lb = a * self.lengths[k], b * self.lengths[k]
        n = max(1, int(math.ceil((lb - la) / self.step)))
        s = la + (np.arange(n) + 0.5) * (lb - la) / n            # midpoints of n equal steps
        xyz = np.stack([np.interp(s, self.cum[k], self.pts[k][:, d]) for d in range(3)], -1)
        rel = xyz - self.o
        i = np.floor(rel @ self.xa / self.cell).astype(int)
        j = np.floor(rel @ self.ya / self.cell).astype(int)
        ok = (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)
        binned = np.zeros((self.nx, self.ny))
        np.add.at(binned, (i[ok], j[ok]), (lb - la) / n)
        self._binned[k] = binned

    def update(self, line_id: int, sc: float, ec: float, done: bool) -> bool:
        """A LINE_PROGRESS for ``line_id``; False for a line the scene does not have."""
        k = self.index.get(line_id)
        if k is None:
            return False
        new = (float(sc), float(ec), bool(done))
        if new != self.progress[line_id]:
            self.progress[line_id] = new
            self._place(k)
        return True

    # -- the map ----------------------------------------------------------------------
    def compute(self) -> np.ndarray:
        """Length (m) of the still-to-draw lines inside each pixel, shape (nx, ny)."""
        rem = [0.0]
        for k in range(len(self.ids)):
            r = self._remaining(k)
            if r is not None:
                rem.append((r[1] - r[0]) * self.lengths[k])
        search = self.half_diag + max(rem)
        d = np.zeros((self.nx, self.ny))
        if len(self.tree):
            for i in range(self.nx):
                for j in range(self.ny):
                    c = self.centres[i, j]
                    self.queries += 1
                    for k in set(int(e) // 2 for e in self.tree.radius(c[0], c[1], c[2], search)):
                        binned = self._binned[k]   # set for every line in the tree (_place)
                        if binned is not None:
                            d[i, j] += binned[i, j]
        self.density = d
        return d

    def frame(self, mid: int, utime: int) -> str:
        """The page's ``heat`` frame: the grid (x major, like ``density[i][j]``) and the task's maximum."""
        return json.dumps({"t": "heat", "ch": "HEATMAP", "id": mid, "u": utime, "nx": self.nx, "ny": self.ny,
                           "max": self.max, "d": [round(float(x), 7) for x in self.density.ravel()]},
                          separators=(",", ":"))


def default_grid(scene: dict) -> dict:
    """A heatmap grid for a scene without one: the lines' extent on the work plane in
    pixels the size of the reach (ch. 8.3.2: 2 x reach radius; 5 cm without a robot)."""
    wp = scene["work_plane"]
    o, xa, ya = (np.asarray(wp[k], float) for k in ("origin", "x_axis", "y_axis"))
    cell = 2 * scene["robot"]["reach_radius_m"] if scene.get("robot") else 0.05
    pts = np.concatenate([np.asarray(line["points"], float) for line in scene["lines"]]) - o
    x, y = pts @ xa, pts @ ya
    nx = min(1024, max(1, math.ceil((x.max() - x.min()) / cell + 1e-9)))
    ny = min(1024, max(1, math.ceil((y.max() - y.min()) / cell + 1e-9)))
    origin = o + x.min() * xa + y.min() * ya
    return {"origin": [float(v) for v in origin], "cell_m": float(cell), "nx": int(nx), "ny": int(ny)}
