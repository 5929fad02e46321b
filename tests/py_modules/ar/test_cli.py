"""``hhr align points`` and ``hhr align calibrate`` (on a log written with lcm.EventLog)."""
from __future__ import annotations

import json

import lcm
import numpy as np
from scipy.spatial.transform import Rotation

import hhr.msgs as msgs
from hhr.rotation import matrix_to_pose
from hhr.ar.sim import simulate
from hhr.cli import main


def write_log(path, rec, start_us=1_000_000_000, extra=()):
    log = lcm.EventLog(str(path), "w", overwrite=True)
    ev = []
    for ch, s, shift in (("MOCAP_HEADSET", rec.mocap, 0.0), ("HEADSET_VO", rec.vo, rec.walk.p.time_offset_s)):
        for k in range(len(s)):
            m = msgs.rigid_body_t()
            m.utime = start_us + int(round(s.t_s[k] * 1e6))
            m.utime_recv = m.utime
            m.body, m.pos, m.quat, m.tracked = "HEADSET", list(s.pos[k]), list(s.quat[k]), True
            ev.append((s.t_s[k] - shift, ch, m.encode()))
    for t in np.arange(0, rec.mocap.t_s[-1], 0.5):
        m = msgs.alignment2_t()
        m.utime = start_us + int(t * 1e6)
        m.pos, m.quat = (list(v) for v in matrix_to_pose(rec.walk.T_mw_hw(t)))
        m.marker_pos, m.marker_quat = (list(v) for v in matrix_to_pose(rec.walk.T_marker_opt))
        m.time_offset_s = rec.walk.p.time_offset_s
        ev.append((t, "TRUTH_ALIGNMENT", m.encode()))
    ev += list(extra)
    for t, ch, data in sorted(ev, key=lambda e: e[0]):
        log.write_event(start_us + int(t * 1e6), ch, data)
    log.close()


def test_calibrate_from_a_log_reports_the_truth_errors(tmp_path, capsys):
    rec = simulate(10.0, seed=2)
    path = tmp_path / "walk.lcmlog"
    write_log(path, rec, extra=[(1.0, "HEADSET_VO", b"garbage")])
    rc = main(["align", "calibrate", str(path), "--samples", "400", "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "skipped 1 unusable" in cap.err
    out = json.loads(cap.out)
    assert out["n_samples"] == 400
    assert out["world_err_mm"] < 1 and out["marker_err_mm"] < 1
    assert abs(out["offset_err_ms"]) < 2
    # the printed offset is the estimate, not the truth copied over
    assert out["time_offset_s"] != rec.walk.p.time_offset_s


def test_calibrate_prints_toml_for_the_config(tmp_path, capsys):
    rec = simulate(8.0, seed=3)
    path = tmp_path / "walk.lcmlog"
    write_log(path, rec)
    assert main(["align", "calibrate", str(path), "--samples", "300", "--toml"]) == 0
    out = capsys.readouterr().out
    assert "T_marker_optical" in out and "known_marker_quat = [" in out and "error vs truth" in out


def test_calibrate_missing_log_is_a_clear_error(tmp_path, capsys):
    assert main(["align", "calibrate", str(tmp_path / "none.lcmlog")]) == 2
    assert "none.lcmlog" in capsys.readouterr().err


def test_calibrate_log_without_the_channels(tmp_path, capsys):
    path = tmp_path / "empty.lcmlog"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    log.write_event(1, "OTHER", b"x")
    log.close()
    assert main(["align", "calibrate", str(path)]) == 2
    assert "HEADSET_VO" in capsys.readouterr().err


def test_points_fits_a_constellation_to_its_model_frame(tmp_path, capsys):
    rng = np.random.default_rng(0)
    A = rng.normal(scale=0.1, size=(5, 3))
    R = Rotation.from_euler("xyz", [0.1, 0.2, 0.3])
    B = R.apply(A) + [0.5, -0.2, 0.1]
    np.savetxt(tmp_path / "a.csv", A, delimiter=",")
    np.savetxt(tmp_path / "b.csv", B, delimiter=",")
    assert main(["align", "points", str(tmp_path / "a.csv"), str(tmp_path / "b.csv")]) == 0
    out = capsys.readouterr().out
    assert "pos [0.5" in out and "rms 0.000000" in out


def test_points_rejects_collinear_points(tmp_path, capsys):
    A = np.outer(np.arange(4.0), [1, 1, 0])
    np.savetxt(tmp_path / "a.csv", A, delimiter=",")
    assert main(["align", "points", str(tmp_path / "a.csv"), str(tmp_path / "a.csv")]) == 2
    assert "collinear" in capsys.readouterr().err
