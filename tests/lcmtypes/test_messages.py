"""Every hhr type round-trips in Python and through the C++ bindings, and a
message published by a C++ program is decoded by Python over the real bus."""
from __future__ import annotations

import random
import struct
import subprocess
import time

import lcm
import pytest

import hhr.msgs as msgs
from conftest import program

SCALARS = {
    "int8_t": lambda r: r.randint(-128, 127),
    "int16_t": lambda r: r.randint(-2**15, 2**15 - 1),
    "int32_t": lambda r: r.randint(-2**31, 2**31 - 1),
    "int64_t": lambda r: r.randint(-2**63, 2**63 - 1),
    "byte": lambda r: r.randint(0, 255),
    "boolean": lambda r: r.random() < 0.5,
    "double": lambda r: r.uniform(-1e6, 1e6),
    "float": lambda r: struct.unpack("f", struct.pack("f", r.uniform(-1e3, 1e3)))[0],
    "string": lambda r: "".join(r.choice("abcXYZ_019 é") for _ in range(r.randint(0, 12))),
}


def random_message(cls, r: random.Random):
    """A message of ``cls`` with every field random; variable arrays sized by their count field."""
    m = cls()
    counts = {}
    for name, tp, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        if dims is None:
            if tp == "int32_t" and any(d and d[0] == name for d in cls.__dimensions__):
                counts[name] = r.randint(0, 5)
                setattr(m, name, counts[name])
            else:
                setattr(m, name, SCALARS[tp](r))
        else:
            (d,) = dims
            n = counts[d] if isinstance(d, str) else d
            setattr(m, name, [SCALARS[tp](r) for _ in range(n)])
    return m


def fields(m):
    """Field values, with arrays as lists (lcm-gen decodes fixed arrays as tuples)."""
    return {k: list(v) if isinstance(v, (list, tuple)) else v
            for k, v in ((k, getattr(m, k)) for k in m.__slots__)}


def every_type():
    return sorted(msgs.TYPES.items())


@pytest.mark.parametrize("name,cls", every_type())
def test_python_roundtrip(name, cls):
    r = random.Random(name)
    for _ in range(20):
        m = random_message(cls, r)
        back = msgs.decode(m.encode())
        assert type(back) is cls
        assert fields(back) == fields(m)


def test_every_core_field_is_commented(repo):
    for path in sorted((repo / "lcmtypes").glob("*.lcm")):
        for line in path.read_text().splitlines():
            code = line.split("//")[0].strip()
            if code.endswith(";") and not code.startswith("package"):
                assert "//" in line, f"{path.name}: field without a unit/frame comment: {line.strip()}"


def test_decode_rejects_garbage():
    with pytest.raises(msgs.DecodeError, match="shorter than a fingerprint"):
        msgs.decode(b"abc")
    with pytest.raises(msgs.DecodeError, match="unknown fingerprint"):
        msgs.decode(b"\x00" * 16)
    good = msgs.imu_t().encode()
    with pytest.raises(msgs.DecodeError, match="malformed imu_t"):
        msgs.decode(good[:-5])


def _write_records(path, payloads):
    with open(path, "wb") as f:
        for p in payloads:
            f.write(struct.pack(">I", len(p)) + p)


def _read_records(path):
    data, out, i = path.read_bytes(), [], 0
    while i < len(data):
        (n,) = struct.unpack(">I", data[i:i + 4])
        out.append(data[i + 4:i + 4 + n])
        i += 4 + n
    return out


def test_cpp_roundtrip(tmp_path):
    r = random.Random(7)
    originals = [random_message(cls, r) for _, cls in every_type() for _ in range(5)]
    _write_records(tmp_path / "in.bin", [m.encode() for m in originals])
    subprocess.run([program("hhr-msg-echo"), str(tmp_path / "in.bin"), str(tmp_path / "out.bin")], check=True)
    echoed = _read_records(tmp_path / "out.bin")
    assert len(echoed) == len(originals)
    for m, e in zip(originals, echoed):
        assert e == m.encode(), type(m).__name__
        assert fields(msgs.decode(e)) == fields(m)


def test_cpp_rejects_malformed(tmp_path):
    _write_records(tmp_path / "in.bin", [msgs.state2_t().encode()[:-3]])
    p = subprocess.run([program("hhr-msg-echo"), str(tmp_path / "in.bin"), str(tmp_path / "o.bin")],
                       capture_output=True, text=True)
    assert p.returncode == 1 and "not a valid hhr message" in p.stderr


def test_cpp_publisher_decoded_by_python_over_bus(tmp_path, lcm_url):
    r = random.Random(11)
    originals = {name: random_message(cls, r) for name, cls in every_type()}
    _write_records(tmp_path / "in.bin", [m.encode() for m in originals.values()])
    lc = lcm.LCM(lcm_url)
    got = {}
    lc.subscribe("HHR_ECHO_.*", lambda ch, data: got.setdefault(ch[len("HHR_ECHO_"):], msgs.decode(data)))
    subprocess.run([program("hhr-msg-echo"), "--publish", str(tmp_path / "in.bin")], check=True)
    deadline = time.monotonic() + 5
    while len(got) < len(originals) and time.monotonic() < deadline:
        lc.handle_timeout(100)
    assert set(got) == set(originals)
    for name, m in originals.items():
        assert fields(got[name]) == fields(m), name
