"""The drawing rig end to end over the real bus, from its procman config: the
simulated person, hhr-eskf, hhr-ik, the drawing planner and the logger draw a
short two-line task, and the log shows every line completed, the pen on the
lines, sane joint commands and the ESKF tracking the truth."""
from __future__ import annotations

import math

import lcm

from conftest import DRAWING_TASK
from hhr import msgs
from hhr.reports.drawing import analyse


def test_drawing_rig_completes_every_line(drawing_sim_run, repo):
    run_dir = drawing_sim_run
    log = run_dir / "bus.lcmlog"
    r = analyse(log, repo / "config/drawing.toml", [DRAWING_TASK])
    assert r.n_lines == 2 and r.n_completed == 2, r
    assert r.finish_s is not None and r.finish_s < 60
    assert r.drawing_samples > 50
    assert r.tip_err_mean_mm < 1.0, r
    assert r.eskf_pos_err_mean_mm < 2.0, r
    # with the planner's tip from the robot's own joints: no TRUTH_* in the loop, and the report says so
    assert r.truth_readers == {} and r.run_label == "honest", r.truth_readers
    # every joint command finite and inside the limits the simulator enforces
    lo = [-0.0699, -0.0699, -0.0699, -0.2619, -1.0473]
    hi = [1.5709, 1.5709, 1.5709, 0.6110, 1.0473]
    n = 0
    for ev in lcm.EventLog(str(log)):
        if ev.channel == "JOINT_CMD":
            m = msgs.joint_cmd2_t.decode(ev.data)
            assert m.n == 5 and all(math.isfinite(a) for a in m.angle)
            assert all(l <= a <= h for a, l, h in zip(m.angle, lo, hi)), m.angle
            n += 1
    assert n > 1000
    # nobody lost messages on the way
    from hhr.busstats import from_log
    ch = from_log(log).summary()["channels"]
    assert ch["IMU"]["missing"] == 0 and ch["MOCAP_ROBOT"]["missing"] == 0
    assert ch["STATE_ROBOT"]["count"] >= 0.95 * ch["IMU"]["count"]
    assert from_log(log).summary()["run"] == "honest"
    # the viewer ran beside the rig on the planner's scene
    assert (run_dir / "scene.json").exists()
    assert "serving http://127.0.0.1:" in (run_dir / "viewer.stdout").read_text()
