"""Trial metrics: cumulative series, zero-intercept fits, floors, ATE/RPE/drift (and evo)."""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vo_eval.config import EvaluationConfig
from vo_eval.errors import EvaluationError
from vo_eval.eval.evaluation import (
    Estimate,
    Reference,
    Series,
    backward_share,
    cumulative_series,
    evaluate_method,
    evaluated_bound,
    fallback_bound_share,
    percent_errors,
    sum_steps_between_valid,
    zero_intercept_fit,
)
from vo_eval.eval.groundtruth import (
    GroundTruthNoise,
    PlanarTrack,
    ground_truth_noise,
    interpolate_track,
    planar_track,
    smooth_track,
)
from vo_eval.eval.standard_metrics import (
    align_se2,
    apply_se2,
    ate_rmse_m,
    drift_pct,
    rpe,
    rpe_pairs,
)
from vo_eval.trajectory import Trajectory3D
from vo_eval.vo.kinematics import integrate_poses


def _track(xy: NDArray[np.float64], yaw: NDArray[np.float64]) -> PlanarTrack:
    n = yaw.shape[0]
    stamp_ns = np.arange(n, dtype=np.int64) * 33_333_333
    return PlanarTrack(stamp_ns, np.asarray(xy, dtype=np.float64), yaw, np.zeros(n))


def _rot2(a: float) -> NDArray[np.float64]:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def test_steps_are_summed_between_valid_frames() -> None:
    steps = np.array([1.0, 2.0, 3.0, 4.0, 5.0])  # frames 0…5, step k−1 → k
    valid = np.array([False, True, True, False, False, True])
    # Valid frames 1, 2, 5: step into frame 2 = 2; into frames 3, 4, 5 = 3 + 4 + 5 = 12.
    np.testing.assert_array_equal(sum_steps_between_valid(steps, valid), [2.0, 12.0])
    with pytest.raises(EvaluationError, match="expected N−1"):
        sum_steps_between_valid(steps, valid[:-1])


def test_cumulative_series_by_hand() -> None:
    gt = _track(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]]), np.array([0.0, 0.5, 0.2]))
    series = cumulative_series(gt, theta12_rad=[0.4, -0.3], L_m=[5.5, 6.0])
    # ΔS = 5, 6; Δψ = 0.5, −0.3.
    np.testing.assert_allclose(series.S_gt_m, [0.0, 5.0, 11.0])
    np.testing.assert_allclose(series.Psi_gt_rad, [0.0, 0.5, 0.8])
    np.testing.assert_allclose(series.Theta_gt_rad, [0.0, 0.5, 0.2])
    np.testing.assert_allclose(series.S_vo_m, [0.0, 5.5, 11.5])
    np.testing.assert_allclose(series.Theta_vo_rad, [0.0, 0.4, 0.1])
    np.testing.assert_allclose(series.e_dt_m, [0.0, 0.5, 0.5])
    np.testing.assert_allclose(series.e_h_rad, [0.0, -0.1, -0.1], atol=1e-15)
    with pytest.raises(EvaluationError, match="need 2 VO steps"):
        cumulative_series(gt, [0.1], [0.1])


def test_zero_intercept_fit_by_hand() -> None:
    # x = 0, 1, 2, 3; y = 0, 0.02, 0.03, 0.07.
    # Σxy = 0.02 + 0.06 + 0.21 = 0.29, Σx² = 14 → slope = 0.29 / 14 = 0.020714285714.
    # Σy² = 0.0004 + 0.0009 + 0.0049 = 0.0062; through the origin Σres² = Σy² − slope·Σxy
    # = 0.0062 − 0.0841 / 14 = 0.000192857142857 → R² = 1 − 0.000192857142857 / 0.0062
    # = 0.968894009217; final ratio = 0.07 / 3 = 0.023333333333.
    fit = zero_intercept_fit([0.0, 1.0, 2.0, 3.0], [0.0, 0.02, 0.03, 0.07])
    assert fit.slope == pytest.approx(0.020714285714, rel=1e-10)
    assert fit.r2 == pytest.approx(0.968894009217, rel=1e-10)
    assert fit.final_ratio == pytest.approx(0.023333333333, rel=1e-10)
    degenerate = zero_intercept_fit([0.0, 0.0], [0.1, 0.2])
    assert math.isnan(degenerate.slope) and math.isnan(degenerate.r2)
    assert zero_intercept_fit([1.0, 2.0], [0.0, 0.0]).r2 == 1.0


def _straight_trial(
    n: int, step_m: float, dpsi_rad: float, l_scale: float, theta_scale: float
) -> tuple[PlanarTrack, NDArray[np.float64], NDArray[np.float64]]:
    yaw = dpsi_rad * np.arange(n, dtype=np.float64)
    heading = yaw[:-1] + dpsi_rad / 2
    xy = np.vstack(
        [
            [0.0, 0.0],
            np.cumsum(step_m * np.column_stack([np.cos(heading), np.sin(heading)]), axis=0),
        ]
    )
    steps = np.full(n - 1, step_m)
    return _track(xy, yaw), l_scale * steps, theta_scale * np.full(n - 1, dpsi_rad)


def test_percent_errors_bounds_and_flags() -> None:
    # 200 steps of 1 cm (S_gt = 1.99 m) turning 5 mrad each (Ψ_gt = 0.995 rad); VO +2 % in
    # distance and −3 % in heading at every step → exact lines through the origin.
    gt, length, theta = _straight_trial(200, 0.01, 0.005, 1.02, 0.97)
    series = cumulative_series(gt, theta, length)
    err = percent_errors(series, d_L_final_m=0.03, d_theta12_final_rad=0.05, cfg=EvaluationConfig())
    assert err.gt_distance_m == pytest.approx(1.99)
    assert err.gt_heading_rad == pytest.approx(0.995)
    assert err.distance_error_pct == pytest.approx(2.0)
    assert err.heading_error_pct == pytest.approx(-3.0)
    assert err.distance_final_ratio_pct == pytest.approx(2.0)
    assert err.heading_final_ratio_pct == pytest.approx(-3.0)
    assert err.distance_r2 == pytest.approx(1.0) and err.heading_r2 == pytest.approx(1.0)
    assert err.distance_bound_pct == pytest.approx(100 * 0.03 / 1.99)
    assert err.heading_bound_pct == pytest.approx(100 * 0.05 / 0.995)
    assert err.within_distance_bound is False  # 2 % > 1.51 %
    assert err.within_heading_bound is True  # 3 % ≤ 5.03 %
    assert err.distance_note == "" and err.heading_note == ""


def test_right_turns_and_an_error_beyond_its_bound() -> None:
    """Θ_gt < 0 ≠ Ψ_gt: a right turn of 5 mrad per 1 cm step (Ψ_gt = 0.995 rad) that the VO
    reads 2 % too sharp (e_h = 0.02 Θ_gt = −0.02 Ψ_gt → −2 %, bound 100 · 0.05/0.995 =
    5.03 %: within) and 5 % short (−5 % against a bound of 100 · 0.03/1.99 = 1.51 %:
    outside, and only |error| says so)."""
    gt, length, theta = _straight_trial(200, 0.01, -0.005, 0.95, 1.02)
    series = cumulative_series(gt, theta, length)
    assert series.Theta_gt_rad[-1] == pytest.approx(-0.995)
    assert series.Psi_gt_rad[-1] == pytest.approx(0.995)
    err = percent_errors(series, d_L_final_m=0.03, d_theta12_final_rad=0.05, cfg=EvaluationConfig())
    assert err.gt_heading_rad == pytest.approx(0.995)
    assert err.heading_error_pct == pytest.approx(-2.0)
    assert err.heading_bound_pct == pytest.approx(100 * 0.05 / 0.995)
    assert err.within_heading_bound is True
    assert err.distance_error_pct == pytest.approx(-5.0)
    assert err.distance_bound_pct == pytest.approx(100 * 0.03 / 1.99)
    assert err.within_distance_bound is False


def _slalom(n: int, step_m: float, swing_rad: float) -> PlanarTrack:
    """Heading steps +swing, −swing, +swing, …: Θ_gt alternates swing, 0; Ψ_gt = k · swing."""
    d_psi = swing_rad * (-1.0) ** np.arange(n - 1)
    yaw = np.concatenate([[0.0], np.cumsum(d_psi)])
    heading = yaw[:-1] + d_psi / 2
    steps = step_m * np.column_stack([np.cos(heading), np.sin(heading)])
    return _track(np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)]), yaw)


def test_slalom_heading_error_is_per_radian_turned() -> None:
    # 201 frames, ±10 mrad turns; the VO's heading drifts 0.1 mrad every step: e_h(k) =
    # 1e-4 k against Ψ_gt(k) = 0.01 k, an exact line of slope 1 % (final ratio 1 % too).
    # Against the signed Θ_gt (0.01, 0, 0.01, …) the "slope" would be ~ +100 %, and
    # Θ_gt(n) = 0 leaves no bound.
    gt = _slalom(201, 0.01, 0.01)
    d_psi = np.diff(gt.yaw_rad)
    series = cumulative_series(gt, d_psi + 1e-4, np.full(200, 0.01))
    assert series.Theta_gt_rad[-1] == pytest.approx(0.0, abs=1e-15)
    assert series.Psi_gt_rad[-1] == pytest.approx(2.0)
    err = percent_errors(series, 0.03, 0.01, EvaluationConfig())
    assert err.heading_error_pct == pytest.approx(1.0, rel=1e-9)
    assert err.heading_r2 == pytest.approx(1.0)
    assert err.heading_bound_pct == pytest.approx(100 * 0.01 / 2.0)  # 0.5 %: outside
    assert err.within_heading_bound is False


def test_curved_error_series_slope_is_not_the_final_ratio() -> None:
    """Three 1 m steps with 0.1 rad turns; the VO reads L = 1.02, 1.01, 1.00 m and
    θ12 = 0.102, 0.101, 0.100 rad, so e_dt = 0, 0.02, 0.03, 0.03 m against S_gt = 0, 1, 2,
    3 m (e_h the same × 0.1 against Ψ_gt). By hand: slope = (0.02 + 0.06 + 0.09)/14 =
    17/1400 → 1.2142857 %; final ratio 0.03/3 → 1 %; R² = 1 − (Σy² − slope Σxy)/Σy² =
    1 − (0.0022 − 0.17²/14)/0.0022 = 0.9383117."""
    yaw = np.array([0.0, 0.1, 0.2, 0.3])
    heading = yaw[:-1] + 0.05
    xy = np.vstack([[0.0, 0.0], np.cumsum(np.column_stack([np.cos(heading), np.sin(heading)]),
                                          axis=0)])
    series = cumulative_series(_track(xy, yaw), [0.102, 0.101, 0.100], [1.02, 1.01, 1.00])
    np.testing.assert_allclose(series.e_dt_m, [0.0, 0.02, 0.03, 0.03], atol=1e-12)
    np.testing.assert_allclose(series.e_h_rad, [0.0, 0.002, 0.003, 0.003], atol=1e-12)
    cfg = EvaluationConfig(min_distance_m=0.0, min_heading_rad=0.0)
    err = percent_errors(series, 0.03, 0.005, cfg)
    slope = 100 * float(Fraction(17, 1400))
    r2 = 1 - (0.0022 - 0.17**2 / 14) / 0.0022
    for pct, final, fit_r2 in (
        (err.distance_error_pct, err.distance_final_ratio_pct, err.distance_r2),
        (err.heading_error_pct, err.heading_final_ratio_pct, err.heading_r2),
    ):
        assert pct == pytest.approx(slope, rel=1e-9)
        assert final == pytest.approx(1.0, rel=1e-9)
        assert fit_r2 == pytest.approx(r2, rel=1e-9)


def test_e26_e27_over_the_evaluated_span_by_hand() -> None:
    # Frames 0…5, evaluated 1, 2 and 4: the span's steps enter frames 2, 3 and 4 — d[1:4] =
    # 2, 3, 6 → √49 = 7 (one frame later: 3, 6, 100; one earlier: 1, 2, 3).
    d = [1.0, 2.0, 3.0, 6.0, 100.0]
    valid = [False, True, True, False, True, False]
    assert evaluated_bound(d, valid) == 7.0
    assert evaluated_bound([1.0, 2.0, np.nan, 6.0, 100.0], [0, 1, 1, 0, 1, 0]) == pytest.approx(
        np.sqrt(40.0)  # a frame without a bound is left out
    )
    assert evaluated_bound([3.0, 4.0], [True, True, True]) == 5.0
    assert evaluated_bound([3.0, 4.0], [False, True, False]) == 0.0
    with pytest.raises(EvaluationError, match="valid marks frame 3 but there are 2 steps"):
        evaluated_bound([3.0, 4.0], [True, False, False, True])


def test_percent_errors_below_floor_are_nan_with_reason() -> None:
    # 3 cm of travel (< 0.1 m) with 0.3 rad of turning: distance NaN, heading kept.
    gt, length, theta = _straight_trial(4, 0.01, 0.1, 1.5, 1.1)
    err = percent_errors(cumulative_series(gt, theta, length), 0.001, 0.01, EvaluationConfig())
    assert math.isnan(err.distance_error_pct) and math.isnan(err.distance_bound_pct)
    assert math.isnan(err.distance_final_ratio_pct) and math.isnan(err.distance_r2)
    assert err.within_distance_bound is None
    assert err.distance_note == "gt distance 0.03 m < floor 0.1 m"
    assert err.heading_error_pct == pytest.approx(10.0) and err.within_heading_bound is False
    # A rotation in place has no distance; a straight line has no heading.
    line, length, theta = _straight_trial(50, 0.01, 0.0, 1.0, 1.0)
    err = percent_errors(cumulative_series(line, theta, length), 0.001, 0.01, EvaluationConfig())
    assert err.heading_note == "gt heading 0 rad < floor 0.2 rad"
    assert err.within_heading_bound is None and math.isnan(err.heading_error_pct)


def test_ate_is_zero_for_a_rigidly_moved_copy_and_known_for_a_scaled_one() -> None:
    rng = np.random.default_rng(31)
    gt = rng.normal(0.0, 1.0, (50, 2))
    est = (gt - [0.5, 2.0]) @ _rot2(0.7).T  # est = R(0.7)(gt − t): a rigid copy
    rot, t = align_se2(est, gt)
    np.testing.assert_allclose(est @ rot.T + t, gt, atol=1e-12)
    assert ate_rmse_m(est, gt) < 1e-12
    moved_xy, moved_yaw = apply_se2(rot, t, est, np.zeros(50))
    np.testing.assert_allclose(moved_xy, gt, atol=1e-12)
    np.testing.assert_allclose(moved_yaw, -0.7)
    # A square of half-side 1 scaled by 1.1: by symmetry R = I, t = 0, and every corner is
    # off by 0.1 · √2 → ATE = 0.141421356.
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    assert ate_rmse_m(1.1 * square, square) == pytest.approx(0.1 * math.sqrt(2))


def test_alignment_never_reflects() -> None:
    rng = np.random.default_rng(32)
    gt = rng.normal(0.0, 1.0, (30, 2))
    rot, _ = align_se2(gt * [-1.0, 1.0], gt)  # a mirror image: the best fit is a reflection
    assert np.linalg.det(rot) == pytest.approx(1.0)
    assert ate_rmse_m(gt * [-1.0, 1.0], gt) > 0.1
    rot, _ = align_se2(np.zeros((3, 2)), gt[:3])
    np.testing.assert_array_equal(rot, np.eye(2))


def test_rpe_pairs_use_the_first_stamp_after_delta() -> None:
    stamps = np.array([0.0, 0.5, 1.2, 1.5, 2.6]) * 1e9
    i, j = rpe_pairs(stamps.astype(np.int64), 1.0)
    assert i.tolist() == [0, 1, 2, 3] and j.tolist() == [2, 3, 4, 4]
    # A spacing below 1 ns still pairs each frame with the next one, never with itself.
    i, j = rpe_pairs(stamps.astype(np.int64), 1e-300)
    assert i.tolist() == [0, 1, 2, 3] and j.tolist() == [1, 2, 3, 4]


def test_rpe_by_hand() -> None:
    stamps = (np.arange(51) * 100_000_000).astype(np.int64)  # 10 Hz, 5 s
    t = stamps * 1e-9
    zeros = np.zeros(51)
    gt_xy = np.column_stack([t, zeros])  # 1 m/s along x
    est_xy = np.column_stack([1.1 * t, zeros])  # 10 % long: 0.1 m error per 1 s pair
    assert rpe(stamps, est_xy, zeros, gt_xy, zeros, 1.0) == pytest.approx((0.1, 0.0))
    # Pairs 2 s apart are normalised by their span: still 0.1 m/s.
    assert rpe(stamps, est_xy, zeros, gt_xy, zeros, 2.0)[0] == pytest.approx(0.1)
    # At rest, the estimate's heading drifts 0.02 rad/s: 1.1459 deg/s, no translation error.
    still = np.zeros((51, 2))
    trans, rot = rpe(stamps, still, 0.02 * t, still, zeros, 1.0)
    assert trans == pytest.approx(0.0) and rot == pytest.approx(math.degrees(0.02))
    assert all(math.isnan(v) for v in rpe(stamps, est_xy, zeros, gt_xy, zeros, 6.0))


def test_rpe_of_a_long_trial_by_complex_numbers_in_bounded_memory() -> None:
    """Past the pairs RPE takes at a time: every pair (jittered stamps, a 3 s gap), each
    E_ij in complex numbers (a pose is p, e^{iψ}; A⁻¹B = (conj(e^{iψ_a})(p_b − p_a),
    ψ_b − ψ_a)), all at once; RPE's temporaries a few (n,) columns, not some 30."""
    import tracemalloc

    n = 50_000
    rng = np.random.default_rng(7)
    dt = rng.integers(30_000_000, 36_000_000, n - 1)
    dt[20_000] = 3_000_000_000
    stamps = np.concatenate([[0], np.cumsum(dt)]).astype(np.int64)
    gt_xy, est_xy = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    gt_yaw, est_yaw = rng.normal(size=n), rng.normal(size=n)
    j = np.searchsorted(stamps, stamps + 1_000_000_000)
    i = np.flatnonzero(j < n)
    j = j[i]
    span = (stamps[j] - stamps[i]) * 1e-9
    assert len(i) > 8192 and span.max() > 3.0  # several chunks, and a pair over the gap
    gt_p, est_p = gt_xy @ [1, 1j], est_xy @ [1, 1j]
    q = np.exp(-1j * gt_yaw[i]) * (gt_p[j] - gt_p[i])  # Q_i⁻¹Q_j
    p = np.exp(-1j * est_yaw[i]) * (est_p[j] - est_p[i])  # P_i⁻¹P_j
    q_yaw, p_yaw = gt_yaw[j] - gt_yaw[i], est_yaw[j] - est_yaw[i]
    e = np.exp(-1j * q_yaw) * (p - q)
    e_yaw = np.angle(np.exp(1j * (p_yaw - q_yaw)))
    want = (np.sqrt(np.mean((np.abs(e) / span) ** 2)),
            np.degrees(np.sqrt(np.mean((e_yaw / span) ** 2))))  # fmt: skip
    tracemalloc.start()
    try:
        got = rpe(stamps, est_xy, est_yaw, gt_xy, gt_yaw, 1.0)
        peak_columns = tracemalloc.get_traced_memory()[1] / (8 * n)
    finally:
        tracemalloc.stop()
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert peak_columns < 8.0


def test_drift_by_hand() -> None:
    # Ground truth 2 m along +x from (1, 1); the estimate in its own frame (start (0, 0),
    # heading +y) goes 2 m along +y then drifts 0.1 m to the left (−x). Aligning the start
    # pose rotates by −π/2: the final error is 0.1 m to the left of +x, i.e. +y → 5 %.
    gt_xy = np.array([[1.0, 1.0], [3.0, 1.0]])
    est_xy = np.array([[0.0, 0.0], [-0.1, 2.0]])
    assert drift_pct(est_xy, gt_xy, 2.0, [math.pi / 2, 0.0], [0.0, 0.0]) == pytest.approx(5.0)
    assert math.isnan(drift_pct(est_xy, gt_xy, 0.05, [0.0, 0.0], [0.0, 0.0], 0.1))


def _write_tum(
    path: Path, stamp_s: NDArray[np.float64], xy: NDArray[np.float64], yaw: NDArray[np.float64]
) -> None:
    quat = Rotation.from_rotvec(np.outer(yaw, [0.0, 0.0, 1.0])).as_quat()  # xyzw
    rows = np.column_stack([stamp_s, xy, np.zeros(len(yaw)), quat])
    np.savetxt(path, rows, fmt="%.9f")


def _read_planar(path: Path) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    rows = np.loadtxt(path)
    traj = Trajectory3D(np.round(rows[:, 0] * 1e9).astype(np.int64), rows[:, 1:4], rows[:, 4:8])
    track = planar_track(traj, [0.0, 0.0, 1.0], forward_axis=[1.0, 0.0, 0.0])
    return track.stamp_ns, track.xy_m, track.yaw_rad


def test_metrics_agree_with_evo_on_the_same_tum_files(tmp_path: Path) -> None:
    evo_metrics = pytest.importorskip("evo.core.metrics")
    file_interface = pytest.importorskip("evo.tools.file_interface")
    rng = np.random.default_rng(33)
    rate_hz, n = 25.0, 1000  # 40 s; Δ = 1 s is exactly 25 frames
    stamp_s = 1000.0 + np.arange(n) / rate_hz
    t = stamp_s - stamp_s[0]
    yaw = 0.3 * t + 0.5 * np.sin(0.2 * t)
    xy = np.cumsum(0.4 / rate_hz * np.column_stack([np.cos(yaw), np.sin(yaw)]), axis=0)
    # The estimate: noisy, drifting steps integrated in its own frame (start pose moved).
    d_yaw = np.diff(yaw) * 0.97 + rng.normal(0.0, 2e-3, n - 1)
    est_yaw = 0.9 + np.concatenate([[0.0], np.cumsum(d_yaw)])
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=1) * 1.02 + rng.normal(0.0, 1e-3, n - 1)
    increments = steps[:, None] * np.column_stack([np.cos(est_yaw[:-1]), np.sin(est_yaw[:-1])])
    est_xy = np.vstack([np.zeros(2), np.cumsum(increments, axis=0)]) + np.array([2.0, -1.0])
    _write_tum(tmp_path / "gt.txt", stamp_s, xy, yaw)
    _write_tum(tmp_path / "est.txt", stamp_s, est_xy, est_yaw)

    stamps, gt_xy_r, gt_yaw_r = _read_planar(tmp_path / "gt.txt")
    _, est_xy_r, est_yaw_r = _read_planar(tmp_path / "est.txt")
    ref = file_interface.read_tum_trajectory_file(str(tmp_path / "gt.txt"))
    est = file_interface.read_tum_trajectory_file(str(tmp_path / "est.txt"))
    rmse = evo_metrics.StatisticsType.rmse

    # APE after SE(3) Umeyama without scale = SE(2) alignment for planar data.
    aligned = copy.deepcopy(est)
    aligned.align(ref, correct_scale=False)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, aligned))
    assert ate_rmse_m(est_xy_r, gt_xy_r) == pytest.approx(ape.get_statistic(rmse), rel=1e-6)

    # RPE over all pairs 25 frames (= 1 s) apart, divided by the 1 s span.
    ours = rpe(stamps, est_xy_r, est_yaw_r, gt_xy_r, gt_yaw_r, 1.0)
    theirs = []
    for relation in (
        evo_metrics.PoseRelation.translation_part,
        evo_metrics.PoseRelation.rotation_angle_deg,
    ):
        metric = evo_metrics.RPE(relation, 25, evo_metrics.Unit.frames, all_pairs=True)
        metric.process_data((ref, est))
        theirs.append(metric.get_statistic(rmse) / 1.0)
    assert ours == pytest.approx(tuple(theirs), rel=1e-6)

    # Drift: evo's origin alignment, then the final position error.
    origin = copy.deepcopy(est)
    origin.align_origin(ref)
    final_error = float(np.linalg.norm(origin.positions_xyz[-1] - ref.positions_xyz[-1]))
    distance = float(np.sum(np.linalg.norm(np.diff(gt_xy_r, axis=0), axis=1)))
    assert drift_pct(est_xy_r, gt_xy_r, distance, est_yaw_r, gt_yaw_r) == pytest.approx(
        100 * final_error / distance, rel=1e-6
    )


# --------------------------------------------- ground truth near its noise (issue 11, item 5)


def _mocap_trial(
    rng: np.random.Generator, xy: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    yaw: Callable[[NDArray[np.float64]], NDArray[np.float64]], vo_l: float, vo_theta: float,
) -> tuple[Series, GroundTruthNoise]:
    """10 s of 100 Hz mocap with the simulator's noise (0.93 mm, 2 mrad), 30 fps frames;
    the VO reads the true steps × ``vo_l`` and × ``vo_theta``. Returns the series and the
    noise estimate as the runner makes them."""
    stamp_ns = 1_300_000_000_000_000_000 + np.arange(1001, dtype=np.int64) * 10_000_000
    t = (stamp_ns - stamp_ns[0]) * 1e-9
    frames = stamp_ns[0] + np.round((0.05 + np.arange(297) / 30) * 1e9).astype(np.int64)
    t_f = (frames - stamp_ns[0]) * 1e-9
    raw = PlanarTrack(stamp_ns, xy(t) + rng.normal(0.0, 0.93e-3, (t.size, 2)),
                      yaw(t) + rng.normal(0.0, 2e-3, t.size), np.zeros(t.size))
    cfg = EvaluationConfig()
    gt, valid = interpolate_track(smooth_track(raw, cfg.smoothing_window_s, cfg.smoothing),
                                  frames, cfg.max_gap_s)
    assert valid.all()
    true_l = np.linalg.norm(np.diff(xy(t_f), axis=0), axis=1)
    true_theta = np.diff(yaw(t_f))
    noise = ground_truth_noise(raw, frames, cfg.smoothing_window_s, cfg.smoothing, cfg.max_gap_s)
    return cumulative_series(gt, vo_theta * true_theta, vo_l * true_l), noise


def _spin(t: NDArray[np.float64]) -> NDArray[np.float64]:
    """0.5 rad/s after a 1 rad/s² ramp (configs/benchmarks/rotate_in_place.toml)."""
    return np.where(t < 0.5, 0.5 * t**2, 0.125 + 0.5 * (t - 0.5))


def test_spin_in_place_has_no_distance_percentage_and_keeps_its_heading() -> None:
    rng = np.random.default_rng(50)
    series, noise = _mocap_trial(rng, lambda t: np.zeros((t.size, 2)), _spin, 1.0, 1.005)
    cfg = EvaluationConfig()
    # The failure: S_gt ≈ 0.12 m of noise passes the 0.1 m floor, and a VO that
    # reads 0 correctly is "−100 %".
    assert 0.1 < series.S_gt_m[-1] < 0.15
    old = percent_errors(series, 0.01, 0.01, cfg)
    assert old.distance_error_pct == pytest.approx(-100.0)
    err = percent_errors(series, 0.01, 0.01, cfg, noise)
    assert noise.distance_m == pytest.approx(series.S_gt_m[-1], rel=0.05)  # all of it noise
    assert math.isnan(err.distance_error_pct) and math.isnan(err.distance_bound_pct)
    assert math.isnan(err.distance_final_ratio_pct) and err.within_distance_bound is None
    assert "not clearly above the noise" in err.distance_note
    assert f"{series.S_gt_m[-1]:.3g} m < 10 × {noise.distance_m:.3g} m" in err.distance_note
    assert noise.position_sigma_m == pytest.approx(0.93e-3, rel=0.06)  # 2.5 sd of one draw
    assert f"(σ {1e3 * noise.position_sigma_m:.2g} mm per axis)" in err.distance_note
    # Heading: Ψ_gt ≈ 4.81 rad, 29× its noise path (0.17 rad): kept, +0.5 % as simulated.
    assert err.heading_note == ""
    assert err.heading_error_pct == pytest.approx(0.5, abs=0.05)


def test_slow_creep_has_no_distance_percentage() -> None:
    # 1 cm/s for 10 s: 0.098 m of travel reads S_gt ≈ 0.15 m (above the 0.1 m floor); the VO
    # reads the true 0.098 m and today's evaluation calls that −35 %.
    rng = np.random.default_rng(51)
    series, noise = _mocap_trial(
        rng, lambda t: np.column_stack([0.01 * t, np.zeros(t.size)]), lambda t: 0.0 * t, 1.0, 1.0
    )
    cfg = EvaluationConfig()
    assert series.S_gt_m[-1] > 0.14
    assert percent_errors(series, 0.01, 0.01, cfg).distance_error_pct < -25.0
    err = percent_errors(series, 0.01, 0.01, cfg, noise)
    assert math.isnan(err.distance_error_pct) and "not clearly above" in err.distance_note
    assert math.isnan(err.heading_error_pct) and err.heading_note  # no turn either
    # With the check off (noise_factor = 0), the old number comes back.
    off = percent_errors(series, 0.01, 0.01, EvaluationConfig(noise_factor=0.0), noise)
    assert off.distance_error_pct < -25.0 and off.distance_note == ""


def test_an_ordinary_trial_is_not_affected_by_the_noise_check() -> None:
    # A 0.3 m/s circle of radius 1.5 m (3 m, 2 rad), VO +1 % in distance, −2 % in heading.
    rng = np.random.default_rng(52)
    series, noise = _mocap_trial(
        rng, lambda t: 1.5 * np.column_stack([np.sin(0.2 * t), 1.0 - np.cos(0.2 * t)]),
        lambda t: 0.2 * t, 1.01, 0.98,
    )
    cfg = EvaluationConfig()
    err = percent_errors(series, 0.03, 0.05, cfg, noise)
    assert err == percent_errors(series, 0.03, 0.05, cfg)  # identical to no check at all
    assert series.S_gt_m[-1] > 20 * noise.distance_m
    assert err.distance_error_pct == pytest.approx(1.0, abs=0.05)
    assert err.heading_error_pct == pytest.approx(-2.0, abs=0.05)


def test_noise_threshold_by_hand() -> None:
    # S_gt(n) = 1.99 m, Ψ_gt(n) = 0.995 rad (as above): a noise path of 0.2 m puts the
    # distance below 10 × 0.2 = 2 m; 0.1989 m (10 × = 1.989 m) does not.
    gt, length, theta = _straight_trial(200, 0.01, 0.005, 1.02, 0.97)
    series = cumulative_series(gt, theta, length)
    cfg = EvaluationConfig()
    below = percent_errors(series, 0.03, 0.05, cfg, GroundTruthNoise(1e-3, 1e-3, 0.2, 0.05, 100))
    assert math.isnan(below.distance_error_pct) and below.heading_error_pct == pytest.approx(-3.0)
    assert below.distance_note == (
        "gt distance 1.99 m < 10 × 0.2 m, what mocap noise alone gives (σ 1 mm per axis): "
        "not clearly above the noise"
    )
    edge = percent_errors(series, 0.03, 0.05, cfg, GroundTruthNoise(1e-3, 1e-3, 0.1989, 0.0994, 1))
    assert edge.distance_error_pct == pytest.approx(2.0) and edge.distance_note == ""
    assert edge.heading_error_pct == pytest.approx(-3.0) and edge.heading_note == ""
    head = percent_errors(series, 0.03, 0.05, cfg, GroundTruthNoise(1e-3, 2e-3, 0.0, 0.1, 1))
    assert math.isnan(head.heading_error_pct) and head.within_heading_bound is None
    assert "gt heading 0.995 rad < 10 × 0.1 rad" in head.heading_note
    assert "(σ 2 mrad)" in head.heading_note
    nan = GroundTruthNoise(math.nan, math.nan, math.nan, math.nan, 0)
    assert percent_errors(series, 0.03, 0.05, cfg, nan) == percent_errors(series, 0.03, 0.05, cfg)


# --- evaluate_method: one estimate of any source against the reference -----------------


def _straight_reference(n: int = 11, valid: NDArray[np.bool_] | None = None) -> Reference:
    """Ground truth driving 1 m/s along +y for n frames 1 s apart (yaw π/2: the VO's
    forward axis ẑ maps to the plane's second axis, see ``vo_pose_2d``)."""
    ok = np.ones(n, dtype=bool) if valid is None else valid
    k = np.flatnonzero(ok).astype(np.float64)
    track = PlanarTrack(
        stamp_ns=(k * 1e9).astype(np.int64),
        xy_m=np.column_stack([np.zeros(k.size), k]),
        yaw_rad=np.full(k.size, math.pi / 2),
        out_of_plane_m=np.zeros(k.size),
    )
    return Reference(ok, track, GroundTruthNoise(math.nan, math.nan, math.nan, math.nan, 0))


def _straight_estimate(
    n: int,
    step_m: float,
    bound_m: NDArray[np.float64] | None = None,
    fallback: NDArray[np.bool_] | None = None,
) -> Estimate:
    """n frames, every step ``step_m`` straight ahead; ``bound_m`` bounds both L and θ."""
    length = np.full(n - 1, step_m)
    theta = np.zeros(n - 1)
    return Estimate("wheels", integrate_poses(theta, length), length, theta, bound_m, bound_m,
                    fallback)  # fmt: skip


def test_evaluate_method_scores_a_source_without_bounds_by_hand() -> None:
    """An odometry that reads every 1 m step as 1.1 m: distance error +10 % (e_dt = 0.1 S),
    drift 1 m over 10 m, RPE 0.1 m per 1 s pair; no bound, so no within verdict."""
    m = evaluate_method(_straight_estimate(11, 1.1), _straight_reference(), EvaluationConfig())
    assert m.errors.distance_error_pct == pytest.approx(10.0, abs=1e-9)
    assert m.errors.gt_distance_m == pytest.approx(10.0)
    assert math.isnan(m.errors.distance_bound_pct) and m.errors.within_distance_bound is None
    assert m.drift_pct == pytest.approx(10.0)
    # Aligned by SE(2): frame i is 0.1 i − 0.5 m off, RMS 0.1 √(mean (i − 5)²) = 0.1 √10.
    assert m.ate_rmse_m == pytest.approx(0.1 * math.sqrt(10.0))
    assert m.rpe_trans_m_s == pytest.approx(0.1) and m.rpe_rot_deg_s == pytest.approx(0.0)
    assert math.isnan(m.errors.heading_error_pct)  # 0 rad of turning is below the floor
    assert m.notes == ("gt heading 0 rad < floor 0.2 rad",)
    assert m.series.S_vo_m[-1] == pytest.approx(11.0)


def test_evaluate_method_sums_the_steps_across_an_excluded_frame() -> None:
    """Frame 5 has no ground truth: the estimate's steps 4→5 and 5→6 count as one."""
    valid = np.ones(11, dtype=bool)
    valid[5] = False
    m = evaluate_method(_straight_estimate(11, 1.0), _straight_reference(11, valid),
                        EvaluationConfig())  # fmt: skip
    assert len(m.series.S_vo_m) == 10
    assert np.allclose(m.series.e_dt_m, 0.0) and m.ate_rmse_m == pytest.approx(0.0, abs=1e-12)


def test_evaluate_method_claims_no_bound_that_rests_on_fallback_steps() -> None:
    n = 11
    bound = np.full(n - 1, 0.5)  # 0.5 m per step: √10 · 0.5 = 1.58 m of 10 m, 15.8 %
    fallback = np.zeros(n - 1, dtype=bool)
    ref, cfg = _straight_reference(), EvaluationConfig()
    est = _straight_estimate(n, 1.01, bound, fallback)
    m = evaluate_method(est, ref, cfg)
    assert m.errors.distance_bound_pct == pytest.approx(100 * math.sqrt(10) * 0.5 / 10)
    assert m.errors.within_distance_bound is True
    fallback[:6] = True  # 6 of 10 equal steps: 60 % of Σ d² > FALLBACK_BOUND_SHARE
    m = evaluate_method(est, ref, cfg)
    assert m.errors.within_distance_bound is None
    assert "distance bound 60 % from fallback frames (prior box): within-bound not claimed" in (
        m.notes
    )
    # In quadrature, not by sum: 3 fallback steps of 0.5 m against 7 of 0.25 m hold
    # 3 · 0.25 / (3 · 0.25 + 7 · 0.0625) = 63 % of Σ d² (but 46 % of Σ d): not claimed.
    bound[3:] = 0.25
    fallback[:] = False
    fallback[:3] = True
    assert fallback_bound_share(bound, fallback) == pytest.approx(0.75 / 1.1875)
    m = evaluate_method(est, ref, cfg)
    assert m.errors.within_distance_bound is None
    assert "distance bound 63 % from fallback frames" in "; ".join(m.notes)


def test_evaluate_method_claims_no_bound_for_steps_on_doubtful_matches() -> None:
    """A lost lock (Estimate.doubtful): more than 5 % of the evaluated steps on a few,
    likely wrong, matches claim neither flag; 5 % or fewer leave them claimed."""
    n = 41
    ref, cfg = _straight_reference(n), EvaluationConfig()
    doubtful = np.zeros(n - 1, dtype=bool)
    doubtful[:2] = True  # 2 of 40 = 5 %: claimed
    est = dataclasses.replace(
        _straight_estimate(n, 1.01, np.full(n - 1, 0.5), np.zeros(n - 1, dtype=bool)),
        doubtful=doubtful,
    )
    m = evaluate_method(est, ref, cfg)
    assert m.errors.within_distance_bound is True
    assert not any("within-bound not claimed" in note for note in m.notes)
    doubtful[2] = True  # 3 of 40 = 7.5 %
    m = evaluate_method(est, ref, cfg)
    assert m.errors.within_distance_bound is None and m.errors.within_heading_bound is None
    assert ("3 of 40 evaluated steps (7.5 %) on a few, likely wrong, matches: "
            "within-bound not claimed") in m.notes  # fmt: skip


def test_backward_share_by_hand() -> None:
    """Heading +y (ψ = π/2): steps +1, −1, +2 m along y and one of 1 m sideways (along −x):
    1 of the 5 m of path is backward; turning the heading round makes 3 of 5 backward."""
    xy = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 2.0], [-1.0, 2.0]])
    assert backward_share(xy, np.full(5, math.pi / 2)) == pytest.approx(0.2)
    assert backward_share(xy, np.full(5, -math.pi / 2)) == pytest.approx(0.6)
    # The mid-heading of a step: a quarter turn from +x to +y, stepping along +x·+y.
    turn = np.array([0.0, math.pi / 2])
    assert backward_share([[0.0, 0.0], [1.0, 1.0]], turn) == 0.0
    assert backward_share([[0.0, 0.0], [-1.0, -1.0]], turn) == pytest.approx(1.0)
    assert backward_share(np.zeros((3, 2)), np.zeros(3)) == 0.0  # no path


def test_a_trial_whose_ground_truth_reverses_is_noted(tmp_path: Path) -> None:
    """The shipped handheld sample moves back and forth: its notes say how much of the
    ground truth's path is backward (and why the distance then reads short)."""
    from click.testing import CliRunner
    from vo_eval.cli import main

    sample = Path(__file__).resolve().parents[1] / "datasets" / "tum_fr1_xyz_60"
    out = tmp_path / "r"
    res = CliRunner().invoke(main, ["run", str(sample), "--out", str(out), "--no-figures"])
    assert res.exit_code == 0, res.output
    text = (out / "summary.md").read_text(encoding="utf-8")
    assert re.search(r"the ground truth moves backward over \d+ % of its path", text)
