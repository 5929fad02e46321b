"""Play an lcm-logger log back onto a bus, never the procman and rig-status channels.

A log recorded under procman holds the sheriff's ``PM_ORDERS``, and a live deputy
with the same id obeys orders up to 60 s old; it also holds the recorded rig's
``RIG_STATUS``, which ``hhr rig status`` would show as live processes. So a replay
publishes every channel except ``PM_*`` and ``RIG_STATUS`` (counted, not silent).
The log's ``LOG_MANIFEST`` is not published either (a logger on the live bus would
record a second, wrong one): the player prints it instead, so a replay says what
it plays.
Used by ``hhr log play`` (procman/replay.procman).
"""
from __future__ import annotations

import os
import re
import time
from collections import Counter
from pathlib import Path

# Never replayed: the deputies' and sheriff's wire (PM_ORDERS, PM_INFO, PM_DISCOVER,
# PM_OUTPUT) and the recorded rig's process reports.
NEVER_REPLAYED = re.compile(r"^(PM_.*|RIG_STATUS|LOG_MANIFEST)$")


def latest_log(root: Path | None = None) -> Path | None:
    """The newest ``<run folder>/bus.lcmlog`` under the log root ($HHR_LOG_ROOT or logs/)."""
    from hhr import REPO_ROOT
    root = Path(root or os.environ.get("HHR_LOG_ROOT") or REPO_ROOT / "logs")
    logs = [p for p in root.glob("*/bus.lcmlog") if p.stat().st_size > 0]
    return max(logs, key=lambda p: p.stat().st_mtime) if logs else None


def play(path: Path, publish, speed: float = 1.0, should_stop=lambda: False) -> dict:
    """Publish the log's events with their recorded spacing (divided by ``speed``;
    0 = as fast as possible) through ``publish(channel, data)``. Returns counts."""
    from hhr.lcmlog import LogReader
    played, skipped = 0, Counter[str]()
    t0_log = t0_wall = None
    with LogReader(path) as log:
        for ts, channel, data in log.iter_raw():
            if should_stop():
                break
            if NEVER_REPLAYED.match(channel):
                skipped[channel] += 1
                continue
            if speed > 0:
                if t0_log is None:
                    t0_log, t0_wall = ts, time.monotonic()
                due = t0_wall + (ts - t0_log) / 1e6 / speed
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            publish(channel, data)
            played += 1
        problems = [str(p) for p in log.problems]   # a damaged log: said, the rest still played
    return {"played": played, "skipped": dict(skipped), "problems": problems}
