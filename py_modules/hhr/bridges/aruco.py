"""hhr-aruco: the single-axis robot's pose from its camera and an ArUco board -> MOCAP_ROBOT.

Reads frames from a camera (``source = "0"``), a video file, or a folder of
images (replayed at ``fps``), estimates the board pose in each frame
(aruco_track.py), and publishes the robot's pose in the target's frame as
``hhr.rigid_body_t`` on ``MOCAP_<body>`` with the capture time (receive time
minus ``latency_s`` for a live camera; frame index / fps for a recording) and
the time it reached the bus, so the rigs run without a mocap system. Frames
without enough markers publish ``tracked = false`` and no pose.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hhr import config as cfgmod
from hhr.bridges.codecs import aruco_track as at


@dataclass
class ArucoConfig:
    source: str = "0"                      # camera index, video file, or folder of images
    intrinsics: str = ""                   # JSON from `hhr calibrate camera`
    fps: float = 30.0                      # replay rate of a folder / video
    latency_s: float = 0.03                # live camera: exposure to frame receipt
    body: str = "ROBOT"
    min_markers: int = 4
    max_reproj_px: float = 1.5
    board: at.BoardSpec = field(default_factory=at.BoardSpec)
    board_in_target_xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])   # m
    board_in_target_rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])   # rad
    camera_on_robot_xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])   # m
    camera_on_robot_rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])   # rad
    process: str = "aruco"

    def validate(self):
        if not self.intrinsics:
            raise ValueError("intrinsics: a camera calibration JSON is required (hhr calibrate camera)")
        for k in ("board_in_target_xyz", "board_in_target_rpy", "camera_on_robot_xyz", "camera_on_robot_rpy"):
            if len(getattr(self, k)) != 3:
                raise ValueError(f"{k}: expected 3 numbers")
        if self.fps <= 0 or self.min_markers < 1:
            raise ValueError("fps and min_markers must be positive")


def load_intrinsics(path: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        d = json.loads(Path(path).read_text())
        K, dist = np.asarray(d["K"], float).reshape(3, 3), np.asarray(d["dist"], float).ravel()
    except (OSError, ValueError, KeyError) as e:
        raise cfgmod.ConfigError(f"{path}: not a camera calibration ({e})") from None
    return K, dist


def frames(source: str, fps: float):
    """(index, image, is_live) from a folder of images, a video file, or a camera index."""
    import cv2
    p = Path(source)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"))
        if not files:
            raise FileNotFoundError(f"{source}: no images")
        for i, f in enumerate(files):
            img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise ValueError(f"{f}: not an image")
            yield i, img, False
        return
    cap = cv2.VideoCapture(int(source) if source.isdigit() else source)
    if not cap.isOpened():
        raise FileNotFoundError(f"{source}: cannot open the camera or video")
    live = source.isdigit()
    i = 0
    while True:
        ok, img = cap.read()
        if not ok:
            return
        yield i, img, live
        i += 1


def main(argv=None, bus=None) -> int:
    from hhr import process
    ap = process.parser("hhr-aruco", __doc__, config_help="TOML config (e.g. config/robots/aruco.toml)")
    return process.main("hhr-aruco", ap, run, argv, bus)


def run(proc, a) -> int:
    cfg = cfgmod.load(ArucoConfig, a.config, a.set)
    K, dist = load_intrinsics(cfg.intrinsics)
    from hhr import msgs
    bus = proc.open_bus(a.lcm_url, name=cfg.process)
    status = proc.status(bus, cfg.process)
    tracker = at.Tracker(cfg.board, K, dist, cfg.min_markers, cfg.max_reproj_px)
    T_target_board = at.pose_from_xyz_rpy(cfg.board_in_target_xyz, cfg.board_in_target_rpy)
    T_robot_cam = at.pose_from_xyz_rpy(cfg.camera_on_robot_xyz, cfg.camera_on_robot_rpy)
    t0 = time.time_ns() // 1000
    try:
        for i, img, live in frames(cfg.source, cfg.fps):
            if proc.stopped:
                break
            if live:
                capture = time.time_ns() // 1000 - int(cfg.latency_s * 1e6)
            else:
                capture = t0 + int(i / cfg.fps * 1e6)
                wait = (capture - time.time_ns() // 1000) * 1e-6
                if wait > 0:
                    time.sleep(wait)  # a recording plays at its own rate
            bp = tracker.board_pose(img)
            m = msgs.rigid_body_t()
            m.utime, m.body = capture, cfg.body
            if bp is None:
                m.tracked, m.pos, m.quat, m.residual_m = False, [0.0] * 3, [1.0, 0.0, 0.0, 0.0], 0.0
                status.count("frames_no_pose")
            else:
                T = at.robot_in_target(bp.T_cam_board, T_target_board, T_robot_cam)
                m.tracked, m.pos, m.quat = True, list(T[:3, 3]), list(at.quat_wxyz(T[:3, :3]))
                # reprojection error (px) as metres at the board's distance: an error scale like mocap's
                m.residual_m = bp.reproj_px * float(bp.T_cam_board[2, 3]) / float(K[0, 0])
                status.count("frames_pose")
            m.utime_recv = time.time_ns() // 1000
            bus.publish(f"MOCAP_{cfg.body}", m)
            status.maybe_publish(m.utime_recv)
    except (FileNotFoundError, ValueError) as e:
        return proc.fail(str(e))
    status.publish(time.time_ns() // 1000)
    return 0


if __name__ == "__main__":
    sys.exit(main())
