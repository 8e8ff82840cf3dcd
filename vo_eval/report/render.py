"""``vo-eval report``: re-render a results folder's tables and figures from its files.

Nothing is recomputed: ``summary.csv`` (the source of truth) and ``run.json`` give
the tables, the per-trial CSVs give the figures. ``summary.csv`` itself is only read.
"""

from __future__ import annotations

from pathlib import Path

from vo_eval.errors import ReportError
from vo_eval.report.figures import FORMATS, write_figures
from vo_eval.report.tables import SUMMARY_CSV, write_derived_tables


def render_results(results_dir: Path, fmt: str = "png", figures: bool = True) -> list[Path]:
    """Rewrite ``summary.{md,json,tex}`` and (unless ``figures`` is False) ``figures/``.

    Returns:
        The files written.

    Raises:
        ReportError: not a results folder, a malformed file, or an unknown ``fmt``.
    """
    results_dir = Path(results_dir)
    if not (results_dir / SUMMARY_CSV).is_file():
        raise ReportError(f"{results_dir}: not a results folder (no {SUMMARY_CSV})")
    if fmt not in FORMATS:
        raise ReportError(f"unknown figure format {fmt!r} (known: {', '.join(FORMATS)})")
    written = write_derived_tables(results_dir)
    if figures:
        written += write_figures(results_dir, fmt)
    return written
