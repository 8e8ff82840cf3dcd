"""``vo-eval run``: evaluate the VO on trials (TUM folders, MCAP logs, folders of trials)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import click

from vo_eval.app.run import run as run_trials
from vo_eval.cli._common import EXIT_ERROR, handle_errors
from vo_eval.report.tables import read_summary_csv, render_console


def _progress(name: str, total: int) -> Callable[[int], None]:
    """A progress bar on stderr (click hides it when stderr is not a terminal)."""
    bar = click.progressbar(length=max(total, 1), label=f"{name:>20}", file=sys.stderr)
    bar.__enter__()
    done = [0]

    def update(n: int) -> None:
        bar.update(n - done[0])
        done[0] = n
        if n >= total:
            bar.__exit__(None, None, None)

    return update


@click.command("run")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", "-o", required=True, type=click.Path(path_type=Path), help="Results folder to write.")
@click.option("--config", "-c", "configs", multiple=True, type=click.Path(path_type=Path),
              help="TOML config; repeat to layer several (later wins).")
@click.option("--sensor", type=click.Path(path_type=Path),
              help="Sensor file from `vo-eval calibrate-noise` (its [sensor] table).")
@click.option("--set", "overrides", multiple=True, metavar="SECTION.KEY=VALUE",
              help="Override one config value, e.g. --set matching.k_b=1.4")
@click.option("--prior", type=click.Choice(["constant_velocity", "ground_truth", "zero", "wheel_odometry"]),
              help="Motion prior (shorthand for --set prior.kind=...).")
@click.option("--detector", type=click.Choice(["gftt", "fast", "orb", "sift"]),
              help="Feature detector (shorthand for --set features.detector=...).")
@click.option("--jobs", "-j", default=1, show_default=True, type=click.IntRange(1, 256),
              help="Trials run in parallel worker processes.")
@click.option("--force", is_flag=True, help="Replace an existing non-empty results folder.")
@click.option("--no-figures", is_flag=True, help="Write tables only.")
@handle_errors
def run(
    inputs: tuple[Path, ...],
    out: Path,
    configs: tuple[Path, ...],
    sensor: Path | None,
    overrides: tuple[str, ...],
    prior: str | None,
    detector: str | None,
    jobs: int,
    force: bool,
    no_figures: bool,
) -> None:
    """Run the 1-pt VO on INPUTS and evaluate it against motion capture.

    INPUTS are TUM RGB-D folders, MCAP files, or folders holding several trials
    (e.g. the output of `vo-eval simulate`). Writes OUT/summary.{csv,json,md,tex},
    OUT/run.json, OUT/trials/<trial>/ and OUT/figures/.
    """
    sets = list(overrides)
    if prior:
        sets.append(f"prior.kind={prior}")
    if detector:
        sets.append(f"features.detector={detector}")
    outcome = run_trials(
        inputs, out, configs, sets, sensor=sensor, force=force, jobs=jobs,
        progress=_progress if sys.stderr.isatty() else None,
        figures=not no_figures, argv=sys.argv,
    )
    click.echo(render_console(read_summary_csv(outcome.out / "summary.csv")))
    click.echo(f"results: {outcome.out}")
    for name, message in outcome.failures:
        click.echo(f"vo-eval: error: trial {name}: {message}", err=True)
    if outcome.failures:
        raise SystemExit(EXIT_ERROR)
