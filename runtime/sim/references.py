"""Joint references for the loop: a smooth seeded reference, a start pose, the loop's effective control rate."""

from __future__ import annotations

import math

import numpy as np

from ..core.robot import Robot
from .loop import ControlConfig, _as_float, _show, validate_config

_REFERENCE_STEPS_MAX = 10**9  # samples of smooth_reference: 10^9 x n doubles is already ~56 GB


def smooth_reference(robot: Robot, duration: float, rate: float, q_home: np.ndarray, *,
                     amplitude: float = 0.3, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A smooth joint reference: q_home + sums of two sines per joint, eased in from rest.

    Returns ``(t, q_ref, qd_ref, qdd_ref)`` sampled at ``rate`` [Hz] for
    ``duration`` [s]; amplitudes [rad or m], frequencies 0.1-0.4 Hz (seeded).
    The ease-in s(t) = 1 - exp(-(t/τ)²) keeps q_ref(0) = q_home, q̇_ref(0) = 0.
    """
    for name, value in (("duration", duration), ("rate", rate)):
        if _as_float(value) is None or not value > 0:
            raise ValueError(f"sim.smooth_reference: {name}: expected a positive finite number, got {_show(value)}")
    if _as_float(amplitude) is None:
        raise ValueError(f"sim.smooth_reference: amplitude: expected a finite number [rad], got {_show(amplitude)}")
    steps = round(float(duration) * float(rate)) if math.isfinite(float(duration) * float(rate)) else -1
    if not 1 <= steps <= _REFERENCE_STEPS_MAX:
        raise ValueError(f"sim.smooth_reference: duration x rate = {float(duration) * float(rate):.6g} samples; "
                         f"expected 1 to {_REFERENCE_STEPS_MAX:,}")
    rng = np.random.default_rng(seed)
    n = robot.dof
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


def default_home(robot: Robot) -> np.ndarray:
    """The start pose [rad or m] (a copy): the model file's ``home`` configuration, else the middle of each
    joint's limits, 0 where a limit is infinite (``Robot.home``)."""
    return np.array(robot.home()[1], dtype=float)


def effective_rate(config: ControlConfig) -> float:
    """The control rate the loop will run at [Hz]: physics rate / round(physics rate / control rate).

    Raises:
        sim.ControlError: ``config`` is invalid (``sim.validate_config``).
    """
    validate_config(config)
    physics = config.physics_rate or config.control_rate
    return physics / max(1, round(physics / config.control_rate))


def reference(robot: Robot, config: ControlConfig, duration: float, q_home: np.ndarray | None = None, *,
              amplitude: float = 0.3, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``sim.smooth_reference`` sampled at the loop's effective control rate: (t, q_ref, qd_ref, qdd_ref)."""
    home = default_home(robot) if q_home is None else np.asarray(q_home, dtype=float)
    return smooth_reference(robot, duration, effective_rate(config), home, amplitude=amplitude, seed=seed)
