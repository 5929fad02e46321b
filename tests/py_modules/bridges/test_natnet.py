"""NatNet frame parsing and the Motive -> hhr world frame change."""
import struct

import numpy as np
import pytest

from hhr.bridges import natnet as nn


def test_frame_round_trips_bodies_and_stamps():
    bodies = [nn.RigidBody(1, (0.1, 1.2, -0.3), (0.0, 0.0, 0.0, 1.0), 0.0004, True),
              nn.RigidBody(7, (1.0, 2.0, 3.0), (0.5, 0.5, 0.5, 0.5), 0.001, False)]
    f = nn.parse_packet(nn.encode_frame(42, bodies, 12.5, (100, 150, 230)))
    assert f.frame_number == 42 and f.timestamp_s == 12.5
    assert (f.stamp_mid_exposure, f.stamp_received, f.stamp_transmit) == (100, 150, 230)
    assert [b.id for b in f.bodies] == [1, 7]
    assert f.bodies[0].pos == pytest.approx((0.1, 1.2, -0.3))
    assert f.bodies[0].tracked and not f.bodies[1].tracked
    assert f.bodies[1].quat_xyzw == pytest.approx((0.5, 0.5, 0.5, 0.5))


def test_other_messages_are_not_frames_and_truncation_is_an_error():
    assert nn.parse_packet(struct.pack("<HH", 5, 0)) is None  # a model definition
    pkt = nn.encode_frame(1, [nn.RigidBody(1, (0, 0, 0), (0, 0, 0, 1), 0, True)])
    with pytest.raises(nn.NatNetError):
        nn.parse_packet(pkt[:-20])
    bad = bytearray(pkt)
    bad[4 + 4 + 4 + 4: 4 + 4 + 4 + 4 + 4] = struct.pack("<i", -5)  # marker count of the marker set
    with pytest.raises(nn.NatNetError, match="implausible"):
        nn.parse_packet(bytes(bad))


def test_y_up_maps_motive_up_to_hhr_z_and_keeps_rotations_proper():
    p, q = nn.to_world((0.0, 1.0, 0.0), (0, 0, 0, 1), "y")
    assert p == pytest.approx([0, 0, 1])
    assert q == pytest.approx([1, 0, 0, 0])
    # a 90 deg turn about Motive's up (y) is a 90 deg turn about hhr's z
    s = np.sqrt(0.5)
    _, q = nn.to_world((0, 0, 0), (0, s, 0, s), "y")
    assert q == pytest.approx([s, 0, 0, s])
    p, _ = nn.to_world((1, 2, 3), (0, 0, 0, 1), "z")
    assert p == pytest.approx([1, 2, 3])
