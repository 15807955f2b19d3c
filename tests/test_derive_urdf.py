"""URDF import (derive/urdf.py), the model-file writer (derive/model_file.py) and their commands.

Refusals (each names the element and the attribute), chain selection, fixed-joint and branch merging against
inertias computed by hand, snapping, the round trip URDF -> model -> TOML -> model, a fuzz of mutated URDF text
(every input loads or raises ModelError), every URDF file of example-robot-data, and `armgen import` / `armgen
derive x.urdf` in a subprocess. The numbers against Pinocchio are in test_derive_urdf_pinocchio.py.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import math
import subprocess
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from armgen.derive.model import Drive, Inertial, Limits, ModelError, Pose, load_model, parse_model
from armgen.derive.model_file import dumps
from armgen.derive.urdf import MAX_URDF_BYTES, SNAP_ANGLE, load_urdf, loads_urdf, read_urdf, reads_urdf
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.helpers import PYTHON, REPO

ROBOTS_DATA = Path(str(importlib.metadata.distribution("example-robot-data").locate_file(
    "cmeel.prefix/share/example-robot-data/robots")))
VENDOR = {"panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
          "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
          "so101": ("so_arm_description/urdf/so101.urdf", "gripper_frame_link")}

INERTIA = '<inertia ixx="{a}" iyy="{a}" izz="{a}" ixy="0" ixz="0" iyz="0"/>'


def _inertial(mass: float = 1.0, xyz: str = "0 0 0.1", i: float = 0.01) -> str:
    return f'<inertial><origin xyz="{xyz}"/><mass value="{mass}"/>{INERTIA.format(a=i)}</inertial>'


def _joint(name: str, parent: str, child: str, jtype: str = "revolute", xyz: str = "0 0 0.2", rpy: str = "0 0 0",
           axis: str = "0 0 1", extra: str = '<limit lower="-3" upper="3" velocity="2" effort="10"/>') -> str:
    return (f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{extra}</joint>')


# base -> j1 -> l1 -> j2 -> l2 -> tip_joint (fixed) -> tip
TOY = f"""<?xml version="1.0"?>
<robot name="Toy-Arm">
  <link name="base"/>
  <link name="l1">{_inertial()}</link>
  <link name="l2">{_inertial(2.0)}<visual><geometry><mesh filename="package://toy/l2.stl" scale="1 1 1"/>
    </geometry></visual></link>
  <link name="tip"/>
  {_joint("j1", "base", "l1")}
  {_joint("j2", "l1", "l2", xyz="0 0 0.3", rpy="1.5707963267948966 0 0")}
  {_joint("tip_joint", "l2", "tip", "fixed", xyz="0.1 0 0", extra="")}
</robot>
"""


def _toy(**changes: str) -> str:
    text = TOY
    for old, new in changes.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


def test_the_toy_arm_reads():
    result = reads_urdf(TOY, "toy.urdf")
    model = result.model
    assert model.name == "toy_arm" and [j.name for j in model.joints] == ["j1", "j2"]
    assert all(j.placed for j in model.joints)
    assert model.joints[0].origin == Pose((0.0, 0.0, 0.2), (0.0, 0.0, 0.0))
    assert model.joints[1].origin == Pose((0.0, 0.0, 0.3), (math.pi / 2, 0.0, 0.0))
    assert model.tool == Pose((0.1, 0.0, 0.0), (0.0, 0.0, 0.0)) and model.base == Pose()
    assert model.joints[1].limits == Limits((-3.0, 3.0), 2.0, 10.0)
    assert model.joints[0].link == Inertial(1.0, (0.0, 0.0, 0.1), ((0.01, 0, 0), (0, 0.01, 0), (0, 0, 0.01)))
    assert (result.base, result.tip, result.snaps, result.held) == ("base", "tip", (), ())
    assert [(m.link, m.urdf_link, m.filename) for m in result.meshes] == [(2, "l2", "package://toy/l2.stl")]


# ---------------------------------------------------------------------------
# Refusals: each names the file, the element and the attribute

REFUSALS = [
    # (description, text, substrings the message must contain)
    ("doctype", _toy(**{'<?xml version="1.0"?>': '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY x "y">]>'}),
     ["toy.urdf", "line 1", "<!DOCTYPE", "refused"]),
    ("entity", _toy(**{'<robot name="Toy-Arm">': '<!ENTITY  lol "lol"><robot name="Toy-Arm">'}),
     ["<!ENTITY", "refused"]),
    ("not xml", TOY[:-20], ["toy.urdf", "not valid XML"]),
    ("not a robot", "<model/>", ["<model>", "<robot>"]),
    ("xacro", _toy(**{'<robot name="Toy-Arm">': '<robot name="Toy-Arm" xmlns:xacro="http://www.ros.org/wiki/xacro">'
                                               '<xacro:include filename="x.xacro"/>'}),
     ["<include>", "xacro", "expand it first"]),
    ("xacro expression", _toy(**{'xyz="0.1 0 0"': 'xyz="${a} 0 0"'}),
     ["joint 'tip_joint' <origin> xyz", "unexpanded xacro expression"]),
    ("joint type", _toy(**{'type="fixed"': 'type="ball"'}),
     ["joint 'tip_joint' type", "expected one of revolute, continuous", '"ball"']),
    ("floating on the chain", _toy(**{'<joint name="j2" type="revolute"': '<joint name="j2" type="floating"'}),
     ["joint 'j2' type", "floating"]),
    ("planar on the chain", _toy(**{'<joint name="j1" type="revolute"': '<joint name="j1" type="planar"'}),
     ["joint 'j1' type", "planar"]),
    ("mimic on the chain", _toy(**{'effort="10"/></joint>\n  <joint name="tip_joint"':
                                   'effort="10"/><mimic joint="j1"/></joint>\n  <joint name="tip_joint"'}),
     ["joint 'j2' <mimic>", "follows 'j1'"]),
    ("missing link", _toy(**{'<child link="tip"/>': '<child link="tipp"/>'}),
     ["joint 'tip_joint' <child> link", "no link named 'tipp'"]),
    ("missing parent element", _toy(**{'<parent link="l2"/>': ""}), ["joint 'tip_joint' <parent>", "missing"]),
    ("missing link attribute", _toy(**{'<parent link="l2"/>': "<parent/>"}),
     ["joint 'tip_joint' <parent> link", "missing"]),
    ("two parents: a closed loop", _toy(**{"</robot>": _joint("j3", "base", "l2") + "</robot>"}),
     ["joint 'j3' <child> link", "already the child of joint 'j2'", "loop"]),
    ("two roots", _toy(**{"</robot>": '<link name="stray"/></robot>'}), ["<robot>", "one root link", "'stray'"]),
    ("a loop without a root", _toy(**{'<link name="tip"/>': '<link name="tip"/><link name="a"/><link name="b"/>',
                                     "</robot>": _joint("ab", "a", "b", "fixed", extra="")
                                     + _joint("ba", "b", "a", "fixed", extra="") + "</robot>"}),
     ["<robot>", "'a', 'b'", "closed loop"]),
    ("duplicate link", _toy(**{'<link name="tip"/>': '<link name="tip"/><link name="l1"/>'}),
     ["link 'l1'", "unique"]),
    ("duplicate joint", _toy(**{"</robot>": _joint("j1", "tip", "x", "fixed", extra="") + '<link name="x"/></robot>'}),
     ["joint 'j1'", "unique"]),
    ("text in xyz", _toy(**{'xyz="0 0 0.3"': 'xyz="0 zero 0.3"'}),
     ["joint 'j2' <origin> xyz", "3 numbers", '"0 zero 0.3"']),
    ("two numbers in xyz", _toy(**{'xyz="0 0 0.3"': 'xyz="0 0.3"'}), ["joint 'j2' <origin> xyz", "3 numbers"]),
    ("nan in rpy", _toy(**{'rpy="1.5707963267948966 0 0"': 'rpy="nan 0 0"'}), ["joint 'j2' <origin> rpy"]),
    ("python's float syntax", _toy(**{'xyz="0 0 0.3"': 'xyz="0 0 1_0"'}), ["joint 'j2' <origin> xyz"]),
    ("overflow", _toy(**{'xyz="0 0 0.3"': 'xyz="0 0 1e999"'}), ["joint 'j2' <origin> xyz", "finite"]),
    ("a length out of range", _toy(**{'xyz="0 0 0.3"': 'xyz="0 0 2e3"'}), ["joint 'j2' <origin> xyz", "sane range"]),
    ("negative mass", _toy(**{'<mass value="2.0"/>': '<mass value="-2"/>'}),
     ["link 'l2' <inertial> <mass> value", "mass >= 0"]),
    ("missing mass", _toy(**{'<mass value="2.0"/>': ""}), ["link 'l2' <inertial> <mass>", "missing"]),
    ("missing ixz", _toy(**{'<mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0"':
                            '<mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0"'}),
     ["link 'l2' <inertial> <inertia> ixz", "missing"]),
    ("unrealisable inertia", _toy(**{'<mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01"':
                                     '<mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.05"'}),
     ["link 'l2' <inertial> <inertia>", "not physically realisable"]),
    ("two inertials", _toy(**{'<link name="l1">': f'<link name="l1">{_inertial()}'}),
     ["link 'l1' <inertial>", "one <inertial>"]),
    ("missing limit", _toy(**{'<limit lower="-3" upper="3" velocity="2" effort="10"/></joint>\n  <joint name="j2"':
                              '</joint>\n  <joint name="j2"'}), ["joint 'j1' <limit>", "missing", "continuous"]),
    ("lower >= upper", _toy(**{'<limit lower="-3" upper="3" velocity="2" effort="10"/></joint>\n  <joint name="j2"':
                               '<limit lower="1" upper="1" velocity="2" effort="10"/></joint>\n  <joint name="j2"'}),
     ["joint 'j1' <limit> upper", "lower < upper"]),
    ("missing effort", _toy(**{'<limit lower="-3" upper="3" velocity="2" effort="10"/></joint>\n  <joint name="j2"':
                               '<limit lower="-3" upper="3" velocity="2"/></joint>\n  <joint name="j2"'}),
     ["joint 'j1' <limit> effort", "missing"]),
    ("negative velocity", _toy(**{'velocity="2" effort="10"/></joint>\n  <joint name="j2"':
                                  'velocity="-2" effort="10"/></joint>\n  <joint name="j2"'}),
     ["joint 'j1' <limit> velocity", "expected a limit >= 0 [rad/s] (0: not set)"]),
    ("zero axis", _toy(**{'axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2" effort="10"/></joint>\n'
                          '  <joint name="j2"': 'axis xyz="0 0 0"/><limit lower="-3" upper="3" velocity="2" '
                                                'effort="10"/></joint>\n  <joint name="j2"'}),
     ["joint 'j1' <axis> xyz", "nonzero"]),
    ("negative damping", _toy(**{'effort="10"/></joint>\n  <joint name="tip_joint"':
                                 'effort="10"/><dynamics damping="-1"/></joint>\n  <joint name="tip_joint"'}),
     ["joint 'j2' <dynamics> damping", ">= 0"]),
    ("two origins", _toy(**{'<origin xyz="0.1 0 0" rpy="0 0 0"/>': '<origin xyz="0.1 0 0"/><origin/>'}),
     ["joint 'tip_joint' <origin>", "one <origin>"]),
    ("no links", "<robot name='x'/>", ["<robot>", "at least one <link>"]),
    ("bad robot name", TOY, ["name", "C identifier"]),  # name= below
]


@pytest.mark.parametrize(("text", "needles"), [(t, n) for _, t, n in REFUSALS], ids=[d for d, _, _ in REFUSALS])
def test_a_bad_urdf_is_refused_naming_element_and_attribute(text, needles):
    kwargs = {"name": "Bad Name"} if "C identifier" in needles else {}
    with pytest.raises(ModelError) as info:
        loads_urdf(text, "toy.urdf", **kwargs)
    message = str(info.value)
    assert message.startswith("toy.urdf: ") and "\n" not in message, message
    for needle in needles:
        assert needle in message, (needle, message)


@pytest.mark.parametrize(("kwargs", "needles"), [
    ({"tip": "nowhere"}, ["tip", "expected a link of the file", '"nowhere"']),
    ({"base": "nowhere"}, ["base", "expected a link of the file"]),
    ({"base": "l2", "tip": "l1"}, ["tip", "'l1' is not below the base 'l2'"]),
    ({"base": "l2"}, ["tip", "no moving joint between base 'l2' and tip 'tip'"]),
    ({"hold": {"nope": 0.1}}, ["hold nope", "no joint named"]),
    ({"hold": {"j1": 0.1}}, ["hold j1", "on the chain"]),
    ({"hold": {"tip_joint": 0.1}}, ["hold tip_joint", "fixed joint has no position"]),
])
def test_bad_options_are_refused(kwargs, needles):
    with pytest.raises(ModelError) as info:
        loads_urdf(TOY, "toy.urdf", **kwargs)
    for needle in needles:
        assert needle in str(info.value), (needle, str(info.value))


def test_file_errors_name_the_file(tmp_path):
    with pytest.raises(ModelError, match="no such URDF file"):
        load_urdf(tmp_path / "missing.urdf")
    with pytest.raises(ModelError, match="is a folder"):
        load_urdf(tmp_path)
    (tmp_path / "latin1.urdf").write_bytes(TOY.replace("Toy-Arm", "Toy-\xe4rm").encode("latin-1"))
    with pytest.raises(ModelError, match=r"latin1\.urdf: not UTF-8"):
        load_urdf(tmp_path / "latin1.urdf")
    (tmp_path / "huge.urdf").write_bytes(b" " * (MAX_URDF_BYTES + 1))
    with pytest.raises(ModelError, match=r"huge\.urdf: larger than 8 MiB"):
        load_urdf(tmp_path / "huge.urdf")
    (tmp_path / "toy.urdf").write_text(TOY)
    assert load_urdf(tmp_path / "toy.urdf") == loads_urdf(TOY, "toy.urdf")


# ---------------------------------------------------------------------------
# The chain: which links, merged how

BRANCHED = _toy(**{'<link name="tip"/>': '<link name="tip"/><link name="finger_a"/><link name="finger_b"/>',
                   "</robot>": _joint("fa", "l2", "finger_a", "prismatic", xyz="0 0 0.05", axis="0 1 0",
                                      extra='<limit lower="0" upper="0.04" velocity="1" effort="5"/>')
                   + _joint("fb", "l2", "finger_b", "prismatic", xyz="0 0 0.05", axis="0 -1 0",
                            extra='<limit lower="0" upper="0.04" velocity="1" effort="5"/><mimic joint="fa"/>')
                   + "</robot>"})


def test_an_ambiguous_tip_is_an_error_listing_the_leaves():
    with pytest.raises(ModelError) as info:
        loads_urdf(BRANCHED, "hand.urdf")
    message = str(info.value)
    for needle in ("hand.urdf: tip: the chain's end is ambiguous", "3 leaves are deepest", "--tip",
                   "'finger_a' (3 joints)", "'finger_b' (3 joints)", "'tip' (3 joints)"):
        assert needle in message, (needle, message)
    result = reads_urdf(BRANCHED, "hand.urdf", tip="tip")
    assert result.held == (("fa", 0.0), ("fb", 0.0)) and result.model.dof == 2


def test_the_default_tip_is_the_single_deepest_leaf_and_base_may_be_any_link():
    text = _toy(**{"</robot>": '<link name="side"/>' + _joint("side_joint", "l1", "side", "fixed", extra="")
                   + "</robot>"})
    assert reads_urdf(text).tip == "tip"  # 'side' is a leaf two joints deep, 'tip' three
    from_l1 = reads_urdf(text, base="l1")
    assert from_l1.base == "l1" and [j.name for j in from_l1.model.joints] == ["j2"]
    assert from_l1.model.joints[0].link.mass == 2.0


def _held_inertia(value: float) -> Inertial:
    """Link l2 (2 kg at (0, 0, 0.1), I = 0.01 E) with fingers of 0.5 kg at (0, ±value, 0.05) (I = 0.001 E)."""
    masses = [(2.0, np.array([0.0, 0.0, 0.1]), 0.01), (0.5, np.array([0.0, value, 0.05]), 0.001),
              (0.5, np.array([0.0, -value, 0.05]), 0.001)]
    total = 3.0
    com = sum(m * c for m, c, _ in masses) / total
    inertia = sum(i * np.eye(3) + m * ((c - com) @ (c - com) * np.eye(3) - np.outer(c - com, c - com))
                  for m, c, i in masses)
    return Inertial(total, tuple(com), tuple(tuple(row) for row in inertia))


def test_held_branches_are_merged_at_their_hold_value_mimic_included():
    fingers = BRANCHED.replace('<link name="finger_a"/>', f'<link name="finger_a">{_inertial(0.5, "0 0 0", 0.001)}'
                                                          f'</link>').replace(
        '<link name="finger_b"/>', f'<link name="finger_b">{_inertial(0.5, "0 0 0", 0.001)}</link>')
    for value in (0.0, 0.03):
        result = reads_urdf(fingers, tip="tip", hold={"fa": value} if value else None)
        assert result.held == (("fa", value), ("fb", value))  # fb mimics fa: multiplier 1, offset 0
        link = result.model.joints[1].link
        expected = _held_inertia(value)
        assert link.mass == expected.mass
        np.testing.assert_allclose(link.com, expected.com, rtol=0, atol=1e-15)
        np.testing.assert_allclose(link.inertia, expected.inertia, rtol=0, atol=1e-15)
    with pytest.raises(ModelError, match=r"hold fb: joint 'fb' follows 'fa' \(mimic\); hold that joint instead"):
        reads_urdf(fingers, tip="tip", hold={"fb": 0.01})
    with pytest.raises(ModelError, match=r"hold fa: expected a position within the joint's limits \[0, 0.04\]"):
        reads_urdf(fingers, tip="tip", hold={"fa": 0.05})


def test_fixed_joints_are_merged_with_a_hand_computed_inertia():
    """l1 (2 kg, I = diag(0.1, 0.2, 0.3) at its origin) carries l1b by a fixed joint at x = 1 m turned 90° about z
    (1 kg, I = diag(0.01, 0.02, 0.03) in its inertial frame, itself turned 90° about x, at (0, 0, 0.5) in l1b).
    By hand: l1b's COM in l1 is (1, 0, 0.5); its inertia in l1 axes Rz(90°) Rx(90°) diag(0.01, 0.02, 0.03) (..)ᵀ
    = diag(0.03, 0.01, 0.02); the total COM is (1/3, 0, 1/6) and by parallel axes
    Ixx = 0.1 + 0.03 + 2·(1/6)² + 1·(1/3)² = 0.13 + 1/6,
    Iyy = 0.2 + 0.01 + 2·((1/3)² + (1/6)²) + ((2/3)² + (1/3)²) = 0.21 + 5/6,
    Izz = 0.3 + 0.02 + 2·(1/3)² + (2/3)² = 0.32 + 2/3,
    Ixz = -(2·(-1/3)(-1/6) + 1·(2/3)(1/3)) = -1/3."""
    text = f"""<robot name="merge">
      <link name="base"/>
      <link name="l1"><inertial><mass value="2"/><inertia ixx="0.1" iyy="0.2" izz="0.3" ixy="0" ixz="0" iyz="0"/>
      </inertial></link>
      <link name="l1b"><inertial><origin xyz="0 0 0.5" rpy="1.5707963267948966 0 0"/><mass value="1"/>
        <inertia ixx="0.01" iyy="0.02" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <link name="l2">{_inertial()}</link>
      {_joint("j1", "base", "l1")}
      {_joint("weld", "l1", "l1b", "fixed", xyz="1 0 0", rpy="0 0 1.5707963267948966", extra="")}
      {_joint("j2", "l1b", "l2", xyz="0 0.2 0", rpy="0 0 0.3")}
    </robot>"""
    model = loads_urdf(text)
    link = model.joints[0].link
    assert link.mass == 3.0
    np.testing.assert_allclose(link.com, (1 / 3, 0.0, 1 / 6), rtol=0, atol=1e-15)
    expected = [[0.13 + 1 / 6, 0.0, -1 / 3], [0.0, 0.21 + 5 / 6, 0.0], [-1 / 3, 0.0, 0.32 + 2 / 3]]
    np.testing.assert_allclose(link.inertia, expected, rtol=0, atol=1e-15)
    # The fixed transform is composed into the next moving joint's origin: Rz(90°) T(1, 0, 0) · T(0, 0.2, 0) Rz(0.3)
    origin = model.joints[1].origin
    assert origin.xyz == (0.8, 0.0, 0.0) or np.allclose(origin.xyz, (0.8, 0.0, 0.0), rtol=0, atol=1e-15)
    np.testing.assert_allclose(origin.rpy, (0.0, 0.0, math.pi / 2 + 0.3), rtol=0, atol=1e-15)


def test_fixed_transforms_before_the_first_and_after_the_last_joint_go_to_base_and_tool():
    text = _toy(**{'<link name="base"/>': '<link name="world"/><link name="base"/>',
                   "</robot>": _joint("mount", "world", "base", "fixed", xyz="0.5 0 0", rpy="0 0 3.14159265359",
                                      extra="") + "</robot>"})
    result = reads_urdf(text)
    assert result.base == "world"
    assert result.model.base == Pose((0.5, 0.0, 0.0), (0.0, 0.0, math.pi))  # snapped: 2.07e-12 off π
    assert result.model.tool == Pose((0.1, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert result.model.joints[0].origin == Pose((0.0, 0.0, 0.2), (0.0, 0.0, 0.0))  # not the mount again
    assert [(s.where, s.value, s.snapped) for s in result.snaps] == [
        ("joint 'mount' <origin> rpy[2]", 3.14159265359, math.pi)]


def test_snapping_moves_only_near_quarter_turns_and_is_recorded():
    text = _toy(**{'rpy="1.5707963267948966 0 0"': 'rpy="1.57079632679 1.5708 4.02456e-15"',
                   'xyz="0 0 0.3"': 'xyz="5.55112e-17 0 0.3"'})
    result = reads_urdf(text)
    origin = result.model.joints[1].origin
    assert origin.rpy == (math.pi / 2, 1.5708, 0.0) and origin.xyz == (0.0, 0.0, 0.3)
    assert {s.where: (s.value, s.snapped) for s in result.snaps} == {
        "joint 'j2' <origin> rpy[0]": (1.57079632679, math.pi / 2),
        "joint 'j2' <origin> rpy[2]": (4.02456e-15, 0.0),
        "joint 'j2' <origin> xyz[0]": (5.55112e-17, 0.0)}
    assert all(abs(s.value - s.snapped) <= SNAP_ANGLE for s in result.snaps)
    assert "3 number(s) snapped" in result.model.description


def test_joint_kinds_limits_and_dynamics_map():
    text = _toy(**{'<joint name="j1" type="revolute"': '<joint name="j1" type="continuous"',
                   '<limit lower="-3" upper="3" velocity="2" effort="10"/></joint>\n  <joint name="j2" type="revolute"':
                   '<limit velocity="4" effort="20"/><dynamics damping="0.5" friction="1.5"/></joint>\n'
                   '  <joint name="j2" type="prismatic"',
                   'rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>': 'rpy="1.5707963267948966 0 0"/>'})
    model = loads_urdf(text)
    j1, j2 = model.joints
    assert j1.type == "revolute" and j1.limits == Limits((-math.inf, math.inf), 4.0, 20.0)
    assert j1.drive == Drive(viscous=0.5, coulomb=1.5)
    assert j2.type == "prismatic" and j2.axis == (1.0, 0.0, 0.0)  # URDF's default axis
    assert j2.limits == Limits((-3.0, 3.0), 2.0, 10.0)


def test_limits_of_zero_are_read_as_not_set_and_said_so():
    result = reads_urdf(_toy(**{'<limit lower="-3" upper="3" velocity="2" effort="10"/></joint>\n  <joint name="j2"':
                                '<limit lower="0" upper="0" velocity="0" effort="0"/></joint>\n  <joint name="j2"'}))
    assert result.model.joints[0].limits == Limits()
    assert result.notes == ("joint 'j1' <limit>: lower = upper = 0 read as no position limits",
                            "joint 'j1' <limit> velocity = 0 read as no velocity limit",
                            "joint 'j1' <limit> effort = 0 read as no effort limit")


def test_only_what_the_chain_uses_is_read():
    """A broken joint or link off the chain (below the base, or above it) does not stop the arm from loading."""
    text = _toy(**{'<link name="base"/>': '<link name="world"/><link name="base"/><link name="cam">'
                                          '<inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="5" ixy="0" ixz="0"'
                                          ' iyz="0"/></inertial></link>',
                   "</robot>": _joint("mount", "world", "base", "floating", extra="")
                   + _joint("cam_joint", "world", "cam", "revolute", xyz="a b c", extra="") + "</robot>"})
    model = loads_urdf(text, base="base")
    assert [j.name for j in model.joints] == ["j1", "j2"]
    with pytest.raises(ModelError, match="joint 'cam_joint' <origin> xyz"):
        loads_urdf(text, base="world", tip="cam")


def test_joint_names_become_identifiers():
    result = reads_urdf(_toy(**{'name="j1"': 'name="joint-1"', '"j2"': '"joint 1"'}))
    assert [j.name for j in result.model.joints] == ["joint_1", "joint_1_2"]
    assert result.renamed == (("joint-1", "joint_1"), ("joint 1", "joint_1_2"))


# ---------------------------------------------------------------------------
# Round trip URDF -> model -> TOML -> model


def _reread(model):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a written file must not look like radians in a degree file, etc.
        return parse_model(tomllib.loads(dumps(model, source="x.urdf", notes=["a note\nover two lines"])), "x.toml")


@pytest.mark.parametrize("arm", sorted(VENDOR))
def test_vendor_urdf_round_trips_through_the_model_file_exactly(arm):
    path, tip = VENDOR[arm]
    model = load_urdf(ROBOTS_DATA / path, tip=tip)
    assert _reread(model) == model


def test_toy_and_branched_urdfs_round_trip():
    for model in (loads_urdf(TOY), loads_urdf(BRANCHED, tip="tip", hold={"fa": 0.02})):
        assert _reread(model) == model


def test_any_model_round_trips_through_the_model_file():
    """Shipped DH robots (boxes, drives with signed ratios and asymmetric friction, elementary steps,
    configurations) and seeded random DH and placed chains: parse(dumps(m)) == m (placed axes to 1 ulp: the
    reader normalises them again)."""
    from armgen.testing.references import random_model, random_placed_model

    models = [load_model(REPO / "robots" / f"{name}.toml") for name in ("welding7", "scara4", "puma560")]
    rng = np.random.default_rng(5)
    models += [random_model(rng, n, conv) for n in (1, 3, 6) for conv in ("standard", "modified")]
    models += [random_placed_model(rng, n, dh_rows=rows) for n in (2, 5, 7) for rows in (0.0, 0.5)]
    for model in models:
        back = _reread(model)
        axes = [np.array(j.axis) for j in back.joints]
        np.testing.assert_allclose(axes, [j.axis for j in model.joints], rtol=0, atol=2.3e-16)
        same_axes = dataclasses.replace(back, joints=tuple(
            dataclasses.replace(b, axis=a.axis) for a, b in zip(model.joints, back.joints, strict=True)))
        assert same_axes == model, model.name


def test_dumps_escapes_text():
    hostile = 'a "quoted" \\ back\tslash\x7f\x01 \u00fcn\u00ef \U0001f600 # not a comment'
    model = dataclasses.replace(loads_urdf(TOY), description=hostile)
    text = dumps(model, source="evil\nname = \"x\".urdf", notes=["line\nbreak", "tab\there"])
    assert parse_model(tomllib.loads(text), "x.toml") == model
    assert text.splitlines()[0] == '# toy_arm: armgen model file, imported from evil name = "x".urdf.'


def test_dumps_refuses_a_one_sided_position_limit():
    model = loads_urdf(TOY)
    joint = dataclasses.replace(model.joints[0], limits=Limits((-1.0, math.inf)))
    with pytest.raises(ModelError, match=r"toy_arm: joints\[0\]\.limits\.position: a model file gives both"):
        dumps(dataclasses.replace(model, joints=(joint, *model.joints[1:])))


# ---------------------------------------------------------------------------
# Every URDF file of example-robot-data, and a fuzz of mutated text: a model or a ModelError, nothing else


def test_every_example_robot_data_file_reads_or_is_refused_cleanly():
    """69 vendor and lab files (arms, hands, humanoids, quadrupeds, drones): the default chain, and where the
    tip is ambiguous the chain to the first leaf the message lists."""
    import re

    files = sorted(ROBOTS_DATA.rglob("*.urdf"))
    assert len(files) > 50
    outcomes = {"read": 0, "refused": 0}

    def read(path: Path, tip: str | None = None) -> str | None:
        try:
            read_urdf(path, tip=tip)
            outcomes["read"] += 1
        except ModelError as exc:
            assert str(exc).startswith(path.name + ": ") and "\n" not in str(exc), str(exc)
            outcomes["refused"] += 1
            return str(exc)
        return None

    for path in files:
        message = read(path)
        if message and "ambiguous" in message:
            read(path, re.findall(r"'([^']+)' \(\d+ joints\)", message)[0])
    assert outcomes["read"] >= 50, outcomes


_ATTRIBUTES = ["xyz", "rpy", "value", "ixx", "izz", "lower", "upper", "velocity", "effort", "link", "type", "name"]
_JUNK = st.one_of(st.sampled_from(["", "0", "-1", "1e308", "1e999", "nan", "inf", "0 0", "1 2 3", "1 2 3 4", "a b c",
                                   "0x10", "1_0", "${x}", "continuous", "floating", "fixed", "l1", "tip", "base",
                                   "-0", ".5", "5.", "1e-400", "3.14159265359", "&amp;", "\u00e4"]),
                  st.text(max_size=12))
FUZZ_EXAMPLES = 400


@settings(max_examples=FUZZ_EXAMPLES, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(edits=st.lists(st.tuples(st.sampled_from(_ATTRIBUTES), st.integers(0, 12), _JUNK,
                                st.sampled_from(["set", "drop", "dup"])), min_size=1, max_size=4),
       tip=st.sampled_from([None, "tip", "finger_a", "l2"]))
def test_fuzz_mutated_urdf_loads_or_raises_model_error(edits, tip):
    """Attributes set to junk, elements dropped or doubled in the branched arm: a model or a ModelError that
    names the file, never another exception (an internal error here fails the test with its traceback)."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(BRANCHED)
    elements = list(root.iter())
    for attribute, index, junk, action in edits:
        holders = [e for e in elements if attribute in e.attrib]
        if not holders:
            continue
        element = holders[index % len(holders)]
        if action == "set":
            element.set(attribute, junk)
        else:
            parent = next((p for p in root.iter() if element in list(p)), None)
            if parent is None:
                continue
            if action == "drop":
                parent.remove(element)
            else:
                parent.append(element)
    text = ET.tostring(root, encoding="unicode")
    try:
        model = loads_urdf(text, "fuzz.urdf", tip=tip)
    except ModelError as exc:
        assert str(exc).startswith("fuzz.urdf: ") and "\n" not in str(exc), str(exc)
        return
    assert model.dof >= 1 and all(math.isfinite(v) for j in model.joints for v in (*j.origin.xyz, *j.origin.rpy))


def test_the_shipped_panda_is_the_vendor_urdf_imported():
    """robots/panda.toml = `armgen import panda.urdf --tip panda_hand_tcp --name panda` plus its description and
    [configurations] (the srdf's default pose): it cannot drift from its source."""
    shipped = load_model(REPO / "robots" / "panda.toml")
    imported = load_urdf(ROBOTS_DATA / VENDOR["panda"][0], tip="panda_hand_tcp", name="panda")
    assert dataclasses.replace(shipped, description=imported.description, configurations=()) == imported
    assert shipped.configurations == (("home", (0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398)),)
    text = (REPO / "robots" / "panda.toml").read_text()
    for needle in ("example-robot-data package 6.0.0", "panda_description/urdf/panda.urdf", "Apache License, "
                   "Version 2.0", "derivative work"):
        assert needle in text, needle


# ---------------------------------------------------------------------------
# The commands, in a subprocess


def _armgen(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([PYTHON, "-m", "armgen.runtime.cli", *args], cwd=cwd, capture_output=True, text=True,
                          check=False, timeout=300)


def test_armgen_import_prints_the_model_file(tmp_path):
    (tmp_path / "hand.urdf").write_text(BRANCHED)
    proc = _armgen("import", "hand.urdf", "--tip", "tip", "--name", "hand", "--hold", "fa=0.01", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("# hand: armgen model file, imported from hand.urdf.")
    assert "Held off the chain (merged into the link that carries them): fa = 0.01, fb = 0.01." in proc.stdout
    model = parse_model(tomllib.loads(proc.stdout), "hand.toml")
    imported = load_urdf(tmp_path / "hand.urdf", tip="tip", name="hand", hold={"fa": 0.01})
    assert dataclasses.replace(model, notes=()) == imported
    # What the reading did is the model's notes, so a folder derived from the file records it in its manifest.
    assert any("Held off the chain" in note for note in model.notes)
    assert model.to_dict()["notes"] == list(model.notes)
    refused = _armgen("import", "hand.urdf", cwd=tmp_path)
    assert refused.returncode == 2 and refused.stdout == ""
    assert refused.stderr.startswith("armgen import: error: hand.urdf: tip: the chain's end is ambiguous")
    assert refused.stderr.count("\n") == 1 and "Traceback" not in refused.stderr
    bad = _armgen("import", "hand.urdf", "--tip", "tip", "--hold", "fa", cwd=tmp_path)
    assert bad.returncode == 2 and "--hold: fa: expected JOINT=VALUE" in bad.stderr


def test_armgen_derive_a_urdf_and_kinematics_only(tmp_path):
    (tmp_path / "toy.urdf").write_text(TOY)
    massless = TOY
    for mass in ("1.0", "2.0"):
        massless = massless.replace(f'<mass value="{mass}"/>{INERTIA.format(a=0.01)}',
                                    f'<mass value="0"/>{INERTIA.format(a=0)}')
    (tmp_path / "bare.urdf").write_text(massless)
    proc = _armgen("derive", "toy.urdf", "--out", "out", "--no-christoffel", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    manifest = json.loads((tmp_path / "out" / "toy_arm" / "manifest.json").read_text())
    assert {"tool_pose", "mass_matrix", "forward_dynamics"} <= {f["name"] for f in manifest["functions"]}
    quick = _armgen("derive", "toy.urdf", "--out", "quick", "--kinematics-only", "--name", "toy", cwd=tmp_path)
    assert quick.returncode == 0, quick.stdout + quick.stderr
    names = {f["name"] for f in json.loads((tmp_path / "quick" / "toy" / "manifest.json").read_text())["functions"]}
    assert "tool_pose" in names and "mass_matrix" not in names
    bare = _armgen("derive", "bare.urdf", "--out", "out", cwd=tmp_path)
    assert bare.returncode == 0, bare.stdout + bare.stderr
    assert "note: toy_arm has no inertial data" in bare.stdout and "kinematics only" in bare.stdout
    no_out = _armgen("derive", "toy.urdf", "--kinematics-only", cwd=tmp_path)  # ./generated/<name>/ by default
    assert no_out.returncode == 0 and (tmp_path / "generated" / "toy_arm" / "manifest.json").exists()
    stray = _armgen("derive", "scara4", "--tip", "x", "--out", "out", cwd=tmp_path)
    assert stray.returncode == 2 and "--tip: these options choose a URDF file's chain" in stray.stderr


@pytest.mark.parametrize("robot", ["scara4", "welding7"])
def test_armgen_export_urdf_reads_back_as_the_same_chain(robot, tmp_path):
    """`armgen export-urdf` (derive/urdf_export.py) then this importer: the same tool pose at seeded q."""
    from armgen.testing.references import dh_forward

    proc = _armgen("export-urdf", robot, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    back = loads_urdf(proc.stdout, f"{robot}.urdf", tip="tool")
    model = load_model(REPO / "robots" / f"{robot}.toml")
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = [rng.uniform(*j.limits.position) for j in model.joints]
        np.testing.assert_allclose(dh_forward(back, q)[1], dh_forward(model, q)[1], rtol=0, atol=1e-12)
    missing = _armgen("export-urdf", "no_such_robot", cwd=tmp_path)
    assert missing.returncode == 2 and missing.stderr.startswith("armgen export-urdf: error: no_such_robot: ")
