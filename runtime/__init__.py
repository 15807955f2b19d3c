"""armgen.runtime: load generated robots and call them from numpy.

Never imports SymPy (a test checks it): the runtime needs only numpy, a C
compiler or CasADi, and the files under ``generated/``.

    >>> import armgen.runtime as rt
    >>> robot = rt.load("welding7")
    >>> robot.tool_pose([0, 0, 0, 0, 0, 0, 0])[:3, 3]
    array([1.4, 0. , 0.8])
"""

from .build import CompileError
from .robot import FunctionInfo, JointInfo, Robot, load

__all__ = ["CompileError", "FunctionInfo", "JointInfo", "Robot", "load"]
