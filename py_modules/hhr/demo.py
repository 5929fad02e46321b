"""``make demo``: run a simulated rig with a live progress bar, then summarise
what it did from the rig's own log.

* ``drawing`` (the main job): the simulated expert draws "Atropa Belladonna"
  with the robot in control of the tactical plan; the run ends when the last
  line is drawn; prints finish time vs the lower bound, the pen tip's accuracy,
  the time at the workspace limit and the ESKF's error, and writes
  ``drawing.png`` and ``report.json`` to the run folder.
* ``sim-world``: the foundation's smoke rig, 20 s of sim time.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import time

from hhr import REPO_ROOT


@dataclasses.dataclass(frozen=True)
class DemoRig:
    config: str          # procman config
    script: str          # its start script
    until: str           # the command whose exit ends the run
    sim_seconds: float   # the simulator's duration (a cap when the run ends on its own)
    speed: float         # sim seconds per wall second
    progress: str        # "sim" (sim time) or "lines" (drawing progress)


RIGS = {
    "drawing": DemoRig("procman/drawing-sim.procman", "start", "planner", 600.0, 2.0, "lines"),
    "sim-world": DemoRig("procman/sim-world.procman", "start", "sim", 20.0, 2.0, "sim"),
}
DRAWING_CONFIG = "config/drawing.toml"


def run_demo(rig: str, sim_seconds: float | None = None, speed: float | None = None, out=sys.stderr) -> int:
    from tqdm import tqdm

    from hhr import msgs
    from hhr.bus import Bus
    from hhr.busstats import format_table, from_log
    from hhr.rig import Runner, load, new_run_dir

    spec = RIGS[rig]
    sim_seconds = sim_seconds or spec.sim_seconds
    speed = speed if speed is not None else spec.speed
    config = load(REPO_ROOT / spec.config)
    run_dir = new_run_dir(rig)
    env = dict(os.environ, HHR_SIM_DURATION=str(sim_seconds), HHR_SIM_SPEED=str(speed))
    bus = Bus(name="hhr demo")
    lines: list[str] = []
    runner = Runner(config, run_dir, env=env, bus=bus, echo=lines.append, rig=rig)
    t0_us, sim_t, done = [None], [0.0], [0, 0]

    def on_truth(m):
        if t0_us[0] is None:
            t0_us[0] = m.utime
        sim_t[0] = (m.utime - t0_us[0]) * 1e-6

    def on_progress(m):
        done[0], done[1] = max(done[0], m.n_completed), m.n_lines

    bus.subscribe("TRUTH_ROBOT", msgs.state_t, on_truth)
    bus.subscribe("LINE_PROGRESS", msgs.line_progress_t, on_progress)
    tty = getattr(out, "isatty", lambda: False)()
    lower = None
    if spec.progress == "lines":
        from hhr.drawing.process import load_config
        dcfg = load_config(REPO_ROOT / DRAWING_CONFIG)
        task = dcfg.build_task(REPO_ROOT)
        lower = task.lower_bound_s(dcfg.planner.draw_speed_mps)
        total, unit = len(task.lines), "lines"
        print(f"demo: {rig}: the simulated expert draws {task.name or dcfg.task.phrase!r} "
              f"({total} lines, lower bound {lower:.1f} s), robot control, x{speed:g}; run folder {run_dir}",
              file=out)
    else:
        total, unit = sim_seconds, "sim s"
        print(f"demo: {rig} for {sim_seconds:g} s of sim time at x{speed:g}; run folder {run_dir}", file=out)
    bar = tqdm(total=total, unit=unit, file=out, mininterval=0.2 if tty else 10.0,
               bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} " + unit + " [{elapsed}]{postfix}")
    wall0 = time.monotonic()

    def tick(_r):
        bus.drain(0)
        bar.n = done[0] if spec.progress == "lines" else min(sim_t[0], sim_seconds)
        wall = time.monotonic() - wall0
        post = f"sim {sim_t[0]:.1f} s"
        if lower:
            post += f" / bound {lower:.0f} s"
        if wall > 0:
            post += f", x{sim_t[0] / wall:.2f} real time"
        bar.set_postfix_str(post, refresh=False)
        bar.refresh() if tty else bar.update(0)

    rc = runner.run(script=spec.script, until_exit=spec.until, on_tick=tick, tick_s=0.05)
    bar.n = done[0] if spec.progress == "lines" else min(sim_t[0], sim_seconds)
    bar.close()
    for line in lines:
        if "FAILED" in line or "exited with" in line and "code 0" not in line:
            print(line, file=out)
    log = run_dir / "bus.lcmlog"
    if not log.exists():
        print(f"demo: no log was written ({log}); see {run_dir}/*.stderr", file=out)
        return 1
    print("\n" + format_table(from_log(log).summary()), file=out)
    if spec.progress == "lines":
        from hhr.reports.drawing import analyse, format_summary, write_report
        result = analyse(log, REPO_ROOT / DRAWING_CONFIG)
        png = write_report(result, REPO_ROOT / DRAWING_CONFIG, run_dir)
        print("\n" + format_summary(result), file=out)
        print(f"picture: {png}\nreport:  {run_dir / 'report.json'}", file=out)
        if result.n_completed < result.n_lines:
            print(f"demo: only {result.n_completed} of {result.n_lines} lines were drawn", file=out)
            rc = rc or 1
    print(f"\nlog: {log}\nreplay: HHR_LOG={log} hhr rig run procman/replay.procman --script start --until-exit player",
          file=out)
    return rc
