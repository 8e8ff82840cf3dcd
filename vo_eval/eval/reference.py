"""The trial's reference: the ground truth every estimate of a trial is compared with.

Three stages of :func:`vo_eval.runner.evaluate_trial`, each with a typed result:

1. :func:`prepare_ground_truth` → :class:`GroundTruth`: the mocap trajectory shifted by
   ``evaluation.time_offset_s``, its vertical chosen, on the floor and smoothed;
2. :func:`synchronise` → :class:`ClockSync`: the mocap/camera clock offset from the yaw
   rates, the ground truth shifted by it when ``evaluation.apply_time_offset``;
3. :func:`evaluation_window` → :class:`Window`: the frames evaluated, the ground truth
   there (the :class:`~vo_eval.eval.evaluation.Reference`), its noise and planarity.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vo_eval.config import Config, EvaluationConfig, PriorKind, Smoothing
from vo_eval.errors import EvaluationError
from vo_eval.eval.evaluation import BACKWARD_NOTE_SHARE, Reference, backward_share
from vo_eval.eval.groundtruth import (
    Planarity,
    PlanarTrack,
    VerticalChoice,
    choose_vertical,
    ground_truth_noise,
    interpolate_track,
    is_planar,
    planar_track,
    planarity,
    smooth_track,
)
from vo_eval.eval.timesync import OffsetEstimate, estimate_time_offset
from vo_eval.frames import FrameSource
from vo_eval.trajectory import Trajectory3D


@dataclass(frozen=True)
class GroundTruth:
    """The trial's mocap trajectory, ready to compare with.

    Attributes:
        raw: as read, its stamps shifted by the clock offsets applied so far.
        vertical: the world's up and how it was chosen.
        forward: the body axis the VO heading refers to (``evaluation.gt_forward_axis``),
            or None to choose one.
        planar: ``raw`` projected on the floor (the mocap noise is read from it).
        smoothing_window_s, smoothing: how :attr:`track` smooths it.
    """

    raw: Trajectory3D
    vertical: VerticalChoice
    forward: tuple[float, float, float] | None
    planar: PlanarTrack
    smoothing_window_s: float
    smoothing: Smoothing

    @functools.cached_property
    def track(self) -> PlanarTrack:
        """``planar`` smoothed before differencing: what the metrics use. Smoothed when
        first asked for, after the VO unless the prior is the ground truth's: the
        evaluation's libraries are then loaded (app.executors.LATER_MODULES)."""
        return smooth_track(self.planar, self.smoothing_window_s, self.smoothing)


def _on_the_floor(
    raw: Trajectory3D,
    vertical: VerticalChoice,
    forward: tuple[float, float, float] | None,
    ev: EvaluationConfig,
) -> GroundTruth:
    planar = planar_track(raw, vertical.up, forward)
    return GroundTruth(raw, vertical, forward, planar, ev.smoothing_window_s, ev.smoothing)


def prepare_ground_truth(name: str, source: FrameSource, ev: EvaluationConfig) -> GroundTruth:
    """The source's ground truth shifted by ``evaluation.time_offset_s``, its vertical
    chosen, projected on the floor and smoothed (SPEC, "Ground truth").

    Raises:
        EvaluationError: the source has no ground truth.
    """
    raw = source.ground_truth()
    if raw is None:
        raise EvaluationError(
            f"{name}: no ground truth (groundtruth.txt or a pose topic) to evaluate against"
        )
    raw = raw.shifted(ev.time_offset_s)
    forward = ev.gt_forward_axis if any(ev.gt_forward_axis) else None
    return _on_the_floor(raw, choose_vertical(raw, ev.vertical), forward, ev)


def shift_ground_truth(gt: GroundTruth, offset_s: float, ev: EvaluationConfig) -> GroundTruth:
    """``gt`` with its stamps moved by ``offset_s`` more (the vertical is kept)."""
    return _on_the_floor(gt.raw.shifted(offset_s), gt.vertical, gt.forward, ev)


@dataclass(frozen=True)
class ClockSync:
    """The mocap/camera clock offset from the yaw rates (``vo_eval.eval.timesync``).

    Attributes:
        estimate: what the correlation found.
        applied: whether the ground truth was shifted by it
            (``evaluation.apply_time_offset`` and a reliable estimate).
        text: the estimate in words, for run.json.
        notes: what the trial's notes say about it.
    """

    estimate: OffsetEstimate
    applied: bool
    text: str
    notes: tuple[str, ...]


def synchronise(
    stamps_ns: NDArray[np.int64], heading_rad: NDArray[np.float64], gt: GroundTruth, cfg: Config
) -> tuple[ClockSync, GroundTruth]:
    """Estimate the clock offset between the VO's ``heading_rad`` at ``stamps_ns`` and the
    ground truth; the ground truth shifted by it when ``evaluation.apply_time_offset``."""
    ev = cfg.evaluation
    sync = estimate_time_offset(stamps_ns, heading_rad, gt.track.stamp_ns, gt.track.yaw_rad)
    applied = ev.apply_time_offset and sync.reliable
    if applied:
        gt = shift_ground_truth(gt, sync.offset_s, ev)
    text = (
        f"clock offset estimate {sync.offset_s:+.4f} s (yaw-rate correlation "
        f"{sync.correlation:.3f}), {'applied' if applied else 'not applied'}"
        if sync.reliable
        else f"no reliable clock offset estimate ({sync.reason})"
    )
    notes = [text] if applied or (ev.apply_time_offset and not sync.reliable) else []
    if applied and cfg.prior.kind is PriorKind.GROUND_TRUTH:
        notes.append("the ground-truth prior used the ground truth before the offset")
    return ClockSync(sync, applied, text, tuple(notes)), gt


@dataclass(frozen=True)
class Window:
    """The frames evaluated and the ground truth over them.

    Attributes:
        at_frames: the ground truth at every frame stamp (NaN where not valid).
        reference: the ground truth at the evaluated frames, with its noise.
        planarity: the ground truth's departure from the plane over the window.
        planar: whether that is within ``evaluation.planar_max_*``.
        planar_text: why the trial is not planar ("" when it is).
        notes: frames excluded, the noise not estimated, not planar.
        row_notes: what every row of the trial says too (a ground truth that reverses).
    """

    at_frames: PlanarTrack
    reference: Reference
    planarity: Planarity
    planar: bool
    planar_text: str
    notes: tuple[str, ...]
    row_notes: tuple[str, ...] = ()


# No indoor robot or handheld camera moves faster (m/s): a ground truth that does between
# two samples holds a mocap glitch (a swapped marker set), or positions not in metres.
MAX_PLAUSIBLE_SPEED_M_S = 10.0
_TOO_FAST = f"the ground truth moves faster than {MAX_PLAUSIBLE_SPEED_M_S:g} m/s"


def _implausible_speed(raw: Trajectory3D, first_ns: int, last_ns: int) -> tuple[str, ...]:
    """A row note when the ground truth between the frames ``first_ns``..``last_ns``
    moves faster than :data:`MAX_PLAUSIBLE_SPEED_M_S` between two of its samples."""
    lo = max(int(np.searchsorted(raw.stamp_ns, first_ns, side="right")) - 1, 0)
    hi = int(np.searchsorted(raw.stamp_ns, last_ns, side="left")) + 1
    t_s = (raw.stamp_ns[lo:hi] - raw.stamp_ns[lo]) * 1e-9
    if t_s.shape[0] < 2:
        return ()
    speed = np.linalg.norm(np.diff(raw.position_m[lo:hi], axis=0), axis=1) / np.diff(t_s)
    fast = np.flatnonzero(speed > MAX_PLAUSIBLE_SPEED_M_S)
    if fast.size == 0:
        return ()
    return (
        f"the ground truth moves at up to {float(speed.max()):.3g} m/s between two samples "
        f"({fast.size} of {speed.size} steps faster than {MAX_PLAUSIBLE_SPEED_M_S:g} m/s, the "
        f"first {t_s[fast[0]]:.3f} s after the first frame): a mocap glitch, or positions "
        "not in metres? Its percentages are not to be trusted",
    )


def evaluation_window(
    name: str, gt: GroundTruth, stamps_ns: NDArray[np.int64], ev: EvaluationConfig
) -> Window:
    """The frames with ground truth within ``evaluation.max_gap_s``, the ground truth
    there, the mocap noise it carries and its planarity between the first and the last.

    Raises:
        EvaluationError: fewer than 2 frames have ground truth.
    """
    at, valid = interpolate_track(gt.track, stamps_ns, ev.max_gap_s)
    idx = np.flatnonzero(valid)
    if len(idx) < 2:
        raise EvaluationError(
            f"{name}: ground truth {gt.raw.source!r} overlaps only {len(idx)} of "
            f"{len(stamps_ns)} frames within evaluation.max_gap_s = {ev.max_gap_s} s"
        )
    notes = []
    excluded = len(stamps_ns) - len(idx)
    if excluded:
        notes.append(f"{excluded} frames excluded: no ground truth within {ev.max_gap_s} s")
    evaluated = at.take(idx)
    # Mocap noise from the trial's own smoothing residual, and the path it alone makes at
    # the evaluated frames (SPEC, "Ground truth near its noise").
    noise = ground_truth_noise(
        gt.planar, evaluated.stamp_ns, ev.smoothing_window_s, ev.smoothing, ev.max_gap_s
    )
    if noise.n_samples == 0:
        notes.append(
            f"mocap noise not estimated (smoothing window {ev.smoothing_window_s:g} s gives "
            "no residual to read it from): percentages are not checked against it"
        )
    plan = planarity(gt.raw, gt.vertical.up, int(stamps_ns[idx[0]]), int(stamps_ns[idx[-1]]))
    planar_ok, planar_text = is_planar(plan, ev)
    if not planar_ok:
        notes.append(planar_text)
    back = backward_share(evaluated.xy_m, evaluated.yaw_rad)
    row_notes: tuple[str, ...] = (
        (f"the ground truth moves backward over {100 * back:.0f} % of its path: S_vo = ΣL "
         "is signed while S_gt is a path length, so every step back reads as distance short",)
        if back > BACKWARD_NOTE_SHARE else ()
    )  # fmt: skip
    fast = _implausible_speed(gt.raw, int(stamps_ns[idx[0]]), int(stamps_ns[idx[-1]]))
    row_notes += fast
    return Window(
        at, Reference(valid, evaluated, noise, _TOO_FAST if fast else ""),
        plan, planar_ok, planar_text, tuple(notes) + row_notes, row_notes,
    )  # fmt: skip
