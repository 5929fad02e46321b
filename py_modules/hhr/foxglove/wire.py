"""A precompiled protobuf encoder for foxglove.FrameTransforms, the message written at the bus rate.

``/tf`` is written once per pose message (STATE_ROBOT at 1 kHz, every rigid
body, JOINT_STATE's chain); building it from the SDK's classes
(``FrameTransforms(transforms=[FrameTransform(timestamp=Timestamp(..),
translation=Vector3(..), rotation=Quaternion(..))]).encode()``) costs about
twice the decode and JSON of the message it comes from, mostly in creating six
objects from keyword arguments. This writes the same bytes straight from the
protobuf wire format (https://protobuf.dev/programming-guides/encoding/): tags
and frame names encoded once, the seconds' varint kept while they do not
change, one ``struct`` call for the seven doubles, and proto3's rule that a
field equal to its default (0, 0.0, -0.0, "") is left out.
``tests/py_modules/foxglove/test_wire.py`` holds it byte for byte to the SDK's
own encoder on random and edge-case values.

Field numbers (the SDK's FileDescriptorSet for foxglove.FrameTransforms)::

    FrameTransforms { repeated FrameTransform transforms = 1; }
    FrameTransform  { Timestamp timestamp = 1; string parent_frame_id = 2; string child_frame_id = 3;
                      Vector3 translation = 4; Quaternion rotation = 5; }
    Timestamp { int64 seconds = 1; int32 nanos = 2; }
    Vector3 { double x = 1, y = 2, z = 3; }   Quaternion { double x = 1, y = 2, z = 3, w = 4; }
"""
from __future__ import annotations

import struct


def varint(n: int) -> bytes:
    """Unsigned LEB128 (protobuf varint); a negative int64 as its 10-byte two's complement."""
    if n < 0:
        n += 1 << 64
    if n < 0x80:
        return bytes((n,))
    if 1 << 28 <= n < 1 << 35:   # nanoseconds of a second mostly, seconds since the epoch
        return bytes((n & 0x7F | 0x80, n >> 7 & 0x7F | 0x80, n >> 14 & 0x7F | 0x80, n >> 21 & 0x7F | 0x80,
                      n >> 28))
    out = bytearray()
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _len_field(tag: bytes, body: bytes) -> bytes:
    n = len(body)
    return tag + (bytes((n,)) if n < 0x80 else varint(n)) + body


def _make_packers(tag: int, n: int) -> list:
    """For a submessage field ``tag`` of ``n`` doubles: one function per zero-pattern (bit i set =
    field i+1 is non-zero), packing the tag, the length and only the non-zero fields in one
    ``struct`` call (the pattern of the poses of a chain repeats, so each is built once)."""
    out = []
    for mask in range(1 << n):
        idx = [i for i in range(n) if mask >> i & 1]
        fmt = "<BB" + "Bd" * len(idx)
        args = ", ".join(f"{9 + 8 * i}, v{i}" for i in idx)
        env = {"_p": struct.Struct(fmt).pack}
        params = ", ".join(f"v{i}" for i in range(n))
        exec(f"def f({params}): return _p({tag}, {9 * len(idx)}{', ' if idx else ''}{args})", env)
        out.append(env["f"])
    return out


_VEC3 = _make_packers(0x22, 3)           # translation = 4
_QUAT = _make_packers(0x2A, 4)           # rotation = 5


class FrameTransformsEncoder:
    """foxglove.FrameTransforms bytes from (parent, child, translation xyz, rotation wxyz) tuples,
    all stamped with one time (ns), the same bytes as the SDK's ``FrameTransforms.encode``."""

    def __init__(self):
        self._names: dict[tuple[str, str], bytes] = {}
        self._sec = None
        self._sec_bytes = b""
        self._ns = None
        self._ts = b""

    def _stamp(self, ns: int) -> bytes:
        """``timestamp = 1`` (always present, as the SDK writes a set submessage even when empty)."""
        if ns != self._ns:
            sec, nanos = divmod(ns, 1_000_000_000)
            if sec != self._sec:
                self._sec = sec
                self._sec_bytes = b"\x08" + varint(sec) if sec else b""
            body = self._sec_bytes + (b"\x10" + varint(nanos) if nanos else b"")
            self._ns = ns
            self._ts = b"\x0a" + bytes((len(body),)) + body     # a Timestamp is at most 22 bytes
        return self._ts

    def _frames(self, parent: str, child: str) -> bytes:
        k = (parent, child)
        b = self._names.get(k)
        if b is None:
            b = self._names[k] = ((_len_field(b"\x12", parent.encode()) if parent else b"")
                                  + (_len_field(b"\x1a", child.encode()) if child else b""))
        return b

    def transform(self, stamp_ns: int, parent: str, child: str, t, q) -> bytes:
        """One ``transforms = 1`` entry: a FrameTransforms of one transform, or to join with others."""
        x, y, z = float(t[0]), float(t[1]), float(t[2])
        qw, qx, qy, qz = float(q[0]), float(q[1]), float(q[2]), float(q[3])
        # proto3 leaves a 0.0 (and -0.0) out; NaN != 0.0 is written, as the SDK (prost) does
        poses = (_VEC3[(x != 0.0) | (y != 0.0) << 1 | (z != 0.0) << 2](x, y, z)
                 + _QUAT[(qx != 0.0) | (qy != 0.0) << 1 | (qz != 0.0) << 2 | (qw != 0.0) << 3](qx, qy, qz, qw))
        return _len_field(b"\x0a", self._stamp(stamp_ns) + self._frames(parent, child) + poses)

    def encode(self, stamp_ns: int, frames) -> bytes:
        """FrameTransforms of every (parent, child, translation, rotation) in ``frames``."""
        return b"".join(self.transform(stamp_ns, p, c, t, q) for p, c, t, q in frames)
