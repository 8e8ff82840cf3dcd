"""The noise calibration core (vo_eval/calibration.py) on synthetic data with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vo_eval.calibration import (
    CalibrationOptions,
    FeatureTracker,
    StationarySegmenter,
    coverage_quantile,
    fit_depth_coefficient,
    grid_pixels,
    huber_location,
    image_signature,
    pixel_depth_statistics,
    pose_at,
    quantization_from_steps,
    rotation_angle_rad,
    summarise,
    track_statistics,
)
from vo_eval.config import CameraConfig, SensorConfig
from vo_eval.errors import ConfigError, EvaluationError
from vo_eval.features import Features, back_project
from vo_eval.sensor import location_errors_m

CAM = CameraConfig(fx=590.5, fy=582.8, cx=324.2, cy=232.6, distortion=(0.0,) * 5)
SENSOR = SensorConfig(quantization_coeff=1.4e-3, depth_error_factor=2.0, pixel_error_px=1.0,
                      d_u0_px=0.0, d_v0_px=0.0, d_fx_px=0.0, d_fy_px=0.0)
Q = 1.4e-3


def test_huber_location_ignores_outliers_and_batches_like_scalars() -> None:
    rng = np.random.default_rng(1)
    clean = rng.normal(2.0, 0.1, size=(5, 400))
    dirty = clean.copy()
    dirty[:, :20] = 50.0  # 5 % gross outliers
    est = huber_location(dirty)
    assert np.all(np.abs(est - 2.0) < 0.03)
    assert np.mean(dirty, axis=1).min() > 4.0  # the plain mean is ruined
    for i in range(5):
        assert huber_location(dirty[i][None, :])[0] == pytest.approx(est[i])
    # Without outliers it is (nearly) the mean; all-equal samples give the common value.
    assert huber_location(clean)[0] == pytest.approx(clean[0].mean(), abs=3e-3)
    assert huber_location(np.array([[0.0, 0.0, 0.0, 1.0, 3.0]]))[0] == 0.0


def test_depth_coefficient_fit_recovers_slope_with_seeded_bootstrap() -> None:
    rng = np.random.default_rng(7)
    z = rng.uniform(0.8, 4.5, 300)
    c = 2.45e-3
    dev = c * z**2 * rng.uniform(0.85, 1.15, z.size)
    dev[:10] *= 5.0  # features on object edges
    fit = fit_depth_coefficient(z, dev, n_boot=300, seed=3)
    assert fit.value == pytest.approx(c, rel=0.02)
    assert fit.low < fit.value < fit.high
    assert 0 < fit.std < 0.02 * c
    assert fit_depth_coefficient(z, dev, n_boot=300, seed=3) == fit  # seeded: reproducible
    bound = coverage_quantile(dev / z**2, 0.9, 200, 0)
    assert bound.value == pytest.approx(np.quantile(dev / z**2, 0.9))


def test_pose_at_averages_the_window_and_needs_samples() -> None:
    t = np.arange(0, 1_000_000_000, 10_000_000, dtype=np.int64)  # 100 Hz for 1 s
    rng = np.random.default_rng(0)
    pos = np.array([1.0, 2.0, 0.0]) + rng.normal(0, 0.003, (t.size, 3))
    quat = np.tile([0.0, 0.0, math.sin(0.1), math.cos(0.1)], (t.size, 1))
    quat[::2] *= -1.0  # the same rotations with flipped signs
    got = pose_at(t, pos, quat, 500_000_000, 0.5)
    assert got is not None
    p, q = got
    assert np.linalg.norm(p - [1.0, 2.0, 0.0]) < 0.002  # 51 samples: σ/√51 ≈ 0.4 mm per axis
    assert rotation_angle_rad(q, np.array([0.0, 0.0, math.sin(0.1), math.cos(0.1)])) < 1e-6
    assert pose_at(t, pos, quat, 5_000_000_000, 0.5) is None


def test_segmenter_splits_at_a_move_and_reports_it() -> None:
    opts = CalibrationOptions(max_translation_m=0.01, max_rotation_rad=0.01)
    seg = StationarySegmenter(opts)
    q0 = np.array([0.0, 0.0, 0.0, 1.0])
    changes = []
    for i in range(30):
        p = np.array([0.0, 0.0, 0.0]) if i < 18 else np.array([0.05, 0.0, 0.0])
        changes.append(seg.push_pose(i, p + 1e-4 * (i % 3), q0))
    assert [i for i, c in enumerate(changes) if c is not None] == [18]
    c = changes[18]
    assert c is not None and c.translation_m == pytest.approx(0.05, abs=1e-3)
    assert "5.0 cm" in c.describe()
    w = seg.windows()
    assert [(x.start, x.stop, len(x)) for x in w] == [(0, 18, 18), (18, 30, 12)]
    # A rotation alone also moves it.
    seg = StationarySegmenter(opts)
    seg.push_pose(0, np.zeros(3), q0)
    turned = np.array([0.0, 0.0, math.sin(0.01), math.cos(0.01)])  # 0.02 rad
    assert seg.push_pose(1, np.zeros(3), turned) is not None


def test_image_signature_tells_a_shift_from_noise() -> None:
    rng = np.random.default_rng(2)
    blocks = (rng.random((15, 20)) * 255).astype(np.uint8)
    base = np.kron(blocks, np.ones((32, 32), dtype=np.uint8))  # a 640×480 patchwork
    img = np.repeat(base[:, :, None], 3, axis=2)
    noisy = np.clip(img + rng.normal(0, 1.5, img.shape), 0, 255).astype(np.uint8)
    shifted = np.roll(img, 12, axis=1)
    opts = CalibrationOptions(max_image_change=2.0)
    seg = StationarySegmenter(opts)
    assert seg.push_image(0, image_signature(img)) is None
    assert seg.push_image(1, image_signature(noisy)) is None
    change = seg.push_image(2, image_signature(shifted))
    assert change is not None and change.image_change > 2.0


def _features(uv: np.ndarray, z: np.ndarray) -> Features:
    xyz = back_project(uv, z, CAM)
    return Features(uv_px=uv, xyz_m=xyz, err_m=location_errors_m(xyz, CAM, SENSOR),
                    n_detected=uv.shape[0])


def test_tracker_statistics_separate_depth_noise_from_pixel_jumps() -> None:
    rng = np.random.default_rng(5)
    n_frames = 40
    uv0 = np.array([[100.0, 80.0], [320.0, 240.0], [500.0, 400.0], [200.0, 300.0]])
    z0 = np.array([1.5, 2.5, 3.5, 2.0])
    tracker = FeatureTracker(CalibrationOptions())
    steps = rng.integers(-1, 2, size=(n_frames, 4))  # depth in whole Qz steps
    for k in range(n_frames):
        uv = uv0.copy()
        z = z0 + steps[k] * Q * z0**2
        if k % 4 == 0:
            uv[3, 0] += 1.0  # feature 3's detector jumps one pixel in u, every 4th frame
            z[3] += 0.01  # ... onto a pixel 1 cm deeper (a slanted surface)
        order = rng.permutation(4)  # the detector lists features in any order
        raw = np.rint(z[order] * 5000).astype(np.int64)
        tracker.push(k, 0, _features(uv[order], z[order]), raw)
    stats = track_statistics(tracker.observations(), {0: n_frames}, CAM, 0.8)
    assert len(stats) == 4
    by_u = np.argsort(stats.uv_px[:, 0])
    s = {i: by_u[j] for j, i in enumerate(np.argsort(uv0[:, 0]))}  # input index → row
    assert np.all(stats.n_obs == n_frames)
    for i in range(3):
        row = s[i]
        zi = z0[i] + steps[:, i] * Q * z0[i] ** 2
        assert stats.max_dev_m[row, 2] == pytest.approx(np.max(np.abs(zi - zi.mean())))
        assert stats.pixel_dev_px[row] == pytest.approx([0.0, 0.0], abs=1e-6)
        assert stats.n_fixed[row] == n_frames
        assert stats.dev_z_fixed_m[row] == pytest.approx(stats.max_dev_m[row, 2])
        assert stats.n_raw_values[row] == len(np.unique(np.rint(zi * 5000)))
    r3 = s[3]
    # The one-pixel jump shows as du ≈ 0.75 px from the mean (jumps 1/4 of the time),
    # nothing in v; the depth at the modal pixel leaves the 1 cm jump out.
    assert stats.pixel_dev_px[r3, 0] == pytest.approx(0.75, abs=0.02)
    assert stats.pixel_dev_px[r3, 1] == pytest.approx(0.0, abs=1e-6)
    assert stats.n_fixed[r3] == n_frames - n_frames // 4
    assert stats.dev_z_fixed_m[r3] < 2 * Q * z0[3] ** 2
    assert stats.max_dev_m[r3, 2] > 0.006


def test_tracker_starts_afresh_in_a_new_window_and_drops_short_tracks() -> None:
    tracker = FeatureTracker(CalibrationOptions())
    uv = np.array([[100.0, 100.0], [300.0, 200.0]])
    for k in range(20):
        tracker.push(k, 0 if k < 10 else 1, _features(uv, np.array([2.0, 3.0])),
                     np.array([10000, 15000]))
    extra = np.array([[100.0, 100.0], [300.0, 200.0], [450.0, 50.0]])
    tracker.push(20, 1, _features(extra, np.array([2.0, 3.0, 2.2])), np.array([1, 2, 3]))
    obs = tracker.observations()
    assert len(np.unique(obs.track)) == 5  # 2 per window + a late one
    stats = track_statistics(obs, {0: 10, 1: 11}, CAM, 0.8)
    assert sorted(stats.window.tolist()) == [0, 0, 1, 1]
    stats = track_statistics(obs, {1: 11}, CAM, 0.8)  # window 0 not usable
    assert stats.window.tolist() == [1, 1]


def test_pixel_statistics_count_levels_and_measure_the_step() -> None:
    rng = np.random.default_rng(4)
    rows, cols = grid_pixels(64, 48, 16)
    assert rows.tolist()[:4] == [8, 8, 8, 8] and cols.tolist()[:4] == [8, 24, 40, 56]
    z = rng.uniform(1.0, 4.0, rows.size)
    n0 = np.floor(1.0 / (Q * z))  # disparity level of each pixel
    levels = n0[None, :] + rng.integers(-1, 3, size=(50, rows.size))  # four levels
    raw = np.rint(5000.0 / (Q * levels)).astype(np.uint16)
    raw[:3, 0] = 0  # a few dropouts
    p = pixel_depth_statistics(raw, rows, cols, 0, 5000.0, SENSOR)
    assert len(p) == rows.size
    assert p.n_distinct.max() == 4 and np.all(p.n_distinct >= 3)
    assert p.n_valid[0] == 47
    q = quantization_from_steps(p, 5000.0)
    assert q.value == pytest.approx(Q, rel=0.02)
    assert np.all((p.range_steps > 2.5) & (p.range_steps < 3.6))


def test_summarise_writes_a_calibrated_model_and_refuses_too_few_tracks() -> None:
    rng = np.random.default_rng(9)
    n_frames = 30
    m = 40
    uv = np.column_stack([rng.uniform(20, 620, m), rng.uniform(20, 460, m)])
    z0 = rng.uniform(1.0, 4.0, m)
    tracker = FeatureTracker(CalibrationOptions())
    for k in range(n_frames):
        z = z0 + rng.integers(-1, 2, m) * Q * z0**2  # at most one step: the bound is 1 Qz
        tracker.push(k, 0, _features(np.rint(uv), z), np.rint(z * 5000).astype(np.int64))
    stats = track_statistics(tracker.observations(), {0: n_frames}, CAM, 0.8)
    rows, cols = grid_pixels(64, 48, 16)
    pix = pixel_depth_statistics(np.full((5, rows.size), 10000, dtype=np.uint16), rows, cols, 0,
                                 5000.0, SENSOR)
    opts = CalibrationOptions(bootstrap=50)
    res = summarise(stats, pix, (), CAM, SENSOR, opts, source="calibrate-noise: test")
    assert res.calibrated.source == "calibrate-noise: test"
    assert res.calibrated.quantization_coeff == SENSOR.quantization_coeff  # no steps measured
    assert any("E1" in n for n in res.notes)
    # Readings one step either side: the deviation from the sample mean is 1–1.4 steps.
    ratio = stats.dev_z_fixed_m / stats.xyz_m[:, 2] ** 2
    assert res.calibrated_depth_coeff == pytest.approx(np.quantile(ratio, 0.95))
    assert Q < res.calibrated_depth_coeff < 1.5 * Q
    assert res.calibrated_depth_coeff < res.configured_depth_coeff
    assert res.calibrated.pixel_error_px == 0.5  # no jitter: the detector grid floor
    assert res.within_configured.z == 1.0 and res.within_configured.all == 1.0
    assert res.within_calibrated.z_fixed >= 0.95
    with pytest.raises(EvaluationError, match="only 5 features"):
        summarise(track_statistics(tracker.observations(), {0: n_frames}, CAM, 0.8)
                  .__class__(**{k: v[:5] for k, v in vars(stats).items()}),
                  pix, (), CAM, SENSOR, opts, source="x")


def test_options_are_validated() -> None:
    with pytest.raises(ConfigError, match="coverage"):
        CalibrationOptions(coverage=1.5)
    with pytest.raises(ConfigError, match="max_translation_m"):
        CalibrationOptions(max_translation_m=-1.0)
