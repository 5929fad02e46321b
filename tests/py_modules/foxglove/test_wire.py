"""The precompiled FrameTransforms encoder (hhr.foxglove.wire) writes the bytes the Foxglove SDK's
own encoder writes, on random values and on the edge cases of protobuf's wire format: zeros and
-0.0 (left out), NaN and infinities (written), empty and long frame names (a length past one
varint byte), times at 0, at a second boundary and far from the epoch."""
from __future__ import annotations

import random

from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3

from hhr.foxglove.wire import FrameTransformsEncoder, varint
from integration.fox_util import ProtoDecoder, ts_ns


def sdk(ns, frames) -> bytes:
    ts = Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)
    return FrameTransforms(transforms=[
        FrameTransform(timestamp=ts, parent_frame_id=p, child_frame_id=c,
                       translation=Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])),
                       rotation=Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])))
        for p, c, t, q in frames]).encode()


def test_same_bytes_as_the_sdk():
    rnd = random.Random(1)
    edge = [0.0, -0.0, 1.0, -1e-300, 5e-324, 1e308, float("nan"), float("inf"), -float("inf")]
    names = ["world", "", "robot", "truth/robot", "x" * 200, "é" * 70]
    enc = FrameTransformsEncoder()
    for _ in range(5000):
        ns = rnd.choice([0, 1, 999_999_999, 1_000_000_000, 1_797_000_000_123_456_789,
                         rnd.randrange(0, (1 << 32) * 10 ** 9)])
        frames = []
        for _ in range(rnd.randint(0, 3)):
            t = [rnd.choice(edge) if rnd.random() < 0.3 else rnd.gauss(0, 1) for _ in range(3)]
            q = [rnd.choice(edge) if rnd.random() < 0.3 else rnd.gauss(0, 1) for _ in range(4)]
            frames.append((rnd.choice(names), rnd.choice(names), t, q))
        assert enc.encode(ns, frames) == sdk(ns, frames), (ns, frames)


def test_decodes_with_protobuf_from_the_sdk_schema():
    enc = FrameTransformsEncoder()
    s = FrameTransforms.get_schema()
    d = ProtoDecoder().decode(s.name, bytes(s.data),
                              enc.encode(1_797_000_000_000_000_123, [("world", "robot", (0.5, 0.0, -2.0),
                                                                      (0.9, 0.1, 0.2, 0.3))]))
    (t,) = d["transforms"]
    assert t["parent_frame_id"] == "world" and t["child_frame_id"] == "robot"
    assert ts_ns(t["timestamp"]) == 1_797_000_000_000_000_123
    assert t["translation"] == {"x": 0.5, "y": 0.0, "z": -2.0}    # y = 0.0 left out, read back as 0
    assert t["rotation"] == {"w": 0.9, "x": 0.1, "y": 0.2, "z": 0.3}


def test_varint():
    for n, b in [(0, "00"), (1, "01"), (127, "7f"), (128, "8001"), (300, "ac02"), (1 << 28, "8080808001"),
                 ((1 << 35) - 1, "ffffffff7f"), (1 << 35, "808080808001"), (-1, "ffffffffffffffffff01")]:
        assert varint(n).hex() == b, n
