"""The runner and analysis are generic: the drawing study (ch. 8) runs end to
end on any rig that speaks the contract, here a stand-in rig (hhr-logger and a
small process that publishes IMU and LINE_PROGRESS like a drawing rig would),
so the real drawing rig only needs its procman config. The trial ends when
LINE_PROGRESS says every line is done; the rig gets the condition in its
environment; TLX and the appendix B survey come from the participant model."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

FAKE_RIG = textwrap.dedent('''
    import json, os, time
    import lcm
    from hhr import msgs
    lc = lcm.LCM(os.environ["LCM_DEFAULT_URL"])
    run = os.environ["HHR_RUN_DIR"]
    json.dump({k: v for k, v in os.environ.items() if k.startswith("HHR_")}, open(run + "/env.json", "w"))
    t0 = 1_000_000_000
    # lines finish at 1.0, 1.5 and 2.0 s of bus time, the bus runs at 4x real time
    done_at = {0: 1.0, 1: 1.5, 2: 2.0}
    k = 0
    while True:
        t = k * 0.01
        m = msgs.imu_t(); m.utime = t0 + k * 10_000; m.accel = [0, 0, 9.81]; m.gyro = [0, 0, 0]; m.seq = k
        lc.publish("IMU", m.encode())
        for line, at in done_at.items():
            if abs(t - at) < 0.005:
                p = msgs.line_progress2_t(); p.utime = m.utime; p.line_id = line
                p.start_completion = 1.0; p.completed = True; p.n_lines = 3
                p.n_completed = sum(1 for a in done_at.values() if a <= t + 0.005)
                lc.publish("LINE_PROGRESS", p.encode())
        k += 1
        time.sleep(0.0025)
''')


def test_drawing_study_on_a_stand_in_rig(lcm_url, repo, tmp_path):
    (tmp_path / "fake_rig.py").write_text(FAKE_RIG)
    (tmp_path / "fake.procman").write_text(textwrap.dedent(f'''
        cmd "logger" {{ exec = "hhr-logger --force ${{HHR_RUN_DIR}}/bus.lcmlog"; deputy = "localhost"; }}
        cmd "drawing" {{ exec = "{sys.executable} {tmp_path}/fake_rig.py"; deputy = "localhost"; }}
        script "start" {{ start cmd "logger" wait "running"; wait ms 300; start cmd "drawing" wait "running"; }}
    '''))
    study = (repo / "config/studies/drawing-control.toml").read_text()
    rig = study[study.index("[rig]"):study.index("[analysis]")]
    study = study.replace(rig, textwrap.dedent(f'''
        [rig]
        config = "{tmp_path}/fake.procman"
        script = "start"
        clock_channel = "IMU"
        max_trial_s = 60

    '''))
    (tmp_path / "drawing.toml").write_text(study)
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_STUDY_ROOT=str(tmp_path / "studies"))
    run = subprocess.run([sys.executable, "-m", "hhr.cli", "study", "run", str(tmp_path / "drawing.toml"),
                          "--participant", "0", "--participants", "1", "--simulate"],
                         env=env, capture_output=True, text=True, timeout=120, cwd=repo)
    assert run.returncode == 0, run.stderr
    pdir = tmp_path / "studies" / "drawing-control" / "p00"
    state = json.loads((pdir / "session.json").read_text())
    assert state["survey"] == "done"
    assert [state["trials"][str(k)]["status"] for k in range(4)] == ["done"] * 4
    for k in range(4):
        rec = state["trials"][str(k)]
        got = json.loads((pdir / rec["dir"] / "env.json").read_text())
        vis, control = (x.split("=")[1] for x in rec["condition"].split(","))
        assert got["HHR_DRAWING_VIS"] == vis and got["HHR_DRAWING_CONTROL"] == control
        assert got["HHR_TRIAL"] == str(k) and got["HHR_CONDITION"] == rec["condition"]
    rep = subprocess.run([sys.executable, "-m", "hhr.cli", "study", "report", str(tmp_path / "drawing.toml"),
                          "--participants", "1", "--no-progress"], env=env, capture_output=True, text=True,
                         timeout=120, cwd=repo)
    assert rep.returncode == 0, rep.stderr
    data = json.loads((tmp_path / "studies/drawing-control/report/data.json").read_text())
    assert data["problems"] == []
    assert len(data["trials"]) == 4 and len(data["questionnaires"]) == 4
    for r in data["trials"]:
        # START is the first IMU (bus t = 0); the last line completes at 2.0 s of bus time
        assert abs(r["finish_time_s"] - 2.0) < 0.011 and r["lines_completed"] == 3
    assert "User preference" in (tmp_path / "studies/drawing-control/report/index.html").read_text()
