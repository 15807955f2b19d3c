"""armgen: symbolic models of serial arms, compiled; the welding job on welding7.

    armgen demo [--out out/] [--seams FILE] [--margin PCT] [--catalogue FILE]
                                           the main job: plan, execute and size a weld on welding7
    armgen poses [--robot welding7]       build, print tool poses, Jacobian singular values, D and g
    armgen derive [MODEL ...] [--out DIR]  derive model files into ./generated/<name>/ (needs armgen[derive])
    armgen derive ARM.urdf [--base LINK] [--tip LINK] [--out DIR]   derive a URDF arm [--kinematics-only]
    armgen import ARM.urdf [--base LINK] [--tip LINK] [--name NAME]   the URDF chain as a model file (TOML)
    armgen export-urdf ROBOT_OR_FILE       the model as a URDF file on stdout
    armgen info [--robot welding7]         functions, shapes, units
    armgen simulate [--robot welding7] [--controller computed-torque] [--rate 5000] [--duration 10]
                    [--out out/simulate/] [--csv] [--control FILE] [--physics-rate HZ] [--seed N] [--compare-rates]
                                           closed-loop simulation: summary.md, plots, trajectory
    armgen sweep STUDY.toml [--out DIR] [--scheduler ADDRESS] [--workers N] [--batch N] [--limit N]
                                           a design study on Dask: results.csv, summary.md, Pareto and
                                           sensitivity plots; resumes an interrupted study
    armgen identify --robot NAME (--data LOG.npz | --excitation OUT.npz) [--out DIR] [--physical]
                                           identify base parameters from a log (report.md, plots), or design
                                           the excitation to log (needs armgen[identify])
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import sim
from .core.arguments import positive as _positive
from .core.arguments import whole_number as _whole_number
from .core.build import CacheError, CompileError, LockTimeoutError
from .core.manifest import ManifestError
from .core.robot import Robot, load
from .identification import command as identify_command
from .kinematics.ik_analytic import IKError
from .plots import timeseries
from .sweep.runner import ClusterError
from .sweep.study import StudyError
from .welding.motors import CatalogueError
from .welding.planner import PlanningError
from .welding.seams import SeamError


def _poses(robot_name: str) -> int:
    start = time.perf_counter()
    robot = load(robot_name)
    print(f"{robot.name}: {robot.dof} joints, {len(robot.functions)} generated functions, backend {robot.backend}, "
          f"ready in {time.perf_counter() - start:.2f} s (the first run compiles into the cache)")
    np.set_printoptions(precision=4, suppress=True, linewidth=120)
    # The model file's [configurations] (a robot without them: zero and mid-range, labelled as defaults).
    for label, q in robot.poses().items():
        base_T_tool = robot.tool_pose(q)
        base_J_tool = robot.jacobian(q)
        sigma = np.linalg.svd(base_J_tool, compute_uv=False)
        print(f"\n{label}: q = {_display_q(robot, q)}")
        print(f"  tool position [m]: {base_T_tool[:3, 3]}")
        print(f"  tool axis z:       {base_T_tool[:3, 2]}")
        condition = sigma[0] / sigma[-1] if sigma[-1] > 1e-12 * sigma[0] else np.inf
        print(f"  Jacobian singular values: {sigma}   "
              f"(manipulability {np.prod(sigma):.3g}, condition {condition:.3g})")
        if "mass_matrix" in robot.functions:
            print(f"  mass matrix diagonal [kg·m²]: {np.diag(robot.mass_matrix(q))}")
            print(f"  gravity torques g(q) [N·m]:   {robot.gravity_vector(q)}")
    return 0


def _display_q(robot: Robot, q: np.ndarray) -> str:
    """q as a model file writes it: deg for revolute joints, m for prismatic."""
    parts = [f"{math.degrees(v):g}°" if j.type == "revolute" else f"{v:g} m" for j, v in zip(robot.joints, q,
                                                                                              strict=True)]
    return "[" + ", ".join(parts) + "]"


def _info(robot_name: str) -> int:
    robot = load(robot_name)
    print(repr(robot))
    for f in robot.functions.values():
        ins = ", ".join(f"{a.name}{list(a.shape)} [{a.unit}]" for a in f.inputs)
        outs = ", ".join(f"{a.name}{list(a.shape)} [{a.unit}]" for a in f.outputs)
        print(f"  {f.name}({ins}) -> {outs}   {f.ops} ops\n      {f.doc}")
    return 0


# ---------------------------------------------------------------------------
# armgen simulate

CONTROLS_DIR = Path(__file__).resolve().parent / "sim" / "controls"  # <robot>.toml: a robot's default control file
EXIT_SIMULATION = 1  # the run diverged or left the limits, or the simulator could not be built
EXIT_CONFIG = 2  # bad control file or arguments (argparse uses 2 as well)
SIMULATE_OUT = Path("out") / "simulate"  # its own folder: never overwrites the demo's summary and plots in out/


def _percentage(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0 <= value < 100):  # 100 % reserve would leave no capacity to use
        raise argparse.ArgumentTypeError(f"expected a percentage in [0, 100), got {text!r}")
    return value


def _add_simulate(sub: Any) -> None:
    p = sub.add_parser(
        "simulate", help="closed-loop simulation in compiled C: summary table, plots, trajectory",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Track a smooth joint reference (armgen.runtime.sim.smooth_reference from --home) with the "
                    "compiled closed loop and write, under --out: summary.md and summary.json (per-joint RMS/max "
                    "tracking error, peak torque, estimate vs measurement), trajectory.npz (every array, "
                    "compressed; the viewer plays it), with --csv trajectory.csv (t, q, q_ref, tau), "
                    "tracking.png/.svg and, with --compare-rates, "
                    "rates.png/.svg. Settings come from --control FILE (default: the robot's shipped control file, "
                    "runtime/sim/controls/<robot>.toml, else armgen.runtime.sim.ControlConfig's defaults); "
                    "--controller, --rate, --physics-rate and --seed override it.",
        epilog="exit status: 0 ok; 1 the simulation stopped (diverged, left the joint limits) or could not be "
               "built; 2 bad control file or arguments")
    p.add_argument("--robot", default="welding7", help="shipped robot name or generated folder (default welding7)")
    p.add_argument("--controller", choices=list(sim.CONTROLLERS), help="default: the control file's")
    p.add_argument("--rate", type=_positive, metavar="HZ", help="control rate [Hz] (default: the control file's)")
    p.add_argument("--physics-rate", type=_positive, metavar="HZ",
                   help="physics (integration) rate [Hz], a whole multiple of the control rate")
    p.add_argument("--duration", type=_positive, default=10.0, metavar="S", help="simulated time [s] (default 10)")
    p.add_argument("--out", type=Path, default=SIMULATE_OUT, metavar="DIR",
                   help="output folder (default out/simulate/, apart from the demo's out/)")
    p.add_argument("--csv", action="store_true", help="also write trajectory.csv (t, q, q_ref, tau; large)")
    p.add_argument("--control", type=Path, metavar="FILE", help="control file (TOML, ControlConfig fields)")
    p.add_argument("--seed", type=int, metavar="N", help="noise seed (default: the control file's)")
    p.add_argument("--compare-rates", action="store_true",
                   help="also run at the report's 166.67 Hz and 5 kHz and compare them (rates.png, summary.md)")
    p.add_argument("--settle", type=float, default=sim.SETTLE, metavar="S",
                   help=f"seconds left out of the statistics (default {sim.SETTLE})")
    p.add_argument("--home", metavar="Q1,Q2,...|NAME",
                   help="start pose, deg (revolute) or m (prismatic), comma-separated, or the name of one of the "
                        "model file's configurations; write --home=-10,... when it starts with a minus sign "
                        "(default: the model's home configuration, else the middle of the limits)")
    p.add_argument("--amplitude", type=float, default=0.3, metavar="RAD",
                   help="reference amplitude per sine [rad] (default 0.3)")
    p.add_argument("--reference-seed", type=int, default=0, metavar="N", help="reference seed (default 0)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG/SVG plots")


class _CliError(Exception):
    """A one-line error for ``armgen simulate`` and its exit status."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _home(robot: Robot, text: str | None) -> np.ndarray:
    if text is None:
        return sim.default_home(robot)  # the model file's home configuration, else mid-range (labelled default)
    poses = robot.poses()
    if text.strip() in poses:
        return np.array(poses[text.strip()], dtype=float)
    try:
        values = [float(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise _CliError(f"--home: expected {robot.dof} comma-separated numbers or a configuration name "
                        f"({', '.join(poses)}), got {text!r}", EXIT_CONFIG) from None
    if len(values) != robot.dof:
        raise _CliError(f"--home: expected {robot.dof} values (one per joint), got {len(values)}", EXIT_CONFIG)
    return np.array([math.radians(v) if j.type == "revolute" else v for v, j in zip(values, robot.joints,
                                                                                      strict=True)])


def _config(robot: Robot, args: argparse.Namespace) -> tuple[sim.ControlConfig, Path | None]:
    path = args.control
    if path is None and (CONTROLS_DIR / f"{robot.name}.toml").is_file():
        path = CONTROLS_DIR / f"{robot.name}.toml"
    try:
        config = sim.load_control(path) if path is not None else sim.ControlConfig()
    except sim.ControlError as exc:
        raise _CliError(_first_line(exc), EXIT_CONFIG) from None
    changes: dict[str, Any] = {}
    for flag, field_name in (("controller", "controller"), ("rate", "control_rate"),
                             ("physics_rate", "physics_rate"), ("seed", "seed")):
        if getattr(args, flag) is not None:
            changes[field_name] = getattr(args, flag)
    config = config.with_(**changes)
    where = path.name if path is not None else "ControlConfig"
    if changes:
        where += " with " + ", ".join(f"--{flag.replace('_', '-')}" for flag in ("controller", "rate", "physics_rate",
                                                                                 "seed") if getattr(args, flag)
                                      is not None)
    try:
        sim.validate_config(config, where, robot.dof)  # every field, before anything runs
    except sim.ControlError as exc:
        raise _CliError(_first_line(exc), EXIT_CONFIG) from None
    return config, path


def _run(robot: Robot, config: sim.ControlConfig, args: argparse.Namespace, home: np.ndarray,
         stage: Any) -> tuple[sim.SimResult, float]:
    """One simulation, as one C call; returns the result and the wall time [s]."""
    rate = sim.effective_rate(config)
    physics = config.physics_rate or config.control_rate
    _, q, qd, qdd = sim.reference(robot, config, args.duration, home, amplitude=args.amplitude,
                                     seed=args.reference_seed)
    stage(f"simulating {args.duration:g} s: {len(q):,} control steps of {config.controller} at "
          f"{sim.rate_label(rate)}, {config.integrator} at {sim.rate_label(physics)} "
          f"({len(q) * round(physics / rate):,} physics steps, one compiled call) ...")
    start = time.perf_counter()
    try:
        result = sim.simulate(robot, config, q, qd, qdd)
    except sim.SimulationError as exc:
        raise _CliError(str(exc), EXIT_SIMULATION) from exc
    except (ValueError, TypeError) as exc:  # settings the control file allowed but the loop refuses
        raise _CliError(_first_line(exc), EXIT_CONFIG) from None
    wall = time.perf_counter() - start
    stage(f"  done in {wall:.3f} s ({args.duration / wall:,.0f}× real time)")
    return result, wall


def write_trajectory(result: sim.SimResult, robot: Robot, out: Path, csv: bool = False) -> tuple[Path, Path | None]:
    """``trajectory.npz`` (compressed: every array of the result, the gains, the config as JSON; SI units; the
    viewer's ``--play`` reads it) and, with ``csv``, ``trajectory.csv`` (t [s], q [rad or m], q_ref,
    tau [N·m or N], one row per control instant); returns both paths (None for the CSV not written)."""
    out.mkdir(parents=True, exist_ok=True)
    arrays = {k: getattr(result, k) for k in ("t", "q", "qd", "q_est", "qd_est", "q_meas", "tau", "q_ref", "qd_ref",
                                               "qdd_ref")}
    npz = out / "trajectory.npz"
    np.savez_compressed(npz, **arrays, **{k: np.asarray(v) for k, v in result.extra.items()},
                        joint_names=np.array(robot.joint_names), status=np.array(result.status),
                        config=np.array(json.dumps(vars(result.config))))
    if not csv:
        return npz, None
    names = robot.joint_names
    header = ",".join(["t", *names, *(f"{n}_ref" for n in names), *(f"tau_{n}" for n in names)])
    csv_path = out / "trajectory.csv"
    np.savetxt(csv_path, np.column_stack([result.t, result.q, result.q_ref, result.tau]), delimiter=",", fmt="%.10g",
               header=header, comments="")
    return npz, csv_path


def _simulate(args: argparse.Namespace) -> int:
    try:
        return _simulate_or_fail(args)
    except _CliError as exc:
        print(f"armgen simulate: {exc}", file=sys.stderr)
        return exc.status


def _simulate_or_fail(args: argparse.Namespace) -> int:
    started = time.perf_counter()

    def stage(message: str) -> None:
        print(f"[{time.perf_counter() - started:6.2f} s] {message}", file=sys.stderr, flush=True)

    if args.settle < 0 or not math.isfinite(args.settle):
        raise _CliError(f"--settle: expected a number >= 0, got {args.settle}", EXIT_CONFIG)
    stage(f"loading {args.robot} (compiled C; the first run compiles into the cache) ...")
    try:
        robot = load(args.robot, backend="c")
    except FileNotFoundError as exc:
        raise _CliError(_first_line(exc), EXIT_CONFIG) from None
    except CompileError as exc:
        raise _CliError(f"the simulator needs the compiled C: {_first_line(exc)}", EXIT_SIMULATION) from None
    if getattr(robot, "simulate", None) is None:
        raise _CliError(f"{robot.name} was generated without the simulator (no {robot.name}_sim.c): "
                      "regenerate it with `armgen derive`", EXIT_SIMULATION)
    config, control_path = _config(robot, args)
    if args.settle >= args.duration:
        raise _CliError(f"--settle ({args.settle:g} s) must be shorter than --duration ({args.duration:g} s): the "
                        "statistics start after it", EXIT_CONFIG)
    home = _home(robot, args.home)
    out: Path = args.out
    try:
        result, wall = _run(robot, config, args, home, stage)
    except _CliError as exc:
        partial = exc.__cause__.result if isinstance(exc.__cause__, sim.SimulationError) else None
        if partial is not None and len(partial.t):
            write_trajectory(partial, robot, out, args.csv)
            raise _CliError(f"{exc} (partial trajectory in {out / 'trajectory.npz'})", exc.status) from None
        raise
    comparison = None
    if args.compare_rates:
        physics = config.physics_rate or max(sim.REPORT_RATES)
        main_physics = config.physics_rate or config.control_rate
        results = []
        for rate in sim.REPORT_RATES:
            c = config.with_(control_rate=rate, physics_rate=physics)
            same = abs(sim.effective_rate(c) - sim.effective_rate(config)) < 1e-9 * rate and \
                physics == main_physics
            results.append(result if same else _run(robot, c, args, home, stage)[0])
        comparison = sim.compare_rates(robot, results=results, settle=args.settle)

    stage(f"writing {out}/ ...")
    npz, csv = write_trajectory(result, robot, out, args.csv)
    plots: list[Path] = []
    if not args.no_plots:
        plots += timeseries.plot_result(result, out / "tracking", robot, settle=args.settle)
        if comparison is not None:
            plots += timeseries.plot_rates(comparison, out / "rates")
    table = sim.summary_table(result, args.settle, robot)
    lines = [
        f"# armgen simulate: {robot.name}, {config.controller} at {sim.rate_label(sim.control_rate(result))}",
        "",
        f"- loop: {sim.describe(result, robot)}",
        f"- control file: {control_path if control_path is not None else 'none (ControlConfig defaults)'}",
        f"- gains: kp = {_vector(result.extra['kp'])}, ki = {_vector(result.extra['ki'])}, "
        f"kd = {_vector(result.extra['kd'])}",
        f"- reference: sim.smooth_reference from home {_vector(_home_display(robot, home))} "
        f"[deg, or m for prismatic joints], amplitude {args.amplitude:g} rad per sine, seed {args.reference_seed}, "
        f"{args.duration:g} s",
        f"- wall time of the loop: {wall:.3f} s, {args.duration / wall:,.0f}× real time",
        f"- statistics over t >= {args.settle:g} s; errors in mrad (revolute) or mm (prismatic)",
        "",
        "## Tracking",
        "",
        table,
        "",
    ]
    if comparison is not None:
        lines += [f"## {' vs '.join(sim.rate_label(r) for r in comparison.rates)}", "",
                  comparison.verdict(), "", comparison.table(), ""]
    files = [p.name for p in (npz, csv, *plots) if p is not None]
    lines += [f"Files: {', '.join(files)}, summary.json", ""]
    (out / "summary.md").write_text("\n".join(lines), encoding="utf-8")
    summary: dict[str, Any] = {"robot": robot.name, "config": vars(config), "wall_s": wall,
                               "real_time_factor": args.duration / wall,
                               "tracking": sim.summary_dict(result, args.settle, robot)}
    if comparison is not None:
        summary["compare_rates"] = comparison.to_dict()
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=_json_default) + "\n", encoding="utf-8")
    print(sim.describe(result, robot))
    print(table)
    if comparison is not None:
        print()
        print(comparison.verdict())
        print(comparison.table())
    stage(f"wrote {', '.join(['summary.md', 'summary.json', *files])} in {out}/")
    return 0


def _home_display(robot: Robot, home: np.ndarray) -> np.ndarray:
    return np.array([math.degrees(v) if j.type == "revolute" else v for v, j in zip(home, robot.joints, strict=True)])


def _vector(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in np.asarray(values, dtype=float)) + "]"


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON: {type(value).__name__}")


# ---------------------------------------------------------------------------
# armgen sweep


def _add_sweep(sub: Any) -> None:
    p = sub.add_parser(
        "sweep", help="a design study: many variants of the weld on a local or remote Dask cluster",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run every variant of a study file (TOML: the robot, the seams, the axes to vary, grid / "
                    "random / Latin hypercube; format: armgen.runtime.sweep.study) on Dask: plan every seam "
                    "(IK), execute at the control rates, size the motors, one row per variant. Writes under "
                    "--out: results.csv (every row, written as batches finish: an interrupted study resumes "
                    "from there), summary.md (best variants per objective, Pareto set, failures), pareto.png "
                    "and sensitivity_<axis>.png. Needs armgen[sweep] (dask, distributed).",
        epilog="exit status: 0 every variant finished (pass or fail); 1 some variants are still to do "
               "(interrupted, --limit) or errored; 2 bad study file or arguments")
    p.add_argument("study", type=Path, help="the study file (TOML)")
    p.add_argument("--out", type=Path, default=None, help="results folder (default out/sweep/<study name>/)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://host:8786); default: a local cluster")
    p.add_argument("--workers", type=_whole_number, default=None,
                   help="local worker processes (default: the cores, at most 2)")
    p.add_argument("--batch", type=_whole_number, default=None, metavar="N", help="variants per task")
    p.add_argument("--limit", type=_whole_number, default=None, metavar="N",
                   help="evaluate at most N variants in this run (run again to go on)")
    p.add_argument("--no-plots", action="store_true", help="summary.md without the plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import runner, study  # Dask only for this command

    s = study.load(args.study)
    run = runner.run_study(s, args.out, scheduler=args.scheduler, workers=args.workers, batch_size=args.batch,
                           limit=args.limit, progress=None if args.quiet else sys.stderr, plots=not args.no_plots)
    counts = run.counts()
    print(f"{s.name}: {len(run.rows)}/{s.count} variants finished ({run.evaluated} now, {run.resumed} before): "
          f"{counts['pass']} pass, {counts['fail']} fail, {counts['error']} error; {run.wall_s:.1f} s")
    print(f"wrote {', '.join(p.name for p in run.files)} in {run.out}/")
    return 0 if not run.interrupted and counts["error"] == 0 else 1


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit status: 0, 1 for a run that failed, 2 for bad input.

    A user's mistake (a missing file, a bad robot name, a file the readers refuse, an output folder
    that cannot be written) is one line on stderr, never a traceback.
    """
    try:
        return _main(argv)
    except BrokenPipeError:
        # `armgen poses | head`: the reader has gone. Point stdout at /dev/null so that the flush at exit
        # does not raise again (the Python docs' "Note on SIGPIPE"), and exit as a SIGPIPE'd tool does.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except _USER_ERRORS as exc:
        status = EXIT_SIMULATION if isinstance(exc, _RUN_FAILURES) else EXIT_CONFIG
        print(f"armgen: error: {_error_text(exc)}", file=sys.stderr)
        return status


_RUN_FAILURES = (CompileError, CacheError, LockTimeoutError, sim.SimulationError, PlanningError, IKError, ClusterError)
_USER_ERRORS = (*_RUN_FAILURES, OSError, ManifestError, SeamError, CatalogueError, sim.ControlError, StudyError)


def _version() -> str:
    """The installed distribution's version (the package's metadata, one source of truth)."""
    from importlib import metadata

    try:
        return metadata.version("armgen")
    except metadata.PackageNotFoundError:  # running from a source tree that was never installed
        return "unknown (not installed)"


def _error_text(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"  # "out/: Permission denied", not errno's repr
    return str(exc).strip() or type(exc).__name__


def _main(argv: list[str] | None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ("derive", "import", "export-urdf"):
        try:
            from armgen.derive import pipeline  # SymPy only for these commands
        except ModuleNotFoundError as exc:  # a base install: the message names the extra to install
            print(f"armgen {argv[0]}: error: {exc}", file=sys.stderr)
            return EXIT_CONFIG
        command = {"derive": pipeline.main, "import": pipeline.import_main, "export-urdf": pipeline.export_urdf_main}
        return command[argv[0]](argv[1:])
    parser = argparse.ArgumentParser(prog="armgen", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"armgen {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    helps = {"poses": "tool poses, Jacobian singular values, D(q) and g(q) at the robot's named configurations",
             "info": "the robot's generated functions: arguments, shapes and units"}
    for name in ("poses", "info"):
        p = sub.add_parser(name, help=helps[name], description=helps[name])
        p.add_argument("--robot", default="welding7", help="shipped robot name or generated folder")
    demo = sub.add_parser("demo", help="the main job: a weld on welding7, written to --out")
    demo.add_argument("--out", default="out", help="output folder (default out/)")
    demo.add_argument("--seams", default=None, help="a seam file (default: the shipped default seam)")
    demo.add_argument("--margin", type=_percentage, default=None, metavar="PCT",
                      help="motor margin required on RMS torque, peak torque and speed in every run "
                           "(default 10 %%)")
    demo.add_argument("--catalogue", type=Path, default=None, metavar="FILE",
                      help="motor catalogue (TOML; default the EXAMPLE catalogue)")
    sub.add_parser("derive", help="regenerate generated/, or derive a model or URDF file (see `armgen derive --help`)")
    sub.add_parser("import", help="a URDF file's chain as a model file: armgen import arm.urdf > arm.toml")
    sub.add_parser("export-urdf", help="a model as a URDF file: armgen export-urdf welding7 > welding7.urdf")
    _add_simulate(sub)
    _add_sweep(sub)
    identify_command.add_parser(sub)
    args = parser.parse_args(argv)
    if args.command == "demo":
        from .demo import run  # matplotlib and the planner only for this command
        from .welding.motors import DEFAULT_MARGIN

        run(args.out, seam_file=args.seams, catalogue=args.catalogue,
            margin=DEFAULT_MARGIN if args.margin is None else args.margin)
        return 0
    if args.command == "poses":
        return _poses(args.robot)
    if args.command == "simulate":
        return _simulate(args)
    if args.command == "sweep":
        return _sweep(args)
    if args.command == "identify":
        return identify_command.run(args)
    return _info(args.robot)


if __name__ == "__main__":
    sys.exit(main())
