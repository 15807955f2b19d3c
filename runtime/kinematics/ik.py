"""Numeric inverse kinematics for any generated robot.

The solver loop runs in C (``generated/<robot>/<robot>_ik.c``, compiled with
the robot): Levenberg–Marquardt with Sugihara's damping
λ = |e|²/2 + λ_min on the generated ``tool_pose`` and ``jacobian``, joint
limits by projection, an optional null-space pull toward a rest pose, and
seeded random restarts. Work is bounded (restarts × iterations and a time
limit checked inside every start), so a solve never hangs. This module is the thin, checked Python API.

Tasks:
    ``"pose"``: the full tool pose; residual = |(p_target − p, log(R_target Rᵀ))|
    (metres and radians together).
    ``"position"``: the tool origin only [m].
    ``"weld"``: the tool origin and the tool axis z (the torch direction);
    the rotation about z is left free (residual includes |z_target − z|).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.robot import Robot

TASKS = {"pose": 0, "position": 1, "weld": 2}


@dataclass(slots=True)
class IKResult:
    """Solutions, one per target (leading axis N only for batches).

    ``q`` [rad or m]: the best configuration found; ``success``: residual ≤
    tolerance; ``residual``: task-error norm at ``q``; ``iterations``: LM steps
    over all starts; ``restart``: which start gave ``q`` (0 = from ``q0``).
    (Not frozen: a frozen dataclass costs 0.5 µs to build, a tenth of a solve.)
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
        base_T_target: desired tool pose(s) in the base frame, homogeneous, row-major: each a rigid
            transform (|RᵀR − I| ≤ 1e-6, det R > 0, last row 0 0 0 1 within 1e-6, finite), since LM
            would fit a scaled or projective "pose" as well as it can and report it solved.
        q0: start configuration(s), (n,) (for every target of a batch) or (N, n) [rad or m];
            default mid-range of the limits (0 where none). Any finite value: revolute joints are
            brought into the limits by whole turns.
        task: ``"pose"``, ``"position"`` or ``"weld"`` (see the module docstring).
        tolerance: success threshold on the residual norm (finite, ≥ 0).
        max_iterations: LM steps per start, an integer in [1, 1e9].
        restarts: random restarts (uniform within the limits) after the start from q0, an integer
            in [0, 1e9].
        seed: restart generator seed, an integer in [0, 2⁶⁴ − 1] (never a float: above 2⁵³ a float64
            would round it); target k of a batch uses seed + k (mod 2⁶⁴): same seed, same result.
        limits: keep q within the model's joint limits (a bool).
        q_rest, null_gain: pull toward q_rest in the Jacobian's null space, gain per step (0: off).
        time_limit: seconds (monotonic clock) per target, checked between starts and every 8 LM
            iterations; the best found so far is returned when exceeded (≤ 0: no limit, so the work
            is bounded only by restarts × max_iterations).
        lambda_min: damping floor (finite, ≥ 0).

    Returns:
        An ``IKResult``: ``q`` always finite; ``residual`` finite, or inf when the task error
        overflows (a target beyond ~1e150 m); ``success`` only for a finite residual ≤ tolerance.

    Raises:
        TypeError: an argument of the wrong type (a float for an integer, a bool for a number, a
            masked array, a non-real dtype); the message names the argument.
        ValueError: bad task, shapes, values (non-finite, out of range, not a rigid transform:
            the message names the argument, the entry or the batch index, and what is wrong).
        RuntimeError: the robot was not built with the compiled IK (CasADi backend).
        ValueError: a parametric build not bound to its parameters (use ``robot.at(p)``).

    The compiled extension checks every other argument (so this wrapper stays thin: about 1 µs of
    a solve is Python).
    """
    if not isinstance(robot, Robot):
        raise TypeError(f"ik.solve: robot must be an armgen Robot (armgen.runtime.load), got {type(robot).__name__}")
    try:
        ik = robot.ik
    except AttributeError:
        raise RuntimeError(f"ik.solve: {robot.name} (backend {robot.backend}) has no compiled IK solver; "
                           f"load it with backend='c'") from None
    code = TASKS.get(task) if isinstance(task, str) else None
    if code is None:
        raise ValueError(f"ik.solve: task must be one of {', '.join(map(repr, TASKS))}, got {task!r}")
    if limits is not True and limits is not False and not isinstance(limits, np.bool_):
        raise TypeError(f"ik.solve: limits must be True or False, got {limits!r} ({type(limits).__name__})")
    if q0 is None:
        q0 = _mid_range(robot)
    lower, upper = (robot._lower, robot._upper) if limits else (None, None)
    # The options by name: the fields of <robot>_ik_options (<robot>_ik.h), which the binding parses into it.
    extra = {}
    if robot.parametric:  # its solver takes the model parameters too: those the robot is bound to
        if robot.bound_parameters is None:
            raise ValueError(f"ik.solve: {robot.name} is a parametric build; bind its model parameters first: "
                             f"ik.solve(robot.at(p), ...) (robot.at(robot.nominal_parameters) for the model file's)")
        extra["p"] = robot.bound_parameters
    result = ik(base_T_target, q0, task=code, max_iterations=max_iterations, restarts=restarts,
                tolerance=tolerance, lambda_min=lambda_min, time_limit=time_limit, lower=lower, upper=upper,
                q_rest=q_rest, null_gain=null_gain, seed=seed, **extra)
    return IKResult(*result)


def _mid_range(robot: Robot) -> np.ndarray:
    """The default start: mid-range of the limits, 0 for unlimited joints [rad or m]."""
    mid = np.where(np.isfinite(robot.lower) & np.isfinite(robot.upper), 0.5 * (robot.lower + robot.upper), 0.0)
    mid.flags.writeable = False
    return mid
