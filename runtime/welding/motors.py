"""Motor sizing: which motor and gear ratio each joint needs along a task.

    import armgen.runtime as rt
    from armgen.runtime import motors, sim

    robot = rt.load("welding7")
    t, q, qd, qdd = sim.smooth_reference(robot, 10.0, 1000.0, q_home)   # or a plan's arrays, any rate
    result = motors.size(robot, (t, q, qd, qdd), motors.example_catalogue())  # EXAMPLE entries, not products
    # also: motors.size(robot, sim_result, "my_catalogue.toml", min_margin=20)
    print(result.to_markdown()); text = result.to_json()
    result.joint("q2").chosen        # Candidate: motor, ratio, peak/RMS torque, speed, power, margins

The model
---------
For joint j along the trajectory (t, q, q̇, q̈), the **load torque** is the
robot's inverse dynamics with the model's own rotor armature taken out::

    τ_load = inverse_dynamics(q, q̇, q̈)_j − N_model² · J_model · q̈_j     [N·m]

For a model without drive data (welding7) the second term is zero and τ_load is
the rigid-body torque (plus nothing); a model's joint friction (viscous,
Coulomb) stays in τ_load, since the motor has to overcome it. The candidate
motor replaces the model's drive: for a motor with rotor inertia J [kg·m²]
behind a gearbox of ratio N (motor turns per joint turn) and efficiency η,

    ω_m = N · q̇_j                                   motor speed [rad/s]
    τ_m = τ_load / (N · η) + J · N · q̈_j            motor shaft torque [N·m]

i.e. on the joint side N · τ_m = τ_load / η + N² · J · q̈_j: the rotor's
inertia reflected through the gearbox, the model's ``gear_ratio² ·
rotor_inertia``. Dividing by η for every sign of the power flow is the
conservative choice (a back-driven gearbox would need τ_load · η / N). Rotor
gyroscopic coupling between joints is neglected (the usual diagonal armature).

Per candidate (motor, ratio): peak |τ_m|, the RMS of τ_m over the whole task
time (√(∫ τ_m² dt / T), trapezoidal rule, so uneven sampling is weighted by
time; append rest samples to the trajectory to include dwell time), peak
|ω_m| and peak mechanical power |τ_m · ω_m| [W]. It **passes** when

    RMS τ_m ≤ rated torque,   peak |τ_m| ≤ peak torque,   peak |ω_m| ≤ max speed

and each margin is ``(capacity − demand) / capacity · 100 %`` (100 %: no load,
0 %: exactly at the limit, negative: exceeded). The chosen candidate of a joint
is the **smallest** that passes: the lowest rated torque, then the lowest
ratio (least reflected inertia, most speed reserve), then the name. A joint
that nothing fits reports FAIL with the closest candidate (the one whose worst
margin is largest) and what it misses by.

Not modelled: the motor's torque-speed envelope (peak torque available at every
speed), the gearbox's own output torque rating, the motors' masses loading the
links before them (``mass`` is reported only), duty-cycle dwell outside the
trajectory. Prismatic joints work the same way with τ in N, q̇ in m/s and the
ratio N in rad/m.

Accelerations
-------------
If q̈ (or q̇) is not given, it is computed from the samples with
``numpy.gradient(·, t, edge_order=2)``: second-order central differences inside
(uneven spacing handled), second-order one-sided differences at both ends;
the error is O(Δt²) on smooth motion, but differentiation amplifies noise
(≈ 1/Δt² for q̈ from q), so differentiate the true or filtered state, not raw
encoder readings. ``Trajectory.from_sim(result)`` takes a SimResult's true
state (q, q̇) and differentiates q̇; ``source="reference"`` takes its reference
(q_ref, q̇_ref, q̈_ref) as it is.

Catalogues
----------
A TOML file of ``[[motors]]`` tables; the schema is documented at the top of
the shipped ``catalogues/example_servos.toml`` (rated and peak torque [N·m],
max speed [rpm], rotor inertia [kg·m²], gear ratios, optional gearbox
efficiency and mass). ``load_catalogue`` validates every field and never
evaluates anything in the file; errors name the file, the field path, what was
expected and what was found::

    CatalogueError: catalogue.toml: motors[2].peak_torque: expected a number [N·m], got "12Nm"
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core import tomlfile
from ..core.robot import Robot
from ..core.tomlfile import InputError, Number, Table
from ..sim import SimResult

RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
DEFAULT_MARGIN = 10.0  # [%] of rated torque, peak torque and max speed kept in reserve unless told otherwise
CATALOGUES = Path(__file__).resolve().parent / "catalogues"
EXAMPLE_CATALOGUE = CATALOGUES / "example_servos.toml"

_TOP_KEYS = ("description", "motors")
_MOTOR_KEYS = ("name", "notes", "rated_torque", "peak_torque", "max_speed", "rotor_inertia", "gear_ratios",
               "gearbox_efficiency", "mass")


# Sane ranges of the catalogue's numbers, in the file's units: far outside any servo datasheet, and each keeps
# τ / (N η), N q̇ and the margins finite and non-zero (a max_speed of 5e-324 rpm was 0 rad/s after the unit
# conversion and divided by zero).
_RANGES: dict[str, tuple[float, float]] = {
    "rated_torque": (1e-6, 1e6),  # [N·m] at the motor shaft: a µN·m micro motor to a 1 MN·m direct drive
    "peak_torque": (1e-6, 1e6),
    "max_speed": (1e-3, 1e6),  # [rpm]: the fastest spindles run ~1e5 rpm
    "rotor_inertia": (1e-12, 1e3),  # [kg·m²]
    "gear_ratios": (1e-3, 1e6),  # [1] or, prismatic, [rad/m] = 2π / lead: a 6 µm lead is 1e6
    "gearbox_efficiency": (0.01, 1.0),  # below 1 % nothing is a gearbox
    "mass": (1e-6, 1e5),  # [kg]
}


class CatalogueError(InputError):
    """A motor catalogue file is missing, unreadable or invalid: ``file: field.path: expected X, got Y``
    (``tomlfile.InputError``)."""


# ---------------------------------------------------------------------------
# Catalogue


@dataclass(frozen=True)
class Motor:
    """One catalogue entry: a motor with a family of gear ratios.

    Attributes:
        name: unique name in its catalogue.
        rated_torque: continuous torque at the motor shaft [N·m].
        peak_torque: peak torque at the motor shaft [N·m], >= rated_torque.
        max_speed: maximum motor speed [rad/s] (the file gives rpm; see ``max_speed_rpm``).
        rotor_inertia: rotor (plus gearbox input) inertia [kg·m²].
        gear_ratios: available reductions N, ascending (motor turns per joint turn; rad/m for prismatic).
        gearbox_efficiency: η in (0, 1] for all of this entry's ratios.
        mass: motor + gearbox [kg], or None.
        notes: free text from the file.
    """

    name: str
    rated_torque: float
    peak_torque: float
    max_speed: float
    rotor_inertia: float
    gear_ratios: tuple[float, ...]
    gearbox_efficiency: float = 1.0
    mass: float | None = None
    notes: str = ""

    @property
    def max_speed_rpm(self) -> float:
        """Maximum motor speed [rpm]."""
        return self.max_speed / RPM

    def to_dict(self) -> dict[str, Any]:
        """The entry in the file's units (max speed in rpm)."""
        return {"name": self.name, "rated_torque_Nm": self.rated_torque, "peak_torque_Nm": self.peak_torque,
                "max_speed_rpm": self.max_speed_rpm, "rotor_inertia_kgm2": self.rotor_inertia,
                "gear_ratios": list(self.gear_ratios), "gearbox_efficiency": self.gearbox_efficiency,
                "mass_kg": self.mass, "notes": self.notes}


@dataclass(frozen=True)
class Catalogue:
    """A validated motor catalogue: ``source`` (the file name), ``description`` and ``motors`` in file order."""

    source: str
    description: str
    motors: tuple[Motor, ...]

    def __iter__(self) -> Iterator[Motor]:
        return iter(self.motors)

    def __len__(self) -> int:
        return len(self.motors)

    def __getitem__(self, name: str) -> Motor:
        for motor in self.motors:
            if motor.name == name:
                return motor
        raise KeyError(f"{self.source}: no motor named {name!r} (have: {', '.join(self.names)})")

    @property
    def names(self) -> list[str]:
        """The motor names, in file order."""
        return [m.name for m in self.motors]


_show = tomlfile.show


class _Fields(Table):
    """One catalogue table: positive numbers, then their sane range (``_RANGES``)."""

    def in_range(self, key: str, value: float, field: str, unit: str) -> float:
        """``value`` (already a positive number) within ``_RANGES[field]``."""
        lo, hi = _RANGES[field]
        return self.check_number(key, value, Number(unit, low=lo, high=hi))

    def positive(self, key: str, unit: str, default: float | None = None, *, required: bool = True,
                 ranged: bool = True) -> float | None:
        value = self.number(key, Number(unit, low=0.0, low_open=True, allow_subnormal=True),
                            tomlfile.REQUIRED if required else default)
        return self.in_range(key, value, key, unit) if ranged and value is not None else value


def _parse_motor(fields: _Fields) -> Motor:
    fields.check_keys(_MOTOR_KEYS)
    name = fields.string("name")
    if not name.strip():
        raise fields.error("name", f"expected a non-empty name, got {_show(name)}")
    rated = fields.positive("rated_torque", "N·m")
    peak = fields.positive("peak_torque", "N·m")
    assert rated is not None and peak is not None
    if peak < rated:
        raise fields.error("peak_torque", f"expected a peak torque >= rated_torque ({rated:g} N·m), got {peak:g}")
    max_speed = fields.positive("max_speed", "rpm")
    inertia = fields.positive("rotor_inertia", "kg·m²")
    assert max_speed is not None and inertia is not None
    if "gear_ratios" not in fields.table:
        raise fields.error("gear_ratios", "missing; expected a non-empty array of positive gear ratios")
    raw = fields.table["gear_ratios"]
    if not isinstance(raw, list):
        raise fields.error("gear_ratios", f"expected an array of positive gear ratios, got {_show(raw)}")
    if not raw:
        raise fields.error("gear_ratios", "expected a non-empty array of positive gear ratios, got []")
    ratios: list[float] = []
    for k, value in enumerate(raw):
        ratio = fields.check_number(f"gear_ratios[{k}]", value, Number("motor turns per joint turn",
                                                                        allow_subnormal=True))
        if ratio <= 0:
            raise fields.error(f"gear_ratios[{k}]", f"expected a positive gear ratio, got {_show(value)}")
        fields.in_range(f"gear_ratios[{k}]", ratio, "gear_ratios", "motor turns per joint turn")
        if ratio in ratios:
            raise fields.error(f"gear_ratios[{k}]", f"duplicate gear ratio {ratio:g} "
                                                    f"(also gear_ratios[{ratios.index(ratio)}])")
        ratios.append(ratio)
    efficiency = fields.positive("gearbox_efficiency", "1, in (0, 1]", 1.0, required=False, ranged=False)
    assert efficiency is not None
    if efficiency > 1.0:
        raise fields.error("gearbox_efficiency", f"expected an efficiency in (0, 1], got {efficiency:g}")
    if efficiency < _RANGES["gearbox_efficiency"][0]:
        raise fields.error("gearbox_efficiency", f"expected an efficiency of at least "
                                                 f"{_RANGES['gearbox_efficiency'][0]:g}, got {efficiency:g}")
    mass = fields.positive("mass", "kg", None, required=False)
    return Motor(name=name, rated_torque=rated, peak_torque=peak, max_speed=max_speed * RPM,
                 rotor_inertia=inertia, gear_ratios=tuple(sorted(ratios)), gearbox_efficiency=efficiency,
                 mass=mass, notes=fields.string("notes", default=""))


def parse_catalogue(data: Mapping[str, Any], source: str = "<catalogue>") -> Catalogue:
    """Validate already-parsed TOML data (see ``load_catalogue``).

    Raises:
        CatalogueError: naming ``source``, the field path, what was expected and what was found.
    """
    top = _Fields(source, "", data, CatalogueError)
    top.check_keys(_TOP_KEYS)
    tables = top.tables("motors", required=True)
    motors: list[Motor] = []
    for fields in tables:
        motor = _parse_motor(fields)
        for k, other in enumerate(motors):
            if other.name == motor.name:
                raise fields.error("name", f"expected a unique name, got {_show(motor.name)} "
                                           f"(also motors[{k}].name)")
        motors.append(motor)
    return Catalogue(source=source, description=top.string("description", default=""), motors=tuple(motors))


def load_catalogue(path: str | Path) -> Catalogue:
    """Read and validate a motor catalogue file (TOML; schema in ``catalogues/example_servos.toml``).

    The file is parsed as TOML data only: nothing in it is evaluated.

    Raises:
        CatalogueError: no such file, not UTF-8, not TOML, or a field is missing, of the wrong type, out of
            range (non-positive, peak < rated, efficiency > 1), an empty or repeated ratio list, a duplicate
            name or an unknown field; the message names the file and the field path.
    """
    data, source = tomlfile.read(path, "catalogue", CatalogueError)
    return parse_catalogue(data, source)


def example_catalogue() -> Catalogue:
    """The shipped ``catalogues/example_servos.toml``: invented EXAMPLE entries, not real products."""
    return load_catalogue(EXAMPLE_CATALOGUE)


# ---------------------------------------------------------------------------
# Trajectory


def _check_times(t: np.ndarray, where: str) -> None:
    if t.ndim != 1 or t.size < 3:
        raise ValueError(f"{where}: t has shape {t.shape}, expected (K,) with K >= 3 samples [s]")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{where}: t has non-finite values")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise ValueError(f"{where}: t must increase strictly, but t[{k + 1}] = {t[k + 1]:g} s "
                         f"<= t[{k}] = {t[k]:g} s")


@dataclass(frozen=True)
class Trajectory:
    """A joint trajectory: ``t`` (K,) [s]; ``q``, ``qd``, ``qdd`` (K, n) [rad, rad/s, rad/s² or m, m/s, m/s²].

    ``differentiated`` names what was computed from the samples (``"qd"``, ``"qdd"``) rather than given.
    ``tau`` (K, n) [N·m or N]: the joint torques actually applied (a controller's commanded torque), or None:
    the joint torque is the inverse dynamics of (q, q̇, q̈) (see ``load_torque``).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    differentiated: tuple[str, ...] = ()
    source: str = "arrays"
    tau: np.ndarray | None = None

    @classmethod
    def from_arrays(cls, t: Any, q: Any, qd: Any | None = None, qdd: Any | None = None, *,
                    source: str = "arrays", tau: Any | None = None) -> Trajectory:
        """Samples at any (strictly increasing, possibly uneven) times.

        Args:
            t: (K,) sample times [s], K >= 3.
            q: (K, n) joint positions [rad or m].
            qd: (K, n) joint speeds, or None: ``numpy.gradient(q, t, edge_order=2)``.
            qdd: (K, n) joint accelerations, or None: ``numpy.gradient(qd, t, edge_order=2)``.
            source: a label for reports.
            tau: (K, n) joint torques as applied (e.g. a controller's commanded torque) [N·m or N], or None:
                the inverse dynamics of the motion.

        Raises:
            ValueError: wrong shapes, non-finite values, or times not strictly increasing.
        """
        where = "motors.Trajectory"
        t = np.asarray(t, dtype=float)
        _check_times(t, where)
        arrays: dict[str, np.ndarray] = {}
        for name, value in (("q", q), ("qd", qd), ("qdd", qdd), ("tau", tau)):
            if value is None:
                continue
            a = np.asarray(value, dtype=float)
            if a.ndim == 1:
                a = a[:, None]
            if a.ndim != 2 or a.shape[0] != t.size:
                raise ValueError(f"{where}: {name} has shape {np.shape(value)}, expected ({t.size}, n) like t")
            if name != "q" and a.shape != arrays["q"].shape:
                raise ValueError(f"{where}: {name} has shape {a.shape}, expected {arrays['q'].shape} like q")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{where}: {name} has non-finite values")
            arrays[name] = a
        derived: list[str] = []
        if "qd" not in arrays:
            arrays["qd"] = np.gradient(arrays["q"], t, axis=0, edge_order=2)
            derived.append("qd")
        if "qdd" not in arrays:
            arrays["qdd"] = np.gradient(arrays["qd"], t, axis=0, edge_order=2)
            derived.append("qdd")
        return cls(t, arrays["q"], arrays["qd"], arrays["qdd"], tuple(derived), source, arrays.get("tau"))

    @classmethod
    def from_sim(cls, result: SimResult, source: str = "state", *, allow_failed: bool = False) -> Trajectory:
        """A simulation run's motion at its control instants.

        Args:
            result: a ``sim.SimResult``.
            source: ``"state"``: the true state q, q̇, with q̈ from differentiating q̇ (see the module
                docstring), joint torque by inverse dynamics; ``"commanded"``: the same motion with the torque
                the controller commanded (``result.tau``, after saturation: what the drives must deliver);
                ``"reference"``: q_ref, q̇_ref, q̈_ref as given, inverse dynamics.
            allow_failed: size the partial run of a simulation that diverged or left its limits.

        Raises:
            ValueError: unknown source, or the run failed and ``allow_failed`` is False.
        """
        if source not in ("state", "commanded", "reference"):
            raise ValueError(f"motors.Trajectory.from_sim: source must be 'state', 'commanded' or 'reference', "
                             f"got {source!r}")
        if result.status != "ok" and not allow_failed:
            raise ValueError(f"motors.Trajectory.from_sim: the simulation {result.status} at t = "
                             f"{result.failed_at} s (joint {(result.failed_joint or 0) + 1}); sizing a failed run "
                             f"is meaningless (pass allow_failed=True to size its first part)")
        if source == "state":
            return cls.from_arrays(result.t, result.q, result.qd, source="simulation state")
        if source == "commanded":
            return cls.from_arrays(result.t, result.q, result.qd, source="commanded torque", tau=result.tau)
        return cls.from_arrays(result.t, result.q_ref, result.qd_ref, result.qdd_ref, source="simulation reference")

    @property
    def duration(self) -> float:
        """t[-1] − t[0] [s]."""
        return float(self.t[-1] - self.t[0])


def _as_trajectory(trajectory: Trajectory | SimResult | Sequence[Any]) -> Trajectory:
    if isinstance(trajectory, Trajectory):
        return trajectory
    if isinstance(trajectory, SimResult):
        return Trajectory.from_sim(trajectory)
    if isinstance(trajectory, (tuple, list)) and 2 <= len(trajectory) <= 4:
        return Trajectory.from_arrays(*trajectory)
    raise TypeError(f"motors.size: trajectory must be a Trajectory, a sim.SimResult or a tuple (t, q[, qd[, qdd]]), "
                    f"got {type(trajectory).__name__}")


# ---------------------------------------------------------------------------
# Sizing


def _trapezoid_mean_square(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """∫ y² dt / T along the last axis (trapezoidal rule)."""
    y2 = y * y
    dt = np.diff(t)
    return (0.5 * (y2[..., 1:] + y2[..., :-1]) * dt).sum(axis=-1) / (t[-1] - t[0])


def _margin(capacity: float, demand: float) -> float:
    """(capacity − demand) / capacity [%]."""
    return (capacity - demand) / capacity * 100.0


@dataclass(frozen=True)
class Candidate:
    """One motor at one gear ratio on one joint; torques at the motor shaft.

    Attributes:
        motor: the catalogue entry.
        ratio: the gear ratio N.
        peak_torque: max |τ_m| [N·m].
        rms_torque: RMS of τ_m over the task time [N·m].
        peak_speed: max |ω_m| = N · max |q̇| [rad/s].
        peak_power: max |τ_m · ω_m| at the motor shaft [W].
        rms_margin, peak_margin, speed_margin: (capacity − demand) / capacity [%] against the rated
            torque, the peak torque and the max speed; negative: exceeded.
        required_margin: the design margin each of the three must reach to pass [%] (``size(min_margin=)``).
    """

    motor: Motor
    ratio: float
    peak_torque: float
    rms_torque: float
    peak_speed: float
    peak_power: float
    rms_margin: float
    peak_margin: float
    speed_margin: float
    required_margin: float = 0.0

    @property
    def passes(self) -> bool:
        """RMS ≤ rated, peak ≤ peak and speed ≤ max speed, each with at least ``required_margin`` to spare."""
        return self.worst_margin >= self.required_margin

    @property
    def worst_margin(self) -> float:
        """The smallest of the three margins [%]."""
        return min(self.rms_margin, self.peak_margin, self.speed_margin)

    @property
    def peak_speed_rpm(self) -> float:
        """Peak motor speed [rpm]."""
        return self.peak_speed / RPM

    @property
    def label(self) -> str:
        """``"EXAMPLE-S400 × 100"``."""
        return f"{self.motor.name} × {self.ratio:g}"

    @property
    def failures(self) -> list[str]:
        """What it misses, in words (empty when it passes)."""
        m = self.motor
        checks = (
            ("RMS torque", self.rms_margin, f"{self.rms_torque:.4g} N·m", "rated", f"{m.rated_torque:.4g} N·m"),
            ("peak torque", self.peak_margin, f"{self.peak_torque:.4g} N·m", "peak", f"{m.peak_torque:.4g} N·m"),
            ("speed", self.speed_margin, f"{self.peak_speed_rpm:.4g} rpm", "max", f"{m.max_speed_rpm:.4g} rpm"),
        )
        out = []
        for what, margin, demand, limit, capacity in checks:
            if margin < 0:
                out.append(f"{what} {demand} > {limit} {capacity} (margin {margin:.1f} %)")
            elif margin < self.required_margin:
                out.append(f"{what} {demand} within {limit} {capacity} but margin {margin:.1f} % < required "
                           f"{self.required_margin:g} %")
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"motor": self.motor.name, "ratio": self.ratio, "peak_torque_Nm": self.peak_torque,
                "rms_torque_Nm": self.rms_torque, "peak_speed_rpm": self.peak_speed_rpm,
                "peak_power_W": self.peak_power, "rms_margin_pct": self.rms_margin,
                "peak_margin_pct": self.peak_margin, "speed_margin_pct": self.speed_margin,
                "required_margin_pct": self.required_margin, "passes": self.passes, "failures": self.failures}


@dataclass(frozen=True)
class JointSizing:
    """The demand of one joint and every candidate for it.

    Attributes:
        index: 0-based joint index; ``name``, ``type``: the robot's.
        peak_torque, rms_torque: max |τ_load| and its RMS over the task time, joint side [N·m or N].
        peak_speed: max |q̇| [rad/s or m/s]; ``peak_acceleration``: max |q̈| [rad/s² or m/s²].
        peak_power: max |τ_load · q̇| at the joint [W].
        velocity_limit, effort_limit: the model's joint limits (inf where it gives none).
        candidates: every (motor, ratio), in selection order (rated torque, ratio, name).
        chosen: the first that passes, or None.
        closest: ``chosen``, or the candidate with the largest worst margin when none passes.
    """

    index: int
    name: str
    type: str
    peak_torque: float
    rms_torque: float
    peak_speed: float
    peak_acceleration: float
    peak_power: float
    velocity_limit: float
    effort_limit: float
    candidates: tuple[Candidate, ...]
    chosen: Candidate | None
    closest: Candidate

    @property
    def ok(self) -> bool:
        """A catalogue motor and ratio fit this joint."""
        return self.chosen is not None

    @property
    def limit_notes(self) -> list[str]:
        """Where the trajectory itself exceeds the model's joint limits (informational)."""
        unit = "rad/s" if self.type == "revolute" else "m/s"
        tunit = "N·m" if self.type == "revolute" else "N"
        notes = []
        if self.peak_speed > self.velocity_limit:
            notes.append(f"{self.name}: peak speed {self.peak_speed:.4g} {unit} exceeds the model's velocity limit "
                         f"{self.velocity_limit:.4g} {unit}")
        if self.peak_torque > self.effort_limit:
            notes.append(f"{self.name}: peak torque {self.peak_torque:.4g} {tunit} exceeds the model's effort limit "
                         f"{self.effort_limit:.4g} {tunit}")
        return notes

    def to_dict(self, candidates: bool = True) -> dict[str, Any]:
        def finite(x: float) -> float | None:
            return x if math.isfinite(x) else None

        out: dict[str, Any] = {
            "joint": self.name, "index": self.index, "type": self.type,
            "peak_torque": self.peak_torque, "rms_torque": self.rms_torque, "peak_speed": self.peak_speed,
            "peak_acceleration": self.peak_acceleration, "peak_power_W": self.peak_power,
            "velocity_limit": finite(self.velocity_limit), "effort_limit": finite(self.effort_limit),
            "ok": self.ok, "chosen": self.chosen.to_dict() if self.chosen else None,
            "closest": self.closest.to_dict(), "limit_notes": self.limit_notes,
        }
        if candidates:
            out["candidates"] = [c.to_dict() for c in self.candidates]
        return out


@dataclass(frozen=True)
class SizingResult:
    """Motor sizing of a robot along a trajectory (see the module docstring for the model).

    Attributes:
        robot: the robot's name; ``catalogue``: the catalogue's source (file name).
        joints: one ``JointSizing`` per sized joint.
        t: (K,) sample times [s]; ``tau_load``: (K, n) load torque τ_load of every joint [N·m or N].
        model_armature: (n,) the model's N² · J removed from the inverse dynamics [kg·m² or kg].
        trajectory_source: where the motion came from; ``differentiated``: what was computed from samples.
        min_margin: the design margin every check had to keep [%].
    """

    robot: str
    catalogue: str
    joints: tuple[JointSizing, ...]
    t: np.ndarray
    tau_load: np.ndarray
    model_armature: np.ndarray
    trajectory_source: str = "arrays"
    differentiated: tuple[str, ...] = ()
    min_margin: float = 0.0

    @property
    def ok(self) -> bool:
        """Every sized joint has a motor that fits."""
        return all(j.ok for j in self.joints)

    @property
    def failed(self) -> list[str]:
        """Names of the joints that nothing in the catalogue fits."""
        return [j.name for j in self.joints if not j.ok]

    @property
    def duration(self) -> float:
        """Task time t[-1] − t[0] [s]."""
        return float(self.t[-1] - self.t[0])

    def joint(self, name: str | int) -> JointSizing:
        """A joint's sizing by name or 0-based index."""
        for j in self.joints:
            if j.name == name or j.index == name:
                return j
        raise KeyError(f"motors: no sized joint {name!r} (have: {', '.join(j.name for j in self.joints)})")

    def to_markdown(self) -> str:
        """A per-joint table: demand, chosen motor and ratio, motor-side numbers, margins, pass/fail; then notes."""
        lines = [
            f"Motor sizing: {self.robot}, catalogue {self.catalogue}, {self.duration:.4g} s, "
            f"{self.t.size} samples (q̈ {'differentiated' if 'qdd' in self.differentiated else 'given'}, "
            f"{self.trajectory_source}).",
            "",
            "τ_m = τ_load / (N η) + J_rotor N q̈; pass: RMS τ_m ≤ rated, peak |τ_m| ≤ peak, N |q̇| ≤ max speed"
            + (f", each margin ≥ {self.min_margin:g} %" if self.min_margin else "")
            + "; margin = (capacity − demand) / capacity; choice: smallest rated torque, then lowest ratio.",
            "",
        ]
        header = ["joint", "peak τ [N·m]", "RMS τ [N·m]", "peak q̇ [rad/s]", "peak P [W]", "motor × ratio",
                  "motor peak / RMS τ [N·m]", "motor speed [rpm]", "margin RMS / peak / speed [%]", "result"]
        rows = []
        for j in self.joints:
            c = j.closest
            motor = c.label if j.ok else f"none fits (closest {c.label})"
            result = "PASS" if j.ok else "FAIL: " + "; ".join(_short_failure(c))
            rows.append([j.name, _num(j.peak_torque), _num(j.rms_torque), _num(j.peak_speed), _num(j.peak_power),
                         motor, f"{_num(c.peak_torque)} / {_num(c.rms_torque)}", _num(c.peak_speed_rpm),
                         f"{c.rms_margin:.1f} / {c.peak_margin:.1f} / {c.speed_margin:.1f}", result])
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|" + "---|" * len(header))
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        notes = []
        for j in self.joints:
            if not j.ok:
                notes.append(f"**{j.name}: no motor in {self.catalogue} fits.** Closest: {j.closest.label}: "
                             + "; ".join(j.closest.failures) + ".")
        for j in self.joints:
            notes += j.limit_notes
        masses = [j.chosen.motor.mass for j in self.joints if j.chosen is not None]
        if masses and all(m is not None for m in masses):
            notes.append(f"Chosen motors + gearboxes: {sum(masses):.4g} kg in all (catalogue masses; not fed back "
                         f"into the link masses of the model).")
        if any(j.type == "prismatic" for j in self.joints):
            notes.append("Prismatic joints: τ in N, q̇ in m/s, ratio in rad/m.")
        if np.any(self.model_armature):
            notes.append("The model's own rotor armature (N² J) was taken out of the inverse dynamics; "
                         "its joint friction was kept.")
        if notes:
            lines += [""] + [f"- {n}" for n in notes]
        return "\n".join(lines) + "\n"

    def to_dict(self, candidates: bool = True) -> dict[str, Any]:
        """Everything as plain JSON types; ``candidates=False`` leaves out the per-candidate lists."""
        return {
            "robot": self.robot, "catalogue": self.catalogue, "duration_s": self.duration,
            "samples": int(self.t.size), "trajectory_source": self.trajectory_source,
            "differentiated": list(self.differentiated), "min_margin_pct": self.min_margin, "ok": self.ok,
            "failed": self.failed,
            "model": {"motor_torque": "tau_load / (N * eta) + J_rotor * N * qdd",
                      "tau_load": "inverse_dynamics - N_model^2 * J_model * qdd",
                      "rms": "sqrt(trapezoid(tau_m^2, t) / T)",
                      "margin": "(capacity - demand) / capacity * 100",
                      "choice": "passing candidate with the lowest rated torque, then lowest ratio, then name"},
            "units": {"peak_torque": "N·m (N for prismatic joints)", "peak_speed": "rad/s (m/s)",
                      "peak_acceleration": "rad/s² (m/s²)"},
            "joints": [j.to_dict(candidates) for j in self.joints],
        }

    def to_json(self, candidates: bool = True, indent: int | None = 2) -> str:
        """``to_dict`` as JSON text."""
        return json.dumps(self.to_dict(candidates), indent=indent, ensure_ascii=False)


def _num(x: float) -> str:
    return f"{x:.4g}" if math.isfinite(x) else "–"


def _short_failure(c: Candidate) -> list[str]:
    names = (("RMS", c.rms_margin, "rated"), ("peak", c.peak_margin, "peak"), ("speed", c.speed_margin, "max"))
    out = []
    for what, margin, limit in names:
        if margin < 0:
            out.append(f"{what} > {limit}")
        elif margin < c.required_margin:
            out.append(f"{what} margin < {c.required_margin:g} %")
    return out


def model_armature(robot: Robot) -> np.ndarray:
    """The model's reflected rotor inertia ``gear_ratio² · rotor_inertia`` per joint, (n,) [kg·m² or kg].

    Zero for a model without drive data (welding7).
    """
    out = np.zeros(robot.dof)
    for i, joint in enumerate(robot.manifest["model"]["joints"]):
        drive = joint.get("drive") or {}
        out[i] = float(drive.get("gear_ratio", 1.0)) ** 2 * float(drive.get("rotor_inertia", 0.0))
    return out


def load_torque(robot: Robot, trajectory: Trajectory) -> np.ndarray:
    """τ_load = τ − N_model² J_model q̈, shape (K, n) [N·m or N], with τ the trajectory's applied torque
    (``Trajectory.tau``, e.g. commanded by a controller) or else inverse_dynamics(q, q̇, q̈)."""
    if trajectory.tau is not None:
        return trajectory.tau - model_armature(robot) * trajectory.qdd
    tau = np.asarray(robot.inverse_dynamics(trajectory.q, trajectory.qd, trajectory.qdd), dtype=float)
    return tau - model_armature(robot) * trajectory.qdd


def evaluate(motor: Motor, ratio: float, t: np.ndarray, tau_load: np.ndarray, qd: np.ndarray,
             qdd: np.ndarray, min_margin: float = 0.0) -> Candidate:
    """One motor at one ratio on one joint's samples: t [s], τ_load [N·m], q̇ [rad/s], q̈ [rad/s²], each (K,)."""
    return _candidates(((motor, ratio),), t, np.asarray(tau_load, dtype=float), np.asarray(qd, dtype=float),
                       np.asarray(qdd, dtype=float), min_margin)[0]


def _extremes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the samples that can maximise |a x + b y| for some a, b >= 0: the Pareto front of (x, y)
    and of (−x, −y) (a sample beaten in both coordinates by another is never the maximum). Exact, and a few
    dozen samples out of 10⁵, so every candidate's peak costs almost nothing."""
    keep = []
    for sx, sy in ((x, y), (-x, -y)):
        order = np.argsort(-sx)  # x descending (ties in any order only keep a few samples more)
        ys = sy[order]
        best = np.maximum.accumulate(ys)
        front = np.concatenate([[True], ys[1:] > best[:-1]])
        keep.append(order[front])
    return np.unique(np.concatenate(keep))


def _trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """w with Σ w y² = trapezoid(y², t) / T (the mean square over the task time)."""
    dt = np.diff(t)
    w = np.zeros_like(t)
    w[:-1] += 0.5 * dt
    w[1:] += 0.5 * dt
    return w / (t[-1] - t[0])


def _candidates(pairs: Sequence[tuple[Motor, float]], t: np.ndarray, tau: np.ndarray, qd: np.ndarray,
                qdd: np.ndarray, min_margin: float) -> list[Candidate]:
    # τ_m = a τ + b q̈ with a = 1 / (N η) > 0 and b = J N >= 0 per candidate. The mean square is a quadratic
    # form in (a, b) of three time-weighted moments (the trapezoid rule exactly); the peaks of |τ_m| and of
    # |τ_m ω_m| = N |a τ q̇ + b q̈ q̇| lie on the samples' Pareto fronts (``_extremes``).
    ratio = np.array([r for _, r in pairs])
    a = 1.0 / (ratio * np.array([m.gearbox_efficiency for m, _ in pairs]))
    b = np.array([m.rotor_inertia for m, _ in pairs]) * ratio
    w = _trapezoid_weights(t)
    s_tt, s_tq, s_qq = float(w @ (tau * tau)), float(w @ (tau * qdd)), float(w @ (qdd * qdd))
    rms = np.sqrt(np.maximum(a * a * s_tt + 2 * a * b * s_tq + b * b * s_qq, 0.0))
    k = _extremes(tau, qdd)
    peak = np.max(np.abs(np.outer(a, tau[k]) + np.outer(b, qdd[k])), axis=1)
    speed = ratio * float(np.max(np.abs(qd)))
    p_t, p_q = tau * qd, qdd * qd
    k = _extremes(p_t, p_q)
    power = ratio * np.max(np.abs(np.outer(a, p_t[k]) + np.outer(b, p_q[k])), axis=1)
    out = []
    for i, (m, r) in enumerate(pairs):
        out.append(Candidate(m, float(r), float(peak[i]), float(rms[i]), float(speed[i]), float(power[i]),
                             _margin(m.rated_torque, float(rms[i])), _margin(m.peak_torque, float(peak[i])),
                             _margin(m.max_speed, float(speed[i])), min_margin))
    return out


def size(robot: Robot, trajectory: Trajectory | SimResult | Sequence[Any], catalogue: Catalogue | str | Path |
         None = None, *, joints: Sequence[int | str] | None = None,
         min_margin: float = DEFAULT_MARGIN) -> SizingResult:
    """Size every joint's motor and gear ratio along a trajectory.

    Args:
        robot: a loaded robot (its ``inverse_dynamics``, joint names, types and limits).
        trajectory: a ``Trajectory``, a ``sim.SimResult`` (its true state, q̈ differentiated; see
            ``Trajectory.from_sim``), or a tuple ``(t, q[, qd[, qdd]])`` of samples at any rate, e.g.
            ``sim.smooth_reference(...)`` or a plan's arrays (missing derivatives are differentiated).
        catalogue: a ``Catalogue``, a catalogue file, or None for the shipped EXAMPLE catalogue.
        joints: which joints to size (0-based indices or names); default all.
        min_margin: design margin [%] each of RMS, peak and speed must keep to pass (default
            ``DEFAULT_MARGIN`` = 10; 0: at the limit passes; 20 keeps a fifth of every capacity in reserve).
            Must be in [0, 100).

    Returns:
        A ``SizingResult`` (``to_markdown()``, ``to_json()``, ``ok``, ``joint(name).chosen``).

    Raises:
        ValueError: the trajectory does not match the robot, or an unknown joint.
        CatalogueError: the catalogue file is invalid.
    """
    if isinstance(min_margin, bool) or not isinstance(min_margin, (int, float)) or not 0 <= min_margin < 100:
        raise ValueError(f"motors.size: min_margin must be a percentage in [0, 100), got {min_margin!r}")
    traj = _as_trajectory(trajectory)
    if traj.q.shape[1] != robot.dof:
        raise ValueError(f"motors.size: the trajectory has {traj.q.shape[1]} joints, {robot.name} has {robot.dof}")
    if catalogue is None:
        catalogue = example_catalogue()
    elif not isinstance(catalogue, Catalogue):
        catalogue = load_catalogue(catalogue)
    names = robot.joint_names
    if joints is None:
        indices = list(range(robot.dof))
    else:
        indices = []
        for j in joints:
            if isinstance(j, str):
                if j not in names:
                    raise ValueError(f"motors.size: no joint {j!r} in {robot.name} (joints: {', '.join(names)})")
                indices.append(names.index(j))
            elif isinstance(j, (int, np.integer)) and not isinstance(j, bool) and 0 <= j < robot.dof:
                indices.append(int(j))
            else:
                raise ValueError(f"motors.size: joint {j!r}: expected a name or a 0-based index 0..{robot.dof - 1}")
    tau = load_torque(robot, traj)
    t = traj.t
    pairs = sorted(((m, r) for m in catalogue for r in m.gear_ratios),
                   key=lambda p: (p[0].rated_torque, p[1], p[0].name))
    results = []
    for i in indices:
        info = robot.joints[i]
        cands = _candidates(pairs, t, tau[:, i], traj.qd[:, i], traj.qdd[:, i], float(min_margin))
        chosen = next((c for c in cands if c.passes), None)
        closest = chosen if chosen is not None else max(cands, key=lambda c: c.worst_margin)
        results.append(JointSizing(
            index=i, name=info.name, type=info.type,
            peak_torque=float(np.max(np.abs(tau[:, i]))),
            rms_torque=float(np.sqrt(_trapezoid_weights(t) @ (tau[:, i] * tau[:, i]))),
            peak_speed=float(np.max(np.abs(traj.qd[:, i]))),
            peak_acceleration=float(np.max(np.abs(traj.qdd[:, i]))),
            peak_power=float(np.max(np.abs(tau[:, i] * traj.qd[:, i]))),
            velocity_limit=info.velocity, effort_limit=info.effort,
            candidates=tuple(cands), chosen=chosen, closest=closest))
    return SizingResult(robot=robot.name, catalogue=catalogue.source, joints=tuple(results), t=t, tau_load=tau,
                        model_armature=model_armature(robot), trajectory_source=traj.source,
                        differentiated=traj.differentiated, min_margin=float(min_margin))


# ---------------------------------------------------------------------------
# One design against several runs (planned motion, executed runs)


@dataclass(frozen=True)
class JointDesign:
    """One joint's motor for every run at once.

    Attributes:
        index, name: the joint's; ``cases``: the run names, in order.
        chosen: the smallest (motor, ratio) that keeps the margin in every run, as its ``Candidate`` per run;
            None when nothing does.
        closest: ``chosen``, or per run the candidate whose worst margin over all runs is largest.
        required_margin: [%].
    """

    index: int
    name: str
    cases: tuple[str, ...]
    chosen: dict[str, Candidate] | None
    closest: dict[str, Candidate]
    required_margin: float

    @property
    def ok(self) -> bool:
        """A catalogue motor and ratio keep the margin in every run."""
        return self.chosen is not None

    @property
    def label(self) -> str:
        """``"EXAMPLE-S400 × 100"``: the chosen (or closest) motor and ratio."""
        return next(iter(self.closest.values())).label

    def shortfalls(self) -> list[str]:
        """Where the closest candidate misses the required margin, and by how much (empty when it passes)."""
        out = []
        for case, c in self.closest.items():
            for what, margin in (("RMS torque", c.rms_margin), ("peak torque", c.peak_margin),
                                 ("speed", c.speed_margin)):
                if margin < self.required_margin:
                    out.append(f"{what} margin {margin:.1f} % < {self.required_margin:g} % required in {case} "
                               f"(short by {self.required_margin - margin:.1f} points)")
        return out


@dataclass(frozen=True)
class SizingComparison:
    """Motor sizing against several runs of one task (e.g. the planned motion's inverse dynamics and the
    torques a controller commanded at each rate), side by side, and one design that holds for all of them.

    Attributes:
        cases: run name → its own ``SizingResult`` (what that run alone would choose).
        joints: one ``JointDesign`` per sized joint: the smallest motor × ratio that keeps ``min_margin`` in
            every run.
        min_margin: the required margin [%].
    """

    cases: dict[str, SizingResult]
    joints: tuple[JointDesign, ...]
    min_margin: float

    @property
    def ok(self) -> bool:
        """Every joint has a motor that keeps the margin in every run."""
        return all(j.ok for j in self.joints)

    @property
    def failed(self) -> list[str]:
        """Names of the joints that fail the margin in some run."""
        return [j.name for j in self.joints if not j.ok]

    def failure_lines(self) -> list[str]:
        """``q4: no motor keeps 10 % in every run; closest EXAMPLE-S100 × 80: RMS torque margin ...``."""
        return [f"{j.name}: no catalogue motor keeps {self.min_margin:g} % in every run; closest {j.label}: "
                + "; ".join(j.shortfalls()) for j in self.joints if not j.ok]

    def status(self) -> str:
        """``ok (every joint keeps 10 % ...)`` or ``FAIL: q4 ...``: one line for summaries."""
        if self.ok:
            return f"ok: every joint keeps the {self.min_margin:g} % margin in every run ({', '.join(self.cases)})"
        return "FAIL: " + " | ".join(self.failure_lines())

    def joint(self, name: str | int) -> JointDesign:
        """A joint's design by name or 0-based index."""
        for j in self.joints:
            if j.name == name or j.index == name:
                return j
        raise KeyError(f"motors: no sized joint {name!r} (have: {', '.join(j.name for j in self.joints)})")

    def to_markdown(self, details: bool = True) -> str:
        """The design table (one motor per joint, its margins in every run), the demand per run, what each run
        alone would choose; with ``details`` each run's full table."""
        names = list(self.cases)
        first = self.cases[names[0]]
        lines = [
            f"Motor sizing: {first.robot}, catalogue {first.catalogue}, required margin {self.min_margin:g} % on "
            f"RMS torque (vs rated), peak torque (vs peak) and speed (vs max speed) in every run. "
            f"Margin = (capacity − demand) / capacity; τ_m = τ_load / (N η) + J_rotor N q̈.",
            "",
            "Runs: " + "; ".join(f"**{k}**: {r.trajectory_source}, {r.duration:.4g} s, {r.t.size} samples"
                                 for k, r in self.cases.items()) + ".",
            "",
            "### One motor per joint for every run",
            "",
        ]
        header = ["joint", "motor × ratio", *(f"{k}: margin RMS / peak / speed [%]" for k in names), "result"]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for j in self.joints:
            cells = [j.name, j.label if j.ok else f"none fits (closest {j.label})"]
            for k in names:
                c = j.closest[k]
                cells.append(f"{c.rms_margin:.1f} / {c.peak_margin:.1f} / {c.speed_margin:.1f}")
            cells.append("PASS" if j.ok else "FAIL: " + "; ".join(j.shortfalls()))
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", "### Demand per run (joint side: τ_load, q̇)", ""]
        header = ["joint", *(f"{k}: peak / RMS τ [N·m]" for k in names), *(f"{k}: peak q̇ [rad/s]" for k in names)]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for j in self.joints:
            per = [self.cases[k].joint(j.index) for k in names]
            lines.append("| " + " | ".join([j.name, *(f"{_num(s.peak_torque)} / {_num(s.rms_torque)}" for s in per),
                                            *(_num(s.peak_speed) for s in per)]) + " |")
        lines += ["", "### What each run alone would choose", ""]
        header = ["joint", *names]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for j in self.joints:
            per = [self.cases[k].joint(j.index) for k in names]
            lines.append("| " + " | ".join([j.name, *(s.chosen.label if s.chosen else f"FAIL (closest "
                                                      f"{s.closest.label})" for s in per)]) + " |")
        if not self.ok:
            lines += [""] + [f"- **{line}**" for line in self.failure_lines()]
        if details:
            for k, r in self.cases.items():
                lines += ["", f"### {k}", "", r.to_markdown().rstrip()]
        return "\n".join(lines) + "\n"

    def to_dict(self, candidates: bool = False) -> dict[str, Any]:
        """Everything as plain JSON types (each run's per-candidate lists only with ``candidates``)."""
        return {
            "min_margin_pct": self.min_margin, "ok": self.ok, "failed": self.failed,
            "failures": self.failure_lines(), "status": self.status(),
            "design": [{"joint": j.name, "index": j.index, "ok": j.ok, "motor": j.label,
                        "margins": {k: {"rms_pct": c.rms_margin, "peak_pct": c.peak_margin,
                                        "speed_pct": c.speed_margin} for k, c in j.closest.items()},
                        "shortfalls": j.shortfalls()} for j in self.joints],
            "runs": {k: r.to_dict(candidates) for k, r in self.cases.items()},
        }

    def to_json(self, candidates: bool = False, indent: int | None = 2) -> str:
        """``to_dict`` as JSON text."""
        return json.dumps(self.to_dict(candidates), indent=indent, ensure_ascii=False)


def compare(robot: Robot, runs: Mapping[str, Trajectory | SimResult | Sequence[Any]],
            catalogue: Catalogue | str | Path | None = None, *, joints: Sequence[int | str] | None = None,
            min_margin: float = DEFAULT_MARGIN) -> SizingComparison:
    """Size the motors against several runs of one task and choose one design for all of them.

    Args:
        robot: the robot.
        runs: name → trajectory (as ``size`` takes it), e.g. ``{"planned": (t, q, qd, qdd),
            "executed 5 kHz": Trajectory.from_sim(result, "commanded")}``; at least one.
        catalogue, joints, min_margin: as for ``size`` (min_margin default ``DEFAULT_MARGIN`` = 10 %).

    Returns:
        A ``SizingComparison``: each run's own sizing, and per joint the smallest motor × ratio (selection order
        as ``size``) whose margins are at least ``min_margin`` in every run, or FAIL with by how much.
    """
    if not runs:
        raise ValueError("motors.compare: expected at least one run (name → trajectory), got none")
    if catalogue is None:
        catalogue = example_catalogue()
    elif not isinstance(catalogue, Catalogue):
        catalogue = load_catalogue(catalogue)
    cases = {name: size(robot, traj, catalogue, joints=joints, min_margin=min_margin) for name, traj in runs.items()}
    names = tuple(cases)
    first = cases[names[0]]
    designs = []
    for js in first.joints:
        # Every run lists the same (motor, ratio) pairs in the same selection order (see ``size``).
        per_run = [cases[k].joint(js.index).candidates for k in names]
        worst = [min(run[p].worst_margin for run in per_run) for p in range(len(js.candidates))]
        k_ok = next((p for p, w in enumerate(worst) if w >= min_margin), None)
        k = k_ok if k_ok is not None else int(np.argmax(worst))
        picked = {name: per_run[r][k] for r, name in enumerate(names)}
        designs.append(JointDesign(js.index, js.name, names, picked if k_ok is not None else None, picked,
                                   float(min_margin)))
    return SizingComparison(cases, tuple(designs), float(min_margin))
