"""Tracking and per-feature statistics (steps 2 and 3 of :mod:`vo_eval.calibration`).

Features of each frame, in the camera optical frame, are matched to the running mean
location of the tracks by mutual nearest neighbour within a gate scaled by the
predicted bound (E2/E5/E6); each track then gives its maximum deviation from the mean
in x, y, z (the paper's Fig. 2 quantity), its standard deviation, and the pixel
localisation error inverted from E5/E6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from vo_eval.calibration.options import CalibrationOptions
from vo_eval.config import CameraConfig
from vo_eval.vo.features import Features

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
IndexArray = NDArray[np.intp]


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


def mutual_nearest(
    ref_m: FloatArray, gate_m: FloatArray, xyz_m: FloatArray
) -> tuple[IndexArray, IndexArray]:
    """Mutual nearest neighbours within a per-reference, per-axis gate.

    The distance of point f to reference t is ``d = ‖(ref_t − x_f) / gate_t‖`` (each axis
    divided by t's gate); (t, f) match when f is t's nearest point, t is f's nearest
    reference (the lower index on ties) and ``d ≤ 1``. A closer point of t, or a closer
    reference of f, is then within 1 too, so the nearest among the pairs within the
    gates is the nearest overall: only those pairs are formed, from a k-d tree (memory
    and time grow with the pairs inside the gates, not with T·N). A reference whose
    gate is not positive and finite on every axis, and a non-finite point, match nothing.

    Args:
        ref_m: (T, 3) reference locations, m.
        gate_m: (T, 3) their gates, m.
        xyz_m: (N, 3) points, m.

    Returns:
        ``(t, f)``: (K,) indices of the matched references and points, sorted by t.
    """
    ref = np.asarray(ref_m, dtype=np.float64)
    gate = np.asarray(gate_m, dtype=np.float64)
    xyz = np.asarray(xyz_m, dtype=np.float64)
    usable = np.all(np.isfinite(ref) & np.isfinite(gate) & (gate > 0), axis=1)
    good_t = np.flatnonzero(usable)
    good_f = np.flatnonzero(np.all(np.isfinite(xyz), axis=1))
    empty = np.zeros(0, dtype=np.intp)
    if good_t.size == 0 or good_f.size == 0:
        return empty, empty
    # d ≤ 1 needs |Δ| ≤ gate_t ≤ the largest gate on every axis: a box of half-width 1 in
    # coordinates scaled by it (plus a little against their rounding) holds every pair.
    scale = np.max(gate[good_t], axis=0)
    pairs = cKDTree(ref[good_t] / scale).sparse_distance_matrix(
        cKDTree(xyz[good_f] / scale), 1.0 + 1e-9, p=np.inf, output_type="ndarray"
    )
    t, f = good_t[pairs["i"]], good_f[pairs["j"]]
    d = np.sqrt(np.sum(((ref[t] - xyz[f]) / gate[t]) ** 2, axis=1))
    inside = d <= 1.0
    t, f, d = t[inside], f[inside], d[inside]
    nearest_of_t = _first_of_groups(np.lexsort((f, d, t)), t)  # by t: nearest, lower f
    nearest_of_f = _first_of_groups(np.lexsort((t, d, f)), f)  # by f: nearest, lower t
    mutual = np.intersect1d(nearest_of_t, nearest_of_f)
    mutual = mutual[np.argsort(t[mutual], kind="stable")]
    return t[mutual].astype(np.intp), f[mutual].astype(np.intp)


def _first_of_groups(order: IndexArray, key: IntArray) -> IndexArray:
    """The first element of ``order`` (a permutation sorted by ``key``) of each key."""
    k = key[order]
    return order[np.r_[True, k[1:] != k[:-1]]] if k.size else order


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
            t, f = mutual_nearest(mean, self._gate[active], feats.xyz_m)
            ids[f] = active[t]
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
