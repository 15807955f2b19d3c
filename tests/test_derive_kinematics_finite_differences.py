"""The generated Jacobian against central finite differences of the generated tool pose."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import BACKENDS, assert_close, fd_jacobian, random_q

FD_TOL = 1e-7


@pytest.mark.parametrize("backend", BACKENDS)
def test_jacobian_equals_finite_differences_of_tool_pose(kin_case, backend):
    model, robots = kin_case
    robot = robots[backend]
    rng = np.random.default_rng(21)
    for q in random_q(rng, model, count=6):
        fd = fd_jacobian(robot.tool_pose, q)
        jac = robot.jacobian(q)
        assert_close(jac[:3], fd[:3], FD_TOL, f"{model.name} {backend}: linear rows vs d(position)/dq")
        assert_close(jac[3:], fd[3:], FD_TOL, f"{model.name} {backend}: angular rows vs skew(ω) = dR/dq Rᵀ")


def test_finite_differences_detect_a_wrong_jacobian(welding7):
    """The finite-difference check is sensitive: a column swap or a sign flip would fail it."""
    robot = welding7["c"]
    q = random_q(np.random.default_rng(22), robot)
    fd = fd_jacobian(robot.tool_pose, q)
    jac = robot.jacobian(q)
    assert np.max(np.abs(jac[:, ::-1] - fd)) > 1e-3
    assert np.max(np.abs(-jac - fd)) > 1e-3
