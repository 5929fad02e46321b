"""The "recorded" ArUco clip in data/aruco_clip: rendered at known poses, then encoded with a real lossy codec.

There is no camera on this machine, so the clip is not filmed. Each frame is
rendered (aruco_track.render_board_view, 4x supersampled) from a known robot
pose over the default 5 x 4 board, then made camera-like: radial lens
distortion (the calibration's k1, k2 applied by remapping), a defocus blur,
an uneven illumination, sensor noise, a hand passing over part of the board
in some frames, the board leaving the view at the end; and finally written
with OpenCV's Motion-JPEG encoder (``MJPG`` in ``.avi``, quality
``--quality``), so the tracker sees JPEG's 8x8 block artefacts and chroma-free
ringing as it would from a USB webcam. The poses and what is in view go to
poses.csv, the intrinsics to camera.json; hhr-aruco replays clip.avi with them
(tests/integration/test_serial_aruco.py).

    python -m hhr.bridges.sims.aruco_clip data/aruco_clip     # regenerate (seeded: same poses)
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import cv2
import numpy as np

from hhr.bridges.codecs import aruco_track as at

SIZE = (640, 480)
K = np.array([[520.0, 0.0, 322.0], [0.0, 520.0, 238.0], [0.0, 0.0, 1.0]])
DIST = np.array([-0.12, 0.05, 0.0, 0.0, 0.0])  # a mild webcam barrel distortion
FPS = 30.0
# the board under the target as in the single-axis rig: board centred on the target, its z down
T_ROBOT_CAM_XYZ, T_ROBOT_CAM_RPY = [0.0, 0.02, 0.0], [np.pi, 0.0, 0.0]   # camera looks down (-z)


class NoEncoder(RuntimeError):
    """OpenCV's VideoWriter would not open for MJPG."""


def board_in_target(spec: at.BoardSpec):
    bw, bh = spec.size_m
    return [-bw / 2, bh / 2, 0.0], [np.pi, 0.0, 0.0]


def robot_poses(n: int) -> list[np.ndarray]:
    """A hand-held robot 0.28-0.33 m above the target, wandering and tilting; the last frames leave the board."""
    out = []
    for i in range(n):
        s = i / FPS
        x = 0.025 * np.sin(2.1 * s) + (0.0 if i < n - 6 else 0.09 * (i - (n - 7)))  # drifts off at the end
        y = 0.018 * np.sin(1.3 * s + 0.4)
        z = 0.305 + 0.025 * np.sin(0.9 * s)
        rpy = [0.12 * np.sin(1.7 * s), -0.10 * np.sin(1.1 * s + 1.0), 0.3 * np.sin(0.6 * s)]
        out.append(at.pose_from_xyz_rpy([x, y, z], rpy))
    return out


PAD = 64  # the ideal image is rendered this much larger on each side: barrel distortion pulls in what lies outside


def distort(img: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """What a lens with ``dist`` makes of an ideal pinhole image rendered with ``PAD`` px around the frame:
    each output pixel samples the ideal point it images."""
    h, w = img.shape[0] - 2 * PAD, img.shape[1] - 2 * PAD
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    # iterated to convergence: the default 5 iterations leave ~0.5 px of error in the corners, which
    # would be a rendering error the tracker's lens model then "finds"
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
    ideal = cv2.undistortPoints(pts, K, dist, R=None, P=K, criteria=crit).reshape(h, w, 2)
    return cv2.remap(img, ideal[..., 0] + PAD, ideal[..., 1] + PAD, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=255)


def markers_in_view(spec: at.BoardSpec, T_cam_board: np.ndarray, occluder) -> int:
    """Markers whose four corners all image inside the frame (with the lens) and outside the occluder."""
    board = spec.board()
    rvec, _ = cv2.Rodrigues(T_cam_board[:3, :3])
    n = 0
    for corners in board.getObjPoints():
        px, _ = cv2.projectPoints(np.asarray(corners, np.float64), rvec, T_cam_board[:3, 3], K, DIST)
        px = px.reshape(-1, 2)
        inside = np.all((px >= 4) & (px < np.array(SIZE) - 4))
        hidden = occluder is not None and np.any(np.hypot(px[:, 0] - occluder[0], px[:, 1] - occluder[1])
                                                 < occluder[2] + 6)
        n += bool(inside and not hidden)
    return n


def make(out_dir: Path, n: int = 36, quality: int = 75, seed: int = 3) -> dict:
    spec = at.BoardSpec()
    rng = np.random.default_rng(seed)
    bxyz, brpy = board_in_target(spec)
    T_target_board = at.pose_from_xyz_rpy(bxyz, brpy)
    T_robot_cam = at.pose_from_xyz_rpy(T_ROBOT_CAM_XYZ, T_ROBOT_CAM_RPY)
    out_dir.mkdir(parents=True, exist_ok=True)
    video = out_dir / "clip.avi"
    wr = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"MJPG"), FPS, SIZE)
    if not wr.isOpened():
        raise NoEncoder(f"{video}: OpenCV cannot write MJPG here (no encoder, or the file cannot be made)")
    wr.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
    yy, xx = np.mgrid[0:SIZE[1], 0:SIZE[0]]
    rows = []
    for i, T_target_robot in enumerate(robot_poses(n)):
        T_cam_board = at.inv(T_robot_cam) @ at.inv(T_target_robot) @ T_target_board
        Kpad = K.copy()
        Kpad[:2, 2] += PAD
        img: np.ndarray = at.render_board_view(spec, Kpad, T_cam_board,
                                            (SIZE[0] + 2 * PAD, SIZE[1] + 2 * PAD)).astype(np.float32)
        img = distort(img, K, DIST)
        img = cv2.GaussianBlur(img, (0, 0), 0.8)  # defocus
        light = 0.75 + 0.25 * np.cos((xx - 200 - 4 * i) / 500.0) * np.cos((yy - 150) / 400.0)
        img = 20 + (img - 20) * light  # uneven light on a matte board; black stays black-ish
        occluder = None
        if 14 <= i < 22:  # a hand (a dark disc) passes over part of the board
            occluder = (60 + 25 * (i - 14), 330 - 10 * (i - 14), 95)
            cv2.circle(img, (int(occluder[0]), int(occluder[1])), int(occluder[2]), 55.0, -1, lineType=cv2.LINE_AA)
        img = img + rng.normal(0.0, 2.5, img.shape)  # sensor noise
        frame = np.clip(img, 0, 255).astype(np.uint8)
        wr.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
        p, q = T_target_robot[:3, 3], at.quat_wxyz(T_target_robot[:3, :3])
        rows.append({"frame": i, "t_s": round(i / FPS, 6), "x_m": p[0], "y_m": p[1], "z_m": p[2],
                     "qw": q[0], "qx": q[1], "qy": q[2], "qz": q[3],
                     "markers_in_view": markers_in_view(spec, T_cam_board, occluder)})
    wr.release()
    with open(out_dir / "poses.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.9f}" if isinstance(v, float) else v) for k, v in r.items()})
    (out_dir / "camera.json").write_text(json.dumps({"K": K.tolist(), "dist": DIST.tolist(), "size": list(SIZE)},
                                                    indent=1) + "\n")
    rig = {"fps": FPS, "board_in_target_xyz": bxyz, "board_in_target_rpy": brpy,
           "camera_on_robot_xyz": T_ROBOT_CAM_XYZ, "camera_on_robot_rpy": T_ROBOT_CAM_RPY,
           "board": {"dictionary": spec.dictionary, "markers_x": spec.markers_x, "markers_y": spec.markers_y,
                     "marker_m": spec.marker_m, "separation_m": spec.separation_m},
           "codec": "MJPG", "quality": quality, "frames": n, "size": list(SIZE)}
    (out_dir / "rig.json").write_text(json.dumps(rig, indent=1) + "\n")
    return {"bytes": video.stat().st_size, **rig}


PROG = "python -m hhr.bridges.sims.aruco_clip"


def main(argv: list[str] | None = None) -> int:
    """Render and encode the clip into ``out`` (on the process skeleton: ``--help``, bad options and
    an unwritable folder exit 2, an OpenCV without an MJPG encoder exits 1)."""
    from hhr import process
    ap = process.parser(PROG, __doc__, config=False, bus=False)
    ap.add_argument("out", help="output folder (data/aruco_clip)")
    ap.add_argument("--frames", type=int, default=36, help="frames to render (default 36)")
    ap.add_argument("--quality", type=int, default=75, help="MJPG quality, 0-100 (default 75)")

    def run(proc: process.Process, a: argparse.Namespace) -> int:
        if a.frames < 1:
            ap.error("--frames must be >= 1")
        if not 0 <= a.quality <= 100:
            ap.error("--quality must be within 0-100")
        try:
            info = make(Path(a.out), a.frames, a.quality)
        except OSError as e:
            return proc.fail(f"{a.out}: {e.strerror or e}", process.EXIT_CONFIG_ERROR)
        except NoEncoder as e:
            return proc.fail(str(e))
        print(json.dumps({"clip": str(Path(a.out) / "clip.avi"), "bytes": info["bytes"], "frames": info["frames"]}))
        return process.EXIT_OK
    return process.main(PROG, ap, run, argv)


if __name__ == "__main__":
    sys.exit(main())
