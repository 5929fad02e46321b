"""Target meshes: loading, CGAL remeshing, per-face geometry, the built-in targets.

Paint lives on the faces of the *remeshed* target (one cell per face; see
README "Paint storage"). Faces are made even by CGAL's isotropic remeshing
(``hhr-remesh``, c_modules/mesh) because the thesis warns that thin triangles
break the density sampling (ch. 6.2.2) and because uneven cells make the
per-cell MSE of ch. 7.3.2.3 meaningless.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import trimesh


class MeshError(ValueError):
    """A mesh that cannot be used; the message names the file or the problem."""


@dataclasses.dataclass
class Target:
    """A prepared target: triangles in the target frame plus the required density per face.

    vertices (V,3) m · faces (F,3) int · required (F,) relative density (1.0 = one full dose).
    Derived per face: centroids (F,3), normals (F,3) unit outward, areas (F,) m².
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    required: np.ndarray

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        self.required = np.ascontiguousarray(self.required, dtype=np.float64)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise MeshError(f"{self.name}: vertices must be (V,3), got {self.vertices.shape}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3 or len(self.faces) == 0:
            raise MeshError(f"{self.name}: faces must be (F,3) with F > 0, got {self.faces.shape}")
        if self.required.shape != (len(self.faces),):
            raise MeshError(f"{self.name}: required must have one value per face")
        tri = self.vertices[self.faces]
        self.centroids = tri.mean(axis=1)
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        self.areas = 0.5 * np.linalg.norm(cross, axis=1)
        if np.any(self.areas <= 0):
            raise MeshError(f"{self.name}: {int(np.sum(self.areas <= 0))} degenerate (zero-area) faces")
        self.normals = cross / (2 * self.areas[:, None])

    @property
    def n_cells(self) -> int:
        return len(self.faces)

    def transformed(self, R: np.ndarray, p: np.ndarray) -> "Target":
        """The same target with vertices mapped x -> R x + p (target frame -> world)."""
        return Target(self.name, self.vertices @ np.asarray(R).T + np.asarray(p), self.faces, self.required)


def load_mesh(path: str | Path) -> trimesh.Trimesh:
    """Read an OBJ/STL/PLY/OFF file as one triangle mesh (scenes are concatenated)."""
    p = Path(path)
    if not p.exists():
        raise MeshError(f"{p}: no such mesh file")
    try:
        m = trimesh.load(p, force="mesh", process=True)
    except Exception as e:  # trimesh raises many types for bad files
        raise MeshError(f"{p}: cannot read mesh: {e}") from e
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise MeshError(f"{p}: no triangles in file")
    return m


def remesh_program() -> str:
    """Path of the CGAL remesher (build/bin/hhr-remesh, or on PATH)."""
    here = Path(__file__).resolve().parents[3] / "build" / "bin" / "hhr-remesh"
    if here.exists():
        return str(here)
    found = shutil.which("hhr-remesh")
    if not found:
        raise MeshError("hhr-remesh not found: run `make build` (needs libcgal-dev)")
    return found


def cache_dir() -> Path:
    d = Path(os.environ.get("HHR_CACHE", Path.home() / ".cache" / "hhr")) / "meshes"
    d.mkdir(parents=True, exist_ok=True)
    return d


def remesh(vertices: np.ndarray, faces: np.ndarray, edge_m: float, iterations: int = 3,
           use_cache: bool = True) -> tuple[np.ndarray, np.ndarray, dict]:
    """Isotropic remeshing with CGAL (via ``hhr-remesh``); returns (vertices, faces, stats).

    Results are cached by content hash (meshes are generated, never committed).
    """
    if not edge_m > 0:
        raise MeshError(f"remesh: edge length must be > 0, got {edge_m}")
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    key = hashlib.sha1(vertices.tobytes() + faces.tobytes() + f"{edge_m:.9g}/{iterations}".encode()).hexdigest()[:16]
    cached = cache_dir() / f"{key}.npz"
    if use_cache and cached.exists():
        z = np.load(cached)
        return z["vertices"], z["faces"], json.loads(str(z["stats"]))
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.off", Path(tmp) / "out.off"
        write_off(src, vertices, faces)
        r = subprocess.run([remesh_program(), str(src), str(dst), "--edge", f"{edge_m:.9g}",
                            "--iterations", str(iterations)], capture_output=True, text=True)
        if r.returncode != 0:
            raise MeshError(f"hhr-remesh failed: {r.stderr.strip()}")
        stats = json.loads(r.stdout.strip().splitlines()[-1])
        v, f = read_off(dst)
    if use_cache:
        tmpfile = cached.with_suffix(f".{os.getpid()}.npz")
        np.savez(tmpfile, vertices=v, faces=f, stats=json.dumps(stats))
        os.replace(tmpfile, cached)
    return v, f, stats


def write_off(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(vertices)} {len(faces)} 0\n")
        np.savetxt(fh, vertices, fmt="%.17g")
        np.savetxt(fh, np.hstack([np.full((len(faces), 1), 3), faces]), fmt="%d")


def read_off(path: Path) -> tuple[np.ndarray, np.ndarray]:
    tokens = Path(path).read_text().split()
    if not tokens or tokens[0] != "OFF":
        raise MeshError(f"{path}: not an OFF file")
    nv, nf = int(tokens[1]), int(tokens[2])
    vals = tokens[4:]
    v = np.array(vals[: 3 * nv], dtype=np.float64).reshape(nv, 3)
    f = np.array(vals[3 * nv:], dtype=np.int64).reshape(nf, 4)
    if np.any(f[:, 0] != 3):
        raise MeshError(f"{path}: non-triangle faces")
    return v, f[:, 1:]


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation matrix taking unit vector a onto unit vector b (Rodrigues)."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    if np.linalg.norm(v) < 1e-12:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1, 0, 0] if abs(a[0]) < 0.9 else [0, 1, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


# --- built-in targets ---------------------------------------------------------

CUBE_SIDE_M = 0.060       # fig. 6.7: a 60 mm cube ...
CUBE_CIRCLE_D_M = 0.034   # ... with a 34 mm circle on each of its three top faces


def cube_target(edge_m: float = 0.003) -> Target:
    """The 60 mm cube of fig. 6.7 standing tilted on its base: one corner down, body
    diagonal vertical, so three faces look up; a 34 mm circle is centred on each.

    Target frame: the lowest corner at the origin, z up.
    """
    box = trimesh.creation.box(extents=[CUBE_SIDE_M] * 3)
    R = rotation_between(np.array([1.0, 1.0, 1.0]), np.array([0.0, 0.0, 1.0]))
    v0 = box.vertices @ R.T
    v0 -= [0, 0, v0[:, 2].min()]
    v, f, _ = remesh(v0, box.faces, edge_m)
    t = Target("cube", v, f, np.zeros(len(f)))
    centre = v0.mean(axis=0)
    face_normals = np.vstack([np.eye(3), -np.eye(3)]) @ R.T       # the six cube face normals
    side = np.argmax(t.normals @ face_normals.T, axis=1)
    face_centres = centre + face_normals * CUBE_SIDE_M / 2
    dist = np.linalg.norm(t.centroids - face_centres[side], axis=1)
    up = face_normals[side, 2] > 0
    t.required = np.where(up & (dist <= CUBE_CIRCLE_D_M / 2), 1.0, 0.0)
    return t


TORSO_HEIGHT_M = 0.60


def torso_surface(n_z: int = 40, n_theta: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """A mannequin-like torso: stacked ellipses (half-width a(z) along y, half-depth b(z)
    along x) with shoulders, waist and hips, closed by caps. Front faces -x."""
    z = np.linspace(0, TORSO_HEIGHT_M, n_z)
    s = z / TORSO_HEIGHT_M
    # half-widths: hips 0.165, waist 0.13 at 42 %, chest 0.18 at 80 %, rounding in to the neck
    a = 0.165 - 0.035 * np.exp(-((s - 0.42) / 0.18) ** 2) + 0.02 * np.exp(-((s - 0.8) / 0.15) ** 2)
    a *= np.sqrt(np.clip(1.0 - s ** 16, 0.25, None))
    b = 0.10 - 0.01 * np.exp(-((s - 0.42) / 0.18) ** 2) + 0.012 * np.exp(-((s - 0.72) / 0.12) ** 2)
    th = np.linspace(0, 2 * np.pi, n_theta, endpoint=False)
    X = -(b[:, None] * np.cos(th)[None])        # theta = 0 is the front (-x)
    Y = a[:, None] * np.sin(th)[None]
    Z = np.repeat(z[:, None], n_theta, axis=1)
    verts = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
    idx = np.arange(n_z * n_theta).reshape(n_z, n_theta)
    faces = []
    for i in range(n_z - 1):
        for j in range(n_theta):
            k = (j + 1) % n_theta
            faces += [[idx[i, j], idx[i, k], idx[i + 1, k]], [idx[i, j], idx[i + 1, k], idx[i + 1, j]]]
    bottom, top = len(verts), len(verts) + 1
    verts = np.vstack([verts, [0, 0, 0], [0, 0, TORSO_HEIGHT_M]])
    for j in range(n_theta):
        k = (j + 1) % n_theta
        faces += [[bottom, idx[0, k], idx[0, j]], [top, idx[-1, j], idx[-1, k]]]
    m = trimesh.Trimesh(verts, np.array(faces), process=True)
    m.fix_normals()
    return m.vertices, m.faces


def patch_pattern(y: np.ndarray, z: np.ndarray, angle: float, offset: tuple[float, float]) -> np.ndarray:
    """The benchmark's patches (two strips of different widths and a disc) on a plane's (y, z), turned by
    ``angle`` about the normal and shifted by ``offset``: the required density, 0 or 1 (hhr.spray.scenarios)."""
    c, s = np.cos(angle), np.sin(angle)
    yy, zz = y - offset[0], z - offset[1]
    u, w = c * yy + s * zz, -s * yy + c * zz       # pattern coordinates
    req = np.zeros_like(y)
    req[(np.abs(w - 0.025) < 0.0125) & (np.abs(u) < 0.09)] = 1.0      # a 25 mm strip
    req[(np.abs(w + 0.03) < 0.006) & (np.abs(u) < 0.07)] = 1.0        # a 12 mm strip
    req[np.hypot(u - 0.05, w + 0.065) < 0.018] = 1.0                  # a 36 mm disc
    return req


def torso_pattern(kind: str, centroids: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Required density on the torso's front for the three patterns of fig. 7.3.

    area: one 18 x 14 cm patch (area fill) · strips: four 2 cm bands 3 cm apart
    (detailed strips) · spots: six 4 cm discs (small isolated areas).
    """
    y, z = centroids[:, 1], centroids[:, 2]
    front = normals[:, 0] < -0.3
    if kind == "area":
        inside = (np.abs(y) <= 0.09) & (z >= 0.30) & (z <= 0.44)
    elif kind == "strips":
        inside = np.zeros(len(y), bool)
        for zc in (0.26, 0.31, 0.36, 0.41):
            inside |= (np.abs(z - zc) <= 0.01) & (np.abs(y) <= 0.10)
    elif kind == "spots":
        inside = np.zeros(len(y), bool)
        for yc, zc in [(-0.07, 0.42), (0.0, 0.44), (0.07, 0.42), (-0.07, 0.30), (0.0, 0.28), (0.07, 0.30)]:
            inside |= np.hypot(y - yc, z - zc) <= 0.02
    else:
        raise MeshError(f"unknown torso pattern {kind!r} (area, strips, spots)")
    return np.where(inside & front, 1.0, 0.0)


def torso_target(pattern: str = "area", edge_m: float = 0.008) -> Target:
    v0, f0 = torso_surface()
    v, f, _ = remesh(v0, f0, edge_m)
    t = Target(f"torso-{pattern}", v, f, np.zeros(len(f)))
    t.required = torso_pattern(pattern, t.centroids, t.normals)
    return t


def grid_plate(size_m: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """An n x n grid of triangle pairs on x = 0, |y|, |z| <= size/2, normals -x. A coarse
    grid, not two triangles, as the remesher's start: splitting two huge triangles is slow."""
    h = size_m / 2
    ys, zs = np.meshgrid(np.linspace(-h, h, n + 1), np.linspace(-h, h, n + 1), indexing="ij")
    v = np.stack([np.zeros(ys.size), ys.ravel(), zs.ravel()], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.stack([a, c, b], 1), np.stack([a, d, c], 1)])
    return v, f


def plane_target(size_m: float = 0.3, edge_m: float = 0.004, required=None, name: str = "plane") -> Target:
    """A square plate in the target frame's y-z plane at x = 0, facing -x (the sprayer).

    ``required``: None (all 0) or a function (y, z) -> density per face centroid.
    """
    v0, f0 = grid_plate(size_m, max(1, int(np.ceil(size_m / (4 * edge_m)))))
    v, f, _ = remesh(v0, f0, edge_m)
    t = Target(name, v, f, np.zeros(len(f)))
    if required is not None:
        t.required = np.asarray(required(t.centroids[:, 1], t.centroids[:, 2]), float)
    return t


BUILTIN = {
    "cube": lambda: cube_target(),
    "torso-area": lambda: torso_target("area"),
    "torso-strips": lambda: torso_target("strips"),
    "torso-spots": lambda: torso_target("spots"),
    "plate": lambda: _plate(),
    "inkjet-card": lambda: _inkjet_card(),
}


def _plate() -> Target:
    """A 0.3 m plate facing -x with the benchmark's patch pattern (two strips and a disc)."""
    t = plane_target(0.3, 0.004, required=lambda y, z: patch_pattern(y, z, 0.4, (0.0, 0.0)))
    t.name = "plate"
    return t


INKJET_SCALE = 1.0 / 6.0


def _inkjet_card() -> Target:
    """A 50 mm card facing -x with the plate's pattern at 1/6 scale (strips 4.2 and 2 mm wide, a
    6 mm disc): the inkjet robot's task (thesis appendix A: a 17.4 mm row of nozzles, "high
    detail, small coverage area"), cells of ~0.7 mm as the plate's 4 mm at 1/6."""
    k = 1.0 / INKJET_SCALE
    t = plane_target(0.3 * INKJET_SCALE, 0.004 * INKJET_SCALE,
                     required=lambda y, z: patch_pattern(k * y, k * z, 0.4, (0.0, 0.0)))
    t.name = "inkjet-card"
    return t


def load_target(spec: str, edge_m: float = 0.005, required_file: str | None = None) -> Target:
    """A built-in target by name, or a mesh file remeshed to ``edge_m`` with the required
    density per face read from ``required_file`` (.npy, one value per remeshed face)."""
    if spec in BUILTIN:
        return BUILTIN[spec]()
    m = load_mesh(spec)
    v, f, _ = remesh(m.vertices, m.faces, edge_m)
    req = np.zeros(len(f))
    if required_file:
        req = np.load(required_file)
        if req.shape != (len(f),):
            raise MeshError(f"{required_file}: expected {len(f)} values (one per remeshed face), got {req.shape}")
    return Target(Path(spec).stem, v, f, req)
