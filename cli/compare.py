"""``vo-eval compare``: two results folders side by side, per trial × method."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import handle_errors


@click.command("compare")
@click.argument("a", type=click.Path(path_type=Path))
@click.argument("b", type=click.Path(path_type=Path))
@click.option("--out", "-o", type=click.Path(path_type=Path),
              help="Also write the comparison: .csv or .md by the file's suffix.")
@click.option("--force", is_flag=True, help="Replace OUT if it exists.")
@handle_errors
def compare(a: Path, b: Path, out: Path | None, force: bool) -> None:
    """Compare results folders A and B: each metric's B − A and which run is better.

    Better means a smaller |percent error| (distance, heading, drift) and a lower
    ATE and RPE; `=` when equal up to float noise, n/a when either is missing.
    """
    from vo_eval.report.compare import compare_runs, render_comparison, write_comparison

    cmp = compare_runs(a, b)
    written = write_comparison(cmp, out, force) if out is not None else None
    click.echo(render_comparison(cmp))
    if written is not None:
        click.echo(f"wrote {written}")
    if cmp.rows and all(r.better in ("only A", "only B") for r in cmp.rows):
        click.echo(f"vo-eval: warning: {a} and {b} share no trial × method: nothing was "
                   "compared (other trials, or other names?)", err=True)  # fmt: skip
