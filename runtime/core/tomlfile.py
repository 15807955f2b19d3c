"""The one reader of TOML input files (model, control, seam and motor catalogue files) and their one error format.

Every failure is an ``InputError`` (a ValueError; each kind of file has its own subclass: ModelError,
ControlError, SeamError, CatalogueError) whose message is ::

    <file>: <field.path>: expected <what>, got <value>

and whose attributes are the same four parts (``source``, ``field``, ``expected``, ``got``). A file that does not
read at all (missing, a folder, too large, not UTF-8, not TOML) names no field: ``<file>: <why>``.

Fields are declared where they are read: ``Table.number(key, Number(unit, bound, ...), default)``,
``Table.vector``, ``Table.string(key, choices, default)``, ``Table.sub``, ``Table.tables``; a missing key without
a default is an error, and ``Table.check_keys`` refuses unknown ones. Nothing in a file is ever evaluated.

Standard library only (derive imports it too, and the runtime's readers must not pull numpy's heavier parts).
"""

from __future__ import annotations

import json
import math
import numbers
import reprlib
import sys
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Self, TypeVar

__all__ = ["REQUIRED", "InputError", "Number", "Problem", "Table", "key_text", "number_problem", "parse_text", "read",
           "show"]

# Every input file is a few kB (a 100-joint model ~40 kB, a seam of a thousand points ~30 kB); a megabyte is no
# input file, and reading it whole would let a mistaken path (a log, an image) fill memory first.
MAX_FILE_BYTES = 1 << 20


class _Nothing:
    def __repr__(self) -> str:
        return "<nothing>"


NOTHING: Any = _Nothing()  # "no value was given" (``got``), distinct from None
REQUIRED: Any = _Nothing()  # "no default: the field must be there"


class InputError(ValueError):
    """Bad input: the message is ``source: field: expected X, got Y`` and the four parts are attributes.

    ``InputError(source, field, expected, got)`` writes that message; ``detail=`` replaces the part after the
    field when the sentence reads better another way ("missing; expected ...", "unknown field; ..."); with
    ``field`` None the message is ``source: detail`` (a file that does not read). A lone argument is taken as
    the whole message (the older ``ModelError("text")`` form), with ``source`` the part before the first colon.
    """

    def __init__(self, source: str, field: str | None = None, expected: str = "", got: Any = NOTHING, *,
                 detail: str | None = None) -> None:
        if field is None and not expected and detail is None:  # InputError("whole message")
            message, source = source, source.split(": ", 1)[0]
        else:
            if detail is None:
                detail = f"expected {expected}" + ("" if got is NOTHING else f", got {show(got)}")
            message = f"{source}: {field}: {detail}" if field else f"{source}: {detail}"
        super().__init__(message)
        self.source, self.field, self.expected, self.got, self.detail = source, field, expected, got, detail


E = TypeVar("E", bound=InputError)

_SHOW = reprlib.Repr()
_SHOW.maxstring = _SHOW.maxother = 60
_SHOW.maxlong = 40  # integers up to 128 bits cut to 40 characters (longer ones: their digit count)
_SHOW.maxlevel = 3  # deeply nested arrays are shown as [[[...]]] (repr would recurse without bound)


def show(value: Any) -> str:
    """A value as a file would spell it (true, "text", [1, 2]), short and safe for any value: a 5,000-digit
    integer, an array nested 10,000 deep, a megabyte string, a numpy array."""
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):  # numpy arrays and scalars
        value = value.tolist()
    if isinstance(value, str):
        return json.dumps(value if len(value) <= 60 else value[:57] + "...", ensure_ascii=False)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, int) and value.bit_length() > 128:
        return f"an integer of {_digits(value)} digits"
    if isinstance(value, (list, tuple)) and len(value) <= 8 and all(isinstance(v, (str, bool)) for v in value):
        text = "[" + ", ".join(show(v) for v in value) + "]"  # ["a", true], not ['a', True]
    else:
        try:
            text = _SHOW.repr(value)
        except (ValueError, RecursionError):  # e.g. an array holding a 5,000-digit integer (int -> str limit)
            text = f"a {type(value).__name__}"
    return text if len(text) < 60 else text[:57] + "..."


def _digits(value: int) -> str:
    """The decimal digit count of an integer, without str() where Python refuses it (beyond 4,300 digits)."""
    estimate = int(abs(value).bit_length() * math.log10(2)) + 1
    limit = sys.get_int_max_str_digits()
    return str(len(str(abs(value)))) if not limit or estimate < limit else f"~{estimate}"


def key_text(key: Any) -> str:
    """A table key for a field path: bare when TOML could write it bare, else quoted and cut short."""
    text = str(key)
    if text and len(text) <= 60 and text.isascii() and all(ch.isalnum() or ch in "_-" for ch in text):
        return text
    return show(text)


@dataclass(frozen=True)
class Number:
    """The declaration of a numeric field: its unit in the file, the sane magnitude ``|x| <= bound`` and an
    optional range ``low``..``high`` (``low_open``: ``low`` itself excluded).

    ``scale`` converts the file's unit to ``si_unit`` (the caller converts; ``si()`` gives the declaration in
    SI units). A subnormal value is refused (it has lost precision and its reciprocal overflows) unless the
    range already excludes it or ``allow_subnormal``.
    """

    unit: str
    bound: float = math.inf
    si_unit: str = ""
    scale: float = 1.0
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    allow_subnormal: bool = False

    def si(self) -> Number:
        """The same declaration in SI units (for values made in Python)."""
        s = self.scale
        return Number(self.si_unit or self.unit, self.bound * s, "", 1.0, None if self.low is None else self.low * s,
                      None if self.high is None else self.high * s, self.low_open, self.allow_subnormal)

    def range_text(self) -> str:
        lo, hi = self.low, self.high
        if lo == 0 and hi is None:
            return f"a positive number [{self.unit}]" if self.low_open else f"a number >= 0 [{self.unit}]"
        if hi is None:
            return f"a number {'>' if self.low_open else '>='} {lo:g} [{self.unit}]"
        if lo is None:
            return f"a number <= {hi:g} [{self.unit}]"
        return f"a number in {'(' if self.low_open else '['}{lo:g}, {hi:g}] [{self.unit}]"


class Problem(NamedTuple):
    """Why a value is not admissible: what was expected, the value, and the sentence ``expected ..., got ...``."""

    expected: str
    got: Any
    text: str


def number_problem(value: Any, spec: Number) -> Problem | None:
    """Why ``value`` is not an admissible ``spec`` number, or None.

    Type, then finiteness, then the sane magnitude, then the range: the first that fails is the message.
    Integers are compared exactly, so a 400-digit literal is a range error here, not an OverflowError.
    """
    def problem(expected: str, shown: str) -> Problem:
        return Problem(expected, value, f"expected {expected}, got {shown}")

    unit = spec.unit
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return problem(f"a number [{unit}]", show(value))
    sane = f"a finite number [{unit}] in a sane range (|x| <= {spec.bound:g})"
    if isinstance(value, numbers.Integral) and abs(int(value)) > spec.bound:
        return problem(sane, show(int(value)))
    try:
        x = float(value)
    except (OverflowError, ValueError):
        return problem(f"a finite number [{unit}]", show(value))
    if not math.isfinite(x):
        return problem(f"a finite number [{unit}]", str(x))
    if abs(x) > spec.bound:
        return problem(sane, f"{x:g}")
    below = spec.low is not None and (x <= spec.low if spec.low_open else x < spec.low)
    if below or (spec.high is not None and x > spec.high):
        return problem(spec.range_text(), f"{x:g}")
    if not spec.allow_subnormal and x != 0.0 and abs(x) < sys.float_info.min:
        return problem(f"0 or a normal number [{unit}] (|x| >= {sys.float_info.min:g})", f"{x:g} (subnormal)")
    return None


def parse_text(text: str, source: str, error: type[E]) -> dict[str, Any]:
    """TOML text as data; every way it can fail to parse is an ``error`` naming ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(source, detail=f"not valid TOML: {exc}") from None
    except RecursionError:
        raise error(source, detail="not valid TOML: arrays or tables nested too deeply") from None
    except ValueError:  # an integer literal beyond Python's int/str conversion limit
        raise error(source, detail=f"not valid TOML: an integer literal of more than "
                                   f"{sys.get_int_max_str_digits()} digits") from None


def read(path: str | Path, kind: str, error: type[E]) -> tuple[dict[str, Any], str]:
    """Read a ``kind`` file ("model", "control", ...): (its data, its name for messages).

    Raises ``error``: no such file, a folder, unreadable, larger than MAX_FILE_BYTES, not UTF-8, not TOML.
    """
    path = Path(path)
    source = path.name
    try:
        with path.open("rb") as stream:
            raw = stream.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise error(str(path), detail=f"no such {kind} file") from None
    except IsADirectoryError:
        raise error(str(path), detail=f"is a folder, expected a {kind} file (TOML)") from None
    except OSError as exc:  # no permission, ...
        raise error(str(path), detail=f"cannot read the {kind} file: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise error(source, detail=f"larger than {MAX_FILE_BYTES // 1024} KiB; a {kind} file is a few kB of TOML")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(source, detail=f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return parse_text(text, source, error), source


class Table:
    """Typed access to one TOML table; every error is an ``error`` naming ``source`` and the field path."""

    def __init__(self, source: str, path: str, table: Mapping[str, Any], error: type[InputError] = InputError) -> None:
        if not isinstance(table, Mapping):
            raise error(source, path or None, "a table", table) if path else \
                error(source, detail=f"expected a table of fields, got {show(table)}")
        self.source, self.path, self.table, self.error_type = source, path, table, error

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path and key else (self.path or key)

    def error(self, key: str, detail: str) -> InputError:
        """An error at ``key`` (a key or a path below this table, "" for the table itself)."""
        return self.error_type(self.source, self.where(key), detail=detail)

    def fail(self, key: str, expected: str, got: Any = NOTHING) -> InputError:
        return self.error_type(self.source, self.where(key), expected, got)

    def check_keys(self, allowed: Sequence[str]) -> None:
        for key in self.table:
            if key not in allowed:
                raise self.error(key_text(key), f"unknown field; expected one of {', '.join(sorted(allowed))}")

    def has(self, key: str) -> bool:
        return key in self.table

    def number(self, key: str, spec: Number, default: Any = REQUIRED) -> float:
        if key not in self.table:
            if default is REQUIRED:
                raise self.error(key, f"missing; expected {_number_text(spec)}")
            return default
        return self.check_number(key, self.table[key], spec)

    def check_number(self, key: str, value: Any, spec: Number) -> float:
        problem = number_problem(value, spec)
        if problem:
            raise self.error_type(self.source, self.where(key), problem.expected, value, detail=problem.text)
        return float(value) + 0.0  # + 0.0: -0.0 becomes 0.0, so equal inputs are equal data (and hashes)

    def vector(self, key: str, length: int | None, spec: Number, default: Any = REQUIRED) -> tuple[float, ...]:
        """An array of ``length`` numbers (any length, also none, when ``length`` is None)."""
        count = "numbers" if length is None else f"{length} numbers"
        if key not in self.table:
            if default is REQUIRED:
                raise self.error(key, f"missing; expected {count} [{spec.unit}]")
            return default if default is None else tuple(default)
        value = self.table[key]
        if not isinstance(value, list) or (length is not None and len(value) != length):
            raise self.error(key, f"expected an array of {count} [{spec.unit}], got {show(value)}")
        return tuple(self.check_number(f"{key}[{k}]", v, spec) for k, v in enumerate(value))

    def string(self, key: str, choices: Sequence[str] | None = None, default: Any = REQUIRED,
               max_length: int | None = None) -> str:
        if key not in self.table:
            if default is REQUIRED:
                raise self.error(key, "missing; expected a string" + (
                    f", one of {', '.join(map(repr, choices))}" if choices else ""))
            return default
        value = self.table[key]
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {show(value)}")
        if choices is not None and value not in choices:
            shown = repr(value) if len(value) <= 60 else repr(value[:57]) + "..."
            raise self.error(key, f"expected one of {', '.join(repr(c) for c in choices)}, got {shown}")
        if max_length is not None and len(value) > max_length:
            raise self.error(key, f"expected a string of at most {max_length} characters, got {len(value)}")
        return value

    def sub(self, key: str) -> Self | None:
        """The table at ``key``, or None when there is none."""
        if key not in self.table:
            return None
        value = self.table[key]
        if not isinstance(value, dict):
            raise self.error(key, f"expected a table, got {show(value)}")
        return type(self)(self.source, self.where(key), value, self.error_type)

    def tables(self, key: str, most: int | None = None, required: bool = False) -> list[Self]:
        """The array of tables ``[[key]]``: at most ``most``; ``required``: at least one."""
        if key not in self.table:
            if required:
                raise self.error(key, f"missing; expected at least one [[{key}]] table")
            return []
        value = self.table[key]
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, f"expected an array of tables ([[{key}]]), got {show(value)}")
        if required and not value:
            raise self.error(key, f"expected at least one [[{key}]] table, got none")
        if most is not None and len(value) > most:
            raise self.error(key, f"expected at most {most} tables, got {len(value)}")
        return [type(self)(self.source, f"{self.where(key)}[{i}]", v, self.error_type) for i, v in enumerate(value)]


def _number_text(spec: Number) -> str:
    return f"a number [{spec.unit}]" if spec.low is None and spec.high is None else spec.range_text()
