"""The compiled IK and simulator of a parametric build, bound to a parameter vector (``Robot.at``).

At the nominal parameters they must reproduce the folded welding7; at changed parameters the simulation must
equal that of a fresh derive of the model with those values (an independent build), and IK must hit targets of
the changed forward kinematics. The planner runs unchanged on a bound robot.
"""

from __future__ import annotations

from pathlib import Path

import armgen.runtime as rt
import numpy as np
import pytest
from armgen.runtime import ik, planner, seams, sim

from tests.helpers import model_at, random_q

CONTROLS = Path(sim.__file__).parent / "controls" / "welding7.toml"
HOME = np.radians([0.0, -30.0, 60.0, -30.0, 45.0, 30.0, 0.0])
LOGS = ("q", "qd", "q_est", "qd_est", "q_meas", "tau")


@pytest.fixture(scope="module")
def parametric() -> rt.Robot:
    return rt.load("welding7_parametric")


@pytest.fixture(scope="module")
def changed(parametric, welding7_model, derived) -> tuple[np.ndarray, rt.Robot]:
    """p with lengths and masses scaled (a payload-like heavier tool link), and a fresh derive of that model."""
    rng = np.random.default_rng(19)
    scale = dict(zip(parametric.parameters, rng.uniform(0.8, 1.25, len(parametric.parameters)), strict=True))
    for key in parametric.parameters:  # one scale per link's principal moments (the triangle inequality)
        if key.endswith(("_Iyy", "_Izz")):
            scale[key] = scale[key[:-3] + "Ixx"]
    scale["link7_mass"] = 2.5
    p = parametric.nominal_parameters * np.array([scale[k] for k in parametric.parameters])
    fresh = derived(model_at(welding7_model, dict(zip(parametric.parameters, p, strict=True)), "welding7_p"))["c"]
    return p, fresh


def _run(robot: rt.Robot, duration: float = 0.4, **changes) -> sim.SimResult:
    config = sim.load_control(CONTROLS).with_(**changes)
    _, q, qd, qdd = sim.smooth_reference(robot, duration, config.control_rate, HOME)
    return sim.simulate(robot, config, q, qd, qdd)


def _assert_same_run(a: sim.SimResult, b: sim.SimResult, atol: float) -> None:
    assert a.status == b.status and a.q.shape == b.q.shape
    for name in LOGS:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=atol, err_msg=name)


def test_nominal_parameters_reproduce_welding7_ik_and_simulation(parametric, welding7) -> None:
    folded, bound = welding7["c"], parametric.at(parametric.nominal_parameters)
    rng = np.random.default_rng(3)
    targets = folded.tool_pose(random_q(rng, folded, 20))
    expected, got = ik.solve(folded, targets), ik.solve(bound, targets)
    assert np.all(expected.success) and np.all(got.success)
    np.testing.assert_allclose(got.q, expected.q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got.iterations, expected.iterations)
    # the shipped control file: driven Kalman on quantised encoders, current-loop lag, computed torque
    _assert_same_run(_run(bound), _run(folded), atol=1e-12)


def test_changed_parameters_simulate_as_a_fresh_derive(parametric, changed) -> None:
    p, fresh = changed
    bound = parametric.at(p)
    # no quantisation: a count flipped by a last-bit difference would be a 6 µrad step, not a model difference
    a, b = _run(bound, encoder_resolution=0.0), _run(fresh, encoder_resolution=0.0)
    _assert_same_run(a, b, atol=1e-10)
    nominal = _run(parametric.at(parametric.nominal_parameters), encoder_resolution=0.0)
    assert np.max(np.abs(nominal.tau - a.tau)) > 1.0, "p reached the loop's dynamics"


def test_ik_with_changed_lengths_hits_the_changed_forward_kinematics(parametric, changed, welding7) -> None:
    p, fresh = changed
    bound = parametric.at(p)
    rng = np.random.default_rng(5)
    targets = fresh.tool_pose(random_q(rng, fresh, 20))
    result = ik.solve(bound, targets)
    assert np.all(result.success)
    np.testing.assert_allclose(fresh.tool_pose(result.q), targets, rtol=0, atol=1e-9)
    # the targets are not the nominal arm's: the lengths reached the solver
    assert np.max(np.abs(welding7["c"].tool_pose(result.q) - targets)) > 1e-3


def test_planner_runs_unchanged_on_a_bound_robot(parametric, welding7) -> None:
    (seam,) = seams.load_default()
    bound = parametric.at(parametric.nominal_parameters)
    expected, got = planner.plan(welding7["c"], seam), planner.plan(bound, seam)
    assert got.q.shape == expected.q.shape
    np.testing.assert_allclose(got.q, expected.q, rtol=0, atol=1e-9)


def test_parameter_vector_is_checked_and_named(parametric, welding7) -> None:
    n = len(parametric.parameters)
    with pytest.raises(TypeError, match=r"Robot.at: welding7 is not a parametric build"):
        welding7["c"].at(np.zeros(3))
    with pytest.raises(ValueError, match=rf"Robot.at: p has shape \(3,\), expected \({n},\)"):
        parametric.at(np.zeros(3))
    bad = parametric.nominal_parameters.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match=r"Robot.at: p\[3\] \(a4 \[m\]\) is nan, expected a finite value"):
        parametric.at(bad)
    with pytest.raises(TypeError, match=r"Robot.at: p has dtype <U1"):
        parametric.at(["x"] * n)
    target = welding7["c"].tool_pose(HOME)
    with pytest.raises(ValueError, match=r"ik.solve: welding7_parametric is a parametric build; bind"):
        ik.solve(parametric, target)
    with pytest.raises(ValueError, match=r"sim.simulate: welding7_parametric is a parametric build; bind"):
        _run(parametric)
    bound = parametric.at(parametric.nominal_parameters)
    assert bound.bound_parameters is not None and not bound.bound_parameters.flags.writeable
    with pytest.raises(TypeError, match=r"tool_pose\(\) of a robot bound to p takes 1 argument\(s\) \(q\), got 2"):
        bound.tool_pose(HOME, parametric.nominal_parameters)
    np.testing.assert_array_equal(bound.tool_pose(np.tile(HOME, (3, 1)))[2], bound.tool_pose(HOME))
