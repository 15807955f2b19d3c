"""Velocity kinematics on top of the generated Jacobian: SVD measures,
pseudo-inverse, damped least squares, null-space projection and
resolved-rate motion with a secondary objective.

All Jacobians are ``base_J_tool``: 6×n, rows (v; ω) of the tool origin in
base axes [m/s, rad/s per unit q̇]. Functions take a loaded ``Robot`` and a
configuration ``q`` [rad or m], or a Jacobian directly where noted.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..core.robot import Robot, check_input

SecondaryObjective = Callable[[Robot, np.ndarray], np.ndarray]


def _jacobian(value: np.ndarray, func: str) -> np.ndarray:
    """A Jacobian argument as a finite float64 (m, n) array, else the runtime's TypeError/ValueError naming
    func (numpy's SVD raised LinAlgError on a NaN and worked on a 3-d stack without a word)."""
    name, what = f"velocity.{func}", "base_J_tool, 6 x n [m/s, rad/s per unit qd]"
    try:
        shape = np.shape(value)
    except (ValueError, TypeError):
        shape = ()  # ragged: check_input names numpy's reason
    if len(shape) != 2 or 0 in shape:
        try:
            check_input(value, name, "base_J_tool", -1, what)  # the dtype/ragged/mask message if one applies
        except ValueError as exc:
            if " has shape " not in str(exc):
                raise
        raise ValueError(f"{name}: base_J_tool has shape {shape}, expected (m, n), m, n >= 1 - {what}")
    arr, _, _ = check_input(value, name, "base_J_tool", shape[1], what)
    return arr


def _number(value: float, func: str, arg: str, low: float = 0.0) -> float:
    """A finite real option >= low (not a bool), else a TypeError/ValueError naming func and arg."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"velocity.{func}: {arg} must be a real number, got {value!r} ({type(value).__name__})")
    number = float(value)
    if not (np.isfinite(number) and number >= low):
        raise ValueError(f"velocity.{func}: {arg} must be a finite number >= {low:g}, got {value!r}")
    return number


@dataclass(frozen=True)
class Measures:
    """Singular-value measures of a Jacobian.

    ``sigma``: singular values, descending; ``manipulability``: √det(J Jᵀ)
    (Yoshikawa); ``condition``: σ_max/σ_min (inf when singular);
    ``sigma_min``: distance to the nearest singularity in the 2-norm.
    """

    sigma: np.ndarray
    manipulability: float
    condition: float
    sigma_min: float


def measures(base_J_tool: np.ndarray) -> Measures:
    """SVD measures of a 6×n Jacobian (n ≥ 6)."""
    base_J_tool = _jacobian(base_J_tool, "measures")
    sigma = np.linalg.svd(base_J_tool, compute_uv=False)
    smin = float(sigma[-1])
    condition = float(sigma[0] / smin) if smin > 1e-15 * sigma[0] else float("inf")
    return Measures(sigma, float(np.prod(sigma)), condition, smin)


def pinv(base_J_tool: np.ndarray, rcond: float = 1e-12) -> np.ndarray:
    """Moore–Penrose pseudo-inverse J⁺, n×6 (singular values below rcond·σ_max dropped)."""
    base_J_tool, rcond = _jacobian(base_J_tool, "pinv"), _number(rcond, "pinv", "rcond")
    return np.linalg.pinv(base_J_tool, rcond=rcond)


def damping(sigma_min: float, epsilon: float = 0.04, lambda_max: float = 0.04) -> float:
    """Damping factor λ that grows smoothly as σ_min falls below ``epsilon``.

    Nakamura–Hanafusa / Maciejewski: λ² = (1 − (σ_min/ε)²) λ_max² inside the
    ε-band, 0 outside, so away from singularities DLS is the exact
    pseudo-inverse and near them the joint speeds stay bounded (≤ |ẋ|/(2λ)).
    """
    sigma_min = _number(sigma_min, "damping", "sigma_min")
    epsilon = _number(epsilon, "damping", "epsilon", low=1e-300)  # > 0: sigma_min / epsilon below
    lambda_max = _number(lambda_max, "damping", "lambda_max")
    if sigma_min >= epsilon:
        return 0.0
    return float(np.sqrt(1.0 - (sigma_min / epsilon) ** 2) * lambda_max)


def dls(base_J_tool: np.ndarray, damping_factor: float) -> np.ndarray:
    """Damped least-squares inverse Jᵀ (J Jᵀ + λ² I)⁻¹, n×6."""
    base_J_tool, damping_factor = _jacobian(base_J_tool, "dls"), _number(damping_factor, "dls", "damping_factor")
    jjt = base_J_tool @ base_J_tool.T
    # (J Jᵀ + λ² I)⁻¹ J, transposed: the system matrix is symmetric.
    return np.linalg.solve(jjt + damping_factor**2 * np.eye(jjt.shape[0]), base_J_tool).T


def null_space_projector(base_J_tool: np.ndarray, rcond: float = 1e-12) -> np.ndarray:
    """I − J⁺J, n×n: projects joint velocities onto motions that leave the tool still."""
    base_J_tool = _jacobian(base_J_tool, "null_space_projector")
    n = base_J_tool.shape[1]
    return np.eye(n) - pinv(base_J_tool, rcond) @ base_J_tool


# ---------------------------------------------------------------------------
# Secondary objectives: gradients to *ascend*, shape (n,)


def joint_limit_gradient(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Gradient of −Σ ((q − q_mid)/(q_max − q_min))²: pushes joints toward mid-range.

    Joints without finite limits contribute nothing.
    """
    lower, upper = robot.lower, robot.upper
    finite = np.isfinite(lower) & np.isfinite(upper)
    grad = np.zeros(robot.dof)
    span = np.where(finite, upper - lower, 1.0)
    mid = np.where(finite, 0.5 * (upper + lower), 0.0)
    grad[finite] = -2.0 * (q[finite] - mid[finite]) / span[finite] ** 2
    return grad


def manipulability_gradient(robot: Robot, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Gradient of √det(J Jᵀ) by central differences of the generated Jacobian."""
    grad = np.empty(robot.dof)
    for k in range(robot.dof):
        e = np.zeros(robot.dof)
        e[k] = h
        hi = measures(robot.jacobian(q + e)).manipulability
        lo = measures(robot.jacobian(q - e)).manipulability
        grad[k] = (hi - lo) / (2 * h)
    return grad


def rest_pose_gradient(q_rest: np.ndarray) -> SecondaryObjective:
    """Objective −½|q − q_rest|²: pulls toward a preferred configuration."""
    rest = np.asarray(q_rest, dtype=float)

    def gradient(robot: Robot, q: np.ndarray) -> np.ndarray:
        return rest - q

    return gradient


def resolved_rate(robot: Robot, q: np.ndarray, base_xdot_tool: np.ndarray, *,
                  objective: SecondaryObjective | None = None, gain: float = 1.0,
                  epsilon: float = 0.04, lambda_max: float = 0.04) -> np.ndarray:
    """Joint velocities q̇ = J# ẋ + (I − J⁺J) k ∇w(q).

    Args:
        robot: a loaded robot.
        q: configuration, shape (n,) [rad or m].
        base_xdot_tool: desired tool twist (v; ω), shape (6,) [m/s, rad/s], base axes.
        objective: secondary objective gradient (e.g. ``joint_limit_gradient``); None for none.
        gain: k, scale of the secondary motion [1/s].
        epsilon, lambda_max: singularity band and maximum damping (see ``damping``);
            J# is the exact pseudo-inverse outside the band, DLS inside.

    Returns:
        q̇, shape (n,) [rad/s or m/s].
    """
    q = np.asarray(q, dtype=float)
    xdot = np.asarray(base_xdot_tool, dtype=float)
    if xdot.shape != (6,):
        raise ValueError(f"resolved_rate: base_xdot_tool has shape {xdot.shape}, expected (6,) - (v; w) [m/s, rad/s]")
    jac = robot.jacobian(q)
    lam = damping(measures(jac).sigma_min, epsilon, lambda_max)
    primary = (dls(jac, lam) if lam > 0 else pinv(jac)) @ xdot
    if objective is None:
        return primary
    return primary + null_space_projector(jac) @ (gain * objective(robot, q))
