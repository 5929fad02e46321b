"""The drawing planner's configuration (config/drawing.toml): the task, its plane, the reach,
the planner and the channels.

A library, not the planner's main: the planner (``hhr.drawing.process``), the simulated person
who sees the design (``hhr.sim.person``), the drawing report and the study's time estimate all
read a drawing config through ``load_config``.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hhr import REPO_ROOT
from hhr import config as hconfig
from hhr.drawing.planner import PlannerConfig
from hhr.drawing.task import SVG_M_PER_PX, PHRASES, Task, WorkPlane, load_svg, phrase_task

DEFAULT_CONFIG = REPO_ROOT / "config" / "drawing.toml"


@dataclass
class PlaneConfig:
    """The work plane in the world: origin and its x, y axes (normal = x cross y, toward the pen)."""
    origin: list[float] = field(default_factory=lambda: [0.6, 0.2, 0.0])
    ex: list[float] = field(default_factory=lambda: [0.0, -1.0, 0.0])
    ey: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])

    def validate(self):
        for k in ("origin", "ex", "ey"):
            if len(getattr(self, k)) != 3:
                raise ValueError(f"{k} needs 3 values")
        WorkPlane(self.origin, self.ex, self.ey)


@dataclass
class TaskConfig:
    """What to draw: an SVG file, or else one of the built-in phrases (or any text)."""
    svg: str = ""                    # path of an SVG (relative to the repo), overrides phrase
    svg_m_per_unit: float = SVG_M_PER_PX
    phrase: str = PHRASES[0]
    cap_height_m: float = 0.05       # letter height of the phrase
    offset_m: list[float] = field(default_factory=lambda: [0.0, 0.0])  # placement on the plane

    def validate(self):
        if self.cap_height_m <= 0 or self.svg_m_per_unit <= 0:
            raise ValueError("cap_height_m and svg_m_per_unit must be > 0")
        if len(self.offset_m) != 2:
            raise ValueError("offset_m needs 2 values")


@dataclass
class ReachConfig:
    # Offset from the body (IMU) origin to the centre of the pen tip's reach
    # sphere, body frame, m: the delta stage's envelope centre plus the pen.
    body_to_centre_m: list[float] = field(default_factory=lambda: [0.0, 0.0, -0.15])
    # "model": FK of JOINT_STATE composed with STATE_ROBOT; "target": the last target
    # clamped to the reach; "truth": ORACLE, the simulator's TRUTH_TIP (comparison only)
    tip_source: str = "model"
    tip_timeout_s: float = 0.05     # a JOINT_STATE (or oracle TRUTH_TIP) older than this (bus time) is not used
    settle_s: float = 0.3           # the pose STATUS_OK this long before the robot counts as ready
    geometry: str = "config/robots/five_axis.toml"  # the robot's geometry, for the model's FK (repo-relative)

    def validate(self):
        if len(self.body_to_centre_m) != 3:
            raise ValueError("body_to_centre_m needs 3 values")
        if self.tip_source not in ("model", "target", "truth"):
            raise ValueError(f"tip_source {self.tip_source!r}: expected model, target or truth (oracle)")
        if not self.tip_timeout_s > 0:
            raise ValueError("tip_timeout_s must be > 0")
        if self.settle_s < 0:
            raise ValueError("settle_s must be >= 0")


@dataclass
class Channels:
    state: str = "STATE_ROBOT"
    joint_state: str = "JOINT_STATE"   # the robot's measured joints (alpha1..3, pitch, yaw)
    tip: str = "TRUTH_TIP"             # read only by the oracle, reach.tip_source = "truth"
    ee_target: str = "EE_TARGET"
    progress: str = "LINE_PROGRESS"
    status: str = "RIG_STATUS"


@dataclass
class DrawingConfig:
    task: TaskConfig = field(default_factory=TaskConfig)
    plane_: PlaneConfig = field(default_factory=PlaneConfig)
    reach: ReachConfig = field(default_factory=ReachConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    channels: Channels = field(default_factory=Channels)

    def plane(self) -> WorkPlane:
        p = self.plane_
        return WorkPlane(np.asarray(p.origin, float), np.asarray(p.ex, float), np.asarray(p.ey, float))

    def planner_for(self, mode: str) -> PlannerConfig:
        c = copy.deepcopy(self.planner)
        c.mode = mode
        c.validate()
        return c

    def build_task(self, root: Path | None = None) -> Task:
        t = self.task
        if t.svg:
            p = Path(t.svg)
            if not p.is_absolute() and root is not None:
                p = root / p
            return load_svg(p, t.svg_m_per_unit, t.offset_m, plane=self.plane())
        return phrase_task(t.phrase, t.cap_height_m, plane=self.plane(), origin_m=tuple(t.offset_m))


def load_config(path, overrides=()) -> DrawingConfig:
    """Load config/drawing.toml; its [plane] table maps to the ``plane_`` field."""
    data, where = hconfig.load_data(path, overrides)
    if "plane" in data:
        data["plane_"] = data.pop("plane")
    return hconfig.from_dict(DrawingConfig, data, where)
