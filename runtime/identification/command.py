"""``armgen identify``: design an excitation trajectory, or identify a robot's base parameters from a log."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..core.arguments import positive, whole_number


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "identify", help="dynamic identification: --excitation OUT designs a trajectory, --data LOG identifies",
        description="Identify the base inertial and drive parameters of a robot from a log of joint positions and "
                    "torques (or motor currents with torque constants), by least squares on the generated base "
                    "regressor; or, with --excitation, design the trajectory to log (a Fourier series optimised "
                    "for the condition number of the base regressor within the joint limits). Needs SciPy: "
                    "pip install 'armgen[identify]'.")
    p.add_argument("--robot", default="welding7", help="shipped robot name or generated folder (default welding7)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--data", type=Path, metavar="LOG.npz",
                      help="the log: t [s], q (or q_meas) [rad or m], tau [N·m or N] or current [A] with "
                           "torque_constant [N·m/A]")
    what.add_argument("--excitation", type=Path, metavar="OUT.npz|OUT.csv",
                      help="design an excitation trajectory and write it as a reference (t, q, qd, qdd)")
    p.add_argument("--validation", type=Path, metavar="LOG.npz", help="a second log to predict the torques of")
    p.add_argument("--out", type=Path, default=Path("identification"),
                   help="report folder (default ./identification)")
    p.add_argument("--cutoff", type=positive, default=5.0, metavar="HZ",
                   help="zero-phase low-pass cutoff for q and tau [Hz] (default 5)")
    p.add_argument("--physical", action="store_true",
                   help="also the physically consistent estimate (positive masses, inertias and drives)")
    p.add_argument("--torque-constants", metavar="K1,K2,...",
                   help="joint-side torque constants [N·m/A] for a log of currents (one, or one per joint)")
    p.add_argument("--period", type=positive, default=10.0, help="excitation: period [s] (default 10)")
    p.add_argument("--harmonics", type=whole_number, default=5, help="excitation: harmonics per joint (default 5)")
    p.add_argument("--rate", type=positive, default=1000.0, help="excitation: sample rate of the reference [Hz]")
    p.add_argument("--periods", type=whole_number, default=2, help="excitation: periods written (default 2)")
    p.add_argument("--iterations", type=whole_number, default=100,
                   help="excitation: optimiser iterations (default 100)")


def run(args: argparse.Namespace) -> int:
    """Run the command; bad input is one line on stderr and exit status 2."""
    from ..core.robot import load
    from .estimate import DataError, identify, read_log
    from .excitation import optimise_excitation, write_reference
    from .report import validate, write_report

    try:
        robot = load(args.robot)
        if args.excitation is not None:
            result = optimise_excitation(robot, period=args.period, harmonics=args.harmonics,
                                         max_iterations=args.iterations)
            path = write_reference(args.excitation, robot, result.excitation, args.rate, args.periods)
            print(f"{path}: {args.periods} x {args.period:g} s at {args.rate:g} Hz; cond(W_b) {result.condition:.4g} "
                  f"(random start {result.initial_condition:.4g}); peak velocity {100 * result.velocity_use:.0f} %, "
                  f"torque {100 * result.torque_use:.0f} % of the limits")
            return 0
        constants = None
        if args.torque_constants:
            try:
                constants = np.array([float(v) for v in args.torque_constants.split(",")])
            except ValueError:
                raise DataError(f"--torque-constants: expected numbers separated by commas, got "
                                f"{args.torque_constants!r}") from None
        log = read_log(args.data, robot, constants)
        result = identify(robot, log, cutoff=args.cutoff, physical=args.physical)
        validation = validate(robot, result, read_log(args.validation, robot, constants)) if args.validation else None
        report = write_report(result, args.out, robot, validation=validation)
    except (DataError, ValueError, ModuleNotFoundError) as exc:
        print(f"armgen identify: error: {exc}", file=sys.stderr)
        return 2
    best = result.best
    well = int(np.sum(best.std < 0.05 * np.abs(best.theta)))
    print(f"{report}: {len(result.names)} base parameters from {result.samples} samples, cond(W_b) "
          f"{result.condition:.4g}; {well} with σ under 5 % of their value (the others are small or zero: see the "
          f"report's 95 % intervals)")
    if validation is not None:
        for key in ("nominal", "wls"):
            print(f"  validation torque RMS ({key}): " + ", ".join(f"{v:.3g}" for v in validation.rms[key]))
    return 0
