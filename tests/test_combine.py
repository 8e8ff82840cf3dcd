"""Combining per-match solutions: unweighted, E44/E45, inverse variance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vo_eval.combine import combine_matches, error_weights
from vo_eval.config import Weighting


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


def test_inverse_variance_weights() -> None:
    rng = np.random.default_rng(41)
    theta, L = rng.normal(0.02, 0.01, 20), rng.normal(0.012, 0.003, 20)
    d_theta, d_L = rng.uniform(1e-3, 1e-2, 20), rng.uniform(1e-3, 1e-2, 20)
    m = combine_matches(theta, L, d_theta, d_L, Weighting.INVERSE_VARIANCE)
    assert m.theta12_rad == pytest.approx(np.sum(theta / d_theta**2) / np.sum(d_theta**-2.0))
    assert m.L_m == pytest.approx(np.sum(L / d_L**2) / np.sum(d_L**-2.0))
    assert not m.weight_fallback


def test_reported_bounds_are_the_mean_for_every_method() -> None:
    rng = np.random.default_rng(42)
    theta, L = rng.normal(0.02, 0.01, 10), rng.normal(0.012, 0.003, 10)
    d_theta, d_L = rng.uniform(1e-3, 1e-2, 10), rng.uniform(1e-3, 1e-2, 10)
    for w in Weighting:
        m = combine_matches(theta, L, d_theta, d_L, w)
        assert m.d_theta12_rad == pytest.approx(np.mean(d_theta))
        assert m.d_L_m == pytest.approx(np.mean(d_L))
    u = combine_matches(theta, L, d_theta, d_L, Weighting.UNWEIGHTED)
    assert u.theta12_rad == pytest.approx(np.mean(theta)) and u.L_m == pytest.approx(np.mean(L))


def test_no_matches_and_invalid_rows() -> None:
    m = combine_matches([], [], [], [], Weighting.ERROR_WEIGHTED)
    assert m.n_matches == 0 and not m.weight_fallback
    assert all(math.isnan(v) for v in (m.theta12_rad, m.L_m, m.d_theta12_rad, m.d_L_m))
    m = combine_matches([0.01, np.nan, 0.03], [0.02, np.nan, 0.04], [1e-3, np.nan, 1e-3],
                        [1e-3, np.nan, 1e-3], Weighting.UNWEIGHTED)
    assert m.n_matches == 2
    assert m.theta12_rad == pytest.approx(0.02) and m.d_L_m == pytest.approx(1e-3)
