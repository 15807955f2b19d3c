"""Fuzzing the runtime's file readers: control files (sim.load_control), seam files (seams.loads) and motor
catalogues (motors.load_catalogue), plus ControlConfigs made in Python (sim.validate_config).

Inputs are structured mutations of the shipped files (any value replaced by a huge, tiny, non-finite, big-integer,
string, boolean, array or table value, or scaled by a power of ten; keys removed or added) and raw text edits of
them. The property: every input either loads, and then gives finite results (a pose, a sizing margin, a
simulation that is "ok" only with a finite state), or raises the module's own error whose message names the file
and, unless the file does not read as TOML at all, the field. Any other exception is an internal error: each test
counts them (they must be 0), prints its tally (``pytest -s``) and fails on the first, with Hypothesis's shrunk
example. Seeded (``derandomize``), bounded in examples and time.
"""

from __future__ import annotations

import copy
import datetime
import json
import math
import os
import re
import signal
import time
import tomllib
import traceback
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from armgen.runtime import load, motors, seams, sim
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

CONTROL_FILE = Path(sim.__file__).resolve().parent / "controls" / "welding7.toml"
SEAM_FILE = Path(seams.__file__).resolve().parent / "seams" / "default.toml"
CATALOGUE_FILE = Path(motors.__file__).resolve().parent / "catalogues" / "example_servos.toml"
HOME = np.radians([0.0, -30.0, 60.0, -30.0, 45.0, 30.0, 0.0])

# Examples per reader (~25 s for all of them on 2 cores); ARMGEN_FUZZ_SCALE=10 for a deeper hunt.
EXAMPLES = {k: max(1, round(v * float(os.environ.get("ARMGEN_FUZZ_SCALE", "1"))))
            for k, v in {"mutations": 300, "text": 150, "python": 300}.items()}
HANG_S = 10.0  # one input taking longer than this counts as a hang
# A field path in a message: seams[0].weave.amplitude, motors[1].gear_ratios[2], or a quoted key ("a b").
FIELD_PATH = r'(?:[A-Za-z0-9_\-\[\].]|"(?:[^"\\]|\\.)*")+'

FUZZ = settings(derandomize=True, database=None, deadline=None, print_blob=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.filter_too_much])


# ---------------------------------------------------------------------------
# Values and mutations

HOSTILE: list[Any] = [
    0, -0.0, 1, -1, 0.5, 1e308, -1e308, 1.7976931348623157e308, 1e300, 5e-324, -5e-324, 1e-300, 2.2e-308,
    math.inf, -math.inf, math.nan, 2**53, 2**63 - 1, -(2**63), 2**64, 10**30, -(10**30), 10**400, -(10**400),
    "", "x", "1e3", "nan", "inf", "5 mm", "é∂ß", "a" * 500, "\u0000", True, False,
    [], [0], [1, 2], [1, 2, 3], [1e300, 1e300, 1e300], [math.nan] * 3, [math.inf, 0, 0], [[1, 2, 3]], ["a", "b", "c"],
    [True] * 7, [1] * 7, [1e20] * 7, [-1] * 7, [{}], {}, {"a": 1}, {"pattern": "sine"},
    datetime.datetime(1979, 5, 27, 7, 32), datetime.date(2020, 1, 1), datetime.time(7, 32),
]
_SCALARS = st.one_of(
    st.sampled_from(HOSTILE),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.text(st.characters(blacklist_categories=("Cs",)), max_size=12),
    st.booleans(),
)
VALUES = st.recursive(_SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                        st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=8)


def _slots(data: Any) -> Iterator[tuple[Any, Any]]:
    """Every (container, key or index) in nested TOML data, depth first."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield data, key
            yield from _slots(value)
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield data, i
            yield from _slots(value)


def _scaled(value: Any, exponent: int) -> Any:
    """A number times 10^exponent (floats overflow to inf or underflow to 0, as a file could spell them)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value
    if isinstance(value, int) and exponent >= 0:
        return value * 10**exponent  # a big integer literal
    try:
        return float(value) * 10.0**exponent
    except OverflowError:
        return value


@st.composite
def mutated(draw: st.DrawFn, base: dict[str, Any], new_keys: list[str]) -> dict[str, Any]:
    """``base`` with 1 to 3 mutations: a value replaced or scaled, a key or item removed, a key added."""
    data = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        slots = list(_slots(data))
        op = draw(st.sampled_from(["replace", "replace", "scale", "scale", "delete", "add"]))
        if op == "add" or not slots:
            tables = [data] + [c[k] for c, k in slots if isinstance(c[k], dict)]
            table = draw(st.sampled_from(tables))
            key = draw(st.one_of(st.sampled_from(new_keys), st.text(max_size=8)))
            table[key] = copy.deepcopy(draw(VALUES))  # HOSTILE's lists are shared: never mutate them
            continue
        container, key = draw(st.sampled_from(slots))
        if op == "delete":
            del container[key]
        elif op == "scale":
            container[key] = _scaled(container[key], draw(st.integers(-330, 330)))
        else:
            container[key] = copy.deepcopy(draw(VALUES))
    return data


def _toml_value(value: Any) -> str:
    """One TOML value, inline (tables as inline tables)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)  # repr: inf, -inf, 1e+300, 5e-324
    if isinstance(value, str):
        return json.dumps(value)  # JSON's escapes are TOML basic-string escapes
    if isinstance(value, (datetime.datetime, datetime.date, datetime.time)):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(type(value))


def to_toml(data: dict[str, Any]) -> str:
    return "".join(f"{json.dumps(key)} = {_toml_value(value)}\n" for key, value in data.items())


def test_toml_writer_round_trips_the_shipped_files() -> None:
    for path in (CONTROL_FILE, SEAM_FILE, CATALOGUE_FILE):
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        assert tomllib.loads(to_toml(data)) == data


_TOML_BITS = ["[", "]", "{", "}", "=", ",", ".", '"', "'", "#", "\n", " ", "0", "9", "e", "+", "-", "_",
              "inf", "nan", "true", "[[seams]]", "[[motors]]", "1e400", "9" * 40, "\\u0000", "\udcff", "\x00", "é"]


@st.composite
def edited_text(draw: st.DrawFn, text: str) -> str:
    """The shipped text with 1 to 4 edits: a span deleted, TOML-ish fragments inserted, or both."""
    for _ in range(draw(st.integers(1, 4))):
        at = draw(st.integers(0, len(text)))
        cut = draw(st.integers(0, 12))
        insert = "".join(draw(st.lists(st.sampled_from(_TOML_BITS), max_size=4)))
        text = text[:at] + insert + text[at + cut:]
    return text


# ---------------------------------------------------------------------------
# The property and its tally


class Tally:
    """What the inputs of one fuzz test did: loaded, clean errors, internal errors, hangs."""

    def __init__(self, name: str) -> None:
        self.name, self.counts = name, Counter[str]()

    def run(self, check: Callable[[], None], error_type: type[Exception], source: str, *,
            field_required: bool = True) -> None:
        """``check()`` must return (loaded) or raise ``error_type`` naming ``source`` and a field."""
        self.counts["tried"] += 1
        start = time.monotonic()
        previous = signal.signal(signal.SIGALRM, _timeout)
        signal.setitimer(signal.ITIMER_REAL, HANG_S)
        try:
            check()
        except error_type as exc:
            message = str(exc)
            whole_file = re.match(rf"^{re.escape(source)}: (not valid TOML|not UTF-8 text)", message)
            named = re.match(rf"^{re.escape(source)}: {FIELD_PATH}: \S", message)
            if not (whole_file or named or (not field_required and message.startswith(f"{source}: "))):
                self.counts["unnamed"] += 1
                raise AssertionError(f"{self.name}: the error names no file and field: {message!r}") from exc
            self.counts["clean error"] += 1
        except _HangError:
            self.counts["hang"] += 1
            raise AssertionError(f"{self.name}: an input took over {HANG_S} s") from None
        except Exception as exc:
            self.counts["internal"] += 1
            raise AssertionError(f"{self.name}: internal {type(exc).__name__}: {exc}\n"
                                 f"{traceback.format_exc()}") from exc
        else:
            self.counts["loaded"] += 1
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
            self.counts["slowest ms"] = max(self.counts["slowest ms"], round(1e3 * (time.monotonic() - start)))

    def report(self) -> None:
        counts = dict(self.counts)
        print(f"\n{self.name}: {counts}")
        assert counts.get("internal", 0) == 0 and counts.get("hang", 0) == 0 and counts.get("unnamed", 0) == 0
        assert counts["tried"] > 0


class _HangError(Exception):
    pass


def _timeout(signum: int, frame: Any) -> None:
    raise _HangError


# ---------------------------------------------------------------------------
# Control files


@pytest.fixture(scope="module")
def robot() -> Any:
    return load("welding7", backend="c")


def _check_control(path: Path, robot: Any) -> None:
    """Load; then the robot-aware check; then, where cheap, a short run: "ok" only with a finite state."""
    config = sim.load_control(path)
    sim.validate_config(config, path.name, robot.dof)
    physics = config.physics_rate or config.control_rate
    if round(physics / config.control_rate) > 50:
        return  # valid, but each control step would be up to 10^6 physics steps: too slow to fuzz
    steps = 5
    q = np.tile(HOME, (steps, 1))
    try:
        result = sim.simulate(robot, config, q, np.zeros_like(q), np.zeros_like(q))
    except sim.SimulationError as exc:
        assert exc.result.status in ("diverged", "limit")
        return
    arrays = (result.q, result.qd, result.q_est, result.qd_est, result.tau)
    # "saturated": ran to the end with a torque clipped or a velocity limit reached (issue 15's honest status)
    assert result.status in ("ok", "saturated") and all(np.all(np.isfinite(a)) for a in arrays), \
        "ran to the end with a non-finite state"


CONTROL_BASE = tomllib.loads(CONTROL_FILE.read_text(encoding="utf-8"))
CONTROL_KEYS = [*sim.ControlConfig.__dataclass_fields__, "kp", "ki", "kd", "Kp", "controler"]


def test_fuzz_control_file_mutations(tmp_path_factory: pytest.TempPathFactory, robot: Any) -> None:
    folder = tmp_path_factory.mktemp("fuzz-control")
    tally = Tally("control file mutations")

    @settings(FUZZ, max_examples=EXAMPLES["mutations"])
    @given(mutated(CONTROL_BASE, CONTROL_KEYS))
    def check(data: dict[str, Any]) -> None:
        path = folder / "ctrl.toml"
        path.write_text(to_toml(data), encoding="utf-8")
        tally.run(lambda: _check_control(path, robot), sim.ControlError, "ctrl.toml")

    check()
    tally.report()


def test_fuzz_control_file_text(tmp_path_factory: pytest.TempPathFactory, robot: Any) -> None:
    folder = tmp_path_factory.mktemp("fuzz-control-text")
    tally = Tally("control file text")
    text = CONTROL_FILE.read_text(encoding="utf-8")

    @settings(FUZZ, max_examples=EXAMPLES["text"])
    @given(edited_text(text))
    def check(edited: str) -> None:
        path = folder / "ctrl.toml"
        path.write_bytes(edited.encode("utf-8", "surrogateescape"))
        tally.run(lambda: _check_control(path, robot), sim.ControlError, "ctrl.toml")

    check()
    tally.report()


def test_fuzz_control_config_made_in_python(robot: Any) -> None:
    """Any value in any ControlConfig field: validate_config (and simulate, which runs it) raise ControlError."""
    tally = Tally("ControlConfig fields")
    names = list(sim.ControlConfig.__dataclass_fields__)
    numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**30), 10**30))
    arrays = st.one_of(st.lists(numbers, max_size=8).map(tuple), st.lists(numbers, max_size=8).map(np.array),
                       st.just(np.zeros((2, 7))), st.just("abcdefg"))

    @settings(FUZZ, max_examples=EXAMPLES["python"])
    @given(st.dictionaries(st.sampled_from(names), st.one_of(VALUES, numbers, arrays), min_size=1, max_size=3))
    def check(changes: dict[str, Any]) -> None:
        config = sim.ControlConfig(**changes)

        def run() -> None:
            sim.validate_config(config, "ControlConfig", robot.dof)

        tally.run(run, sim.ControlError, "ControlConfig")

    check()
    tally.report()


# ---------------------------------------------------------------------------
# Seam files


def _check_seams(text: str) -> None:
    """Load; every loaded seam's poses along it (and its moves) are finite rigid transforms."""
    for seam in seams.loads(text, "seam.toml"):
        s = np.linspace(0.0, seam.length, 7)
        pose = seam.pose(s)
        assert np.all(np.isfinite(pose)), f"non-finite pose on {seam.name!r}"
        rot = pose[:, :3, :3]
        np.testing.assert_allclose(rot @ np.swapaxes(rot, 1, 2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-9)
        for piece in range(len(seam.pieces)):
            position, rotation, _, _ = seam.piece_samples(piece, [0.0, seam.pieces[piece].length])
            assert np.all(np.isfinite(position)) and np.all(np.isfinite(rotation))
        assert math.isfinite(seam.length) and seam.length > 0
        assert all(math.isfinite(seam.weave_frequency(k)) for k in range(len(seam.pieces)))


SEAM_BASE = tomllib.loads(SEAM_FILE.read_text(encoding="utf-8"))
SEAM_KEYS = ["frame", "xyz", "rpy", "center", "radius", "start_angle", "end_angle", "reference", "direction",
             "start", "end", "kind", "blend", "pattern", "points", "weave", "approach", "retract"]


def test_fuzz_seam_file_mutations() -> None:
    tally = Tally("seam file mutations")
    kinds = [dict(SEAM_BASE)]
    # The other kinds as bases too, so mutations reach their fields (centre, radius, angles, frame).
    for extra in ({"kind": "line", "start": [900.0, -80.0, 400.0], "end": [980.0, 30.0, 400.0]},
                  {"kind": "arc", "center": [900.0, 0.0, 400.0], "radius": 60.0, "start_angle": -90.0,
                   "end_angle": 90.0},
                  {"kind": "circle", "points": [[900.0, 0.0, 400.0], [950.0, 50.0, 400.0], [1000.0, 0.0, 400.0]]}):
        seam = {k: v for k, v in SEAM_BASE["seams"][0].items() if k not in ("points", "kind")} | extra
        kinds.append({"frame": {"xyz": [0.0, 0.0, 0.0], "rpy": [0.0, 0.0, 10.0]}, "seams": [seam]})

    @settings(FUZZ, max_examples=EXAMPLES["mutations"])
    @given(st.sampled_from(kinds).flatmap(lambda base: mutated(base, SEAM_KEYS)))
    def check(data: dict[str, Any]) -> None:
        tally.run(lambda: _check_seams(to_toml(data)), seams.SeamError, "seam.toml")

    check()
    tally.report()


def test_fuzz_seam_file_text() -> None:
    tally = Tally("seam file text")
    text = SEAM_FILE.read_text(encoding="utf-8")

    @settings(FUZZ, max_examples=EXAMPLES["text"])
    @given(edited_text(text))
    def check(edited: str) -> None:
        tally.run(lambda: _check_seams(edited), seams.SeamError, "seam.toml")

    check()
    tally.report()


# ---------------------------------------------------------------------------
# Motor catalogues


def _check_catalogue(path: Path) -> None:
    """Load; every motor and ratio sizes a small trajectory to finite margins."""
    catalogue = motors.load_catalogue(path)
    t = np.linspace(0.0, 1.0, 5)
    tau, qd, qdd = np.array([0.0, 5.0, -20.0, 3.0, 0.0]), np.array([0.0, 1.0, 2.0, 1.0, 0.0]), np.full(5, 2.0)
    for motor in catalogue:
        for ratio in motor.gear_ratios:
            c = motors.evaluate(motor, ratio, t, tau, qd, qdd)
            values = (c.peak_torque, c.rms_torque, c.peak_speed, c.rms_margin, c.peak_margin, c.speed_margin)
            assert all(math.isfinite(v) for v in values), f"non-finite sizing of {motor.name} x {ratio}"
        assert math.isfinite(motor.max_speed_rpm) and motor.max_speed > 0


CATALOGUE_BASE = tomllib.loads(CATALOGUE_FILE.read_text(encoding="utf-8"))
CATALOGUE_KEYS = ["description", "motors", "name", "notes", "rated_torque", "peak_torque", "max_speed",
                  "rotor_inertia", "gear_ratios", "gearbox_efficiency", "mass"]


def test_fuzz_catalogue_mutations(tmp_path_factory: pytest.TempPathFactory) -> None:
    folder = tmp_path_factory.mktemp("fuzz-catalogue")
    tally = Tally("catalogue mutations")

    @settings(FUZZ, max_examples=EXAMPLES["mutations"])
    @given(mutated(CATALOGUE_BASE, CATALOGUE_KEYS))
    def check(data: dict[str, Any]) -> None:
        path = folder / "cat.toml"
        path.write_text(to_toml(data), encoding="utf-8")
        tally.run(lambda: _check_catalogue(path), motors.CatalogueError, "cat.toml")

    check()
    tally.report()


def test_fuzz_catalogue_text(tmp_path_factory: pytest.TempPathFactory) -> None:
    folder = tmp_path_factory.mktemp("fuzz-catalogue-text")
    tally = Tally("catalogue text")
    text = CATALOGUE_FILE.read_text(encoding="utf-8")

    @settings(FUZZ, max_examples=EXAMPLES["text"])
    @given(edited_text(text))
    def check(edited: str) -> None:
        path = folder / "cat.toml"
        path.write_bytes(edited.encode("utf-8", "surrogateescape"))
        tally.run(lambda: _check_catalogue(path), motors.CatalogueError, "cat.toml")

    check()
    tally.report()
