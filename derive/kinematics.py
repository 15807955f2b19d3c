"""Symbolic kinematics of a DH chain: link frames, tool pose, geometric Jacobian.

Expressions are SymEngine (SymPy's C++ core: the same algebra, 50-100x
faster for this work) polynomials in the symbols ``s_i = sin(q_i)``,
``c_i = cos(q_i)`` of revolute joints and ``q_i`` of prismatic ones. Keeping
sin and cos as symbols makes each one computed once in the generated code,
keeps derivatives polynomial (``d s_i / d q_i = c_i``, see ``Chain.diff``) and
turns constant offsets into exact angle-sum identities. Constants that are
exactly 0 or ±1 (α, offsets and base/tool angles that are multiples of 90°,
zero lengths) enter as exact integers, so the products fold them away before
any code is emitted; other constants enter as binary-exact doubles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import symengine as se

from .model import ElementaryStep, Joint, Pose, RobotModel

Expr = se.Basic
Matrix = se.DenseMatrix


def constant(value: float) -> Expr:
    """A model number as an exact integer when integral, else a double."""
    if value == int(value):
        return se.Integer(int(value))
    return se.RealDouble(value)


def trig(angle: float) -> tuple[Expr, Expr]:
    """(cos, sin) of a constant angle [rad], exact at multiples of 90°."""
    quarter = angle / (math.pi / 2)
    k = round(quarter)
    if abs(quarter - k) < 1e-12:
        one, zero = se.Integer(1), se.Integer(0)
        return [(one, zero), (zero, one), (-one, zero), (zero, -one)][k % 4]
    return se.RealDouble(math.cos(angle)), se.RealDouble(math.sin(angle))


def rot_x(c: Expr, s: Expr) -> Matrix:
    return Matrix([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def rot_y(c: Expr, s: Expr) -> Matrix:
    return Matrix([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]])


def rot_z(c: Expr, s: Expr) -> Matrix:
    return Matrix([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])


def trans(x: Expr | float = 0, y: Expr | float = 0, z: Expr | float = 0) -> Matrix:
    def as_expr(v: Expr | float) -> Expr:
        return constant(v) if isinstance(v, (int, float)) else v

    return Matrix([[1, 0, 0, as_expr(x)], [0, 1, 0, as_expr(y)], [0, 0, 1, as_expr(z)], [0, 0, 0, 1]])


def pose_matrix(pose: Pose) -> Matrix:
    """4×4 transform of a ``Pose``: ``T(xyz) Rz(yaw) Ry(pitch) Rx(roll)``."""
    roll, pitch, yaw = pose.rpy
    return trans(*pose.xyz) * rot_z(*trig(yaw)) * rot_y(*trig(pitch)) * rot_x(*trig(roll))


def _sub(m: Matrix, rows: range, cols: range) -> Matrix:
    return Matrix([[m[r, c] for c in cols] for r in rows])


def rotation(m: Matrix) -> Matrix:
    """Upper-left 3×3 block of a homogeneous transform."""
    return _sub(m, range(3), range(3))


def translation(m: Matrix) -> Matrix:
    """Translation column (3×1) of a homogeneous transform."""
    return _sub(m, range(3), range(3, 4))


def cross(a: Matrix, b: Matrix) -> Matrix:
    return Matrix([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@dataclass(frozen=True)
class Parameter:
    """One entry of a parametric model's parameter vector ``p``."""

    symbol: se.Symbol
    name: str
    value: float  # the model's nominal value
    unit: str


@dataclass(frozen=True)
class TrigSymbol:
    """``symbol = func(q)``, one per revolute joint and function."""

    symbol: se.Symbol
    func: str  # "sin" | "cos"
    q: se.Symbol


class Chain:
    """The symbolic chain of one model: symbols, link transforms and frames.

    ``q[i]`` is joint i+1's coordinate; ``sin[i]``/``cos[i]`` are its trig
    symbols (None for prismatic joints). ``local[i]`` is
    ``link_i_T_link_{i+1}`` and ``frames[i]`` is ``base_T_link_i`` (index 0:
    the DH base frame, ``model.base``).

    With ``parametric``, every nonzero DH length and inertial value becomes a
    symbol of the parameter vector ``params`` instead of a folded constant
    (exact zeros, angles and base/tool poses stay folded: they set the
    structure).
    """

    def __init__(self, model: RobotModel, parametric: bool = False) -> None:
        self.model = model
        self.parametric = parametric
        self.params: list[Parameter] = []
        self._param_cache: dict[str, Expr] = {}
        n = model.dof
        self.q = [se.Symbol(f"q{i + 1}") for i in range(n)]
        self.sin: list[se.Symbol | None] = []
        self.cos: list[se.Symbol | None] = []
        self.trig: list[TrigSymbol] = []
        for joint, qi in zip(model.joints, self.q, strict=True):
            if joint.type == "revolute":
                s, c = se.Symbol(f"s{qi.name[1:]}"), se.Symbol(f"c{qi.name[1:]}")
                self.sin.append(s)
                self.cos.append(c)
                self.trig += [TrigSymbol(s, "sin", qi), TrigSymbol(c, "cos", qi)]
            else:
                self.sin.append(None)
                self.cos.append(None)
        self.local = [self._dh_transform(i) for i in range(n)]
        frames = [pose_matrix(model.base)]
        for a in self.local:
            frames.append(frames[-1] * a)
        self.frames = frames
        self.tool = pose_matrix(model.tool)

    def value(self, value: float, name: str, unit: str) -> Expr:
        """A model constant: a folded number, or in parametric mode a parameter symbol."""
        if not self.parametric or value == 0:
            return constant(value)
        if name not in self._param_cache:
            sym = se.Symbol(f"p_{name}")
            self.params.append(Parameter(sym, name, float(value), unit))
            self._param_cache[name] = sym
        return self._param_cache[name]

    def link_a(self, i: int) -> Expr:
        """The DH length a of row i [m]."""
        return self.value(self.model.joints[i].a, f"a{i + 1}", "m")

    def inertial(self, i: int) -> tuple[Expr, Matrix, Matrix]:
        """(mass [kg], centre of mass [m], inertia about it [kg·m²]) of link i, frame-i axes."""
        link = self.model.joints[i].link
        tag = f"link{i + 1}"
        mass = self.value(link.mass, f"{tag}_mass", "kg")
        com = Matrix([self.value(v, f"{tag}_com_{ax}", "m") for v, ax in zip(link.com, "xyz", strict=True)])
        axes = "xyz"
        inertia = Matrix([[self.value(link.inertia[r][c], f"{tag}_I{axes[min(r, c)]}{axes[max(r, c)]}", "kg·m²")
                           for c in range(3)] for r in range(3)])
        return mass, com, inertia

    def theta_trig(self, i: int) -> tuple[Expr, Expr]:
        """(cos θ, sin θ) of row i as polynomials in the trig symbols (a placed joint: of its angle
        about its axis); θ = ±q + offset, − for a flipped joint."""
        joint = self.model.joints[i]
        if joint.type == "prismatic":
            return trig(joint.theta)
        co, so = trig(joint.offset)
        c, s = self.cos[i], self.sin[i] * joint.sign  # sin(−q) = −sin q
        return c * co - s * so, s * co + c * so  # cos(±q + o), sin(±q + o)

    def dh_d(self, i: int) -> Expr:
        """The z offset d of row i [m] (includes ±q for prismatic joints; a placed joint: its travel)."""
        joint = self.model.joints[i]
        d = self.value(joint.d, f"d{i + 1}", "m")
        if joint.type == "prismatic":
            d = d + joint.sign * self.q[i] + constant(joint.offset)
        return d

    def origin(self, i: int) -> Matrix:
        """``link_{i}_T_joint_{i+1}`` of a placed joint: its fixed ``origin`` (lengths as model values)."""
        pose = self.model.joints[i].origin
        assert pose is not None
        roll, pitch, yaw = pose.rpy
        xyz = [self.value(v, f"origin{i + 1}_{ax}", "m") for v, ax in zip(pose.xyz, "xyz", strict=True)]
        return trans(*xyz) * rot_z(*trig(yaw)) * rot_y(*trig(pitch)) * rot_x(*trig(roll))

    def axis(self, i: int) -> Matrix:
        """The unit axis of a placed joint in its joint frame (exact 0 and ±1 where the numbers are)."""
        return Matrix([constant(v) for v in self.model.joints[i].axis])

    def _motion(self, i: int) -> Matrix:
        """The placed joint's motion: turn about / slide along its axis by ±q + offset."""
        k = self.axis(i)
        if self.model.joints[i].type == "prismatic":
            d = self.dh_d(i)
            return trans(k[0] * d, k[1] * d, k[2] * d)
        c, s = self.theta_trig(i)
        # Rodrigues, R = c I + s [k]x + (1 - c) k kᵀ: for k = ±x, ±y, ±z the zero terms fold away exactly.
        skew = Matrix([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        r = se.eye(3) * c + skew * s + (k * k.T) * (1 - c)
        return Matrix([[r[0, 0], r[0, 1], r[0, 2], 0], [r[1, 0], r[1, 1], r[1, 2], 0],
                       [r[2, 0], r[2, 1], r[2, 2], 0], [0, 0, 0, 1]])

    def _dh_transform(self, i: int) -> Matrix:
        joint: Joint = self.model.joints[i]
        if joint.placed:
            return self.origin(i) * self._motion(i)
        ct, st = self.theta_trig(i)
        ca, sa = trig(joint.alpha)
        d = self.dh_d(i)
        a = self.link_a(i)
        if self.model.convention == "standard":
            return rot_z(ct, st) * trans(z=d) * trans(x=a) * rot_x(ca, sa)
        return rot_x(ca, sa) * trans(x=a) * rot_z(ct, st) * trans(z=d)

    @property
    def base_T_tool(self) -> Matrix:
        return self.frames[-1] * self.tool

    def joint_axes(self) -> list[tuple[Matrix, Matrix]]:
        """(unit axis z, a point p on it) of every joint, in the base frame; z points the way the joint
        moves for increasing q (reversed for a flipped joint).

        Standard DH moves joint i about/along z of frame i-1; modified DH about
        z of frame i itself (its ``Rz Tz`` factors come last); a placed joint
        about its axis in the frame ``link_{i-1} · origin``.
        """
        out = []
        for i, joint in enumerate(self.model.joints):
            if joint.placed:
                f = self.frames[i] * self.origin(i)
                z = rotation(f) * self.axis(i)
            else:
                if self.model.convention == "standard":
                    f = self.frames[i]
                else:
                    f = self.frames[i] * rot_x(*trig(joint.alpha)) * trans(x=self.link_a(i))
                z = _sub(f, range(3), range(2, 3))
            out.append((z * joint.sign, translation(f)))
        return out

    def jacobian(self, point: Matrix, upto: int | None = None) -> Matrix:
        """Geometric Jacobian 6×n of ``point`` (base frame), rows (v; ω).

        With ``upto = k`` only joints 1..k move the point: the Jacobian of a
        point fixed to link k (columns k+1..n are zero).
        """
        n = self.model.dof if upto is None else upto
        cols = []
        for i, (joint, (z, p)) in enumerate(zip(self.model.joints, self.joint_axes(), strict=True)):
            if i >= n:
                cols.append([0] * 6)
            elif joint.type == "revolute":
                v = cross(z, point - p)
                cols.append([v[0], v[1], v[2], z[0], z[1], z[2]])
            else:
                cols.append([z[0], z[1], z[2], 0, 0, 0])
        return Matrix([[cols[c][r] for c in range(len(cols))] for r in range(6)])

    def diff(self, expr: Expr, i: int) -> Expr:
        """d expr / d q_i, through the trig symbols (d s = c dq, d c = -s dq)."""
        result = expr.diff(self.q[i])
        if self.sin[i] is not None:
            result = result + expr.diff(self.sin[i]) * self.cos[i] - expr.diff(self.cos[i]) * self.sin[i]
        return result


def elementary_pose(steps: Sequence[ElementaryStep], chain: Chain) -> Matrix:
    """Product of an elementary-transform sequence (the seed's second FK method),
    in the same trig symbols as ``chain``."""
    result = se.eye(4)
    for step in steps:
        if step.op.startswith("R"):
            if step.joint is not None:
                i = step.joint - 1
                if chain.cos[i] is None:
                    raise ValueError(f"elementary: {step.op} of prismatic joint {step.joint}")
                c, s = chain.cos[i], chain.sin[i]
            else:
                c, s = trig(step.value)
            result = result * {"Rx": rot_x, "Ry": rot_y, "Rz": rot_z}[step.op](c, s)
        else:
            value = chain.q[step.joint - 1] if step.joint is not None else step.value
            axis = {"Tx": "x", "Ty": "y", "Tz": "z"}[step.op]
            result = result * trans(**{axis: value})
    return result
