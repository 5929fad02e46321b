"""The spray rig (thesis ch. 6, 7.3): target meshes, the paint model, the receding-horizon planner.

Math lives in plain functions over numpy arrays (mesh, raycast, spray, planner,
render); the LCM loops are thin process modules (paint_process, planner_process).
"""
from .mesh import MeshError, Target, cube_target, load_mesh, load_target, plane_target, remesh, torso_target
from .spray import Nozzle, deposit_rays, expected_density, metrics, spray_directions, step_score, task_score

__all__ = ["MeshError", "Target", "cube_target", "load_mesh", "load_target", "plane_target", "remesh",
           "torso_target", "Nozzle", "deposit_rays", "expected_density", "metrics", "spray_directions",
           "step_score", "task_score"]
