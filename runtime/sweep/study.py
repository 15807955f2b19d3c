"""The study file: which robot, which seams, what to vary and how; and its variants.

A study file is TOML, read by ``core.tomlfile`` (unknown fields and wrong types are errors naming the field;
nothing in it is evaluated). Paths are relative to the study file::

    name = "welding7-control"        # optional (default: the file's stem); names the output folder
    robot = "welding7"               # a shipped robot or a generated folder; a parametric build
                                     # (welding7_parametric) for model-parameter and payload axes
    seams = "default"                # "default" (the shipped seam) or a seam file
    catalogue = "example"            # motor catalogue: "example" (EXAMPLE entries) or a catalogue file
    control = "default"              # base control file: "default" (the robot's shipped one, else
                                     # sim.ControlConfig's defaults) or a control file
    rates = [5000.0, 166.67]         # [Hz] control rates each variant is executed at (default: physics_rate
                                     # and the report's 166.67 Hz; a control_rate axis replaces them)
    physics_rate = 5000.0            # [Hz] plan and plant integration rate
    margin = 10.0                    # [%] motor margin required (RMS torque, peak torque, speed)
    max_path_error = 0.5             # [mm] pass/fail: tool-path error along the seam, at every rate
    allow_saturation = false         # a run whose torque hit an effort limit fails

    [sampling]
    method = "grid"                  # "grid" (every combination), "random" or "lhs" (Latin hypercube)
    samples = 100                    # random, lhs: how many variants
    seed = 0                         # random, lhs: the draw (same seed, same variants)

    [[axes]]                         # one table per axis
    name = "bandwidth"               # see AXES below, "payload" or a parameter of the parametric build
    values = [2.0, 5.0, 10.0]        # the levels (grid), the choices (random, lhs)
    # or a range: low = 2.0, high = 20.0, levels = 4 (grid only), scale = "log" (default "linear")

Axes (``AXES``): the numeric ``sim.ControlConfig`` fields ``control_rate``, ``bandwidth``, ``zeta``,
``encoder_std``, ``encoder_resolution``, ``disturbance_std``, ``torque_bandwidth``, ``kalman_accel_psd`` and the
noise ``seed`` (whole numbers); ``controller`` and ``kalman`` (choices); ``catalogue`` (catalogue files or
"example"); ``margin`` [%]; ``payload`` [kg], a point mass at the tool frame's origin (parametric builds: folded
into the last link's mass, centre of mass and inertia); and every ``robot.parameters`` name of a parametric build
(link lengths [m], masses [kg], centres of mass [m], inertias [kg·m²], in the manifest's units).

Variants. ``Study.variants()`` lists them in a fixed order with an ``index``; a random variant ``i`` is drawn
from its own generator seeded by ``(seed, i)``, so raising ``samples`` keeps the first variants; a Latin
hypercube depends on ``samples`` (its strata do). Each variant's ``key`` is a hash of everything that decides its
result (the study's fixed settings, the robot's generated code, the seams and catalogue files, its values): a
finished variant is found again by its key when a study resumes, and a changed study redoes only what changed.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import sim
from ..core import manifest as manifest_mod
from ..core import tomlfile
from ..core.robot import find_generated
from ..core.tomlfile import InputError, Number, Table
from ..welding import motors, seams

__all__ = ["AXES", "METHODS", "Axis", "Study", "StudyError", "Variant", "load", "loads"]

METHODS = ("grid", "random", "lhs")
CONTROLS = Path(__file__).resolve().parents[1] / "sim" / "controls"
SHIPPED_SEAM = "default"
SHIPPED_CATALOGUE = "example"
REPORT_RATE = 1000.0 / 6.0  # [Hz] the seed report's control rate (as the demo's)

# name -> unit of the axes that are not model parameters. The control fields are checked as sim.validate_config
# checks them (every value applied to the base control config at load time).
AXES: dict[str, str] = {
    "control_rate": "Hz", "bandwidth": "Hz", "zeta": "1", "encoder_std": "rad", "encoder_resolution": "rad",
    "disturbance_std": "N·m", "torque_bandwidth": "Hz", "kalman_accel_psd": "(rad/s²)² s", "seed": "1",
    "controller": "", "kalman": "", "catalogue": "", "margin": "%", "payload": "kg",
}
_CONTROL_AXES = ("control_rate", "bandwidth", "zeta", "encoder_std", "encoder_resolution", "disturbance_std",
                 "torque_bandwidth", "kalman_accel_psd", "seed", "controller", "kalman")
_CHOICES = {"controller": tuple(sim.CONTROLLERS), "kalman": tuple(sim.KALMAN)}
_TOP_KEYS = ("name", "robot", "seams", "catalogue", "control", "rates", "physics_rate", "margin", "max_path_error",
             "allow_saturation", "sampling", "axes", "description")
_AXIS_KEYS = ("name", "values", "low", "high", "levels", "scale")
MAX_VARIANTS = 1_000_000  # a study larger than this is a mistake in the file (a grid of 10 axes x 10 levels)
MAX_AXES = 32
_RATE = Number("Hz", low=1e-3, high=1e7)
_MARGIN = Number("%", low=0.0, high=100.0)
_ERROR = Number("mm", low=0.0, low_open=True, high=1e6)
_ANY = Number("", bound=1e300)


class StudyError(InputError):
    """A study file is missing, unreadable or invalid: ``file: field.path: expected X, got Y``."""


@dataclass(frozen=True)
class Axis:
    """One axis of a study.

    Attributes:
        name: the axis (``AXES`` or a model parameter); ``unit``: its unit ("" for choices).
        kind: ``control``, ``catalogue``, ``margin``, ``payload`` or ``parameter``.
        values: the levels or choices (numbers or strings), or None for a range.
        low, high: the range (numbers), when no ``values``.
        levels: grid points over the range (grid only).
        scale: ``linear`` or ``log`` (the range is spaced, or drawn, evenly in log).
        integer: the values are whole numbers (``seed``).
    """

    name: str
    unit: str
    kind: str
    values: tuple[Any, ...] | None = None
    low: float | None = None
    high: float | None = None
    levels: int | None = None
    scale: str = "linear"
    integer: bool = False

    @property
    def categorical(self) -> bool:
        """The values are names (choices, catalogue files), not numbers."""
        return self.values is not None and isinstance(self.values[0], str)

    def grid(self) -> tuple[Any, ...]:
        """The grid levels."""
        if self.values is not None:
            return self.values
        assert self.low is not None and self.high is not None and self.levels is not None
        points = (np.geomspace if self.scale == "log" else np.linspace)(self.low, self.high, self.levels)
        return tuple(self._number(x) for x in points)

    def at(self, u: float) -> Any:
        """The value at ``u`` in [0, 1): a choice (``values``) or a point of the range."""
        if self.values is not None:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        assert self.low is not None and self.high is not None
        if self.scale == "log":
            x = math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        else:
            x = self.low + u * (self.high - self.low)
        return self._number(x)

    def _number(self, x: float) -> float | int:
        return round(float(x)) if self.integer else float(x)

    @property
    def label(self) -> str:
        """``bandwidth [Hz]``: for tables and plot axes."""
        return f"{self.name} [{self.unit}]" if self.unit and self.unit != "1" else self.name


@dataclass(frozen=True)
class Variant:
    """One design of a study: ``index`` (its place in the study's order), ``key`` (a hash of everything that
    decides its result), ``values`` (axis name -> value)."""

    index: int
    key: str
    values: dict[str, Any]


@dataclass(frozen=True)
class Study:
    """A study as read from its file, with every path resolved and every input file read.

    Attributes:
        name: the study's name; ``source``: the file (or "<study>").
        robot: what ``load`` takes (a shipped name or an absolute generated folder); ``robot_name``: its name;
            ``parameters``, ``parameter_units``, ``nominal``: a parametric build's parameters (else empty).
        seams_text, seams_source: the seam file's text and name ("default": the shipped seam).
        catalogues: catalogue name -> its text ("example": the shipped EXAMPLE catalogue); the first is the
            study's ``catalogue``.
        control: the base ``sim.ControlConfig``; ``control_source``: where it came from.
        rates: control rates [Hz]; ``physics_rate`` [Hz]; ``margin`` [%]; ``max_path_error`` [mm];
            ``allow_saturation``.
        method, samples, seed: the sampling; ``axes``: the axes.
        fingerprint: a hash of the fixed settings and inputs (part of every variant's key).
    """

    name: str
    source: str
    robot: str
    robot_name: str
    parameters: tuple[str, ...]
    parameter_units: tuple[str, ...]
    nominal: tuple[float, ...]
    seams_text: str
    seams_source: str
    catalogues: dict[str, str]
    control: sim.ControlConfig
    control_source: str
    rates: tuple[float, ...]
    physics_rate: float
    margin: float
    max_path_error: float
    allow_saturation: bool
    method: str
    samples: int
    seed: int
    axes: tuple[Axis, ...]
    fingerprint: str = ""
    description: str = ""
    dof: int = 0
    last_link: dict[str, Any] = field(default_factory=dict)  # the manifest's last link (payload axes)
    tool_xyz: tuple[float, ...] = (0.0, 0.0, 0.0)  # the tool frame's origin in the last link's frame [m]
    _variants: list[Variant] = field(default_factory=list, repr=False, compare=False)

    @property
    def count(self) -> int:
        """How many variants."""
        if self.method == "grid":
            return math.prod(len(a.grid()) for a in self.axes) if self.axes else 1
        return self.samples

    def axis(self, name: str) -> Axis:
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(f"study {self.name}: no axis {name!r} (have: {', '.join(a.name for a in self.axes)})")

    def variants(self) -> list[Variant]:
        """Every variant, in order (cached)."""
        if not self._variants:
            self._variants.extend(Variant(i, self.variant_key(values), values)
                                  for i, values in enumerate(self._values()))
        return list(self._variants)

    def variant_key(self, values: dict[str, Any]) -> str:
        text = json.dumps({"study": self.fingerprint, "values": values}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def _values(self) -> list[dict[str, Any]]:
        names = [a.name for a in self.axes]
        if self.method == "grid":
            return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(a.grid() for a in self.axes))]
        if self.method == "random":
            out = []
            for i in range(self.samples):
                rng = np.random.default_rng([self.seed, i])  # variant i's own draw: independent of `samples`
                out.append({a.name: a.at(float(u)) for a, u in zip(self.axes, rng.random(len(self.axes)),
                                                                  strict=True)})
            return out
        rng = np.random.default_rng(self.seed)
        n = self.samples
        columns = [(rng.permutation(n) + rng.random(n)) / n for _ in self.axes]  # one sample per stratum per axis
        return [{a.name: a.at(float(col[i])) for a, col in zip(self.axes, columns, strict=True)} for i in range(n)]

    def to_dict(self) -> dict[str, Any]:
        """The study as plain data (what the results folder records in ``study.json``)."""
        return {"name": self.name, "source": self.source, "robot": self.robot_name, "seams": self.seams_source,
                "catalogues": list(self.catalogues), "control": self.control_source, "rates_hz": list(self.rates),
                "physics_rate_hz": self.physics_rate, "margin_pct": self.margin,
                "max_path_error_mm": self.max_path_error, "allow_saturation": self.allow_saturation,
                "method": self.method, "samples": self.count, "seed": self.seed, "fingerprint": self.fingerprint,
                "axes": [{"name": a.name, "unit": a.unit, "kind": a.kind, "values": list(a.values) if a.values
                          else None, "low": a.low, "high": a.high, "levels": a.levels, "scale": a.scale}
                         for a in self.axes]}


def _read_text(path: Path, field_name: str, where: str, kind: str) -> str:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise StudyError(where, field_name, f"an existing {kind} file", str(path),
                         detail=f"cannot read the {kind} file {path}: {exc.strerror or exc}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise StudyError(where, field_name, detail=f"{path} is not UTF-8 text") from None


def load(path: str | Path) -> Study:
    """Read and check a study file; every input it names is read and checked too (seams, catalogues, control).

    Raises:
        StudyError: naming the file and the field; errors of the files it names (``SeamError``,
            ``CatalogueError``, ``ControlError``) are raised as they are.
    """
    data, where = tomlfile.read(path, "study", StudyError)
    return parse(data, where, Path(path).resolve().parent, default_name=Path(path).stem)


def loads(text: str, source: str = "<study>", base: str | Path = ".") -> Study:
    """A study from TOML text (paths relative to ``base``)."""
    return parse(tomlfile.parse_text(text, source, StudyError), source, Path(base).resolve(), default_name="study")


def _resolve(base: Path, text: str) -> Path:
    p = Path(text).expanduser()
    return p if p.is_absolute() else base / p


def parse(data: dict[str, Any], where: str, base: Path, default_name: str = "study") -> Study:
    """A study from parsed TOML data; see the module docstring for the fields."""
    top = Table(where, "", data, StudyError)
    top.check_keys(_TOP_KEYS)
    name = top.string("name", default=default_name, max_length=100)
    if not name or not all(ch.isalnum() or ch in "-_." for ch in name) or name.startswith("."):
        raise top.fail("name", "letters, digits, '-', '_' or '.' (it names the output folder)", name)
    description = top.string("description", default="", max_length=2000)

    robot_text = top.string("robot", default="welding7", max_length=4096)
    robot_ref = robot_text if "/" not in robot_text and not robot_text.startswith(".") else str(
        _resolve(base, robot_text))
    try:
        folder = find_generated(robot_ref)
        manifest_bytes, manifest = manifest_mod.read(folder)
    except (FileNotFoundError, manifest_mod.ManifestError) as exc:
        raise StudyError(where, "robot", detail=f"{exc}") from None
    robot_name = str(manifest["robot"])
    params = manifest.get("parameters", [])
    parameters = tuple(str(p["name"]) for p in params)
    units = tuple(str(p["unit"]) for p in params)
    nominal = tuple(float(p["value"]) for p in params)

    seams_text = top.string("seams", default=SHIPPED_SEAM, max_length=4096)
    seam_path = seams.DEFAULT_SEAM_FILE if seams_text == SHIPPED_SEAM else _resolve(base, seams_text)
    seam_source = _read_text(seam_path, "seams", where, "seam")
    seams.loads(seam_source, seam_path.name)  # a bad seam file fails here, naming its own field

    def catalogue(field_name: str, text: str) -> tuple[str, str]:
        if text == SHIPPED_CATALOGUE:
            content = _read_text(motors.EXAMPLE_CATALOGUE, field_name, where, "catalogue")
        else:
            content = _read_text(_resolve(base, text), field_name, where, "catalogue")
        motors.parse_catalogue(tomlfile.parse_text(content, text, motors.CatalogueError), text)
        return text, content

    catalogues = dict([catalogue("catalogue", top.string("catalogue", default=SHIPPED_CATALOGUE,
                                                          max_length=4096))])

    control_text = top.string("control", default="default", max_length=4096)
    if control_text == "default":
        shipped = CONTROLS / f"{robot_name.removesuffix('_parametric')}.toml"
        control = sim.load_control(shipped) if shipped.exists() else sim.ControlConfig()
        control_source = shipped.name if shipped.exists() else "sim.ControlConfig defaults"
    else:
        control = sim.load_control(_resolve(base, control_text))
        control_source = control_text

    physics_rate = top.number("physics_rate", _RATE, 5000.0)
    # default: the demo's pair, the physics rate and the seed report's 166.67 Hz (Ts = 6 ms)
    rates = top.vector("rates", None, _RATE, tuple(dict.fromkeys(r for r in (physics_rate, REPORT_RATE)
                                                                  if r <= physics_rate)))
    if not rates:
        raise top.fail("rates", "at least one control rate [Hz]", [])
    for k, r in enumerate(rates):
        if r > physics_rate:
            raise top.fail(f"rates[{k}]", f"a rate at most physics_rate ({physics_rate:g} Hz)", r)
    margin = top.number("margin", _MARGIN, motors.DEFAULT_MARGIN)
    if margin >= 100.0:
        raise top.fail("margin", "a percentage in [0, 100)", margin)
    max_path_error = top.number("max_path_error", _ERROR, 1.0)
    allow_saturation = data.get("allow_saturation", False)
    if not isinstance(allow_saturation, bool):
        raise top.fail("allow_saturation", "true or false", allow_saturation)

    sampling = top.sub("sampling") or Table(where, "sampling", {}, StudyError)
    sampling.check_keys(("method", "samples", "seed"))
    method = sampling.string("method", METHODS, "grid")
    samples = _whole(sampling, "samples", 1, MAX_VARIANTS, None)
    seed = _whole(sampling, "seed", 0, 2**63 - 1, 0)
    if method != "grid" and samples is None:
        raise sampling.error("samples", f"missing; expected the number of variants for method {method!r}")
    if method == "grid" and samples is not None:
        raise sampling.error("samples", "a grid has every combination of the axes' levels: give no samples "
                                        "(or use method = \"random\" or \"lhs\")")

    axes: list[Axis] = []
    for table in top.tables("axes", most=MAX_AXES):
        axes.append(_axis(table, method, parameters, units, control, base, catalogues, catalogue))
    names = [a.name for a in axes]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise StudyError(where, f"axes[{i}].name", detail=f"axis {n!r} is given twice")
    if method == "grid":
        count = math.prod(len(a.grid()) for a in axes) if axes else 1
        if count > MAX_VARIANTS:
            raise StudyError(where, "axes", f"at most {MAX_VARIANTS:,} grid points", count)

    fixed = {"robot": robot_name, "code": hashlib.sha256(manifest_bytes).hexdigest(),
             "seams": hashlib.sha256(seam_source.encode()).hexdigest(),
             "catalogues": {k: hashlib.sha256(v.encode()).hexdigest() for k, v in catalogues.items()},
             "study_catalogue": next(iter(catalogues)), "control": repr(control), "rates": list(rates),
             "physics_rate": physics_rate, "margin": margin, "max_path_error": max_path_error,
             "allow_saturation": allow_saturation}
    fingerprint = hashlib.sha256(json.dumps(fixed, sort_keys=True).encode()).hexdigest()[:16]
    return Study(name=name, source=where, robot=robot_ref, robot_name=robot_name, parameters=parameters,
                 parameter_units=units, nominal=nominal, seams_text=seam_source, seams_source=seam_path.name,
                 catalogues=catalogues, control=control, control_source=control_source, rates=tuple(rates),
                 physics_rate=physics_rate, margin=margin, max_path_error=max_path_error,
                 allow_saturation=allow_saturation, method=method, samples=samples or 0, seed=seed,
                 axes=tuple(axes), fingerprint=fingerprint, description=description,
                 dof=int(manifest["dof"]), last_link=dict(manifest["model"]["joints"][-1]["link"]),
                 tool_xyz=tuple(float(x) for x in manifest["model"].get("tool", {}).get("xyz", (0.0, 0.0, 0.0))))


def _whole(table: Table, key: str, low: int, high: int, default: int | None) -> int | None:
    if not table.has(key):
        return default
    value = table.table[key]
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise table.fail(key, f"a whole number in [{low}, {high:,}]", value)
    return value


def _axis(table: Table, method: str, parameters: Sequence[str], units: Sequence[str], control: sim.ControlConfig,
          base: Path, catalogues: dict[str, str], catalogue: Any) -> Axis:
    table.check_keys(_AXIS_KEYS)
    name = table.string("name", max_length=200)
    if name in AXES:
        unit = AXES[name]
        kind = ("control" if name in _CONTROL_AXES else name)
    elif name in parameters:
        unit, kind = units[list(parameters).index(name)], "parameter"
    else:
        extra = (f"; or a parameter of this parametric build: {', '.join(parameters)}" if parameters else
                 "; model parameters need a parametric build (robot = \"welding7_parametric\")")
        raise table.error("name", f"unknown axis {name!r}; expected one of {', '.join(AXES)}{extra}")
    if name == "payload" and not any(p.endswith("_mass") for p in parameters):
        raise table.error("name", "a payload axis needs a parametric build with the last link's mass and centre "
                                  "of mass as parameters (robot = \"welding7_parametric\")")
    integer = name == "seed"
    choices = _CHOICES.get(name)
    has_values, has_range = table.has("values"), table.has("low") or table.has("high")
    if has_values == has_range:
        raise table.error("", "expected either values = [...] or low = ..., high = ... (a range)")
    values: tuple[Any, ...] | None = None
    low = high = None
    levels = None
    scale = table.string("scale", ("linear", "log"), "linear")
    if has_values:
        raw = table.table["values"]
        if not isinstance(raw, list) or not raw:
            raise table.fail("values", "a non-empty array", raw)
        if len(raw) > 10_000:
            raise table.fail("values", "at most 10,000 values", f"{len(raw)} values")
        if choices is not None or name == "catalogue":
            out = []
            for k, v in enumerate(raw):
                if not isinstance(v, str):
                    raise table.fail(f"values[{k}]", "a string" + (f", one of {', '.join(choices)}" if choices
                                                                   else " (a catalogue file or \"example\")"), v)
                if choices is not None and v not in choices:
                    raise table.fail(f"values[{k}]", f"one of {', '.join(choices)}", v)
                if name == "catalogue" and v not in catalogues:
                    key, content = catalogue(f"{table.where('values')}[{k}]", v)
                    catalogues[key] = content
                out.append(v)
            values = tuple(out)
        else:
            values = tuple(_number(table, f"values[{k}]", v, name, unit, kind, integer) for k, v in enumerate(raw))
        if len(set(values)) != len(values):
            raise table.fail("values", "distinct values", raw)
        if table.has("levels") or table.has("scale"):
            raise table.error("levels" if table.has("levels") else "scale", "only with a range (low, high)")
    else:
        if choices is not None or name == "catalogue":
            raise table.error("", f"axis {name!r} takes values = [...], not a range")
        if not (table.has("low") and table.has("high")):
            raise table.error("high" if table.has("low") else "low", "missing; a range needs both low and high")
        low = _number(table, "low", table.table["low"], name, unit, kind, integer)
        high = _number(table, "high", table.table["high"], name, unit, kind, integer)
        if not high > low:
            raise table.fail("high", f"a number above low ({low:g})", high)
        if scale == "log" and low <= 0:
            raise table.fail("low", "a positive number for scale = \"log\"", low)
        if method == "grid":
            levels = _whole(table, "levels", 2, 10_000, None)
            if levels is None:
                raise table.error("levels", "missing; a range on a grid needs levels = N (points from low to high)")
        elif table.has("levels"):
            raise table.error("levels", f"only on a grid (method {method!r} draws from the range)")
    if kind == "control":
        for k, v in enumerate(values if values is not None else (low, high)):
            at = f"values[{k}]" if values is not None else ("low", "high")[k]
            try:
                sim.validate_config(control.with_(**{name: v}), "ControlConfig")
            except sim.ControlError as exc:
                if name == "control_rate" and exc.field == "physics_rate":
                    continue  # control rates are set to a divisor of physics_rate per variant
                raise table.error(at, exc.detail or str(exc)) from None
    return Axis(name=name, unit=unit, kind=kind, values=values, low=low, high=high, levels=levels, scale=scale,
                integer=integer)


def _number(table: Table, key: str, value: Any, name: str, unit: str, kind: str, integer: bool) -> Any:
    if integer:
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**53:
            raise table.fail(key, "a whole number >= 0 (below 2^53)", value)
        return int(value)
    if kind == "parameter" and unit == "m":
        spec = Number(unit, bound=1e3)  # lengths and centres of mass may be negative
    elif kind in ("parameter", "payload"):
        spec = Number(unit, bound=1e6, low=0.0)  # masses and inertias
    elif kind == "margin":
        spec = Number("%", low=0.0, high=100.0)
    else:
        spec = _ANY  # control fields: sim.validate_config checks them
    x = table.check_number(key, value, spec)
    if kind == "margin" and x >= 100.0:
        raise table.fail(key, "a percentage in [0, 100)", value)
    return x
