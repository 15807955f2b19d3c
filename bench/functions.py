"""The list of benchmarked functions and their benchmark inputs.

A function is benchmarked when the robot's generated ``manifest.json`` lists
it (C ``<robot>_<name>``, Python ``robot.<name>``) with as many inputs as its
entry here. Adding a function to armgen's generator is therefore enough for
it to appear in ``make bench``: the CasADi reference (``bench.casadi_ref``
method ``SXModel.<name>``), the Pinocchio Python call
(``bench.pinocchio_ref.PY_CALLS``) and the Pinocchio C++ call
(``bench/cpp/pinocchio_bench.cpp``) of every entry below already exist.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

# Roles of inputs, in the order a function takes them, with their units.
ROLE_UNITS = {"q": "rad or m", "qd": "rad/s or m/s", "qdd": "rad/s² or m/s²", "tau": "N·m or N"}


@dataclass(frozen=True)
class BenchFunction:
    """One benchmarked function.

    ``name``: armgen's name; ``group``: the results file it goes to
    (``kinematics`` or ``dynamics``); ``inputs``: input roles in call order
    (``"q"``, ``"qd"``, ``"qdd"``, ``"tau"``); ``pinocchio``: what the Pinocchio
    columns call, for the tables. ``conditioned``: the result is a linear solve
    with M(q), so implementations may differ by up to cond(M) × rounding; the
    agreement check divides by cond(M(q)).
    """

    name: str
    group: str
    inputs: tuple[str, ...]
    pinocchio: str
    doc: str
    conditioned: bool = False


FUNCTIONS: tuple[BenchFunction, ...] = (
    BenchFunction("tool_pose", "kinematics", ("q",), "forwardKinematics + updateFramePlacement",
                  "tool pose base_T_tool, 4 × 4"),
    BenchFunction("jacobian", "kinematics", ("q",), "computeFrameJacobian(LOCAL_WORLD_ALIGNED)",
                  "geometric Jacobian of the tool origin, 6 × n, rows (v; ω)"),
    BenchFunction("mass_matrix", "dynamics", ("q",), "crba", "joint-space inertia M(q), n × n"),
    BenchFunction("nonlinear_effects", "dynamics", ("q", "qd"), "nonLinearEffects", "C(q, q̇) q̇ + g(q), n"),
    BenchFunction("gravity_vector", "dynamics", ("q",), "computeGeneralizedGravity", "g(q), n"),
    BenchFunction("inverse_dynamics", "dynamics", ("q", "qd", "qdd"), "rnea", "τ(q, q̇, q̈), n"),
    BenchFunction("forward_dynamics", "dynamics", ("q", "qd", "tau"), "aba", "q̈(q, q̇, τ), n",
                  conditioned=True),
)


@dataclass(frozen=True)
class Selected:
    """A registry entry matched with the robot's manifest entry."""

    spec: BenchFunction
    manifest: Mapping[str, Any]

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def out_size(self) -> int:
        """Number of doubles the (single) output holds."""
        return math.prod(self.manifest["outputs"][0]["shape"])

    @property
    def in_sizes(self) -> list[int]:
        return [math.prod(a["shape"]) for a in self.manifest["inputs"]]


def select(manifest: Mapping[str, Any], groups: tuple[str, ...] | None = None) -> tuple[list[Selected], list[str]]:
    """The registry entries the generated robot provides, and notes on the ones skipped."""
    by_name = {f["name"]: f for f in manifest["functions"]}
    chosen, skipped = [], []
    for spec in FUNCTIONS:
        if groups is not None and spec.group not in groups:
            continue
        entry = by_name.get(spec.name)
        if entry is None:
            skipped.append(f"{spec.name}: not generated for {manifest['robot']} yet")
        elif len(entry["inputs"]) != len(spec.inputs) or len(entry["outputs"]) != 1:
            skipped.append(f"{spec.name}: generated with {len(entry['inputs'])} input(s) and "
                           f"{len(entry['outputs'])} output(s), the benchmark expects {len(spec.inputs)} and 1")
        else:
            chosen.append(Selected(spec, entry))
    return chosen, skipped


# Generated functions with no counterpart in the comparison set (CasADi reference, Pinocchio call):
# timed for armgen alone, in C and from Python. Their results file: "dynamics" for these, else
# "kinematics".
OTHER_DYNAMICS = ("christoffel_symbols", "coriolis_matrix", "coriolis_vector", "kinetic_energy", "potential_energy")


@dataclass(frozen=True)
class Other:
    """A generated function outside ``FUNCTIONS``: its input roles and output sizes, from the manifest."""

    name: str
    group: str
    inputs: tuple[str, ...]
    out_sizes: tuple[int, ...]
    ops: int

    @property
    def out_size(self) -> int:
        return sum(self.out_sizes)


def others(manifest: Mapping[str, Any], groups: tuple[str, ...] | None = None) -> list[Other]:
    """The generated functions not in ``FUNCTIONS`` whose inputs are all benchmark roles."""
    listed = {f.name for f in FUNCTIONS}
    out = []
    for f in manifest["functions"]:
        roles = tuple(a["name"] for a in f["inputs"])
        group = "dynamics" if f["name"] in OTHER_DYNAMICS else "kinematics"
        if f["name"] in listed or not all(r in ROLE_UNITS for r in roles) or (groups and group not in groups):
            continue
        out.append(Other(f["name"], group, roles, tuple(math.prod(a["shape"]) for a in f["outputs"]),
                         int(f.get("ops", 0))))
    return out


def unlisted(manifest: Mapping[str, Any]) -> list[str]:
    """Generated functions that are not in the benchmark list."""
    listed = {f.name for f in FUNCTIONS}
    return [f["name"] for f in manifest["functions"] if f["name"] not in listed]


def make_inputs(manifest: Mapping[str, Any], count: int, seed: int = 2024) -> dict[str, np.ndarray]:
    """Random inputs for every role, each (count, n) float64, C order.

    ``q`` uniform within the joint limits (±π rad / ±1 m where unlimited);
    ``qd`` uniform within ±min(velocity limit, 3); ``qdd`` uniform in ±5;
    ``tau`` uniform within ±min(effort limit / 2, 50). Seeded: every run uses
    the same inputs.
    """
    rng = np.random.default_rng(seed)
    joints = manifest["model"]["joints"]
    n = len(joints)

    def bound(value: float | None, default: float) -> float:
        return default if value is None or not math.isfinite(value) else float(value)

    lo = np.array([bound(j["limits"]["position"][0], -math.pi if j["type"] == "revolute" else -1.0) for j in joints])
    hi = np.array([bound(j["limits"]["position"][1], math.pi if j["type"] == "revolute" else 1.0) for j in joints])
    vel = np.array([min(bound(j["limits"]["velocity"], 3.0), 3.0) for j in joints])
    eff = np.array([min(bound(j["limits"]["effort"], 100.0) / 2, 50.0) for j in joints])
    return {
        "q": np.ascontiguousarray(rng.uniform(lo, hi, (count, n))),
        "qd": np.ascontiguousarray(rng.uniform(-vel, vel, (count, n))),
        "qdd": np.ascontiguousarray(rng.uniform(-5.0, 5.0, (count, n))),
        "tau": np.ascontiguousarray(rng.uniform(-eff, eff, (count, n))),
    }


# Issue 7 (item 2): batch throughput of the vectorised batch kernels against CasADi's single call.
THROUGHPUT_FUNCTIONS = ("tool_pose", "jacobian", "mass_matrix", "inverse_dynamics", "forward_dynamics")
THROUGHPUT_TARGET = 3.0  # CasADi SX C single-call time ÷ armgen batch time per evaluation, at least


def throughput_entry(name: str, math_key: str, c_times: Mapping[str, Any]) -> dict[str, Any]:
    """The throughput rows' timings of one function from the C harness's variants (None where not run).

    ``batch``: ``<robot>_<name>_batch`` over the first ``charness.THROUGHPUT_N`` configurations;
    ``loop``: single calls over the same configurations into the same output (the batch form before
    the vector kernels).
    """
    batch = c_times.get(f"armgen_batchtp/{name}/{math_key}")
    return {"batch": batch, "loop": c_times.get(f"armgen_looptp/{name}/{math_key}"),
            "n": int(batch["evals_per_rep"]) if batch else None}


def throughput_table(res: Mapping[str, Any]) -> tuple[str, list[str], list[list[str]]]:
    """The batch throughput table of one results dict (rows for the functions it has)."""
    from .report import _target, ns, ratio

    def med(entry: Mapping[str, Any] | None) -> float | None:
        return None if entry is None else entry.get("median_ns")

    rows, n_tp = [], None
    for name in THROUGHPUT_FUNCTIONS:
        f = res["functions"].get(name)
        if f is None or not f.get("throughput"):
            continue
        tp = f["throughput"]
        n_tp = tp.get("n") or n_tp
        batch, loop = med(tp["batch"]), med(tp["loop"])
        cas, big = med(f["c"]["casadi"]), med(f["c"]["batch"])
        speed = f"{1e9 / batch / 1e6:.1f} M" if batch else "–"
        met = None if batch is None or cas is None else cas / batch >= THROUGHPUT_TARGET
        rows.append([name, ns(batch), speed, ns(loop), ratio(loop, batch), ns(big), ns(cas), ratio(cas, batch),
                     _target(met)])
    n_text = f"{n_tp:,}" if n_tp else "–"
    return (f"Batch throughput: the vectorised batch, N = {n_text} configurations, one core "
            "(ns per evaluation; evaluations per second)",
            ["function", "C batch", "evaluations/s", f"single calls over the same {n_text}", "speedup",
             f"C batch, N = {res['settings']['n_batch']:,}", "CasADi SX C single call", "CasADi/batch",
             f"target CasADi/batch ≥ {THROUGHPUT_TARGET:g}×"], rows)
