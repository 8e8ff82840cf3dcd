"""``summary.csv``: writing it, and reading it back under the finite-value policy.

The columns are :class:`vo_eval.schema.SummaryRow`'s, in its order; columns a writer
adds beyond those follow in first-seen order. Cells (:func:`vo_eval.io.files.format_cell`):
NaN/None → empty field, booleans → ``true``/``false``, integers in decimal, floats as
Python's ``repr`` (the shortest string that reads back to the same double, so read →
write reproduces the file byte for byte), strings quoted by the csv module only when
needed. Lines end in ``\\n``.

Finite values: a number in ``summary.csv`` is finite or missing (an empty cell), and not
negative where the schema says it is a magnitude (``non_negative``). The ``nullable``
columns may be missing in a trial's row (a percentage below the evaluation floor, an RPE
without a pair spanning ``rpe_delta_s``); the ``vo_only`` ones (matches, fallbacks) are
missing in a row of another source (wheel odometry, an ``--estimate``) and required in a
row of a paper method; every other number of a trial that ran must be there (the
``failed`` placeholder row of a trial that did not run has only its name and note).
``inf``, ``-inf`` and ``nan`` written as text are never valid, and each (trial, method)
appears once: :func:`read_summary_csv` refuses anything else naming the file, line and
column, so no report, comparison or CI check is computed from it. It is the one reader:
``report``, ``compare`` and ``check`` (:func:`read_numbers`), ``--update-baseline`` and
the figures all read through it.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from vo_eval.errors import ReportError
from vo_eval.io.files import atomic_write_text, format_cell, is_missing
from vo_eval.paths import open_input, parse_float
from vo_eval.schema import (
    COLUMNS,
    FAILED,
    METHOD_ORDER,
    REQUIRED_COLUMNS,
    SUMMARY_COLUMNS,
    SummaryRow,
)

SUMMARY_CSV = "summary.csv"
SUMMARY_MD = "summary.md"
SUMMARY_JSON = "summary.json"
SUMMARY_TEX = "summary.tex"
RUN_JSON = "run.json"

_NULLABLE = sorted(c.name for c in COLUMNS.values() if c.nullable)

Row = SummaryRow | Mapping[str, object]


# --------------------------------------------------------------------------- writing


def _cells(row: Row) -> Mapping[str, object]:
    return row.cells() if isinstance(row, SummaryRow) else row


def _columns_of(rows: Sequence[Mapping[str, object]]) -> list[str]:
    columns = list(SUMMARY_COLUMNS)
    known = set(columns)
    for row in rows:
        for key in row:
            if key not in known:
                known.add(key)
                columns.append(key)
    return columns


def summary_csv_text(rows: Sequence[Row]) -> str:
    """The exact text :func:`write_summary_csv` writes."""
    cells = [_cells(r) for r in rows]
    columns = _columns_of(cells)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in cells:
        writer.writerow([format_cell(row.get(c)) for c in columns])
    return buf.getvalue()


def write_summary_csv(path: Path, rows: Sequence[Row]) -> None:
    """Write ``summary.csv`` atomically, columns in the schema's order.

    Args:
        path: target file.
        rows: one :class:`SummaryRow` (or mapping: a failed trial's placeholder, a test's
            hand-made row) per trial × method; missing keys become empty fields.
    """
    atomic_write_text(Path(path), summary_csv_text(rows))


# --------------------------------------------------------------------------- reading


def _parse_column(path: Path, name: str, raw: list[str]) -> pd.Series[Any]:
    def bad(i: int, what: str) -> ReportError:
        # Row numbers count the header as line 1, like a text editor.
        return ReportError(f"{path}: line {i + 2}, column {name!r}: {what}, got {raw[i]!r}")

    kind = COLUMNS[name].kind if name in COLUMNS else str
    if kind is int:
        ints: list[int | None] = []
        for i, s in enumerate(raw):
            if s == "":
                ints.append(None)
                continue
            try:
                n = int(s)
            except ValueError as exc:
                raise bad(i, "expected an integer") from exc
            if n < 0:
                raise bad(i, "expected an integer >= 0")
            ints.append(n)
        return pd.Series(ints, dtype="Int64", name=name)
    if kind is bool:
        bools: list[bool | None] = []
        for i, s in enumerate(raw):
            if s == "":
                bools.append(None)
            elif s == "true":
                bools.append(True)
            elif s == "false":
                bools.append(False)
            else:
                raise bad(i, "expected true or false")
        return pd.Series(bools, dtype="boolean", name=name)
    if kind is float:
        floats: list[float] = []
        for i, s in enumerate(raw):
            try:
                x = parse_float(s) if s != "" else math.nan
            except ValueError as exc:
                raise bad(i, "expected a number") from exc
            if s != "" and not math.isfinite(x):
                raise bad(i, "expected a finite number (an empty cell for n/a)")
            if x < 0 and COLUMNS[name].non_negative:
                raise bad(i, "expected a number >= 0")
            floats.append(x)
        return pd.Series(floats, dtype="float64", name=name)
    return pd.Series(raw, dtype=object, name=name)


def _check_rows(path: Path, df: pd.DataFrame) -> None:
    """Each (trial, method) once; a trial's row has every number the schema requires."""
    keys = list(zip(df["trial"], df["method"], strict=True))
    seen: dict[tuple[str, str], int] = {}
    for i, key in enumerate(keys):
        if key in seen:
            raise ReportError(
                f"{path}: line {i + 2}: trial {key[0]!r} method {key[1]!r} already on "
                f"line {seen[key] + 2}"
            )
        seen[key] = i
    # A string is never missing (an empty one is a value), so only numbers and flags count.
    required = [c for c in df.columns if c in COLUMNS and not COLUMNS[c].nullable]
    ran = (df["method"] != FAILED).to_numpy()
    vo_row = df["method"].isin(METHOD_ORDER).to_numpy()
    for name in required:
        needed = ran & vo_row if COLUMNS[name].vo_only else ran
        missing = np.flatnonzero(needed & df[name].isna().to_numpy())
        if missing.size:
            why = (
                f"a value is required in a row of a paper method ({', '.join(METHOD_ORDER)})"
                if COLUMNS[name].vo_only
                else f"a value is required (only {', '.join(_NULLABLE)} may be empty)"
            )
            raise ReportError(f"{path}: line {int(missing[0]) + 2}, column {name!r}: {why}")


def read_summary_csv(path: Path) -> pd.DataFrame:
    """Read a ``summary.csv`` into typed columns.

    Integers become nullable ``Int64``, booleans nullable ``boolean``, floats
    ``float64`` (empty → NaN), strings ``object`` (empty stays ``""``).

    Raises:
        ReportError: the file is missing, unreadable, has ragged rows, lacks a
            required column or holds a value of the wrong type.
    """
    path = Path(path)
    try:
        with open_input(path, "r", encoding="utf-8-sig", error=ReportError) as fh:  # a BOM
            text = fh.read()
    except FileNotFoundError as exc:
        raise ReportError(f"{path}: summary file not found") from exc
    except NotADirectoryError as exc:
        raise ReportError(f"{path.parent}: a file, not a results folder") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: cannot read summary: {exc}") from exc
    try:
        records = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise ReportError(f"{path}: not a valid CSV file: {exc}") from exc
    if not records or not records[0]:
        raise ReportError(f"{path}: empty summary file (no header)")
    header = records[0]
    if len(set(header)) != len(header):
        dup = next(c for c in header if header.count(c) > 1)
        raise ReportError(f"{path}: duplicate column {dup!r}")
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ReportError(f"{path}: missing column(s) {', '.join(map(repr, missing))}")
    body = records[1:]
    while body and not body[-1]:  # blank lines at the end (an editor's): no rows
        body.pop()
    for i, rec in enumerate(body):
        if len(rec) != len(header):
            raise ReportError(
                f"{path}: line {i + 2} has {len(rec)} fields, the header has {len(header)}"
            )
    data = {
        name: _parse_column(path, name, [rec[j] for rec in body]) for j, name in enumerate(header)
    }
    df = pd.DataFrame(data, columns=header)
    _check_rows(path, df)
    return df


@dataclass(frozen=True)
class SummaryNumbers:
    """What ``compare`` and ``check`` judge in a summary.

    Attributes:
        rows: each (trial, method) that ran → its values of the columns asked for, NaN
            where a cell is empty or the column absent.
        failed: each trial that failed (its ``failed`` placeholder row) → its error.
        truncated: the (trial, method) rows of a log cut short (``truncated`` true):
            their numbers cover only the part that was read.
    """

    rows: dict[tuple[str, str], dict[str, float]]
    failed: dict[str, str]
    truncated: frozenset[tuple[str, str]] = frozenset()


def read_numbers(path: Path, columns: Sequence[str]) -> SummaryNumbers:
    """The values of ``columns`` of every row that ran, and the trials that failed.

    Raises:
        ReportError: as :func:`read_summary_csv`.
    """
    df = read_summary_csv(path)
    rows: dict[tuple[str, str], dict[str, float]] = {}
    failed: dict[str, str] = {}
    truncated: set[tuple[str, str]] = set()
    for rec in df.to_dict("records"):
        key = (str(rec["trial"]), str(rec["method"]))
        if key[1] == FAILED:
            note = rec.get("notes")
            failed.setdefault(key[0], "" if is_missing(note) else str(note).removeprefix("error: "))
            continue
        rows[key] = {
            c: (math.nan if c not in rec or pd.isna(rec[c]) else float(rec[c])) for c in columns
        }
        if rec.get("truncated") is True or rec.get("truncated") is np.True_:
            truncated.add(key)
    return SummaryNumbers(rows, failed, frozenset(truncated))


def _native(value: object) -> object:
    """A JSON-ready Python scalar: None for missing, plain bool/int/float/str."""
    if is_missing(value):
        return None
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        x = float(value)
        return x if math.isfinite(x) else None
    return str(value)



def summary_rows(df: pd.DataFrame) -> list[dict[str, object]]:
    """The rows of a summary frame as JSON-ready dicts (None for missing)."""
    columns = [str(c) for c in df.columns]
    return [
        {c: _native(v) for c, v in zip(columns, rec, strict=True)}
        for rec in df.itertuples(index=False, name=None)
    ]


def read_run_json(results_dir: Path) -> dict[str, Any]:
    """``run.json`` of a results folder, or ``{}`` when there is none.

    Raises:
        ReportError: the file exists but is not a JSON object.
    """
    path = Path(results_dir) / RUN_JSON
    if not path.exists():
        return {}
    try:
        with open_input(path, "r", encoding="utf-8", error=ReportError) as fh:
            data = json.load(fh)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReportError(f"{path}: cannot read run provenance: {exc}") from exc
    except RecursionError:  # the parser's ~1000 frames are noise
        raise ReportError(f"{path}: cannot read run provenance: nested too deeply") from None
    if not isinstance(data, dict):
        raise ReportError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data
