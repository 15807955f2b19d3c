"""Time-series plots of closed-loop simulations: tracking per joint, two control rates side by side.

    >>> from armgen.runtime import sim
    >>> from armgen.runtime.plots import timeseries
    >>> timeseries.plot_result(result, "out/tracking", robot=robot)   # tracking.png, tracking.svg

matplotlib is imported only by the plotting functions, and only its Agg
(raster) and SVG canvases are used: no window, no display, no global pyplot
state. ``import armgen.runtime`` never needs it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import sim
from ..core.robot import Robot
from ..sim.summaries import SETTLE, JointLabel, RateComparison, describe, joint_labels, rate_label

PLOT_POINTS = 4000  # samples per plotted line at most (min/max envelope beyond)
FORMATS: tuple[str, ...] = ("png", "svg")
NOISE_WINDOW = sim.NOISE_WINDOW  # [s]: the torque noise figure's moving average (sim.noise_figure)
RAW_COLOR = "#9ccf9c"  # the raw commanded torque, drawn light under its moving average
MEAN_COLOR = "#1b6e1b"


# ---------------------------------------------------------------------------
# Torque signal and noise (numpy only)


def _window_samples(t: np.ndarray, window: float) -> int:
    """The odd number of samples nearest ``window`` seconds at the median sample spacing of ``t`` (>= 1)."""
    if len(t) < 2:
        return 1
    w = max(1, round(window / float(np.median(np.diff(t)))))
    return w if w % 2 else w + 1


def moving_average(t: np.ndarray, y: np.ndarray, window: float = NOISE_WINDOW) -> np.ndarray:
    """The centred moving average of ``y`` (K,) or (K, n) over ``window`` seconds (an odd number of samples,
    see ``_window_samples``); near the ends the window shrinks symmetrically, so the length stays K."""
    y = np.asarray(y, dtype=float)
    w = _window_samples(np.asarray(t, dtype=float), window)
    if w == 1 or len(y) < 3:
        return y.copy()
    half = w // 2
    k = len(y)
    c = np.concatenate([np.zeros((1, *y.shape[1:])), np.cumsum(y, axis=0)])
    i = np.arange(k)
    h = np.minimum(half, np.minimum(i, k - 1 - i))  # symmetric at the ends
    out = (c[i + h + 1] - c[i - h]) / (2 * h + 1).reshape(-1, *([1] * (y.ndim - 1)))
    return out


def draw_torque(ax: Any, t: np.ndarray, tau: np.ndarray, *, effort: float = math.inf, unit: str = "N·m",
                max_points: int = PLOT_POINTS, label: str = "τ", color: str = MEAN_COLOR,
                raw_color: str = RAW_COLOR) -> float:
    """One joint's commanded torque so that the signal shows: the raw samples light (their min/max envelope)
    under the 20 ms moving average, dark; the noise figure (``sim.noise_figure``) in the legend, also as a
    share of ``effort`` where it is finite. Returns the noise figure."""
    noise = float(sim.noise_figure(t, tau))
    share = f", {100 * noise / effort:.1f} % of limit" if math.isfinite(effort) and effort > 0 else ""
    ax.plot(*envelope(t, tau, max_points), color=raw_color, lw=0.6, label=f"{label} raw")
    ax.plot(*envelope(t, moving_average(t, tau), max_points), color=color, lw=1.1,
            label=f"{label} {1e3 * NOISE_WINDOW:g} ms mean (noise {noise:.3g} {unit}{share})")
    fit_ylim(ax, tau)
    return noise


def fit_ylim(ax: Any, *series: np.ndarray, pad: float = 0.12) -> None:
    """Set the y range from the data (not from limit lines drawn later), padded; a limit within it shows."""
    values = np.concatenate([np.ravel(np.asarray(s, dtype=float)) for s in series])
    values = values[np.isfinite(values)]
    lo, hi = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
    margin = pad * max(hi - lo, 1e-6 + 0.02 * max(abs(lo), abs(hi)))
    ax.set_ylim(lo - margin, hi + margin)
    ax.set_autoscaley_on(False)


# ---------------------------------------------------------------------------
# Plots (matplotlib, lazily)


def figure(width: float, height: float) -> Any:
    """A matplotlib Figure on the Agg canvas (no pyplot, no display)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - matplotlib is in the test extra
        raise ImportError("armgen.runtime.plots: plots need matplotlib (pip install matplotlib)") from exc
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_points`` samples of ``y(t)`` keeping each bucket's min and max, in time order.

    Plain striding would alias noise and hide spikes; this keeps the envelope
    (every extreme the eye would see at plot resolution) with real samples.
    """
    k = len(t)
    if k <= max_points or max_points < 4:
        return t, y
    buckets = max_points // 2
    size = -(-k // buckets)
    padded = np.concatenate([y, np.full(buckets * size - k, y[-1])]).reshape(buckets, size)
    base = np.arange(buckets) * size
    i_min = np.minimum(base + padded.argmin(axis=1), k - 1)
    i_max = np.minimum(base + padded.argmax(axis=1), k - 1)
    idx = np.stack([np.minimum(i_min, i_max), np.maximum(i_min, i_max)], axis=1).ravel()
    idx = idx[np.concatenate([[True], np.diff(idx) != 0])]
    return t[idx], y[idx]


def _save(fig: Any, stem: Path, formats: Sequence[str]) -> list[Path]:
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        if fmt not in FORMATS:
            raise ValueError(f"report: format must be one of {', '.join(FORMATS)}, got {fmt!r}")
        path = stem.with_name(f"{stem.name}.{fmt}")
        fig.savefig(path, format=fmt, dpi=110)
        paths.append(path)
    return paths


def error_scale(error: np.ndarray, label: JointLabel) -> tuple[float, str]:
    """SI error [rad or m] → the unit it reads in: mrad/mm, or µrad/µm below 0.05 mrad (a 5 kHz run's
    errors are a few µrad: in mrad every tick label would be 0.00x)."""
    peak = float(np.max(np.abs(error), initial=0.0))
    if peak < 5e-5:
        return 1e6, "µm" if label.prismatic else "µrad"
    return 1e3, label.error_unit


def plot_result(result: sim.SimResult, stem: str | Path, robot: Robot | None = None, *,
                formats: Sequence[str] = FORMATS, settle: float = SETTLE,
                max_points: int = PLOT_POINTS) -> list[Path]:
    """One row per joint: reference / estimate / true angle [deg or mm], tracking error q − q_ref
    [mrad or mm, µrad or µm when that small], commanded torque [N·m or N] (± the effort limit when ``robot`` is given).

    Writes ``<stem>.png`` and ``<stem>.svg`` (``formats``); returns the paths.
    Lines longer than ``max_points`` are drawn as their min/max envelope.
    """
    labels = joint_labels(result.q.shape[1], robot)
    n = len(labels)
    fig = figure(15.0, 1.9 * n + 1.0)
    axes = fig.subplots(n, 3, sharex=True, squeeze=False)
    t = result.t
    fig.suptitle(describe(result, robot), fontsize=9)
    for i, lab in enumerate(labels):
        s = lab.position_scale()
        ax = axes[i, 0]
        ax.plot(*envelope(t, s * result.q_ref[:, i], max_points), "k--", lw=1.0, label="reference")
        ax.plot(*envelope(t, s * result.q_est[:, i], max_points), color="tab:orange", lw=0.8, label="estimate")
        ax.plot(*envelope(t, s * result.q[:, i], max_points), color="tab:blue", lw=0.8, label="true")
        ax.set_ylabel(f"{lab.name} [{lab.position_unit}]")
        ax = axes[i, 1]
        error = result.q[:, i] - result.q_ref[:, i]
        scale, unit = error_scale(error, lab)
        ax.plot(*envelope(t, scale * error, max_points), color="tab:red", lw=0.7)
        if settle > 0:
            ax.axvspan(0, min(settle, t[-1] if len(t) else settle), color="0.9", lw=0)
        ax.axhline(0.0, color="0.5", lw=0.5)
        ax.set_ylabel(f"q − q_ref [{unit}]")
        ax = axes[i, 2]
        effort = robot.joints[i].effort if robot is not None else math.inf
        draw_torque(ax, t, result.tau[:, i], effort=effort, unit=lab.torque_unit, max_points=max_points)
        if math.isfinite(effort):
            for sign in (1, -1):
                ax.axhline(sign * effort, color="0.5", lw=0.6, ls=":")
        ax.legend(loc="upper right", fontsize=6)
        ax.set_ylabel(f"τ [{lab.torque_unit}]")
    axes[0, 0].legend(loc="upper right", fontsize=7)
    axes[0, 0].set_title("angle: reference, estimate, true", fontsize=9)
    axes[0, 1].set_title("tracking error (grey: settling, not in the statistics)", fontsize=9)
    axes[0, 2].set_title("commanded torque: raw (light), 20 ms mean (dark);\nthe effort limit dotted where in range",
                         fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    return _save(fig, Path(stem), formats)


def plot_rates(comparison: RateComparison, stem: str | Path, *, formats: Sequence[str] = FORMATS,
               max_points: int = PLOT_POINTS) -> list[Path]:
    """The two rates side by side: per joint the tracking error at each rate on a shared axis, and the
    per-joint RMS error at both rates (bars, log scale). Writes ``<stem>.png``/``.svg``."""
    low, high = comparison.rates
    labels = comparison.labels
    n = len(labels)
    fig = figure(13.0, 1.8 * n + 3.5)
    grid = fig.add_gridspec(n + 2, 2)
    fig.suptitle(comparison.verdict(), fontsize=9)
    first = None
    for col, rate in enumerate((low, high)):
        r = comparison.results[rate]
        for i, lab in enumerate(labels):
            ax = fig.add_subplot(grid[i, col], sharex=first, sharey=fig.axes[i] if col else None)
            first = first or ax
            ax.plot(*envelope(r.t, 1e3 * (r.q[:, i] - r.q_ref[:, i]), max_points), color="tab:red", lw=0.7)
            ax.axhline(0.0, color="0.5", lw=0.5)
            if comparison.settle > 0:
                ax.axvspan(0, comparison.settle, color="0.9", lw=0)
            if col == 0:
                ax.set_ylabel(f"{lab.name} [{lab.error_unit}]")
            if i == 0:
                ax.set_title(f"q − q_ref at {rate_label(rate)} (status {r.status})", fontsize=9)
            if i == n - 1:
                ax.set_xlabel("t [s]")
    ax = fig.add_subplot(grid[n:, :])
    x = np.arange(n)
    for k, rate in enumerate((low, high)):
        ax.bar(x + (k - 0.5) * 0.4, 1e3 * comparison.rms(rate), width=0.4, label=rate_label(rate))
    ax.set_xticks(x, [lab.name for lab in labels])
    ax.set_yscale("log")
    same = len({lab.prismatic for lab in labels}) == 1
    ax.set_ylabel(f"RMS error after {comparison.settle:g} s [{labels[0].error_unit if same else 'mrad or mm'}]")
    ax.legend(fontsize=8)
    return _save(fig, Path(stem), formats)
