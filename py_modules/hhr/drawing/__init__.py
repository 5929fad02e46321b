"""Drawing with the five-axis hand-held robot (thesis ch. 8): strategic plan (task),
the line store on the octree of line end points, the tactical planners (Algorithm 6),
the planner's config and its main.

The octree is a C++ extension (``c_modules/octree``, pybind11) that the
top-level CMake build places in ``build/python``; the leaf module :mod:`hhr.octree`
finds it there (or on ``$HHR_PYTHON_EXT``). The closed-loop simulation of the task is
:mod:`hhr.sim.drawing` (simulated worlds live in ``hhr.sim``).
"""
from hhr.drawing.task import (PHRASES, Line, Progress, Task, WorkPlane, load_svg, phrase_task,
                              text_task)

__all__ = ["PHRASES", "Line", "Progress", "Task", "WorkPlane", "load_svg", "phrase_task", "text_task"]
