"""The viewer's scenes (hhr-viewer ``--scene``): an example, the spray rig's target, the
reference heatmap; the file format and its checks are ``hhr.scene``'s.

The drawing and spray planners write scene files for their tasks; ``example_scene`` makes a
small one for tests and benches. ``heatmap_density`` is the reference for the page's client-side
heatmap (ch. 8.3.2: length of the remaining lines inside each pixel).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

# the format, re-exported: the viewer's callers (hscene.load, hscene.SceneError) read it here
from hhr.scene import SCENE_VERSION, SceneError, load, validate, write

__all__ = ["SCENE_VERSION", "SceneError", "load", "validate", "write", "grid_mesh", "example_scene",
           "heatmap_density", "spray_scene", "main"]


def grid_mesh(corner, u, v, nu: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """A flat rectangle split into ``2 * nu * nv`` triangles; returns (vertices (N,3), faces (M,3))."""
    corner, u, v = (np.asarray(a, float) for a in (corner, u, v))
    i, j = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
    verts = corner + (i[..., None] / nu) * u + (j[..., None] / nv) * v
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts.reshape(-1, 3), faces


def example_scene(n_faces: int = 800, n_lines: int = 6) -> dict:
    """A small drawing + spray scene (for tests, benches and a first look).

    Drawing: a work plane 0.4 m in front of the world origin, facing -x, with
    ``n_lines`` horizontal and diagonal lines and a circle-ish polyline.
    Spray: a 0.6 x 0.4 m panel at x = 0.8 split into about ``n_faces`` triangles,
    facing -x like a mannequin's front. One compliance trial ("sweep-0").
    """
    plane_o = np.array([0.4, 0.3, 0.9])
    xa, ya = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])   # plane axes: right, up (seen from -x)
    lines = []
    for k in range(n_lines):
        if k == n_lines - 1:
            th = np.linspace(0, 2 * np.pi, 33)
            pts2 = np.stack([0.45 + 0.06 * np.cos(th), 0.15 + 0.06 * np.sin(th)], -1)
        elif k % 2 == 0:
            y = 0.05 + 0.05 * k
            pts2 = np.array([[0.05, y], [0.35, y]])
        else:
            pts2 = np.array([[0.05, 0.02 + 0.05 * k], [0.2, 0.06 + 0.05 * k], [0.35, 0.02 + 0.05 * k]])
        pts = plane_o + pts2[:, :1] * xa + pts2[:, 1:] * ya
        lines.append({"id": k, "points": np.round(pts, 6).tolist()})
    nu = max(1, int(round(math.sqrt(n_faces / 2 * 1.5))))
    nv = max(1, int(round(n_faces / 2 / nu)))
    verts, faces = grid_mesh([0.8, 0.3, 0.7], [0, -0.6, 0], [0, 0, 0.4], nu, nv)
    return {
        "version": SCENE_VERSION,
        "name": "example",
        "lines": lines,
        "work_plane": {"origin": plane_o.tolist(), "x_axis": xa.tolist(), "y_axis": ya.tolist()},
        # pixel the size of the reach (ch. 8.3.2): 2 * reach radius
        "heatmap": {"origin": plane_o.tolist(), "cell_m": 0.06, "nx": 10, "ny": 6},
        "meshes": [{"id": "target", "vertices": np.round(verts, 6).tolist(), "faces": faces.tolist()}],
        "robot": {"reach_centre_body": [0.15, 0.0, 0.0], "reach_radius_m": 0.03, "tool_axis_body": [1.0, 0.0, 0.0]},
        "trials": {"sweep-0": {"view": "detailed", "start": [0.6, 0.35, 1.0], "end": [0.6, -0.35, 1.0],
                               "press": [0.6, 0.25, 1.0], "release": [0.6, -0.25, 1.0], "up": [0, 0, 1],
                               "height_m": 0.3, "speed_mps": 0.3}},
    }


def _remaining_segments(points: np.ndarray, sc: float, ec: float) -> list[tuple[float, float]]:
    """Arc-length interval still to draw of a polyline: [sc, 1 - ec] of its length (eq. 8.3-8.4)."""
    a, b = max(0.0, sc), min(1.0, 1.0 - ec)
    return [(a, b)] if b > a else []


def heatmap_density(scene: dict, progress: dict[int, tuple[float, float, bool]] | None = None,
                    step_m: float | None = None) -> np.ndarray:
    """Length (m) of the still-to-draw lines inside each heatmap pixel, shape (nx, ny).

    Steps along every line at ``step_m`` (default cell/20) and adds each
    step's length to the pixel its midpoint projects to on the work plane,
    as ch. 8.3.2 does for the lines its octree radius query returns (a
    radius query only narrows the lines to step along; the sum is the same).
    ``progress``: line id -> (start_completion, end_completion, completed).
    """
    hm, wp = scene["heatmap"], scene["work_plane"]
    cell, nx, ny = hm["cell_m"], hm["nx"], hm["ny"]
    o, xa, ya = (np.asarray(a, float) for a in (hm["origin"], wp["x_axis"], wp["y_axis"]))
    step = step_m or cell / 20
    dens = np.zeros((nx, ny))
    progress = progress or {}
    for line in scene.get("lines", []):
        sc, ec, done = progress.get(line["id"], (0.0, 0.0, False))
        if done:
            continue
        pts = np.asarray(line["points"], float)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        cum = np.concatenate([[0], np.cumsum(seg)])
        total = cum[-1]
        for a, b in _remaining_segments(pts, sc, ec):
            la, lb = a * total, b * total
            n = max(1, int(math.ceil((lb - la) / step)))
            s = la + (np.arange(n) + 0.5) * (lb - la) / n   # midpoints of n equal steps
            xyz = np.stack([np.interp(s, cum, pts[:, k]) for k in range(3)], -1)
            rel = xyz - o
            i = np.floor(rel @ xa / cell).astype(int)
            j = np.floor(rel @ ya / cell).astype(int)
            ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
            np.add.at(dens, (i[ok], j[ok]), (lb - la) / n)
    return dens


def spray_scene(config: str | None = None, overrides: Sequence[str] = ()) -> dict:
    """The spray rig's target as a scene: the mesh hhr-paint colours, in the world, with
    the id it publishes in ``paint_state_t.mesh`` (the same config and ``--set``
    overrides as hhr-paint give the same target: ``hhr.spray.common``)."""

    from hhr.spray import common
    cfg = common.load_config(config, overrides)
    t = common.world_target(cfg)
    return {"version": SCENE_VERSION, "name": f"spray: {t.name}",
            "meshes": [{"id": t.name, "vertices": np.round(t.vertices, 6).tolist(), "faces": t.faces.tolist()}]}


def main(argv=None) -> int:
    """hhr-viewer-scene: write the example scene, or the spray rig's target (``--spray``)."""
    from hhr import process
    p = process.parser("hhr-viewer-scene", "Write an hhr-viewer scene JSON file: the example scene, or with "
                       "--spray the spray rig's target mesh (as hhr-paint loads it)", bus=False, raw_description=False,
                       config_help="with --spray: the spray config (default config/spray.toml)",
                       set_example="target.mesh=plate: with --spray, as given to hhr-paint")
    p.add_argument("-o", "--output", required=True, help="file to write")
    p.add_argument("--faces", type=int, default=800, help="approximate face count of the example's spray target")
    p.add_argument("--lines", type=int, default=6, help="drawing lines of the example")
    p.add_argument("--spray", action="store_true", help="the spray rig's target instead of the example")

    def run(proc, a) -> int:
        if a.spray:
            try:
                sc = spray_scene(a.config, a.set)
            except ValueError as e:      # ConfigError (a ValueError) too: a target that cannot be used
                return proc.fail(str(e), process.EXIT_CONFIG_ERROR)
        else:
            if a.faces < 2 or a.lines < 1:
                p.error("--faces must be >= 2 and --lines >= 1")
            sc = example_scene(a.faces, a.lines)
        write(sc, a.output)
        return 0
    return process.main("hhr-viewer-scene", p, run, argv)
