"""The derive pipeline: model → symbolic functions → lowered code → files."""

from __future__ import annotations

import dataclasses
import math
import random
import sys
import time
from collections.abc import Callable
from pathlib import Path

import symengine as se

from . import emit
from . import kinematics as kin
from .functions import FunctionSpec, dynamics_functions, kinematics_functions, velocity_functions, with_parameters
from .kinematics import Chain
from .lower import CseCache, Lowered, lower
from .model import ModelError, RobotModel, load_model

ROBOTS = emit.ROOT / "robots"
# Shipped robots that also get a parametric build (generated/<name>_parametric/).
SHIPPED_PARAMETRIC = ("welding7",)
GENERATED = emit.ROOT / "generated"


def shipped_models() -> list[Path]:
    """The robot files that ship with armgen, in name order."""
    return sorted(ROBOTS.glob("*.toml"))


def resolve_model(name_or_path: str) -> Path:
    """A shipped robot's name (``welding7``) or a path to a model file."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    shipped = ROBOTS / f"{name_or_path}.toml"
    if shipped.exists():
        return shipped
    names = ", ".join(p.stem for p in shipped_models())
    raise ModelError(f"{name_or_path}: not a model file nor a shipped robot (shipped: {names})")


def check_elementary(chain: Chain, samples: int = 16, tol: float = 1e-12) -> float:
    """Check that the model's elementary-transform form equals its DH chain.

    Evaluates both at seeded random q; returns the largest entry difference.

    Raises:
        ModelError: when they differ by more than ``tol``.
    """
    model = chain.model
    if not model.elementary or chain.parametric:
        return 0.0
    dh = chain.base_T_tool
    ets = kin.elementary_pose(model.elementary, chain) * chain.tool
    diff = [dh[r, c] - ets[r, c] for r in range(4) for c in range(4)]
    symbols = chain.q + [t.symbol for t in chain.trig]
    evaluate = se.Lambdify(symbols, diff)
    rng = random.Random(0)
    worst = 0.0
    for _ in range(samples):
        q = [rng.uniform(-3.2, 3.2) for _ in chain.q]
        values = q + [getattr(math, t.func)(q[chain.q.index(t.q)]) for t in chain.trig]
        worst = max(worst, max(abs(float(v)) for v in evaluate(values)))
    if worst > tol:
        raise ModelError(f"{model.name}: elementary: does not equal the DH chain "
                         f"(largest difference {worst:.3g} over {samples} random configurations)")
    return worst


def derive_model(model: RobotModel, log: Callable[[str], None] | None = None, *,
                 dynamics: bool = True, parametric: bool = False, christoffel: bool = True
                 ) -> list[emit.GeneratedFile]:
    """Derive, lower and render every function of ``model`` (nothing is written).

    ``dynamics=False`` emits the kinematic functions only (a model without
    inertial data, or a quick kinematics-only build). ``parametric=True``
    emits the robot ``<name>_parametric``, whose functions take a last
    argument ``p``: the model's nonzero lengths and inertial values, so one
    build serves design studies (the manifest lists them with their nominal
    values). ``christoffel=False`` omits ``christoffel_symbols`` and
    ``coriolis_matrix`` (their n³ outputs dominate long chains).
    """
    if parametric:
        model = dataclasses.replace(model, name=f"{model.name}_parametric")
    timings: list[tuple[str, float]] = []

    def stage(name: str, start: float) -> float:
        now = time.perf_counter()
        timings.append((name, now - start))
        if log:
            log(f"  {model.name}: {name:<12} {now - start:6.2f} s")
        return now

    t = time.perf_counter()
    chain = Chain(model, parametric=parametric)
    specs: list[FunctionSpec] = kinematics_functions(chain) + velocity_functions(chain)
    t = stage("kinematics", t)
    check_elementary(chain)
    t = stage("check", t)
    if dynamics:
        specs += dynamics_functions(chain, christoffel=christoffel)
        t = stage("dynamics", t)
    specs = with_parameters(chain, specs)
    cse_cache: CseCache = {}
    lowered: list[Lowered] = [lower(s, cse_cache) for s in specs]
    t = stage("cse", t)
    files = emit.render(model, specs, lowered, parameters=chain.params)
    stage("render", t)
    return files


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="armgen derive", description="Derive robot models and generate code.")
    parser.add_argument("models", nargs="*", help="shipped robot names or model files (default: every shipped robot)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder; <out>/<robot>/ per model (default: the repository's generated/)")
    parser.add_argument("--check", action="store_true", help="do not write; fail with a diff if anything is stale")
    parser.add_argument("--parametric", action="store_true",
                        help="emit <name>_parametric: functions taking the model's lengths and inertias as p")
    parser.add_argument("--no-christoffel", action="store_true",
                        help="omit christoffel_symbols and coriolis_matrix (O(n^3) outputs; long chains)")
    args = parser.parse_args(argv)
    out_root = args.out or GENERATED
    if args.models:
        jobs = [(resolve_model(m), args.parametric) for m in args.models]
    else:
        jobs = [(path, False) for path in shipped_models()]
        jobs += [(ROBOTS / f"{name}.toml", True) for name in SHIPPED_PARAMETRIC]
    stale = False
    start = time.perf_counter()
    for path, parametric in jobs:
        try:
            model = load_model(path)
            label = f"{model.name}_parametric" if parametric else model.name
            print(f"{label} ({path.name}, {model.dof} joints)", flush=True)
            files = derive_model(model, log=lambda line: print(line, flush=True), parametric=parametric,
                                 christoffel=not args.no_christoffel)
        except ModelError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        out_dir = out_root / label
        if args.check:
            diff = emit.diff_tree(files, out_dir)
            if diff:
                sys.stdout.write(diff)
                print(f"{out_dir} is stale (diff above): run `make derive` and commit.", file=sys.stderr)
                stale = True
        else:
            changed = emit.write_tree(files, out_dir)
            size = sum(len(f.text.encode()) for f in files if f.name.endswith((".c", ".h")))
            print(f"  {label}: wrote {len(changed)} changed file(s) to {out_dir} "
                  f"(C sources {size / 1024:.1f} KiB)", flush=True)
    print(f"done in {time.perf_counter() - start:.2f} s", flush=True)
    return 1 if stale else 0
