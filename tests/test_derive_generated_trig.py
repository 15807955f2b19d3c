"""The generated C's inline sin/cos (templates/c/robot.c.jinja) against numpy's libm, over the whole range."""

from __future__ import annotations

import numpy as np
from armgen.derive import RobotBuilder


def test_inline_sin_cos_match_libm_to_two_ulp(derived) -> None:
    # One revolute joint, a = 1: tool_pose(q) holds cos q and sin q as [0,0] and [1,0].
    robot = derived(RobotBuilder("trig1").revolute(a=1.0, alpha=0.0, d=0.0).build(), kinematics_only=True)["c"]
    rng = np.random.default_rng(0)
    angles = np.concatenate([
        rng.uniform(-np.pi, np.pi, 20000),
        rng.uniform(-1e3, 1e3, 5000),
        rng.uniform(-6e5, 6e5, 2000),  # beyond 2^19 rad: the libm fallback
        np.arange(-64, 65) * (np.pi / 4),  # quadrant boundaries
        [0.0, -0.0, 1e-300, 5e-324, np.pi / 2, -np.pi / 2, 524287.9, 524288.0],
    ])
    pose = robot.tool_pose(angles[:, None])
    ulp = 2.0 * np.finfo(float).eps / 2  # one ulp of values in [0.5, 1)
    assert np.max(np.abs(pose[:, 0, 0] - np.cos(angles))) <= 2 * ulp
    assert np.max(np.abs(pose[:, 1, 0] - np.sin(angles))) <= 2 * ulp
