"""Function specs: the symbolic results, named and shaped, ready to emit.

A ``FunctionSpec`` is what every emitter sees: ordered input symbols and
output expressions (row-major), with names, shapes and units. The same name
is used in the C symbol (``<robot>_<name>``), the CasADi Function, the
manifest and the runtime method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import sympy as sp

from . import kinematics as kin
from .model import RobotModel


@dataclass(frozen=True)
class Arg:
    """One argument. ``values`` holds symbols (inputs) or expressions (outputs),
    flattened row-major to ``prod(shape)`` entries."""

    name: str
    shape: tuple[int, ...]
    unit: str
    doc: str
    values: tuple[sp.Expr, ...]

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def storage(self) -> str:
        if len(self.shape) == 1:
            return "vector"
        dims = " x ".join(str(s) for s in self.shape)
        return f"{dims}, row-major (C order)"


@dataclass(frozen=True)
class FunctionSpec:
    name: str
    doc: str
    inputs: tuple[Arg, ...]
    outputs: tuple[Arg, ...]


def _flat(matrices: list[sp.Matrix]) -> tuple[sp.Expr, ...]:
    """Row-major entries of a list of matrices, concatenated."""
    return tuple(e for m in matrices for e in m)  # sympy iterates row-major


def joint_unit(model: RobotModel) -> str:
    units = {j.unit for j in model.joints}
    if len(units) == 1:
        return units.pop()
    return "rad (revolute) or m (prismatic): " + ", ".join(f"{j.name} {j.unit}" for j in model.joints)


def q_arg(model: RobotModel, q: list[sp.Symbol]) -> Arg:
    names = ", ".join(j.name for j in model.joints)
    return Arg("q", (model.dof,), joint_unit(model), f"joint coordinates ({names})", tuple(q))


def kinematics_functions(model: RobotModel) -> list[FunctionSpec]:
    """``tool_pose``, ``jacobian`` and ``link_poses`` of a model."""
    q = kin.joint_symbols(model)
    n = model.dof
    frames = kin.link_transforms(model, q)
    base_T_tool = frames[-1] * kin.pose_matrix(model.tool)
    jac = kin.geometric_jacobian(model, q, point=base_T_tool[:3, 3])
    q_in = q_arg(model, q)
    return [
        FunctionSpec(
            "tool_pose",
            "Pose of the tool frame in the base frame.",
            (q_in,),
            (Arg("base_T_tool", (4, 4), "m (translation column), 1 (rotation)",
                 "homogeneous transform base_T_tool", _flat([base_T_tool])),),
        ),
        FunctionSpec(
            "jacobian",
            "Geometric Jacobian of the tool origin in the base frame: rows (v; omega).",
            (q_in,),
            (Arg("base_J_tool", (6, n), "m/s and rad/s per unit joint rate",
                 "rows 0-2 linear velocity of the tool origin, rows 3-5 angular velocity, "
                 "both in base axes", _flat([jac])),),
        ),
        FunctionSpec(
            "link_poses",
            "Pose of every DH link frame 1..n in the base frame (for drawing and link-level checks).",
            (q_in,),
            (Arg("base_T_link", (n, 4, 4), "m (translation column), 1 (rotation)",
                 "base_T_link[i] is the frame of link i+1", _flat(frames[1:])),),
        ),
    ]
