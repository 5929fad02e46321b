#!/usr/bin/env python3
"""Write vectors.toml: the shared codec test vectors that the C tests (tests/firmware)
and the Python tests (tests/py_modules/bridges) both check against.

Run by hand only when the protocol changes (then review the diff): the
vectors are test data, committed on purpose, so a change in the bytes on the
wire shows up in review. The valid frames are built here independently of the
generated codecs (struct + zlib + cobs by hand from the field list), so a
generator bug shows up as a mismatch in both languages' tests.
"""
import struct
import sys
import tomllib
import zlib
from pathlib import Path

from cobs import cobs

HERE = Path(__file__).resolve().parent
CODES = {"u8": "B", "i8": "b", "u16": "H", "i16": "h", "u32": "I", "i32": "i", "u64": "Q", "i64": "q", "f32": "f"}


def raw_frame(schema, name, seq, fields, version=None, type_id=None):
    m = next(m for m in schema["message"] if m["name"] == name)
    body = struct.pack("<BBB", schema["version"] if version is None else version,
                       m["id"] if type_id is None else type_id, seq)
    for f in m["fields"]:
        v = fields[f["name"]]
        c = CODES[f["type"]]
        if "max" in f:
            body += struct.pack(f"<B{len(v)}{c}", len(v), *v)
        elif "count" in f:
            body += struct.pack(f"<{f['count']}{c}", *v)
        else:
            body += struct.pack(f"<{c}", v)
    return body


def wire(body):
    return cobs.encode(body + struct.pack("<I", zlib.crc32(body))) + b"\x00"


VALID = [
    ("ping_zero", "ping", 0, {"t1_host_us": 0}),
    ("ping_big", "ping", 255, {"t1_host_us": 1_765_432_109_876_543}),
    ("gantry_cmd_negative", "gantry_cmd", 1, {"pos_um": -123_456, "arrive_us": 5_000_000}),
    ("gantry_cmd_extremes", "gantry_cmd", 2, {"pos_um": -(1 << 31), "arrive_us": (1 << 63) - 1}),
    ("valve_schedule_two", "valve_schedule", 3, {"from_us": 1_000_000, "on_us": [1_100_000, 1_300_000], "off_us": [1_200_000, 1_400_000]}),
    ("valve_schedule_empty", "valve_schedule", 4, {"from_us": 7, "on_us": [], "off_us": []}),
    ("valve_schedule_full", "valve_schedule", 5, {"from_us": 0, "on_us": list(range(1000, 9000, 1000)), "off_us": list(range(1500, 9500, 1000))}),
    ("nozzle_schedule_one", "nozzle_schedule", 6, {"from_us": 10, "t_us": [20], "mask": [0xff] * 8 + [0] * 8}),
    ("nozzle_schedule_full", "nozzle_schedule", 7, {"from_us": 10, "t_us": list(range(100, 800, 100)), "mask": [(i * 37 + 1) & 0xff for i in range(112)]}),
    ("home", "home", 8, {"speed_um_s": 20_000}),
    ("servo_cmd", "servo_cmd", 16, {"angle_urad": [-1_570_000, 250_000]}),
    ("servo_state", "servo_state", 17, {"t_us": 123, "angle_urad": [0, -7], "powered": 1}),
    ("keepalive", "keepalive", 9, {}),
    ("pong", "pong", 10, {"t1_host_us": -5, "t2_dev_us": 1_000_001, "t3_dev_us": 1_000_050}),
    ("state", "state", 11, {"t_us": 42, "pos_um": -1, "vel_um_s": 250_000, "flags": 0x0105, "mask_popcount": 0}),
    ("trigger", "trigger", 12, {"t_us": 99, "pressed": 1}),
    ("status", "status", 13, {"t_us": 1, "rx_ok": 2, "rx_bad_cobs": 3, "rx_bad_crc": 4, "rx_bad_length": 5, "rx_bad_version": 6,
                              "rx_unknown_type": 7, "rx_rejected": 8, "watchdog_trips": 9, "sched_dropped": 10, "late_arrivals": 0xffffffff}),
    ("actuation", "actuation", 14, {"t_us": 5, "sched_us": 4, "open": 1, "mask_popcount": 128}),
    ("imu", "imu", 15, {"t_us": 77, "accel": [0.5, -0.25, 9.8125], "gyro": [0.0, 1.5, -2.0]}),
]


def main():
    schema = tomllib.loads((HERE / "schema.toml").read_text())
    out = ["# Shared codec test vectors; written by make_vectors.py (see there). Wire bytes include the 0x00 delimiter.", ""]
    for name, msg, seq, fields in VALID:
        w = wire(raw_frame(schema, msg, seq, fields))
        out += ["[[valid]]", f'name = "{name}"', f'message = "{msg}"', f"seq = {seq}",
                f"fields = {{ {', '.join(f'{k} = {v!r}' for k, v in fields.items())} }}", f'wire = "{w.hex()}"', ""]
    g = {"pos_um": 1000, "arrive_us": 2000}
    good = raw_frame(schema, "gantry_cmd", 1, g)
    crc = lambda b: b + struct.pack("<I", zlib.crc32(b))
    flipped = bytearray(crc(good)); flipped[5] ^= 0x10
    bad_crc_tail = bytearray(crc(good)); bad_crc_tail[-1] ^= 0x01
    too_many = struct.pack("<BBBq", schema["version"], 0x03, 1, 0) + struct.pack("<B9q", 9, *range(9)) + b"\x00"
    short_arr = struct.pack("<BBBq", schema["version"], 0x03, 1, 0) + struct.pack("<B2q", 3, 1, 2)
    good_wire = wire(good)
    malformed = [
        ("crc_payload_bit", cobs.encode(bytes(flipped)) + b"\x00", "crc"),
        ("crc_in_crc", cobs.encode(bytes(bad_crc_tail)) + b"\x00", "crc"),
        ("cobs_code_past_end", bytes([0x05, 0x01, 0x02]) + b"\x00", "cobs"),
        ("truncated_tail", good_wire[:-4] + b"\x00", "cobs"),
        ("truncated_to_header", cobs.encode(good[:3]) + b"\x00", "length"),
        ("one_byte", b"\x02\x01\x00", "length"),
        ("gantry_short_payload", wire(good[:-1]), "length"),
        ("gantry_trailing_byte", wire(good + b"\x01"), "length"),
        ("valve_count_over_max", wire(too_many), "length"),
        ("valve_count_past_end", wire(short_arr), "length"),
        ("oversize_frame", bytes([0x01]) * 300 + b"\x00", "length"),
        ("wrong_version", wire(raw_frame(schema, "gantry_cmd", 1, g, version=schema["version"] + 1)), "version"),
        ("unknown_type", wire(raw_frame(schema, "keepalive", 1, {}, type_id=0x7f)), "unknown_type"),
    ]
    for name, w, err in malformed:
        out += ["[[malformed]]", f'name = "{name}"', f'wire = "{w.hex()}"', f'error = "{err}"', ""]
    (HERE / "vectors.toml").write_text("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
