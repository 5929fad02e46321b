"""A pure-Python closed loop of the drawing task: simulated hand, ideal tip, planner.

The *hand* places the centre C of the reach sphere: it is
:class:`hhr.sim.person.PlaneHand`, the simulated person every world uses. It
moves toward where it wants the reach to be with a proportional, speed-limited
motion after a reaction delay, and adds the error model of ch. 5: a wandering
position error (an Ornstein-Uhlenbeck process; the study's relative position
error was 6.4 mm) and a speed error (instantaneous speed off by about half the
asked speed, 157 mm/s of 300 mm/s). Where it wants the reach to be depends on
who plans:

* robot control: it follows the robot's "gesture", keeping the pen target near
  the reach centre;
* user control: it picks a region of remaining work by the person's own rule
  (``HandModel.order``, :func:`hhr.sim.person.work_goal`; ``nearest``: the
  centroid of the remaining work near the reach, moving on to the nearest
  remaining work when the region is done); the expert also keeps an eye on the pen.

The *tip* is ideal: it is at the target when the target is inside the reach
sphere, else at the sphere's surface toward the target (the IK's clamp, eq.
3.13-3.14). The planner is the real :class:`TacticalPlanner`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hhr.drawing.planner import Phase, PlannerConfig, TacticalPlanner, clamp_to_reach
from hhr.drawing.store import LineStore
from hhr.drawing.task import Task
# the person is hhr.sim.person's, the one every simulated world uses
from hhr.sim.person import HandModel, PlaneHand


@dataclass
class Result:
    finish_s: float | None      # None when the time limit ran out
    lower_bound_s: float
    n_transits: int
    n_reentries: int
    track_mean_m: float         # mean tip distance from the pen target while drawing
    limit_frac: float           # fraction of time the target was outside the reach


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
    h = PlaneHand(hand, store, cfg.mode, cfg.reach_radius_m, start2, rng)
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
