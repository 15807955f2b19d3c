"""Pinocchio C++ timings: build ``bench/cpp/pinocchio_bench.cpp`` once, cache it, run it.

Pinocchio is header-only here (the ``pin`` wheel ships the headers under
``cmeel.prefix/include``, ``cmeel-eigen`` adds Eigen). One translation unit
takes about 3-4 minutes on 2 cores, so the binary is cached under
``bench/.cache`` keyed by the source, the compiler, the flags and the
Pinocchio/Eigen versions; later runs reuse it.

The optimisation flags are those of armgen's math (``MATH_FLAGS`` minus the C
dialect), so every timed C/C++ function is compiled alike.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import subprocess
import sysconfig
import tempfile
import time
from importlib import metadata
from pathlib import Path

from armgen.runtime import build

from . import BENCH_DIR, CACHE_DIR

PIN_DEFINES = ("-DNDEBUG", "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
               "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12")


def cxx_flags() -> list[str]:
    """``-std=c++17``, ``MATH_FLAGS`` without ``-std=c99``/``-fPIC``, Pinocchio's defines."""
    opt = [f for f in build.MATH_FLAGS if f not in ("-std=c99", "-fPIC")]
    return ["-std=c++17", *opt, *PIN_DEFINES]


def include_dirs() -> list[Path]:
    """``cmeel.prefix/include`` and its ``eigen3`` folder, from site-packages."""
    prefix = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "include"
    return [prefix, prefix / "eigen3"]


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "missing"


def cxx() -> list[str]:
    return shlex.split(os.environ.get("CXX", "") or "c++")


def cache_path() -> Path:
    """Where the binary for the current source, compiler and versions lives."""
    sources = [BENCH_DIR / "cpp" / "pinocchio_bench.cpp", BENCH_DIR / "cpp" / "pin_model.hpp",
               BENCH_DIR / "c" / "bench_timing.h"]
    cc = cxx()
    try:
        version = subprocess.run([*cc, "--version"], capture_output=True, text=True, check=False).stdout
    except OSError:
        version = "unavailable"
    parts = {
        "sources": [hashlib.sha256(p.read_bytes()).hexdigest() for p in sources],
        "cxx": cc, "cxx_version": version, "flags": cxx_flags(),
        "pin": _version("pin"), "eigen": _version("cmeel-eigen"),
        "cpu": build._cpu_signature(),
    }
    key = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]
    return CACHE_DIR / f"pinocchio_bench-{key}"


def available() -> str | None:
    """None when the C++ build can work, else why not."""
    inc = include_dirs()
    if not (inc[0] / "pinocchio").is_dir():
        return f"Pinocchio headers not found under {inc[0]}"
    if not (inc[1] / "Eigen").is_dir():
        return "Eigen headers not found: `.venv/bin/pip install cmeel-eigen` (the `bench` extra)"
    return None


def ensure_built(log: bool = True) -> Path:
    """The cached binary, compiling it first if needed (minutes; prints that it does)."""
    target = cache_path()
    if target.exists():
        return target
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    cmd = [*cxx(), *cxx_flags(), *(f"-I{d}" for d in include_dirs()), f"-I{BENCH_DIR / 'c'}",
           str(BENCH_DIR / "cpp" / "pinocchio_bench.cpp")]
    if log:
        print(f"building the Pinocchio C++ harness (once; about 3-4 minutes on 2 cores), cached as {target}",
              flush=True)
    fd, tmp = tempfile.mkstemp(prefix=".pinocchio_bench.", dir=CACHE_DIR)
    os.close(fd)
    start = time.monotonic()
    proc = subprocess.run([*cmd, "-o", tmp], capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        Path(tmp).unlink(missing_ok=True)
        raise RuntimeError(f"Pinocchio C++ build failed: {shlex.join(cmd)}\n{proc.stderr[-4000:]}")
    os.chmod(tmp, 0o755)
    os.replace(tmp, target)
    if log:
        print(f"  built in {time.monotonic() - start:.0f} s", flush=True)
    return target


def run(binary: Path, model_file: Path, input_dir: Path, n: int, samples: int, sample_ns: float, dump: int,
        out_dir: Path, names: list[str]) -> dict:
    """Run the binary on the named functions; its JSON."""
    cmd = [str(binary), str(model_file), str(input_dir), str(n), str(samples), str(sample_ns), str(dump),
           str(out_dir), *names]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{shlex.join(cmd)} failed (exit {proc.returncode}):\n{proc.stderr}")
    return json.loads(proc.stdout)
