"""Inverse-kinematics benchmark: armgen ``ik.solve`` against Robotics Toolbox ``ets().ik_LM``.

``python -m bench --only ik`` (part of a plain ``python -m bench`` too). For
each robot (welding7 and puma560, the shipped ``robots/*.toml``): N seeded reachable targets ``T = FK(q)`` with ``q``
uniform within the joint limits, and N seeded starts ``q0`` uniform within the
limits, the same for every solver: armgen's ``ik.solve``, ``ik_LM`` with its
defaults, and ``ik_LM`` asked for armgen's accuracy. Each is called on one
target at a time from Python, in blocks of ``BLOCK`` targets per solver with the
solvers' order rotated block by block, so that they share the machine's noise
while each runs warm, as in a loop of IK calls (a second pass over the first
``COLD_N`` targets alternates the solvers on every call: cold caches); each
call timed with ``time.perf_counter``; armgen's batch call over all N targets is timed too,
and a sweep of armgen's options.
Solutions are checked independently of what the solvers report: the pose
error of ``FK(q)`` (armgen's ``tool_pose`` and Robotics Toolbox's ``fkine``)
and the joint limits. See bench/README.md, section "IK".
"""

from __future__ import annotations

import gc
import math
import os
import shlex
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from armgen.runtime import Robot, build, ik, ik_analytic, load

from . import CACHE_DIR, ROOT, report, system

N_DEFAULT = 10_000
SEED = 0
TOLERANCE = 1e-10  # armgen's default success threshold, also the strict criterion for both solvers
LOOSE = 1e-6  # the looser pose-error criterion
LIMIT_SLACK = 1e-12  # [rad or m]: a solution is "within limits" up to this
FK_AGREEMENT = 1e-12  # armgen's and Robotics Toolbox's FK of the same model must agree to this
OVERHEAD_CALLS = 2000  # converged-start calls per fixed-cost variant
BATCH_REPEATS = 3
ANALYTIC_TOL = 1e-9  # the analytic solvers' FK check; success: some returned solution within it (and in limits)
ANALYTIC_TARGET_US = 5.0  # issue 4: all branches for one target from Python in < 5 µs
BLOCK = 50  # targets per solver in a row in the main timing (warm caches, as a loop of IK calls)
COLD_N = 2000  # targets of the second timing, solvers alternating on every target (cold caches)
HARNESS_ROUNDS = 20  # the C-only timing of the closed form: rounds over the targets, every call timed
# armgen ik.solve settings (its defaults, spelled out so the results files record them).
ARMGEN_OPTIONS: dict[str, Any] = {"task": "pose", "tolerance": TOLERANCE, "max_iterations": 100, "restarts": 20,
                                  "time_limit": 0.05, "lambda_min": 1e-12, "limits": True}
# Robotics Toolbox ik_LM defaults (checked against its signature at run time).
RTB_DEFAULTS: dict[str, Any] = {"ilimit": 30, "slimit": 100, "tol": 1e-6, "mask": None, "joint_limits": True,
                                "k": 1.0, "method": "chan"}

_D = math.radians


def rtb_unsupported(model: dict[str, Any]) -> str | None:
    """Why a manifest's ``model`` has no ``DHRobot`` twin here, or None: the mapping below covers standard DH
    rows only (joints placed by ``origin``/``axis`` are no DH row, and flipped joints are not mapped)."""
    placed = [j["name"] for j in model["joints"] if j.get("origin") is not None]
    if placed:
        return f"joints placed by a fixed transform ({', '.join(placed)}) are not mapped to a Robotics Toolbox DHRobot"
    flipped = [j["name"] for j in model["joints"] if j.get("flip")]
    if flipped:
        return f"flipped joints ({', '.join(flipped)}) are not mapped to a Robotics Toolbox DHRobot"
    return None


def rtb_robot(model: dict[str, Any]) -> Any:
    """A Robotics Toolbox ``DHRobot`` from a manifest's ``model`` (standard DH, revolute/prismatic joints)."""
    import roboticstoolbox as rtb
    from spatialmath import SE3

    if (why := rtb_unsupported(model)) is not None:
        raise SystemExit(f"bench ik: {model['name']}: {why}")
    if model["convention"] != "standard":
        raise SystemExit(f"bench ik: {model['name']}: only standard DH is mapped to Robotics Toolbox")
    links = []
    for j in model["joints"]:
        qlim = list(j["limits"]["position"])
        if j["type"] == "revolute":
            links.append(rtb.RevoluteDH(a=j["a"], alpha=j["alpha"], d=j["d"], offset=j["offset"], qlim=qlim))
        else:
            links.append(rtb.PrismaticDH(a=j["a"], alpha=j["alpha"], theta=j["theta"], offset=j["offset"],
                                         qlim=qlim))

    # T(xyz) Rz(yaw) Ry(pitch) Rx(roll), as armgen's Pose; in spatialmath on purpose (the reference side).
    def pose(p: dict[str, Any]) -> Any:
        roll, pitch, yaw = p["rpy"]
        return SE3(*p["xyz"]) * SE3.Rz(yaw) * SE3.Ry(pitch) * SE3.Rx(roll)

    return rtb.DHRobot(links, name=model["name"], base=pose(model["base"]), tool=pose(model["tool"]))


def pose_errors(T: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pose: armgen's pose residual |(p_t − p, log(R_t Rᵀ))| and max |T − target| over the entries.

    T, target: (N, 4, 4). The rotation angle is ``atan2(|v|/2, (tr − 1)/2)``
    with v the skew part of R_t Rᵀ (accurate near 0). Robotics Toolbox's
    ``E`` is half the square of the same residual.
    """
    dp = target[:, :3, 3] - T[:, :3, 3]
    R = target[:, :3, :3] @ np.swapaxes(T[:, :3, :3], 1, 2)
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    theta = np.arctan2(0.5 * np.linalg.norm(v, axis=1), 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0))
    residual = np.sqrt(np.sum(dp * dp, axis=1) + theta * theta)
    return residual, np.max(np.abs(T - target), axis=(1, 2))


def within_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(N,) bool: every joint within [lower − slack, upper + slack]."""
    return np.all((q >= lower - LIMIT_SLACK) & (q <= upper + LIMIT_SLACK), axis=1)


def stats_us(t: np.ndarray) -> dict[str, float]:
    """Summary of per-solve times given in seconds, in µs."""
    us = np.asarray(t) * 1e6
    if us.size == 0:
        return {}
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)), "mean": float(np.mean(us)),
            "p1": float(np.percentile(us, 1)), "p25": float(np.percentile(us, 25)),
            "p75": float(np.percentile(us, 75)), "p90": float(np.percentile(us, 90)), "max": float(np.max(us))}


def check_rtb_signature(ets: Any) -> dict[str, Any]:
    """ik_LM's keyword defaults, compared with ``RTB_DEFAULTS`` (a changed default is reported, not hidden)."""
    import inspect

    params = inspect.signature(ets.ik_LM).parameters
    found = {k: params[k].default for k in RTB_DEFAULTS if k in params}
    if found != RTB_DEFAULTS:
        print(f"  note: Robotics Toolbox ik_LM defaults are {found}, the bench expected {RTB_DEFAULTS}")
    return found


class Case:
    """One robot: armgen's compiled robot, its Robotics Toolbox twin, targets and starts."""

    def __init__(self, robot: Robot, n: int, seed: int) -> None:
        self.robot = robot
        self.model = robot.manifest["model"]
        self.rtb = rtb_robot(self.model)
        self.ets = self.rtb.ets()
        self.rtb_defaults = check_rtb_signature(self.ets)
        rng = np.random.default_rng(seed)
        lo, hi = robot.lower, robot.upper
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise SystemExit(f"bench ik: {robot.name} has a joint without finite limits")
        self.q_true = rng.uniform(lo, hi, (n, robot.dof))
        self.q0 = rng.uniform(lo, hi, (n, robot.dof))
        self.targets = np.ascontiguousarray(robot.tool_pose(self.q_true).reshape(n, 4, 4))
        rtb_T = self.fk_rtb(self.q_true)
        self.fk_agreement = float(np.max(np.abs(rtb_T - self.targets)))
        if self.fk_agreement > FK_AGREEMENT:
            raise SystemExit(f"bench ik: {robot.name}: armgen's and Robotics Toolbox's FK differ by "
                             f"{self.fk_agreement:.2e} (> {FK_AGREEMENT:g}): the DH mapping is wrong")
        # Closed-form IK, where the robot has it (welding7-type arms): phi of the generating q.
        self.analytic: ik_analytic.AnalyticIK | None = None
        self.analytic_numpy: ik_analytic.AnalyticIK | None = None
        self.phis = (self.q_true[:, 1] + self.q_true[:, 2] + self.q_true[:, 3]).tolist() if robot.dof == 7 else []
        if robot.manifest.get("ik_analytic"):
            self.analytic = ik_analytic.AnalyticIK(robot, compiled=True)
            self.analytic_numpy = ik_analytic.AnalyticIK(robot, compiled=False)
        self.solvers = SOLVERS + (ANALYTIC_SOLVERS if self.analytic is not None else ())

    def fk_armgen(self, q: np.ndarray) -> np.ndarray:
        return self.robot.tool_pose(q).reshape(len(q), 4, 4)

    def fk_rtb(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.ets.fkine(q).A).reshape(len(q), 4, 4)


SOLVERS = ("armgen", "rtb", "rtb_matched")
ANALYTIC_SOLVERS = ("analytic", "analytic_objects", "analytic_numpy")
SOLVER_LABELS = {"armgen": "armgen ik.solve", "rtb": "rtb ik_LM (defaults)",
                 "rtb_matched": f"rtb ik_LM tol={0.5 * TOLERANCE**2:g}",
                 "analytic": "armgen analytic (C) solve_arrays, all branches",
                 "analytic_objects": "armgen analytic (C) solve, all branches as IKSolution",
                 "analytic_numpy": "armgen analytic numpy reference solve, all branches"}


def time_single(case: Case, block: int = BLOCK, count: int | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Every solver, one target per call, interleaved in blocks of ``block`` targets (each solver
    solves the block's targets in a row, the solvers' order rotated block by block): times and
    solutions of the first ``count`` targets (default all).

    In blocks each solver runs warm, as in a loop of IK calls; ``block=1`` alternates the
    solvers on every target, so each call starts with the others' code and data in the caches
    (the "cold" column).

    ``armgen``: ``ik.solve`` with ``seed = SEED + k`` (what the batch call
    uses for target k); ``rtb``: ``ik_LM`` with its defaults; ``rtb_matched``:
    ``ik_LM`` with ``tol = ½·TOLERANCE²``, so that its success means the same
    residual ≤ ``TOLERANCE`` as armgen's (E = ½|e|²).
    """
    n, dof = case.q0.shape
    n = n if count is None else min(n, count)
    robot, ets, targets, q0 = case.robot, case.ets, case.targets, case.q0
    opts = ARMGEN_OPTIONS
    matched_tol = 0.5 * TOLERANCE**2
    out = {name: {"q": np.empty((n, dof)), "t": np.empty(n), "success": np.empty(n, bool), "residual": np.empty(n),
                  "iterations": np.zeros(n, np.int64), "restart": np.zeros(n, np.int64),
                  "count": np.zeros(n, np.int64), "recovered": np.zeros(n, bool)} for name in case.solvers}
    clock = time.perf_counter

    def armgen(k: int) -> None:
        o = out["armgen"]
        t0 = clock()
        s = ik.solve(robot, targets[k], q0[k], seed=SEED + k, **opts)
        o["t"][k] = clock() - t0
        o["q"][k], o["success"][k], o["residual"][k], o["iterations"][k], o["restart"][k] = (
            s.q, s.success, s.residual, s.iterations, s.restart)

    def rtb(k: int) -> None:
        o = out["rtb"]
        t0 = clock()
        s = ets.ik_LM(targets[k], q0=q0[k])
        o["t"][k] = clock() - t0
        o["q"][k], o["success"][k], o["residual"][k], o["iterations"][k], o["restart"][k] = (
            s.q, s.success, s.residual, s.iterations, s.searches - 1)

    def rtb_matched(k: int) -> None:
        o = out["rtb_matched"]
        t0 = clock()
        s = ets.ik_LM(targets[k], q0=q0[k], tol=matched_tol)
        o["t"][k] = clock() - t0
        o["q"][k], o["success"][k], o["residual"][k], o["iterations"][k], o["restart"][k] = (
            s.q, s.success, s.residual, s.iterations, s.searches - 1)

    phis, q_true = case.phis, case.q_true

    def keep(o: dict[str, np.ndarray], k: int, qs: np.ndarray, error: np.ndarray) -> None:
        """All branches of target k: the stored q is the one nearest q_true (mod 2π), for the FK check."""
        o["count"][k] = len(qs)
        if len(qs) == 0:
            o["q"][k], o["success"][k], o["residual"][k], o["recovered"][k] = q0[k], False, math.inf, False
            return
        dist = np.abs(np.pi - np.mod(np.pi - (qs - q_true[k]), 2 * np.pi)).max(axis=1)
        i = int(np.argmin(dist))
        o["q"][k], o["residual"][k] = qs[i], error[i]
        o["success"][k] = bool(np.any(error <= ANALYTIC_TOL))
        o["recovered"][k] = bool(dist[i] <= ANALYTIC_TOL)

    if case.analytic is not None:
        lean = ik_analytic.solve_arrays  # the module-level calls, as a user writes them
        full = ik_analytic.solve
        numpy_ref = case.analytic_numpy.solve

        def analytic(k: int) -> None:
            t0 = clock()
            r = lean(robot, targets[k], phis[k])
            out["analytic"]["t"][k] = clock() - t0
            keep(out["analytic"], k, r[0], r[2])

        def analytic_objects(k: int) -> None:
            t0 = clock()
            sols = full(robot, targets[k], phis[k])
            out["analytic_objects"]["t"][k] = clock() - t0
            keep(out["analytic_objects"], k, np.array([s.q for s in sols]).reshape(-1, dof),
                 np.array([s.error for s in sols]))

        def analytic_numpy(k: int) -> None:
            t0 = clock()
            sols = numpy_ref(targets[k], phis[k])
            out["analytic_numpy"]["t"][k] = clock() - t0
            keep(out["analytic_numpy"], k, np.array([s.q for s in sols]).reshape(-1, dof),
                 np.array([s.error for s in sols]))

    calls = [armgen, rtb, rtb_matched]
    if case.analytic is not None:
        calls += [analytic, analytic_objects, analytic_numpy]
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for b, first in enumerate(range(0, n, block)):
            for j in range(len(calls)):
                call = calls[(j + b) % len(calls)]
                for k in range(first, min(first + block, n)):
                    call(k)
    finally:
        if gc_was:
            gc.enable()
    return out


def time_batch(case: Case) -> tuple[list[float], Any]:
    """armgen's one C call over all N targets (target k uses seed + k, as the single calls): seconds per run."""
    totals, result = [], None
    for _ in range(BATCH_REPEATS):
        t0 = time.perf_counter()
        result = ik.solve(case.robot, case.targets, case.q0, seed=SEED, **ARMGEN_OPTIONS)
        totals.append(time.perf_counter() - t0)
    return totals, result


def time_fixed_costs(case: Case) -> dict[str, dict[str, float]]:
    """Per-call cost of a solve that needs no step (q0 = the exact solution), interleaved, µs.

    ``timer``: the ``perf_counter`` pair alone; ``armgen_solve``: ``ik.solve``
    (Python wrapper + extension + one FK and residual); ``armgen_raw``: the
    extension ``robot.ik`` called directly with the same arguments (the
    difference is ``ik.solve``'s Python-side checks); ``rtb``: ``ik_LM``.
    """
    robot, ets = case.robot, case.ets
    m = min(256, len(case.q_true))
    qs, Ts = case.q_true[:m], case.targets[:m]
    flat = [np.ascontiguousarray(T) for T in Ts]  # one (4, 4) target and one (n,) start per call
    q1 = [np.ascontiguousarray(q) for q in qs]
    o = ARMGEN_OPTIONS
    lower, upper = robot.lower, robot.upper
    clock = time.perf_counter
    variants: dict[str, Callable[[int], Any]] = {
        "timer": lambda k: None,
        "armgen_solve": lambda k: ik.solve(robot, Ts[k], qs[k], seed=k, **o),
        "armgen_raw": lambda k: robot.ik(flat[k], q1[k], ik.TASKS[o["task"]], o["max_iterations"], o["restarts"],
                                         o["tolerance"], o["lambda_min"], o["time_limit"], lower, upper, None, 0.0,
                                         k),
        "rtb": lambda k: ets.ik_LM(Ts[k], q0=qs[k]),
    }
    times: dict[str, list[float]] = {name: [] for name in variants}
    names = list(variants)
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for i in range(OVERHEAD_CALLS):
            k = i % m
            for j in range(len(names)):
                name = names[(i + j) % len(names)]
                f = variants[name]
                t0 = clock()
                f(k)
                times[name].append(clock() - t0)
    finally:
        if gc_was:
            gc.enable()
    return {name: {"median": float(np.median(t) * 1e6), "p99": float(np.percentile(t, 99) * 1e6)}
            for name, t in times.items()}


HARNESS_C = r"""
/* bench/ik.py: the generated closed form alone, every call timed with clock_gettime. */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "@ROBOT@_ik_analytic.h"

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

/* argv: input (n x 17 doubles: target row-major, phi), n, rounds, output (3 x rounds x n doubles:
 * ns with verify, ns without, ns of the empty timer pair), then the solution counts (n ints) */
int main(int argc, char **argv)
{
    if (argc != 5) {
        return 2;
    }
    long n = atol(argv[2]), rounds = atol(argv[3]);
    double *in = malloc(sizeof(double) * 17 * (size_t)n);
    double *t = malloc(sizeof(double) * 3 * (size_t)(rounds * n));
    int *count = malloc(sizeof(int) * (size_t)n);
    FILE *f = fopen(argv[1], "rb");
    if (!in || !t || !count || !f || fread(in, sizeof(double), 17 * (size_t)n, f) != 17 * (size_t)n) {
        return 3;
    }
    fclose(f);
    double q[56], err[8];
    int branch[24];
    volatile int sink = 0;
    for (long r = 0; r < rounds; ++r) {
        for (long k = 0; k < n; ++k) {
            const double *x = in + 17 * k;
            double t0 = now_ns();
            @ROBOT@_ik_analytic_result a = @ROBOT@_ik_analytic(x, x[16], NULL, NULL, 1, 1, q, branch, err);
            double t1 = now_ns();
            @ROBOT@_ik_analytic_result b = @ROBOT@_ik_analytic(x, x[16], NULL, NULL, 1, 0, q, branch, err);
            double t2 = now_ns();
            double t3 = now_ns();
            t[(size_t)(r * n + k)] = t1 - t0;
            t[(size_t)(rounds * n + r * n + k)] = t2 - t1;
            t[(size_t)(2 * rounds * n + r * n + k)] = t3 - t2;
            sink += a.count + b.count + a.status;
            count[k] = a.status == 0 ? a.count : -1;
        }
    }
    f = fopen(argv[4], "wb");
    if (!f) {
        return 4;
    }
    fwrite(t, sizeof(double), 3 * (size_t)(rounds * n), f);
    fwrite(count, sizeof(int), (size_t)n, f);
    fclose(f);
    return sink < 0;
}
"""


def time_closed_form_c(case: Case, folder: Path) -> dict[str, Any] | None:
    """The generated ``<robot>_ik_analytic.c`` timed in C alone (no Python), per call, with and without FK checks.

    Compiled as the runtime compiles it (``<robot>_tool_pose.c`` with MATH_FLAGS, the
    solver with IK_FLAGS) and linked into a small harness (-O2) that calls it
    on every target (limits on, no q_ref) ``HARNESS_ROUNDS`` times; each call
    is timed with a clock_gettime pair, whose own cost is reported beside.
    """
    if case.analytic is None:
        return None
    cc = build.compiler()
    assert cc is not None
    robot, gen = case.robot.name, case.robot.path
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "harness.c").write_text(HARNESS_C.replace("@ROBOT@", robot))
    inc = [f"-I{gen}"]
    cmds = [[*cc, *build.MATH_FLAGS, *inc, "-c", str(gen / f"{robot}_tool_pose.c"), "-o", "robot.o"],
            [*cc, *build.IK_FLAGS, *inc, "-c", str(gen / f"{robot}_ik_analytic.c"), "-o", "ika.o"],
            [*cc, "-O2", "-std=c99", "-D_POSIX_C_SOURCE=199309L", *inc, "-c", "harness.c", "-o", "harness.o"],
            [*cc, "harness.o", "ika.o", "robot.o", "-lm", "-o", "harness"]]
    for cmd in cmds:
        proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise SystemExit(f"bench ik: {shlex.join(cmd)} failed:\n{proc.stdout}{proc.stderr}")
    n = len(case.targets)
    data = np.concatenate([case.targets.reshape(n, 16), np.array(case.phis).reshape(n, 1)], axis=1)
    data.astype(np.float64).tofile(folder / "input.bin")
    proc = subprocess.run([str(folder / "harness"), "input.bin", str(n), str(HARNESS_ROUNDS), "times.bin"],
                          cwd=folder, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"bench ik: the closed-form harness failed (exit {proc.returncode}): {proc.stderr}")
    raw = np.fromfile(folder / "times.bin", dtype=np.float64, count=3 * HARNESS_ROUNDS * n)
    counts = np.fromfile(folder / "times.bin", dtype=np.int32, offset=raw.nbytes)
    with_fk, without, timer = raw.reshape(3, -1)
    py_counts = [len(case.analytic.solve_arrays(case.targets[k], case.phis[k])[0]) for k in range(n)]

    def st(t: np.ndarray) -> dict[str, float]:
        return {"median_ns": float(np.median(t)), "p99_ns": float(np.percentile(t, 99)), "mean_ns": float(t.mean())}

    return {"rounds": HARNESS_ROUNDS, "n": n, "verified": st(with_fk), "unverified": st(without), "timer": st(timer),
            "solutions_mean": float(counts.mean()), "same_counts_as_python": bool(np.array_equal(counts, py_counts))}


WARM_ROUNDS = 3


def time_analytic_back_to_back(case: Case) -> dict[str, dict[str, float]] | None:
    """``solve_arrays`` and ``solve`` on every target in a loop of their own (no other solver between calls,
    caches warm), ``WARM_ROUNDS`` rounds, every call timed: µs median / p99 over all calls."""
    if case.analytic is None:
        return None
    robot, targets, phis = case.robot, case.targets, case.phis
    clock = time.perf_counter
    out = {}
    for key, f in (("analytic", ik_analytic.solve_arrays), ("analytic_objects", ik_analytic.solve)):
        t = np.empty(WARM_ROUNDS * len(targets))
        gc_was = gc.isenabled()
        gc.disable()
        try:
            i = 0
            for _ in range(WARM_ROUNDS):
                for k in range(len(targets)):
                    t0 = clock()
                    f(robot, targets[k], phis[k])
                    t[i] = clock() - t0
                    i += 1
        finally:
            if gc_was:
                gc.enable()
        out[key] = {"median": float(np.median(t) * 1e6), "p99": float(np.percentile(t, 99) * 1e6)}
    return out


def time_fit(t: np.ndarray, iterations: np.ndarray) -> dict[str, float]:
    """Least-squares ``t ≈ fixed + per_iteration · iterations`` over the targets (µs)."""
    A = np.stack([np.ones(len(t)), iterations.astype(float)], axis=1)
    (fixed, per_it), *_ = np.linalg.lstsq(A, np.asarray(t) * 1e6, rcond=None)
    return {"fixed_us": float(fixed), "per_iteration_us": float(per_it)}


def solver_summary(case: Case, sol: dict[str, np.ndarray], reported_residual: np.ndarray,
                   claimed: float) -> dict[str, Any]:
    """Success, accuracy, work and time of one solver, its solutions checked by FK (armgen's and rtb's) and limits.

    ``reported_residual``: the solver's own residual as a norm |e|; ``claimed``:
    the residual its success flag promises (counted: successes whose FK residual exceeds it).
    """
    q, t, ok = sol["q"], sol["t"], sol["success"]
    res_a, entry_a = pose_errors(case.fk_armgen(q), case.targets)
    res_r, entry_r = pose_errors(case.fk_rtb(q), case.targets)
    res = np.maximum(res_a, res_r)
    entry = np.maximum(entry_a, entry_r)
    inside = within_limits(q, case.robot.lower, case.robot.upper)
    strict = (res <= TOLERANCE) & inside
    loose = (res <= LOOSE) & inside
    its, again = sol["iterations"], sol["restart"]

    def over(mask: np.ndarray) -> dict[str, float | None]:
        if not mask.any():
            return {"max": None, "median": None, "max_entry": None, "median_entry": None}
        return {"max": float(res[mask].max()), "median": float(np.median(res[mask])),
                "max_entry": float(entry[mask].max()), "median_entry": float(np.median(entry[mask]))}

    return {
        "n": len(q),
        "reported_success": float(ok.mean()),
        "strict_success": float(strict.mean()),
        "loose_success": float(loose.mean()),
        "within_limits": float(inside.mean()),
        "claimed_residual": claimed,
        # 1e-15: numpy's FK and the solver's C round differently
        "reported_success_but_residual_over_claim": int((ok & (res > claimed + 1e-15)).sum()),
        "residual_over_reported_successes": over(ok),
        "residual_over_strict_successes": over(strict),
        "residual_all": {"max": float(res.max()), "median": float(np.median(res))},
        "reported_residual_max_over_reported_successes": float(reported_residual[ok].max()) if ok.any() else None,
        "fk_cross_check": float(np.max(np.abs(res_a - res_r))),
        "iterations": {"median": float(np.median(its)), "mean": float(np.mean(its)),
                       "p99": float(np.percentile(its, 99)), "max": int(its.max())},
        "restarts": {"used_share": float(np.mean(again > 0)), "mean": float(np.mean(again)),
                     "p99": float(np.percentile(again, 99)), "max": int(again.max())},
        "time_us": stats_us(t),
        "time_us_successes": stats_us(t[ok]),
        "time_us_failures": stats_us(t[~ok]),
        "time_fit": time_fit(t, its),
        "strict_failures_first_50": [int(k) for k in np.flatnonzero(~strict)[:50]],
    }


SWEEP = (  # armgen's public options, batch call on the first SWEEP_N targets
    {"max_iterations": 100, "restarts": 20},
    {"max_iterations": 50, "restarts": 40},
    {"max_iterations": 30, "restarts": 60},
    {"max_iterations": 20, "restarts": 100},
    {"max_iterations": 100, "restarts": 20, "limits": False},
)
SWEEP_N = 2000


SWEEP_ROUNDS = 3


def option_sweep(case: Case) -> list[dict[str, Any]]:
    """armgen's batch call (C only) over other option values: where its time and failures go.

    ``SWEEP_ROUNDS`` rounds, every option set once per round (round-robin), the
    fastest round kept: the work is deterministic, so the minimum is the
    least-disturbed measurement on a shared machine.
    """
    m = min(SWEEP_N, len(case.q0))
    targets, q0 = case.targets[:m], case.q0[:m]
    best = [math.inf] * len(SWEEP)
    results: list[Any] = [None] * len(SWEEP)
    for _ in range(SWEEP_ROUNDS):
        for i, change in enumerate(SWEEP):
            t0 = time.perf_counter()
            results[i] = ik.solve(case.robot, targets, q0, seed=SEED, **{**ARMGEN_OPTIONS, **change})
            best[i] = min(best[i], time.perf_counter() - t0)
    rows = []
    for change, s, dt in zip(SWEEP, results, best, strict=True):
        res, _ = pose_errors(case.fk_armgen(s.q), targets)
        inside = within_limits(s.q, case.robot.lower, case.robot.upper)
        rows.append({"options": change, "n": m, "per_solve_us": dt / m * 1e6,
                     "success_in_limits": float(np.mean((res <= TOLERANCE) & inside)),
                     "within_limits": float(inside.mean()), "iterations_mean": float(np.mean(s.iterations)),
                     "restart_share": float(np.mean(s.restart > 0))})
    return rows


def run_case(case: Case, log: Callable[[str], None]) -> dict[str, Any]:
    """Every measurement of one robot."""
    n = len(case.q0)
    name = case.robot.name
    log(f"{name}: fixed per-call costs ...")
    fixed = time_fixed_costs(case)
    log(f"{name}: {n:,} targets, {len(case.solvers)} solvers interleaved in blocks of {BLOCK}, one target per call ...")
    single = time_single(case)
    log(f"{name}: the first {COLD_N:,} targets again, solvers alternating on every target (cold caches) ...")
    cold = {key: stats_us(v["t"]) for key, v in time_single(case, block=1, count=COLD_N).items()}
    log(f"{name}: armgen batch call x{BATCH_REPEATS}, option sweep ...")
    totals, batch = time_batch(case)
    sweep = option_sweep(case)
    a = single["armgen"]
    same_as_batch = bool(np.array_equal(batch.q, a["q"]) and np.array_equal(batch.success, a["success"]))
    solvers = {"armgen": solver_summary(case, a, a["residual"], TOLERANCE)}
    for key, tol in (("rtb", RTB_DEFAULTS["tol"]), ("rtb_matched", 0.5 * TOLERANCE**2)):
        r = single[key]
        solvers[key] = solver_summary(case, r, np.sqrt(2.0 * r["residual"]), math.sqrt(2.0 * tol))
        solvers[key]["reported_E_max_over_reported_successes"] = (
            float(r["residual"][r["success"]].max()) if r["success"].any() else None)
    for key in case.solvers:
        if key in ANALYTIC_SOLVERS:
            r = single[key]
            solvers[key] = solver_summary(case, r, r["residual"], ANALYTIC_TOL)
            solvers[key]["solutions_per_target_mean"] = float(r["count"].mean())
            solvers[key]["generating_q_recovered"] = float(r["recovered"].mean())
    if case.analytic is not None:
        log(f"{name}: the generated closed form alone in C ...")
    closed_form_c = time_closed_form_c(case, CACHE_DIR / "ik" / f"{name}_ika_harness")
    back_to_back = time_analytic_back_to_back(case)
    batch_per_solve = float(np.min(totals) / n * 1e6)  # deterministic work: the least-disturbed run
    solvers["armgen"]["batch"] = {"per_solve_us_fastest_run": batch_per_solve, "runs_s": totals,
                                  "same_solutions_as_single_calls": same_as_batch}
    ta = solvers["armgen"]["time_us"]
    ratios = {}
    for key in ("rtb", "rtb_matched"):
        tr = solvers[key]["time_us"]
        ratios[key] = {"median": ta["median"] / tr["median"], "p99": ta["p99"] / tr["p99"],
                       "mean": ta["mean"] / tr["mean"], "batch_mean": batch_per_solve / tr["mean"]}
    targets = {"success": solvers["armgen"]["strict_success"] >= 0.995,
               "speed_median": ratios["rtb"]["median"] <= 0.1, "speed_p99": ratios["rtb"]["p99"] <= 0.1}
    if back_to_back is not None:
        targets["analytic_median_below_5us"] = back_to_back["analytic"]["median"] < ANALYTIC_TARGET_US
        targets["analytic_interleaved_median_below_5us"] = (solvers["analytic"]["time_us"]["median"]
                                                            < ANALYTIC_TARGET_US)
    return {"robot": name, "dof": case.robot.dof, "n": n, "fk_agreement_armgen_vs_rtb": case.fk_agreement,
            "rtb_ik_LM_defaults": dict(case.rtb_defaults), "fixed_costs_us": fixed, "solvers": solvers,
            "solver_order": list(case.solvers), "closed_form_c": closed_form_c,
            "analytic_back_to_back_us": back_to_back, "cold_time_us": cold,
            "option_sweep": sweep, "ratios_armgen_over": ratios, "targets": targets}


# ---------------------------------------------------------------------------
# Tables


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.2f} %"


def _e(x: float | None) -> str:
    return "–" if x is None else f"{x:.1e}"


def _us(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x:,.0f}" if x >= 100 else f"{x:.1f}"


def _ratio(x: float) -> str:
    return f"{x:.3f}× ({1 / x:.1f}× faster)" if x < 1 else f"{x:.3f}× ({x:.1f}× slower)"


def _met(ok: bool) -> str:
    return "met" if ok else "MISSED"


def tables(res: dict[str, Any]) -> list[report.Table]:
    """The IK tables: success/accuracy, time, ratios and targets, fixed costs, armgen option sweep."""
    out: list[report.Table] = []
    rows = []
    for c in res["robots"]:
        for key in c.get("solver_order", SOLVERS):
            s = c["solvers"][key]
            ok = s["residual_over_reported_successes"]
            rows.append([c["robot"], SOLVER_LABELS[key], _pct(s["reported_success"]), _pct(s["strict_success"]),
                         _pct(s["loose_success"]), _pct(s["within_limits"]), _e(ok["max"]), _e(ok["median"]),
                         _e(ok["max_entry"]), f"{s['iterations']['median']:.0f} / {s['iterations']['p99']:.0f}",
                         _pct(s["restarts"]["used_share"])])
    out.append((f"Success and accuracy, N = {res['settings']['n']:,} targets per robot "
                "(residual |(Δp, log ΔR)| recomputed by FK: the worse of armgen's and rtb's FK)",
                ["robot", "solver", "success (own flag)", f"residual ≤ {TOLERANCE:g} & in limits",
                 f"residual ≤ {LOOSE:g} & in limits", "in limits", "max residual (own successes)",
                 "median residual (own successes)", "max |FK(q) − T| entry (own successes)",
                 "iterations median / p99", "needed a restart"], rows))
    rows = []
    for c in res["robots"]:
        for key in c.get("solver_order", SOLVERS):
            s = c["solvers"][key]
            t, fit = s["time_us"], s["time_fit"]
            batch = _us(s["batch"]["per_solve_us_fastest_run"]) if key == "armgen" else "–"
            closed = key in ANALYTIC_SOLVERS  # no iterations: no fixed cost, no fit
            fixed = None if closed else c["fixed_costs_us"]["armgen_solve" if key == "armgen" else "rtb"]["median"]
            cold = c.get("cold_time_us", {}).get(key, {})
            rows.append([c["robot"], SOLVER_LABELS[key], _us(t["median"]), _us(t["p99"]), _us(t["mean"]),
                         _us(t["max"]), f"{_us(cold.get('median'))} / {_us(cold.get('p99'))}", batch, _us(fixed),
                         "–" if closed else f"{fit['fixed_us']:.1f} + {fit['per_iteration_us']:.2f}·it"])
    out.append((f"Time per solve (µs): single calls from Python, perf_counter around each, solvers interleaved "
                f"in blocks of {BLOCK} targets",
                ["robot", "solver", "median", "p99", "mean", "max",
                 f"median / p99, first {COLD_N:,} targets, solvers alternating every call (cold caches)",
                 f"batch call total / N (C loop, a mean; fastest of {BATCH_REPEATS})",
                 "fixed cost (start at the solution)", "least-squares fit µs ≈ a + b·iterations"], rows))
    rows = []
    for c in res["robots"]:
        q, q2, t = c["ratios_armgen_over"]["rtb"], c["ratios_armgen_over"]["rtb_matched"], c["targets"]
        rows.append([c["robot"], _ratio(q["median"]), _ratio(q["p99"]), _ratio(q["mean"]), _ratio(q["batch_mean"]),
                     _ratio(q2["median"]), _ratio(q2["p99"]), _met(t["success"]),
                     f"{_met(t['speed_median'])} / {_met(t['speed_p99'])}"])
    out.append(("Time ratios armgen / rtb and issue 4's targets",
                ["robot", "median vs rtb defaults", "p99 vs rtb defaults", "mean vs rtb defaults",
                 "armgen batch/N vs rtb mean", f"median vs rtb tol={0.5 * TOLERANCE**2:g}",
                 f"p99 vs rtb tol={0.5 * TOLERANCE**2:g}", "target: success ≥ 99.5 % at ≤ 1e-10",
                 "target: ≥ 10× faster than ik_LM defaults (median / p99)"], rows))
    rows = []
    for c in res["robots"]:
        for key in c.get("solver_order", ()):
            if key not in ANALYTIC_SOLVERS:
                continue
            s, cf = c["solvers"][key], c.get("closed_form_c") or {}
            t = s["time_us"]
            warm = (c.get("analytic_back_to_back_us") or {}).get(key)
            cells = [c["robot"], SOLVER_LABELS[key], _us(t["median"]), _us(t["p99"]),
                     f"{_us(warm['median'])} / {_us(warm['p99'])}" if warm else "–", _us(t["mean"]),
                     f"{s['solutions_per_target_mean']:.2f}", _pct(s["reported_success"]),
                     _pct(s["strict_success"]), _pct(s["generating_q_recovered"])]
            if key == "analytic":
                cells += [f"{_us(cf['verified']['median_ns'] / 1e3)} / {_us(cf['verified']['p99_ns'] / 1e3)}"
                          if cf else "–",
                          f"{_us(cf['unverified']['median_ns'] / 1e3)} / {_us(cf['unverified']['p99_ns'] / 1e3)}"
                          if cf else "–",
                          f"{_met(c['targets']['analytic_median_below_5us'])} / "
                          f"{_met(c['targets']['analytic_interleaved_median_below_5us'])}"]
            else:
                cells += ["–", "–", "–"]
            rows.append(cells)
    if rows:
        out.append(("Analytic IK (welding7-type arms): every branch for one target at phi = q2 + q3 + q4 of the "
                    "generating q, limits on, FK-checked to 1e-9; single calls from Python, interleaved with the "
                    "numeric solvers above",
                    ["robot", "call", "median µs (interleaved)", "p99 µs (interleaved)",
                     f"back to back, no other solver between calls: median / p99 µs ({WARM_ROUNDS} rounds)",
                     "mean µs (interleaved)", "solutions per target",
                     f"success (a solution within {ANALYTIC_TOL:g} and the limits)",
                     f"nearest to q_true: residual ≤ {TOLERANCE:g} & in limits", "generating q among them",
                     f"closed form alone in C, with FK checks: median / p99 µs ({HARNESS_ROUNDS} rounds)",
                     "closed form alone in C, no FK checks: median / p99 µs",
                     f"target: < {ANALYTIC_TARGET_US:g} µs from Python (median back to back / interleaved)"],
                    rows))
    rows = []
    for c in res["robots"]:
        f = c["fixed_costs_us"]
        rows.append([c["robot"], _us(f["timer"]["median"]), _us(f["armgen_solve"]["median"]),
                     _us(f["armgen_raw"]["median"]),
                     _us(f["armgen_solve"]["median"] - f["armgen_raw"]["median"]), _us(f["rtb"]["median"])])
    out.append((f"Fixed cost per call (µs, median of {OVERHEAD_CALLS:,} interleaved calls starting at the exact "
                "solution: no LM step)",
                ["robot", "perf_counter pair", "armgen ik.solve", "armgen robot.ik (the extension, no wrapper)",
                 "ik.solve's Python-side work", "rtb ik_LM"], rows))
    rows = []
    for c in res["robots"]:
        for r in c["option_sweep"]:
            opts = ", ".join(f"{k}={v}" for k, v in r["options"].items())
            rows.append([c["robot"], opts, _us(r["per_solve_us"]), _pct(r["success_in_limits"]),
                         _pct(r["within_limits"]), f"{r['iterations_mean']:.1f}", _pct(r["restart_share"])])
    m = min(SWEEP_N, res["settings"]["n"])
    out.append((f"armgen option sweep: batch call (C loop) on the first {m:,} targets, other options at their "
                f"defaults (fastest of {SWEEP_ROUNDS} round-robin rounds)",
                ["robot", "options", "µs per solve (mean)", f"residual ≤ {TOLERANCE:g} & in limits", "in limits",
                 "iterations mean", "needed a restart"], rows))
    return out


def notes(res: dict[str, Any]) -> list[str]:
    """Lines under the tables."""
    lines = [""]
    for c in res["robots"]:
        cf = c.get("closed_form_c")
        if cf:
            lines.append(f"- {c['robot']}: closed form in C: the clock_gettime pair alone costs "
                         f"{cf['timer']['median_ns']:.0f} ns (median; not subtracted); solutions per target "
                         f"{cf['solutions_mean']:.2f}, the same counts as from Python: "
                         f"{'yes' if cf['same_counts_as_python'] else 'NO'}.")
        a = c["solvers"]["armgen"]
        cross = max(s["fk_cross_check"] for s in c["solvers"].values())
        lines.append(f"- {c['robot']}: armgen FK vs rtb FK at the {c['n']:,} target configurations: max entry "
                     f"difference {c['fk_agreement_armgen_vs_rtb']:.1e}; the two FKs' residuals of the same "
                     f"solutions differ by ≤ {cross:.1e}.")
        lines.append(f"- {c['robot']}: armgen's batch call returns the same q as its single calls: "
                     f"{'yes' if a['batch']['same_solutions_as_single_calls'] else 'NO'}; armgen successes whose FK "
                     f"residual exceeds {TOLERANCE:g}: {a['reported_success_but_residual_over_claim']}; "
                     f"restarts mean {a['restarts']['mean']:.2f}, max {a['restarts']['max']}; "
                     f"time median over its failures {_us(a['time_us_failures'].get('median'))} µs.")
        for key in ("rtb", "rtb_matched"):
            r = c["solvers"][key]
            lines.append(f"- {c['robot']}: {SOLVER_LABELS[key]}: searches beyond the first mean "
                         f"{r['restarts']['mean']:.2f}, max {r['restarts']['max']}; reported E = ½|e|² ≤ "
                         f"{_e(r['reported_E_max_over_reported_successes'])} over its successes, whose FK residual "
                         f"exceeds the promised |e| ≤ {r['claimed_residual']:.2g} in "
                         f"{r['reported_success_but_residual_over_claim']} cases; time median over its failures "
                         f"{_us(r['time_us_failures'].get('median'))} µs.")
    return lines


def render_markdown(res: dict[str, Any]) -> str:
    s = res["system"]
    st = res["settings"]
    head = [
        "# armgen benchmark: inverse kinematics (armgen ik.solve vs Robotics Toolbox ik_LM)",
        "",
        "Generated by `python -m bench --only ik` (also part of `make bench`); see bench/README.md, section IK.",
        "",
        f"- date: {s['date']}, armgen commit {s['git_commit']}",
        f"- CPU: {s['cpu']} ({s['logical_cpus']} logical CPUs; {', '.join(s['cpu_features'])}); "
        f"load average at start {', '.join(f'{x:.2f}' for x in s['load_average_at_start'] or [])}, at end "
        f"{', '.join(f'{x:.2f}' for x in s.get('load_average_at_end') or [])} (a shared machine: compare the "
        "interleaved ratios, not absolute times across runs)",
        f"- compiler: {s['cc_version']}; MATH_FLAGS `{' '.join(s['math_flags'])}`, IK solver flags "
        f"`{' '.join(s['ik_flags'])}`",
        f"- Python {s['python']}; " + ", ".join(f"{k} {v}" for k, v in s["versions"].items()),
        f"- targets: N = {st['n']:,} per robot, T = FK(q), q uniform within the joint limits; starts q0 uniform "
        f"within the limits (numpy default_rng({st['seed']}): q first, then q0); the same for both solvers",
        f"- armgen: `ik.solve(robot, T, q0, seed=seed+k, {', '.join(f'{k}={v!r}' for k, v in st['armgen'].items())})`"
        " (its defaults)",
        f"- rtb: `robot.ets().ik_LM(T, q0=q0)` with its defaults "
        f"({', '.join(f'{k}={v!r}' for k, v in st['rtb'].items())}); `tol` bounds E = ½|e|², so its default "
        f"accepts |e| < {math.sqrt(2 * RTB_DEFAULTS['tol']):.2e}; the row `tol={st['rtb_matched_tol']:g}` is the "
        f"same call asking for |e| ≤ {TOLERANCE:g}, armgen's accuracy; its restarts come from its own random "
        "generator (Eigen's Random, i.e. C rand(), not seeded by the bench)",
        f"- the solvers take turns in blocks of {BLOCK} targets (each solves the block's targets in a row, the "
        f"order of the solvers rotated block by block): each runs warm, as in a loop of IK calls, and all share "
        f"the machine's noise; the 'cold caches' column repeats the first {COLD_N:,} targets with the solvers "
        "alternating on every call; the garbage collector is off during the timed loops",
        "- success columns: 'own flag' is what the solver reports; the residual columns recompute "
        "|(p_T − p, log(R_T Rᵀ))| from FK(q) and also require q within the limits (±1e-12)",
        "- robots: welding7 (`robots/welding7.toml`) and puma560 (`robots/puma560.toml`), the shipped models",
        "",
    ]
    body = [report.markdown_table(*t) for t in tables(res)]
    return "\n".join(head) + "\n" + "\n".join(body) + "\n".join(notes(res)) + "\n"


def print_tables(res: dict[str, Any]) -> None:
    for table in tables(res):
        report.print_text_table(*table)
    for line in notes(res):
        print(line)


def write(res: dict[str, Any], folder: Path) -> tuple[Path, Path]:
    """``ik.md`` and ``ik.json``."""
    return report.write_results(folder, "ik", render_markdown(res), res)


def main(n: int, out: Path, log: Callable[[str], None]) -> int:
    """Run the IK benchmark on welding7 and puma560 (the shipped models); write ``out/ik.md`` and ``out/ik.json``.

    Returns 0, or 1 when a solver's reported success disagrees with the FK check (armgen only).
    """
    try:
        import roboticstoolbox  # noqa: F401
    except ImportError as e:
        raise SystemExit("bench ik: needs roboticstoolbox-python (`make bench` installs the bench extra)") from e
    cc = build.compiler()
    if cc is None:
        raise SystemExit("bench ik: no C compiler ($CC, else cc)")
    robots = []
    for robot in (load("welding7", backend="c"), load("puma560", backend="c")):  # the shipped models
        if (why := rtb_unsupported(robot.manifest["model"])) is not None:
            print(f"bench ik: skipping {robot.name}: {why}")
            continue
        robots.append(robot)
    if not robots:
        print("bench ik: no robot to compare with the Robotics Toolbox; nothing written")
        return 0
    sysinfo = system.describe(cc)
    sysinfo["ik_flags"] = list(getattr(build, "IK_FLAGS", ()))
    sysinfo["versions"].update({d: system._version(d) for d in ("roboticstoolbox-python", "spatialmath-python")})
    cases = [run_case(Case(robot, n, SEED), log) for robot in robots]
    sysinfo["load_average_at_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    res = {"group": "ik", "system": sysinfo,
           "settings": {"n": n, "seed": SEED, "tolerance": TOLERANCE, "loose": LOOSE, "limit_slack": LIMIT_SLACK,
                        "armgen": ARMGEN_OPTIONS, "rtb": RTB_DEFAULTS, "rtb_matched_tol": 0.5 * TOLERANCE**2,
                        "overhead_calls": OVERHEAD_CALLS, "sweep_n": SWEEP_N, "sweep_rounds": SWEEP_ROUNDS,
                        "batch_repeats": BATCH_REPEATS},
           "robots": cases}
    print_tables(res)
    md, js = write(res, out)
    print(f"\nwrote {md.relative_to(ROOT) if md.is_relative_to(ROOT) else md} and {js.name}")
    bad = [c["robot"] for c in cases if c["solvers"]["armgen"]["reported_success_but_residual_over_claim"]]
    if bad:
        print(f"bench ik: armgen reported success above tolerance by FK on {', '.join(bad)}")
        return 1
    return 0
