"""Numeric inverse kinematics for any generated robot.

The solver loop runs in C (``generated/<robot>/<robot>_ik.c``, compiled with
the robot): Levenberg–Marquardt with Sugihara's damping
λ = |e|²/2 + λ_min on the generated ``tool_pose`` and ``jacobian``, joint
limits by projection, an optional null-space pull toward a rest pose, and
seeded random restarts. Work is bounded (restarts × iterations and a CPU-time
limit), so a solve never hangs. This module is the thin, checked Python API.

Tasks:
    ``"pose"``: the full tool pose; residual = |(p_target − p, log(R_target Rᵀ))|
    (metres and radians together).
    ``"position"``: the tool origin only [m].
    ``"weld"``: the tool origin and the tool axis z (the torch direction);
    the rotation about z is left free (residual includes |z_target − z|).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .robot import Robot

TASKS = {"pose": 0, "position": 1, "weld": 2}


@dataclass(frozen=True)
class IKResult:
    """Solutions, one per target (leading axis N only for batches).

    ``q`` [rad or m]: the best configuration found; ``success``: residual ≤
    tolerance; ``residual``: task-error norm at ``q``; ``iterations``: LM steps
    over all starts; ``restart``: which start gave ``q`` (0 = from ``q0``).
    """

    q: np.ndarray
    success: np.ndarray | bool
    residual: np.ndarray | float
    iterations: np.ndarray | int
    restart: np.ndarray | int


def solve(robot: Robot, base_T_target: np.ndarray, q0: np.ndarray | None = None, *, task: str = "pose",
          tolerance: float = 1e-10, max_iterations: int = 100, restarts: int = 20, seed: int = 0,
          limits: bool = True, q_rest: np.ndarray | None = None, null_gain: float = 0.0,
          time_limit: float = 0.05, lambda_min: float = 1e-12) -> IKResult:
    """Solve IK for one target (4, 4) or a batch (N, 4, 4).

    Args:
        robot: a robot loaded with the C backend.
        base_T_target: desired tool pose(s) in the base frame, homogeneous, row-major.
        q0: start configuration(s), (n,) or (N, n) [rad or m]; default mid-range of the limits (0 where none).
        task: ``"pose"``, ``"position"`` or ``"weld"`` (see the module docstring).
        tolerance: success threshold on the residual norm.
        max_iterations: LM steps per start.
        restarts: random restarts (uniform within the limits) after the start from q0.
        seed: restart generator seed (target k of a batch uses seed + k): same seed, same result.
        limits: keep q within the model's joint limits.
        q_rest, null_gain: pull toward q_rest in the Jacobian's null space, gain per step (0: off).
        time_limit: CPU seconds per target; the best found so far is returned when exceeded.
        lambda_min: damping floor.

    Raises:
        ValueError: bad task, shapes or option values (the message names the argument).
        RuntimeError: the robot was not built with the compiled IK (CasADi backend, parametric build).
    """
    ik = getattr(robot, "ik", None)
    if ik is None:
        raise RuntimeError(f"ik.solve: {robot.name} (backend {robot.backend}) has no compiled IK solver; "
                           f"load it with backend='c' (parametric builds have none)")
    if task not in TASKS:
        raise ValueError(f"ik.solve: task must be one of {', '.join(map(repr, TASKS))}, got {task!r}")
    for name, value, low in (("tolerance", tolerance, 0.0), ("time_limit", time_limit, -math.inf),
                             ("lambda_min", lambda_min, 0.0), ("null_gain", null_gain, 0.0)):
        if not math.isfinite(value) or value < low:
            raise ValueError(f"ik.solve: {name} must be a finite number >= {low}, got {value!r}")
    if max_iterations < 1 or restarts < 0:
        raise ValueError(f"ik.solve: need max_iterations >= 1 and restarts >= 0, got {max_iterations}, {restarts}")
    targets = np.asarray(base_T_target, dtype=float)
    if targets.shape[-2:] != (4, 4) or targets.ndim not in (2, 3):
        raise ValueError(f"ik.solve: base_T_target has shape {targets.shape}, expected (4, 4) or (N, 4, 4)")
    batched = targets.ndim == 3
    flat = np.ascontiguousarray(targets.reshape(-1, 16))
    count = flat.shape[0]
    lower, upper = (robot.lower, robot.upper) if limits else (None, None)
    if q0 is None:
        mid = np.where(np.isfinite(robot.lower) & np.isfinite(robot.upper), 0.5 * (robot.lower + robot.upper), 0.0)
        q0 = np.tile(mid, (count, 1))
    q0 = np.asarray(q0, dtype=float)
    if q0.shape == (robot.dof,):
        q0 = q0.reshape(1, robot.dof) if count == 1 else np.tile(q0, (count, 1))
    if q0.shape != (count, robot.dof):
        raise ValueError(f"ik.solve: q0 has shape {q0.shape}, expected ({robot.dof},) or ({count}, {robot.dof})")
    q, success, iterations, restart, residual = ik(
        flat, np.ascontiguousarray(q0), TASKS[task], int(max_iterations), int(restarts), float(tolerance),
        float(lambda_min), float(time_limit), lower, upper, None if q_rest is None else np.asarray(q_rest, float),
        float(null_gain), int(seed))
    if batched:
        return IKResult(q, success, residual, iterations, restart)
    return IKResult(q[0], bool(success[0]), float(residual[0]), int(iterations[0]), int(restart[0]))
