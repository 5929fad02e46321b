"""hhr LCM messages -> Foxglove messages: one converter for the MCAP export and the live server.

For each bus message (channel, LCM payload, log time) ``Converter.convert``
returns the messages to write:

- the message itself on a topic named after its channel, as JSON with the
  type's generated JSON Schema (``hhr.<type>``, see ``lcmschema``); its
  publish time is the message's ``utime`` (bus time), its log time the
  logger's (live: when hhr-foxglove received it);
- where a Foxglove well-known schema fits, a derived message (protobuf,
  encoded by the Foxglove SDK), with the source's publish time and log time.
  Its header ``timestamp`` is the log time, the clock Foxglove plays by: a
  simulated rig's bus clock starts near 1000 s, not at the epoch, and a 3D
  panel looking up transforms at playback time must find them there. The bus
  time stays in the source message's JSON and in the publish time.

  ``/tf`` (foxglove.FrameTransforms)
      world -> ``robot`` from STATE_ROBOT (the ESKF estimate), world ->
      ``truth/robot`` from TRUTH_ROBOT, world -> ``mocap/<body>`` from
      MOCAP_<BODY> (any ``rigid_body_t`` channel: ``<channel lower-cased>``
      with ``_`` -> ``/``), and the tool chain under ``robot`` from JOINT_STATE
      through ``hhr.kinematics`` (five-axis: ``delta``, ``platform``,
      ``pitch``, ``yaw``, ``tip``; single-axis: ``nozzle``). (Not JOINT_CMD:
      at 1 kHz its chain cost more than the rest of the export together; the
      layout plots commanded against measured angles instead.)
  ``/scene/drawing`` (foxglove.SceneUpdate)
      the task's lines from the run's scene file, each redrawn on its
      LINE_PROGRESS with the drawn parts from both ends in green, and a
      progress label.
  ``/scene/paint`` (foxglove.SceneUpdate)
      the spray target mesh from the scene file, coloured by PAINT_STATE.
  ``/log`` (foxglove.Log)
      RIG_STATUS (one line per report; level from the process state) and
      procman's PM_OUTPUT (the commands' stdout/stderr), once procman's
      wire types (``lcmtypes/procman_lcm/``) and their bindings are built.
  ``/hhr/eskf_error`` (JSON)
      ESKF position error against TRUTH_ROBOT (simulated rigs: for scoring
      only, nothing reads it back), and the tip error against EE_TARGET.
"""
from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from foxglove.messages import (Color, FrameTransforms, LinePrimitive, LinePrimitiveLineType, Log,
                               LogLevel, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, TextPrimitive, Timestamp,
                               TriangleListPrimitive, Vector3)

from hhr import msgs
from hhr.foxglove import lcmschema
from hhr.foxglove.wire import FrameTransformsEncoder
from hhr.rotation import qrotate, quat_from_matrix

REPO = Path(__file__).resolve().parents[3]
_dumps = lcmschema.dumps
WORLD = "world"


@dataclass
class Topic:
    """One output channel: a topic with its schema (what MCAP and the WebSocket advertise)."""
    topic: str
    schema_name: str
    schema_encoding: str        # "jsonschema" or "protobuf"
    schema_data: bytes
    message_encoding: str       # "json" or "protobuf"
    metadata: dict = field(default_factory=dict)
    key: tuple = ()


def _ts(ns: int):
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def _quat_R(w, x, y, z) -> np.ndarray:
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class ToolChain:
    """Joint angles -> the frames from ``robot`` to the tool, with hhr.kinematics' model.

    The delta's forward kinematics is hhr.kinematics.delta_forward's algebra (sphere
    elimination, minimum-norm solution plus null space, the assembly mode ahead of every elbow)
    written out on scalars: numpy's per-call overhead made that function ~100 us, called at
    JOINT_STATE's 200 Hz; this is ~8 us. Tests hold it to delta_forward / five_axis_forward to 1e-12.
    """

    def __init__(self, five_axis_config: Path | None = None, single_axis_config: Path | None = None):
        from hhr.kinematics import FiveAxisGeometry, load_T_body_nozzle
        self.g = FiveAxisGeometry.from_toml(five_axis_config or REPO / "config/robots/five_axis.toml")
        self.T_body_nozzle, _ = load_T_body_nozzle(single_axis_config or REPO / "config/robots/single_axis.toml")
        self.q_delta = tuple(float(x) for x in quat_from_matrix(self.g.T_body_delta[:3, :3]))
        self.t_delta = tuple(float(x) for x in self.g.T_body_delta[:3, 3])
        self.t_pitch, self.t_yaw, self.t_tip = (tuple(float(x) for x in v) for v in
                                                (self.g.platform_to_pitch_m, self.g.pitch_to_yaw_m,
                                                 self.g.yaw_to_tip_m))
        self.q_nozzle = tuple(float(x) for x in quat_from_matrix(self.T_body_nozzle[:3, :3]))
        self._R_nozzle = [[float(x) for x in row] for row in self.T_body_nozzle[:3, :3]]
        self._t_nozzle = [float(x) for x in self.T_body_nozzle[:3, 3]]
        g = self.g
        self._rb_re = g.base_side_m / (2 * math.sqrt(3)) - g.effector_side_m / math.sqrt(3)
        self._L, self._F2 = float(g.upper_arm_m), float(g.forearm_m) ** 2
        self._u = [(math.cos(i * 2 * math.pi / 3), math.sin(i * 2 * math.pi / 3)) for i in range(3)]

    def delta(self, a0: float, a1: float, a2: float) -> tuple[float, float, float]:
        """Upper-arm angles (rad) -> platform centre in the delta frame (hhr.kinematics.delta_forward)."""
        L, rr = self._L, self._rb_re
        C = []
        W = []
        for a, (ux, uy) in zip((a0, a1, a2), self._u):
            ca, sa = math.cos(a), math.sin(a)
            r = rr + L * ca
            C.append((r * ux, r * uy, L * sa))
            W.append((-sa * ux, -sa * uy, ca))       # the elbow's direction of motion
        (c0x, c0y, c0z), (c1x, c1y, c1z), (c2x, c2y, c2z) = C
        # 2 (C_i - C_0) . x = |C_i|^2 - |C_0|^2, i = 1, 2
        A0 = (2 * (c1x - c0x), 2 * (c1y - c0y), 2 * (c1z - c0z))
        A1 = (2 * (c2x - c0x), 2 * (c2y - c0y), 2 * (c2z - c0z))
        n0 = c0x * c0x + c0y * c0y + c0z * c0z
        r0 = (c1x * c1x + c1y * c1y + c1z * c1z) - n0
        r1 = (c2x * c2x + c2y * c2y + c2z * c2z) - n0
        g00 = A0[0] * A0[0] + A0[1] * A0[1] + A0[2] * A0[2]
        g01 = A0[0] * A1[0] + A0[1] * A1[1] + A0[2] * A1[2]
        g11 = A1[0] * A1[0] + A1[1] * A1[1] + A1[2] * A1[2]
        det = g00 * g11 - g01 * g01
        y0, y1 = (g11 * r0 - g01 * r1) / det, (g00 * r1 - g01 * r0) / det
        x0 = (A0[0] * y0 + A1[0] * y1, A0[1] * y0 + A1[1] * y1, A0[2] * y0 + A1[2] * y1)
        n = (A0[1] * A1[2] - A0[2] * A1[1], A0[2] * A1[0] - A0[0] * A1[2], A0[0] * A1[1] - A0[1] * A1[0])
        nn = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
        n = (n[0] / nn, n[1] / nn, n[2] / nn)
        w = (x0[0] - c0x, x0[1] - c0y, x0[2] - c0z)
        b = w[0] * n[0] + w[1] * n[1] + w[2] * n[2]
        disc = b * b - (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] - self._F2)
        if disc < 0:
            raise ValueError("the forearm spheres do not meet")
        best: tuple[float, float, float] | None = None
        best_score = 0.0
        for sgn in (1.0, -1.0):
            k = -b + sgn * math.sqrt(disc)
            x = (x0[0] + k * n[0], x0[1] + k * n[1], x0[2] + k * n[2])
            score = min((x[0] - c[0]) * d[0] + (x[1] - c[1]) * d[1] + (x[2] - c[2]) * d[2] for c, d in zip(C, W))
            if best is None or score > best_score:
                best, best_score = x, score
        assert best is not None
        return best

    def native_params(self) -> tuple:
        """The geometry for ``hhr_mcap.Writer.set_chain`` (its copy of ``frames``/``delta``, written
        to give the same bits: rust_modules/hhr_mcap/src/chain.rs)."""
        return (self.t_delta, self.q_delta, self.t_pitch, self.t_yaw, self.t_tip, self.q_nozzle,
                self._R_nozzle, self._t_nozzle, self._rb_re, self._L, self._F2, self._u)

    def frames(self, angles, prefix: str = "") -> list[tuple[str, str, tuple, tuple]]:
        """(parent, child, translation xyz, rotation wxyz) for each link; [] for an unknown robot."""
        a = angles
        if len(a) == 5:
            p = self.delta(a[0], a[1], a[2])
            # as five_axis_forward: R_y(pitch), then R_x(-yaw), as quaternions (w, x, y, z)
            q_pitch = (math.cos(a[3] / 2), 0.0, math.sin(a[3] / 2), 0.0)
            q_yaw = (math.cos(a[4] / 2), -math.sin(a[4] / 2), 0.0, 0.0)
            return [("robot", prefix + "delta", self.t_delta, self.q_delta),
                    (prefix + "delta", prefix + "platform", p, (1.0, 0.0, 0.0, 0.0)),
                    (prefix + "platform", prefix + "pitch", self.t_pitch, q_pitch),
                    (prefix + "pitch", prefix + "yaw", self.t_yaw, q_yaw),
                    (prefix + "yaw", prefix + "tip", self.t_tip, (1.0, 0.0, 0.0, 0.0))]
        if len(a) == 1:
            R, t0 = self._R_nozzle, self._t_nozzle
            t = tuple(R[i][2] * a[0] + t0[i] for i in range(3))
            return [("robot", prefix + "nozzle", t, self.q_nozzle)]
        return []


def _frame_for(channel: str) -> str:
    if channel == "STATE_ROBOT":
        return "robot"
    return channel.lower().replace("_", "/", 1)


def _lines_progress_entity(line: dict, sc: float, ec: float, done: bool, stamp_ns: int):
    """One task line: grey, its drawn parts (from the start and from the end) green."""
    pts = np.asarray(line["points"], dtype=float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    L = s[-1] if s[-1] > 0 else 1.0

    def part(a: float, b: float) -> list:
        """Points of the polyline between arc fractions a <= b."""
        if b <= a:
            return []
        at = lambda f: [np.interp(f * L, s, pts[:, k]) for k in range(3)]  # noqa: E731
        return [at(a), *(pts[i] for i in range(len(pts)) if a * L < s[i] < b * L), at(b)]

    grey, green = Color(r=0.6, g=0.6, b=0.6, a=1.0), Color(r=0.1, g=0.8, b=0.2, a=1.0)
    lines = [LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.002,
                           points=[Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in pts],
                           color=green if done else grey)]
    if not done:
        for a, b in ((0.0, min(sc, 1.0)), (max(0.0, 1.0 - ec), 1.0)):
            ps = part(a, b)
            if len(ps) >= 2:
                lines.append(LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.004,
                                           points=[Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                                                   for p in ps], color=green))
    return SceneEntity(timestamp=_ts(stamp_ns), frame_id=WORLD, id=f"line/{line['id']}", lines=lines,
                       metadata=[])


class Converter:
    """Turns bus messages into Foxglove output messages (see the module doc).

    ``scene``: a scene dict (hhr.viewer.scene) for the drawing lines and spray
    mesh, or None. Counters: ``undecoded`` (channel -> count of payloads that
    are not hhr messages: unknown fingerprint or malformed), ``derive_errors``.
    """

    def __init__(self, scene: dict | None = None, lcm_dir: Path | None = None,
                 five_axis_config: Path | None = None, single_axis_config: Path | None = None):
        self.structs = lcmschema.load_structs(lcm_dir or lcmschema.LCMTYPES_DIR)
        self.scene: dict | None = None
        # fingerprint -> (decode: payload -> message, to_dict: message -> dict or None if it is one,
        #                 schema bytes, type name); the generated decoder where the type allows, else lcm-gen's
        self.types: dict[bytes, tuple[Callable[[bytes], Any], Callable[[Any], dict] | None, bytes, str]] = {}
        cache: dict = {}
        import json
        bindings = dict(msgs.TYPES)
        import importlib
        for key, s in self.structs.items():
            if s.package != "hhr":   # another package's wire type with its bindings on the path (procman_lcm)
                try:
                    bindings[key] = getattr(importlib.import_module(f"{s.package}.{s.name}"), s.name)
                except (ImportError, AttributeError):
                    pass
        for name, cls in bindings.items():
            st = self.structs.get(name)
            if st is None:
                continue   # a binding without a .lcm here: its messages are counted as undecoded
            sch = json.dumps(lcmschema.json_schema(st, self.structs), indent=1).encode()
            fast = lcmschema.make_decoder(st)
            if fast is not None:
                self.types[cls._get_packed_fingerprint()] = (fast, None, sch, st.full_name)
            else:
                self.types[cls._get_packed_fingerprint()] = (cls.decode, lcmschema.make_to_dict(st, self.structs, cache),
                                                             sch, st.full_name)
        self.topics: dict[tuple, Topic] = {}
        # (channel, fingerprint) -> (decode, to_dict or None, JSON topic, derive or None), built on first use
        self._routes: dict[tuple, tuple[Callable[[bytes], Any], Callable[[Any], dict] | None, Topic,
                                        Callable | None]] = {}
        self._tfe = FrameTransformsEncoder()
        self.undecoded: dict[str, int] = {}
        self.derive_errors: dict[str, int] = {}
        self._paint_mirrors: dict = {}             # paint channel -> hhr.paint_wire.PaintMirror
        self._chain: ToolChain | None = None
        self._chain_args = (five_axis_config, single_axis_config)
        self._states: deque = deque(maxlen=64)      # recent (utime, pos) of STATE_ROBOT
        self._state_utimes: deque = deque(maxlen=64)
        self._tip: tuple | None = None               # latest measured tip in the world
        self._last_robot: tuple | None = None        # (pos, quat) of STATE_ROBOT
        self._stamp_ns = 0
        self._err_topic: Topic | None = None
        # topic -> bool: build /tf only when it is wanted (live: someone subscribes); None = always
        self.wanted: Callable[[Topic], bool] | None = None
        self.set_scene(scene)

    def set_scene(self, scene: dict | None):
        """Use this scene from now on (a live rig's planner writes it after the server starts)."""
        self.scene = scene
        self._lines = {l["id"]: l for l in (scene or {}).get("lines", [])}
        self._meshes = {m["id"]: m for m in (scene or {}).get("meshes", [])}
        self._scene_sent = False

    # -- topics ---------------------------------------------------------------
    def _json_topic(self, channel: str, fp: bytes) -> Topic:
        key = (channel, fp)
        t = self.topics.get(key)
        if t is None:
            _, _, sch, name = self.types[fp]
            t = Topic(channel, name, "jsonschema", sch, "json",
                      {"lcm_channel": channel, "lcm_type": name, "lcm_fingerprint": fp.hex()}, key)
            self.topics[key] = t
        return t

    def _wk_topic(self, topic: str, msg_cls) -> Topic:
        key = (topic,)
        t = self.topics.get(key)
        if t is None:
            s = msg_cls.get_schema()
            t = Topic(topic, s.name, s.encoding, bytes(s.data), "protobuf", {}, key)
            self.topics[key] = t
        return t

    def _custom_topic(self, topic: str, name: str, schema: dict) -> Topic:
        key = (topic,)
        t = self.topics.get(key)
        if t is None:
            import json
            t = Topic(topic, name, "jsonschema", json.dumps(schema).encode(), "json", {}, key)
            self.topics[key] = t
        return t

    # -- conversion -----------------------------------------------------------
    def decode(self, channel: str, data: bytes):
        """(message, fingerprint) or (None, None) counting the payload as undecoded."""
        fp = data[:8]
        ent = self.types.get(fp)
        if ent is None:
            self.undecoded[channel] = self.undecoded.get(channel, 0) + 1
            return None, None
        try:
            return ent[0](data), fp
        except Exception:   # ValueError / struct.error on a truncated payload
            self.undecoded[channel] = self.undecoded.get(channel, 0) + 1
            return None, None

    def convert(self, channel: str, data: bytes, log_ns: int) -> list[tuple[Topic, bytes, int]]:
        """(topic, payload, publish time ns) for one bus message; [] if it is not an hhr message."""
        fp = data[:8]
        route = self._routes.get((channel, fp))
        if route is None:
            ent = self.types.get(fp)
            if ent is None:
                self.undecoded[channel] = self.undecoded.get(channel, 0) + 1
                return []
            route = self._routes[(channel, fp)] = (ent[0], ent[1], self._json_topic(channel, fp),
                                                   self._DERIVE.get(ent[3]))
        decode, td, topic, derive = route
        try:
            m = decode(data)
        except Exception:   # ValueError / struct.error on a truncated payload
            self.undecoded[channel] = self.undecoded.get(channel, 0) + 1
            return []
        self._stamp_ns = log_ns
        if td is None:      # a Record (the generated decoder): a dict already
            utime = m.get("utime")
            js = _dumps(m)
        else:
            utime = getattr(m, "utime", None)
            js = _dumps(td(m))
        pub_ns = utime * 1000 if type(utime) is int and utime >= 0 else log_ns
        out = [(topic, js, pub_ns)]
        if derive is not None:
            try:
                derive(self, channel, m, pub_ns, out)
            except Exception as e:   # a derived view must never stop the export; counted
                k = f"{channel}: {type(e).__name__}: {e}"[:200]
                self.derive_errors[k] = self.derive_errors.get(k, 0) + 1
        return out

    def native_route(self, channel: str, fp: bytes):
        """How a writer that decodes LCM itself (``hhr_mcap.Writer.write_lcm``) writes this (channel,
        type), or None for a fingerprint that is not an hhr type. A dict: ``topic`` (the JSON's),
        ``spec`` (lcmschema.native_spec), ``utime``, ``pos``, ``quat`` (field indexes or -1: the
        writer reads them while it writes the JSON), ``tf`` ((topic, parent, child): the writer
        also writes the pose as /tf) or None, ``track`` (1 STATE_ROBOT, 2 TRUTH_ROBOT: the writer
        keeps the ESKF track and writes the truth error, as ``_p_state``), ``angle`` (the field
        the writer computes JOINT_STATE's tool chain from, as ``_d_joints``, or -1), and what
        Python still derives (``convert`` makes the
        same messages in the same order): ``pose_derive(conv, channel, utime, pos, quat, pub_ns,
        out)`` on the values the writer returns, else ``derive(conv, channel, decode(payload),
        pub_ns, out)``, else nothing."""
        ent = self.types.get(fp)
        if ent is None:
            return None
        name = ent[3]
        s = self.structs.get(name) or self.structs[name.rsplit(".", 1)[-1]]
        idx = {f.name: i for i, f in enumerate(s.fields)}
        kinds = {f.name: (f.type, f.dims) for f in s.fields}
        plan: dict[str, Any] = {"topic": self._json_topic(channel, fp), "spec": lcmschema.native_spec(s, self.structs),
                "utime": idx["utime"] if kinds.get("utime", (None,))[0] in lcmschema._INT_RANGE
                and not kinds["utime"][1] else -1,
                "pos": idx["pos"] if kinds.get("pos") == ("double", ["3"]) else -1,
                "quat": idx["quat"] if kinds.get("quat") == ("double", ["4"]) else -1,
                "tf": None, "decode": ent[0], "derive": self._DERIVE.get(name), "pose_derive": None,
                "tip_error": None, "track": 0, "angle": -1}
        nat = self._NATIVE.get(name)
        if nat is not None and plan["utime"] >= 0 and plan["pos"] >= 0 and (plan["quat"] >= 0 or not nat[0]):
            with_tf, pose_derive, tip_error = nat
            plan["derive"] = None
            plan["pose_derive"] = pose_derive
            if pose_derive is Converter._p_state and self.wanted is None and plan["quat"] >= 0:
                # the writer keeps the ESKF track and matches the truth itself (Converter._p_state)
                plan["pose_derive"] = None
                plan["track"] = {"STATE_ROBOT": 1, "TRUTH_ROBOT": 2}.get(channel, 0)
            if tip_error:
                plan["tip_error"] = self._error_topic()
            if with_tf:
                if self.wanted is not None:
                    plan["derive"], plan["pose_derive"] = self._DERIVE.get(name), None   # live: /tf only when wanted
                else:
                    plan["tf"] = (self._wk_topic("/tf", FrameTransforms), WORLD, _frame_for(channel))
        if (plan["derive"] is Converter._d_joints and self.wanted is None and plan["utime"] >= 0
                and kinds.get("angle", (None, []))[0] == "double" and len(kinds["angle"][1]) == 1):
            # the writer computes the tool chain (/tf, the tip) itself (Converter._d_joints), which
            # only JOINT_STATE has
            plan["derive"] = None
            if channel == "JOINT_STATE":
                plan["angle"] = idx["angle"]
        return plan

    def start(self, log_ns: int) -> list[tuple[Topic, bytes, int]]:
        """The scene's static entities (task lines, target mesh), stamped ``log_ns``; once."""
        if self._scene_sent or not self.scene:
            return []
        self._scene_sent = True
        out: list = []
        if self._lines:
            ents = [_lines_progress_entity(l, 0.0, 0.0, False, log_ns) for l in self._lines.values()]
            out.append((self._wk_topic("/scene/drawing", SceneUpdate), SceneUpdate(entities=ents).encode(), log_ns))
        for mid in self._meshes:
            out.append((self._wk_topic("/scene/paint", SceneUpdate),
                        self._mesh_update(mid, None, None, log_ns).encode(), log_ns))
        return out

    def _tf(self, out, pub_ns, utime, frames):
        topic = self._wk_topic("/tf", FrameTransforms)
        if self.wanted is not None and not self.wanted(topic):
            return
        out.append((topic, self._tfe.encode(self._stamp_ns, frames), pub_ns))

    def _tf_one(self, out, pub_ns, child: str, pos, quat):
        """/tf of one world -> ``child`` pose (the pose messages' case)."""
        topic = self.topics.get(("/tf",)) or self._wk_topic("/tf", FrameTransforms)
        if self.wanted is not None and not self.wanted(topic):
            return
        out.append((topic, self._tfe.transform(self._stamp_ns, WORLD, child, pos, quat), pub_ns))

    def _d_state(self, channel, m, pub_ns, out):
        self._tf_one(out, pub_ns, _frame_for(channel), m.pos, m.quat)
        self._t_state(channel, m, pub_ns, out)

    def _t_state(self, channel, m, pub_ns, out):
        self._p_state(channel, m.utime, m.pos, m.quat, pub_ns, out)

    def _p_state(self, channel, utime, pos, quat, pub_ns, out):
        """A state's derived views except its /tf: the ESKF track and the truth match."""
        if channel == "STATE_ROBOT":
            self._state_utimes.append(utime)
            self._states.append(pos)
            self._last_robot = (pos, quat)
        elif channel == "TRUTH_ROBOT" and self._state_utimes:
            us = list(self._state_utimes)
            i = bisect.bisect_left(us, utime)
            j = min(range(max(0, i - 1), min(len(us), i + 1)), key=lambda k: abs(us[k] - utime))
            if abs(us[j] - utime) <= 5000:
                e = [a - b for a, b in zip(self._states[j], pos)]
                self._error(out, pub_ns, {"utime": utime, "eskf_pos_err_m": e,
                                          "eskf_pos_err_norm_m": math.sqrt(sum(x * x for x in e))})

    def _d_rigid(self, channel, m, pub_ns, out):
        self._tf_one(out, pub_ns, _frame_for(channel), m.pos, m.quat)

    def _chainer(self) -> ToolChain:
        if self._chain is None:
            self._chain = ToolChain(*self._chain_args)
        return self._chain

    def _d_joints(self, channel, m, pub_ns, out):
        if channel != "JOINT_STATE":
            return
        frames = self._chainer().frames(m.angle)
        if frames:
            self._tf(out, pub_ns, m.utime, frames)
        if len(frames) == 5 and self._last_robot is not None:
            # the tip in the world: compose the chain just built on the latest ESKF pose
            p = (0.0, 0.0, 0.0)
            for _, _, t, q in reversed(frames):
                r = qrotate(q, p)
                p = (r[0] + t[0], r[1] + t[1], r[2] + t[2])
            pos, q = self._last_robot
            r = qrotate(q, p)
            self._tip = (r[0] + pos[0], r[1] + pos[1], r[2] + pos[2])

    def _d_target(self, channel, m, pub_ns, out):
        self._p_target(channel, m.utime, m.pos, None, pub_ns, out)

    def _p_target(self, channel, utime, pos, quat, pub_ns, out):
        if self._tip is not None:
            e = [a - b for a, b in zip(self._tip, pos)]
            self._error(out, pub_ns, {"utime": utime, "tip_err_m": e,
                                      "tip_err_norm_m": math.sqrt(sum(x * x for x in e))})

    _ERR_SCHEMA = {
        "type": "object", "title": "hhr.foxglove.error",
        "description": "Errors computed by the exporter/live server, for plots: ESKF estimate minus truth "
                       "(simulated rigs; scoring only), measured tool tip minus EE_TARGET.",
        "properties": {
            "utime": {"type": "integer", "description": "bus time of the truth sample or target, us"},
            "eskf_pos_err_m": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3,
                               "description": "STATE_ROBOT.pos - TRUTH_ROBOT.pos, m, world frame"},
            "eskf_pos_err_norm_m": {"type": "number", "description": "|eskf_pos_err_m|, m"},
            "tip_err_m": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3,
                          "description": "tip (JOINT_STATE through the kinematics, on STATE_ROBOT) - EE_TARGET.pos, "
                                         "m, world frame"},
            "tip_err_norm_m": {"type": "number", "description": "|tip_err_m|, m"},
        },
        "required": ["utime"], "additionalProperties": False,
    }

    def _error_topic(self) -> Topic:
        t = self._err_topic
        if t is None:
            t = self._err_topic = self._custom_topic("/hhr/error", "hhr.foxglove.error", self._ERR_SCHEMA)
        return t

    def _error(self, out, pub_ns, d):
        out.append((self._err_topic or self._error_topic(), _dumps(d), pub_ns))

    def _d_progress(self, channel, m, pub_ns, out):
        ents = []
        line = self._lines.get(m.line_id)
        if line is not None:
            ents.append(_lines_progress_entity(line, m.start_completion, m.end_completion, m.completed,
                                               self._stamp_ns))
        anchor = next(iter(self._lines.values()))["points"][0] if self._lines else (0.0, 0.0, 0.0)
        ents.append(SceneEntity(timestamp=_ts(self._stamp_ns), frame_id=WORLD, id="progress", texts=[TextPrimitive(
            pose=Pose(position=Vector3(x=float(anchor[0]), y=float(anchor[1]), z=float(anchor[2]) + 0.05),
                      orientation=Quaternion(x=0, y=0, z=0, w=1)),
            billboard=True, font_size=14, scale_invariant=True, color=Color(r=1, g=1, b=1, a=1),
            text=f"{m.n_completed}/{m.n_lines} lines")]))
        out.append((self._wk_topic("/scene/drawing", SceneUpdate), SceneUpdate(entities=ents).encode(), pub_ns))

    def _mesh_update(self, mesh_id, paint, required, stamp_ns):
        mesh = self._meshes[mesh_id]
        V = np.asarray(mesh["vertices"], dtype=float)
        F = np.asarray(mesh["faces"], dtype=int)
        pts = V[F.reshape(-1)]
        points = [Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in pts]
        if paint is None:
            tri = TriangleListPrimitive(points=points, color=Color(r=0.8, g=0.8, b=0.8, a=1.0))
        else:
            p = np.clip(np.asarray(paint, dtype=float), 0.0, 1.5) / 1.5
            req = np.asarray(required, dtype=float) if required is not None else np.ones_like(p)
            # white: bare; blue with paint; a red tint where paint lands outside the pattern
            cols = []
            for pi, ri in zip(p, req):
                c = Color(r=float(1 - pi * (0.9 if ri > 0 else 0.3)), g=float(1 - pi * 0.9),
                          b=float(1 - pi * (0.2 if ri > 0 else 0.9)), a=1.0)
                cols += (c, c, c)
            tri = TriangleListPrimitive(points=points, colors=cols)
        return SceneUpdate(entities=[SceneEntity(timestamp=_ts(stamp_ns), frame_id=WORLD, id=f"mesh/{mesh_id}",
                                                 triangles=[tri])])

    def _d_paint(self, channel, m, pub_ns, out):
        mesh_id = getattr(m, "mesh", None)
        paint = getattr(m, "paint", None)
        if mesh_id not in self._meshes or paint is None:
            return
        if len(paint) != len(self._meshes[mesh_id]["faces"]):
            raise ValueError(f"PAINT_STATE has {len(paint)} cells, mesh {mesh_id} {len(self._meshes[mesh_id]['faces'])} faces")
        out.append((self._wk_topic("/scene/paint", SceneUpdate),
                    self._mesh_update(mesh_id, paint, getattr(m, "required", None), self._stamp_ns).encode(),
                    pub_ns))

    def _d_paint_update(self, channel, m, pub_ns, out):
        """PAINT_STATE / TRUTH_PAINT_STATE as small updates (hhr.paint_wire): one mirror per
        channel rebuilds the whole paint, which is drawn like a whole paint state."""
        from hhr.paint_wire import PaintMirror
        mirror = self._paint_mirrors.get(channel)
        if mirror is None:
            mirror = self._paint_mirrors[channel] = PaintMirror()
        if not mirror.apply(m):
            raise ValueError(f"{channel}: paint update not applied: {mirror.last_error}")
        view = mirror.view()
        self._d_paint(channel, view, pub_ns, out)

    _STATE_NAMES = {0: "stopped", 1: "starting", 2: "running", 3: "exited", 4: "failed", 5: "stopping"}

    def _d_status(self, channel, m, pub_ns, out):
        level = {4: LogLevel.Error, 3: LogLevel.Warning}.get(m.state, LogLevel.Info)
        text = f"{self._STATE_NAMES.get(m.state, m.state)} pid {m.pid}"
        if m.restarts:
            text += f" restarts {m.restarts}"
        if m.state in (3, 4):
            text += f" exit {m.exit_code}"
        text += f" cpu {m.cpu_pct:.0f}% rss {m.rss_mb:.0f} MiB"
        if m.message:
            text += f": {m.message}"
        if m.n_counters:
            text += " [" + ", ".join(f"{k}={v}" for k, v in zip(m.counter_name, m.counter_value)) + "]"
        name = "/".join(x for x in (m.rig, m.process) if x) + ("" if m.reporter in ("", m.process) else f" ({m.reporter})")
        out.append((self._wk_topic("/log", Log),
                    Log(timestamp=_ts(self._stamp_ns), level=level, message=text, name=name, file="", line=0).encode(),
                    pub_ns))

    def _d_pm_output(self, channel, m, pub_ns, out):
        """procman's PM_OUTPUT: each command's stdout/stderr text as a /log line."""
        for cid, text in zip(m.command_ids, m.text):
            text = text.replace("\r\n", "\n").rstrip("\n")
            if text:
                out.append((self._wk_topic("/log", Log),
                            Log(timestamp=_ts(self._stamp_ns), level=LogLevel.Info, message=text,
                                name=f"{m.deputy_id}/{cid or '(deputy)'}", file="", line=0).encode(), pub_ns))

    _DERIVE = msgs.with_deprecated({     # + the deprecated types of old logs (hhr.msgs.SUCCESSOR)
        "hhr.state2_t": _d_state,
        "hhr.rigid_body_t": _d_rigid,
        "hhr.joint_state2_t": _d_joints,
        "hhr.ee_target2_t": _d_target,
        "hhr.line_progress2_t": _d_progress,
        "hhr.paint_state_t": _d_paint,
        "hhr.paint_update_t": _d_paint_update,
        "hhr.process_status_t": _d_status,
        "procman_lcm.output_t": _d_pm_output,
    }, prefix="hhr.")

    # the pose types of a writer with its own LCM decoder (hhr_mcap): (it writes the /tf, what Python
    # derives from the utime, pos and quat it returns, whether it writes the tip error itself)
    _NATIVE = msgs.with_deprecated({"hhr.state2_t": (True, _p_state, False), "hhr.rigid_body_t": (True, None, False),
                                    "hhr.ee_target2_t": (False, None, True)}, prefix="hhr.")
