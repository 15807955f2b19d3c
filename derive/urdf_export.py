"""Any armgen model written as a URDF (``to_urdf``), for Pinocchio, MuJoCo, ROS viewers and the like.

The exported robot has armgen's ``q ↦ pose`` map and mass properties exactly (numbers printed with
``repr``, so they read back bit for bit), with these names:

- ``world``: the root link, armgen's base frame (the frame every generated pose is expressed in), present
  only when ``model.base`` is not the identity; ``base``: DH frame 0, joined to ``world`` by the fixed
  joint ``base_fixed`` at ``model.base`` (the root itself when the base pose is the identity).
- ``<joint name>_link``: one link per joint, the joint's URDF child link frame (``as_placed``'s link frame:
  the joint frame moved), carrying that link's ``<inertial>`` and, for a link given as a box, the box as
  ``<visual>`` and ``<collision>`` geometry. The URDF joint has the model joint's name.
- ``tool``: the tool frame, joined to the last joint's link by the fixed joint ``tool_fixed`` at
  ``model.tool``.

A fixed joint's name gets a trailing ``_`` where a model joint already has it.

What URDF cannot carry, and what is written instead:

- Joint offsets: URDF has none, so a revolute offset is folded into the joint origin,
  ``origin' = origin · Rot(axis, offset)`` (then ``origin' · Rot(axis, q) = origin · Rot(axis, q + offset)``,
  armgen's link frame), a prismatic one as ``origin' = origin · T(offset · axis)``.
- Flipped joints (``Joint.flip``, moving by ``-q``): the axis negated (``Rot(-k, q) = Rot(k, -q)``).
- Unset limits (``±inf``): a revolute joint with no position limits is ``continuous`` (Pinocchio then
  represents its q as ``(cos q, sin q)``); URDF requires a prismatic joint's lower/upper and every
  movable joint's velocity and effort, so an unset one is written as a large finite value inside
  armgen's ranges (``UNSET_*`` below) and a comment on the joint says so.
- Motor rotor inertia and gear ratio (``Drive.rotor_inertia``, the reflected ``gear_ratio² · J`` that
  armgen adds to D's diagonal): URDF has no field for them; they are written as a comment on the joint and
  are lost to a URDF reader (Pinocchio's ``crba`` has no armature unless ``model.armature`` is set).
- Friction: ``<dynamics damping="viscous" friction="coulomb"/>``; an asymmetric Coulomb friction keeps its
  positive-direction value and says the negative one in a comment. Pinocchio reads both into
  ``model.damping``/``model.friction`` but its ``rnea``/``aba`` ignore them.
- Gravity: URDF has none (readers assume ``(0, 0, -9.81)`` in the root frame); a comment gives the model's.
- The model's description: an XML comment, made safe (see ``_comment``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from xml.sax.saxutils import escape, quoteattr

import numpy as np
from armgen.runtime.core import spatial
from armgen.runtime.core.spatial import axis_rotation

from .model import Inertial, Joint, Pose, RobotModel, as_placed, validate

__all__ = ["UNSET_ANGLE", "UNSET_ANGULAR_SPEED", "UNSET_EFFORT", "UNSET_LENGTH", "UNSET_LINEAR_SPEED", "to_urdf"]

# Values written for unset (infinite) limits where URDF requires a number. Each lies inside the range armgen's
# model reader accepts (derive/model.py), so a URDF importer reads it back as a valid (if huge) limit:
UNSET_ANGLE = 600.0  # [rad], ~95 turns: inside ANGLE's 100 turns (one-sided revolute limits only)
UNSET_LENGTH = 1000.0  # [m]: LENGTH's bound, 1 km
UNSET_ANGULAR_SPEED = 1e4  # [rad/s]: inside ANGULAR_SPEED's 1e6 deg/s (~17,453 rad/s)
UNSET_LINEAR_SPEED = 1000.0  # [m/s]: LINEAR_SPEED's bound
UNSET_EFFORT = 1e10  # [N·m or N]: TORQUE's and FORCE's bound



def _num(value: float) -> str:
    """A float as ``repr`` writes it (shortest round-trip form); -0.0 as 0.0, numpy scalars as floats."""
    value = float(value)
    return repr(value + 0.0 if value == 0.0 else value)


def _nums(values: Iterable[float]) -> str:
    return " ".join(_num(v) for v in values)


def _matrix(pose: Pose) -> np.ndarray:
    """4×4 of a ``Pose``: ``T(xyz) Rz(yaw) Ry(pitch) Rx(roll)``, exact at quarter turns."""
    return spatial.pose(pose.xyz, pose.rpy)


def _rpy(rot: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a rotation that recompose it to rounding (``spatial.rpy_from_matrix``)."""
    roll, pitch, yaw = spatial.rpy_from_matrix(rot)
    return float(roll), float(pitch), float(yaw)


def _post(model: RobotModel, joint: Joint) -> np.ndarray:
    """The DH link frame in the placed link frame (``as_placed``'s ``post``): standard DH rows end in
    ``Tz(d) Tx(a) Rx(α)`` (prismatic: ``Tx(a) Rx(α)``) after the joint's motion; modified DH rows and placed
    joints end at the motion, so their link frames agree."""
    out = np.eye(4)
    if joint.placed or model.convention != "standard":
        return out
    out[:3, :3] = axis_rotation((1, 0, 0), joint.alpha)
    out[:3, 3] = (joint.a, 0.0, joint.d if joint.type == "revolute" else 0.0)
    return out


def _comment(text: str) -> str:
    """``text`` as the body of an XML comment that no text can break out of: characters XML 1.0 forbids
    (controls, surrogates, U+FFFE/F) written as ``\\xNN``/``\\uNNNN``, ``& < >`` escaped (so neither ``-->`` nor
    ``<!--`` can appear), ``--`` (forbidden inside a comment) split as ``- -``."""
    out = []
    for ch in text:
        code = ord(ch)
        allowed = (code in (0x9, 0xA) or 0x20 <= code <= 0xD7FF or 0xE000 <= code <= 0xFFFD
                   or 0x10000 <= code <= 0x10FFFF)
        out.append(ch if allowed else (f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"))
    body = escape("".join(out))
    while "--" in body:
        body = body.replace("--", "- -")
    return f"<!-- {body} -->"


def _origin(xyz: Sequence[float], rpy: Sequence[float]) -> str:
    return f'<origin xyz="{_nums(xyz)}" rpy="{_nums(rpy)}"/>'


def _joint_origin(joint: Joint) -> tuple[np.ndarray, tuple[float, float, float]]:
    """(xyz, rpy) of the URDF joint origin: the placed origin with the joint's offset folded in."""
    assert joint.origin is not None
    if joint.offset == 0.0:
        return np.array(joint.origin.xyz, dtype=float), joint.origin.rpy
    frame = _matrix(joint.origin)
    if joint.type == "prismatic":  # origin · T(offset · axis): only the translation moves
        return frame[:3, 3] + frame[:3, :3] @ (joint.offset * np.array(joint.axis)), joint.origin.rpy
    return frame[:3, 3], _rpy(frame[:3, :3] @ axis_rotation(joint.axis, joint.offset))


def _inertial(link: Inertial) -> list[str]:
    inertia = link.inertia
    if link.mass == 0.0 and not any(any(row) for row in inertia):
        return []  # a massless point: no <inertial>, which URDF readers take as zero mass
    return ["    <inertial>",
            f"      {_origin(link.com, (0.0, 0.0, 0.0))}",
            f'      <mass value="{_num(link.mass)}"/>',
            f'      <inertia ixx="{_num(inertia[0][0])}" ixy="{_num(inertia[0][1])}" ixz="{_num(inertia[0][2])}" '
            f'iyy="{_num(inertia[1][1])}" iyz="{_num(inertia[1][2])}" izz="{_num(inertia[2][2])}"/>',
            "    </inertial>"]


def _box(model: RobotModel, joint: Joint) -> list[str]:
    """``<visual>`` and ``<collision>`` of a link given as a box, moved from the DH link frame into the
    placed link frame (``as_placed`` keeps the box's mass properties but not the box)."""
    box = joint.link.box
    if box is None:
        return []
    post = _post(model, joint)
    xyz = post[:3, :3] @ np.array(box.center) + post[:3, 3]
    origin = _origin(xyz, _rpy(post[:3, :3]))
    geometry = f'<geometry><box size="{_nums(box.size)}"/></geometry>'
    return [f"    <{tag}>\n      {origin}\n      {geometry}\n    </{tag}>" for tag in ("visual", "collision")]


def _limits(joint: Joint) -> tuple[str, list[str]]:
    """(URDF joint type, [a comment naming the values written for unset limits, if any; the <limit>])."""
    revolute = joint.type == "revolute"
    lo, hi = joint.limits.position
    velocity, effort = joint.limits.velocity, joint.limits.effort
    unset, attrs = [], []
    kind = joint.type
    if revolute and math.isinf(lo) and math.isinf(hi):
        kind = "continuous"  # no lower/upper at all
    else:
        big = UNSET_ANGLE if revolute else UNSET_LENGTH
        if math.isinf(lo):
            lo = -big
            unset.append(f"lower {_num(lo)}")
        if math.isinf(hi):
            hi = big
            unset.append(f"upper {_num(hi)}")
        attrs += [f'lower="{_num(lo)}"', f'upper="{_num(hi)}"']
    if math.isinf(velocity):
        velocity = UNSET_ANGULAR_SPEED if revolute else UNSET_LINEAR_SPEED
        unset.append(f"velocity {_num(velocity)}")
    if math.isinf(effort):
        effort = UNSET_EFFORT
        unset.append(f"effort {_num(effort)}")
    attrs += [f'velocity="{_num(velocity)}"', f'effort="{_num(effort)}"']
    lines = [_comment(f"limits unset in the armgen model, written as: {', '.join(unset)}")] if unset else []
    return kind, [*lines, f"<limit {' '.join(attrs)}/>"]


def _drive(joint: Joint) -> list[str]:
    drive = joint.drive
    out = []
    negative = getattr(drive, "coulomb_negative", None)  # asymmetric Coulomb friction, where the model has it
    if drive.viscous or drive.coulomb or negative:
        out.append(f'<dynamics damping="{_num(drive.viscous)}" friction="{_num(drive.coulomb)}"/>')
    if negative is not None and negative != drive.coulomb:
        out.append(_comment(f"armgen drive: Coulomb friction {_num(drive.coulomb)} moving positive, "
                            f"{_num(negative)} moving negative; URDF's friction holds one value (the positive)"))
    if drive.rotor_inertia:
        unit = "kg·m²" if joint.type == "revolute" else "kg"
        out.append(_comment(f"armgen drive: rotor_inertia {_num(drive.rotor_inertia)} kg·m², gear_ratio "
                            f"{_num(drive.gear_ratio)}: reflected inertia (armature) "
                            f"{_num(drive.reflected_inertia)} {unit} on D's diagonal; URDF cannot carry it (lost)"))
    return out


def _unique(name: str, taken: set[str]) -> str:
    while name in taken:
        name += "_"
    taken.add(name)
    return name


def to_urdf(model: RobotModel) -> str:
    """The model as URDF text (UTF-8, no DOCTYPE): the same ``q ↦ pose`` map, inertias, limits and friction.

    Link and joint names, and what URDF cannot carry (offsets folded into origins, flips as negated axes,
    unset limits, rotor inertia: lost, written only as a comment), are described in the module docstring.
    The tool pose is the frame of the link ``tool``; Pinocchio's ``buildModelFromXML`` gives the same tool
    pose, mass matrix, gravity, inverse and forward dynamics as armgen's generated functions (friction and
    rotor inertia aside).

    Raises:
        ModelError: ``model`` is not a valid ``RobotModel`` (it is checked as ``validate`` checks any model, so
            a hand-made one with a NaN or an out-of-range number is named, never written).
    """
    model = validate(model, "to_urdf(model)")
    placed = as_placed(model)
    taken = {j.name for j in model.joints}
    lines = ['<?xml version="1.0" encoding="utf-8"?>',
             _comment(f"armgen model {model.name} (sha256 {model.sha256()}), {model.dof} joints, written by "
                      f"armgen's URDF export; joint offsets are folded into the joint origins"),
             f"<robot name={quoteattr(model.name)}>",
             # MuJoCo refuses a moving body without mass (welding7's wrist links); it reads this element and
             # every other URDF reader ignores it. 1e-9 kg and 1e-12 kg·m² change its M by ~1e-9 relative.
             '  <mujoco><compiler boundmass="1e-9" boundinertia="1e-12" discardvisual="false"/></mujoco>']
    if model.description:
        lines.append(f"  {_comment(model.description)}")
    if tuple(model.gravity) != (0.0, 0.0, -9.81):
        lines.append(f"  {_comment(f'gravity {_nums(model.gravity)} m/s² in the root frame (URDF has no field)')}")
    parent = "base"
    if not model.base.is_identity:
        lines += ['  <link name="world"/>',
                  f'  <joint name={quoteattr(_unique("base_fixed", taken))} type="fixed">',
                  '    <parent link="world"/>\n    <child link="base"/>',
                  f"    {_origin(model.base.xyz, model.base.rpy)}",
                  "  </joint>"]
    lines.append('  <link name="base"/>')
    for original, joint in zip(model.joints, placed.joints, strict=True):
        child = f"{joint.name}_link"
        kind, limit = _limits(joint)
        xyz, rpy = _joint_origin(joint)
        axis = [joint.sign * v for v in joint.axis]
        lines += [f"  <joint name={quoteattr(joint.name)} type={quoteattr(kind)}>",
                  f"    <parent link={quoteattr(parent)}/>",
                  f"    <child link={quoteattr(child)}/>",
                  f"    {_origin(xyz, rpy)}",
                  f'    <axis xyz="{_nums(axis)}"/>']
        lines += [f"    {line}" for line in limit + _drive(joint)]
        lines += ["  </joint>", f"  <link name={quoteattr(child)}>"]
        lines += _inertial(joint.link) + _box(model, original)
        lines.append("  </link>")
        parent = child
    lines += [f'  <joint name={quoteattr(_unique("tool_fixed", taken))} type="fixed">',
              f"    <parent link={quoteattr(parent)}/>",
              '    <child link="tool"/>',
              f"    {_origin(placed.tool.xyz, placed.tool.rpy)}",
              "  </joint>",
              '  <link name="tool"/>',
              "</robot>", ""]
    return "\n".join(lines)
