"""A welding plan run through the closed-loop simulator, and the tool tip scored against the planned path.

``execute(robot, plan, rate=...)`` runs the plan through ``sim.simulate`` and
measures the tool tip against the planned path (``Execution``: tracking, path
and torch-axis errors over the weld segments).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import sim
from ..core.robot import Robot
from .planner import Plan

__all__ = ["Execution", "execute"]


@dataclass(frozen=True, eq=False)
class Execution:
    """A plan run through the simulator, and the tool tip against the planned path.

    Attributes:
        plan: the plan.
        result: the ``sim.SimResult`` (at the control instants).
        rate: control rate [Hz].
        tip: simulated tool tip positions [m], base frame, (K, 3) (forward kinematics of the true state).
        reference: planned tool tip at the same instants [m], (K, 3).
        tracking_error: |tip − reference| [m], (K,): the error at the same time.
        path_error: distance from the tip to the planned path [m], (K,): the error across the path,
            whatever the timing (nearest point of the planned polyline within ``window`` seconds).
        axis_error: angle between the simulated and planned torch axes [rad], (K,).
        weld: the instants on weld segments, (K,) bool.
        path_offset: tip − its nearest point on the planned path [m], (K, 3), base frame: the vector whose
            length is ``path_error``.
    """

    plan: Plan
    result: sim.SimResult
    rate: float
    tip: np.ndarray
    reference: np.ndarray
    tracking_error: np.ndarray
    path_error: np.ndarray
    axis_error: np.ndarray
    weld: np.ndarray
    path_offset: np.ndarray | None = None

    @property
    def arc_length(self) -> np.ndarray:
        """Distance travelled along the planned path at each instant [m], (K,): the cumulative length of
        ``reference`` over the weld instants only (constant across approach moves), 0 at the first weld
        instant; the abscissa of an error-along-the-seam plot."""
        steps = np.linalg.norm(np.diff(self.reference, axis=0), axis=1)
        steps = steps * (self.weld[1:] & self.weld[:-1])
        return np.concatenate([[0.0], np.cumsum(steps)])

    def _stat(self, values: np.ndarray) -> tuple[float, float]:
        v = values[self.weld] if self.weld.any() else values
        return float(np.max(v)), float(np.sqrt(np.mean(v * v)))

    @property
    def max_error_mm(self) -> float:
        """Largest distance from the planned path along the seam (weld samples) [mm]."""
        return 1e3 * self._stat(self.path_error)[0]

    @property
    def rms_error_mm(self) -> float:
        """RMS distance from the planned path along the seam [mm]."""
        return 1e3 * self._stat(self.path_error)[1]

    @property
    def max_tracking_mm(self) -> float:
        """Largest |tip − reference| at the same time along the seam [mm]."""
        return 1e3 * self._stat(self.tracking_error)[0]

    @property
    def rms_tracking_mm(self) -> float:
        """RMS |tip − reference| at the same time along the seam [mm]."""
        return 1e3 * self._stat(self.tracking_error)[1]

    def summary(self) -> str:
        """One line: rate, controller and the errors along the seam."""
        ax = self.axis_error[self.weld] if self.weld.any() else self.axis_error
        return (f"{self.result.config.controller} at {self.rate:.2f} Hz: tool-path error along the seam "
                f"max {self.max_error_mm:.4f} mm, RMS {self.rms_error_mm:.4f} mm (at the same time: max "
                f"{self.max_tracking_mm:.4f} mm, RMS {self.rms_tracking_mm:.4f} mm); torch axis max "
                f"{math.degrees(float(np.max(ax))):.4f}°")


def _path_offset(points: np.ndarray, times: np.ndarray, path: np.ndarray, path_rate: float,
                 window: float) -> np.ndarray:
    """Vector [m] from the nearest point of the polyline ``path`` (sampled at ``path_rate`` from t = 0) to
    each point, (K, 3), searching the pieces within ``window`` seconds of each point's time."""
    w = max(1, math.ceil(window * path_rate))
    last = path.shape[0] - 2
    centre = np.clip(np.round(times * path_rate).astype(int), 0, last)
    out = np.empty((points.shape[0], 3))
    offsets = np.arange(-w, w + 1)
    for lo in range(0, points.shape[0], 1000):
        hi = min(points.shape[0], lo + 1000)
        idx = np.clip(centre[lo:hi, None] + offsets, 0, last)
        a, b = path[idx], path[idx + 1]
        ab = b - a
        ap = points[lo:hi, None, :] - a
        u = np.clip(np.sum(ap * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), 1e-30), 0.0, 1.0)
        d = ap - u[..., None] * ab
        nearest = np.argmin(np.sum(d * d, axis=2), axis=1)
        out[lo:hi] = d[np.arange(hi - lo), nearest]
    return out


def execute(robot: Robot, plan: Plan, controller: str = "computed-torque", rate: float | None = None, *,
            config: sim.ControlConfig | None = None, physics_rate: float | None = None,
            window: float = 0.05) -> Execution:
    """Run ``plan`` through ``sim.simulate`` and measure the tool tip against the planned path.

    Args:
        robot: the robot the plan was made for, C backend.
        plan: a ``Plan``.
        controller: a ``sim.CONTROLLERS`` name (default computed torque).
        rate: control rate [Hz]; default the plan's rate. The reference is the plan's samples at that rate
            (every m-th where the plan's rate is a multiple, else interpolated, see ``Plan.at_rate``).
        config: base ``sim.ControlConfig`` (noise, gains, filter, seed...); ``controller``, ``rate`` and the
            physics rate replace its fields. Default ``sim.ControlConfig()``.
        physics_rate: plant integration rate [Hz]; default the plan's rate where it is a multiple of the
            control rate (so runs at different control rates see the same physics), else the control rate.
        window: time window [s] around each instant in which the nearest point of the planned path is sought.

    Returns:
        An ``Execution`` with the tracking and path errors (statistics over the weld segments).

    Raises:
        sim.SimulationError: the run diverged or left the joint limits.
    """
    if robot.name != plan.robot:
        raise ValueError(f"execute: the plan is for {plan.robot}, got robot {robot.name}")
    rate = plan.rate if rate is None else float(rate)
    if physics_rate is None:
        ratio = plan.rate / rate
        physics_rate = plan.rate if ratio >= 1 and abs(ratio - round(ratio)) < 1e-6 * ratio else rate
    base = config or sim.ControlConfig()
    cfg = base.with_(controller=controller, control_rate=rate, physics_rate=physics_rate)
    where, _, q_ref, qd_ref, qdd_ref = plan.at_rate(rate)
    result = sim.simulate(robot, cfg, q_ref, qd_ref, qdd_ref)
    poses = robot.tool_pose(result.q)
    tip = poses[:, :3, 3]
    if where.dtype.kind == "i":
        planned = plan.base_T_tool[where]
        label_at = plan.segment[where]
    else:
        planned = robot.tool_pose(q_ref)
        label_at = plan.segment[np.round(where).astype(int)]
    reference = planned[:, :3, 3]
    # The planned path as a polyline at <= 1 kHz (chords of at most 0.05 mm at 50 mm/s).
    stride = max(1, round(plan.rate / 1000.0))
    path = plan.positions[::stride]
    if (plan.positions.shape[0] - 1) % stride:
        path = np.vstack([path, plan.positions[-1]])
    offset = _path_offset(tip, result.t, path, plan.rate / stride, window)
    cos = np.clip(np.sum(poses[:, :3, 2] * planned[:, :3, 2], axis=1), -1.0, 1.0)
    weld_segments = np.array([seg.label == "weld" for seg in plan.segments])
    return Execution(plan=plan, result=result, rate=rate, tip=tip, reference=reference,
                     tracking_error=np.linalg.norm(tip - reference, axis=1),
                     path_error=np.linalg.norm(offset, axis=1), axis_error=np.arccos(cos),
                     weld=weld_segments[label_at], path_offset=offset)
