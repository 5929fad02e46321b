"""hhr-sim-hw: the simulated world behind the real devices' own interfaces.

The same seeded world as ``hhr-sim`` (hhr.sim.world), shown to the rig ONLY
through the interfaces the hardware has:

* the mocap as a simulated Motive: NatNet over UDP (server info and model
  definitions on the command port, frames to the data port at the world's
  mocap rate with frame numbers, the camera mid-exposure and transmit stamps
  of its high-resolution clock, Motive's Y-up frame);
* each firmware board (the single-axis robot, the five-axis robot's wrist
  servo board) as the real firmware core, ``hhr-fw-sim``, on a pty, its pins
  and sensors wired to the world through ``--plant``: the IMU chip's samples
  and the trigger in; the stepper's steps, the valve pin and the servo pulses
  out;
* the five-axis robot's delta motors as simulated ODrives (hhr.bridges.sims.odrive_sim)
  on ptys, served here so the world reads their encoder positions.

The world moves the tool by what the devices did: the carriage where the
steps put it, the valve as its pin switched (after the solenoid's delay), the
delta angles where the drives are, the wrist where the hobby servos got to
(a dead time and a slew limit after each pulse change). On the bus it
publishes only ``TRUTH_*`` (for scoring); it listens to ``EE_TARGET`` only as
the person watching the display (the ``steer`` hand). Bus time is the host
clock, as on hardware: the world starts at the wall clock and runs paced at
real time. It starts after its devices have settled (``settle_s``) and, with
``--wait-for logger,viewer``, once those processes have reported on RIG_STATUS
(hhr.sim.ready; said on stderr only: this world puts nothing but ``TRUTH_*``
on the bus).

Where the devices are comes from the rig's own bridge configs (their ports
and addresses), read with the overlay of ``$HHR_CONFIG_OVERLAY``
(hhr.config): ``hhr-sim-hw --write-overlay DIR`` writes that overlay (ptys
and sockets in DIR, free UDP ports), then the rig and this program run with
``HHR_CONFIG_OVERLAY=DIR``.

    hhr-sim-hw --config config/sim/drawing.toml --devices config/sim/drawing-devices.toml
"""
from __future__ import annotations

import bisect
import dataclasses
import math
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import time
import tomllib
from dataclasses import field
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

from hhr import config as hcfg

if TYPE_CHECKING:
    from hhr.sim.world import World

# ------------------------------------------------------------------ config


@dataclasses.dataclass
class MotiveConfig:
    natnet: str = "config/robots/natnet.toml"   # the bridge's config: where Motive streams to
    app_name: str = "Motive"
    natnet_version: str = "4.1"                 # the version the simulated Motive speaks (Motive 3.x)
    clock_hz: int = 10_000_000                  # Motive's high-resolution clock (QPC ticks)
    body_name: str = "Robot"                    # the rigid body's name in Motive
    markers: int = 4

    def validate(self):
        if self.clock_hz <= 0 or self.markers < 3:
            raise ValueError("clock_hz must be > 0 and markers >= 3")


@dataclasses.dataclass
class BoardConfig:
    config: str = ""                  # the serial bridge's config: its port, its robot
    name: str = "board"               # for the pty and socket names
    imu: bool = False                 # this board carries the robot's IMU
    imu_hz: float = 1000.0
    drift_ppm: float = 30.0           # its crystal
    servo_joints: list[int] = field(default_factory=lambda: [3, 4])  # world joints the servos move
    servo_dead_s: float = 0.01        # a hobby servo starts moving this long after a pulse change
    servo_rate_rps: float = 8.0       # and slews at most this fast
    valve_delay_s: float = 0.003      # the solenoid opens/closes this long after its pin
    unplug_ms: float = 1000.0         # hhr-fw-sim --unplug-ms: how long SIGUSR1 unplugs the cable

    def validate(self):
        if not self.config:
            raise ValueError("config: the serial bridge's config file is needed")
        if self.imu_hz <= 0 or self.servo_rate_rps <= 0 or self.servo_dead_s < 0 or self.valve_delay_s < 0:
            raise ValueError("imu_hz, servo_rate_rps must be > 0; servo_dead_s, valve_delay_s >= 0")


@dataclasses.dataclass
class DrivesConfig:
    config: str = ""                  # the ODrive bridge's config: ports, axes, gearing; "" for none
    tau_s: float = 0.01               # each axis's position loop


@dataclasses.dataclass
class DevicesConfig:
    motive: MotiveConfig = field(default_factory=MotiveConfig)
    boards: list[BoardConfig] = field(default_factory=list)
    drives: DrivesConfig = field(default_factory=DrivesConfig)
    realtime_priority: int = 20       # SCHED_FIFO for the world and its boards (they stand in for hardware,
                                      # which does not wait for a loaded host); 0: off
    settle_s: float = 0.0             # the devices run this long before the world starts (the robot homes,
                                      # the bridges connect) as a person waits before picking the robot up

    def validate(self):
        if self.settle_s < 0:
            raise ValueError("settle_s must be >= 0")
        if not 0 <= self.realtime_priority <= 99:
            raise ValueError("realtime_priority: 0 (off) or 1-99")
        if sum(b.imu for b in self.boards) != 1:
            raise ValueError("boards: exactly one board carries the IMU (imu = true)")


def _raw(path: str) -> dict:
    """A bridge config as that bridge reads it (with the overlay), as a table."""
    return hcfg.load_data(_repo_path(path))[0]


def _repo_path(path: str) -> Path:
    from hhr import REPO_ROOT
    p = Path(path)
    return p if p.is_absolute() or p.exists() else REPO_ROOT / p


# ------------------------------------------------------------------ overlay


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def _toml(d: dict, arrays: Mapping[str, list[dict]] | None = None) -> str:
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items()]
    for name, tables in (arrays or {}).items():
        for t in tables:
            lines += ["", f"[[{name}]]"] + [f"{k} = {_toml_value(v)}" for k, v in t.items()]
    return "\n".join(lines) + "\n"


def write_overlay(dcfg: DevicesConfig, out: Path) -> dict[str, Path]:
    """Write the overlay that points the rig's bridges at the simulated devices:
    ptys in ``out``, the simulated Motive on loopback at free ports. Returns the files."""
    out.mkdir(parents=True, exist_ok=True)
    files = {}

    def at(config: str) -> Path:
        f = out / config   # the overlay of config/x/y.toml is out/config/x/y.toml (hhr.config.overlay_path)
        f.parent.mkdir(parents=True, exist_ok=True)
        return f
    m = dcfg.motive.natnet
    files[m] = at(m)
    files[m].write_text("# the simulated Motive (hhr-sim-hw) on loopback\n" + _toml({
        "multicast_group": "239.255.42.99", "data_port": free_udp_port(), "interface": "127.0.0.1",
        "server_address": "127.0.0.1", "command_port": free_udp_port()}))
    for b in dcfg.boards:
        name = b.config
        files[name] = at(name)
        files[name].write_text(f"# the simulated {b.name} board (hhr-fw-sim) on a pty\n"
                               + _toml({"port": str(out / f"tty-{b.name}")}))
    if dcfg.drives.config:
        name = dcfg.drives.config
        base = tomllib.loads(_repo_path(dcfg.drives.config).read_text())
        ports = sorted({a["port"] for a in base.get("axes", [])})
        axes = [dict(a, port=str(out / f"odrive{ports.index(a['port'])}")) for a in base.get("axes", [])]
        files[name] = at(name)
        files[name].write_text("# the simulated ODrives (hhr-sim-hw) on ptys\n" + _toml({}, {"axes": axes}))
    return files


# ------------------------------------------------------------------ Motive


def encode_frame(frame_number, bodies, timestamp_s, stamps, version) -> bytes:
    """One frame of data as Motive sends it. The one place the simulated Motive's
    encoder is chosen (today hhr.bridges.codecs.natnet's NatNet 3.x layout)."""
    from hhr.bridges.codecs import natnet
    try:
        return natnet.encode_frame(frame_number, bodies, timestamp_s, stamps, version=tuple(version))
    except TypeError:  # an encoder of one layout only
        return natnet.encode_frame(frame_number, bodies, timestamp_s, stamps)


# hhr (x, y, z) = Motive (z, x, y) with Motive's default Y up (hhr.bridges.codecs.natnet.to_world)
def _to_motive(pos, quat_wxyz):
    w, x, y, z = quat_wxyz
    return (pos[1], pos[2], pos[0]), (y, z, x, w)


class SimMotive:
    """A Motive streaming one rigid body: answers the command channel, streams frames."""

    def __init__(self, cfg: MotiveConfig, bridge: dict, rate_hz: float):
        from hhr.bridges.codecs import natnet
        self.nn, self.cfg, self.rate = natnet, cfg, rate_hz
        self.version = tuple(int(x) for x in cfg.natnet_version.split("."))
        ids = [int(k) for k, v in bridge.get("bodies", {}).items() if v == "ROBOT" and str(k).isdigit()]
        self.body_id = ids[0] if ids else 1
        self.group = bridge.get("multicast_group", "239.255.42.99")
        self.data_port = int(bridge.get("data_port", 1511))
        iface = bridge.get("interface", "0.0.0.0")
        self.cmd = None
        if bridge.get("server_address"):
            self.cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.cmd.bind((bridge["server_address"], int(bridge.get("command_port", 1510))))
            self.cmd.setblocking(False)
        self.data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if self.group:
            self.data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
            self.data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            if iface != "0.0.0.0":
                self.data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(iface))
        self.dest = (self.group or iface, self.data_port)
        self.counters = {"frames_sent": 0, "send_errors": 0, "requests": 0}
        self.silent_until = 0.0       # fault: nothing sent before this time.monotonic()
        self.inject: list[bytes] = []  # fault: raw packets sent before the next frame
        self.frame_jump = 0            # fault: added to the frame numbers from now on

    def fileno(self):
        return self.cmd.fileno() if self.cmd else -1

    def serve(self):
        """Answer what arrived on the command port."""
        if self.cmd is None:
            return
        while True:
            try:
                data, peer = self.cmd.recvfrom(4096)
            except (BlockingIOError, OSError):
                return
            self.counters["requests"] += 1
            msg_id = int.from_bytes(data[:2], "little") if len(data) >= 2 else -1
            if msg_id == self.nn.NAT_CONNECT:
                reply = self.nn.encode_server_info(self.cfg.app_name, (*self.version, 0, 0)[:4],
                                                   self.cfg.clock_hz, data_port=self.data_port,
                                                   multicast_group=self.group)
            elif msg_id == self.nn.NAT_REQUEST_MODELDEF:
                rb = self.nn.RigidBodyDef(self.cfg.body_name, self.body_id, -1, (0.0, 0.0, 0.0), self.cfg.markers)
                reply = self.nn.encode_model_defs([rb], ["all"], self.version)
            else:
                continue  # keep-alives and the rest get no answer
            try:
                self.cmd.sendto(reply, peer)
            except OSError:
                self.counters["send_errors"] += 1

    def send(self, m, capture_mono_ns: int):
        """A MOCAP message of the world as the frame Motive transmits now."""
        mono = time.monotonic()
        if mono < self.silent_until:
            return
        for raw in self.inject:
            self._sendto(raw)
        self.inject = []
        pos, quat = _to_motive(m.pos, m.quat)
        rb = self.nn.RigidBody(self.body_id, pos, quat, m.residual_m, bool(m.tracked))
        ticks = self.cfg.clock_hz / 1e9
        mid = int(capture_mono_ns * ticks)
        tx = int(time.monotonic_ns() * ticks)
        frame = m.frame + self.frame_jump
        self._sendto(encode_frame(frame, [rb], frame / self.rate, (mid, mid + 1, tx), self.version))
        self.counters["frames_sent"] += 1

    def _sendto(self, b: bytes):
        try:
            self.data.sendto(b, self.dest)
        except OSError:
            self.counters["send_errors"] += 1


class ProtoMotive:
    """hhr.bridges.sims.motive_sim.MotiveSim (the simulated Motive that sends each NatNet version's real layout:
    labeled markers, marker sets, 4.1+ section sizes) fed with the world's poses, with SimMotive's faults."""

    def __init__(self, cfg: MotiveConfig, bridge: dict, rate_hz: float):
        from hhr.bridges.codecs import natnet
        from hhr.bridges.sims.motive_sim import MotiveSim, SimBody
        self.nn, self.cfg = natnet, cfg
        self.version = tuple(int(x) for x in cfg.natnet_version.split("."))
        ids = [int(k) for k, v in bridge.get("bodies", {}).items() if v == "ROBOT" and str(k).isdigit()]
        self.body_id = ids[0] if ids else 1
        group = bridge.get("multicast_group", "239.255.42.99")
        iface = bridge.get("interface", "0.0.0.0")
        self.dest = (group or iface, int(bridge.get("data_port", 1511)))
        cmd = (bridge.get("server_address") or "127.0.0.1", int(bridge.get("command_port", 1510)))
        self.sim = MotiveSim(self.dest, self.version, cmd, cfg.clock_hz, "y", cfg.app_name,
                             multicast_interface=iface if group and iface != "0.0.0.0" else "")
        self.sim.set_bodies([SimBody(self.body_id, cfg.body_name, cfg.markers)])
        self.sim.start()
        self.cmd = None   # its command channel is served on MotiveSim's own thread
        self.counters = {"frames_sent": 0, "send_errors": 0}
        self.silent_until = 0.0
        self.inject: list[bytes] = []
        self.frame_jump = 0

    def serve(self):
        pass

    def send(self, m, capture_mono_ns: int):
        if self.frame_jump:
            with self.sim._lock:
                self.sim.frames_sent += self.frame_jump
            self.frame_jump = 0
        if time.monotonic() < self.silent_until:
            with self.sim._lock:
                self.sim.frames_sent += 1   # Motive keeps capturing: its frame numbers run on
            return
        try:
            for raw in self.inject:
                self.sim.data.sendto(raw, self.sim.data_address)
            self.inject = []
            # the frame's exposure was at the world's capture instant
            self.sim.latency_s = max(0.0, (time.monotonic_ns() - capture_mono_ns) * 1e-9)
            self.sim.send_world({self.body_id: (tuple(m.pos), tuple(m.quat))}, bool(m.tracked), m.residual_m)
            self.counters["frames_sent"] += 1
        except OSError:
            self.counters["send_errors"] += 1

    def close(self):
        self.sim.close()


def make_motive(cfg: MotiveConfig, bridge: dict, rate_hz: float):
    """The simulated Motive: proto's MotiveSim (every NatNet version's layout) where it exists."""
    try:
        import hhr.bridges.sims.motive_sim  # noqa: F401
    except ImportError:
        return SimMotive(cfg, bridge, rate_hz)
    return ProtoMotive(cfg, bridge, rate_hz)


# ------------------------------------------------------------------ ODrives


class DriveHistory:
    """Where each axis of a drive was, by monotonic time, over the last ``keep_s``.

    The drives run on the wall clock; the world's ticks are bus time. A world that fell behind
    (a loaded host descheduled it) catches up by running its missed ticks at once, and each of
    those must see the arm where it was at that tick, not where the drive has taken it since
    (up to 0.37 rad in a 350 ms catch-up before this)."""

    def __init__(self, keep_s: float = 2.0):
        self.keep_s = keep_s
        self.t: list[float] = []
        self.pos: list[tuple[float, ...]] = []

    def record(self, now: float, axes) -> None:
        self.t.append(now)
        self.pos.append(tuple(a.pos for a in axes))
        if self.t[0] < now - 2 * self.keep_s:   # trimmed in batches: amortised O(1)
            cut = bisect.bisect_left(self.t, now - self.keep_s)
            del self.t[:cut], self.pos[:cut]

    def at(self, k: int, when: float) -> float | None:
        """Axis k's position at monotonic time ``when``, interpolated between the recorded steps;
        the newest at or after the last step (a world on time), the oldest before the first
        kept; None before anything was recorded."""
        if not self.t:
            return None
        i = bisect.bisect_right(self.t, when)
        if i >= len(self.t):
            return self.pos[-1][k]
        if i == 0:
            return self.pos[0][k]
        t0, t1 = self.t[i - 1], self.t[i]
        p0, p1 = self.pos[i - 1][k], self.pos[i][k]
        return p0 if t1 <= t0 else p0 + (p1 - p0) * (when - t0) / (t1 - t0)


class OdriveDevice:
    """One simulated ODrive (hhr.bridges.sims.odrive_sim) on a pty, served from the world's loop."""

    def __init__(self, link: str, tau_s: float):
        import termios
        import tty

        from hhr.bridges.sims import odrive_sim
        self.sim = odrive_sim.OdriveSim(tau_s)   # ODrive firmware 0.5.6's protocol and axis state machine
        self.history = DriveHistory()
        self.master, slave = os.openpty()
        tty.setraw(slave)
        termios.tcsetattr(slave, termios.TCSANOW, termios.tcgetattr(slave))
        self.slave = slave
        os.set_blocking(self.master, False)
        tmp = f"{link}.tmp{os.getpid()}"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, link)
        self.link = link

    def fileno(self):
        return self.master

    def step(self):
        """The drive's control loop up to now, and the replies that have gone out by now."""
        now = time.monotonic()
        self.sim.step(now)
        self.history.record(now, self.sim.axes)
        out = self.sim.take_output(now)
        if out:
            try:
                os.write(self.master, out)
            except OSError:
                pass

    def serve(self):
        """Take the bytes that arrived (called when the pty is readable)."""
        try:
            data = os.read(self.master, 4096)
        except (BlockingIOError, OSError):
            data = b""
        if data:
            self.sim.receive(data, time.monotonic())
        self.step()

    def close(self):
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        if os.path.lexists(self.link):
            os.unlink(self.link)


# ------------------------------------------------------------------ firmware boards


def nozzle_middle_m(first: int, last: int) -> float:
    """The middle of nozzles first..last of the inkjet's row, m from the row's centre
    (hhr.bridges.codecs.nozzles' geometry: 128 nozzles, 17.4 mm)."""
    from hhr.bridges.codecs import nozzles
    return 0.5 * (nozzles.nozzle_pos_m(first) + nozzles.nozzle_pos_m(last))


class Board:
    """hhr-fw-sim (the firmware core) on a pty, its pins wired to the world over --plant."""

    OUT = struct.Struct("<cqiBBHHIfBB")   # hhr-fw-sim's 'O' record (fw_sim.c usage text)

    def __init__(self, cfg: BoardConfig, bridge: dict, sock_dir: Path, log_dir: Path | None, fw_sim: str):
        self.cfg = cfg
        self.robot = bridge.get("robot", "single_axis")
        self.port = bridge.get("port", "")
        if not self.port:
            raise hcfg.ConfigError(f"{cfg.config}: no port")
        # the pins: a stream socket pair, the board's end inherited by hhr-fw-sim (--plant-fd)
        self.sock, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.setblocking(False)
        self.rx = b""
        args = [fw_sim, "--robot", self.robot, "--link", self.port, "--plant-fd", str(theirs.fileno()),
                "--drift-ppm", str(cfg.drift_ppm), "--imu-hz", str(cfg.imu_hz if cfg.imu else 0),
                "--unplug-ms", str(cfg.unplug_ms)]
        if log_dir is not None:
            args += ["--log", str(log_dir / f"fw-{cfg.name}.jsonl")]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=sys.stderr, text=True,
                                     pass_fds=(theirs.fileno(),))
        theirs.close()
        assert self.proc.stdout is not None   # piped
        line = self.proc.stdout.readline()
        if "device on" not in line:
            raise RuntimeError(f"hhr-fw-sim ({cfg.name}) did not start: {line!r}")
        self.carriage_m = None
        self.steps_per_m = None
        self.valve_events: list[tuple[int, bool]] = []   # (mono_ns the pin switched, state)
        self.servo_events: list[tuple[int, int, int]] = []  # (mono_ns, pulse0, pulse1)
        self.servo_angle = [0.0, 0.0]
        self.servo_target = [0.0, 0.0]
        self.pulses = (0, 0)
        self.valve = False
        self.valve_pin = False
        self.trigger_sent: bool | None = None
        self.trigger_next = 0.0
        self.counters = {"plant_in": 0, "plant_bad": 0, "send_errors": 0}

    def fileno(self):
        return self.sock.fileno()

    OUTBOX_MAX = 1 << 17   # 128 KiB: 4 s of 1 kHz IMU samples

    def _send(self, b: bytes):
        """To the board's pins, in order. What its socket cannot take now waits here (a world catching
        up on real time sends a stall's worth of IMU samples at once, more than a socket buffer holds:
        they used to be dropped, 130 samples in a drawing-hw run, a 132 ms hole the ESKF reset on)."""
        if not hasattr(self, "outbox"):
            self.outbox = bytearray()
        self.outbox += b
        self.flush()

    def flush(self):
        while self.outbox:
            try:
                n = self.sock.send(self.outbox)
            except BlockingIOError:
                break
            except OSError:
                self.counters["send_errors"] += 1  # the board stopped reading: its pins stay as they were
                self.outbox.clear()
                return
            del self.outbox[:n]
        if len(self.outbox) > self.OUTBOX_MAX:   # it has not read for seconds: the oldest are lost
            self.counters["send_errors"] += 1
            self.outbox.clear()

    def imu(self, mono_ns: int, accel, gyro):
        self._send(b"I" + struct.pack("<q6f", mono_ns, *accel, *gyro))

    def trigger(self, pressed: bool):
        mono = time.monotonic()
        if pressed != self.trigger_sent or mono >= self.trigger_next:
            self._send(b"T" + bytes([1 if pressed else 0]))
            self.trigger_sent, self.trigger_next = pressed, mono + 0.1

    def serve(self):
        try:
            self.rx += self.sock.recv(65536)
        except (BlockingIOError, OSError):
            return
        n = self.OUT.size
        while len(self.rx) >= n:
            b, self.rx = self.rx[:n], self.rx[n:]
            if b[:1] != b"O":
                self.counters["plant_bad"] += 1
                continue
            _, mono, steps, valve, _vib, p0, p1, _fires, spm, first, last = self.OUT.unpack(b)
            self.counters["plant_in"] += 1
            if self.robot == "inkjet":
                # the row has no carriage: the ink lands where the firing nozzles are (their middle);
                # between masks it stays where the last one was
                if first != 255:
                    self.carriage_m = nozzle_middle_m(first, last)
                elif self.carriage_m is None:
                    self.carriage_m = 0.0
            else:
                self.steps_per_m = spm
                self.carriage_m = steps / spm
            if bool(valve) != self.valve_pin:
                self.valve_pin = bool(valve)
                self.valve_events.append((mono, self.valve_pin))
            if (p0, p1) != self.pulses:
                self.pulses = (p0, p1)
                self.servo_events.append((mono, p0, p1))

    def valve_open(self, mono_ns: int) -> bool:
        """The valve as the solenoid follows its pin, valve_delay_s behind."""
        lag = int(self.cfg.valve_delay_s * 1e9)
        while self.valve_events and self.valve_events[0][0] + lag <= mono_ns:
            self.valve = self.valve_events.pop(0)[1]
        return self.valve

    def servos(self, mono_ns: int, dt: float) -> list[float]:
        """Where the hobby servos are: toward the pulse's angle after the dead time, slew-limited;
        without pulses (limp) they stay where they are."""
        dead = int(self.cfg.servo_dead_s * 1e9)
        while self.servo_events and self.servo_events[0][0] + dead <= mono_ns:
            _, p0, p1 = self.servo_events.pop(0)
            for i, pw in enumerate((p0, p1)):
                if pw:
                    self.servo_target[i] = (pw - 1500) / 636.62
        step = self.cfg.servo_rate_rps * dt
        for i in range(2):
            if self.pulses[i] or self.servo_events:
                d = self.servo_target[i] - self.servo_angle[i]
                self.servo_angle[i] += max(-step, min(step, d))
        return self.servo_angle

    def stop(self):
        from hhr.process import stop_child
        stop_child(self.proc)
        self.sock.close()


# ------------------------------------------------------------------ the world's devices


class Devices:
    """Every simulated device of one robot, and the world's view of their actuators."""

    def __init__(self, dcfg: DevicesConfig, world, sock_dir: Path, log_dir: Path | None, fw_sim: str):
        self.world = world
        self.wall_minus_mono_ns = time.time_ns() - time.monotonic_ns()
        self.motive = make_motive(dcfg.motive, _raw(dcfg.motive.natnet), world.cfg.mocap.rate_hz)
        self.boards: list[Board] = []
        self.drives: list[OdriveDevice] = []
        self.axes = []
        try:
            for b in dcfg.boards:
                self.boards.append(Board(b, _raw(b.config), sock_dir, log_dir, fw_sim))
            if dcfg.drives.config:
                od = _raw(dcfg.drives.config)
                ports = sorted({a["port"] for a in od.get("axes", [])})
                self.drives = [OdriveDevice(p, dcfg.drives.tau_s) for p in ports]
                for a in od.get("axes", []):
                    dev = self.drives[ports.index(a["port"])]
                    tpr = float(a.get("turns_per_rad", 1 / (2 * math.pi)))
                    k = int(a.get("axis", 0))
                    ax = (int(a.get("joint", 0)), dev.sim.axes[k], tpr, float(a.get("sign", 1.0)),
                          float(a.get("offset_turns", 0.0)), dev.history, k)
                    self.axes.append(ax)
                    # the arm where the world starts it (the drives were homed there)
                    j, axis, tpr, sign, off, _, _ = ax
                    axis.pos = axis.input_pos = off + sign * tpr * world.joints[j]
        except Exception:
            self.close()
            raise
        self.imu_board = next(b for b, c in zip(self.boards, dcfg.boards) if c.imu)
        self.counters = {"dropped": 0}
        self.last_good = list(world.joints)
        self.stall_s = 0.0   # fault: the world's loop stops this long at its next tick (a host that descheduled it)

    def mono_ns(self, utime: int) -> int:
        """CLOCK_MONOTONIC at the host wall-clock time utime (bus time)."""
        return utime * 1000 - self.wall_minus_mono_ns

    def fds(self):
        return [self.motive] * (self.motive.cmd is not None) + self.boards + self.drives

    def serve(self, ready=None):
        """Serve the devices whose sockets or ptys are readable (all when ready is None)."""
        for d in self.fds() if ready is None else ready:
            d.serve()

    def route(self, channel: str, m) -> str | None:
        """A message of the world: to its device (None), or the TRUTH_* channel it goes out on."""
        if channel == "JOINT_STATE":
            return "TRUTH_JOINT_STATE"  # where the joints really are (the devices report their own view)
        if channel == "IMU":
            self.imu_board.imu(self.mono_ns(m.utime), m.accel, m.gyro)
        elif channel.startswith("MOCAP_"):
            self.motive.send(m, self.mono_ns(m.utime))
        elif channel == "TRIGGER":
            for b in self.boards:
                if b.robot != "servos":
                    b.trigger(bool(m.pressed))
        elif channel.startswith("TRUTH_"):
            return channel
        else:
            self.counters["dropped"] += 1  # nothing else of the world's reaches the bus
        return None

    def actuate(self, world: World) -> None:
        """World.devices hook: the robot's joints and valve from what the devices did."""
        mono = self.mono_ns(world.utime)
        prev = list(world.joints)
        for d in self.drives:
            d.step()
        when = mono * 1e-9   # this tick's moment: in the past while the world catches up
        for j, axis, tpr, sign, off, history, k in self.axes:
            pos = history.at(k, when)
            world.joints[j] = ((axis.pos if pos is None else pos) - off) / (sign * tpr)
        for b in self.boards:
            if b.robot == "servos":
                for j, a in zip(b.cfg.servo_joints, b.servos(mono, world.dt)):
                    if j < len(world.joints):
                        world.joints[j] = a
            else:
                if b.carriage_m is not None:
                    world.joints[0] = b.carriage_m
                world.valve_open = b.valve_open(mono)
        r = world.cfg.robot
        if r.kind == "five_axis":
            free = list(world.joints)
            # the arms' mechanical stops (drives know no joint limits), and a pose the linkage cannot
            # take (the forearms would have to stretch) is where it jams: it stays at the last one
            world.joints[:] = [min(max(a, lo), hi) for a, lo, hi in zip(world.joints, r.joint_min, r.joint_max)]
            # (checked where the world computes the tip, at its joint rate: the FK costs ~0.2 ms)
            if world.tip_fk is not None and world.tick % world.joint_every == 0:
                try:
                    world.tip_fk(world.joints)
                    self.last_good = list(world.joints)
                except ValueError:
                    world.joints[:] = self.last_good
                    self.counters["linkage_jammed"] = self.counters.get("linkage_jammed", 0) + 1
            self.hold_drives(world, free, prev)
        world.joint_vel = [(a - p) / world.dt for a, p in zip(world.joints, prev)]

    def hold_drives(self, world, free, prev):
        """A stop or a jammed linkage holds the motor too: the drive's encoder is on its shaft, so
        what an ODrive reports (encoder.pos_estimate, vel_estimate: the f reply) is where its arm
        is, not where its position loop would have taken a free shaft. (Before, the drive went on
        to its setpoint and reported it: JOINT_STATE said the arm was at its command while the
        world held it at the stop or the jam, up to 1 rad away in an old bench-hil log.) The loop
        keeps its setpoint and pushes on, as 0.5.6's does against a stop."""
        for j, axis, tpr, sign, off, _, _ in self.axes:
            if world.joints[j] != free[j]:
                axis.pos = off + sign * tpr * world.joints[j]
                axis.vel = sign * tpr * (world.joints[j] - prev[j]) / world.dt
                self.counters["drive_held"] = self.counters.get("drive_held", 0) + 1

    def close(self):
        for b in self.boards:
            b.stop()
        for d in self.drives:
            d.close()
        if hasattr(self.motive, "close"):
            self.motive.close()


# ------------------------------------------------------------------ the program


def build_parser():
    from hhr import process
    p = process.parser("hhr-sim-hw", __doc__, config_help="TOML world config (as hhr-sim's)")
    p.add_argument("--devices", required=True, help="TOML: the robot's devices and the bridge configs that say where")
    p.add_argument("--write-overlay", metavar="DIR",
                   help="write the overlay that points the rig's bridges at the simulated devices into DIR, then exit")
    p.add_argument("--duration", type=float, help="stop after this many seconds (default: $HHR_SIM_DURATION or forever)")
    p.add_argument("--fw-sim", default="hhr-fw-sim", help="the firmware simulator (default: hhr-fw-sim on PATH)")
    p.add_argument("--quiet", action="store_true", help="no summary on stderr")
    from hhr.sim import ready
    ready.add_options(p, "the world starts (the devices run meanwhile)")
    return p


def load_devices(path: str) -> DevicesConfig:
    return hcfg.load(DevicesConfig, _repo_path(path))


def main(argv=None, bus=None) -> int:
    from hhr import process
    return process.main("hhr-sim-hw", build_parser(), run, argv, bus)


def run(proc, args) -> int:
    from hhr.sim.process import _env_float
    from hhr.sim.world import SimConfig, World
    dcfg = load_devices(args.devices)
    if args.write_overlay:
        for name, f in write_overlay(dcfg, Path(args.write_overlay).resolve()).items():
            print(f"hhr-sim-hw: wrote {f}")
        return 0
    cfg = hcfg.load(SimConfig, args.config, args.set)
    from hhr.sim import ready
    wait_for = ready.names_from_args(args)
    duration = args.duration if args.duration is not None else _env_float("HHR_SIM_DURATION", None)
    # bus time is the host clock: the world starts then (after settle_s), on a whole IMU tick
    dt_us = round(1e6 / cfg.imu.rate_hz)
    cfg.start_utime = (time.time_ns() // 1000 + round(dcfg.settle_s * 1e6)) // dt_us * dt_us
    world = World(cfg)
    # the simulated hardware keeps real time on a loaded host: a world that fell behind the wall
    # clock would stamp its IMU and mocap in the past of the devices' (host-clock) reports
    proc.request_realtime(dcfg.realtime_priority, "the world may fall behind real time on a loaded host")
    overlay = os.environ.get(hcfg.OVERLAY_ENV)
    sock_dir = Path(overlay) if overlay else Path(os.environ.get("HHR_RUN_DIR", "."))
    log_dir = Path(os.environ["HHR_RUN_DIR"]) if os.environ.get("HHR_RUN_DIR") else None
    try:
        devices = Devices(dcfg, world, sock_dir, log_dir, args.fw_sim)
    except (hcfg.ConfigError, RuntimeError, OSError) as e:
        return proc.fail(str(e))
    world.devices = devices
    # the world's clock starts now that its devices are up (starting the boards takes a while)
    cfg.start_utime = (time.time_ns() // 1000 + round(dcfg.settle_s * 1e6)) // dt_us * dt_us
    world.utime = cfg.start_utime
    from hhr import msgs
    bus = proc.open_bus(args.lcm_url)
    # the person watches the display: the steer hand follows the planner's target
    bus.subscribe("EE_TARGET", msgs.ee_target2_t, world.on_ee_target)
    wait = ready.ReadyWait(bus, wait_for, args.wait_timeout, "hhr-sim-hw") if wait_for else None
    faults = FaultControl(devices)
    signal.signal(signal.SIGUSR1, lambda *_: faults.next())
    print(f"hhr-sim-hw: world at bus time {cfg.start_utime}; Motive on {devices.motive.dest[0]}:"
          f"{devices.motive.dest[1]}; boards " + ", ".join(f"{b.cfg.name}={b.port}" for b in devices.boards)
          + ("; ODrives " + ", ".join(d.link for d in devices.drives) if devices.drives else ""), flush=True)
    n_ticks = None if duration is None else round(duration * cfg.imu.rate_hz)
    fds = devices.fds() + [bus]
    # settling (and waiting for the rig): the devices run, the world waits
    while not proc.stopped and (time.time_ns() // 1000 < cfg.start_utime or (wait is not None and not wait.poll())):
        r, _, _ = select.select(fds, [], [], 0.002)
        devices.serve([f for f in r if f is not bus])
        bus.drain(0)
    if time.time_ns() // 1000 > cfg.start_utime + dt_us:   # the rig took longer than settle_s: start now
        cfg.start_utime = -(-(time.time_ns() // 1000) // dt_us) * dt_us
        world.utime = cfg.start_utime
        print(f"hhr-sim-hw: the world starts at bus time {cfg.start_utime}", file=sys.stderr, flush=True)
    wall0 = time.monotonic() - (time.time_ns() // 1000 - cfg.start_utime) * 1e-6
    lag_max, behind = 0.0, 0
    try:
        while not proc.stopped and (n_ticks is None or world.tick < n_ticks):
            for channel, m in world.step():
                out = devices.route(channel, m)
                if out is not None:
                    bus.publish(out, m)
            if devices.stall_s:   # fault world_stall: this process gets no CPU for a while, then catches up
                time.sleep(devices.stall_s)
                devices.stall_s = 0.0
            due = wall0 + world.t
            while True:
                left = due - time.monotonic()
                r, _, _ = select.select(fds, [], [], max(0.0, left))
                devices.serve([f for f in r if f is not bus])
                if bus in r:
                    bus.drain(0)
                if left <= 0:
                    break
            late = time.monotonic() - due
            if late > 0.005:
                behind += 1
                lag_max = max(lag_max, late)
    finally:
        devices.close()
    if not args.quiet:
        waited = "" if wait is None or not (wait.heard or wait.timed_out or wait.failed or wait.not_run) else \
            f"; {wait.message() or ', '.join(wait.heard) + ' reported'} after {wait.waited_s:.1f} s"
        print(f"hhr-sim-hw: {world.t:.2f} s{waited}; lag max {lag_max * 1e3:.0f} ms ({behind} ticks > 5 ms late); "
              f"world {world.counters}; motive {devices.motive.counters}; "
              + "; ".join(f"{b.cfg.name} {b.counters}" for b in devices.boards), file=sys.stderr)
    return 0


class FaultControl:
    """Device faults on SIGUSR1, from the file $HHR_RUN_DIR/faults (one per line, the next one per signal):
    ``natnet_silent S`` (Motive sends nothing for S seconds), ``natnet_malformed`` (one truncated
    frame), ``natnet_jump N`` (frame numbers jump by N), ``odrive_error AXIS`` (the first drive's
    axis AXIS reports a motor error and disarms), ``odrive_clear AXIS`` (a person clears that
    axis's error at the drive), ``odrive_report`` (each simulated ODrive's state and the
    setpoints it received, to $HHR_RUN_DIR/odrive-report.json), ``world_stall MS`` (the world's loop
    stops for MS ms, as a loaded host deschedules it, then catches up on real time)."""

    def __init__(self, devices: Devices):
        self.devices = devices

    def next(self):
        path = Path(os.environ.get("HHR_RUN_DIR", ".")) / "faults"
        try:
            lines = [ln.split() for ln in path.read_text().splitlines() if ln.strip()]
        except OSError:
            return
        if not lines:
            return
        cmd, *rest = lines[0]
        path.write_text("".join(" ".join(ln) + "\n" for ln in lines[1:]))
        m = self.devices.motive
        if cmd == "natnet_silent":
            m.silent_until = time.monotonic() + float(rest[0])
        elif cmd == "natnet_malformed":
            good = encode_frame(1, [], 0.0, (0, 0, 0), m.version)  # a valid frame of its version, then cut
            m.inject.append(good[:len(good) // 2])  # cut in the middle: its counts promise more
        elif cmd == "natnet_jump":
            m.frame_jump += int(rest[0])
        elif cmd == "odrive_error" and self.devices.drives:
            ax = self.devices.drives[0].sim.axes[int(rest[0])]
            ax.error |= 0x40  # AXIS_ERROR_MOTOR_FAILED (0.5.6): the axis disarms at its next cycle
        elif cmd == "odrive_clear" and self.devices.drives:
            # a person clears it at the drive (odrivetool's dump_errors(odrv, True): axis.error = 0)
            self.devices.drives[0].sim.axes[int(rest[0])].error = 0
        elif cmd == "world_stall":
            self.devices.stall_s = float(rest[0]) * 1e-3
        elif cmd == "odrive_report":
            # what reached each simulated ODrive (setpoints per axis and when the last came, host
            # monotonic time), for tests that observe the bridge at the wire
            import json
            rep = [dict(d.sim.report(), link=d.link, mono_now=time.monotonic()) for d in self.devices.drives]
            out = Path(os.environ.get("HHR_RUN_DIR", ".")) / "odrive-report.json"
            out.with_suffix(".tmp").write_text(json.dumps(rep))
            os.replace(out.with_suffix(".tmp"), out)
        print(f"hhr-sim-hw: fault {' '.join([cmd, *rest])}", file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
