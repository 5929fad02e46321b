"""hhr-odrive-bridge against two simulated ODrives (hhr-odrive-sim) on real ptys, driven from the real bus."""
import math
import os
import signal
import subprocess
import time

import json

import lcm
from conftest import program

from hhr import msgs
from hhr.process import stop_child, stop_children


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
        lc.subscribe("JOINT_STATE", lambda c, d: got[c].append(msgs.joint_state2_t.decode(d)))
        lc.subscribe("RIG_STATUS", lambda c, d: got[c].append(msgs.process_status_t.decode(d)))

        def counters():
            st = [s for s in got["RIG_STATUS"] if s.process == "odrive-bridge"]
            return dict(zip(st[-1].counter_name, st[-1].counter_value)) if st else {}

        def command(angles):
            m = msgs.joint_cmd2_t()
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
        stop_children([br, *sims], 5)
    assert br.returncode == 0, br.stderr.read()


class Rig:
    """Two hhr-odrive-sim drives (firmware 0.5.6) and hhr-odrive-bridge for three joints, on the real bus."""

    GEAR = 5.0

    def __init__(self, tmp_path, lcm_url, sim_args=((), ()), bridge_args=()):
        self.sims = []
        for k in range(2):
            p = subprocess.Popen([program("hhr-odrive-sim"), "--link", str(tmp_path / f"odrive{k}"), "--report",
                                  *sim_args[k]], stdout=subprocess.PIPE, text=True)
            self.sims.append(p)
            assert "ODrive on" in p.stdout.readline()
        cfg = tmp_path / "odrive.toml"
        cfg.write_text("".join(f'[[axes]]\njoint = {j}\nport = "{tmp_path}/odrive{j // 2}"\naxis = {j % 2}\n'
                               f"turns_per_rad = {self.GEAR}\noffset_turns = 0.25\n" for j in range(3)))
        self.bridge = subprocess.Popen([program("hhr-odrive-bridge"), "--config", str(cfg), *bridge_args],
                                       env=dict(os.environ, LCM_DEFAULT_URL=lcm_url), stdout=subprocess.PIPE,
                                       stderr=subprocess.PIPE, text=True)
        self.lc = lcm.LCM(lcm_url)
        self.got = {"JOINT_STATE": [], "RIG_STATUS": []}
        self.lc.subscribe("JOINT_STATE", lambda c, d: self.got[c].append(msgs.joint_state2_t.decode(d)))
        self.lc.subscribe("RIG_STATUS", lambda c, d: self.got[c].append(msgs.process_status_t.decode(d)))

    def status(self):
        st = [s for s in self.got["RIG_STATUS"] if s.process == "odrive-bridge"]
        return st[-1] if st else None

    def counters(self):
        st = self.status()
        return dict(zip(st.counter_name, st.counter_value)) if st else {}

    def command(self, angles):
        m = msgs.joint_cmd2_t()
        m.utime = int(time.time() * 1e6)
        m.n, m.angle = 5, list(angles) + [0.0] * (5 - len(angles))
        m.reachable, m.clamp_dist_m = True, 0.0
        self.lc.publish("JOINT_CMD", m.encode())
        end = time.time() + 0.01
        while time.time() < end:
            self.lc.handle_timeout(2)

    def hold_until(self, angles, cond, timeout=20.0):
        end = time.time() + timeout
        while time.time() < end and not cond():
            self.command(angles)
        return cond()

    def at(self, angles, tol=1e-3):
        if not self.got["JOINT_STATE"]:
            return False
        j = self.got["JOINT_STATE"][-1]
        return all(abs(j.angle[i] - angles[i]) < tol for i in range(len(angles)))

    def close(self):
        stop_child(self.bridge, 5)
        reports = []
        for p in self.sims:
            p.terminate()
            out, _ = p.communicate(timeout=5)
            reports.append(json.loads(out.strip().splitlines()[-1]))
        return reports


def test_after_a_watchdog_trip_while_commands_flow_the_bridge_clears_feeds_and_re_enters_closed_loop(tmp_path, lcm_url):
    """Firmware 0.5.6 latches the watchdog error and disarms the axis every cycle until it is cleared; a host
    stall longer than the watchdog timeout trips it while JOINT_CMD keeps coming. The bridge must notice
    (state poll), clear (sc), feed and ask for closed loop again, and say so in RIG_STATUS."""
    rig = Rig(tmp_path, lcm_url)
    try:
        hold = [0.15, -0.05, 0.3]
        assert rig.hold_until(hold, lambda: rig.at(hold) and all(rig.counters().get(f"axis{i}_state") == 8
                                                                 for i in range(3))), rig.counters()
        rearms_before = rig.counters().get("rearms", 0)
        # the bridge's host stalls for 0.6 s (3 x the watchdog timeout) while the planner keeps commanding
        rig.bridge.send_signal(signal.SIGSTOP)
        end = time.time() + 0.6
        while time.time() < end:
            rig.command(hold)
        rig.bridge.send_signal(signal.SIGCONT)
        moved = [-0.1, 0.1, 0.2]
        assert rig.hold_until(moved, lambda: rig.at(moved) and rig.counters().get("rearms", 0) > rearms_before
                              and all(rig.counters().get(f"axis{i}_state") == 8 for i in range(3))), \
            f"the drives stayed out of closed loop after the watchdog trip: {rig.counters()}"
        msgs_seen = " | ".join(s.message for s in rig.got["RIG_STATUS"] if s.process == "odrive-bridge")
        assert "closed loop requested" in msgs_seen and ("watchdog" in msgs_seen or "not closed loop" in msgs_seen), \
            msgs_seen
    finally:
        reports = rig.close()
    assert rig.bridge.returncode == 0, rig.bridge.stderr.read()
    assert all(r["cleared"] >= 1 for r in reports), reports   # sc reached both drives


def test_when_commands_resume_the_bridge_reads_each_axis_error_before_clearing_and_names_it(tmp_path, lcm_url):
    """Commands stop for longer than the drives' watchdog: each drive latches WATCHDOG_TIMER_EXPIRED and
    idles. When commands resume, the re-arm's sc would clear that error unseen (and a real fault with it):
    the bridge reads every axis's error first and says what it found."""
    rig = Rig(tmp_path, lcm_url)
    try:
        hold = [0.1, 0.0, 0.25]
        assert rig.hold_until(hold, lambda: rig.at(hold) and all(rig.counters().get(f"axis{i}_state") == 8
                                                                 for i in range(3))), rig.counters()
        end = time.time() + 4     # no commands: the bridge goes quiet, the drives' watchdogs idle them
        while time.time() < end and not all(rig.counters().get(f"axis{i}_state") == 1 for i in range(3)):
            rig.lc.handle_timeout(20)
        assert all(rig.counters().get(f"axis{i}_state") == 1 for i in range(3)), rig.counters()
        n_before = len(rig.got["RIG_STATUS"])
        moved = [-0.05, 0.05, 0.2]

        def said():
            return " | ".join(s.message for s in rig.got["RIG_STATUS"][n_before:] if s.process == "odrive-bridge")
        assert rig.hold_until(moved, lambda: rig.at(moved) and "commands resumed" in said()), (said(), rig.counters())
        said = said()
        assert "commands resumed (axis 0 error 0x800 (watchdog timer expired)" in said, said
        assert "axis 2 error 0x800" in said, said      # the second drive's axis too
        assert rig.counters().get("rearms_waiting_error_read", 0) >= 1, rig.counters()
    finally:
        reports = rig.close()
    assert rig.bridge.returncode == 0, rig.bridge.stderr.read()
    assert all(r["cleared"] >= 1 for r in reports), reports


def test_a_dropped_reply_is_counted_and_never_read_as_another_axis_feedback(tmp_path, lcm_url):
    """Drive 0 loses 5 % of its replies. Each joint holds its own angle, so a reply applied to the wrong axis
    shows as a joint reading another joint's angle."""
    rig = Rig(tmp_path, lcm_url, sim_args=(("--drop-replies", "0.05", "--seed", "7"), ()))
    try:
        hold = [0.15, -0.05, 0.3]
        assert rig.hold_until(hold, lambda: rig.at(hold)), (rig.counters(), rig.got["JOINT_STATE"][-1:])
        n0 = len(rig.got["JOINT_STATE"])
        assert rig.hold_until(hold, lambda: len(rig.got["JOINT_STATE"]) > n0 + 300
                              and rig.counters().get("lost_replies", 0) >= 3), rig.counters()
        wrong = [(k, list(j.angle)) for k, j in enumerate(rig.got["JOINT_STATE"][n0:])
                 if any(abs(j.angle[i] - hold[i]) > 1e-3 for i in range(3))]
        assert wrong == [], f"{len(wrong)} JOINT_STATEs with a joint not at its own angle, e.g. {wrong[:3]}"
        c = rig.counters()
        # (drive 1 may lose a reply too: one later than reply_timeout_s on this loaded machine counts as lost)
        assert c["odrive0:lost_replies"] >= 3, c
        assert c["odrive0:resyncs"] >= c["odrive0:lost_replies"], c
    finally:
        reports = rig.close()
    assert rig.bridge.returncode == 0, rig.bridge.stderr.read()
    assert reports[0]["replies_dropped"] >= 3 and reports[1]["replies_dropped"] == 0
    print("counters", c, "drives", reports)
    # one request in flight per drive: a reply can only be dropped for the drive being busy with the previous
    # one when the bridge gave up waiting (a drive or pty stalled past reply_timeout_s) and asked again
    for k in range(2):
        timeouts = c.get(f"odrive{k}:lost_replies", 0) + c.get(f"odrive{k}:sync_timeouts", 0)
        assert reports[k]["replies_dropped_busy"] <= timeouts, (k, reports[k], c)
