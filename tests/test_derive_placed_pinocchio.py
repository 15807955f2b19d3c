"""Joints placed by general fixed transforms, derived and compiled, against Pinocchio built independently.

Six seeded ``random_placed_model`` chains (n = 2..7: origins with general and
quarter-turn rpy, axes ±x/±y/±z and general unit vectors, revolute and
prismatic joints, flipped joints, offsets, rotated inertias, base and tool
poses; two of them mixed with modified DH rows, flipped ones included) are
derived (``christoffel=False``) and loaded with the C backend once per chain;
tool_pose, jacobian, mass_matrix, gravity_vector, inverse_dynamics,
forward_dynamics and nonlinear_effects are checked at 50 seeded states against
``pinocchio_model`` (``JointModelRX``..``PZ`` and the unaligned joints), to
1e-10 relative: error / max(1, |reference|), and for forward dynamics also
/ cond(M). The numpy reference chain is checked against Pinocchio on the same
chains, and ``pinocchio_model`` of a placed chain against ``buildModelFromXML``
of the same chain written as URDF.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from armgen.derive.emit import write_tree
from armgen.derive.model import Inertial, RobotModel
from armgen.derive.pipeline import derive_model
from armgen.runtime import Robot, load
from armgen.testing.references import dh_forward, dh_jacobian, pinocchio_model, pose_matrix, random_placed_model

from tests.helpers import random_q

STATES = 50
RTOL = 1e-10
# (n, seed, dh_rows): seeds picked so that the six chains hold every kind of joint between them (checked below).
CASES = [(2, 14004, 0.3), (3, 14011, 0.0), (4, 14006, 0.0), (5, 14007, 0.3), (6, 14008, 0.0), (7, 14003, 0.0)]
FUNCTIONS = ("tool_pose", "jacobian", "mass_matrix", "gravity_vector", "inverse_dynamics", "forward_dynamics",
             "nonlinear_effects")


def case_model(case: tuple[int, int, float]) -> RobotModel:
    n, seed, dh_rows = case
    return random_placed_model(np.random.default_rng(seed), n, dh_rows=dh_rows)


def _id(case: tuple[int, int, float]) -> str:
    n, seed, dh_rows = case
    return f"n{n}-seed{seed}{'-dh' if dh_rows else ''}"


@dataclasses.dataclass
class Chain:
    model: RobotModel
    robot: Robot
    pm: pin.Model
    tool_id: int


@pytest.fixture(scope="module", params=CASES, ids=_id)
def chain(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Chain:
    """One derived, compiled robot per chain, shared by every function's test (the compile is the cost)."""
    model = case_model(request.param)
    out: Path = tmp_path_factory.mktemp("placed") / model.name
    write_tree(derive_model(model, christoffel=False), out)
    pm, tool_id = pinocchio_model(model)
    return Chain(model, load(out, backend="c"), pm, tool_id)


def _states(model: RobotModel, seed: int) -> Iterator[tuple[np.ndarray, ...]]:
    """(q, q̇, q̈, τ) at seeded states: q within ±π rad / ±0.5 m."""
    rng = np.random.default_rng(seed)
    for _ in range(STATES):
        yield (random_q(rng, model), rng.uniform(-2.0, 2.0, model.dof), rng.uniform(-3.0, 3.0, model.dof),
               rng.uniform(-20.0, 20.0, model.dof))


def _sym(m: np.ndarray) -> np.ndarray:
    return np.triu(m) + np.triu(m, 1).T


def _pinocchio(name: str, pm: pin.Model, data: pin.Data, tool_id: int) -> Callable[..., np.ndarray]:
    """Pinocchio's value of armgen function ``name`` at (q, q̇, q̈, τ)."""
    def tool_pose(q: np.ndarray, *_: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(pm, data, q)
        return np.array(data.oMf[tool_id].homogeneous)

    return {
        "tool_pose": tool_pose,
        "jacobian": lambda q, *_: np.array(pin.computeFrameJacobian(pm, data, q, tool_id,
                                                                    pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)),
        "mass_matrix": lambda q, *_: _sym(np.array(pin.crba(pm, data, q))),
        "gravity_vector": lambda q, *_: np.array(pin.computeGeneralizedGravity(pm, data, q)),
        "inverse_dynamics": lambda q, qd, qdd, _: np.array(pin.rnea(pm, data, q, qd, qdd)),
        "forward_dynamics": lambda q, qd, _, tau: np.array(pin.aba(pm, data, q, qd, tau)),
        "nonlinear_effects": lambda q, qd, *_: np.array(pin.nonLinearEffects(pm, data, q, qd)),
    }[name]


def _armgen(name: str, robot: Robot) -> Callable[..., np.ndarray]:
    f = getattr(robot, name)
    return {
        "inverse_dynamics": lambda q, qd, qdd, _: f(q, qd, qdd),
        "forward_dynamics": lambda q, qd, _, tau: f(q, qd, tau),
        "nonlinear_effects": lambda q, qd, *_: f(q, qd),
    }.get(name, lambda q, *_: f(q))


def max_relative_error(chain: Chain, name: str, seed: int = 7) -> float:
    """max over the states of |armgen − Pinocchio|∞ / max(1, |Pinocchio|∞) (× cond(M) for forward dynamics)."""
    data = chain.pm.createData()
    ref, ours = _pinocchio(name, chain.pm, data, chain.tool_id), _armgen(name, chain.robot)
    worst = 0.0
    for state in _states(chain.model, seed):
        expected = ref(*state)
        scale = max(1.0, float(np.max(np.abs(expected))))
        if name == "forward_dynamics":
            scale *= float(np.linalg.cond(_sym(np.array(pin.crba(chain.pm, data, state[0])))))
        worst = max(worst, float(np.max(np.abs(np.asarray(ours(*state)) - expected))) / scale)
    return worst


@pytest.mark.parametrize("name", FUNCTIONS)
def test_placed_chain_matches_pinocchio(chain: Chain, name: str) -> None:
    err = max_relative_error(chain, name)
    assert err <= RTOL, f"{chain.model.name} {name}: max relative error {err:.3g} against Pinocchio"


def test_numpy_reference_matches_pinocchio(chain: Chain) -> None:
    """The numpy chain (``dh_forward``, ``dh_jacobian``) and Pinocchio agree: link frames, tool pose, Jacobian."""
    model, pm = chain.model, chain.pm
    data = pm.createData()
    link_ids = [pm.getFrameId(f"link{i + 1}") for i in range(model.dof)]
    for q, *_ in _states(model, seed=3):
        pin.framesForwardKinematics(pm, data, q)
        links, tool = dh_forward(model, q)
        for i, fid in enumerate(link_ids):
            np.testing.assert_allclose(links[i], data.oMf[fid].homogeneous, rtol=0, atol=1e-13,
                                       err_msg=f"{model.name} link {i + 1}")
        np.testing.assert_allclose(tool, data.oMf[chain.tool_id].homogeneous, rtol=0, atol=1e-13,
                                   err_msg=f"{model.name} tool")
        jac = pin.computeFrameJacobian(pm, data, q, chain.tool_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(dh_jacobian(model, q), jac, rtol=0, atol=1e-13, err_msg=f"{model.name} jacobian")


def test_the_cases_cover_every_kind_of_joint() -> None:
    """Between them the chains hold each feature the derivation treats apart (so none goes untested)."""
    seen: set[str] = set()
    for case in CASES:
        for j in case_model(case).joints:
            seen.add(f"{j.type}{'-flipped' if j.flip else ''}{'' if j.placed else '-dh'}")
            if j.placed:
                nonzero = [v for v in j.axis if v != 0.0]
                seen.add("general axis" if len(nonzero) > 1 else "+axis" if nonzero[0] > 0 else "-axis")
                seen.add("offset" if j.offset else "no offset")
                seen |= {"quarter rpy" if abs(a / (np.pi / 2) - round(a / (np.pi / 2))) < 1e-12 and a else
                         "general rpy" if a else "zero rpy" for a in j.origin.rpy}  # type: ignore[union-attr]
    assert {"revolute", "revolute-flipped", "prismatic", "prismatic-flipped", "revolute-dh", "revolute-flipped-dh",
            "general axis", "+axis", "-axis", "offset", "quarter rpy", "general rpy"} <= seen, sorted(seen)


def _urdf(model: RobotModel) -> str:
    """A placed chain without offsets or flips as URDF (base pose folded into the first origin, tool a fixed
    joint): links carry the link inertias (inertial origin at the COM, unrotated)."""
    def nums(values: object) -> str:
        return " ".join(repr(float(v)) for v in np.ravel(values))  # type: ignore[arg-type]

    def origin(t: np.ndarray) -> str:
        from armgen.runtime.core.spatial import rpy_from_matrix

        return f'<origin xyz="{nums(t[:3, 3])}" rpy="{nums(rpy_from_matrix(t))}"/>'

    def link(name: str, inertial: Inertial | None) -> str:
        if inertial is None or not inertial.mass:
            return f'<link name="{name}"/>'
        i = np.array(inertial.inertia)
        return (f'<link name="{name}"><inertial><origin xyz="{nums(inertial.com)}"/>'
                f'<mass value="{nums(inertial.mass)}"/><inertia ixx="{nums(i[0, 0])}" ixy="{nums(i[0, 1])}" '
                f'ixz="{nums(i[0, 2])}" iyy="{nums(i[1, 1])}" iyz="{nums(i[1, 2])}" izz="{nums(i[2, 2])}"/>'
                f'</inertial></link>')

    parts = [f'<robot name="{model.name}">', link("link0", None)]
    for i, j in enumerate(model.joints):
        t = pose_matrix(j.origin)  # type: ignore[arg-type]
        if i == 0:
            t = pose_matrix(model.base) @ t
        parts += [link(f"link{i + 1}", j.link),
                  f'<joint name="{j.name}" type="{j.type}"><parent link="link{i}"/><child link="link{i + 1}"/>'
                  f'{origin(t)}<axis xyz="{nums(j.axis)}"/>'
                  f'<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>']
    n = model.dof
    parts += [link("tool", None), f'<joint name="tool_joint" type="fixed"><parent link="link{n}"/>'
                                  f'<child link="tool"/>{origin(pose_matrix(model.tool))}</joint>', "</robot>"]
    return "\n".join(parts)


def test_pinocchio_model_is_what_pinocchio_reads_from_the_same_urdf() -> None:
    """For placed joints ``pinocchio_model`` builds the model ``buildModelFromXML`` does: the same joint types
    (RX..PZ on +x/+y/+z, unaligned otherwise, -z included) and the same M, g, τ and tool pose."""
    model = case_model(CASES[-1])
    joints = tuple(dataclasses.replace(j, offset=0.0, flip=False) for j in model.joints)
    model = dataclasses.replace(model, joints=joints)
    ours, tool_id = pinocchio_model(model)
    theirs = pin.buildModelFromXML(_urdf(model))
    assert [j.shortname() for j in ours.joints] == [j.shortname() for j in theirs.joints]
    negative = [i + 1 for i, j in enumerate(joints) if sum(v != 0.0 for v in j.axis) == 1 and min(j.axis) < 0]
    assert negative and all(ours.joints[i].shortname().endswith("Unaligned") for i in negative)
    assert any(j.shortname() in ("JointModelRX", "JointModelRY", "JointModelRZ") for j in ours.joints)
    d1, d2 = ours.createData(), theirs.createData()
    tool2 = theirs.getFrameId("tool")
    for q, qd, qdd, _ in _states(model, seed=5):
        pin.framesForwardKinematics(ours, d1, q)
        pin.framesForwardKinematics(theirs, d2, q)
        np.testing.assert_allclose(d1.oMf[tool_id].homogeneous, d2.oMf[tool2].homogeneous, rtol=0, atol=1e-13)
        np.testing.assert_allclose(_sym(pin.crba(ours, d1, q)), _sym(pin.crba(theirs, d2, q)), rtol=0, atol=1e-12)
        np.testing.assert_allclose(pin.rnea(ours, d1, q, qd, qdd), pin.rnea(theirs, d2, q, qd, qdd), rtol=0,
                                   atol=1e-11)
