"""The inkjet robot against its simulated devices at the wire: the bus's GANTRY_CMD and
VALVE_SCHEDULE go through the real hhr-serial-bridge (nozzle masks) to the firmware core on a
pty (hhr-fw-sim --robot inkjet), and the world (hhr-sim-hw) jets the ink where the firing
nozzles are: TRUTH_VALVE opens and TRUTH_JOINT_STATE follows the commanded place on the row.
Before, the world did not see the inkjet's nozzles at all (its plant record had no mask)."""
from __future__ import annotations

import os
import subprocess
import time

import lcm

from hhr import msgs
from hhr.bridges.codecs import nozzles
from hhr.config import OVERLAY_ENV
from hhr.sim.devices import load_devices, write_overlay


def test_the_world_jets_where_the_bridge_fires_the_nozzles(lcm_url, tmp_path, repo):
    dev = tmp_path / "devices"
    write_overlay(load_devices("config/sim/inkjet-devices.toml"), dev)
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, **{OVERLAY_ENV: str(dev)}, HHR_RUN_DIR=str(tmp_path))
    lc = lcm.LCM(lcm_url)
    truth = {"valve": [], "row": []}
    lc.subscribe("TRUTH_VALVE", lambda _c, d: truth["valve"].append(msgs.valve_state2_t.decode(d).open))
    lc.subscribe("TRUTH_JOINT_STATE", lambda _c, d: truth["row"].append(msgs.joint_state2_t.decode(d).angle[0]))
    world = subprocess.Popen(["hhr-sim-hw", "--config", "config/sim/inkjet.toml", "--devices",
                              "config/sim/inkjet-devices.toml", "--duration", "60"],
                             cwd=repo, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    bridge = None
    try:
        # the board's pty exists once hhr-sim-hw has started its firmware
        deadline = time.monotonic() + 30
        while not (dev / "tty-robot").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        bridge = subprocess.Popen(["hhr-serial-bridge", "--config", "config/robots/inkjet_serial.toml"],
                                  cwd=repo, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

        def command(pos_m: float, seconds: float, open_: bool = True):
            """The planner's commands at 10 Hz for a while (bus time is the host clock here)."""
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                now = int(time.time() * 1e6)
                g = msgs.gantry_cmd2_t()
                g.utime, g.pos_m, g.arrive_utime = now, pos_m, now
                v = msgs.valve_schedule2_t()
                v.utime = now
                v.on_utime = [now] if open_ else []
                v.off_utime = [now + 200_000] if open_ else [now]
                v.n_on, v.n_off = len(v.on_utime), len(v.off_utime)
                lc.publish("GANTRY_CMD", g.encode())
                lc.publish("VALVE_SCHEDULE", v.encode())
                t_next = time.monotonic() + 0.1
                while time.monotonic() < t_next:
                    lc.handle_timeout(10)

        # the bridge connects and syncs, the world starts after its settle time, the trigger is held
        deadline = time.monotonic() + 40
        while not any(truth["valve"]) and time.monotonic() < deadline:
            command(0.004, 1.0)
        assert any(truth["valve"]), "the inkjet never fired (no TRUTH_VALVE open)"
        for pos in (0.004, -0.006):
            truth["row"].clear()
            command(pos, 1.5)
            # where the ink lands: the middle of the nozzles within half the spray width (0.5 mm) of pos
            assert truth["row"], "no TRUTH_JOINT_STATE"
            assert abs(truth["row"][-1] - pos) <= nozzles.PITCH_M, (pos, truth["row"][-5:])
        command(-0.006, 1.0, open_=False)
        assert not truth["valve"][-1], "the valve stayed open after a closing schedule"
    finally:
        errs = {}
        for p in (bridge, world):
            if p is not None and p.poll() is None:
                p.terminate()
        for name, p in (("bridge", bridge), ("world", world)):
            if p is not None:
                try:
                    errs[name] = p.communicate(timeout=20)[1]
                except subprocess.TimeoutExpired:
                    p.kill()
    assert world.returncode == 0, errs.get("world", "")[-2000:]
