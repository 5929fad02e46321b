"""hhr_mcap's own LCM decode + JSON (``write_lcm``, the export's fast path) against the Python path
it replaces: byte for byte the JSON of lcm-gen's decode (or the generated decoder) written by orjson,
on every hhr type and procman's nested ones, with random values, edge-case floats, control
characters and invalid UTF-8; malformed payloads refused as the Python decoders refuse them; the
/tf bytes of wire.py (the SDK's encoding)."""
from __future__ import annotations

import json
import math
import random
import struct
import subprocess
import sys

import orjson
import pytest
from hhr import msgs
from hhr.foxglove import lcmschema
from hhr.foxglove.export import native_writer
from hhr.foxglove.wire import FrameTransformsEncoder

hhr_mcap = pytest.importorskip("hhr_mcap") if native_writer() is None else __import__("hhr_mcap")

SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.1, 1e15, 1e16, 9999999999999998.0, 1e-5, 1e-6, 1.5e-5, 1.5e-6, 5e-324,
           2.2250738585072014e-308, 1.7976931348623157e308, 1e21, 1e22, 123456789012345.6, 100.0, 1e300,
           math.nan, math.inf, -math.inf, 2.0 ** 53, 2.0 ** 53 + 2, 0.30000000000000004]


def rand_double(rnd: random.Random) -> float:
    k = rnd.random()
    if k < 0.15:
        return rnd.choice(SPECIAL)
    if k < 0.3:   # any bit pattern: subnormals, NaN payloads, every exponent
        return struct.unpack("<d", rnd.getrandbits(64).to_bytes(8, "little"))[0]
    if k < 0.5:
        return rnd.choice([1, -1]) * 10 ** rnd.uniform(-12, 25)
    return rnd.gauss(0, 10 ** rnd.randint(-4, 6))


def test_floats_are_written_as_orjson_writes_them():
    rnd = random.Random(1)
    vals = SPECIAL + [rand_double(rnd) for _ in range(200_000)]
    vals += [float(f"1e{e}") for e in range(-30, 30)] + [float(f"-1.25e{e}") for e in range(-30, 30)]
    vals += [struct.unpack("<f", rnd.getrandbits(32).to_bytes(4, "little"))[0] for _ in range(50_000)]
    want = orjson.dumps([v if math.isfinite(v) else None for v in vals])
    got = hhr_mcap.format_floats(vals)
    if got != want:
        w, g = orjson.loads(want), orjson.loads(got)
        bad = [(v, orjson.dumps(v), hhr_mcap.format_floats([v])) for v, a, b in zip(vals, w, g) if a != b][:5]
        raise AssertionError(bad or "same values, different text")


def _gen_bindings(tmp_path_factory):
    """lcm-gen's Python bindings of procman's types (the nested ones: orders_t > cmd_desired_t > cmd_t)."""
    from conftest import REPO, program
    gen = tmp_path_factory.mktemp("gen")
    files = sorted(str(p) for p in (REPO / "lcmtypes" / "procman_lcm").glob("*.lcm"))
    subprocess.run([program("lcm-gen"), "-p", "--ppath", str(gen), *files], check=True)
    return gen


@pytest.fixture(scope="module")
def every_type(tmp_path_factory):
    """(name, struct, lcm-gen class) for every hhr type and every procman_lcm type."""
    import importlib
    structs = lcmschema.load_structs()
    gen = _gen_bindings(tmp_path_factory)
    sys.path.insert(0, str(gen))
    # another test may have imported a procman_lcm of its own (test_export's one-type package)
    saved = {k: sys.modules.pop(k) for k in list(sys.modules) if k.split(".")[0] == "procman_lcm"}
    try:
        out = [(n, structs[n], cls) for n, cls in msgs.TYPES.items()]
        for key, s in structs.items():
            if s.package == "procman_lcm":
                out.append((key, s, getattr(importlib.import_module(f"procman_lcm.{s.name}"), s.name)))
        yield structs, out
    finally:
        sys.path.remove(str(gen))
        for k in [k for k in sys.modules if k.split(".")[0] == "procman_lcm"]:
            del sys.modules[k]
        sys.modules.update(saved)


STRINGS = ["", "x", "grün", "a b", "tab\there", "nl\nq\"b\\s", "".join(map(chr, range(1, 32))) + "\x7f",
           "\u2028 \U0001F916 日本"]


def fill(m, s, structs, rnd, classes):
    """Random values into lcm-gen message ``m`` of struct ``s`` (variable arrays sized first)."""
    sizes = {f.dims[0]: rnd.randint(0, 3) for f in s.fields if f.dims and not f.dims[0].isdigit()}

    def val(f):
        t = f.type
        if t == "string":
            return rnd.choice(STRINGS)
        if t == "boolean":
            return rnd.random() < .5
        if t == "double":
            return rand_double(rnd)
        if t == "float":
            return struct.unpack(">f", struct.pack(">f", rnd.gauss(0, 10 ** rnd.randint(-3, 3))))[0]
        if t in lcmschema._INT_RANGE:
            lo, hi = lcmschema._INT_RANGE[t]
            return rnd.choice([lo, hi, 0, rnd.randint(lo, hi), rnd.randint(-100, 100)])
        sub = lcmschema.resolve(t, s.package, structs)
        o = classes[sub.full_name]()
        fill(o, sub, structs, rnd, classes)
        return o

    def arr(f, dims):
        k = int(dims[0]) if dims[0].isdigit() else sizes[dims[0]]
        if len(dims) > 1:
            return [arr(f, dims[1:]) for _ in range(k)]
        v = [val(f) for _ in range(k)]
        return bytes(v) if f.type == "byte" else v

    for f in s.fields:
        if f.name in sizes:
            setattr(m, f.name, sizes[f.name])
        elif f.dims:
            setattr(m, f.name, arr(f, f.dims))
        else:
            setattr(m, f.name, val(f))


def python_json(s, structs, cls, data) -> bytes:
    """What the Python path writes: the generated decoder's Record where the type allows, else
    lcm-gen's decode through make_to_dict; orjson."""
    fast = lcmschema.make_decoder(s)
    if fast is not None:
        return lcmschema.dumps(fast(data))
    return lcmschema.dumps(lcmschema.make_to_dict(s, structs)(cls.decode(data)))


def test_every_type_writes_the_python_paths_json_byte_for_byte(every_type):
    structs, types = every_type
    classes = {n if "." in n else f"hhr.{n}": c for n, _, c in types}
    rnd = random.Random(7)
    seen_nested = False
    for name, s, cls in types:
        codec = hhr_mcap.LcmCodec(lcmschema.native_spec(s, structs))
        seen_nested |= any(f.type not in lcmschema.PRIMITIVES for f in s.fields)
        for _ in range(300):
            m = cls()
            fill(m, s, structs, rnd, classes)
            data = m.encode()
            want = python_json(s, structs, cls, data)
            assert codec.json(data) == want, name
            assert orjson.loads(want).keys() == {f.name for f in s.fields}
    assert seen_nested, "no nested type was tested"


def test_malformed_payloads_are_refused_as_the_python_decoders_refuse_them(every_type):
    structs, types = every_type
    classes = {n if "." in n else f"hhr.{n}": c for n, _, c in types}
    rnd = random.Random(11)
    for name, s, cls in types:
        codec = hhr_mcap.LcmCodec(lcmschema.native_spec(s, structs))
        m = cls()
        fill(m, s, structs, rnd, classes)
        data = m.encode()
        for cut in sorted({0, 4, 8, 9, len(data) // 2, len(data) - 1}):
            if cut >= len(data):
                continue
            with pytest.raises(ValueError):
                codec.json(data[:cut])
            with pytest.raises((ValueError, struct.error, IndexError)):
                python_json(s, structs, cls, data[:cut])
        assert codec.json(data + b"\0\0") == python_json(s, structs, cls, data + b"\0\0")   # trailing bytes ignored
    # a negative length (joint_state2_t.n) and a string length beyond the payload
    js = msgs.joint_state2_t()
    js.n, js.angle, js.vel = 1, [0.5], [0.0]
    d = bytearray(js.encode())
    codec = hhr_mcap.LcmCodec(lcmschema.native_spec(structs["joint_state2_t"], structs))
    i = [f.name for f in structs["joint_state2_t"].fields].index("n")
    off = 8 + sum(8 if f.type in ("int64_t", "double") else 4 for f in structs["joint_state2_t"].fields[:i])
    struct.pack_into(">i", d, off, -1)
    with pytest.raises(ValueError):
        codec.json(bytes(d))


def test_invalid_utf8_is_replaced_as_python_replaces_it():
    structs = lcmschema.load_structs()
    s = structs["process_status_t"]
    codec = hhr_mcap.LcmCodec(lcmschema.native_spec(s, structs))
    dec = lcmschema.make_decoder(s)
    rnd = random.Random(5)
    base = msgs.process_status_t()
    base.message = "MARK"
    data = base.encode()
    at = data.index(b"MARK")
    for _ in range(2000):
        junk = bytes(rnd.choice([rnd.randint(0x80, 0xff), rnd.randint(0, 0x7f), 0xc0, 0xed, 0xf4, 0xf5])
                     for _ in range(rnd.randint(1, 6)))
        d = data[:at - 4] + struct.pack(">i", len(junk) + 1) + junk + data[at + 4:]
        assert codec.json(d) == lcmschema.dumps(dec(d)), junk


def test_frame_transform_is_wire_pys_encoding():
    rnd = random.Random(9)
    enc = FrameTransformsEncoder()
    picks = [0.0, -0.0, 1.0, math.nan, math.inf, 1e-300]
    for _ in range(5000):
        t = [rnd.choice(picks) if rnd.random() < .3 else rnd.gauss(0, 1) for _ in range(3)]
        q = [rnd.choice(picks) if rnd.random() < .3 else rnd.gauss(0, 1) for _ in range(4)]
        ns = rnd.choice([0, 999, 10 ** 9, rnd.randint(0, 2 ** 62), 1_797_000_000_123_456_789])
        child = rnd.choice(["robot", "truth/robot", "", "x" * 200, "grün"])
        parent = rnd.choice(["world", ""])
        want = enc.transform(ns, parent, child, t, q)
        got = hhr_mcap.frame_transform(ns, parent, child, t, q)
        assert got == want, (ns, parent, child, t, q)


def mcap_content(path):
    """Everything a reader sees: per message its schema, channel (topic, encoding, metadata), id,
    sequence, times and bytes in file order; metadata; statistics."""
    from mcap.reader import make_reader
    with open(path, "rb") as fh:
        r = make_reader(fh)
        ms = [(s.name, s.encoding, s.data, c.id, c.topic, c.message_encoding, dict(c.metadata), m.sequence,
               m.log_time, m.publish_time, m.data) for s, c, m in r.iter_messages(log_time_order=False)]
        st = r.get_summary().statistics
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
        return ms, meta, st.message_count, dict(st.channel_message_counts), st.channel_count


def drawing_log(path, seconds=2.0, seed=4):
    """A drawing-rig-shaped log (the channels whose views the native path derives differently:
    STATE_ROBOT, TRUTH_ROBOT, JOINT_STATE, EE_TARGET, poses), EE_TARGET before the first
    JOINT_STATE (no tip yet), a truncated STATE_ROBOT and a foreign payload."""
    import lcm
    rnd = random.Random(seed)
    w = lcm.EventLog(str(path), "w", overwrite=True)
    st, js, ee, rb, jc, imu = (msgs.state2_t(), msgs.joint_state2_t(), msgs.ee_target2_t(), msgs.rigid_body_t(),
                               msgs.joint_cmd2_t(), msgs.imu_t())
    js.n = jc.n = 5
    t0 = 1_797_000_000_000_000
    x = [0.5, 0.1, 0.2]
    for k in range(int(seconds * 1000)):
        u, lt = 1_000_000_000 + k * 1000, t0 + k * 1000
        x = [a + rnd.gauss(0, 1e-4) for a in x]
        q = (math.cos(k * 1e-3), 0.0, math.sin(k * 1e-3), 0.0)
        st.utime, st.pos, st.quat, st.vel = u, x, q, [rnd.gauss(0, .01) for _ in range(3)]
        w.write_event(lt, "STATE_ROBOT", st.encode())
        ee.utime, ee.pos, ee.axis = u, [a + rnd.gauss(0.1, 1e-3) for a in x], [0.0, 0.0, -1.0]
        w.write_event(lt + 10, "EE_TARGET", ee.encode())
        imu.utime, imu.accel, imu.gyro = u, [rnd.gauss(0, 1) for _ in range(3)], [math.nan, -0.0, 1e-300]
        w.write_event(lt + 20, "IMU", imu.encode())
        if k % 5 == 3:
            js.utime, js.angle, js.vel = u, [0.5 + 0.1 * math.sin(k * 1e-2 + i) for i in range(3)] + [0.1, -0.05], [0.0] * 5
            w.write_event(lt + 30, "JOINT_STATE", js.encode())
            jc.utime, jc.angle = u, list(js.angle)
            w.write_event(lt + 31, "JOINT_CMD", jc.encode())
            rb.utime = rb.utime_recv = u
            rb.pos, rb.quat, rb.tracked = [a + 0.1 for a in x], q, True
            w.write_event(lt + 40, "TRUTH_TIP", rb.encode())
        if k % 10 == 7:
            rb.pos, rb.frame = x, k
            w.write_event(lt + 50, "MOCAP_ROBOT", rb.encode())
            st.pos = [a + 1e-3 for a in x]
            w.write_event(lt + 60, "TRUTH_ROBOT", st.encode())
        if k == 500:
            w.write_event(lt + 70, "STATE_ROBOT", st.encode()[:30])
            w.write_event(lt + 71, "LCM_SELF_TEST", b"\x01" * 16)
    w.close()


@pytest.mark.parametrize("thread", [True, False])
def test_native_path_writes_what_the_python_path_writes_on_a_drawing_rig_log(tmp_path, thread):
    """The whole export of a log with every derived view (the /tf of each pose, the tool chain,
    the ESKF-vs-truth and tip-vs-target errors): the native path (write_lcm, the writer's thread or
    not) and the mcap package's writer through Converter.convert write the same file content,
    channel ids and sequence numbers included, and count the same undecoded payloads."""
    from hhr.foxglove import export as ex
    log = tmp_path / "d.lcmlog"
    drawing_log(log)
    orig = ex.McapSink.__init__

    def init(self, path, chunk_size=1 << 20, writer=None, thread_=thread):
        orig(self, path, chunk_size, writer, thread_)
    ex.McapSink.__init__ = init
    try:
        rn = ex.export(log, tmp_path / "n.mcap", writer="native")
    finally:
        ex.McapSink.__init__ = orig
    rp = ex.export(log, tmp_path / "p.mcap", writer="python")
    assert rn.summary() == rp.summary()
    assert rn.undecoded == {"STATE_ROBOT": 1, "LCM_SELF_TEST": 1}
    assert {"/tf", "/hhr/error", "STATE_ROBOT", "EE_TARGET", "JOINT_STATE"} <= set(rn.topics)
    n, p = mcap_content(tmp_path / "n.mcap"), mcap_content(tmp_path / "p.mcap")
    errs = [json.loads(m[10]) for m in n[0] if m[4] == "/hhr/error"]
    assert any("tip_err_m" in e for e in errs) and any("eskf_pos_err_m" in e for e in errs)
    assert n == p


def test_tip_error_is_the_converters():
    from hhr.foxglove.convert import Converter
    conv = Converter()
    rnd = random.Random(2)
    for _ in range(3000):
        tip = tuple(rand_double(rnd) for _ in range(3))
        pos = tuple(rand_double(rnd) for _ in range(3))
        u = rnd.randint(0, 2 ** 62)
        conv._tip = tip
        out = []
        conv._p_target("EE_TARGET", u, pos, None, 0, out)
        assert hhr_mcap.tip_error(u, list(tip), list(pos)) == out[0][1]


def edge_log(path, n=3000, seed=7):
    """JOINT_STATE with every case of the tool chain: 5 joints (reachable, unreachable: the forearm
    spheres do not meet, NaN, +-inf, a division by zero), 1 joint (single-axis), 3 joints (no
    chain), the first one before any STATE_ROBOT (no tip, /tf not yet registered); TRUTH_ROBOT
    near, far from and before any STATE_ROBOT, out of order; EE_TARGET with and without a tip."""
    import lcm
    rnd = random.Random(seed)
    w = lcm.EventLog(str(path), "w", overwrite=True)
    st, js, ee = msgs.state2_t(), msgs.joint_state2_t(), msgs.ee_target2_t()
    t0 = 1_797_000_000_000_000

    def angles():
        k = rnd.random()
        if k < 0.1:
            return [rnd.choice([math.nan, math.inf, -math.inf, 1e300, 0.0]) for _ in range(5)]
        if k < 0.2:
            return [rnd.uniform(-3.2, 3.2) for _ in range(5)]          # often unreachable
        if k < 0.25:
            return [rnd.uniform(-0.2, 0.3)]                           # single-axis
        if k < 0.28:
            return [0.5, 0.5, 0.5]
        if k < 0.31:
            a = rnd.uniform(-1, 1)
            return [a, a, a] + [rnd.choice([math.inf, math.nan, 0.2]), rnd.choice([-math.inf, 0.1])]
        return [0.5 + rnd.gauss(0, 0.2) for _ in range(3)] + [rnd.gauss(0, 0.5), rnd.gauss(0, 0.5)]

    for k in range(n):
        u, lt = 1_000_000_000 + k * 1000, t0 + k * 1000
        a = angles()
        js.utime, js.n, js.angle, js.vel = u, len(a), a, [0.0] * len(a)
        w.write_event(lt, "JOINT_STATE", js.encode())
        if k > 2:
            st.utime, st.pos, st.quat = u, [rand_double(rnd) if k % 97 == 0 else rnd.gauss(0, 1) for _ in range(3)], \
                (math.cos(k * 1e-3), 0.0, math.sin(k * 1e-3), 0.0)
            w.write_event(lt + 10, "STATE_ROBOT", st.encode())
        if k % 3 == 0:
            st.utime = u + rnd.choice([0, -4000, 4999, 5001, -20000, 1000, -(k % 70) * 1000])
            st.pos = [rnd.gauss(0, 1) for _ in range(3)]
            w.write_event(lt + 20, "TRUTH_ROBOT", st.encode())
        if k % 2 == 1:
            ee.utime, ee.pos = u, [rnd.gauss(0, 1) for _ in range(3)]
            w.write_event(lt + 30, "EE_TARGET", ee.encode())
    w.close()


def test_tool_chain_and_truth_match_in_the_writer_are_the_converters_on_edge_cases(tmp_path):
    """The writer's own tool chain (/tf of the links, the tip) and ESKF truth match give the
    Python converter's bytes, and the same derive_errors (same keys, same counts, same order)."""
    from hhr.foxglove import export as ex
    log = tmp_path / "e.lcmlog"
    edge_log(log)
    rn = ex.export(log, tmp_path / "n.mcap", writer="native")
    rp = ex.export(log, tmp_path / "p.mcap", writer="python")
    assert list(rn.derive_errors.items()) == list(rp.derive_errors.items())
    assert {"JOINT_STATE: ValueError: the forearm spheres do not meet", "JOINT_STATE: ValueError: math domain error"} \
        <= set(rn.derive_errors)
    assert rn.summary() == rp.summary()
    n, p = mcap_content(tmp_path / "n.mcap"), mcap_content(tmp_path / "p.mcap")
    errs = [json.loads(m[10]) for m in n[0] if m[4] == "/hhr/error"]
    assert any("tip_err_m" in e for e in errs) and any("eskf_pos_err_m" in e for e in errs)
    assert sum(m[4] == "/tf" for m in n[0]) > 1000
    assert n == p


def damaged(rnd: random.Random, b: bytes) -> bytes:
    """``b`` with a few random injuries: bytes overwritten, garbage (sometimes a sync word) put in,
    a stretch cut out, the tail cut off."""
    from hhr.lcmlog import SYNC_BYTES
    b = bytearray(b)
    for _ in range(rnd.randint(1, 4)):
        k, at = rnd.random(), rnd.randrange(len(b))
        if k < 0.3:
            for i in range(rnd.randint(1, 40)):
                if at + i < len(b):
                    b[at + i] = rnd.randrange(256)
        elif k < 0.55:
            junk = bytes(rnd.randrange(256) for _ in range(rnd.randint(1, 60)))
            if rnd.random() < 0.5:
                junk = junk[:5] + SYNC_BYTES + junk[5:]
            b[at:at] = junk
        elif k < 0.8:
            del b[at:at + rnd.randint(1, 300)]
        else:
            del b[at:]
    return bytes(b)


def test_log_walk_reads_what_lcmlog_reads_on_damaged_logs(tmp_path):
    """hhr_mcap.LogWalk (the export's reader) yields LogReader's events and records its problems
    (kind, offset, bytes skipped, events lost, detail) on 300 randomly damaged logs."""
    from hhr.lcmlog import LogReader
    log = tmp_path / "d.lcmlog"
    drawing_log(log, seconds=0.3)
    good = log.read_bytes()
    rnd = random.Random(5)
    kinds = set()
    for i in range(300):
        data = good if i == 0 else damaged(rnd, good)
        p = tmp_path / f"x{i % 2}.lcmlog"
        p.write_bytes(data)
        with LogReader(p) as r:
            want = [(e.offset, e.number, e.timestamp, e.channel, e.data) for e in r]
            wp = [(x.kind, x.offset, x.skipped, x.lost_events, x.detail) for x in r.problems]
            walk = hhr_mcap.LogWalk(r._mm)
            got = list(walk)
            gp = walk.problems
            walk.release()
        assert got == want, i
        assert gp == wp, i
        kinds |= {x[0] for x in wp}
        if i == 0:
            assert not wp and len(want) > 1000
    assert kinds == {"corrupt", "truncated"}
    assert list(hhr_mcap.LogWalk(b"")) == []
