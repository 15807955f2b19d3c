"""Results of closed-loop simulations (``armgen.runtime.sim``): statistics, Markdown tables, rate comparisons.

    >>> from armgen.runtime import sim
    >>> result = sim.simulate(robot, config, q_ref, qd_ref, qdd_ref)
    >>> print(sim.summary_table(result, settle=0.5, robot=robot))
    >>> cmp = sim.compare_rates(robot, config, duration=10.0)   # 166.67 Hz and 5 kHz
    >>> print(cmp.table()); cmp.verdict()

Units in tables: tracking and estimation errors in mrad (revolute) or mm
(prismatic); angles in deg (or mm); torques in N·m (or N); times in s.
Statistics skip the first ``settle`` seconds (the reference's ease-in and
the filters' start-up). The plots of these results are in
``armgen.runtime.plots.timeseries``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.robot import Robot
from . import loop as sim  # the loop module, spelled as users know it (sim.SimResult, sim.simulate)
from .references import reference

# The seed report's two control rates [Hz]: Ts = 6 ms and 0.2 ms (spec: welding7.md, "Control, as the report ran it").
REPORT_RATES: tuple[float, float] = (1000.0 / 6.0, 5000.0)
SETTLE = 0.5  # [s] skipped by the statistics by default
# The torque noise figure's window [s]: content faster than a 20 ms moving average (~50 Hz and up) is what no
# motion of an arm this size asks for and what a drive turns into heat and audible chatter.
NOISE_WINDOW = 0.02
NOISE_LIMIT = 0.01  # the figure's budget: 1 % of the joint's effort limit


@dataclass(frozen=True)
class JointLabel:
    """How one joint is shown: its name, whether it is prismatic, and the units that follow from it."""

    name: str
    prismatic: bool = False

    @property
    def error_unit(self) -> str:
        """Unit of tracking/estimation errors (values are SI × 1000)."""
        return "mm" if self.prismatic else "mrad"

    @property
    def position_unit(self) -> str:
        return "mm" if self.prismatic else "deg"

    @property
    def torque_unit(self) -> str:
        return "N" if self.prismatic else "N·m"

    def position_scale(self) -> float:
        """SI [rad or m] → ``position_unit``."""
        return 1000.0 if self.prismatic else 180.0 / math.pi


def joint_labels(n: int, robot: Robot | None = None) -> list[JointLabel]:
    """Labels for ``n`` joints: the robot's names and types, else ``q1``..``qn``, revolute."""
    if robot is None:
        return [JointLabel(f"q{i + 1}") for i in range(n)]
    if robot.dof != n:
        raise ValueError(f"report: the result has {n} joints, robot {robot.name} has {robot.dof}")
    return [JointLabel(j.name, j.type == "prismatic") for j in robot.joints]


def rate_label(rate: float) -> str:
    """``166.67 Hz``, ``5000 Hz``."""
    return f"{rate:.0f} Hz" if abs(rate - round(rate)) < 1e-6 else f"{rate:.2f} Hz"


def control_rate(result: sim.SimResult) -> float:
    """The control rate the loop really ran at [Hz]: 1 / (t[1] − t[0]) (the configured rate rounded so that
    the physics rate is a whole multiple of it), else the configured rate."""
    if len(result.t) >= 2:
        return float(1.0 / (result.t[1] - result.t[0]))
    return float(result.config.control_rate)


def _num(x: float) -> str:
    """A table cell: 4 significant digits (what the tests read back)."""
    if not math.isfinite(x):
        return "–"
    return f"{x:.4g}"


def _markdown(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# Statistics


@dataclass(frozen=True)
class Overall:
    """All joints together (only when they share units): RMS and max |q − q_ref| [rad or m], peak |τ|."""

    rms_error: float
    max_error: float
    peak_torque: float
    rms_estimate_error: float
    rms_measurement_error: float


def _summarize(result: sim.SimResult, settle: float) -> list[sim.JointSummary]:
    """``sim.summarize``, with a clear error when nothing is left after ``settle``."""
    if not np.any(result.t >= settle):
        end = result.t[-1] if len(result.t) else 0.0
        raise ValueError(f"report: no samples at t >= settle = {settle:g} s (the run ends at t = {end:g} s): "
                         "simulate longer or settle less")
    return sim.summarize(result, settle)


def overall(result: sim.SimResult, settle: float = SETTLE) -> Overall:
    """RMS over every joint and sample after ``settle`` [s] (sqrt of the mean of all squared errors), maxima."""
    _summarize(result, settle)
    keep = result.t >= settle
    e = result.q[keep] - result.q_ref[keep]
    est = result.q_est[keep] - result.q[keep]
    meas = result.q_meas[keep] - result.q[keep]

    def rms(a: np.ndarray) -> float:
        return float(np.sqrt(np.mean(a**2)))

    return Overall(rms(e), float(np.max(np.abs(e))), float(np.max(np.abs(result.tau[keep]))), rms(est), rms(meas))


def noise_figure(t: np.ndarray, tau: np.ndarray, window: float = NOISE_WINDOW, settle: float = 0.0) -> np.ndarray:
    """The torque noise figure of samples ``tau`` (K,) or (K, n) at times ``t`` (K,) [N·m or N]: RMS over
    t ≥ ``settle`` of τ minus its centred moving average over ``window`` seconds (round(window × rate)
    samples, at least 1; samples whose window reaches past either end are left out, so the run's edges do
    not count as noise). The one definition: summaries, plots and the demo all use it."""
    t, tau = np.asarray(t, dtype=float), np.asarray(tau, dtype=float)
    one = tau.ndim == 1
    tau = tau.reshape(len(tau), -1)
    zero = np.zeros(tau.shape[1])
    rate = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    width = max(1, round(window * rate))
    if len(tau) < width:
        return zero[0] if one else zero
    csum = np.vstack([np.zeros((1, tau.shape[1])), np.cumsum(tau, axis=0)])
    average = (csum[width:] - csum[:-width]) / width  # average[i] over samples i .. i + width - 1
    start = (width - 1) // 2  # the sample each window is centred on
    centre = tau[start:start + len(average)]
    keep = t[start:start + len(average)] >= settle
    out = np.sqrt(np.mean((centre - average)[keep] ** 2, axis=0)) if np.any(keep) else zero
    return out[0] if one else out


def torque_noise(result: sim.SimResult, settle: float = SETTLE, window: float = NOISE_WINDOW) -> np.ndarray:
    """``noise_figure`` of a run's commanded torques after ``settle`` seconds, per joint [N·m or N]."""
    _summarize(result, settle)
    return noise_figure(result.t, result.tau, window, settle)


def limit_dict(result: sim.SimResult, robot: Robot | None = None) -> dict[str, Any]:
    """Per joint that reached a limit: samples and first time at the effort and velocity limits (JSON)."""
    labels = joint_labels(result.q.shape[1], robot)
    dt = 1.0 / control_rate(result)
    return {lab.name: {"effort_samples": h.effort_samples, "effort_s": h.effort_samples * dt,
                       "effort_first_s": h.effort_first_s, "velocity_samples": h.velocity_samples,
                       "velocity_s": h.velocity_samples * dt, "velocity_first_s": h.velocity_first_s}
            for lab, h in zip(labels, result.limits_hit, strict=False) if h.effort_samples or h.velocity_samples}


def _effort(robot: Robot | None, n: int) -> np.ndarray:
    if robot is None:
        return np.full(n, math.nan)
    return np.array([getattr(j, "effort", math.nan) for j in robot.joints])


def summary_dict(result: sim.SimResult, settle: float = SETTLE, robot: Robot | None = None) -> dict[str, Any]:
    """The numbers of ``summary_table`` in SI units [rad or m, N·m or N], for JSON files."""
    labels = joint_labels(result.q.shape[1], robot)
    rows = _summarize(result, settle)
    noise = torque_noise(result, settle)
    effort = _effort(robot, len(labels))
    out: dict[str, Any] = {
        "controller": result.config.controller,
        "control_rate_hz": control_rate(result),
        "physics_rate_hz": result.config.physics_rate or result.config.control_rate,
        "status": result.status,
        "status_line": result.status_line(),
        "limits_hit": limit_dict(result, robot),
        "duration_s": float(len(result.t) / control_rate(result)),
        "settle_s": settle,
        "torque_noise_window_s": NOISE_WINDOW,
        "joints": {lab.name: {"rms_error": r.rms_error, "max_error": r.max_error, "peak_torque": r.peak_torque,
                              "rms_estimate_error": r.rms_estimate_error,
                              "rms_measurement_error": r.rms_measurement_error,
                              "torque_noise": float(v),
                              "torque_noise_of_effort": float(v / e) if math.isfinite(e) and e > 0 else None}
                   for lab, r, v, e in zip(labels, rows, noise, effort, strict=True)},
    }
    if len({lab.prismatic for lab in labels}) == 1:
        out["all"] = vars(overall(result, settle))
    if result.status != "ok":
        out["failed_at_s"], out["failed_joint"] = result.failed_at, result.failed_joint
    return out


def summary_table(result: sim.SimResult, settle: float = SETTLE, robot: Robot | None = None) -> str:
    """Per-joint tracking as a Markdown table (statistics over t ≥ ``settle`` [s]).

    Columns: RMS and max |q − q_ref| [mrad or mm], peak |τ| [N·m or N], RMS of
    the filter's estimate error |q_est − q| and of the raw encoder reading
    error |q_meas − q| [mrad or mm] and their ratio (below 1: the filter helps).
    An ``all`` row (RMS over every joint and sample, maxima over all) is added
    when every joint has the same units. ``robot`` gives joint names and types
    (default: ``q1``..``qn``, revolute).
    """
    labels = joint_labels(result.q.shape[1], robot)
    same = len({lab.prismatic for lab in labels}) == 1
    eu = labels[0].error_unit if same else "mrad or mm"
    tu = labels[0].torque_unit if same else "N·m or N"
    header = ["joint", f"RMS error [{eu}]", f"max error [{eu}]", f"peak torque [{tu}]",
              f"torque noise [{tu}]", "noise/effort [%]",
              f"estimate RMS [{eu}]", f"measurement RMS [{eu}]", "estimate/measurement"]
    rows = []
    noise = torque_noise(result, settle)
    effort = _effort(robot, len(labels))
    stats: list[tuple[str, Any, float, float]] = [
        (lab.name if same else f"{lab.name} [{lab.error_unit}, {lab.torque_unit}]", s, v, e)
        for lab, s, v, e in zip(labels, _summarize(result, settle), noise, effort, strict=True)]
    if same:
        stats.append(("all", overall(result, settle), float(np.max(noise)),
                      float(np.max(100.0 * noise / effort)) if np.all(effort > 0) else math.nan))
    for i, (name, s, v, e) in enumerate(stats):
        share = e if i == len(labels) else 100.0 * v / e if e > 0 else math.nan
        ratio = s.rms_estimate_error / s.rms_measurement_error if s.rms_measurement_error > 0 else math.nan
        rows.append([name, _num(1e3 * s.rms_error), _num(1e3 * s.max_error), _num(s.peak_torque), _num(v),
                     _num(share), _num(1e3 * s.rms_estimate_error), _num(1e3 * s.rms_measurement_error),
                     _num(ratio)])
    text = _markdown(header, rows)
    return text + (f"\n\nTorque noise: RMS of τ minus its {1e3 * NOISE_WINDOW:g} ms moving average (the all row: "
                   "the largest). Status: " + result.status_line())


def describe(result: sim.SimResult, robot: Robot | None = None) -> str:
    """One line: controller, rates, integrator, filter, noise, duration, status."""
    c = result.config
    physics = c.physics_rate or c.control_rate
    name = f"{robot.name}: " if robot is not None else ""
    kalman = f"report filter (A, Q, R) = {c.report_filter}" if c.controller == "report" else f"Kalman {c.kalman}"
    seconds = len(result.t) / control_rate(result)
    lag = f", torque lag {c.torque_bandwidth:g} Hz" if c.torque_bandwidth > 0 else ""
    return (f"{name}{c.controller} at {rate_label(control_rate(result))}, {c.integrator} physics at "
            f"{rate_label(physics)}, {kalman}, encoder σ {_setting(c.encoder_std)} step "
            f"{_setting(c.encoder_resolution)}, disturbance σ {_setting(c.disturbance_std)}{lag}, seed {c.seed}; "
            f"{seconds:g} s simulated, status {result.status_line()}")


def _setting(value: Any) -> str:
    """A per-joint setting: one number, or the list when they differ."""
    values = np.atleast_1d(np.asarray(value, dtype=float))
    return f"{values[0]:.3g}" if np.all(values == values[0]) else "[" + ", ".join(f"{v:.3g}" for v in values) + "]"


# ---------------------------------------------------------------------------
# Two control rates


@dataclass(frozen=True)
class RateComparison:
    """One controller at two control rates: ``results[rate]`` (``rates[0]`` the lower), statistics after
    ``settle`` [s]. ``labels`` name the joints."""

    results: dict[float, sim.SimResult]
    rates: tuple[float, float]
    settle: float
    labels: tuple[JointLabel, ...]

    def rms(self, rate: float) -> np.ndarray:
        """Per-joint RMS tracking error at ``rate`` [rad or m]."""
        return np.array([s.rms_error for s in _summarize(self.results[rate], self.settle)])

    def max(self, rate: float) -> np.ndarray:
        """Per-joint max |q − q_ref| at ``rate`` [rad or m]."""
        return np.array([s.max_error for s in _summarize(self.results[rate], self.settle)])

    def ratio(self) -> np.ndarray:
        """Per joint: RMS error at the lower rate ÷ at the higher rate (above 1: the higher rate tracks better)."""
        low, high = self.rates
        return self.rms(low) / self.rms(high)

    def overall_ratio(self) -> float:
        """RMS over all joints at the lower rate ÷ at the higher rate."""
        low, high = self.rates
        return overall(self.results[low], self.settle).rms_error / overall(self.results[high], self.settle).rms_error

    def verdict(self) -> str:
        """One sentence, with numbers: does the higher rate track better?"""
        low, high = self.rates
        a = overall(self.results[low], self.settle).rms_error
        b = overall(self.results[high], self.settle).rms_error
        better = int(np.sum(self.rms(high) < self.rms(low)))
        n = len(self.labels)
        unit = self.labels[0].error_unit
        status = [f"{rate_label(r)} {self.results[r].status_line()}" for r in self.rates
                  if self.results[r].status != "ok"]
        head = f"{self.results[high].config.controller}: "
        if b < a:
            text = (f"{head}{rate_label(high)} tracks better than {rate_label(low)}: RMS error {_num(1e3 * b)} vs "
                    f"{_num(1e3 * a)} {unit} over all joints ({a / b:.3g}× lower), lower on {better} of {n} joints")
        else:
            text = (f"{head}{rate_label(high)} does NOT track better than {rate_label(low)}: RMS error "
                    f"{_num(1e3 * b)} vs {_num(1e3 * a)} {unit} over all joints (ratio {a / b:.3g}), lower on "
                    f"{better} of {n} joints")
        return text + (f" (not ok: {'; '.join(status)})" if status else "")

    def table(self) -> str:
        """Markdown: per joint RMS and max error at both rates and their ratios, peak torque at both rates."""
        low, high = self.rates
        same = len({lab.prismatic for lab in self.labels}) == 1
        eu = self.labels[0].error_unit if same else "mrad or mm"
        lo, hi = rate_label(low), rate_label(high)
        header = ["joint", f"RMS {lo} [{eu}]", f"RMS {hi} [{eu}]", f"RMS {lo}/{hi}", f"max {lo} [{eu}]",
                  f"max {hi} [{eu}]", f"max {lo}/{hi}", f"peak τ {lo}", f"peak τ {hi}", f"τ noise {lo}",
                  f"τ noise {hi}"]
        s_lo, s_hi = _summarize(self.results[low], self.settle), _summarize(self.results[high], self.settle)
        stats: list[tuple[str, Any, Any]] = [(lab.name, a, b) for lab, a, b in zip(self.labels, s_lo, s_hi,
                                                                                    strict=True)]
        if same:
            stats.append(("all", overall(self.results[low], self.settle), overall(self.results[high], self.settle)))
        noise_lo, noise_hi = (torque_noise(self.results[r], self.settle) for r in (low, high))
        rows = []
        for i, (name, a, b) in enumerate(stats):
            n_lo, n_hi = (float(np.max(v)) if i == len(self.labels) else float(v[i]) for v in (noise_lo, noise_hi))
            rows.append([name, _num(1e3 * a.rms_error), _num(1e3 * b.rms_error), _num(a.rms_error / b.rms_error),
                         _num(1e3 * a.max_error), _num(1e3 * b.max_error), _num(a.max_error / b.max_error),
                         _num(a.peak_torque), _num(b.peak_torque), _num(n_lo), _num(n_hi)])
        return _markdown(header, rows)

    def to_dict(self) -> dict[str, Any]:
        """For JSON: per rate the ``summary_dict``, and the ratios."""
        return {"rates_hz": list(self.rates), "settle_s": self.settle,
                "by_rate": {f"{r:.4f}": summary_dict(self.results[r], self.settle) for r in self.rates},
                "rms_ratio_low_over_high": dict(zip([lab.name for lab in self.labels], self.ratio().tolist(),
                                                    strict=True)),
                "overall_rms_ratio_low_over_high": self.overall_ratio(),
                "higher_rate_tracks_better": bool(self.overall_ratio() > 1.0),
                "verdict": self.verdict()}


def compare_rates(robot: Robot | None, config: sim.ControlConfig | None = None, q_home: np.ndarray | None = None,
                  *, duration: float = 10.0, rates: tuple[float, float] = REPORT_RATES, settle: float = SETTLE,
                  amplitude: float = 0.3, reference_seed: int = 0,
                  results: Mapping[float, sim.SimResult] | Sequence[sim.SimResult] | None = None,
                  raise_on_failure: bool = False, echo: bool = False) -> RateComparison:
    """One controller at two control rates, side by side.

    Either runs ``config`` at each of ``rates`` [Hz] (default the report's
    166.67 Hz and 5 kHz) over the same smooth reference (``sim.smooth_reference``
    from ``q_home``, ``duration`` [s], ``amplitude`` [rad], ``reference_seed``)
    sampled at each rate, with the plant integrated at ``config.physics_rate``
    (default: the higher rate, so both runs see the same physics), or takes
    ``results`` already run (two ``SimResult``, or a mapping rate → result).
    A run that diverges or leaves the limits is kept, partial, unless
    ``raise_on_failure``. ``echo``: also print the verdict and the table.

    Raises:
        ValueError: ``physics_rate`` not a whole multiple of a rate, bad rates.
        sim.SimulationError: with ``raise_on_failure``.
    """
    if results is not None:
        given = list(results.values()) if isinstance(results, Mapping) else list(results)
        if len(given) != 2:
            raise ValueError(f"compare_rates: expected two results, got {len(given)}")
        by_rate = {control_rate(r): r for r in given}
        if len(by_rate) != 2:
            raise ValueError("compare_rates: the two results have the same control rate")
        rates = (min(by_rate), max(by_rate))
        n = given[0].q.shape[1]
        return _echo(RateComparison(dict(sorted(by_rate.items())), rates, settle, tuple(joint_labels(n, robot))),
                     echo)
    if robot is None:
        raise ValueError("compare_rates: give a robot to run, or results")
    config = sim.ControlConfig() if config is None else config
    sim.validate_config(config, "ControlConfig", robot.dof)
    if len(rates) != 2 or not all(isinstance(r, (int, float)) and math.isfinite(r) and r > 0 for r in rates) \
            or rates[0] == rates[1]:
        raise ValueError(f"compare_rates: expected two different positive rates, got {rates!r}")
    rates = (min(rates), max(rates))
    physics = config.physics_rate or rates[1]
    out: dict[float, sim.SimResult] = {}
    for rate in rates:
        c = config.with_(control_rate=rate, physics_rate=physics)
        _, q, qd, qdd = reference(robot, c, duration, q_home, amplitude=amplitude, seed=reference_seed)
        out[rate] = sim.simulate(robot, c, q, qd, qdd, raise_on_failure=raise_on_failure)
    return _echo(RateComparison(out, rates, settle, tuple(joint_labels(robot.dof, robot))), echo)


def _echo(comparison: RateComparison, echo: bool) -> RateComparison:
    if echo:
        print(comparison.verdict())
        print(comparison.table())
    return comparison
