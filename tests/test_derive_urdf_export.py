"""URDF export (derive/urdf_export.py) against Pinocchio built from the exported text.

For the shipped robots, seeded random DH models (prismatic joints, offsets, base and tool poses, boxes) and a
placed-joint model with flips, unset limits (continuous joints) and drives: ``pinocchio.buildModelFromXML``
of ``to_urdf(model)`` gives armgen's generated tool pose, M, g, τ and q̈ (CasADi backend, derived to a
temporary folder) at seeded states to 1e-10 relative, once armgen's drive terms (rotor inertia, which URDF
cannot carry, and friction, which Pinocchio's dynamics ignore) are taken out. Also: welding7's boxes sit where
armgen's link frames put them; the text is well-formed XML without DOCTYPE; a hostile description stays in
its comment; MuJoCo, where installed, compiles the export of arms without massless moving links and agrees
on M.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET

import armgen.runtime as rt
import numpy as np
import pinocchio as pin
import pytest
from armgen.derive.emit import write_tree
from armgen.derive.model import Drive, Inertial, Limits, RobotBuilder, RobotModel, load_model
from armgen.derive.pipeline import derive_model
from armgen.derive.urdf_export import (
    UNSET_ANGLE,
    UNSET_ANGULAR_SPEED,
    UNSET_EFFORT,
    UNSET_LENGTH,
    UNSET_LINEAR_SPEED,
    to_urdf,
)
from armgen.runtime.core.spatial import pose as pose_4x4
from armgen.testing.references import friction, random_model

from tests.helpers import REPO

RTOL = 1e-10
STATES = 50


def _inertial(rng: np.random.Generator) -> Inertial:
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))  # a box's principal moments, rotated
    a, b, c = rng.uniform(0.05, 0.3, 3)
    mass = float(rng.uniform(0.5, 3.0))
    inertia = mass * rot @ np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) @ rot.T / 12
    return Inertial(mass=mass, com=tuple(float(v) for v in rng.uniform(-0.1, 0.1, 3)),  # type: ignore[arg-type]
                    inertia=tuple(tuple(float(v) for v in row) for row in (inertia + inertia.T) / 2))  # type: ignore[arg-type]


def _placed_model() -> RobotModel:
    """Placed joints about general axes, flips, offsets, unset limits (a continuous joint, a one-sided
    revolute, an unbounded prismatic), every link massive, and drives with rotor inertia and friction."""
    rng = np.random.default_rng(5)
    free = Limits()  # every limit unset
    b = RobotBuilder("urdf_placed")
    b.placed("revolute", xyz=(0, 0, 0.3), axis=(0, 0, 1), offset=0.2, limits=free, link=_inertial(rng),
             drive=Drive(rotor_inertia=2e-4, gear_ratio=80.0, viscous=0.7, coulomb=1.5))
    b.placed("revolute", xyz=(0.1, 0, 0.2), rpy=(math.pi / 2, 0, 0.3), axis=(0.3, -0.5, 0.8), flip=True,
             offset=-0.4, limits=Limits(position=(-math.inf, 2.0)), link=_inertial(rng),
             drive=Drive(rotor_inertia=1e-4, gear_ratio=100.0, viscous=0.3))
    b.placed("prismatic", xyz=(0.4, 0.05, 0), rpy=(0, -math.pi / 2, 0), axis=(1, 0, 0), offset=0.05,
             flip=True, limits=free, link=_inertial(rng), drive=Drive(viscous=20.0, coulomb=5.0))
    b.placed("revolute", xyz=(0, 0, 0.1), rpy=(0.1, 0.2, 0.3), axis=(0, 1, 0), offset=math.pi / 2,
             limits=Limits(position=(-3, 3), velocity=2, effort=50), link=_inertial(rng))
    b.base(xyz=(0.1, -0.2, 0.05), rpy=(0.0, 0.0, 0.7))
    b.tool(xyz=(0, 0, 0.05), rpy=(0.3, 0, 0))
    return b.build()


def _gimbal_model() -> RobotModel:
    """Offsets folded into origins near gimbal lock (pitch within 1e-9 of ±90°), where an rpy extraction
    that treats cos(pitch) < 1e-9 as locked (roll 0) rebuilds the rotation only to ~cos(pitch)."""
    rng = np.random.default_rng(6)
    b = RobotBuilder("urdf_gimbal")
    b.placed("revolute", xyz=(0, 0, 0.2), rpy=(2.5, math.pi / 2 - 8e-10, 0.2), axis=(1, 0, 0), offset=0.4,
             limits=Limits(position=(-3, 3)), link=_inertial(rng))
    b.placed("revolute", xyz=(0.3, 0, 0), rpy=(-1.2, -math.pi / 2 + 6e-10, 0.5), axis=(1, 0, 0), offset=-1.0,
             limits=Limits(position=(-3, 3)), link=_inertial(rng))
    b.placed("prismatic", xyz=(0.2, 0.1, 0), rpy=(0, 0, 0), axis=(0, 0, 1), offset=0.1,
             limits=Limits(position=(-0.5, 0.5)), link=_inertial(rng))
    b.tool(xyz=(0.1, 0.2, 0.3))
    return b.build()


def _models() -> dict[str, RobotModel]:
    out = {name: load_model(REPO / "robots" / f"{name}.toml") for name in ("welding7", "scara4", "puma560")}
    # Seeds whose D(q) is nonsingular (some draws put two prismatic joints in parallel): 71 rrpppp, 87 pprpr.
    for seed, n, convention in ((71, 6, "standard"), (87, 5, "modified")):
        model = random_model(np.random.default_rng(seed), n, convention, name=f"urdf_rand{seed}", prismatic=0.4)
        out[model.name] = model
    out["urdf_placed"] = _placed_model()
    out["urdf_gimbal"] = _gimbal_model()
    return out


MODELS = _models()


@pytest.fixture(scope="module")
def robots(tmp_path_factory: pytest.TempPathFactory) -> dict[str, rt.Robot]:
    """armgen's generated functions (CasADi backend: no compile) of every model."""
    root = tmp_path_factory.mktemp("urdf_export")
    out = {}
    for name, model in MODELS.items():
        write_tree(derive_model(model, christoffel=False), root / name)
        out[name] = rt.load(root / name, backend="casadi")
    return out


def _pinocchio(model: RobotModel) -> tuple[pin.Model, int]:
    pm = pin.buildModelFromXML(to_urdf(model))
    pm.gravity = pin.Motion(np.array(model.gravity, dtype=float), np.zeros(3))  # URDF has no gravity
    return pm, pm.getFrameId("tool", pin.BODY)


def _pin_q(pm: pin.Model, q: np.ndarray) -> np.ndarray:
    """armgen's q in Pinocchio's layout: a continuous joint's q as (cos q, sin q)."""
    out = np.zeros(pm.nq)
    for joint in pm.joints[1:]:
        value = q[joint.idx_v]
        if joint.nq == 2:
            out[joint.idx_q:joint.idx_q + 2] = math.cos(value), math.sin(value)
        else:
            out[joint.idx_q] = value
    return out


def _states(model: RobotModel, seed: int):
    rng = np.random.default_rng(seed)
    lo = np.array([max(j.limits.position[0], -math.pi if j.type == "revolute" else -0.5) for j in model.joints])
    hi = np.array([min(j.limits.position[1], math.pi if j.type == "revolute" else 0.5) for j in model.joints])
    for _ in range(STATES):
        yield rng.uniform(lo, hi), rng.uniform(-2, 2, model.dof), rng.uniform(-3, 3, model.dof)


def _err(actual, expected) -> float:
    """Max error relative to max(1, |expected|)."""
    expected = np.asarray(expected)
    return float(np.max(np.abs(np.asarray(actual) - expected))) / max(1.0, float(np.max(np.abs(expected))))


def _drive_terms(model: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(reflected rotor inertia, viscous, Coulomb against q̇ > 0, against q̇ < 0) per joint: what armgen adds
    and Pinocchio's URDF dynamics lack."""
    drives = [j.drive for j in model.joints]
    negative = [d.coulomb if d.coulomb_negative is None else d.coulomb_negative for d in drives]
    return (np.array([d.reflected_inertia for d in drives]), np.array([d.viscous for d in drives]),
            np.array([d.coulomb for d in drives]), np.array(negative))


@pytest.mark.parametrize("name", list(MODELS))
def test_pinocchio_from_the_urdf_matches_the_generated_functions(name: str, robots) -> None:
    model, robot = MODELS[name], robots[name]
    pm, tool = _pinocchio(model)
    assert pm.nv == model.dof and [pm.names[i] for i in range(1, pm.njoints)] == [j.name for j in model.joints]
    data = pm.createData()
    armature = _drive_terms(model)[0]
    worst: dict[str, float] = {}
    for q, qd, qdd in _states(model, seed=sum(map(ord, name))):
        pq = _pin_q(pm, q)
        pin.framesForwardKinematics(pm, data, pq)
        crba = pin.crba(pm, data, pq)
        mass = np.triu(crba) + np.triu(crba, 1).T
        tau = pin.rnea(pm, data, pq, qd, qdd)
        drive = armature * qdd + friction(model, qd)
        errors = {
            "tool_pose": _err(robot.tool_pose(q), data.oMf[tool].homogeneous),
            "mass_matrix": _err(robot.mass_matrix(q), mass + np.diag(armature)),
            "gravity_vector": _err(robot.gravity_vector(q), pin.computeGeneralizedGravity(pm, data, pq)),
            "inverse_dynamics": _err(robot.inverse_dynamics(q, qd, qdd), tau + drive),
        }
        # aba (no armature, no friction): armgen's forward dynamics reaches the same q̈ from τ plus its drive terms.
        qdd_pin = pin.aba(pm, data, pq, qd, tau)
        drive_pin = armature * qdd_pin + friction(model, qd)
        errors["forward_dynamics"] = _err(robot.forward_dynamics(q, qd, tau + drive_pin), qdd_pin)
        for key, value in errors.items():
            worst[key] = max(worst.get(key, 0.0), value)
    assert all(v <= RTOL for v in worst.values()), f"{name}: max relative errors {worst}"


def test_what_urdf_cannot_carry_is_lost_and_said() -> None:
    """Rotor inertia: only a comment (Pinocchio's armature stays 0); friction reaches Pinocchio's damping and
    friction; unset limits are finite values inside armgen's ranges, each named in a comment."""
    model = MODELS["urdf_placed"]
    text = to_urdf(model)
    pm = pin.buildModelFromXML(text)
    armature, viscous, coulomb, _ = _drive_terms(model)
    assert armature.any() and not pm.armature.any()
    assert text.count("URDF cannot carry it (lost)") == 2
    assert "reflected inertia (armature) 1.28 kg·m²" in text and "reflected inertia (armature) 1.0 kg·m²" in text
    np.testing.assert_array_equal(pm.damping, viscous)
    np.testing.assert_array_equal(pm.friction, coulomb)
    root = ET.fromstring(text)
    kinds = {j.get("name"): j.get("type") for j in root.iter("joint")}
    assert kinds == {"base_fixed": "fixed", "q1": "continuous", "q2": "revolute", "q3": "prismatic",
                     "q4": "revolute", "tool_fixed": "fixed"}
    limits = {j.get("name"): j.find("limit").attrib for j in root.iter("joint") if j.find("limit") is not None}
    assert limits["q1"] == {"velocity": repr(UNSET_ANGULAR_SPEED), "effort": repr(UNSET_EFFORT)}
    assert limits["q2"]["lower"] == repr(-UNSET_ANGLE) and limits["q2"]["upper"] == "2.0"
    assert (limits["q3"]["lower"], limits["q3"]["upper"]) == (repr(-UNSET_LENGTH), repr(UNSET_LENGTH))
    assert limits["q3"]["velocity"] == repr(UNSET_LINEAR_SPEED)
    assert limits["q4"] == {"lower": "-3.0", "upper": "3.0", "velocity": "2.0", "effort": "50.0"}
    assert text.count("limits unset in the armgen model") == 3
    # The values written for unset limits are limits armgen itself accepts (an importer can read them back).
    b = RobotBuilder("unset_limits")
    b.placed("revolute", limits=Limits(position=(-UNSET_ANGLE, UNSET_ANGLE), velocity=UNSET_ANGULAR_SPEED,
                                       effort=UNSET_EFFORT), link=_inertial(np.random.default_rng(1)))
    b.placed("prismatic", limits=Limits(position=(-UNSET_LENGTH, UNSET_LENGTH), velocity=UNSET_LINEAR_SPEED,
                                        effort=UNSET_EFFORT), link=_inertial(np.random.default_rng(2)))
    b.build()


def test_welding7_boxes_sit_where_armgen_puts_them(robots) -> None:
    """Each box's <visual> and <collision> pose, through Pinocchio's link frame, is armgen's DH link frame
    moved to the box centre (boxes are given in DH frames, the URDF links are the placed frames)."""
    for name in ("welding7", "urdf_rand71", "urdf_rand87"):
        model, robot = MODELS[name], robots[name]
        text = to_urdf(model)
        pm = pin.buildModelFromXML(text)
        data = pm.createData()
        links = {link.get("name"): link for link in ET.fromstring(text).iter("link")}
        boxed = [(i, j) for i, j in enumerate(model.joints) if j.link.box is not None]
        assert boxed
        for q, _, _ in list(_states(model, seed=3))[:5]:
            pin.framesForwardKinematics(pm, data, _pin_q(pm, q))
            dh_frames = np.asarray(robot.link_poses(q))
            for i, joint in boxed:
                box = joint.link.box
                expected = dh_frames[i] @ pose_4x4(box.center, (0.0, 0.0, 0.0))
                link_frame = data.oMf[pm.getFrameId(f"{joint.name}_link", pin.BODY)].homogeneous
                for tag in ("visual", "collision"):
                    element = links[f"{joint.name}_link"].find(tag)
                    origin = element.find("origin")
                    xyz = [float(v) for v in origin.get("xyz").split()]
                    rpy = [float(v) for v in origin.get("rpy").split()]
                    assert [float(v) for v in element.find("geometry/box").get("size").split()] == list(box.size)
                    np.testing.assert_allclose(link_frame @ pose_4x4(xyz, rpy), expected, atol=1e-12, rtol=0)


def test_numbers_round_trip_exactly() -> None:
    """Every number is written with repr: the inertial values read back are the model's bits."""
    model = MODELS["urdf_rand71"]
    from armgen.derive.model import as_placed

    placed = as_placed(model)
    links = {link.get("name"): link for link in ET.fromstring(to_urdf(model)).iter("link")}
    for joint in placed.joints:
        inertial = links[f"{joint.name}_link"].find("inertial")
        if inertial is None:
            assert joint.link.mass == 0
            continue
        assert float(inertial.find("mass").get("value")) == joint.link.mass
        assert tuple(float(v) for v in inertial.find("origin").get("xyz").split()) == joint.link.com
        attrs = inertial.find("inertia").attrib
        for key, (r, c) in {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2),
                            "izz": (2, 2)}.items():
            assert float(attrs[key]) == joint.link.inertia[r][c]


HOSTILE = ("end --> <robot name='evil'><link name='x'/></robot> <!-- again -- ]]> <![CDATA[ x ]]> "
           "&amp; &lt; \x00\x01\x08\x0b\x0c\x1b\x7f \ud800 \ufffe\uffff trailing -")


def _comments(text: str) -> list[str]:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.fromstring(text, parser=parser)
    return [node.text for node in root.iter() if node.tag is ET.Comment]


def test_the_output_is_well_formed_xml_without_doctype() -> None:
    for name, model in MODELS.items():
        text = to_urdf(model)
        root = ET.fromstring(text)
        assert root.tag == "robot" and root.get("name") == model.name, name
        assert "<!DOCTYPE" not in text.upper() and "<!ENTITY" not in text.upper()
        text.encode("utf-8")


@pytest.mark.parametrize("description", [HOSTILE, "-", "--", "---->", "a-", "<!--", "-->", "]]>", "\r\n\t"])
def test_a_hostile_description_stays_inside_its_comment(description: str) -> None:
    model = dataclasses.replace(MODELS["scara4"], description=description)
    plain = dataclasses.replace(MODELS["scara4"], description="plain")
    text = to_urdf(model)
    text.encode("utf-8")  # no lone surrogate left
    root, reference = ET.fromstring(text), ET.fromstring(to_urdf(plain))
    assert [(e.tag, e.attrib) for e in root.iter()] == [(e.tag, e.attrib) for e in reference.iter()]
    comments = _comments(text)
    assert len(comments) == len(_comments(to_urdf(plain)))
    assert all("--" not in c and not c.endswith("-") for c in comments)
    assert pin.buildModelFromXML(text).nq == model.dof


def test_fixed_joint_names_never_take_a_model_joint_name() -> None:
    b = RobotBuilder("names")
    b.placed("revolute", limits=Limits(position=(-1, 1)), link=_inertial(np.random.default_rng(3)),
             name="tool_fixed")
    b.placed("revolute", limits=Limits(position=(-1, 1)), link=_inertial(np.random.default_rng(4)),
             name="base_fixed")
    b.base(xyz=(0, 0, 1))
    model = b.build()
    names = [j.get("name") for j in ET.fromstring(to_urdf(model)).iter("joint")]
    assert names == ["base_fixed_", "tool_fixed", "base_fixed", "tool_fixed_"]
    pm = pin.buildModelFromXML(to_urdf(model))
    assert [pm.names[i] for i in (1, 2)] == ["tool_fixed", "base_fixed"]


def test_an_invalid_model_is_named_not_written() -> None:
    from armgen.derive.model import ModelError

    model = MODELS["scara4"]
    first = dataclasses.replace(model.joints[0], link=dataclasses.replace(model.joints[0].link, mass=math.nan))
    bad = dataclasses.replace(model, joints=(first, *model.joints[1:]))
    with pytest.raises(ModelError, match=r"to_urdf\(model\): joints\[0\]\.link\.mass: expected .*got nan"):
        to_urdf(bad)
    with pytest.raises(ModelError, match=r"to_urdf\(model\): model: expected a RobotModel"):
        to_urdf("robots/scara4.toml")  # type: ignore[arg-type]


# MuJoCo refuses a moving body with zero mass ("mass and inertia of moving bodies must be larger than
# mjMINVAL"), as welding7's wrist links q5, q6 and puma560's link 1 are: the export's <mujoco><compiler
# boundmass boundinertia> lets it bound them (1e-9 kg, 1e-12 kg·m²), which moves M by ~1e-9 relative there.
MUJOCO_MODELS = ("scara4", "urdf_placed", "urdf_gimbal", "welding7", "puma560")
MUJOCO_RTOL = 1e-8  # the bounds move M by up to ~4e-10 relative (they lift any principal moment below them)


@pytest.mark.parametrize("name", MUJOCO_MODELS)
def test_mujoco_compiles_the_urdf_and_agrees_on_the_mass_matrix(name: str, robots) -> None:
    mujoco = pytest.importorskip("mujoco")
    model, robot = MODELS[name], robots[name]
    mj = mujoco.MjModel.from_xml_string(to_urdf(model))
    assert mj.nv == model.dof
    data = mujoco.MjData(mj)
    armature = _drive_terms(model)[0]
    full = np.zeros((mj.nv, mj.nv))
    for q, _, _ in list(_states(model, seed=9))[:10]:
        data.qpos[:] = q
        mujoco.mj_forward(mj, data)
        if hasattr(data, "qM"):  # MuJoCo < 4 takes the sparse qM; 4.x takes the data
            mujoco.mj_fullM(mj, full, data.qM)
        else:
            mujoco.mj_fullM(mj, data, full)
        assert _err(full + np.diag(armature), robot.mass_matrix(q)) <= MUJOCO_RTOL, name
