"""Scaling with the number of joints: ``python -m bench --only scaling``.

For seeded random serial chains of n = 2, 4, ..., 12 joints
(``armgen.testing.references.random_model``, standard DH, one seed for every n, so the
n-joint chain is the first n joints of the longer ones up to its last link's
inertia and the base/tool poses; the seed is the first from ``SEED_START``
whose chains all have a nonsingular M(q), see ``choose_seed``) this measures:

- **derive time** of ``derive_model(model)`` (what ``make derive`` runs), per
  stage (its log lines: kinematics, check, dynamics, cse, render) and per
  function's lowering (CSE), in a worker process killed at a time cap
  (``--scaling-cap``, default 8 minutes: recorded as "over cap");
- the same for ``derive_model(model, christoffel=False)`` (``armgen derive
  --no-christoffel``), which leaves out the two Euler–Lagrange outputs of
  O(n³) entries (``christoffel_symbols``, ``coriolis_matrix``); every other
  function's code is the same (checked: equal operation counts);
- generated **operation counts** per function (manifest ``ops``) and **C size**;
- **compile time**: ``armgen.runtime.load`` on a cold ``ARMGEN_CACHE_DIR``
  (the math at ``MATH_FLAGS`` plus the Python glue, IK and sim loops);
- **per-call time in C** of ``mass_matrix``, ``inverse_dynamics`` and
  ``forward_dynamics`` against the CasADi SX reference
  (``bench.casadi_ref``: recursive Newton–Euler, M by columns, LDLᵀ; same
  flags, same harness, interleaved) and Pinocchio C++ (``crba``, ``rnea``,
  ``aba``; the cached ``bench.pinocchio_cpp`` binary, which reads any model);
  the harness and Pinocchio runs alternate in blocks, medians of the blocks;
- agreement of the three implementations (as ``python -m bench`` checks it).

Derived robots, their derive records and cold-compile times are cached under
``bench/.cache/scaling/`` keyed by the model, the variant and the contents of
``derive/`` and ``templates/``; ``--scaling-fresh`` measures everything again.
Results: ``bench/results/scaling.md``, ``.json`` and ``.png``.

The worker entry point (``python -m bench.scaling derive N VARIANT OUT SEED``) is
what the parent runs for each derivation.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from armgen.derive.model import RobotModel
from armgen.runtime import build

from . import BENCH_DIR, CACHE_DIR, RESULTS_DIR, ROOT, charness, pinocchio_cpp, system
from .functions import Selected, make_inputs, select

NS: tuple[int, ...] = (2, 4, 6, 8, 10, 12)
SEED_START = 7  # seeds tried from here: the first whose chains all have a nonsingular M(q) is used
COND_LIMIT = 1e10  # "nonsingular": max cond(M(q)) over COND_SAMPLES random q below this
COND_SAMPLES = 32
CAP_S = 480.0  # derive time cap per (n, variant) [s]
TARGET_S = 300.0  # issue 7: derive + compile of the 12-joint chain under 5 minutes
FUNCS: tuple[str, ...] = ("mass_matrix", "inverse_dynamics", "forward_dynamics")
PIN_CALL = {"mass_matrix": "crba", "inverse_dynamics": "rnea", "forward_dynamics": "aba"}
STAGES: tuple[str, ...] = ("kinematics", "check", "dynamics", "cse", "render")
# What christoffel=False leaves out: the Euler–Lagrange outputs with O(n³) entries.
CHRISTOFFEL_FUNCS: tuple[str, ...] = ("christoffel_symbols", "coriolis_matrix")
VARIANTS: dict[str, str] = {
    "full": "derive_model(model): every function armgen ships",
    "no_christoffel": "derive_model(model, christoffel=False) (`armgen derive --no-christoffel`): without "
                      + " and ".join(CHRISTOFFEL_FUNCS),
}
N_INPUTS = 256  # configurations in the input files (the harness cycles over 256)
DUMP = 256
TOLERANCE = 1e-12
SCALING_DIR = CACHE_DIR / "scaling"


def chain_model(n: int, seed: int) -> RobotModel:
    """The seeded random n-joint chain (standard DH), named ``chain<n>``."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from armgen.testing.references import random_model

    return random_model(np.random.default_rng(seed), n, "standard", name=f"chain{n}")


def max_condition(model: RobotModel, samples: int = COND_SAMPLES) -> float:
    """max cond(M(q)) over seeded random q within the limits (Pinocchio ``crba``)."""
    import pinocchio as pin

    from .pinocchio_ref import pinocchio_model

    pm, _ = pinocchio_model(model)
    data = pm.createData()
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(samples):
        q = np.array([rng.uniform(*j.limits.position) for j in model.joints])
        m = np.array(pin.crba(pm, data, q))
        worst = max(worst, float(np.linalg.cond(np.triu(m) + np.triu(m, 1).T)))
    return worst


def choose_seed(ns: Sequence[int]) -> tuple[int, dict[int, dict[int, float]]]:
    """The first seed from ``SEED_START`` whose chains (every n in ``ns``) have a nonsingular M(q).

    A random chain can be structurally singular (e.g. two prismatic joints
    along parallel axes moving the same mass: M(q) singular for every q, forward
    dynamics undefined); such a seed is skipped. Returns the seed and, per
    skipped seed, max cond(M) per n.
    """
    skipped: dict[int, dict[int, float]] = {}
    for seed in range(SEED_START, SEED_START + 100):
        conds = {n: max_condition(chain_model(n, seed)) for n in ns}
        if all(c < COND_LIMIT for c in conds.values()):
            return seed, skipped
        skipped[seed] = conds
    raise SystemExit(f"bench scaling: no seed in {SEED_START}..{SEED_START + 99} gives nonsingular chains")


# ---------------------------------------------------------------------------
# Derivation (worker process)


def worker(n: int, variant: str, out: Path, seed: int) -> int:
    """Derive chain ``n`` (``variant``), write ``out/gen/`` and ``out/derive.json``; prints the log lines."""
    from armgen.derive import emit, pipeline

    model = chain_model(n, seed)
    lines: list[str] = []

    def log(line: str) -> None:
        lines.append(line)
        print(line, flush=True)

    if variant not in VARIANTS:
        raise SystemExit(f"unknown variant {variant!r}")
    lowered_times: dict[str, dict[str, float]] = {}
    real_lower = pipeline.lower

    def timed_lower(spec: Any, cse_cache: Any = None) -> Any:  # instrumentation of this process only
        t0 = time.perf_counter()
        low = real_lower(spec, cse_cache)
        lowered_times[spec.name] = {"lower_s": time.perf_counter() - t0, "ops": low.ops}
        return low

    pipeline.lower = timed_lower  # type: ignore[assignment]
    start = time.perf_counter()
    if variant == "full":
        files = pipeline.derive_model(model, log=log)
    else:
        files = pipeline.derive_model(model, log=log, christoffel=False)
    derive_s = time.perf_counter() - start
    gen = out / "gen"
    emit.write_tree(files, gen)
    stages: dict[str, float] = {}
    for line in lines:
        _, _, rest = line.partition(": ")
        name, _, value = rest.partition(" ")
        if name in STAGES:
            stages[name] = float(value.split()[0])
    sizes = {f.name: len(f.text.encode()) for f in files}
    record = {
        "status": "ok", "n": n, "variant": variant, "derive_s": derive_s, "stages_s": stages,
        "lower": lowered_times,
        "c_bytes": sum(sizes[u["source"]] for u in json.loads((gen / "manifest.json").read_text())["units"]
                       if u["flags"] == "math"),  # the generated functions' units (one file each)
        "c_total_bytes": sum(v for k, v in sizes.items() if k.endswith((".c", ".h"))), "files_bytes": sizes,
        "max_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    (out / "derive.json").write_text(json.dumps(record, indent=2) + "\n")
    return 0


# ---------------------------------------------------------------------------
# Caching and the parent side of derivation


def _source_hash() -> str:
    """sha256 over derive/*.py and templates/** (the code that shapes a derivation)."""
    h = hashlib.sha256()
    for folder in (ROOT / "derive", ROOT / "templates"):
        for p in sorted(folder.rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts:
                h.update(str(p.relative_to(ROOT)).encode())
                h.update(p.read_bytes())
    return h.hexdigest()


def derive_key(model: RobotModel, variant: str, sources: str) -> str:
    """Cache key of one derivation: model, variant, derive/templates sources, tool versions."""
    from armgen.derive import emit

    text = json.dumps({"model": model.to_dict(), "variant": variant, "sources": sources,
                       "versions": emit.tool_versions()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def ensure_derived(n: int, seed: int, variant: str, cap_s: float, fresh: bool, sources: str,
                   phase: Callable[[str], None]) -> tuple[dict[str, Any], Path]:
    """The derive record of (n, variant) and its folder, deriving in a worker if not cached.

    A cached "over cap" record is reused only when its cap was at least ``cap_s``.
    """
    model = chain_model(n, seed)
    folder = SCALING_DIR / f"{model.name}-{variant}-{derive_key(model, variant, sources)}"
    record_path = folder / "derive.json"
    if not fresh and record_path.exists():
        rec = json.loads(record_path.read_text())
        if rec["status"] == "ok" or (rec["status"] == "over cap" and rec["cap_s"] >= cap_s):
            rec["cached"] = True
            phase(f"  n = {n} {variant}: cached derive ({rec['status']}, {rec.get('derive_s', 0):.1f} s)")
            return rec, folder
    if folder.exists():
        shutil.rmtree(folder)
    SCALING_DIR.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=SCALING_DIR))
    phase(f"  n = {n} {variant}: deriving (cap {cap_s:.0f} s) ...")
    cmd = [sys.executable, "-m", "bench.scaling", "derive", str(n), variant, str(tmp), str(seed)]
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        log, _ = proc.communicate(timeout=cap_s + 30)  # + interpreter start and writing the files
        wall = time.perf_counter() - start
        status = "ok" if proc.returncode == 0 else "failed"
    except subprocess.TimeoutExpired:
        proc.kill()
        log, _ = proc.communicate()
        wall = time.perf_counter() - start
        status = "over cap"
    rec: dict[str, Any] = {}
    if status == "ok":
        rec = json.loads((tmp / "derive.json").read_text())
        if rec["derive_s"] > cap_s:
            status = "over cap"
    if status != "ok":
        stages: dict[str, float] = {}
        for line in log.splitlines():
            _, _, rest = line.partition(": ")
            name, _, value = rest.partition(" ")
            if name in STAGES:
                stages[name] = float(value.split()[0])
        rec = {"status": status, "n": n, "variant": variant, "stages_s": stages, "log_tail": log[-2000:]}
        shutil.rmtree(tmp / "gen", ignore_errors=True)
    rec.update({"cap_s": cap_s, "wall_s": wall, "measured": time.strftime("%Y-%m-%d %H:%M:%S"),
                "model_name": model.name})
    (tmp / "derive.json").write_text(json.dumps(rec, indent=2) + "\n")
    os.replace(tmp, folder)
    rec["cached"] = False
    what = f"{rec['derive_s']:.1f} s" if status == "ok" else f"{status} after {wall:.0f} s"
    phase(f"  n = {n} {variant}: {what}")
    if status == "failed":
        print(log[-3000:], file=sys.stderr)
    return rec, folder


def ensure_compiled(folder: Path, fresh: bool, phase: Callable[[str], None], label: str) -> dict[str, Any]:
    """Cold-cache ``armgen.runtime.load`` of ``folder/gen``: its time and the build folder (cached)."""
    from armgen.runtime import load

    record_path = folder / "compile.json"
    build_dir = folder / "build"
    if not fresh and record_path.exists():
        rec = json.loads(record_path.read_text())
        if list(build_dir.glob("*/*.o")):
            rec["cached"] = True
            return rec
    if build_dir.exists():
        shutil.rmtree(build_dir)
    build_dir.mkdir()
    phase(f"  {label}: compiling (cold cache) ...")
    old = os.environ.get("ARMGEN_CACHE_DIR")
    os.environ["ARMGEN_CACHE_DIR"] = str(build_dir)
    try:
        start = time.perf_counter()
        robot = load(folder / "gen", backend="c")
        if "christoffel_symbols" in robot.functions:  # its extension is compiled on the first call: count it
            robot.christoffel_symbols(np.zeros(robot.dof))
        compile_s = time.perf_counter() - start
    finally:
        if old is None:
            os.environ.pop("ARMGEN_CACHE_DIR", None)
        else:
            os.environ["ARMGEN_CACHE_DIR"] = old
    rec = {"compile_s": compile_s, "math_flags": list(build.MATH_FLAGS),
           "measured": time.strftime("%Y-%m-%d %H:%M:%S")}
    record_path.write_text(json.dumps(rec, indent=2) + "\n")
    phase(f"  {label}: compiled in {compile_s:.1f} s")
    rec["cached"] = False
    return rec


# ---------------------------------------------------------------------------
# Timing: armgen and CasADi in one harness, Pinocchio C++ beside it


def _rename_globals(obj: Path, prefix: str) -> None:
    """Prefix every defined global symbol of ``obj`` (``objcopy --redefine-syms``)."""
    out = subprocess.run(["nm", "--defined-only", "-g", "-P", str(obj)], capture_output=True, text=True,
                         check=True).stdout
    mapping = obj.with_suffix(".syms")
    mapping.write_text("".join(f"{s} {prefix}{s}\n" for s in (line.split()[0] for line in out.splitlines()
                                                               if line.strip())))
    subprocess.run(["objcopy", f"--redefine-syms={mapping}", str(obj)], check=True)


def _run_harness(binary: Path, work: Path, samples: int, sample_ns: float, dumps: Path) -> dict[str, Any]:
    """Run the C harness; its JSON (a non-finite checksum, printed as ``nan``/``inf``, read as NaN)."""
    out = subprocess.run([str(binary), str(work), str(N_INPUTS), str(samples), str(sample_ns), str(DUMP),
                          str(dumps)], cwd=work, capture_output=True, text=True, check=True).stdout
    return json.loads(re.sub(r"(?<=: )-?(nan|inf)\b", "NaN", out))


def _casadi_ops(fn: Any) -> int:
    """Arithmetic instructions of a CasADi SX Function (constants, inputs and outputs not counted)."""
    import casadi as ca

    skip = {ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_PARAMETER}
    return sum(1 for k in range(fn.n_instructions()) if fn.instruction_id(k) not in skip)


@dataclass
class Timed:
    """Per-call medians [ns] by implementation and function, plus what went into them."""

    medians: dict[str, dict[str, float]]
    blocks: dict[str, dict[str, list[dict[str, float]]]]
    agreement: dict[str, dict[str, float]]
    casadi: dict[str, Any]


def _max_dev(a: np.ndarray, b: np.ndarray, scale: np.ndarray) -> float:
    return float(np.max(np.max(np.abs(a - b), axis=1) / scale))


def time_calls(n: int, seed: int, gen_dir: Path, build_dir: Path, work: Path, blocks: int, samples: int,
               sample_ms: float, phase: Callable[[str], None]) -> Timed:
    """Build the harness for chain ``n`` and time armgen, CasADi SX C and Pinocchio C++ in ``blocks``."""
    from .casadi_ref import C_PREFIX, SXModel, generate_c, reference_function
    from .pinocchio_ref import pinocchio_model, write_model_text

    cc = build.compiler()
    if cc is None:
        raise SystemExit("bench: no C compiler ($CC, else cc)")
    model = chain_model(n, seed)
    manifest = json.loads((gen_dir / "manifest.json").read_text())
    robot, prefix = manifest["robot"], manifest["c_prefix"]
    funcs: list[Selected] = [s for s in select(manifest, ("dynamics",))[0] if s.name in FUNCS]
    if [s.name for s in funcs] != list(FUNCS):
        raise SystemExit(f"bench scaling: {robot} lacks some of {FUNCS}")
    if work.exists():
        shutil.rmtree(work)
    dumps = work / "dumps"
    dumps.mkdir(parents=True)
    inputs = make_inputs(manifest, N_INPUTS)
    for role, arr in inputs.items():
        arr.tofile(work / f"inputs_{role}.bin")

    # CasADi SX reference: build (+ cse), generate C, compile.
    t0 = time.perf_counter()
    sx = SXModel(model)
    cas = {s.name: reference_function(sx, s.name, s.spec.inputs) for s in funcs}
    t1 = time.perf_counter()
    cref_c = generate_c(list(cas.values()), work / "cref")
    t2 = time.perf_counter()
    fs = charness.math_flag_set(charness.flag_sets())
    charness.compile_renamed(cc, cref_c, fs.flags, f"{fs.key}_", work / "cref.o")
    t3 = time.perf_counter()
    casadi_info = {"build_cse_s": t1 - t0, "codegen_s": t2 - t1, "compile_s": t3 - t2,
                   "c_bytes": cref_c.stat().st_size, "ops": {k: _casadi_ops(f) for k, f in cas.items()}}

    # armgen: the function objects runtime.load compiled (same MATH_FLAGS), joined and renamed; compiled
    # here if absent.
    obj = work / "armgen.o"
    units = charness.math_sources(gen_dir)
    entries = sorted(build_dir.glob(f"{robot}-*/"))
    built = [entries[0] / f"{u.stem}.o" for u in units] if entries else []
    if built and all(o.is_file() for o in built):
        subprocess.run([*cc, "-r", "-nostdlib", *map(str, built), "-o", str(obj)], cwd=work, check=True)
        _rename_globals(obj, f"{fs.key}_")
    else:
        charness.compile_renamed(cc, units, fs.flags, f"{fs.key}_", obj)

    w = charness._Writer()  # the harness writer of bench.charness (same loops, same dumps)
    for s in funcs:
        w.armgen("armgen", s, fs.key, f"{fs.key}_{prefix}{s.name}", batch=False)
        w.casadi(s, fs.key, f"{fs.key}_{C_PREFIX}{s.name}")
    max_out = max(s.out_size for s in funcs)
    (work / "harness.c").write_text(charness.harness_source(w, n, max_out))
    binary = work / "harness"
    subprocess.run([*cc, *charness.HARNESS_FLAGS, f"-I{BENCH_DIR / 'c'}", "harness.c", str(obj), "cref.o", "-lm",
                    "-o", str(binary)], cwd=work, check=True)
    hb = charness.Build(binary, w.variants, {})

    pin_binary: Path | None = None
    if pinocchio_cpp.available() is None:
        pin_binary = pinocchio_cpp.ensure_built()
        pm, fid = pinocchio_model(model)
        write_model_text(pm, fid, work / "pinocchio_model.txt")

    sample_ns = sample_ms * 1e6
    per: dict[str, dict[str, list[dict[str, float]]]] = {"armgen": {}, "casadi": {}, "pinocchio_cpp": {}}

    def add(impl: str, name: str, v: dict[str, Any]) -> None:
        per[impl].setdefault(name, []).append({k: v[k] for k in ("median_ns", "q1_ns", "q3_ns", "min_ns")})

    def run_c() -> None:
        for v in _run_harness(hb.binary, work, samples, sample_ns, dumps)["variants"]:
            impl, name, _ = v["name"].split("/")
            add(impl, name, v)

    def run_pin() -> None:
        if pin_binary is None:
            return
        js = pinocchio_cpp.run(pin_binary, work / "pinocchio_model.txt", work, N_INPUTS, samples, sample_ns, DUMP,
                               dumps, list(FUNCS))
        for v in js["variants"]:
            add("pinocchio_cpp", v["name"].split("/", 1)[1], v)

    phase(f"  n = {n}: timing ({blocks} blocks of {samples} samples: armgen + CasADi harness, Pinocchio C++)")
    for b in range(blocks):
        for step in ((run_c, run_pin) if b % 2 == 0 else (run_pin, run_c)):
            step()
    medians = {impl: {name: float(np.median([x["median_ns"] for x in xs])) for name, xs in d.items()}
               for impl, d in per.items()}

    # Agreement on the first DUMP configurations (forward dynamics scaled by cond(M)).
    def dump(path: Path, size: int) -> np.ndarray:
        return np.fromfile(path).reshape(DUMP, size)

    key = fs.key
    mm = dump(dumps / f"armgen__mass_matrix__{key}.bin", n * n).reshape(DUMP, n, n)
    cond = np.array([np.linalg.cond(m) for m in mm])
    agreement: dict[str, dict[str, float]] = {}
    for s in funcs:
        a = dump(dumps / f"armgen__{s.name}__{key}.bin", s.out_size)
        scale = np.maximum(1.0, np.max(np.abs(a), axis=1)) * (cond if s.spec.conditioned else 1.0)
        res = {"casadi": _max_dev(a, dump(dumps / f"casadi__{s.name}__{key}.bin", s.out_size), scale)}
        pin_dump = dumps / f"pinocchio_{s.name}.bin"
        if pin_dump.exists():
            res["pinocchio_cpp"] = _max_dev(a, dump(pin_dump, s.out_size), scale)
        agreement[s.name] = res
    return Timed(medians, per, agreement, casadi_info)


# ---------------------------------------------------------------------------
# The run


def run(args: Any, phase: Callable[[str], None], out_dir: Path = RESULTS_DIR) -> int:
    """The scaling benchmark; writes ``scaling.md``/``.json``/``.png``; 1 when implementations disagree."""
    ns: Sequence[int] = args.scaling_n
    cap, fresh = args.scaling_cap, args.scaling_fresh
    blocks, samples, sample_ms = args.scaling_blocks, args.scaling_samples, args.sample_ms
    sources = _source_hash()
    phase("scaling: choosing the seed (chains with a nonsingular M(q)) ...")
    seed, skipped = choose_seed(sorted(set(NS) | set(ns)))
    phase(f"scaling: seed {seed}" + (f" (skipped {', '.join(map(str, skipped))}: singular M)" if skipped else ""))
    cc = build.compiler()
    rows: list[dict[str, Any]] = []
    started = time.monotonic()
    for n in ns:
        phase(f"scaling: n = {n}")
        model = chain_model(n, seed)
        row: dict[str, Any] = {"n": n, "robot": model.name, "max_cond_m": max_condition(model),
                               "revolute": sum(j.type == "revolute" for j in model.joints),
                               "massive_links": sum(j.link.mass > 0 for j in model.joints), "variants": {}}
        for variant in VARIANTS:
            rec, folder = ensure_derived(n, seed, variant, cap, fresh, sources, phase)
            entry: dict[str, Any] = {"derive": rec}
            if rec["status"] == "ok":
                entry["compile"] = ensure_compiled(folder, fresh, phase, f"n = {n} {variant}")
                manifest = json.loads((folder / "gen" / "manifest.json").read_text())
                entry["ops"] = {f["name"]: f["ops"] for f in manifest["functions"]}
                entry["folder"] = str(folder.relative_to(ROOT))
            row["variants"][variant] = entry
        ok = [v for v in VARIANTS if row["variants"][v]["derive"]["status"] == "ok"]
        if ok:
            full, noc = row["variants"].get("full", {}), row["variants"].get("no_christoffel", {})
            if "ops" in full and "ops" in noc:
                row["no_christoffel_same_code"] = all(full["ops"][k] == noc["ops"][k] for k in noc["ops"])
            src = ok[0]
            folder = ROOT / row["variants"][src]["folder"]
            timed = time_calls(n, seed, folder / "gen", folder / "build", SCALING_DIR / "run" / model.name,
                               blocks, samples, sample_ms, phase)
            row.update({"timed_from": src, "per_call_ns": timed.medians, "ratios": paired_ratios(timed.blocks),
                        "blocks": timed.blocks, "agreement": timed.agreement, "casadi": timed.casadi})
        rows.append(row)
    res = {
        "benchmark": "scaling", "seed": seed, "seed_start": SEED_START, "cond_limit": COND_LIMIT,
        "seeds_skipped": {str(k): {str(n): c for n, c in v.items()} for k, v in skipped.items()},
        "ns": list(ns), "convention": "standard", "cap_s": cap,
        "target_s": TARGET_S, "functions": list(FUNCS), "variants": VARIANTS,
        "christoffel_funcs": list(CHRISTOFFEL_FUNCS),
        "settings": {"blocks": blocks, "samples_per_block": samples, "sample_ms": sample_ms, "cycle": charness.CYCLE,
                     "math_flags": list(build.MATH_FLAGS), "tolerance": TOLERANCE},
        "system": system.describe(cc) if cc else {}, "rows": rows,
        "run_s": time.monotonic() - started,
    }
    res["targets"] = targets(res)
    text = markdown(res)
    print("\n" + text)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "scaling.md").write_text(text)
    (out_dir / "scaling.json").write_text(json.dumps(res, indent=2) + "\n")
    try:
        plot(res, out_dir / "scaling.png")
    except ImportError as exc:
        print(f"no plot ({exc})")
    print(f"wrote {out_dir / 'scaling.md'}, scaling.json, scaling.png")
    bad = [f"n = {r['n']} {name} vs {impl}: {dev:.2e}" for r in rows for name, d in r.get("agreement", {}).items()
           for impl, dev in d.items() if not dev <= TOLERANCE]
    if bad:
        print("bench scaling: implementations DISAGREE: " + "; ".join(bad), file=sys.stderr)
        return 1
    return 0


def paired_ratios(blocks: dict[str, dict[str, list[dict[str, float]]]]) -> dict[str, dict[str, float]]:
    """Per function: median over blocks of armgen's block median ÷ the other's in the same block.

    Pinocchio runs in its own process, right before or after the harness in
    the same block; pairing by block cancels slow phases of the shared
    machine (seen: stretches where every implementation runs ~1.5× slower)
    that a ratio of overall medians would not.
    """
    out: dict[str, dict[str, float]] = {}
    for name, ours in blocks.get("armgen", {}).items():
        out[name] = {}
        for other in ("casadi", "pinocchio_cpp"):
            theirs = blocks.get(other, {}).get(name)
            if theirs and len(theirs) == len(ours):
                out[name][other] = float(np.median([a["median_ns"] / b["median_ns"]
                                                    for a, b in zip(ours, theirs, strict=True)]))
    return out


def derive_compile_s(row: dict[str, Any], variant: str) -> float | None:
    """Derive + cold compile [s] of one variant, None when the derive did not finish."""
    v = row["variants"].get(variant, {})
    if v.get("derive", {}).get("status") != "ok":
        return None
    return float(v["derive"]["derive_s"] + v["compile"]["compile_s"])


def targets(res: dict[str, Any]) -> dict[str, Any]:
    """Issue 7's scaling targets, evaluated on the rows."""
    out: dict[str, Any] = {}
    last = max(res["rows"], key=lambda r: r["n"]) if res["rows"] else None
    if last is not None:
        for variant in VARIANTS:
            total = derive_compile_s(last, variant)
            out[f"derive_compile_{variant}_n{last['n']}"] = {
                "variant": variant, "seconds": total, "met": total is not None and total < res["target_s"]}
    for name in ("inverse_dynamics", "forward_dynamics"):
        per = {}
        for r in res["rows"]:
            ratio = r.get("ratios", {}).get(name, {}).get("pinocchio_cpp")
            per[r["n"]] = None if ratio is None else ratio <= 1.0
        out[f"{name}_le_pinocchio"] = {"per_n": per, "met": bool(per) and all(v is True for v in per.values())}
    return out


# ---------------------------------------------------------------------------
# Tables and plot


def _fmt_s(x: float | None) -> str:
    return "—" if x is None else (f"{x:.2f}" if x < 10 else f"{x:.0f}" if x >= 100 else f"{x:.1f}")


def _fmt_ns(x: float | None) -> str:
    return "—" if x is None else (f"{x:.0f}" if x >= 100 else f"{x:.1f}")


def _kib(b: float | None) -> str:
    return "—" if b is None else f"{b / 1024:.0f}" if b >= 10240 else f"{b / 1024:.1f}"


def _derive_cell(v: dict[str, Any]) -> str:
    d = v.get("derive", {})
    if d.get("status") == "ok":
        return _fmt_s(d["derive_s"])
    if d.get("status") == "over cap":
        return f"over cap ({d['cap_s']:.0f} s)"
    return d.get("status", "—")


def _slope(ns: Sequence[int], ys: Sequence[float | None]) -> float | None:
    """Least-squares slope of log y against log n over the last three points that exist."""
    pts = [(math.log(n), math.log(y)) for n, y in zip(ns, ys, strict=True) if y is not None and y > 0][-3:]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def markdown(res: dict[str, Any]) -> str:
    """The scaling tables (``scaling.md``)."""
    rows = res["rows"]
    sysinfo = res.get("system", {})
    out = ["# Scaling with the number of joints", ""]
    skipped = res.get("seeds_skipped", {})
    why = "; ".join(f"seed {k}: max cond(M) " + ", ".join(f"{c:.0e} (n = {n})" for n, c in v.items()
                                                          if c >= res["cond_limit"]) for k, v in skipped.items())
    out.append(f"`python -m bench --only scaling` — seeded random serial chains "
               f"(`armgen.testing.references.random_model(numpy.random.default_rng({res['seed']}), n, \"standard\")`, "
               f"one seed for every n: the n-joint chain is the first n joints of the longer ones, except for its "
               f"last link's inertia and the base/tool poses). The seed is the first from {res['seed_start']} "
               f"whose chains all have max cond(M(q)) < {res['cond_limit']:.0e} over {COND_SAMPLES} random q "
               f"(a structurally singular chain has no forward dynamics)"
               + (f"; skipped: {why}" if why else "") + f". Machine: {sysinfo.get('cpu', '?')} "
               f"({sysinfo.get('logical_cpus', '?')} logical CPUs, load average at start "
               f"{', '.join(f'{x:.2f}' for x in sysinfo.get('load_average_at_start') or [])}); "
               f"{sysinfo.get('cc_version', '')}; {sysinfo.get('date', '')}. "
               f"Flags `{' '.join(res['settings']['math_flags'])}` for armgen and "
               f"CasADi (and their optimisation part for Pinocchio C++). Derive cap {res['cap_s']:.0f} s per "
               f"(n, variant). Times from one run on a shared 2-core machine; compare ratios within a row.")
    out += ["", "**Variants.** *full*: `derive_model(model)`, every function armgen ships (what `make derive` "
            "produces). *no-Chr*: " + res["variants"]["no_christoffel"] + "; the functions it keeps get the same code "
            "(equal operation counts, checked per n: "
            + ", ".join(f"n = {r['n']}: {'yes' if r.get('no_christoffel_same_code') else 'n/a'}" for r in rows) + ")."]

    out += ["", "## Derivation and build", "",
            "| n | joints R/P | links with mass | max cond(M) | derive [s] | kinematics | dynamics | cse | render | "
            "C [KiB] | compile [s] | derive + compile [s] | no-Chr derive [s] | no-Chr cse | no-Chr C [KiB] | "
            "no-Chr compile [s] | no-Chr derive + compile [s] | CasADi 3 functions: SX + cse, C, compile [s] |",
            "|---:|:---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        full, noc = r["variants"].get("full", {}), r["variants"].get("no_christoffel", {})
        fst, lst = full.get("derive", {}).get("stages_s", {}), noc.get("derive", {}).get("stages_s", {})
        cas = r.get("casadi")
        cas_cell = (f"{_fmt_s(cas['build_cse_s'])}, {_fmt_s(cas['codegen_s'])}, {_fmt_s(cas['compile_s'])}"
                    if cas else "—")
        out.append(
            f"| {r['n']} | {r['revolute']}/{r['n'] - r['revolute']} | {r['massive_links']} | "
            f"{r['max_cond_m']:.0e} | {_derive_cell(full)} | "
            f"{_fmt_s(fst.get('kinematics'))} | {_fmt_s(fst.get('dynamics'))} | {_fmt_s(fst.get('cse'))} | "
            f"{_fmt_s(fst.get('render'))} | {_kib(full.get('derive', {}).get('c_bytes'))} | "
            f"{_fmt_s(full.get('compile', {}).get('compile_s'))} | {_fmt_s(derive_compile_s(r, 'full'))} | "
            f"{_derive_cell(noc)} | {_fmt_s(lst.get('cse'))} | {_kib(noc.get('derive', {}).get('c_bytes'))} | "
            f"{_fmt_s(noc.get('compile', {}).get('compile_s'))} | {_fmt_s(derive_compile_s(r, 'no_christoffel'))} | "
            f"{cas_cell} |")
    out += ["", "*derive*: wall time of the derivation in a worker process (its stages are `derive_model`'s log "
            "lines; *cse* is the lowering of every function: CSE, dead-code removal, operation count). *C*: the "
            "robot's function units `<robot>_<function>.c` (the math). *compile*: `armgen.runtime.load` on a cold "
            "`ARMGEN_CACHE_DIR` (the "
            "math at `MATH_FLAGS`, the Python glue, the IK and sim loops, the link). *CasADi*: building the "
            "reference's three functions (`bench.casadi_ref`, SX graph + `casadi.cse`), `CodeGenerator`, and "
            "compiling that C at `MATH_FLAGS`."]

    measured = sorted(v[k]["measured"] for r in rows for v in r["variants"].values() for k in ("derive", "compile")
                      if k in v and "measured" in v[k])
    cached = sum(bool(v.get(k, {}).get("cached")) for r in rows for v in r["variants"].values()
                 for k in ("derive", "compile"))
    if measured:
        out += ["", f"Derive and compile times measured {measured[0]} – {measured[-1]} (local time; {cached} of "
                "them reused from `bench/.cache/scaling/` in this run)."]
    big = max((r for r in rows if r["variants"].get("full", {}).get("derive", {}).get("status") == "ok"),
              key=lambda r: r["n"], default=None)
    if big is not None:
        d = big["variants"]["full"]["derive"]
        el = sum(d["lower"].get(k, {}).get("lower_s", 0.0) for k in CHRISTOFFEL_FUNCS)
        el_ops = sum(big["variants"]["full"]["ops"].get(k, 0) for k in CHRISTOFFEL_FUNCS)
        noc = big["variants"].get("no_christoffel", {})
        out += ["", f"**Bottleneck (n = {big['n']}, full).** Lowering {' and '.join(CHRISTOFFEL_FUNCS)} takes "
                f"{el:.0f} s of the {d['derive_s']:.0f} s derive ({100 * el / d['derive_s']:.0f} %); they are "
                f"{el_ops:,} of the {sum(big['variants']['full']['ops'].values()):,} generated operations"
                + (f", and without them the function units shrink from {_kib(d['c_bytes'])} to "
                   f"{_kib(noc['derive']['c_bytes'])} KiB and the cold compile from "
                   f"{_fmt_s(big['variants']['full']['compile']['compile_s'])} to "
                   f"{_fmt_s(noc['compile']['compile_s'])} s" if noc.get("compile") else "") + "."]

    lower_names = ("christoffel_symbols", "coriolis_matrix", "mass_matrix", "forward_dynamics", "kinetic_energy")
    out += ["", "## Where the derive time goes (full variant: lowering time per function [s])", "",
            "| n | " + " | ".join(lower_names) + " | all others | cse stage | peak RSS [MiB] |",
            "|---:|" + "---:|" * (len(lower_names) + 3)]
    for r in rows:
        d = r["variants"].get("full", {}).get("derive", {})
        low = d.get("lower", {})
        if d.get("status") != "ok":
            out.append(f"| {r['n']} | " + " | ".join(["—"] * len(lower_names)) + f" | — | {_derive_cell({'derive': d})}"
                       " | — |")
            continue
        others = sum(v["lower_s"] for k, v in low.items() if k not in lower_names)
        out.append(f"| {r['n']} | " + " | ".join(_fmt_s(low.get(k, {}).get("lower_s")) for k in lower_names)
                   + f" | {_fmt_s(others)} | {_fmt_s(d['stages_s'].get('cse'))} | {d.get('max_rss_mib', 0):.0f} |")

    out += ["", "## Generated operations", "",
            "armgen: the manifest's `ops` (+, −, ×, ÷, powers, calls after CSE). CasADi: arithmetic instructions "
            "of the SX Function after `casadi.cse` (constants, inputs, outputs not counted).", "",
            "| n | mass_matrix armgen | CasADi | inverse_dynamics armgen | CasADi | forward_dynamics armgen | CasADi | "
            "christoffel_symbols | coriolis_matrix | all 15 functions (full) |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        src = r.get("timed_from")
        ops = r["variants"].get(src, {}).get("ops", {}) if src else {}
        fops = r["variants"].get("full", {}).get("ops", {})
        cops = r.get("casadi", {}).get("ops", {})

        def cell(d: dict[str, Any], k: str) -> str:
            return f"{d[k]:,}" if k in d else "—"

        total = f"{sum(fops.values()):,}" if fops else "—"
        out.append(f"| {r['n']} | {cell(ops, 'mass_matrix')} | {cell(cops, 'mass_matrix')} | "
                   f"{cell(ops, 'inverse_dynamics')} | {cell(cops, 'inverse_dynamics')} | "
                   f"{cell(ops, 'forward_dynamics')} | {cell(cops, 'forward_dynamics')} | "
                   f"{cell(fops, 'christoffel_symbols')} | {cell(fops, 'coriolis_matrix')} | {total} |")

    s = res["settings"]
    out += ["", "## Per call in C [ns]", "",
            f"Medians over {s['blocks']} blocks; each block runs the C harness (armgen and CasADi interleaved, "
            f"{s['samples_per_block']} samples of ~{s['sample_ms']:g} ms per variant, calls cycling over "
            f"{s['cycle']} seeded configurations) and the Pinocchio C++ binary (same loop), in alternating order. "
            "Times: medians of the block medians. Ratios: medians over blocks of the ratio within a block "
            "(pairs runs done seconds apart, so slow phases of the shared machine cancel); below 1: armgen "
            "faster. *fastest*: by the median times."]
    ns = [r["n"] for r in rows]
    for name in res["functions"]:
        out += ["", f"### {name} (Pinocchio `{PIN_CALL[name]}`)", "",
                "| n | armgen C | CasADi SX C | Pinocchio C++ | armgen/Pinocchio | armgen/CasADi | fastest |",
                "|---:|---:|---:|---:|---:|---:|:---|"]
        for r in rows:
            t = r.get("per_call_ns", {})
            a, c, p = (t.get(k, {}).get(name) for k in ("armgen", "casadi", "pinocchio_cpp"))
            rp, rc = (r.get("ratios", {}).get(name, {}).get(k) for k in ("pinocchio_cpp", "casadi"))
            vals = {k: v for k, v in (("armgen", a), ("CasADi", c), ("Pinocchio", p)) if v is not None}
            best = min(vals, key=lambda k: vals[k]) if vals else "—"
            out.append(f"| {r['n']} | {_fmt_ns(a)} | {_fmt_ns(c)} | {_fmt_ns(p)} | "
                       f"{f'{rp:.2f}' if rp else '—'} | {f'{rc:.2f}' if rc else '—'} | {best} |")
        slopes = {k: _slope(ns, [r.get("per_call_ns", {}).get(impl, {}).get(name) for r in rows])
                  for k, impl in (("armgen", "armgen"), ("CasADi", "casadi"), ("Pinocchio", "pinocchio_cpp"))}
        out += ["", "Growth over the last three n (slope of log t against log n): "
                + ", ".join(f"{k} n^{v:.1f}" for k, v in slopes.items() if v is not None) + "."]

    out += ["", "## Agreement", "",
            f"max over {DUMP} configurations of |armgen − other|∞ / max(1, |armgen|∞) (forward dynamics also ÷ "
            f"cond(M(q))); tolerance {res['settings']['tolerance']:g}.", "",
            "| n | " + " | ".join(f"{f} vs CasADi | vs Pinocchio" for f in res["functions"]) + " |",
            "|---:|" + "---:|---:|" * len(res["functions"])]
    for r in rows:
        ag = r.get("agreement", {})
        cells = []
        for f in res["functions"]:
            d = ag.get(f, {})
            cells += [f"{d['casadi']:.1e}" if "casadi" in d else "—",
                      f"{d['pinocchio_cpp']:.1e}" if "pinocchio_cpp" in d else "—"]
        out.append(f"| {r['n']} | " + " | ".join(cells) + " |")

    tg = res["targets"]
    out += ["", "## Targets (issue 7, item 3)", ""]
    for key, v in tg.items():
        if key.startswith("derive_compile_"):
            variant = v["variant"]
            out.append(f"- derive + compile of the {rows[-1]['n']}-joint chain under {res['target_s']:.0f} s "
                       f"({variant}): {_fmt_s(v['seconds']) + ' s' if v['seconds'] is not None else 'not finished'}"
                       f" — {'met' if v['met'] else 'NOT met'}")
        else:
            name = key.removesuffix("_le_pinocchio")
            losses = [str(n) for n, ok in v["per_n"].items() if ok is False]
            out.append(f"- armgen {name} ≤ Pinocchio C++ for every n: {'met' if v['met'] else 'NOT met'}"
                       + (f" (slower at n = {', '.join(losses)})" if losses else ""))
    out += ["", f"Run took {res['run_s']:.0f} s (derivations cached under `bench/.cache/scaling/` reuse their "
            "recorded times; `--scaling-fresh` measures again)."]
    return "\n".join(out) + "\n"


def plot(res: dict[str, Any], path: Path) -> None:
    """``scaling.png``: derive/compile time, operations, C size and per-call times against n (log-log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = res["rows"]
    ns = [r["n"] for r in rows]
    fig, axes = plt.subplots(2, 3, figsize=(16, 9.5))

    def series(get: Callable[[dict[str, Any]], float | None]) -> tuple[list[int], list[float]]:
        pts = [(r["n"], get(r)) for r in rows]
        kept = [(n, y) for n, y in pts if y is not None and y > 0]  # log axes: zeros (n = 2's ops) left out
        return [n for n, _ in kept], [float(y) for _, y in kept]

    def line(ax: Any, get: Callable[[dict[str, Any]], float | None], **kw: Any) -> None:
        x, y = series(get)
        if x:
            ax.plot(x, y, marker="o", **kw)

    ax = axes[0, 0]
    for variant, style in (("full", "-"), ("no_christoffel", "--")):
        def d(r: dict[str, Any], v: str = variant) -> float | None:
            x = r["variants"].get(v, {}).get("derive", {})
            return x.get("derive_s") if x.get("status") == "ok" else None

        def c(r: dict[str, Any], v: str = variant) -> float | None:
            return r["variants"].get(v, {}).get("compile", {}).get("compile_s")

        line(ax, d, ls=style, color="C0", label=f"derive ({variant})")
        line(ax, c, ls=style, color="C1", label=f"compile ({variant})")
        line(ax, lambda r, v=variant: derive_compile_s(r, v), ls=style, color="C3",
             label=f"derive + compile ({variant})")
        capped = [r["n"] for r in rows if r["variants"].get(variant, {}).get("derive", {}).get("status") == "over cap"]
        if capped:
            ax.scatter(capped, [res["cap_s"]] * len(capped), marker="^", s=80, color="C0",
                       label=f"derive over cap ({variant})")
    ax.axhline(res["target_s"], color="k", lw=0.8, ls=":", label="target 5 min")
    line(ax, lambda r: sum(r["casadi"][k] for k in ("build_cse_s", "codegen_s", "compile_s")) if "casadi" in r
         else None, color="C2", label="CasADi: build + C + compile (3 functions)")
    ax.set_title("derive and compile time [s]")

    ax = axes[0, 1]
    for k, name in enumerate(res["functions"]):
        src_ops = lambda r, f=name: r["variants"].get(r.get("timed_from", ""), {}).get("ops", {}).get(f)  # noqa: E731
        line(ax, src_ops, color=f"C{k}", label=f"{name} armgen")
        line(ax, lambda r, f=name: r.get("casadi", {}).get("ops", {}).get(f), color=f"C{k}", ls="--",
             label=f"{name} CasADi")
    for k, name in enumerate(CHRISTOFFEL_FUNCS):
        line(ax, lambda r, f=name: r["variants"].get("full", {}).get("ops", {}).get(f), color=f"C{k + 4}", ls=":",
             label=f"{name} armgen")
    ax.set_title("generated operations")

    ax = axes[0, 2]
    for variant, style in (("full", "-"), ("no_christoffel", "--")):
        line(ax, lambda r, v=variant: (r["variants"].get(v, {}).get("derive", {}).get("c_bytes") or 0) / 1024 or None,
             ls=style, color="C0", label=f"armgen <robot>_<function>.c ({variant})")
    line(ax, lambda r: r["casadi"]["c_bytes"] / 1024 if "casadi" in r else None, color="C2",
         label="CasADi C (3 functions)")
    ax.set_title("C source size [KiB]")

    for ax, name in zip(axes[1], res["functions"], strict=True):
        for impl, label, color in (("armgen", "armgen C", "C0"), ("casadi", "CasADi SX C", "C2"),
                                   ("pinocchio_cpp", f"Pinocchio C++ {PIN_CALL[name]}", "C3")):
            line(ax, lambda r, i=impl, f=name: r.get("per_call_ns", {}).get(i, {}).get(f), color=color, label=label)
        ax.set_title(f"{name}: per call [ns]")
    for ax in axes.flat:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(ns)
        ax.set_xticklabels([str(n) for n in ns])
        ax.minorticks_off()
        ax.set_xlabel("joints n")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"armgen scaling: random serial chains (seed {res['seed']}), log-log")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Worker entry point: ``python -m bench.scaling derive N VARIANT OUT``."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) == 5 and argv[0] == "derive":
        return worker(int(argv[1]), argv[2], Path(argv[3]), int(argv[4]))
    print("usage: python -m bench.scaling derive N VARIANT OUT SEED   (the benchmark: python -m bench --only scaling)",
          file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())

