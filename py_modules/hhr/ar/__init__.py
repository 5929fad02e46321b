"""AR alignment (thesis ch. 4): the SVD method, the time series method, online tracking.

The math lives in ``hhr.ar.align`` (plain numpy functions), the simulated
headset in ``hhr.ar.sim``; ``hhr.ar.process`` (``hhr-align``) and
``hhr.ar.sim_process`` (``hhr-sim-headset``) are the thin LCM processes.
"""
# (One BLAS thread: the package `hhr` sets OPENBLAS_NUM_THREADS=1 for every process; a
# multi-threaded BLAS had made a 50 ms solve here take 0.5-2 s on a shared 2-core machine.)
from hhr.ar.align import (  # noqa: F401  (re-exports)
    AlignmentError, Calibration, DegenerateError, OnlineAligner, PoseSeries, RigidFit,
    WorldOffsetFilter, calibrate, estimate_time_offset, fit_rigid, holdoff_select, inv_T, make_T,
    model_pose, transform_error, world_offset,
)

__all__ = [
    "AlignmentError", "Calibration", "DegenerateError", "OnlineAligner", "PoseSeries", "RigidFit",
    "WorldOffsetFilter", "calibrate", "estimate_time_offset", "fit_rigid", "holdoff_select", "inv_T",
    "make_T", "model_pose", "transform_error", "world_offset",
]
