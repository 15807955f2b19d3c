"""Real vendor URDF files imported (derive/urdf.py), derived and compiled, against Pinocchio loaded from the same
file: the Franka Panda (fingers held closed), UR5 (tip tool0) and SO-101 (gripper jaw held), plus a synthetic
URDF with everything the importer merges (fixed joints with rotations, a branch held at nonzero positions with a
mimic joint, continuous and prismatic joints, general axes, rotated <inertial> frames).

Pinocchio: ``buildModelFromUrdf`` (or ``buildModelFromXML``), then ``buildReducedModel`` locking the joints off
the chain at their held positions. Compared at 200 seeded states within the limits: the tip link's pose, its
Jacobian (``LOCAL_WORLD_ALIGNED``), M (crba), g, τ (rnea) and q̈ (aba), to 1e-10 relative. Pinocchio's rnea
and aba ignore ``<dynamics>`` friction and damping, so armgen's drive terms are subtracted (τ) or added (q̈).

Snapping (angles within 1e-9 rad of a multiple of π/2 taken as that multiple) moves the model off the file by
at most the snap; against Pinocchio from the file itself the bound is 1e-10 + SNAP_GAIN · (largest snap), and
against Pinocchio from the file with the snapped numbers written in it is 1e-10.
"""

from __future__ import annotations

import importlib.metadata
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import armgen.runtime as rt
import numpy as np
import pinocchio as pin
import pytest
from armgen.derive.emit import write_tree
from armgen.derive.pipeline import derive_model
from armgen.derive.urdf import UrdfImport, read_urdf, reads_urdf
from armgen.testing.references import friction

ROBOTS_DATA = Path(str(importlib.metadata.distribution("example-robot-data").locate_file(
    "cmeel.prefix/share/example-robot-data/robots")))
VENDOR = {"panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
          "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
          "so101": ("so_arm_description/urdf/so101.urdf", "gripper_frame_link")}
STATES = 200
RTOL = 1e-10
# A function's relative change per radian of a fixed angle: O(1) for poses and Jacobians, more for τ near a
# zero-gravity pose (measured relative to a state's own scale) and q̈ (through M⁻¹). UR5's 4.9e-12 rad snaps
# move g by up to 2.9e-10 relative (a factor 60): 100 bounds every function of the three arms.
SNAP_GAIN = 100.0
FUNCTIONS = ("tool_pose", "jacobian", "mass_matrix", "gravity_vector", "inverse_dynamics", "forward_dynamics")


def _snapped_xml(text: str, result: UrdfImport) -> str:
    """The URDF text with each snapped number replaced by the value the import used."""
    root = ET.fromstring(text)
    for snap in result.snaps:
        match = re.fullmatch(r"(joint|link) '(.+?)' (.*) (xyz|rpy)\[(\d)\]", snap.where)
        assert match, snap.where
        kind, name, path, attribute, index = match.groups()
        element = next(e for e in root.findall(kind) if e.get("name") == name)
        for tag in re.findall(r"<(\w+)>", path):
            element = element.find(tag)
        values = element.get(attribute).split()
        values[int(index)] = repr(snap.snapped)
        element.set(attribute, " ".join(values))
    return ET.tostring(root, encoding="unicode")


def _pinocchio(full: pin.Model, result: UrdfImport) -> tuple[pin.Model, int]:
    """Pinocchio's model of the chain: joints off it locked at their held positions; the tip's frame id."""
    chain = [j.name for j in result.model.joints]
    renamed = dict(result.renamed)
    urdf_names = [next((a for a, b in renamed.items() if b == n), n) for n in chain]
    q_ref = pin.neutral(full)
    held = dict(result.held)
    lock = []
    for i in range(1, full.njoints):
        name = full.names[i]
        if name in urdf_names:
            continue
        lock.append(i)
        value = held.get(name, 0.0)
        idx, nq = full.joints[i].idx_q, full.joints[i].nq
        q_ref[idx:idx + nq] = [math.cos(value), math.sin(value)] if nq == 2 else [value]
    reduced = pin.buildReducedModel(full, lock, q_ref)
    assert list(reduced.names)[1:] == urdf_names
    return reduced, reduced.getFrameId(result.tip)


def _pin_q(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """armgen's q as Pinocchio's configuration (a continuous joint is (cos q, sin q) there)."""
    out = []
    for i in range(1, model.njoints):
        out += [math.cos(q[i - 1]), math.sin(q[i - 1])] if model.joints[i].nq == 2 else [q[i - 1]]
    return np.array(out)


def _build(result: UrdfImport, out: Path):
    write_tree(derive_model(result.model, christoffel=False), out / result.model.name)
    return rt.load(out / result.model.name, backend="c")


def _errors(robot, result: UrdfImport, pm: pin.Model, frame: int, seed: int = 0) -> dict[str, float]:
    """The largest error per function, relative to max(1, |Pinocchio's value|) at each state."""
    data = pm.createData()
    model = result.model
    lo = np.where(np.isfinite(robot.lower), robot.lower, -math.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, math.pi)
    rng = np.random.default_rng(seed)
    worst = dict.fromkeys(FUNCTIONS, 0.0)
    for _ in range(STATES):
        q, qd, qdd = rng.uniform(lo, hi), rng.uniform(-1.5, 1.5, model.dof), rng.uniform(-3.0, 3.0, model.dof)
        qp = _pin_q(pm, q)
        drag = friction(model, qd)
        pin.framesForwardKinematics(pm, data, qp)
        pose = data.oMf[frame].homogeneous.copy()
        jac = pin.computeFrameJacobian(pm, data, qp, frame, pin.LOCAL_WORLD_ALIGNED)
        crba = pin.crba(pm, data, qp)
        mass = np.triu(crba) + np.triu(crba, 1).T
        gravity = pin.computeGeneralizedGravity(pm, data, qp)
        tau = pin.rnea(pm, data, qp, qd, qdd)
        expected = {"tool_pose": pose, "jacobian": jac, "mass_matrix": mass, "gravity_vector": gravity,
                    "inverse_dynamics": tau, "forward_dynamics": pin.aba(pm, data, qp, qd, tau)}
        actual = {"tool_pose": robot.tool_pose(q), "jacobian": robot.jacobian(q), "mass_matrix": robot.mass_matrix(q),
                  "gravity_vector": robot.gravity_vector(q),
                  "inverse_dynamics": robot.inverse_dynamics(q, qd, qdd) - drag,
                  "forward_dynamics": robot.forward_dynamics(q, qd, tau + drag)}
        for name in FUNCTIONS:
            scale = max(1.0, float(np.max(np.abs(expected[name]))))
            err = float(np.max(np.abs(np.asarray(actual[name]) - expected[name]))) / scale
            worst[name] = max(worst[name], err)
    return worst


def _check(worst: dict[str, float], bound: float, what: str) -> None:
    bad = {k: f"{v:.3g}" for k, v in worst.items() if not v <= bound}
    assert not bad, f"{what}: relative errors above {bound:.3g}: {bad} (all: " \
                    f"{ {k: f'{v:.2g}' for k, v in worst.items()} })"


@pytest.mark.parametrize("arm", sorted(VENDOR))
def test_a_vendor_arm_matches_pinocchio_from_the_same_file(arm, tmp_path):
    relative, tip = VENDOR[arm]
    path = ROBOTS_DATA / relative
    result = read_urdf(path, tip=tip, name=arm)
    robot = _build(result, tmp_path)
    largest_snap = max((abs(s.value - s.snapped) for s in result.snaps), default=0.0)
    pm, frame = _pinocchio(pin.buildModelFromUrdf(str(path)), result)
    _check(_errors(robot, result, pm, frame), RTOL + SNAP_GAIN * largest_snap, f"{arm} vs Pinocchio from {path.name}")
    if result.snaps:  # the math itself, without the snapping
        snapped = _snapped_xml(path.read_text(), result)
        pm, frame = _pinocchio(pin.buildModelFromXML(snapped), result)
        _check(_errors(robot, result, pm, frame), RTOL, f"{arm} vs Pinocchio from {path.name} with the snaps")


def test_the_vendor_arms_are_what_they_should_be():
    """The chains the tests compare: joint counts, what is held, what is snapped."""
    panda = read_urdf(ROBOTS_DATA / VENDOR["panda"][0], tip="panda_hand_tcp")
    assert panda.model.dof == 7 and panda.held == (("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0))
    assert panda.snaps == () and panda.model.joints[-1].link.mass == pytest.approx(0.735522 + 0.73 + 2 * 0.015)
    ur5 = read_urdf(ROBOTS_DATA / VENDOR["ur5"][0], tip="tool0")
    assert ur5.model.dof == 6 and ur5.held == () and len(ur5.snaps) == 5
    assert max(abs(s.value - s.snapped) for s in ur5.snaps) < 5e-12
    so101 = read_urdf(ROBOTS_DATA / VENDOR["so101"][0], tip="gripper_frame_link")
    assert so101.model.dof == 5 and so101.held == (("gripper", 0.0),)


def _tensor(rng: np.random.Generator) -> str:
    """A random realisable inertia as URDF attributes (R diag(moments) Rᵀ, moments satisfying the triangle)."""
    a, b, c = rng.uniform(0.002, 0.02, 3)  # a box's moments, (b + c, a + c, a + b) · m/12, obey the triangle
    moments = np.array([b + c, a + c, a + b])
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    i = q @ np.diag(moments) @ q.T
    return (f'ixx="{float(i[0, 0])!r}" iyy="{float(i[1, 1])!r}" izz="{float(i[2, 2])!r}" ixy="{float(i[0, 1])!r}" '
            f'ixz="{float(i[0, 2])!r}" iyz="{float(i[1, 2])!r}"')


def _synthetic(seed: int) -> str:
    """base -fixed(rotated)-> mount -j1 (general axis)-> l1 -fixed(quarter turns)-> l1b -j2 continuous-> l2
    -j3 prismatic (general axis)-> l3 -j4-> l4 -fixed-> tool; a branch off l3: b1 (revolute) -> b2 (prismatic,
    mimic of b1) -> b3 (fixed), held."""
    rng = np.random.default_rng(seed)

    def vec(scale: float = 0.2) -> str:
        return " ".join(repr(float(v)) for v in rng.uniform(-scale, scale, 3))

    def link(name: str) -> str:
        return (f'<link name="{name}"><inertial><origin xyz="{vec(0.1)}" rpy="{vec(math.pi)}"/>'
                f'<mass value="{float(rng.uniform(0.5, 3.0))!r}"/><inertia {_tensor(rng)}/></inertial></link>')

    def joint(name: str, jtype: str, parent: str, child: str, axis: str = "0 0 1", rpy: str | None = None,
              extra: str = "") -> str:
        limit = {"revolute": '<limit lower="-2.5" upper="2.5" velocity="3" effort="50"/>',
                 "continuous": '<limit velocity="3" effort="50"/>',
                 "prismatic": '<limit lower="-0.2" upper="0.3" velocity="1" effort="100"/>', "fixed": ""}[jtype]
        return (f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
                f'<origin xyz="{vec()}" rpy="{rpy if rpy is not None else vec(math.pi)}"/><axis xyz="{axis}"/>'
                f'{limit}<dynamics damping="{float(rng.uniform(0, 0.5))!r}"/>{extra}</joint>')

    links = "".join(link(n) for n in ("mount", "l1", "l1b", "l2", "l3", "l4", "b1", "b2", "b3"))
    mimic = '<mimic joint="b1_joint" multiplier="0.1" offset="0.05"/>'
    return f"""<robot name="synthetic">
      <link name="base"/>{links}<link name="tool"/>
      {joint("mount_joint", "fixed", "base", "mount")}
      {joint("j1", "revolute", "mount", "l1", axis="0.3 -0.5 0.8")}
      {joint("weld", "fixed", "l1", "l1b", rpy="1.5707963267948966 0 -1.5707963267948966")}
      {joint("j2", "continuous", "l1b", "l2", axis="0 1 0")}
      {joint("j3", "prismatic", "l2", "l3", axis="1 0 1")}
      {joint("j4", "revolute", "l3", "l4", axis="0 0 -1")}
      {joint("tool_joint", "fixed", "l4", "tool")}
      {joint("b1_joint", "revolute", "l3", "b1", axis="0 1 1")}
      {joint("b2_joint", "prismatic", "b1", "b2", axis="1 0 0", extra=mimic)}
      {joint("b3_joint", "fixed", "b2", "b3")}
    </robot>"""


@pytest.mark.parametrize(("seed", "hold"), [(1, 0.0), (2, 0.7)])
def test_fixed_joints_and_held_branches_match_pinocchio(seed, hold, tmp_path):
    text = _synthetic(seed)
    result = reads_urdf(text, "synthetic.urdf", tip="tool", name=f"synthetic{seed}", hold={"b1_joint": hold})
    assert [j.name for j in result.model.joints] == ["j1", "j2", "j3", "j4"]
    assert result.held == (("b1_joint", hold), ("b2_joint", 0.1 * hold + 0.05))
    robot = _build(result, tmp_path)
    pm, frame = _pinocchio(pin.buildModelFromXML(text), result)
    _check(_errors(robot, result, pm, frame, seed), RTOL, f"synthetic seed {seed}, branch held at {hold}")
