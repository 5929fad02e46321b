"""Target meshes, the ray casters and the paint model (given / when / then)."""
import numpy as np
import pytest
import trimesh

from hhr.spray import mesh as M
from hhr.spray.raycast import CgalCaster, EmbreeCaster
from hhr.spray.spray import deposit_rays, expected_density, metrics, step_score

FACING = np.eye(3)  # nozzle axis +x, gantry +y, sweep +z


@pytest.fixture(scope="module")
def plane():
    # a 0.3 m plate on x = 0 facing -x, moved to x = 0.1
    t = M.plane_target(0.3, 0.005)
    return t.transformed(np.eye(3), [0.1, 0, 0])


@pytest.fixture(scope="module")
def cube():
    return M.cube_target()


def test_cube_target_is_even_closed_and_has_three_34mm_circles(cube):
    v, f, stats = M.remesh(*_box(), 0.003)
    assert stats["closed"] and stats["min_angle_deg"] > 15
    assert 0.5 * 0.003 < stats["mean_edge_m"] < 1.5 * 0.003
    circles = 3 * np.pi * (M.CUBE_CIRCLE_D_M / 2) ** 2
    area = cube.areas[cube.required > 0].sum()
    assert area == pytest.approx(circles, rel=0.06)
    # every target cell looks up (the three top faces), none on the lower three
    assert np.all(cube.normals[cube.required > 0, 2] > 0.5)
    assert cube.areas.sum() == pytest.approx(6 * M.CUBE_SIDE_M ** 2, rel=1e-6)


def _box():
    b = trimesh.creation.box(extents=[M.CUBE_SIDE_M] * 3)
    return b.vertices, b.faces


def test_torso_patterns_lie_on_the_front_and_differ():
    t = {k: M.torso_target(k) for k in ("area", "strips", "spots")}
    for tt in t.values():
        sel = tt.required > 0
        assert sel.sum() > 50 and np.all(tt.normals[sel, 0] < 0)
    # boundary-to-area ratio rises through the patterns (fig. 7.3): fewer cells, same mesh
    assert t["area"].required.sum() > t["strips"].required.sum() > t["spots"].required.sum()


def test_bad_mesh_file_is_named(tmp_path):
    p = tmp_path / "bad.obj"
    p.write_text("this is not a mesh\n")
    with pytest.raises(M.MeshError, match="bad.obj"):
        M.load_mesh(p)
    with pytest.raises(M.MeshError, match="no such"):
        M.load_mesh(tmp_path / "missing.stl")


def test_load_mesh_file_and_remesh(tmp_path):
    p = tmp_path / "box.stl"
    trimesh.creation.box(extents=[0.05, 0.04, 0.03]).export(p)
    t = M.load_target(str(p), edge_m=0.004)
    assert t.areas.sum() == pytest.approx(2 * (0.05 * 0.04 + 0.05 * 0.03 + 0.04 * 0.03), rel=1e-6)
    assert t.n_cells > 200


@pytest.mark.parametrize("caster_cls", [EmbreeCaster, CgalCaster])
def test_ray_caster_hits_plane_where_geometry_says(plane, caster_cls):
    rng = np.random.default_rng(1)
    n = 2000
    d = np.column_stack([np.ones(n), rng.uniform(-1, 1, (n, 2))])
    o = np.zeros((n, 3))
    face, dist = caster_cls(plane).cast(o, d)
    hit_expected = np.all(np.abs(0.1 * d[:, 1:] / d[:, :1]) < 0.15 - 1e-4, axis=1)
    assert np.array_equal(face >= 0, hit_expected)
    h = face >= 0
    assert np.allclose(dist[h], 0.1 / d[h, 0], rtol=1e-5)   # |d| units
    # the hit point lies in the face that was returned
    pts = o[h] + d[h] * dist[h, None]
    tri = plane.vertices[plane.faces[face[h]]]
    bary = trimesh.triangles.points_to_barycentric(tri, pts)
    assert np.all(bary > -1e-4)


def test_ray_caster_sphere_distances_and_misses():
    s = trimesh.creation.icosphere(5)     # radius 1, faceted: hits within 1e-3 of the sphere
    t = M.Target("sphere", s.vertices, s.faces, np.zeros(len(s.faces)))
    rng = np.random.default_rng(2)
    o = rng.normal(size=(1000, 3))
    o *= 3 / np.linalg.norm(o, axis=1, keepdims=True)
    face, dist = EmbreeCaster(t).cast(o, -o / 3)
    assert np.all(face >= 0) and np.allclose(dist, 2.0, atol=2e-3)
    face, dist = EmbreeCaster(t).cast(o, o / 3)    # pointing away
    assert np.all(face == -1) and np.all(np.isinf(dist))


def test_embree_and_cgal_agree_on_cube(cube):
    rng = np.random.default_rng(3)
    o = np.tile([-0.2, 0.0, 0.04], (5000, 1))
    d = np.column_stack([np.ones(5000), rng.normal(0, 0.15, (5000, 2))])
    fe, de = EmbreeCaster(cube).cast(o, d)
    fc, dc = CgalCaster(cube).cast(o, d)
    assert np.mean(fe == fc) > 0.998   # ties on shared edges may go either way
    both = (fe >= 0) & (fc >= 0)
    assert np.allclose(de[both], dc[both], atol=1e-5)


def test_paint_is_conserved_and_every_hit_accumulates(cube):
    rng = np.random.default_rng(4)
    caster = EmbreeCaster(cube)
    pos = np.array([-0.1, 0.0, 0.05])
    # wide spray: part of the paint misses the cube
    incr, missed = deposit_rays(caster, cube, pos, FACING, 2.0e-4, 4096, 0.4, rng)
    landed = float((incr * cube.areas).sum())
    assert 0 < missed < 2.0e-4
    assert landed + missed == pytest.approx(2.0e-4, rel=1e-12)
    # a needle-thin spray puts every ray on one face: all of them accumulate there
    incr, missed = deposit_rays(caster, cube, pos, FACING, 1.0e-4, 512, 1e-9, rng)
    assert missed == 0 and np.count_nonzero(incr) == 1
    assert float((incr * cube.areas).sum()) == pytest.approx(1.0e-4)


def test_flux_falls_with_distance_squared_and_kernel_matches_rays():
    plate = M.plane_target(0.3, 0.005)
    rng = np.random.default_rng(5)
    got = []
    for dist in (0.1, 0.2):
        t = plate.transformed(np.eye(3), [dist, 0, 0])
        incr, _ = deposit_rays(EmbreeCaster(t), t, np.zeros(3), FACING, 1.0, 400_000, 0.08, rng)
        centre = np.hypot(t.centroids[:, 1], t.centroids[:, 2]) < 0.7 * 0.08 * dist
        got.append(incr[centre].mean())
        # the ray-free expectation agrees with the rays face by face (statistically)
        exp = expected_density(t.centroids, t.normals, np.zeros(3), FACING, 0.08)
        near = np.hypot(t.centroids[:, 1], t.centroids[:, 2]) < 1.5 * 0.08 * dist
        assert np.sum(incr[near] * t.areas[near]) == pytest.approx(np.sum(exp[near] * t.areas[near]), rel=0.02)
    assert got[0] / got[1] == pytest.approx(4.0, rel=0.08)


def test_step_score_rewards_need_and_punishes_excess():
    p = np.array([1.0, 1.0, 0.0])
    h = np.array([0.0, 0.8, 0.0])
    q = np.array([0.5, 0.5, 0.1])
    # cell 0: 0.5 useful; cell 1: 0.2 useful, 0.3 excess; cell 2: 0.1 excess
    assert step_score(q, h, p, punish=2.0) == pytest.approx(0.7 - 2.0 * 0.4)


def test_metrics(cube):
    paint = cube.required.copy()
    m = metrics(paint, cube, punish=1.0)
    assert m["coverage"] == 1.0 and m["mse"] == 0.0 and m["overspray"] == 0.0
    paint[cube.required == 0] = 0.5
    m2 = metrics(paint, cube, punish=1.0)
    assert m2["overspray"] > 0.5 and m2["score"] < m["score"]
