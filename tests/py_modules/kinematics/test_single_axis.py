"""The numpy gantry map: hand-checked points and the committed config."""
from __future__ import annotations

import numpy as np
import pytest

from hhr.kinematics import gantry_map, load_T_body_nozzle


def test_points_on_off_and_beyond_the_nozzle_line():
    T = np.eye(4)
    T[:3, :3] = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]  # N's z (gantry) along world -x, N's x along world z
    T[:3, 3] = [1.0, 2.0, 0.5]
    targets = [[1.0 - 0.05, 2.0, 0.5],          # 50 mm up the gantry, on the line
               [1.0 - 0.3, 2.01, 0.5 + 0.02],   # 300 mm: beyond the 200 mm stroke, off to the side
               [1.0, 2.0, 0.5]]
    m = gantry_map(T, targets, 0.2)
    np.testing.assert_allclose(m.pos_m, [0.05, 0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(m.along_clamp_m, [0, 0.2, 0], atol=1e-15)
    np.testing.assert_allclose(m.out_of_plane_m[1], [0.02, 0.01], atol=1e-15)
    assert m.clamp_dist_m[0] == pytest.approx(0, abs=1e-15)
    assert m.clamp_dist_m[1] == pytest.approx(np.sqrt(0.2 ** 2 + 0.02 ** 2 + 0.01 ** 2))


def test_reads_the_committed_config(repo):
    T, stroke = load_T_body_nozzle(repo / "config/robots/single_axis.toml")
    assert stroke == 0.2 and T.shape == (4, 4)
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-15)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        gantry_map(T, [[1.0, 2.0]], stroke)
