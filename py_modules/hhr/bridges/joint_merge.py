"""hhr-joint-merge: several drivers' partial joint states -> one JOINT_STATE with every joint.

The five-axis robot's joints come from two drivers: hhr-odrive-bridge reads
the delta motors (alpha1..alpha3) and hhr-serial-bridge the wrist servos
(pitch, yaw). The rest of hhr expects one ``JOINT_STATE`` with all five in
``joint_cmd2_t`` order (ARCHITECTURE.md), so the drivers publish on their own
channels and this process merges them.

Each message of the first source (the ``clock``: the drives at 100 Hz) makes
one output with the clock's utime, its joints, and the latest message of each
other source. "Now" is the clock message's time: another source whose latest
message is more than ``max_age_s`` older than that (or that has not been
heard yet) holds the output back, counted per source and named in RIG_STATUS,
so a consumer never gets a wrist angle from a stalled board presented as
current. A source message with the wrong joint count or a non-finite value
is rejected, counted and reported, never merged.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from hhr import config as cfgmod

if TYPE_CHECKING:
    from hhr import msgs


@dataclass
class Source:
    channel: str = ""
    joints: list[int] = field(default_factory=list)  # output index of each of the source's angles

    def validate(self):
        if not self.channel:
            raise ValueError("channel: missing")
        if not self.joints:
            raise ValueError(f"joints: {self.channel} maps no joints")


@dataclass
class JointMergeConfig:
    sources: list[Source] = field(default_factory=list)  # the first is the clock
    output: str = "JOINT_STATE"
    n: int = 5
    max_age_s: float = 0.05     # 10 periods of the 200 Hz servo state; a stalled board is seen in 50 ms
    process: str = "joint-merge"

    def validate(self):
        if len(self.sources) < 2:
            raise ValueError("sources: at least two [[sources]] are needed (the first is the clock)")
        seen: set[int] = set()
        for s in self.sources:
            if s.channel == self.output:
                raise ValueError(f"sources: {s.channel} is also the output channel")
            for j in s.joints:
                if not 0 <= j < self.n:
                    raise ValueError(f"sources: {s.channel} joint {j} outside 0..{self.n - 1}")
                if j in seen:
                    raise ValueError(f"sources: joint {j} comes from two sources")
                seen.add(j)
        if seen != set(range(self.n)):
            raise ValueError(f"sources: joints {sorted(set(range(self.n)) - seen)} come from no source")
        if self.max_age_s <= 0:
            raise ValueError("max_age_s: must be > 0")


class JointMerge:
    def __init__(self, cfg: JointMergeConfig, bus):
        from hhr import msgs
        from hhr.bus import StatusReporter
        self.cfg, self.bus, self.msgs = cfg, bus, msgs
        self.status = StatusReporter(bus, cfg.process)
        self.latest: dict[str, msgs.joint_state2_t] = {}
        for k, s in enumerate(cfg.sources):
            bus.subscribe(s.channel, msgs.joint_state2_t, lambda m, s=s, k=k: self.on_state(s, k == 0, m))

    def _hold(self, channel: str, why: str, utime: int) -> None:
        """No output: ``channel``'s state is missing or too old (counted, named in RIG_STATUS)."""
        self.status.count(f"held_{channel}")
        self.status.message = f"{channel}: {why}"
        self.status.maybe_publish(utime)

    def on_state(self, src: Source, is_clock: bool, m: msgs.joint_state2_t):
        n = len(src.joints)
        if m.n != n or len(m.angle) != n or len(m.vel) != n:
            return self._reject(f"{src.channel}: {m.n} joints, expected {n}")
        if not all(math.isfinite(x) for x in (*m.angle, *m.vel)):
            return self._reject(f"{src.channel}: non-finite angle or velocity")
        self.latest[src.channel] = m
        if not is_clock:
            self.status.maybe_publish(m.utime)  # reports go on while the clock source is silent
            return
        out = self.msgs.joint_state2_t()
        out.utime, out.n = m.utime, self.cfg.n
        angle, vel = [0.0] * self.cfg.n, [0.0] * self.cfg.n
        for s in self.cfg.sources:
            x = self.latest.get(s.channel)
            if x is None:
                return self._hold(s.channel, "nothing heard yet", m.utime)
            age_s = (m.utime - x.utime) * 1e-6
            if age_s > self.cfg.max_age_s:
                return self._hold(s.channel, f"{age_s * 1e3:.0f} ms old (max {self.cfg.max_age_s * 1e3:.0f})", m.utime)
            for i, j in enumerate(s.joints):
                angle[j], vel[j] = x.angle[i], x.vel[i]
        out.angle, out.vel = angle, vel
        self.bus.publish(self.cfg.output, out)
        self.status.count("joint_state_out")
        if self.status.message.startswith(tuple(s.channel for s in self.cfg.sources)):
            self.status.message = ""
        self.status.maybe_publish(m.utime)

    def _reject(self, why: str):
        self.status.count("inputs_rejected")
        self.status.message = why
        if self.status.counters["inputs_rejected"] == 1:
            print(f"{self.cfg.process}: {why} (counting further ones)", file=sys.stderr)


def main(argv=None, bus=None) -> int:
    from hhr import process
    ap = process.parser("hhr-joint-merge", __doc__, config_help="TOML config (e.g. config/robots/five_axis_joints.toml)")
    return process.main("hhr-joint-merge", ap, run, argv, bus)


def run(proc, a) -> int:
    cfg = cfgmod.load(JointMergeConfig, a.config, a.set)
    bus = proc.open_bus(a.lcm_url, name=cfg.process)
    merge = JointMerge(cfg, bus)
    print(f"hhr-joint-merge: {' + '.join(s.channel for s in cfg.sources)} -> {cfg.output}", flush=True)
    rc = proc.run(bus, merge.status, timeout_s=0.5)
    del merge
    return rc


if __name__ == "__main__":
    sys.exit(main())
