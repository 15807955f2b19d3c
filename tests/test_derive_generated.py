"""The committed generated/ tree: fresh, deterministic, warning-free C, stamped, and described by its manifest."""

from __future__ import annotations

import difflib
import hashlib
import json
import os
import re
import socket
import subprocess
import sysconfig
import tomllib
from concurrent.futures import ThreadPoolExecutor
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from armgen.derive import emit, pipeline
from armgen.derive.model import load_model

from tests.helpers import GENERATED, KIN_FUNCTIONS, PYTHON, REPO, ROBOTS

# Run in a subprocess per hash seed: the shipped robots through the CLI's own code
# path (`make derive` = `python -m armgen.derive`), plus random robots with
# generic angles (the ones most exposed to set/dict ordering).
DERIVE_SCRIPT = """
import sys
from pathlib import Path
sys.path.insert(0, {repo!r})
import numpy as np
from armgen.derive import emit
from armgen.derive.emit import write_tree
from armgen.derive.pipeline import derive_model, main
from armgen.testing.references import random_model
out = Path(sys.argv[1])
rc = main(["--out", str(out / "shipped")])
for conv in ("standard", "modified"):
    model = random_model(np.random.default_rng(77), 5, conv, prismatic=0.4)
    write_tree(derive_model(model), out / "random" / model.name)
sys.exit(rc)
"""
HASH_SEEDS = ("0", "4242")


def tree(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` by relative path (not derive's lock files: they are not output, and untracked)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and not p.name.endswith(emit.DERIVE_LOCK)}


def generated_dirs() -> list[Path]:
    return sorted(p.parent for p in GENERATED.glob("*/manifest.json"))


@pytest.fixture(scope="module")
def fresh_derives(tmp_path_factory) -> dict[str, Path]:
    """Two derives of everything, in parallel subprocesses with different PYTHONHASHSEED, run from a foreign cwd."""
    root = tmp_path_factory.mktemp("derive")
    procs = {}
    for seed in HASH_SEEDS:
        env = dict(os.environ, PYTHONHASHSEED=seed)
        procs[seed] = subprocess.Popen(
            [PYTHON, "-c", DERIVE_SCRIPT.format(repo=str(REPO)), str(root / f"seed{seed}")], cwd=root, env=env,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for seed, proc in procs.items():
        out, _ = proc.communicate(timeout=300)
        assert proc.returncode == 0, f"derive with PYTHONHASHSEED={seed} failed:\n{out}"
    return {seed: root / f"seed{seed}" for seed in HASH_SEEDS}


def test_generated_tree_is_not_stale(fresh_derives):
    fresh = tree(fresh_derives[HASH_SEEDS[0]] / "shipped")
    committed = tree(GENERATED)
    committed = {k: v for k, v in committed.items() if "__pycache__" not in k}
    chunks = []
    for name in sorted(set(fresh) | set(committed)):
        if name not in committed:
            chunks.append(f"--- generated/{name}: missing (derive produces it)\n")
        elif name not in fresh:
            chunks.append(f"--- generated/{name}: not produced by derive (remove it)\n")
        elif fresh[name] != committed[name]:
            chunks.extend(difflib.unified_diff(
                committed[name].decode().splitlines(keepends=True), fresh[name].decode().splitlines(keepends=True),
                fromfile=f"generated/{name} (committed)", tofile=f"generated/{name} (fresh)", n=1))
    if chunks:
        diff = "".join(chunks)
        if len(diff) > 6000:
            diff = diff[:6000] + f"\n... ({len(diff) - 6000} more characters of diff)\n"
        pytest.fail(f"{diff}\ngenerated/ is stale (diff above): run `make derive` and commit.", pytrace=False)


def test_derive_is_deterministic_across_hash_seeds_and_processes(fresh_derives):
    a, b = (tree(fresh_derives[s]) for s in HASH_SEEDS)
    assert sorted(a) == sorted(b)
    assert len([k for k in a if k.startswith("random/")]) >= 10
    different = [name for name in a if a[name] != b[name]]
    assert not different, f"PYTHONHASHSEED changes the output of: {different}"


def test_check_mode_reports_a_stale_tree(tmp_path, capsys):
    """`python -m armgen.derive --check` passes on a fresh tree and fails, with a diff, on an edited one."""
    out = tmp_path / "gen"
    assert pipeline.main(["--out", str(out), "scara4"]) == 0
    assert pipeline.main(["--check", "--out", str(out), "scara4"]) == 0
    source = out / "scara4" / "scara4_tool_pose.c"
    source.write_text(source.read_text().replace("#include <math.h>", "#include <math.h>\n/* local edit */", 1))
    capsys.readouterr()
    assert pipeline.main(["--check", "--out", str(out), "scara4"]) == 1
    captured = capsys.readouterr()
    assert "/* local edit */" in captured.out
    assert "stale" in captured.err and "make derive" in captured.err


def _cc(args: list[str], cwd: Path) -> tuple[list[str], subprocess.CompletedProcess]:
    cmd = ["cc", *args]
    return cmd, subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)


def test_generated_c_compiles_without_warnings(tmp_path, fresh_derives):
    includes = [f"-I{sysconfig.get_paths()['include']}", f"-I{np.get_include()}"]
    random = fresh_derives[HASH_SEEDS[0]] / "random"
    folders = generated_dirs() + sorted(p.parent for p in random.glob("*/manifest.json"))
    jobs = []
    for folder in folders:
        robot = json.loads((folder / "manifest.json").read_text())["robot"]
        obj = tmp_path / robot
        # The function units and any other plain-C part (e.g. <robot>_ik.c): C99, pedantic.
        plain = sorted(p.name for p in folder.glob(f"{robot}_*.c") if not p.name.startswith(f"{robot}_python"))
        assert len(plain) >= len(KIN_FUNCTIONS), folder
        for source in plain:
            jobs.append((["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-c", source,
                          "-o", f"{tmp_path / source}.o"], folder))
        # The CPython glue units (<robot>_python.c and one per binding group).
        for source in sorted(p.name for p in folder.glob(f"{robot}_python*.c")):
            jobs.append((["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", *includes, "-c", source,
                          "-o", f"{obj}_{source}.o"], folder))
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        results = list(pool.map(lambda job: _cc(*job), jobs))
    failures = [f"{' '.join(cmd)} (in {job[1]}):\n{proc.stdout}{proc.stderr}"
                for job, (cmd, proc) in zip(jobs, results, strict=True) if proc.returncode != 0 or proc.stderr]
    assert not failures, "\n".join(failures)


ALONE = """
#include <stdio.h>
#include "welding7_inverse_dynamics.h"
int main(void)
{
    const double q[7] = {0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7}, qd[7] = {1, 2, 3, -1, -2, -3, 0.5};
    const double qdd[7] = {0.5, -0.5, 1, -1, 2, -2, 0};
    double tau[7];
    welding7_inverse_dynamics(q, qd, qdd, tau);
    for (int i = 0; i < 7; ++i) {
        printf("%.17g\\n", tau[i]);
    }
    return 0;
}
"""


@pytest.mark.parametrize("flags", [[], ["-O3", "-march=native", "-ffast-math"]], ids=["plain", "native"])
def test_one_function_compiles_alone(tmp_path, flags):
    """A user takes welding7_inverse_dynamics.c, its header and the kernels header, nothing else: they compile
    alone under the strict flags, and the program agrees with the runtime."""
    folder = GENERATED / "welding7"
    for name in ("welding7_inverse_dynamics.c", "welding7_inverse_dynamics.h", "welding7_kernels.h"):
        (tmp_path / name).write_bytes((folder / name).read_bytes())
    (tmp_path / "main.c").write_text(ALONE)
    strict = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", *flags]
    for cmd in (["cc", *strict, "-c", "welding7_inverse_dynamics.c"], ["cc", *strict, "-c", "main.c"],
                ["cc", "main.o", "welding7_inverse_dynamics.o", "-lm", "-o", "alone"]):
        proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, check=False)
        assert proc.returncode == 0 and not proc.stderr, f"{' '.join(cmd)}:\n{proc.stdout}{proc.stderr}"
    out = subprocess.run([str(tmp_path / "alone")], capture_output=True, text=True, check=True).stdout
    tau = np.array([float(v) for v in out.split()])
    from armgen.runtime import load
    q, qd, qdd = ([0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7], [1, 2, 3, -1, -2, -3, 0.5], [0.5, -0.5, 1, -1, 2, -2, 0])
    expected = load("welding7", backend="casadi").inverse_dynamics(np.array(q), np.array(qd, float),
                                                                   np.array(qdd, float))
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)


TEMPLATES = {".h": "c/robot.h.jinja", "_kernels.h": "c/kernels.h.jinja", "_python.c": "c/python_module.c.jinja",
             "_casadi.py": "casadi/functions.py.jinja", "_ik.h": "c/ik.h.jinja", "_ik.c": "c/ik.c.jinja",
             "_sim.h": "c/sim.h.jinja", "_sim.c": "c/sim.c.jinja"}


STAMP = re.compile(r"Generated by `make derive` from templates/([\w/.-]+\.jinja)\. Do not edit by hand\.")


@pytest.mark.parametrize("folder", generated_dirs(), ids=lambda p: p.name)
def test_every_generated_file_is_stamped(folder):
    manifest = json.loads((folder / "manifest.json").read_text())
    robot = manifest["robot"]
    versions = manifest["versions"]
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert versions["armgen"] == pyproject["project"]["version"]
    for tool, version in versions.items():
        if tool != "armgen":
            assert version == metadata.version(tool), f"{tool} stamped {version}, installed {metadata.version(tool)}"
    for name in manifest["files"]:
        head = "\n".join((folder / name).read_text().splitlines()[:4])
        stamp = STAMP.search(head)
        assert stamp, f"{name}: no stamp naming its template"
        template = stamp.group(1)
        assert (REPO / "templates" / template).is_file(), f"{name}: stamped with a missing template {template}"
        suffix = name[len(robot):]
        functions = {f"_{f['name']}{ext}": f"c/function{ext}.jinja"
                     for f in manifest["functions"] for ext in (".c", ".h")}
        assert template == {**TEMPLATES, **functions}.get(suffix, template), name
        assert f"robot: {robot} ({manifest['dof']} joints)" in head, name
        for tool, version in versions.items():
            assert f"{tool} {version}" in head, f"{name}: no {tool} version in the stamp"
        assert f"inputs sha256: {manifest['inputs_sha256']}" in head, name
    assert "do not edit by hand" in manifest["generated_by"]


ABSOLUTE = re.compile(r"(?<![\w.])(/home/|/root/|/tmp/|/Users/|/usr/|/var/|/work/|[A-Z]:\\\\)")
DATE = re.compile(r"\b(19|20)\d\d-[01]\d-[0-3]\d\b|\b\d\d:\d\d:\d\d\b")


@pytest.mark.parametrize("folder", generated_dirs(), ids=lambda p: p.name)
def test_generated_files_have_no_paths_dates_or_hosts(folder):
    host = socket.gethostname()
    for path in sorted(folder.iterdir()):
        if not path.is_file():
            continue
        text = path.read_text(encoding="utf-8")
        assert str(REPO) not in text and str(Path.home()) + "/" not in text, path.name
        assert not ABSOLUTE.search(text), f"{path.name}: absolute path {ABSOLUTE.search(text).group(0)!r}"
        assert not DATE.search(text), f"{path.name}: date or time {DATE.search(text).group(0)!r}"
        if len(host) >= 4:
            assert host not in text, f"{path.name}: host name"
        assert "\r" not in text and text.endswith("\n") and not text.endswith("\n\n"), path.name
        assert not any(line != line.rstrip() for line in text.splitlines()), f"{path.name}: trailing whitespace"


@pytest.mark.parametrize("folder", generated_dirs(), ids=lambda p: p.name)
def test_manifest_describes_the_folder(folder):
    manifest = json.loads((folder / "manifest.json").read_text())
    robot = manifest["robot"]
    assert robot == folder.name
    # Files: exactly the folder's sources, each with its sha256.
    present = {p.name for p in folder.iterdir() if p.is_file()} - {"manifest.json"}
    assert set(manifest["files"]) == present
    for name, digest in manifest["files"].items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest, f"{name}: sha256 mismatch"
    assert {f"{robot}.h", f"{robot}_kernels.h", f"{robot}_python.c", f"{robot}_casadi.py"} <= present
    # One C unit and one header per function; every C source is a unit the runtime compiles, once.
    assert {f"{robot}_{f['name']}{ext}" for f in manifest["functions"] for ext in (".c", ".h")} <= present
    sources = [u["source"] for u in manifest["units"]]
    assert sorted(sources) == sorted(name for name in present if name.endswith(".c"))
    for unit in manifest["units"]:
        assert set(unit["headers"]) <= present and unit["flags"] in ("math", "solver", "glue"), unit
    # Functions: names, argument shapes and units.
    n = manifest["dof"]
    functions = {f["name"]: f for f in manifest["functions"]}
    assert set(KIN_FUNCTIONS) <= set(functions)
    for f in manifest["functions"]:
        for arg in f["inputs"] + f["outputs"]:
            assert arg["name"].isidentifier()
            assert isinstance(arg["shape"], list) and all(isinstance(s, int) and s > 0 for s in arg["shape"])
            assert isinstance(arg["unit"], str) and arg["unit"], f"{f['name']}.{arg['name']}: no unit"
        assert f["inputs"][0]["name"] == "q" and f["inputs"][0]["shape"] == [n]
    shapes = {name: [a["shape"] for a in functions[name]["outputs"]] for name in KIN_FUNCTIONS}
    assert shapes == {"tool_pose": [[4, 4]], "jacobian": [[6, n]], "link_poses": [[n, 4, 4]]}
    # The model it was derived from.
    source = ROBOTS / f"{robot}.toml"
    if source.exists():
        model = load_model(source)
        assert manifest["model"] == json.loads(json.dumps(model.to_dict()))
        assert n == model.dof
        unit = functions["tool_pose"]["inputs"][0]["unit"]
        if {j.type for j in model.joints} == {"revolute"}:
            assert unit == "rad"
        else:
            assert all(f"{j.name} {j.unit}" in unit for j in model.joints), unit
    else:
        assert robot.endswith("_parametric") and (ROBOTS / f"{robot.removesuffix('_parametric')}.toml").exists()


def test_every_generated_robot_is_a_listed_package() -> None:
    """Each generated/<robot> folder holds a .py, so setuptools ships it only when pyproject lists it (and
    warns otherwise): a robot added to generated/ must be added to [tool.setuptools] packages and package-data."""
    import tomllib

    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    for folder in sorted(p for p in (REPO / "generated").iterdir() if (p / "manifest.json").exists()):
        package = f"armgen.generated.{folder.name}"
        assert package in config["packages"], f"pyproject.toml: add {package!r} to [tool.setuptools] packages"
        assert package in config["package-data"], f"pyproject.toml: add {package!r} to package-data"
