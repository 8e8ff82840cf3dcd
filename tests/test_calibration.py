"""The noise calibration core (vo_eval/calibration.py) on synthetic data with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vo_eval.calibration.fits import (
    coverage_quantile,
    fit_depth_coefficient,
    huber_location,
    quantization_from_steps,
)
from vo_eval.calibration.options import CalibrationOptions
from vo_eval.calibration.raw_depth import grid_pixels, pixel_depth_statistics
from vo_eval.calibration.stationarity import (
    StationarySegmenter,
    image_signature,
    pose_at,
    rotation_angle_rad,
)
from vo_eval.calibration.summary import summarise
from vo_eval.calibration.tracking import FeatureTracker, Observations, track_statistics
from vo_eval.config import CameraConfig, SensorConfig
from vo_eval.errors import ConfigError, EvaluationError
from vo_eval.vo.features import Features, back_project
from vo_eval.vo.sensor import location_errors_m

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


def _dense_mutual_nearest(
    ref: np.ndarray, gate: np.ndarray, xyz: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The tracker's matching as it was before the k-d tree: a dense (T, N) distance
    table, kept here as the reference whose assignments must be reproduced."""
    diff = (ref[:, None, :] - xyz[None, :, :]) / gate[:, None, :]
    dist = np.sqrt(np.sum(diff**2, axis=2))  # (T, N)
    best_f = np.argmin(dist, axis=1)
    best_t = np.argmin(dist, axis=0)
    t_idx = np.arange(ref.shape[0])
    mutual = (best_t[best_f] == t_idx) & (dist[t_idx, best_f] <= 1.0)
    return t_idx[mutual], best_f[mutual]


def _busy_capture(seed: int, n_frames: int = 30, m: int = 250) -> list[tuple[int, Features]]:
    """A stationary scene seen noisily: features drop out and come back, jitter by up to
    ~2 gates in depth (some leave their gate), close pairs compete for one track, an
    exact duplicate makes a tie, a window starts at frame 18, and features come in any
    order."""
    rng = np.random.default_rng(seed)
    uv0 = np.column_stack([rng.uniform(10, 630, m), rng.uniform(10, 470, m)])
    uv0[1::10] = uv0[::10] + rng.normal(0, 1.5, uv0[::10].shape)  # close neighbours
    z0 = rng.uniform(0.8, 4.5, m)
    z0[1::10] = z0[::10] * (1 + rng.normal(0, 2e-3, z0[::10].shape))
    frames = []
    for k in range(n_frames):
        seen = rng.random(m) > 0.15
        seen[0] = True
        uv = uv0 + rng.normal(0, 0.6, uv0.shape)
        z = z0 + rng.normal(0, 0.7, m) * Q * z0**2 * SENSOR.depth_error_factor
        idx = rng.permutation(np.flatnonzero(seen))
        idx = np.r_[idx, 0]  # feature 0 twice, at the same place: a tie
        frames.append((0 if k < 18 else 1, _features(uv[idx], z[idx])))
    return frames


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_tracker_assigns_tracks_exactly_as_the_dense_table_did(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    import vo_eval.calibration.tracking as tracking

    def track(capture: list[tuple[int, Features]]) -> Observations:
        tracker = FeatureTracker(CalibrationOptions())
        for k, (window, feats) in enumerate(capture):
            tracker.push(k, window, feats, np.rint(feats.xyz_m[:, 2] * 5000).astype(np.int64))
        return tracker.observations()

    capture = _busy_capture(seed)
    a = track(capture)
    monkeypatch.setattr(tracking, "mutual_nearest", _dense_mutual_nearest)
    b = track(capture)
    assert a.track.size > 6000
    np.testing.assert_array_equal(a.track, b.track)
    # the capture exercises every branch: tracks continue, new ones start, some end
    n_tracks = np.unique(a.track).size
    assert 250 < n_tracks < a.track.size / 5
    assert np.any(np.bincount(a.track) == 1) and np.bincount(a.track).max() >= 18


def test_tracker_memory_grows_with_the_pairs_not_with_tracks_times_features() -> None:
    """T tracks against N features: the dense table peaked at ~7 T·N doubles (the
    differences, their squares, the distances; measured 214 MB at T = N = 2000 with
    tracemalloc, 4× that at 4000). The k-d tree needs the pairs inside the gates (numpy
    arrays, traced here: 1.0 MB at 4000; the tree's own nodes, O(T + N), are C++ and
    are not traced)."""
    import tracemalloc

    def peak(n: int) -> int:
        rng = np.random.default_rng(n)
        uv = np.column_stack([rng.uniform(0, 640, n), rng.uniform(0, 480, n)])
        z = rng.uniform(1.0, 4.0, n)
        tracker = FeatureTracker(CalibrationOptions())
        tracker.push(0, 0, _features(uv, z), np.zeros(n, dtype=np.int64))
        again = _features(uv + rng.normal(0, 0.3, uv.shape), z)
        tracemalloc.start()
        try:
            tracker.push(1, 0, again, np.zeros(n, dtype=np.int64))
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    small, large = peak(1000), peak(4000)
    assert large < 0.02 * 4 * 4000 * 4000 * 8, f"{large / 2**20:.1f} MB"
    assert large < 8 * small  # 16× the pairs of a T·N table; linear growth is 4×


def test_mutual_nearest_by_hand() -> None:
    """Hand-placed references and points, gates 1 cm in x, y and 5 cm in z."""
    from vo_eval.calibration.tracking import mutual_nearest

    gate = np.tile([0.01, 0.01, 0.05], (4, 1))
    ref = np.array([[0.0, 0, 2], [0.1, 0, 2], [0.2, 0, 2], [0.3, 0, 2]])
    pts = np.array([
        [0.105, 0.0, 2.0],  # ref 1 at d = 0.5
        [0.0, 0.0, 2.04],  # ref 0 at d = 0.8
        [0.1, 0.0, 2.0],  # ref 1 at d = 0: beats point 0
        [0.2, 0.0, 2.06],  # ref 2 at d = 1.2: outside its gate
        [0.3, 0.0, 2.0],  # ref 3, but its gate is zero in y: matches nothing
        [np.nan, 0.0, 2.0],
    ])  # fmt: skip
    gate[3, 1] = 0.0
    t, f = mutual_nearest(ref, gate, pts)
    assert t.tolist() == [0, 1] and f.tolist() == [1, 2]
    t, f = mutual_nearest(ref, gate, pts[[0, 0]])  # a tie: the lower index wins
    assert t.tolist() == [1] and f.tolist() == [0]
    assert mutual_nearest(ref, gate, np.zeros((0, 3)))[0].size == 0
    assert mutual_nearest(ref[:0], gate[:0], pts)[0].size == 0


def test_track_statistics_match_a_per_track_loop() -> None:
    """The grouped (reduceat) statistics against plain per-track numpy on a seeded set of
    observations: tracks of uneven lengths, interleaved frames, two windows."""
    rng = np.random.default_rng(21)
    lengths = rng.integers(2, 30, size=40)
    track = np.repeat(np.arange(40), lengths)
    frame = np.concatenate([rng.permutation(30)[:n] for n in lengths])
    window = (np.arange(40) >= 25).astype(np.int64)[track]
    centre = np.column_stack([rng.normal(0, 0.5, 40), rng.normal(0, 0.3, 40),
                              rng.uniform(1, 4, 40)])
    # lateral jitter of ~0.3 px: mostly the same pixel, now and then its neighbour
    xyz = centre[track] + rng.normal(0, 1, (track.size, 3)) * [0.0015, 0.0015, 0.004]
    uv = np.column_stack([CAM.fx * xyz[:, 0] / xyz[:, 2] + CAM.cx,
                          CAM.fy * xyz[:, 1] / xyz[:, 2] + CAM.cy])
    raw = np.rint(xyz[:, 2] * 5000).astype(np.int64)
    shuffle = rng.permutation(track.size)
    obs = Observations(track[shuffle], frame[shuffle], window[shuffle], uv[shuffle],
                       xyz[shuffle], raw[shuffle])
    stats = track_statistics(obs, {0: 30, 1: 30}, CAM, 0.5)
    keep = [t for t in range(40) if lengths[t] >= 15]
    assert stats.track.tolist() == keep
    fixed_counts: list[float] = []
    for row, t in enumerate(keep):
        p = xyz[track == t]
        assert stats.n_obs[row] == len(p) and stats.window[row] == (t >= 25)
        np.testing.assert_allclose(stats.xyz_m[row], p.mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(stats.max_dev_m[row], np.abs(p - p.mean(axis=0)).max(axis=0),
                                   rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(stats.std_m[row], p.std(axis=0, ddof=1), rtol=1e-9)
        assert stats.n_raw_values[row] == np.unique(raw[track == t]).size
        vu = np.rint(uv[track == t][:, ::-1]).astype(np.int64)
        keys, counts = np.unique(vu, axis=0, return_counts=True)
        at = np.all(vu == keys[np.argmax(counts)], axis=1)  # most frequent; ties: lowest (v, u)
        assert stats.n_fixed[row] == at.sum()
        fixed_counts.append(at.sum() / len(p))
        if at.sum() >= 2:
            zf = p[at, 2]
            assert stats.dev_z_fixed_m[row] == pytest.approx(np.abs(zf - zf.mean()).max())
            assert stats.std_z_fixed_m[row] == pytest.approx(zf.std(ddof=1))
        else:
            assert math.isnan(stats.dev_z_fixed_m[row])
    assert 0.1 < min(fixed_counts) and max(fixed_counts) < 1.0  # the modal pixel matters


def test_pixel_statistics_match_a_per_pixel_loop() -> None:
    rng = np.random.default_rng(22)
    rows, cols = grid_pixels(96, 64, 16)
    raw = (rng.integers(9000, 9010, size=(25, rows.size)) * 3).astype(np.uint16)
    raw[rng.random(raw.shape) < 0.05] = 0  # dropouts
    raw[:5, 0] = 0  # a pixel below 90 % valid readings: dropped
    p = pixel_depth_statistics(raw, rows, cols, 3, 5000.0, SENSOR)
    kept = [i for i in range(rows.size) if np.count_nonzero(raw[:, i]) >= 23]
    assert p.u_px.tolist() == cols[kept].tolist() and p.v_px.tolist() == rows[kept].tolist()
    assert set(p.window.tolist()) == {3} and set(p.n_frames.tolist()) == {25}
    for j, i in enumerate(kept):
        v = raw[:, i][raw[:, i] > 0].astype(float)
        levels = np.unique(v)
        assert p.n_valid[j] == v.size and p.n_distinct[j] == levels.size
        assert (p.raw_min[j], p.raw_max[j]) == (levels[0], levels[-1])
        assert p.gap_raw[j] == np.median(np.diff(levels))
        z = v.mean() / 5000.0
        assert p.z_m[j] == pytest.approx(z)
        assert p.range_steps[j] == pytest.approx((levels[-1] - levels[0]) / 5000.0
                                                 / (SENSOR.quantization_coeff * z**2))
