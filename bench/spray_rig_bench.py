"""make bench-spray-rig: the whole rig under its own load, and beside two more CPU-bound processes.

Each run starts a procman config with ``hhr rig run`` (the real processes, the
simulator at --speed 1 for ``duration_s`` sim seconds, a private LCM port),
optionally beside ``load`` busy-looping processes, and reads the figures from
the rig's own log and RIG_STATUS:

* ``decisions_per_s``: VALVE_SCHEDULE messages (one per planner decision; the
  trigger is held throughout) per second of bus time, after the first second.
* ``late_p50_ms`` / ``late_p99_ms``: how far the bus clock had moved past the
  pose a valve schedule was decided for when the schedule reached the logger
  (newest IMU sample time logged before it minus the schedule's utime): bus
  time, so it holds when a loaded simulator runs slower than real time.
* ``mse``: the last PAINT_STATE's MSE (ch. 7.3.2.3, the quantised paint every
  consumer sees).
* ``paint_published``: updates hhr-paint published while the rig ran (its
  --summary count, minus the one it publishes at exit, after the viewer has
  stopped); ``paint_logged``: of those, in the log; ``paint_viewer``: received
  by the viewer (its last RIG_STATUS); ``*_gaps``: what a consumer lost between
  updates it got (from the sequence numbers), ``*_before_first``: published
  before it had subscribed (a slow start), ``*_recovered``: lost ones whose
  cells a later update repeated, ``*_incomplete``: 1 if its picture was not
  the publisher's at its last report.
* ``imu_to_state_p99_us`` (ESKF) and, on the drawing rig, ``imu_to_joint_cmd_p99_us``
  (ESKF + IK): receive time of STATE_ROBOT / JOINT_CMD minus that of the IMU
  sample with the same utime, at a probe: a second hhr-logger the bench runs at
  SCHED_FIFO 45 (``latency_probe``: "fifo", or "normal" where not permitted),
  since LCM stamps a message when its receive thread reads it and an ordinary
  process on a loaded machine reads late (the rig's own logger gave p99 0.5 s).
* ``rt_priority``: the SCHED_FIFO priority hhr-eskf / hhr-ik report (0: not granted);
  ``*_process_p99_us``: their own receipt -> publish time; ``sim_speed``: the
  simulator's achieved speed (below 1: the machine could not keep real time).
  The probe's own wake-ups (at FIFO, small) still add to the bus-path figures.

QUICK=1: 15 s runs. The spray planner is today's (its CPU cost is issue 18 item 1).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "py_modules"))
from hhr.benchtime import Plan  # noqa: E402

START_STOP_S = 15.0     # a rig's start (logger, then world) and orderly stop on this machine
ANALYSE_S = 5.0         # reading a run's logs


def busy():
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def run(rig: str, mode: str | None, load: int, duration_s: float, out: Path, port: int) -> Path:
    run_dir = out / f"{rig}-{mode or 'draw'}-{load}busy"
    if run_dir.exists():
        shutil.rmtree(run_dir)
    env = dict(os.environ)
    env.update({"LCM_DEFAULT_URL": f"udpm://239.255.76.67:{port}?ttl=0&recv_buf_size=4194304",
                "HHR_SIM_SPEED": "1", "HHR_SIM_DURATION": str(duration_s)})
    if mode:
        env["HHR_SPRAY_MODE"] = mode
    # The latency probe: a second hhr-logger, at SCHED_FIFO where permitted (it is
    # the bench's instrument, not part of the rig), so its receive times are not
    # its own scheduling delays; it records only the 1 kHz path's channels.
    probe_log = out / f"{run_dir.name}.probe.lcmlog"
    probe_cmd = ["hhr-logger", "--force", "--channel", "IMU|STATE_ROBOT|JOINT_CMD", str(probe_log)]
    if subprocess.run(["chrt", "-f", "1", "true"], capture_output=True).returncode == 0:
        probe_cmd = ["chrt", "-f", "45", *probe_cmd]
    probe = subprocess.Popen(probe_cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    hogs = [busy() for _ in range(load)]
    # a loaded machine runs the simulator far slower than real time: wait long,
    # then stop the rig as Ctrl-C does (the runner stops every command in order)
    p = subprocess.Popen(["hhr", "rig", "run", f"procman/{rig}.procman", "--until-exit", "sim",
                          "--run-dir", str(run_dir), "--args", "viewer=--port=0"], cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    try:
        _, err = p.communicate(timeout=duration_s * 30 + 300)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=300)
        print(f"spray-rig bench: {rig} {mode}: the simulator did not finish in time; stopped", file=sys.stderr)
    finally:
        for h in hogs:
            h.kill()
            h.wait()
        probe.send_signal(signal.SIGINT)
        probe.wait(timeout=60)
    (out / f"{run_dir.name}.probe_rt").write_text("1" if probe_cmd[0] == "chrt" else "0")
    if p.returncode != 0:
        print(f"spray-rig bench: {rig} {mode} exited {p.returncode}: {err[-2000:]}", file=sys.stderr)
    return run_dir


def pct(v, q):
    return None if len(v) == 0 else round(float(np.percentile(v, q)), 3)


def analyse(run_dir: Path) -> dict:
    import lcm
    from hhr import msgs
    imu_recv, state_recv, cmd_recv = {}, {}, {}
    sched = []                  # (bus now at arrival, utime)
    bus_now = 0                 # newest IMU sample time the logger has seen: the bus clock
    paint_seqs, last_paint = set(), None
    paint_bytes = 0
    status = {}                 # process -> last own counters
    log = lcm.EventLog(str(run_dir / "bus.lcmlog"), "r")
    for ev in log:
        ch = ev.channel
        if ch == "IMU":
            m = msgs.imu_t.decode(ev.data)
            imu_recv[m.utime] = ev.timestamp
            bus_now = max(bus_now, m.utime)
        elif ch == "STATE_ROBOT":
            m = msgs.state2_t.decode(ev.data)
            state_recv.setdefault(m.utime, ev.timestamp)
        elif ch == "JOINT_CMD":
            m = msgs.joint_cmd2_t.decode(ev.data)
            cmd_recv.setdefault(m.utime, ev.timestamp)
        elif ch == "VALVE_SCHEDULE":
            m = msgs.valve_schedule2_t.decode(ev.data)
            sched.append((bus_now, m.utime))
        elif ch == "PAINT_STATE":
            m = msgs.decode(ev.data)
            paint_bytes = max(paint_bytes, len(ev.data))
            if hasattr(m, "seq"):
                paint_seqs.add(m.seq)
            if last_paint is None or getattr(m, "seq", 0) >= getattr(last_paint, "seq", 0):
                last_paint = m
        elif ch == "RIG_STATUS":
            m = msgs.process_status_t.decode(ev.data)
            if m.reporter == m.process:
                status[m.process] = dict(zip(m.counter_name, m.counter_value)) | {"_msg": m.message}
    log.close()
    d = {}
    probe = run_dir.parent / f"{run_dir.name}.probe.lcmlog"
    if probe.exists():      # the FIFO probe's receive times replace the rig logger's
        imu_recv, state_recv, cmd_recv = {}, {}, {}
        plog = lcm.EventLog(str(probe), "r")
        for ev in plog:
            if ev.channel == "IMU":
                imu_recv[msgs.imu_t.decode(ev.data).utime] = ev.timestamp
            elif ev.channel == "STATE_ROBOT":
                state_recv.setdefault(msgs.state2_t.decode(ev.data).utime, ev.timestamp)
            elif ev.channel == "JOINT_CMD":
                cmd_recv.setdefault(msgs.joint_cmd2_t.decode(ev.data).utime, ev.timestamp)
        plog.close()
        rt = run_dir.parent / f"{run_dir.name}.probe_rt"
        d["latency_probe"] = "fifo" if rt.exists() and rt.read_text() == "1" else "normal"
    else:
        d["latency_probe"] = "rig logger"

    def lat(out):
        v = [out[u] - imu_recv[u] for u in out if u in imu_recv]
        return pct(v, 50), pct(v, 99), len(v)
    d["imu_to_state_p50_us"], d["imu_to_state_p99_us"], _ = lat(state_recv)
    if cmd_recv:
        d["imu_to_joint_cmd_p50_us"], d["imu_to_joint_cmd_p99_us"], _ = lat(cmd_recv)
    else:
        d["imu_to_joint_cmd_p99_us"] = None      # no IK in this rig
    if sched:
        t0 = sched[0][1] + 1_000_000
        mid = [u for _, u in sched if u >= t0]
        span = (max(mid) - t0) * 1e-6 if mid else 0
        d["decisions_per_s"] = round(len(mid) / span, 2) if span > 0 else None
        late = [(now - u) * 1e-3 for now, u in sched]
        d["late_p50_ms"], d["late_p99_ms"] = pct(late, 50), pct(late, 99)
    if last_paint is not None:
        d["mse"] = float(last_paint.mse)
        d["paint_bytes_max"] = paint_bytes
        summary = None
        for line in (run_dir / "paint.stdout").read_text().splitlines() if (run_dir / "paint.stdout").exists() else []:
            if line.startswith("{"):
                summary = json.loads(line)
        published = summary["paint_updates"] - 1 if summary and "paint_updates" in summary else len(paint_seqs)
        d["paint_published"] = published
        d["paint_logged"] = sum(1 for s in paint_seqs if s < published)
        v = status.get("viewer", {})
        d["paint_viewer"] = v.get("in:PAINT_STATE")
        # gaps: lost between two it got; before_first: published before it had subscribed
        d["paint_viewer_gaps"] = v.get("missed:PAINT_STATE")
        if v.get("paint:PAINT_STATE_missed") is not None and d["paint_viewer_gaps"] is not None:
            d["paint_viewer_before_first"] = v["paint:PAINT_STATE_missed"] - d["paint_viewer_gaps"]
        d["paint_viewer_incomplete"] = v.get("paint:PAINT_STATE_incomplete")
        pl = status.get("planner", {})
        d["paint_planner_gaps"] = pl.get("missed:PAINT_STATE")
        d["paint_planner_recovered"] = pl.get("paint_recovered")
        d["paint_logger_missed"] = status.get("logger", {}).get("missed:PAINT_STATE")
    for proc in ("eskf", "ik"):
        if proc in status:
            d[f"{proc}_rt_priority"] = status[proc].get("rt_priority")
    # the processes' own receipt -> publish time (last report period), beside the path through the bus
    # (both C++ mains report latency_p99_us since the one LatencyTracker; null if a process did not say)
    d["eskf_process_p99_us"] = status.get("eskf", {}).get("latency_p99_us")
    if "ik" in status:
        d["ik_process_p99_us"] = status["ik"].get("latency_p99_us")
    d["sim_speed"] = sim_speed(run_dir)
    d["imu_missed_eskf"] = status.get("eskf", {}).get("imu_dropped")
    return d


def sim_speed(run_dir: Path):
    """The simulator's achieved speed (its last stderr line: "... (x0.07)")."""
    import re
    f = run_dir / "sim.stderr"
    m = re.findall(r"\(x([0-9.]+)\)", f.read_text()) if f.exists() else []
    return float(m[-1]) if m else None


def main() -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="bench/spray_rig_bench.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", default=os.environ.get("QUICK") == "1",
                    help="15 s runs instead of 60 s (also QUICK=1)")
    ap.add_argument("--rigs", default="spray-sim,drawing-sim",
                    help="which rigs' lines, comma-separated (default spray-sim,drawing-sim)")
    ap.add_argument("--analyse-only", action="store_true", default=os.environ.get("ANALYSE_ONLY") == "1",
                    help="re-read the last runs' logs (build/bench/spray_rig), start nothing (also ANALYSE_ONLY=1)")
    a = ap.parse_args()
    rigs = a.rigs.split(",")
    if unknown := [r for r in rigs if r not in ("spray-sim", "drawing-sim")]:
        ap.error(f"--rigs: unknown rig(s) {', '.join(unknown)} (known: spray-sim, drawing-sim)")
    quick = a.quick
    duration = 15.0 if quick else 60.0
    out = REPO / "build/bench/spray_rig"
    out.mkdir(parents=True, exist_ok=True)
    port = 24000 + os.getpid() % 3000
    cases = [("spray-sim", "auto", 0), ("spray-sim", "semi", 0), ("spray-sim", "auto", 2),
             ("spray-sim", "semi", 2), ("drawing-sim", None, 0), ("drawing-sim", None, 2)]
    cases = [c for c in cases if c[0] in rigs]
    only = a.analyse_only     # re-read the last runs' logs, start nothing
    # each run: duration_s of sim time at --speed 1 (real time, if the machine keeps up),
    # plus the rig's start and stop, and reading its log
    steps = [(f"{rig} {mode or 'drawing'} {load} busy", (0 if only else duration + START_STOP_S) + ANALYSE_S)
             for rig, mode, load in cases]
    plan = Plan("spray-rig", steps, f"{len(cases)} runs of {duration:.0f} s at x1 + ~{START_STOP_S:.0f} s start/stop "
                f"and ~{ANALYSE_S:.0f} s reading each log",
                quick="" if quick else "make bench-spray-rig QUICK=1").start()
    for rig, mode, load in cases:
        t = time.monotonic()
        run_dir = (out / f"{rig}-{mode or 'draw'}-{load}busy") if only else run(rig, mode, load, duration, out, port)
        try:
            figs = analyse(run_dir)
        except Exception as e:      # a run that left no usable log: say so, go on
            figs = {"error": f"{type(e).__name__}: {e}"}
        line = {"bench": "spray_rig", "rig": rig, "mode": mode or "drawing",
                "load": f"{load} busy" if load else "none", "duration_s": duration,
                **({} if only else {"wall_s": round(time.monotonic() - t, 1),
                                    "loadavg_1m": round(os.getloadavg()[0], 1)}), **figs}
        print(json.dumps(line), flush=True)
        plan.done()
    return 0


if __name__ == "__main__":
    sys.exit(main())
