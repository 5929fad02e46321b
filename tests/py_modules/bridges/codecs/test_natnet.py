"""NatNet frame parsing and the Motive -> hhr world frame change."""
import struct

import numpy as np
import pytest

from hhr.bridges.codecs import natnet as nn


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


# ------------------------------------------------------------------ the command channel

@pytest.mark.parametrize("version", [(3, 0), (3, 1), (4, 0), (4, 1)])
def test_model_definitions_round_trip_names_and_ids_in_each_layout(version):
    defs = [nn.RigidBodyDef("Robot", 7, -1, (0.0, 0.01, 0.0), 4), nn.RigidBodyDef("Head set", 8, -1, (0, 0, 0), 3)]
    m = nn.parse_command_reply(nn.encode_model_defs(defs, ["all"], version), version)
    assert isinstance(m, nn.ModelDefs)
    assert [(b.name, b.id, b.markers) for b in m.bodies] == [("Robot", 7, 4 if version >= (3, 0) else 0),
                                                            ("Head set", 8, 3 if version >= (3, 0) else 0)]
    assert m.marker_sets == ["all"]
    assert m.bodies[0].offset == pytest.approx((0.0, 0.01, 0.0))


def test_a_4_1_description_of_an_unknown_kind_is_skipped_by_its_size_but_not_before_4_1():
    rb = nn.encode_model_defs([nn.RigidBodyDef("Robot", 1, -1, (0, 0, 0), 0)], version=(4, 1))
    body = rb[4:]
    (n,) = struct.unpack_from("<i", body)
    extra = struct.pack("<ii", 99, 6) + b"\x01" * 6  # kind 99, 6 bytes
    pkt = struct.pack("<HH", nn.NAT_MODELDEF, len(body) + len(extra)) + struct.pack("<i", n + 1) + body[4:] + extra
    m = nn.parse_command_reply(pkt, (4, 1))
    assert [b.name for b in m.bodies] == ["Robot"] and m.other == 1
    old = struct.pack("<i", 1) + struct.pack("<i", 99)
    with pytest.raises(nn.NatNetError, match="unknown data description type 99"):
        nn.parse_command_reply(struct.pack("<HH", nn.NAT_MODELDEF, len(old)) + old, (3, 1))


def test_server_info_gives_version_and_clock_and_bad_replies_are_errors():
    info = nn.parse_command_reply(nn.encode_server_info("Motive", (4, 1, 0, 0), 1_000_000, data_port=1511,
                                                        multicast_group="239.255.42.99"))
    assert info.app_name == "Motive" and info.natnet_version == (4, 1, 0, 0)
    assert info.hires_clock_hz == 1_000_000 and info.multicast and info.multicast_group == "239.255.42.99"
    short = nn.encode_server_info("Motive")[:4 + 264]  # an old server: name and versions only
    short = struct.pack("<HH", nn.NAT_SERVERINFO, 264) + short[4:]
    assert nn.parse_command_reply(short).hires_clock_hz is None
    with pytest.raises(nn.NatNetError, match="server info of 10 B"):
        nn.parse_command_reply(struct.pack("<HH", nn.NAT_SERVERINFO, 10) + b"\0" * 10)
    defs = nn.encode_model_defs([nn.RigidBodyDef("Robot", 1, -1, (0, 0, 0), 2)])
    with pytest.raises(nn.NatNetError):
        nn.parse_command_reply(struct.pack("<HH", nn.NAT_MODELDEF, len(defs) - 12) + defs[4:-8])
    with pytest.raises(nn.NatNetError, match="did not recognise"):
        nn.parse_command_reply(struct.pack("<HH", nn.NAT_UNRECOGNIZED_REQUEST, 0))
    assert nn.parse_command_reply(nn.encode_request(nn.NAT_MESSAGESTRING, "hello")) == "hello"


def test_frames_carry_the_models_changed_flag():
    assert nn.parse_packet(nn.encode_frame(1, [], models_changed=True)).models_changed
    assert not nn.parse_packet(nn.encode_frame(1, [])).models_changed


def test_motive_names_become_hhr_names():
    from hhr.bridges.natnet import hhr_name
    assert hhr_name("Robot") == "ROBOT" and hhr_name("head set-2") == "HEAD_SET_2" and hhr_name("##") == "UNNAMED"


@pytest.mark.parametrize("up", ["y", "z"])
def test_from_world_is_the_inverse_of_to_world(up):
    s = np.sqrt(0.5)
    for pos, quat in (((0.4, -0.2, 1.1), (0.9238795, 0.0, 0.0, 0.38268343)), ((1, 2, 3), (s, s, 0, 0))):
        p, q_xyzw = nn.from_world(pos, quat, up)
        back_p, back_q = nn.to_world(p, q_xyzw, up)
        assert back_p == pytest.approx(pos) and back_q == pytest.approx(quat)
