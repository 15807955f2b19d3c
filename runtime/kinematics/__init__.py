"""Kinematics tools on a loaded robot: velocity kinematics, numeric IK (LM), the closed-form IK of 7-DOF S-R-S arms."""

from . import ik, ik_analytic, velocity
from .ik import IKResult
from .ik_analytic import AnalyticIK, Geometry, IKError, IKSolution
from .velocity import Measures, resolved_rate

__all__ = ["AnalyticIK", "Geometry", "IKError", "IKResult", "IKSolution", "Measures", "ik", "ik_analytic",
           "resolved_rate", "velocity"]
