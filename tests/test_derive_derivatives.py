"""Generated derivatives (issue 18) against Pinocchio's analytical ones and against finite differences.

``inverse_dynamics_derivatives`` against ``pin.computeRNEADerivatives`` and ``forward_dynamics_derivatives``
against ``pin.computeABADerivatives`` (Pinocchio built from the same model, its ``armature`` the reflected
rotor inertia; the drive's viscous friction, which Pinocchio does not have, added to its derivative: b on
∂τ/∂q̇'s diagonal, −D⁻¹ b for ∂q̈/∂q̇), for welding7, scara4, puma560, six of the seeded random chains of
``RANDOM_CASES`` (n = 3, 5, 7, standard and modified DH) and a random chain of placed joints. Central
finite differences of the generated ``inverse_dynamics``, ``forward_dynamics`` and ``tool_pose`` (which the
derivatives share no code with) for welding7 with asymmetric Coulomb friction, in both backends. Batch
calls against single ones.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from armgen.testing.references import friction, pinocchio_model, random_placed_model

from tests.helpers import BACKENDS, RANDOM_CASES, random_case_id, random_q

RTOL = 1e-9
FD_STEP = 1e-6
FD_RTOL = 1e-6


def _close(actual: np.ndarray, expected: np.ndarray, what: str, rtol: float = RTOL) -> float:
    scale = max(1.0, float(np.max(np.abs(expected))))
    err = float(np.max(np.abs(np.asarray(actual) - expected)))
    assert err <= rtol * scale, f"{what}: max error {err:.3g} (scale {scale:.3g})"
    return err / scale


def _pinocchio(model):
    pm, _ = pinocchio_model(model)
    pm.armature = np.array([j.drive.reflected_inertia for j in model.joints])
    return pm, pm.createData()


def _check_against_pinocchio(model, robot, seed: int, states: int = 3) -> None:
    pm, data = _pinocchio(model)
    viscous = np.diag([j.drive.viscous for j in model.joints])
    rng = np.random.default_rng(seed)
    for k in range(states):
        q = random_q(rng, robot)
        # The last state at rest: Coulomb's derivative there is taken as 0 (the docstring's convention).
        qd = np.zeros(robot.dof) if k == states - 1 else rng.uniform(-2.0, 2.0, robot.dof)
        qdd, tau = rng.uniform(-3.0, 3.0, robot.dof), rng.uniform(-5.0, 5.0, robot.dof)
        dq, dqd, _ = pin.computeRNEADerivatives(pm, data, q, qd, qdd)
        got_q, got_qd = robot.inverse_dynamics_derivatives(q, qd, qdd)
        _close(got_q, dq, f"{model.name} dtau_dq vs computeRNEADerivatives")
        _close(got_qd, dqd + viscous, f"{model.name} dtau_dqd vs computeRNEADerivatives + viscous")
        aq, aqd, minv = pin.computeABADerivatives(pm, data, q, qd, tau - friction(model, qd))
        minv = np.triu(minv) + np.triu(minv, 1).T
        got = robot.forward_dynamics_derivatives(q, qd, tau)
        # D⁻¹'s scale (light distal links: large entries) bounds the error of all three.
        scale = max(1.0, float(np.max(np.abs(minv))))
        _close(got[0] / scale, aq / scale, f"{model.name} dqdd_dq vs computeABADerivatives")
        _close(got[1] / scale, (aqd - minv @ viscous) / scale, f"{model.name} dqdd_dqd vs computeABADerivatives")
        _close(got[2] / scale, minv / scale, f"{model.name} dqdd_dtau vs Minv")


@pytest.mark.parametrize("name", ["welding7", "scara4", "puma560"])
def test_derivatives_match_pinocchio(name: str, request) -> None:
    """The shipped robots (puma560 with its drive terms), both backends."""
    model = request.getfixturevalue(f"{name}_model")
    for robot in request.getfixturevalue(name).values():
        _check_against_pinocchio(model, robot, seed=18)


# Random chains of RANDOM_CASES (the robot_case builds): odd n, both conventions. Each compiles its
# derivatives extension on the first call (an 8-joint chain: seconds), so not all fourteen.
DERIVATIVE_CASES = [c for c in RANDOM_CASES if c[0] in (3, 5, 7)]


@pytest.mark.parametrize("case", DERIVATIVE_CASES, ids=[random_case_id(c) for c in DERIVATIVE_CASES])
def test_derivatives_of_random_chains_match_pinocchio(random_robot, case) -> None:
    model, robots = random_robot(case)
    _check_against_pinocchio(model, robots["c"], seed=18)


def test_derivatives_of_placed_joints_match_pinocchio(derived) -> None:
    """Joints placed by an origin transform about arbitrary axes (URDF-style), revolute and prismatic."""
    model = random_placed_model(np.random.default_rng(1804), 4, name="placed_derivatives")
    _check_against_pinocchio(model, derived(model)["c"], seed=5)


@pytest.fixture(scope="module")
def welding7_friction(derived, welding7_model):
    """welding7 with viscous and asymmetric Coulomb friction on every joint and rotor inertia."""
    from armgen.derive.model import Drive

    rng = np.random.default_rng(118)
    joints = tuple(dataclasses.replace(j, drive=Drive(
        rotor_inertia=float(rng.uniform(1e-5, 1e-4)), gear_ratio=float(rng.uniform(50, 120)),
        viscous=float(rng.uniform(0.1, 2.0)), coulomb=float(rng.uniform(0.5, 3.0)),
        coulomb_negative=float(rng.uniform(0.5, 3.0)))) for j in welding7_model.joints)
    model = dataclasses.replace(welding7_model, name="welding7_friction", joints=joints, elementary=())
    return model, derived(model)


def _central(f, args: tuple[np.ndarray, ...], i: int = 0, h: float = FD_STEP) -> np.ndarray:
    """∂f(*args)/∂args[i] by central differences, shape f(...).shape + (len(args[i]),)."""
    cols = []
    for k in range(len(args[i])):
        e = np.zeros_like(args[i])
        e[k] = h
        plus = [*args[:i], args[i] + e, *args[i + 1:]]
        minus = [*args[:i], args[i] - e, *args[i + 1:]]
        cols.append((np.asarray(f(*plus)) - np.asarray(f(*minus))) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("backend", BACKENDS)
def test_derivatives_match_finite_differences(welding7_friction, backend: str) -> None:
    """inverse and forward dynamics of welding7 with drives (q̇ away from 0, where Coulomb is flat)."""
    model, robots = welding7_friction
    robot = robots[backend]
    _check_against_pinocchio(model, robot, seed=3, states=2)
    rng = np.random.default_rng(21)
    for _ in range(3):
        q = random_q(rng, robot)
        qd = rng.uniform(0.2, 2.0, robot.dof) * rng.choice([-1.0, 1.0], robot.dof)  # |q̇| ≥ 0.2 ≫ the step
        qdd, tau = rng.uniform(-3.0, 3.0, robot.dof), rng.uniform(-20.0, 20.0, robot.dof)
        dq, dqd = robot.inverse_dynamics_derivatives(q, qd, qdd)
        state = (q, qd, qdd)
        _close(dq, _central(robot.inverse_dynamics, state, 0), "dtau_dq vs FD", FD_RTOL)
        _close(dqd, _central(robot.inverse_dynamics, state, 1), "dtau_dqd vs FD", FD_RTOL)
        _close(robot.mass_matrix(q), _central(robot.inverse_dynamics, state, 2), "dtau_dqdd = D vs FD", FD_RTOL)
        aq, aqd, atau = robot.forward_dynamics_derivatives(q, qd, tau)
        state = (q, qd, tau)
        _close(aq, _central(robot.forward_dynamics, state, 0), "dqdd_dq vs FD", FD_RTOL)
        _close(aqd, _central(robot.forward_dynamics, state, 1), "dqdd_dqd vs FD", FD_RTOL)
        _close(atau, _central(robot.forward_dynamics, state, 2), "dqdd_dtau vs FD", FD_RTOL)
        _close(atau @ robot.mass_matrix(q), np.eye(robot.dof), "dqdd_dtau D = I")


@pytest.mark.parametrize("name", ["welding7", "puma560", "scara4"])
def test_tool_pose_derivative_matches_finite_differences_and_jacobian(name: str, request) -> None:
    for backend, robot in request.getfixturevalue(name).items():
        rng = np.random.default_rng(7)
        for _ in range(3):
            q = random_q(rng, robot)
            dT = robot.tool_pose_derivative(q)
            assert dT.shape == (robot.dof, 4, 4)
            fd = np.moveaxis(_central(robot.tool_pose, (q,)), -1, 0)
            _close(dT, fd, f"{name} {backend} tool_pose_derivative vs FD", FD_RTOL)
            J = robot.jacobian(q)
            R = robot.tool_pose(q)[:3, :3]
            _close(dT[:, :3, 3].T, J[:3], f"{name} translation column vs jacobian")
            skew = np.array([[[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]] for w in J[3:].T])
            _close(dT[:, :3, :3], skew @ R, f"{name} rotation vs [w_k]x R")
            assert np.all(dT[:, 3, :] == 0.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_derivative_batches_match_single_calls(welding7, backend: str) -> None:
    robot = welding7[backend]
    rng = np.random.default_rng(4)
    q, qd, x = random_q(rng, robot, 5), rng.uniform(-2, 2, (5, 7)), rng.uniform(-3, 3, (5, 7))
    for name in ("inverse_dynamics_derivatives", "forward_dynamics_derivatives"):
        batch = getattr(robot, name)(q, qd, x)
        assert all(b.shape == (5, 7, 7) for b in batch), name
        for k in range(5):
            for b, s in zip(batch, getattr(robot, name)(q[k], qd[k], x[k]), strict=True):
                np.testing.assert_allclose(b[k], s, rtol=1e-13, atol=1e-12)
    assert robot.tool_pose_derivative(q).shape == (5, 7, 4, 4)


def test_derivatives_have_their_own_first_call_extension(welding7) -> None:
    """The derivatives compile on their first call into _armgen_<robot>_derivatives, apart from the
    Christoffel symbols' extension (calling one group does not compile the other); tool_pose_derivative is
    in the main one."""
    modules = {f["name"]: f["module"] for f in welding7["c"].manifest["functions"]}
    assert modules["inverse_dynamics_derivatives"] == modules["forward_dynamics_derivatives"] \
        == "_armgen_welding7_derivatives"
    assert modules["christoffel_symbols"] == "_armgen_welding7_on_first_call"
    assert modules["tool_pose_derivative"] == modules["tool_pose"] == "_armgen_welding7"
    units = {u["source"]: u["module"] for u in welding7["c"].manifest["units"]}
    assert units["welding7_forward_dynamics_derivatives.c"] == "_armgen_welding7_derivatives"
    assert units["welding7_python_derivatives.c"] == "_armgen_welding7_derivatives"


def test_a_cse_block_may_not_use_its_own_symbols() -> None:
    """The chained forward-mode program is inlined before lowering: a CSE'd block's temporaries are emitted
    before all of its assignments, so a block using its own symbols would print them before they exist."""
    import symengine as se
    from armgen.derive.derivatives import inline
    from armgen.derive.functions import Arg, Block, FunctionSpec
    from armgen.derive.lower import lower

    x, a, b = se.symbols("x a b")
    chain = ((a, x * x + 1), (b, a * a * x + a))
    out = Arg("y", (), "1", "y", (b + a,))
    with pytest.raises(ValueError, match=r"f: a CSE'd block assigns b from a, which the same block assigns"):
        lower(FunctionSpec("f", "", (Arg("x", (), "1", "x", (x,)),), (out,), (), (Block(chain),)))
    (y,) = inline(list(chain), [b + a])
    assert lower(FunctionSpec("f", "", (Arg("x", (), "1", "x", (x,)),), (Arg("y", (), "1", "y", (y,)),))).ops > 0
    assert float(y.subs({x: 2.0})) == (5.0 * 5.0 * 2.0 + 5.0) + 5.0
