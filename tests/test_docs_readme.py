"""The README is executed: every ```python and ```sh block of README.md runs as written.

Python blocks run one by one, each in a fresh interpreter (this test's, the repository's .venv), so each
must define every name it uses. Shell blocks run through ``bash -euo pipefail`` with the venv's bin/ first
on PATH (``armgen`` is ``<venv>/bin/armgen``, ``python`` the venv's). Both run in a temporary folder, with
the session's compile cache (``$ARMGEN_CACHE_DIR``, set by conftest.py), so robots compile once.

A block that cannot run in a test says so in its fence (```sh no-test) and gives the reason in a comment
on its first line; such blocks must stay few. The ```toml model-file example is loaded by the model reader.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.helpers import REPO

README = REPO / "README.md"
RUNNABLE = ("python", "sh")
SKIP_FLAG = "no-test"
MAX_SKIPPED = 2  # `make demo` and `make test`: the suite itself, and a minute the demo's own test already spends
MIN_EXECUTED = 4  # quickstart, velocity/IK/sim, RobotBuilder, URDF: fewer means blocks went missing
BLOCK_TIMEOUT_S = 120  # a block hangs long before this: the slowest (deriving the Panda) takes ~15 s here
# The Python the tests run with is the venv's; not resolved: the symlink's target has no armgen.
VENV_BIN = Path(sys.executable).parent

# Inputs a user brings to a block, provided in its folder when the block names them.
ROBOTS_DATA = "cmeel.prefix/share/example-robot-data/robots"
INPUTS = {"panda.urdf": ("example-robot-data", f"{ROBOTS_DATA}/panda_description/urdf/panda.urdf")}


@dataclass(frozen=True)
class Block:
    line: int  # 1-based line of the opening fence
    lang: str
    flags: tuple[str, ...]
    code: str

    @property
    def id(self) -> str:
        return f"{self.lang}-line{self.line}"


def readme_blocks(text: str) -> list[Block]:
    """Every fenced block of ``text``, in order (an unclosed fence is an error, not a silent skip)."""
    blocks: list[Block] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        match = re.match(r"^(`{3,})\s*(.*)$", lines[i])
        if not match:
            i += 1
            continue
        fence, info = match.groups()
        start = i
        i += 1
        body: list[str] = []
        while i < len(lines) and not re.match(rf"^{fence}\s*$", lines[i]):
            body.append(lines[i])
            i += 1
        if i == len(lines):
            raise AssertionError(f"README.md:{start + 1}: the code fence is never closed")
        words = info.split()
        blocks.append(Block(start + 1, words[0] if words else "", tuple(words[1:]), "\n".join(body) + "\n"))
        i += 1
    return blocks


BLOCKS = readme_blocks(README.read_text(encoding="utf-8"))
RUN = [b for b in BLOCKS if b.lang in RUNNABLE and SKIP_FLAG not in b.flags]
SKIPPED = [b for b in BLOCKS if b.lang in RUNNABLE and SKIP_FLAG in b.flags]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    assert "ARMGEN_CACHE_DIR" in env, "conftest.py sets the session's compile cache"
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    env["MPLBACKEND"] = "Agg"  # a block that plots must not need a display
    env.pop("PYTHONPATH", None)  # the block sees what a user's venv sees, not this checkout's test path
    return env


def _provide_inputs(block: Block, folder: Path) -> None:
    import importlib.metadata

    for name, (dist, path) in INPUTS.items():
        if re.search(rf"(?<![\w.]){re.escape(name)}\b", block.code):
            source = Path(str(importlib.metadata.distribution(dist).locate_file(path)))
            shutil.copy(source, folder / name)


def _run(block: Block, folder: Path) -> subprocess.CompletedProcess[str]:
    _provide_inputs(block, folder)
    if block.lang == "python":
        script = folder / "block.py"
        script.write_text(block.code, encoding="utf-8")
        command = [sys.executable, str(script)]
    else:
        command = ["bash", "-euo", "pipefail", "-c", block.code]
    return subprocess.run(command, cwd=folder, env=_env(), capture_output=True, text=True,
                          timeout=BLOCK_TIMEOUT_S, check=False)


@pytest.mark.parametrize("block", RUN, ids=[b.id for b in RUN])
def test_readme_block_runs(block: Block, tmp_path: Path) -> None:
    done = _run(block, tmp_path)
    assert done.returncode == 0, (f"README.md:{block.line}: the ```{block.lang} block failed "
                                  f"(exit {done.returncode})\n--- block ---\n{block.code}--- stdout ---\n"
                                  f"{done.stdout[-3000:]}\n--- stderr ---\n{done.stderr[-3000:]}")


def test_readme_blocks_are_counted_and_few_are_skipped() -> None:
    print(f"\nREADME.md: {len(RUN)} python/sh blocks executed, {len(SKIPPED)} marked {SKIP_FLAG} "
          f"({', '.join(b.id for b in SKIPPED) or 'none'})")
    assert len(RUN) >= MIN_EXECUTED, f"README.md: only {len(RUN)} python/sh blocks run: {[b.id for b in RUN]}"
    assert len(SKIPPED) <= MAX_SKIPPED, (f"README.md: {len(SKIPPED)} blocks marked {SKIP_FLAG} (at most "
                                         f"{MAX_SKIPPED}): {[b.id for b in SKIPPED]}")
    for block in SKIPPED:
        first = block.code.splitlines()[0] if block.code.strip() else ""
        # A reason, not a bare '#': a few words on why a test cannot run it.
        assert re.match(r"^#\s*\S.{10,}", first), (f"README.md:{block.line}: a {SKIP_FLAG} block starts with a "
                                                   f"comment saying why it is not run, got {first!r}")
    unknown = sorted({f for b in BLOCKS for f in b.flags} - {SKIP_FLAG})
    assert not unknown, f"README.md: unknown fence flags {unknown} (known: {SKIP_FLAG})"


def test_readme_model_file_example_loads(tmp_path: Path) -> None:
    """The ```toml block is a whole model file: the reader accepts it as shown."""
    from armgen.derive.model import load_model

    tomls = [b for b in BLOCKS if b.lang == "toml"]
    assert len(tomls) == 1, f"README.md: expected one ```toml model-file example, found {len(tomls)}"
    path = tmp_path / "myarm.toml"
    path.write_text(tomls[0].code, encoding="utf-8")
    model = load_model(path)
    assert model.name == "myarm" and model.dof >= 2
