"""hhr-natnet: OptiTrack NatNet rigid bodies -> MOCAP_<BODY> (hhr.rigid_body_t) on the bus.

Listens for Motive's frame-of-data packets (multicast by default), changes
Motive's frame to the hhr world frame (z up), and publishes each rigid body
as MOCAP_<NAME> with its capture time (receive time minus the server's own
exposure-to-transmit latency) and its receive time.

Names: with ``server_address`` set, the bridge uses NatNet's command channel
(NAT_CONNECT -> server info: NatNet version and clock rate; NAT_REQUEST_MODELDEF
-> the rigid bodies' names and ids, requested again when a frame says the
models changed). ``bodies`` maps a Motive streaming id ("1") or a Motive
rigid-body name ("Robot") to the hhr name; with ``use_server_names`` any
other body the server names goes out under its own name (upper case, A-Z 0-9 _).
Without a server address, only ids from ``bodies`` are published, and the
version and clock rate come from the config.

NatNet 3.0, 3.1, 4.0, 4.1 and 4.2 frames are read by their own layouts (natnet.py).
The version is the server's (from its server info: with ``server_address``
set, no frame is read before it arrives), else ``natnet_version``;
``--natnet-version`` fixes it whatever the server says.

A driver: "now" is the host clock. Packets that cannot be read are counted by
reason (``bad_packets`` and ``bad_packets:<reason>`` in RIG_STATUS), never
passed on.
"""
from __future__ import annotations

import re
import select
import socket
import struct
import sys
import time
from dataclasses import dataclass, field

from hhr import config as cfgmod
from hhr.bridges.codecs import natnet


@dataclass
class NatNetConfig:
    multicast_group: str = "239.255.42.99"   # Motive's default; "" to receive unicast
    data_port: int = 1511                     # Motive's default data port
    interface: str = "0.0.0.0"                # local address to listen on / join the group with
    natnet_version: str = "3.1"               # the server's NatNet version (Motive 2.2+: 3.1)
    up_axis: str = "y"                        # Motive's streaming up axis
    hires_clock_hz: float = 1e7               # the server's high-resolution clock (ServerInfo)
    fixed_latency_us: int = 0                 # added to the measured latency (network, Motive < 2.2: all of it)
    bodies: dict = field(default_factory=lambda: {"1": "ROBOT", "2": "HEADSET", "3": "TARGET"})
    server_address: str = ""                  # Motive's address for the command channel; "" for none
    command_port: int = 1510                  # Motive's default command port
    command_retry_s: float = 1.0              # resend an unanswered request this often (also the keep-alive)
    use_server_names: bool = True             # publish bodies the server names but `bodies` does not map
    process: str = "natnet"
    receive_stamp: str = "kernel"             # a frame's receive time: "kernel" (SO_TIMESTAMPNS) or "read" (when read)
    realtime_priority: int = 0                # > 0: SCHED_FIFO at this priority if the machine permits (1-99)

    def validate(self):
        if self.up_axis not in ("y", "z"):
            raise ValueError(f"up_axis: must be 'y' or 'z', got {self.up_axis!r}")
        if not 0 < self.data_port < 65536:
            raise ValueError(f"data_port: {self.data_port} is not a port")
        if self.hires_clock_hz <= 0:
            raise ValueError("hires_clock_hz: must be > 0")
        try:
            v = tuple(int(x) for x in self.natnet_version.split("."))[:2]
        except ValueError:
            raise ValueError(f"natnet_version: expected like '3.1', got {self.natnet_version!r}") from None
        if v not in natnet.SUPPORTED_VERSIONS:
            raise ValueError(f"natnet_version: {self.natnet_version!r} is not one of "
                             + ", ".join(f"{a}.{b}" for a, b in natnet.SUPPORTED_VERSIONS))
        for k, v in self.bodies.items():
            if not k or not isinstance(v, str) or not re.fullmatch(r"[A-Z0-9_]+", v):
                raise ValueError(f"bodies: expected \"<rigid body id or Motive name>\" = \"NAME\" "
                                 f"(NAME in A-Z 0-9 _), got {k!r} = {v!r}")
        if not 0 < self.command_port < 65536:
            raise ValueError(f"command_port: {self.command_port} is not a port")
        if self.command_retry_s <= 0:
            raise ValueError("command_retry_s: must be > 0")
        if self.receive_stamp not in ("kernel", "read"):
            raise ValueError(f"receive_stamp: 'kernel' or 'read', got {self.receive_stamp!r}")
        if not 0 <= self.realtime_priority <= 99:
            raise ValueError(f"realtime_priority: 0 (off) or 1-99, got {self.realtime_priority}")


def hhr_name(motive_name: str) -> str:
    """A Motive rigid-body name as an hhr body name: upper case, runs of other characters as _."""
    return re.sub(r"[^A-Z0-9]+", "_", motive_name.upper()).strip("_") or "UNNAMED"


# Linux's SO_TIMESTAMPNS (= SCM_TIMESTAMPNS; the generic value, which the Python socket module does
# not name): a struct timespec of CLOCK_REALTIME in each datagram's ancillary data
SO_TIMESTAMPNS = 35
_STAMP_SPACE = socket.CMSG_SPACE(16)


def recv_stamped(s: socket.socket) -> tuple[bytes, int, bool]:
    """One datagram, the time it reached the host in us (the kernel's stamp where there is one, else
    now), and whether the stamp is the kernel's. Raises BlockingIOError when none is waiting.
    The kernel's stamp is CLOCK_REALTIME, the clock of ``time.time_ns()`` and so of bus time."""
    data, anc, _flags, _addr = s.recvmsg(65536, _STAMP_SPACE)
    for level, kind, d in anc:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(d) >= 16:
            sec, nsec = struct.unpack("qq", d[:16])
            return data, sec * 1_000_000 + nsec // 1000, True
    return data, time.time_ns() // 1000, False


READ_LATE_US = 10_000   # a frame read this long after it arrived is counted (read_late_10ms)


def kernel_stamps(s: socket.socket, cfg: NatNetConfig) -> None:
    """Ask the kernel to stamp each datagram as it arrives: a late read no longer makes a late pose."""
    if cfg.receive_stamp != "kernel":
        return
    try:
        s.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    except OSError:
        pass   # recv_stamped falls back to the time of the read (counted: recv_stamp_missing)


def open_command_socket(cfg: NatNetConfig) -> socket.socket | None:
    """The command channel's socket: requests go to the server's command port, replies come back here."""
    if not cfg.server_address:
        return None
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
    s.bind((cfg.interface, 0))
    kernel_stamps(s, cfg)
    s.setblocking(False)
    return s


def open_socket(cfg: NatNetConfig) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    if cfg.multicast_group:
        s.bind(("", cfg.data_port))
        mreq = struct.pack("4s4s", socket.inet_aton(cfg.multicast_group), socket.inet_aton(cfg.interface))
        s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
    else:
        s.bind((cfg.interface, cfg.data_port))
    kernel_stamps(s, cfg)
    s.setblocking(False)
    return s


class NatNetBridge:
    def __init__(self, cfg: NatNetConfig, bus, version_override: tuple[int, int] | None = None):
        from hhr import msgs
        from hhr.bus import StatusReporter
        self.cfg, self.bus, self.msgs = cfg, bus, msgs
        # (validate() checked the configured version; check_version makes both a (major, minor))
        self.version = natnet.check_version(cfg.natnet_version.split("."))
        self.version_override = version_override
        if version_override is not None:
            self.version = natnet.check_version(version_override)
        self.clock_hz = cfg.hires_clock_hz
        self.by_id = {int(k): v for k, v in cfg.bodies.items() if k.isdigit()}
        self.by_motive_name = {k: v for k, v in cfg.bodies.items() if not k.isdigit()}
        self.names = dict(self.by_id)
        self.status = StatusReporter(bus, cfg.process)
        self.last_frame: int | None = None
        self.server: natnet.ServerInfo | None = None
        self.models: natnet.ModelDefs | None = None
        self.want_models = True
        self.next_request = 0.0

    # ------------------------------------------------------------ command channel
    def request(self, mono: float) -> bytes | None:
        """The request to send now on the command channel, if one is due."""
        if mono < self.next_request:
            return None
        self.next_request = mono + self.cfg.command_retry_s
        if self.server is None:
            self.status.count("connect_requests")
            return natnet.encode_request(natnet.NAT_CONNECT, "Ping")
        if self.want_models:
            self.status.count("model_requests")
            return natnet.encode_request(natnet.NAT_REQUEST_MODELDEF)
        return natnet.encode_request(natnet.NAT_KEEPALIVE)

    def on_command_reply(self, data: bytes, recv_us: int):
        try:
            r = natnet.parse_command_reply(data, self.version)
        except natnet.NatNetError as e:
            self.status.count("bad_command_replies")
            self.status.message = f"malformed NatNet command reply: {e}"
            return
        if isinstance(r, natnet.ServerInfo):
            self.server = r
            self.status.count("server_info")
            said = (int(r.natnet_version[0]), int(r.natnet_version[1]))
            if self.version_override is not None:
                if said != self.version:
                    self.status.message = (f"the server streams NatNet {said[0]}.{said[1]}, "
                                           f"--natnet-version {self.version[0]}.{self.version[1]} is used")
            elif said[0] > 0:
                self.version = said
                if said not in natnet.SUPPORTED_VERSIONS:
                    self.status.message = f"the server streams NatNet {said[0]}.{said[1]}, which hhr-natnet cannot read"
            if r.hires_clock_hz:
                self.clock_hz = float(r.hires_clock_hz)
            self.next_request = 0.0  # ask for the models at once
        elif isinstance(r, natnet.ModelDefs):
            self.models = r
            self.want_models = False
            self.status.count("model_defs")
            self.names = self.resolve(r)
            self.status.counters["bodies_defined"] = len(r.bodies)
            self.status.message = ""
        self.status.maybe_publish(recv_us)

    def resolve(self, models: natnet.ModelDefs) -> dict[int, str]:
        """id -> hhr name: the config's ids, then its Motive names, then the server's own names."""
        names = dict(self.by_id)
        for rb in models.bodies:
            if rb.id in names:
                continue
            if rb.name in self.by_motive_name:
                names[rb.id] = self.by_motive_name[rb.name]
            elif self.cfg.use_server_names:
                names[rb.id] = hhr_name(rb.name)
        return names

    def summary(self) -> str:
        if self.server is None:
            return ""
        v = ".".join(str(x) for x in self.server.natnet_version[:2])
        return (f"{self.server.app_name} (NatNet {v}, clock {self.clock_hz:.0f} Hz): " +
                ", ".join(f"{i}={n}" for i, n in sorted(self.names.items())))

    def on_packet(self, data: bytes, recv_us: int):
        if self.cfg.server_address and self.server is None and self.version_override is None:
            # the layout depends on the version, which the server has not told yet: read nothing
            self.status.count("packets_before_server_info")
            self.status.message = (f"frames arrive but {self.cfg.server_address}:{self.cfg.command_port} has not "
                                   "answered with its NatNet version yet; not read until it does "
                                   "(--natnet-version X.Y reads them without it)")
            self.status.maybe_publish(recv_us)
            return
        try:
            f = natnet.parse_packet(data, self.version)
        except natnet.NatNetError as e:
            self.status.count("bad_packets")
            self.status.count(f"bad_packets:{e.reason}")
            self.status.message = f"NatNet {self.version[0]}.{self.version[1]} packet not read: {e}"
            self.status.maybe_publish(recv_us)
            return
        if f is None:
            self.status.count("other_packets")
            return
        self.status.count("frames_in")
        if f.models_changed and not self.want_models:
            self.want_models = True  # Motive added, removed or renamed a body: ask again
            self.next_request = 0.0
            self.status.count("models_changed")
        if self.last_frame is not None and f.frame_number > self.last_frame + 1:
            self.status.count("frames_missed", f.frame_number - self.last_frame - 1)
        self.last_frame = f.frame_number
        latency_us = float(self.cfg.fixed_latency_us)
        if f.stamp_transmit > f.stamp_mid_exposure > 0:
            latency_us += (f.stamp_transmit - f.stamp_mid_exposure) / self.clock_hz * 1e6
        for rb in f.bodies:
            name = self.names.get(rb.id)
            if name is None:
                self.status.count("unknown_bodies")
                if not self.want_models and self.models is not None:
                    # Motive flags a model change in a few frames only; over UDP all of them can be
                    # lost. A body the definitions do not name says the same: ask again (at most once
                    # per command_retry_s, the request's own pacing)
                    self.want_models = True
                    self.status.count("models_unknown_body")
                continue
            pos, quat = natnet.to_world(rb.pos, rb.quat_xyzw, self.cfg.up_axis)
            m = self.msgs.rigid_body_t()
            m.utime = int(recv_us - latency_us)
            m.utime_recv = recv_us
            m.body = name
            m.pos, m.quat = list(pos), list(quat)
            m.tracked = rb.tracked
            m.residual_m = rb.mean_error_m
            self.bus.publish(f"MOCAP_{name}", m)
            self.status.count("bodies_out" if rb.tracked else "bodies_untracked")
        self.status.maybe_publish(recv_us)


def main(argv=None, bus=None) -> int:
    from hhr import process
    ap = process.parser("hhr-natnet", __doc__, config_help="TOML config (e.g. config/robots/natnet.toml)")
    ap.add_argument("--natnet-version", metavar="MAJOR.MINOR",
                    help="read frames in this NatNet version's layout whatever the server says "
                         f"(one of {', '.join(f'{a}.{b}' for a, b in natnet.SUPPORTED_VERSIONS)})")
    return process.main("hhr-natnet", ap, run, argv, bus)


def run(proc, a) -> int:
    cfg = cfgmod.load(NatNetConfig, a.config, a.set)
    override = None
    if a.natnet_version is not None:
        try:
            override = natnet.check_version(tuple(int(x) for x in a.natnet_version.split(".")))
        except (ValueError, natnet.NatNetError) as e:
            raise cfgmod.ConfigError(f"--natnet-version {a.natnet_version!r}: {e}") from None
    rt = proc.request_realtime(cfg.realtime_priority)   # before the bus: liblcm's threads inherit it
    bus = proc.open_bus(a.lcm_url, name=cfg.process)
    try:
        sock = open_socket(cfg)
        cmd = open_command_socket(cfg)
    except OSError as e:
        return proc.fail(str(e))
    bridge = NatNetBridge(cfg, bus, override)
    bridge.status.counters["rt_priority"] = rt
    print(f"hhr-natnet: listening on {cfg.multicast_group or cfg.interface}:{cfg.data_port}"
          + (f", commands to {cfg.server_address}:{cfg.command_port}" if cmd else ""), flush=True)
    told = ""
    while not proc.stopped:
        if cmd is not None:
            req = bridge.request(time.monotonic())
            if req is not None:
                try:
                    cmd.sendto(req, (cfg.server_address, cfg.command_port))
                except OSError as e:  # no route yet: try again at the next retry
                    bridge.status.count("command_send_errors")
                    bridge.status.message = f"command channel: {e}"
        socks = [sock] + ([cmd] if cmd is not None else [])
        r, _, _ = select.select(socks, [], [], min(0.1, cfg.command_retry_s))
        if not r:
            bridge.status.maybe_publish(time.time_ns() // 1000)
            continue
        for s in r:
            while True:
                try:
                    data, recv_us, kernel = recv_stamped(s)
                except BlockingIOError:
                    break
                except OSError as e:  # e.g. ICMP port unreachable from a server not yet up
                    bridge.status.count("command_send_errors")
                    bridge.status.message = f"command channel: {e}"
                    break
                if kernel:
                    if s is sock and time.time_ns() // 1000 - recv_us > READ_LATE_US:
                        bridge.status.count("read_late_10ms")   # what the stamp at the read would have cost
                elif cfg.receive_stamp == "kernel":
                    bridge.status.count("recv_stamp_missing")   # stamped at the read: late under load
                if s is sock:
                    bridge.on_packet(data, recv_us)
                else:
                    bridge.on_command_reply(data, recv_us)
        if bridge.summary() != told:
            told = bridge.summary()
            print(f"hhr-natnet: {told}", flush=True)
    if cmd is not None:
        cmd.close()
    sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
