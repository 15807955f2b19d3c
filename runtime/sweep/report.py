"""What people look at after a study: the summary, the Pareto fronts and the sensitivity of each axis.

``write_report(study, rows, out)`` writes (each atomically):

* ``summary.md``: the study, pass / fail / error counts, the best passing variant per objective, the Pareto
  set of the passing variants over (motor mass, max path error, min motor margin), the reasons for failing
  (grouped) and the errors;
* ``pareto.png``: total motor mass against max path error, coloured by the smallest motor margin, the
  two-objective front drawn and the three-objective Pareto set marked;
* ``sensitivity_<axis>.png`` per axis: max path error, motor mass, min margin and the pass rate against the axis
  (every variant a dot, the median per level a line).

``pareto_mask`` and ``OBJECTIVES`` are the definitions the summary and the plots share.
"""

from __future__ import annotations

import io
import itertools
import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import results
from .study import Axis, Study

if TYPE_CHECKING:
    from .runner import StudyRun

__all__ = ["OBJECTIVES", "PARETO", "best_by_objective", "pareto_mask", "write_report"]

# column -> (label with unit, sense: +1 minimise, -1 maximise)
OBJECTIVES: dict[str, tuple[str, int]] = {
    "path_error_max_mm": ("max path error [mm]", 1),
    "path_error_rms_mm": ("RMS path error [mm]", 1),
    "motor_mass_kg": ("total motor mass [kg]", 1),
    "margin_min_pct": ("smallest motor margin [%]", -1),
    "peak_torque_pct_of_limit": ("peak torque [% of effort limit]", 1),
}
PARETO = ("motor_mass_kg", "path_error_max_mm", "margin_min_pct")
MAX_TABLE = 20  # rows of the Pareto table in the summary


def _number(row: dict[str, Any], key: str) -> float:
    value = row.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return math.nan
    return float(value)


def pareto_mask(points: np.ndarray) -> np.ndarray:
    """Which rows of ``points`` (N, k), every column to be minimised, no other row dominates (at most as
    large in every column and smaller in one). Rows with a NaN are never on the front."""
    points = np.asarray(points, dtype=float)
    finite = np.all(np.isfinite(points), axis=1)
    mask = finite.copy()
    idx = np.flatnonzero(finite)
    sub = points[idx]
    for a, i in enumerate(idx):
        others = np.all(sub <= sub[a], axis=1) & np.any(sub < sub[a], axis=1)
        if np.any(others):
            mask[i] = False
    return mask


def _passing(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r.get("status") == "pass"]


def best_by_objective(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any] | None]:
    """Per objective, the passing row that is best (ties: the lower variant index)."""
    good = _passing(rows)
    out: dict[str, dict[str, Any] | None] = {}
    for key, (_, sense) in OBJECTIVES.items():
        scored = [(sense * _number(r, key), int(r["variant"]), r) for r in good if math.isfinite(_number(r, key))]
        out[key] = min(scored, key=lambda s: (s[0], s[1]))[2] if scored else None
    return out


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else "–"
    return "–" if value is None else str(value)


def _values_text(study: Study, row: dict[str, Any]) -> str:
    return ", ".join(f"{a.name} = {_fmt(row.get(a.name))}" for a in study.axes)


def _reason_group(reason: str) -> str:
    """``plan: unreachable``, ``path error``, ``motors``, ``simulation``, ``saturated``: what kind of failure."""
    groups = []
    for clause in (c.strip() for c in reason.split(";") if c.strip()):
        if clause.startswith("plan:"):
            groups.append(":".join(clause.split(":")[:2]))
        elif clause.startswith("path error"):
            groups.append("path error over the limit")
        elif clause.startswith("motors"):
            groups.append("motors: no motor keeps the margin")
        elif clause.startswith("simulation"):
            groups.append("simulation stopped")
        elif "saturated" in clause:
            groups.append("torque saturated")
        else:
            groups.append(clause[:60])
    return " + ".join(dict.fromkeys(groups)) or "?"


def summary_markdown(study: Study, rows: Sequence[dict[str, Any]], run: StudyRun | None = None,
                     plots: Sequence[str] = ()) -> str:
    counts = Counter(str(r.get("status")) for r in rows)
    total = study.count
    lines = [f"# Design study: {study.name}", ""]
    if study.description:
        lines += [study.description, ""]
    rates = "one per variant (the control_rate axis)" if any(a.name == "control_rate" for a in study.axes) else \
        ", ".join(f"{r:.6g} Hz" for r in study.rates)
    lines += [
        f"- robot **{study.robot_name}**, seams `{study.seams_source}`, control `{study.control_source}`, "
        f"catalogue(s) {', '.join(f'`{c}`' for c in study.catalogues)}",
        f"- executed at {rates}; physics and plan at {study.physics_rate:g} Hz",
        f"- pass: every seam planned (IK), every run to its end{'' if study.allow_saturation else ' unsaturated'}, "
        f"max path error ≤ {study.max_path_error:g} mm at every rate, a motor per joint keeping "
        f"{study.margin:g} % margin (unless a margin axis says otherwise)",
        f"- sampling: {study.method}" + (f", {study.samples} samples, seed {study.seed}" if study.method != "grid"
                                          else "") + "; axes: " + "; ".join(_axis_text(a) for a in study.axes),
        f"- variants: {len(rows)} of {total} finished: **{counts.get('pass', 0)} pass**, {counts.get('fail', 0)} "
        f"fail, {counts.get('error', 0)} error",
    ]
    if run is not None:
        lines.append(f"- this run: {run.evaluated} evaluated, {run.resumed} finished before; {run.workers} "
                     f"worker(s) at {run.scheduler or 'a local cluster'}; {run.compute_s:.1f} s "
                     f"({run.evaluated / max(run.compute_s, 1e-9):.2f} variants/s)")
        cpu = [_number(r, "cpu_s") for r in rows if math.isfinite(_number(r, "cpu_s"))]
        if cpu and run.evaluated == len(rows) and run.compute_s > 0:  # every row from this run: its CPU share
            share = sum(cpu) / (max(1, run.workers) * run.compute_s)
            lines.append(f"- the variants' own CPU time: {sum(cpu):.1f} s, median {float(np.median(cpu)):.3f} s per "
                         f"variant; the workers got {100 * share:.0f} % of {run.workers} core(s) (other jobs share "
                         f"the machine where this is well below 100 %; a short study also counts each worker "
                         f"loading the robot)")
    lines.append("")
    best = best_by_objective(rows)
    lines += ["## Best passing variant per objective", "",
              "| objective | variant | value | " + " | ".join(a.label for a in study.axes) + " |",
              "|---|---|---|" + "---|" * len(study.axes)]
    for key, (label, sense) in OBJECTIVES.items():
        r = best[key]
        word = "lowest" if sense > 0 else "highest"
        if r is None:
            lines.append(f"| {word} {label} | – | – |" + " – |" * len(study.axes))
        else:
            lines.append(f"| {word} {label} | {r['variant']} | {_fmt(r.get(key))} | "
                         + " | ".join(_fmt(r.get(a.name)) for a in study.axes) + " |")
    good = _passing(rows)
    lines += ["", f"## Pareto set: {', '.join(OBJECTIVES[k][0] for k in PARETO)} (passing variants)", ""]
    if good:
        pts = np.array([[OBJECTIVES[k][1] * _number(r, k) for k in PARETO] for r in good])
        front = [r for r, m in zip(good, pareto_mask(pts), strict=True) if m]
        front.sort(key=lambda r: (_number(r, PARETO[0]), _number(r, PARETO[1])))
        lines += [f"{len(front)} of {len(good)} passing variants are not dominated (lower mass, lower error, "
                  f"higher margin)" + (f"; the {MAX_TABLE} lightest:" if len(front) > MAX_TABLE else ":"), "",
                  "| variant | " + " | ".join(OBJECTIVES[k][0] for k in PARETO) + " | motors | "
                  + " | ".join(a.label for a in study.axes) + " |",
                  "|---|" + "---|" * (len(PARETO) + 1 + len(study.axes))]
        for r in front[:MAX_TABLE]:
            motor_cols = [k for k in r if k.startswith("motor_") and k != "motor_mass_kg"]  # joint order
            motors_text = ", ".join(f"{k[6:]}: {r[k]}" for k in motor_cols)
            lines.append(f"| {r['variant']} | " + " | ".join(_fmt(r.get(k)) for k in PARETO) + f" | {motors_text} | "
                         + " | ".join(_fmt(r.get(a.name)) for a in study.axes) + " |")
    else:
        lines.append("No variant passed.")
    failing = [r for r in rows if r.get("status") == "fail"]
    if failing:
        groups = Counter(_reason_group(str(r.get("reason") or "")) for r in failing)
        lines += ["", "## Why variants failed", "", "| reason | variants | example |", "|---|---|---|"]
        for group, n in groups.most_common():
            example = next(r for r in failing if _reason_group(str(r.get("reason") or "")) == group)
            text = str(example.get("reason"))
            lines.append(f"| {group} | {n} | variant {example['variant']} ({_values_text(study, example)}): "
                         f"{text[:300]}{'…' if len(text) > 300 else ''} |")
    errors = [r for r in rows if r.get("status") == "error"]
    if errors:
        lines += ["", "## Errors", ""]
        lines += [f"- variant {r['variant']} ({_values_text(study, r)}): `{r.get('error')}`" for r in errors[:50]]
        if len(errors) > 50:
            lines.append(f"- … and {len(errors) - 50} more (results.csv, column error)")
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots]
    lines += ["", "Every row: `results.csv` (units in the column names; margins of the motor chosen, or the "
                  "closest where none fits, worst over the runs).", ""]
    return "\n".join(lines)


def _axis_text(a: Axis) -> str:
    if a.values is not None:
        return f"{a.label}: " + ", ".join(_fmt(v) for v in a.values)
    levels = f", {a.levels} levels" if a.levels else ""
    return f"{a.label}: {a.low:g}..{a.high:g} ({a.scale}{levels})"


# ---------------------------------------------------------------------------
# Plots (matplotlib's object API: no pyplot state, safe in any thread)


def _save(fig: Any, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    results.write_bytes(path, buffer.getvalue())
    return path


def plot_pareto(study: Study, rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Motor mass against max path error, coloured by the smallest margin; the fronts of the passing ones."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 5.5))
    ax = fig.add_subplot()
    x_key, y_key, c_key = PARETO
    have = [r for r in rows if all(math.isfinite(_number(r, k)) for k in PARETO)]
    good = [r for r in have if r.get("status") == "pass"]
    bad = [r for r in have if r.get("status") != "pass"]
    if bad:
        ax.scatter([_number(r, x_key) for r in bad], [_number(r, y_key) for r in bad], marker="x", s=18,
                   color="0.6", label=f"fail ({len(bad)})", zorder=1)
    if good:
        xs = np.array([_number(r, x_key) for r in good])
        ys = np.array([_number(r, y_key) for r in good])
        cs = np.array([_number(r, c_key) for r in good])
        sc = ax.scatter(xs, ys, c=cs, cmap="viridis", s=22, label=f"pass ({len(good)})", zorder=2)
        fig.colorbar(sc, ax=ax, label=OBJECTIVES[c_key][0])
        two = pareto_mask(np.column_stack([xs, ys]))
        order = np.argsort(xs[two])
        ax.step(xs[two][order], ys[two][order], where="post", color="k", lw=1.2,
                label="front: mass vs path error", zorder=3)
        three = pareto_mask(np.column_stack([xs, ys, -cs]))
        ax.scatter(xs[three], ys[three], facecolors="none", edgecolors="C3", s=70, lw=1.2,
                   label=f"Pareto set with margin ({int(three.sum())})", zorder=4)
    limit = study.max_path_error
    ax.axhline(limit, color="C3", ls="--", lw=0.8, label=f"path error limit {limit:g} mm")
    values = [_number(r, y_key) for r in have]
    if values and min(values) > 0 and max(values) / min(values) > 20:
        ax.set_yscale("log")
    ax.set_xlabel(OBJECTIVES[x_key][0])
    ax.set_ylabel(OBJECTIVES[y_key][0])
    ax.set_title(f"{study.name}: motor mass vs path error ({len(have)} variants)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return _save(fig, path)


_PANELS = (("path_error_max_mm", "max path error [mm]"), ("motor_mass_kg", "total motor mass [kg]"),
           ("margin_min_pct", "smallest motor margin [%]"), ("pass", "pass rate [%]"))


def plot_sensitivity(study: Study, axis: Axis, rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Each objective against one axis: every variant a dot (pass filled, fail hollow), the median per level."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    fig = Figure(figsize=(12.0, 3.4))
    panels = fig.subplots(1, len(_PANELS))
    raw = [r.get(axis.name) for r in rows]
    categorical = axis.categorical or axis.name in ("controller", "kalman", "catalogue")
    if categorical:
        levels = list(axis.values or sorted({str(v) for v in raw}))
        pos = np.array([levels.index(str(v)) if str(v) in levels else -1 for v in raw], dtype=float)
    else:
        pos = np.array([_number(r, axis.name) for r in rows])
    status = np.array([r.get("status") == "pass" for r in rows])
    # levels for the median line: the distinct values (a grid, choices) or ten quantile bins (a range)
    finite = np.isfinite(pos)
    distinct = np.unique(pos[finite])
    if categorical or axis.values is not None or axis.levels is not None:
        bins = [(v, pos == v) for v in distinct]
    elif finite.sum() >= 10:  # a range drawn at random: medians over quantile bins of >= 5 variants
        edges = np.quantile(pos[finite], np.linspace(0, 1, min(10, int(finite.sum()) // 5) + 1))
        bins = [((lo + hi) / 2, finite & (pos >= lo) & (pos <= hi)) for lo, hi in itertools.pairwise(edges)]
    else:
        bins = []
    for ax, (key, label) in zip(panels, _PANELS, strict=True):
        if key == "pass":
            xs = [b for b, m in bins if m.any()]
            ys = [100.0 * status[m].mean() for _, m in bins if m.any()]
            ax.plot(xs, ys, "o-", color="C2")
            ax.set_ylim(-5, 105)
        else:
            y = np.array([_number(r, key) for r in rows])
            ok = np.isfinite(y) & finite
            ax.scatter(pos[ok & status], y[ok & status], s=10, color="C0", alpha=0.6, label="pass")
            ax.scatter(pos[ok & ~status], y[ok & ~status], s=12, facecolors="none", edgecolors="C3", alpha=0.6,
                       label="fail")
            med = [(b, float(np.median(y[m & ok]))) for b, m in bins if (m & ok).any()]
            if med:
                ax.plot([b for b, _ in med], [v for _, v in med], "-", color="k", lw=1.2, label="median")
            if key == "path_error_max_mm":
                ax.axhline(study.max_path_error, color="C3", ls="--", lw=0.8)
                if ok.any() and np.min(y[ok]) > 0 and np.max(y[ok]) / np.min(y[ok]) > 20:
                    ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.set_xlabel(axis.label)
        if categorical:
            ax.set_xticks(range(len(levels)))
            ax.set_xticklabels([str(v)[:14] for v in levels], rotation=20, fontsize=8)
        elif axis.scale == "log" or (axis.values is not None and len(distinct) > 1 and distinct[0] > 0
                                     and distinct[-1] / distinct[0] > 50):  # levels spread over decades
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())  # 2x10^0, 3x10^0, ... overlap on a narrow panel
        ax.grid(True, alpha=0.3)
    panels[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{study.name}: sensitivity to {axis.label} ({len(rows)} variants)")
    fig.tight_layout()
    return _save(fig, path)


def write_report(study: Study, rows: Sequence[dict[str, Any]], out: Path, *, plots: bool = True,
                 run: StudyRun | None = None) -> list[Path]:
    """``summary.md`` and (with ``plots``) ``pareto.png`` and ``sensitivity_<axis>.png``; returns the paths."""
    files: list[Path] = []
    names: list[str] = []
    if plots and rows:
        files.append(plot_pareto(study, rows, out / "pareto.png"))
        for axis in study.axes:
            files.append(plot_sensitivity(study, axis, rows, out / f"sensitivity_{axis.name}.png"))
        names = [p.name for p in files]
    summary = out / "summary.md"
    results.write_text(summary, summary_markdown(study, rows, run, names))
    return [summary, *files]
