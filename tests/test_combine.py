"""Combining per-match solutions: unweighted, E44/E45, inverse variance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vo_eval.config import Weighting
from vo_eval.vo.combine import combine_matches, error_weights


def test_e44_e45_weights_by_hand() -> None:
    # 1/d = [1, 1/2, 1/4]: w = (1/d − 1/4)/(1 − 1/4) = [1, 1/3, 0].
    w, fallback = error_weights([1.0, 2.0, 4.0])
    assert not fallback
    assert w == pytest.approx([1.0, 1.0 / 3.0, 0.0], abs=1e-15)


def test_e44_e45_worst_weight_zero_best_one() -> None:
    rng = np.random.default_rng(40)
    d = rng.uniform(1e-3, 1e-1, 50)
    w, fallback = error_weights(d)
    assert not fallback
    assert w[np.argmax(d)] == 0.0
    assert w[np.argmin(d)] == 1.0
    assert ((w >= 0.0) & (w <= 1.0)).all()
    assert (np.diff(w[np.argsort(d)]) <= 0.0).all()  # a larger bound never weighs more


@pytest.mark.parametrize("d", [[0.01, 0.01, 0.01], [0.02], [0.01, np.nan], [0.01, 0.0],
                               [0.01, np.inf]])
def test_e44_e45_undefined_weights_fall_back(d: list[float]) -> None:
    w, fallback = error_weights(d)
    assert fallback
    assert (w == 1.0).all()


def test_error_weighted_mean() -> None:
    theta = np.array([0.010, 0.020, 0.040])
    L = np.array([0.011, 0.013, 0.016])
    d_theta = np.array([1.0, 2.0, 4.0]) * 1e-3
    d_L = np.array([4.0, 2.0, 1.0]) * 1e-3
    m = combine_matches(theta, L, d_theta, d_L, Weighting.ERROR_WEIGHTED)
    # θ weights [1, 1/3, 0], L weights [0, 1/3, 1].
    assert m.theta12_rad == pytest.approx((0.010 + 0.020 / 3) / (4 / 3))
    assert m.L_m == pytest.approx((0.013 / 3 + 0.016) / (4 / 3))
    assert m.d_theta12_rad == pytest.approx(7e-3 / 3)
    assert m.d_L_m == pytest.approx(7e-3 / 3)
    assert m.n_matches == 3 and not m.weight_fallback


def test_equal_bounds_fall_back_to_the_unweighted_mean() -> None:
    theta, L = np.array([0.01, 0.03]), np.array([0.02, 0.04])
    d = np.array([0.005, 0.005])
    m = combine_matches(theta, L, d, d, Weighting.ERROR_WEIGHTED)
    assert m.weight_fallback
    assert m.theta12_rad == pytest.approx(0.02) and m.L_m == pytest.approx(0.03)
    u = combine_matches(theta, L, d, d, Weighting.UNWEIGHTED)
    assert not u.weight_fallback
    assert (u.theta12_rad, u.L_m) == (m.theta12_rad, m.L_m)


def test_single_match_falls_back() -> None:
    m = combine_matches([0.01], [0.02], [0.001], [0.002], Weighting.ERROR_WEIGHTED)
    assert m.weight_fallback and m.n_matches == 1
    assert (m.theta12_rad, m.L_m, m.d_theta12_rad, m.d_L_m) == (0.01, 0.02, 0.001, 0.002)


def test_inverse_variance_weights_by_hand() -> None:
    # dθ = 1, 2, 4 mrad → weights 1, 1/4, 1/16 (sum 21/16):
    # θ = (0.010 + 0.040/4 + 0.032/16) · 16/21 = 0.022 · 16/21 = 0.016761904761904…
    # dL = 4, 2, 1 mm → weights 1/16, 1/4, 1: L = (0.016/16 + 0.012/4 + 0.011) · 16/21
    # = 0.015 · 16/21 = 0.011428571428571….
    theta, L = [0.010, 0.040, 0.032], [0.016, 0.012, 0.011]
    for scale in (1.0, 1e-200):  # weights ∝ 1/d² must not overflow for tiny bounds
        d_theta = [1e-3 * scale, 2e-3 * scale, 4e-3 * scale]
        d_L = [4e-3 * scale, 2e-3 * scale, 1e-3 * scale]
        m = combine_matches(theta, L, d_theta, d_L, Weighting.INVERSE_VARIANCE)
        assert m.theta12_rad == pytest.approx(0.022 * 16 / 21, rel=1e-12)
        assert m.L_m == pytest.approx(0.015 * 16 / 21, rel=1e-12)
        assert not m.weight_fallback


def test_inverse_variance_mean_is_the_weighted_least_squares_estimate() -> None:
    """The 1/d² mean minimises Σ (x_i − m)²/d_i²: found here by brute-force search on a
    grid (no formula), to the grid's 1e-6."""
    rng = np.random.default_rng(41)
    theta, L = rng.normal(0.02, 0.01, 20), rng.normal(0.012, 0.003, 20)
    d_theta, d_L = rng.uniform(1e-3, 1e-2, 20), rng.uniform(1e-3, 1e-2, 20)
    m = combine_matches(theta, L, d_theta, d_L, Weighting.INVERSE_VARIANCE)
    for values, d, got in ((theta, d_theta, m.theta12_rad), (L, d_L, m.L_m)):
        grid = np.arange(values.min(), values.max(), 1e-6)
        cost = (((values[None, :] - grid[:, None]) / d[None, :]) ** 2).sum(axis=1)
        assert got == pytest.approx(grid[np.argmin(cost)], abs=1e-6)
    assert not m.weight_fallback


def test_reported_bounds_are_the_mean_for_every_method() -> None:
    # dθ = 1, 2, 6 mrad → 3 mrad; dL = 4, 2, 3 mm → 3 mm, whatever the weights.
    theta, L = [0.01, 0.02, 0.06], [0.011, 0.013, 0.015]
    d_theta, d_L = [1e-3, 2e-3, 6e-3], [4e-3, 2e-3, 3e-3]
    for w in Weighting:
        m = combine_matches(theta, L, d_theta, d_L, w)
        assert m.d_theta12_rad == pytest.approx(3e-3, rel=1e-12)
        assert m.d_L_m == pytest.approx(3e-3, rel=1e-12)
    u = combine_matches(theta, L, d_theta, d_L, Weighting.UNWEIGHTED)
    assert u.theta12_rad == pytest.approx(0.03, rel=1e-12)
    assert u.L_m == pytest.approx(0.013, rel=1e-12)


def test_no_matches_and_invalid_rows() -> None:
    m = combine_matches([], [], [], [], Weighting.ERROR_WEIGHTED)
    assert m.n_matches == 0 and not m.weight_fallback
    assert all(math.isnan(v) for v in (m.theta12_rad, m.L_m, m.d_theta12_rad, m.d_L_m))
    m = combine_matches([0.01, np.nan, 0.03], [0.02, np.nan, 0.04], [1e-3, np.nan, 1e-3],
                        [1e-3, np.nan, 1e-3], Weighting.UNWEIGHTED)
    assert m.n_matches == 2
    assert m.theta12_rad == pytest.approx(0.02) and m.d_L_m == pytest.approx(1e-3)
