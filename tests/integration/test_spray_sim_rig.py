"""The spray rig end to end over the real bus, from its procman config: the
simulated person sweeps the single-axis robot past the plate, hhr-eskf
estimates its pose, the planner (auto mode) moves the carriage and times the
valve, the simulator's gantry and valve follow, and hhr-paint scores paint
landing on the target."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import lcm
import numpy as np

from hhr import msgs


def test_spray_rig_auto_mode_paints_the_target(lcm_url, tmp_path, repo):
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_LOG_ROOT=str(tmp_path),
               HHR_SIM_SPEED="1", HHR_SIM_DURATION="6", HHR_SPRAY_MODE="auto")
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "rig", "run", "procman/spray-sim.procman",
                        "--script", "start", "--until-exit", "sim", "--no-status",
                        "--args", "viewer=--port=0"],   # the rig's viewer: any free port
                       cwd=repo, env=env, capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr
    (run_dir,) = [d for d in tmp_path.iterdir() if d.name.startswith("spray-sim-")]
    summary = json.loads((run_dir / "paint.stdout").read_text().strip().splitlines()[-1])
    assert summary["emitted"] > 0            # two passes: paint landed, the target is not yet covered
    assert (run_dir / "paint.png").stat().st_size > 10_000
    from hhr.paint_wire import PaintMirror
    gantry, sched, joints, valve_open, paint = [], [], [], [], []
    mirror = PaintMirror()
    for ev in lcm.EventLog(str(run_dir / "bus.lcmlog")):
        if ev.channel == "GANTRY_CMD":
            gantry.append(msgs.gantry_cmd2_t.decode(ev.data))
        elif ev.channel == "VALVE_SCHEDULE":
            sched.append(msgs.valve_schedule2_t.decode(ev.data))
        elif ev.channel == "JOINT_STATE":
            joints.append(msgs.joint_state2_t.decode(ev.data).angle[0])
        elif ev.channel == "TRUTH_VALVE":
            valve_open.append(msgs.valve_state2_t.decode(ev.data).open)
        elif ev.channel == "PAINT_STATE":
            assert mirror.apply(msgs.paint_update_t.decode(ev.data)), mirror.last_error
            paint.append(mirror.view())
    # 10 Hz of bus time at most, and on most ticks: a planner that falls behind on
    # a loaded machine decides on the newest pose instead of answering old ones,
    # so a starved one skips some ticks (8.5 Hz with the machine at load 13)
    span_s = (gantry[-1].utime - gantry[0].utime) * 1e-6
    assert 5.0 <= (len(gantry) - 1) / span_s <= 10.2, (len(gantry), span_s)
    assert all(abs(g.pos_m) <= 0.075 for g in gantry)
    assert np.ptp(joints) > 0.01            # the carriage moved (the planner used the gantry)
    assert any(valve_open) and not all(valve_open)
    assert len(sched) >= 0.9 * len(gantry)
    assert paint and paint[-1].n_cells == summary["cells"]
    # every update the paint model published reached the logger, and rebuilds its paint
    assert mirror.missed == 0 and mirror.complete and mirror.received == summary["paint_updates"]
    req = np.asarray(paint[-1].required) > 0.5
    on_target = np.asarray(paint[-1].paint)[req]
    assert on_target.mean() > 0.02 and (on_target > 0.1).mean() > 0.05   # paint on the pattern
