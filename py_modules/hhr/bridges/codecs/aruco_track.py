"""ArUco board tracking (thesis ch. 3.2.1, 6.3.2): the robot's pose from its own camera.

An on-robot camera sees an ArUco grid board under the target. From each frame:
detect the markers (OpenCV's aruco module), fit the board pose to their
corners (IPPE for a plane, then Levenberg-Marquardt), and invert it:

    T_target_robot = T_target_board @ inv(T_cam_board) @ inv(T_robot_cam)

Frames with fewer than ``min_markers`` markers, or whose fit reprojects worse
than ``max_reproj_px``, give no pose rather than a wrong one. Transforms are
4x4 numpy arrays named T_<to>_<from>. Plain functions; the camera loop is in
aruco_process.py. ``render_board_view`` draws what a pinhole camera at a given
pose sees of the board, for tests and synthetic clips.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation


@dataclass
class BoardSpec:
    dictionary: str = "DICT_4X4_50"
    markers_x: int = 5
    markers_y: int = 4
    marker_m: float = 0.04        # marker side
    separation_m: float = 0.01    # gap between markers

    def board(self):
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.GridBoard((self.markers_x, self.markers_y), self.marker_m, self.separation_m, d)

    @property
    def size_m(self) -> tuple[float, float]:
        return (self.markers_x * self.marker_m + (self.markers_x - 1) * self.separation_m,
                self.markers_y * self.marker_m + (self.markers_y - 1) * self.separation_m)


def transform(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float).ravel()
    return T


def inv(T: np.ndarray) -> np.ndarray:
    R, t = T[:3, :3], T[:3, 3]
    return transform(R.T, -R.T @ t)


def pose_from_xyz_rpy(xyz, rpy) -> np.ndarray:
    """4x4 from a position (m) and roll, pitch, yaw (rad, extrinsic x-y-z)."""
    return transform(Rotation.from_euler("xyz", rpy).as_matrix(), xyz)


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    q = np.array([w, x, y, z])
    return q if w >= 0 else -q


@dataclass
class CharucoSpec:
    """A ChArUco board for camera calibration (hhr calibrate camera)."""
    dictionary: str = "DICT_4X4_50"
    squares_x: int = 7
    squares_y: int = 5
    square_m: float = 0.03
    marker_m: float = 0.022

    def board(self):
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m, d)

    @property
    def size_m(self) -> tuple[float, float]:
        return self.squares_x * self.square_m, self.squares_y * self.square_m


def calibrate_charuco(images, spec: CharucoSpec, min_corners: int = 8):
    """Camera matrix (3, 3), distortion (5,), RMS reprojection px and views used, from ChArUco images."""
    board = spec.board()
    det = cv2.aruco.CharucoDetector(board)
    objs, imgs, size = [], [], None
    for im in images:
        gray = im if im.ndim == 2 else cv2.cvtColor(im, cv2.COLOR_BGR2GRAY)
        size = gray.shape[::-1]
        corners, ids, _, _ = det.detectBoard(gray)
        if ids is None or len(ids) < min_corners:
            continue
        o, i = board.matchImagePoints(corners, ids)
        objs.append(o)
        imgs.append(i)
    if len(objs) < 3 or size is None:
        raise ValueError(f"only {len(objs)} usable views (need 3 with >= {min_corners} corners each)")
    rms, K, dist, _, _ = cv2.calibrateCamera(objs, imgs, size, None, None)
    return K, dist.ravel()[:5], float(rms), len(objs)


@dataclass
class BoardPose:
    T_cam_board: np.ndarray   # (4, 4)
    markers: int
    reproj_px: float


class Tracker:
    def __init__(self, spec: BoardSpec, K: np.ndarray, dist: np.ndarray, min_markers: int = 4,
                 max_reproj_px: float = 1.5, edge_margin_px: float = 3.0, outlier_factor: float = 3.0,
                 outlier_floor_px: float = 0.5):
        self.spec, self.board = spec, spec.board()
        self.K, self.dist = np.asarray(K, float).reshape(3, 3), np.asarray(dist, float).ravel()
        self.min_markers, self.max_reproj_px = min_markers, max_reproj_px
        self.edge_margin_px = edge_margin_px      # a marker with a corner this close to the border is left out
        self.outlier_factor = outlier_factor      # a marker reprojecting this many times the median is dropped...
        self.outlier_floor_px = outlier_floor_px  # ...if also worse than this (noise-level spread is kept)
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX  # sub-pixel corners: the 1 mm target needs them
        self.detector = cv2.aruco.ArucoDetector(self.board.getDictionary(), params)

    def board_pose(self, image: np.ndarray) -> BoardPose | None:
        """The board's pose in the camera frame, or None when the frame cannot be trusted.

        Two guards against markers the detector accepts with a wrong corner (found on the
        MJPG clip in data/aruco_clip: a marker cut by the frame edge or half under a hand
        decodes, but one corner sits on the cut, and 3 such markers of 20 moved the pose
        by 7-9 mm): markers touching the image border are left out, and after a first fit
        any marker reprojecting much worse than the others is dropped and the pose refitted.
        """
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        corners, ids, _ = self.detector.detectMarkers(gray)
        if ids is None:
            return None
        h, w = gray.shape[:2]
        m = self.edge_margin_px
        keep = [k for k, c in enumerate(corners)
                if np.all((c[..., 0] >= m) & (c[..., 0] <= w - 1 - m) & (c[..., 1] >= m) & (c[..., 1] <= h - 1 - m))]
        corners, ids = [corners[k] for k in keep], ids[keep]
        fit = self._fit(corners, ids)
        if fit is None:
            return None
        rvec, tvec, per_marker = fit
        bad = per_marker > max(self.outlier_factor * float(np.median(per_marker)), self.outlier_floor_px)
        if bad.any():
            fit = self._fit([c for c, b in zip(corners, bad) if not b], ids[~bad])
            if fit is None:
                return None
            rvec, tvec, per_marker = fit
        err = float(np.sqrt(np.mean(per_marker ** 2)))
        if err > self.max_reproj_px or float(np.ravel(tvec)[2]) <= 0:
            return None
        return BoardPose(transform(cv2.Rodrigues(rvec)[0], tvec), len(per_marker), err)

    def _fit(self, corners, ids):
        """IPPE + Levenberg-Marquardt over the markers; (rvec, tvec, RMS reprojection px per marker) or None."""
        if len(corners) < self.min_markers:
            return None
        obj, img = self.board.matchImagePoints(corners, np.asarray(ids).reshape(-1, 1))
        if obj is None or len(obj) < 4 * self.min_markers:
            return None
        ok, rvec, tvec = cv2.solvePnP(obj, img, self.K, self.dist, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            return None
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, self.K, self.dist, rvec, tvec)
        proj, _ = cv2.projectPoints(obj, rvec, tvec, self.K, self.dist)
        d2 = np.sum((proj.reshape(-1, 2) - img.reshape(-1, 2)) ** 2, axis=1).reshape(-1, 4)
        return rvec, tvec, np.sqrt(np.mean(d2, axis=1))


def robot_in_target(T_cam_board: np.ndarray, T_target_board: np.ndarray, T_robot_cam: np.ndarray) -> np.ndarray:
    """T_target_robot from one board observation."""
    return T_target_board @ inv(T_cam_board) @ inv(T_robot_cam)


def render_board_view(spec, K: np.ndarray, T_cam_board: np.ndarray, size_wh: tuple[int, int],
                      supersample: int = 4, texture_px_per_m: float = 8000.0) -> np.ndarray:
    """Grey image a pinhole camera (no distortion) at T_cam_board sees of the board on white paper.

    ``spec``: anything with ``board()`` (an OpenCV board whose origin is its top-left corner) and ``size_m``.
    """
    bw, bh = spec.size_m
    tw, th = int(round(bw * texture_px_per_m)), int(round(bh * texture_px_per_m))
    tex = spec.board().generateImage((tw, th), marginSize=0, borderBits=1)
    s = supersample
    Ks = np.diag([s, s, 1.0]) @ np.asarray(K, float)
    Ks[0, 2] += (s - 1) / 2.0  # pixel centres: the big image's (s-1)/2 is the small one's 0
    Ks[1, 2] += (s - 1) / 2.0
    # texture pixel (u, v) -> board metres ((u + 0.5) / ppm, (v + 0.5) / ppm, 0)
    S = np.array([[1 / texture_px_per_m, 0, 0.5 / texture_px_per_m],
                  [0, 1 / texture_px_per_m, 0.5 / texture_px_per_m], [0, 0, 1]])
    R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
    H = Ks @ np.column_stack([R[:, 0], R[:, 1], t]) @ S
    big = cv2.warpPerspective(tex, H, (size_wh[0] * s, size_wh[1] * s), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=255)
    return cv2.resize(big, size_wh, interpolation=cv2.INTER_AREA)
