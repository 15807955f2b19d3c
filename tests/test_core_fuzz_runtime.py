"""Fuzz the runtime's argument checks (issue 12): the generated functions in both backends and ik.solve.

Every call either returns finite arrays of the documented shape or raises the project's clear error:
TypeError / ValueError naming the function and the argument (MemoryError for a batch too big to
convert, FloatingPointError naming an output for a finite input the math overflows on). Anything
else is an internal exception; a call that does not return within its watchdog is a hang. Both
must stay at 0. Seeded (derandomize) and bounded: about 10 s together on this 2-core machine.
"""

from __future__ import annotations

import faulthandler
import math
import time
from collections import Counter
from typing import Any

import numpy as np
import pytest
from armgen.runtime import ik
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from tests.helpers import BACKENDS

SETTINGS = {"derandomize": True, "deadline": None, "database": None,
            "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large]}
CALL_EXAMPLES = 500
IK_EXAMPLES = 400
WATCHDOG_S = 60  # a hung call (GIL held in C) cannot be interrupted: dump the stacks and exit instead

COUNTS: dict[str, Counter] = {"calls": Counter(), "ik": Counter()}

# ---------------------------------------------------------------------------
# Values of every kind, shape, dtype and layout

DTYPES = [np.float64, np.float32, np.float16, np.longdouble, np.int8, np.int64, np.uint8, np.uint64, np.bool_,
          np.complex128, "m8[s]", "M8[D]", "U3", "S3", ">f8", ">i4"]
SPECIAL = [0.0, -0.0, 1.0, np.pi, -np.pi, 1e-300, 5e-324, 1e12, -1e12, 1e17, 1e154, 1e300, -1e300, 1.7e308,
           np.nan, np.inf, -np.inf]


FLOATS = st.one_of(st.sampled_from(SPECIAL), st.floats(-4.0, 4.0))


@st.composite
def arrays(draw: st.DrawFn, n: int) -> Any:
    """A numpy array: usually (n,) or (N, n) floats, else any dtype and a shape of 0-3 dims; any layout."""
    dtype = draw(st.sampled_from(DTYPES))
    shape = draw(st.one_of(st.just((n,)), st.tuples(st.integers(0, 4), st.just(n)),
                           hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=8)))
    if np.dtype(dtype).kind == "f":  # float64 values, narrowed (overflowing to inf) as a user's cast would
        with np.errstate(over="ignore"):
            value = draw(hnp.arrays(np.float64, shape, elements=FLOATS)).astype(dtype)
    else:
        value = draw(hnp.arrays(dtype, shape))
    layout = draw(st.sampled_from(["plain", "read-only", "fortran", "strided", "swapped", "masked", "broadcast"]))
    if layout == "read-only":
        value.flags.writeable = False
    elif layout == "fortran":
        value = np.asfortranarray(value)
    elif layout == "strided" and value.ndim:
        wide = np.zeros((*value.shape[:-1], 2 * value.shape[-1]), value.dtype)
        wide[..., ::2] = value
        value = wide[..., ::2]
    elif layout == "swapped" and value.dtype.kind in "fiuc" and value.dtype.itemsize > 1:
        value = value.astype(value.dtype.newbyteorder())
    elif layout == "masked":
        value = np.ma.masked_array(value, mask=draw(st.booleans()))
    elif layout == "broadcast" and value.ndim == 1:
        value = np.broadcast_to(value, (draw(st.sampled_from([1, 3, 2**50])), value.shape[0]))
    return value


def lists(n: int) -> st.SearchStrategy:
    """Python sequences: flat, nested, ragged, mixed with strings and None."""
    item = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70), st.booleans(),
                     st.none(), st.text(max_size=2))
    row = st.one_of(st.lists(st.floats(-3, 3), min_size=n, max_size=n), st.lists(item, max_size=n + 1))
    return st.one_of(row, st.lists(row, max_size=3), st.tuples(st.floats(-3, 3), st.floats(-3, 3)))


def values(n: int) -> st.SearchStrategy:
    return st.one_of(arrays(n), arrays(n), lists(n), st.none(), st.floats(), st.text(max_size=3),
                     st.just({"q": 0.0}), st.just(object()))


def valid(n: int) -> st.SearchStrategy:
    return st.one_of(hnp.arrays(np.float64, st.sampled_from([(n,), (2, n), (0, n)]), elements=st.floats(-3, 3)),
                     st.lists(st.floats(-3, 3), min_size=n, max_size=n))


# ---------------------------------------------------------------------------
# The properties


def _classify(counts: Counter, call: Any, names: tuple[str, ...], prefix: str, limit_s: float) -> Any:
    """Run call() under the watchdog; count its outcome; raise AssertionError for an internal exception,
    an unnamed error or a hang."""
    counts["tried"] += 1
    faulthandler.dump_traceback_later(WATCHDOG_S, exit=True)
    start = time.perf_counter()
    try:
        result = call()
    except (TypeError, ValueError, MemoryError, FloatingPointError) as exc:
        message = str(exc)
        named = message.startswith(prefix) and any(name in message for name in names)
        if not named or (isinstance(exc, FloatingPointError) and "is not finite for finite inputs" not in message):
            counts["unnamed"] += 1
            raise AssertionError(f"unclear {type(exc).__name__}: {message}") from exc
        counts["clean errors"] += 1
        counts[type(exc).__name__] += 1
        return exc
    except Exception as exc:
        counts["internal"] += 1
        raise AssertionError(f"internal exception {type(exc).__name__}: {exc}") from exc
    finally:
        faulthandler.cancel_dump_traceback_later()
        if time.perf_counter() - start > limit_s:
            counts["hangs"] += 1
    counts["returned"] += 1
    return result


def _check_outputs(robot: Any, name: str, args: tuple, result: Any) -> None:
    info = robot.functions[name]
    first = np.asarray(args[0], dtype=np.float64)
    lead = () if first.ndim == 1 else (first.shape[0],)
    outs = result if isinstance(result, tuple) else (result,)
    assert len(outs) == len(info.outputs)
    for out, a in zip(outs, info.outputs, strict=True):
        assert isinstance(out, np.ndarray) and out.dtype == np.float64 and out.shape == lead + a.shape
        assert np.all(np.isfinite(out))


@pytest.fixture(scope="module")
def functions(welding7) -> list[str]:
    return sorted(welding7["c"].functions)


def test_fuzz_generated_functions_in_both_backends(welding7, functions) -> None:
    counts = COUNTS["calls"]

    @settings(max_examples=CALL_EXAMPLES, **SETTINGS)
    @given(data=st.data())
    def check(data: st.DataObject) -> None:
        name = data.draw(st.sampled_from(functions))
        info = welding7["c"].functions[name]
        size = math.prod(info.inputs[0].shape)
        bad = data.draw(st.integers(0, len(info.inputs) - 1))  # which input gets the fuzzed value
        args = [data.draw(values(size) if k == bad else valid(size)) for k in range(len(info.inputs))]
        if data.draw(st.integers(0, 20)) == 0:  # now and then a wrong argument count
            args = args[:-1] if data.draw(st.booleans()) else [*args, args[0]]
        names = tuple(a.name for a in info.inputs) + tuple(a.name for a in info.outputs) + ("argument",
                                                                                            "memory")
        outcomes = {}
        for backend in BACKENDS:
            outcomes[backend] = _classify(counts, lambda r=welding7[backend]: getattr(r, name)(*args), names,
                                          name, limit_s=10.0)
            if not isinstance(outcomes[backend], BaseException):
                _check_outputs(welding7[backend], name, tuple(args), outcomes[backend])
        c, casadi = outcomes["c"], outcomes["casadi"]
        if any(isinstance(a, np.ma.MaskedArray) for a in args):  # a mask is never silently ignored
            assert isinstance(c, TypeError) and isinstance(casadi, TypeError)
        if isinstance(c, (TypeError, ValueError, MemoryError)) or isinstance(casadi, (TypeError, ValueError,
                                                                                      MemoryError)):
            # the argument checks: one message from both backends (an overflow may differ by operation order)
            assert type(c) is type(casadi) and str(c) == str(casadi), (str(c), str(casadi))

    check()
    _report("calls", counts)


def _target(robot: Any, kind: str, q: np.ndarray) -> Any:
    pose = robot.tool_pose(q)
    if kind == "scaled":
        pose[:3, :3] *= 1.5
    elif kind == "last-row":
        pose[3] = (1.0, 2.0, 3.0, 4.0)
    elif kind == "reflection":
        pose[:3, 0] *= -1.0
    elif kind == "nan":
        pose[1, 3] = np.nan
    elif kind == "far":
        pose[:3, 3] = 1e200
    elif kind == "list":
        return pose.tolist()
    return pose


IK_ARGS = ("base_T_target", "q0", "task", "max_iterations", "restarts", "tolerance", "lambda_min", "time_limit",
           "q_rest", "null_gain", "seed", "limits", "robot")

ODD = st.sampled_from([None, "x", True, 2.5, -1, 2**70, float("nan"), float("inf"), [1], 1j, np.float64(3.0),
                       np.int64(2), np.timedelta64(1)])


@st.composite
def ik_calls(draw: st.DrawFn, robot: Any) -> dict[str, Any]:
    q = draw(hnp.arrays(np.float64, (7,), elements=st.floats(-3, 3)))
    kind = draw(st.sampled_from(["rigid", "rigid", "rigid", "batch", "scaled", "last-row", "reflection", "nan",
                                 "far", "list", "fuzz"]))
    if kind == "fuzz":
        target = draw(st.one_of(arrays(4), lists(4)))
    elif kind == "batch":
        target = robot.tool_pose(np.stack([q, -q, 0.5 * q]))
    else:
        target = _target(robot, kind, q)
    kwargs: dict[str, Any] = {}
    if draw(st.booleans()):
        kwargs["q0"] = draw(st.one_of(valid(7), values(7), st.sampled_from([np.full(7, 1e12), np.full(7, 1e300),
                                                                             np.full(7, -1.7e308)])))
    options = {
        "task": st.one_of(st.sampled_from(list(ik.TASKS)), ODD),
        "max_iterations": st.one_of(st.integers(1, 200), st.just(10**9), st.integers(-5, 0), ODD),
        "restarts": st.one_of(st.integers(0, 3), st.just(10**9), ODD),
        "tolerance": st.one_of(st.floats(0, 1e-3), st.just(1e300), ODD),
        "lambda_min": st.one_of(st.floats(0, 1e9), ODD),
        "time_limit": st.one_of(st.floats(1e-4, 0.01), ODD),
        "q_rest": st.one_of(st.none(), valid(7), values(7)),
        "null_gain": st.one_of(st.floats(0, 2), ODD),
        "seed": st.one_of(st.integers(0, 2**64 - 1), st.integers(-2**70, 2**70), ODD),
        "limits": st.one_of(st.booleans(), ODD),
    }
    for key, strategy in options.items():
        if draw(st.integers(0, 3)) == 0:
            kwargs[key] = draw(strategy)
    kwargs.setdefault("time_limit", 0.01)  # with the default restarts x iterations a hopeless solve stops here
    return {"target": target, "kind": kind, **kwargs}


def _check_ik(call: dict[str, Any], result: ik.IKResult) -> None:
    target = np.asarray(call["target"], dtype=np.float64)
    lead = (target.shape[0],) if target.ndim == 3 else ()
    assert isinstance(result.q, np.ndarray) and result.q.shape == (*lead, 7) and np.all(np.isfinite(result.q))
    residual = np.asarray(result.residual)
    assert residual.shape == lead and not np.any(np.isnan(residual)) and np.all(residual >= 0)
    success = np.asarray(result.success)
    assert success.shape == lead and success.dtype == np.bool_
    assert np.all(residual[success] <= call.get("tolerance", 1e-10))
    assert np.all(np.asarray(result.iterations) >= 0) and np.asarray(result.restart).shape == lead


def test_fuzz_numeric_ik(welding7) -> None:
    counts = COUNTS["ik"]
    robot = welding7["c"]

    @settings(max_examples=IK_EXAMPLES, **SETTINGS)
    @given(call=ik_calls(robot))
    def check(call: dict[str, Any]) -> None:
        kwargs = {k: v for k, v in call.items() if k not in ("target", "kind")}
        limit = call["time_limit"] if isinstance(call["time_limit"], float) and call["time_limit"] > 0 else 0.05
        count = 3 if call["kind"] == "batch" else 1
        outcome = _classify(counts, lambda: ik.solve(robot, call["target"], **kwargs), IK_ARGS, "ik.solve: ",
                            limit_s=max(1.0, 20 * count * limit))  # the time limit is per target
        if call["kind"] in ("scaled", "last-row", "reflection", "nan"):  # never "solved"
            assert isinstance(outcome, (TypeError, ValueError)), outcome  # (another bad option may come first)
        if not isinstance(outcome, BaseException):
            _check_ik(call, outcome)

    check()
    _report("ik", counts)


def _report(what: str, counts: Counter) -> None:
    print(f"\nfuzz {what}: {dict(counts)}")
    assert counts["internal"] == 0 and counts["hangs"] == 0 and counts["unnamed"] == 0
    assert counts["returned"] > 0 and counts["clean errors"] > 0  # both kinds of outcome were tried
