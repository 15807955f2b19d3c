"""The one TOML reader: every input file's errors are InputError subclasses with one format and one set of
attributes (source, field, expected, got), and a file that does not read fails the same way in every reader."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from armgen.derive.model import ModelError, load_model
from armgen.runtime import sim
from armgen.runtime.core.tomlfile import InputError
from armgen.runtime.welding import motors, seams

MODEL = """name = "arm"
[[joints]]
type = "revolute"
a = {a}
alpha = 0.0
d = 0.0
"""
SEAM = """[[seams]]
kind = "line"
start = [900, 0, 400]
end = [950, 0, 400]
speed = {speed}
"""
CATALOGUE = """[[motors]]
name = "M"
rated_torque = {rated}
peak_torque = 3.0
max_speed = 3000
rotor_inertia = 1e-5
gear_ratios = [50]
"""

# (reader, its error class, the kind of file in messages, a file with one bad number, its field, expected, got)
READERS: list[tuple[Callable[[Path], Any], type[InputError], str, str, str, str, Any]] = [
    (load_model, ModelError, "model", MODEL.format(a='"0.5"'), "joints[0].a", "a number [m]", "0.5"),
    (sim.load_control, sim.ControlError, "control", "bandwidth = nan\n", "bandwidth", "a finite number [Hz]",
     math.nan),
    (seams.load, seams.SeamError, "seam", SEAM.format(speed="1e300"), "seams[0].speed",
     "a finite number [mm/s] in a sane range (|x| <= 100000)", 1e300),
    (motors.load_catalogue, motors.CatalogueError, "catalogue", CATALOGUE.format(rated="true"),
     "motors[0].rated_torque", "a number [N·m]", True),
]
IDS = [r[2] for r in READERS]


@pytest.mark.parametrize(("read", "error", "kind", "text", "field", "expected", "got"), READERS, ids=IDS)
def test_field_errors_are_input_errors_with_one_format(tmp_path: Path, read, error, kind, text, field, expected,
                                                       got) -> None:
    path = tmp_path / "in.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(error) as info:
        read(path)
    e = info.value
    assert isinstance(e, InputError) and isinstance(e, ValueError)
    assert (e.source, e.field) == ("in.toml", field)
    assert e.expected == expected
    assert e.got == got or (isinstance(got, float) and math.isnan(got) and math.isnan(e.got))
    assert str(e) == f"in.toml: {field}: {e.detail}"
    assert e.detail.startswith(f"expected {e.expected}, got ")


@pytest.mark.parametrize(("read", "error", "kind"), [r[:3] for r in READERS], ids=IDS)
def test_files_that_do_not_read_fail_alike_in_every_reader(tmp_path: Path, read, error, kind: str) -> None:
    cases: list[tuple[Path, str]] = [
        (tmp_path / "none.toml", rf"^{re.escape(str(tmp_path))}/none\.toml: no such {kind} file$"),
        (tmp_path, rf"^{re.escape(str(tmp_path))}: is a folder, expected a {kind} file \(TOML\)$"),
    ]
    for name, content, message in (
            ("bin.toml", b"a = \xff\n", r"^bin\.toml: not UTF-8 text \(invalid start byte at byte 4\)$"),
            ("big.toml", b"# " + b"x" * (1 << 20) + b"\n",
             rf"^big\.toml: larger than 1024 KiB; a {kind} file is a few kB"),
            ("bad.toml", b"a = \n", r"^bad\.toml: not valid TOML: "),
            ("deep.toml", b"a = " + b"[" * 2000 + b"]" * 2000 + b"\n",
             r"^deep\.toml: not valid TOML: arrays or tables nested too deeply$"),
            ("int.toml", b"a = " + b"9" * 5000 + b"\n", r"^int\.toml: not valid TOML: an integer literal of more than"),
    ):
        (tmp_path / name).write_bytes(content)
        cases.append((tmp_path / name, message))
    for path, message in cases:
        with pytest.raises(error, match=message) as info:
            read(path)
        assert isinstance(info.value, InputError) and info.value.field is None, message
