"""Trial metrics against ground truth: the paper's cumulative errors and the field's standard ones.

SPEC, "Evaluation against motion capture" (paper Sections V-C, VI-A, Figs. 5–6):
cumulative series, zero-intercept fits of the errors, the predicted bound in percent;
then ATE after SE(2) alignment, RPE at Δ = 1 s and drift in % of distance
(:mod:`vo_eval.eval.standard_metrics`), and which within-bound flags an estimate may
claim. Pure functions on arrays (numpy only); the trial runner calls them.

Frames that are not evaluated (ground truth missing, ``valid = False`` from
`vo_eval.eval.groundtruth.interpolate_track`) are handled by evaluating on the valid frames
only: the VO steps between two consecutive valid frames are summed
(`sum_steps_between_valid`) and compared with the ground-truth increment between those
two frames, which is what the VO measured over the excluded stretch.

2-D poses are (x, y, yaw) with yaw counter-clockwise about up; SE(2) composition is
P_i⁻¹P_j = (R(−ψ_i)(p_j − p_i), ψ_j − ψ_i).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vo_eval.config import EvaluationConfig
from vo_eval.errors import EvaluationError
from vo_eval.eval.groundtruth import GroundTruthNoise, PlanarTrack
from vo_eval.eval.standard_metrics import (
    align_se2,
    apply_se2,
    as_points,
    as_vector,
    drift_pct,
    rms_distance_m,
    rpe,
    wrap_angle,
)
from vo_eval.vo.bounds import accumulate_bounds
from vo_eval.vo.kinematics import pose_steps


@dataclass(frozen=True)
class Series:
    """Cumulative series of one trial over its n evaluated frames (all start at 0).

    Attributes:
        stamp_ns: (n,) int64 frame times.
        S_gt_m: (n,) ground-truth path length Σ ΔS, m.
        Psi_gt_rad: (n,) ground-truth absolute heading change Σ |Δψ|, rad.
        Theta_gt_rad: (n,) ground-truth signed heading change Σ Δψ, rad.
        S_vo_m: (n,) VO path length Σ L, m.
        Theta_vo_rad: (n,) VO heading Σ θ12, rad.
        e_dt_m: (n,) distance error S_vo − S_gt, m (Fig. 5).
        e_h_rad: (n,) heading error Θ_vo − Θ_gt, rad (Fig. 5).
    """

    stamp_ns: NDArray[np.int64]
    S_gt_m: NDArray[np.float64]
    Psi_gt_rad: NDArray[np.float64]
    Theta_gt_rad: NDArray[np.float64]
    S_vo_m: NDArray[np.float64]
    Theta_vo_rad: NDArray[np.float64]
    e_dt_m: NDArray[np.float64]
    e_h_rad: NDArray[np.float64]


@dataclass(frozen=True)
class Fit:
    """Least-squares line through the origin, y ≈ slope · x.

    Attributes:
        slope: Σxy / Σx² (SPEC); NaN when Σx² = 0.
        r2: uncentred 1 − Σ(y − slope·x)² / Σy² (see `zero_intercept_fit`); NaN with slope.
        final_ratio: y[-1] / x[-1]; NaN when x[-1] = 0.
    """

    slope: float
    r2: float
    final_ratio: float


@dataclass(frozen=True)
class TrialErrors:
    """Percent errors and predicted bounds of one trial (Figs. 5–6).

    Percentages whose ground-truth total is below its floor, or not clearly above what
    the mocap noise alone gives, are NaN and the note says why. A within flag is None
    when the error or the bound is NaN (no honest verdict), else whether |error| ≤ bound.

    Attributes:
        gt_distance_m: S_gt(n), m.
        gt_heading_rad: Ψ_gt(n), rad.
        distance_error_pct: 100 · slope of e_dt against S_gt.
        heading_error_pct: 100 · slope of e_h against Ψ_gt.
        distance_final_ratio_pct: 100 · e_dt(n) / S_gt(n).
        heading_final_ratio_pct: 100 · e_h(n) / Ψ_gt(n).
        distance_r2: R² of the distance fit.
        heading_r2: R² of the heading fit.
        distance_bound_pct: 100 · dL_final / S_gt(n) (E26).
        heading_bound_pct: 100 · dθ12_final / Ψ_gt(n) (E27).
        within_distance_bound: |distance_error_pct| ≤ distance_bound_pct, or None.
        within_heading_bound: |heading_error_pct| ≤ heading_bound_pct, or None.
        distance_note: why the distance numbers are NaN, else "".
        heading_note: why the heading numbers are NaN, else "".
    """

    gt_distance_m: float
    gt_heading_rad: float
    distance_error_pct: float
    heading_error_pct: float
    distance_final_ratio_pct: float
    heading_final_ratio_pct: float
    distance_r2: float
    heading_r2: float
    distance_bound_pct: float
    heading_bound_pct: float
    within_distance_bound: bool | None
    within_heading_bound: bool | None
    distance_note: str
    heading_note: str


def sum_steps_between_valid(steps: ArrayLike, valid: ArrayLike) -> NDArray[np.float64]:
    """Per-frame VO steps summed between consecutive evaluated frames.

    Args:
        steps: (N−1,) step k−1 → k for frames k = 1…N−1 (L, θ12, or dL² for E26).
        valid: (N,) bool, frames with ground truth.

    Returns:
        (n−1,) for the n valid frames v_0 < v_1 < …: Σ of steps v_{i−1}+1 … v_i. Steps
        before the first or after the last valid frame are dropped. NaN steps propagate.
    """
    s = as_vector(steps, "steps")
    ok = np.asarray(valid, dtype=bool).reshape(-1)
    if ok.shape[0] != s.shape[0] + 1:
        raise EvaluationError(
            f"valid has {ok.shape[0]} frames but there are {s.shape[0]} steps (expected N−1)"
        )
    cumulative = np.concatenate([[0.0], np.cumsum(s)])  # position after frame k
    return np.diff(cumulative[np.flatnonzero(ok)])


def evaluated_bound(d_step: ArrayLike, valid: ArrayLike) -> float:
    """E26/E27 over a trial's evaluated span: √(Σ d_k²) of the per-frame bounds of the
    steps into frames v_0 + 1 … v_{n−1} (first to last evaluated frame; the steps across
    an excluded stretch inside count, as their VO steps are summed into the series).

    Args:
        d_step: (N−1,) bound of step k−1 → k for frames k = 1…N−1 (dL_k or dθ12,k);
            non-finite entries (frames without matches) are left out (`accumulate_bounds`).
        valid: (N,) bool, frames with ground truth.
    """
    d = as_vector(d_step, "d_step")
    idx = np.flatnonzero(np.asarray(valid, dtype=bool).reshape(-1))
    if idx.shape[0] != 0 and idx[-1] > d.shape[0]:
        raise EvaluationError(f"valid marks frame {idx[-1]} but there are {d.shape[0]} steps")
    if idx.shape[0] < 2:
        return 0.0
    return accumulate_bounds(d[idx[0] : idx[-1]])  # step j enters frame j + 1


def cumulative_series(gt: PlanarTrack, theta12_rad: ArrayLike, L_m: ArrayLike) -> Series:
    """Cumulative series of a trial (SPEC; paper Fig. 5).

    ΔS_k = |p_k − p_{k−1}| of the interpolated (smoothed) ground truth in the plane,
    Δψ_k = ψ_k − ψ_{k−1} of its unwrapped yaw (not wrapped: across an excluded stretch
    the heading may have changed by more than π).

    Args:
        gt: ground truth at the n evaluated frame times (valid rows only).
        theta12_rad: (n−1,) VO heading change between consecutive evaluated frames.
        L_m: (n−1,) VO distance between consecutive evaluated frames.

    Raises:
        EvaluationError: no frame, NaN ground truth, or lengths that disagree.
    """
    theta = as_vector(theta12_rad, "theta12_rad")
    length = as_vector(L_m, "L_m")
    n = len(gt)
    if n == 0:
        raise EvaluationError("no evaluated frames: the VO and the ground truth do not overlap")
    if theta.shape[0] != n - 1 or length.shape[0] != n - 1:
        raise EvaluationError(
            f"{n} evaluated frames need {n - 1} VO steps, got theta12 {theta.shape[0]}, "
            f"L {length.shape[0]}"
        )
    if not (np.all(np.isfinite(gt.xy_m)) and np.all(np.isfinite(gt.yaw_rad))):
        raise EvaluationError("ground truth at the evaluated frames contains NaN (pass valid rows)")

    def cum(steps: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.concatenate([[0.0], np.cumsum(steps)])

    d_s = np.linalg.norm(np.diff(gt.xy_m, axis=0), axis=1)
    d_psi = np.diff(gt.yaw_rad)
    s_gt, theta_gt = cum(d_s), cum(d_psi)
    s_vo, theta_vo = cum(length), cum(theta)
    return Series(
        stamp_ns=gt.stamp_ns,
        S_gt_m=s_gt,
        Psi_gt_rad=cum(np.abs(d_psi)),
        Theta_gt_rad=theta_gt,
        S_vo_m=s_vo,
        Theta_vo_rad=theta_vo,
        e_dt_m=s_vo - s_gt,
        e_h_rad=theta_vo - theta_gt,
    )


def zero_intercept_fit(x: ArrayLike, y: ArrayLike) -> Fit:
    """Least-squares line through the origin (SPEC: the percent error is its slope).

    R² is the uncentred one, 1 − Σ(y − slope·x)² / Σy², the fraction of Σy² the line
    explains. The centred 1 − Σres² / Σ(y − ȳ)² compares with a constant ȳ, a model the
    fit does not contain (no intercept: zero travel, zero error); it can go negative and
    is not what `lm(y ~ 0 + x)` reports. The uncentred one lies in [0, 1]; it is 1 when
    Σy² = 0 (the residuals are zero too: a perfect fit).

    Args:
        x: (n,) e.g. S_gt.
        y: (n,) e.g. e_dt.
    """
    xv, yv = as_vector(x, "x"), as_vector(y, "y")
    if xv.shape != yv.shape:
        raise EvaluationError(f"x and y disagree in shape: {xv.shape} vs {yv.shape}")
    sxx = float(xv @ xv)
    if xv.shape[0] == 0 or sxx == 0.0:
        return Fit(slope=math.nan, r2=math.nan, final_ratio=math.nan)
    slope = float(xv @ yv) / sxx
    syy = float(yv @ yv)
    residual = yv - slope * xv
    r2 = 1.0 - float(residual @ residual) / syy if syy > 0.0 else 1.0
    final_ratio = float(yv[-1] / xv[-1]) if xv[-1] != 0.0 else math.nan
    return Fit(slope=slope, r2=r2, final_ratio=final_ratio)


def _floor_note(
    what: str, total: float, floor: float, unit: str, noise: float, sigma: str, factor: float
) -> str:
    """Why a percentage of ``total`` would be noise, or "" when it is not.

    ``noise`` is the same total from the mocap noise alone (NaN: unknown, not checked);
    ``total`` must exceed ``factor`` times it (SPEC, "Ground truth near its noise").
    """
    if total < floor:
        return f"gt {what} {total:.3g} {unit} < floor {floor:.3g} {unit}"
    if not total > 0.0:
        return f"gt {what} {total:.3g} {unit}: nothing to divide by"
    if factor > 0.0 and total < factor * noise:
        return (
            f"gt {what} {total:.3g} {unit} < {factor:g} × {noise:.3g} {unit}, what mocap "
            f"noise alone gives (σ {sigma}): not clearly above the noise"
        )
    return ""


def _fit_and_bound(
    note: str, truth: NDArray[np.float64], error: NDArray[np.float64], final_bound: float
) -> tuple[Fit, float]:
    """One side of :func:`percent_errors`: the zero-intercept fit of ``error`` on ``truth``
    and the accumulated bound in % of the final truth (Fig. 6: E26 over S_gt, E27 over
    Ψ_gt); NaN throughout when ``note`` says the truth is below its floor or its noise."""
    if note:
        return Fit(math.nan, math.nan, math.nan), math.nan
    return zero_intercept_fit(truth, error), 100.0 * final_bound / float(truth[-1])


def _within(error_pct: float, bound_pct: float) -> bool | None:
    if math.isnan(error_pct) or math.isnan(bound_pct):
        return None
    return abs(error_pct) <= bound_pct


def percent_errors(
    series: Series,
    d_L_final_m: float,
    d_theta12_final_rad: float,
    cfg: EvaluationConfig,
    noise: GroundTruthNoise | None = None,
) -> TrialErrors:
    """Percent errors, final ratios, R² and predicted bounds of a trial (SPEC; Figs. 5–6).

    Args:
        series: the trial's cumulative series.
        d_L_final_m: accumulated distance bound √(Σ dL_k²) over the evaluated frames (E26).
        d_theta12_final_rad: accumulated heading bound (E27).
        cfg: floors ``min_distance_m`` (on S_gt(n)) and ``min_heading_rad`` (on Ψ_gt(n)),
            and ``noise_factor``: below a floor, or below ``noise_factor`` times what the
            mocap noise alone gives, that side's percentages, R² and bound are NaN with a
            note.
        noise: the trial's mocap noise (`vo_eval.eval.groundtruth.ground_truth_noise`); None
            or NaN totals skip the noise test.
    """
    s_n = float(series.S_gt_m[-1])
    psi_n = float(series.Psi_gt_rad[-1])
    if noise is None:
        noise = GroundTruthNoise(math.nan, math.nan, math.nan, math.nan, 0)

    distance_note = _floor_note(
        "distance", s_n, cfg.min_distance_m, "m", noise.distance_m,
        f"{1e3 * noise.position_sigma_m:.2g} mm per axis", cfg.noise_factor,
    )
    dist, dist_bound = _fit_and_bound(distance_note, series.S_gt_m, series.e_dt_m, d_L_final_m)
    heading_note = _floor_note(
        "heading", psi_n, cfg.min_heading_rad, "rad", noise.heading_rad,
        f"{1e3 * noise.yaw_sigma_rad:.2g} mrad", cfg.noise_factor,
    )
    head, head_bound = _fit_and_bound(
        heading_note, series.Psi_gt_rad, series.e_h_rad, d_theta12_final_rad
    )

    return TrialErrors(
        gt_distance_m=s_n,
        gt_heading_rad=psi_n,
        distance_error_pct=100.0 * dist.slope,
        heading_error_pct=100.0 * head.slope,
        distance_final_ratio_pct=100.0 * dist.final_ratio,
        heading_final_ratio_pct=100.0 * head.final_ratio,
        distance_r2=dist.r2,
        heading_r2=head.r2,
        distance_bound_pct=dist_bound,
        heading_bound_pct=head_bound,
        within_distance_bound=_within(100.0 * dist.slope, dist_bound),
        within_heading_bound=_within(100.0 * head.slope, head_bound),
        distance_note=distance_note,
        heading_note=heading_note,
    )


# --------------------------------------------------------------------------- one estimate

# Within-bound is not claimed when fallback frames hold more than this share of the
# accumulated bound (E26/E27, in quadrature): it would rest on the prior box, not the VO.
FALLBACK_BOUND_SHARE = 0.5
# Nor when more than this share of the evaluated steps are doubtful (Estimate.doubtful):
# a bound predicts the error of right matches, and those steps may rest on wrong ones.
DOUBTFUL_STEP_SHARE = 0.05
# A trial is noted when its ground truth moves backward over more than this share of its
# path: S_vo = ΣL is signed (SPEC, "Cumulative series") while S_gt is a path length, so
# a reversing or handheld camera reads as distance short, whatever the VO's accuracy.
BACKWARD_NOTE_SHARE = 0.05


def backward_share(xy_m: ArrayLike, yaw_rad: ArrayLike) -> float:
    """Share of a planar track's path ``Σ|Δp|`` travelled backward: the steps whose
    displacement points against the forward axis at the step's mid-heading; 0 for no path.

    Args:
        xy_m: (n, 2) positions, m.
        yaw_rad: (n,) heading of the forward axis, rad (the forward unit vector is
            (cos ψ, sin ψ), as for ``vo_pose_2d``).
    """
    xy = as_points(xy_m, "xy_m")
    yaw = as_vector(yaw_rad, "yaw_rad")
    steps = np.diff(xy, axis=0)
    mid = yaw[:-1] + wrap_angle(np.diff(yaw)) / 2
    along = steps[:, 0] * np.cos(mid) + steps[:, 1] * np.sin(mid)
    path = float(np.sum(np.hypot(steps[:, 0], steps[:, 1])))
    return float(-np.sum(along[along < 0])) / path if path > 0 else 0.0


def vo_pose_2d(poses: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """E15 poses ``[Θ, X, Z]`` as 2-D poses in the right-handed plane frame (x̂, ẑ):
    position (X, Z) and the heading of the forward axis, which points along ẑ at Θ = 0,
    i.e. yaw = Θ + π/2 (the ground truth's yaw is likewise its forward axis's)."""
    return poses[:, 1:3], poses[:, 0] + math.pi / 2


@dataclass(frozen=True)
class Estimate:
    """One planar trajectory to evaluate at a trial's N frames: a weighting of this VO,
    or any other source (wheel odometry, another SLAM's output).

    Attributes:
        name: the summary's ``method`` column.
        poses: (N, 3) ``[Θ, X, Z]`` per frame (E15 convention), rad, m, m.
        L_m: (N−1,) chord length of step k−1 → k, m.
        theta12_rad: (N−1,) heading change of step k−1 → k, rad.
        d_L_m, d_theta12_rad: (N−1,) per-step bounds (E26/E27 inputs), or None for a
            source that predicts none (its bound columns are then NaN).
        fallback: (N−1,) steps the source did not measure: the VO's that took the motion
            prior (their bound is the prior box), a baseline's that held its pose; or None.
        doubtful: (N−1,) measured steps resting on a few matches where the source usually
            has many (the VO's motion prior has probably missed the motion: the few matches
            left may be wrong ones, and the bound assumes right ones); or None.
        notes: what the summary row's notes say about the source.
    """

    name: str
    poses: NDArray[np.float64]
    L_m: NDArray[np.float64]
    theta12_rad: NDArray[np.float64]
    d_L_m: NDArray[np.float64] | None = None
    d_theta12_rad: NDArray[np.float64] | None = None
    fallback: NDArray[np.bool_] | None = None
    notes: tuple[str, ...] = ()
    doubtful: NDArray[np.bool_] | None = None


def pose_estimate(
    name: str,
    poses: NDArray[np.float64],
    fallback: NDArray[np.bool_] | None = None,
    notes: tuple[str, ...] = (),
) -> Estimate:
    """An estimate known by its planar poses only (no bounds): its steps are the motions
    that integrate to them (E15 inverted, :func:`vo_eval.vo.kinematics.pose_steps`: L the
    displacement along the mid-heading, as the VO's L is).

    Args:
        poses: (N, 3) ``[Θ, X, Z]`` (E15 convention), Θ unwrapped.
    """
    p = np.asarray(poses, dtype=np.float64)
    length_m, theta_rad = pose_steps(p)
    return Estimate(name, p, length_m, theta_rad, fallback=fallback, notes=notes)


@dataclass(frozen=True)
class Reference:
    """The ground truth every estimate of a trial is compared with (evo's ``traj_ref``).

    Attributes:
        valid: (N,) frames with ground truth within ``max_gap_s`` (at least 2).
        track: the ground truth at the n valid frames.
        noise: the trial's mocap noise (percentages near it are not reported).
        implausible: why the ground truth cannot be trusted to judge a bound (it moves
            faster than any robot between two samples), "" when it can.
    """

    valid: NDArray[np.bool_]
    track: PlanarTrack
    noise: GroundTruthNoise
    implausible: str = ""

    @property
    def index(self) -> NDArray[np.intp]:
        """(n,) the valid frames' indices."""
        return np.flatnonzero(self.valid)


@dataclass(frozen=True)
class MethodMetrics:
    """Everything one estimate scores against a reference (evo's ``Result``).

    Attributes:
        errors: percent errors, final ratios, R², bounds and within flags; a within flag
            is None where fallback frames carry the bound (:data:`FALLBACK_BOUND_SHARE`).
        ate_rmse_m: ATE after SE(2) alignment, m.
        rpe_trans_m_s, rpe_rot_deg_s: RPE per second at ``rpe_delta_s``; NaN without pairs.
        drift_pct: final position error in % of distance; NaN where distance % is.
        notes: why a number is missing or a bound not claimed.
        series: the cumulative series at the evaluated frames.
        aligned_xy, aligned_yaw_rad: (n, 2), (n,) the estimate aligned onto the ground
            truth by SE(2) (for the trajectory figure).
    """

    errors: TrialErrors
    ate_rmse_m: float
    rpe_trans_m_s: float
    rpe_rot_deg_s: float
    drift_pct: float
    notes: tuple[str, ...]
    series: Series
    aligned_xy: NDArray[np.float64]
    aligned_yaw_rad: NDArray[np.float64]


def fallback_bound_share(d_k: NDArray[np.float64], fallback: NDArray[np.bool_]) -> float:
    """Share of the accumulated bound ``Σ d_k²`` (E26/E27) that fallback frames hold.

    Args:
        d_k: (n,) per-frame bounds; non-finite ones are left out, as E26/E27 do.
        fallback: (n,) frames that took the prior (their bound is the prior box).

    Returns:
        In [0, 1]; 0 when the bound is 0.
    """
    d2 = np.where(np.isfinite(d_k), d_k, 0.0) ** 2
    total = float(np.sum(d2))
    return float(np.sum(d2[fallback])) / total if total > 0 else 0.0


def _claimable(errs: TrialErrors, est: Estimate, ref: Reference) -> tuple[TrialErrors, list[str]]:
    """``errs`` without the within flags whose bound rests on the prior box, or on steps
    that may rest on wrong matches, and why."""
    if ref.implausible and (errs.within_distance_bound is not None
                            or errs.within_heading_bound is not None):  # fmt: skip
        errs = dataclasses.replace(errs, within_distance_bound=None, within_heading_bound=None)
        return errs, [f"{ref.implausible}: within-bound not claimed"]
    if est.fallback is None or est.d_L_m is None or est.d_theta12_rad is None:
        return errs, []
    idx = ref.index
    span = slice(idx[0], idx[-1])  # the steps evaluated_bound accumulates
    notes = []
    within = {"distance": errs.within_distance_bound, "heading": errs.within_heading_bound}
    if est.doubtful is not None:
        doubtful = int(np.count_nonzero(est.doubtful[span]))
        steps = len(est.doubtful[span])
        if steps and doubtful > DOUBTFUL_STEP_SHARE * steps and any(
            w is not None for w in within.values()
        ):
            notes.append(
                f"{doubtful} of {steps} evaluated steps ({100 * doubtful / steps:.1f} %) on a "
                "few, likely wrong, matches: within-bound not claimed"
            )
            within = dict.fromkeys(within)
    for what, d_k in (("distance", est.d_L_m), ("heading", est.d_theta12_rad)):
        share = fallback_bound_share(d_k[span], est.fallback[span])
        if share > FALLBACK_BOUND_SHARE:
            notes.append(
                f"{what} bound {100 * share:.0f} % from fallback frames (prior box): "
                "within-bound not claimed"
            )
            within[what] = None
    errs = dataclasses.replace(
        errs, within_distance_bound=within["distance"], within_heading_bound=within["heading"]
    )
    return errs, notes


def evaluate_method(est: Estimate, ref: Reference, cfg: EvaluationConfig) -> MethodMetrics:
    """Score one estimate against the trial's ground truth (SPEC, "Evaluation against
    motion capture"): the shape of evo's ``ape()``, on inputs already synchronised.

    Raises:
        EvaluationError: the estimate's frames disagree with ``ref.valid``.
    """
    valid, idx, gt = ref.valid, ref.index, ref.track
    # VO steps between consecutive evaluated frames (excluded frames are summed over).
    series = cumulative_series(
        gt, sum_steps_between_valid(est.theta12_rad, valid), sum_steps_between_valid(est.L_m, valid)
    )
    # E26/E27 over the evaluated steps; NaN (no bound, no within flag) for a source without.
    d_l = math.nan if est.d_L_m is None else evaluated_bound(est.d_L_m, valid)
    d_th = math.nan if est.d_theta12_rad is None else evaluated_bound(est.d_theta12_rad, valid)
    errs, bound_notes = _claimable(percent_errors(series, d_l, d_th, cfg, ref.noise), est, ref)

    # The standard metrics on the 2-D poses at the evaluated frames.
    est_xy, est_yaw = vo_pose_2d(est.poses[idx])
    rot, trans = align_se2(est_xy, gt.xy_m)
    aligned, aligned_yaw = apply_se2(rot, trans, est_xy, est_yaw)
    rpe_t, rpe_r = rpe(gt.stamp_ns, est_xy, est_yaw, gt.xy_m, gt.yaw_rad, cfg.rpe_delta_s)
    # Drift is a % of distance too: NaN wherever distance_error_pct is.
    drift = math.nan if errs.distance_note else drift_pct(
        est_xy, gt.xy_m, float(series.S_gt_m[-1]), est_yaw, gt.yaw_rad, cfg.min_distance_m
    )
    return MethodMetrics(
        errors=errs,
        ate_rmse_m=rms_distance_m(aligned, gt.xy_m),  # aligned once, above
        rpe_trans_m_s=rpe_t,
        rpe_rot_deg_s=rpe_r,
        drift_pct=drift,
        notes=tuple(n for n in (errs.distance_note, errs.heading_note, *bound_notes) if n),
        series=series,
        aligned_xy=aligned,
        aligned_yaw_rad=aligned_yaw,
    )
