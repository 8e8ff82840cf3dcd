"""``vo-eval check``: the CI regression gate (exit 0 within tolerance, 1 worse, 2 bad input)."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import handle_errors

EXIT_WORSE = 1


@click.command("check")
@click.argument("results", type=click.Path(path_type=Path))
@click.option("--baseline", "-b", required=True, type=click.Path(path_type=Path),
              help="Baseline JSON (written by --update-baseline).")
@click.option("--tolerances", "-t", type=click.Path(path_type=Path),
              help="TOML with [default] and [metrics.<name>] abs/rel tolerances (default: 0).")
@click.option("--update-baseline", is_flag=True,
              help="Write BASELINE from RESULTS instead of checking against it.")
@click.option("--junit", type=click.Path(path_type=Path),
              help="Write JUnit XML: one test case per trial × method × metric.")
@click.option("--summary", type=click.Path(path_type=Path),
              help="Write a Markdown summary (also appended to $GITHUB_STEP_SUMMARY when set).")
@click.option("--force", is_flag=True,
              help="Replace --junit/--summary files that exist, and a --baseline to update "
              "that is not one.")
@handle_errors
def check(
    results: Path,
    baseline: Path,
    tolerances: Path | None,
    update_baseline: bool,
    junit: Path | None,
    summary: Path | None,
    force: bool,
) -> None:
    """Check RESULTS/summary.csv against a baseline; exit 1 when a metric got worse.

    Worse: |distance_error_pct|, |heading_error_pct|, |drift_pct|, ate_rmse_m,
    rpe_trans_m_s or rpe_rot_deg_s above baseline + abs + rel·|baseline|, or a
    value (or a whole trial × method) that the baseline has and the results lack.
    """
    from vo_eval.report.check import (
        check_command_io,
        check_results,
        console_lines,
        write_baseline,
        write_reports,
    )

    check_command_io(results, baseline, tolerances, junit, summary, update_baseline, force)
    if update_baseline:
        path = write_baseline(results, baseline)
        click.echo(f"baseline written: {path}")
        return
    result = check_results(results, baseline, tolerances)
    write_reports(result, junit=junit, summary=summary)
    for line in console_lines(result):
        click.echo(line)
    if not result.ok:
        raise SystemExit(EXIT_WORSE)
