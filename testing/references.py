"""Independent reference implementations for armgen's tests and benchmarks.

Nothing here imports ``armgen.derive.kinematics`` (nor the lowering, emitters or
runtime): these are the computations the generated code is checked against.
Only the model dataclasses (``RobotModel`` and friends, ``RobotBuilder``) are
shared, since they are the input of both sides.

- ``dh_forward`` / ``dh_jacobian``: plain numpy products of the joint
  transforms (DH rows, standard and modified, and placed joints; revolute and
  prismatic, flipped or not; base and tool poses).
- ``elementary_forward``: numpy product of ``model.elementary``.
- ``pinocchio_model``: the same robot as a Pinocchio ``Model`` (kinematics and
  inertias), for frame placements, frame Jacobians and, later, dynamics
  (``crba``, ``rnea``, ``aba``, ``computeGeneralizedGravity``).
- ``random_model``: seeded random DH robots through ``RobotBuilder``.
- ``random_placed_model``: seeded random chains of joints placed by general
  fixed transforms (``RobotBuilder.placed``), prismatic and flipped joints
  included, optionally mixed with modified DH rows.

Conventions (those of armgen's ``RobotModel``):

- Standard DH: ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; modified
  (Craig): ``A_i = Rx(alpha_i) Tx(a_i) Rz(theta_i) Tz(d_i)``. Revolute:
  ``theta_i = q_i + offset_i``; prismatic: ``theta_i = joint.theta`` (fixed)
  and the translation along z is ``d_i + q_i + offset_i``.
- Placed joint (``joint.origin`` set, URDF's form): ``A_i = pose(origin) ·
  M(axis, ±q_i + offset_i)``, ``M`` the turn about (revolute) or the slide along
  (prismatic) the unit ``axis`` of the joint frame; link frame i is the joint
  frame moved.
- Flipped joint (``joint.flip``): ``q_i`` enters as ``-q_i`` (``joint.sign``).
- ``Pose(xyz, rpy)`` is ``T(xyz) Rz(yaw) Ry(pitch) Rx(roll)`` with
  ``rpy = (roll, pitch, yaw)`` [rad].
- Every returned pose is expressed in the frame armgen's generated functions
  use as "base" for their outputs: the frame *before* ``model.base``, so
  ``base_T_link_0 = pose(model.base)`` (Pinocchio's universe frame).
- Link i's inertial (``joint.link``: mass [kg], ``com`` [m], ``inertia`` about
  the COM [kg·m²]) is expressed in link frame i (DH frame i, or for a placed
  joint the moved joint frame).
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
    "axis_rotation",
    "dh_forward",
    "dh_jacobian",
    "elementary_forward",
    "friction",
    "joint_matrix",
    "pinocchio_model",
    "pose_matrix",
    "random_model",
    "random_placed_model",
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


def axis_rotation(axis: Sequence[float], angle: float) -> np.ndarray:
    """Homogeneous rotation about the unit ``axis`` by ``angle`` [rad] (Rodrigues), shape (4, 4)."""
    k = np.array(axis, dtype=float)
    c, s = math.cos(angle), math.sin(angle)
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    out = np.eye(4)
    out[:3, :3] = c * np.eye(3) + s * skew + (1.0 - c) * np.outer(k, k)
    return out


def _theta_d(joint: Joint, qi: float) -> tuple[float, float]:
    """(rotation about z [rad], translation along z [m]) of one DH row at coordinate ``qi``."""
    if joint.flip:  # the joint moves by -q
        qi = -qi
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


def placed_motion(joint: Joint, amount: float) -> np.ndarray:
    """The motion ``M`` of a placed joint: turn about / slide along ``joint.axis`` by ``amount``, (4, 4)."""
    if joint.type == "revolute":
        return axis_rotation(joint.axis, amount)
    return trans(*(amount * np.array(joint.axis, dtype=float)))


def joint_matrix(joint: Joint, qi: float, convention: str) -> np.ndarray:
    """``link_{i-1}_T_link_i`` of one joint (a DH row or a placed joint) at coordinate ``qi``, shape (4, 4)."""
    if joint.origin is None:
        return dh_matrix(joint, qi, convention)
    return pose_matrix(joint.origin) @ placed_motion(joint, joint.sign * qi + joint.offset)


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
        Placed joints (``joint.origin``) are multiplied in as ``pose(origin) · M(±q + offset)``.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (model.dof,):
        raise ValueError(f"dh_forward: q has shape {q.shape}, expected ({model.dof},)")
    frame = pose_matrix(model.base)
    links = []
    for joint, qi in zip(model.joints, q, strict=True):
        frame = frame @ joint_matrix(joint, float(qi), model.convention)
        links.append(frame)
    return links, frame @ pose_matrix(model.tool)


def dh_jacobian(model: RobotModel, q: Sequence[float]) -> np.ndarray:
    """Geometric Jacobian of the tool origin, rows (v; ω) in base axes, shape (6, n).

    Joint i's axis is z of DH frame i-1 (standard) or of DH frame i (modified,
    whose ``Rz Tz`` factors come last, so frame i's origin lies on the axis);
    a placed joint's is ``axis`` of its joint frame ``link_{i-1} · pose(origin)``.
    A flipped joint's column is negated (it moves by -q).
    """
    links, tool = dh_forward(model, q)
    frames = [pose_matrix(model.base), *links]
    p_tool = tool[:3, 3]
    jac = np.zeros((6, model.dof))
    for i, joint in enumerate(model.joints):
        if joint.origin is not None:
            frame = frames[i] @ pose_matrix(joint.origin)
            z, p = frame[:3, :3] @ np.array(joint.axis, dtype=float), frame[:3, 3]
        else:
            frame = frames[i] if model.convention == "standard" else frames[i + 1]
            z, p = frame[:3, 2], frame[:3, 3]
        if joint.flip:
            z = -z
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


_COORDINATE_AXES = {(1.0, 0.0, 0.0): "X", (0.0, 1.0, 0.0): "Y", (0.0, 0.0, 1.0): "Z"}


def _pin_joint(jtype: str, axis: Sequence[float]):  # -> pin.JointModel
    """Pinocchio's joint for a turn about / slide along ``axis``: ``JointModelRX`` .. ``PZ`` for +x, +y, +z
    (what ``buildModelFromUrdf`` makes of those axes), else ``JointModelRevoluteUnaligned`` /
    ``PrismaticUnaligned`` (as it makes of any other axis, -z included)."""
    import pinocchio as pin

    key = tuple(float(v) for v in axis)
    kind = "R" if jtype == "revolute" else "P"
    if key in _COORDINATE_AXES:
        return getattr(pin, f"JointModel{kind}{_COORDINATE_AXES[key]}")()
    unaligned = pin.JointModelRevoluteUnaligned if kind == "R" else pin.JointModelPrismaticUnaligned
    return unaligned(np.array(key))


def friction(model: RobotModel, qd: np.ndarray) -> np.ndarray:
    """The model's joint friction at joint velocities ``qd`` (n,) [N·m or N]: viscous, plus Coulomb ``coulomb``
    against q̇ > 0 and ``coulomb_negative`` (else ``coulomb``) against q̇ < 0, none at rest. What armgen's
    inverse dynamics adds and Pinocchio's rnea (and URDF readers') leave out."""
    drives = [j.drive for j in model.joints]
    viscous = np.array([d.viscous for d in drives])
    positive = np.array([d.coulomb for d in drives])
    negative = np.array([d.coulomb if d.coulomb_negative is None else d.coulomb_negative for d in drives])
    qd = np.asarray(qd, dtype=float)
    return viscous * qd + np.where(qd > 0, positive, 0.0) - np.where(qd < 0, negative, 0.0)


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

    A placed joint (``A_i = pose(origin) · M(axis, ±q + offset)``) is placed at
    ``pose(origin) · M(axis, offset)`` in the previous link's frame, turns or
    slides along ``axis`` (``_pin_joint``: the model ``buildModelFromUrdf`` gives
    for the same joint, with the offset in its placement) and carries body i at
    identity. A flipped joint (either form) is the same joint with its axis
    negated: ``M(k, -q) = M(-k, q)``.

    Frames (``pin.FrameType.OP_FRAME``): ``"link1"`` .. ``"link<n>"`` at link
    frame i, and ``"tool"`` at ``L_n · tool`` (standard) or ``tool``
    (modified, placed) in joint n. Joint i has Pinocchio joint id i and the
    model's joint name; ``q`` and ``v`` are ordered as armgen's ``q``.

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
        if joint.origin is not None:
            jmodel = _pin_joint(joint.type, [joint.sign * v for v in joint.axis])
            const = pose_matrix(joint.origin) @ placed_motion(joint, joint.offset)
            joint_placement, body = placement @ const, np.eye(4)
        else:
            fixed_theta = joint.offset if joint.type == "revolute" else joint.theta
            fixed_d = joint.d if joint.type == "revolute" else joint.d + joint.offset
            jmodel = _pin_joint(joint.type, (0.0, 0.0, float(joint.sign)))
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


_COORDINATE_DIRECTIONS = tuple(tuple(float(s * (k == j)) for k in range(3)) for j in range(3) for s in (1, -1))


def _random_axis(rng: np.random.Generator, coordinate: float) -> tuple[float, float, float]:
    """A unit axis: ±x, ±y or ±z (exact) with probability ``coordinate``, else a general direction."""
    if rng.random() < coordinate:
        return _COORDINATE_DIRECTIONS[rng.integers(len(_COORDINATE_DIRECTIONS))]  # type: ignore[return-value]
    v = rng.normal(size=3)
    return tuple(float(x) for x in v / np.linalg.norm(v))  # type: ignore[return-value]


def _random_origin(rng: np.random.Generator, special: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(xyz [m], rpy [rad]) of a joint origin: each coordinate exactly 0 with probability 0.3, each angle an
    exact multiple of 90° with probability ``special``."""
    xyz = tuple(_length(rng, 0.3) for _ in range(3))
    rpy = tuple(_angle(rng, special=special) for _ in range(3))
    return xyz, rpy


def random_placed_model(rng: np.random.Generator, n: int, *, name: str | None = None, prismatic: float = 0.25,
                        flip: float = 0.3, coordinate_axis: float = 0.5, special_angle: float = 0.5,
                        dh_rows: float = 0.0) -> RobotModel:
    """A seeded random chain with ``n`` joints placed by general fixed transforms (``RobotBuilder.placed``).

    Each joint: origin xyz uniform in ±0.3 m or exactly 0 per coordinate; rpy
    exact multiples of 90° (probability ``special_angle`` per angle) or uniform;
    axis ±x, ±y, ±z (probability ``coordinate_axis``) or a general unit vector;
    prismatic with probability ``prismatic``; flipped (moves by -q) with
    probability ``flip``; offsets exactly 0, ±90°, 180° or uniform (revolute),
    0 or uniform in ±0.2 m (prismatic). Links are massless, boxes or general
    rotated inertias (the last always has mass and a full inertia, so D(q) is not
    structurally singular); base and tool poses identity or random.

    With ``dh_rows`` > 0 each joint is instead a modified-DH row with that
    probability (``convention = "modified"``, the one DH form placed joints mix
    with), its flip drawn the same way.

    Args:
        rng: e.g. ``np.random.default_rng(seed)``; the model is a pure function of its state.
        n: number of joints.
        name: model name (a C identifier); default ``rand_p<n>_<draw>``.
    """
    import dataclasses

    from armgen.derive.model import validate

    tag = rng.integers(1 << 30)
    name = name or f"rand_p{n}_{tag:x}"
    convention = "modified" if dh_rows > 0 else "standard"
    builder = RobotBuilder(name, gravity=(0.0, 0.0, -9.81), convention=convention)  # type: ignore[arg-type]
    flips = []
    for i in range(n):
        link = _random_link(rng, massive=i == n - 1)
        jtype = "prismatic" if rng.random() < prismatic else "revolute"
        flips.append(bool(rng.random() < flip))
        if jtype == "prismatic":
            offset = 0.0 if rng.random() < 0.4 else float(rng.uniform(-0.2, 0.2))
            limits = Limits(position=(-0.5, 0.5))
        else:
            offset = _angle(rng)
            limits = Limits(position=(-math.pi, math.pi))
        if rng.random() < dh_rows:
            a, d, alpha = _length(rng), _length(rng), _angle(rng)
            if jtype == "prismatic":
                builder.prismatic(a=a, alpha=alpha, d=d, offset=offset, theta=_angle(rng), limits=limits,
                                  link=link, name=f"j{i + 1}")
            else:
                builder.revolute(a=a, alpha=alpha, d=d, offset=offset, limits=limits, link=link, name=f"j{i + 1}")
            continue
        xyz, rpy = _random_origin(rng, special_angle)
        builder.placed(jtype, xyz=xyz, rpy=rpy, axis=_random_axis(rng, coordinate_axis),  # type: ignore[arg-type]
                       offset=offset, flip=flips[-1], limits=limits, link=link, name=f"j{i + 1}")
    builder.base(*_random_pose(rng))
    builder.tool(*_random_pose(rng))
    model = builder.build()
    if not any(flips[i] and not j.placed for i, j in enumerate(model.joints)):
        return model
    # RobotBuilder.revolute/prismatic take no flip: set it on the DH rows, then validate as the builder does.
    joints = tuple(dataclasses.replace(j, flip=flips[i]) if not j.placed else j for i, j in enumerate(model.joints))
    return validate(dataclasses.replace(model, joints=joints), name)
