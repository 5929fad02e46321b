"""AR alignment (thesis ch. 4): the SVD method, the time series method, online tracking.

The math lives in ``hhr.ar.align`` (plain numpy functions), the simulated
headset in ``hhr.ar.sim``; ``hhr.ar.process`` (``hhr-align``) and
``hhr.ar.sim_process`` (``hhr-sim-headset``) are the thin LCM processes.
"""
import os as _os

# The least-squares problems here are small (thousands of rows, 13 columns): a
# multi-threaded BLAS only adds thread contention, which on a shared 2-core
# machine made a 50 ms solve take 0.5-2 s. One thread unless the user says otherwise;
# effective only when numpy is first imported through this package.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from hhr.ar.align import (  # noqa: E402, F401  (re-exports)
    AlignmentError, Calibration, DegenerateError, OnlineAligner, PoseSeries, RigidFit,
    WorldOffsetFilter, calibrate, estimate_time_offset, fit_rigid, holdoff_select, inv_T, make_T,
    model_pose, transform_error, world_offset,
)

__all__ = [
    "AlignmentError", "Calibration", "DegenerateError", "OnlineAligner", "PoseSeries", "RigidFit",
    "WorldOffsetFilter", "calibrate", "estimate_time_offset", "fit_rigid", "holdoff_select", "inv_T",
    "make_T", "model_pose", "transform_error", "world_offset",
]
