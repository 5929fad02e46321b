"""ArUco board tracking on frames rendered from known poses, and ChArUco calibration."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hhr.bridges.codecs import aruco_track as at

K = np.array([[900.0, 0, 640], [0, 900, 360], [0, 0, 1]])
SPEC = at.BoardSpec()


def camera_above_board(rng, dist_m=0.30):
    bw, bh = SPEC.size_m
    xyz = [bw / 2 + rng.uniform(-0.02, 0.02), bh / 2 + rng.uniform(-0.02, 0.02), -dist_m]
    rpy = rng.uniform(-0.15, 0.15, 3)
    return at.inv(at.pose_from_xyz_rpy(xyz, rpy))  # T_cam_board


def errors(T_est, T_true):
    dp = np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])
    dr = np.linalg.norm(Rotation.from_matrix(T_est[:3, :3].T @ T_true[:3, :3]).as_rotvec())
    return dp, dr


def test_pose_recovered_within_1mm_and_5mrad_at_30cm():
    rng = np.random.default_rng(4)
    dut = at.Tracker(SPEC, K, np.zeros(5))
    for _ in range(6):
        T = camera_above_board(rng)
        bp = dut.board_pose(at.render_board_view(SPEC, K, T, (1280, 720)))
        assert bp is not None
        dp, dr = errors(bp.T_cam_board, T)
        assert dp < 1e-3 and dr < 5e-3, (dp, dr)


def test_frames_without_enough_markers_give_no_pose():
    rng = np.random.default_rng(5)
    dut = at.Tracker(SPEC, K, np.zeros(5), min_markers=4)
    T = camera_above_board(rng)
    img = at.render_board_view(SPEC, K, T, (1280, 720))
    hidden = img.copy()
    hidden[:, 300:] = 255  # a hand over most of the board
    assert dut.board_pose(hidden) is None
    assert dut.board_pose(np.full((720, 1280), 255, np.uint8)) is None
    # a wrong camera model fits badly and is refused rather than reported
    wrong = at.Tracker(SPEC, K, np.array([0.8, -0.5, 0, 0, 0]), max_reproj_px=0.5)
    assert wrong.board_pose(img) is None


def test_robot_pose_in_target_composes_board_camera_and_mount():
    T_target_board = at.pose_from_xyz_rpy([0.1, 0.2, 0.0], [np.pi, 0, 0])
    T_robot_cam = at.pose_from_xyz_rpy([0.0, 0.0, -0.05], [0, 0, np.pi / 2])
    T_target_robot = at.pose_from_xyz_rpy([0.15, 0.25, 0.35], [0.1, 0.05, -0.2])
    T_cam_board = at.inv(T_robot_cam) @ at.inv(T_target_robot) @ T_target_board
    got = at.robot_in_target(T_cam_board, T_target_board, T_robot_cam)
    assert np.allclose(got, T_target_robot)


def test_charuco_calibration_recovers_the_camera_matrix():
    rng = np.random.default_rng(6)
    spec = at.CharucoSpec()
    bw, bh = spec.size_m
    views = []
    for _ in range(8):
        # orbit the board's centre at 0.28-0.4 m, tilted up to 0.5 rad, always looking at it
        T_board_cam = (at.pose_from_xyz_rpy([bw / 2, bh / 2, 0], rng.uniform(-0.5, 0.5, 3))
                       @ at.pose_from_xyz_rpy([0, 0, -rng.uniform(0.28, 0.4)], [0, 0, 0]))
        views.append(at.render_board_view(spec, K, at.inv(T_board_cam), (1280, 720),
                                          supersample=2, texture_px_per_m=6000))
    K_est, dist, rms, used = at.calibrate_charuco(views, spec)
    assert used >= 6 and rms < 0.5
    assert K_est[0, 0] == pytest.approx(900, rel=0.01) and K_est[1, 1] == pytest.approx(900, rel=0.01)
    assert K_est[0, 2] == pytest.approx(640, abs=6) and K_est[1, 2] == pytest.approx(360, abs=6)
