"""What a bus carried: per-channel counts, rates and time spans, and the mocap
latency (receive - capture time). One accumulator serves ``hhr log info``
(from a log file), ``hhr bus stats`` (live) and the demo's summary.

Two clocks: ``log`` time is when the logger (or listener) received a message,
on the wall clock; ``bus`` time is the message's own ``utime``, the simulated
or sensor clock. With the simulator faster than real time they differ, and
the bus rate is the one that says what a consumer sees per second of the task.
"""
from __future__ import annotations

import builtins
import dataclasses
import json
import math

import numpy as np

from hhr import msgs
from hhr.bus import SeqGaps, seq_of


@dataclasses.dataclass
class ChannelStats:
    channel: str
    type: str = "?"
    count: int = 0
    bad: int = 0
    bytes: int = 0
    log_first_us: int | None = None
    log_last_us: int | None = None
    bus_first_us: int | None = None
    bus_last_us: int | None = None
    latency_us: list[int] = dataclasses.field(default_factory=list)
    untracked: int = 0
    seq: SeqGaps | None = None    # types with a sequence number (imu_t.seq, paint_update_t.seq, rigid_body_t.frame)

    def add(self, log_us: int, data: builtins.bytes):   # `bytes` here is the field
        self.count += 1
        self.bytes += len(data)
        if self.log_first_us is None:
            self.log_first_us = log_us
        self.log_last_us = log_us
        cls = msgs.type_of(data)
        if cls is None:
            self.type = "(not hhr)"
            return
        self.type = cls.__name__
        try:
            m = cls.decode(data)
        except Exception:
            self.bad += 1
            return
        ut = getattr(m, "utime", None)
        if ut is not None and cls is not msgs.process_status_t:  # status mixes wall and bus clocks
            if self.bus_first_us is None or ut < self.bus_first_us:
                self.bus_first_us = ut
            if self.bus_last_us is None or ut > self.bus_last_us:
                self.bus_last_us = ut
        seq = seq_of(m)
        if seq is not None:
            if self.seq is None:
                self.seq = SeqGaps()
            self.seq.add(seq)
        if cls is msgs.rigid_body_t:
            if m.tracked:
                self.latency_us.append(m.utime_recv - m.utime)
            else:
                self.untracked += 1

    @staticmethod
    def _span(first: int | None, last: int | None) -> float | None:
        return None if first is None or last is None else (last - first) * 1e-6

    @staticmethod
    def _rate(n, first, last):
        if n < 2 or first is None or last is None or last <= first:
            return None
        return (n - 1) / ((last - first) * 1e-6)

    def summary(self) -> dict:
        d = {"channel": self.channel, "type": self.type, "count": self.count,
             "log_rate_hz": self._rate(self.count, self.log_first_us, self.log_last_us),
             "bus_rate_hz": self._rate(self.count, self.bus_first_us, self.bus_last_us),
             "log_span_s": self._span(self.log_first_us, self.log_last_us),
             "bus_span_s": self._span(self.bus_first_us, self.bus_last_us),
             "bus_first_us": self.bus_first_us, "bus_last_us": self.bus_last_us,
             "bytes": self.bytes, "bad": self.bad,
             # None: the type has no sequence number, so losses on it cannot be seen
             "missing": None if self.seq is None else self.seq.missed,
             "first_seq": None if self.seq is None else self.seq.first,
             "last_seq": None if self.seq is None else self.seq.last,
             "seq_restarts": None if self.seq is None else self.seq.restarts}
        if self.latency_us:
            lat = np.asarray(self.latency_us) * 1e-3
            d["latency_ms"] = {"mean": float(lat.mean()), "p50": float(np.median(lat)),
                               "p99": float(np.percentile(lat, 99)), "min": float(lat.min()),
                               "max": float(lat.max())}
            d["untracked"] = self.untracked
        return d


class BusStats:
    def __init__(self):
        self.channels: dict[str, ChannelStats] = {}
        self.truth_readers: dict[str, set] = {}   # undeclared process -> TRUTH_* it subscribes to (hhr.truth)
        self._declared = None
        self.problems: list = []        # hhr.lcmlog.Problem of a damaged log (from_log)
        self.manifest = None            # the log's LOG_MANIFEST, decoded (from_log)
        self.size = None

    def add(self, channel: str, log_us: int, data: bytes):
        if channel == "LCM_SELF_TEST":  # LCM's own start-up probe, not traffic
            return
        cs = self.channels.get(channel)
        if cs is None:
            cs = self.channels[channel] = ChannelStats(channel)
        cs.add(log_us, data)
        if channel == "RIG_STATUS":
            self._status(data)

    def _status(self, data: bytes):
        """A RIG_STATUS: does its process read ground truth without being a declared reader?"""
        from hhr import truth
        try:
            m = msgs.process_status_t.decode(data)
        except Exception:
            return
        if self._declared is None:
            try:
                self._declared = truth.declared_readers()
            except (OSError, ValueError):
                self._declared = {}
        for p, chans in truth.truth_readers([m], self._declared).items():
            self.truth_readers.setdefault(p, set()).update(chans)

    def summary(self) -> dict:
        from hhr.truth import label
        readers = {p: sorted(c) for p, c in sorted(self.truth_readers.items())}
        d = {"channels": {k: v.summary() for k, v in sorted(self.channels.items())},
             "total": sum(c.count for c in self.channels.values()),
             "truth_readers": readers, "run": label(readers),
             "problems": [dataclasses.asdict(p) for p in self.problems]}
        if self.manifest is not None:
            d["manifest"] = manifest_summary(self.manifest)
        return d


def from_log(path) -> BusStats:
    """Stats of an lcm-logger file, read with hhr.lcmlog: damaged stretches are
    skipped and listed in ``problems``; raises hhr.lcmlog.LogError (a ValueError
    naming the file) if it is not a log at all."""
    from hhr import lcmlog
    st = BusStats()
    with lcmlog.LogReader(path) as log:
        st.size = log.size
        for ts, ch, data in log.iter_raw():
            if st.manifest is None and ch == lcmlog.MANIFEST_CHANNEL:
                try:
                    st.manifest = msgs.log_manifest_t.decode(data)
                except Exception:
                    pass
            st.add(ch, ts, data)
        st.problems = list(log.problems)
    return st


def manifest_summary(m) -> dict:
    """The manifest as plain data (file texts left out: ``hhr log info --manifest`` prints them)."""
    return {"rig": m.rig, "rig_config_path": m.rig_config_path, "revision": m.revision, "host": m.host,
            "started_utime": m.utime, "command_line": m.command_line, "seeds": m.seeds,
            "versions": dict(zip(m.version_name, m.version_value)),
            "files": [{"path": p, "bytes": len(t.encode())} for p, t in zip(m.file_path, m.file_text)]}


def format_manifest(md: dict) -> str:
    rows = [f"recorded: rig {md['rig'] or '?'} ({md['rig_config_path'] or 'no rig config given'}), "
            f"revision {md['revision']}, host {md['host']}",
            f"  seeds: {md['seeds'] or '-'}",
            "  versions: " + ", ".join(f"{k} {v}" for k, v in md["versions"].items()),
            f"  files ({len(md['files'])}): " + ", ".join(f["path"] for f in md["files"])]
    return "\n".join(rows)


def format_problems(summary: dict) -> str:
    rows = []
    for p in summary.get("problems", []):
        lost = f", {p['lost_events']} event(s) lost" if p["lost_events"] > 0 else ""
        rows.append(f"{p['kind'].upper()}: at byte {p['offset']}, {p['skipped']} bytes skipped{lost} ({p['detail']})"
                    + ("; the events after it are summarised too" if p["kind"] == "corrupt" else ""))
    return "\n".join(rows)


def format_table(summary: dict) -> str:
    def f(v, fmt):
        width = int(fmt.split(".")[0]) if fmt[0].isdigit() else 0
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return "-".rjust(width)
        return format(v, fmt)
    rows = [f"{'channel':<18} {'type':<18} {'count':>8} {'bus Hz':>9} {'log Hz':>9} {'bus span s':>10}  "
            f"{'seq gaps':<24} mocap latency ms (p50/p99/max)"]
    for ch, d in summary["channels"].items():
        lat = d.get("latency_ms")
        lat_s = f"{lat['p50']:.1f}/{lat['p99']:.1f}/{lat['max']:.1f}" if lat else ""
        if d.get("untracked"):
            lat_s += f"  ({d['untracked']} untracked)"
        bad = f"  {d['bad']} BAD" if d["bad"] else ""
        if d.get("missing") is None:
            gaps = "no seq"
        else:
            gaps = f"{d['missing']} missed"
            if d.get("first_seq"):
                gaps += f", first seq {d['first_seq']}"
            if d.get("seq_restarts"):
                gaps += f", {d['seq_restarts']} restarts"
            if d["missing"]:
                gaps = gaps.upper()
        rows.append(f"{ch:<18} {d['type']:<18} {d['count']:>8} {f(d['bus_rate_hz'], '9.1f')} "
                    f"{f(d['log_rate_hz'], '9.1f')} {f(d['bus_span_s'], '10.2f')}  {gaps:<24} {lat_s}{bad}".rstrip())
    rows.append(f"{summary['total']} messages")
    if "run" in summary:   # whether ground truth was in a loop (RIG_STATUS sub: counters, hhr.truth)
        rows.append(f"run: {summary['run']}")
    if summary.get("manifest"):
        rows.insert(0, format_manifest(summary["manifest"]))
    elif "problems" in summary:   # from a log file
        rows.insert(0, "no LOG_MANIFEST: this log does not say what recorded it")
    if summary.get("problems"):
        rows.append(format_problems(summary))
    return "\n".join(rows)


def dumps(summary: dict) -> str:
    return json.dumps(summary, sort_keys=True)
