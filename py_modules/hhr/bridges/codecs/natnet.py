"""OptiTrack NatNet parsing (NatNet 3.0, 3.1, 4.0, 4.1, 4.2: Motive 2.x and 3.x) and the mocap frame change.

Pure functions over bytes and numbers; the UDP loop is hhr-natnet's (hhr/bridges/natnet.py).
Layouts as in OptiTrack's NatNet SDK (the Python sample NatNetClient.py and the
C++ PacketClient.cpp): the frame of data (written out above parse_packet),
the model definitions (_model_defs, _rigid_body_def) and the server info. The
camera mid-exposure, data-received and transmit stamps are in ticks of the
server's high-resolution clock, from which the capture time follows:
capture = receive - (transmit - mid_exposure) / clock_hz. The encoders at the
end are the simulated Motive's (motive_sim.py); the tests build their packets
independently of them.
"""
from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass, field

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
    """A packet that cannot be read; ``reason`` names the kind (the bridge counts packets by it)."""

    def __init__(self, message: str, reason: str = "malformed"):
        super().__init__(message)
        self.reason = reason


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
    skeletons: list = field(default_factory=list)   # (skeleton id, [bones as RigidBody])
    assets: list = field(default_factory=list)      # (asset id, [RigidBody]) (4.1+)
    marker_sets: int = 0             # how many of each were in the frame (read by the layout, not used)
    unlabeled_markers: int = 0
    labeled_markers: int = 0
    force_plates: int = 0
    devices: int = 0
    precision_s: int = 0             # 4.1+: precision (e.g. PTP) timestamp, seconds and fraction
    precision_frac: int = 0


SUPPORTED_VERSIONS = ((3, 0), (3, 1), (4, 0), (4, 1), (4, 2))


def check_version(version) -> tuple[int, int]:
    """(major, minor) of a NatNet version this parser has the layout of; NatNetError otherwise."""
    v = tuple(int(x) for x in tuple(version)[:2])
    if v not in SUPPORTED_VERSIONS:
        raise NatNetError(f"NatNet {v[0]}.{v[1]} is not supported (have "
                          + ", ".join(f"{a}.{b}" for a, b in SUPPORTED_VERSIONS) + ")", "unsupported_version")
    return v


class _Reader:
    def __init__(self, b: bytes):
        self.b, self.at = b, 0

    def take(self, fmt: str):
        try:
            v = struct.unpack_from("<" + fmt, self.b, self.at)
        except struct.error:
            raise NatNetError(f"truncated at byte {self.at} reading {fmt}", "truncated") from None
        self.at += struct.calcsize("<" + fmt)
        return v

    def skip(self, fmt: str):
        n = struct.calcsize("<" + fmt)
        if self.at + n > len(self.b):
            raise NatNetError(f"truncated at byte {self.at} skipping {n} B", "truncated")
        self.at += n

    def count(self, limit: int = 100_000) -> int:
        (n,) = self.take("i")
        if not 0 <= n <= limit:
            raise NatNetError(f"implausible count {n} at byte {self.at - 4}", "implausible_count")
        return n

    def cstring(self) -> str:
        end = self.b.find(b"\0", self.at)
        if end < 0:
            raise NatNetError("unterminated name", "truncated")
        s = self.b[self.at:end].decode("utf-8", "replace")
        self.at = end + 1
        return s


# Frame of data, per NatNet version (NaturalPoint's NatNet SDK, NatNetClient.py "__unpack_mocap_data" and
# PacketClient.cpp "Unpack"; all little-endian):
#   frame number                                   int32
#   marker sets      count [, bytes 4.1+], each:   name\0, n int32, n x 3 float32
#   unlabeled        count [, bytes 4.1+]:         n x 3 float32 ("legacy other markers")
#   rigid bodies     count [, bytes 4.1+], each:   id int32, pos 3f, quat x y z w 4f, mean error f, params int16
#   skeletons        count [, bytes 4.1+], each:   id int32, n int32, n rigid bodies (as above)
#   assets (4.1+)    count, bytes, each:           id int32, n int32, n x (id, 3f, 4f, f, int16),
#                                                  m int32, m x (id int32, 3f, size f, params int16, residual f)
#   labeled markers  count [, bytes 4.1+], each:   id int32, pos 3f, size f, params int16, residual f (26 B)
#   force plates     count [, bytes 4.1+], each:   id int32, channels int32, each: frames int32, frames x f
#   devices          count [, bytes 4.1+], each:   (as force plates)
#   timecode, subframe uint32 x 2; timestamp float64; mid-exposure, data-received, transmit uint64 x 3
#   precision timestamp seconds, fraction uint32 x 2 (4.1+)
#   params int16 (bit 0 recording, bit 1 tracked models changed), end-of-data int32 0
# From 4.1 each section's byte count (after the count) lets a client skip it; here every section is read
# by its layout and the byte count is checked against what the layout gave.
_RB = "i3f4ffh"                    # a rigid body in a frame (3.0+): 38 B
_ASSET_RB = "i3f4ffh"
_ASSET_MARKER = "i3ffhf"
_LABELED_MARKER = "i3ffhf"         # 26 B


def _section(r: _Reader, v, name: str, body) -> int:
    """Read one counted section: its count, (4.1+) its byte count, then ``body(r, count)``; returns count."""
    n = r.count()
    size = None
    if v >= (4, 1):
        (size,) = r.take("i")
        if size < 0 or r.at + size > len(r.b):
            raise NatNetError(f"{name}: section of {size} B at byte {r.at} overruns the packet", "section_size")
    start = r.at
    body(r, n)
    if size is not None and r.at - start != size:
        raise NatNetError(f"{name}: section says {size} B, its layout ({n} items) gives {r.at - start} B",
                          "section_size")
    return n


def parse_packet(data: bytes, version: tuple[int, int] = (3, 1)) -> Frame | None:
    """Parse one NatNet UDP packet; None for packets other than frame data; NatNetError (with a .reason)
    if it is malformed or of a version whose layout this parser does not have."""
    if len(data) < 4:
        raise NatNetError(f"packet of {len(data)} B", "truncated")
    msg_id, size = struct.unpack_from("<HH", data, 0)
    if msg_id != NAT_FRAMEOFDATA:
        return None
    v = check_version(version)
    if size + 4 > len(data):
        raise NatNetError(f"packet says {size} B of payload, has {len(data) - 4}", "truncated")
    r = _Reader(data[4:4 + size])
    (frame_number,) = r.take("i")
    f = Frame(frame_number, [], 0.0, 0, 0, 0)

    def marker_sets(r, n):
        for _ in range(n):
            r.cstring()
            r.skip(f"{3 * r.count()}f")

    def unlabeled(r, n):
        r.skip(f"{3 * n}f")

    def bodies(r, n):
        f.bodies.extend(_rigid_body(r) for _ in range(n))

    def skeletons(r, n):
        for _ in range(n):
            (sk_id,) = r.take("i")
            f.skeletons.append((sk_id, [_rigid_body(r) for _ in range(r.count())]))

    def assets(r, n):
        for _ in range(n):
            (asset_id,) = r.take("i")
            f.assets.append((asset_id, [_rigid_body(r) for _ in range(r.count())]))
            for _ in range(r.count()):
                r.skip(_ASSET_MARKER)

    def labeled(r, n):
        for _ in range(n):
            r.skip(_LABELED_MARKER)

    def channels(r, n):
        for _ in range(n):
            r.skip("i")
            for _ in range(r.count()):
                r.skip(f"{r.count()}f")

    f.marker_sets = _section(r, v, "marker sets", marker_sets)
    f.unlabeled_markers = _section(r, v, "unlabeled markers", unlabeled)
    _section(r, v, "rigid bodies", bodies)
    _section(r, v, "skeletons", skeletons)
    if v >= (4, 1):
        _section(r, v, "assets", assets)
    f.labeled_markers = _section(r, v, "labeled markers", labeled)
    f.force_plates = _section(r, v, "force plates", channels)
    f.devices = _section(r, v, "devices", channels)
    r.skip("II")                          # timecode, subframe
    (f.timestamp_s,) = r.take("d")
    f.stamp_mid_exposure, f.stamp_received, f.stamp_transmit = r.take("QQQ")
    if v >= (4, 1):
        f.precision_s, f.precision_frac = r.take("II")
    (params,) = r.take("h")
    f.models_changed = bool(params & 0x02)
    left = len(r.b) - r.at
    if left == 4:
        (end,) = r.take("i")
        if end != 0:
            raise NatNetError(f"end of data is {end}, not 0", "trailing_bytes")
    elif left != 0:
        raise NatNetError(f"{left} B after the frame's params (layout of NatNet {v[0]}.{v[1]})", "trailing_bytes")
    return f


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
    quat_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)   # 4.2+: rotation from the parent


@dataclass
class ModelDefs:
    bodies: list[RigidBodyDef]         # the rigid bodies, including skeletons' bones
    marker_sets: list[str]
    skeletons: list[str]
    other: int = 0                     # force plates, devices, cameras, assets (read, not used)
    unknown_kinds: int = 0             # 4.1+: kinds with no layout here, skipped by their stated size


def parse_command_reply(data: bytes, version: tuple[int, int] = (3, 1)):
    """One packet from the server's command channel: ServerInfo, ModelDefs, a str for a response or
    message string, or None for other ids; NatNetError if malformed."""
    if len(data) < 4:
        raise NatNetError(f"packet of {len(data)} B", "truncated")
    msg_id, size = struct.unpack_from("<HH", data, 0)
    if size + 4 > len(data):
        raise NatNetError(f"packet says {size} B of payload, has {len(data) - 4}", "truncated")
    body = data[4:4 + size]
    if msg_id == NAT_SERVERINFO:
        return _server_info(body)
    if msg_id == NAT_MODELDEF:
        return _model_defs(_Reader(body), version)
    if msg_id in (NAT_RESPONSE, NAT_MESSAGESTRING):
        return body.split(b"\0", 1)[0].decode("utf-8", "replace")
    if msg_id == NAT_UNRECOGNIZED_REQUEST:
        raise NatNetError("the server did not recognise a request", "unrecognized_request")
    return None


def _server_info(b: bytes) -> ServerInfo:
    if len(b) < 264:
        raise NatNetError(f"server info of {len(b)} B, expected >= 264", "truncated")
    r = _Reader(b)
    r.at = 256
    info = ServerInfo(b[:256].split(b"\0", 1)[0].decode("utf-8", "replace"), r.take("4B"), r.take("4B"))
    if len(b) >= 264 + 15:  # sSender_Server: clock rate, then the data connection
        info.hires_clock_hz, info.data_port, mc, *grp = r.take("QHB4B")
        info.multicast, info.multicast_group = bool(mc), ".".join(str(x) for x in grp)
    return info


def _model_defs(r: _Reader, version) -> ModelDefs:
    """NAT_MODELDEF (NatNetClient.py "__unpack_data_descriptions"): count, then per description its type,
    (4.1+) its byte count, and its layout. Every kind is read by its layout; from 4.1 the stated size is
    checked against it (and lets a kind this parser has no layout for be skipped)."""
    version = check_version(version)
    out = ModelDefs([], [], [])
    for _ in range(r.count(10_000)):
        (kind,) = r.take("i")
        end = None
        if version >= (4, 1):   # 4.1+: each description carries its size, so unknown kinds can be skipped
            (size,) = r.take("i")
            end = r.at + size
            if size < 0 or end > len(r.b):
                raise NatNetError(f"description of {size} B at byte {r.at} overruns the packet", "section_size")
        start = r.at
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
        elif kind == DD_FORCEPLATE:  # id, serial, width, length, origin, 12x12 calibration, 4 corners, type,
            r.take("i"), r.cstring(), r.skip(f"2f3f{144}f{12}f2i")   # channel data type, channel names
            for _ in range(r.count()):
                r.cstring()
            out.other += 1
        elif kind == DD_DEVICE:      # id, name, serial, type, channel data type, channel names
            r.take("i"), r.cstring(), r.cstring(), r.skip("2i")
            for _ in range(r.count()):
                r.cstring()
            out.other += 1
        elif kind == DD_CAMERA:      # name, position, orientation
            r.cstring(), r.skip("3f4f")
            out.other += 1
        elif kind == DD_ASSET:       # name, type, id, rigid bodies (as descriptions), markers
            r.cstring(), r.skip("2i")
            for _ in range(r.count()):
                _rigid_body_def(r, version)
            for _ in range(r.count()):   # marker: name, id, position, size, params
                r.cstring(), r.skip("i3ffh")
            out.other += 1
        elif end is not None:
            out.other += 1
            out.unknown_kinds += 1
            r.at = end
        else:
            raise NatNetError(f"unknown data description type {kind} (NatNet {version[0]}.{version[1]} "
                              "gives no size to skip it by)", "unknown_description")
        if end is not None and r.at != end:
            raise NatNetError(f"description type {kind} says {end - start} B, its layout gives {r.at - start} B",
                              "section_size")
    return out


def _rigid_body_def(r: _Reader, version) -> RigidBodyDef:
    """name, id, parent id, offset 3f, (4.2+) rotation quaternion 4f, (3.0+) n markers, n x 3f offsets,
    n x int32 active labels, (4.0+) n marker names."""
    name = r.cstring()
    rb_id, parent, x, y, z = r.take("ii3f")
    quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    if version >= (4, 2):
        qx, qy, qz, qw = r.take("4f")
        quat = (qx, qy, qz, qw)
    n = r.count()
    r.skip(f"{3 * n}f{n}i")
    if version >= (4, 0):
        for _ in range(n):
            r.cstring()
    return RigidBodyDef(name, rb_id, parent, (x, y, z), n, quat)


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


def encode_model_defs(bodies: list[RigidBodyDef], marker_sets: Sequence[str] = (), version=(3, 1)) -> bytes:
    """A server's NAT_MODELDEF reply with marker sets and rigid bodies in the given version's layout
    (the simulated Motive's; the tests build theirs independently)."""
    version = check_version(version)
    items = []
    for ms in marker_sets:
        items.append((DD_MARKERSET, ms.encode() + b"\0" + struct.pack("<i", 0)))
    for rb in bodies:
        d = rb.name.encode() + b"\0" + struct.pack("<ii3f", rb.id, rb.parent_id, *rb.offset)
        if version >= (4, 2):
            d += struct.pack("<4f", *rb.quat_xyzw)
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


def from_world(pos, quat_wxyz, up_axis: str) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of to_world: a pose in the hhr world frame (position, quaternion w x y z) as Motive streams
    it with the given up axis (position, quaternion x y z w). For the simulated Motive."""
    from scipy.spatial.transform import Rotation
    p = np.asarray(pos, dtype=float)
    w, x, y, z = (float(c) for c in quat_wxyz)
    q = Rotation.from_quat([x, y, z, w])
    if up_axis == "y":
        R = Rotation.from_matrix(_R_Y_UP)
        p = _R_Y_UP.T @ p
        q = R.inv() * q * R
    elif up_axis != "z":
        raise ValueError(f"up_axis must be 'y' or 'z', got {up_axis!r}")
    return p, q.as_quat()


def encode_frame(frame_number: int, bodies: list[RigidBody], timestamp_s: float = 0.0,
                 stamps: tuple[int, int, int] = (0, 0, 0), models_changed: bool = False, version=(3, 1),
                 labeled_markers: Sequence[tuple[int, tuple, float]] = (), unlabeled_markers: Sequence[tuple] = (),
                 marker_sets: dict[str, list[tuple]] | None = None, precision: tuple[int, int] = (0, 0)) -> bytes:
    """A frame-of-data packet in the given version's layout (see parse_packet), as Motive sends it: a marker
    set per named list of markers ("all" with every labeled marker if none given), the unlabeled markers,
    the rigid bodies, no skeletons, (4.1+) no assets, the labeled markers (id, position, size), no force plates
    or devices, then the time stamps. The simulated Motive's encoder; the tests build theirs independently."""
    v = check_version(version)
    if marker_sets is None:
        marker_sets = {"all": [p for _, p, _ in labeled_markers]}

    def section(count: int, payload: bytes) -> bytes:
        return struct.pack("<i", count) + (struct.pack("<i", len(payload)) if v >= (4, 1) else b"") + payload

    b = struct.pack("<i", frame_number)
    b += section(len(marker_sets), b"".join(name.encode() + b"\0" + struct.pack("<i", len(ms))
                                            + b"".join(struct.pack("<3f", *m) for m in ms)
                                            for name, ms in marker_sets.items()))
    b += section(len(unlabeled_markers), b"".join(struct.pack("<3f", *m) for m in unlabeled_markers))
    b += section(len(bodies), b"".join(struct.pack("<i3f4ffh", rb.id, *rb.pos, *rb.quat_xyzw, rb.mean_error_m,
                                                   1 if rb.tracked else 0) for rb in bodies))
    b += section(0, b"")                                           # skeletons
    if v >= (4, 1):
        b += section(0, b"")                                       # assets
    b += section(len(labeled_markers), b"".join(struct.pack("<i3ffhf", mid, *pos, size, 0, 0.0)
                                                for mid, pos, size in labeled_markers))
    b += section(0, b"") + section(0, b"")                         # force plates, devices
    b += struct.pack("<II", 0, 0) + struct.pack("<d", timestamp_s) + struct.pack("<QQQ", *stamps)
    if v >= (4, 1):
        b += struct.pack("<II", *precision)
    b += struct.pack("<hi", 2 if models_changed else 0, 0)        # params, end of data
    return struct.pack("<HH", NAT_FRAMEOFDATA, len(b)) + b
