"""Generated dynamics against Pinocchio built from the same model (armgen.testing.references.pinocchio_model).

welding7, scara4 and the seeded random robots of RANDOM_CASES (n = 2..8, standard
and modified DH, random joint types, offsets, inertias, base and tool poses),
both backends, at seeded random states, to 1e-10 relative.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from armgen.testing.references import friction, pinocchio_model

from tests.helpers import BACKENDS, random_q

STATES = 4
RTOL = 1e-10


def _close(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    scale = max(1.0, float(np.max(np.abs(expected))))
    err = float(np.max(np.abs(np.asarray(actual) - expected)))
    assert err <= RTOL * scale, f"{what}: max error {err:.3g} (scale {scale:.3g})"


def _states(robot, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(STATES):
        yield random_q(rng, robot), rng.uniform(-2.0, 2.0, robot.dof), rng.uniform(-3.0, 3.0, robot.dof)


@pytest.mark.parametrize("backend", BACKENDS)
def test_dynamics_match_pinocchio(robot_case, backend: str) -> None:
    """Every case's D, g, h, C, tau, qdd against Pinocchio; a model's drive terms (puma560's, from the
    Robotics Toolbox) as Pinocchio's armature, its friction added to rnea's tau."""
    model, robots = robot_case
    robot = robots[backend]
    pm, _ = pinocchio_model(model)
    pm.armature = np.array([j.drive.reflected_inertia for j in model.joints])
    data = pm.createData()
    for q, qd, qdd in _states(robot, seed=7):
        crba = pin.crba(pm, data, q)
        mass = np.triu(crba) + np.triu(crba, 1).T
        gravity = pin.computeGeneralizedGravity(pm, data, q)
        nle = pin.nonLinearEffects(pm, data, q, qd)
        tau = pin.rnea(pm, data, q, qd, qdd) + friction(model, qd)
        _close(robot.mass_matrix(q), mass, f"{model.name} mass_matrix vs crba")
        _close(robot.gravity_vector(q), gravity, f"{model.name} gravity_vector vs computeGeneralizedGravity")
        _close(robot.nonlinear_effects(q, qd), nle, f"{model.name} nonlinear_effects vs nonLinearEffects")
        _close(robot.coriolis_vector(q, qd), nle - gravity, f"{model.name} coriolis_vector vs nle - g")
        _close(robot.coriolis_matrix(q, qd) @ qd + gravity, nle, f"{model.name} C(q, qd) qd + g vs nle")
        _close(robot.inverse_dynamics(q, qd, qdd), tau, f"{model.name} inverse_dynamics vs rnea")
        _close(robot.forward_dynamics(q, qd, tau), pin.aba(pm, data, q, qd, tau - friction(model, qd)),
               f"{model.name} forward vs aba")
        _close(robot.kinetic_energy(q, qd), 0.5 * qd @ mass @ qd, f"{model.name} kinetic_energy")


def test_rotor_inertia_and_friction_match_pinocchio_plus_friction(derived, welding7_model) -> None:
    """Drive terms: armature on D's diagonal (Pinocchio's model.armature); friction added to tau."""
    import dataclasses

    from armgen.derive.model import Drive

    rng = np.random.default_rng(3)
    joints = tuple(
        dataclasses.replace(j, drive=Drive(rotor_inertia=float(rng.uniform(1e-5, 1e-4)),
                                           gear_ratio=float(rng.uniform(50, 120)),
                                           viscous=float(rng.uniform(0.1, 2.0)), coulomb=float(rng.uniform(0, 3))))
        for j in welding7_model.joints)
    model = dataclasses.replace(welding7_model, name="welding7_drives", joints=joints, elementary=())
    robot = derived(model)["c"]
    pm, _ = pinocchio_model(model)
    pm.armature = np.array([j.drive.reflected_inertia for j in joints])
    data = pm.createData()
    for q, qd, qdd in _states(robot, seed=11):
        crba = pin.crba(pm, data, q)
        mass = np.triu(crba) + np.triu(crba, 1).T
        _close(robot.mass_matrix(q), mass, "mass_matrix with armature")
        tau = mass @ qdd + pin.nonLinearEffects(pm, data, q, qd) + friction(model, qd)
        _close(robot.inverse_dynamics(q, qd, qdd), tau, "inverse_dynamics with armature and friction")
        _close(robot.forward_dynamics(q, qd, tau), qdd, "forward_dynamics with armature and friction")
