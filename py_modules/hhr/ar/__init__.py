"""AR alignment (thesis ch. 4): the SVD method, the time series method, online tracking.

The math lives in ``hhr.ar.align`` (plain numpy functions), the simulated
headset in ``hhr.ar.sim``; ``hhr.ar.process`` (``hhr-align``) and
``hhr.ar.sim_process`` (``hhr-sim-headset``) are the thin LCM processes.
"""
from hhr.ar.align import (  # noqa: F401  (re-exports)
    AlignmentError, Calibration, DegenerateError, OnlineAligner, PoseSeries, RigidFit,
    WorldOffsetFilter, calibrate, estimate_time_offset, fit_rigid, holdoff_select, inv_T, make_T,
    pos_quat_from_T, T_from_pos_quat, transform_error, world_offset,
)

__all__ = [
    "AlignmentError", "Calibration", "DegenerateError", "OnlineAligner", "PoseSeries", "RigidFit",
    "WorldOffsetFilter", "calibrate", "estimate_time_offset", "fit_rigid", "holdoff_select", "inv_T",
    "make_T", "pos_quat_from_T", "T_from_pos_quat", "transform_error", "world_offset",
]
