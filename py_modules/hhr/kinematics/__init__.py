"""Kinematics helpers in numpy: robot-frame calibration (thesis eq. 3.1-3.7
and the SVD method of ch. 4.2), a forward model of the five-axis robot and
the single-axis gantry map.

The real-time inverse kinematics live in C++ (c_modules/ik, ``hhr-ik``); this
package holds the offline maths and an independent forward model that tests
and tools use to check what ``hhr-ik`` commands.
"""
from hhr.kinematics.calibration import (
    CalibrationResult,
    matrix_to_pose,
    matrix_to_rpy_deg,
    nozzle_frame_from_markers,
    pose_to_matrix,
    rpy_deg_to_matrix,
    svd_alignment,
)
from hhr.kinematics.five_axis import FiveAxisGeometry, delta_forward, five_axis_forward, tip_in_body
from hhr.kinematics.single_axis import GantryMap, gantry_map, load_T_body_nozzle

__all__ = [
    "CalibrationResult", "matrix_to_pose", "matrix_to_rpy_deg", "nozzle_frame_from_markers", "pose_to_matrix",
    "rpy_deg_to_matrix", "svd_alignment", "FiveAxisGeometry", "delta_forward", "five_axis_forward", "tip_in_body",
    "GantryMap", "gantry_map", "load_T_body_nozzle",
]
