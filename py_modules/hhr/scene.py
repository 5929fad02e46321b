"""The scene file format: the geometry the bus does not carry (docs/viewer.md).

A leaf module: the planners write scenes (``hhr.drawing.process``, ``hhr-viewer-scene``), the
viewer and the Foxglove export read them; all check them here. A scene is one JSON object,
every coordinate in the mocap world frame (m):

```
{
  "version": 1,
  "lines":  [{"id": 0, "points": [[x, y, z], ...]}, ...],   # drawing task; id = line_progress2_t.line_id
  "work_plane": {"origin": [x,y,z], "x_axis": [..], "y_axis": [..]},   # the drawing plane (unit, orthogonal axes)
  "heatmap": {"origin": [x,y,z], "cell_m": 0.06, "nx": 10, "ny": 8},  # grid on the work plane (origin = corner)
  "meshes": [{"id": "target", "vertices": [[x,y,z], ...], "faces": [[i,j,k], ...]}],  # paint_state_t.mesh / cells
  "robot":  {"reach_centre_body": [x,y,z], "reach_radius_m": 0.06, "tool_axis_body": [0,0,1]},
  "trials": {"<task id>": {"view": "detailed", "start": [..], "end": [..], "press": [..],
                           "release": [..], "up": [0,0,1], "height_m": 0.3, "speed_mps": 0.3}}
}
```

Every key but ``version`` is optional.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

SCENE_VERSION = 1


class SceneError(ValueError):
    """A scene file that cannot be used; the message names the file and the key."""


def _vec(v, where: str, n: int = 3) -> list[float]:
    if not isinstance(v, (list, tuple)) or len(v) != n or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v):
        raise SceneError(f"{where}: expected {n} finite numbers, got {v!r}")
    return [float(x) for x in v]


def _num(v, where: str, positive: bool = True) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
        raise SceneError(f"{where}: expected a {'positive ' if positive else ''}number, got {v!r}")
    return float(v)


def validate(scene: dict, where: str = "scene") -> dict:
    """Check a scene dict (raises ``SceneError`` naming the key); returns it unchanged."""
    if not isinstance(scene, dict):
        raise SceneError(f"{where}: expected a JSON object")
    known = {"version", "lines", "work_plane", "heatmap", "meshes", "robot", "trials", "name"}
    unknown = set(scene) - known
    if unknown:
        raise SceneError(f"{where}: unknown key(s) {', '.join(sorted(unknown))} (known: {', '.join(sorted(known))})")
    if scene.get("version") != SCENE_VERSION:
        raise SceneError(f"{where}.version: expected {SCENE_VERSION}, got {scene.get('version')!r}")
    ids = set()
    for i, line in enumerate(scene.get("lines", [])):
        w = f"{where}.lines[{i}]"
        if not isinstance(line, dict) or not isinstance(line.get("id"), int) or isinstance(line.get("id"), bool):
            raise SceneError(f"{w}.id: expected an integer line id")
        if line["id"] in ids:
            raise SceneError(f"{w}.id: line id {line['id']} appears twice")
        ids.add(line["id"])
        pts = line.get("points")
        if not isinstance(pts, list) or len(pts) < 2:
            raise SceneError(f"{w}.points: expected at least 2 points")
        for j, p in enumerate(pts):
            _vec(p, f"{w}.points[{j}]")
    if "work_plane" in scene:
        wp = scene["work_plane"]
        o, x, y = (_vec(wp.get(k), f"{where}.work_plane.{k}") for k in ("origin", "x_axis", "y_axis"))
        ax, ay = np.array(x), np.array(y)
        if abs(np.linalg.norm(ax) - 1) > 1e-6 or abs(np.linalg.norm(ay) - 1) > 1e-6 or abs(ax @ ay) > 1e-6:
            raise SceneError(f"{where}.work_plane: x_axis and y_axis must be orthogonal unit vectors")
    if "heatmap" in scene:
        hm = scene["heatmap"]
        if "work_plane" not in scene:
            raise SceneError(f"{where}.heatmap: needs a work_plane")
        _vec(hm.get("origin"), f"{where}.heatmap.origin")
        _num(hm.get("cell_m"), f"{where}.heatmap.cell_m")
        for k in ("nx", "ny"):
            if not isinstance(hm.get(k), int) or not 0 < hm[k] <= 1024:
                raise SceneError(f"{where}.heatmap.{k}: expected an integer in 1..1024")
    for i, mesh in enumerate(scene.get("meshes", [])):
        w = f"{where}.meshes[{i}]"
        if not isinstance(mesh, dict) or not isinstance(mesh.get("id"), str):
            raise SceneError(f"{w}.id: expected a string")
        v = np.asarray(mesh.get("vertices"), dtype=float)
        f = np.asarray(mesh.get("faces"))
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise SceneError(f"{w}.vertices: expected a list of [x, y, z]")
        if f.ndim != 2 or f.shape[1] != 3 or f.dtype.kind not in "iu":
            raise SceneError(f"{w}.faces: expected a list of [i, j, k] vertex indices")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise SceneError(f"{w}.faces: vertex index out of range 0..{len(v) - 1}")
    if "robot" in scene:
        r = scene["robot"]
        _vec(r.get("reach_centre_body"), f"{where}.robot.reach_centre_body")
        _num(r.get("reach_radius_m"), f"{where}.robot.reach_radius_m")
        if "tool_axis_body" in r:
            _vec(r["tool_axis_body"], f"{where}.robot.tool_axis_body")
    for task, t in scene.get("trials", {}).items():
        w = f"{where}.trials[{task!r}]"
        if not isinstance(t, dict):
            raise SceneError(f"{w}: expected an object")
        if t.get("view", "detailed") not in ("detailed", "basic"):
            raise SceneError(f"{w}.view: expected 'detailed' or 'basic'")
        for k in ("start", "end"):
            _vec(t.get(k), f"{w}.{k}")
        for k in ("press", "release", "up"):
            if k in t:
                _vec(t[k], f"{w}.{k}")
        _num(t.get("speed_mps", 0.3), f"{w}.speed_mps")
        _num(t.get("height_m", 0.3), f"{w}.height_m")
    return scene


def load(path: str | Path) -> dict:
    p = Path(path)
    try:
        scene = json.loads(p.read_text())
    except FileNotFoundError:
        raise SceneError(f"{p}: no such scene file") from None
    except json.JSONDecodeError as e:
        raise SceneError(f"{p}: not JSON: {e}") from None
    return validate(scene, str(p))


def write(scene: dict, path: str | Path) -> None:
    """Validate, then write atomically (a viewer starting meanwhile never reads half a file)."""
    validate(scene)
    tmp = f"{path}.tmp"
    Path(tmp).write_text(json.dumps(scene, separators=(",", ":")))
    os.replace(tmp, path)
