"""welding7 against the numbers of its spec (geometry at q = 0, wrist, parallel joints, elementary form)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from armgen.testing.references import elementary_forward, pose_matrix

from tests.helpers import BACKENDS, assert_close, random_q


@pytest.mark.parametrize("backend", BACKENDS)
def test_home_pose_is_stretched_along_x(welding7, backend):
    robot = welding7[backend]
    base_T_tool = robot.tool_pose(np.zeros(7))
    assert_close(base_T_tool[:3, 3], [1.4, 0.0, 0.8], 1e-15, "tool tip at q = 0")
    assert_close(base_T_tool[:3, 2], [1.0, 0.0, 0.0], 1e-15, "tool z axis at q = 0")
    links = robot.link_poses(np.zeros(7))
    expected_origins = [(0, 0, 0.8), (0.4, 0, 0.8), (0.8, 0, 0.8), (1.2, 0, 0.8), (1.2, 0, 0.8), (1.2, 0, 0.8),
                        (1.4, 0, 0.8)]
    assert_close(links[:, :3, 3], np.array(expected_origins, dtype=float), 1e-15, "link origins at q = 0")


@pytest.mark.parametrize("backend", BACKENDS)
def test_spherical_wrist_centre(welding7, backend):
    """Joints 5, 6, 7 intersect at the wrist centre, d7 = 0.2 m behind the tool tip along z7."""
    robot = welding7[backend]
    assert_close(robot.link_poses(np.zeros(7))[4, :3, 3], [1.2, 0.0, 0.8], 1e-15, "wrist centre at q = 0")
    for q in random_q(np.random.default_rng(51), robot, count=10):
        links = robot.link_poses(q)
        tool = robot.tool_pose(q)
        centre = tool[:3, 3] - 0.2 * tool[:3, 2]
        for k in (3, 4, 5):  # frames 4, 5, 6: the origins on the axes z4, z5, z6 of joints 5, 6, 7
            assert_close(links[k, :3, 3], centre, 1e-14, f"frame {k + 1} origin vs wrist centre")
        # The wrist centre does not move with q5, q6, q7.
        moved = q.copy()
        moved[4:] += (0.3, -0.7, 1.1)
        assert_close(robot.tool_pose(moved)[:3, 3] - 0.2 * robot.tool_pose(moved)[:3, 2], centre, 1e-14,
                     "wrist centre moved by wrist joints")


@pytest.mark.parametrize("backend", BACKENDS)
def test_joints_2_to_4_parallel_pitch_axes(welding7, backend):
    robot = welding7[backend]
    for q in random_q(np.random.default_rng(52), robot, count=5):
        links = robot.link_poses(q)
        z1, z2, z3 = links[0, :3, 2], links[1, :3, 2], links[2, :3, 2]  # axes of joints 2, 3, 4
        assert_close(np.cross(z1, z2), np.zeros(3), 1e-15, "z1 x z2")
        assert_close(np.cross(z1, z3), np.zeros(3), 1e-15, "z1 x z3")
        assert abs(z1[2]) < 1e-15  # horizontal: about world y rotated by q1
        assert_close(np.abs(z1), np.abs([-math.sin(q[0]), math.cos(q[0]), 0.0]), 1e-15, "pitch axis")


@pytest.mark.parametrize("backend", BACKENDS)
def test_home_is_singular_and_a_bent_pose_is_not(welding7, backend):
    robot = welding7[backend]
    assert np.linalg.matrix_rank(robot.jacobian(np.zeros(7)), tol=1e-9) < 6
    q = np.radians([10, -30, 60, -30, 45, 20, 0])
    assert np.linalg.svd(robot.jacobian(q), compute_uv=False)[-1] > 1e-2


@pytest.mark.parametrize("backend", BACKENDS)
def test_dh_chain_equals_elementary_transforms(welding7, welding7_model, backend):
    """The report's "homogeneous transformation" sequence (numpy) against the generated DH chain."""
    robot = welding7[backend]
    assert len(welding7_model.elementary) == 14
    tool = pose_matrix(welding7_model.tool)
    qs = random_q(np.random.default_rng(53), robot, count=50)
    batch = robot.tool_pose(qs)
    for q, got in zip(qs, batch, strict=True):
        assert_close(got, elementary_forward(welding7_model.elementary, q) @ tool, 5e-15, f"q={q.tolist()}")


def test_elementary_tool_rotation_is_the_spec_F(welding7_model):
    """The constant tail of the sequence is F = Rz(-90°) Rx(-90°) after Tx(0.2)."""
    tail = welding7_model.elementary[-3:]
    assert [(s.op, s.joint) for s in tail] == [("Tx", None), ("Rz", None), ("Rx", None)]
    assert tail[0].value == 0.2
    assert tail[1].value == pytest.approx(-math.pi / 2, abs=1e-16)
    assert tail[2].value == pytest.approx(-math.pi / 2, abs=1e-16)
