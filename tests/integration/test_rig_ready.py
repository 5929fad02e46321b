"""The simulated spray rig, from its procman config, with a viewer that is slow to start (it
begins 5 s after the runner started it, longer than the pause the script used to make before
the world): every paint update hhr-paint published while the viewer ran reached it, because the
world's clock starts only once the logger and the viewer have reported on RIG_STATUS
(hhr-sim --wait-for, hhr.sim.ready)."""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import lcm

from hhr import msgs
from hhr.process import stop_child
from hhr.rig import dump, load

REPO = Path(__file__).resolve().parents[2]
LATE_S = 5


def test_a_late_viewer_gets_every_paint_update(lcm_url, tmp_path):
    cfg = load(REPO / "procman" / "spray-sim.procman")
    late = f"{sys.executable} {REPO / 'tests' / 'integration' / 'late_start.py'} {LATE_S} hhr-viewer"
    cmds = []
    for c in cfg.commands:
        if c.id == "viewer":
            assert " hhr-viewer " in c.exec, c.exec
            c = dataclasses.replace(c, exec=c.exec.replace(" hhr-viewer ", f" {late} ") + " --port=0")
        cmds.append(c)
    rig = tmp_path / "spray-sim.procman"
    rig.write_text(dump(dataclasses.replace(cfg, commands=cmds)))
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_LOG_ROOT=str(tmp_path / "logs"),
               HHR_SIM_SPEED="1", HHR_SIM_DURATION="8", HHR_SPRAY_MODE="auto")
    lc = lcm.LCM(lcm_url)
    viewer: list = []
    lc.subscribe("RIG_STATUS", lambda c, d: viewer.append(m) if (m := msgs.process_status_t.decode(d)).process
                 == "viewer" and m.reporter == "viewer" else None)
    p = subprocess.Popen([sys.executable, "-m", "hhr.cli", "rig", "run", str(rig), "--script", "start",
                          "--until-exit", "sim", "--no-status"], cwd=REPO, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while p.poll() is None and time.monotonic() < deadline:
            lc.handle_timeout(100)
        while lc.handle_timeout(300) > 0:
            pass
        assert p.poll() is not None, "the rig still runs after 300 s"
        err = p.stderr.read()
    finally:
        stop_child(p, 30)
    assert p.returncode == 0, err[-3000:]
    (run_dir,) = (tmp_path / "logs").iterdir()
    summary = json.loads((run_dir / "paint.stdout").read_text().strip().splitlines()[-1])
    assert viewer, "the viewer never reported"
    last = dict(zip(viewer[-1].counter_name, viewer[-1].counter_value))
    # the viewer is stopped before hhr-paint (reverse start order), which publishes once more as it ends
    assert last.get("in:PAINT_STATE", 0) >= summary["paint_updates"] - 1 > 0, (last, summary)
    assert last["paint:PAINT_STATE_missed"] == 0 and last["missed:PAINT_STATE"] == 0, last
    sim_err = (run_dir / "sim.stderr").read_text()
    assert "waiting for logger, viewer" in sim_err and "TIMEOUT" not in sim_err, sim_err
