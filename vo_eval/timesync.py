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
    k_max = round(max_offset_s / step_s)
    margin = k_max + math.ceil(w / step_s)
    grid = vt[0] + step_s * np.arange(-margin, math.floor((vt[-1] - vt[0]) / step_s) + margin + 1)
    x, mx = _rate(vt, vh, grid, w, max(4.0 * dt_vo, w))
    y, my = _rate(gt, gy, grid, w, max(4.0 * dt_gt, w))
    if not mx.any():
        return _unreliable(f"the VO is shorter than the {w:.3f} s rate window")
    if not my.any():
        return _unreliable("the ground truth does not overlap the VO within ±max_offset_s")
    for rate, ok, what in ((x, mx, "VO heading"), (y, my, "ground-truth yaw")):
        if float(np.std(rate[ok])) < MIN_RATE_STD_RAD_S:
            return _unreliable(f"no rotation in the {what}: its rate is constant")
    x = np.where(mx, x - x[mx].mean(), 0.0)  # centred: less cancellation in the sums below
    y = np.where(my, y - y[my].mean(), 0.0)
    fx, fy = mx.astype(np.float64), my.astype(np.float64)

    # Sums over the overlap at every shift k (pairs x[i], y[i - k], i.e. the ground
    # truth moved later by k steps), as cross-correlations of the masked signals.
    lags = signal.correlation_lags(grid.shape[0], grid.shape[0])
    sel = np.abs(lags) <= k_max
    lags = lags[sel]

    def corr(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(signal.correlate(a, b, method="fft")[sel], np.float64)

    n = np.rint(corr(fx, fy))
    sx, sy = corr(x, fy), corr(fx, y)
    with np.errstate(divide="ignore", invalid="ignore"):
        cov = corr(x, y) - sx * sy / n
        var_x = corr(x * x, fy) - sx * sx / n
        var_y = corr(fx, y * y) - sy * sy / n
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
