"""Identify the base parameters from logged joint data: filtering, least squares, a physically consistent fit.

From a log of joint positions q(t) and torques τ(t) (or motor currents i(t) with
joint-side torque constants, τ = k_t i):

1. Zero-phase low-pass (Butterworth, forward and backward: ``filtfilt``) of q,
   then q̇ and q̈ by central differences of the filtered q; τ gets the same
   filter, so that both sides of τ = Y_b(q, q̇, q̈) θ are delayed alike (not at
   all). The ends, where the filter has no data on one side, are cut.
2. Ordinary least squares on the stacked base regressor, θ = argmin |W θ − y|,
   with cov(θ) = σ² (WᵀW)⁻¹, σ² the residual variance (Gautier's identification
   with its standard deviations); weighted least squares with each joint's rows
   weighted by 1/σ_j, σ_j that joint's OLS residual deviation.
3. Optionally, a physically consistent estimate: every link's ten parameters
   through the log-Cholesky factor of its pseudo-inertia J = U Uᵀ (Rucker and
   Wensing 2022: m > 0, inertia positive definite and the triangle inequality
   all hold for any U), drives ≥ 0, fitted by ``scipy.optimize.least_squares`` to
   the same weighted residual, with a small pull towards the nominal model for
   the directions the data cannot see (the unidentifiable and regrouped ones).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.robot import Robot
from .excitation import require_scipy


class DataError(ValueError):
    """A log that cannot be used: names the file, the array, what was expected and what was there."""


@dataclass(frozen=True)
class JointLog:
    """Joint data at sample times ``t`` (K,) [s]: positions ``q`` (K, n) [rad or m], torques ``tau`` (K, n)
    [N·m or N]."""

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    source: str = "log"


def read_log(path: str | Path, robot: Robot, torque_constants: np.ndarray | None = None) -> JointLog:
    """A log file (``.npz``): ``t`` [s], the positions ``q_meas`` (encoder readings, as ``armgen simulate`` and
    ``sim.simulate`` log them beside the true ``q``) or ``q`` [rad or m], and ``tau`` [N·m or N], or ``current``
    [A] with ``torque_constant`` [N·m/A, joint side] (in the file or given here).

    Raises:
        DataError: a missing file or array, a wrong shape, non-finite values, times not increasing.
    """
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise DataError(f"{path}: no such log file") from None
    except (OSError, ValueError) as exc:
        raise DataError(f"{path}: not a .npz log ({exc})") from None
    with data:
        names = set(data.files)
        n = robot.dof

        def read(name: str) -> np.ndarray:
            try:  # an object array (pickled data) is refused by allow_pickle=False when it is read
                return np.asarray(data[name], dtype=float)
            except (TypeError, ValueError) as exc:
                raise DataError(f"{path}: {name}: expected an array of numbers ({exc})") from None

        def array(name: str, shape: tuple[int, ...]) -> np.ndarray:
            a = read(name)
            if a.shape != shape:
                raise DataError(f"{path}: {name}: expected shape {shape}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise DataError(f"{path}: {name}: expected finite numbers, got NaN or infinity")
            return a

        if "t" not in names:
            raise DataError(f"{path}: t: missing (sample times [s]); arrays found: {', '.join(sorted(names))}")
        t = read("t")
        if t.ndim != 1 or len(t) < 10:
            raise DataError(f"{path}: t: expected a vector of at least 10 sample times, got shape {t.shape}")
        k = len(t)
        q_name = "q_meas" if "q_meas" in names else "q" if "q" in names else None
        if q_name is None:
            raise DataError(f"{path}: q: missing (joint positions, or q_meas: encoder readings)")
        q = array(q_name, (k, n))
        if "tau" in names:
            tau = array("tau", (k, n))
        elif "current" in names:
            if torque_constants is None:
                if "torque_constant" not in names:
                    raise DataError(f"{path}: torque_constant: a log of motor currents needs the joint-side torque "
                                    f"constants [N·m/A] (in the file, or --torque-constants)")
                torque_constants = array("torque_constant", (n,))
            kt = np.broadcast_to(np.asarray(torque_constants, dtype=float), (n,))
            tau = array("current", (k, n)) * kt
        else:
            raise DataError(f"{path}: tau: missing (joint torques [N·m or N], or current with torque_constant)")
        t = array("t", (k,))
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise DataError(f"{path}: t: expected strictly increasing sample times")
    if np.max(dt) > 1.01 * np.min(dt):
        raise DataError(f"{path}: t: expected a constant sample rate (resample the log first), got steps "
                        f"{np.min(dt):.6g} to {np.max(dt):.6g} s")
    return JointLog(t, q, tau, str(path))


@dataclass(frozen=True)
class Processed:
    """Filtered, differentiated and decimated samples, each (K, n)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    cutoff: float
    rate: float


def process(log: JointLog, cutoff: float = 10.0, order: int = 4, decimate: int | None = None) -> Processed:
    """Zero-phase low-pass of q and τ at ``cutoff`` [Hz] (Butterworth of ``order``, run forward and back), q̇ and
    q̈ by central differences of the filtered q, the ends (three filter time constants) cut, every ``decimate``-th
    sample kept: by default down to about 4 x the cutoff, where the filtered noise of neighbouring rows is little
    correlated, so that the least-squares standard deviations (which take the rows as independent) mean what
    they say."""
    scipy = require_scipy()
    rate = 1.0 / float(np.median(np.diff(log.t)))
    if not 0 < cutoff < rate / 2:
        raise DataError(f"{log.source}: cutoff: expected a frequency between 0 and half the sample rate "
                        f"({rate / 2:g} Hz), got {cutoff}")
    sos = scipy.signal.butter(order, cutoff, fs=rate, output="sos")
    q = scipy.signal.sosfiltfilt(sos, log.q, axis=0)
    tau = scipy.signal.sosfiltfilt(sos, log.tau, axis=0)
    dt = 1.0 / rate
    qd = np.gradient(q, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    cut = max(2, int(3 * rate / (2 * math.pi * cutoff)) * order)
    if len(log.t) <= 2 * cut + 10:
        raise DataError(f"{log.source}: t: {len(log.t)} samples are too few for a {cutoff:g} Hz filter at "
                        f"{rate:g} Hz ({cut} samples are cut at each end)")
    if decimate is None:
        decimate = max(1, int(rate / (4.0 * cutoff)))
    keep = slice(cut, len(log.t) - cut, max(1, int(decimate)))
    return Processed(log.t[keep], q[keep], qd[keep], qdd[keep], tau[keep], float(cutoff), rate)


@dataclass(frozen=True)
class Estimate:
    """One estimate of the base parameters: values (b,), standard deviations (b,) (NaN: not computed), and the
    residual RMS per joint on the fitted data [N·m or N]."""

    method: str
    theta: np.ndarray
    std: np.ndarray
    residual_rms: np.ndarray
    standard: np.ndarray | None = None  # the physically consistent fit: its full standard parameter vector


@dataclass(frozen=True)
class Identification:
    """What ``identify`` found: the estimates (``ols``, ``wls`` and optionally ``physical``), the condition number
    of the stacked base regressor of the data, and the processed data."""

    robot: str
    names: tuple[str, ...]
    nominal: np.ndarray
    estimates: dict[str, Estimate]
    condition: float
    samples: int
    data: Processed
    notes: list[str] = field(default_factory=list)

    @property
    def best(self) -> Estimate:
        """The weighted least-squares estimate (the one with meaningful standard deviations)."""
        return self.estimates["wls"]


def stack(robot: Robot, data: Processed) -> tuple[np.ndarray, np.ndarray]:
    """(W (K, n, b), y (K, n)): the base regressor at the processed states and the torques."""
    return robot.base_regressor(data.q, data.qd, data.qdd), data.tau


def _least_squares(w: np.ndarray, y: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """θ, std(θ), residual RMS per joint of min Σ ((W θ − y)_kj w_j)²; cov = (WᵀΣ⁻¹W)⁻¹ scaled by the weighted
    residual variance (1 when the weights are the true 1/σ_j), inflated by (1 + ρ)/(1 − ρ), ρ the residuals' mean
    lag-one autocorrelation over time: filtered residuals are not independent from row to row, and taking them
    so understates σ (the variance of a mean of AR(1) noise)."""
    k, n, b = w.shape
    a = (w * weights[None, :, None]).reshape(k * n, b)
    r = (y * weights[None, :]).reshape(k * n)
    theta, *_ = np.linalg.lstsq(a, r, rcond=None)
    residual = (w @ theta - y)
    dof = max(1, k * n - b)
    variance = float(np.sum((residual * weights) ** 2)) / dof
    if k > 2:
        e = residual - residual.mean(axis=0)
        rho = float(np.mean(np.sum(e[1:] * e[:-1], axis=0) / np.maximum(np.sum(e * e, axis=0), 1e-300)))
        rho = min(max(rho, 0.0), 0.95)
        variance *= (1.0 + rho) / (1.0 - rho)
    gram_inv = np.linalg.pinv(a.T @ a)
    std = np.sqrt(np.maximum(np.diag(gram_inv) * variance, 0.0))
    return theta, std, np.sqrt(np.mean(residual**2, axis=0))


def ordinary_least_squares(w: np.ndarray, y: np.ndarray) -> Estimate:
    theta, std, rms = _least_squares(w, y, np.ones(w.shape[1]))
    return Estimate("ols", theta, std, rms)


def joint_weights(ols: Estimate, y: np.ndarray) -> np.ndarray:
    """Gautier's weights 1/σ_j, σ_j the RMS of joint j's OLS residual (floored for an exact fit)."""
    return 1.0 / np.maximum(ols.residual_rms, 1e-12 * max(1.0, float(np.max(np.abs(y)))))


def weighted_least_squares(w: np.ndarray, y: np.ndarray, ols: Estimate | None = None) -> Estimate:
    """Gautier's weighting: each joint's rows by ``joint_weights`` (``ols``: the OLS estimate, if at hand)."""
    if ols is None:
        ols = ordinary_least_squares(w, y)
    theta, std, rms = _least_squares(w, y, joint_weights(ols, y))
    return Estimate("wls", theta, std, rms)


# ---------------------------------------------------------------------------
# Physically consistent estimate: log-Cholesky parametrisation of each link's pseudo-inertia


def pseudo_inertia(pi_link: np.ndarray) -> np.ndarray:
    """J (4×4) of a link's ten parameters (m, h, I about the origin): [[½ tr(I) 1 − I, h], [hᵀ, m]]."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = pi_link
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    j = np.zeros((4, 4))
    j[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    j[:3, 3] = j[3, :3] = (hx, hy, hz)
    j[3, 3] = m
    return j


def link_parameters(j: np.ndarray) -> np.ndarray:
    """The ten parameters of a pseudo-inertia J (inverse of ``pseudo_inertia``)."""
    sigma = j[:3, :3]
    inertia = np.trace(sigma) * np.eye(3) - sigma
    return np.array([j[3, 3], *j[:3, 3], inertia[0, 0], inertia[0, 1], inertia[1, 1], inertia[0, 2], inertia[1, 2],
                     inertia[2, 2]])


def _from_log_cholesky(x: np.ndarray) -> np.ndarray:
    """J = U Uᵀ, U = e^α [[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]]."""
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = x
    e_alpha, e1, e2, e3 = np.exp(np.clip((alpha, d1, d2, d3), -60.0, 60.0))  # a trial step may go far out
    u = e_alpha * np.array([[e1, s12, s13, t1], [0.0, e2, s23, t2], [0.0, 0.0, e3, t3], [0.0, 0.0, 0.0, 1.0]])
    return u @ u.T


def _to_log_cholesky(j: np.ndarray) -> np.ndarray:
    """The inverse of ``_from_log_cholesky`` for a positive definite J (an upper-triangular factor)."""
    p = np.eye(4)[::-1]
    lower = np.linalg.cholesky(p @ j @ p)  # J = U Uᵀ with U = P L P upper triangular
    u = p @ lower @ p
    alpha = math.log(u[3, 3])
    v = u / u[3, 3]
    return np.array([alpha, math.log(v[0, 0]), math.log(v[1, 1]), math.log(v[2, 2]), v[0, 1], v[1, 2], v[0, 2],
                     v[0, 3], v[1, 3], v[2, 3]])


def physical_estimate(robot: Robot, w: np.ndarray, y: np.ndarray, weights: np.ndarray, *, prior: float = 1e-3
                      ) -> Estimate:
    """The physically consistent fit (module docstring, step 3): link parameters through log-Cholesky factors,
    drive parameters ≥ 0 (Coulomb may be of either sign only if the model's is), least squares on the weighted
    torque residual plus ``prior`` x (the standard parameters' deviation from nominal, each scaled by its
    nominal size), started at the nominal model."""
    scipy = require_scipy()
    sets = robot.parameter_sets
    assert sets is not None
    n = robot.dof
    p = len(sets.names)
    k_matrix = sets.standard_to_base
    nominal = sets.nominal
    x0_links = []
    for j in range(n):
        jm = pseudo_inertia(nominal[10 * j:10 * j + 10])
        scale = max(float(np.trace(jm)), 1e-6)
        x0_links.append(_to_log_cholesky(jm + 1e-6 * scale * np.eye(4)))  # a massless link: just off singular
    drive0 = nominal[10 * n:]
    x0 = np.concatenate([*x0_links, drive0])
    lower = np.concatenate([np.full(10 * n, -np.inf), np.zeros(p - 10 * n)])
    x0 = np.maximum(x0, lower)
    scale = np.maximum(np.abs(nominal), 1e-3 * max(1.0, float(np.max(np.abs(nominal)))))
    k, _, b = w.shape
    a = (w * weights[None, :, None]).reshape(k * n, b) @ k_matrix  # in the standard parameters
    r = (y * weights[None, :]).reshape(k * n)
    lam = math.sqrt(prior * k * n)

    def standard(x: np.ndarray) -> np.ndarray:
        links = [link_parameters(_from_log_cholesky(x[10 * j:10 * j + 10])) for j in range(n)]
        return np.concatenate([*links, x[10 * n:]])

    def residual(x: np.ndarray) -> np.ndarray:
        pi = standard(x)
        return np.concatenate([a @ pi - r, lam * (pi - nominal) / scale])

    def jacobian(x: np.ndarray) -> np.ndarray:
        # dπ/dx is block diagonal (10 x 10 per link, the identity for the drives): central differences of the
        # small map, then the chain rule through the linear residual.
        d = np.eye(p)
        h = 1e-6
        for j in range(n):
            xs = x[10 * j:10 * j + 10]
            for c in range(10):
                e = np.zeros(10)
                e[c] = h
                d[10 * j:10 * j + 10, 10 * j + c] = (link_parameters(_from_log_cholesky(xs + e))
                                                     - link_parameters(_from_log_cholesky(xs - e))) / (2 * h)
        return np.vstack([a @ d, (lam / scale)[:, None] * d])

    result = scipy.optimize.least_squares(residual, x0, jac=jacobian, bounds=(lower, np.full(p, np.inf)),
                                          method="trf", max_nfev=100)
    pi = standard(result.x)
    theta = k_matrix @ pi
    rms = np.sqrt(np.mean((w @ theta - y) ** 2, axis=0))
    return Estimate("physical", theta, np.full(b, np.nan), rms, standard=pi)


def identify(robot: Robot, log: JointLog, *, cutoff: float = 10.0, decimate: int | None = None, physical: bool = False
             ) -> Identification:
    """Identify ``robot``'s base parameters from ``log`` (module docstring): OLS, WLS and optionally the physically
    consistent estimate.

    Raises:
        DataError: a log too short for the filter, or too little excitation (rank-deficient regressor).
    """
    if robot.parameter_sets is None or "base_regressor" not in robot.functions:
        raise DataError(f"identify: {robot.name} has no base_regressor (derive it with its dynamics)")
    data = process(log, cutoff=cutoff, decimate=decimate)
    w, y = stack(robot, data)
    b = w.shape[2]
    s = np.linalg.svd(w.reshape(-1, b), compute_uv=False)
    condition = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    if not math.isfinite(condition) or condition > 1e10 or len(data.t) * robot.dof < 2 * b:
        raise DataError(f"{log.source}: the data do not excite all {b} base parameters (cond(W_b) = {condition:.3g} "
                        f"over {len(data.t)} samples): use an excitation trajectory (optimise_excitation)")
    ols = ordinary_least_squares(w, y)
    estimates = {"ols": ols, "wls": weighted_least_squares(w, y, ols)}
    if physical:
        estimates["physical"] = physical_estimate(robot, w, y, joint_weights(ols, y))
    sets = robot.parameter_sets
    return Identification(robot.name, sets.base_names, np.array(sets.base_nominal), estimates, condition,
                          len(data.t), data)
