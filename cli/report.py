"""``vo-eval report``: re-render tables and figures of a results folder, no recompute."""

from __future__ import annotations

from pathlib import Path

import click

from vo_eval.report.formats import FORMATS

from ._common import handle_errors


@click.command("report")
@click.argument("results_dir", type=click.Path(path_type=Path))
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="png", show_default=True,
              help="Figure file format.")
@click.option("--no-figures", is_flag=True, help="Rewrite the tables only.")
@click.option("--quiet", "-q", is_flag=True, help="Do not print the summary table.")
@handle_errors
def report(results_dir: Path, fmt: str, no_figures: bool, quiet: bool) -> None:
    """Rewrite RESULTS_DIR/summary.{md,json,tex} and figures/ from its files.

    summary.csv is the source of truth and is only read; the tables come out byte
    for byte as `vo-eval run` wrote them.
    """
    from vo_eval.report.render import render_results
    from vo_eval.report.tables import render_console

    written, summary = render_results(results_dir, fmt=fmt, figures=not no_figures)
    if not quiet:
        click.echo(render_console(summary))
    click.echo(f"wrote {len(written)} files under {results_dir}")
