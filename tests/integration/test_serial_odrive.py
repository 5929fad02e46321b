"""hhr-odrive-bridge against two simulated ODrives (hhr-odrive-sim) on real ptys, driven from the real bus."""
import math
import os
import subprocess
import time

import lcm
from conftest import program

from hhr import msgs


def test_delta_motors_follow_joint_cmd_and_the_drive_watchdog_idles_them_when_commands_stop(tmp_path, lcm_url):
    sims = []
    for k in range(2):
        link = tmp_path / f"odrive{k}"
        p = subprocess.Popen([program("hhr-odrive-sim"), "--link", str(link)], stdout=subprocess.PIPE, text=True)
        sims.append(p)
        assert "ODrive on" in p.stdout.readline()
    cfg = tmp_path / "odrive.toml"
    gear = 5.0
    cfg.write_text("".join(f'[[axes]]\njoint = {j}\nport = "{tmp_path}/odrive{j // 2}"\naxis = {j % 2}\n'
                           f"turns_per_rad = {gear}\noffset_turns = 0.25\n" for j in range(3)))
    br = subprocess.Popen([program("hhr-odrive-bridge"), "--config", str(cfg)],
                          env=dict(os.environ, LCM_DEFAULT_URL=lcm_url), stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    try:
        lc = lcm.LCM(lcm_url)
        got = {"JOINT_STATE": [], "RIG_STATUS": []}
        lc.subscribe("JOINT_STATE", lambda c, d: got[c].append(msgs.joint_state_t.decode(d)))
        lc.subscribe("RIG_STATUS", lambda c, d: got[c].append(msgs.process_status_t.decode(d)))

        def counters():
            st = [s for s in got["RIG_STATUS"] if s.process == "odrive-bridge"]
            return dict(zip(st[-1].counter_name, st[-1].counter_value)) if st else {}

        def command(angles):
            m = msgs.joint_cmd_t()
            m.utime = int(time.time() * 1e6)
            m.n, m.angle = 5, list(angles) + [0.0] * (5 - len(angles))
            m.reachable, m.clamp_dist_m = True, 0.0
            lc.publish("JOINT_CMD", m.encode())
            end = time.time() + 0.01
            while time.time() < end:
                lc.handle_timeout(2)

        # A 100 Hz JOINT_CMD, a slow sine on joint 0 and a ramp on joint 1, until the drives are in
        # closed loop and the read-back has followed the sine. Deadlines, not lags: a loaded machine
        # only makes this slower, never wrong.
        t0 = time.time()
        closed_loop_seen = False
        seen0 = []
        while time.time() - t0 < 20 and not (closed_loop_seen and seen0 and max(seen0) - min(seen0) > 0.1):
            closed_loop_seen |= all(counters().get(f"axis{i}_state") == 8 for i in range(3))
            t = time.time() - t0
            command([0.2 * math.sin(t), -0.1 + 0.05 * t, 0.3])
            seen0 = [j.angle[0] for j in got["JOINT_STATE"]]
        assert got["JOINT_STATE"], "no JOINT_STATE"
        assert got["JOINT_STATE"][-1].n == 3
        assert closed_loop_seen, f"the drives never reported closed-loop control: {counters()}"
        assert max(seen0) - min(seen0) > 0.1, f"joint 0 never followed the 0.2 rad sine: {min(seen0)}..{max(seen0)}"
        # a held command: every joint's read-back settles on it (gearing and offset undone exactly)
        hold = [0.15, -0.05, 0.3]
        end = time.time() + 20
        while time.time() < end:
            command(hold)
            j = got["JOINT_STATE"][-1]
            if all(abs(j.angle[i] - hold[i]) < 1e-3 for i in range(3)):
                break
        j = got["JOINT_STATE"][-1]
        assert all(abs(j.angle[i] - hold[i]) < 1e-3 for i in range(3)), (list(j.angle), hold)
        # when JOINT_CMD stops, the bridge goes quiet and each drive's own watchdog idles it
        end = time.time() + 4
        while time.time() < end and not all(counters().get(f"axis{i}_state") == 1 for i in range(3)):
            lc.handle_timeout(20)
        c = counters()
        assert all(c.get(f"axis{i}_state") == 1 for i in range(3)), c
        assert c["input_timeouts"] >= 1 and c["drives_up"] == 2
    finally:
        br.terminate()
        for p in sims:
            p.terminate()
        br.wait(5)
        for p in sims:
            p.wait(5)
    assert br.returncode == 0, br.stderr.read()
