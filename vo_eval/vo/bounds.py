"""Error bounds of the 1-pt solution: correct matches (E23–E27), incorrect matches (E28–E42).

Planar points are ``(N, 2)`` ``[x, z]`` in the level base frame, m; location
errors ``(N, 2)`` ``[dx, dz]`` are maximum (≈3σ) bounds, m. Angles in rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vo_eval.vo.kinematics import OnePointSolution, planar_points, solve_one_point

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CorrectMatchBounds:
    """First-order error bounds of per-match solutions from feature location errors.

    Attributes:
        d_theta1: (N,) bound on θ1 (E23), rad.
        d_L_m: (N,) bound on L (E24), m.
        d_theta12: (N,) bound on θ12 = 2 dθ1 (E25), rad.
    """

    d_theta1: FloatArray
    d_L_m: FloatArray
    d_theta12: FloatArray


@dataclass(frozen=True)
class IncorrectMatchBounds:
    """Bounds on the error of a match declared with the wrong feature inside the region.

    Attributes:
        eL_e32: (N,) ``2|csc θ1|(|sin θ12| ε_x + |cos θ12| ε_z)`` (E32), m.
        eL_max_e34: (N,) small-angle form ``2(|θ12| ε_x + ε_z)`` (E34), m.
        etheta_e35: (N,) E35 ``2|u1v2 − u2v1|/(u1v1 + u2v2)`` maximised over the
            region (E31 box corners), rad.
        etheta_e39: (N,) E39, rad.
        etheta_max_e42: (N,) ``2 ε_x/|z_k|`` (E42), rad.
    """

    eL_e32: FloatArray
    eL_max_e34: FloatArray
    etheta_e35: FloatArray
    etheta_e39: FloatArray
    etheta_max_e42: FloatArray


def _l_jacobian(
    prev: FloatArray, cur: FloatArray, valid: NDArray[np.bool_]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``∂L/∂(x_{k-1}, z_{k-1}, x_k, z_k)`` of E12 ∘ E13 (see :func:`correct_match_bounds`)."""
    x1, z1 = cur[:, 0], cur[:, 1]
    a = prev[:, 0] - x1
    b = prev[:, 1] + z1
    rho = np.sqrt(np.where(valid, a**2 + b**2, np.nan))
    s1, c1 = b / rho, a / rho  # sin θ1, cos θ1 of E13
    h = -2.0 * (c1 * z1 + s1 * x1)  # ∂L/∂θ1 at fixed ρ, x_k, z_k
    return c1 - h * s1 / rho, s1 + h * c1 / rho, c1 + h * s1 / rho, -s1 + h * c1 / rho


def correct_match_bounds(
    p_prev: ArrayLike,
    p_cur: ArrayLike,
    err_prev: ArrayLike,
    err_cur: ArrayLike,
    solution: OnePointSolution,
) -> CorrectMatchBounds:
    """Per-match bounds dθ1, dL, dθ12 from E4 applied to E12/E13 (E23, E24, E25).

    With ``a = x_{k-1} − x_k``, ``b = z_{k-1} + z_k``, ``ρ² = a² + b²`` and the four
    coordinate errors independent:

    - E23: ``dθ1² = (a² (dz²_{k-1} + dz²_k) + b² (dx²_{k-1} + dx²_k)) / ρ⁴``. This is
      the printed E23 with ``tan² θ1`` (the superscript was lost in print) multiplied
      through by ``a²``, which stays finite at θ1 = π/2 where ``tan θ1`` does not.
    - E24: the total derivative of E12 ∘ E13, ``dL² = Σ (∂L/∂q)² dq²`` over
      ``q ∈ {x_{k-1}, z_{k-1}, x_k, z_k}``. Written with the identity
      ``L = ρ − 2 (sin θ1 z_k − cos θ1 x_k)`` (true for any input, so the same on
      the E12 and E14 branches) and ``H = −2 (cos θ1 z_k + sin θ1 x_k)``:
      ``∂L/∂x_{k-1} = c1 − H s1/ρ``, ``∂L/∂z_{k-1} = s1 + H c1/ρ``,
      ``∂L/∂x_k = c1 + H s1/ρ``, ``∂L/∂z_k = −s1 + H c1/ρ``. The printed E24
      treats θ1 as an input independent of the coordinates and adds its two θ1
      terms in quadrature; that drops the correlation between the θ1 error and
      the z_{k-1}, x_k, z_k errors. Both agree exactly at θ12 = 0 and differ by
      O(θ12) otherwise; the derivation is implemented.
    - E25: ``dθ12 = 2 dθ1``.

    Args:
        p_prev: (N, 2) ``[x_{k-1}, z_{k-1}]``, m.
        p_cur: (N, 2) ``[x_k, z_k]``, m.
        err_prev: (N, 2) ``[dx, dz]`` of the previous-frame features, m.
        err_cur: (N, 2) ``[dx, dz]`` of the current-frame features, m.
        solution: :func:`~vo_eval.vo.kinematics.solve_one_point` of the same rows.

    Returns:
        The bounds; NaN where ``solution.valid`` is False.
    """
    prev, cur = planar_points(p_prev), planar_points(p_cur)
    e0, e1 = planar_points(err_prev), planar_points(err_cur)
    a = prev[:, 0] - cur[:, 0]
    b = prev[:, 1] + cur[:, 1]
    rho2 = np.where(solution.valid, a**2 + b**2, np.nan)
    d_theta1 = np.sqrt(  # E23
        a**2 * (e0[:, 1] ** 2 + e1[:, 1] ** 2) + b**2 * (e0[:, 0] ** 2 + e1[:, 0] ** 2)
    ) / rho2
    j_x0, j_z0, j_x1, j_z1 = _l_jacobian(prev, cur, solution.valid)
    d_L = np.sqrt(  # E24
        (j_x0 * e0[:, 0]) ** 2 + (j_z0 * e0[:, 1]) ** 2
        + (j_x1 * e1[:, 0]) ** 2 + (j_z1 * e1[:, 1]) ** 2
    )
    return CorrectMatchBounds(d_theta1=d_theta1, d_L_m=d_L, d_theta12=2.0 * d_theta1)  # E25


def accumulate_bounds(d_k: ArrayLike, fill: float | None = None) -> float:
    """Bound over n frames, ``sqrt(Σ d_k²)`` (E26 for dL, E27 for dθ12).

    A non-finite ``d_k`` is a frame without a VO bound (no matches; the prior was
    used). With ``fill=None`` such frames are left out, so the result bounds the
    VO frames only; otherwise they count as ``fill`` (e.g. δ_max or α_max, the
    prior's own error box). Empty input gives 0.

    Args:
        d_k: (n,) per-frame bounds (the mean of the frame's per-match bounds).
        fill: value for non-finite entries, or None to skip them.

    Returns:
        The accumulated bound, same unit as ``d_k``.
    """
    d = np.asarray(d_k, dtype=np.float64).reshape(-1)
    finite = np.isfinite(d)
    d = np.where(finite, d, 0.0 if fill is None else fill)
    return float(np.sqrt(np.sum(d**2)))  # E26, E27


def incorrect_match_errors(
    p_prev_i: ArrayLike, p_cur_i: ArrayLike, p_cur_j: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Exact errors of matching feature i to the wrong current feature j (E28, E29).

    Args:
        p_prev_i: (N, 2) feature i in frame k−1, m.
        p_cur_i: (N, 2) feature i in frame k (the correct match), m.
        p_cur_j: (N, 2) feature j in frame k (the declared, wrong match), m.

    Returns:
        ``(eL = |L_ii − L_ij| in m, eθ = |θ12,ii − θ12,ij| in rad)``, each (N,).
    """
    ii = solve_one_point(p_prev_i, p_cur_i)
    ij = solve_one_point(p_prev_i, p_cur_j)
    e_l = np.abs(ii.L_m - ij.L_m)  # E28
    e_theta = np.abs(ii.theta12 - ij.theta12)  # E29
    return e_l, e_theta


def incorrect_match_bounds(
    p_prev: ArrayLike,
    p_cur: ArrayLike,
    eps_x: ArrayLike,
    eps_z: ArrayLike,
    solution: OnePointSolution,
) -> IncorrectMatchBounds:
    """Bounds on the error from an incorrect match inside the region (E31–E42).

    Both the correct and the wrong current feature lie in the region, so they
    differ by at most ``2[ε_x, ε_z]`` (E31). ``solution`` (θ1, θ12) is that of the
    match at hand, standing in for the correct one.

    E32/E34 hold θ1 fixed between the two solutions (the paper's E30). A wrong
    feature displaced by Δx also turns θ1 by ≈ Δx/(2z), which moves L by
    ≈ x Δx / z; off the optical axis this term can exceed E32's ``|sin θ12| ε_x``,
    so E32/E34 are not strict bounds there (the tests measure how often).
    E35 here is evaluated exactly over the four corners of the E31 box: both its
    numerator and denominator are affine in (Δx, Δz), and a ratio of affine
    functions with a positive denominator takes its extremes at a vertex. E39 is
    the paper's bound of E36 (denominator ``u1v1`` only); E42 its order-of-magnitude
    simplification, which drops the ``ε_z |x/z|`` and ``−ε_z`` terms and so can
    fall below the exact error.

    Args:
        p_prev: (N, 2) ``[x_{k-1}, z_{k-1}]``, m.
        p_cur: (N, 2) ``[x_k, z_k]`` of the matched feature, m.
        eps_x, eps_z: (N,) region half-extents (E22), m.
        solution: the 1-pt solution of the same rows.

    Returns:
        The bounds; NaN where ``solution.valid`` is False or a denominator is ≤ 0.
    """
    prev, cur = planar_points(p_prev), planar_points(p_cur)
    ex = np.asarray(eps_x, dtype=np.float64).reshape(-1)
    ez = np.asarray(eps_z, dtype=np.float64).reshape(-1)
    ok = solution.valid
    t1 = np.where(ok, solution.theta1, np.nan)
    t12 = np.where(ok, solution.theta12, np.nan)
    e_l32 = 2.0 / np.abs(np.sin(t1)) * (np.abs(np.sin(t12)) * ex + np.abs(np.cos(t12)) * ez)  # E32
    e_l34 = 2.0 * (np.abs(t12) * ex + ez)  # E34

    x0, z0, x1, z1 = prev[:, 0], prev[:, 1], cur[:, 0], cur[:, 1]
    a = np.where(ok, x0 - x1, np.nan)
    b = z0 + z1
    # The four E31 box corners (Δx, Δz) = (±2ε_x, ±2ε_z), one row each.
    dxj = np.array([[-1.0], [-1.0], [1.0], [1.0]]) * 2.0 * ex
    dzj = np.array([[-1.0], [1.0], [-1.0], [1.0]]) * 2.0 * ez
    cross = -b * dxj - a * dzj  # u1 v2 − u2 v1
    dot = b * (b + dzj) + a * (a - dxj)  # u1 v1 + u2 v2
    degenerate = ~ok | np.any(~(dot > 0.0), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        e35 = np.max(2.0 * np.abs(cross) / dot, axis=0, initial=-np.inf)  # E35
    e35 = np.where(degenerate, np.nan, e35)

    s = np.abs(z0) + np.abs(z1)
    xs = np.abs(x0) + np.abs(x1)
    den = s**2 - 2.0 * ez * s
    with np.errstate(divide="ignore", invalid="ignore"):
        e39 = np.where(ok & (den > 0.0), 4.0 * (ex * s + ez * xs) / den, np.nan)  # E39
        e42 = np.where(ok, 2.0 * ex / np.abs(z1), np.nan)  # E42
    return IncorrectMatchBounds(
        eL_e32=e_l32,
        eL_max_e34=e_l34,
        etheta_e35=e35,
        etheta_e39=e39,
        etheta_max_e42=e42,
    )
