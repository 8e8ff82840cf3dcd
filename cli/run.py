"""``vo-eval run``: evaluate the VO on trials (TUM folders, ROS logs, folders of trials)."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from ._common import EXIT_ERROR, handle_errors
from .inspect_cmd import topic_options, topics_from_options

if TYPE_CHECKING:
    from vo_eval.app.executors import TrialFailure
    from vo_eval.app.run import RunOutcome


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


class _TrialBar:
    """A progress bar over trials for parallel runs (per-frame bars need one process)."""

    def __init__(self) -> None:
        self.bar: Any = None

    def __call__(self, name: str, failure: TrialFailure | None, done: int, total: int) -> None:
        if self.bar is None:
            self.bar = click.progressbar(length=total, label=f"{'trials':>20}", file=sys.stderr)
            self.bar.__enter__()
        self.bar.update(1)
        if done >= total:
            self.bar.__exit__(None, None, None)


EPILOG = """\b
Examples:
  vo-eval run datasets/tum_fr1_xyz_60 --out results/
  vo-eval run datasets.toml --jobs 2 --out results/            (a manifest of trials)
  vo-eval run datasets.toml --set matching.k_b=1.0,1.4,2.0 --out sweep/
  vo-eval run datasets.toml --dask-scheduler tcp://host:8786 --out results/
  vo-eval run trial/ --estimate orb=orb_traj.txt --out results/   (another VO as a method)
  vo-eval run log.bag --estimate ekf=/odometry/filtered --out results/
"""


@click.command("run", epilog=EPILOG)
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", "-o", required=True, type=click.Path(path_type=Path),
              help="Results folder to write.")
@click.option("--config", "-c", "configs", multiple=True, type=click.Path(path_type=Path),
              help="TOML config; repeat to layer several (later wins).")
@click.option("--sensor", type=click.Path(path_type=Path),
              help="Sensor file from `vo-eval calibrate-noise` (its [sensor] table).")
@click.option("--set", "overrides", multiple=True, metavar="SECTION.KEY=VALUE",
              help="Override one config value, e.g. --set matching.k_b=1.4; comma-separated "
                   "values sweep it (--set matching.k_b=1.0,1.4: one labelled run each, the "
                   "cartesian product over several swept keys).")
@click.option("--prior",
              type=click.Choice(["constant_velocity", "ground_truth", "zero", "wheel_odometry"]),
              help="Motion prior (shorthand for --set prior.kind=...).")
@click.option("--detector", type=click.Choice(["gftt", "fast", "orb", "sift"]),
              help="Feature detector (shorthand for --set features.detector=...).")
@click.option("--jobs", "-j", default=1, show_default=True, type=click.IntRange(1, 256),
              help="Trials run in this many single-threaded worker processes (at most "
                   "one per trial); 1 runs them here, decoding frames on input.decode_threads "
                   "threads beside the VO.")
@click.option("--dask-scheduler", metavar="ADDRESS",
              help="Run the trials on a dask.distributed cluster (e.g. tcp://host:8786); "
                   "needs the dask extra and the trial files at the same paths on the workers.")
@click.option("--force", is_flag=True, help="Replace an existing non-empty results folder.")
@click.option("--no-figures", is_flag=True, help="Write tables only.")
@click.option("--gt-file", type=click.Path(path_type=Path),
              help="Ground truth from a TUM trajectory (.txt) or a mocap CSV (generic or "
                   "OptiTrack Motive) instead of the log's (sets evaluation.gt_file).")
@click.option("--gt-body", help="Rigid body of a Motive CSV (sets evaluation.gt_body).")
@click.option("--mcap-out", type=click.Path(path_type=Path),
              help="Also write the ground truth and VO trajectories as an MCAP for Foxglove.")
@click.option("--estimate", "estimates", multiple=True,
              metavar="NAME[:camera][@S]=PATH|/TOPIC",
              help="Evaluate another trajectory as a method row NAME: a TUM trajectory file "
                   "or a pose/odometry topic of the log (/tf:parent->child for a TF "
                   "transform), on the camera's clock (@S: S seconds added to its stamps), "
                   "in the ground truth's frame convention or, with NAME:camera, camera "
                   "poses (x right, y down, z forward: a visual SLAM's output); repeatable.")
@click.option("--no-wheel-odometry-row", is_flag=True,
              help="No wheel_odometry row (sets evaluation.wheel_odometry_row = false).")
@click.option("--opencv-baseline", is_flag=True,
              help="Also evaluate cv2.Odometry (RGB_DEPTH) on the same frames, as the row "
                   "opencv_rgbd (shorthand for --set baselines.opencv_rgbd=true).")
@click.option("--timing", is_flag=True,
              help="Print the wall time of each stage on stderr (also in run.json timing_s).")
@topic_options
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
    dask_scheduler: str | None,
    force: bool,
    no_figures: bool,
    mcap_out: Path | None,
    gt_file: Path | None,
    gt_body: str | None,
    estimates: tuple[str, ...],
    no_wheel_odometry_row: bool,
    opencv_baseline: bool,
    timing: bool,
    **topic_flags: Any,
) -> None:
    """Run the 1-pt VO on INPUTS and evaluate it against motion capture.

    INPUTS are TUM RGB-D folders, MCAP files, ROS 1 .bag files, rosbag2 folders
    (metadata.yaml + .db3 or .mcap), folders holding several trials
    (e.g. the output of `vo-eval simulate`), or TOML manifests listing trials
    ([[trial]] tables with path, name, config, set, prior, topics). Writes
    OUT/summary.{csv,json,md,tex}, OUT/run.json, OUT/trials/<trial>/ (in a sweep
    OUT/trials/<trial>@<label>/) and OUT/figures/. A trial that fails is a "failed"
    row in the summary; the others complete and the exit code is 2.
    """
    started = time.perf_counter()
    from vo_eval.app.run import run as run_trials
    from vo_eval.eval.estimates import parse_estimate

    topics = topics_from_options(topic_flags)
    sets = _with_shorthands(overrides, prior=prior, detector=detector, gt_file=gt_file,
                            gt_body=gt_body, no_wheel_odometry_row=no_wheel_odometry_row,
                            opencv_baseline=opencv_baseline)  # fmt: skip
    specs = tuple(parse_estimate(text) for text in estimates)
    tty, parallel = sys.stderr.isatty(), jobs > 1 or dask_scheduler is not None
    outcome = run_trials(
        inputs, out, configs, sets, sensor=sensor, force=force, jobs=jobs,
        progress=_progress if tty else None,
        figures=not no_figures, argv=sys.argv, dask_scheduler=dask_scheduler,
        on_trial=_TrialBar() if parallel and tty else None,
        topics=topics, mcap_out=mcap_out, estimates=specs, started=started,
    )
    _print_outcome(outcome, mcap_out, timing)
    if outcome.failures:
        raise SystemExit(EXIT_ERROR)


def _with_shorthands(
    overrides: tuple[str, ...],
    *,
    prior: str | None,
    detector: str | None,
    gt_file: Path | None,
    gt_body: str | None,
    no_wheel_odometry_row: bool,
    opencv_baseline: bool,
) -> list[str]:
    """``--set`` overrides with the shorthand options appended as the ``--set`` they stand
    for (later wins)."""
    sets = list(overrides)
    if prior:
        sets.append(f"prior.kind={prior}")
    if detector:
        sets.append(f"features.detector={detector}")
    if gt_file is not None:
        sets.append(f"evaluation.gt_file={json.dumps(str(gt_file.absolute()))}")
    if gt_body:
        sets.append(f"evaluation.gt_body={json.dumps(gt_body)}")
    if no_wheel_odometry_row:
        sets.append("evaluation.wheel_odometry_row=false")
    if opencv_baseline:
        sets.append("baselines.opencv_rgbd=true")
    return sets


# The notes a run prints on stderr at most; summary.md has them all.
MAX_NOTES = 12


def _print_outcome(outcome: RunOutcome, mcap_out: Path | None, timing: bool) -> None:
    """The table and where the results are, then on stderr the timing, what to watch for
    in the numbers (the first :data:`MAX_NOTES` notes), warnings, bugs and failures."""
    from vo_eval.app.run import timing_lines
    from vo_eval.io.summary import read_run_json, read_summary_csv  # pandas: loaded already
    from vo_eval.report.tables import render_console, watch_notes

    summary = read_summary_csv(outcome.out / "summary.csv")
    click.echo(render_console(summary))
    notes = watch_notes(summary, read_run_json(outcome.out), failures=False)  # said below
    click.echo(f"results: {outcome.out}")
    if mcap_out is not None:
        click.echo(f"trajectories for Foxglove: {mcap_out}")
    if timing:
        click.echo("\n".join(timing_lines(outcome)), err=True)
    for text in notes[:MAX_NOTES]:
        warning = text.removeprefix("Warning: ")
        kind = "note" if warning == text else "warning"
        click.echo(f"vo-eval: {kind}: {warning}", err=True)
    if len(notes) > MAX_NOTES:
        click.echo(f"vo-eval: note: {len(notes) - MAX_NOTES} more notes in "
                   f"{outcome.out / 'summary.md'}", err=True)  # fmt: skip
    for name, text in outcome.warnings:
        click.echo(
            f"vo-eval: warning: trial {name}: {text}; its rows are marked truncated = true",
            err=True,
        )
    for name, text in outcome.tracebacks:
        click.echo(f"vo-eval: trial {name} hit a bug:\n{text}", err=True)
    for name, message in outcome.failures:
        click.echo(f"vo-eval: error: trial {name}: {message}", err=True)
