"""Compile a generated folder into a CPython extension, cached per user.

The cache entry is keyed by the manifest's bytes (which hold the sha256 of
every generated source), the compiler and its flags, the Python ABI, numpy and
the CPU (``-march=native``). Building happens in a temporary folder beside the
entry and is published by one ``rename``; a file lock serialises builders, so
two processes loading a cold cache at once both end up with one good entry. A
stamp holds the sha256 of the built library, so a truncated or damaged entry
is detected and rebuilt.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import importlib.machinery
import importlib.util
import json
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import numpy as np

# Chosen by measurement (bench/README.md, `make bench` "flags" table): the
# generated math gains most from -O3 -march=native and -ffast-math (no errno,
# reassociation, FMA). -ffast-math is used only when compiling the math
# translation unit, never at link time (gcc would link crtfastmath.o, which
# flips the whole process into flush-to-zero). Non-finite inputs are rejected
# by the glue, compiled without it, before the math runs.
MATH_FLAGS = ("-O3", "-march=native", "-ffast-math", "-fPIC", "-std=c99")
GLUE_FLAGS = ("-O2", "-fPIC", "-std=c99")
# The IK solver and the simulator handle infinite limits and detect divergence: no fast-math.
IK_FLAGS = ("-O3", "-march=native", "-fno-math-errno", "-fPIC", "-std=c99")
STAMP = "armgen-build.json"


class CompileError(RuntimeError):
    """The C compiler failed; the message holds the command and its output."""


def compiler() -> list[str] | None:
    """The C compiler command: ``$CC`` if set, else ``cc``; None if not found."""
    cmd = shlex.split(os.environ.get("CC", "") or "cc")
    if not cmd or shutil.which(cmd[0]) is None:
        return None
    return cmd


def cache_root() -> Path:
    """``$ARMGEN_CACHE_DIR``, else ``$XDG_CACHE_HOME/armgen``, else ``~/.cache/armgen``."""
    if os.environ.get("ARMGEN_CACHE_DIR"):
        return Path(os.environ["ARMGEN_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "armgen"


def _cpu_signature() -> str:
    """What ``-march=native`` depends on."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                return hashlib.sha256(line.encode()).hexdigest()[:16]
    except OSError:
        pass
    import platform

    return platform.machine() + platform.processor()


def _compiler_version(cc: list[str]) -> str:
    try:
        out = subprocess.run([*cc, "--version"], capture_output=True, text=True, timeout=30, check=False)
        return out.stdout.splitlines()[0] if out.stdout else cc[0]
    except (OSError, subprocess.SubprocessError):
        return cc[0]


def cache_key(manifest_bytes: bytes, cc: list[str]) -> str:
    parts = {
        "manifest": hashlib.sha256(manifest_bytes).hexdigest(),
        "cc": cc,
        "cc_version": _compiler_version(cc),
        "math_flags": MATH_FLAGS,
        "glue_flags": GLUE_FLAGS,
        "ik_flags": IK_FLAGS,
        "python": sys.implementation.cache_tag,
        "suffix": importlib.machinery.EXTENSION_SUFFIXES[0],
        "numpy": np.__version__,
        "cpu": _cpu_signature(),
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:20]


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _valid_entry(entry: Path) -> Path | None:
    """The library in a cache entry if the entry is complete and intact."""
    try:
        stamp = json.loads((entry / STAMP).read_text())
        library = entry / stamp["library"]
        if _sha256(library) == stamp["sha256"]:
            return library
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return None


def _run(cmd: list[str], cwd: Path, what: str) -> None:
    _run_all([(cmd, what)], cwd)


def _run_all(jobs: list[tuple[list[str], str]], cwd: Path) -> None:
    """Run the commands at once (the translation units are independent; the robot's math takes
    most of the time, the glue and solvers compile beside it), then raise for the first failure."""
    procs = [(subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True), cmd, what)
             for cmd, what in jobs]
    outputs = [(proc.communicate()[0], proc.returncode, cmd, what) for proc, cmd, what in procs]
    for output, code, cmd, what in outputs:
        if code != 0:
            raise CompileError(
                f"{shlex.join(cmd[:1])} failed on {what} (exit {code}); command:\n  {shlex.join(cmd)}\n"
                f"compiler output follows:\n{output}"
            )


def _compile(gen_dir: Path, manifest: dict, cc: list[str], out_dir: Path) -> Path:
    robot = manifest["robot"]
    module = manifest["python_module"]
    # Copy and verify the sources first, so the build never mixes generations.
    for name, digest in manifest["files"].items():
        src = gen_dir / name
        if not src.exists():
            raise FileNotFoundError(f"{src}: listed in the manifest but missing: run `make derive`")
        shutil.copyfile(src, out_dir / name)
        if _sha256(out_dir / name) != digest:
            raise RuntimeError(f"{src} does not match its manifest (edited by hand?): run `make derive`")
    includes = [f"-I{sysconfig.get_paths()['include']}", f"-I{np.get_include()}", "-I."]
    jobs = [([*cc, *MATH_FLAGS, "-c", f"{robot}.c", "-o", f"{robot}.o"], f"{gen_dir / robot}.c"),
            ([*cc, *GLUE_FLAGS, *includes, "-c", f"{robot}_python.c", "-o", f"{robot}_python.o"],
             f"{gen_dir / robot}_python.c")]
    objects = [f"{robot}.o", f"{robot}_python.o"]
    for part in ("ik", "sim", "ik_analytic"):  # solvers: compiled without fast-math (limits, infinities)
        if manifest.get(part):
            source = f"{robot}_{part}.c"
            jobs.append(([*cc, *IK_FLAGS, "-c", source, "-o", f"{robot}_{part}.o"], str(gen_dir / source)))
            objects.append(f"{robot}_{part}.o")
    _run_all(jobs, out_dir)
    library = f"{module}{importlib.machinery.EXTENSION_SUFFIXES[0]}"
    link = ["-shared"] + (["-undefined", "dynamic_lookup"] if sys.platform == "darwin" else [])
    _run([*cc, *link, *objects, "-lm", "-o", library], out_dir, "the extension (link)")
    (out_dir / STAMP).write_text(json.dumps({
        "library": library, "sha256": _sha256(out_dir / library), "cc": cc,
        "math_flags": MATH_FLAGS, "glue_flags": GLUE_FLAGS,
    }, indent=2) + "\n")
    return out_dir / library


def verify_sources(gen_dir: Path, manifest: dict) -> None:
    """Every file the manifest lists is present and unchanged (sha256).

    Raises:
        FileNotFoundError: a listed file is missing.
        RuntimeError: a file differs from its manifest (edited by hand?).
    """
    for name, digest in manifest["files"].items():
        path = gen_dir / name
        if not path.exists():
            raise FileNotFoundError(f"{path}: listed in the manifest but missing: run `make derive`")
        if _sha256(path) != digest:
            raise RuntimeError(f"{path} does not match its manifest (edited by hand?): run `make derive`")


def build_extension(gen_dir: Path, manifest_bytes: bytes, cc: list[str]) -> Path:
    """Path of the compiled extension for ``gen_dir``, building it if needed.

    The sources are verified against the manifest first, on every load: a
    cached build is only reused for the exact sources it was built from.
    """
    manifest = json.loads(manifest_bytes)
    verify_sources(gen_dir, manifest)
    root = cache_root()
    key = cache_key(manifest_bytes, cc)
    entry = root / f"{manifest['robot']}-{key}"
    library = _valid_entry(entry)
    if library is not None:
        return library
    with _locked(root / f".{entry.name}.lock"):
        library = _valid_entry(entry)  # another process may have built it meanwhile
        if library is not None:
            return library
        if entry.exists():
            shutil.rmtree(entry)  # damaged or truncated: rebuild
        tmp = Path(tempfile.mkdtemp(prefix=f".{entry.name}.", dir=root))
        try:
            built = _compile(gen_dir, manifest, cc, tmp)
            os.replace(tmp, entry)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return entry / built.name


def import_extension(library: Path, module_name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(module_name, library)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {library}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
