"""The 1-pt, 3-DOF inverse kinematic solution (E12–E14), its motion model (E18), E15.

Planar points are ``(N, 2)`` arrays ``[x, z]`` in the level base frame (x right,
z forward, m). θ12 > 0 is a left turn (counter-clockwise seen from above, the
camera's y axis points down). ``R(t) = [[cos t, sin t], [-sin t, cos t]]`` maps
previous-frame coordinates into a frame turned left by ``t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# E12 divides by sin θ1 and E14 by cos θ1. For any input the two are the same
# number (with θ1 from E13 both rows of E9 reduce to L = ρ − 2(sin θ1 z_k − cos θ1 x_k),
# ρ = |(x_{k-1} − x_k, z_{k-1} + z_k)|), so the branch is purely numerical: take the
# larger divisor. |sin θ1| < 1/√2 ⟺ |θ12| > π/2, a turn no frame rate produces;
# near no rotation (θ1 = π/2) E12 is the well-conditioned one.
E14_SIN_THRESHOLD = float(np.sqrt(0.5))


@dataclass(frozen=True)
class OnePointSolution:
    """Per-match 1-pt solutions.

    Attributes:
        theta1: (N,) DH angle θ1 in (0, π), rad (E13); NaN where invalid.
        theta12: (N,) heading change θ12 = 2θ1 − π, rad, > 0 for a left turn (E12).
        L_m: (N,) chord length travelled between the frames, m (E12 or E14).
        valid: (N,) finite inputs with ``z_{k-1} + z_k > 0`` (θ1 defined in (0, π)).
        used_e14: (N,) rows where L came from E14 (``|sin θ1| < 1/√2``).
    """

    theta1: FloatArray
    theta12: FloatArray
    L_m: FloatArray
    valid: BoolArray
    used_e14: BoolArray


def planar_points(p: ArrayLike) -> FloatArray:
    """Level-plane points ``(x, z)`` (or their errors) as an (N, 2) float64 array."""
    return np.asarray(p, dtype=np.float64).reshape(-1, 2)


def solve_one_point(p_prev: ArrayLike, p_cur: ArrayLike) -> OnePointSolution:
    """Robot motion from single feature correspondences (E12, E13, E14).

    Args:
        p_prev: (N, 2) ``[x_{k-1}, z_{k-1}]`` of each feature in frame k−1, m.
        p_cur: (N, 2) ``[x_k, z_k]`` of the same features in frame k, m.

    Returns:
        The per-match solution; rows with non-finite input or ``z_{k-1} + z_k ≤ 0``
        are NaN with ``valid`` False.
    """
    prev, cur = planar_points(p_prev), planar_points(p_cur)
    x0, z0, x1, z1 = prev[:, 0], prev[:, 1], cur[:, 0], cur[:, 1]
    num = z0 + z1
    valid = np.isfinite(prev).all(axis=1) & np.isfinite(cur).all(axis=1) & (num > 0.0)
    # atan2, not arctan of the ratio: θ1 > π/2 for a left turn, where x_{k-1} − x_k < 0.
    theta1 = np.where(valid, np.arctan2(num, x0 - x1), np.nan)  # E13
    theta12 = 2.0 * theta1 - np.pi  # E12
    s1, c1 = np.sin(theta1), np.cos(theta1)
    s12, c12 = np.sin(theta12), np.cos(theta12)
    used_e14 = valid & (np.abs(s1) < E14_SIN_THRESHOLD)
    with np.errstate(divide="ignore", invalid="ignore"):
        l_e12 = (z0 - s12 * x1 - c12 * z1) / s1  # E12
        l_e14 = (x0 + s12 * z1 - c12 * x1) / c1  # E14
    L = np.where(used_e14, l_e14, l_e12)
    return OnePointSolution(
        theta1=theta1, theta12=theta12, L_m=L, valid=valid, used_e14=used_e14
    )


def predict_features(p_prev: ArrayLike, L_hat: ArrayLike, theta_hat: ArrayLike) -> FloatArray:
    """Previous-frame features predicted in the current frame under circular motion (E18).

    ``p̂_k = R(θ̂) [x_{k-1} + L̂ sin(θ̂/2), z_{k-1} − L̂ cos(θ̂/2)]``: E17 with the
    circular-motion constraint θ1 = (θ̂ + π)/2, and the inverse of E12/E13 for exact data.

    Args:
        p_prev: (N, 2) ``[x, z]`` in frame k−1, m.
        L_hat: chord length, m; scalar, (N,), or (M, 1) for M priors at once.
        theta_hat: heading change, rad (> 0 left); scalar, (N,), or (M, 1).

    Returns:
        (N, 2) predicted ``[x̂_k, ẑ_k]`` ((M, N, 2) for M priors), m.
    """
    prev = planar_points(p_prev)
    L = np.asarray(L_hat, dtype=np.float64)
    t = np.asarray(theta_hat, dtype=np.float64)
    xs = prev[:, 0] + L * np.sin(t / 2.0)  # E18
    zs = prev[:, 1] - L * np.cos(t / 2.0)
    c, s = np.cos(t), np.sin(t)
    return np.stack(np.broadcast_arrays(c * xs + s * zs, -s * xs + c * zs), axis=-1)


def integrate_poses(theta12: ArrayLike, L: ArrayLike) -> FloatArray:
    """World poses from per-frame motions (E15), starting at the origin.

    ``Θ_k = Θ_{k-1} + θ12,k``; ``X_k = X_{k-1} − L_k sin(Θ_{k-1} + θ12,k/2)``;
    ``Z_k = Z_{k-1} + L_k cos(Θ_{k-1} + θ12,k/2)``. The world frame is the first
    camera frame (X right, Z forward). A NaN step makes every later pose NaN:
    substitute the prior for frames without a solution before integrating.

    Args:
        theta12: (n,) heading change per frame, rad.
        L: (n,) chord length per frame, m.

    Returns:
        (n + 1, 3) ``[Θ, X, Z]`` in rad, m, m; row 0 is ``[0, 0, 0]``.
    """
    dth = np.asarray(theta12, dtype=np.float64).reshape(-1)
    dl = np.asarray(L, dtype=np.float64).reshape(-1)
    heading = np.concatenate([[0.0], np.cumsum(dth)])  # E15
    mid = heading[:-1] + dth / 2.0
    x = np.concatenate([[0.0], np.cumsum(-dl * np.sin(mid))])
    z = np.concatenate([[0.0], np.cumsum(dl * np.cos(mid))])
    return np.stack([heading, x, z], axis=1)


def pose_steps(poses: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Per-frame motions of world poses: the inverse of :func:`integrate_poses` (E15).

    ``θ12,k = Θ_k − Θ_{k−1}``; ``L_k`` the displacement projected on the mid-heading
    direction ``(−sin m, cos m)``, ``m = Θ_{k−1} + θ12,k/2`` (signed, the 1-pt model's
    chord; a sideways part, which the model has no room for, is dropped rather than
    added to the length as ``|Δp|`` would).

    Args:
        poses: (n + 1, 3) ``[Θ, X, Z]`` in rad, m, m; Θ unwrapped.

    Returns:
        L (n,) m and θ12 (n,) rad.
    """
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    dth = np.diff(p[:, 0])
    mid = p[:-1, 0] + dth / 2.0
    d = np.diff(p[:, 1:3], axis=0)
    return -d[:, 0] * np.sin(mid) + d[:, 1] * np.cos(mid), dth
