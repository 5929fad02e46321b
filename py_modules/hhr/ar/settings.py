"""Configuration of the alignment rig: ``config/alignment.toml`` as typed dataclasses.

``[align]`` configures ``hhr-align`` (and ``hhr align calibrate``), ``[sim]``
configures ``hhr-sim-headset``. Both load the whole file, so one bad key is
reported whichever process reads it first.
"""
from __future__ import annotations

import dataclasses
import math

import hhr
from hhr.ar.align import ROBUST_LOSSES, AlignerParams
from hhr.ar.sim import WalkParams

DEFAULT_CONFIG = hhr.REPO_ROOT / "config" / "alignment.toml"


@dataclasses.dataclass
class AlignSection(AlignerParams):
    vo_channel: str = "HEADSET_VO"
    mocap_channel: str = "MOCAP_HEADSET"
    out_channel: str = "AR_ALIGNMENT"
    status_channel: str = "RIG_STATUS"
    publish_hz: float = 10.0            # AR_ALIGNMENT while tracking (the viewer redraws at its own rate)

    def validate(self):
        if self.n_samples < 20:
            raise ValueError(f"n_samples must be >= 20 (13 unknowns, 6 residuals a pair), got {self.n_samples}")
        if self.holdoff_m < 0:
            raise ValueError(f"holdoff_m must be >= 0, got {self.holdoff_m}")
        if not 0 < self.filter_f <= 1:
            raise ValueError(f"filter_f must be in (0, 1], got {self.filter_f}")
        for name in ("pos_sigma_m", "rot_sigma_rad", "f_scale", "max_offset_s", "max_gap_s",
                     "buffer_s", "collect_window_s", "publish_hz"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.loss not in ROBUST_LOSSES:
            raise ValueError(f"loss {self.loss!r}: expected one of {', '.join(ROBUST_LOSSES)}")
        if (self.known_marker_pos is None) != (self.known_marker_quat is None):
            raise ValueError("known_marker_pos and known_marker_quat go together: give both or neither")
        if self.known_marker_quat is not None:
            nq = math.sqrt(sum(q * q for q in self.known_marker_quat))
            if abs(nq - 1) > 1e-3:
                raise ValueError(f"known_marker_quat has norm {nq:.4g}, expected 1 (w, x, y, z)")
        if abs(self.known_time_offset_s) > self.max_offset_s:
            raise ValueError(f"known_time_offset_s {self.known_time_offset_s} is outside ±max_offset_s")

    def aligner_params(self) -> AlignerParams:
        names = {f.name for f in dataclasses.fields(AlignerParams)}
        return AlignerParams(**{k: v for k, v in dataclasses.asdict(self).items() if k in names})


@dataclasses.dataclass
class SimSection(WalkParams):
    seed: int = 1
    duration_s: float = 0.0             # 0: walk until stopped
    speed: float = 1.0                  # times real time
    start_utime: int = 1_000_000_000    # bus time of the walk's start, us
    body: str = "HEADSET"
    vo_channel: str = "HEADSET_VO"
    mocap_channel: str = "MOCAP_HEADSET"
    truth_channel: str = "TRUTH_ALIGNMENT"
    status_channel: str = "RIG_STATUS"
    truth_hz: float = 10.0
    latency_jitter_s: float = 0.001     # 1 sigma on both streams' arrival times

    def validate(self):
        super().validate()
        if self.duration_s < 0:
            raise ValueError(f"duration_s must be >= 0, got {self.duration_s}")
        if not 0 < self.speed <= 100:
            raise ValueError(f"speed must be in (0, 100], got {self.speed}")
        if self.truth_hz <= 0:
            raise ValueError(f"truth_hz must be > 0, got {self.truth_hz}")
        if self.latency_jitter_s < 0:
            raise ValueError(f"latency_jitter_s must be >= 0, got {self.latency_jitter_s}")


@dataclasses.dataclass
class AlignmentConfig:
    align: AlignSection = dataclasses.field(default_factory=AlignSection)
    sim: SimSection = dataclasses.field(default_factory=SimSection)
