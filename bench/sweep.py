"""Design-study benchmark (``python -m bench --only sweep``): variants per second on Dask, against one process.

The study is the issue's unit of work, the demo's job per design: welding7_parametric with two link lengths and
a payload drawn at random (so every variant plans its own seam: IK of every sample), the shipped default seam
(22.5 s of motion) planned at 5 kHz, executed at 5 kHz and 166.67 Hz, the motors sized against the plan and both
runs. Per round, one fresh draw of ``N`` variants (its own seed, so no plan is cached from an earlier round) is
run three ways, in an order that rotates from round to round:

- **direct**: ``sweep.evaluate.evaluate_variant`` of each, one after the other in this process;
- **1 worker**: ``sweep.runner.run_study`` on a local Dask cluster of one worker process;
- **2 workers**: the same on a cluster of two.

Both clusters are started before the rounds and each worker has loaded the robot (the per-process cache) before
anything is timed: the times are the study's, from the first task submitted to the last row written (part files,
results.csv), not the cluster's start (reported apart). Throughput = N / time; overhead per variant = 1-worker
time / direct time − 1; scaling = 1-worker time / 2-worker time; medians over the rounds. The load average of
the machine (shared) is recorded before and after every timed run.
"""

from __future__ import annotations

import math
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from armgen.runtime import build
from armgen.runtime.sweep import evaluate, runner, study

from . import report, system

N = 8  # variants per round and way
ROUNDS = 3
TARGET_SCALING = 1.8  # issue 19: 2 workers >= 1.8x 1 worker
TARGET_OVERHEAD = 0.10  # issue 19: <= 10 % per variant against the direct run

STUDY = """
name = "bench-sweep"
robot = "welding7_parametric"
seams = "default"
physics_rate = 5000.0
rates = [5000.0, 166.67]
max_path_error = 0.05
[sampling]
method = "random"
samples = {n}
seed = {seed}
[[axes]]
name = "a2"
low = 0.36
high = 0.44
[[axes]]
name = "a3"
low = 0.36
high = 0.44
[[axes]]
name = "payload"
low = 0.0
high = 5.0
"""


def _study(n: int, seed: int) -> study.Study:
    return study.loads(STUDY.format(n=n, seed=seed), f"bench-sweep-{seed}")


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def _busy_s() -> float:
    """CPU time spent by everything on the machine so far (all cores, not idle or iowait) [s]; NaN off Linux."""
    try:
        fields = [float(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return float("nan")
    return (sum(fields) - fields[3] - (fields[4] if len(fields) > 4 else 0.0)) / os.sysconf("SC_CLK_TCK")


def _direct(s: study.Study) -> tuple[float, list[dict[str, Any]]]:
    evaluate._PLANS.clear()
    started = time.perf_counter()
    rows = [evaluate.evaluate_variant(s, v) for v in s.variants()]
    return time.perf_counter() - started, rows


def _on(address: str, s: study.Study, folder: Path) -> tuple[float, list[dict[str, Any]]]:
    run = runner.run_study(s, folder, scheduler=address, progress=None, report=False)
    assert run.evaluated == s.count and not run.interrupted
    return run.compute_s, run.rows


def main(out: Path, phase: Callable[[str], None], n: int = N, rounds: int = ROUNDS) -> int:
    import dask
    from distributed import Client, LocalCluster

    s0 = _study(n, 0)
    evaluate.robot_for(s0)  # load (and compile, once per cache) before the clusters start
    clusters: dict[int, Any] = {}
    start_s: dict[str, float] = {}
    for workers in (1, 2):
        started = time.perf_counter()
        with dask.config.set(runner.LOCAL_WORKER_CONFIG):  # the workers run_study starts, configured the same
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0")
        with Client(cluster) as client:
            client.run(evaluate.warm, s0)  # every worker loads the robot (its per-process cache)
        clusters[workers] = cluster
        start_s[str(workers)] = time.perf_counter() - started
        phase(f"sweep: a local cluster of {workers} worker(s) started and warm in {start_s[str(workers)]:.1f} s")
    ways = ("direct", "1 worker", "2 workers")
    times: dict[str, list[float]] = {w: [] for w in ways}
    cpu: dict[str, list[float]] = {w: [] for w in ways}  # the variants' own CPU time (process_time) per run
    loads: list[dict[str, Any]] = []
    agree = True
    try:
        with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
            for r in range(rounds):
                s = _study(n, 1000 + r)
                rows: dict[str, list[dict[str, Any]]] = {}
                order = ways[r % 3:] + ways[:r % 3]  # rotate: a burst of load elsewhere hits each way in turn
                for way in order:
                    before, busy = _load(), _busy_s()
                    if way == "direct":
                        t, rows[way] = _direct(s)
                    else:
                        workers = 1 if way == "1 worker" else 2
                        t, rows[way] = _on(clusters[workers].scheduler_address, s, Path(tmp) / f"{r}-{workers}")
                    busy = _busy_s() - busy
                    times[way].append(t)
                    ours = sum(float(row.get("cpu_s") or 0.0) for row in rows[way])
                    cores = 1 if way != "2 workers" else 2
                    cpu[way].append(ours)
                    loads.append({"round": r, "way": way, "load_before": before, "load_after": _load(), "s": t,
                                  "variants_cpu_s": ours, "machine_busy_s": busy,
                                  "others_cpu_s": busy - ours, "efficiency": ours / (cores * t)})
                    phase(f"sweep: round {r + 1}/{rounds}, {way}: {n} variants in {t:.2f} s, their CPU "
                          f"{ours:.2f} s ({100 * ours / (cores * t):.0f} % of {cores} core(s)); machine busy "
                          f"{busy:.1f} CPU-s, load average {before:.1f} -> {_load():.1f}")
                # the same rows three ways (the cluster's read back from CSV: compare what it wrote)
                direct = {row["key"]: row for row in rows["direct"]}
                for way in ways[1:]:
                    for row in rows[way]:
                        d = direct[row["key"]]
                        for key in ("status", "path_error_max_mm", "motor_mass_kg", "margin_min_pct"):
                            if key in d and str(d[key]) != str(row.get(key)):
                                agree = False
    finally:
        for cluster in clusters.values():
            cluster.close()
    med = {w: statistics.median(v) for w, v in times.items()}
    statuses: dict[str, int] = {}
    for row in rows["direct"]:
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
    res: dict[str, Any] = {
        "benchmark": "sweep", "n": n, "rounds": rounds, "system": system.describe(build.compiler() or []),
        "times_s": times, "median_s": med, "throughput_per_s": {w: n / med[w] for w in ways},
        "per_variant_s": {w: med[w] / n for w in ways},
        "overhead": med["1 worker"] / med["direct"] - 1.0, "scaling": med["1 worker"] / med["2 workers"],
        "variants_cpu_s": cpu, "median_variant_cpu_s": {w: statistics.median(v) / n for w, v in cpu.items()},
        "efficiency": {w: statistics.median(x["efficiency"] for x in loads if x["way"] == w) for w in ways},
        "cpu_overhead": statistics.median(cpu["1 worker"]) / statistics.median(cpu["direct"]) - 1.0,
        # paired in each round (the three ways ran back to back, under about the same load), then the median
        "round_overhead": [a / b - 1.0 for a, b in zip(times["1 worker"], times["direct"], strict=True)],
        "round_scaling": [a / b for a, b in zip(times["1 worker"], times["2 workers"], strict=True)],
        "cluster_start_s": start_s, "loads": loads, "rows_agree": agree, "last_round_status": statuses,
        "targets": {"scaling": TARGET_SCALING, "overhead": TARGET_OVERHEAD},
    }
    res["met"] = {"scaling": res["scaling"] >= TARGET_SCALING, "overhead": res["overhead"] <= TARGET_OVERHEAD}
    markdown = render(res)
    print(markdown)
    md, js = report.write_results(out, "sweep", markdown, res)
    phase(f"sweep: wrote {md} and {js}")
    return 0 if agree else 1


def render(res: dict[str, Any]) -> str:
    sysinfo = res["system"]
    med, thr = res["median_s"], res["throughput_per_s"]
    loads = [x["load_before"] for x in res["loads"]] + [x["load_after"] for x in res["loads"]]
    rows = [f"| {w} | {med[w]:.2f} | {thr[w]:.3f} | {med[w] / res['n']:.3f} | "
            f"{res['median_variant_cpu_s'][w]:.3f} | {100 * res['efficiency'][w]:.0f} % | "
            + ", ".join(f"{t:.2f}" for t in res["times_s"][w]) + " |" for w in med]
    others = [x["others_cpu_s"] / x["s"] for x in res["loads"] if math.isfinite(x["others_cpu_s"])]
    ok = {k: "met" if v else "**not met**" for k, v in res["met"].items()}
    return "\n".join([
        "# Design studies on Dask (`python -m bench --only sweep`)",
        "",
        f"{sysinfo['date']}, {sysinfo['cpu']} ({sysinfo['logical_cpus']} logical CPUs, shared), commit "
        f"{sysinfo['git_commit']}. Study: welding7_parametric, a2, a3 in [0.36, 0.44] m and a payload of 0-5 kg "
        f"drawn at random, the default seam planned at 5 kHz, executed at 5 kHz and 166.67 Hz, motors sized "
        f"(bench/sweep.py). {res['n']} fresh variants per round, {res['rounds']} rounds, the three ways in "
        f"rotating order; times from the first task to the last row written, clusters started and warm "
        f"beforehand (start: 1 worker {res['cluster_start_s']['1']:.1f} s, 2 workers "
        f"{res['cluster_start_s']['2']:.1f} s).",
        "",
        "| way | median [s] | variants/s | s per variant | CPU s per variant | CPU share the workers got | "
        "rounds [s] |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"- scaling 1 -> 2 workers: **{res['scaling']:.2f}x** (target >= {res['targets']['scaling']}x: "
        f"{ok['scaling']})",
        f"- overhead per variant, 1 worker against direct: **{100 * res['overhead']:+.1f} %** (target <= "
        f"{100 * res['targets']['overhead']:.0f} %: {ok['overhead']})",
        f"- paired per round (the ways back to back, about the same load), median: overhead "
        f"{100 * statistics.median(res['round_overhead']):+.1f} % (rounds: "
        + ", ".join(f"{100 * x:+.0f} %" for x in res["round_overhead"]) + f"), scaling "
        f"{statistics.median(res['round_scaling']):.2f}x (rounds: "
        + ", ".join(f"{x:.2f}x" for x in res["round_scaling"]) + ")",
        f"- CPU time per variant, 1 worker against direct: {100 * res['cpu_overhead']:+.1f} % (what Dask adds to "
        f"each variant's own work, whatever the load)",
        f"- machine load average (1 min) before/after the timed runs: {min(loads):.1f} to {max(loads):.1f} "
        f"on {sysinfo['logical_cpus']} CPUs; other jobs (and the scheduler, client and nanny processes) used "
        + (f"{min(others):.2f} to {max(others):.2f} cores during the timed runs" if others else "? cores")
        + " (/proc/stat busy time less the variants' own CPU time). 'CPU share the workers got': the variants' "
        "CPU time / (workers x wall time); on cores of its own a worker gets ~100 %",
        f"- the rows agree between the three ways: {'yes' if res['rows_agree'] else '**NO**'}; last round: "
        + ", ".join(f"{v} {k}" for k, v in res["last_round_status"].items()),
        "",
    ])


if __name__ == "__main__":
    raise SystemExit(main(Path(__file__).resolve().parent / "results", print))
