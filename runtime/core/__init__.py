"""The lightweight runtime: load a generated robot, compile and cache its C, call it from numpy (or CasADi)."""

from .build import CacheError, CompileError, LockTimeoutError
from .manifest import ManifestError
from .robot import FunctionInfo, JointInfo, Robot, check_input, find_generated, load
from .spatial import pose, rotation_rpy, rpy_from_matrix

__all__ = ["CacheError", "CompileError", "FunctionInfo", "JointInfo", "LockTimeoutError", "ManifestError", "Robot",
           "check_input", "find_generated", "load", "pose", "rotation_rpy", "rpy_from_matrix"]
