"""hhr-aruco on a clip rendered from known robot poses, on the real bus.

(One of this module's hardware bridges, named with the serial bridge tests.)
"""
import json
import os
import subprocess
import time

import cv2
import lcm
import numpy as np
from conftest import program
from scipy.spatial.transform import Rotation

from hhr import msgs
from hhr.bridges.codecs import aruco_track as at

K = np.array([[900.0, 0, 640], [0, 900, 360], [0, 0, 1]])


def test_robot_pose_in_the_target_frame_from_a_rendered_clip(tmp_path, lcm_url):
    spec = at.BoardSpec()
    bw, bh = spec.size_m
    T_target_board = at.pose_from_xyz_rpy([-bw / 2, bh / 2, 0.0], [np.pi, 0, 0])  # board centred, its z down
    T_robot_cam = at.pose_from_xyz_rpy([0.0, 0.02, 0.0], [np.pi, 0, 0])           # camera looks down (-z)
    truth = []
    clip = tmp_path / "clip"
    clip.mkdir()
    for i in range(12):
        T_target_robot = at.pose_from_xyz_rpy([0.01 * np.sin(i / 3), 0.005 * i - 0.03, 0.30], [0.05, -0.03, 0.02 * i])
        T_cam_board = at.inv(T_robot_cam) @ at.inv(T_target_robot) @ T_target_board
        img = at.render_board_view(spec, K, T_cam_board, (1280, 720))
        if i == 7:
            img[:] = 255  # the board left the view: no pose, not a wrong one
        cv2.imwrite(str(clip / f"{i:03d}.png"), img)
        truth.append(T_target_robot)
    intr = tmp_path / "camera.json"
    intr.write_text(json.dumps({"K": K.tolist(), "dist": [0, 0, 0, 0, 0], "size": [1280, 720]}))
    lc = lcm.LCM(lcm_url)
    got = []
    lc.subscribe("MOCAP_ROBOT", lambda c, d: got.append(msgs.rigid_body_t.decode(d)))
    sets = [f'source="{clip}"', f'intrinsics="{intr}"', "fps=30.0",
            f"board_in_target_xyz=[{-bw / 2}, {bh / 2}, 0.0]", f"board_in_target_rpy=[{np.pi}, 0.0, 0.0]",
            "camera_on_robot_xyz=[0.0, 0.02, 0.0]", f"camera_on_robot_rpy=[{np.pi}, 0.0, 0.0]"]
    args = [program("hhr-aruco")] + sum((["--set", s] for s in sets), [])
    p = subprocess.Popen(args, env=dict(os.environ, LCM_DEFAULT_URL=lcm_url), stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 30
    while time.monotonic() < end and (p.poll() is None or len(got) < 12):
        lc.handle_timeout(20)
    assert p.wait(5) == 0, p.stderr.read()
    assert len(got) == 12
    for i, (m, T) in enumerate(zip(got, truth)):
        if i == 7:
            assert not m.tracked
            continue
        assert m.tracked and m.body == "ROBOT"
        dp = np.linalg.norm(np.array(m.pos) - T[:3, 3])
        w, x, y, z = m.quat
        dr = np.linalg.norm((Rotation.from_quat([x, y, z, w]).inv() * Rotation.from_matrix(T[:3, :3])).as_rotvec())
        assert dp < 1e-3 and dr < 5e-3, (i, dp, dr)
        assert m.utime_recv >= m.utime
    dt = np.diff([m.utime for m in got])
    assert np.all(np.abs(dt - 1e6 / 30) <= 1), dt  # capture times from the clip's frame rate


def test_robot_pose_from_the_stored_mjpg_clip_matches_its_ground_truth(lcm_url):
    """data/aruco_clip: rendered at known poses, lens-distorted, noisy, a hand over the board, then MJPG-encoded."""
    import csv
    from pathlib import Path
    clip = Path(__file__).resolve().parents[2] / "data" / "aruco_clip"
    rig = json.loads((clip / "rig.json").read_text())
    rows = list(csv.DictReader(open(clip / "poses.csv")))
    lc = lcm.LCM(lcm_url)
    got = []
    lc.subscribe("MOCAP_ROBOT", lambda c, d: got.append(msgs.rigid_body_t.decode(d)))
    b = rig["board"]
    vec = lambda v: "[" + ", ".join(repr(float(x)) for x in v) + "]"  # noqa: E731
    sets = [f'source="{clip / "clip.avi"}"', f'intrinsics="{clip / "camera.json"}"', f"fps={rig['fps']}",
            f"board_in_target_xyz={vec(rig['board_in_target_xyz'])}",
            f"board_in_target_rpy={vec(rig['board_in_target_rpy'])}",
            f"camera_on_robot_xyz={vec(rig['camera_on_robot_xyz'])}",
            f"camera_on_robot_rpy={vec(rig['camera_on_robot_rpy'])}",
            f'board.dictionary="{b["dictionary"]}"', f"board.markers_x={b['markers_x']}",
            f"board.markers_y={b['markers_y']}", f"board.marker_m={b['marker_m']}",
            f"board.separation_m={b['separation_m']}"]
    args = [program("hhr-aruco")] + sum((["--set", s] for s in sets), [])
    p = subprocess.Popen(args, env=dict(os.environ, LCM_DEFAULT_URL=lcm_url), stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 60
    while time.monotonic() < end and (p.poll() is None or len(got) < len(rows)):
        lc.handle_timeout(20)
    assert p.wait(5) == 0, p.stderr.read()
    assert len(got) == len(rows) == 36
    enough = 0
    for r, m in zip(rows, got):
        n_view = int(r["markers_in_view"])
        if n_view == 0:
            assert not m.tracked, r["frame"]  # nothing in view: no pose, not a guess
            continue
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat([float(r[k]) for k in ("qx", "qy", "qz", "qw")]).as_matrix()
        T[:3, 3] = [float(r[k]) for k in ("x_m", "y_m", "z_m")]
        if not m.tracked:
            assert n_view < 8, f"frame {r['frame']}: {n_view} markers in view but no pose"
            continue
        dp = np.linalg.norm(np.array(m.pos) - T[:3, 3])
        w, x, y, z = m.quat
        dr = np.linalg.norm((Rotation.from_quat([x, y, z, w]).inv() * Rotation.from_matrix(T[:3, :3])).as_rotvec())
        if n_view >= 8:  # enough of the board: the 1 mm / 5 mrad target at 30 cm
            enough += 1
            assert dp < 1e-3 and dr < 5e-3, (r["frame"], n_view, dp, dr)
        else:  # 4-7 markers, a small patch of the board: looser, but never a wrong pose
            assert dp < 3e-3 and dr < 10e-3, (r["frame"], n_view, dp, dr)
    assert enough >= 25, f"only {enough} frames with enough markers"
