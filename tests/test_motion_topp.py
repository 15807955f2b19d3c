"""Time-optimal path parameterisation (armgen.runtime.motion.topp) and the planner's time-optimal transits.

Against the toppra package (TOPP-RA's authors' implementation) on the same paths, grids and limits: a
straight joint line and a curved spline path (q″ ≠ 0, so the Coriolis term b counts), welding7. Against
the limits themselves: every grid point of puma560 paths (viscous and asymmetric Coulomb friction, rotor
inertia) within the velocity, acceleration and torque bounds by its generated inverse dynamics, and the
same profile 1 % faster outside them (it is time-optimal). A welding plan with a torque-limited transit:
the planned torques within the bound, the simulated run within the limits and close to what was planned.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from armgen.runtime import load, planner
from armgen.runtime.motion import topp
from armgen.runtime.welding import execution
from armgen.runtime.welding.seams import Move, Seam


@pytest.fixture(scope="module")
def welding7_c():
    return load("welding7", backend="c")


@pytest.fixture(scope="module")
def puma560_c():
    return load("puma560", backend="c")


def _toppra_duration(robot, path, grid: np.ndarray, limits: topp.Limits) -> tuple[float, np.ndarray]:
    """toppra's rest-to-rest time on ``grid`` (collocation, seidel) and its ṡ² at the grid points."""
    toppra = pytest.importorskip("toppra")
    from toppra import algorithm, constraint

    logging.getLogger("toppra").setLevel(logging.ERROR)
    two = lambda v: np.stack([-v, v], axis=1)  # noqa: E731
    colloc = constraint.DiscretizationType.Collocation
    cs = [constraint.JointVelocityConstraint(two(limits.velocity)),
          constraint.JointAccelerationConstraint(two(limits.acceleration), discretization_scheme=colloc),
          constraint.JointTorqueConstraint(robot.inverse_dynamics, two(limits.effort), np.zeros(robot.dof),
                                           discretization_scheme=colloc)]
    solver = algorithm.TOPPRA(cs, path, gridpoints=grid, solver_wrapper="seidel")
    _, sd, _ = solver.compute_parameterization(0.0, 0.0)
    assert toppra is not None
    return float(np.sum(2 * np.diff(grid) / (sd[1:] + sd[:-1]))), sd * sd


def test_straight_line_matches_toppra(welding7_c) -> None:
    toppra = pytest.importorskip("toppra")
    robot = welding7_c
    q0 = robot.configurations["home"]
    q1 = q0 + np.array([1.2, -0.6, 0.8, 0.5, -1.0, 0.7, 1.5])
    limits = topp.Limits.of(robot, velocity_scale=0.5, acceleration=5.0, effort_scale=0.8)
    profile, _ = topp.time_optimal_line(robot, q0, q1, limits, 200)
    expected, x = _toppra_duration(robot, toppra.SplineInterpolator([0.0, 1.0], np.stack([q0, q1])),
                                   profile.s, limits)
    assert abs(profile.duration - expected) <= 1e-6 * expected, (profile.duration, expected)
    np.testing.assert_allclose(profile.x, x, rtol=1e-5, atol=1e-6 * x.max())


def test_curved_path_matches_toppra(welding7_c) -> None:
    """A cubic spline through four configurations: q″ ≠ 0, so b = D q″ + C(q, q′) q′ and the q″ x term of the
    acceleration rows both enter; torque-limited (effort × 0.7, accelerations up to 50 rad/s²)."""
    toppra = pytest.importorskip("toppra")
    robot = welding7_c
    q0 = robot.configurations["home"]
    way = q0 + np.array([[0, 0, 0, 0, 0, 0, 0], [0.6, -0.4, 0.5, 0.3, -0.5, 0.4, 0.8],
                         [1.0, 0.1, 0.9, -0.2, -0.9, 0.2, 1.2], [1.4, -0.3, 0.4, 0.4, -0.3, 0.9, 0.6]])
    path = toppra.SplineInterpolator(np.linspace(0.0, 1.0, 4), way)
    grid = np.linspace(0.0, 1.0, 301)
    limits = topp.Limits.of(robot, velocity_scale=1.0, acceleration=50.0, effort_scale=0.7)
    profile = topp.parameterise(robot, grid, path(grid), path(grid, 1), path(grid, 2), limits)
    expected, x = _toppra_duration(robot, path, grid, limits)
    assert abs(profile.duration - expected) <= 1e-5 * expected, (profile.duration, expected)
    np.testing.assert_allclose(profile.x, x, rtol=1e-4, atol=1e-6 * x.max())
    a, b, c, _ = topp.path_dynamics(robot, path(grid), path(grid, 1), path(grid, 2))
    tau = a[:-1] * profile.u[:, None] + b[:-1] * profile.x[:-1, None] + c[:-1]
    assert np.max(np.abs(tau) / limits.effort) > 0.999, "the torque bound is active somewhere"


def _violation(robot, profile: topp.Parameterisation, dq: np.ndarray, q0: np.ndarray, limits: topp.Limits,
               scale: float) -> float:
    """Largest ratio to its bound of |q̇|, |q̈| and |τ| (generated inverse dynamics, friction included) at
    every grid point, on both sides of it (each interval's s̈), of the profile slowed by ``scale``."""
    worst = 0.0
    for side in (0, 1):  # the s̈ of the interval after (0) and before (1) each grid point
        idx = np.arange(profile.u.shape[0]) + side
        sd = np.sqrt(profile.x[idx]) / scale
        sdd = profile.u / scale**2
        q = q0 + profile.s[idx, None] * dq
        qd, qdd = sd[:, None] * dq, sdd[:, None] * dq
        tau = robot.inverse_dynamics(q, qd, qdd)
        worst = max(worst, float(np.max(np.abs(qd) / limits.velocity)),
                    float(np.max(np.abs(qdd) / limits.acceleration)), float(np.max(np.abs(tau) / limits.effort)))
    return worst


MOVES = [np.array([1.5, -0.8, 0.9, 0.4, -1.2, 0.6]), np.array([-0.4, 0.9, -1.3, 2.0, 0.8, -2.5])]


@pytest.mark.parametrize("move", MOVES)
def test_limits_hold_with_friction_and_the_profile_is_time_optimal(puma560_c, move: np.ndarray) -> None:
    """puma560 has viscous and asymmetric Coulomb friction and rotor inertia: all within bounds at every
    grid point; 1 % faster is outside them."""
    robot = puma560_c
    q0 = np.zeros(6)
    limits = topp.Limits.of(robot, velocity_scale=0.8, acceleration=30.0, effort_scale=1.0)
    profile, dq = topp.time_optimal_line(robot, q0, q0 + move, limits, 150)
    assert _violation(robot, profile, dq, q0, limits, 1.0) <= 1.0 + 1e-9
    assert _violation(robot, profile, dq, q0, limits, 0.99) > 1.0
    assert profile.x[0] == 0.0 and profile.x[-1] == 0.0
    s, sd, _ = profile.sample(np.linspace(0.0, profile.duration, 50))
    assert s[0] == 0.0 and abs(s[-1] - 1.0) < 1e-9 and np.all(np.diff(s) >= 0) and np.all(sd >= 0)


def test_gravity_over_the_torque_bound_is_refused_naming_the_joint(welding7_c) -> None:
    robot = welding7_c
    q0 = robot.configurations["home"]
    limits = topp.Limits.of(robot, velocity_scale=0.5, acceleration=5.0, effort_scale=0.3)
    with pytest.raises(topp.TOPPError, match=r"joint 2 needs [\d.]+ to hold still there, its limit is 120"):
        topp.time_optimal_line(robot, q0, q0 + np.array([0.0, 0.8, 0.5, 0.0, 0.0, 0.0, 0.0]), limits, 100)


MOVE = Move(0.03, 0.05)
SEAMS = (Seam.line([0.9, -0.1, 0.4], [0.9, 0.1, 0.4], speed=0.04, approach=MOVE, retract=MOVE, name="a"),
         Seam.line([0.8, 0.3, 0.5], [0.7, 0.4, 0.5], speed=0.04, approach=MOVE, retract=MOVE, name="b"))


def test_torque_limited_transit_plans_and_executes_within_the_limits(welding7_c) -> None:
    """Transit bounds: 80 % of the speed limits, accelerations up to 160 rad/s² (not binding), 80 % of the
    effort limits: the torque bound sets the time. The plan's own torques (generated inverse dynamics of
    its samples) reach the bound and stay within it; the simulated run (computed torque) stays within the
    effort and speed limits, within 10 % of the planned torque bound."""
    robot = welding7_c
    cfg = dict(rate=1000.0, transit_scale=0.8, max_joint_acceleration=200.0, transit_torque_scale=0.8)
    fast = planner.plan(robot, list(SEAMS), **cfg)
    slow = planner.plan(robot, list(SEAMS), transit_timing="quintic", **cfg)
    (seg,) = [s for s in fast.segments if s.label == "transit"]
    (seg_q,) = [s for s in slow.segments if s.label == "transit"]
    assert seg.t1 - seg.t0 < 0.75 * (seg_q.t1 - seg_q.t0), (seg, seg_q)
    assert any(n.startswith("transit to seam 1 ('b'): time-optimal") for n in fast.notes), fast.notes
    np.testing.assert_allclose(robot.tool_pose(fast.q), fast.base_T_tool, atol=1e-9)
    effort = np.array([j.effort for j in robot.joints])
    sl = slice(seg.start, seg.stop + 1)
    planned = np.max(np.abs(robot.inverse_dynamics(fast.q[sl], fast.qd[sl], fast.qdd[sl])) / effort)
    assert 0.78 <= planned <= 0.8 * 1.01, planned
    assert np.max(np.abs(fast.qd[sl]) / np.array([j.velocity for j in robot.joints])) <= 0.8 * (1 + 1e-6)
    run = execution.execute(robot, fast).result
    assert run.status_line() == "ok", run.status_line()
    executed = np.max(np.abs(run.tau[sl]) / effort)
    assert executed <= 0.8 * 1.1, executed
    assert np.max(np.abs(run.tau) / effort) < 1.0


def test_quintic_transit_timing_is_unchanged(welding7_c) -> None:
    """transit_timing="quintic": the quintic in time of before, its duration from the speed and acceleration
    bounds (1.875 Δq / v, √(5.7735 Δq / a)), the samples q0 + quintic(t / T) (q1 − q0)."""
    robot = welding7_c
    plan = planner.plan(robot, list(SEAMS), rate=1000.0, transit_timing="quintic")
    (seg,) = [s for s in plan.segments if s.label == "transit"]
    x = np.arange(0, seg.stop - seg.start + 1) / (seg.stop - seg.start)
    quintic = x**3 * (10 - 15 * x + 6 * x * x)
    expected = plan.q[seg.start] + quintic[:, None] * (plan.q[seg.stop] - plan.q[seg.start])
    np.testing.assert_allclose(plan.q[seg.start:seg.stop + 1], expected, atol=1e-12)
    assert not plan.notes


def test_limits_and_endpoints_are_checked_and_named(welding7) -> None:
    robot = welding7["c"]
    with pytest.raises(ValueError, match="velocity_scale must be a finite number > 0, got -1"):
        topp.Limits.of(robot, velocity_scale=-1)
    with pytest.raises(ValueError, match="effort_scale must be a finite number > 0, got nan"):
        topp.Limits.of(robot, effort_scale=float("nan"))
    with pytest.raises(ValueError, match=r"acceleration\[0\] is 0.0, expected a bound > 0"):
        topp.Limits.of(robot, acceleration=0.0)
    with pytest.raises(ValueError, match=r"acceleration must be a number or \(7,\) bounds"):
        topp.Limits.of(robot, acceleration=[1.0, 2.0])
    limits = topp.Limits.of(robot, velocity_scale=0.5, acceleration=5.0)
    home = robot.configurations["home"]
    with pytest.raises(ValueError, match=r"q0 must be 7 finite joint positions, got shape \(3,\)"):
        topp.time_optimal_line(robot, home[:3], home, limits)
