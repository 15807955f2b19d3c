"""The results folder of a study: rows written atomically, read back, merged.

Layout (``OUT`` is ``out/sweep/<study name>/`` unless told otherwise)::

    OUT/study.json           the study as run (its fingerprint, axes, fixed settings)
    OUT/parts/part-*.csv     one file per finished batch, each written whole (temp file + os.replace)
    OUT/results.csv          every finished row, in variant order (rewritten whole as parts arrive)
    OUT/summary.md, OUT/*.png   the report (``report.write_report``)

The parts are what a resumed study trusts: a row is finished when its part file exists, and an interrupted
write leaves only a temp file, which is ignored (and removed by the next run). One run per results folder at a
time. Values in the files are as
Python writes them (floats by ``repr``: they read back bit for bit); ``read_rows`` turns them back into
numbers, booleans and strings.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ..core.files import write_bytes, write_text

__all__ = ["HEAD", "TAIL", "cell", "columns", "merge", "parse_cell", "parse_value", "read_parts", "read_rows",
           "remove_unfinished", "write_bytes", "write_csv", "write_json", "write_text"]

HEAD = ("variant", "key", "status", "reason")
TAIL = ("error", "eval_s", "cpu_s", "worker")
PARTS = "parts"


def write_json(path: Path, data: Any) -> None:
    write_text(path, json.dumps(data, indent=1, ensure_ascii=False, default=_json_default) + "\n")


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")


def columns(rows: Iterable[dict[str, Any]], axes: Sequence[str] = ()) -> list[str]:
    """The header for ``rows``: ``HEAD``, the axes, every other field in first-seen order, ``TAIL``."""
    seen = dict.fromkeys([*HEAD, *axes])
    for row in rows:
        seen.update(dict.fromkeys(k for k in row if k not in TAIL))
    return [*seen, *TAIL]


def cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else repr(value))
    return str(value)


def to_csv(rows: Sequence[dict[str, Any]], axes: Sequence[str] = ()) -> str:
    header = columns(rows, axes)
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([cell(row.get(k)) for k in header])
    return stream.getvalue()


def write_csv(path: Path, rows: Sequence[dict[str, Any]], axes: Sequence[str] = ()) -> None:
    """``rows`` as CSV at ``path``, atomically."""
    write_text(path, to_csv(rows, axes))


def parse_value(text: str) -> Any:
    """A CSV cell back as Python data: "" -> None, True/False, int, float, else the string."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


# Columns that are text whatever they look like: a variant key is 16 hex digits, all decimal ones now and then
# (read back as an int, it matched no variant and the resumed study ran that variant again).
TEXT_COLUMNS = frozenset({"key", "status", "reason", "error", "worker", "rates_hz", "sim_status"})


def parse_cell(column: str, text: str) -> Any:
    """The cell ``text`` of ``column`` back as Python data: ``parse_value``, but ``TEXT_COLUMNS`` stay text."""
    if column in TEXT_COLUMNS:
        return text or None
    return parse_value(text)


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of one CSV file, values parsed (``parse_cell``)."""
    with path.open(newline="", encoding="utf-8") as stream:
        return [{k: parse_cell(k, v) for k, v in row.items()} for row in csv.DictReader(stream)]


def read_parts(out: Path) -> list[dict[str, Any]]:
    """Every finished row under ``out/parts`` (only whole part files: a temp file is a write under way, or one
    that never finished)."""
    folder = out / PARTS
    if not folder.is_dir():
        return []
    rows: list[dict[str, Any]] = []
    for path in sorted(folder.glob("part-*.csv")):
        rows += read_rows(path)
    return rows


def remove_unfinished(out: Path) -> int:
    """Remove the temp files that interrupted writes left under ``out`` (their batches were not finished
    either); returns how many. Only for a run that owns ``out`` (one run per results folder at a time)."""
    count = 0
    for folder in (out, out / PARTS):
        if folder.is_dir():
            for path in folder.glob(".*.tmp"):
                path.unlink(missing_ok=True)
                count += 1
    return count


def merge(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per key (the last one seen), in variant order."""
    by_key = {row["key"]: row for row in rows}
    return sorted(by_key.values(), key=lambda r: (r.get("variant") is None, r.get("variant") or 0))


def part_path(out: Path, rows: Sequence[dict[str, Any]]) -> Path:
    first = min(int(r["variant"]) for r in rows)
    return out / PARTS / f"part-{first:07d}-{rows[0]['key'][:8]}.csv"
