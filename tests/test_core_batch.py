"""Batch calls (the vectorised ``<robot>_<f>_batch`` kernels) against single calls.

The batch kernel evaluates ARMGEN_LANES configurations at once from the same
lowered code as the single call (templates/c/robot.c.jinja). Under -ffast-math
the compiler contracts and reassociates vector code differently from scalar
code, so the two agree to rounding (a few ulp), not bit for bit; forward
dynamics, a solve with M(q), to rounding times cond(M(q)). What must hold
exactly: a configuration's result does not depend on where it sits in the
batch or how long the batch is, and lanes whose angles are too large for the
inline trig (|q| >= 2^19) are recomputed by the single call.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from armgen.runtime import load

from tests.helpers import GENERATED

ROBOTS = ("welding7", "puma560", "scara4")
COUNT = 61  # not a multiple of any lane count: the padded last step is exercised
TOL = 1e-14  # relative: max |batch - single| / max(1, max |single|), per configuration
HUGE = 3.0e6  # rad: beyond the inline trig's range (2^19), the single call uses libm


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load(request.param, backend="c")


def _inputs(robot, entry, rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """Random arguments for one function: q within ±π (prismatic ±0.5 m), the others in ±2."""
    n = robot.dof
    spans = np.array([math.pi if j.type == "revolute" else 0.5 for j in robot.joints])
    args = []
    for arg in entry["inputs"]:
        size = math.prod(arg["shape"])
        if arg["name"] == "q":
            assert size == n
            args.append(rng.uniform(-1.0, 1.0, (count, n)) * spans)
        else:
            args.append(rng.uniform(-2.0, 2.0, (count, size)).reshape(count, *arg["shape"]))
    return args


def _call(func, args) -> tuple[np.ndarray, ...]:
    """The outputs of one call as a tuple (functions with several outputs return one)."""
    out = func(*args)
    return out if isinstance(out, tuple) else (out,)


def _single(func, args: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    calls = [_call(func, [a[k] for a in args]) for k in range(len(args[0]))]
    return tuple(np.stack(parts) for parts in zip(*calls, strict=True))


def _batch(func, args) -> tuple[np.ndarray, ...]:
    return _call(func, list(args))


def _relative(batch: tuple[np.ndarray, ...], single: tuple[np.ndarray, ...]) -> np.ndarray:
    """Per configuration, worst over the outputs: max |batch - single| / max(1, max |single|)."""
    worst = np.zeros(len(single[0]))
    for bo, so in zip(batch, single, strict=True):
        assert bo.shape == so.shape and bo.dtype == np.float64
        b, s = bo.reshape(len(bo), -1), so.reshape(len(so), -1)
        worst = np.maximum(worst, np.max(np.abs(b - s), axis=1) / np.maximum(1.0, np.max(np.abs(s), axis=1)))
    return worst


def _equal(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def _functions(robot):
    return list(robot.manifest["functions"])


def test_every_function_agrees_with_single_calls(robot):
    rng = np.random.default_rng(20261214)
    worst = {}
    for entry in _functions(robot):
        func = getattr(robot, entry["name"])
        args = _inputs(robot, entry, rng, COUNT)
        rel = _relative(_batch(func, args), _single(func, args))
        if entry["name"] == "forward_dynamics":
            m = robot.mass_matrix(args[0])
            rel = rel / np.array([np.linalg.cond(mk) for mk in m])
        worst[entry["name"]] = float(np.max(rel))
    bad = {k: v for k, v in worst.items() if not v <= TOL}
    assert not bad, f"{robot.manifest['robot']}: batch vs single beyond {TOL:g}: {bad}"


@pytest.mark.parametrize("name", ["tool_pose", "jacobian", "mass_matrix", "inverse_dynamics", "forward_dynamics"])
def test_result_does_not_depend_on_position_or_length(robot, name):
    """The same configuration gives the same bits wherever it sits (full or padded step, any batch length)."""
    entry = next(f for f in _functions(robot) if f["name"] == name)
    func = getattr(robot, name)
    args = _inputs(robot, entry, np.random.default_rng(7), COUNT)
    batch = func(*args)
    perm = np.random.default_rng(8).permutation(COUNT)
    assert np.array_equal(func(*(a[perm] for a in args)), batch[perm])
    for length in (1, 2, 3, 5, 8, 9, 17):
        assert np.array_equal(func(*(a[:length] for a in args)), batch[:length]), length
        assert np.array_equal(func(*(a[-length:] for a in args)), batch[-length:]), length


def test_huge_angles_fall_back_to_the_single_call(robot):
    """A lane with a trig argument beyond the inline trig's range is recomputed by the single call."""
    rng = np.random.default_rng(11)
    for name in ("tool_pose", "jacobian", "mass_matrix", "inverse_dynamics"):
        entry = next(f for f in _functions(robot) if f["name"] == name)
        func = getattr(robot, name)
        args = _inputs(robot, entry, rng, 24)
        revolute = [i for i, j in enumerate(robot.joints) if j.type == "revolute"]
        rows = [2, 9, 10, 23]
        for r in rows:
            args[0][r, revolute[r % len(revolute)]] = HUGE * (1 + r)
        batch, (single,) = func(*args), _single(func, args)
        if name == "tool_pose":  # uses every joint angle: those lanes are the single call's result
            assert np.array_equal(batch[rows], single[rows]), name
        assert np.max(_relative((batch,), (single,))) <= TOL, name


def test_lane_trig_over_its_whole_range(robot):
    """The vector sin/cos (quadrant from the bits of k + 1.5 * 2^52), which the batch and, where the
    CPU has SIMD, the single calls both use, against the CasADi backend's libm sin/cos over the
    inline range: every quadrant, negative k, large k, and angles at and next to multiples of
    pi/4 (where the reduction switches quadrant)."""
    rng = np.random.default_rng(12)
    n = robot.dof
    reference = load(robot.manifest["robot"], backend="casadi")
    revolute = np.array([j.type == "revolute" for j in robot.joints])
    edges = np.array([m * math.pi / 4 for m in range(-16, 17)])
    near = np.concatenate([edges, np.nextafter(edges, np.inf), np.nextafter(edges, -np.inf)])
    angles = np.concatenate([rng.uniform(-1.0e5, 1.0e5, 300), rng.uniform(-500.0, 500.0, 300),
                             -rng.uniform(5.0e5, 524287.0, 40), near])
    q = np.zeros((len(angles), n))
    for k in range(len(angles)):
        q[k] = np.where(revolute, rng.permutation(np.resize(angles, n + k)[k:k + n]), rng.uniform(-0.5, 0.5, n))
    for name in ("tool_pose", "jacobian"):
        func = getattr(robot, name)
        libm = _single(getattr(reference, name), [q])
        batch, single = (func(q),), _single(func, [q])
        assert np.max(_relative(batch, single)) <= TOL, name
        assert np.max(_relative(single, libm)) <= TOL, f"{name}: single call vs libm"
        assert np.max(_relative(batch, libm)) <= TOL, f"{name}: batch vs libm"


def _compile_math_units(tmp_path: Path, flags: list[str]) -> None:
    """Every function unit (<robot>_<function>.c, the manifest's math units) of every shipped robot, compiled
    with ``flags`` warning-free, as many at once as there are CPUs."""
    jobs = []
    for name in ROBOTS:
        folder = GENERATED / name
        for unit in json.loads((folder / "manifest.json").read_text())["units"]:
            if unit["flags"] == "math":
                jobs.append((["cc", *flags, "-c", unit["source"], "-o", str(tmp_path / f"{unit['source']}.o")], folder))
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        procs = list(pool.map(lambda job: subprocess.run(job[0], cwd=job[1], capture_output=True, text=True,
                                                          check=False), jobs))
    failures = [f"{' '.join(cmd)}:\n{proc.stdout}{proc.stderr}" for (cmd, _), proc in zip(jobs, procs, strict=True)
                if proc.returncode != 0 or proc.stderr]
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("lanes", [2, 4, 8])
def test_lane_kernels_compile_without_warnings(tmp_path, lanes):
    """The vector kernels are only compiled where the CPU has the SIMD (ARMGEN_LANES > 1); force them here."""
    _compile_math_units(tmp_path, ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1",
                                   f"-DARMGEN_LANES={lanes}"])


@pytest.mark.parametrize("march", ["-mavx2 -mfma", "-mavx512f -mavx512dq -mfma"])
def test_lane_kernels_compile_without_warnings_with_simd_flags(tmp_path, march):
    """With the SIMD enabled by the flags (as -march=native does where the CPU has it): the AVX2
    lanes and the AVX-512 lanes with their register transposes, at the build's optimisation."""
    _compile_math_units(tmp_path, ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O3", "-ffast-math",
                                   *march.split()])


def test_generated_batch_uses_the_lane_kernels():
    """Every shipped function of the issue's list has a lane kernel (none fell back to the plain loop)."""
    for name in ROBOTS:
        source = "".join(p.read_text() for p in sorted((GENERATED / name).glob(f"{name}_*.c")))
        for func in ("tool_pose", "jacobian", "mass_matrix", "inverse_dynamics", "forward_dynamics"):
            assert f"static void {name}_{func}_lanes(" in source, (name, func)
            assert f"{name}_{func}_lanes(q + k * " in source, (name, func)


def test_parametric_batch_agrees(tmp_path):
    """The parametric build: p per configuration, batch against single calls."""
    folder = GENERATED / "welding7_parametric"
    if not folder.exists():
        pytest.skip("no parametric build")
    robot = load(Path(folder), backend="c")
    rng = np.random.default_rng(3)
    p0 = robot.nominal_parameters
    for entry in robot.manifest["functions"]:
        if entry["name"] not in ("tool_pose", "jacobian", "mass_matrix", "inverse_dynamics"):
            continue
        func = getattr(robot, entry["name"])
        args = _inputs(robot, entry, rng, 19)
        args[-1] = np.tile(p0, (19, 1)) * rng.uniform(0.9, 1.1, (19, len(p0)))
        assert np.max(_relative(_batch(func, args), _single(func, args))) <= TOL, entry["name"]
