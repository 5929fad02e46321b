"""The Python codec against the shared vectors (the C tests check the same file)."""
import random
import struct
import tomllib
import zlib

import pytest
from cobs import cobs

from hhr.bridges.codecs import protocol as p

VECTORS = tomllib.loads(p.VECTORS.read_text())


def _msg(v):
    cls = next(c for c in p.MESSAGES.values() if c.NAME == v["message"])
    return cls(**v["fields"])


@pytest.mark.parametrize("v", VECTORS["valid"], ids=lambda v: v["name"])
def test_valid_vector_encodes_to_its_bytes_and_decodes_to_its_fields(v):
    wire = bytes.fromhex(v["wire"])
    assert p.encode_frame(_msg(v), v["seq"]) == wire
    r = p.FrameReader()
    got = r.feed(wire)
    assert len(got) == 1 and r.ok == 1 and not r.errors
    seq, msg = got[0]
    assert seq == v["seq"]
    assert msg == _msg(v)


@pytest.mark.parametrize("v", VECTORS["malformed"], ids=lambda v: v["name"])
def test_malformed_vector_is_counted_under_its_reason_and_dropped(v):
    r = p.FrameReader()
    assert r.feed(bytes.fromhex(v["wire"])) == []
    assert dict(r.errors) == {v["error"]: 1}


def test_every_message_of_the_schema_has_a_vector():
    assert {v["message"] for v in VECTORS["valid"]} == {c.NAME for c in p.MESSAGES.values()}
    assert {v["error"] for v in VECTORS["malformed"]} == set(p.ERRORS)


def test_frame_layout_by_hand():
    # given a gantry command, the frame is COBS(version, type, seq, i32, i64, crc32) + 0
    body = struct.pack("<BBBiq", p.VERSION, 0x02, 5, -7, 123456)
    want = cobs.encode(body + struct.pack("<I", zlib.crc32(body))) + b"\0"
    assert p.encode_frame(p.GantryCmd(pos_um=-7, arrive_us=123456), 5) == want


def test_reader_splits_a_stream_in_any_chunking_and_counts_lost_sequence_numbers():
    frames = [p.encode_frame(p.Ping(t1_host_us=i), i) for i in range(20) if i != 7]
    stream = b"".join(frames)
    rng = random.Random(1)
    r = p.FrameReader()
    got, at = [], 0
    while at < len(stream):
        n = rng.randint(1, 40)
        got += r.feed(stream[at:at + n])
        at += n
    assert [m.t1_host_us for _, m in got] == [i for i in range(20) if i != 7]
    assert r.lost == 1


def test_random_corruption_is_never_accepted_as_a_different_frame():
    rng = random.Random(2)
    msgs = [p.ValveSchedule(from_us=i, on_us=[i + 1], off_us=[i + 2]) for i in range(2000)]
    clean = [p.encode_frame(m, i) for i, m in enumerate(msgs)]
    dirty = bytearray(b"".join(clean))
    for i in range(len(dirty)):
        if rng.random() < 0.01:
            dirty[i] = rng.randrange(256)
    r = p.FrameReader()
    got = r.feed(bytes(dirty))
    assert sum(r.errors.values()) > 0
    for seq, m in got:  # every accepted frame is one that was sent, intact
        assert m == msgs[m.from_us] and seq == m.from_us & 0xFF


def test_encoder_refuses_arrays_over_their_maximum():
    with pytest.raises(ValueError, match="at most 8"):
        p.encode_frame(p.ValveSchedule(from_us=0, on_us=list(range(9)), off_us=[]))


def test_nozzle_mask_helpers_round_trip():
    m = p.mask_from_nozzles([0, 7, 8, 127])
    assert len(m) == p.MASK_BYTES and m[0] == 0x81 and m[1] == 1 and m[15] == 0x80
    assert p.nozzles_from_mask(m) == [0, 7, 8, 127]
    with pytest.raises(ValueError):
        p.mask_from_nozzles([128])
