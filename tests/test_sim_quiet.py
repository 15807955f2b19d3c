"""Issue 15: the physical sensor and estimator (quiet torques, same tracking) and honest saturation status."""

from __future__ import annotations

import numpy as np
import pytest
from armgen.runtime import sim

HOME = np.radians([0.0, -30.0, 60.0, -30.0, 45.0, 30.0, 0.0])
SHIPPED = sim.load_control(sim.__file__.rsplit("/", 1)[0] + "/controls/welding7.toml")


@pytest.fixture(scope="module")
def robot(welding7):
    return welding7["c"]


@pytest.fixture(scope="module")
def shipped_runs(robot) -> dict[float, sim.SimResult]:
    """The shipped control file at both of the report's rates (5 kHz physics), 3 s of its smooth reference."""
    out = {}
    for rate in sim.REPORT_RATES:
        config = SHIPPED.with_(control_rate=rate, physics_rate=5000.0)
        _, q, qd, qdd = sim.reference(robot, config, 3.0)
        out[rate] = sim.simulate(robot, config, q, qd, qdd)
    return out


def test_shipped_file_is_the_default_config() -> None:
    """The demo runs ControlConfig() (welding.execution): it must be the shipped file's physics."""
    assert SHIPPED.with_(physics_rate=None) == sim.ControlConfig()
    assert SHIPPED.kalman == "driven" and SHIPPED.kalman_accel_psd is None, "derived process noise"
    assert SHIPPED.encoder_resolution == pytest.approx(2 * np.pi / 2**20, rel=1e-15)


@pytest.mark.parametrize("rate", sim.REPORT_RATES)
def test_torque_noise_below_1_percent_of_effort_with_the_shipped_file(robot, shipped_runs, rate: float) -> None:
    """Was 8.9 / 13.1 / 8.8 / 3.4 % on joints 1-4 at 5 kHz (encoder 1e-4 rad, constant-velocity filter, 10)."""
    result = shipped_runs[rate]
    assert result.status == "ok", result.status_line()
    effort = np.array([j.effort for j in robot.joints])
    noise = sim.torque_noise(result)
    assert np.all(noise <= sim.NOISE_LIMIT * effort), noise / effort
    summary = sim.summary_dict(result, robot=robot)
    assert summary["joints"]["q2"]["torque_noise"] == pytest.approx(noise[1], rel=1e-12)
    assert summary["status_line"] == "ok" and summary["limits_hit"] == {}


def test_the_old_estimator_was_noisy_and_the_figure_sees_it(robot) -> None:
    """The same figure on the configuration before issue 15: far above 1 % (regression guard of the figure)."""
    config = sim.ControlConfig(kalman="constant-velocity", encoder_std=1e-4, encoder_resolution=0.0,
                               kalman_accel_psd=10.0, torque_bandwidth=0.0)
    _, q, qd, qdd = sim.reference(robot, config, 1.5)
    result = sim.simulate(robot, config, q, qd, qdd)
    noise = sim.torque_noise(result)
    assert noise[1] > 0.05 * 400.0


def test_tracking_kept_and_the_lower_rate_tracks_worse(shipped_runs) -> None:
    low, high = sim.REPORT_RATES
    e = {r: np.abs(res.q - res.q_ref)[res.t >= sim.SETTLE] for r, res in shipped_runs.items()}
    assert np.max(e[high]) < 0.1e-3, "5 kHz: max joint error well under 0.1 mrad (0.14 mrad before)"
    assert np.sqrt(np.mean(e[low] ** 2)) > 3 * np.sqrt(np.mean(e[high] ** 2)), "the report's point"
    for res in shipped_runs.values():
        est = np.sqrt(np.mean((res.q_est - res.q) ** 2, axis=0))
        meas = np.sqrt(np.mean((res.q_meas - res.q) ** 2, axis=0))
        assert np.all(est < meas), "the filter beats the raw encoder on every joint"


def test_encoder_readings_are_whole_counts(robot, shipped_runs) -> None:
    result = shipped_runs[5000.0]
    counts = result.q_meas / SHIPPED.encoder_resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    noise = result.q_meas - result.q
    expected = np.sqrt(SHIPPED.encoder_std**2 + SHIPPED.encoder_resolution**2 / 12)
    assert np.std(noise) == pytest.approx(expected, rel=0.03)


def test_same_seed_same_run_with_counts_and_lag(robot) -> None:
    config = sim.ControlConfig(control_rate=1000.0, physics_rate=5000.0, disturbance_std=(0.5,) * 4 + (0.01,) * 3,
                               seed=7)
    _, q, qd, qdd = sim.reference(robot, config, 0.5)
    a, b = sim.simulate(robot, config, q, qd, qdd), sim.simulate(robot, config, q, qd, qdd)
    for name in ("q", "qd", "q_est", "qd_est", "q_meas", "tau"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    c = sim.simulate(robot, config.with_(seed=8), q, qd, qdd)
    assert not np.array_equal(a.q_meas, c.q_meas)


def _kalman_numpy(y: np.ndarray, u: np.ndarray, T: float, psd: float, r: float, x0: tuple[float, float]):
    """An independent [q, qd] Kalman filter (matrix form): update with y[k], then predict with input u[k]."""
    F = np.array([[1.0, T], [0.0, 1.0]])
    B = np.array([0.5 * T * T, T])
    Q = psd * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    H = np.array([[1.0, 0.0]])
    x = np.array(x0, dtype=float)
    P = np.diag([r + 1e-12, 1.0])
    est = np.empty((len(y), 2))
    gains = np.empty((len(y), 2))
    for k in range(len(y)):
        S = (H @ P @ H.T)[0, 0] + r
        K = (P @ H.T)[:, 0] / S
        x = x + K * (y[k] - x[0])
        P = P - np.outer(K, H @ P)
        est[k], gains[k] = x, K
        x = F @ x + B * u[k]
        P = F @ P @ F.T + Q
    return est, gains


def _riccati_fixed_point(F: np.ndarray, Q: np.ndarray, r: float) -> np.ndarray:
    """The prior covariance P = F (P - P h hᵀ P / (hᵀ P h + r)) Fᵀ + Q, h = (1, 0), iterated from Q until it
    stops changing (the discrete algebraic Riccati equation's stabilising solution)."""
    P = Q.copy()
    for _ in range(1_000_000):
        k = P[:, 0] / (P[0, 0] + r)
        new = F @ (P - np.outer(k, P[0, :])) @ F.T + Q
        if np.allclose(new, P, rtol=1e-15, atol=0.0):
            return new
        P = new
    raise AssertionError("the Riccati recursion did not converge")


def test_driven_filter_matches_an_independent_kalman_filter_and_its_riccati_gain(robot) -> None:
    """The loop's driven filter on its own measurement sequence, against a numpy filter fed the same readings and
    the same input (PID: the forward dynamics of the applied torque on the estimate), and its steady-state gain
    against the fixed point of the discrete Riccati recursion (iterated to convergence in numpy; SciPy is no
    dependency)."""
    T, psd = 1e-3, 1e-3
    config = sim.ControlConfig(controller="pid", control_rate=1000.0, kalman="driven", encoder_std=1e-5,
                               encoder_resolution=0.0, kalman_accel_psd=psd, torque_bandwidth=0.0, seed=2)
    _, q, qd, qdd = sim.reference(robot, config, 2.0)
    result = sim.simulate(robot, config, q, qd, qdd)
    u = robot.forward_dynamics(result.q_est, result.qd_est, result.tau)
    r = float(sim.measurement_variance(config, 7)[0])
    F = np.array([[1.0, T], [0.0, 1.0]])
    Q = psd * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    P = _riccati_fixed_point(F, Q, r)  # the prior's covariance
    steady = P[:, 0] / (P[0, 0] + r)
    for i in range(7):
        est, gains = _kalman_numpy(result.q_meas[:, i], u[:, i], T, psd, r, (q[0, i], qd[0, i]))
        np.testing.assert_allclose(est[:, 0], result.q_est[:, i], rtol=0, atol=1e-9, err_msg=f"q, joint {i + 1}")
        np.testing.assert_allclose(est[:, 1], result.qd_est[:, i], rtol=0, atol=1e-6, err_msg=f"qd, joint {i + 1}")
        np.testing.assert_allclose(gains[-1], steady, rtol=1e-6)


def test_process_noise_follows_the_disturbance(robot) -> None:
    """Derived, not by hand: a disturbance sigma [N·m] gives sigma^2 h (D^-1)^2 on top of the model's error."""
    n = 7
    qdd = np.zeros((10, n))
    quiet = sim.process_noise(robot, sim.ControlConfig(), HOME, qdd, 2e-4, 2e-4)
    sigma = 2.0
    loud = sim.process_noise(robot, sim.ControlConfig(disturbance_std=sigma), HOME, qdd, 2e-4, 2e-4)
    inverse = np.linalg.inv(robot.mass_matrix(HOME))
    np.testing.assert_allclose(loud, np.maximum((inverse**2).sum(axis=1) * sigma**2 * 2e-4, quiet), rtol=1e-12)
    floor = sim.measurement_variance(sim.ControlConfig(), n) * 2e-4 * (2 * np.pi) ** 4
    np.testing.assert_allclose(quiet, floor, rtol=1e-12), "a still reference: the 1 Hz floor"
    assert np.array_equal(sim.process_noise(robot, sim.ControlConfig(kalman_accel_psd=3.0), HOME, qdd, 1, 1),
                          np.full(n, 3.0))


def test_forced_saturation_is_reported_not_ok(robot) -> None:
    """Joint 2's effort limit was hit (peak 400 N·m) with the summary saying "status ok"."""
    config = sim.ControlConfig(control_rate=1000.0, physics_rate=5000.0)
    _, q, qd, qdd = sim.reference(robot, config, 1.0)
    low = robot.joints[1].effort
    plain = sim.simulate(robot, config, q, qd, qdd)
    assert plain.status == "ok" and plain.status_line() == "ok"
    # start joint 2 0.05 rad off its reference: computed torque asks D22 Kp 0.05 ~ 900 N·m, clipped to 400
    start = q[0].copy()
    start[1] -= 0.05
    clipped = sim.simulate(robot, config, q, qd, qdd, q0=start)
    assert clipped.status == "saturated" and clipped.ran_to_end
    hits = clipped.limits_hit
    at_limit = np.abs(clipped.tau) >= np.array([j.effort for j in robot.joints])
    assert [h.effort_samples for h in hits] == at_limit.sum(axis=0).tolist()
    assert hits[1].effort_samples > 0 and np.all(np.abs(clipped.tau[:, 1]) <= low)
    line = clipped.status_line()
    ms = hits[1].effort_samples  # 1 kHz: one sample per ms
    assert line.startswith("saturated: ") and f"q2 for {ms:.3g} ms at t = 0.000 s" in line, line
    assert sim.summary_dict(clipped, settle=0.0, robot=robot)["limits_hit"]["q2"]["effort_samples"] == ms
    first = int(np.argmax(at_limit[:, 1]))
    assert hits[1].effort_first_s == pytest.approx(clipped.t[first])


def test_saturation_and_velocity_counts_without_clipping(robot) -> None:
    """saturate = false: the commands cross the limit unclipped and are still counted; a fast start crosses the
    velocity limit; both are in the status, the summary and its JSON."""
    config = sim.ControlConfig(control_rate=1000.0, saturate=False, check_limits=False)
    _, q, qd, qdd = sim.reference(robot, config, 0.3)
    start = np.zeros(7)
    start[4] = 8.0  # rad/s, above q5's 360 deg/s limit
    result = sim.simulate(robot, config, q, qd, qdd, qd0=start)
    assert result.status == "saturated"
    hit = result.limits_hit[4]
    assert hit.velocity_samples >= 1 and hit.velocity_first_s == 0.0
    over = np.abs(result.qd[:, 4]) >= robot.joints[4].velocity
    assert hit.velocity_samples == int(over.sum())
    effort = np.array([j.effort for j in robot.joints])
    crossed = np.abs(result.tau) >= effort
    assert [h.effort_samples for h in result.limits_hit] == crossed.sum(axis=0).tolist()
    if crossed.any():
        assert np.max(np.abs(result.tau) - effort) > 0, "not clipped"
    summary = sim.summary_dict(result, settle=0.0, robot=robot)
    assert summary["status"] == "saturated" and "velocity limit: q5 for" in summary["status_line"]
    assert summary["limits_hit"]["q5"]["velocity_samples"] == hit.velocity_samples
    assert "status saturated" not in sim.describe(result, robot) and "velocity limit: q5" in sim.describe(result)
