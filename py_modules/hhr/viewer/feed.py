"""Messages for the viewer's tests, bench and a first look without the planners.

Plain constructors of the hhr messages the viewer shows, from a scene
(``hhr.viewer.scene``). ``hhr-viewer-feed`` publishes a short animated
example (paint filling the target, lines being drawn, a robot pose moving)
so the page can be looked at with no rig running.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from hhr import msgs


def quat_z(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def state(utime: int, pos, quat=(1, 0, 0, 0), status: int = 1) -> msgs.state2_t:
    m = msgs.state2_t()
    m.utime, m.pos, m.quat, m.status = int(utime), [float(x) for x in pos], [float(x) for x in quat], status
    return m


def rigid_body(utime: int, pos, quat=(1, 0, 0, 0), body: str = "TIP") -> msgs.rigid_body_t:
    m = msgs.rigid_body_t()
    m.utime = m.utime_recv = int(utime)
    m.body, m.pos, m.quat, m.tracked = body, [float(x) for x in pos], [float(x) for x in quat], True
    return m


def paint(utime: int, mesh: str, paint_v, required_v, coverage: float = 0.0, seq: int = 0) -> msgs.paint_update_t:
    """A PAINT_STATE update carrying every cell (quantised as hhr-paint's, hhr.paint_wire)."""
    from hhr.paint_wire import full_update
    return full_update(utime, mesh, paint_v, required_v, seq=seq,
                       metrics={"coverage": coverage, "mse": 0.0, "overspray": 0.0, "score": coverage})


def line(utime: int, line_id: int, sc: float, ec: float, n_lines: int, n_completed: int) -> msgs.line_progress2_t:
    m = msgs.line_progress2_t()
    m.utime, m.line_id, m.start_completion, m.end_completion = int(utime), line_id, sc, ec
    m.completed = sc + ec >= 1
    m.n_lines, m.n_completed = n_lines, n_completed
    return m


def trial(utime: int, event: int, task: str, condition: str, trial_i: int = 0) -> msgs.trial_event2_t:
    m = msgs.trial_event2_t()
    m.utime, m.event, m.task, m.condition, m.trial = int(utime), event, task, condition, trial_i
    m.study, m.participant, m.detail = "feed", 0, ""
    return m


def main(argv=None, bus=None) -> int:
    from hhr import process
    p = process.parser("hhr-viewer-feed", __doc__, config=False)
    p.add_argument("--scene", help="scene JSON (default: the example scene)")
    p.add_argument("--duration", type=float, default=20.0, help="seconds to run (default 20)")
    return process.main("hhr-viewer-feed", p, run, argv, bus)


def run(proc, a) -> int:
    from hhr.viewer import scene as hscene
    try:
        sc = hscene.load(a.scene) if a.scene else hscene.example_scene()
    except hscene.SceneError as e:
        return proc.fail(str(e), 2)
    bus = proc.open_bus(a.lcm_url)
    status = proc.status(bus)   # a rig process says what it reads (nothing)
    mesh = (sc.get("meshes") or [None])[0]
    lines = sc.get("lines", [])
    nf = len(mesh["faces"]) if mesh else 0
    req = (np.arange(nf) % 7 < 4).astype(np.float32)   # a striped target pattern
    t0 = time.time()
    k = 0
    bus.publish("TRIAL", trial(int(t0 * 1e6), 1, "sweep-0", "view=detailed"))
    while (t := time.time() - t0) < a.duration and not proc.stopped:
        u = int(time.time() * 1e6)
        plane = sc.get("work_plane", {}).get("origin", [0.4, 0.3, 0.9])
        pos = [plane[0] - 0.15 - 0.02 * math.sin(t), plane[1] - 0.2 + 0.05 * math.sin(0.5 * t), plane[2] + 0.15]
        bus.publish("STATE_ROBOT", state(u, pos))
        bus.publish("TRUTH_TIP", rigid_body(u, [pos[0] + 0.15, pos[1], pos[2]]))
        if k % 10 == 0 and mesh:
            bus.publish("PAINT_STATE", paint(u, mesh["id"], req * min(2.0, t / 6) * (np.arange(nf) % 3 + 1) / 2, req,
                                               seq=k // 10))
        if k % 20 == 0 and lines:
            i = int(t / a.duration * len(lines) * 1.2)
            for j, ln in enumerate(lines[:i + 1]):
                frac = 1.0 if j < i else (t / a.duration * len(lines) * 1.2) % 1
                bus.publish("LINE_PROGRESS", line(u, ln["id"], frac, 0.0, len(lines), min(i, len(lines))))
        k += 1
        status.count("frames")
        status.maybe_publish(u)
        time.sleep(0.01)
    return 0


if __name__ == "__main__":
    sys.exit(main())
