"""Plain iteration over an LCM log with hhr.lcmlog vs liblcm's own Python reader
(lcm.EventLog), alternating, medians of 5 of wall and CPU (process) time: one
JSON line per reader.

The log is written by liblcm (lcm.EventLog, "w"): 200 000 events of a rig's
mix (1 kHz IMU-sized payloads and 100 Hz mocap-sized ones).
"""
from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import lcm

from hhr.benchtime import Plan, cpu_slowdown
from hhr.lcmlog import LogReader

N = 200_000
ROUNDS = 5
# CPU per event measured here (21 Dec 2026): liblcm writes one in ~1 us, a reader reads one in 1.5-1.8 us
WRITE_CPU_PER_EVENT_S = 1e-6
READ_CPU_PER_EVENT_S = 1.7e-6


def make_log(path: Path):
    log = lcm.EventLog(str(path), "w", overwrite=True)
    imu, mocap = bytes(80), bytes(120)
    for i in range(N):
        log.write_event(1_000_000 + i * 1000, "MOCAP_ROBOT" if i % 10 == 0 else "IMU",
                        mocap if i % 10 == 0 else imu)
    log.close()


def run_hhr(path):
    n = 0
    with LogReader(path) as log:
        for _ts, _ch, _data in log.iter_raw():
            n += 1
    return n


def run_hhr_events(path):
    n = 0
    with LogReader(path) as log:
        for _ev in log:
            n += 1
    return n


def run_liblcm(path):
    n = 0
    log = lcm.EventLog(str(path), "r")
    for _ev in log:
        n += 1
    log.close()
    return n


def main() -> int:
    readers = {"hhr_lcmlog_iter_raw": run_hhr, "hhr_lcmlog_events": run_hhr_events, "liblcm_eventlog": run_liblcm}
    slow, why = cpu_slowdown()
    plan = Plan("lcmlog", [("write the log", WRITE_CPU_PER_EVENT_S * N * slow)]
                + [(f"round {r + 1}", READ_CPU_PER_EVENT_S * N * len(readers) * slow) for r in range(ROUNDS)],
                f"{N} events written, then read {ROUNDS} times by {len(readers)} readers, ~"
                f"{READ_CPU_PER_EVENT_S * 1e6:g} us of CPU per event read, {why}").start()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.lcmlog"
        make_log(path)
        plan.done()
        times = {k: [] for k in readers}
        cpu = {k: [] for k in readers}
        for _ in range(ROUNDS):
            for name, fn in readers.items():
                t0, c0 = time.perf_counter(), time.process_time()
                n = fn(path)
                times[name].append(time.perf_counter() - t0)
                cpu[name].append(time.process_time() - c0)
                assert n == N, (name, n)
            plan.done()
        for name, ts in times.items():
            med, cmed = statistics.median(ts), statistics.median(cpu[name])
            # wall time includes waiting for a CPU on a loaded machine; CPU time is the reader's own cost
            print(json.dumps({"bench": "lcmlog", "reader": name, "events": N, "median_s": round(med, 4),
                              "events_per_s": round(N / med), "median_cpu_s": round(cmed, 4),
                              "events_per_cpu_s": round(N / cmed)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
