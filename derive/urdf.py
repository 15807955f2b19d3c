"""URDF import: the serial chain of a URDF file as a ``RobotModel`` of placed joints.

``load_urdf(path, base=, tip=, name=, hold=)`` reads the chain from ``base`` (default: the root link) to ``tip``
(default: the single deepest leaf) and maps it to armgen's model:

- revolute, continuous (a revolute joint without position limits) and prismatic joints become placed joints:
  ``origin`` from ``<origin xyz rpy>``, ``axis`` from ``<axis xyz>`` (default ``1 0 0``, as URDF says); the
  model's link frame is the URDF child link's frame;
- fixed joints are merged: consecutive fixed transforms are composed into the next moving joint's origin (into
  ``model.base`` before the first moving joint, into ``model.tool`` after the last), and their links' inertia
  into the chain link that carries them (mass, centre of mass, inertia by the parallel-axis theorem, rotated
  into the carrying link's frame);
- branches off the chain (a gripper's fingers) are held at their joints' zero, or at ``hold[name]``, and
  merged the same way, inertia included;
- ``<limit lower upper velocity effort>`` gives ``Limits``, ``<dynamics damping friction>`` ``Drive(viscous,
  coulomb)``;
- mimic joints on the chain, floating and planar joints, closed loops (a link with two parents), a joint that
  names a missing link and a file with a DOCTYPE or ENTITY declaration are refused.

Angles within ``SNAP_ANGLE`` of a multiple of π/2 are snapped to it (so the derivation keeps exact 0 and ±1)
and lengths below ``SNAP_LENGTH`` to 0; ``read_urdf`` returns each snap (``UrdfImport.snaps``) beside the model,
with the visual meshes (file name, scale, pose in the model link's frame) for a viewer.

The file is parsed by the standard library's XML parser after refusing any DOCTYPE/ENTITY declaration: nothing
in it is expanded, fetched or executed. Every error is a ``ModelError`` naming the file, the element
(``joint 'panda_joint3' <origin>``), the attribute, what was expected and what arrived.
"""

from __future__ import annotations

import dataclasses
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

import numpy as np
from armgen.runtime.core.spatial import axis_rotation, cos_sin, rpy_from_matrix
from armgen.runtime.core.tomlfile import show

from .model import (
    ANGLE,
    ANGULAR_SPEED,
    FORCE,
    INERTIA,
    LENGTH,
    LINEAR_SPEED,
    MASS,
    MAX_NAME,
    RESERVED_NAMES,
    TORQUE,
    UNIT_AXIS,
    VISCOUS_LINEAR,
    VISCOUS_ROTARY,
    Drive,
    Inertial,
    Joint,
    Limits,
    ModelError,
    Pose,
    Quantity,
    RobotModel,
    validate,
)

__all__ = ["SNAP_ANGLE", "SNAP_LENGTH", "Mesh", "Snap", "UrdfImport", "load_urdf", "loads_urdf", "read_urdf",
           "reads_urdf"]

# Vendor files are 10-200 kB (the largest in example-robot-data, a dual-arm mobile robot with every sensor,
# is 210 kB); 8 MiB admits any real robot and keeps a hostile file's tree small.
MAX_URDF_BYTES = 8 * 1024 * 1024
# An angle this close to a multiple of π/2 is that multiple written with too few digits (UR's 1.57079632679 is
# 4.9e-12 off, CAD exports' 4.02456e-15 is 0): snapped, the chain keeps its exact 0 and ±1 and the generated
# code its op counts. 1e-9 rad moves a point 1 m away by 1 nm, far below any arm's accuracy.
SNAP_ANGLE = 1e-9
# A length below a picometre is rounding residue of a CAD export (5.55112e-17 m), not a dimension.
SNAP_LENGTH = 1e-12
# |axis| components below this (after normalising) are rounding, as for the angles.
SNAP_AXIS = 1e-9

_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_DECLARATION = re.compile(r"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)
_QUARTER = math.pi / 2


@dataclass(frozen=True)
class Snap:
    """One number moved on reading: ``where`` (``joint 'j2' <origin> rpy[0]``), the file's value, the value used."""

    where: str
    value: float
    snapped: float


@dataclass(frozen=True)
class Mesh:
    """A visual mesh: ``link`` is the model link that carries it (0: the base, fixed to it; i: joint i's link,
    1-based), ``urdf_link`` the URDF link it belongs to, ``pose`` (xyz [m], rpy [rad]) in the model link's frame."""

    link: int
    urdf_link: str
    filename: str
    scale: tuple[float, float, float]
    pose: Pose


@dataclass(frozen=True)
class UrdfImport:
    """A URDF chain read into a model, with what the reading did to it."""

    model: RobotModel
    source: str  # the file's name
    base: str  # URDF link names
    tip: str
    snaps: tuple[Snap, ...]
    held: tuple[tuple[str, float], ...]  # joints off the chain and the value they are held at [rad or m]
    meshes: tuple[Mesh, ...]
    renamed: tuple[tuple[str, str], ...]  # (URDF joint name, model joint name) where they differ
    notes: tuple[str, ...] = ()  # what the reading assumed: a limit of 0 read as none, ...


# ---------------------------------------------------------------------------
# Reading the XML


@dataclass
class _Origin:
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class _Link:
    """A URDF link; its <inertial> and <visual>s are read when the chain uses the link (``_link_details``)."""

    name: str
    element: ET.Element
    read: bool = False  # visuals read
    read_inertial: bool = False
    mass: float = 0.0
    com: _Origin = dataclasses.field(default_factory=_Origin)
    inertia: np.ndarray | None = None  # 3x3 about the COM, in the <inertial><origin> frame
    visuals: list[tuple[str, tuple[float, float, float], _Origin]] = dataclasses.field(default_factory=list)


@dataclass
class _Joint:
    """A URDF joint; origin, axis, limits, dynamics and mimic are read when the chain uses the joint
    (``_joint_details``): a broken joint elsewhere in a big robot's file does not stop its arm from loading."""

    name: str
    type: str
    parent: str
    child: str
    element: ET.Element
    read: bool = False
    origin: _Origin = dataclasses.field(default_factory=_Origin)
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)  # URDF's default
    limit: dict[str, float] = dataclasses.field(default_factory=dict)  # lower, upper, velocity, effort as used
    damping: float = 0.0
    friction: float = 0.0
    mimic: tuple[str, float, float] | None = None  # (joint, multiplier, offset)


class _Reader:
    """Element and attribute access with errors ``file: <element> attribute: expected X, got Y``."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.snaps: list[Snap] = []
        self.notes: list[str] = []  # what the reading assumed (a limit of 0 read as none, ...)

    def fail(self, where: str, detail: str) -> NoReturn:
        raise ModelError(self.source, where, detail=detail)

    def attribute(self, element: ET.Element, key: str, where: str, default: str | None = None) -> str:
        value = element.get(key)
        if value is None:
            if default is not None:
                return default
            self.fail(f"{where} {key}", "missing; this attribute is required")
        return value

    def child(self, element: ET.Element, tag: str, where: str, required: bool = False) -> ET.Element | None:
        found = element.findall(tag)
        if len(found) > 1:
            self.fail(f"{where} <{tag}>", f"expected one <{tag}> element, got {len(found)}")
        if not found and required:
            self.fail(f"{where} <{tag}>", "missing; this element is required")
        return found[0] if found else None

    def numbers(self, text: str, count: int, where: str, quantity: Quantity) -> tuple[float, ...]:
        """``count`` numbers separated by spaces, each finite and within ``quantity``'s sane range (SI)."""
        unit = quantity.si().unit
        items = text.split()
        hint = " (an unexpanded xacro expression: run xacro on the file first)" if "${" in text or "$(" in text \
            else ""
        if len(items) != count or not all(_NUMBER.fullmatch(v) for v in items):
            want = "a number" if count == 1 else f"{count} numbers separated by spaces"
            self.fail(where, f"expected {want} [{unit}], got {show(text)}{hint}")
        values = tuple(float(v) for v in items)
        bound = quantity.si().bound
        for v in values:
            if not math.isfinite(v) or abs(v) > bound:
                self.fail(where, f"expected finite numbers [{unit}] in a sane range (|x| <= {bound:g}), "
                                 f"got {show(text)}")
        return values

    def number(self, element: ET.Element, key: str, where: str, quantity: Quantity,
               default: float | None = None) -> float:
        text = element.get(key)
        if text is None:
            if default is not None:
                return default
            self.fail(f"{where} {key}", f"missing; expected a number [{quantity.si().unit}]")
        return self.numbers(text, 1, f"{where} {key}", quantity)[0]

    def origin(self, element: ET.Element | None, where: str, snap: bool = True) -> _Origin:
        """``<origin xyz rpy>`` (absent: identity), with near-multiples of π/2 and sub-picometre lengths snapped."""
        if element is None:
            return _Origin()
        where = f"{where} <origin>"
        xyz = list(self.numbers(element.get("xyz", "0 0 0"), 3, f"{where} xyz", LENGTH))
        rpy = list(self.numbers(element.get("rpy", "0 0 0"), 3, f"{where} rpy", ANGLE))
        if snap:
            for k, v in enumerate(xyz):
                if v != 0.0 and abs(v) < SNAP_LENGTH:
                    self.snaps.append(Snap(f"{where} xyz[{k}]", v, 0.0))
                    xyz[k] = 0.0
            for k, v in enumerate(rpy):
                rpy[k] = self.snap_angle(v, f"{where} rpy[{k}]")
        return _Origin(tuple(xyz), tuple(rpy))  # type: ignore[arg-type]

    def snap_angle(self, value: float, where: str) -> float:
        quarter = round(value / _QUARTER)
        target = quarter * _QUARTER if quarter else 0.0
        if value != target and abs(value - target) <= SNAP_ANGLE:
            self.snaps.append(Snap(where, value, target))
            return target
        return value


def _parse(text: str, source: str) -> ET.Element:
    match = _DECLARATION.search(text)
    if match:
        line = text.count("\n", 0, match.start()) + 1
        raise ModelError(source, f"line {line}", detail=f"a <!{match.group(1).upper()} declaration: refused (a URDF "
                                                        f"needs none, and entities can expand or fetch content)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(source, detail=f"not valid XML: {exc}") from None
    if root.tag != "robot":
        raise ModelError(source, f"<{root.tag}>", detail="expected the root element <robot> of a URDF file")
    return root


def _read_links(r: _Reader, root: ET.Element) -> dict[str, _Link]:
    links: dict[str, _Link] = {}
    for element in root.findall("link"):
        name = element.get("name")
        if not name:
            r.fail(f"<link> #{len(links) + 1}", "name: missing; every link needs a name")
        if name in links:
            r.fail(f"link {name!r}", "a second link of this name; link names must be unique")
        links[name] = _Link(name, element)
    return links


def _link_details(r: _Reader, link: _Link, inertial: bool = True) -> _Link:
    """Read a link's visual meshes and (``inertial``: for a link that moves) its <inertial> (checked: mass >= 0,
    a realisable tensor), once each."""
    where = f"link {link.name!r}"
    if inertial and not link.read_inertial:
        link.read_inertial = True
        _link_inertial(r, link, where)
    if not link.read:
        link.read = True
        _link_visuals(r, link, where)
    return link


def _link_inertial(r: _Reader, link: _Link, where: str) -> None:
    inertial = r.child(link.element, "inertial", where)
    if inertial is not None:
        iw = f"{where} <inertial>"
        link.com = r.origin(r.child(inertial, "origin", iw), iw)
        mass_el = r.child(inertial, "mass", iw, required=True)
        assert mass_el is not None
        link.mass = r.number(mass_el, "value", f"{iw} <mass>", MASS)
        if link.mass < 0:
            r.fail(f"{iw} <mass> value", f"expected a mass >= 0 [kg], got {link.mass:g}")
        inertia_el = r.child(inertial, "inertia", iw, required=True)
        assert inertia_el is not None
        iw = f"{iw} <inertia>"
        v = {k: r.number(inertia_el, k, iw, INERTIA) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        tensor = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                           [v["ixz"], v["iyz"], v["izz"]]])
        _check_tensor(r, tensor, iw)
        link.inertia = tensor


def _link_visuals(r: _Reader, link: _Link, where: str) -> None:
    for k, visual in enumerate(link.element.findall("visual")):
        vw = f"{where} <visual> #{k + 1}"
        geometry = r.child(visual, "geometry", vw)
        mesh = None if geometry is None else r.child(geometry, "mesh", f"{vw} <geometry>")
        if mesh is None:
            continue
        filename = r.attribute(mesh, "filename", f"{vw} <geometry> <mesh>")
        scale = r.numbers(mesh.get("scale", "1 1 1"), 3, f"{vw} <geometry> <mesh> scale", LENGTH)
        origin = r.origin(r.child(visual, "origin", vw), vw, snap=False)
        link.visuals.append((filename, scale, origin))  # type: ignore[arg-type]


def _check_tensor(r: _Reader, tensor: np.ndarray, where: str) -> None:
    """A physically realisable inertia: principal moments >= 0, each <= the sum of the other two."""
    moments = sorted(float(m) for m in np.linalg.eigvalsh(tensor))
    tol = 1e-12 * max(1.0, float(np.trace(tensor)))
    if moments[0] < -tol or moments[0] + moments[1] < moments[2] - tol:
        shown = ", ".join(f"{m:.6g}" for m in moments)
        r.fail(where, f"not physically realisable: the principal moments ({shown}) [kg·m²] must be >= 0 and each "
                      f"<= the sum of the other two")


def _read_joints(r: _Reader, root: ET.Element, links: Mapping[str, _Link]) -> dict[str, _Joint]:
    """Every joint's name, type, parent and child (the tree); the rest is read on use."""
    joints: dict[str, _Joint] = {}
    for element in root.findall("joint"):
        name = element.get("name")
        if not name:
            r.fail(f"<joint> #{len(joints) + 1}", "name: missing; every joint needs a name")
        where = f"joint {name!r}"
        if name in joints:
            r.fail(where, "a second joint of this name; joint names must be unique")
        jtype = r.attribute(element, "type", where)
        if jtype not in _JOINT_TYPES:
            r.fail(f"{where} type", f"expected one of {', '.join(_JOINT_TYPES)}, got {show(jtype)}")
        ends = {}
        for tag in ("parent", "child"):
            el = r.child(element, tag, where, required=True)
            assert el is not None
            link = r.attribute(el, "link", f"{where} <{tag}>")
            if link not in links:
                r.fail(f"{where} <{tag}> link", f"no link named {link!r} in the file")
            ends[tag] = link
        if ends["parent"] == ends["child"]:
            r.fail(f"{where} <child> link", f"the joint's parent and child are the same link {ends['child']!r}")
        joints[name] = _Joint(name, jtype, ends["parent"], ends["child"], element)
    return joints


def _joint_details(r: _Reader, joint: _Joint) -> _Joint:
    """Read a joint's origin, axis, limits, dynamics and mimic, once."""
    if joint.read:
        return joint
    joint.read = True
    element, jtype, where = joint.element, joint.type, f"joint {joint.name!r}"
    moving = jtype in ("revolute", "continuous", "prismatic")
    revolute = jtype != "prismatic"
    joint.origin = r.origin(r.child(element, "origin", where), where)
    axis_el = r.child(element, "axis", where)
    if moving and axis_el is not None:
        aw = f"{where} <axis> xyz"
        values = r.numbers(r.attribute(axis_el, "xyz", f"{where} <axis>"), 3, aw, UNIT_AXIS)
        norm = math.sqrt(sum(v * v for v in values))
        if norm < 1e-6:
            r.fail(aw, f"expected a direction (a nonzero vector), got {show(axis_el.get('xyz'))}")
        unit = [v / norm for v in values]
        for k, v in enumerate(unit):
            if v != 0.0 and abs(v) <= SNAP_AXIS:
                r.snaps.append(Snap(f"{aw}[{k}]", v, 0.0))
                unit[k] = 0.0
        joint.axis = _unit(unit)
    limit_el = r.child(element, "limit", where)
    if moving and limit_el is not None:
        lw = f"{where} <limit>"
        if jtype != "continuous":  # URDF ignores a continuous joint's lower/upper
            position = ANGLE if revolute else LENGTH
            lower = r.number(limit_el, "lower", lw, position, default=0.0)
            upper = r.number(limit_el, "upper", lw, position, default=0.0)
            if lower == upper == 0.0:  # URDF's defaults: written by tools for "not set"
                r.notes.append(f"{lw}: lower = upper = 0 read as no position limits")
            elif not lower < upper:
                r.fail(f"{lw} upper", f"expected lower < upper [{'rad' if revolute else 'm'}], got lower = "
                                      f"{lower:g}, upper = {upper:g}")
            else:
                joint.limit.update(lower=lower, upper=upper)
        for key, quantity in (("velocity", ANGULAR_SPEED if revolute else LINEAR_SPEED),
                              ("effort", TORQUE if revolute else FORCE)):
            value = r.number(limit_el, key, lw, quantity)  # required, as URDF says
            if value < 0:
                r.fail(f"{lw} {key}", f"expected a limit >= 0 [{quantity.si().unit}] (0: not set), got {value:g}")
            if value == 0.0:  # simulators' files write 0 for "not set"; armgen divides by a limit
                r.notes.append(f"{lw} {key} = 0 read as no {key} limit")
            else:
                joint.limit[key] = value
    elif jtype in ("revolute", "prismatic"):
        r.fail(f"{where} <limit>", f"missing; a {jtype} joint needs <limit lower upper velocity effort> "
                                   f"(a revolute joint without position limits is type=\"continuous\")")
    dynamics = r.child(element, "dynamics", where)
    if moving and dynamics is not None:
        dw = f"{where} <dynamics>"
        joint.damping = r.number(dynamics, "damping", dw, VISCOUS_ROTARY if revolute else VISCOUS_LINEAR,
                                 default=0.0)
        joint.friction = r.number(dynamics, "friction", dw, TORQUE if revolute else FORCE, default=0.0)
        for key, value in (("damping", joint.damping), ("friction", joint.friction)):
            if value < 0:
                r.fail(f"{dw} {key}", f"expected a value >= 0, got {value:g}")
    mimic_el = r.child(element, "mimic", where)
    if mimic_el is not None:
        mw = f"{where} <mimic>"
        leader = r.attribute(mimic_el, "joint", mw)
        joint.mimic = (leader, r.number(mimic_el, "multiplier", mw, UNIT_AXIS, default=1.0),
                       r.number(mimic_el, "offset", mw, ANGLE if revolute else LENGTH, default=0.0))
    return joint


def _unit(vector: list[float]) -> tuple[float, float, float]:
    """``vector / |vector|`` as a fixed point of normalising (the model reader normalises again, and one division
    by a hypot that rounds to 1 - ε changes the last bit: a second round gives back the same numbers)."""
    axis = tuple(vector)
    for _ in range(4):
        norm = math.hypot(*axis)
        if norm == 1.0:
            break
        axis = tuple(v / norm for v in axis)
    return axis  # type: ignore[return-value]


# ---------------------------------------------------------------------------
# Transforms (exact where the angles are multiples of π/2)


def _rotation(rpy: tuple[float, float, float]) -> np.ndarray:
    (cr, sr), (cp, sp), (cy, sy) = (cos_sin(a) for a in rpy)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def _transform(origin: _Origin) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = _rotation(origin.rpy)
    out[:3, 3] = origin.xyz
    return out


def _motion(joint: _Joint, value: float) -> np.ndarray:
    """The joint's motion at ``value``: a turn about or a slide along its axis."""
    out = np.eye(4)
    k = np.array(joint.axis)
    if joint.type == "prismatic":
        out[:3, 3] = k * value
    elif value != 0.0:
        out[:3, :3] = axis_rotation(k, value)
    return out


def _compose(a: np.ndarray | None, b: np.ndarray) -> np.ndarray:
    return b if a is None else a @ b


def _pose(matrix: np.ndarray | None, original: _Origin | None = None) -> Pose:
    """A 4x4 transform as a Pose; ``original`` (the single URDF origin it came from) keeps the file's numbers."""
    if matrix is None:
        return Pose()
    if original is not None:
        return Pose(tuple(float(v) for v in original.xyz), tuple(float(v) for v in original.rpy))  # type: ignore[arg-type]
    rpy = [float(v) for v in rpy_from_matrix(matrix)]
    for k, v in enumerate(rpy):  # a product of exact quarter turns: exact again
        quarter = round(v / _QUARTER)
        if abs(v - quarter * _QUARTER) < 1e-12:
            rpy[k] = quarter * _QUARTER if quarter else 0.0
    xyz = [0.0 if abs(float(v)) < SNAP_LENGTH else float(v) for v in matrix[:3, 3]]
    return Pose(tuple(xyz), tuple(rpy))  # type: ignore[arg-type]


# ---------------------------------------------------------------------------
# The chain


class _Body:
    """Mass properties summed over the URDF links rigidly attached to one model link, in that link's frame."""

    def __init__(self) -> None:
        self.parts: list[tuple[float, np.ndarray, np.ndarray]] = []  # (mass, com, inertia about com)

    def add(self, link: _Link, frame: np.ndarray | None) -> None:
        if link.inertia is None:
            return
        rot = _rotation(link.com.rpy)
        com = np.array(link.com.xyz, dtype=float)
        if frame is not None:
            rot = frame[:3, :3] @ rot
            com = frame[:3, :3] @ com + frame[:3, 3]
        inertia = link.inertia if np.array_equal(rot, np.eye(3)) else rot @ link.inertia @ rot.T
        if link.mass == 0.0 and not inertia.any():
            return
        self.parts.append((link.mass, com, inertia))

    def inertial(self) -> Inertial:
        if not self.parts:
            return Inertial()
        if len(self.parts) == 1:  # one link: its numbers as the file gives them
            mass, com, inertia = self.parts[0]
        else:
            mass = sum(m for m, _, _ in self.parts)
            com = sum(m * c for m, c, _ in self.parts) / mass if mass > 0 else np.zeros(3)
            inertia = np.zeros((3, 3))
            for m, c, i in self.parts:  # parallel axes: I_c = I + m (|d|² E - d dᵀ), d = c_k - c
                d = c - com
                inertia = inertia + i + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
        inertia = (inertia + inertia.T) / 2  # R I Rᵀ is symmetric up to rounding; the model wants it exactly
        return Inertial(mass=float(mass), com=tuple(float(v) for v in com),  # type: ignore[arg-type]
                        inertia=tuple(tuple(float(v) for v in row) for row in inertia))  # type: ignore[arg-type]


def _model_name(name: str) -> str:
    """A robot name as a model name: lower case, C identifier characters, not a system header's."""
    text = re.sub(r"[^a-z0-9_]", "_", name.lower()).strip("_")[:MAX_NAME] or "robot"
    if text[0].isdigit():
        text = f"r{text}"[:MAX_NAME]
    if text in RESERVED_NAMES or text.endswith("intrin"):
        text = f"{text}_arm"
    return text


def _joint_name(name: str, taken: set[str]) -> str:
    text = re.sub(r"[^A-Za-z0-9_]", "_", name)[:MAX_NAME] or "joint"
    if text[0].isdigit():
        text = f"j{text}"[:MAX_NAME]
    base, k = text, 2
    while text in taken:
        suffix = f"_{k}"
        text, k = base[:MAX_NAME - len(suffix)] + suffix, k + 1
    return text


def reads_urdf(text: str, source: str = "<urdf>", *, base: str | None = None, tip: str | None = None,
               name: str | None = None, hold: Mapping[str, float] | None = None) -> UrdfImport:
    """URDF text as a model (see ``read_urdf``)."""
    r = _Reader(source)
    root = _parse(text, source)
    for element in root:
        if isinstance(element.tag, str) and element.tag.startswith("{") and "xacro" in element.tag:
            r.fail(f"<{element.tag.split('}')[1]}>", "a xacro element: this is a xacro file; expand it first "
                                                     "(`xacro arm.urdf.xacro > arm.urdf`)")
    links = _read_links(r, root)
    if not links:
        r.fail("<robot>", "expected at least one <link>, got none")
    joints = _read_joints(r, root, links)
    children: dict[str, list[_Joint]] = {n: [] for n in links}
    parent_of: dict[str, _Joint] = {}
    for joint in joints.values():
        if joint.child in parent_of:
            other = parent_of[joint.child]
            r.fail(f"joint {joint.name!r} <child> link",
                   f"link {joint.child!r} is already the child of joint {other.name!r}: a link with two parents "
                   f"closes a loop, and URDF describes trees only")
        parent_of[joint.child] = joint
        children[joint.parent].append(joint)
    roots = [n for n in links if n not in parent_of]
    if not roots:
        r.fail("<robot>", "every link is some joint's child: the joints form a closed loop (URDF describes trees)")
    if len(roots) > 1:
        r.fail("<robot>", f"expected one root link (a URDF is one tree), got {len(roots)}: "
                          f"{_names(roots)}; connect them by joints")
    reachable = set(_walk(roots[0], children))
    if len(reachable) < len(links):
        loop = [n for n in links if n not in reachable]
        r.fail("<robot>", f"links {_names(loop)} are not reachable from the root {roots[0]!r}: their joints form "
                          f"a closed loop (URDF describes trees)")

    base = roots[0] if base is None else base
    if base not in links:
        r.fail("base", f"expected a link of the file, got {show(base)} (links: {_names(list(links))})")
    depth = {base: 0}
    for link in _walk(base, children):
        for joint in children[link]:
            depth[joint.child] = depth[link] + 1
    if tip is None:
        leaves = sorted((n for n in depth if not children[n]), key=lambda n: (-depth[n], n))
        deepest = [n for n in leaves if depth[n] == depth[leaves[0]]]
        if len(deepest) > 1:
            listed = ", ".join(f"{n!r} ({depth[n]} joints)" for n in leaves[:20])
            more = f" and {len(leaves) - 20} more" if len(leaves) > 20 else ""
            r.fail("tip", f"the chain's end is ambiguous: {len(deepest)} leaves are deepest; pass --tip LINK "
                          f"(tip=) naming one. Leaves below {base!r}: {listed}{more}")
        tip = leaves[0]
    elif tip not in links:
        r.fail("tip", f"expected a link of the file, got {show(tip)} (links: {_names(list(links))})")
    if tip not in depth:
        r.fail("tip", f"link {tip!r} is not below the base {base!r}: the chain runs from the base down to the tip")
    path: list[_Joint] = []
    link = tip
    while link != base:
        path.append(parent_of[link])
        link = parent_of[link].parent
    path.reverse()
    on_path = {j.name for j in path}
    moving = [j for j in path if j.type != "fixed"]
    for joint in path:
        _joint_details(r, joint)
        if joint.type in ("floating", "planar"):
            r.fail(f"joint {joint.name!r} type", f"a {joint.type} joint on the chain: armgen models serial arms "
                                                 f"of revolute, continuous, prismatic and fixed joints")
        if joint.mimic is not None and joint.type != "fixed":
            r.fail(f"joint {joint.name!r} <mimic>", f"a mimic joint on the chain (it follows {joint.mimic[0]!r}): "
                                                    f"armgen's joints move independently")
    if not moving:
        r.fail("tip", f"no moving joint between base {base!r} and tip {tip!r}")

    _check_hold(r, hold or {}, joints, on_path)
    # Each segment: the links rigidly attached to the base (index 0) or to moving joint i's child link (index i),
    # walked from that link with every joint but the chain's next moving one held.
    segment_roots = [base] + [j.child for j in moving]
    stops = [j.name for j in moving] + [None]
    frames: dict[str, np.ndarray | None] = {}
    single: dict[str, _Origin | None] = {}  # the one URDF origin a frame came from, to keep the file's numbers
    bodies = [_Body() for _ in segment_roots]
    meshes: list[Mesh] = []
    held: dict[str, float] = {}
    for index, (start, stop) in enumerate(zip(segment_roots, stops, strict=True)):
        frames[start], single[start] = None, None
        stack = [start]
        while stack:
            link = stack.pop()
            frame = frames[link]
            _link_details(r, links[link], inertial=index > 0)  # links fixed to the base never move
            if index > 0:
                bodies[index].add(links[link], frame)
            for filename, scale, origin in links[link].visuals:
                pose = _pose(_compose(frame, _transform(origin)))
                meshes.append(Mesh(index, link, filename, scale, pose))
            for joint in children[link]:
                if joint.name == stop:
                    continue
                if joint.type in ("floating", "planar"):
                    r.fail(f"joint {joint.name!r} type", f"a {joint.type} joint below the base: armgen holds "
                                                         f"branches off the chain at fixed positions, and a "
                                                         f"{joint.type} joint has none")
                _joint_details(r, joint)
                step, value = _transform(joint.origin), 0.0
                if joint.name not in on_path and joint.type != "fixed":
                    value = _held(r, joint, joints, on_path, hold or {})
                    held[joint.name] = value
                    if value != 0.0:
                        step = step @ _motion(joint, value)
                plain = frame is None and value == 0.0
                frames[joint.child] = _compose(frame, step)
                single[joint.child] = joint.origin if plain else None
                stack.append(joint.child)

    def segment_end(index: int) -> str:
        return moving[index].parent

    model_joints = []
    taken: set[str] = set()
    renamed = []
    for i, joint in enumerate(moving):
        end = segment_end(i)
        before = frames[end] if i > 0 else None  # before the first joint: model.base (below)
        own = _transform(joint.origin)
        origin = _pose(own, joint.origin) if before is None else _pose(before @ own)
        revolute = joint.type != "prismatic"
        position = (joint.limit.get("lower", -math.inf), joint.limit.get("upper", math.inf))
        limits = Limits(position=position, velocity=joint.limit.get("velocity", math.inf),
                        effort=joint.limit.get("effort", math.inf))
        model_name = _joint_name(joint.name, taken)
        taken.add(model_name)
        if model_name != joint.name:
            renamed.append((joint.name, model_name))
        model_joints.append(Joint(name=model_name, type="revolute" if revolute else "prismatic", limits=limits,
                                  link=bodies[i + 1].inertial(), drive=Drive(viscous=joint.damping,
                                                                             coulomb=joint.friction),
                                  origin=origin, axis=joint.axis))
    base_pose = _pose(frames[segment_end(0)], single[segment_end(0)])
    tool_pose = _pose(frames[tip], single[tip])
    robot_name = name if name is not None else _model_name(root.get("name") or Path(source).stem)
    snapped = f"; {len(r.snaps)} number(s) snapped (angles within {SNAP_ANGLE:g} rad of a multiple of 90°, " \
              f"lengths below {SNAP_LENGTH:g} m)" if r.snaps else ""
    description = (f"Imported from {Path(source).name} (URDF robot {root.get('name') or '?'!r}), chain "
                   f"{base} -> {tip}{snapped}")[:1000]
    model = RobotModel(name=robot_name, joints=tuple(model_joints), base=base_pose, tool=tool_pose,
                       description=description)
    try:
        model = validate(model, source)
    except ModelError as exc:  # name the URDF joint behind joints[i]
        raise ModelError(source, _where(exc.field, moving), detail=exc.detail) from None
    return UrdfImport(model=model, source=source, base=base, tip=tip, snaps=tuple(r.snaps),
                      held=tuple(sorted(held.items())), meshes=tuple(meshes), renamed=tuple(renamed),
                      notes=tuple(r.notes))


def _where(field: str | None, moving: list[_Joint]) -> str:
    """A model field path with the URDF joint behind ``joints[i]``: ``joint 'j2' (model joints[1].link)``."""
    match = re.match(r"joints\[(\d+)\]", field or "")
    if not match:
        return f"model {field}"
    return f"joint {moving[int(match.group(1))].name!r} (model {field})"


def _check_hold(r: _Reader, hold: Mapping[str, float], joints: Mapping[str, _Joint], on_path: set[str]) -> None:
    """Each ``hold`` entry names a moving joint off the chain, not a mimic, with a value within its limits."""
    for key, value in hold.items():
        where = f"hold {key}"
        if key not in joints:
            r.fail(where, f"no joint named {key!r} in the file")
        joint = _joint_details(r, joints[key])
        if joint.type not in ("revolute", "continuous", "prismatic"):
            r.fail(where, f"a {joint.type} joint has no position to hold")
        if key in on_path:
            r.fail(where, "a joint on the chain moves; only joints off the chain are held")
        if joint.mimic is not None:
            r.fail(where, f"joint {key!r} follows {joint.mimic[0]!r} (mimic); hold that joint instead")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            r.fail(where, f"expected a finite number [{'m' if joint.type == 'prismatic' else 'rad'}], got "
                          f"{show(value)}")
        lo, hi = joint.limit.get("lower", -math.inf), joint.limit.get("upper", math.inf)
        if not lo <= value <= hi:
            r.fail(where, f"expected a position within the joint's limits [{lo:g}, {hi:g}], got {value:g}")


def _held(r: _Reader, joint: _Joint, joints: Mapping[str, _Joint], on_path: set[str],
          hold: Mapping[str, float]) -> float:
    """The position a joint off the chain is held at: ``hold[name]``, its mimic leader's (scaled), or 0."""
    if joint.mimic is None:
        return float(hold.get(joint.name, 0.0))
    leader_name, multiplier, offset = joint.mimic
    where = f"joint {joint.name!r} <mimic> joint"
    leader = joints.get(leader_name)
    if leader is None:
        r.fail(where, f"no joint named {leader_name!r} in the file")
    _joint_details(r, leader)
    if leader_name in on_path:
        r.fail(where, f"follows {leader_name!r}, a joint of the chain: the branch would move with the chain, "
                      f"which a held branch does not")
    if leader.mimic is not None:
        r.fail(where, f"follows {leader_name!r}, itself a mimic joint; follow the leading joint")
    return multiplier * float(hold.get(leader_name, 0.0)) + offset


def _walk(start: str, children: Mapping[str, list[_Joint]]) -> Iterator[str]:
    """Links below ``start`` (itself included), parents before children; iterative (a chain may be deep)."""
    stack = [start]
    seen = set()
    while stack:
        link = stack.pop()
        if link in seen:  # unreachable for a tree; guards a loop through the start
            continue
        seen.add(link)
        yield link
        stack.extend(j.child for j in reversed(children[link]))


def _names(names: list[str], limit: int = 12) -> str:
    shown = ", ".join(repr(n) for n in names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


def read_urdf(path: str | Path, *, base: str | None = None, tip: str | None = None, name: str | None = None,
              hold: Mapping[str, float] | None = None) -> UrdfImport:
    """Read the serial chain ``base`` → ``tip`` of a URDF file (see the module docstring).

    ``name`` overrides the robot's name (default: the URDF robot name as a C identifier); ``hold`` gives
    positions [rad or m] for joints off the chain (default 0).

    Raises:
        ModelError: naming the file, the element, the attribute, what was expected and what arrived.
    """
    path = Path(path)
    source = path.name
    try:
        with path.open("rb") as stream:
            raw = stream.read(MAX_URDF_BYTES + 1)
    except FileNotFoundError:
        raise ModelError(str(path), detail="no such URDF file") from None
    except IsADirectoryError:
        raise ModelError(str(path), detail="is a folder, expected a URDF file") from None
    except OSError as exc:
        raise ModelError(str(path), detail=f"cannot read the URDF file: {exc.strerror or exc}") from None
    if len(raw) > MAX_URDF_BYTES:
        raise ModelError(source, detail=f"larger than {MAX_URDF_BYTES // (1024 * 1024)} MiB; a URDF file is "
                                        f"10-200 kB of XML")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ModelError(source, detail=f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return reads_urdf(text, source, base=base, tip=tip, name=name, hold=hold)


def load_urdf(path: str | Path, *, base: str | None = None, tip: str | None = None, name: str | None = None,
              hold: Mapping[str, float] | None = None) -> RobotModel:
    """The model of a URDF file's chain ``base`` → ``tip`` (``read_urdf(...).model``)."""
    return read_urdf(path, base=base, tip=tip, name=name, hold=hold).model


def loads_urdf(text: str, source: str = "<urdf>", *, base: str | None = None, tip: str | None = None,
               name: str | None = None, hold: Mapping[str, float] | None = None) -> RobotModel:
    """The model of URDF text's chain ``base`` → ``tip`` (``reads_urdf(...).model``)."""
    return reads_urdf(text, source, base=base, tip=tip, name=name, hold=hold).model

