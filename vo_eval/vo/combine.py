"""Combining the per-match solutions of one frame into its motion (Section VI).

Methods (:class:`~vo_eval.config.Weighting`): the unweighted mean, the paper's
error weighting (E44/E45) and inverse-variance weighting ``w = 1/d²``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vo_eval.config import Weighting

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FrameMotion:
    """The motion of one frame from its matches; NaN when there were none.

    Attributes:
        theta12_rad: heading change, rad (> 0 left).
        L_m: chord length, m.
        d_theta12_rad: the frame's heading bound, the mean of its per-match dθ12 (E27 input).
        d_L_m: the frame's distance bound, the mean of its per-match dL (E26 input).
        n_matches: number of matches with a finite solution that were combined.
        weight_fallback: the weights were undefined for L or θ12 and the
            unweighted mean was used instead.
    """

    theta12_rad: float
    L_m: float
    d_theta12_rad: float
    d_L_m: float
    n_matches: int
    weight_fallback: bool


def error_weights(d: ArrayLike) -> tuple[FloatArray, bool]:
    """The paper's weights ``w_i = (1/d_i − 1/d_max)/(1/d_min − 1/d_max)`` (E44/E45).

    The match with the largest bound gets 0, the smallest 1. They are undefined
    for fewer than two matches, all-equal bounds, or a bound that is not finite
    and positive; then all weights are 1 (the unweighted mean) and the flag is set.

    Args:
        d: (N,) per-match bounds of one coordinate (dL or dθ12).

    Returns:
        ``((N,) weights in [0, 1], fallback)``.
    """
    d_arr = np.asarray(d, dtype=np.float64).reshape(-1)
    ones = np.ones_like(d_arr)
    if d_arr.shape[0] < 2 or not np.all(np.isfinite(d_arr) & (d_arr > 0.0)):
        return ones, True
    inv = 1.0 / d_arr
    span = inv.max() - inv.min()
    if not span > 0.0:
        return ones, True
    return (inv - inv.min()) / span, False  # E44, E45


def _weights(d: FloatArray, weighting: Weighting) -> tuple[FloatArray, bool]:
    if weighting is Weighting.ERROR_WEIGHTED:
        return error_weights(d)
    if weighting is Weighting.INVERSE_VARIANCE:
        if np.all(np.isfinite(d) & (d > 0.0)):
            return (d.min() / d) ** 2, False  # ∝ 1/d², scaled so that it cannot overflow
        return np.ones_like(d), True
    return np.ones_like(d), False


def combine_matches(
    theta12: ArrayLike,
    L: ArrayLike,
    d_theta12: ArrayLike,
    d_L: ArrayLike,
    weighting: Weighting,
) -> FrameMotion:
    """Weighted mean of a frame's per-match (θ12, L), each coordinate with its own weights.

    Matches whose solution is not finite are left out. The reported bounds are
    the mean of the per-match bounds for every method (SPEC, E26). With no
    matches everything is NaN and the caller falls back to the prior.

    Args:
        theta12: (N,) per-match heading change, rad.
        L: (N,) per-match chord length, m.
        d_theta12: (N,) per-match heading bounds (E25), rad.
        d_L: (N,) per-match distance bounds (E24), m.
        weighting: the combination method.

    Returns:
        The frame's motion.
    """
    th = np.asarray(theta12, dtype=np.float64).reshape(-1)
    ln = np.asarray(L, dtype=np.float64).reshape(-1)
    dth = np.asarray(d_theta12, dtype=np.float64).reshape(-1)
    dln = np.asarray(d_L, dtype=np.float64).reshape(-1)
    keep = np.isfinite(th) & np.isfinite(ln)
    if not keep.all():
        th, ln, dth, dln = th[keep], ln[keep], dth[keep], dln[keep]
    n = int(th.shape[0])
    if n == 0:
        nan = float("nan")
        return FrameMotion(nan, nan, nan, nan, 0, False)
    w_th, fb_th = _weights(dth, weighting)
    w_ln, fb_ln = _weights(dln, weighting)
    return FrameMotion(
        theta12_rad=float(np.sum(w_th * th) / np.sum(w_th)),
        L_m=float(np.sum(w_ln * ln) / np.sum(w_ln)),
        d_theta12_rad=float(np.mean(dth)),
        d_L_m=float(np.mean(dln)),
        n_matches=n,
        weight_fallback=fb_th or fb_ln,
    )
