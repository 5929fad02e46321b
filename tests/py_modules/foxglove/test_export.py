"""hhr log export: the reference log into MCAP and back, read as a third party would (mcap reader,
jsonschema, protobuf from the file's own schemas), compared with lcm-gen's decode of the log."""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys

import jsonschema
import lcm
import pytest

from hhr import msgs
from hhr.foxglove import lcmschema
from hhr.foxglove.export import McapSink, export, native_writer, read_log
from integration.fox_util import ProtoDecoder, read_mcap, ts_ns

REF = "logs/reference/sim-world-6s.lcmlog"


def lcm_fields(m) -> dict:
    """A decoded lcm-gen message as plain Python values, field by field (its __slots__)."""
    out = {}
    for k in m.__slots__:
        v = getattr(m, k)
        out[k] = list(v) if isinstance(v, (list, tuple)) else v
    return out


def _writer_or_skip(kind: str) -> str:
    """The native writer (hhr_mcap, built by make build with cargo) is required where cargo is;
    only a machine without cargo exports with the mcap package's writer alone."""
    if kind == "native" and native_writer() is None:
        if shutil.which("cargo"):
            pytest.fail("hhr_mcap is not built although cargo is here: run make build")
        pytest.skip("no cargo on this machine: the native MCAP writer is not built")
    return kind


@pytest.fixture(scope="module", params=["native", "python"])
def exported(request, tmp_path_factory):
    """The reference log exported with each MCAP writer: the compiled one (the default) and the
    mcap package's (the fallback); every test below holds for both."""
    from conftest import REPO
    kind = _writer_or_skip(request.param)
    out = tmp_path_factory.mktemp("export") / f"ref-{kind}.mcap"
    res = export(REPO / REF, out, writer=kind)
    return REPO / REF, out, res


def test_every_message_round_trips_field_for_field(exported):
    log, out, res = exported
    events = [ev for ev in lcm.EventLog(str(log)) if msgs.type_of(ev.data) is not None]
    assert len(events) > 7000
    got = [(s, c, m) for s, c, m in read_mcap(out) if not c.topic.startswith("/")]
    assert len(got) == len(events)
    for ev, (schema, ch, m) in zip(events, got):
        dec = msgs.decode(ev.data)
        assert ch.topic == ev.channel
        assert schema.name == f"hhr.{type(dec).__name__}" and schema.encoding == "jsonschema"
        assert ch.message_encoding == "json"
        assert ch.metadata["lcm_fingerprint"] == ev.data[:8].hex()
        assert m.log_time == ev.timestamp * 1000, "log time: when the logger received it"
        assert m.publish_time == dec.utime * 1000, "publish time: the bus utime"
        want = lcm_fields(dec)
        have = json.loads(m.data)
        assert have.keys() == want.keys()
        for k, v in want.items():
            if isinstance(v, float) and not math.isfinite(v):
                assert have[k] is None
            else:
                assert have[k] == v, (ev.channel, k)   # exact: floats survive JSON as repr
    # sequence numbers count each channel's messages from 1, in file order
    seqs: dict = {}
    for _, ch, m in read_mcap(out):
        seqs[ch.id] = seqs.get(ch.id, 0) + 1
        assert m.sequence == seqs[ch.id], ch.topic
    # the counts the export reports are what the file holds, per topic
    per_topic: dict = {}
    for _, ch, _ in read_mcap(out):
        per_topic[ch.topic] = per_topic.get(ch.topic, 0) + 1
    assert res.topics == per_topic and res.messages_out == sum(per_topic.values())
    # what was not exported is counted, by channel
    assert res.undecoded == {"LCM_SELF_TEST": 1}
    assert res.messages_in == len(events) + 1


def test_both_writers_write_the_same_file_content(tmp_path):
    """The native writer and the mcap package's write the same schemas, channels, messages (times,
    sequence, bytes), metadata and statistics; the summary is complete for a seeking reader."""
    from mcap.reader import make_reader

    from conftest import REPO
    _writer_or_skip("native")
    files = {k: tmp_path / f"{k}.mcap" for k in ("native", "python")}
    for k, f in files.items():
        export(REPO / REF, f, writer=k)
    content = {}
    for k, f in files.items():
        with open(f, "rb") as fh:
            r = make_reader(fh)
            msgs_ = [(s.name, s.encoding, s.data, c.topic, c.message_encoding, dict(c.metadata), m.sequence,
                      m.log_time, m.publish_time, m.data) for s, c, m in r.iter_messages(log_time_order=False)]
            summ = r.get_summary()
            meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
            st = summ.statistics
            content[k] = (msgs_, meta, st.message_count, dict(st.channel_message_counts),
                          st.message_start_time, st.message_end_time, len(summ.chunk_indexes) > 0)
    assert content["native"] == content["python"]
    with pytest.raises(ValueError, match="writer"):
        McapSink(tmp_path / "x.mcap", writer="fast")


def test_schemas_validate_every_message_and_carry_the_lcm_comments(exported):
    _, out, _ = exported
    validators = {}
    n = 0
    for schema, ch, m in read_mcap(out):
        if schema.encoding != "jsonschema":
            continue
        v = validators.get(schema.id)
        if v is None:
            sch = json.loads(schema.data)
            jsonschema.Draft202012Validator.check_schema(sch)
            v = validators[schema.id] = jsonschema.Draft202012Validator(sch)
        v.validate(json.loads(m.data))
        n += 1
    assert n > 7000
    st = {s.name: json.loads(s.data) for s, _, _ in read_mcap(out) if s.encoding == "jsonschema"}["hhr.state_t"]
    assert "m, world frame" in st["properties"]["pos"]["description"]
    assert st["properties"]["pos"]["minItems"] == 3
    assert "1 = STATUS_OK" in st["properties"]["status"]["description"]
    assert "IMU rate" in st["description"]


def test_a_message_the_schema_does_not_allow_is_rejected():
    """The generated schema is not vacuous: a wrong type, a missing field, a short array all fail."""
    structs = lcmschema.load_structs()
    v = jsonschema.Draft202012Validator(lcmschema.json_schema(structs["imu_t"], structs))
    good = {"utime": 1, "accel": [0.0, 0.0, 9.81], "gyro": [0.0, 0.0, 0.0], "seq": 3}
    v.validate(good)
    for bad in ({**good, "seq": 1.5}, {k: x for k, x in good.items() if k != "gyro"},
                {**good, "accel": [0.0, 1.0]}, {**good, "extra": 1}, {**good, "seq": 2 ** 31}):
        with pytest.raises(jsonschema.ValidationError):
            v.validate(bad)


def test_lcm_parse_matches_the_generated_bindings():
    """Every .lcm struct parses to the fields lcm-gen generated, in order."""
    structs = lcmschema.load_structs()
    for name, cls in msgs.TYPES.items():
        assert [f.name for f in structs[name].fields] == list(cls.__slots__), name


def test_non_finite_floats_become_null(tmp_path):
    m = msgs.state2_t()
    m.utime = 5
    m.pos = (float("nan"), 1.0, float("inf"))
    m.quat = (1.0, 0.0, 0.0, 0.0)
    log = tmp_path / "nan.lcmlog"
    w = lcm.EventLog(str(log), "w", overwrite=True)
    w.write_event(1000, "STATE_ROBOT", m.encode())
    w.write_event(2000, "STATE_ROBOT", b"\x00" * 4)          # too short for a fingerprint
    w.write_event(3000, "STATE_ROBOT", m.encode()[:30])      # truncated
    w.close()
    res = export(log, tmp_path / "nan.mcap")
    assert res.undecoded == {"STATE_ROBOT": 2}
    (s, c, got), = [x for x in read_mcap(tmp_path / "nan.mcap") if x[1].topic == "STATE_ROBOT"]
    d = json.loads(got.data)
    assert d["pos"] == [None, 1.0, None]
    jsonschema.validate(d, json.loads(s.data))


def test_transforms_match_the_logs_poses(exported):
    log, out, _ = exported
    poses = {"mocap/robot": [], "truth/robot": []}
    for ev in lcm.EventLog(str(log)):
        if ev.channel in ("MOCAP_ROBOT", "TRUTH_ROBOT"):
            m = msgs.decode(ev.data)
            poses[ev.channel.lower().replace("_", "/")].append((ev.timestamp, m.utime, m.pos, m.quat))
    pd = ProtoDecoder()
    tfs = {"mocap/robot": [], "truth/robot": []}
    for schema, ch, m in read_mcap(out):
        if ch.topic == "/tf":
            assert schema.name == "foxglove.FrameTransforms" and schema.encoding == "protobuf"
            for t in pd.decode(schema.name, schema.data, m.data)["transforms"]:
                assert t["parent_frame_id"] == "world"
                tfs[t["child_frame_id"]].append((m, t))
    for frame, want in poses.items():
        assert len(tfs[frame]) == len(want) > 500
        for (log_us, utime, pos, quat), (m, t) in zip(want, tfs[frame]):
            # stamped with the log time (the clock Foxglove plays by); the bus time is the publish time
            assert ts_ns(t["timestamp"]) == m.log_time == log_us * 1000
            assert m.publish_time == utime * 1000
            tr, r = t["translation"], t["rotation"]
            assert [tr["x"], tr["y"], tr["z"]] == list(pos)
            assert [r["w"], r["x"], r["y"], r["z"]] == list(quat)


def test_rig_status_is_a_foxglove_log(exported):
    log, out, _ = exported
    pd = ProtoDecoder()
    logs = [pd.decode(s.name, s.data, m.data) for s, c, m in read_mcap(out) if c.topic == "/log"]
    status = [(ev.timestamp, msgs.decode(ev.data)) for ev in lcm.EventLog(str(log)) if ev.channel == "RIG_STATUS"]
    assert len(logs) == len(status) > 0
    for lg, (log_us, st) in zip(logs, status):
        assert st.process in lg["name"]
        assert lg["level"] in ("INFO", "WARNING", "ERROR")
        assert ts_ns(lg["timestamp"]) == log_us * 1000


def test_read_log_is_the_lcm_event_stream(exported):
    log, _, _ = exported
    a = [(ev.timestamp, ev.channel, ev.data) for ev in lcm.EventLog(str(log))]
    b = [(t, c, d) for t, c, d, _ in read_log(log)]
    assert a == b


def test_cli_exports_and_names_what_it_could_not(tmp_path):
    from conftest import REPO
    out = tmp_path / "x.mcap"
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "log", "export", str(REPO / REF), "-o", str(out), "--json"],
                       capture_output=True, text=True, timeout=600, cwd=REPO)
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["undecoded"] == {"LCM_SELF_TEST": 1} and s["topics"]["/tf"] > 1000
    assert out.exists()
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "log", "export", str(tmp_path / "none.lcmlog")],
                       capture_output=True, text=True, timeout=120, cwd=REPO)
    assert p.returncode == 2 and "no such log" in p.stderr


def test_scene_lines_progress_and_paint(tmp_path):
    """The example scene's lines and mesh, a LINE_PROGRESS and a PAINT_STATE become SceneUpdates
    Foxglove can decode, with nothing failing on the way."""
    from hhr.foxglove.convert import Converter
    from hhr.viewer.scene import example_scene
    sc = example_scene(n_faces=50, n_lines=3)
    conv = Converter(scene=sc)
    log = tmp_path / "scene.lcmlog"
    w = lcm.EventLog(str(log), "w", overwrite=True)
    lp = msgs.line_progress2_t()
    lp.utime, lp.line_id, lp.start_completion, lp.end_completion, lp.n_lines, lp.n_completed = 7, 1, 0.4, 0.3, 3, 0
    w.write_event(1000, "LINE_PROGRESS", lp.encode())
    mesh = sc["meshes"][0]
    ps = msgs.paint_state_t()
    ps.utime, ps.mesh, ps.n_cells = 8, mesh["id"], len(mesh["faces"])
    ps.paint = [i / ps.n_cells for i in range(ps.n_cells)]
    ps.required = [1.0] * ps.n_cells
    w.write_event(2000, "PAINT_STATE", ps.encode())
    w.close()
    export(log, tmp_path / "s.mcap", converter=conv)
    assert conv.derive_errors == {}
    pd = ProtoDecoder()
    ups = {}
    for s, c, m in read_mcap(tmp_path / "s.mcap"):
        if c.topic.startswith("/scene/"):
            d = pd.decode(s.name, s.data, m.data)
            assert all(ts_ns(e["timestamp"]) == m.log_time for e in d["entities"]), "stamped with the log time"
            ups.setdefault(c.topic, []).append(d)
    first, prog = ups["/scene/drawing"]
    assert {e["id"] for e in first["entities"]} == {f"line/{l['id']}" for l in sc["lines"]}
    (line1,) = [e for e in prog["entities"] if e["id"] == "line/1"]
    assert len(line1["lines"]) == 3, "the whole line, and the parts drawn from its start and from its end"
    (text,) = [e for e in prog["entities"] if e["id"] == "progress"]
    assert text["texts"][0]["text"] == "0/3 lines"
    bare, painted = ups["/scene/paint"]
    tri = painted["entities"][0]["triangles"][0]
    assert len(tri["points"]) == len(tri["colors"]) == 3 * ps.n_cells
    assert tri["colors"][0] != tri["colors"][-1], "coloured by the paint"


def test_paint_updates_colour_the_mesh_as_the_mirror_rebuilds_them(tmp_path):
    """PAINT_STATE as the rigs publish it (hhr.paint_update_t, small updates): the exporter rebuilds
    the paint with hhr.paint_wire and draws it; an update of another mesh is counted, not drawn."""
    from hhr.foxglove.convert import Converter
    from hhr.paint_wire import full_update
    from hhr.viewer.scene import example_scene
    sc = example_scene(n_faces=50, n_lines=1)
    conv = Converter(scene=sc)
    mesh = sc["meshes"][0]
    n = len(mesh["faces"])
    log = tmp_path / "paint.lcmlog"
    w = lcm.EventLog(str(log), "w", overwrite=True)
    w.write_event(1000, "PAINT_STATE", full_update(8, mesh["id"], [i / n for i in range(n)], [1.0] * n).encode())
    w.write_event(2000, "PAINT_STATE", full_update(9, mesh["id"], [0.5] * n, [1.0] * n, seq=1).encode())
    w.close()
    export(log, tmp_path / "p.mcap", converter=conv)
    assert conv.derive_errors == {}
    pd = ProtoDecoder()
    painted = [pd.decode(s.name, s.data, m.data) for s, c, m in read_mcap(tmp_path / "p.mcap")
               if c.topic == "/scene/paint"]
    assert len(painted) == 3, "the bare mesh, then one picture per update"
    first, second = (d["entities"][0]["triangles"][0]["colors"] for d in painted[1:])
    assert first[0] != first[-1], "the gradient of the first update"
    assert second[0] == second[-1], "the uniform paint of the second"


def test_tool_chain_composes_to_five_axis_forward():
    """The /tf chain robot -> delta -> platform -> pitch -> yaw -> tip, composed, is the tip and
    tool axis hhr.kinematics.five_axis_forward computes with its own algebra."""
    import numpy as np
    from hhr.foxglove.convert import ToolChain, _quat_R
    from hhr.kinematics import five_axis_forward
    dut = ToolChain()
    g = dut.g
    rng = np.random.default_rng(1)
    for _ in range(50):
        a = [*rng.uniform(0.2, 1.0, 3), rng.uniform(-0.25, 0.6), rng.uniform(-1.0, 1.0)]
        frames = dut.frames(a)
        assert [c for _, c, _, _ in frames] == ["delta", "platform", "pitch", "yaw", "tip"]
        T = np.eye(4)
        for _, _, t, q in frames:
            L = np.eye(4)
            L[:3, :3], L[:3, 3] = _quat_R(*q), t
            T = T @ L
        tip_d, axis_d = five_axis_forward(a, g)
        R_bd, t_bd = g.T_body_delta[:3, :3], g.T_body_delta[:3, 3]
        assert np.allclose(T[:3, 3], R_bd @ tip_d + t_bd, atol=1e-12)
        assert np.allclose(T[:3, 2], R_bd @ axis_d, atol=1e-12), "the tip frame's z is the tool axis"
    (_, child, t, _), = dut.frames([0.05])
    assert child == "nozzle"
    assert np.allclose(t, dut.T_body_nozzle[:3, :3] @ [0, 0, 0.05] + dut.T_body_nozzle[:3, 3])


def test_scalar_delta_kinematics_is_delta_forward():
    """ToolChain.delta (scalars, for the bus rate) is hhr.kinematics.delta_forward (numpy) over the
    joint range, the assembly mode included, and refuses the same unreachable angles."""
    import numpy as np
    from hhr.foxglove.convert import ToolChain
    from hhr.kinematics import delta_forward
    dut = ToolChain()
    rng = np.random.default_rng(7)
    n_bad = 0
    for a in rng.uniform(-1.5, 2.5, (2000, 3)):
        try:
            want = delta_forward(a, dut.g)
        except ValueError:
            n_bad += 1
            with pytest.raises(ValueError):
                dut.delta(*a)
            continue
        assert np.allclose(dut.delta(*a), want, atol=1e-12, rtol=0), a
    assert 0 < n_bad < 2000, "the range covers reachable and unreachable angles"


def test_error_topic_tip_against_target():
    """/hhr/error: the measured tip (JOINT_STATE on STATE_ROBOT) minus EE_TARGET, valid against its schema."""
    import numpy as np
    from hhr.foxglove.convert import Converter, ToolChain
    from hhr.kinematics import five_axis_forward
    dut = Converter()
    s = msgs.state2_t()
    s.utime, s.pos, s.quat = 1, (1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0)
    dut.convert("STATE_ROBOT", s.encode(), 10)
    j = msgs.joint_state2_t()
    j.utime, j.n, j.angle, j.vel = 1, 5, [0.5, 0.6, 0.4, 0.1, -0.2], [0.0] * 5
    dut.convert("JOINT_STATE", j.encode(), 10)
    e = msgs.ee_target2_t()
    e.utime, e.pos, e.axis = 2, (1.1, 2.0, 2.9), (0.0, 0.0, 1.0)
    out = dut.convert("EE_TARGET", e.encode(), 20)
    assert dut.derive_errors == {}
    (t, data, _), = [o for o in out if o[0].topic == "/hhr/error"]
    d = json.loads(data)
    jsonschema.validate(d, json.loads(t.schema_data))
    g = ToolChain().g
    tip_d, _ = five_axis_forward(j.angle, g)
    tip = g.T_body_delta[:3, :3] @ tip_d + g.T_body_delta[:3, 3] + np.array(s.pos)
    assert np.allclose(d["tip_err_m"], tip - np.array(e.pos), atol=1e-12)


def test_generated_decoder_matches_lcm_gen_on_every_type():
    """For each hhr type, a message with variable arrays, strings and non-ASCII text decodes to
    the same fields with the generated decoder as with lcm-gen's, and truncation is refused."""
    import random
    import struct
    rnd = random.Random(3)
    structs = lcmschema.load_structs()
    for name, cls in msgs.TYPES.items():
        s = structs[name]
        dec = lcmschema.make_decoder(s)
        assert dec is not None, name
        m = cls()
        sizes = {}
        for f in s.fields:     # a size field first, then the arrays it sizes
            if f.dims and not f.dims[0].isdigit():
                sizes[f.dims[0]] = rnd.randint(0, 4)
        for f in s.fields:
            n = sizes.get(f.name)
            if n is not None:
                setattr(m, f.name, n)
                continue
            def val():
                return {"string": lambda: rnd.choice(["", "x", "grün", "a b"]), "boolean": lambda: rnd.random() < .5,
                        "double": lambda: rnd.gauss(0, 1e3), "float": lambda: struct.unpack("f", struct.pack("f", rnd.gauss(0, 1)))[0],
                        "byte": lambda: rnd.randint(0, 255)}.get(f.type, lambda: rnd.randint(-100, 100))()
            if f.dims:
                k = int(f.dims[0]) if f.dims[0].isdigit() else sizes[f.dims[0]]
                v = [val() for _ in range(k)]
                setattr(m, f.name, bytes(v) if f.type == "byte" else v)
            else:
                setattr(m, f.name, val())
        data = m.encode()
        want, got = cls.decode(data), dec(data)
        for k in cls.__slots__:
            a, b = getattr(want, k), got[k]
            assert (list(a) if isinstance(a, (list, tuple, bytes)) else a) == \
                   (list(b) if isinstance(b, (list, tuple)) else b), (name, k)
        for cut in (9, len(data) - 1):
            if cut < len(data) and cut > 8:
                with pytest.raises((ValueError, struct.error)):
                    dec(data[:cut])


# procman's published wire type for PM_OUTPUT (procman_lcm/output_t.lcm, as procman ships it)
PM_OUTPUT_LCM = """package procman_lcm;

struct output_t {
    int64_t utime;
    string deputy_id;
    int16_t num_commands;
    string command_ids[num_commands];
    string text[num_commands];
}
"""


def test_pm_output_becomes_log_lines(tmp_path, monkeypatch):
    """With procman's type in lcmtypes/procman_lcm/ and its lcm-gen bindings on the path (as the
    build makes them), PM_OUTPUT is exported as JSON and each command's text as a /log line."""
    import shutil
    from conftest import REPO, program
    from hhr.foxglove.convert import Converter
    lcm_dir = tmp_path / "lcmtypes"
    shutil.copytree(REPO / "lcmtypes", lcm_dir, ignore=shutil.ignore_patterns("procman_lcm"))
    (lcm_dir / "procman_lcm").mkdir()
    (lcm_dir / "procman_lcm" / "output_t.lcm").write_text(PM_OUTPUT_LCM)
    gen = tmp_path / "gen"
    subprocess.run([program("lcm-gen"), "-p", "--ppath", str(gen), str(lcm_dir / "procman_lcm" / "output_t.lcm")],
                   check=True)
    monkeypatch.syspath_prepend(str(gen))
    from procman_lcm.output_t import output_t
    m = output_t()
    m.utime, m.deputy_id, m.num_commands = 42, "localhost", 2
    m.command_ids, m.text = ["eskf", "sim"], ["eskf: started\r\n", ""]
    log = tmp_path / "pm.lcmlog"
    w = lcm.EventLog(str(log), "w", overwrite=True)
    w.write_event(1000, "PM_OUTPUT", m.encode())
    w.close()
    conv = Converter(lcm_dir=lcm_dir)
    res = export(log, tmp_path / "pm.mcap", converter=conv)
    assert res.undecoded == {} and conv.derive_errors == {}
    got = {c.topic: (s, msg) for s, c, msg in read_mcap(tmp_path / "pm.mcap")}
    s, msg = got["PM_OUTPUT"]
    assert s.name == "procman_lcm.output_t"
    assert json.loads(msg.data) == {"utime": 42, "deputy_id": "localhost", "num_commands": 2,
                                    "command_ids": ["eskf", "sim"], "text": ["eskf: started\r\n", ""]}
    s, msg = got["/log"]
    lg = ProtoDecoder().decode(s.name, s.data, msg.data)
    assert lg["name"] == "localhost/eskf" and lg["message"] == "eskf: started"


def test_every_lcm_type_gets_a_schema_and_a_dict_nested_types_in_their_own_package():
    """procman_lcm's types nest unqualified names of their own package (orders_t's cmd_desired_t
    holds a cmd_t): they resolve there, as lcm-gen resolves them. Failing this made hhr-foxglove
    exit at start wherever procman's bindings are importable (under a real deputy)."""
    from hhr.foxglove import lcmschema
    structs = lcmschema.load_structs()
    assert "procman_lcm.orders_t" in structs
    for name, s in structs.items():
        sch = lcmschema.json_schema(s, structs)
        assert sch["properties"], name
    orders = lcmschema.json_schema(structs["procman_lcm.orders_t"], structs)
    assert {"cmd_desired_t", "cmd_t"} <= set(orders["$defs"])
    lcmschema.make_to_dict(structs["procman_lcm.deputy_info_t"], structs, {})


def test_reading_a_long_log_keeps_its_mapped_pages_out_of_memory(tmp_path, monkeypatch):
    """hhr.lcmlog hands the mapped pages behind the read position back (peak RSS would otherwise grow
    with the log: 455 MB exporting a 400 MB log); every event still reads, damaged stretches too."""
    import hhr.lcmlog as L
    log = tmp_path / "long.lcmlog"
    w = lcm.EventLog(str(log), "w", overwrite=True)
    payload = bytes(range(256)) * 16          # 4 KiB
    for i in range(3000):                      # ~12 MB
        w.write_event(1000 + i, "BLOB", payload + i.to_bytes(4, "big"))
    w.close()
    raw = bytearray(log.read_bytes())
    size = len(raw) // 3000                    # every event is the same size
    raw[1464 * size:1464 * size + 4] = b"\xff" * 4   # event 1464's header damaged, in the middle
    log.write_bytes(bytes(raw))
    monkeypatch.setattr(L, "RELEASE_BYTES", 1 << 20)

    def mapped_rss_kb(path) -> int:
        lines = open("/proc/self/smaps").read().splitlines()
        for i, line in enumerate(lines):
            if line.endswith(str(path)):
                return next(int(x.split()[1]) for x in lines[i + 1:] if x.startswith("Rss:"))
        raise AssertionError("log not mapped")
    with L.LogReader(log) as r:
        got = [(ts, ch, d) for ts, ch, d in r.iter_raw()]
        rss = mapped_rss_kb(log)
        problems = list(r.problems)
    assert len(problems) == 1, problems
    # 1463 too: an event not followed by a header is part of the damaged stretch (hhr.lcmlog)
    assert [int.from_bytes(d[-4:], "big") for _, _, d in got] == [i for i in range(3000) if i not in (1463, 1464)]
    assert all(d[:-4] == payload and ch == "BLOB" for _, ch, d in got)
    assert rss < 3 * 1024, f"{rss} kB of the 12 MB log still mapped in"
