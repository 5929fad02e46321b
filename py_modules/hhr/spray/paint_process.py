"""hhr-paint: the paint model as a process.

Follows the nozzle pose (body pose + JOINT_STATE carriage) and the valve, casts
spray rays into the target with Embree every ``paint.step_s`` of bus time while
the valve is open, and publishes the paint (<= 10 Hz; small quantised updates, hhr.paint_wire)
and RIG_STATUS (1 Hz).
"Now" is the pose message time; a pose is painted once it is ``paint.lag_s``
old, so the valve and carriage reports that reach the bus after it (the
device's latency) are in. At exit it can write an image in the ch. 7.2.1 colours.

``paint.inputs`` says on what it paints:

* ``"estimate"`` (default; what the planner plans on): what the robot knows,
  the estimated pose STATE_ROBOT, the carriage's JOINT_STATE and the valve's
  transitions as the firmware reports them (VALVE_STATE; or VALVE_SCHEDULE
  executed here with ``paint.valve_source = "schedule"``); publishes PAINT_STATE.
* ``"truth"`` (the scorer, simulated rigs only): TRUTH_ROBOT, JOINT_STATE and
  TRUTH_VALVE, the paint as it really lands; publishes TRUTH_PAINT_STATE, which
  reports, studies and benchmarks score (and no controller reads).
"""
from __future__ import annotations

import json
import math
import sys
from collections import deque

import numpy as np


from hhr import process
from hhr.rotation import quat_to_matrix

from . import common
from .raycast import EmbreeCaster
from .render import prepare as prepare_render, render
from .spray import deposit_rays, metrics


class PaintModel:
    """The LCM-free core: feed it poses, carriage and valve samples; it paints."""

    def __init__(self, cfg, target):
        self.cfg, self.target = cfg, target
        self.caster = EmbreeCaster(target)
        self.paint = np.zeros(target.n_cells)
        self.rng = np.random.default_rng(cfg.paint.seed)
        self.carriage = common.Timeline()
        self.valve = common.Timeline()
        self.last = None             # (utime, pos, quat)
        self.pending: deque = deque()  # poses not yet paint.lag_s old
        self.emitted = self.missed = 0.0
        self.gaps = 0

    def on_pose(self, utime: int, pos, quat) -> int:
        """Paint from the previous pose to this one; returns the number of paint steps cast."""
        prev, self.last = self.last, (utime, np.asarray(pos, float), np.asarray(quat, float))
        if prev is None or utime <= prev[0]:
            return 0
        dt_s = (utime - prev[0]) * 1e-6
        if dt_s > self.cfg.paint.max_gap_s:
            self.gaps += 1
            return 0
        n = max(1, math.ceil(dt_s / self.cfg.paint.step_s - 1e-9))
        robot, noz = self.cfg.robot, self.cfg.nozzle
        R_wb = quat_to_matrix(quat)       # orientation changes little in one step: hold the newer one
        R_wn = R_wb @ robot.R_body_nozzle()
        steps = 0
        for k in range(n):
            tm = prev[0] + (k + 0.5) * (utime - prev[0]) / n
            if self.valve.step(tm, 0.0) < 0.5:
                continue
            a = (tm - prev[0]) / (utime - prev[0])
            body = prev[1] + a * (self.last[1] - prev[1])
            g = float(np.clip(self.carriage.linear(tm), -robot.stroke_m / 2, robot.stroke_m / 2))
            p = body + R_wb @ (np.array(robot.gantry_origin_body_m) + g * np.array(robot.gantry_axis_body))
            amount = noz.flow * dt_s / n
            incr, missed = deposit_rays(self.caster, self.target, p, R_wn, amount, self.cfg.paint.rays_per_step,
                                        noz.sigma_rad, self.rng)
            self.paint += incr
            self.emitted += amount
            self.missed += missed
            steps += 1
        return steps

    def feed(self, utime: int, pos, quat) -> int:
        """A pose as it arrives: buffered, painted (on_pose) once ``paint.lag_s`` of bus time
        newer poses have come, so late valve/carriage reports are in. Returns the steps cast."""
        self.pending.append((int(utime), pos, quat))
        return self._paint_until(int(utime) - round(self.cfg.paint.lag_s * 1e6))

    def flush(self) -> int:
        """Paint every buffered pose (at exit: nothing more will come)."""
        return self._paint_until(None)

    def _paint_until(self, due) -> int:
        step_us = self.cfg.paint.step_s * 1e6
        steps = 0
        while self.pending and (due is None or self.pending[0][0] <= due):
            u, p, q = self.pending.popleft()
            if self.last is not None and 0 < u - self.last[0] < step_us and (due is not None or self.pending):
                # within one paint step of the last painted pose: the next one paints across it
                # (STATE_ROBOT comes at the IMU's 1 kHz; casting at each would cost 5x the rays)
                continue
            steps += self.on_pose(u, p, q)
        return steps

    def metrics(self) -> dict:
        return metrics(self.paint, self.target, self.cfg.planner.punish)


def paint_encoder(model: PaintModel):
    """PAINT_STATE's encoding (hhr.paint_wire): small quantised updates whose
    metrics are those of the published paint, so every consumer sees the same."""
    from hhr.paint_wire import PaintEncoder
    c = model.cfg.paint
    return PaintEncoder(model.target.name, model.target.required,
                        lambda p: metrics(p, model.target, model.cfg.planner.punish),
                        refresh_updates=max(1, round(c.refresh_s * c.publish_hz)), resend=c.resend)


def paint_state_msg(model: PaintModel, utime: int, encoder):
    """The next PAINT_STATE update (an hhr.paint_update_t) of the model's paint."""
    return encoder.update(model.paint, utime)


def publish_paint(bus, channel: str, status, model: PaintModel, utime: int, encoder):
    """Publish one update; counts it, its size and saturated cells in RIG_STATUS."""
    data = paint_state_msg(model, utime, encoder).encode()
    bus.lc.publish(channel, data)
    status.count("paint_states")
    status.counters["paint_seq"] = encoder.seq
    status.counters["paint_bytes_last"] = len(data)
    status.counters["paint_bytes_max"] = max(status.counters["paint_bytes_max"], len(data))
    status.counters["paint_saturated"] = encoder.saturated


def main(argv=None, bus=None) -> int:
    ap = common.parser("hhr-paint", __doc__.split("\n\n")[0])
    ap.add_argument("--image", default=None, help="write a PNG of the final paint (ch. 7.2.1 colours) at exit")
    ap.add_argument("--summary", action="store_true", help="print the final metrics as one JSON line at exit")
    return process.main("hhr-paint", ap, run, argv, bus)


def run(proc: process.Process, args) -> int:
    cfg, target, bus, status = common.open_process(proc, args)
    from hhr.msgs import joint_state2_t, state2_t, valve_schedule2_t
    from hhr.valve_state2_t import valve_state2_t
    ch = cfg.channels
    truth = cfg.paint.inputs == "truth"
    pose_ch, valve_ch = (ch.truth_pose, ch.truth_valve) if truth else (ch.pose, ch.valve_state)
    out_ch = ch.truth_paint_state if truth else ch.paint_state
    print(f"hhr-paint: painting on {'the TRUTH (scorer)' if truth else 'the estimates'}: {pose_ch}, "
          f"{ch.joint_state}, {valve_ch if truth or cfg.paint.valve_source == 'state' else ch.valve_schedule} "
          f"-> {out_ch}", file=sys.stderr, flush=True)
    if args.image:
        prepare_render()   # the image is written at exit, inside the runner's stop_time_allowed
    model = PaintModel(cfg, target)
    encoder = paint_encoder(model)
    next_pub = [None]

    def on_pose(msg):
        if common.rejected(status, "bad_pose", pose_ch, common.check_state(msg)):
            return
        status.count("poses")
        status.count("paint_steps", model.feed(msg.utime, msg.pos, msg.quat))
        if model.last is not None and (next_pub[0] is None or model.last[0] >= next_pub[0]):
            # stamped with the time painted up to (the planner adds its own predictions after it)
            publish_paint(bus, out_ch, status, model, model.last[0], encoder)
            next_pub[0] = model.last[0] + int(1e6 / cfg.paint.publish_hz)
        status.counters["gaps"] = model.gaps
        status.maybe_publish(msg.utime)

    def on_joint(msg):
        if common.rejected(status, "bad_joint", ch.joint_state, common.check_joint(msg, cfg.robot.joint_index)):
            return
        model.carriage.add(msg.utime, msg.angle[cfg.robot.joint_index])

    def on_valve(msg):
        model.valve.add(msg.utime, 1.0 if msg.open else 0.0)

    def on_schedule(msg):
        if msg.n_on != len(msg.on_utime) or msg.n_off != len(msg.off_utime):
            status.count("bad_schedule")
            return
        model.valve.replace_after(msg.utime)
        events = sorted([(t, 1.0) for t in msg.on_utime] + [(t, 0.0) for t in msg.off_utime])
        for t, v in events:
            if t >= msg.utime:
                model.valve.add(t, v)

    bus.subscribe(pose_ch, state2_t, on_pose)
    bus.subscribe(ch.joint_state, joint_state2_t, on_joint)
    if truth or cfg.paint.valve_source == "state":
        bus.subscribe(valve_ch, valve_state2_t, on_valve)
    else:
        bus.subscribe(ch.valve_schedule, valve_schedule2_t, on_schedule)
    proc.run(bus, status)
    # stopped (the run is over): paint what is still queued first, so the final figures cover the
    # whole run even when a loaded machine left this process behind (bounded: the stop timeout is 10 s)
    import time
    end = time.monotonic() + 5.0
    try:
        while time.monotonic() < end and bus.handle(0):
            pass
    except Exception as e:  # noqa: BLE001 - a bad message at the end is reported, the summary still written
        proc.report_error(e, status)
    model.flush()
    if model.last is not None:
        publish_paint(bus, out_ch, status, model, model.last[0], encoder)
    m = model.metrics()
    if args.summary:
        print(json.dumps({"process": "hhr-paint", "inputs": cfg.paint.inputs, "channel": out_ch,
                          "cells": target.n_cells, "emitted": model.emitted,
                          "missed": model.missed, "paint_updates": encoder.seq + 1, **m}), flush=True)
    if args.image:
        render(target, model.paint, args.image, title=f"{target.name}", metrics=m)
    return 0


if __name__ == "__main__":
    sys.exit(main())
