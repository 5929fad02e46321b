"""Finding the C++ extensions (pybind11) that the top-level CMake builds into ``build/python``.

A leaf module: ``hhr.octree`` (``hhr_octree_ext``) and the spray planner (``hhr_spray_ext``)
load theirs here. An extension is found, in order, on ``$HHR_PYTHON_EXT`` (a folder), in
``<repo>/build/python`` (the package is installed editable, so this file is
``<repo>/py_modules/hhr/extensions.py``), or on ``sys.path``.
"""
from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from types import ModuleType


def load(module: str, what: str, instead: str = "") -> ModuleType:
    """Import the extension ``module``; an ImportError that says ``what`` is missing, where it
    was looked for, and ``instead`` (what else to do, e.g. a reference implementation)."""
    candidates = []
    if os.environ.get("HHR_PYTHON_EXT"):
        candidates.append(Path(os.environ["HHR_PYTHON_EXT"]))
    candidates.append(Path(__file__).resolve().parents[2] / "build" / "python")
    for c in reversed(candidates):      # each insert goes in front: the first candidate ends up first
        if c.is_dir() and str(c) not in sys.path:
            sys.path.insert(0, str(c))
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise ImportError(
            f"{what} {module} is not built; run `make build` "
            f"(looked in {', '.join(map(str, candidates))} and sys.path){', ' + instead if instead else ''}: {e}") from e
