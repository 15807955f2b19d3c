"""``python -m bench --only regressor``: the dynamic regressor, armgen's C against Pinocchio's C++, one call.

armgen's ``<robot>_regressor`` (compiled from ``generated/<robot>/<robot>_regressor.c`` with armgen's math
flags) and Pinocchio's ``computeJointTorqueRegressor`` (C++ headers, the same flags) are linked into one
binary (``bench/cpp/regressor_bench.cpp``) and timed in one interleaved measurement, medians over samples.
Both are checked first on the same inputs: armgen's Y π against Pinocchio's Y π_Pinocchio (+ armature q̈
+ friction), and the C++ regressor against Pinocchio's Python one. Writes ``bench/results/regressor.md`` and
``.json``. The binary is cached under ``bench/.cache`` (Pinocchio's headers take a minute or two to compile).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shlex
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from armgen.derive.model import load_model
from armgen.runtime import build, load

from . import BENCH_DIR, CACHE_DIR, RESULTS_DIR, ROOT, pinocchio_cpp
from .pinocchio_ref import friction_of, pinocchio_model, write_model_text

CYCLE = 256  # configurations the calls cycle over (as the other harnesses)
DUMP = 64    # configurations whose outputs are checked


def _cc() -> list[str]:
    return shlex.split(os.environ.get("CC", "") or "cc")


def ensure_binary(gen_dir: Path, robot: str) -> Path:
    """The cached harness for ``gen_dir``'s regressor, built first when needed (prints that it does)."""
    source = gen_dir / f"{robot}_regressor.c"
    headers = sorted(gen_dir.glob("*.h"))
    cpp = [BENCH_DIR / "cpp" / "regressor_bench.cpp", BENCH_DIR / "cpp" / "pin_model.hpp",
           BENCH_DIR / "c" / "bench_timing.h"]
    parts = {"files": [hashlib.sha256(p.read_bytes()).hexdigest() for p in [source, *headers, *cpp]],
             "cc": _cc(), "cxx": pinocchio_cpp.cxx(), "flags": [*build.MATH_FLAGS, *pinocchio_cpp.cxx_flags()],
             "pin": pinocchio_cpp._version("pin"), "cpu": build._cpu_signature()}
    key = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]
    target = CACHE_DIR / f"regressor_bench-{robot}-{key}"
    if target.exists():
        return target
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    print(f"building the regressor harness (Pinocchio C++ headers: a minute or two), cached as {target}", flush=True)
    start = time.monotonic()
    with tempfile.TemporaryDirectory(dir=CACHE_DIR) as tmp:
        obj = Path(tmp) / "regressor.o"
        c_cmd = [*_cc(), *build.MATH_FLAGS, f"-I{gen_dir}", "-c", str(source), "-o", str(obj)]
        out = Path(tmp) / "regressor_bench"
        cxx_cmd = [*pinocchio_cpp.cxx(), *pinocchio_cpp.cxx_flags(), f"-DARMGEN_REGRESSOR={robot}_regressor",
                   *(f"-I{d}" for d in pinocchio_cpp.include_dirs()), f"-I{BENCH_DIR / 'c'}",
                   f"-I{BENCH_DIR / 'cpp'}", str(cpp[0]), str(obj), "-o", str(out)]
        for cmd in (c_cmd, cxx_cmd):
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                raise RuntimeError(f"regressor harness build failed: {shlex.join(cmd)}\n{proc.stderr[-4000:]}")
        os.replace(out, target)
    print(f"  built in {time.monotonic() - start:.0f} s", flush=True)
    return target


def run(robot_name: str = "welding7", samples: int = 61, sample_ms: float = 2.0, quick: bool = False,
        out: Path = RESULTS_DIR) -> dict[str, Any]:
    """Check, time and write ``<out>/regressor.md``/``.json`` (default bench/results); returns the JSON."""
    import pinocchio as pin

    if quick:
        samples, sample_ms = 11, 0.5
    robot = load(robot_name)
    gen_dir = robot.path
    model = load_model(ROOT / "robots" / f"{robot_name}.toml")
    pm, fid = pinocchio_model(model)
    n = robot.dof
    p = len(robot.dynamic_parameters)
    rng = np.random.default_rng(17)
    q = rng.uniform(-np.pi, np.pi, (CYCLE, n))
    qd, qdd = rng.uniform(-2, 2, (CYCLE, n)), rng.uniform(-3, 3, (CYCLE, n))
    binary = ensure_binary(gen_dir, robot_name)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name, a in (("q", q), ("qd", qd), ("qdd", qdd)):
            np.ascontiguousarray(a).tofile(work / f"inputs_{name}.bin")
        write_model_text(pm, fid, work / "model.txt")
        cmd = [str(binary), str(work / "model.txt"), str(work), str(CYCLE), str(samples), str(sample_ms * 1e6),
               str(DUMP), str(work), str(p)]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"{shlex.join(cmd)} failed (exit {proc.returncode}):\n{proc.stderr}")
        timing = json.loads(proc.stdout)
        y_armgen = np.fromfile(work / "armgen_regressor.bin").reshape(DUMP, n, p)
        y_pin = np.fromfile(work / "pinocchio_regressor.bin").reshape(DUMP, n, 10 * n)
    # Agreement: the C++ regressor is Pinocchio's (Python binding, same model); armgen's Y pi is Pinocchio's
    # Y pi_pinocchio plus the drive terms, and inverse_dynamics.
    data = pm.createData()
    pi_pin = np.concatenate([pm.inertias[j].toDynamicParameters() for j in range(1, n + 1)])
    friction = friction_of(pm)
    worst_pin, worst_tau, worst_id = 0.0, 0.0, 0.0
    for k in range(DUMP):
        ref = pin.computeJointTorqueRegressor(pm, data, q[k], qd[k], qdd[k])
        worst_pin = max(worst_pin, float(np.max(np.abs(y_pin[k] - ref))))
        tau = y_pin[k] @ pi_pin + np.asarray(pm.armature) * qdd[k]
        if friction is not None:
            tau = tau + friction.viscous * qd[k] + np.where(qd[k] > 0, friction.positive, 0.0) \
                - np.where(qd[k] < 0, friction.negative, 0.0)
        worst_tau = max(worst_tau, float(np.max(np.abs(y_armgen[k] @ robot.dynamic_parameters - tau))))
        worst_id = max(worst_id, float(np.max(np.abs(y_armgen[k] @ robot.dynamic_parameters
                                                     - robot.inverse_dynamics(q[k], qd[k], qdd[k])))))
    scale = max(1.0, float(np.max(np.abs(y_armgen @ robot.dynamic_parameters))))
    if max(worst_pin, worst_tau, worst_id) > 1e-9 * scale:
        raise RuntimeError(f"regressor bench: implementations disagree (C++ vs Python Pinocchio {worst_pin:.3g}, "
                           f"armgen Y pi vs Pinocchio {worst_tau:.3g}, vs inverse_dynamics {worst_id:.3g})")
    by_name = {v["name"]: v for v in timing["variants"]}
    ours = by_name["armgen_c/regressor"]["median_ns"]
    theirs = by_name["pinocchio_cpp/computeJointTorqueRegressor"]["median_ns"]
    result = {
        "robot": robot_name, "dof": n, "parameters": p, "samples": timing["samples"], "sample_ms": sample_ms,
        "machine": {"cpu": platform.processor() or platform.machine(), "python": platform.python_version(),
                    "pin": pinocchio_cpp._version("pin")},
        "ops": robot.manifest["functions"][[f["name"] for f in robot.manifest["functions"]].index("regressor")]["ops"],
        "variants": timing["variants"], "ratio": theirs / ours,
        "agreement": {"cpp_vs_python_pinocchio": worst_pin, "armgen_Ypi_vs_pinocchio": worst_tau,
                      "armgen_Ypi_vs_inverse_dynamics": worst_id, "torque_scale": scale},
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "regressor.json").write_text(json.dumps(result, indent=1) + "\n")
    lines = [
        f"# Dynamic regressor: {robot_name} ({n} joints, Y is {n} x {p})", "",
        "One call, no Python: armgen's generated C `regressor` (10 inertial parameters per link in the link frame, "
        "then armature, viscous and Coulomb per joint) and Pinocchio's C++ `computeJointTorqueRegressor` (10 per "
        "joint, joint frames), linked into one binary (`bench/cpp/regressor_bench.cpp`), same flags "
        f"(`{' '.join(build.MATH_FLAGS)}`), interleaved samples, medians. `python -m bench --only regressor`.", "",
        "| implementation | median [ns] | q1 | q3 | min |", "|---|---|---|---|---|"]
    for v in timing["variants"]:
        lines.append(f"| {v['name']} | {v['median_ns']:.1f} | {v['q1_ns']:.1f} | {v['q3_ns']:.1f} | "
                     f"{v['min_ns']:.1f} |")
    min_ratio = (by_name["pinocchio_cpp/computeJointTorqueRegressor"]["min_ns"]
                 / by_name["armgen_c/regressor"]["min_ns"])
    lines += ["", f"Pinocchio takes **{theirs / ours:.2f}x** armgen's time on this run (medians; minima "
              f"{min_ratio:.2f}x); armgen's regressor is {result['ops']} operations after CSE. On a shared "
              f"machine the samples spread (q1 to q3: other jobs); the minima are the uncontended costs.", "",
              f"Agreement on {DUMP} seeded states: armgen Y π vs Pinocchio Y π (+ drives) {worst_tau:.2g}, vs "
              f"armgen's inverse_dynamics {worst_id:.2g}, Pinocchio C++ vs its Python binding {worst_pin:.2g} "
              f"(torque scale {scale:.3g} N·m).", "",
              f"Machine: {result['machine']['cpu']}, Pinocchio {result['machine']['pin']}, {timing['samples']} "
              f"samples of ~{sample_ms:g} ms.", ""]
    (out / "regressor.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return result
