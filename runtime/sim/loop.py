"""Closed-loop simulation: configure in Python, run the whole loop in compiled C.

The loop (``generated/<robot>/<robot>_sim.c``) integrates the generated
forward dynamics at the physics rate (RK4 or semi-implicit Euler), runs the
controller at its own rate with zero-order hold, filters noisy, quantised
encoder readings with per-joint Kalman filters (by default driven by the
commanded acceleration, their process noise derived from the model: see
``process_noise``), adds Gaussian disturbance torques from a seeded generator,
lags the torque through the drive's current loop (optional), saturates torques
at the effort limits, counts every control instant at an effort or velocity
limit (``SimResult.limits_hit``; status "saturated"), and stops on a non-finite
state or a joint outside its position limits. Same seed, same run, bit for bit.

Controllers (``ControlConfig.controller``):
    ``"report"``: the seed report's loop as it ran: a PID whose output is taken
    as the joint angle (kinematic, no dynamics), its scalar Kalman filter
    (A = 0.5, Q = 5, R = 100) and its integral reset at 0.7.
    ``"pid"``: torque-level PID per joint with gravity compensation g(q̂).
    ``"computed-torque"``: τ = D(q̂)(q̈_ref + K_d ė + K_p e + K_i ∫e) + C(q̂, q̇̂) q̇̂ + g(q̂).
    ``"free"``: τ = 0, free motion (verification: energy is conserved).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..core import tomlfile
from ..core.robot import Robot
from ..core.tomlfile import InputError, Number, number_problem

CONTROLLERS = {"report": 0, "pid": 1, "computed-torque": 2, "free": 3}
INTEGRATORS = {"rk4": 0, "semi-implicit-euler": 1}
# "none": raw encoder readings and their finite difference; "ideal": the true state (for verification);
# "driven": the [q, qd] filter whose time update is driven by the acceleration the command asks (computed torque:
# the commanded acceleration; other controllers: the model's forward dynamics of the torque).
KALMAN = {"none": 0, "constant-velocity": 1, "driven": 2, "ideal": 3}

# The seed report's PID gains (spec: welding7.md, "Control, as the report ran it").
REPORT_KP = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
REPORT_KI = (0.0, 0.1, 0.2, 0.2, 0.2, 0.2, 0.1)
REPORT_KD = (0.0,) * 7
# One count of a 20-bit (absolute, single-turn) encoder on the joint [rad].
ENCODER_20_BIT = 2.0 * math.pi / 2**20
# The driven filter's floor: its bandwidth (S / (R T))^(1/4) never below 1 Hz, so that it never trusts its model
# for much longer than a second (a filter that stops listening drifts on any model error).
_FILTER_MIN_BANDWIDTH = 1.0  # [Hz]
# The filter's model errors (the acceleration it is not told) follow the motion: slowly varying, not white from
# step to step; as a white acceleration they are given the motion's time scale (its references change over ~1 s).
_MODEL_ERROR_CORRELATION = 1.0  # [s]


class SimulationError(RuntimeError):
    """The simulation stopped: diverged (non-finite state) or a joint left its limits."""

    def __init__(self, message: str, result: SimResult) -> None:
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class ControlConfig:
    """What to simulate and how. Rates [Hz]; gains per joint (None: the defaults below).

    Defaults: ``report`` uses the report's gains; ``pid`` and ``computed-torque``
    place each joint's closed loop at ``bandwidth`` [Hz] with damping ``zeta``:
    computed torque K_p = ω², K_d = 2ζω [1/s², 1/s]; PID K_p = D_ii ω²,
    K_d = 2ζω D_ii, K_i = K_p ω / 10 with D_ii the mass matrix diagonal at the
    start [N·m/rad, N·m·s/rad, N·m/(rad·s)].
    """

    controller: str = "computed-torque"
    control_rate: float = 5000.0
    physics_rate: float | None = None  # None: the control rate
    # [Hz] the rate of the logged samples (SimResult's rows): control_rate / N for a whole N; None: every control
    # step. The loop runs, counts limits and checks divergence at every control step whatever this is; a run that
    # stops also logs the step it stopped at.
    log_rate: float | None = None
    integrator: str = "rk4"
    kalman: str = "driven"
    kp: tuple[float, ...] | None = None
    ki: tuple[float, ...] | None = None
    kd: tuple[float, ...] | None = None
    bandwidth: float = 5.0
    zeta: float = 1.0
    # Sensor, disturbance and process noise: one number for every joint or one per joint. The defaults are
    # runtime/sim/controls/welding7.toml's, where each is argued: a 20-bit joint-side encoder.
    encoder_std: float | tuple[float, ...] = 3e-6  # [rad or m] noise per reading
    encoder_resolution: float | tuple[float, ...] = ENCODER_20_BIT  # [rad or m] one count (0: not quantised)
    disturbance_std: float | tuple[float, ...] = 0.0  # [N·m] per physics step (report: [rad] added to the angle)
    kalman_accel_psd: float | tuple[float, ...] | None = None  # [(rad/s²)² s]; None: ``process_noise``
    torque_bandwidth: float = 2000.0   # [Hz] the drive's current loop (first-order torque lag); 0: none
    integral_reset: float = 0.7        # report only
    report_filter: tuple[float, float, float] = (0.5, 5.0, 100.0)  # A, Q, R of the report's filter
    saturate: bool = True              # clamp torques at the effort limits
    check_limits: bool = True
    seed: int = 0

    def with_(self, **changes: Any) -> ControlConfig:
        return replace(self, **changes)


@dataclass(frozen=True)
class SimResult:
    """Arrays at the logged control instants (every one, or every N-th: ``ControlConfig.log_rate``), shape (K, n)
    (``t``: (K,) [s]).

    ``q``, ``qd``: true state; ``q_est``, ``qd_est``: filter estimates;
    ``q_meas``: encoder readings; ``tau``: commanded torques (after
    saturation); ``q_ref`` etc.: the reference. ``status``: "ok", "diverged"
    or "limit"; ``failed_at`` [s] and ``failed_joint`` (0-based) when not ok.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_est: np.ndarray
    qd_est: np.ndarray
    q_meas: np.ndarray
    tau: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    config: ControlConfig
    status: str = "ok"
    failed_at: float | None = None
    failed_joint: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    limits_hit: tuple[LimitHit, ...] = ()
    joint_names: tuple[str, ...] = ()

    @property
    def ran_to_end(self) -> bool:
        """The run was not stopped (status "ok" or "saturated")."""
        return self.status in ("ok", "saturated")

    def status_line(self) -> str:
        """``ok`` (nothing clipped, no limit reached), or what happened: ``saturated: q2 for 3 ms at t = 1.234 s``
        (the effort limit: samples x control period, first at t), ``q2 at its velocity limit for ...``, and a
        stopped run's cause; clauses joined by "; "."""
        dt = float(self.t[1] - self.t[0]) if len(self.t) >= 2 else float(self.config.control_rate) ** -1
        names = self.joint_names or tuple(f"q{i + 1}" for i in range(self.q.shape[1]))
        parts = []
        effort = [(names[i], h) for i, h in enumerate(self.limits_hit) if h.effort_samples]
        if effort:
            parts.append("saturated: " + ", ".join(f"{name} for {_ms(h.effort_samples * dt)} at t = "
                                                   f"{h.effort_first_s:.3f} s" for name, h in effort))
        velocity = [(names[i], h) for i, h in enumerate(self.limits_hit) if h.velocity_samples]
        if velocity:
            parts.append("velocity limit: " + ", ".join(f"{name} for {_ms(h.velocity_samples * dt)} at t = "
                                                        f"{h.velocity_first_s:.3f} s" for name, h in velocity))
        if self.status in ("diverged", "limit"):
            what = "diverged" if self.status == "diverged" else "left its position limits"
            joint = names[self.failed_joint] if self.failed_joint is not None else "?"
            parts.insert(0, f"{self.status}: {joint} {what} at t = {self.failed_at:.4f} s")
        return "; ".join(parts) if parts else "ok"


def _ms(seconds: float) -> str:
    return f"{1e3 * seconds:.3g} ms"


@dataclass(frozen=True)
class LimitHit:
    """One joint's limits reached in a run: control instants whose command was at (or clipped to) the effort
    limit and whose true |q̇| was at or above the velocity limit, and the first time of each [s] (None: never)."""

    effort_samples: int = 0
    effort_first_s: float | None = None
    velocity_samples: int = 0
    velocity_first_s: float | None = None


class ControlError(InputError):
    """A control setting is invalid: the message names the file (or ``ControlConfig``), the field, what was
    expected and what was given; the same four are attributes (``tomlfile.InputError``; ``where`` is ``source``,
    and ``field`` is None for a file that does not read)."""

    @property
    def where(self) -> str:
        return self.source


_show = tomlfile.show


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _as_float(value: Any) -> float | None:
    """``value`` as a finite float, or None (not a real number, non-finite, or an integer too big for a float)."""
    if not _is_real(value):
        return None
    try:
        out = float(value)
    except (OverflowError, ValueError):
        return None
    return out if math.isfinite(out) else None


# Ranges of the numeric settings: (lowest, lowest allowed?, highest, unit). Each bound is far outside any
# real setting and keeps the loop's arithmetic (w², A² P, steps per control period as a C int) finite.
_RANGES: dict[str, Number] = {
    # [Hz] a control period over 1000 s is no loop, and none runs faster than 10 MHz (dt = 0.1 µs)
    "control_rate": Number("Hz", low=1e-3, high=1e7),
    "physics_rate": Number("Hz", low=1e-3, high=1e7),
    "log_rate": Number("Hz", low=0.0, low_open=True, high=1e7),
    # [Hz] closed-loop bandwidth: 100 kHz is past any servo; (2π bandwidth)² stays ~4e11
    "bandwidth": Number("Hz", low=0.0, low_open=True, high=1e5),
    "zeta": Number("damping ratio", low=0.0, low_open=True, high=1e3),
    # noise and process-noise magnitudes: 0 is off; the bounds are absurd values, not limits of taste
    # (a subnormal standard deviation is just tiny noise: allowed)
    "torque_bandwidth": Number("Hz", low=0.0, high=1e7),  # 0 is off; 10 MHz is past any current loop
    # <= 0 turns the report's reset off
    "integral_reset": Number("rad", low=-1e12, high=1e12, allow_subnormal=True),
}
# The per-joint settings (one number, or one per joint): noise and process-noise magnitudes, 0 is off; the bounds
# are absurd values, not limits of taste (a subnormal standard deviation is just tiny noise: allowed).
_PER_JOINT: dict[str, Number] = {
    "encoder_std": Number("rad or m", low=0.0, high=1e3, allow_subnormal=True),
    "encoder_resolution": Number("rad or m", low=0.0, high=1e3, allow_subnormal=True),
    "disturbance_std": Number("N·m or N", low=0.0, high=1e9, allow_subnormal=True),
    "kalman_accel_psd": Number("(rad/s²)² s", low=0.0, high=1e12, allow_subnormal=True),
}
_GAIN_MAX = 1e15  # |gain| beyond any physical loop (a 1 rad error would ask 1e15 N·m); keeps kp·e finite
_FILTER_A_MAX = 1e3  # |A| of the report's scalar model x = A x: A² P + Q stays finite (P <= R)
_FILTER_QR_MAX = 1e12  # Q, R [rad²] of the report's filter
_PHYSICS_PER_CONTROL_MAX = 10**6  # physics steps per control step (a C int in the loop)
_SEED_LIMIT = 2**53  # the seed travels to C in a float64: exact below 2^53


def _check_seed(config: ControlConfig, where: str) -> None:
    seed = config.seed
    if not isinstance(seed, numbers.Integral) or isinstance(seed, (bool, np.bool_)) or not 0 <= seed < _SEED_LIMIT:
        raise ControlError(where, "seed", "a whole number >= 0 (below 2^53)", seed)


def validate_config(config: ControlConfig, where: str = "ControlConfig", dof: int | None = None) -> None:
    """Check every field of ``config`` (type, finiteness, range; gains' length when ``dof`` is given).

    The one validation of a ``ControlConfig``: ``load_control`` runs it on what a file gave, ``simulate`` on
    every config (one made in Python too), the CLI on the file's values with its flags applied.

    Raises:
        ControlError: naming ``where`` (a file name, or ``"ControlConfig"``), the field, what was expected and
            what was there.
    """
    if not isinstance(config, ControlConfig):
        raise ControlError(where, "config", "a sim.ControlConfig", type(config).__name__)

    def bad(name: str, expected: str) -> ControlError:
        return ControlError(where, name, expected, getattr(config, name))

    for name, choices in (("controller", CONTROLLERS), ("integrator", INTEGRATORS), ("kalman", KALMAN)):
        value = getattr(config, name)
        if not isinstance(value, str) or value not in choices:
            raise bad(name, f"one of {', '.join(choices)}")
    for name in ("saturate", "check_limits"):
        if not isinstance(getattr(config, name), (bool, np.bool_)):
            raise bad(name, "true or false")
    _check_seed(config, where)
    for name, spec in _RANGES.items():
        raw = getattr(config, name)
        if name in ("physics_rate", "log_rate") and raw is None:
            continue
        problem = number_problem(raw, spec)
        if problem:
            raise ControlError(where, name, problem.expected, raw, detail=problem.text)
    for name, spec in _PER_JOINT.items():
        raw = getattr(config, name)
        if name == "kalman_accel_psd" and raw is None:
            continue
        if isinstance(raw, (list, tuple, np.ndarray)):
            values = list(raw)
            if dof is not None and len(values) != dof:
                raise ControlError(where, name, f"one number or {dof}, one per joint", raw,
                                   detail=f"expected one number or {dof}, one per joint, got {len(values)}")
            if not values:
                raise ControlError(where, name, "one number or one per joint", raw)
            for k, value in enumerate(values):
                problem = number_problem(value, spec)
                if problem:
                    raise ControlError(where, f"{name}[{k}]", problem.expected, value, detail=problem.text)
        else:
            problem = number_problem(raw, spec)
            if problem:
                raise ControlError(where, name, problem.expected, raw, detail=problem.text)
    if config.log_rate is not None:
        every = float(config.control_rate) / float(config.log_rate)
        if not every <= 2**62 or every < 1 - 1e-9 or abs(every - round(every)) > 1e-6 * every:
            raise ControlError(where, "log_rate", "control_rate divided by a whole number", config.log_rate,
                               detail=f"expected control_rate ({config.control_rate} Hz) divided by a whole number "
                                      f"(1, 2, ...), got {config.log_rate} Hz")
    if config.physics_rate is not None:
        ratio = float(config.physics_rate) / float(config.control_rate)
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-4 * ratio:
            raise ControlError(where, "physics_rate", "a whole multiple of control_rate", config.physics_rate,
                               detail=f"expected a whole multiple of control_rate ({config.control_rate} Hz), "
                                      f"got {config.physics_rate} Hz")
        if round(ratio) > _PHYSICS_PER_CONTROL_MAX:
            raise ControlError(where, "physics_rate", f"at most {_PHYSICS_PER_CONTROL_MAX:,} physics steps per "
                               "control step", config.physics_rate,
                               detail=f"expected at most {_PHYSICS_PER_CONTROL_MAX:,} physics steps per control "
                                      f"step, got {round(ratio):,} ({config.physics_rate} Hz / "
                                      f"{config.control_rate} Hz)")
    a1_q_r = _numbers(config.report_filter)
    if a1_q_r is None or len(a1_q_r) != 3:
        raise bad("report_filter", "3 numbers (A, Q, R)")
    for k, (label, value) in enumerate(zip("AQR", a1_q_r, strict=True)):
        if value is None:
            raise ControlError(where, f"report_filter[{k}]", f"a finite number ({label})", config.report_filter[k])
    a1, q, r = (float(v) for v in a1_q_r)  # type: ignore[arg-type]
    if not abs(a1) <= _FILTER_A_MAX:
        raise ControlError(where, "report_filter[0]", f"A in [{-_FILTER_A_MAX:g}, {_FILTER_A_MAX:g}]", a1)
    if not 0.0 <= q <= _FILTER_QR_MAX:
        raise ControlError(where, "report_filter[1]", f"Q (a variance) in [0, {_FILTER_QR_MAX:g}]", q)
    if not 0.0 < r <= _FILTER_QR_MAX:
        raise ControlError(where, "report_filter[2]", f"R (a variance) in (0, {_FILTER_QR_MAX:g}]", r)
    for name in ("kp", "ki", "kd"):
        raw = getattr(config, name)
        if raw is None:
            continue
        gains = _numbers(raw)
        if gains is None:
            raise bad(name, "an array of numbers, one per joint")
        if dof is not None and len(gains) != dof:
            raise ControlError(where, name, f"{dof} gains, one per joint", raw,
                               detail=f"expected {dof} gains, one per joint, got {len(gains)}")
        for k, value in enumerate(gains):
            if value is None:
                raise ControlError(where, f"{name}[{k}]", "a finite number", raw[k])
            if not 0.0 <= value <= _GAIN_MAX:
                raise ControlError(where, f"{name}[{k}]", f"a gain in [0, {_GAIN_MAX:g}] (negative: positive "
                                                          "feedback)", raw[k])


def _numbers(value: Any) -> list[float | None] | None:
    """A flat sequence's items as finite floats (None for an item that is not one), or None if not a sequence."""
    if isinstance(value, np.ndarray):
        if value.ndim != 1:
            return None
        value = value.tolist()
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        return None
    return [_as_float(v) for v in value]


# Fields a file gives as TOML floats (integers accepted) and as arrays of numbers (kept as tuples).
_FLOAT_FIELDS = ("control_rate", "physics_rate", "log_rate", "bandwidth", "zeta", "encoder_std", "encoder_resolution",
                 "disturbance_std", "kalman_accel_psd", "torque_bandwidth", "integral_reset")
_ARRAY_FIELDS = ("kp", "ki", "kd", "report_filter", "encoder_std", "encoder_resolution", "disturbance_std",
                 "kalman_accel_psd")


def load_control(path: str | Path) -> ControlConfig:
    """Read a control file (TOML): any ``ControlConfig`` field, gains as arrays.

    Raises:
        ControlError: (a ValueError) naming the file and the field, for a missing or unreadable file, unknown
            fields or bad values (``validate_config``); gains' lengths are checked by ``simulate`` and the CLI,
            which know the robot.
    """
    data, where = tomlfile.read(path, "control", ControlError)
    tomlfile.Table(where, "", data, ControlError).check_keys(list(ControlConfig.__dataclass_fields__))
    for key, value in data.items():
        if key in _ARRAY_FIELDS and isinstance(value, list):
            data[key] = tuple(float(v) if _as_float(v) is not None else v for v in value)
        elif key in _FLOAT_FIELDS and _as_float(value) is not None:
            data[key] = float(value)
    config = ControlConfig(**data)
    validate_config(config, where)
    return config


def default_gains(robot: Robot, config: ControlConfig, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(kp, ki, kd) per joint for the configured controller (see ``ControlConfig``)."""
    n = robot.dof
    if config.controller == "report":
        base = (np.array(REPORT_KP[:n]), np.array(REPORT_KI[:n]), np.array(REPORT_KD[:n])) if n == 7 else \
            (np.ones(n), np.full(n, 0.1), np.zeros(n))
        kp, ki, kd = base
    elif config.controller == "free":
        kp = ki = kd = np.zeros(n)
    else:
        w = 2 * math.pi * config.bandwidth
        if config.controller == "computed-torque":
            kp, ki, kd = np.full(n, w * w), np.zeros(n), np.full(n, 2 * config.zeta * w)
        else:
            inertia = np.diag(robot.mass_matrix(q0))
            kp = inertia * w * w
            kd = 2 * config.zeta * w * inertia
            ki = kp * w / 10
    chosen = []
    for given, default, name in ((config.kp, kp, "kp"), (config.ki, ki, "ki"), (config.kd, kd, "kd")):
        if given is None:
            chosen.append(np.asarray(default, dtype=float))
        else:
            arr = np.asarray(given, dtype=float)
            if arr.shape != (n,):
                raise ValueError(f"ControlConfig.{name}: expected {n} gains, got {arr.shape[0] if arr.ndim else 1}")
            chosen.append(arr)
    return chosen[0], chosen[1], chosen[2]


def per_joint(value: float | Sequence[float], n: int) -> np.ndarray:
    """A per-joint setting (one number for all joints, or one per joint) as n floats."""
    a = np.asarray(value, dtype=float)
    return np.ascontiguousarray(np.full(n, float(a)) if a.ndim == 0 else a.reshape(n))


def measurement_variance(config: ControlConfig, n: int) -> np.ndarray:
    """The encoder's variance per joint [rad² or m²]: its noise and its quantisation (uniform over one count,
    step² / 12), as the loop's filter uses it."""
    return per_joint(config.encoder_std, n) ** 2 + per_joint(config.encoder_resolution, n) ** 2 / 12.0 + 1e-18


def process_noise(robot: Robot, config: ControlConfig, q0: np.ndarray, qdd_ref: np.ndarray,
                  dt_control: float, dt_physics: float,
                  peaks: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The Kalman filters' process noise per joint [(rad/s²)² s]: ``config.kalman_accel_psd`` if given, else
    what the filter's model does not know, as a white acceleration's spectral density:

    * the disturbance torque: white per physics step of σ_j [N·m], spectral density σ_j² h, into acceleration
      through D(q0)⁻¹: S_i = Σ_j (D⁻¹)_ij² σ_j² h;
    * the model's own error: the driven filter takes the commanded acceleration as held over the control period T
      while the true acceleration drifts with the motion's jerk j (zero-order hold): an error of RMS |j| T / √3
      over the period, white at T: S = (max |j| T)² T / 3. The constant-velocity filter knows no acceleration:
      its error is the reference's acceleration a, taken as white with a 1 s correlation: S = max |a|² · 1 s;
    * a floor that keeps the filter's bandwidth (S / (R T))^(1/4) at 1 Hz or more (R: the encoder's variance).

    ``peaks``: ``reference_peaks(qdd_ref, dt_control)`` when already known (a batch sharing a reference).
    """
    n = robot.dof
    if config.kalman_accel_psd is not None:
        return per_joint(config.kalman_accel_psd, n)
    jerk, accel = reference_peaks(qdd_ref, dt_control) if peaks is None else peaks
    q0 = np.where(np.isfinite(q0), q0, 0.0)
    inverse = np.linalg.inv(robot.mass_matrix(q0))
    sigma = per_joint(config.disturbance_std, n) if config.controller != "report" else np.zeros(n)
    disturbance = (inverse**2) @ (sigma**2 * dt_physics)
    if config.kalman == "driven":
        lag = 1.0 / (2.0 * math.pi * config.torque_bandwidth) if config.torque_bandwidth > 0 else 0.0
        model = (jerk * (dt_control / 2.0 + lag)) ** 2 * _MODEL_ERROR_CORRELATION
    else:
        model = accel**2 * _MODEL_ERROR_CORRELATION
    floor = measurement_variance(config, n) * dt_control * (2.0 * math.pi * _FILTER_MIN_BANDWIDTH) ** 4
    return np.ascontiguousarray(np.maximum(disturbance + model, floor))


_PEAK_BLOCK = 2048  # rows per block of reference_peaks (115 KB of temporaries for 7 joints)


def reference_peaks(qdd_ref: np.ndarray, dt_control: float) -> tuple[np.ndarray, np.ndarray]:
    """Per joint: the reference's largest jerk |Δq̈| / T [rad/s³] and acceleration |q̈| [rad/s²] (``process_noise``);
    non-finite entries left out (the loop names them, with their row and joint)."""
    n = qdd_ref.shape[1]
    jerk, accel = np.zeros(n), np.zeros(n)
    # In blocks of rows (one row overlapping, for the differences): whole-array temporaries of a 10 s, 5 kHz
    # reference are 2.8 MB each, and every fresh page of them faults in (~1.5 µs per 4 KiB page on this kind of
    # VM: ~5 ms per simulate for the three); a block's temporaries are reused from the allocator's free lists.
    for start in range(0, len(qdd_ref), _PEAK_BLOCK):
        block = qdd_ref[start:start + _PEAK_BLOCK + 1]
        block = np.where(np.isfinite(block), block, 0.0)
        np.maximum(accel, np.max(np.abs(block[:_PEAK_BLOCK]), axis=0), out=accel)
        if len(block) > 1:
            np.maximum(jerk, np.max(np.abs(np.diff(block, axis=0)), axis=0), out=jerk)
    return jerk / dt_control, accel


def _reference_array(name: str, value: Any, n: int) -> np.ndarray:
    """A (K, n) reference as a C-contiguous float64 array, K >= 1 (non-finite values: the C glue names them)."""
    try:
        a = np.ascontiguousarray(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"sim.simulate: {name}: expected a (K, {n}) array of numbers, got "
                         f"{type(value).__name__}") from None
    if a.ndim != 2 or a.shape[1] != n:
        raise ValueError(f"sim.simulate: {name} has shape {a.shape}, expected (K, {n}) like q_ref")
    if a.shape[0] == 0:
        raise ValueError(f"sim.simulate: {name} has no rows; expected at least one control instant (K >= 1)")
    return a


def _batch_reference(name: str, value: Any, n: int) -> np.ndarray:
    """A batch's reference: (T, n) for every rollout or (K, T, n), C-contiguous float64, T >= 1."""
    try:
        a = np.ascontiguousarray(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"sim.simulate_batch: {name}: expected a (T, {n}) or (K, T, {n}) array of numbers, got "
                         f"{type(value).__name__}") from None
    if a.ndim not in (2, 3) or a.shape[-1] != n or a.shape[-2] == 0:
        raise ValueError(f"sim.simulate_batch: {name} has shape {a.shape}, expected (T, {n}) or (K, T, {n}) with "
                         "T >= 1")
    return a


def _state_array(name: str, value: Any, n: int) -> np.ndarray:
    try:
        a = np.ascontiguousarray(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"sim.simulate: {name}: expected {n} numbers, got {type(value).__name__}") from None
    if a.shape != (n,):
        raise ValueError(f"sim.simulate: {name} has shape {a.shape}, expected ({n},)")
    return a


def log_every(config: ControlConfig) -> int:
    """Control steps per logged row (``ControlConfig.log_rate``; 1: every step)."""
    return 1 if config.log_rate is None else round(float(config.control_rate) / float(config.log_rate))


def log_rows(steps: int, every: int) -> int:
    """Rows the loop may write for a run of ``steps`` control steps logged every ``every``: the logged steps, and a
    stopped run's last step between them (<robot>_sim.h's SIM_LOG_ROWS)."""
    return (steps - 1) // every + 1 + (1 if every > 1 else 0)


@dataclass
class _Run:
    """One rollout's arrays for the compiled loop (``_prepare``), in the binding's order."""

    options: np.ndarray  # one record of the extension's sim_options_dtype
    q0: np.ndarray
    qd0: np.ndarray
    gains: tuple[np.ndarray, np.ndarray, np.ndarray]
    limits: tuple[np.ndarray | None, np.ndarray | None]
    effort: np.ndarray
    velocity: np.ndarray
    sensors: list[np.ndarray]  # encoder_std, encoder_step, disturbance_std
    psd: np.ndarray
    refs: list[np.ndarray]
    steps: int
    dt_control: float
    extra: dict[str, Any]


def _prepare(robot: Robot, config: ControlConfig, q_ref: Any, qd_ref: Any, qdd_ref: Any, q0: Any, qd0: Any,
             where: str, module: Any, *, validated: bool = False,
             peaks: dict[tuple[int, float], tuple[np.ndarray, np.ndarray]] | None = None) -> _Run:
    """Check one rollout's inputs and make the arrays the compiled loop takes. ``validated``: the config has been
    (``validate_config``); ``peaks``: ``reference_peaks`` by (id of qdd_ref, T), shared by a batch's rollouts."""
    n = robot.dof
    if not validated:
        validate_config(config, "ControlConfig", n)
    refs = [q_ref, qd_ref, qdd_ref] if peaks is not None else \
        [_reference_array(name, a, n) for name, a in (("q_ref", q_ref), ("qd_ref", qd_ref), ("qdd_ref", qdd_ref))]
    for name, a in zip(("qd_ref", "qdd_ref"), refs[1:], strict=True):
        if a.shape != refs[0].shape:
            raise ValueError(f"{where}: {name} has shape {a.shape}, expected {refs[0].shape} like q_ref")
    steps = refs[0].shape[0]
    q0 = refs[0][0].copy() if q0 is None else _state_array("q0", q0, n)
    qd0 = refs[1][0].copy() if qd0 is None else _state_array("qd0", qd0, n)
    kp, ki, kd = default_gains(robot, config, q0)
    physics = config.physics_rate or config.control_rate
    per_control = round(physics / config.control_rate)
    dt_control = per_control / physics  # e.g. 166.6667 Hz with 5 kHz physics: exactly 30 steps, 6 ms
    # The C struct <robot>_sim_options as one numpy record: the extension builds its dtype from the struct's
    # layout, fields set by name, integers as integers (seed: uint64).
    options = np.zeros((), dtype=module.sim_options_dtype)
    a1, rq, rr = config.report_filter
    for name, value in (("controller", CONTROLLERS[config.controller]), ("integrator", INTEGRATORS[config.integrator]),
                        ("physics_per_control", per_control), ("kalman", KALMAN[config.kalman]),
                        ("saturate", int(bool(config.saturate))), ("control_steps", steps), ("seed", config.seed),
                        ("log_every", log_every(config)),
                        ("dt_control", dt_control), ("torque_bandwidth", config.torque_bandwidth),
                        ("integral_reset", config.integral_reset),
                        ("report_a1", a1), ("report_q", rq), ("report_r", rr)):
        options[name] = value
    limits = (robot.lower, robot.upper) if config.check_limits else (None, None)
    # Effort and velocity limits are always given: the loop counts every instant at them; it clips the command
    # only with ``saturate``.
    effort = np.ascontiguousarray([j.effort for j in robot.joints], dtype=float)
    velocity = np.ascontiguousarray([j.velocity for j in robot.joints], dtype=float)
    key = (id(refs[2]), dt_control)
    if peaks is not None and key not in peaks:
        peaks[key] = reference_peaks(refs[2], dt_control)
    psd = process_noise(robot, config, q0, refs[2], dt_control, dt_control / per_control,
                        None if peaks is None else peaks[key])
    sensors = [per_joint(getattr(config, name), n) for name in ("encoder_std", "encoder_resolution",
                                                                "disturbance_std")]
    extra = {"kp": kp, "ki": ki, "kd": kd, "kalman_accel_psd": psd,
             "measurement_variance": measurement_variance(config, n)}
    return _Run(options, q0, qd0, (kp, ki, kd), limits, effort, velocity, sensors, psd, refs, steps, dt_control, extra)


def _result(robot: Robot, config: ControlConfig, run: _Run, outs: list[np.ndarray], clip: np.ndarray, code: int,
            step: int, joint: int, raise_on_failure: bool) -> SimResult:
    """The SimResult of one rollout from the loop's logs and status (``SimulationError`` if asked)."""
    dt_control, steps, n = run.dt_control, run.steps, robot.dof
    every = log_every(config)
    hits = tuple(LimitHit(int(clip[0, i]), float(clip[1, i] * dt_control) if clip[1, i] >= 0 else None,
                          int(clip[2, i]), float(clip[3, i] * dt_control) if clip[3, i] >= 0 else None)
                 for i in range(n))
    clipped = bool(np.any(clip[0] > 0) or np.any(clip[2] > 0))
    status = {0: "saturated" if clipped else "ok", 1: "diverged", 2: "limit"}[code]
    if every == 1:  # every control step: the rows are the reference's first rows
        kept = steps if code == 0 else step + 1
        t, refs = np.arange(kept) * dt_control, [r[:kept] for r in run.refs]
    else:  # every every-th, and a stopped run's last step
        last = steps - 1 if code == 0 else step
        rows = np.arange(0, last + 1, every)
        if code != 0 and last % every:
            rows = np.append(rows, last)
        kept = len(rows)
        t, refs = rows * dt_control, [r[rows] for r in run.refs]
    result = SimResult(t, *(o[:kept] for o in outs), *refs, config=config,
                       status=status, failed_at=None if code == 0 else float(step * dt_control),
                       failed_joint=None if code == 0 else int(joint), extra=run.extra,
                       limits_hit=hits, joint_names=tuple(j.name for j in robot.joints))
    if code != 0 and raise_on_failure:
        name = robot.joints[joint].name
        what = "diverged (non-finite state)" if code == 1 else (
            f"left its limits [{robot.joints[joint].lower:.4g}, {robot.joints[joint].upper:.4g}]")
        raise SimulationError(f"simulation stopped at t = {step * dt_control:.4f} s: joint {joint + 1} "
                              f"({name}) {what}", result)
    return result


def _loop(robot: Robot, where: str) -> Any:
    """The robot's compiled loop (its extension module), or a clear error."""
    run = getattr(robot, "simulate", None)
    if run is None:
        raise RuntimeError(f"{where}: {robot.name} (backend {robot.backend}) has no compiled simulator; "
                           f"load it with backend='c'")
    return run


def simulate(robot: Robot, config: ControlConfig, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray, *,
             q0: np.ndarray | None = None, qd0: np.ndarray | None = None, raise_on_failure: bool = True) -> SimResult:
    """Run the compiled loop over a reference sampled at the control rate.

    Args:
        robot: loaded with the C backend (the loop is compiled with it); a parametric build bound to its
            model parameters (``robot.at(p)``): plant and controller both use them.
        config: controller, rates, gains, noise (``ControlConfig``).
        q_ref, qd_ref, qdd_ref: (K, n) reference at the K control instants [rad, rad/s, rad/s²].
        q0, qd0: initial state (default: the reference's first sample).
        raise_on_failure: raise ``SimulationError`` naming the time and joint when the
            run diverges or leaves the limits (else return the partial result).
    """
    run = _loop(robot, "sim.simulate")
    if robot.parametric and robot.bound_parameters is None:
        raise ValueError(f"sim.simulate: {robot.name} is a parametric build; bind its model parameters first: "
                         f"sim.simulate(robot.at(p), ...) (robot.at(robot.nominal_parameters) for the model file's)")
    r = _prepare(robot, config, q_ref, qd_ref, qdd_ref, q0, qd0, "sim.simulate", run.__self__)
    # One block for the six logs (views of it): numpy backs blocks of 4 MiB and more with huge
    # pages, and on this kind of VM a fresh 4 KiB page costs ~1.5 µs to fault in, 6 ms of a
    # 10 s run at 5 kHz when the six arrays were allocated separately. The loop writes every
    # row it keeps (and checks the inputs).
    outs = list(np.empty((6, log_rows(r.steps, log_every(config)), robot.dof)))
    clip = np.zeros((4, robot.dof), dtype=np.int64)
    params = () if robot.bound_parameters is None else (robot.bound_parameters,)  # a parametric build's p, last
    code, step, joint = run(r.options, r.q0, r.qd0, *r.gains, *r.limits, r.effort, r.velocity, *r.sensors, r.psd,
                            *r.refs, *outs, clip, *params)
    return _result(robot, config, r, outs, clip, code, step, joint, raise_on_failure)


# The fields of ControlConfig that every rollout of a batch shares (the loops advance in lockstep).
BATCH_SHARED = ("controller", "integrator", "kalman", "control_rate", "physics_rate", "log_rate", "check_limits")


def simulate_batch(robot: Robot, configs: ControlConfig | Sequence[ControlConfig], q_ref: np.ndarray,
                   qd_ref: np.ndarray, qdd_ref: np.ndarray, *, p: np.ndarray | None = None,
                   q0: np.ndarray | None = None, qd0: np.ndarray | None = None,
                   raise_on_failure: bool = False) -> list[SimResult]:
    """K rollouts in one call into the compiled loop: each as ``simulate`` runs it (same results to rounding:
    ≤ 1e-12), their model calls batched across rollouts (the generated batch forms, vector code over
    ARMGEN_LANES rollouts), so K rollouts take much less than K times one.

    Args:
        robot: as for ``simulate``; a parametric build unbound (then ``p`` gives each rollout's parameters)
            or bound (every rollout at its ``bound_parameters``).
        configs: one ``ControlConfig`` for every rollout, or one per rollout (e.g. seeds, gains, noise,
            current-loop bandwidth); they must agree on ``BATCH_SHARED`` (controller, integrator, kalman, the
            rates, check_limits).
        q_ref, qd_ref, qdd_ref: (T, n) for every rollout, or (K, T, n) one per rollout [rad, rad/s, rad/s²].
        p: a parametric build's model parameters, (K, len(robot.parameters)) one row per rollout, or
            (len(robot.parameters),) for all; None: the robot's bound parameters.
        q0, qd0: initial states, (n,) for all or (K, n); default each reference's first sample.
        raise_on_failure: raise ``SimulationError`` for the first rollout that diverged or left its limits
            (default: every rollout's result is returned, its ``status`` says how it ended).

    Returns:
        K ``SimResult``, in rollout order.

    Raises:
        ValueError: K cannot be made out (configs, p, references and starts give different counts), a shared
            field differs (named with the rollout), a bad shape or value (as ``simulate``).
    """
    run = _loop(robot, "sim.simulate_batch")
    module = run.__self__
    where = "sim.simulate_batch"
    counts: dict[str, int] = {}
    if not isinstance(configs, ControlConfig):
        configs = list(configs)
        counts["configs"] = len(configs)
    arrays = {name: _batch_reference(name, a, robot.dof)
              for name, a in (("q_ref", q_ref), ("qd_ref", qd_ref), ("qdd_ref", qdd_ref))}
    for name, a in arrays.items():
        if a.ndim == 3:
            counts[name] = a.shape[0]
    starts = {"q0": q0, "qd0": qd0}
    for name, value in starts.items():
        if value is not None and np.ndim(value) == 2:
            counts[name] = np.shape(value)[0]
    base = robot
    if robot.parametric and p is not None:
        if robot.bound_parameters is not None:
            raise ValueError(f"{where}: robot is bound to model parameters (Robot.at) and p was given; give one")
        if np.ndim(p) == 2:
            counts["p"] = np.shape(p)[0]
    elif p is not None:
        raise ValueError(f"{where}: p given, but {robot.name} is not a parametric build (its functions take no p)")
    elif robot.parametric and robot.bound_parameters is None:
        raise ValueError(f"{where}: {robot.name} is a parametric build; give p (one row per rollout) or bind its "
                         f"model parameters first: robot.at(p)")
    sizes = set(counts.values())
    if len(sizes) > 1:
        raise ValueError(f"{where}: the rollouts' counts differ: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    count = sizes.pop() if sizes else 1
    if count < 1:
        raise ValueError(f"{where}: no rollouts (K = 0); expected at least one")
    per_config = [configs] * count if isinstance(configs, ControlConfig) else configs
    valid: set[ControlConfig] = set()  # configs checked, seed aside (a batch's usually differ in the seed only)
    for k, config in enumerate(per_config):
        try:
            key: ControlConfig | None = replace(config, seed=0) if isinstance(config, ControlConfig) else None
            hash(key)
        except TypeError:  # a field holding an unhashable value (an array): checked as it is
            key = None
        if key is None or key not in valid:
            validate_config(config, f"ControlConfig (rollout {k})", robot.dof)
            if key is not None:
                valid.add(key)
        else:
            _check_seed(config, f"ControlConfig (rollout {k})")
        for name in BATCH_SHARED:
            if getattr(config, name) != getattr(per_config[0], name):
                raise ValueError(f"{where}: rollout {k} has {name} = {getattr(config, name)!r}, rollout 0 "
                                 f"{getattr(per_config[0], name)!r}; a batch shares {', '.join(BATCH_SHARED)}")
    if robot.parametric and p is not None:
        rows = np.broadcast_to(np.asarray(p), (count, len(robot.parameters))) if np.ndim(p) == 1 else np.asarray(p)
        views = [base.at(row) for row in rows]
    else:
        views = [base] * count

    runs = []
    peaks: dict[tuple[int, float], tuple[np.ndarray, np.ndarray]] = {}
    for k in range(count):
        refs = [a[k] if a.ndim == 3 else a for a in arrays.values()]
        starts_k = [None if v is None else (np.asarray(v)[k] if np.ndim(v) == 2 else v) for v in starts.values()]
        runs.append(_prepare(views[k], per_config[k], *refs, *starts_k, f"{where} (rollout {k})", module,
                             validated=True, peaks=peaks))
    steps = runs[0].steps
    for k, r in enumerate(runs):
        if r.steps != steps:
            raise ValueError(f"{where}: rollout {k}'s reference has {r.steps} rows, rollout 0's {steps}; a batch "
                             "shares its length")
    n = robot.dof
    options = np.zeros(count, dtype=module.sim_options_dtype)
    for k, r in enumerate(runs):
        options[k] = r.options

    def stacked(get: Any) -> np.ndarray:
        return np.ascontiguousarray(np.stack([get(r) for r in runs]), dtype=float)

    refs = list(arrays.values())  # (T, n) shared or (K, T, n), already C-contiguous float64 (_batch_reference)
    outs = list(np.empty((6, count, log_rows(steps, log_every(per_config[0])), n)))
    clip = np.zeros((count, 4, n), dtype=np.int64)
    status = np.zeros((count, 3), dtype=np.int64)
    limits = runs[0].limits
    # a parametric build's p, one row per rollout, last
    params = (np.ascontiguousarray(np.stack([v.bound_parameters for v in views])),) if robot.parametric else ()
    robot.simulate_batch(options, stacked(lambda r: r.q0), stacked(lambda r: r.qd0),
                          *(stacked(lambda r, i=i: r.gains[i]) for i in range(3)), *limits, runs[0].effort,
                          runs[0].velocity, *(stacked(lambda r, i=i: r.sensors[i]) for i in range(3)),
                          stacked(lambda r: r.psd), *refs, *outs, clip, status, *params)
    return [_result(views[k], per_config[k], runs[k], [o[k] for o in outs], clip[k], int(status[k, 0]),
                    int(status[k, 1]), int(status[k, 2]), raise_on_failure) for k in range(count)]


@dataclass(frozen=True)
class JointSummary:
    """Tracking of one joint: RMS and max |q − q_ref| [rad or m], peak |τ| [N·m or N]."""

    rms_error: float
    max_error: float
    peak_torque: float
    rms_estimate_error: float  # |q_est − q|
    rms_measurement_error: float  # |q_meas − q|


def summarize(result: SimResult, settle: float = 0.0) -> list[JointSummary]:
    """Per-joint tracking statistics after ``settle`` seconds."""
    keep = result.t >= settle
    if not np.any(keep):
        raise ValueError(f"summarize: settle = {settle} s is at or past the end of the run "
                         f"({result.t[-1] if len(result.t) else 0.0:.4g} s)")
    e = result.q[keep] - result.q_ref[keep]
    est = result.q_est[keep] - result.q[keep]
    meas = result.q_meas[keep] - result.q[keep]
    return [JointSummary(float(np.sqrt(np.mean(e[:, i] ** 2))), float(np.max(np.abs(e[:, i]))),
                         float(np.max(np.abs(result.tau[keep, i]))), float(np.sqrt(np.mean(est[:, i] ** 2))),
                         float(np.sqrt(np.mean(meas[:, i] ** 2))))
            for i in range(result.q.shape[1])]
