"""Robot description: a frozen, validated model of a serial arm.

A model is read from a TOML file (``load_model``) or made in Python
(``RobotBuilder``). Both produce the same ``RobotModel``; everything downstream
(symbolic derivation, emission, the manifest the runtime reads) sees only it.

Units inside a ``RobotModel`` are SI: metres, radians, kilograms, seconds.
The TOML file takes angles in degrees (``alpha``, revolute ``offset``, revolute
limits, ``rpy``), which is what people write in DH tables; the Python builder
takes radians, which is what Python robotics code uses.

Nothing in a model file is ever evaluated: every value must already be a TOML
number, string, array or table of the documented kind.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

JointType = Literal["revolute", "prismatic"]
DHConvention = Literal["standard", "modified"]
ElementaryOp = Literal["Rx", "Ry", "Rz", "Tx", "Ty", "Tz"]

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

NAME_CHARS = set("abcdefghijklmnopqrstuvwxyz0123456789_")
JOINT_NAME_CHARS = NAME_CHARS | set("ABCDEFGHIJKLMNOPQRSTUVWXYZ")


class ModelError(ValueError):
    """A model description is invalid; the message names the file and field."""


@dataclass(frozen=True)
class Limits:
    """Joint limits. Position [rad or m], velocity [rad/s or m/s], effort [N·m or N]."""

    position: tuple[float, float] = (-math.inf, math.inf)
    velocity: float = math.inf
    effort: float = math.inf


@dataclass(frozen=True)
class Box:
    """A solid box fixed to a link frame, edges along the frame's axes.

    ``size`` [m] along the link frame's x, y, z; ``center`` [m] in the link
    frame; ``density`` [kg/m³].
    """

    size: Vec3
    center: Vec3
    density: float

    @property
    def mass(self) -> float:
        """Mass [kg]."""
        return self.density * self.size[0] * self.size[1] * self.size[2]

    @property
    def inertia(self) -> Mat3:
        """Inertia about the centre of mass in link-frame axes [kg·m²].

        ``I_xx = m (b² + c²) / 12`` for edges a, b, c along x, y, z (the seed
        report prints ``m/12 × b² × c²``, which is wrong).
        """
        m = self.mass
        a, b, c = self.size
        return (
            (m * (b * b + c * c) / 12.0, 0.0, 0.0),
            (0.0, m * (a * a + c * c) / 12.0, 0.0),
            (0.0, 0.0, m * (a * a + b * b) / 12.0),
        )


@dataclass(frozen=True)
class Inertial:
    """Mass properties of one link, expressed in that link's DH frame.

    ``mass`` [kg]; ``com`` [m] centre of mass; ``inertia`` [kg·m²] about the
    centre of mass, link-frame axes. ``box`` is kept when the link was given as
    geometry, for drawing.
    """

    mass: float = 0.0
    com: Vec3 = (0.0, 0.0, 0.0)
    inertia: Mat3 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    box: Box | None = None

    @classmethod
    def from_box(cls, box: Box) -> Inertial:
        return cls(mass=box.mass, com=box.center, inertia=box.inertia, box=box)


@dataclass(frozen=True)
class Drive:
    """The joint's motor and transmission, and its friction.

    ``rotor_inertia`` [kg·m²] of the motor, reflected through ``gear_ratio``
    (motor turns per joint turn) as ``gear_ratio² · rotor_inertia`` on the
    diagonal of D(q); ``viscous`` [N·m·s/rad or N·s/m] and ``coulomb``
    [N·m or N] friction at the joint.
    """

    rotor_inertia: float = 0.0
    gear_ratio: float = 1.0
    viscous: float = 0.0
    coulomb: float = 0.0

    @property
    def reflected_inertia(self) -> float:
        """Armature on the joint side [kg·m² or kg]."""
        return self.gear_ratio * self.gear_ratio * self.rotor_inertia


@dataclass(frozen=True)
class Joint:
    """One row of the DH table and the link it moves.

    Standard DH: ``A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)``; modified (Craig):
    ``A_i = Rx(alpha) Tx(a) Rz(theta) Tz(d)``, where ``a``, ``alpha`` are then
    the previous link's. Revolute: ``theta = q + offset``; prismatic:
    ``d = d + q + offset`` and ``theta`` fixed at 0. ``a``, ``d`` [m]; ``alpha``
    [rad]; ``offset`` [rad] (revolute) or [m] (prismatic).
    """

    name: str
    type: JointType
    a: float
    alpha: float
    d: float
    offset: float = 0.0
    theta: float = 0.0  # prismatic only: the fixed rotation about z [rad]
    limits: Limits = field(default_factory=Limits)
    link: Inertial = field(default_factory=Inertial)
    drive: Drive = field(default_factory=Drive)

    @property
    def unit(self) -> str:
        """Unit of this joint's coordinate."""
        return "rad" if self.type == "revolute" else "m"


@dataclass(frozen=True)
class Pose:
    """A rigid transform: translation ``xyz`` [m], then rotation
    ``R = Rz(yaw) Ry(pitch) Rx(roll)`` from ``rpy`` = (roll, pitch, yaw) [rad]."""

    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)

    @property
    def is_identity(self) -> bool:
        return self.xyz == (0.0, 0.0, 0.0) and self.rpy == (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ElementaryStep:
    """One factor of an elementary-transform sequence.

    A rotation (``Rx``/``Ry``/``Rz``) or translation (``Tx``/``Ty``/``Tz``)
    either by a joint coordinate (``joint``, 1-based) or by a constant
    ``value`` [rad or m].
    """

    op: ElementaryOp
    joint: int | None = None
    value: float = 0.0


@dataclass(frozen=True)
class RobotModel:
    """A validated serial arm. ``gravity`` [m/s²] in the base frame.

    The base frame is the robot's reference frame: every generated pose and
    Jacobian is expressed in it. ``base`` is ``base_T_link0``, the pose of DH
    frame 0 in the base frame (a pedestal or mounting offset); ``tool`` is
    ``link_n_T_tool``.
    ``elementary`` optionally restates the chain as elementary transforms
    (the seed report's "homogeneous transformation" form); derivation checks
    that it equals the DH chain.
    """

    name: str
    joints: tuple[Joint, ...]
    gravity: Vec3 = (0.0, 0.0, -9.81)
    convention: DHConvention = "standard"
    base: Pose = field(default_factory=Pose)
    tool: Pose = field(default_factory=Pose)
    elementary: tuple[ElementaryStep, ...] = ()
    description: str = ""

    @property
    def dof(self) -> int:
        return len(self.joints)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (SI units), for hashing and the manifest."""
        return _finite_json(asdict(self))

    def sha256(self) -> str:
        """Hash of the model's content, independent of file formatting."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def _finite_json(value: Any, key: str = "") -> Any:
    """Plain JSON data: ±inf (unset limits) as None, and every number a float except
    the integer field ``joint``, so that 400 and 400.0 give the same hash."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and key != "joint":
        value = float(value)
    if isinstance(value, float) and math.isinf(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_json(v, k) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_json(v, key) for v in value]
    return value


# ---------------------------------------------------------------------------
# Validation shared by the file loader and the builder


def validate(model: RobotModel, source: str = "<model>") -> RobotModel:
    """Check physical consistency that per-field parsing cannot see."""

    def fail(path: str, msg: str) -> None:
        raise ModelError(f"{source}: {path}: {msg}")

    if not model.name or not set(model.name) <= NAME_CHARS or model.name[0].isdigit():
        fail("name", f"expected a C identifier in lower case (a-z, 0-9, _), got {model.name!r}")
    if not model.joints:
        fail("joints", "expected at least one joint, got none")
    for path, vector, unit in (("gravity", model.gravity, "m/s²"), ("base.xyz", model.base.xyz, "m"),
                               ("base.rpy", model.base.rpy, "rad"), ("tool.xyz", model.tool.xyz, "m"),
                               ("tool.rpy", model.tool.rpy, "rad")):
        values = tuple(vector)
        if len(values) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                       for v in values):
            fail(path, f"expected 3 finite numbers [{unit}], got {values!r}")
    names = [j.name for j in model.joints]
    for i, joint in enumerate(model.joints):
        where = f"joints[{i}]"
        if not joint.name or not set(joint.name) <= JOINT_NAME_CHARS or joint.name[0].isdigit():
            fail(f"{where}.name", f"expected an identifier (letters, digits, _), got {joint.name!r}")
        if names.count(joint.name) > 1:
            fail(f"{where}.name", f"duplicate joint name {joint.name!r}")
        lo, hi = joint.limits.position
        if not lo < hi:
            fail(f"{where}.limits.position", f"expected lower < upper, got [{lo}, {hi}]")
        if joint.limits.velocity <= 0 or joint.limits.effort <= 0:
            fail(f"{where}.limits", "expected positive velocity and effort limits")
        _check_inertial(joint.link, f"{where}.link", fail)
    for k, step in enumerate(model.elementary):
        if step.joint is not None and not 1 <= step.joint <= model.dof:
            fail(f"elementary[{k}].joint", f"expected a joint number 1..{model.dof}, got {step.joint}")
    used = sorted(s.joint for s in model.elementary if s.joint is not None)
    if model.elementary and used != list(range(1, model.dof + 1)):
        fail("elementary", f"expected each joint 1..{model.dof} exactly once, got {used}")
    return model


def _check_inertial(link: Inertial, where: str, fail: Any) -> None:
    if link.mass < 0:
        fail(f"{where}.mass", f"expected a mass >= 0 [kg], got {link.mass}")
    inertia = link.inertia
    for r in range(3):
        for c in range(3):
            if inertia[r][c] != inertia[c][r]:
                fail(f"{where}.inertia", "expected a symmetric tensor")
    ixx, iyy, izz = inertia[0][0], inertia[1][1], inertia[2][2]
    if min(ixx, iyy, izz) < 0:
        fail(f"{where}.inertia", f"expected non-negative diagonal, got ({ixx}, {iyy}, {izz})")
    # Physical realisability: the principal moments (eigenvalues) are >= 0 and obey the
    # triangle inequality (a body's mass distribution exists only then).
    moments = sorted(float(v) for v in np.linalg.eigvalsh(np.array(inertia, dtype=float)))
    tol = 1e-12 * max(1.0, ixx + iyy + izz)
    if moments[0] < -tol or moments[0] + moments[1] < moments[2] - tol:
        shown = ", ".join(f"{m:.6g}" for m in moments)
        fail(
            f"{where}.inertia",
            f"not physically realisable: the principal moments ({shown}) must be >= 0 and each <= the sum "
            f"of the other two",
        )


# ---------------------------------------------------------------------------
# TOML loading


class _Reader:
    """Typed access to one TOML table, with errors naming the field path."""

    def __init__(self, source: str, path: str, table: Mapping[str, Any]) -> None:
        self.source, self.path, self.table = source, path, table

    def _where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, msg: str) -> ModelError:
        return ModelError(f"{self.source}: {self._where(key)}: {msg}")

    def check_keys(self, allowed: Sequence[str]) -> None:
        for key in self.table:
            if key not in allowed:
                raise self.error(key, f"unknown field; expected one of {', '.join(sorted(allowed))}")

    def has(self, key: str) -> bool:
        return key in self.table

    def number(self, key: str, unit: str, default: float | None = None) -> float:
        if key not in self.table:
            if default is None:
                raise self.error(key, f"missing; expected a number [{unit}]")
            return default
        return self._as_number(key, self.table[key], unit)

    def _as_number(self, key: str, value: Any, unit: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"expected a number [{unit}], got {_show(value)}")
        if not math.isfinite(value):
            raise self.error(key, f"expected a finite number [{unit}], got {value}")
        return float(value)

    def vector(self, key: str, length: int, unit: str, default: Sequence[float] | None = None) -> tuple[float, ...]:
        if key not in self.table:
            if default is None:
                raise self.error(key, f"missing; expected {length} numbers [{unit}]")
            return tuple(default)
        value = self.table[key]
        if not isinstance(value, list) or len(value) != length:
            raise self.error(key, f"expected an array of {length} numbers [{unit}], got {_show(value)}")
        return tuple(self._as_number(f"{key}[{k}]", v, unit) for k, v in enumerate(value))

    def string(self, key: str, choices: Sequence[str] | None = None, default: str | None = None) -> str:
        if key not in self.table:
            if default is None:
                raise self.error(key, "missing; expected a string")
            return default
        value = self.table[key]
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {_show(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, f"expected one of {', '.join(repr(c) for c in choices)}, got {value!r}")
        return value

    def sub(self, key: str) -> _Reader | None:
        if key not in self.table:
            return None
        value = self.table[key]
        if not isinstance(value, dict):
            raise self.error(key, f"expected a table, got {_show(value)}")
        return _Reader(self.source, self._where(key), value)

    def tables(self, key: str) -> list[_Reader]:
        value = self.table.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, f"expected an array of tables, got {_show(value)}")
        return [_Reader(self.source, f"{self._where(key)}[{i}]", v) for i, v in enumerate(value)]


def _show(value: Any) -> str:
    """A value as the user wrote it, for error messages."""
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    text = repr(value)
    return text if len(text) < 60 else text[:57] + "..."


def load_model(path: str | Path) -> RobotModel:
    """Read and validate a robot description file (TOML).

    Raises:
        ModelError: naming the file, the field path and what was expected.
    """
    path = Path(path)
    source = path.name
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelError(f"{path}: no such model file") from None
    except UnicodeDecodeError as exc:
        raise ModelError(f"{source}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{source}: not valid TOML: {exc}") from None
    return parse_model(data, source)


def parse_model(data: Mapping[str, Any], source: str = "<model>") -> RobotModel:
    """Build a model from already-parsed TOML data (see ``load_model``)."""
    top = _Reader(source, "", data)
    top.check_keys(["name", "description", "gravity", "dh_convention", "base", "tool", "joints", "elementary"])
    name = top.string("name")
    convention = top.string("dh_convention", ["standard", "modified"], default="standard")
    gravity = top.vector("gravity", 3, "m/s²", default=(0.0, 0.0, -9.81))
    joint_tables = top.tables("joints")
    if not joint_tables:
        raise top.error("joints", "missing; expected at least one [[joints]] table")
    joints = tuple(_parse_joint(j, i) for i, j in enumerate(joint_tables))
    steps = tuple(_parse_step(s) for s in top.tables("elementary"))
    model = RobotModel(
        name=name,
        description=top.string("description", default=""),
        joints=joints,
        gravity=gravity,  # type: ignore[arg-type]
        convention=convention,  # type: ignore[arg-type]
        base=_parse_pose(top.sub("base")),
        tool=_parse_pose(top.sub("tool")),
        elementary=steps,
    )
    return validate(model, source)


def _parse_pose(r: _Reader | None) -> Pose:
    if r is None:
        return Pose()
    r.check_keys(["xyz", "rpy"])
    xyz = r.vector("xyz", 3, "m", default=(0.0, 0.0, 0.0))
    rpy = r.vector("rpy", 3, "deg", default=(0.0, 0.0, 0.0))
    return Pose(xyz=xyz, rpy=tuple(math.radians(v) for v in rpy))  # type: ignore[arg-type]


def _parse_joint(r: _Reader, index: int) -> Joint:
    r.check_keys(["name", "type", "a", "alpha", "d", "offset", "theta", "limits", "link", "drive"])
    jtype = r.string("type", ["revolute", "prismatic"])
    revolute = jtype == "revolute"
    if revolute and r.has("theta"):
        raise r.error("theta", "only prismatic joints have a fixed theta; a revolute joint uses offset")
    offset = r.number("offset", "deg" if revolute else "m", default=0.0)
    limits = _parse_limits(r.sub("limits"), revolute)
    link_reader = r.sub("link")
    return Joint(
        name=r.string("name", default=f"q{index + 1}"),
        type=jtype,  # type: ignore[arg-type]
        a=r.number("a", "m"),
        alpha=math.radians(r.number("alpha", "deg")),
        d=r.number("d", "m", default=None if revolute else 0.0),  # prismatic: q adds to d
        offset=math.radians(offset) if revolute else offset,
        theta=math.radians(r.number("theta", "deg", default=0.0)),
        limits=limits,
        link=_parse_link(link_reader) if link_reader else Inertial(),
        drive=_parse_drive(r.sub("drive"), revolute),
    )


def _parse_drive(r: _Reader | None, revolute: bool) -> Drive:
    if r is None:
        return Drive()
    r.check_keys(["rotor_inertia", "gear_ratio", "viscous", "coulomb"])
    drive = Drive(
        rotor_inertia=r.number("rotor_inertia", "kg·m²", default=0.0),
        gear_ratio=r.number("gear_ratio", "motor turns per joint turn", default=1.0),
        viscous=r.number("viscous", "N·m·s/rad" if revolute else "N·s/m", default=0.0),
        coulomb=r.number("coulomb", "N·m" if revolute else "N", default=0.0),
    )
    for key in ("rotor_inertia", "viscous", "coulomb"):
        if getattr(drive, key) < 0:
            raise r.error(key, f"expected a value >= 0, got {getattr(drive, key)}")
    if drive.gear_ratio <= 0:
        raise r.error("gear_ratio", f"expected a positive ratio, got {drive.gear_ratio}")
    return drive


def _parse_limits(r: _Reader | None, revolute: bool) -> Limits:
    if r is None:
        return Limits()
    r.check_keys(["position", "velocity", "effort"])
    scale = math.pi / 180.0 if revolute else 1.0
    pos_unit, vel_unit = ("deg", "deg/s") if revolute else ("m", "m/s")
    lo, hi = r.vector("position", 2, pos_unit, default=(-math.inf, math.inf))
    if not lo < hi:
        raise r.error("position", f"expected lower < upper [{pos_unit}], got [{lo:g}, {hi:g}]")
    return Limits(
        position=(lo * scale, hi * scale),
        velocity=r.number("velocity", vel_unit, default=math.inf) * scale,
        effort=r.number("effort", "N·m" if revolute else "N", default=math.inf),
    )


def _parse_link(r: _Reader) -> Inertial:
    r.check_keys(["box", "mass", "com", "inertia"])
    box = r.sub("box")
    if box is not None:
        for key in ("mass", "com", "inertia"):
            if r.has(key):
                raise r.error(key, "give either box or mass/com/inertia, not both")
        box.check_keys(["size", "center", "density"])
        size = box.vector("size", 3, "m")
        if min(size) <= 0:
            raise box.error("size", f"expected positive edge lengths [m], got {list(size)}")
        density = box.number("density", "kg/m³")
        if density <= 0:
            raise box.error("density", f"expected a positive density [kg/m³], got {density}")
        return Inertial.from_box(
            Box(size=size, center=box.vector("center", 3, "m"), density=density)  # type: ignore[arg-type]
        )
    mass = r.number("mass", "kg")
    if mass < 0:
        raise r.error("mass", f"expected a mass >= 0 [kg], got {mass}")
    com = r.vector("com", 3, "m", default=(0.0, 0.0, 0.0))
    # Six numbers (Ixx, Iyy, Izz, Ixy, Ixz, Iyz), the common URDF-like order.
    ixx, iyy, izz, ixy, ixz, iyz = r.vector("inertia", 6, "kg·m²", default=(0.0,) * 6)
    inertia = ((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz))
    return Inertial(mass=mass, com=com, inertia=inertia)  # type: ignore[arg-type]


def _parse_step(r: _Reader) -> ElementaryStep:
    r.check_keys(["op", "joint", "value"])
    op = r.string("op", ["Rx", "Ry", "Rz", "Tx", "Ty", "Tz"])
    if r.has("joint") == r.has("value"):
        raise r.error("op", "expected exactly one of joint (a joint number) or value (a constant)")
    if r.has("joint"):
        joint = r.table["joint"]
        if isinstance(joint, bool) or not isinstance(joint, int):
            raise r.error("joint", f"expected a joint number (integer), got {_show(joint)}")
        return ElementaryStep(op=op, joint=joint)  # type: ignore[arg-type]
    rotation = op.startswith("R")
    value = r.number("value", "deg" if rotation else "m")
    return ElementaryStep(op=op, value=math.radians(value) if rotation else value)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------
# Python builder


class RobotBuilder:
    """Make a ``RobotModel`` in code. Angles in radians, SI units throughout.

    Example:
        >>> arm = (RobotBuilder("arm2")
        ...        .revolute(a=0.5, alpha=0.0, d=0.0, link=Inertial(1.0, (-0.25, 0, 0)))
        ...        .revolute(a=0.4, alpha=0.0, d=0.0)
        ...        .build())
    """

    def __init__(self, name: str, *, gravity: Vec3 = (0.0, 0.0, -9.81), convention: DHConvention = "standard") -> None:
        self._name = name
        self._gravity = gravity
        self._convention = convention
        self._joints: list[Joint] = []
        self._base = Pose()
        self._tool = Pose()

    def revolute(self, *, a: float, alpha: float, d: float, offset: float = 0.0,
                 limits: Limits | None = None, link: Inertial | Box | None = None,
                 drive: Drive | None = None, name: str | None = None) -> RobotBuilder:
        return self._add("revolute", a, alpha, d, offset, 0.0, limits, link, drive, name)

    def prismatic(self, *, a: float, alpha: float, d: float = 0.0, offset: float = 0.0, theta: float = 0.0,
                  limits: Limits | None = None, link: Inertial | Box | None = None,
                  drive: Drive | None = None, name: str | None = None) -> RobotBuilder:
        return self._add("prismatic", a, alpha, d, offset, theta, limits, link, drive, name)

    def base(self, xyz: Vec3 = (0.0, 0.0, 0.0), rpy: Vec3 = (0.0, 0.0, 0.0)) -> RobotBuilder:
        self._base = Pose(tuple(map(float, xyz)), tuple(map(float, rpy)))  # type: ignore[arg-type]
        return self

    def tool(self, xyz: Vec3 = (0.0, 0.0, 0.0), rpy: Vec3 = (0.0, 0.0, 0.0)) -> RobotBuilder:
        self._tool = Pose(tuple(map(float, xyz)), tuple(map(float, rpy)))  # type: ignore[arg-type]
        return self

    def _add(self, jtype: JointType, a: float, alpha: float, d: float, offset: float, theta: float,
             limits: Limits | None, link: Inertial | Box | None, drive: Drive | None,
             name: str | None) -> RobotBuilder:
        if isinstance(link, Box):
            link = Inertial.from_box(link)
        where = f"joints[{len(self._joints)}]"
        for key, value in (("a", a), ("alpha", alpha), ("d", d), ("offset", offset), ("theta", theta)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ModelError(f"{self._name}: {where}.{key}: expected a finite number, got {value!r}")
        self._joints.append(Joint(
            name=name or f"q{len(self._joints) + 1}", type=jtype, a=float(a), alpha=float(alpha),
            d=float(d), offset=float(offset), theta=float(theta),
            limits=limits or Limits(), link=link or Inertial(), drive=drive or Drive(),
        ))
        return self

    def build(self) -> RobotModel:
        model = RobotModel(name=self._name, joints=tuple(self._joints), gravity=tuple(map(float, self._gravity)),  # type: ignore[arg-type]
                           convention=self._convention, base=self._base, tool=self._tool)
        return validate(model, self._name)
