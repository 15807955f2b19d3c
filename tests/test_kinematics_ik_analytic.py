"""Closed-form IK of welding7 (runtime/ik_analytic.py), checked against forward kinematics.

Every check compares with FK computed outside the solver: the compiled
``robot.tool_pose`` / ``link_poses`` / ``jacobian`` of the shipped welding7 and
of the parametric build at the seed report's second scale, or the numpy DH
reference of ``tests/references.py`` for a variant arm with base and tool poses,
offsets and mirrored twists. Targets are FK images of seeded random joint
vectors, so the configuration that produced each target is known and must be
among the solutions.
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys

import armgen.runtime as rt
import numpy as np
import pytest
from armgen.derive import Limits, RobotBuilder
from armgen.runtime import ik_analytic as ik
from armgen.testing.references import dh_forward

from tests.helpers import GENERATED, PYTHON, REPO

FK_TOL = 1e-9  # max |ΔT| over the 3x4 block of base_T_tool (m and unitless)
Q_TOL = 1e-7  # recovered joint angles [rad] (random draws are away from singularities)
N_RANDOM = 240


# ---------------------------------------------------------------------------
# Fixtures and helpers (local to this file)


@pytest.fixture(scope="module")
def robot() -> rt.Robot:
    """welding7, compiled C backend (into the session's private cache, see conftest)."""
    return rt.load("welding7", backend="c")


@pytest.fixture(scope="module")
def scaled() -> tuple[rt.Robot, np.ndarray]:
    """welding7_parametric with the seed report's second parameter set: d1 = 3.1, a2..a4 = 1.5, d7 = 0.5 m."""
    robot = rt.load("welding7_parametric", backend="c")
    p = robot.nominal_parameters.copy()
    for name, value in {"d1": 3.1, "a2": 1.5, "a3": 1.5, "a4": 1.5, "d7": 0.5}.items():
        p[robot.parameters.index(name)] = value
    return robot, p


def wrap(angle: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2 * np.pi)


def fk_residual(fk, q: np.ndarray, target: np.ndarray) -> float:
    """max |FK(q) − target| over the 3x4 block: position [m] and rotation entries."""
    return float(np.abs(np.asarray(fk(q))[:3, :] - target[:3, :]).max())


def random_q(rng: np.random.Generator, robot: rt.Robot, count: int) -> np.ndarray:
    """Uniform inside the joint limits (q7 spans ±360°), shape (count, 7) [rad]."""
    return rng.uniform(robot.lower, robot.upper, (count, 7))


def wrist_centre(base_T_tool: np.ndarray, d7: float) -> np.ndarray:
    return base_T_tool[:3, 3] - d7 * base_T_tool[:3, 2]


def representable(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """Whether every angle has a representative mod 2π within [lower, upper] (checked by brute force)."""
    shifts = 2 * np.pi * np.arange(-3, 4)
    cand = q[:, None] + shifts[None, :]
    return bool(np.all(np.any((cand >= lower[:, None] - 1e-12) & (cand <= upper[:, None] + 1e-12), axis=1)))


def link4_direction(robot: rt.Robot, q1: float, phi: float) -> np.ndarray:
    """x axis of DH frame 4 for q1 and any q2 + q3 + q4 = phi (FK with q2 = phi, q3 = q4 = 0)."""
    return robot.link_poses(np.array([q1, phi, 0, 0, 0, 0, 0]))[3, :3, 0]


def check_solutions(fk, target: np.ndarray, phi: float, sols: list[ik.IKSolution], offset3: float = 0.0,
                    offset6: float = -math.pi / 2) -> None:
    """What every solve result must satisfy, checked against FK and the definitions of the tags.

    The tags: elbow = sign(sin θ3), wrist = sign(sin θ6) with θ = q + offset (welding7: offset6 = −90°).
    """
    assert sols, "expected at least one solution"
    assert len({s.branch for s in sols}) == len(sols), f"branch tags not distinct: {[s.branch for s in sols]}"
    for s in sols:
        res = fk_residual(fk, s.q, target)
        assert res <= FK_TOL, f"{s}: FK misses the target by {res:.3g}"
        assert abs(wrap(s.q[1] + s.q[2] + s.q[3] - phi)) < 1e-9, f"{s}: q2 + q3 + q4 != phi (mod 2π)"
        assert s.shoulder in (1, -1) and s.elbow in (1, 0, -1) and s.wrist in (1, 0, -1)
        if not s.elbow_singular:
            assert s.elbow == np.sign(math.sin(s.q[2] + offset3)), f"{s}: elbow tag is not sign(sin θ3)"
        if not s.wrist_singular:
            assert s.wrist == np.sign(math.sin(s.q[5] + offset6)), f"{s}: wrist tag is not sign(sin θ6)"


# ---------------------------------------------------------------------------
# The φ convention, from the real FK


def test_phi_fixes_the_direction_of_link4(robot):
    """Frame 4's x axis depends on q1 and φ = q2 + q3 + q4 only: cos φ · x1 + sin φ · y1, y1 = −z_base."""
    rng = np.random.default_rng(401)
    for q in random_q(rng, robot, 20):
        x4 = robot.link_poses(q)[3, :3, 0]
        other = q.copy()
        other[1:4] += (0.7, -1.9, 1.2)  # same sum
        np.testing.assert_allclose(robot.link_poses(other)[3, :3, 0], x4, atol=1e-14)
        phi = ik.phi_of(q)
        x1 = np.array([math.cos(q[0]), math.sin(q[0]), 0.0])
        np.testing.assert_allclose(x4, math.cos(phi) * x1 + math.sin(phi) * np.array([0, 0, -1.0]), atol=1e-14)


# ---------------------------------------------------------------------------
# Random targets


def test_random_targets_all_branches(robot):
    rng = np.random.default_rng(402)
    d7 = 0.2
    o1 = np.array([0.0, 0.0, 0.8])
    counts = {4: 0, 8: 0}
    for q in random_q(rng, robot, N_RANDOM):
        target = robot.tool_pose(q)
        phi = ik.phi_of(q)
        sols = ik.solve(robot, target, phi, limits=False)
        check_solutions(robot.tool_pose, target, phi, sols)
        assert not any(s.singular for s in sols)
        # The configuration that made the target is among them (mod 2π).
        dist = min(float(np.abs(wrap(s.q - q)).max()) for s in sols)
        assert dist < Q_TOL, f"q = {q} not among the solutions (nearest {dist:.3g} rad)"
        # Shoulder tag: +1 where the arm plane's x1 points towards the wrist centre.
        w = wrist_centre(target, d7)
        for s in sols:
            toward = math.cos(s.q[0]) * w[0] + math.sin(s.q[0]) * w[1]
            assert np.sign(toward) == s.shoulder
        # 8 solutions, or 4 where the other shoulder cannot reach with this φ: check that from FK geometry.
        assert len(sols) in (4, 8)
        counts[len(sols)] += 1
        for shoulder in {1, -1} - {s.shoulder for s in sols}:
            q1 = math.atan2(w[1], w[0]) + (0.0 if shoulder == 1 else math.pi)
            end3 = w - 0.4 * link4_direction(robot, q1, phi)
            r = float(np.linalg.norm(end3 - o1))
            assert r > 0.8 - 1e-9, f"shoulder {shoulder} dropped but its link-3 end is reachable (r = {r})"
        # Joint limits: every representable solution survives, inside the limits, nearest q_ref.
        limited = ik.solve(robot, target, phi, q_ref=q, limits=True)
        expected = {s.branch for s in sols if representable(s.q, robot.lower, robot.upper)}
        assert {s.branch for s in limited} == expected
        for s in limited:
            assert np.all(s.q >= robot.lower - 1e-12) and np.all(s.q <= robot.upper + 1e-12), s
            assert fk_residual(robot.tool_pose, s.q, target) <= FK_TOL
        np.testing.assert_allclose(ik.closest(limited, q).q, q, atol=1e-9, rtol=0)
    assert counts[4] > 0 and counts[8] > 0  # both cases exercised


def test_scaled_geometry_from_the_parametric_build(scaled):
    """The seed report's second parameter set (3.1 / 1.5 / 0.5 m): the geometry comes from p, not constants."""
    robot, p = scaled
    solver = ik.AnalyticIK(robot, p=p)
    assert (solver.geometry.d1, solver.geometry.a2, solver.geometry.d7) == (3.1, 1.5, 0.5)

    def fk(q):
        return robot.tool_pose(q, p)

    rng = np.random.default_rng(403)
    for q in random_q(rng, robot, 60):
        target = fk(q)
        sols = ik.solve(robot, target, ik.phi_of(q), q_ref=q, limits=False, p=p)
        check_solutions(fk, target, ik.phi_of(q), sols)
        np.testing.assert_allclose(ik.closest(sols, q).q, q, atol=1e-8, rtol=0)
    # The nominal geometry does not solve the scaled targets: the scale matters.
    q = random_q(rng, robot, 1)[0]
    with pytest.raises((ik.UnreachableError, ik.IKVerificationError)):
        ik.solve(rt.load("welding7"), fk(q), ik.phi_of(q), limits=False)


def test_solver_from_a_geometry_verifies_by_the_numpy_dh_product(robot):
    geometry = ik.Geometry.from_manifest(robot.manifest)
    rng = np.random.default_rng(404)
    for q in random_q(rng, robot, 10):
        target = robot.tool_pose(q)
        sols = ik.solve(geometry, target, ik.phi_of(q), q_ref=q)
        check_solutions(robot.tool_pose, target, ik.phi_of(q), sols)
        np.testing.assert_allclose(ik.closest(sols, q).q, q, atol=1e-9, rtol=0)


def variant_model():
    """α1 = +90°, α5 = −90°, α6 = +90°, a2 != a3, offsets, α7 = 30°, base and tool poses, q2 and q4 limited."""
    lim = Limits((-2.5, 2.5))
    return (RobotBuilder("variant")
            .base((0.1, -0.2, 0.05), (0.2, -0.1, 0.4))
            .revolute(a=0.0, alpha=math.pi / 2, d=0.6, offset=0.1)
            .revolute(a=0.5, alpha=0.0, d=0.0, offset=0.3, limits=lim)
            .revolute(a=0.35, alpha=0.0, d=0.0)
            .revolute(a=0.3, alpha=0.0, d=0.0, offset=-0.2, limits=lim)
            .revolute(a=0.0, alpha=-math.pi / 2, d=0.0, offset=0.25)
            .revolute(a=0.0, alpha=math.pi / 2, d=0.0, offset=0.4)
            .revolute(a=0.0, alpha=math.radians(30), d=0.15, offset=1.0)
            .tool((0.02, 0.01, 0.1), (0.3, 0.0, -0.5))
            .build())


def test_variant_arm_with_base_tool_offsets_and_mirrored_twists():
    """α1 = +90°, α5 = −90°, α6 = +90°, a2 != a3, offsets, α7 = 30°, base and tool poses; numpy DH reference."""
    model = variant_model()
    geometry = ik.Geometry.from_manifest({"model": model.to_dict()})
    solver = ik.AnalyticIK(geometry=geometry)

    def fk(q):
        return dh_forward(model, q)[1]

    rng = np.random.default_rng(405)
    found = 0
    for q in rng.uniform(-2.4, 2.4, (60, 7)):
        target = fk(q)
        sols = solver.solve(target, ik.phi_of(q), q_ref=q, limits=False)
        check_solutions(fk, target, ik.phi_of(q), sols, offset3=0.0, offset6=0.4)
        found += min(float(np.abs(wrap(s.q - q)).max()) for s in sols) < Q_TOL
        for s in solver.solve(target, ik.phi_of(q), q_ref=q, limits=True):
            assert abs(s.q[1]) <= 2.5 + 1e-12 and abs(s.q[3]) <= 2.5 + 1e-12
    assert found == 60


# ---------------------------------------------------------------------------
# Singularities


@pytest.mark.parametrize("q6", [90.0, -90.0])
def test_wrist_singular(robot, q6):
    """q6 = ±90°: the axes of joints 5 and 7 align; θ5 is kept at q_ref[4] (or 0) and θ7 takes the rest."""
    q = np.radians([20, -40, 70, -10, 35, q6, 60])
    target = robot.tool_pose(q)
    sols = ik.solve(robot, target, ik.phi_of(q), q_ref=q)
    check_solutions(robot.tool_pose, target, ik.phi_of(q), sols)
    assert all(s.wrist_singular and s.wrist == 0 for s in sols)
    assert all(abs(s.q[4] - q[4]) < 1e-12 for s in sols)
    np.testing.assert_allclose(ik.closest(sols, q).q, q, atol=1e-9, rtol=0)
    free = ik.solve(robot, target, ik.phi_of(q), limits=False)
    check_solutions(robot.tool_pose, target, ik.phi_of(q), free)
    assert all(s.wrist_singular and s.q[4] == 0.0 for s in free)
    # Joints 5 and 7 align: only q5 + q7 (or q7 − q5) is determined; the pose says so too.
    moved = q.copy()
    moved[4] += 0.3
    moved[6] += 0.3 if q6 < 0 else -0.3
    assert fk_residual(robot.tool_pose, moved, target) < 1e-12
    # Just off the singularity: regular solutions, both wrist flips, still exact.
    near = q.copy()
    near[5] += 1e-7
    target = robot.tool_pose(near)
    sols = ik.solve(robot, target, ik.phi_of(near), limits=False)
    check_solutions(robot.tool_pose, target, ik.phi_of(near), sols)
    assert not any(s.wrist_singular for s in sols) and {s.wrist for s in sols} == {1, -1}


def test_elbow_singular(robot):
    q = np.radians([-30, -20, 0, 40, 20, 30, 10])  # q3 = 0: links 2 and 3 stretched
    target = robot.tool_pose(q)
    sols = ik.solve(robot, target, ik.phi_of(q), q_ref=q)
    check_solutions(robot.tool_pose, target, ik.phi_of(q), sols)
    stretched = [s for s in sols if s.shoulder == 1]
    assert stretched and all(s.elbow_singular and s.elbow == 0 for s in stretched)
    np.testing.assert_allclose(ik.closest(sols, q).q, q, atol=1e-7, rtol=0)


def test_shoulder_singular_wrist_centre_on_the_base_axis(robot):
    """q2 = −90° + x, q3 = −2x, q4 = x puts the wrist centre on the base z axis: θ1 is free."""
    x = math.radians(35)
    q = np.array([0.6, -math.pi / 2 + x, -2 * x, x, 0.4, 0.9, -0.3])
    target = robot.tool_pose(q)
    w = wrist_centre(target, 0.2)
    assert math.hypot(w[0], w[1]) < 1e-14  # on the axis, by FK
    phi = ik.phi_of(q)
    sols = ik.solve(robot, target, phi, q_ref=q)  # θ1 from q_ref
    check_solutions(robot.tool_pose, target, phi, sols)
    assert all(s.shoulder_singular for s in sols)
    np.testing.assert_allclose(ik.closest(sols, q).q, q, atol=1e-9, rtol=0)
    for theta1, expected in ((None, 0.0), (0.7, 0.7)):  # no q_ref: θ1 = 0, or the given theta1
        sols = ik.solve(robot, target, phi, theta1=theta1, limits=False)
        check_solutions(robot.tool_pose, target, phi, sols)
        assert all(s.shoulder_singular for s in sols)
        assert {round(float(wrap(s.q[0] - expected)), 12) for s in sols} <= {0.0, round(math.pi, 12)}
    # Just off the axis (1e-7 m): θ1 is solved again, not chosen, and q is recovered.
    near = q.copy()
    near[3] += 1e-7 / 0.4
    target = robot.tool_pose(near)
    assert 1e-8 < math.hypot(*wrist_centre(target, 0.2)[:2]) < 1e-6
    sols = ik.solve(robot, target, ik.phi_of(near), limits=False)
    check_solutions(robot.tool_pose, target, ik.phi_of(near), sols)
    assert not any(s.shoulder_singular for s in sols)
    assert min(float(np.abs(wrap(s.q - near)).max()) for s in sols) < 1e-6


# ---------------------------------------------------------------------------
# Unreachable targets


def test_unreachable_beyond_the_reach(robot):
    """Wrist centre 0.5 m beyond a2 + a3 + a4 = 1.2 m from the shoulder point (0, 0, 0.8)."""
    direction = np.array([0.6, 0.0, 0.8])
    target = np.eye(4)
    target[:3, :3] = np.array([[0, -0.8, 0.6], [1, 0, 0], [0, 0.6, 0.8]])  # z axis along direction
    assert np.allclose(target[:3, 2], direction)
    target[:3, 3] = np.array([0, 0, 0.8]) + (1.2 + 0.5) * direction + 0.2 * direction
    for phi in (0.0, 1.0, -2.0):
        with pytest.raises(ik.UnreachableError, match=r"0\.5000 m outside the reachable sphere") as info:
            ik.solve(robot, target, phi)
        assert info.value.wrist_excess == pytest.approx(0.5, abs=1e-12)
        assert "any phi" in str(info.value)
    for criterion in ik.CRITERIA:
        with pytest.raises(ik.UnreachableError, match=r"0\.5000 m"):
            ik.best_phi(robot, target, criterion, q_ref=np.zeros(7))


def test_unreachable_for_this_phi_says_by_how_much_and_where_it_is_reachable(robot):
    rng = np.random.default_rng(406)
    o1 = np.array([0.0, 0.0, 0.8])
    checked = 0
    for q in random_q(rng, robot, 40):
        target = robot.tool_pose(q)
        w = wrist_centre(target, 0.2)
        feasible = ik.AnalyticIK(robot).feasible_phi(target)
        for phi in np.linspace(-np.pi, np.pi, 37)[:-1]:
            inside = any(lo - 1e-9 <= phi <= hi + 1e-9 for ivs in feasible.values() for lo, hi in ivs)
            # The independent verdict: the link-3 end point for each shoulder, from FK's link-4 direction.
            excess = {}
            for shoulder in (1, -1):
                q1 = math.atan2(w[1], w[0]) + (0.0 if shoulder == 1 else math.pi)
                r = float(np.linalg.norm(w - 0.4 * link4_direction(robot, q1, phi) - o1))
                excess[shoulder] = max(r - 0.8, 0.0 - r)
            if min(excess.values()) <= -1e-6:
                assert inside
                check_solutions(robot.tool_pose, target, phi, ik.solve(robot, target, phi, limits=False))
            elif min(excess.values()) >= 1e-6:
                assert not inside
                with pytest.raises(ik.UnreachableError, match="is reachable for phi in") as info:
                    ik.solve(robot, target, phi, limits=False)
                for shoulder in (1, -1):
                    assert info.value.excess[shoulder] == pytest.approx(excess[shoulder], abs=1e-9)
                    assert f"{excess[shoulder]:.4f} m beyond a2 + a3" in str(info.value)
                assert info.value.wrist_excess == 0.0
                checked += 1
    assert checked > 20


# ---------------------------------------------------------------------------
# Choosing φ


def _manipulability(robot, q):
    jac = robot.jacobian(q)
    return math.sqrt(max(np.linalg.det(jac @ jac.T), 0.0))


def _limit_margin(robot, q):
    return float(np.min(np.minimum(q - robot.lower, robot.upper - q) / (robot.upper - robot.lower)))


def test_best_phi_each_criterion(robot):
    rng = np.random.default_rng(407)
    for q in random_q(rng, robot, 4):
        target = robot.tool_pose(q)
        solver = ik.AnalyticIK(robot)
        close = solver.best_phi(target, "closest", q_ref=q)
        manip = solver.best_phi(target, "manipulability", q_ref=q)
        margin = solver.best_phi(target, "limits", q_ref=q)
        for best in (close, manip, margin):
            assert fk_residual(robot.tool_pose, best.q, target) <= FK_TOL, best
            assert np.all(best.q >= robot.lower - 1e-12) and np.all(best.q <= robot.upper + 1e-12), best
        # closest: the configuration that made the target (distance 0) is the optimum.
        np.testing.assert_allclose(close.q, q, atol=1e-6, rtol=0)
        assert close.score == pytest.approx(0.0, abs=1e-6)
        # manipulability and limits: scores are the FK-side values, and no worse than q itself
        # or than a dense scan of φ.
        assert manip.score == pytest.approx(_manipulability(robot, manip.q), rel=1e-9)
        assert margin.score == pytest.approx(_limit_margin(robot, margin.q), abs=1e-12)
        assert manip.score >= _manipulability(robot, q) - 1e-12
        assert margin.score >= _limit_margin(robot, q) - 1e-12
        dense_m, dense_l = 0.0, -np.inf
        for phi in np.linspace(-np.pi, np.pi, 361):
            try:
                sols = ik.solve(robot, target, phi, q_ref=q)
            except ik.UnreachableError:
                continue
            for s in sols:
                dense_m = max(dense_m, _manipulability(robot, s.q))
                dense_l = max(dense_l, _limit_margin(robot, s.q))
        assert manip.score >= dense_m * (1 - 1e-3)
        assert margin.score >= dense_l - 1e-3


def test_best_phi_arguments(robot):
    target = robot.tool_pose(np.radians([10, -30, 60, -20, 30, 40, 50]))
    with pytest.raises(ValueError, match="criterion 'closest' needs q_ref"):
        ik.best_phi(robot, target, "closest")
    with pytest.raises(ValueError, match="criterion is 'fastest'"):
        ik.best_phi(robot, target, "fastest", q_ref=np.zeros(7))
    geometry = ik.Geometry.from_manifest(robot.manifest)
    with pytest.raises(ValueError, match="needs a loaded robot"):
        ik.best_phi(geometry, target, "manipulability")
    with pytest.raises(TypeError, match=r"robot is NoneType, expected a loaded armgen Robot"):
        ik.best_phi(None, target, "limits")  # no robot is no longer the shipped welding7
    with pytest.raises(ValueError, match="grid is 3"):
        ik.best_phi(robot, target, "limits", grid=3)
    best = ik.best_phi(geometry, target, "limits")  # no robot: numpy FK verification
    assert fk_residual(robot.tool_pose, best.q, target) <= FK_TOL


# ---------------------------------------------------------------------------
# closest, arguments, model structure


def test_closest_weights_and_empty(robot):
    q = np.radians([10, -30, 60, -20, 30, 40, 50])
    sols = ik.solve(robot, robot.tool_pose(q), ik.phi_of(q), limits=False)
    ref = sols[0].q + np.array([0, 0, 0, 0, 0.4, 0, 0])
    assert ik.closest(sols, ref) is sols[0]
    # Weight only joint 5: the solution whose q5 is nearest wins, whatever the rest.
    weights = np.array([0, 0, 0, 0, 1.0, 0, 0])
    expected = min(sols, key=lambda s: abs(s.q[4] - ref[4]))
    assert ik.closest(sols, ref, weights).q[4] == expected.q[4]
    with pytest.raises(ValueError, match="solutions is empty"):
        ik.closest([], q)
    with pytest.raises(ValueError, match="q_ref has shape"):
        ik.closest(sols, q[:6])
    with pytest.raises(ValueError, match="weights"):
        ik.closest(sols, q, weights=-np.ones(7))


def test_argument_errors_name_the_argument(robot):
    target = robot.tool_pose(np.zeros(7) + 0.3)
    with pytest.raises(ValueError, match=r"base_T_tool has shape \(3, 4\)"):
        ik.solve(robot, target[:3], 0.0)
    bent = target.copy()
    bent[0, 0] += 1e-6
    with pytest.raises(ValueError, match="not a rigid transform"):
        ik.solve(robot, bent, 0.0)
    nan = target.copy()
    nan[1, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        ik.solve(robot, nan, 0.0)
    with pytest.raises(TypeError, match="phi is 'x'"):
        ik.solve(robot, target, "x")
    with pytest.raises(ValueError, match="phi is inf"):
        ik.solve(robot, target, math.inf)
    with pytest.raises(ValueError, match=r"q_ref has shape \(6,\)"):
        ik.solve(robot, target, 0.9, q_ref=np.zeros(6))
    with pytest.raises(TypeError, match="expected a loaded armgen Robot"):
        ik.solve("welding7", target, 0.9)


def _welding7_manifest() -> dict:
    return json.loads((GENERATED / "welding7" / "manifest.json").read_text())


@pytest.mark.parametrize(("joint", "key", "value", "message"), [
    (4, "a", 0.1, r"joints\[4\] \(joint 5\): expected a = 0, got a = 0.1 m"),
    (2, "alpha", 0.3, r"joints\[2\] \(joint 3\): expected alpha = 0"),
    (0, "alpha", 0.0, r"joints\[0\] \(joint 1\): expected ±90°"),
    (1, "d", 0.05, r"joints\[1\] \(joint 2\): expected d = 0"),
    (5, "alpha", 0.0, r"joints\[5\] \(joint 6\): expected ±90°"),
    (1, "a", 0.0, r"joints\[1\] \(joint 2\): expected a > 0"),
    (3, "type", "prismatic", r"joints\[3\] \(joint 4\): expected a revolute joint"),
])
def test_model_structure_errors(joint, key, value, message):
    manifest = _welding7_manifest()
    manifest["model"]["joints"][joint][key] = value
    with pytest.raises(ik.ModelStructureError, match=message):
        ik.Geometry.from_manifest(manifest)


def test_other_robots_are_rejected():
    scara = json.loads((GENERATED / "scara4" / "manifest.json").read_text())
    with pytest.raises(ik.ModelStructureError, match="has 4 joints"):
        ik.Geometry.from_manifest(scara)
    manifest = copy.deepcopy(_welding7_manifest())
    manifest["model"]["convention"] = "modified"
    with pytest.raises(ik.ModelStructureError, match="expects 'standard'"):
        ik.Geometry.from_manifest(manifest)


def test_checks_can_fail(robot):
    """The FK check used above does catch a wrong configuration (a solution off by 1e-6 rad)."""
    q = np.radians([10, -30, 60, -20, 30, 40, 50])
    target = robot.tool_pose(q)
    assert fk_residual(robot.tool_pose, q, target) <= FK_TOL
    assert fk_residual(robot.tool_pose, q + 1e-6 * np.eye(7)[3], target) > FK_TOL


def test_runtime_module_never_imports_sympy():
    code = ("import sys; import armgen.runtime.kinematics.ik_analytic as ik; "
            "bad = [m for m in ('sympy', 'symengine') if m in sys.modules]; print(bad); sys.exit(bool(bad))")
    result = subprocess.run([PYTHON, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr


def test_module_docstring_example():
    import doctest

    failures, _ = doctest.testmod(ik, verbose=False, report=True)
    assert failures == 0
    assert sys.modules[ik.__name__] is ik


# ---------------------------------------------------------------------------
# The generated C closed form (<robot>_ik_analytic.c) against the numpy reference


@pytest.fixture(scope="module")
def solvers(robot) -> tuple[ik.AnalyticIK, ik.AnalyticIK]:
    """(compiled C closed form, numpy reference) for welding7."""
    c, ref = ik.AnalyticIK(robot), ik.AnalyticIK(robot, compiled=False)
    assert c.compiled and not ref.compiled
    return c, ref


def assert_same(c_sols: list[ik.IKSolution], np_sols: list[ik.IKSolution], what: str = "",
                q_ref: np.ndarray | None = None) -> None:
    """Branch for branch the same solutions: tags, flags, q to 1e-12, FK residuals to 1e-14, phi.

    An angle exactly π from q_ref (0 without) has two nearest representatives: the paths may
    round to different ones (the wrist flip θ5 + π of a q_ref's own branch does), so there q
    may differ by 2π; anywhere else it may not.
    """
    ref = np.zeros(7) if q_ref is None else np.asarray(q_ref)
    assert [s.branch for s in c_sols] == [s.branch for s in np_sols], what
    for a, b in zip(c_sols, np_sols, strict=True):
        assert (a.shoulder_singular, a.elbow_singular, a.wrist_singular) == (
            b.shoulder_singular, b.elbow_singular, b.wrist_singular), (what, a, b)
        tie = np.abs(np.abs(b.q - ref) - math.pi) < 1e-9
        np.testing.assert_allclose(np.where(tie, wrap(a.q - b.q), a.q - b.q), 0.0, atol=1e-12, rtol=0,
                                   err_msg=f"{what} {a.branch}")
        assert a.phi == b.phi and not a.q.flags.writeable
        assert (math.isnan(a.error) and math.isnan(b.error)) or abs(a.error - b.error) <= 1e-14, (what, a, b)


def test_default_solver_of_a_c_robot_is_the_generated_c(robot, monkeypatch):
    """ik.solve(robot, ...) runs the C closed form: with the numpy closed form broken it still solves."""
    assert robot.manifest["ik_analytic"] and (robot.path / "welding7_ik_analytic.c").is_file()
    solver = ik._solver(robot)
    assert solver.compiled
    q = np.radians([10, -30, 60, -20, 30, 40, 50])

    def broken(*args, **kwargs):
        raise AssertionError("numpy closed form called")

    monkeypatch.setattr(ik.AnalyticIK, "_branches", broken)
    sols = ik.solve(robot, robot.tool_pose(q), ik.phi_of(q), q_ref=q)
    np.testing.assert_allclose(ik.closest(sols, q).q, q, atol=1e-9, rtol=0)
    assert ik.best_phi(robot, robot.tool_pose(q), "limits", q_ref=q).error <= FK_TOL
    with pytest.raises(AssertionError, match="numpy closed form called"):
        ik.AnalyticIK(robot, compiled=False).solve(robot.tool_pose(q), ik.phi_of(q), q_ref=q)


def test_c_matches_numpy_on_seeded_random_targets_every_branch(robot, solvers):
    c, ref = solvers
    rng = np.random.default_rng(410)
    seen: set[tuple[int, int, int]] = set()
    dropped = 0
    for q in random_q(rng, robot, 300):
        target = robot.tool_pose(q)
        phi = ik.phi_of(q)
        for kwargs in ({"limits": False}, {"q_ref": q}, {}, {"q_ref": q, "limits": False}, {"verify": False}):
            a, b = c.solve(target, phi, **kwargs), ref.solve(target, phi, **kwargs)
            assert_same(a, b, f"q = {q!r}, {kwargs}", kwargs.get("q_ref"))
            seen |= {s.branch for s in a}
            if kwargs == {"q_ref": q}:
                dropped += 8 - len(a)
                for s in a:  # FK(IK(T)) = T, by the robot's FK outside the solver
                    assert fk_residual(robot.tool_pose, s.q, target) <= FK_TOL
                np.testing.assert_allclose(ik.closest(a, q).q, q, atol=1e-9, rtol=0)
        # The lean call: the same numbers as arrays.
        qs, branch, error, singular = c.solve_arrays(target, phi, q_ref=q)
        sols = c.solve(target, phi, q_ref=q)
        assert qs.shape == (len(sols), 7) and branch.shape == (len(sols), 3) and branch.dtype == np.int64
        assert [tuple(b) for b in branch.tolist()] == [s.branch for s in sols] and singular is False
        np.testing.assert_array_equal(qs, np.array([s.q for s in sols]).reshape(-1, 7))
        np.testing.assert_array_equal(error, [s.error for s in sols])
    assert seen == {(s, e, w) for s in (1, -1) for e in (1, -1) for w in (1, -1)}
    assert dropped > 0  # the limits dropped some solutions: that case is exercised too


def test_c_matches_numpy_best_phi(robot, solvers):
    c, ref = solvers
    rng = np.random.default_rng(411)
    for q in random_q(rng, robot, 3):
        target = robot.tool_pose(q)
        for criterion in ik.CRITERIA:
            a, b = c.best_phi(target, criterion, q_ref=q), ref.best_phi(target, criterion, q_ref=q)
            assert a.branch == b.branch and a.phi == pytest.approx(b.phi, abs=1e-12)
            np.testing.assert_allclose(a.q, b.q, atol=1e-12, rtol=0)
            assert a.score == pytest.approx(b.score, rel=1e-12, abs=1e-12)
            assert fk_residual(robot.tool_pose, a.q, target) <= FK_TOL


@pytest.mark.parametrize("case", ["wrist+", "wrist-", "elbow", "shoulder", "shoulder-theta1", "near-wrist"])
def test_c_matches_numpy_at_singularities(robot, solvers, case):
    c, ref = solvers
    x = math.radians(35)
    q = {"wrist+": np.radians([20, -40, 70, -10, 35, 90, 60]), "wrist-": np.radians([20, -40, 70, -10, 35, -90, 60]),
         "elbow": np.radians([-30, -20, 0, 40, 20, 30, 10]),
         "near-wrist": np.radians([20, -40, 70, -10, 35, 90, 60]) + 1e-7 * np.eye(7)[5]}.get(
        case, np.array([0.6, -math.pi / 2 + x, -2 * x, x, 0.4, 0.9, -0.3]))
    target = robot.tool_pose(q)
    phi = ik.phi_of(q)
    theta1 = 0.7 if case == "shoulder-theta1" else None
    flags = {"wrist+": "wrist_singular", "wrist-": "wrist_singular", "elbow": "elbow_singular",
             "shoulder": "shoulder_singular", "shoulder-theta1": "shoulder_singular", "near-wrist": None}[case]
    for kwargs in ({"q_ref": q}, {"limits": False}, {"q_ref": q, "limits": False}):
        a = c.solve(target, phi, theta1=theta1, **kwargs)
        assert_same(a, ref.solve(target, phi, theta1=theta1, **kwargs), f"{case} {kwargs}", kwargs.get("q_ref"))
        check_solutions(robot.tool_pose, target, phi, a)
        if flags is not None:
            assert any(getattr(s, flags) for s in a), f"{case}: no solution flagged {flags}"
        else:
            assert not any(s.singular for s in a)
        if theta1 is not None:
            assert {round(float(wrap(s.q[0] - theta1)), 12) for s in a} <= {0.0, round(math.pi, 12)}
        _, _, _, singular = c.solve_arrays(target, phi, theta1=theta1, **kwargs)
        assert singular is case.startswith("shoulder")


def test_c_unreachable_errors_are_the_numpy_errors(robot, solvers):
    """Beyond the reach, and unreachable for this φ only: same message, same distances, through the C path."""
    c, ref = solvers
    far = np.eye(4)
    far[:3, :3] = np.array([[0, -0.8, 0.6], [1, 0, 0], [0, 0.6, 0.8]])
    far[:3, 3] = np.array([0, 0, 0.8]) + (1.2 + 0.5 + 0.2) * np.array([0.6, 0.0, 0.8])
    rng = np.random.default_rng(412)
    cases = [(far, 0.0), (far, -2.0)]
    for q in random_q(rng, robot, 30):
        target = robot.tool_pose(q)
        for phi in np.linspace(-np.pi, np.pi, 13)[:-1]:
            try:
                ref.solve(target, phi, limits=False)
            except ik.UnreachableError:
                cases.append((target, float(phi)))
    assert len(cases) > 10
    for target, phi in cases:
        errors = []
        for solver in (c, ref):
            with pytest.raises(ik.UnreachableError) as info:
                solver.solve(target, phi, limits=False)
            errors.append(info.value)
        with pytest.raises(ik.UnreachableError) as info:
            c.solve_arrays(target, phi)
        errors.append(info.value)
        first = errors[0]
        for e in errors[1:]:
            assert str(e) == str(first)
            assert e.phi == first.phi and e.wrist_excess == pytest.approx(first.wrist_excess, abs=1e-15)
            assert e.feasible_phi == first.feasible_phi
            assert e.excess.keys() == first.excess.keys()
            for k in e.excess:
                assert e.excess[k] == pytest.approx(first.excess[k], abs=1e-15)


def test_c_joint_limits(robot, solvers):
    """Some or all solutions outside the limits: the same survivors as the numpy path, [] / k = 0 when none."""
    c, ref = solvers
    rng = np.random.default_rng(414)
    none_within = 0
    for q in rng.uniform(-np.pi, np.pi, (400, 7)):  # beyond the ±170° limits of q2..q6 too
        target = robot.tool_pose(q)
        phi = ik.phi_of(q)
        a = c.solve(target, phi)
        assert_same(a, ref.solve(target, phi), f"{q!r}")
        for s in a:
            assert np.all(s.q >= robot.lower - 1e-12) and np.all(s.q <= robot.upper + 1e-12), s
        unlimited = c.solve(target, phi, limits=False)
        assert {s.branch for s in a} <= {s.branch for s in unlimited} and len(unlimited) in (4, 8)
        if not a:
            none_within += 1
            qs, branch, error, singular = c.solve_arrays(target, phi)
            assert qs.shape == (0, 7) and branch.shape == (0, 3) and error.shape == (0,) and singular is False
    assert none_within > 0


def test_c_argument_handling_matches_numpy(robot, solvers):
    """The glue's fast path takes float64 arrays; everything else is checked and converted in Python."""
    c, ref = solvers
    q = np.radians([10, -30, 60, -20, 30, 40, 50])
    target = robot.tool_pose(q)
    phi = ik.phi_of(q)
    expected = c.solve(target, phi, q_ref=q)
    variants = [
        (target.tolist(), phi, q), (np.asfortranarray(target), phi, q), (target.astype(np.longdouble), phi, q),
        (target, np.float64(phi), q.tolist()), (target, str(phi), q), (target, phi, q[::-1][::-1].copy()),
        (np.broadcast_to(target, (2, 4, 4))[0], phi, q),
    ]
    for t, p_, r in variants:
        a = c.solve(t, p_, q_ref=r)
        b = ref.solve(t, p_, q_ref=r)
        assert_same(a, b, f"{type(t)} {type(p_)} {type(r)}")
        if np.asarray(t).dtype == np.float64:
            assert_same(a, expected)
        assert c.solve_arrays(t, p_, q_ref=r)[0].shape == (len(a), 7)
    integer = np.array([[1, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 1], [0, 0, 0, 1]])  # int64: converted in Python
    a = c.solve(integer, 0.25, q_ref=q)
    assert a and [s.branch for s in a] == [s.branch for s in c.solve(integer.astype(float), 0.25, q_ref=q)]
    assert_same(a, ref.solve(integer, 0.25, q_ref=q))
    # Bad arguments: the numpy path's errors, by both solvers and the lean call.
    bent = target.copy()
    bent[0, 0] += 1e-6
    nan = target.copy()
    nan[1, 3] = np.nan
    bad = [((target[:3], 0.0), {}, ValueError, r"base_T_tool has shape \(3, 4\)"),
           ((bent, 0.0), {}, ValueError, "not a rigid transform"),
           ((nan, 0.0), {}, ValueError, "non-finite"),
           ((target.astype(complex), 0.0), {}, TypeError, "base_T_tool has dtype complex128"),
           ((target, "x"), {}, TypeError, "phi is 'x'"),
           ((target, math.inf), {}, ValueError, "phi is inf"),
           ((target, 0.9), {"q_ref": np.zeros(6)}, ValueError, r"q_ref has shape \(6,\)"),
           ((target, 0.9), {"q_ref": np.full(7, np.nan)}, ValueError, "q_ref has non-finite"),
           ((target, 0.9), {"theta1": math.nan}, ValueError, "theta1 is nan")]
    for args, kwargs, error, message in bad:
        for call in (c.solve, ref.solve, c.solve_arrays):
            with pytest.raises(error, match=message):
                call(*args, **kwargs)


def test_c_verification_failure_is_reported(robot, solvers, monkeypatch):
    """Status 2 from the C (a solution missed the target in FK) raises IKVerificationError naming it."""
    c, _ = solvers
    q = np.radians([10, -30, 60, -20, 30, 40, 50])
    target = robot.tool_pose(q)
    raw = c._c
    assert raw is not None

    def corrupted(*args):
        _, qs, branch, error, singular = raw(*args)
        error = error.copy()
        error[3] = 2e-9
        return 2, qs, branch, error, singular

    monkeypatch.setattr(c, "_c", corrupted)
    with pytest.raises(ik.IKVerificationError, match=r"branch \(1, -1, -1\).*misses base_T_tool by 2e-09"):
        c.solve(target, ik.phi_of(q))
    monkeypatch.undo()
    # verify=False: the C does not run FK and says so with NaN.
    _, _, error, _ = c.solve_arrays(target, ik.phi_of(q), limits=False, verify=False)
    assert len(error) == len(c.solve(target, ik.phi_of(q), limits=False)) > 0 and np.all(np.isnan(error))
    assert np.all(c.solve_arrays(target, ik.phi_of(q), limits=False)[2] <= FK_TOL)


def test_variant_arm_generated_c(derived):
    """The generated C for an arm with base and tool poses, offsets, mirrored twists and α7 = 30°, derived
    here: against the numpy reference of the same robot and against the numpy DH product of the model."""
    model = variant_model()
    robot = derived(model, kinematics_only=True)["c"]
    assert robot.manifest["ik_analytic"]
    c, ref = ik.AnalyticIK(robot), ik.AnalyticIK(robot, compiled=False)
    assert c.compiled

    def fk(q):
        return dh_forward(model, q)[1]

    rng = np.random.default_rng(413)
    found = 0
    for q in rng.uniform(-2.4, 2.4, (60, 7)):
        target = fk(q)
        phi = ik.phi_of(q)
        for kwargs in ({"q_ref": q, "limits": False}, {"q_ref": q}, {}):
            a = c.solve(target, phi, **kwargs)
            assert_same(a, ref.solve(target, phi, **kwargs), f"{q!r} {kwargs}", kwargs.get("q_ref"))
            if a:
                check_solutions(fk, target, phi, a, offset3=0.0, offset6=0.4)
        found += min(float(np.abs(wrap(s.q - q)).max()) for s in c.solve(target, phi, q_ref=q, limits=False)) < Q_TOL
    assert found == 60


def test_structure_check_at_derive_time(puma560_model, scara4_model, welding7_model):
    """Only welding7-type arms get <robot>_ik_analytic.c; the others (and parametric builds) get no file."""
    from dataclasses import replace

    from armgen.derive import analytic_ik

    assert analytic_ik.structure_error(welding7_model) is None
    assert "has 6 joints" in analytic_ik.structure_error(puma560_model)
    assert "has 4 joints" in analytic_ik.structure_error(scara4_model)
    joints = list(welding7_model.joints)
    joints[1] = replace(joints[1], d=0.05)
    assert "joint 2: d is 0.05" in analytic_ik.structure_error(replace(welding7_model, joints=tuple(joints)))
    joints = list(welding7_model.joints)
    joints[5] = replace(joints[5], alpha=0.0)
    assert "joint 6: |sin alpha|" in analytic_ik.structure_error(replace(welding7_model, joints=tuple(joints)))
    assert analytic_ik.template_context(replace(welding7_model, joints=tuple(joints))) is None
    for name in ("puma560", "scara4", "welding7_parametric", "welding7"):
        manifest = json.loads((GENERATED / name / "manifest.json").read_text())
        files = {p.name for p in (GENERATED / name).iterdir()}
        has = name == "welding7"
        assert manifest["ik_analytic"] is has
        assert (f"{name}_ik_analytic.c" in files) is has and (f"{name}_ik_analytic.h" in files) is has
        assert (f"{name}_ik_analytic.c" in manifest["files"]) is has
    parametric = rt.load("welding7_parametric", backend="c")
    assert not ik.AnalyticIK(parametric).compiled
    with pytest.raises(ValueError, match=r"compiled=True.*a parametric build"):
        ik.AnalyticIK(parametric, compiled=True)
    with pytest.raises(ValueError, match=r"compiled=True.*no robot"):
        ik.AnalyticIK(geometry=ik.Geometry.from_manifest(parametric.manifest), compiled=True)
    with pytest.raises(TypeError, match=r"give a loaded Robot .* or a geometry"):
        ik.AnalyticIK(None)


def test_casadi_backend_uses_the_numpy_path():
    robot = rt.load("welding7", backend="casadi")
    solver = ik.AnalyticIK(robot)
    assert not solver.compiled
    with pytest.raises(ValueError, match="backend 'casadi'"):
        ik.AnalyticIK(robot, compiled=True)
    q = np.radians([10, -30, 60, -20, 30, 40, 50])
    target = robot.tool_pose(q)
    qs, branch, error, singular = solver.solve_arrays(target, ik.phi_of(q), q_ref=q)
    sols = solver.solve(target, ik.phi_of(q), q_ref=q)
    assert qs.shape == (len(sols), 7) and branch.shape == (len(sols), 3) and not singular
    assert [tuple(b) for b in branch.tolist()] == [s.branch for s in sols]
    assert np.abs(qs - q).max(axis=1).min() < 1e-9 and np.all(error <= FK_TOL)
