"""The derive pipeline: model → symbolic functions → lowered code → files."""

from __future__ import annotations

import dataclasses
import math
import random
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

try:  # a base install has the runtime only: say which extra the derivation needs
    import jinja2  # noqa: F401  (emit renders with it)
    import symengine as se
except ModuleNotFoundError as exc:
    raise ModuleNotFoundError(f"armgen derive needs {exc.name}, which a base install leaves out: "
                              f"pip install 'armgen[derive]'", name=exc.name) from None
from armgen.runtime.core.build import LockTimeoutError

from . import emit
from . import kinematics as kin
from .derivatives import derivative_functions
from .functions import FunctionSpec, dynamics_functions, kinematics_functions, velocity_functions, with_parameters
from .kinematics import Chain
from .lower import CseCache, Lowered, lower
from .model import MAX_NOTE, MAX_NOTES, ModelError, RobotModel, load_model

ROBOTS = emit.ROOT / "robots"
# Shipped robots that also get a parametric build (generated/<name>_parametric/).
SHIPPED_PARAMETRIC = ("welding7",)
GENERATED = emit.ROOT / "generated"


def shipped_models() -> list[Path]:
    """The robot files that ship with armgen, in name order."""
    return sorted(ROBOTS.glob("*.toml"))


def resolve_model(name_or_path: str) -> Path:
    """A shipped robot's name (``welding7``) or a path to a model file (TOML) or a URDF file."""
    path = Path(name_or_path)
    if path.suffix in (".toml", ".urdf") or path.exists():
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


# Measured derive times (bench/results/scaling.json, random chains on a 2-core AMD EPYC, 2026-12-16):
# with the Christoffel symbols 15 s at n = 10 and 67 s at n = 12, growing about as n^8 (CSE of the
# n^3 symbols); without them 1.6 s at n = 12, about n^2. Used only to warn before a long derive.
_DERIVE_FIT = {True: (66.7, 8.0), False: (1.63, 2.0)}  # christoffel: (seconds at n = 12, exponent)
SLOW_DERIVE_S = 30.0


def estimate_derive_seconds(dof: int, christoffel: bool = True) -> float:
    """Rough derive time [s] on a 2-core machine (the fit above); a warning, not a promise."""
    seconds, exponent = _DERIVE_FIT[christoffel]
    return seconds * (dof / 12.0) ** exponent


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.0f} h"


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

    With ``log``, each stage is reported when it ends, and for a long derive (see
    ``estimate_derive_seconds``) a warning with the estimate comes first and each
    stage is also announced when it starts.
    """
    if parametric:
        model = dataclasses.replace(model, name=f"{model.name}_parametric")
    timings: list[tuple[str, float]] = []
    estimate = estimate_derive_seconds(model.dof, christoffel and dynamics)
    slow = log is not None and estimate > SLOW_DERIVE_S
    if log and slow:
        hint = " (--no-christoffel leaves out the O(n^3) Christoffel symbols, the slow part)" if christoffel else ""
        log(f"  warning: {model.name} has {model.dof} joints: the derive may take about {_duration(estimate)} "
            f"on 2 cores, and compiling it as long again{hint}")

    def stage(name: str, start: float, following: str | None = None) -> float:
        now = time.perf_counter()
        timings.append((name, now - start))
        if log:
            log(f"  {model.name}: {name:<12} {now - start:6.2f} s")
            if slow and following:
                log(f"  {model.name}: {following} ...")
        return now

    t = time.perf_counter()
    chain = Chain(model, parametric=parametric)
    specs: list[FunctionSpec] = kinematics_functions(chain) + velocity_functions(chain)
    t = stage("kinematics", t, "check")
    check_elementary(chain)
    t = stage("check", t, "dynamics" if dynamics else "cse")
    if dynamics:
        specs += dynamics_functions(chain, christoffel=christoffel)
        t = stage("dynamics", t, "regressor" if not parametric else "cse")
    extra: dict[str, Any] = {}
    if dynamics and not parametric:  # regressor, base parameters (their structure depends on the lengths)
        from .identification import identification_functions

        ident = identification_functions(chain)
        specs += ident.specs
        extra = ident.manifest
        t = stage("regressor", t, "cse")
    specs += derivative_functions(chain, dynamics=dynamics)
    specs = with_parameters(chain, specs)
    cse_cache: CseCache = {}
    lowered: list[Lowered] = [lower(s, cse_cache) for s in specs]
    t = stage("cse", t, "render")
    files = emit.render(model, specs, lowered, parameters=chain.params, manifest_extra=extra)
    stage("render", t)
    return files


def _output_folder(path: Path, model: RobotModel, label: str, out: Path | None) -> Path:
    """Where ``label`` is written: ``out/label``; without ``--out``, the package's generated/ for a shipped
    robot's own file and ``./generated/label`` under the current directory for any other model. The one
    convention of the CLI, ``write_tree`` (which writes into the folder it is given) and ``load`` (which
    loads the folder holding manifest.json): ``--out DIR`` makes ``DIR/<name>/``, the folder to load.

    Raises:
        ModelError: a model that is not a shipped robot file would write into the installed package (from
            the repository's root without ``--out``, or ``--out`` naming the package's generated/).
    """
    shipped = path.resolve() == (ROBOTS / f"{model.name}.toml").resolve()
    if out is None and shipped:
        return GENERATED / label
    out_dir = (Path("generated") if out is None else out) / label
    if not shipped and out_dir.resolve().parent == GENERATED.resolve():
        taken = (GENERATED / label).exists() or (ROBOTS / f"{model.name}.toml").exists()
        why = (f"and {label!r} would replace a shipped robot" if taken
               else "where only the shipped robots are generated")
        where = f"--out {out}" if out is not None else "./generated (the current directory's)"
        raise ModelError(f"{path}: {where} is the package's generated/ folder, {why}; give --out DIR for your "
                         f"own model (derive writes DIR/{label}/) or run it from another folder")
    return out_dir


def is_urdf(path: Path) -> bool:
    """A URDF file (by its suffix; anything else is read as a model file)."""
    return path.suffix.lower() in (".urdf", ".xml")


def has_inertia(model: RobotModel) -> bool:
    """Whether any link or motor of ``model`` has mass or inertia (else only its kinematics can be derived)."""
    return any(j.link.mass > 0 or any(any(row) for row in j.link.inertia) or j.drive.rotor_inertia > 0
               for j in model.joints)


def _add_urdf_options(parser: Any) -> None:
    parser.add_argument("--base", metavar="LINK", help="URDF: the chain's first link (default: the root link)")
    parser.add_argument("--tip", metavar="LINK", help="URDF: the chain's last link (default: the single deepest leaf)")
    parser.add_argument("--name", help="URDF: the robot's name (default: the URDF robot name as a C identifier)")
    parser.add_argument("--hold", action="append", default=[], metavar="JOINT=VALUE",
                        help="URDF: hold a joint off the chain at VALUE [rad or m] (default 0); repeatable")


def _hold(items: list[str]) -> dict[str, float]:
    """``--hold JOINT=VALUE`` options as a mapping (the URDF reader checks names and ranges)."""
    out: dict[str, float] = {}
    for item in items:
        joint, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not joint or not math.isfinite(number):
            raise ModelError("--hold", item, detail=f"expected JOINT=VALUE with a finite VALUE [rad or m], got "
                                                    f"{item!r}")
        if joint in out:
            raise ModelError("--hold", joint, detail="given twice")
        out[joint] = number
    return out


def read_urdf_model(path: Path, args: Any) -> tuple[RobotModel, Any]:
    """(model, ``urdf.UrdfImport``) of a URDF file with the --base/--tip/--name/--hold options in ``args``."""
    from .urdf import read_urdf

    result = read_urdf(path, base=args.base, tip=args.tip, name=args.name, hold=_hold(args.hold))
    # The model carries what the reading did (snaps, held joints): a derived folder's manifest records it.
    notes = tuple(n if len(n) <= MAX_NOTE else n[:MAX_NOTE - 3] + "..." for n in urdf_notes(result))[:MAX_NOTES]
    return dataclasses.replace(result.model, notes=notes), result


def urdf_notes(result: Any) -> list[str]:
    """Comment lines for a model imported from a URDF file: the chain and what the reading did."""
    from .urdf import SNAP_ANGLE, SNAP_LENGTH

    model = result.model
    notes = [f"URDF chain {result.base} -> {result.tip}: {model.dof} moving joints; fixed joints merged (their "
             f"transforms into the next joint's origin, base or tool, their links' inertia into the carrying link)."]
    if result.held:
        held = ", ".join(f"{name} = {value:g}" for name, value in result.held)
        notes.append(f"Held off the chain (merged into the link that carries them): {held}.")
    if result.snaps:
        notes.append(f"Snapped on reading ({len(result.snaps)}): angles within {SNAP_ANGLE:g} rad of a multiple of "
                     f"90 deg, lengths below {SNAP_LENGTH:g} m:")
        notes += [f"  {s.where}: {s.value!r} -> {s.snapped!r}" for s in result.snaps[:40]]
        if len(result.snaps) > 40:
            notes.append(f"  ... and {len(result.snaps) - 40} more")
    notes += [f"Read as: {note}." for note in result.notes]
    if result.renamed:
        notes.append("Joints renamed to identifiers: " + ", ".join(f"{a!r} -> {b}" for a, b in result.renamed))
    if result.meshes:
        notes.append(f"{len(result.meshes)} visual mesh(es) in the URDF are not part of this file (viewer only).")
    return notes


def import_main(argv: list[str] | None = None) -> int:
    """``armgen import ARM.urdf [--base LINK] [--tip LINK] [--name NAME]``: the model file (TOML) on stdout."""
    import argparse

    from .model_file import dumps

    parser = argparse.ArgumentParser(prog="armgen import",
                                     description="Read a URDF file's serial chain and print it as an armgen model "
                                                 "file (TOML): armgen import arm.urdf > arm.toml")
    parser.add_argument("urdf", type=Path, help="the URDF file")
    _add_urdf_options(parser)
    args = parser.parse_args(argv)
    try:
        model, _ = read_urdf_model(args.urdf, args)
        text = dumps(model, source=args.urdf.name)  # what the reading did is the model's notes
    except ModelError as exc:
        print(f"armgen import: error: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(text)
    return 0


def export_urdf_main(argv: list[str] | None = None) -> int:
    """``armgen export-urdf ROBOT_OR_FILE``: the model as a URDF on stdout."""
    import argparse

    parser = argparse.ArgumentParser(prog="armgen export-urdf",
                                     description="Write a model (a shipped robot's name or a model file) as a URDF "
                                                 "file on stdout: armgen export-urdf welding7 > welding7.urdf")
    parser.add_argument("model", help="shipped robot name or model file (TOML)")
    args = parser.parse_args(argv)
    try:
        from .urdf_export import to_urdf
    except ImportError:
        print("armgen export-urdf: error: the URDF exporter (armgen.derive.urdf_export) is not installed",
              file=sys.stderr)
        return 2
    try:
        path = resolve_model(args.model)
        text = to_urdf(load_model(path))
    except ModelError as exc:
        print(f"armgen export-urdf: error: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="armgen derive", description="Derive robot models and generate code.")
    parser.add_argument("models", nargs="*", help="shipped robot names, model files (TOML) or URDF files (*.urdf; "
                                                  "see --base, --tip) (default: every shipped robot)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder: <out>/<robot>/ per model, the folder to load() (default: "
                             "./generated/<robot>/ under the current directory; the package's generated/ for the "
                             "shipped robots' own files)")
    parser.add_argument("--check", action="store_true", help="do not write; fail with a diff if anything is stale")
    parser.add_argument("--parametric", action="store_true",
                        help="emit <name>_parametric: functions taking the model's lengths and inertias as p")
    parser.add_argument("--no-christoffel", action="store_true",
                        help="omit christoffel_symbols and coriolis_matrix (O(n^3) outputs; long chains)")
    parser.add_argument("--kinematics-only", action="store_true",
                        help="emit the kinematic functions only (automatic for a model without inertial data)")
    _add_urdf_options(parser)
    args = parser.parse_args(argv)
    stale = False
    start = time.perf_counter()
    try:
        if args.models:
            jobs = [(resolve_model(m), args.parametric) for m in args.models]
        else:
            jobs = [(path, False) for path in shipped_models()]
            jobs += [(ROBOTS / f"{name}.toml", True) for name in SHIPPED_PARAMETRIC]
        urdf_options = [f"--{k}" for k in ("base", "tip", "name", "hold") if getattr(args, k)]
        if urdf_options and not any(is_urdf(path) for path, _ in jobs):
            raise ModelError(", ".join(urdf_options),
                             detail="these options choose a URDF file's chain; no URDF file was given")
        for path, parametric in jobs:
            model = read_urdf_model(path, args)[0] if is_urdf(path) else load_model(path)
            label = f"{model.name}_parametric" if parametric else model.name
            out_dir = _output_folder(path, model, label, args.out)
            print(f"{label} ({path.name}, {model.dof} joints)", flush=True)
            dynamics = not args.kinematics_only
            if dynamics and not has_inertia(model):
                print(f"  note: {model.name} has no inertial data (no link mass or inertia): deriving its "
                      f"kinematics only, as with --kinematics-only", flush=True)
                dynamics = False
            files = derive_model(model, log=lambda line: print(line, flush=True), parametric=parametric,
                                 christoffel=not args.no_christoffel, dynamics=dynamics)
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
    except (ModelError, emit.OutputError, LockTimeoutError) as exc:
        print(f"armgen derive: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the output folder: read-only, no space
        print(f"armgen derive: error: {exc.filename or ''}: cannot write ({exc.strerror})", file=sys.stderr)
        return 2
    print(f"done in {time.perf_counter() - start:.2f} s", flush=True)
    return 1 if stale else 0
