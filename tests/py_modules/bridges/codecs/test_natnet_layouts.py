"""NatNet 3.0-4.2 frames and model definitions as Motive sends them, built here from the published layout,
independently of hhr's encoder (natnet.encode_frame builds none of the test packets; the last test checks
the encoder against them).

Layout sources (read through the search tool): NaturalPoint's NatNet SDK Python sample NatNetClient.py
(__unpack_mocap_data and its helpers: marker sets, legacy other markers, rigid bodies, skeletons, assets from
4.1, labeled markers of 26 B: id int32, position 3 x float32, size float32, params int16, residual float32,
force plates, devices, frame suffix with the precision timestamp from 4.1; __unpack_data_size: from 4.1 a
byte count follows each section's count; __unpack_rigid_body_descript_4_2_to_current: from 4.2 a rigid-body
description carries a rotation quaternion after its offset) and its C++ PacketClient.cpp (the same sections,
"directly skip" by the 4.1 byte counts, the frame's params 6 bytes before its end, then a 4-byte 0).
"""
import struct

import pytest

from hhr.bridges.codecs import natnet as nn

VERSIONS = [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)]


class Layout:
    """Writes one NatNet packet field by field in a given version's layout."""

    def __init__(self, version):
        self.major, self.minor = version
        self.out = bytearray()

    @property
    def sized(self):  # NatNet 4.1+: a byte count after each section's count
        return (self.major, self.minor) >= (4, 1)

    def i32(self, v):
        self.out += struct.pack("<i", v)

    def u32(self, v):
        self.out += struct.pack("<I", v)

    def i16(self, v):
        self.out += struct.pack("<h", v)

    def f32(self, *v):
        for x in v:
            self.out += struct.pack("<f", x)

    def f64(self, v):
        self.out += struct.pack("<d", v)

    def u64(self, v):
        self.out += struct.pack("<Q", v)

    def name(self, s):
        self.out += s.encode() + b"\0"

    def section(self, items, write_one):
        """count, (4.1+) byte count of what follows, then each item."""
        self.i32(len(items))
        if self.sized:
            at = len(self.out)
            self.i32(0)
        start = len(self.out)
        for it in items:
            write_one(it)
        if self.sized:
            struct.pack_into("<i", self.out, at, len(self.out) - start)

    def packet(self, msg_id):
        return struct.pack("<HH", msg_id, len(self.out)) + bytes(self.out)


# what Motive has in view: two rigid bodies, a skeleton of two bones, an asset, markers of every kind,
# a force plate and a device
BODIES = [(7, (0.25, 1.5, -0.75), (0.0, 0.0, 0.38268343, 0.9238795), 0.00031, 1),
          (12, (-1.0, 0.9, 2.0), (0.5, -0.5, 0.5, 0.5), 0.0012, 0)]
BONES = [(0x10001, (0.1, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.001, 1),
         (0x10002, (0.1, 1.3, 0.0), (0.0, 0.70710677, 0.0, 0.70710677), 0.002, 1)]
ASSET_BODIES = [(0x20001, (3.0, 1.0, 3.0), (0.0, 0.0, 0.0, 1.0), 0.0005, 1)]
LABELED = [((7 << 16) | k, (0.25 + 0.01 * k, 1.5, -0.75), 0.014, 0x08, 0.0002) for k in range(1, 5)] + \
          [(1234, (2.0, 0.1, 2.0), 0.012, 0x10, 0.0004)]                   # unlabeled, with a point-cloud id
UNLABELED = [(2.0, 0.1, 2.0), (-2.0, 0.2, 1.0), (0.0, 0.3, 0.0)]


def write_rigid_body(w, rb):
    rb_id, pos, quat, err, params = rb
    w.i32(rb_id)
    w.f32(*pos)
    w.f32(*quat)
    w.f32(err)
    w.i16(params)


def motive_frame(version, frame=4711, changed=False, stamps=(10_000_000, 10_020_000, 10_050_000)):
    w = Layout(version)
    w.i32(frame)

    def marker_set(ms):
        w.name(ms[0])
        w.i32(len(ms[1]))
        for p in ms[1]:
            w.f32(*p)
    w.section([("Robot", [m[1] for m in LABELED[:4]]), ("all", [m[1] for m in LABELED])], marker_set)
    w.section(UNLABELED, lambda p: w.f32(*p))
    w.section(BODIES, lambda rb: write_rigid_body(w, rb))

    def skeleton(sk):
        w.i32(sk[0])
        w.i32(len(sk[1]))
        for b in sk[1]:
            write_rigid_body(w, b)
    w.section([(1, BONES)], skeleton)
    if (w.major, w.minor) >= (4, 1):
        def asset(a):
            w.i32(a[0])
            w.i32(len(a[1]))
            for b in a[1]:
                write_rigid_body(w, b)
            w.i32(len(a[2]))
            for m_id, pos, size, params, residual in a[2]:
                w.i32(m_id)
                w.f32(*pos)
                w.f32(size)
                w.i16(params)
                w.f32(residual)
        w.section([(2, ASSET_BODIES, [(0x20001, (3.0, 1.0, 3.0), 0.015, 0, 0.0001)])], asset)

    def labeled(m):
        m_id, pos, size, params, residual = m
        w.i32(m_id)
        w.f32(*pos)
        w.f32(size)
        w.i16(params)
        w.f32(residual)
    w.section(LABELED, labeled)

    def channels(dev):
        w.i32(dev[0])
        w.i32(len(dev[1]))
        for ch in dev[1]:
            w.i32(len(ch))
            w.f32(*ch)
    w.section([(1, [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])], channels)             # a force plate, 3 channels
    w.section([(3, [[0.5], [0.25, 0.125, 0.0625]])], channels)                  # a device, 2 channels
    w.u32(0x01020304)   # timecode
    w.u32(0)            # subframe
    w.f64(39.2625)      # timestamp s
    for s in stamps:    # mid-exposure, data received, transmit
        w.u64(s)
    if (w.major, w.minor) >= (4, 1):
        w.u32(1_700_000_000)
        w.u32(123_456)
    w.i16(0x02 if changed else 0x00)
    w.i32(0)            # end of data
    return w.packet(nn.NAT_FRAMEOFDATA)


def check_bodies(got, want):
    assert len(got) == len(want)
    for g, (rb_id, pos, quat, err, params) in zip(got, want):
        assert g.id == rb_id
        assert g.pos == pytest.approx(pos, abs=1e-6)
        assert g.quat_xyzw == pytest.approx(quat, abs=1e-6)
        assert g.mean_error_m == pytest.approx(err, rel=1e-6)
        assert g.tracked == bool(params & 1)


@pytest.mark.parametrize("version", VERSIONS)
def test_a_full_motive_frame_of_each_version_gives_every_rigid_body(version):
    f = nn.parse_packet(motive_frame(version, changed=True), version)
    assert f.frame_number == 4711
    check_bodies(f.bodies, BODIES)
    assert [sk_id for sk_id, _ in f.skeletons] == [1]
    check_bodies(f.skeletons[0][1], BONES)
    if version >= (4, 1):
        assert [a_id for a_id, _ in f.assets] == [2]
        check_bodies(f.assets[0][1], ASSET_BODIES)
        assert (f.precision_s, f.precision_frac) == (1_700_000_000, 123_456)
    else:
        assert f.assets == []
    assert (f.marker_sets, f.unlabeled_markers, f.labeled_markers, f.force_plates, f.devices) == (2, 3, 5, 1, 1)
    assert f.timestamp_s == 39.2625
    assert (f.stamp_mid_exposure, f.stamp_received, f.stamp_transmit) == (10_000_000, 10_020_000, 10_050_000)
    assert f.models_changed


@pytest.mark.parametrize("version", [(3, 0), (3, 1)])
def test_labeled_markers_are_26_bytes_in_natnet_3(version):
    """Motive 2.x streams labeled markers by default: each is 26 B, and a frame with them gives its bodies."""
    packets = {}
    for count in (0, 1, 3):
        w = Layout(version)
        w.i32(1)
        w.section([], None)                     # marker sets
        w.section([], None)                     # unlabeled
        w.section(BODIES[:1], lambda rb: write_rigid_body(w, rb))
        w.section([], None)                     # skeletons
        w.section(LABELED[:count], lambda m: (w.i32(m[0]), w.f32(*m[1]), w.f32(m[2]), w.i16(m[3]), w.f32(m[4])))
        w.section([], None)
        w.section([], None)
        w.u32(0), w.u32(0), w.f64(0.0), w.u64(1), w.u64(2), w.u64(3), w.i16(0), w.i32(0)
        packets[count] = w.packet(nn.NAT_FRAMEOFDATA)
    for count, pkt in packets.items():
        assert len(pkt) == len(packets[0]) + 26 * count
        f = nn.parse_packet(pkt, version)
        check_bodies(f.bodies, BODIES[:1])
        assert f.stamp_transmit == 3
    assert [nn.parse_packet(pkt, version).labeled_markers for pkt in packets.values()] == [0, 1, 3]


@pytest.mark.parametrize("sent,read", [((4, 1), (3, 1)), ((3, 1), (4, 1)), ((4, 1), (4, 0)), ((4, 0), (4, 1))])
def test_a_frame_read_with_the_wrong_version_is_refused_not_misread(sent, read):
    with pytest.raises(nn.NatNetError) as e:
        nn.parse_packet(motive_frame(sent), read)
    assert e.value.reason in ("section_size", "trailing_bytes", "truncated", "implausible_count")


def test_a_4_1_section_whose_byte_count_disagrees_with_its_layout_is_refused():
    pkt = bytearray(motive_frame((4, 1)))
    # the rigid-body section's byte count: after frame number, marker sets, unlabeled markers
    w = Layout((4, 1))
    w.i32(4711)
    w.section([("Robot", [m[1] for m in LABELED[:4]]), ("all", [m[1] for m in LABELED])],
              lambda ms: (w.name(ms[0]), w.i32(len(ms[1])), [w.f32(*p) for p in ms[1]]))
    w.section(UNLABELED, lambda p: w.f32(*p))
    at = 4 + len(w.out) + 4
    (size,) = struct.unpack_from("<i", pkt, at)
    assert size == 2 * 38
    struct.pack_into("<i", pkt, at, size + 2)
    with pytest.raises(nn.NatNetError, match="rigid bodies: section says 78 B") as e:
        nn.parse_packet(bytes(pkt), (4, 1))
    assert e.value.reason == "section_size"


def test_unsupported_versions_and_trailing_bytes_are_refused_with_a_reason():
    with pytest.raises(nn.NatNetError, match="NatNet 2.9 is not supported") as e:
        nn.parse_packet(motive_frame((3, 1)), (2, 9))
    assert e.value.reason == "unsupported_version"
    pkt = motive_frame((3, 1))
    longer = struct.pack("<HH", nn.NAT_FRAMEOFDATA, len(pkt) - 4 + 3) + pkt[4:] + b"\0\0\0"
    with pytest.raises(nn.NatNetError) as e:
        nn.parse_packet(longer, (3, 1))
    assert e.value.reason == "trailing_bytes"
    with pytest.raises(nn.NatNetError) as e:
        nn.parse_packet(pkt[:-30], (3, 1))
    assert e.value.reason == "truncated"


# ------------------------------------------------------------------ model definitions

def write_rb_description(w, name, rb_id, parent, offset, quat, markers):
    w.name(name)
    w.i32(rb_id)
    w.i32(parent)
    w.f32(*offset)
    if (w.major, w.minor) >= (4, 2):
        w.f32(*quat)
    w.i32(len(markers))
    for _, pos, _ in markers:
        w.f32(*pos)
    for _, _, label in markers:
        w.i32(label)
    if w.major >= 4:
        for mname, _, _ in markers:
            w.name(mname)


def motive_model_defs(version):
    w = Layout(version)
    descs = []

    def desc(kind, body):
        descs.append((kind, body))

    desc(0, lambda: (w.name("Robot"), w.i32(2), w.name("Robot_1"), w.name("Robot_2")))
    desc(1, lambda: write_rb_description(w, "Robot", 7, -1, (0.0, 0.01, 0.0), (0.0, 0.0, 0.38268343, 0.9238795),
                                         [("Marker1", (0.03, 0.0, 0.0), 11), ("Marker2", (0.0, 0.0, 0.03), 12)]))
    desc(2, lambda: (w.name("Alice"), w.i32(1), w.i32(2),
                     write_rb_description(w, "Alice_Hip", 0x10001, -1, (0, 0, 0), (0, 0, 0, 1), []),
                     write_rb_description(w, "Alice_Ab", 0x10002, 0x10001, (0, 0.1, 0), (0, 0, 0, 1),
                                          [("Ab1", (0.0, 0.0, 0.0), 0)])))
    desc(3, lambda: (w.i32(1), w.name("FP-0001"), w.f32(0.6, 0.4), w.f32(0, 0, 0), w.f32(*([0.5] * 144)),
                     w.f32(*([0.1] * 12)), w.i32(1), w.i32(0), w.i32(2), w.name("Fz"), w.name("Mx")))
    desc(4, lambda: (w.i32(3), w.name("NI-DAQ"), w.name("SN42"), w.i32(0), w.i32(0), w.i32(1), w.name("ai0")))
    desc(5, lambda: (w.name("Prime 13 #1"), w.f32(1.0, 2.0, 3.0), w.f32(0, 0, 0, 1)))
    if (w.major, w.minor) >= (4, 1):
        desc(6, lambda: (w.name("Puck"), w.i32(0), w.i32(2), w.i32(1),
                         write_rb_description(w, "Puck", 0x20001, -1, (0, 0, 0), (0, 0, 0, 1), []),
                         w.i32(1), w.name("PuckMarker"), w.i32(1), w.f32(0, 0, 0), w.f32(0.015), w.i16(0)))
    desc(1, lambda: write_rb_description(w, "Head set", 8, -1, (0, 0, 0), (0, 0, 0, 1), []))
    w.i32(len(descs))
    for kind, body in descs:
        w.i32(kind)
        if w.sized:
            at = len(w.out)
            w.i32(0)
        start = len(w.out)
        body()
        if w.sized:
            struct.pack_into("<i", w.out, at, len(w.out) - start)
    return w.packet(nn.NAT_MODELDEF)


@pytest.mark.parametrize("version", VERSIONS)
def test_model_definitions_of_every_kind_in_each_layout(version):
    m = nn.parse_command_reply(motive_model_defs(version), version)
    assert [(b.name, b.id, b.parent_id, b.markers) for b in m.bodies] == [
        ("Robot", 7, -1, 2), ("Alice_Hip", 0x10001, -1, 0), ("Alice_Ab", 0x10002, 0x10001, 1), ("Head set", 8, -1, 0)]
    assert m.bodies[0].offset == pytest.approx((0.0, 0.01, 0.0))
    assert m.marker_sets == ["Robot"] and m.skeletons == ["Alice"]
    assert m.other == (4 if version >= (4, 1) else 3)
    if version >= (4, 2):
        assert m.bodies[0].quat_xyzw == pytest.approx((0.0, 0.0, 0.38268343, 0.9238795))


def test_the_simulated_motive_encoder_agrees_with_the_published_layout():
    """hhr's encoder (the simulated Motive's) writes what the layout above reads."""
    for v in VERSIONS:
        pkt = nn.encode_frame(3, [nn.RigidBody(*BODIES[0][:4], True)], 1.0, (1, 2, 3), version=v,
                              labeled_markers=[(m[0], m[1], m[2]) for m in LABELED], unlabeled_markers=UNLABELED)
        f = nn.parse_packet(pkt, v)
        check_bodies(f.bodies, BODIES[:1])
        assert f.labeled_markers == len(LABELED) and f.unlabeled_markers == 3
