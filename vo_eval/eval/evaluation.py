"""Trial metrics against ground truth: the paper's cumulative errors and the field's standard ones.

SPEC, "Evaluation against motion capture" (paper Sections V-C, VI-A, Figs. 5–6):
cumulative series, zero-intercept fits of the errors, the predicted bound in percent;
then ATE after SE(2) alignment, RPE at Δ = 1 s and drift in % of distance. Pure
functions on arrays (numpy only); the trial runner calls them.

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


def _vector(values: ArrayLike, name: str) -> NDArray[np.float64]:
    out = np.asarray(values, dtype=np.float64)
    if out.ndim != 1:
        raise EvaluationError(f"{name} must be 1-D, got shape {out.shape}")
    return out


def _points(values: ArrayLike, name: str) -> NDArray[np.float64]:
    out = np.asarray(values, dtype=np.float64)
    if out.ndim != 2 or out.shape[1] != 2:
        raise EvaluationError(f"{name} must have shape (n, 2), got {out.shape}")
    return out


def _wrap(angle_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """Wrap to [−π, π)."""
    return np.asarray((angle_rad + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def _se2_between(
    a_xy: NDArray[np.float64],
    a_yaw: NDArray[np.float64],
    b_xy: NDArray[np.float64],
    b_yaw: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A⁻¹B for (p, 2) positions and (p,) yaws: (R(−ψ_a)(p_b − p_a), ψ_b − ψ_a)."""
    c, s = np.cos(a_yaw), np.sin(a_yaw)
    d = b_xy - a_xy
    return np.column_stack([c * d[:, 0] + s * d[:, 1], c * d[:, 1] - s * d[:, 0]]), b_yaw - a_yaw


def sum_steps_between_valid(steps: ArrayLike, valid: ArrayLike) -> NDArray[np.float64]:
    """Per-frame VO steps summed between consecutive evaluated frames.

    Args:
        steps: (N−1,) step k−1 → k for frames k = 1…N−1 (L, θ12, or dL² for E26).
        valid: (N,) bool, frames with ground truth.

    Returns:
        (n−1,) for the n valid frames v_0 < v_1 < …: Σ of steps v_{i−1}+1 … v_i. Steps
        before the first or after the last valid frame are dropped. NaN steps propagate.
    """
    s = _vector(steps, "steps")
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
    d = _vector(d_step, "d_step")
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
    theta = _vector(theta12_rad, "theta12_rad")
    length = _vector(L_m, "L_m")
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
    xv, yv = _vector(x, "x"), _vector(y, "y")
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


def align_se2(
    est_xy: ArrayLike, gt_xy: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rigid 2-D alignment of the estimate onto the ground truth (Umeyama 1991, no scale).

    Minimises Σ |R est_i + t − gt_i|² over rotations R (det +1: the reflection guard,
    Umeyama eq. 43) and translations t.

    Args:
        est_xy: (n, 2) estimated positions.
        gt_xy: (n, 2) ground-truth positions at the same times.

    Returns:
        R (2, 2) and t (2,); R = I when the estimate does not determine a rotation
        (fewer than 2 points or all points equal).
    """
    est, gt = _points(est_xy, "est_xy"), _points(gt_xy, "gt_xy")
    if est.shape != gt.shape or est.shape[0] == 0:
        raise EvaluationError(f"cannot align {est.shape} onto {gt.shape} positions")
    mean_est, mean_gt = est.mean(axis=0), gt.mean(axis=0)
    cov = (gt - mean_gt).T @ (est - mean_est) / est.shape[0]  # Umeyama eq. 38
    u, _, vt = np.linalg.svd(cov)
    if np.mean(np.sum((est - mean_est) ** 2, axis=1)) <= 1e-18:
        rot = np.eye(2)  # the estimate is one point (spread < 1 nm): no rotation to find
    else:
        s = np.diag([1.0, np.sign(np.linalg.det(u) * np.linalg.det(vt)) or 1.0])
        rot = u @ s @ vt  # eq. 40
    return rot, mean_gt - rot @ mean_est  # eq. 41


def apply_se2(
    rot: NDArray[np.float64], t: NDArray[np.float64], xy: ArrayLike, yaw_rad: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Apply (R, t) from `align_se2` to poses: (n, 2) positions and (n,) yaw (not wrapped)."""
    points = _points(xy, "xy")
    yaw = _vector(yaw_rad, "yaw_rad") + math.atan2(rot[1, 0], rot[0, 0])
    return points @ rot.T + t, yaw


def ate_rmse_m(est_xy: ArrayLike, gt_xy: ArrayLike) -> float:
    """Absolute trajectory error: RMS position error after `align_se2`, m."""
    est, gt = _points(est_xy, "est_xy"), _points(gt_xy, "gt_xy")
    rot, t = align_se2(est, gt)
    err = est @ rot.T + t - gt
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def rpe_pairs(stamps_ns: ArrayLike, delta_s: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """RPE pairs: every i with j the first index where t_j ≥ t_i + delta_s.

    All overlapping pairs (as evo's ``all_pairs``); an i whose t_i + delta_s is past the
    last stamp has no pair. For uniform stamps at Δt with delta_s = k Δt, j = i + k.

    Returns:
        i, j (p,) index arrays.
    """
    t = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    # At least 1 ns: a delta_s that rounds to 0 would pair each frame with itself (0 / 0).
    j = np.searchsorted(t, t + max(1, round(delta_s * 1e9)), side="left")
    i = np.flatnonzero(j < t.shape[0])
    return i, j[i]


def rpe(
    stamps_ns: ArrayLike,
    est_xy: ArrayLike,
    est_yaw_rad: ArrayLike,
    gt_xy: ArrayLike,
    gt_yaw_rad: ArrayLike,
    delta_s: float,
) -> tuple[float, float]:
    """Relative pose error per second at Δ = ``delta_s`` (TUM RGB-D / evo convention).

    Per pair (i, j) of `rpe_pairs`: E_ij = (Q_i⁻¹Q_j)⁻¹ (P_i⁻¹P_j), Q ground truth, P
    estimate (evo's ``RPE.rpe_base``). The rates are RMS over pairs of |t(E_ij)| / Δt_ij
    and |angle(E_ij)| / Δt_ij with Δt_ij = t_j − t_i the pair's actual span (≥ delta_s;
    longer across a gap), so a pair is normalised by its own time. For uniform stamps
    this is evo's RPE (all pairs, delta in frames) divided by delta_s.

    Args:
        stamps_ns: (n,) int64 increasing.
        est_xy, est_yaw_rad: (n, 2), (n,) estimate.
        gt_xy, gt_yaw_rad: (n, 2), (n,) ground truth at the same stamps.
        delta_s: pair spacing, s.

    Returns:
        (translation m/s, rotation deg/s); NaN when no pair spans delta_s.
    """
    t = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    est, gt = _points(est_xy, "est_xy"), _points(gt_xy, "gt_xy")
    est_yaw, gt_yaw = _vector(est_yaw_rad, "est_yaw_rad"), _vector(gt_yaw_rad, "gt_yaw_rad")
    n = t.shape[0]
    if not (est.shape[0] == gt.shape[0] == est_yaw.shape[0] == gt_yaw.shape[0] == n):
        raise EvaluationError(
            f"rpe: {n} stamps but est {est.shape}/{est_yaw.shape}, gt {gt.shape}/{gt_yaw.shape}"
        )
    i, j = rpe_pairs(t, delta_s)
    if i.shape[0] == 0:
        return math.nan, math.nan

    q_t, q_yaw = _se2_between(gt[i], gt_yaw[i], gt[j], gt_yaw[j])  # Q_i⁻¹Q_j
    p_t, p_yaw = _se2_between(est[i], est_yaw[i], est[j], est_yaw[j])  # P_i⁻¹P_j
    e_t, e_yaw = _se2_between(q_t, q_yaw, p_t, p_yaw)  # E_ij = (Q_i⁻¹Q_j)⁻¹ (P_i⁻¹P_j)
    err_t = np.linalg.norm(e_t, axis=1)
    err_rot = np.abs(_wrap(e_yaw))
    span_s = (t[j] - t[i]).astype(np.float64) * 1e-9
    trans = float(np.sqrt(np.mean((err_t / span_s) ** 2)))
    rot = float(np.degrees(np.sqrt(np.mean((err_rot / span_s) ** 2))))
    return trans, rot


def drift_pct(
    est_xy: ArrayLike,
    gt_xy: ArrayLike,
    gt_distance_m: float,
    est_yaw_rad: ArrayLike,
    gt_yaw_rad: ArrayLike,
    min_distance_m: float = 0.0,
) -> float:
    """Final position error in % of the distance travelled, start poses aligned.

    The estimate is moved by the SE(2) transform that puts its first pose on the first
    ground-truth pose (Q_0 P_0⁻¹, as evo's ``align_origin``), then
    drift = 100 · |p_est(n) − p_gt(n)| / gt_distance_m.

    Args:
        est_xy, gt_xy: (n, 2) positions at the same times.
        gt_distance_m: the ground-truth path length S_gt(n), m.
        est_yaw_rad, gt_yaw_rad: (n,) headings (only the first is used).
        min_distance_m: floor on gt_distance_m (cfg.min_distance_m); below it, NaN.
    """
    est, gt = _points(est_xy, "est_xy"), _points(gt_xy, "gt_xy")
    est_yaw, gt_yaw = _vector(est_yaw_rad, "est_yaw_rad"), _vector(gt_yaw_rad, "gt_yaw_rad")
    if est.shape != gt.shape or est.shape[0] == 0 or est_yaw.shape[0] == 0 or gt_yaw.shape[0] == 0:
        raise EvaluationError(f"drift: cannot compare {est.shape} with {gt.shape} positions")
    if not gt_distance_m > 0.0 or gt_distance_m < min_distance_m:
        return math.nan
    a = float(gt_yaw[0] - est_yaw[0])
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    final = rot @ (est[-1] - est[0]) + gt[0]
    return float(100.0 * np.linalg.norm(final - gt[-1]) / gt_distance_m)


# --------------------------------------------------------------------------- one estimate

# Within-bound is not claimed when fallback frames hold more than this share of the
# accumulated bound (E26/E27, in quadrature): it would rest on the prior box, not the VO.
FALLBACK_BOUND_SHARE = 0.5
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
    xy = _points(xy_m, "xy_m")
    yaw = _vector(yaw_rad, "yaw_rad")
    steps = np.diff(xy, axis=0)
    mid = yaw[:-1] + _wrap(np.diff(yaw)) / 2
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
    """

    valid: NDArray[np.bool_]
    track: PlanarTrack
    noise: GroundTruthNoise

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
    """``errs`` without the within flags whose bound rests on the prior box, and why."""
    if est.fallback is None or est.d_L_m is None or est.d_theta12_rad is None:
        return errs, []
    idx = ref.index
    span = slice(idx[0], idx[-1])  # the steps evaluated_bound accumulates
    notes = []
    within = {"distance": errs.within_distance_bound, "heading": errs.within_heading_bound}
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
        ate_rmse_m=ate_rmse_m(est_xy, gt.xy_m),
        rpe_trans_m_s=rpe_t,
        rpe_rot_deg_s=rpe_r,
        drift_pct=drift,
        notes=tuple(n for n in (errs.distance_note, errs.heading_note, *bound_notes) if n),
        series=series,
        aligned_xy=aligned,
        aligned_yaw_rad=aligned_yaw,
    )
