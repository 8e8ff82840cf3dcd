"""The per-frame loop on synthetic features: known planar motion in, the same motion out."""

from __future__ import annotations

import dataclasses
import tracemalloc
import warnings

import numpy as np
import pytest

from vo_eval.config import (
    CameraConfig,
    Config,
    Correspondence,
    MatchingConfig,
    PriorConfig,
    PriorKind,
    SensorConfig,
    Weighting,
)
from vo_eval.vo.features import Features
from vo_eval.vo.kinematics import predict_features
from vo_eval.vo.odometry import (
    Column,
    ConstantVelocityPrior,
    FrameRecord,
    OdometryResult,
    StepPrior,
    ZeroPrior,
    make_prior,
    odometry_step,
    run_odometry,
)
from vo_eval.vo.sensor import location_errors_m

# Synthetic 3-D features have no images to track: the paper's 3-D matching.
CFG = Config(matching=MatchingConfig(correspondence=Correspondence.REDETECT))


def _features(xyz: np.ndarray) -> Features:
    err = location_errors_m(xyz, CameraConfig(), SensorConfig())
    return Features(uv_px=np.zeros((len(xyz), 2)), xyz_m=xyz, err_m=err, n_detected=len(xyz))


def _scene(rng: np.random.Generator, n: int = 150) -> np.ndarray:
    return np.column_stack(
        [rng.uniform(-2, 2, n), rng.uniform(-1, 0.5, n), rng.uniform(1.0, 4.5, n)]
    )


def _move(xyz: np.ndarray, length: float, theta: float) -> np.ndarray:
    """The scene seen after the robot moves by (L, θ12) on a circular arc (E18)."""
    xz = predict_features(xyz[:, [0, 2]], length, theta)
    return np.column_stack([xz[:, 0], xyz[:, 1], xz[:, 1]])


@pytest.mark.parametrize(
    ("length", "theta"), [(0.012, 0.02), (0.0, 0.03), (0.01, -0.015), (0.015, 0.0)]
)
def test_exact_features_recover_the_motion_for_every_method(length: float, theta: float) -> None:
    rng = np.random.default_rng(7)
    pts = _scene(rng)
    rec = FrameRecord(stamp_ns=1, n_features=len(pts))
    # The prior is off by less than the box (δ_max = 8 mm, α_max = 0.03 rad).
    odometry_step(
        _features(pts),
        _features(_move(pts, length, theta)),
        (length + 0.004, theta - 0.01),
        CFG,
        rec,
    )
    assert rec.n_matches == len(pts) and not rec.fallback
    for m in CFG.methods:
        assert rec.L_m[m] == pytest.approx(length, abs=1e-9)
        assert rec.theta12_rad[m] == pytest.approx(theta, abs=1e-9)
        assert rec.dL_m[m] > 0 and rec.dtheta12_rad[m] > 0


def test_a_collapsed_frame_is_matched_again_with_the_box_slid_along_the_heading() -> None:
    """The prior's heading 0.11 rad short of the motion (the box is ±0.03): a few chance
    matches. Searched (``search_below``), the try at +4 α_max = +0.12 holds the motion
    and is kept: exact motion, its heading as the prior used. Beyond ±6 α_max + α_max the
    search finds nothing better and the prior's own try stays."""
    rng = np.random.default_rng(7)
    pts = _scene(rng)
    prev, cur = _features(pts), _features(_move(pts, 0.01, 0.15))
    plain = FrameRecord(stamp_ns=1, n_features=len(pts))
    odometry_step(prev, cur, (0.01, 0.04), CFG, plain)
    assert plain.n_matches < 20 and plain.prior_theta_rad == 0.04
    rec = FrameRecord(stamp_ns=1, n_features=len(pts))
    odometry_step(prev, cur, (0.01, 0.04), CFG, rec, search_below=40)
    assert rec.n_matches == len(pts) and not rec.fallback
    assert rec.prior_theta_rad == pytest.approx(0.04 + 4 * 0.03)
    assert rec.theta12_rad[Weighting.ERROR_WEIGHTED] == pytest.approx(0.15, abs=1e-9)
    beyond = FrameRecord(stamp_ns=1, n_features=len(pts))
    far = _features(_move(pts, 0.01, 0.04 + 0.25))  # past +6 α_max + α_max = 0.21
    odometry_step(prev, far, (0.01, 0.04), CFG, beyond, search_below=40)
    assert beyond.n_matches < 20 and beyond.prior_theta_rad == 0.04
    # a try must reach twice the bar (half the usual count): 150 matches do not pass 2 × 80
    odometry_step(prev, cur, (0.01, 0.04), CFG, short := FrameRecord(1, len(pts)),
                  search_below=80)  # fmt: skip
    assert short.n_matches == plain.n_matches and short.prior_theta_rad == 0.04


def test_the_box_is_recentred_on_the_matches_median_when_it_lies_outside() -> None:
    """A dense scene (1500 features) and a prior 40 mm short of the motion, five times
    the box (δ_max = 8 mm): some true matches fall outside their regions and chance ones
    come in, the median 1-pt solution lies outside the box, and the frame is matched
    again around it: every feature matched, the exact motion, the prior used the
    median. Without the recentring (``prior_recentre_steps = 0``, the default) the
    motion reads short. A lost lock's few chance matches are not followed. A prior 5 mm
    short keeps its median inside the box: not matched again."""
    rng = np.random.default_rng(7)
    pts = _scene(rng, 1500)
    prev, cur = _features(pts), _features(_move(pts, 0.05, 0.01))
    rec = FrameRecord(stamp_ns=1, n_features=len(pts))
    moving = dataclasses.replace(CFG, matching=dataclasses.replace(CFG.matching,
                                                                   prior_recentre_steps=3))
    odometry_step(prev, cur, (0.01, 0.01), moving, rec)
    assert rec.n_matches == len(pts)
    assert rec.prior_L_m == pytest.approx(0.05, abs=1e-9)
    assert rec.L_m[Weighting.ERROR_WEIGHTED] == pytest.approx(0.05, abs=1e-9)
    odometry_step(prev, cur, (0.01, 0.01), CFG, off := FrameRecord(1, len(pts)))  # the default
    assert off.n_matches < len(pts) and off.prior_L_m == 0.01
    assert off.L_m[Weighting.ERROR_WEIGHTED] < 0.05 - 1e-4
    rng = np.random.default_rng(8)
    pts = _scene(rng, 1500)
    near = FrameRecord(stamp_ns=1, n_features=len(pts))
    odometry_step(_features(pts), _features(_move(pts, 0.05, 0.01)), (0.045, 0.01), moving,
                  near)  # fmt: skip
    assert near.prior_L_m == 0.045 and near.n_matches == len(pts)
    # A lost lock (6 chance matches, under prior.min_matches) is not recentred: their
    # median would move the box 34 mm back and 26 mrad right, onto 6 other chance ones.
    rng = np.random.default_rng(1)
    pts = _scene(rng)
    lost = FrameRecord(stamp_ns=1, n_features=len(pts))
    odometry_step(_features(pts), _features(_move(pts, 0.01, 0.15)), (0.01, 0.04), moving, lost)
    assert lost.n_matches < CFG.prior.min_matches and lost.prior_L_m == 0.01
    # no match at all, even with prior.min_matches = 0: nothing to take a median of
    anything = dataclasses.replace(moving, prior=dataclasses.replace(moving.prior, min_matches=0))
    far = _features(_scene(rng) + [0.0, 0.0, 20.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        odometry_step(_features(pts), far, (0.01, 0.04), anything, none := FrameRecord(1, 150))
    assert none.fallback and none.prior_L_m == 0.01


def test_left_turn_is_positive_heading() -> None:
    """A robot turning left (CCW from above, camera y down): a feature straight ahead
    moves to the right in the image, i.e. +x in the camera frame."""
    rng = np.random.default_rng(1)
    pts = _scene(rng)
    after = _move(pts, 0.01, 0.05)
    ahead = np.argmin(np.abs(pts[:, 0]))
    assert after[ahead, 0] > pts[ahead, 0]
    rec = FrameRecord(stamp_ns=1, n_features=len(pts))
    odometry_step(_features(pts), _features(after), (0.0, 0.04), CFG, rec)
    assert rec.theta12_rad[Weighting.UNWEIGHTED] == pytest.approx(0.05, abs=1e-9)


def test_no_match_falls_back_to_the_prior_and_is_counted() -> None:
    rng = np.random.default_rng(2)
    prev = _features(_scene(rng))
    far = _features(_scene(rng) + [0.0, 0.0, 20.0])
    stamps = [0, 33_000_000, 66_000_000]
    res = run_odometry(zip(stamps, [prev, far, far], strict=True), CFG, ZeroPrior())
    assert res.column("fallback").tolist() == [False, True, False]  # identical frames match
    assert res.column("n_matches")[1] == 0
    assert res.column("L_m_error_weighted")[1] == 0.0
    # A fallback frame's bound is the prior box.
    assert res.column("dL_m_unweighted")[1] == CFG.matching.delta_max_m


def test_constant_velocity_prior_tracks_a_steady_arc() -> None:
    rng = np.random.default_rng(3)
    pts = _scene(rng, 200)
    frames = []
    for k in range(30):
        frames.append((k * 33_333_333, _features(pts)))
        pts = _move(pts, 0.01, 0.02)
    res = run_odometry(frames, CFG, ConstantVelocityPrior())
    length, theta = res.steps(Weighting.ERROR_WEIGHTED)
    # The first step starts from a zero prior: 1 cm and 0.02 rad are inside the box.
    np.testing.assert_allclose(length, 0.01, atol=1e-9)
    np.testing.assert_allclose(theta, 0.02, atol=1e-9)
    assert not res.column("fallback").any()


def test_ground_truth_prior_is_perturbed_inside_the_box_and_seeded() -> None:
    cfg = Config(prior=PriorConfig(kind=PriorKind.GROUND_TRUTH, seed=5))  # no frames used

    def step(t0: int, t1: int) -> tuple[float, float]:
        return 0.01, 0.02

    draws = []
    for _ in range(2):
        prior = make_prior(cfg, step)
        draws.append([prior.predict(0, 1) for _ in range(500)])
    assert draws[0] == draws[1]
    arr = np.array(draws[0])
    assert np.all(np.abs(arr[:, 0] - 0.01) <= cfg.matching.delta_max_m)
    assert np.all(np.abs(arr[:, 1] - 0.02) <= cfg.matching.alpha_max_rad)
    assert np.std(arr[:, 0]) > 0.5 * cfg.matching.delta_max_m / np.sqrt(3)  # really perturbed
    assert prior.label == "ground_truth_perturbed(seed=5)"


def _measured(length: float, theta: float, n_matches: int) -> FrameRecord:
    """A frame record as odometry_step leaves it: the median of the per-match solutions."""
    rec = FrameRecord(stamp_ns=0, n_features=n_matches, n_matches=n_matches)
    rec.median_L_m, rec.median_theta_rad = length, theta
    return rec


def test_step_prior_gap_uses_constant_velocity() -> None:
    prior = StepPrior("wheel_odometry", lambda t0, t1: None)
    prior.observe(0, 1_000_000_000, _measured(0.3, 0.1, 50))
    assert prior.predict(1_000_000_000, 1_500_000_000) == pytest.approx((0.15, 0.05))
    assert prior.gaps == 1


def test_noisy_features_bounds_cover_the_frame_motion() -> None:
    """Feature noise drawn uniformly inside the E2/E5/E6 bounds: the frame's combined
    motion error stays inside its mean per-match bound on nearly every frame."""
    rng = np.random.default_rng(11)
    inside_l = inside_t = 0
    trials = 200
    for _ in range(trials):
        pts = _scene(rng, 80)
        after = _move(pts, 0.012, 0.02)
        f0, f1 = _features(pts), _features(after)
        noisy0 = Features(f0.uv_px, pts + rng.uniform(-1, 1, pts.shape) * f0.err_m, f0.err_m, 80)
        noisy1 = Features(f1.uv_px, after + rng.uniform(-1, 1, pts.shape) * f1.err_m, f1.err_m, 80)
        rec = FrameRecord(stamp_ns=1, n_features=80)
        odometry_step(noisy0, noisy1, (0.012, 0.02), CFG, rec)
        m = Weighting.ERROR_WEIGHTED
        inside_l += abs(rec.L_m[m] - 0.012) <= rec.dL_m[m]
        inside_t += abs(rec.theta12_rad[m] - 0.02) <= rec.dtheta12_rad[m]
    # Averaging ~80 matches shrinks the error far below the per-match bound.
    assert inside_l / trials >= 0.97
    assert inside_t / trials >= 0.97


def test_one_bad_frame_is_not_repeated_by_a_fallback_stretch() -> None:
    """The issue's case: one frame read from two matches (+22 % in L, 11.7 mrad of
    spurious turn) before 262 frames without matches. The old prior took its velocity from
    that frame and every fallback frame repeated it: +22 % distance and +176° of heading
    over the stretch. The prior now ignores frames with fewer than min_matches matches,
    so the stretch repeats the steady motion measured before it."""
    rng = np.random.default_rng(5)
    step_l, dt = 0.01, 33_333_333
    pts = _scene(rng, 200)
    frames, stamp = [], 0
    for _ in range(20):  # steady straight motion, well matched
        frames.append((stamp, _features(pts)))
        pts, stamp = _move(pts, step_l, 0.0), stamp + dt
    bad = _move(frames[-1][1].xyz_m[:2], 1.22 * step_l, 0.0117)  # two features only
    frames.append((stamp, _features(bad)))
    empty = _features(np.zeros((0, 3)))  # no usable depth: nothing to match
    for _ in range(262):
        stamp += dt
        frames.append((stamp, empty))
    res = run_odometry(frames, CFG, make_prior(CFG, None))
    n_matches = res.column("n_matches")
    assert n_matches[20] == 2 and np.all(n_matches[21:] == 0)
    assert res.column("fallback")[21:].all()
    length, theta = res.steps(Weighting.ERROR_WEIGHTED)
    assert length[19] == pytest.approx(1.22 * step_l) and theta[19] == pytest.approx(0.0117)
    stretch_l, stretch_th = length[20:], theta[20:]
    assert stretch_l.sum() == pytest.approx(262 * step_l, rel=1e-9)  # not +22 %
    assert abs(stretch_th.sum()) < 1e-9  # not 3 rad
    for m in CFG.methods:  # a fallback frame takes the prior whatever the method
        assert np.array_equal(res.steps(m)[0][20:], stretch_l)


def test_constant_velocity_is_total_motion_over_total_time_of_well_matched_frames() -> None:
    prior = ConstantVelocityPrior(window_frames=3, min_matches=10)
    assert prior.predict(0, 10) == (0.0, 0.0)  # nothing seen yet: no motion
    s = 1_000_000_000
    prior.observe(0, s, _measured(0.30, 0.10, 50))  # 0.3 m/s
    prior.observe(s, 3 * s, _measured(0.20, 0.00, 50))  # 2 s: 0.1 m/s
    prior.observe(3 * s, 4 * s, _measured(9.0, 3.0, 9))  # too few matches: ignored
    prior.observe(4 * s, 5 * s, _measured(float("nan"), 0.0, 50))  # no solution: ignored
    # (0.3 + 0.2) m over 3 s, (0.1 + 0) rad over 3 s, for a 1.5 s step.
    assert prior.predict(0, 3 * s // 2) == pytest.approx((0.25, 0.05))
    prior.observe(5 * s, 6 * s, _measured(0.40, 0.20, 10))
    prior.observe(6 * s, 7 * s, _measured(0.40, 0.20, 10))  # the first one leaves the window
    assert prior.predict(0, s) == pytest.approx(((0.2 + 0.8) / 4, 0.4 / 4))


def test_the_prior_and_every_method_ignore_the_order_of_methods() -> None:
    rng = np.random.default_rng(8)
    pts = _scene(rng, 120)
    frames = []
    for k in range(15):
        noisy = pts + rng.normal(0, 0.002, pts.shape)  # matches disagree a little
        frames.append((k * 33_333_333, _features(noisy)))
        pts = _move(pts, 0.011, 0.015 * np.sin(k))
    results = []
    for order in (CFG.methods, CFG.methods[::-1], CFG.methods[1:] + CFG.methods[:1]):
        cfg = Config(matching=CFG.matching, methods=order)
        results.append(run_odometry(frames, cfg, make_prior(cfg, None)))
    for res in results[1:]:
        for name in ("prior_L_m", "prior_theta_rad", "n_matches"):
            assert np.array_equal(res.column(name), results[0].column(name), equal_nan=True)
        for m in CFG.methods:
            for a, b in zip(res.steps(m), results[0].steps(m), strict=True):
                assert np.array_equal(a, b, equal_nan=True)


def test_column_keeps_every_row_across_blocks() -> None:
    # Three blocks and a bit: the rows come back in order, with the column's dtype.
    from vo_eval.vo.odometry import _BLOCK_ROWS

    col = Column(np.int64)
    assert col.to_array().dtype == np.int64 and len(col.to_array()) == 0
    n = 3 * _BLOCK_ROWS + 5
    for i in range(n):
        col.append(2**40 + i)  # beyond int32
    out = col.to_array()
    assert out.dtype == np.int64 and len(col) == n
    np.testing.assert_array_equal(out, 2**40 + np.arange(n))
    assert col.nbytes == 4 * _BLOCK_ROWS * 8  # whole blocks, no Python object per row


def test_odometry_result_stores_typed_columns_not_objects() -> None:
    # A long trial's record must stay a few dtype-sized values a frame: a Python float
    # per value (lists, dicts) would cost ~32 B each, 23 values × 32 B ≈ 740 B a frame.
    methods = (Weighting.UNWEIGHTED, Weighting.ERROR_WEIGHTED, Weighting.INVERSE_VARIANCE)
    result = OdometryResult("zero", methods)
    n = 20_000
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for k in range(n):
            rec = FrameRecord(stamp_ns=k, n_features=100 + k, n_matches=k % 7,
                              prior_L_m=0.01 * k, fallback=k % 3 == 0)
            for m in methods:
                rec.L_m[m], rec.theta12_rad[m] = 0.001 * k, -0.002 * k
                rec.dL_m[m], rec.dtheta12_rad[m] = 1e-4, 2e-4
                rec.weight_fallback[m] = k % 2 == 0
            result.append(rec)
        per_frame = (tracemalloc.get_traced_memory()[0] - before) / n
    finally:
        tracemalloc.stop()
    # 8 common + 3 × 5 per-method columns: 4 × 8 + 1 + ... = 57 + 3 × 33 = 156 B of values
    assert per_frame < 200, per_frame
    assert result.nbytes < 200 * n
    assert len(result) == n
    np.testing.assert_array_equal(result.stamps_ns, np.arange(n))
    assert result.column("fallback").dtype == np.bool_
    np.testing.assert_array_equal(result.column("fallback"), np.arange(n) % 3 == 0)
    np.testing.assert_array_equal(result.column("n_features"), 100 + np.arange(n))
    np.testing.assert_array_equal(result.of_method("theta12_rad", Weighting.ERROR_WEIGHTED),
                                  -0.002 * np.arange(n))
    np.testing.assert_array_equal(
        result.of_method("weight_fallback", Weighting.INVERSE_VARIANCE), np.arange(n) % 2 == 0
    )
    # A method the record does not fill reads NaN / False, as frame 0's step.
    empty = OdometryResult("zero", (Weighting.UNWEIGHTED,))
    empty.append(FrameRecord(stamp_ns=5, n_features=0))
    assert np.isnan(empty.of_method("L_m", Weighting.UNWEIGHTED)[0])
    assert not empty.of_method("weight_fallback", Weighting.UNWEIGHTED)[0]
