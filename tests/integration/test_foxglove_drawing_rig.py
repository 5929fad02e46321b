"""A short drawing rig run exported to MCAP: the tool chain the export builds from JOINT_STATE
through hhr.kinematics, put on the simulator's true body pose, lands on the simulator's own tool
tip (TRUTH_TIP), and on the ESKF's pose within the estimator's error; every message round-trips;
the task's lines are in /scene/drawing. Also the rig's own hhr-foxglove served the run."""
from __future__ import annotations

import json
import subprocess
import sys

import jsonschema
import lcm
import numpy as np
import pytest

from conftest import REPO
from hhr import msgs
from integration.fox_util import ProtoDecoder, read_mcap

def quat_R(w, x, y, z):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def T_of(t):
    T = np.eye(4)
    r = t["rotation"]
    T[:3, :3] = quat_R(r["w"], r["x"], r["y"], r["z"])
    T[:3, 3] = [t["translation"][k] for k in "xyz"]
    return T


@pytest.fixture(scope="module")
def drawing_run(drawing_sim_run, tmp_path_factory):
    run_dir = drawing_sim_run
    tmp = tmp_path_factory.mktemp("export")
    out = tmp / "run.mcap"
    r = subprocess.run([sys.executable, "-m", "hhr.cli", "log", "export", str(run_dir), "-o", str(out), "--json"],
                       cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return run_dir, out, json.loads(r.stdout)


def test_tool_chain_lands_on_the_simulators_tip(drawing_run):
    run_dir, out, summary = drawing_run
    assert summary["scene"] and summary["scene"].endswith("scene.json"), "the run's scene is found beside the log"
    assert summary["derive_errors"] == {} and set(summary["undecoded"]) <= {"LCM_SELF_TEST"}, summary
    tips = {}
    for ev in lcm.EventLog(str(run_dir / "bus.lcmlog")):
        if ev.channel == "TRUTH_TIP":
            m = msgs.rigid_body_t.decode(ev.data)
            tips[m.utime] = np.array(m.pos)
    assert len(tips) > 100
    pd = ProtoDecoder()
    links = {}           # bus utime -> {child: (T_parent_child, parent)} of the tool chain
    bodies = {"truth/robot": {}, "robot": {}}   # frame -> bus utime -> T_world_body
    for schema, ch, m in read_mcap(out):
        if ch.topic != "/tf":
            continue
        u = m.publish_time // 1000   # the source message's bus utime
        for t in pd.decode(schema.name, schema.data, m.data)["transforms"]:
            c = t["child_frame_id"]
            if c in bodies:
                bodies[c][u] = T_of(t)
            elif t["parent_frame_id"] != "world" and not c.startswith("cmd/"):
                links.setdefault(u, {})[c] = (T_of(t), t["parent_frame_id"])
    n_truth = n_est = 0
    est_err = []
    for u, ln in links.items():
        if u not in tips or "tip" not in ln:
            continue
        chain = np.eye(4)
        f = "tip"
        while f != "robot":
            T, f = ln[f]
            chain = T @ chain
        if u in bodies["truth/robot"]:
            # the simulator's true body pose + the exported chain = the simulator's own tip
            tip = (bodies["truth/robot"][u] @ chain)[:3, 3]
            assert np.allclose(tip, tips[u], atol=1e-6), (tip, tips[u])
            n_truth += 1
        if u in bodies["robot"]:
            est_err.append(np.linalg.norm((bodies["robot"][u] @ chain)[:3, 3] - tips[u]))
            n_est += 1
    assert n_truth > 100 and n_est > 100
    assert np.median(est_err) < 0.005, "the ESKF's pose + the chain within the estimator's error of the true tip"


def test_every_drawing_message_round_trips_and_validates(drawing_run):
    run_dir, out, summary = drawing_run
    events = [ev for ev in lcm.EventLog(str(run_dir / "bus.lcmlog")) if msgs.type_of(ev.data) is not None]
    got = [(s, c, m) for s, c, m in read_mcap(out) if not c.topic.startswith("/")]
    assert len(got) == len(events)
    channels = set()
    validators = {}
    for ev, (s, c, m) in zip(events, got):
        dec = msgs.decode(ev.data)
        assert c.topic == ev.channel and m.log_time == ev.timestamp * 1000 and m.publish_time == dec.utime * 1000
        d = json.loads(m.data)
        for k in dec.__slots__:
            v = getattr(dec, k)
            assert d[k] == (list(v) if isinstance(v, (list, tuple)) else v), (ev.channel, k)
        v = validators.get(s.id) or validators.setdefault(s.id, jsonschema.Draft202012Validator(json.loads(s.data)))
        v.validate(d)
        channels.add(c.topic)
    assert {"STATE_ROBOT", "JOINT_STATE", "JOINT_CMD", "LINE_PROGRESS", "EE_TARGET", "IMU"} <= channels


def test_task_lines_and_progress_in_the_scene(drawing_run):
    run_dir, out, _ = drawing_run
    scene = json.loads((run_dir / "scene.json").read_text())
    pd = ProtoDecoder()
    ups = [pd.decode(s.name, s.data, m.data) for s, c, m in read_mcap(out) if c.topic == "/scene/drawing"]
    assert ups, "no /scene/drawing"
    first_ids = {e["id"] for e in ups[0]["entities"]}
    assert first_ids == {f"line/{l['id']}" for l in scene["lines"]}
    line0 = ups[0]["entities"][0]["lines"][0]["points"]
    want = scene["lines"][0]["points"]
    assert [p[k] for p in line0 for k in "xyz"] == pytest.approx([x for p in want for x in p])
    texts = [t["text"] for u in ups for e in u["entities"] for t in e.get("texts", [])]
    assert texts and texts[-1] == f"{len(scene['lines'])}/{len(scene['lines'])} lines"


def test_the_rigs_foxglove_server_ran(drawing_run):
    run_dir, _, _ = drawing_run
    text = (run_dir / "foxglove.stdout").read_text()
    assert "serving ws://127.0.0.1:" in text
    assert "scene " in text, "it picked up the planner's scene"
