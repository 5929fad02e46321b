"""The viewer's heatmap (octree radius query + stepping) against the brute-force reference."""
from __future__ import annotations

import json

import numpy as np
import pytest

from hhr.viewer import example_scene, heatmap_density
from hhr.viewer.heatmap import LiveHeatmap, default_grid

pytest.importorskip("hhr.octree", reason="the octree extension is built by make build")


def test_matches_the_reference_as_progress_arrives():
    sc = example_scene()
    hm = LiveHeatmap(sc)
    np.testing.assert_allclose(hm.density, heatmap_density(sc), atol=1e-12)
    assert hm.max == pytest.approx(heatmap_density(sc).max())
    rng = np.random.default_rng(3)
    progress = {}
    for _ in range(30):
        lid = int(rng.integers(0, len(sc["lines"])))
        sc_, ec = float(rng.uniform(0, 0.6)), float(rng.uniform(0, 0.4))
        done = bool(rng.uniform() < 0.15)
        progress[lid] = (sc_, ec, done)
        assert hm.update(lid, sc_, ec, done)
        np.testing.assert_allclose(hm.compute(), heatmap_density(sc, progress), atol=1e-12)
    assert not hm.update(99, 0.1, 0.0, False)    # a line the scene does not have


def test_the_radius_query_decides_what_each_pixel_sums():
    """A pixel sums only the lines the octree returns: a line whose ends are far from a
    pixel still counts there when its middle crosses it (the search radius covers it)."""
    sc = example_scene(n_lines=1)
    sc["lines"] = [{"id": 0, "points": [[0.4, 0.3 - 0.01, 0.93], [0.4, 0.3 - 0.59, 0.93]]}]
    sc["heatmap"] = {"origin": sc["work_plane"]["origin"], "cell_m": 0.06, "nx": 10, "ny": 2}
    hm = LiveHeatmap(sc)
    ref = heatmap_density(sc)
    assert (ref[4:6, 0] > 0.05).all()          # the middle pixels, 0.25 m from either end
    np.testing.assert_allclose(hm.density, ref, atol=1e-12)
    q0 = hm.queries
    hm.compute()
    assert hm.queries - q0 == 20               # one radius query per pixel


def test_frame_and_default_grid():
    sc = example_scene()
    sc.pop("heatmap")
    sc["heatmap"] = default_grid(sc)
    assert sc["heatmap"]["cell_m"] == pytest.approx(2 * sc["robot"]["reach_radius_m"])
    hm = LiveHeatmap(sc)
    total = sum(np.linalg.norm(np.diff(np.array(l["points"]), axis=0), axis=1).sum() for l in sc["lines"])
    assert hm.density.sum() == pytest.approx(total, rel=1e-6)   # every line inside the derived grid
    f = json.loads(hm.frame(7, 123))
    assert (f["t"], f["id"], f["u"], f["nx"], f["ny"]) == ("heat", 7, 123, hm.nx, hm.ny)
    np.testing.assert_allclose(np.array(f["d"]).reshape(hm.nx, hm.ny), hm.density, atol=1e-6)
