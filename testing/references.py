"""Independent reference implementations for armgen's tests and benchmarks.

Nothing here imports ``armgen.derive.kinematics`` (nor the lowering, emitters or
runtime): these are the computations the generated code is checked against.
Only the model dataclasses (``RobotModel`` and friends, ``RobotBuilder``) are
shared, since they are the input of both sides.

- ``dh_forward`` / ``dh_jacobian``: plain numpy DH products (standard and
  modified, revolute and prismatic, base and tool poses).
- ``elementary_forward``: numpy product of ``model.elementary``.
- ``pinocchio_model``: the same robot as a Pinocchio ``Model`` (kinematics and
  inertias), for frame placements, frame Jacobians and, later, dynamics
  (``crba``, ``rnea``, ``aba``, ``computeGeneralizedGravity``).
- ``random_model``: seeded random DH robots through ``RobotBuilder``.

Conventions (those of armgen's ``RobotModel``):

- Standard DH: ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; modified
  (Craig): ``A_i = Rx(alpha_i) Tx(a_i) Rz(theta_i) Tz(d_i)``. Revolute:
  ``theta_i = q_i + offset_i``; prismatic: ``theta_i = joint.theta`` (fixed)
  and the translation along z is ``d_i + q_i + offset_i``.
- ``Pose(xyz, rpy)`` is ``T(xyz) Rz(yaw) Ry(pitch) Rx(roll)`` with
  ``rpy = (roll, pitch, yaw)`` [rad].
- Every returned pose is expressed in the frame armgen's generated functions
  use as "base" for their outputs: the frame *before* ``model.base``, so
  ``base_T_link_0 = pose(model.base)`` (Pinocchio's universe frame).
- Link i's inertial (``joint.link``: mass [kg], ``com`` [m], ``inertia`` about
  the COM [kg·m²]) is expressed in DH frame i.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from armgen.derive.model import (
    Box,
    ElementaryStep,
    Inertial,
    Joint,
    Limits,
    Pose,
    RobotBuilder,
    RobotModel,
)

__all__ = [
    "dh_forward",
    "dh_jacobian",
    "elementary_forward",
    "pinocchio_model",
    "pose_matrix",
    "random_model",
    "rot_x",
    "rot_y",
    "rot_z",
    "trans",
]

# ---------------------------------------------------------------------------
# Elementary 4x4 transforms (numpy, float64)


def rot_x(angle: float) -> np.ndarray:
    """Homogeneous rotation about x by ``angle`` [rad], shape (4, 4)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0, 0.0], [0.0, c, -s, 0.0], [0.0, s, c, 0.0], [0.0, 0.0, 0.0, 1.0]])


def rot_y(angle: float) -> np.ndarray:
    """Homogeneous rotation about y by ``angle`` [rad], shape (4, 4)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s, 0.0], [0.0, 1.0, 0.0, 0.0], [-s, 0.0, c, 0.0], [0.0, 0.0, 0.0, 1.0]])


def rot_z(angle: float) -> np.ndarray:
    """Homogeneous rotation about z by ``angle`` [rad], shape (4, 4)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Homogeneous translation by (x, y, z) [m], shape (4, 4)."""
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


# Deliberately not armgen.runtime.core.spatial.pose: a reference written apart from the code it checks.
def pose_matrix(pose: Pose) -> np.ndarray:
    """``T(xyz) Rz(yaw) Ry(pitch) Rx(roll)`` of a ``Pose``, shape (4, 4)."""
    roll, pitch, yaw = pose.rpy
    return trans(*pose.xyz) @ rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def _theta_d(joint: Joint, qi: float) -> tuple[float, float]:
    """(rotation about z [rad], translation along z [m]) of one DH row at coordinate ``qi``."""
    if joint.type == "revolute":
        return qi + joint.offset, joint.d
    return joint.theta, joint.d + qi + joint.offset


def dh_matrix(joint: Joint, qi: float, convention: str) -> np.ndarray:
    """``link_{i-1}_T_link_i`` of one DH row, shape (4, 4)."""
    theta, d = _theta_d(joint, qi)
    if convention == "standard":
        return rot_z(theta) @ trans(z=d) @ trans(x=joint.a) @ rot_x(joint.alpha)
    if convention == "modified":
        return rot_x(joint.alpha) @ trans(x=joint.a) @ rot_z(theta) @ trans(z=d)
    raise ValueError(f"unknown DH convention {convention!r}")


# ---------------------------------------------------------------------------
# (a) DH forward kinematics and geometric Jacobian


def dh_forward(model: RobotModel, q: Sequence[float]) -> tuple[list[np.ndarray], np.ndarray]:
    """Forward kinematics by multiplying numeric DH matrices.

    Args:
        model: the robot.
        q: joint coordinates, shape (n,) [rad or m].

    Returns:
        ``(base_T_link, base_T_tool)``: ``base_T_link[i]`` is the pose of DH
        frame i+1 (i = 0..n-1, as the runtime's ``link_poses``), each (4, 4);
        ``base_T_tool`` the tool frame, (4, 4). Both include ``model.base``.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (model.dof,):
        raise ValueError(f"dh_forward: q has shape {q.shape}, expected ({model.dof},)")
    frame = pose_matrix(model.base)
    links = []
    for joint, qi in zip(model.joints, q, strict=True):
        frame = frame @ dh_matrix(joint, float(qi), model.convention)
        links.append(frame)
    return links, frame @ pose_matrix(model.tool)


def dh_jacobian(model: RobotModel, q: Sequence[float]) -> np.ndarray:
    """Geometric Jacobian of the tool origin, rows (v; ω) in base axes, shape (6, n).

    Joint i's axis is z of DH frame i-1 (standard) or of DH frame i (modified,
    whose ``Rz Tz`` factors come last, so frame i's origin lies on the axis).
    """
    links, tool = dh_forward(model, q)
    frames = [pose_matrix(model.base), *links]
    p_tool = tool[:3, 3]
    jac = np.zeros((6, model.dof))
    for i, joint in enumerate(model.joints):
        frame = frames[i] if model.convention == "standard" else frames[i + 1]
        z, p = frame[:3, 2], frame[:3, 3]
        if joint.type == "revolute":
            jac[:3, i] = np.cross(z, p_tool - p)
            jac[3:, i] = z
        else:
            jac[:3, i] = z
    return jac


# ---------------------------------------------------------------------------
# (b) Elementary transform sequence


_OPS = {
    "Rx": rot_x,
    "Ry": rot_y,
    "Rz": rot_z,
    "Tx": lambda v: trans(x=v),
    "Ty": lambda v: trans(y=v),
    "Tz": lambda v: trans(z=v),
}


def elementary_forward(steps: Sequence[ElementaryStep], q: Sequence[float]) -> np.ndarray:
    """Product of an elementary-transform sequence (``model.elementary``), shape (4, 4).

    The sequence stands for the whole chain from the output frame to the last
    link (it includes any base transform); multiply by ``pose_matrix(model.tool)``
    to get the tool pose.
    """
    result = np.eye(4)
    for step in steps:
        value = float(q[step.joint - 1]) if step.joint is not None else step.value
        result = result @ _OPS[step.op](value)
    return result


# ---------------------------------------------------------------------------
# (c) Pinocchio


def _se3(matrix: np.ndarray):  # -> pin.SE3
    import pinocchio as pin

    return pin.SE3(np.ascontiguousarray(matrix[:3, :3]), np.ascontiguousarray(matrix[:3, 3]))


def _pin_inertia(link: Inertial):  # -> pin.Inertia
    import pinocchio as pin

    return pin.Inertia(float(link.mass), np.array(link.com, dtype=float), np.array(link.inertia, dtype=float))


def pinocchio_model(model: RobotModel):  # -> tuple[pin.Model, int]
    """The robot as a Pinocchio model, built joint by joint (no URDF).

    Standard DH is written ``A_i = J(q_i) · L_i`` with ``J`` a revolute
    (``JointModelRZ``) or prismatic (``JointModelPZ``) joint about/along z and
    the constant ``L_i = Rz(offset) Tz(d) Tx(a) Rx(alpha)`` (prismatic:
    ``Rz(theta) Tz(d + offset) Tx(a) Rx(alpha)``). Joint i is placed at
    ``L_{i-1}`` in joint i-1 (joint 1 at ``model.base`` in the universe);
    link i's body inertia, given in DH frame i, is appended to joint i at
    ``L_i``. Modified DH is ``A_i = P_i · J(q_i)`` with
    ``P_i = Rx(alpha) Tx(a) Rz(offset) Tz(d)`` (prismatic: ``Rz(theta)
    Tz(d + offset)``): joint i is placed at ``P_i`` in joint i-1 (base · P_1
    for joint 1) and body i at identity.

    Frames (``pin.FrameType.OP_FRAME``): ``"link1"`` .. ``"link<n>"`` at DH
    frame i, and ``"tool"`` at ``L_n · tool`` (standard) or ``tool``
    (modified) in joint n. Joint i has Pinocchio joint id i and the model's
    joint name; ``q`` and ``v`` are ordered as armgen's ``q``.

    ``pin_model.gravity`` is set to ``model.gravity`` [m/s²], taken as
    expressed in the universe frame (the frame armgen's poses are given in).

    Args:
        model: the armgen robot.

    Returns:
        ``(pin_model, tool_frame_id)``. Create data with ``pin_model.createData()``.
    """
    import pinocchio as pin

    pm = pin.Model()
    pm.name = model.name
    placement = pose_matrix(model.base)  # of the next joint, in the previous joint's frame
    parent = 0
    for i, joint in enumerate(model.joints):
        fixed_theta = joint.offset if joint.type == "revolute" else joint.theta
        fixed_d = joint.d if joint.type == "revolute" else joint.d + joint.offset
        jmodel = pin.JointModelRZ() if joint.type == "revolute" else pin.JointModelPZ()
        if model.convention == "standard":
            const = rot_z(fixed_theta) @ trans(z=fixed_d) @ trans(x=joint.a) @ rot_x(joint.alpha)
            joint_placement, body = placement, const
        else:
            const = rot_x(joint.alpha) @ trans(x=joint.a) @ rot_z(fixed_theta) @ trans(z=fixed_d)
            joint_placement, body = placement @ const, np.eye(4)
        jid = pm.addJoint(parent, jmodel, _se3(joint_placement), joint.name)
        pm.appendBodyToJoint(jid, _pin_inertia(joint.link), _se3(body))
        pm.addFrame(pin.Frame(f"link{i + 1}", jid, _se3(body), pin.FrameType.OP_FRAME))
        placement = body
        parent = jid
    tool_id = pm.addFrame(pin.Frame("tool", parent, _se3(placement @ pose_matrix(model.tool)),
                                    pin.FrameType.OP_FRAME))
    pm.gravity = pin.Motion(np.array(model.gravity, dtype=float), np.zeros(3))
    return pm, tool_id


# ---------------------------------------------------------------------------
# (d) Random robots

_SPECIAL_ANGLES = (0.0, math.pi / 2, -math.pi / 2, math.pi)


def _angle(rng: np.random.Generator, special: float = 0.5) -> float:
    """An angle [rad]: exactly 0, ±90° or 180° with probability ``special``, else uniform."""
    if rng.random() < special:
        return float(_SPECIAL_ANGLES[rng.integers(len(_SPECIAL_ANGLES))])
    return float(rng.uniform(-math.pi, math.pi))


def _length(rng: np.random.Generator, scale: float = 0.5, zero: float = 0.3) -> float:
    """A length [m]: exactly 0 with probability ``zero``, else uniform in [-scale, scale]."""
    return 0.0 if rng.random() < zero else float(rng.uniform(-scale, scale))


def _random_pose(rng: np.random.Generator) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if rng.random() < 0.25:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    xyz = tuple(float(v) for v in rng.uniform(-0.3, 0.3, 3))
    rpy = tuple(_angle(rng, special=0.4) for _ in range(3))
    return xyz, rpy


def _random_link(rng: np.random.Generator, massive: bool = False) -> Inertial | Box:
    kind = rng.integers(1, 3) if massive else rng.integers(3)
    if kind == 0:
        return Inertial()  # massless (a point)
    if kind == 1:
        return Box(size=tuple(float(v) for v in rng.uniform(0.02, 0.5, 3)),  # type: ignore[arg-type]
                   center=tuple(float(v) for v in rng.uniform(-0.3, 0.3, 3)),  # type: ignore[arg-type]
                   density=float(rng.uniform(500.0, 8000.0)))
    # A general, physically realisable inertia: principal moments of a box, rotated.
    mass = float(rng.uniform(0.1, 10.0))
    a, b, c = rng.uniform(0.02, 0.5, 3)
    principal = mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    full = rot @ np.diag(principal) @ rot.T
    upper = [[float(full[min(r, k), max(r, k)]) for k in range(3)] for r in range(3)]  # exactly symmetric
    return Inertial(mass=mass, com=tuple(float(v) for v in rng.uniform(-0.3, 0.3, 3)),  # type: ignore[arg-type]
                    inertia=tuple(tuple(row) for row in upper))  # type: ignore[arg-type]


def random_model(rng: np.random.Generator, n: int, convention: str = "standard", *,
                 name: str | None = None, prismatic: float = 0.25) -> RobotModel:
    """A seeded random DH robot with ``n`` joints, made through ``RobotBuilder``.

    a, d uniform in ±0.5 m or exactly 0; alpha and revolute offsets exactly 0,
    ±90°, 180° or uniform; each joint prismatic with probability ``prismatic``
    (its fixed theta random too); links massless, boxes or general rotated
    inertias (the last link always has mass and a full inertia, so every joint
    moves some inertia and D(q) is not structurally singular); base and tool
    poses identity or random.

    Args:
        rng: e.g. ``np.random.default_rng(seed)``; the model is a pure function of its state.
        n: number of joints.
        convention: ``"standard"`` or ``"modified"``.
        name: model name (a C identifier); default ``rand_<s|m><n>_<draw>``.
        prismatic: probability of a prismatic joint.
    """
    tag = rng.integers(1 << 30)
    name = name or f"rand_{convention[0]}{n}_{tag:x}"
    builder = RobotBuilder(name, gravity=(0.0, 0.0, -9.81), convention=convention)  # type: ignore[arg-type]
    for i in range(n):
        a, d = _length(rng), _length(rng)
        alpha = _angle(rng)
        link = _random_link(rng, massive=i == n - 1)
        if rng.random() < prismatic:
            builder.prismatic(a=a, alpha=alpha, d=d, offset=_length(rng, 0.2), theta=_angle(rng),
                              limits=Limits(position=(-0.5, 0.5)), link=link, name=f"j{i + 1}")
        else:
            builder.revolute(a=a, alpha=alpha, d=d, offset=_angle(rng),
                             limits=Limits(position=(-math.pi, math.pi)), link=link, name=f"j{i + 1}")
    builder.base(*_random_pose(rng))
    builder.tool(*_random_pose(rng))
    return builder.build()
