"""LCM messages -> the compact frames hhr-viewer sends to the browser.

Two kinds of WebSocket frame:

* text frames: one JSON object with ``"t"`` (kind), ``"ch"`` (channel),
  ``"id"`` (the server's message sequence number, echoed by the page's
  applied log so a bench can match a publish to its display), ``"u"`` (the
  message's utime, us) and kind-specific fields with short names;
* binary frames: paint state, ``PAINT_HEADER`` (little endian) then the mesh
  id (padded to 4 bytes, so the float arrays that follow are aligned for a
  ``Float32Array`` view), ``float32 paint[n]`` and ``required[n]`` as
  ``float32`` or, when every value is 0 or 1 (the usual target pattern), as
  ``uint8`` (a 20k-face state is then 100 kB instead of 160 kB).

The page's decoder is ``web/src/protocol.js``; keep both in step
(``PROTOCOL_VERSION``).
"""
from __future__ import annotations

import json
import math
import struct
from typing import Callable

import numpy as np

PROTOCOL_VERSION = 1
PAINT_MAGIC = b"HPS1"
# magic, id, utime (f64: exact for utimes below 2^53 us = 285 years),
# n_cells, required encoding, mesh id length, reserved, coverage, mse, overspray, score
PAINT_HEADER = struct.Struct("<4sIdIBBHffff")
REQ_FLOAT32, REQ_UINT8 = 0, 1


def _f(x: float) -> float | None:
    """A float JSON can carry (NaN/inf -> null, the page treats null as unknown)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _v(a) -> list:
    return [_f(x) for x in a]


def _dumps(d: dict) -> str:
    return json.dumps(d, separators=(",", ":"), allow_nan=False)


def state(ch: str, mid: int, m) -> str:
    """state2_t (STATE_ROBOT, TRUTH_ROBOT): pose, velocity, status."""
    return _dumps({"t": "state", "ch": ch, "id": mid, "u": m.utime, "p": _v(m.pos), "q": _v(m.quat),
                   "v": _v(m.vel), "sd": _v(m.pos_std), "s": m.status})


def rigid_body(ch: str, mid: int, m) -> str:
    """rigid_body_t (TRUTH_TIP, MOCAP_*)."""
    return _dumps({"t": "body", "ch": ch, "id": mid, "u": m.utime, "p": _v(m.pos), "q": _v(m.quat),
                   "tr": bool(m.tracked)})


def ee_target(ch: str, mid: int, m) -> str:
    return _dumps({"t": "ee", "ch": ch, "id": mid, "u": m.utime, "p": _v(m.pos), "a": _v(m.axis),
                   "on": bool(m.tool_on)})


def joint_cmd(ch: str, mid: int, m) -> str:
    return _dumps({"t": "joints", "ch": ch, "id": mid, "u": m.utime, "a": _v(m.angle[:m.n]),
                   "r": bool(m.reachable), "c": _f(m.clamp_dist_m), "on": bool(m.tool_on), "s": m.status})


def line_progress(ch: str, mid: int, m) -> str:
    return _dumps({"t": "line", "ch": ch, "id": mid, "u": m.utime, "l": m.line_id,
                   "sc": _f(m.start_completion), "ec": _f(m.end_completion), "done": bool(m.completed),
                   "n": m.n_lines, "nd": m.n_completed})


def alignment(ch: str, mid: int, m) -> str:
    return _dumps({"t": "align", "ch": ch, "id": mid, "u": m.utime, "p": _v(m.pos), "q": _v(m.quat),
                   "s": m.status, "rp": _f(m.residual_pos_m), "rr": _f(m.residual_rot_rad),
                   "n": m.n_samples})


def trial(ch: str, mid: int, m) -> str:
    return _dumps({"t": "trial", "ch": ch, "id": mid, "u": m.utime, "study": m.study,
                   "participant": m.participant, "trial": m.trial, "condition": m.condition,
                   "task": m.task, "event": m.event, "detail": m.detail})


def status(ch: str, mid: int, m) -> str:
    return _dumps({"t": "status", "ch": ch, "id": mid, "u": m.utime, "rig": m.rig, "proc": m.process,
                   "host": m.host, "rep": m.reporter, "state": m.state, "pid": m.pid,
                   "restarts": m.restarts, "exit": m.exit_code, "cpu": _f(m.cpu_pct),
                   "rss": _f(m.rss_mb), "up": _f(m.uptime_s), "msg": m.message,
                   "counters": dict(zip(m.counter_name, (int(v) for v in m.counter_value)))})


def paint_state(ch: str, mid: int, m) -> bytes:
    """A whole paint state (hhr.paint_wire.PaintMirror.view(), or a paint_state_t) -> one binary frame
    (see the module docstring)."""
    n = int(m.n_cells)
    paint = np.asarray(m.paint, dtype=np.float32)
    req = np.asarray(m.required, dtype=np.float32)
    if paint.shape != (n,) or req.shape != (n,):
        raise ValueError(f"paint_state_t: n_cells={n} but paint has {paint.size} and required {req.size} values")
    mesh = m.mesh.encode()[:255]
    if np.all((req == 0) | (req == 1)):
        enc, req_bytes = REQ_UINT8, req.astype(np.uint8).tobytes()
    else:
        enc, req_bytes = REQ_FLOAT32, req.astype("<f4").tobytes()
    head = PAINT_HEADER.pack(PAINT_MAGIC, mid & 0xFFFFFFFF, float(m.utime), n, enc, len(mesh), 0,
                             _f32(m.coverage), _f32(m.mse), _f32(m.overspray), _f32(m.score))
    pad = b"\0" * (-len(mesh) % 4)
    return b"".join((head, mesh, pad, paint.astype("<f4").tobytes(), req_bytes))


def _f32(x: float) -> float:
    x = float(x)
    return x if math.isfinite(x) else float("nan")


def decode_paint_frame(data: bytes) -> dict:
    """The inverse of ``paint_state`` (for tests and tools; the page has its own in protocol.js)."""
    magic, mid, utime, n, enc, mlen, _, cov, mse, over, score = PAINT_HEADER.unpack_from(data)
    if magic != PAINT_MAGIC:
        raise ValueError(f"not a paint frame (magic {magic!r})")
    off = PAINT_HEADER.size
    mesh = data[off:off + mlen].decode()
    off += mlen + (-mlen % 4)
    paint = np.frombuffer(data, "<f4", n, off)
    off += 4 * n
    req = (np.frombuffer(data, np.uint8, n, off).astype(np.float32) if enc == REQ_UINT8
           else np.frombuffer(data, "<f4", n, off))
    return {"id": mid, "u": int(utime), "mesh": mesh, "paint": paint, "required": req,
            "coverage": cov, "mse": mse, "overspray": over, "score": score}


# channel kind -> (lcm type name, encoder, is a pose stream rate-limited per client)
# kind -> (message type, encoder (channel, message id, message) -> frame, latest only)
KINDS: dict[str, tuple[str, Callable[..., str | bytes], bool]] = {
    "state": ("state2_t", state, True),
    "body": ("rigid_body_t", rigid_body, True),
    "ee": ("ee_target2_t", ee_target, True),
    "joints": ("joint_cmd2_t", joint_cmd, True),
    "line": ("line_progress2_t", line_progress, False),
    "paint": ("paint_update_t", paint_state, False),   # rebuilt by the bridge (hhr.paint_wire), then encoded
    "align": ("alignment2_t", alignment, False),
    "trial": ("trial_event2_t", trial, False),
    "status": ("process_status_t", status, False),
}

# The hhr channels the viewer forwards by default: channel -> kind.
DEFAULT_CHANNELS = {
    "STATE_ROBOT": "state",
    "TRUTH_ROBOT": "state",
    "TRUTH_TIP": "body",
    "EE_TARGET": "ee",
    "JOINT_CMD": "joints",
    "LINE_PROGRESS": "line",
    "PAINT_STATE": "paint",
    "AR_ALIGNMENT": "align",
    "TRIAL": "trial",
    "RIG_STATUS": "status",
}


def latest_key(kind: str, ch: str, m) -> tuple:
    """Messages with the same key replace each other in a client's queue (latest wins).

    Poses, paint and alignment: one per channel. Line progress: one per line
    (an update to line 3 must not erase one to line 7). Status: one per
    process and reporter. Trial events are never merged (each is an event).
    """
    if kind == "line":
        return (ch, m.line_id)
    if kind == "status":
        return (ch, m.process, m.reporter, m.host)
    return (ch,)
