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

NAT_FRAMEOFDATA = 7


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
    return Frame(frame_number, bodies, timestamp, mid, recv, tx)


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
                 stamps: tuple[int, int, int] = (0, 0, 0)) -> bytes:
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
    b += struct.pack("<hi", 0, 0)                                  # params, end of data
    return struct.pack("<HH", NAT_FRAMEOFDATA, len(b)) + b
