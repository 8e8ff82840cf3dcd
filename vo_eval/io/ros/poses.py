"""Poses from decoded ROS messages: ``geometry_msgs/PoseStamped``,
``geometry_msgs/PoseWithCovarianceStamped``, ``geometry_msgs/TransformStamped``,
``tf2_msgs/TFMessage`` and ROS 1 ``tf/tfMessage`` (with the choice of the child/parent
frame pair) and ``nav_msgs/Odometry`` → :class:`Trajectory3D`.
"""

from __future__ import annotations

from array import array
from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vo_eval.errors import InputError
from vo_eval.io import topics as tp
from vo_eval.io.ros.fields import get_float, get_items, get_stamp_ns, get_str
from vo_eval.trajectory import Trajectory3D


def _pose_samples(
    msg: Any, type_name: str, log_time: int, opts: tp.TopicOptions, where: str
) -> Iterator[tuple[int, str, str, tuple[float, ...]]]:
    """(stamp_ns, parent, child, (x, y, z, qx, qy, qz, qw)) of one pose-carrying message."""

    def sample(
        m: Any, child: str, position: str, rotation: str
    ) -> tuple[int, str, str, tuple[float, ...]]:
        stamp = log_time if opts.use_log_time else get_stamp_ns(m, "header.stamp", where)
        values = tuple(get_float(m, f"{position}.{c}", where) for c in "xyz") + tuple(
            get_float(m, f"{rotation}.{c}", where) for c in "xyzw"
        )
        return stamp, get_str(m, "header.frame_id", where), child, values

    name = tp.message_kind(type_name)
    if name == tp.POSE_STAMPED:
        yield sample(msg, "", "pose.position", "pose.orientation")
    elif name == tp.POSE_WITH_COVARIANCE_STAMPED:
        yield sample(msg, "", "pose.pose.position", "pose.pose.orientation")
    elif name == tp.ODOMETRY:
        child = get_str(msg, "child_frame_id", where)
        yield sample(msg, child, "pose.pose.position", "pose.pose.orientation")
    elif name == tp.TRANSFORM_STAMPED:
        child = get_str(msg, "child_frame_id", where)
        yield sample(msg, child, "transform.translation", "transform.rotation")
    elif name == tp.TF_MESSAGE:
        for tr in get_items(msg, "transforms", where):
            child = get_str(tr, "child_frame_id", where)
            yield sample(tr, child, "transform.translation", "transform.rotation")


def frame_name(name: str) -> str:
    """A TF frame id as compared: without surrounding blanks and a leading slash (ROS 1)."""
    return name.strip().lstrip("/")


class PoseCollector:
    """Gathers the samples of one pose topic, choosing the TF child/parent pair.

    Args:
        frames: the (parent, child) TF frames wanted; ``None`` each: any.
    """

    def __init__(
        self,
        topic: str,
        type_name: str,
        opts: tp.TopicOptions,
        frames: tuple[str | None, str | None],
    ) -> None:
        self.topic, self.type_name, self.opts = topic, type_name, opts
        parent, child = frames
        self.child = frame_name(child) if child else None
        self.parent = frame_name(parent) if parent else None
        self.is_tf = tp.message_kind(type_name) in (tp.TF_MESSAGE, tp.TRANSFORM_STAMPED)
        # (parent, child) → stamps, flat (x, y, z, qx, qy, qz, qw) values; compact arrays so
        # a long mocap topic costs 64 bytes a sample while the log is indexed
        self.samples: dict[tuple[str, str], tuple[array[int], array[float]]] = {}

    def add(self, msg: Any, log_time: int, where: str) -> None:
        samples = _pose_samples(msg, self.type_name, log_time, self.opts, where)
        for stamp, parent, child, values in samples:
            key = (frame_name(parent), frame_name(child)) if self.is_tf else ("", "")
            if self.is_tf and self.child is not None and key[1] != self.child:
                continue
            if self.is_tf and self.parent is not None and key[0] != self.parent:
                continue
            stamps, flat = self.samples.setdefault(key, (array("q"), array("d")))
            stamps.append(stamp)
            flat.extend(values)

    def trajectory(self, where: str, notes: list[str], choose: str = "") -> Trajectory3D:
        """The samples gathered, as a trajectory.

        Args:
            choose: how to pick one of several qualifying transforms (default: the
                ground truth's ``--gt-parent-frame`` / ``--gt-child-frame`` flags).
        """
        if self.is_tf:
            pairs = sorted(self.samples)
            listed = [f"{p}->{c}" for p, c in pairs]
            if not pairs:
                raise InputError(
                    f"{where}: no transform with child frame {self.child!r}"
                    + (f" and parent {self.parent!r}" if self.parent else "")
                )
            if len(pairs) > 1:
                flag = choose or ("--gt-parent-frame" if self.child else "--gt-child-frame")
                raise InputError(f"{where}: transforms {listed!r} all qualify; choose with {flag}")
        if not self.samples:
            raise InputError(f"{where}: no pose messages")
        stamps, flat = next(iter(self.samples.values()))
        return _trajectory(
            np.frombuffer(stamps, np.int64),
            np.frombuffer(flat, np.float64).reshape(-1, 7),
            where,
            notes,
        )


def _trajectory(
    stamps: NDArray[np.int64], values: NDArray[np.float64], where: str, notes: list[str]
) -> Trajectory3D:
    """Sorted, de-duplicated, finite, unit-quaternion samples as a :class:`Trajectory3D`.

    Args:
        stamps: (n,) int ns.
        values: (n, 7) ``x, y, z, qx, qy, qz, qw``.
    """
    with np.errstate(over="ignore", invalid="ignore"):  # a damaged value: an inf norm
        norms = np.linalg.norm(values[:, 3:], axis=1)
    # Mocap drivers report a lost body as NaN or a zero quaternion; those samples carry no
    # pose, nor does one whose quaternion is too large to normalise.
    good = np.all(np.isfinite(values), axis=1) & (norms > 0.5) & np.isfinite(norms)
    if np.count_nonzero(~good):
        notes.append(f"{where}: dropped {np.count_nonzero(~good)} samples without a valid pose")
    stamps, values, norms = stamps[good], values[good], norms[good]
    order = np.argsort(stamps, kind="stable")
    stamps, values, norms = stamps[order], values[order], norms[order]
    keep = np.ones(stamps.shape[0], bool)
    keep[1:] = np.diff(stamps) > 0
    if np.count_nonzero(~keep):
        notes.append(f"{where}: dropped {np.count_nonzero(~keep)} samples repeating a timestamp")
    values, norms = values[keep], norms[keep]
    # Renormalise only quaternions that are not unit to double precision, so that poses
    # written from an already normalised trajectory read back bit for bit.
    quat = values[:, 3:].copy()
    off = np.abs(norms - 1.0) > 8 * np.finfo(np.float64).eps
    quat[off] /= norms[off, None]
    return Trajectory3D(
        stamp_ns=stamps[keep],
        position_m=values[:, :3].copy(),
        quat_xyzw=quat,
        source=where,
    )
