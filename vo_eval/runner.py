"""One function per trial: frames → odometry → evaluation → a :class:`TrialResult`.

This module is the library side of ``vo-eval run``; it reads nothing but what a
frame source hands it and writes nothing (``vo_eval.io.results`` writes). It knows
nothing of threads: the caller may hand it the frames (``vo_eval.app.executors``
decodes them in a background thread).

:func:`evaluate_trial` runs these stages in order, each a function with a typed result:

1. :func:`logged_camera` — a log's CameraInfo overrides the config's intrinsics;
2. :func:`~vo_eval.eval.reference.prepare_ground_truth` → ``GroundTruth``: the vertical,
   the floor track, smoothed (stages 2, 6 and 7: :mod:`vo_eval.eval.reference`);
3. :func:`make_trial_prior` → the motion prior (ground truth, wheel odometry, the VO);
4. :func:`levelled_extrinsic` → pitch and roll from the accelerometer, if asked;
5. :func:`run_vo` → :class:`~vo_eval.vo.odometry.OdometryResult`, then one
   :class:`~vo_eval.eval.evaluation.Estimate` per method (:func:`vo_estimate`);
6. :func:`~vo_eval.eval.reference.synchronise` → ``ClockSync``: the clock offset, the ground
   truth shifted;
7. :func:`~vo_eval.eval.reference.evaluation_window` → ``Window``: the ground truth at the
   evaluated frames, its noise and planarity;
8. :func:`other_estimates` → the rows of other sources (:mod:`vo_eval.eval.estimates`): the
   trial's wheel odometry (``evaluation.wheel_odometry_row``) and the ``--estimate``
   trajectories, at the frames;
9. :func:`vo_eval.eval.evaluation.evaluate_method` per estimate → its
   :class:`~vo_eval.schema.SummaryRow` and series.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vo_eval.config import Config, EvaluationConfig, ExtrinsicConfig, PriorKind, Weighting
from vo_eval.errors import EvaluationError, InputError
from vo_eval.eval.baselines import OpenCvOdometry
from vo_eval.eval.estimates import (
    CAMERA,
    WHEEL_FORWARD_AXIS,
    NamedTrajectory,
    camera_to_base,
    check_estimates_reach,
    odometry_vertical,
    trajectory_estimate,
)
from vo_eval.eval.evaluation import Estimate, MethodMetrics, Reference, evaluate_method
from vo_eval.eval.groundtruth import (
    GroundTruthNoise,
    PlanarTrack,
    heading_axis,
    interpolate_track,
    planar_track,
)
from vo_eval.eval.reference import (
    ClockSync,
    GroundTruth,
    Window,
    evaluation_window,
    prepare_ground_truth,
    synchronise,
)
from vo_eval.eval.timesync import MAX_OFFSET_S
from vo_eval.frames import FrameSource, RGBDFrame
from vo_eval.schema import (
    WHEEL_ODOMETRY,
    GroundTruthSeries,
    MethodSeries,
    SummaryRow,
    ordered_methods,
    series_columns,
)
from vo_eval.timing import Laps
from vo_eval.vo.features import (
    FeatureExtractor,
    Features,
    level_from_gravity,
)
from vo_eval.vo.kinematics import integrate_poses
from vo_eval.vo.odometry import MotionPrior, OdometryResult, make_prior, run_odometry

# A trial is noted when more than this fraction of its frames fell back to the prior.
FALLBACK_NOTE_FRACTION = 0.05
# Frames with fewer than prior.min_matches matches, where the median frame has this many
# times more, are noted as the prior's miss (a lost lock), not the scene's few features.
WEAK_PRIOR_FACTOR = 5
# Gravity is minus the mean specific force over the first this many accelerometer
# samples: the trial's first second or so, before the robot accelerates.
LEVELLING_SAMPLES = 200


@dataclass(frozen=True)
class MethodResult:
    """One method's trajectory and metrics on one trial.

    Attributes:
        method: the VO weighting, None for another source (wheel odometry, an estimate).
        poses: (N, 3) ``[Θ, X, Z]`` per frame (E15 convention).
        row: its summary row (``row.method`` is its name).
    """

    method: Weighting | None
    poses: NDArray[np.float64]
    row: SummaryRow

    @property
    def name(self) -> str:
        """The summary's ``method``."""
        return self.row.method


@dataclass(frozen=True)
class TrialResult:
    """Everything ``run`` writes for one trial."""

    name: str
    odometry: OdometryResult
    methods: list[MethodResult]  # the VO's weightings
    valid: NDArray[np.bool_]  # (n,) frames with ground truth within max_gap
    gt_at_frames: PlanarTrack  # ground truth interpolated at all frame stamps
    reference: Reference  # what every method was scored against (evaluate_method)
    # series.csv columns (evaluated frames): "stamp_ns" int64 (exact ns, as frames.csv),
    # the rest float64.
    series: dict[str, NDArray[np.int64] | NDArray[np.float64]]
    notes: list[str] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    timing_s: dict[str, float] = field(default_factory=dict)  # stage → wall time (s)
    others: list[MethodResult] = field(default_factory=list)  # wheel odometry, estimates

    @property
    def every_method(self) -> list[MethodResult]:
        """The VO's weightings, then the other sources: the summary's rows in order."""
        return [*self.methods, *self.others]


# --------------------------------------------------------------------------- stages


def logged_camera(source: FrameSource, cfg: Config) -> tuple[Config, str]:
    """``cfg`` with the intrinsics the log carries (its CameraInfo), and a note when they
    differ from the config's ("" otherwise)."""
    logged = source.camera()
    if logged is None:
        return cfg, ""
    cam = cfg.camera
    note = ""
    if (logged.fx, logged.fy, logged.cx, logged.cy, logged.distortion) != (
        cam.fx, cam.fy, cam.cx, cam.cy, cam.distortion,
    ):  # fmt: skip
        note = (
            f"intrinsics from the log's CameraInfo override the config: fx {logged.fx:g}, "
            f"fy {logged.fy:g}, cx {logged.cx:g}, cy {logged.cy:g}, distortion "
            f"{list(logged.distortion)}"
        )
    return dataclasses.replace(cfg, camera=logged), note


def _step_function(
    track: PlanarTrack, max_gap_s: float
) -> Callable[[int, int], tuple[float, float] | None]:
    """(L̂, θ̂) between two stamps from a planar track: chord length and heading change."""

    def step(t0: int, t1: int) -> tuple[float, float] | None:
        at, ok = interpolate_track(track, np.array([t0, t1], dtype=np.int64), max_gap_s)
        if not bool(np.all(ok)):
            return None
        length = float(np.linalg.norm(at.xy_m[1] - at.xy_m[0]))
        return length, float(at.yaw_rad[1] - at.yaw_rad[0])

    return step


def make_trial_prior(
    name: str, source: FrameSource, cfg: Config, gt: GroundTruth
) -> tuple[MotionPrior, str]:
    """The configured motion prior and the file or topic its steps come from ("" for a
    prior of the VO's own).

    Raises:
        EvaluationError: ``prior.kind = 'wheel_odometry'`` on a log without it.
    """
    max_gap_s = cfg.evaluation.max_gap_s
    if cfg.prior.kind is PriorKind.GROUND_TRUTH:
        return make_prior(cfg, _step_function(gt.track, max_gap_s)), gt.raw.source
    if cfg.prior.kind is PriorKind.WHEEL_ODOMETRY:
        odom = source.odometry()
        if odom is None:
            raise EvaluationError(
                f"{name}: prior.kind = 'wheel_odometry' but the trial has no wheel odometry "
                "(odometry.txt, or an Odometry topic that is not the ground truth or an "
                "--estimate; name one with --odom-topic)"
            )
        up = odometry_vertical(odom, cfg.evaluation.vertical)
        return make_prior(cfg, _step_function(planar_track(odom, up), max_gap_s)), odom.source
    return make_prior(cfg, None), ""


def levelled_extrinsic(name: str, source: FrameSource, cfg: Config) -> tuple[ExtrinsicConfig, str]:
    """The camera extrinsic, its pitch and roll from the accelerometer when
    ``camera.extrinsic.level_from_accelerometer`` is set, and a note saying so.

    Raises:
        EvaluationError: levelling is asked for but the log has no accelerometer, or its
            first samples do not average to gravity.
    """
    extrinsic = cfg.camera.extrinsic
    if not extrinsic.level_from_accelerometer:
        return extrinsic, ""
    acc = source.accelerometer()
    if acc is None:
        raise EvaluationError(
            f"{name}: camera.extrinsic.level_from_accelerometer is set but the log "
            "has no accelerometer data"
        )
    first = acc[:LEVELLING_SAMPLES, 1:4]
    gravity = -np.mean(first, axis=0) if np.all(np.abs(first) < 1e4) else np.full(3, np.inf)
    if not 1.0 < float(np.linalg.norm(gravity)) < 1e3:  # m/s²; gravity is 9.81
        raise EvaluationError(
            f"{name}: the accelerometer's first {len(first)} samples do not average to "
            f"gravity ({np.linalg.norm(gravity):.3g} m/s²); cannot level the camera with them"
        )
    lev = level_from_gravity(gravity)
    note = (
        f"levelled from the accelerometer: pitch {math.degrees(lev.pitch_rad):.2f} deg, "
        f"roll {math.degrees(lev.roll_rad):.2f} deg"
    )
    return (
        ExtrinsicConfig(
            pitch_rad=lev.pitch_rad,
            roll_rad=lev.roll_rad,
            offset_m=extrinsic.offset_m,
            level_from_accelerometer=True,
        ),
        note,
    )


def run_vo(
    name: str,
    frames: Iterable[RGBDFrame],
    cfg: Config,
    prior: MotionPrior,
    extrinsic: ExtrinsicConfig,
    progress: Callable[[int], None] | None = None,
    cut: str = "",
) -> OdometryResult:
    """Features of every frame, then the VO over them (:func:`run_odometry`).

    Raises:
        EvaluationError: fewer than 2 frames (saying ``cut``, where a log cut or damaged
            early stops).
    """
    extract = FeatureExtractor(
        cfg.features, cfg.camera, cfg.sensor, extrinsic, cfg.matching.correspondence
    )

    def features() -> Iterator[tuple[int, Features]]:
        size: tuple[int, ...] = ()
        first = ""
        for frame in frames:
            if not size:
                size, first = frame.bgr.shape[:2], f"{frame.source} at {frame.stamp_ns} ns"
            if frame.bgr.shape[:2] != size:
                # One set of intrinsics cannot hold for both: the numbers would be wrong.
                raise InputError(
                    f"{frame.source}: frame at {frame.stamp_ns} ns is {frame.bgr.shape[1]}x"
                    f"{frame.bgr.shape[0]}, the first frame ({first}) {size[1]}x{size[0]}: "
                    "a trial is one camera at one resolution"
                )
            yield frame.stamp_ns, extract(frame.bgr, frame.depth_m, frame.detection)

    odo = run_odometry(features(), cfg, prior, progress, extract)
    if len(odo) < 2:
        raise EvaluationError(
            f"{name}: needs at least 2 frames, got {len(odo)}" + (f"; {cut}" if cut else "")
        )
    return odo


def vo_estimate(
    odo: OdometryResult, method: Weighting, doubtful: NDArray[np.bool_] | None = None
) -> Estimate:
    """One weighting of the VO as an :class:`Estimate`: its steps, their bounds, the
    poses they integrate to (E15), the steps that took the prior and ``doubtful``, the
    steps on few, likely wrong, matches (:func:`doubtful_steps`; the same for every
    weighting)."""
    length_m, theta_rad = odo.steps(method)
    d_length_m, d_theta_rad = odo.step_bounds(method)
    return Estimate(
        name=method.value,
        poses=integrate_poses(theta_rad, length_m),  # E15
        L_m=length_m,
        theta12_rad=theta_rad,
        d_L_m=d_length_m,
        d_theta12_rad=d_theta_rad,
        fallback=odo.column("fallback")[1:],
        doubtful=doubtful,
    )


def weak_steps(odo: OdometryResult, min_matches: int) -> NDArray[np.bool_]:
    """(N−1,) the steps measured on 1 to ``min_matches`` − 1 matches (``prior.min_matches``:
    too few to update the constant-velocity prior)."""
    fallback = odo.column("fallback")[1:].astype(bool)
    weak: NDArray[np.bool_] = ~fallback & (odo.column("n_matches")[1:] < min_matches)
    return weak


def doubtful_steps(odo: OdometryResult, min_matches: int) -> NDArray[np.bool_]:
    """(N−1,) the weak steps (:func:`weak_steps`) of a trial whose median step has
    :data:`WEAK_PRIOR_FACTOR` times ``min_matches`` matches: there the prior has most
    likely missed the motion and the few matches left are wrong ones, not a scene with
    few features; all False otherwise."""
    weak = weak_steps(odo, min_matches)
    return weak if _prior_missed(_usual_matches(odo), min_matches) else np.zeros_like(weak)


def _usual_matches(odo: OdometryResult) -> float:
    """The median step's match count."""
    return float(np.median(odo.column("n_matches")[1:]))


def _prior_missed(usual: float, min_matches: int) -> bool:
    """Whether a trial whose median step has ``usual`` matches has its weak steps from a
    prior that missed the motion (:data:`WEAK_PRIOR_FACTOR`), not from a scene with few
    features."""
    return usual >= WEAK_PRIOR_FACTOR * min_matches


def other_estimates(
    name: str,
    source: FrameSource,
    cfg: Config,
    gt: GroundTruth,
    stamps_ns: NDArray[np.int64],
    window: Window,
    estimates: Sequence[NamedTrajectory] = (),
    extrinsic: ExtrinsicConfig | None = None,
) -> tuple[list[tuple[Estimate, list[str], str]], list[str]]:
    """The other sources' estimates at the frames (:mod:`vo_eval.eval.estimates`), each with
    the notes saying how it was made and its file or topic, and the trial's notes (a row
    left out, and why).

    The wheel odometry (``evaluation.wheel_odometry_row``) is projected with its own
    vertical (as for the prior) and the base frame's x forward; a trial without it, or
    whose odometry does not cover the evaluated frames, has no such row (a note says
    why). The ``estimates`` are in the ground truth's convention (its vertical and forward
    axis) or in the camera's (:func:`~vo_eval.eval.estimates.camera_to_base` with the
    trial's ``extrinsic``, as levelled; default the config's).

    Raises:
        EvaluationError: an estimate does not cover the evaluated frames.
    """
    ev = cfg.evaluation
    valid = window.reference.valid
    out: list[tuple[Estimate, list[str], str]] = []
    notes: list[str] = []
    if ev.wheel_odometry_row:
        try:
            odom = source.odometry()
            if odom is not None:
                up = odometry_vertical(odom, ev.vertical)
                est, said = trajectory_estimate(WHEEL_ODOMETRY, odom, stamps_ns, valid, up,
                                                WHEEL_FORWARD_AXIS, ev.estimate_max_gap_s,
                                                window.planar)  # fmt: skip
                out.append((est, said, odom.source))
        except (InputError, EvaluationError) as exc:
            notes.append(f"no {WHEEL_ODOMETRY} row: {exc}")
    if estimates:
        up = gt.vertical.up
        forward = heading_axis(gt.raw, up, gt.forward)
        mount = extrinsic or cfg.camera.extrinsic
        for named in estimates:
            traj, its_up, its_forward = named.trajectory, up, forward
            if named.convention == CAMERA:
                traj, its_up, its_forward = camera_to_base(traj, mount)
            est, said = trajectory_estimate(named.name, traj, stamps_ns, valid, its_up,
                                            its_forward, ev.estimate_max_gap_s,
                                            window.planar)  # fmt: skip
            if named.convention == CAMERA:
                said.append(f"{named.name}: camera poses (x right, y down, z forward) taken to "
                            "the level base frame with the camera's mounting, as the VO "
                            "levels it")  # fmt: skip
            if named.offset_s:
                said.append(f"{named.name}: its stamps moved by {named.offset_s:+.6g} s onto "
                            "the camera's clock")  # fmt: skip
            out.append((est, said, named.trajectory.source))
    return out, notes


@dataclass(frozen=True)
class OdometryStats:
    """How often the VO had to take the prior, over a trial's steps.

    Attributes:
        fallback_frames: steps without a usable match.
        fallback_fraction: their share of the steps.
        mean_matches: matches per step.
        note: a note when the fallbacks exceed :data:`FALLBACK_NOTE_FRACTION`, else "".
    """

    fallback_frames: int
    fallback_fraction: float
    mean_matches: float
    note: str


def odometry_stats(odo: OdometryResult, min_matches: int = 10) -> OdometryStats:
    """The fallback count and share and the mean match count of ``odo``'s steps, with a
    note when over :data:`FALLBACK_NOTE_FRACTION` of them had no match, or some but fewer
    than ``min_matches`` (``prior.min_matches``: too few to update the constant-velocity
    prior; where the median frame has :data:`WEAK_PRIOR_FACTOR` times more, the prior has
    most likely missed the motion and the few matches left are wrong ones)."""
    fallback = odo.column("fallback")[1:]
    matches = odo.column("n_matches")[1:]
    frames = int(np.count_nonzero(fallback))
    fraction = frames / len(fallback)
    notes = []
    if fraction > FALLBACK_NOTE_FRACTION:
        notes.append(
            f"{frames} of {len(fallback)} frames ({100 * fraction:.1f} %) "
            "had no match and took the prior"
        )
    weak = int(np.count_nonzero(weak_steps(odo, min_matches)))
    if weak > FALLBACK_NOTE_FRACTION * len(fallback):
        usual = _usual_matches(odo)
        notes.append(
            f"{weak} of {len(fallback)} frames ({100 * weak / len(fallback):.1f} %) had only "
            f"1–{min_matches - 1} matches: their steps rest on a few, possibly wrong, matches"
            + (f" (a frame has {usual:.0f} usually: the prior has probably missed the motion "
               "there)" if _prior_missed(usual, min_matches) else "")
        )
    return OdometryStats(frames, fraction, float(np.mean(matches)), "; ".join(notes))


# --------------------------------------------------------------------------- the trial


def evaluate_trial(
    name: str,
    source: FrameSource,
    cfg: Config,
    progress: Callable[[int], None] | None = None,
    frames: Iterable[RGBDFrame] | None = None,
    external: Sequence[NamedTrajectory] = (),
) -> TrialResult:
    """Run the VO over ``source`` and evaluate every configured method against its
    ground truth (SPEC: evaluation section; the stages: module docstring).

    A log cut short (``source.truncation``, see :class:`vo_eval.frames.FrameSource`)
    runs on what it holds; its rows get ``truncated = true`` and the cut as a note.

    Args:
        frames: the source's frames as the caller iterates them (e.g. decoded in a
            background thread); by default ``source.frames()``.
        external: other trajectories to evaluate as methods (``--estimate``), on the
            camera's clock, in the ground truth's convention.
    """
    laps = Laps()
    ev = cfg.evaluation
    notes: list[str] = list(getattr(source, "notes", []))  # e.g. a truncated log
    truncation: str = getattr(source, "truncation", "")

    def note(*texts: str) -> None:
        notes.extend(t for t in texts if t)

    cfg, camera_note = logged_camera(source, cfg)
    note(camera_note)
    gt = prepare_ground_truth(name, source, ev)
    # An estimate that cannot cover any frame is refused before the VO's minutes.
    check_estimates_reach(external, gt.raw.stamp_ns, MAX_OFFSET_S if ev.apply_time_offset else 0,
                          getattr(source, "stamps_ns", None))  # fmt: skip
    prior, prior_source = make_trial_prior(name, source, cfg, gt)
    extrinsic, level_note = levelled_extrinsic(name, source, cfg)
    note(level_note)
    laps.lap("prepare")
    frames = source.frames() if frames is None else frames
    # Baselines see the frames on their way to the VO (one pass, nothing held).
    opencv = OpenCvOdometry(cfg.camera, cfg.sensor) if cfg.baselines.opencv_rgbd else None
    if opencv is not None:
        frames = opencv.tee(frames)
    odo = run_vo(name, frames, cfg, prior, extrinsic, progress, cut=truncation)
    laps.lap("frames")
    doubtful = doubtful_steps(odo, cfg.prior.min_matches)
    vo = {m: vo_estimate(odo, m, doubtful) for m in cfg.methods}
    # The clock offset from the first configured method in the enum's order, not the
    # config's: reordering `methods` must not change anything. Never from other sources.
    heading = vo[min(cfg.methods, key=list(Weighting).index)].poses[:, 0]
    sync, gt = synchronise(odo.stamps_ns, heading, gt, cfg)
    note(*sync.notes)
    window = evaluation_window(name, gt, odo.stamps_ns, ev)
    note(*window.notes)
    others, other_notes = other_estimates(name, source, cfg, gt, odo.stamps_ns, window,
                                          external, extrinsic)  # fmt: skip
    if opencv is not None:
        cv_est = opencv.estimate(extrinsic)
        others.append((cv_est, list(cv_est.notes), "cv2.Odometry RGB_DEPTH on the frames"))
        # The rows in the schema's order: the tool's own sources, then the estimates as given.
        order = ordered_methods(e.name for e, _, _ in others)
        others.sort(key=lambda o: order.index(o[0].name))
    note(*other_notes, *(n for _, said, _ in others for n in said))
    stats = odometry_stats(odo, cfg.prior.min_matches)
    # Every method against the same ground truth.
    metrics = {
        est.name: evaluate_method(est, window.reference, ev)
        for est in (*vo.values(), *(e for e, _, _ in others))
    }
    trial = _TrialColumns(name, cfg, odo, stats, gt, window, truncation)
    methods = [
        MethodResult(m, est.poses, _summary_row(trial, est.name, metrics[est.name], vo=True))
        for m, est in vo.items()
    ]
    other_rows = [
        MethodResult(None, est.poses,
                     _summary_row(trial, est.name, metrics[est.name], vo=False, said=said))
        for est, said, _ in others
    ]  # fmt: skip
    info = _info(odo, prior, prior_source, gt, window, stats, sync, ev)
    info["other_sources"] = {est.name: where for est, _, where in others}
    info.update(_topics_info(source))
    if truncation:
        info["truncation"] = truncation
    laps.lap("evaluation")
    return TrialResult(
        name=name,
        odometry=odo,
        methods=methods,
        valid=window.reference.valid,
        gt_at_frames=window.at_frames,
        reference=window.reference,
        series=_series(window.reference, metrics),
        notes=notes,
        info=info,
        others=other_rows,
        timing_s={**laps.seconds, "vo_cpu": laps.thread_cpu["frames"]},  # the VO's own
    )


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class _TrialColumns:
    """What every summary row of a trial takes from the trial."""

    name: str
    cfg: Config
    odo: OdometryResult
    stats: OdometryStats
    gt: GroundTruth
    window: Window
    truncation: str


def _summary_row(
    trial: _TrialColumns, method: str, metrics: MethodMetrics, vo: bool, said: Sequence[str] = ()
) -> SummaryRow:
    """One method's ``summary.csv`` row (:class:`vo_eval.schema.SummaryRow`); a row of
    another source (``vo`` False) leaves the VO's own columns empty (``vo_only``) and
    notes how its estimate was made (``said``)."""
    errs, odo, window = metrics.errors, trial.odo, trial.window
    noise, plan = window.reference.noise, window.planarity
    stats = trial.stats
    weight_fallback = (
        int(np.count_nonzero(odo.of_method("weight_fallback", Weighting(method))[1:]))
        if vo else None
    )  # fmt: skip
    return SummaryRow(
        trial=trial.name,
        method=method,
        prior=odo.prior_label if vo else "",
        frames=len(odo),
        frames_evaluated=len(window.reference.track),
        fallback_frames=stats.fallback_frames if vo else None,
        mean_matches=stats.mean_matches if vo else math.nan,
        gt_distance_m=errs.gt_distance_m,
        gt_heading_rad=errs.gt_heading_rad,
        distance_error_pct=errs.distance_error_pct,
        heading_error_pct=errs.heading_error_pct,
        distance_bound_pct=errs.distance_bound_pct,
        heading_bound_pct=errs.heading_bound_pct,
        within_distance_bound=errs.within_distance_bound,
        within_heading_bound=errs.within_heading_bound,
        ate_rmse_m=metrics.ate_rmse_m,
        rpe_trans_m_s=metrics.rpe_trans_m_s,
        rpe_rot_deg_s=metrics.rpe_rot_deg_s,
        planar_warning=not window.planar,
        gt_distance_noise_m=noise.distance_m,
        gt_heading_noise_rad=noise.heading_rad,
        gt_position_sigma_m=noise.position_sigma_m,
        gt_yaw_sigma_rad=noise.yaw_sigma_rad,
        distance_final_ratio_pct=errs.distance_final_ratio_pct,
        heading_final_ratio_pct=errs.heading_final_ratio_pct,
        distance_r2=errs.distance_r2,
        heading_r2=errs.heading_r2,
        drift_pct=metrics.drift_pct,
        weight_fallback_frames=weight_fallback,
        fallback_fraction=stats.fallback_fraction if vo else math.nan,
        out_of_plane_m=plan.out_of_plane_range_m,
        tilt_rms_deg=plan.tilt_rms_deg,
        detector=trial.cfg.features.detector.value if vo else "",
        correspondence=trial.cfg.matching.correspondence.value if vo else "",
        vertical=trial.gt.vertical.label,
        truncated=bool(trial.truncation),
        notes="; ".join(
            n for n in (trial.truncation, *trial.window.row_notes, *metrics.notes,
                       stats.note if vo else "", *said) if n
        ),
    )


def _series(
    ref: Reference, metrics: dict[str, MethodMetrics]
) -> dict[str, NDArray[np.int64] | NDArray[np.float64]]:
    """The ``series.csv`` columns (:mod:`vo_eval.schema`): per method, then the ground
    truth's (its part of every method's series is the same: the first's)."""
    per_method = {
        method: MethodSeries(
            S_vo_m=mm.series.S_vo_m,
            Theta_vo_rad=mm.series.Theta_vo_rad,
            e_dt_m=mm.series.e_dt_m,
            e_h_rad=mm.series.e_h_rad,
            vo_x_m=mm.aligned_xy[:, 0],
            vo_y_m=mm.aligned_xy[:, 1],
            vo_yaw_rad=mm.aligned_yaw_rad,
        )
        for method, mm in metrics.items()
    }
    ser, track = next(iter(metrics.values())).series, ref.track
    gt = GroundTruthSeries(
        S_gt_m=ser.S_gt_m,
        Psi_gt_rad=ser.Psi_gt_rad,
        Theta_gt_rad=ser.Theta_gt_rad,
        gt_x_m=track.xy_m[:, 0],
        gt_y_m=track.xy_m[:, 1],
        gt_yaw_rad=track.yaw_rad,
    )
    return {"stamp_ns": track.stamp_ns, **series_columns(per_method, gt)}


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _noise_info(noise: GroundTruthNoise) -> dict[str, Any]:
    return {
        "position_sigma_m": _finite(noise.position_sigma_m),
        "yaw_sigma_rad": _finite(noise.yaw_sigma_rad),
        "distance_m": _finite(noise.distance_m),
        "heading_rad": _finite(noise.heading_rad),
        "samples": noise.n_samples,
    }


def _topics_info(source: FrameSource) -> dict[str, Any]:
    """A log's ``{"topics": {role: {"topic", "how"}}}`` for ``run.json``: which topic
    played each role and why (``io.topics.TopicSelection``); nothing for a folder."""
    selection = getattr(source, "selection", None)
    if selection is None:
        return {}
    return {"topics": {
        role: {"topic": topic, "how": selection.how.get(role, "")}
        for role, topic in selection.topics.items()
        if topic is not None
    }}  # fmt: skip


def _info(
    odo: OdometryResult,
    prior: MotionPrior,
    prior_source: str,
    gt: GroundTruth,
    window: Window,
    stats: OdometryStats,
    sync: ClockSync,
    ev: EvaluationConfig,
) -> dict[str, Any]:
    """The trial's entry in ``run.json``: how it was evaluated."""
    est = sync.estimate
    return {
        "prior": odo.prior_label,
        "prior_source": prior_source,
        "vertical": gt.vertical.label,
        "planarity": window.planar_text,
        "ground_truth_noise": _noise_info(window.reference.noise),
        "fallback_frames": stats.fallback_frames,
        "prior_gaps": getattr(prior, "gaps", 0),
        "clock_offset": {
            "estimate_s": _finite(est.offset_s),
            "correlation": _finite(est.correlation),
            "reliable": est.reliable,
            "applied": sync.applied,
            "total_offset_s": ev.time_offset_s + (est.offset_s if sync.applied else 0.0),
            "text": sync.text,
        },
    }
