"""The SVD method (ch. 4.2, 4.3.1): weighted Kabsch/Umeyama with the reflection fix."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hhr.ar.align import AlignmentError, DegenerateError, fit_rigid, transform_error, make_T


def random_case(n=8, seed=0):
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=rng)
    t = rng.normal(size=3)
    A = rng.normal(size=(n, 3))
    return A, R, t, R.apply(A) + t


def test_known_transform_recovered_exactly_from_noiseless_points():
    A, R, t, B = random_case()
    dut = fit_rigid(A, B)
    ep, er = transform_error(dut.T, make_T(R, t))
    assert ep < 1e-12 and er < 1e-12
    assert dut.rms < 1e-12


def test_noisy_points_give_residuals_at_the_noise_level():
    A, R, t, B = random_case(n=200, seed=1)
    rng = np.random.default_rng(2)
    B = B + rng.normal(scale=1e-3, size=B.shape)
    dut = fit_rigid(A, B)
    ep, er = transform_error(dut.T, make_T(R, t))
    assert ep < 5e-4 and er < 5e-4
    # 3 axes of 1 mm noise: RMS distance about sqrt(3) mm (minus the fitted dof)
    assert 1.4e-3 < dut.rms < 2.0e-3
    assert dut.residuals.shape == (200,)


def test_zero_weight_outlier_is_ignored():
    A, R, t, B = random_case(n=10, seed=3)
    B[4] += [0.5, -0.3, 0.2]
    w = np.ones(10)
    w[4] = 0
    dut = fit_rigid(A, B, weights=w)
    assert transform_error(dut.T, make_T(R, t))[0] < 1e-12
    assert dut.residuals[4] > 0.5          # the outlier's own residual is reported
    unweighted = fit_rigid(A, B)
    assert transform_error(unweighted.T, make_T(R, t))[0] > 1e-2


def test_reflection_case_where_thesis_eq_4_5_returns_a_mirror():
    # given a mirrored point set (e.g. a constellation measured in a left-handed
    # CAD export), the plain R = V U^T of eq. 4.3-4.5 is the reflection
    A, R, t, _ = random_case(n=6, seed=4)
    M = np.diag([1.0, 1.0, -1.0])
    B = A @ (R.as_matrix() @ M).T + t
    A0, B0 = A - A.mean(0), B - B.mean(0)
    U, S, Vt = np.linalg.svd(A0.T @ B0)
    R_plain = Vt.T @ U.T                   # eq. 4.5 (with numpy's H = U S Vt)
    assert np.linalg.det(R_plain) == pytest.approx(-1.0)
    dut = fit_rigid(A, B)
    assert np.linalg.det(dut.R) == pytest.approx(1.0)
    np.testing.assert_allclose(dut.R @ dut.R.T, np.eye(3), atol=1e-12)


def test_near_planar_noisy_set_gets_a_proper_rotation():
    # four almost coplanar markers and noise: the plain SVD solution flips sign
    rng = np.random.default_rng(5)
    A = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 1e-4]])
    R = Rotation.random(random_state=rng)
    flips = 0
    for k in range(200):
        B = R.apply(A) + rng.normal(scale=2e-3, size=A.shape)
        A0, B0 = A - A.mean(0), B - B.mean(0)
        U, S, Vt = np.linalg.svd(A0.T @ B0)
        flips += np.linalg.det(Vt.T @ U.T) < 0
        assert np.linalg.det(fit_rigid(A, B).R) == pytest.approx(1.0)
    assert flips > 0                        # the case exists in this data


def test_umeyama_scale():
    A, R, t, _ = random_case(n=12, seed=6)
    B = 0.25 * R.apply(A) + t
    dut = fit_rigid(A, B, with_scale=True)
    assert dut.scale == pytest.approx(0.25, rel=1e-12)
    assert transform_error(dut.T, make_T(R, t))[0] < 1e-12


@pytest.mark.parametrize("A,B,match", [
    (np.zeros((2, 3)), np.zeros((2, 3)), "at least 3"),
    (np.outer(np.arange(5.0), [1, 2, 3]), np.outer(np.arange(5.0), [3, 2, 1]), "collinear"),
    (np.ones((4, 3)), np.ones((4, 3)), "collinear or coincident"),
])
def test_degenerate_inputs_are_rejected(A, B, match):
    with pytest.raises(DegenerateError, match=match):
        fit_rigid(A, B)


def test_nearly_collinear_points_are_rejected():
    A = np.outer(np.arange(6.0), [1, 0, 0]) + np.array([0, 1e-6, 0]) * np.arange(6)[:, None] ** 2
    with pytest.raises(DegenerateError, match="collinear"):
        fit_rigid(A, A + 1)


@pytest.mark.parametrize("A,B,match", [
    (np.zeros((4, 2)), np.zeros((4, 2)), r"\(N, 3\)"),
    (np.zeros((4, 3)), np.zeros((5, 3)), "correspond"),
    (np.full((4, 3), np.nan), np.zeros((4, 3)), "NaN"),
])
def test_malformed_inputs_are_rejected(A, B, match):
    with pytest.raises(AlignmentError, match=match):
        fit_rigid(A, B)


def test_negative_weights_are_rejected():
    A, _, _, B = random_case()
    with pytest.raises(AlignmentError, match="weights"):
        fit_rigid(A, B, weights=-np.ones(len(A)))


def test_constellation_to_model_frame_gives_the_model_pose_in_the_world():
    from hhr.ar.align import inv_T, model_pose
    rng = np.random.default_rng(7)
    markers_model = rng.normal(scale=0.1, size=(5, 3))             # from CAD / a scan
    T_con_model = make_T(Rotation.random(random_state=rng), rng.normal(size=3) * 0.1)  # arbitrary
    markers_con = markers_model @ T_con_model[:3, :3].T + T_con_model[:3, 3]
    T_world_model = make_T(Rotation.random(random_state=rng), rng.normal(size=3))
    T_world_con = T_world_model @ inv_T(T_con_model)               # what the mocap reports
    fit = fit_rigid(markers_con, markers_model)                    # T_model_con
    dut = model_pose(T_world_con, fit.T)
    np.testing.assert_allclose(dut, T_world_model, atol=1e-12)
    # eq. 4.8 as printed (T_c T_con) is not it
    assert not np.allclose(fit.T @ T_world_con, T_world_model, atol=1e-3)
