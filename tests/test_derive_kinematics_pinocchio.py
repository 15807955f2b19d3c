"""Generated kinematics against Pinocchio built joint by joint from the same model (tests/references.py)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from armgen.testing.references import pinocchio_model

from tests.helpers import BACKENDS, assert_close, random_q

TOL = 1e-12


@pytest.mark.parametrize("backend", BACKENDS)
def test_tool_and_link_poses_and_jacobian_equal_pinocchio(kin_case, backend):
    model, robots = kin_case
    robot = robots[backend]
    pm, tool_id = pinocchio_model(model)
    data = pm.createData()
    link_ids = [pm.getFrameId(f"link{i + 1}") for i in range(model.dof)]
    rng = np.random.default_rng(31)
    for q in random_q(rng, model, count=8):
        pin.framesForwardKinematics(pm, data, q)
        where = f"{model.name} {backend} q={q.tolist()}"
        assert_close(robot.tool_pose(q), data.oMf[tool_id].homogeneous, TOL, f"{where}: tool pose")
        links = robot.link_poses(q)
        for i, fid in enumerate(link_ids):
            assert_close(links[i], data.oMf[fid].homogeneous, TOL, f"{where}: link {i + 1} pose")
        jac = pin.computeFrameJacobian(pm, data, q, tool_id, pin.LOCAL_WORLD_ALIGNED)
        assert_close(robot.jacobian(q), jac, TOL, f"{where}: Jacobian (LOCAL_WORLD_ALIGNED)")


def test_pinocchio_batch(kin_case):
    """A batch call against Pinocchio configuration by configuration."""
    model, robots = kin_case
    pm, tool_id = pinocchio_model(model)
    data = pm.createData()
    qs = random_q(np.random.default_rng(32), model, count=16)
    expected_pose, expected_jac = [], []
    for q in qs:
        pin.framesForwardKinematics(pm, data, q)
        expected_pose.append(data.oMf[tool_id].homogeneous.copy())
        expected_jac.append(pin.computeFrameJacobian(pm, data, q, tool_id, pin.LOCAL_WORLD_ALIGNED))
    for backend in BACKENDS:
        assert_close(robots[backend].tool_pose(qs), np.stack(expected_pose), TOL, f"{backend} tool_pose batch")
        assert_close(robots[backend].jacobian(qs), np.stack(expected_jac), TOL, f"{backend} jacobian batch")

