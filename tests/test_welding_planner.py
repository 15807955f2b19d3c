"""The seam planner and its execution: the plan realises the seam (points, weave, speed, angles), stays on one
IK branch within the joint bounds, refuses what it cannot do at the right sample, and the simulated weld
follows the path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from armgen.runtime import load, planner, seams, sim
from armgen.runtime.welding import execution
from armgen.runtime.welding.planner import PlannerConfig, PlanningError
from armgen.runtime.welding.seams import Move, Seam, Weave

MOVE = Move(0.03, 0.05)


@pytest.fixture(scope="module")
def robot():
    return load("welding7", backend="c")


@pytest.fixture(scope="module")
def default(robot):
    (seam,) = seams.load_default()
    return seam, planner.plan(robot, seam)


@pytest.fixture(scope="module")
def woven_arc(robot):
    seam = Seam.arc([0.9, -0.1, 0.4], [1.0, 0.0, 0.4], [0.9, 0.1, 0.4], speed=0.02, work_angle=math.radians(15),
                    travel_angle=math.radians(-10), weave=Weave("zigzag", 0.0015, 2.0), approach=MOVE, retract=MOVE)
    return seam, planner.plan(robot, seam)


def _vmax(robot) -> np.ndarray:
    return np.array([j.velocity for j in robot.joints])


# ---------------------------------------------------------------------------
# The plan realises the seam


def test_default_plan_is_consistent(robot, default) -> None:
    _, plan = default
    assert plan.rate == 5000.0 and plan.t.shape[0] > 5000 * 15
    np.testing.assert_allclose(np.diff(plan.t), 1.0 / plan.rate, rtol=1e-9)
    np.testing.assert_allclose(robot.tool_pose(plan.q), plan.base_T_tool, atol=1e-9)
    assert [s.label for s in plan.segments] == ["approach"] + ["weld"] * 5 + ["retract"]
    assert [s.kind for s in plan.segments] == ["move", "line", "corner", "line", "corner", "line", "move"]
    assert plan.passes == 1 and not plan.notes
    np.testing.assert_array_equal(plan.qd[[0, -1]], 0.0)


def test_planned_path_passes_through_every_reference_point(default, woven_arc) -> None:
    for seam, plan in (default[:2], woven_arc):
        k = plan.reference_indices()
        error = np.linalg.norm(plan.positions[k] - seam.reference_points, axis=1)
        assert error.max() < 1e-4, f"{seam.name}: {error * 1e3} mm"
        gap = np.min(np.linalg.norm(plan.positions[:, None, :] - seam.reference_points[None], axis=2), axis=0)
        assert gap.max() < 1e-4
    # the arc's middle point is on the planned centreline
    seam, plan = woven_arc
    assert np.min(np.linalg.norm(plan.centre - seam.points[1], axis=1)) < 1e-4


def test_weave_amplitude_frequency_and_travel_speed_are_the_files(default) -> None:
    seam, plan = default
    assert seam.weave is not None
    lines = [seg for seg in plan.segments if seg.kind == "line"]
    for seg in lines:
        piece = seam.pieces[seg.piece]
        p = plan.positions[seg.start:seg.stop + 1]
        t = (piece.p1 - piece.p0) / piece.length
        b = np.cross(seam.normal, t)
        along, across, up = (p - piece.p0) @ t, (p - piece.p0) @ b, (p - piece.p0) @ seam.normal
        assert np.abs(up).max() < 1e-12, "in the table plane"
        assert np.abs(across).max() == pytest.approx(seam.weave.amplitude, abs=1e-6), "amplitude 2 mm"
        # cruise: away from the ramps at both ends (T_a = 1.5 v / a = 45 ms)
        tt = plan.t[seg.start:seg.stop + 1]
        cruise = (tt > tt[0] + 0.1) & (tt < tt[-1] - 0.1)
        speed = np.gradient(along, tt)[cruise]
        np.testing.assert_allclose(speed, seam.speed, rtol=1e-6)  # 15 mm/s
        flips = np.nonzero(np.diff(np.sign(across[cruise])) != 0)[0]
        frequency = (flips.shape[0] - 1) / 2.0 / (tt[cruise][flips[-1]] - tt[cruise][flips[0]])
        assert frequency == pytest.approx(seam.weave.frequency, rel=0.04)  # 1.5 Hz, whole half cycles per piece
        assert frequency == pytest.approx(seam.weave_frequency(seg.piece), rel=0.02)


def test_torch_angles_along_the_plan(default, woven_arc) -> None:
    for seam, plan in (default[:2], woven_arc):
        for seg in plan.segments:
            if seg.kind not in ("line", "arc"):
                continue
            sl = slice(seg.start + 1, seg.stop)
            piece = seam.pieces[seg.piece]
            t = piece.tangent(plan.s[sl] - piece.start)
            n = seam.normal
            b = np.cross(n, t)
            z = plan.base_T_tool[sl, :3, 2]
            travel = np.degrees(np.arcsin(np.sum(z * t, axis=1)))
            work = np.degrees(np.arctan2(-np.sum(z * b, axis=1), -(z @ n)))
            np.testing.assert_allclose(travel, math.degrees(seam.travel_angle), atol=1e-9)
            np.testing.assert_allclose(work, math.degrees(seam.work_angle), atol=1e-9)


# ---------------------------------------------------------------------------
# One branch, within the bounds


def test_one_branch_no_flips(robot, default, woven_arc) -> None:
    for _, plan in (default[:2], woven_arc):
        step = plan.max_joint_step()
        assert np.all(step <= _vmax(robot) / plan.rate), f"steps {step} rad"
        w = plan.mask("weld")
        assert np.all(plan.q[w, 2] > 0), "elbow up all along"
        assert np.all(np.cos(plan.q[w, 5]) > 0), "one wrist branch: |q6| < 90°"


def test_joint_speed_acceleration_and_position_bounds(robot, default, woven_arc) -> None:
    config = PlannerConfig()
    for _, plan in (default[:2], woven_arc):
        assert np.all(plan.speed_ratio(robot) <= 1.0)
        assert np.abs(plan.qdd).max() <= config.max_joint_acceleration
        np.testing.assert_allclose(plan.qd[1:-1], np.gradient(plan.q, 1.0 / plan.rate, axis=0)[1:-1], atol=1e-9)
        assert np.all(plan.q >= robot.lower + config.limit_margin)
        assert np.all(plan.q <= robot.upper - config.limit_margin)
        x = np.mod(plan.q[:, 5] - math.pi / 2, math.pi)
        wrist = np.minimum(x, math.pi - x)  # distance from ±90°
        assert wrist.min() >= config.wrist_margin


def test_plan_is_smooth(default) -> None:
    """No posture jitter: the null-space pull is applied once per knot, not per solver iteration."""
    _, plan = default
    jerk_step = np.abs(np.diff(plan.qdd, axis=0)).max()
    assert jerk_step < 0.1, f"qdd changes by {jerk_step} rad/s² in one sample"


def test_self_motion_cannot_move_the_wrist_singularity(robot, default) -> None:
    """Along welding7's self-motion (φ) q1, q6 and q7 stay put: the wrist margin is the seam's business."""
    from armgen.runtime import ik_analytic

    _, plan = default
    pose = plan.base_T_tool[len(plan.t) // 2]
    q = [s.q for phi in (0.3, 0.6, 0.9) for s in ik_analytic.solve(robot, pose, phi) if s.branch[0] == 1
         and s.q[2] > 0 and math.cos(s.q[5]) > 0]
    assert len(q) == 3
    np.testing.assert_allclose(np.array(q)[:, [0, 5, 6]] - q[0][[0, 5, 6]], 0.0, atol=1e-9)


def test_retiming_slows_a_segment_until_the_bounds_hold(robot) -> None:
    seam = Seam.line([0.5, -0.3, 0.4], [0.5, 0.3, 0.4], speed=1.5)
    fast = PlannerConfig(max_linear_acceleration=20.0, rate=1000.0)
    plan = planner.plan(robot, seam, fast)
    assert plan.passes >= 2 and plan.segments[0].slowdown > 1.0 and plan.notes
    assert np.abs(plan.qdd).max() <= fast.max_joint_acceleration and np.all(plan.speed_ratio(robot) <= 1.0)
    with pytest.raises(PlanningError) as info:
        planner.plan(robot, seam, fast, retime=False)
    error = info.value
    assert error.reason == "joint-acceleration" and error.joint is not None
    assert f"sample {error.index} (t = {error.index / 1000.0:.4f} s" in str(error)


def test_two_seams_with_a_transit(robot) -> None:
    a = Seam.line([0.9, -0.1, 0.4], [0.9, 0.1, 0.4], speed=0.04, approach=MOVE, retract=MOVE, name="a")
    b = Seam.line([0.8, 0.3, 0.5], [0.7, 0.4, 0.5], speed=0.04, approach=MOVE, retract=MOVE, name="b")
    plan = planner.plan(robot, [a, b], rate=1000.0)
    assert [s.label for s in plan.segments] == ["approach", "weld", "retract", "transit", "approach", "weld",
                                                "retract"]
    assert np.all(plan.max_joint_step() <= _vmax(robot) / plan.rate)
    np.testing.assert_allclose(robot.tool_pose(plan.q), plan.base_T_tool, atol=1e-9)
    for i, seam in enumerate((a, b)):
        k = plan.reference_indices(i)
        np.testing.assert_allclose(plan.positions[k], seam.reference_points, atol=1e-9)


def test_circle_plans_through_a_full_turn_of_the_torch(robot) -> None:
    seam = Seam.circle([0.9, 0.0, 0.4], 0.04, speed=0.03, travel_angle=math.radians(10), approach=MOVE,
                       retract=MOVE)
    plan = planner.plan(robot, seam, rate=1000.0)
    assert np.ptp(plan.q[:, 6]) > math.radians(300), "the torch turns a full turn: q7 with it, continuously"
    assert np.all(plan.max_joint_step() <= _vmax(robot) / plan.rate)


# ---------------------------------------------------------------------------
# Refusals name the sample


def test_unreachable_seam_names_the_first_unreachable_sample(robot) -> None:
    seam = Seam.line([1.0, 0.0, 0.4], [1.5, 0.0, 0.4], speed=0.05, name="too-far")
    with pytest.raises(PlanningError) as info:
        planner.plan(robot, seam, rate=1000.0)
    error = info.value
    assert isinstance(error, ValueError) and error.reason == "unreachable"
    # torch straight down: the wrist centre is 0.2 m above the tip and out of reach (1.2 m from the shoulder
    # at height 0.8) past x = sqrt(1.2² - 0.2²)
    edge = math.sqrt(1.2**2 - 0.2**2) - 1.0
    assert error.seam_position == pytest.approx(edge, abs=1e-3)
    assert error.time == pytest.approx(error.index / 1000.0)
    text = str(error)
    assert text.startswith(f"seam 'too-far': cannot plan sample {error.index} (t = {error.time:.4f} s, weld piece 0, "
                           f"{error.seam_position * 1e3:.1f} mm from the seam start")
    assert "out of reach" in text
    # every earlier sample is planned: the same seam cut just before the edge plans
    planner.plan(robot, Seam.line([1.0, 0.0, 0.4], [1.0 + edge - 0.002, 0.0, 0.4], speed=0.05), rate=1000.0)


def test_joint_limit_and_wrist_refusals(robot) -> None:
    behind = Seam.line([-0.8, 0.3, 0.4], [-0.8, -0.3, 0.4], speed=0.05)
    q_start = (math.atan2(0.3, -0.8), -0.83, 1.23, 0.59, 0.57, 0.0, math.atan2(0.3, -0.8))
    with pytest.raises(PlanningError) as info:
        planner.plan(robot, behind, q_start=q_start, rate=1000.0)
    assert info.value.reason == "joint-limit" and info.value.joint == 0
    assert "joint 1 (q1) at 175.00° is within 5.00° of its limit 180.00°" in str(info.value)
    # the same seam from the planner's own start (reaching back over the base) is fine
    planner.plan(robot, behind, rate=1000.0)
    sideways = Seam.line([0.8, 0.0, 0.4], [1.0, 0.0, 0.4], speed=0.02, work_angle=math.radians(75))
    with pytest.raises(PlanningError) as info:
        planner.plan(robot, sideways, rate=1000.0)
    assert info.value.reason == "wrist-singularity" and info.value.joint == 5
    assert "from its singular angle ±90.00°" in str(info.value)


def test_config_errors(robot) -> None:
    with pytest.raises(ValueError, match=r"PlannerConfig\.rate: expected a positive number"):
        PlannerConfig(rate=0.0)
    with pytest.raises(ValueError, match="max_joint_acceleration: expected 1 or 7 values"):
        planner.plan(robot, seams.load_default(), max_joint_acceleration=(1.0, 2.0))
    with pytest.raises(TypeError, match="plan: seams must be a Seam"):
        planner.plan(robot, [])


# ---------------------------------------------------------------------------
# Execution


def test_execution_follows_the_seam_at_both_rates(robot, default) -> None:
    """Default control (computed torque, 5 Hz bandwidth, encoder noise 1e-4 rad, Kalman filters).

    Bound at 5 kHz: 0.15 mm max, 0.05 mm RMS. The error is set by the encoder noise: 1e-4 rad at a lever
    arm of ~1.2 m is 0.12 mm per raw reading; the Kalman filter and the 5 Hz loop bring it to ~0.05 mm max,
    ~0.016 mm RMS (measured), and the noise-free run below shows the plan itself contributes < 0.005 mm.
    0.15 mm leaves 3x headroom and is under a tenth of the weave amplitude (2 mm) and well inside the usual
    ±0.5 mm torch positioning tolerance of arc welding.
    """
    _, plan = default
    fast = execution.execute(robot, plan, rate=5000.0)
    slow = execution.execute(robot, plan, rate=1000.0 / 6.0)
    assert fast.result.status == "ok" and slow.result.status == "ok"
    assert fast.weld.mean() > 0.8
    assert fast.max_error_mm < 0.15 and fast.rms_error_mm < 0.05, fast.summary()
    assert slow.max_error_mm > fast.max_error_mm and slow.rms_error_mm > fast.rms_error_mm
    assert slow.max_error_mm < 1.0, slow.summary()
    assert slow.result.t.shape[0] == (plan.t.shape[0] - 1) // 30 + 1, "every 30th sample: 6 ms"
    assert fast.path_error.max() <= fast.tracking_error.max() + 1e-12


def test_noise_free_execution_shows_the_plan_is_consistent(robot, woven_arc) -> None:
    """Exact state, exact model: q, q̇, q̈ of the plan agree, so computed torque follows it to < 5 µm."""
    _, plan = woven_arc
    config = sim.ControlConfig(kalman="ideal", encoder_std=0.0)
    run = execution.execute(robot, plan, rate=5000.0, config=config)
    assert run.max_tracking_mm < 0.005, run.summary()
    other = execution.execute(robot, plan, rate=300.0, config=config)  # not a divisor of 5 kHz: interpolated
    assert other.max_error_mm < 0.1, other.summary()
