"""What the numbers were measured on: CPU, compiler, library versions, flags."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from armgen.runtime import build

from . import ROOT


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _cpu_features() -> list[str]:
    wanted = ("avx", "avx2", "fma", "avx512f", "avx512dq", "avx512vl")
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                have = set(line.split(":", 1)[1].split())
                return [f for f in wanted if f in have]
    except OSError:
        pass
    return []


def _first_line(cmd: list[str]) -> str:
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=30).stdout
        return out.splitlines()[0] if out else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unavailable"


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def _git_commit() -> str:
    out = _first_line(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"])
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "generated", "runtime"],
                           capture_output=True, text=True, check=False).stdout.strip()
    return out + (" (generated/ or runtime/ modified)" if dirty else "")


def describe(cc: list[str]) -> dict[str, Any]:
    """Machine and software facts for the results files."""
    return {
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": _cpu_model(),
        "cpu_features": _cpu_features(),
        "logical_cpus": os.cpu_count(),
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "os": platform.platform(),
        "cc": " ".join(cc),
        "cc_version": _first_line([*cc, "--version"]),
        "python": sys.version.split()[0],
        "versions": {name: _version(name) for name in ("armgen", "numpy", "casadi", "pin", "cmeel-eigen", "sympy")},
        "git_commit": _git_commit(),
        "math_flags": list(build.MATH_FLAGS),
        "glue_flags": list(build.GLUE_FLAGS),
    }
