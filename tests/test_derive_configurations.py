"""Named configurations ([configurations] in a model file, RobotBuilder.configuration), carried into the manifest
and the runtime Robot; a robot without them gets labelled defaults."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from armgen.derive.model import Limits, ModelError, RobotBuilder, load_model
from armgen.runtime import sim
from armgen.runtime.core.robot import GENERATED, MID_RANGE, ZERO, Robot

ARM = """name = "arm"
[[joints]]
type = "revolute"
a = 0.5
alpha = 0.0
d = 0.0
limits = {{ position = [-90, 90] }}
[[joints]]
type = "prismatic"
a = 0.0
alpha = 0.0
limits = {{ position = [0.0, 0.3] }}

[configurations]
{lines}
"""


def _load(tmp_path: Path, lines: str):
    path = tmp_path / "arm.toml"
    path.write_text(ARM.format(lines=lines), encoding="utf-8")
    return load_model(path)


def test_configurations_are_read_in_file_units_and_kept_in_si(tmp_path: Path) -> None:
    model = _load(tmp_path, "home = [30, 0.1]\nready = [-90, 0.3]")
    assert [name for name, _ in model.configurations] == ["home", "ready"]
    assert model.configurations[0][1] == pytest.approx((math.radians(30), 0.1))
    assert model.to_dict()["configurations"][1] == ["ready", [pytest.approx(-math.pi / 2), 0.3]]


@pytest.mark.parametrize(("lines", "message"), [
    ("home = [120, 0.1]", r"^arm\.toml: configurations\.home\[0\]: expected a position within joint q1's limits "
                          r"\[-90, 90\] \[deg\], got 120$"),
    ("home = [0, 0.5]", r"^arm\.toml: configurations\.home\[1\]: expected a position within joint q2's limits "
                        r"\[0, 0\.3\] \[m\], got 0\.5$"),
    ("home = [0]", r"^arm\.toml: configurations\.home: expected an array of 2 joint positions .*, got \[0\]$"),
    ("home = [0, 0.1, 0]", r"^arm\.toml: configurations\.home: expected an array of 2 joint positions"),
    ("home = [nan, 0.1]", r"^arm\.toml: configurations\.home\[0\]: expected a finite number \[deg\], got nan$"),
    ("home = [0, inf]", r"^arm\.toml: configurations\.home\[1\]: expected a finite number \[m\], got inf$"),
    ('home = ["0", 0.1]', r'^arm\.toml: configurations\.home\[0\]: expected a number \[deg\], got "0"$'),
    ("home = 5", r"^arm\.toml: configurations\.home: expected an array of 2 joint positions .*, got 5$"),
    ('"a b" = [0, 0.1]', r'^arm\.toml: configurations\."a b": expected a name of at most 64 letters'),
])
def test_bad_configurations_are_model_errors_naming_them(tmp_path: Path, lines: str, message: str) -> None:
    with pytest.raises(ModelError, match=message) as info:
        _load(tmp_path, lines)
    assert info.value.field.startswith("configurations.")


def test_builder_configurations_are_validated_in_si() -> None:
    builder = (RobotBuilder("arm").revolute(a=0.5, alpha=0.0, d=0.0, limits=Limits(position=(-1.0, 1.0)))
               .configuration("home", [0.5]))
    assert builder.build().configurations == (("home", (0.5,)),)
    with pytest.raises(ModelError, match=r"^arm: configurations\.far\[0\]: expected a position within joint q1's "
                                         r"limits \[-1, 1\] \[rad\], got 2$"):
        builder.configuration("far", [2.0]).build()
    for q, message in (([0.1, 0.2], r"configurations\.two: expected 1 joint positions"),
                       ([math.nan], r"configurations\.two\[0\]: expected a finite number \[rad\], got nan")):
        b = RobotBuilder("arm").revolute(a=0.5, alpha=0.0, d=0.0).configuration("two", q)
        with pytest.raises(ModelError, match=message):
            b.build()
    b = RobotBuilder("arm").revolute(a=0.5, alpha=0.0, d=0.0).configuration("x", [0.0]).configuration("x", [0.1])
    with pytest.raises(ModelError, match=r"configurations\.x: duplicate configuration name"):
        b.build()


def _robot(model) -> Robot:
    """The runtime Robot of a model's manifest data (no compiled calls: enough for its configurations)."""
    manifest = {"robot": model.name, "dof": model.dof, "functions": [], "model": model.to_dict()}
    return Robot(Path("."), json.loads(json.dumps(manifest)), {}, "c")


def test_the_runtime_exposes_them_read_only(tmp_path: Path) -> None:
    robot = _robot(_load(tmp_path, "home = [30, 0.1]\nready = [-90, 0.3]"))
    assert list(robot.configurations) == ["home", "ready"]
    assert robot.configurations["home"] == pytest.approx([math.radians(30), 0.1])
    with pytest.raises(ValueError, match="read-only"):
        robot.configurations["home"][0] = 1.0
    assert robot.home()[0] == "home" and list(robot.poses()) == ["home", "ready"]
    assert sim.default_home(robot) == pytest.approx([math.radians(30), 0.1])


def test_a_robot_without_them_gets_labelled_defaults() -> None:
    robot = _robot(RobotBuilder("arm").revolute(a=0.5, alpha=0.0, d=0.0, limits=Limits(position=(-1.0, 2.0)))
                   .prismatic(a=0.0, alpha=0.0, limits=Limits(position=(0.1, 0.3))).build())
    assert robot.configurations == {}
    label, q = robot.home()
    assert label == MID_RANGE == "mid-range of the limits (default)" and q == pytest.approx([0.5, 0.2])
    assert list(robot.poses()) == [MID_RANGE]  # q = 0 is outside the prismatic joint's limits: no zero pose
    free = _robot(RobotBuilder("arm").revolute(a=0.5, alpha=0.0, d=0.0).build())
    assert list(free.poses()) == [ZERO, MID_RANGE] and ZERO == "zero (default)"
    assert free.poses()[ZERO] == pytest.approx([0.0])


@pytest.mark.parametrize(("robot", "names"), [("welding7", ["zero", "home", "reach-left", "folded"]),
                                              ("puma560", ["qz", "qr", "qs"]), ("scara4", ["home", "ready"])])
def test_shipped_robots_carry_them_in_the_manifest(robot: str, names: list[str]) -> None:
    manifest = json.loads((GENERATED / robot / "manifest.json").read_text())
    assert [name for name, _ in manifest["model"]["configurations"]] == names
    r = Robot(GENERATED / robot, manifest, {}, "c")
    for q in r.configurations.values():
        assert np.all(r.lower <= q) and np.all(q <= r.upper)
    if robot == "puma560":  # the Robotics Toolbox's qr
        assert r.configurations["qr"] == pytest.approx(np.radians([0, 90, -90, 0, 0, 0]))
    if robot == "welding7":  # the start pose every simulation used before
        assert sim.default_home(r) == pytest.approx(np.radians([0, -30, 60, -30, 45, 30, 0]))
