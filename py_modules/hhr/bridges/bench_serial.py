"""The serial link benchmark (``make bench-serial``): hhr-fw-sim on a pty, driven from the LCM bus through hhr-serial-bridge.

Per case (clean, corrupt_1pct, drop_1pct, unplug), repeated, medians printed as one JSON line:

* latency_p50_ms / latency_p99_ms: command-to-actuation, from publishing a
  VALVE_SCHEDULE "open/close now" on the bus to the simulated valve changing
  (both stamped with CLOCK_MONOTONIC on this host): LCM, the bridge, the pty
  and the firmware core. 50 Hz of alternating open/close commands.
* latency_direct_p99_ms (clean only): the same without LCM and the bridge,
  a pyserial writer straight to the pty: what the link and firmware add.
* baseline_lcm_rtt_p99_ms (clean only): a bare LCM ping-pong between two
  Python processes in the same run, the cost of the bus hop on this machine now.
* frames_per_s: valid frames the device took per second from a direct
  pyserial writer sending KEEPALIVE frames as fast as it can for 1 s.
* wrong_actuations: valve changes that are not what the last command asked
  for (a corrupted frame acted on would show up here).
* resync_ms: clean/corrupt/drop: p99 time from a frame the device dropped as
  bad to the next frame it accepted, during the flood (the framing recovers
  at the next delimiter); unplug: median time from the device node
  reappearing to the device receiving the bridge's first valid frame (its
  clock-sync ping), over 3 unplug/replug cycles of 200 ms.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import serial

from hhr import msgs
from hhr.bridges import protocol as p
from hhr.bridges.sim_harness import BusProbe, SimDevice, start_bridge, stop

SYNC_TOL_US = 3000  # clock-sync error + the 1 ms control tick

CASES = {
    "clean": (),
    "corrupt_1pct": ("--corrupt", "0.01"),
    "drop_1pct": ("--drop", "0.01"),
    "unplug": (),
}


def flood(dev: SimDevice, seconds: float) -> float:
    """Write command frames as fast as the pty takes them; returns valid frames/s the device counted.

    The frames are VALVE_SCHEDULEs (35 B on the wire, a typical command) whose events all lie
    before their from_us, so the device decodes, checks and files them but never actuates.
    """
    s = serial.Serial(dev.link, timeout=0, write_timeout=1)
    frame = p.encode_frame(p.ValveSchedule(from_us=1 << 40, on_us=[1], off_us=[2]))
    batch = frame * 64
    t0 = time.monotonic()
    sent = 0
    while time.monotonic() - t0 < seconds:
        s.write(batch)
        sent += 64
        s.read(65536)  # keep the device's output from backing up
    s.write(p.encode_frame(p.Ping(t1_host_us=0)))
    elapsed = time.monotonic() - t0
    # the device's STATUS counts what it took; read it back
    r = p.FrameReader()
    ok = None
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        for _, m in r.feed(s.read(65536)):
            if isinstance(m, p.Status):
                ok = m.rx_ok
        time.sleep(0.01)
    s.close()
    return (ok or 0) / elapsed


def resync_after_bad(dev: SimDevice, since_ns: int) -> float | None:
    ev = [e for e in dev.events() if e["ev"] in ("rx_bad", "rx_good_after_bad") and e["mono_ns"] >= since_ns]
    gaps, pending = [], None
    for e in ev:
        if e["ev"] == "rx_bad" and pending is None:
            pending = e["mono_ns"]
        elif e["ev"] == "rx_good_after_bad" and pending is not None:
            gaps.append((e["mono_ns"] - pending) / 1e6)
            pending = None
    return float(np.percentile(gaps, 99)) if gaps else None


def latency_run(dev: SimDevice, bus: BusProbe, n: int, unplug_at: set[int]) -> tuple[list[float], int, int]:
    """n alternating open/close-now commands at 50 Hz from the bus; returns latencies (ms), wrong actuations, commands.

    The firmware reports each actuation with the scheduled time it acted on
    (the sim logs it): an actuation is right only if a command asked for that
    state at that time (within the clock-sync tolerance), so a corrupted frame
    that got through with another state or time counts as wrong.
    """
    sent: list[tuple[int, int, int]] = []  # (mono_ns at publish, state asked, bus utime of the event)
    start_ns = time.monotonic_ns()
    for k in range(n):
        if k in unplug_at:
            dev.signal(signal.SIGUSR1)
        state = 1 - k % 2
        t = time.time_ns() // 1000
        m = msgs.valve_schedule_t()
        m.utime = t
        m.n_on, m.on_utime = (1, [t]) if state else (0, [])
        m.n_off, m.off_utime = (0, []) if state else (1, [t])
        mono = time.monotonic_ns()
        bus.publish("VALVE_SCHEDULE", m)
        sent.append((mono, state, t))
        bus.spin(0.02)
    bus.spin(0.1)
    acted = [e for e in dev.events("actuation") if e["mono_ns"] > start_ns]
    lat, wrong, used = [], 0, set()
    for e in acted:
        if e["sched_us"] == 0:  # the watchdog closing the valve: right if it closed
            wrong += e["open"] != 0
            continue
        match = [i for i, (mono, state, t) in enumerate(sent)
                 if state == e["open"] and i not in used and abs(dev.true_dev_us(t) - e["sched_us"]) < SYNC_TOL_US]
        if not match:
            wrong += 1
            continue
        used.add(match[0])
        lat.append((e["mono_ns"] - sent[match[0]][0]) / 1e6)
    return lat, wrong, len(sent)


def direct_latency(dev: SimDevice, n: int) -> list[float]:
    """Latency without LCM and the bridge: a pyserial writer sending open/close-now frames straight to the pty."""
    s = serial.Serial(dev.link, timeout=0)
    start_ns = time.monotonic_ns()
    sent = []
    for k in range(n):
        state = 1 - k % 2
        f = p.encode_frame(p.ValveSchedule(from_us=0, on_us=[0] if state else [], off_us=[] if state else [0]), k)
        sent.append(time.monotonic_ns())
        s.write(f)
        end = time.monotonic() + 0.01
        while time.monotonic() < end:
            s.read(65536)
            time.sleep(0.001)
    time.sleep(0.05)
    s.close()
    acted = [e for e in dev.events("valve") if e["mono_ns"] > start_ns]
    out = []
    for e in acted:
        before = [m for m in sent if m <= e["mono_ns"]]
        if before:
            out.append((e["mono_ns"] - before[-1]) / 1e6)
    return out


_ECHO = """
import lcm, sys
lc = lcm.LCM(sys.argv[1])
lc.subscribe("BENCH_PING", lambda c, d: lc.publish("BENCH_PONG", d))
while True:
    lc.handle()
"""


def lcm_baseline(port: int, n: int = 200) -> float:
    """p99 of a bare LCM round trip between two Python processes (ms): what the bus hop alone costs here, now."""
    import subprocess
    url = f"udpm://239.255.76.67:{port}?ttl=0"
    echo = subprocess.Popen([sys.executable, "-c", _ECHO, url])
    try:
        import lcm
        lc = lcm.LCM(url)
        got = []
        lc.subscribe("BENCH_PONG", lambda c, d: got.append(time.monotonic_ns() - int(d)))
        time.sleep(0.5)
        for _ in range(n):
            lc.publish("BENCH_PING", str(time.monotonic_ns()).encode())
            end = time.monotonic() + 0.02
            while time.monotonic() < end:
                lc.handle_timeout(5)
    finally:
        echo.kill()
        echo.wait()
    return float(np.percentile(np.array(got) / 1e6, 99)) if got else float("nan")


def run_case(case: str, sim: str, bridge: str, n: int, tmp: Path, port: int) -> dict:
    url = f"udpm://239.255.76.67:{port}?ttl=0"
    args = ["--seed", str(port), *CASES[case]]
    if case == "unplug":
        args += ["--unplug-ms", "200"]
    dev = SimDevice(sim, tmp, *args)
    try:
        t_flood = time.monotonic_ns()
        fps = flood(dev, 1.0)
        direct = direct_latency(dev, 100) if case == "clean" else []
        baseline = lcm_baseline(port + 500) if case == "clean" else None
        resync = resync_after_bad(dev, t_flood) if case in ("corrupt_1pct", "drop_1pct") else 0.0
        br = start_bridge(bridge, "single_axis", dev.link, url, "auto_home=false")
        bus = BusProbe(url)
        try:
            if not bus.wait_for(lambda: bus.status().get("resyncs", 0) >= 1, 10):
                raise RuntimeError(f"{case}: the bridge never synced")
            unplug_at = {n // 4, n // 2, 3 * n // 4} if case == "unplug" else set()
            t_lat = time.monotonic_ns()
            lat, wrong, sent = latency_run(dev, bus, n, unplug_at)
            if case == "unplug":
                ev = [e for e in dev.events() if e["ev"] in ("plug", "rx_first") and e["mono_ns"] > t_lat]
                gaps = [(b["mono_ns"] - a["mono_ns"]) / 1e6 for a, b in zip(ev, ev[1:])
                        if a["ev"] == "plug" and b["ev"] == "rx_first"]
                resync = statistics.median(gaps) if gaps else None
        finally:
            stop(br)
    finally:
        dev.stop()
    return {"latency_p50_ms": float(np.percentile(lat, 50)) if lat else None,
            "latency_p99_ms": float(np.percentile(lat, 99)) if lat else None,
            "frames_per_s": fps, "wrong_actuations": wrong, "resync_ms": resync,
            "acted": len(lat), "commands": sent,
            "direct_p99_ms": float(np.percentile(direct, 99)) if direct else None,
            "lcm_rtt_p99_ms": baseline}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated subset of " + ",".join(CASES))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--commands", type=int, default=200, help="latency probes per repeat (50 Hz)")
    ap.add_argument("--sim", default="hhr-fw-sim")
    ap.add_argument("--bridge", default="hhr-serial-bridge")
    a = ap.parse_args(argv)
    import shutil
    sim, bridge = shutil.which(a.sim), shutil.which(a.bridge)
    if not sim or not bridge:
        print(f"bench-serial: need {a.sim} and {a.bridge} on PATH (make build)", file=sys.stderr)
        return 2
    cases = a.cases.split(",")
    for c in cases:
        if c not in CASES:
            print(f"bench-serial: unknown case {c!r} (have {', '.join(CASES)})", file=sys.stderr)
            return 2
    port = 26000 + os.getpid() % 1000
    for case in cases:
        runs = []
        for r in range(a.repeats):
            with tempfile.TemporaryDirectory(prefix="hhr-bench-serial-") as tmp:
                port += 1
                runs.append(run_case(case, sim, bridge, a.commands, Path(tmp), port))

        def med(k):
            v = [x[k] for x in runs if x[k] is not None]
            return round(statistics.median(v), 3) if v else None

        print(json.dumps({"bench": "serial", "case": case, "latency_p50_ms": med("latency_p50_ms"),
                          "latency_p99_ms": med("latency_p99_ms"), "frames_per_s": med("frames_per_s"),
                          "wrong_actuations": sum(x["wrong_actuations"] for x in runs),
                          "resync_ms": med("resync_ms"), "repeats": a.repeats,
                          **({"latency_direct_p99_ms": med("direct_p99_ms"),
                              "baseline_lcm_rtt_p99_ms": med("lcm_rtt_p99_ms")} if case == "clean" else {}),
                          "acted_per_commands": f"{sum(x['acted'] for x in runs)}/{sum(x['commands'] for x in runs)}"}),
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
