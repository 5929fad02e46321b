"""The octree against brute force: k-NN (plain and weighted, eq. 8.1/8.2), radius,
culling invariants after many inserts and removes, and errors for bad use."""
import numpy as np
import pytest

from hhr.octree import Octree, brute_knn, brute_radius


def assert_same_knn(got, want):
    """Same keys in order; same ids except that among points tied at the k-th key any may be returned."""
    (gi, gk), (wi, wk) = got, want
    assert len(gi) == len(wi)
    assert gk == pytest.approx(wk, abs=1e-12)
    assert len(set(gi.tolist())) == len(gi)
    if len(wk):
        strictly_nearer = set(wi[wk < wk[-1] - 1e-12].tolist())
        assert strictly_nearer <= set(gi.tolist())


def random_tree(rng, n, capacity=None, clustered=False, leaf_size=8):
    cap = capacity or n
    dut = Octree([0, 0, 0], [1, 1, 1], cap, leaf_size=leaf_size)
    if clustered:  # line ends cluster: many coincident points (shared ends of segments)
        centres = rng.random((max(1, n // 20), 3))
        pts = np.clip(centres[rng.integers(0, len(centres), n)] + rng.normal(0, 1e-3, (n, 3)), 0, 1)
        pts[1::2] = pts[0::2][: len(pts[1::2])]   # pairs of coincident points
    else:
        pts = rng.random((n, 3))
    dut.insert_many(np.arange(n), pts)
    return dut, pts


@pytest.mark.parametrize("clustered", [False, True])
def test_knn_and_radius_equal_brute_force(clustered):
    rng = np.random.default_rng(1)
    dut, pts = random_tree(rng, 3000, clustered=clustered)
    dut.check()
    ids = np.arange(len(pts))
    for q in rng.random((60, 3)):
        for k in (1, 8, 50):
            got = dut.knn(*q, k)
            assert_same_knn(got, brute_knn(pts, ids, q, [1.0], k))
            # each returned key is the true distance of the returned id (ties cannot hide a wrong id)
            assert np.linalg.norm(pts[got[0]] - q, axis=1) == pytest.approx(got[1], abs=1e-12)
        r = rng.uniform(0.01, 0.3)
        assert np.sort(dut.radius(*q, r)) == pytest.approx(brute_radius(pts, ids, q, r))


def test_weighted_metrics_of_eq_8_1_and_8_2_equal_brute_force():
    rng = np.random.default_rng(2)
    dut, pts = random_tree(rng, 2000)
    ids = np.arange(len(pts))
    for _ in range(40):
        f = rng.uniform(0, 1)
        E, C = rng.random(3), rng.random(3)
        # eq. 8.1: (1 - f) |E - p| + f |C - p|, only points inside the reach sphere
        anchors, w = np.array([E, C]), np.array([1 - f, f])
        R = rng.uniform(0.05, 0.4)
        for within in (None, C):
            got = dut.knn_weighted(anchors, w, 8, within_center=within, within_radius=R)
            assert_same_knn(got, brute_knn(pts, ids, anchors, w, 8, within, R))
        # eq. 8.2: (1 - f) |E - p| + f / n sum_i |W_i - p|, W a line of 7 points
        Wp = np.column_stack([np.full(7, 1.0), np.linspace(0, 1, 7), np.full(7, 0.5)])
        anchors = np.vstack([E, Wp])
        w = np.concatenate([[1 - f], np.full(7, f / 7)])
        assert_same_knn(dut.knn_weighted(anchors, w, 8), brute_knn(pts, ids, anchors, w, 8))
        # a ring of bias points by the distance to the nearest one (outside in)
        a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        ring = np.column_stack([0.5 + 0.45 * np.cos(a), 0.5 + 0.45 * np.sin(a), np.full(12, 0.5)])
        got = dut.knn_weighted(E[None], [1 - f], 8, nearest=ring, nearest_weight=f)
        assert_same_knn(got, brute_knn(pts, ids, E[None], [1 - f], 8, nearest=ring, nearest_weight=f))


def test_exact_and_culled_after_many_inserts_and_removes():
    rng = np.random.default_rng(3)
    cap = 1500
    dut = Octree([0, 0, 0], [1, 1, 1], cap, leaf_size=4)
    pts = rng.random((cap, 3))
    present = np.zeros(cap, bool)
    for step in range(20000):
        i = int(rng.integers(cap))
        if present[i]:
            dut.remove(i)
        else:
            # move the point on re-insert, as a re-entered partly drawn line does
            pts[i] = rng.random(3) if rng.random() < 0.5 else np.clip(pts[i] + rng.normal(0, 0.01, 3), 0, 1)
            dut.insert(i, pts[i])
        present[i] = not present[i]
        if step % 2000 == 0:
            dut.check()  # no empty leaf, no under-used octant, counts consistent
    dut.check()
    assert len(dut) == present.sum()
    ids = np.flatnonzero(present)
    for q in rng.random((50, 3)):
        assert_same_knn(dut.knn(*q, 8), brute_knn(pts[ids], ids, q, [1.0], 8))
        assert np.sort(dut.radius(*q, 0.1)) == pytest.approx(brute_radius(pts[ids], ids, q, 0.1))
    # emptying the tree culls everything back to an empty root
    for i in ids:
        dut.remove(int(i))
    dut.check()
    assert dut.stats() == {"points": 0, "nodes": 1, "leaves": 1, "depth": 0, "max_leaf": 0}
    assert len(dut.knn(0.5, 0.5, 0.5, 3)[0]) == 0


def test_tree_shrinks_when_points_leave():
    rng = np.random.default_rng(4)
    dut, pts = random_tree(rng, 4000)
    big = dut.stats()["nodes"]
    for i in range(3900):
        dut.remove(i)
    dut.check()
    assert dut.stats()["nodes"] < big / 10


def test_coincident_points_beyond_leaf_size_are_kept_at_max_depth():
    dut = Octree([0, 0, 0], [1, 1, 1], 50, leaf_size=2, max_depth=6)
    for i in range(50):
        dut.insert(i, [0.3, 0.3, 0.3])
    dut.check()
    assert dut.stats()["max_leaf"] == 50
    ids, d = dut.knn(0.3, 0.3, 0.3, 10)
    assert len(ids) == 10 and np.all(d == 0)
    for i in range(49):
        dut.remove(i)
    dut.check()
    assert dut.stats()["nodes"] == 1


def test_bad_use_is_an_error_not_a_crash():
    dut = Octree([0, 0, 0], [1, 1, 1], 4)
    for i in range(4):
        dut.insert(i, [0.1 * i, 0, 0])
    with pytest.raises(ValueError, match="at most 4 points"):
        dut.insert(4, [0.5, 0.5, 0.5])         # overfilling
    with pytest.raises(ValueError, match="already in the tree"):
        dut.insert(2, [0.5, 0.5, 0.5])
    dut.remove(1)
    with pytest.raises(ValueError, match="not in the tree"):
        dut.remove(1)                           # removing an absent point
    with pytest.raises(ValueError, match="outside 0..3"):
        dut.remove(-1)
    with pytest.raises(ValueError, match="outside the tree's bounds"):
        dut.insert(1, [2, 0, 0])
    with pytest.raises(ValueError, match="not finite"):
        dut.insert(1, [np.nan, 0, 0])
    with pytest.raises(ValueError, match="weights"):
        dut.knn_weighted([[0, 0, 0]], [-1.0], 2)
    with pytest.raises(ValueError, match="shape"):
        dut.knn_weighted([[0, 0]], [1.0], 2)
    dut.check()
    assert len(dut) == 3
