"""The generated regressor and base parameters (issue 17) against Pinocchio and inverse dynamics.

Pinocchio's ``computeJointTorqueRegressor`` has its ten columns per joint for the
inertia in the Pinocchio joint frame; ``pinocchio_model`` places each armgen link
frame at ``body`` in it (standard DH: the constant part of the DH row; modified
and placed: identity). The map from armgen's link-frame parameters to
Pinocchio's joint-frame ones is linear, T (10 × 10); it is taken from
Pinocchio itself (``SE3.act`` on ten random physical inertias), and
``Y[:, :10n] == Y_pinocchio @ blockdiag(T_i)`` column by column.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from armgen.testing.references import friction, pinocchio_model, random_model, random_placed_model

from tests.helpers import BACKENDS, random_q

STATES = 5
RTOL = 1e-10
STACK = 40  # random states stacked for the ranks


def _close(actual: np.ndarray, expected: np.ndarray, what: str) -> float:
    scale = max(1.0, float(np.max(np.abs(expected))))
    err = float(np.max(np.abs(np.asarray(actual) - expected)))
    assert err <= RTOL * scale, f"{what}: max error {err:.3g} (scale {scale:.3g})"
    return err


def _parameter_map(pm: pin.Model, joint_id: int) -> np.ndarray:
    """T with π_pinocchio(joint frame) = T π_armgen(link frame) for the body placement of ``joint_id``."""
    placement = pm.frames[pm.getFrameId(f"link{joint_id}")].placement
    rng = np.random.default_rng(joint_id)
    link, joint = [], []
    for _ in range(10):
        a = rng.normal(size=(3, 3))
        inertia = pin.Inertia(float(rng.uniform(0.5, 2.0)), rng.normal(size=3), a @ a.T + np.eye(3))
        link.append(inertia.toDynamicParameters())
        joint.append(placement.act(inertia).toDynamicParameters())
    return np.array(joint).T @ np.linalg.inv(np.array(link).T)


def _pinocchio_regressor(model, pm: pin.Model, data: pin.Data, q, qd, qdd) -> np.ndarray:
    """Pinocchio's regressor mapped to armgen's link-frame parameters (n × 10n)."""
    y = pin.computeJointTorqueRegressor(pm, data, q, qd, qdd)
    n = model.dof
    out = np.zeros((n, 10 * n))
    for j in range(n):
        out[:, 10 * j:10 * j + 10] = y[:, 10 * j:10 * j + 10] @ _parameter_map(pm, j + 1)
    return out


def _drive_columns(robot, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """The drive columns from their definition (armature q̈, viscous q̇, Coulomb ±1 moving), by name."""
    names = robot.dynamic_parameter_names
    n = robot.dof
    cols = []
    for name in names[10 * n:]:
        kind, k = name.rstrip("0123456789"), int(name[len(name.rstrip("0123456789")):]) - 1
        col = np.zeros(n)
        asymmetric = f"coulomb_negative{k + 1}" in names
        col[k] = {"armature": qdd[k], "viscous": qd[k],
                  "coulomb": (float(qd[k] > 0) if asymmetric else float(np.sign(qd[k]))),
                  "coulomb_negative": -float(qd[k] < 0)}[kind]
        cols.append(col)
    return np.array(cols).T


def _random_placed(derived):
    model = random_placed_model(np.random.default_rng(1705), 5, name="ident_placed5")
    return model, derived(model)


def _random_modified(derived):
    model = random_model(np.random.default_rng(1706), 6, "modified", name="ident_modified6")
    return model, derived(model)


CASES = ["welding7", "puma560", "scara4", "modified6", "placed5"]


@pytest.fixture(scope="module", params=CASES)
def case(request, derived):
    name = request.param
    if name == "modified6":
        return _random_modified(derived)
    if name == "placed5":
        return _random_placed(derived)
    return request.getfixturevalue(f"{name}_model"), request.getfixturevalue(name)


@pytest.mark.parametrize("backend", BACKENDS)
def test_regressor_equals_pinocchio_and_inverse_dynamics(case, backend: str) -> None:
    """Y π == inverse_dynamics == Pinocchio's rnea (+ armature, friction); the inertial columns equal
    Pinocchio's regressor columns in link-frame parameters; batch == single."""
    model, robots = case
    robot = robots[backend]
    n = robot.dof
    pi = robot.dynamic_parameters
    assert robot.functions["regressor"].outputs[0].shape == (n, len(pi))
    assert len(pi) >= 10 * n + 3 * n and robot.dynamic_parameter_names[:10] == (
        "m1", "mx1", "my1", "mz1", "Ixx1", "Ixy1", "Iyy1", "Ixz1", "Iyz1", "Izz1")
    pm, _ = pinocchio_model(model)
    pm.armature = np.array([j.drive.reflected_inertia for j in model.joints])
    data = pm.createData()
    rng = np.random.default_rng(17)
    q = random_q(rng, robot, STATES)
    qd, qdd = rng.uniform(-2, 2, (STATES, n)), rng.uniform(-3, 3, (STATES, n))
    ys = robot.regressor(q, qd, qdd)
    assert ys.shape == (STATES, n, len(pi))
    for k in range(STATES):
        y = robot.regressor(q[k], qd[k], qdd[k])
        _close(y, ys[k], f"{model.name} single vs batch")
        tau = pin.rnea(pm, data, q[k], qd[k], qdd[k]) + friction(model, qd[k])
        _close(y @ pi, robot.inverse_dynamics(q[k], qd[k], qdd[k]), f"{model.name} Y pi vs inverse_dynamics")
        _close(y @ pi, tau, f"{model.name} Y pi vs pinocchio rnea + friction")
        _close(y[:, :10 * n], _pinocchio_regressor(model, pm, data, q[k], qd[k], qdd[k]),
               f"{model.name} inertial columns vs computeJointTorqueRegressor")
        _close(y[:, 10 * n:], _drive_columns(robot, qd[k], qdd[k]), f"{model.name} drive columns")
        _close(robot.base_regressor(q[k], qd[k], qdd[k]), y[:, list(robot.parameter_sets.base_columns)],
               f"{model.name} base_regressor vs the kept columns")


def test_base_parameters_rank_and_regrouping(case) -> None:
    """b is the rank of the stacked regressor (Pinocchio's inertial columns with the drive columns); its inertial
    part the rank of Pinocchio's regressor alone; base_regressor is Y's kept columns and, for random standard
    parameters (not only the nominal ones), Y π == Y_base K π; unidentifiable columns are zero."""
    model, robots = case
    robot = robots["c"]
    n = robot.dof
    sets = robot.parameter_sets
    b = robot.manifest["base_parameters"]["count"]
    assert robot.base_parameters.shape == (b,) and robot.standard_to_base.shape == (b, len(sets.names))
    pm, _ = pinocchio_model(model)
    data = pm.createData()
    rng = np.random.default_rng(29)
    q = random_q(rng, robot, STACK)
    qd, qdd = rng.normal(0, 1.5, (STACK, n)), rng.normal(0, 3, (STACK, n))
    pin_rows = np.vstack([pin.computeJointTorqueRegressor(pm, data, q[k], qd[k], qdd[k]) for k in range(STACK)])
    drive_rows = np.vstack([_drive_columns(robot, qd[k], qdd[k]) for k in range(STACK)])

    def rank(a: np.ndarray) -> int:
        # columns scaled to unit norm; those that are rounding noise (Pinocchio's cos(pi/2) ~ 6e-17) left out
        norms = np.linalg.norm(a, axis=0)
        live = norms > 1e-10 * norms.max()
        s = np.linalg.svd(a[:, live] / norms[live], compute_uv=False)
        return int(np.sum(s > 1e-9 * s[0]))

    inertial_kept = sum(1 for c in sets.base_columns if c < 10 * n)
    assert inertial_kept == rank(pin_rows), f"{model.name}: inertial base count vs Pinocchio's rank"
    assert b == rank(np.hstack([pin_rows, drive_rows])), f"{model.name}: b vs rank with the drive columns"
    ys = robot.regressor(q, qd, qdd)
    ybs = robot.base_regressor(q, qd, qdd)
    _close(ybs, ys[:, :, list(sets.base_columns)], f"{model.name} base_regressor vs the kept columns")
    pi = rng.normal(size=(3, len(sets.names)))
    for p in pi:
        _close(ybs @ robot.to_base_parameters(p), ys @ p, f"{model.name} Y_base K pi vs Y pi")
    _close(ybs @ robot.base_parameters, robot.inverse_dynamics(q, qd, qdd), f"{model.name} base vs tau")
    zero = [sets.names.index(u) for u in sets.unidentifiable]
    assert np.all(ys[:, :, zero] == 0.0) or np.max(np.abs(ys[:, :, zero])) < 1e-12
    assert np.allclose(robot.to_base_parameters(pi), pi @ robot.standard_to_base.T)


def test_welding7_base_parameters_are_the_classic_regrouping(welding7) -> None:
    """welding7's joint 2 and 3 are parallel (a = 0.4 m): the textbook grouping Ixx2 - Iyy2 + a²(m2 + ...),
    Izz2 - a²(...); the base link's inertia only about its joint axis (y of frame 1); K maps them."""
    robot = welding7["c"]
    sets = robot.parameter_sets
    named = dict(zip(sets.base_names, sets.base_expressions, strict=True))
    assert named["mx2R"] == "0.4*m2 + mx2 + 0.4*m3 + 0.4*m4 + 0.4*m5 + 0.4*m6 + 0.4*m7"
    assert named["Ixx2R"].startswith("0.16*m2 + Ixx2 - Iyy2 + 0.16*m3")
    assert set(sets.unidentifiable) == {"m1", "mx1", "my1", "mz1", "Ixx1", "Ixy1", "Ixz1", "Iyz1", "Izz1"}
    assert "armature1" in named["Iyy1R"]
    row = sets.base_names.index("mx2R")
    k = robot.standard_to_base[row]
    assert {sets.names[c]: k[c] for c in np.flatnonzero(k)} == {
        "m2": 0.4, "mx2": 1.0, "m3": 0.4, "m4": 0.4, "m5": 0.4, "m6": 0.4, "m7": 0.4}


def test_parameter_sets_error_names_the_manifest() -> None:
    from armgen.runtime.core import parameters
    from armgen.runtime.core.manifest import ManifestError

    manifest = {"dynamic_parameters": [{"name": "m1", "unit": "kg", "value": 1.0}],
                "base_parameters": {"count": 2, "parameters": [], "standard_to_base": [[1.0]], "unidentifiable": []}}
    with pytest.raises(ManifestError, match=r"x/manifest\.json: dynamic_parameters/base_parameters: count 2"):
        parameters.read(manifest, "x")
    assert parameters.read({}, "x") is None
