"""Timings from Python: armgen's ``robot.<name>``, Pinocchio's binding, a CasADi Function's buffer.

Each variant is a callable taking one argument tuple. A sample runs it over
``CYCLE`` precomputed argument tuples (different configurations, so nothing is
cached) and divides by their number; the rounds interleave the variants, and
the median over rounds is reported. The Python loop's own cost (``for a in
args: f(*a)``, about 20-40 ns) is in every number alike; the ``id(q)`` row
measures it.
"""

from __future__ import annotations

import gc
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

CYCLE = 256


@dataclass
class PyVariant:
    """One thing timed from Python; ``evals`` evaluations per call of ``fn``."""

    name: str
    fn: Callable[..., Any]
    args: list[tuple[Any, ...]]
    evals: int = 1
    ns: list[float] = field(default_factory=list)

    def sample(self, reps: int = 1) -> float:
        """One sample of ``reps`` passes over the arguments: ns per evaluation."""
        fn, args = self.fn, self.args
        t0 = time.perf_counter_ns()
        for _ in range(reps):
            for a in args:
                fn(*a)
        t1 = time.perf_counter_ns()
        return (t1 - t0) / (reps * len(args) * self.evals)


def wall_time(fn: Callable[[], Any]) -> float:
    """Seconds of one call of ``fn``, the garbage collector off (collected before), for whole-run timings."""
    gc.collect()
    gc.disable()
    try:
        start = time.perf_counter()
        fn()
        return time.perf_counter() - start
    finally:
        gc.enable()


def casadi_buffer_call(function: ca.Function, out_size: int) -> Callable[..., Any]:
    """A call of ``function`` through ``Function.buffer()``: set the inputs' memory, evaluate.

    The output goes to one preallocated array (``out_size`` doubles); each call
    points the inputs at new numpy arrays, as a user's loop would.
    """
    buf, evaluate = function.buffer()
    out = np.zeros(out_size)
    buf.set_res(0, memoryview(out))
    set_arg = buf.set_arg

    def call(*args: np.ndarray) -> None:
        for i, a in enumerate(args):
            set_arg(i, memoryview(a))
        evaluate()

    call.out = out  # type: ignore[attr-defined]
    return call


def measure(variants: Sequence[PyVariant], rounds: int, min_sample_s: float = 2e-3) -> None:
    """Fill ``v.ns`` for every variant: ``rounds`` interleaved samples, each repeated to last ``min_sample_s``."""
    reps = {}
    for v in variants:
        v.sample()  # warm up
        t = v.sample() * len(v.args) * v.evals * 1e-9
        reps[v.name] = max(1, int(min_sample_s / max(t, 1e-9)))
    enabled = gc.isenabled()
    gc.disable()
    try:
        for r in range(rounds):
            order = list(variants[r % len(variants):]) + list(variants[:r % len(variants)])
            for v in order:
                v.ns.append(v.sample(reps[v.name]))
    finally:
        if enabled:
            gc.enable()


def summary(v: PyVariant) -> dict[str, float]:
    """Median and quartiles [ns per evaluation] of a measured variant."""
    q = statistics.quantiles(v.ns, n=4) if len(v.ns) > 1 else [v.ns[0]] * 3
    return {"median_ns": statistics.median(v.ns), "q1_ns": q[0], "q3_ns": q[2], "min_ns": min(v.ns),
            "samples": len(v.ns)}


def rows_of(inputs: dict[str, np.ndarray], roles: Sequence[str], count: int) -> list[tuple[np.ndarray, ...]]:
    """``count`` argument tuples of separate (n,) arrays, one per configuration."""
    return [tuple(np.array(inputs[r][k]) for r in roles) for k in range(count)]
