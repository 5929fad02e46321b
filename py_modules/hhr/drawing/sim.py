"""A pure-Python closed loop of the drawing task: simulated hand, ideal tip, planner.

The *hand* places the centre C of the reach sphere. It moves toward where it
wants the reach to be with a proportional, speed-limited motion after a
reaction delay, and adds the error model of ch. 5: a wandering position error
(an Ornstein-Uhlenbeck process; the study's relative position error was 6.4 mm)
and a speed error (instantaneous speed off by about half the asked speed,
157 mm/s of 300 mm/s). Where it wants the reach to be depends on who plans:

* robot control: it follows the robot's "gesture", keeping the pen target near
  the reach centre;
* user control: it picks a region of remaining work and sweeps it (the centroid
  of the remaining work near the reach), moving on to the nearest remaining
  work when the region is done; the expert also keeps an eye on the pen.

The *tip* is ideal: it is at the target when the target is inside the reach
sphere, else at the sphere's surface toward the target (the IK's clamp, eq.
3.13-3.14). The planner is the real :class:`TacticalPlanner`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hhr.drawing.planner import Phase, PlannerConfig, TacticalPlanner
from hhr.drawing.store import LineStore
from hhr.drawing.task import Task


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


def clamp_to_reach(target, centre, radius):
    d = target - centre
    n = float(np.linalg.norm(d))
    return target.copy() if n <= radius else centre + d * (radius / n)


@dataclass
class Result:
    finish_s: float | None      # None when the time limit ran out
    lower_bound_s: float
    n_transits: int
    n_reentries: int
    track_mean_m: float         # mean tip distance from the pen target while drawing
    limit_frac: float           # fraction of time the target was outside the reach


class Hand:
    """Where the hand puts the reach centre, in plane coordinates (+ height)."""

    def __init__(self, model: HandModel, store: LineStore, mode: str, reach_m: float, start2, rng):
        self.m, self.store, self.mode, self.reach = model, store, mode, reach_m
        self.c = np.asarray(start2, float).copy()      # intended centre (plane)
        self.tremor = _OU(rng, [model.tremor_std_m] * 2 + [model.height_std_m], model.tremor_tau_s, 3)
        self.speed = _OU(rng, model.speed_err, 0.5, 1)
        self.seen: list[tuple[float, np.ndarray]] = []  # (time, pen target in plane) for the reaction delay
        self.goal = self.c.copy()
        self.t_look = -math.inf

    def _remaining_points(self):
        pts = []
        for i, (mid, _, fm) in enumerate(self.store._steps):
            p = self.store.progress[i]
            if p.completed:
                continue
            a, b = p.remaining
            # the remaining part's two ends too: a remnant shorter than a step has no mid point
            ends = self.store.task.lines[i].point_at(np.array([a, b]))
            pts.append(np.vstack([mid[(fm >= a) & (fm <= b)], ends]))
        return np.concatenate(pts) if pts else np.zeros((0, 2))

    def _region_goal(self):
        pts = self._remaining_points()
        if len(pts) == 0:
            return self.c
        d = np.linalg.norm(pts - self.c, axis=1)
        near = pts[d <= self.reach]
        if len(near):
            return near.mean(axis=0)
        return pts[np.argmin(d)]   # this region is done: go to the nearest remaining work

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


def simulate(task: Task, cfg: PlannerConfig, hand: HandModel, seed: int = 0, dt: float = 0.01,
             time_limit_factor: float = 5.0, start2=None, trace: list | None = None) -> Result:
    """Run the closed loop until every line is drawn (or the time limit): the finish time.

    With ``trace`` (a list), appends ``(t, tip (3,), tool_on, centre (3,))`` every step.
    """
    rng = np.random.default_rng(seed)
    store = LineStore(task)
    plane = task.plane
    lo, hi = store._lo, store._hi
    start2 = 0.5 * (lo + hi) if start2 is None else np.asarray(start2, float)
    h = Hand(hand, store, cfg.mode, cfg.reach_radius_m, start2, rng)
    c2, ch = h.c, 0.0
    C = plane.to_world(c2) + ch * plane.normal
    planner = TacticalPlanner(store, cfg, start_pos=C + cfg.lift_m * plane.normal)
    tip = planner.pen.copy()
    lb = task.lower_bound_s(cfg.draw_speed_mps)
    t_max = time_limit_factor * lb
    t = 0.0
    n_limit = n = 0
    err_sum, err_n = 0.0, 0
    while t < t_max:
        out = planner.step(t, tip, C)
        if planner.phase == Phase.DONE:
            break
        pen2, _ = plane.to_plane(out.pos)
        c2, ch = h.step(t, dt, pen2)
        C = plane.to_world(c2) + ch * plane.normal
        tip = clamp_to_reach(out.pos, C, cfg.reach_radius_m)
        if trace is not None:
            trace.append((t, tip, out.tool_on, C))
        n += 1
        if np.linalg.norm(out.pos - C) > cfg.reach_radius_m:
            n_limit += 1
        if out.tool_on:
            err_sum += float(np.linalg.norm(tip - out.pos))
            err_n += 1
        t += dt
    done = planner.phase == Phase.DONE
    return Result(t if done else None, lb, planner.n_transits, planner.n_reentries,
                  err_sum / max(1, err_n), n_limit / max(1, n))
