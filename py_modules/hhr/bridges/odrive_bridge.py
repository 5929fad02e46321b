"""hhr-odrive-bridge: JOINT_CMD -> ODrive position commands, encoder read-back -> JOINT_STATE.

For the five-axis robot's three delta motors on ODrive controllers, over
ODrive's ASCII protocol (odrive_ascii.py). Each JOINT_CMD angle becomes a
``p`` command in motor turns with a velocity feed-forward from the change
since the previous command; ``f`` read-back at ``feedback_hz`` becomes
JOINT_STATE. Safety is the drive's own watchdog: enabled at connect with
``watchdog_timeout_s``, fed by every ``p``; when JOINT_CMD stops for
``input_timeout_s`` the bridge stops sending and the drives drop to idle by
themselves; when commands resume it asks for closed-loop control again.
Survives unplug/replug of either drive. A driver: "now" is the host clock.
"""
from __future__ import annotations

import argparse
import math
import os
import select
import signal
import sys
import time
from collections import Counter, deque
from dataclasses import dataclass, field

import serial

from hhr import config as cfgmod
from hhr.bridges import odrive_ascii as oa

CLOSED_LOOP = 8


@dataclass
class AxisConfig:
    joint: int = 0               # index into joint_cmd_t.angle
    port: str = ""               # serial device of the ODrive that drives it
    axis: int = 0                # 0 or 1 on that ODrive
    turns_per_rad: float = 1.0 / (2 * math.pi)  # motor turns per joint radian (gearing)
    sign: float = 1.0
    offset_turns: float = 0.0    # motor position at joint angle 0 (from calibration)
    max_vel_ff: float = 20.0     # turns/s: a feed-forward beyond this is a glitch, clipped

    def validate(self):
        if self.axis not in (0, 1):
            raise ValueError(f"axis: must be 0 or 1, got {self.axis}")
        if self.sign not in (-1.0, 1.0):
            raise ValueError(f"sign: must be 1 or -1, got {self.sign}")
        if self.turns_per_rad <= 0:
            raise ValueError("turns_per_rad: must be > 0")
        if not self.port:
            raise ValueError("port: missing")


@dataclass
class OdriveBridgeConfig:
    axes: list[AxisConfig] = field(default_factory=list)
    baud: int = 115200
    command_hz: float = 250.0      # 3 axes x ~30 B at 250 Hz fits USB CDC easily, UART at 921600
    feedback_hz: float = 100.0     # JOINT_STATE >= 100 Hz
    state_poll_hz: float = 2.0     # axis state/error read-back for RIG_STATUS
    watchdog_timeout_s: float = 0.2
    input_timeout_s: float = 0.1   # JOINT_CMD older than this: stop commanding (the drives' watchdog trips)
    checksum: bool = True
    reconnect_poll_s: float = 0.01
    joint_cmd_channel: str = "JOINT_CMD"
    joint_state_channel: str = "JOINT_STATE"
    process: str = "odrive-bridge"

    def validate(self):
        if not self.axes:
            raise ValueError("axes: at least one [[axes]] entry is needed")
        seen = set()
        for a in self.axes:
            if (a.port, a.axis) in seen:
                raise ValueError(f"axes: {a.port} axis {a.axis} listed twice")
            seen.add((a.port, a.axis))
        for k in ("command_hz", "feedback_hz", "state_poll_hz", "watchdog_timeout_s", "input_timeout_s"):
            if getattr(self, k) <= 0:
                raise ValueError(f"{k}: must be > 0")


class OdrivePort:
    """One ODrive on one serial device: line I/O, replies matched in order, reconnects."""

    def __init__(self, path: str, baud: int, checksum: bool, poll_s: float):
        self.path, self.baud, self.cs, self.poll_s = path, baud, checksum, poll_s
        self.ser: serial.Serial | None = None
        self.buf = b""
        self.pending: deque = deque()  # (kind, key, sent monotonic) awaiting a reply
        self.counts: Counter = Counter()
        self._next_try = 0.0
        self.just_connected = False

    def try_connect(self) -> bool:
        if self.ser is not None or time.monotonic() < self._next_try:
            return False
        self._next_try = time.monotonic() + self.poll_s
        if not os.path.exists(self.path):
            return False
        try:
            self.ser = serial.Serial(self.path, self.baud, timeout=0, write_timeout=0.05)
            self.ser.reset_input_buffer()
        except (serial.SerialException, OSError):
            self.ser = None
            return False
        self.buf, self.pending = b"", deque()
        self.counts["connects"] += 1
        return True

    def lost(self):
        self.counts["disconnects"] += 1
        try:
            if self.ser is not None:
                self.ser.close()
        except (serial.SerialException, OSError):
            pass
        self.ser = None

    def send(self, body: str, expect: tuple | None = None):
        if self.ser is None:
            return
        try:
            self.ser.write(oa.line(body, self.cs))
        except serial.SerialTimeoutException:
            self.counts["tx_timeouts"] += 1
            return
        except (serial.SerialException, OSError):
            self.lost()
            return
        if expect is not None:
            self.pending.append((*expect, time.monotonic()))

    def replies(self) -> list:
        """(kind, key, body) for each reply line that arrived, matched to its request."""
        if self.ser is None:
            return []
        try:
            self.buf += self.ser.read(self.ser.in_waiting or 1)
        except (serial.SerialException, OSError, TypeError):
            self.lost()
            return []
        out = []
        now = time.monotonic()
        while self.pending and now - self.pending[0][2] > 0.1:
            self.pending.popleft()
            self.counts["reply_timeouts"] += 1
        while b"\n" in self.buf:
            raw, self.buf = self.buf.split(b"\n", 1)
            try:
                body = oa.parse_reply(raw.decode("ascii", "replace"))
            except oa.OdriveError:
                self.counts["bad_replies"] += 1
                if self.pending:
                    self.pending.popleft()
                continue
            if body in ("invalid command format", "unknown command", "invalid property", "invalid motor"):
                self.counts["drive_refused"] += 1
                continue  # answers a command that expects no reply: leaves the queue alone
            if not self.pending:
                self.counts["unexpected_replies"] += 1
                continue
            kind, key, _ = self.pending.popleft()
            out.append((kind, key, body))
        return out

    def fileno(self):
        return self.ser.fileno() if self.ser is not None else None


class OdriveBridge:
    def __init__(self, cfg: OdriveBridgeConfig, bus):
        from hhr import msgs
        from hhr.bus import StatusReporter
        self.cfg, self.bus, self.msgs = cfg, bus, msgs
        self.ports = {p: OdrivePort(p, cfg.baud, cfg.checksum, cfg.reconnect_poll_s)
                      for p in dict.fromkeys(a.port for a in cfg.axes)}
        self.status = StatusReporter(bus, cfg.process)
        self.last_cmd = None          # (host utime received, angles)
        self.prev_cmd = None          # (cmd utime, angles) for the feed-forward
        self.vel_ff = [0.0] * len(cfg.axes)
        self.active = False           # closed loop requested since the commands (re)started
        self.next_cmd = self.next_fb = self.next_poll = 0.0
        self.fb: dict = {}
        self.fb_t = 0
        self.axis_state: dict = {}
        bus.subscribe(cfg.joint_cmd_channel, msgs.joint_cmd_t, self.on_joint_cmd)

    def on_joint_cmd(self, m):
        need = max(a.joint for a in self.cfg.axes) + 1
        if m.n != len(m.angle) or m.n < need:
            self.status.count("joint_cmd_rejected")
            self.status.message = f"JOINT_CMD with {m.n} angles, need {need}"
            return
        if not all(math.isfinite(x) for x in m.angle):
            self.status.count("joint_cmd_rejected")
            self.status.message = "JOINT_CMD angle not finite"
            return
        angles = [m.angle[a.joint] for a in self.cfg.axes]
        if self.prev_cmd is not None and m.utime > self.prev_cmd[0]:
            dt = (m.utime - self.prev_cmd[0]) * 1e-6
            for i, a in enumerate(self.cfg.axes):
                v = a.sign * (angles[i] - self.prev_cmd[1][i]) / dt * a.turns_per_rad
                self.vel_ff[i] = max(-a.max_vel_ff, min(a.max_vel_ff, v))
        self.prev_cmd = (m.utime, angles)
        self.last_cmd = (time.time_ns() // 1000, angles)
        self.status.count("joint_cmd_in")

    def on_connect(self, port: OdrivePort):
        for a in self.cfg.axes:
            if a.port == port.path:
                port.send(f"w axis{a.axis}.config.watchdog_timeout {self.cfg.watchdog_timeout_s}")
                port.send(f"w axis{a.axis}.config.enable_watchdog 1")
        self.active = False  # ask for closed loop again with the next command

    def fresh(self) -> bool:
        return self.last_cmd is not None and time.time_ns() // 1000 - self.last_cmd[0] < self.cfg.input_timeout_s * 1e6

    def periodic(self):
        mono = time.monotonic()
        if self.fresh() and mono >= self.next_cmd:
            self.next_cmd = mono + 1.0 / self.cfg.command_hz
            if not self.active:
                for a in self.cfg.axes:
                    p = self.ports[a.port]
                    p.send(f"w axis{a.axis}.error 0")
                    p.send(f"w axis{a.axis}.requested_state {CLOSED_LOOP}")
                self.active = True
                self.status.count("closed_loop_requests")
            for i, a in enumerate(self.cfg.axes):
                turns = oa.joint_to_turns(self.last_cmd[1][i], a.turns_per_rad, a.sign, a.offset_turns)
                self.ports[a.port].send(oa.position_cmd(a.axis, turns, self.vel_ff[i]))
            self.status.count("commands_out")
        elif not self.fresh() and self.active:
            self.active = False  # gone quiet: the drives' watchdog takes them to idle
            self.status.count("input_timeouts")
        if mono >= self.next_fb:
            self.next_fb = mono + 1.0 / self.cfg.feedback_hz
            self.fb, self.fb_t = {}, time.time_ns() // 1000
            for i, a in enumerate(self.cfg.axes):
                self.ports[a.port].send(f"f {a.axis}", ("f", i))
        if mono >= self.next_poll:
            self.next_poll = mono + 1.0 / self.cfg.state_poll_hz
            for i, a in enumerate(self.cfg.axes):
                self.ports[a.port].send(f"r axis{a.axis}.current_state", ("state", i))

    def on_reply(self, kind, i, body):
        a = self.cfg.axes[i]
        if kind == "state":
            try:
                self.axis_state[i] = int(float(body))
            except ValueError:
                self.status.count("bad_replies")
            return
        try:
            pos, vel = oa.parse_feedback(body)
        except oa.OdriveError:
            self.status.count("bad_feedback")
            return
        self.fb[i] = (oa.turns_to_joint(pos, a.turns_per_rad, a.sign, a.offset_turns), vel / (a.sign * a.turns_per_rad))
        if len(self.fb) == len(self.cfg.axes):
            m = self.msgs.joint_state_t()
            m.utime, m.n = self.fb_t, len(self.cfg.axes)
            m.angle = [self.fb[k][0] for k in range(m.n)]
            m.vel = [self.fb[k][1] for k in range(m.n)]
            self.bus.publish(self.cfg.joint_state_channel, m)
            self.status.count("joint_state_out")
            self.fb = {}

    def step(self, timeout_s: float):
        for p in self.ports.values():
            if p.try_connect():
                self.on_connect(p)
        fds = [self.bus.fileno()] + [p.fileno() for p in self.ports.values() if p.fileno() is not None]
        r, _, _ = select.select(fds, [], [], timeout_s)
        if self.bus.fileno() in r:
            self.bus.drain()
        for p in self.ports.values():
            for kind, i, body in p.replies():
                self.on_reply(kind, i, body)
        self.periodic()
        now = time.time_ns() // 1000
        if self.status._next_us is None or now >= self.status._next_us:
            for path, p in self.ports.items():
                for k, v in p.counts.items():
                    self.status.counters[f"{os.path.basename(path)}:{k}"] = v
            for i, s in self.axis_state.items():
                self.status.counters[f"axis{i}_state"] = s
            self.status.counters["drives_up"] = sum(p.ser is not None for p in self.ports.values())
            self.status.maybe_publish(now)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hhr-odrive-bridge", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True, help="TOML config with [[axes]] (config/robots/five_axis_odrive.toml)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    ap.add_argument("--lcm-url", help="LCM URL (default $LCM_DEFAULT_URL)")
    a = ap.parse_args(argv)
    try:
        cfg = cfgmod.load(OdriveBridgeConfig, a.config, a.set)
    except cfgmod.ConfigError as e:
        print(f"hhr-odrive-bridge: {e}", file=sys.stderr)
        return 2
    from hhr.bus import Bus
    try:
        bus = Bus(a.lcm_url, name=cfg.process)
    except RuntimeError as e:
        print(f"hhr-odrive-bridge: {e}", file=sys.stderr)
        return 1
    bridge = OdriveBridge(cfg, bus)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    print(f"hhr-odrive-bridge: {len(cfg.axes)} axes on {', '.join(bridge.ports)}", flush=True)
    while not stop:
        bridge.step(0.002)
    return 0


if __name__ == "__main__":
    sys.exit(main())
