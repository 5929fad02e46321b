"""The simulated person: the one place that says where a person holds a hand-held robot,
and where their head is.

Every simulated world asks this module where the person wants the robot:
``hhr-sim``'s world (``world.py``, the body at 1 kHz under a PD "arm") and the
pure-Python drawing loop (``hhr.sim.drawing``, the reach centre in the plane).
The AR headset's simulation (``hhr.ar.sim``, ``hhr-sim-headset``) asks it where
the head is as the person walks the arena (``HeadWalk``).

Who is in control (thesis ch. 8.2) decides *what the person looks at*:

* **robot control** (ch. 8.2.4, the ``steer`` path): the robot makes the
  tactical plan; the person follows its "gesture", bringing the robot so the
  pen target is at the centre of the reach (``steer_goal``);
* **user control** (ch. 8.2.3, the ``user`` path): the person makes the
  tactical plan. They look at the design and at what is still undrawn, choose
  the part to do next by their own rule (``UserPlan.order``), and hold the reach
  over it until it is done; the robot only draws what is in its reach (the
  planner's eq. 8.1 picks lines near the reach centre). The person may keep
  an eye on the pen too (``pen_weight``), but the pen never picks the region.

The person's orders (``ORDERS``):

* ``nearest``: the remaining work near the reach, then the nearest remaining
  work when that region is done (what a person without a plan does);
* ``left_to_right`` / ``right_to_left``: the leftmost (rightmost) remaining
  work first, as a person reads: in the plane's x. The robot's own plan of
  ch. 8.2.4 is right to left, so a ``left_to_right`` person is the plainest
  way to see whose plan is drawn.

The work goal is the centroid of the remaining work within the reach of the
point the order picks, so the reach covers a region, not a single point, held
so that point stays in the inner half of the reach (a long line's end must
stay where the planner can start it).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

ORDERS = ("nearest", "left_to_right", "right_to_left")


def remaining_points(store) -> np.ndarray:
    """The undrawn work of a ``hhr.drawing.store.LineStore`` as plane points (n, 2):
    the step mid points of every line's remaining part and that part's two ends
    (a remnant shorter than a step has no mid point)."""
    pts = []
    for i, (mid, _, fm) in enumerate(store._steps):
        p = store.progress[i]
        if p.completed:
            continue
        a, b = p.remaining
        ends = store.task.lines[i].point_at(np.array([a, b]))
        pts.append(np.vstack([mid[(fm >= a) & (fm <= b)], ends]))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def work_goal(pts: np.ndarray, centre2, reach_m: float, order: str = "nearest") -> np.ndarray:
    """Where the person wants the reach centre (plane), by their own ``order``.

    ``nearest``: the centroid of the remaining work within the reach of the
    current centre, else the nearest remaining point. ``left_to_right`` /
    ``right_to_left``: the centroid of the remaining work within the reach of
    the leftmost / rightmost remaining point, at most half the reach from that
    point. With nothing left: stay.
    """
    c = np.asarray(centre2, float)
    if len(pts) == 0:
        return c
    if order == "nearest":
        d = np.linalg.norm(pts - c, axis=1)
        near = pts[d <= reach_m]
        if len(near):
            return near.mean(axis=0)
        return pts[np.argmin(d)]
    if order not in ORDERS:
        raise ValueError(f"order {order!r}: expected one of {', '.join(ORDERS)}")
    first = pts[np.argmin(pts[:, 0])] if order == "left_to_right" else pts[np.argmax(pts[:, 0])]
    # the region: the work around the first point, but never so far that the first
    # point leaves the inner half of the reach (a long line's end must stay enterable)
    near = pts[np.linalg.norm(pts - first, axis=1) <= reach_m]
    g = near.mean(axis=0)
    d = g - first
    n = float(np.linalg.norm(d))
    return first + d * (0.5 * reach_m / n) if n > 0.5 * reach_m else g


# --- the person in hhr-sim's world (world.py) ---------------------------------------------------
@dataclass
class UserPlan:
    """``[hand.user]`` of hhr-sim: the person's own tactical plan (path = "user").

    The person sees the design the planner draws (the planner's config, its
    task and plane: what the headset shows) and the progress the planner
    reports (LINE_PROGRESS), never the planner's target unless ``pen_weight``.
    """
    drawing: str = "config/drawing.toml"   # the planner's config: the design and its plane
    drawing_set: list[str] = dataclasses.field(default_factory=list)  # its --set overrides (e.g. the task's phrase)
    order: str = "left_to_right"           # the person's rule for what to draw next (ORDERS)
    reach_m: float = 0.04                  # how big a region the person holds the reach over (the robot's reach)
    pen_weight: float = 0.0                # 0..1: how much the pen target pulls the hand too
    look_s: float = 0.1                    # how often the person re-looks at what is left
    max_speed_mps: float = 0.25            # the fastest deliberate move to the next region

    def validate(self):
        if self.order not in ORDERS:
            raise ValueError(f"order {self.order!r}: expected one of {', '.join(ORDERS)}")
        if not 0.0 <= self.pen_weight <= 1.0:
            raise ValueError("pen_weight must be within 0..1")
        if self.reach_m <= 0 or self.look_s <= 0 or self.max_speed_mps <= 0:
            raise ValueError("reach_m, look_s and max_speed_mps must be > 0")


class UserControl:
    """The user-control person of hhr-sim's world: the design, what is drawn, their choice.

    ``goal(t, pen_world)`` returns the world point the person brings the reach
    centre to (on the plane: the pen-down point at the centre of the reach).
    """

    def __init__(self, plan: UserPlan):
        from hhr import REPO_ROOT
        from hhr.config import ConfigError
        from hhr.drawing.config import load_config
        from hhr.drawing.store import LineStore
        from pathlib import Path
        path = Path(plan.drawing)
        if not path.is_absolute():
            path = REPO_ROOT / path
        try:
            dcfg = load_config(path, plan.drawing_set)
            task = dcfg.build_task()
        except (OSError, ValueError) as e:
            raise ConfigError(f"hand.user.drawing {plan.drawing!r}: {e}") from None
        self.plan = plan
        self.task = task
        self.plane = task.plane
        self.store = LineStore(task)
        self.t_look = -math.inf
        self.goal2: np.ndarray | None = None
        self.bad_progress = 0
        self.progress_heard = 0

    def on_line_progress(self, m) -> bool:
        """What the person sees drawn (LINE_PROGRESS); False (and counted) when it does not fit the design."""
        ok = (0 <= m.line_id < self.store.n and m.n_lines == self.store.n
              and all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in (m.start_completion, m.end_completion)))
        if not ok:
            self.bad_progress += 1
            return False
        p = self.store.progress[m.line_id]
        # progress only grows; a late message never undoes what was seen
        p.s, p.e = max(p.s, m.start_completion), max(p.e, m.end_completion)
        if m.completed:
            p.e = max(p.e, 1.0 - p.s)
        self.progress_heard += 1
        return True

    def goal(self, t: float, centre_world, pen_world=None) -> np.ndarray:
        """The world point the person wants at the reach centre now."""
        pl = self.plan
        c2, _ = self.plane.to_plane(np.asarray(centre_world, float))
        if self.goal2 is None or t - self.t_look >= pl.look_s:
            self.t_look = t
            self.goal2 = work_goal(remaining_points(self.store), c2, pl.reach_m, pl.order)
        g2: np.ndarray = self.goal2
        if pen_world is not None and pl.pen_weight > 0:
            pen2, _ = self.plane.to_plane(np.asarray(pen_world, float))
            g2 = pl.pen_weight * pen2 + (1 - pl.pen_weight) * g2
        return self.plane.to_world(g2)

    @property
    def all_done(self) -> bool:
        return self.store.all_done


# --- the person of the pure-Python drawing loop (hhr.sim.drawing) ---------------------------------
@dataclass(frozen=True)
class HandModel:
    name: str
    max_speed_mps: float   # fastest deliberate hand motion
    gain_per_s: float      # proportional approach toward the goal
    reaction_s: float      # delay before the hand responds to what it sees
    tremor_std_m: float    # wandering position error in the plane (ch. 5 relative position error)
    tremor_tau_s: float    # its correlation time
    height_std_m: float    # position error along the plane normal
    speed_err: float       # relative speed error (ch. 5: instant speed error / asked speed)
    deadband_m: float      # goals closer than this are not chased
    pen_weight: float      # user control: weight of the pen target against the region of work
    look_s: float = 0.1    # how often the hand re-looks at the remaining work
    order: str = "nearest" # user control: the person's rule for which work next (ORDERS)


# The novice is the ch. 5 participant: 6.4 mm wander, speed off by ~50 %, slow to
# react. The expert halves the wander, reacts fast and moves decisively.
EXPERT = HandModel("expert", max_speed_mps=0.25, gain_per_s=3.0, reaction_s=0.2, tremor_std_m=0.003,
                   tremor_tau_s=0.3, height_std_m=0.002, speed_err=0.15, deadband_m=0.004, pen_weight=0.6)
NOVICE = HandModel("novice", max_speed_mps=0.12, gain_per_s=1.0, reaction_s=0.5, tremor_std_m=0.0064,
                   tremor_tau_s=0.5, height_std_m=0.005, speed_err=0.5, deadband_m=0.012, pen_weight=0.0)
HANDS = {h.name: h for h in (EXPERT, NOVICE)}


class _OU:
    """Ornstein-Uhlenbeck noise with stationary std ``std`` and correlation time ``tau``."""

    def __init__(self, rng, std, tau, dim):
        self.rng, self.std, self.tau = rng, np.asarray(std, float), tau
        self.x = rng.normal(0, 1, dim) * self.std

    def step(self, dt):
        a = math.exp(-dt / self.tau)
        self.x = a * self.x + math.sqrt(1 - a * a) * self.std * self.rng.normal(0, 1, self.x.shape)
        return self.x


class PlaneHand:
    """Where the hand puts the reach centre, in plane coordinates (+ height).

    It moves toward where it wants the reach to be with a proportional,
    speed-limited motion after a reaction delay, plus the error model of ch. 5:
    a wandering position error (an Ornstein-Uhlenbeck process) and a speed
    error. Robot control (``mode == "robot"``): the goal is the pen target it
    saw; user control: the person's own work goal (:func:`work_goal`, by the
    model's ``order``), pulled toward the pen by ``pen_weight``.
    """

    def __init__(self, model: HandModel, store, mode: str, reach_m: float, start2, rng):
        self.m, self.store, self.mode, self.reach = model, store, mode, reach_m
        self.c = np.asarray(start2, float).copy()      # intended centre (plane)
        self.tremor = _OU(rng, [model.tremor_std_m] * 2 + [model.height_std_m], model.tremor_tau_s, 3)
        self.speed = _OU(rng, model.speed_err, 0.5, 1)
        self.seen: list[tuple[float, np.ndarray]] = []  # (time, pen target in plane) for the reaction delay
        self.goal = self.c.copy()
        self.t_look = -math.inf

    def _region_goal(self):
        return work_goal(remaining_points(self.store), self.c, self.reach, self.m.order)

    def step(self, t, dt, pen2):
        m = self.m
        self.seen.append((t, pen2))
        while len(self.seen) > 1 and self.seen[1][0] <= t - m.reaction_s:
            self.seen.pop(0)
        pen_seen = self.seen[0][1]
        if t - self.t_look >= m.look_s:
            self.t_look = t
            if self.mode == "robot":
                self.goal = pen_seen
            else:
                self.goal = m.pen_weight * pen_seen + (1 - m.pen_weight) * self._region_goal()
        d = self.goal - self.c
        n = float(np.linalg.norm(d))
        if n > m.deadband_m:
            v = min(m.gain_per_s * n, m.max_speed_mps) * max(0.0, 1.0 + float(self.speed.step(dt)[0]))
            self.c = self.c + d / n * min(v * dt, n)
        else:
            self.speed.step(dt)
        e = self.tremor.step(dt)
        return self.c + e[:2], e[2]


# --- the person's head, walking with the AR headset (hhr.ar.sim, hhr-sim-headset) ---------------
class HeadWalk:
    """Where the person's head is while they walk the arena (the AR calibration walk, ch. 4).

    The head (the headset's optical centre) walks a smooth closed path over the
    arena (sums of sinusoids, about ``walk_mps``), at 1.65 m with a gait bob, and
    turns: yaw, pitch and roll at several incommensurate frequencies (periods of
    3-10 s on top of the gait's 1.8 Hz nod and 0.9 Hz sway), so every axis is
    excited. Drawn from the generator ``r`` given (the caller's truth stream).
    """

    def __init__(self, r: np.random.Generator, arena_m: float, walk_mps: float):
        w_base = walk_mps / arena_m                      # rad/s so that speed ~ walk_mps
        self._pw = w_base * r.uniform(0.7, 1.3, size=(2, 2)) * np.array([[1.0, 0.45], [0.8, 0.37]])
        self._pa = arena_m * np.array([[0.75, 0.25], [0.75, 0.25]])
        self._pp = r.uniform(0, 2 * np.pi, size=(2, 2))
        self._rot_w = r.uniform(0.8, 1.2, size=6) * np.array([0.6, 1.5, 1.1, 2.3, 0.9, 1.9])
        self._rot_a = np.array([1.2, 0.4, 0.3, 0.1, 0.15, 0.05])  # yaw, yaw, pitch, pitch, roll, roll
        self._rot_p = r.uniform(0, 2 * np.pi, size=6)
        self._z_p = r.uniform(0, 2 * np.pi, size=2)

    def pose(self, t) -> tuple[np.ndarray, np.ndarray]:
        """The head in the world at times t (s): positions (N, 3) m and ZYX Euler angles (N, 3)
        rad (yaw, pitch, roll)."""
        t = np.atleast_1d(np.asarray(t, float))
        xy = np.stack([sum(self._pa[k, j] * np.sin(self._pw[k, j] * t + self._pp[k, j]) for j in range(2))
                       for k in range(2)], axis=1)
        z = 1.65 + 0.015 * np.sin(2 * np.pi * 1.8 * t + self._z_p[0]) + 0.05 * np.sin(0.4 * t + self._z_p[1])
        ang = self._rot_a * np.sin(self._rot_w * t[:, None] + self._rot_p)
        gait = 2 * np.pi * 1.8 * t
        yaw = ang[:, 0] + ang[:, 1]
        pitch = ang[:, 2] + ang[:, 3] + 0.02 * np.sin(gait + self._z_p[0])
        roll = ang[:, 4] + ang[:, 5] + 0.03 * np.sin(0.5 * gait + self._z_p[1])
        return np.column_stack([xy, z]), np.column_stack([yaw, pitch, roll])
