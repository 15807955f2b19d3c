"""One variant of a study, end to end in this process: one row of results.

``evaluate_variant(study, variant)``: the robot (a parametric build bound to the variant's parameters, with
its payload folded into the last link), the plan of every seam at the physics rate (``welding.planner.plan``:
IK of every sample, so an unreachable seam fails here), its execution at each control rate
(``welding.execution.execute``), the motor sizing against the planned motion and every executed run's commanded
torques with the required margin (``welding.motors.compare``), and the verdict. The same pieces, in the same
order, as the demo's job (``armgen.runtime.demo.run``).

A design that does not work (a seam it cannot reach, a run that diverged, an error or a margin beyond the
study's limits) is a row with ``status = "fail"`` and the reason; anything else that goes wrong is a row with
``status = "error"`` and the exception: no variant ever stops a study.

Per-process caches (a Dask worker keeps them between tasks): the loaded robot per build (``load`` compiles into
the per-user cache once; a worker loads it once), the parsed seams and catalogues, and the last few plans (a
plan depends on the model parameters only: the control axes share it).
"""

from __future__ import annotations

import hashlib
import math
import os
import socket
import time
import traceback
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import sim
from ..core import tomlfile
from ..core.robot import Robot, load
from ..sim.summaries import rate_label
from ..welding import execution, motors, planner, seams
from .study import Study, Variant

__all__ = ["PLAN_CACHE", "UnsupportedError", "bind", "evaluate_batch", "evaluate_variant", "model_parameters",
           "robot_for", "snap_rate", "warm"]

PLAN_CACHE = 2  # plans kept per process (a 22 s plan at 5 kHz is ~40 MB)
_ROBOTS: dict[str, Robot] = {}
_SEAMS: dict[str, list[seams.Seam]] = {}
_CATALOGUES: dict[str, motors.Catalogue] = {}
_PLANS: OrderedDict[tuple[Any, ...], planner.Plan | planner.PlanningError] = OrderedDict()


class UnsupportedError(RuntimeError):
    """The build cannot do what the variant asks (model parameters on a build without a bound simulator)."""


def robot_for(study: Study) -> Robot:
    """The study's robot, loaded once per process."""
    robot = _ROBOTS.get(study.robot)
    if robot is None:
        robot = _ROBOTS[study.robot] = load(study.robot, backend="c")
    return robot


def warm(study: Study) -> str:
    """Load the study's robot into this process's cache (``client.run(warm, study)`` on every worker); returns
    its name."""
    return robot_for(study).name


def _seams(study: Study) -> list[seams.Seam]:
    key = hashlib.sha256(study.seams_text.encode()).hexdigest()
    if key not in _SEAMS:
        _SEAMS[key] = seams.loads(study.seams_text, study.seams_source)
    return _SEAMS[key]


def _catalogue(study: Study, name: str) -> motors.Catalogue:
    text = study.catalogues[name]
    key = hashlib.sha256(text.encode()).hexdigest()
    if key not in _CATALOGUES:
        data = tomlfile.parse_text(text, name, motors.CatalogueError)
        _CATALOGUES[key] = motors.parse_catalogue(data, "EXAMPLE catalogue" if name == "example" else name)
    return _CATALOGUES[key]


def snap_rate(rate: float, physics_rate: float) -> float:
    """The control rate actually run: ``physics_rate / m`` for the whole m nearest ``physics_rate / rate`` (the
    plant is integrated at the physics rate, a whole number of steps per control period) [Hz]."""
    return physics_rate / max(1, round(physics_rate / rate))


def model_parameters(study: Study, values: dict[str, Any]) -> np.ndarray | None:
    """The parametric build's ``p`` for a variant: the nominal values, the variant's parameter axes, and its
    payload (a point mass [kg] at the tool frame's origin) folded into the last link: mass, centre of mass and
    inertia about the new centre (parallel axes). None when the variant changes no model parameter."""
    names = list(study.parameters)
    changed = {k: float(v) for k, v in values.items() if k in names}
    payload = float(values.get("payload", 0.0))
    if not changed and payload == 0.0:
        return None
    p = np.array(study.nominal, dtype=float)
    for k, v in changed.items():
        p[names.index(k)] = v
    if payload > 0.0:
        _fold_payload(study, names, p, payload)
    return p


def _fold_payload(study: Study, names: list[str], p: np.ndarray, payload: float) -> None:
    link = study.last_link
    tag = f"link{study.dof}"  # the parametric build's names: link<i>_mass, link<i>_com_x, link<i>_Ixx, ...

    def value(key: str, fixed: float) -> float:
        return float(p[names.index(key)]) if key in names else fixed

    mass = value(f"{tag}_mass", float(link.get("mass", 0.0)))
    fixed_com = link.get("com", (0.0, 0.0, 0.0))
    com = np.array([value(f"{tag}_com_{ax}", float(c)) for ax, c in zip("xyz", fixed_com, strict=True)])
    inertia = np.array(link.get("inertia", np.zeros((3, 3))), dtype=float)
    for i, ax in enumerate("xyz"):
        inertia[i, i] = value(f"{tag}_I{ax}{ax}", inertia[i, i])
    for (i, j), pair in (((0, 1), "xy"), ((0, 2), "xz"), ((1, 2), "yz")):
        inertia[i, j] = inertia[j, i] = value(f"{tag}_I{pair}", inertia[i, j])
    at = np.array(study.tool_xyz, dtype=float)  # the tool frame's origin in the last link's frame [m]
    total = mass + payload
    new_com = (mass * com + payload * at) / total

    def shift(m: float, d: np.ndarray) -> np.ndarray:  # a point mass m at offset d from the new centre
        return m * (float(d @ d) * np.eye(3) - np.outer(d, d))

    new_inertia = inertia + shift(mass, com - new_com) + shift(payload, at - new_com)
    targets = {f"{tag}_mass": (mass, total)}
    targets.update({f"{tag}_com_{ax}": (com[i], new_com[i]) for i, ax in enumerate("xyz")})
    targets.update({f"{tag}_I{ax}{ax}": (inertia[i, i], new_inertia[i, i]) for i, ax in enumerate("xyz")})
    targets.update({f"{tag}_I{pair}": (inertia[i, j], new_inertia[i, j])
                    for (i, j), pair in (((0, 1), "xy"), ((0, 2), "xz"), ((1, 2), "yz"))})
    for key, (before, after) in targets.items():
        if key in names:
            p[names.index(key)] = after
        elif abs(after - before) > 1e-12 * max(1.0, abs(before)):
            raise UnsupportedError(f"payload: {study.robot_name} does not take {key} as a parameter, and a "
                                   f"{payload:g} kg payload at the tool changes it ({before:.6g} -> {after:.6g})")


def bind(robot: Robot, p: np.ndarray | None) -> Robot:
    """The robot at model parameters ``p`` (None: as built)."""
    if p is None:
        return robot
    at = getattr(robot, "at", None)
    if at is None:
        raise UnsupportedError(f"{robot.name}: this build cannot bind model parameters (no Robot.at): model-parameter "
                          f"and payload axes need a parametric build with a compiled IK and simulator")
    return at(p)


def _plan(study: Study, robot: Robot, p: np.ndarray | None) -> planner.Plan | planner.PlanningError:
    key = (study.robot, study.fingerprint, None if p is None else p.tobytes(), study.physics_rate)
    if key in _PLANS:
        _PLANS.move_to_end(key)
        return _PLANS[key]
    try:
        result: planner.Plan | planner.PlanningError = planner.plan(robot, _seams(study), rate=study.physics_rate)
    except planner.PlanningError as exc:
        result = exc
    _PLANS[key] = result
    while len(_PLANS) > PLAN_CACHE:
        _PLANS.popitem(last=False)
    return result


def _config(study: Study, values: dict[str, Any]) -> sim.ControlConfig:
    changes = {k: v for k, v in values.items() if k in sim.ControlConfig.__dataclass_fields__ and k != "control_rate"}
    return study.control.with_(**changes) if changes else study.control


def evaluate_variant(study: Study, variant: Variant) -> dict[str, Any]:
    """Run one variant; returns its row (see ``columns`` for the fields). Never raises for the variant's own
    failures (status ``fail`` or ``error``)."""
    started, cpu = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {"variant": variant.index, "key": variant.key, **variant.values}
    try:
        _evaluate(study, variant.values, row)
    except Exception as exc:  # a variant never stops the study: its error is its row
        frame = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" (at {os.path.basename(frame.filename)}:{frame.lineno})" if frame else ""
        row["status"] = "error"
        row["reason"] = f"{type(exc).__name__}: {exc}".strip()
        row["error"] = f"{type(exc).__name__}: {exc}{where}"
    row["eval_s"] = time.perf_counter() - started
    row["cpu_s"] = time.process_time() - cpu  # below eval_s where other jobs share the cores
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


def evaluate_batch(study: Study, variants: Sequence[Variant]) -> list[dict[str, Any]]:
    """``evaluate_variant`` of each (one Dask task)."""
    return [evaluate_variant(study, v) for v in variants]


def _fail(row: dict[str, Any], reasons: list[str]) -> None:
    row["status"] = "fail" if reasons else "pass"
    row["reason"] = "; ".join(reasons)


def _evaluate(study: Study, values: dict[str, Any], row: dict[str, Any]) -> None:
    base = robot_for(study)
    p = model_parameters(study, values)
    robot = bind(base, p)
    rates = ([snap_rate(float(values["control_rate"]), study.physics_rate)] if "control_rate" in values
             else [snap_rate(r, study.physics_rate) for r in study.rates])
    row["rates_hz"] = ";".join(f"{r:.6g}" for r in rates)
    catalogue = _catalogue(study, str(values.get("catalogue", next(iter(study.catalogues)))))
    margin = float(values.get("margin", study.margin))
    reasons: list[str] = []

    plan = _plan(study, robot, p)
    if isinstance(plan, planner.PlanningError):
        row["reachable"] = plan.reason not in ("unreachable", "start")  # "start": no IK solution at a seam start
        _fail(row, [f"plan: {plan.reason or 'failed'}: {plan}"])
        return
    row["reachable"] = True
    row["motion_s"] = plan.duration
    config = _config(study, values)
    runs: dict[str, Any] = {"planned": (plan.t, plan.q, plan.qd, plan.qdd)}
    worst: tuple[float, float, float, float, str] | None = None  # max, rms, tracking max, rate, status
    peak = np.zeros(robot.dof)
    rms = 0.0
    for rate in rates:
        try:
            ex = execution.execute(robot, plan, config.controller, rate, config=config,
                                   physics_rate=study.physics_rate)
        except sim.SimulationError as exc:
            _fail(row, [f"simulation at {rate_label(rate)}: {exc}"])
            row["sim_status"] = exc.result.status_line()
            return
        status = ex.result.status_line()
        rms = max(rms, ex.rms_error_mm)
        if worst is None or ex.max_error_mm > worst[0]:
            worst = (ex.max_error_mm, ex.rms_error_mm, ex.max_tracking_mm, rate, status)
        if ex.max_error_mm > study.max_path_error:
            reasons.append(f"path error {ex.max_error_mm:.3g} mm > {study.max_path_error:g} mm at {rate_label(rate)}")
        if ex.result.status == "saturated" and not study.allow_saturation:
            reasons.append(f"at {rate_label(rate)}: {status}")
        peak = np.maximum(peak, np.max(np.abs(ex.result.tau), axis=0))
        runs[f"executed {rate_label(rate)}"] = motors.Trajectory.from_sim(ex.result, "commanded", allow_failed=True)
    assert worst is not None
    # the worst run (largest path error): its errors, rate and status; the RMS is the largest over the runs
    row.update({"path_error_max_mm": worst[0], "path_error_rms_mm": rms, "tracking_error_max_mm": worst[2],
                "worst_rate_hz": worst[3], "sim_status": worst[4]})
    sizing = motors.compare(robot, runs, catalogue, min_margin=margin)
    total_mass = 0.0
    margins = []
    for j in sizing.joints:
        candidate = next(iter(j.closest.values()))
        worst_margin = min(c.worst_margin for c in j.closest.values())
        margins.append(worst_margin)
        row[f"motor_{j.name}"] = j.label if j.ok else f"none (closest {j.label})"
        row[f"margin_{j.name}_pct"] = worst_margin
        total_mass += candidate.motor.mass if candidate.motor.mass is not None else math.nan
    effort = np.array([jt.effort for jt in robot.joints])
    for i, name in enumerate(robot.joint_names):
        row[f"peak_torque_{name}_Nm"] = float(peak[i])
    row["peak_torque_pct_of_limit"] = float(np.max(np.where(np.isfinite(effort), 100 * peak / effort, 0.0)))
    row["motors_ok"] = sizing.ok
    row["motor_mass_kg"] = total_mass
    row["margin_min_pct"] = float(min(margins)) if margins else math.nan
    if not sizing.ok:
        reasons.append("motors: " + ", ".join(f"{j.name} no motor keeps {margin:g} % (closest {j.label})"
                                              for j in sizing.joints if not j.ok))  # one clause: "; " splits
    _fail(row, reasons)
