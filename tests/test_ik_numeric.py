"""Numeric IK (compiled LM): FK(IK(T)) = T for every task, limits, restarts, null-space pull, bounds."""

from __future__ import annotations

import time

import numpy as np
import pytest
from armgen.runtime import ik


def _targets(robot, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.lower, robot.upper, (count, robot.dof))
    return q, robot.tool_pose(q)


def _pose_error(robot, q: np.ndarray, targets: np.ndarray, task: str) -> np.ndarray:
    reached = robot.tool_pose(q)
    position = np.max(np.abs(reached[..., :3, 3] - targets[..., :3, 3]), axis=-1)
    if task == "position":
        return position
    if task == "weld":
        return np.maximum(position, np.max(np.abs(reached[..., :3, 2] - targets[..., :3, 2]), axis=-1))
    return np.max(np.abs(reached - targets).reshape(len(q), -1), axis=-1)


@pytest.mark.parametrize("task", ["pose", "position", "weld"])
def test_fk_of_ik_reaches_random_targets(welding7, task: str) -> None:
    robot = welding7["c"]
    _, targets = _targets(robot, 500, seed=1)
    result = ik.solve(robot, targets, task=task)
    assert result.success.mean() >= 0.995
    ok = result.success
    assert np.max(_pose_error(robot, result.q[ok], targets[ok], task)) < 1e-9
    assert np.all(result.residual[ok] <= 1e-10)
    assert np.all((result.q >= robot.lower) & (result.q <= robot.upper)), "limits respected"


def test_prismatic_robot_position_and_pose(scara4) -> None:
    robot = scara4["c"]
    _, targets = _targets(robot, 200, seed=2)
    for task in ("position", "pose"):
        result = ik.solve(robot, targets, task=task)
        assert result.success.mean() >= 0.99, task
        ok = result.success
        assert np.max(_pose_error(robot, result.q[ok], targets[ok], task)) < 1e-9
        assert np.all((result.q >= robot.lower - 1e-15) & (result.q <= robot.upper + 1e-15))


def test_single_equals_batch_and_is_deterministic(welding7) -> None:
    robot = welding7["c"]
    _, targets = _targets(robot, 8, seed=3)
    batch = ik.solve(robot, targets, seed=5)
    again = ik.solve(robot, targets, seed=5)
    assert np.array_equal(batch.q, again.q)
    one = ik.solve(robot, targets[3], seed=5 + 3)
    assert np.array_equal(one.q, batch.q[3]) and one.success == bool(batch.success[3])
    assert isinstance(one.residual, float) and isinstance(one.iterations, int)


def test_unreachable_target_reports_failure_with_residual(welding7) -> None:
    robot = welding7["c"]
    target = np.eye(4)
    target[:3, 3] = (2.5, 0.0, 0.8)  # 1.1 m beyond the 1.4 m reach
    start = time.perf_counter()
    result = ik.solve(robot, target, task="position", restarts=5)
    assert time.perf_counter() - start < 1.0, "bounded work"
    assert not result.success
    assert result.residual == pytest.approx(1.1, abs=1e-3), "closest reach: stretched toward the target"


def test_time_limit_bounds_a_hopeless_solve(welding7) -> None:
    robot = welding7["c"]
    target = np.eye(4)
    target[:3, 3] = (5.0, 5.0, 5.0)
    result = ik.solve(robot, target, restarts=1_000_000, max_iterations=1000, time_limit=0.02)
    assert not result.success
    assert result.restart < 1_000_000


def test_null_space_pull_toward_rest_pose(welding7) -> None:
    """With q_rest and a null-space gain, the same target is solved closer to q_rest."""
    robot = welding7["c"]
    q_true = np.radians([10.0, -35.0, 70.0, -50.0, 40.0, 20.0, 15.0])
    target = robot.tool_pose(q_true)
    rest = np.radians([10.0, -20.0, 40.0, -30.0, 20.0, 20.0, 15.0])
    plain = ik.solve(robot, target, q_true + 0.05)
    pulled = ik.solve(robot, target, q_true + 0.05, q_rest=rest, null_gain=0.05, max_iterations=400)
    assert plain.success and pulled.success
    assert np.linalg.norm(pulled.q - rest) < np.linalg.norm(plain.q - rest) - 1e-3


def test_bad_arguments(welding7) -> None:
    robot = welding7["c"]
    with pytest.raises(ValueError, match="task must be one of"):
        ik.solve(robot, np.eye(4), task="orientation")
    with pytest.raises(ValueError, match=r"base_T_target has shape \(3, 3\)"):
        ik.solve(robot, np.eye(3))
    with pytest.raises(ValueError, match=r"q0 has shape \(6,\)"):
        ik.solve(robot, np.eye(4), np.zeros(6))
    with pytest.raises(ValueError, match="tolerance must be a finite number"):
        ik.solve(robot, np.eye(4), tolerance=float("nan"))
    with pytest.raises(ValueError, match=r"base_T_target\[0, 3\] is nan"):
        bad = np.eye(4)
        bad[0, 3] = np.nan
        ik.solve(robot, bad)
    with pytest.raises(RuntimeError, match="no compiled IK solver"):
        ik.solve(welding7["casadi"], np.eye(4))


def test_tool_pose_jacobian_is_both_functions_and_the_finite_difference_jacobian(robot_case) -> None:
    """The fused function the solver iterates on: its pose is tool_pose's, its Jacobian jacobian's
    (each checked against Pinocchio elsewhere) and the central difference of its own pose."""
    from tests.helpers import fd_jacobian, random_q

    _, robots = robot_case
    rng = np.random.default_rng(7)
    for robot in robots.values():
        q = random_q(rng, robot, 16)
        pose, jac = robot.tool_pose_jacobian(q)
        assert np.max(np.abs(pose - robot.tool_pose(q))) < 1e-13
        assert np.max(np.abs(jac - robot.jacobian(q))) < 1e-12
        for k in range(4):
            fd = fd_jacobian(lambda x, r=robot: r.tool_pose_jacobian(x)[0], q[k])
            assert np.max(np.abs(jac[k] - fd)) < 1e-7


def test_one_start_for_a_batch_is_used_for_every_target(welding7) -> None:
    robot = welding7["c"]
    _, targets = _targets(robot, 20, seed=4)
    start = np.radians([5.0, -20.0, 40.0, -20.0, 10.0, 30.0, 0.0])
    shared = ik.solve(robot, targets, start)
    tiled = ik.solve(robot, targets, np.tile(start, (20, 1)))
    assert np.array_equal(shared.q, tiled.q) and np.array_equal(shared.iterations, tiled.iterations)
    single = ik.solve(robot, targets[3], start, seed=3)
    assert np.array_equal(single.q, shared.q[3]) and single.iterations == shared.iterations[3]
    assert isinstance(single.success, bool) and isinstance(single.iterations, int)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"max_iterations": 0}, r"max_iterations must be an integer in \[1, 1e9\], got 0"),
    ({"restarts": -1}, r"restarts must be an integer in \[0, 1e9\], got -1"),
    ({"lambda_min": -1.0}, r"lambda_min must be a finite number >= 0, got -1.0"),
    ({"time_limit": float("inf")}, r"time_limit must be a finite number >= -inf, got inf"),
    ({"null_gain": float("nan")}, r"null_gain must be a finite number >= 0, got nan"),
    ({"q_rest": np.zeros(3)}, r"q_rest has shape \(3,\)"),
    ({"q0": np.zeros((2, 7))}, r"q0 has shape \(2, 7\), expected \(7,\) for one target"),
])
def test_each_bad_option_is_named(welding7, kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        ik.solve(welding7["c"], np.eye(4), **kwargs)
