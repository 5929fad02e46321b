"""``make demo``: run a simulated rig for a stretch of sim time with a live
progress bar, then summarise the bus from the rig's own log."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from hhr import REPO_ROOT

RIGS = {
    # rig -> (procman config, script, the command whose exit ends the run, default sim seconds, speed)
    "sim-world": ("procman/sim-world.procman", "start", "sim", 20.0, 2.0),
}


def run_demo(rig: str, sim_seconds: float | None = None, speed: float | None = None,
             out=sys.stderr) -> int:
    from tqdm import tqdm

    from hhr import msgs
    from hhr.bus import Bus
    from hhr.busstats import format_table, from_log
    from hhr.rig import Runner, load, new_run_dir

    config_path, script, until, default_s, default_speed = RIGS[rig]
    sim_seconds = sim_seconds or default_s
    speed = speed if speed is not None else default_speed
    config = load(REPO_ROOT / config_path)
    run_dir = new_run_dir(rig)
    env = dict(os.environ, HHR_SIM_DURATION=str(sim_seconds), HHR_SIM_SPEED=str(speed))
    bus = Bus(name="hhr demo")
    lines = []
    runner = Runner(config, run_dir, env=env, bus=bus, echo=lines.append, rig=rig)
    t0_us = [None]
    sim_t = [0.0]

    def on_truth(m):
        if t0_us[0] is None:
            t0_us[0] = m.utime
        sim_t[0] = (m.utime - t0_us[0]) * 1e-6

    bus.subscribe("TRUTH_ROBOT", msgs.state_t, on_truth)
    print(f"demo: {rig} for {sim_seconds:g} s of sim time at x{speed:g}; run folder {run_dir}", file=out)
    tty = getattr(out, "isatty", lambda: False)()
    bar = tqdm(total=sim_seconds, unit="sim s", file=out, mininterval=0.2 if tty else 5.0, bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} sim s [{elapsed}<{remaining}]{postfix}")
    wall0 = time.monotonic()

    def tick(_r):
        bus.drain(0)
        bar.n = min(sim_t[0], sim_seconds)
        wall = time.monotonic() - wall0
        bar.set_postfix_str(f"x{sim_t[0] / wall:.2f} real time" if wall > 0 else "")

    rc = runner.run(script=script, until_exit=until, on_tick=tick, tick_s=0.05)
    bar.n = min(sim_t[0], sim_seconds)
    bar.close()
    for line in lines:
        if "FAILED" in line or "exited with" in line:
            print(line, file=out)
    log = run_dir / "bus.lcmlog"
    if not log.exists():
        print(f"demo: no log was written ({log}); see {run_dir}/*.stderr", file=out)
        return 1
    summary = from_log(log).summary()
    print("\n" + format_table(summary), file=out)
    print(f"\nlog: {log}\nreplay: HHR_LOG={log} hhr rig run procman/replay.procman --script start --until-exit player",
          file=out)
    return rc
