"""Nozzle-frame calibration (eq. 3.1-3.7) and the SVD method (ch. 4.2) from
synthetic marker sets with noise recover the known frame."""
from __future__ import annotations

import subprocess
import sys
import tomllib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hhr.kinematics import nozzle_frame_from_markers, svd_alignment
from hhr.rotation import matrix_to_rpy_deg, pose_to_matrix, rpy_deg_to_matrix


def random_T(rng) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-0.2, 0.2, 3)
    return T


def rot_err_deg(A, B) -> float:
    return float(np.degrees(Rotation.from_matrix(A[:3, :3].T @ B[:3, :3]).magnitude()))


def synthetic_marker_session(rng, T_con_noz, noise_m, repeats, stroke=0.2, gantry=True):
    """Readings as the thesis takes them: the rod markers, and a loose marker at the nozzle at the gantry's ends."""
    rod = [T_con_noz @ np.array([x, 0.0, 0.03, 1.0]) for x in (-0.05, 0.05)]  # rod along X_noz, above the nozzle
    x_markers = [r[:3] + rng.normal(0, noise_m, 3) for r in rod]
    G, T, s = [], [], []
    for pos in [-stroke / 2] * repeats + [stroke / 2] * repeats:
        T_world_con = random_T(rng)
        T_world_con[:3, 3] += [1.0, 2.0, 1.0]
        G.append((T_world_con @ T_con_noz @ np.array([0, 0, pos, 1.0]))[:3] + rng.normal(0, noise_m, 3))
        T.append(T_world_con)
        s.append(pos)
    return x_markers, np.array(G), np.array(T), (s if gantry else None)


def test_marker_method_recovers_the_nozzle_frame_exactly_without_noise():
    rng = np.random.default_rng(1)
    T_true = random_T(rng)
    xm, G, T, s = synthetic_marker_session(rng, T_true, 0.0, 1, gantry=False)
    res = nozzle_frame_from_markers(xm[0], xm[1], G, T)
    np.testing.assert_allclose(res.T_con_frame, T_true, atol=1e-12)
    assert res.stroke_m == pytest.approx(0.2, abs=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_marker_method_with_noise_and_repeats(seed):
    rng = np.random.default_rng(seed)
    T_true = random_T(rng)
    xm, G, T, s = synthetic_marker_session(rng, T_true, 0.3e-3, 10)  # 0.3 mm marker noise, 10 readings per end
    res = nozzle_frame_from_markers(xm[0], xm[1], G, T, s)
    # the gantry axis is fitted from 20 readings 0.2 m apart: well under a degree
    assert rot_err_deg(res.T_con_frame, T_true) < 0.5
    assert np.linalg.norm(res.T_con_frame[:3, 3] - T_true[:3, 3]) < 0.5e-3
    assert res.rms_m == pytest.approx(0.3e-3 * np.sqrt(3), rel=0.5)
    R = res.T_con_frame[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_marker_method_rejects_bad_input():
    rng = np.random.default_rng(2)
    T_true = random_T(rng)
    xm, G, T, s = synthetic_marker_session(rng, T_true, 0.0, 1)
    with pytest.raises(ValueError, match="two or more different gantry positions"):
        nozzle_frame_from_markers(xm[0], xm[1], G, T, [0.1, 0.1])
    with pytest.raises(ValueError, match="parallel to the gantry"):
        z = T_true[:3, 2]
        nozzle_frame_from_markers(xm[0], xm[0] + z, G, T, s)
    with pytest.raises(ValueError, match="non-finite"):
        G2 = G.copy()
        G2[0, 0] = np.nan
        nozzle_frame_from_markers(xm[0], xm[1], G2, T, s)


@pytest.mark.parametrize("seed", range(5))
def test_svd_method_recovers_a_known_frame_from_noisy_markers(seed):
    rng = np.random.default_rng(100 + seed)
    T_b_a = random_T(rng)
    a = rng.uniform(-0.1, 0.1, (6, 3))
    b = (a @ T_b_a[:3, :3].T + T_b_a[:3, 3]) + rng.normal(0, 0.1e-3, (6, 3))
    T, rms = svd_alignment(a, b)
    assert rot_err_deg(T, T_b_a) < 0.2
    assert np.linalg.norm(T[:3, 3] - T_b_a[:3, 3]) < 0.3e-3
    assert rms < 0.3e-3


def test_svd_method_never_returns_a_mirror_image():
    # four coplanar markers with noise: the best *orthogonal* fit can be a reflection
    rng = np.random.default_rng(7)
    T_b_a = random_T(rng)
    a = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], dtype=float)
    for _ in range(50):
        b = a @ T_b_a[:3, :3].T + T_b_a[:3, 3] + rng.normal(0, 2e-3, a.shape)
        T, _ = svd_alignment(a, b)
        assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_svd_method_rejects_too_few_or_collinear_markers():
    with pytest.raises(ValueError, match="at least 3"):
        svd_alignment(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=float)
    with pytest.raises(ValueError, match="collinear"):
        svd_alignment(line, line)


def test_rpy_and_pose_helpers_round_trip():
    rpy = np.array([10.0, -20.0, 30.0])
    np.testing.assert_allclose(matrix_to_rpy_deg(rpy_deg_to_matrix(rpy)), rpy, atol=1e-12)
    # R = Rz(yaw) Ry(pitch) Rx(roll), as hhr-ik's config reader builds it
    R = rpy_deg_to_matrix([0, 90, 0])
    np.testing.assert_allclose(R @ [0, 0, 1], [1, 0, 0], atol=1e-15)
    T = pose_to_matrix([1, 2, 3], [np.cos(0.5), 0, 0, np.sin(0.5)])
    np.testing.assert_allclose(T[:3, :3] @ [1, 0, 0], [np.cos(1), np.sin(1), 0], atol=1e-15)


def _write_session(path, rng, T_true, noise):
    xm, G, T, s = synthetic_marker_session(rng, T_true, noise, 3)
    v = lambda a: "[" + ", ".join(repr(float(x)) for x in a) + "]"  # noqa: E731
    lines = [f"x_markers_m = [{v(xm[0])}, {v(xm[1])}]"]
    for g, Ti, si in zip(G, T, s):
        pos = Ti[:3, 3]
        x, y, z, w = Rotation.from_matrix(Ti[:3, :3]).as_quat()
        lines += ["[[nozzle]]", f"gantry_m = {si}", f"marker_world_m = {v(g)}", f"constellation_pos_m = {v(pos)}",
                  f"constellation_quat_wxyz = {v([w, x, y, z])}"]
    path.write_text("\n".join(lines) + "\n")


def test_cli_prints_and_writes_the_nozzle_table(tmp_path, repo):
    rng = np.random.default_rng(5)
    T_true = random_T(rng)
    meas = tmp_path / "m.toml"
    _write_session(meas, rng, T_true, 0.1e-3)
    cfg = tmp_path / "single_axis.toml"
    cfg.write_text((repo / "config/robots/single_axis.toml").read_text())
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "calibrate", "single-axis", str(meas), "--write", str(cfg)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "[nozzle]" in p.stdout and "measured stroke 200" in p.stdout
    d = tomllib.loads(cfg.read_text())
    assert d["robot"] == "single_axis" and d["gantry"]["stroke_m"] == 0.2  # the rest of the file is kept
    np.testing.assert_allclose(d["nozzle"]["translation_m"], T_true[:3, 3], atol=0.3e-3)
    R = rpy_deg_to_matrix(d["nozzle"]["rpy_deg"])
    assert np.degrees(Rotation.from_matrix(R.T @ T_true[:3, :3]).magnitude()) < 0.5


def test_cli_names_the_missing_key(tmp_path):
    meas = tmp_path / "m.toml"
    meas.write_text("x_markers_m = [[0, 0, 0], [1, 0, 0]]\n[[nozzle]]\nmarker_world_m = [0, 0, 0]\n")
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "calibrate", "single-axis", str(meas)],
                       capture_output=True, text=True)
    assert p.returncode == 1
    assert "two [[nozzle]]" in p.stderr
    meas.write_text("x_markers_m = [[0, 0, 0], [1, 0, 0]]\n" + "[[nozzle]]\nmarker_world_m = [0, 0, 0]\n" * 2)
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "calibrate", "single-axis", str(meas)],
                       capture_output=True, text=True)
    assert p.returncode == 1 and "nozzle[0]: missing key 'constellation_pos_m'" in p.stderr


def test_calibrate_group_takes_more_entries_in_any_order():
    import argparse

    from hhr.commands import calibrate

    top = argparse.ArgumentParser().add_subparsers()
    calibrate.calibration_group(top).add_parser("camera").set_defaults(func=lambda a: 7)  # another module, first
    calibrate.register(top)
    assert calibrate.calibration_group(top) is calibrate.calibration_group(top)
    assert set(calibrate.calibration_group(top).choices) == {"camera", "single-axis"}


def test_cli_svd_method(tmp_path):
    rng = np.random.default_rng(9)
    T_con_noz = random_T(rng)
    b = rng.uniform(-0.1, 0.1, (5, 3))                           # markers in the nozzle frame (CAD)
    a = b @ T_con_noz[:3, :3].T + T_con_noz[:3, 3]                # the same in the constellation frame
    v = lambda m: "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in m) + "]"  # noqa: E731
    meas = tmp_path / "svd.toml"
    meas.write_text(f"constellation_m = {v(a)}\nmeaningful_m = {v(b)}\n")
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "calibrate", "single-axis", "--method", "svd", str(meas)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    d = tomllib.loads(p.stdout)
    np.testing.assert_allclose(d["nozzle"]["translation_m"], T_con_noz[:3, 3], atol=1e-6)
    np.testing.assert_allclose(rpy_deg_to_matrix(d["nozzle"]["rpy_deg"]), T_con_noz[:3, :3], atol=1e-6)
