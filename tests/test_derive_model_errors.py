"""Model files and builder calls that must be refused, with messages naming file, field path and expectation.

Also: the loader never evaluates strings, and the Python builder makes the same
model as the TOML file.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sysconfig

import numpy as np
import pytest
from armgen.derive.emit import write_tree
from armgen.derive.model import Box, Drive, Inertial, Limits, ModelError, RobotBuilder, load_model

from tests.helpers import derive_files

# A valid 4-joint model; each case below breaks one thing in it.
VALID = """\
name = "arm"
{top}
[[joints]]
type = "revolute"
a = 0.5
alpha = 0.0
d = 0.1
{joint0}
[[joints]]
name = "j2"
type = "revolute"
a = 0.3
alpha = 90.0
d = 0.0

[[joints]]
name = "j3"
type = "prismatic"
a = 0.0
alpha = 0.0
d = 0.0

[[joints]]
name = "j4"
type = "revolute"
a = 0.0
alpha = {alpha4}
d = 0.0
"""


def model_text(top: str = "", joint0: str = "", alpha4: str = "0.0", replace: tuple[str, str] | None = None) -> str:
    text = VALID.format(top=top, joint0=joint0, alpha4=alpha4)
    if replace is not None:
        assert replace[0] in text
        text = text.replace(*replace, 1)
    return text


BOX = "box = { size = [0.1, 0.1, 0.1], center = [0.0, 0.0, 0.0], density = 1000.0 }"

# (id, file text, expected message substring)
MALFORMED = [
    ("not-toml", 'name = "arm\n', "arm.toml: not valid TOML: "),
    ("missing-joints", 'name = "arm"\n', "arm.toml: joints: missing; expected at least one [[joints]] table"),
    ("empty-joints", 'name = "arm"\njoints = []\n',
     "arm.toml: joints: expected at least one [[joints]] table, got none"),
    ("joints-not-tables", 'name = "arm"\njoints = 5\n',
     "arm.toml: joints: expected an array of tables ([[joints]]), got 5"),
    ("unknown-joint-field", model_text(joint0="lenght = 0.3"),
     "arm.toml: joints[0].lenght: unknown field; expected one of a, alpha, axis, d,"),
    ("unknown-top-field", model_text(top='colour = "red"'),
     "arm.toml: colour: unknown field; expected one of angle_unit, base,"),
    ("missing-number", model_text(replace=("a = 0.5\n", "")), "arm.toml: joints[0].a: missing; expected a number [m]"),
    ("string-angle", model_text(alpha4='"pi/2"'), 'arm.toml: joints[3].alpha: expected a number [deg], got "pi/2"'),
    ("bool-number", model_text(replace=("a = 0.5", "a = true")),
     "arm.toml: joints[0].a: expected a number [m], got true"),
    ("string-in-vector", model_text(top='base = { rpy = [0.0, 0.0, "90"] }'),
     'arm.toml: base.rpy[2]: expected a number [deg], got "90"'),
    ("vector-length", model_text(top="gravity = [0.0, -9.81]"),
     "arm.toml: gravity: expected an array of 3 numbers [m/s²], got [0.0, -9.81]"),
    ("pose-not-table", model_text(top="base = 5"), "arm.toml: base: expected a table, got 5"),
    ("unknown-joint-type", model_text(replace=('type = "prismatic"', 'type = "spherical"')),
     "arm.toml: joints[2].type: expected one of 'revolute', 'prismatic', got 'spherical'"),
    ("unknown-convention", model_text(top='dh_convention = "craig"'),
     "arm.toml: dh_convention: expected one of 'standard', 'modified', got 'craig'"),
    ("revolute-theta", model_text(joint0="theta = 30.0"),
     "arm.toml: joints[0].theta: only prismatic joints have a fixed theta"),
    ("negative-mass", model_text(joint0="link = { mass = -1.0 }"),
     "arm.toml: joints[0].link.mass: expected a mass >= 0 [kg], got -1.0"),
    ("box-and-mass", model_text(joint0=f"link = {{ mass = 1.0, {BOX} }}"),
     "arm.toml: joints[0].link.mass: give either box or mass/com/inertia, not both"),
    ("box-negative-size", model_text(joint0="link = { box = { size = [0.1, -0.1, 0.1], center = [0, 0, 0], "
                                            "density = 1000.0 } }"),
     "arm.toml: joints[0].link.box.size: expected positive edge lengths [m], got [0.1, -0.1, 0.1]"),
    ("box-zero-density", model_text(joint0="link = { box = { size = [0.1, 0.1, 0.1], center = [0, 0, 0], "
                                           "density = 0.0 } }"),
     "arm.toml: joints[0].link.box.density: expected a positive density [kg/m³], got 0.0"),
    ("inertia-not-realisable",
     model_text(joint0="link = { mass = 1.0, inertia = { ixx = 1.0, iyy = 1.0, izz = 3.0 } }"),
     "arm.toml: joints[0].link.inertia: not physically realisable"),
    ("inertia-negative", model_text(joint0="link = { mass = 1.0, inertia = { ixx = -1.0, iyy = 1.0, izz = 1.0 } }"),
     "arm.toml: joints[0].link.inertia: expected non-negative diagonal"),
    ("inertia-positional", model_text(joint0="link = { mass = 1.0, inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0] }"),
     "arm.toml: joints[0].link.inertia: expected the tensor's entries by name, inertia = { ixx = ..., iyy = ..., "
     "izz = ..., ixy = ..., ixz = ..., iyz = ... }"),
    ("inertia-unknown-name", model_text(joint0="link = { mass = 1.0, inertia = { Ixx = 1.0, iyy = 1.0, izz = 1.0 } }"),
     "arm.toml: joints[0].link.inertia.Ixx: unknown field; expected one of ixx, ixy, ixz, iyy, iyz, izz"),
    ("limits-reversed", model_text(joint0="limits = { position = [10.0, -10.0] }"),
     "arm.toml: joints[0].limits.position: expected lower < upper"),
    ("limits-equal", model_text(joint0="limits = { position = [10.0, 10.0] }"),
     "arm.toml: joints[0].limits.position: expected lower < upper"),
    ("limits-zero-velocity", model_text(joint0="limits = { velocity = 0.0 }"),
     "arm.toml: joints[0].limits: expected positive velocity and effort limits"),
    ("bad-name", model_text(replace=('name = "arm"', 'name = "Arm-1"')),
     "arm.toml: name: expected a C identifier in lower case (a-z, 0-9, _), got 'Arm-1'"),
    ("digit-name", model_text(replace=('name = "arm"', 'name = "7arm"')), "arm.toml: name: expected a C identifier"),
    ("bad-joint-name", model_text(replace=('name = "j2"', 'name = "j 2"')),
     "arm.toml: joints[1].name: expected an identifier (letters, digits, _), got 'j 2'"),
    ("inertia-indefinite",
     model_text(joint0="link = { mass = 1.0, inertia = { ixx = 1.0, iyy = 1.0, izz = 1.0, ixy = 2.0 } }"),
     "arm.toml: joints[0].link.inertia: not physically realisable"),
    ("duplicate-joint-name", model_text(replace=('name = "j2"', 'name = "q1"')),
     "arm.toml: joints[0].name: duplicate joint name 'q1'"),
    ("elementary-missing-joint", model_text(top='elementary = [{ op = "Rz", joint = 5 }]'),
     "arm.toml: elementary[0].joint: expected a joint number 1..4, got 5"),
    ("elementary-float-joint", model_text(top='elementary = [{ op = "Rz", joint = 1.5 }]'),
     "arm.toml: elementary[0].joint: expected a joint number (integer), got 1.5"),
    ("elementary-joint-and-value", model_text(top='elementary = [{ op = "Rz", joint = 1, value = 3.0 }]'),
     "arm.toml: elementary[0].op: expected exactly one of joint (a joint number) or value (a constant)"),
    ("elementary-unknown-op", model_text(top='elementary = [{ op = "Rw", joint = 1 }]'),
     "arm.toml: elementary[0].op: expected one of 'Rx', 'Ry', 'Rz', 'Tx', 'Ty', 'Tz', got 'Rw'"),
    ("elementary-joint-twice", model_text(top='elementary = [{ op = "Rz", joint = 1 }, { op = "Rz", joint = 1 }, '
                                              '{ op = "Rz", joint = 2 }, { op = "Rz", joint = 3 }]'),
     "arm.toml: elementary: expected each joint 1..4 exactly once, got [1, 1, 2, 3]"),
    ("nan", model_text(replace=("a = 0.5", "a = nan")), "arm.toml: joints[0].a: expected a finite number [m], got nan"),
    ("inf", model_text(replace=("d = 0.1", "d = inf")), "arm.toml: joints[0].d: expected a finite number [m], got inf"),
    ("overflow-to-inf", model_text(replace=("a = 0.5", "a = 1e400")),
     "arm.toml: joints[0].a: expected a finite number [m], got inf"),
    ("minus-inf-in-vector", model_text(top="gravity = [0.0, 0.0, -inf]"),
     "arm.toml: gravity[2]: expected a finite number [m/s²], got -inf"),
    ("nan-in-limits", model_text(joint0="limits = { position = [nan, 1.0] }"),
     "arm.toml: joints[0].limits.position[0]: expected a finite number [deg], got nan"),
    ("nan-in-inertia",
     model_text(joint0="link = { mass = 1.0, inertia = { ixx = 1.0, iyy = 1.0, izz = nan, ixy = 0.0 } }"),
     "arm.toml: joints[0].link.inertia.izz: expected a finite number [kg·m²], got nan"),
]


def test_the_valid_template_loads(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text(model_text(), encoding="utf-8")
    model = load_model(path)
    assert model.dof == 4 and [j.type for j in model.joints] == ["revolute", "revolute", "prismatic", "revolute"]
    assert model.joints[1].alpha == math.radians(90.0)


@pytest.mark.parametrize(("text", "expected"), [c[1:] for c in MALFORMED], ids=[c[0] for c in MALFORMED])
def test_malformed_model_file_is_refused_with_a_precise_message(tmp_path, text, expected):
    path = tmp_path / "arm.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ModelError) as info:
        load_model(path)
    assert expected in str(info.value)


def test_not_utf8_and_missing_file(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_bytes(b'name = "\xff"\n')
    with pytest.raises(ModelError, match=r"^arm\.toml: not UTF-8 text"):
        load_model(path)
    with pytest.raises(ModelError, match="no such model file"):
        load_model(tmp_path / "nope.toml")


def test_indefinite_inertia_tensor_is_refused(tmp_path):
    """Diagonal (1, 1, 1) with Ixy = 2: eigenvalues 3, 1, -1 — not an inertia of any body."""
    path = tmp_path / "arm.toml"
    path.write_text(model_text(
        joint0="link = { mass = 1.0, inertia = { ixx = 1.0, iyy = 1.0, izz = 1.0, ixy = 2.0 } }"))
    assert np.linalg.eigvalsh([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).min() < 0
    with pytest.raises(ModelError, match=r"arm\.toml: joints\[0\]\.link\.inertia: "):
        load_model(path)


def test_limit_error_quotes_the_values_as_written(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text(model_text(joint0="limits = { position = [10.0, -10.0] }"))
    with pytest.raises(ModelError, match=r"got \[10(\.0)?, -10(\.0)?\]"):
        load_model(path)


def test_loader_never_evaluates_strings(tmp_path):
    marker = tmp_path / "X"
    payload = f"__import__('os').system('touch {marker}')"
    quoted = '"' + payload + '"'
    cases = {  # (text replaced, replacement) -> expected message
        ("a = 0.5", f"a = {quoted}"): r'joints\[0\]\.a: expected a number \[m\], got "__import__',
        ("alpha = 0.0", f"alpha = {quoted}"): r"joints\[0\]\.alpha: expected a number \[deg\]",
        ('name = "arm"', f"name = {quoted}"): r"name: expected a C identifier",
        ('type = "revolute"', f"type = {quoted}"): r"joints\[0\]\.type: expected one of 'revolute', 'prismatic'",
        ('name = "j2"', f"name = {quoted}\nlimits = {{ position = [{quoted}, 1.0] }}"):
            r"joints\[1\]\.limits\.position\[0\]: expected a number \[deg\]",
    }
    path = tmp_path / "arm.toml"
    for (old, new), message in cases.items():
        path.write_text(model_text(replace=(old, new)))
        with pytest.raises(ModelError, match=message):
            load_model(path)
    # A free-text field keeps the string as text.
    path.write_text(model_text(top=f"description = {quoted}"))
    assert load_model(path).description == payload
    assert not marker.exists()


@pytest.mark.parametrize("field", ["joint name", "description"])
def test_names_and_description_cannot_break_the_generated_c(tmp_path, field):
    """Either the model is refused (ModelError) or the generated sources still compile."""
    text = model_text(
        replace=('name = "j2"', 'name = "j2 */ int broken; /* \\""') if field == "joint name" else None,
        top='description = "ends a comment */ int broken;"' if field == "description" else "",
        joint0="link = { mass = 1.0, inertia = { ixx = 0.1, iyy = 0.1, izz = 0.1 } }")
    path = tmp_path / "arm.toml"
    path.write_text(text)
    try:
        model = load_model(path)
    except ModelError:
        return
    out = tmp_path / "gen"
    write_tree(derive_files(model, kinematics_only=True), out)
    import numpy

    units = json.loads((out / "manifest.json").read_text())["units"]
    assert "arm_python.c" in [u["source"] for u in units]
    for source in (u["source"] for u in units):
        proc = subprocess.run(["cc", "-std=c99", "-fsyntax-only", "-Werror", f"-I{sysconfig.get_paths()['include']}",
                               f"-I{numpy.get_include()}", source], cwd=out, capture_output=True, text=True,
                              check=False)
        assert proc.returncode == 0, proc.stderr


# ---------------------------------------------------------------------------
# Builder


def test_builder_refuses_non_finite_dh_numbers():
    with pytest.raises(ModelError, match=r"^arm: joints\[1\]\.d: expected a finite number, got nan"):
        RobotBuilder("arm").revolute(a=1.0, alpha=0.0, d=0.0).revolute(a=1.0, alpha=0.0, d=math.nan)
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.alpha: expected a finite number, got '90'"):
        RobotBuilder("arm").revolute(a=1.0, alpha="90", d=0.0)  # type: ignore[arg-type]
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.a: expected a finite number, got True"):
        RobotBuilder("arm").revolute(a=True, alpha=0.0, d=0.0)


def test_builder_validates_like_the_loader():
    with pytest.raises(ModelError, match=r"^Arm: name: expected a C identifier"):
        RobotBuilder("Arm").revolute(a=1.0, alpha=0.0, d=0.0).build()
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.link\.mass: expected a mass >= 0"):
        RobotBuilder("arm").revolute(a=1.0, alpha=0.0, d=0.0, link=Inertial(mass=-1.0)).build()
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.limits\.position: expected lower < upper"):
        RobotBuilder("arm").revolute(a=1.0, alpha=0.0, d=0.0, limits=Limits(position=(1.0, -1.0))).build()
    with pytest.raises(ModelError, match=r"^arm: joints: expected at least one joint"):
        RobotBuilder("arm").build()


@pytest.mark.parametrize("where", ["base", "tool", "gravity"])
def test_builder_refuses_non_finite_poses_and_gravity(where):
    builder = RobotBuilder("arm", gravity=(0.0, 0.0, math.inf) if where == "gravity" else (0.0, 0.0, -9.81))
    builder.revolute(a=1.0, alpha=0.0, d=0.0)
    if where == "base":
        builder.base((math.nan, 0.0, 0.0))
    elif where == "tool":
        builder.tool((0.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(ModelError, match=f"^arm: {where}"):
        builder.build()


def welding7_by_builder() -> RobotBuilder:
    """welding7 as robots/welding7.toml has it, written with the builder (radians)."""
    deg = math.radians

    def limits(lo: float, hi: float, vel: float, effort: float) -> Limits:
        return Limits(position=(deg(lo), deg(hi)), velocity=deg(vel), effort=float(effort))

    def box(size: tuple[float, float, float], center: tuple[float, float, float]) -> Box:
        return Box(size=size, center=center, density=2700.0)

    arm = RobotBuilder("welding7", gravity=(0.0, 0.0, -9.81), convention="standard")
    arm.revolute(name="q1", a=0.0, alpha=deg(-90.0), d=0.8, limits=limits(-180, 180, 180, 400),
                 link=box((0.1, 0.85, 0.1), (0.0, 0.375, 0.0)))
    for k in (2, 3, 4):
        arm.revolute(name=f"q{k}", a=0.4, alpha=0.0, d=0.0, limits=limits(-170, 170, 180, 400),
                     link=box((0.5, 0.1, 0.1), (-0.2, 0.0, 0.0)))
    arm.revolute(name="q5", a=0.0, alpha=deg(90.0), d=0.0, limits=limits(-170, 170, 360, 100), link=Inertial())
    arm.revolute(name="q6", a=0.0, alpha=deg(-90.0), d=0.0, offset=deg(-90.0), limits=limits(-170, 170, 360, 100),
                 link=Inertial())
    arm.revolute(name="q7", a=0.0, alpha=0.0, d=0.2, limits=limits(-360, 360, 360, 100),
                 link=box((0.05, 0.05, 0.3), (0.0, 0.0, -0.1)))
    for name, q_deg in (("zero", [0] * 7), ("home", [0, -30, 60, -30, 45, 30, 0]),
                        ("reach-left", [60, -45, 30, 45, -30, 20, 90]), ("folded", [-90, -80, 120, -60, 90, -45, 30])):
        arm.configuration(name, [deg(v) for v in q_deg])
    return arm


def test_builder_makes_the_same_model_as_the_toml_file(welding7_model):
    built = welding7_by_builder().build()
    # The builder has no description or elementary sequence: compare everything else.
    from_file = dataclasses.replace(welding7_model, description="", elementary=())
    assert built.to_dict() == from_file.to_dict()
    assert built.sha256() == from_file.sha256()
    assert built == from_file


def test_builder_model_differs_when_one_number_does(welding7_model):
    """The comparison above is sensitive: a 1e-12 change in one length changes the hash."""
    arm = welding7_by_builder()
    changed = arm.build()
    joints = list(changed.joints)
    joints[3] = dataclasses.replace(joints[3], a=0.4 + 1e-12)
    changed = dataclasses.replace(changed, joints=tuple(joints))
    assert changed.sha256() != dataclasses.replace(welding7_model, description="", elementary=()).sha256()


def test_model_hash_does_not_depend_on_int_or_float_spelling():
    def arm(effort, mass):
        return (RobotBuilder("arm").revolute(a=1.0, alpha=0.0, d=0.0, limits=Limits(effort=effort),
                                             link=Inertial(mass=mass)).build())

    assert arm(400.0, 2.0) == arm(400, 2)  # equal as values...
    assert arm(400.0, 2.0).sha256() == arm(400, 2).sha256()  # ...so they must hash the same


# ---------------------------------------------------------------------------
# Issue 12: every number finite and in a sane range, no internal exception from a hostile file

LINK = "link = {{ mass = 1.0, com = [{com}], inertia = {{ ixx = 0.1, iyy = 0.1, izz = 0.1 }} }}"
SANE = "in a sane range"
ELEMENTARY = 'elementary = [{{ op = "Rz", joint = 1 }}, {{ op = "Rz", joint = 2 }}, {{ op = "{op3}", joint = 3 }}, ' \
             '{{ op = "Rz", joint = 4 }}]'

# (id, file text, expected message substring); each raised OverflowError, LinAlgError or ValueError (at
# derive), or loaded, before issue 12.
HOSTILE = [
    ("int-400-digits", model_text(replace=("a = 0.5", "a = 1" + "0" * 399)),
     f"arm.toml: joints[0].a: expected a finite number [m] {SANE} (|x| <= 1000), got an integer of 400 digits"),
    ("int-400-digits-in-limits", model_text(joint0="limits = { velocity = 1" + "0" * 399 + " }"),
     f"arm.toml: joints[0].limits.velocity: expected a finite number [deg/s] {SANE}"),
    ("int-5000-digits", model_text(replace=("a = 0.5", "a = 1" + "0" * 4999)),
     "arm.toml: not valid TOML: an integer literal of more than 4300 digits"),
    ("elementary-joint-400-digits", model_text(top='elementary = [{ op = "Rz", joint = 1' + "0" * 399 + " }]"),
     "arm.toml: elementary[0].joint: expected a joint number 1..4, got an integer of 400 digits"),
    ("box-size-1e308", model_text(joint0="link = { box = { size = [1e308, 0.1, 0.1], center = [0, 0, 0], "
                                         "density = 1000.0 } }"),
     f"arm.toml: joints[0].link.box.size[0]: expected a finite number [m] {SANE}"),
    ("box-mass-out-of-range", model_text(joint0="link = { box = { size = [1000, 1000, 1000], center = [0, 0, 0], "
                                                "density = 1e5 } }"),
     "arm.toml: joints[0].link.box: its mass, density × size = 1e+14 kg, is outside a sane range"),
    ("box-density-1e300", model_text(joint0="link = { box = { size = [0.1, 0.1, 0.1], center = [0, 0, 0], "
                                            "density = 1e300 } }"),
     f"arm.toml: joints[0].link.box.density: expected a finite number [kg/m³] {SANE}"),
    ("com-1e199", model_text(joint0=LINK.format(com="1e199, 0.0, 0.0")),
     f"arm.toml: joints[0].link.com[0]: expected a finite number [m] {SANE}"),
    ("mass-1e30", model_text(joint0="link = { mass = 1e30 }"),
     f"arm.toml: joints[0].link.mass: expected a finite number [kg] {SANE}"),
    ("inertia-1e300", model_text(joint0="link = { mass = 1.0, inertia = { ixx = 1e300, iyy = 1e300, izz = 1e300 } }"),
     f"arm.toml: joints[0].link.inertia.ixx: expected a finite number [kg·m²] {SANE}"),
    ("gravity-1e300", model_text(top="gravity = [0.0, 0.0, -1e300]"),
     f"arm.toml: gravity[2]: expected a finite number [m/s²] {SANE}"),
    ("base-xyz-1e300", model_text(top="base = { xyz = [1e300, 0, 0] }"),
     f"arm.toml: base.xyz[0]: expected a finite number [m] {SANE}"),
    ("tool-rpy-1e300", model_text(top="tool = { rpy = [0, 1e300, 0] }"),
     f"arm.toml: tool.rpy[1]: expected a finite number [deg] {SANE} (|x| <= 36000)"),
    ("alpha-1e20", model_text(alpha4="1e20"), f"arm.toml: joints[3].alpha: expected a finite number [deg] {SANE}"),
    ("offset-1e300", model_text(joint0="offset = 1e300"),
     f"arm.toml: joints[0].offset: expected a finite number [deg] {SANE}"),
    ("prismatic-offset-1e300", model_text(replace=('type = "prismatic"', 'type = "prismatic"\noffset = 1e300')),
     f"arm.toml: joints[2].offset: expected a finite number [m] {SANE}"),
    ("limits-1e300", model_text(joint0="limits = { position = [-1e300, 1e300] }"),
     f"arm.toml: joints[0].limits.position[0]: expected a finite number [deg] {SANE}"),
    ("effort-1e300", model_text(joint0="limits = { effort = 1e300 }"),
     f"arm.toml: joints[0].limits.effort: expected a finite number [N·m] {SANE}"),
    ("velocity-tiny", model_text(joint0="limits = { velocity = 1e-12 }"),
     "arm.toml: joints[0].limits.velocity: expected a limit >= 1e-09 [rad/s]"),
    ("gear-1e300", model_text(joint0="drive = { gear_ratio = 1e300 }"),
     f"arm.toml: joints[0].drive.gear_ratio: expected a finite number [motor turns per joint turn] {SANE}"),
    ("gear-tiny", model_text(joint0="drive = { gear_ratio = 1e-6 }"),
     "arm.toml: joints[0].drive.gear_ratio: expected a ratio with |ratio| >= 0.001 (negative: the motor turns the "
     "other way), got 1e-06"),
    ("rotor-1e300", model_text(joint0="drive = { rotor_inertia = 1e300 }"),
     f"arm.toml: joints[0].drive.rotor_inertia: expected a finite number [kg·m²] {SANE}"),
    ("elementary-value-1e300", model_text(top='elementary = [{ op = "Tx", value = 1e300 }]'),
     f"arm.toml: elementary[0].value: expected a finite number [m] {SANE}"),
    ("subnormal", model_text(replace=("a = 0.5", "a = 5e-324")),
     "arm.toml: joints[0].a: expected 0 or a normal number [m] (|x| >= 2.22507e-308), got 4.94066e-324 (subnormal)"),
    ("elementary-Ry-on-prismatic", model_text(top=ELEMENTARY.format(op3="Ry")),
     "arm.toml: elementary[2].op: joint 3 (j3) is prismatic: its coordinate must be used by Tx, Ty or Tz, got Ry"),
    ("elementary-Tz-on-revolute",
     model_text(top=ELEMENTARY.format(op3="Tz").replace('"Rz", joint = 1', '"Tz", joint = 1')),
     "arm.toml: elementary[0].op: joint 1 (q1) is revolute: its coordinate must be used by Rx, Ry or Rz, got Tz"),
    ("name-300-characters", model_text(replace=('name = "arm"', 'name = "' + "a" * 300 + '"')),
     "arm.toml: name: expected a C identifier of at most 64 characters (it names files and C symbols), "
     'got "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa..."'),
    ("joint-name-300-characters", model_text(replace=('name = "j2"', 'name = "' + "j" * 300 + '"')),
     "arm.toml: joints[1].name: expected an identifier of at most 64 characters"),
    ("name-shadows-a-header", model_text(replace=('name = "arm"', 'name = "math"'))
     , "arm.toml: name: 'math' is the name of a system header: the generated math.h would shadow <math.h>"),
    ("name-shadows-an-intrinsics-header", model_text(replace=('name = "arm"', 'name = "avx512fintrin"')),
     "arm.toml: name: 'avx512fintrin' is the name of a system header"),
    ("name-leading-underscore", model_text(replace=('name = "arm"', 'name = "_arm"')),
     "arm.toml: name: expected a name starting with a letter (C reserves leading underscores), got '_arm'"),
    ("description-too-long", model_text(top='description = "' + "x" * 1001 + '"'),
     "arm.toml: description: expected a string of at most 1000 characters, got 1001"),
    ("nested-too-deep", model_text(top="gravity = " + "[" * 5000 + "]" * 5000),
     "arm.toml: not valid TOML: arrays or tables nested too deeply"),
    ("deep-array-shown-short", model_text(top="gravity = [0.0, 0.0, " + "[" * 100 + "]" * 100 + "]"),
     "arm.toml: gravity[2]: expected a number [m/s²], got [[[[...]]]]"),
    ("too-many-joints", model_text() + '[[joints]]\ntype = "revolute"\na = 0.0\nalpha = 0.0\nd = 0.0\n' * 97,
     "arm.toml: joints: expected at most 100 tables, got 101"),
    ("long-unknown-key", model_text(top="x" * 300 + " = 1"),
     'arm.toml: "xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx...": unknown field'),
    ("key-with-newline", model_text(top='"a\\nb" = 1'), 'arm.toml: "a\\nb": unknown field'),
]


@pytest.mark.parametrize(("text", "expected"), [c[1:] for c in HOSTILE], ids=[c[0] for c in HOSTILE])
def test_hostile_model_file_gets_a_field_error(tmp_path, text, expected):
    path = tmp_path / "arm.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ModelError) as info:
        load_model(path)
    assert expected in str(info.value)
    assert len(str(info.value)) < 400  # the value is shown cut short, whatever its size


def test_hostile_file_itself(tmp_path):
    """A folder, a file over 1 MiB: one line naming the file (IsADirectoryError / a slow parse before)."""
    folder = tmp_path / "arm.toml"
    folder.mkdir()
    with pytest.raises(ModelError, match=r"arm\.toml: is a folder, expected a model file \(TOML\)"):
        load_model(folder)
    path = tmp_path / "big.toml"
    path.write_text(model_text(top="description = 'x'\n" + "# padding\n" * 120_000))
    with pytest.raises(ModelError, match=r"^big\.toml: larger than 1024 KiB; a model file is a few kB"):
        load_model(path)


def test_bounds_admit_real_arms(tmp_path):
    """The sane ranges are wide: a 200 m, 500 t crane boom and a 1 mm, 10 mg micro-manipulator link load."""
    path = tmp_path / "arm.toml"
    path.write_text(model_text(
        replace=("a = 0.5", "a = 200.0"),
        joint0="link = { mass = 5e5, com = [-100.0, 0, 0], inertia = { ixx = 1e6, iyy = 1.6e9, izz = 1.6e9 } }\n"
               "limits = { position = [-3600, 3600], velocity = 0.5, effort = 5e8 }\n"
               "drive = { rotor_inertia = 5.0, gear_ratio = 5000.0, viscous = 1e6, coulomb = 1e6 }",
        alpha4="0.0").replace("d = 0.0\n\n[[joints]]\nname = \"j4\"",
                              "d = 0.0\nlimits = { position = [0, 100] }\n\n[[joints]]\nname = \"j4\"")
        + "link = { box = { size = [0.001, 0.0005, 0.0005], center = [0, 0, 0], density = 8000.0 } }\n")
    model = load_model(path)
    assert model.joints[0].a == 200.0 and model.joints[0].limits.position[1] == pytest.approx(20 * math.pi)
    assert model.joints[3].link.mass == pytest.approx(2e-6)


def test_negative_zero_is_zero(tmp_path):
    """-0.0 and 0.0 are the same model: the same data and the same hash."""
    path = tmp_path / "arm.toml"
    path.write_text(model_text())
    plain = load_model(path)
    path.write_text(model_text(alpha4="-0.0", joint0="offset = -0.0"))
    signed = load_model(path)
    assert signed == plain and signed.sha256() == plain.sha256()
    assert math.copysign(1.0, signed.joints[0].offset) == math.copysign(1.0, signed.joints[3].alpha) == 1.0
    built = RobotBuilder("arm").revolute(a=1.0, alpha=-0.0, d=0.0).build()
    assert built.sha256() == RobotBuilder("arm").revolute(a=1.0, alpha=0.0, d=0.0).build().sha256()


def test_description_is_kept_as_written(tmp_path):
    """The reader bounds the description's length only; emit escapes it (the manifest keeps the text)."""
    path = tmp_path / "arm.toml"
    text = 'a\\u0000b */ \\u0007 /* \\\\ ${x} \\"'
    path.write_text(model_text(top=f'description = "{text}"'))
    assert load_model(path).description == 'a\x00b */ \x07 /* \\ ${x} "'


def test_c_keyword_names_are_no_problem():
    """Robot names only prefix C symbols (int_tool_pose, _armgen_int) and joint names reach only comments
    and string literals, so C and Python keywords stay allowed (a robot named int was derived and compiled
    while fixing issue 12); header names are what a robot name must not be (name-shadows-a-header)."""
    assert RobotBuilder("int").revolute(a=1.0, alpha=0.0, d=0.0, name="static").build().name == "int"


# Builder: the same checks (before issue 12 these gave NaN models, TypeError, ValueError or OverflowError).


def test_builder_range_checks_like_the_loader():
    def one(**kwargs):
        return RobotBuilder("arm").revolute(**{"a": 1.0, "alpha": 0.0, "d": 0.0, **kwargs}).build()

    with pytest.raises(ModelError, match=rf"^arm: joints\[0\]\.a: expected a finite number \[m\] {SANE}"):
        one(a=1e5)
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.a: expected a finite number, got 1000000"):
        one(a=10**400)
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.link\.mass: expected a finite number \[kg\], got nan"):
        one(link=Inertial(mass=math.nan))
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.link\.com\[1\]: expected a finite number \[m\] in a"):
        one(link=Inertial(mass=1.0, com=(0.0, 1e199, 0.0)))
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.link\.box\.size\[0\]: expected a finite number"):
        one(link=Box(size=(1e308, 1.0, 1.0), center=(0.0, 0.0, 0.0), density=1000.0))
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.link\.box\.size\[1\]: expected a number \[m\], got"):
        one(link=Box(size=(1.0, "1", 1.0), center=(0.0, 0.0, 0.0), density=1000.0))  # type: ignore[arg-type]
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.limits\.velocity: expected a finite number \[rad/s\]"):
        one(limits=Limits(velocity=math.nan))
    with pytest.raises(ModelError, match=r'^arm: joints\[0\]\.limits\.effort: expected a number \[N·m\], got "5"'):
        one(limits=Limits(effort="5"))  # type: ignore[arg-type]
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.drive\.gear_ratio: expected a finite number"):
        one(drive=Drive(gear_ratio=math.inf))
    with pytest.raises(ModelError, match=r"^arm: joints\[0\]\.link: expected a Inertial, got 5"):
        one(link=5)  # type: ignore[arg-type]
    with pytest.raises(ModelError, match=r'^arm: gravity\[0\]: expected a number \[m/s²\], got "a"'):
        RobotBuilder("arm", gravity=("a", 0.0, 0.0)).revolute(a=1.0, alpha=0.0, d=0.0).build()  # type: ignore[arg-type]
    with pytest.raises(ModelError, match=r"^arm: base\.rpy\[2\]: expected a finite number \[rad\] in a sane range"):
        RobotBuilder("arm").revolute(a=1.0, alpha=0.0, d=0.0).base(rpy=(0.0, 0.0, 10**400)).build()
    with pytest.raises(ModelError, match=r'^"aaaa[a.]*": name: expected a C identifier of at most 64 characters'):
        RobotBuilder("a" * 300).revolute(a=1.0, alpha=0.0, d=0.0).build()


def test_validate_refuses_an_elementary_op_of_the_wrong_kind():
    """validate() is shared: a model made in Python with Ry on a prismatic joint is refused there too (before,
    derivation raised ValueError from the kinematics)."""
    from armgen.derive.model import ElementaryStep, validate

    model = RobotBuilder("arm").revolute(a=1.0, alpha=0.0, d=0.0).prismatic(a=0.0, alpha=0.0).build()
    steps = (ElementaryStep("Rz", joint=1), ElementaryStep("Tx", value=1.0), ElementaryStep("Ry", joint=2))
    with pytest.raises(ModelError, match=r"^arm: elementary\[2\]\.op: joint 2 \(q2\) is prismatic"):
        validate(dataclasses.replace(model, elementary=steps), "arm")
