"""Load a generated robot and call its functions from numpy.

``load("welding7")`` finds the shipped ``generated/welding7``; ``load(path)``
takes any generated folder (one holding ``manifest.json``). The C backend
compiles the generated sources once into the per-user cache and calls them
through a CPython extension; the CasADi backend evaluates the generated
CasADi Functions and needs no compiler.

Every function accepts one configuration, shape ``(n,)``, or a batch, shape
``(N, n)``, and returns arrays of the manifest's output shape, or that shape
with a leading ``N``. Matrices are row-major numpy arrays.
"""

from __future__ import annotations

import copy
import importlib.util
import math
import sys
import threading
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from . import build
from . import manifest as manifest_mod
from . import parameters as parameters_mod

ROOT = Path(__file__).resolve().parents[2]  # runtime/core/robot.py -> the repository (or installed) root
GENERATED = ROOT / "generated"
BACKENDS = ("c", "casadi")


@dataclass(frozen=True)
class ArgInfo:
    name: str
    shape: tuple[int, ...]
    unit: str
    doc: str


@dataclass(frozen=True)
class FunctionInfo:
    """One generated function as the manifest describes it."""

    name: str
    doc: str
    ops: int
    inputs: tuple[ArgInfo, ...]
    outputs: tuple[ArgInfo, ...]
    what: tuple[str, ...]  # per input, for error messages
    non_finite_hint: str


@dataclass(frozen=True)
class JointInfo:
    """A joint as the runtime needs it. Limits in SI units (rad or m)."""

    name: str
    type: str
    lower: float
    upper: float
    velocity: float
    effort: float


class Robot:
    """A generated robot: its joints, limits and compiled functions.

    Each generated function is an attribute (``robot.tool_pose(q)``). For the
    C backend that attribute *is* the extension function: no Python frame
    between the caller and the C call.
    """

    name: str
    dof: int
    backend: str
    functions: dict[str, FunctionInfo]
    joints: tuple[JointInfo, ...]
    manifest: dict[str, Any]
    path: Path
    # Identification (manifest dynamic_parameters / base_parameters; None or () in a build without them):
    # nominal standard parameters π (p,), base parameters K π (b,), K (b × p), and their names.
    parameter_sets: parameters_mod.ParameterSets | None
    dynamic_parameters: np.ndarray | None
    dynamic_parameter_names: tuple[str, ...]
    base_parameters: np.ndarray | None
    base_parameter_names: tuple[str, ...]
    standard_to_base: np.ndarray | None

    def __init__(self, path: Path, manifest: dict[str, Any], calls: dict[str, Callable[..., Any]],
                 backend: str) -> None:
        self.path = path
        self.manifest = manifest
        self.name = manifest["robot"]
        self.dof = int(manifest["dof"])
        self.backend = backend
        self.functions = {f["name"]: _function_info(f) for f in manifest["functions"]}
        self.joints = tuple(_joint_info(j) for j in manifest["model"]["joints"])
        self.gravity = np.array(manifest["model"]["gravity"], dtype=float)
        self._lower = np.array([j.lower for j in self.joints])
        self._upper = np.array([j.upper for j in self.joints])
        self._lower.flags.writeable = self._upper.flags.writeable = False
        # Named configurations of the model file ([configurations]), SI units, file order; read-only arrays.
        self.configurations: dict[str, np.ndarray] = {}
        for entry in manifest["model"].get("configurations", []):
            name, q = entry
            arr = np.array(q, dtype=float)
            if arr.shape != (self.dof,) or not np.all(np.isfinite(arr)):
                raise manifest_mod.ManifestError(f"{path}: manifest.json: model.configurations.{name}: expected "
                                                 f"{self.dof} finite joint positions, got {q!r}: regenerate it")
            arr.flags.writeable = False
            self.configurations[str(name)] = arr
        # Parametric builds: the names, units and nominal values of the last argument p.
        self.parameters = tuple(p["name"] for p in manifest.get("parameters", []))
        self.parameter_units = tuple(p["unit"] for p in manifest.get("parameters", []))
        self.nominal_parameters = np.array([p["value"] for p in manifest.get("parameters", [])], dtype=float)
        # Identification (regressor, base_regressor): the standard and base parameter sets, None without them.
        self.parameter_sets = parameters_mod.read(manifest, str(path))
        sets = self.parameter_sets
        self.dynamic_parameters = sets.nominal if sets else None
        self.dynamic_parameter_names = sets.names if sets else ()
        self.base_parameters = sets.base_nominal if sets else None
        self.base_parameter_names = sets.base_names if sets else ()
        self.standard_to_base = sets.standard_to_base if sets else None
        self._calls = dict(calls)
        self._casadi_functions: dict[str, Any] | None = None
        for name, call in calls.items():
            setattr(self, name, call)

    # A parametric build bound to one parameter vector (``at``); None: unbound (or not a parametric build).
    bound_parameters: np.ndarray | None = None

    @property
    def parametric(self) -> bool:
        """Whether this is a parametric build: its functions take the model parameters ``p`` last."""
        return len(self.parameters) > 0

    def at(self, p: Any) -> Robot:
        """This parametric build bound to the model parameters ``p``, shape ``(len(robot.parameters),)`` in
        ``robot.parameters``' order and ``robot.parameter_units`` (``robot.nominal_parameters``: the model file's).

        The view is a ``Robot`` like a folded build: each generated function that takes ``p`` is a function of
        the other inputs (``view.tool_pose(q)``; a batch ``(N, n)`` gets ``p`` for every row), and ``ik.solve``,
        ``sim.simulate``, the welding planner and the analytic IK pass ``p`` to the compiled solvers, so they run
        unchanged on it. ``p`` is copied (read-only in ``view.bound_parameters``); ``view.at(p2)`` rebinds.

        Raises:
            TypeError: not a parametric build, or ``p`` is not an array of real numbers.
            ValueError: ``p`` has the wrong shape or a non-finite entry (named with its parameter and unit).
        """
        if not self.parametric:
            raise TypeError(f"Robot.at: {self.name} is not a parametric build (its functions take no p); derive "
                            f"the model with its parameters (e.g. generated/welding7_parametric)")
        n = len(self.parameters)
        try:
            arr = np.asarray(p)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"Robot.at: p cannot be read as an array of numbers ({exc}); expected {n} model "
                            f"parameters ({', '.join(self.parameters[:4])}, ...)") from None
        if arr.dtype.kind not in "fiu":
            raise TypeError(f"Robot.at: p has dtype {arr.dtype}, expected {n} real numbers (the model parameters "
                            f"{', '.join(self.parameters[:4])}, ...)")
        if arr.shape != (n,):
            raise ValueError(f"Robot.at: p has shape {arr.shape}, expected ({n},): one value per model parameter "
                             f"({', '.join(self.parameters[:4])}, ...; robot.parameters names them)")
        values = np.array(arr, dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"Robot.at: p[{i}] ({self.parameters[i]} [{self.parameter_units[i]}]) is "
                             f"{float(values[i])!r}, expected a finite value")
        values.flags.writeable = False
        view = copy.copy(self)
        view.bound_parameters = values
        for info in self.functions.values():
            if info.inputs and info.inputs[-1].name == "p":
                setattr(view, info.name, _Bound(self._calls[info.name], info, values))
        return view

    def casadi(self, name: str) -> Any:
        """The generated CasADi SX ``casadi.Function`` ``name`` (either backend; needs the casadi package),
        for building optimisation problems (``casadi.Opti``, ``nlpsol``) on the robot's functions.

        Its inputs and outputs are named as the manifest's (``f(q=q)["base_T_tool"]``, or positionally).
        Inputs are columns; an (r, c) output is an r x c matrix, ``T[i, j]`` as numpy's; an (n, r, c)
        output is its n matrices stacked, (n*r) x c. Same operations as the C code.
        """
        if name not in self.functions:
            raise KeyError(f"{self.name}: no generated function {name!r}; the robot has: "
                           f"{', '.join(self.functions)}")
        call = self._calls.get(name)
        if isinstance(call, _CasadiCall):  # the CasADi backend: the Function load() built
            return call.function
        if self._casadi_functions is None:
            self._casadi_functions = casadi_functions(self.path, self.manifest)
        return self._casadi_functions[name]

    def to_base_parameters(self, dynamic_parameters: Any) -> np.ndarray:
        """Base parameters K π of standard parameters π, shape (p,) or (N, p) (``standard_to_base``)."""
        if self.parameter_sets is None:
            raise AttributeError(f"{self.name}: no base parameters in this build (a kinematics-only or parametric "
                                 f"build): derive it with its dynamics")
        return self.parameter_sets.to_base(dynamic_parameters)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def lower(self) -> np.ndarray:
        """Lower position limits, shape (n,) [rad or m] (read-only)."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """Upper position limits, shape (n,) [rad or m] (read-only)."""
        return self._upper

    def home(self) -> tuple[str, np.ndarray]:
        """The start pose (label, q [rad or m]): the model file's ``home`` configuration, else the middle of
        each joint's limits (0 where a limit is infinite), labelled as a default."""
        if "home" in self.configurations:
            return "home", self.configurations["home"]
        finite = np.isfinite(self._lower) & np.isfinite(self._upper)
        mid = np.zeros(self.dof)
        mid[finite] = (self._lower[finite] + self._upper[finite]) / 2
        return MID_RANGE, _read_only(mid)

    def poses(self) -> dict[str, np.ndarray]:
        """Labelled configurations to show (label -> q [rad or m]): the model file's ``[configurations]``, or
        for a model without them the defaults, labelled as such: ``ZERO`` (when q = 0 is within the limits)
        and ``MID_RANGE``."""
        if self.configurations:
            return dict(self.configurations)
        out = {}
        zero = np.zeros(self.dof)
        if np.all(self._lower <= zero) and np.all(zero <= self._upper):
            out[ZERO] = _read_only(zero)
        out[MID_RANGE] = self.home()[1]
        return out

    def __repr__(self) -> str:
        bound = "" if self.bound_parameters is None else ", bound to p"
        return (f"<armgen Robot {self.name}: {self.dof} joints, backend {self.backend}, {len(self.functions)} "
                f"functions{bound}>")

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(self.functions))


class _Bound:
    """A generated function of a parametric build with its last input, ``p``, bound (``Robot.at``)."""

    def __init__(self, call: Callable[..., Any], info: FunctionInfo, p: np.ndarray) -> None:
        self.__name__ = info.name
        self.__doc__ = info.doc
        self._call, self._p = call, p
        self._names = [a.name for a in info.inputs[:-1]]
        self._rows: dict[int, np.ndarray] = {}  # p repeated for batches of N rows, by N (the last few)

    def __call__(self, *args: Any) -> Any:
        if len(args) != len(self._names):
            raise TypeError(f"{self.__name__}() of a robot bound to p takes {len(self._names)} argument(s) "
                            f"({', '.join(self._names)}), got {len(args)}")
        first = args[0]
        shape = getattr(first, "shape", None)
        if shape is None:
            shape = np.shape(first)
        if len(shape) == 2:  # a batch: one row of p per configuration
            rows = self._rows.get(shape[0])
            if rows is None:
                if len(self._rows) > 8:
                    self._rows.clear()
                rows = np.ascontiguousarray(np.broadcast_to(self._p, (shape[0], self._p.shape[0])))
                rows.flags.writeable = False
                self._rows[shape[0]] = rows
            return self._call(*args, rows)
        return self._call(*args, self._p)

    def __repr__(self) -> str:
        return f"<armgen function {self.__name__} (bound to p)>"


# Labels of the poses a robot without [configurations] gets (``Robot.poses``, ``Robot.home``).
ZERO = "zero (default)"
MID_RANGE = "mid-range of the limits (default)"


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def _function_info(f: dict[str, Any]) -> FunctionInfo:
    def arg(a: dict[str, Any]) -> ArgInfo:
        return ArgInfo(a["name"], tuple(a["shape"]), a["unit"], a["doc"])

    return FunctionInfo(f["name"], f["doc"], int(f["ops"]), tuple(arg(a) for a in f["inputs"]),
                        tuple(arg(a) for a in f["outputs"]), tuple(a["what"] for a in f["inputs"]),
                        f["non_finite_hint"])


def _joint_info(j: dict[str, Any]) -> JointInfo:
    def limit(value: float | None, default: float) -> float:
        return default if value is None else float(value)

    lim = j["limits"]
    return JointInfo(j["name"], j["type"], limit(lim["position"][0], -math.inf), limit(lim["position"][1], math.inf),
                     limit(lim["velocity"], math.inf), limit(lim["effort"], math.inf))


def find_generated(robot: str | Path) -> Path:
    """The generated folder of a shipped robot name, or ``robot`` itself if it is a folder."""
    path = Path(robot)
    if (path / "manifest.json").exists():
        return path
    if isinstance(robot, str) and "/" not in robot and (GENERATED / robot / "manifest.json").exists():
        return GENERATED / robot
    below = sorted(p.parent for p in path.glob("*/manifest.json")) if path.is_dir() else []
    if below:  # `armgen derive --out DIR` makes DIR/<name>/: the robot is one level down
        raise FileNotFoundError(f"{robot}: no manifest.json here, but this folder holds generated robots: "
                                f"{', '.join(str(p) for p in below[:5])}: load that folder")
    shipped = sorted(p.parent.name for p in GENERATED.glob("*/manifest.json"))
    raise FileNotFoundError(
        f"{robot}: no generated robot of that name and no manifest.json in that folder "
        f"(shipped: {', '.join(shipped)}; `armgen derive MODEL.toml` makes ./generated/<name>/ for your own)"
    )


_warned_no_compiler = False


def load(robot: str | Path = "welding7", *, backend: str | None = None) -> Robot:
    """Load a generated robot.

    Args:
        robot: a shipped robot name (``"welding7"``) or a generated folder.
        backend: ``"c"`` (compile and call the generated C), ``"casadi"``
            (evaluate the generated CasADi Functions), or None: C when a
            compiler is found (``$CC``, else ``cc``), else CasADi with a warning.

    Raises:
        FileNotFoundError: no such robot or folder.
        ValueError: unknown backend.
        CompileError: the C compiler failed or timed out (its output is in the message).
        ManifestError: the manifest or a source is missing, damaged or edited by hand.
        CacheError: the compile cache folder is unusable (set ``$ARMGEN_CACHE_DIR``).
    """
    global _warned_no_compiler
    if backend is not None and backend not in BACKENDS:
        raise ValueError(f"load: backend must be one of {', '.join(map(repr, BACKENDS))} or None, got {backend!r}")
    path = find_generated(robot)
    cc = build.compiler()
    if backend is None:
        if cc is None:
            if not _warned_no_compiler:
                warnings.warn("armgen: no C compiler found ($CC, else cc): using the CasADi backend, which is "
                              "10-30x slower per call; install gcc or set CC to use the compiled C",
                              RuntimeWarning, stacklevel=2)
                _warned_no_compiler = True
            backend = "casadi"
        else:
            backend = "c"
    if backend == "c" and cc is None:
        raise build.CompileError("load(backend='c'): no C compiler found ($CC, else cc); "
                                 "install one or use backend='casadi'")
    with manifest_mod.settled(path):  # never a mix of two generations while `armgen derive` writes
        manifest_bytes, manifest = manifest_mod.read(path)
        if backend == "c":
            assert cc is not None
            library = build.build_extension(path, manifest_bytes, manifest, cc)
        else:
            manifest_mod.verify_sources(path, manifest)
            calls = _casadi_calls(path, manifest)
    if backend == "c":
        try:
            module = build.import_extension(library, manifest["python_module"])
        except ImportError:  # a damaged cache entry whose stamp still matches: build it once more
            library = build.build_extension(path, manifest_bytes, manifest, cc, rebuild=True)
            try:
                module = build.import_extension(library, manifest["python_module"])
            except ImportError as exc:
                raise build.CompileError(f"{library}: built from {path} but cannot be imported: {exc}") from None
        main = manifest["python_module"]
        later: dict[str, _LaterModule] = {}  # one per extension compiled on first call

        def on_first_call(name: str, module_name: str) -> _OnFirstCall:
            if module_name not in later:
                later[module_name] = _LaterModule(path, manifest_bytes, manifest, cc, module_name)
            return _OnFirstCall(name, later[module_name])

        calls = {f["name"]: getattr(module, f["name"]) if f.get("module", main) == main
                 else on_first_call(f["name"], f["module"]) for f in manifest["functions"]}
        if manifest.get("ik"):
            calls["ik"] = module.ik  # raw solver; armgen.runtime.kinematics.ik.solve is the API
        if manifest.get("sim"):
            calls["simulate"] = module.simulate  # raw loop; armgen.runtime.sim is the API
            # the batch of rollouts (armgen.runtime.sim.simulate_batch): in the extension its unit names
            batch_source = f"{manifest['c_prefix']}sim_batch.c"
            batch = next((u["module"] for u in manifest["units"] if u["source"] == batch_source), None)
            if batch is not None:
                calls["simulate_batch"] = on_first_call("simulate_batch", batch)
    return Robot(path, manifest, calls, backend)


class _LaterModule:
    """One extension of functions compiled on first call (the manifest's functions whose ``module`` is
    not ``python_module``: the O(n³) Euler–Lagrange outputs in ``<module>_on_first_call``, the dynamics
    derivatives in ``<module>_derivatives``, the regressors, the simulator's batch), built and imported once,
    when one of them is first called."""

    def __init__(self, path: Path, manifest_bytes: bytes, manifest: dict[str, Any], cc: list[str],
                 module_name: str) -> None:
        self._args = (path, manifest_bytes, manifest, cc)
        self._module_name = module_name
        self._module: ModuleType | None = None
        self._lock = threading.Lock()

    def function(self, name: str) -> Callable[..., Any]:
        with self._lock:
            if self._module is None:
                path, manifest_bytes, manifest, cc = self._args
                module_name = self._module_name
                with manifest_mod.settled(path):
                    # The folder may have been re-derived since load(): build only from what load() read.
                    if manifest_mod.read(path)[0] != manifest_bytes:
                        raise manifest_mod.ManifestError(
                            f"{path}: re-derived since this robot was loaded; load it again to call {name}")
                    library = build.build_extension(path, manifest_bytes, manifest, cc, module=module_name)
                    try:
                        self._module = build.import_extension(library, module_name)
                    except ImportError:  # a damaged cache entry whose stamp still matches: build it once more
                        library = build.build_extension(path, manifest_bytes, manifest, cc, module=module_name,
                                                        rebuild=True)
                        self._module = build.import_extension(library, module_name)
            return getattr(self._module, name)


class _OnFirstCall:
    """A generated function whose extension is compiled on its first call (seconds, once per cache);
    after that, each call costs one attribute lookup more than a function of the main extension."""

    def __init__(self, name: str, module: _LaterModule) -> None:
        self.__name__ = name
        self._module = module
        self._call: Callable[..., Any] | None = None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self._call is None:
            self._call = self._module.function(self.__name__)
        return self._call(*args, **kwargs)

    def __repr__(self) -> str:
        state = "compiled" if self._call is not None else "compiled on its first call"
        return f"<armgen function {self.__name__} ({state})>"


# ---------------------------------------------------------------------------
# CasADi backend


def check_input(value: Any, func: str, arg: str, n: int, what: str) -> tuple[np.ndarray, int, bool]:
    """The same checks, with the same messages, as the compiled glue (``as_real``, ``input_array``).

    Returns a C-contiguous float64 array of shape (count, n), count, batched.
    """
    ma = sys.modules.get("numpy.ma")  # only looked up when imported, as the glue does: else there are none
    if ma is not None and isinstance(value, ma.MaskedArray):
        raise TypeError(f"{func}: {arg} is a masked array, expected plain values: its mask would be ignored "
                        f"(pass {arg}.filled(value) or leave the masked entries out) - {what}")
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as exc:  # ragged or too deep: numpy's reason, named
        kind = ValueError if isinstance(exc, ValueError) else TypeError
        raise kind(f"{func}: {arg} cannot be read as an array of numbers ({exc}) - {what}") from None
    # dtype kinds f, i, u: not bool, not timedelta64 (which numpy counts as an integer)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{func}: {arg} has dtype {arr.dtype}, expected real numbers (float64) - {what}")
    if arr.ndim == 1 and arr.shape[0] == n:
        count, batched = 1, False
    elif arr.ndim == 2 and arr.shape[1] == n:
        count, batched = arr.shape[0], True
    else:
        raise ValueError(f"{func}: {arg} has shape {arr.shape}, expected ({n},) or (N, {n}) - {what}")
    try:
        arr = np.ascontiguousarray(arr, dtype=np.float64)
    except (MemoryError, ValueError):  # numpy's "Unable to allocate" or "array is too big"
        raise MemoryError(f"{func}: not enough memory to convert {arg} (shape {arr.shape}) to float64 "
                          f"- split the batch") from None
    flat = arr.reshape(-1)
    bad = np.flatnonzero(~np.isfinite(flat))
    if bad.size:
        i = int(bad[0])
        where = f"[{i // n}, {i % n}]" if batched else f"[{i}]"
        raise ValueError(f"{func}: {arg}{where} is {float(flat[i])!r}, expected finite values - {what}")
    return arr.reshape(count, n), count, batched


def _casadi_calls(path: Path, manifest: dict[str, Any]) -> dict[str, Callable[..., Any]]:
    functions = casadi_functions(path, manifest)
    return {f["name"]: _CasadiCall(functions[f["name"]], _function_info(f)) for f in manifest["functions"]}


def casadi_functions(path: Path, manifest: dict[str, Any]) -> dict[str, Any]:
    """The ``casadi.Function`` of every generated function, from ``<robot>_casadi.py``, by name."""
    name = f"{manifest['robot']}_casadi.py"
    source = path / name
    digest = manifest["files"].get(name)
    if digest is None:
        raise manifest_mod.ManifestError(f"{path / 'manifest.json'}: files: lists no {name}: run `armgen derive`")
    spec = importlib.util.spec_from_file_location(f"_armgen_casadi_{manifest['robot']}_{digest[:12]}", source)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != "casadi":
            raise
        raise ModuleNotFoundError("load(backend='casadi'): the CasADi backend needs the casadi package: "
                                  "pip install 'armgen[casadi]' (or install a C compiler for the C backend)",
                                  name="casadi") from None
    return module.build()


class _CasadiCall:
    """Evaluate one CasADi Function on numpy arrays through its zero-copy buffer."""

    def __init__(self, function: Any, info: FunctionInfo) -> None:
        self.__name__ = info.name
        self.__doc__ = info.doc
        self._info = info
        self.function = function  # the casadi.Function itself (Robot.casadi hands it out)
        self._buffer, self._eval = function.buffer()
        self._sizes_in = [math.prod(a.shape) for a in info.inputs]
        # An r x c output matrix fills its buffer column-major (CasADi's storage); a column is any order.
        self._columns_out = [function.size2_out(k) for k in range(len(info.outputs))]

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        info = self._info
        if kwargs:
            names = ", ".join(a.name for a in info.inputs)
            raise TypeError(f"{info.name}() takes no keyword arguments; pass {names} positionally")
        if len(args) != len(info.inputs):
            names = ", ".join(a.name for a in info.inputs)
            raise TypeError(f"{info.name}() takes {len(info.inputs)} argument(s) ({names}), got {len(args)}")
        arrays = []
        count0, batched0 = 1, False
        for k, (value, a) in enumerate(zip(args, info.inputs, strict=True)):
            arr, count, batched = check_input(value, info.name, a.name, self._sizes_in[k], info.what[k])
            if k == 0:
                count0, batched0 = count, batched
            elif (count, batched) != (count0, batched0):
                mark, mark0 = " (batch)" if batched else "", " (batch)" if batched0 else ""
                raise ValueError(f"{info.name}: {a.name} has {count} configuration(s){mark}, "
                                 f"but the first argument has {count0}{mark0}")
            arrays.append(arr)
        try:
            flat_outs = [np.empty((count0, math.prod(a.shape))) for a in info.outputs]
        except (MemoryError, ValueError):  # as the glue's new_output
            raise MemoryError(f"{info.name}: not enough memory for the outputs of {count0} configuration(s) "
                              f"- split the batch") from None
        for row in range(count0):
            for k, arr in enumerate(arrays):
                self._buffer.set_arg(k, memoryview(arr[row]))
            for k, out in enumerate(flat_outs):
                self._buffer.set_res(k, memoryview(out[row]))
            self._eval()
        for out, a in zip(flat_outs, info.outputs, strict=True):
            bad = np.flatnonzero(~np.isfinite(out.reshape(-1)))
            if bad.size:
                raise FloatingPointError(f"{info.name}: {a.name} is not finite for finite inputs (configuration "
                                         f"{int(bad[0]) // out.shape[1]}): {info.non_finite_hint}")
        outs = [(out if cols == 1 else np.ascontiguousarray(out.reshape(count0, cols, out.shape[1] // cols)
                                                           .transpose(0, 2, 1)))
                .reshape(count0, *a.shape) for out, a, cols in zip(flat_outs, info.outputs, self._columns_out,
                                                                   strict=True)]
        # out[0, ...]: a 0-d array for a scalar output, as the C backend returns (out[0] is a numpy scalar)
        results = [out if batched0 else out[0, ...] for out in outs]
        return results[0] if len(results) == 1 else tuple(results)
