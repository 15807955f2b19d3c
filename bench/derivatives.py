"""``python -m bench --only derivatives``: the dynamics derivatives of welding7, ns per call (issue 18).

Three implementations of the same two functions, timed single-call in one run, medians:

* armgen's generated C (``inverse_dynamics_derivatives``, ``forward_dynamics_derivatives``), its own
  units compiled with ``MATH_FLAGS``, as ``load()`` compiles them;
* CasADi SX's own ``jacobian`` of the same dynamics (bench/casadi_ref.py ``SXModel``: τ of
  ``inverse_dynamics``, q̈ of ``forward_dynamics``), through ``casadi.cse``, generated to C and
  compiled with the same flags;
* Pinocchio C++ ``computeRNEADerivatives`` / ``computeABADerivatives`` (bench/pinocchio_cpp.py;
  the viscous friction's derivative added as armgen has it).

Calls cycle over 256 seeded configurations (bench/c/bench_timing.h, interleaved rounds). The first
configurations' outputs of the three are compared before anything is reported.
Targets: armgen ≤ half of Pinocchio C++ and ≤ CasADi SX C.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from armgen.derive.model import load_model
from armgen.runtime import build, load

from . import BENCH_DIR, CACHE_DIR, ROOT, pinocchio_cpp, system
from .casadi_ref import SXModel, generate_c, row_major
from .charness import HARNESS_FLAGS, _run
from .functions import make_inputs
from .pinocchio_ref import pinocchio_model, write_model_text
from .report import write_results

FUNCTIONS = ("inverse_dynamics_derivatives", "forward_dynamics_derivatives")
# Input roles and output blocks (each n × n, row-major) of each function.
ROLES = {"inverse_dynamics_derivatives": ("q", "qd", "qdd"), "forward_dynamics_derivatives": ("q", "qd", "tau")}
OUTPUTS = {"inverse_dynamics_derivatives": 2, "forward_dynamics_derivatives": 3}
CYCLE = 256
DUMP = 16
TOLERANCE = 1e-8  # relative to the largest entry of each output block


def casadi_functions(sx: SXModel) -> list[ca.Function]:
    """``cref_<name>``: CasADi SX ``jacobian`` of τ (inverse dynamics) and of q̈ (forward dynamics)."""
    tau = sx.inverse_dynamics()
    qdd = sx.forward_dynamics()
    idd = [ca.jacobian(tau, sx.q), ca.jacobian(tau, sx.qd)]
    fdd = [ca.jacobian(qdd, sx.q), ca.jacobian(qdd, sx.qd), ca.jacobian(qdd, sx.tau)]
    out = []
    for name, jacs, roles in (("inverse_dynamics_derivatives", idd, ROLES["inverse_dynamics_derivatives"]),
                              ("forward_dynamics_derivatives", fdd, ROLES["forward_dynamics_derivatives"])):
        exprs = ca.cse([row_major(j) for j in jacs])
        out.append(ca.Function(f"cref_{name}", [sx.symbols[r] for r in roles], exprs))
    return out




def build_harness(work: Path, gen_dir: Path, prefix: str, n: int, cref_c: Path, cc: list[str]) -> Path:
    """armgen's two units and CasADi's C at ``MATH_FLAGS``, the loop at ``HARNESS_FLAGS``, one binary."""
    objs = []
    for name in FUNCTIONS:
        obj = work / f"armgen_{name}.o"
        _run([*cc, *build.MATH_FLAGS, f"-I{gen_dir}", "-c", str(gen_dir / f"{prefix}{name}.c"), "-o", str(obj)], work)
        objs.append(obj)
    _run([*cc, *build.MATH_FLAGS, "-c", str(cref_c), "-o", str(work / "cref.o")], work)
    src = work / "harness.c"
    template = (BENCH_DIR / "c" / "derivatives.c.in").read_text()
    src.write_text(template.replace("@DOF@", str(n)).replace("@P@", prefix))
    _run([*cc, *HARNESS_FLAGS, f"-I{BENCH_DIR / 'c'}", "-c", str(src), "-o", str(work / "harness.o")], work)
    binary = work / "harness"
    _run([*cc, str(work / "harness.o"), *map(str, objs), str(work / "cref.o"), "-lm", "-o", str(binary)], work)
    return binary


def _blocks(path: Path, count: int, n: int) -> np.ndarray:
    return np.fromfile(path).reshape(DUMP, count, n, n)


def max_rel(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a − b| over each output block's largest |b| (at least 1), over all configurations."""
    scale = np.maximum(1.0, np.max(np.abs(b), axis=(2, 3), keepdims=True))
    return float(np.max(np.abs(a - b) / scale))


def run(args: argparse.Namespace, phase: Callable[[str], None]) -> int:
    cc = build.compiler()
    if cc is None:
        raise SystemExit("bench: no C compiler ($CC, else cc)")
    robot_name = args.robot
    model = load_model(ROOT / "robots" / f"{robot_name}.toml")
    robot = load(robot_name, backend="c")
    n = robot.dof
    gen_dir = Path(robot.path)
    prefix = robot.manifest["c_prefix"]
    work = CACHE_DIR / f"derivatives-{robot_name}"
    work.mkdir(parents=True, exist_ok=True)
    dumps = work / "dumps"
    dumps.mkdir(exist_ok=True)
    inputs = make_inputs(robot.manifest, CYCLE)  # the function benchmark's seeded states
    for role, arr in inputs.items():
        arr.tofile(work / f"inputs_{role}.bin")

    phase("CasADi SX jacobian of the same dynamics -> C ...")
    sx = SXModel(model)
    cas = casadi_functions(sx)
    cref_c = generate_c(cas, work / "cref")
    ops = {f.name()[5:]: {"casadi_sx_instructions": int(f.n_instructions())} for f in cas}
    for fn in robot.manifest["functions"]:
        if fn["name"] in FUNCTIONS:
            ops[fn["name"]]["armgen_ops"] = fn["ops"]
    phase("compiling the C harness (armgen and CasADi at MATH_FLAGS) ...")
    binary = build_harness(work, gen_dir, prefix, n, cref_c, cc)
    phase("timing armgen C and CasADi SX C ...")
    c_json = json.loads(_run([str(binary), str(work), str(args.samples), str(args.sample_ms * 1e6), str(DUMP),
                              str(dumps)], work))
    c_times = {v["name"]: v for v in c_json["variants"]}

    pin_times: dict[str, Any] = {}
    not_run = []
    if args.no_pinocchio_cpp:
        not_run.append("Pinocchio C++ (--no-pinocchio-cpp)")
    elif (why := pinocchio_cpp.available()) is not None:
        not_run.append(f"Pinocchio C++: {why}")
    else:
        pm, fid = pinocchio_model(model)
        write_model_text(pm, fid, work / "pinocchio_model.txt")
        phase("timing Pinocchio C++ computeRNEADerivatives / computeABADerivatives ...")
        cpp = pinocchio_cpp.run(pinocchio_cpp.ensure_built(), work / "pinocchio_model.txt", work, CYCLE,
                                args.samples, args.sample_ms * 1e6, DUMP, dumps, list(FUNCTIONS))
        pin_times = {v["name"].split("/", 1)[1]: v for v in cpp["variants"]}

    rows = {}
    ok = True
    for name in FUNCTIONS:
        k = OUTPUTS[name]
        a = _blocks(dumps / f"armgen__{name}.bin", k, n)
        agreement = {"armgen_vs_casadi": max_rel(a, _blocks(dumps / f"casadi__{name}.bin", k, n))}
        if name in pin_times:
            agreement["armgen_vs_pinocchio_cpp"] = max_rel(a, _blocks(dumps / f"pinocchio_{name}.bin", k, n))
        ok &= all(v <= TOLERANCE for v in agreement.values())
        armgen = c_times[f"armgen/{name}"]["median_ns"]
        casadi = c_times[f"casadi/{name}"]["median_ns"]
        pin = pin_times.get(name, {}).get("median_ns")
        rows[name] = {"armgen_ns": armgen, "casadi_sx_ns": casadi, "pinocchio_cpp_ns": pin, "ops": ops[name],
                      "agreement": agreement,
                      "targets": {"le_half_pinocchio": pin is not None and armgen <= 0.5 * pin,
                                  "le_casadi": armgen <= casadi}}
    res = {"robot": robot_name, "dof": n, "system": system.describe(cc), "flags": list(build.MATH_FLAGS),
           "settings": {"samples": args.samples, "sample_ms": args.sample_ms, "cycle": CYCLE, "dump": DUMP,
                        "tolerance": TOLERANCE}, "not_run": not_run, "functions": rows}
    md = markdown(res)
    print(md)
    md_path, _ = write_results(args.out, "derivatives", md, res)
    print(f"wrote {md_path}")
    if not ok:
        print("bench: implementations DISAGREE (see the agreement columns)")
        return 1
    return 0


def markdown(res: dict[str, Any]) -> str:
    s = res["system"]
    lines = [
        f"# Dynamics derivatives, {res['robot']} ({res['dof']} joints)", "",
        f"{s.get('date', '')}, {s.get('cpu', '')}; `python -m bench --only derivatives`. Single calls cycling over "
        f"{res['settings']['cycle']} seeded states, median ns per call of {res['settings']['samples']} interleaved "
        f"rounds, one run; armgen and CasADi SX C compiled with `{' '.join(res['flags'])}`, Pinocchio C++ with "
        "the same optimisation flags (bench/pinocchio_cpp.py).", "",
        "| function | armgen C | CasADi SX C (jacobian) | Pinocchio C++ | armgen / Pinocchio | armgen / CasADi "
        "| armgen ops | CasADi instructions | max rel. dev. vs CasADi, Pinocchio |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for name, r in res["functions"].items():
        pin = r["pinocchio_cpp_ns"]
        ag = r["agreement"]
        pin_ns = "-" if pin is None else f"{pin:.0f}"
        pin_ratio = "-" if pin is None else f"{r['armgen_ns'] / pin:.2f}"
        lines.append(
            f"| {name} | {r['armgen_ns']:.0f} | {r['casadi_sx_ns']:.0f} | {pin_ns} | "
            f"{pin_ratio} | {r['armgen_ns'] / r['casadi_sx_ns']:.2f} | "
            f"{r['ops'].get('armgen_ops', '-')} | {r['ops']['casadi_sx_instructions']} | "
            f"{ag['armgen_vs_casadi']:.1e}, {ag.get('armgen_vs_pinocchio_cpp', float('nan')):.1e} |")
    lines += ["", "Targets (issue 18): armgen ≤ ½ Pinocchio C++ and ≤ CasADi SX C: " + ", ".join(
        f"{name}: {'met' if all(r['targets'].values()) else 'NOT met ' + str(r['targets'])}"
        for name, r in res["functions"].items())]
    if res["not_run"]:
        lines += ["", "Not run: " + "; ".join(res["not_run"])]
    return "\n".join(lines) + "\n"
