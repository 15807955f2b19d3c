"""Fuzz the model reader (issue 12): hostile TOML data, text and bytes, and hostile builder calls.

The property, for every input: it either gives a ``RobotModel`` whose every number is finite (unset joint
limits excepted: they are ±inf by design) and that validates again, or raises ``ModelError`` whose message
names the file and a field path. Any other exception is an internal error and fails the test (Hypothesis
then shrinks it to a minimal input); an input that runs longer than ``HANG_S`` counts as a hang and fails too.

Seeded (``derandomize=True``) and bounded: the four properties try ``sum(EXAMPLES.values())`` inputs in
roughly 15 s on a 2-core machine. ``test_fuzz_counts`` prints what they saw.
"""

from __future__ import annotations

import copy
import dataclasses
import datetime
import json
import math
import re
import signal
import tomllib
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from armgen.derive.model import (
    Box,
    Drive,
    Inertial,
    Limits,
    ModelError,
    RobotBuilder,
    RobotModel,
    load_model,
    parse_model,
    validate,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

# A valid model that uses every field of the format; each fuzz input starts from it.
VALID = """\
name = "arm"
description = "fuzz base model"
gravity = [0.0, 0.0, -9.81]
dh_convention = "standard"
base = { xyz = [0.1, -0.05, 0.0], rpy = [0.0, 0.0, 30.0] }
tool = { xyz = [0.0, 0.0, 0.06], rpy = [0.0, 90.0, 0.0] }
elementary = [
  { op = "Tz", value = 0.1 }, { op = "Rz", joint = 1 }, { op = "Tx", value = 0.5 },
  { op = "Rz", joint = 2 }, { op = "Tz", joint = 3 }, { op = "Rx", value = 90.0 }, { op = "Rz", joint = 4 },
]

[[joints]]
name = "shoulder"
type = "revolute"
a = 0.5
alpha = 0.0
d = 0.1
offset = 10.0
limits = { position = [-170.0, 170.0], velocity = 180.0, effort = 400.0 }
link = { box = { size = [0.5, 0.1, 0.1], center = [-0.25, 0.0, 0.0], density = 2700.0 } }
drive = { rotor_inertia = 1e-4, gear_ratio = 100.0, viscous = 0.5, coulomb = 1.0 }

[[joints]]
name = "elbow"
type = "revolute"
a = 0.3
alpha = 90.0
d = 0.0
link = { mass = 4.2, com = [-0.12, 0.0, 0.05], inertia = { ixx = 0.004, iyy = 0.028, izz = 0.027, ixz = 0.0015 } }

[[joints]]
name = "quill"
type = "prismatic"
a = 0.0
alpha = 0.0
d = 0.0
offset = 0.05
theta = 0.0
limits = { position = [0.0, 0.2], velocity = 1.1, effort = 150.0 }
drive = { gear_ratio = 2000.0 }

[[joints]]
name = "wrist"
type = "revolute"
a = 0.0
alpha = 0.0
d = 0.02
"""
BASE: dict[str, Any] = tomllib.loads(VALID)
SOURCE = "fuzz.toml"
HANG_S = 5.0
TOP_FIELDS = {"name", "description", "gravity", "dh_convention", "base", "tool", "joints", "elementary", "model"}
LIMIT_FIELDS = {"position", "velocity", "effort"}  # ±inf there means "no limit"
EXAMPLES = {"data": 700, "text": 500, "bytes": 200, "builder": 400}
FUZZ = settings(derandomize=True, deadline=None, database=None, print_blob=False,
                suppress_health_check=list(HealthCheck))  # function-scoped tmp_path: the file is rewritten
COUNTS: Counter[str] = Counter()

# A field path as the messages write it: joints[0].link.box.size[2], or a quoted hostile key.
_SEGMENT = r'(?:[A-Za-z0-9_-]+|"(?:[^"\\]|\\.)*")'
_FIELD = re.compile(rf"^(?P<source>[^:]+): (?P<path>{_SEGMENT}(?:\.{_SEGMENT}|\[\d+\])*): \S")
_FILE_ERRORS = ("not valid TOML", "not UTF-8 text", "larger than")


class HangError(Exception):
    """An input ran longer than HANG_S."""


@contextmanager
def watchdog() -> Iterator[None]:
    def alarm(signum: int, frame: Any) -> None:
        raise HangError(f"an input ran longer than {HANG_S} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, HANG_S)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


_HOSTILE_SOURCE = re.compile(r'^(?:"(?:[^"\\]|\\.)*"|[^":]+): ')


def check_error(message: str, source: str | None, whole_file: bool = False) -> None:
    """A clean error names the source and a field path (or, for a file, says why it is no TOML).

    ``source`` None: the builder's hostile robot name, shown quoted (or as its type) in front.
    """
    if source is None:
        front = _HOSTILE_SOURCE.match(message)
        assert front is not None, message[:300]
        source, message = "builder", "builder: " + message[front.end():]
    assert message.startswith(f"{source}: "), message[:300]
    if whole_file and any(message.startswith(f"{source}: {why}") for why in _FILE_ERRORS):
        return
    match = _FIELD.match(message)
    assert match is not None and match["source"] == source, f"names no field path: {message[:300]}"
    root = re.split(r"[.\[]", match["path"], maxsplit=1)[0]
    assert root in TOP_FIELDS or "unknown field" in message, f"names no model field: {message[:300]}"
    assert len(message) < 2000, f"message of {len(message)} characters"


def check_model(model: RobotModel) -> None:
    """Every number finite (unset limits excepted), JSON-clean, hashable, and valid again."""
    def walk(value: Any, key: str) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(v, k)
        elif isinstance(value, (list, tuple)):
            for v in value:
                walk(v, key)
        elif isinstance(value, float):
            assert math.isfinite(value) or (math.isinf(value) and key in LIMIT_FIELDS), (key, value)

    assert isinstance(model, RobotModel)
    walk(dataclasses.asdict(model), "")
    for joint in model.joints:
        assert math.isfinite(joint.link.mass) and all(math.isfinite(v) for row in joint.link.inertia for v in row)
    json.dumps(model.to_dict(), allow_nan=False)
    assert len(model.sha256()) == 64
    validate(model, SOURCE)


def run(make: Callable[[], RobotModel], source: str, whole_file: bool = False) -> None:
    """One input through the property; internal exceptions and hangs propagate (and fail the test)."""
    try:
        with watchdog():
            model = make()
    except ModelError as exc:
        check_error(str(exc), source, whole_file)
        COUNTS["clean errors"] += 1
        return
    check_model(model)
    COUNTS["loaded"] += 1


# ---------------------------------------------------------------------------
# Hostile values

def _nested(depth: int) -> Any:
    value: Any = 1.0
    for _ in range(depth):
        value = [value]
    return value


SPECIAL_FLOATS = [math.inf, -math.inf, math.nan, -0.0, 0.0, 5e-324, -5e-324, 1e-310, 2.2250738585072014e-308,
                  1e-300, 1e300, 1e308, -1e308, 1.7976931348623157e308, 1e200, 1e199, 1e16, 1e4, 1001.0, 36000.0,
                  36000.0000001, 1e6, 1e7, 1e13, 1e-9, 1e-12, 1e-3, 9.99e-4, -1.0, 1.0]
SPECIAL_INTS = [0, 1, -1, 2, 5, 101, 1000, 1001, 10**7, 2**53 + 1, 2**63, -(2**63), 10**20, 10**308, 10**400,
                -(10**400)]
SPECIAL_STRINGS = ["", "\x00", "a\x00b", "arm", "int", "math", "stdio", "avxintrin", "_arm", "__init__", "7arm",
                   "Arm", "a" * 64, "a" * 65, "a" * 300, "x" * 100_000, "j 2", "*/ int x; /*", "\\", '"', "\n",
                   "\ud800", "é", "revolute", "prismatic", "modified", "Rz", "Tz", "nan", "1e400", "0.5",
                   "__import__('os').system('true')", "{{ x }}", "%s%n"]
leaf = st.one_of(
    st.sampled_from(SPECIAL_FLOATS), st.floats(), st.floats(-1e4, 1e4), st.sampled_from(SPECIAL_INTS),
    st.integers(), st.sampled_from(SPECIAL_STRINGS), st.text(max_size=10), st.booleans(),
    st.sampled_from([datetime.date(1979, 5, 27), datetime.datetime(1979, 5, 27, 7, 32), datetime.time(7, 32), None]),
)
hostile = st.recursive(
    leaf,
    lambda children: st.one_of(st.lists(children, max_size=7), st.dictionaries(st.text(max_size=6), children,
                                                                                max_size=4)),
    max_leaves=6,
) | st.sampled_from([  # large ones, made fresh for each input (the mutations change them in place)
    lambda: _nested(50), lambda: _nested(5000), lambda: [0.0] * 100_000, lambda: [{} for _ in range(101)],
    lambda: [{} for _ in range(1001)], lambda: {"": {}}, lambda: [[1.0, 2.0, 3.0] for _ in range(3)],
    lambda: 10**5000, lambda: 16**5000, lambda: [10**5000],  # beyond Python's int -> str limit
]).map(lambda make: make())


def paths(value: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every place in nested data (dict keys and list indices)."""
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from paths(v, (*prefix, i))


PLACES = [p for p in paths(BASE) if p]  # every field, table and array element of the valid model


def parent_of(data: Any, path: tuple[Any, ...]) -> Any:
    """The table or array holding ``path`` in ``data``, or None where an earlier change removed it."""
    for key in path:
        parent = data
        if isinstance(data, dict) and key in data:
            data = data[key]
        elif isinstance(data, list) and isinstance(key, int) and key < len(data):
            data = data[key]
        else:
            return None
    return parent


@st.composite
def mutated_models(draw: st.DrawFn) -> dict[str, Any]:
    """The valid model with one to four changes: a value replaced (hostile, or a plausible number so that
    some inputs load), a key deleted, an unknown key added, an array element dropped or duplicated."""
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from(PLACES))
        parent, key = parent_of(data, where), where[-1]
        if parent is None:
            continue
        action = draw(st.sampled_from(["hostile", "hostile", "number", "delete", "extra", "duplicate"]))
        if action == "hostile":
            parent[key] = draw(hostile)
        elif action == "number":
            parent[key] = draw(st.floats(-2e3, 2e3) | st.integers(-2000, 2000) | st.sampled_from(SPECIAL_FLOATS))
        elif action == "delete":
            del parent[key]
        elif action == "extra" and isinstance(parent, dict):
            parent[draw(st.text(max_size=8) | st.sampled_from(SPECIAL_STRINGS))] = draw(hostile)
        elif action == "duplicate" and isinstance(parent, list):
            parent.append(parent[key])  # shared, not copied: it may be nested 5,000 deep
    return data


@settings(FUZZ, max_examples=EXAMPLES["data"])
@given(data=mutated_models())
def test_fuzz_parsed_toml_data(data: dict[str, Any]) -> None:
    COUNTS["data inputs"] += 1
    run(lambda: parse_model(data, SOURCE), SOURCE)


# ---------------------------------------------------------------------------
# Raw text and bytes

HOSTILE_LITERALS = [
    "1e400", "-1e400", "1" + "0" * 400, "-1" + "0" * 400, "1" + "0" * 5000, "0x" + "f" * 5000, "0b1", "0o7", "nan",
    "+inf", "-inf", "-0.0", "-0", "5e-324", "1e-310", "true", "false", '"\\u0000"', '"' + "a" * 300 + '"',
    "[" * 3000 + "]" * 3000, "[" * 100 + "1" + "]" * 100, "{ a = 1 }", "{}", "[]", "[1, 2]", "[1, [2], {a=3}]",
    "1979-05-27T07:32:00Z", "07:32:00", "1979-05-27", "'''x\ny'''", '"""\n"""', "1_000", "1e308",
    "1.7976931348623157e308", '"revolute"', '"prismatic"', '"Ry"', "3", "0", "1.0e16",
]
HOSTILE_LINES = ["[[joints]]", "[joints]", "[base]", "[base.xyz]", "[[elementary]]", "x = 1", "name = 1",
                 'name = "b"', "a.b.c.d.e = 1", "joints = []", "= 1", "[", "\x00", "\ufeff", "a = 1\r", "# \x7f"]
TOML_CHARS = st.sampled_from([*"[]{}=,.\"'#\n \t-+_:0123456789eEinfatrux\\", "\x00", "é", "\ufeff"])


@st.composite
def mutated_texts(draw: st.DrawFn) -> str:
    lines = VALID.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        k = draw(st.integers(0, len(lines) - 1))
        action = draw(st.sampled_from(["value", "value", "line", "delete", "duplicate", "splice", "truncate"]))
        if action == "value" and " = " in lines[k]:
            lines[k] = lines[k].split(" = ", 1)[0] + " = " + draw(st.sampled_from(HOSTILE_LITERALS))
        elif action == "line":
            lines.insert(k, draw(st.sampled_from(HOSTILE_LINES)))
        elif action == "delete":
            del lines[k]
        elif action == "duplicate":
            lines.insert(k, lines[k])
        elif action == "splice":
            at = draw(st.integers(0, len(lines[k])))
            lines[k] = lines[k][:at] + draw(st.text(TOML_CHARS, max_size=12)) + lines[k][at:]
        elif action == "truncate":
            lines = [*lines[:k], lines[k][: draw(st.integers(0, len(lines[k])))]]
        if not lines:
            lines = [""]
    return "\n".join(lines) + "\n"


def _load_text(folder: Path, payload: bytes) -> None:
    path = folder / SOURCE
    path.write_bytes(payload)
    run(lambda: load_model(path), SOURCE, whole_file=True)


@settings(FUZZ, max_examples=EXAMPLES["text"])
@given(text=mutated_texts())
def test_fuzz_toml_text(tmp_path: Path, text: str) -> None:
    COUNTS["text inputs"] += 1
    _load_text(tmp_path, text.encode("utf-8"))


@settings(FUZZ, max_examples=EXAMPLES["bytes"])
@given(head=st.integers(0, len(VALID)), junk=st.binary(max_size=40))
def test_fuzz_bytes(tmp_path: Path, head: int, junk: bytes) -> None:
    COUNTS["byte inputs"] += 1
    raw = VALID.encode()
    _load_text(tmp_path, raw[:head] + junk + raw[head:])


# ---------------------------------------------------------------------------
# The Python builder

number_like = st.one_of(st.floats(-2.0, 2.0), leaf, st.sampled_from(SPECIAL_FLOATS))
vector = st.one_of(st.tuples(number_like, number_like, number_like), st.lists(number_like, max_size=4), leaf)
limits = st.builds(Limits, position=st.one_of(st.tuples(number_like, number_like), vector),
                   velocity=number_like, effort=number_like) | st.just(Limits())
box = st.builds(Box, size=vector, center=vector, density=number_like)
inertial = st.builds(Inertial, mass=number_like, com=vector,
                     inertia=st.one_of(st.tuples(vector, vector, vector), vector)) | st.just(Inertial())
drive = st.builds(Drive, rotor_inertia=number_like, gear_ratio=number_like, viscous=number_like,
                  coulomb=number_like) | st.just(Drive())
joint_kwargs = st.fixed_dictionaries(
    {"a": number_like, "alpha": number_like, "d": number_like},
    optional={"offset": number_like, "limits": limits, "link": st.one_of(box, inertial, leaf), "drive": drive,
              "name": st.sampled_from(SPECIAL_STRINGS) | st.text(max_size=8)},
)


@settings(FUZZ, max_examples=EXAMPLES["builder"])
@given(name=st.sampled_from(SPECIAL_STRINGS) | leaf, gravity=vector, pose=st.tuples(vector, vector),
       convention=st.sampled_from(["standard", "modified", "craig", ""]) | leaf,
       joints=st.lists(st.tuples(st.booleans(), joint_kwargs), max_size=4))
def test_fuzz_builder(name: Any, gravity: Any, pose: Any, convention: Any, joints: list[Any]) -> None:
    COUNTS["builder inputs"] += 1
    plain = isinstance(name, str) and 0 < len(name) <= 64 and name.isprintable() and ":" not in name
    source = name if plain else None

    def make() -> RobotModel:
        builder = RobotBuilder(name, gravity=gravity, convention=convention)
        builder.base(*pose).tool(*pose)
        for prismatic, kwargs in joints:
            (builder.prismatic if prismatic else builder.revolute)(**kwargs)
        return builder.build()

    try:
        with watchdog():
            model = make()
    except ModelError as exc:
        message = str(exc)
        check_error(message, source)
        COUNTS["clean errors"] += 1
        return
    check_model(model)
    COUNTS["loaded"] += 1


def test_fuzz_counts() -> None:
    """Runs last in this file: what the properties above saw (shown with ``pytest -s`` or on failure)."""
    if not COUNTS:
        pytest.skip("run with the fuzz tests above")
    inputs = sum(v for k, v in COUNTS.items() if k.endswith("inputs"))
    print(f"\nmodel reader fuzz: {inputs} inputs, {COUNTS['loaded']} loaded, {COUNTS['clean errors']} clean "
          f"errors, 0 internal exceptions, 0 hangs ({dict(COUNTS)})")
    assert COUNTS["loaded"] + COUNTS["clean errors"] == inputs
    assert COUNTS["loaded"] > 0 and COUNTS["clean errors"] > 0
