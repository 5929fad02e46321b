"""Ground truth (``TRUTH_*``) is for scoring only: who may read it, and the check.

A simulated rig publishes the world as it is on ``TRUTH_*`` channels; a robot
has no such thing, so no controller, planner, estimator or model in the loop may
read them. The declared readers are listed in ``config/truth_readers.toml`` by
procman command id (the id a process reports under in RIG_STATUS): the
recorder, the viewer's optional truth overlay and the scorers.

Every process reports its subscriptions in RIG_STATUS as ``sub:<channel>``
counters (``hhr.bus.StatusReporter``, ``hhr/process.hpp``);
:func:`truth_readers` names the processes that subscribe to a ``TRUTH_*``
channel (or a pattern that matches one) without being declared.
``tests/integration/test_truth_readers.py`` runs every simulated rig from its
procman config and fails on any.
"""
from __future__ import annotations

import re
import tomllib
from pathlib import Path

PREFIX = "TRUTH_"
DECLARATION = Path(__file__).resolve().parents[2] / "config" / "truth_readers.toml"


def declared_readers(path: str | Path = DECLARATION) -> dict[str, str]:
    """command id -> why it may read TRUTH_* (config/truth_readers.toml [readers])."""
    data = tomllib.loads(Path(path).read_text())
    readers = data.get("readers")
    if not isinstance(readers, dict) or not all(isinstance(v, str) and v for v in readers.values()):
        raise ValueError(f"{path}: needs a [readers] table of command id = \"why it reads TRUTH_*\"")
    return dict(readers)


def is_truth(channel: str) -> bool:
    """True for a TRUTH_* channel, or a subscription pattern (LCM regex) that matches one."""
    if channel.startswith(PREFIX):
        return True
    if not any(c in channel for c in ".*[]()|+?\\"):
        return False
    try:
        return re.fullmatch(channel, PREFIX + "ROBOT") is not None
    except re.error:
        return False


def subscriptions(counter_names) -> list[str]:
    """The channels a RIG_STATUS message says its process subscribes to."""
    return [n[4:] for n in counter_names if n.startswith("sub:")]


def truth_readers(statuses, declared: dict[str, str] | None = None) -> dict[str, list[str]]:
    """process -> the TRUTH_* channels it subscribes to, for every process not declared.

    ``statuses``: process_status_t messages (any number per process)."""
    declared = declared_readers() if declared is None else declared
    out: dict[str, set[str]] = {}
    for m in statuses:
        if m.process in declared:
            continue
        chans = [c for c in subscriptions(m.counter_name) if is_truth(c)]
        if chans:
            out.setdefault(m.process, set()).update(chans)
    return {p: sorted(c) for p, c in sorted(out.items())}


def readers_in_log(log_path, declared: dict[str, str] | None = None) -> dict[str, list[str]]:
    """truth_readers() of the RIG_STATUS messages recorded in an LCM log."""
    import lcm

    from hhr.msgs import process_status_t
    log = lcm.EventLog(str(log_path), "r")
    try:
        statuses = [process_status_t.decode(ev.data) for ev in log if ev.channel == "RIG_STATUS"]
    finally:
        log.close()
    return truth_readers(statuses, declared)


def label(readers: dict[str, list[str]]) -> str:
    """"honest", or "ORACLE: <process> reads <channels>; ..." for reports and log summaries."""
    if not readers:
        return "honest"
    return "ORACLE: " + "; ".join(f"{p} reads {', '.join(c)}" for p, c in readers.items())
