"""Closed-form inverse kinematics of welding7-type arms (numpy only).

The arm (standard DH, all joints revolute) is a vertical shoulder joint 1,
a planar 3R arm (joints 2, 3, 4, parallel axes) and a spherical wrist
(joints 5, 6, 7 intersecting at the wrist centre), with the tool tip ``d7``
further along ``z7``. Positioning the wrist centre is redundant by one
degree of freedom, so the solver takes a redundancy parameter

    φ = q2 + q3 + q4   [rad]

(``phi_of(q)``). It fixes the direction of link 4 in the arm plane: with
``Φ = φ + offset2 + offset3 + offset4``, frame 4's x axis (link 4, from the
end of link 3 to the wrist centre) is

    x4 = cos Φ · x1 + sin Φ · y1,

where ``x1 = (cos θ1, sin θ1, 0)`` is the horizontal radial direction of the
arm plane and ``y1 = (0, 0, sin α1)`` is vertical (all in the DH base frame;
``θ1 = q1 + offset1``). For welding7 (α1 = −90°) ``y1`` points *down*: φ = 0
is link 4 horizontal and pointing outwards, φ > 0 tilts it down, φ = −90° is
link 4 pointing straight up.

For one target ``base_T_tool`` and one φ there are up to 8 solutions, one per
branch ``(shoulder, elbow, wrist)``:

* ``shoulder`` +1: θ1 = atan2(w_y, w_x), the arm plane turned towards the
  wrist centre w; −1: θ1 + π, the arm reaching backwards over the base axis
  (the in-plane coordinate of w flips sign).
* ``elbow`` +1 / −1: the sign of sin(θ3) (θ3 = q3 + offset3). For welding7
  with shoulder +1, elbow +1 is "elbow up" (y1 points down, so a positive
  θ3 bends link 3 downwards and the elbow sits above the shoulder–link-3-end
  line); with shoulder −1 the picture is mirrored. 0 where the elbow is
  singular (stretched or folded, sin θ3 ≈ 0): the two elbows coincide and
  one solution is returned.
* ``wrist`` +1 / −1: the sign of sin(θ6) (θ6 = q6 + offset6; welding7's
  offset6 = −90°, so the wrist is singular at q6 = ±90°, where the axes of
  joints 5 and 7 align). 0 where the wrist is singular: the two flips
  coincide, only θ5 + θ7 (or θ7 − θ5) is determined, and the solver keeps
  θ5 at ``q_ref[4]`` (or 0 without ``q_ref``) and puts the rest into θ7.

Where the wrist centre is on the base z axis (the shoulder singularity) θ1 is
free: the solver uses the ``theta1`` argument, else ``q_ref[0]``, else 0,
and tags the solutions ``shoulder_singular``.

Frames: ``base_T_tool`` is the tool frame in the robot's base frame, as
``robot.tool_pose`` returns it (the model's ``base`` and ``tool`` poses
included). The solver first removes them: ``base_T_link0⁻¹ · base_T_tool ·
(Rx(α7) Tz(d7) · link7_T_tool)⁻¹`` is the pose of DH frame 6 turned by θ7,
whose origin is the wrist centre; for welding7 (no base or tool pose, α7 = 0)
that is ``w = p − d7 · z_tool``.

Every returned solution is checked by forward kinematics to 1e-9 (the
robot's own compiled ``tool_pose``; the numpy DH product of the model where
no robot is given). The geometry is read from the model (``manifest["model"]``)
so any arm with this structure works, at any scale; other structures raise
``ModelStructureError``.

The compiled path: for robots whose structure matches, ``armgen derive``
also emits ``<robot>_ik_analytic.c`` (the same closed form in C, the
geometry folded in as literals, FK checks against the generated
``tool_pose``; ``derive/analytic_ik.py`` checks the structure), compiled into
the robot's extension. ``solve``, ``solve_arrays`` and ``best_phi`` use it
when the robot has it (a ``backend="c"`` robot, no parametric ``p``, no
``geometry`` given; ``AnalyticIK.compiled`` says which); the numpy code
below is the reference and the path for everything else
(``AnalyticIK(robot, compiled=False)`` forces it). Both give the same
branches, flags and errors; q agrees to rounding (an angle exactly π from
``q_ref`` may round to either of its two nearest representatives).

Cost (Python 3.11, one loaded Xeon core, welding7, all branches of one
target, limits and FK checks on): the C closed form alone about 1.3 µs
(1.8 µs with its FK checks); ``solve_arrays`` from Python about 2-3 µs;
``solve`` (``IKSolution`` objects) about 6-9 µs; the numpy reference
``solve`` 60-120 µs; ``best_phi`` about 1 ms with the C (2.5 ms numpy).
See bench/README.md, section IK.

    >>> import numpy as np
    >>> import armgen.runtime as rt
    >>> from armgen.runtime import ik_analytic as ik
    >>> robot = rt.load("welding7")
    >>> q = np.radians([10, -30, 60, -20, 30, 40, 50])
    >>> sols = ik.solve(robot, robot.tool_pose(q), ik.phi_of(q), q_ref=q)
    >>> bool(np.allclose(ik.closest(sols, q).q, q))
    True
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.spatial import pose

if TYPE_CHECKING:
    from ..core.robot import Robot

__all__ = [
    "AnalyticIK",
    "Geometry",
    "IKError",
    "IKSolution",
    "IKVerificationError",
    "JointLimitError",
    "ModelStructureError",
    "UnreachableError",
    "best_phi",
    "closest",
    "phi_of",
    "solve",
    "solve_arrays",
]

TWO_PI = 2.0 * math.pi
VERIFY_TOL = 1e-9
"""Largest accepted forward-kinematics residual of a solution: max |ΔT| over the 3×4 block (m and unitless)."""
SINGULAR_TOL = 1e-10
"""|sin θ3| or |sin θ6| at or below which the elbow or wrist is treated (and tagged) as singular."""
RIGID_TOL = 1e-10
"""Largest accepted deviation of base_T_tool's rotation from orthonormal, and of its last row from (0, 0, 0, 1)."""
STRUCTURE_TOL = 1e-12
"""Tolerance of the structural checks on the DH table (exact zeros and ±90°) [m or rad]."""
CRITERIA = ("closest", "manipulability", "limits")


# ---------------------------------------------------------------------------
# Errors


class IKError(ValueError):
    """Base class of the inverse-kinematics errors about the request (not bugs)."""


class ModelStructureError(IKError):
    """The robot model is not a welding7-type arm (see ``Geometry.from_joints``)."""


class UnreachableError(IKError):
    """No configuration reaches ``base_T_tool`` with the given φ (or with any φ).

    Attributes:
        phi: the requested φ [rad], or None when no φ was given (``best_phi``).
        excess: per shoulder (+1, −1), how far [m] the end point of link 3
            lies outside the annulus ``|a2 − a3| <= r <= a2 + a3`` that links
            2 and 3 reach, for ``phi`` (empty when ``phi`` is None).
        wrist_excess: how far [m] the wrist centre lies outside the shell
            ``r_min <= |w − o1| <= a2 + a3 + a4`` that the arm reaches with
            some φ (``o1`` the shoulder point on the axis of joint 2); 0 when
            some φ reaches it.
        feasible_phi: per shoulder, the φ intervals [rad] within (−π, π]
            that reach the wrist centre (ignoring joint limits).
    """

    def __init__(self, message: str, *, phi: float | None, excess: dict[int, float], wrist_excess: float,
                 feasible_phi: dict[int, list[tuple[float, float]]]) -> None:
        super().__init__(message)
        self.phi = phi
        self.excess = excess
        self.wrist_excess = wrist_excess
        self.feasible_phi = feasible_phi


class JointLimitError(IKError):
    """``best_phi`` found configurations reaching the target, but none within the joint limits."""


class IKVerificationError(RuntimeError):
    """A computed solution failed the forward-kinematics check: a solver bug (please report the target)."""


# ---------------------------------------------------------------------------
# Small numpy helpers


def _wrap(angle: Any) -> Any:
    """Wrap angles [rad] into (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), TWO_PI)


def _rz(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rotations about z from cos and sin arrays: shape (..., 3, 3)."""
    c, s = np.broadcast_arrays(c, s)
    out = np.zeros((*c.shape, 3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def _rx(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _inv(t: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4×4 transform."""
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def _fmt_intervals(intervals: list[tuple[float, float]]) -> str:
    if not intervals:
        return "none"
    return " ∪ ".join(f"[{lo:.4f}, {hi:.4f}]" for lo, hi in intervals)


def _arcs(centre: float, inner: float, outer: float) -> list[tuple[float, float]]:
    """The φ with ``inner <= |φ − centre| <= outer`` (mod 2π), as intervals within (−π, π]."""
    if outer < inner:
        return []
    if inner <= 0.0:
        raw = [(centre - outer, centre + outer)]
    elif outer >= math.pi:
        raw = [(centre + inner, centre + TWO_PI - inner)]
    else:
        raw = [(centre + inner, centre + outer), (centre - outer, centre - inner)]
    out: list[tuple[float, float]] = []
    for lo, hi in raw:
        if hi - lo >= TWO_PI - 1e-15:
            return [(-math.pi, math.pi)]
        start = float(_wrap(lo))
        end = start + (hi - lo)
        if end > math.pi:
            out += [(start, math.pi), (-math.pi, end - TWO_PI)]
        else:
            out.append((start, end))
    return _merge(out)


def _merge(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1] + 1e-15:
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out


def _as_target(base_T_tool: Any, func: str) -> np.ndarray:
    arr = np.asarray(base_T_tool)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{func}: base_T_tool has dtype {arr.dtype}, expected real numbers - a (4, 4) rigid "
                        "transform, tool frame in the base frame [m]")
    if arr.shape != (4, 4):
        raise ValueError(f"{func}: base_T_tool has shape {arr.shape}, expected (4, 4) - a rigid transform, tool "
                         "frame in the base frame [m] (one target per call)")
    arr = np.array(arr, dtype=float)
    rows = arr.tolist()
    if not all(math.isfinite(v) for row in rows for v in row):
        raise ValueError(f"{func}: base_T_tool has non-finite entries, expected a finite (4, 4) rigid transform")
    last = max(abs(rows[3][0]), abs(rows[3][1]), abs(rows[3][2]), abs(rows[3][3] - 1.0))
    cols = [(rows[0][k], rows[1][k], rows[2][k]) for k in range(3)]
    ortho = max(abs(_dot(cols[i], cols[k]) - (1.0 if i == k else 0.0)) for i in range(3) for k in range(i, 3))
    (a, b, c), (d, e, f), (g, h, i) = (row[:3] for row in rows[:3])
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if last > RIGID_TOL or ortho > RIGID_TOL or det < 0:
        raise ValueError(f"{func}: base_T_tool is not a rigid transform (last row off (0, 0, 0, 1) by {last:.3g}, "
                         f"RᵀR off the identity by {ortho:.3g}, det R = {det:.6g}; expected a rotation "
                         f"orthonormal to {RIGID_TOL:g}): orthonormalise it, e.g. with an SVD")
    return arr


def _as_q(value: Any, func: str, arg: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (7,):
        raise ValueError(f"{func}: {arg} has shape {arr.shape}, expected (7,) - joint coordinates q1..q7 [rad]")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{func}: {arg} has non-finite entries, expected finite joint coordinates [rad]")
    return arr


def _as_angle(value: Any, func: str, arg: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{func}: {arg} is {value!r}, expected a real number [rad]") from None
    if not math.isfinite(out):
        raise ValueError(f"{func}: {arg} is {out!r}, expected a finite angle [rad]")
    return out


def phi_of(q: Any) -> float:
    """The redundancy parameter φ = q2 + q3 + q4 of a configuration [rad], not wrapped.

    Args:
        q: joint coordinates q1..q7 [rad], shape (7,).
    """
    arr = _as_q(q, "phi_of", "q")
    return float(arr[1] + arr[2] + arr[3])


# ---------------------------------------------------------------------------
# Geometry


@dataclass(frozen=True, eq=False)
class Geometry:
    """The numbers of a welding7-type arm that the closed form needs (SI units, radians).

    Attributes:
        d1: height of the shoulder point o1 above the DH base frame [m].
        a2, a3, a4: lengths of links 2, 3, 4 [m].
        d7: distance from the wrist centre to the tool flange along z7 [m].
        alpha: α1..α7 [rad].
        offset: joint offsets θ_i − q_i [rad], shape (7,).
        base_T_link0: the model's base pose (its DH base frame in the base frame), (4, 4).
        link7_T_tool: the model's tool pose (the tool frame in DH frame 7), (4, 4).
        lower, upper: joint position limits [rad], shape (7,) (±inf where none).
        name: the model's name, for messages.
    """

    d1: float
    a2: float
    a3: float
    a4: float
    d7: float
    alpha: tuple[float, ...]
    offset: tuple[float, ...]
    base_T_link0: np.ndarray
    link7_T_tool: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    name: str = "robot"

    @classmethod
    def from_manifest(cls, manifest: dict[str, Any], p: Any = None) -> Geometry:
        """The geometry of a generated robot's manifest (``robot.manifest``).

        Args:
            manifest: a generated ``manifest.json`` as a dict; its ``model`` holds
                the DH table (``joints[i]``: ``type``, ``a``, ``alpha``, ``d``,
                ``offset`` in m and rad), the base and tool poses and the limits.
            p: for a parametric build, the parameter vector (``robot.parameters``
                names its entries); entries named ``a<i>`` / ``d<i>`` replace those
                DH lengths. None: the nominal values.

        Raises:
            ModelStructureError: the model is not a welding7-type arm.
            ValueError: ``p`` has the wrong length.
        """
        model = manifest["model"]
        name = str(model.get("name", manifest.get("robot", "robot")))
        joints = [dict(j) for j in model["joints"]]
        params = manifest.get("parameters", [])
        if p is not None or params:
            values = np.array([q["value"] for q in params], dtype=float) if p is None else np.asarray(p, dtype=float)
            if values.shape != (len(params),):
                raise ValueError(f"{name}: p has shape {values.shape}, expected ({len(params)},) - the parameters "
                                 f"{', '.join(q['name'] for q in params) or '(none: not a parametric build)'}")
            for q, value in zip(params, values, strict=True):
                key, index = q["name"][:1], q["name"][1:]
                if key in "ad" and index.isdigit() and 1 <= int(index) <= len(joints):
                    joints[int(index) - 1][key] = float(value)
        if model.get("convention", "standard") != "standard":
            raise ModelStructureError(f"{name}: dh_convention is {model.get('convention')!r}, the analytic IK "
                                      "expects 'standard' (distal) DH")
        base = model.get("base") or {"xyz": (0, 0, 0), "rpy": (0, 0, 0)}
        tool = model.get("tool") or {"xyz": (0, 0, 0), "rpy": (0, 0, 0)}
        return cls.from_joints(joints, base_T_link0=pose(base["xyz"], base["rpy"]),
                               link7_T_tool=pose(tool["xyz"], tool["rpy"]), name=name)

    @classmethod
    def from_joints(cls, joints: Sequence[dict[str, Any]], *, base_T_link0: np.ndarray | None = None,
                    link7_T_tool: np.ndarray | None = None, name: str = "robot") -> Geometry:
        """Check a standard-DH table for the welding7 structure and keep its numbers.

        The structure: 7 revolute joints; a1 = 0 and α1 = ±90° (a vertical
        shoulder); α2 = α3 = α4 = 0 and d2 = d3 = d4 = 0 (joints 2-4 parallel,
        a planar 3R arm) with a2, a3 > 0 and a4 >= 0; a5 = a6 = a7 = 0,
        d5 = d6 = 0 and α5, α6 = ±90° (a spherical wrist). d1, d7, α7, the
        offsets, the base and the tool are free.

        Args:
            joints: per joint a dict with ``type``, ``a`` [m], ``alpha`` [rad],
                ``d`` [m], ``offset`` [rad] and optionally ``limits.position``
                ([lower, upper] in rad, None for none).
            base_T_link0: the DH base frame in the base frame, (4, 4); identity if None.
            link7_T_tool: the tool frame in DH frame 7, (4, 4); identity if None.
            name: the model's name, for messages.

        Raises:
            ModelStructureError: naming the first joint and field that break the structure.
        """
        if len(joints) != 7:
            raise ModelStructureError(f"{name}: has {len(joints)} joints, the welding7 analytic IK expects 7")
        a, alpha, d, off = ([float(j[key]) for j in joints] for key in ("a", "alpha", "d", "offset"))

        def bad(i: int, what: str, got: str) -> ModelStructureError:
            return ModelStructureError(f"{name}: joints[{i}] (joint {i + 1}): {what}, got {got} - the welding7 "
                                       "analytic IK needs a vertical shoulder, a planar 3R arm (joints 2-4) and a "
                                       "spherical wrist (joints 5-7)")

        for i, j in enumerate(joints):
            if j.get("type", "revolute") != "revolute":
                raise bad(i, "expected a revolute joint", repr(j.get("type")))
            if j.get("origin") is not None or j.get("flip"):
                raise bad(i, "expected a plain DH row", "a joint placed by origin" if j.get("origin") is not None
                          else "a flipped joint")
        checks = [(0, "a", a[0], 0.0), (0, "|sin alpha|", abs(math.sin(alpha[0])), 1.0)]
        checks += [(i, "alpha", alpha[i], 0.0) for i in (1, 2, 3)]
        checks += [(i, "d", d[i], 0.0) for i in (1, 2, 3, 4, 5)]
        checks += [(i, "a", a[i], 0.0) for i in (4, 5, 6)]
        checks += [(i, "|sin alpha|", abs(math.sin(alpha[i])), 1.0) for i in (4, 5)]
        for i, key, value, want in checks:
            if abs(value - want) > STRUCTURE_TOL:
                unit = "rad" if "alpha" in key else "m"
                want_text = "±90°" if key == "|sin alpha|" else f"{key} = 0"
                got = f"alpha = {math.degrees(alpha[i]):.6g}°" if "alpha" in key else f"{key} = {value:.6g} {unit}"
                raise bad(i, f"expected {want_text}", got)
        for i in (1, 2):
            if a[i] <= STRUCTURE_TOL:
                raise bad(i, "expected a > 0 (a link of the planar arm)", f"a = {a[i]:.6g} m")
        if a[3] < 0:
            raise bad(3, "expected a >= 0", f"a = {a[3]:.6g} m")
        lower, upper = [], []
        for j in joints:
            pos = (j.get("limits") or {}).get("position") or (None, None)
            lower.append(-math.inf if pos[0] is None else float(pos[0]))
            upper.append(math.inf if pos[1] is None else float(pos[1]))
        return cls(d1=d[0], a2=a[1], a3=a[2], a4=a[3], d7=d[6], alpha=tuple(alpha), offset=tuple(off),
                   base_T_link0=np.eye(4) if base_T_link0 is None else np.array(base_T_link0, dtype=float),
                   link7_T_tool=np.eye(4) if link7_T_tool is None else np.array(link7_T_tool, dtype=float),
                   lower=np.array(lower), upper=np.array(upper), name=name)

    @property
    def reach(self) -> tuple[float, float]:
        """(r_min, r_max): the distances [m] of the wrist centre from o1 that some φ reaches."""
        links = (self.a2, self.a3, self.a4)
        return max(0.0, 2 * max(links) - sum(links)), sum(links)

    def forward(self, q: Any) -> np.ndarray:
        """``base_T_tool`` by the plain DH product (numpy), for one (7,) or a batch (N, 7) of q [rad]."""
        arr = np.asarray(q, dtype=float)
        batch = arr.reshape(-1, 7)
        out = np.broadcast_to(self.base_T_link0, (batch.shape[0], 4, 4)).copy()
        a_row = (0.0, self.a2, self.a3, self.a4, 0.0, 0.0, 0.0)
        d_row = (self.d1, 0.0, 0.0, 0.0, 0.0, 0.0, self.d7)
        for i, (a, alpha, d, off) in enumerate(zip(a_row, self.alpha, d_row, self.offset, strict=True)):
            theta = batch[:, i] + off
            ct, st = np.cos(theta), np.sin(theta)
            ca, sa = math.cos(alpha), math.sin(alpha)
            link = np.zeros((batch.shape[0], 4, 4))
            link[:, 0, :] = np.stack([ct, -st * ca, st * sa, a * ct], axis=-1)
            link[:, 1, :] = np.stack([st, ct * ca, -ct * sa, a * st], axis=-1)
            link[:, 2, :] = (0.0, sa, ca, d)
            link[:, 3, 3] = 1.0
            out = out @ link
        out = out @ self.link7_T_tool
        return out.reshape((*arr.shape[:-1], 4, 4))


# ---------------------------------------------------------------------------
# Solutions


@dataclass(frozen=True, eq=False)
class IKSolution:
    """One inverse-kinematics solution.

    Attributes:
        q: joint coordinates q1..q7 [rad], shape (7,) (read-only). Each angle is
            the representative (mod 2π) within the joint limits nearest to
            ``q_ref`` (to 0 without ``q_ref``); without limits, nearest to
            ``q_ref`` or wrapped into (−π, π].
        phi: the φ it was solved for [rad] (q2 + q3 + q4 ≡ phi mod 2π).
        shoulder: +1 (θ1 towards the wrist centre) or −1 (θ1 + π, reaching backwards).
        elbow: sign of sin θ3, or 0 where the elbow is singular (stretched or folded).
        wrist: sign of sin θ6, or 0 where the wrist is singular (axes 5 and 7 aligned).
        shoulder_singular: the wrist centre is on the base z axis; θ1 was chosen
            (``theta1``, else ``q_ref[0]``, else 0), not solved.
        elbow_singular: |sin θ3| <= SINGULAR_TOL; the one solution stands for both elbows.
        wrist_singular: |sin θ6| <= SINGULAR_TOL; θ5 was chosen (``q_ref[4]``, else 0) and
            θ7 takes the rest.
        error: the forward-kinematics residual, max |ΔT| over the 3×4 block
            of ``base_T_tool`` (m and unitless); NaN if not verified.
        score: the criterion value where ``best_phi`` chose it, else None.
    """

    q: np.ndarray
    phi: float
    shoulder: int
    elbow: int
    wrist: int
    shoulder_singular: bool = False
    elbow_singular: bool = False
    wrist_singular: bool = False
    error: float = math.nan
    score: float | None = None

    @property
    def branch(self) -> tuple[int, int, int]:
        """The branch tag ``(shoulder, elbow, wrist)``; distinct among the solutions of one solve."""
        return (self.shoulder, self.elbow, self.wrist)

    @property
    def singular(self) -> bool:
        """True where any of the shoulder, elbow or wrist is singular."""
        return self.shoulder_singular or self.elbow_singular or self.wrist_singular

    def __repr__(self) -> str:
        flags = [n for n, f in (("shoulder", self.shoulder_singular), ("elbow", self.elbow_singular),
                                ("wrist", self.wrist_singular)) if f]
        extra = f", singular: {'/'.join(flags)}" if flags else ""
        score = "" if self.score is None else f", score={self.score:.6g}"
        return (f"IKSolution(q={np.array2string(self.q, precision=6)}, phi={self.phi:.6g}, "
                f"branch={self.branch}{extra}, error={self.error:.2g}{score})")


def closest(solutions: Sequence[IKSolution], q_ref: Any, weights: Any = None) -> IKSolution:
    """The solution nearest to ``q_ref`` in joint space.

    The distance is the weighted Euclidean norm ``sqrt(Σ w_i (q_i − q_ref_i)²)``
    of the coordinates as returned, *not* wrapped: a multi-turn joint at q7 and
    q7 + 2π are different motions. ``solve(..., q_ref=q_ref)`` already returns
    each angle's representative nearest to ``q_ref``.

    Args:
        solutions: the solutions to choose from (e.g. ``solve``'s result).
        q_ref: reference joint coordinates [rad], shape (7,).
        weights: per-joint non-negative weights, shape (7,); None: all 1.

    Raises:
        ValueError: no solutions, or bad ``q_ref`` / ``weights``.
    """
    ref = _as_q(q_ref, "closest", "q_ref")
    if len(solutions) == 0:
        raise ValueError("closest: solutions is empty, expected at least one IKSolution (the target may be outside "
                         "the joint limits for this phi: try limits=False or best_phi)")
    w = np.ones(7) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (7,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"closest: weights is {weights!r}, expected 7 finite non-negative numbers")
    costs = [float(np.sum(w * (s.q - ref) ** 2)) for s in solutions]
    return solutions[int(np.argmin(costs))]


# ---------------------------------------------------------------------------
# The solver


@dataclass
class _Target:
    """One target prepared for the closed form: everything that does not depend on φ."""

    base_T_tool: np.ndarray  # the request, (4, 4)
    rot: list[list[float]]  # rotation of A1..A6 Rz(θ7 + offset7) in the DH base frame, rows
    w: tuple[float, float, float]  # the wrist centre in the DH base frame [m]
    shoulder_singular: bool
    t1: tuple[float, float]  # θ1 of shoulder +1 and -1 [rad]
    u: tuple[float, float]  # in-plane coordinate of w along x1, per shoulder [m]
    v: float  # in-plane coordinate of w along y1 [m]
    r1: tuple[tuple[float, ...], tuple[float, ...]]  # Rz(θ1) Rx(α1) per shoulder, row-major
    t5_free: float  # θ5 used at a wrist singularity [rad]
    theta1: float | None  # the request's theta1
    q_ref: np.ndarray | None


@dataclass
class _Branches:
    """The closed form at one φ: joint coordinates (not yet wrapped) and tags per solution."""

    phi: float
    q: list[list[float]] = field(default_factory=list)
    tags: list[tuple[int, int, int]] = field(default_factory=list)
    elbow_singular: list[bool] = field(default_factory=list)
    wrist_singular: list[bool] = field(default_factory=list)
    excess: list[float] = field(default_factory=list)  # per shoulder (+1, -1): > 0 outside the link-2/3 annulus [m]
    outer: list[bool] = field(default_factory=list)  # per shoulder: outside beyond a2 + a3 (else inside |a2 - a3|)


class AnalyticIK:
    """Closed-form IK of one welding7-type robot; see the module docstring for φ and the branches.

    Args:
        robot: a loaded ``Robot`` (its manifest gives the geometry, its
            ``tool_pose`` verifies the solutions and its ``jacobian`` serves
            the manipulability criterion), or None with ``geometry``: solutions
            verified by the numpy DH product.
        p: a parametric build's parameter vector (see ``Geometry.from_manifest``);
            also passed to the robot's functions.
        geometry: use this geometry instead of the robot's manifest.
        compiled: None (default): use the generated C closed form where the
            robot has it (a C-backend robot whose manifest lists
            ``ik_analytic``, no ``p``, no ``geometry``), else the numpy
            reference; False: always the numpy reference; True: the C closed
            form or ``ValueError``.

    Raises:
        ModelStructureError: the model is not a welding7-type arm.
    """

    def __init__(self, robot: Robot | None = None, *, p: Any = None, geometry: Geometry | None = None,
                 compiled: bool | None = None) -> None:
        self.robot = robot
        own_geometry = geometry is None
        bound = getattr(robot, "bound_parameters", None)  # a parametric build bound to p (Robot.at)
        self._bound = bound is not None  # its functions take q alone
        if bound is not None and p is not None and not np.array_equal(np.asarray(p, dtype=float), bound):
            raise ValueError("AnalyticIK: robot is bound to model parameters (Robot.at) and a different p was given; "
                             "give one of them")
        if p is None and bound is not None:
            p = bound
        elif p is None and robot is not None and len(getattr(robot, "parameters", ())):
            p = robot.nominal_parameters  # a parametric build at its nominal values
        self.p = None if p is None else np.array(p, dtype=float)
        if geometry is None:
            if robot is None:
                raise TypeError("AnalyticIK: give a loaded Robot (e.g. armgen.runtime.load('welding7')) or a "
                                "geometry, got neither")
            geometry = Geometry.from_manifest(robot.manifest, self.p)
        self.geometry = g = geometry
        self._reach_tol = 1e-10 * max(1.0, g.a2 + g.a3 + g.a4 + abs(g.d1) + abs(g.d7))
        self._base_inv = _inv(g.base_T_link0)
        # The tool frame in "frame 6 turned by θ7": A7 without its Rz(θ7), then the model's tool.
        a7_fixed = np.eye(4)
        a7_fixed[:3, :3] = _rx(g.alpha[6])
        a7_fixed[2, 3] = g.d7
        self._tool_inv = _inv(a7_fixed @ g.link7_T_tool)
        self._ca1, self._sa1 = math.cos(g.alpha[0]), math.sin(g.alpha[0])
        self._ca5, self._sa5 = math.cos(g.alpha[4]), math.sin(g.alpha[4])
        self._ca6, self._sa6 = math.cos(g.alpha[5]), math.sin(g.alpha[5])
        self._sigma1 = math.copysign(1.0, self._sa1)
        self._e56 = math.copysign(1.0, self._sa5) * math.copysign(1.0, self._sa6)
        self._e6 = math.copysign(1.0, self._sa6)
        self._off = tuple(float(o) for o in g.offset)
        self._off234 = g.offset[1] + g.offset[2] + g.offset[3]
        self._limited = np.isfinite(g.lower) & np.isfinite(g.upper)
        self._all_limited = bool(self._limited.all())
        self._lo_slack = np.where(self._limited, g.lower, 0.0) - 1e-12  # accept angles within 1e-12 rad of a limit
        self._hi_slack = np.where(self._limited, g.upper, 0.0) + 1e-12
        self._zeros = np.zeros(7)
        self._fk: Callable[[np.ndarray], np.ndarray]
        if robot is None:
            self._fk = g.forward
        elif self.p is None or self._bound:
            self._fk = robot.tool_pose
        else:
            params = self.p
            self._fk = lambda q: robot.tool_pose(q, np.broadcast_to(params, (q.shape[0], params.shape[0])))
        # The generated C solver (<robot>_ik_analytic.c, in the robot's compiled extension): the robot's own
        # geometry only, not a parametric build's p nor a geometry given here.
        self._c: Callable[..., Any] | None = None
        if compiled is not False and robot is not None and self.p is None and own_geometry \
                and robot.manifest.get("ik_analytic"):
            self._c = getattr(getattr(robot.tool_pose, "__self__", None), "ik_analytic", None)
        if compiled and self._c is None:
            if robot is None:
                why = "no robot"
            elif self.p is not None:
                why = "a parametric build"
            elif not own_geometry:
                why = "a geometry was given"
            elif robot.manifest.get("ik_analytic"):
                why = f"backend {robot.backend!r}"
            else:
                why = f"{robot.name} was derived without {robot.name}_ik_analytic.c"
            raise ValueError(f"AnalyticIK: compiled=True, but the compiled closed form is not available ({why}); "
                             "expected a robot loaded with backend='c' whose manifest lists ik_analytic")

    @property
    def compiled(self) -> bool:
        """Whether ``solve`` runs the generated C closed form (else the numpy reference)."""
        return self._c is not None

    # -- the closed form ---------------------------------------------------------------------------------

    def _prepare(self, base_T_tool: np.ndarray, theta1: float | None, q_ref: np.ndarray | None) -> _Target:
        g = self.geometry
        chain = (self._base_inv @ base_T_tool @ self._tool_inv).tolist()
        w = (chain[0][3], chain[1][3], chain[2][3])
        if math.hypot(w[0], w[1]) > self._reach_tol:
            t1 = math.atan2(w[1], w[0])
            singular = False
        else:  # on the base axis: θ1 is free
            q1 = theta1 if theta1 is not None else (float(q_ref[0]) if q_ref is not None else 0.0)
            t1 = q1 + self._off[0]
            singular = True
        ca, sa = self._ca1, self._sa1
        t1s = (t1, t1 + math.pi)
        us, r1s = [], []
        for t in t1s:
            c, s = math.cos(t), math.sin(t)
            us.append(w[0] * c + w[1] * s)
            r1s.append((c, -s * ca, s * sa, s, c * ca, -c * sa, 0.0, sa, ca))
        t5_free = (float(q_ref[4]) if q_ref is not None else 0.0) + self._off[4]
        return _Target(base_T_tool=base_T_tool, rot=[row[:3] for row in chain[:3]], w=w, shoulder_singular=singular,
                       t1=t1s, u=(us[0], us[1]), v=(w[2] - g.d1) * self._sigma1, r1=(r1s[0], r1s[1]),
                       t5_free=t5_free, theta1=theta1, q_ref=q_ref)

    def _branches(self, pre: _Target, phi: float) -> _Branches:
        """Every branch at one φ, in tag order (shoulder, elbow, wrist: +1 before -1)."""
        g = self.geometry
        a2, a3, a4 = g.a2, g.a3, g.a4
        off = self._off
        big_phi = phi + self._off234  # the absolute angle of link 4 in the arm plane
        cp, sp = math.cos(big_phi), math.sin(big_phi)
        rot = pre.rot
        rc0 = (rot[0][0], rot[1][0], rot[2][0])
        rc2 = (rot[0][2], rot[1][2], rot[2][2])
        ca5, sa5, ca6, sa6 = self._ca5, self._sa5, self._ca6, self._sa6
        out = _Branches(phi=phi)
        for si, shoulder in enumerate((1, -1)):
            # The end of link 3 (origin of frame 3) in the arm plane, and the 2R solve for it.
            x = pre.u[si] - a4 * cp
            y = pre.v - a4 * sp
            r2 = x * x + y * y
            r = math.sqrt(r2)
            beyond, inside = r - (a2 + a3), abs(a2 - a3) - r
            out.excess.append(max(beyond, inside))
            out.outer.append(beyond >= inside)
            if max(beyond, inside) > self._reach_tol:
                continue
            c3 = max(-1.0, min(1.0, (r2 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)))
            # sin θ3 from the factored form: accurate near the stretched and folded elbow.
            s3 = min(1.0, math.sqrt(max(((a2 + a3) ** 2 - r2) * (r2 - (a2 - a3) ** 2), 0.0)) / (2.0 * a2 * a3))
            elbow_singular = s3 <= SINGULAR_TOL
            toward = math.atan2(y, x)
            arms = []
            for elbow in (1,) if elbow_singular else (1, -1):
                t3 = math.atan2(elbow * s3, c3)
                t2 = toward - math.atan2(a3 * math.sin(t3), a2 + a3 * math.cos(t3))
                arms.append((0 if elbow_singular else elbow, t2, t3, big_phi - t2 - t3))
            # Wrist: R4 = Rz(θ1) Rx(α1) Rz(Φ) (α2..α4 = 0); M = R4ᵀ R = Rz(θ5) Rx(α5) Rz(θ6) Rx(α6) Rz(θ7).
            m1 = pre.r1[si]
            x4 = (cp * m1[0] + sp * m1[1], cp * m1[3] + sp * m1[4], cp * m1[6] + sp * m1[7])
            y4 = (cp * m1[1] - sp * m1[0], cp * m1[4] - sp * m1[3], cp * m1[7] - sp * m1[6])
            z4 = (m1[2], m1[5], m1[8])
            m02, m12, m22 = _dot(x4, rc2), _dot(y4, rc2), _dot(z4, rc2)
            mc0 = (_dot(x4, rc0), _dot(y4, rc0), _dot(z4, rc0))
            # Column 3 of M is (ε6 s6 c5, ε6 s6 s5, -ε5 ε6 c6).
            c6 = -self._e56 * m22
            s6_abs = math.hypot(m02, m12)
            wrist_singular = s6_abs <= SINGULAR_TOL
            wrists = []
            for flip in (1,) if wrist_singular else (1, -1):
                t6 = math.atan2(flip * s6_abs, c6)
                t5 = pre.t5_free if wrist_singular else math.atan2(self._e6 * flip * m12, self._e6 * flip * m02)
                # θ7 from the rest, Rz(θ7) = Kᵀ M with K = Rz(θ5) Rx(α5) Rz(θ6) Rx(α6): its first column
                # (cos θ7, sin θ7, 0) is (k0 · M[:, 0], k1 · M[:, 0], ·), consistent with θ5, θ6 even near s6 = 0.
                c5, s5, cw, sw = math.cos(t5), math.sin(t5), math.cos(t6), math.sin(t6)
                k0 = (c5 * cw - s5 * sw * ca5, s5 * cw + c5 * sw * ca5, sw * sa5)
                inner = cw * ca6 * ca5 - sa6 * sa5
                k1 = (-c5 * sw * ca6 - s5 * inner, -s5 * sw * ca6 + c5 * inner, cw * ca6 * sa5 + sa6 * ca5)
                t7 = math.atan2(_dot(k1, mc0), _dot(k0, mc0))
                wrists.append((0 if wrist_singular else flip, t5, t6, t7))
            t1 = pre.t1[si]
            for elbow, t2, t3, t4 in arms:
                for flip, t5, t6, t7 in wrists:
                    out.q.append([t1 - off[0], t2 - off[1], t3 - off[2], t4 - off[3], t5 - off[4], t6 - off[5],
                                  t7 - off[6]])
                    out.tags.append((shoulder, elbow, flip))
                    out.elbow_singular.append(elbow_singular)
                    out.wrist_singular.append(wrist_singular)
        return out

    def _represent(self, q: np.ndarray, q_ref: np.ndarray | None, limits: bool) -> tuple[np.ndarray, np.ndarray]:
        """Each angle's representative mod 2π and a mask of the rows within the limits, for q of shape (N, 7).

        Without limits: nearest to q_ref, or wrapped into (−π, π]. With limits:
        the representative within [lower, upper] nearest to q_ref (to 0 without
        q_ref); joints without two finite limits are treated as unlimited.
        """
        if not limits:
            near = _wrap(q) if q_ref is None else q_ref + _wrap(q - q_ref)
            return near, np.ones(q.shape[0], dtype=bool)
        ref = self._zeros if q_ref is None else q_ref
        if self._all_limited:
            lo, hi = self._lo_slack, self._hi_slack
        else:
            lo = np.where(self._limited, self._lo_slack, ref - (math.pi + 1e-12))
            hi = np.where(self._limited, self._hi_slack, ref + (math.pi + 1e-12))
        first = lo + np.mod(q - lo, TWO_PI)  # the smallest representative >= lo
        count = np.maximum(np.floor((hi - first) / TWO_PI), 0.0)  # how many more fit below hi
        k = np.minimum(np.maximum(np.rint((ref - first) / TWO_PI), 0.0), count)
        return first + TWO_PI * k, (first <= hi).all(axis=-1)

    def _finish(self, pre: _Target, br: _Branches, limits: bool, verify: bool) -> list[IKSolution]:
        """Represent, filter by the limits, verify by forward kinematics and wrap up as IKSolutions."""
        if not br.q:
            return []
        q, ok = self._represent(np.array(br.q), pre.q_ref, limits)
        if ok.all():
            keep = list(range(len(br.q)))
        else:
            keep = [i for i, good in enumerate(ok.tolist()) if good]
            if not keep:
                return []
            q = q[keep]
        errors = [math.nan] * len(keep)
        if verify:
            poses = np.asarray(self._fk(q)).reshape(-1, 16)[:, :12]
            residual = np.abs(poses - pre.base_T_tool.reshape(16)[:12]).max(axis=1)
            errors = residual.tolist()
            worst = int(residual.argmax())
            if not errors[worst] <= VERIFY_TOL:
                raise IKVerificationError(
                    f"solve: the solution q = {np.array2string(q[worst], precision=17)} (branch "
                    f"{br.tags[keep[worst]]}, phi = {br.phi!r}) misses base_T_tool by {errors[worst]:.3g} "
                    f"(> {VERIFY_TOL:g}) in forward kinematics - a solver bug; please report the target:\n"
                    f"{np.array2string(pre.base_T_tool, precision=17)}")
        q.flags.writeable = False
        out = []
        for row, i in enumerate(keep):
            shoulder, elbow, wrist = br.tags[i]
            out.append(IKSolution(q=q[row], phi=br.phi, shoulder=shoulder, elbow=elbow, wrist=wrist,
                                  shoulder_singular=pre.shoulder_singular, elbow_singular=br.elbow_singular[i],
                                  wrist_singular=br.wrist_singular[i], error=errors[row]))
        return out

    # -- public API -----------------------------------------------------------------------------------

    def solve(self, base_T_tool: Any, phi: float, *, q_ref: Any = None, limits: bool = True,
              theta1: float | None = None, verify: bool = True) -> list[IKSolution]:
        """Every configuration reaching ``base_T_tool`` with redundancy parameter ``phi``.

        Args:
            base_T_tool: the target, the tool frame in the robot's base frame,
                (4, 4) rigid transform [m].
            phi: φ = q2 + q3 + q4 [rad] (see the module docstring).
            q_ref: the current joint coordinates [rad], shape (7,): each angle's
                representative mod 2π nearest to it is returned, and it fixes
                θ5 at a wrist singularity and θ1 at a shoulder singularity.
            limits: drop solutions outside the joint limits (after trying every
                representative mod 2π of each angle); an empty list means none
                is within the limits.
            theta1: q1 [rad] to use where the wrist centre is on the base axis
                (θ1 free); default ``q_ref[0]``, else 0. Ignored elsewhere.
            verify: check every solution by forward kinematics (``robot.tool_pose``)
                to ``VERIFY_TOL`` and record the residual in ``error``.

        Returns:
            Up to 8 solutions in branch order (shoulder, elbow, wrist; +1
            before −1). A shoulder whose link-3 end point is out of reach for
            this φ contributes none; a singular elbow or wrist gives one
            solution for both of its branches (tag 0).

        Raises:
            UnreachableError: no branch reaches the target with this φ (the
                message says by how much, and for which φ it is reachable).
            ValueError, TypeError: bad arguments.
            IKVerificationError: a solution failed the FK check (a bug).
        """
        if self._c is not None:
            r = self._call_c(base_T_tool, phi, q_ref, theta1, limits, verify)
            if r is not None:
                return self._c_solutions(r, _as_angle(phi, "solve", "phi"))
        target, phi_f, ref, t1 = self._check(base_T_tool, phi, q_ref, theta1, "solve")
        pre = self._prepare(target, t1, ref)
        br = self._branches(pre, phi_f)
        if not br.q:
            raise self._unreachable(pre, br)
        return self._finish(pre, br, limits, verify)

    def solve_arrays(self, base_T_tool: Any, phi: float, *, q_ref: Any = None, limits: bool = True,
                     theta1: float | None = None, verify: bool = True
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """``solve`` without the ``IKSolution`` objects: the lean call for loops and benchmarks.

        Same arguments, checks, errors and solutions (in the same order) as
        ``solve``; with the compiled closed form it is one C call and three new
        arrays (about 2.5 µs for all 8 branches of welding7, FK checks included).

        Returns:
            ``(q, branch, error, shoulder_singular)``: ``q`` (k, 7) [rad], one
            solution per row; ``branch`` (k, 3) int64, the tags (shoulder,
            elbow, wrist) per row, 0 marking a singular elbow or wrist;
            ``error`` (k,), the FK residuals (NaN without ``verify``);
            ``shoulder_singular``, whether θ1 was chosen, not solved. k = 0
            where no solution is within the limits.
        """
        if self._c is not None:
            r = self._c(base_T_tool, phi, q_ref, theta1, limits, verify)
            if r is not None and r[0] == 0:
                return r[1], r[2], r[3], r[4]
            r = self._call_c(base_T_tool, phi, q_ref, theta1, limits, verify)
            if r is not None:
                return r[1], r[2], r[3], r[4]
        sols = self.solve(base_T_tool, phi, q_ref=q_ref, limits=limits, theta1=theta1, verify=verify)
        q = np.array([s.q for s in sols]).reshape(len(sols), 7)
        branch = np.array([s.branch for s in sols], dtype=np.int64).reshape(len(sols), 3)
        error = np.array([s.error for s in sols], dtype=float)
        singular = bool(sols[0].shoulder_singular) if sols else self._shoulder_singular(base_T_tool, q_ref,
                                                                                         theta1)
        return q, branch, error, singular

    # -- the compiled path ----------------------------------------------------------------------------

    @staticmethod
    def _check(base_T_tool: Any, phi: Any, q_ref: Any, theta1: Any, func: str
               ) -> tuple[np.ndarray, float, np.ndarray | None, float | None]:
        """The arguments checked (errors naming them) and converted: target, phi, q_ref, theta1."""
        target = _as_target(base_T_tool, func)
        phi_f = _as_angle(phi, func, "phi")
        ref = None if q_ref is None else _as_q(q_ref, func, "q_ref")
        t1 = None if theta1 is None else _as_angle(theta1, func, "theta1")
        return target, phi_f, ref, t1

    def _shoulder_singular(self, base_T_tool: Any, q_ref: Any, theta1: Any) -> bool:
        target, _, ref, t1 = self._check(base_T_tool, 0.0, q_ref, theta1, "solve")
        return self._prepare(target, t1, ref).shoulder_singular

    def _call_c(self, base_T_tool: Any, phi: Any, q_ref: Any, theta1: Any, limits: bool,
                verify: bool) -> tuple[Any, ...] | None:
        """The C solver's result ``(0, q, branch, error, shoulder_singular)``, or an error raised.

        The C glue takes float64 arrays and real numbers as they are and returns
        None for anything else: then the arguments are checked here (raising
        the same errors as the numpy path) and converted. None where it
        declines even those (the numpy path then decides).
        """
        assert self._c is not None
        r = self._c(base_T_tool, phi, q_ref, theta1, limits, verify)
        if r is None:
            target, phi_f, ref, t1 = self._check(base_T_tool, phi, q_ref, theta1, "solve")
            r = self._c(target, phi_f, ref, t1, limits, verify)
            if r is None:
                return None
        if r[0] == 1:  # unreachable with this phi: the numpy path's message, with the C's distances
            target, phi_f, ref, t1 = self._check(base_T_tool, phi, q_ref, theta1, "solve")
            br = _Branches(phi=phi_f, excess=list(r[1]), outer=list(r[2]))
            raise self._unreachable(self._prepare(target, t1, ref), br)
        if r[0] == 2:
            _, q, branch, error, _ = r
            worst = int(np.argmax(error))
            target = _as_target(base_T_tool, "solve")
            raise IKVerificationError(
                f"solve: the solution q = {np.array2string(q[worst], precision=17)} (branch "
                f"{tuple(int(v) for v in branch[worst])}, phi = {_as_angle(phi, 'solve', 'phi')!r}) misses "
                f"base_T_tool by {error[worst]:.3g} (> {VERIFY_TOL:g}) in forward kinematics - a solver bug; "
                f"please report the target:\n{np.array2string(target, precision=17)}")
        return r

    @staticmethod
    def _c_solutions(r: tuple[Any, ...], phi: float) -> list[IKSolution]:
        """``IKSolution`` objects from the C solver's arrays (q made read-only, as the numpy path's)."""
        _, q, branch, error, singular = r
        q.flags.writeable = False
        out = []
        for row, (sh, el, wr), err in zip(q, branch.tolist(), error.tolist(), strict=True):
            # What IKSolution(...) makes, without the frozen dataclass's per-field __init__ (3x faster).
            sol = _new_object(IKSolution)
            sol.__dict__.update(q=row, phi=phi, shoulder=sh, elbow=el, wrist=wr, shoulder_singular=singular,
                                elbow_singular=el == 0, wrist_singular=wr == 0, error=err, score=None)
            out.append(sol)
        return out

    def best_phi(self, base_T_tool: Any, criterion: str = "closest", *, q_ref: Any = None, limits: bool = True,
                 weights: Any = None, grid: int = 72, xtol: float = 1e-9, theta1: float | None = None) -> IKSolution:
        """The solution over all φ (and branches) that is best by ``criterion``.

        φ is sampled over the intervals that reach the wrist centre (``grid``
        points per 2π, at least 8 per interval), every branch of every sample
        scored, and the best sample refined by golden-section search on its
        branch between its neighbouring samples. A local refinement: the
        global optimum is found to the grid's resolution.

        Args:
            base_T_tool: the target, (4, 4) rigid transform, tool in base frame [m].
            criterion: ``"closest"``: least weighted joint distance to ``q_ref``
                (as ``closest``); ``"manipulability"``: largest
                sqrt(det(J Jᵀ)) of ``robot.jacobian`` (needs a robot);
                ``"limits"``: largest minimum over joints of the normalised
                distance to the limits, min(q − lower, upper − q)/(upper − lower)
                (joints without two finite limits ignored).
            q_ref: current joint coordinates [rad], shape (7,); required for
                ``"closest"``, otherwise used as in ``solve``.
            limits: only consider configurations within the joint limits.
            weights: per-joint weights for ``"closest"``, shape (7,).
            grid: samples per 2π of φ (>= 8).
            xtol: golden-section tolerance on φ [rad].
            theta1: as in ``solve``.

        Returns:
            The best solution, verified by FK, with ``score`` set (for
            ``"closest"`` the weighted distance [rad], smaller is better;
            otherwise larger is better).

        Raises:
            UnreachableError: no φ reaches the target (the message says by how much).
            JointLimitError: no sampled φ gives a configuration within the limits.
            ValueError: bad arguments (unknown criterion, missing q_ref, no robot for manipulability).
        """
        if criterion not in CRITERIA:
            raise ValueError(f"best_phi: criterion is {criterion!r}, expected one of {', '.join(map(repr, CRITERIA))}")
        target = _as_target(base_T_tool, "best_phi")
        ref = None if q_ref is None else _as_q(q_ref, "best_phi", "q_ref")
        if criterion == "closest" and ref is None:
            raise ValueError("best_phi: criterion 'closest' needs q_ref, the current joint coordinates (7,) [rad]")
        if criterion == "manipulability" and self.robot is None:
            raise ValueError("best_phi: criterion 'manipulability' needs a loaded robot (its jacobian), got None")
        if isinstance(grid, bool) or not isinstance(grid, int) or grid < 8:
            raise ValueError(f"best_phi: grid is {grid!r}, expected an integer >= 8 (samples per 2π of phi)")
        if not (isinstance(xtol, (int, float)) and xtol > 0):
            raise ValueError(f"best_phi: xtol is {xtol!r}, expected a positive tolerance on phi [rad]")
        w = np.ones(7) if weights is None else np.asarray(weights, dtype=float)
        if w.shape != (7,) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f"best_phi: weights is {weights!r}, expected 7 finite non-negative numbers")
        t1 = None if theta1 is None else _as_angle(theta1, "best_phi", "theta1")
        pre = self._prepare(target, t1, ref)
        intervals = _merge([iv for ivs in self._feasible(pre).values() for iv in ivs])
        if not intervals:
            raise self._unreachable(pre, self._branches(pre, 0.0), any_phi=True)
        phis, brackets = [], []
        for lo, hi in intervals:
            n = max(8, math.ceil(grid * (hi - lo) / TWO_PI))
            step = (hi - lo) / n
            for i in range(n):
                centre = lo + (i + 0.5) * step
                phis.append(centre)
                brackets.append((max(lo, centre - step), min(hi, centre + step)))
        # Score every branch of every sample in one batch.
        rows, owner, tags = [], [], []
        c = self._c
        if c is not None:  # the C closed form: rows already represented and within the limits
            blocks = []
            for k, phi in enumerate(phis):
                r = c(target, phi, ref, t1, limits, False)
                if r[0] == 0 and len(r[1]):
                    blocks.append(r[1])
                    owner += [k] * len(r[1])
                    tags += [tuple(b) for b in r[2].tolist()]
            scores = np.full(len(owner), -np.inf)
            if blocks:
                scores[:] = self._score(np.concatenate(blocks), criterion, ref, w)
        else:
            for k, phi in enumerate(phis):
                br = self._branches(pre, phi)
                rows += br.q
                owner += [k] * len(br.q)
                tags += br.tags
            scores = np.full(len(rows), -np.inf)
            if rows:
                q, ok = self._represent(np.array(rows), ref, limits)
                if ok.any():
                    scores[ok] = self._score(q[ok], criterion, ref, w)
        if not np.isfinite(scores).any():
            raise JointLimitError(f"best_phi: base_T_tool is reachable for phi in {_fmt_intervals(intervals)} rad, "
                                  f"but no sampled phi ({len(phis)} samples) gives a configuration within the joint "
                                  "limits; try limits=False or a finer grid")
        best = int(np.argmax(scores))
        tag = tags[best]
        best_phi_value, best_score = phis[owner[best]], float(scores[best])

        def f(x: float) -> float:
            if c is not None:
                r = c(target, x, ref, t1, limits, False)
                if r[0] != 0:
                    return -math.inf
                found = [i for i, b in enumerate(r[2].tolist()) if tuple(b) == tag]
                return float(self._score(r[1][found[:1]], criterion, ref, w)[0]) if found else -math.inf
            br = self._branches(pre, x)
            if tag not in br.tags:
                return -math.inf
            q, ok = self._represent(np.array([br.q[br.tags.index(tag)]]), ref, limits)
            return float(self._score(q, criterion, ref, w)[0]) if ok[0] else -math.inf

        # Golden-section refinement on that branch between the neighbouring samples.
        a, b = brackets[owner[best]]
        golden = (math.sqrt(5.0) - 1.0) / 2.0
        xc, xd = b - golden * (b - a), a + golden * (b - a)
        fc, fd = f(xc), f(xd)
        while b - a > xtol:
            if fc >= fd:
                b, xd, fd = xd, xc, fc
                xc = b - golden * (b - a)
                fc = f(xc)
            else:
                a, xc, fc = xc, xd, fd
                xd = a + golden * (b - a)
                fd = f(xd)
        for x, fx in ((xc, fc), (xd, fd)):
            if fx > best_score:
                best_phi_value, best_score = x, fx
        if c is not None:
            r = self._call_c(target, best_phi_value, ref, t1, limits, True)
            sols = [] if r is None else self._c_solutions(r, best_phi_value)
        else:
            sols = self._finish(pre, self._branches(pre, best_phi_value), limits, verify=True)
        chosen = [s for s in sols if s.branch == tag] or sols
        values = self._score(np.array([s.q for s in chosen]), criterion, ref, w)
        i = int(np.argmax(values))
        score = math.sqrt(max(-float(values[i]), 0.0)) if criterion == "closest" else float(values[i])
        return replace(chosen[i], score=score)

    def feasible_phi(self, base_T_tool: Any, *, theta1: float | None = None,
                     q_ref: Any = None) -> dict[int, list[tuple[float, float]]]:
        """The φ intervals [rad] within (−π, π] that reach the target, per shoulder (+1, −1), ignoring limits.

        The end of link 3 is ``W − a4 (cos Φ, sin Φ)`` in the arm plane, so its
        distance from o1 is in ``[|a2 − a3|, a2 + a3]`` exactly when
        cos(Φ − β) lies between two bounds (β the in-plane direction of the
        wrist centre W): one or two arcs of φ.

        Args:
            base_T_tool: the target, (4, 4), tool in base frame [m].
            theta1: as in ``solve`` (only matters on the base axis).
            q_ref: as in ``solve``.
        """
        target = _as_target(base_T_tool, "feasible_phi")
        ref = None if q_ref is None else _as_q(q_ref, "feasible_phi", "q_ref")
        t1 = None if theta1 is None else _as_angle(theta1, "feasible_phi", "theta1")
        return self._feasible(self._prepare(target, t1, ref))

    # -- internals ------------------------------------------------------------------------------------

    def _feasible(self, pre: _Target) -> dict[int, list[tuple[float, float]]]:
        g = self.geometry
        r_in, r_out = abs(g.a2 - g.a3), g.a2 + g.a3
        tol = self._reach_tol
        out: dict[int, list[tuple[float, float]]] = {}
        for si, shoulder in enumerate((1, -1)):
            u, v = pre.u[si], pre.v
            big_r = math.hypot(u, v)
            if g.a4 <= tol or big_r <= tol:  # the link-3 end point's distance does not depend on φ
                dist = g.a4 if big_r <= tol else big_r
                out[shoulder] = [(-math.pi, math.pi)] if r_in - tol <= dist <= r_out + tol else []
                continue
            denom = 2.0 * g.a4 * big_r
            c_lo = (big_r ** 2 + g.a4 ** 2 - (r_out + tol) ** 2) / denom  # need cos(Φ − β) >= c_lo
            c_hi = (big_r ** 2 + g.a4 ** 2 - max(r_in - tol, 0.0) ** 2) / denom  # and cos(Φ − β) <= c_hi
            if c_lo > 1.0 or c_hi < -1.0 or c_lo > c_hi:
                out[shoulder] = []
                continue
            outer = math.acos(max(-1.0, min(1.0, c_lo)))
            inner = math.acos(max(-1.0, min(1.0, c_hi)))
            out[shoulder] = _arcs(math.atan2(v, u) - self._off234, inner, outer)
        return out

    def _score(self, q: np.ndarray, criterion: str, ref: np.ndarray | None, w: np.ndarray) -> np.ndarray:
        """Criterion values of configurations (N, 7), larger is better (closest: minus the squared distance)."""
        g = self.geometry
        if criterion == "closest":
            assert ref is not None
            return -np.sum(w * (q - ref) ** 2, axis=-1)
        if criterion == "limits":
            lim = self._limited
            if not lim.any():
                return np.zeros(q.shape[0])
            span = (g.upper - g.lower)[lim]
            return (np.minimum(q[:, lim] - g.lower[lim], g.upper[lim] - q[:, lim]) / span).min(axis=-1)
        assert self.robot is not None
        if self.p is None or self._bound:
            jac = np.asarray(self.robot.jacobian(q))
        else:
            jac = np.asarray(self.robot.jacobian(q, np.broadcast_to(self.p, (q.shape[0], self.p.shape[0]))))
        jac = jac.reshape(-1, 6, 7)
        return np.sqrt(np.maximum(np.linalg.det(jac @ np.swapaxes(jac, -1, -2)), 0.0))

    def _unreachable(self, pre: _Target, br: _Branches, any_phi: bool = False) -> UnreachableError:
        g = self.geometry
        w = pre.w
        dist = math.hypot(math.hypot(w[0], w[1]), w[2] - g.d1)
        r_min, r_max = g.reach
        wrist_excess = max(dist - r_max, r_min - dist, 0.0)
        base_w = (g.base_T_link0 @ np.array([w[0], w[1], w[2], 1.0]))[:3]
        where = f"wrist centre ({base_w[0]:.4f}, {base_w[1]:.4f}, {base_w[2]:.4f}) m (base frame)"
        func = "best_phi" if any_phi else "solve"
        if wrist_excess > self._reach_tol:
            if dist > r_max:
                why = (f"the {where} is {wrist_excess:.4f} m outside the reachable sphere: its distance from the "
                       f"shoulder point o1 (on the axis of joint 2) is {dist:.4f} m > a2 + a3 + a4 = {r_max:.4f} m")
            else:
                why = (f"the {where} is {wrist_excess:.4f} m inside the unreachable core: its distance from the "
                       f"shoulder point o1 (on the axis of joint 2) is {dist:.4f} m < {r_min:.4f} m")
            return UnreachableError(f"{func}: base_T_tool is not reachable with any phi: {why}",
                                    phi=None if any_phi else br.phi, excess={} if any_phi else
                                    {1 - 2 * s: br.excess[s] for s in range(2)},
                                    wrist_excess=wrist_excess, feasible_phi={1: [], -1: []})
        feasible = self._feasible(pre)
        parts = []
        for s in range(2):
            side = (f"beyond a2 + a3 = {g.a2 + g.a3:.4f} m" if br.outer[s]
                    else f"inside |a2 - a3| = {abs(g.a2 - g.a3):.4f} m")
            parts.append(f"shoulder {1 - 2 * s:+d}: the end of link 3 is {br.excess[s]:.4f} m {side}")
        reach = "; ".join(f"shoulder {sh:+d}: {_fmt_intervals(iv)}" for sh, iv in feasible.items())
        return UnreachableError(
            f"solve: base_T_tool is not reachable with phi = {br.phi:.6g} rad ({math.degrees(br.phi):.3f}°): "
            f"{'; '.join(parts)}; the {where} is reachable for phi in [rad] {reach}",
            phi=br.phi, excess={1 - 2 * s: br.excess[s] for s in range(2)}, wrist_excess=0.0, feasible_phi=feasible)


_new_object = object.__new__


def _dot(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]



# ---------------------------------------------------------------------------
# Module-level convenience: one solver per robot (and parameter vector), cached.

_solvers: weakref.WeakKeyDictionary[Any, dict[tuple[float, ...] | None, AnalyticIK]] = weakref.WeakKeyDictionary()


def _solver(robot: Robot | AnalyticIK | Geometry, p: Any = None) -> AnalyticIK:
    if p is None:
        try:
            return _solvers[robot][None]  # the common case first: a robot seen before
        except (KeyError, TypeError):
            pass
    if isinstance(robot, AnalyticIK):
        return robot
    if isinstance(robot, Geometry):
        return AnalyticIK(None, geometry=robot)
    if not hasattr(robot, "manifest"):
        raise TypeError(f"solve: robot is {type(robot).__name__}, expected a loaded armgen Robot (e.g. "
                        "armgen.runtime.load('welding7')), an AnalyticIK or a Geometry")
    key = None if p is None else tuple(float(v) for v in np.asarray(p, dtype=float).reshape(-1))
    per_robot = _solvers.setdefault(robot, {})
    if key not in per_robot:
        per_robot[key] = AnalyticIK(robot, p=p)
    return per_robot[key]


def solve(robot: Robot | AnalyticIK | Geometry, base_T_tool: Any, phi: float, *, q_ref: Any = None,
          limits: bool = True, theta1: float | None = None, verify: bool = True, p: Any = None) -> list[IKSolution]:
    """Every solution for ``base_T_tool`` with redundancy parameter φ; see ``AnalyticIK.solve``.

    Args:
        robot: a loaded welding7-type ``Robot`` (verified with its ``tool_pose``),
            an ``AnalyticIK``, or a ``Geometry`` (verified by the numpy DH product).
        base_T_tool: the target, (4, 4) rigid transform, tool in base frame [m].
        phi: φ = q2 + q3 + q4 [rad].
        q_ref, limits, theta1, verify: see ``AnalyticIK.solve``.
        p: a parametric build's parameter vector.
    """
    return _solver(robot, p).solve(base_T_tool, phi, q_ref=q_ref, limits=limits, theta1=theta1, verify=verify)


def solve_arrays(robot: Robot | AnalyticIK | Geometry, base_T_tool: Any, phi: float, *, q_ref: Any = None,
                 limits: bool = True, theta1: float | None = None, verify: bool = True,
                 p: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """``solve`` as arrays ``(q (k, 7), branch (k, 3), error (k,), shoulder_singular)``; see
    ``AnalyticIK.solve_arrays``. The fast call: about 3 µs for all branches with the compiled solver."""
    return _solver(robot, p).solve_arrays(base_T_tool, phi, q_ref=q_ref, limits=limits, theta1=theta1,
                                          verify=verify)


def best_phi(robot: Robot | AnalyticIK | Geometry, base_T_tool: Any, criterion: str = "closest", *,
             q_ref: Any = None, limits: bool = True, weights: Any = None, grid: int = 72, xtol: float = 1e-9,
             theta1: float | None = None, p: Any = None) -> IKSolution:
    """The best solution over φ by ``criterion``; see ``AnalyticIK.best_phi``."""
    return _solver(robot, p).best_phi(base_T_tool, criterion, q_ref=q_ref, limits=limits, weights=weights,
                                      grid=grid, xtol=xtol, theta1=theta1)
