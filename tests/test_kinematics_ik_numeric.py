"""Numeric IK (compiled LM): FK(IK(T)) = T for every task, limits, restarts, null-space pull, bounds."""

from __future__ import annotations

import numpy as np
import pytest
from armgen.runtime import ik


def _targets(robot, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.lower, robot.upper, (count, robot.dof))
    return q, robot.tool_pose(q)


def _pose_error(robot, q: np.ndarray, targets: np.ndarray, task: str) -> np.ndarray:
    reached = robot.tool_pose(q)
    position = np.max(np.abs(reached[..., :3, 3] - targets[..., :3, 3]), axis=-1)
    if task == "position":
        return position
    if task == "weld":
        return np.maximum(position, np.max(np.abs(reached[..., :3, 2] - targets[..., :3, 2]), axis=-1))
    return np.max(np.abs(reached - targets).reshape(len(q), -1), axis=-1)


@pytest.mark.parametrize("task", ["pose", "position", "weld"])
def test_fk_of_ik_reaches_random_targets(welding7, task: str) -> None:
    robot = welding7["c"]
    _, targets = _targets(robot, 500, seed=1)
    result = ik.solve(robot, targets, task=task)
    assert result.success.mean() >= 0.995
    ok = result.success
    assert np.max(_pose_error(robot, result.q[ok], targets[ok], task)) < 1e-9
    assert np.all(result.residual[ok] <= 1e-10)
    assert np.all((result.q >= robot.lower) & (result.q <= robot.upper)), "limits respected"


def test_prismatic_robot_position_and_pose(scara4) -> None:
    robot = scara4["c"]
    _, targets = _targets(robot, 200, seed=2)
    for task in ("position", "pose"):
        result = ik.solve(robot, targets, task=task)
        assert result.success.mean() >= 0.99, task
        ok = result.success
        assert np.max(_pose_error(robot, result.q[ok], targets[ok], task)) < 1e-9
        assert np.all((result.q >= robot.lower - 1e-15) & (result.q <= robot.upper + 1e-15))


def test_single_equals_batch_and_is_deterministic(welding7) -> None:
    robot = welding7["c"]
    _, targets = _targets(robot, 8, seed=3)
    batch = ik.solve(robot, targets, seed=5)
    again = ik.solve(robot, targets, seed=5)
    assert np.array_equal(batch.q, again.q)
    one = ik.solve(robot, targets[3], seed=5 + 3)
    assert np.array_equal(one.q, batch.q[3]) and one.success == bool(batch.success[3])
    assert isinstance(one.residual, float) and isinstance(one.iterations, int)


def test_unreachable_target_reports_failure_with_residual(welding7) -> None:
    robot = welding7["c"]
    target = np.eye(4)
    target[:3, 3] = (2.5, 0.0, 0.8)  # 1.1 m beyond the 1.4 m reach
    result = ik.solve(robot, target, task="position", restarts=5)
    assert not result.success
    assert result.residual == pytest.approx(1.1, abs=1e-3), "closest reach: stretched toward the target"


def test_time_limit_bounds_a_hopeless_solve(welding7) -> None:
    robot = welding7["c"]
    target = np.eye(4)
    target[:3, 3] = (5.0, 5.0, 5.0)
    result = ik.solve(robot, target, restarts=1_000_000, max_iterations=1000, time_limit=0.02)
    assert not result.success
    assert result.restart < 1_000_000


def test_null_space_pull_toward_rest_pose(welding7) -> None:
    """With q_rest and a null-space gain, the same target is solved closer to q_rest."""
    robot = welding7["c"]
    q_true = np.radians([10.0, -35.0, 70.0, -50.0, 40.0, 20.0, 15.0])
    target = robot.tool_pose(q_true)
    rest = np.radians([10.0, -20.0, 40.0, -30.0, 20.0, 20.0, 15.0])
    plain = ik.solve(robot, target, q_true + 0.05)
    pulled = ik.solve(robot, target, q_true + 0.05, q_rest=rest, null_gain=0.05, max_iterations=400)
    assert plain.success and pulled.success
    assert np.linalg.norm(pulled.q - rest) < np.linalg.norm(plain.q - rest) - 1e-3


def test_bad_arguments(welding7) -> None:
    robot = welding7["c"]
    with pytest.raises(ValueError, match="task must be one of"):
        ik.solve(robot, np.eye(4), task="orientation")
    with pytest.raises(ValueError, match=r"base_T_target has shape \(3, 3\)"):
        ik.solve(robot, np.eye(3))
    with pytest.raises(ValueError, match=r"q0 has shape \(6,\)"):
        ik.solve(robot, np.eye(4), np.zeros(6))
    with pytest.raises(ValueError, match="tolerance must be a finite number"):
        ik.solve(robot, np.eye(4), tolerance=float("nan"))
    with pytest.raises(ValueError, match=r"base_T_target\[0, 3\] is nan"):
        bad = np.eye(4)
        bad[0, 3] = np.nan
        ik.solve(robot, bad)
    with pytest.raises(RuntimeError, match="no compiled IK solver"):
        ik.solve(welding7["casadi"], np.eye(4))


def test_tool_pose_jacobian_is_both_functions_and_the_finite_difference_jacobian(robot_case) -> None:
    """The fused function the solver iterates on: its pose is tool_pose's, its Jacobian jacobian's
    (each checked against Pinocchio elsewhere) and the central difference of its own pose."""
    from tests.helpers import fd_jacobian, random_q

    _, robots = robot_case
    rng = np.random.default_rng(7)
    for robot in robots.values():
        q = random_q(rng, robot, 16)
        pose, jac = robot.tool_pose_jacobian(q)
        assert np.max(np.abs(pose - robot.tool_pose(q))) < 1e-13
        assert np.max(np.abs(jac - robot.jacobian(q))) < 1e-12
        for k in range(4):
            fd = fd_jacobian(lambda x, r=robot: r.tool_pose_jacobian(x)[0], q[k])
            assert np.max(np.abs(jac[k] - fd)) < 1e-7


def test_one_start_for_a_batch_is_used_for_every_target(welding7) -> None:
    robot = welding7["c"]
    _, targets = _targets(robot, 20, seed=4)
    start = np.radians([5.0, -20.0, 40.0, -20.0, 10.0, 30.0, 0.0])
    shared = ik.solve(robot, targets, start)
    tiled = ik.solve(robot, targets, np.tile(start, (20, 1)))
    assert np.array_equal(shared.q, tiled.q) and np.array_equal(shared.iterations, tiled.iterations)
    single = ik.solve(robot, targets[3], start, seed=3)
    assert np.array_equal(single.q, shared.q[3]) and single.iterations == shared.iterations[3]
    assert isinstance(single.success, bool) and isinstance(single.iterations, int)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"max_iterations": 0}, r"max_iterations must be an integer in \[1, 1e9\], got 0"),
    ({"restarts": -1}, r"restarts must be an integer in \[0, 1e9\], got -1"),
    ({"lambda_min": -1.0}, r"lambda_min must be a finite number >= 0, got -1.0"),
    ({"time_limit": float("inf")}, r"time_limit must be a finite number >= -inf, got inf"),
    ({"null_gain": float("nan")}, r"null_gain must be a finite number >= 0, got nan"),
    ({"q_rest": np.zeros(3)}, r"q_rest has shape \(3,\)"),
    ({"q0": np.zeros((2, 7))}, r"q0 has shape \(2, 7\), expected \(7,\) for one target"),
])
def test_each_bad_option_is_named(welding7, kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        ik.solve(welding7["c"], np.eye(4), **kwargs)


# ---------------------------------------------------------------------------
# Issue 12: no hang, rigid targets, every option checked by name


def test_huge_start_configurations_return_promptly() -> None:
    """q0 >= ~1e12 rad looped (forever from 2^55 on, where q - 2 pi == q) in the joint wrap, holding the
    GIL and ignoring time_limit; run in a subprocess so a regression fails instead of hanging the suite."""
    import json
    import os
    import subprocess
    import textwrap

    from tests.helpers import PYTHON

    code = textwrap.dedent("""
        import json, time
        import numpy as np
        import armgen.runtime as rt
        from armgen.runtime import ik
        robot = rt.load("welding7", backend="c")
        target = robot.tool_pose(np.full(7, 0.3))
        rows = []
        for value in (1e12, -1e12, 1e17, 1e300, -1e300, 1.7e308):
            for limits in (True, False):
                for q0 in (np.full(7, value), np.r_[value, 0.3, -value, 0.0, 1e15, 0.0, value]):
                    start = time.perf_counter()
                    result = ik.solve(robot, target, q0, limits=limits, time_limit=0.05)
                    rows.append({"value": value, "limits": limits, "seconds": time.perf_counter() - start,
                                 "finite": bool(np.all(np.isfinite(result.q))), "success": bool(result.success),
                                 "inside": bool(np.all((result.q >= robot.lower) & (result.q <= robot.upper))),
                                 "residual": result.residual})
        print(json.dumps(rows))
    """)
    proc = subprocess.run([PYTHON, "-c", code], capture_output=True, text=True, timeout=120, env=dict(os.environ),
                          check=False)
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(rows) == 24
    # No wall-clock assert (a shared machine makes them flaky): a hang in the wrap is caught by the
    # subprocess timeout; "seconds" stays in the rows for a failure's message.
    for row in rows:
        assert row["finite"] and row["residual"] == row["residual"], row  # no NaN
        if row["limits"]:
            assert row["inside"] and row["success"], row  # wrapped into range by whole turns, then solved


def test_time_limit_is_honoured_inside_one_start(welding7) -> None:
    """A huge lambda_min makes every LM step tiny but accepted, so one start runs to max_iterations
    (1e6: ~1 s here) unless the time limit is checked inside it."""
    robot = welding7["c"]
    target = robot.tool_pose(np.full(7, 0.3))
    # No wall-clock assert (a shared machine makes them flaky): stopping short of max_iterations inside the
    # one start is what shows the limit is checked there.
    result = ik.solve(robot, target, np.zeros(7), restarts=0, max_iterations=10**6, lambda_min=1e8, time_limit=0.02)
    assert 0 < result.iterations < 10**6 and not result.success
    result = ik.solve(robot, target, np.zeros(7), restarts=10**9, max_iterations=10**9, lambda_min=1e8,
                      time_limit=0.02)
    assert result.restart == 0 and result.iterations < 10**9


def _rigid(robot) -> np.ndarray:
    return robot.tool_pose(np.radians([10.0, -30.0, 60.0, -40.0, 30.0, 20.0, 10.0]))


def _bad_target(kind: str, pose: np.ndarray) -> np.ndarray:
    bad = pose.copy()
    if kind == "scaled":
        bad[:3, :3] *= 1.5
    elif kind == "last-row":
        bad[3] = (1.0, 2.0, 3.0, 4.0)
    elif kind == "reflection":
        bad[:3, 0] *= -1.0
    elif kind == "sheared":
        bad[0, 1] += 1e-5
    elif kind == "projective":
        bad[3, 2] = 1e-5
    elif kind == "zero-rotation":
        bad[:3, :3] = 0.0
    return bad


@pytest.mark.parametrize(("kind", "message"), [
    ("scaled", r"base_T_target is not a rigid transform: its rotation block is not orthonormal "
               r"\(max \|R'R - I\| = 1\.25\d*, tolerance 1e-06\)"),
    ("last-row", r"base_T_target is not a rigid transform: its last row is \[1\.0, 2\.0, 3\.0, 4\.0\], "
                 r"expected \[0, 0, 0, 1\] \(tolerance 1e-06\)"),
    ("reflection", r"base_T_target is not a rigid transform: its rotation block is a reflection \(det = -1\.0"),
    ("sheared", r"base_T_target is not a rigid transform: its rotation block is not orthonormal"),
    ("projective", r"base_T_target is not a rigid transform: its last row is \[0\.0, 0\.0, 1e-05, 1\.0\]"),
    ("zero-rotation", r"base_T_target is not a rigid transform: its rotation block is not orthonormal "
                      r"\(max \|R'R - I\| = 1\.0,"),
])
def test_targets_must_be_rigid_transforms(welding7, kind: str, message: str) -> None:
    """A scaled rotation block or a last row of [1, 2, 3, 4] was 'solved' with success=True."""
    robot = welding7["c"]
    bad = _bad_target(kind, _rigid(robot))
    for task in ik.TASKS:
        with pytest.raises(ValueError, match=rf"^ik\.solve: {message}"):
            ik.solve(robot, bad, task=task)
    batch = np.stack([_rigid(robot)] * 3 + [bad])
    with pytest.raises(ValueError, match=r"^ik\.solve: base_T_target\[3\] is not a rigid transform: "):
        ik.solve(robot, batch)


def test_nearly_rigid_targets_are_accepted(welding7) -> None:
    """Within the stated tolerance (1e-6): a pose rounded to 7 digits, or computed in float32."""
    robot = welding7["c"]
    pose = _rigid(robot)
    for near in (np.round(pose, 7), pose.astype(np.float32), pose + 2e-7 * np.triu(np.ones((4, 4)), 1)):
        result = ik.solve(robot, near, tolerance=1e-5)
        assert result.success


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    ({"max_iterations": 2.5}, TypeError, r"max_iterations must be an integer, got 2\.5 \(float\)"),
    ({"max_iterations": 100.0}, TypeError, r"max_iterations must be an integer, got 100\.0 \(float\)"),
    ({"max_iterations": True}, TypeError, r"max_iterations must be an integer, got True \(bool\)"),
    ({"max_iterations": "100"}, TypeError, r"max_iterations must be an integer, got '100' \(str\)"),
    ({"max_iterations": np.float64(3)}, TypeError, r"max_iterations must be an integer, got "),
    ({"max_iterations": 2**70}, ValueError, r"max_iterations must be an integer in \[1, 1e9\], got 11805916"),
    ({"max_iterations": 10**9 + 1}, ValueError, r"max_iterations must be an integer in \[1, 1e9\], got 1000000001"),
    ({"restarts": 1.0}, TypeError, r"restarts must be an integer, got 1\.0 \(float\)"),
    ({"restarts": None}, TypeError, r"restarts must be an integer, got None \(NoneType\)"),
    ({"restarts": np.timedelta64(3)}, TypeError, r"restarts must be an integer, got "),
    ({"seed": 2.5}, TypeError, r"seed must be an integer, got 2\.5 \(float\)"),
    ({"seed": float(2**60)}, TypeError, r"seed must be an integer, got 1\.152921504606847e\+18 \(float\)"),
    ({"seed": -1}, ValueError, r"seed must be an integer in \[0, 2\*\*64 - 1\], got -1"),
    ({"seed": 2**64}, ValueError, r"seed must be an integer in \[0, 2\*\*64 - 1\], got 18446744073709551616"),
    ({"tolerance": "a"}, TypeError, r"tolerance must be a real number, got 'a' \(str\)"),
    ({"tolerance": True}, TypeError, r"tolerance must be a real number, got True \(bool\)"),
    ({"tolerance": 1j}, TypeError, r"tolerance must be a real number, got 1j \(complex\)"),
    ({"tolerance": 10**400}, ValueError, r"tolerance must be a finite number >= 0, got 1000"),
    ({"tolerance": -1e-9}, ValueError, r"tolerance must be a finite number >= 0, got -1e-09"),
    ({"time_limit": None}, TypeError, r"time_limit must be a real number, got None \(NoneType\)"),
    ({"time_limit": np.array([0.1])}, TypeError, r"time_limit must be a real number, got array"),
    ({"lambda_min": float("-inf")}, ValueError, r"lambda_min must be a finite number >= 0, got -inf"),
    ({"null_gain": [0.1]}, TypeError, r"null_gain must be a real number, got \[0\.1\] \(list\)"),
    ({"limits": "yes"}, TypeError, r"limits must be True or False, got 'yes' \(str\)"),
    ({"limits": np.ones(7, bool)}, TypeError, r"limits must be True or False, got array"),
    ({"task": ["pose"]}, ValueError, r"task must be one of 'pose', 'position', 'weld', got \['pose'\]"),
    ({"task": 0}, ValueError, r"task must be one of 'pose', 'position', 'weld', got 0"),
    ({"q_rest": np.zeros((2, 7))}, ValueError, r"q_rest has shape \(2, 7\), expected \(7,\): one vector, not a batch"),
    ({"q_rest": np.r_[np.zeros(6), np.inf]}, ValueError, r"q_rest\[6\] is inf, expected finite values"),
    ({"q0": [[0.0] * 7, [0.0] * 6]}, ValueError, r"q0 cannot be read as an array of numbers \(setting an array"),
    ({"q0": np.ma.masked_array(np.zeros(7))}, TypeError, r"q0 is a masked array, expected plain values"),
    ({"q0": np.zeros(7, "m8[s]")}, TypeError, r"q0 has dtype timedelta64\[s\], expected real numbers"),
])
def test_every_option_is_checked_by_name(welding7, kwargs, error, message) -> None:
    """max_iterations=2.5 gave "'float' object cannot be interpreted as an integer", naming no argument."""
    with pytest.raises(error, match=rf"^ik\.solve: {message}"):
        ik.solve(welding7["c"], _rigid(welding7["c"]), **kwargs)


def test_robot_must_be_a_robot() -> None:
    with pytest.raises(TypeError, match=r"^ik\.solve: robot must be an armgen Robot \(armgen\.runtime\.load\), "
                                        r"got NoneType$"):
        ik.solve(None, np.eye(4))


def test_numpy_integers_and_floats_are_accepted(welding7) -> None:
    robot = welding7["c"]
    target = _rigid(robot)
    plain = ik.solve(robot, target, max_iterations=50, restarts=2, seed=7, tolerance=1e-10, time_limit=0.05)
    numpy = ik.solve(robot, target, max_iterations=np.int32(50), restarts=np.uint8(2), seed=np.uint64(7),
                     tolerance=np.float32(1e-10), time_limit=np.float64(0.05), limits=np.bool_(True))
    assert np.array_equal(plain.q, numpy.q)


def test_seeds_are_taken_exactly_up_to_2_64(welding7) -> None:
    """A seed is never rounded through float64 (2^53 + 1 is its own seed), and target k of a batch uses
    seed + k mod 2^64."""
    robot = welding7["c"]
    target = _rigid(robot)
    q0 = np.radians([170.0, 100.0, -160.0, 100.0, -160.0, 100.0, 300.0])
    # tolerance 0: every start runs (3 steps each); the best of the random ones is returned
    options = {"restarts": 5, "max_iterations": 3, "tolerance": 0.0}
    runs = {seed: ik.solve(robot, target, q0, seed=seed, **options).q
            for seed in (2**53, 2**53 + 1, np.uint64(2**53 + 1), 2**64 - 1, 0)}
    assert not np.array_equal(runs[2**53], runs[2**53 + 1])
    assert np.array_equal(runs[2**53 + 1], runs[np.uint64(2**53 + 1)])
    batch = ik.solve(robot, np.stack([target, target]), q0, seed=2**64 - 1, **options)
    assert np.array_equal(batch.q[0], runs[2**64 - 1]) and np.array_equal(batch.q[1], runs[0])


def test_limits_may_be_infinite_but_not_nan_or_crossed(welding7) -> None:
    """An unlimited joint's limit is +-inf (robot.lower of such a model): the raw solver accepts it."""
    robot = welding7["c"]
    target = _rigid(robot)
    lower, upper = robot.lower.copy(), robot.upper.copy()
    lower[6], upper[6] = -np.inf, np.inf
    args = (0, 100, 20, 1e-10, 1e-12, 0.05)
    q, success, *_ = robot.ik(target, np.zeros(7), *args, lower, upper, None, 0.0, 0)
    assert success and np.all(np.isfinite(q))
    lower[2] = np.nan
    with pytest.raises(ValueError, match=r"^ik\.solve: lower\[2\] is nan, expected a number or \+-inf"):
        robot.ik(target, np.zeros(7), *args, lower, upper, None, 0.0, 0)
    with pytest.raises(ValueError, match=r"^ik\.solve: joint 1 has lower 1\.0 > upper -1\.0"):
        robot.ik(target, np.zeros(7), *args, np.r_[1.0, robot.lower[1:]], np.r_[-1.0, robot.upper[1:]], None, 0.0, 0)
    with pytest.raises(ValueError, match=r"^ik\.solve: lower and upper must both be given or both be None"):
        robot.ik(target, np.zeros(7), *args, robot.lower, None, None, 0.0, 0)
    with pytest.raises(ValueError, match=r"^ik\.solve: task must be an integer in \[0, 2\], got 3"):
        robot.ik(target, np.zeros(7), 3, *args[1:], robot.lower, robot.upper, None, 0.0, 0)


def test_overflowing_task_error_gives_an_infinite_residual_not_nan(welding7) -> None:
    """|e|^2 overflows for a target 1e200 m away: residual inf, no success even for a huge tolerance,
    q finite (it was read from an uninitialised buffer when no start had a finite cost)."""
    robot = welding7["c"]
    target = np.eye(4)
    target[:3, 3] = 1e200
    for limits in (True, False):
        result = ik.solve(robot, target, limits=limits, tolerance=1e300, restarts=2)
        assert result.residual == np.inf and not result.success
        assert np.all(np.isfinite(result.q))


def test_raw_ik_options_are_the_headers_struct_by_name(welding7) -> None:
    """The raw binding's options are the fields of welding7_ik_options (welding7_ik.h), in its order, by position
    or by name (as ik.solve passes them); unknown, doubled and missing options are TypeErrors naming them."""
    import re
    from pathlib import Path

    from armgen.derive import emit

    robot = welding7["c"]
    header = (Path(emit.ROOT) / "generated" / "welding7" / "welding7_ik.h").read_text()
    body = re.search(r"typedef struct \{\n(.*?)\} welding7_ik_options;", header, re.S)[1]
    assert re.findall(r"^\s+[\w ]+?\*?(\w+);", body, re.M) == list(emit.IK_OPTIONS)
    target = _rigid(robot)
    values = (0, 100, 20, 1e-10, 1e-12, 0.05, robot.lower, robot.upper, None, 0.0, 7)
    by_position = robot.ik(target, np.zeros(7), *values)
    by_name = robot.ik(target, np.zeros(7), **dict(zip(emit.IK_OPTIONS, values, strict=True)))
    mixed = robot.ik(target, np.zeros(7), *values[:3], **dict(zip(emit.IK_OPTIONS[3:], values[3:], strict=True)))
    assert np.array_equal(by_position[0], by_name[0]) and np.array_equal(by_position[0], mixed[0])
    with pytest.raises(TypeError, match=r"ik\(\) got an unknown option 'sead'"):
        robot.ik(target, np.zeros(7), *values[:-1], sead=7)
    with pytest.raises(TypeError, match=r"ik\(\) got two values for option seed"):
        robot.ik(target, np.zeros(7), *values, seed=7)
    with pytest.raises(TypeError, match=r"ik\(\) missing option seed"):
        robot.ik(target, np.zeros(7), *values[:-1])
