"""The weld plots: the seam at its own scale, the error along the seam, the torques; the noise figure."""

from __future__ import annotations

import math
from typing import Any

import armgen.runtime as rt
import numpy as np
import pytest
from armgen.runtime import sim
from armgen.runtime.plots import timeseries, weld
from armgen.runtime.welding import execution, planner, seams


@pytest.fixture(scope="module")
def robot() -> rt.Robot:
    return rt.load("welding7")


@pytest.fixture(scope="module")
def executions(robot: rt.Robot) -> list[execution.Execution]:
    # A short seam at 1 kHz keeps this quick; two control rates as the demo has.
    seam = seams.load_default()
    plan = planner.plan(robot, seam, rate=1000.0)
    return [execution.execute(robot, plan, "computed-torque", rate, physics_rate=1000.0) for rate in (1000.0, 100.0)]


def test_torque_noise_against_a_hand_computation() -> None:
    rate = 5000.0
    t = np.arange(20000) / rate
    rng = np.random.default_rng(1)
    noise = rng.normal(0.0, 3.0, t.size)
    tau = np.column_stack([10 * np.sin(2 * math.pi * 0.5 * t) + noise, np.full(t.size, 7.0)])
    got = sim.noise_figure(t, tau)
    # By hand: a 100-sample (20 ms) mean centred on sample 49 of its window, residual RMS where the whole
    # window fits.
    w = 100
    mean = np.convolve(tau[:, 0], np.ones(w) / w, mode="valid")
    resid = tau[(w - 1) // 2: (w - 1) // 2 + len(mean), 0] - mean
    assert got[0] == pytest.approx(math.sqrt(np.mean(resid ** 2)), rel=1e-9)
    assert got[0] == pytest.approx(3.0, rel=0.03)  # white noise passes almost whole; the 0.5 Hz sine does not
    assert got[1] == pytest.approx(0.0, abs=1e-9)
    assert timeseries.moving_average(t, tau).shape == tau.shape
    # 166.67 Hz: the window is 3 samples (18 ms).
    t_slow = np.arange(600) * 0.006
    assert timeseries._window_samples(t_slow, 0.02) == 3


def test_seam_frame_is_the_plane_of_a_planar_path() -> None:
    s = np.linspace(0, 1, 50)
    tilt = np.array([[1, 0, 0], [0, math.cos(0.3), -math.sin(0.3)], [0, math.sin(0.3), math.cos(0.3)]])
    pts = np.column_stack([0.2 * s, 0.05 * np.sin(6 * s), np.zeros_like(s)]) @ tilt.T + [1.0, 0.2, 0.5]
    frame = weld.seam_frame(pts)
    local = frame.coordinates(pts)
    assert np.max(np.abs(local[:, 2])) < 1e-12  # in plane
    np.testing.assert_allclose(frame.axes @ frame.axes.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame.axes) == pytest.approx(1.0)
    assert local[-1, 0] > local[0, 0] and frame.axes[2, 2] > 0
    assert weld.magnification(0.056, 160.0) == 100.0 and weld.magnification(0.289, 160.0) == 20.0
    assert weld.magnification(10.0, 1.0) == 1.0


def _texts(ax: Any) -> str:
    return " ".join([ax.get_title(), ax.get_xlabel(), ax.get_ylabel()] + [t.get_text() for t in ax.texts])


def test_seam_plot_axes(tmp_path, executions) -> None:
    path, fig = weld.plot_seam(executions, tmp_path / "seam.png")
    assert path.exists() and path.stat().st_size > 10_000
    axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    assert len(axes) == 2
    for ax, ex in zip(axes, executions, strict=True):
        assert "[mm]" in ax.get_xlabel() and "[mm]" in ax.get_ylabel()
        assert ax.get_aspect() == 1.0
        title = ax.get_title()
        assert f"{1e3 * np.max(ex.path_error[ex.weld]):.2g} mm" in title and "deviation drawn ×" in title
        # the scale bar says the magnification
        bars = [c for c in ax.artists if "mm of error" in str(getattr(c, "txt_label", ""))
                or "mm of error" in " ".join(t.get_text() for t in c.findobj(lambda o: hasattr(o, "get_text")))]
        assert bars
    colorbar = [a for a in fig.axes if a not in axes]
    assert colorbar and "path error" in colorbar[0].get_ylabel() and "[mm]" in colorbar[0].get_ylabel()


def test_seam_error_plot_axes(tmp_path, executions) -> None:
    path, fig = weld.plot_seam_error(executions, tmp_path / "seam_error.png")
    assert path.exists()
    (ax,) = fig.axes
    assert ax.get_xlabel() == "arc length along the planned seam s [mm]" and ax.get_ylabel() == "tool-tip error [mm]"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(lab.startswith("1000 Hz: path error") for lab in labels)
    assert any(lab.startswith("100 Hz: path error") for lab in labels)
    # the lines are the errors in mm against the arc length in mm
    line = ax.get_lines()[0]
    s = 1e3 * executions[0].arc_length
    assert line.get_xdata().max() == pytest.approx(s[executions[0].weld].max())
    assert line.get_ydata().max() == pytest.approx(1e3 * executions[0].path_error[executions[0].weld].max())


def test_torque_plot_axes_and_noise_titles(tmp_path, robot, executions) -> None:
    path, fig = weld.plot_torques(executions, tmp_path / "torques.png", robot)
    assert path.exists()
    assert len(fig.axes) == robot.dof
    for i, ax in enumerate(fig.axes):
        assert ax.get_ylabel() == f"q{i + 1} τ [N·m]"
        noise = sim.noise_figure(executions[0].result.t, executions[0].result.tau[:, i])
        assert f"1000 Hz {noise:.3g} N·m" in ax.get_title(loc="left")
        assert "RMS of τ − 20 ms mean" in ax.get_title(loc="left")
    assert fig.axes[-1].get_xlabel() == "t [s]"


def test_arc_length_counts_weld_motion_only(executions) -> None:
    ex = executions[0]
    s = ex.arc_length
    assert s[0] == 0.0 and np.all(np.diff(s) >= 0)
    steps = np.diff(s)
    assert np.all(steps[~(ex.weld[1:] & ex.weld[:-1])] == 0)
    np.testing.assert_allclose(np.linalg.norm(ex.path_offset, axis=1), ex.path_error, rtol=0, atol=1e-15)
