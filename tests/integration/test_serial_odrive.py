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

        # a 100 Hz JOINT_CMD: a slow sine on each joint
        t0 = time.time()
        closed_loop_seen = False
        while time.time() - t0 < 2.5:
            closed_loop_seen |= all(counters().get(f"axis{i}_state") == 8 for i in range(3))
            t = time.time() - t0
            m = msgs.joint_cmd_t()
            m.utime = int(time.time() * 1e6)
            m.n, m.angle = 5, [0.2 * math.sin(t), -0.1 + 0.05 * t, 0.3, 0.0, 0.0]
            m.reachable, m.clamp_dist_m = True, 0.0
            lc.publish("JOINT_CMD", m.encode())
            end = time.time() + 0.01
            while time.time() < end:
                lc.handle_timeout(2)
        last = m
        assert got["JOINT_STATE"], "no JOINT_STATE"
        j = min(got["JOINT_STATE"], key=lambda x: abs(x.utime - last.utime))
        assert j.n == 3
        # the drives follow within their 10 ms lag plus the bus and the 100 Hz read-back
        assert abs(j.angle[2] - 0.3) < 1e-3
        assert abs(j.angle[1] - last.angle[1]) < 0.01
        assert abs(j.angle[0] - last.angle[0]) < 0.05  # a 0.2 rad sine: within a fraction, load allowing
        assert closed_loop_seen, f"the drives never reported closed-loop control: {counters()}"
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
