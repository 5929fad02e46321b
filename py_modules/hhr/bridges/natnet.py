"""OptiTrack NatNet frame-of-data parsing (NatNet 3.0 - 4.0 streams) and the mocap frame change.

Pure functions over bytes and numbers; the UDP loop is in natnet_bridge.py.
Layout as in OptiTrack's NatNet SDK (NatNetClient.py, "unpack_mocap_data"):
frame number, marker sets, unlabeled markers, rigid bodies (id, position,
quaternion x y z w, mean marker error, params bit 0 = tracked), skeletons,
labeled markers, force plates, devices, timecode, timestamp (double s), and
(3.0+) the camera mid-exposure, data-received and transmit stamps in ticks of
the server's high-resolution clock, from which the capture time follows:
capture = receive - (transmit - mid_exposure) / clock_hz.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

# message ids (NatNet SDK): the command channel (requests to the server's command port, replies
# unicast back to the requesting socket) and the data stream
NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100

# data description types in a NAT_MODELDEF
DD_MARKERSET, DD_RIGIDBODY, DD_SKELETON, DD_FORCEPLATE, DD_DEVICE, DD_CAMERA, DD_ASSET = range(7)


class NatNetError(ValueError):
    pass


@dataclass
class RigidBody:
    id: int
    pos: tuple[float, float, float]      # m, Motive's world frame
    quat_xyzw: tuple[float, float, float, float]
    mean_error_m: float
    tracked: bool


@dataclass
class Frame:
    frame_number: int
    bodies: list[RigidBody]
    timestamp_s: float
    stamp_mid_exposure: int
    stamp_received: int
    stamp_transmit: int
    models_changed: bool = False     # frame params bit 1: the server's model definitions changed


class _Reader:
    def __init__(self, b: bytes):
        self.b, self.at = b, 0

    def take(self, fmt: str):
        try:
            v = struct.unpack_from("<" + fmt, self.b, self.at)
        except struct.error:
            raise NatNetError(f"truncated at byte {self.at} reading {fmt}") from None
        self.at += struct.calcsize("<" + fmt)
        return v

    def count(self, limit: int = 100_000) -> int:
        (n,) = self.take("i")
        if not 0 <= n <= limit:
            raise NatNetError(f"implausible count {n} at byte {self.at - 4}")
        return n

    def cstring(self) -> str:
        end = self.b.find(b"\0", self.at)
        if end < 0:
            raise NatNetError("unterminated name")
        s = self.b[self.at:end].decode("utf-8", "replace")
        self.at = end + 1
        return s


def parse_packet(data: bytes, version: tuple[int, int] = (3, 1)) -> Frame | None:
    """Parse one NatNet UDP packet; None for packets other than frame data; NatNetError if malformed."""
    if len(data) < 4:
        raise NatNetError(f"packet of {len(data)} B")
    msg_id, size = struct.unpack_from("<HH", data, 0)
    if msg_id != NAT_FRAMEOFDATA:
        return None
    if size + 4 > len(data):
        raise NatNetError(f"packet says {size} B of payload, has {len(data) - 4}")
    r = _Reader(data[4:4 + size])
    (frame_number,) = r.take("i")
    for _ in range(r.count()):            # marker sets: name, markers
        r.cstring()
        r.take(f"{3 * r.count()}f")
    r.take(f"{3 * r.count()}f")           # unlabeled ("other") markers
    bodies = []
    for _ in range(r.count()):
        bodies.append(_rigid_body(r))
    for _ in range(r.count()):            # skeletons: id, rigid bodies
        r.take("i")
        for _ in range(r.count()):
            _rigid_body(r)
    for _ in range(r.count()):            # labeled markers: id, pos, size, params, residual
        r.take("i3fhf" if version >= (3, 0) else "i3fh")
    for _ in range(2):                    # force plates, then devices: id, channels of frames
        for _ in range(r.count()):
            r.take("i")
            for _ in range(r.count()):
                r.take(f"{r.count()}f")
    r.take("II")                          # timecode, subframe
    (timestamp,) = r.take("d")
    mid = recv = tx = 0
    if version >= (3, 0):
        mid, recv, tx = r.take("QQQ")
    params = r.take("h")[0] if r.at + 2 <= len(r.b) else 0
    return Frame(frame_number, bodies, timestamp, mid, recv, tx, bool(params & 0x02))


@dataclass
class ServerInfo:
    app_name: str
    app_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]
    hires_clock_hz: int | None = None   # sSender_Server's HighResClockFrequency (absent from old servers)
    data_port: int | None = None
    multicast: bool | None = None
    multicast_group: str | None = None


@dataclass
class RigidBodyDef:
    name: str
    id: int
    parent_id: int
    offset: tuple[float, float, float]
    markers: int = 0


@dataclass
class ModelDefs:
    bodies: list[RigidBodyDef]         # the rigid bodies, including skeletons' bones
    marker_sets: list[str]
    skeletons: list[str]
    other: int = 0                     # force plates, devices, cameras, assets (skipped)


def parse_command_reply(data: bytes, version: tuple[int, int] = (3, 1)):
    """One packet from the server's command channel: ServerInfo, ModelDefs, a str for a response or
    message string, or None for other ids; NatNetError if malformed."""
    if len(data) < 4:
        raise NatNetError(f"packet of {len(data)} B")
    msg_id, size = struct.unpack_from("<HH", data, 0)
    if size + 4 > len(data):
        raise NatNetError(f"packet says {size} B of payload, has {len(data) - 4}")
    body = data[4:4 + size]
    if msg_id == NAT_SERVERINFO:
        return _server_info(body)
    if msg_id == NAT_MODELDEF:
        return _model_defs(_Reader(body), version)
    if msg_id in (NAT_RESPONSE, NAT_MESSAGESTRING):
        return body.split(b"\0", 1)[0].decode("utf-8", "replace")
    if msg_id == NAT_UNRECOGNIZED_REQUEST:
        raise NatNetError("the server did not recognise a request")
    return None


def _server_info(b: bytes) -> ServerInfo:
    if len(b) < 264:
        raise NatNetError(f"server info of {len(b)} B, expected >= 264")
    r = _Reader(b)
    r.at = 256
    info = ServerInfo(b[:256].split(b"\0", 1)[0].decode("utf-8", "replace"), r.take("4B"), r.take("4B"))
    if len(b) >= 264 + 15:  # sSender_Server: clock rate, then the data connection
        info.hires_clock_hz, info.data_port, mc, *grp = r.take("QHB4B")
        info.multicast, info.multicast_group = bool(mc), ".".join(str(x) for x in grp)
    return info


def _model_defs(r: _Reader, version) -> ModelDefs:
    out = ModelDefs([], [], [])
    for _ in range(r.count(10_000)):
        (kind,) = r.take("i")
        end = None
        if version >= (4, 1):   # 4.1+: each description carries its size, so unknown kinds can be skipped
            (size,) = r.take("i")
            end = r.at + size
            if size < 0 or end > len(r.b):
                raise NatNetError(f"description of {size} B at byte {r.at} overruns the packet")
        if kind == DD_MARKERSET:
            out.marker_sets.append(r.cstring())
            for _ in range(r.count()):
                r.cstring()
        elif kind == DD_RIGIDBODY:
            out.bodies.append(_rigid_body_def(r, version))
        elif kind == DD_SKELETON:
            out.skeletons.append(r.cstring())
            r.take("i")
            for _ in range(r.count()):
                out.bodies.append(_rigid_body_def(r, version))
        elif end is not None:
            out.other += 1
        elif kind == DD_FORCEPLATE:
            r.take("i"), r.cstring(), r.take(f"2f3f{144}f{12}f2i")
            for _ in range(r.count()):
                r.cstring()
            out.other += 1
        elif kind == DD_DEVICE:
            r.take("i"), r.cstring(), r.cstring(), r.take("2i")
            for _ in range(r.count()):
                r.cstring()
            out.other += 1
        elif kind == DD_CAMERA:
            r.cstring(), r.take("3f4f")
            out.other += 1
        else:
            raise NatNetError(f"unknown data description type {kind} (NatNet {version[0]}.{version[1]} "
                              "gives no size to skip it by)")
        if end is not None:
            if r.at > end:
                raise NatNetError(f"description type {kind} longer than its stated size")
            r.at = end
    return out


def _rigid_body_def(r: _Reader, version) -> RigidBodyDef:
    name = r.cstring()
    rb_id, parent, x, y, z = r.take("ii3f")
    n = 0
    if version >= (3, 0):
        n = r.count()
        r.take(f"{3 * n}f{n}i")
        if version >= (4, 0):
            for _ in range(n):
                r.cstring()
    return RigidBodyDef(name, rb_id, parent, (x, y, z), n)


def encode_request(msg_id: int, text: str = "") -> bytes:
    """A client request for the server's command port: connect, model definitions, keep-alive."""
    body = text.encode() + b"\0" if text else b""
    return struct.pack("<HH", msg_id, len(body)) + body


def encode_server_info(app_name: str, natnet_version=(3, 1, 0, 0), hires_clock_hz: int = 10_000_000,
                       app_version=(2, 2, 0, 0), data_port: int = 1511, multicast_group: str = "") -> bytes:
    """A server's NAT_SERVERINFO reply (for the synthesised server in the tests)."""
    name = app_name.encode()[:255].ljust(256, b"\0")
    grp = [int(x) for x in (multicast_group or "0.0.0.0").split(".")]
    b = name + bytes(app_version) + bytes(natnet_version) + struct.pack("<QHB4B", hires_clock_hz, data_port,
                                                                         1 if multicast_group else 0, *grp)
    return struct.pack("<HH", NAT_SERVERINFO, len(b)) + b


def encode_model_defs(bodies: list[RigidBodyDef], marker_sets: list[str] = (), version=(3, 1)) -> bytes:
    """A server's NAT_MODELDEF reply with marker sets and rigid bodies (NatNet 3.x-4.x layout)."""
    items = []
    for ms in marker_sets:
        items.append((DD_MARKERSET, ms.encode() + b"\0" + struct.pack("<i", 0)))
    for rb in bodies:
        d = rb.name.encode() + b"\0" + struct.pack("<ii3f", rb.id, rb.parent_id, *rb.offset)
        if version >= (3, 0):
            d += struct.pack("<i", rb.markers) + struct.pack(f"<{3 * rb.markers}f", *([0.0] * 3 * rb.markers))
            d += struct.pack(f"<{rb.markers}i", *range(1, rb.markers + 1))
            if version >= (4, 0):
                d += b"".join(f"{rb.name}_{k + 1}".encode() + b"\0" for k in range(rb.markers))
        items.append((DD_RIGIDBODY, d))
    b = struct.pack("<i", len(items))
    for kind, d in items:
        b += struct.pack("<i", kind) + (struct.pack("<i", len(d)) if version >= (4, 1) else b"") + d
    return struct.pack("<HH", NAT_MODELDEF, len(b)) + b


def _rigid_body(r: _Reader) -> RigidBody:
    rb_id, x, y, z, qx, qy, qz, qw, err, params = r.take("i3f4ffh")
    return RigidBody(rb_id, (x, y, z), (qx, qy, qz, qw), err, bool(params & 0x01))


# Motive streams Y-up by default; hhr's world is z up, x forward, y left. With
# Y up the cyclic change (x, y, z)_hhr = (z, x, y)_motive is a proper rotation
# (it keeps handedness); Motive set to Z-up needs none. Rigid bodies' own
# frames get the same change (see to_world).
_R_Y_UP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def to_world(pos, quat_xyzw, up_axis: str) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) and quaternion w, x, y, z (4,) in the hhr world frame, body -> world."""
    from scipy.spatial.transform import Rotation
    p = np.asarray(pos, dtype=float)
    q = Rotation.from_quat(np.asarray(quat_xyzw, dtype=float))  # scipy: x, y, z, w
    if up_axis == "y":
        R = Rotation.from_matrix(_R_Y_UP)
        p = _R_Y_UP @ p
        # the body frame Motive defined (y up) is changed the same way, so a body level in
        # Motive is level (z up) in hhr: q_hhr = R q R^-1
        q = R * q * R.inv()
    elif up_axis != "z":
        raise ValueError(f"up_axis must be 'y' or 'z', got {up_axis!r}")
    x, y, z, w = q.as_quat()
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    return p, np.array([w, x, y, z])


def encode_frame(frame_number: int, bodies: list[RigidBody], timestamp_s: float = 0.0,
                 stamps: tuple[int, int, int] = (0, 0, 0), models_changed: bool = False) -> bytes:
    """A NatNet 3.x frame-of-data packet (for tests and recorded-stream synthesis)."""
    b = struct.pack("<i", frame_number)
    b += struct.pack("<i", 1) + b"all\0" + struct.pack("<i", 0)   # one empty marker set
    b += struct.pack("<i", 0)                                      # no unlabeled markers
    b += struct.pack("<i", len(bodies))
    for rb in bodies:
        b += struct.pack("<i3f4ffh", rb.id, *rb.pos, *rb.quat_xyzw, rb.mean_error_m, 1 if rb.tracked else 0)
    b += struct.pack("<i", 0)                                      # skeletons
    b += struct.pack("<i", 0)                                      # labeled markers
    b += struct.pack("<ii", 0, 0)                                  # force plates, devices
    b += struct.pack("<II", 0, 0) + struct.pack("<d", timestamp_s) + struct.pack("<QQQ", *stamps)
    b += struct.pack("<hi", 2 if models_changed else 0, 0)        # params, end of data
    return struct.pack("<HH", NAT_FRAMEOFDATA, len(b)) + b
