"""Excitation design, least-squares identification and the report (issue 17), end to end on simulated data.

The end-to-end test identifies a perturbed welding7 (link masses ±20 %, centres of
mass moved by up to 2 cm, a 2 kg payload at the tool: ``armgen.testing.identification``)
from a few seconds of armgen's own closed-loop simulation with encoder and torque
noise, using the nominal welding7's base regressor, and checks the estimate against
the plant's true base parameters (``standard_to_base`` of its true standard
parameters) within the reported standard deviations, and the torque prediction on a
second trajectory against the nominal model's.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from armgen.derive.identification import dynamic_parameters
from armgen.runtime import cli, sim
from armgen.runtime.core import files
from armgen.runtime.identification import FourierExcitation, optimise_excitation, read_reference, write_reference
from armgen.runtime.identification.estimate import (
    DataError,
    JointLog,
    _from_log_cholesky,
    _to_log_cholesky,
    identify,
    link_parameters,
    pseudo_inertia,
    read_log,
)
from armgen.runtime.identification.report import validate, write_report
from armgen.testing.identification import derive_to, perturbed_model, welding7_ranges

LOWER, UPPER = welding7_ranges()
CONFIG = sim.ControlConfig(controller="computed-torque", control_rate=1000.0, bandwidth=10.0, disturbance_std=0.2,
                           seed=3)


@pytest.fixture(scope="module")
def excitation(welding7):
    """A short optimised excitation of the nominal welding7 (3 s period, 3 harmonics, a few iterations); its q6 stays
    within -38°..31°, off the wrist lock at ±90°, without ``welding7_ranges`` (the validation trajectory uses them)."""
    return optimise_excitation(welding7["c"], period=3.0, harmonics=3, samples=40, max_iterations=8,
                               torque_fraction=0.7, position_margin=0.1)


def test_fourier_series_starts_at_rest_is_periodic_and_differentiates(welding7) -> None:
    robot = welding7["c"]
    rng = np.random.default_rng(4)
    start = robot.home()[1]
    ex = FourierExcitation.from_free(rng.normal(0, 0.2, 2 * robot.dof * 3), robot.dof, 4, 2.5, start)
    q, qd, qdd = ex.evaluate(np.array([0.0, 2.5]))
    np.testing.assert_allclose(q, [start, start], atol=1e-12)
    np.testing.assert_allclose(np.vstack([qd, qdd]), 0.0, atol=1e-12)
    t = np.linspace(0.1, 2.4, 50)
    h = 1e-5
    qp, qdp, _ = ex.evaluate(t + h)
    qm, qdm, _ = ex.evaluate(t - h)
    _, qd0, qdd0 = ex.evaluate(t)
    np.testing.assert_allclose((qp - qm) / (2 * h), qd0, atol=1e-7)
    np.testing.assert_allclose((qdp - qdm) / (2 * h), qdd0, atol=1e-6)


def test_optimised_excitation_lowers_the_condition_number_within_the_limits(welding7, excitation) -> None:
    robot = welding7["c"]
    assert excitation.condition < excitation.initial_condition / 5
    t = np.linspace(0.0, excitation.excitation.period, 2000)
    q, qd, qdd = excitation.excitation.evaluate(t)
    assert np.all(q >= robot.lower + 0.1 - 1e-3) and np.all(q <= robot.upper - 0.1 + 1e-3)
    velocity = np.array([j.velocity for j in robot.joints])
    effort = np.array([j.effort for j in robot.joints])
    assert np.all(np.abs(qd) <= 0.6 * velocity * 1.01)
    assert np.all(np.abs(robot.inverse_dynamics(q, qd, qdd)) <= 0.7 * effort * 1.02)
    with pytest.raises(ValueError, match="q_start: holding it takes"):
        optimise_excitation(robot, torque_fraction=0.1, max_iterations=1)


def test_reference_files_round_trip(welding7, excitation, tmp_path) -> None:
    robot = welding7["c"]
    npz = write_reference(tmp_path / "exc.npz", robot, excitation.excitation, 200.0, periods=2)
    csv = write_reference(tmp_path / "exc.csv", robot, excitation.excitation, 200.0)
    with np.load(npz) as data:
        t, q = data["t"], data["q_ref"]
        assert t[-1] == pytest.approx(2 * excitation.excitation.period) and q.shape == (len(t), robot.dof)
        np.testing.assert_allclose(q, excitation.excitation.evaluate(t)[0])
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert table.shape[1] == 1 + 3 * robot.dof
    for path in (npz, csv):
        t, q, qd, qdd = read_reference(path)
        np.testing.assert_allclose(np.hstack([q, qd, qdd]), np.hstack(excitation.excitation.evaluate(t)), atol=1e-9)
    assert open(csv).readline().startswith("t,q1,q2")
    with pytest.raises(ValueError, match=r"expected a \.npz or \.csv"):
        write_reference(tmp_path / "exc.txt", robot, excitation.excitation, 200.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exc.csv", "exc.npz"]  # no temporaries left
    for path in (npz, csv):  # the permissions open() gives, not mkstemp's 0600
        assert path.stat().st_mode & 0o777 == 0o666 & ~files.umask(), oct(path.stat().st_mode)
    np.savez(tmp_path / "partial.npz", t=np.zeros(3), q_ref=np.zeros((3, 7)))
    with pytest.raises(ValueError, match=r"partial\.npz: missing qd_ref, qdd_ref; arrays found: q_ref, t"):
        read_reference(tmp_path / "partial.npz")


def test_noise_free_data_give_the_model_back(welding7, excitation) -> None:
    """τ of the nominal model along the excitation, q exact: OLS and WLS return the nominal base parameters (to
    what the filter does to τ's harmonics and the central differences to q̈: ~1e-4 of the largest)."""
    robot = welding7["c"]
    t, q, qd, qdd = excitation.excitation.sample(1000.0, 2)
    log = JointLog(t, q, robot.inverse_dynamics(q, qd, qdd), "exact")
    result = identify(robot, log, cutoff=10.0)
    scale = np.abs(robot.base_parameters).max()
    for est in result.estimates.values():
        assert np.max(np.abs(est.theta - robot.base_parameters)) < 1e-3 * scale
        assert np.max(est.residual_rms) < 0.01


def test_log_cholesky_is_physical_and_round_trips() -> None:
    rng = np.random.default_rng(8)
    for _ in range(5):
        x = rng.normal(0, 0.5, 10)
        j = _from_log_cholesky(x)
        pi = link_parameters(j)
        np.testing.assert_allclose(pseudo_inertia(pi), j, atol=1e-12)
        np.testing.assert_allclose(_to_log_cholesky(j), x, atol=1e-9)
        m, h = pi[0], pi[1:4]
        inertia_com = link_parameters(j)[4:]
        full = np.array([[inertia_com[0], inertia_com[1], inertia_com[3]], [inertia_com[1], inertia_com[2],
                         inertia_com[4]], [inertia_com[3], inertia_com[4], inertia_com[5]]])
        c = h / m
        about_com = full - m * (c @ c * np.eye(3) - np.outer(c, c))
        ev = np.linalg.eigvalsh(about_com)
        assert m > 0 and ev.min() > 0 and ev[2] <= ev[0] + ev[1] + 1e-12  # triangle inequality


def test_read_log_names_the_problem(welding7, tmp_path) -> None:
    robot = welding7["c"]
    t = np.arange(100) * 1e-3
    np.savez(tmp_path / "no_tau.npz", t=t, q=np.zeros((100, 7)))
    with pytest.raises(DataError, match=r"no_tau\.npz: tau: missing"):
        read_log(tmp_path / "no_tau.npz", robot)
    np.savez(tmp_path / "shape.npz", t=t, q=np.zeros((100, 6)), tau=np.zeros((100, 7)))
    with pytest.raises(DataError, match=r"shape.npz: q: expected shape \(100, 7\), got \(100, 6\)"):
        read_log(tmp_path / "shape.npz", robot)
    np.savez(tmp_path / "current.npz", t=t, q=np.zeros((100, 7)), current=np.ones((100, 7)))
    with pytest.raises(DataError, match="torque_constant"):
        read_log(tmp_path / "current.npz", robot)
    log = read_log(tmp_path / "current.npz", robot, np.full(7, 2.5))
    assert np.all(log.tau == 2.5)
    with pytest.raises(DataError, match="no such log file"):
        read_log(tmp_path / "missing.npz", robot)
    # Pickled (object) arrays are never loaded: a log file does not run code.
    np.savez(tmp_path / "objects.npz", t=np.array([object()] * 100, dtype=object), q=np.zeros((100, 7)),
             tau=np.zeros((100, 7)))
    with pytest.raises(DataError, match=r"objects\.npz: t: expected an array of numbers"):
        read_log(tmp_path / "objects.npz", robot)


@pytest.fixture(scope="module")
def plant(welding7_model, tmp_path_factory):
    """The perturbed welding7, derived into a temporary folder: (its true base parameters in the nominal
    welding7's base, the loaded plant)."""
    from armgen.runtime import load

    model = perturbed_model(welding7_model, seed=1, mass=0.2, com=0.02, payload=2.0)
    folder = derive_to(model, tmp_path_factory.mktemp("plant"))
    return np.array([p.value for p in dynamic_parameters(model)]), load(folder)


def _simulated_log(plant_robot, excitation: FourierExcitation, periods: int) -> tuple[JointLog, sim.SimResult]:
    _, q, qd, qdd = excitation.sample(sim.effective_rate(CONFIG), periods)
    result = sim.simulate(plant_robot, CONFIG, q, qd, qdd)
    assert result.status == "ok", result.status_line()
    return JointLog(result.t, result.q_meas, result.tau, "simulated"), result


def test_end_to_end_identifies_the_perturbed_plant(welding7, excitation, plant, tmp_path) -> None:
    """Simulated log of the perturbed plant (encoder noise and quantisation, 0.2 N·m disturbance torques, the
    drive's current loop) → the nominal model's base regressor → the plant's base parameters."""
    robot = welding7["c"]
    pi_true, plant_robot = plant
    truth = robot.to_base_parameters(pi_true)
    log, _ = _simulated_log(plant_robot, excitation.excitation, periods=2)
    result = identify(robot, log, cutoff=3.0, physical=True)
    wls = result.best
    scale = np.abs(truth).max()
    error = np.abs(wls.theta - truth)
    # every parameter within 5 σ (+ a floor for those the short run barely sees); σ allows for the residuals'
    # correlation (bench.identification: median |error| / σ 0.82, 55 of 62 inside the 95 % interval)
    assert np.all(error <= 5 * wls.std + 1e-3 * scale), np.max((error - 1e-3 * scale) / wls.std)
    assert np.median(error / wls.std) < 2.0
    big = np.abs(truth) > 0.05 * scale
    assert np.max(error[big] / np.abs(truth[big])) < 0.1
    assert np.max(np.abs(robot.base_parameters - truth)[big] / np.abs(truth[big])) > 0.15
    # the physically consistent fit: positive masses, physical inertias, drives >= 0; it predicts as well, nearly
    physical = result.estimates["physical"]
    n = robot.dof
    for j in range(n):
        assert np.linalg.eigvalsh(pseudo_inertia(physical.standard[10 * j:10 * j + 10])).min() > 0
    assert np.all(physical.standard[10 * n:] >= 0)
    # a second trajectory: the identified model predicts its torques far better than the nominal one
    other = optimise_excitation(robot, period=3.0, harmonics=3, samples=40, max_iterations=2, seed=9,
                                torque_fraction=0.7, position_margin=0.1, lower=LOWER, upper=UPPER)
    val_log, _ = _simulated_log(plant_robot, other.excitation, periods=1)
    validation = validate(robot, result, val_log)
    assert np.all(validation.rms["wls"] < 0.2 * validation.rms["nominal"] + 0.05)
    assert np.all(validation.rms["physical"] < 0.5 * validation.rms["nominal"] + 0.05)
    report = write_report(result, tmp_path / "report", robot, validation=validation, truth=truth,
                          formats=("png",))
    text = report.read_text()
    assert "| 2 | `mx2R` = 0.4*m2 + mx2" in text and "## Torque prediction on a validation log" in text
    assert {p.name for p in report.parent.iterdir()} >= {"report.md", "parameters.csv", "result.json",
                                                        "parameters.png", "validation.png"}
    summary = json.loads((report.parent / "result.json").read_text())
    assert summary["estimates"]["wls"]["theta"] == pytest.approx(wls.theta.tolist())
    write_report(result, tmp_path / "report", robot, formats=("png",))  # replaced whole: no validation plot left
    assert not (tmp_path / "report" / "validation.png").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["report"]
    assert (tmp_path / "report").stat().st_mode & 0o777 == 0o777 & ~files.umask()  # as mkdir, not mkdtemp's 0700


def test_cli_identify_writes_the_report(welding7, excitation, plant, tmp_path, capsys) -> None:
    _, plant_robot = plant
    _, result = _simulated_log(plant_robot, excitation.excitation, periods=2)
    np.savez(tmp_path / "log.npz", t=result.t, q=result.q, q_meas=result.q_meas, tau=result.tau)
    robot_dir = str(welding7["c"].path)
    status = cli.main(["identify", "--robot", robot_dir, "--data", str(tmp_path / "log.npz"), "--validation",
                       str(tmp_path / "log.npz"), "--cutoff", "3", "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert status == 0 and "62 base parameters" in out and "under 5 %" in out and "validation torque RMS (wls)" in out
    assert (tmp_path / "out" / "report.md").exists()
    np.savez(tmp_path / "bad.npz", t=result.t, q=result.q)
    assert cli.main(["identify", "--robot", robot_dir, "--data", str(tmp_path / "bad.npz")]) == 2
    assert "tau: missing" in capsys.readouterr().err
    assert math.isfinite(float(out.split("cond(W_b) ")[1].split(";")[0]))
    for option, value, words in (("--rate", "0", "expected a positive number"),
                                 ("--cutoff", "nan", "expected a positive number, got nan"),
                                 ("--periods", "0", "expected a whole number >= 1")):
        with pytest.raises(SystemExit) as exit_info:  # argparse's usage error, naming the option
            cli.main(["identify", "--robot", robot_dir, "--excitation", str(tmp_path / "e.npz"), option, value])
        assert exit_info.value.code == 2 and f"argument {option}: {words}" in capsys.readouterr().err
    assert not (tmp_path / "e.npz").exists()


def test_without_scipy_the_error_names_the_extra(monkeypatch) -> None:
    import sys

    from armgen.runtime.identification.excitation import require_scipy

    monkeypatch.setitem(sys.modules, "scipy.optimize", None)
    with pytest.raises(ModuleNotFoundError, match=r"pip install 'armgen\[identify\]'"):
        require_scipy()
