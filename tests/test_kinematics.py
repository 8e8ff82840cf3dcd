"""1-pt solution E12–E14, motion model E18 and pose integration E15."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vo_eval.vo.kinematics import integrate_poses, pose_steps, predict_features, solve_one_point

UP = np.array([0.0, -1.0, 0.0])  # camera y points down


def _observe(p_prev: NDArray[np.float64], L: NDArray[np.float64],
             theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Where static points seen in frame k−1 appear in frame k, built in 3-D.

    The robot turns by θ about "up" (θ > 0 counter-clockwise from above, i.e. left)
    along a circular arc whose chord of length L points at half the turn.
    Independent of E18: scipy rotations about −y, camera y down.
    """
    n = p_prev.shape[0]
    pts = np.stack([p_prev[:, 0], np.zeros(n), p_prev[:, 1]], axis=1)
    turn = Rotation.from_rotvec(theta[:, None] * UP)
    half = Rotation.from_rotvec(theta[:, None] / 2.0 * UP)
    origin = L[:, None] * half.apply(np.array([0.0, 0.0, 1.0]))
    cur: NDArray[np.float64] = turn.inv().apply(pts - origin)
    assert np.allclose(cur[:, 1], 0.0)
    return cur[:, [0, 2]]


def _random_motions(rng: np.random.Generator, n: int) -> tuple[NDArray[np.float64], ...]:
    theta = rng.uniform(-0.3, 0.3, n)
    L = rng.uniform(0.0, 0.5, n)
    L[: n // 10] = 0.0  # pure rotations
    theta[n // 10: n // 5] = 0.0  # pure translations
    p_prev = np.stack([rng.uniform(-3.0, 3.0, n), rng.uniform(0.5, 5.0, n)], axis=1)
    return p_prev, L, theta


def test_e18_is_the_circular_motion_model() -> None:
    rng = np.random.default_rng(1)
    p_prev, L, theta = _random_motions(rng, 400)
    assert predict_features(p_prev, L, theta) == pytest.approx(
        _observe(p_prev, L, theta), abs=1e-12
    )


def test_e12_e13_invert_the_motion_exactly() -> None:
    rng = np.random.default_rng(2)
    p_prev, L, theta = _random_motions(rng, 1000)
    sol = solve_one_point(p_prev, _observe(p_prev, L, theta))
    assert sol.valid.all()
    assert not sol.used_e14.any()
    assert sol.theta12 == pytest.approx(theta, abs=1e-12)
    assert sol.L_m == pytest.approx(L, abs=1e-12)
    assert sol.theta1 == pytest.approx((theta + np.pi) / 2.0, abs=1e-12)


def test_left_turn_is_positive() -> None:
    # A landmark dead ahead drifts to the right (x > 0) when the robot turns left.
    p_prev = np.array([[0.0, 2.0]])
    p_cur = _observe(p_prev, np.array([0.02]), np.array([0.05]))
    assert p_cur[0, 0] > 0.0
    sol = solve_one_point(p_prev, p_cur)
    assert sol.theta12[0] == pytest.approx(0.05, abs=1e-12)
    assert sol.theta12[0] > 0.0


def test_atan2_branch_when_x_difference_is_negative() -> None:
    rng = np.random.default_rng(3)
    n = 200
    p_prev = np.stack([rng.uniform(-2.0, 2.0, n), rng.uniform(0.5, 4.0, n)], axis=1)
    theta = rng.uniform(0.01, 0.3, n)  # left turns
    L = rng.uniform(0.0, 0.3, n)
    p_cur = _observe(p_prev, L, theta)
    dx = p_prev[:, 0] - p_cur[:, 0]
    assert (dx < 0.0).all()
    # arctan of the ratio lands in (−π/2, 0) here: θ12 = 2θ1 − π would be < −π.
    naive = 2.0 * np.arctan((p_prev[:, 1] + p_cur[:, 1]) / dx) - np.pi
    assert (naive < -np.pi).all()
    sol = solve_one_point(p_prev, p_cur)
    assert (sol.theta1 > np.pi / 2).all()
    assert sol.theta12 == pytest.approx(theta, abs=1e-12)
    assert sol.L_m == pytest.approx(L, abs=1e-12)


def test_e14_branch_for_large_turns() -> None:
    rng = np.random.default_rng(4)
    n = 300
    theta = rng.choice([-1.0, 1.0], n) * rng.uniform(1.8, 2.9, n)
    L = rng.uniform(0.0, 0.5, n)
    p_prev = np.stack([rng.uniform(-3.0, 3.0, n), rng.uniform(0.5, 5.0, n)], axis=1)
    p_cur = _observe(p_prev, L, theta)
    keep = p_prev[:, 1] + p_cur[:, 1] > 0.05  # a valid θ1 needs z_{k-1} + z_k > 0
    assert keep.sum() > 50
    sol = solve_one_point(p_prev[keep], p_cur[keep])
    assert sol.valid.all() and sol.used_e14.all()
    assert sol.theta12 == pytest.approx(theta[keep], abs=1e-10)
    assert sol.L_m == pytest.approx(L[keep], abs=1e-10)


def test_e12_and_e14_agree_on_noisy_input() -> None:
    # With θ1 from E13 the two rows of E9 give the same L for any data, not only exact data.
    rng = np.random.default_rng(5)
    n = 500
    p_prev = np.stack([rng.uniform(-3.0, 3.0, n), rng.uniform(0.5, 5.0, n)], axis=1)
    p_cur = p_prev + rng.normal(0.0, 0.3, (n, 2))
    sol = solve_one_point(p_prev, p_cur)
    t1, t12 = sol.theta1, sol.theta12
    x0, z0, x1, z1 = p_prev[:, 0], p_prev[:, 1], p_cur[:, 0], p_cur[:, 1]
    l12 = (z0 - np.sin(t12) * x1 - np.cos(t12) * z1) / np.sin(t1)
    l14 = (x0 + np.sin(t12) * z1 - np.cos(t12) * x1) / np.cos(t1)
    assert sol.L_m == pytest.approx(l12, abs=1e-9)
    assert l14 == pytest.approx(l12, abs=1e-6)  # cos θ1 ≈ 0 here: E14 is the worse-conditioned


def test_degenerate_rows_are_nan_and_masked() -> None:
    p_prev = np.array([[0.0, 1.0], [0.0, -1.0], [np.nan, 1.0], [0.1, 1.0]])
    p_cur = np.array([[0.0, 0.9], [0.0, 0.5], [0.0, 1.0], [0.1, -1.0]])
    sol = solve_one_point(p_prev, p_cur)
    assert sol.valid.tolist() == [True, False, False, False]
    assert np.isnan(sol.theta12[1:]).all() and np.isnan(sol.L_m[1:]).all()
    assert not sol.used_e14.any()
    assert sol.L_m[0] == pytest.approx(0.1)
    assert sol.theta12[0] == pytest.approx(0.0)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_e15_constant_curvature_arc_lands_on_the_circle(direction: float) -> None:
    radius, n, step = 1.7, 250, 0.013  # m, frames, arc length per frame (m)
    dtheta = direction * step / radius
    chord = 2.0 * radius * np.sin(abs(dtheta) / 2.0)
    poses = integrate_poses(np.full(n, dtheta), np.full(n, chord))
    assert poses.shape == (n + 1, 3)
    assert poses[0] == pytest.approx([0.0, 0.0, 0.0])
    heading = np.arange(n + 1) * dtheta
    # Centre at (−R, 0) for a left turn (X right, Z forward), (+R, 0) for a right turn.
    x = -direction * radius * (1.0 - np.cos(heading))
    z = radius * np.sin(np.abs(heading))
    assert poses[:, 0] == pytest.approx(heading, abs=1e-12)
    assert poses[:, 1] == pytest.approx(x, abs=1e-12)
    assert poses[:, 2] == pytest.approx(z, abs=1e-12)


def test_e15_agrees_with_the_motion_model() -> None:
    # One step of E15 puts the camera where _observe moved it: a world point seen
    # from there has the coordinates the motion model predicts.
    rng = np.random.default_rng(6)
    L, theta = np.array([0.3]), np.array([0.2])
    pose = integrate_poses(theta, L)[1]
    p_world = np.array([[rng.uniform(-1, 1), rng.uniform(1, 3)]])
    d = p_world[0] - pose[1:]
    c, s = np.cos(pose[0]), np.sin(pose[0])
    assert _observe(p_world, L, theta)[0] == pytest.approx([c * d[0] + s * d[1],
                                                            -s * d[0] + c * d[1]], abs=1e-12)


def test_pose_steps_inverts_integrate_poses() -> None:
    rng = np.random.default_rng(11)
    theta = rng.uniform(-0.3, 0.3, 50)
    length = rng.uniform(-0.05, 0.05, 50)  # backwards too
    theta[::7], length[::5] = 0.0, 0.0  # straight steps and turns in place
    got_l, got_theta = pose_steps(integrate_poses(theta, length))
    np.testing.assert_allclose(got_l, length, atol=1e-15)
    np.testing.assert_allclose(got_theta, theta, atol=1e-15)
