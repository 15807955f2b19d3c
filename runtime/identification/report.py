"""The identification report: Markdown, CSV, JSON and plots, written atomically into one folder.

``write_report(result, out)`` writes ``out/report.md`` (identified against nominal
base parameters with 95 % confidence intervals, residuals, and the torque
prediction on a validation log when one is given), ``parameters.csv``,
``result.json`` and the plots ``parameters.png|svg`` and ``validation.png|svg``.
The folder is built beside ``out`` and swapped in whole, so a reader sees the
old report or the new one, never a mix.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.files import umask
from ..core.robot import Robot
from ..plots.timeseries import figure
from .estimate import Identification, JointLog, Processed, process

Z95 = 1.959963984540054  # two-sided 95 % quantile of the normal distribution


@dataclass(frozen=True)
class Validation:
    """Torque prediction on a second log: processed data, predicted torques per estimate (K, n), RMS per joint."""

    data: Processed
    predicted: dict[str, np.ndarray]
    rms: dict[str, np.ndarray]
    source: str


def _swap_in(tmp: Path, out: Path) -> None:
    """Replace the folder ``out`` by ``tmp`` (two renames; the old one removed after)."""
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _fmt(value: float) -> str:
    return "" if not math.isfinite(value) else f"{value:.5g}"


def write_report(result: Identification, out: str | Path, robot: Robot, *, validation: Validation | None = None,
                 truth: np.ndarray | None = None, formats: Sequence[str] = ("png", "svg")) -> Path:
    """Write the report folder ``out`` (module docstring); ``truth``: the true base parameters when known (a
    simulated plant), added as a column with each estimate's error. Returns the report's path."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        os.chmod(tmp, 0o777 & ~umask())  # as mkdir would make it (mkdtemp's folders are 0700)
        _write(result, tmp, robot, validation, truth, formats)
        _swap_in(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out / "report.md"


def _write(result: Identification, folder: Path, robot: Robot, validation: Validation | None,
           truth: np.ndarray | None, formats: Sequence[str]) -> None:
    sets = robot.parameter_sets
    assert sets is not None
    names, nominal = result.names, result.nominal
    wls, ols = result.estimates["wls"], result.estimates["ols"]
    physical = result.estimates.get("physical")
    data = result.data
    lines = [f"# Identification of {result.robot}", "",
             f"{result.samples} samples ({data.rate:g} Hz filtered at {data.cutoff:g} Hz, zero phase, then "
             f"decimated), {robot.dof} joints, {len(names)} base parameters; cond(W_b) of the data = "
             f"{result.condition:.4g}.", "",
             "Estimates: ordinary least squares (OLS), weighted least squares (WLS: each joint's rows by 1/σ_j) with "
             "95 % confidence intervals (±1.96 σ)" + (", and the physically consistent fit (every link's mass "
             "positive, inertia positive definite, triangle inequality; drives ≥ 0)" if physical else "") + ".", ""]
    header = ["#", "base parameter", "unit", "nominal", "OLS", "WLS", "WLS 95 % CI", "σ %"]
    if physical:
        header.append("physical")
    if truth is not None:
        header += ["true", "WLS error", "|error| / σ"]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    rows = []
    for k, name in enumerate(names):
        theta, std = wls.theta[k], wls.std[k]
        rel = 100.0 * std / abs(theta) if theta != 0 else math.inf
        row = [str(k + 1), f"`{name}` = {sets.base_expressions[k]}" if name.endswith("R") else f"`{name}`",
               sets.base_units[k], _fmt(nominal[k]), _fmt(ols.theta[k]), _fmt(theta),
               f"[{_fmt(theta - Z95 * std)}, {_fmt(theta + Z95 * std)}]", f"{rel:.3g}"]
        if physical:
            row.append(_fmt(physical.theta[k]))
        if truth is not None:
            row += [_fmt(truth[k]), _fmt(theta - truth[k]), f"{abs(theta - truth[k]) / std:.2g}" if std > 0 else ""]
        lines.append("| " + " | ".join(row) + " |")
        rows.append(row)
    if sets.unidentifiable:
        lines += ["", "Unidentifiable (no effect on the torques): " + ", ".join(f"`{u}`" for u in sets.unidentifiable)
                  + "."]
    joints = robot.joint_names
    lines += ["", "## Residuals on the identification data (RMS)", "",
              "| estimate | " + " | ".join(joints) + " |", "|---|" + "---|" * len(joints)]
    for key, est in result.estimates.items():
        lines.append(f"| {key} | " + " | ".join(f"{v:.4g}" for v in est.residual_rms) + " |")
    if validation is not None:
        lines += ["", f"## Torque prediction on a validation log ({validation.source})", "",
                  "RMS error of the predicted torque against the measured one (both filtered alike) [N·m or N]:", "",
                  "| parameters | " + " | ".join(joints) + " | all |", "|---|" + "---|" * (len(joints) + 1)]
        for key, rms in validation.rms.items():
            lines.append(f"| {key} | " + " | ".join(f"{v:.4g}" for v in rms) + f" | {math.sqrt(np.mean(rms**2)):.4g} |")
        _plot_validation(validation, joints, folder / "validation", formats)
        lines += ["", "![validation](validation.png)"]
    _plot_parameters(result, truth, folder / "parameters", formats)
    lines += ["", "![parameters](parameters.png)", ""]
    (folder / "report.md").write_text("\n".join(lines), encoding="utf-8")
    csv_header = ["name", "unit", "nominal", "ols", "ols_std", "wls", "wls_std"] + (["physical"] if physical else []) \
        + (["true"] if truth is not None else [])
    csv = [",".join(csv_header)]
    for k, name in enumerate(names):
        values = [nominal[k], ols.theta[k], ols.std[k], wls.theta[k], wls.std[k]]
        values += [physical.theta[k]] if physical else []
        values += [truth[k]] if truth is not None else []
        csv.append(",".join([name, sets.base_units[k], *(f"{v:.12g}" for v in values)]))
    (folder / "parameters.csv").write_text("\n".join(csv) + "\n", encoding="utf-8")
    summary = {"robot": result.robot, "samples": result.samples, "condition": result.condition,
               "names": list(names), "expressions": list(sets.base_expressions), "nominal": nominal.tolist(),
               "estimates": {key: {"theta": est.theta.tolist(),
                                   "std": [None if not math.isfinite(s) else s for s in est.std.tolist()],
                                   "residual_rms": est.residual_rms.tolist(),
                                   **({"standard": est.standard.tolist()} if est.standard is not None else {})}
                             for key, est in result.estimates.items()}}
    if validation is not None:
        summary["validation"] = {"source": validation.source, "rms": {k: v.tolist() for k, v in validation.rms.items()}}
    if truth is not None:
        summary["truth"] = np.asarray(truth).tolist()
    (folder / "result.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")


def _save(fig: object, stem: Path, formats: Sequence[str]) -> None:
    for fmt in formats:
        fig.savefig(stem.with_name(f"{stem.name}.{fmt}"), format=fmt, dpi=110)  # type: ignore[attr-defined]


def _plot_parameters(result: Identification, truth: np.ndarray | None, stem: Path, formats: Sequence[str]) -> None:
    """Each base parameter's WLS estimate with its 95 % interval, relative to the largest of |nominal|, |estimate|
    (so that all fit one axis), beside the nominal (and true) values."""
    wls = result.best
    scale = np.maximum(np.maximum(np.abs(result.nominal), np.abs(wls.theta)), 1e-12)
    k = np.arange(len(result.names))
    fig = figure(max(8.0, 0.16 * len(k) + 2), 4.0)
    ax = fig.add_subplot(1, 1, 1)
    ax.errorbar(k, wls.theta / scale, yerr=Z95 * wls.std / scale, fmt="o", ms=3, color="#1b6e1b", capsize=2,
                label="WLS ± 95 %")
    ax.plot(k, result.nominal / scale, "x", color="#a02020", ms=4, label="nominal")
    if truth is not None:
        ax.plot(k, np.asarray(truth) / scale, "+", color="#2040a0", ms=6, label="true")
    ax.set_xticks(k, result.names, rotation=90, fontsize=6)
    ax.set_ylabel("value / max(|nominal|, |estimate|)")
    ax.set_ylim(-1.6, 1.6)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    _save(fig, stem, formats)


def _plot_validation(validation: Validation, joints: Sequence[str], stem: Path, formats: Sequence[str]) -> None:
    data = validation.data
    n = len(joints)
    fig = figure(9.0, 1.5 * n + 1)
    for j in range(n):
        ax = fig.add_subplot(n, 1, j + 1)
        ax.plot(data.t, data.tau[:, j], color="black", lw=1.0, label="measured")
        for key, tau in validation.predicted.items():
            ax.plot(data.t, tau[:, j], lw=0.8, ls="--" if key == "nominal" else "-", label=key)
        ax.set_ylabel(f"{joints[j]}", fontsize=7)
        ax.tick_params(labelsize=6)
        if j == 0:
            ax.legend(fontsize=6, ncol=4, loc="upper right")
    fig.axes[-1].set_xlabel("t [s]")
    _save(fig, stem, formats)


def validate(robot: Robot, result: Identification, log: JointLog, *, cutoff: float | None = None,
             decimate: int | None = None) -> Validation:
    """Predict the torques of a second log with every estimate of ``result`` and with the nominal model, processed
    as the identification data were (same cutoff unless given)."""
    data = process(log, cutoff=result.data.cutoff if cutoff is None else cutoff, decimate=decimate)
    w = robot.base_regressor(data.q, data.qd, data.qdd)
    predicted = {"nominal": w @ result.nominal, **{k: w @ e.theta for k, e in result.estimates.items()}}
    rms = {k: np.sqrt(np.mean((tau - data.tau) ** 2, axis=0)) for k, tau in predicted.items()}
    return Validation(data, predicted, rms, log.source)
