"""``vo-eval report``: re-render a results folder's tables and figures from its files.

Nothing is recomputed: ``summary.csv`` (the source of truth) and ``run.json`` give
the tables, the per-trial CSVs give the figures. ``summary.csv`` itself is only read.
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from vo_eval.errors import ReportError
from vo_eval.io.files import ResultsFolder
from vo_eval.io.summary import (
    RUN_JSON,
    SUMMARY_CSV,
    SUMMARY_JSON,
    SUMMARY_MD,
    SUMMARY_TEX,
    read_summary_csv,
)
from vo_eval.paths import Output, check_io, present
from vo_eval.report.figures import FORMATS, write_figures
from vo_eval.report.tables import write_derived_tables


def render_results(
    results_dir: Path, fmt: str = "png", figures: bool = True
) -> tuple[list[Path], pd.DataFrame]:
    """Rewrite ``summary.{md,json,tex}`` and (unless ``figures`` is False) ``figures/``,
    all from one reading of ``summary.csv``, taken while the folder is claimed.

    Returns:
        The files written, and ``summary.csv`` as read.

    Raises:
        ReportError: not a results folder, a malformed file, or an unknown ``fmt``.
    """
    results_dir = Path(results_dir)
    if not present(results_dir / SUMMARY_CSV):  # a dangling link is named as one below
        raise ReportError(f"{results_dir}: not a results folder (no {SUMMARY_CSV})")
    if fmt not in FORMATS:
        raise ReportError(f"unknown figure format {fmt!r} (known: {', '.join(FORMATS)})")
    figures_dir = results_dir / "figures"
    if figures and figures_dir.is_symlink():
        # Its files would be replaced wherever it points, outside the results folder.
        raise ReportError(
            f"{figures_dir}: a symbolic link (to {os.readlink(figures_dir)!r}); the figures "
            "are written inside the results folder only: remove the link or use --no-figures"
        )
    reads = [results_dir / SUMMARY_CSV, results_dir / RUN_JSON, results_dir / "trials"]
    check_io(
        [("RESULTS_DIR", p) for p in reads if p.exists() or p.name == SUMMARY_CSV],
        [Output("RESULTS_DIR", results_dir / n) for n in (SUMMARY_MD, SUMMARY_JSON, SUMMARY_TEX)]
        + ([Output("RESULTS_DIR", figures_dir, folder=True)] if figures else []),
    )
    # A run replacing the folder holds its claim: refused naming it, and none starts now.
    with ResultsFolder(results_dir, force=True, role="RESULTS_DIR").claimed():
        summary = read_summary_csv(results_dir / SUMMARY_CSV)
        if summary.empty:  # empty tables, presented as a run
            raise ReportError(f"{results_dir / SUMMARY_CSV}: no rows: no trial to report")
        written = write_derived_tables(results_dir, summary=summary)
        if figures:
            written += write_figures(results_dir, fmt, summary)
    return written, summary
