"""A results folder's per-trial tables (``series.csv``, ``frames.csv``) read back for
``report``, checked against the trial's summary rows: a table cut or edited after the
run would be drawn as if it were the trial."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from vo_eval.config import Weighting
from vo_eval.errors import ReportError
from vo_eval.paths import open_input

_SERIES_REQUIRED = ("S_gt_m", "Psi_gt_rad", "Theta_gt_rad", "gt_x_m", "gt_y_m")
_FRAMES_REQUIRED = ("n_matches",)


def read_trial_csv(path: Path, required: Sequence[str]) -> pd.DataFrame:
    """A per-trial CSV (``frames.csv``, ``series.csv``) with its required columns.

    Raises:
        ReportError: missing, unreadable or lacking a required column.
    """
    try:
        with open_input(path, "rb", error=ReportError) as fh:
            df = pd.read_csv(fh)
    except FileNotFoundError as exc:
        raise ReportError(f"{path}: file not found") from exc
    except (OSError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise ReportError(f"{path}: cannot be read: {' '.join(str(exc).split())}") from exc
    except pd.errors.EmptyDataError as exc:
        raise ReportError(f"{path}: empty file (no header)") from exc
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise ReportError(f"{path}: missing column(s) {', '.join(map(repr, missing))}")
    # Stamps are int64 ns: read as float (a decimal point, an exponent, a blank) they would
    # round epoch times (≈1.3e18 ns) by up to 128 ns.
    if "stamp_ns" in df.columns and len(df) and df["stamp_ns"].dtype != np.int64:
        raise ReportError(
            f"{path}: column 'stamp_ns' must hold integer ns, read as {df['stamp_ns'].dtype} "
            f"(first value {df['stamp_ns'].iloc[0]!r})"
        )
    return df


def _check_against_summary(
    path: Path, table: pd.DataFrame, rows: pd.DataFrame, count: str, finite: Sequence[str]
) -> None:
    """A trial's table as the run wrote it: one row per frame its summary rows count
    (``count`` of the paper's methods), every cell a number (or empty) and the columns
    ``finite`` finite; a cut or edited table would be drawn as if it were the trial.

    Raises:
        ReportError: naming the file, and the row and column of a bad cell.
    """
    paper = rows[rows["method"].isin([str(w) for w in Weighting])][count].dropna()
    if len(paper) and len(table) != int(paper.iloc[0]):
        said = f"{int(paper.iloc[0])} {count.replace('_', ' ')}"
        raise ReportError(f"{path}: {len(table)} rows, but summary.csv counts {said}: cut or "
                          "edited?")  # fmt: skip
    for column in table.columns:
        values = table[column]
        numeric_or_bool = pd.api.types.is_numeric_dtype(values) or pd.api.types.is_bool_dtype(
            values
        )
        if not numeric_or_bool and column != "notes":
            numeric = pd.to_numeric(values.where(values.notna(), "nan"), errors="coerce")
            bad = values.notna() & numeric.isna() & ~values.isin(["true", "false", "True", "False"])
            if bad.any():
                at = int(np.flatnonzero(bad.to_numpy())[0])
                raise ReportError(f"{path}: row {at + 2}, column {column!r}: not a number "
                                  f"({values.iloc[at]!r})")  # fmt: skip
        if column not in finite:
            continue
        not_finite = ~np.isfinite(pd.to_numeric(values, errors="coerce").to_numpy(np.float64))
        if not_finite.any():
            at = int(np.flatnonzero(not_finite)[0])
            raise ReportError(f"{path}: row {at + 2}, column {column!r}: not finite "
                              f"({str(values.iloc[at])!r})")  # fmt: skip


def read_trial_tables(trial_dir: Path, rows: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(series, frames)`` of a trial folder, checked against its summary ``rows``.

    Raises:
        ReportError: a table missing, unreadable, lacking a column, cut or edited.
    """
    series = read_trial_csv(trial_dir / "series.csv", _SERIES_REQUIRED)
    frames = read_trial_csv(trial_dir / "frames.csv", _FRAMES_REQUIRED)
    _check_against_summary(trial_dir / "series.csv", series, rows, "frames_evaluated",
                           list(series.columns))  # every series is finite where evaluated
    _check_against_summary(trial_dir / "frames.csv", frames, rows, "frames",
                           ("t_s", *_FRAMES_REQUIRED))  # fmt: skip
    return series, frames
