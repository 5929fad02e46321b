"""make bench-hil: each hardware rig through the hardware path against simulated devices at the wire,
with the oracle run of the same seeded world in the same bench.

* drawing-hw: `hhr demo drawing-hw-sim` (procman/drawing-hw.procman, script start-sim: hhr-sim-hw
  behind a simulated Motive, the firmware core on a pty, two simulated ODrives); the oracle is
  drawing-sim with the planner's oracle tip (reach.tip_source = "truth", TRUTH_TIP);
* spray-hw: `hhr demo spray-hw-sim`, manual / semi / auto (the demo's task: a raster over the
  plate, 45 s a mode); beside it `hhr demo spray`, the simulated rig on the same seeded world,
  honest and with the planner's oracle paint state (process.paint_source = "truth");
* inkjet-hw: `hhr demo inkjet-hw-sim`, manual / semi / auto, and its oracle through the same
  hardware path (there is no simulated inkjet rig).

Each run's figures come from the rig's own log and reports (hhr.reports.drawing on the log; the
scorer's hhr-paint --summary); truth_readers is what hhr.truth finds in the log's RIG_STATUS
(processes subscribed to TRUTH_* without being declared readers). The oracle options are set
through a config overlay (HHR_CONFIG_OVERLAY), so the rigs' command lines are those of the demo.
One JSON line per rig (per mode for spray), in the issue's format.

Ctrl-C (or SIGTERM) stops the bench: the rig running then is stopped (every process it started),
the lines of what was measured so far are printed (marked "interrupted"), no further run starts,
and the bench exits 130.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
from pathlib import Path

from hhr.benchtime import Plan

ROOT = Path(__file__).resolve().parents[1]

START_STOP_S = 25.0     # one rig run's start and stop (hardware rigs wait for their devices)
FINISH_RATIO = 1.1      # the drawing's finish / lower bound (bench-hil 21 Dec: 1.10 and 1.05)
RIG_NAMES = ("drawing", "spray", "inkjet")


class Interrupted(Exception):
    """Ctrl-C during a rig: the lines of what that rig had measured by then."""

    def __init__(self, lines: list[dict]):
        super().__init__("interrupted")
        self.lines = lines


def _on_signal(signum, _frame):
    # outside a rig run (between runs, while reading a log): stop as Ctrl-C does inside one
    raise KeyboardInterrupt


def _seconds(args, rig: str) -> float:
    """Seconds per spray / inkjet mode: --spray-seconds, else the demo's for that rig."""
    from hhr.demo import RIGS
    return args.spray_seconds if args.spray_seconds is not None else RIGS[f"{rig}-hw-sim"].sim_seconds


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
        elif rig == "spray":   # the hardware path's modes, then the simulated rig's (honest and oracle)
            sec = _seconds(args, rig) + START_STOP_S
            runs = len(SPRAY_MODES) + len([m for m in SPRAY_MODES if m != "manual"])
            steps.append(("spray-hw and its oracle", len(SPRAY_MODES) * sec + runs * sec))
        elif rig == "inkjet":  # the modes through the hardware path and the oracle's semi and auto
            sec = _seconds(args, rig) + START_STOP_S
            steps.append(("inkjet-hw and its oracle", (2 * len(SPRAY_MODES) - 1) * sec))
    return Plan("hil", steps, f"the drawing {FINISH_RATIO:g} x its phrase's lower bound at the rigs' pace (x1 hardware "
                f"path, x2 oracle), each spray mode {_seconds(args, 'spray'):g} s and inkjet mode "
                f"{_seconds(args, 'inkjet'):g} s at x1, ~{START_STOP_S:g} s to start and stop each run",
                quick="bench/run hil --rigs spray --spray-seconds 5"
                if args.rigs != "spray" or _seconds(args, "spray") > 5 else "")


def _newest_run(log_root: Path) -> Path | None:
    runs = sorted(p for p in log_root.iterdir() if p.is_dir() and p.name != "oracle-overlay") \
        if log_root.exists() else []
    return runs[-1] if runs else None


def _run(fn, log_root: Path, overlay: dict[str, str] | None = None, quiet=True):
    """fn() with its run folders under log_root and the given config overlay; the new run folder.
    Ctrl-C inside fn (hhr.demo stops its rig and raises KeyboardInterrupt) propagates."""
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
    return rc, _newest_run(log_root)


def _readers(log) -> int:
    from hhr.truth import readers_in_log
    return len(readers_in_log(log))


def drawing(work: Path, args) -> dict:
    from hhr.demo import run_demo
    from hhr.reports.drawing import analyse
    cfg = ROOT / "config/drawing.toml"
    rnd = (lambda x, n=3: None if x is None else round(x, n))

    def line(hw, r, o, rc, orc) -> dict:
        return {"bench": "hil", "rig": "drawing-hw", "lines": r.n_lines if r else None,
                "done": r.n_completed if r else None, "ratio": rnd(r.ratio) if r else None,
                "tip_mean_mm": rnd(r.tip_err_mean_mm, 2) if r else None,
                "tip_max_mm": rnd(r.tip_err_max_mm, 2) if r else None,
                "eskf_mean_mm": rnd(r.eskf_pos_err_mean_mm, 2) if r else None,
                "oracle_ratio": rnd(o.ratio) if o else None,
                "oracle_tip_mean_mm": rnd(o.tip_err_mean_mm, 2) if o else None,
                "oracle_tip_max_mm": rnd(o.tip_err_max_mm, 2) if o else None,
                "truth_readers": _readers(hw / "bus.lcmlog") if hw and (hw / "bus.lcmlog").exists() else None,
                "rc": rc, "oracle_rc": orc, "run": str(hw)}

    def partial(hw):   # what an interrupted drawing run's log has
        try:
            return analyse(hw / "bus.lcmlog", cfg) if hw and (hw / "bus.lcmlog").exists() else None
        except Exception:   # a log cut off mid-run may not analyse: the line says None
            return None
    try:
        rc, hw = _run(lambda out: run_demo("drawing-hw-sim", out=out), work / "drawing-hw")
    except KeyboardInterrupt:
        hw = _newest_run(work / "drawing-hw")
        raise Interrupted([line(hw, partial(hw), None, None, None)]) from None
    r = analyse(hw / "bus.lcmlog", cfg)
    try:
        orc, od = _run(lambda out: run_demo("drawing", out=out), work / "drawing-oracle",
                       {"config/drawing.toml": '[reach]\ntip_source = "truth"\n'})
    except KeyboardInterrupt:
        raise Interrupted([line(hw, r, None, rc, None)]) from None
    o = analyse(od / "bus.lcmlog", cfg, ["reach.tip_source=truth"])
    return line(hw, r, o, rc, orc)


def _report(run: Path) -> dict:
    """run_spray_demo's report.json: {"honest": {mode: summary}, "oracle": {mode: summary}}."""
    return json.loads((run / "report.json").read_text()) if (run / "report.json").exists() else {}


def _world_late(run: Path) -> int | None:
    """Ticks the simulated world ran > 5 ms late (hhr-sim-hw's summary): how far the machine kept it from real time."""
    import re
    p = run / "world.stderr"
    m = re.search(r"\((\d+) ticks > 5 ms late\)", p.read_text()) if p.exists() else None
    return int(m.group(1)) if m else None


def _spray_lines(rig: str, hw: Path, rc: int, res: dict, sim: dict | None, orc: int | None) -> list[dict]:
    """The semi and auto lines of a spray rig's run, with the manual run's and the comparison's figures."""
    honest, oracle = res.get("honest", {}), (sim or res).get("oracle", {})
    manual = honest.get("manual", {}).get("mse")
    modes = [m for m in ("manual", "semi", "auto") if (hw / m / "bus.lcmlog").exists()]
    readers = max((_readers(hw / m / "bus.lcmlog") for m in modes), default=None)

    def rnd(x, n=4):
        return None if x is None else round(x, n)
    out = []
    for mode in ("semi", "auto"):
        s, o = honest.get(mode, {}), oracle.get(mode, {})
        line = {"bench": "hil", "rig": rig, "mode": mode, "mse": rnd(s.get("mse")), "manual_mse": rnd(manual),
                "ratio_to_manual": round(s["mse"] / manual, 3) if s.get("mse") is not None and manual else None,
                "overspray": rnd(s.get("overspray"), 3), "coverage": rnd(s.get("coverage"), 3),
                "model_mse": rnd(s.get("model_mse")),
                "manual_overspray": rnd(honest.get("manual", {}).get("overspray"), 3),
                "oracle_mse": rnd(o.get("mse"))}
        if sim is not None:   # the simulated rig on the same world: honest, and its manual
            line["sim_mse"] = rnd(sim.get("honest", {}).get(mode, {}).get("mse"))
            line["sim_manual_mse"] = rnd(sim.get("honest", {}).get("manual", {}).get("mse"))
        line.update({"world_late_ticks": {m: _world_late(hw / m) for m in modes}, "truth_readers": readers,
                     "rc": rc, "oracle_rc": orc, "run": str(hw)})
        out.append(line)
    return out


def spray(work: Path, args) -> list[dict]:
    from hhr.demo import run_spray_demo
    sec = _seconds(args, "spray")
    try:
        rc, hw = _run(lambda out: run_spray_demo(sec, out=out, rig="spray-hw-sim", oracle=False), work / "spray-hw")
    except KeyboardInterrupt:
        hw = _newest_run(work / "spray-hw")
        raise Interrupted(_spray_lines("spray-hw", hw, None, _report(hw), None, None) if hw else []) from None
    try:
        orc, od = _run(lambda out: run_spray_demo(sec, out=out, rig="spray"), work / "spray-sim")
    except KeyboardInterrupt:
        od = _newest_run(work / "spray-sim")
        raise Interrupted(_spray_lines("spray-hw", hw, rc, _report(hw), _report(od) if od else None,
                                       None)) from None
    return _spray_lines("spray-hw", hw, rc, _report(hw), _report(od), orc)


def inkjet(work: Path, args) -> list[dict]:
    from hhr.demo import run_spray_demo
    try:
        rc, hw = _run(lambda out: run_spray_demo(_seconds(args, "inkjet"), out=out, rig="inkjet-hw-sim", oracle=True),
                      work / "inkjet-hw")
    except KeyboardInterrupt:
        hw = _newest_run(work / "inkjet-hw")
        raise Interrupted(_spray_lines("inkjet-hw", hw, None, _report(hw), None, None) if hw else []) from None
    return _spray_lines("inkjet-hw", hw, rc, _report(hw), None, None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rigs", default=",".join(RIG_NAMES), help=f"which rigs (default {','.join(RIG_NAMES)})")
    ap.add_argument("--spray-seconds", type=float, default=None,
                    help="seconds per spray / inkjet mode (default the demo's: spray 45, inkjet 30)")
    ap.add_argument("--keep", help="keep the runs in this folder (default: a temporary one)")
    args = ap.parse_args(argv)
    rigs = args.rigs.split(",")
    for rig in rigs:
        if rig not in RIG_NAMES:
            ap.error(f"unknown rig {rig!r} (have {', '.join(RIG_NAMES)})")
    if args.spray_seconds is not None and args.spray_seconds <= 0:
        ap.error("--spray-seconds must be > 0")
    if not os.environ.get("LCM_DEFAULT_URL"):
        # a bus of its own: another rig on this machine (LCM's default group and port) would be heard
        # by this one's scorer and processes, and this one by it
        port = 20000 + os.getpid() % 10000
        os.environ["LCM_DEFAULT_URL"] = f"udpm://239.255.76.67:{port}?ttl=0&recv_buf_size=4194304"
        print(f"bench hil: its rigs on LCM {os.environ['LCM_DEFAULT_URL']} (set LCM_DEFAULT_URL to choose)",
              file=sys.stderr, flush=True)
    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="hhr-bench-hil-"))
    try:
        p = plan(args, rigs).start()
        for rig in rigs:
            if rig == "drawing":
                print(json.dumps(drawing(work, args)), flush=True)
            else:
                for line in (spray if rig == "spray" else inkjet)(work, args):
                    print(json.dumps(line), flush=True)
            p.done()
    except (Interrupted, KeyboardInterrupt) as e:
        for line in getattr(e, "lines", []):
            print(json.dumps(dict(line, interrupted=True)), flush=True)
        print(f"bench hil: interrupted; every rig it started is stopped; the runs so far are in {work}",
              file=sys.stderr, flush=True)
        return 130
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return 0


if __name__ == "__main__":
    sys.exit(main())
