"""Generated C against generated CasADi against the plain numpy DH reference; batches against single calls.

Every robot of ``conftest.ROBOT_CASES``: welding7, scara4 and seeded random
robots with 2..8 joints in both DH conventions.
"""

from __future__ import annotations

import numpy as np
import pytest
from armgen.testing.references import dh_forward, dh_jacobian, pose_matrix

from tests.helpers import BACKENDS, KIN_FUNCTIONS, assert_close, random_q

TOL = 1e-12


def reference(model, q: np.ndarray) -> dict[str, np.ndarray]:
    links, tool = dh_forward(model, q)
    return {"tool_pose": tool, "jacobian": dh_jacobian(model, q), "link_poses": np.stack(links)}


def test_c_casadi_and_numpy_reference_agree(kin_case):
    model, robots = kin_case
    rng = np.random.default_rng(11)
    for _ in range(10):
        q = random_q(rng, model)
        ref = reference(model, q)
        for backend in BACKENDS:
            for name in KIN_FUNCTIONS:
                got = getattr(robots[backend], name)(q)
                assert_close(got, ref[name], TOL, f"{model.name} {backend} {name} at q={q.tolist()}")
        for name in KIN_FUNCTIONS:
            assert_close(getattr(robots["c"], name)(q), getattr(robots["casadi"], name)(q), TOL,
                         f"{model.name} C vs CasADi {name}")


def test_batches_agree_with_reference(kin_case):
    model, robots = kin_case
    qs = random_q(np.random.default_rng(12), model, count=25)
    refs = [reference(model, q) for q in qs]
    for backend in BACKENDS:
        for name in KIN_FUNCTIONS:
            expected = np.stack([r[name] for r in refs])
            assert_close(getattr(robots[backend], name)(qs), expected, TOL, f"{model.name} {backend} {name} batch")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("count", [1, 7, 600])  # 600 >= 512: the C glue releases the GIL for such batches
def test_batch_equals_stacked_single_calls(kin_case, backend, count):
    """Batch = single calls to rounding: the C batch runs a SIMD lane kernel, which the compiler
    contracts (FMA) differently from the scalar call, so they may differ by an ulp or two (the
    CasADi backend is bit-identical)."""
    model, robots = kin_case
    qs = random_q(np.random.default_rng(13 + count), model, count=count)
    for name in KIN_FUNCTIONS:
        func = getattr(robots[backend], name)
        batch = func(qs)
        single = np.stack([func(q) for q in qs])
        assert batch.shape == single.shape
        scale = max(1.0, float(np.max(np.abs(single))))
        assert np.max(np.abs(batch - single)) <= 1e-14 * scale, (
            f"{model.name} {backend} {name}: batch differs from single calls by "
            f"{np.max(np.abs(batch - single)):.3g}")
        if backend == "casadi":
            assert np.array_equal(batch, single)


def test_output_shapes_and_dtypes(kin_case):
    model, robots = kin_case
    n = model.dof
    q = np.zeros(n)
    expected = {"tool_pose": (4, 4), "jacobian": (6, n), "link_poses": (n, 4, 4)}
    for backend in BACKENDS:
        for name, shape in expected.items():
            func = getattr(robots[backend], name)
            single, batch = func(q), func(np.zeros((3, n)))
            assert single.shape == shape and single.dtype == np.float64, (backend, name)
            assert batch.shape == (3, *shape) and batch.dtype == np.float64, (backend, name)
            assert single.flags.c_contiguous and batch.flags.c_contiguous


def test_tool_pose_is_a_rigid_transform_and_last_link_times_tool(kin_case):
    """Properties of the outputs themselves, whatever the reference says."""
    model, robots = kin_case
    rng = np.random.default_rng(14)
    tool = pose_matrix(model.tool)
    for backend in BACKENDS:
        robot = robots[backend]
        for q in random_q(rng, model, count=5):
            base_T_tool = robot.tool_pose(q)
            assert np.array_equal(base_T_tool[3], [0.0, 0.0, 0.0, 1.0])
            rot = base_T_tool[:3, :3]
            assert_close(rot @ rot.T, np.eye(3), 1e-13, "rotation not orthonormal")
            assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-13)
            links = robot.link_poses(q)
            for link in links:
                assert np.array_equal(link[3], [0.0, 0.0, 0.0, 1.0])
            assert_close(links[-1] @ tool, base_T_tool, TOL, "tool_pose != last link · tool")
            # The angular rows of the Jacobian are unit joint axes (revolute) or zero (prismatic).
            jac = robot.jacobian(q)
            for i, joint in enumerate(model.joints):
                norm = np.linalg.norm(jac[3:, i])
                assert norm == pytest.approx(1.0 if joint.type == "revolute" else 0.0, abs=1e-13)


@pytest.mark.parametrize("scale", [1e2, 1e4, 2.0**19, 1e6, 1e9, 1e15])
def test_large_joint_angles_c_matches_casadi(welding7, scara4, scale):
    """The C trig (with its own argument reduction) against CasADi's libm sin/cos far from the origin.

    Only revolute coordinates are large (scara4's quill stays in ±0.5 m), so the
    outputs stay O(1) and an absolute tolerance applies.
    """
    rng = np.random.default_rng(int(scale) % 1000)
    for robots in (welding7, scara4):
        qs = random_q(rng, robots["c"], count=200)
        revolute = np.array([j.type == "revolute" for j in robots["c"].joints])
        qs[:, revolute] = rng.uniform(-scale, scale, (200, int(revolute.sum())))
        for name in KIN_FUNCTIONS:
            assert_close(getattr(robots["c"], name)(qs), getattr(robots["casadi"], name)(qs), 2e-15,
                         f"{robots['c'].name} {name} at |q| ~ {scale:g}")


def test_tiny_and_signed_zero_angles(welding7, welding7_model):
    for q0 in (0.0, -0.0, 5e-324, -1e-300, 1e-9):
        q = np.full(7, q0)
        for backend in BACKENDS:
            assert_close(welding7[backend].tool_pose(q), reference(welding7_model, q)["tool_pose"], 1e-15,
                         f"{backend} q = {q0!r}")
