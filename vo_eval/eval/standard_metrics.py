"""The field's standard trajectory metrics on 2-D poses: SE(2) alignment, ATE, RPE and drift.

SPEC, "Evaluation against motion capture": ATE after SE(2) alignment (Umeyama without
scale), RPE at Δ = 1 s and drift in % of distance, the shape of evo's ``ape()`` and
``rpe()`` (`tests/test_evaluation.py` checks them against evo). Pure functions on arrays
(numpy only); :mod:`vo_eval.eval.evaluation` calls them for each estimate.

2-D poses are (x, y, yaw) with yaw counter-clockwise about up; SE(2) composition is
P_i⁻¹P_j = (R(−ψ_i)(p_j − p_i), ψ_j − ψ_i).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vo_eval.errors import EvaluationError


def as_vector(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """``values`` as a 1-D float64 array.

    Raises:
        EvaluationError: naming ``name``, when not 1-D.
    """
    out = np.asarray(values, dtype=np.float64)
    if out.ndim != 1:
        raise EvaluationError(f"{name} must be 1-D, got shape {out.shape}")
    return out


def as_points(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """``values`` as (n, 2) float64 points.

    Raises:
        EvaluationError: naming ``name``, when not (n, 2).
    """
    out = np.asarray(values, dtype=np.float64)
    if out.ndim != 2 or out.shape[1] != 2:
        raise EvaluationError(f"{name} must have shape (n, 2), got {out.shape}")
    return out


def wrap_angle(angle_rad: NDArray[np.float64]) -> NDArray[np.float64]:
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
    est, gt = as_points(est_xy, "est_xy"), as_points(gt_xy, "gt_xy")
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
    points = as_points(xy, "xy")
    yaw = as_vector(yaw_rad, "yaw_rad") + math.atan2(rot[1, 0], rot[0, 0])
    return points @ rot.T + t, yaw


def ate_rmse_m(est_xy: ArrayLike, gt_xy: ArrayLike) -> float:
    """Absolute trajectory error: RMS position error after `align_se2`, m."""
    est, gt = as_points(est_xy, "est_xy"), as_points(gt_xy, "gt_xy")
    rot, t = align_se2(est, gt)
    return rms_distance_m(est @ rot.T + t, gt)


def rms_distance_m(a_xy: ArrayLike, b_xy: ArrayLike) -> float:
    """RMS of the distances between corresponding positions (n, 2), m: `ate_rmse_m` of
    an estimate already aligned."""
    err = as_points(a_xy, "a_xy") - as_points(b_xy, "b_xy")
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def rpe_pairs(
    stamps_ns: ArrayLike, delta_s: float, start: int = 0, stop: int | None = None
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """RPE pairs: every i with j the first index where t_j ≥ t_i + delta_s.

    All overlapping pairs (as evo's ``all_pairs``); an i whose t_i + delta_s is past the
    last stamp has no pair. For uniform stamps at Δt with delta_s = k Δt, j = i + k.

    Args:
        start, stop: the pairs of the i in ``range(start, stop)`` only (``stop`` None:
            to the end); j may lie beyond ``stop``.

    Returns:
        i, j (p,) index arrays.
    """
    t = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    # At least 1 ns: a delta_s that rounds to 0 would pair each frame with itself (0 / 0).
    j = np.searchsorted(t, t[start:stop] + max(1, round(delta_s * 1e9)), side="left")
    i = np.flatnonzero(j < t.shape[0])
    return i + start, j[i]


# RPE takes its pairs this many at a time: its temporaries (some 30 numbers a pair) stay
# the same however long the trial. Up to this many frames the sums are np.mean's exactly.
_RPE_CHUNK = 8192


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
    est, gt = as_points(est_xy, "est_xy"), as_points(gt_xy, "gt_xy")
    est_yaw, gt_yaw = as_vector(est_yaw_rad, "est_yaw_rad"), as_vector(gt_yaw_rad, "gt_yaw_rad")
    n = t.shape[0]
    if not (est.shape[0] == gt.shape[0] == est_yaw.shape[0] == gt_yaw.shape[0] == n):
        raise EvaluationError(
            f"rpe: {n} stamps but est {est.shape}/{est_yaw.shape}, gt {gt.shape}/{gt_yaw.shape}"
        )
    pairs, sum_t2, sum_r2 = 0, 0.0, 0.0
    for start in range(0, n, _RPE_CHUNK):
        i, j = rpe_pairs(t, delta_s, start, start + _RPE_CHUNK)
        q_t, q_yaw = _se2_between(gt[i], gt_yaw[i], gt[j], gt_yaw[j])  # Q_i⁻¹Q_j
        p_t, p_yaw = _se2_between(est[i], est_yaw[i], est[j], est_yaw[j])  # P_i⁻¹P_j
        e_t, e_yaw = _se2_between(q_t, q_yaw, p_t, p_yaw)  # E_ij = (Q_i⁻¹Q_j)⁻¹ (P_i⁻¹P_j)
        span_s = (t[j] - t[i]).astype(np.float64) * 1e-9
        sum_t2 += float(np.sum((np.linalg.norm(e_t, axis=1) / span_s) ** 2))
        sum_r2 += float(np.sum((np.abs(wrap_angle(e_yaw)) / span_s) ** 2))
        pairs += i.shape[0]
    if pairs == 0:
        return math.nan, math.nan
    return float(np.sqrt(sum_t2 / pairs)), float(np.degrees(np.sqrt(sum_r2 / pairs)))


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
    est, gt = as_points(est_xy, "est_xy"), as_points(gt_xy, "gt_xy")
    est_yaw, gt_yaw = as_vector(est_yaw_rad, "est_yaw_rad"), as_vector(gt_yaw_rad, "gt_yaw_rad")
    if est.shape != gt.shape or est.shape[0] == 0 or est_yaw.shape[0] == 0 or gt_yaw.shape[0] == 0:
        raise EvaluationError(f"drift: cannot compare {est.shape} with {gt.shape} positions")
    if not gt_distance_m > 0.0 or gt_distance_m < min_distance_m:
        return math.nan
    a = float(gt_yaw[0] - est_yaw[0])
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    final = rot @ (est[-1] - est[0]) + gt[0]
    return float(100.0 * np.linalg.norm(final - gt[-1]) / gt_distance_m)
