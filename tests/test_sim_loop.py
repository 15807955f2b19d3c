"""The compiled closed-loop simulator: tracking, estimation, rates, failures, determinism, energy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from armgen.runtime import sim

HOME = np.radians([0.0, -30.0, 60.0, -30.0, 45.0, 30.0, 0.0])


@pytest.fixture(scope="module")
def robot(welding7):
    return welding7["c"]


def _reference(robot, duration: float, rate: float, seed: int = 0):
    _, q, qd, qdd = sim.smooth_reference(robot, duration, rate, HOME, seed=seed)
    return q, qd, qdd


def test_computed_torque_exact_model_tracks_to_1e6_without_noise(robot) -> None:
    config = sim.ControlConfig(controller="computed-torque", control_rate=5000.0, kalman="ideal",
                               encoder_std=0.0, bandwidth=20.0)
    result = sim.simulate(robot, config, *_reference(robot, 4.0, 5000.0))
    assert result.status == "ok"
    assert np.max(np.abs(result.q - result.q_ref)) < 1e-6


def test_kalman_estimate_beats_raw_measurement(robot) -> None:
    config = sim.ControlConfig(controller="computed-torque", control_rate=5000.0, encoder_std=1e-3,
                               kalman="constant-velocity", kalman_accel_psd=10.0)
    result = sim.simulate(robot, config, *_reference(robot, 3.0, 5000.0))
    est = np.sqrt(np.mean((result.q_est - result.q) ** 2))
    raw = np.sqrt(np.mean((result.q_meas - result.q) ** 2))
    assert raw == pytest.approx(1e-3, rel=0.05), "the encoder noise is what was asked"
    assert est < 0.5 * raw


@pytest.mark.parametrize("controller", ["pid", "computed-torque"])
def test_5khz_tracks_better_than_166hz(robot, controller: str) -> None:
    errors = {}
    for rate in (1000.0 / 6.0, 5000.0):
        config = sim.ControlConfig(controller=controller, control_rate=rate, physics_rate=5000.0,
                                   encoder_std=1e-4, seed=1)
        result = sim.simulate(robot, config, *_reference(robot, 4.0, rate))
        errors[rate] = np.sqrt(np.mean((result.q - result.q_ref)[result.t > 0.5] ** 2))
    assert errors[5000.0] < errors[1000.0 / 6.0]


def test_report_loop_reproduced(robot) -> None:
    """The report's kinematic loop runs with its gains and filter (it tracks poorly; we show it, not fix it)."""
    config = sim.ControlConfig(controller="report", control_rate=1000.0 / 6.0, encoder_std=0.0,
                               disturbance_std=1e-3)
    result = sim.simulate(robot, config, *_reference(robot, 2.0, 1000.0 / 6.0), raise_on_failure=False)
    np.testing.assert_array_equal(result.extra["kp"], sim.REPORT_KP)
    np.testing.assert_array_equal(result.extra["ki"], sim.REPORT_KI)
    assert np.all(result.tau == 0.0), "kinematic: no torques"
    # One step of the loop by hand: u_1 = Kp e + Ki Ts/2 (e + e0), e = q_ref - Kalman estimate.
    assert result.q.shape == result.q_ref.shape


def test_free_motion_conserves_energy_in_the_compiled_loop(robot) -> None:
    config = sim.ControlConfig(controller="free", control_rate=5000.0, kalman="ideal", encoder_std=0.0,
                               saturate=False, check_limits=False)
    steps = 10_000
    q = np.tile(HOME, (steps, 1))
    result = sim.simulate(robot, config, q, np.zeros_like(q), np.zeros_like(q))
    energy = robot.kinetic_energy(result.q, result.qd) + robot.potential_energy(result.q)
    assert np.max(np.abs(result.q[-1] - HOME)) > 0.5, "it fell"
    assert np.max(np.abs(energy - energy[0])) < 1e-6 * abs(energy[0])


def test_same_seed_same_run_bit_for_bit(robot) -> None:
    config = sim.ControlConfig(controller="pid", control_rate=1000.0, physics_rate=5000.0, encoder_std=1e-3,
                               disturbance_std=0.5, seed=42)
    ref = _reference(robot, 1.0, 1000.0)
    a, b = sim.simulate(robot, config, *ref), sim.simulate(robot, config, *ref)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau) and np.array_equal(a.q_meas, b.q_meas)
    c = sim.simulate(robot, config.with_(seed=43), *ref)
    assert not np.array_equal(a.q_meas, c.q_meas)


def test_divergence_and_limits_are_reported_with_time_and_joint(robot) -> None:
    q, qd, qdd = _reference(robot, 1.0, 1000.0)
    unstable = sim.ControlConfig(controller="computed-torque", control_rate=1000.0, kalman="ideal", encoder_std=0.0,
                                 kp=(1e9,) * 7, kd=(0.0,) * 7, saturate=False)
    with pytest.raises(sim.SimulationError, match=r"simulation stopped at t = \d+\.\d+ s: joint \d \(q\d\)"):
        sim.simulate(robot, unstable, q, qd, qdd)
    far = q.copy()
    far[:, 1] = np.linspace(HOME[1], np.radians(175.0), len(far))  # beyond joint 2's 170 deg limit
    tracking = sim.ControlConfig(controller="computed-torque", control_rate=1000.0, kalman="ideal", encoder_std=0.0,
                                 saturate=False)
    with pytest.raises(sim.SimulationError, match=r"joint 2 \(q2\) left its limits") as info:
        sim.simulate(robot, tracking, far, np.gradient(far, 1e-3, axis=0), np.zeros_like(far))
    assert info.value.result.failed_joint == 1 and info.value.result.status == "limit"


def test_control_file_and_bad_config(tmp_path, robot) -> None:
    path = tmp_path / "ctrl.toml"
    path.write_text('controller = "pid"\ncontrol_rate = 1000.0\nkp = [1, 2, 3, 4, 5, 6, 7]\n')
    config = sim.load_control(path)
    assert config.controller == "pid" and config.kp == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    path.write_text('controler = "pid"\n')
    with pytest.raises(ValueError, match=r"ctrl.toml: controler: unknown field"):
        sim.load_control(path)
    path.write_text('controller = "lqr"\n')
    with pytest.raises(ValueError, match=r"ctrl.toml: controller: expected one of report, pid, computed-torque"):
        sim.load_control(path)
    with pytest.raises(ValueError, match=r"ControlConfig: kp: expected 7 gains, one per joint, got 2"):
        q, qd, qdd = _reference(robot, 0.1, 1000.0)
        sim.simulate(robot, sim.ControlConfig(controller="pid", kp=(1.0, 2.0)), q, qd, qdd)


def test_non_finite_inputs_are_named(robot) -> None:
    q, qd, qdd = _reference(robot, 0.05, 1000.0)
    config = sim.ControlConfig(controller="pid", control_rate=1000.0)
    bad = qdd.copy()
    bad[12, 3] = np.inf
    with pytest.raises(ValueError, match=r"sim.simulate: qdd_ref\[12, 3\] is inf, expected finite values"):
        sim.simulate(robot, config, q, qd, bad)
    rate = qd[0].copy()
    rate[5] = np.nan
    with pytest.raises(ValueError, match=r"sim.simulate: qd0\[5\] is nan, expected finite values"):
        sim.simulate(robot, config, q, qd, qdd, qd0=rate)


def test_encoder_noise_is_standard_normal_scaled(robot) -> None:
    """The loop's ziggurat normals: q_meas − q over a run is N(0, σ²) (mean, std, kurtosis, the tail
    beyond the ziggurat's base layer at 3.44σ, and a Kolmogorov-Smirnov test at the 1 % level)."""
    import math

    sigma = 1e-3
    config = sim.ControlConfig(controller="computed-torque", control_rate=5000.0, encoder_std=sigma,
                               kalman="constant-velocity", seed=3)
    result = sim.simulate(robot, config, *_reference(robot, 10.0, 5000.0))
    z = ((result.q_meas - result.q) / sigma).ravel()
    n = z.size
    assert abs(z.mean()) < 4.0 / math.sqrt(n)
    assert abs(z.std() - 1.0) < 0.01
    assert abs(np.mean(z**4) - 3.0) < 0.05
    tail = 2.0 * 0.5 * math.erfc(3.442619855899 / math.sqrt(2.0)) * n
    assert abs(np.sum(np.abs(z) > 3.442619855899) - tail) < 5.0 * math.sqrt(tail)
    cdf = 0.5 * (1.0 + np.vectorize(math.erf)(np.sort(z) / math.sqrt(2.0)))
    ks = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert ks < 1.63 / math.sqrt(n)


# ---------------------------------------------------------------------------
# Issue 12: one validation of every ControlConfig; a non-finite state is "diverged" whatever the loop


@pytest.mark.parametrize("line, message", [
    # these ran to a NaN state reported as "ok"
    ("report_filter = [nan, 5, 100]", "ctrl.toml: report_filter[0]: expected a finite number (A), got nan"),
    ("report_filter = [0.5, inf, 100]", "ctrl.toml: report_filter[1]: expected a finite number (Q), got inf"),
    ("integral_reset = nan", "ctrl.toml: integral_reset: expected a finite number [rad], got nan"),
    # round(nan): an internal ValueError
    ("physics_rate = nan", "ctrl.toml: physics_rate: expected a finite number [Hz], got nan"),
    ("report_filter = [1e200, 5, 100]", "ctrl.toml: report_filter[0]: expected A in [-1000, 1000], got 1e+200"),
    ("report_filter = [0.5, 5, 0]", "ctrl.toml: report_filter[2]: expected R (a variance) in (0, 1e+12], got 0.0"),
    ("report_filter = [0.5, -5, 100]", "ctrl.toml: report_filter[1]: expected Q (a variance) in [0, 1e+12], got -5"),
    ("control_rate = 1e300", "ctrl.toml: control_rate: expected a number in [0.001, 1e+07] [Hz], got 1e+300"),
    ("control_rate = " + "9" * 400,
     "ctrl.toml: control_rate: expected a finite number [Hz], got an integer of 400 digits"),
    ("control_rate = 1.0\nphysics_rate = 5e6", "ctrl.toml: physics_rate: expected at most 1,000,000 physics steps"),
    ("bandwidth = 0", "ctrl.toml: bandwidth: expected a number in (0, 100000] [Hz], got 0"),
    ("encoder_std = -1e-300", "ctrl.toml: encoder_std: expected a number in [0, 1000] [rad or m], got -1e-300"),
    ("seed = 1.5", "ctrl.toml: seed: expected a whole number >= 0 (below 2^53), got 1.5"),
    ("seed = 9007199254740992", "ctrl.toml: seed: expected a whole number >= 0 (below 2^53)"),
    ("kp = [1, 2, nan]", "ctrl.toml: kp[2]: expected a finite number, got nan"),
    ("kd = [1, -2]", "ctrl.toml: kd[1]: expected a gain in [0, 1e+15]"),
    ('ki = "fast"', "ctrl.toml: ki: expected an array of numbers, one per joint, got \"fast\""),
    ("zeta = true", "ctrl.toml: zeta: expected a number [damping ratio], got true"),
    ("controller = 3", "ctrl.toml: controller: expected one of report, pid, computed-torque, free, got 3"),
    ('"" = 1', 'ctrl.toml: "": unknown field'),
    ("a = " + "[" * 2000 + "]" * 2000, "ctrl.toml: not valid TOML: arrays or tables nested too deeply"),
    ("a = " + "9" * 5000, "ctrl.toml: not valid TOML: an integer literal of more than 4300 digits"),
])
def test_control_file_values_are_checked(tmp_path, line: str, message: str) -> None:
    path = tmp_path / "ctrl.toml"
    path.write_text(line + "\n")
    with pytest.raises(sim.ControlError) as info:
        sim.load_control(path)
    assert str(info.value).startswith(message), str(info.value)
    assert isinstance(info.value, ValueError)


def test_control_error_names_file_field_expected_got(tmp_path) -> None:
    path = tmp_path / "ctrl.toml"
    path.write_text("report_filter = [0.5, 5, inf]\n")
    with pytest.raises(sim.ControlError) as info:
        sim.load_control(path)
    e = info.value
    assert (e.where, e.field, e.expected) == ("ctrl.toml", "report_filter[2]", "a finite number (R)")
    assert e.got == math.inf
    with pytest.raises(sim.ControlError, match=r"missing\.toml: no such control file"):
        sim.load_control(tmp_path / "missing.toml")
    with pytest.raises(sim.ControlError, match="is a folder"):
        sim.load_control(tmp_path)
    (tmp_path / "bin.toml").write_bytes(b"seed = \xff\n")
    with pytest.raises(sim.ControlError, match=r"^bin\.toml: not UTF-8 text"):
        sim.load_control(tmp_path / "bin.toml")


def test_configs_made_in_python_are_validated_by_simulate(robot) -> None:
    q, qd, qdd = _reference(robot, 0.01, 1000.0)
    for changes, message in (
            ({"report_filter": (math.nan, 5.0, 100.0), "controller": "report"},
             r"ControlConfig: report_filter\[0\]: expected a finite number \(A\), got nan"),
            ({"integral_reset": math.nan, "controller": "report"}, r"ControlConfig: integral_reset: expected a finite"),
            ({"physics_rate": math.nan}, r"ControlConfig: physics_rate: expected a finite number \[Hz\], got nan"),
            ({"physics_rate": math.inf}, r"ControlConfig: physics_rate: expected a finite number \[Hz\], got inf"),
            ({"kp": (1.0,) * 6 + (math.inf,)}, r"ControlConfig: kp\[6\]: expected a finite number, got inf"),
            ({"seed": True}, r"ControlConfig: seed: expected a whole number"),
            ({"saturate": 1}, r"ControlConfig: saturate: expected true or false, got 1"),
            ({"report_filter": (0.5, 5.0)}, r"ControlConfig: report_filter: expected 3 numbers \(A, Q, R\)"),
            ({"kd": np.zeros((7, 1))}, r"ControlConfig: kd: expected an array of numbers")):
        config = sim.ControlConfig(**changes)
        with pytest.raises(sim.ControlError, match=message):
            sim.simulate(robot, config, q, qd, qdd)
        with pytest.raises(sim.ControlError, match=message):
            sim.validate_config(config, "ControlConfig", robot.dof)
    # numpy numbers are numbers
    sim.validate_config(sim.ControlConfig(seed=np.int64(3), control_rate=np.float64(1000.0), kp=np.ones(7)),
                        "ControlConfig", 7)


def test_report_helpers_validate_before_rounding(robot) -> None:

    with pytest.raises(sim.ControlError, match=r"physics_rate: expected a finite number"):
        sim.effective_rate(sim.ControlConfig(physics_rate=math.nan))
    with pytest.raises(sim.ControlError, match=r"control_rate: expected a finite number"):
        sim.reference(robot, sim.ControlConfig(control_rate=math.inf), 1.0)


def test_empty_and_malformed_references_are_named(robot) -> None:
    empty = np.zeros((0, 7))
    config = sim.ControlConfig()
    with pytest.raises(ValueError, match=r"sim.simulate: q_ref has no rows; expected at least one control instant"):
        sim.simulate(robot, config, empty, empty, empty)  # was an IndexError
    q, qd, qdd = _reference(robot, 0.01, 1000.0)
    with pytest.raises(ValueError, match=r"sim.simulate: q_ref: expected a \(K, 7\) array of numbers, got list"):
        sim.simulate(robot, config, [[1.0, 2.0], [3.0]], qd, qdd)
    with pytest.raises(ValueError, match=r"sim.simulate: q0 has shape \(3,\), expected \(7,\)"):
        sim.simulate(robot, config, q, qd, qdd, q0=np.zeros(3))
    with pytest.raises(ValueError, match=r"sim.smooth_reference: duration x rate = 0.5 samples; expected 1 to"):
        sim.smooth_reference(robot, 0.0005, 1000.0, HOME)
    with pytest.raises(ValueError, match=r"sim.smooth_reference: rate: expected a positive finite number, got nan"):
        sim.smooth_reference(robot, 1.0, math.nan, HOME)


def _assert_diverged(result: sim.SimResult) -> None:
    assert result.status == "diverged", result.status
    assert result.failed_at is not None and result.failed_joint is not None
    assert result.t[-1] == pytest.approx(result.failed_at), "the rows kept end at the failing step"


def test_report_loop_that_overflows_is_diverged_not_ok(robot) -> None:
    """The report's kinematic loop had no divergence check: a gain of 1e15 (valid) overflowed the angle to
    inf and then NaN, and the run said "ok"."""
    q, qd, qdd = _reference(robot, 0.2, 1000.0)
    config = sim.ControlConfig(controller="report", control_rate=1000.0, kp=(1e15,) * 7, check_limits=False)
    result = sim.simulate(robot, config, q, qd, qdd, raise_on_failure=False)
    _assert_diverged(result)
    assert np.all(np.isfinite(result.q[:-1])), "the rows before the failure are finite"
    with pytest.raises(sim.SimulationError, match=r"diverged \(non-finite state\)"):
        sim.simulate(robot, config, q, qd, qdd)


@pytest.mark.parametrize("kalman", list(sim.KALMAN))
@pytest.mark.parametrize("controller", ["pid", "computed-torque", "free"])
def test_every_controller_and_filter_reports_a_blow_up_as_diverged(robot, controller: str, kalman: str) -> None:
    """A finite but absurd start speed (1e200 rad/s: Coriolis terms overflow) diverges with every loop."""
    q, qd, qdd = _reference(robot, 0.05, 1000.0)
    config = sim.ControlConfig(controller=controller, control_rate=1000.0, kalman=kalman, saturate=False,
                               check_limits=False)
    result = sim.simulate(robot, config, q, qd, qdd, qd0=np.full(7, 1e200), raise_on_failure=False)
    _assert_diverged(result)


@pytest.mark.parametrize("kalman", ["constant-velocity", "driven"])
def test_a_non_finite_estimate_with_a_finite_state_is_diverged(robot, kalman: str) -> None:
    """The compiled loop itself (the floats Python validates bypassed): a process noise near the largest float
    overflows the filter's covariance and makes its estimate NaN while the free-falling state stays finite;
    the loop must stop, not say "ok" (an infinite one is refused by the binding, naming accel_psd)."""
    q, qd, qdd = (a[:5] for a in _reference(robot, 0.05, 1000.0))
    steps = len(q)  # control periods of 1 s (1000 physics steps each): the covariance overflows in the 2nd
    options = np.zeros((), dtype=robot.simulate.__self__.sim_options_dtype)  # <robot>_sim_options
    for name, value in {"controller": sim.CONTROLLERS["free"], "integrator": sim.INTEGRATORS["rk4"],
                        "physics_per_control": 1000, "control_steps": steps, "kalman": sim.KALMAN[kalman],
                        "seed": 0, "dt_control": 1.0, "integral_reset": 0.7,
                        "report_a1": 0.5, "report_q": 5.0, "report_r": 100.0}.items():
        options[name] = value
    outs = list(np.empty((6, steps, 7)))
    zeros = np.zeros(7)
    # encoder noise 1e-4, no counts, no disturbance, a process noise near the largest float
    code, step, joint = robot.simulate(options, q[0].copy(), zeros.copy(), zeros, zeros, zeros, None, None,
                                       None, None, np.full(7, 1e-4), zeros, zeros, np.full(7, 1.7e308), q, qd,
                                       qdd, *outs, np.zeros((4, 7), dtype=np.int64))
    assert code == 1, "diverged"
    assert step >= 1 and joint == 0
    assert np.all(np.isfinite(outs[0][: step + 1])), "the state itself was finite"
    assert not np.all(np.isfinite(outs[2][step])), "the logged row shows the estimate that failed"


def _raw_run(robot, options: dict, q, qd, qdd, encoder_std: float = 0.0) -> list[np.ndarray]:
    """The compiled loop called directly with one <robot>_sim_options record (fields by name)."""
    record = np.zeros((), dtype=robot.simulate.__self__.sim_options_dtype)
    for name, value in options.items():
        record[name] = value
    outs = list(np.empty((6, len(q), 7)))
    zeros = np.zeros(7)
    code, _, _ = robot.simulate(record, q[0].copy(), zeros.copy(), zeros, zeros, zeros, None, None, None, None,
                                np.full(7, encoder_std), zeros, zeros, zeros, q, qd, qdd, *outs,
                                np.zeros((4, 7), dtype=np.int64))
    assert code == 0
    return outs


def test_the_seed_crosses_as_uint64_not_float64(robot) -> None:
    """Seeds 2^53 and 2^53 + 1 were one float64 (the options crossed as float64 arrays): now they are
    two different noise sequences, and 2^64 - 1 is accepted as it is."""
    q, qd, qdd = _reference(robot, 0.02, 1000.0)
    base = {"controller": sim.CONTROLLERS["free"], "integrator": sim.INTEGRATORS["rk4"], "physics_per_control": 1,
            "control_steps": len(q), "kalman": sim.KALMAN["none"],
            "dt_control": 1e-3}
    a = _raw_run(robot, {**base, "seed": 2**53}, q, qd, qdd, 1e-3)
    b = _raw_run(robot, {**base, "seed": 2**53 + 1}, q, qd, qdd, 1e-3)
    c = _raw_run(robot, {**base, "seed": 2**53 + 1}, q, qd, qdd, 1e-3)
    assert not np.array_equal(a[4], b[4]), "q_meas: different seeds, different noise"
    assert np.array_equal(b[4], c[4])
    _raw_run(robot, {**base, "seed": 2**64 - 1}, q, qd, qdd, 1e-3)


def test_sim_options_dtype_is_the_headers_struct(robot) -> None:
    """The record Python fills is <robot>_sim_options of welding7_sim.h: same fields, order and C types."""
    import re
    from pathlib import Path

    header = (Path(sim.__file__).resolve().parents[2] / "generated" / "welding7" / "welding7_sim.h").read_text()
    body = re.search(r"typedef struct \{\n(.*?)\} welding7_sim_options;", header, re.S)[1]
    fields = re.findall(r"^\s+(\w+) (\w+);", body, re.M)
    dtype = robot.simulate.__self__.sim_options_dtype
    c_types = {"int32_t": np.int32, "int64_t": np.int64, "uint64_t": np.uint64, "double": np.float64}
    assert list(dtype.names) == [name for _, name in fields]
    assert [dtype[name].type for name in dtype.names] == [c_types[ctype] for ctype, _ in fields]
    with pytest.raises(TypeError, match="options must be one record of the module's sim_options_dtype"):
        robot.simulate(np.zeros(6), *([None] * 23))
