"""The drawing-hw rig's joint state: hhr-odrive-bridge (two hhr-odrive-sim drives) and hhr-serial-bridge
(hhr-fw-sim as the servo board) on real ptys, merged by hhr-joint-merge into one five-joint JOINT_STATE
on the real bus, with the rig's own configs (only the serial ports changed)."""
import os
import subprocess
import time
from pathlib import Path

from conftest import Heard, program
from hhr.bridges.sims.fw_sim import SimDevice
from hhr.process import stop_child

from hhr import msgs

REPO = Path(__file__).resolve().parents[2]


def test_drives_and_wrist_come_out_as_one_five_joint_state_and_a_silent_wrist_holds_it(tmp_path, lcm_url):
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url)
    procs = []
    servo = SimDevice(program("hhr-fw-sim"), tmp_path, "--robot", "servos")
    wrist = None
    try:
        for k in range(2):
            p = subprocess.Popen([program("hhr-odrive-sim"), "--link", str(tmp_path / f"odrive{k}")],
                                 stdout=subprocess.PIPE, text=True)
            procs.append(p)
            assert "ODrive on" in p.stdout.readline()
        odrive_cfg = tmp_path / "five_axis_odrive.toml"  # the rig's config, the ptys for the device nodes
        odrive_cfg.write_text((REPO / "config/robots/five_axis_odrive.toml").read_text()
                              .replace("/dev/odrive", str(tmp_path / "odrive")))
        drives = subprocess.Popen([program("hhr-odrive-bridge"), "--config", str(odrive_cfg)],
                                  env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(drives)
        wrist = subprocess.Popen([program("hhr-serial-bridge"), "--config",
                                  str(REPO / "config/robots/five_axis_servos_serial.toml"), "--port", servo.link],
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        merge = subprocess.Popen([program("hhr-joint-merge"), "--config", str(REPO / "config/robots/five_axis_joints.toml")],
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(merge)
        assert "JOINT_STATE_DELTA + JOINT_STATE_WRIST -> JOINT_STATE" in merge.stdout.readline()

        heard = Heard(lcm_url, JOINT_STATE=msgs.joint_state2_t)
        got, lc = heard.got, heard.lc

        def counters():
            st = heard.status("joint-merge")
            return (heard.counters("joint-merge"), st.message) if st else ({}, "")

        hold = [0.15, -0.05, 0.3, 0.4, -0.2]

        def command(angles):
            m = msgs.joint_cmd2_t()
            m.utime = int(time.time() * 1e6)
            m.n, m.angle = 5, list(angles)
            m.reachable, m.clamp_dist_m = True, 0.0
            lc.publish("JOINT_CMD", m.encode())
            end = time.time() + 0.01
            while time.time() < end:
                lc.handle_timeout(2)

        def settled():
            j = got["JOINT_STATE"][-1] if got["JOINT_STATE"] else None
            return j is not None and all(abs(j.angle[i] - hold[i]) < 1e-3 for i in range(5))

        # deadlines, not lags: the drives reach closed loop and settle, the servo board syncs
        end = time.time() + 60  # a Python bridge's start-up alone took 30 s at load average 40
        while time.time() < end and not settled():
            command(hold)
        assert got["JOINT_STATE"], f"no JOINT_STATE: {counters()}"
        j = got["JOINT_STATE"][-1]
        assert j.n == 5 and len(j.angle) == len(j.vel) == 5
        assert settled(), (list(j.angle), hold)
        # every JOINT_STATE on the bus is the five-joint one: the drivers' partial states are elsewhere
        assert {m.n for m in got["JOINT_STATE"]} == {5}
        utimes = [m.utime for m in got["JOINT_STATE"]]
        assert utimes == sorted(utimes)

        # a malformed wrist state is rejected and counted, never merged
        bad = msgs.joint_state2_t()
        bad.utime, bad.n, bad.angle, bad.vel = int(time.time() * 1e6), 3, [9.0] * 3, [0.0] * 3
        n_before_bad = len(got["JOINT_STATE"])
        lc.publish("JOINT_STATE_WRIST", bad.encode())
        end = time.time() + 20
        while time.time() < end and counters()[0].get("inputs_rejected", 0) < 1:
            command(hold)
        assert counters()[0].get("inputs_rejected", 0) >= 1, counters()
        # none of its values reached JOINT_STATE (not "the wrist still holds": under load the test's
        # 100 Hz commands can pause past the servo board's watchdog, which rightly lets the servos go limp)
        after = got["JOINT_STATE"][n_before_bad:]
        assert after and not any(abs(a - 9.0) < 1e-6 for m in after for a in m.angle), [m.angle for m in after[-5:]]

        # the wrist board's bridge stops: the merge holds JOINT_STATE back and says why
        stop_child(wrist)
        held_before = counters()[0].get("held_JOINT_STATE_WRIST", 0)
        end = time.time() + 20
        while time.time() < end and counters()[0].get("held_JOINT_STATE_WRIST", 0) <= held_before:
            command(hold)
        c, message = counters()
        assert c.get("held_JOINT_STATE_WRIST", 0) > held_before, c
        assert "JOINT_STATE_WRIST" in message, message
        n_then = len(got["JOINT_STATE"])
        for _ in range(30):  # 0.3 s more of drive feedback: nothing goes out without a fresh wrist
            command(hold)
        stale = got["JOINT_STATE"][n_then:]
        assert not stale, f"{len(stale)} JOINT_STATE published with the wrist silent"
    finally:
        if wrist is not None:
            stop_child(wrist)
        for p in reversed(procs):
            stop_child(p)
        servo.stop()
    assert merge.returncode == 0, merge.stderr.read()
    assert drives.returncode == 0, drives.stderr.read()
