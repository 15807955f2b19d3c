"""The main job (``make demo``, ``armgen demo``): a weld on welding7, end to end.

Stages: load and compile the robot; show its kinematics at a few poses;
plan the default seam (a polyline with a weave, ``runtime/welding/seams/default.toml``);
execute it in the compiled closed loop at 5 kHz and at the report's
166.67 Hz; size the motors against the planned motion's inverse dynamics and
the torques the controller commanded at each rate, with a required margin;
draw the robot, the seam at its own scale (error magnified), the error along
the seam, the torques, animate the weld, plot joints and tracking; write
everything under ``out/`` (with ``trajectory.npz`` for the viewer:
``python -m armgen.runtime.plots.viewer --play out/trajectory.npz``) with a
Markdown summary, and print the summary.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import sim
from .core.robot import Robot, load
from .plots import timeseries, viz, weld
from .welding import execution, motors, planner, seams

REPORT_RATE = 1000.0 / 6.0  # the seed report's Ts = 6 ms
FAST_RATE = 5000.0
ANIMATION_FPS = 10.0  # GIF playback rate [frames/s]
ANIMATION_SPEEDUP = 2.0  # × real time: a 22 s weld in an 11 s GIF of ~115 frames (the GIF was half the job)
PLOT_POINTS = 1500  # samples per plotted line (min/max envelope beyond)
ANIMATION_SIZE = (5.0, 5.0)  # [in] at 80 dpi: 400 px square, legible and small


class _Progress:
    """Stage lines with elapsed time, and a text bar for long loops."""

    def __init__(self) -> None:
        self.start = time.perf_counter()
        self._shown = -1

    def stage(self, text: str) -> None:
        print(f"[{time.perf_counter() - self.start:6.1f} s] {text}", flush=True)

    def bar(self, done: int, total: int, width: int = 30) -> None:
        filled = int(width * done / max(total, 1))
        if filled == self._shown and done < total:
            return  # redraw only when the bar grows
        self._shown = filled
        end = "\n" if done >= total else ""
        sys.stdout.write(f"\r           [{'#' * filled}{'.' * (width - filled)}] {done}/{total}{end}")
        sys.stdout.flush()


def _kinematics_lines(robot: Robot) -> list[str]:
    lines = []
    # The model file's [configurations] (welding7: zero, home, ...), or the labelled defaults.
    for label, q in robot.poses().items():
        q_deg = [round(math.degrees(v), 6) if j.type == "revolute" else float(v) for j, v in zip(robot.joints, q,
                                                                                                 strict=True)]
        base_T_tool = robot.tool_pose(q)
        sigma = np.linalg.svd(robot.jacobian(q), compute_uv=False)
        tip = ", ".join(f"{v:.4f}" for v in base_T_tool[:3, 3])
        lines.append(f"- {label}, q = {q_deg} (deg, m for prismatic): tool tip ({tip}) m, Jacobian singular values "
                     f"{', '.join(f'{s:.3g}' for s in sigma)}; gravity torques "
                     f"{', '.join(f'{g:.2f}' for g in robot.gravity_vector(q))} N·m")
    return lines


def _rate_name(rate: float) -> str:
    return f"executed {rate:.0f} Hz" if abs(rate - round(rate)) < 1e-6 else f"executed {rate:.2f} Hz"


def write_trajectory(out: Path, robot: Robot, plan: planner.Plan,
                     executions: dict[float, execution.Execution], points: np.ndarray) -> Path:
    """``trajectory.npz`` (compressed): the fast run at <= 1 kHz as the viewer plays it (``t``, ``q``,
    ``q_ref``, ``path``: the tool tip followed, ``planned``: the planned tool path at <= 1 kHz, ``points``:
    the seam's points, ``joint_names``) with its ``qd``, ``q_est``, ``tau``, ``path_error``, ``weld``;
    every other rate's ``t``, ``q``, ``tau``, ``path_error`` as ``r<rate>_*`` (e.g. ``r166.67_tau``).
    SI units (s, rad, m, N·m)."""
    fast = executions[FAST_RATE]
    r = fast.result
    stride = max(1, round(plan.rate / 1000.0))
    # The viewer replays at tens of frames per second: the fast run's samples at <= 1 kHz keep every visible
    # detail in a sixth of the bytes (its 5 kHz float64 arrays compressed to 31 MB: noise does not compress).
    k = max(1, round(FAST_RATE / 1000.0))
    arrays: dict[str, np.ndarray] = {
        "t": r.t[::k], "q": r.q[::k], "qd": r.qd[::k], "q_est": r.q_est[::k], "tau": r.tau[::k],
        "q_ref": r.q_ref[::k], "path": fast.tip[::k], "planned": plan.positions[::stride], "points": points,
        "path_error": fast.path_error[::k], "weld": fast.weld[::k],
        "joint_names": np.array(robot.joint_names), "rate_hz": np.array(FAST_RATE), "robot": np.array(robot.name)}
    for rate, ex in executions.items():
        if rate != FAST_RATE:
            key = f"r{rate:.2f}".rstrip("0").rstrip(".")
            arrays.update({f"{key}_t": ex.result.t, f"{key}_q": ex.result.q, f"{key}_tau": ex.result.tau,
                           f"{key}_path_error": ex.path_error})
    path = out / "trajectory.npz"
    np.savez_compressed(path, **arrays)
    return path


def run(out: str | Path = "out", *, robot_name: str = "welding7", animation_fps: float = ANIMATION_FPS,
        animation_speedup: float = ANIMATION_SPEEDUP, seam_file: str | Path | None = None,
        margin: float = motors.DEFAULT_MARGIN, catalogue: str | Path | None = None) -> dict[str, Any]:
    """Run the whole job; returns the summary as data (also written to ``out/summary.json``).

    ``margin``: the motor margin required on RMS torque, peak torque and speed in every run [%];
    ``catalogue``: a motor catalogue file (default the EXAMPLE one).
    """
    progress = _Progress()
    out = Path(out)
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0 <= margin < 100:
        raise ValueError(f"demo: margin must be a percentage in [0, 100), got {margin!r}")
    seam_list = seams.load(seam_file) if seam_file else seams.load_default()  # bad input fails before any work
    cat = motors.load_catalogue(catalogue) if catalogue is not None else motors.example_catalogue()
    out.mkdir(parents=True, exist_ok=True)

    progress.stage(f"loading {robot_name} (compiles the generated C once into the cache)")
    robot = load(robot_name)
    progress.stage(f"{robot.name}: {robot.dof} joints, {len(robot.functions)} generated functions, C backend")

    progress.stage(f"planning {len(seam_list)} seam(s) at {FAST_RATE:.0f} Hz (IK per sample, one branch)")
    plan = planner.plan(robot, seam_list, rate=FAST_RATE)
    progress.stage(f"planned {plan.t[-1]:.2f} s of motion, {len(plan.t)} samples, in {plan.planning_time:.2f} s")

    executions = {}
    for rate in (FAST_RATE, REPORT_RATE):
        progress.stage(f"executing the plan: computed torque + Kalman filters at {rate:.2f} Hz, RK4 physics 5 kHz")
        executions[rate] = execution.execute(robot, plan, "computed-torque", rate, physics_rate=FAST_RATE)
    fast = executions[FAST_RATE]

    progress.stage(f"sizing the motors ({cat.source}) against the planned and the commanded torques, "
                   f"{margin:g} % margin")
    runs: dict[str, Any] = {"planned": (plan.t, plan.q, plan.qd, plan.qdd)}
    for rate, ex in executions.items():
        # allow_failed: a run that saturated still finished; a diverged one raised in execute already.
        runs[_rate_name(rate)] = motors.Trajectory.from_sim(ex.result, "commanded", allow_failed=True)
    sizing = motors.compare(robot, runs, cat, min_margin=margin)
    (out / "motors.md").write_text(sizing.to_markdown() + "\n", encoding="utf-8")
    (out / "motors.json").write_text(sizing.to_json() + "\n", encoding="utf-8")

    progress.stage("drawing the robot, the seam at its own scale, the error along it, the torques")
    points = np.concatenate([s.points for s in plan.seams])  # the seams' reference ("desire") points
    planned = plan.base_T_tool[:, :3, 3]
    ordered = [executions[r] for r in (FAST_RATE, REPORT_RATE)]
    viz.render(robot, plan.q[0], planned=planned, points=points, out=out / "robot.png",
               title=f"{robot.name} at the seam start")
    viz.render(robot, fast.result.q[-1], path=fast.tip, planned=planned, points=points,
               out=out / "weld_path.png", title="tool path followed (5 kHz) and planned (dashed); the seam at "
               "its own scale: seam.png")
    weld.plot_seam(ordered, out / "seam.png")
    weld.plot_seam_error(ordered, out / "seam_error.png", max_points=PLOT_POINTS)
    planned_run = sizing.cases["planned"]
    weld.plot_torques(ordered, out / "torques.png", robot, planned_tau=planned_run.tau_load, planned_t=planned_run.t,
                      max_points=PLOT_POINTS)
    # 1500 points per line: the min/max envelope at a 1200-pixel-wide panel loses nothing visible, and the
    # 112 k-sample lines drew in ~4 s each at 4000.
    viz.plot_joints(fast.result.t, fast.result.q, fast.result.qd, fast.result.tau, out=out / "joints.png",
                    robot=robot, max_points=PLOT_POINTS)
    timeseries.plot_result(fast.result, out / "tracking", robot, formats=("png",), max_points=PLOT_POINTS)
    npz = write_trajectory(out, robot, plan, executions, points)

    progress.stage(f"animating the weld ({animation_fps:g} frames per second at {animation_speedup:g}× real time)")
    animation = viz.animate(robot, fast.result.q, t=fast.result.t, out=out / "weld.gif", fps=animation_fps,
                            speedup=animation_speedup, size=ANIMATION_SIZE, path=fast.tip, planned=planned,
                            points=points, progress=progress.bar)

    seam_rows = []
    for rate, ex in executions.items():
        noise = sim.torque_noise(ex.result)  # the summaries' figure (after the settle time), as `simulate` reports
        effort = np.array([j.effort for j in robot.joints])
        seam_rows.append({
            "rate_hz": rate, "path_error_max_mm": ex.max_error_mm, "path_error_rms_mm": ex.rms_error_mm,
            "tracking_error_max_mm": ex.max_tracking_mm, "tracking_error_rms_mm": ex.rms_tracking_mm,
            "status": ex.result.status_line(),  # "ok" only when nothing was clipped and no limit was reached
            "torque_noise": {j: float(v) for j, v in zip(robot.joint_names, noise, strict=True)},
            "torque_noise_pct_of_limit": {j: float(100 * v / e) if math.isfinite(e) else None
                                          for j, v, e in zip(robot.joint_names, noise, effort, strict=True)},
        })
    files = ["summary.md", "summary.json", "motors.md", "motors.json", "robot.png", "weld_path.png", "seam.png",
             "seam_error.png", "torques.png", "joints.png", "tracking.png", npz.name,
             *(p.name for p in animation.files)]
    summary = {
        "robot": robot.name,
        "motion_s": float(plan.t[-1]),
        "planning_s": plan.planning_time,
        "seam_errors": seam_rows,
        "motors_ok": bool(sizing.ok),
        "motors_margin_pct": float(margin),
        "motors_status": sizing.status(),
        "motors_failed": sizing.failed,
        "animation": [str(p) for p in animation.files],
        "animation_frames": animation.frames,
        "animation_s": animation.wall,
        "files": files,
        "wall_s": time.perf_counter() - progress.start,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    text = _markdown(robot, plan, summary, sizing)
    (out / "summary.md").write_text(text, encoding="utf-8")
    progress.stage(f"wrote {out}/: {', '.join(files)}")
    print()
    print(text)
    return summary


def _markdown(robot: Robot, plan: planner.Plan, summary: dict[str, Any], sizing: motors.SizingComparison) -> str:
    rows = "\n".join(
        f"| {r['rate_hz']:.2f} Hz | {r['path_error_max_mm']:.4f} | {r['path_error_rms_mm']:.4f} | "
        f"{r['tracking_error_max_mm']:.4f} | {r['tracking_error_rms_mm']:.4f} | {r['status']} |"
        for r in summary["seam_errors"])
    names = robot.joint_names
    noise_rows = "\n".join(
        f"| {r['rate_hz']:.2f} Hz | " + " | ".join(
            f"{r['torque_noise'][n]:.3g}" + (f" ({r['torque_noise_pct_of_limit'][n]:.1f} %)"
                                            if r['torque_noise_pct_of_limit'][n] is not None else "")
            for n in names) + " |" for r in summary["seam_errors"])
    verdict = ("every joint keeps the margin in every run" if sizing.ok else
               "**FAIL**: " + "; ".join(sizing.failure_lines()))
    return f"""# armgen demo: a weld on {robot.name}

![the seam at its own scale](seam.png)

## Kinematics

{chr(10).join(_kinematics_lines(robot))}

## The weld

{len(plan.seams)} seam(s), {summary['motion_s']:.2f} s of motion planned at {plan.rate:.0f} Hz in
{summary['planning_s']:.2f} s ({len(plan.t)} samples, one IK branch throughout).

Executed by computed torque with per-joint Kalman filters on noisy encoders,
RK4 physics at 5 kHz. Tool-tip error along the seam [mm] (path: distance to the planned path;
tracking: distance to where the plan is at that instant); plots: `seam.png` (the path in the seam's
plane, error magnified), `seam_error.png` (error against arc length, both rates):

| control rate | path max | path RMS | tracking max | tracking RMS | status |
|---|---|---|---|---|---|
{rows}

Commanded torque noise per joint, RMS of τ minus its 20 ms moving average [N·m] (share of the
effort limit); plot: `torques.png`:

| control rate | {' | '.join(names)} |
|---|{'---|' * len(names)}
{noise_rows}

## Motors (EXAMPLE catalogue, not real products)

Required margin {summary['motors_margin_pct']:g} %: {verdict}.

{sizing.to_markdown(details=False)}
Full per-run tables: `motors.md`.

Trajectory for the viewer: `python -m armgen.runtime.plots.viewer --play trajectory.npz` (in this folder).

Wall time of the whole job: {summary['wall_s']:.1f} s (animation {summary['animation_s']:.1f} s,
{summary['animation_frames']} frames).
"""
