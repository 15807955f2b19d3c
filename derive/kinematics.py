"""Symbolic kinematics of a DH chain: link frames, tool pose, geometric Jacobian.

All matrices are SymPy expressions in the joint symbols ``q1..qn``. Constants
that are exactly 0 or ±1 (α, offsets and base/tool angles that are multiples
of 90°, zero lengths) enter as exact integers, so the products fold them away
before any code is emitted; other constants enter as binary-exact Floats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import sympy as sp

from .model import ElementaryStep, Joint, Pose, RobotModel

Matrix = sp.Matrix


def joint_symbols(model: RobotModel) -> list[sp.Symbol]:
    """Joint coordinates ``q1..qn`` [rad or m], in chain order."""
    return list(sp.symbols(f"q1:{model.dof + 1}", real=True))


def constant(value: float) -> sp.Expr:
    """A model number as a SymPy constant: exact when integral, else a Float."""
    if value == int(value):
        return sp.Integer(int(value))
    return sp.Float(value)


def trig(angle: float) -> tuple[sp.Expr, sp.Expr]:
    """(cos, sin) of a constant angle [rad], exact at multiples of 90°."""
    quarter = angle / (math.pi / 2)
    k = round(quarter)
    if abs(quarter - k) < 1e-12:
        return [(sp.Integer(1), sp.Integer(0)), (sp.Integer(0), sp.Integer(1)),
                (sp.Integer(-1), sp.Integer(0)), (sp.Integer(0), sp.Integer(-1))][k % 4]
    return sp.Float(math.cos(angle)), sp.Float(math.sin(angle))


def _angle(value: sp.Expr | float) -> tuple[sp.Expr, sp.Expr]:
    if isinstance(value, (int, float)):
        return trig(float(value))
    return sp.cos(value), sp.sin(value)


def rot_x(angle: sp.Expr | float) -> Matrix:
    c, s = _angle(angle)
    return Matrix([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def rot_y(angle: sp.Expr | float) -> Matrix:
    c, s = _angle(angle)
    return Matrix([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]])


def rot_z(angle: sp.Expr | float) -> Matrix:
    c, s = _angle(angle)
    return Matrix([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])


def trans(x: sp.Expr | float = 0, y: sp.Expr | float = 0, z: sp.Expr | float = 0) -> Matrix:
    def as_expr(v: sp.Expr | float) -> sp.Expr:
        return constant(v) if isinstance(v, (int, float)) else v

    return Matrix([[1, 0, 0, as_expr(x)], [0, 1, 0, as_expr(y)], [0, 0, 1, as_expr(z)], [0, 0, 0, 1]])


def pose_matrix(pose: Pose) -> Matrix:
    """4×4 transform of a ``Pose``: ``T(xyz) Rz(yaw) Ry(pitch) Rx(roll)``."""
    roll, pitch, yaw = pose.rpy
    return trans(*pose.xyz) * rot_z(yaw) * rot_y(pitch) * rot_x(roll)


def _theta(joint: Joint, q: sp.Symbol) -> sp.Expr | float:
    """Rotation about z of a DH row; a SymPy sum folds exact offsets (q - π/2)."""
    if joint.type == "prismatic":
        return joint.theta
    cos_off, sin_off = trig(joint.offset)
    if sin_off.is_Integer and cos_off.is_Integer:
        quarter = round(joint.offset / (math.pi / 2))
        return q + quarter * sp.pi / 2
    return q + sp.Float(joint.offset)


def dh_transform(joint: Joint, q: sp.Symbol, convention: str) -> Matrix:
    """``link_{i-1}_T_link_i`` of one DH row, for joint coordinate ``q``."""
    theta = _theta(joint, q)
    d: sp.Expr = constant(joint.d)
    if joint.type == "prismatic":
        d = d + q + constant(joint.offset)
    if convention == "standard":
        return rot_z(theta) * trans(z=d) * trans(x=joint.a) * rot_x(joint.alpha)
    return rot_x(joint.alpha) * trans(x=joint.a) * rot_z(theta) * trans(z=d)


def link_transforms(model: RobotModel, q: Sequence[sp.Symbol]) -> list[Matrix]:
    """``base_T_link_i`` for i = 0..n (index 0 is the DH base frame, ``model.base``)."""
    frames = [pose_matrix(model.base)]
    for joint, qi in zip(model.joints, q, strict=True):
        frames.append(frames[-1] * dh_transform(joint, qi, model.convention))
    return frames


def tool_pose(model: RobotModel, q: Sequence[sp.Symbol]) -> Matrix:
    """``base_T_tool``: the tool frame in the base frame, 4×4."""
    return link_transforms(model, q)[-1] * pose_matrix(model.tool)


def joint_axes(model: RobotModel, q: Sequence[sp.Symbol]) -> list[tuple[Matrix, Matrix]]:
    """(unit axis z, a point p on it) of every joint, in the base frame.

    Standard DH moves joint i about/along z of frame i-1; modified DH about/along
    z of frame i itself (its ``Rz Tz`` factors come last).
    """
    frames = link_transforms(model, q)
    if model.convention == "standard":
        axis_frames = frames[:-1]
    else:
        axis_frames = [frames[i] * rot_x(j.alpha) * trans(x=j.a) for i, j in enumerate(model.joints)]
    return [(f[:3, 2], f[:3, 3]) for f in axis_frames]


def geometric_jacobian(model: RobotModel, q: Sequence[sp.Symbol], point: Matrix | None = None,
                       upto: int | None = None) -> Matrix:
    """Geometric Jacobian 6×n in the base frame, rows (v; ω).

    ``v`` is the velocity of ``point`` (default the tool origin) [m/s per unit
    q̇], ``ω`` the angular velocity [rad/s per unit q̇]. With ``upto = k`` only
    joints 1..k move the point (columns k+1..n are zero): the Jacobian of a
    point fixed to link k.
    """
    if point is None:
        point = tool_pose(model, q)[:3, 3]
    n = model.dof if upto is None else upto
    columns = []
    for i, (joint, (z, p)) in enumerate(zip(model.joints, joint_axes(model, q), strict=True)):
        if i >= n:
            columns.append(sp.zeros(6, 1))
        elif joint.type == "revolute":
            columns.append(Matrix.vstack(z.cross(point - p), z))
        else:
            columns.append(Matrix.vstack(z, sp.zeros(3, 1)))
    return Matrix.hstack(*columns)


def elementary_pose(steps: Sequence[ElementaryStep], q: Sequence[sp.Symbol]) -> Matrix:
    """Product of an elementary-transform sequence (the seed's second FK method)."""
    ops = {"Rx": rot_x, "Ry": rot_y, "Rz": rot_z,
           "Tx": lambda v: trans(x=v), "Ty": lambda v: trans(y=v), "Tz": lambda v: trans(z=v)}
    result = sp.eye(4)
    for step in steps:
        arg = q[step.joint - 1] if step.joint is not None else step.value
        result = result * ops[step.op](arg)
    return result
