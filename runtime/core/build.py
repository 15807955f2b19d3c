"""Compile a generated folder into a CPython extension, cached per user.

A generated folder is a set of C translation units (the manifest's ``units``:
one per generated function, the solvers, the glue). Each unit is compiled on
its own, in parallel (at most one compiler per CPU), to an object cached under
``objects/`` and keyed by what the compiler sees: the unit's source and the
generated headers it includes (stamp comments aside), the compiler, its flags
and the CPU (``-march=native``). A re-derive that changes one function
recompiles that unit only, and links. The linked extension is cached too, keyed
by the manifest's bytes (which hold the sha256 of every generated source), the
compiler and its flags, the Python ABI, numpy and the CPU. Every cache entry is
built in a temporary folder beside it and published by one ``rename``; a file
lock serialises builders of one extension, so two processes loading a cold
cache at once both end up with one good entry. Stamps hold the sha256 of the
built object or library, so a truncated or damaged entry is detected and rebuilt.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.machinery
import importlib.util
import json
import math
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import sysconfig
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from . import manifest as manifest_mod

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
# The manifest's flags class of each unit (derive/emit.py writes it): the generated math, the solvers, the glue.
UNIT_FLAGS = {"math": MATH_FLAGS, "solver": IK_FLAGS, "glue": GLUE_FLAGS}
OBJECTS = "objects"  # <cache root>/objects/<unit key>/: one compiled unit each


# Seconds one compile may take before it is killed (the lock released, its folder removed); waiters
# on the build lock wait this long plus a margin. One deadline covers all units of a build: welding7's
# 20 units take ~15 s of CPU (~8 s on 2 cores); a 12-joint chain with Christoffel symbols ~130 s.
COMPILE_TIMEOUT_ENV = "ARMGEN_COMPILE_TIMEOUT"
COMPILE_TIMEOUT_DEFAULT = 900.0
CACHE_ENV = "ARMGEN_CACHE_DIR"


class CompileError(RuntimeError):
    """The C compiler failed or timed out, or ``$CC`` is unusable; the message holds the command and its output."""


class CacheError(RuntimeError):
    """The compile cache folder cannot be used; the message names it and ``$ARMGEN_CACHE_DIR``."""


class LockTimeoutError(RuntimeError):
    """Another process held a lock longer than the compile timeout."""


def compile_timeout() -> float:
    """``$ARMGEN_COMPILE_TIMEOUT`` [s] (a positive number), else COMPILE_TIMEOUT_DEFAULT.

    Raises:
        CompileError: the variable is set but is not a positive number.
    """
    text = os.environ.get(COMPILE_TIMEOUT_ENV, "").strip()
    if not text:
        return COMPILE_TIMEOUT_DEFAULT
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise CompileError(f"${COMPILE_TIMEOUT_ENV}: expected a positive number of seconds, got {text!r}")
    return value


def compiler() -> list[str] | None:
    """The C compiler command: ``$CC`` if set, else ``cc``; None if not found.

    Raises:
        CompileError: ``$CC`` is not a valid command line (an unbalanced quote).
    """
    value = os.environ.get("CC", "") or "cc"
    try:
        cmd = shlex.split(value)
    except ValueError as exc:
        raise CompileError(f"$CC: not a valid command line ({exc}): {value!r}") from None
    if not cmd or shutil.which(cmd[0]) is None:
        return None
    return cmd


def cache_root() -> Path:
    """``$ARMGEN_CACHE_DIR``, else the user cache folder of the OS (platformdirs: ``$XDG_CACHE_HOME/armgen``
    or ``~/.cache/armgen`` on Linux, ``~/Library/Caches/armgen`` on macOS, ``%LOCALAPPDATA%\\armgen\\Cache``
    on Windows)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    import platformdirs

    return Path(platformdirs.user_cache_dir("armgen", appauthor=False))


def _try_lock(handle: Any, shared: bool) -> bool:
    """Take the lock on an open file without waiting: ``flock`` on POSIX (shared or exclusive), a byte-range
    lock on Windows (exclusive only: a shared wait there is an exclusive one, slower, never wrong)."""
    if os.name == "nt":  # pragma: no cover - exercised on Windows only
        import msvcrt

        try:
            msvcrt.locking(handle.fileno(), msvcrt.LK_NBLCK, 1)
            return True
        except OSError:
            return False
    import fcntl

    try:
        fcntl.flock(handle.fileno(), (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False


def _unlock(handle: Any) -> None:
    if os.name == "nt":  # pragma: no cover
        import msvcrt

        handle.seek(0)
        msvcrt.locking(handle.fileno(), msvcrt.LK_UNLCK, 1)
        return
    import fcntl

    fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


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
def locked(path: Path, what: str, *, shared: bool = False, timeout: float | None = None) -> Iterator[None]:
    """Hold ``flock`` on ``path`` (created if missing), waiting at most ``timeout`` seconds
    (default: the compile timeout plus a minute, so a waiter outlives a hung holder's kill).

    Raises:
        LockTimeoutError: the lock stayed held; the message names ``what`` and the lock file.
    """
    timeout = compile_timeout() + 60.0 if timeout is None else timeout
    with open(path, "r" if shared else "a") as handle:
        deadline = time.monotonic() + timeout
        delay = 0.001
        while not _try_lock(handle, shared):
            if time.monotonic() > deadline:
                raise LockTimeoutError(f"waited {timeout:.0f} s for {what}: another process holds {path} "
                                       f"(a stuck armgen process? end it, or set ${COMPILE_TIMEOUT_ENV})")
            time.sleep(delay)
            delay = min(2 * delay, 0.01)  # short: a writer that locks again soon must not starve us
        try:
            yield
        finally:
            _unlock(handle)


_sha256 = manifest_mod.sha256_file


def _intact(entry: Path, name: str | None = None) -> Path | None:
    """The file ``name`` (default: the stamp's ``library``) of a cache entry, if its stamp's sha256 matches."""
    try:
        stamp = json.loads((entry / STAMP).read_text())
        path = entry / (name or stamp["library"])
        if _sha256(path) == stamp["sha256"]:
            return path
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return None


def _valid_entry(entry: Path) -> Path | None:
    """The library in a cache entry if the entry is complete and intact."""
    return _intact(entry)


def _run(cmd: list[str], cwd: Path, what: str) -> None:
    _run_all([(cmd, what)], cwd)


def _workers() -> int:
    """Compilers run at once: the CPUs this process may use (at most os.cpu_count())."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _run_all(jobs: list[tuple[list[str], str]], cwd: Path) -> None:
    """Run the commands, at most ``_workers()`` at once, in the order given (longest first pays off).
    After a failure no more are started; the first failure is raised once the running ones have ended.
    They share one deadline (the compile timeout); at it, each running one's process group is killed.
    Output goes to files, not pipes, so a compiler writing pages of errors never blocks on a full pipe."""
    timeout = compile_timeout()
    deadline = time.monotonic() + timeout
    workers = _workers()
    pending = list(jobs)
    running: list[tuple[subprocess.Popen, list[str], str, Any]] = []
    outputs = []
    try:
        while pending or running:
            while pending and len(running) < workers:
                cmd, what = pending.pop(0)
                log = tempfile.TemporaryFile(mode="w+", encoding="utf-8", errors="replace")
                try:
                    proc = subprocess.Popen(cmd, cwd=cwd, stdout=log, stderr=subprocess.STDOUT, text=True,
                                            start_new_session=True)
                except OSError as exc:
                    log.close()
                    raise CompileError(f"cannot run the C compiler {shlex.join(cmd[:1])} ({exc.strerror}); set CC "
                                       f"to a working compiler or use backend='casadi'") from None
                running.append((proc, cmd, what, log))
            for item in [r for r in running if r[0].poll() is not None]:
                proc, cmd, what, log = item
                running.remove(item)
                log.seek(0)
                outputs.append((log.read(), proc.returncode, cmd, what))
                log.close()
                if proc.returncode != 0:
                    pending.clear()  # the build has failed: report it without compiling the rest
            if not running:
                continue
            if time.monotonic() > deadline:
                _, cmd, what, _ = running[0]
                raise CompileError(f"{shlex.join(cmd[:1])} timed out on {what} after {timeout:g} s (killed); "
                                   f"command:\n  {shlex.join(cmd)}\nset ${COMPILE_TIMEOUT_ENV} [s] for a longer "
                                   f"limit")
            with contextlib.suppress(subprocess.TimeoutExpired):  # wake when the oldest ends, or soon
                running[0][0].wait(timeout=0.01)
    finally:
        for proc, _, _, log in running:
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            log.close()
    for output, code, cmd, what in outputs:
        if code != 0:
            raise CompileError(
                f"{shlex.join(cmd[:1])} failed on {what} (exit {code}); command:\n  {shlex.join(cmd)}\n"
                f"compiler output follows:\n{output}"
            )


# The stamp comment that opens every generated file: its inputs sha256 and function list change with any
# model edit, the code of most units does not. Left out of an object's key (line count kept).
_STAMP_BLOCK = re.compile(rb"\A/\* Generated by `make derive`.*?\*/", re.S)


def _units(manifest: dict) -> list[dict]:
    """The manifest's compile units, checked: plain file names it lists, a known flags class.

    Raises:
        ManifestError: no ``units`` (a manifest from an older armgen) or a malformed one.
    """
    where = f"{manifest.get('robot', '?')} manifest.json: units"
    units = manifest.get("units")
    if not isinstance(units, list) or not units:
        raise manifest_mod.ManifestError(f"{where}: missing or empty (a manifest from an older armgen): "
                                         f"regenerate the folder with `armgen derive`")
    files = manifest["files"]
    for k, unit in enumerate(units):
        ok = (isinstance(unit, dict) and isinstance(unit.get("source"), str) and unit.get("flags") in UNIT_FLAGS
              and isinstance(unit.get("headers"), list) and isinstance(unit.get("module"), str)
              and isinstance(unit.get("also", []), list) and all(isinstance(m, str) for m in unit.get("also", []))
              and all(isinstance(n, str) and n in files  # manifest.read: every listed file is a plain name
                      for n in [unit["source"], *unit["headers"]]))
        if not ok:
            raise manifest_mod.ManifestError(
                f"{where}[{k}]: expected {{source, flags ({', '.join(UNIT_FLAGS)}), headers, module}} naming files the "
                f"manifest lists, got {unit!r}: regenerate the folder with `armgen derive`")
    return units


def _unit_key(folder: Path, unit: dict, cmd: list[str], cc_version: str) -> str:
    """What a unit's object is a function of: its source and headers (stamps aside), the command, the CPU."""
    texts = {name: hashlib.sha256(_STAMP_BLOCK.sub(lambda m: b"\n" * m.group(0).count(b"\n"),
                                                   (folder / name).read_bytes())).hexdigest()
             for name in [unit["source"], *unit["headers"]]}
    parts = {"sources": texts, "cmd": cmd, "cc_version": cc_version, "cpu": _cpu_signature()}
    if unit["flags"] == "glue":  # compiled against Python's and numpy's headers
        parts |= {"python": sys.implementation.cache_tag, "numpy": np.__version__}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:24]


def _valid_object(entry: Path) -> Path | None:
    """The object in an object cache entry if the entry is complete and intact."""
    return _intact(entry, "unit.o")


def _publish_object(built: Path, entry: Path) -> None:
    """Move a freshly compiled object into the cache as ``entry`` (a folder published by one rename)."""
    entry.parent.mkdir(exist_ok=True)  # here, not up front: a failed build leaves the cache as it was
    tmp = Path(tempfile.mkdtemp(prefix=f".{entry.name}.", dir=entry.parent))
    try:
        shutil.copyfile(built, tmp / "unit.o")
        (tmp / STAMP).write_text(json.dumps({"sha256": _sha256(tmp / "unit.o")}) + "\n")
        if entry.exists() and _valid_object(entry) is None:
            shutil.rmtree(entry, ignore_errors=True)  # damaged; a valid one (another process's) is kept
        try:
            os.replace(tmp, entry)
        except OSError:
            if _valid_object(entry) is None:  # not another process's good entry, won the race: a real error
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _compile(gen_dir: Path, manifest: dict, cc: list[str], out_dir: Path, objects_dir: Path, module: str) -> Path:
    # a unit is linked into its module and the modules it lists in "also" (one object, compiled once)
    units = [unit for unit in _units(manifest) if unit["module"] == module or module in unit.get("also", [])]
    if not units:
        raise manifest_mod.ManifestError(f"{manifest['robot']} manifest.json: no unit is linked into {module}: "
                                         f"regenerate the folder with `armgen derive`")
    # Copy the sources, then verify the copies, so the build never mixes generations.
    for name in manifest["files"]:
        shutil.copyfile(gen_dir / name, out_dir / name)
    manifest_mod.verify_sources(out_dir, manifest)
    # -iquote, not -I: the generated headers are found by "name.h" only, so a robot named like a system
    # header (math, stdio) can never stand in for <math.h>.
    includes = {"glue": [f"-I{sysconfig.get_paths()['include']}", f"-I{np.get_include()}", "-iquote", "."],
                "math": ["-iquote", "."], "solver": ["-iquote", "."]}
    cc_version = _compiler_version(cc)
    objects, jobs, fresh = [], [], []
    for unit in units:
        source = unit["source"]
        obj = f"{Path(source).stem}.o"
        cmd = [*cc, *UNIT_FLAGS[unit["flags"]], *includes[unit["flags"]], "-c", source, "-o", obj]
        entry = objects_dir / _unit_key(out_dir, unit, cmd, cc_version)
        cached = _valid_object(entry)
        if cached is not None:
            shutil.copyfile(cached, out_dir / obj)
        else:
            jobs.append((cmd, str(gen_dir / source)))
            fresh.append((out_dir / obj, entry))
        objects.append(obj)
    # Longest first: on 2 cores the big units would otherwise finish last, one core idle.
    jobs.sort(key=lambda job: -(out_dir / job[0][-3]).stat().st_size)
    _run_all(jobs, out_dir)
    for built, entry in fresh:
        _publish_object(built, entry)
    library = f"{module}{importlib.machinery.EXTENSION_SUFFIXES[0]}"
    link = ["-shared"] + (["-undefined", "dynamic_lookup"] if sys.platform == "darwin" else [])
    _run([*cc, *link, *objects, "-lm", "-o", library], out_dir, "the extension (link)")
    (out_dir / STAMP).write_text(json.dumps({
        "library": library, "sha256": _sha256(out_dir / library), "cc": cc,
        "math_flags": MATH_FLAGS, "glue_flags": GLUE_FLAGS, "compiled": [str(Path(j[0][-3]).name) for j in jobs],
    }, indent=2) + "\n")
    return out_dir / library


def _cache_error(root: Path, exc: OSError) -> CacheError:
    return CacheError(f"{root}: cannot use this folder as armgen's compile cache ({exc.strerror or exc}); "
                      f"set ${CACHE_ENV} to a writable folder with a few MB free")


def build_extension(gen_dir: Path, manifest_bytes: bytes, manifest: dict, cc: list[str], *,
                    module: str | None = None, rebuild: bool = False) -> Path:
    """Path of the compiled extension ``module`` (default: the manifest's ``python_module``, the one
    load() imports) for ``gen_dir``, building it if needed (or if ``rebuild``): the units linked into it.

    The sources are verified against the manifest first, on every load: a
    cached build is only reused for the exact sources it was built from.

    Raises:
        ManifestError: a source is missing or differs from the manifest.
        CompileError: the compiler failed or timed out.
        CacheError: the cache folder is not a writable folder.
    """
    manifest_mod.verify_sources(gen_dir, manifest)
    root = cache_root()
    key = cache_key(manifest_bytes, cc)
    module = module or manifest["python_module"]
    later = module.removeprefix(manifest["python_module"])  # "", "_on_first_call" or "_<name>"
    entry = root / f"{manifest['robot']}{later}-{key}"
    library = None if rebuild else _valid_entry(entry)
    if library is not None:
        return library
    with contextlib.ExitStack() as stack:
        try:
            root.mkdir(parents=True, exist_ok=True)
            stack.enter_context(locked(root / f".{entry.name}.lock", f"another process compiling {manifest['robot']}"))
        except OSError as exc:  # a file where the folder should be, read-only, no space
            raise _cache_error(root, exc) from None
        library = None if rebuild else _valid_entry(entry)  # another process may have built it meanwhile
        if library is not None:
            return library
        try:
            if entry.exists():
                shutil.rmtree(entry)  # damaged, truncated, or not importable: rebuild
            tmp = Path(tempfile.mkdtemp(prefix=f".{entry.name}.", dir=root))
        except OSError as exc:
            raise _cache_error(root, exc) from None
        try:
            built = _compile(gen_dir, manifest, cc, tmp, root / OBJECTS, module)
            os.replace(tmp, entry)
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            raise _cache_error(root, exc) from None
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return entry / built.name


def import_extension(library: Path, module_name: str) -> ModuleType:
    """Import a built extension.

    Raises:
        ImportError: the library cannot be loaded (damaged, or built for another Python).
    """
    spec = importlib.util.spec_from_file_location(module_name, library)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {library}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
