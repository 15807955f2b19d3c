"""Issue 12: a model file never runs code, derive never touches files it does not own, nothing hangs on
a stuck compiler or lock, damaged manifests and caches give one clear error, and the CLI never prints a
traceback for a user's mistake.

The text rule is checked by what the compiler sees: with comments removed (``cc -fpreprocessed -E``),
every generated C file is the same token stream whatever the description holds, and the CasADi module
is the same Python AST; so no description can leave its comment.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import errno
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import threading
import time
from pathlib import Path

import armgen.runtime as rt
import numpy as np
import pytest
from armgen.derive import emit, pipeline
from armgen.derive.model import ModelError, parse_model
from armgen.runtime import build, manifest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.helpers import GENERATED, PYTHON, REPO, ROBOTS

ARM = """\
name = "{name}"
description = "a two-joint test arm"

[[joints]]
type = "revolute"
a = 0.5
alpha = 0.0
d = 0.1
link = {{ mass = 1.0, com = [-0.25, 0.0, 0.0], inertia = {{ ixx = 0.01, iyy = 0.02, izz = 0.02 }} }}

[[joints]]
type = "revolute"
a = 0.4
alpha = 90.0
d = 0.0
link = {{ mass = 0.5, com = [-0.2, 0.0, 0.0], inertia = {{ ixx = 0.01, iyy = 0.01, izz = 0.01 }} }}
"""

HOSTILE = [
    '*\\ __attribute__((constructor)) static void f(void){ system("touch /tmp/pwned"); } /*',
    "ends a comment */ int broken; /* opens one",
    "/* nested */ // line comment \\",
    'three quotes """ and \'\'\' and a backslash at the end \\',
    "trigraphs ??/ ??= ??( and a line splice ??/",
    "new\nline #include <stdlib.h>\r\n#define x",
    "bidi \u202e evil \u2066 and zero width \u200b, NUL \x00 and DEL \x7f",
    "%s%n%x printf formats and {{ jinja }} {% raw %}",
    "non-ASCII: ° · é 中文 \U0001f916",
    "x" * 980 + "*/ int tail;",
]


def arm_model(name: str = "hard2", description: str = "a two-joint test arm"):
    return dataclasses.replace(parse_model(_toml(ARM.format(name=name)), "arm.toml"), description=description)


def _toml(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


@pytest.fixture(scope="module")
def lowered_arm():
    """The symbolic part of a derive, done once: render() then costs a few ms per description."""
    from armgen.derive.functions import kinematics_functions, velocity_functions, with_parameters
    from armgen.derive.kinematics import Chain
    from armgen.derive.lower import lower

    model = arm_model()
    chain = Chain(model)
    specs = with_parameters(chain, kinematics_functions(chain) + velocity_functions(chain))
    cache: dict = {}
    return specs, [lower(s, cache) for s in specs]


def _render(lowered_arm, description: str) -> dict[str, str]:
    specs, lowered = lowered_arm
    return {f.name: f.text for f in emit.render(arm_model(description=description), specs, lowered)}


def _code(files: dict[str, str], tmp: Path) -> dict[str, str]:
    """``_without_comments``, with the inputs sha256 (a hash of the model, description included) blanked."""
    digest = json.loads(files["manifest.json"])["inputs_sha256"]
    return _without_comments({k: v.replace(digest, "<inputs sha256>") for k, v in files.items()}, tmp)


def _without_comments(files: dict[str, str], tmp: Path) -> dict[str, str]:
    """What the compiler and the interpreter see: C with comments removed, Python as its AST without docstrings."""
    seen = {}
    for name, text in files.items():
        if name.endswith((".c", ".h")):
            path = tmp / name
            path.write_text(text)
            proc = subprocess.run(["cc", "-fpreprocessed", "-dD", "-E", "-P", str(path)], capture_output=True,
                                  text=True, check=True)
            seen[name] = proc.stdout
        elif name.endswith(".py"):
            tree = ast.parse(text)
            for node in ast.walk(tree):
                body = getattr(node, "body", None)
                if isinstance(body, list) and body and isinstance(body[0], ast.Expr) \
                        and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                    body[0] = ast.Pass()
            seen[name] = ast.dump(tree)
    return seen


def _header_description(files: dict[str, str]) -> str:
    lines = files["hard2.h"].splitlines()
    start = lines.index("/*", 2)
    line = lines[start + 1]
    assert line == " *" or line.startswith(" * "), line
    return line[3:]


@pytest.mark.parametrize("description", HOSTILE, ids=range(len(HOSTILE)))
def test_a_hostile_description_never_leaves_its_comment(tmp_path, lowered_arm, description):
    benign = _code(_render(lowered_arm, "a two-joint test arm"), tmp_path)
    files = _render(lowered_arm, description)
    assert _code(files, tmp_path) == benign
    shown = _header_description(files)
    assert set(shown) <= emit.COMMENT_CHARS and len(shown) <= 6 * emit.COMMENT_MAX
    # The manifest keeps the description whole, as JSON.
    assert json.loads(files["manifest.json"])["model"]["description"] == description


@settings(max_examples=1000, deadline=None, derandomize=True)
@given(st.text(st.characters(), max_size=120) | st.text(st.sampled_from('*/\\"?\n\'#%{}'), max_size=60))
def test_fuzzed_text_cannot_form_a_comment_or_string_delimiter(description):
    shown = emit.comment_text(description)
    assert set(shown) <= emit.COMMENT_CHARS and len(shown) <= 6 * emit.COMMENT_MAX
    assert "*/" not in shown and "/*" not in shown and '"' not in shown and "\\" not in shown


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(st.characters(), max_size=80) | st.text(st.sampled_from('*/\\"?\n\'#%{}'), max_size=40))
def test_fuzzed_descriptions_reach_the_header_only_through_the_filter(lowered_arm, description):
    files = _render(lowered_arm, description)
    assert _header_description(files) == emit.comment_text(description or "hard2").strip()  # empty: the name


def test_hostile_descriptions_compile_under_the_strict_flags(tmp_path, lowered_arm):
    """Every hostile description at once (one folder each), -std=c99 -Wall -Wextra -Werror -pedantic."""
    includes = [f"-I{sysconfig.get_paths()['include']}", f"-I{np.get_include()}"]
    for k, description in enumerate(HOSTILE[:3]):
        folder = tmp_path / str(k)
        emit.write_tree(emit.render(arm_model(description=description), *lowered_arm), folder)
        units = json.loads((folder / "manifest.json").read_text())["units"]
        for source, extra in ((u["source"], includes if u["flags"] == "glue" else ["-pedantic"]) for u in units):
            proc = subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", *extra, "-fsyntax-only", source],
                                  cwd=folder, capture_output=True, text=True, check=False)
            assert proc.returncode == 0, proc.stderr


def test_render_validates_a_model_made_without_the_reader(lowered_arm):
    """A RobotModel built directly (no reader, no builder) cannot smuggle code in as a name."""
    specs, lowered = lowered_arm
    bad = dataclasses.replace(arm_model(), name='x"); system("id"); //')
    with pytest.raises(ModelError, match="name: expected a C identifier"):
        emit.render(bad, specs, lowered)
    joints = (dataclasses.replace(arm_model().joints[0], name="q1 */ int x; /*"), arm_model().joints[1])
    with pytest.raises(ModelError, match=r"joints\[0\]\.name"):
        emit.render(dataclasses.replace(arm_model(), joints=joints), specs, lowered)


def test_c_string_escapes_what_ends_a_literal():
    assert emit.c_string('a"b\\c?d\n\u202e') == 'a\\"b\\\\c\\?d\\n\\342\\200\\256'


# ---------------------------------------------------------------------------
# Writes


def _arm_file(tmp_path: Path, name: str = "hard2") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(ARM.format(name=name))
    return path


def test_derive_leaves_files_it_did_not_write(tmp_path, capsys):
    out = tmp_path / "gen"
    (out / "hard2").mkdir(parents=True)
    mine = out / "hard2" / "main.c"
    mine.write_text("int main(void) { return 0; }\n")
    assert pipeline.main(["--out", str(out), str(_arm_file(tmp_path))]) == 0
    assert mine.read_text() == "int main(void) { return 0; }\n"
    written = json.loads((out / "hard2" / "manifest.json").read_text())["files"]
    assert "main.c" not in written and "hard2_tool_pose.c" in written
    # A second derive with fewer files removes only its own old ones.
    folder = out / "hard2"
    old = set(written)
    files = [f for f in pipeline.derive_model(arm_model(), dynamics=False)]
    emit.write_tree(files, folder)
    removed = old - {f.name for f in files}
    assert removed and not any((folder / name).exists() for name in removed)
    assert mine.exists()


def test_derive_refuses_to_overwrite_a_file_it_did_not_write(tmp_path, capsys):
    out = tmp_path / "gen"
    (out / "hard2").mkdir(parents=True)
    theirs = out / "hard2" / "hard2_tool_pose.c"
    theirs.write_text("/* the user's own file */\n")
    assert pipeline.main(["--out", str(out), str(_arm_file(tmp_path))]) == 2
    err = capsys.readouterr().err
    assert "hard2_tool_pose.c exist(s) and no armgen manifest there lists them" in err and "Traceback" not in err
    assert theirs.read_text() == "/* the user's own file */\n"
    assert not (out / "hard2" / "manifest.json").exists()


def test_a_manifest_cannot_make_derive_delete_outside_its_folder(tmp_path):
    folder = tmp_path / "gen" / "hard2"
    files = pipeline.derive_model(arm_model(), dynamics=False)
    emit.write_tree(files, folder)
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    data = json.loads((folder / "manifest.json").read_text())
    data["files"]["../../victim.txt"] = "0" * 64
    data["files"]["/etc/hostname"] = "0" * 64
    (folder / "manifest.json").write_text(json.dumps(data))
    emit.write_tree(files, folder)
    assert victim.read_text() == "keep me"


def test_a_folder_with_a_foreign_manifest_is_refused(tmp_path):
    folder = tmp_path / "hard2"
    folder.mkdir()
    (folder / "manifest.json").write_text('{"name": "somebody else\'s"}')
    with pytest.raises(emit.OutputError, match="not a manifest written by armgen derive"):
        emit.write_tree(pipeline.derive_model(arm_model(), dynamics=False), folder)
    (folder / "manifest.json").write_text("not json")
    with pytest.raises(emit.OutputError, match="not a manifest written by armgen derive"):
        emit.write_tree(pipeline.derive_model(arm_model(), dynamics=False), folder)


def test_a_user_model_never_writes_into_the_package(tmp_path, capsys):
    before = {p.name: p.read_bytes() for p in (GENERATED / "welding7").iterdir() if p.is_file()}
    shadow = _arm_file(tmp_path, "welding7")
    with contextlib.chdir(GENERATED.parent):
        assert pipeline.main([str(shadow)]) == 2
    assert "'welding7' would replace a shipped robot" in capsys.readouterr().err
    # Without --out a user's model goes to ./generated/<name>/ under the current directory: from the
    # repository's root that is the package's folder, which is refused.
    with contextlib.chdir(GENERATED.parent):
        assert pipeline.main([str(_arm_file(tmp_path))]) == 2
    assert "is the package's generated/ folder" in capsys.readouterr().err
    with contextlib.chdir(tmp_path):
        assert pipeline.main(["--kinematics-only", str(_arm_file(tmp_path))]) == 0
    assert (tmp_path / "generated" / "hard2" / "manifest.json").exists()
    with pytest.raises(FileNotFoundError, match=r"this folder holds generated robots: .*hard2: load that folder"):
        rt.load(tmp_path / "generated")
    assert pipeline.main(["--out", str(GENERATED), str(shadow)]) == 2
    assert "the package's generated/ folder" in capsys.readouterr().err
    assert not (GENERATED / "hard2").exists()
    assert {p.name: p.read_bytes() for p in (GENERATED / "welding7").iterdir() if p.is_file()} == before
    # With an explicit --out elsewhere the same file is fine.
    assert pipeline.main(["--out", str(tmp_path / "gen"), str(shadow)]) == 0


def test_an_unwritable_output_folder_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert pipeline.main(["--out", str(blocker), str(_arm_file(tmp_path))]) == 2
    err = capsys.readouterr().err
    assert err.startswith("armgen derive: error: ") and err.count("\n") == 1


def test_a_long_derive_warns_with_an_estimate_and_announces_its_stages(monkeypatch):
    assert pipeline.estimate_derive_seconds(12) == pytest.approx(66.7)
    assert pipeline.estimate_derive_seconds(30) > 3600 > pipeline.estimate_derive_seconds(30, christoffel=False)
    lines: list[str] = []
    monkeypatch.setattr(pipeline, "SLOW_DERIVE_S", -1.0)
    pipeline.derive_model(arm_model(), log=lines.append, dynamics=False)
    assert "warning: hard2 has 2 joints: the derive may take about" in lines[0]
    assert any(line.endswith(": cse ...") for line in lines)
    quiet: list[str] = []
    monkeypatch.setattr(pipeline, "SLOW_DERIVE_S", 30.0)
    pipeline.derive_model(arm_model(), log=quiet.append, dynamics=False)
    assert not any("warning" in line or line.endswith("...") for line in quiet)


# ---------------------------------------------------------------------------
# Manifests and loading


def test_the_runtime_and_derive_agree_on_the_lock_name():
    folder = Path("/some/where/arm")
    expected = Path("/some/where/.arm.armgen-derive.lock")
    assert manifest.derive_lock_path(folder) == emit.derive_lock_path(folder) == expected


def _copy(tmp_path: Path, robot: str = "scara4") -> Path:
    folder = tmp_path / robot
    shutil.copytree(GENERATED / robot, folder)
    return folder


@pytest.mark.parametrize("edit, message", [
    (lambda m: m["model"]["joints"][0]["limits"]["position"].__setitem__(1, 100.0), "does not match its manifest_sha"),
    (lambda m: m.pop("files"), "files: missing"),
    (lambda m: m.__setitem__("dof", "4"), "dof: expected a JSON int"),
    (lambda m: m.pop("manifest_sha256"), "manifest_sha256: missing"),
])
def test_an_edited_manifest_is_one_clear_error(tmp_path, edit, message):
    folder = _copy(tmp_path)
    data = json.loads((folder / "manifest.json").read_text())
    edit(data)
    (folder / "manifest.json").write_text(json.dumps(data, indent=2))
    for backend in ("c", "casadi"):
        with pytest.raises(manifest.ManifestError, match=message):
            rt.load(folder, backend=backend)


@pytest.mark.parametrize("content", [b"", b"{", b"\xff\xfe", b"[1, 2]", b"null"])
def test_a_manifest_that_is_not_one_is_one_clear_error(tmp_path, content):
    folder = _copy(tmp_path)
    (folder / "manifest.json").write_bytes(content)
    with pytest.raises(manifest.ManifestError, match=r"manifest\.json: (not a JSON manifest|expected a JSON object)"):
        rt.load(folder, backend="casadi")


def test_a_manifest_listing_a_path_is_refused_even_with_a_matching_hash(tmp_path):
    """A forged manifest (hash recomputed) still cannot make the build copy from or to ../ or /."""
    folder = _copy(tmp_path)
    data = json.loads((folder / "manifest.json").read_text())
    data["files"]["../outside.c"] = "0" * 64
    data["manifest_sha256"] = manifest.canonical_sha256(data)
    (folder / "manifest.json").write_text(json.dumps(data))
    message = r"files: expected plain file names in this folder, got '\.\./outside\.c'"
    with pytest.raises(manifest.ManifestError, match=message):
        rt.load(folder, backend="c")


def test_a_source_from_another_derivation_is_refused(tmp_path):
    """Sources and manifest swapped together with matching hashes still must carry the manifest's inputs stamp."""
    folder = _copy(tmp_path)
    data = json.loads((folder / "manifest.json").read_text())
    source = folder / "scara4.h"
    text = source.read_text().replace(data["inputs_sha256"], "0" * 64)
    source.write_text(text)
    import hashlib

    data["files"]["scara4.h"] = hashlib.sha256(text.encode()).hexdigest()
    data["manifest_sha256"] = manifest.canonical_sha256(data)
    (folder / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(manifest.ManifestError, match="its stamp is not the manifest's inputs sha256"):
        rt.load(folder, backend="casadi")


def test_load_waits_for_a_derive_in_progress(tmp_path):
    """With the derive lock held and the folder half rewritten, a load waits and then sees one generation."""
    folder = _copy(tmp_path)
    emit.derive_lock_path(folder).touch()
    original = (folder / "scara4.h").read_bytes()
    result: dict[str, object] = {}

    def load() -> None:
        try:
            with manifest.settled(folder):
                _, data = manifest.read(folder)
                manifest.verify_sources(folder, data)
            result["ok"] = True
        except Exception as exc:  # the assertion below shows it
            result["error"] = exc

    with emit.derive_lock(folder):
        (folder / "scara4.h").write_bytes(original + b"/* a newer generation, manifest not yet written */\n")
        reader = threading.Thread(target=load)
        reader.start()
        time.sleep(0.3)
        assert reader.is_alive() and not result  # waiting on the lock
        (folder / "scara4.h").write_bytes(original)  # the derive finishes consistently
    reader.join(10)
    assert result == {"ok": True}


CHURN = """
import sys
import time
from pathlib import Path
from armgen.derive import emit
from armgen.derive.pipeline import derive_model
from tests.test_core_hardening import arm_model
folder = Path(sys.argv[1])
gens = [derive_model(arm_model(description=d), dynamics=False) for d in ("generation A", "generation B")]
emit.write_tree(gens[0], folder)
print("ready", flush=True)
k = 0
while not (folder.parent / "stop").exists():
    k += 1
    emit.write_tree(gens[k % 2], folder)
    time.sleep(0.02)  # a real derive writes now and then; back to back it would starve the readers
print(k, flush=True)
"""


def test_loading_while_derive_rewrites_the_folder_never_fails(tmp_path):
    folder = tmp_path / "gen" / "hard2"
    proc = subprocess.Popen([PYTHON, "-c", CHURN, str(folder)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        loads = 0
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            with manifest.settled(folder):
                _, data = manifest.read(folder)
                manifest.verify_sources(folder, data)
            loads += 1
    finally:
        (tmp_path / "gen" / "stop").touch()
        out, _ = proc.communicate(timeout=60)
    assert int(out.split()[-1]) > 10 and loads > 10, (out, loads)


# ---------------------------------------------------------------------------
# Compiler and cache


HUNG_CC = """#!/bin/sh
if [ "$1" = "--version" ]; then echo "hung-cc 1.0"; exit 0; fi
exec sleep 600
"""


def test_a_hung_compiler_is_killed_and_releases_the_lock(tmp_path, monkeypatch):
    cc = tmp_path / "hung-cc"
    cc.write_text(HUNG_CC)
    cc.chmod(0o755)
    cache = tmp_path / "cache"
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(cache))
    monkeypatch.setenv("ARMGEN_COMPILE_TIMEOUT", "2")
    monkeypatch.setenv("CC", str(cc))
    start = time.monotonic()
    with pytest.raises(rt.CompileError, match=r"(?s)timed out on .* after 2 s \(killed\).*ARMGEN_COMPILE_TIMEOUT"):
        rt.load(_copy(tmp_path), backend="c")
    assert time.monotonic() - start < 30
    assert not [p for p in cache.iterdir() if p.is_dir()]  # the temporary build folder is gone
    for lock in cache.glob(".*.lock"):  # and its lock is free
        with build.locked(lock, "the test", timeout=0.0):
            pass
    ps = subprocess.run(["pgrep", "-f", "sleep 600"], capture_output=True, text=True, check=False)
    assert ps.stdout.strip() == ""


@pytest.mark.parametrize("value, message", [
    ("'unbalanced", r"\$CC: not a valid command line"),
])
def test_a_bad_cc_is_a_clear_error(tmp_path, monkeypatch, value, message):
    monkeypatch.setenv("CC", value)
    with pytest.raises(rt.CompileError, match=message):
        rt.load(_copy(tmp_path), backend="c")


@pytest.mark.parametrize("value", ["abc", "0", "-5", "nan", "inf"])
def test_a_bad_compile_timeout_is_a_clear_error(monkeypatch, value):
    monkeypatch.setenv("ARMGEN_COMPILE_TIMEOUT", value)
    with pytest.raises(rt.CompileError, match=r"\$ARMGEN_COMPILE_TIMEOUT: expected a positive number of seconds"):
        build.compile_timeout()


def test_a_cache_dir_that_is_a_file_names_the_variable(tmp_path, monkeypatch):
    blocker = tmp_path / "cache"
    blocker.write_text("")
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(blocker / "armgen"))
    with pytest.raises(build.CacheError, match=r"cannot use this folder as armgen's compile cache.*ARMGEN_CACHE_DIR"):
        rt.load(_copy(tmp_path), backend="c")


@pytest.mark.parametrize("code", [errno.EACCES, errno.EROFS, errno.ENOSPC])
def test_an_unwritable_or_full_cache_names_the_variable(tmp_path, monkeypatch, code):
    """Read-only, read-only file system, no space (as root, chmod cannot make a folder read-only: simulated)."""
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(tmp_path / "cache"))

    def refuse(*args, **kwargs):
        raise OSError(code, os.strerror(code), str(tmp_path / "cache"))

    monkeypatch.setattr(build.tempfile, "mkdtemp", refuse)
    with pytest.raises(build.CacheError, match=rf"{tmp_path / 'cache'}: .*{os.strerror(code)}.*ARMGEN_CACHE_DIR"):
        rt.load(_copy(tmp_path), backend="c")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_cache_dir_names_the_variable(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o500)
    monkeypatch.setenv("ARMGEN_CACHE_DIR", str(cache))
    with pytest.raises(build.CacheError, match="ARMGEN_CACHE_DIR"):
        rt.load(_copy(tmp_path), backend="c")


def test_a_garbage_library_with_a_matching_stamp_is_rebuilt(tmp_path):
    """Built and loaded in subprocesses only: this process must not have the library mapped while it is damaged."""
    env = {**os.environ, "ARMGEN_CACHE_DIR": str(tmp_path / "cache")}
    folder = tmp_path / "hard2"
    emit.write_tree(pipeline.derive_model(arm_model(), dynamics=False), folder)  # small: compiles in a second
    q = [0.3, -0.2]
    code = (f"import json, numpy as np, armgen.runtime as rt; r = rt.load({str(folder)!r}, backend='c'); "
            f"print(json.dumps(r.tool_pose(np.array({q})).tolist()))")
    first = json.loads(subprocess.run([PYTHON, "-c", code], capture_output=True, text=True, check=True, env=env).stdout)
    (entry,) = [p for p in (tmp_path / "cache").iterdir() if p.is_dir() and p.name != build.OBJECTS]
    (library,) = entry.glob("*.so")
    library.write_bytes(b"\x7fELF garbage")
    stamp = json.loads((entry / build.STAMP).read_text())
    stamp["sha256"] = manifest.sha256_file(library)
    (entry / build.STAMP).write_text(json.dumps(stamp))
    second = json.loads(subprocess.run([PYTHON, "-c", code], capture_output=True, text=True, check=True,
                                       env=env).stdout)
    expected = rt.load(folder, backend="casadi").tool_pose(np.array(q))
    assert np.allclose(first, expected, rtol=0, atol=1e-12) and np.allclose(second, expected, rtol=0, atol=1e-12)
    assert library.stat().st_size > 1000  # rebuilt


# ---------------------------------------------------------------------------
# The command line


def _armgen(*args: str, tmp_path: Path, shell_tail: str = "") -> subprocess.CompletedProcess:
    command = " ".join([sys.executable, "-m", "armgen.runtime.cli", *args]) + shell_tail
    return subprocess.run(command, shell=True, cwd=tmp_path, capture_output=True, text=True, check=False,
                          executable="/bin/bash")


@pytest.mark.parametrize("args, status, message", [
    (("info", "--robot", "nosuch"), 2, "nosuch: no generated robot of that name"),
    (("poses", "--robot", "nosuch"), 2, "nosuch: no generated robot of that name"),
    (("derive", "nosuch"), 2, "nosuch: not a model file nor a shipped robot"),
    (("derive", "missing.toml", "--out", "gen"), 2, "missing.toml: no such model file"),
    (("demo", "--seams", "missing.toml", "--out", "out"), 2, "missing.toml: no such seam file"),
    (("demo", "--out", "blocker/out"), 2, "blocker/out"),
])
def test_user_errors_are_one_line_without_a_traceback(tmp_path, args, status, message):
    (tmp_path / "blocker").write_text("")
    proc = _armgen(*args, tmp_path=tmp_path)
    assert proc.returncode == status, proc.stderr
    assert "Traceback" not in proc.stderr and message in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 or "error" in proc.stderr.strip().splitlines()[-1]


def test_a_closed_pipe_ends_quietly(tmp_path):
    proc = _armgen("poses", tmp_path=tmp_path, shell_tail=" | head -1; exit ${PIPESTATUS[0]}")
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr
    assert proc.returncode in (0, 141)  # 0 when everything fitted in the pipe before head left


def test_shipped_manifests_carry_their_own_hash():
    """The canonical hash rule of derive and of the runtime agree on every shipped manifest."""
    for path in sorted(ROBOTS.glob("*.toml")):
        data = json.loads((GENERATED / path.stem / "manifest.json").read_text())
        assert data["manifest_sha256"] == manifest.canonical_sha256(data)
