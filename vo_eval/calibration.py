"""Noise calibration from a stationary capture (Section III-B, Fig. 2 of the paper).

With the camera at rest every change of a feature's 3-D location is sensor noise. The
pieces, in the order a capture flows through them:

1. Stationarity (:class:`StationarySegmenter`): ground-truth poses (averaged over a
   short window so mocap noise does not read as motion) or, without ground truth, the
   mean grey-level change of a blurred thumbnail, each against the first frame of the
   current window. A change beyond the threshold starts a new window.
2. Tracking (:class:`FeatureTracker`): features of each frame, in the camera optical
   frame, matched to the running mean location of the tracks by mutual nearest
   neighbour within a gate scaled by the predicted bound (E2/E5/E6).
3. Per-feature statistics (:func:`track_statistics`): maximum deviation from the mean in
   x, y, z (the paper's Fig. 2 quantity), the standard deviation, and the pixel
   localisation error inverted from E5/E6.
4. Raw depth per pixel on a grid (:func:`pixel_depth_statistics`): how many distinct
   raw values a pixel takes (the paper saw up to four), the spacing of consecutive
   values (the quantisation step ``Qz`` of E1), the range.
5. Fits (:func:`summarise`): ``dz = c z²`` by a robust least-squares fit of the
   per-feature maximum depth deviation, with a seeded bootstrap uncertainty; the
   coverage bound (the smallest c that holds the chosen fraction of features); E1's
   coefficient from the raw steps; ``du = dv``; a calibrated :class:`SensorConfig`.

Only the time-varying part of E5/E6 is observable at rest: the calibration errors
``d_fx``, ``d_u0`` (and ``d_fy``, ``d_v0``) are constant offsets that never move a
feature away from its own mean, so they are carried over from the configured model.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from vo_eval.config import CameraConfig, SensorConfig
from vo_eval.errors import ConfigError, EvaluationError
from vo_eval.features import Features
from vo_eval.sensor import location_errors_m

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

AXES = ("x", "y", "z")
# A detector on the integer pixel grid (GFTT, FAST) rounds every location by up to
# ±0.5 px; a camera at rest shows none of that as jitter, so a calibrated pixel error
# never goes below it.
PIXEL_GRID_FLOOR_PX = 0.5


@dataclass(frozen=True)
class CalibrationOptions:
    """Thresholds and settings of a noise calibration (CLI options override them).

    Attributes:
        max_translation_m: stationary while the ground-truth position stays within this
            distance of the window's first pose, m.
        max_rotation_rad: ... and its orientation within this angle, rad.
        gt_window_s: ground truth is averaged over this window around each frame, s.
        max_image_change: without ground truth, stationary while the mean absolute
            difference of blurred 1/8-size grey thumbnails stays below this, grey levels.
        min_window_frames: stationary windows shorter than this are not used.
        gate_factor: tracking gate = ``gate_factor`` × the predicted bound + ``gate_floor_m``.
        gate_floor_m: absolute part of the gate, m.
        min_track_fraction: a track must be seen in this fraction of its window's frames.
        grid_step_px: raw depth statistics on every ``grid_step_px``-th pixel.
        coverage: the calibrated bound holds this fraction of the tracked features.
        bootstrap: bootstrap resamples for the uncertainties.
        seed: seed of the bootstrap.
    """

    max_translation_m: float = 0.01
    max_rotation_rad: float = 0.01
    gt_window_s: float = 0.5
    max_image_change: float = 2.0
    min_window_frames: int = 20
    gate_factor: float = 3.0
    gate_floor_m: float = 0.002
    min_track_fraction: float = 0.8
    grid_step_px: int = 16
    coverage: float = 0.95
    bootstrap: int = 500
    seed: int = 0

    def __post_init__(self) -> None:
        positive = ("max_translation_m", "max_rotation_rad", "gt_window_s", "max_image_change",
                    "gate_factor", "min_window_frames", "grid_step_px", "bootstrap")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"calibration option {name} must be > 0, got {value!r}")
        if not self.gate_floor_m >= 0:
            raise ConfigError(
                f"calibration option gate_floor_m must be >= 0, got {self.gate_floor_m!r}"
            )
        for name in ("min_track_fraction", "coverage"):
            value = getattr(self, name)
            if not 0 < value <= 1:
                raise ConfigError(f"calibration option {name} must be in (0, 1], got {value!r}")


# --------------------------------------------------------------------------- stationarity


def pose_at(
    stamp_ns: IntArray,
    position_m: FloatArray,
    quat_xyzw: FloatArray,
    t_ns: int,
    window_s: float,
) -> tuple[FloatArray, FloatArray] | None:
    """Mean ground-truth pose over ``[t − window/2, t + window/2]`` (both ends inclusive).

    Averaging suppresses mocap noise (±2.8 mm per sample in the paper's setup would read
    as centimetres of "motion" in the range of raw samples).

    Args:
        stamp_ns: (n,) sorted ground-truth stamps, ns.
        position_m: (n, 3) positions, m.
        quat_xyzw: (n, 4) unit quaternions.
        t_ns: frame time, ns.
        window_s: averaging window, s.

    Returns:
        ``(position (3,), unit quaternion (4,))`` or None when fewer than 2 samples fall
        inside the window (the frame has no usable ground truth).
    """
    half = round(window_s * 0.5e9)
    lo = int(np.searchsorted(stamp_ns, t_ns - half, side="left"))
    hi = int(np.searchsorted(stamp_ns, t_ns + half, side="right"))
    if hi - lo < 2:
        return None
    q = quat_xyzw[lo:hi]
    # q and −q are the same rotation: align signs before averaging (small spread at rest).
    q = q * np.where(q @ q[0] < 0.0, -1.0, 1.0)[:, None]
    mean_q = q.mean(axis=0)
    return position_m[lo:hi].mean(axis=0), mean_q / np.linalg.norm(mean_q)


def rotation_angle_rad(q_a: FloatArray, q_b: FloatArray) -> float:
    """Angle of the relative rotation between two unit quaternions, rad in [0, π]."""
    return float(2.0 * np.arccos(min(1.0, abs(float(np.dot(q_a, q_b))))))


def image_signature(bgr: NDArray[np.uint8]) -> NDArray[np.float32]:
    """A blurred 1/8-size grey thumbnail, float32 grey levels; compared by mean |Δ|.

    Downsampling by area and blurring average the pixel noise away, so the change of a
    still scene stays well below a grey level while a camera move of a few pixels
    changes every edge.
    """
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if bgr.ndim == 3 else bgr
    h, w = gray.shape
    small = cv2.resize(gray, (max(1, w // 8), max(1, h // 8)), interpolation=cv2.INTER_AREA)
    return np.asarray(cv2.GaussianBlur(small.astype(np.float32), (0, 0), 1.0), dtype=np.float32)


@dataclass(frozen=True)
class Change:
    """How far a frame is from its window's anchor frame (NaN where not measured)."""

    translation_m: float = math.nan
    rotation_rad: float = math.nan
    image_change: float = math.nan

    def describe(self) -> str:
        """The measured quantities in words, for messages."""
        parts = []
        if math.isfinite(self.translation_m):
            parts.append(f"position {self.translation_m * 100:.1f} cm")
        if math.isfinite(self.rotation_rad):
            parts.append(f"rotation {math.degrees(self.rotation_rad):.2f} deg")
        if math.isfinite(self.image_change):
            parts.append(f"mean image change {self.image_change:.2f} grey levels")
        return ", ".join(parts)


@dataclass(frozen=True)
class Window:
    """Frames ``[start, stop)`` (indices into the capture) in which the camera was at rest.

    ``n_frames`` counts the frames judged stationary; frames without ground truth near
    them are not (they are left out of every statistic).
    """

    start: int
    stop: int
    n_frames: int

    def __len__(self) -> int:
        return self.n_frames


class StationarySegmenter:
    """Greedy split of a frame stream into stationary windows.

    Each window is anchored at its first frame; a frame farther from the anchor than a
    threshold starts the next window, so within a window every frame is within the
    threshold of the anchor (and within twice that of each other).
    """

    def __init__(self, opts: CalibrationOptions) -> None:
        self.opts = opts
        self._anchor_pose: tuple[FloatArray, FloatArray] | None = None
        self._anchor_sig: NDArray[np.float32] | None = None
        self._windows: list[list[int]] = []  # [start, stop, n_frames]
        self.max_change = Change(0.0, 0.0, 0.0)

    def push_pose(self, index: int, position_m: FloatArray, quat_xyzw: FloatArray) -> Change | None:
        """Frame ``index`` with its ground-truth pose. Returns the change when the frame
        starts a new window after the first (None while the current window continues)."""
        if self._anchor_pose is None:
            self._anchor_pose = (position_m, quat_xyzw)
            self._start(index)
            return None
        p0, q0 = self._anchor_pose
        change = Change(
            translation_m=float(np.linalg.norm(position_m - p0)),
            rotation_rad=rotation_angle_rad(q0, quat_xyzw),
        )
        moved = (
            change.translation_m > self.opts.max_translation_m
            or change.rotation_rad > self.opts.max_rotation_rad
        )
        anchor = (position_m, quat_xyzw)
        return self._judge(index, change, moved, lambda: setattr(self, "_anchor_pose", anchor))

    def push_image(self, index: int, signature: NDArray[np.float32]) -> Change | None:
        """Frame ``index`` with its :func:`image_signature` (see :meth:`push_pose`)."""
        if self._anchor_sig is None or self._anchor_sig.shape != signature.shape:
            self._anchor_sig = signature
            self._start(index)
            return None
        change = Change(image_change=float(np.mean(np.abs(signature - self._anchor_sig))))
        moved = change.image_change > self.opts.max_image_change
        return self._judge(index, change, moved, lambda: setattr(self, "_anchor_sig", signature))

    @property
    def window_index(self) -> int:
        """Index of the current window (−1 before the first judged frame)."""
        return len(self._windows) - 1

    def windows(self) -> list[Window]:
        """The windows so far, in order (short ones included)."""
        return [Window(a, b, n) for a, b, n in self._windows]

    def _judge(
        self, index: int, change: Change, moved: bool, re_anchor: Callable[[], None]
    ) -> Change | None:
        self._keep_max(change)
        if moved:
            re_anchor()
            self._start(index)
            return change
        w = self._windows[-1]
        w[1] = index + 1
        w[2] += 1
        return None

    def _start(self, index: int) -> None:
        self._windows.append([index, index + 1, 1])

    def _keep_max(self, c: Change) -> None:
        m = self.max_change
        self.max_change = Change(*(
            max(old, new) if math.isfinite(new) else old
            for old, new in (
                (m.translation_m, c.translation_m),
                (m.rotation_rad, c.rotation_rad),
                (m.image_change, c.image_change),
            )
        ))


# --------------------------------------------------------------------------- tracking


@dataclass(frozen=True)
class Observations:
    """Every tracked feature observation of a capture, one row each.

    Attributes:
        track: (K,) track id.
        frame: (K,) frame index.
        window: (K,) stationary window index.
        uv_px: (K, 2) detected pixel (distorted, as detected).
        xyz_m: (K, 3) location in the camera optical frame, m.
        raw: (K,) raw depth value at the pixel, configured depth_scale units.
    """

    track: IntArray
    frame: IntArray
    window: IntArray
    uv_px: FloatArray
    xyz_m: FloatArray
    raw: IntArray


class FeatureTracker:
    """Tracks features over time in 3-D: mutual nearest neighbour within a gate.

    A track's reference is the running mean of its observations. Distances are
    normalised per axis by the gate ``gate_factor · [dx, dy, dz] + gate_floor`` of the
    track's first observation, because depth noise is an order of magnitude larger than
    lateral noise; a pair matches when both are each other's nearest and the normalised
    distance is ≤ 1. Unmatched features start tracks; a new window starts afresh.
    """

    def __init__(self, opts: CalibrationOptions) -> None:
        self.opts = opts
        self._sum = np.zeros((0, 3))
        self._count = np.zeros(0, dtype=np.int64)
        self._gate = np.zeros((0, 3))
        self._first_active = 0  # tracks before this index belong to earlier windows
        self._window = -1
        self._rows: list[tuple[IntArray, int, int, FloatArray, FloatArray, IntArray]] = []

    def push(self, frame: int, window: int, feats: Features, raw: IntArray) -> None:
        """Add one frame's features (camera frame, with their bounds) and raw depths."""
        if window != self._window:
            self._window = window
            self._first_active = self._count.shape[0]
        n = len(feats)
        ids = np.full(n, -1, dtype=np.int64)
        active = np.arange(self._first_active, self._count.shape[0])
        if n and active.size:
            mean = self._sum[active] / self._count[active, None]
            diff = (mean[:, None, :] - feats.xyz_m[None, :, :]) / self._gate[active, None, :]
            dist = np.sqrt(np.sum(diff**2, axis=2))  # (T, N)
            best_f = np.argmin(dist, axis=1)
            best_t = np.argmin(dist, axis=0)
            t_idx = np.arange(active.size)
            mutual = (best_t[best_f] == t_idx) & (dist[t_idx, best_f] <= 1.0)
            ids[best_f[mutual]] = active[mutual]
        new = ids < 0
        if np.any(new):
            start = self._count.shape[0]
            ids[new] = np.arange(start, start + int(new.sum()))
            gate = self.opts.gate_factor * feats.err_m[new] + self.opts.gate_floor_m
            self._sum = np.vstack([self._sum, np.zeros((int(new.sum()), 3))])
            self._count = np.concatenate([self._count, np.zeros(int(new.sum()), dtype=np.int64)])
            self._gate = np.vstack([self._gate, gate])
        np.add.at(self._sum, ids, feats.xyz_m)
        np.add.at(self._count, ids, 1)
        self._rows.append((ids, frame, window, feats.uv_px, feats.xyz_m, raw.astype(np.int64)))

    def observations(self) -> Observations:
        """All observations so far."""
        if not self._rows:
            z = np.zeros(0, dtype=np.int64)
            return Observations(z, z, z, np.zeros((0, 2)), np.zeros((0, 3)), z)
        sizes = [r[0].shape[0] for r in self._rows]
        return Observations(
            track=np.concatenate([r[0] for r in self._rows]),
            frame=np.repeat([r[1] for r in self._rows], sizes).astype(np.int64),
            window=np.repeat([r[2] for r in self._rows], sizes).astype(np.int64),
            uv_px=np.vstack([r[3] for r in self._rows]),
            xyz_m=np.vstack([r[4] for r in self._rows]),
            raw=np.concatenate([r[5] for r in self._rows]),
        )


@dataclass(frozen=True)
class TrackStats:
    """Per tracked feature (M of them): where it is and how much it wanders.

    Attributes:
        track, window, n_obs: (M,) ids and the number of observations.
        uv_px: (M, 2) mean detected pixel.
        xyz_m: (M, 3) mean location, camera optical frame, m.
        max_dev_m: (M, 3) maximum |deviation| from the mean in x, y, z (Fig. 2), m.
        std_m: (M, 3) standard deviation (ddof = 1), m.
        pixel_dev_px: (M, 2) ``du, dv``: the maximum x (y) deviation left after removing
            the part that depth noise causes (``x/z · Δz``), turned into pixels (E5/E6), px.
        n_raw_values: (M,) distinct raw depth values at the feature.
        n_fixed: (M,) observations at the track's most frequent (rounded) pixel.
        dev_z_fixed_m, std_z_fixed_m: (M,) maximum |z deviation| and std over those
            observations only: the sensor's depth noise at one pixel (E1/E2's meaning),
            without the depth change a one-pixel jump of the detector causes on a slanted
            surface. NaN with fewer than 2 such observations, m.
    """

    track: IntArray
    window: IntArray
    n_obs: IntArray
    uv_px: FloatArray
    xyz_m: FloatArray
    max_dev_m: FloatArray
    std_m: FloatArray
    pixel_dev_px: FloatArray
    n_raw_values: IntArray
    n_fixed: IntArray
    dev_z_fixed_m: FloatArray
    std_z_fixed_m: FloatArray

    def __len__(self) -> int:
        return int(self.track.shape[0])


def _group_max(values: FloatArray, starts: IntArray) -> FloatArray:
    return np.asarray(np.maximum.reduceat(values, starts, axis=0), dtype=np.float64)


def track_statistics(
    obs: Observations,
    window_frames: dict[int, int],
    camera: CameraConfig,
    min_track_fraction: float,
) -> TrackStats:
    """Group observations by track and compute the statistics of :class:`TrackStats`.

    Args:
        obs: all observations.
        window_frames: frames per usable window; tracks of other windows are dropped.
        camera: ``fx, fy`` turn lateral deviations into pixels.
        min_track_fraction: keep tracks seen in at least this fraction of their window.
    """
    order = np.lexsort((obs.frame, obs.track))
    track = obs.track[order]
    xyz = obs.xyz_m[order]
    uv = obs.uv_px[order]
    raw = obs.raw[order]
    window = obs.window[order]
    if track.size == 0:
        return _empty_stats()
    starts = np.flatnonzero(np.r_[True, track[1:] != track[:-1]]).astype(np.int64)
    n_obs = np.diff(np.r_[starts, track.size]).astype(np.int64)
    ids = track[starts]
    win = window[starts]
    total = np.array([window_frames.get(int(w), 0) for w in win], dtype=np.int64)
    member = np.repeat(np.arange(starts.size), n_obs)
    mean = np.add.reduceat(xyz, starts, axis=0) / n_obs[:, None]
    dev = xyz - mean[member]
    max_dev = _group_max(np.abs(dev), starts)
    var = np.add.reduceat(dev**2, starts, axis=0) / np.maximum(n_obs - 1, 1)[:, None]
    # E5/E6 at rest: x = z (u − u0)/fx, so Δx = (x/z) Δz + (z/fx) Δu to first order; what
    # remains after the depth part is the pixel localisation error (E5's du term).
    zbar = mean[:, 2]
    lateral = dev[:, :2] - (mean[member, :2] / zbar[member, None]) * dev[:, 2:3]
    pix = _group_max(np.abs(lateral), starts) * np.array([camera.fx, camera.fy]) / zbar[:, None]
    # Distinct raw values per track: sort within tracks, count changes.
    r_order = np.lexsort((raw, track))
    r_sorted, t_sorted = raw[r_order], track[r_order]
    changes = np.r_[True, (r_sorted[1:] != r_sorted[:-1]) | (t_sorted[1:] != t_sorted[:-1])]
    n_raw = np.add.reduceat(changes.astype(np.int64), starts)
    n_fixed, dev_fixed, std_fixed = _fixed_pixel_depth(track, uv, xyz[:, 2], starts)
    keep = (total > 0) & (n_obs >= np.ceil(min_track_fraction * total)) & (n_obs >= 2)
    return TrackStats(
        track=ids[keep],
        window=win[keep],
        n_obs=n_obs[keep],
        uv_px=(np.add.reduceat(uv, starts, axis=0) / n_obs[:, None])[keep],
        xyz_m=mean[keep],
        max_dev_m=max_dev[keep],
        std_m=np.sqrt(var)[keep],
        pixel_dev_px=np.round(pix[keep], 6),  # float residue of exact cancellation → 0
        n_raw_values=n_raw[keep],
        n_fixed=n_fixed[keep],
        dev_z_fixed_m=dev_fixed[keep],
        std_z_fixed_m=std_fixed[keep],
    )


def _fixed_pixel_depth(
    track: IntArray, uv: FloatArray, z: FloatArray, starts: IntArray
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Depth statistics per track over the observations at its most frequent pixel.

    ``track`` is sorted and ``starts`` are its group starts (as in :func:`track_statistics`).
    """
    pix = np.rint(uv).astype(np.int64)
    key = pix[:, 1] * (1 << 20) + pix[:, 0]
    pair, inverse, counts = np.unique(
        np.stack([track, key], axis=1), axis=0, return_inverse=True, return_counts=True
    )
    inverse = inverse.ravel()
    # Most frequent pixel per track: sort the (track, pixel) pairs by track, then count.
    order = np.lexsort((-counts, pair[:, 0]))
    first = np.r_[True, pair[order[1:], 0] != pair[order[:-1], 0]]
    modal = np.zeros(pair.shape[0], dtype=bool)
    modal[order[first]] = True
    at = modal[inverse]
    member = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, track.size]))
    n_fixed = np.bincount(member, weights=at, minlength=starts.size).astype(np.int64)
    sum_z = np.bincount(member, weights=np.where(at, z, 0.0), minlength=starts.size)
    mean = sum_z / np.maximum(n_fixed, 1)
    dev = np.where(at, np.abs(z - mean[member]), 0.0)
    max_dev = _group_max(dev, starts)
    var = np.bincount(member, weights=dev**2, minlength=starts.size) / np.maximum(n_fixed - 1, 1)
    ok = n_fixed >= 2
    return n_fixed, np.where(ok, max_dev, np.nan), np.where(ok, np.sqrt(var), np.nan)


def _empty_stats() -> TrackStats:
    z = np.zeros(0, dtype=np.int64)
    f = np.zeros(0)
    return TrackStats(z, z, z, np.zeros((0, 2)), np.zeros((0, 3)), np.zeros((0, 3)),
                      np.zeros((0, 3)), np.zeros((0, 2)), z, z, f, f)


# --------------------------------------------------------------------------- raw depth


def grid_pixels(width: int, height: int, step_px: int) -> tuple[IntArray, IntArray]:
    """Rows and columns of a regular grid, ``step_px`` apart and centred in the image."""
    cols = np.arange((width % step_px + step_px) // 2, width, step_px, dtype=np.int64)
    rows = np.arange((height % step_px + step_px) // 2, height, step_px, dtype=np.int64)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    return rr.ravel(), cc.ravel()


@dataclass(frozen=True)
class PixelStats:
    """Raw depth statistics per grid pixel and window (P rows).

    Attributes:
        u_px, v_px, window: (P,) pixel column, row and window index.
        n_frames: (P,) frames of the window; n_valid: readings other than 0.
        n_distinct: (P,) distinct raw values among the valid readings.
        raw_min, raw_max: (P,) smallest and largest raw value (depth_scale units).
        gap_raw: (P,) median spacing of consecutive distinct values (NaN with one value).
        z_m: (P,) mean depth, m.
        range_steps: (P,) ``(max − min) / Qz`` with the configured E1 ``Qz = q z²``.
    """

    u_px: IntArray
    v_px: IntArray
    window: IntArray
    n_frames: IntArray
    n_valid: IntArray
    n_distinct: IntArray
    raw_min: FloatArray
    raw_max: FloatArray
    gap_raw: FloatArray
    z_m: FloatArray
    range_steps: FloatArray

    def __len__(self) -> int:
        return int(self.u_px.shape[0])


def pixel_depth_statistics(
    raw: NDArray[np.integer],
    rows: IntArray,
    cols: IntArray,
    window: int,
    depth_scale: float,
    sensor: SensorConfig,
    min_valid_fraction: float = 0.9,
) -> PixelStats:
    """Statistics of the raw depth of a window at the grid pixels.

    Args:
        raw: (F, P) raw depth values of F frames at P pixels, 0 = no reading.
        rows, cols: (P,) the pixels.
        window: the window index, copied to every row.
        depth_scale: raw units per metre.
        sensor: the configured E1 coefficient for ``range_steps``.
        min_valid_fraction: pixels with fewer valid readings are dropped (edges, holes).
    """
    r = np.asarray(raw, dtype=np.float64)
    f = r.shape[0]
    valid = r > 0
    n_valid = valid.sum(axis=0)
    keep = n_valid >= max(2, math.ceil(min_valid_fraction * f))
    r = np.where(valid, r, np.nan)[:, keep]
    s = np.sort(r, axis=0)  # NaN last
    d = np.diff(s, axis=0)
    step = d > 0  # NaN compares False
    n_distinct = 1 + step.sum(axis=0)
    # The median spacing belongs to the middle levels, near the mean depth (the smallest
    # belongs to the nearest level, ~1/n smaller); a level never seen doubles one spacing,
    # which the median also shrugs off.
    has = step.any(axis=0)
    gap = np.full(has.shape, np.nan)
    if np.any(has):
        gap[has] = np.nanmedian(np.where(step, d, np.nan)[:, has], axis=0)
    lo, hi = np.nanmin(r, axis=0), np.nanmax(r, axis=0)
    z = np.nanmean(r, axis=0) / depth_scale
    qz = sensor.quantization_coeff * z**2  # E1
    return PixelStats(
        u_px=cols[keep],
        v_px=rows[keep],
        window=np.full(int(keep.sum()), window, dtype=np.int64),
        n_frames=np.full(int(keep.sum()), f, dtype=np.int64),
        n_valid=n_valid[keep].astype(np.int64),
        n_distinct=n_distinct.astype(np.int64),
        raw_min=lo,
        raw_max=hi,
        gap_raw=gap,
        z_m=z,
        range_steps=(hi - lo) / depth_scale / qz,
    )


def concat_pixel_stats(parts: list[PixelStats]) -> PixelStats:
    """Rows of several windows in one :class:`PixelStats`."""
    if not parts:
        zi, zf = np.zeros(0, dtype=np.int64), np.zeros(0)
        return PixelStats(zi, zi, zi, zi, zi, zi, zf, zf, zf, zf, zf)
    names = [f.name for f in dataclasses.fields(PixelStats)]
    return PixelStats(**{n: np.concatenate([getattr(p, n) for p in parts]) for n in names})


# --------------------------------------------------------------------------- fits


@dataclass(frozen=True)
class Estimate:
    """A coefficient with its bootstrap spread.

    Attributes:
        value: the estimate on all the data.
        std: bootstrap standard deviation.
        low, high: 2.5 and 97.5 % bootstrap percentiles.
        n: data points used.
    """

    value: float
    std: float
    low: float
    high: float
    n: int

    @staticmethod
    def missing() -> Estimate:
        """No data: every number NaN."""
        return Estimate(math.nan, math.nan, math.nan, math.nan, 0)


def huber_location(values: FloatArray, k: float = 1.345, iterations: int = 30) -> FloatArray:
    """Huber M-estimate of location along the last axis (IRLS, scale = 1.4826 · MAD).

    Args:
        values: (..., N) samples.
        k: Huber threshold in units of the scale (1.345: 95 % efficiency at the normal).

    Returns:
        (...) the estimates.
    """
    v = np.asarray(values, dtype=np.float64)
    mu = np.median(v, axis=-1)
    scale = 1.4826 * np.median(np.abs(v - mu[..., None]), axis=-1)
    # MAD = 0: more than half the samples share the median, which is then the estimate
    # (a Huber scale of zero would give the others weight zero anyway).
    degenerate = ~(scale > 0)
    safe = np.where(degenerate, 1.0, scale)
    for _ in range(iterations):
        r = np.abs(v - mu[..., None]) / safe[..., None]
        w = np.where(r <= k, 1.0, k / np.maximum(r, k))
        mu = np.where(degenerate, mu, np.sum(w * v, axis=-1) / np.sum(w, axis=-1))
    return np.asarray(mu, dtype=np.float64)


def _bootstrap(
    values: FloatArray, stat: str, coverage: float, n_boot: int, seed: int
) -> Estimate:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Estimate.missing()

    def apply(x: FloatArray) -> FloatArray:
        if stat == "huber":
            return huber_location(x)
        return np.asarray(np.quantile(x, coverage, axis=-1, method="linear"), dtype=np.float64)

    value = float(apply(v[None, :])[0])
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, v.size, size=(n_boot, v.size))
    boot = apply(v[idx])
    return Estimate(
        value=value,
        std=float(np.std(boot, ddof=1)) if n_boot > 1 else math.nan,
        low=float(np.quantile(boot, 0.025)),
        high=float(np.quantile(boot, 0.975)),
        n=int(v.size),
    )


def fit_depth_coefficient(z_m: FloatArray, dev_m: FloatArray, n_boot: int, seed: int) -> Estimate:
    """Robust least-squares fit of ``dev = c z²`` (the E2 form), bootstrap over features.

    The scatter of a maximum deviation grows like z² (it is a number of quantisation
    steps ``Qz = q z²``), so the residuals are taken relative to z²; minimising the
    Huber loss of ``dev/z² − c`` is then a robust location estimate of the ratios, which
    keeps a mis-tracked feature on an object edge from pulling the fit.

    Args:
        z_m: (M,) mean depth per feature, m.
        dev_m: (M,) maximum |z deviation| per feature, m.

    Returns:
        c in 1/m, with the bootstrap spread.
    """
    return _bootstrap(np.asarray(dev_m) / np.asarray(z_m) ** 2, "huber", 0.0, n_boot, seed)


def coverage_quantile(values: FloatArray, coverage: float, n_boot: int, seed: int) -> Estimate:
    """The ``coverage`` quantile of ``values`` (a bound holding that fraction), bootstrapped."""
    return _bootstrap(np.asarray(values), "quantile", coverage, n_boot, seed)


def quantization_from_steps(
    pixels: PixelStats, depth_scale: float, min_gap_raw: float = 5.0
) -> Estimate:
    """E1's coefficient ``q`` from the spacing of consecutive raw values: ``Qz = gap = q z²``.

    Only pixels whose gap is at least ``min_gap_raw`` raw units are used: below that the
    rounding to the storage unit (1/5000 m for TUM, 1 mm before TUM's ×5) makes the
    spacing the unit's rather than the sensor's. The median over pixels is the estimate.

    Returns:
        q in 1/m (n = pixels used; std/low/high from the pixels' spread, not a bootstrap).
    """
    ok = np.isfinite(pixels.gap_raw) & (pixels.gap_raw >= min_gap_raw)
    if not np.any(ok):
        return Estimate.missing()
    q = pixels.gap_raw[ok] / depth_scale / pixels.z_m[ok] ** 2
    lo, med, hi = np.quantile(q, [0.25, 0.5, 0.75])
    n = int(q.size)
    # Standard error of a median: 1.2533 σ/√n, with σ from the IQR.
    se = 1.2533 * (hi - lo) / 1.349 / math.sqrt(n)
    return Estimate(float(med), float(se), float(lo), float(hi), n)


@dataclass(frozen=True)
class Within:
    """Fraction of tracked features within the bound: per axis, all three, and the depth
    at a fixed pixel (``z_fixed``, the sensor model's own claim)."""

    x: float
    y: float
    z: float
    all: float
    z_fixed: float

    @staticmethod
    def of(tracks: TrackStats, bound_m: FloatArray) -> Within:
        """Compare ``tracks`` with (M, 3) bounds ``[dx, dy, dz]``."""
        if len(tracks) == 0:
            return Within(math.nan, math.nan, math.nan, math.nan, math.nan)
        flags = tracks.max_dev_m <= bound_m
        f = flags.mean(axis=0)
        ok = np.isfinite(tracks.dev_z_fixed_m)
        fixed = float(np.mean(tracks.dev_z_fixed_m[ok] <= bound_m[ok, 2])) if ok.any() else math.nan
        return Within(float(f[0]), float(f[1]), float(f[2]), float(flags.all(axis=1).mean()), fixed)


def bounds_at(xyz_m: FloatArray, camera: CameraConfig, sensor: SensorConfig) -> FloatArray:
    """(M, 3) predicted bounds ``[dx, dy, dz]`` (E5, E6, E2) at the features' mean locations."""
    return location_errors_m(xyz_m, camera, sensor)


@dataclass(frozen=True)
class NoiseCalibration:
    """The result of a noise calibration.

    Attributes:
        tracks: per-feature statistics.
        pixels: raw depth statistics on the grid.
        windows: the stationary windows used.
        configured: the sensor model the capture was compared with.
        calibrated: the sensor model measured here (for ``sensor.toml``).
        c_fit: robust fit of the maximum depth deviation at a fixed pixel
            ``dev_z = c z²``, 1/m.
        c_bound: the ``coverage`` quantile of ``dev_z/z²`` — the E2 bound coefficient, 1/m.
        q_steps: E1's coefficient from the raw steps, 1/m.
        du_fit, du_bound: robust typical and ``coverage`` bound of the pooled du, dv, px.
        bound_configured, bound_calibrated: (M, 3) predicted bounds at each feature, m.
        within_configured, within_calibrated: fractions within those bounds.
        coverage: the coverage used.
        notes: remarks for the summary.
    """

    tracks: TrackStats
    pixels: PixelStats
    windows: tuple[Window, ...]
    configured: SensorConfig
    calibrated: SensorConfig
    c_fit: Estimate
    c_bound: Estimate
    q_steps: Estimate
    du_fit: Estimate
    du_bound: Estimate
    bound_configured: FloatArray
    bound_calibrated: FloatArray
    within_configured: Within
    within_calibrated: Within
    coverage: float
    notes: tuple[str, ...] = field(default=())

    @property
    def configured_depth_coeff(self) -> float:
        """E2 slope of the configured model, ``factor · q``, 1/m."""
        return self.configured.depth_error_factor * self.configured.quantization_coeff

    @property
    def calibrated_depth_coeff(self) -> float:
        """E2 slope of the calibrated model, 1/m."""
        return self.calibrated.depth_error_factor * self.calibrated.quantization_coeff


def summarise(
    tracks: TrackStats,
    pixels: PixelStats,
    windows: tuple[Window, ...],
    camera: CameraConfig,
    sensor: SensorConfig,
    opts: CalibrationOptions,
    source: str,
    min_tracks: int = 10,
) -> NoiseCalibration:
    """Fit the noise model to the statistics and build the calibrated sensor model.

    The calibrated E2 slope is ``c_bound`` (a bound, like the paper's ``4 Qz``, not the
    typical ``c_fit``): ``quantization_coeff`` is ``q_steps`` when the raw steps could
    be measured (else the configured one) and ``depth_error_factor = c_bound / q``.
    The pixel error is the ``coverage`` bound of du, dv, at least
    :data:`PIXEL_GRID_FLOOR_PX`. Everything a stationary capture cannot see is copied.

    Raises:
        EvaluationError: fewer than ``min_tracks`` features were tracked.
    """
    if len(tracks) < min_tracks:
        raise EvaluationError(
            f"{source}: only {len(tracks)} features were tracked through their stationary "
            f"window (need {min_tracks}); is the scene textured and inside the depth range "
            f"[{sensor.depth_min_m:g}, {sensor.depth_max_m:g}] m?"
        )
    notes: list[str] = []
    # E2 describes the depth of one pixel: fit the deviation at each track's modal pixel.
    z = tracks.xyz_m[:, 2]
    dev_z = tracks.dev_z_fixed_m
    c_fit = fit_depth_coefficient(z, dev_z, opts.bootstrap, opts.seed)
    c_bound = coverage_quantile(dev_z / z**2, opts.coverage, opts.bootstrap, opts.seed + 1)
    q_steps = quantization_from_steps(pixels, camera.depth_scale)
    pix = tracks.pixel_dev_px.ravel()
    du_fit = _bootstrap(pix, "huber", 0.0, opts.bootstrap, opts.seed + 2)
    du_bound = coverage_quantile(pix, opts.coverage, opts.bootstrap, opts.seed + 3)
    measured_q = math.isfinite(q_steps.value) and q_steps.value > 0
    q = q_steps.value if measured_q else sensor.quantization_coeff
    if not measured_q:
        notes.append(
            "E1 quantisation could not be measured (no pixel with raw steps of 5 or more "
            "units); the configured quantization_coeff is kept."
        )
    pixel_error = du_bound.value if math.isfinite(du_bound.value) else sensor.pixel_error_px
    if pixel_error < PIXEL_GRID_FLOOR_PX:
        notes.append(
            f"Measured pixel jitter {pixel_error:.2f} px is below the ±{PIXEL_GRID_FLOOR_PX} px "
            f"rounding of an integer-grid detector, which a still camera cannot reveal; "
            f"pixel_error_px = {PIXEL_GRID_FLOOR_PX} is written."
        )
        pixel_error = PIXEL_GRID_FLOOR_PX
    factor = c_bound.value / q
    if not factor > 0:
        # Every tracked depth constant (an exact sensor): a bound of zero would divide by
        # zero in the weighting; 1e-6 Qz is "exact" as in the simulator's files.
        notes.append("No depth deviation was measured; depth_error_factor = 1e-6 is written.")
        factor = 1e-6
    calibrated = dataclasses.replace(
        sensor,
        quantization_coeff=float(q),
        depth_error_factor=float(factor),
        pixel_error_px=float(pixel_error),
        source=source,
    )
    b_conf = bounds_at(tracks.xyz_m, camera, sensor)
    b_cal = bounds_at(tracks.xyz_m, camera, calibrated)
    return NoiseCalibration(
        tracks=tracks,
        pixels=pixels,
        windows=windows,
        configured=sensor,
        calibrated=calibrated,
        c_fit=c_fit,
        c_bound=c_bound,
        q_steps=q_steps,
        du_fit=du_fit,
        du_bound=du_bound,
        bound_configured=b_conf,
        bound_calibrated=b_cal,
        within_configured=Within.of(tracks, b_conf),
        within_calibrated=Within.of(tracks, b_cal),
        coverage=opts.coverage,
        notes=tuple(notes),
    )
