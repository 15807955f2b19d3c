"""The model file without traps (issue 14): angle units stated, inertia by name, signed gear ratios,
asymmetric Coulomb friction, and a warning for a DH angle that looks like radians."""

from __future__ import annotations

import math
import tomllib
import warnings

import armgen.runtime as rt
import numpy as np
import pytest
from armgen.derive.emit import write_tree
from armgen.derive.model import ModelError, ModelWarning, parse_model
from armgen.derive.pipeline import derive_model

from tests.helpers import REPO

ARM = """
name = "fmt2"
{top}
[[joints]]
type = "revolute"
a = 0.5
alpha = {alpha}
d = 0.1
offset = {offset}
limits = {{ position = [{lo}, {hi}], velocity = {speed} }}
link = {{ mass = 2.0, com = [-0.25, 0.0, 0.0], inertia = {{ ixx = 0.01, iyy = 0.05, izz = 0.05, ixz = 0.002 }} }}
{drive}
[[joints]]
type = "revolute"
a = 0.4
alpha = 0
d = 0
link = {{ mass = 1.0, com = [-0.2, 0.0, 0.0], inertia = {{ ixx = 0.01, iyy = 0.02, izz = 0.02 }} }}

[configurations]
home = [{home}, 0]
"""


def _arm(unit: str = "deg", drive: str = "", alpha: str | None = None) -> str:
    deg = unit == "deg"
    values = {"alpha": "90.0" if deg else repr(math.pi / 2), "offset": "10.0" if deg else repr(math.radians(10)),
              "lo": "-170.0" if deg else repr(math.radians(-170)), "hi": "170.0" if deg else repr(math.radians(170)),
              "speed": "180.0" if deg else repr(math.pi), "home": "30.0" if deg else repr(math.radians(30))}
    if alpha is not None:
        values["alpha"] = alpha
    return ARM.format(top='angle_unit = "rad"' if unit == "rad" else "", drive=drive, **values)


def test_angle_unit_rad_reads_the_same_model_as_degrees():
    deg, rad = parse_model(tomllib.loads(_arm("deg"))), parse_model(tomllib.loads(_arm("rad")))
    for a, b in zip(deg.joints, rad.joints, strict=True):
        assert math.isclose(a.alpha, b.alpha, abs_tol=1e-15) and math.isclose(a.offset, b.offset, abs_tol=1e-15)
        assert np.allclose(a.limits.position, b.limits.position, atol=1e-15)
        assert math.isclose(a.limits.velocity, b.limits.velocity) or a.limits.velocity == b.limits.velocity
    assert np.allclose(deg.configurations[0][1], rad.configurations[0][1], atol=1e-15)
    assert deg.joints[0].link.inertia[0][2] == 0.002  # ixz by name lands at (x, z)


def test_angle_unit_is_one_of_deg_rad():
    with pytest.raises(ModelError, match=r"angle_unit: expected one of 'deg', 'rad'"):
        parse_model(tomllib.loads('angle_unit = "grad"\n' + _arm("deg")))


def test_a_dh_angle_that_looks_like_radians_is_warned_about():
    with pytest.warns(ModelWarning, match=r"joints\[0\]\.alpha: 1\.5708 deg looks like radians \(2π/4 rad = 90 deg\)"):
        parse_model(tomllib.loads(_arm("deg", alpha="1.5708")))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_model(tomllib.loads(_arm("deg")))  # 90 deg: no warning
        parse_model(tomllib.loads(_arm("deg", alpha="1.5")))  # not near a multiple of 45 deg in radians


@pytest.mark.parametrize(("drive", "message"), [
    ("drive = { gear_ratio = 0.0 }", r"gear_ratio: expected a ratio with \|ratio\| >= 0\.001"),
    ("drive = { coulomb = { positive = 1.0, negative = -2.0 } }", r"coulomb\.negative: expected a magnitude >= 0"),
    ("drive = { coulomb = { positive = 1.0 } }", r"coulomb\.negative"),
    ("drive = { coulomb = { positive = 1.0, negative = 2.0, zero = 0.0 } }", r"coulomb\.zero: unknown field"),
])
def test_drive_errors_name_the_field(drive, message):
    with pytest.raises(ModelError, match=message):
        parse_model(tomllib.loads(_arm("deg", drive=drive)))


def test_signed_gear_ratio_and_asymmetric_coulomb_in_the_generated_torques(tmp_path):
    """τ of a joint with coulomb = { positive = 3, negative = 1 } is the frictionless τ plus 3 when moving
    forward, minus 1 when moving back, nothing at rest; a negative gear ratio reflects N² J like a positive one."""
    files = {}
    for tag, drive in (("none", ""), ("asym", "drive = { rotor_inertia = 1e-4, gear_ratio = -80.0, "
                                              "coulomb = { positive = 3.0, negative = 1.0 } }")):
        model = parse_model(tomllib.loads(_arm("deg", drive=drive).replace('"fmt2"', f'"fmt_{tag}"')))
        write_tree(derive_model(model, christoffel=False), tmp_path / tag)
        files[tag] = rt.load(tmp_path / tag, backend="casadi")
    plain, asym = files["none"], files["asym"]
    q, qdd = np.array([0.3, -0.2]), np.array([0.5, -1.0])
    armature = np.array([80.0 ** 2 * 1e-4, 0.0])
    for qd1, friction in ((0.7, 3.0), (-0.7, -1.0), (0.0, 0.0)):
        qd = np.array([qd1, 0.4])
        expected = plain.inverse_dynamics(q, qd, qdd) + armature * qdd + np.array([friction, 0.0])
        np.testing.assert_allclose(asym.inverse_dynamics(q, qd, qdd), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(asym.mass_matrix(q), plain.mass_matrix(q) + np.diag(armature), rtol=0, atol=1e-14)


def test_shipped_models_use_the_named_inertia():
    for path in sorted((REPO / "robots").glob("*.toml")):
        assert "inertia = [" not in path.read_text(), path.name
