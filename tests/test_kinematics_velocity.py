"""J'(q, qd), the closed-form null-space vector, and the runtime's velocity-kinematics tools."""

from __future__ import annotations

import numpy as np
import pytest
from armgen.runtime import velocity as vk

from tests.helpers import random_q

H = 1e-6


def test_jacobian_derivative_matches_finite_differences(robot_case) -> None:
    _, robots = robot_case
    for robot in robots.values():
        rng = np.random.default_rng(3)
        q, qd = random_q(rng, robot), rng.uniform(-1.5, 1.5, robot.dof)
        fd = (robot.jacobian(q + H * qd) - robot.jacobian(q - H * qd)) / (2 * H)
        assert np.max(np.abs(robot.jacobian_derivative(q, qd) - fd)) < 1e-7


def test_null_space_vector_is_the_svd_null_vector(welding7) -> None:
    rng = np.random.default_rng(8)
    for robot in welding7.values():
        for q in random_q(rng, robot, 20):
            jac = robot.jacobian(q)
            n = robot.null_space_vector(q)
            assert np.max(np.abs(jac @ n)) < 1e-13 * max(1.0, np.linalg.norm(n))
            v = np.linalg.svd(jac)[2][-1]  # right singular vector of the zero singular value
            assert abs(abs(v @ n) / np.linalg.norm(n) - 1.0) < 1e-10, "n parallel to the SVD null vector"
            # Cauchy-Binet: |n| = sqrt(det(J J')), the manipulability.
            assert np.linalg.norm(n) == pytest.approx(vk.measures(jac).manipulability, rel=1e-9)


def test_null_space_vector_is_the_planar_self_motion(welding7) -> None:
    """welding7's self-motion uses only the parallel joints 2-5: the wrist centre and the tool stay put.

    Independent closed form (the corrected version of the report's printed 7x1 vector): with r_k the
    in-plane vector from joint k's axis to the wrist centre, (n2, n3, n4) ∝ (r3 × r4, r4 × r2, r2 × r3)
    and n5 = -(n2 + n3 + n4) keeps the tool orientation.
    """
    robot = welding7["c"]
    rng = np.random.default_rng(9)
    for q in random_q(rng, robot, 10):
        frames = robot.link_poses(q)
        wrist = frames[4][:3, 3]
        axis = frames[0][:3, 2]  # z1: the common axis of joints 2-5
        r = {k: wrist - frames[k - 2][:3, 3] for k in (2, 3, 4)}  # joint k sits at the origin of frame k-1

        def cross(a: np.ndarray, b: np.ndarray, axis: np.ndarray = axis) -> float:
            return float(np.cross(a, b) @ axis)

        planar = np.array([0.0, cross(r[3], r[4]), cross(r[4], r[2]), cross(r[2], r[3]), 0.0, 0.0, 0.0])
        planar[4] = -planar[1:4].sum()
        n = robot.null_space_vector(q)
        assert abs(n[0]) + abs(n[5]) + abs(n[6]) < 1e-12 * np.linalg.norm(n)
        cosine = abs(planar @ n) / (np.linalg.norm(planar) * np.linalg.norm(n))
        assert cosine == pytest.approx(1.0, abs=1e-10)


def test_null_space_vector_vanishes_at_singularity(welding7) -> None:
    assert np.max(np.abs(welding7["c"].null_space_vector(np.zeros(7)))) < 1e-15


def test_measures_and_inverses(welding7) -> None:
    robot = welding7["c"]
    q = np.radians([0, -30, 60, -30, 45, 0, 0])
    jac = robot.jacobian(q)
    m = vk.measures(jac)
    assert m.manipulability == pytest.approx(np.sqrt(np.linalg.det(jac @ jac.T)), rel=1e-12)
    assert m.condition == pytest.approx(m.sigma[0] / m.sigma[-1])
    j_pinv = vk.pinv(jac)
    np.testing.assert_allclose(jac @ j_pinv, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(vk.dls(jac, 0.0), j_pinv, atol=1e-10)
    p = vk.null_space_projector(jac)
    np.testing.assert_allclose(jac @ p, 0.0, atol=1e-12)
    np.testing.assert_allclose(p @ p, p, atol=1e-12)
    assert vk.measures(robot.jacobian(np.zeros(7))).condition == float("inf")


def test_damping_grows_near_singularity() -> None:
    assert vk.damping(0.5) == 0.0
    assert 0.0 < vk.damping(0.03) < vk.damping(0.01) < vk.damping(0.0) == pytest.approx(0.04)


def test_dls_bounds_joint_speed_at_singularity(welding7) -> None:
    robot = welding7["c"]
    q = np.radians([0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 0.0])  # almost stretched
    xdot = np.array([0.1, 0, 0, 0, 0, 0])  # push outward, along the singular direction
    qd = vk.resolved_rate(robot, q, xdot)
    assert np.max(np.abs(qd)) < 0.1 / (2 * 0.039) + 1e-9, "DLS keeps |qd| <= |xdot| / (2 lambda)"


def test_pure_null_space_motion_keeps_the_tool_still(welding7) -> None:
    """Integrate qd = k n(q) for 1000 steps: the joints move, the tool pose error per step stays below 1e-9."""
    robot = welding7["c"]
    q = np.radians([10.0, -30.0, 60.0, -40.0, 30.0, 20.0, 10.0])
    start = robot.tool_pose(q)
    dt, previous = 1e-3, start
    worst = 0.0
    q0 = q.copy()
    for _ in range(1000):
        # RK4 on the unit null direction (its sign kept continuous)
        def f(x: np.ndarray) -> np.ndarray:
            n = robot.null_space_vector(x)
            return n / np.linalg.norm(n)
        k1 = f(q)
        k2 = f(q + 0.5 * dt * k1)
        k3 = f(q + 0.5 * dt * k2)
        k4 = f(q + dt * k3)
        q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        pose = robot.tool_pose(q)
        worst = max(worst, float(np.max(np.abs(pose - previous))))
        previous = pose
    assert np.max(np.abs(q - q0)) > 0.3, "the joints moved"
    assert worst < 1e-9
    assert np.max(np.abs(robot.tool_pose(q) - start)) < 1e-7


def test_resolved_rate_tracks_twist_and_uses_redundancy(welding7) -> None:
    robot = welding7["c"]
    q = np.radians([5.0, -30.0, 60.0, -30.0, 45.0, 10.0, 0.0])
    xdot = np.array([0.05, -0.02, 0.01, 0.0, 0.1, 0.0])
    for objective in (None, vk.joint_limit_gradient, vk.manipulability_gradient, vk.rest_pose_gradient(np.zeros(7))):
        qd = vk.resolved_rate(robot, q, xdot, objective=objective, gain=0.5)
        np.testing.assert_allclose(robot.jacobian(q) @ qd, xdot, atol=1e-10)
    base = vk.resolved_rate(robot, q, xdot)
    limits = vk.resolved_rate(robot, q, xdot, objective=vk.joint_limit_gradient, gain=1.0)
    assert np.linalg.norm(limits - base) > 1e-6, "the secondary objective changes the joint motion"
    with pytest.raises(ValueError, match=r"base_xdot_tool has shape \(3,\), expected \(6,\)"):
        vk.resolved_rate(robot, q, np.zeros(3))
