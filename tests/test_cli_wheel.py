"""The wheel as a user gets it: built, installed into a fresh venv, and run from another folder.

One test, in order: build the wheel from the working tree's files (a copy, so build/ and *.egg-info never
land in the checkout), create a venv, install the wheel with its base dependencies from this machine's
package index (pip's own configuration), measure site-packages, then from a folder outside the repository
run ``armgen --help`` and ``armgen demo`` (the base install's main job), check that ``armgen derive``
without the derive extra says what to install, add ``armgen[derive]`` (with constraints/generated.txt),
derive a two-joint model into ./generated/<name>/ and load() and call it. A fresh compile cache, so the
installed package's own generated C is compiled. Skipped only when no package index answers.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import REPO

pytestmark = pytest.mark.slow

STEP_TIMEOUT_S = 240  # one pip install or compile; the whole test takes ~2 minutes on 2 cores
PROBE_PACKAGE = "platformdirs"  # a small base dependency: can the index serve anything at all?

TWO_JOINTS = """\
name = "twolink"
description = "two revolute joints in a plane: the wheel test's model"

[[joints]]
type = "revolute"
a = 0.5
alpha = 0.0
d = 0.0
link = { box = { size = [0.5, 0.05, 0.05], center = [-0.25, 0, 0], density = 2700 } }

[[joints]]
type = "revolute"
a = 0.4
alpha = 0.0
d = 0.0
link = { box = { size = [0.4, 0.05, 0.05], center = [-0.2, 0, 0], density = 2700 } }
"""

LOAD_AND_CALL = """\
import json
import armgen.runtime as rt
import numpy as np
robot = rt.load("generated/twolink")
print(rt.__file__)
print(json.dumps(robot.tool_pose(np.array([0.3, -0.7])).tolist()))
"""


class Steps:
    """Runs the commands, keeps a log, fails with the whole log (install size included)."""

    def __init__(self, env: dict[str, str], root: Path) -> None:
        self.env = env
        self.root = root  # shown as $TMP in the log
        self.log: list[str] = []
        self.problems: list[str] = []

    def note(self, line: str) -> None:
        self.log.append(line)
        print(line, flush=True)

    def fail(self, message: str) -> None:
        pytest.fail(message + "\n--- log ---\n" + "\n".join(self.log), pytrace=False)

    def run(self, args: list[str], cwd: Path, *, ok: bool = True) -> subprocess.CompletedProcess[str]:
        start = time.monotonic()
        try:
            done = subprocess.run(args, cwd=cwd, env=self.env, capture_output=True, text=True,
                                  timeout=STEP_TIMEOUT_S, check=False)
        except subprocess.TimeoutExpired:
            self.fail(f"$ {' '.join(args)}: no answer after {STEP_TIMEOUT_S} s")
        shown = " ".join("'<script>'" if "\n" in a else a.replace(str(self.root), "$TMP") for a in args)
        first = next((line for line in done.stdout.splitlines() if line.strip()), "")
        self.note(f"$ {shown}  [{time.monotonic() - start:.1f} s, exit {done.returncode}]  {first[:150]}")
        if ok and done.returncode != 0:
            self.fail(f"$ {' '.join(args)} (in {cwd}) exited {done.returncode}\n--- stdout ---\n"
                      f"{done.stdout[-4000:]}\n--- stderr ---\n{done.stderr[-4000:]}")
        return done


def _copy_sources(dest: Path) -> None:
    """The files a clone of the working tree has: tracked ones and untracked ones git does not ignore."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                            capture_output=True, check=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        source = REPO / name
        if source.is_file():  # a deleted tracked file is still listed
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)


def _size_mb(folder: Path) -> float:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink()) / 1e6


def _largest(site: Path, count: int = 5) -> str:
    sizes = sorted(((_size_mb(p), p.name) for p in site.iterdir() if p.is_dir()), reverse=True)[:count]
    return ", ".join(f"{name} {mb:.0f}" for mb, name in sizes)


def test_wheel_installs_and_runs_from_another_folder(tmp_path: Path) -> None:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs the git checkout to know which files a clone has")
    venv, cache, work = tmp_path / "venv", tmp_path / "cache", tmp_path / "work"
    work.mkdir()
    bin_dir = venv / ("Scripts" if os.name == "nt" else "bin")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env.update(PATH=f"{bin_dir}{os.pathsep}{env.get('PATH', '')}", ARMGEN_CACHE_DIR=str(cache),
               MPLBACKEND="Agg", PYTHONNOUSERSITE="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
    steps = Steps(env, tmp_path)
    python = str(bin_dir / "python")

    src = tmp_path / "src"
    _copy_sources(src)
    steps.run([sys.executable, "-m", "venv", str(venv)], tmp_path)
    probe = steps.run([python, "-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:",
                       "-d", str(tmp_path / "probe"), PROBE_PACKAGE], tmp_path, ok=False)
    if probe.returncode != 0:
        last = (probe.stderr.strip().splitlines() or ["(no output)"])[-1]
        pytest.skip(f"no package index reachable (pip download {PROBE_PACKAGE}: {last})")

    # Built with the venv's pip in an isolated build environment, as `pip install .` would.
    steps.run([python, "-m", "pip", "wheel", str(src), "--no-deps", "-w", str(tmp_path / "dist")], tmp_path)
    wheels = sorted((tmp_path / "dist").glob("armgen-*.whl"))
    if len(wheels) != 1:
        steps.fail(f"expected one armgen wheel, got {[w.name for w in wheels]}")
    wheel = wheels[0]
    steps.note(f"wheel: {wheel.name} ({wheel.stat().st_size / 1e6:.1f} MB)")

    steps.run([python, "-m", "pip", "install", "--quiet", str(wheel)], tmp_path)
    site = Path(steps.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          tmp_path).stdout.strip())
    size = _size_mb(site)
    steps.note(f"base install: site-packages {size:.0f} MB (pip itself {_size_mb(site / 'pip'):.0f} MB); "
               f"largest: {_largest(site)} MB")

    version = steps.run(["armgen", "--version"], work).stdout.strip()
    if version != "armgen 0.1.0":
        steps.fail(f"armgen --version printed {version!r}, expected the package's version 'armgen 0.1.0'")
    steps.note(f"$ armgen --version: {version}")
    help_text = steps.run(["armgen", "--help"], work).stdout
    if "simulate" not in help_text or "derive" not in help_text:
        steps.fail("armgen --help lists neither simulate nor derive")

    # The base install's main job, from another folder (about 15-20 s: plan, two executions, motors, plots, GIF):
    # the wheel once crashed here on a plotting module the base install lacked.
    out = work / "demo-out"
    steps.run(["armgen", "demo", "--out", str(out)], work)
    for name in ("summary.md", "motors.md", "seam.png", "seam_error.png", "torques.png", "weld.gif", "trajectory.npz"):
        if not (out / name).is_file():
            steps.fail(f"armgen demo wrote no {name} into {out}: {sorted(p.name for p in out.iterdir())}")

    (work / "my.toml").write_text(TWO_JOINTS, encoding="utf-8")
    # Without the derive extra: one line naming what to install, exit 1 or 2, no traceback.
    missing = steps.run(["armgen", "derive", "my.toml"], work, ok=False)
    said = missing.stderr + missing.stdout
    # Recorded, not raised at once: the rest of the test still runs, and the test fails at its end.
    if missing.returncode not in (1, 2) or "Traceback" in said or "armgen[derive]" not in said:
        steps.problems.append(f"armgen derive without the derive extra must print one line naming "
                              f"armgen[derive] and exit 1 or 2, without a traceback: exit {missing.returncode}, "
                              f"said:\n{said[-1500:]}")

    constraints = src / "constraints" / "generated.txt"
    steps.run([python, "-m", "pip", "install", "--quiet", "-c", str(constraints),
               f"armgen[derive] @ {wheel.as_uri()}"], tmp_path)
    steps.note(f"with the derive extra: site-packages {_size_mb(site):.0f} MB")

    steps.run(["armgen", "derive", "my.toml"], work)
    generated = work / "generated" / "twolink"
    if not (generated / "manifest.json").is_file():
        steps.fail(f"armgen derive my.toml wrote no {generated}/manifest.json: "
                   f"{sorted(str(p.relative_to(work)) for p in work.rglob('*'))[:40]}")

    if (site / "armgen" / "generated" / "twolink").exists():
        steps.fail("armgen derive my.toml wrote into the installed package's generated/ as well")

    loaded = steps.run([python, "-c", LOAD_AND_CALL], work).stdout.splitlines()
    if not Path(loaded[0]).resolve().is_relative_to(venv.resolve()):
        steps.fail(f"armgen.runtime came from {loaded[0]}, not the fresh venv {venv}")
    pose = np.array(json.loads(loaded[1]))
    q1, q2 = 0.3, -0.7
    expected = [0.5 * np.cos(q1) + 0.4 * np.cos(q1 + q2), 0.5 * np.sin(q1) + 0.4 * np.sin(q1 + q2), 0.0]
    np.testing.assert_allclose(pose[:3, 3], expected, atol=1e-12, err_msg="\n".join(steps.log))
    steps.note(f"load('generated/twolink').tool_pose([0.3, -0.7])[:3, 3] = {pose[:3, 3].round(6).tolist()}")
    if steps.problems:
        steps.fail("\n\n".join(steps.problems))
