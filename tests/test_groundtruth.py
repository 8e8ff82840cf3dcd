"""Ground-truth processing: vertical, heading sign, smoothing bias, interpolation, planarity."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vo_eval.config import EvaluationConfig, Smoothing, Vertical
from vo_eval.errors import EvaluationError
from vo_eval.eval.groundtruth import (
    PlanarTrack,
    choose_vertical,
    ground_truth_noise,
    interpolate_track,
    is_planar,
    planar_track,
    planarity,
    savgol_window_samples,
    smooth_track,
)
from vo_eval.trajectory import Trajectory3D

RATE_HZ = 100.0
AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.eye(3)[2]}


def _stamps(
    duration_s: float, rate_hz: float = RATE_HZ, start_s: float = 1.0e9
) -> NDArray[np.int64]:
    n = round(duration_s * rate_hz) + 1
    return np.int64(start_s * 1e9) + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)


def _traj(stamp_ns: NDArray[np.int64], pos: NDArray[np.float64], rot: Rotation) -> Trajectory3D:
    return Trajectory3D(stamp_ns, np.asarray(pos, dtype=np.float64), rot.as_quat(), "synthetic")


def _circle_world(
    rng: np.random.Generator,
    up: str,
    radius: float = 1.5,
    omega: float = 0.4,
    duration: float = 20.0,
) -> tuple[Trajectory3D, NDArray[np.float64]]:
    """A CCW circle seen from above (rotation about +up), randomly mounted body, 1 mm noise.

    Built with rotations about the world's up axis only, independently of `plane_basis`.
    Returns the trajectory and the true heading change ψ(t) − ψ(0) = ω t.
    """
    stamp_ns = _stamps(duration)
    t = (stamp_ns - stamp_ns[0]) * 1e-9
    turn = Rotation.from_rotvec(np.outer(omega * t, AXES[up]))
    start = np.roll(np.array([radius, 0.0, 0.0]), "xyz".index(up) + 1)  # a point ⟂ up
    pos = turn.apply(start) + 0.8 * AXES[up] + rng.normal(0.0, 1e-3, (t.size, 3))
    mount = Rotation.random(random_state=rng)
    return _traj(stamp_ns, pos, turn * mount), omega * t


@pytest.mark.parametrize("up", ["z", "y"])
def test_auto_vertical_plane_fit_finds_up_for_any_mounting(up: str) -> None:
    rng = np.random.default_rng(1 + "xyz".index(up))
    traj, _ = _circle_world(rng, up)
    choice = choose_vertical(traj, Vertical.AUTO)
    assert np.degrees(np.arccos(choice.up @ AXES[up])) < 0.5
    assert choice.label.startswith(f"auto: plane fit normal ≈ +{up}")


@pytest.mark.parametrize("up", ["z", "y"])
def test_auto_vertical_rotation_in_place_uses_rotation_axis(up: str) -> None:
    rng = np.random.default_rng(11 + "xyz".index(up))
    stamp_ns = _stamps(10.0)
    t = (stamp_ns - stamp_ns[0]) * 1e-9
    noise = Rotation.from_rotvec(rng.normal(0.0, np.radians(0.1), (t.size, 3)))
    rot = (
        noise
        * Rotation.from_rotvec(np.outer(0.6 * t, AXES[up]))
        * Rotation.random(random_state=rng)
    )
    pos = np.array([0.3, -1.2, 0.9]) + rng.normal(0.0, 1e-3, (t.size, 3))  # a point + noise
    choice = choose_vertical(_traj(stamp_ns, pos, rot), Vertical.AUTO)
    assert np.degrees(np.arccos(choice.up @ AXES[up])) < 0.5
    assert choice.label.startswith(f"auto: rotation axis ≈ +{up}")


def test_auto_vertical_without_plane_or_axis_is_labelled_weak() -> None:
    rng = np.random.default_rng(3)
    n = 500
    traj = _traj(_stamps((n - 1) / RATE_HZ), rng.normal(0.0, 0.2, (n, 3)), Rotation.random(n, rng))
    assert "weak" in choose_vertical(traj, Vertical.AUTO).label


def test_configured_vertical_is_the_positive_axis() -> None:
    rng = np.random.default_rng(4)
    traj, _ = _circle_world(rng, "z")
    choice = choose_vertical(traj, Vertical.Y)
    np.testing.assert_array_equal(choice.up, [0.0, 1.0, 0.0])
    assert choice.label == "y (config)"


def test_auto_vertical_needs_three_poses() -> None:
    rng = np.random.default_rng(5)
    traj, _ = _circle_world(rng, "z", duration=0.01)
    with pytest.raises(EvaluationError, match="at least 3"):
        choose_vertical(traj, Vertical.AUTO)


@pytest.mark.parametrize("up", ["z", "y"])
def test_ccw_circle_seen_from_above_has_increasing_yaw(up: str) -> None:
    rng = np.random.default_rng(21 + "xyz".index(up))
    traj, psi = _circle_world(rng, up, omega=0.5)
    track = planar_track(traj, AXES[up])
    assert np.all(np.diff(track.yaw_rad) > 0)
    np.testing.assert_allclose(track.yaw_rad - track.yaw_rad[0], psi, atol=1e-9)
    np.testing.assert_allclose(track.out_of_plane_m, 0.8, atol=5e-3)
    # The in-plane basis is right-handed about up: the position also turns CCW.
    angle = np.unwrap(np.arctan2(track.xy_m[:, 1], track.xy_m[:, 0]))
    assert angle[-1] - angle[0] == pytest.approx(psi[-1], abs=0.01)


def _track(
    stamp_ns: NDArray[np.int64], xy: NDArray[np.float64], yaw: NDArray[np.float64]
) -> PlanarTrack:
    return PlanarTrack(stamp_ns, xy, yaw, np.zeros(stamp_ns.shape[0]))


def test_interpolation_takes_the_short_arc_across_pi() -> None:
    stamp_ns = _stamps(0.02)  # three samples, 10 ms apart
    yaw = np.array([3.10, -3.10, -3.00])  # wrapped: a CCW turn across +π
    rot = Rotation.from_rotvec(np.outer(yaw, [0.0, 0.0, 1.0]))
    track = planar_track(_traj(stamp_ns, np.zeros((3, 3)), rot), [0.0, 0.0, 1.0])
    mid, valid = interpolate_track(track, stamp_ns[:1] + 5_000_000, max_gap_s=0.05)
    assert valid.tolist() == [True]
    wrapped = (mid.yaw_rad[0] + np.pi) % (2 * np.pi) - np.pi
    assert abs(abs(wrapped) - np.pi) < 1e-9  # halfway between 3.10 and 3.10 + 0.083 is π


def test_interpolation_excludes_gaps_and_outside_span() -> None:
    stamp_ns = np.concatenate([_stamps(1.0), _stamps(1.0, start_s=1.0e9 + 1.2)])
    t = (stamp_ns - stamp_ns[0]) * 1e-9
    track = _track(stamp_ns, np.column_stack([t, 2 * t]), 0.1 * t)
    s0 = stamp_ns[0]
    query = s0 + np.array([-1, 0, 505, 1_010, 1_100, 1_160, 2_200, 2_201]) * 1_000_000
    out, valid = interpolate_track(track, query, max_gap_s=0.05)
    # -1 ms outside; 0 first sample; 0.505 s between samples; 1.01 s 10 ms after the last
    # sample before the gap; 1.10 s 100 ms from any sample; 1.16 s 40 ms before the next;
    # 2.2 s the last sample; 2.201 s outside.
    assert valid.tolist() == [False, True, True, True, False, True, True, False]
    np.testing.assert_allclose(out.xy_m[valid, 0], [0.0, 0.505, 1.01 * 1.0, 1.16, 2.2], atol=1e-9)
    np.testing.assert_allclose(out.yaw_rad[valid], 0.1 * out.xy_m[valid, 0], atol=1e-12)
    assert np.all(np.isnan(out.xy_m[~valid]))


def _s_true(omega: float, radius: float, t_s: NDArray[np.float64]) -> float:
    return float(radius * omega * (t_s[-1] - t_s[0]))


def test_mocap_noise_biases_path_length_and_smoothing_removes_it() -> None:
    # SPEC numbers: 0.3 m/s, 1 mm mocap noise per axis at 100 Hz, differenced at 30 fps
    # frame times → |Δp| = 1 cm, expected bias ≈ σ²/|Δp| per step = 1 % of the distance.
    # (Linear interpolation between two noisy samples averages them: the interpolated noise
    # variance is (w² + (1 − w)²) σ², 2/3 σ² on average, so ~0.67 % is expected here.)
    rng = np.random.default_rng(7)
    speed, radius, sigma = 0.3, 2.0, 1e-3
    omega = speed / radius
    stamp_ns = _stamps(30.0)
    t = (stamp_ns - stamp_ns[0]) * 1e-9
    xy = radius * np.column_stack([np.cos(omega * t), np.sin(omega * t)])
    noisy = _track(stamp_ns, xy + rng.normal(0.0, sigma, xy.shape), omega * t)
    frames = stamp_ns[0] + np.round((0.4 + np.arange(800) / 30.0) * 1e9).astype(np.int64)
    t_frames = (frames - stamp_ns[0]) * 1e-9
    truth = _s_true(omega, radius, t_frames)

    def path_bias(track: PlanarTrack) -> float:
        at, valid = interpolate_track(track, frames, max_gap_s=0.05)
        assert valid.all()
        steps = np.linalg.norm(np.diff(at.xy_m, axis=0), axis=1)
        return float(steps.sum() / truth - 1.0)

    expected = sigma**2 / (speed / 30.0) ** 2  # relative bias, 1 %
    raw = path_bias(noisy)
    assert 0.5 * expected < raw < 1.5 * expected
    smoothed = path_bias(smooth_track(noisy, 0.15, Smoothing.SAVGOL))
    assert abs(smoothed) < 0.002
    assert path_bias(smooth_track(noisy, 0.15, Smoothing.NONE)) == raw
    clean = _track(stamp_ns, xy, omega * t)
    assert abs(path_bias(smooth_track(clean, 0.15, Smoothing.SAVGOL))) < 1e-5


def test_smoothing_handles_jitter_dropouts_and_short_tracks() -> None:
    rng = np.random.default_rng(8)
    stamp_ns = _stamps(6.0)
    stamp_ns = stamp_ns + rng.integers(-500_000, 500_000, stamp_ns.size)  # ±0.5 ms jitter
    stamp_ns = np.delete(stamp_ns, np.arange(200, 230))  # a 0.3 s dropout
    t = (stamp_ns - stamp_ns[0]) * 1e-9
    xy = np.column_stack([np.cos(0.5 * t), np.sin(0.5 * t)])  # noiseless: must survive as is
    track = _track(stamp_ns, xy, 0.5 * t)
    out = smooth_track(track, 0.15, Smoothing.SAVGOL)
    np.testing.assert_allclose(out.xy_m, xy, atol=2e-5)
    np.testing.assert_allclose(out.yaw_rad, 0.5 * t, atol=2e-5)
    assert savgol_window_samples(stamp_ns, 0.15) == 15
    assert savgol_window_samples(stamp_ns, 0.02) == 5
    short = track.take(np.arange(4))
    assert smooth_track(short, 0.15, Smoothing.SAVGOL) is short


def test_planar_trajectory_passes_planarity() -> None:
    rng = np.random.default_rng(9)
    traj, _ = _circle_world(rng, "z")
    result = planarity(traj, [0.0, 0.0, 1.0])
    assert result.out_of_plane_range_m < 0.01 and result.tilt_rms_deg < 1e-6
    assert is_planar(result, EvaluationConfig()) == (True, "")


def test_tilting_bobbing_trajectory_warns_with_numbers() -> None:
    rng = np.random.default_rng(10)
    traj, _ = _circle_world(rng, "z", duration=10.0)
    t = (traj.stamp_ns - traj.stamp_ns[0]) * 1e-9
    bob = 0.05 * np.sin(2 * np.pi * 0.5 * t)  # ±5 cm, like a handheld camera
    tilt = Rotation.from_rotvec(np.outer(np.radians(10.0) * np.sin(2 * np.pi * 0.3 * t), [1, 0, 0]))
    rot = tilt * Rotation.from_quat(traj.quat_xyzw)
    hand = _traj(traj.stamp_ns, traj.position_m + np.outer(bob, [0, 0, 1]), rot)
    result = planarity(hand, [0.0, 0.0, 1.0])
    # The swing angle is the angle between up and R(t) R(t0)ᵀ up (independent check).
    moved = (rot * rot[0].inv()).apply([0.0, 0.0, 1.0])
    angle = np.degrees(np.arccos(np.clip(moved[:, 2], -1, 1)))
    assert result.tilt_rms_deg == pytest.approx(np.sqrt(np.mean(angle**2)), rel=1e-9)
    assert result.tilt_rms_deg == pytest.approx(10.0 / np.sqrt(2), rel=0.02)
    assert result.out_of_plane_range_m == pytest.approx(0.1, abs=0.01)
    ok, warning = is_planar(result, EvaluationConfig())
    assert not ok
    assert f"out-of-plane range {result.out_of_plane_range_m:.3g} m > 0.05 m" in warning
    assert f"tilt RMS {result.tilt_rms_deg:.2f}° > 5°" in warning
    window = planarity(hand, [0.0, 0.0, 1.0], int(hand.stamp_ns[0]), int(hand.stamp_ns[10]))
    assert window.n_samples == 11 and window.out_of_plane_range_m < result.out_of_plane_range_m


@pytest.mark.parametrize("forward", [None, (0.0, 0.0, 1.0)])
def test_rotations_in_chunks_give_the_same_track_and_tilt(
    forward: tuple[float, float, float] | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rotations are converted a chunk at a time (bounded memory): 97-sample chunks,
    which split the 1001-sample trial unevenly, must agree with one chunk, and the
    tilt with an independent whole-array computation."""
    import vo_eval.eval.groundtruth as gtmod

    rng = np.random.default_rng(11)
    traj, _ = _circle_world(rng, "z", duration=10.0)
    t = (traj.stamp_ns - traj.stamp_ns[0]) * 1e-9
    tilt = Rotation.from_rotvec(np.outer(np.radians(8.0) * np.sin(2 * np.pi * 0.3 * t), [1, 0, 0]))
    rot = tilt * Rotation.from_quat(traj.quat_xyzw)
    hand = _traj(traj.stamp_ns, traj.position_m, rot)
    up = [0.0, 0.0, 1.0]
    whole_track, whole_tilt = planar_track(hand, up, forward), planarity(hand, up)
    monkeypatch.setattr(gtmod, "_CHUNK", 97)
    track, tilted = planar_track(hand, up, forward), planarity(hand, up)
    np.testing.assert_allclose(track.yaw_rad, whole_track.yaw_rad, rtol=0, atol=1e-12)
    assert tilted.tilt_rms_deg == pytest.approx(whole_tilt.tilt_rms_deg, rel=1e-12)
    assert tilted.tilt_max_deg == pytest.approx(whole_tilt.tilt_max_deg, rel=1e-12)
    moved = (rot * rot[0].inv()).apply(up)
    angle = np.degrees(np.arccos(np.clip(moved[:, 2], -1, 1)))
    assert tilted.tilt_max_deg == pytest.approx(angle.max(), rel=1e-6)


# ------------------------------------------------------------------ mocap noise (issue 11)

SIM_SIGMA_M, SIM_SIGMA_RAD = 0.93e-3, 2e-3  # the simulator's mocap noise


def _frames_30fps(stamp_ns: NDArray[np.int64], start_s: float = 0.05) -> NDArray[np.int64]:
    span_s = (stamp_ns[-1] - stamp_ns[0]) * 1e-9
    k = np.arange(int((span_s - 2 * start_s) * 30))
    return stamp_ns[0] + np.round((start_s + k / 30) * 1e9).astype(np.int64)


def _noisy(
    rng: np.random.Generator, stamp_ns: NDArray[np.int64], xy: NDArray[np.float64],
    yaw: NDArray[np.float64],
) -> PlanarTrack:
    return _track(stamp_ns, xy + rng.normal(0.0, SIM_SIGMA_M, xy.shape),
                  yaw + rng.normal(0.0, SIM_SIGMA_RAD, yaw.shape))


def test_savgol_residual_variance_is_one_minus_the_centre_coefficient() -> None:
    """E[r²] = σ²(1 − h0) in the interior, h0 = 3(3m² + 3m − 1)/((2m − 1)(2m + 1)(2m + 3))
    for a quadratic over 2m + 1 samples (hand-derived: the hat matrix is idempotent, so
    Σ_j h_j² = h0). The estimator's σ is unbiased on a track at rest and on smooth motion."""
    m = 7  # 15 samples = 0.15 s at 100 Hz
    h0 = 3 * (3 * m**2 + 3 * m - 1) / ((2 * m - 1) * (2 * m + 1) * (2 * m + 3))
    assert h0 == pytest.approx(501 / 3315, rel=1e-15)  # 0.1511
    rng = np.random.default_rng(40)
    stamp_ns = _stamps(60.0)
    n = stamp_ns.size
    white = rng.normal(0.0, 1.0, n)
    track = _track(stamp_ns, np.column_stack([white, white]), white)
    r = white - smooth_track(track, 0.15, Smoothing.SAVGOL).yaw_rad
    interior = r[m:-m]
    # 5986 correlated residuals: a 4 % band is > 3 standard errors wide.
    assert np.mean(interior**2) == pytest.approx(1 - h0, rel=0.04)
    assert np.mean(interior**2) != pytest.approx(1.0, rel=0.04)  # σ² itself would be wrong
    frames = _frames_30fps(stamp_ns)
    t = (stamp_ns - stamp_ns[0]) * 1e-9
    for xy, yaw in [
        (np.zeros((n, 2)), np.zeros(n)),  # at rest
        (1.5 * np.column_stack([np.sin(0.2 * t), 1 - np.cos(0.2 * t)]), 0.2 * t),  # 0.3 m/s
    ]:
        est = ground_truth_noise(_noisy(rng, stamp_ns, xy, yaw), frames, 0.15,
                                 Smoothing.SAVGOL, 0.05)
        assert est.position_sigma_m == pytest.approx(SIM_SIGMA_M, rel=0.03)
        assert est.yaw_sigma_rad == pytest.approx(SIM_SIGMA_RAD, rel=0.04)
        assert est.n_samples == (frames[-1] - stamp_ns[0]) // 10_000_000 - 4  # 0.05 s in


def _dense_step_variances(
    raw: PlanarTrack, frames: NDArray[np.int64], window_s: float, mode: Smoothing
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Brute force: the whole linear operator, one unit impulse per mocap sample."""
    n = len(raw)
    residual_rows = np.zeros(n)
    step_rows = np.zeros(frames.size - 1)
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        probe = _track(raw.stamp_ns, np.column_stack([e, e]), e)
        fitted = smooth_track(probe, window_s, Smoothing.SAVGOL).yaw_rad
        residual_rows += (e - fitted) ** 2
        at, _ = interpolate_track(smooth_track(probe, window_s, mode), frames, 0.05)
        step_rows += np.diff(at.yaw_rad) ** 2
    return residual_rows, step_rows


@pytest.mark.parametrize("mode", [Smoothing.SAVGOL, Smoothing.NONE])
def test_noise_path_is_exact_for_the_pipeline_on_jitter_dropouts_and_gaps(
    mode: Smoothing, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The comb probes give the exact row norms of the smoothing-and-interpolation operator,
    compared with the operator built column by column, on a jittered track with a short
    dropout (smoothed across), a gap (split), a short segment (passed through) and frames
    with an excluded stretch between them."""
    import vo_eval.eval.groundtruth as gtmod

    rng = np.random.default_rng(41)
    stamp_ns = _stamps(3.0) + rng.integers(-300_000, 300_000, 301)
    stamp_ns = np.delete(stamp_ns, [50, 51, *range(120, 140), *range(180, 240), *range(243, 250)])
    frames = _frames_30fps(stamp_ns)
    keep = np.array([np.min(np.abs(stamp_ns - f)) <= 50_000_000 for f in frames])
    index = np.arange(frames.size)
    # Drop some frames, and 0.5 s of them where the mocap goes on: the step across reads
    # two disjoint sets of samples (> 2 × 17 positions apart).
    frames = frames[keep & (index % 7 != 3) & ((index < 5) | (index > 25))]
    assert np.max(np.diff(np.searchsorted(stamp_ns, frames))) > 2 * (15 + 2) + 2
    raw = _track(stamp_ns, np.zeros((stamp_ns.size, 2)), np.zeros(stamp_ns.size))
    residual_rows, step_rows = _dense_step_variances(raw, frames, 0.15, mode)

    seen: dict[str, NDArray[np.float64]] = {}
    real = gtmod._robust_sigma

    def spy(r2: NDArray[np.float64], expected: NDArray[np.float64]) -> float:
        seen.setdefault("expected", expected)
        return real(r2, expected)

    monkeypatch.setattr(gtmod, "_robust_sigma", spy)
    rng_noise = np.random.default_rng(42)
    noisy = _track(stamp_ns, rng_noise.normal(0, 1, (stamp_ns.size, 2)),
                   rng_noise.normal(0, 1, stamp_ns.size))
    est = ground_truth_noise(noisy, frames, 0.15, mode, 0.05)
    used = (stamp_ns >= frames[0]) & (stamp_ns <= frames[-1]) & (residual_rows > 0)
    np.testing.assert_allclose(seen["expected"][: used.sum()], residual_rows[used], rtol=1e-9)
    expected_path = np.sqrt(np.pi / 2) * est.position_sigma_m * np.sum(np.sqrt(step_rows))
    assert est.distance_m == pytest.approx(expected_path, rel=1e-9)
    expected_heading = np.sqrt(2 / np.pi) * est.yaw_sigma_rad * np.sum(np.sqrt(step_rows))
    assert est.heading_rad == pytest.approx(expected_heading, rel=1e-9)


def test_noise_path_predicts_the_measured_path_of_a_robot_at_rest() -> None:
    """Monte Carlo through the evaluation's own smoothing and interpolation: the measured
    Σ|Δp| and Σ|Δψ| of noise alone against the prediction (at 1 mm over 10 s: ≈ 0.13 m,
    the issue's spin-in-place figure)."""
    rng = np.random.default_rng(43)
    stamp_ns = _stamps(10.0)
    frames = _frames_30fps(stamp_ns)
    zeros = np.zeros(stamp_ns.size)
    est = ground_truth_noise(_noisy(rng, stamp_ns, np.zeros((zeros.size, 2)), zeros), frames,
                             0.15, Smoothing.SAVGOL, 0.05)
    paths, turns = [], []
    for _ in range(100):
        at, _ = interpolate_track(
            smooth_track(_noisy(rng, stamp_ns, np.zeros((zeros.size, 2)), zeros), 0.15,
                         Smoothing.SAVGOL), frames, 0.05)
        paths.append(np.linalg.norm(np.diff(at.xy_m, axis=0), axis=1).sum())
        turns.append(np.abs(np.diff(at.yaw_rad)).sum())
    at_true_sigma = est.distance_m * SIM_SIGMA_M / est.position_sigma_m
    assert np.mean(paths) == pytest.approx(at_true_sigma, rel=0.015)  # 3.5 standard errors
    assert np.mean(turns) == pytest.approx(est.heading_rad * SIM_SIGMA_RAD / est.yaw_sigma_rad,
                                           rel=0.02)
    assert est.distance_m * 1e-3 / SIM_SIGMA_M == pytest.approx(0.13, abs=0.01)


def test_noise_cannot_be_estimated_without_a_window() -> None:
    stamp_ns = _stamps(1.0)
    raw = _track(stamp_ns, np.zeros((stamp_ns.size, 2)), np.zeros(stamp_ns.size))
    est = ground_truth_noise(raw, stamp_ns[::3], 0.0, Smoothing.SAVGOL, 0.05)
    assert np.isnan(est.distance_m) and np.isnan(est.position_sigma_m) and est.n_samples == 0
    exact = ground_truth_noise(raw, stamp_ns[::3], 0.15, Smoothing.SAVGOL, 0.05)
    assert exact.position_sigma_m == 0.0 and exact.distance_m == 0.0


def test_smoothing_and_noise_hold_no_copies_of_the_whole_track() -> None:
    """A long jittered track (the resampled grid then differs from the samples) is
    smoothed a column at a time: beside the (n, 4) result, a few (n,) columns, never a
    resampled or filtered (n, 4) copy, nor the previous probe's fit or frames, nor a
    residual of the whole track. Peaks in (n,) float64 columns, tracemalloc (16.8 for the
    noise); the code before held 19.6 and 28.0."""
    import tracemalloc

    n = 60_000
    rng = np.random.default_rng(1)
    stamp = np.int64(10**18) + np.cumsum(rng.integers(9_000_000, 11_000_000, n))
    track = PlanarTrack(stamp, rng.normal(size=(n, 2)), rng.normal(size=n), rng.normal(size=n))
    frames = stamp[3:-3:3].copy()

    def peak_columns(work: Callable[[], object]) -> float:
        tracemalloc.start()
        try:
            work()
            return tracemalloc.get_traced_memory()[1] / (8 * n)
        finally:
            tracemalloc.stop()

    assert peak_columns(lambda: smooth_track(track, 0.15, Smoothing.SAVGOL)) < 16.5
    noise = peak_columns(lambda: ground_truth_noise(track, frames, 0.15, Smoothing.SAVGOL, 0.05))
    assert noise < 17.5
