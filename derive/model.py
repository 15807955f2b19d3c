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

import dataclasses
import hashlib
import json
import math
import numbers
import reprlib
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal, NoReturn

import numpy as np
from armgen.runtime.core import tomlfile
from armgen.runtime.core.tomlfile import InputError, Table, number_problem
from armgen.runtime.core.tomlfile import show as _show

JointType = Literal["revolute", "prismatic"]
DHConvention = Literal["standard", "modified"]
ElementaryOp = Literal["Rx", "Ry", "Rz", "Tx", "Ty", "Tz"]

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

NAME_CHARS = set("abcdefghijklmnopqrstuvwxyz0123456789_")
JOINT_NAME_CHARS = NAME_CHARS | set("ABCDEFGHIJKLMNOPQRSTUVWXYZ")

# Names become file names (``<name>_ik_analytic.h``) and C identifiers: 64 characters keep every file name far
# below the 255 bytes a file system allows and are more than any real robot or joint name needs.
MAX_NAME = 64
# Free text, kept in the manifest and (escaped by emit) in a header comment: a paragraph, not a file.
MAX_DESCRIPTION = 1000
# Serial arms, snakes and hyper-redundant chains included, have far fewer joints; derivation time grows
# steeply with n (minutes at 30), so more is a mistake or an attack, not a robot.
MAX_JOINTS = 100
# An elementary sequence restates the chain: a few steps per joint plus the constant ones.
MAX_STEPS = 10 * MAX_JOINTS
# A model file is a few kB; a 100-joint one is ~40 kB. Anything this large is not a model (the one reader's limit).
MAX_FILE_BYTES = tomlfile.MAX_FILE_BYTES

# Robot names that would shadow a system header: the generated ``<name>.h`` sits in the folder the
# extension is compiled in, which is on the include path, so ``name = "math"`` made ``#include <math.h>``
# read the robot's header and the build failed. These are the C standard headers, the POSIX/glibc headers
# Python.h and numpy pull in, and the compiler's SIMD headers (``*intrin`` below); no robot needs one.
RESERVED_NAMES = frozenset("""
    assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal stdalign stdarg
    stdatomic stdbit stdbool stdckdint stddef stdint stdio stdlib stdnoreturn string tgmath threads time
    uchar wchar wctype alloca endian features pthread sched strings syslimits unistd fcntl dlfcn
    mm_malloc mm3dnow cpuid arm_neon arm_sve arm_acle omp
""".split())


class ModelError(InputError):
    """A model description is invalid: ``file: field.path: expected X, got Y`` (``tomlfile.InputError``)."""


class ModelWarning(UserWarning):
    """A model file reads, but a value looks like a slip (a DH angle in radians in a file in degrees)."""


_DEG = math.pi / 180.0  # the factor math.radians uses: bounds in deg and rad then agree exactly


# A kind of number in a model: its unit in a model file, the magnitude admitted there (|value| <= bound), and
# ``scale`` to SI (``si_unit``), which is what a ``RobotModel`` holds: the one reader's field declaration.
Quantity = tomlfile.Number


# Sane ranges. They admit any real arm, from micro-manipulators to cranes (booms ~100 m, a few hundred tonnes),
# and keep every derived product finite in float64: with at most MAX_JOINTS joints a reach is <= 100 * 5 km
# (a, d, offset, stroke and COM of 1 km each), so a mass-matrix entry (sum of m r^2 + I + N^2 J_rotor) stays
# below ~1e21 and a gravity torque below ~1e18; even their squares (a solve, a norm) are far from float64's
# 1.8e308. A value beyond these ranges is a typo (mm for m) or an attack, not a robot.
LENGTH = Quantity("m", 1e3)  # lengths, offsets, positions, COMs, box sizes: 1 km
# DH angles, offsets, rpy, revolute limits: 100 turns (multi-turn axes)
ANGLE = Quantity("deg", 36000.0, si_unit="rad", scale=_DEG)
ANGULAR_SPEED = Quantity("deg/s", 1e6, si_unit="rad/s", scale=_DEG)  # ~170,000 rpm: above any spindle
ANGLE_RAD = Quantity("rad", 36000.0 * _DEG)  # the same bounds for a file with angle_unit = "rad"
ANGULAR_SPEED_RAD = Quantity("rad/s", 1e6 * _DEG)
LINEAR_SPEED = Quantity("m/s", 1e3)  # linear motors do ~10 m/s
MASS = Quantity("kg", 1e7)  # 10,000 t per link
INERTIA = Quantity("kg·m²", 1e13)  # a 1e7 kg, 1 km box has ~1e12
DENSITY = Quantity("kg/m³", 1e5)  # osmium, the densest element, is 22,590
ACCELERATION = Quantity("m/s²", 1e3)  # gravity: ~100 g
UNIT_AXIS = Quantity("1", 1e3)  # axis components, normalised by the readers (|axis| = 1)
AXIS_TOL = 1e-9  # |axis| within this of 1: a reader normalises it, so anything else is a caller's slip
ROTOR_INERTIA = Quantity("kg·m²", 1e3)  # motor rotors are < 10 kg·m²
GEAR_RATIO = Quantity("motor turns per joint turn", 1e5)  # multi-stage and worm reductions reach ~1e4
TORQUE = Quantity("N·m", 1e10)  # efforts and friction; the largest cranes' load moments are ~1e9 N·m
FORCE = Quantity("N", 1e10)
VISCOUS_ROTARY = Quantity("N·m·s/rad", 1e10)
VISCOUS_LINEAR = Quantity("N·s/m", 1e10)
# Lower bounds where the runtime divides by the value (planner: q̇ / velocity limit; motors: torque / ratio):
MIN_LIMIT = 1e-9  # velocity [rad/s or m/s] and effort [N·m or N] limits
MAX_NOTES, MAX_NOTE = 200, 300  # the notes a reader records (URDF snaps, held joints): lines of text
MIN_GEAR_RATIO = 1e-3  # no transmission is a 1000:1 overdrive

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
    (motor turns per joint turn, signed) as ``gear_ratio² · rotor_inertia`` on the
    diagonal of D(q); ``viscous`` [N·m·s/rad or N·s/m] and ``coulomb``
    [N·m or N] friction at the joint: ``coulomb`` against positive q̇,
    ``coulomb_negative`` against negative q̇ (the same when None).
    """

    rotor_inertia: float = 0.0
    gear_ratio: float = 1.0  # signed: negative when the motor turns the other way (|ratio| >= MIN_GEAR_RATIO)
    viscous: float = 0.0
    coulomb: float = 0.0  # for q̇ > 0 (and q̇ < 0 unless coulomb_negative is given)
    coulomb_negative: float | None = None  # magnitude for q̇ < 0 when it differs (None: symmetric)

    @property
    def reflected_inertia(self) -> float:
        """Armature on the joint side [kg·m² or kg]."""
        return self.gear_ratio * self.gear_ratio * self.rotor_inertia

    @property
    def asymmetric_coulomb(self) -> bool:
        """Whether the Coulomb friction against negative q̇ differs from that against positive q̇."""
        return self.coulomb_negative is not None and self.coulomb_negative != self.coulomb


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
class Joint:
    """One joint and the link it moves, placed by a DH row or by a fixed transform.

    DH row (``origin`` None), standard: ``A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)``;
    modified (Craig): ``A_i = Rx(alpha) Tx(a) Rz(theta) Tz(d)``, where ``a``,
    ``alpha`` are then the previous link's. Revolute: ``theta = q + offset``;
    prismatic: ``d = d + q + offset`` and ``theta`` fixed.

    Placed (``origin`` given, URDF's form): ``A_i = origin · M(q)``, where
    ``origin`` is the joint frame in the previous link's frame and ``M`` turns
    about (revolute) or slides along (prismatic) the unit ``axis`` of the joint
    frame by ``q + offset``; the link frame is the joint frame moved. ``a``,
    ``alpha``, ``d``, ``theta`` are then 0.

    ``flip``: the joint moves by ``-q`` (``theta = -q + offset``, as Kinova arms
    in the Robotics Toolbox). ``a``, ``d`` [m]; ``alpha`` [rad]; ``offset``
    [rad] (revolute) or [m] (prismatic).
    """

    name: str
    type: JointType
    a: float = 0.0
    alpha: float = 0.0
    d: float = 0.0
    offset: float = 0.0
    theta: float = 0.0  # prismatic only: the fixed rotation about z [rad]
    limits: Limits = field(default_factory=Limits)
    link: Inertial = field(default_factory=Inertial)
    drive: Drive = field(default_factory=Drive)
    origin: Pose | None = None  # set: placed by this transform instead of a DH row
    axis: Vec3 = (0.0, 0.0, 1.0)  # placed joints: unit axis in the joint frame
    flip: bool = False

    @property
    def placed(self) -> bool:
        """Placed by ``origin`` and ``axis`` (not a DH row)."""
        return self.origin is not None

    @property
    def sign(self) -> int:
        """-1 for a flipped joint (it moves by -q), else +1."""
        return -1 if self.flip else 1

    @property
    def unit(self) -> str:
        """Unit of this joint's coordinate."""
        return "rad" if self.type == "revolute" else "m"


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
    that it equals the DH chain. ``configurations`` are named joint vectors
    (``("home", q)``, like the Robotics Toolbox's qz/qr) [rad or m per joint],
    each within the joint limits, in file order.
    """

    name: str
    joints: tuple[Joint, ...]
    gravity: Vec3 = (0.0, 0.0, -9.81)
    convention: DHConvention = "standard"
    base: Pose = field(default_factory=Pose)
    tool: Pose = field(default_factory=Pose)
    elementary: tuple[ElementaryStep, ...] = ()
    description: str = ""
    configurations: tuple[tuple[str, tuple[float, ...]], ...] = ()
    # What a reader did to the numbers (the URDF import's snaps, held joints, merged links): one line each,
    # kept in the manifest so a generated folder says how its model differs from its source file.
    notes: tuple[str, ...] = ()

    @property
    def dof(self) -> int:
        return len(self.joints)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (SI units), for hashing and the manifest. A DH joint's dict has no
        ``origin``/``axis`` and an unflipped joint no ``flip``: models from before joints could be placed
        by a transform keep their hash."""
        data = _finite_json(asdict(self))
        for joint in data["joints"]:
            if joint["origin"] is None:
                del joint["origin"], joint["axis"]
            if not joint["flip"]:
                del joint["flip"]
            if joint["drive"]["coulomb_negative"] is None:
                del joint["drive"]["coulomb_negative"]
        if not data["notes"]:
            del data["notes"]
        return data

    def sha256(self) -> str:
        """Hash of the model's content, independent of file formatting."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def _finite_json(value: Any, key: str = "") -> Any:
    """Plain JSON data: ±inf (unset limits) as None, and every number a float except
    the integer field ``joint``, so that 400 and 400.0 (and -0.0 and 0.0) give the same hash."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and key != "joint":
        value = float(value)
    if isinstance(value, float) and value == 0.0:
        return 0.0  # -0.0 == 0.0: the same model, the same hash
    if isinstance(value, float) and math.isinf(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_json(v, k) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_json(v, key) for v in value]
    return value


# ---------------------------------------------------------------------------
# Validation shared by the file loader and the builder

_OPS = ("Rx", "Ry", "Rz", "Tx", "Ty", "Tz")


class _Checker:
    """Field checks in SI units with errors ``<source>: <path>: <what was expected>, got <value>``."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, msg: str) -> NoReturn:
        raise ModelError(self.source, path, detail=msg)

    def num(self, path: str, value: Any, quantity: Quantity, allow_inf: bool = False) -> float:
        if allow_inf and isinstance(value, float) and math.isinf(value):  # an unset limit
            return value
        problem = number_problem(value, quantity.si())
        if problem:
            raise ModelError(self.source, path, problem.expected, value, detail=problem.text)
        return float(value)

    def vec(self, path: str, value: Any, length: int, quantity: Quantity) -> tuple[float, ...]:
        if not _is_sequence(value, length):
            self.fail(path, f"expected {length} finite numbers [{quantity.si().unit}], got {_show(value)}")
        return tuple(self.num(f"{path}[{k}]", v, quantity) for k, v in enumerate(value))

    def kind(self, path: str, value: Any, cls: type) -> None:
        if not isinstance(value, cls):
            self.fail(path, f"expected a {cls.__name__}, got {_show(value)}")

    def name(self, name: Any) -> None:
        if not isinstance(name, str) or len(name) > MAX_NAME:
            self.fail("name", f"expected a C identifier of at most {MAX_NAME} characters (it names files and C "
                              f"symbols), got {_show(name)}")
        if not name or not set(name) <= NAME_CHARS or name[0].isdigit():
            self.fail("name", f"expected a C identifier in lower case (a-z, 0-9, _), got {_show_name(name)}")
        if name[0] == "_":
            self.fail("name", f"expected a name starting with a letter (C reserves leading underscores), "
                              f"got {name!r}")
        if name in RESERVED_NAMES or name.endswith("intrin"):
            self.fail("name", f"{name!r} is the name of a system header: the generated {name}.h would shadow "
                              f"<{name}.h> when the robot is compiled; choose another name")

    def joint(self, joint: Any, where: str) -> None:
        self.kind(where, joint, Joint)
        name = joint.name
        if not isinstance(name, str) or len(name) > MAX_NAME:
            self.fail(f"{where}.name", f"expected an identifier of at most {MAX_NAME} characters, got {_show(name)}")
        if not name or not set(name) <= JOINT_NAME_CHARS or name[0].isdigit():
            self.fail(f"{where}.name", f"expected an identifier (letters, digits, _), got {_show_name(name)}")
        if joint.type not in ("revolute", "prismatic"):
            self.fail(f"{where}.type", f"expected one of 'revolute', 'prismatic', got {_show(joint.type)}")
        revolute = joint.type == "revolute"
        self.num(f"{where}.a", joint.a, LENGTH)
        self.num(f"{where}.alpha", joint.alpha, ANGLE)
        self.num(f"{where}.d", joint.d, LENGTH)
        self.num(f"{where}.offset", joint.offset, ANGLE if revolute else LENGTH)
        self.num(f"{where}.theta", joint.theta, ANGLE)
        if not isinstance(joint.flip, bool):
            self.fail(f"{where}.flip", f"expected true or false, got {_show(joint.flip)}")
        if joint.origin is not None:
            self.kind(f"{where}.origin", joint.origin, Pose)
            self.vec(f"{where}.origin.xyz", joint.origin.xyz, 3, LENGTH)
            self.vec(f"{where}.origin.rpy", joint.origin.rpy, 3, ANGLE)
            axis = self.vec(f"{where}.axis", joint.axis, 3, UNIT_AXIS)
            if abs(math.hypot(*axis) - 1.0) > AXIS_TOL:
                self.fail(f"{where}.axis", f"expected a unit vector (|axis| = 1 within {AXIS_TOL:g}), got "
                                           f"{list(axis)} (|axis| = {math.hypot(*axis):.9g})")
            for key in ("a", "alpha", "d", "theta"):
                if getattr(joint, key) != 0:
                    self.fail(f"{where}.{key}", f"a joint placed by origin has no DH {key}; put it in origin, "
                                                f"got {key} = {getattr(joint, key)!r}")
        elif joint.axis != (0.0, 0.0, 1.0):
            self.fail(f"{where}.axis", f"a DH joint moves about z; axis needs origin (a placed joint), got "
                                       f"{list(joint.axis)}")
        self.limits(joint.limits, revolute, f"{where}.limits")
        self.link(joint.link, f"{where}.link")
        self.drive(joint.drive, revolute, f"{where}.drive")

    def limits(self, limits: Any, revolute: bool, where: str) -> None:
        self.kind(where, limits, Limits)
        position = limits.position
        if not _is_sequence(position, 2):
            self.fail(f"{where}.position", f"expected (lower, upper), got {_show(position)}")
        lo, hi = (self.num(f"{where}.position[{k}]", v, ANGLE if revolute else LENGTH, allow_inf=True)
                  for k, v in enumerate(position))
        if not lo < hi:
            self.fail(f"{where}.position", f"expected lower < upper, got [{lo}, {hi}]")
        velocity = self.num(f"{where}.velocity", limits.velocity, ANGULAR_SPEED if revolute else LINEAR_SPEED,
                            allow_inf=True)
        effort = self.num(f"{where}.effort", limits.effort, TORQUE if revolute else FORCE, allow_inf=True)
        if velocity <= 0 or effort <= 0:
            self.fail(where, "expected positive velocity and effort limits")
        for key, value, unit in (("velocity", velocity, "rad/s" if revolute else "m/s"),
                                 ("effort", effort, "N·m" if revolute else "N")):
            if value < MIN_LIMIT:  # the planner and the motor sizing divide by it
                self.fail(f"{where}.{key}", f"expected a limit >= {MIN_LIMIT:g} [{unit}], got {value:g}")

    def box(self, box: Any, where: str) -> None:
        self.kind(where, box, Box)
        size = self.vec(f"{where}.size", box.size, 3, LENGTH)
        if min(size) <= 0:
            self.fail(f"{where}.size", f"expected positive edge lengths [m], got {list(size)}")
        self.vec(f"{where}.center", box.center, 3, LENGTH)
        if self.num(f"{where}.density", box.density, DENSITY) <= 0:
            self.fail(f"{where}.density", f"expected a positive density [kg/m³], got {box.density}")
        # Each factor is in range, the product (the mass) need not be: 1e5 kg/m³ in a 1 km cube is 1e14 kg.
        mass = box.mass
        if number_problem(mass, MASS) is not None:
            self.fail(where, f"its mass, density × size = {mass:g} kg, is outside a sane range "
                             f"(0 or a normal number <= {MASS.bound:g} kg)")

    def link(self, link: Any, where: str) -> None:
        self.kind(where, link, Inertial)
        if link.box is not None:
            self.box(link.box, f"{where}.box")
        mass = self.num(f"{where}.mass", link.mass, MASS)
        if mass < 0:
            self.fail(f"{where}.mass", f"expected a mass >= 0 [kg], got {mass}")
        self.vec(f"{where}.com", link.com, 3, LENGTH)
        inertia = link.inertia
        if not _is_sequence(inertia, 3) or not all(_is_sequence(row, 3) for row in inertia):
            self.fail(f"{where}.inertia", f"expected a 3 x 3 tensor [kg·m²], got {_show(inertia)}")
        for r in range(3):
            for c in range(3):
                self.num(f"{where}.inertia[{r}][{c}]", inertia[r][c], INERTIA)
        _check_inertial(link, where, self.fail)

    def drive(self, drive: Any, revolute: bool, where: str) -> None:
        self.kind(where, drive, Drive)
        for key, quantity in (("rotor_inertia", ROTOR_INERTIA),
                              ("viscous", VISCOUS_ROTARY if revolute else VISCOUS_LINEAR),
                              ("coulomb", TORQUE if revolute else FORCE)):
            value = self.num(f"{where}.{key}", getattr(drive, key), quantity)
            if value < 0:
                self.fail(f"{where}.{key}", f"expected a value >= 0, got {value}")
        if drive.coulomb_negative is not None:
            value = self.num(f"{where}.coulomb_negative", drive.coulomb_negative, TORQUE if revolute else FORCE)
            if value < 0:
                self.fail(f"{where}.coulomb_negative", f"expected a magnitude >= 0, got {value}")
        ratio = self.num(f"{where}.gear_ratio", drive.gear_ratio, GEAR_RATIO)
        if abs(ratio) < MIN_GEAR_RATIO:
            self.fail(f"{where}.gear_ratio", f"expected a ratio with |ratio| >= {MIN_GEAR_RATIO:g} (negative: the "
                                             f"motor turns the other way), got {ratio}")

    def configurations(self, model: RobotModel) -> None:
        configurations = model.configurations
        if not isinstance(configurations, (tuple, list)):
            self.fail("configurations", f"expected a sequence of (name, q) pairs, got {_show(configurations)}")
        if len(configurations) > MAX_CONFIGURATIONS:
            self.fail("configurations", f"expected at most {MAX_CONFIGURATIONS} configurations, "
                                        f"got {len(configurations)}")
        seen: set[str] = set()
        for k, item in enumerate(configurations):
            if not _is_sequence(item, 2):
                self.fail(f"configurations[{k}]", f"expected a (name, q) pair, got {_show(item)}")
            name, q = item
            problem = _configuration_name_problem(name)
            if problem:
                self.fail(f"configurations[{k}]", problem)
            where = f"configurations.{name}"
            if name in seen:
                self.fail(where, "duplicate configuration name")
            seen.add(name)
            if not _is_sequence(q, model.dof):
                self.fail(where, f"expected {model.dof} joint positions [rad or m], one per joint, got {_show(q)}")
            for i, (value, joint) in enumerate(zip(q, model.joints, strict=True)):
                self.num(f"{where}[{i}]", value, ANGLE if joint.type == "revolute" else LENGTH)
                outside = _within_limits(float(value), joint, 1.0)
                if outside:
                    self.fail(f"{where}[{i}]", outside)

    def elementary(self, model: RobotModel) -> None:
        steps = model.elementary
        if not isinstance(steps, (tuple, list)):
            self.fail("elementary", f"expected a sequence of steps, got {_show(steps)}")
        if len(steps) > MAX_STEPS:
            self.fail("elementary", f"expected at most {MAX_STEPS} steps, got {len(steps)}")
        for k, step in enumerate(steps):
            where = f"elementary[{k}]"
            self.kind(where, step, ElementaryStep)
            if step.op not in _OPS:
                self.fail(f"{where}.op", f"expected one of {', '.join(repr(o) for o in _OPS)}, got {_show(step.op)}")
            if step.joint is None:
                self.num(f"{where}.value", step.value, ANGLE if step.op.startswith("R") else LENGTH)
            elif isinstance(step.joint, bool) or not isinstance(step.joint, int) or not 1 <= step.joint <= model.dof:
                self.fail(f"{where}.joint", f"expected a joint number 1..{model.dof}, got {_show(step.joint)}")
        used = sorted(s.joint for s in steps if s.joint is not None)
        if steps and used != list(range(1, model.dof + 1)):
            self.fail("elementary", f"expected each joint 1..{model.dof} exactly once, got {_show(used)}")
        for k, step in enumerate(steps):
            if step.joint is None:
                continue
            joint = model.joints[step.joint - 1]
            if step.op.startswith("R") != (joint.type == "revolute"):
                # The chain's symbols: a revolute joint's coordinate is an angle (it has sin/cos), a prismatic
                # one's a length; rotating by a length or translating by an angle is no transform of this arm.
                wanted = "Rx, Ry or Rz" if joint.type == "revolute" else "Tx, Ty or Tz"
                self.fail(f"elementary[{k}].op", f"joint {step.joint} ({joint.name}) is {joint.type}: its "
                                                 f"coordinate must be used by {wanted}, got {step.op}")


# Named poses are a handful (home, ready, park, ...); a thousand is a trajectory, not a list of names.
MAX_CONFIGURATIONS = 1000
CONFIGURATION_NAME_CHARS = JOINT_NAME_CHARS | set("-")


def _configuration_name_problem(name: Any) -> str | None:
    """Why ``name`` cannot name a configuration (a TOML bare key: letters, digits, _ and -), or None."""
    if not isinstance(name, str) or not name or len(name) > MAX_NAME or not set(name) <= CONFIGURATION_NAME_CHARS:
        return f"expected a name of at most {MAX_NAME} letters, digits, _ or -, got {_show(name)}"
    return None


def _within_limits(q: float, joint: Joint, scale: float, unit: str | None = None) -> str | None:
    """Why ``q`` (in ``unit``, ``scale`` to SI) lies outside the joint's position limits, or None."""
    lo, hi = joint.limits.position
    if lo <= q * scale <= hi:
        return None
    unit = (unit or ("deg" if scale != 1.0 else "rad")) if joint.type == "revolute" else joint.unit
    return (f"expected a position within joint {joint.name}'s limits [{lo / scale:g}, {hi / scale:g}] [{unit}], "
            f"got {q:g}")


def _is_sequence(value: Any, length: int) -> bool:
    """A tuple, list or 1-d array of ``length`` items (the builder takes numpy vectors too)."""
    if isinstance(value, np.ndarray):
        return value.ndim >= 1 and value.shape[0] == length
    return isinstance(value, (tuple, list)) and len(value) == length


def validate(model: RobotModel, source: str = "<model>") -> RobotModel:
    """Check every field of a model (type, finiteness, sane range: see the quantities above) and the physical
    consistency that per-field parsing cannot see.

    The one check that both the file loader and the builder go through, so a ``RobotModel`` that passes it has
    only finite numbers in range, whatever made it. Values are in SI units here; the file loader has already
    checked them as written (degrees), for messages that quote the file.
    """
    check = _Checker(source)
    check.kind("model", model, RobotModel)
    check.name(model.name)
    if not isinstance(model.description, str):
        check.fail("description", f"expected a string, got {_show(model.description)}")
    if len(model.description) > MAX_DESCRIPTION:
        check.fail("description", f"expected at most {MAX_DESCRIPTION} characters of text, "
                                  f"got {len(model.description)}")
    if model.convention not in ("standard", "modified"):
        check.fail("dh_convention", f"expected one of 'standard', 'modified', got {_show(model.convention)}")
    if not isinstance(model.joints, (tuple, list)) or not model.joints:
        check.fail("joints", "expected at least one joint, got none")
    if len(model.joints) > MAX_JOINTS:
        check.fail("joints", f"expected at most {MAX_JOINTS} joints, got {len(model.joints)}")
    check.vec("gravity", model.gravity, 3, ACCELERATION)
    for key, pose in (("base", model.base), ("tool", model.tool)):
        check.kind(key, pose, Pose)
        check.vec(f"{key}.xyz", pose.xyz, 3, LENGTH)
        check.vec(f"{key}.rpy", pose.rpy, 3, ANGLE)
    for i, joint in enumerate(model.joints):
        check.joint(joint, f"joints[{i}]")
    placed = [i for i, j in enumerate(model.joints) if j.placed]
    if placed and len(placed) < len(model.joints) and model.convention == "standard":
        dh = next(i for i, j in enumerate(model.joints) if not j.placed)
        check.fail(f"joints[{placed[0]}].origin", f"joints placed by origin move at the end of their transform and "
                                                  f"standard DH rows (joints[{dh}]) at the start: mix them only with "
                                                  f"dh_convention = 'modified', or place every joint by origin")
    names = [j.name for j in model.joints]
    for i, name in enumerate(names):
        if names.count(name) > 1:
            check.fail(f"joints[{i}].name", f"duplicate joint name {name!r}")
    check.elementary(model)
    check.configurations(model)
    notes = model.notes
    if not isinstance(notes, (tuple, list)) or len(notes) > MAX_NOTES or not all(
            isinstance(n, str) and len(n) <= MAX_NOTE and n.isprintable() for n in notes):
        check.fail("notes", f"expected at most {MAX_NOTES} lines of printable text of at most {MAX_NOTE} characters "
                            f"each, got {_show(notes)}")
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


def _reader(source: str, data: Mapping[str, Any]) -> Table:
    return Table(source, "", data, ModelError)


def _show_name(value: str) -> str:
    """A name or choice as repr shows it, cut short (a hostile name may be a megabyte)."""
    return repr(value) if len(value) <= 60 else repr(value[:57]) + "..."


def load_model(path: str | Path) -> RobotModel:
    """Read and validate a robot description file (TOML).

    Raises:
        ModelError: naming the file, the field path and what was expected.
    """
    data, source = tomlfile.read(path, "model", ModelError)
    return parse_model(data, source)


@dataclass(frozen=True)
class _Angles:
    """The model file's angle unit (``angle_unit``): the quantities angles and revolute speeds are read as,
    and the factor to radians."""

    unit: str
    angle: Quantity
    speed: Quantity
    scale: float


_ANGLE_UNITS = {"deg": _Angles("deg", ANGLE, ANGULAR_SPEED, _DEG),
                "rad": _Angles("rad", ANGLE_RAD, ANGULAR_SPEED_RAD, 1.0)}


def _warn_if_radians(r: Table, key: str, value: float, u: _Angles) -> None:
    """A DH angle of a degree file that is a small non-integer near a multiple of 45° in radians (1.5708,
    3.1416, 0.7854) is almost surely radians: say so (it still reads, as degrees)."""
    if u.unit != "deg" or value == int(value) or not 0 < abs(value) < 6.3:
        return
    k = round(value / (math.pi / 4))
    if k and abs(value - k * math.pi / 4) < 5e-3:
        warnings.warn(f"{r.source}: {r.where(key)}: {value:g} deg looks like radians ({k}π/4 rad = {k * 45} deg); "
                      f"write {k * 45} (degrees) or set angle_unit = \"rad\" at the top of the file", ModelWarning,
                      stacklevel=6)


def parse_model(data: Mapping[str, Any], source: str = "<model>") -> RobotModel:
    """Build a model from already-parsed TOML data (see ``load_model``)."""
    if not isinstance(data, Mapping):
        raise ModelError(source, detail=f"expected a table of model fields, got {_show(data)}")
    top = _reader(source, data)
    top.check_keys(["name", "description", "angle_unit", "gravity", "dh_convention", "base", "tool", "joints",
                    "elementary", "configurations", "notes"])
    name = top.string("name")
    u = _ANGLE_UNITS[top.string("angle_unit", list(_ANGLE_UNITS), default="deg")]
    convention = top.string("dh_convention", ["standard", "modified"], default="standard")
    gravity = top.vector("gravity", 3, ACCELERATION, default=(0.0, 0.0, -9.81))
    joint_tables = top.tables("joints", MAX_JOINTS, required=True)
    joints = tuple(_parse_joint(j, i, u) for i, j in enumerate(joint_tables))
    steps = tuple(_parse_step(s, u) for s in top.tables("elementary", MAX_STEPS))
    model = RobotModel(
        name=name,
        description=top.string("description", default="", max_length=MAX_DESCRIPTION),
        joints=joints,
        gravity=gravity,  # type: ignore[arg-type]
        convention=convention,  # type: ignore[arg-type]
        base=_parse_pose(top.sub("base"), u),
        tool=_parse_pose(top.sub("tool"), u),
        elementary=steps,
        configurations=_parse_configurations(top.sub("configurations"), joints, u),
        notes=_parse_notes(top),
    )
    return validate(model, source)


def _parse_notes(top: Table) -> tuple[str, ...]:
    """``notes = ["...", ...]``: what made the file did to its source's numbers (the URDF import writes them)."""
    raw = top.table.get("notes", [])
    if not isinstance(raw, list) or len(raw) > MAX_NOTES or not all(
            isinstance(n, str) and len(n) <= MAX_NOTE and n.isprintable() for n in raw):
        raise top.error("notes", f"expected an array of at most {MAX_NOTES} strings of printable text, at most "
                                 f"{MAX_NOTE} characters each, got {_show(raw)}")
    return tuple(raw)


def _parse_configurations(r: Table | None, joints: tuple[Joint, ...], u: _Angles
                          ) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """``[configurations]``: name = [q1, ...] in the file's units (angle_unit for revolute joints, m for prismatic),
    checked against the joint limits as written; returned in SI units."""
    if r is None:
        return ()
    if len(r.table) > MAX_CONFIGURATIONS:
        raise r.error("", f"expected at most {MAX_CONFIGURATIONS} configurations, got {len(r.table)}")
    out = []
    for name, value in r.table.items():
        problem = _configuration_name_problem(name)
        if problem:
            raise r.error(tomlfile.key_text(name), problem)
        if not isinstance(value, list) or len(value) != len(joints):
            raise r.error(name, f"expected an array of {len(joints)} joint positions (deg for revolute joints, m "
                                f"for prismatic), one per joint, got {_show(value)}")
        q = []
        for i, (v, joint) in enumerate(zip(value, joints, strict=True)):
            revolute = joint.type == "revolute"
            x = r.check_number(f"{name}[{i}]", v, u.angle if revolute else LENGTH)
            outside = _within_limits(x, joint, u.scale if revolute else 1.0, u.unit)
            if outside:
                raise r.error(f"{name}[{i}]", outside)
            q.append(x * u.scale if revolute else x)
        out.append((name, tuple(q)))
    return tuple(out)


def _parse_pose(r: Table | None, u: _Angles) -> Pose:
    if r is None:
        return Pose()
    r.check_keys(["xyz", "rpy"])
    xyz = r.vector("xyz", 3, LENGTH, default=(0.0, 0.0, 0.0))
    rpy = r.vector("rpy", 3, u.angle, default=(0.0, 0.0, 0.0))
    return Pose(xyz=xyz, rpy=tuple(v * u.scale for v in rpy))  # type: ignore[arg-type]


def _parse_joint(r: Table, index: int, u: _Angles) -> Joint:
    r.check_keys(["name", "type", "a", "alpha", "d", "offset", "theta", "origin", "axis", "flip", "limits", "link",
                  "drive"])
    jtype = r.string("type", ["revolute", "prismatic"])
    revolute = jtype == "revolute"
    if revolute and r.has("theta"):
        raise r.error("theta", "only prismatic joints have a fixed theta; a revolute joint uses offset")
    offset = r.number("offset", u.angle if revolute else LENGTH, default=0.0)
    limits = _parse_limits(r.sub("limits"), revolute, u)
    link_reader = r.sub("link")
    flip = r.table.get("flip", False)
    if not isinstance(flip, bool):
        raise r.error("flip", f"expected true or false (the joint moves by -q), got {_show(flip)}")
    common = {
        "name": r.string("name", default=f"q{index + 1}"),
        "type": jtype,
        "offset": offset * u.scale if revolute else offset,
        "limits": limits,
        "link": _parse_link(link_reader) if link_reader else Inertial(),
        "drive": _parse_drive(r.sub("drive"), revolute),
        "flip": flip,
    }
    if r.has("origin"):  # placed by a fixed transform (URDF's form), not a DH row
        for key in ("a", "alpha", "d", "theta"):
            if r.has(key):
                raise r.error(key, f"a joint placed by origin has no DH {key}: give origin (and axis) or the DH "
                                   f"row a, alpha, d, not both")
        axis = r.vector("axis", 3, UNIT_AXIS, default=(0.0, 0.0, 1.0))
        norm = math.hypot(*axis)
        if norm < 1e-6:
            raise r.error("axis", f"expected a direction (a nonzero vector, normalised on reading), got {list(axis)}")
        # Divide only when not already unit: v / 1.0 is exact, but v / 0.9999999999999999 moves a written unit
        # axis by an ulp, and a model would not read back as it was written.
        return Joint(**common, origin=_parse_pose(r.sub("origin"), u),  # type: ignore[arg-type]
                     axis=tuple(axis if norm == 1.0 else (v / norm for v in axis)))  # type: ignore[arg-type]
    if r.has("axis"):
        raise r.error("axis", "a DH joint moves about z: axis needs origin (a joint placed by a fixed transform)")
    alpha, theta = r.number("alpha", u.angle), r.number("theta", u.angle, default=0.0)
    for key, value in (("alpha", alpha), ("theta", theta), ("offset", offset if revolute else 0.0)):
        _warn_if_radians(r, key, value, u)
    return Joint(
        **common,  # type: ignore[arg-type]
        a=r.number("a", LENGTH),
        alpha=alpha * u.scale,
        d=r.number("d", LENGTH, default=None if revolute else 0.0),  # prismatic: q adds to d
        theta=theta * u.scale,
    )


def _parse_drive(r: Table | None, revolute: bool) -> Drive:
    if r is None:
        return Drive()
    r.check_keys(["rotor_inertia", "gear_ratio", "viscous", "coulomb"])
    friction = TORQUE if revolute else FORCE
    coulomb, coulomb_negative = 0.0, None
    if r.has("coulomb") and isinstance(r.table["coulomb"], Mapping):  # asymmetric: { positive, negative }
        c = r.sub("coulomb")
        assert c is not None
        c.check_keys(["positive", "negative"])
        coulomb, coulomb_negative = c.number("positive", friction), c.number("negative", friction)
        for key, value in (("positive", coulomb), ("negative", coulomb_negative)):
            if value < 0:
                raise c.error(key, f"expected a magnitude >= 0 (the friction opposes the motion either way), "
                                   f"got {value}")
    elif r.has("coulomb"):
        coulomb = r.number("coulomb", friction)
    drive = Drive(
        rotor_inertia=r.number("rotor_inertia", ROTOR_INERTIA, default=0.0),
        gear_ratio=r.number("gear_ratio", GEAR_RATIO, default=1.0),
        viscous=r.number("viscous", VISCOUS_ROTARY if revolute else VISCOUS_LINEAR, default=0.0),
        coulomb=coulomb, coulomb_negative=coulomb_negative,
    )
    for key in ("rotor_inertia", "viscous", "coulomb"):
        if getattr(drive, key) < 0:
            raise r.error(key, f"expected a value >= 0, got {getattr(drive, key)}")
    if abs(drive.gear_ratio) < MIN_GEAR_RATIO:
        raise r.error("gear_ratio", f"expected a ratio with |ratio| >= {MIN_GEAR_RATIO:g} (negative: the motor "
                                    f"turns the other way), got {drive.gear_ratio}")
    return drive


def _parse_limits(r: Table | None, revolute: bool, u: _Angles) -> Limits:
    if r is None:
        return Limits()
    r.check_keys(["position", "velocity", "effort"])
    scale = u.scale if revolute else 1.0
    lo, hi = r.vector("position", 2, u.angle if revolute else LENGTH, default=(-math.inf, math.inf))
    if not lo < hi:
        unit = u.unit if revolute else "m"
        raise r.error("position", f"expected lower < upper [{unit}], got [{lo:g}, {hi:g}]")
    return Limits(
        position=(lo * scale, hi * scale),
        velocity=r.number("velocity", u.speed if revolute else LINEAR_SPEED, default=math.inf) * scale,
        effort=r.number("effort", TORQUE if revolute else FORCE, default=math.inf),
    )


def _parse_link(r: Table) -> Inertial:
    r.check_keys(["box", "mass", "com", "inertia"])
    box = r.sub("box")
    if box is not None:
        for key in ("mass", "com", "inertia"):
            if r.has(key):
                raise r.error(key, "give either box or mass/com/inertia, not both")
        box.check_keys(["size", "center", "density"])
        size = box.vector("size", 3, LENGTH)
        if min(size) <= 0:
            raise box.error("size", f"expected positive edge lengths [m], got {list(size)}")
        density = box.number("density", DENSITY)
        if density <= 0:
            raise box.error("density", f"expected a positive density [kg/m³], got {density}")
        return Inertial.from_box(
            Box(size=size, center=box.vector("center", 3, LENGTH), density=density)  # type: ignore[arg-type]
        )
    mass = r.number("mass", MASS)
    if mass < 0:
        raise r.error("mass", f"expected a mass >= 0 [kg], got {mass}")
    com = r.vector("com", 3, LENGTH, default=(0.0, 0.0, 0.0))
    # By name: a positional 6-vector has three orders in use (armgen's old (Ixx, Iyy, Izz, Ixy, Ixz, Iyz), URDF's
    # ixx ixy ixz iyy iyz izz, the Robotics Toolbox's (Ixx, Iyy, Izz, Ixy, Iyz, Ixz)), and a swap is silent.
    if r.has("inertia") and not isinstance(r.table["inertia"], Mapping):
        raise r.error("inertia", f"expected the tensor's entries by name, inertia = {{ ixx = ..., iyy = ..., "
                                 f"izz = ..., ixy = ..., ixz = ..., iyz = ... }} [kg·m², about the COM, link-frame "
                                 f"axes, ixy = -∫xy dm as in URDF; unnamed ones are 0], got "
                                 f"{_show(r.table['inertia'])}: positional orders differ between tools")
    inertia_r = r.sub("inertia")
    names = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
    if inertia_r is not None:
        inertia_r.check_keys(list(names))
    ixx, iyy, izz, ixy, ixz, iyz = (inertia_r.number(k, INERTIA, default=0.0) if inertia_r else 0.0 for k in names)
    inertia = ((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz))
    return Inertial(mass=mass, com=com, inertia=inertia)  # type: ignore[arg-type]


def _parse_step(r: Table, u: _Angles) -> ElementaryStep:
    r.check_keys(["op", "joint", "value"])
    op = r.string("op", list(_OPS))
    if r.has("joint") == r.has("value"):
        raise r.error("op", "expected exactly one of joint (a joint number) or value (a constant)")
    if r.has("joint"):
        joint = r.table["joint"]
        if isinstance(joint, bool) or not isinstance(joint, int):
            raise r.error("joint", f"expected a joint number (integer), got {_show(joint)}")
        return ElementaryStep(op=op, joint=joint)  # type: ignore[arg-type]
    rotation = op.startswith("R")
    value = r.number("value", u.angle if rotation else LENGTH)
    return ElementaryStep(op=op, value=value * u.scale if rotation else value)  # type: ignore[arg-type]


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
        # Messages start with the robot's name; a hostile one (not text, empty, a megabyte, with a colon or
        # control characters) is shown quoted and cut short, so that the message still parses.
        plain = isinstance(name, str) and 0 < len(name) <= MAX_NAME and name.isprintable() and ":" not in name
        self._source = name if plain else _show(name)
        self._gravity = gravity
        self._convention = convention
        self._joints: list[Joint] = []
        self._base = Pose()
        self._tool = Pose()
        self._configurations: list[tuple[str, tuple[float, ...]]] = []

    def revolute(self, *, a: float, alpha: float, d: float, offset: float = 0.0,
                 limits: Limits | None = None, link: Inertial | Box | None = None,
                 drive: Drive | None = None, name: str | None = None) -> RobotBuilder:
        return self._add("revolute", a, alpha, d, offset, 0.0, limits, link, drive, name)

    def prismatic(self, *, a: float, alpha: float, d: float = 0.0, offset: float = 0.0, theta: float = 0.0,
                  limits: Limits | None = None, link: Inertial | Box | None = None,
                  drive: Drive | None = None, name: str | None = None) -> RobotBuilder:
        return self._add("prismatic", a, alpha, d, offset, theta, limits, link, drive, name)

    def placed(self, jtype: JointType, *, xyz: Vec3 = (0.0, 0.0, 0.0), rpy: Vec3 = (0.0, 0.0, 0.0),
               axis: Vec3 = (0.0, 0.0, 1.0), offset: float = 0.0, flip: bool = False, limits: Limits | None = None,
               link: Inertial | Box | None = None, drive: Drive | None = None, name: str | None = None
               ) -> RobotBuilder:
        """A joint placed by a fixed transform (URDF's form): the joint frame at ``xyz`` [m], turned by
        ``rpy`` [rad] in the previous link's frame, moving about or along ``axis`` (normalised here)."""
        self._add(jtype, 0.0, 0.0, 0.0, offset, 0.0, limits, link, drive, name)
        where = f"joints[{len(self._joints) - 1}]"
        axis = _as_floats(axis)
        if not _is_sequence(axis, 3) or not all(_is_finite_number(v) for v in axis) or math.hypot(*axis) < 1e-6:
            raise ModelError(self._source, f"{where}.axis", "a nonzero direction (3 finite numbers)", axis,
                             detail=f"expected a nonzero direction (3 finite numbers), got {_show_repr(axis)}")
        norm = math.hypot(*axis)
        self._joints[-1] = dataclasses.replace(
            self._joints[-1], origin=Pose(_as_floats(xyz), _as_floats(rpy)),
            axis=tuple(float(v) if norm == 1.0 else float(v) / norm for v in axis), flip=flip)  # type: ignore[arg-type]
        return self

    def base(self, xyz: Vec3 = (0.0, 0.0, 0.0), rpy: Vec3 = (0.0, 0.0, 0.0)) -> RobotBuilder:
        self._base = Pose(_as_floats(xyz), _as_floats(rpy))
        return self

    def tool(self, xyz: Vec3 = (0.0, 0.0, 0.0), rpy: Vec3 = (0.0, 0.0, 0.0)) -> RobotBuilder:
        self._tool = Pose(_as_floats(xyz), _as_floats(rpy))
        return self

    def _add(self, jtype: JointType, a: float, alpha: float, d: float, offset: float, theta: float,
             limits: Limits | None, link: Inertial | Box | None, drive: Drive | None,
             name: str | None) -> RobotBuilder:
        where = f"joints[{len(self._joints)}]"
        if isinstance(link, Box):
            _Checker(self._source).box(link, f"{where}.link.box")  # before its mass is computed from it
            link = Inertial.from_box(link)
        for key, value in (("a", a), ("alpha", alpha), ("d", d), ("offset", offset), ("theta", theta)):
            if not _is_finite_number(value):
                raise ModelError(self._source, f"{where}.{key}", "a finite number", value,
                                 detail=f"expected a finite number, got {_show_repr(value)}")
        self._joints.append(Joint(
            name=name or f"q{len(self._joints) + 1}", type=jtype, a=float(a), alpha=float(alpha),
            d=float(d), offset=float(offset), theta=float(theta),
            limits=limits or Limits(), link=link or Inertial(), drive=drive or Drive(),
        ))
        return self

    def configuration(self, name: str, q: Sequence[float]) -> RobotBuilder:
        """A named joint vector (``"home"``, ``"ready"``) [rad or m per joint]; ``build`` checks it against the
        joints added by then (length, finiteness, limits)."""
        self._configurations.append((name, _as_floats(q)))
        return self

    def build(self) -> RobotModel:
        model = RobotModel(name=self._name, joints=tuple(self._joints), gravity=_as_floats(self._gravity),
                           convention=self._convention, base=self._base, tool=self._tool,
                           configurations=tuple(self._configurations))
        return validate(model, self._source)


def _is_finite_number(value: Any) -> bool:
    """A real number (not a bool) that is a finite float64 (an integer beyond 1.8e308 is not)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _as_floats(value: Any) -> Any:
    """A numeric sequence as a tuple of floats; anything else unchanged, for ``validate`` to report."""
    if not isinstance(value, (tuple, list, np.ndarray)):
        return value
    items = tuple(value)
    if any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in items):
        return items
    try:
        return tuple(float(v) for v in items)
    except OverflowError:  # an integer beyond float64: validate() names it
        return items


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlevel = 3


def _show_repr(value: Any) -> str:
    """repr of a Python argument, cut short (``_show`` writes TOML's spelling: true, "text")."""
    try:
        text = _REPR.repr(value)
    except (ValueError, RecursionError):
        text = f"a {type(value).__name__}"
    return text if len(text) < 60 else text[:57] + "..."


# ---------------------------------------------------------------------------
# A DH table written as placed joints

_CLEAN = 1e-14  # |xyz| [m] and |rpy| [rad] below this after a product of fixed transforms are rounding: 0


def _pose_of(matrix: np.ndarray) -> Pose:
    """The ``Pose`` of a 4×4 rigid transform, with rounding residue (|v| < 1e-14) set to exact 0."""
    from armgen.runtime.core.spatial import rpy_from_matrix

    def clean(values: Any) -> tuple[float, float, float]:
        return tuple(0.0 if abs(v) < _CLEAN else float(v) for v in values)  # type: ignore[return-value]

    return Pose(xyz=clean(matrix[:3, 3]), rpy=clean(rpy_from_matrix(matrix)))


def as_placed(model: RobotModel) -> RobotModel:
    """The same arm with every joint placed by ``origin`` and ``axis`` (URDF's form): identical link poses
    up to rounding, link frames moved to the joint frames (inertias carried along), the last row's fixed
    part folded into the tool. A model already placed is returned as it is.

    A DH row is ``pre · M(q) · post``: standard, revolute ``Rz(q) · Tz(d) Tx(a) Rx(α)``, prismatic
    ``Rz(θ) Tz(d) · Tz(q) · Tx(a) Rx(α)``; modified ``Rx(α) Tx(a) Tz(d) · Rz(q)`` or
    ``Rx(α) Tx(a) Rz(θ) Tz(d) · Tz(q)``. Placed joint i's origin is ``post_{i-1} · pre_i``.
    """
    from armgen.runtime.core.spatial import pose as pose_4x4

    if all(j.placed for j in model.joints):
        return model

    def rx(a: float) -> np.ndarray:
        return pose_4x4((0, 0, 0), (a, 0, 0))

    def rz(a: float) -> np.ndarray:
        return pose_4x4((0, 0, 0), (0, 0, a))

    def tr(x: float = 0.0, z: float = 0.0) -> np.ndarray:
        return pose_4x4((x, 0, z), (0, 0, 0))

    joints, post_prev = [], np.eye(4)
    for joint in model.joints:
        revolute = joint.type == "revolute"
        if joint.placed:  # a modified-DH chain may hold placed joints already
            pre, post = pose_4x4(joint.origin.xyz, joint.origin.rpy), np.eye(4)  # type: ignore[union-attr]
            axis = joint.axis
        elif model.convention == "standard":
            pre = np.eye(4) if revolute else rz(joint.theta) @ tr(z=joint.d)
            post = (tr(z=joint.d) if revolute else np.eye(4)) @ tr(x=joint.a) @ rx(joint.alpha)
            axis = (0.0, 0.0, 1.0)
        else:
            pre = rx(joint.alpha) @ tr(x=joint.a) @ (tr(z=joint.d) if revolute else rz(joint.theta) @ tr(z=joint.d))
            post = np.eye(4)
            axis = (0.0, 0.0, 1.0)
        link = joint.link
        if link.mass or any(any(row) for row in link.inertia):
            rot = post[:3, :3]
            com = post[:3, :3] @ np.array(link.com) + post[:3, 3]
            inertia = rot @ np.array(link.inertia) @ rot.T
            link = Inertial(mass=link.mass,
                            com=tuple(0.0 if abs(v) < _CLEAN else float(v) for v in com),  # type: ignore[arg-type]
                            inertia=tuple(tuple(0.0 if abs(v) < _CLEAN * max(1.0, float(np.abs(inertia).max()))
                                                else float(v) for v in row) for row in (inertia + inertia.T) / 2),
                            box=None)  # type: ignore[arg-type]
        joints.append(dataclasses.replace(joint, a=0.0, alpha=0.0, d=0.0, theta=0.0, link=link,
                                          origin=_pose_of(post_prev @ pre), axis=axis))
        post_prev = post
    tool = _pose_of(post_prev @ pose_4x4(model.tool.xyz, model.tool.rpy))
    return validate(dataclasses.replace(model, joints=tuple(joints), tool=tool, elementary=()), model.name)
