"""hhr-drawing-planner: the drawing robot's tactical planner on the LCM bus.

Inputs: ``STATE_ROBOT`` (hhr.state2_t) gives "now" and the robot body pose; the
reach centre is the body pose times a configured body->reach-centre offset.
The pen tip is what the robot itself knows (``reach.tip_source = "model"``,
the default): the forward kinematics of its own ``JOINT_STATE`` (the robot's
geometry file, ``reach.geometry``) composed with the estimated body pose of
``STATE_ROBOT``. ``"target"`` uses the last target clamped to the reach sphere
(what IK does) as the tip.

The robot is READY when the pose is ``STATUS_OK`` and has been since
``reach.settle_s`` of bus time after the filter's last (re)start (it converged;
a ``MOCAP_STALE`` spell is not ready, IK holds then, but needs no new settling)
and, with the model tip, a JOINT_STATE
no older than ``reach.tip_timeout_s`` is at hand (the drives publish joints
only with every axis in closed loop as far as it knows, hhr-odrive-bridge). The planner lowers the
pen onto a line only when ready with the tip over the entry, draws on only
while ready with the tip within ``planner.tip_tol_m`` of the target, holds
otherwise, and lifts off the line after ``planner.lift_after_s`` of not being
ready (hhr.drawing.planner); it never assumes the tip is where it was sent.
``"truth"`` is an ORACLE for comparison, never for a robot: the simulator's
``TRUTH_TIP`` (hhr.rigid_body_t) when fresh; the planner then says so on
stderr and in RIG_STATUS (``oracle_truth_tip``), and reports name it. Outputs: ``EE_TARGET`` (hhr.ee_target2_t) on every state message (IMU
rate), ``LINE_PROGRESS`` (hhr.line_progress2_t) on every change, ``RIG_STATUS``
once a second of bus time. All parameters come from config/drawing.toml with
``--set section.key=value`` overrides.
"""
from __future__ import annotations

import math
import sys
import tomllib
from pathlib import Path

import numpy as np

from hhr.rotation import quat_rotate

from hhr import config as hconfig
from hhr import process, scene
from hhr.drawing.config import DEFAULT_CONFIG, DrawingConfig, load_config
from hhr.drawing.planner import Output, Phase, TacticalPlanner, clamp_to_reach
from hhr.drawing.store import LineStore
from hhr.drawing.task import Task


class DrawingNode:
    """The planner's LCM glue, testable without a bus: feed it messages, collect what it publishes."""

    def __init__(self, cfg: DrawingConfig, task: Task, publish, geometry=None):
        self.cfg, self.publish = cfg, publish
        if cfg.reach.tip_source == "model" and geometry is None:
            from hhr import REPO_ROOT
            from hhr.kinematics.five_axis import FiveAxisGeometry
            gp = Path(cfg.reach.geometry)
            geometry = FiveAxisGeometry.from_toml(gp if gp.is_absolute() else REPO_ROOT / gp)
        self.geometry = geometry
        self.joint_tip: tuple[int, np.ndarray] | None = None   # (utime, tip in the body frame) from the newest JOINT_STATE
        from hhr import msgs
        self.msgs = msgs
        self.store = LineStore(task)
        self.planner = TacticalPlanner(self.store, cfg.planner)
        self.offset = np.asarray(cfg.reach.body_to_centre_m, float)
        self.tip_msg = None
        self.last_target: Output | None = None
        self.counters = {"state_in": 0, "tip_in": 0, "ee_out": 0, "progress_out": 0, "state_rejected": 0,
                         "tip_rejected": 0, "held_not_ok": 0, "state_superseded": 0, "joint_in": 0,
                         "joint_rejected": 0, "tip_from_target": 0, "not_ready": 0, "not_ready_no_joints": 0,
                         "not_ready_settling": 0, "lifts_not_ready": 0, "waits_to_lower": 0}
        self.ok_since: int | None = None   # bus utime since which the pose has been STATUS_OK
        if cfg.reach.tip_source == "truth":
            self.counters["oracle_truth_tip"] = 1   # named in RIG_STATUS: this run is not honest
        self.message = ""

    def on_joint_state(self, m) -> None:
        """The robot's own joints -> the tip in the body frame (FK once per JOINT_STATE)."""
        from hhr.kinematics.five_axis import tip_in_body
        if m.n != 5 or len(m.angle) != 5 or not all(math.isfinite(v) for v in m.angle):
            self.counters["joint_rejected"] += 1
            self.message = f"JOINT_STATE: expected 5 finite joints, got n={m.n}"
            return
        try:
            tip = tip_in_body(m.angle, self.geometry)
        except ValueError as e:   # joints the delta cannot be in
            self.counters["joint_rejected"] += 1
            self.message = f"JOINT_STATE: {e}"
            return
        self.counters["joint_in"] += 1
        self.joint_tip = (int(m.utime), tip)

    def on_tip(self, m) -> None:
        if not (m.tracked and all(math.isfinite(v) for v in m.pos)):
            self.counters["tip_rejected"] += 1
            return
        self.counters["tip_in"] += 1
        self.tip_msg = m

    def _bad_state(self, m) -> str:
        if not all(math.isfinite(v) for v in list(m.pos) + list(m.quat)):
            return "state2_t.pos/quat not finite"
        n = math.sqrt(sum(v * v for v in m.quat))
        if abs(n - 1.0) > 1e-3:
            return f"state2_t.quat not unit (norm {n:.4f})"
        return ""

    def on_state(self, m) -> None:
        bad = self._bad_state(m)
        if bad:
            self.counters["state_rejected"] += 1
            self.message = bad
            return
        self.counters["state_in"] += 1
        now_us = int(m.utime)
        st = self.msgs.state2_t
        centre = np.asarray(m.pos, float) + quat_rotate(m.quat, self.offset)
        R = self.cfg.planner.reach_radius_m
        if m.status in (st.STATUS_INITIALISING, st.STATUS_RESET):
            self.ok_since = None      # the filter (re)starts: it has to converge again
        elif m.status == st.STATUS_OK and self.ok_since is None:
            self.ok_since = now_us
        # (a MOCAP_STALE spell is not ready, IK holds then, but the filter kept its estimate: no new settling)
        if m.status in (st.STATUS_INITIALISING, st.STATUS_RESET):
            # no trustworthy pose: hold the last target with the pen up, off the line
            self.counters["held_not_ok"] += 1
            self.planner.lift()
            if self.last_target is not None:
                self._publish_target(now_us, self.last_target.pos, self.last_target.axis, False)
            return
        tip = None
        src, timeout_us = self.cfg.reach.tip_source, self.cfg.reach.tip_timeout_s * 1e6
        if src == "model" and self.joint_tip is not None and abs(now_us - self.joint_tip[0]) <= timeout_us:
            tip = np.asarray(m.pos, float) + quat_rotate(m.quat, self.joint_tip[1])
        elif (src == "truth" and self.tip_msg is not None
                and abs(now_us - self.tip_msg.utime) <= timeout_us):
            tip = np.asarray(self.tip_msg.pos, float)
        ready = (m.status == st.STATUS_OK and self.ok_since is not None
                 and now_us - self.ok_since >= self.cfg.reach.settle_s * 1e6)
        if not ready:
            self.counters["not_ready_settling"] += 1
        if tip is None:
            prev = self.planner.pen if self.last_target is None else self.last_target.pos
            tip = clamp_to_reach(np.asarray(prev, float), centre, R)
            if src == "model":
                # the tip is unknown: selection and pen-up moves go on from the target, nothing is drawn
                self.counters["not_ready_no_joints"] += 1
                ready = False
            else:
                self.counters["tip_from_target"] += 1
        if not ready:
            self.counters["not_ready"] += 1
        lifts = self.planner.n_lifts
        out = self.planner.step(now_us * 1e-6, tip, centre, ready)
        self.counters["lifts_not_ready"] = self.planner.n_lifts
        self.counters["waits_to_lower"] = self.planner.waits_to_lower
        if self.planner.n_lifts != lifts:
            self.message = "not ready while drawing: pen lifted off the line"
        self.last_target = out
        self._publish_target(now_us, out.pos, out.axis, out.tool_on)
        for line, s, e, done in out.events:
            p = self.msgs.line_progress2_t()
            p.utime, p.line_id, p.start_completion, p.end_completion, p.completed = now_us, line, s, e, done
            p.n_lines, p.n_completed = self.store.n, self.store.n_completed
            self.publish(self.cfg.channels.progress, p)
            self.counters["progress_out"] += 1

    def _publish_target(self, now_us, pos, axis, tool_on):
        t = self.msgs.ee_target2_t()
        t.utime = now_us
        t.pos = [float(v) for v in pos]
        t.axis = [float(v) for v in axis]
        t.tool_on = bool(tool_on)
        self.publish(self.cfg.channels.ee_target, t)
        self.counters["ee_out"] += 1

    @property
    def done(self) -> bool:
        return self.planner.phase == Phase.DONE


SCENE_STEP_M = 0.001  # polyline spacing of curved lines in the viewer scene


def viewer_scene(task: Task, cfg: DrawingConfig) -> dict:
    """The task as hhr-viewer's scene (docs/viewer.md): each line a world polyline
    sampled by arc length (so completion fractions map directly), the work plane,
    and the reach the planner assumes (the tool works along body +x)."""
    plane = task.plane
    return {
        "version": scene.SCENE_VERSION,
        "name": task.name or cfg.task.phrase,
        "lines": [{"id": i, "points": plane.to_world(line.sample(0, 1, SCENE_STEP_M)).tolist()}
                  for i, line in enumerate(task.lines)],
        "work_plane": {"origin": plane.origin.tolist(), "x_axis": plane.ex.tolist(), "y_axis": plane.ey.tolist()},
        "robot": {"reach_centre_body": list(cfg.reach.body_to_centre_m),
                  "reach_radius_m": cfg.planner.reach_radius_m, "tool_axis_body": [1.0, 0.0, 0.0]},
    }


def main(argv=None, bus=None) -> int:
    ap = process.parser("hhr-drawing-planner", __doc__, config_default=str(DEFAULT_CONFIG),
                        set_example="planner.mode=user")
    ap.add_argument("--exit-when-done", action="store_true", help="exit 0 once every line is drawn")
    ap.add_argument("--scene-out", metavar="FILE",
                    help="write the task as a viewer scene (docs/viewer.md) to FILE before starting")
    return process.main("hhr-drawing-planner", ap, run, argv, bus)


def run(proc: process.Process, args) -> int:
    try:
        cfg = load_config(args.config, args.set)
        task = cfg.build_task(DEFAULT_CONFIG.parents[1])
        geometry = None
        if cfg.reach.tip_source == "model":
            from hhr.kinematics.five_axis import FiveAxisGeometry
            gp = Path(cfg.reach.geometry)
            gp = gp if gp.is_absolute() else DEFAULT_CONFIG.parents[1] / gp
            try:
                geometry = FiveAxisGeometry.from_toml(gp)
            except (KeyError, TypeError, tomllib.TOMLDecodeError) as e:
                raise ValueError(f"reach.geometry {cfg.reach.geometry!r}: not a five-axis geometry ({e})") from None
        if args.scene_out:
            scene.write(viewer_scene(task, cfg), args.scene_out)
    except (hconfig.ConfigError, ValueError, FileNotFoundError) as e:
        return proc.fail(str(e), process.EXIT_CONFIG_ERROR)
    except OSError as e:
        return proc.fail(f"cannot write the scene: {e}", process.EXIT_CONFIG_ERROR)
    from hhr import msgs
    bus = proc.open_bus(args.lcm_url)
    status = proc.status(bus, channel=cfg.channels.status)
    node = DrawingNode(cfg, task, bus.publish, geometry)
    now = {"us": 0}
    # keep only the newest state: a planner that fell behind (a loaded machine, a simulator
    # faster than real time) answers where the robot is now instead of working through a
    # queue of states that are history; with no backlog every state is stepped as it comes
    pending = process.Newest(msgs.state2_t, node.counters, "state_superseded")

    def on_state(m):
        if node._bad_state(m):
            node.on_state(m)          # rejected and counted at once, never stepped
            return
        pending.put(m)

    def act():
        m = pending.take()
        if m is None:
            return
        node.on_state(m)
        now["us"] = int(m.utime)
        for k, v in node.counters.items():
            status.counters[k] = v
        status.counters["lines_completed"] = node.store.n_completed
        status.message = node.message
        status.maybe_publish(now["us"])

    bus.subscribe(cfg.channels.state, msgs.state2_t, on_state)
    if cfg.reach.tip_source == "model":
        bus.subscribe(cfg.channels.joint_state, msgs.joint_state2_t, node.on_joint_state)
    elif cfg.reach.tip_source == "truth":
        proc.say(f"ORACLE: the pen tip is the simulator's {cfg.channels.tip} "
                 f"(reach.tip_source = \"truth\"), which no robot has; for comparison only")
        bus.subscribe(cfg.channels.tip, msgs.rigid_body_t, node.on_tip)
    proc.say(f"{task.name!r}: {len(task.lines)} lines, {task.total_length:.3f} m, "
             f"mode {cfg.planner.mode}, tip {cfg.reach.tip_source}, "
             f"lower bound {task.lower_bound_s(cfg.planner.draw_speed_mps):.1f} s")
    # a bug in a handler: said, then exit 1 (a planner that cannot plan must not look alive)
    rc = proc.run(bus, status, after_drain=act, errors="exit",
                  until=lambda: args.exit_when_done and node.done)
    if rc == 0 and args.exit_when_done and node.done:
        status.publish(now["us"])
    return rc

if __name__ == "__main__":
    sys.exit(main())
