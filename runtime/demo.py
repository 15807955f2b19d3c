"""The main job (``make demo``, ``armgen demo``): a weld on welding7, end to end.

Stages: load and compile the robot; show its kinematics at a few poses;
plan the default seam (a polyline with a weave, ``runtime/welding/seams/default.toml``);
execute it in the compiled closed loop at 5 kHz and at the report's
166.67 Hz; size the motors along the planned motion; draw the robot, the
seam and the path followed, animate the weld, plot joints and tracking; write
everything under ``out/`` with a Markdown summary, and print the summary.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .core.robot import Robot, load
from .plots import timeseries, viz
from .welding import execution, motors, planner, seams

REPORT_RATE = 1000.0 / 6.0  # the seed report's Ts = 6 ms
FAST_RATE = 5000.0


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


def run(out: str | Path = "out", *, robot_name: str = "welding7", animation_fps: float = 12.0,
        seam_file: str | Path | None = None) -> dict[str, Any]:
    """Run the whole job; returns the summary as data (also written to ``out/summary.json``)."""
    progress = _Progress()
    out = Path(out)
    seam_list = seams.load(seam_file) if seam_file else seams.load_default()  # bad input fails before any work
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

    progress.stage("sizing the motors along the planned motion (EXAMPLE catalogue)")
    sizing = motors.size(robot, (plan.t, plan.q, plan.qd, plan.qdd))
    (out / "motors.md").write_text(sizing.to_markdown() + "\n", encoding="utf-8")
    (out / "motors.json").write_text(sizing.to_json() + "\n", encoding="utf-8")

    progress.stage("drawing the robot, the seam and the tool path")
    points = np.concatenate([s.points for s in plan.seams])  # the seams' reference ("desire") points
    planned = plan.base_T_tool[:, :3, 3]
    viz.render(robot, plan.q[0], planned=planned, points=points, out=out / "robot.png",
               title=f"{robot.name} at the seam start")
    viz.render(robot, fast.result.q[-1], path=fast.tip, planned=planned, points=points,
               out=out / "weld_path.png", title="tool path followed (5 kHz) and planned (dashed)")
    viz.plot_joints(fast.result.t, fast.result.q, fast.result.qd, fast.result.tau, out=out / "joints.png",
                    robot=robot)
    timeseries.plot_result(fast.result, out / "tracking", robot)

    progress.stage(f"animating the weld ({animation_fps:g} frames per second of motion)")
    animation = viz.animate(robot, fast.result.q, t=fast.result.t, out=out / "weld.gif", fps=animation_fps,
                            path=fast.tip, planned=planned, points=points, progress=progress.bar)

    seam_rows = []
    for rate, ex in executions.items():
        seam_rows.append({
            "rate_hz": rate, "path_error_max_mm": ex.max_error_mm, "path_error_rms_mm": ex.rms_error_mm,
            "tracking_error_max_mm": ex.max_tracking_mm, "tracking_error_rms_mm": ex.rms_tracking_mm,
        })
    summary = {
        "robot": robot.name,
        "motion_s": float(plan.t[-1]),
        "planning_s": plan.planning_time,
        "seam_errors": seam_rows,
        "motors_ok": bool(sizing.ok),
        "animation": [str(p) for p in animation.files],
        "wall_s": time.perf_counter() - progress.start,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    text = _markdown(robot, plan, summary, sizing)
    (out / "summary.md").write_text(text, encoding="utf-8")
    progress.stage(f"wrote {out}/: summary.md, motors.md, robot.png, weld_path.png, joints.png, tracking.*, "
                   f"weld.gif")
    print()
    print(text)
    return summary


def _markdown(robot: Robot, plan: planner.Plan, summary: dict[str, Any], sizing: motors.SizingResult) -> str:
    rows = "\n".join(
        f"| {r['rate_hz']:.2f} Hz | {r['path_error_max_mm']:.4f} | {r['path_error_rms_mm']:.4f} | "
        f"{r['tracking_error_max_mm']:.4f} | {r['tracking_error_rms_mm']:.4f} |" for r in summary["seam_errors"])
    return f"""# armgen demo: a weld on {robot.name}

![the weld](weld_path.png)

## Kinematics

{chr(10).join(_kinematics_lines(robot))}

## The weld

{len(plan.seams)} seam(s), {summary['motion_s']:.2f} s of motion planned at {plan.rate:.0f} Hz in
{summary['planning_s']:.2f} s ({len(plan.t)} samples, one IK branch throughout).

Executed by computed torque with per-joint Kalman filters on noisy encoders (σ = 1e-4 rad),
RK4 physics at 5 kHz. Tool-tip error along the seam [mm] (path: distance to the planned path;
tracking: distance to where the plan is at that instant):

| control rate | path max | path RMS | tracking max | tracking RMS |
|---|---|---|---|---|
{rows}

## Motors (EXAMPLE catalogue, not real products)

{sizing.to_markdown()}

Wall time of the whole job: {summary['wall_s']:.1f} s.
"""
