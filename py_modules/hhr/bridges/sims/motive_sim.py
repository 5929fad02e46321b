"""A simulated OptiTrack Motive: the NatNet server side, over real UDP, in the published layouts.

Imitates Motive 3.1 streaming NatNet 4.1 by default; any of NatNet 3.0, 3.1, 4.0, 4.1, 4.2
(``natnet_version``) with the frame and model-definition layout of that version
(see natnet.parse_packet). What it does, as Motive does:

* command channel (a UDP port of its own, ``command_port``): NAT_CONNECT -> NAT_SERVERINFO (application
  name and version, NatNet version, high-resolution clock rate, data port and multicast group);
  NAT_REQUEST_MODELDEF -> NAT_MODELDEF (a marker set per body, the rigid bodies; 4.2: with their
  rotation); NAT_KEEPALIVE -> nothing; anything else -> NAT_UNRECOGNIZED_REQUEST.
* data stream: ``send_frame`` / ``send_world`` send one frame of data to ``data_address`` (unicast, or a
  multicast group): per body a marker set and its markers as labeled markers (Motive's default streaming
  settings), ``unlabeled_markers`` stray markers, the rigid bodies, the mid-exposure / received / transmit
  stamps of its own clock (``latency_s`` from exposure to transmit), and the "tracked models changed"
  flag on the frames after ``set_bodies`` changed the model list.

Public API (stable; used by hhr-sim's hardware-interface mode)::

    from hhr.bridges.sims.motive_sim import MotiveSim, SimBody
    with MotiveSim(data_address=("127.0.0.1", 1511), natnet_version=(4, 1)) as motive:
        motive.set_bodies([SimBody(1, "Robot")])
        motive.send_world({1: (pos_xyz_m, quat_wxyz)})   # a pose in the hhr world frame (z up)
        motive.command_port                              # where hhr-natnet's server_address/command_port go

Not imitated: Motive's string commands (NAT_REQUEST), skeletons, assets, force plates and devices in the
stream (the parser's tests build those), multicast-as-broadcast, unicast subscription.
"""
from __future__ import annotations

import socket
import struct
import threading
import time
from dataclasses import dataclass

from hhr.bridges.codecs import natnet as nn

MOTIVE_VERSION = {(3, 0): (2, 0, 0, 0), (3, 1): (2, 2, 0, 0), (4, 0): (3, 0, 0, 0), (4, 1): (3, 1, 0, 0),
                  (4, 2): (3, 1, 0, 0)}   # the Motive release reported with each NatNet version


@dataclass
class SimBody:
    id: int                          # Motive's streaming id
    name: str                        # Motive's rigid-body name
    markers: int = 4                 # markers of the body, streamed as labeled markers around it
    marker_radius_m: float = 0.03
    marker_size_m: float = 0.014


class MotiveSim:
    """A NatNet server on real sockets. ``send_*`` may be called from any thread; the command channel is
    answered on a thread of its own from ``start()`` (or ``with``) until ``close()``."""

    def __init__(self, data_address: tuple[str, int] = ("239.255.42.99", 1511), natnet_version=(4, 1),
                 command_address: tuple[str, int] = ("127.0.0.1", 0), clock_hz: int = 10_000_000,
                 up_axis: str = "y", app_name: str = "Motive", app_version: tuple | None = None,
                 latency_s: float = 0.004, unlabeled_markers: int = 2, multicast_ttl: int = 1,
                 multicast_interface: str = ""):
        self.version = nn.check_version(natnet_version)
        self.data_address = (data_address[0], int(data_address[1]))
        self.clock_hz, self.up_axis, self.app_name = int(clock_hz), up_axis, app_name
        self.app_version = tuple(app_version or MOTIVE_VERSION[self.version])
        self.latency_s, self.n_unlabeled = latency_s, unlabeled_markers
        self.bodies: list[SimBody] = []
        self.requests: list[int] = []        # message ids received on the command channel
        self.frames_sent = 0
        self._changed_frames = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.cmd.bind(command_address)
        self.cmd.settimeout(0.05)
        self.command_port = self.cmd.getsockname()[1]
        self.data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if _is_multicast(self.data_address[0]):
            self.data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, multicast_ttl)
            self.data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            if multicast_interface:   # the local address to send the group's frames from (Motive's "Local Interface")
                self.data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(multicast_interface))

    # ------------------------------------------------------------------ lifetime
    def start(self) -> "MotiveSim":
        if self._thread is None:
            self._thread = threading.Thread(target=self._serve, name="motive-sim-commands", daemon=True)
            self._thread.start()
        return self

    def close(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2)
        self.cmd.close()
        self.data.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ the model
    def set_bodies(self, bodies: list[SimBody]):
        """The rigid bodies Motive has; a change is flagged in the next frames' params (as Motive does)."""
        with self._lock:
            changed = [(b.id, b.name) for b in bodies] != [(b.id, b.name) for b in self.bodies]
            self.bodies = list(bodies)
            if changed and self.frames_sent:
                self._changed_frames = 3

    def server_info(self) -> bytes:
        grp = self.data_address[0] if _is_multicast(self.data_address[0]) else ""
        return nn.encode_server_info(self.app_name, (*self.version, 0, 0), self.clock_hz, self.app_version,
                                     self.data_address[1], grp)

    def model_defs(self) -> bytes:
        with self._lock:
            bodies = list(self.bodies)
        defs = [nn.RigidBodyDef(b.name, b.id, -1, (0.0, 0.0, 0.0), b.markers) for b in bodies]
        return nn.encode_model_defs(defs, [b.name for b in bodies], self.version)

    # ------------------------------------------------------------------ the stream
    def ticks(self) -> int:
        """Now on the server's high-resolution clock (ticks of ``clock_hz``)."""
        return time.monotonic_ns() * self.clock_hz // 1_000_000_000

    def send_frame(self, bodies: list[nn.RigidBody], timestamp_s: float | None = None) -> bytes:
        """One frame with these rigid bodies (Motive's frame: positions in m, quaternion x y z w); returns
        the packet sent."""
        import numpy as np
        with self._lock:
            known = {b.id: b for b in self.bodies}
            changed = self._changed_frames > 0
            self._changed_frames = max(0, self._changed_frames - 1)
            k = self.frames_sent
            self.frames_sent += 1
        labeled, marker_sets = [], {}
        for rb in bodies:
            sb = known.get(rb.id)
            if sb is None:
                continue
            ms = []
            for j in range(sb.markers):
                a = 2 * np.pi * j / max(1, sb.markers)
                p = (rb.pos[0] + sb.marker_radius_m * np.cos(a), rb.pos[1], rb.pos[2] + sb.marker_radius_m * np.sin(a))
                ms.append(p)
                labeled.append(((rb.id << 16) | (j + 1), p, sb.marker_size_m))
            marker_sets[sb.name] = ms
        marker_sets["all"] = [p for _, p, _ in labeled]
        unlabeled = [(0.5 + 0.1 * j, 0.01 * (k % 7), -0.5) for j in range(self.n_unlabeled)]
        tx = self.ticks()
        mid = tx - int(self.latency_s * self.clock_hz)
        stamps = (mid, mid + (tx - mid) // 2, tx)
        pkt = nn.encode_frame(k, bodies, k / 120.0 if timestamp_s is None else timestamp_s, stamps, changed,
                              self.version, labeled, unlabeled, marker_sets,
                              precision=(int(time.time()), 0) if self.version >= (4, 1) else (0, 0))
        self.data.sendto(pkt, self.data_address)
        return pkt

    def send_world(self, poses: dict, tracked: bool = True, mean_error_m: float = 0.0002) -> bytes:
        """One frame from poses in the hhr world frame (z up): {streaming id: (position m, quaternion w x y z)},
        changed into Motive's frame for ``up_axis`` (the inverse of what hhr-natnet does)."""
        bodies = []
        for rb_id, (pos, quat_wxyz) in poses.items():
            p, q = nn.from_world(pos, quat_wxyz, self.up_axis)
            bodies.append(nn.RigidBody(int(rb_id), (float(p[0]), float(p[1]), float(p[2])),
                                       (float(q[0]), float(q[1]), float(q[2]), float(q[3])), mean_error_m, tracked))
        return self.send_frame(bodies)

    # ------------------------------------------------------------------ command channel
    def _serve(self):
        while not self._stop.is_set():
            try:
                data, peer = self.cmd.recvfrom(65536)
            except (socket.timeout, OSError):
                continue
            if len(data) < 4:
                continue
            msg_id, = struct.unpack_from("<H", data)
            self.requests.append(msg_id)
            try:
                if msg_id == nn.NAT_CONNECT:
                    self.cmd.sendto(self.server_info(), peer)
                elif msg_id == nn.NAT_REQUEST_MODELDEF:
                    self.cmd.sendto(self.model_defs(), peer)
                elif msg_id != nn.NAT_KEEPALIVE:
                    self.cmd.sendto(struct.pack("<HH", nn.NAT_UNRECOGNIZED_REQUEST, 0), peer)
            except OSError:
                pass


def _is_multicast(addr: str) -> bool:
    try:
        return 224 <= int(addr.split(".")[0]) <= 239
    except ValueError:
        return False
