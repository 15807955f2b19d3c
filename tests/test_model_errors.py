"""Model files and builder calls that must be refused, with messages naming file, field path and expectation.

Also: the loader never evaluates strings, and the Python builder makes the same
model as the TOML file.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sysconfig

import numpy as np
import pytest
from armgen.derive.emit import write_tree
from armgen.derive.model import Box, Inertial, Limits, ModelError, RobotBuilder, load_model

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
    ("empty-joints", 'name = "arm"\njoints = []\n', "arm.toml: joints: missing; expected at least one [[joints]]"),
    ("joints-not-tables", 'name = "arm"\njoints = 5\n', "arm.toml: joints: expected an array of tables, got 5"),
    ("unknown-joint-field", model_text(joint0="lenght = 0.3"),
     "arm.toml: joints[0].lenght: unknown field; expected one of a, alpha, d,"),
    ("unknown-top-field", model_text(top='colour = "red"'), "arm.toml: colour: unknown field; expected one of base,"),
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
    ("inertia-not-realisable", model_text(joint0="link = { mass = 1.0, inertia = [1.0, 1.0, 3.0, 0.0, 0.0, 0.0] }"),
     "arm.toml: joints[0].link.inertia: not physically realisable"),
    ("inertia-negative", model_text(joint0="link = { mass = 1.0, inertia = [-1.0, 1.0, 1.0, 0.0, 0.0, 0.0] }"),
     "arm.toml: joints[0].link.inertia: expected non-negative diagonal"),
    ("inertia-five-numbers", model_text(joint0="link = { mass = 1.0, inertia = [1.0, 1.0, 1.0, 0.0, 0.0] }"),
     "arm.toml: joints[0].link.inertia: expected an array of 6 numbers [kg·m²]"),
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
    ("inertia-indefinite", model_text(joint0="link = { mass = 1.0, inertia = [1.0, 1.0, 1.0, 2.0, 0.0, 0.0] }"),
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
    ("nan-in-inertia", model_text(joint0="link = { mass = 1.0, inertia = [1.0, 1.0, nan, 0.0, 0.0, 0.0] }"),
     "arm.toml: joints[0].link.inertia[2]: expected a finite number [kg·m²], got nan"),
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
    path.write_text(model_text(joint0="link = { mass = 1.0, inertia = [1.0, 1.0, 1.0, 2.0, 0.0, 0.0] }"))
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
        joint0="link = { mass = 1.0, inertia = [0.1, 0.1, 0.1, 0.0, 0.0, 0.0] }")
    path = tmp_path / "arm.toml"
    path.write_text(text)
    try:
        model = load_model(path)
    except ModelError:
        return
    out = tmp_path / "gen"
    write_tree(derive_files(model, kinematics_only=True), out)
    import numpy

    for source in ("arm.c", "arm_python.c"):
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
