"""The runtime: no SymPy, input checking with one set of messages in both backends, conversions, the compile
cache (no compiler, compiler failure, concurrent builders, damaged entries) and refusal of edited sources."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import textwrap
import time
from pathlib import Path

import armgen.runtime as rt
import numpy as np
import pytest
from armgen.derive import pipeline as derive_pipeline
from armgen.runtime import CompileError
from armgen.runtime.core import build
from armgen.runtime.core import manifest as manifest_mod

from tests.helpers import BACKENDS, GENERATED, KIN_FUNCTIONS, PYTHON, REPO, random_q

WHAT = "q1..q7 of welding7 [rad]"


def run_python(code: str, env: dict[str, str] | None = None, timeout: float = 120) -> dict:
    """Run ``code`` in a fresh interpreter; it prints one JSON object on its last line."""
    proc = subprocess.run([PYTHON, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, **(env or {})), check=False)
    assert proc.returncode == 0, f"subprocess failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------------
# Imports


def test_runtime_never_imports_sympy_jinja2_or_derive():
    result = run_python("""
        import json, sys
        import numpy as np
        import armgen.runtime
        for backend in (None, "c", "casadi"):
            robot = armgen.runtime.load("welding7", backend=backend)
            robot.tool_pose(np.zeros(7)); robot.jacobian(np.zeros((3, 7))); robot.link_poses([0.0] * 7)
        heavy = sorted(m for m in sys.modules
                       if m.split(".")[0] in ("sympy", "symengine", "jinja2") or m.startswith("armgen.derive"))
        print(json.dumps({"heavy": heavy, "backend": armgen.runtime.load("welding7").backend}))
    """)
    assert result == {"heavy": [], "backend": "c"}


# ---------------------------------------------------------------------------
# Input checking: the same exception type and message from both backends

def case(name, value, error, message, marks=()):
    return pytest.param(value, error, message, id=name, marks=marks)


BAD_INPUTS = [
    case("short", np.zeros(6), ValueError, f"tool_pose: q has shape (6,), expected (7,) or (N, 7) - {WHAT}"),
    case("empty", np.zeros(0), ValueError, "tool_pose: q has shape (0,), expected (7,) or (N, 7)"),
    case("batch-wrong-width", np.zeros((3, 6)), ValueError, "tool_pose: q has shape (3, 6), expected (7,) or (N, 7)"),
    case("3d", np.zeros((2, 3, 7)), ValueError, "tool_pose: q has shape (2, 3, 7), expected (7,) or (N, 7)"),
    case("complex", np.zeros(7, complex), TypeError,
         f"tool_pose: q has dtype complex128, expected real numbers (float64) - {WHAT}"),
    case("strings", np.array(["0"] * 7), TypeError, "tool_pose: q has dtype <U1, expected real numbers (float64)"),
    case("string-list", ["a"] * 7, TypeError, "tool_pose: q has dtype <U1, expected real numbers (float64)"),
    case("object", np.array([0.0] * 7, dtype=object), TypeError,
         "tool_pose: q has dtype object, expected real numbers"),
    case("none", None, TypeError, "tool_pose: q has dtype object, expected real numbers"),
    case("bool", np.ones(7, bool), TypeError, "tool_pose: q has dtype bool, expected real numbers"),
    case("huge-int", [2**70] * 7, TypeError, "tool_pose: q has dtype object, expected real numbers"),
    case("nan", np.r_[0.0, 0.0, 0.0, np.nan, 0.0, 0.0, 0.0], ValueError,
         f"tool_pose: q[3] is nan, expected finite values - {WHAT}"),
    case("inf", np.r_[np.inf, np.zeros(6)], ValueError, "tool_pose: q[0] is inf, expected finite values"),
    case("batch-minus-inf", np.where(np.arange(21).reshape(3, 7) == 16, -np.inf, 0.0), ValueError,
         f"tool_pose: q[2, 2] is -inf, expected finite values - {WHAT}"),
    case("batch-nan-first-row", np.where(np.arange(14).reshape(2, 7) == 6, np.nan, 1.0), ValueError,
         "tool_pose: q[0, 6] is nan, expected finite values"),
    case("zero-dim", np.float64(0.5), ValueError, "tool_pose: q has shape (), expected (7,) or (N, 7)"),
    # issue 12: numpy's message naming no function, timedelta64 accepted by CasADi, masks ignored
    case("ragged", [[0.0] * 7, [0.0] * 6], ValueError,
         "tool_pose: q cannot be read as an array of numbers (setting an array element with a sequence."),
    case("ragged-depth", [0.0, [0.0], 0.0, 0.0, 0.0, 0.0, 0.0], ValueError,
         "tool_pose: q cannot be read as an array of numbers ("),
    case("timedelta", np.zeros(7, "m8[s]"), TypeError,
         f"tool_pose: q has dtype timedelta64[s], expected real numbers (float64) - {WHAT}"),
    case("datetime", np.zeros(7, "M8[D]"), TypeError, "tool_pose: q has dtype datetime64[D], expected real numbers"),
    case("masked", np.ma.masked_array(np.zeros(7), mask=[0, 0, 1, 0, 0, 0, 0]), TypeError,
         "tool_pose: q is a masked array, expected plain values: its mask would be ignored (pass q.filled(value) "
         f"or leave the masked entries out) - {WHAT}"),
    case("masked-nothing-masked", np.ma.masked_array(np.zeros((2, 7))), TypeError, "tool_pose: q is a masked array"),
    case("float16-3d", np.zeros((1, 1, 7), np.float16), ValueError, "tool_pose: q has shape (1, 1, 7), expected"),
    case("bytes", b"0123456", TypeError, "tool_pose: q has dtype |S7, expected real numbers"),
    case("dict", {"q": 0.0}, TypeError, "tool_pose: q has dtype object, expected real numbers"),
    case("huge-broadcast-batch", np.broadcast_to(np.zeros(7), (2**50, 7)), MemoryError,
         "tool_pose: not enough memory to convert q (shape (1125899906842624, 7)) to float64 - split the batch"),
    case("too-big-broadcast-batch", np.broadcast_to(np.zeros(7, np.int8), (2**59, 7)), MemoryError,
         "tool_pose: not enough memory to convert q (shape (576460752303423488, 7)) to float64 - split the batch"),
]


def _self_containing_list() -> list:
    nested: list = [0.0]
    nested.append(nested)
    return nested


@pytest.mark.parametrize(("value", "error", "message"), BAD_INPUTS)
def test_bad_input_gives_the_same_clear_error_in_both_backends(welding7, value, error, message):
    messages = {}
    for backend in BACKENDS:
        with pytest.raises(error) as info:
            welding7[backend].tool_pose(value)
        messages[backend] = str(info.value)
        assert message in messages[backend], backend
    assert messages["c"] == messages["casadi"]


def test_a_self_containing_list_is_a_clear_error_in_both_backends(welding7):
    messages = set()
    for backend in BACKENDS:
        with pytest.raises(ValueError, match=r"^tool_pose: q cannot be read as an array of numbers \(") as info:
            welding7[backend].tool_pose(_self_containing_list())
        messages.add(str(info.value))
    assert len(messages) == 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_every_input_of_a_multi_input_function_is_checked_by_name(welding7, backend):
    robot = welding7[backend]
    q = np.zeros(7)
    with pytest.raises(TypeError, match=r"^inverse_dynamics: qd is a masked array"):
        robot.inverse_dynamics(q, np.ma.masked_array(q, mask=True), q)
    with pytest.raises(TypeError, match=r"^inverse_dynamics: qdd has dtype timedelta64, expected real numbers"):
        robot.inverse_dynamics(q, q, q.astype("m8"))
    with pytest.raises(ValueError, match=r"^inverse_dynamics: qd cannot be read as an array of numbers"):
        robot.inverse_dynamics(q, [q.tolist(), [0.0]], q)


@pytest.mark.parametrize("function", KIN_FUNCTIONS)
def test_every_function_checks_its_input(welding7, function):
    for backend in BACKENDS:
        func = getattr(welding7[backend], function)
        with pytest.raises(ValueError, match=rf"^{function}: q\[1, 4\] is nan, expected finite values - "):
            func(np.where(np.arange(14).reshape(2, 7) == 11, np.nan, 0.0))
        with pytest.raises(ValueError, match=rf"^{function}: q has shape \(8,\)"):
            func(np.zeros(8))


@pytest.mark.parametrize("backend", BACKENDS)
def test_wrong_argument_counts(welding7, backend):
    robot = welding7[backend]
    with pytest.raises(TypeError, match=r"^tool_pose\(\) takes 1 argument\(s\) \(q\), got 0$"):
        robot.tool_pose()
    with pytest.raises(TypeError, match=r"^jacobian\(\) takes 1 argument\(s\) \(q\), got 2$"):
        robot.jacobian(np.zeros(7), np.zeros(7))
    with pytest.raises(TypeError):
        robot.link_poses(q=np.zeros(7))


def test_keyword_arguments_give_the_same_message(welding7):
    messages = []
    for backend in BACKENDS:
        with pytest.raises(TypeError) as info:
            welding7[backend].tool_pose(q=np.zeros(7))
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def _two_input_function(robot):
    names = [name for name, f in robot.functions.items() if len(f.inputs) >= 2]
    if not names:
        pytest.skip("no generated function with two inputs")
    return names[0]


def test_mismatched_batch_sizes_give_the_same_message(welding7):
    name = _two_input_function(welding7["c"])
    messages = []
    for backend in BACKENDS:
        with pytest.raises(ValueError) as info:
            getattr(welding7[backend], name)(np.zeros((3, 7)), np.zeros((2, 7)))
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def test_mismatched_batch_sizes_are_refused(welding7):
    name = _two_input_function(welding7["c"])
    for backend in BACKENDS:
        func = getattr(welding7[backend], name)
        for first, second in ((np.zeros((3, 7)), np.zeros((2, 7))), (np.zeros((3, 7)), np.zeros(7)),
                              (np.zeros(7), np.zeros((1, 7)))):
            with pytest.raises(ValueError, match=rf"^{name}: \w+ has \d configuration\(s\).*but the first argument"):
                func(first, second)


def test_long_double_input_is_treated_alike(welding7):
    q = np.linspace(-1, 1, 7).astype(np.longdouble)
    results = {}
    for backend in BACKENDS:
        try:
            results[backend] = ("ok", welding7[backend].tool_pose(q).tolist())
        except TypeError as exc:
            results[backend] = ("error", str(exc))
    assert results["c"][0] == results["casadi"][0], results


# ---------------------------------------------------------------------------
# Conversions


@pytest.mark.parametrize("backend", BACKENDS)
def test_lists_ints_and_other_dtypes_are_converted(welding7, backend):
    robot = welding7[backend]
    q = np.array([1, -2, 0, 3, 1, -1, 2])
    expected = robot.tool_pose(q.astype(np.float64))
    for value in (q.tolist(), q, q.astype(np.int8), q.astype(np.uint8) % 3, tuple(q.tolist())):
        as_float = np.asarray(value, dtype=np.float64)
        assert np.array_equal(robot.tool_pose(value), robot.tool_pose(as_float))
    assert np.array_equal(robot.tool_pose(q.tolist()), expected)
    batch = [[0] * 7, q.tolist()]
    assert np.array_equal(robot.jacobian(batch), robot.jacobian(np.array(batch, dtype=float)))


@pytest.mark.parametrize("backend", BACKENDS)
def test_non_contiguous_float32_and_byte_swapped_inputs(welding7, backend):
    robot = welding7[backend]
    rng = np.random.default_rng(71)
    qs = random_q(rng, robot, count=6)
    expected = robot.jacobian(qs)
    wide = np.zeros((6, 14))
    wide[:, ::2] = qs
    assert not wide[:, ::2].flags.c_contiguous
    assert np.array_equal(robot.jacobian(wide[:, ::2]), expected)
    fortran = np.asfortranarray(qs)
    assert np.array_equal(robot.jacobian(fortran), expected)
    assert np.array_equal(robot.jacobian(qs[::-1])[::-1], expected)
    assert np.array_equal(robot.jacobian(qs.astype(">f8")), expected)
    assert np.array_equal(robot.tool_pose(wide[2, ::2]), robot.tool_pose(qs[2]))
    q32 = qs.astype(np.float32)
    assert np.array_equal(robot.link_poses(q32), robot.link_poses(q32.astype(np.float64)))
    assert np.array_equal(robot.tool_pose(q32[0]), robot.tool_pose(np.float64(q32[0])))


@pytest.mark.parametrize("backend", BACKENDS)
def test_read_only_strided_and_swapped_inputs_work(welding7, backend):
    """Every layout numpy can hand over gives the values of the plain C-contiguous float64 array."""
    robot = welding7[backend]
    qs = random_q(np.random.default_rng(73), robot, count=5)
    expected = robot.jacobian(qs)
    read_only = qs.copy()
    read_only.flags.writeable = False
    swapped_fortran = np.asfortranarray(qs.astype(">f8"))
    column_strided = np.zeros((7, 10))
    column_strided[:, ::2] = qs.T
    views = {"read-only": read_only, "big-endian Fortran": swapped_fortran, "transposed view": column_strided[:, ::2].T,
             "broadcast": np.broadcast_to(qs[0], (5, 7)),
             "int64 big-endian": np.array([[1, 0, -1, 2, 0, 1, 3]] * 5, ">i8")}
    for name, value in views.items():
        plain = np.array(value, dtype=np.float64, order="C")
        assert np.array_equal(robot.jacobian(value), robot.jacobian(plain)), name
    assert np.array_equal(robot.jacobian(read_only), expected)


@pytest.mark.parametrize("backend", BACKENDS)
def test_inputs_are_not_modified_and_outputs_are_fresh(welding7, backend):
    robot = welding7[backend]
    q = random_q(np.random.default_rng(72), robot)
    keep = q.copy()
    first = robot.tool_pose(q)
    first[:] = 0.0
    second = robot.tool_pose(q)
    assert np.array_equal(q, keep)
    assert not np.array_equal(second, first)
    assert not np.shares_memory(robot.tool_pose(q), robot.tool_pose(q))


@pytest.mark.parametrize("backend", BACKENDS)
def test_empty_batches(welding7, scara4, backend):
    for robot in (welding7[backend], scara4[backend]):
        n = robot.dof
        shapes = {"tool_pose": (0, 4, 4), "jacobian": (0, 6, n), "link_poses": (0, n, 4, 4)}
        for name, shape in shapes.items():
            out = getattr(robot, name)(np.zeros((0, n)))
            assert out.shape == shape and out.dtype == np.float64


def test_load_errors():
    with pytest.raises(FileNotFoundError, match=r"no_such_robot: no generated robot of that name.*shipped: "):
        rt.load("no_such_robot")
    with pytest.raises(ValueError, match=r"backend must be one of 'c', 'casadi' or None, got 'fortran'"):
        rt.load("welding7", backend="fortran")


def test_robot_metadata(welding7, scara4_model, scara4):
    for robot in (*welding7.values(), *scara4.values()):
        assert set(KIN_FUNCTIONS) <= set(robot.functions)
    assert welding7["c"].dof == 7 and welding7["c"].joint_names == [f"q{i}" for i in range(1, 8)]
    robot = scara4["casadi"]
    assert robot.joint_names == [j.name for j in scara4_model.joints]
    assert np.array_equal(robot.lower, [j.limits.position[0] for j in scara4_model.joints])
    assert np.array_equal(robot.upper, [j.limits.position[1] for j in scara4_model.joints])


# ---------------------------------------------------------------------------
# Compiler and cache


def test_no_compiler_falls_back_to_casadi_with_one_warning(tmp_path):
    result = run_python("""
        import json, warnings
        import numpy as np
        import armgen.runtime as rt
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            first = rt.load("welding7")
            second = rt.load("scara4")
        pose = first.tool_pose(np.zeros(7))[:3, 3].tolist()
        try:
            rt.load("welding7", backend="c")
            error = None
        except rt.CompileError as exc:
            error = str(exc)
        print(json.dumps({"backends": [first.backend, second.backend], "pose": pose, "error": error,
                          "warnings": [(w.category.__name__, str(w.message)) for w in caught]}))
    """, env={"CC": "/nonexistent/cc", "ARMGEN_CACHE_DIR": str(tmp_path / "cache")})
    assert result["backends"] == ["casadi", "casadi"]
    assert result["pose"] == pytest.approx([1.4, 0.0, 0.8], abs=1e-15)
    assert len(result["warnings"]) == 1
    category, message = result["warnings"][0]
    assert category == "RuntimeWarning" and "no C compiler" in message and "CasADi" in message
    assert result["error"] is not None and "no C compiler found" in result["error"]
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())


def test_compiler_failure_raises_compile_error_with_its_output(tmp_path, monkeypatch):
    fake = tmp_path / "fake-cc"
    fake.write_text("#!/bin/sh\necho 'fake-cc: deliberate failure on' \"$@\"\necho 'fake-cc: to stderr' >&2\n"
                    "exit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(tmp_path / "cache"))
    with pytest.raises(CompileError) as info:
        rt.load("welding7", backend="c")
    message = str(info.value)
    assert "fake-cc: deliberate failure on" in message and re.search(r"welding7_\w+\.c", message)
    assert "fake-cc: to stderr" in message
    assert "exit 1" in message
    entries = [p for p in (tmp_path / "cache").iterdir() if not p.name.endswith(".lock")]
    assert entries == [], f"a failed build left {entries}"


CONCURRENT = """
    import json, os, sys, time
    import numpy as np
    go = sys.argv[1]
    while not os.path.exists(go):
        time.sleep(0.005)
    import armgen.runtime as rt
    robot = rt.load("scara4", backend="c")
    print(json.dumps({"pose": robot.tool_pose(np.zeros(4)).tolist(), "path": str(robot.path)}))
"""


def test_concurrent_cold_cache_builds_one_entry(tmp_path, scara4):
    cache = tmp_path / "cache"
    go = tmp_path / "go"
    env = dict(os.environ, ARMGEN_CACHE_DIR=str(cache))
    procs = [subprocess.Popen([PYTHON, "-c", textwrap.dedent(CONCURRENT), str(go)], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(3)]
    time.sleep(0.3)
    go.touch()
    outputs = [p.communicate(timeout=120) for p in procs]
    for proc, (_, err) in zip(procs, outputs, strict=True):
        assert proc.returncode == 0, err
    expected = scara4["casadi"].tool_pose(np.zeros(4))
    for out, _ in outputs:
        assert np.allclose(json.loads(out.strip().splitlines()[-1])["pose"], expected, rtol=0, atol=1e-12)
    names = sorted(p.name for p in cache.iterdir())
    entries = [n for n in names if not n.startswith(".") and n != "objects"]
    assert len(entries) == 1 and entries[0].startswith("scara4-"), names
    leftovers = [n for n in names if n.startswith(".") and not n.endswith(".lock")]
    assert leftovers == [], f"temporary build folders left behind: {leftovers}"


LOAD_AND_CHECK = """
    import json
    import numpy as np
    import armgen.runtime as rt
    robot = rt.load("scara4", backend="c")
    print(json.dumps({"pose": robot.tool_pose(np.array([0.3, -0.2, 0.1, 0.5])).tolist()}))
"""


@pytest.mark.parametrize("damage", ["truncate", "garbage", "remove-stamp"])
def test_damaged_cache_entry_is_detected_and_rebuilt(tmp_path, scara4, damage):
    cache = tmp_path / "cache"
    env = {"ARMGEN_CACHE_DIR": str(cache)}
    expected = scara4["casadi"].tool_pose(np.array([0.3, -0.2, 0.1, 0.5]))
    first = run_python(LOAD_AND_CHECK, env=env)
    (entry,) = [p for p in cache.iterdir() if p.is_dir() and not p.name.startswith(".") and p.name != "objects"]
    (library,) = [p for p in entry.iterdir() if p.suffix == ".so"]
    size = library.stat().st_size
    if damage == "truncate":
        with open(library, "r+b") as handle:
            handle.truncate(size // 3)
    elif damage == "garbage":
        library.write_bytes(b"\0" * size)
    else:
        (entry / "armgen-build.json").unlink()
    second = run_python(LOAD_AND_CHECK, env=env)
    for result in (first, second):
        assert np.allclose(result["pose"], expected, rtol=0, atol=1e-12)
    (rebuilt,) = [p for p in entry.iterdir() if p.suffix == ".so"]
    assert rebuilt.stat().st_size == size
    stamp = json.loads((entry / "armgen-build.json").read_text())
    assert stamp["sha256"] == hashlib.sha256(rebuilt.read_bytes()).hexdigest()


def _build(folder: Path) -> dict:
    """Build ``folder``'s extension (the cache from $ARMGEN_CACHE_DIR); its entry's stamp."""
    data, manifest = manifest_mod.read(folder)
    library = build.build_extension(folder, data, manifest, build.compiler())
    return json.loads((library.parent / build.STAMP).read_text())


def _rewrite_manifest(folder: Path, **changes: object) -> None:
    """Give ``folder``'s manifest new entries and its own hashes again (as a re-derive would)."""
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest.update(changes)
    manifest["files"] = {name: hashlib.sha256((folder / name).read_bytes()).hexdigest() for name in manifest["files"]}
    manifest["manifest_sha256"] = manifest_mod.canonical_sha256(manifest)
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=2))


def test_a_changed_function_recompiles_only_its_unit(tmp_path, monkeypatch):
    """Units are compiled and cached on their own: after a change to one function's source, the next
    build compiles that unit alone and links it with the cached objects of the others."""
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(tmp_path / "cache"))
    folder = tmp_path / "welding7"
    shutil.copytree(GENERATED / "welding7", folder)
    manifest = json.loads((folder / "manifest.json").read_text())
    units = [u["source"] for u in manifest["units"] if u["module"] == manifest["python_module"]]
    assert sorted(_build(folder)["compiled"]) == sorted(units)
    source = folder / "welding7_gravity_vector.c"
    source.write_text(source.read_text().replace("{\n", "{\n    /* a changed function */\n", 1))
    _rewrite_manifest(folder)
    assert _build(folder)["compiled"] == ["welding7_gravity_vector.c"]
    assert len(list((tmp_path / "cache" / "objects").iterdir())) == len(units) + 1


def test_a_model_change_recompiles_only_the_functions_it_changes(tmp_path, monkeypatch):
    """A re-derive after a link mass changed: every file's stamp changes (inputs sha256), but the
    kinematics units' code does not, and their cached objects are used (the stamp is no part of a key)."""
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(tmp_path / "cache"))
    text = (REPO / "robots" / "scara4.toml").read_text()
    assert text.count("mass = 0.4,") == 1
    heavier = tmp_path / "scara4.toml"
    heavier.write_text(text.replace("mass = 0.4,", "mass = 0.5,"))
    first = _build(GENERATED / "scara4")
    assert derive_pipeline.main(["--out", str(tmp_path / "gen"), str(heavier)]) == 0
    second = _build(tmp_path / "gen" / "scara4")
    assert len(second["compiled"]) < len(first["compiled"])
    assert {"scara4_mass_matrix.c", "scara4_python.c"} <= set(second["compiled"])
    assert not {"scara4_tool_pose.c", "scara4_jacobian.c", "scara4_link_poses.c"} & set(second["compiled"])


def test_a_damaged_cached_object_is_compiled_again(tmp_path, monkeypatch):
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(tmp_path / "cache"))
    folder = tmp_path / "scara4"
    shutil.copytree(GENERATED / "scara4", folder)
    _build(folder)
    objects = sorted((tmp_path / "cache" / "objects").iterdir())
    (objects[0] / "unit.o").write_bytes(b"\0" * 64)
    for entry in (tmp_path / "cache").glob("scara4-*"):
        shutil.rmtree(entry)  # the linked library too, so the next load builds
    assert len(_build(folder)["compiled"]) == 1
    assert len(list((tmp_path / "cache" / "objects").iterdir())) == len(objects)


def test_a_manifest_without_units_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(tmp_path / "cache"))
    folder = tmp_path / "scara4"
    shutil.copytree(GENERATED / "scara4", folder)
    for units in (None, [{"source": "../scara4_tool_pose.c", "flags": "math", "headers": []}],
                  [{"source": "scara4_tool_pose.c", "flags": "O0", "headers": []}]):
        _rewrite_manifest(folder, units=units)
        with pytest.raises(manifest_mod.ManifestError, match=r"scara4 manifest\.json: units.*regenerate the folder"):
            _build(folder)


def edited_copy(tmp_path: Path, filename: str) -> Path:
    copy = tmp_path / "welding7"
    shutil.copytree(GENERATED / "welding7", copy)
    source = copy / filename
    data = bytearray(source.read_bytes())
    position = data.index(b"0.4")  # a link length in the generated code
    data[position + 2] = ord("5")  # 0.4 -> 0.5: one byte
    source.write_bytes(bytes(data))
    return copy


def test_edited_generated_c_is_refused_on_a_cold_cache(tmp_path, monkeypatch):
    copy = edited_copy(tmp_path, "welding7_tool_pose.c")
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(tmp_path / "cache"))
    with pytest.raises(RuntimeError,
                       match=r"welding7/welding7_tool_pose\.c does not match its manifest \(edited by hand\?\)"):
        rt.load(copy, backend="c")


def test_edited_generated_c_is_refused_on_a_warm_cache(tmp_path, welding7):
    assert welding7["c"].backend == "c"  # the session cache holds the unedited welding7
    copy = edited_copy(tmp_path, "welding7_tool_pose.c")
    with pytest.raises(RuntimeError, match=r"welding7_tool_pose\.c does not match its manifest"):
        rt.load(copy, backend="c")


def test_edited_generated_casadi_is_refused(tmp_path):
    copy = edited_copy(tmp_path, "welding7_casadi.py")
    with pytest.raises(RuntimeError, match=r"welding7_casadi\.py does not match its manifest \(edited by hand\?\)"):
        rt.load(copy, backend="casadi")


# ---------------------------------------------------------------------------
# Velocity kinematics: a Jacobian or option argument gets the runtime's messages


def test_velocity_functions_check_their_jacobian_and_options():
    from armgen.runtime import velocity

    nan = np.zeros((6, 7))
    nan[2, 3] = np.nan
    for func in ("measures", "pinv", "null_space_projector"):
        with pytest.raises(ValueError, match=rf"^velocity\.{func}: base_J_tool\[2, 3\] is nan, expected finite"):
            getattr(velocity, func)(nan)  # measures: LinAlgError "SVD did not converge"
        with pytest.raises(ValueError, match=rf"^velocity\.{func}: base_J_tool has shape \(2, 6, 7\), expected"):
            getattr(velocity, func)(np.zeros((2, 6, 7)))  # worked on the stack without a word
        with pytest.raises(TypeError, match=rf"^velocity\.{func}: base_J_tool is a masked array"):
            getattr(velocity, func)(np.ma.masked_array(np.eye(6), mask=np.eye(6)))
    with pytest.raises(ValueError, match=r"^velocity\.damping: epsilon must be a finite number >= 1e-300, got 0\.0"):
        velocity.damping(0.01, epsilon=0.0)  # ZeroDivisionError
    with pytest.raises(TypeError, match=r"^velocity\.dls: damping_factor must be a real number, got None"):
        velocity.dls(np.eye(6), None)
    assert velocity.measures([[1.0, 0.0], [0.0, 2.0]]).condition == 2.0


def test_the_euler_lagrange_functions_are_compiled_on_their_first_call(tmp_path, monkeypatch):
    """load() compiles the main extension only; christoffel_symbols and coriolis_matrix (most of a cold
    build's compile time) get theirs on the first call, once; their values then agree with Newton-Euler."""
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(tmp_path / "cache"))
    robot = rt.load("welding7", backend="c")
    entries = lambda: sorted(p.name.split("-")[0] for p in (tmp_path / "cache").glob("welding7*-*"))  # noqa: E731
    assert entries() == ["welding7"]
    assert "compiled on its first call" in repr(robot.coriolis_matrix)
    with pytest.raises(TypeError, match="takes no keyword arguments"):
        robot.coriolis_matrix(q=np.zeros(7), qd=np.zeros(7))  # the binding's own message, through the stub
    assert entries() == ["welding7", "welding7_on_first_call"]
    rng = np.random.default_rng(3)
    q, qd = rng.uniform(-1, 1, (2, 7))
    c = robot.christoffel_symbols(q)
    assert np.allclose(robot.coriolis_matrix(q, qd) @ qd, robot.coriolis_vector(q, qd), rtol=0, atol=1e-11)
    assert np.allclose(np.einsum("ijk,i,j->k", c, qd, qd), robot.coriolis_vector(q, qd), rtol=0, atol=1e-11)
    assert "(compiled)" in repr(robot.coriolis_matrix)


def test_a_folder_re_derived_after_load_is_not_built_on_a_first_call(tmp_path, monkeypatch):
    """The first call builds from what load() read, or refuses: never a module of a newer generation."""
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(tmp_path / "cache"))
    folder = tmp_path / "scara4"
    shutil.copytree(GENERATED / "scara4", folder)
    robot = rt.load(folder, backend="c")
    _rewrite_manifest(folder, dof=4, generated_by="a later derive")
    with pytest.raises(manifest_mod.ManifestError, match="re-derived since this robot was loaded"):
        robot.christoffel_symbols(np.zeros(4))
