"""The ``armgen`` command.

    armgen demo [--robot welding7]        derive if needed, build, print poses
    armgen derive [MODEL ...] [--check]    regenerate generated/ (needs SymPy)
    armgen info [--robot welding7]         functions, shapes, units
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from .robot import load

# Demo poses for welding7 [deg]: q = 0 is singular (stretched, joints 2-4 parallel).
DEMO_POSES_DEG = {
    "home (stretched, singular)": [0, 0, 0, 0, 0, 0, 0],
    "weld-ready": [0, -30, 60, -30, 45, 0, 0],
    "reach left": [60, -45, 30, 45, -30, 20, 90],
    "folded": [-90, -80, 120, -60, 90, -45, 30],
}


def _demo(robot_name: str) -> int:
    start = time.perf_counter()
    robot = load(robot_name)
    print(f"{robot.name}: {robot.dof} joints, {len(robot.functions)} generated functions, backend {robot.backend}, "
          f"ready in {time.perf_counter() - start:.2f} s (the first run compiles into the cache)")
    np.set_printoptions(precision=4, suppress=True, linewidth=120)
    for label, q_deg in DEMO_POSES_DEG.items():
        if len(q_deg) != robot.dof:
            q_deg = (q_deg * robot.dof)[: robot.dof]
        q = np.radians(np.array(q_deg, dtype=float))
        base_T_tool = robot.tool_pose(q)
        base_J_tool = robot.jacobian(q)
        sigma = np.linalg.svd(base_J_tool, compute_uv=False)
        print(f"\n{label}: q = {q_deg} deg")
        print(f"  tool position [m]: {base_T_tool[:3, 3]}")
        print(f"  tool axis z:       {base_T_tool[:3, 2]}")
        condition = sigma[0] / sigma[-1] if sigma[-1] > 1e-12 * sigma[0] else np.inf
        print(f"  Jacobian singular values: {sigma}   "
              f"(manipulability {np.prod(sigma):.3g}, condition {condition:.3g})")
        if "mass_matrix" in robot.functions:
            print(f"  mass matrix diagonal [kg·m²]: {np.diag(robot.mass_matrix(q))}")
            print(f"  gravity torques g(q) [N·m]:   {robot.gravity_vector(q)}")
    return 0


def _info(robot_name: str) -> int:
    robot = load(robot_name)
    print(repr(robot))
    for f in robot.functions.values():
        ins = ", ".join(f"{a.name}{list(a.shape)} [{a.unit}]" for a in f.inputs)
        outs = ", ".join(f"{a.name}{list(a.shape)} [{a.unit}]" for a in f.outputs)
        print(f"  {f.name}({ins}) -> {outs}   {f.ops} ops\n      {f.doc}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "derive":
        from armgen.derive.pipeline import main as derive_main  # SymPy only for this command

        return derive_main(argv[1:])
    parser = argparse.ArgumentParser(prog="armgen", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("demo", "info"):
        p = sub.add_parser(name)
        p.add_argument("--robot", default="welding7", help="shipped robot name or generated folder")
    sub.add_parser("derive", help="regenerate generated/ (see `armgen derive --help`)")
    args = parser.parse_args(argv)
    if args.command == "demo":
        return _demo(args.robot)
    return _info(args.robot)


if __name__ == "__main__":
    sys.exit(main())
