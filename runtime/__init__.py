"""armgen.runtime: load generated robots and call them from numpy.

Never imports SymPy (a test checks it): the runtime needs only numpy, a C
compiler or CasADi, and the files under ``generated/``.

    >>> import armgen.runtime as rt
    >>> robot = rt.load("welding7")
    >>> robot.tool_pose([0, 0, 0, 0, 0, 0, 0])[:3, 3]
    array([1.4, 0. , 0.8])

Sub-packages by layer (each imports only those before it; ``make lint`` checks it):
``core`` (load, Robot, build cache, spatial helpers) ← ``kinematics`` (velocity,
ik, ik_analytic) ← ``sim`` (loop, references, summaries) ← ``welding`` (seams,
planner, execution, motors) ← ``plots`` (viz, viewer, timeseries) ← ``demo``
and ``sweep`` (design studies on Dask: study, evaluate, runner, results, report) ← ``cli``.
"""

from __future__ import annotations

import importlib
from typing import Any

from .core.build import CompileError
from .core.robot import FunctionInfo, JointInfo, Robot, load

# The modules that lived flat in armgen.runtime before the layout by layer: ``from armgen.runtime import ik``
# keeps working, imported on first use (nothing here at ``import armgen.runtime``: no matplotlib, no planner).
_MOVED = {
    "build": "core.build", "manifest": "core.manifest", "robot": "core.robot", "spatial": "core.spatial",
    "ik": "kinematics.ik", "ik_analytic": "kinematics.ik_analytic", "velocity": "kinematics.velocity",
    "seams": "welding.seams", "planner": "welding.planner", "execution": "welding.execution",
    "motors": "welding.motors", "viz": "plots.viz", "viewer": "plots.viewer", "timeseries": "plots.timeseries",
}

__all__ = ["CompileError", "FunctionInfo", "JointInfo", "Robot", "load"]


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        module = importlib.import_module(f"{__name__}.{_MOVED[name]}")
        globals()[name] = module
        return module
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
