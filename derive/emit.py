"""Render lowered functions through the Jinja templates into ``generated/<robot>/``.

Output is a pure function of the model, the derive code, the templates and
the pinned tool versions: no dates, hosts or absolute paths; every file ends in
exactly one LF. Writes are atomic (temporary file + rename), so an interrupted
``make derive`` never leaves a half-written file.
"""

from __future__ import annotations

import contextlib
import difflib
import hashlib
import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import jinja2
import symengine as se
from armgen.runtime.core import build
from armgen.runtime.core import manifest as manifest_mod

from . import analytic_ik
from .functions import FunctionSpec
from .kinematics import Parameter
from .lower import CasadiPrinter, CPrinter, Lowered, float_literal, lower
from .model import RobotModel, validate

ROOT = Path(__file__).resolve().parent.parent
TEMPLATES = ROOT / "templates"
ARMGEN_VERSION = "0.1.0"


def tool_versions() -> dict[str, str]:
    """Versions stamped into generated files (pinned in pyproject.toml)."""
    return {"armgen": ARMGEN_VERSION, "sympy": metadata.version("sympy"), "symengine": metadata.version("symengine"),
            "casadi": metadata.version("casadi")}


@dataclass(frozen=True)
class GeneratedFile:
    name: str
    text: str


# Free text from a model file (its description) reaches generated code only through ``comment_text``.
# The rule is safe by construction: printable ASCII except the characters that can open or close a
# comment or a string in C or Python, or start an escape or a trigraph: ``* \\ " ?``. Anything else
# is written as U+XXXX, so no text can leave the comment, whatever the template around it.
COMMENT_CHARS = frozenset(chr(c) for c in range(0x20, 0x7F)) - set('*\\"?')
COMMENT_MAX = 200  # characters of a description kept in the header comment (the manifest keeps it whole)


def comment_text(text: str) -> str:
    """Free text made safe inside a C block comment or a Python docstring (see COMMENT_CHARS)."""
    text = " ".join(text.split())  # newlines and tabs become single spaces: one comment line
    if len(text) > COMMENT_MAX:
        text = text[: COMMENT_MAX - 3] + "..."
    return "".join(ch if ch in COMMENT_CHARS else f"U+{ord(ch):04X}" for ch in text)


_C_ESCAPES = {'"': '\\"', "\\": "\\\\", "?": "\\?", "\n": "\\n", "\t": "\\t"}


def c_string(text: str) -> str:
    """The contents of a C string literal for ``text``: quotes, backslashes, the trigraph ``?`` and
    control characters escaped (non-printable ones as the octal bytes of their UTF-8); printable
    UTF-8 is kept, the generated files' encoding."""
    out = []
    for ch in text:
        if ch in _C_ESCAPES:
            out.append(_C_ESCAPES[ch])
        elif ch.isprintable():
            out.append(ch)
        else:
            out.extend(f"\\{b:03o}" for b in ch.encode())
    return "".join(out)


def _environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATES)),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )
    env.filters["comment"] = comment_text
    env.filters["c_string"] = c_string
    return env


SINGULAR_HINTS = {
    "forward_dynamics": "the mass matrix D(q) is singular here (a joint that moves no mass and has no rotor "
                        "inertia?)",
}


def _arg_what(model: RobotModel, arg_name: str, doc: str, unit: str) -> str:
    """Short description used in runtime error messages: 'q1..q7 of welding7 [rad]'."""
    if arg_name == "q" or arg_name.startswith("q"):
        names = [j.name for j in model.joints]
        span = f"{names[0]}..{names[-1]}" if len(names) > 2 else ", ".join(names)
        return f"{span} of {model.name} [{unit}]"
    return f"{doc} of {model.name} [{unit}]"


# The functions the simulator's batch calls lane-major (<function>_soa, templates/c/function.c.jinja).
SIM_SOA_FUNCTIONS = ("forward_dynamics", "inverse_dynamics", "gravity_vector")
# Functions with more operations get the plain batch loop: bounds the vector kernels' compile time.
LANE_MAX_OPS = 3000


def _lane_plan(low: Lowered, loads: list[dict[str, Any]], assigns: list[dict[str, str]]) -> dict[str, Any] | None:
    """The vector kernel of the batch form (templates/c/function.c.jinja), or None for a plain loop.

    The kernel takes sin and cos of every angle, for all lanes, in one loop before the body:
    independent chains that the core overlaps (inside the body they queued behind each other's
    polynomials). The single call takes its angles' sin and cos together in the same vector code.
    So each sin/cos must be a whole assignment of an input entry (``trig``, before ``rest``); a
    function with other trig, or none of its inputs read, keeps scalar trig and the loop of
    single calls. Decided from the lowering's structure (``Lowered.trig``, ``nested_trig``, the
    expressions' symbols), not from printed code.
    """
    if not loads or low.ops > LANE_MAX_OPS or low.nested_trig:
        return None
    by_local = {ld["local"]: ld for ld in loads}
    angles: list[dict[str, Any]] = []
    slot: dict[str, int] = {}
    trig, rest, read = [], [], set()
    for a, (_, expr), whole in zip(assigns, low.assigns, low.trig or [None] * len(assigns), strict=True):
        if whole is not None and whole[1] in by_local:
            func, local = whole
            if local not in slot:
                slot[local] = len(angles)
                ld = by_local[local]
                angles.append({"local": local, "arg": ld["arg"], "index": ld["index"]})
            trig.append({"name": a["name"], "func": func, "slot": slot[local]})
        elif whole is not None:
            return None  # sin/cos of a temporary: scalar trig
        else:
            rest.append(a)
            read |= {sym.name for sym in expr.free_symbols}
    for _, _, expr in low.stores:
        read |= {sym.name for sym in expr.free_symbols}
    # The loads the lane body still reads (angles that only feed sin and cos are read by the trig loop).
    return {"angles": angles, "trig": trig, "rest": rest, "loads": [ld for ld in loads if ld["local"] in read]}


ROLLOUTS_SUFFIX = "_rollouts"  # the extension of simulate_batch (its unit in the manifest names it)


def later_suffix(on_first_call: bool | str) -> str:
    """The extension-module suffix of a function: "" (the main one, load()), "_on_first_call" (True) or
    "_<name>" (its own, a group compiled on first call)."""
    if not on_first_call:
        return ""
    return "_on_first_call" if on_first_call is True else f"_{on_first_call}"


def _function_context(model: RobotModel, low: Lowered, prefix: str) -> dict[str, Any]:
    spec = low.spec
    c_print = CPrinter(low.names)
    py_print = CasadiPrinter(low.names)
    inputs = [
        {"name": a.name, "size": a.size, "shape": list(a.shape), "unit": a.unit, "doc": a.doc,
         "storage": a.storage, "what": _arg_what(model, a.name, a.doc, a.unit)}
        for a in spec.inputs
    ]
    outputs = [
        {"name": a.name, "size": a.size, "shape": list(a.shape), "unit": a.unit, "doc": a.doc,
         "storage": a.storage, "casadi_rows": a.size // a.shape[-1] if len(a.shape) >= 2 else a.size}
        for a in spec.outputs
    ]
    py_outputs: dict[str, list[str]] = {a.name: [] for a in spec.outputs}
    for arg, _, expr in low.stores:
        py_outputs[arg].append(py_print(expr))
    # The C argument list as data (templates/c/args.jinja prints the prototypes and calls from it).
    args = [{"name": a["name"], "size": a["size"], "input": True, "slot": k} for k, a in enumerate(inputs)]
    args += [{"name": a["name"], "size": a["size"], "input": False, "slot": k} for k, a in enumerate(outputs)]
    loads = [{"local": loc, "arg": arg, "index": i} for loc, arg, i in low.loads]
    assigns = [{"name": n, "code": c_print(e)} for n, e in low.assigns]
    stores = [{"arg": a, "index": i, "code": c_print(e)} for a, i, e in low.stores]
    # An output equal to an earlier one (D's mirrored half, a Christoffel symbol's twin) is copied
    # from it in memory: gcc's SLP vectoriser may otherwise compute the value again inside a vector,
    # contracted differently under -ffast-math, and D(q) comes out 1 ulp from symmetric.
    first: dict[Any, dict[str, Any]] = {}
    copies = []
    for st, (_, _, expr) in zip(stores, low.stores, strict=True):
        if expr in first:
            copies.append({"arg": st["arg"], "index": st["index"], "source": first[expr]})
        elif not isinstance(expr, se.Number):  # constants are written as themselves
            first[expr] = st
    copied = {(c["arg"], c["index"]) for c in copies}
    lanes = _lane_plan(low, loads, assigns)
    return {
        "name": spec.name,
        "doc": spec.doc,
        "on_first_call": spec.on_first_call,
        "inputs": inputs,
        "outputs": outputs,
        "ops": low.ops,
        "args": args,
        "loads": loads,
        "assigns": assigns,
        "py_assigns": [{"name": n, "code": py_print(e)} for n, e in low.assigns],
        "stores": stores,
        "c_stores": [st for st in stores if (st["arg"], st["index"]) not in copied],
        "c_copies": copies,
        "lanes": lanes,
        # a lane-major entry (<function>_soa) for the simulator's batch of rollouts, where the function has lanes
        "soa": lanes is not None and spec.name in SIM_SOA_FUNCTIONS,
        "py_outputs": py_outputs,
        "singular_hint": SINGULAR_HINTS.get(spec.name, "overflow in the generated expressions"),
    }


# The numeric IK's options after the target and q0: the fields of <robot>_ik_options (<robot>_ik.h), in its order,
# which the binding takes by position or by these names (armgen.runtime.kinematics.ik passes them by name).
IK_OPTIONS = ("task", "max_iterations", "restarts", "tolerance", "lambda_min", "time_limit", "lower", "upper",
              "q_rest", "null_gain", "seed")  # + "p" (the model parameters) for a parametric build
# The simulator's scalar options (<robot>_sim.h's <robot>_sim_options, in this order): C type and meaning.
# The extension builds the numpy dtype Python fills from this struct's offsetof layout (<robot>_python_sim.c),
# so the only Python mirror is the field names armgen.runtime.sim.loop sets.
SIM_OPTIONS = (
    ("controller", "int32_t", "<PREFIX>SIM_REPORT, _PID_GRAVITY, _COMPUTED_TORQUE or _FREE"),
    ("integrator", "int32_t", "<PREFIX>SIM_RK4 or _SEMI_IMPLICIT_EULER"),
    ("physics_per_control", "int32_t", "physics steps per control step (zero-order hold), >= 1"),
    ("kalman", "int32_t", "0: raw readings, 1: constant-velocity Kalman, 2: driven by the commanded "
                          "acceleration, 3: ideal (the controller sees the true state)"),
    ("saturate", "int32_t", "1: clip commands at the effort limits (0: count them only)"),
    ("control_steps", "int64_t", "length of the run, in control steps, >= 1"),
    ("log_every", "int64_t", "log every log_every-th control step and a stopped run's last (<= 1: every one)"),
    ("seed", "uint64_t", "noise generator"),
    ("dt_control", "double", "control period [s], > 0"),
    ("torque_bandwidth", "double", "the drive's current loop: first-order torque lag's bandwidth [Hz] (0: none)"),
    ("integral_reset", "double", "report mode: reset the integral when it exceeds this (<= 0: never)"),
    ("report_a1", "double", "report mode's scalar filter: state coefficient"),
    ("report_q", "double", "report mode's scalar filter: process variance"),
    ("report_r", "double", "report mode's scalar filter: measurement variance"),
)
# numpy's type characters for the C types above (the dtype's formats, checked by the extension's layout).
_NUMPY_TYPES = {"int32_t": "i4", "int64_t": "i8", "uint64_t": "u8", "double": "f8"}


def _sim_options(prefix: str) -> list[dict[str, Any]]:
    width = max(len(f"{ctype} {name};") for name, ctype, _ in SIM_OPTIONS)
    return [{"name": name, "ctype": ctype, "numpy": _NUMPY_TYPES[ctype],
             "doc": doc.replace("<PREFIX>", prefix.upper()), "pad": width + 1 - len(f"{ctype} {name};")}
            for name, ctype, doc in SIM_OPTIONS]


def inputs_sha256(model: RobotModel) -> str:
    """What the generated files are a function of, besides the code: model and versions."""
    text = json.dumps({"model": model.sha256(), "versions": tool_versions()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def render(model: RobotModel, specs: list[FunctionSpec], lowered: list[Lowered] | None = None,
           parameters: Sequence[Parameter] = (), manifest_extra: dict[str, Any] | None = None) -> list[GeneratedFile]:
    """All generated files of one robot, as text (nothing is written). ``manifest_extra``: further top-level
    manifest entries (identification's parameter sets).

    The model is validated again here (a ``RobotModel`` can be made without the reader), so that
    every name printed into code is an identifier whatever the caller did.
    """
    validate(model, model.name)
    prefix = f"{model.name}_"
    lowered = lowered if lowered is not None else [lower(s) for s in specs]
    functions = [_function_context(model, low, prefix) for low in lowered]
    digest = inputs_sha256(model)
    context = {
        "robot": {"name": model.name, "dof": model.dof, "description": model.description or model.name},
        "functions": functions,
        "versions": tool_versions(),
        "inputs_sha256": digest,
        "prefix": prefix,
        "guard": f"ARMGEN_{model.name.upper()}_H",
        "module": f"_armgen_{model.name}",
        "joint_names": [j.name for j in model.joints],
        "q_unit": functions[0]["inputs"][0]["unit"] if functions else "",
        "parameters": [{"index": k, "name": p.name, "value": float_literal(p.value), "unit": p.unit}
                       for k, p in enumerate(parameters)],
        # The compiled IK solver and simulator; a parametric build's take p (the last argument of every
        # generated function) in their options and config, and pass it through.
        "revolute_mask": sum(1 << i for i, j in enumerate(model.joints) if j.type == "revolute"),
        "parametric": bool(parameters),
        "ik": {"tool_pose", "tool_pose_jacobian"} <= {f["name"] for f in functions},
        "sim": {"forward_dynamics", "inverse_dynamics", "gravity_vector"} <= {f["name"] for f in functions},
        # Closed-form IK for welding7-type arms (derive/analytic_ik.py checks the structure), geometry as literals.
        "ika": None if parameters or "tool_pose" not in {f["name"] for f in functions}
        else analytic_ik.template_context(model),
    }
    context["ik_analytic"] = context["ika"] is not None
    context["soa_functions"] = [f["name"] for f in functions if f["soa"]]
    context["sim_options"] = _sim_options(prefix)
    context["ik_options"] = list(IK_OPTIONS) + (["p"] if parameters else [])
    context["kernels_guard"] = f"ARMGEN_{model.name.upper()}_KERNELS_H"
    env = _environment()

    def rendered(name: str, template: str, **extra: Any) -> GeneratedFile:
        return GeneratedFile(name, _normalise(env.get_template(template).render({**context, **extra})))

    # One C unit per generated function (SymForce's layout): <robot>_<function>.c with its own header,
    # compiled and cached on its own; the trig and lane kernels they share in <robot>_kernels.h.
    files = [rendered(f"{model.name}.h", "c/robot.h.jinja"),
             rendered(f"{prefix}kernels.h", "c/kernels.h.jinja")]
    units = []
    for f in functions:
        header = f"{prefix}{f['name']}.h"
        guard = f"ARMGEN_{(prefix + f['name']).upper()}_H"
        files.append(rendered(header, "c/function.h.jinja", f={**f, "guard": guard}))
        files.append(rendered(f"{prefix}{f['name']}.c", "c/function.c.jinja", f=f))
        units.append({"source": f"{prefix}{f['name']}.c", "flags": "math", "headers": [header, f"{prefix}kernels.h"],
                      "module": context["module"] + later_suffix(f["on_first_call"])})
    # The glue and the solvers include <robot>.h, hence every header. Solvers: no fast-math (limits, infinities).
    solvers = [part for part in ("ik", "sim", "ik_analytic") if context[part]]
    for part in solvers:
        files.append(rendered(f"{prefix}{part}.h", f"c/{part}.h.jinja"))
        files.append(rendered(f"{prefix}{part}.c", f"c/{part}.c.jinja", sim_part="one"))
    # The simulator's batch (simulate_batch, an eight-lane copy of the loop: several times its compile time) goes
    # into the extension compiled on first use, as the O(n^3) functions do: load() does not pay for it.
    batch = "sim" in solvers
    if batch:
        files.append(rendered(f"{prefix}sim_batch.c", "c/sim.c.jinja", sim_part="batch"))
    # The CPython glue, one unit per binding group (compiled in parallel): the generated functions, each solver,
    # and the module (method table, init). <robot>_python.h holds the checks they share. Functions marked
    # on_first_call get extensions of their own, <module><later_suffix>, that the runtime compiles when one
    # of their functions is first called: load() compiles only the main one.
    main_functions = [f for f in functions if not f["on_first_call"]]
    later_functions = [f for f in functions if f["on_first_call"]]
    module = context["module"]
    later_groups: dict[str, list[dict[str, Any]]] = {}  # "_on_first_call" or "_<name>" -> its functions
    for f in later_functions:
        later_groups.setdefault(later_suffix(f["on_first_call"]), []).append(f)
    # The simulator's batch is an extension of its own, compiled on the first simulate_batch call.
    rollouts_module = module + ROLLOUTS_SUFFIX
    if batch:
        later_groups.setdefault(ROLLOUTS_SUFFIX, [])

    def binding(name: str, doc: str, keywords: bool = True) -> dict[str, Any]:
        return {"name": name, "c_name": f"{prefix}py_{name}", "keywords": keywords, "doc": doc}

    solver_bindings = {"ik": ("ik", "Numeric IK (see armgen.runtime.ik.solve)."),
                       "sim": ("simulate", "Simulation (see armgen.runtime.sim)."),
                       "ik_analytic": ("ik_analytic", "Closed-form IK (see armgen.runtime.ik_analytic).")}
    main_bindings = [binding(f["name"], f["doc"]) for f in main_functions]
    main_bindings += [binding(name, doc, name == "ik") for name, doc in (solver_bindings[part] for part in solvers)]
    later_bindings = [binding(f["name"], f["doc"]) for f in later_functions]
    if batch:
        later_bindings.append(binding("simulate_batch", "Many rollouts per call (see armgen.runtime.sim).", False))
    glue_context = {"bindings": main_bindings + later_bindings, "python_guard": f"ARMGEN_{model.name.upper()}_PYTHON_H"}
    files.append(rendered(f"{prefix}python.h", "c/python.h.jinja", **glue_context))
    glue_units: list[tuple[str, str]] = []  # (source, module)
    if main_functions:
        files.append(rendered(f"{prefix}python_functions.c", "c/python_functions.c.jinja", functions=main_functions))
        glue_units.append((f"{prefix}python_functions.c", module))
    for part in solvers:
        files.append(rendered(f"{prefix}python_{part}.c", f"c/python_{part}.c.jinja", **glue_context, sim_part="one"))
        glue_units.append((f"{prefix}python_{part}.c", module))
    files.append(rendered(f"{prefix}python.c", "c/python_module.c.jinja",
                          **{**glue_context, "bindings": main_bindings}))
    glue_units.append((f"{prefix}python.c", module))
    for suffix, group in later_groups.items():
        group_names = {f["name"] for f in group}
        group_module = module + suffix
        if group:
            files.append(rendered(f"{prefix}python{suffix}_functions.c", "c/python_functions.c.jinja",
                                  functions=group))
            glue_units.append((f"{prefix}python{suffix}_functions.c", group_module))
        if group_module == rollouts_module:
            group_names.add("simulate_batch")
            files.append(rendered(f"{prefix}python_sim_batch.c", "c/python_sim.c.jinja", **glue_context,
                                  sim_part="batch"))
            glue_units.append((f"{prefix}python_sim_batch.c", group_module))
        files.append(rendered(f"{prefix}python{suffix}.c", "c/python_module.c.jinja",
                              **{**glue_context, "bindings": [b for b in later_bindings if b["name"] in group_names],
                                 "module": group_module, "sim": False}))
        glue_units.append((f"{prefix}python{suffix}.c", group_module))
    files.append(rendered(f"{prefix}casadi.py", "casadi/functions.py.jinja"))
    names = [f.name for f in files]
    clash = sorted({n for n in names if names.count(n) > 1})
    if clash:  # a function named like a fixed file (ik, sim, python, kernels): derive's bug, not the model's
        raise ValueError(f"{model.name}: generated file names clash: {', '.join(clash)}")
    headers = sorted(n for n in names if n.endswith(".h"))
    units += [{"source": f"{prefix}{part}.c", "flags": "solver", "headers": headers, "module": module}
              for part in solvers]
    if batch:
        units.append({"source": f"{prefix}sim_batch.c", "flags": "solver", "headers": headers,
                      "module": rollouts_module})
        # the dynamics the batch calls are linked into its extension too (the same objects)
        for unit in units:
            if unit["module"] == module and unit["source"] in {f"{prefix}{name}.c" for name in SIM_SOA_FUNCTIONS}:
                unit["also"] = [rollouts_module]
    units += [{"source": source, "flags": "glue", "headers": headers, "module": unit_module}
              for source, unit_module in glue_units]
    files.append(GeneratedFile("manifest.json", _manifest(model, functions, digest, files, parameters, units,
                                                           manifest_extra or {})))
    return files


def _normalise(text: str) -> str:
    lines = [line.rstrip() for line in text.splitlines()]
    return "\n".join(lines).rstrip("\n") + "\n"


def _manifest(model: RobotModel, functions: list[dict[str, Any]], digest: str, files: list[GeneratedFile],
              parameters: Sequence[Parameter], units: list[dict[str, Any]], extra: dict[str, Any]) -> str:
    manifest = {
        "generated_by": "armgen derive (`make derive`); do not edit by hand",
        "robot": model.name,
        "dof": model.dof,
        "versions": tool_versions(),
        "inputs_sha256": digest,
        "c_prefix": f"{model.name}_",
        "python_module": f"_armgen_{model.name}",
        "ik": bool(any(f.name.endswith("_ik.c") for f in files)),
        "sim": bool(any(f.name.endswith("_sim.c") for f in files)),
        "ik_analytic": bool(any(f.name.endswith("_ik_analytic.c") for f in files)),
        "storage": "row-major (C order) for every matrix",
        "functions": [
            {
                "name": f["name"],
                "doc": f["doc"],
                "ops": f["ops"],
                "non_finite_hint": f["singular_hint"],
                # The extension module holding its binding: python_module, compiled by load(), or
                # python_module + "_on_first_call" (or "_<name>"), compiled when one of its functions is first
                # called.
                "module": f"_armgen_{model.name}" + later_suffix(f["on_first_call"]),
                "inputs": [{k: a[k] for k in ("name", "shape", "unit", "doc", "what")} for a in f["inputs"]],
                "outputs": [{k: a[k] for k in ("name", "shape", "unit", "doc")} for a in f["outputs"]],
            }
            for f in functions
        ],
        "parameters": [{"name": p.name, "value": p.value, "unit": p.unit} for p in parameters],
        "model": model.to_dict(),
        "files": {f.name: hashlib.sha256(f.text.encode()).hexdigest() for f in files},
        # The C translation units the runtime compiles (each to its own cached object, in parallel), the
        # flags class of each (math: fast-math; solver: no fast-math; glue: the CPython module), the
        # generated headers it includes (part of its cache key) and the extension module it is linked into.
        "units": units,
        **extra,
    }
    # The runtime (armgen.runtime.manifest.canonical_sha256) recomputes this to refuse a manifest edited by hand.
    canonical = json.dumps(manifest, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    manifest["manifest_sha256"] = hashlib.sha256(canonical.encode()).hexdigest()
    return json.dumps(manifest, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that readers see the old or the new file, never a part."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; generated files are ordinary sources
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# Held (exclusive) by write_tree while it writes a generated folder; armgen.runtime.robot.load waits on it
# (shared) before it trusts what it read. Beside the folder, not in it (the folder holds only what the
# manifest lists); never removed: unlinking a lock file races with its next user.
DERIVE_LOCK = manifest_mod.DERIVE_LOCK
derive_lock_path = manifest_mod.derive_lock_path


class OutputError(RuntimeError):
    """A generated folder cannot be written without touching files that derive does not own."""


def owned_files(out_dir: Path) -> set[str]:
    """The files of ``out_dir`` that armgen wrote: those its manifest lists, and the manifest.

    Raises:
        OutputError: ``out_dir/manifest.json`` exists but is not a manifest written by armgen.
    """
    path = out_dir / "manifest.json"
    if not path.exists():
        return set()
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise OutputError(f"{path}: not a manifest written by armgen derive ({exc}); not touching this "
                          f"folder: remove it or choose another output folder") from None
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, dict) or "generated_by" not in data:
        raise OutputError(f"{path}: not a manifest written by armgen derive (no generated_by and files); "
                          f"not touching this folder: remove it or choose another output folder")
    # Only plain names in the folder itself: a manifest must not make derive delete ../anything.
    plain = {name for name in files if isinstance(name, str) and manifest_mod.PLAIN_NAME.fullmatch(name)}
    return plain | {"manifest.json"}


def derive_lock(out_dir: Path) -> contextlib.AbstractContextManager[None]:
    """Hold the folder's derive lock (exclusive) while the body writes it (waits are bounded, as the runtime's)."""
    return build.locked(derive_lock_path(out_dir), f"another armgen derive writing {out_dir}")


def write_tree(files: list[GeneratedFile], out_dir: Path) -> list[str]:
    """Write the files into ``out_dir``; remove the files of an older generation. Returns the names changed.

    Only files that derive owns are touched: those the folder's manifest lists. A file in the way
    that no manifest lists is never overwritten (OutputError), and other files are left alone.
    The manifest is written last, so a reader sees either the old manifest or every new source.

    Raises:
        OutputError: a file to write exists and was not written by derive, or ``out_dir`` is not a folder.
    """
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a folder; choose another output folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out_dir}: cannot create the output folder ({exc.strerror})") from None
    with derive_lock(out_dir):
        owned = owned_files(out_dir)
        foreign = sorted(f.name for f in files if f.name not in owned and (out_dir / f.name).exists())
        if foreign:
            raise OutputError(f"{out_dir}: {', '.join(foreign)} exist(s) and no armgen manifest there lists them; "
                              f"not overwriting files derive did not write: move them or choose another "
                              f"output folder")
        changed = []
        for f in sorted(files, key=lambda f: f.name == "manifest.json"):
            target = out_dir / f.name
            if not target.is_file() or target.read_text(encoding="utf-8") != f.text:
                write_atomic(target, f.text)
                changed.append(f.name)
        for old in sorted(owned - {f.name for f in files}):
            if (out_dir / old).is_file():
                (out_dir / old).unlink()
                changed.append(old)
    return changed


def diff_tree(files: list[GeneratedFile], out_dir: Path) -> str:
    """Unified diff between ``out_dir`` and a fresh render; empty when up to date."""
    chunks = []
    keep = {f.name for f in files}
    for f in files:
        target = out_dir / f.name
        old = target.read_text(encoding="utf-8") if target.exists() else ""
        if old != f.text:
            chunks.extend(difflib.unified_diff(
                old.splitlines(keepends=True), f.text.splitlines(keepends=True),
                fromfile=f"{out_dir.name}/{f.name} (committed)", tofile=f"{out_dir.name}/{f.name} (fresh)", n=1))
    if out_dir.exists():
        for extra in sorted(p.name for p in out_dir.iterdir() if p.is_file() and p.name not in keep):
            chunks.append(f"--- {out_dir.name}/{extra}: not produced by derive (remove it)\n")
    return "".join(chunks)
