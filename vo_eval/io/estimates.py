"""``--estimate`` trajectories read for a trial: TUM files and pose topics of its log.

A file is read by :func:`vo_eval.io.tum.read_tum_trajectory` (``timestamp tx ty tz qx qy
qz qw``, ``#`` comments; non-finite values, unsorted or repeated stamps refused); a topic
is read in the log's one pass at opening (``TopicOptions.estimate_topics``) by the same
pose readers as the ground truth (:mod:`vo_eval.io.ros.poses`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from vo_eval.errors import InputError
from vo_eval.eval.estimates import EstimateSpec, NamedTrajectory
from vo_eval.frames import FrameSource
from vo_eval.io.tum import read_tum_trajectory
from vo_eval.trajectory import Trajectory3D

TopicKey = tuple[str, str | None, str | None]  # (topic, tf_parent, tf_child)


def estimate_topics(specs: Sequence[EstimateSpec]) -> tuple[TopicKey, ...]:
    """The ``TopicOptions.estimate_topics`` of ``specs``' topic estimates."""
    return tuple(
        dict.fromkeys((s.topic, s.tf_parent, s.tf_child) for s in specs if s.topic is not None)
    )


def read_estimate_file(spec: EstimateSpec) -> Trajectory3D:
    """A file estimate's trajectory.

    Raises:
        InputError: naming the estimate and the file.
    """
    try:
        return read_tum_trajectory(Path(spec.source))
    except InputError as exc:
        raise InputError(f"estimate {spec.name!r}: {exc}") from exc


def load_estimates(specs: Sequence[EstimateSpec], source: FrameSource) -> list[NamedTrajectory]:
    """Every estimate of a trial, read from its file or from the opened ``source``.

    Raises:
        InputError: a file is unusable, or a topic is named for an input without topics.
    """
    out = []
    for spec in specs:
        if spec.path is not None:
            traj = read_estimate_file(spec)
        else:
            read = getattr(source, "estimate", None)
            if read is None:
                raise InputError(
                    f"{source.path}: estimate {spec.name!r} names topic {spec.topic!r} (no file "
                    "or folder of that name exists), but this input is not a ROS log (give a "
                    "TUM trajectory file instead)"
                )
            traj = read(spec.topic, spec.tf_parent, spec.tf_child)
        out.append(NamedTrajectory(spec.name, traj.shifted(spec.offset_s), spec.convention,
                                   spec.offset_s))  # fmt: skip
    return out
