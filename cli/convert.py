"""``vo-eval convert``: datasets and logs → ROS 2 bags (MCAP)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from vo_eval.io.ros_msgs import COLOUR_FORMATS, DEPTH_FORMATS

from ._common import handle_errors
from .inspect_cmd import topic_options, topics_from_options

if TYPE_CHECKING:
    from vo_eval.io.topics import TopicOptions

F = TypeVar("F", bound=Callable[..., Any])


@click.group("convert")
def convert() -> None:
    """Convert datasets and logs to ROS 2 bags in MCAP."""


def _conversion_options(func: F) -> F:
    """The options both conversions take (their values: :func:`_convert`'s arguments)."""
    options = [
        click.option("--config", "-c", "configs", multiple=True, type=click.Path(path_type=Path),
                     help="TOML config with the camera (after SRC's vo-eval.toml); repeatable."),
        click.option("--set", "overrides", multiple=True, metavar="SECTION.KEY=VALUE",
                     help="Override one config value, e.g. --set camera.fx=525"),
        click.option("--depth-format", type=click.Choice(DEPTH_FORMATS), default="16UC1",
                     show_default=True,
                     help="16UC1 Image (mm), 32FC1 Image (m, exact) or compressedDepth "
                     "(16UC1 PNG)."),
        click.option("--colour-format", type=click.Choice(COLOUR_FORMATS), default="png",
                     show_default=True, help="CompressedImage codec for colour (png is lossless)."),
        click.option("--force", is_flag=True, help="Replace DST if it exists."),
        click.option("--allow-truncated", is_flag=True,
                     help="Convert a cut log's frames before the cut (DST is marked cut)."),
    ]  # fmt: skip
    for option in reversed(options):
        func = option(func)
    return func


def _convert(
    src: Path,
    dst: Path,
    configs: tuple[Path, ...],
    overrides: tuple[str, ...],
    depth_format: str,
    colour_format: str,
    force: bool,
    allow_truncated: bool,
    topics: TopicOptions | None = None,
    kind: str = "",
) -> None:
    from vo_eval.config import DATASET_CONFIG, load_config
    from vo_eval.errors import InputError
    from vo_eval.io.convert import convert_to_mcap
    from vo_eval.io.source import READERS, reader_for
    from vo_eval.paths import Output, check_io

    # DST may not be, hold or lie inside what the conversion reads.
    check_io(
        [("SRC", src), *(("--config", p) for p in configs)],
        [Output("DST", dst, parent_must_exist=True, suffix=".mcap")],
    )
    # The subcommand names the kind: a folder that is both a TUM folder and a rosbag2
    # one is read as the one it names.
    kinds = ("tum",) if kind == "tum" else tuple(r.name for r in READERS if r.name != "tum")
    other_reader = None if reader_for(src, kinds) else reader_for(src)
    if other_reader is not None:
        other, wanted = ("bag", "a TUM RGB-D folder") if kind == "tum" else ("tum", "a log")
        raise InputError(f"{src}: {other_reader.what}, not {wanted}: use `vo-eval convert {other}`")
    cfg = load_config(configs, overrides, dataset_dir=src if src.is_dir() else None)
    result = convert_to_mcap(
        src, dst, cfg, depth_format, colour_format=colour_format, overwrite=force, topics=topics,
        allow_truncated=allow_truncated, kinds=kinds,
    )
    if result.truncation:
        click.echo(f"vo-eval: warning: {result.truncation}; {result.path} holds the frames "
                   "before the cut and says so in its metadata", err=True)  # fmt: skip
    click.echo(
        f"wrote {result.path}: {result.frames} frames, {result.ground_truth_poses} "
        f"ground-truth poses; topics {', '.join(result.topics)}"
    )
    own = src / DATASET_CONFIG if src.is_dir() else None
    if own is not None and own.is_file():  # its settings are in no topic of the bag
        click.echo(f"vo-eval: note: {own} (vertical, forward axis, levelling, ...) is not in "
                   f"the bag: run it with --config {own}", err=True)  # fmt: skip
    if cfg.input.accept_damaged_jpeg:
        click.echo(f"vo-eval: note: input.accept_damaged_jpeg = true: a JPEG frame libjpeg "
                   f"found damaged is written to {result.path} as decoded (grey where the "
                   "damage is), and nothing in it says so", err=True)  # fmt: skip
    if depth_format == "16UC1" and cfg.camera.depth_scale > 1000:
        click.echo(f"vo-eval: note: depth written in mm (16UC1): the source's "
                   f"1/{cfg.camera.depth_scale:g} m steps are rounded to 1 mm; "
                   "--depth-format 32FC1 keeps them", err=True)  # fmt: skip


@convert.command("tum")
@click.argument("src_dir", type=click.Path(path_type=Path))
@click.argument("dst", type=click.Path(path_type=Path))
@_conversion_options
@handle_errors
def tum(src_dir: Path, dst: Path, **kwargs: Any) -> None:
    """Write the TUM RGB-D folder SRC_DIR as the ROS 2 bag DST (.mcap): colour,
    depth, CameraInfo from the config and ground truth as PoseStamped."""
    _convert(src_dir, dst, **kwargs, kind="tum")


@convert.command("bag")
@click.argument("src", type=click.Path(path_type=Path))
@click.argument("dst", type=click.Path(path_type=Path))
@_conversion_options
@topic_options
@handle_errors
def bag(src: Path, dst: Path, **kwargs: Any) -> None:
    """Write the log SRC (a ROS 1 .bag, a rosbag2 folder or an .mcap) as the ROS 2 bag
    DST (.mcap) in vo-eval's layout: the frames `vo-eval run` would use (chosen with the
    same topic options), the log's CameraInfo, its ground truth as PoseStamped and its
    accelerometer as Imu (wheel odometry is not written)."""
    topics = topics_from_options(kwargs)
    _convert(src, dst, **kwargs, topics=topics, kind="bag")
