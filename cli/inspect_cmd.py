"""``vo-eval inspect``: what is in a log and which topics ``run`` would use.

Also home of :func:`topic_options`, the click options that pick topics, for any
command that reads logs.
"""

from __future__ import annotations

import datetime as dt
import itertools
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from ._common import handle_errors

if TYPE_CHECKING:
    from vo_eval.io.ros.inspect import LogInspection
    from vo_eval.io.topics import TopicOptions

F = TypeVar("F", bound=Callable[..., Any])

_TOPIC_FLAGS = (
    ("--rgb-topic", "rgb_topic", "Colour image topic (Image or CompressedImage)."),
    (
        "--depth-topic",
        "depth_topic",
        "Depth image topic (Image, CompressedImage, compressedDepth).",
    ),
    (
        "--camera-info-topic",
        "camera_info_topic",
        "CameraInfo topic (intrinsics override the config).",
    ),
    (
        "--gt-topic",
        "gt_topic",
        "Ground-truth pose topic (PoseStamped, TransformStamped, TF, Odometry).",
    ),
    ("--odom-topic", "odom_topic", "Wheel odometry topic (nav_msgs/Odometry) for the prior."),
    (
        "--imu-topic",
        "imu_topic",
        "Imu topic (sensor_msgs/Imu) whose linear acceleration levels the camera.",
    ),
    (
        "--gt-child-frame",
        "gt_child_frame",
        "TF frame whose pose is the ground truth: the tracked body, or a frame below it "
        "through static transforms (e.g. the camera's optical frame), composed.",
    ),
    (
        "--gt-parent-frame",
        "gt_parent_frame",
        "TF frame of the mocap world (default: the root above the child frame).",
    ),
)


def topic_options(func: F) -> F:
    """Add the topic-selection options; read them back with :func:`topics_from_options`."""
    func = click.option("--gt-is-odometry", is_flag=True,
                        help="Accept nav_msgs/Odometry as ground truth.")(func)  # fmt: skip
    func = click.option("--use-log-time", is_flag=True,
                        help="Use log (record) times instead of header stamps.")(func)  # fmt: skip
    for flag, name, text in reversed(_TOPIC_FLAGS):
        func = click.option(flag, name, default=None, help=text)(func)
    return func


def topics_from_options(kwargs: dict[str, Any]) -> TopicOptions:
    """Pop the :func:`topic_options` values from a command's keyword arguments."""
    from vo_eval.io.topics import TopicOptions

    names = [name for _, name, _ in _TOPIC_FLAGS] + ["use_log_time", "gt_is_odometry"]
    return TopicOptions(**{name: kwargs.pop(name) for name in names})


def _utc(stamp_ns: int) -> str:
    when = dt.datetime.fromtimestamp(stamp_ns / 1e9, tz=dt.UTC)
    return when.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def render_inspection(result: LogInspection) -> str:
    """The inspection as a plain-text table plus the topic choice."""
    from vo_eval.io.topics import ROLES

    roles: dict[str, list[str]] = {}
    for role in ROLES:
        topic = result.selection.get(role)
        if topic:
            roles.setdefault(topic, []).append(role)
    header = ("topic", "type", "count", "rate Hz", "span s", "used as")
    rows = [header]
    for s in result.topics:
        rate = "" if math.isnan(s.rate_hz) else f"{s.rate_hz:.2f}"
        span = f"{(s.last_ns - s.first_ns) / 1e9:.3f}" if s.count else ""
        kind = s.type or "(no schema)"
        if s.schema_encoding not in ("", "ros2msg", "ros1msg"):
            kind += f" [{s.schema_encoding}]"
        rows.append((s.topic, kind, str(s.count), rate, span, ",".join(roles.get(s.topic, []))))
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    right = {2, 3, 4}
    lines = [f"{result.path}  ({'indexed' if result.indexed else 'no index: scanned'})"]
    if result.read_back is not None:
        lines.append(f"checked: all {result.read_back} messages read back, undamaged")
    elif result.indexed:
        lines.append("counts from the index, not every message read (--check reads them all)")
    if result.end_ns:
        duration = (result.end_ns - result.start_ns) / 1e9
        lines.append(
            f"log time {_utc(result.start_ns)} .. {_utc(result.end_ns)} ({duration:.3f} s)"
        )
    for i, row in enumerate(rows):
        cells = [
            c.rjust(w) if j in right else c.ljust(w)
            for j, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        lines.append("  ".join(cells).rstrip())
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    lines.append("")
    lines.append("run would use:")
    for role in ROLES:
        topic = result.selection.get(role)
        how = result.selection.how.get(role, "")
        found = result.selection.candidates.get(role, ())
        shown = topic or ("ambiguous: " + ", ".join(found) if found else "-")
        lines.append(f"  {role:<12} {shown}  ({how})")
    if result.tf:
        lines.append("")
        lines.append("TF tree (parent -> child, kind, transforms; constant: taken as static):")
        for depth, parent, child, kind, count in result.tf:
            lines.append(f"  {'  ' * depth}{parent} -> {child}  {kind}  {count}")
        if result.gt_chain:
            lines.append(f"ground truth frame: {result.gt_chain}")
    lines.extend(_estimate_lines(result))
    lines.extend(f"note: {n}" for n in result.notes)
    return "\n".join(lines)


def _estimate_lines(result: LogInspection) -> list[str]:
    """The topics (and moving TF transforms) an ``--estimate NAME=/TOPIC`` could name,
    besides the ground truth's."""
    from vo_eval.io import topics as tp

    gt = result.selection.get("gt")
    odom = result.selection.get("odom")
    kinds = {s.topic: tp.message_kind(s.type) for s in result.topics if s.count}
    several = {s.topic for s in result.topics if tp.message_kind(s.type) != kinds.get(s.topic)}
    found: list[tuple[str, str]] = []
    for topic, kind in kinds.items():
        # a topic of several types cannot be read (run refuses it as an estimate)
        if kind in tp.ESTIMATE_TYPES and kind != tp.TF_MESSAGE and topic not in (gt, *several):
            found.append((topic, kind + ("  (also the wheel odometry)" if topic == odom else "")))
    moving = [t for t, k in kinds.items() if k == tp.TF_MESSAGE and not t.endswith("_static")]
    chain = result.gt_chain.split(" (", 1)[0].split(" -> ")  # "a -> b -> c (kinds)"
    on_chain = set(itertools.pairwise(chain))
    if len(moving) == 1:
        for _, parent, child, kind, count in result.tf:
            if kind == "moving" and (parent, child) not in on_chain:
                found.append((f"{moving[0]}:{parent}->{child}", f"moving TF transform ({count})"))
    if not found:
        return ["", "--estimate NAME=TOPIC could name: none (no pose topic besides the "
                "ground truth's, no moving TF transform off its chain)"]
    width = max(len(name) for name, _ in found)
    return ["", "--estimate NAME=TOPIC could name:",
            *(f"  {name:<{width}}  {what}" for name, what in found)]


@click.command("inspect")
@click.argument("log", type=click.Path(path_type=Path))
@topic_options
@click.option(
    "--check",
    is_flag=True,
    help="Read every message back, as `vo-eval run` reads them (each chunk decompressed "
    "and checked against its CRC where the log has one); damage is an error (exit 2).",
)
@handle_errors
def inspect(log: Path, check: bool, **kwargs: Any) -> None:
    """List the topics of the log LOG (an .mcap file, a ROS 1 .bag or a rosbag2 folder:
    types, counts, rates, time span), the topics `vo-eval run` would use with the same
    topic options, and the pose topics and TF transforms an --estimate could name."""
    from vo_eval.io.source import inspect as inspect_log

    click.echo(render_inspection(inspect_log(log, topics_from_options(kwargs), check)))
