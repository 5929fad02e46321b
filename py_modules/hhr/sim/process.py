"""hhr-sim: the simulated world on the bus.

Publishes IMU, MOCAP_<BODY>, TRUTH_ROBOT, and for a robot JOINT_STATE,
TRUTH_TIP, TRUTH_VALVE and TRIGGER; listens to JOINT_CMD, GANTRY_CMD,
VALVE_SCHEDULE and EE_TARGET (and LINE_PROGRESS for the user-control
hand, hand.path = "user"). Bus time starts at the config's start_utime and
advances one IMU tick per step; the wall clock only paces it (``--speed K``
runs K times faster than real time when the machine keeps up; ``--speed 0``
runs unpaced, open loop). ``--wait-for logger,viewer`` holds the clock until
those processes have reported on RIG_STATUS (hhr.sim.ready), so they hear the
world from its first message.
"""
from __future__ import annotations

import sys
import time
from typing import TypeVar

from hhr import config as hcfg
from hhr import process
from hhr.sim import ready
from hhr.sim.world import SimConfig, World

D = TypeVar("D", float, None)
SYNC_TICKS = 1   # serve the bus every tick: a command heard a tick late is a tick of lag in the loop


def build_parser():
    p = process.parser("hhr-sim", __doc__, config_help="TOML world config (default: built-in defaults)",
                       set_example='hand.path="sweep"')
    p.add_argument("--speed", type=float, help="sim seconds per wall second (default: $HHR_SIM_SPEED or 1; 0 = unpaced)")
    p.add_argument("--duration", type=float, help="stop after this many sim seconds (default: $HHR_SIM_DURATION or forever)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    ready.add_options(p)
    return p


def _env_float(name: str, default: D) -> float | D:
    import os
    v = os.environ.get(name)
    if v is None or v == "":
        return default
    try:
        return float(v)
    except ValueError:
        raise hcfg.ConfigError(f"${name}={v!r}: expected a number") from None


def main(argv=None, bus=None) -> int:
    return process.main("hhr-sim", build_parser(), run, argv, bus)


def run(proc: process.Process, args) -> int:
    cfg = hcfg.load(SimConfig, args.config, args.set)
    speed = args.speed if args.speed is not None else _env_float("HHR_SIM_SPEED", 1.0)
    duration = args.duration if args.duration is not None else _env_float("HHR_SIM_DURATION", None)
    if speed < 0 or (duration is not None and duration <= 0):
        raise hcfg.ConfigError("--speed must be >= 0 and --duration > 0")
    wait_for = ready.names_from_args(args)
    world = World(cfg)
    from hhr import msgs
    bus = proc.open_bus(args.lcm_url)
    bus.subscribe("JOINT_CMD", msgs.joint_cmd2_t, world.on_joint_cmd)
    bus.subscribe("GANTRY_CMD", msgs.gantry_cmd2_t, world.on_gantry_cmd)
    bus.subscribe("VALVE_SCHEDULE", msgs.valve_schedule2_t, world.on_valve_schedule)
    bus.subscribe("EE_TARGET", msgs.ee_target2_t, world.on_ee_target)
    if world.person is not None:   # the user-control person watches the drawing's progress
        bus.subscribe("LINE_PROGRESS", msgs.line_progress2_t, world.on_line_progress)
    status = proc.status(bus, "sim")
    if wait_for and not _wait_for_rig(proc, bus, status, world, ready.ReadyWait(bus, wait_for, args.wait_timeout)):
        return 0
    n_ticks = None if duration is None else round(duration * cfg.imu.rate_hz)
    started = status.message   # whom the world started without, if the wait timed out
    wall0 = time.monotonic()   # the clock starts now, after the wait
    lag_max = 0.0
    while not proc.stopped and (n_ticks is None or world.tick < n_ticks):
        for channel, m in world.step():
            bus.publish(channel, m)
        if world.tick % SYNC_TICKS == 0:
            if speed > 0:
                due = wall0 + world.t / speed
                ahead = due - time.monotonic()
                if ahead > 0:
                    # wait for the wall clock, serving the bus meanwhile
                    t_end = due
                    while True:
                        left = t_end - time.monotonic()
                        if left <= 0 or not bus.handle(left):
                            break
                else:
                    lag_max = max(lag_max, -ahead)
            bus.drain(0)
            for k, v in world.counters.items():
                status.counters[k] = v
            wall = time.monotonic() - wall0
            status.counters["speed_x1000"] = int(1000 * world.t / wall) if wall > 0 else 0
            status.message = f"sim t={world.t:.1f}s" + (f"; {started}" if started else "")
            if status.maybe_publish(world.utime) and not args.quiet and sys.stderr.isatty():
                print(f"\rhhr-sim: t={world.t:7.1f} s  x{world.t / wall:5.2f} real time", end="", file=sys.stderr)
    wall = time.monotonic() - wall0
    status.message = f"done at sim t={world.t:.3f}s" + (f"; {started}" if started else "")
    status.publish(world.utime)
    if not args.quiet:
        print(f"\nhhr-sim: {world.t:.2f} s simulated in {wall:.2f} s wall "
              f"(x{world.t / wall if wall else 0:.2f}); {world.counters}", file=sys.stderr)
    return 0


def _wait_for_rig(proc: process.Process, bus, status, world: World, wait: ready.ReadyWait) -> bool:
    """Serve the bus until ``wait`` is over, reporting (wall clock: bus time has not begun) once a
    second that the world waits; False if stopped meanwhile. Leaves ``status.message`` as whom it
    started without ("" if nobody) and the counters ``wait_timeout`` (processes it gave up on),
    ``wait_failed`` (processes that failed before they reported), ``wait_not_run`` (commands procman's
    sheriff does not run) and ``wait_ms`` (how long it waited)."""
    next_report = 0.0
    while not proc.stopped and not wait.poll():
        if time.monotonic() >= next_report:
            next_report = time.monotonic() + 1.0
            status.message = wait.message()
            status.counters["wait_ms"] = int(1000 * (time.monotonic() - wait.t0))
            status.publish(world.utime)
        bus.handle(0.1)
    status.counters["wait_timeout"] = len(wait.timed_out)
    status.counters["wait_failed"] = len(wait.failed)
    status.counters["wait_not_run"] = len(wait.not_run)
    status.counters["wait_ms"] = int(1000 * wait.waited_s)
    status.message = wait.message()
    return not proc.stopped


if __name__ == "__main__":
    sys.exit(main())
