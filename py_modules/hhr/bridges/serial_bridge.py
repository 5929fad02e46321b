"""hhr-serial-bridge: the LCM bus <-> the single-axis, inkjet or five-axis-servo firmware over serial.

To the robot: GANTRY_CMD and VALVE_SCHEDULE (for the inkjet, turned into
nozzle masks: nozzles.py), with bus times mapped onto the device clock.
From the robot: TRIGGER, JOINT_STATE, IMU and VALVE_STATE (the valve's or
nozzle mask's transitions as the firmware reports them in its actuation
frames, stamped with the device time of the switch) with device times mapped
onto bus time. For the five-axis robot's pitch/yaw servos (``--robot servos``):
JOINT_CMD's two wrist angles to the servos, their commanded angles back on
JOINT_STATE_WRIST. Clock sync by PING/PONG (clock_sync.py); keepalives only while the
planner's commands are fresh, so the firmware's 200 ms watchdog sees a planner
that stopped, not just a bridge that is alive. Survives unplug/replug
(reconnect, resync, re-home when the device lost its position) and reports
link health in RIG_STATUS. As a hardware driver it takes "now" from the host
clock (bus time on hardware rigs).
"""
from __future__ import annotations

import math
import select
import sys
import time
from dataclasses import dataclass, field

from hhr import config as cfgmod
from hhr.bridges.codecs import nozzles
from hhr.bridges.codecs import protocol as p
from hhr.bridges.codecs.clock_sync import ClockSync
from hhr.bridges.serial_link import SerialLink

ROBOTS = ("single_axis", "inkjet", "servos")


@dataclass
class Channels:
    gantry_cmd: str = "GANTRY_CMD"
    valve_schedule: str = "VALVE_SCHEDULE"
    trigger: str = "TRIGGER"
    joint_state: str = "JOINT_STATE"
    imu: str = "IMU"
    valve_state: str = "VALVE_STATE"          # the firmware's actuation reports (the paint model's valve)
    status: str = "RIG_STATUS"
    joint_cmd: str = "JOINT_CMD"              # servos: the five-axis IK's output
    servo_state: str = "JOINT_STATE_WRIST"    # servos: the commanded pitch/yaw as joint_state2_t


@dataclass
class SerialBridgeConfig:
    robot: str = "single_axis"
    port: str = ""
    baud: int = 115200             # the LPC1768 HAL's UART rate (ignored by a pty)
    ping_hz: float = 10.0          # clock-sync exchanges; 64 of them span 6 s for the drift fit
    keepalive_hz: float = 20.0     # 4 per watchdog period: one lost frame never trips it
    input_timeout_s: float = 0.25  # keepalives stop this long after the last command (10 Hz planner: 2.5 periods)
    reconnect_poll_s: float = 0.002  # how often to look for the device node while unplugged
    auto_home: bool = True         # home when the device reports it has not (boot, replug)
    home_speed_m_s: float = 0.0    # 0: the firmware's default
    travel_m: float = 0.2          # reject commands outside +-travel_m / 2 here, with a message
    inkjet_width_m: float = 0.5e-3  # inkjet: spray width, the nozzles within half of it fire
    servo_joints: list[int] = field(default_factory=lambda: [3, 4])  # servos: pitch, yaw in joint_cmd2_t.angle
    servo_command_hz: float = 100.0  # servos: JOINT_CMD comes at IMU rate; hobby servos take 50 Hz
    realtime_priority: int = 0     # > 0: run as SCHED_FIFO at this priority (1-99); a hardware driver on a shared host
    process: str = "serial-bridge"
    channels: Channels = field(default_factory=Channels)

    def validate(self):
        if self.robot not in ROBOTS:
            raise ValueError(f"robot: must be one of {', '.join(ROBOTS)}, got {self.robot!r}")
        for name in ("ping_hz", "keepalive_hz", "input_timeout_s", "reconnect_poll_s", "travel_m", "inkjet_width_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}: must be > 0")
        if not 0 <= self.realtime_priority <= 99:
            raise ValueError(f"realtime_priority: 0 (off) or 1-99, got {self.realtime_priority}")
        if len(self.servo_joints) != 2 or min(self.servo_joints) < 0:
            raise ValueError(f"servo_joints: expected two joint indices, got {self.servo_joints}")
        if self.keepalive_hz * p.WATCHDOG_MS * 1e-3 < 2:
            raise ValueError(f"keepalive_hz: {self.keepalive_hz} gives under 2 keepalives per "
                             f"{p.WATCHDOG_MS} ms watchdog period")


def now_us() -> int:
    return time.time_ns() // 1000


class Bridge:
    """The translation between bus messages and firmware frames; the loop is in ``run``."""

    def __init__(self, cfg: SerialBridgeConfig, bus, link: SerialLink):
        from hhr import msgs
        from hhr.bus import StatusReporter
        self.cfg, self.bus, self.link, self.msgs = cfg, bus, link, msgs
        self.sync = ClockSync()
        self.status = StatusReporter(bus, cfg.process)
        self.inkjet = cfg.robot == "inkjet"
        self.last_input_us = -1 << 62
        self.last_flags: int | None = None
        self.trigger_pressed: bool | None = None
        self.homing_until = 0.0
        self.home_retry_at = 0.0
        self.dev_counters: dict = {}
        self.imu_seq = 0
        # inkjet model: where along the row the planner wants to spray, and its valve schedule
        self.ink_prev_pos = 0.0
        self.ink_pos = 0.0
        self.ink_arrive = 0
        self.ink_valve: list[tuple[int, bool]] = []
        self.ink_valve_before = False
        self.next_ping = self.next_keepalive = 0.0
        self.burst = 0
        self.resyncing = False
        self.homing_phase = False
        self.servo_pending: list[int] | None = None
        self.next_servo = 0.0
        if cfg.robot == "servos":
            bus.subscribe(cfg.channels.joint_cmd, msgs.joint_cmd2_t, self.on_joint_cmd)
        else:
            bus.subscribe(cfg.channels.gantry_cmd, msgs.gantry_cmd2_t, self.on_gantry)
            bus.subscribe(cfg.channels.valve_schedule, msgs.valve_schedule2_t, self.on_valve)

    # ---------------------------------------------------------- bus -> robot
    def _reject(self, what: str):
        self.status.count("inputs_rejected")
        self.status.message = what
        if self.status.counters["inputs_rejected"] == 1:
            print(f"{self.cfg.process}: {what} (counting further ones)", file=sys.stderr)

    def _ready(self) -> bool:
        if not (self.link.connected and self.sync.synced) or self.resyncing:
            self.status.count("inputs_dropped_link_down")
            return False
        return True

    def on_gantry(self, m):
        if not math.isfinite(m.pos_m) or abs(m.pos_m) > self.cfg.travel_m / 2:
            return self._reject(f"GANTRY_CMD pos_m {m.pos_m!r} outside +-{self.cfg.travel_m / 2} m")
        self.status.count("gantry_cmd_in")
        self.last_input_us = now_us()
        if self.inkjet:
            t = now_us()
            self.ink_prev_pos = self.ink_pos if t >= self.ink_arrive else self.ink_prev_pos
            self.ink_pos, self.ink_arrive = m.pos_m, m.arrive_utime
            return self.send_masks()
        if self._ready():
            self.link.send(p.GantryCmd(pos_um=int(round(m.pos_m * 1e6)), arrive_us=self.sync.host_to_dev(m.arrive_utime)))

    def on_valve(self, m):
        if m.n_on != len(m.on_utime) or m.n_off != len(m.off_utime):
            return self._reject("VALVE_SCHEDULE counts do not match its arrays")
        on, off = list(m.on_utime), list(m.off_utime)
        if on != sorted(on) or off != sorted(off):
            return self._reject("VALVE_SCHEDULE times not ascending")
        self.status.count("valve_schedule_in")
        self.last_input_us = now_us()
        if len(on) > 8 or len(off) > 8:
            # the frame holds 8 of each; a 10 Hz planner's next schedule brings the rest in time
            self.status.count("valve_events_truncated", max(0, len(on) - 8) + max(0, len(off) - 8))
            on, off = on[:8], off[:8]
        if self.inkjet:
            # keep what the old schedule did up to m.utime (its state carries on), replace the rest
            self.ink_valve = [e for e in self.ink_valve if e[0] <= m.utime]
            # as the firmware does: of the new events up to m.utime only the latest counts, an off
            # at the same time as an on comes after it
            new = [(t, True) for t in on] + [(t, False) for t in off]
            past = [e for e in new if e[0] <= m.utime]
            keep = [max(past, key=lambda e: (e[0], not e[1]))] if past else []
            self.ink_valve = sorted(self.ink_valve + keep + [e for e in new if e[0] > m.utime],
                                    key=lambda e: (e[0], not e[1]))
            return self.send_masks()
        if self._ready():
            d = self.sync.host_to_dev
            self.link.send(p.ValveSchedule(from_us=d(m.utime), on_us=[d(t) for t in on], off_us=[d(t) for t in off]))

    def on_joint_cmd(self, m):
        j = self.cfg.servo_joints
        if m.n != len(m.angle) or m.n <= max(j):
            return self._reject(f"JOINT_CMD with {m.n} angles has no joints {j}")
        a = [m.angle[j[0]], m.angle[j[1]]]
        if not all(math.isfinite(x) and abs(x) <= math.pi / 2 for x in a):
            return self._reject(f"JOINT_CMD servo angles {a} outside +-pi/2")
        self.status.count("joint_cmd_in")
        self.last_input_us = now_us()
        self.servo_pending = [int(round(x * 1e6)) for x in a]

    def send_masks(self):
        t = now_us()
        # drop valve events already acted on, carrying their state forward
        past = [e for e in self.ink_valve if e[0] <= t]
        if past:
            self.ink_valve_before = past[-1][1]
            self.ink_valve = [e for e in self.ink_valve if e[0] > t]
        ev = nozzles.mask_events(t, self.ink_valve, self.ink_valve_before, self.ink_prev_pos, self.ink_pos,
                                 self.ink_arrive, self.cfg.inkjet_width_m)
        if not self._ready():
            return
        d = self.sync.host_to_dev
        masks = b"".join(p.mask_from_nozzles(nz) for _, nz in ev)
        self.link.send(p.NozzleSchedule(from_us=d(t), t_us=[d(x) for x, _ in ev], mask=list(masks)))

    # ---------------------------------------------------------- robot -> bus
    def on_frame(self, msg, t4: int):
        if isinstance(msg, p.Pong):
            x = (msg.t1_host_us, msg.t2_dev_us, msg.t3_dev_us, t4)
            if self.resyncing:
                # first exchange since (re)connecting: keep the fitted mapping if the device's clock ran on
                self.resyncing = False
                if not self.sync.consistent(*x):
                    if self.sync.synced:
                        self.status.count("device_clock_restarts")
                    self.sync.reset()
                self.status.count("resyncs")
                if self.link.connected_at is not None:
                    self.status.counters["resync_us"] = int((time.monotonic() - self.link.connected_at) * 1e6)
            self.sync.add(*x)
            return
        if not self.sync.synced or self.resyncing:
            self.status.count("rx_before_sync")
            return
        h = self.sync.dev_to_host
        if isinstance(msg, p.State):
            self.on_state(msg, h(msg.t_us))
        elif isinstance(msg, p.Trigger):
            self.publish_trigger(bool(msg.pressed), h(msg.t_us))
        elif isinstance(msg, p.Imu):
            m = self.msgs.imu_t()
            m.utime, m.accel, m.gyro, m.seq = h(msg.t_us), list(msg.accel), list(msg.gyro), self.imu_seq
            self.imu_seq += 1
            self.bus.publish(self.cfg.channels.imu, m)
        elif isinstance(msg, p.Status):
            self.dev_counters = {f"dev_{k}": v for k, v in msg.as_dict().items() if k != "t_us"}
        elif isinstance(msg, p.Actuation):
            self.status.count("actuations")
            m = self.msgs.valve_state2_t()
            m.utime, m.open, m.n_pending = h(msg.t_us), bool(msg.open), 0
            self.bus.publish(self.cfg.channels.valve_state, m)
        elif isinstance(msg, p.ServoState):
            m = self.msgs.joint_state2_t()
            m.utime, m.n = h(msg.t_us), 2
            m.angle, m.vel = [x * 1e-6 for x in msg.angle_urad], [0.0, 0.0]
            self.bus.publish(self.cfg.channels.servo_state, m)
            self.status.count("servo_state_out" if msg.powered else "servo_state_limp")

    def on_state(self, s, utime: int):
        flags = s.flags
        mono = time.monotonic()
        if (self.cfg.auto_home and self.cfg.robot == "single_axis" and not flags & (p.FLAG_HOMED | p.FLAG_HOMING)
                and mono >= self.home_retry_at):
            # home after boot/replug; again if a homing was cut short (e.g. by the watchdog)
            self.link.send(p.Home(speed_um_s=int(self.cfg.home_speed_m_s * 1e6)))
            self.home_retry_at = mono + 2.0
            self.homing_until = mono + 1.0
            self.homing_phase = True
            self.status.count("homes_requested")
        if self.homing_phase:
            # keep the watchdog fed through the whole homing: the search and the move back to the centre
            if flags & p.FLAG_HOMING or flags & p.FLAG_MOVING:
                self.homing_until = mono + 0.5
            elif flags & p.FLAG_HOMED:
                self.homing_phase = False
        pressed = bool(flags & p.FLAG_TRIGGER)
        if self.trigger_pressed is None:
            self.publish_trigger(pressed, utime)  # the state as found on (re)connecting
        elif pressed != self.trigger_pressed:
            self.status.count("trigger_recovered_from_state")  # its TRIGGER frame was lost
            self.publish_trigger(pressed, utime)
        self.last_flags = flags
        if self.cfg.robot == "servos":
            return  # their angles come as servo_state
        m = self.msgs.joint_state2_t()
        m.utime, m.n = utime, 1
        if self.inkjet:  # the row's "carriage" is where the bridge last pointed the nozzles
            m.angle, m.vel = [self.ink_pos if now_us() >= self.ink_arrive else self.ink_prev_pos], [0.0]
        else:
            m.angle, m.vel = [s.pos_um * 1e-6], [s.vel_um_s * 1e-6]
        self.bus.publish(self.cfg.channels.joint_state, m)
        self.status.count("joint_state_out")

    def publish_trigger(self, pressed: bool, utime: int):
        self.trigger_pressed = pressed
        m = self.msgs.trigger2_t()
        m.utime, m.pressed = utime, pressed
        self.bus.publish(self.cfg.channels.trigger, m)
        self.status.count("trigger_out")

    # ------------------------------------------------------------------ loop
    def on_connect(self):
        self.resyncing = True  # the device may have rebooted: the first pong tells (on_frame)
        self.home_retry_at = 0.0
        self.trigger_pressed = None
        self.burst = 3     # a few pings at once: synced after the first round trip
        self.next_ping = 0.0

    def periodic(self):
        mono = time.monotonic()
        if not self.link.connected:
            return
        if mono >= self.next_ping or self.burst > 0:
            self.link.send(p.Ping(t1_host_us=now_us()))
            self.burst = max(0, self.burst - 1)
            self.next_ping = mono + 1.0 / self.cfg.ping_hz
        if self.servo_pending is not None and mono >= self.next_servo and self.sync.synced:
            self.link.send(p.ServoCmd(angle_urad=self.servo_pending))
            self.servo_pending = None
            self.next_servo = mono + 1.0 / self.cfg.servo_command_hz
        fresh = now_us() - self.last_input_us < self.cfg.input_timeout_s * 1e6
        if (fresh or mono < self.homing_until) and mono >= self.next_keepalive:
            self.link.send(p.Keepalive())
            self.next_keepalive = mono + 1.0 / self.cfg.keepalive_hz

    def report(self):
        if self.status._next_us is not None and now_us() < self.status._next_us:
            return  # gather the counters only when a report is due (1 Hz)
        for k, v in self.link.health().items():
            self.status.counters[k] = v
        for k, v in self.dev_counters.items():
            self.status.counters[k] = v
        if self.sync.synced:
            s = self.sync.state
            self.status.counters["clock_offset_us"] = int(s.theta0_us)
            self.status.counters["clock_drift_ppb"] = int(s.drift * 1e9)
            self.status.counters["clock_rtt_us"] = int(s.rtt_us)  # the offset is right within half of it
            self.status.counters["clock_samples"] = s.samples
            # mapped times are continuous: corrections are slewed in (what is left of one now), larger ones stepped
            self.status.counters["clock_slew_us"] = int(self.sync.correction_left_us(now_us()))
            self.status.counters["clock_steps"] = self.sync.steps
        if not self.link.connected:
            self.status.message = self.link.last_error or f"waiting for {self.cfg.port}"
        elif self.status.message.startswith(("link lost", "waiting", "cannot open")):
            self.status.message = ""
        self.status.maybe_publish(now_us())

    def next_due(self) -> float:
        """time.monotonic() of the next timed action (ping, keepalive, servo command, report, reconnect)."""
        mono = time.monotonic()
        if not self.link.connected:
            return self.link.next_try
        due = [mono if self.burst > 0 else self.next_ping]
        if self.servo_pending is not None and self.sync.synced:
            due.append(self.next_servo)
        fresh_until = mono + (self.last_input_us + self.cfg.input_timeout_s * 1e6 - now_us()) * 1e-6
        if fresh_until > mono or self.homing_until > mono:
            due.append(self.next_keepalive)
        if self.status._next_us is not None:
            due.append(mono + (self.status._next_us - now_us()) * 1e-6)
        return min(due)

    def step(self, max_wait_s: float = 0.1):
        """One pass of the loop: sleep in select() until the bus or the device has data or a timed
        action is due, then handle everything that is ready. Single-threaded, no polling: the
        command path is LCM socket -> this select -> the handler -> the serial write."""
        if self.link.try_connect():
            self.on_connect()
        fds = [self.bus.fileno()]
        sfd = self.link.fileno()
        if sfd is not None:
            fds.append(sfd)
        wait = min(max_wait_s, max(0.0, self.next_due() - time.monotonic()))
        try:
            r, _, _ = select.select(fds, [], [], wait)
        except InterruptedError:
            r = []
        if self.bus.fileno() in r:
            self.bus.drain()  # every message already queued, not one per wake-up
        if sfd is not None and sfd in r:
            for _, msg in self.link.read():
                self.on_frame(msg, now_us())
        self.periodic()
        self.report()


def build_parser():
    from hhr import process
    ap = process.parser("hhr-serial-bridge", __doc__,
                        config_help="TOML config (e.g. config/robots/single_axis_serial.toml)")
    ap.add_argument("--robot", choices=ROBOTS, help="which robot (overrides the config's robot)")
    ap.add_argument("--port", help="serial device, e.g. /dev/ttyACM0 or an hhr-fw-sim link")
    return ap


def main(argv=None, bus=None) -> int:
    from hhr import process
    return process.main("hhr-serial-bridge", build_parser(), run, argv, bus)


def run(proc, a) -> int:
    over = list(a.set)
    if a.robot:
        over.append(f"robot={a.robot}")
    if a.port:
        over.append(f'port="{a.port}"')
    cfg = cfgmod.load(SerialBridgeConfig, a.config, over)
    if not cfg.port:
        raise cfgmod.ConfigError("no serial port: give --port DEV or port in the config")
    # before the bus exists, so liblcm's receive thread (created at subscribe) inherits it: under
    # other load, each wake-up on the command path then takes the CPU at once (bench/README.md)
    rt = proc.request_realtime(cfg.realtime_priority)
    bus = proc.open_bus(a.lcm_url, name=cfg.process)
    link = SerialLink(cfg.port, cfg.baud, cfg.reconnect_poll_s)
    bridge = Bridge(cfg, bus, link)
    bridge.status.counters["rt_priority"] = rt
    print(f"hhr-serial-bridge: {cfg.robot} on {cfg.port}", flush=True)
    while not proc.stopped:
        bridge.step()
    link.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
