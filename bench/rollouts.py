"""Many rollouts per call: ``sim.simulate_batch`` against one-at-a-time ``sim.simulate`` runs of the same variants.

``python -m bench --only rollouts``; results in ``bench/results/rollouts.md`` / ``.json``.

The variants: the parametric welding7 (``generated/welding7_parametric``), K designs with link lengths and
masses scaled by seeded factors in [0.9, 1.1] and a payload-like tool mass, each with its own noise seed, each
tracking the same reference (``sim.smooth_reference``, 1 s at 5 kHz from HOME) under the shipped control file
(computed torque, driven Kalman filters on quantised 20-bit encoders, 2 kHz current loop, RK4 at 5 kHz). One
at a time is ``sim.simulate(robot.at(p_k), config_k, ...)`` for k = 1..K (what a study without the batch
does); the batch is one ``sim.simulate_batch(robot, configs, ..., p=P)``. Both return the same K ``SimResult``
(checked before timing: within 1e-12). Rounds interleave the two; the ratio is of the medians, one core.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from armgen.runtime import build, load, sim

from . import ROOT, system
from . import report as bench_report

CONTROL_FILE = ROOT / "runtime" / "sim" / "controls" / "welding7.toml"
HOME = np.radians([0.0, -30.0, 60.0, -30.0, 45.0, 30.0, 0.0])
DURATION = 1.0  # [s] simulated per rollout
RATE = 5000.0  # [Hz] control = physics
KS = (8, 16)  # rollouts per batch
ROUNDS = 7  # interleaved rounds; medians over them
TARGET = 3.0  # issue 19: batched rollouts at least 3x the throughput of one-at-a-time runs
AGREEMENT = 1e-12  # relative and absolute, every logged array of every rollout
LOGS = ("q", "qd", "q_est", "qd_est", "q_meas", "tau")


def variants(robot: Any, count: int, seed: int = 19) -> tuple[np.ndarray, list[sim.ControlConfig]]:
    """K parameter vectors (lengths, masses, inertias scaled by factors in [0.9, 1.1], tool mass 1-5 kg) and
    K configurations (the shipped control file, seed k)."""
    rng = np.random.default_rng(seed)
    p = robot.nominal_parameters * rng.uniform(0.9, 1.1, (count, len(robot.parameters)))
    p[:, robot.parameters.index("link7_mass")] = np.linspace(1.0, 5.0, count)
    base = sim.load_control(CONTROL_FILE)
    return p, [base.with_(seed=k) for k in range(count)]


def _timed(fn: Callable[[], Any]) -> float:
    gc.collect()
    gc.disable()
    try:
        start = time.perf_counter()
        fn()
        return time.perf_counter() - start
    finally:
        gc.enable()


def _stats(times: list[float], count: int) -> dict[str, Any]:
    a = np.array(times)
    med = float(np.median(a))
    return {"runs": len(times), "median_s": med, "q1_s": float(np.percentile(a, 25)),
            "q3_s": float(np.percentile(a, 75)), "min_s": float(a.min()),
            "rollouts_per_s": count / med, "us_per_rollout_step": med / (count * DURATION * RATE) * 1e6,
            "real_time_factor_per_rollout": count * DURATION / med, "times_s": times}


def measure(count: int, rounds: int, log: Callable[[str], None]) -> dict[str, Any]:
    robot = load("welding7_parametric", backend="c")
    p, configs = variants(robot, count)
    _, q, qd, qdd = sim.smooth_reference(robot.at(robot.nominal_parameters), DURATION, RATE, HOME)
    views = [robot.at(row) for row in p]

    def one_at_a_time() -> list[sim.SimResult]:
        return [sim.simulate(v, c, q, qd, qdd, raise_on_failure=False) for v, c in zip(views, configs, strict=True)]

    def batch() -> list[sim.SimResult]:
        return sim.simulate_batch(robot, configs, q, qd, qdd, p=p)

    alone, together = one_at_a_time(), batch()
    worst = 0.0
    for a, b in zip(together, alone, strict=True):
        if a.status != b.status:
            raise SystemExit(f"bench rollouts: a rollout ended {a.status!r} in the batch, {b.status!r} alone")
        for name in LOGS:
            x, y = getattr(a, name), getattr(b, name)
            worst = max(worst, float(np.max(np.abs(x - y) / np.maximum(1.0, np.abs(y)))))
    times: dict[str, list[float]] = {"one_at_a_time": [], "batch": []}
    for r in range(rounds):
        times["one_at_a_time"].append(_timed(one_at_a_time))
        times["batch"].append(_timed(batch))
        log(f"  K = {count}, round {r + 1}/{rounds}: one at a time {times['one_at_a_time'][-1] * 1e3:.1f} ms, "
            f"batch {times['batch'][-1] * 1e3:.1f} ms")
    out = {k: _stats(v, count) for k, v in times.items()}
    ratio = out["one_at_a_time"]["median_s"] / out["batch"]["median_s"]
    module = robot.simulate.__self__
    return {**out, "rollouts": count, "ratio": ratio, "target_met": ratio >= TARGET,
            "max_rel_difference": worst, "agreement_ok": worst <= AGREEMENT,
            "statuses": [r.status for r in together], "sim_group": module.sim_group, "lanes": module.lanes}


def render_markdown(res: dict[str, Any]) -> str:
    s = res["system"]
    lines = [
        "# armgen benchmark: many rollouts per call (sim.simulate_batch vs one-at-a-time sim.simulate)", "",
        "Generated by `python -m bench --only rollouts`; see bench/rollouts.py for the variants.", "",
        f"- date: {s['date']}, armgen commit {s['git_commit']}",
        f"- CPU: {s['cpu']} ({s['logical_cpus']} logical CPUs; {', '.join(s['cpu_features'])}); load average at "
        f"start {', '.join(f'{x:.2f}' for x in s['load_average_at_start'] or [])}",
        f"- compiler: {s['cc_version']}; the loop at `{' '.join(res['settings']['sim_flags'])}`, the dynamics at "
        f"`{' '.join(s['math_flags'])}`",
        f"- rollouts: welding7_parametric, {res['settings']['duration_s']:g} s at {res['settings']['rate_hz']:g} Hz "
        "each, the shipped control file with seed k, link lengths and masses scaled by seeded factors in "
        "[0.9, 1.1], tool mass 1 to 5 kg; one core, interleaved rounds, medians", "",
        "| K rollouts | lanes (vector width) | rollouts per lockstep group | one at a time, median [ms] | batch, "
        "median [ms] | batch quartiles [ms] | throughput ratio | batch µs per rollout-step | one at a time µs "
        "per rollout-step | max rel. difference | target ≥ 3× |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in res["results"]:
        o, b = m["one_at_a_time"], m["batch"]
        lines.append(f"| {m['rollouts']} | {m['lanes']} | {m['sim_group']} | {o['median_s'] * 1e3:.1f} | "
                     f"{b['median_s'] * 1e3:.1f} | {b['q1_s'] * 1e3:.1f} – {b['q3_s'] * 1e3:.1f} | "
                     f"{m['ratio']:.2f}× | {b['us_per_rollout_step']:.3f} | {o['us_per_rollout_step']:.3f} | "
                     f"{m['max_rel_difference']:.1e} | {'met' if m['target_met'] else 'MISSED'} |")
    lines += ["", "The ratio is one-at-a-time median ÷ batch median for the same K variants (same results, checked "
              "before timing, relative to max(1, |value|))."]
    return "\n".join(lines) + "\n"


def main(out: Path, log: Callable[[str], None], rounds: int = ROUNDS) -> int:
    """Run the benchmark; write ``out/rollouts.md`` and ``.json``. 1 when a batch disagrees with its runs."""
    cc = build.compiler()
    if cc is None:
        raise SystemExit("bench rollouts: no C compiler ($CC, else cc)")
    results = []
    for count in KS:
        log(f"rollouts: K = {count} ...")
        results.append(measure(count, rounds, log))
        m = results[-1]
        log(f"  ratio {m['ratio']:.2f}x (one at a time {m['one_at_a_time']['median_s'] * 1e3:.1f} ms, batch "
            f"{m['batch']['median_s'] * 1e3:.1f} ms), max rel. difference {m['max_rel_difference']:.1e}")
    res = {"group": "rollouts", "system": system.describe(cc),
           "settings": {"duration_s": DURATION, "rate_hz": RATE, "rounds": rounds, "ks": list(KS),
                        "control_file": str(CONTROL_FILE.relative_to(ROOT)), "sim_flags": list(build.IK_FLAGS),
                        "agreement": AGREEMENT, "target_ratio": TARGET},
           "results": results}
    md, js = bench_report.write_results(out, "rollouts", render_markdown(res), res)
    print(render_markdown(res))
    log(f"wrote {md} and {js}")
    return 0 if all(m["agreement_ok"] for m in results) else 1
