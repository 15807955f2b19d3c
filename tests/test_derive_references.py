"""The reference implementations themselves, against the welding7 spec's own numbers.

``tests/references.py`` is what the generated code is judged by (and what the
dynamics tests and benchmarks reuse), so it is checked here against figures
computed by hand from the spec, not against armgen.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from armgen.derive.model import Box, RobotBuilder
from armgen.testing.references import dh_forward, dh_jacobian, elementary_forward, pinocchio_model, random_model

from tests.helpers import assert_close

# welding7 at q = 0 (spec, "Inertia" table): box extents in world axes -> (mass, COM, world-axis diag inertia).
DENSITY = 2700.0
WORLD_BOXES = {
    1: ((0.1, 0.1, 0.85), (0.0, 0.0, 0.425)),
    2: ((0.5, 0.1, 0.1), (0.2, 0.0, 0.8)),
    3: ((0.5, 0.1, 0.1), (0.6, 0.0, 0.8)),
    4: ((0.5, 0.1, 0.1), (1.0, 0.0, 0.8)),
    7: ((0.3, 0.05, 0.05), (1.3, 0.0, 0.8)),
}


def box_world(size, center):
    a, b, c = size
    m = DENSITY * a * b * c
    return m, np.array(center), np.diag([m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)]) / 12.0


def test_numpy_dh_reference_at_home(welding7_model):
    links, tool = dh_forward(welding7_model, np.zeros(7))
    assert_close(tool[:3, 3], [1.4, 0.0, 0.8], 1e-15, "tool tip")
    assert_close(tool[:3, 2], [1.0, 0.0, 0.0], 1e-15, "tool z axis")
    assert_close(links[4][:3, 3], [1.2, 0.0, 0.8], 1e-15, "wrist centre")


def test_numpy_references_on_a_planar_two_link_arm():
    """Closed form of a planar 2R arm: p = (l1 c1 + l2 c12, l1 s1 + l2 s12, 0)."""
    l1, l2 = 0.7, 0.3
    model = RobotBuilder("planar2").revolute(a=l1, alpha=0.0, d=0.0).revolute(a=l2, alpha=0.0, d=0.0).build()
    q1, q2 = 0.4, -1.1
    _, tool = dh_forward(model, [q1, q2])
    assert_close(tool[:3, 3], [l1 * math.cos(q1) + l2 * math.cos(q1 + q2),
                               l1 * math.sin(q1) + l2 * math.sin(q1 + q2), 0.0], 1e-15, "position")
    jac = dh_jacobian(model, [q1, q2])
    expected = np.array([
        [-l1 * math.sin(q1) - l2 * math.sin(q1 + q2), -l2 * math.sin(q1 + q2)],
        [l1 * math.cos(q1) + l2 * math.cos(q1 + q2), l2 * math.cos(q1 + q2)],
        [0, 0], [0, 0], [0, 0], [1, 1]])
    assert_close(jac, expected, 1e-15, "Jacobian")


def test_elementary_reference_is_the_dh_chain(welding7_model):
    rng = np.random.default_rng(41)
    for q in rng.uniform(-math.pi, math.pi, (20, 7)):
        assert_close(elementary_forward(welding7_model.elementary, q), dh_forward(welding7_model, q)[1], 1e-14,
                     "ETS vs DH")


def test_pinocchio_reference_inertias_match_the_spec_boxes(welding7_model):
    pm, _ = pinocchio_model(welding7_model)
    data = pm.createData()
    pin.forwardKinematics(pm, data, np.zeros(7))
    total_mass, moment = 0.0, np.zeros(3)
    for link, (size, center) in WORLD_BOXES.items():
        mass, com, inertia = box_world(size, center)
        world = data.oMi[link].act(pm.inertias[link])  # spatial inertia in world coordinates
        assert world.mass == pytest.approx(mass, rel=1e-14)
        assert_close(world.lever, com, 1e-14, f"link {link} COM")
        assert_close(world.inertia, inertia, 1e-13, f"link {link} inertia about COM, world axes")
        total_mass += mass
        moment += mass * com
    for link in (5, 6):
        assert pm.inertias[link].mass == 0.0
    assert pin.computeTotalMass(pm) == pytest.approx(total_mass, rel=1e-14)
    assert_close(pin.centerOfMass(pm, data, np.zeros(7)), moment / total_mass, 1e-14, "robot COM")


def test_pinocchio_reference_gravity_torque_of_the_stretched_arm(welding7_model):
    """Spec: holding the stretched arm against gravity takes about 264 N·m at joint 2."""
    pm, _ = pinocchio_model(welding7_model)
    tau = pin.computeGeneralizedGravity(pm, pm.createData(), np.zeros(7))
    by_hand = 9.81 * sum(box_world(*WORLD_BOXES[k])[0] * WORLD_BOXES[k][1][0] for k in (2, 3, 4, 7))
    assert abs(tau[1]) == pytest.approx(by_hand, rel=1e-12)
    assert abs(tau[1]) == pytest.approx(264.0, abs=0.5)
    assert tau[0] == pytest.approx(0.0, abs=1e-12)  # joint 1 is vertical


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_pinocchio_reference_box_link_inertia_in_dh_frame(convention):
    """A single prismatic/revolute link: the body inertia lands in DH frame i, whatever the convention."""
    box = Box(size=(0.3, 0.1, 0.05), center=(0.1, -0.2, 0.05), density=1000.0)
    model = (RobotBuilder("one", convention=convention)
             .revolute(a=0.2, alpha=0.7, d=0.1, offset=0.3)
             .prismatic(a=0.1, alpha=-0.4, d=0.05, offset=0.02, theta=0.5, link=box)
             .base((0.1, 0.2, 0.3), (0.1, -0.2, 0.3)).build())
    q = np.array([0.3, 0.1])
    pm, _ = pinocchio_model(model)
    data = pm.createData()
    pin.forwardKinematics(pm, data, q)
    links, _ = dh_forward(model, q)
    world = data.oMi[2].act(pm.inertias[2])
    rot = links[1][:3, :3]
    assert_close(world.lever, (links[1] @ np.r_[box.center, 1.0])[:3], 1e-14, "COM")
    assert_close(world.inertia, rot @ np.array(box.inertia) @ rot.T, 1e-14, "inertia")


def test_random_model_is_seeded_and_varied():
    a = random_model(np.random.default_rng(5), 6, "modified")
    b = random_model(np.random.default_rng(5), 6, "modified")
    assert a == b and a.sha256() == b.sha256()
    models = [random_model(np.random.default_rng(s), 8, "standard") for s in range(20)]
    joints = [j for m in models for j in m.joints]
    assert {j.type for j in joints} == {"revolute", "prismatic"}
    alphas = {j.alpha for j in joints}
    assert {0.0, math.pi / 2, -math.pi / 2} <= alphas and len(alphas) > 10
    assert any(j.link.box is not None for j in joints) and any(j.link.mass == 0 for j in joints)
    assert any(j.link.inertia[0][1] != 0 for j in joints)
    assert any(not m.base.is_identity for m in models) and any(not m.tool.is_identity for m in models)
