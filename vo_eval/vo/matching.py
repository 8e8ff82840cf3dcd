"""Motion prior error box (E19–E21), matching region (E22) and 3-D spatial matching.

Planar points are ``(N, 2)`` ``[x, z]``, 3-D features ``(N, 3)`` ``[x, y, z]``, all
in the level base frame, m. The prior ``(L̂, θ̂)`` is one per frame (m, rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vo_eval.config import MatchingConfig
from vo_eval.vo.kinematics import predict_features

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.intp]


@dataclass(frozen=True)
class Matches:
    """One-to-one matches of a frame, sorted by ``prev_idx``.

    Attributes:
        prev_idx: (K,) row of each match in the previous frame's features.
        cur_idx: (K,) row of each match in the current frame's features.
        eps_x: (K,) matching-region half-extent in x of the previous feature (E22), m.
        eps_y: (K,) vertical half-extent ``K_B dy``, m.
        eps_z: (K,) half-extent in z (E22), m.
        predicted: (K, 3) previous feature predicted in the current frame (E18), m.
        distance: (K,) 3-D distance from the prediction to the matched feature, m.
    """

    prev_idx: IndexArray
    cur_idx: IndexArray
    eps_x: FloatArray
    eps_y: FloatArray
    eps_z: FloatArray
    predicted: FloatArray
    distance: FloatArray

    def __len__(self) -> int:
        return int(self.prev_idx.shape[0])


def prior_error(
    L_m: ArrayLike, theta12_rad: ArrayLike, L_hat: ArrayLike, theta_hat: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Error of the prior ``δ = L − L̂``, ``α = θ12 − θ̂`` (E19); the box is |δ| ≤ δ_max, |α| ≤ α_max.

    Returns:
        ``(δ in m, α in rad)``, broadcast shapes of the inputs.
    """
    delta = np.asarray(L_m, dtype=np.float64) - np.asarray(L_hat, dtype=np.float64)  # E19
    alpha = np.asarray(theta12_rad, dtype=np.float64) - np.asarray(theta_hat, dtype=np.float64)
    return delta, alpha


def prior_displacement_exact(
    p_prev: ArrayLike,
    L_hat: ArrayLike,
    theta_hat: ArrayLike,
    delta: ArrayLike,
    alpha: ArrayLike,
) -> FloatArray:
    """Feature displacement ``e_f`` from a prior error: E18 at (L̂+δ, θ̂+α) minus E18 at (L̂, θ̂).

    Args:
        p_prev: (N, 2) features in frame k−1, m.
        L_hat, theta_hat: the prior, m and rad; scalar or (N,).
        delta, alpha: prior errors, m and rad; scalar, (N,), or (M, 1) for M at once.

    Returns:
        (N, 2) ``[ex, ez]`` ((M, N, 2) for M prior errors), m.
    """
    L = np.asarray(L_hat, dtype=np.float64)
    t = np.asarray(theta_hat, dtype=np.float64)
    d = np.asarray(delta, dtype=np.float64)
    a = np.asarray(alpha, dtype=np.float64)
    return predict_features(p_prev, L + d, t + a) - predict_features(p_prev, L, t)


def prior_displacement_e20_e21(
    p_hat: ArrayLike,
    L_hat: ArrayLike,
    theta_hat: ArrayLike,
    delta: ArrayLike,
    alpha: ArrayLike,
) -> FloatArray:
    """The paper's E20/E21 for ``e_f``, in terms of the *predicted current* location p̂_k.

    ``ex = cos α (L̂ sin(θ̂/2) + x̂ + (L̂+δ) sin((α−θ̂)/2))
    + sin α (L̂ cos(θ̂/2) + ẑ − (L̂+δ) cos((α−θ̂)/2)) − x̂`` and
    ``ez = −sin α (…) + cos α (…) − ẑ`` with the same brackets. The PDF's
    ``sin(α − θ / 2)`` is ambiguous; read with the fraction over ``α − θ̂`` it is
    the exact rewriting of :func:`prior_displacement_exact` (substitute
    ``p_{k-1} = R(θ̂)ᵀ p̂_k − L̂ [sin(θ̂/2), −cos(θ̂/2)]`` into E18), which the tests
    confirm to rounding. Read as ``α − θ̂/2`` it differs by
    ``(L̂+δ)·R(α)[sin(α−θ̂/2) − sin((α−θ̂)/2), cos((α−θ̂)/2) − cos(α−θ̂/2)]``,
    of order ``L̂ α / 2``: second order only when L̂ counts as small.

    Args:
        p_hat: (N, 2) predicted ``[x̂_k, ẑ_k]`` (E18 at the prior), m.
        L_hat, theta_hat: the prior, m and rad; scalar or (N,).
        delta, alpha: prior errors, m and rad; scalar, (N,), or (M, 1) for M at once.

    Returns:
        (N, 2) ``[ex, ez]`` ((M, N, 2) for M prior errors), m.
    """
    ph = np.asarray(p_hat, dtype=np.float64).reshape(-1, 2)
    L = np.asarray(L_hat, dtype=np.float64)
    t = np.asarray(theta_hat, dtype=np.float64)
    d = np.asarray(delta, dtype=np.float64)
    a = np.asarray(alpha, dtype=np.float64)
    half = (a - t) / 2.0
    bx = L * np.sin(t / 2.0) + ph[:, 0] + (L + d) * np.sin(half)
    bz = L * np.cos(t / 2.0) + ph[:, 1] - (L + d) * np.cos(half)
    ex = np.cos(a) * bx + np.sin(a) * bz - ph[:, 0]  # E20
    ez = -np.sin(a) * bx + np.cos(a) * bz - ph[:, 1]  # E21
    return np.stack(np.broadcast_arrays(ex, ez), axis=1)


def max_prior_displacement(
    p_prev: ArrayLike,
    L_hat: float,
    theta_hat: float,
    delta_max: float,
    alpha_max: float,
) -> FloatArray:
    """Largest ``|ex|, |ez|`` over the prior box ``|δ| ≤ δ_max, |α| ≤ α_max`` (E19–E21, exact).

    ``e_f = f(α) + δ g(α)`` with ``f(0) = 0`` and ``g = −[sin, cos]((θ̂+α)/2)``, so
    for each α the worst δ is ±δ_max: ``max |e| = max_α |f(α)| + δ_max |g(α)|``.
    ``|g|`` is ≈ |linear| in α, hence convex. ``f ≈ c1 α + c2 α²`` vanishes at 0; its
    modulus is convex unless its second root lies inside the box (only ``ez`` near
    ``x̂ = 0``), and then the bump between the roots, ``c1²/4|c2| ≤ |c1| α_max/2``, is
    below the far end, ``|c1| α_max + |c2| α_max²``. So the corners give the maximum up
    to cubic terms (``≲ |p| α_max³/6 + δ_max α_max |θ̂|``, ≈ 10 µm at 2 m, 0.03 rad); the
    edge midpoints ``α = 0`` are added for the case where ``|f|`` is negligible.

    Args:
        p_prev: (N, 2) features in frame k−1, m.
        L_hat, theta_hat: the prior, m and rad.
        delta_max, alpha_max: half-widths of the prior box, m and rad.

    Returns:
        (N, 2) ``[ex_max, ez_max]`` ≥ 0, m.
    """
    prev = np.asarray(p_prev, dtype=np.float64).reshape(-1, 2)
    # E19 box corners and the α = 0 edge midpoints, all six at once.
    delta = np.repeat([-delta_max, delta_max], 3)[:, None]
    alpha = np.tile([-alpha_max, 0.0, alpha_max], 2)[:, None]
    disp = prior_displacement_exact(prev, L_hat, theta_hat, delta, alpha)
    out: FloatArray = np.abs(disp).max(axis=0)
    return out


def matching_region(err_m: ArrayLike, disp_max_m: ArrayLike, k_b: float) -> FloatArray:
    """Half-extents of the matching region (E22).

    ``ε_x = K_B (dx + ex_max)``, ``ε_z = K_B (dz + ez_max)``, and the vertical
    ``ε_y = K_B dy``.

    Args:
        err_m: (N, 3) location errors ``[dx, dy, dz]`` of the previous features, m.
        disp_max_m: (N, 2) ``[ex_max, ez_max]`` from :func:`max_prior_displacement`, m.
        k_b: region scale ``K_B``.

    Returns:
        (N, 3) ``[ε_x, ε_y, ε_z]``, m.
    """
    err = np.asarray(err_m, dtype=np.float64).reshape(-1, 3)
    disp = np.asarray(disp_max_m, dtype=np.float64).reshape(-1, 2)
    eps_x = k_b * (err[:, 0] + disp[:, 0])  # E22
    eps_z = k_b * (err[:, 2] + disp[:, 1])
    eps_y = k_b * err[:, 1]
    return np.stack([eps_x, eps_y, eps_z], axis=1)


def _greedy_one_to_one(
    rows: IndexArray, cols: IndexArray, key: NDArray[np.int64], n_rows: int, n_cols: int
) -> NDArray[np.bool_]:
    """Select candidate pairs as a greedy pass in ascending ``key`` would (keys unique).

    A pair whose key is the smallest still available in both its row and its column
    is taken by the greedy pass (nothing before it can claim its row or column), and
    the greedy's first pick always is such a pair. Taking all of them at once and
    repeating gives the greedy result in vectorised rounds: typically a handful, at
    worst one per link of the longest chain of conflicting pairs.
    """
    chosen = np.zeros(rows.shape[0], dtype=bool)
    active = np.ones(rows.shape[0], dtype=bool)
    sentinel = np.iinfo(np.int64).max
    while active.any():
        row_min = np.full(n_rows, sentinel, dtype=np.int64)
        col_min = np.full(n_cols, sentinel, dtype=np.int64)
        np.minimum.at(row_min, rows[active], key[active])
        np.minimum.at(col_min, cols[active], key[active])
        win = active & (key == row_min[rows]) & (key == col_min[cols])
        chosen |= win
        row_taken = np.zeros(n_rows, dtype=bool)
        col_taken = np.zeros(n_cols, dtype=bool)
        row_taken[rows[win]] = True
        col_taken[cols[win]] = True
        active &= ~(row_taken[rows] | col_taken[cols])
    return chosen


def _candidates(
    pred: FloatArray, eps: FloatArray, cur: FloatArray
) -> tuple[IndexArray, IndexArray]:
    """Pairs (previous, current) with the current feature inside the previous one's box.

    A k-d tree in the max-norm returns the pairs within the largest half-extent on each
    axis (coordinates in units of it: the ball is the box that holds every region); the
    per-feature box then filters them exactly. Sorted by previous, then current index.
    """
    good_p = np.flatnonzero(np.all(np.isfinite(pred), axis=1) & np.all(np.isfinite(eps), axis=1))
    good_c = np.flatnonzero(np.all(np.isfinite(cur), axis=1))
    empty = np.zeros(0, dtype=np.intp)
    if good_p.size == 0 or good_c.size == 0:
        return empty, empty
    from scipy.spatial import cKDTree  # here: app.executors.HEAVY_MODULES

    reach = np.max(eps[good_p], axis=0)
    unit = np.where(reach > 0.0, reach, 1.0)
    pred_u, cur_u = pred[good_p] / unit, cur[good_c] / unit
    # A pair inside its box is within 1 in these units up to the rounding of the scaling,
    # a few ulps of the largest coordinate: the margin keeps every such pair.
    largest = max(float(np.max(np.abs(pred_u))), float(np.max(np.abs(cur_u))))
    margin = 1e-9 + 4.0 * float(np.finfo(np.float64).eps) * largest
    pairs = cKDTree(pred_u).sparse_distance_matrix(
        cKDTree(cur_u), 1.0 + margin, p=np.inf, output_type="ndarray"
    )
    rows = good_p[pairs["i"]]
    cols = good_c[pairs["j"]]
    # The box test axis by axis, the vertical first: without a prior-box term (E22) it
    # is usually the narrowest.
    for axis in (1, 0, 2):
        inside = np.abs(cur[cols, axis] - pred[rows, axis]) <= eps[rows, axis]
        rows, cols = rows[inside], cols[inside]
    order = np.lexsort((cols, rows))
    return rows[order].astype(np.intp), cols[order].astype(np.intp)


def predicted_regions(
    prev_xyz: ArrayLike,
    prev_err: ArrayLike,
    L_hat: float,
    theta_hat: float,
    cfg: MatchingConfig,
) -> tuple[FloatArray, FloatArray]:
    """Each previous feature predicted in the current frame and its matching region.

    x, z by E18, y unchanged (the rotation is about y); the half-extents by E22 over the
    prior box (E19–E21).

    Args:
        prev_xyz: (N, 3) features of frame k−1, m.
        prev_err: (N, 3) their location errors ``[dx, dy, dz]``, m.
        L_hat, theta_hat: the motion prior of the frame, m and rad.
        cfg: ``k_b``, ``delta_max_m``, ``alpha_max_rad``.

    Returns:
        ``((N, 3) predictions, (N, 3) [ε_x, ε_y, ε_z])``, m.
    """
    prev = np.asarray(prev_xyz, dtype=np.float64).reshape(-1, 3)
    prev_xz = prev[:, [0, 2]]
    pred_xz = predict_features(prev_xz, L_hat, theta_hat)  # E18
    pred = np.stack([pred_xz[:, 0], prev[:, 1], pred_xz[:, 1]], axis=1)
    disp = max_prior_displacement(prev_xz, L_hat, theta_hat, cfg.delta_max_m, cfg.alpha_max_rad)
    return pred, matching_region(prev_err, disp, cfg.k_b)  # E22


def gate_tracks(pred: ArrayLike, eps: ArrayLike, tracked_xyz: ArrayLike) -> Matches:
    """Tracked correspondences kept where the tracked point lies in its feature's region.

    Row i of ``tracked_xyz`` is where feature i of frame k−1 was tracked to in frame k
    (NaN: lost); it is a match when ``|Δx| ≤ ε_x``, ``|Δy| ≤ ε_y``, ``|Δz| ≤ ε_z`` around
    the prediction, the same region that admits candidates in :func:`match_features`.
    Each previous feature has one track, so the matches are one-to-one by construction
    (two tracks that converge on the same spot both count).

    Args:
        pred, eps: from :func:`predicted_regions`, (N, 3) each, m.
        tracked_xyz: (N, 3) tracked features in frame k, m.

    Returns:
        The matches, ``prev_idx == cur_idx`` (rows of the tracked features).
    """
    p = np.asarray(pred, dtype=np.float64).reshape(-1, 3)
    e = np.asarray(eps, dtype=np.float64).reshape(-1, 3)
    cur = np.asarray(tracked_xyz, dtype=np.float64).reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        inside = np.all(np.abs(cur - p) <= e, axis=1)  # NaN compares False: lost tracks
    rows = np.flatnonzero(inside).astype(np.intp)
    return Matches(
        prev_idx=rows,
        cur_idx=rows,
        eps_x=e[rows, 0],
        eps_y=e[rows, 1],
        eps_z=e[rows, 2],
        predicted=p[rows],
        distance=np.linalg.norm(cur[rows] - p[rows], axis=1),
    )


def match_features(
    prev_xyz: ArrayLike,
    prev_err: ArrayLike,
    cur_xyz: ArrayLike,
    L_hat: float,
    theta_hat: float,
    cfg: MatchingConfig,
) -> Matches:
    """3-D spatial matching of Section IV-C: prediction (E18), region (E22), nearest, one-to-one.

    Each previous feature is predicted in the current frame (x, z by E18; y
    unchanged, the rotation is about y). A current feature is a candidate if
    ``|Δx| ≤ ε_x``, ``|Δy| ≤ ε_y`` and ``|Δz| ≤ ε_z`` around the prediction.
    Candidates are resolved by one greedy pass over all candidate pairs in
    ascending 3-D distance to the prediction, ties broken by the lower previous
    index, then the lower current index: each previous feature gets its nearest
    candidate not already taken by a closer pair, and each current feature serves
    at most one previous feature. Features with NaN coordinates or errors match
    nothing. Candidates come from a k-d tree query, so memory and time grow with the
    number of pairs inside the regions, not with N·M.

    Args:
        prev_xyz: (N, 3) features of frame k−1, m.
        prev_err: (N, 3) their location errors ``[dx, dy, dz]`` (E5, E6, E2), m.
        cur_xyz: (M, 3) features of frame k, m.
        L_hat, theta_hat: the motion prior of the frame, m and rad.
        cfg: ``k_b``, ``delta_max_m``, ``alpha_max_rad``.

    Returns:
        The matches, sorted by ``prev_idx``.
    """
    cur = np.asarray(cur_xyz, dtype=np.float64).reshape(-1, 3)
    pred, eps = predicted_regions(prev_xyz, prev_err, L_hat, theta_hat, cfg)
    rows, cols = _candidates(pred, eps, cur)
    dist = np.linalg.norm(cur[cols] - pred[rows], axis=1)
    order = np.lexsort((cols, rows, dist))  # distance, then prev index, then cur index
    key = np.empty(order.shape[0], dtype=np.int64)
    key[order] = np.arange(order.shape[0], dtype=np.int64)
    chosen = _greedy_one_to_one(rows, cols, key, pred.shape[0], cur.shape[0])
    rows, cols, dist = rows[chosen], cols[chosen], dist[chosen]  # np.nonzero: sorted by row
    return Matches(
        prev_idx=rows.astype(np.intp),
        cur_idx=cols.astype(np.intp),
        eps_x=eps[rows, 0],
        eps_y=eps[rows, 1],
        eps_z=eps[rows, 2],
        predicted=pred[rows],
        distance=dist,
    )
