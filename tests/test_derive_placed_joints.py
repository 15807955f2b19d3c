"""Joints placed by a fixed transform (URDF's form) and flipped joints, against a second derivation route.

Every shipped DH robot written as placed joints (``as_placed``: frames moved, inertias carried along, the
last row's fixed part in the tool) must give the same generated numbers as its DH table; a flipped joint
must be the unflipped one at -q with its generalised force negated. Both routes are derived and evaluated
through the CasADi backend at seeded states.
"""

from __future__ import annotations

import dataclasses
import json
import math

import armgen.runtime as rt
import numpy as np
import pytest
from armgen.derive.emit import write_tree
from armgen.derive.model import ModelError, RobotBuilder, as_placed, load_model, parse_model
from armgen.derive.pipeline import derive_model

from tests.helpers import REPO

ROBOTS = ("welding7", "scara4", "puma560")
FUNCTIONS = ("tool_pose", "jacobian", "mass_matrix", "gravity_vector", "coriolis_vector",
             "inverse_dynamics", "forward_dynamics")


def _robot(model, tmp_path, tag: str):
    model = dataclasses.replace(model, name=f"{model.name}_{tag}")
    out = tmp_path / tag
    write_tree(derive_model(model, christoffel=False), out)
    return rt.load(out, backend="casadi")


def _states(robot, rng, count=20):
    lo = np.where(np.isfinite(robot.lower), robot.lower, -math.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, math.pi)
    for _ in range(count):
        yield rng.uniform(lo, hi), rng.uniform(-1, 1, robot.dof), rng.uniform(-2, 2, robot.dof)


def _call(robot, name, q, qd, qdd):
    args = {"tool_pose": (q,), "jacobian": (q,), "mass_matrix": (q,), "gravity_vector": (q,),
            "coriolis_vector": (q, qd), "inverse_dynamics": (q, qd, qdd), "forward_dynamics": (q, qd, qdd)}[name]
    return np.asarray(getattr(robot, name)(*args))


@pytest.mark.parametrize("name", ROBOTS)
def test_a_dh_robot_written_as_placed_joints_gives_the_same_numbers(name, tmp_path):
    model = load_model(REPO / "robots" / f"{name}.toml")
    placed = as_placed(model)
    assert all(j.placed for j in placed.joints) and not any(j.placed for j in model.joints)
    dh, twin = _robot(model, tmp_path, "dh"), _robot(placed, tmp_path, "placed")
    rng = np.random.default_rng(11)
    for q, qd, qdd in _states(dh, rng):
        for f in FUNCTIONS:
            a, b = _call(dh, f, q, qd, qdd), _call(twin, f, q, qd, qdd)
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * max(1.0, float(np.abs(a).max())), err_msg=f)


def test_placed_joints_keep_exact_zeros(tmp_path):
    """Written as placed joints, welding7's generated op counts stay close to its DH table's (no 1e-17
    residue where the numbers are 0 or ±1)."""
    model = load_model(REPO / "robots" / "welding7.toml")
    ops = {}
    for tag, m in (("dh", model), ("placed", as_placed(model))):
        files = derive_model(dataclasses.replace(m, name=f"w7_{tag}"), christoffel=False)
        manifest = next(f for f in files if f.name == "manifest.json")
        ops[tag] = {f["name"]: f["ops"] for f in json.loads(manifest.text)["functions"]}
    for f in ("tool_pose", "jacobian", "mass_matrix", "forward_dynamics"):
        assert ops["placed"][f] <= 1.3 * ops["dh"][f] + 10, (f, ops)


def _flip_models():
    builders = []
    for flip in (False, True):
        b = RobotBuilder("flipper")
        b.placed("revolute", xyz=(0, 0, 0.3), axis=(0, 0, 1), offset=0.2,
                 link=_inertial(rng_seed=1))
        b.placed("revolute", xyz=(0.1, 0, 0.2), rpy=(math.pi / 2, 0, 0.3), axis=(0.3, -0.5, 0.8), flip=flip,
                 link=_inertial(rng_seed=2))
        b.placed("prismatic", xyz=(0.4, 0.05, 0), rpy=(0, -math.pi / 2, 0), axis=(1, 0, 0), offset=0.05,
                 flip=flip, link=_inertial(rng_seed=3))
        b.placed("revolute", xyz=(0, 0, 0.1), rpy=(0.1, 0.2, 0.3), axis=(0, 1, 0), link=_inertial(rng_seed=4))
        b.tool(xyz=(0, 0, 0.05))
        builders.append(b.build())
    return builders


def _inertial(rng_seed: int):
    from armgen.derive.model import Inertial

    rng = np.random.default_rng(rng_seed)
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))  # a random rotation of a box's principal moments
    a, b, c = rng.uniform(0.05, 0.3, 3)
    inertia = rot @ np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) @ rot.T / 12
    return Inertial(mass=float(rng.uniform(0.5, 2)), com=tuple(rng.uniform(-0.1, 0.1, 3)),
                    inertia=tuple(tuple(float(v) for v in row) for row in (inertia + inertia.T) / 2))


def test_a_flipped_joint_is_the_joint_at_minus_q(tmp_path):
    plain, flipped = (_robot(m, tmp_path, tag) for m, tag in zip(_flip_models(), ("plain", "flip"), strict=True))
    sign = np.array([1.0, -1.0, -1.0, 1.0])
    rng = np.random.default_rng(8)
    for _ in range(20):
        q, qd, qdd = rng.uniform(-1, 1, (3, 4))
        q[2] = rng.uniform(-0.1, 0.1)
        np.testing.assert_allclose(flipped.tool_pose(q), plain.tool_pose(sign * q), atol=1e-12, rtol=0)
        np.testing.assert_allclose(flipped.jacobian(q), plain.jacobian(sign * q) * sign, atol=1e-12, rtol=0)
        np.testing.assert_allclose(flipped.mass_matrix(q), plain.mass_matrix(sign * q) * np.outer(sign, sign),
                                   atol=1e-12, rtol=0)
        tau = flipped.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(tau, sign * plain.inverse_dynamics(sign * q, sign * qd, sign * qdd),
                                   atol=1e-11, rtol=0)
        np.testing.assert_allclose(flipped.forward_dynamics(q, qd, tau), qdd, atol=1e-9, rtol=0)


def test_the_jacobian_of_placed_joints_is_the_derivative_of_the_pose(tmp_path):
    """Finite differences of tool_pose against the Jacobian, on the general-axis chain."""
    robot = _robot(_flip_models()[1], tmp_path, "fd")
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = rng.uniform(-1, 1, 4)
        jac = robot.jacobian(q)
        h = 1e-6
        for k in range(4):
            dq = np.zeros(4)
            dq[k] = h
            tp, tm = robot.tool_pose(q + dq), robot.tool_pose(q - dq)
            np.testing.assert_allclose((tp[:3, 3] - tm[:3, 3]) / (2 * h), jac[:3, k], atol=1e-7, rtol=0)
            dr = (tp[:3, :3] - tm[:3, :3]) / (2 * h) @ robot.tool_pose(q)[:3, :3].T  # [ω]x
            np.testing.assert_allclose([dr[2, 1], dr[0, 2], dr[1, 0]], jac[3:, k], atol=1e-7, rtol=0)


def test_placed_joint_fields_in_the_model_file():
    base = {"name": "p1", "joints": [{"name": "j", "type": "revolute",
                                      "origin": {"xyz": [0, 0, 0.1], "rpy": [90, 0, 0]}, "axis": [0, 2, 0]}]}
    model = parse_model(base)
    assert model.joints[0].placed and model.joints[0].axis == (0.0, 1.0, 0.0)
    assert model.joints[0].origin.rpy == (math.pi / 2, 0.0, 0.0)
    bad = {**base, "joints": [{**base["joints"][0], "a": 0.1}]}
    with pytest.raises(ModelError, match=r"joints\[0\]\.a: a joint placed by origin has no DH a"):
        parse_model(bad)
    bad = {**base, "joints": [{**base["joints"][0], "axis": [0, 0, 0]}]}
    with pytest.raises(ModelError, match=r"joints\[0\]\.axis: expected a direction"):
        parse_model(bad)
    dh = {"name": "p2", "joints": [{"type": "revolute", "a": 0.1, "alpha": 0, "d": 0, "axis": [1, 0, 0]}]}
    with pytest.raises(ModelError, match=r"joints\[0\]\.axis: a DH joint moves about z"):
        parse_model(dh)
    mixed = {"name": "p3", "joints": [{"type": "revolute", "a": 0.1, "alpha": 0, "d": 0}, base["joints"][0]]}
    with pytest.raises(ModelError, match=r"joints\[1\]\.origin: .* mix them only with dh_convention = 'modified'"):
        parse_model(mixed)
    with pytest.raises(ModelError, match=r"joints\[0\]\.flip: expected true or false"):
        parse_model({**base, "joints": [{**base["joints"][0], "flip": 1}]})


def test_a_dh_model_keeps_its_hash():
    """The placement fields are left out of a DH joint's dict: a model's hash (hence every generated
    file's stamp) is what it was before joints could be placed."""
    model = load_model(REPO / "robots" / "welding7.toml")
    assert not {"origin", "axis", "flip"} & set(model.to_dict()["joints"][0])
    assert {"origin", "axis"} <= set(as_placed(model).to_dict()["joints"][0])
