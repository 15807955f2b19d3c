"""The parametric build (``<robot>_parametric``): the same functions with lengths and inertias as an argument.

At the nominal parameters it must equal the folded build; at changed
parameters it must equal a fresh derive of the model with those values (an
independent build: different constants folded at derive time).
"""

from __future__ import annotations

import armgen.runtime as rt
import numpy as np
import pytest
from armgen.derive.model import RobotModel

from tests.helpers import model_at, random_q

STATE_FUNCTIONS = {
    "tool_pose": 1, "jacobian": 1, "mass_matrix": 1, "gravity_vector": 1, "coriolis_matrix": 2,
    "nonlinear_effects": 2, "inverse_dynamics": 3, "forward_dynamics": 3, "kinetic_energy": 2,
    "potential_energy": 1,
}


@pytest.fixture(scope="module")
def parametric() -> rt.Robot:
    return rt.load("welding7_parametric")


def _args(robot, seed: int, count: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_q(rng, robot)] + [rng.uniform(-2, 2, robot.dof) for _ in range(count - 1)]


def test_parameters_listed_with_nominal_values(parametric, welding7_model: RobotModel) -> None:
    names = dict(zip(parametric.parameters, parametric.nominal_parameters, strict=True))
    assert names["d1"] == 0.8 and names["a2"] == 0.4 and names["d7"] == 0.2
    assert names["link1_mass"] == pytest.approx(22.95) and names["link7_com_z"] == -0.1
    assert names["link2_Iyy"] == welding7_model.joints[1].link.inertia[1][1]
    assert len(parametric.parameters) == len(set(parametric.parameters))


def test_nominal_parameters_equal_folded_build(parametric, welding7) -> None:
    folded = welding7["c"]
    p = parametric.nominal_parameters
    for name, count in STATE_FUNCTIONS.items():
        for seed in range(3):
            args = _args(folded, seed, count)
            expected = getattr(folded, name)(*args)
            np.testing.assert_allclose(getattr(parametric, name)(*args, p), expected, rtol=1e-12, atol=1e-12,
                                       err_msg=name)


def test_changed_parameters_equal_a_fresh_derive(parametric, welding7_model: RobotModel, derived) -> None:
    """Scale lengths and masses; compare with the model rebuilt with those numbers."""
    rng = np.random.default_rng(4)
    scale = dict(zip(parametric.parameters, rng.uniform(0.6, 1.5, len(parametric.parameters)), strict=True))
    # One scale for a link's three principal moments: independent ones can break the triangle inequality,
    # and the fresh derive refuses a physically unrealisable inertia (the parametric build takes any p).
    for key in parametric.parameters:
        if key.endswith(("_Iyy", "_Izz")):
            scale[key] = scale[key[:-3] + "Ixx"]
    p = parametric.nominal_parameters * np.array([scale[k] for k in parametric.parameters])
    model = model_at(welding7_model, dict(zip(parametric.parameters, p, strict=True)), "welding7_changed")
    fresh = derived(model)["c"]
    for name, count in STATE_FUNCTIONS.items():
        args = _args(fresh, 9, count)
        np.testing.assert_allclose(getattr(parametric, name)(*args, p), getattr(fresh, name)(*args),
                                   rtol=1e-11, atol=1e-11, err_msg=name)


def test_parameter_vector_checked(parametric) -> None:
    with pytest.raises(ValueError, match=r"tool_pose: p has shape \(3,\), expected \(30,\) or \(N, 30\)"):
        parametric.tool_pose(np.zeros(7), np.zeros(3))
    batch = parametric.tool_pose(np.zeros((4, 7)), np.tile(parametric.nominal_parameters, (4, 1)))
    assert batch.shape == (4, 4, 4)
