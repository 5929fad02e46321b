"""hhr-paint and hhr-spray-planner over the real LCM bus, with a small Python
driver standing in for the robot and the simulator: it publishes the body pose
(TRUTH_ROBOT, STATE_ROBOT), the carriage (JOINT_STATE), the valve (VALVE_STATE as
the robot reports it, and TRUTH_VALVE) and the trigger, and executes GANTRY_CMD and VALVE_SCHEDULE as the robot would.
The hand sweeps the robot sideways past a plate 10 cm from the nozzle."""
import math
import signal
import subprocess
import time
from pathlib import Path

import lcm
import numpy as np

from conftest import REPO, program
from hhr import msgs
from hhr.paint_wire import PaintMirror
from hhr.valve_state2_t import valve_state2_t

T_WARM = 1_000_000      # bus time the warm-up starts at, us (the sweep starts when the processes answer)
DT = 10_000             # driver step, us (100 Hz)
SWEEP_MPS = 0.15
Q_BODY = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)   # body y (gantry) -> world z, body z -> world -y


def _config(tmp_path: Path, mode: str) -> Path:
    text = (REPO / "config" / "spray.toml").read_text()
    text = text.replace('mesh = "torso-area"', 'mesh = "plate"').replace("pos_m = [0.5, 0.0, 0.8]", "pos_m = [0.5, 0.0, 1.0]")
    text = text.replace('mode = "auto"', f'mode = "{mode}"')
    text = text.replace('robot_file = "robots/single_axis_spray.toml"',
                        f'robot_file = "{REPO / "config" / "robots" / "single_axis_spray.toml"}"')
    p = tmp_path / "spray.toml"
    p.write_text(text)
    return p


class Driver:
    def __init__(self, url):
        self.lc = lcm.LCM(url)
        self.g, self.g_cmd, self.arrive = 0.0, 0.0, 0
        self.valve_events = []        # (utime, open)
        self.gantry_cmds, self.schedules, self.paint, self.status = [], [], [], {}
        self.status_utime = {}        # process -> bus time of its newest report
        self.lc.subscribe("GANTRY_CMD", self._gantry)
        self.lc.subscribe("VALVE_SCHEDULE", self._sched)
        self.mirror = PaintMirror()   # PAINT_STATE rebuilt as every consumer rebuilds it
        self.lc.subscribe("PAINT_STATE", self._paint)
        self.lc.subscribe("RIG_STATUS", self._status)

    def _paint(self, c, d):
        assert self.mirror.apply(msgs.paint_update_t.decode(d)), self.mirror.last_error
        self.paint.append(self.mirror.view())

    def _gantry(self, c, d):
        m = msgs.gantry_cmd2_t.decode(d)
        self.gantry_cmds.append(m)
        self.g_cmd, self.arrive = m.pos_m, m.arrive_utime

    def _sched(self, c, d):
        m = msgs.valve_schedule2_t.decode(d)
        self.schedules.append(m)
        self.valve_events = [e for e in self.valve_events if e[0] <= m.utime]
        self.valve_events += sorted([(t, True) for t in m.on_utime] + [(t, False) for t in m.off_utime])

    def _status(self, c, d):
        m = msgs.process_status_t.decode(d)
        self.status[m.process] = dict(zip(m.counter_name, m.counter_value))
        self.status_utime[m.process] = m.utime

    def valve(self, now):
        state = False
        for t, v in self.valve_events:
            if t <= now:
                state = v
        return state

    def publish(self, now, body_y, trigger):
        while self.lc.handle_timeout(0) > 0:
            pass
        # the carriage moves towards its command, arriving on time, within 0.3 m/s
        left = max(self.arrive - now, DT) * 1e-6
        v = float(np.clip((self.g_cmd - self.g) / left, -0.3, 0.3))
        self.g = float(np.clip(self.g + v * DT * 1e-6, -0.075, 0.075))
        st = msgs.state2_t()
        st.utime, st.pos, st.vel, st.quat = now, (0.30, body_y, 1.0), (0.0, -SWEEP_MPS, 0.0), Q_BODY
        st.status = msgs.state2_t.STATUS_OK
        js = msgs.joint_state2_t()
        js.utime, js.n, js.angle, js.vel = now, 1, [self.g], [v]
        vs = valve_state2_t()
        vs.utime, vs.open = now, self.valve(now)
        vs.n_pending = sum(1 for t, _ in self.valve_events if t > now)
        tr = msgs.trigger2_t()
        tr.utime, tr.pressed = now, trigger
        for ch, m in (("TRIGGER", tr), ("JOINT_STATE", js), ("VALVE_STATE", vs), ("TRUTH_VALVE", vs), ("TRUTH_ROBOT", st), ("STATE_ROBOT", st)):
            self.lc.publish(ch, m.encode())


def _run(tmp_path, lcm_url, mode, trigger=True, steps=180):
    cfg = _config(tmp_path, mode)
    procs = [subprocess.Popen([program("hhr-paint"), "--config", str(cfg), "--summary",
                               "--image", str(tmp_path / "paint.png")], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True),
             subprocess.Popen([program("hhr-spray-planner"), "--config", str(cfg)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)]
    drv = Driver(lcm_url)
    try:
        # warm-up: the robot stands far off, trigger released, until both processes answer
        now = T_WARM
        deadline = time.monotonic() + 60
        while not (drv.paint and drv.gantry_cmds):
            assert time.monotonic() < deadline, "processes did not answer: " + " ".join(
                p.stderr.read() if p.poll() is not None else "" for p in procs)
            drv.publish(now, 0.6, False)
            now += DT
            time.sleep(0.02)
        n_cmd0, n_paint0 = len(drv.gantry_cmds), len(drv.paint)
        t0 = now + DT      # bus time only moves on: a slow start-up delays the sweep, never rewinds it
        for k in range(steps):
            now = t0 + k * DT
            drv.publish(now, 0.12 - SWEEP_MPS * k * DT * 1e-6, trigger)
            time.sleep(DT * 1e-6)
        # let the answers to the last poses arrive: both processes report from past the sweep's end
        # in bus time (a loaded machine takes longer to work through its queue, but loses nothing)
        sweep_end = t0 + steps * DT

        def caught_up():
            return all(drv.status_utime.get(p, 0) > sweep_end for p in ("hhr-paint", "hhr-spray-planner"))
        settle, end = time.monotonic() + 1.0, time.monotonic() + 60.0
        while time.monotonic() < settle or (time.monotonic() < end and not caught_up()):
            drv.publish(now, -0.6, False)
            now += DT
            time.sleep(0.02)
            drv.lc.handle_timeout(10)
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        outs = [p.communicate(timeout=30) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err
    sweep_cmds = [m for m in drv.gantry_cmds[n_cmd0:] if t0 <= m.utime < t0 + steps * DT]
    return drv, sweep_cmds, drv.paint[n_paint0:], outs


def _decided_on_every_tick_or_said_why(drv, cmds, ticks):
    """10 Hz of bus time over the sweep: never more; fewer only when the planner fell behind and
    counted the poses it skipped to decide on the newest (a loaded machine), never none."""
    superseded = drv.status["hhr-spray-planner"].get("poses_superseded", 0)
    assert len(cmds) <= ticks + 2
    assert len(cmds) >= ticks - 3 or superseded > 0, (len(cmds), drv.status["hhr-spray-planner"])
    assert len(cmds) >= 3


def test_auto_mode_moves_the_carriage_and_paints_the_pattern(tmp_path, lcm_url):
    drv, cmds, paints, outs = _run(tmp_path, lcm_url, "auto")
    _decided_on_every_tick_or_said_why(drv, cmds, 18)
    pos = np.array([m.pos_m for m in cmds])
    assert np.all(np.abs(pos) <= 0.07 + 1e-9) and np.ptp(pos) >= 0.02      # the planner moves the carriage
    assert all(m.arrive_utime == m.utime + 100_000 for m in cmds)
    assert any(s.n_on > 0 for s in drv.schedules)
    last = paints[-1]
    paint, req = np.array(last.paint), np.array(last.required)
    assert last.mesh == "plate" and last.n_cells == len(paint) and req.sum() > 100
    assert last.score > 0 and paint[req > 0].mean() > 0.05     # one pass of an airbrush: a fraction of a dose
    assert paint[req > 0].mean() > 5 * paint[req == 0].mean()
    assert {"hhr-paint", "hhr-spray-planner"} <= set(drv.status)
    assert drv.status["hhr-spray-planner"].get("commands", 0) > 0
    assert '"process": "hhr-paint"' in outs[0][0]
    png = tmp_path / "paint.png"     # the result in the ch. 7.2.1 colours
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_semi_mode_holds_the_carriage_and_times_the_valve(tmp_path, lcm_url):
    drv, cmds, paints, _ = _run(tmp_path, lcm_url, "semi")
    _decided_on_every_tick_or_said_why(drv, cmds, 18)
    assert all(abs(m.pos_m) < 1e-9 for m in cmds)          # carriage stays where it is (centred)
    assert any(s.n_on > 0 for s in drv.schedules)
    paint, req = np.array(paints[-1].paint), np.array(paints[-1].required)
    assert paints[-1].score > 0 and paint[req > 0].mean() > 5 * paint[req == 0].mean()


def test_manual_mode_valve_follows_the_trigger(tmp_path, lcm_url):
    drv, cmds, paints, _ = _run(tmp_path, lcm_url, "manual", trigger=False, steps=60)
    _decided_on_every_tick_or_said_why(drv, cmds, 6)
    assert all(m.pos_m == 0.0 for m in cmds)
    assert all(s.n_on == 0 for s in drv.schedules)
    assert max(np.max(p.paint) for p in paints) == 0.0
