"""``make demo``: run a simulated rig with a live progress bar, then summarise
what it did from the rig's own log.

* ``drawing`` (the main job): the simulated expert draws "Atropa Belladonna"
  with the robot in control of the tactical plan; the run ends when the last
  line is drawn; prints finish time vs the lower bound, the pen tip's accuracy,
  the time at the workspace limit and the ESKF's error, and writes
  ``drawing.png`` and ``report.json`` to the run folder.
* ``spray``: the single-axis spray robot on a plate, once per assistance mode
  (manual, semi, auto); prints coverage, MSE per cell inside the target's
  bounding box and over-spray, and writes the ch. 7.2.1 images.
* ``sim-world``: the foundation's smoke rig, 20 s of sim time.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path

from hhr import REPO_ROOT


@dataclasses.dataclass(frozen=True)
class DemoRig:
    config: str          # procman config
    script: str          # its start script
    until: str           # the command whose exit ends the run
    sim_seconds: float   # the simulator's duration (a cap when the run ends on its own)
    speed: float         # sim seconds per wall second
    progress: str        # "sim" (sim time) or "lines" (drawing progress)
    devices: str = ""    # a hardware rig against simulated devices: hhr-sim-hw's devices config


RIGS = {
    "spray": DemoRig("procman/spray-sim.procman", "start", "sim", 20.0, 1.0, "modes"),
    "drawing": DemoRig("procman/drawing-sim.procman", "start", "planner", 600.0, 2.0, "lines"),
    "sim-world": DemoRig("procman/sim-world.procman", "start", "sim", 20.0, 2.0, "sim"),
    # the hardware rig, unchanged, against the simulated devices at the wire; real time (host clock)
    "spray-hw-sim": DemoRig("procman/spray-hw.procman", "start-sim", "world", 20.0, 1.0, "modes",
                            devices="config/sim/spray-devices.toml"),
    "drawing-hw-sim": DemoRig("procman/drawing-hw.procman", "start-sim", "planner", 600.0, 1.0, "lines",
                              devices="config/sim/drawing-devices.toml"),
}


RIG_RT_PRIORITY = 5  # SCHED_FIFO of a hardware rig's processes against simulated devices (below the world's)


def realtime_rig(spec: DemoRig, out=sys.stderr):
    """A hardware rig's host processes run as on a dedicated host: this process (and so every
    command the runner starts) becomes SCHED_FIFO at a low priority, over this machine's other
    users' load; the simulated world and its boards run above it (hhr-sim-hw realtime_priority).
    Without the right to it the rig runs at normal priority and says so."""
    if not spec.devices:
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RIG_RT_PRIORITY))
    except (PermissionError, OSError) as e:
        print(f"demo: the rig runs at normal priority ({e}); on a loaded machine its bridges fall behind",
              file=out)


def simulated_devices(spec: DemoRig, run_dir, env: dict) -> dict:
    """For a hardware rig against simulated devices: the overlay that points its bridges at
    them, written into the run folder, named in the environment every process gets."""
    if not spec.devices:
        return env
    from hhr.config import OVERLAY_ENV
    from hhr.sim.devices import load_devices, write_overlay
    out = run_dir / "devices"
    write_overlay(load_devices(spec.devices), out)
    return dict(env, **{OVERLAY_ENV: str(out)})
DRAWING_CONFIG = "config/drawing.toml"


SPRAY_MODES = ("manual", "semi", "auto")
SPRAY_SECONDS = 20.0
SPRAY_PASS_S = 0.5 / 0.15          # config/sim/spray.toml: a 0.5 m sweep at 0.15 m/s


def manual_trigger(seconds: float) -> str:
    """The manual user's trigger: held while the nozzle passes over the plate
    (|y| < 0.15 m of a +-0.25 m sweep), as a hhr-sim --set value."""
    spans, k = [], 0
    while k * SPRAY_PASS_S < seconds:
        t = k * SPRAY_PASS_S
        spans.append(f"[{t + 0.1 / 0.15:.3f},{t + 0.4 / 0.15:.3f}]")
        k += 1
    return "[" + ",".join(spans) + "]"


def viewer_url(run_dir) -> str | None:
    """The page's URL once the rig's viewer says it is serving (its viewer.stdout)."""
    p = run_dir / "viewer.stdout"
    for line in p.read_text().splitlines() if p.exists() else []:
        if "serving http" in line:
            return line.split("serving ", 1)[1].split(" ")[0]
    return None


def paint_summary(path):
    """The JSON summary line hhr-paint --summary printed, or None."""
    import json
    for line in reversed(path.read_text().splitlines() if path.exists() else []):
        if line.startswith("{"):
            return json.loads(line)
    return None


def run_spray_demo(sim_seconds: float | None = None, speed: float | None = None, out=sys.stderr,
                   rig: str = "spray", modes=SPRAY_MODES) -> int:
    import json
    import shutil

    from hhr.rig import Runner, load, new_run_dir
    spec = RIGS[rig]
    sim_seconds = sim_seconds or SPRAY_SECONDS
    speed = speed if speed is not None else 1.0
    config = load(REPO_ROOT / spec.config)
    top = new_run_dir(rig)
    hw = bool(spec.devices)
    realtime_rig(spec, out)
    how = "through the hardware rig against simulated devices (real time)" if hw else f"(x{speed:g})"
    print(f"demo: {rig}: the simulated person sweeps the single-axis robot past a plate for "
          f"{sim_seconds:g} s in each mode {how}; run folder {top}", file=out)
    results, rc = {}, 0
    for mode in modes:
        run_dir = top / mode
        run_dir.mkdir()
        env = dict(os.environ, HHR_SIM_DURATION=str(sim_seconds), HHR_SIM_SPEED=str(speed),
                   HHR_SPRAY_MODE=mode)
        env = simulated_devices(spec, run_dir, env)
        if mode == "manual" and hw:
            # the manual user's trigger, as an overlay of the world's config (the rig's lines stay as they are)
            from hhr.config import OVERLAY_ENV
            f = Path(env[OVERLAY_ENV]) / "config/sim/spray.toml"
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_text(f"[robot]\ntrigger = {manual_trigger(sim_seconds)}\n")
        elif mode == "manual":
            env["HHR_SIM_ARGS"] = f"--set robot.trigger={manual_trigger(sim_seconds)}"
        lines: list[str] = []
        t0 = time.monotonic()
        print(f"  {mode:<6} running ...", end="", file=out, flush=True)
        said = []

        def tell_viewer(_r, run_dir=run_dir, said=said):
            url = None if said else viewer_url(run_dir)
            if url:
                print(f" watch it live: {url} ...", end="", file=out, flush=True)
                said.append(url)
        r = Runner(config, run_dir, env=env, echo=lines.append, rig=rig).run(
            script=spec.script, until_exit=spec.until, tick_s=0.05, on_tick=tell_viewer)
        # the score: the paint model on the truth (spray-sim: the rig's own; hardware rigs: the scorer's)
        summary = paint_summary(run_dir / ("paint-truth.stdout" if hw else "paint.stdout"))
        if hw and summary is not None:
            est = paint_summary(run_dir / "paint.stdout")  # what the rig itself believed it painted
            summary["estimated_mse"] = est["mse"] if est else None
        print(f" {time.monotonic() - t0:.0f} s", file=out)
        if r != 0 or summary is None:
            print(f"  {mode}: the rig failed; see {run_dir}/*.stderr", file=out)
            rc = 1
            continue
        results[mode] = summary
        if (run_dir / "paint.png").exists():
            shutil.copy(run_dir / "paint.png", top / f"{mode}.png")
    print(f"\n{'mode':<8} {'coverage':>9} {'MSE/cell':>9} {'over-spray':>11} {'paint emitted':>14}", file=out)
    for mode, s in results.items():
        print(f"{mode:<8} {100 * s['coverage']:>8.1f}% {s['mse']:>9.4f} {100 * s['overspray']:>10.1f}% "
              f"{s['emitted']:>14.5f}", file=out)
    print(f"\nimages (blue: needs paint, green: done, red: overdosed; white->red outside the target): "
          f"{', '.join(str(top / f'{m}.png') for m in results)}", file=out)
    (top / "report.json").write_text(json.dumps(results, indent=1))
    return rc


def run_demo(rig: str, sim_seconds: float | None = None, speed: float | None = None, out=sys.stderr) -> int:
    from tqdm import tqdm

    if RIGS[rig].progress == "modes":
        return run_spray_demo(sim_seconds, speed, out, rig=rig)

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
    env = simulated_devices(spec, run_dir, env)
    realtime_rig(spec, out)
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
        how = (" through the hardware rig against simulated devices (real time)" if spec.devices
               else f", x{speed:g}")
        print(f"demo: {rig}: the simulated expert draws {task.name or dcfg.task.phrase!r} "
              f"({total} lines, lower bound {lower:.1f} s), robot control{how}; run folder {run_dir}",
              file=out)
    else:
        total, unit = sim_seconds, "sim s"
        print(f"demo: {rig} for {sim_seconds:g} s of sim time at x{speed:g}; run folder {run_dir}", file=out)
    bar = tqdm(total=total, unit=unit, file=out, mininterval=0.2 if tty else 10.0,
               bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} " + unit + " [{elapsed}]{postfix}")
    wall0 = time.monotonic()
    viewer_said = [False]

    def tick(_r):
        bus.drain(0)
        if not viewer_said[0] and (run_dir / "viewer.stdout").exists():
            for line in (run_dir / "viewer.stdout").read_text().splitlines():
                if "serving http" in line:
                    bar.write(f"demo: watch it in a browser: {line.split('serving ', 1)[1].split(' ')[0]}", file=out)
                    viewer_said[0] = True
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
