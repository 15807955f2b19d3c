"""``python -m bench --only topp``: a time-optimal, torque-limited transit of welding7 (issue 18).

The transit of the two-seam plan of tests/test_motion_topp.py (``SEAMS``, between the end of seam a and
the start of seam b: a straight joint path), timed three ways on the same path and limits (80 % of the
speed limits, 160 rad/s² of acceleration, 80 % of the effort limits):

* armgen (``armgen.runtime.motion.topp.time_optimal_line``, numpy, torques from the generated dynamics);
* the ``toppra`` package (TOPP-RA's authors' implementation; seidel LP solver, collocation, the same
  grid; its torques from the same generated ``inverse_dynamics``, called by toppra per grid point);
* the planner's quintic in time (``transit_timing="quintic"``): its duration from the speed and
  acceleration bounds alone, and the peak torque it then needs.

Then the plan with the time-optimal transit is run through the simulator (computed torque at 1 kHz) and
the peak commanded torque over the limit reported. Timings: medians over rounds, interleaved, one run.
Targets: armgen within 1 % of toppra's time, computed at least as fast.
"""

from __future__ import annotations

import argparse
import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from armgen.runtime import build, load, planner
from armgen.runtime.motion import topp
from armgen.runtime.welding import execution
from armgen.runtime.welding.seams import Move, Seam

from . import system
from .report import write_results

ROUNDS = 21
FINE = 1000  # a second, finer grid for the compute times
MOVE = Move(0.03, 0.05)
SEAMS = (Seam.line([0.9, -0.1, 0.4], [0.9, 0.1, 0.4], speed=0.04, approach=MOVE, retract=MOVE, name="a"),
         Seam.line([0.8, 0.3, 0.5], [0.7, 0.4, 0.5], speed=0.04, approach=MOVE, retract=MOVE, name="b"))
CONFIG = {"rate": 1000.0, "transit_scale": 0.8, "max_joint_acceleration": 200.0, "transit_torque_scale": 0.8}


def _toppra(robot: Any, q0: np.ndarray, q1: np.ndarray, grid: np.ndarray, limits: topp.Limits) -> Callable[[], float]:
    import toppra
    from toppra import algorithm, constraint

    logging.getLogger("toppra").setLevel(logging.ERROR)
    path = toppra.SplineInterpolator([0.0, 1.0], np.stack([q0, q1]))
    colloc = constraint.DiscretizationType.Collocation

    def two(v: np.ndarray) -> np.ndarray:
        return np.stack([-v, v], axis=1)

    def solve() -> float:
        cs = [constraint.JointVelocityConstraint(two(limits.velocity)),
              constraint.JointAccelerationConstraint(two(limits.acceleration), discretization_scheme=colloc),
              constraint.JointTorqueConstraint(robot.inverse_dynamics, two(limits.effort), np.zeros(robot.dof),
                                               discretization_scheme=colloc)]
        _, sd, _ = algorithm.TOPPRA(cs, path, gridpoints=grid, solver_wrapper="seidel").compute_parameterization(0, 0)
        return float(np.sum(2 * np.diff(grid) / (sd[1:] + sd[:-1])))

    return solve


def _race(robot: Any, q0: np.ndarray, q1: np.ndarray, limits: topp.Limits, points: int,
          theirs: Callable[[], float]) -> tuple[float, float, list[float], list[float]]:
    """(armgen's duration, toppra's, armgen's compute times [s], toppra's), interleaved rounds."""
    t_ours, t_theirs = [], []
    d_ours = d_theirs = math.nan
    for _ in range(ROUNDS):
        t = time.perf_counter()
        d_ours = topp.time_optimal_line(robot, q0, q1, limits, points)[0].duration
        t_ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        d_theirs = theirs()
        t_theirs.append(time.perf_counter() - t)
    return d_ours, d_theirs, t_ours, t_theirs


def run(args: argparse.Namespace, phase: Callable[[str], None]) -> int:
    robot = load("welding7", backend="c")
    phase("planning the two seams (time-optimal and quintic transits) ...")
    fast = planner.plan(robot, list(SEAMS), **CONFIG)
    slow = planner.plan(robot, list(SEAMS), transit_timing="quintic", **CONFIG)
    (seg,) = [s for s in fast.segments if s.label == "transit"]
    (seg_q,) = [s for s in slow.segments if s.label == "transit"]
    q0, q1 = fast.q[seg.start], fast.q[seg.stop]
    # The planner's transit bounds (PlannerConfig: transit_scale of the speed and acceleration bounds,
    # transit_torque_scale of the effort limits) and its grid.
    cfg = planner.PlannerConfig(**CONFIG)
    limits = topp.Limits.of(robot, velocity_scale=cfg.velocity_scale * cfg.transit_scale,
                            acceleration=np.asarray(cfg.max_joint_acceleration) * cfg.transit_scale,
                            effort_scale=cfg.transit_torque_scale)
    points = topp.grid_points(q0, q1, cfg.topp_points_per_radian)
    ours = topp.time_optimal_line(robot, q0, q1, limits, points)[0]
    theirs = _toppra(robot, q0, q1, ours.s, limits)

    phase(f"timing armgen topp vs toppra ({points} and {FINE} grid points, {ROUNDS} interleaved rounds) ...")
    theirs()  # warm (imports, first calls)
    d_ours, d_theirs, t_ours, t_theirs = _race(robot, q0, q1, limits, points, theirs)
    fine = _race(robot, q0, q1, limits, FINE, _toppra(robot, q0, q1, np.linspace(0.0, 1.0, FINE), limits))

    effort = np.array([j.effort for j in robot.joints])
    vel = np.array([j.velocity for j in robot.joints])

    def peaks(plan: planner.Plan, s: planner.Segment) -> tuple[float, float]:
        sl = slice(s.start, s.stop + 1)
        tau = robot.inverse_dynamics(plan.q[sl], plan.qd[sl], plan.qdd[sl])
        return float(np.max(np.abs(tau) / effort)), float(np.max(np.abs(plan.qd[sl]) / vel))

    phase("running the time-optimal plan through the simulator (computed torque, 1 kHz) ...")
    run_fast = execution.execute(robot, fast).result
    sl = slice(seg.start, seg.stop + 1)
    res = {
        "robot": "welding7", "system": system.describe(build.compiler() or ["cc"]), "config": CONFIG,
        "grid_points": points,
        "limits": {"velocity": limits.velocity.tolist(), "acceleration": limits.acceleration.tolist(),
                   "effort": limits.effort.tolist()},
        "transit_s": {"armgen_topp": d_ours, "toppra": d_theirs, "planner_quintic": seg_q.t1 - seg_q.t0,
                      "planned_topp_rounded_to_samples": seg.t1 - seg.t0},
        "compute_ms": {"armgen_topp": 1e3 * float(np.median(t_ours)), "toppra": 1e3 * float(np.median(t_theirs))},
        "fine_grid": {"points": FINE, "transit_s": {"armgen_topp": fine[0], "toppra": fine[1]},
                      "compute_ms": {"armgen_topp": 1e3 * float(np.median(fine[2])),
                                     "toppra": 1e3 * float(np.median(fine[3]))}},
        "planned_peak_tau_over_limit": {"topp": peaks(fast, seg)[0], "quintic": peaks(slow, seg_q)[0]},
        "planned_peak_speed_over_limit": {"topp": peaks(fast, seg)[1], "quintic": peaks(slow, seg_q)[1]},
        "executed": {"status": run_fast.status_line(),
                     "transit_peak_tau_over_limit": float(np.max(np.abs(run_fast.tau[sl]) / effort)),
                     "plan_peak_tau_over_limit": float(np.max(np.abs(run_fast.tau) / effort))},
    }
    rel = max(abs(d_ours - d_theirs) / d_theirs, abs(fine[0] - fine[1]) / fine[1])
    f = res["fine_grid"]
    res["targets"] = {"within_1pct_of_toppra": rel <= 0.01,
                      "at_least_as_fast": res["compute_ms"]["armgen_topp"] <= res["compute_ms"]["toppra"]
                      and f["compute_ms"]["armgen_topp"] <= f["compute_ms"]["toppra"]}
    md = markdown(res, rel)
    print(md)
    md_path, _ = write_results(args.out, "topp", md, res)
    print(f"wrote {md_path}")
    return 0 if rel <= 0.01 else 1


def markdown(res: dict[str, Any], rel: float) -> str:
    s, t, c, f = res["system"], res["transit_s"], res["compute_ms"], res["fine_grid"]
    ex = res["executed"]
    lines = [
        "# Time-optimal transit, welding7 (`python -m bench --only topp`)", "",
        f"{s.get('date', '')}, {s.get('cpu', '')}. The transit between the two seams of bench/topp.py "
        f"(a straight joint path, {res['grid_points']} grid points), limits: 80 % of the speed limits, "
        "160 rad/s², 80 % of the effort limits. Compute time: median of "
        f"{ROUNDS} interleaved rounds, one run.", "",
        "| timing | transit [s] | compute [ms] | planned peak torque / limit | planned peak speed / limit |",
        "|---|---:|---:|---:|---:|",
        f"| armgen `motion.topp` | {t['armgen_topp']:.4f} ({t['planned_topp_rounded_to_samples']:.3f} in the plan, "
        f"whole samples) | {c['armgen_topp']:.2f} | {res['planned_peak_tau_over_limit']['topp']:.3f} | "
        f"{res['planned_peak_speed_over_limit']['topp']:.3f} |",
        f"| toppra 0.6 (seidel, collocation) | {t['toppra']:.4f} | {c['toppra']:.2f} | | |",
        f"| armgen `motion.topp`, {f['points']} grid points | {f['transit_s']['armgen_topp']:.4f} | "
        f"{f['compute_ms']['armgen_topp']:.2f} | | |",
        f"| toppra, {f['points']} grid points | {f['transit_s']['toppra']:.4f} | {f['compute_ms']['toppra']:.2f} | | |",
        f"| planner quintic (before) | {t['planner_quintic']:.4f} | | "
        f"{res['planned_peak_tau_over_limit']['quintic']:.3f} | "
        f"{res['planned_peak_speed_over_limit']['quintic']:.3f} |",
        "",
        f"armgen vs toppra: at most {100 * rel:.2g} % apart in time, {c['toppra'] / c['armgen_topp']:.2f}x its "
        f"speed ({f['compute_ms']['toppra'] / f['compute_ms']['armgen_topp']:.2f}x on {f['points']} points). "
        f"Executed (computed torque at 1 kHz, simulator): {ex['status']}; peak |τ| / limit on the transit "
        f"{ex['transit_peak_tau_over_limit']:.3f} (planned for ≤ 0.8), over the whole plan "
        f"{ex['plan_peak_tau_over_limit']:.3f}.", "",
        "Targets (issue 18): within 1 % of toppra's time: " + ("met" if res["targets"]["within_1pct_of_toppra"]
                                                              else "NOT met")
        + "; computed at least as fast: " + ("met" if res["targets"]["at_least_as_fast"] else "NOT met") + "."]
    return "\n".join(lines) + "\n"
