"""Prior box (E19–E21), matching region (E22) and one-to-one 3-D matching."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from vo_eval.config import CameraConfig, MatchingConfig, SensorConfig
from vo_eval.vo.kinematics import predict_features
from vo_eval.vo.matching import (
    match_features,
    matching_region,
    max_prior_displacement,
    prior_displacement_e20_e21,
    prior_displacement_exact,
    prior_error,
)
from vo_eval.vo.sensor import location_errors_m

FloatArray = NDArray[np.float64]


def _points(rng: np.random.Generator, n: int) -> FloatArray:
    z = rng.uniform(0.6, 4.5, n)
    return np.stack([rng.uniform(-0.5, 0.5, n) * z, z], axis=1)


def _e20_e21_literal(p_hat: FloatArray, L: float, t: float, d: float, a: float) -> FloatArray:
    """E20/E21 with the argument read as ``α − θ̂/2`` instead of ``(α − θ̂)/2``."""
    bx = L * np.sin(t / 2) + p_hat[:, 0] + (L + d) * np.sin(a - t / 2)
    bz = L * np.cos(t / 2) + p_hat[:, 1] - (L + d) * np.cos(a - t / 2)
    return np.stack([np.cos(a) * bx + np.sin(a) * bz - p_hat[:, 0],
                     -np.sin(a) * bx + np.cos(a) * bz - p_hat[:, 1]], axis=1)


def test_e19_prior_error() -> None:
    delta, alpha = prior_error(0.012, 0.02, 0.010, 0.05)
    assert float(delta) == pytest.approx(0.002)
    assert float(alpha) == pytest.approx(-0.03)


def test_exact_displacement_is_the_difference_of_predictions() -> None:
    p = np.array([[0.0, 2.0]])
    # Pure heading error α on a straight prior: the point rotates by α about the camera.
    e = prior_displacement_exact(p, 0.0, 0.0, 0.0, 0.03)
    assert e[0] == pytest.approx([2.0 * np.sin(0.03), 2.0 * np.cos(0.03) - 2.0], abs=1e-15)
    # Pure distance error δ straight ahead: the point comes δ closer.
    e = prior_displacement_exact(p, 0.01, 0.0, 0.008, 0.0)
    assert e[0] == pytest.approx([0.0, -0.008], abs=1e-15)


def test_e20_e21_read_with_the_fraction_are_exact() -> None:
    rng = np.random.default_rng(20)
    p = _points(rng, 200)
    for _ in range(20):
        L, t = rng.uniform(0.0, 0.05), rng.uniform(-0.3, 0.3)
        d, a = rng.uniform(-0.008, 0.008), rng.uniform(-0.03, 0.03)
        p_hat = predict_features(p, L, t)
        assert prior_displacement_e20_e21(p_hat, L, t, d, a) == pytest.approx(
            prior_displacement_exact(p, L, t, d, a), abs=1e-14
        )


def test_e20_e21_literal_reading_agrees_to_first_order_only() -> None:
    rng = np.random.default_rng(21)
    p = _points(rng, 200)
    L, t, d, a = 0.012, 0.2, 0.008, 0.03

    def err(scale_L: float, scale_box: float) -> float:
        Ls, ds, as_ = L * scale_L, d * scale_box, a * scale_box
        p_hat = predict_features(p, Ls, t)
        diff = _e20_e21_literal(p_hat, Ls, t, ds, as_) - prior_displacement_exact(p, Ls, t, ds, as_)
        return float(np.abs(diff).max())

    # The difference is (L̂+δ)·R(α)·[sin(α−θ̂/2) − sin((α−θ̂)/2), …], of size (L̂+δ)|α|/2
    # for every point: second order when L̂ is as small as δ and α ...
    assert err(1.0, 1.0) == pytest.approx((L + d) * a / 2, rel=0.02)
    assert err(0.5, 0.5) / err(1.0, 1.0) == pytest.approx(0.25, abs=0.01)
    # ... but first order in (δ, α) at a fixed L̂,
    assert err(1.0, 0.5) == pytest.approx((L + d / 2) * (a / 2) / 2, rel=0.02)
    # though small next to the displacement itself (here below 1 %);
    disp = np.abs(prior_displacement_exact(p, L, t, d, a)).max()
    assert err(1.0, 1.0) < 0.01 * disp
    # with L̂ = 0 it is δ|α|/2: second order.
    assert err(0.0, 1.0) == pytest.approx(d * a / 2, rel=0.02)


def test_box_corners_give_the_maximum_displacement() -> None:
    rng = np.random.default_rng(22)
    p = _points(rng, 300)
    p[:10, 0] = rng.uniform(-0.02, 0.02, 10)  # near x = 0, where ez(α) has an interior vertex
    dmax, amax = 0.008, 0.03
    for L, t in [(0.012, 0.02), (0.0, 0.0), (0.05, -0.25)]:
        got = max_prior_displacement(p, L, t, dmax, amax)
        grid = np.stack([
            np.abs(prior_displacement_exact(p, L, t, d, a))
            for d in np.linspace(-dmax, dmax, 21) for a in np.linspace(-amax, amax, 61)
        ]).max(axis=0)
        assert (got <= grid + 1e-15).all()  # the corners are grid points
        assert (grid - got).max() < 2e-5  # interior gains are only cubic in α_max (~10 µm)
        # First order: ex_max ≈ α_max |ẑ| + δ_max |sin θ̂/2|, ez_max ≈ α_max |x̂| + δ_max.
        p_hat = predict_features(p, L, t)
        approx_z = amax * np.abs(p_hat[:, 0]) + dmax * np.cos(t / 2)
        assert got[:, 1] == pytest.approx(approx_z, abs=amax**2 * 5.0)


def test_e22_region() -> None:
    err = np.array([[0.01, 0.02, 0.03]])
    disp = np.array([[0.05, 0.004]])
    assert matching_region(err, disp, 1.4)[0] == pytest.approx([0.084, 0.028, 0.0476])


def _separated_scene(rng: np.random.Generator, n: int, min_sep: float) -> FloatArray:
    pts: list[FloatArray] = []
    while len(pts) < n:
        z = rng.uniform(0.8, 4.5)
        cand = np.array([rng.uniform(-0.5, 0.5) * z, rng.uniform(-0.4, 0.4) * z, z])
        if all(np.linalg.norm(cand - q) > min_sep for q in pts):
            pts.append(cand)
    return np.array(pts)


def test_synthetic_scene_all_correct_matches_found() -> None:
    rng = np.random.default_rng(23)
    cfg = MatchingConfig()
    cam, sensor = CameraConfig(), SensorConfig()
    prev = _separated_scene(rng, 80, 0.45)
    L_hat, theta_hat = 0.012, 0.02
    L, theta = L_hat + 0.7 * cfg.delta_max_m, theta_hat - 0.8 * cfg.alpha_max_rad
    cur_xz = predict_features(prev[:, [0, 2]], L, theta)
    cur = np.stack([cur_xz[:, 0], prev[:, 1], cur_xz[:, 1]], axis=1)
    cur += rng.uniform(-0.5, 0.5, cur.shape) * location_errors_m(cur, cam, sensor)
    perm = rng.permutation(len(cur))
    clutter = _separated_scene(rng, 30, 0.0) + np.array([0.0, 0.0, 6.0])  # out of every region
    cur_all = np.concatenate([cur[perm], clutter])
    m = match_features(prev, location_errors_m(prev, cam, sensor), cur_all, L_hat, theta_hat, cfg)
    assert len(m) == len(prev)
    assert m.prev_idx.tolist() == list(range(len(prev)))
    assert (perm[m.cur_idx] == m.prev_idx).all()
    assert len(set(m.cur_idx.tolist())) == len(m)
    offset = cur_all[m.cur_idx] - m.predicted
    assert m.distance == pytest.approx(np.linalg.norm(offset, axis=1))
    assert (np.abs(offset) <= np.stack([m.eps_x, m.eps_y, m.eps_z], axis=1)).all()


def _box_cfg() -> MatchingConfig:
    # No prior error: the region is K_B·[dx, dy, dz], and with L̂ = θ̂ = 0 the prediction is p.
    return MatchingConfig(k_b=1.0, delta_max_m=0.0, alpha_max_rad=0.0)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_feature_just_outside_the_region_is_not_matched(axis: int) -> None:
    prev = np.array([[0.1, 0.2, 2.0]])
    err = np.array([[0.03, 0.02, 0.05]])
    for frac, expected in [(0.99, 1), (1.01, 0)]:
        cur = prev.copy()
        cur[0, axis] += frac * err[0, axis]
        assert len(match_features(prev, err, cur, 0.0, 0.0, _box_cfg())) == expected


def test_one_to_one_ties_and_second_choice() -> None:
    # Dyadic coordinates, so that the ties are exact in floating point.
    err = np.full((3, 3), 0.1)
    prev = np.array([[0.0, 0.0, 2.0], [0.0625, 0.0, 2.0], [0.5, 0.0, 2.0]])
    # cur 0 is 1/32 from both prev 0 and prev 1: the lower prev index wins it.
    # cur 1 is 1/32 from prev 1 on the other side (and 3/32 from prev 0): prev 1 takes it.
    # cur 2 and cur 3 are both 1/16 from prev 2: the lower cur index wins.
    cur = np.array(
        [[0.03125, 0.0, 2.0], [0.09375, 0.0, 2.0], [0.5, 0.0, 2.0625], [0.5, 0.0, 1.9375]]
    )
    m = match_features(prev, err, cur, 0.0, 0.0, _box_cfg())
    pairs = list(zip(m.prev_idx.tolist(), m.cur_idx.tolist(), strict=True))
    assert pairs == [(0, 0), (1, 1), (2, 2)]
    assert m.distance == pytest.approx([0.03125, 0.03125, 0.0625], abs=0.0)
    # prev 1 is nearer to cur 0 (1/64) than prev 0 is (3/64): prev 0 gets its second choice.
    prev = np.array([[0.0, 0.0, 2.0], [0.03125, 0.0, 2.0]])
    cur = np.array([[0.046875, 0.0, 2.0], [-0.0625, 0.0, 2.0]])
    m = match_features(prev, err[:2], cur, 0.0, 0.0, _box_cfg())
    pairs = list(zip(m.prev_idx.tolist(), m.cur_idx.tolist(), strict=True))
    assert pairs == [(0, 1), (1, 0)]


def _greedy_reference(dist: FloatArray) -> set[tuple[int, int]]:
    """Plain greedy over all finite pairs by (distance, prev, cur)."""
    rows, cols = np.nonzero(np.isfinite(dist))
    pairs = sorted(zip(dist[rows, cols].tolist(), rows.tolist(), cols.tolist(), strict=True))
    used_r: set[int] = set()
    used_c: set[int] = set()
    out = set()
    for _, r, c in pairs:
        if r not in used_r and c not in used_c:
            used_r.add(r)
            used_c.add(c)
            out.add((r, c))
    return out


def test_vectorised_greedy_equals_a_plain_greedy_on_crowded_scenes() -> None:
    rng = np.random.default_rng(24)
    for _ in range(20):
        n, m = int(rng.integers(1, 60)), int(rng.integers(1, 60))
        # Coordinates on a coarse dyadic grid make exact distance ties common.
        prev = rng.integers(0, 6, (n, 3)) * 0.0625 + np.array([0.0, 0.0, 2.0])
        cur = rng.integers(0, 6, (m, 3)) * 0.0625 + np.array([0.0, 0.0, 2.0])
        err = np.full((n, 3), 0.13)
        diff = cur[None, :, :] - prev[:, None, :]
        inside = (np.abs(diff) <= 0.13).all(axis=2)
        dist = np.where(inside, np.linalg.norm(diff, axis=2), np.inf)
        got = match_features(prev, err, cur, 0.0, 0.0, _box_cfg())
        assert set(zip(got.prev_idx.tolist(), got.cur_idx.tolist(), strict=True)) == (
            _greedy_reference(dist)
        )


def test_nan_features_and_empty_frames() -> None:
    err = np.full((2, 3), 0.1)
    prev = np.array([[0.0, 0.0, 2.0], [np.nan, 0.0, 2.0]])
    cur = np.array([[0.0, 0.0, 2.01], [np.nan, np.nan, np.nan]])
    m = match_features(prev, err, cur, 0.0, 0.0, _box_cfg())
    assert m.prev_idx.tolist() == [0] and m.cur_idx.tolist() == [0]
    empty = match_features(prev, err, np.empty((0, 3)), 0.0, 0.0, _box_cfg())
    assert len(empty) == 0 and empty.predicted.shape == (0, 3)
    empty = match_features(np.empty((0, 3)), np.empty((0, 3)), cur, 0.0, 0.0, _box_cfg())
    assert len(empty) == 0


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_track_is_a_match_only_inside_its_region(axis: int) -> None:
    """Tracking keeps E22 as the gate: the same box as the 3-D matching admits."""
    from vo_eval.vo.matching import gate_tracks, predicted_regions

    prev = np.array([[0.1, 0.2, 2.0], [-0.3, 0.1, 3.0], [0.2, 0.0, 1.5]])
    err = np.array([[0.03, 0.02, 0.05]] * 3)
    pred, eps = predicted_regions(prev, err, 0.0, 0.0, _box_cfg())
    np.testing.assert_allclose(pred, prev)  # no motion predicted
    np.testing.assert_allclose(eps, err)  # K_B = 1, no prior box
    tracked = prev.copy()
    tracked[0, axis] += 0.99 * err[0, axis]  # inside
    tracked[1, axis] -= 1.01 * err[1, axis]  # just outside
    tracked[2] = np.nan  # lost
    m = gate_tracks(pred, eps, tracked)
    assert m.prev_idx.tolist() == [0] and m.cur_idx.tolist() == [0]
    assert m.distance[0] == pytest.approx(0.99 * err[0, axis])
    # The same points as re-detected features: the 3-D matching admits the same one.
    assert match_features(prev, err, tracked[:2], 0.0, 0.0, _box_cfg()).prev_idx.tolist() == [0]


@pytest.mark.parametrize("vertical_m", [0.01, 0.0])
def test_features_on_the_region_boundary_are_candidates_whatever_the_rounding(
    vertical_m: float,
) -> None:
    """The k-d tree searches in units of each axis's largest half-extent; a pair that the
    box admits must not be lost to the rounding of that scaling. Each current feature is
    exactly on its box's boundary in x (the box is the step the subtraction gives), where
    x in those units sits just below a power of two, so that the scaled step rounds up
    past 1 for some; with and without a vertical extent. The matches are those of the
    brute-force box test and a plain greedy."""
    rng = np.random.default_rng(26)
    n = 400
    step = 0.0123456
    x = (2.0 ** rng.integers(10, 20, n) - rng.uniform(0.0, 1.0, n)) * step
    prev = np.column_stack([x, rng.uniform(0.0, 1.0, n), rng.uniform(1.0, 2.0, n)])
    cur = prev + np.array([step, 0.0, 0.0])
    err = np.abs(cur - prev)
    err[:, 1], err[:, 2] = vertical_m, 0.01
    got = match_features(prev, err, cur, 0.0, 0.0, _box_cfg())
    diff = cur[None, :, :] - prev[:, None, :]
    inside = (np.abs(diff) <= err[:, None, :]).all(axis=2)
    assert inside.diagonal().all()
    dist = np.where(inside, np.linalg.norm(diff, axis=2), np.inf)
    want = _greedy_reference(dist)
    assert set(zip(got.prev_idx.tolist(), got.cur_idx.tolist(), strict=True)) == want
