"""Motor sizing (armgen.runtime.motors): the numbers against inverse dynamics, the choice, the catalogue checks.

The test trajectory is a quintic between two welding7 poses over 2 s at 1 kHz,
q6 kept away from ±90° (where welding7's D(q) is singular: links 5 and 6 are
massless).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Any

import armgen.runtime as rt
import numpy as np
import pytest
from armgen.runtime import motors, sim

Q_A = np.radians([0.0, -30.0, 60.0, -30.0, 0.0, 0.0, 0.0])
Q_B = np.radians([90.0, -60.0, 90.0, -20.0, 45.0, 30.0, 90.0])
RPM = 2 * math.pi / 60


def quintic(qa: np.ndarray, qb: np.ndarray, duration: float = 2.0, rate: float = 1000.0
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest quintic qa → qb: (t, q, qd, qdd), t from 0 to ``duration`` inclusive."""
    t = np.arange(round(duration * rate) + 1) / rate
    s = t / duration
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    pd = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    pdd = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    d = qb - qa
    return t, qa + p[:, None] * d, pd[:, None] * d, pdd[:, None] * d


@pytest.fixture(scope="module")
def robot() -> rt.Robot:
    return rt.load("welding7")


@pytest.fixture(scope="module")
def trajectory() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return quintic(Q_A, Q_B)


@pytest.fixture(scope="module")
def catalogue() -> motors.Catalogue:
    return motors.example_catalogue()


def _rms(y: np.ndarray, t: np.ndarray) -> float:
    """√(∫ y² dt / T), trapezoidal, written out independently of the module."""
    return math.sqrt(float(np.trapezoid(y**2, t)) / (t[-1] - t[0]))


# ---------------------------------------------------------------------------
# The shipped catalogue


def test_shipped_catalogue_loads_and_says_example(catalogue: motors.Catalogue) -> None:
    assert len(catalogue) >= 8
    assert all("EXAMPLE" in name for name in catalogue.names)
    assert "EXAMPLE" in catalogue.description and "not real products" in catalogue.description
    header = motors.EXAMPLE_CATALOGUE.read_text(encoding="utf-8").splitlines()[0]
    assert header.startswith("#") and "EXAMPLE" in header and "NOT REAL PRODUCTS" in header
    rated = [m.rated_torque for m in catalogue]
    assert min(rated) < 0.5 and max(rated) > 10.0, "spans small wrist servos to large shoulder drives"
    for m in catalogue:
        assert m.peak_torque >= m.rated_torque > 0 and m.rotor_inertia > 0 and m.gear_ratios
        assert list(m.gear_ratios) == sorted(m.gear_ratios)
        assert 0 < m.gearbox_efficiency <= 1
    s100 = catalogue["EXAMPLE-S100"]
    assert s100.max_speed == pytest.approx(6000 * RPM) and s100.max_speed_rpm == pytest.approx(6000)
    with pytest.raises(KeyError, match="no motor named 'NOPE'"):
        catalogue["NOPE"]


# ---------------------------------------------------------------------------
# The numbers equal inverse dynamics along the trajectory


def test_sizing_equals_inverse_dynamics_and_the_formula(robot: rt.Robot, trajectory: Any,
                                                        catalogue: motors.Catalogue) -> None:
    t, q, qd, qdd = trajectory
    result = motors.size(robot, trajectory, catalogue)
    tau = robot.inverse_dynamics(q, qd, qdd)  # welding7 has no drive data: rigid body only
    np.testing.assert_allclose(result.tau_load, tau, rtol=0, atol=1e-12)
    assert result.differentiated == () and result.duration == pytest.approx(2.0)
    assert len(result.joints) == 7
    pairs = sorted(((m, r) for m in catalogue for r in m.gear_ratios), key=lambda p: (p[0].rated_torque, p[1]))
    for i, j in enumerate(result.joints):
        assert j.name == f"q{i + 1}"
        assert j.peak_torque == pytest.approx(np.max(np.abs(tau[:, i])), rel=1e-12)
        assert j.rms_torque == pytest.approx(_rms(tau[:, i], t), rel=1e-12)
        assert j.peak_speed == pytest.approx(np.max(np.abs(qd[:, i])), rel=1e-12)
        assert j.peak_power == pytest.approx(np.max(np.abs(tau[:, i] * qd[:, i])), rel=1e-12)
        assert len(j.candidates) == len(pairs)
        for c, (m, n) in zip(j.candidates, pairs, strict=True):
            assert (c.motor.name, c.ratio) == (m.name, n)
            tau_m = tau[:, i] / (n * m.gearbox_efficiency) + m.rotor_inertia * n * qdd[:, i]
            omega = n * qd[:, i]
            assert c.peak_torque == pytest.approx(np.max(np.abs(tau_m)), rel=1e-12)
            assert c.rms_torque == pytest.approx(_rms(tau_m, t), rel=1e-12)
            assert c.peak_speed == pytest.approx(n * np.max(np.abs(qd[:, i])), rel=1e-12)
            assert c.peak_power == pytest.approx(np.max(np.abs(tau_m * omega)), rel=1e-12)
            assert c.rms_margin == pytest.approx(100 * (1 - c.rms_torque / m.rated_torque), abs=1e-9)
            assert c.peak_margin == pytest.approx(100 * (1 - c.peak_torque / m.peak_torque), abs=1e-9)
            assert c.speed_margin == pytest.approx(100 * (1 - c.peak_speed / m.max_speed), abs=1e-9)
            # The default design margin (10 %) on each of the three, by hand.
            assert c.required_margin == motors.DEFAULT_MARGIN == 10.0
            passes = (c.rms_torque <= 0.9 * m.rated_torque and c.peak_torque <= 0.9 * m.peak_torque
                      and c.peak_speed <= 0.9 * m.max_speed)
            assert c.passes == passes
        # The choice: the passing pair with the smallest rated torque, then the smallest ratio (brute force).
        fits = [c for c in j.candidates if c.passes]
        assert fits, f"{j.name}: the example catalogue should fit this gentle move"
        best = min(fits, key=lambda c: (c.motor.rated_torque, c.ratio))
        assert j.chosen is best and j.closest is best and j.ok
    assert result.ok and result.failed == []


def test_at_rest_the_load_is_the_gravity_vector(robot: rt.Robot, catalogue: motors.Catalogue) -> None:
    """A held pose: τ_load = g(q) from another generated function; peak = RMS = |g|; no speed, no power."""
    t = np.linspace(0.0, 1.0, 11)
    q = np.tile(Q_A, (t.size, 1))
    result = motors.size(robot, (t, q), catalogue)
    g = robot.gravity_vector(Q_A)
    np.testing.assert_allclose(result.tau_load, np.tile(g, (t.size, 1)), rtol=0, atol=1e-10)
    for i, j in enumerate(result.joints):
        assert j.peak_torque == pytest.approx(abs(g[i]), abs=1e-10)
        assert j.rms_torque == pytest.approx(abs(g[i]), abs=1e-10)
        assert j.peak_speed < 1e-9 and j.peak_power < 1e-6  # differentiated: rounding only
        for c in j.candidates:
            assert c.peak_torque == pytest.approx(abs(g[i]) / (c.ratio * c.motor.gearbox_efficiency), abs=1e-10)


def test_differentiated_accelerations_match_the_analytic_ones(robot: rt.Robot, trajectory: Any,
                                                              catalogue: motors.Catalogue) -> None:
    t, q, qd, qdd = trajectory
    given = motors.size(robot, trajectory, catalogue)
    from_q = motors.size(robot, (t, q), catalogue)
    assert from_q.differentiated == ("qd", "qdd")
    traj = motors.Trajectory.from_arrays(t, q)
    np.testing.assert_allclose(traj.qd, qd, rtol=0, atol=1e-5)    # O(dt²) on a quintic
    np.testing.assert_allclose(traj.qdd, qdd, rtol=0, atol=2e-2)
    for a, b in zip(given.joints, from_q.joints, strict=True):
        assert b.rms_torque == pytest.approx(a.rms_torque, rel=1e-4)
        assert b.peak_torque == pytest.approx(a.peak_torque, rel=1e-2, abs=1e-4)
        assert b.peak_speed == pytest.approx(a.peak_speed, rel=1e-5)
        assert (b.chosen.label if b.chosen else None) == (a.chosen.label if a.chosen else None)


def test_uneven_sampling_is_weighted_by_time(robot: rt.Robot, trajectory: Any, catalogue: motors.Catalogue) -> None:
    """RMS is over task time, not over samples: dense samples in the first half must not bias it."""
    t, q, qd, qdd = trajectory
    keep = np.r_[np.arange(0, 1000), np.arange(1000, t.size, 10)]  # 1 kHz, then 100 Hz
    uniform = motors.size(robot, trajectory, catalogue)
    uneven = motors.size(robot, (t[keep], q[keep], qd[keep], qdd[keep]), catalogue)
    biased = 0
    for a, b in zip(uniform.joints, uneven.joints, strict=True):
        assert b.rms_torque == pytest.approx(a.rms_torque, rel=1e-3)
        assert b.rms_torque == pytest.approx(_rms(uneven.tau_load[:, a.index], t[keep]), rel=1e-12)
        per_sample = math.sqrt(np.mean(uneven.tau_load[:, a.index] ** 2))
        biased += abs(per_sample / a.rms_torque - 1) > 0.03
    assert biased >= 4, "the per-sample RMS of this sampling is off by several % on most joints"


def test_model_drive_armature_is_replaced_and_friction_kept(robot: rt.Robot, trajectory: Any,
                                                            catalogue: motors.Catalogue) -> None:
    """A model with drive data: its N² J q̈ comes out of τ_load (the candidate replaces it), friction stays."""
    _, _, qd, _ = trajectory
    drive = {"rotor_inertia": 1.2e-4, "gear_ratio": 100.0, "viscous": 0.5, "coulomb": 1.5}
    armature = drive["gear_ratio"] ** 2 * drive["rotor_inertia"]

    class WithDrives:  # the generated robot with the same drive on every joint, as the Pinocchio test checks
        name, dof, joints, joint_names = robot.name, robot.dof, robot.joints, robot.joint_names

        def __init__(self) -> None:
            self.manifest = {"model": {"joints": [{**j, "drive": drive} for j in robot.manifest["model"]["joints"]]}}

        @staticmethod
        def inverse_dynamics(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
            return (robot.inverse_dynamics(q, qd, qdd) + armature * qdd + drive["viscous"] * qd
                    + drive["coulomb"] * np.sign(qd))

    rigid = motors.size(robot, trajectory, catalogue)
    driven = motors.size(WithDrives(), trajectory, catalogue)  # type: ignore[arg-type]
    np.testing.assert_allclose(motors.model_armature(WithDrives()), armature)  # type: ignore[arg-type]
    friction = drive["viscous"] * qd + drive["coulomb"] * np.sign(qd)
    np.testing.assert_allclose(driven.tau_load, rigid.tau_load + friction, rtol=0, atol=1e-9)
    assert "rotor armature" in driven.to_markdown() and "rotor armature" not in rigid.to_markdown()


# ---------------------------------------------------------------------------
# Failure and the ratio trade-off


def test_a_trajectory_beyond_every_motor_fails_clearly(robot: rt.Robot, catalogue: motors.Catalogue) -> None:
    """q1 swings the stretched-out arm through 170° in 0.2 s: no motor of the catalogue has the torque and speed."""
    qa = np.radians([-85.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    qb = np.radians([85.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    result = motors.size(robot, quintic(qa, qb, duration=0.2), catalogue)
    q1 = result.joint("q1")
    assert not q1.ok and q1.chosen is None and not result.ok and "q1" in result.failed
    assert not any(c.passes for c in q1.candidates)
    assert q1.closest is max(q1.candidates, key=lambda c: c.worst_margin)
    assert q1.closest.failures and all("margin -" in f for f in q1.closest.failures)
    table = result.to_markdown()
    row = next(line for line in table.splitlines() if line.startswith("| q1 |"))
    assert "FAIL" in row and "none fits" in row and q1.closest.label in row
    assert "**q1: no motor in example_servos.toml fits.**" in table
    assert "exceeds the model's velocity limit" in table  # 2.7 × welding7's 180°/s
    assert result.joint("q7").ok  # the others are judged on their own
    data = json.loads(result.to_json())
    assert data["ok"] is False and data["failed"] == ["q1"]
    assert data["joints"][0]["chosen"] is None and data["joints"][0]["closest"]["failures"]


def _one_motor(ratios: list[float]) -> motors.Catalogue:
    return motors.parse_catalogue({"motors": [{
        "name": "EXAMPLE-T", "rated_torque": 2.0, "peak_torque": 6.0, "max_speed": 3000.0,
        "rotor_inertia": 1e-4, "gear_ratios": ratios, "gearbox_efficiency": 0.9}]}, "one.toml")


def test_ratio_choice_follows_the_speed_torque_trade_off(robot: rt.Robot) -> None:
    """One motor, many ratios: a fast light joint gets a low ratio, a slow heavy one a high ratio."""
    catalogue = _one_motor([5, 10, 20, 50, 100, 200])
    home = np.radians([0.0, 0.0, 0.0, 0.0, 0.0, 20.0, 0.0])  # arm stretched out: q2 holds the most
    fast_light = motors.size(robot, quintic(home, home + np.r_[0, 0, 0, 0, 0, 0, 2 * np.pi], 1.0), catalogue,
                             joints=["q7"]).joint("q7")
    slow_heavy = motors.size(robot, quintic(home, home + np.radians([0, -10, 0, 0, 0, 0, 0]), 4.0), catalogue,
                             joints=["q2"]).joint("q2")
    assert fast_light.chosen is not None and fast_light.chosen.ratio == 5
    assert slow_heavy.chosen is not None and slow_heavy.chosen.ratio == 200
    for c in fast_light.candidates:  # higher ratios run the motor too fast
        if c.ratio >= 50:
            assert not c.passes and any(f.startswith("speed") for f in c.failures)
    for c in slow_heavy.candidates:  # lower ratios leave it short of torque
        if c.ratio < 200:
            assert not c.passes and any(f.startswith("RMS torque") for f in c.failures)
    # And in between, both bind: with only the middle ratios a joint that is neither picks the middle.
    assert motors.size(robot, quintic(home, home + np.r_[0, 0, 0, 0, 0, 0, 2 * np.pi], 1.0),
                       _one_motor([20, 50]), joints=[6]).joint(6).chosen.ratio == 20


def test_design_margin(robot: rt.Robot, trajectory: Any, catalogue: motors.Catalogue) -> None:
    plain = motors.size(robot, trajectory, catalogue, min_margin=0.0)
    safe = motors.size(robot, trajectory, catalogue, min_margin=20.0)
    for a, b in zip(plain.joints, safe.joints, strict=True):
        assert b.chosen is not None and b.chosen.worst_margin >= 20.0
        assert (b.chosen.motor.rated_torque, b.chosen.ratio) >= (a.chosen.motor.rated_torque, a.chosen.ratio)
    q2_plain = plain.joint("q2").chosen
    assert q2_plain.worst_margin < 20  # so the margin changes the pick
    bumped = next(c for c in safe.joint("q2").candidates if c.label == q2_plain.label)
    assert not bumped.passes and "within rated" in bumped.failures[0]
    assert "each margin ≥ 20 %" in safe.to_markdown()
    with pytest.raises(ValueError, match=r"min_margin must be a percentage in \[0, 100\), got 100"):
        motors.size(robot, trajectory, catalogue, min_margin=100)


# ---------------------------------------------------------------------------
# Inputs: simulation results, arrays, joints


def test_sizing_a_simulation_run(robot: rt.Robot, trajectory: Any, catalogue: motors.Catalogue) -> None:
    t, q, qd, qdd = trajectory
    config = sim.ControlConfig(controller="computed-torque", control_rate=1000.0, kalman="ideal",
                               encoder_std=0.0, bandwidth=10.0)
    run = sim.simulate(robot, config, q, qd, qdd)
    from_run = motors.size(robot, run, catalogue)
    assert from_run.trajectory_source == "simulation state" and from_run.differentiated == ("qdd",)
    reference = motors.size(robot, motors.Trajectory.from_sim(run, "reference"), catalogue)
    np.testing.assert_array_equal(reference.tau_load, motors.size(robot, trajectory, catalogue).tau_load)
    for a, b in zip(reference.joints, from_run.joints, strict=True):
        if a.name in ("q1", "q2", "q3", "q4"):  # the heavy joints: tracking is tight, the loads agree
            assert b.rms_torque == pytest.approx(a.rms_torque, rel=0.02)
            assert b.peak_speed == pytest.approx(a.peak_speed, rel=0.02)
    failed = dataclasses.replace(run, status="diverged", failed_at=0.5, failed_joint=1)
    with pytest.raises(ValueError, match=r"simulation diverged at t = 0.5 s \(joint 2\)"):
        motors.size(robot, failed, catalogue)
    assert motors.Trajectory.from_sim(failed, allow_failed=True).t.size == t.size


def test_bad_trajectories_and_joints(robot: rt.Robot, trajectory: Any, catalogue: motors.Catalogue) -> None:
    t, q, qd, qdd = trajectory
    with pytest.raises(ValueError, match="the trajectory has 6 joints, welding7 has 7"):
        motors.size(robot, (t, q[:, :6]), catalogue)
    with pytest.raises(ValueError, match=r"t must increase strictly, but t\[2\] = 0.001 s <= t\[1\] = 0.001 s"):
        motors.size(robot, (np.r_[t[:2], t[1:]], np.r_[q[:2], q[1:]]), catalogue)
    with pytest.raises(ValueError, match=r"qd has shape \(2001, 6\), expected \(2001, 7\) like q"):
        motors.size(robot, (t, q, qd[:, :6]), catalogue)
    with pytest.raises(ValueError, match="qdd has non-finite values"):
        motors.size(robot, (t, q, qd, np.where(t[:, None] > 1, np.nan, qdd)), catalogue)
    with pytest.raises(ValueError, match=r"t has shape \(2,\), expected \(K,\) with K >= 3"):
        motors.size(robot, (t[:2], q[:2]), catalogue)
    with pytest.raises(ValueError, match="no joint 'elbow' in welding7"):
        motors.size(robot, trajectory, catalogue, joints=["elbow"])
    with pytest.raises(ValueError, match=r"joint 7: expected a name or a 0-based index 0..6"):
        motors.size(robot, trajectory, catalogue, joints=[7])
    with pytest.raises(TypeError, match="trajectory must be a Trajectory"):
        motors.size(robot, {"t": t}, catalogue)  # type: ignore[arg-type]
    some = motors.size(robot, trajectory, motors.EXAMPLE_CATALOGUE, joints=["q2", 6])
    assert [j.name for j in some.joints] == ["q2", "q7"] and some.catalogue == "example_servos.toml"


def test_markdown_and_json(robot: rt.Robot, trajectory: Any, catalogue: motors.Catalogue) -> None:
    result = motors.size(robot, trajectory, catalogue)
    table = result.to_markdown()
    rows = [line for line in table.splitlines() if re.match(r"\| q\d \|", line)]
    assert len(rows) == 7 and all(row.rstrip().endswith("| PASS |") for row in rows)
    header = next(line for line in table.splitlines() if line.startswith("| joint |"))
    for column in ("peak τ [N·m]", "RMS τ [N·m]", "peak q̇ [rad/s]", "peak P [W]", "motor × ratio", "margin"):
        assert column in header
    q2 = result.joint("q2")
    assert f"| q2 | {q2.peak_torque:.4g} | {q2.rms_torque:.4g} |" in table and q2.chosen.label in table
    data = json.loads(result.to_json())
    assert data["robot"] == "welding7" and data["ok"] is True and len(data["joints"]) == 7
    j2 = data["joints"][1]
    assert j2["joint"] == "q2" and j2["peak_torque"] == q2.peak_torque
    assert j2["chosen"]["motor"] == q2.chosen.motor.name and j2["chosen"]["ratio"] == q2.chosen.ratio
    assert j2["chosen"]["rms_margin_pct"] == q2.chosen.rms_margin
    assert len(j2["candidates"]) == sum(len(m.gear_ratios) for m in catalogue)
    assert "candidates" not in json.loads(result.to_json(candidates=False))["joints"][1]


# ---------------------------------------------------------------------------
# Bad catalogue files

GOOD = """
[[motors]]
name = "EXAMPLE-A"
rated_torque = 1.0
peak_torque = 3.0
max_speed = 6000
rotor_inertia = 2e-5
gear_ratios = [50, 100]
"""


def _motor(**changes: str | None) -> str:
    """One [[motors]] table like GOOD's, with fields replaced (value: TOML text) or removed (None)."""
    fields = {"name": '"EXAMPLE-A"', "rated_torque": "2.0", "peak_torque": "6.0", "max_speed": "6000",
              "rotor_inertia": "2e-5", "gear_ratios": "[50, 100]"}
    fields.update(changes)
    return "[[motors]]\n" + "".join(f"{k} = {v}\n" for k, v in fields.items() if v is not None)


BAD_CATALOGUES = [
    # (id, file text, the whole message after "catalogue.toml: ", or a regex with re: prefix)
    ("peak-as-string", GOOD + GOOD.replace("-A", "-B") + _motor(name='"EXAMPLE-C"', peak_torque='"12Nm"'),
     'motors[2].peak_torque: expected a number [N·m], got "12Nm"'),
    ("peak-below-rated", _motor(peak_torque="1.5"),
     "motors[0].peak_torque: expected a peak torque >= rated_torque (2 N·m), got 1.5"),
    ("empty-ratios", _motor(gear_ratios="[]"),
     "motors[0].gear_ratios: expected a non-empty array of positive gear ratios, got []"),
    ("zero-rated", _motor(rated_torque="0"), "motors[0].rated_torque: expected a positive number [N·m], got 0"),
    ("negative-inertia", _motor(rotor_inertia="-1e-5"),
     "motors[0].rotor_inertia: expected a positive number [kg·m²], got -1e-05"),
    ("missing-speed", _motor(max_speed=None), "motors[0].max_speed: missing; expected a positive number [rpm]"),
    ("negative-speed", _motor(max_speed="-3000"),
     "motors[0].max_speed: expected a positive number [rpm], got -3000"),
    ("duplicate-name", GOOD + GOOD, 'motors[1].name: expected a unique name, got "EXAMPLE-A" (also motors[0].name)'),
    ("typo-field", _motor(peak_troque="6.0"),
     "re:motors\\[0\\]\\.peak_troque: unknown field; expected one of gear_ratios, gearbox_efficiency, mass, "
     "max_speed, name, notes, peak_torque, rated_torque, rotor_inertia$"),
    ("zero-ratio", _motor(gear_ratios="[50, 0]"), "motors[0].gear_ratios[1]: expected a positive gear ratio, got 0"),
    ("repeated-ratio", _motor(gear_ratios="[50, 100, 50]"),
     "motors[0].gear_ratios[2]: duplicate gear ratio 50 (also gear_ratios[0])"),
    ("ratio-as-string", _motor(gear_ratios='["100:1"]'),
     'motors[0].gear_ratios[0]: expected a number [motor turns per joint turn], got "100:1"'),
    ("ratios-not-array", _motor(gear_ratios="100"),
     "motors[0].gear_ratios: expected an array of positive gear ratios, got 100"),
    ("efficiency-above-one", _motor(gearbox_efficiency="1.2"),
     "motors[0].gearbox_efficiency: expected an efficiency in (0, 1], got 1.2"),
    ("efficiency-percent-string", _motor(gearbox_efficiency='"80%"'),
     'motors[0].gearbox_efficiency: expected a number [1, in (0, 1]], got "80%"'),
    ("bool-torque", _motor(rated_torque="true"), "motors[0].rated_torque: expected a number [N·m], got true"),
    ("nan-torque", _motor(rated_torque="nan"), "motors[0].rated_torque: expected a finite number [N·m], got nan"),
    ("zero-mass", _motor(mass="0"), "motors[0].mass: expected a positive number [kg], got 0"),
    ("empty-name", _motor(name='"  "'), 'motors[0].name: expected a non-empty name, got "  "'),
    ("no-name", _motor(name=None), "motors[0].name: missing; expected a string"),
    ("name-not-string", _motor(name="42"), "motors[0].name: expected a string, got 42"),
    ("no-motors", 'description = "nothing here"\n', "motors: missing; expected at least one [[motors]] table"),
    ("motors-empty", "motors = []\n", "motors: expected at least one [[motors]] table, got none"),
    ("motors-not-tables", 'motors = ["EXAMPLE-A"]\n',
     'motors: expected an array of tables ([[motors]]), got ["EXAMPLE-A"]'),
    ("unknown-top-level", 'vendor = "x"\n' + GOOD, "vendor: unknown field; expected one of description, motors"),
    ("not-toml", "[[motors]]\nname = \n", "re:^not valid TOML: "),
    ("python-not-toml", "__import__('os').system('echo pwned')\n", "re:^not valid TOML: "),
]


@pytest.mark.parametrize(("text", "message"), [c[1:] for c in BAD_CATALOGUES], ids=[c[0] for c in BAD_CATALOGUES])
def test_bad_catalogue_files_give_clear_errors(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "catalogue.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(motors.CatalogueError) as info:
        motors.load_catalogue(path)
    got = str(info.value)
    assert got.startswith("catalogue.toml: ")
    rest = got[len("catalogue.toml: "):]
    if message.startswith("re:"):
        assert re.search(message[3:], rest), got
    else:
        assert rest == message
    assert isinstance(info.value, ValueError)


def test_unreadable_catalogue_files(tmp_path: Path) -> None:
    with pytest.raises(motors.CatalogueError, match=r"nope\.toml: no such catalogue file"):
        motors.load_catalogue(tmp_path / "nope.toml")
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes(GOOD.replace("EXAMPLE-A", "EXAMPLE-\xe9").encode("latin-1"))
    with pytest.raises(motors.CatalogueError, match=r"^latin1\.toml: not UTF-8 text \(invalid"):
        motors.load_catalogue(latin1)
    with pytest.raises(motors.CatalogueError, match="is a folder"):
        motors.load_catalogue(tmp_path)
    good = tmp_path / "good.toml"
    good.write_text(GOOD, encoding="utf-8")
    loaded = motors.load_catalogue(good)
    assert loaded.names == ["EXAMPLE-A"] and loaded["EXAMPLE-A"].gearbox_efficiency == 1.0
    assert loaded["EXAMPLE-A"].mass is None


# ---------------------------------------------------------------------------
# Issue 12: every catalogue number finite and in a sane range; reader failures are CatalogueErrors

RANGE_CATALOGUES = [
    # 5e-324 rpm was 0 rad/s after the unit conversion: ZeroDivisionError in the margins
    ("speed-subnormal", _motor(max_speed="5e-324"),
     "motors[0].max_speed: expected a number in [0.001, 1e+06] [rpm], got 4.94066e-324"),
    ("torque-huge", _motor(rated_torque="1e300", peak_torque="1e301"),
     "motors[0].rated_torque: expected a number in [1e-06, 1e+06] [N·m], got 1e+300"),
    ("inertia-tiny", _motor(rotor_inertia="1e-300"),
     "motors[0].rotor_inertia: expected a number in [1e-12, 1000] [kg·m²], got 1e-300"),
    ("ratio-subnormal", _motor(gear_ratios="[5e-324]"),
     "motors[0].gear_ratios[0]: expected a number in [0.001, 1e+06] [motor turns per joint turn], got 4.94066e-324"),
    ("efficiency-tiny", _motor(gearbox_efficiency="1e-300"),
     "motors[0].gearbox_efficiency: expected an efficiency of at least 0.01, got 1e-300"),
    ("mass-huge", _motor(mass="1e30"), "motors[0].mass: expected a number in [1e-06, 100000] [kg], got 1e+30"),
    ("speed-400-digits", _motor(max_speed="9" * 400), "re:^motors\\[0\\]\\.max_speed: expected a finite number "
                                                        "\\[rpm\\], got an integer of 400 digits"),
    ("empty-key", _motor(**{'""': "1"}), 're:^motors\\[0\\]\\."": unknown field'),
    ("deep-nesting", "a = " + "[" * 2000 + "]" * 2000 + "\n", "not valid TOML: arrays or tables nested too deeply"),
    ("integer-5000-digits", "a = " + "9" * 5000 + "\n", "not valid TOML: an integer literal of more than 4300 digits"),
]


@pytest.mark.parametrize(("text", "message"), [c[1:] for c in RANGE_CATALOGUES], ids=[c[0] for c in RANGE_CATALOGUES])
def test_catalogue_numbers_in_range(tmp_path: Path, text: str, message: str) -> None:
    test_bad_catalogue_files_give_clear_errors(tmp_path, text, message)


def test_catalogue_at_the_range_bounds_sizes_to_finite_margins(tmp_path: Path) -> None:
    path = tmp_path / "edge.toml"
    path.write_text(_motor(max_speed="1e-3", rated_torque="1e-6", peak_torque="1e6", rotor_inertia="1e-12",
                           gear_ratios="[1e-3, 1e6]", gearbox_efficiency="0.01"), encoding="utf-8")
    motor = motors.load_catalogue(path).motors[0]
    t = np.linspace(0.0, 1.0, 5)
    for ratio in motor.gear_ratios:
        c = motors.evaluate(motor, ratio, t, np.full(5, 3.0), np.full(5, 2.0), np.full(5, 1.0))
        assert all(math.isfinite(v) for v in (c.rms_margin, c.peak_margin, c.speed_margin))


# ---------------------------------------------------------------------------
# Sizing against commanded torques, several runs side by side, the required margin


def _single_motor(rated: float, peak: float, rpm: float = 3000.0, inertia: float = 1e-4, ratio: float = 100.0,
               eta: float = 0.9) -> motors.Catalogue:
    return motors.parse_catalogue({"motors": [{"name": "TEST-1", "rated_torque": rated, "peak_torque": peak,
                                               "max_speed": rpm, "rotor_inertia": inertia, "gear_ratios": [ratio],
                                               "gearbox_efficiency": eta}]}, "test.toml")


def _hand(t: np.ndarray, tau: np.ndarray, qd: np.ndarray, qdd: np.ndarray, rated: float, peak: float,
          rpm: float, inertia: float = 1e-4, ratio: float = 100.0, eta: float = 0.9) -> tuple[float, float, float]:
    """RMS / peak / speed margins [%] by the module docstring's formulas, brute force."""
    tau_m = tau / (ratio * eta) + inertia * ratio * qdd
    rms = math.sqrt(sum(0.5 * (tau_m[k] ** 2 + tau_m[k + 1] ** 2) * (t[k + 1] - t[k]) for k in range(len(t) - 1))
                    / (t[-1] - t[0]))
    speed = ratio * float(np.max(np.abs(qd)))
    return (100 * (rated - rms) / rated, 100 * (peak - float(np.max(np.abs(tau_m)))) / peak,
            100 * (rpm * motors.RPM - speed) / (rpm * motors.RPM))


def test_commanded_torque_margins_against_a_hand_computation(robot: rt.Robot, trajectory: Any) -> None:
    t, q, qd, qdd = trajectory
    planned_tau = robot.inverse_dynamics(q, qd, qdd)
    rng = np.random.default_rng(3)
    commanded = planned_tau + rng.normal(0.0, 20.0, planned_tau.shape)  # a chattering controller
    runs = {"planned": trajectory, "executed": motors.Trajectory.from_arrays(t, q, qd, qdd, tau=commanded,
                                                                              source="commanded torque")}
    cat = _single_motor(rated=3.0, peak=9.0)
    result = motors.compare(robot, runs, cat)
    assert result.min_margin == 10.0
    np.testing.assert_array_equal(result.cases["executed"].tau_load, commanded)  # no inverse dynamics
    for j in result.joints:
        i = j.index
        for name, tau in (("planned", planned_tau[:, i]), ("executed", commanded[:, i])):
            c = j.closest[name]
            rms, pk, sp = _hand(t, tau, qd[:, i], qdd[:, i], 3.0, 9.0, 3000.0)
            assert (c.rms_margin, c.peak_margin, c.speed_margin) == pytest.approx((rms, pk, sp), abs=1e-9)
        ok = min(min(c.rms_margin, c.peak_margin, c.speed_margin) for c in j.closest.values()) >= 10.0
        assert j.ok == ok


def test_a_joint_below_the_margin_fails_and_says_by_how_much(robot: rt.Robot, trajectory: Any) -> None:
    t, q, qd, qdd = trajectory
    tau = robot.inverse_dynamics(q, qd, qdd)
    # Rated torque such that q2's commanded RMS (the planned one × 1.2) leaves exactly 6 % (< 10 %).
    commanded = 1.2 * tau
    i = 1
    inertia, ratio, eta = 1e-4, 100.0, 0.9
    tau_m = commanded[:, i] / (ratio * eta) + inertia * ratio * qdd[:, i]
    rms = _rms(tau_m, t)
    rated = rms / 0.94
    cat = _single_motor(rated=rated, peak=100 * rated)
    runs = {"planned": trajectory, "executed 5000 Hz": motors.Trajectory.from_arrays(t, q, qd, qdd, tau=commanded)}
    result = motors.compare(robot, runs, cat, joints=["q2"])
    j = result.joint("q2")
    assert not j.ok and not result.ok and result.failed == ["q2"]
    assert j.closest["executed 5000 Hz"].rms_margin == pytest.approx(6.0, abs=1e-9)
    assert j.closest["planned"].rms_margin > 10.0  # planned alone would have passed
    assert result.cases["planned"].ok and not result.cases["executed 5000 Hz"].ok
    line = result.failure_lines()[0]
    assert line.startswith("q2: no catalogue motor keeps 10 % in every run; closest TEST-1 × 100")
    assert "RMS torque margin 6.0 % < 10 % required in executed 5000 Hz (short by 4.0 points)" in line
    assert result.status().startswith("FAIL: q2")
    md = result.to_markdown()
    assert "| q2 | none fits (closest TEST-1 × 100) |" in md and "short by 4.0 points" in md
    data = json.loads(result.to_json())
    assert data["failed"] == ["q2"] and data["min_margin_pct"] == 10.0
    # A smaller required margin passes the same motor.
    assert motors.compare(robot, runs, cat, joints=["q2"], min_margin=5.0).ok


def test_commanded_trajectory_from_a_simulation(robot: rt.Robot, trajectory: Any) -> None:
    _, q, qd, qdd = trajectory
    config = sim.ControlConfig().with_(controller="computed-torque", control_rate=1000.0)
    result = sim.simulate(robot, config, q, qd, qdd)
    traj = motors.Trajectory.from_sim(result, "commanded")
    assert traj.tau is result.tau or np.array_equal(traj.tau, result.tau)
    np.testing.assert_array_equal(motors.load_torque(robot, traj), result.tau)  # welding7: no armature
    with pytest.raises(ValueError, match="'state', 'commanded' or 'reference'"):
        motors.Trajectory.from_sim(result, "commnded")


def test_peaks_on_the_pareto_front_equal_brute_force() -> None:
    rng = np.random.default_rng(0)
    for k in (3, 50, 5000):
        x, y = rng.normal(size=k), rng.standard_t(2, size=k)
        idx = motors._extremes(x, y)
        for a, b in rng.uniform(0, 3, (40, 2)):
            assert np.max(np.abs(a * x[idx] + b * y[idx])) == np.max(np.abs(a * x + b * y))
    x = np.zeros(10)
    assert np.max(np.abs(x[motors._extremes(x, x)])) == 0.0
