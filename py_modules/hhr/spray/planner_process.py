"""hhr-spray-planner: the spray assistance modes of thesis ch. 7.3.1 as a process.

manual: the trigger opens the valve; the carriage stays centred.
semi:   the valve opens when spraying raises the score (the dense simulation of
        eq. 6.6-6.7 on the stationary path); the carriage is held at the centre.
auto:   the receding-horizon planner (ch. 6.2) moves the carriage and times the valve.

Reads the body pose (STATE_ROBOT, hhr.state2_t), the carriage (JOINT_STATE), the
trigger (TRIGGER) and, to stay in step with the paint model, PAINT_STATE.
Publishes GANTRY_CMD and VALVE_SCHEDULE at ``process.rate_hz`` of bus time
(the pose message time) and RIG_STATUS at 1 Hz.
"""
from __future__ import annotations

import collections
import dataclasses
import sys

import numpy as np


from hhr import process
from hhr.config import ConfigError

from . import common
from .planner import Snapshot, decide
from .planner import session as planner_session
from .raycast import EmbreeCaster


class BusClock:
    """Bus time now, between messages: the newest message time plus the wall time since it
    arrived, scaled by the rate bus time has been advancing against wall time (a simulator
    at --speed 2 runs it at 2). Only for judging how late a decision is; "now" for
    planning is still the pose's own time."""

    def __init__(self, wall=None):
        import time
        self.wall = wall or time.monotonic
        self.last = None            # (utime, wall s) of the newest message
        self.anchor = None          # (utime, wall s) where the rate was last measured from
        self.rate = 1.0

    def saw(self, utime):
        w = self.wall()
        utime = int(utime)
        if self.last is not None and utime <= self.last[0]:
            return
        self.last = (utime, w)
        if self.anchor is None:
            self.anchor = (utime, w)
        elif w - self.anchor[1] >= 1.0:
            self.rate = float(np.clip((utime - self.anchor[0]) * 1e-6 / (w - self.anchor[1]), 0.05, 20.0))
            self.anchor = (utime, w)

    def __call__(self) -> int:
        if self.last is None:
            return 0
        return int(round(self.last[0] + (self.wall() - self.last[1]) * 1e6 * self.rate))


def trim_schedule(on, off, t_pub):
    """Valve events before t_pub dropped; the valve state they leave at t_pub becomes an
    explicit event at t_pub (a schedule never asks for a time already past). Returns
    (on, off, dropped any)."""
    events = sorted([(t, True) for t in on] + [(t, False) for t in off])
    past = [e for e in events if e[0] < t_pub]
    if not past:
        return list(on), list(off), False
    state = past[-1][1]
    keep = [e for e in events if e[0] >= t_pub]
    if not keep or keep[0][0] != t_pub:
        keep.insert(0, (t_pub, state))
    return [t for t, o in keep if o], [t for t, o in keep if not o], True


class PlannerCore:
    """The LCM-free core: pose, carriage, trigger and paint in; commands out.

    ``clock`` (optional): bus time now in µs (``BusClock``), to see how late a decision
    comes out. With it the planner degrades instead of sending stale commands: a schedule
    never starts before the moment it is published (late ones are counted), a decision
    whose first layer would be over before it is out is not sent (the last plan's next
    segment is, valve shut), and when decisions cost more than ``decision_budget_s`` on
    average the horizon is shortened (and lengthened again when they are cheap).
    """

    def __init__(self, cfg, target, clock=None):
        self.cfg, self.target = cfg, target
        self.clock = clock
        self.horizon = cfg.planner.horizon_steps
        self.cost_us = None                         # running mean of a decision's bus-time cost
        self.last_plan = None                       # (utime, positions_m) of the last decision sent
        self.caster = EmbreeCaster(target)
        if cfg.process.mode != "manual":
            planner_session(target)          # the fast path's per-target set-up, not in the first decision
        self.paint = np.zeros(target.n_cells)      # the planner's own picture of the paint
        self.ledger = collections.deque(maxlen=32)  # (decision utime, cells, predicted paint added)
        self.trigger = False
        self.held_at = None     # the carriage position commanded since the trigger was let go
        self.joint = None                           # (utime, g, gdot)
        self.next_tick = None
        self.period_us = int(round(1e6 / cfg.process.rate_hz))
        self.last_decision = None
        self.counters = collections.Counter()      # added into RIG_STATUS's counters
        self.gauges = {}                            # set in RIG_STATUS's counters (last values)

    # -- inputs ---------------------------------------------------------------
    def on_joint(self, utime, g, gdot):
        self.joint = (int(utime), float(g), float(gdot))

    def on_trigger(self, pressed: bool):
        self.trigger = bool(pressed)
        if self.trigger:
            self.held_at = None

    def on_paint_state(self, utime, mesh, paint, complete: bool = True) -> bool:
        """Adopt the paint model's state plus own predictions it cannot contain yet.

        ``complete`` False (updates were lost and the refresh has not yet
        covered every cell): some cells are older than ``utime``; paint only
        grows, so neither picture is too high by more than the planner's own
        prediction error: take the larger of the two per cell."""
        if not self.cfg.process.paint_sync or mesh != self.target.name or len(paint) != self.target.n_cells:
            self.counters["paint_state_ignored"] += 1
            return False
        p = np.asarray(paint, float).copy()
        # a decision at t predicted its layer's paint over [t, t + period]; the model has painted
        # up to utime (its stamp), so re-add the part of each prediction after it
        for t, cells, delta in self.ledger:
            after = min(1.0, max(0.0, (t + self.period_us - utime) / self.period_us))
            if after > 0:
                p[cells] += after * delta
        if not complete:
            p = np.maximum(p, self.paint)
            self.counters["paint_state_incomplete"] += 1
        self.paint = p
        self.counters["paint_state_synced"] += 1
        return True

    # -- one tick -------------------------------------------------------------
    def on_pose(self, utime, pos, quat, vel, status_ok=True):
        """Returns None, or (gantry_pos_m, arrive_utime, on_utimes, off_utimes) when a decision is due."""
        utime = int(utime)
        if self.next_tick is not None and utime < self.next_tick:
            return None
        self.next_tick = (self.next_tick or utime) + self.period_us
        if self.next_tick <= utime:                 # fell behind (a gap in poses): realign
            self.next_tick = utime + self.period_us
        return self.tick(utime, pos, quat, vel, status_ok)

    def tick(self, now, pos, quat, vel, status_ok=True):
        cfg = self.cfg
        mode = cfg.process.mode
        step_us = int(round(cfg.planner.step_s * 1e6))
        g0, gdot0 = (self.joint[1], self.joint[2]) if self.joint else (0.0, 0.0)
        # the carriage's state and the pose more than stale_s apart, either way: a JOINT_STATE gone quiet
        # (the robot's link down) as much as a pose that lags it
        stale = self.joint is not None and abs(now - self.joint[0]) > cfg.process.stale_s * 1e6
        if mode == "manual":
            return self._out(0.0, now + step_us, *self._constant(now, self.trigger))
        if not status_ok or stale or self.joint is None:
            self.counters["held_unsafe" if self.joint else "waiting_joint"] += 1
            return self._out(g0, now + step_us, *self._constant(now, False))
        if cfg.process.require_trigger and not self.trigger:
            # the trigger is the enable: the carriage holds where it was when let go. One fixed
            # point, not the latest JOINT_STATE each period, which lags a moving carriage and so
            # kept it creeping (1-6 mm over the release on spray-hw)
            self.counters["trigger_released"] += 1
            if self.held_at is None:
                self.held_at = g0
            return self._out(self.held_at, now + step_us, *self._constant(now, False))
        pos0, R = cfg.robot.nozzle_frame(pos, quat)
        snap = Snapshot(pos0, R, np.asarray(vel, float), g0, gdot0)
        start = self.clock() if self.clock else now
        if self.clock and start - now >= step_us:
            # the pose is so old that this decision's first layer would be over before it is
            # out: send the last plan's next segment (valve shut) and decide on the next pose
            self.counters["decisions_skipped_late"] += 1
            g = g0
            if self.last_plan is not None and now - self.last_plan[0] <= 2 * step_us and len(self.last_plan[1]) > 2:
                g = float(self.last_plan[1][2])
            return self._out(0.0 if mode == "semi" else g, start + step_us, *self._constant(start, False))
        planner = cfg.planner
        if self.horizon != planner.horizon_steps:
            planner = dataclasses.replace(planner, horizon_steps=self.horizon)
            self.counters["decisions_short_horizon"] += 1
        before = self.paint.copy()
        d = decide(self.target, self.paint, snap, planner, cfg.nozzle, self.caster, mode=mode)
        end = self.clock() if self.clock else now
        self._adapt_horizon(end - start)
        self.last_decision = d
        self.counters["decisions"] += 1
        if self.clock and end - now >= step_us:
            # came out after its own first layer: none of it can happen, so none of its
            # paint is predicted; the carriage goes on to where the plan is next
            self.paint = before
            self.counters["decisions_late_dropped"] += 1
            self.gauges["late_us_last"] = int(end - now)
            self.last_plan = (now, d.positions_m)
            g_next = 0.0 if mode == "semi" else float(d.positions_m[min(2, len(d.positions_m) - 1)])
            return self._out(g_next, end + step_us, *self._constant(end, False))
        delta = self.paint - before
        cells = np.nonzero(delta)[0]
        self.ledger.append((now, cells, delta[cells]))
        self.counters["valve_steps_on"] += int(d.valve_on.sum())
        on, off = [], []
        state = None
        for s, (is_on, t) in enumerate(zip(d.valve_on, d.valve_t)):
            if is_on != state:
                (on if is_on else off).append(now + int(round(t * 1e6)))
                state = is_on
        if state:   # dead man: shut after two periods unless a new schedule says otherwise
            off.append(now + 2 * self.period_us)
        self.last_plan = (now, d.positions_m)
        # semi: the nozzle stays put on the robot at the gantry's centre, as in manual (ch. 7.3.1);
        # the valve was planned for where the carriage is now (after homing it is elsewhere)
        g_cmd = 0.0 if mode == "semi" else float(d.positions_m[1])
        return self._out(g_cmd, now + step_us, on, off, late_from=now)

    def _adapt_horizon(self, cost_us):
        """Running mean of the decision cost (bus µs); over budget -> 2 layers shorter, under a
        third of it -> one longer, between min_horizon_steps and the configured horizon."""
        p = self.cfg.process
        self.cost_us = cost_us if self.cost_us is None else 0.8 * self.cost_us + 0.2 * cost_us
        budget = p.decision_budget_s * 1e6
        full = self.cfg.planner.horizon_steps
        if self.cost_us > budget and self.horizon > p.min_horizon_steps:
            self.horizon = max(p.min_horizon_steps, self.horizon - 2)
            self.cost_us *= self.horizon / (self.horizon + 2)       # expect the shorter one to be cheaper
        elif self.cost_us < budget / 3 and self.horizon < full:
            self.horizon += 1
        self.gauges["horizon_steps"] = self.horizon

    def _out(self, g, arrive, on, off, late_from=None):
        """The command as sent: with a clock, no valve event before the moment of sending."""
        if self.clock:
            t_pub = self.clock()
            on, off, dropped = trim_schedule(on, off, t_pub)
            if late_from is not None and t_pub - late_from > self.cfg.process.late_s * 1e6:
                self.counters["decisions_late"] += 1
                self.gauges["late_us_last"] = int(t_pub - late_from)
            arrive = max(arrive, t_pub)
        return g, arrive, on, off

    def _constant(self, now, open_: bool):
        if open_:
            return [now], [now + 2 * self.period_us]
        return [], [now]


def main(argv=None, bus=None) -> int:
    ap = common.parser("hhr-spray-planner", __doc__.split("\n\n")[0])
    ap.add_argument("--mode", choices=["manual", "semi", "auto"], default=None,
                    help="assistance mode (default: $HHR_SPRAY_MODE, else process.mode of the config)")
    return process.main("hhr-spray-planner", ap, run, argv, bus)


def run(proc: process.Process, args) -> int:
    import os
    env_mode = os.environ.get("HHR_SPRAY_MODE")
    if args.mode is None and env_mode:
        if env_mode not in ("manual", "semi", "auto"):
            raise ConfigError(f"$HHR_SPRAY_MODE={env_mode!r}: expected manual, semi or auto")
        args.mode = env_mode
    if args.mode:
        args.set.append(f"process.mode={args.mode}")
    cfg, target, bus, status = common.open_process(proc, args)
    from hhr.msgs import gantry_cmd2_t, joint_state2_t, paint_update_t, state2_t, trigger2_t, valve_schedule2_t
    ch = cfg.channels
    clock = BusClock()
    core = PlannerCore(cfg, target, clock=clock)
    last_now = [0]

    def publish(now, out):
        g, arrive, on, off = out
        gc = gantry_cmd2_t()
        gc.utime, gc.pos_m, gc.arrive_utime = now, float(g), int(arrive)
        vs = valve_schedule2_t()
        vs.utime = now
        vs.n_on, vs.on_utime = len(on), [int(x) for x in on]
        vs.n_off, vs.off_utime = len(off), [int(x) for x in off]
        bus.publish(ch.gantry_cmd, gc)
        bus.publish(ch.valve_schedule, vs)
        status.count("commands")

    pending = process.Newest(state2_t, status.counters, "poses_superseded")   # a newer pose came before it was acted on

    def on_pose(msg):
        clock.saw(msg.utime)
        if common.rejected(status, "bad_pose", ch.pose, common.check_state(msg)):
            return
        pending.put(msg)

    def act():
        # the newest pose only: a planner that fell behind (a loaded machine, a
        # simulator faster than real time) decides on where the robot is now,
        # not on a queue of poses that are already history
        msg = pending.take()
        if msg is None:
            return
        last_now[0] = msg.utime
        ok = msg.status == state2_t.STATUS_OK
        out = core.on_pose(msg.utime, msg.pos, msg.quat, msg.vel, ok)
        if out is not None:
            publish(msg.utime, out)
            if core.last_decision is not None:
                status.counters["decision_us_last"] = int(core.last_decision.timing_ms["total"] * 1e3)
        status.counters.update({k: v for k, v in core.counters.items()})
        core.counters.clear()
        for k, v in core.gauges.items():
            status.counters[k] = v
        status.maybe_publish(msg.utime)

    def on_joint(msg):
        clock.saw(msg.utime)
        if common.rejected(status, "bad_joint", ch.joint_state, common.check_joint(msg, cfg.robot.joint_index)):
            return
        core.on_joint(msg.utime, msg.angle[cfg.robot.joint_index], msg.vel[cfg.robot.joint_index])

    def on_trigger(msg):
        changed = msg.pressed != core.trigger
        core.on_trigger(msg.pressed)
        if changed and cfg.process.mode == "manual":      # manual: the valve follows the trigger at once
            publish(msg.utime, core._out(0.0, msg.utime, *core._constant(msg.utime, msg.pressed)))

    from hhr.paint_wire import PaintMirror
    mirror = PaintMirror()

    def on_paint(msg):
        if not mirror.apply(msg):
            status.count("bad_paint_state")
            status.message = mirror.last_error
            return
        core.on_paint_state(msg.utime, mirror.mesh, mirror.paint, mirror.paint_complete)
        for k, v in mirror.counters("paint").items():   # values, not increments (Counter.update adds)
            status.counters[k] = v

    bus.subscribe(ch.pose, state2_t, on_pose)
    bus.subscribe(ch.joint_state, joint_state2_t, on_joint)
    bus.subscribe(ch.trigger, trigger2_t, on_trigger)
    paint_ch = ch.paint_state
    if cfg.process.paint_source == "truth":
        paint_ch = ch.truth_paint_state
        status.counters["oracle_truth_paint"] = 1   # named in RIG_STATUS: this run is not honest
        print(f"hhr-spray-planner: ORACLE: planning on the scorer's {paint_ch} (process.paint_source = "
              f"\"truth\"), which no robot has; for comparison only", file=sys.stderr, flush=True)
    bus.subscribe(paint_ch, paint_update_t, on_paint)
    return proc.run(bus, status, after_drain=act)


if __name__ == "__main__":
    sys.exit(main())
