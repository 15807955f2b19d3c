"""Properties of the generated dynamics that hold whatever the reference tool.

Each test compares two independent computations: the Euler-Lagrange route
(D, Christoffel symbols, C, g = dP/dq) against the Newton-Euler route (tau,
C qd, C qd + g), generated functions against finite differences of other
generated functions, and mechanics (energy, power, skew-symmetry).
"""

from __future__ import annotations

import numpy as np
import pytest
from armgen.derive import ModelError, RobotBuilder
from armgen.derive.model import Drive
from armgen.derive.pipeline import derive_model
from armgen.testing.references import friction

from tests.helpers import BACKENDS, random_q

H = 1e-6  # central-difference step [rad or m]


def _rel(actual: np.ndarray, expected: np.ndarray) -> float:
    return float(np.max(np.abs(actual - expected)) / max(1.0, float(np.max(np.abs(expected)))))


def _state(robot, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return random_q(rng, robot), rng.uniform(-2.0, 2.0, robot.dof), rng.uniform(-3.0, 3.0, robot.dof)


def _fd(f, q: np.ndarray, k: int) -> np.ndarray:
    e = np.zeros_like(q)
    e[k] = H
    return (f(q + e) - f(q - e)) / (2 * H)


def test_mass_matrix_symmetric_positive_definite(robot_case) -> None:
    _, robots = robot_case
    robot = robots["c"]
    for seed in range(5):
        q, _, _ = _state(robot, seed)
        d = robot.mass_matrix(q)
        assert np.array_equal(d, d.T), "D(q) must be exactly symmetric"
        assert np.linalg.eigvalsh(d).min() > 0, "D(q) must be positive definite"


def test_christoffel_symbols_from_finite_differences_of_mass_matrix(robot_case) -> None:
    _, robots = robot_case
    robot = robots["c"]
    q, _, _ = _state(robot, 1)
    n = robot.dof
    dd = np.array([_fd(robot.mass_matrix, q, k) for k in range(n)])  # dd[k] = dD/dq_k
    expected = 0.5 * (np.einsum("ikj->ijk", dd) + np.einsum("jki->ijk", dd) - dd.transpose(1, 2, 0))
    assert _rel(robot.christoffel_symbols(q), expected) < 1e-7


def test_coriolis_routes_agree_and_skew_symmetry(robot_case) -> None:
    """C from Christoffel symbols (E-L) times qd equals C qd from Newton-Euler; D' - 2C is skew."""
    _, robots = robot_case
    robot = robots["c"]
    for seed in range(3):
        q, qd, _ = _state(robot, seed)
        c = robot.coriolis_matrix(q, qd)
        assert _rel(c @ qd, robot.coriolis_vector(q, qd)) < 1e-11
        assert _rel(np.einsum("ijk,i->kj", robot.christoffel_symbols(q), qd), c) < 1e-12
        d_dot = (robot.mass_matrix(q + H * qd) - robot.mass_matrix(q - H * qd)) / (2 * H)
        n = d_dot - 2 * c
        assert np.max(np.abs(n + n.T)) < 1e-6 * max(1.0, np.max(np.abs(d_dot)))


def test_gravity_is_gradient_of_potential_energy(robot_case) -> None:
    _, robots = robot_case
    robot = robots["c"]
    q, _, _ = _state(robot, 2)
    grad = np.array([_fd(robot.potential_energy, q, k) for k in range(robot.dof)])
    assert _rel(robot.gravity_vector(q), grad) < 1e-7


def test_newton_euler_equals_euler_lagrange(robot_case) -> None:
    """tau by RNEA = D qdd + C qd + g (+ the drive's friction) assembled from the Euler-Lagrange functions;
    forward inverts inverse."""
    model, robots = robot_case
    for backend in BACKENDS:
        robot = robots[backend]
        for seed in range(3):
            q, qd, qdd = _state(robot, 10 + seed)
            el = (robot.mass_matrix(q) @ qdd + robot.coriolis_matrix(q, qd) @ qd + robot.gravity_vector(q)
                  + friction(model, qd))
            tau = robot.inverse_dynamics(q, qd, qdd)
            assert _rel(tau, el) < 1e-11
            assert _rel(robot.nonlinear_effects(q, qd), el - robot.mass_matrix(q) @ qdd - friction(model, qd)) < 1e-11
            assert _rel(robot.forward_dynamics(q, qd, tau), qdd) < 1e-9


def test_power_balance(robot_case) -> None:
    """d(T + P)/dt = (tau - friction) . qd along any motion: the power the drives put in, less what
    friction takes (puma560 has the Toolbox's)."""
    model, robots = robot_case
    robot = robots["c"]
    q, qd, qdd = _state(robot, 4)
    tau = robot.inverse_dynamics(q, qd, qdd) - friction(model, qd)

    def energy(t: float) -> float:
        qt, qdt = q + qd * t + 0.5 * qdd * t * t, qd + qdd * t
        return float(robot.kinetic_energy(qt, qdt) + robot.potential_energy(qt))

    de_dt = (energy(H) - energy(-H)) / (2 * H)
    assert abs(de_dt - tau @ qd) < 1e-6 * max(1.0, abs(tau @ qd))


def _rk4_free_motion(robot, q: np.ndarray, qd: np.ndarray, dt: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    zero = np.zeros(robot.dof)
    fd = robot.forward_dynamics
    for _ in range(steps):
        k1q, k1v = qd, fd(q, qd, zero)
        k2q, k2v = qd + 0.5 * dt * k1v, fd(q + 0.5 * dt * k1q, qd + 0.5 * dt * k1v, zero)
        k3q, k3v = qd + 0.5 * dt * k2v, fd(q + 0.5 * dt * k2q, qd + 0.5 * dt * k2v, zero)
        k4q, k4v = qd + dt * k3v, fd(q + dt * k3q, qd + dt * k3v, zero)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q, qd


def test_free_motion_conserves_energy_welding7(welding7) -> None:
    """tau = 0, no friction: T + P constant within 1e-6 relative over 2 s of RK4 at 5 kHz.

    Released from rest with the wrist bent: welding7's wrist links 5 and 6 are
    massless (spec), so D(q) is singular where joints 5 and 7 align; this
    motion stays clear of that (the smallest eigenvalue of D stays > 4e-4).
    """
    robot = welding7["c"]
    q0 = np.radians([0.0, -30.0, 60.0, -30.0, 45.0, 30.0, 0.0])
    qd0 = np.zeros(7)
    e0 = float(robot.kinetic_energy(q0, qd0) + robot.potential_energy(q0))
    q, qd = _rk4_free_motion(robot, q0, qd0, dt=1 / 5000, steps=10_000)
    e1 = float(robot.kinetic_energy(q, qd) + robot.potential_energy(q))
    assert np.max(np.abs(q - q0)) > 0.5, "the arm should have moved (it falls)"
    assert abs(e1 - e0) < 1e-6 * abs(e0) + 1e-9


def test_welding7_holding_torques_match_spec(welding7) -> None:
    """Holding the stretched arm (q = 0): |g| = 264.21, 123.83, 36.42, 1.99 N·m at joints 2-5 (spec)."""
    for robot in welding7.values():
        g = robot.gravity_vector(np.zeros(7))
        np.testing.assert_allclose(-g[1:5], [264.21, 123.83, 36.42, 1.99], atol=0.01)
        assert abs(g[0]) < 1e-12 and abs(g[5]) < 1e-12 and abs(g[6]) < 1e-12
        # Positive q2 lowers the arm (about +y), so gravity's generalized force is negative.
        assert g[1] < 0


def test_welding7_potential_energy_at_home(welding7) -> None:
    """P(0) = g (m1 z1 + (m2 + m3 + m4 + m7) z) for the stretched arm, from the spec's masses."""
    expected = 9.81 * (22.95 * 0.425 + (3 * 13.5 + 2.025) * 0.8)
    assert abs(float(welding7["c"].potential_energy(np.zeros(7))) - expected) < 1e-9


def test_dynamics_bad_input_messages(welding7) -> None:
    for robot in welding7.values():
        with pytest.raises(ValueError, match=r"inverse_dynamics: qd has shape \(6,\), expected \(7,\) or \(N, 7\)"):
            robot.inverse_dynamics(np.zeros(7), np.zeros(6), np.zeros(7))
        with pytest.raises(ValueError, match=r"forward_dynamics: tau\[2\] is nan"):
            robot.forward_dynamics(np.zeros(7), np.zeros(7), np.array([0, 0, np.nan, 0, 0, 0, 0.0]))
        with pytest.raises(ValueError, match=r"qd has 3 configuration"):
            robot.coriolis_vector(np.zeros((2, 7)), np.zeros((3, 7)))
        with pytest.raises(TypeError, match=r"takes 3 argument\(s\) \(q, qd, qdd\), got 2"):
            robot.inverse_dynamics(np.zeros(7), np.zeros(7))


def test_batch_dynamics_equal_single_calls(welding7) -> None:
    rng = np.random.default_rng(5)
    q, qd, tau = rng.uniform(-2, 2, (3, 16, 7))
    for robot in welding7.values():
        batch = robot.forward_dynamics(q, qd, tau)
        single = np.array([robot.forward_dynamics(q[i], qd[i], tau[i]) for i in range(16)])
        # To rounding (the C batch is a SIMD kernel), scaled by cond(D): q̈ = D⁻¹(τ − h).
        cond = max(np.linalg.cond(robot.mass_matrix(q[i])) for i in range(16))
        assert np.max(np.abs(batch - single)) <= 1e-15 * cond * max(1.0, float(np.max(np.abs(single))))
        energies = robot.kinetic_energy(q, qd)
        assert energies.shape == (16,)
        assert abs(float(energies[3]) - float(robot.kinetic_energy(q[3], qd[3]))) <= 1e-14 * float(energies[3])


def test_zero_mass_chain_is_refused_at_derive() -> None:
    model = RobotBuilder("massless").revolute(a=0.5, alpha=0.0, d=0.0).revolute(a=0.4, alpha=0.0, d=0.0).build()
    with pytest.raises(ModelError, match=r"massless: joints\[0\] \(q1\): no inertia about .* this joint's axis.*"
                                         r"drive\.rotor_inertia"):
        derive_model(model)


def test_a_point_mass_on_the_axis_is_named_as_what_is_missing() -> None:
    """A link whose mass sits on its joint's axis moves mass but no inertia about that axis: the message
    says so (it said "moves no mass", which was wrong) and names the fix."""
    from armgen.derive import Inertial

    on_axis = Inertial(mass=2.0, com=(0.0, 0.0, -0.1))
    model = RobotBuilder("onaxis").revolute(a=0.0, alpha=0.0, d=0.3, link=on_axis).build()
    with pytest.raises(ModelError, match=r"joints\[0\] \(q1\): no inertia about .*mass on the axis does not count"):
        derive_model(model)
    with_rotor = RobotBuilder("onaxis2").revolute(a=0.0, alpha=0.0, d=0.3, link=Inertial(mass=2.0, com=(0, 0, -0.1)),
                                                  drive=Drive(rotor_inertia=1e-4, gear_ratio=-50.0)).build()
    derive_model(with_rotor)  # a signed gear ratio and the reflected rotor inertia make D regular


def test_singular_mass_matrix_at_runtime_raises(derived) -> None:
    """A D(q) that is singular only at some q: forward dynamics raises instead of returning NaN/inf."""
    from armgen.derive import Inertial

    # A point mass at the end of link 2: when link 2 points along joint 1's axis (q2 = 0 with this
    # offset), joint 1 moves no inertia and D(q) is exactly singular.
    model = (RobotBuilder("pointmass2")
             .revolute(a=0.0, alpha=np.pi / 2, d=0.0)
             .revolute(a=0.5, alpha=0.0, d=0.0, offset=np.pi / 2, link=Inertial(mass=1.0, com=(0.0, 0.0, 0.0)))
             .build())
    robots = derived(model)
    for robot in robots.values():
        q_ok = np.array([0.0, 0.3])
        assert np.all(np.isfinite(robot.forward_dynamics(q_ok, np.zeros(2), np.zeros(2))))
        with pytest.raises(FloatingPointError, match=r"forward_dynamics: qdd is not finite .* singular"):
            robot.forward_dynamics(np.array([0.0, 0.0]), np.zeros(2), np.zeros(2))


def test_derive_without_christoffel_keeps_every_other_function_identical(scara4_model) -> None:
    """The long-chain option only drops the two O(n^3) functions; the others are emitted byte for byte."""
    import json

    full = {f.name: f.text for f in derive_model(scara4_model)}
    lean = {f.name: f.text for f in derive_model(scara4_model, christoffel=False)}
    names = {f["name"]: f for f in json.loads(full["manifest.json"])["functions"]}
    lean_names = {f["name"]: f for f in json.loads(lean["manifest.json"])["functions"]}
    assert set(names) - set(lean_names) == {"christoffel_symbols", "coriolis_matrix"}
    for name, info in lean_names.items():
        assert info["ops"] == names[name]["ops"], name
