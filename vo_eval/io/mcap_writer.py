"""Results → MCAP: trajectories as ``geometry_msgs/PoseStamped`` + ``/tf`` for Foxglove.

Layout (opens in Foxglove's 3D panel with no set-up): every pose is expressed in one
fixed frame (``map``); each trajectory ``<name>`` gets

- ``/vo_eval/<name>/pose`` — ``PoseStamped`` per sample, ``header.frame_id = map``;
- ``/vo_eval/<name>/path`` — one ``nav_msgs/Path`` with the whole track, logged at its
  first stamp, so the track is drawn from the start of playback;
- ``/tf`` — ``map → <name>`` per sample, so the body frames appear in the transform tree.

Files are written to a temporary name beside the target and renamed when complete.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap_ros2.writer import Writer
from numpy.typing import ArrayLike

from vo_eval.errors import ReportError, VoEvalError
from vo_eval.io import ros_msgs
from vo_eval.io.files import atomic_file

_NAME = re.compile(r"^[A-Za-z0-9_]+$")


@contextlib.contextmanager
def atomic_output(
    dst: Path, *, overwrite: bool, error: type[VoEvalError] = ReportError
) -> Iterator[IO[bytes]]:
    """A binary file that replaces ``dst`` only if the block completes
    (:func:`vo_eval.io.files.atomic_file`), refusing to replace an existing ``dst``
    unless ``overwrite``; the folder must exist.

    Raises:
        error: ``dst`` exists and ``overwrite`` is false, or it cannot be written.
    """
    dst = Path(dst)
    if dst.exists() and not overwrite:
        raise error(f"{dst}: already exists (use --force to overwrite)")
    if not dst.parent.is_dir():
        raise error(f"{dst}: directory {str(dst.parent)!r} does not exist")
    with atomic_file(dst, error=error, make_parents=False) as fh:
        yield fh


def ros_header(stamp_ns: int, frame_id: str) -> dict[str, Any]:
    """A ``std_msgs/Header`` as the encoder takes it."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame_id}


def _pose(p: np.ndarray[Any, Any], q: np.ndarray[Any, Any]) -> dict[str, Any]:
    return {
        "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
        "orientation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])},
    }


def write_trajectories_mcap(
    path: Path,
    trajectories: Mapping[str, tuple[ArrayLike, ArrayLike, ArrayLike]],
    frame_id: str = "map",
    *,
    overwrite: bool = False,
) -> Path:
    """Write trajectories for viewing (see the module docstring for the layout).

    Args:
        path: the ``.mcap`` to write.
        trajectories: name → ``(stamps_ns (n,) int, xyz (n, 3) m, quat_xyzw (n, 4))``,
            each pose the body-to-``frame_id`` transform; names are ``[A-Za-z0-9_]+``.
        frame_id: the fixed frame the poses are expressed in.
        overwrite: replace an existing file.

    Returns:
        ``path``.

    Raises:
        ReportError: a bad name or array, or the file cannot be written.
    """
    tracks = {}
    for name, (stamps, xyz, quat) in trajectories.items():
        if not _NAME.match(name) or name == frame_id:
            raise ReportError(f"{path}: trajectory name {name!r} is not a valid topic/frame name")
        s = np.asarray(stamps, np.int64).reshape(-1)
        p = np.asarray(xyz, np.float64)
        q = np.asarray(quat, np.float64)
        if p.shape != (s.shape[0], 3) or q.shape != (s.shape[0], 4):
            raise ReportError(
                f"{path}: trajectory {name!r}: shapes {s.shape}, {p.shape}, {q.shape} "
                f"are not (n,), (n, 3), (n, 4)"
            )
        finite = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(q), axis=1)
        tracks[name] = (s[finite], p[finite], q[finite])

    events: list[tuple[int, int, str, int]] = []  # (stamp, kind order, name, index)
    for name, (s, _, _) in tracks.items():
        events.extend((int(t), 1, name, i) for i, t in enumerate(s))
        if s.shape[0]:
            events.append((int(s.min()), 0, name, -1))
    events.sort()

    with atomic_output(Path(path), overwrite=overwrite) as fh:
        writer = Writer(fh)
        pose_schema = writer.register_msgdef("geometry_msgs/msg/PoseStamped", ros_msgs.POSE_STAMPED)
        path_schema = writer.register_msgdef("nav_msgs/msg/Path", ros_msgs.PATH)
        tf_schema = writer.register_msgdef("tf2_msgs/msg/TFMessage", ros_msgs.TF_MESSAGE)
        for stamp, kind, name, i in events:
            s, p, q = tracks[name]
            if kind == 0:
                poses = [
                    {"header": ros_header(int(t), frame_id), "pose": _pose(p[j], q[j])}
                    for j, t in enumerate(s)
                ]
                msg = {"header": ros_header(stamp, frame_id), "poses": poses}
                writer.write_message(f"/vo_eval/{name}/path", path_schema, msg, stamp, stamp)
                continue
            header = ros_header(stamp, frame_id)
            pose = _pose(p[i], q[i])
            writer.write_message(
                f"/vo_eval/{name}/pose", pose_schema, {"header": header, "pose": pose}, stamp, stamp
            )
            transform = {
                "header": header,
                "child_frame_id": name,
                "transform": {"translation": pose["position"], "rotation": pose["orientation"]},
            }
            writer.write_message("/tf", tf_schema, {"transforms": [transform]}, stamp, stamp)
        writer.finish()  # type: ignore[no-untyped-call]
    return Path(path)
