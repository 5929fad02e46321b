"""Faults at the device level, each against the real processes of a hardware rig's procman config
(started by the rig runner, on real UDP, ptys and LCM), the devices simulated by hhr-sim-hw, the
fault injected at the device (hhr-sim-hw's FaultControl: SIGUSR1 + $HHR_RUN_DIR/faults, or a
signal to the board's hhr-fw-sim)."""
from __future__ import annotations

import dataclasses
import os
import signal
import time
from pathlib import Path

import lcm
import numpy as np
import psutil

from hhr import msgs
from hhr.config import OVERLAY_ENV
from hhr.rig import Runner, load
from hhr.sim.devices import load_devices, write_overlay

REPO = Path(__file__).resolve().parents[2]


def rt_on():
    """The rig's processes SCHED_FIFO as in `make demo RIG=*-hw-sim` (hhr.demo.realtime_rig): on this
    shared machine other users' load would otherwise starve the bridges; children inherit it."""
    from hhr.demo import RIG_RT_PRIORITY
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RIG_RT_PRIORITY))
    except OSError:
        pass


def rt_off():
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass


class Rig:
    """Some commands of a rig's procman config, run by the rig runner, with a bus probe."""

    def __init__(self, procman: str, devices: str, cmds: list[str], tmp: Path, url: str, overlay=()):
        dev = tmp / "devices"
        write_overlay(load_devices(devices), dev)
        for rel, text in dict(overlay).items():
            (dev / rel).parent.mkdir(parents=True, exist_ok=True)
            (dev / rel).write_text(text)
        cfg = load(REPO / procman)
        cfg = dataclasses.replace(cfg, commands=[c for c in cfg.commands if c.id in cmds], scripts={})
        self.run_dir = tmp / "run"
        self.run_dir.mkdir()
        env = dict(os.environ, LCM_DEFAULT_URL=url, HHR_SIM_DURATION="120", **{OVERLAY_ENV: str(dev)})
        self.runner = Runner(cfg, self.run_dir, env=env, echo=lambda s: None)
        rt_on()
        self.lc = lcm.LCM(url)
        self.got: dict[str, list] = {}
        types = {"MOCAP_ROBOT": msgs.rigid_body_t, "STATE_ROBOT": msgs.state2_t, "TRUTH_ROBOT": msgs.state2_t,
                 "JOINT_CMD": msgs.joint_cmd2_t, "RIG_STATUS": msgs.process_status_t,
                 "VALVE_STATE": msgs.valve_state2_t, "TRUTH_VALVE": msgs.valve_state2_t,
                 "TRIGGER": msgs.trigger2_t, "JOINT_STATE": msgs.joint_state2_t,
                 "GANTRY_CMD": msgs.gantry_cmd2_t, "VALVE_SCHEDULE": msgs.valve_schedule2_t,
                 "EE_TARGET": msgs.ee_target2_t, "LINE_PROGRESS": msgs.line_progress2_t, "TRUTH_TIP": msgs.rigid_body_t}
        for ch, cls in types.items():
            self.got[ch] = []
            sub = self.lc.subscribe(ch, lambda c, d, cls=cls: self.got[c].append((time.monotonic(), cls.decode(d))))
            sub.set_queue_capacity(100000)
        self.runner.begin(None)

    def spin(self, seconds: float):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.runner.step()
            self.lc.handle_timeout(10)

    def wait_for(self, pred, timeout_s: float = 60.0) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if pred():
                return True
            self.spin(0.05)
        return pred()

    def status(self, process: str) -> dict:
        st = [m for _, m in self.got["RIG_STATUS"] if m.process == process]
        return dict(zip(st[-1].counter_name, st[-1].counter_value)) if st else {}

    def fault(self, line: str):
        """One device fault from hhr-sim-hw (see its FaultControl)."""
        (self.run_dir / "faults").write_text(line + "\n")
        self.runner.procs["world"].popen.send_signal(signal.SIGUSR1)

    def stop(self):
        self.runner.stop_all()
        rt_off()


def test_natnet_malformed_packet_and_frame_jump_are_counted_and_never_published(lcm_url, tmp_path):
    rig = Rig("procman/drawing-hw.procman", "config/sim/drawing-devices.toml", ["world", "mocap"], tmp_path, lcm_url)
    try:
        assert rig.wait_for(lambda: len(rig.got["MOCAP_ROBOT"]) > 50), "no mocap through hhr-natnet"
        before = rig.status("mocap")
        rig.fault("natnet_malformed")
        assert rig.wait_for(lambda: rig.status("mocap").get("bad_packets", 0) > before.get("bad_packets", 0))
        missed0 = rig.status("mocap").get("frames_missed", 0)
        n0 = len(rig.got["MOCAP_ROBOT"])
        rig.fault("natnet_jump 500")
        assert rig.wait_for(lambda: rig.status("mocap").get("frames_missed", 0) >= missed0 + 500)
        assert rig.wait_for(lambda: len(rig.got["MOCAP_ROBOT"]) > n0 + 50), "mocap did not carry on after the jump"
        # nothing published was anything but the robot's pose: every MOCAP_ROBOT within 5 mm of the true
        # marker frame (the body pose and the world's marker offset, config/sim/drawing.toml's defaults)
        from hhr import rotation as rot
        from hhr.sim.world import MocapConfig
        off = MocapConfig().marker_offset_m
        truth = [(m.utime, np.add(m.pos, rot.qrotate(tuple(m.quat), off))) for _, m in rig.got["TRUTH_ROBOT"]]
        tt = np.array([t for t, _ in truth])
        tp = np.array([p for _, p in truth])
        assert len(rig.got["MOCAP_ROBOT"]) > 100
        for _, m in rig.got["MOCAP_ROBOT"]:
            # the truth (100 Hz) interpolated to the frame's capture time: the nearest sample alone
            # is up to 10 ms away, 5 mm of a brisk hand
            at = np.array([np.interp(m.utime, tt, tp[:, k]) for k in range(3)])
            assert np.linalg.norm(np.subtract(m.pos, at)) < 0.005, (m.utime, m.pos, at)
    finally:
        rig.stop()


def test_natnet_silent_for_2s_the_eskf_predicts_flags_stale_ik_holds_and_tracking_recovers(lcm_url, tmp_path):
    rig = Rig("procman/drawing-hw.procman", "config/sim/drawing-devices.toml",
              ["world", "mocap", "wrist", "drives", "joints", "eskf", "ik", "planner"], tmp_path, lcm_url)
    OK, STALE = msgs.state2_t.STATUS_OK, msgs.state2_t.STATUS_MOCAP_STALE
    try:
        assert rig.wait_for(lambda: sum(m.status == OK for _, m in rig.got["STATE_ROBOT"]) > 500, 90), \
            "the ESKF never tracked through the hardware path"
        t_fault = time.monotonic()
        rig.fault("natnet_silent 2")
        rig.spin(2.0)
        assert rig.wait_for(lambda: any(m.status == OK for t, m in rig.got["STATE_ROBOT"] if t > t_fault + 2.5), 30), \
            "tracking did not recover"
        rig.spin(1.0)
        during = [m for t, m in rig.got["STATE_ROBOT"] if t_fault + 0.5 < t < t_fault + 1.8]
        assert during and all(m.status != OK for m in during), "not flagged while Motive was silent"
        assert any(m.status == STALE for m in during)
        # it kept predicting from the IMU: a state for every IMU sample, near the truth at first
        assert len(during) > 100
        # IK: it was solving for the planner's target before, and holds the last command on a stale pose
        HOLD = msgs.joint_cmd2_t.STATUS_HOLD_STALE
        before = [m for t, m in rig.got["JOINT_CMD"] if t < t_fault]
        assert sum(m.status == 0 for m in before) > 100, "IK never solved for the planner's target"
        cmds = [m for t, m in rig.got["JOINT_CMD"] if t_fault + 0.5 < t < t_fault + 1.8]
        assert cmds and all(m.status == HOLD for m in cmds), "IK commanded the joints from a stale pose"
        assert max(max(abs(a - b) for a, b in zip(m.angle, cmds[0].angle)) for m in cmds) == 0.0
        after = [m for t, m in rig.got["STATE_ROBOT"] if t > t_fault + 3.0]
        assert after and after[-1].status == OK
    finally:
        rig.stop()


SPRAY = ["paint-truth", "world", "mocap", "robot", "eskf", "paint", "planner"]


def _events(path: Path, kind: str) -> list[dict]:
    import json
    out = []
    for line in path.read_text().splitlines() if path.exists() else []:
        try:
            e = json.loads(line)
        except ValueError:
            continue
        if e.get("ev") == kind:
            out.append(e)
    return out


def test_serial_unplugged_mid_stroke_the_watchdog_closes_the_valve_the_bridge_reconnects_painting_resumes(
        lcm_url, tmp_path, monkeypatch):
    monkeypatch.setenv("HHR_SPRAY_MODE", "auto")
    rig = Rig("procman/spray-hw.procman", "config/sim/spray-devices.toml", SPRAY, tmp_path, lcm_url)
    try:
        assert rig.wait_for(lambda: any(m.open for _, m in rig.got["VALVE_STATE"]), 90), "never painted"
        world = psutil.Process(rig.runner.procs["world"].popen.pid)
        (board,) = [c for c in world.children() if c.name() == "hhr-fw-sim"]
        # unplug while spraying (the valve open, or about to be)
        assert rig.wait_for(lambda: rig.got["VALVE_STATE"][-1][1].open, 30)
        board.send_signal(signal.SIGUSR1)   # the cable out for unplug_ms (1 s)
        log = rig.run_dir / "fw-robot.jsonl"
        assert rig.wait_for(lambda: _events(log, "plug")[1:] != [], 30), "the board never came back"
        unplug = _events(log, "unplug")[0]["mono_ns"]
        replug = _events(log, "plug")[1]["mono_ns"]
        valve = [(e["mono_ns"], e["open"]) for e in _events(log, "valve")]
        # the firmware's watchdog (200 ms without a command) closed the valve, and it stayed shut while unplugged
        shut = [t for t, o in valve if unplug <= t <= unplug + 300_000_000 and o == 0]
        was_open = [o for t, o in valve if t < unplug][-1:] == [1]
        assert shut or not was_open, valve
        assert not [t for t, o in valve if unplug + 300_000_000 < t < replug and o == 1], "opened while unplugged"
        # the bridge reconnects and painting resumes
        assert rig.wait_for(lambda: rig.status("robot").get("connects", 0) >= 2, 30)
        t_back = time.monotonic()
        assert rig.wait_for(lambda: any(m.open for t, m in rig.got["VALVE_STATE"] if t > t_back), 60), \
            "painting did not resume after the replug"
        # the planner held while the link was down: from when the carriage's JOINT_STATE had gone stale
        # (process.stale_s and one control period after the unplug) until it came back, no command moved
        # the carriage from where it was last seen or opened the valve (with the IMU on the same board
        # no pose comes either: then nothing is sent at all)
        stale_s, period_s = 0.3, 0.1   # config/spray.toml [process]: stale_s, 1 / rate_hz
        back = min(t for t, _ in rig.got["JOINT_STATE"] if t > replug / 1e9)
        window = (unplug / 1e9 + stale_s + period_s, back)
        # where the carriage was last seen: the last JOINT_STATE before the window (one sent just before
        # the unplug may reach us just after it; the planner holds there, and so must this reference)
        js_before = [m.angle[0] for t, m in rig.got["JOINT_STATE"] if t < window[0]]
        moved = [(round(t - unplug / 1e9, 3), m.pos_m) for t, m in rig.got["GANTRY_CMD"]
                 if window[0] < t < window[1] and abs(m.pos_m - js_before[-1]) > 1e-4]
        assert not moved, ("the carriage was commanded while the link was down", js_before[-1], moved)
        opened = [round(t - unplug / 1e9, 3) for t, m in rig.got["VALVE_SCHEDULE"] if window[0] < t < window[1] and m.n_on]
        assert not opened, ("the valve was scheduled open while the link was down", opened)
        # and the strokes resume: the carriage is commanded somewhere new after the replug
        assert rig.wait_for(lambda: any(abs(m.pos_m - js_before[-1]) > 1e-3
                                        for t, m in rig.got["GANTRY_CMD"] if t > back), 60), "the strokes did not resume"
    finally:
        rig.stop()


DRAWING = ["world", "mocap", "wrist", "drives", "joints", "eskf", "ik", "planner"]


def test_wrist_board_unplugged_mid_line_the_planner_draws_nothing_until_the_robot_is_ready_again(lcm_url, tmp_path):
    """The five-axis robot's wrist board (servos and the IMU) unplugged while a line is being drawn: no
    line progresses, and hhr-ik lifts the pen off the paper by the drives' clock while the link is down
    (no pose, so the planner cannot); after the replug the
    planner lowers the pen only once the pose has settled again (reach.settle_s), and the drawing
    completes with the pen tip on the lines."""
    rig = Rig("procman/drawing-hw.procman", "config/sim/drawing-devices.toml", DRAWING, tmp_path, lcm_url,
              {"config/drawing.toml": '[task]\nsvg = "data/svg/two_lines.svg"\n'})
    OK = msgs.state2_t.STATUS_OK
    try:
        drawing = lambda: any(m.end_completion > 0.2 or m.start_completion > 0.2 for _, m in rig.got["LINE_PROGRESS"])  # noqa: E731
        assert rig.wait_for(drawing, 120), "never drew"
        world = psutil.Process(rig.runner.procs["world"].popen.pid)
        (board,) = [c for c in world.children() if c.name() == "hhr-fw-sim"]
        board.send_signal(signal.SIGUSR1)   # the cable out for unplug_ms (1 s)
        log = rig.run_dir / "fw-wrist.jsonl"
        assert rig.wait_for(lambda: _events(log, "plug")[1:] != [], 30), "the board never came back"
        unplug = _events(log, "unplug")[0]["mono_ns"] / 1e9
        replug = _events(log, "plug")[1]["mono_ns"] / 1e9
        assert rig.wait_for(lambda: rig.got["LINE_PROGRESS"] and rig.got["LINE_PROGRESS"][-1][1].n_completed == 2, 120), \
            "the drawing did not complete after the replug"
        rig.spin(0.5)
        # while the link was down (from one settle period after the unplug): no progress, pen up
        down = (unplug + 0.3, replug)
        assert not [m for t, m in rig.got["LINE_PROGRESS"] if down[0] < t < down[1]], "a line progressed"
        assert not [m for t, m in rig.got["EE_TARGET"] if down[0] < t < down[1] and m.tool_on], "pen down"
        # and the pen off the paper (scored on the truth): with no pose the planner cannot lift it, so
        # hhr-ik does, by the drives' clock (process.pose_timeout_s, 0.15 s), and the drives carry it out:
        # off the paper from half a second after the unplug
        from hhr.drawing.process import load_config
        from hhr import REPO_ROOT
        cfg = load_config(REPO_ROOT / "config/drawing.toml", ["task.svg=data/svg/two_lines.svg"])
        task = cfg.build_task(REPO_ROOT)
        heights = [(t - unplug, task.plane.to_plane(np.asarray(m.pos))[1])
                   for t, m in rig.got["TRUTH_TIP"] if unplug + 0.5 < t < replug]
        assert len(heights) > 30, len(heights)   # TRUTH_TIP at 100 Hz over the last half second
        low = min(heights, key=lambda th: abs(th[1]))
        cmds = [(round(t - unplug, 3), m.status) for t, m in rig.got["JOINT_CMD"] if unplug - 0.1 < t < unplug + 0.6]
        assert abs(low[1]) > 0.01, ("the pen stayed near the paper with no pose (s after the unplug, height m)", low,
                                    replug - unplug, cmds[:3], cmds[-3:], len(cmds))
        assert rig.status("ik").get("pose_lost", 0) >= 1, rig.status("ik")
        # after the replug the pen went down only with the pose OK for reach.settle_s (0.3 s) before it, in
        # bus time, the planner's clock (after the replug the ESKF catches up on the board's buffered IMU
        # samples, so its states can arrive faster than real time: receive times would shorten the spell)
        first_t, first = min(((t, m) for t, m in rig.got["EE_TARGET"] if t > replug and m.tool_on),
                             key=lambda tm: tm[0])
        states = [m for t, m in rig.got["STATE_ROBOT"] if t > replug and m.utime < first.utime]
        assert states, "no pose between the replug and the pen going down"
        last_bad = max([m.utime for m in states if m.status != OK], default=states[0].utime)
        assert (first.utime - last_bad) / 1e6 > 0.25, (first_t - replug, (first.utime - last_bad) / 1e6)
        # and the tip drew on the lines wherever the planner had the pen down (scored on the truth, as the
        # reports do). Only samples under a fresh target count: with the IMU's board unplugged no pose comes,
        # so the planner sends nothing at all, and until hhr-ik's pose watch has retracted the tool (above)
        # the hand's drift is not the planner's drawing.
        fresh_us = 50_000   # a few control periods (EE_TARGET follows every STATE_ROBOT, 500 Hz)
        pts = np.concatenate([task.plane.to_world(ln.sample(0, 1, 0.0005)) for ln in task.lines])
        tgt = [(m.utime, m.tool_on) for _, m in rig.got["EE_TARGET"]]
        tt = np.array([u for u, _ in tgt])
        errs = []
        for _, m in rig.got["TRUTH_TIP"]:
            i = int(np.searchsorted(tt, m.utime, side="right")) - 1
            if (i >= 0 and tgt[i][1] and m.utime - tgt[i][0] <= fresh_us
                    and abs(task.plane.to_plane(np.asarray(m.pos))[1]) <= 0.001):
                errs.append(float(np.min(np.linalg.norm(pts - np.asarray(m.pos), axis=1))))
        assert len(errs) > 100 and max(errs) < 0.006, (len(errs), max(errs, default=None))
    finally:
        rig.stop()


def test_trigger_released_mid_stroke_closes_the_valve_holds_the_carriage_and_resumes_only_on_a_fresh_press(
        lcm_url, tmp_path, monkeypatch):
    monkeypatch.setenv("HHR_SPRAY_MODE", "auto")
    # the person lets go of the trigger 8 s into the sweep and presses it again at 12 s
    rig = Rig("procman/spray-hw.procman", "config/sim/spray-devices.toml", SPRAY, tmp_path, lcm_url,
              {"config/sim/spray.toml": "[robot]\ntrigger = [[0.3, 8.0], [12.0, 10000.0]]\n"})
    try:
        assert rig.wait_for(lambda: any(not m.pressed for t, m in rig.got["TRIGGER"][1:]), 90), "no release"
        released = [m for _, m in rig.got["TRIGGER"][1:] if not m.pressed][0].utime
        assert rig.wait_for(lambda: any(m.pressed and m.utime > released for _, m in rig.got["TRIGGER"]), 30)
        pressed = [m for _, m in rig.got["TRIGGER"] if m.pressed and m.utime > released][0].utime
        rig.spin(3.0)
        period_us = 100_000  # the spray planner's control period (process.rate_hz = 10)
        valve = [(m.utime, m.open) for _, m in rig.got["TRUTH_VALVE"]]
        assert any(o for t, o in valve if t < released), "it never sprayed before the release"
        # closed within one control period of the release, and shut until the fresh press
        assert not [t for t, o in valve if released + period_us < t < pressed and o], "sprayed without the trigger"
        # the planner held the carriage at one point from its first decision on the release until the
        # press (a loaded machine may take more than a period to decide, so the hold is timed from the
        # command, not the release), and the carriage stayed there (moved < 1 mm once it had settled)
        cmds = [(m.utime, m.pos_m) for _, m in rig.got["GANTRY_CMD"] if released < m.utime < pressed]
        assert cmds, "no carriage command while the trigger was released"
        held = cmds[-1][1]
        k = len(cmds)
        while k > 0 and cmds[k - 1][1] == held:
            k -= 1
        t_hold = cmds[k][0]
        settle_us = 300_000
        assert pressed - (t_hold + settle_us) > 2_000_000, ("the hold began late", (t_hold - released) / 1e6)
        car = [m.angle[0] for _, m in rig.got["JOINT_STATE"] if t_hold + settle_us < m.utime < pressed]
        assert car and max(car) - min(car) < 1e-3, (min(car), max(car), (t_hold - released) / 1e6)
        assert abs(car[-1] - held) < 1e-3, ("the carriage is not where it was held", car[-1], held)
    finally:
        rig.stop()


def test_an_odrive_axis_error_stops_its_commands_at_the_wire_is_named_and_resumes_only_once_cleared(
        lcm_url, tmp_path):
    import json
    rig = Rig("procman/drawing-hw.procman", "config/sim/drawing-devices.toml",
              ["world", "mocap", "wrist", "drives", "joints", "eskf", "ik", "planner"], tmp_path, lcm_url)

    def drives():
        """What each simulated ODrive received (hhr-sim-hw's odrive_report), read at the wire."""
        f = rig.run_dir / "odrive-report.json"
        f.unlink(missing_ok=True)
        rig.fault("odrive_report")
        assert rig.wait_for(f.exists, 20), "no report from the simulated ODrives"
        return json.loads(f.read_text())

    def named():
        return [m for _, m in rig.got["RIG_STATUS"] if m.process == "drives" and "axis 0 (joint 0" in m.message
                and "not commanded" in m.message]
    try:
        assert rig.wait_for(lambda: rig.status("drives").get("commands_out", 0) > 200, 90), "the drives never ran"
        assert rig.wait_for(lambda: rig.status("drives").get("joint_state_out", 0) > 50, 60), \
            ("no JOINT_STATE with the axes in closed loop", rig.status("drives"))
        rig.fault("odrive_error 0")   # the first ODrive's axis 0 (alpha1) reports a motor failure
        # the bridge reads the error back and names the axis in RIG_STATUS's message and counters
        assert rig.wait_for(lambda: named() and rig.status("drives").get("axis0_fault", 0) & 0x40, 30), \
            ("RIG_STATUS never named the axis in error", rig.status("drives"))
        assert rig.status("drives")["faulted_axes"] == 1
        # at the wire: once named, no position command reaches that axis; the others still get theirs
        rig.spin(0.5)
        a = drives()
        rig.spin(2.0)
        b = drives()
        assert b[0]["axes"][0]["commands"] == a[0]["axes"][0]["commands"], "the faulted axis was still commanded"
        assert b[0]["axes"][0]["error"] & 0x40 and b[0]["axes"][0]["state"] != 8   # not cleared by the bridge
        assert b[0]["axes"][1]["commands"] > a[0]["axes"][1]["commands"] + 100, "the healthy axes stopped"
        assert b[1]["axes"][0]["commands"] > a[1]["axes"][0]["commands"] + 100
        # no JOINT_STATE from an arm with an axis down: nothing takes it for one that follows
        n_js = len(rig.got["JOINT_STATE"])
        rig.spin(1.0)
        assert len(rig.got["JOINT_STATE"]) == n_js
        # a person clears it at the drive: the bridge re-arms it and commands it again
        rig.fault("odrive_clear 0")
        assert rig.wait_for(lambda: rig.status("drives").get("faulted_axes", 1) == 0
                            and rig.status("drives").get("axis0_state") == 8, 30), rig.status("drives")
        c = drives()
        assert c[0]["axes"][0]["commands"] > b[0]["axes"][0]["commands"] and c[0]["axes"][0]["state"] == 8
        assert rig.wait_for(lambda: len(rig.got["JOINT_STATE"]) > n_js + 50, 30), "JOINT_STATE did not come back"
        # nothing crashed: every process of the rig still runs
        assert all(p.popen is not None and p.popen.poll() is None for p in rig.runner.procs.values()), \
            {k: p.exit_code for k, p in rig.runner.procs.items()}
    finally:
        rig.stop()
