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
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vo_eval.eval.filters import correlate_valid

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
# The coarsest sampling whose rate is correlated, s: a signal sampled more sparsely has
# no yaw rate to speak of (its rate window and gaps are taken as this spacing's).
_MAX_STEP_S = 1.0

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


@dataclass(frozen=True)
class _Signal:
    """One heading signal on the common time base.

    Attributes:
        t_s: (n,) increasing sample times, s from the first VO frame.
        angle_rad: (n,) unwrapped heading at those times, rad.
        max_gap_s: a rate window spanning a sample gap longer than this is undefined, s.
    """

    t_s: NDArray[np.float64]
    angle_rad: NDArray[np.float64]
    max_gap_s: float


@dataclass(frozen=True)
class _Grid:
    """The uniform grid both rates are sampled on: the VO span widened by ``margin``
    samples at each end (the search range plus a rate window), walked in blocks.

    Attributes:
        start_s: time of grid sample ``margin`` (the first VO frame), s.
        step_s: sample spacing, s.
        margin: samples before the first VO frame (and after the last).
        size: number of grid samples.
        window_s: differentiation window of the rates, s.
        spans: ``(first, last)`` block numbers of the runs of blocks near a VO frame
            (within ``margin`` and a sample gap): the rest of the grid, inside a gap of the
            VO's stamps, has no VO rate and adds nothing to the correlation.
    """

    start_s: float
    step_s: float
    margin: int
    size: int
    window_s: float
    spans: tuple[tuple[int, int], ...]

    def rate(self, sig: _Signal, j0: int, j1: int) -> _Rate:
        """``sig``'s yaw rate (rad/s) and where it is defined, (j1 − j0,) each, on grid
        samples j0 ≤ j < j1 (zero and undefined outside the grid)."""
        lo, hi = max(j0, 0), min(j1, self.size)
        index = np.arange(lo - self.margin, hi - self.margin, dtype=np.float64)
        grid = self.start_s + self.step_s * index
        values, ok = _rate(sig.t_s, sig.angle_rad, grid, self.window_s, sig.max_gap_s)
        pad = (lo - j0, j1 - hi)
        return np.pad(values, pad), np.pad(ok, pad)

    def blocks(self) -> Iterator[tuple[int, int]]:
        """``(j0, j1)`` of consecutive blocks of at most :data:`_BLOCK` samples, those of
        ``spans`` only (one frame stamped decades from the others leaves a grid of 10^12
        samples, nearly all of them in the gap)."""
        for first, last in self.spans:
            for b in range(first, last + 1):
                yield b * _BLOCK, min((b + 1) * _BLOCK, self.size)


def _spans(index: NDArray[np.int64], reach: int, size: int) -> tuple[tuple[int, int], ...]:
    """The runs of consecutive block numbers holding a grid sample within ``reach`` of
    one of the sorted grid indices ``index``."""
    lo = np.maximum(index - reach, 0) // _BLOCK
    hi = np.minimum(index + reach, size - 1) // _BLOCK
    cuts = np.flatnonzero(lo[1:] > hi[:-1] + 1) + 1
    starts, ends = np.r_[0, cuts], np.r_[cuts - 1, index.shape[0] - 1]
    return tuple(zip(lo[starts].tolist(), hi[ends].tolist(), strict=True))


def _check_arguments(step_s: float, max_offset_s: float, window_s: float | None) -> None:
    """ValueError unless 0 < ``step_s`` <= ``max_offset_s`` and ``window_s`` (s) is None or > 0."""
    if not step_s > 0 or not max_offset_s >= step_s:
        raise ValueError(f"need 0 < step_s <= max_offset_s, got {step_s!r}, {max_offset_s!r}")
    if window_s is not None and not window_s > 0:
        raise ValueError(f"window_s must be positive, got {window_s!r}")


def _common_grid(
    vo_ns: NDArray[np.int64],
    vo_heading_rad: NDArray[np.float64],
    gt_ns: NDArray[np.int64],
    gt_yaw_rad: NDArray[np.float64],
    max_offset_s: float,
    step_s: float,
    window_s: float | None,
) -> tuple[_Grid, _Signal, _Signal]:
    """Both signals in seconds from the first VO frame, and the grid covering the VO
    span ±(``max_offset_s`` + a rate window).

    Args:
        vo_ns, gt_ns: (n,), (m,) increasing stamps, int ns (:func:`_samples`).
        vo_heading_rad, gt_yaw_rad: (n,), (m,) headings, rad.
        window_s: the rate window, s; None: twice the coarser median sample spacing.

    Returns:
        ``(grid, vo, gt)``; a signal's ``max_gap_s`` is four of its median spacings, at
        least the window.
    """
    # seconds from the first frame: int ns subtracted first, so no precision is lost
    vt = (vo_ns - vo_ns[0]).astype(np.float64) / 1e9
    gt = (gt_ns - vo_ns[0]).astype(np.float64) / 1e9
    # A stray stamp (a frame at 0) is most of the steps of a short trial: its median
    # step would widen the rate window and the gaps to the whole span (10^12 samples).
    dt_vo = min(_median_step_s(vt), _MAX_STEP_S)
    dt_gt = min(_median_step_s(gt), _MAX_STEP_S)
    w = window_s if window_s is not None else 2.0 * max(dt_vo, dt_gt, step_s)
    k_max = round(max_offset_s / step_s)
    margin = k_max + math.ceil(w / step_s)
    size = math.floor((vt[-1] - vt[0]) / step_s) + 2 * margin + 1
    vo_gap_s = max(4.0 * dt_vo, w)
    index = margin + np.floor((vt - vt[0]) / step_s).astype(np.int64)
    spans = _spans(index, margin + math.ceil(vo_gap_s / step_s) + 1, size)
    return (
        _Grid(float(vt[0]), step_s, margin, size, w, spans),
        _Signal(vt, vo_heading_rad, vo_gap_s),
        _Signal(gt, gt_yaw_rad, max(4.0 * dt_gt, w)),
    )


def _rate_moments(grid: _Grid, vo: _Signal, gt: _Signal) -> NDArray[np.float64]:
    """Pass 1: (2, 3) per signal (VO, ground truth) the count of grid samples where its
    rate is defined, and the sum and sum of squares of the rate there (rad/s, rad²/s²)."""
    moments = np.zeros((2, 3))
    for j0, j1 in grid.blocks():
        for sig, row in zip((vo, gt), moments, strict=True):
            values, ok = grid.rate(sig, j0, j1)
            row += (np.count_nonzero(ok), values[ok].sum(), np.square(values[ok]).sum())
    return moments


def _lagged_sums(
    grid: _Grid, vo: _Signal, gt: _Signal, mean: NDArray[np.float64], k_max: int
) -> NDArray[np.float64]:
    """Pass 2: (6, 2 k_max + 1) sums over the overlap at every shift k in [-k_max, k_max]
    (pairs x[i], y[i − k], i.e. the ground truth moved later by k steps) of
    ``1, x, y, x y, x², y²`` with x, y the rates centred on ``mean`` (2,), rad/s.

    Block by block: the VO's samples of a block meet the ground truth's over the block
    widened by k_max. The rates are computed again here rather than kept from pass 1:
    that would hold whole-grid arrays, and recomputing costs less than the correlations.
    """
    sums = np.zeros((6, 2 * k_max + 1))
    for j0, j1 in grid.blocks():
        x, mx = grid.rate(vo, j0, j1)
        y, my = grid.rate(gt, j0 - k_max, j1 + k_max)
        x = np.where(mx, x - mean[0], 0.0)  # centred: less cancellation in the sums below
        y = np.where(my, y - mean[1], 0.0)
        fx, fy = mx.astype(np.float64), my.astype(np.float64)
        # (fx, fy), (x, fy), (fx, y), (x, y), (x², fy), (fx, y²): the sums' order above
        pairs = ((0, 0), (1, 0), (0, 1), (1, 1), (2, 0), (0, 2))
        lagged = correlate_valid((fx, x, x * x), (fy, y, y * y), pairs)
        for total, c in zip(sums, lagged, strict=True):
            total += c[::-1]  # c[j] = Σ_i a[i] b[i + j]: lag k = k_max − j
    return sums


def _correlation(sums: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Pearson's r per lag from :func:`_lagged_sums`, and the overlap counts n (both
    (L,)); r is NaN where the overlap is short or either rate is flat over it."""
    n = np.rint(sums[0])
    sx, sy, sxy, sxx, syy = sums[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        cov = sxy - sx * sy / n
        var_x = sxx - sx * sx / n
        var_y = syy - sy * sy / n
        r = cov / np.sqrt(var_x * var_y)
    floor = n * MIN_RATE_STD_RAD_S**2
    scored = (n >= _MIN_OVERLAP_FRACTION * n.max()) & (var_x > floor) & (var_y > floor)
    return np.where(scored & np.isfinite(r), r, np.nan), n


def _refine_peak(r: NDArray[np.float64]) -> tuple[int, float, bool]:
    """The peak of r (L,) with at least one finite value: ``(index, fraction, edge)``.

    ``fraction`` in [-0.5, 0.5] lag steps is the vertex of the parabola through the
    peak and its neighbours (0 when it does not open downwards); ``edge`` is True when
    the peak has no finite neighbour on one side (and then ``fraction`` is 0).
    """
    i = int(np.nanargmax(r))
    edge = i == 0 or i == r.shape[0] - 1 or not (np.isfinite(r[i - 1]) and np.isfinite(r[i + 1]))
    frac = 0.0
    if not edge:
        curvature = r[i - 1] - 2.0 * r[i] + r[i + 1]
        if curvature < 0:
            frac = float(np.clip(0.5 * (r[i - 1] - r[i + 1]) / curvature, -0.5, 0.5))
    return i, frac, edge


# How far the run's clock offset estimate searches (``evaluation.apply_time_offset``).
MAX_OFFSET_S = 0.5


def estimate_time_offset(
    vo_stamps_ns: ArrayLike,
    vo_heading_rad: ArrayLike,
    gt_stamps_ns: ArrayLike,
    gt_yaw_rad: ArrayLike,
    max_offset_s: float = MAX_OFFSET_S,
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
    _check_arguments(step_s, max_offset_s, window_s)
    vo_ns, vo_h = _samples(vo_stamps_ns, vo_heading_rad, "VO")
    gt_ns, gt_y = _samples(gt_stamps_ns, gt_yaw_rad, "ground truth")
    if vo_ns.shape[0] < 3 or gt_ns.shape[0] < 3:
        return _unreliable(f"too few samples: {vo_ns.shape[0]} VO, {gt_ns.shape[0]} ground truth")
    grid, vo, gt = _common_grid(vo_ns, vo_h, gt_ns, gt_y, max_offset_s, step_s, window_s)

    moments = _rate_moments(grid, vo, gt)
    if moments[0, 0] == 0:
        return _unreliable(f"the VO is shorter than the {grid.window_s:.3f} s rate window")
    if moments[1, 0] == 0:
        return _unreliable("the ground truth does not overlap the VO within ±max_offset_s")
    mean = moments[:, 1] / moments[:, 0]
    spread = np.sqrt(np.maximum(moments[:, 2] / moments[:, 0] - mean**2, 0.0))
    for std, what in zip(spread, ("VO heading", "ground-truth yaw"), strict=True):
        if std < MIN_RATE_STD_RAD_S:
            return _unreliable(f"no rotation in the {what}: its rate is constant")

    k_max = round(max_offset_s / step_s)
    r, n = _correlation(_lagged_sums(grid, vo, gt, mean, k_max))
    if not np.isfinite(r).any():
        return _unreliable("the signals do not overlap in time within ±max_offset_s")
    i, frac, edge = _refine_peak(r)
    offset, peak, count = (i - k_max + frac) * step_s, float(r[i]), int(n[i])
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
