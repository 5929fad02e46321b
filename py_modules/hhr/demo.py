"""``make demo``: run a simulated rig with a live progress bar, then summarise
what it did from the rig's own log.

* ``drawing`` (the main job): the simulated expert draws "Atropa Belladonna"
  with the robot in control of the tactical plan; the run ends when the last
  line is drawn; prints finish time vs the lower bound, the pen tip's accuracy
  (scored on TRUTH_TIP), the time at the workspace limit and the ESKF's error, and writes
  ``drawing.png`` and ``report.json`` to the run folder.
* ``spray``: the single-axis spray robot on a plate, once per assistance mode
  (manual, semi, auto); prints coverage, MSE per cell inside the target's
  bounding box and over-spray as scored on the truth (the scorer hhr-paint,
  TRUTH_PAINT_STATE), what the planner's paint model on its estimates believed,
  and beside semi and auto the ORACLE run of the same seed (the planner on the
  true paint); writes the ch. 7.2.1 images.

Every figure is honest (no TRUTH_* in any loop: the drawing planner's tip is
the FK of the robot's joints on the estimated pose, the spray planner's paint
model runs on STATE_ROBOT and VALVE_STATE); the oracle figures are printed
beside them, labelled. ``hhr demo drawing --oracle`` measures the drawing
oracle right after the honest run; without it the newest oracle run of the
same config (a digest of the configs it depends on) is shown, or how to get one.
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
    world: str = ""      # spray rigs: the demo's world (given to the `until` command as its later --config);
                         # "" the rig's own
    aim_radius_m: float = 0.005   # spray rigs: the manual person aims within this of a cell that needs paint
    what: str = "the single-axis robot over a plate in rows"


RIGS = {
    "spray": DemoRig("procman/spray-sim.procman", "start", "sim", 45.0, 1.0, "modes",
                     world="config/sim/spray-plate.toml"),
    "drawing": DemoRig("procman/drawing-sim.procman", "start", "planner", 600.0, 2.0, "lines"),
    "sim-world": DemoRig("procman/sim-world.procman", "start", "sim", 20.0, 2.0, "sim"),
    # the hardware rig, unchanged, against the simulated devices at the wire; real time (host clock)
    "spray-hw-sim": DemoRig("procman/spray-hw.procman", "start-sim", "world", 45.0, 1.0, "modes",
                            devices="config/sim/spray-devices.toml", world="config/sim/spray-plate.toml"),
    "inkjet-hw-sim": DemoRig("procman/inkjet-hw.procman", "start-sim", "world", 30.0, 1.0, "modes",
                             devices="config/sim/inkjet-devices.toml", aim_radius_m=0.0005, what="the inkjet robot across a card"),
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
SPRAY_PASS_S = 0.5 / 0.15          # config/sim/spray.toml: a 0.5 m sweep at 0.15 m/s


def _options(config, command: str) -> tuple[str | None, list[str]]:
    """A rig command's --config and --set values, as its exec line gives them."""
    import shlex
    words = shlex.split(next(c.exec for c in config.commands if c.id == command))
    path = words[words.index("--config") + 1] if "--config" in words else None
    return path, [words[i + 1] for i, w in enumerate(words[:-1]) if w == "--set"]


def demo_world(spec: DemoRig, config) -> str:
    """The world config a spray rig's demo runs: the spec's, else the one its `until` command names."""
    world = spec.world or _options(config, spec.until)[0]
    if world is None:
        raise ValueError(f"{config.path}: command {spec.until!r} has no --config naming its world, "
                         "and the demo names none")
    return world


def rig_target(config):
    """The target the rig's scorer (paint-truth) paints, from its own command line."""
    from hhr.spray import config as spray_config
    from hhr.spray.common import world_target
    path, sets = _options(config, "paint-truth")
    return world_target(spray_config.load(REPO_ROOT / path, sets))


def demo_manual_trigger(seconds: float, world: str, target, radius_m: float = 0.005) -> str:
    """The manual person's trigger along the demo world's path (hand.waypoints), as the spray
    study's simulated person presses it (hhr.studies.spray_person: while the aim is within
    radius_m of the target's pattern, 0.12 s late with 0.08 s spread, on the first three passes
    of a row; seeded by the world's seed), as a TOML value of robot.trigger."""
    import json

    import numpy as np

    from hhr import config as hcfg
    from hhr.sim.world import SimConfig
    from hhr.studies import spray_person
    w = hcfg.load(SimConfig, REPO_ROOT / world, [])
    presses = spray_person.manual_trigger(w.hand.waypoints, target, seconds, np.random.default_rng([w.seed, 7]),
                                          radius_m=radius_m)
    if not presses:
        raise ValueError(f"{world}: the manual person's aim never crosses {target.name}'s pattern")
    return json.dumps(presses, separators=(",", ":"))


def manual_trigger(seconds: float) -> str:
    """The rigs' own world's crude manual user (config/sim/spray.toml, one line across the plate):
    the trigger held while the nozzle passes over the plate (|y| < 0.15 m of a +-0.25 m sweep),
    as a hhr-sim --set value. Not the demo's (demo_manual_trigger)."""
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


def _summary(path):
    """The last JSON line a process printed (hhr-paint --summary), or None."""
    import json
    out = None
    for line in path.read_text().splitlines() if path.exists() else []:
        if line.startswith("{"):
            out = json.loads(line)
    return out


def _spray_run(config, run_dir, mode, sim_seconds, speed, oracle, out, spec):
    """One run of a spray rig (spray-sim, or spray-hw against simulated devices); its result
    scored on the truth (the paint model on TRUTH_*, paint-truth), or None if the rig failed."""
    from hhr.rig import Runner, with_args
    from hhr.truth import label, readers_in_log
    run_dir.mkdir()
    env = dict(os.environ, HHR_SIM_DURATION=str(sim_seconds), HHR_SIM_SPEED=str(speed), HHR_SPRAY_MODE=mode)
    env = simulated_devices(spec, run_dir, env)
    # options appended to this run's commands (docs/rigs.md, "How a config passes options"):
    # the demo's world (spray: a raster over the plate) as the world's later --config
    world = demo_world(spec, config)
    args = {spec.until: f"--config {world}"} if spec.world else {}
    if mode == "manual":
        try:
            trigger = demo_manual_trigger(sim_seconds, world, rig_target(config), spec.aim_radius_m)
        except ValueError as e:   # e.g. a run too short for the person to reach the pattern
            print(f"  {mode}: no manual run: {e} in {sim_seconds:g} s", file=out)
            return None
        if spec.devices:
            # the manual person's trigger, as an overlay of that world's config in this run's own
            # overlay folder (the devices'), so the rig's lines stay as they are
            from hhr.config import OVERLAY_ENV
            f = Path(env[OVERLAY_ENV]) / world
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_text(f"[robot]\ntrigger = {trigger}\n")
        else:
            args[spec.until] = f"{args.get(spec.until, '')} --set robot.trigger={trigger}".strip()
    if oracle:
        # the planner adopts the scorer's paint (the truth) instead of the model on its estimates
        args["planner"] = "--set process.paint_source=truth"
    config = with_args(config, args)
    lines: list[str] = []
    t0 = time.monotonic()
    name = f"{mode} (oracle)" if oracle else mode
    print(f"  {name:<15} running ...", end="", file=out, flush=True)
    said = []

    def tell_viewer(_r, run_dir=run_dir, said=said):
        url = None if said else viewer_url(run_dir)
        if url:
            print(f" watch it live: {url} ...", end="", file=out, flush=True)
            said.append(url)
    runner = Runner(config, run_dir, env=env, echo=lines.append)
    r = runner.run(script=spec.script, until_exit=spec.until, tick_s=0.05, on_tick=tell_viewer)
    print(f" {time.monotonic() - t0:.0f} s", file=out)
    if runner.stop_signal is not None:   # Ctrl-C: the rig is stopped; so is the demo (no next mode)
        print(f"  {name}: interrupted (signal {runner.stop_signal}); not scored", file=out)
        raise KeyboardInterrupt
    scored = _summary(run_dir / "paint-truth.stdout")
    model = _summary(run_dir / "paint.stdout")
    if r != 0 or scored is None:
        print(f"  {name}: the rig failed; see {run_dir}/*.stderr", file=out)
        return None
    log = run_dir / "bus.lcmlog"
    scored["run"] = label(readers_in_log(log)) if log.exists() else "unknown (no log)"
    scored["model_mse"] = model["mse"] if model else None   # what the planner's paint model believed
    return scored


def run_spray_demo(sim_seconds: float | None = None, speed: float | None = None, out=sys.stderr,
                   oracle: bool = True, rig: str = "spray", modes=SPRAY_MODES) -> int:
    """Each mode scored on the truth (the scorer hhr-paint, TRUTH_PAINT_STATE); beside it the
    ORACLE run of the same seed, whose planner plans on the true paint (semi and auto: the
    manual mode plans nothing, so its oracle would be the same run)."""
    import json
    import shutil

    from hhr.rig import load, new_run_dir
    spec = RIGS[rig]
    sim_seconds = sim_seconds or spec.sim_seconds
    speed = speed if speed is not None else 1.0
    config = load(REPO_ROOT / spec.config)
    top = new_run_dir(rig)
    realtime_rig(spec, out)
    how = "through the hardware rig against simulated devices (real time)" if spec.devices else f"(x{speed:g})"
    print(f"demo: {rig}: the simulated person sweeps {spec.what} for "
          f"{sim_seconds:g} s in each mode {how}; the planner plans on the paint model of its "
          f"estimates (STATE_ROBOT, VALVE_STATE){'; beside it the oracle, planning on the true paint' if oracle else ''}"
          f"; run folder {top}", file=out)
    results, oracles, rc = {}, {}, 0
    try:
        for mode in modes:
            res = _spray_run(config, top / mode, mode, sim_seconds, speed, False, out, spec)
            if res is None:
                rc = 1
                continue
            results[mode] = res
            if (top / mode / "paint-truth.png").exists():
                shutil.copy(top / mode / "paint-truth.png", top / f"{mode}.png")
            if oracle and mode != "manual":
                o = _spray_run(config, top / f"{mode}-oracle", mode, sim_seconds, speed, True, out, spec)
                if o is None:
                    rc = 1
                else:
                    oracles[mode] = o
    except KeyboardInterrupt:
        # the modes scored so far, for whoever reads the run folder (make bench-hil prints them)
        (top / "report.json").write_text(json.dumps({"honest": results, "oracle": oracles, "interrupted": True},
                                                    indent=1))
        print(f"demo: interrupted; the modes done so far: {', '.join(results) or 'none'} ({top / 'report.json'})",
              file=out)
        raise
    print("\nscored on the truth (the paint as it landed: hhr-paint on TRUTH_ROBOT, TRUTH_VALVE)", file=out)
    print(f"{'mode':<8} {'coverage':>9} {'MSE/cell':>9} {'x manual':>9} {'over-spray':>11} {'emitted':>9} "
          f"{'model MSE':>10} | {'ORACLE MSE':>10} {'x manual':>9}  run", file=out)
    man = results.get("manual", {}).get("mse")
    for mode, s in results.items():
        o = oracles.get(mode)
        rel = f"{s['mse'] / man:.2f}" if man else "-"
        orel = f"{o['mse'] / man:.2f}" if (o and man) else "-"
        omse = f"{o['mse']:.4f}" if o else ("same run" if mode == "manual" and oracle else "-")
        mm = f"{s['model_mse']:.4f}" if s.get("model_mse") is not None else "-"
        print(f"{mode:<8} {100 * s['coverage']:>8.1f}% {s['mse']:>9.4f} {rel:>9} {100 * s['overspray']:>10.1f}% "
              f"{s['emitted']:>9.5f} {mm:>10} | {omse:>10} {orel:>9}  {s['run']}"
              + (f" / {o['run']}" if o else ""), file=out)
    print("model MSE: what the planner's paint model (on the estimates) believed; target: semi and auto "
          "MSE <= 0.6 x manual", file=out)
    print(f"\nimages (blue: needs paint, green: done, red: overdosed; white->red outside the target): "
          f"{', '.join(str(top / f'{m}.png') for m in results)}", file=out)
    (top / "report.json").write_text(json.dumps({"honest": results, "oracle": oracles}, indent=1))
    return rc


ORACLE_DRAWING_ARGS = "--set reach.tip_source=truth"   # the planner steps on the simulator's TRUTH_TIP


def replay_hint(log) -> str:
    """The replay command for a log, as it works from the repository root (the ./hhr launcher)."""
    import shlex
    from pathlib import Path
    try:
        rel = Path(log).resolve().relative_to(REPO_ROOT)
    except ValueError:
        rel = Path(log)
    return (f"inspect: ./hhr log info {shlex.quote(str(rel))}\n"
            f"replay:  ./hhr rig run procman/replay.procman --script start --until-exit player "
            f"--args player={shlex.quote(str(rel))}")


def _drawing_digest() -> str:
    """What a drawing run's figures depend on (the planner's, the world's and the robot's
    config): an oracle report is shown beside an honest run only when this matches."""
    import hashlib
    h = hashlib.sha256()
    for f in (DRAWING_CONFIG, "config/sim/drawing.toml", "config/robots/five_axis.toml", "config/eskf.toml"):
        h.update((REPO_ROOT / f).read_bytes())
    return h.hexdigest()[:16]


def _latest_oracle_report(digest: str):
    """(report dict, its folder) of the newest oracle drawing run of this config, or None."""
    import json
    root = Path(os.environ.get("HHR_LOG_ROOT", REPO_ROOT / "logs"))
    best = None
    for rep in sorted(root.glob("drawing-*/report.json")):
        try:
            d = json.loads(rep.read_text())
        except (OSError, ValueError):
            continue
        if d.get("config_digest") == digest and str(d.get("run", "")).startswith("ORACLE") \
                and d.get("n_completed") == d.get("n_lines"):
            best = (d, rep.parent)
    return best


def format_side_by_side(honest: dict, oracle: dict | None, oracle_dir=None) -> str:
    """The honest figures with the oracle ones beside them, and the thesis's targets."""
    def f(d, k, fmt):
        v = d.get(k) if d else None
        return "-" if v is None else format(v, fmt)
    rows = [("finish / lower bound", "ratio", ".3f", "<= 1.15"),
            ("pen tip mean (mm)", "tip_err_mean_mm", ".2f", "<= 0.5"),
            ("pen tip worst (mm)", "tip_err_max_mm", ".2f", "<= 6"),
            ("finish time (s)", "finish_s", ".1f", ""),
            ("lines done", "n_completed", "d", "")]
    out = [f"{'':<22} {'honest':>10} {'ORACLE':>10}   target (thesis)"]
    for name, k, fmt, tgt in rows:
        out.append(f"{name:<22} {f(honest, k, fmt):>10} {f(oracle, k, fmt):>10}   {tgt}")
    out.append(f"honest: {honest.get('run')}")
    if oracle:
        out.append(f"ORACLE: the planner steps on the simulator's TRUTH_TIP ({ORACLE_DRAWING_ARGS}), "
                   f"same seed and config; measured in {oracle_dir}")
    else:
        out.append("ORACLE: not measured for this config yet: `hhr demo drawing --oracle` runs it after the "
                   "honest run (as long again)")
    return "\n".join(out)


def run_demo(rig: str, sim_seconds: float | None = None, speed: float | None = None, out=sys.stderr,
             oracle: bool = False, spray_oracle: bool = True) -> int:
    """The rig's demo. drawing: the honest run (the planner's tip from the robot's own joints
    and the estimated pose), the newest oracle figures of the same config beside it; with
    ``oracle`` the oracle run is measured now too. spray: honest and oracle per mode."""
    if RIGS[rig].progress == "modes":
        # a hardware rig against simulated devices: its oracle is the simulated rig (make bench-hil)
        return run_spray_demo(sim_seconds, speed, out, oracle=spray_oracle and not RIGS[rig].devices, rig=rig)
    rc, result, run_dir = _run_rig_demo(rig, sim_seconds, speed, out)
    if result is None or rig != "drawing":
        return rc
    import json
    digest = _drawing_digest()
    rep = json.loads((run_dir / "report.json").read_text())
    rep["config_digest"] = digest
    (run_dir / "report.json").write_text(json.dumps(rep, indent=1))
    found = None
    if oracle:
        print("\ndemo: the same seed again with the ORACLE tip (the simulator's TRUTH_TIP) for comparison", file=out)
        orc, oresult, odir = _run_rig_demo(rig, sim_seconds, speed, out, {"planner": ORACLE_DRAWING_ARGS})
        rc = rc or orc
        if oresult is not None:
            orep = json.loads((odir / "report.json").read_text())
            orep["config_digest"] = digest
            (odir / "report.json").write_text(json.dumps(orep, indent=1))
            found = (orep, odir)
    else:
        found = _latest_oracle_report(digest)
    print("\n" + format_side_by_side(rep, found[0] if found else None, found[1] if found else None), file=out)
    return rc


def _run_rig_demo(rig: str, sim_seconds, speed, out, extra_args: dict | None = None):
    """(rc, DrawingResult or None, run folder) of one run of a rig with a progress bar."""
    from tqdm import tqdm

    from hhr import msgs
    from hhr.bus import Bus
    from hhr.busstats import format_table, from_log
    from hhr.rig import Runner, load, new_run_dir, with_args

    spec = RIGS[rig]
    sim_seconds = sim_seconds or spec.sim_seconds
    speed = speed if speed is not None else spec.speed
    # extra_args: options appended to this run's commands (docs/rigs.md, "How a config passes options")
    config = with_args(load(REPO_ROOT / spec.config), extra_args or {})
    run_dir = new_run_dir(rig)
    env = dict(os.environ, HHR_SIM_DURATION=str(sim_seconds), HHR_SIM_SPEED=str(speed))
    env = simulated_devices(spec, run_dir, env)
    realtime_rig(spec, out)
    bus = Bus(name="hhr demo")
    lines: list[str] = []
    runner = Runner(config, run_dir, env=env, bus=bus, echo=lines.append)  # rig: the config's name
    t0_us, sim_t, done = [None], [0.0], [0, 0]

    def on_clock(m):
        # progress in sim time from the estimate's stamps (the demo reads no TRUTH_*)
        if t0_us[0] is None:
            t0_us[0] = m.utime
        sim_t[0] = (m.utime - t0_us[0]) * 1e-6

    def on_progress(m):
        done[0], done[1] = max(done[0], m.n_completed), m.n_lines

    bus.subscribe("STATE_ROBOT", msgs.state2_t, on_clock)
    bus.subscribe("LINE_PROGRESS", msgs.line_progress2_t, on_progress)
    tty = getattr(out, "isatty", lambda: False)()
    lower = None
    if spec.progress == "lines":
        from hhr.drawing.config import load_config
        overrides = [a for a in (extra_args or {}).get("planner", "").split() if a != "--set"]
        dcfg = load_config(REPO_ROOT / DRAWING_CONFIG, overrides)
        task = dcfg.build_task(REPO_ROOT)
        lower = task.lower_bound_s(dcfg.planner.draw_speed_mps)
        total, unit = len(task.lines), "lines"
        tip = ("ORACLE: the simulator's TRUTH_TIP" if dcfg.reach.tip_source == "truth" else
               "FK of the robot's joints on the estimated pose" if dcfg.reach.tip_source == "model" else
               dcfg.reach.tip_source)
        how = (" through the hardware rig against simulated devices (real time)" if spec.devices
               else f", x{speed:g}")
        print(f"demo: {rig}: the simulated expert draws {task.name or dcfg.task.phrase!r} "
              f"({total} lines, lower bound {lower:.1f} s), robot control, pen tip: {tip}{how}; "
              f"run folder {run_dir}", file=out)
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
        return 1, None, run_dir
    print("\n" + format_table(from_log(log).summary()), file=out)
    result = None
    if spec.progress == "lines":
        from hhr.reports.drawing import analyse, format_summary, write_report
        result = analyse(log, REPO_ROOT / DRAWING_CONFIG)
        png = write_report(result, REPO_ROOT / DRAWING_CONFIG, run_dir)
        print("\n" + format_summary(result), file=out)
        print(f"picture: {png}\nreport:  {run_dir / 'report.json'}", file=out)
        if result.n_completed < result.n_lines:
            print(f"demo: only {result.n_completed} of {result.n_lines} lines were drawn", file=out)
            rc = rc or 1
    print(f"\nlog: {log}\n{replay_hint(log)}", file=out)
    if runner.stop_signal is not None:   # Ctrl-C: what the log has is printed; nothing runs after it
        print(f"demo: interrupted (signal {runner.stop_signal})", file=out)
        raise KeyboardInterrupt
    return rc, result, run_dir
