"""Trajectories of other sources as method rows: the trial's wheel odometry and the user's
``--estimate NAME=PATH|TOPIC`` (another VO's or SLAM's output).

Each is a :class:`~vo_eval.trajectory.Trajectory3D` on the camera's clock. It becomes an
:class:`~vo_eval.eval.evaluation.Estimate` at the trial's N frame stamps — position
interpolated linearly, rotation by slerp (scipy), between the two samples around each
frame — projected on the floor with a given vertical and body forward axis
(:func:`vo_eval.eval.groundtruth.planar_track`, as the ground truth is), and evaluated by
:func:`vo_eval.eval.evaluation.evaluate_method` like a VO weighting, without bounds.

A frame is *covered* when it lies within the trajectory's span (1 ms of slack at the ends,
:data:`END_TOLERANCE_NS`) and its two neighbouring samples are at most
``evaluation.estimate_max_gap_s`` apart (or a sample falls on it).
Every frame from the first to the last evaluated one must be covered; frames outside
that span take the nearest end's pose (their steps are not evaluated) and are counted in
the notes. Another source plugs in by building its :class:`Estimate` directly
(:func:`estimate_from_track` from a planar track, or the E15 convention of
:class:`Estimate`) and adding it to the trial's list in ``vo_eval.runner``.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vo_eval.config import ExtrinsicConfig, Vertical
from vo_eval.errors import ConfigError, EvaluationError
from vo_eval.eval.evaluation import Estimate, pose_estimate
from vo_eval.eval.groundtruth import PlanarTrack, choose_vertical, planar_track
from vo_eval.paths import parse_float
from vo_eval.schema import FAILED, METHOD_ORDER, OTHER_SOURCES
from vo_eval.trajectory import Trajectory3D
from vo_eval.vo.features import base_extrinsic

# An --estimate NAME names a summary row, per-method columns and a traj_<NAME>.txt file:
# lower case (files on a case-insensitive disk must not collide), a letter first.
ESTIMATE_NAME = re.compile(r"^[a-z][a-z0-9_]{0,47}$")
_TOPIC = re.compile(r"^/[A-Za-z0-9_/~]*$")
RESERVED_NAMES = frozenset({*METHOD_ORDER, *OTHER_SOURCES, FAILED})
# Wheel odometry is a ROS base frame (REP 103): x forward, z up.
WHEEL_FORWARD_AXIS = (1.0, 0.0, 0.0)
# A frame at most this far beyond either end of a trajectory takes the end pose and counts
# as covered: stamps written as float seconds (1.7e9 s in a double) are off by ~0.1 µs.
END_TOLERANCE_NS = 1_000_000
# An estimate whose own plane of motion tilts from the vertical used by more than this is
# noted: it is probably in another convention (e.g. a camera-frame SLAM, y down).
_PLANE_NOTE_DEG = 15.0
# An estimate that moves less than this over the evaluated frames is noted as standing still.
_STILL_M, _STILL_RAD = 1e-3, math.radians(0.1)
# The conventions an estimate may be in (``--estimate NAME:CONVENTION=...``): the ground
# truth's (its vertical and forward axis), or the camera's optical one (x right, y down,
# z forward, any world: a visual SLAM's, whose world is often its first camera frame).
WORLD, CAMERA = "world", "camera"
CONVENTIONS = (WORLD, CAMERA)


@dataclass(frozen=True)
class EstimateSpec:
    """One ``--estimate NAME=PATH`` or ``NAME=TOPIC`` (a log's pose topic).

    Attributes:
        name: the summary's ``method``.
        path: a TUM trajectory file (``timestamp tx ty tz qx qy qz qw``), or None.
        topic: a pose topic of the trial's log (PoseStamped, PoseWithCovarianceStamped,
            Odometry, TransformStamped, TF), or None.
        tf_parent, tf_child: the transform of a TF topic (``/tf:parent->child``).
        convention: :data:`WORLD` (the ground truth's) or :data:`CAMERA`.
        offset_s: added to its stamps to put them on the camera's clock (``NAME@S``).
    """

    name: str
    path: Path | None = None
    topic: str | None = None
    tf_parent: str | None = None
    tf_child: str | None = None
    convention: str = WORLD
    offset_s: float = 0.0

    @property
    def source(self) -> str:
        """The file or topic, as given, for messages."""
        if self.path is not None:
            return str(self.path)
        frames = f":{self.tf_parent}->{self.tf_child}" if self.tf_child else ""
        return f"{self.topic}{frames}"

    def as_dict(self) -> dict[str, str | float]:
        """For run.json."""
        kind = "file" if self.path is not None else "topic"
        return {"name": self.name, kind: self.source, "convention": self.convention,
                "offset_s": self.offset_s}  # fmt: skip


def check_estimate_name(name: str, where: str) -> None:
    """Raise :class:`ConfigError` unless ``name`` is a safe, free method name."""
    if not ESTIMATE_NAME.match(name):
        raise ConfigError(
            f"{where}: estimate name {name!r} must be lower-case letters, digits and _, "
            "starting with a letter (at most 48 characters)"
        )
    if name in RESERVED_NAMES:
        raise ConfigError(
            f"{where}: estimate name {name!r} is taken (reserved: "
            f"{', '.join(sorted(RESERVED_NAMES))})"
        )


# How an --estimate is written, for messages.
ESTIMATE_FORM = "NAME[:CONVENTION][@SECONDS]=PATH or ...=/topic"


def parse_estimate(text: str, where: str = "--estimate", base: Path | None = None) -> EstimateSpec:
    """``NAME[:CONVENTION][@OFFSET_S]=PATH`` (a TUM trajectory file, relative to ``base``
    if given) or ``...=TOPIC``; CONVENTION is one of :data:`CONVENTIONS` (default world),
    OFFSET_S the seconds added to its stamps (default 0, at most a day either way).

    A value is a topic when it starts with ``/``, holds only the characters of a ROS name
    (letters, digits, ``_``, ``/``, ``~``; ``/tf:parent->child`` picks a transform of a TF
    topic) and names nothing on disk; anything else is a path.

    Raises:
        ConfigError: no ``=``, a bad or reserved name, an unknown convention, a bad
            offset, an empty value, a bad TF pair.
    """
    label, sep, value = text.partition("=")
    value = value.strip()
    if not sep or not value:
        raise ConfigError(f"{where} {text!r}: expected {ESTIMATE_FORM}")
    label, at, offset = label.partition("@")
    offset_s = _offset_s(offset.strip(), f"{where} {text!r}") if at else 0.0
    name, colon, convention = (part.strip() for part in label.partition(":"))
    check_estimate_name(name, f"{where} {text!r}")
    if colon and convention not in CONVENTIONS:
        raise ConfigError(
            f"{where} {text!r}: unknown convention {convention!r} after the name (known: "
            f"{', '.join(CONVENTIONS)})"
        )
    convention = convention or WORLD
    topic, colon, frames = value.partition(":")
    path = Path(value) if base is None else base / value
    if not _TOPIC.match(topic) or os.path.lexists(path):
        return EstimateSpec(name, path=path, convention=convention, offset_s=offset_s)
    if not colon:
        return EstimateSpec(name, topic=topic, convention=convention, offset_s=offset_s)
    parent, arrow, child = frames.partition("->")
    if not arrow or not parent.strip() or not child.strip():
        raise ConfigError(f"{where} {text!r}: a TF transform is given as /topic:parent->child")
    return EstimateSpec(name, topic=topic, tf_parent=parent.strip(), tf_child=child.strip(),
                        convention=convention, offset_s=offset_s)  # fmt: skip


# An estimate's clock offset at most (a day: as evaluation.time_offset_s).
MAX_ESTIMATE_OFFSET_S = 86_400.0


def _offset_s(text: str, where: str) -> float:
    """The ``@OFFSET_S`` of an estimate: a finite number of seconds within a day."""
    try:
        value = parse_float(text)
    except ValueError:
        value = math.nan
    if not abs(value) <= MAX_ESTIMATE_OFFSET_S:  # NaN and inf fail too
        raise ConfigError(
            f"{where}: the clock offset after '@' must be seconds within ±"
            f"{MAX_ESTIMATE_OFFSET_S:g}, got {text!r} (the form is {ESTIMATE_FORM})"
        )
    return value


def check_estimate_specs(specs: tuple[EstimateSpec, ...], where: str) -> None:
    """Raise :class:`ConfigError` when two estimates share a name."""
    names = [s.name for s in specs]
    for name in names:
        if names.count(name) > 1:
            raise ConfigError(f"{where}: estimate name {name!r} is given twice")


@dataclass(frozen=True)
class NamedTrajectory:
    """A trajectory to evaluate as the method ``name`` (a loaded :class:`EstimateSpec`)."""

    name: str
    trajectory: Trajectory3D  # on the camera's clock: its ``offset_s`` applied
    convention: str = WORLD
    offset_s: float = 0.0


def camera_to_base(
    traj: Trajectory3D, extrinsic: ExtrinsicConfig
) -> tuple[Trajectory3D, NDArray[np.float64], NDArray[np.float64]]:
    """A trajectory of camera poses in the optical convention (x right, y down, z forward,
    any world) as the poses of the level base frame the VO measures, with the vertical
    (in the trajectory's world) and the base's forward body axis to project it with.

    With C_k the camera pose (p_world = C_k p_cam) and E the camera's mounting as the VO
    takes it (:func:`vo_eval.vo.features.base_extrinsic`, ``[camera.extrinsic]`` as
    levelled), the base pose is B_k = C_k E⁻¹; the vertical is the base frame's up (−y)
    turned into the world by each B_k and averaged; the forward axis is its z.

    Raises:
        EvaluationError: the up directions do not agree (not a camera trajectory).
    """
    from scipy.spatial.transform import Rotation  # here: app.executors.HEAVY_MODULES

    cam = np.tile(np.eye(4), (len(traj), 1, 1))
    cam[:, :3, :3] = Rotation.from_quat(traj.quat_xyzw).as_matrix()
    cam[:, :3, 3] = traj.position_m
    base = cam @ np.linalg.inv(base_extrinsic(extrinsic))
    up = (base[:, :3, :3] @ np.array([0.0, -1.0, 0.0])).mean(axis=0)
    norm = float(np.linalg.norm(up))
    if not norm > 0.5:  # the base's up swings about: there is no floor to project on
        raise EvaluationError(
            f"{traj.source}: the level base frame's up, turned by the estimate's poses, "
            "keeps no one direction (is it a trajectory of camera poses, x right, y down, "
            "z forward?)"
        )
    quat = Rotation.from_matrix(base[:, :3, :3]).as_quat()
    moved = Trajectory3D(traj.stamp_ns, base[:, :3, 3], quat, traj.source)
    return moved, up / norm, np.array([0.0, 0.0, 1.0])


def estimate_from_track(name: str, track: PlanarTrack) -> Estimate:
    """A planar track at a trial's N frame stamps as an :class:`Estimate` without bounds:
    poses ``[Θ, X, Z] = [ψ − π/2, x, y]`` (the inverse of
    :func:`vo_eval.eval.evaluation.vo_pose_2d`), steps as the VO's (``pose_estimate``: L
    signed along the mid-heading, so a step back counts against the distance in every row,
    as the paper's S_vo = ΣL does)."""
    return pose_estimate(name, np.column_stack([track.yaw_rad - math.pi / 2, track.xy_m]))


def interpolate_poses(
    traj: Trajectory3D, stamps_ns: ArrayLike, max_gap_s: float
) -> tuple[Trajectory3D, NDArray[np.bool_]]:
    """``traj`` at ``stamps_ns``: position linear, rotation slerp between the samples around
    each stamp; stamps outside the span take the nearest end's pose.

    Args:
        traj: at least one pose.
        stamps_ns: (m,) int64, increasing.
        max_gap_s: a stamp between two samples farther apart is not covered.

    Returns:
        The poses (m) and covered (m,) bool: within the span (give or take
        :data:`END_TOLERANCE_NS`) and between samples at most ``max_gap_s`` apart (or on
        a sample).
    """
    q = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    t = traj.stamp_ns
    n = len(traj)
    right = np.clip(np.searchsorted(t, q, side="left"), 0, n - 1)
    on_sample = t[right] == q
    left = np.clip(right - 1, 0, n - 1)
    inside = (q >= t[0]) & (q <= t[-1]) & (t[right] - t[left] <= round(max_gap_s * 1e9))
    near_end = (np.abs(q - t[0]) <= END_TOLERANCE_NS) | (np.abs(q - t[-1]) <= END_TOLERANCE_NS)
    covered = on_sample | inside | near_end
    # Relative times keep ns precision in float64 (absolute epoch ns would not).
    tq = (np.clip(q, t[0], t[-1]) - t[0]).astype(np.float64)
    tt = (t - t[0]).astype(np.float64)
    position = np.column_stack([np.interp(tq, tt, col) for col in traj.position_m.T])
    from scipy.spatial.transform import Rotation, Slerp  # here: app.executors.HEAVY_MODULES

    rotations = Rotation.from_quat(traj.quat_xyzw)
    quat = rotations[np.zeros(q.shape[0], np.intp)].as_quat() if n == 1 else (
        Slerp(tt, rotations)(tq).as_quat()
    )
    return Trajectory3D(q, position, quat, traj.source), covered


def _seconds(stamp_ns: int) -> str:
    return f"{stamp_ns * 1e-9:.3f} s"


def check_estimates_reach(
    estimates: Sequence[NamedTrajectory],
    gt_stamps_ns: NDArray[np.int64],
    slack_s: float,
    frame_stamps_ns: NDArray[np.int64] | None = None,
) -> None:
    """Refuse, before the VO runs, an estimate that can cover no evaluated frame: the frames
    evaluated lie within the ground truth's span (``gt_stamps_ns``, on the camera's clock),
    give or take ``slack_s`` of a clock offset still to be applied, and the estimate's
    span does not meet it. With the frames' own stamps (a source knows them once open),
    the span is that of the frames inside the ground truth's: an estimate that meets the
    ground truth only before the first frame is refused too. One that meets it is checked
    frame by frame after the VO (:func:`trajectory_estimate`).

    Raises:
        EvaluationError: naming the estimate, its file or topic and both spans.
    """
    if not len(gt_stamps_ns):
        return
    reach = round(slack_s * 1e9) + END_TOLERANCE_NS
    lo, hi = int(gt_stamps_ns[0]) - reach, int(gt_stamps_ns[-1]) + reach
    what = "the ground truth's"
    if frame_stamps_ns is not None and len(frame_stamps_ns):
        inside = frame_stamps_ns[(frame_stamps_ns >= lo) & (frame_stamps_ns <= hi)]
        if len(inside):
            # The frames' span, still widened by the clock offset the sync may apply.
            lo, hi = int(inside[0]) - reach, int(inside[-1]) + reach
            what = "the frames' with ground truth"
    span = f"{_seconds(lo + reach)} to {_seconds(hi - reach)}"
    for named in estimates:
        t = named.trajectory.stamp_ns
        if len(t) and (int(t[-1]) < lo or int(t[0]) > hi):
            also = f", ±{slack_s:g} s of clock offset still to be estimated" if slack_s else ""
            moved = f" with its stamps moved by {named.offset_s:+g} s" if named.offset_s else ""
            raise EvaluationError(
                f"{named.trajectory.source}: estimate {named.name!r} spans "
                f"{_seconds(int(t[0]))} to {_seconds(int(t[-1]))}{moved}, outside {what} "
                f"{span} (both on the camera's clock{also}): it covers no frame to evaluate"
            )


def trajectory_estimate(
    name: str,
    traj: Trajectory3D,
    stamps_ns: NDArray[np.int64],
    evaluated: NDArray[np.bool_],
    up: ArrayLike,
    forward_axis: ArrayLike,
    max_gap_s: float,
    planar: bool = True,
) -> tuple[Estimate, list[str]]:
    """``traj`` associated with a trial's frames and projected on the floor (module
    docstring), and notes saying what was done.

    Args:
        name: the method name.
        traj: the trajectory, on the camera's clock.
        stamps_ns: (N,) the trial's frame stamps.
        evaluated: (N,) the frames with ground truth (at least 2).
        up: (3,) the vertical in ``traj``'s world.
        forward_axis: (3,) the body axis whose heading is the estimate's.
        max_gap_s: ``evaluation.estimate_max_gap_s``.
        planar: whether the trial's ground truth keeps to the plane ⟂ ``up``; only then
            is an estimate's own plane of motion tilted from it worth a note (a handheld
            trial's ground truth is tilted from it too).

    Raises:
        EvaluationError: a frame from the first to the last evaluated one is not covered.
    """
    at, covered = interpolate_poses(traj, stamps_ns, max_gap_s)
    idx = np.flatnonzero(evaluated)
    first, last = int(idx[0]), int(idx[-1])
    gaps = np.flatnonzero(~covered[first : last + 1]) + first
    if gaps.size:
        k = int(gaps[0])
        raise EvaluationError(
            f"{traj.source}: estimate {name!r} does not cover {gaps.size} of the frames "
            f"evaluated from {_seconds(int(stamps_ns[first]))} to "
            f"{_seconds(int(stamps_ns[last]))} (first at {_seconds(int(stamps_ns[k]))}; it "
            f"spans {_seconds(int(traj.stamp_ns[0]))} to {_seconds(int(traj.stamp_ns[-1]))}, "
            f"samples at most evaluation.estimate_max_gap_s = {max_gap_s:g} s apart)"
        )
    track = planar_track(at, up, forward_axis)
    notes = [
        f"{name}: {len(traj)} poses interpolated at the {len(stamps_ns)} "
        f"frame stamps (position linear, rotation slerp), projected on the plane normal to "
        f"up = {_vector_text(up)} with forward body axis {_vector_text(forward_axis)}"
    ]
    outside = int(np.count_nonzero(~covered))
    if outside:
        notes.append(
            f"{name}: {outside} frames outside its coverage, all outside the evaluated "
            "span, hold its nearest pose"
        )
    span = slice(first, last + 1)
    if np.ptp(at.position_m[span], axis=0).max() < _STILL_M and np.ptp(track.yaw_rad[span]) < (
        _STILL_RAD
    ):
        notes.append(
            f"{name}: does not move over the evaluated frames (under {_STILL_M * 1e3:g} mm "
            f"and {math.degrees(_STILL_RAD):g}°): a fixed transform or a stalled estimate?"
        )
    if planar and len(traj) >= 3:
        own = choose_vertical(traj, Vertical.AUTO)
        u = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
        tilt = math.degrees(math.acos(min(1.0, abs(float(own.up @ u)))))
        if tilt > _PLANE_NOTE_DEG and "weak" not in own.label:
            notes.append(
                f"{name}: its own plane of motion is {tilt:.0f}° from the vertical used "
                "(is it in another frame convention than the ground truth?)"
            )
    return estimate_from_track(name, track), notes


def odometry_vertical(odom: Trajectory3D, vertical: Vertical) -> NDArray[np.float64]:
    """The vertical of a wheel-odometry trajectory: ``evaluation.vertical`` chosen on the
    odometry itself (its ``odom`` world need not be the mocap's)."""
    return choose_vertical(odom, vertical).up


def _vector_text(v: ArrayLike) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in np.asarray(v, dtype=np.float64).tolist()) + ")"
