"""The clock offset between the ground truth (mocap) and the camera, from their yaw rates.

The VO and the ground truth see the same turns, the ground truth stamped by the mocap's
clock. Both headings are resampled on one uniform grid and differentiated over a
common window; the offset is the shift of the ground truth that maximises the
normalised cross-correlation of the two yaw rates (Pearson's r over the samples both
cover at that shift), refined to below the grid step by a parabola through the peak
and its two neighbours.

Sign: ``offset_s`` is to be ADDED to the ground-truth stamps, the convention of
``evaluation.time_offset_s``: a pose stamped t by the mocap was taken at camera time
t + offset_s. A simulator trial whose mocap clock runs ``groundtruth.time_offset_s``
ahead of the camera thus gives ``offset_s ≈ -groundtruth.time_offset_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

# A yaw rate whose standard deviation is below this is flat (the robot does not turn,
# or the signal is synthetic and constant): its correlation is undefined. Real sensors'
# rate noise alone is orders of magnitude above it.
MIN_RATE_STD_RAD_S = 1e-4
# Shifts at which the two signals share fewer than this fraction of the samples they
# share at best are not scored: a short overlap at the ends of the search range can
# correlate by chance.
_MIN_OVERLAP_FRACTION = 0.5
# Grid samples per block of the correlation (memory ~ a few MB whatever the trial length).
_BLOCK = 1 << 15

_Rate = tuple[NDArray[np.float64], NDArray[np.bool_]]


@dataclass(frozen=True)
class OffsetEstimate:
    """An estimated clock offset.

    Attributes:
        offset_s: seconds to ADD to the ground-truth stamps (``evaluation.time_offset_s``);
            NaN when nothing could be scored.
        correlation: the peak normalised cross-correlation of the yaw rates, in [-1, 1];
            NaN when either signal does not rotate or they do not overlap.
        n_samples: grid samples both rate signals cover at the peak shift.
        reliable: safe to apply: both signals rotate, the correlation is at least
            ``min_correlation`` and the peak lies inside ±``max_offset_s``.
        reason: why the estimate is not reliable ("" when it is).
    """

    offset_s: float
    correlation: float
    n_samples: int
    reliable: bool
    reason: str = ""


def _samples(
    stamps_ns: ArrayLike, angle_rad: ArrayLike, what: str
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Finite samples in stamp order (of repeated stamps the first is kept)."""
    t = np.asarray(stamps_ns, np.int64)
    a = np.asarray(angle_rad, np.float64)
    if t.ndim != 1 or a.shape != t.shape:
        raise ValueError(f"{what}: stamps {t.shape} and angles {a.shape} must both be (n,)")
    good = np.isfinite(a)
    t, a = t[good], a[good]
    order = np.argsort(t, kind="stable")
    t, a = t[order], a[order]
    keep = np.ones(t.shape[0], bool)
    keep[1:] = np.diff(t) > 0
    return t[keep], a[keep]


def _median_step_s(t_s: NDArray[np.float64]) -> float:
    return float(np.median(np.diff(t_s)))


def _rate(
    t_s: NDArray[np.float64],
    angle_rad: NDArray[np.float64],
    grid_s: NDArray[np.float64],
    window_s: float,
    max_gap_s: float,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Yaw rate ``(ψ(t + w/2) − ψ(t − w/2)) / w`` of the linearly interpolated angle on
    ``grid_s``, and where it is defined: the window inside the samples' span and free
    of gaps longer than ``max_gap_s`` (interpolation across a dropout invents a rate)."""
    lo, hi = grid_s - window_s / 2, grid_s + window_s / 2
    rate = (np.interp(hi, t_s, angle_rad) - np.interp(lo, t_s, angle_rad)) / window_s
    gaps = np.concatenate([[0], np.cumsum(np.diff(t_s) > max_gap_s)])
    first = np.clip(np.searchsorted(t_s, lo, side="right") - 1, 0, t_s.shape[0] - 1)
    last = np.clip(np.searchsorted(t_s, hi, side="left"), 0, t_s.shape[0] - 1)
    ok = (lo >= t_s[0]) & (hi <= t_s[-1]) & (gaps[last] == gaps[first])
    return np.where(ok, rate, 0.0), ok


def _unreliable(
    reason: str, offset_s: float = math.nan, corr: float = math.nan, n: int = 0
) -> OffsetEstimate:
    return OffsetEstimate(offset_s, corr, n, False, reason)


def estimate_time_offset(
    vo_stamps_ns: ArrayLike,
    vo_heading_rad: ArrayLike,
    gt_stamps_ns: ArrayLike,
    gt_yaw_rad: ArrayLike,
    max_offset_s: float = 0.5,
    step_s: float = 0.001,
    *,
    window_s: float | None = None,
    min_correlation: float = 0.5,
) -> OffsetEstimate:
    """The offset to add to the ground-truth stamps that best aligns the yaw rates.

    Args:
        vo_stamps_ns: (n,) int ns, the VO's frame stamps (camera clock).
        vo_heading_rad: (n,) the cumulative VO heading Θ (E15), counter-clockwise seen
            from above positive, like the ground truth's yaw.
        gt_stamps_ns: (m,) int ns, ground-truth stamps (mocap clock).
        gt_yaw_rad: (m,) the ground truth's unwrapped yaw (``PlanarTrack.yaw_rad``).
        max_offset_s: search ±this, s.
        step_s: grid step and shift resolution before the parabola refinement, s.
        window_s: differentiation window, s; default twice the coarser median sample
            spacing of the two signals (~67 ms for a 30 Hz camera), which averages the
            rate over the same span in both.
        min_correlation: below this peak correlation the estimate is not reliable.

    Returns:
        The estimate; check ``reliable`` before applying ``offset_s``. Cost: a few FFTs
        over ``(VO span + 2 max_offset_s) / step_s`` samples (~0.2 s for 10 min at 1 ms).

    Raises:
        ValueError: arrays of mismatched shapes, or a non-positive ``step_s``,
            ``max_offset_s`` or ``window_s``.
    """
    if not step_s > 0 or not max_offset_s >= step_s:
        raise ValueError(f"need 0 < step_s <= max_offset_s, got {step_s!r}, {max_offset_s!r}")
    if window_s is not None and not window_s > 0:
        raise ValueError(f"window_s must be positive, got {window_s!r}")
    vt_ns, vh = _samples(vo_stamps_ns, vo_heading_rad, "VO")
    gt_ns, gy = _samples(gt_stamps_ns, gt_yaw_rad, "ground truth")
    if vt_ns.shape[0] < 3 or gt_ns.shape[0] < 3:
        return _unreliable(f"too few samples: {vt_ns.shape[0]} VO, {gt_ns.shape[0]} ground truth")
    # seconds from the first frame: int ns subtracted first, so no precision is lost
    vt = (vt_ns - vt_ns[0]).astype(np.float64) / 1e9
    gt = (gt_ns - vt_ns[0]).astype(np.float64) / 1e9
    dt_vo, dt_gt = _median_step_s(vt), _median_step_s(gt)
    w = window_s if window_s is not None else 2.0 * max(dt_vo, dt_gt, step_s)

    # One grid for both: the VO span, widened by the search range for the ground truth.
    # It is walked in blocks so that memory stays bounded however long the trial is.
    k_max = round(max_offset_s / step_s)
    margin = k_max + math.ceil(w / step_s)
    n_grid = math.floor((vt[-1] - vt[0]) / step_s) + 2 * margin + 1

    signals = ((vt, vh, max(4.0 * dt_vo, w)), (gt, gy, max(4.0 * dt_gt, w)))

    def rate(which: int, j0: int, j1: int) -> _Rate:
        """One signal's rate on grid samples j0 ≤ j < j1 (zero outside the grid)."""
        lo, hi = max(j0, 0), min(j1, n_grid)
        t, a, max_gap = signals[which]
        grid = vt[0] + step_s * np.arange(lo - margin, hi - margin)
        values, ok = _rate(t, a, grid, w, max_gap)
        pad = (lo - j0, j1 - hi)
        return np.pad(values, pad), np.pad(ok, pad)

    # Pass 1: where each rate is defined, its mean and its spread.
    moments = np.zeros((2, 3))  # per signal: count, sum, sum of squares
    for j0 in range(0, n_grid, _BLOCK):
        for which, row in enumerate(moments):
            values, ok = rate(which, j0, min(j0 + _BLOCK, n_grid))
            row += (np.count_nonzero(ok), values[ok].sum(), np.square(values[ok]).sum())
    if moments[0, 0] == 0:
        return _unreliable(f"the VO is shorter than the {w:.3f} s rate window")
    if moments[1, 0] == 0:
        return _unreliable("the ground truth does not overlap the VO within ±max_offset_s")
    mean = moments[:, 1] / moments[:, 0]
    spread = np.sqrt(np.maximum(moments[:, 2] / moments[:, 0] - mean**2, 0.0))
    for std, what in zip(spread, ("VO heading", "ground-truth yaw"), strict=True):
        if std < MIN_RATE_STD_RAD_S:
            return _unreliable(f"no rotation in the {what}: its rate is constant")

    # Pass 2: sums over the overlap at every shift k in [-k_max, k_max] (pairs x[i],
    # y[i - k], i.e. the ground truth moved later by k steps), block by block: the
    # VO's samples of a block meet the ground truth's over the block widened by k_max.
    # The rates are computed again here rather than kept from pass 1: that would hold
    # whole-grid arrays, and recomputing costs less than the correlations.
    lags = np.arange(-k_max, k_max + 1)
    sums = np.zeros((6, lags.shape[0]))
    for j0 in range(0, n_grid, _BLOCK):
        j1 = min(j0 + _BLOCK, n_grid)
        x, mx = rate(0, j0, j1)
        y, my = rate(1, j0 - k_max, j1 + k_max)
        x = np.where(mx, x - mean[0], 0.0)  # centred: less cancellation in the sums below
        y = np.where(my, y - mean[1], 0.0)
        fx, fy = mx.astype(np.float64), my.astype(np.float64)
        pairs = ((fx, fy), (x, fy), (fx, y), (x, y), (x * x, fy), (fx, y * y))
        for total, (a, b) in zip(sums, pairs, strict=True):
            # correlate(b, a, "valid")[j] = Σ_i a[i] b[i + j]: lag k = k_max − j
            total += signal.correlate(b, a, mode="valid", method="fft")[::-1]
    n = np.rint(sums[0])
    sx, sy, sxy, sxx, syy = sums[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        cov = sxy - sx * sy / n
        var_x = sxx - sx * sx / n
        var_y = syy - sy * sy / n
        r = cov / np.sqrt(var_x * var_y)
    floor = n * MIN_RATE_STD_RAD_S**2
    scored = (n >= _MIN_OVERLAP_FRACTION * n.max()) & (var_x > floor) & (var_y > floor)
    r = np.where(scored & np.isfinite(r), r, np.nan)
    if not np.isfinite(r).any():
        return _unreliable("the signals do not overlap in time within ±max_offset_s")
    i = int(np.nanargmax(r))
    peak = float(r[i])
    frac = 0.0
    edge = i == 0 or i == r.shape[0] - 1 or not (np.isfinite(r[i - 1]) and np.isfinite(r[i + 1]))
    if not edge:
        curvature = r[i - 1] - 2.0 * r[i] + r[i + 1]
        if curvature < 0:
            frac = float(np.clip(0.5 * (r[i - 1] - r[i + 1]) / curvature, -0.5, 0.5))
    offset = (int(lags[i]) + frac) * step_s
    count = int(n[i])
    if edge:
        return _unreliable(
            f"the correlation peaks at the end of the search range ({offset:+.3f} s): "
            f"widen max_offset_s = {max_offset_s!r}",
            offset,
            peak,
            count,
        )
    if peak < min_correlation:
        return _unreliable(
            f"weak yaw-rate correlation {peak:.2f} < {min_correlation:g}: too little "
            f"rotation, or the VO heading and the ground-truth yaw disagree",
            offset,
            peak,
            count,
        )
    return OffsetEstimate(offset, peak, count, True)
