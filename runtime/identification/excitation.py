"""Excitation trajectories for identification: finite Fourier series, optimised for the base regressor.

Per joint j (Swevers et al., 1997), with ω_l = l·2π/T::

    q_j(t) = q0_j + Σ_l  a_jl/ω_l sin(ω_l t) − b_jl/ω_l cos(ω_l t)
    q̇_j(t) = Σ_l a_jl cos(ω_l t) + b_jl sin(ω_l t)
    q̈_j(t) = Σ_l −a_jl ω_l sin(ω_l t) + b_jl ω_l cos(ω_l t)

periodic in T, so a measurement can average periods and differentiate without
end effects. The first harmonic's coefficients are fixed by the others so that
the motion starts and ends each period at rest at ``q_start`` (q̇ = q̈ = 0):
a_j1 = −Σ_{l≥2} a_jl, b_j1 = −Σ_{l≥2} l b_jl, q0_j = q_start_j + Σ_l b_jl/ω_l.
A controller (or ``sim.simulate``) can start it from a standstill.

The free coefficients minimise log cond(W_b), W_b the base regressor stacked at
``samples`` instants of one period, under the position limits (less a
margin), a fraction of the velocity and effort limits and an acceleration
bound, checked on a finer grid (SciPy's SLSQP; the torque of the nominal model
by ``inverse_dynamics``).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.files import write_bytes
from ..core.robot import Robot


def require_scipy() -> Any:
    """``scipy`` (optimize, signal, linalg), or an ImportError naming the extra that installs it."""
    try:
        import scipy.linalg
        import scipy.optimize
        import scipy.signal
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"armgen.runtime.identification needs SciPy ({exc.name} is missing): "
                                  f"pip install 'armgen[identify]'", name=exc.name) from None
    return scipy


@dataclass(frozen=True)
class FourierExcitation:
    """A finite Fourier series per joint (module docstring): period [s], coefficients a, b (n, L) [rad/s or m/s],
    offsets q0 (n,) [rad or m]."""

    period: float
    a: np.ndarray
    b: np.ndarray
    q0: np.ndarray

    @property
    def harmonics(self) -> int:
        return int(self.a.shape[1])

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at times ``t`` (K,) [s], each (K, n)."""
        t = np.asarray(t, dtype=float)
        w = 2.0 * math.pi / self.period * np.arange(1, self.harmonics + 1)  # (L,)
        s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))  # (K, L)
        q = self.q0 + s @ (self.a / w).T - c @ (self.b / w).T
        qd = c @ self.a.T + s @ self.b.T
        qdd = -s @ (self.a * w).T + c @ (self.b * w).T
        return q, qd, qdd

    def sample(self, rate: float, periods: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, q, q̇, q̈) at ``rate`` [Hz] over ``periods`` periods, the last sample back at rest at the start."""
        steps = round(self.period * periods * rate)
        t = np.arange(steps + 1) / rate
        return (t, *self.evaluate(t))

    @classmethod
    def from_free(cls, free: np.ndarray, n: int, harmonics: int, period: float, q_start: np.ndarray
                  ) -> FourierExcitation:
        """The series from the free coefficients (a_l, b_l for l = 2..L, per joint), starting at rest."""
        x = np.asarray(free, dtype=float).reshape(2, n, harmonics - 1)
        a = np.concatenate([-x[0].sum(axis=1, keepdims=True), x[0]], axis=1)
        ls = np.arange(2, harmonics + 1)
        b = np.concatenate([-(x[1] * ls).sum(axis=1, keepdims=True), x[1]], axis=1)
        w = 2.0 * math.pi / period * np.arange(1, harmonics + 1)
        q0 = np.asarray(q_start, dtype=float) + (b / w).sum(axis=1)
        return cls(float(period), a, b, q0)


@dataclass(frozen=True)
class ExcitationResult:
    """The optimised excitation and what it achieves: cond(W_b) over one period (``samples`` instants), the largest
    |q̇|, |q̈|, |τ| over the fine grid as fractions of their bounds, and the optimiser's own report."""

    excitation: FourierExcitation
    condition: float
    initial_condition: float
    velocity_use: float
    acceleration_use: float
    torque_use: float
    position_margin: float  # smallest distance to a position limit over the grid [rad or m]
    iterations: int
    message: str


def _bounds(robot: Robot, velocity_fraction: float, torque_fraction: float, acceleration: float | np.ndarray | None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = robot.dof
    vel = np.array([j.velocity for j in robot.joints]) * velocity_fraction
    vel = np.where(np.isfinite(vel), vel, np.where([j.type == "revolute" for j in robot.joints], 3.0, 1.0))
    effort = np.array([j.effort for j in robot.joints]) * torque_fraction
    acc = 4.0 * vel if acceleration is None else np.broadcast_to(np.asarray(acceleration, dtype=float), (n,))
    return vel, acc, effort


def condition_number(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> float:
    """cond(W_b) of the base regressor stacked at the given states (2-norm: σ_max / σ_min, by SVD)."""
    w = robot.base_regressor(q, qd, qdd).reshape(-1, len(robot.base_parameters))
    s = np.linalg.svd(w, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


def _log_condition(w: np.ndarray) -> np.ndarray:
    """log cond of each stacked regressor w (..., rows, b), from the Gram matrix's eigenvalues: ~20x cheaper than
    an SVD here, and exact enough for cond up to ~1e6 (the optimiser's objective, not the reported number)."""
    lam = np.linalg.eigvalsh(np.swapaxes(w, -1, -2) @ w)
    return 0.5 * np.log(np.maximum(lam[..., -1], 1e-300) / np.maximum(lam[..., 0], 1e-300))


def optimise_excitation(robot: Robot, *, period: float = 10.0, harmonics: int = 5, samples: int = 100,
                        q_start: np.ndarray | None = None, position_margin: float = 0.05,
                        velocity_fraction: float = 0.6, torque_fraction: float = 0.8,
                        acceleration: float | np.ndarray | None = None, seed: int = 0, max_iterations: int = 100,
                        amplitude: float = 0.3, lower: np.ndarray | None = None, upper: np.ndarray | None = None
                        ) -> ExcitationResult:
    """An excitation trajectory minimising cond(W_b) under the robot's limits (module docstring).

    Args:
        robot: loaded with its base regressor (``base_regressor``) and ``inverse_dynamics``.
        period: T [s]; ``harmonics``: L (the highest frequency is L/T [Hz]).
        samples: instants of one period stacked for cond(W_b); the limits are checked on a grid twice as fine
            (position, velocity and acceleration are linear in the coefficients: exact constraint Jacobians; the
            torque's by forward differences, all perturbations in one batch call).
        q_start: where each period starts and ends at rest [rad or m] (default: ``robot.home()``).
        position_margin: kept clear of each position limit [rad or m].
        velocity_fraction, torque_fraction: of the velocity and effort limits (an unlimited velocity: 3 rad/s or
            1 m/s); ``acceleration``: |q̈| bound [rad/s² or m/s²] (default 4 x the velocity bound, per second).
        seed: of the random start; ``amplitude``: its joint velocity amplitude as a fraction of the bound.
        lower, upper: narrower position ranges than the limits [rad or m] (each within them), e.g. to keep a
            spherical wrist off its singularity, where D(q) is near singular and a closed loop cannot follow.

    Raises:
        ValueError: a bad argument, or a start pose outside the limits.
    """
    scipy = require_scipy()
    n = robot.dof
    if robot.parameter_sets is None or "base_regressor" not in robot.functions:
        raise ValueError(f"optimise_excitation: {robot.name} has no base_regressor (derive it with its dynamics)")
    for name, value in (("period", period), ("velocity_fraction", velocity_fraction),
                        ("torque_fraction", torque_fraction)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"optimise_excitation: {name}: expected a positive number, got {value!r}")
    if not (isinstance(harmonics, int) and harmonics >= 2):
        raise ValueError(f"optimise_excitation: harmonics: expected an integer >= 2, got {harmonics!r}")
    b = len(robot.base_parameters)
    if samples * n < b:
        raise ValueError(f"optimise_excitation: samples: {samples} instants x {n} joints give fewer rows than the "
                         f"{b} base parameters")
    start = np.array(robot.home()[1] if q_start is None else q_start, dtype=float)
    lo = robot.lower if lower is None else np.maximum(robot.lower, np.asarray(lower, dtype=float))
    hi = robot.upper if upper is None else np.minimum(robot.upper, np.asarray(upper, dtype=float))
    if lo.shape != (n,) or hi.shape != (n,) or np.any(lo >= hi):
        raise ValueError(f"optimise_excitation: lower, upper: expected {n} ranges with lower < upper, got "
                         f"{np.asarray(lower).tolist() if lower is not None else None}, "
                         f"{np.asarray(upper).tolist() if upper is not None else None}")
    lower = np.where(np.isfinite(lo), lo + position_margin, -np.inf)
    upper = np.where(np.isfinite(hi), hi - position_margin, np.inf)
    if start.shape != (n,) or np.any(start < lower) or np.any(start > upper):
        raise ValueError(f"optimise_excitation: q_start: expected {n} positions within the limits less the margin "
                         f"{position_margin}, got {start.tolist()}")
    vel, acc, effort = _bounds(robot, velocity_fraction, torque_fraction, acceleration)
    t_cond = np.arange(samples) * period / samples
    t_fine = np.arange(2 * samples) * period / (2 * samples)
    size = 2 * n * (harmonics - 1)

    def series(x: np.ndarray) -> FourierExcitation:
        return FourierExcitation.from_free(x, n, harmonics, period, start)

    def affine(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(value at x = 0, d/dx) of (q, q̇, q̈) stacked (3, K, n): the series is affine in x."""
        at0 = np.array(series(np.zeros(size)).evaluate(t))
        basis = np.array([np.array(series(e).evaluate(t)) - at0 for e in np.eye(size)])  # (size, 3, K, n)
        return at0, np.moveaxis(basis, 0, -1)

    cond0, cond_d = affine(t_cond)
    fine0, fine_d = affine(t_fine)
    # Linear constraints c0 + C x >= 0: position within the limits, |q̇|, |q̈| within their bounds (finite ones).
    rows0, rows = [], []
    for sign, bound, k in ((-1, upper, 0), (1, -lower, 0), (-1, vel, 1), (1, vel, 1), (-1, acc, 2), (1, acc, 2)):
        keep = np.isfinite(bound)
        rows0.append((bound + sign * fine0[k])[:, keep].ravel())
        rows.append((sign * fine_d[k])[:, keep].reshape(-1, size))
    lin0, lin = np.concatenate(rows0), np.concatenate(rows)
    torque_rows = np.isfinite(effort)
    step = 1e-6 * max(1.0, float(np.max(vel)))

    def states(x: np.ndarray, base: np.ndarray, d: np.ndarray) -> np.ndarray:
        return base + d @ x

    def perturbed(x: np.ndarray, base: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(1 + size, 3, K, n): the states at x and at x + step e_k for every k."""
        at = states(x, base, d)
        return np.concatenate([at[None], at[None] + step * np.moveaxis(d, -1, 0)])

    def regressors(s: np.ndarray) -> np.ndarray:
        m, _, k, _ = s.shape
        w = robot.base_regressor(*(s[:, i].reshape(m * k, n) for i in range(3)))
        return w.reshape(m, k * n, b)

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        values = _log_condition(regressors(perturbed(x, cond0, cond_d)))
        return float(values[0]), (values[1:] - values[0]) / step

    def torques(s: np.ndarray) -> np.ndarray:
        m, _, k, _ = s.shape
        return robot.inverse_dynamics(*(s[:, i].reshape(m * k, n) for i in range(3))).reshape(m, k, n)

    def torque_constraints(x: np.ndarray) -> np.ndarray:
        tau = torques(states(x, fine0, fine_d)[None])[0][:, torque_rows]
        return np.concatenate([(effort[torque_rows] - tau).ravel(), (effort[torque_rows] + tau).ravel()])

    def torque_jacobian(x: np.ndarray) -> np.ndarray:
        tau = torques(perturbed(x, fine0, fine_d))[:, :, torque_rows]
        d = (tau[1:] - tau[0]) / step  # (size, K, joints)
        flat = d.reshape(size, -1).T
        return np.concatenate([-flat, flat])

    def feasible(x: np.ndarray, tol: float = 0.0) -> bool:
        return bool(np.all(lin0 + lin @ x >= -tol) and np.all(torque_constraints(x) >= -tol))

    rest = np.abs(robot.inverse_dynamics(start, np.zeros(n), np.zeros(n)))
    if np.any(rest > effort):
        j = int(np.argmax(rest / effort))
        raise ValueError(f"optimise_excitation: q_start: holding it takes {rest[j]:.4g} of {robot.joints[j].name}'s "
                         f"torque bound {effort[j]:.4g} (torque_fraction {torque_fraction} of the effort limit): "
                         f"start elsewhere or allow more torque")
    rng = np.random.default_rng(seed)
    ls = np.arange(2, harmonics + 1)
    x0 = np.concatenate([rng.normal(0, 1, (n, harmonics - 1)) * (vel * amplitude)[:, None] / ls,
                         rng.normal(0, 1, (n, harmonics - 1)) * (vel * amplitude)[:, None] / ls**2]).ravel()
    for _ in range(60):  # shrink the random start until it is feasible
        if feasible(x0):
            break
        x0 = x0 * 0.8
    initial = math.exp(objective(x0)[0])
    linear = {"type": "ineq", "fun": lambda x: lin0 + lin @ x, "jac": lambda x: lin}
    torque = {"type": "ineq", "fun": torque_constraints, "jac": torque_jacobian}
    result = scipy.optimize.minimize(objective, x0, jac=True, method="SLSQP", constraints=[linear, torque],
                                     options={"maxiter": max_iterations, "ftol": 1e-7})
    x = result.x if feasible(result.x, 1e-7) else x0  # never return an infeasible series
    excitation = series(x)
    q, qd, qdd = excitation.evaluate(t_fine)
    tau = robot.inverse_dynamics(q, qd, qdd)
    margin = float(np.min(np.concatenate([(robot.upper - q.max(axis=0))[np.isfinite(robot.upper)],
                                          (q.min(axis=0) - robot.lower)[np.isfinite(robot.lower)], [np.inf]])))
    return ExcitationResult(
        excitation, condition_number(robot, *excitation.evaluate(t_cond)), initial,
        float(np.max(np.abs(qd).max(axis=0) / (vel / velocity_fraction))),
        float(np.max(np.abs(qdd).max(axis=0) / acc)),
        float(np.max(np.abs(tau).max(axis=0) / (effort / torque_fraction))),
        margin, int(result.nit), str(result.message))


def write_reference(path: str | Path, robot: Robot, excitation: FourierExcitation, rate: float, periods: int = 1,
                    ) -> Path:
    """The excitation sampled at ``rate`` [Hz] as a reference: ``.npz`` (t, q_ref, qd_ref, qdd_ref, the
    coefficients, joint names) or ``.csv`` (header ``t, <joint>..., qd_<joint>..., qdd_<joint>...``), SI units;
    written atomically. ``sim.simulate(robot, config, q_ref, qd_ref, qdd_ref)`` runs it as it is."""
    path = Path(path)
    t, q, qd, qdd = excitation.sample(rate, periods)
    buffer = io.BytesIO()
    if path.suffix == ".npz":
        np.savez(buffer, t=t, q_ref=q, qd_ref=qd, qdd_ref=qdd, period=excitation.period, a=excitation.a,
                 b=excitation.b, q0=excitation.q0, joint_names=np.array(robot.joint_names))
    elif path.suffix == ".csv":
        names = robot.joint_names
        header = ",".join(["t", *names, *(f"qd_{j}" for j in names), *(f"qdd_{j}" for j in names)])
        np.savetxt(buffer, np.column_stack([t, q, qd, qdd]), delimiter=",", fmt="%.12g", header=header,
                   comments="")
    else:
        raise ValueError(f"write_reference: {path}: expected a .npz or .csv file name")
    write_bytes(path, buffer.getvalue())
    return path


def read_reference(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, q_ref, qd_ref, qdd_ref) of a reference ``write_reference`` wrote (``.npz`` or ``.csv``), ready for
    ``sim.simulate(robot, config, q_ref, qd_ref, qdd_ref)`` (sampled at the loop's control rate)."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in ("t", "q_ref", "qd_ref", "qdd_ref") if k not in data.files]
            if missing:
                raise ValueError(f"read_reference: {path}: missing {', '.join(missing)}; arrays found: "
                                 f"{', '.join(sorted(data.files)) or 'none'}")
            return data["t"], data["q_ref"], data["qd_ref"], data["qdd_ref"]
    table = np.atleast_2d(np.loadtxt(path, delimiter=",", skiprows=1))
    n = (table.shape[1] - 1) // 3
    if table.shape[1] != 1 + 3 * n or n == 0:
        raise ValueError(f"read_reference: {path}: expected columns t, n positions, n velocities, n accelerations; "
                         f"got {table.shape[1]} columns")
    return table[:, 0], table[:, 1:1 + n], table[:, 1 + n:1 + 2 * n], table[:, 1 + 2 * n:]
