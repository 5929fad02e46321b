"""Listens inside one host of a lab (hhr.rig.netns) and appends a JSON line every
PERIOD s (default 0.2) to OUT: per channel the messages heard so far and when
the last one came (wall time), and per process its last RIG_STATUS (pid,
counters). Used by tests/integration/test_rig_across_hosts.py and
bench/deploy_bench.py. Run as: python -m hhr.rig.lab_monitor OUT [LCM_URL [PERIOD]]."""
import json
import sys
import time
from collections import Counter

from hhr.process import Process
from hhr.msgs import process_status_t

out = open(sys.argv[1], "a", buffering=1)
proc = Process("lab monitor")
bus = proc.open_bus(sys.argv[2] if len(sys.argv) > 2 else None)
counts: Counter = Counter()
last: dict = {}
status: dict = {}
period = float(sys.argv[3]) if len(sys.argv) > 3 else 0.2


def on_any(ch, data):
    counts[ch] += 1
    last[ch] = time.time()
    if ch == "RIG_STATUS":
        try:
            m = process_status_t.decode(data)
        except ValueError:
            return
        if m.reporter != "runner":
            status[m.process] = {"pid": m.pid, "rig": m.rig, "host": m.host,
                                 "counters": dict(zip(m.counter_name, m.counter_value))}


sub = bus.lc.subscribe(".*", on_any)
sub.set_queue_capacity(100000)
next_t = time.monotonic()
while not proc.stopped:
    try:
        bus.lc.handle_timeout(20)
    except OSError:
        continue
    if time.monotonic() >= next_t:
        next_t += period
        out.write(json.dumps({"t": time.time(), "counts": counts, "last": last, "status": status}) + "\n")
