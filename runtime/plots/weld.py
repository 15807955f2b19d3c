"""Plots of an executed weld at the seam's own scale: the path in the seam's plane, the error along the seam,
the commanded torques against the planned ones.

    >>> from armgen.runtime.plots import weld
    >>> weld.plot_seam(executions, "out/seam.png")          # planned vs executed path, error magnified
    >>> weld.plot_seam_error(executions, "out/seam_error.png")   # path error [mm] against arc length [mm]
    >>> weld.plot_torques(executions, "out/torques.png", robot, planned_tau=tau_id)

``executions`` is a sequence of ``welding.Execution`` (one per control rate) of the same plan. The seam's
frame (``seam_frame``) is the best-fit plane of the planned weld path: origin at its centroid, x along the
seam's main direction (start to end), y across it in the plane, z the plane's normal. matplotlib (Agg) is
imported only when something is drawn.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import sim
from ..core.robot import Robot
from ..sim.summaries import joint_labels, rate_label
from . import timeseries

if TYPE_CHECKING:  # pragma: no cover - the plots take executions, the welding layer never imports plots
    from ..welding.execution import Execution

RATE_COLORS = ("#1f5fbf", "#d4661c", "#2a9d4a", "#8e44ad")  # one per control rate, fastest first
RAW_COLORS = ("#b9cdee", "#f3c9a8", "#bfe3c8", "#dcc6ea")  # the same, light: raw samples under the means
PLANNED_COLOR = "#555555"
DPI = 110


@dataclass(frozen=True)
class SeamFrame:
    """The seam's plane: ``origin`` [m] and ``axes`` (3, 3) rows x (along the seam), y (across, in plane),
    z (normal), unit, right-handed, in the base frame."""

    origin: np.ndarray
    axes: np.ndarray

    def coordinates(self, points: np.ndarray) -> np.ndarray:
        """Base-frame points (K, 3) [m] in the seam frame [m]."""
        return (np.asarray(points, dtype=float) - self.origin) @ self.axes.T

    def directions(self, vectors: np.ndarray) -> np.ndarray:
        """Base-frame vectors (K, 3) in the seam frame (rotation only)."""
        return np.asarray(vectors, dtype=float) @ self.axes.T


def seam_frame(points: np.ndarray) -> SeamFrame:
    """The best-fit plane of ``points`` (K, 3) [m] (principal axes): x the direction of largest spread, pointing
    from the first point towards the last; z the normal, pointing up (+z of the base) where it can."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise ValueError(f"seam_frame: expected (K, 3) positions [m] with K >= 2, got shape {p.shape}")
    origin = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - origin, full_matrices=False)
    x, z = vt[0], vt[2]
    if np.dot(p[-1] - p[0], x) < 0:
        x = -x
    if z[2] < 0:
        z = -z
    y = np.cross(z, x)
    return SeamFrame(origin, np.stack([x, y / np.linalg.norm(y), z]))


def _nice(value: float, down: bool = True) -> float:
    """A 1-2-5 number at or below (``down``) / nearest ``value`` > 0."""
    exp = math.floor(math.log10(value))
    base = value / 10 ** exp
    steps = [1.0, 2.0, 5.0, 10.0]
    pick = max(s for s in steps if s <= base + 1e-12) if down else min(steps, key=lambda s: abs(s - base))
    return pick * 10 ** exp


def magnification(max_error: float, extent: float, share: float = 0.05) -> float:
    """The 1-2-5 factor that draws an error of ``max_error`` as about ``share`` of ``extent`` (never below 1)."""
    if not (max_error > 0 and extent > 0):
        return 1.0
    return max(1.0, _nice(share * extent / max_error))


def _weld_runs(weld: np.ndarray) -> list[slice]:
    """Contiguous runs of True in ``weld`` as slices."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], weld.astype(int), [0]])))
    return [slice(a, b) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _share(value: float, limit: float) -> str:
    """``12.6 %``, ``< 0.1 %``: ``value`` as a share of ``limit``."""
    pct = 100.0 * value / limit
    return f"{pct:.1f} %" if pct >= 0.05 else "< 0.1 %"


def _save(fig: Any, out: str | Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    return out


def _weld_mask(ex: Execution) -> np.ndarray:
    return ex.weld if ex.weld.any() else np.ones_like(ex.weld)


def plot_seam(executions: Sequence[Execution], out: str | Path = "seam.png", *, share: float = 0.05,
              title: str | None = None) -> tuple[Path, Any]:
    """The weld path in the seam's plane, one panel per run: the planned path (dashed) and the executed tool
    path with its deviation from the planned path magnified (``magnification``: the largest error drawn as
    ``share`` of the seam's extent) and coloured by the full 3-D path error [mm] (one colour scale for all
    panels); a scale bar says the magnification. Weld instants only. Returns the path and the Figure."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    if not executions:
        raise ValueError("plot_seam: expected at least one execution")
    first = executions[0]
    mask0 = _weld_mask(first)
    frame = seam_frame(first.reference[mask0])
    planned = 1e3 * frame.coordinates(first.reference[mask0])
    extent = float(np.max(np.ptp(planned[:, :2], axis=0)))
    err_max = max(float(np.max(ex.path_error[_weld_mask(ex)])) for ex in executions)
    norm = Normalize(0.0, 1e3 * err_max if err_max > 0 else 1.0)
    cmap = "plasma"
    n = len(executions)
    width = max(5.5, min(7.5, 4.0 + extent / 60.0))
    fig = timeseries.figure(width * n, 5.6)
    axes = fig.subplots(1, n, squeeze=False)[0]
    fig.suptitle(title or "weld path in the seam's plane (best-fit plane of the planned path): planned (dashed) "
                 "and executed, its deviation magnified, colour = path error", fontsize=10)
    collection = None
    for ax, ex in zip(axes, executions, strict=True):
        mask = _weld_mask(ex)
        offset = ex.path_offset if ex.path_offset is not None else ex.tip - ex.reference
        m = magnification(1e3 * float(np.max(ex.path_error[mask])), extent, share)  # both in mm
        nearest = ex.tip - offset  # the planned path's point nearest the tip
        drawn = 1e3 * frame.coordinates(nearest + m * offset)
        err = 1e3 * ex.path_error
        ax.plot(planned[:, 0], planned[:, 1], "--", color="k", lw=0.7, label="planned", zorder=5)
        for run in _weld_runs(mask):
            idx = np.arange(run.start, run.stop)
            idx = idx[:: max(1, len(idx) // 6000)]  # a few thousand segments draw the same picture
            pts = drawn[idx, :2]
            segs = np.stack([pts[:-1], pts[1:]], axis=1)
            collection = LineCollection(segs, cmap=cmap, norm=norm, linewidths=1.4, zorder=3)
            collection.set_array(0.5 * (err[idx][:-1] + err[idx][1:]))
            ax.add_collection(collection)
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.set_xlabel("along the seam x [mm]")
        ax.set_ylabel("across the seam y [mm] (in its plane)")
        ax.grid(True, lw=0.3, color="0.85")
        ax.set_title(f"{rate_label(ex.rate)}: path error max {1e3 * np.max(ex.path_error[mask]):.2g} mm, "
                     f"RMS {1e3 * math.sqrt(np.mean(ex.path_error[mask] ** 2)):.2g} mm\n"
                     f"deviation drawn × {m:g} (in-plane part)", fontsize=9)
        # Scale bar: a round error, drawn at the magnification (about a tenth of the seam's extent).
        e_bar = _nice(0.1 * extent / m, down=False)
        bar = AnchoredSizeBar(ax.transData, m * e_bar, f"{e_bar:g} mm of error (× {m:g}: {m * e_bar:g} mm drawn)",
                              "lower left", pad=0.6, borderpad=0.5, sep=4, frameon=False, size_vertical=0.0,
                              fontproperties={"size": 8})
        bar.size_bar.get_children()[0].set_linewidth(2.5)
        ax.add_artist(bar)
        ax.legend(loc="upper right", fontsize=8)
    if collection is not None:
        bar = fig.colorbar(collection, ax=list(axes), shrink=0.85, pad=0.01)
        bar.set_label("path error |tip − nearest planned point| [mm] (3-D)")
    return _save(fig, out), fig


def plot_seam_error(executions: Sequence[Execution], out: str | Path = "seam_error.png", *,
                    title: str | None = None, max_points: int = timeseries.PLOT_POINTS) -> tuple[Path, Any]:
    """The tool-tip error along the seam: path error [mm] (solid) and the error at the same time (tracking,
    thin) against the planned arc length [mm], every run on one axes. Weld instants only (approach moves
    are gaps). Returns the path and the Figure."""
    if not executions:
        raise ValueError("plot_seam_error: expected at least one execution")
    fig = timeseries.figure(11.0, 4.6)
    ax = fig.subplots()
    for k, ex in enumerate(executions):
        color = RATE_COLORS[k % len(RATE_COLORS)]
        mask = _weld_mask(ex)
        s = 1e3 * ex.arc_length
        e = 1e3 * ex.path_error[mask]
        label = f"{rate_label(ex.rate)}: path error (max {e.max():.2g} mm, RMS {math.sqrt(np.mean(e * e)):.2g} mm)"
        for r, run in enumerate(_weld_runs(mask)):
            ax.plot(*timeseries.envelope(s[run], 1e3 * ex.path_error[run], max_points), color=color, lw=0.9,
                    label=label if r == 0 else None)
            ax.plot(*timeseries.envelope(s[run], 1e3 * ex.tracking_error[run], max_points), color=color, lw=0.5,
                    alpha=0.45, label=f"{rate_label(ex.rate)}: error at the same time (tracking)" if r == 0
                    else None)
    ax.set_xlabel("arc length along the planned seam s [mm]")
    ax.set_ylabel("tool-tip error [mm]")
    ax.set_ylim(bottom=0.0)
    ax.grid(True, lw=0.3, color="0.85")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title or "tool-tip error along the seam (path: distance to the planned path; tracking: distance "
                 "to where the plan is at that instant)", fontsize=10)
    return _save(fig, out), fig


def plot_torques(executions: Sequence[Execution], out: str | Path = "torques.png", robot: Robot | None = None, *,
                 planned_tau: np.ndarray | None = None, planned_t: np.ndarray | None = None,
                 title: str | None = None, max_points: int = timeseries.PLOT_POINTS) -> tuple[Path, Any]:
    """Commanded torque per joint at every rate: raw (light) under its 20 ms moving average, the planned
    motion's inverse dynamics (``planned_tau`` at ``planned_t``, dashed), the effort limit where in range; each
    panel's title gives the noise figure (RMS of τ minus its 20 ms mean) per rate. Returns the path and Figure."""
    if not executions:
        raise ValueError("plot_torques: expected at least one execution")
    n = executions[0].result.tau.shape[1]
    labels = joint_labels(n, robot)
    fig = timeseries.figure(12.0, 1.75 * n + 1.0)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    fig.suptitle(title or "commanded joint torque: raw samples (light) and 20 ms moving average (dark) per "
                 "control rate; planned = inverse dynamics of the plan (dashed)", fontsize=10)
    for i, (ax, lab) in enumerate(zip(axes, labels, strict=True)):
        effort = robot.joints[i].effort if robot is not None else math.inf
        noises = []
        series = []
        for k, ex in enumerate(executions):  # every raw band first, then the means over them
            r = ex.result
            ax.plot(*timeseries.envelope(r.t, r.tau[:, i], max_points), color=RAW_COLORS[k % len(RAW_COLORS)],
                    lw=0.5, label=f"{rate_label(ex.rate)} raw", zorder=1 + k)
            series.append(r.tau[:, i])
        for k, ex in reversed(list(enumerate(executions))):  # the fastest run's mean on top
            r = ex.result
            noise = float(sim.noise_figure(r.t, r.tau[:, i]))
            share = f" ({_share(noise, effort)} of limit)" if math.isfinite(effort) else ""
            noises.append(f"{rate_label(ex.rate)} {noise:.3g} {lab.torque_unit}{share}")
            ax.plot(*timeseries.envelope(r.t, timeseries.moving_average(r.t, r.tau[:, i]), max_points),
                    color=RATE_COLORS[k % len(RATE_COLORS)], lw=1.1, label=f"{rate_label(ex.rate)} 20 ms mean",
                    zorder=10 - k)
        noises.reverse()
        if planned_tau is not None and planned_t is not None:
            ax.plot(*timeseries.envelope(planned_t, planned_tau[:, i], max_points), "--", color="k", lw=0.8,
                    label="planned (inverse dynamics)", zorder=12)
            series.append(planned_tau[:, i])
        timeseries.fit_ylim(ax, *series)
        if math.isfinite(effort):
            for sign in (1, -1):
                ax.axhline(sign * effort, color="0.4", lw=0.7, ls=":")
        ax.set_ylabel(f"{lab.name} τ [{lab.torque_unit}]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_title(f"{lab.name}: torque noise (RMS of τ − 20 ms mean): " + ", ".join(noises), fontsize=8,
                     loc="left")
        ax.grid(True, lw=0.3, color="0.88")
        if i == 0:
            fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=5, fontsize=8)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, out), fig
