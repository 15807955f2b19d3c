"""The C harness: armgen's generated C and the CasADi reference, timed with no Python.

Each implementation's source (armgen's function units ``<robot>_<function>.c``,
joined by ``cc -r``; the CasADi-generated ``cref.c``) is compiled once per flag set, its global symbols renamed with a
per-flag-set prefix (``objcopy --redefine-syms``), and everything is linked
into one harness binary (``bench/c/harness.c.in``) so all variants are timed
interleaved in one process. The harness loop itself is compiled with
``HARNESS_FLAGS``; only the timed functions change flags. Nothing is linked
with ``-ffast-math`` (it would set flush-to-zero for the whole process).
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from armgen.runtime import build

from . import BENCH_DIR
from .casadi_ref import C_PREFIX
from .functions import Selected

HARNESS_FLAGS = ("-O2", "-std=c99", "-D_POSIX_C_SOURCE=199309L")
# Parts of MATH_FLAGS that are not about optimisation; every flag set gets them.
COMMON_FLAGS = tuple(f for f in build.MATH_FLAGS if f in ("-fPIC", "-std=c99"))
CYCLE = 256
# Configurations per batch call in the throughput rows (at most the run's N): inputs and outputs
# stay in the core's L2 (welding7's jacobian: 336 KB), the conditions of the single-call rows
# (256 configurations cycled); at 10,000 the jacobian's and mass matrix's 3-4 MB of outputs
# go to L3, and at 100,000 (the batch rows) to memory.
THROUGHPUT_N = 1_000


@dataclass(frozen=True)
class FlagSet:
    """One compiler configuration of the flags table. ``label`` is what the table shows."""

    key: str
    label: str
    flags: tuple[str, ...]
    is_math_flags: bool


def flag_sets() -> list[FlagSet]:
    """The flag sets of the flags table; the one equal to ``MATH_FLAGS`` is marked (added if missing)."""
    labels = [
        "-O2",
        "-O3",
        "-O3 -march=native",
        "-O3 -march=native -fno-math-errno",
        "-O3 -march=native -ffp-contract=fast",
        "-O3 -march=native -fno-math-errno -ffp-contract=fast",
        "-O3 -march=native -ffast-math",
        "-O2 -march=native -ffast-math",
    ]
    math = set(build.MATH_FLAGS)
    sets = []
    for k, label in enumerate(labels):
        flags = (*label.split(), *COMMON_FLAGS)
        sets.append(FlagSet(f"f{k}", label, flags, set(flags) == math))
    if not any(s.is_math_flags for s in sets):
        label = " ".join(f for f in build.MATH_FLAGS if f not in COMMON_FLAGS)
        sets.append(FlagSet(f"f{len(sets)}", label, tuple(build.MATH_FLAGS), True))
    return sets


def math_flag_set(sets: Sequence[FlagSet]) -> FlagSet:
    return next(s for s in sets if s.is_math_flags)


class HarnessError(RuntimeError):
    """Compiling or running the C harness failed."""


def _run(cmd: list[str], cwd: Path) -> str:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise HarnessError(f"command failed (exit {proc.returncode}): {shlex.join(cmd)}\n{proc.stdout}{proc.stderr}")
    return proc.stdout


def _defined_globals(obj: Path, cwd: Path) -> list[str]:
    out = _run(["nm", "--defined-only", "-g", "-P", str(obj)], cwd)
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def _undefined(obj: Path, cwd: Path) -> list[str]:
    out = _run(["nm", "-u", "-P", str(obj)], cwd)
    return sorted({line.split()[0] for line in out.splitlines() if line.strip()})


def math_sources(gen_dir: Path) -> list[Path]:
    """The generated functions' C units (``<robot>_<function>.c``: the manifest's math units), as runtime.load
    compiles them (each on its own, no cross-function inlining: no generated function calls another)."""
    manifest = json.loads((gen_dir / "manifest.json").read_text())
    return [gen_dir / u["source"] for u in manifest["units"] if u["flags"] == "math"]


def compile_renamed(cc: list[str], sources: Path | Sequence[Path], flags: Sequence[str], prefix: str,
                    obj: Path) -> list[str]:
    """Compile ``sources`` with ``flags`` (each its own translation unit, several at once) into ``obj`` and prefix
    its global symbols; returns the libm calls. Several units are joined by a relocatable link (``cc -r``)."""
    cwd = obj.parent
    sources = [sources] if isinstance(sources, Path) else list(sources)
    parts = [obj] if len(sources) == 1 else [cwd / f"{obj.stem}.{k}.o" for k in range(len(sources))]
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        list(pool.map(lambda job: _run([*cc, *flags, f"-I{job[0].parent}", "-c", str(job[0]), "-o", str(job[1])],
                                       cwd), zip(sources, parts, strict=True)))
    if len(parts) > 1:
        _run([*cc, "-r", "-nostdlib", *map(str, parts), "-o", str(obj)], cwd)
    syms = _defined_globals(obj, cwd)
    mapping = cwd / f"{obj.stem}.syms"
    mapping.write_text("".join(f"{s} {prefix}{s}\n" for s in syms))
    _run(["objcopy", f"--redefine-syms={mapping}", str(obj)], cwd)
    return _undefined(obj, cwd)


@dataclass
class Variant:
    """One timed thing in the harness (its name is ``impl/function/flagkey``)."""

    name: str
    impl: str  # armgen, casadi, inline_trig (+ _batch, _loop, _loopin), libm_sincos(_loopin)
    function: str
    flags: str
    out_size: int = 0  # doubles per output; > 0 when the harness dumps its outputs


def _args(sel: Selected, k: str) -> str:
    return ", ".join(f"in_{role} + {k} * DOF" for role in sel.spec.inputs)


# The "inline trig" experiment: armgen's C at MATH_FLAGS with bench/c/fast_trig.h force-included.
EXPERIMENT_KEY = "xt"


class _Writer:
    """Accumulates the generated parts of the harness."""

    def __init__(self) -> None:
        self.decls: list[str] = []
        self.runners: list[str] = []
        self.register: list[str] = []
        self.variants: list[Variant] = []

    def add(self, v: Variant, body: str, evals: str, dump_body: str | None = None) -> None:
        ident = v.name.replace("/", "__")
        self.runners.append(
            f"static double run_{ident}(long reps, void *ctx)\n{{\n    (void)ctx;\n    double acc = 0.0;\n"
            f"    double t0 = bench_now_ns();\n{body}    double t1 = bench_now_ns();\n    sink += acc;\n"
            f"    return t1 - t0;\n}}\n")
        if dump_body is not None:
            self.runners.append(f"static void dump_{ident}(long count, double *dst)\n{{\n"
                                f"    for (long k = 0; k < count; ++k) {{\n{dump_body}    }}\n}}\n")
            self.register.append(
                "    {\n        double *d = (double *)malloc(sizeof(double) * (size_t)(dump > 0 ? dump : 1)"
                " * MAX_OUT);\n"
                f"        dump_{ident}(dump, d);\n"
                f'        snprintf(path, sizeof path, "%s/{ident}.bin", out_dir);\n'
                f"        bench_write_doubles(path, d, (size_t)dump * {v.out_size});\n"
                f"        free(d);\n    }}\n")
        self.register.append(f'    v[nv++] = (bench_variant){{"{v.name}", run_{ident}, NULL, {evals}, 0, NULL}};\n')
        self.variants.append(v)

    def armgen(self, impl: str, sel: Selected, key: str, sym: str, batch: bool) -> None:
        """Single calls (dumped) of ``sym``; with ``batch``, also the batch and the loops over N inputs."""
        params = ", ".join(["const double *"] * len(sel.spec.inputs))
        self.decls.append(f"void {sym}({params}, double *);")
        self.decls.append(f"void {sym}_batch(size_t, {params}, double *);")
        size = sel.out_size
        self.add(Variant(f"{impl}/{sel.name}/{key}", impl, sel.name, key, size),
                 "    for (long r = 0; r < reps; ++r) {\n        size_t k = (size_t)(r & (CYCLE - 1));\n"
                 f"        {sym}({_args(sel, 'k')}, out_buf);\n        acc += out_buf[0];\n    }}\n",
                 "1.0", f"        {sym}({_args(sel, 'k')}, dst + k * {size});\n")
        if not batch:
            return
        batch_args = ", ".join(f"in_{role}" for role in sel.spec.inputs)
        self.add(Variant(f"{impl}_batch/{sel.name}/{key}", f"{impl}_batch", sel.name, key),
                 f"    for (long r = 0; r < reps; ++r) {{\n        {sym}_batch(n_batch, {batch_args}, big_out);\n"
                 f"        acc += big_out[(size_t)r % n_batch];\n    }}\n",
                 "(double)n_batch")
        self.add(Variant(f"{impl}_loop/{sel.name}/{key}", f"{impl}_loop", sel.name, key),
                 "    for (long r = 0; r < reps; ++r) {\n        for (size_t k = 0; k < n_batch; ++k) {\n"
                 f"            {sym}({_args(sel, 'k')}, big_out + k * {size});\n        }}\n"
                 "        acc += big_out[(size_t)r % n_batch];\n    }\n",
                 "(double)n_batch")
        if impl == "armgen":
            # Throughput at N = THROUGHPUT_N (outputs stay in L2; at 100,000 configurations
            # mass_matrix and jacobian outputs stream to memory and the store bandwidth bounds them).
            self.add(Variant(f"{impl}_batchtp/{sel.name}/{key}", f"{impl}_batchtp", sel.name, key),
                     f"    for (long r = 0; r < reps; ++r) {{\n        {sym}_batch(n_tp, {batch_args}, big_out);\n"
                     f"        acc += big_out[(size_t)r % n_tp];\n    }}\n",
                     "(double)n_tp")
            self.add(Variant(f"{impl}_looptp/{sel.name}/{key}", f"{impl}_looptp", sel.name, key),
                     "    for (long r = 0; r < reps; ++r) {\n        for (size_t k = 0; k < n_tp; ++k) {\n"
                     f"            {sym}({_args(sel, 'k')}, big_out + k * {size});\n        }}\n"
                     "        acc += big_out[(size_t)r % n_tp];\n    }\n",
                     "(double)n_tp")
        self.add(Variant(f"{impl}_loopin/{sel.name}/{key}", f"{impl}_loopin", sel.name, key),
                 "    for (long r = 0; r < reps; ++r) {\n        for (size_t k = 0; k < n_batch; ++k) {\n"
                 f"            {sym}({_args(sel, 'k')}, out_buf);\n            acc += out_buf[0];\n        }}\n"
                 "    }\n",
                 "(double)n_batch")

    def armgen_only(self, other: Any, key: str, sym: str) -> None:
        """Single calls of a function with no reference (``bench.functions.Other``): cycled like the others."""
        params = ", ".join(["const double *"] * len(other.inputs) + ["double *"] * len(other.out_sizes))
        self.decls.append(f"void {sym}({params});")
        args = [f"in_{role} + k * DOF" for role in other.inputs]
        offset = 0
        for size in other.out_sizes:
            args.append(f"out_buf + {offset}")
            offset += size
        self.add(Variant(f"armgen_only/{other.name}/{key}", "armgen_only", other.name, key, other.out_size),
                 "    for (long r = 0; r < reps; ++r) {\n        size_t k = (size_t)(r & (CYCLE - 1));\n"
                 f"        {sym}({', '.join(args)});\n        acc += out_buf[0];\n    }}\n",
                 "1.0")

    def casadi(self, sel: Selected, key: str, csym: str) -> None:
        self.decls.append(f"int {csym}(const double **, double **, casadi_int *, double *, int);")
        self.decls.append(f"int {csym}_work(casadi_int *, casadi_int *, casadi_int *, casadi_int *);")
        set_args = "".join(f"        cas_arg[{i}] = in_{role} + k * DOF;\n" for i, role in enumerate(sel.spec.inputs))
        size = sel.out_size
        self.register.append(f'    cas_check("{csym}", {csym}_work);\n')
        self.add(Variant(f"casadi/{sel.name}/{key}", "casadi", sel.name, key, size),
                 "    for (long r = 0; r < reps; ++r) {\n        size_t k = (size_t)(r & (CYCLE - 1));\n"
                 f"{set_args}        cas_res[0] = out_buf;\n        {csym}(cas_arg, cas_res, cas_iw, cas_w, 0);\n"
                 "        acc += out_buf[0];\n    }\n",
                 "1.0",
                 f"{set_args}        cas_res[0] = dst + k * {size};\n"
                 f"        {csym}(cas_arg, cas_res, cas_iw, cas_w, 0);\n")


def generate(funcs: Sequence[Selected], robot: str, c_prefix: str, dof: int, sets: Sequence[FlagSet],
             others: Sequence[Any] = ()) -> tuple[str, list[Variant]]:
    """C source of the harness and the list of its variants (``others``: armgen alone, MATH_FLAGS)."""
    w = _Writer()
    math_key = math_flag_set(sets).key
    max_out = max([s.out_size for s in funcs] + [o.out_size for o in others])
    for o in others:
        w.armgen_only(o, math_key, f"{math_key}_{c_prefix}{o.name}")
    for fs in sets:
        for sel in funcs:
            w.armgen("armgen", sel, fs.key, f"{fs.key}_{c_prefix}{sel.name}", batch=fs.key == math_key)
            w.casadi(sel, fs.key, f"{fs.key}_{C_PREFIX}{sel.name}")
    for sel in funcs:
        w.armgen("inline_trig", sel, EXPERIMENT_KEY, f"{EXPERIMENT_KEY}_{c_prefix}{sel.name}", batch=True)
    # The libm floor: only the sin/cos every kinematics function needs (one pair per joint),
    # cycling over CYCLE configurations and over all N.
    w.decls.append(f"void {math_key}_bench_sincos_floor(const double *, double *);")
    w.add(Variant(f"libm_sincos/all/{math_key}", "libm_sincos", "all", math_key),
          "    for (long r = 0; r < reps; ++r) {\n        size_t k = (size_t)(r & (CYCLE - 1));\n"
          f"        {math_key}_bench_sincos_floor(in_q + k * DOF, out_buf);\n        acc += out_buf[0];\n    }}\n",
          "1.0")
    w.add(Variant(f"libm_sincos_loopin/all/{math_key}", "libm_sincos_loopin", "all", math_key),
          "    for (long r = 0; r < reps; ++r) {\n        for (size_t k = 0; k < n_batch; ++k) {\n"
          f"            {math_key}_bench_sincos_floor(in_q + k * DOF, out_buf);\n            acc += out_buf[0];\n"
          "        }\n    }\n",
          "(double)n_batch")
    return harness_source(w, dof, max_out), w.variants


def harness_source(w: _Writer, dof: int, max_out: int) -> str:
    """``bench/c/harness.c.in`` filled with a writer's variants (also used by bench.scaling)."""
    template = (BENCH_DIR / "c" / "harness.c.in").read_text()
    return (template.replace("@DOF@", str(dof)).replace("@THROUGHPUT_N@", str(THROUGHPUT_N))
            .replace("@MAX_OUT@", str(max(max_out, 2 * dof)))
            .replace("@DECLS@", "\n".join(w.decls)).replace("@RUNNERS@", "\n".join(w.runners))
            .replace("@REGISTER@", "".join(w.register)).replace("@NVARIANTS@", str(len(w.variants))))


SINCOS_FLOOR = """/* bench: n sin/cos pairs and nothing else: the libm part of every kinematics function. */
#include <math.h>
void bench_sincos_floor(const double *q, double *out)
{
    for (int i = 0; i < @DOF@; ++i) {
        out[i] = sin(q[i]);
        out[@DOF@ + i] = cos(q[i]);
    }
}
"""


@dataclass
class Build:
    """A compiled harness: the binary, its variants, the libm calls of each object."""

    binary: Path
    variants: list[Variant]
    libm_calls: dict[str, dict[str, list[str]]]  # flag key -> impl -> undefined symbols


def build_harness(work: Path, gen_dir: Path, robot: str, c_prefix: str, dof: int, cref_c: Path,
                  funcs: Sequence[Selected], sets: Sequence[FlagSet], cc: list[str],
                  others: Sequence[Any] = ()) -> Build:
    """Compile every (implementation, flag set) and link the harness in ``work``."""
    work.mkdir(parents=True, exist_ok=True)
    units = math_sources(gen_dir)
    floor = work / "sincos_floor.c"
    floor.write_text(SINCOS_FLOOR.replace("@DOF@", str(dof)))
    objects, libm = [], {}
    for fs in sets:
        libm[fs.key] = {
            "armgen": compile_renamed(cc, units, fs.flags, f"{fs.key}_", work / f"armgen_{fs.key}.o"),
            "casadi": compile_renamed(cc, cref_c, fs.flags, f"{fs.key}_", work / f"cref_{fs.key}.o"),
        }
        objects += [work / f"armgen_{fs.key}.o", work / f"cref_{fs.key}.o"]
    mf = math_flag_set(sets)
    compile_renamed(cc, floor, mf.flags, f"{mf.key}_", work / "sincos_floor.o")
    trig = ("-include", str(BENCH_DIR / "c" / "fast_trig.h"))
    libm[EXPERIMENT_KEY] = {"armgen": compile_renamed(cc, units, (*mf.flags, *trig), f"{EXPERIMENT_KEY}_",
                                                      work / f"armgen_{EXPERIMENT_KEY}.o")}
    objects += [work / "sincos_floor.o", work / f"armgen_{EXPERIMENT_KEY}.o"]
    source, variants = generate(funcs, robot, c_prefix, dof, sets, others)
    (work / "harness.c").write_text(source)
    binary = work / "harness"
    _run([*cc, *HARNESS_FLAGS, f"-I{BENCH_DIR / 'c'}", "harness.c", *map(str, objects), "-lm", "-o", str(binary)],
         work)
    return Build(binary, variants, libm)


def run_harness(b: Build, input_dir: Path, n_batch: int, samples: int, sample_ns: float, dump: int,
                out_dir: Path) -> dict:
    """Run the harness; its JSON (timings per variant)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    out = _run([str(b.binary), str(input_dir), str(n_batch), str(samples), str(sample_ns), str(dump), str(out_dir)],
               b.binary.parent)
    return json.loads(out)
