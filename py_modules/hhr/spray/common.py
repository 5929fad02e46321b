"""Shared pieces of the two spray processes: argument parsing, target loading, message checks."""
from __future__ import annotations

import argparse
import math
from bisect import bisect_right

import numpy as np

from hhr.config import ConfigError
from hhr.rotation import quat_to_matrix

from . import config as C
from .mesh import Target, load_target


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    """hhr.process.parser with the spray config's default and examples."""
    from hhr import process
    return process.parser(prog, description, raw_description=False,
                          config_help="spray config TOML (default: config/spray.toml of the repo)",
                          set_example="process.mode=semi (robot keys: robot.stroke_m=...)")


# The patterns a study's task can ask for by $HHR_SPRAY_PATTERN, and the target
# each one sprays: the benchmark's plate (where config/sim/spray.toml sweeps),
# and the three patterns of fig. 7.3 on the mannequin torso, placed where
# config/spray.toml puts the torso (target.pos_m, target.quat; the study's world
# config/sim/spray-torso.toml sweeps in front of it). (mesh, position or None =
# the config's target placement.)
RIG_PATTERNS = {
    "plate": ("plate", [0.5, 0.0, 1.0]),
    "area": ("torso-area", None),        # fig. 7.3 a: area fill
    "strips": ("torso-strips", None),    # b: detailed strips
    "patches": ("torso-spots", None),    # c: small isolated areas
}


def open_process(proc, args):
    """(config, target in the world, bus, status reporter) for a spray process; ConfigError (exit 2)
    for a config or target that cannot be used."""
    try:
        cfg = load_config(args.config, args.set)
        target = world_target(cfg)
    except ConfigError:
        raise
    except ValueError as e:       # a target mesh that cannot be used
        raise ConfigError(str(e)) from e
    bus = proc.open_bus(args.lcm_url)
    return cfg, target, bus, proc.status(bus, channel=cfg.channels.status)


def rejected(status, counter: str, channel: str, why: str | None) -> bool:
    """Count and report a message check_state/check_joint found wrong; True if it was."""
    if not why:
        return False
    status.count(counter)
    status.message = f"{channel}: {why}"
    return True


def load_config(config: str | None = None, overrides=()) -> C.SprayConfig:
    """The config file plus --set overrides. $HHR_SPRAY_PATTERN (set by a study's
    task) picks the target, after the overrides: the rig's default target (the
    plate, in procman/spray-sim.procman) gives way to the pattern the trial asks
    for. A name not in RIG_PATTERNS is refused loudly rather than silently
    spraying another target."""
    import os
    path = config if config is not None else default_config_path()
    given = list(overrides)
    pattern = os.environ.get("HHR_SPRAY_PATTERN")
    if pattern:
        given += pattern_overrides(pattern, path, list(overrides))
    return C.load(path, given)


def default_config_path():
    from hhr import REPO_ROOT
    return REPO_ROOT / "config" / "spray.toml"


def pattern_overrides(pattern: str, path=None, overrides=()) -> list[str]:
    """The --set overrides that make the target the named rig pattern."""
    if pattern not in RIG_PATTERNS:
        raise ConfigError(f"$HHR_SPRAY_PATTERN={pattern!r}: the spray rig runs {', '.join(RIG_PATTERNS)}")
    mesh, pos = RIG_PATTERNS[pattern]
    out = [f"target.mesh={mesh}"]
    if pos is None:
        # the config file's own placement of the torso, not a --set meant for the plate
        base = C.load(path or default_config_path(), [o for o in overrides if not o.startswith("target.")])
        pos = base.target.pos_m
        out.append(f"target.quat=[{', '.join(repr(float(x)) for x in base.target.quat)}]")
    out.append(f"target.pos_m=[{', '.join(repr(float(x)) for x in pos)}]")
    return out


def pattern_target(pattern: str, path=None) -> Target:
    """The rig pattern's target in the world, as hhr-paint and the planner load it."""
    p = path or default_config_path()
    return world_target(C.load(p, pattern_overrides(pattern, p)))


def world_target(cfg: C.SprayConfig) -> Target:
    t = load_target(cfg.target.mesh, cfg.target.edge_m, cfg.target.required or None)
    w = t.transformed(quat_to_matrix(cfg.target.quat), np.array(cfg.target.pos_m))
    w.name = t.name
    return w


def check_state(msg) -> str | None:
    """Why a state2_t cannot be used, or None."""
    vals = list(msg.pos) + list(msg.quat) + list(msg.vel)
    if not all(math.isfinite(v) for v in vals):
        return "non-finite pos/quat/vel"
    if abs(math.sqrt(sum(q * q for q in msg.quat)) - 1) > 1e-3:
        return f"quat not unit (norm {math.sqrt(sum(q * q for q in msg.quat)):.4f})"
    return None


def check_joint(msg, index: int) -> str | None:
    if msg.n <= index:
        return f"joint_state2_t.n = {msg.n}, need joint index {index}"
    if not (math.isfinite(msg.angle[index]) and math.isfinite(msg.vel[index])):
        return "non-finite carriage position/speed"
    return None


class Timeline:
    """Piecewise-constant or linear values over bus time (valve state, carriage position)."""

    def __init__(self, keep_s: float = 5.0):
        self.t: list[int] = []
        self.v: list[float] = []
        self.keep_us = int(keep_s * 1e6)

    def add(self, utime: int, value: float):
        if self.t and utime < self.t[-1]:
            # out of order: insert in place
            i = bisect_right(self.t, utime)
            self.t.insert(i, utime)
            self.v.insert(i, value)
        else:
            self.t.append(utime)
            self.v.append(value)
        cut = bisect_right(self.t, self.t[-1] - self.keep_us) - 1
        if cut > 0:
            del self.t[:cut], self.v[:cut]

    def replace_after(self, utime: int):
        """Drop every entry later than utime (a new valve schedule replaces pending events)."""
        i = bisect_right(self.t, utime)
        del self.t[i:], self.v[i:]

    def step(self, utime: float, default=0.0) -> float:
        i = bisect_right(self.t, utime) - 1
        return self.v[i] if i >= 0 else default

    def linear(self, utime: float, default=0.0) -> float:
        if not self.t:
            return default
        i = bisect_right(self.t, utime)
        if i == 0:
            return self.v[0]
        if i == len(self.t):
            return self.v[-1]
        t0, t1 = self.t[i - 1], self.t[i]
        a = (utime - t0) / (t1 - t0) if t1 > t0 else 1.0
        return self.v[i - 1] + a * (self.v[i] - self.v[i - 1])


__all__ = ["parser", "open_process", "rejected", "load_config", "world_target", "check_state", "check_joint", "Timeline", "ConfigError"]
