"""Time-optimal path parameterisation under joint velocity, acceleration and torque limits (TOPP-RA).

A geometric path q(s), s from s_0 to s_N, is timed as fast as the limits allow, by reachability analysis
as TOPP-RA does it (Pham & Pham, "A new approach to time-optimal path parameterization based on
reachability analysis", IEEE T-RO 2018). With x = ṡ² and u = s̈, at every grid point s_i:

* q̇ = q′ ṡ, so |q̇_j| ≤ v_j is x ≤ min_j (v_j / |q′_j|)²;
* q̈ = q′ u + q″ x, so |q̈_j| ≤ α_j is linear in (u, x);
* τ = D(q) q̈ + C(q, q̇) q̇ + g(q) + friction = a u + b x + c with a = D q′, b = D q″ + C(q, q′) q′,
  c = g (+ Coulomb friction, which for ṡ > 0 is the constant of q′'s sign), so |τ_j| ≤ τ_j,max is linear too.
  These come from the generated ``mass_matrix``, ``coriolis_vector`` and ``gravity_vector``, one batch
  call each over the whole grid. Viscous friction b_v q′ ṡ is linear in ṡ, not in x: it is bounded by
  its value at the velocity limit, which is conservative (what the torque can give is never overstated).

Between grid points u is constant, so x_{i+1} = x_i + 2 Δ_i u_i. The backward pass computes the
controllable sets K_i = [lo_i, hi_i] (the x from which the end can still be reached at rest): each is the
projection onto x of a two-variable polygon, found exactly by Fourier–Motzkin elimination of u. The
pairs among a stage's own rows are eliminated once for all stages at once (numpy, no loop); only the two
rows from K_{i+1} change from stage to stage, so each step of the recursion is a handful of vector
operations on the stage's ~4n rows. The forward pass then takes the largest u that keeps x_{i+1} in
K_{i+1}: time-optimal for the grid (Theorem 1 of the paper). Constraints hold at the grid points
(TOPP-RA's collocation); ``Parameterisation.sample`` evaluates the timed path at any instants.

numpy only. Units: SI (rad or m, s, N·m or N); s is the path parameter's own unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.robot import Robot

__all__ = ["Limits", "Parameterisation", "TOPPError", "joint_line", "parameterise", "path_dynamics"]

# A path point where q′ = 0 puts no bound on ṡ: cap x there (ṡ ≤ 1e6 per unit of s).
_X_CAP = 1e12


class TOPPError(ValueError):
    """The path cannot be timed within the limits (e.g. gravity alone needs more torque than a joint has),
    naming the first grid point where it fails."""

    def __init__(self, message: str, index: int | None = None) -> None:
        super().__init__(message)
        self.index = index


@dataclass(frozen=True)
class Limits:
    """Per-joint bounds, each (n,): ``velocity`` [rad/s or m/s], ``acceleration`` [rad/s² or m/s²],
    ``effort`` [N·m or N] (inf: none)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray

    def __post_init__(self) -> None:
        shapes = {np.shape(self.velocity), np.shape(self.acceleration), np.shape(self.effort)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 1:
            raise ValueError(f"Limits: velocity, acceleration and effort must be (n,) arrays of one n, got shapes "
                             f"{np.shape(self.velocity)}, {np.shape(self.acceleration)}, {np.shape(self.effort)}")
        for name in ("velocity", "acceleration", "effort"):
            value = np.asarray(getattr(self, name), dtype=float)
            bad = np.flatnonzero(~(value > 0))  # NaN fails too; inf is "no bound"
            if bad.size:
                raise ValueError(f"Limits: {name}[{bad[0]}] is {float(value[bad[0]])!r}, expected a bound > 0 "
                                 f"(inf: none)")

    @classmethod
    def of(cls, robot: Robot, *, velocity_scale: float = 1.0, acceleration: float | np.ndarray = np.inf,
           effort_scale: float = 1.0) -> Limits:
        """The robot's velocity and effort limits (times the scales, each in (0, 1] as a fraction or above it
        for a model whose limits are conservative) and the given acceleration bound(s)."""
        for name, scale in (("velocity_scale", velocity_scale), ("effort_scale", effort_scale)):
            if not (isinstance(scale, (int, float, np.integer, np.floating)) and math.isfinite(scale) and scale > 0):
                raise ValueError(f"Limits.of: {name} must be a finite number > 0, got {scale!r}")
        n = robot.dof
        try:
            accel = np.broadcast_to(np.asarray(acceleration, dtype=float), (n,)).copy()
        except ValueError:
            raise ValueError(f"Limits.of: acceleration must be a number or ({n},) bounds [rad/s² or m/s²], got "
                             f"shape {np.shape(acceleration)}") from None
        return cls(np.array([j.velocity for j in robot.joints]) * velocity_scale, accel,
                   np.array([j.effort for j in robot.joints]) * effort_scale)


def joint_line(q0: np.ndarray, q1: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The straight joint-space path q(s) = q0 + s (q1 − q0), s in [0, 1], on ``points`` grid points:
    (s, q, q′, q″), shapes (N+1,), (N+1, n) × 3."""
    q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    s = np.linspace(0.0, 1.0, points)
    dq = q1 - q0
    return s, q0 + s[:, None] * dq, np.tile(dq, (points, 1)), np.zeros((points, q0.shape[0]))


def path_dynamics(robot: Robot, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """τ = a s̈ + b ṡ² + c + v ṡ along the path, each (N+1, n): a = D q′, b = D q″ + C(q, q′) q′,
    c = g(q) + Coulomb friction for ṡ > 0, v = viscous · q′ (from the robot's generated dynamics and its
    manifest's drives)."""
    for name in ("mass_matrix", "coriolis_vector", "gravity_vector"):
        if name not in robot.functions:
            raise ValueError(f"path_dynamics: {robot.name} has no generated {name}: derive it with dynamics")
    D = robot.mass_matrix(q)
    a = np.einsum("kij,kj->ki", D, dq)
    b = np.einsum("kij,kj->ki", D, ddq) + robot.coriolis_vector(q, dq)
    c = np.array(robot.gravity_vector(q), dtype=float)
    drives = [j.get("drive") or {} for j in robot.manifest["model"]["joints"]]
    viscous = np.array([d.get("viscous", 0.0) for d in drives])
    positive = np.array([d.get("coulomb", 0.0) for d in drives])
    negative = np.array([d.get("coulomb") if d.get("coulomb_negative") is None else d["coulomb_negative"]
                         for d in drives], dtype=float)
    c = c + np.where(dq > 0, positive, 0.0) - np.where(dq < 0, negative, 0.0)
    return a, b, c, viscous * dq


@dataclass(frozen=True, eq=False)
class Parameterisation:
    """A timed path: on the grid ``s`` (N+1,), ``x`` = ṡ² (N+1,) and the constant s̈ ``u`` of each
    interval (N,); ``t`` (N+1,) the time at each grid point [s]; ``controllable`` (N+1, 2) the backward
    pass's sets [lo, hi] of x."""

    s: np.ndarray
    x: np.ndarray
    u: np.ndarray
    t: np.ndarray
    controllable: np.ndarray

    @property
    def duration(self) -> float:
        """Time from the first grid point to the last [s]."""
        return float(self.t[-1])

    def sample(self, times: np.ndarray, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, ṡ, s̈) at ``times`` [s] of the path slowed by ``scale`` ≥ 1 (duration × scale, ṡ ÷ scale,
        s̈ ÷ scale²: within the same limits when the stationary torques are)."""
        tau = np.clip(np.asarray(times, dtype=float) / scale, 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, tau, side="right") - 1, 0, self.u.shape[0] - 1)
        dt = tau - self.t[i]
        sd0 = np.sqrt(self.x[i])
        s = self.s[i] + sd0 * dt + 0.5 * self.u[i] * dt * dt
        sd = np.maximum(sd0 + self.u[i] * dt, 0.0)  # (rounding at a stop)
        return np.minimum(s, self.s[-1]), sd / scale, self.u[i] / (scale * scale)


def _stage_rows(dq: np.ndarray, ddq: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray, v: np.ndarray,
                limits: Limits) -> tuple[np.ndarray, ...]:
    """Every grid point's rows, as pairs: |A| u + B⁺ x ≤ C⁺ (bounding u above) and −|A| u + B⁻ x ≤ C⁻
    (below), each (N+1, 2n) (joint accelerations, then torques); and the velocity bound x ≤ x_v (N+1,).

    A row ``A u + B x ≤ Cp`` with ``−(A u + B x) ≤ Cm`` (two-sided bounds) is written with the sign of A
    taken out, so that the elimination of u pairs each upper row with each lower one, no masks."""
    with np.errstate(divide="ignore"):
        per_joint = np.where(np.abs(dq) > 0, (limits.velocity / np.abs(dq)) ** 2, np.inf)
    x_v = np.minimum(np.min(per_joint, axis=1), _X_CAP)
    viscous = np.abs(v) * np.sqrt(x_v)[:, None]  # |b_v q′| ṡ at most, at the velocity bound
    A = np.concatenate([dq, a], axis=1)
    B = np.concatenate([ddq, b], axis=1)
    acc = np.broadcast_to(limits.acceleration, dq.shape)
    cp = np.concatenate([acc, limits.effort - c - np.where(v > 0, viscous, 0.0)], axis=1)
    cm = np.concatenate([acc, limits.effort + c - np.where(v < 0, viscous, 0.0)], axis=1)
    keep = np.isfinite(cp).all(axis=0) & np.isfinite(cm).all(axis=0)  # an infinite bound is no row
    A, B, cp, cm = A[:, keep], B[:, keep], cp[:, keep], cm[:, keep]
    up = A >= 0
    return np.abs(A), np.where(up, B, -B), np.where(up, cp, cm), np.where(up, -B, B), np.where(up, cm, cp), x_v


def _stage_interval(a: np.ndarray, bu: np.ndarray, cu: np.ndarray, bl: np.ndarray, cl: np.ndarray,
                    x_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[lo, hi] of the x for which some u satisfies a grid point's own rows, all points at once: u
    eliminated from every (upper k, lower l) pair, |A_l| row_k + |A_k| row_l, a row in x alone (with
    A_k = 0 it is row k itself, scaled), and the rows without u taken directly."""
    e = a[:, None, :] * bu[:, :, None] + a[:, :, None] * bl[:, None, :]  # [point, k (upper), l (lower)]
    g = a[:, None, :] * cu[:, :, None] + a[:, :, None] * cl[:, None, :]
    free = a == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = g / e
        up_direct, low_direct = cu / bu, cl / bl
    hi = np.minimum(x_v, np.where(e > 0, ratio, np.inf).min(axis=(1, 2)))
    lo = np.maximum(0.0, np.where(e < 0, ratio, -np.inf).max(axis=(1, 2)))
    for b, direct in ((bu, up_direct), (bl, low_direct)):
        hi = np.minimum(hi, np.where(free & (b > 0), direct, np.inf).min(axis=1))
        lo = np.maximum(lo, np.where(free & (b < 0), direct, -np.inf).max(axis=1))
    # No x at all: a pair (or a row without u) with e = 0 and g < 0 (0 ≤ g fails whatever x).
    empty_row = free & (((bu == 0) & (cu < 0)) | ((bl == 0) & (cl < 0)))
    bad = ((e == 0) & (g < 0)).any(axis=(1, 2)) | empty_row.any(axis=1)
    return np.where(bad, np.inf, lo), np.where(bad, -np.inf, hi)


def parameterise(robot: Robot, s: np.ndarray, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, limits: Limits,
                 x_start: float = 0.0, x_end: float = 0.0) -> Parameterisation:
    """The time-optimal parameterisation of the path (s, q(s), q′(s), q″(s)) on its grid, from ṡ² =
    ``x_start`` to ṡ² = ``x_end`` (0, 0: rest to rest).

    Raises:
        TOPPError: where no ṡ at all satisfies the limits, or the end cannot be reached from the start.
    """
    s = np.asarray(s, dtype=float)
    if s.ndim != 1 or s.shape[0] < 2 or np.any(np.diff(s) <= 0):
        raise ValueError(f"parameterise: s must be an increasing grid of at least 2 points, got shape {s.shape}")
    a_, b_, c_, v_ = path_dynamics(robot, q, dq, ddq)
    a, bu, cu, bl, cl, x_v = _stage_rows(dq, ddq, a_, b_, c_, v_, limits)
    lo_s, hi_s = _stage_interval(a, bu, cu, bl, cl, x_v)
    count = s.shape[0]
    d2 = 2.0 * np.diff(s)[:, None]
    # With K_{i+1} = [kl, kh]: x + 2Δu ≤ kh paired with each lower row (e1 x ≤ |A| kh + 2Δ C⁻) and
    # −x − 2Δu ≤ −kl with each upper row (e2 x ≤ 2Δ C⁺ − |A| kl): x ≤ (or ≥, where e < 0) ph kh + pl kl + t.
    a0 = a[:-1]
    e1, e2 = a0 + d2 * bl[:-1], d2 * bu[:-1] - a0
    with np.errstate(divide="ignore", invalid="ignore"):
        ph = np.concatenate([a0 / e1, np.zeros_like(a0)], axis=1)
        pl = np.concatenate([np.zeros_like(a0), -a0 / e2], axis=1)
        t = np.concatenate([d2 * cl[:-1] / e1, d2 * cu[:-1] / e2], axis=1)
    e = np.concatenate([e1, e2], axis=1)
    upper, lower = e > 0, e < 0
    # Stacked [upper; −lower] so that one min gives (hi, −lo): hi = min(ph kh + pl kl + t) over the upper
    # candidates, lo = max(...) over the lower ones.
    # The last column is the stage's own interval [lo_s, hi_s] (no K terms).
    zero = np.zeros((count - 1, 1))
    sh = np.stack([np.hstack([np.where(upper, ph, 0.0), zero]), np.hstack([-np.where(lower, ph, 0.0), zero])], 1)
    sl = np.stack([np.hstack([np.where(upper, pl, 0.0), zero]), np.hstack([-np.where(lower, pl, 0.0), zero])], 1)
    st = np.stack([np.hstack([np.where(upper, t, np.inf), hi_s[:-1, None]]),
                   np.hstack([-np.where(lower, t, -np.inf), -lo_s[:-1, None]])], axis=1)
    K = np.empty((count, 2))
    if not lo_s[-1] - 1e-9 <= x_end <= hi_s[-1] * (1 + 1e-9) + 1e-12:
        raise TOPPError(f"parameterise: the end state (s' squared = {x_end:g}) violates the limits: "
                        f"{_why(c_[-1], limits)}", count - 1)
    K[-1] = (x_end, x_end)
    kl = kh = x_end
    for i in range(count - 2, -1, -1):
        if kl == 0.0:
            hi, neg_lo = (sh[i] * kh + st[i]).min(axis=1)
        else:
            hi, neg_lo = (sh[i] * kh + sl[i] * kl + st[i]).min(axis=1)
        lo = max(-neg_lo, 0.0)
        if lo > hi + 1e-9 * max(1.0, abs(hi)):
            raise TOPPError(f"parameterise: no feasible speed at grid point {i} of {count} (s = {s[i]:.6g}): "
                            f"{_why(c_[i], limits)}", i)
        kl, kh = lo, max(lo, hi)
        K[i] = (kl, kh)
    if not K[0, 0] - 1e-9 <= x_start <= K[0, 1] + 1e-9 * max(1.0, K[0, 1]):
        raise TOPPError(f"parameterise: the start state (s' squared = {x_start:g}) is outside the controllable "
                        f"set [{K[0, 0]:.6g}, {K[0, 1]:.6g}]", 0)
    # Forward: the largest u at x_i that keeps x_{i+1} in K_{i+1} (upper rows: u ≤ (C⁺ − B⁺ x) / |A|).
    with np.errstate(divide="ignore", invalid="ignore"):
        pos = a0 > 0
        ucu = np.where(pos, cu[:-1] / a0, np.inf)
        ubu = np.where(pos, bu[:-1] / a0, 0.0)
    x = np.empty(count)
    x[0] = xi = x_start
    d2f = d2[:, 0]
    for i in range(count - 1):
        step = d2f[i]
        u = min((ucu[i] - ubu[i] * xi).min(), (K[i + 1, 1] - xi) / step)
        xi = min(max(xi + step * u, K[i + 1, 0]), K[i + 1, 1])
        x[i + 1] = xi
    x = np.maximum(x, 0.0)
    u = (x[1:] - x[:-1]) / d2f
    sd = np.sqrt(x)
    with np.errstate(divide="ignore"):
        dt = np.where(sd[1:] + sd[:-1] > 0, d2f / (sd[1:] + sd[:-1]), np.inf)
    if not np.all(np.isfinite(dt)):
        k = int(np.argmax(~np.isfinite(dt)))
        raise TOPPError(f"parameterise: the path stops at grid point {k} (s' = 0 on both sides): a joint needs "
                        f"all of its torque to hold the arm there", k)
    return Parameterisation(s, x, u, np.concatenate([[0.0], np.cumsum(dt)]), K)


def _why(c: np.ndarray, limits: Limits) -> str:
    """What leaves no speed at a grid point: a joint whose stationary torque (gravity, Coulomb) exceeds its
    limit, else the limits together (the end cannot be reached at rest from there)."""
    over = np.abs(c) / limits.effort
    j = int(np.argmax(over))
    if over[j] > 1.0:
        return f"joint {j + 1} needs {abs(c[j]):.4g} to hold still there, its limit is {limits.effort[j]:.4g}"
    return "the limits leave no speed from which the end can still be reached at rest"


def time_optimal_line(robot: Robot, q0: np.ndarray, q1: np.ndarray, limits: Limits, points: int = 200
                      ) -> tuple[Parameterisation, np.ndarray]:
    """``parameterise`` of ``joint_line(q0, q1, points)``, rest to rest; (the parameterisation, Δq = q′)."""
    for name, value in (("q0", q0), ("q1", q1)):
        if np.shape(value) != (robot.dof,) or not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise ValueError(f"time_optimal_line: {name} must be {robot.dof} finite joint positions, got shape "
                             f"{np.shape(value)}")
    s, q, dq, ddq = joint_line(q0, q1, points)
    if not np.any(dq[0]):
        raise ValueError("time_optimal_line: q0 == q1, nothing to time")
    return parameterise(robot, s, q, dq, ddq, limits), dq[0]


def grid_points(q0: np.ndarray, q1: np.ndarray, per_radian: float = 100.0, minimum: int = 50,
                maximum: int = 1000) -> int:
    """Grid points for a joint line: ``per_radian`` per radian of its largest joint change, within bounds."""
    span = float(np.max(np.abs(np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float))))
    return int(min(maximum, max(minimum, math.ceil(span * per_radian) + 1)))
