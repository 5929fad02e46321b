"""make bench-hil: each hardware rig through the hardware path against simulated devices at the wire,
with the oracle run of the same seeded world in the same bench.

* drawing-hw: `hhr demo drawing-hw-sim` (procman/drawing-hw.procman, script start-sim: hhr-sim-hw
  behind a simulated Motive, the firmware core on a pty, two simulated ODrives); the oracle is
  drawing-sim with the planner's oracle tip (reach.tip_source = "truth", TRUTH_TIP);
* spray-hw: `hhr demo spray-hw-sim`, manual / semi / auto; the oracle is spray-sim with the
  planner's oracle paint state (process.paint_source = "truth").

Each run's figures come from the rig's own log and reports (hhr.reports.drawing on the log; the
scorer's hhr-paint --summary); truth_readers is what hhr.truth finds in the log's RIG_STATUS
(processes subscribed to TRUTH_* without being declared readers). The oracle options are set
through a config overlay (HHR_CONFIG_OVERLAY), so the rigs' command lines are those of the demo.
One JSON line per rig (per mode for spray), in the issue's format.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from hhr.benchtime import Plan

ROOT = Path(__file__).resolve().parents[1]

START_STOP_S = 25.0     # one rig run's start and stop (hardware rigs wait for their devices)
FINISH_RATIO = 1.1      # the drawing's finish / lower bound (bench-hil 21 Dec: 1.10 and 1.05)


def plan(args, rigs) -> Plan:
    """The runs this bench is about to do, from the phrase the drawing rigs draw and the spray seconds."""
    from hhr.demo import RIGS, SPRAY_MODES
    from hhr.drawing.process import load_config
    steps = []
    for rig in rigs:
        if rig == "drawing":
            cfg = load_config(ROOT / "config/drawing.toml")
            sim = cfg.build_task(ROOT).lower_bound_s(cfg.planner.draw_speed_mps) * FINISH_RATIO
            steps.append(("drawing-hw and its oracle", sim / RIGS["drawing-hw-sim"].speed + START_STOP_S
                          + sim / RIGS["drawing"].speed + START_STOP_S))
        elif rig == "spray":
            runs = len(SPRAY_MODES) + len([m for m in SPRAY_MODES if m != "manual"])   # + the oracle's
            steps.append(("spray-hw and its oracle", len(SPRAY_MODES) * (args.spray_seconds + START_STOP_S)
                          + runs * (args.spray_seconds + START_STOP_S)))
    return Plan("hil", steps, f"the drawing {FINISH_RATIO:g} x its phrase's lower bound at the rigs' pace (x1 hardware "
                f"path, x2 oracle), each spray mode {args.spray_seconds:g} s at x1, ~{START_STOP_S:g} s to start "
                "and stop each run", quick="bench/run hil --rigs spray --spray-seconds 5"
                if args.rigs != "spray" or args.spray_seconds > 5 else "")


def _run(fn, log_root: Path, overlay: dict[str, str] | None = None, quiet=True):
    """fn() with its run folders under log_root and the given config overlay; the new run folder."""
    from hhr.config import OVERLAY_ENV
    log_root.mkdir(parents=True, exist_ok=True)
    old = {k: os.environ.get(k) for k in ("HHR_LOG_ROOT", OVERLAY_ENV)}
    os.environ["HHR_LOG_ROOT"] = str(log_root)
    if overlay:
        d = log_root / "oracle-overlay"
        for rel, text in overlay.items():
            (d / rel).parent.mkdir(parents=True, exist_ok=True)
            (d / rel).write_text(text)
        os.environ[OVERLAY_ENV] = str(d)
    try:
        with open(log_root / "demo.txt", "w") as out:
            rc = fn(out if quiet else sys.stderr)
    finally:
        try:  # a hardware rig's demo made this process SCHED_FIFO (hhr.demo.realtime_rig): back to normal
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    runs = sorted(p for p in log_root.iterdir() if p.is_dir() and p.name != "oracle-overlay")
    return rc, runs[-1]


def _readers(log) -> int:
    from hhr.truth import readers_in_log
    return len(readers_in_log(log))


def drawing(work: Path, args) -> dict:
    from hhr.demo import run_demo
    from hhr.reports.drawing import analyse
    cfg = ROOT / "config/drawing.toml"
    rc, hw = _run(lambda out: run_demo("drawing-hw-sim", out=out), work / "drawing-hw")
    r = analyse(hw / "bus.lcmlog", cfg)
    orc, od = _run(lambda out: run_demo("drawing", out=out), work / "drawing-oracle",
                   {"config/drawing.toml": '[reach]\ntip_source = "truth"\n'})
    o = analyse(od / "bus.lcmlog", cfg, ["reach.tip_source=truth"])
    rnd = (lambda x, n=3: None if x is None else round(x, n))
    return {"bench": "hil", "rig": "drawing-hw", "lines": r.n_lines, "done": r.n_completed,
            "ratio": rnd(r.ratio), "tip_mean_mm": rnd(r.tip_err_mean_mm, 2), "tip_max_mm": rnd(r.tip_err_max_mm, 2),
            "eskf_mean_mm": rnd(r.eskf_pos_err_mean_mm, 2), "oracle_ratio": rnd(o.ratio),
            "oracle_tip_mean_mm": rnd(o.tip_err_mean_mm, 2), "oracle_tip_max_mm": rnd(o.tip_err_max_mm, 2),
            "truth_readers": _readers(hw / "bus.lcmlog"), "rc": rc, "oracle_rc": orc, "run": str(hw)}


def spray(work: Path, args) -> list[dict]:
    from hhr.demo import run_spray_demo
    rc, hw = _run(lambda out: run_spray_demo(args.spray_seconds, out=out, rig="spray-hw-sim"), work / "spray-hw")
    res = json.loads((hw / "report.json").read_text()) if (hw / "report.json").exists() else {}
    orc, od = _run(lambda out: run_spray_demo(args.spray_seconds, out=out, rig="spray"), work / "spray-oracle",
                   {"config/spray.toml": '[process]\npaint_source = "truth"\n'})
    ores = json.loads((od / "report.json").read_text()) if (od / "report.json").exists() else {}
    manual = res.get("manual", {}).get("mse")
    out = []
    for mode in ("semi", "auto"):
        s, o = res.get(mode, {}), ores.get(mode, {})
        readers = max((_readers(hw / m / "bus.lcmlog") for m in res if (hw / m / "bus.lcmlog").exists()), default=None)
        out.append({"bench": "hil", "rig": "spray-hw", "mode": mode, "mse": s.get("mse"), "manual_mse": manual,
                    "ratio_to_manual": round(s["mse"] / manual, 3) if s.get("mse") is not None and manual else None,
                    "overspray": s.get("overspray"), "coverage": s.get("coverage"),
                    "estimated_mse": s.get("estimated_mse"), "oracle_mse": o.get("mse"),
                    "oracle_manual_mse": ores.get("manual", {}).get("mse"),
                    "truth_readers": readers, "rc": rc, "oracle_rc": orc, "run": str(hw)})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rigs", default="drawing,spray", help="which rigs (default drawing,spray)")
    ap.add_argument("--spray-seconds", type=float, default=20.0, help="sim seconds per spray mode (default 20)")
    ap.add_argument("--keep", help="keep the runs in this folder (default: a temporary one)")
    args = ap.parse_args(argv)
    rigs = args.rigs.split(",")
    for rig in rigs:
        if rig not in ("drawing", "spray"):
            ap.error(f"unknown rig {rig!r}")
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="hhr-bench-hil-"))
    p = plan(args, rigs).start()
    for rig in rigs:
        if rig == "drawing":
            print(json.dumps(drawing(work, args)), flush=True)
        elif rig == "spray":
            for line in spray(work, args):
                print(json.dumps(line), flush=True)
        p.done()


if __name__ == "__main__":
    main()
