"""Closed-loop simulation: configure in Python, run the whole loop in compiled C.

The loop (``generated/<robot>/<robot>_sim.c``) integrates the generated
forward dynamics at the physics rate (RK4 or semi-implicit Euler), runs the
controller at its own rate with zero-order hold, filters noisy encoder
readings with per-joint Kalman filters, adds Gaussian disturbance torques from
a seeded generator, saturates torques at the effort limits, and stops on a
non-finite state or a joint outside its limits. Same seed, same run, bit for
bit.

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
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .robot import Robot

CONTROLLERS = {"report": 0, "pid": 1, "computed-torque": 2, "free": 3}
INTEGRATORS = {"rk4": 0, "semi-implicit-euler": 1}
# "none": raw encoder readings and their finite difference; "ideal": the true state (for verification).
KALMAN = {"none": 0, "constant-velocity": 1, "driven": 2, "ideal": 3}

# The seed report's PID gains (spec: welding7.md, "Control, as the report ran it").
REPORT_KP = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
REPORT_KI = (0.0, 0.1, 0.2, 0.2, 0.2, 0.2, 0.1)
REPORT_KD = (0.0,) * 7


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
    integrator: str = "rk4"
    kalman: str = "constant-velocity"
    kp: tuple[float, ...] | None = None
    ki: tuple[float, ...] | None = None
    kd: tuple[float, ...] | None = None
    bandwidth: float = 5.0
    zeta: float = 1.0
    encoder_std: float = 1e-4          # [rad or m]
    disturbance_std: float = 0.0       # [N·m] per physics step (report: [rad] added to the angle)
    kalman_accel_psd: float = 10.0     # [(rad/s²)² s]
    integral_reset: float = 0.7        # report only
    report_filter: tuple[float, float, float] = (0.5, 5.0, 100.0)  # A, Q, R of the report's filter
    saturate: bool = True              # clamp torques at the effort limits
    check_limits: bool = True
    seed: int = 0

    def with_(self, **changes: Any) -> ControlConfig:
        return replace(self, **changes)


@dataclass(frozen=True)
class SimResult:
    """Arrays at the control instants, shape (K, n) (``t``: (K,) [s]).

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


def load_control(path: str | Path) -> ControlConfig:
    """Read a control file (TOML): any ``ControlConfig`` field, gains as arrays.

    Raises:
        ValueError: naming the file and the field, for unknown fields or bad values.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path.name}: not valid TOML: {exc}") from None
    known = {f for f in ControlConfig.__dataclass_fields__}
    numbers = {"control_rate", "physics_rate", "bandwidth", "zeta", "encoder_std", "disturbance_std",
               "kalman_accel_psd", "integral_reset"}

    def is_number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    for key, value in data.items():
        if key not in known:
            raise ValueError(f"{path.name}: {key}: unknown field; expected one of {', '.join(sorted(known))}")
        if key in ("kp", "ki", "kd", "report_filter"):
            if not isinstance(value, list) or not all(is_number(v) for v in value):
                raise ValueError(f"{path.name}: {key}: expected an array of numbers, got {value!r}")
            if key == "report_filter" and len(value) != 3:
                raise ValueError(f"{path.name}: report_filter: expected 3 numbers (A, Q, R), got {len(value)}")
            data[key] = tuple(float(v) for v in value)
        elif key in numbers:
            if not is_number(value):
                raise ValueError(f"{path.name}: {key}: expected a number, got {value!r}")
            data[key] = float(value)
        elif key in ("saturate", "check_limits") and not isinstance(value, bool):
            raise ValueError(f"{path.name}: {key}: expected true or false, got {value!r}")
        elif key == "seed" and (not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < 2**53):
            raise ValueError(f"{path.name}: seed: expected a whole number >= 0 (below 2^53), got {value!r}")
        elif key in ("controller", "integrator", "kalman") and not isinstance(value, str):
            raise ValueError(f"{path.name}: {key}: expected a string, got {value!r}")
    config = ControlConfig(**data)
    _validate(config, path.name)
    return config


def _validate(c: ControlConfig, where: str = "ControlConfig") -> None:
    if c.controller not in CONTROLLERS:
        raise ValueError(f"{where}: controller: expected one of {', '.join(CONTROLLERS)}, got {c.controller!r}")
    if c.integrator not in INTEGRATORS:
        raise ValueError(f"{where}: integrator: expected one of {', '.join(INTEGRATORS)}, got {c.integrator!r}")
    if c.kalman not in KALMAN:
        raise ValueError(f"{where}: kalman: expected one of {', '.join(KALMAN)}, got {c.kalman!r}")
    for name in ("control_rate", "bandwidth", "zeta"):
        value = getattr(c, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{where}: {name}: expected a positive number, got {value!r}")
    for name in ("encoder_std", "disturbance_std", "kalman_accel_psd"):
        value = getattr(c, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ValueError(f"{where}: {name}: expected a number >= 0, got {value!r}")
    if c.physics_rate is not None:
        ratio = c.physics_rate / c.control_rate
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-4 * ratio:
            raise ValueError(f"{where}: physics_rate: expected a whole multiple of control_rate "
                             f"({c.control_rate} Hz), got {c.physics_rate} Hz")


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


def smooth_reference(robot: Robot, duration: float, rate: float, q_home: np.ndarray, *,
                     amplitude: float = 0.3, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A smooth joint reference: q_home + sums of two sines per joint, eased in from rest.

    Returns ``(t, q_ref, qd_ref, qdd_ref)`` sampled at ``rate`` [Hz] for
    ``duration`` [s]; amplitudes [rad or m], frequencies 0.1-0.4 Hz (seeded).
    The ease-in s(t) = 1 - exp(-(t/τ)²) keeps q_ref(0) = q_home, q̇_ref(0) = 0.
    """
    rng = np.random.default_rng(seed)
    n = robot.dof
    steps = round(duration * rate)
    t = np.arange(steps) / rate
    f = rng.uniform(0.1, 0.4, (2, n))
    phase = rng.uniform(0, 2 * math.pi, (2, n))
    amp = amplitude * np.array([1.0 if j.type == "revolute" else 0.1 for j in robot.joints])
    w = 2 * math.pi * f
    arg = w[:, None, :] * t[None, :, None] + phase[:, None, :]
    wave = (np.sin(arg) - np.sin(phase)[:, None, :]).sum(0)            # zero at t = 0
    wave_d = (w[:, None, :] * np.cos(arg)).sum(0)
    wave_dd = (-(w[:, None, :] ** 2) * np.sin(arg)).sum(0)
    tau_e = 1.0
    s = 1 - np.exp(-((t / tau_e) ** 2))
    sd = 2 * t / tau_e**2 * np.exp(-((t / tau_e) ** 2))
    sdd = (2 / tau_e**2 - 4 * t**2 / tau_e**4) * np.exp(-((t / tau_e) ** 2))
    q = q_home + amp * (s[:, None] * wave)
    qd = amp * (sd[:, None] * wave + s[:, None] * wave_d)
    qdd = amp * (sdd[:, None] * wave + 2 * sd[:, None] * wave_d + s[:, None] * wave_dd)
    return t, q, qd, qdd


def simulate(robot: Robot, config: ControlConfig, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray, *,
             q0: np.ndarray | None = None, qd0: np.ndarray | None = None, raise_on_failure: bool = True) -> SimResult:
    """Run the compiled loop over a reference sampled at the control rate.

    Args:
        robot: loaded with the C backend (the loop is compiled with it).
        config: controller, rates, gains, noise (``ControlConfig``).
        q_ref, qd_ref, qdd_ref: (K, n) reference at the K control instants [rad, rad/s, rad/s²].
        q0, qd0: initial state (default: the reference's first sample).
        raise_on_failure: raise ``SimulationError`` naming the time and joint when the
            run diverges or leaves the limits (else return the partial result).
    """
    run = getattr(robot, "simulate", None)
    if run is None:
        raise RuntimeError(f"sim.simulate: {robot.name} (backend {robot.backend}) has no compiled simulator; "
                           f"load it with backend='c'")
    _validate(config)
    n = robot.dof
    refs = [np.ascontiguousarray(np.asarray(a, dtype=float)) for a in (q_ref, qd_ref, qdd_ref)]
    for name, a in zip(("q_ref", "qd_ref", "qdd_ref"), refs, strict=True):
        if a.ndim != 2 or a.shape[1] != n or a.shape != refs[0].shape:
            raise ValueError(f"sim.simulate: {name} has shape {a.shape}, expected (K, {n}) like q_ref")
    steps = refs[0].shape[0]
    q0 = refs[0][0].copy() if q0 is None else np.ascontiguousarray(q0, dtype=float)
    qd0 = refs[1][0].copy() if qd0 is None else np.ascontiguousarray(qd0, dtype=float)
    kp, ki, kd = default_gains(robot, config, q0)
    physics = config.physics_rate or config.control_rate
    per_control = round(physics / config.control_rate)
    dt_control = per_control / physics  # e.g. 166.6667 Hz with 5 kHz physics: exactly 30 steps, 6 ms
    ints = np.array([CONTROLLERS[config.controller], INTEGRATORS[config.integrator], per_control, steps,
                     KALMAN[config.kalman], config.seed], dtype=float)
    a1, rq, rr = config.report_filter
    floats = np.array([dt_control, config.encoder_std, config.disturbance_std,
                       config.integral_reset, config.kalman_accel_psd, a1, rq, rr])
    limits = (robot.lower, robot.upper) if config.check_limits else (None, None)
    effort = np.array([j.effort for j in robot.joints]) if config.saturate else None
    # One block for the six logs (views of it): numpy backs blocks of 4 MiB and more with huge
    # pages, and on this kind of VM a fresh 4 KiB page costs ~1.5 µs to fault in, 6 ms of a
    # 10 s run at 5 kHz when the six arrays were allocated separately. The loop writes every
    # row it keeps (and checks the inputs).
    outs = list(np.empty((6, steps, n)))
    code, step, joint = run(ints, floats, q0, qd0, kp, ki, kd, limits[0], limits[1], effort, *refs, *outs)
    t = np.arange(steps) * dt_control
    status = {0: "ok", 1: "diverged", 2: "limit"}[code]
    kept = steps if code == 0 else step + 1
    result = SimResult(t[:kept], *(o[:kept] for o in outs), *(r[:kept] for r in refs), config=config,
                       status=status, failed_at=None if code == 0 else float(step * dt_control),
                       failed_joint=None if code == 0 else int(joint),
                       extra={"kp": kp, "ki": ki, "kd": kd})
    if code != 0 and raise_on_failure:
        name = robot.joints[joint].name
        what = "diverged (non-finite state)" if code == 1 else (
            f"left its limits [{robot.joints[joint].lower:.4g}, {robot.joints[joint].upper:.4g}]")
        raise SimulationError(f"simulation stopped at t = {step * dt_control:.4f} s: joint {joint + 1} "
                              f"({name}) {what}", result)
    return result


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
