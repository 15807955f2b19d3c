"""Function specs: the symbolic results, named and shaped, ready to emit.

A ``FunctionSpec`` is what every emitter sees: ordered input symbols and
output expressions (row-major), with names, shapes and units. The same name
is used in the C symbol (``<robot>_<name>``), the CasADi Function, the
manifest and the runtime method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import symengine as se

from .kinematics import Chain, TrigSymbol
from .model import RobotModel

Expr = se.Basic


@dataclass(frozen=True)
class Arg:
    """One argument. ``values`` holds symbols (inputs) or expressions (outputs),
    flattened row-major to ``prod(shape)`` entries."""

    name: str
    shape: tuple[int, ...]
    unit: str
    doc: str
    values: tuple[Expr, ...]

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
    """A function to emit.

    ``trig`` declares the sin/cos symbols the expressions may use. Usually the
    outputs are expressions of the inputs, all sharing one CSE. A function
    that ends in a scalar algorithm (forward dynamics: an LDLᵀ solve) gives a
    ``prelude`` (symbol, expression) — CSE'd together — then ``steps``
    evaluated one by one in order, and outputs in terms of those.
    """

    name: str
    doc: str
    inputs: tuple[Arg, ...]
    outputs: tuple[Arg, ...]
    trig: tuple[TrigSymbol, ...] = ()
    prelude: tuple[tuple[se.Symbol, Expr], ...] = ()
    steps: tuple[tuple[se.Symbol, Expr], ...] = ()


def flat(matrices: list[se.DenseMatrix]) -> tuple[Expr, ...]:
    """Row-major entries of a list of matrices, concatenated."""
    return tuple(m[r, c] for m in matrices for r in range(m.rows) for c in range(m.cols))


def joint_unit(model: RobotModel) -> str:
    units = {j.unit for j in model.joints}
    if len(units) == 1:
        return units.pop()
    return "rad (revolute) or m (prismatic): " + ", ".join(f"{j.name} {j.unit}" for j in model.joints)


def q_arg(model: RobotModel, q: list[se.Symbol]) -> Arg:
    names = ", ".join(j.name for j in model.joints)
    return Arg("q", (model.dof,), joint_unit(model), f"joint coordinates ({names})", tuple(q))


def kinematics_functions(chain: Chain) -> list[FunctionSpec]:
    """``tool_pose``, ``jacobian`` and ``link_poses`` of a chain."""
    model = chain.model
    n = model.dof
    base_T_tool = chain.base_T_tool
    point = se.DenseMatrix([base_T_tool[0, 3], base_T_tool[1, 3], base_T_tool[2, 3]])
    jac = chain.jacobian(point)
    q_in = q_arg(model, chain.q)
    trig = tuple(chain.trig)
    return [
        FunctionSpec(
            "tool_pose",
            "Pose of the tool frame in the base frame.",
            (q_in,),
            (Arg("base_T_tool", (4, 4), "m (translation column), 1 (rotation)",
                 "homogeneous transform base_T_tool", flat([base_T_tool])),),
            trig,
        ),
        FunctionSpec(
            "jacobian",
            "Geometric Jacobian of the tool origin in the base frame: rows (v; omega).",
            (q_in,),
            (Arg("base_J_tool", (6, n), "m/s and rad/s per unit joint rate",
                 "rows 0-2 linear velocity of the tool origin, rows 3-5 angular velocity, "
                 "both in base axes", flat([jac])),),
            trig,
        ),
        FunctionSpec(
            "link_poses",
            "Pose of every DH link frame 1..n in the base frame (for drawing and link-level checks).",
            (q_in,),
            (Arg("base_T_link", (n, 4, 4), "m (translation column), 1 (rotation)",
                 "base_T_link[i] is the frame of link i+1", flat(chain.frames[1:])),),
            trig,
        ),
    ]
