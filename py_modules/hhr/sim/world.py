"""The simulated world as a pure, seeded, deterministic model.

One ``World.step()`` advances one IMU tick (1 ms by default) and returns the
messages due on the bus at that moment, as ``(channel, message)`` pairs:

* the **hand** moves the robot body toward a desired pose: a path (``wander``,
  ``sweep``, ``hold``, ``waypoints``, or ``steer`` toward where a planner wants
  the tool) plus the human error of thesis ch. 5 (a slowly wandering position
  and orientation deviation, speed variation around the requested speed, and
  8-12 Hz tremor). The body is driven by a second-order (PD) "arm" so its
  acceleration and angular rate are exactly what the IMU integrates;
* the body's **IMU**: specific force and angular rate in the body frame with
  white noise and random-walk biases (``IMU``);
* the **mocap**: the marker constellation's pose at 100 Hz, delivered late
  (13 ms, with optional jitter) with noise and dropouts (``MOCAP_ROBOT``);
* the **robot**: joints following ``JOINT_CMD`` under rate and range limits,
  or the single-axis gantry following ``GANTRY_CMD`` and its valve following
  ``VALVE_SCHEDULE`` (``JOINT_STATE``, ``TRUTH_TIP``, ``TRUTH_VALVE``), and
  the valve as the robot's firmware reports it (``VALVE_STATE``: each
  transition stamped with the time the device switched, the bus time a bridge
  maps the device clock to, arriving ``valve_report_latency_ms`` later (the
  serial frame and the bridge), plus the 10 Hz state refresh; what a
  controller may read, where ``TRUTH_VALVE`` is the valve as it is, for scoring);
* ground truth: ``TRUTH_ROBOT`` (``state2_t``) at ``truth_rate_hz``.

Frames: world = mocap frame, z up. Body = the IMU frame, x forward, z up.
The mocap reports the marker frame ``T_world_marker = T_world_body @ T_body_marker``.
"""
from __future__ import annotations

import dataclasses
import heapq
import math
from dataclasses import field
from typing import Protocol

import numpy as np

from hhr.config import ConfigError
from hhr import rotation as rot
from hhr.sim.person import UserControl, UserPlan

GRAVITY = 9.81  # m/s^2; world gravity is (0, 0, -GRAVITY)
DEVIATION_SMOOTH_S = 0.15  # s: the human deviation's smoothing, well below its 1.5 s correlation time

Vec3 = tuple[float, float, float]


class Actuators(Protocol):
    """The robot's actuators as real devices (``hhr.sim.devices.Devices``): ``actuate(world)`` sets the
    world's joints, joint_vel and (single-axis) valve_open from what the simulated devices did."""

    def actuate(self, world: World) -> None: ...


def _vec3(xs) -> Vec3:
    """Three values as a Vec3 (a config list, or a generator over the three axes)."""
    x, y, z = xs
    return (x, y, z)


@dataclasses.dataclass
class HumanError:
    """The person's error model, thesis ch. 5 (defaults: the measured deviations)."""
    pos_dev_m: float = 0.063      # RMS of the 3-D position deviation from the requested path
    pos_dev_tau_s: float = 1.5    # correlation time of that deviation
    rot_dev_rad: float = 0.18     # RMS of the orientation deviation
    rot_dev_tau_s: float = 1.5
    speed_var: float = 0.15       # relative std of the speed around the requested speed
    speed_tau_s: float = 1.0
    tremor_amp_m: float = 0.0003  # physiological tremor amplitude (position)
    tremor_rot_rad: float = 0.002 # tremor amplitude (orientation)
    tremor_hz: tuple[float, float] = (8.0, 12.0)

    def validate(self):
        for k in ("pos_dev_m", "rot_dev_rad", "speed_var", "tremor_amp_m", "tremor_rot_rad"):
            if getattr(self, k) < 0:
                raise ValueError(f"{k} must be >= 0")
        for k in ("pos_dev_tau_s", "rot_dev_tau_s", "speed_tau_s"):
            if getattr(self, k) <= 0:
                raise ValueError(f"{k} must be > 0")
        if not 0 < self.tremor_hz[0] <= self.tremor_hz[1]:
            raise ValueError("tremor_hz must be [low, high] with 0 < low <= high")


@dataclasses.dataclass
class HandConfig:
    path: str = "wander"                    # wander | sweep | hold | waypoints | steer | user
    centre: Vec3 = (0.0, 0.0, 1.0)          # m, world: where the hand holds the body
    attitude_rpy: Vec3 = (0.0, 0.0, 0.0)    # rad: roll, pitch, yaw of the body at rest
    speed_mps: float = 0.2                  # requested speed along sweep / waypoint paths
    wander_amp_m: Vec3 = (0.12, 0.10, 0.06)
    wander_period_s: Vec3 = (3.7, 5.3, 4.1)
    wander_rot_amp_rad: Vec3 = (0.15, 0.15, 0.25)
    wander_rot_period_s: Vec3 = (4.7, 3.9, 6.1)
    sweep_from: Vec3 = (0.0, -0.3, 1.0)     # m, world: sweep end points (back and forth)
    sweep_to: Vec3 = (0.0, 0.3, 1.0)
    waypoints: list[list[float]] = field(default_factory=list)  # [[t_s, x, y, z], ...] ascending t
    steer_offset: Vec3 = (0.16, 0.0, 0.0)   # m, body: the point the hand brings to the planner's target
    steer_tau_s: float = 0.4                # how quickly the person follows the target (steer) or their goal (user)
    user: UserPlan = field(default_factory=UserPlan)  # path = "user": the person's own tactical plan (person.py)
    bandwidth_hz: float = 2.5               # the arm's tracking bandwidth
    damping: float = 0.9
    error: HumanError = field(default_factory=HumanError)

    def validate(self):
        if self.path not in ("wander", "sweep", "hold", "waypoints", "steer", "user"):
            raise ValueError(f"path {self.path!r}: expected wander, sweep, hold, waypoints, steer or user")
        if self.path == "waypoints":
            if len(self.waypoints) < 2 or any(len(w) != 4 for w in self.waypoints):
                raise ValueError("waypoints: need at least two [t_s, x, y, z] entries")
            ts = [w[0] for w in self.waypoints]
            if any(b <= a for a, b in zip(ts, ts[1:])):
                raise ValueError("waypoints: times must increase")
        if self.speed_mps < 0 or self.bandwidth_hz <= 0 or self.damping <= 0 or self.steer_tau_s <= 0:
            raise ValueError("speed_mps must be >= 0; bandwidth_hz, damping, steer_tau_s > 0")
        if any(p <= 0 for p in self.wander_period_s + self.wander_rot_period_s):
            raise ValueError("wander periods must be > 0")


@dataclasses.dataclass
class ImuConfig:
    rate_hz: float = 1000.0
    accel_noise: float = 0.02             # m/s^2 per sample (white, each axis)
    gyro_noise: float = 0.002             # rad/s per sample
    accel_bias_init: Vec3 = (0.05, -0.03, 0.04)    # m/s^2
    gyro_bias_init: Vec3 = (0.002, -0.001, 0.0015)  # rad/s
    accel_bias_walk: float = 1e-4         # m/s^2 per sqrt(s): slow drift
    gyro_bias_walk: float = 1e-5          # rad/s per sqrt(s)

    def validate(self):
        if not 50 <= self.rate_hz <= 10000:
            raise ValueError("rate_hz must be within 50..10000")
        if min(self.accel_noise, self.gyro_noise, self.accel_bias_walk, self.gyro_bias_walk) < 0:
            raise ValueError("noise and walk terms must be >= 0")


@dataclasses.dataclass
class MocapConfig:
    body: str = "ROBOT"
    rate_hz: float = 100.0
    latency_ms: float = 13.0              # capture -> on the bus
    jitter_ms: float = 0.0                # extra latency, uniform in [0, jitter_ms]
    phase_ms: float = 0.0                 # capture instants offset from the IMU ticks
    pos_noise_m: float = 0.0002
    rot_noise_rad: float = 0.001
    marker_offset_m: Vec3 = (0.03, 0.02, 0.06)   # marker frame origin in the body frame
    marker_rpy: Vec3 = (0.0, 0.0, 0.3)           # marker frame orientation in the body frame
    dropout_rate_hz: float = 0.0          # dropouts started per second
    dropout_mean_s: float = 0.2

    def validate(self):
        if not 1 <= self.rate_hz <= 1000:
            raise ValueError("rate_hz must be within 1..1000")
        if self.latency_ms < 0 or self.jitter_ms < 0 or self.dropout_rate_hz < 0 or self.dropout_mean_s <= 0:
            raise ValueError("latency_ms, jitter_ms, dropout_rate_hz must be >= 0, dropout_mean_s > 0")


@dataclasses.dataclass
class RobotConfig:
    kind: str = "none"                    # none | single_axis | five_axis
    joint_rate_hz: float = 200.0          # JOINT_STATE / TRUTH_TIP rate
    # five-axis: joint ranges and rate limits (alpha1..3, pitch, yaw)
    joint_min: list[float] = field(default_factory=lambda: [-0.0698, -0.0698, -0.0698, -0.2618, -1.0472])
    joint_max: list[float] = field(default_factory=lambda: [1.5708, 1.5708, 1.5708, 0.6109, 1.0472])
    joint_rate_max: list[float] = field(default_factory=lambda: [30.0, 30.0, 30.0, 8.0, 8.0])  # rad/s
    joint_init: list[float] = field(default_factory=lambda: [0.5, 0.5, 0.5, 0.0, 0.0])
    # single-axis gantry
    stroke_m: float = 0.15
    gantry_vmax: float = 0.5              # m/s
    gantry_amax: float = 5.0              # m/s^2
    nozzle_offset_m: Vec3 = (0.10, 0.0, 0.0)  # nozzle at gantry centre, body frame
    gantry_axis: Vec3 = (0.0, 1.0, 0.0)       # gantry direction, body frame
    trigger: list[list[float]] = field(default_factory=list)  # [[t_on_s, t_off_s], ...] trigger held
    geometry: str = "config/robots/five_axis.toml"  # five-axis: the robot's geometry, for the true tip pose
    # single-axis: the firmware's valve reports (VALVE_STATE) reach the bus this much
    # after the switch: a ~20-byte actuation frame at 115200 baud (1.7 ms) plus the bridge
    valve_report_latency_ms: float = 2.0
    valve_report_jitter_ms: float = 1.0   # extra, uniform in [0, jitter]

    def validate(self):
        if self.kind not in ("none", "single_axis", "five_axis"):
            raise ValueError(f"kind {self.kind!r}: expected none, single_axis or five_axis")
        if self.kind == "five_axis":
            n = len(self.joint_init)
            if not (len(self.joint_min) == len(self.joint_max) == len(self.joint_rate_max) == n == 5):
                raise ValueError("five_axis needs 5 values in joint_min, joint_max, joint_rate_max, joint_init")
            if any(lo >= hi for lo, hi in zip(self.joint_min, self.joint_max)):
                raise ValueError("joint_min must be below joint_max")
        if self.stroke_m <= 0 or self.gantry_vmax <= 0 or self.gantry_amax <= 0:
            raise ValueError("stroke_m, gantry_vmax, gantry_amax must be > 0")
        if self.valve_report_latency_ms < 0 or self.valve_report_jitter_ms < 0:
            raise ValueError("valve_report_latency_ms and valve_report_jitter_ms must be >= 0")
        if any(len(t) != 2 or t[1] <= t[0] for t in self.trigger):
            raise ValueError("trigger: entries are [t_on_s, t_off_s] with t_off > t_on")


@dataclasses.dataclass
class SimConfig:
    seed: int = 1
    start_utime: int = 1_000_000_000      # bus time of the first sample, us (deterministic, not the wall clock)
    truth_rate_hz: float = 100.0          # TRUTH_ROBOT rate (1 kHz doubles the bus load for little gain)
    hand: HandConfig = field(default_factory=HandConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)

    def validate(self):
        if self.truth_rate_hz <= 0 or self.truth_rate_hz > self.imu.rate_hz:
            raise ValueError("truth_rate_hz must be within (0, imu.rate_hz]")
        if self.start_utime <= 0:
            raise ValueError("start_utime must be > 0")


def _every(rate_hz: float, tick_hz: float, what: str) -> int:
    k = round(tick_hz / rate_hz)
    if k < 1 or abs(tick_hz / k - rate_hz) > 1e-6 * rate_hz:
        raise ConfigError(f"{what} rate {rate_hz} Hz must divide the IMU rate {tick_hz} Hz")
    return k


class _OU:
    """Ornstein-Uhlenbeck process per axis with stationary std ``sigma``."""

    def __init__(self, rng, n, sigma, tau, dt):
        self.a = math.exp(-dt / tau)
        self.b = sigma * math.sqrt(1 - self.a * self.a)
        self.rng = rng
        self.x = [float(v) for v in rng.normal(0, sigma, n)] if sigma > 0 else [0.0] * n

    def step(self):
        if self.b == 0:
            return self.x
        w = self.rng.standard_normal(len(self.x))
        self.x = [self.a * x + self.b * float(n) for x, n in zip(self.x, w)]
        return self.x


def _five_axis_tip_fk(geometry_path: str):
    """joints -> (tip position, tool quaternion) in the body frame, from the robot's
    geometry file, with hhr.kinematics' independent forward model (not the IK's
    code, so the simulated truth checks the IK rather than agreeing with it).
    The tool quaternion maps the tool frame (+z = pen axis) to the body frame."""
    from pathlib import Path

    from hhr import REPO_ROOT
    from hhr.kinematics.five_axis import FiveAxisGeometry, five_axis_forward
    path = Path(geometry_path)
    if not path.is_absolute():
        path = REPO_ROOT / path
    try:
        g = FiveAxisGeometry.from_toml(path)
    except (OSError, KeyError, ValueError) as e:
        raise ConfigError(f"robot.geometry {geometry_path!r}: {e}") from None
    R_bd, t_bd = g.T_body_delta[:3, :3], g.T_body_delta[:3, 3]

    def fk(joints):
        j = [float(x) for x in joints]
        tip_d, _ = five_axis_forward(j, g)
        cp, sp, cy, sy = math.cos(j[3]), math.sin(j[3]), math.cos(j[4]), math.sin(j[4])
        R_tool = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]) @ np.array([[1, 0, 0], [0, cy, sy], [0, -sy, cy]])
        return tuple(R_bd @ tip_d + t_bd), rot.quat_from_matrix(R_bd @ R_tool)
    return fk


class World:
    """The whole simulated world; ``step()`` per IMU tick."""

    def __init__(self, cfg: SimConfig):
        from hhr import msgs
        self.msgs = msgs
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        self.dt = 1.0 / cfg.imu.rate_hz
        self.dt_us = round(1e6 / cfg.imu.rate_hz)
        self.tick = 0
        self.t = 0.0
        self.utime = cfg.start_utime
        h = cfg.hand
        e = h.error
        self.truth_every = _every(cfg.truth_rate_hz, cfg.imu.rate_hz, "truth")
        self.mocap_every = _every(cfg.mocap.rate_hz, cfg.imu.rate_hz, "mocap")
        self.joint_every = _every(cfg.robot.joint_rate_hz, cfg.imu.rate_hz, "robot joint")
        # hand state: the body pose and its derivatives
        self.q_rest = rot.quat_from_euler_zyx(h.attitude_rpy[2], h.attitude_rpy[1], h.attitude_rpy[0])
        self.s = 0.0                          # path parameter: time along the path at the requested speed
        self.pos_dev = _OU(self.rng, 3, e.pos_dev_m / math.sqrt(3), e.pos_dev_tau_s, self.dt)
        self.rot_dev = _OU(self.rng, 3, e.rot_dev_rad / math.sqrt(3), e.rot_dev_tau_s, self.dt)
        self.speed_dev = _OU(self.rng, 1, e.speed_var, e.speed_tau_s, self.dt)
        # The deviations drive the arm through a low-pass: a person's drift is
        # smooth, and an unfiltered random walk would put broadband noise into
        # the accelerometer above the tremor band.
        self.dev_alpha = self.dt / DEVIATION_SMOOTH_S
        self.pos_dev_smooth = list(self.pos_dev.x)
        self.rot_dev_smooth = list(self.rot_dev.x)
        self.tremor = [(float(self.rng.uniform(*e.tremor_hz)), float(self.rng.uniform(0, 2 * math.pi)))
                       for _ in range(6)]
        self.phases = [float(v) for v in self.rng.uniform(0, 2 * math.pi, 6)]
        self.steer_goal: Vec3 | None = None
        self.steer_pos: Vec3 | None = None
        # user control: the person's own plan over the design (no draws from self.rng:
        # every other path's world stays the same sample for sample)
        self.person = UserControl(h.user) if h.path == "user" else None
        d0 = self._desired_pos()
        self.pos = tuple(a + b for a, b in zip(d0, self.pos_dev.x))
        self.vel = (0.0, 0.0, 0.0)
        self.quat = rot.qmul(self._desired_quat(), rot.qexp(self.rot_dev.x))
        self.omega = (0.0, 0.0, 0.0)
        self.acc_world = (0.0, 0.0, 0.0)
        # IMU
        self.accel_bias = list(cfg.imu.accel_bias_init)
        self.gyro_bias = list(cfg.imu.gyro_bias_init)
        self.imu_seq = 0
        # mocap
        m = cfg.mocap
        self.T_body_marker = (m.marker_offset_m, rot.quat_from_euler_zyx(m.marker_rpy[2], m.marker_rpy[1], m.marker_rpy[0]))
        self.mocap_queue: list = []          # heap of (recv_utime, seq, msg)
        self.mocap_frame = 0
        self.dropout_until = -1.0
        self.last_marker_pose = None
        self.prev_pose = (self.pos, self.quat)
        # robot
        r = cfg.robot
        self.joints = list(r.joint_init) if r.kind == "five_axis" else [0.0]
        self.joint_vel = [0.0] * len(self.joints)
        self.joint_goal = list(self.joints)
        self.gantry_goal = (0.0, None)         # (pos_m, arrive_utime)
        self.valve_open = False
        self.valve_events: list[tuple[int, bool]] = []
        self.valve_reports: list = []          # heap of (bus arrival utime, seq, VALVE_STATE message)
        self.valve_report_seq = 0
        self.report_rng = np.random.default_rng([cfg.seed, 1])  # own stream: the world stays as it was
        self.trigger_pressed = False
        self.counters = {"imu": 0, "mocap": 0, "mocap_dropped": 0, "joint_cmd": 0, "bad_joint_cmd": 0,
                         "gantry_cmd": 0, "valve_schedule": 0, "ee_target": 0}
        if self.person is not None:
            self.counters.update(line_progress=0, bad_line_progress=0)
            # the person starts with the robot where the config holds it: the reach point there
            self.steer_pos = tuple(c + o for c, o in zip(h.centre, rot.qrotate(self.q_rest, h.steer_offset)))
        self.tip_fk = _five_axis_tip_fk(r.geometry) if r.kind == "five_axis" else None
        # The robot's actuators as real devices (hhr.sim.devices): when set, an object whose
        # actuate(world) sets self.joints, self.joint_vel and (single-axis) self.valve_open from what
        # the simulated devices did, instead of following the commands heard on the bus.
        self.devices: Actuators | None = None

    # -- inputs -------------------------------------------------------------
    def on_joint_cmd(self, m):
        r = self.cfg.robot
        if r.kind != "five_axis":
            return
        ok = m.n == len(self.joints) and all(math.isfinite(a) for a in m.angle)
        if not ok:
            self.counters["bad_joint_cmd"] += 1
            return
        self.counters["joint_cmd"] += 1
        self.joint_goal = [min(max(a, lo), hi) for a, lo, hi in zip(m.angle, r.joint_min, r.joint_max)]

    def on_gantry_cmd(self, m):
        if self.cfg.robot.kind != "single_axis" or not math.isfinite(m.pos_m):
            return
        half = self.cfg.robot.stroke_m / 2
        self.counters["gantry_cmd"] += 1
        self.gantry_goal = (min(max(m.pos_m, -half), half), m.arrive_utime)

    def on_valve_schedule(self, m):
        if self.cfg.robot.kind != "single_axis":
            return
        self.counters["valve_schedule"] += 1
        keep = [(t, s) for (t, s) in self.valve_events if t <= m.utime]
        new = [(t, True) for t in m.on_utime] + [(t, False) for t in m.off_utime]
        self.valve_events = sorted(keep + new)

    def on_ee_target(self, m):
        if all(math.isfinite(v) for v in m.pos):
            self.counters["ee_target"] += 1
            self.steer_goal = tuple(m.pos)

    def on_line_progress(self, m):
        """LINE_PROGRESS: what the user-control person sees drawn (ignored by every other hand)."""
        if self.person is None:
            return
        self.counters["line_progress"] += 1
        if not self.person.on_line_progress(m):
            self.counters["bad_line_progress"] += 1

    # -- the hand -------------------------------------------------------------
    def _desired_pos(self) -> Vec3:
        h = self.cfg.hand
        s = self.s
        if h.path == "wander":
            return _vec3(c + a * math.sin(2 * math.pi * s / p + ph)
                         for c, a, p, ph in zip(h.centre, h.wander_amp_m, h.wander_period_s, self.phases[:3]))
        if h.path == "sweep":
            a, b = h.sweep_from, h.sweep_to
            length = math.dist(a, b)
            if length == 0 or h.speed_mps == 0:
                return _vec3(a)
            u = (s * h.speed_mps / length) % 2.0
            u = u if u <= 1 else 2 - u
            return _vec3(x + u * (y - x) for x, y in zip(a, b))
        if h.path == "waypoints":
            w = h.waypoints
            if s <= w[0][0]:
                return _vec3(w[0][1:])
            for w0, w1 in zip(w, w[1:]):
                if s <= w1[0]:
                    u = (s - w0[0]) / (w1[0] - w0[0])
                    return _vec3(a + u * (b - a) for a, b in zip(w0[1:], w1[1:]))
            return _vec3(w[-1][1:])
        if h.path in ("steer", "user"):
            if self.steer_pos is None:
                return _vec3(h.centre)
            off = rot.qrotate(self.quat, h.steer_offset)
            return _vec3(p - o for p, o in zip(self.steer_pos, off))
        return _vec3(h.centre)

    def _step_user(self):
        """User control: the person brings the reach point to the goal of their own plan,
        at most ``user.max_speed_mps``, with the lag ``steer_tau_s``; the planner's
        target (EE_TARGET) only pulls by ``user.pen_weight``."""
        h = self.cfg.hand
        off = rot.qrotate(self.quat, h.steer_offset)
        reach_pt = tuple(p + o for p, o in zip(self.pos, off))
        if self.steer_pos is None:
            self.steer_pos = reach_pt
        goal = self.person.goal(self.t, self.steer_pos, self.steer_goal)
        k = self.dt / h.steer_tau_s
        step = [k * (g - p) for p, g in zip(self.steer_pos, goal)]
        n = math.sqrt(sum(x * x for x in step))
        vmax = h.user.max_speed_mps * self.dt
        if n > vmax:
            step = [x * vmax / n for x in step]
        self.steer_pos = tuple(p + x for p, x in zip(self.steer_pos, step))

    def _desired_quat(self):
        h = self.cfg.hand
        if h.path == "wander":
            v = tuple(a * math.sin(2 * math.pi * self.s / p + ph) for a, p, ph in
                      zip(h.wander_rot_amp_rad, h.wander_rot_period_s, self.phases[3:]))
            return rot.qmul(self.q_rest, rot.qexp(v))
        return self.q_rest

    def _step_hand(self):
        h = self.cfg.hand
        e = h.error
        dt = self.dt
        speed = max(0.0, 1.0 + self.speed_dev.step()[0])
        s_prev = self.s
        d_prev = self._desired_pos()
        self.s += speed * dt
        if h.path == "steer" and self.steer_goal is not None:
            if self.steer_pos is None:
                self.steer_pos = self.steer_goal
            k = dt / h.steer_tau_s
            self.steer_pos = tuple(p + k * (g - p) for p, g in zip(self.steer_pos, self.steer_goal))
        elif h.path == "user":
            self._step_user()
        d = self._desired_pos()
        d_vel = tuple((b - a) / dt for a, b in zip(d_prev, d)) if self.s != s_prev else (0.0, 0.0, 0.0)
        k = self.dev_alpha
        dev = self.pos_dev_smooth = [s + k * (x - s) for s, x in zip(self.pos_dev_smooth, self.pos_dev.step())]
        w = 2 * math.pi * h.bandwidth_hz
        kp, kd = w * w, 2 * h.damping * w
        t = self.t
        trem = [e.tremor_amp_m * (2 * math.pi * f) ** 2 * -math.sin(2 * math.pi * f * t + ph)
                for f, ph in self.tremor[:3]]
        acc = tuple(kp * (di + de - p) + kd * (dv - v) + tr
                    for di, de, p, dv, v, tr in zip(d, dev, self.pos, d_vel, self.vel, trem))
        # orientation: PD on the rotation error, in the body frame
        self.rot_dev_smooth = [s + k * (x - s) for s, x in zip(self.rot_dev_smooth, self.rot_dev.step())]
        q_goal = rot.qmul(self._desired_quat(), rot.qexp(self.rot_dev_smooth))
        err = rot.qlog(rot.qmul(rot.qconj(self.quat), q_goal))
        trem_r = [e.tremor_rot_rad * (2 * math.pi * f) ** 2 * -math.sin(2 * math.pi * f * t + ph)
                  for f, ph in self.tremor[3:]]
        alpha = tuple(kp * er - kd * om + tr for er, om, tr in zip(err, self.omega, trem_r))
        # integrate exactly what the IMU will report for this tick
        self.acc_world = acc
        self.vel = tuple(v + a * dt for v, a in zip(self.vel, acc))
        self.pos = tuple(p + v * dt for p, v in zip(self.pos, self.vel))
        self.omega = tuple(o + a * dt for o, a in zip(self.omega, alpha))
        self.quat = rot.qnormalize(rot.qmul(self.quat, rot.qexp(tuple(o * dt for o in self.omega))))

    # -- sensors ----------------------------------------------------------------
    def _imu_msg(self, acc_world, quat, omega):
        c = self.cfg.imu
        n = self.rng.standard_normal(6)
        sqdt = math.sqrt(self.dt)
        wa = self.rng.standard_normal(6)
        for i in range(3):
            self.accel_bias[i] += c.accel_bias_walk * sqdt * float(wa[i])
            self.gyro_bias[i] += c.gyro_bias_walk * sqdt * float(wa[3 + i])
        f_world = (acc_world[0], acc_world[1], acc_world[2] + GRAVITY)
        f_body = rot.qrotate_inv(quat, f_world)
        m = self.msgs.imu_t()
        m.utime = self.utime
        m.accel = [f + b + c.accel_noise * float(x) for f, b, x in zip(f_body, self.accel_bias, n[:3])]
        m.gyro = [o + b + c.gyro_noise * float(x) for o, b, x in zip(omega, self.gyro_bias, n[3:])]
        m.seq = self.imu_seq
        self.imu_seq += 1
        self.counters["imu"] += 1
        return m

    def _marker_pose(self, pos, quat):
        off, q_bm = self.T_body_marker
        p = tuple(a + b for a, b in zip(pos, rot.qrotate(quat, off)))
        return p, rot.qmul(quat, q_bm)

    def _capture_mocap(self, capture_utime, pos, quat):
        c = self.cfg.mocap
        self.mocap_frame += 1
        t = (capture_utime - self.cfg.start_utime) * 1e-6
        if c.dropout_rate_hz > 0 and t >= self.dropout_until:
            if self.rng.random() < c.dropout_rate_hz / c.rate_hz:
                self.dropout_until = t + float(self.rng.exponential(c.dropout_mean_s))
        tracked = t >= self.dropout_until
        m = self.msgs.rigid_body_t()
        m.utime = capture_utime
        lat = c.latency_ms + (float(self.rng.uniform(0, c.jitter_ms)) if c.jitter_ms > 0 else 0.0)
        m.utime_recv = capture_utime + round(lat * 1000)
        m.body = c.body
        m.frame = self.mocap_frame
        if tracked:
            p, q = self._marker_pose(pos, quat)
            n = self.rng.standard_normal(6)
            m.pos = [a + c.pos_noise_m * float(x) for a, x in zip(p, n[:3])]
            q = rot.qmul(q, rot.qexp(tuple(c.rot_noise_rad * float(x) for x in n[3:])))
            m.quat = list(q)
            m.residual_m = c.pos_noise_m
            self.last_marker_pose = (m.pos, m.quat)
        else:
            self.counters["mocap_dropped"] += 1
            lp = self.last_marker_pose or ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
            m.pos, m.quat = list(lp[0]), list(lp[1])
            m.residual_m = 0.0
        m.tracked = tracked
        heapq.heappush(self.mocap_queue, (m.utime_recv, self.mocap_frame, m))

    # -- robot ------------------------------------------------------------------
    def _step_robot(self, out, body_pos, body_quat):
        r = self.cfg.robot
        dt = self.dt
        valve_before = self.valve_open
        if self.devices is not None:
            self.devices.actuate(self)
        elif r.kind == "five_axis":
            for i, (g, vmax) in enumerate(zip(self.joint_goal, r.joint_rate_max)):
                step = max(-vmax * dt, min(vmax * dt, g - self.joints[i]))
                self.joints[i] += step
                self.joint_vel[i] = step / dt
        if r.kind == "single_axis" and self.devices is None:
            goal, arrive = self.gantry_goal
            x, v = self.joints[0], self.joint_vel[0]
            remaining = (arrive - self.utime) * 1e-6 if arrive is not None else 0.0
            v_want = (goal - x) / max(remaining, dt * 20)
            v_want = max(-r.gantry_vmax, min(r.gantry_vmax, v_want))
            # don't overshoot: the speed from which we can still stop at the goal
            v_stop = math.sqrt(2 * r.gantry_amax * abs(goal - x))
            v_want = max(-v_stop, min(v_stop, v_want))
            dv = max(-r.gantry_amax * dt, min(r.gantry_amax * dt, v_want - v))
            v += dv
            half = r.stroke_m / 2
            x = min(max(x + v * dt, -half), half)
            if abs(x) >= half:
                v = 0.0
            self.joints[0], self.joint_vel[0] = x, v
        if r.kind == "single_axis":
            changed = self.valve_open != valve_before
            while self.valve_events and self.valve_events[0][0] <= self.utime:
                _, state = self.valve_events.pop(0)
                changed |= state != self.valve_open
                self.valve_open = state
            tenth = self.tick % round(self.cfg.imu.rate_hz / 10) == 0
            if changed or tenth:
                vm = self.msgs.valve_state2_t()
                vm.utime, vm.open, vm.n_pending = self.utime, self.valve_open, len(self.valve_events)
                out.append(("TRUTH_VALVE", vm))
                # the same event as the device reports it: stamped when it switched, heard later
                rm = self.msgs.valve_state2_t()
                rm.utime, rm.open, rm.n_pending = self.utime, self.valve_open, len(self.valve_events)
                lat = r.valve_report_latency_ms + (float(self.report_rng.uniform(0, r.valve_report_jitter_ms))
                                                   if r.valve_report_jitter_ms > 0 else 0.0)
                self.valve_report_seq += 1
                heapq.heappush(self.valve_reports, (self.utime + round(lat * 1000), self.valve_report_seq, rm))
            while self.valve_reports and self.valve_reports[0][0] <= self.utime:
                out.append(("VALVE_STATE", heapq.heappop(self.valve_reports)[2]))
            t = self.t
            pressed = any(a <= t < b for a, b in r.trigger)
            # on change and at 10 Hz: a process that starts late (a planner still
            # loading its target) learns that the trigger is held
            if pressed != self.trigger_pressed or tenth:
                self.trigger_pressed = pressed
                tm = self.msgs.trigger2_t()
                tm.utime, tm.pressed = self.utime, pressed
                out.append(("TRIGGER", tm))
        if r.kind != "none" and self.tick % self.joint_every == 0:
            js = self.msgs.joint_state2_t()
            js.utime, js.n = self.utime, len(self.joints)
            js.angle, js.vel = list(self.joints), list(self.joint_vel)
            out.append(("JOINT_STATE", js))
            tip = self.tip_pose(body_pos, body_quat)
            if tip is not None:
                tm = self.msgs.rigid_body_t()
                tm.utime = tm.utime_recv = self.utime
                tm.body, tm.tracked, tm.frame = "TIP", True, self.tick // self.joint_every
                tm.pos, tm.quat = list(tip[0]), list(tip[1])
                out.append(("TRUTH_TIP", tm))

    def tip_pose(self, body_pos=None, body_quat=None):
        """The tool tip's true world pose, or None when the robot's FK is not known here."""
        body_pos = self.pos if body_pos is None else body_pos
        body_quat = self.quat if body_quat is None else body_quat
        r = self.cfg.robot
        if r.kind == "single_axis":
            p_body = tuple(o + self.joints[0] * a for o, a in zip(r.nozzle_offset_m, r.gantry_axis))
            q_body = (1.0, 0.0, 0.0, 0.0)
        elif r.kind == "five_axis" and self.tip_fk is not None:
            p_body, q_body = self.tip_fk(self.joints)
        else:
            return None
        p = tuple(a + b for a, b in zip(body_pos, rot.qrotate(body_quat, p_body)))
        return p, rot.qmul(body_quat, q_body)

    def truth_state(self):
        m = self.msgs.state2_t()
        m.utime = self.utime
        m.pos, m.vel, m.quat = list(self.pos), list(self.vel), list(self.quat)
        m.ang_vel = list(self.omega)
        m.accel_bias, m.gyro_bias = list(self.accel_bias), list(self.gyro_bias)
        m.pos_std = [0.0] * 3
        m.rot_std = [0.0] * 3
        m.status = m.STATUS_OK
        return m

    # -- one tick -----------------------------------------------------------------
    def step(self) -> list[tuple[str, object]]:
        """Advance one IMU tick; return the messages due now, in publish order.

        Everything published at tick k describes the instant t_k; the IMU sample
        carries the acceleration and rate that move the body over [t_k, t_k+1).
        """
        out: list[tuple[str, object]] = []
        pos_k, vel_k, quat_k = self.pos, self.vel, self.quat
        self._step_hand()
        out.append(("IMU", self._imu_msg(self.acc_world, quat_k, self.omega)))
        if self.tick % self.truth_every == 0:
            st = self.truth_state()
            st.pos, st.vel, st.quat = list(pos_k), list(vel_k), list(quat_k)
            out.append(("TRUTH_ROBOT", st))
        c = self.cfg.mocap
        phase_us = round(c.phase_ms * 1000)
        if self.tick % self.mocap_every == 0:
            if phase_us == 0:
                self._capture_mocap(self.utime, pos_k, quat_k)
            else:
                # the capture falls between this tick and the next: interpolate the pose
                u = (phase_us % self.dt_us) / self.dt_us
                p = tuple(a + u * (b - a) for a, b in zip(pos_k, self.pos))
                self._capture_mocap(self.utime + phase_us, p, rot.qslerp(quat_k, self.quat, u))
        while self.mocap_queue and self.mocap_queue[0][0] <= self.utime:
            _, _, m = heapq.heappop(self.mocap_queue)
            self.counters["mocap"] += 1
            out.append(("MOCAP_" + c.body, m))
        self._step_robot(out, pos_k, quat_k)
        self.tick += 1
        self.t = self.tick * self.dt
        self.utime = self.cfg.start_utime + self.tick * self.dt_us
        return out
