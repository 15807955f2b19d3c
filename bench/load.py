"""Cold first load: ``python -m bench --only load``.

What a user waits for the first time they call ``armgen.runtime.load``: the
generated units compiled in parallel (at most one compiler per CPU), linked and
imported, on an empty compile cache. Timed for welding7 (shipped) and for a
seeded random 7-joint revolute chain (``armgen.testing.references.random_model``,
general angles and rotated inertias: the ~1,000-2,000 generated lines per
function of a vendor's 7-DOF arm), each in a fresh Python process with a fresh
``ARMGEN_CACHE_DIR``, ``REPS`` times, interleaved; the median is reported. The
serial compile CPU per unit (the same commands, one at a time) shows where the
time goes. Targets (issue 13, this 2-core machine): welding7 <= 4 s, the
7-joint chain <= 8 s.

Results: ``bench/results/load.md`` and ``.json``.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from armgen.derive.emit import write_tree
from armgen.derive.pipeline import derive_model
from armgen.runtime import build
from armgen.runtime.core import manifest as manifest_mod
from armgen.runtime.core.robot import find_generated
from armgen.testing.references import random_model

from . import CACHE_DIR, report, system

REPS = 5
CHAIN_SEED = 7
TARGETS_S = {"welding7": 4.0, "chain7": 8.0}

# load() in a fresh process, then the first call of christoffel_symbols (which compiles the extension of
# the functions compiled on first call, the O(n³) Euler–Lagrange outputs).
_LOAD = ("import sys, time; t = time.perf_counter(); import armgen.runtime as rt; r = rt.load(sys.argv[1]); "
         "t1 = time.perf_counter(); r.christoffel_symbols([0.0] * r.dof); "
         "print(t1 - t, time.perf_counter() - t1)")


def chain7(phase: Callable[[str], None]) -> Path:
    """The 7-joint chain's generated folder under bench/.cache/load/ (derived when absent or stale)."""
    model = random_model(np.random.default_rng(CHAIN_SEED), 7, name="chain7", prismatic=0.0)
    out = CACHE_DIR / "load" / "chain7"
    phase("load: deriving the 7-joint chain ...")
    write_tree(derive_model(model), out)  # rewrites only what changed; the manifest says what the folder holds
    return out


def cold_load(folder: Path) -> tuple[float, float, float]:
    """(seconds of import + load(), CPU seconds of the process and its compilers, seconds of the first
    christoffel_symbols call) on an empty cache."""
    with tempfile.TemporaryDirectory(prefix="armgen-cold-") as cache:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        out = subprocess.run([sys.executable, "-c", _LOAD, str(folder)], capture_output=True, text=True, check=True,
                             env={**os.environ, build.CACHE_ENV: cache})
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    load_s, first_call_s = map(float, out.stdout.split()[-2:])
    return load_s, cpu, first_call_s


def unit_cpu(folder: Path) -> list[tuple[str, float]]:
    """Compile CPU [s] per unit of both extensions, one compiler at a time, with the build's own commands
    (largest first)."""
    _, manifest = manifest_mod.read(folder)
    rows: list[tuple[str, float]] = []

    def serial(jobs: list[tuple[list[str], str]], cwd: Path) -> None:
        for cmd, what in jobs:
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run(cmd, cwd=cwd, check=True, capture_output=True)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            rows.append((Path(what).name, r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime))

    cc = build.compiler()
    assert cc is not None, "bench load needs a C compiler"
    original, build._run_all = build._run_all, serial  # the build's command lines, timed one by one
    try:
        for module in dict.fromkeys(u["module"] for u in manifest["units"]):
            with tempfile.TemporaryDirectory() as tmp:
                build._compile(folder, manifest, cc, Path(tmp), Path(tmp) / build.OBJECTS, module)
    finally:
        build._run_all = original
    return sorted(rows, key=lambda r: -r[1])


def _function_lines(folder: Path, manifest: dict[str, Any]) -> int:
    """Median line count of the per-function units (<robot>_<function>.c)."""
    prefix = manifest["robot"]
    return int(statistics.median(
        len((folder / f"{prefix}_{f['name']}.c").read_text().splitlines()) for f in manifest["functions"]))


def run(args: Any, phase: Callable[[str], None]) -> int:
    folders = {"welding7": find_generated("welding7"), "chain7": chain7(phase)}
    loads: dict[str, list[tuple[float, float, float]]] = {name: [] for name in folders}
    for rep in range(REPS):
        for name, folder in folders.items():  # interleaved: a burst of load elsewhere hits both
            phase(f"load: {name} cold, {rep + 1}/{REPS} ...")
            loads[name].append(cold_load(folder))
    res: dict[str, Any] = {"benchmark": "load", "reps": REPS, "system": system.describe(build.compiler() or []),
                           "workers": build._workers(), "robots": {}}
    for name, folder in folders.items():
        _, manifest = manifest_mod.read(folder)
        phase(f"load: {name} serial compile per unit ...")
        units = unit_cpu(folder)
        later = {u["source"] for u in manifest["units"] if u["module"] != manifest["python_module"]}
        median = statistics.median(t for t, _, _ in loads[name])
        res["robots"][name] = {
            "load_s": [t for t, _, _ in loads[name]], "cpu_s": [c for _, c, _ in loads[name]],
            "first_call_s": [f for _, _, f in loads[name]],
            "median_load_s": median, "median_cpu_s": statistics.median(c for _, c, _ in loads[name]),
            "median_first_call_s": statistics.median(f for _, _, f in loads[name]),
            "target_s": TARGETS_S[name], "met": median <= TARGETS_S[name],
            "units": len(manifest["units"]), "median_function_lines": _function_lines(folder, manifest),
            "serial_unit_cpu_s": dict(units),
            "serial_main_cpu_s": sum(c for unit, c in units if "on_first_call" not in unit and unit not in later),
            "serial_total_cpu_s": sum(c for _, c in units),
        }
    markdown = render(res)
    print(markdown)
    md, js = report.write_results(args.out, "load", markdown, res)
    phase(f"load: wrote {md} and {js}")
    return 0  # a missed target is reported in the table, not an error


def render(res: dict[str, Any]) -> str:
    lines = ["# Cold first load (`python -m bench --only load`)", "",
             f"Fresh process and empty `ARMGEN_CACHE_DIR` each time, {res['reps']} interleaved runs, "
             f"{res['workers']} compilers at once; machine: {res['system'].get('cpu', '?')}.", "",
             "| robot | units | median lines per function unit | import + load() median [s] | runs [s] "
             "| CPU median [s] | serial compile CPU, main / all [s] | first christoffel_symbols call [s] "
             "| target [s] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in res["robots"].items():
        runs = " ".join(f"{t:.2f}" for t in r["load_s"])
        lines.append(f"| {name} | {r['units']} | {r['median_function_lines']} | **{r['median_load_s']:.2f}** | {runs} "
                     f"| {r['median_cpu_s']:.1f} | {r['serial_main_cpu_s']:.1f} / {r['serial_total_cpu_s']:.1f} "
                     f"| {r['median_first_call_s']:.2f} | {r['target_s']:.0f} ({'met' if r['met'] else 'not met'}) |")
    lines += ["", "CPU: the load() process and its compilers (the first-call build included). christoffel_symbols "
              "and coriolis_matrix (O(n³) outputs) are compiled into a second extension on the first call of "
              "either, not by load()."]
    for name, r in res["robots"].items():
        top = list(r["serial_unit_cpu_s"].items())[:6]
        lines += ["", f"{name}, largest units (serial compile CPU): "
                  + ", ".join(f"{unit} {cpu:.2f} s" for unit, cpu in top)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    t0 = time.monotonic()
    raise SystemExit(run(type("A", (), {"out": Path(__file__).parent / "results"})(),
                         lambda m: print(f"[{time.monotonic() - t0:5.0f} s] {m}", flush=True)))
