"""The tactical planners (thesis ch. 8.2.3-8.2.4) and Algorithm 6 as a state machine.

Selection (which line next) is a k-NN query on the octree of remaining line
ends with a weighted metric:

* user control (eq. 8.1): ``(1 - f) |E - p| + f |C - p|`` with E the pen tip
  and C the centre of the reach sphere; ends inside the reach sphere are
  preferred (the query is first restricted to the sphere; only if nothing is
  reachable is the whole task searched);
* robot control (eq. 8.2): ``(1 - f) |E - p| + f / w sum_i |W_i - p|`` with W
  bias points fixed in the work space (a line at the right edge: right to
  left; a ring around the task: outside in; or any set from the config), over
  the whole task.

Algorithm 6 (:class:`TacticalPlanner`): SELECT a line and take it out of the
octree; if its entry end is farther than ``join_m`` from the tip, TRANSIT to it
pen up (lift, move, lower; re-selecting while the entry is out of reach); DRAW
it at the fixed drawing speed pen down while the next point is inside the
reach; if it leaves the reach, put it back incomplete (its remaining ends
re-enter the octree) and SELECT again; when every line is completed, DONE.
Each :meth:`TacticalPlanner.step` returns the pen target (tip position, axis
normal to the plane into the surface, pen down or up) and the line progress
changes of that step.

Readiness (``step(..., ready=False)``: the caller does not know where the tip
is, or the robot is not yet following; see hhr.drawing.process): the pen is
never lowered onto a line unless the robot is ready and the tip is over the
entry (within ``tip_tol_m`` of the point ``lift_m`` above it); a line being
drawn makes no progress while not ready, and after ``lift_after_s`` of it the
pen is lifted off the line (the line kept) and lowered again the same way.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from hhr.drawing.store import LineStore


@dataclass
class PlannerConfig:
    """Tactical planner parameters (config/drawing.toml, section [planner])."""
    mode: str = "robot"          # "robot" (eq. 8.2, bias points) or "user" (eq. 8.1, reach centre)
    # f of eq. 8.1: 0 picks the end nearest the pen (shortest transits, the user
    # steers only by where the reach is); 1 picks the end nearest the reach
    # centre (the robot stays centred and the user decides what is drawn next).
    f_user: float = 0.5
    # f of eq. 8.2: near 1 the robot sticks strictly to the bias order (right to
    # left), at the price of long pen-up transits across the task; near 0 it
    # finishes nearby lines first, out of order but with short transits.
    f_robot: float = 0.5
    bias: str = "right_to_left"  # "right_to_left", "ring" (outside in) or "points"
    # How the bias points combine: "mean" is eq. 8.2 (f / w times the sum of the
    # distances); "nearest" uses f times the distance to the nearest bias point.
    # "auto" is mean for right_to_left and points, nearest for ring: the mean
    # distance to the points of a ring is smallest at its centre, so eq. 8.2 with a
    # ring would work from the inside out, not from the outside in as intended.
    bias_metric: str = "auto"
    n_bias: int = 7              # bias points of the built-in layouts (W_1..W_7 in Figure 8.3)
    bias_margin_m: float = 0.05  # how far outside the task box the built-in bias points sit
    bias_points: list[list[float]] = field(default_factory=list)  # "points": plane x, y (m)
    reach_radius_m: float = 0.04     # radius of the reach sphere of the pen tip
    reach_margin_m: float = 0.002    # draw on within radius - margin; start a line within radius - 2 margins
    draw_speed_mps: float = 0.011    # fixed drawing speed, pen down
    transit_speed_mps: float = 0.20  # pen-up transit speed
    lift_m: float = 0.005            # pen lift for a transit, along the plane normal
    join_m: float = 0.003            # an entry closer than this to the tip is drawn without a transit
    tip_tol_m: float = 0.003         # progress only while the tip is this close to the target
    replan_s: float = 0.2            # re-select at this period while waiting for an unreachable entry
    lift_after_s: float = 0.25       # not ready this long while drawing: lift the pen (lowered again when ready)

    def validate(self):
        if self.mode not in ("robot", "user"):
            raise ValueError(f"mode must be 'robot' or 'user', got {self.mode!r}")
        if self.bias_metric not in ("auto", "mean", "nearest"):
            raise ValueError(f"bias_metric must be auto, mean or nearest, got {self.bias_metric!r}")
        if self.bias not in ("right_to_left", "ring", "points"):
            raise ValueError(f"bias must be right_to_left, ring or points, got {self.bias!r}")
        for k in ("f_user", "f_robot"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"{k} must be in [0, 1]")
        for k in ("reach_radius_m", "draw_speed_mps", "transit_speed_mps", "replan_s", "lift_after_s"):
            if getattr(self, k) <= 0:
                raise ValueError(f"{k} must be > 0")
        if self.bias == "points":
            if not self.bias_points or len(self.bias_points) > 15 or any(len(p) != 2 for p in self.bias_points):
                raise ValueError("bias_points needs 1..15 points [x, y] when bias = 'points'")
        elif not 1 <= self.n_bias <= 15:
            raise ValueError("n_bias must be in 1..15")


def clamp_to_reach(target, centre, radius):
    """The point of the reach sphere nearest ``target``: the target itself inside, else the
    sphere's surface toward it (the IK's clamp, eq. 3.13-3.14)."""
    d = target - centre
    n = float(np.linalg.norm(d))
    return target.copy() if n <= radius else centre + d * (radius / n)


def bias_points_plane(store: LineStore, cfg: PlannerConfig) -> np.ndarray:
    """The bias points W_i of eq. 8.2 in plane coordinates, (w, 2)."""
    if cfg.bias == "points":
        return np.asarray(cfg.bias_points, dtype=float)
    lo, hi = store._lo, store._hi
    if cfg.bias == "right_to_left":
        # a line of points at the right-hand extreme of the work space (Figure 8.3)
        y = np.linspace(lo[1], hi[1], cfg.n_bias)
        return np.column_stack([np.full(cfg.n_bias, hi[0] + cfg.bias_margin_m), y])
    # ring: around the design, so the plan works from the outside in
    c = 0.5 * (lo + hi)
    r = 0.5 * np.linalg.norm(hi - lo) + cfg.bias_margin_m
    a = np.linspace(0, 2 * math.pi, cfg.n_bias, endpoint=False)
    return c + r * np.column_stack([np.cos(a), np.sin(a)])


def choose(store: LineStore, cfg: PlannerConfig, ee: np.ndarray, centre: np.ndarray,
           bias_world: np.ndarray | None = None) -> tuple[int, bool] | None:
    """The next (line, enter at its start side) by the mode's metric, or None if no line is left."""
    if len(store.tree) == 0:
        return None
    if cfg.mode == "user":
        f = cfg.f_user
        anchors = np.array([ee, centre], dtype=float)
        w = np.array([1.0 - f, f])
        r = cfg.reach_radius_m - 2.0 * cfg.reach_margin_m   # enterable, see TacticalPlanner.enterable
        ids, _ = store.tree.knn_weighted(anchors, w, 1, within_center=centre, within_radius=max(r, 0.0))
        if len(ids) == 0:
            ids, _ = store.tree.knn_weighted(anchors, w, 1)
    else:
        if bias_world is None or len(bias_world) == 0:
            raise ValueError("robot control needs bias points")
        f = cfg.f_robot
        combine = cfg.bias_metric if cfg.bias_metric != "auto" else ("nearest" if cfg.bias == "ring" else "mean")
        if combine == "mean":
            anchors = np.vstack([ee, bias_world])
            w = np.concatenate([[1.0 - f], np.full(len(bias_world), f / len(bias_world))])
            ids, _ = store.tree.knn_weighted(anchors, w, 1)
        else:
            ids, _ = store.tree.knn_weighted(np.asarray(ee, float)[None], [1.0 - f], 1,
                                             nearest=bias_world, nearest_weight=f)
    if len(ids) == 0:
        return None
    return store.line_of(int(ids[0]))


class Phase(enum.Enum):
    SELECT = "select"
    TRANSIT = "transit"
    DRAW = "draw"
    DONE = "done"


@dataclass
class Output:
    pos: np.ndarray          # pen tip target, world (3,)
    axis: np.ndarray         # tool axis, world (3,): into the drawing surface
    tool_on: bool            # pen down
    events: list             # [(line, start_completion, end_completion, completed)] changed this step


class TacticalPlanner:
    """Algorithm 6 over a :class:`LineStore`; call :meth:`step` at the control rate."""

    def __init__(self, store: LineStore, cfg: PlannerConfig, start_pos=None):
        cfg.validate()
        self.store, self.cfg = store, cfg
        plane = store.task.plane
        self.normal = plane.normal
        self.axis = -plane.normal
        self.bias_world = plane.to_world(bias_points_plane(store, cfg)) if cfg.mode == "robot" else None
        self.phase = Phase.SELECT
        self.line: int | None = None
        self.from_start = True
        self.pen = (np.asarray(start_pos, float) if start_pos is not None
                    else plane.to_world(0.5 * (store._lo + store._hi)) + cfg.lift_m * self.normal)
        self.pen_down = False
        self._waypoints: list[np.ndarray] = []
        self._t_last: float | None = None
        self._t_replan = -math.inf
        self.n_transits = 0
        self.n_reentries = 0
        self.n_lifts = 0             # lifted off a line for not being ready
        self.waits_to_lower = 0      # steps held above an entry, not ready or the tip not over it
        self.t_draw = 0.0
        self._t_not_ready: float | None = None     # since when not ready while drawing

    # --- helpers -------------------------------------------------------------------
    def reachable(self, p, centre) -> bool:
        """Inside the reach for drawing on: within radius - margin."""
        d = p - centre
        return math.sqrt(d @ d) <= self.cfg.reach_radius_m - self.cfg.reach_margin_m

    def enterable(self, p, centre) -> bool:
        """Inside the reach for starting a line: within radius - 2 margins. The extra
        margin is hysteresis: a line left at the reach boundary is not re-entered
        until the reach has moved toward it, so a still hand cannot make the planner
        take and drop the same line every step."""
        d = p - centre
        return math.sqrt(d @ d) <= self.cfg.reach_radius_m - 2.0 * self.cfg.reach_margin_m

    def _taken(self) -> int:
        """The line taken: TRANSIT and DRAW always have one."""
        if self.line is None:
            raise RuntimeError(f"planner in {self.phase} without a line")
        return self.line

    def _frac(self) -> float:
        return self.store.end_fraction(self._taken(), self.from_start)

    def _event(self, line):
        p = self.store.progress[line]
        return (int(line), float(p.s), float(p.e), bool(p.completed))

    def _release(self):
        """Give the current line back (incomplete: its remaining ends re-enter the octree)."""
        if self.line is None:
            return
        if not self.store.progress[self.line].completed:
            self.n_reentries += 1
        self.store.put_back(self.line)
        self.line = None

    def _select(self, t, ee, centre) -> None:
        pick = choose(self.store, self.cfg, ee, centre, self.bias_world)
        if pick is None:
            self.phase = Phase.DONE if self.store.all_done else Phase.SELECT
            return
        self.line, self.from_start = pick
        self.store.take(self.line)
        entry = self.store.end_world(self.line, self.from_start)
        self._t_replan = t
        if self.pen_down and np.linalg.norm(entry - ee) <= self.cfg.join_m and self.enterable(entry, centre):
            self.pen = entry
            self.phase = Phase.DRAW
            return
        # pen-up transit from where the tip is: lift, over the entry, lower
        up = self.cfg.lift_m * self.normal
        start = np.asarray(ee, float)
        self.pen = start
        self._waypoints = ([start + up] if self.pen_down else []) + [entry + up, entry]
        self.pen_down = False
        self.phase = Phase.TRANSIT
        self.n_transits += 1

    # --- the state machine -------------------------------------------------------------
    def lift(self) -> None:
        """Off the line now (the robot is not ready): pen up over where it is, the line kept; it is
        lowered again through the transit's gate (ready, the tip over the point)."""
        if self.phase != Phase.DRAW:
            return
        up = self.cfg.lift_m * self.normal
        self._waypoints = [self.pen + up, self.pen.copy()]
        self.pen_down = False
        self.phase = Phase.TRANSIT
        self._t_not_ready = None
        self.n_lifts += 1

    def step(self, t: float, ee, centre, ready: bool = True) -> Output:
        """Advance to time ``t`` (s) given the tip ``ee`` and the reach centre ``centre`` (world);
        ``ready`` False: the tip is not known to be where the robot is, or the robot is not
        following its commands (see the module docstring)."""
        ee = np.asarray(ee, float)
        centre = np.asarray(centre, float)
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        events: list = []
        cfg = self.cfg
        if self.phase == Phase.SELECT:
            self._select(t, ee, centre)
        if self.phase == Phase.TRANSIT:
            entry = self._waypoints[-1]
            if not self.enterable(entry, centre) and t - self._t_replan >= cfg.replan_s:
                # the entry is out of reach: maybe something better is reachable now
                was = self._taken(), self.from_start
                self.store.put_back(was[0])
                self.line = None
                pick = choose(self.store, cfg, ee, centre, self.bias_world)
                self._t_replan = t
                if pick == was:   # still the best: keep going to it
                    self.line, self.from_start = pick
                    self.store.take(self.line)
                else:             # a better line: a new transit from where the tip is
                    self.pen_down = False
                    self._select(t, ee, centre)
            if self.phase == Phase.TRANSIT:
                self._move_transit(dt, centre, ee, ready)
        elif self.phase == Phase.DRAW:
            if ready:
                self._t_not_ready = None
                self._draw(dt, ee, centre, events)
            else:
                # hold the line where it is; lift off it if this lasts
                if self._t_not_ready is None:
                    self._t_not_ready = t
                elif t - self._t_not_ready >= cfg.lift_after_s:
                    self.lift()
        return Output(self.pen.copy(), self.axis.copy(), self.pen_down and self.phase == Phase.DRAW, events)

    def _move_transit(self, dt, centre, ee, ready=True):
        budget = self.cfg.transit_speed_mps * dt
        while self._waypoints and budget > 0:
            wp = self._waypoints[0]
            if len(self._waypoints) == 1 and not self.enterable(wp, centre):
                break  # hover above an unreachable entry, pen up, until the user brings it in reach
            if len(self._waypoints) == 1 and not (ready and np.linalg.norm(ee - self.pen) <= self.cfg.tip_tol_m):
                # above the entry: lowered only with the robot ready and the tip over it
                self.waits_to_lower += 1
                break
            d = wp - self.pen
            n = float(np.linalg.norm(d))
            if n <= budget:
                self.pen = wp.copy()
                budget -= n
                self._waypoints.pop(0)
            else:
                self.pen = self.pen + d * (budget / n)
                budget = 0
        if not self._waypoints:
            self.pen_down = True
            self.phase = Phase.DRAW

    def _draw(self, dt, ee, centre, events):
        cfg, store, line = self.cfg, self.store, self.line
        prog = store.progress[line]
        if not self.reachable(self.pen, centre):
            # the line has left the reach: split it, re-enter its remaining ends, select again
            self._release()
            self.phase = Phase.SELECT
            return
        d = ee - self.pen
        if math.sqrt(d @ d) > cfg.tip_tol_m:
            return  # the tip has not caught up with the target: hold
        if dt <= 0:
            return
        dfrac = cfg.draw_speed_mps * dt / store.lengths[line]
        a, b = prog.remaining
        room = b - a
        step = min(dfrac, room)
        f_new = self._frac() + (step if self.from_start else -step)
        p_new = store.point_world(line, f_new)
        if not self.reachable(p_new, centre):
            # only as far as the reach boundary: bisect the last step (the thesis stops at the edge)
            lo_s, hi_s = 0.0, step
            for _ in range(20):
                mid = 0.5 * (lo_s + hi_s)
                f_mid = self._frac() + (mid if self.from_start else -mid)
                if self.reachable(store.point_world(line, f_mid), centre):
                    lo_s = mid
                else:
                    hi_s = mid
            step = lo_s
            f_new = self._frac() + (step if self.from_start else -step)
            p_new = store.point_world(line, f_new)
            if step > 0:
                prog.advance(self.from_start, step)
                self.pen = p_new
                self.t_draw += dt * step / dfrac
                events.append(self._event(line))
            self._release()
            self.phase = Phase.SELECT
            return
        prog.advance(self.from_start, step)
        self.pen = p_new
        self.t_draw += dt * min(1.0, step / dfrac)
        events.append(self._event(line))
        if prog.completed:
            self._release()
            if store.all_done:
                # finished: lift the pen off the last line and stay there
                self.phase = Phase.DONE
                self.pen = self.pen + cfg.lift_m * self.normal
                self.pen_down = False
            else:
                self.phase = Phase.SELECT
