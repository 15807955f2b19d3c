"""Simulation results: tables against the arrays, rate comparison, headless plots, ``armgen simulate``."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from armgen.runtime import cli, sim
from armgen.runtime.plots import timeseries

HOME = np.radians([0.0, -30.0, 60.0, -30.0, 45.0, 30.0, 0.0])
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def robot(welding7):
    return welding7["c"]


@pytest.fixture(scope="module")
def noisy_result(robot) -> sim.SimResult:
    """2 s of PID at 1 kHz with encoder noise and disturbances: every column of the table is nonzero."""
    config = sim.ControlConfig(controller="pid", control_rate=1000.0, physics_rate=5000.0, encoder_std=1e-3,
                               disturbance_std=0.2, seed=3)
    _, q, qd, qdd = sim.smooth_reference(robot, 2.0, 1000.0, HOME)
    return sim.simulate(robot, config, q, qd, qdd)


@pytest.fixture(scope="module")
def comparison(robot) -> sim.RateComparison:
    config = sim.ControlConfig(controller="computed-torque", encoder_std=1e-4, seed=1)
    return sim.compare_rates(robot, config, HOME, duration=2.0)


def parse_table(markdown: str) -> tuple[list[str], dict[str, list[float]]]:
    """Header cells and, per row name, the numbers of a Markdown table."""
    lines = [line for line in markdown.splitlines() if line.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    assert set(lines[1]) <= {"|", "-"}
    rows = {}
    for line in lines[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = [float("nan") if c == "–" else float(c) for c in cells[1:]]  # "–": no value (no robot)
    return header, rows


# ---------------------------------------------------------------------------
# Tables


def test_summary_table_equals_statistics_recomputed_from_the_arrays(noisy_result, robot) -> None:
    settle = 0.5
    header, rows = parse_table(sim.summary_table(noisy_result, settle, robot))
    assert header == ["joint", "RMS error [mrad]", "max error [mrad]", "peak torque [N·m]", "torque noise [N·m]",
                      "noise/effort [%]", "estimate RMS [mrad]", "measurement RMS [mrad]", "estimate/measurement"]
    keep = noisy_result.t >= settle
    e = (noisy_result.q - noisy_result.q_ref)[keep]
    est = (noisy_result.q_est - noisy_result.q)[keep]
    meas = (noisy_result.q_meas - noisy_result.q)[keep]
    tau = noisy_result.tau[keep]
    # the torque noise figure by hand: tau minus its centred 20 ms (20 samples at 1 kHz) moving average
    full = noisy_result.tau
    average = np.stack([np.convolve(full[:, i], np.ones(20) / 20, mode="valid") for i in range(7)], axis=1)
    centred = full[9:9 + len(average)]
    inside = noisy_result.t[9:9 + len(average)] >= settle
    noise = np.sqrt(np.mean((centred - average)[inside] ** 2, axis=0))
    effort = np.array([j.effort for j in robot.joints])
    assert list(rows) == [*robot.joint_names, "all"]
    for i, name in enumerate(robot.joint_names):
        expected = [1e3 * np.sqrt(np.mean(e[:, i] ** 2)), 1e3 * np.max(np.abs(e[:, i])), np.max(np.abs(tau[:, i])),
                    noise[i], 100 * noise[i] / effort[i],
                    1e3 * np.sqrt(np.mean(est[:, i] ** 2)), 1e3 * np.sqrt(np.mean(meas[:, i] ** 2)),
                    np.sqrt(np.mean(est[:, i] ** 2)) / np.sqrt(np.mean(meas[:, i] ** 2))]
        np.testing.assert_allclose(rows[name], expected, rtol=6e-4, err_msg=name)  # 4 significant digits
    np.testing.assert_allclose(rows["all"][:7], [1e3 * np.sqrt(np.mean(e**2)), 1e3 * np.max(np.abs(e)),
                                                 np.max(np.abs(tau)), np.max(noise), np.max(100 * noise / effort),
                                                 1e3 * np.sqrt(np.mean(est**2)),
                                                 1e3 * np.sqrt(np.mean(meas**2))], rtol=6e-4)
    assert rows["all"][6] == pytest.approx(1.0, rel=0.05), "encoder sigma 1e-3 rad = 1 mrad"
    d = sim.summary_dict(noisy_result, settle, robot)
    assert d["joints"]["q3"]["rms_error"] == pytest.approx(np.sqrt(np.mean(e[:, 2] ** 2)), rel=1e-15)
    with pytest.raises(ValueError, match=r"no samples at t >= settle = 5 s \(the run ends at t = 1.999 s\)"):
        sim.summary_table(noisy_result, 5.0)


def test_summary_table_units_follow_the_joint_types(noisy_result) -> None:
    joints = [SimpleNamespace(name=f"j{i}", type="prismatic" if i == 2 else "revolute") for i in range(7)]
    fake = SimpleNamespace(dof=7, joints=joints, name="mixed")
    header, rows = parse_table(sim.summary_table(noisy_result, 0.5, fake))  # type: ignore[arg-type]
    assert header[1] == "RMS error [mrad or mm]" and "all" not in rows
    assert "j2 [mm, N]" in rows and "j1 [mrad, N·m]" in rows
    with pytest.raises(ValueError, match="the result has 7 joints, robot r4 has 4"):
        sim.summary_table(noisy_result, 0.5, SimpleNamespace(dof=4, joints=[], name="r4"))  # type: ignore


def test_compare_rates_side_by_side(comparison, robot) -> None:
    low, high = comparison.rates
    assert low == pytest.approx(1000.0 / 6.0) and high == 5000.0
    for rate in (low, high):
        r = comparison.results[rate]
        assert r.status == "ok" and sim.control_rate(r) == pytest.approx(rate, rel=1e-12)
        assert r.config.physics_rate == 5000.0, "both rates integrate the same physics"
    header, rows = parse_table(comparison.table())
    assert header[1:4] == ["RMS 166.67 Hz [mrad]", "RMS 5000 Hz [mrad]", "RMS 166.67 Hz/5000 Hz"]
    keep = {rate: comparison.results[rate].t >= comparison.settle for rate in (low, high)}
    rms = {rate: np.sqrt(np.mean(((comparison.results[rate].q - comparison.results[rate].q_ref)[keep[rate]]) ** 2,
                                 axis=0)) for rate in (low, high)}
    for i, name in enumerate(robot.joint_names):
        np.testing.assert_allclose(rows[name][:3], [1e3 * rms[low][i], 1e3 * rms[high][i], rms[low][i] / rms[high][i]],
                                   rtol=6e-4)
    np.testing.assert_allclose(comparison.ratio(), rms[low] / rms[high], rtol=1e-12)
    assert comparison.overall_ratio() > 1.0, "computed torque at 5 kHz tracks better than at 166.67 Hz"
    assert "5000 Hz tracks better than 166.67 Hz" in comparison.verdict()
    # Results run elsewhere give the same comparison.
    again = sim.compare_rates(robot, results=[comparison.results[high], comparison.results[low]])
    assert again.rates == comparison.rates and again.table() == comparison.table()
    assert json.loads(json.dumps(comparison.to_dict()))["higher_rate_tracks_better"] is True


def test_compare_rates_rejects_bad_input(robot, noisy_result) -> None:
    with pytest.raises(ValueError, match="expected two results, got 1"):
        sim.compare_rates(robot, results=[noisy_result])
    with pytest.raises(ValueError, match="the same control rate"):
        sim.compare_rates(robot, results=[noisy_result, noisy_result])
    with pytest.raises(ValueError, match="physics_rate: expected a whole multiple"):
        sim.compare_rates(robot, sim.ControlConfig(physics_rate=7000.0), HOME, duration=0.1)


# ---------------------------------------------------------------------------
# Plots


def _check_image(path: Path) -> None:
    data = path.read_bytes()
    assert len(data) > 10_000, f"{path.name}: {len(data)} bytes"
    if path.suffix == ".png":
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert b"<svg" in data[:2000] and data.rstrip().endswith(b"</svg>")


def test_plots_are_written_headless(tmp_path, noisy_result, comparison, robot) -> None:
    paths = timeseries.plot_result(noisy_result, tmp_path / "plots" / "tracking", robot)
    paths += timeseries.plot_rates(comparison, tmp_path / "plots" / "rates", formats=("png",))
    assert [p.name for p in paths] == ["tracking.png", "tracking.svg", "rates.png"]
    for p in paths:
        _check_image(p)
    # pyplot (a GUI backend, global state) is never imported by the plots: checked in a fresh interpreter, since
    # other packages in this one (toppra) import it.
    probe = ("import io, sys; from armgen.runtime.plots import timeseries, viz, weld; "
             "[f.savefig(io.BytesIO(), format='png') for f in (timeseries.figure(2, 2), viz._figure((2, 2), 50))]; "
             "print('matplotlib.pyplot' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.strip() == "False", "plots use Figure + the Agg canvas, not pyplot"
    with pytest.raises(ValueError, match="format must be one of png, svg"):
        timeseries.plot_result(noisy_result, tmp_path / "x", formats=("jpg",))


def test_error_axis_reads_in_micro_units_when_the_error_is_that_small() -> None:
    revolute, prismatic = timeseries.JointLabel("q1"), timeseries.JointLabel("d3", prismatic=True)
    assert timeseries.error_scale(np.array([0.0, 3e-6, -4.9e-5]), revolute) == (1e6, "µrad")
    assert timeseries.error_scale(np.array([2e-6]), prismatic) == (1e6, "µm")
    assert timeseries.error_scale(np.array([-5e-5, 1e-6]), revolute) == (1e3, "mrad")
    assert timeseries.error_scale(np.array([1e-3]), prismatic) == (1e3, "mm")
    assert timeseries.error_scale(np.zeros(0), revolute) == (1e6, "µrad")


def test_envelope_keeps_the_extremes_in_time_order() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(100_003) * 1e-4
    y = rng.normal(size=t.size)
    y[54_321] = 40.0
    tt, yy = timeseries.envelope(t, y, 1000)
    assert len(tt) <= 1000 and np.all(np.diff(tt) > 0)
    assert yy.max() == 40.0 and yy.min() == y.min()
    assert set(yy) <= set(y)
    short = np.arange(10.0)
    assert timeseries.envelope(short, short, 1000)[1] is short


def test_runtime_imports_neither_matplotlib_nor_sympy() -> None:
    code = ("import sys, armgen.runtime, armgen.runtime.sim, armgen.runtime.plots.timeseries, armgen.runtime.cli; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('matplotlib', 'sympy', 'symengine')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# ---------------------------------------------------------------------------
# The shipped control file


def test_shipped_control_file_holds_the_spec_values(robot) -> None:
    path = resources.files("armgen.runtime.sim") / "controls" / "welding7.toml"
    assert path.is_file(), "shipped as package data (pyproject: armgen.runtime.sim.controls *.toml)"
    config = sim.load_control(Path(str(path)))
    assert config.report_filter == (0.5, 5.0, 100.0), "the report's filter: A = 0.5, Q = 5, R = 100"
    assert config.integral_reset == 0.7
    assert config.control_rate == 5000.0 and config.physics_rate == 5000.0
    assert config.physics_rate / (1000.0 / 6.0) == pytest.approx(30.0), "166.67 Hz runs on the same physics"
    kp, ki, kd = sim.default_gains(robot, config.with_(controller="report"), HOME)
    np.testing.assert_array_equal(kp, [1, 1, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(ki, [0, 0.1, 0.2, 0.2, 0.2, 0.2, 0.1])
    np.testing.assert_array_equal(kd, np.zeros(7))
    assert "*.toml" in tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]["armgen.runtime.sim.controls"]


# ---------------------------------------------------------------------------
# armgen simulate


def test_cli_simulate_end_to_end(tmp_path, capsys, robot) -> None:
    out = tmp_path / "out"
    code = cli.main(["simulate", "--robot", "welding7", "--controller", "computed-torque", "--rate", "5000",
                     "--duration", "1", "--out", str(out), "--seed", "7", "--compare-rates", "--csv"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    names = {p.name for p in out.iterdir()}
    assert names == {"summary.md", "summary.json", "trajectory.npz", "trajectory.csv", "tracking.png", "tracking.svg",
                     "rates.png", "rates.svg"}
    for name in ("tracking.png", "tracking.svg", "rates.png", "rates.svg"):
        _check_image(out / name)
    data = np.load(out / "trajectory.npz")
    assert data["q"].shape == (5000, 7) and data["t"][1] == pytest.approx(2e-4)
    config = sim.ControlConfig(**json.loads(str(data["config"])))
    assert config.seed == 7 and config.controller == "computed-torque" and config.physics_rate == 5000.0
    # What the CLI ran is exactly one sim.simulate call with that config.
    _, q, qd, qdd = sim.smooth_reference(robot, 1.0, 5000.0, HOME)
    direct = sim.simulate(robot, config, q, qd, qdd)
    assert np.array_equal(direct.q, data["q"]) and np.array_equal(direct.tau, data["tau"])
    csv = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "q1"] and header[8] == "q1_ref" and header[-1] == "tau_q7"
    assert csv.shape == (5000, 22)
    np.testing.assert_allclose(csv[:, 1:8], data["q"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(csv[:, 15:], data["tau"], rtol=1e-9, atol=1e-9)
    # The table (printed and in summary.md) holds the statistics of the arrays.
    summary = (out / "summary.md").read_text()
    table = sim.summary_table(direct, 0.5, robot)
    assert table in summary and table in captured.out
    assert "## 166.67 Hz vs 5000 Hz" in summary
    assert "tracks better" in captured.out
    stats = json.loads((out / "summary.json").read_text())
    keep = data["t"] >= 0.5
    assert stats["tracking"]["joints"]["q2"]["max_error"] == pytest.approx(
        np.max(np.abs(data["q"][keep, 1] - data["q_ref"][keep, 1])), rel=1e-15)
    assert stats["compare_rates"]["rates_hz"] == pytest.approx([1000.0 / 6.0, 5000.0])
    assert "simulating 1 s: 5,000 control steps" in captured.err, "progress on stderr"


def test_cli_bad_control_file_exits_nonzero_naming_the_field(tmp_path, capsys) -> None:
    control = tmp_path / "ctrl.toml"
    for text, message in (('controler = "pid"\n', "ctrl.toml: controler: unknown field"),
                          ('kalman = "magic"\n', "ctrl.toml: kalman: expected one of"),
                          ('saturate = "yes"\n', "ctrl.toml: saturate: expected true or false, got \"yes\""),
                          ("seed = -1\n", "ctrl.toml: seed: expected a whole number >= 0"),
                          ("kp = [1, 2]\n", "ctrl.toml: kp: expected 7 gains, one per joint"),
                          ("report_filter = [0.5]\n", "ctrl.toml: report_filter: expected 3 numbers"),
                          ("control_rate = 3000.0\nphysics_rate = 5000.0\n", "ctrl.toml: physics_rate: expected a "
                                                                             "whole multiple of control_rate"),
                          ("encoder_std = [1\n", "ctrl.toml: not valid TOML")):
        control.write_text(text)
        code = cli.main(["simulate", "--control", str(control), "--duration", "0.1", "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == cli.EXIT_CONFIG, text
        assert err[-1].startswith(f"armgen simulate: {message}"), err
    assert not (tmp_path / "o").exists(), "nothing written for a bad control file"
    code = cli.main(["simulate", "--control", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")])
    assert code == cli.EXIT_CONFIG and "missing.toml: no such control file" in capsys.readouterr().err
    code = cli.main(["simulate", "--rate", "3000", "--duration", "0.1", "--out", str(tmp_path / "o")])
    assert code == cli.EXIT_CONFIG
    assert "welding7.toml with --rate: physics_rate: expected a whole multiple" in capsys.readouterr().err
    assert cli.main(["simulate", "--duration", "0.5", "--out", str(tmp_path / "o")]) == cli.EXIT_CONFIG
    assert "--settle (0.5 s) must be shorter than --duration (0.5 s)" in capsys.readouterr().err


def test_cli_simulation_error_is_one_line_and_nonzero(tmp_path, capsys) -> None:
    control = tmp_path / "unstable.toml"
    control.write_text("kp = [1e9, 1e9, 1e9, 1e9, 1e9, 1e9, 1e9]\nkd = [0, 0, 0, 0, 0, 0, 0]\nsaturate = false\n"
                       'kalman = "ideal"\nencoder_std = 0.0\n')
    code = cli.main(["simulate", "--control", str(control), "--duration", "1", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == cli.EXIT_SIMULATION
    assert err[-1].startswith("armgen simulate: simulation stopped at t = ") and "joint" in err[-1]
    assert np.load(tmp_path / "o" / "trajectory.npz")["status"] != "ok", "the partial run is kept"


def test_cli_other_commands_unchanged(capsys) -> None:
    assert cli.main(["info", "--robot", "welding7"]) == 0
    assert "forward_dynamics(" in capsys.readouterr().out
    assert cli.main(["poses"]) == 0
    out = capsys.readouterr().out
    assert "home: q = [0°, -30°, 60°, -30°, 45°, 30°, 0°]" in out and "reach-left" in out
