"""Error bounds: E23–E27 for correct matches, E28–E42 for incorrect ones."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import brentq

from vo_eval.config import CameraConfig, MatchingConfig, SensorConfig
from vo_eval.vo.bounds import (
    accumulate_bounds,
    correct_match_bounds,
    incorrect_match_bounds,
    incorrect_match_errors,
)
from vo_eval.vo.kinematics import predict_features, solve_one_point
from vo_eval.vo.matching import matching_region, max_prior_displacement
from vo_eval.vo.sensor import location_errors_m

FloatArray = NDArray[np.float64]


def _scene(rng: np.random.Generator, n: int, max_turn: float = 0.3,
           max_L: float = 0.3) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Random 3-D points in view of frame k−1 and a random planar motion per point."""
    z = rng.uniform(0.6, 4.5, n)
    xyz = np.stack([rng.uniform(-0.5, 0.5, n) * z, rng.uniform(-0.4, 0.4, n) * z, z], axis=1)
    theta = rng.uniform(-max_turn, max_turn, n)
    L = rng.uniform(0.0, max_L, n)
    cur_xz = predict_features(xyz[:, [0, 2]], L, theta)
    cur = np.stack([cur_xz[:, 0], xyz[:, 1], cur_xz[:, 1]], axis=1)
    return xyz, cur, L, theta


def _fd_jacobian(p_prev: FloatArray, p_cur: FloatArray, h: float = 1e-6) -> FloatArray:
    """(N, 2, 4): ∂(θ1, L)/∂(x_{k-1}, z_{k-1}, x_k, z_k) by central differences."""
    q = np.concatenate([p_prev, p_cur], axis=1)
    jac = np.empty((q.shape[0], 2, 4))
    for k in range(4):
        up, dn = q.copy(), q.copy()
        up[:, k] += h
        dn[:, k] -= h
        s_up = solve_one_point(up[:, :2], up[:, 2:])
        s_dn = solve_one_point(dn[:, :2], dn[:, 2:])
        jac[:, 0, k] = (s_up.theta1 - s_dn.theta1) / (2 * h)
        jac[:, 1, k] = (s_up.L_m - s_dn.L_m) / (2 * h)
    return jac


def test_e23_e24_e25_match_a_finite_difference_jacobian() -> None:
    rng = np.random.default_rng(30)
    n = 400
    prev, cur, _, _ = _scene(rng, n)
    p0, p1 = prev[:, [0, 2]], cur[:, [0, 2]]
    p1 = p1 + rng.normal(0.0, 0.01, p1.shape)  # off the exact-motion manifold too
    e0, e1 = rng.uniform(0.001, 0.05, (n, 2)), rng.uniform(0.001, 0.05, (n, 2))
    jac = _fd_jacobian(p0, p1)
    errs = np.concatenate([e0, e1], axis=1)  # (dx_{k-1}, dz_{k-1}, dx_k, dz_k)
    fd = np.sqrt(np.sum((jac * errs[:, None, :]) ** 2, axis=2))  # E4
    b = correct_match_bounds(p0, p1, e0, e1, solve_one_point(p0, p1))
    assert b.d_theta1 == pytest.approx(fd[:, 0], rel=1e-6)
    assert b.d_L_m == pytest.approx(fd[:, 1], rel=1e-6)
    assert b.d_theta12 == pytest.approx(2.0 * fd[:, 0], rel=1e-6)


def test_e23_is_the_printed_form_with_tan_squared() -> None:
    rng = np.random.default_rng(31)
    prev, cur, _, _ = _scene(rng, 300)
    keep = np.abs(prev[:, 0] - cur[:, 0]) > 1e-3  # printed form divides by x_{k-1} − x_k
    p0, p1 = prev[keep][:, [0, 2]], cur[keep][:, [0, 2]]
    e0, e1 = rng.uniform(0.001, 0.05, p0.shape), rng.uniform(0.001, 0.05, p1.shape)
    sol = solve_one_point(p0, p1)
    a, b = p0[:, 0] - p1[:, 0], p0[:, 1] + p1[:, 1]
    sum_dz2, sum_dx2 = e0[:, 1] ** 2 + e1[:, 1] ** 2, e0[:, 0] ** 2 + e1[:, 0] ** 2

    def printed(tan_power: int) -> FloatArray:
        t = np.tan(sol.theta1) ** tan_power
        return np.abs(a) * np.sqrt(sum_dz2 + t * sum_dx2) / (a**2 + b**2)

    got = correct_match_bounds(p0, p1, e0, e1, sol).d_theta1
    assert got == pytest.approx(printed(2), rel=1e-9)
    # tan θ1 without the square (as printed) is another number, or not real for θ1 > π/2.
    with np.errstate(invalid="ignore"):
        assert np.mean(np.isclose(printed(1), got, rtol=1e-3)) < 0.1
    # Near θ1 = π/2: dθ1 ≈ sqrt(dx²_{k-1} + dx²_k)/(z_{k-1} + z_k) (SPEC).
    straight = np.abs(sol.theta12) < 0.01
    assert got[straight] == pytest.approx(np.sqrt(sum_dx2 / b**2)[straight], rel=0.02)


def _printed_e24(p0: FloatArray, p1: FloatArray, e0: FloatArray, e1: FloatArray,
                 t1: FloatArray, L: FloatArray, d_t1: FloatArray) -> FloatArray:
    s12, c12 = np.sin(2 * t1 - np.pi), np.cos(2 * t1 - np.pi)
    x1, z1 = p1[:, 0], p1[:, 1]
    inner = (e0[:, 1] ** 2 + s12**2 * e1[:, 0] ** 2 + c12**2 * e1[:, 1] ** 2
             + (s12 * z1 - c12 * x1) ** 2 * (2 * d_t1) ** 2 + np.cos(t1) ** 2 * L**2 * d_t1**2)
    out: FloatArray = np.abs(1.0 / np.sin(t1)) * np.sqrt(inner)
    return out


def test_e24_equals_print_without_rotation_and_differs_with_it() -> None:
    rng = np.random.default_rng(32)
    n = 300
    for max_turn, same in [(0.0, True), (0.3, False)]:
        prev, cur, _, theta = _scene(rng, n, max_turn=max_turn)
        if max_turn:
            theta_sel = np.abs(theta) > 0.15
            prev, cur = prev[theta_sel], cur[theta_sel]
        p0, p1 = prev[:, [0, 2]], cur[:, [0, 2]]
        e0, e1 = rng.uniform(0.001, 0.05, p0.shape), rng.uniform(0.001, 0.05, p1.shape)
        sol = solve_one_point(p0, p1)
        b = correct_match_bounds(p0, p1, e0, e1, sol)
        printed = _printed_e24(p0, p1, e0, e1, sol.theta1, sol.L_m, b.d_theta1)
        rel = np.abs(b.d_L_m / printed - 1.0)
        if same:
            assert rel.max() < 1e-9
        else:
            assert np.median(rel) > 1e-3


def test_invalid_rows_give_nan_bounds() -> None:
    p0 = np.array([[0.0, 1.0], [0.0, -1.0]])
    p1 = np.array([[0.0, 0.9], [0.0, 0.5]])
    e = np.full((2, 2), 0.01)
    b = correct_match_bounds(p0, p1, e, e, solve_one_point(p0, p1))
    assert np.isfinite(b.d_L_m[0]) and np.isnan(b.d_L_m[1]) and np.isnan(b.d_theta12[1])


def test_e26_e27_accumulation() -> None:
    assert accumulate_bounds([3.0, 4.0]) == pytest.approx(5.0)
    assert accumulate_bounds([3.0, np.nan, 4.0]) == pytest.approx(5.0)  # fallback frame left out
    assert accumulate_bounds([3.0, np.nan], fill=4.0) == pytest.approx(5.0)  # ... or charged
    assert accumulate_bounds([]) == 0.0
    # Pythagorean quadruples: √(2² + 3² + 6²) = 7, √(1² + 4² + 8²) = 9 (a sum gives 11 and 13,
    # an RMS 4.04 and 5.2).
    assert accumulate_bounds([2.0, 3.0, 6.0]) == 7.0
    assert accumulate_bounds([1e-3, 4e-3, np.inf, 8e-3]) == pytest.approx(9e-3, rel=1e-15)
    # n equal frames grow as √n: 10 000 frames of 1 mm → 10 cm.
    assert accumulate_bounds(np.full(10_000, 1e-3)) == pytest.approx(0.1, rel=1e-12)


def _motion_from_the_forward_model(
    p_prev: FloatArray, p_cur: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(θ12, L) whose motion model E18 maps ``p_prev`` onto ``p_cur``, found without E12/E13.

    E18 is ``p_k = R(θ)(p_{k−1} − C)`` with the camera's new position
    ``C = L (−sin θ/2, cos θ/2)``, so ``C = p_{k−1} − R(θ)ᵀ p_k`` must be ⟂ (cos θ/2,
    sin θ/2): a 1-D root in θ (brentq), then ``L = C · (−sin θ/2, cos θ/2)``.
    """
    theta, length = np.empty(len(p_prev)), np.empty(len(p_prev))
    for i, (q0, q1) in enumerate(zip(p_prev, p_cur, strict=True)):

        def centre(t: float, q0: FloatArray = q0, q1: FloatArray = q1) -> FloatArray:
            c, s = np.cos(t), np.sin(t)
            back = np.array([c * q1[0] - s * q1[1], s * q1[0] + c * q1[1]])  # R(θ)ᵀ p_k
            out: FloatArray = q0 - back
            return out

        def off_chord(t: float) -> float:
            return float(centre(t) @ [np.cos(t / 2), np.sin(t / 2)])

        theta[i] = brentq(off_chord, -1.0, 1.0, xtol=1e-15)
        length[i] = float(centre(theta[i]) @ [-np.sin(theta[i] / 2), np.cos(theta[i] / 2)])
    return theta, length


def test_e28_e29_against_the_forward_model() -> None:
    # By hand first: from (0.5, 2.0) to (0.4, 1.6) is a right turn of 2 atan(0.1/3.6);
    # declaring (0.42, 1.58) instead gives 2 atan(0.08/3.58): eθ = 2 |atan(1/36) −
    # atan(0.08/3.58)| = 0.0108607 rad.
    p0, pi, pj = np.array([[0.5, 2.0]]), np.array([[0.4, 1.6]]), np.array([[0.42, 1.58]])
    e_l, e_t = incorrect_match_errors(p0, pi, pj)
    assert e_t[0] == pytest.approx(2 * abs(np.arctan(1 / 36) - np.arctan(0.08 / 3.58)), rel=1e-12)
    # Then against (θ12, L) solved from the motion model alone, right and left turns.
    rng = np.random.default_rng(34)
    prev, cur, _, _ = _scene(rng, 40)
    p0, pi = prev[:, [0, 2]], cur[:, [0, 2]]
    pj = pi + rng.uniform(-0.05, 0.05, pi.shape)
    e_l, e_t = incorrect_match_errors(p0, pi, pi)
    assert (e_l == 0.0).all() and (e_t == 0.0).all()
    e_l, e_t = incorrect_match_errors(p0, pi, pj)
    t_ii, l_ii = _motion_from_the_forward_model(p0, pi)
    t_ij, l_ij = _motion_from_the_forward_model(p0, pj)
    assert (l_ii < l_ij).any() and (l_ii > l_ij).any()  # both signs: E28 needs its |…|
    assert e_l == pytest.approx(np.abs(l_ii - l_ij), abs=1e-12)
    assert e_t == pytest.approx(np.abs(t_ii - t_ij), abs=1e-12)


def test_e32_e34_e35_e39_e42_by_hand_on_a_right_turn() -> None:
    """One match worked by hand, θ12 < 0 and z_k ≠ z_{k−1}: (0.5, 2.0) → (0.4, 1.6),
    ε = (1 cm, 2 cm). θ12 = −2 atan(1/36), so sin θ1 = cos(θ12/2) = 36/√1297,
    |sin θ12| = 72/1297, cos θ12 = 1295/1297."""
    p0, p1 = np.array([[0.5, 2.0]]), np.array([[0.4, 1.6]])
    ex, ez = np.array([0.01]), np.array([0.02])
    sol = solve_one_point(p0, p1)
    assert sol.theta12[0] == pytest.approx(-2 * np.arctan(1 / 36), rel=1e-12)
    b = incorrect_match_bounds(p0, p1, ex, ez, sol)
    # E32 = 2 (√1297/36)(72 · 0.01 + 1295 · 0.02)/1297 = 53.24 / (36 √1297).
    assert b.eL_e32[0] == pytest.approx(53.24 / (36 * np.sqrt(1297)), rel=1e-12)
    # E34 = 2 (|θ12| εx + εz) = 2 (0.0555413 · 0.01 + 0.02) = 0.0411108.
    assert b.eL_max_e34[0] == pytest.approx(2 * (2 * np.arctan(1 / 36) * 0.01 + 0.02), rel=1e-12)
    # E35 over the corners (Δx, Δz) = (±0.02, ±0.04) with a = 0.1, b = 3.6: the largest is
    # Δ = (−0.02, −0.04): |−bΔx − aΔz| = 0.076 over b(b + Δz) + a(a − Δx) = 12.828.
    assert b.etheta_e35[0] == pytest.approx(2 * 0.076 / 12.828, rel=1e-12)
    # E39 = 4 (εx (|z0| + |z1|) + εz (|x0| + |x1|)) / ((3.6)² − 2 εz 3.6) = 0.216 / 12.816.
    assert b.etheta_e39[0] == pytest.approx(0.216 / 12.816, rel=1e-12)
    # E42 = 2 εx / |z_k| = 0.02 / 1.6 (z_{k−1} would give 0.01).
    assert b.etheta_max_e42[0] == pytest.approx(0.0125, rel=1e-12)


def test_e35_e37_e38_are_exact_rewritings_of_the_heading_difference() -> None:
    """E35 in exact rational arithmetic: with u = u1/u2, v = v1/v2 (u1 = z_{k−1} + z_{k,i},
    u2 = x_{k−1} − x_{k,i}, likewise v with j), (u − v)/(1 + uv) = (u1v2 − u2v1)/(u1v1 + u2v2)
    — the paper prints u1u2 + v1v2, a misprint — and E37/E38 expand that numerator and
    u1v1. Then 2 atan|…| ≤ 2|…| bounds the exact |θ12,ii − θ12,ij|."""
    rng = np.random.default_rng(39)
    for _ in range(50):
        x0, z0, xi, zi, xj, zj = (Fraction(int(v), 1000) for v in rng.integers(-3000, 3000, 6))
        z0, zi, zj = abs(z0) + 1, abs(zi) + 1, abs(zj) + 1
        if x0 in (xi, xj):
            continue
        u1, u2, v1, v2 = z0 + zi, x0 - xi, z0 + zj, x0 - xj
        u, v = u1 / u2, v1 / v2
        assert (u - v) / (1 + u * v) == (u1 * v2 - u2 * v1) / (u1 * v1 + u2 * v2)
        assert u1 * v2 - u2 * v1 == z0 * (xi - xj) + x0 * (zi - zj) - zi * xj + xi * zj  # E37
        assert u1 * v1 == z0**2 + z0 * (zi + zj) + zi * zj  # E38
    p0, pi = np.array([[0.3, 2.0]]), np.array([[0.32, 1.9]])
    pj = pi + [[0.02, -0.03]]
    e_t = incorrect_match_errors(p0, pi, pj)[1][0]
    u1, u2, v1, v2 = 3.9, -0.02, 3.87, -0.04
    assert e_t == pytest.approx(2 * np.arctan(abs((u1 * v2 - u2 * v1) / (u1 * v1 + u2 * v2))),
                                rel=1e-9)


def _region_case(rng: np.random.Generator, n: int, theta_hat: float = 0.02
                 ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Previous features, correct current ones, predictions and E22 half-extents (x, z)."""
    cfg, cam, sensor = MatchingConfig(), CameraConfig(), SensorConfig()
    prev, _, _, _ = _scene(rng, n)
    L_hat = 0.012  # the paper's Fig. 9 setting (θ̂ = 0.02 there; −0.02 is its right turn)
    delta = rng.uniform(-1.0, 1.0, n) * cfg.delta_max_m
    alpha = rng.uniform(-1.0, 1.0, n) * cfg.alpha_max_rad
    p0 = prev[:, [0, 2]]
    p_true = predict_features(p0, L_hat + delta, theta_hat + alpha)
    p_hat = predict_features(p0, L_hat, theta_hat)
    disp = max_prior_displacement(p0, L_hat, theta_hat, cfg.delta_max_m, cfg.alpha_max_rad)
    eps = matching_region(location_errors_m(prev, cam, sensor), disp, cfg.k_b)[:, [0, 2]]
    return p0, p_true, p_hat, eps[:, 0], eps[:, 1]


def _rates(p0: FloatArray, pi: FloatArray, pj: FloatArray, ex: FloatArray,
           ez: FloatArray) -> dict[str, float]:
    e_l, e_t = incorrect_match_errors(p0, pi, pj)
    b = incorrect_match_bounds(p0, pi, ex, ez, solve_one_point(p0, pi))
    return {
        "E32": float(np.mean(e_l <= b.eL_e32)),
        "E34": float(np.mean(e_l <= b.eL_max_e34)),
        "E35": float(np.mean(e_t <= b.etheta_e35)),
        "E39": float(np.mean(e_t <= b.etheta_e39)),
        "E42": float(np.mean(e_t <= b.etheta_max_e42)),
    }


@pytest.mark.parametrize("theta_hat", [0.02, -0.02])
def test_incorrect_match_bounds_monte_carlo(theta_hat: float) -> None:
    rng = np.random.default_rng(35)
    n = 20000
    p0, p_true, p_hat, ex, ez = _region_case(rng, n, theta_hat)
    box = np.stack([ex, ez], axis=1)
    # (a) The correct feature at its true place, the wrong one anywhere in the region.
    pj = p_hat + rng.uniform(-1.0, 1.0, (n, 2)) * box
    realistic = _rates(p0, p_true, pj, ex, ez)
    # (b) Both anywhere in the region (E31 allows it).
    pi = p_hat + rng.uniform(-1.0, 1.0, (n, 2)) * box
    anywhere = _rates(p0, pi, pj, ex, ez)
    # (c) Opposite corners: the worst case of E31.
    sign = rng.choice([-1.0, 1.0], (n, 2))
    corners = _rates(p0, p_hat + sign * box, p_hat - sign * box, ex, ez)
    print(f"\nincorrect-match bound coverage: realistic {realistic}\n"
          f"  anywhere {anywhere}\n  opposite corners {corners}")
    assert realistic["E32"] >= 0.99 and realistic["E34"] >= 0.99
    assert realistic["E35"] == 1.0 and realistic["E39"] == 1.0
    assert realistic["E42"] >= 0.99
    assert anywhere["E32"] >= 0.98 and anywhere["E34"] >= 0.98
    assert anywhere["E35"] == 1.0 and anywhere["E39"] == 1.0
    # E35 (region corners) and E39 are true bounds; E32/E34 hold θ1 fixed (E30) and
    # E42 drops the ε_z|x/z| term, so neither survives the worst case.
    assert corners["E35"] == 1.0 and corners["E39"] == 1.0
    assert corners["E32"] < 0.8 and corners["E42"] < 0.8


def test_e35_corner_maximum_bounds_the_exact_heading_error_over_the_region() -> None:
    rng = np.random.default_rng(36)
    n = 200
    p0, p_true, _, ex, ez = _region_case(rng, n)
    b = incorrect_match_bounds(p0, p_true, ex, ez, solve_one_point(p0, p_true))
    worst = np.zeros(n)
    for fx in np.linspace(-2.0, 2.0, 17):
        for fz in np.linspace(-2.0, 2.0, 17):
            pj = p_true + np.stack([fx * ex, fz * ez], axis=1)
            worst = np.maximum(worst, incorrect_match_errors(p0, p_true, pj)[1])
    assert (worst <= b.etheta_e35).all()
    # and it is attained to within the tan-vs-angle slack at a corner
    assert np.median(b.etheta_e35 / worst) < 1.05
    assert (b.etheta_e35 <= b.etheta_e39 * (1 + 1e-9)).mean() > 0.99


def _noisy_coverage(rng: np.random.Generator, n: int, kind: str) -> tuple[float, float,
                                                                           float, float]:
    """Per-match coverage of dL/dθ12 and mean squared normalised errors on a synthetic scene."""
    cam, sensor = CameraConfig(), SensorConfig()
    prev, cur, L, theta = _scene(rng, n, max_turn=0.1, max_L=0.05)
    err0 = location_errors_m(prev, cam, sensor)[:, [0, 2]]
    err1 = location_errors_m(cur, cam, sensor)[:, [0, 2]]
    if kind == "uniform":
        u0, u1 = rng.uniform(-1, 1, (n, 2)), rng.uniform(-1, 1, (n, 2))
    elif kind == "extreme":
        u0, u1 = rng.choice([-1.0, 1.0], (n, 2)), rng.choice([-1.0, 1.0], (n, 2))
    else:
        u0, u1 = rng.normal(0, 1 / 3, (n, 2)), rng.normal(0, 1 / 3, (n, 2))
    p0 = prev[:, [0, 2]] + u0 * err0
    p1 = cur[:, [0, 2]] + u1 * err1
    sol = solve_one_point(p0, p1)
    # The pipeline only sees the noisy features, so the bounds come from them too.
    seen0 = location_errors_m(np.insert(p0, 1, prev[:, 1], axis=1), cam, sensor)[:, [0, 2]]
    seen1 = location_errors_m(np.insert(p1, 1, cur[:, 1], axis=1), cam, sensor)[:, [0, 2]]
    b = correct_match_bounds(p0, p1, seen0, seen1, sol)
    r_l = (sol.L_m - L) / b.d_L_m
    r_t = (sol.theta12 - theta) / b.d_theta12
    return (float(np.mean(np.abs(r_l) <= 1)), float(np.mean(np.abs(r_t) <= 1)),
            float(np.mean(r_l**2)), float(np.mean(r_t**2)))


def test_synthetic_scene_zero_noise_is_exact() -> None:
    rng = np.random.default_rng(37)
    prev, cur, L, theta = _scene(rng, 2000)
    sol = solve_one_point(prev[:, [0, 2]], cur[:, [0, 2]])
    assert sol.L_m == pytest.approx(L, abs=1e-9)
    assert sol.theta12 == pytest.approx(theta, abs=1e-9)


def test_synthetic_scene_noise_inside_the_bounds() -> None:
    # The bound is an RSS of maximum errors. With every coordinate error uniform in
    # ±d_q, the first-order error Σ J_q n_q has variance Σ J_q² d_q²/3 = d²/3: the
    # mean of (error/bound)² is 1/3, whatever the geometry. A wrong coefficient or a
    # missing factor (dθ12 = 2 dθ1, tan² θ1) moves it far from 1/3. With the errors
    # at ±d_q it is 1; Gaussian with 3σ = d gives 1/9. Coverage of |error| ≤ bound is
    # then ≈ 91–92 % (a sum of uniforms is near-Gaussian, ±√3σ) and ≈ 99.7 % (±3σ).
    rng = np.random.default_rng(38)
    n = 30000
    cov_l, cov_t, m_l, m_t = _noisy_coverage(rng, n, "uniform")
    print(f"\nuniform-in-bound noise: |eL| <= dL {cov_l:.4f}, |eθ| <= dθ12 {cov_t:.4f}, "
          f"mean r² {m_l:.4f} / {m_t:.4f}")
    assert m_l == pytest.approx(1 / 3, rel=0.04)
    assert m_t == pytest.approx(1 / 3, rel=0.04)
    assert cov_l >= 0.89 and cov_t >= 0.89
    cov_l, cov_t, m_l, m_t = _noisy_coverage(rng, n, "extreme")
    print(f"errors at ±bound: coverage {cov_l:.4f} / {cov_t:.4f}, mean r² {m_l:.4f} / {m_t:.4f}")
    assert m_l == pytest.approx(1.0, rel=0.04)
    assert m_t == pytest.approx(1.0, rel=0.04)
    cov_l, cov_t, m_l, m_t = _noisy_coverage(rng, n, "gauss")
    print(f"Gaussian 3σ = bound: coverage {cov_l:.4f} / {cov_t:.4f}, "
          f"mean r² {m_l:.4f} / {m_t:.4f}")
    assert m_l == pytest.approx(1 / 9, rel=0.04)
    assert m_t == pytest.approx(1 / 9, rel=0.04)
    assert cov_l >= 0.99 and cov_t >= 0.99
