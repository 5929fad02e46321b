"""Listens inside one host of a lab and appends a JSON line every 0.2 s to OUT:
per channel the messages heard so far, and per process its last RIG_STATUS
(pid, counters). Run as: python lab_monitor.py OUT [LCM_URL]."""
import json
import signal
import sys
import time
from collections import Counter

from hhr.bus import Bus
from hhr.msgs import process_status_t

out = open(sys.argv[1], "a", buffering=1)
bus = Bus(sys.argv[2] if len(sys.argv) > 2 else None, name="lab monitor")
counts: Counter = Counter()
status: dict = {}


def on_any(ch, data):
    counts[ch] += 1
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
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
next_t = time.monotonic()
while not stop:
    try:
        bus.lc.handle_timeout(20)
    except OSError:
        continue
    if time.monotonic() >= next_t:
        next_t += 0.2
        out.write(json.dumps({"t": time.time(), "counts": counts, "status": status}) + "\n")
