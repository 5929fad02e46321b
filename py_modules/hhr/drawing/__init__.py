"""Drawing with the five-axis hand-held robot (thesis ch. 8): strategic plan (task),
the octree of line end points, the tactical planners (Algorithm 6) and a
closed-loop simulation harness.

The octree is a C++ extension (``c_modules/octree``, pybind11) that the
top-level CMake build places in ``build/python``; :mod:`hhr.drawing.octree`
finds it there (or on ``$HHR_PYTHON_EXT``) and re-exports it.
"""
from hhr.drawing.task import (PHRASES, Line, Progress, Task, WorkPlane, load_svg, phrase_task,
                              text_task)

__all__ = ["PHRASES", "Line", "Progress", "Task", "WorkPlane", "load_svg", "phrase_task", "text_task"]
