"""The CasADi SX reference: the same robot built directly as a CasADi graph.

Nothing here uses armgen's derivation: the chain (DH rows, and joints placed
by a fixed transform, ``origin · M(axis, ±q + offset)``) is multiplied out in
CasADi SX from the ``RobotModel`` numbers. Constants that are exactly 0 or ±1
(α, offsets, fixed θ, origin and base/tool angles at multiples of 90°, zero
lengths, coordinate axes ±x, ±y, ±z) enter as exact numbers, so SX folds them
while the graph is built (``0·x``, ``1·x``, ``x + 0``); the result then goes
through ``casadi.cse``. This is the strong form of the reference: the fastest
tool the notes measured. A flipped joint (it moves by -q) is the same joint
about the negated axis.

Every expression is returned as a dense column of the row-major entries of
armgen's output (``(4, 4)`` → 16 entries in C order), so the generated C writes
the same numbers in the same order as armgen's function.

Units: SI (rad, m, kg, s), as in ``RobotModel``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from armgen.derive.model import Joint, Pose, RobotModel

# Names of the generated C functions: ``cref_<name>``.
C_PREFIX = "cref_"


def trig(angle: float) -> tuple[float, float]:
    """(cos, sin) of a constant angle [rad], exact at multiples of 90°."""
    quarter = angle / (math.pi / 2)
    k = round(quarter)
    if abs(quarter - k) < 1e-12:
        return [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][k % 4]
    return math.cos(angle), math.sin(angle)


def rot_x(c: float, s: float) -> np.ndarray:
    """Homogeneous rotation about x with cos ``c``, sin ``s``, shape (4, 4)."""
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def rot_y(c: float, s: float) -> np.ndarray:
    """Homogeneous rotation about y with cos ``c``, sin ``s``, shape (4, 4)."""
    return np.array([[c, 0, s, 0], [0, 1.0, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]])


def rot_z(c: float, s: float) -> np.ndarray:
    """Homogeneous rotation about z with cos ``c``, sin ``s``, shape (4, 4)."""
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1]])


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Homogeneous translation [m], shape (4, 4)."""
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


# Its own builder on purpose (exact quarter turns, as the derivation has them): the CasADi reference is
# written apart from armgen, not with armgen.runtime.core.spatial.
def pose(p: Pose) -> np.ndarray:
    """``T(xyz) Rz(yaw) Ry(pitch) Rx(roll)`` with exact quarter turns, shape (4, 4)."""
    roll, pitch, yaw = p.rpy
    return trans(*p.xyz) @ rot_z(*trig(yaw)) @ rot_y(*trig(pitch)) @ rot_x(*trig(roll))


def axis_rotation(k: Sequence[float], c: float, s: float) -> np.ndarray:
    """Homogeneous rotation about the unit axis ``k`` with cos ``c``, sin ``s`` (numbers), shape (4, 4)."""
    return _rotation_4x4(_rodrigues(np.array(k, dtype=float), c, s))


def _rodrigues(k: np.ndarray, c: Any, s: Any) -> Any:
    """``c I + s [k]x + (1 - c) k kᵀ`` (numbers or SX): for a coordinate axis the elementary rotation, built
    entry by entry so that its exact 0 and ±1 stay exact (SX would not fold ``c + (1 - c)`` to 1)."""
    axis = _coordinate(k)
    if axis is not None:
        j, sign = axis
        a, b = (j + 1) % 3, (j + 2) % 3
        r = ca.SX.eye(3) if isinstance(c, ca.SX) or isinstance(s, ca.SX) else np.eye(3)
        r[a, a], r[a, b], r[b, a], r[b, b] = c, -sign * s, sign * s, c
        return r
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    if isinstance(c, ca.SX) or isinstance(s, ca.SX):
        return c * ca.SX.eye(3) + s * _sx(skew) + (1 - c) * _sx(np.outer(k, k))
    return c * np.eye(3) + s * skew + (1.0 - c) * np.outer(k, k)


def _coordinate(k: Sequence[float]) -> tuple[int, int] | None:
    """(index, sign) when ``k`` is exactly ±x, ±y or ±z, else None."""
    nonzero = [j for j in range(3) if k[j] != 0.0]
    if len(nonzero) == 1 and abs(k[nonzero[0]]) == 1.0:
        return nonzero[0], 1 if k[nonzero[0]] > 0 else -1
    return None


def _rotation_4x4(r: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = r
    return out


def row_major(x: ca.SX) -> ca.SX:
    """Dense column of the entries of ``x`` in row-major (C) order."""
    return ca.densify(ca.vec(x.T))


def _cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _sx(a: np.ndarray) -> ca.SX:
    """A constant matrix as SX; its exact zeros and ones fold in products."""
    return ca.SX(ca.DM(a))


class SXModel:
    """A ``RobotModel`` as CasADi SX expressions.

    Symbols (each ``n × 1``): ``q`` [rad or m], ``qd`` [rad/s or m/s],
    ``qdd`` [rad/s² or m/s²], ``tau`` [N·m or N]. Each method returns a dense
    SX column in armgen's row-major output order.
    """

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        n = model.dof
        self.n = n
        self.q = ca.SX.sym("q", n)
        self.qd = ca.SX.sym("qd", n)
        self.qdd = ca.SX.sym("qdd", n)
        self.tau = ca.SX.sym("tau", n)
        self.symbols = {"q": self.q, "qd": self.qd, "qdd": self.qdd, "tau": self.tau}
        self._cs = [(ca.cos(self.q[i]), ca.sin(self.q[i])) if j.type == "revolute" else (None, None)
                    for i, j in enumerate(model.joints)]

    # -- kinematics ---------------------------------------------------------

    def _theta(self, i: int) -> tuple[ca.SX, ca.SX]:
        """(cos θ_i, sin θ_i): revolute θ = ±q + offset by the angle-sum identity (− when flipped)."""
        joint = self.model.joints[i]
        if joint.type == "prismatic":
            c, s = trig(joint.theta)
            return ca.SX(c), ca.SX(s)
        co, so = trig(joint.offset)
        c, s = self._cs[i]
        if joint.flip:
            s = -s  # sin(-q)
        return c * co - s * so, s * co + c * so

    def _travel(self, i: int) -> ca.SX:
        """A prismatic joint's ±q + offset [m] (placed joints; a DH row adds d)."""
        joint = self.model.joints[i]
        return (-self.q[i] if joint.flip else self.q[i]) + joint.offset

    def _placed(self, i: int) -> ca.SX:
        """``link_{i-1}_T_link_i`` of a placed joint: ``origin · M(axis, ±q + offset)`` (4 × 4 SX)."""
        joint: Joint = self.model.joints[i]
        assert joint.origin is not None
        k = np.array(joint.axis, dtype=float)
        motion = ca.SX.eye(4)
        if joint.type == "prismatic":
            motion[:3, 3] = _sx(k) * self._travel(i)
        else:
            motion[:3, :3] = _rodrigues(k, *self._theta(i))
        return _sx(pose(joint.origin)) @ motion

    def _dh(self, i: int) -> ca.SX:
        """``link_{i-1}_T_link_i`` (4 × 4 SX)."""
        joint: Joint = self.model.joints[i]
        if joint.origin is not None:
            return self._placed(i)
        ct, st = self._theta(i)
        rz = ca.SX.eye(4)
        rz[0, 0], rz[0, 1], rz[1, 0], rz[1, 1] = ct, -st, st, ct
        d = ca.SX(joint.d)
        if joint.type == "prismatic":
            d = d + (-self.q[i] if joint.flip else self.q[i]) + joint.offset
        tz = ca.SX.eye(4)
        tz[2, 3] = d
        ca_, sa = trig(joint.alpha)
        fixed = _sx(trans(x=joint.a) @ rot_x(ca_, sa))
        if self.model.convention == "standard":
            return rz @ tz @ fixed
        return fixed @ rz @ tz

    def frames(self) -> list[ca.SX]:
        """``base_T_link_i`` for i = 0..n (index 0: ``model.base``)."""
        frames = [_sx(pose(self.model.base))]
        for i in range(self.n):
            frames.append(frames[-1] @ self._dh(i))
        return frames

    def base_T_tool(self) -> ca.SX:
        """Tool pose (4 × 4 SX) in the output ("base") frame."""
        return self.frames()[-1] @ _sx(pose(self.model.tool))

    def tool_pose(self) -> ca.SX:
        """``base_T_tool``, 16 entries row-major [m, 1]."""
        return row_major(self.base_T_tool())

    def jacobian(self) -> ca.SX:
        """Geometric Jacobian 6 × n of the tool origin, rows (v; ω), base axes, row-major."""
        frames = self.frames()
        p_tool = (frames[-1] @ _sx(pose(self.model.tool)))[:3, 3]
        cols = []
        for i, joint in enumerate(self.model.joints):
            if joint.origin is not None:
                f = frames[i] @ _sx(pose(joint.origin))
                z = f[:3, :3] @ _sx(np.array(joint.axis, dtype=float))
            elif self.model.convention == "standard":
                f = frames[i]
                z = f[:3, 2]
            else:
                f = frames[i] @ _sx(rot_x(*trig(joint.alpha)) @ trans(x=joint.a))
                z = f[:3, 2]
            p = f[:3, 3]
            if joint.flip:
                z = -z
            if joint.type == "revolute":
                cols.append(ca.vertcat(_cross(z, p_tool - p), z))
            else:
                cols.append(ca.vertcat(z, ca.SX.zeros(3, 1)))
        return row_major(ca.horzcat(*cols))

    # -- dynamics (recursive Newton–Euler in joint frames) ---------------------

    def _joint_frames(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per joint: (placement of the joint frame in the previous joint frame,
        placement of link frame i (the link's inertial frame) in the joint frame).

        Standard DH ``A_i = Rz(q_i) L_i``: joint i sits at ``L_{i-1}`` (``L_0``
        the base pose), body i at ``L_i``. Modified ``A_i = P_i Rz(q_i)``:
        joint i sits at ``P_i`` (base · P_1 for joint 1), body i at identity.
        The motion itself is ``Rz(q)`` or ``Tz(q)`` (about ``_joint_axis``).
        A placed joint ``origin · M(axis, ±q + offset)`` sits at ``origin · M(axis,
        offset)`` after the previous link frame (``L_{i-1}``, the base pose, or
        identity), body i at identity.
        """
        out = []
        prev = pose(self.model.base)
        after_body = False  # prev is the previous body's placement (standard DH), not to be applied again
        for i, joint in enumerate(self.model.joints):
            if joint.origin is not None:
                k = np.array(joint.axis, dtype=float)
                if joint.type == "revolute":
                    motion = axis_rotation(k, *trig(joint.offset))
                else:
                    motion = trans(*(joint.offset * k))
                fixed = pose(joint.origin) @ motion
                out.append((prev @ fixed if i == 0 or after_body else fixed, np.eye(4)))
                after_body = False
                continue
            fixed_theta = joint.offset if joint.type == "revolute" else joint.theta
            fixed_d = joint.d if joint.type == "revolute" else joint.d + joint.offset
            if self.model.convention == "standard":
                const = rot_z(*trig(fixed_theta)) @ trans(z=fixed_d) @ trans(x=joint.a) @ rot_x(*trig(joint.alpha))
                out.append((prev, const))
                prev = const
                after_body = True
            else:
                const = rot_x(*trig(joint.alpha)) @ trans(x=joint.a) @ rot_z(*trig(fixed_theta)) @ trans(z=fixed_d)
                out.append((prev @ const if i == 0 else const, np.eye(4)))
        return out

    def rnea(self, qd: ca.SX | None, qdd: ca.SX | None, gravity: bool = True) -> ca.SX:
        """Joint forces τ (n × 1) for velocities ``qd`` and accelerations ``qdd``.

        None stands for exact zeros (they fold away). ``gravity`` adds
        ``model.gravity`` [m/s²], expressed in the output frame.
        """
        n = self.n
        zero3 = ca.SX.zeros(3, 1)
        ez = ca.SX(ca.DM([0.0, 0.0, 1.0]))
        # The axis each joint moves about/along for increasing q (a flipped joint's is negated) in its frame.
        axes = [self._joint_axis(i, ez) for i in range(n)]
        g = np.array(self.model.gravity, dtype=float) if gravity else np.zeros(3)
        w, wd, a = zero3, zero3, _sx(-g)
        rots, poss, forces, moments = [], [], [], []
        for i, (joint, (jp, body)) in enumerate(zip(self.model.joints, self._joint_frames(), strict=True)):
            rj, pj = _sx(jp[:3, :3]), _sx(jp[:3, 3])
            qdi = qd[i] if qd is not None else ca.SX(0.0)
            qddi = qdd[i] if qdd is not None else ca.SX(0.0)
            a_origin = a + _cross(wd, pj) + _cross(w, _cross(w, pj))  # parent point at the joint, parent axes
            k = axes[i]
            if joint.type == "revolute":
                c, s = self._cs[i]
                if k is ez:
                    rq = ca.SX.eye(3)
                    rq[0, 0], rq[0, 1], rq[1, 0], rq[1, 1] = c, -s, s, c
                else:
                    rq = _rodrigues(self._axis(i), c, s)
                R = rj @ rq
                wp = R.T @ w
                w = wp + k * qdi
                wd = R.T @ wd + k * qddi + _cross(wp, k * qdi)
                a = R.T @ a_origin
                p = pj
            else:
                R = rj
                p = pj + rj @ k * self.q[i]
                a_origin = a + _cross(wd, p) + _cross(w, _cross(w, p))
                w = R.T @ w
                wd = R.T @ wd
                a = R.T @ a_origin + 2 * _cross(w, k * qdi) + k * qddi
            link = joint.link
            rb, pb = body[:3, :3], body[:3, 3]
            com = _sx(rb @ np.array(link.com) + pb)
            inertia = _sx(rb @ np.array(link.inertia) @ rb.T)
            ac = a + _cross(wd, com) + _cross(w, _cross(w, com))
            F = link.mass * ac
            N = inertia @ wd + _cross(w, inertia @ w)
            rots.append(R)
            poss.append(p)
            forces.append(F)
            moments.append(N + _cross(com, F))
        tau = []
        f_next, n_next = zero3, zero3
        for i in reversed(range(n)):
            if i + 1 < n:
                fr = rots[i + 1] @ f_next
                f_i = forces[i] + fr
                n_i = moments[i] + rots[i + 1] @ n_next + _cross(poss[i + 1], fr)
            else:
                f_i, n_i = forces[i], moments[i]
            along = n_i if self.model.joints[i].type == "revolute" else f_i
            tau.append(along[2] if axes[i] is ez else ca.dot(axes[i], along))
            f_next, n_next = f_i, n_i
        return ca.densify(ca.vertcat(*reversed(tau)))

    def _axis(self, i: int) -> np.ndarray:
        """Joint i's motion axis in its joint frame, for increasing q (a flipped joint's negated), shape (3,)."""
        joint = self.model.joints[i]
        k = np.array(joint.axis if joint.origin is not None else (0.0, 0.0, 1.0), dtype=float)
        return -k if joint.flip else k

    def _joint_axis(self, i: int, ez: ca.SX) -> ca.SX:
        """``_axis(i)`` as an SX constant (``ez`` itself for an unflipped DH row: its graph as before)."""
        joint = self.model.joints[i]
        if joint.origin is None and not joint.flip:
            return ez
        return _sx(self._axis(i))

    def mass_matrix_sx(self) -> ca.SX:
        """Joint-space inertia matrix M(q) (n × n SX), column j = RNEA(q, 0, e_j) without gravity."""
        cols = []
        for j in range(self.n):
            e = ca.SX.zeros(self.n, 1)
            e[j] = 1.0
            cols.append(self.rnea(None, e, gravity=False))
        m = ca.horzcat(*cols)
        # Exactly symmetric: use the upper triangle for both halves.
        m = ca.triu(m) + ca.triu(m, False).T
        for j, joint in enumerate(self.model.joints):
            if joint.drive.reflected_inertia:  # the motor's armature N² J_rotor on the diagonal
                m[j, j] = m[j, j] + joint.drive.reflected_inertia
        return m

    def _armature_qdd(self) -> ca.SX:
        """N² J_rotor q̈ per joint (n × 1; exact zeros where a joint has no rotor inertia)."""
        return ca.vertcat(*[j.drive.reflected_inertia * self.qdd[i] if j.drive.reflected_inertia else ca.SX(0.0)
                            for i, j in enumerate(self.model.joints)])

    def friction(self) -> ca.SX:
        """Joint friction b q̇ + Coulomb (c⁺ for q̇ > 0, −c⁻ for q̇ < 0, 0 at rest), n × 1 [N·m or N]."""
        out = []
        for i, joint in enumerate(self.model.joints):
            drive, v = joint.drive, self.qd[i]
            term = drive.viscous * v if drive.viscous else ca.SX(0.0)
            negative = getattr(drive, "coulomb_negative", None)
            if negative is not None and negative != drive.coulomb:
                term = term + ca.if_else(v > 0, drive.coulomb, ca.if_else(v < 0, -negative, 0.0))
            elif drive.coulomb:
                term = term + drive.coulomb * ca.sign(v)
            out.append(term)
        return ca.vertcat(*out)

    def _has_drive_terms(self) -> bool:
        return any(j.drive.reflected_inertia or j.drive.viscous or j.drive.coulomb
                   or getattr(j.drive, "coulomb_negative", None) for j in self.model.joints)

    def mass_matrix(self) -> ca.SX:
        """M(q), n × n row-major [kg·m² or kg]."""
        return row_major(self.mass_matrix_sx())

    def nonlinear_effects(self) -> ca.SX:
        """C(q, q̇) q̇ + g(q), n entries [N·m or N]."""
        return self.rnea(self.qd, None)

    def gravity_vector(self) -> ca.SX:
        """g(q), n entries [N·m or N]."""
        return self.rnea(None, None)

    def inverse_dynamics(self) -> ca.SX:
        """τ = M q̈ + C q̇ + g (+ armature q̈ + friction, as armgen's), n entries [N·m or N]."""
        tau = self.rnea(self.qd, self.qdd)
        if self._has_drive_terms():
            tau = ca.densify(tau + self._armature_qdd() + self.friction())
        return tau

    def forward_dynamics(self) -> ca.SX:
        """q̈ = M⁻¹ (τ − C q̇ − g (− friction)) by a dense LDLᵀ of M (armature included), n entries [rad/s² or m/s²]."""
        m = self.mass_matrix_sx()
        b = self.tau - self.rnea(self.qd, None)
        if self._has_drive_terms():
            b = b - self.friction()
        return ca.densify(ldlt_solve(m, b))


def ldlt_solve(m: ca.SX, b: ca.SX) -> ca.SX:
    """Solve ``m x = b`` for symmetric positive definite ``m`` by LDLᵀ (scalar SX)."""
    n = m.shape[0]
    L = [[ca.SX(0.0)] * n for _ in range(n)]
    D = [ca.SX(0.0)] * n
    for j in range(n):
        D[j] = m[j, j] - sum((L[j][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0.0))
        inv = 1.0 / D[j]
        for i in range(j + 1, n):
            L[i][j] = (m[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0.0))) * inv
    y = [ca.SX(0.0)] * n
    for i in range(n):
        y[i] = b[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0.0))
    x = [ca.SX(0.0)] * n
    for i in reversed(range(n)):
        x[i] = y[i] / D[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0.0))
    return ca.vertcat(*x)


def reference_function(sx: SXModel, name: str, inputs: Sequence[str]) -> ca.Function:
    """The CasADi Function ``cref_<name>`` with the given input roles (``"q"``, ``"qd"``, ...)."""
    expr = getattr(sx, name)()
    expr = ca.cse(expr)
    return ca.Function(f"{C_PREFIX}{name}", [sx.symbols[r] for r in inputs], [expr], list(inputs), ["out"])


def generate_c(functions: Sequence[ca.Function], folder: Path, basename: str = "cref") -> Path:
    """Write ``<folder>/<basename>.c`` with every function (CasADi ``CodeGenerator``)."""
    folder.mkdir(parents=True, exist_ok=True)
    gen = ca.CodeGenerator(f"{basename}.c", {"with_header": False, "casadi_real": "double",
                                             "casadi_int": "long long int"})
    for f in functions:
        gen.add(f)
    gen.generate(str(folder) + "/")
    return folder / f"{basename}.c"
