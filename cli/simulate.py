"""``vo-eval simulate``: wheeled-robot RGB-D trials with exactly known truth."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import handle_errors


@click.command("simulate")
@click.argument("config", type=click.Path(path_type=Path))
@click.option(
    "--out",
    "-o",
    required=True,
    type=click.Path(path_type=Path),
    help="Output folder: one TUM RGB-D trial, or trial_00/ … for a benchmark.",
)
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Worker processes (frames of all trials are shared out).",
)
@click.option(
    "--trials",
    type=click.IntRange(min=1, max=10_000),  # simulation.trials's range (sim/config.py)
    help="Number of trials [default: simulation.trials of the config].",
)
@click.option(
    "--frames",
    type=click.IntRange(min=1),
    help="Keep only the first N frames of each trial (quick runs).",
)
@click.option("--force", is_flag=True, help="Replace an existing, non-empty --out.")
@click.option(
    "--format",
    "output_format",
    type=click.Choice(["tum", "mcap", "both"]),
    default="tum",
    show_default=True,
    help="TUM RGB-D folders, ROS 2 bags (trial_XX.mcap + sidecar files), or both.",
)
@handle_errors
def simulate(
    config: Path,
    out: Path,
    jobs: int,
    trials: int | None,
    frames: int | None,
    force: bool,
    output_format: str,
) -> None:
    """Simulate trials of a differential-drive robot with an RGB-D camera in a room.

    Writes TUM RGB-D folders (colour, depth, mocap ground truth, wheel odometry,
    exact truth, simulation.toml, vo-eval.toml) that `vo-eval run` reads. With
    --format mcap each trial is a bag trial_XX.mcap (32FC1 depth, CameraInfo,
    /groundtruth) with trial_XX.vo-eval.toml, .simulation.toml, .truth.txt and
    .odometry.txt beside it; run it with `vo-eval run trial_XX.mcap --config
    trial_XX.vo-eval.toml --prior ground_truth` (the bag has no wheel odometry).
    """
    from vo_eval.sim.config import load_sim_config, replace_in
    from vo_eval.sim.simulate import simulate as run_simulation

    cfg = load_sim_config(config)
    if trials is not None:
        cfg = replace_in(cfg, "simulation", trials=trials)
    if frames is not None:
        cfg = replace_in(cfg, "simulation", max_frames=frames)
    result = run_simulation(
        cfg,
        out,
        jobs=jobs,
        force=force,
        progress=lambda m: click.echo(m, err=True),
        output_format=output_format,
        config_path=config,
    )
    click.echo(
        f"wrote {len(result.trials)} trial(s), {result.frames} frames to {result.out} in "
        f"{result.elapsed_s:.1f} s (render {result.render_ms_per_frame:.1f} ms/frame, "
        f"PNG writing {result.write_ms_per_frame:.1f} ms/frame, per process)"
    )
