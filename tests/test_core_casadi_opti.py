"""robot.casadi(name): the generated CasADi Functions inside casadi.Opti problems (issue 18).

EXAMPLE is the README's example (the lead's README carries the same block, which tests/test_docs_readme.py
runs as well): a minimum-motion IK on ``tool_pose`` (its 4x4 output indexed as T[i, j]) and a time-optimal,
torque-limited rest-to-rest transfer by trapezoidal collocation on ``inverse_dynamics``. It is checked here
against the C backend: the IK's pose, and the transfer's torques and boundary conditions.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

EXAMPLE = """\
import casadi as ca
import numpy as np
from armgen.runtime import load

robot = load("welding7")
tool_pose = robot.casadi("tool_pose")        # q (7x1) -> base_T_tool (4x4), T[i, j] as numpy's
inverse_dynamics = robot.casadi("inverse_dynamics")  # (q, qd, qdd) -> tau, the generated Newton-Euler
effort = np.array([j.effort for j in robot.joints])      # N·m
speed = np.array([j.velocity for j in robot.joints])     # rad/s

# 1. Minimum-motion IK: move the tool 5 cm along x of the base, keeping its orientation.
q0 = robot.configurations["home"]
T0 = robot.tool_pose(q0)
target = T0[:3, 3] + [0.05, 0.0, 0.0]
opti = ca.Opti()
q = opti.variable(robot.dof)
T = tool_pose(q)
opti.minimize(ca.sumsqr(q - q0))
opti.subject_to(T[:3, 3] == target)
# The orientation error (three equations, zero when the rotations agree): half the sum of axis cross products.
opti.subject_to(sum(ca.cross(T[:3, i], T0[:3, i]) for i in range(3)) / 2 == 0)
opti.subject_to(opti.bounded(robot.lower, q, robot.upper))
opti.set_initial(q, q0)
opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
q_goal = opti.solve().value(q)
T_goal = robot.tool_pose(q_goal)
print(f"IK: tool moved by {np.round(T_goal[:3, 3] - T0[:3, 3], 6) + 0.0} m, rotation error "
      f"{np.abs(T_goal[:3, :3] - T0[:3, :3]).max():.1e}, |q - home| = {np.linalg.norm(q_goal - q0):.4f} rad")

# 2. Time-optimal rest-to-rest transfer home -> q_goal + 0.8 rad on joint 1, torques within 40 % of the limits:
#    trapezoidal collocation, K intervals, the torque of every knot from the generated inverse dynamics.
K = 20
q_end = q_goal + np.r_[0.8, np.zeros(robot.dof - 1)]
opti = ca.Opti()
Q, V, A = opti.variable(robot.dof, K + 1), opti.variable(robot.dof, K + 1), opti.variable(robot.dof, K + 1)
duration = opti.variable()
h = duration / K
opti.minimize(duration)
for k in range(K):
    opti.subject_to(Q[:, k + 1] == Q[:, k] + h / 2 * (V[:, k] + V[:, k + 1]))
    opti.subject_to(V[:, k + 1] == V[:, k] + h / 2 * (A[:, k] + A[:, k + 1]))
for k in range(K + 1):
    opti.subject_to(opti.bounded(-0.4 * effort, inverse_dynamics(Q[:, k], V[:, k], A[:, k]), 0.4 * effort))
    opti.subject_to(opti.bounded(-speed, V[:, k], speed))
opti.subject_to([Q[:, 0] == q0, Q[:, K] == q_end, V[:, 0] == 0, V[:, K] == 0])
opti.subject_to(opti.bounded(0.05, duration, 10.0))
opti.set_initial(duration, 2.0)
opti.set_initial(Q, np.linspace(q0, q_end, K + 1).T)
opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
sol = opti.solve()
tau = np.array([robot.inverse_dynamics(*(sol.value(X)[:, k] for X in (Q, V, A))) for k in range(K + 1)])
ratio = np.max(np.abs(tau) / effort)
print(f"transfer: {sol.value(duration):.3f} s, peak |tau| / limit = {ratio:.3f}")
assert ratio <= 0.4 + 1e-6
"""


def test_readme_opti_example_runs(tmp_path) -> None:
    script = tmp_path / "opti_example.py"
    script.write_text(EXAMPLE)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    assert lines[0].startswith("IK: tool moved by [0.05 0.   0.  ] m"), lines
    assert lines[1].startswith("transfer: ") and "peak |tau| / limit = 0.400" in lines[1], lines


def test_casadi_outputs_are_matrices_indexed_as_numpy(welding7) -> None:
    """T[i, j] of a CasADi output is numpy's T[i, j] (the transposed 16x1 reshape of before is gone), in
    both backends' robot.casadi; stacked 3-D outputs are (n*r) x c; the CasADi backend returns the C arrays."""
    import casadi as ca

    rng = np.random.default_rng(18)
    q, qd, qdd = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7)
    c = welding7["c"]
    for robot in welding7.values():
        f = robot.casadi("tool_pose")
        assert f.name_in() == ["q"] and f.name_out() == ["base_T_tool"]
        assert f.size_out(0) == (4, 4)
        np.testing.assert_allclose(np.array(f(q)), c.tool_pose(q), atol=1e-14)
        np.testing.assert_allclose(np.array(f(q=q)["base_T_tool"])[0, 3], c.tool_pose(q)[0, 3], atol=1e-14)
        J = robot.casadi("jacobian")
        assert J.size_out(0) == (6, 7)
        np.testing.assert_allclose(np.array(J(q)), c.jacobian(q), atol=1e-14)
        links = robot.casadi("link_poses")
        assert links.size_out(0) == (28, 4)
        np.testing.assert_allclose(np.array(links(q)).reshape(7, 4, 4), c.link_poses(q), atol=1e-14)
        dtau = robot.casadi("inverse_dynamics_derivatives")
        assert dtau.name_out() == ["dtau_dq", "dtau_dqd"]
        out = dtau(q=q, qd=qd, qdd=qdd)
        for name, ref in zip(("dtau_dq", "dtau_dqd"), c.inverse_dynamics_derivatives(q, qd, qdd), strict=True):
            np.testing.assert_allclose(np.array(out[name]), ref, rtol=1e-12, atol=1e-11)
        # CasADi's own AD of the generated inverse dynamics agrees with the generated derivative.
        qs = ca.SX.sym("q", 7)
        jac = ca.Function("j", [qs], [ca.jacobian(robot.casadi("inverse_dynamics")(qs, qd, qdd), qs)])
        np.testing.assert_allclose(np.array(jac(q)), c.inverse_dynamics_derivatives(q, qd, qdd)[0],
                                   rtol=1e-12, atol=1e-11)
    for name in ("tool_pose", "link_poses", "mass_matrix", "christoffel_symbols", "forward_dynamics_derivatives"):
        info = c.functions[name]
        args = [{"q": q, "qd": qd, "qdd": qdd, "tau": qdd}[a.name] for a in info.inputs]
        a, b = getattr(c, name)(*args), getattr(welding7["casadi"], name)(*args)
        for x, y in zip(a if isinstance(a, tuple) else (a,), b if isinstance(b, tuple) else (b,), strict=True):
            assert x.shape == y.shape
            np.testing.assert_allclose(y, x, rtol=1e-12, atol=1e-10, err_msg=name)


def test_casadi_unknown_name_says_what_exists(welding7) -> None:
    with pytest.raises(KeyError, match=r"no generated function 'tool_poses'.*tool_pose, jacobian"):
        welding7["c"].casadi("tool_poses")
