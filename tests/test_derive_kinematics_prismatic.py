"""Prismatic joints: scara4's quill and builder-made robots with several prismatic joints.

Checked the same way as the revolute robots (numpy reference, Pinocchio,
finite differences), plus properties that only hold for sliding joints.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from armgen.derive.model import Box, Inertial, RobotBuilder
from armgen.testing.references import dh_forward, dh_jacobian, pinocchio_model

from tests.helpers import BACKENDS, assert_close, fd_jacobian, random_q

TOL = 1e-12


def gantry(convention: str):
    """PPP + R: a Cartesian gantry with a rotary wrist, fixed thetas and offsets on the slides."""
    return (RobotBuilder(f"gantry_{convention}", convention=convention)
            .prismatic(a=0.1, alpha=-math.pi / 2, d=0.3, offset=0.05, theta=0.0, name="z")
            .prismatic(a=0.0, alpha=-math.pi / 2, offset=-0.1, theta=-math.pi / 2, name="x",
                       link=Box((0.5, 0.05, 0.05), (0.2, 0.0, 0.0), 2700.0))
            .prismatic(a=0.05, alpha=0.3, d=0.02, theta=0.4, name="y",
                       link=Inertial(1.5, (0.0, 0.1, 0.0), ((0.01, 0, 0), (0, 0.02, 0), (0, 0, 0.015))))
            .revolute(a=0.0, alpha=0.0, d=0.1, offset=0.2, name="wrist",
                      link=Box((0.05, 0.05, 0.1), (0.0, 0.0, -0.05), 2700.0))
            .base((0.5, -0.2, 1.0), (math.pi, 0.0, 0.1))
            .tool((0.0, 0.0, 0.15), (0.0, math.pi / 2, 0.0))
            .build())


def sliders(convention: str):
    """Prismatic joints only: the tool moves by a constant Jacobian and never rotates."""
    return (RobotBuilder(f"sliders_{convention}", convention=convention)
            .prismatic(a=0.2, alpha=0.5, d=0.1, theta=0.7)
            .prismatic(a=-0.1, alpha=-1.2, offset=0.3, theta=-2.0)
            .prismatic(a=0.0, alpha=math.pi / 2, d=0.4, link=Box((0.1, 0.2, 0.3), (0.0, 0.1, 0.0), 1000.0))
            .tool((0.1, 0.2, 0.3), (0.3, 0.2, 0.1))
            .build())


@pytest.fixture(scope="module", params=["standard", "modified"])
def gantry_robot(request, derived):
    model = gantry(request.param)
    return model, derived(model, kinematics_only=True)


@pytest.fixture(scope="module", params=["standard", "modified"])
def slider_robot(request, derived):
    model = sliders(request.param)
    return model, derived(model, kinematics_only=True)


@pytest.mark.parametrize("backend", BACKENDS)
def test_gantry_against_numpy_pinocchio_and_finite_differences(gantry_robot, backend):
    model, robots = gantry_robot
    robot = robots[backend]
    pm, tool_id = pinocchio_model(model)
    data = pm.createData()
    for q in random_q(np.random.default_rng(61), model, count=8):
        links, tool = dh_forward(model, q)
        assert_close(robot.tool_pose(q), tool, TOL, "tool pose vs numpy")
        assert_close(robot.link_poses(q), np.stack(links), TOL, "link poses vs numpy")
        assert_close(robot.jacobian(q), dh_jacobian(model, q), TOL, "Jacobian vs numpy")
        pin.framesForwardKinematics(pm, data, q)
        assert_close(robot.tool_pose(q), data.oMf[tool_id].homogeneous, TOL, "tool pose vs Pinocchio")
        assert_close(robot.jacobian(q), pin.computeFrameJacobian(pm, data, q, tool_id, pin.LOCAL_WORLD_ALIGNED),
                     TOL, "Jacobian vs Pinocchio")
        assert_close(robot.jacobian(q), fd_jacobian(robot.tool_pose, q), 1e-7, "Jacobian vs finite differences")


@pytest.mark.parametrize("backend", BACKENDS)
def test_prismatic_only_robot_is_affine_in_q(slider_robot, backend):
    _, robots = slider_robot
    robot = robots[backend]
    home = robot.tool_pose(np.zeros(3))
    jac0 = robot.jacobian(np.zeros(3))
    assert_close(jac0[3:], np.zeros((3, 3)), 0.0, "prismatic joints have no angular rows")
    for q in np.random.default_rng(62).uniform(-1, 1, (10, 3)):
        pose = robot.tool_pose(q)
        assert_close(pose[:3, :3], home[:3, :3], 1e-15, "the tool never rotates")
        assert_close(pose[:3, 3], home[:3, 3] + jac0[:3] @ q, 1e-14, "p(q) = p(0) + J q")
        assert_close(robot.jacobian(q), jac0, 1e-15, "constant Jacobian")
        assert_close(np.linalg.norm(jac0[:3], axis=0), np.ones(3), 1e-15, "unit slide directions")


@pytest.mark.parametrize("backend", BACKENDS)
def test_scara4_quill_slides_straight_down(scara4, backend):
    """scara4's elbow has alpha = 180°: the quill (joint 3) moves the tool along world -z, without rotating it."""
    robot = scara4[backend]
    for q in random_q(np.random.default_rng(63), robot, count=10):
        dq = 0.037
        moved = q.copy()
        moved[2] += dq
        before, after = robot.tool_pose(q), robot.tool_pose(moved)
        assert_close(after[:3, 3] - before[:3, 3], [0.0, 0.0, -dq], 1e-15, "tool displacement")
        assert_close(after[:3, :3], before[:3, :3], 1e-15, "tool rotation")
        assert_close(robot.jacobian(q)[:, 2], [0, 0, -1, 0, 0, 0], 1e-15, "quill Jacobian column")


def test_scara4_quill_height_and_offset(scara4, scara4_model):
    """Tool height = pedestal 0.4 - quill offset 0.05 - q3 - wrist d 0.02 - tool 0.06 (all along -z)."""
    robot = scara4["c"]
    for q3 in (0.0, 0.1, 0.2):
        height = robot.tool_pose(np.array([0.3, -0.4, q3, 1.0]))[2, 3]
        assert height == pytest.approx(0.4 - 0.05 - q3 - 0.02 - 0.06, abs=1e-15)
    assert [j.type for j in scara4_model.joints] == ["revolute", "revolute", "prismatic", "revolute"]
    assert scara4_model.joints[2].offset == 0.05
