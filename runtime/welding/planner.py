"""Seam → joint trajectory: Cartesian path, time scaling, IK per sample, checks; and its execution in the simulator.

``plan(robot, seam)`` turns one or more ``seams.Seam`` into a joint
trajectory sampled at the control rate, ready for ``sim.simulate``:

1. **Segments.** Per seam: the approach (straight down the torch axis onto
   the start point), one weld segment per piece of the seam (a line of a
   polyline, an arc, the circle), a reorientation at each polyline corner
   (the tip stays on the corner point while the torch turns to the next
   piece's travel direction, about the tip), and the retract (back up the
   torch axis). Between seams, a joint-space transit. Segment labels:
   ``approach``, ``weld`` (the pieces and the corners), ``retract``,
   ``transit``.
2. **Time scaling**, per segment, rest to rest: a trapezoidal speed profile
   whose ramps are smoothed (the speed follows 3x² − 2x³ over a ramp of
   ``T_a = 1.5 v / a``), so the path acceleration is continuous, zero at the
   segment ends and at most ``a``. Weld pieces cruise at the seam's travel
   speed, moves at their speed, corners at ``max_angular_speed``; the
   duration is rounded up to whole samples by lengthening the ramps (the
   cruise speed stays exact). So every reference point is a sample, reached
   at rest, and the woven path passes through it (the weave is zero there).
   Transits (``transit_timing="topp"``, the default) are timed time-optimally
   instead, under the joint velocity and acceleration bounds and
   ``transit_torque_scale`` × each joint's effort limit, with the torques from
   the generated dynamics (``armgen.runtime.motion.topp``, TOPP-RA); where
   that cannot be done (gravity alone over the torque bound, a robot without
   dynamics), and with ``transit_timing="quintic"``, a quintic in time over
   the straight joint path, its duration from the speed and acceleration
   bounds alone.
3. **Poses** per sample: ``base_T_tool`` from the seam geometry (the woven
   tip position; the orientation from the travel direction, the surface
   normal and the torch angles, see ``seams``).
4. **IK**, keeping one branch. Knots every ``knot_period`` seconds (and at
   every segment end) are solved one after the other with ``ik.solve``
   (task ``"pose"``, no restarts), each warm-started from the previous
   knot moved along the self-motion by an explicit null-space pull towards
   ``q_rest``: ``q̇_null = k (I − J⁺J)(q_rest − q)``, ``k = null_gain``
   [1/s]. The pull is applied here, once per knot, rather than inside the
   solver (whose pull acts per iteration and would make the posture depend
   on the iteration count, i.e. jitter). Between knots the joint path is a
   cubic Hermite interpolant (knot velocities ``J⁺ẋ + q̇_null``), and every
   sample is then corrected onto its exact pose by one batched
   ``ik.solve`` call warm-started from the interpolant (a minimum-norm
   correction of ~1e-7 rad, so the posture stays smooth). A 20 s plan at
   5 kHz (100 000 samples) takes well under a second.
5. **Checks**, refusing with ``PlanningError`` at the first bad sample:
   unreachable (out of reach, or reachable only outside the joint limits),
   a joint within ``limit_margin`` of a limit, the wrist within
   ``wrist_margin`` of its singularity (welding7-type arms: joint 6 at
   ±90°, where joints 5 and 7 align and, links 5-6 being massless, the mass
   matrix is singular), or a branch flip (a joint step between samples above
   ``flip_threshold``). Joint speeds and accelerations (finite differences of
   the samples) above ``velocity_scale`` × each joint's velocity limit or
   ``max_joint_acceleration`` slow the offending segment down (all its
   speeds ÷ k, accelerations ÷ k², so its duration × k) and the plan is
   redone, up to ``max_retime`` times; ``retime=False`` refuses instead.

For welding7 the redundancy (the self-motion, φ = q2 + q3 + q4) keeps the
posture near ``q_rest`` and away from the limits, but it cannot move the
wrist away from its singularity: along the self-motion joint 1 and the wrist
centre stay fixed and only q2..q5 change, so q6 and q7 are set by the tool
pose alone (sin q6 is the torch axis component across the arm plane). The
wrist margin is therefore a property of the seam's placement and torch
angles, checked and refused, not optimised.

Running a plan through the simulator and scoring it is ``armgen.runtime.welding.execution``
(``execute(robot, plan, rate=...)``).

Frames and units: ``base_T_tool`` is the tool frame in the robot's base
frame; positions [m], angles [rad], times [s]; messages give millimetres.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..core.robot import Robot
from ..kinematics import ik, ik_analytic
from ..kinematics.ik_analytic import Geometry, IKError
from ..motion import topp
from .seams import Seam

__all__ = ["Plan", "PlannerConfig", "PlanningError", "Segment", "plan"]

LABELS = ("approach", "weld", "retract", "transit")
TRANSIT_TIMINGS = ("topp", "quintic")


class PlanningError(ValueError):
    """A seam cannot be planned; the message names the first bad sample, its time and its position on the seam.

    Attributes:
        index: the sample index (at the plan's rate), or None when no sample is involved.
        time: the sample's time from the plan start [s].
        seam: the seam's name.
        label: the segment label (``approach``, ``weld``, ``retract``, ``transit``).
        seam_position: arc length along the seam centreline from the seam start [m].
        position: the planned tool tip, base frame [m], shape (3,).
        reason: ``"unreachable"``, ``"joint-limit"``, ``"wrist-singularity"``, ``"branch-flip"``,
            ``"joint-speed"``, ``"joint-acceleration"``, ``"start"`` or ``"too-long"`` (over
            ``MAX_PLAN_SAMPLES``).
        joint: the joint concerned (0-based), or None.
    """

    def __init__(self, message: str, *, index: int | None = None, time: float | None = None, seam: str = "",
                 label: str = "", seam_position: float | None = None, position: np.ndarray | None = None,
                 reason: str = "", joint: int | None = None) -> None:
        super().__init__(message)
        self.index, self.time, self.seam, self.label = index, time, seam, label
        self.seam_position, self.position, self.reason, self.joint = seam_position, position, reason, joint


@dataclass(frozen=True)
class PlannerConfig:
    """How to plan. SI units: m, rad, s.

    Attributes:
        rate: sampling rate of the plan [Hz] (the control rate it is meant for).
        velocity_scale: fraction of each joint's velocity limit (``robot.joints[i].velocity``) allowed.
        max_joint_acceleration: joint acceleration bound [rad/s² or m/s²], one value or one per joint.
        max_linear_acceleration: path acceleration of the tool tip on lines, arcs and moves [m/s²].
        max_angular_speed, max_angular_acceleration: torch reorientation at polyline corners [rad/s, rad/s²].
        knot_period: time between the sequentially solved IK knots [s].
        null_gain: null-space pull towards ``q_rest`` [1/s] (0: none; the posture then drifts freely).
        q_rest: the preferred posture (n,) [rad]; None: each seam's start configuration.
        q_start: the configuration to start the first seam from (n,) [rad] (solved onto the first pose
            from there); None: chosen (see ``plan``).
        limit_margin: required distance from every joint limit [rad or m].
        wrist_margin: required distance of the wrist joint from its singular angle [rad] (welding7-type arms).
        flip_threshold: a joint step between consecutive samples above ``max(flip_threshold,
            2 · v_max,i / rate)`` is a branch flip [rad].
        retime: slow segments down where joint speeds or accelerations exceed the bounds (else refuse).
        max_retime: how many times the plan may be redone with slower segments.
        tolerance: IK residual tolerance (m and rad together, see ``ik.solve``).
        transit_scale: fraction of the speed and acceleration bounds used by joint-space transits.
        transit_timing: ``"topp"``: transits time-optimal under those bounds and the torque bound below
            (falling back to ``"quintic"`` with a note where that cannot be done); ``"quintic"``: a quintic
            in time whose duration the speed and acceleration bounds give (torques not considered).
        transit_torque_scale: fraction of each joint's effort limit a ``"topp"`` transit may use (the rest is
            the feedback controller's margin).
        topp_points_per_radian: grid points of a ``"topp"`` transit per radian of its largest joint change
            (at least 50, at most 1000).
    """

    rate: float = 5000.0
    velocity_scale: float = 1.0
    max_joint_acceleration: float | tuple[float, ...] = 10.0
    max_linear_acceleration: float = 0.5
    max_angular_speed: float = 1.0
    max_angular_acceleration: float = 2.0
    knot_period: float = 0.004
    null_gain: float = 1.0
    q_rest: tuple[float, ...] | None = None
    q_start: tuple[float, ...] | None = None
    limit_margin: float = math.radians(5.0)
    wrist_margin: float = math.radians(20.0)
    flip_threshold: float = 0.05
    retime: bool = True
    max_retime: int = 4
    tolerance: float = 1e-10
    transit_scale: float = 0.5
    transit_timing: str = "topp"
    transit_torque_scale: float = 0.8
    topp_points_per_radian: float = 100.0

    def __post_init__(self) -> None:
        if self.transit_timing not in TRANSIT_TIMINGS:
            raise ValueError(f"PlannerConfig.transit_timing: expected one of {', '.join(TRANSIT_TIMINGS)}, "
                             f"got {self.transit_timing!r}")
        for name in ("rate", "velocity_scale", "max_linear_acceleration", "max_angular_speed",
                     "max_angular_acceleration", "knot_period", "flip_threshold", "tolerance", "transit_scale",
                     "transit_torque_scale", "topp_points_per_radian"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise ValueError(f"PlannerConfig.{name}: expected a positive number, got {value!r}")
        for name in ("null_gain", "limit_margin", "wrist_margin"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0:
                raise ValueError(f"PlannerConfig.{name}: expected a number >= 0, got {value!r}")
        acc = np.atleast_1d(np.asarray(self.max_joint_acceleration, dtype=float))
        if acc.ndim != 1 or not np.all(np.isfinite(acc)) or np.any(acc <= 0):
            raise ValueError(f"PlannerConfig.max_joint_acceleration: expected a positive number or one per joint, "
                             f"got {self.max_joint_acceleration!r}")
        if not isinstance(self.max_retime, int) or self.max_retime < 0:
            raise ValueError(f"PlannerConfig.max_retime: expected an integer >= 0, got {self.max_retime!r}")


@dataclass(frozen=True)
class Segment:
    """One segment of a plan.

    Attributes:
        label: ``approach``, ``weld``, ``retract`` or ``transit``.
        kind: ``move`` (approach/retract), ``line``, ``arc``, ``corner`` (reorientation about the tip) or ``transit``.
        seam: index of the seam in ``Plan.seams``.
        piece: index of the seam piece (weld lines and arcs), else -1.
        start, stop: first and last sample index (inclusive; consecutive segments share their boundary sample).
        t0, t1: start and end time [s].
        length: path length [m] (corner: rotation angle [rad]; transit: largest joint change [rad]).
        speed: cruise speed [m/s] (corner: [rad/s]; transit: peak joint speed [rad/s]).
        slowdown: retiming factor (1: as asked; k: its duration × k, speeds ÷ k).
    """

    label: str
    kind: str
    seam: int
    piece: int
    start: int
    stop: int
    t0: float
    t1: float
    length: float
    speed: float
    slowdown: float = 1.0


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned weld: the joint trajectory at ``rate`` and the Cartesian reference it realises.

    Attributes:
        robot: the robot's name.
        rate: sampling rate [Hz]; sample k is at ``t[k] = k / rate``.
        t: sample times [s], (K,).
        q, qd, qdd: joint positions [rad], speeds [rad/s] and accelerations [rad/s²], (K, n); speeds and
            accelerations are the central differences of ``q`` (zero at the first and last sample, where the
            plan is at rest).
        base_T_tool: the reference tool poses, (K, 4, 4); ``tool_pose(q[k])`` matches it to the IK tolerance.
        centre: the seam centreline point of each sample [m], (K, 3) (moves and transits: the tool tip).
        s: arc length along the seam centreline from the seam start [m], (K,) (0 on the approach, the seam
            length on the retract).
        segment: segment index of each sample, (K,) (a boundary sample belongs to the earlier segment).
        segments: the segments in order.
        seams: the seams planned.
        q_rest: the posture the null-space pull aimed at, per seam, (S, n).
        planning_time: wall time of ``plan`` [s].
        passes: how many times the samples were computed (1 + retimings).
        notes: what the planner changed (slowed segments).
    """

    robot: str
    rate: float
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    base_T_tool: np.ndarray
    centre: np.ndarray
    s: np.ndarray
    segment: np.ndarray
    segments: tuple[Segment, ...]
    seams: tuple[Seam, ...]
    q_rest: np.ndarray
    planning_time: float = 0.0
    passes: int = 1
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def duration(self) -> float:
        """Plan duration [s]."""
        return float(self.t[-1])

    @property
    def positions(self) -> np.ndarray:
        """Planned tool tip positions [m], base frame, (K, 3)."""
        return self.base_T_tool[:, :3, 3]

    @property
    def labels(self) -> np.ndarray:
        """Segment label of every sample, (K,) strings."""
        names = np.array([seg.label for seg in self.segments])
        return names[self.segment]

    def mask(self, label: str, seam: int | None = None) -> np.ndarray:
        """Samples of segments with ``label`` (and of seam ``seam`` if given), (K,) bool; boundary samples
        shared with a neighbouring segment of that label are included."""
        out = np.zeros(self.t.shape[0], dtype=bool)
        for seg in self.segments:
            if seg.label == label and (seam is None or seg.seam == seam):
                out[seg.start:seg.stop + 1] = True
        return out

    def reference_indices(self, seam: int = 0) -> np.ndarray:
        """Sample indices at which the seam's reference points are reached (piece ends), (P,)."""
        pieces = [seg for seg in self.segments if seg.seam == seam and seg.kind in ("line", "arc")]
        return np.array([pieces[0].start] + [seg.stop for seg in pieces])

    def max_joint_step(self) -> np.ndarray:
        """Largest |q[k+1] − q[k]| per joint [rad], (n,)."""
        return np.max(np.abs(np.diff(self.q, axis=0)), axis=0)

    def speed_ratio(self, robot: Robot) -> np.ndarray:
        """Peak |q̇| over each joint's velocity limit, (n,)."""
        vmax = np.array([j.velocity for j in robot.joints])
        return np.max(np.abs(self.qd), axis=0) / vmax

    def at_rate(self, rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The trajectory at another rate: ``(indices_or_times, t, q, qd, qdd)``.

        Where ``self.rate / rate`` is a whole number the samples are taken as they are (every m-th; the first
        array is their indices); otherwise q is interpolated by cubic Hermite (with qd), qd and qdd linearly,
        and the first array is the fractional sample positions.
        """
        ratio = self.rate / rate
        if abs(ratio - round(ratio)) < 1e-6 * ratio and round(ratio) >= 1:
            idx = np.arange(0, self.t.shape[0], round(ratio))
            return idx, self.t[idx], self.q[idx], self.qd[idx], self.qdd[idx]
        t = np.arange(0.0, self.duration + 0.5 / rate, 1.0 / rate)
        t = t[t <= self.duration + 1e-12]
        x = np.clip(t * self.rate, 0.0, self.t.shape[0] - 1.0)
        k = np.minimum(np.floor(x).astype(int), self.t.shape[0] - 2)
        u = (x - k)[:, None]
        h = 1.0 / self.rate
        q = _hermite(self.q[k], self.qd[k], self.q[k + 1], self.qd[k + 1], u, h)
        qd = (1 - u) * self.qd[k] + u * self.qd[k + 1]
        qdd = (1 - u) * self.qdd[k] + u * self.qdd[k + 1]
        return x, t, q, qd, qdd

    def summary(self) -> str:
        """A few lines: duration, samples, segments, planning time, notes."""
        lines = [f"plan for {self.robot}: {self.duration:.3f} s at {self.rate:g} Hz ({self.t.shape[0]} samples), "
                 f"{len(self.segments)} segments, planned in {self.planning_time:.2f} s ({self.passes} pass(es))"]
        for seg in self.segments:
            unit = ("rad", "rad/s") if seg.kind in ("corner", "transit") else ("mm", "mm/s")
            scale = 1.0 if unit[0] == "rad" else 1e3
            slow = f", slowed ×{seg.slowdown:.3g}" if seg.slowdown > 1 else ""
            lines.append(f"  {seg.label:8s} {seg.kind:7s} {seg.t0:8.3f}-{seg.t1:8.3f} s  "
                         f"{seg.length * scale:9.3f} {unit[0]} at {seg.speed * scale:8.3f} {unit[1]}{slow}")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


# ---------------------------------------------------------------------------
# Time scaling


def _profile(length: float, speed: float, accel: float, rate: float) -> tuple[int, float, float]:
    """Rest-to-rest smoothed trapezoid over ``length`` at most ``speed`` and ``accel``: (steps, v, T_a).

    The duration is rounded up to ``steps / rate`` by lengthening the ramps, so the cruise speed ``v`` is kept
    (unless there is no cruise: then ``T_a`` is half the duration and ``v`` the peak speed).
    """
    v = speed
    ramp = 1.5 * v / accel
    if v * ramp > length:  # no cruise: two ramps of length v T_a / 2 each
        v = math.sqrt(length * accel / 1.5)
        ramp = 1.5 * v / accel
    total = ramp + length / v
    steps = max(1, math.ceil(total * rate - 1e-9))
    total = steps / rate
    ramp = total - length / v
    if ramp > total / 2:
        ramp = total / 2
        v = length / (total - ramp)
    return steps, v, ramp


def _progress(tau: np.ndarray, length: float, v: float, ramp: float) -> np.ndarray:
    """Path parameter at times ``tau`` of a ``_profile`` (speed v(3x² − 2x³) on the ramps)."""
    total = ramp + length / v
    x = np.clip(tau / ramp, 0.0, 1.0)
    up = v * ramp * (x**3 - 0.5 * x**4)
    y = np.clip((total - tau) / ramp, 0.0, 1.0)
    down = length - v * ramp * (y**3 - 0.5 * y**4)
    return np.where(tau <= ramp, up, np.where(tau >= total - ramp, down, 0.5 * v * ramp + v * (tau - ramp)))


def _quintic(x: np.ndarray) -> np.ndarray:
    return x**3 * (10.0 - 15.0 * x + 6.0 * x * x)


def _hermite(q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray, u: np.ndarray, h: float | np.ndarray
             ) -> np.ndarray:
    u2, u3 = u * u, u * u * u
    return ((2 * u3 - 3 * u2 + 1) * q0 + (u3 - 2 * u2 + u) * h * v0 + (-2 * u3 + 3 * u2) * q1
            + (u3 - u2) * h * v1)


# ---------------------------------------------------------------------------
# Rotations


def _log(r: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix (3,) [rad]."""
    cos = max(-1.0, min(1.0, 0.5 * (float(np.trace(r)) - 1.0)))
    angle = math.acos(cos)
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-9:
        return 0.5 * w
    if math.pi - angle < 1e-6:  # near a half turn: the axis from the symmetric part
        axis = np.sqrt(np.maximum(np.diag(r) + 1.0, 0.0) / 2.0)
        k = int(np.argmax(axis))
        axis[np.arange(3) != k] = (r[k] + r[:, k])[np.arange(3) != k] / (4.0 * axis[k])
        return angle * axis / np.linalg.norm(axis)
    return angle * w / (2.0 * math.sin(angle))


def _exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrices of rotation vectors (N, 3) → (N, 3, 3)."""
    angle = np.linalg.norm(w, axis=1)
    safe = np.where(angle > 1e-12, angle, 1.0)
    k = w / safe[:, None]
    kx = np.zeros((w.shape[0], 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx = kx - np.swapaxes(kx, 1, 2)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def _twists(poses: np.ndarray, rate: float) -> np.ndarray:
    """Tool twists (v; ω) in base axes [m/s, rad/s] by central differences of a pose sequence, (K, 6)."""
    out = np.zeros((poses.shape[0], 6))
    p, r = poses[:, :3, 3], poses[:, :3, :3]
    out[1:-1, :3] = (p[2:] - p[:-2]) * (rate / 2.0)
    dr = (r[2:] - r[:-2]) * (rate / 2.0)
    wx = dr @ np.swapaxes(r[1:-1], 1, 2)  # Ṙ Rᵀ = [ω]×
    out[1:-1, 3] = 0.5 * (wx[:, 2, 1] - wx[:, 1, 2])
    out[1:-1, 4] = 0.5 * (wx[:, 0, 2] - wx[:, 2, 0])
    out[1:-1, 5] = 0.5 * (wx[:, 1, 0] - wx[:, 0, 1])
    return out


# ---------------------------------------------------------------------------
# Segments and samples


@dataclass
class _Spec:
    """A segment before sampling: what it does and its speed bounds (before ``slowdown``)."""

    label: str
    kind: str
    seam: int
    piece: int
    length: float
    speed: float
    accel: float
    p0: np.ndarray | None = None
    p1: np.ndarray | None = None
    r0: np.ndarray | None = None
    r1: np.ndarray | None = None
    s: float = 0.0  # seam arc length of a move or corner [m]
    duration: float = 0.0  # transit [s], before slowdown
    slowdown: float = 1.0
    timing: str = "quintic"  # transit: "topp" (time-optimal, torque-limited) or "quintic"


@dataclass
class _Samples:
    t: np.ndarray
    poses: np.ndarray
    centre: np.ndarray
    s: np.ndarray
    segment: np.ndarray
    bounds: list[tuple[int, int]]
    speeds: list[float]


def _seam_specs(seam: Seam, index: int, config: PlannerConfig) -> list[_Spec]:
    a_lin = config.max_linear_acceleration
    specs: list[_Spec] = []
    first = seam.piece_samples(0, [0.0])
    last_piece = len(seam.pieces) - 1
    last = seam.piece_samples(last_piece, [seam.pieces[-1].length])
    if seam.approach is not None:
        r0, p = first[1][0], first[0][0]
        specs.append(_Spec("approach", "move", index, -1, seam.approach.distance, seam.approach.speed, a_lin,
                           p0=p - seam.approach.distance * r0[:, 2], p1=p, r0=r0, r1=r0, s=0.0))
    for k, piece in enumerate(seam.pieces):
        if k > 0:
            r_prev = seam.piece_samples(k - 1, [seam.pieces[k - 1].length])[1][0]
            r_next = seam.piece_samples(k, [0.0])[1][0]
            angle = float(np.linalg.norm(_log(r_prev.T @ r_next)))
            if angle > 1e-9:
                specs.append(_Spec("weld", "corner", index, k, angle, config.max_angular_speed,
                                   config.max_angular_acceleration, p0=piece.p0, p1=piece.p0, r0=r_prev, r1=r_next,
                                   s=piece.start))
        specs.append(_Spec("weld", piece.kind, index, k, piece.length, seam.speed, a_lin))
    if seam.retract is not None:
        r1, p = last[1][0], last[0][0]
        specs.append(_Spec("retract", "move", index, -1, seam.retract.distance, seam.retract.speed, a_lin,
                           p0=p, p1=p - seam.retract.distance * r1[:, 2], r0=r1, r1=r1, s=seam.length))
    return specs


MAX_PLAN_SAMPLES = 10**7
"""Most samples in one plan: ~2 GB of poses and joint arrays, 33 min at 5 kHz. A valid seam can ask for more
(1 km at 1 µm/s); it gets a PlanningError instead of a MemoryError or an hour of IK."""


def _sample(specs: list[_Spec], seams: Sequence[Seam], rate: float) -> _Samples:
    times, poses, centres, ss, segs, bounds, speeds = [], [], [], [], [], [], []
    start = 0
    for j, spec in enumerate(specs):
        k = spec.slowdown
        if spec.kind == "transit":
            steps = max(1, math.ceil(spec.duration * k * rate - 1e-9))
            v, ramp = 0.0, 0.0
        else:
            steps, v, ramp = _profile(spec.length, spec.speed / k, spec.accel / (k * k), rate)
        if start + steps > MAX_PLAN_SAMPLES:
            name = seams[spec.seam].name
            raise PlanningError(f"seam {name!r}: the plan would need more than {MAX_PLAN_SAMPLES:,} samples at "
                                f"{rate:g} Hz ({(start + steps) / rate:.4g} s by its {spec.label} {spec.kind}); "
                                f"expected a shorter seam, a higher speed or a lower rate", seam=name,
                                label=spec.label, reason="too-long")
        local = np.arange(0 if j == 0 else 1, steps + 1)
        tau = local / rate
        n = local.shape[0]
        pose = np.zeros((n, 4, 4))
        pose[:, 3, 3] = 1.0
        s = np.full(n, spec.s)
        if spec.kind == "transit":  # joint space: poses from forward kinematics once q is known (_Planner.solve)
            pose[:] = np.nan
            centre = np.full((n, 3), np.nan)
            speeds.append(spec.length * 1.875 / (steps / rate))
        else:
            sigma = _progress(tau, spec.length, v, ramp)
            speeds.append(v)
            if spec.kind in ("line", "arc"):
                seam = seams[spec.seam]
                pos, rot, centre, _ = seam.piece_samples(spec.piece, sigma)
                pose[:, :3, :3], pose[:, :3, 3] = rot, pos
                s = seam.pieces[spec.piece].start + sigma
            elif spec.kind == "move":
                assert spec.p0 is not None and spec.p1 is not None and spec.r0 is not None
                pos = spec.p0 + (sigma / spec.length)[:, None] * (spec.p1 - spec.p0)
                pose[:, :3, :3], pose[:, :3, 3] = spec.r0, pos
                centre = pos
            else:  # corner: turn about the tip
                assert spec.r0 is not None and spec.r1 is not None and spec.p0 is not None
                w = _log(spec.r0.T @ spec.r1)
                pose[:, :3, :3] = spec.r0 @ _exp((sigma / spec.length)[:, None] * w)
                pose[:, :3, 3] = spec.p0
                centre = np.tile(spec.p0, (n, 1))
        times.append(start / rate + tau)
        poses.append(pose)
        centres.append(centre)
        ss.append(s)
        segs.append(np.full(n, j))
        bounds.append((start, start + steps))
        start += steps
    return _Samples(np.concatenate(times), np.concatenate(poses), np.concatenate(centres), np.concatenate(ss),
                    np.concatenate(segs), bounds, speeds)


# ---------------------------------------------------------------------------
# The planner


class _Planner:
    def __init__(self, robot: Robot, seams: Sequence[Seam], config: PlannerConfig) -> None:
        if getattr(robot, "ik", None) is None:
            raise RuntimeError(f"planner: {robot.name} (backend {robot.backend}) has no compiled IK; load it with "
                               "backend='c'")
        self.robot, self.seams, self.config = robot, list(seams), config
        self.resample = False  # set by transit_progress: a "topp" transit needs more samples than allotted
        n = robot.dof
        self.n = n
        self.lower, self.upper = robot.lower, robot.upper
        self.vmax = np.array([j.velocity for j in robot.joints]) * config.velocity_scale
        acc = np.atleast_1d(np.asarray(config.max_joint_acceleration, dtype=float))
        if acc.shape not in ((1,), (n,)):
            raise ValueError(f"PlannerConfig.max_joint_acceleration: expected 1 or {n} values, got {acc.shape[0]}")
        self.amax = np.broadcast_to(acc, (n,)).copy()
        self.flip = np.maximum(config.flip_threshold, 2.0 * self.vmax / config.rate)
        self.revolute = np.array([j.type == "revolute" for j in robot.joints], dtype=float)
        self.wrist = self._wrist()
        self.analytic = self._analytic()

    # -- robot structure ------------------------------------------------------------------------------

    def _analytic(self) -> Any:
        try:
            return ik_analytic.AnalyticIK(self.robot)
        except Exception:  # not a welding7-type arm: numeric start only
            return None

    def _wrist(self) -> tuple[int, float] | None:
        """(joint, q at which it is singular mod π) for welding7-type arms, else None."""
        try:
            geometry = Geometry.from_manifest(self.robot.manifest, getattr(self.robot, "bound_parameters", None))
        except Exception:  # another structure: no known wrist singularity
            return None
        return 5, -geometry.offset[5]

    def wrist_distance(self, q: np.ndarray) -> np.ndarray:
        """Angular distance of the wrist joint from its singular angle [rad], (K,) (inf without one)."""
        if self.wrist is None:
            return np.full(q.shape[0], np.inf)
        joint, singular = self.wrist
        x = np.mod(q[:, joint] - singular, math.pi)
        return np.minimum(x, math.pi - x)

    # -- messages -------------------------------------------------------------------------------------

    def fail(self, samples: _Samples, specs: list[_Spec], k: int, reason: str, what: str,
             joint: int | None = None) -> PlanningError:
        j = int(samples.segment[k])
        spec = specs[j]
        seam = self.seams[spec.seam]
        t = float(samples.t[k])
        s = float(samples.s[k])
        pose = samples.poses[k]
        where = f"{spec.label}"
        if spec.kind in ("line", "arc"):
            where += f" piece {spec.piece}"
        elif spec.kind == "corner":
            where += f" corner before piece {spec.piece}"
        if spec.kind == "move" and np.all(np.isfinite(pose)):
            assert spec.p0 is not None and spec.p1 is not None
            surface = spec.p1 if spec.label == "approach" else spec.p0
            where += f", {np.linalg.norm(pose[:3, 3] - surface) * 1e3:.1f} mm from the seam along the torch axis"
        tip = "" if not np.all(np.isfinite(pose)) else (
            ", tool tip at (" + ", ".join(f"{v * 1e3:.1f}" for v in pose[:3, 3]) + ") mm")
        message = (f"seam {seam.name!r}: cannot plan sample {k} (t = {t:.4f} s, {where}, {s * 1e3:.1f} mm from the "
                   f"seam start{tip}): {what}")
        return PlanningError(message, index=k, time=t, seam=seam.name, label=spec.label, seam_position=s,
                             position=None if not np.all(np.isfinite(pose)) else pose[:3, 3].copy(), reason=reason,
                             joint=joint)

    def _deg(self, i: int, value: float) -> str:
        if self.robot.joints[i].type == "revolute":
            return f"{math.degrees(value):.2f}°"
        return f"{value * 1e3:.1f} mm"

    def unreachable_reason(self, pose: np.ndarray, q_prev: np.ndarray) -> tuple[str, str, int | None]:
        """Why a pose failed: (reason, text, joint)."""
        free = ik.solve(self.robot, pose, q_prev, task="pose", restarts=0, limits=False,
                        tolerance=self.config.tolerance, max_iterations=200)
        if free.success:
            over = np.maximum(self.lower - free.q, free.q - self.upper)
            i = int(np.argmax(over))
            if over[i] > 0:
                return ("joint-limit", f"reachable on this branch only outside the joint limits: joint {i + 1} "
                        f"({self.robot.joints[i].name}) would be at {self._deg(i, free.q[i])}, limits "
                        f"[{self._deg(i, self.lower[i])}, {self._deg(i, self.upper[i])}]", i)
        if self.analytic is not None:
            try:
                self.analytic.best_phi(pose, "limits", limits=False)
            except IKError as exc:
                return "unreachable", f"out of reach: {exc}", None
        return ("unreachable", f"no IK solution on this branch (residual {free.residual:.3g} from the previous "
                "sample's configuration)", None)

    # -- start configurations -------------------------------------------------------------------------

    def start_configuration(self, pose: np.ndarray, seam: Seam, first_seam: bool = True) -> np.ndarray:
        """A configuration at ``pose`` well inside the limits and away from the wrist singularity."""
        config = self.config
        if config.q_start is not None and first_seam:
            q0 = np.asarray(config.q_start, dtype=float)
            result = ik.solve(self.robot, pose, q0, task="pose", restarts=0, tolerance=config.tolerance,
                              max_iterations=500)
            if not result.success:
                raise PlanningError(f"seam {seam.name!r}: the first pose is not reachable from q_start (residual "
                                    f"{result.residual:.3g})", reason="start", seam=seam.name)
            return self.near(result.q, q0)
        candidates: list[np.ndarray] = []
        preferred: list[bool] = []  # shoulder towards the wrist and elbow up (welding7-type arms)
        if self.analytic is not None:
            try:
                feasible = self.analytic.feasible_phi(pose)
            except IKError:
                feasible = {}
            for intervals in feasible.values():
                for lo, hi in intervals:
                    for phi in np.linspace(lo, hi, max(3, math.ceil((hi - lo) / math.radians(2.0)))):
                        try:
                            solutions = self.analytic.solve(pose, float(phi), limits=True)
                        except IKError:
                            continue
                        candidates += [sol.q for sol in solutions]
                        preferred += [sol.shoulder == 1 and sol.elbow == 1 for sol in solutions]
        else:
            mid = np.where(np.isfinite(self.lower) & np.isfinite(self.upper), 0.5 * (self.lower + self.upper), 0.0)
            for seed in range(8):
                result = ik.solve(self.robot, pose, mid, task="pose", restarts=30, seed=seed,
                                  tolerance=config.tolerance)
                if result.success:
                    candidates.append(result.q)
                    preferred.append(False)
        ok = [(q, bonus) for q, bonus in zip(candidates, preferred, strict=True) if self._margin(q[None])[0] > 0]
        if not ok:
            raise PlanningError(f"seam {seam.name!r}: no configuration reaches the first pose (tool tip at "
                                f"{np.round(pose[:3, 3] * 1e3, 1).tolist()} mm) within the joint limits less "
                                f"{math.degrees(config.limit_margin):g}° and away from the wrist singularity",
                                reason="start", seam=seam.name, position=pose[:3, 3].copy())
        scores = [self._score(q) + (0.05 if bonus else 0.0) for q, bonus in ok]
        return ok[int(np.argmax(scores))][0]

    def _margin(self, q: np.ndarray) -> np.ndarray:
        """> 0 where q is inside the limits less the margin and away from the wrist singularity, (K,)."""
        m = self.config.limit_margin
        limits = np.min(np.minimum(q - (self.lower + m), (self.upper - m) - q), axis=1)
        wrist = self.wrist_distance(q) - self.config.wrist_margin
        return np.minimum(limits, wrist)

    def _score(self, q: np.ndarray) -> float:
        """Posture score for the start: the smallest normalised distance to a limit (joints with two limits)."""
        finite = np.isfinite(self.lower) & np.isfinite(self.upper)
        if not finite.any():
            return 0.0
        span = (self.upper - self.lower)[finite]
        return float(np.min(np.minimum(q[finite] - self.lower[finite], self.upper[finite] - q[finite]) / span))

    # -- IK -------------------------------------------------------------------------------------------

    def _null(self, q: np.ndarray, q_rest: np.ndarray) -> np.ndarray:
        """Null-space pull velocity k (I − J⁺J)(q_rest − q) [rad/s], (n,)."""
        if self.config.null_gain == 0.0:
            return np.zeros(self.n)
        jac = self.robot.jacobian(q)
        g = q_rest - q
        return self.config.null_gain * (g - jac.T @ np.linalg.solve(jac @ jac.T, jac @ g))

    def near(self, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """``q`` with each revolute joint shifted by whole turns to the representative nearest ``ref`` that is
        within the limits ((n,) or (N, n)).

        ``ik.solve`` returns a joint whose range spans more than a turn (welding7's q7, ±360°) as its first
        representative at or above the lower limit, whatever ``q0`` was: a warm-started sequence crossing
        q7 = 0 would jump by 360°. This keeps the sequence continuous.
        """
        turn = 2.0 * math.pi
        shift = np.where(self.revolute, np.round((ref - q) / turn) * turn, 0.0)
        out = q + shift
        out = np.where(out > self.upper, out - turn * self.revolute, out)
        out = np.where(out < self.lower, out + turn * self.revolute, out)
        return np.where((out < self.lower) | (out > self.upper), q, out)

    def _solve_one(self, pose: np.ndarray, q0: np.ndarray) -> ik.IKResult:
        result = ik.solve(self.robot, pose, q0, task="pose", restarts=0, tolerance=self.config.tolerance,
                          max_iterations=100)
        return replace(result, q=self.near(result.q, q0))

    def _sequential(self, samples: _Samples, specs: list[_Spec], k0: int, k1: int, q: np.ndarray) -> np.ndarray:
        """Solve samples k0+1..k1 one by one from q at k0; refuse at the first failure or flip. Returns (k1-k0, n)."""
        out = np.empty((k1 - k0, self.n))
        for i, k in enumerate(range(k0 + 1, k1 + 1)):
            result = self._solve_one(samples.poses[k], q)
            if not result.success:
                reason, text, joint = self.unreachable_reason(samples.poses[k], q)
                raise self.fail(samples, specs, k, reason, text, joint)
            if np.any(np.abs(result.q - q) > self.flip):
                raise self.jump(samples, specs, k, q, result.q)
            error = self.margin_error(samples, specs, k, result.q[None])
            if error is not None:
                raise error
            q = result.q
            out[i] = q
        return out

    def margin_error(self, samples: _Samples, specs: list[_Spec], k0: int, q: np.ndarray) -> PlanningError | None:
        """The error for the first of samples k0, k0+1, ... (configurations ``q``, (K, n)) within
        ``limit_margin`` of a joint limit or ``wrist_margin`` of the wrist singularity; None if none is."""
        config = self.config
        m = config.limit_margin
        low, high = q < self.lower + m, q > self.upper - m
        bad_limit = np.any(low | high, axis=1)
        wrist = self.wrist_distance(q)
        bad_wrist = wrist < config.wrist_margin
        if not (bad_limit.any() or bad_wrist.any()):
            return None
        first_limit = int(np.argmax(bad_limit)) if bad_limit.any() else q.shape[0]
        first_wrist = int(np.argmax(bad_wrist)) if bad_wrist.any() else q.shape[0]
        if first_limit <= first_wrist:
            k = first_limit
            i = int(np.argmax(low[k] | high[k]))
            side = self.lower[i] if low[k, i] else self.upper[i]
            return self.fail(samples, specs, k0 + k, "joint-limit",
                             f"joint {i + 1} ({self.robot.joints[i].name}) at {self._deg(i, q[k, i])} is within "
                             f"{self._deg(i, m)} of its limit {self._deg(i, side)} (limit_margin)", i)
        k = first_wrist
        assert self.wrist is not None
        joint, singular = self.wrist
        return self.fail(samples, specs, k0 + k, "wrist-singularity",
                         f"joint {joint + 1} ({self.robot.joints[joint].name}) at {self._deg(joint, q[k, joint])} "
                         f"is {self._deg(joint, wrist[k])} from its singular angle "
                         f"±{self._deg(joint, singular % math.pi)} (joints 5 and 7 aligned; wrist_margin "
                         f"{self._deg(joint, config.wrist_margin)}); the redundancy cannot change it: move the "
                         "seam or change the torch angles", joint)

    def jump(self, samples: _Samples, specs: list[_Spec], k: int, before: np.ndarray, after: np.ndarray
             ) -> PlanningError:
        """The error for a joint step above ``flip`` from sample k-1 to k: a branch flip, or a revolute joint
        wrapped by whole turns because the continuous value is past its limit."""
        step = np.abs(after - before)
        i = int(np.argmax(step / self.flip))
        turns = (after[i] - before[i]) / (2.0 * math.pi)
        if self.revolute[i] and round(turns) != 0 and abs(turns - round(turns)) * 2.0 * math.pi < self.flip[i]:
            wanted = after[i] - round(turns) * 2.0 * math.pi
            side = self.upper[i] if wanted > self.upper[i] else self.lower[i]
            return self.fail(samples, specs, k, "joint-limit",
                             f"joint {i + 1} ({self.robot.joints[i].name}) reaches its limit {self._deg(i, side)}: "
                             f"this sample needs {self._deg(i, wanted)} (the IK's representative within the limits "
                             f"is {self._deg(i, after[i])}, a whole turn away)", i)
        return self.fail(samples, specs, k, "branch-flip",
                         f"IK branch flip: joint {i + 1} jumps by {self._deg(i, step[i])} in one sample "
                         f"(threshold {self._deg(i, self.flip[i])})", i)

    def transit_limits(self) -> topp.Limits:
        """The bounds of a ``"topp"`` transit: ``transit_scale`` of the speed and acceleration bounds,
        ``transit_torque_scale`` of the effort limits."""
        c = self.config
        return topp.Limits(self.vmax * c.transit_scale, self.amax * c.transit_scale,
                           np.array([j.effort for j in self.robot.joints]) * c.transit_torque_scale)

    def time_transit(self, q0: np.ndarray, q1: np.ndarray) -> topp.Parameterisation:
        """The time-optimal parameterisation of the straight joint path q0 → q1, rest to rest."""
        points = topp.grid_points(q0, q1, self.config.topp_points_per_radian)
        return topp.time_optimal_line(self.robot, q0, q1, self.transit_limits(), points)[0]

    def transit_progress(self, spec: _Spec, samples: _Samples, j: int, q0: np.ndarray, q1: np.ndarray
                         ) -> np.ndarray:
        """Path fraction (0..1] of each transit sample after the first: the time-optimal profile of the
        actual path (× its slowdown, rounded up to whole samples), or the quintic. Where the actual path
        (from where the previous seam ended, not the seam start the estimate used) needs another number of
        samples, ``spec.duration`` is set to its time and ``self.resample`` asks ``plan`` for another pass."""
        k0, k1 = samples.bounds[j]
        steps = k1 - k0
        rate = self.config.rate
        if spec.timing == "topp" and np.any(q1 != q0):
            profile = self.time_transit(q0, q1)
            if max(1, math.ceil(profile.duration * spec.slowdown * rate - 1e-9)) != steps:
                spec.duration = profile.duration
                self.resample = True
            scale = max(1.0, steps / (profile.duration * rate))
            s, sd, _ = profile.sample(np.arange(1, steps + 1) / rate, scale)
            samples.speeds[j] = float(np.max(sd) * np.max(np.abs(q1 - q0)))
            return s
        return _quintic(np.arange(1, steps + 1) / steps)

    def solve(self, samples: _Samples, specs: list[_Spec], q_starts: list[np.ndarray],
              q_rests: list[np.ndarray]) -> np.ndarray:
        """Joint positions of every sample (K, n); fills the transit samples' poses by forward kinematics."""
        config, rate = self.config, self.config.rate
        count = samples.t.shape[0]
        q = np.full((count, self.n), np.nan)
        transit = np.zeros(count, dtype=bool)
        step = max(1, round(config.knot_period * rate))
        knots: list[int] = []
        for j, spec in enumerate(specs):
            k0, k1 = samples.bounds[j]
            if j == 0:
                q[0] = q_starts[spec.seam]
            if spec.kind == "transit":  # joint space, from wherever the previous seam ended
                x = self.transit_progress(spec, samples, j, q[k0], q_starts[spec.seam])[:, None]
                q[k0 + 1:k1 + 1] = q[k0] + x * (q_starts[spec.seam] - q[k0])
                transit[k0:k1 + 1] = True
                samples.poses[k0 + 1:k1 + 1] = self.robot.tool_pose(q[k0 + 1:k1 + 1])
                samples.centre[k0 + 1:k1 + 1] = samples.poses[k0 + 1:k1 + 1, :3, 3]
                knots += [k0, k1]
                continue
            q_rest = q_rests[spec.seam]
            local = [*range(k0, k1, step), k1]
            q_prev = q[k0]
            for a, b in itertools.pairwise(local):
                pred = q_prev + (b - a) / rate * self._null(q_prev, q_rest)
                result = self._solve_one(samples.poses[b], pred)
                jump = np.abs(result.q - q_prev)
                if not result.success or np.any(jump > np.maximum(0.25, 4.0 * self.vmax * (b - a) / rate)) or \
                        self._margin(result.q[None])[0] < 0:
                    # Find the first bad sample (or show that the motion is continuous) one sample at a time.
                    q[a + 1:b + 1] = self._sequential(samples, specs, a, b, q_prev)
                else:
                    q[b] = result.q
                q_prev = q[b]
            knots += local
        knots_arr = np.unique(np.array(knots))
        kq = q[knots_arr]
        # Knot velocities: J⁺ ẋ + k (I − J⁺J)(q_rest − q), with J⁺ = Jᵀ (J Jᵀ)⁻¹ (full rank away from singularities).
        twists = _twists(samples.poses, rate)
        jac = self.robot.jacobian(kq).reshape(-1, 6, self.n)
        jt = np.swapaxes(jac, 1, 2)
        seam_of = np.array([specs[int(samples.segment[k])].seam for k in knots_arr])
        g = np.array([q_rests[s] for s in seam_of]) - kq
        rhs = np.stack([twists[knots_arr], np.einsum("kij,kj->ki", jac, g)], axis=2)
        sol = np.linalg.solve(jac @ jt, rhs)
        kqd = np.einsum("kij,kj->ki", jt, sol[:, :, 0]) + config.null_gain * (
            g - np.einsum("kij,kj->ki", jt, sol[:, :, 1]))
        kqd[transit[knots_arr]] = 0.0  # (transit samples are all set already)
        # Samples between knots: the cubic Hermite interpolant, then one batched minimum-norm correction.
        idx = np.nonzero(np.isnan(q[:, 0]))[0]
        if idx.size:
            right = np.searchsorted(knots_arr, idx)
            a, b = knots_arr[right - 1], knots_arr[right]
            h = ((b - a) / rate)[:, None]
            u = ((idx - a) / (b - a))[:, None]
            guess = _hermite(kq[right - 1], kqd[right - 1], kq[right], kqd[right], u, h)
            result = ik.solve(self.robot, samples.poses[idx], guess, task="pose", restarts=0,
                              tolerance=config.tolerance, max_iterations=100)
            q[idx] = self.near(result.q, guess)
            moved = np.max(np.abs(q[idx] - guess), axis=1)
            bad = ~np.asarray(result.success) | (moved > 0.05)
            for i in np.nonzero(bad)[0]:  # redo those intervals one sample at a time (names any failure)
                if not bad[i]:  # its interval was redone already
                    continue
                k = int(idx[i])
                r = int(np.searchsorted(knots_arr, k))
                k_knot, k_end = int(knots_arr[r - 1]), int(knots_arr[r])
                q[k_knot + 1:k_end + 1] = self._sequential(samples, specs, k_knot, k_end, q[k_knot])
                bad[(idx > k_knot) & (idx <= k_end)] = False
        return q

    # -- checks ---------------------------------------------------------------------------------------

    def check(self, samples: _Samples, specs: list[_Spec], q: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                                    list[float], list[str]]:
        rate = self.config.rate
        over = np.abs(np.diff(q, axis=0)) > self.flip
        if over.any():
            k = int(np.argwhere(over)[0][0])
            raise self.jump(samples, specs, k + 1, q[k], q[k + 1])
        error = self.margin_error(samples, specs, 0, q)
        if error is not None:
            raise error
        qd, qdd = np.zeros_like(q), np.zeros_like(q)
        qd[1:-1] = (q[2:] - q[:-2]) * (rate / 2.0)
        qdd[1:-1] = (q[2:] - 2.0 * q[1:-1] + q[:-2]) * rate * rate
        factors, notes = [], []
        for j, (k0, k1) in enumerate(samples.bounds):
            sl = slice(k0, k1 + 1)
            rv = np.max(np.abs(qd[sl]), axis=0) / self.vmax
            ra = np.max(np.abs(qdd[sl]), axis=0) / self.amax
            factor = max(1.0, float(np.max(rv)), math.sqrt(float(np.max(ra))))
            factors.append(factor)
            if factor > 1.0:
                i_v, i_a = int(np.argmax(rv)), int(np.argmax(ra))
                what = (f"joint {i_v + 1} speed {rv[i_v]:.3g}× its bound" if rv[i_v] >= math.sqrt(ra[i_a])
                        else f"joint {i_a + 1} acceleration {ra[i_a]:.3g}× its bound")
                notes.append(f"{specs[j].label} {specs[j].kind} segment {j}: {what}")
        return qd, qdd, factors, notes


def _as_seams(seams: Seam | Sequence[Seam]) -> list[Seam]:
    items = [seams] if isinstance(seams, Seam) else list(seams)
    if not items or not all(isinstance(s, Seam) for s in items):
        raise TypeError(f"plan: seams must be a Seam or a non-empty sequence of Seams, got {seams!r}")
    return items


def plan(robot: Robot, seams: Seam | Sequence[Seam], config: PlannerConfig | None = None,
         **overrides: Any) -> Plan:
    """Plan one seam, or several joined by joint-space transits, at ``config.rate``; see the module docstring.

    The first seam starts from ``config.q_start`` if given; otherwise (and for every later seam) from a
    configuration at its first pose chosen for the largest normalised distance from the joint limits,
    preferring the elbow up (welding7-type arms: from the closed form over a 2° grid of φ and every branch;
    other arms: seeded numeric IK). That configuration is also the seam's ``q_rest`` unless
    ``config.q_rest`` is given.

    Args:
        robot: loaded with the C backend (``ik.solve`` and the batch kinematics).
        seams: a ``Seam`` or a sequence of them (e.g. ``seams.load(path)``).
        config: a ``PlannerConfig``; ``overrides`` replace its fields (``plan(robot, seam, rate=1000.0)``).

    Returns:
        The ``Plan``.

    Raises:
        PlanningError: at the first unreachable, limit-violating, wrist-singular or branch-flipping sample
            (naming its index, time, segment and position along the seam), or where speeds cannot be met
            (``retime=False`` or more than ``max_retime`` retimings).
    """
    started = time.perf_counter()
    config = replace(config or PlannerConfig(), **overrides)
    items = _as_seams(seams)
    planner = _Planner(robot, items, config)
    specs: list[_Spec] = []
    q_starts: list[np.ndarray] = []
    q_rests: list[np.ndarray] = []
    notes: list[str] = []
    quintic: dict[int, float] = {}  # spec index of a "topp" transit -> the quintic's duration, for its note
    for i, seam in enumerate(items):
        seam_specs = _seam_specs(seam, i, config)
        first = seam_specs[0]
        if first.kind == "move":
            assert first.p0 is not None and first.r0 is not None
            pose = np.eye(4)
            pose[:3, :3], pose[:3, 3] = first.r0, first.p0
        else:
            pose = seam.pose([0.0])[0]
        q0 = planner.start_configuration(pose, seam, first_seam=i == 0)
        if i > 0:
            # Joint-space transit from the previous seam's end; its duration is estimated from the previous
            # seam's start (the posture it was pulled towards) and corrected by the speed checks below.
            dq = np.abs(q0 - q_starts[-1])
            vmax = planner.vmax * config.transit_scale
            amax = planner.amax * config.transit_scale
            duration = max(0.5, float(np.max(np.maximum(1.875 * dq / vmax, np.sqrt(5.7735 * dq / amax)))))
            timing = "quintic"
            if config.transit_timing == "topp" and np.any(dq):
                try:
                    if "mass_matrix" not in robot.functions:
                        raise topp.TOPPError(f"{robot.name} has no generated dynamics")
                    optimal = planner.time_transit(q_starts[-1], q0).duration
                    timing = "topp"
                    quintic[len(specs)] = duration
                    duration = optimal
                except topp.TOPPError as exc:
                    notes.append(f"transit to seam {i} ({seam.name!r}): quintic {duration:.3f} s, not "
                                 f"time-optimal: {exc}")
            specs.append(_Spec("transit", "transit", i, -1, float(np.max(dq)), 0.0, 0.0, duration=duration,
                               timing=timing))
        q_starts.append(q0)
        q_rests.append(q0 if config.q_rest is None else np.asarray(config.q_rest, dtype=float))
        specs += seam_specs
    passes = 0
    while True:
        passes += 1
        samples = _sample(specs, items, config.rate)
        planner.resample = False
        q = planner.solve(samples, specs, q_starts, q_rests)
        if planner.resample and passes <= config.max_retime + 2:
            continue  # a time-optimal transit's actual path needs more samples than its estimate
        qd, qdd, factors, why = planner.check(samples, specs, q)
        if max(factors) <= 1.0 + 1e-9:
            break
        if not config.retime or passes > config.max_retime:
            j = int(np.argmax(factors))
            k0, k1 = samples.bounds[j]
            ratio = np.maximum(np.abs(qd[k0:k1 + 1]) / planner.vmax, np.abs(qdd[k0:k1 + 1]) / planner.amax)
            k = k0 + int(np.argmax(np.max(ratio, axis=1)))
            i = int(np.argmax(ratio[k - k0]))
            speed = abs(qd[k, i]) > planner.vmax[i]
            raise planner.fail(samples, specs, k, "joint-speed" if speed else "joint-acceleration",
                               f"joint {i + 1} {'speed' if speed else 'acceleration'} "
                               f"{abs(qd[k, i]) if speed else abs(qdd[k, i]):.4g} exceeds its bound "
                               f"{planner.vmax[i] if speed else planner.amax[i]:.4g}"
                               + ("" if not config.retime else f" after {config.max_retime} retimings"), i)
        for j, factor in enumerate(factors):
            if factor > 1.0:
                specs[j].slowdown *= factor * 1.02
        notes += [f"slowed down: {w}" for w in why]
    segments = tuple(
        Segment(spec.label, "corner" if spec.kind == "corner" else spec.kind, spec.seam, spec.piece, k0, k1,
                k0 / config.rate, k1 / config.rate, spec.length, samples.speeds[j], spec.slowdown)
        for j, (spec, (k0, k1)) in enumerate(zip(specs, samples.bounds, strict=True)))
    notes += [f"transit to seam {segments[j].seam} ({items[segments[j].seam].name!r}): time-optimal "
              f"{segments[j].t1 - segments[j].t0:.3f} s (quintic: {d:.3f} s)" for j, d in quintic.items()]
    return Plan(robot=robot.name, rate=config.rate, t=samples.t, q=q, qd=qd, qdd=qdd, base_T_tool=samples.poses,
                centre=samples.centre, s=samples.s, segment=samples.segment, segments=segments, seams=tuple(items),
                q_rest=np.array(q_rests), planning_time=time.perf_counter() - started, passes=passes,
                notes=tuple(dict.fromkeys(notes)))
