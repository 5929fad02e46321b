"""hhr-natnet: OptiTrack NatNet rigid bodies -> MOCAP_<BODY> (hhr.rigid_body_t) on the bus.

Listens for Motive's frame-of-data packets (multicast by default), maps
rigid-body ids to body names from the config, changes Motive's frame to the
hhr world frame (z up), and publishes each body with its capture time
(receive time minus the server's own exposure-to-transmit latency) and its
receive time. A driver: "now" is the host clock. Malformed packets are
counted and reported in RIG_STATUS, never passed on.
"""
from __future__ import annotations

import argparse
import select
import signal
import socket
import struct
import sys
import time
from dataclasses import dataclass, field

from hhr import config as cfgmod
from hhr.bridges import natnet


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
    process: str = "natnet"

    def validate(self):
        if self.up_axis not in ("y", "z"):
            raise ValueError(f"up_axis: must be 'y' or 'z', got {self.up_axis!r}")
        if not 0 < self.data_port < 65536:
            raise ValueError(f"data_port: {self.data_port} is not a port")
        if self.hires_clock_hz <= 0:
            raise ValueError("hires_clock_hz: must be > 0")
        try:
            tuple(int(x) for x in self.natnet_version.split("."))
        except ValueError:
            raise ValueError(f"natnet_version: expected like '3.1', got {self.natnet_version!r}") from None
        for k, v in self.bodies.items():
            if not k.isdigit() or not isinstance(v, str) or not v:
                raise ValueError(f"bodies: expected \"<rigid body id>\" = \"NAME\", got {k!r} = {v!r}")


def open_socket(cfg: NatNetConfig) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    if cfg.multicast_group:
        s.bind(("", cfg.data_port))
        mreq = struct.pack("4s4s", socket.inet_aton(cfg.multicast_group), socket.inet_aton(cfg.interface))
        s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
    else:
        s.bind((cfg.interface, cfg.data_port))
    s.setblocking(False)
    return s


class NatNetBridge:
    def __init__(self, cfg: NatNetConfig, bus):
        from hhr import msgs
        from hhr.bus import StatusReporter
        self.cfg, self.bus, self.msgs = cfg, bus, msgs
        self.version = tuple(int(x) for x in cfg.natnet_version.split("."))
        self.names = {int(k): v for k, v in cfg.bodies.items()}
        self.status = StatusReporter(bus, cfg.process)
        self.last_frame: int | None = None

    def on_packet(self, data: bytes, recv_us: int):
        try:
            f = natnet.parse_packet(data, self.version)
        except natnet.NatNetError as e:
            self.status.count("bad_packets")
            self.status.message = f"malformed NatNet packet: {e}"
            return
        if f is None:
            self.status.count("other_packets")
            return
        self.status.count("frames_in")
        if self.last_frame is not None and f.frame_number > self.last_frame + 1:
            self.status.count("frames_missed", f.frame_number - self.last_frame - 1)
        self.last_frame = f.frame_number
        latency_us = self.cfg.fixed_latency_us
        if f.stamp_transmit > f.stamp_mid_exposure > 0:
            latency_us += (f.stamp_transmit - f.stamp_mid_exposure) / self.cfg.hires_clock_hz * 1e6
        for rb in f.bodies:
            name = self.names.get(rb.id)
            if name is None:
                self.status.count("unknown_bodies")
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hhr-natnet", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", help="TOML config (e.g. config/robots/natnet.toml)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    ap.add_argument("--lcm-url", help="LCM URL (default $LCM_DEFAULT_URL)")
    a = ap.parse_args(argv)
    try:
        cfg = cfgmod.load(NatNetConfig, a.config, a.set)
    except cfgmod.ConfigError as e:
        print(f"hhr-natnet: {e}", file=sys.stderr)
        return 2
    from hhr.bus import Bus
    try:
        bus = Bus(a.lcm_url, name=cfg.process)
        sock = open_socket(cfg)
    except (RuntimeError, OSError) as e:
        print(f"hhr-natnet: {e}", file=sys.stderr)
        return 1
    bridge = NatNetBridge(cfg, bus)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    print(f"hhr-natnet: listening on {cfg.multicast_group or cfg.interface}:{cfg.data_port}", flush=True)
    while not stop:
        r, _, _ = select.select([sock], [], [], 0.1)
        if not r:
            bridge.status.maybe_publish(time.time_ns() // 1000)
            continue
        while True:
            try:
                data = sock.recv(65536)
            except BlockingIOError:
                break
            bridge.on_packet(data, time.time_ns() // 1000)
    sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
