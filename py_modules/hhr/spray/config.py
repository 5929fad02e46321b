"""Configuration of the spray processes: config/spray.toml plus the robot file
config/robots/single_axis_spray.toml (geometry of the single-axis robot)."""
from __future__ import annotations

import dataclasses
from typing import Sequence
from pathlib import Path

import numpy as np

from hhr.rotation import quat_to_matrix

from hhr import config as hcfg

from .planner import PlannerConfig
from .spray import Nozzle


@dataclasses.dataclass
class RobotConfig:
    """The single-axis spraying robot (thesis ch. 3.2): a carriage on a gantry along
    the body y axis carries the nozzle, which sprays along body +x."""
    name: str = "single_axis_spray"
    nozzle_axis_body: list[float] = dataclasses.field(default_factory=lambda: [1.0, 0.0, 0.0])
    gantry_axis_body: list[float] = dataclasses.field(default_factory=lambda: [0.0, 1.0, 0.0])
    gantry_origin_body_m: list[float] = dataclasses.field(default_factory=lambda: [0.10, 0.0, 0.0])
    stroke_m: float = 0.15
    joint_index: int = 0
    max_speed_mps: float = 0.3

    def validate(self):
        for k in ("nozzle_axis_body", "gantry_axis_body", "gantry_origin_body_m"):
            if len(getattr(self, k)) != 3:
                raise ValueError(f"{k} must have 3 values")
        a, g = np.array(self.nozzle_axis_body), np.array(self.gantry_axis_body)
        if abs(np.linalg.norm(a) - 1) > 1e-6 or abs(np.linalg.norm(g) - 1) > 1e-6:
            raise ValueError("nozzle_axis_body and gantry_axis_body must be unit vectors")
        if abs(a @ g) > 1e-6:
            raise ValueError("nozzle_axis_body must be perpendicular to gantry_axis_body")
        if not self.stroke_m > 0:
            raise ValueError(f"stroke_m must be > 0, got {self.stroke_m}")
        if self.joint_index < 0:
            raise ValueError("joint_index must be >= 0")

    def R_body_nozzle(self) -> np.ndarray:
        """Columns: spray axis, gantry axis, sweep axis (their cross product), in body."""
        a, g = np.array(self.nozzle_axis_body), np.array(self.gantry_axis_body)
        return np.column_stack([a, g, np.cross(a, g)])

    def nozzle_frame(self, pos, quat) -> tuple[np.ndarray, np.ndarray]:
        """(world position of the nozzle with the carriage at 0, R_world_nozzle) for a body pose."""
        R_wb = quat_to_matrix(quat)
        return np.asarray(pos, float) + R_wb @ np.array(self.gantry_origin_body_m), R_wb @ self.R_body_nozzle()


@dataclasses.dataclass
class TargetConfig:
    mesh: str = "torso-area"      # a built-in target (cube, torso-area, torso-strips, torso-spots) or a mesh file
    required: str = ""            # for a mesh file: .npy of required density per remeshed face
    edge_m: float = 0.005         # remeshing edge length for mesh files (built-ins have their own)
    pos_m: list[float] = dataclasses.field(default_factory=lambda: [0.5, 0.0, 0.8])
    quat: list[float] = dataclasses.field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])

    def validate(self):
        if len(self.pos_m) != 3 or len(self.quat) != 4 or np.linalg.norm(self.quat) < 1e-9:
            raise ValueError("pos_m needs 3 values and quat 4 (w, x, y, z, non-zero)")


@dataclasses.dataclass
class Channels:
    pose: str = "STATE_ROBOT"           # planner and paint model: estimated body pose (hhr.state2_t)
    joint_state: str = "JOINT_STATE"    # carriage position, angle[joint_index] in m (hhr.joint_state2_t)
    valve_state: str = "VALVE_STATE"    # paint model: the valve's transitions as the firmware reports them
    valve_schedule: str = "VALVE_SCHEDULE"
    truth_pose: str = "TRUTH_ROBOT"     # scorer (paint.inputs = "truth") only: true body pose
    truth_valve: str = "TRUTH_VALVE"    # scorer only: the valve as it is (hhr-sim)
    truth_paint_state: str = "TRUTH_PAINT_STATE"  # the scorer's paint; the planner's ORACLE option
    gantry_cmd: str = "GANTRY_CMD"
    trigger: str = "TRIGGER"
    paint_state: str = "PAINT_STATE"
    status: str = "RIG_STATUS"


@dataclasses.dataclass
class PaintConfig:
    rays_per_step: int = 2048     # rays per paint step: 400k rays/s at 200 Hz, ~6% of one core with Embree
    step_s: float = 0.005         # paint integration step, s of bus time (the nozzle moves ~1 mm)
    publish_hz: float = 10.0      # PAINT_STATE rate (<= 10 Hz by contract)
    valve_source: str = "state"   # "state": follow channels.valve_state; "schedule": execute VALVE_SCHEDULE itself
    max_gap_s: float = 0.25       # a longer gap between poses is not painted across (counted)
    lag_s: float = 0.02           # paint a pose once it is this old (bus time): late valve/carriage reports are in
    inputs: str = "estimate"      # "estimate": STATE_ROBOT + VALVE_STATE -> PAINT_STATE; "truth": the scorer
    seed: int = 0
    resend: int = 3               # PAINT_STATE repeats each changed cell in this many updates (hhr.paint_wire)
    refresh_s: float = 2.0        # PAINT_STATE's rolling refresh covers every cell once in this time

    def validate(self):
        if self.inputs not in ("estimate", "truth"):
            raise ValueError(f"inputs must be 'estimate' or 'truth' (the scorer), got {self.inputs!r}")
        if not 0 <= self.lag_s <= 1:
            raise ValueError(f"lag_s must be within 0..1 s, got {self.lag_s}")
        if self.valve_source not in ("state", "schedule"):
            raise ValueError(f"valve_source must be 'state' or 'schedule', got {self.valve_source!r}")
        if self.rays_per_step < 1 or not self.step_s > 0 or not 0 < self.publish_hz <= 10:
            raise ValueError("need rays_per_step >= 1, step_s > 0 and 0 < publish_hz <= 10")
        if not 1 <= self.resend <= 100 or not self.refresh_s > 0:
            raise ValueError(f"need 1 <= resend <= 100 and refresh_s > 0, got {self.resend} and {self.refresh_s}")


@dataclasses.dataclass
class ProcessConfig:
    mode: str = "auto"            # manual | semi | auto (ch. 7.3.1)
    rate_hz: float = 10.0         # decisions per second of bus time (one per layer)
    require_trigger: bool = True  # semi/auto spray only while the trigger is held (a dead man's switch)
    paint_sync: bool = True       # adopt PAINT_STATE (plus own predictions newer than it) when it matches
    # "model": PAINT_STATE, the paint model on the estimates; "truth": ORACLE, the scorer's
    # TRUTH_PAINT_STATE, for comparison only (named on stderr, in RIG_STATUS and reports)
    paint_source: str = "model"
    stale_s: float = 0.3          # pose and JOINT_STATE further apart than this -> valve shut, carriage held
    decision_budget_s: float = 0.05   # bus time a decision may take; costlier on average -> shorter horizon
    late_s: float = 0.01          # a schedule published later than this after its pose counts as late
    min_horizon_steps: int = 2    # the horizon is never shortened below this

    def validate(self):
        if self.mode not in ("manual", "semi", "auto"):
            raise ValueError(f"mode must be manual, semi or auto, got {self.mode!r}")
        if not 0 < self.rate_hz <= 100:
            raise ValueError("rate_hz must be in (0, 100]")
        if self.paint_source not in ("model", "truth"):
            raise ValueError(f"paint_source must be 'model' or 'truth' (oracle), got {self.paint_source!r}")
        if not self.decision_budget_s > 0 or not self.late_s >= 0:
            raise ValueError("decision_budget_s must be > 0 and late_s >= 0")
        if self.min_horizon_steps < 1:
            raise ValueError(f"min_horizon_steps must be >= 1, got {self.min_horizon_steps}")


@dataclasses.dataclass
class SprayConfig:
    robot_file: str = "robots/single_axis_spray.toml"   # relative to this config file's folder
    target: TargetConfig = dataclasses.field(default_factory=TargetConfig)
    nozzle: Nozzle = dataclasses.field(default_factory=Nozzle)
    planner: PlannerConfig = dataclasses.field(default_factory=PlannerConfig)
    paint: PaintConfig = dataclasses.field(default_factory=PaintConfig)
    process: ProcessConfig = dataclasses.field(default_factory=ProcessConfig)
    channels: Channels = dataclasses.field(default_factory=Channels)
    robot: RobotConfig | None = None   # filled from robot_file by load()


def load(path: str | Path | None, overrides: Sequence[str] = ()) -> SprayConfig:
    """Load config/spray.toml (or defaults) and its robot file; every value checked."""
    own = [o for o in overrides if not o.startswith("robot.")]
    rob = [o[len("robot."):] for o in overrides if o.startswith("robot.")]
    cfg = hcfg.load(SprayConfig, path, own)
    base = Path(path).parent if path is not None else hcfg_default_dir()
    rpath = Path(cfg.robot_file)
    if not rpath.is_absolute():
        rpath = base / rpath
    data_cls = _RobotFile
    cfg.robot = hcfg.load(data_cls, rpath, [f"robot.{o}" for o in rob]).robot
    if cfg.planner.gantry_span_m > cfg.robot.stroke_m + 1e-9:
        raise hcfg.ConfigError(f"{path}: planner.gantry_span_m ({cfg.planner.gantry_span_m}) exceeds the "
                               f"robot's stroke_m ({cfg.robot.stroke_m}) in {rpath}")
    return cfg


@dataclasses.dataclass
class _RobotFile:
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)


def hcfg_default_dir() -> Path:
    from hhr import REPO_ROOT
    return REPO_ROOT / "config"
