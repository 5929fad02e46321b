"""First-hit ray casting into a target mesh with a BVH.

``EmbreeCaster`` (Intel Embree through the ``embreex`` wheel) is the one the
paint model uses: bench/spray measures it against CGAL's AABB tree
(``CgalCaster``, the ``hhr-raycast-cgal`` program) on the same rays and it is
both correct (same faces) and faster; see README for the figures.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .mesh import Target, write_off


class EmbreeCaster:
    """Embree BVH over a target's triangles. Coordinates are shifted to the mesh's
    bounding-box centre before the float32 conversion Embree needs, so precision
    does not depend on where the target sits in the world."""

    def __init__(self, target: Target):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
        self.origin = 0.5 * (target.vertices.min(axis=0) + target.vertices.max(axis=0))
        self.scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=self.scene, vertices=(target.vertices - self.origin).astype(np.float32),
                     indices=target.faces.astype(np.int32))
        self.n_faces = target.n_cells

    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """origins, dirs (N,3) -> (face (N,) int, -1 = miss; dist (N,) in units of |dir|, inf on miss)."""
        o = np.ascontiguousarray(np.asarray(origins, float) - self.origin, dtype=np.float32)
        d = np.ascontiguousarray(dirs, dtype=np.float32)
        if o.ndim != 2 or o.shape[1] != 3 or d.shape != o.shape:
            raise ValueError(f"cast: origins and dirs must both be (N,3), got {o.shape} and {d.shape}")
        if len(o) == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        r = self.scene.run(o, d, output=1)
        face = r["primID"].astype(np.int64)
        face[r["geomID"] < 0] = -1
        dist = np.where(face >= 0, r["tfar"].astype(np.float64), np.inf)
        return face, dist


    def blocked(self, origins: np.ndarray, dirs: np.ndarray, max_dist: np.ndarray) -> np.ndarray:
        """(N,) bool: does any face lie on the ray within max_dist (|dir| units)?"""
        o = np.ascontiguousarray(np.asarray(origins, float) - self.origin, dtype=np.float32)
        d = np.ascontiguousarray(dirs, dtype=np.float32)
        if len(o) == 0:
            return np.zeros(0, bool)
        dist = np.ascontiguousarray(np.broadcast_to(max_dist, (len(o),)), dtype=np.float32)
        prim = self.scene.run(o, d, dists=dist)
        return np.asarray(prim) >= 0


def cgal_program() -> str:
    here = Path(__file__).resolve().parents[3] / "build" / "bin" / "hhr-raycast-cgal"
    if here.exists():
        return str(here)
    found = shutil.which("hhr-raycast-cgal")
    if not found:
        raise FileNotFoundError("hhr-raycast-cgal not found: run `make build` (needs libcgal-dev)")
    return found


class CgalCaster:
    """CGAL AABB tree through ``hhr-raycast-cgal`` (one process per call: for the
    benchmark and cross-checks, not the per-step loop). ``last_timing`` holds the
    program's own build/cast timing, which excludes process start and file I/O."""

    def __init__(self, target: Target):
        self.target = target
        self.last_timing: dict = {}

    def cast(self, origins, dirs, repeats: int = 1):
        o = np.asarray(origins, np.float64)
        d = np.asarray(dirs, np.float64)
        with tempfile.TemporaryDirectory() as tmp:
            mesh, rays, out = Path(tmp) / "m.off", Path(tmp) / "r.bin", Path(tmp) / "o.bin"
            write_off(mesh, self.target.vertices, self.target.faces)
            np.ascontiguousarray(np.hstack([o, d]), dtype="<f8").tofile(rays)
            r = subprocess.run([cgal_program(), str(mesh), str(rays), str(out), "--repeats", str(repeats)],
                               capture_output=True, text=True)
            if r.returncode != 0:
                raise RuntimeError(f"hhr-raycast-cgal: {r.stderr.strip()}")
            self.last_timing = json.loads(r.stdout.strip().splitlines()[-1])
            raw = out.read_bytes()
        n = len(o)
        face = np.frombuffer(raw[: 4 * n], dtype="<i4").astype(np.int64)
        dist = np.frombuffer(raw[4 * n:], dtype="<f8").copy()
        return face, dist
