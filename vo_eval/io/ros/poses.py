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


# A transform whose samples never differ from its first by more than this (m, and per
# quaternion component) is constant, and taken as static: ROS 1 has no /tf_static, and a
# ROS 1 bag carries its static frames as the same transform republished on /tf.
CONSTANT_TOLERANCE = 1e-9
TF_STATIC = "/tf_static"


class TfEdge:
    """One parent → child transform of a TF topic: its stamps, and its values once they
    change (a constant transform keeps its first value only, 8 bytes a sample).

    Attributes:
        on_static_topic: published on ``/tf_static``.
        first: its first ``(x, y, z, qx, qy, qz, qw)``.
        stamps: every sample's stamp, int ns, in log order.
        values: every sample's values, flat, once one differs from ``first``; else None.
    """

    def __init__(self, parent: str, child: str, first: tuple[float, ...]) -> None:
        self.parent, self.child = parent, child
        self.on_static_topic = False
        self.first = first
        self.stamps: array[int] = array("q")
        self.values: array[float] | None = None

    def add(self, stamp: int, values: tuple[float, ...], static_topic: bool) -> None:
        self.on_static_topic |= static_topic
        self.stamps.append(stamp)
        if self.values is None:
            pairs = zip(values, self.first, strict=True)
            if all(abs(a - b) <= CONSTANT_TOLERANCE for a, b in pairs):
                return
            self.values = array("d", self.first * (len(self.stamps) - 1))
        self.values.extend(values)

    @property
    def static(self) -> bool:
        """On ``/tf_static``, or constant over all its samples."""
        return self.on_static_topic or self.values is None

    @property
    def kind(self) -> str:
        """``static`` (``/tf_static``), ``constant`` (taken as static) or ``moving``."""
        return "static" if self.on_static_topic else "constant" if self.values is None else "moving"

    def samples(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """(n,) stamps and (n, 7) values."""
        stamps = np.frombuffer(self.stamps, np.int64)
        if self.values is None:
            return stamps, np.tile(np.array(self.first, np.float64), (stamps.shape[0], 1))
        return stamps, np.frombuffer(self.values, np.float64).reshape(-1, 7)


class TfTree:
    """The transforms of a TF topic (and ``/tf_static``), by (parent, child) frame."""

    def __init__(self) -> None:
        self.edges: dict[tuple[str, str], TfEdge] = {}

    def add(
        self, parent: str, child: str, stamp: int, values: tuple[float, ...], static_topic: bool
    ) -> None:
        key = (frame_name(parent), frame_name(child))
        edge = self.edges.get(key)
        if edge is None:
            edge = self.edges[key] = TfEdge(key[0], key[1], values)
        edge.add(stamp, values, static_topic)

    def add_message(self, msg: Any, type_name: str, where: str, static_topic: bool) -> None:
        """Every transform of a decoded TF message (header stamps)."""
        for stamp, parent, child, values in _pose_samples(
            msg, type_name, 0, tp.TopicOptions(), where
        ):
            self.add(parent, child, stamp, values, static_topic)

    def ordered(self) -> list[tuple[int, TfEdge]]:
        """(depth, edge) in tree order: each root's edges depth first, children sorted."""
        below: dict[str, list[TfEdge]] = {}
        for edge in self.edges.values():
            below.setdefault(edge.parent, []).append(edge)
        children = {c for _, c in self.edges}
        out: list[tuple[int, TfEdge]] = []
        seen: set[tuple[str, str]] = set()

        def walk(frame: str, depth: int) -> None:
            for edge in sorted(below.get(frame, []), key=lambda e: e.child):
                if (edge.parent, edge.child) not in seen:  # a cycle is shown once
                    seen.add((edge.parent, edge.child))
                    out.append((depth, edge))
                    walk(edge.child, depth + 1)

        for root in sorted(set(below) - children):
            walk(root, 0)
        for edge in sorted(self.edges.values(), key=lambda e: (e.parent, e.child)):
            if (edge.parent, edge.child) not in seen:  # only inside cycles
                seen.add((edge.parent, edge.child))
                out.append((0, edge))
        return out

    def chain(self, child: str, parent: str | None, where: str) -> list[TfEdge]:
        """The edges from ``parent`` (default: the root above ``child``) down to ``child``.

        Raises:
            InputError: ``child`` is not in the tree, ``parent`` is not above it, a frame
                on the way has several parents, or the frames form a cycle.
        """
        up: dict[str, list[TfEdge]] = {}
        for edge in self.edges.values():
            up.setdefault(edge.child, []).append(edge)
        if parent == child:
            raise InputError(f"{where}: ground-truth parent and child frame are both {child!r}")
        if child not in up:
            raise InputError(
                f"{where}: no transform with child frame {child!r}"
                + (f" and parent {parent!r}" if parent else "")
            )
        out: list[TfEdge] = []
        frame = child
        while frame != parent:
            edges = up.get(frame, [])
            direct = [e for e in edges if e.parent == parent]
            if direct:
                edges = direct
            if not edges:
                if parent is None:
                    break
                path = " -> ".join([frame, *(e.child for e in reversed(out))])
                raise InputError(
                    f"{where}: frame {parent!r} is not above {child!r} in the TF tree "
                    f"(its chain: {path})"
                )
            if len(edges) > 1:
                listed = sorted(f"{e.parent}->{e.child}" for e in edges)
                raise InputError(
                    f"{where}: transforms {listed!r} all qualify; choose with --gt-parent-frame"
                )
            if any(e is edges[0] for e in out):
                raise InputError(f"{where}: the TF frames above {child!r} form a cycle")
            out.append(edges[0])
            frame = edges[0].parent
        return out[::-1]


def compose_chain(
    chain: list[TfEdge], where: str, notes: list[str]
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The poses of the chain's last child in its first parent's frame, at the stamps of
    its one moving transform (all but one must be static: none is interpolated).

    T = T_1 T_2 … T_m: p = p_1 + R_1 p_2 + …, R = R_1 R_2 …, vectorised over the stamps
    (scipy ``Rotation``, 8192 at a time). A one-edge chain is its samples unchanged. With
    no moving transform, the stamps of the non-``/tf_static`` one with most samples.

    Returns:
        (n,) stamps, (n, 7) ``x, y, z, qx, qy, qz, qw``; NaN rows where the moving
        transform has no valid pose (``_trajectory`` drops and counts them).

    Raises:
        InputError: more than one moving transform, or a static one without a rotation.
    """
    from scipy.spatial.transform import Rotation

    moving = [e for e in chain if not e.static]
    if len(moving) > 1:
        listed = [f"{e.parent}->{e.child}" for e in moving]
        raise InputError(
            f"{where}: the TF chain to {chain[-1].child!r} has {len(moving)} moving "
            f"transforms {listed!r}; only one (the mocap) can be composed with static ones"
        )
    timing = moving[0] if moving else max(
        chain, key=lambda e: (not e.on_static_topic, len(e.stamps))
    )
    stamps, values = timing.samples()
    if len(chain) == 1:
        return stamps, values
    for edge in chain:
        if edge is not timing and not 0.5 < float(np.linalg.norm(edge.first[3:])) < 2.0:
            raise InputError(
                f"{where}: static transform {edge.parent}->{edge.child} has no valid "
                f"rotation {edge.first[3:]!r}"
            )
    with np.errstate(over="ignore", invalid="ignore"):
        norms = np.linalg.norm(values[:, 3:], axis=1)
    good = np.flatnonzero(np.all(np.isfinite(values), axis=1) & (norms > 0.5) & (norms < 2.0))
    out = np.full(values.shape, np.nan)
    for start in range(0, good.shape[0], 8192):  # bounded temporaries, however long
        rows = good[start : start + 8192]
        pos = np.zeros((rows.shape[0], 3))
        rot = Rotation.identity(rows.shape[0])
        for edge in chain:
            if edge is timing:
                p, r = values[rows, :3], Rotation.from_quat(values[rows, 3:])
            else:
                p, r = np.array(edge.first[:3]), Rotation.from_quat(edge.first[3:])
            pos = pos + rot.apply(p)
            rot = rot * r
        out[rows, :3], out[rows, 3:] = pos, rot.as_quat()
    frames = " -> ".join([chain[0].parent, *(e.child for e in chain)])
    notes.append(
        f"{where}: ground truth {chain[0].parent} -> {chain[-1].child} composed along the "
        f"TF chain {frames} ({', '.join(e.kind for e in chain)}), at the stamps of "
        f"{timing.parent} -> {timing.child}"
    )
    return stamps, out


class PoseCollector:
    """Gathers the samples of one pose topic; on a TF topic every transform, and the
    ground truth is the chosen child frame's pose (composed along the tree).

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
        self.tree = TfTree()
        # Other poses: stamps and flat (x, y, z, qx, qy, qz, qw) values; compact arrays so
        # a long mocap topic costs 64 bytes a sample while the log is indexed.
        self.stamps: array[int] = array("q")
        self.flat: array[float] = array("d")

    def add(self, msg: Any, log_time: int, where: str, static_topic: bool = False) -> None:
        """One decoded message (``static_topic``: it came from ``/tf_static``)."""
        samples = _pose_samples(msg, self.type_name, log_time, self.opts, where)
        for stamp, parent, child, values in samples:
            if self.is_tf:
                self.tree.add(parent, child, stamp, values, static_topic)
            else:
                self.stamps.append(stamp)
                self.flat.extend(values)

    def trajectory(self, where: str, notes: list[str], choose: str = "") -> Trajectory3D:
        """The samples gathered, as a trajectory (a TF topic's: composed along the tree).

        Args:
            choose: how to pick one of several qualifying transforms (default: the
                ground truth's ``--gt-child-frame`` flag).
        """
        if not self.is_tf:
            if not self.stamps:
                raise InputError(f"{where}: no pose messages")
            stamps = np.frombuffer(self.stamps, np.int64)
            values = np.frombuffer(self.flat, np.float64).reshape(-1, 7)
            return _trajectory(stamps, values, where, notes)
        if self.child is not None:
            stamps, values = compose_chain(self.tree.chain(self.child, self.parent, where),
                                           where, notes)  # fmt: skip
            return _trajectory(stamps, values, where, notes)
        edges = [e for e in self.tree.edges.values() if self.parent in (None, e.parent)]
        if not edges:
            raise InputError(
                f"{where}: no transform" + (f" with parent {self.parent!r}" if self.parent else "")
            )
        if len(edges) > 1:
            listed = sorted(f"{e.parent}->{e.child}" for e in edges)
            flag = choose or "--gt-child-frame"
            raise InputError(f"{where}: transforms {listed!r} all qualify; choose with {flag}")
        return _trajectory(*edges[0].samples(), where, notes)


def _disagreeing(values: NDArray[np.float64], keep: NDArray[np.bool_]) -> str:
    """For the note on dropped repeats: how many of them (``~keep``) give another pose than
    the sample kept for their stamp (the first), and how far the farthest is; "" if none."""
    first = np.maximum.accumulate(np.where(keep, np.arange(keep.size), 0))[~keep]
    dropped = values[~keep]
    moved = np.linalg.norm(dropped[:, :3] - values[first, :3], axis=1)
    # q and -q are one rotation: the angle between them from |<q1, q2>| of unit quaternions
    q1 = values[first, 3:] / np.linalg.norm(values[first, 3:], axis=1, keepdims=True)
    q2 = dropped[:, 3:] / np.linalg.norm(dropped[:, 3:], axis=1, keepdims=True)
    turned = 2.0 * np.arccos(np.clip(np.abs(np.sum(q1 * q2, axis=1)), 0.0, 1.0))
    other = (moved > 1e-9) | (turned > 1e-9)
    if not other.any():
        return ""
    return (f" ({np.count_nonzero(other)} with another pose than the first sample of their "
            f"stamp, which is kept: up to {moved.max():.3g} m and "
            f"{np.degrees(turned.max()):.3g}° apart)")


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
        notes.append(f"{where}: dropped {np.count_nonzero(~keep)} samples repeating a timestamp"
                     + _disagreeing(values, keep))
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
