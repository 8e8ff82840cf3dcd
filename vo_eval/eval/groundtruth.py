"""Ground truth for a planar robot: vertical, planar track, smoothing, interpolation, planarity.

SPEC, "Evaluation against motion capture": the mocap pose is projected to the ground
plane (position in the plane, heading ψ = yaw about the vertical), smoothed before
differencing (mocap noise biases path length upward by ≈ σ²/|Δp| per step), and
interpolated at the VO frame times. Numpy + scipy only.

Frames: the world is the mocap world; ``up`` is a unit vector in it. The in-plane basis
``(e1, e2)`` is right-handed about ``up`` (``e1 × e2 = up``), so a counter-clockwise turn
seen from above (looking down along −up) increases the yaw, like θ12 > 0 in the VO.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vo_eval.config import EvaluationConfig, Smoothing, Vertical
from vo_eval.errors import EvaluationError
from vo_eval.eval.filters import savgol_columns
from vo_eval.trajectory import Trajectory3D

# scipy is imported in the functions that use it: a run starts decoding its frames before
# it loads (vo_eval.app.executors.HEAVY_MODULES).

# Plane test of `auto` (RMS spreads σ1 ≥ σ2 ≥ σ3 of the positions along their principal
# directions): the positions span a plane when σ2 ≥ _PLANE_MIN_SPREAD_M (the second
# direction is motion, not mocap noise or wobble) and σ3 ≤ _PLANE_MAX_RATIO · σ2 (the
# normal is well separated from the in-plane directions). A wheeled robot gives σ3/σ2 of
# ~0.01; the handheld TUM fr1_xyz excerpt gives 0.9.
_PLANE_MIN_SPREAD_M = 0.05
_PLANE_MAX_RATIO = 0.2
# Rotation test of `auto`: world-frame relative rotations R_j R_iᵀ of at least
# _ROT_MIN_ANGLE_RAD (smaller ones have axes dominated by mocap orientation noise); their
# axes agree when the largest eigenvalue of Σ θ² a aᵀ carries ≥ _ROT_MIN_CONCORDANCE of
# the trace. At most _ROT_MAX_ANCHORS start samples, paired at strides 1, 2, 4, … samples.
_ROT_MIN_ANGLE_RAD = np.deg2rad(5.0)
_ROT_MIN_CONCORDANCE = 0.9
_ROT_MIN_PAIRS = 5
_ROT_MAX_ANCHORS = 2000
# Savitzky–Golay: quadratic, window ≥ polyorder + 2 samples (odd: 5), so that it smooths.
_SAVGOL_ORDER = 2
_SAVGOL_MIN_WINDOW = 5
# A sampling interval longer than this many median intervals splits the track into
# segments smoothed separately (a mocap dropout; never smooth across it).
_SEGMENT_GAP_FACTOR = 2.5

# Mocap noise from the smoothing residual: residuals beyond _NOISE_TRIM robust standard
# deviations are left out (motion the local quadratic does not follow — a start, an
# impact — and marker glitches); for Gaussian noise that drops 0.006 % of the samples and
# lowers σ by < 0.1 %. The robust scale is the median of r²/E[r²] over the χ²(1) median.
_NOISE_TRIM = 4.0
_CHI2_1_MEDIAN = 0.454936423119572
# A smoothed-and-interpolated sample reads mocap samples at most _SUPPORT_MARGIN + W
# array positions away (W the window: ±W/2 of the filter, a window-long fit at a segment
# end, one more on each side for the resampling to the grid and back): see
# `ground_truth_noise`.
_SUPPORT_MARGIN = 2
# The probes cost O(n W²): beyond this window (2 s at 100 Hz, ten times the SPEC's 0.2 s)
# the smoothing is no noise filter any more and the noise is not estimated.
_NOISE_MAX_WINDOW = 201

_AXIS_INDEX = {Vertical.X: 0, Vertical.Y: 1, Vertical.Z: 2}
_AXIS_NAMES = ("x", "y", "z")
# Rotations are converted this many at a time: the temporaries stay a few MB however
# long the ground truth is.
_CHUNK = 8192


def _chunks(n: int) -> Iterator[slice]:
    return (slice(i, min(i + _CHUNK, n)) for i in range(0, n, _CHUNK))


@dataclass(frozen=True)
class VerticalChoice:
    """The world's vertical and how it was chosen.

    Attributes:
        up: (3,) unit vector in the mocap world frame.
        label: for the report, e.g. ``"z (config)"`` or ``"auto: plane fit normal ≈ +z (…)"``.
    """

    up: NDArray[np.float64]
    label: str


@dataclass(frozen=True)
class PlanarTrack:
    """Ground truth projected onto the plane ⟂ ``up``.

    Attributes:
        stamp_ns: (n,) int64.
        xy_m: (n, 2) position in the in-plane basis (e1, e2), e1 × e2 = up (see `plane_basis`).
        yaw_rad: (n,) unwrapped heading about up, counter-clockwise seen from above positive.
        out_of_plane_m: (n,) signed height along up (position · up).
    """

    stamp_ns: NDArray[np.int64]
    xy_m: NDArray[np.float64]
    yaw_rad: NDArray[np.float64]
    out_of_plane_m: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    def take(self, index: NDArray[np.bool_] | NDArray[np.intp]) -> PlanarTrack:
        """The samples selected by a boolean mask (n,) or an index array."""
        return PlanarTrack(
            self.stamp_ns[index], self.xy_m[index], self.yaw_rad[index], self.out_of_plane_m[index]
        )


@dataclass(frozen=True)
class GroundTruthNoise:
    """Mocap noise estimated from one trial and the path length it alone produces.

    White noise is assumed, the same σ on both in-plane axes. ``distance_m`` and
    ``heading_rad`` are what a robot at rest would show: E[Σ |Δp|] and E[Σ |Δψ|] over
    the evaluated frames of the noise alone after the configured smoothing and the
    interpolation at the frame times (Rayleigh and half-normal means of each step).

    Attributes:
        position_sigma_m: σ per axis of the raw planar position, m; NaN if not estimable.
        yaw_sigma_rad: σ of the raw yaw, rad; NaN if not estimable.
        distance_m: noise-only path length at the evaluated frames, m.
        heading_rad: noise-only Σ |Δψ| at the evaluated frames, rad.
        n_samples: mocap samples whose residuals gave σ.
    """

    position_sigma_m: float
    yaw_sigma_rad: float
    distance_m: float
    heading_rad: float
    n_samples: int


@dataclass(frozen=True)
class Planarity:
    """How far a trial departs from planar motion.

    Attributes:
        out_of_plane_range_m: peak-to-peak of the height along up, m.
        tilt_rms_deg: RMS over samples of the tilt change w.r.t. the first sample, deg
            (swing angle of the swing–twist decomposition of R(t) R(t0)ᵀ about up).
        tilt_max_deg: the largest of those tilt changes, deg.
        n_samples: ground-truth samples in the window.
    """

    out_of_plane_range_m: float
    tilt_rms_deg: float
    tilt_max_deg: float
    n_samples: int


def _unit(v: ArrayLike, what: str) -> NDArray[np.float64]:
    u = np.asarray(v, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(u))
    if not np.isfinite(norm) or norm < 1e-9:
        raise EvaluationError(f"{what} must be a non-zero 3-vector, got {u.tolist()!r}")
    return u / norm


def plane_basis(up: ArrayLike) -> NDArray[np.float64]:
    """Right-handed basis of the ground plane.

    Args:
        up: (3,) vertical in the world frame (normalised here).

    Returns:
        (3, 3) rows ``e1, e2, up`` with ``e1 × e2 = up``; e1 is the world axis least
        aligned with up, projected onto the plane (up = +z gives e1 = x, e2 = y;
        up = +y gives e1 = x, e2 = −z).
    """
    u = _unit(up, "up")
    axis = np.eye(3)[int(np.argmin(np.abs(u)))]
    e1 = axis - (axis @ u) * u
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(u, e1), u])


def _orient(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sign rule of `auto`: positive along the world axis with the largest |component|."""
    k = int(np.argmax(np.abs(u)))
    return u if u[k] > 0 else -u


def _axis_text(u: NDArray[np.float64]) -> str:
    k = int(np.argmax(np.abs(u)))
    off_deg = np.degrees(np.arccos(min(1.0, abs(float(u[k])))))
    return f"{'+' if u[k] > 0 else '-'}{_AXIS_NAMES[k]} ({off_deg:.1f}° off)"


def _rotation_axis(quat_xyzw: NDArray[np.float64]) -> tuple[NDArray[np.float64], int, float]:
    """Common axis of the world-frame relative rotations R_j R_iᵀ.

    Returns:
        (3,) unit axis (sign arbitrary), number of pairs used, concordance λ1 / trace of
        Σ θ² a aᵀ (1 when all axes agree; NaN when no pair rotated enough).
    """
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_quat(quat_xyzw)
    n = len(rot)
    anchors = np.unique(np.linspace(0, n - 1, min(n, _ROT_MAX_ANCHORS)).astype(np.intp))
    rotvecs = []
    stride = 1
    while stride < n:
        i = anchors[anchors + stride < n]
        # World-frame relative rotation: R_j = Rot(up, Δψ) R_i for a planar robot, so its
        # axis is the vertical whatever the mounting of the tracked body.
        rotvecs.append((rot[i + stride] * rot[i].inv()).as_rotvec())
        stride *= 2
    rv = np.concatenate(rotvecs) if rotvecs else np.zeros((0, 3))
    rv = rv[np.linalg.norm(rv, axis=1) >= _ROT_MIN_ANGLE_RAD]
    if rv.shape[0] == 0:
        return np.array([0.0, 0.0, 1.0]), 0, float("nan")
    # Sign-free average of the axes, weighted by θ²: larger rotations have better axes.
    scatter = rv.T @ rv
    eigval, eigvec = np.linalg.eigh(scatter)
    return eigvec[:, -1], int(rv.shape[0]), float(eigval[-1] / np.sum(eigval))


def choose_vertical(traj: Trajectory3D, mode: Vertical) -> VerticalChoice:
    """The world's vertical (SPEC: config ``x|y|z|auto``).

    ``x|y|z`` give the positive world axis. ``auto``, in this order:

    1. plane fit: the least-variance direction of the positions (SVD), if they span a
       plane (σ2 ≥ 0.05 m and σ3 ≤ 0.2 σ2, σ the RMS spreads along the principal axes);
    2. rotation axis: the θ²-weighted mean axis of the world-frame relative rotations
       R_j R_iᵀ of ≥ 5° (every rotation of a planar robot is about the vertical), if
       ≥ 5 pairs agree (concordance ≥ 0.9), for rotation in place;
    3. otherwise the least-variance direction anyway, labelled "weak" (nothing planar to
       find; the planarity check will warn).

    The sign of an ``auto`` vertical is chosen positive along the world axis it is
    closest to: this assumes that axis points up (true of z-up and y-up mocap worlds; a
    z-down world needs the vertical set explicitly and would flip every heading).

    Args:
        traj: ground truth, at least 3 poses for ``auto``.
        mode: the configured choice.

    Raises:
        EvaluationError: ``auto`` with fewer than 3 poses.
    """
    if mode is not Vertical.AUTO:
        return VerticalChoice(np.eye(3)[_AXIS_INDEX[mode]], f"{mode.value} (config)")
    if len(traj) < 3:
        raise EvaluationError(
            f"{traj.source}: vertical 'auto' needs at least 3 ground-truth poses, "
            f"got {len(traj)}; set evaluation.vertical"
        )
    centred = traj.position_m - traj.position_m.mean(axis=0)
    _, sing, vt = np.linalg.svd(centred, full_matrices=False)
    spread = sing / np.sqrt(len(traj))
    normal = _orient(vt[2])
    spread_text = f"spread {spread[0]:.3g}/{spread[1]:.3g}/{spread[2]:.3g} m"
    if spread[1] >= _PLANE_MIN_SPREAD_M and spread[2] <= _PLANE_MAX_RATIO * spread[1]:
        return VerticalChoice(
            normal, f"auto: plane fit normal ≈ {_axis_text(normal)}; {spread_text}"
        )
    axis, n_pairs, concordance = _rotation_axis(traj.quat_xyzw)
    if n_pairs >= _ROT_MIN_PAIRS and concordance >= _ROT_MIN_CONCORDANCE:
        axis = _orient(axis)
        return VerticalChoice(
            axis,
            f"auto: rotation axis ≈ {_axis_text(axis)}; {n_pairs} pairs, "
            f"concordance {concordance:.3f}; positions span no plane ({spread_text})",
        )
    return VerticalChoice(
        normal,
        f"auto: weak plane fit normal ≈ {_axis_text(normal)}; positions span no plane "
        f"({spread_text}) and rotations share no axis ({n_pairs} pairs, concordance "
        f"{concordance:.3f}): set evaluation.vertical",
    )


def planar_track(
    traj: Trajectory3D, up: ArrayLike, forward_axis: ArrayLike | None = None
) -> PlanarTrack:
    """Project ground truth onto the plane ⟂ ``up``.

    The heading is that of a body axis v (in the world: R v) projected onto (e1, e2):
    ψ = atan2(v·e2, v·e1), unwrapped. By default v is the body axis most perpendicular
    to ``up`` on average: for planar motion every body axis ⟂ up turns by the same Δψ,
    which is all the paper's heading errors need. The absolute yaw is then that axis's,
    which may differ from the VO heading by a constant (π/2 if it picks the camera's x
    instead of its optical z): metrics that use the absolute heading (RPE translation,
    drift) need ``forward_axis``, the body-frame axis the VO heading refers to
    (``(0, 0, 1)`` for a camera-optical-frame ground truth such as TUM's).

    Args:
        traj: ground truth in the mocap world.
        up: (3,) vertical (normalised here).
        forward_axis: (3,) body-frame axis whose heading is the yaw, or None.
    """
    basis = plane_basis(up)
    xy = traj.position_m @ basis[:2].T
    height = traj.position_m @ basis[2]
    if len(traj) == 0:
        return PlanarTrack(traj.stamp_ns, xy, np.zeros(0), height)
    from scipy.spatial.transform import Rotation

    quat = traj.quat_xyzw
    axis = heading_axis(traj, up, forward_axis)
    yaw = np.empty(len(traj))
    for part in _chunks(len(traj)):
        v = Rotation.from_quat(quat[part]).apply(axis)
        yaw[part] = np.arctan2(v @ basis[1], v @ basis[0])
    return PlanarTrack(traj.stamp_ns, xy, np.unwrap(yaw), height)


def heading_axis(
    traj: Trajectory3D, up: ArrayLike, forward_axis: ArrayLike | None = None
) -> NDArray[np.float64]:
    """The body-frame axis whose heading `planar_track` reads: ``forward_axis`` (unit), or
    by default the body axis most perpendicular to ``up`` on average over ``traj``.

    Raises:
        EvaluationError: ``forward_axis`` is zero, or it is None and ``traj`` is empty.
    """
    if forward_axis is not None:
        return _unit(forward_axis, "forward_axis")
    if len(traj) == 0:
        raise EvaluationError(f"{traj.source}: no poses to choose a heading axis from")
    from scipy.spatial.transform import Rotation

    up_unit = _unit(up, "up")
    # Σ |body axis · up| per axis: up in body coordinates, a chunk at a time
    tilt = np.zeros(3)
    for part in _chunks(len(traj)):
        tilt += np.abs(Rotation.from_quat(traj.quat_xyzw[part]).apply(up_unit, inverse=True)).sum(0)
    axis: NDArray[np.float64] = np.eye(3)[int(np.argmin(tilt))]
    return axis


def savgol_window_samples(stamp_ns: NDArray[np.int64], window_s: float) -> int:
    """Savitzky–Golay window in samples for ``window_s`` at the median rate of ``stamp_ns``.

    Returns:
        An odd count ≥ 5 (quadratic fit + 2), or 0 when nothing can be smoothed (fewer
        than 5 samples or ``window_s`` ≤ 0).
    """
    if window_s <= 0 or stamp_ns.shape[0] < _SAVGOL_MIN_WINDOW:
        return 0
    step_s = float(np.median(np.diff(stamp_ns))) * 1e-9
    samples = round(window_s / step_s)
    samples += 1 - samples % 2  # odd: symmetric about the centre sample (zero phase)
    return max(samples, _SAVGOL_MIN_WINDOW)


def _smooth_segment(
    t_s: NDArray[np.float64],
    data: Sequence[NDArray[np.float64]],
    step_s: float,
    window: int,
    out: NDArray[np.float64],
) -> None:
    """Savitzky–Golay on a uniform grid at ``step_s`` over one gap-free segment: the
    columns ``data`` (each (k,), at ``t_s``) smoothed into ``out`` (k, len(data)).

    Resampling makes the filter exact in time for jittered stamps and is the identity on
    uniform ones. A segment shorter than 5 grid samples is copied as is. A column is
    resampled, filtered and read back into ``out`` before the next is resampled
    (:func:`~vo_eval.eval.filters.savgol_columns`): beside ``out`` the segment holds a
    few columns, no array of its width.
    """
    m = round((t_s[-1] - t_s[0]) / step_s) + 1
    window = min(window, m - 1 + m % 2)  # the largest odd count ≤ m
    if window < _SAVGOL_MIN_WINDOW:
        for j, col in enumerate(data):
            out[:, j] = col
        return
    grid = np.linspace(t_s[0], t_s[-1], m)
    # The filter's fits at the two ends read the first and last window of the grid;
    # resampled there alone, as everywhere (interpolation is point by point).
    first, last = grid[:window], grid[m - window :]
    ends = (np.column_stack([np.interp(first, t_s, col) for col in data]),
            np.column_stack([np.interp(last, t_s, col) for col in data]))  # fmt: skip
    resampled = (np.interp(grid, t_s, col) for col in data)  # one column at a time
    for j, smoothed in enumerate(savgol_columns(resampled, ends, m, window, _SAVGOL_ORDER)):
        out[:, j] = np.interp(t_s, grid, smoothed)


def _segments(t_s: NDArray[np.float64]) -> tuple[float, list[slice]]:
    """The median sampling interval of ``t_s`` and its gap-free segments (slices): split
    where an interval exceeds 2.5 median intervals."""
    dt_s = np.diff(t_s)
    step_s = float(np.median(dt_s))
    cuts = [0, *(np.flatnonzero(dt_s > _SEGMENT_GAP_FACTOR * step_s) + 1).tolist(), len(t_s)]
    return step_s, [slice(a, b) for a, b in itertools.pairwise(cuts)]


def smooth_track(track: PlanarTrack, window_s: float, mode: Smoothing) -> PlanarTrack:
    """Zero-phase smoothing of the planar ground truth before differencing (SPEC).

    ``SAVGOL``: local quadratic (Savitzky–Golay) over ``window_s`` of position, unwrapped
    yaw and height, window = `savgol_window_samples` at the median rate. The track is
    split at sampling gaps > 2.5 median intervals (dropouts; never smoothed across) and
    each segment is resampled to a uniform grid, filtered and interpolated back, so
    jitter does not matter (TUM fr1 mocap: 100 Hz, |Δt/median − 1| ≤ 2 % for 95 % and
    ≤ 8 % for 99 % of intervals, from 0.1 ms stamp rounding, and a few dropouts up to
    0.13 s). A segment shorter than 5 samples passes through. ``NONE`` passes through.

    Args:
        track: planar ground truth.
        window_s: full window length, s.
        mode: the smoothing.
    """
    window = savgol_window_samples(track.stamp_ns, window_s)
    if mode is Smoothing.NONE or window == 0:
        return track
    t_s = (track.stamp_ns - track.stamp_ns[0]).astype(np.float64) * 1e-9
    step_s, segments = _segments(t_s)
    data = _column_views(track)
    out = np.empty((len(track), 4))
    for seg in segments:
        _smooth_segment(t_s[seg], [col[seg] for col in data], step_s, window, out[seg])
    return PlanarTrack(track.stamp_ns, out[:, :2], out[:, 2], out[:, 3])


def _probe_track(track: PlanarTrack, columns: NDArray[np.float64]) -> PlanarTrack:
    """``track``'s stamps carrying four probe signals (n, 4) as x, y, yaw and height."""
    return PlanarTrack(track.stamp_ns, columns[:, :2], columns[:, 2], columns[:, 3])


def _column_views(track: PlanarTrack) -> list[NDArray[np.float64]]:
    """x, y, yaw and height of ``track``: views, no copy."""
    return [track.xy_m[:, 0], track.xy_m[:, 1], track.yaw_rad, track.out_of_plane_m]


def _columns(track: PlanarTrack) -> NDArray[np.float64]:
    return np.column_stack([track.xy_m, track.yaw_rad, track.out_of_plane_m])


def _robust_sigma(r2: NDArray[np.float64], expected: NDArray[np.float64]) -> float:
    """σ from residuals r² whose expectations are ``expected`` · σ² (trimmed, see _NOISE_TRIM)."""
    z2 = r2 / expected
    scale2 = float(np.median(z2)) / _CHI2_1_MEDIAN
    keep = z2 <= _NOISE_TRIM**2 * scale2  # all False when a residual is NaN
    if not np.any(keep):
        return math.nan
    return float(np.sqrt(np.sum(r2[keep]) / np.sum(expected[keep])))


def ground_truth_noise(
    raw: PlanarTrack,
    frame_stamps_ns: NDArray[np.int64],
    window_s: float,
    mode: Smoothing,
    max_gap_s: float,
) -> GroundTruthNoise:
    """Mocap noise σ from the trial's own smoothing residual, and the path it alone makes.

    Everything between the raw samples and the evaluated steps is linear in the data:
    the Savitzky–Golay residual ``r = n − S n`` and the step ``Δ_k = ν_k − ν_{k−1}`` of
    the smoothed track interpolated at the frames, ``ν = I S n``. For white noise of σ,
    ``E[r_i²] = σ² ‖(1 − S)_i‖²`` (``σ² (1 − h0)`` in the interior, h0 the filter's
    centre coefficient: 0.849 σ² for the default 15 samples) and ``Var Δ_k = σ² ‖(I S D)_k‖²``.
    These row norms are computed exactly — edges, dropouts, jitter included — by running
    the very `smooth_track` and `interpolate_track` on P comb probes (1 at the samples
    ≡ c mod P): a row reading fewer than P consecutive samples meets each comb once, so
    Σ_c (row · comb_c)² is its squared norm. Steps whose two frames read disjoint samples
    (after an excluded stretch) take ``Var ν_k + Var ν_{k−1}``.

    σ: ``Σ r² / Σ E[r²]/σ²`` over the samples within the frames' span, residuals beyond
    4 robust σ left out. A smooth motion leaks little into the residual (a quadratic fit
    is exact at its centre up to the 4th derivative: ~10 nm on a 0.3 m/s circle).

    Args:
        raw: the planar ground truth before smoothing.
        frame_stamps_ns: (m,) the evaluated frames (all within ``max_gap_s`` of a sample).
        window_s, mode: the smoothing the evaluation uses (σ always comes from a
            Savitzky–Golay residual over ``window_s``, whatever ``mode``).
        max_gap_s: as for `interpolate_track`.

    Returns:
        The estimate; NaN throughout (``n_samples`` 0) when there is no window to fit
        (fewer than 5 samples, ``window_s`` ≤ 0), a window over 201 samples, or no
        residual in the span.
    """
    frames = np.asarray(frame_stamps_ns, dtype=np.int64).reshape(-1)
    n = len(raw)
    window = min(savgol_window_samples(raw.stamp_ns, window_s), n)  # segments are ≤ n long
    nan = GroundTruthNoise(math.nan, math.nan, math.nan, math.nan, 0)
    if window == 0 or window > _NOISE_MAX_WINDOW or frames.shape[0] == 0:
        return nan
    margin = window + _SUPPORT_MARGIN  # ν_k reads samples [lo_k − margin, hi_k + margin]
    period = 4 * margin + 4  # > the widest Δ_k of two frames that may share samples
    expected_r2 = np.zeros(n)
    expected_frame = np.zeros(frames.shape[0])
    expected_step = np.zeros(max(frames.shape[0] - 1, 0))
    # One (n, 4) probe and its smoothing at a time; the residual is formed in the
    # probe's own array once nothing reads it any more (the temporaries stay a few
    # (n, 4) arrays however long the trial).
    combs = np.empty((n, 4))
    comb_phase = (np.arange(n) % period).astype(np.min_scalar_type(period))  # i is on comb i mod P
    for first in range(0, min(period, n), 4):  # combs from c ≥ n are empty
        for j in range(4):
            combs[:, j] = comb_phase == first + j
        probe = _probe_track(raw, combs)
        fitted = smooth_track(probe, window_s, Smoothing.SAVGOL)
        evaluated = fitted if mode is Smoothing.SAVGOL else smooth_track(probe, window_s, mode)
        at = _columns(interpolate_track(evaluated, frames, max_gap_s)[0])
        del evaluated
        expected_frame += np.sum(at**2, axis=1)
        expected_step += np.sum(np.diff(at, axis=0) ** 2, axis=1)
        del at  # not held through the next probe's smoothing
        for j, col in enumerate(_column_views(fitted)):
            combs[:, j] -= col
        del fitted, col  # the last column view would keep the fit alive into the next probe
        combs **= 2
        expected_r2 += np.sum(combs, axis=1)
    del combs, comb_phase, probe
    right = np.clip(np.searchsorted(raw.stamp_ns, frames, side="left"), 0, n - 1)
    left = np.clip(right - 1, 0, n - 1)
    disjoint = left[1:] - right[:-1] > 2 * margin
    expected_step = np.where(
        disjoint, expected_frame[1:] + expected_frame[:-1], expected_step
    )

    used = (raw.stamp_ns >= frames[0]) & (raw.stamp_ns <= frames[-1]) & (expected_r2 > 0.0)
    if not np.any(used):
        return nan
    e = expected_r2[used]
    del expected_r2
    # The squared residuals of x, y and yaw (not height) in the span, nothing else of n.
    smoothed = smooth_track(raw, window_s, Smoothing.SAVGOL)
    fits = _column_views(smoothed)
    r2 = [(col[used] - fits[j][used]) ** 2 for j, col in enumerate(_column_views(raw)[:3])]
    del smoothed, fits
    sigma_xy = _robust_sigma(np.concatenate(r2[:2]), np.concatenate([e, e]))
    sigma_yaw = _robust_sigma(r2[2], e)
    step_sd = np.sqrt(expected_step)
    return GroundTruthNoise(
        position_sigma_m=sigma_xy,
        yaw_sigma_rad=sigma_yaw,
        distance_m=float(np.sqrt(np.pi / 2.0) * sigma_xy * np.sum(step_sd)),  # Rayleigh mean
        heading_rad=float(np.sqrt(2.0 / np.pi) * sigma_yaw * np.sum(step_sd)),  # half-normal
        n_samples=int(np.count_nonzero(used)),
    )


def interpolate_track(
    track: PlanarTrack, stamps_ns: ArrayLike, max_gap_s: float
) -> tuple[PlanarTrack, NDArray[np.bool_]]:
    """The ground truth at the VO frame times (SPEC: linear position, shortest-arc yaw).

    Interpolating the unwrapped yaw linearly is the shortest arc between neighbouring
    samples (≤ π apart at mocap rates), also across ±π.

    Args:
        track: planar ground truth, stamps increasing.
        stamps_ns: (m,) int64 query times.
        max_gap_s: a query is invalid when its nearest ground-truth sample is farther.

    Returns:
        The track at ``stamps_ns`` (NaN where invalid) and valid (m,) bool: inside the
        ground-truth span (ends included) and within ``max_gap_s`` of a sample.
    """
    q = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    n, m = len(track), q.shape[0]
    if n == 0:
        nan = np.full(m, np.nan)
        return PlanarTrack(q, np.full((m, 2), np.nan), nan, nan.copy()), np.zeros(m, dtype=bool)
    gt = track.stamp_ns
    right = np.clip(np.searchsorted(gt, q, side="left"), 0, n - 1)
    left = np.clip(right - 1, 0, n - 1)
    nearest_ns = np.minimum(np.abs(q - gt[left]), np.abs(gt[right] - q))
    valid = (q >= gt[0]) & (q <= gt[-1]) & (nearest_ns <= round(max_gap_s * 1e9))
    # Relative times keep ns precision in float64 (absolute epoch ns would not).
    tg = (gt - gt[0]).astype(np.float64)
    tq = (q - gt[0]).astype(np.float64)
    out = np.empty((m, 4))
    for j, col in enumerate(_column_views(track)):  # a column at a time: no (n, 4) copy
        out[:, j] = np.interp(tq, tg, col)
    out[~valid] = np.nan
    return PlanarTrack(q, out[:, :2], out[:, 2], out[:, 3]), valid


def planarity(
    traj: Trajectory3D, up: ArrayLike, start_ns: int | None = None, end_ns: int | None = None
) -> Planarity:
    """Out-of-plane motion and tilt change of the ground truth over a trial window.

    Tilt change at t: the swing angle of the world-frame relative rotation
    Q = R(t) R(t0)ᵀ = swing · twist, twist about up. With q = (v, w) and a = v·up,
    cos(θ_swing/2) = √(w² + a²). This equals the angle between up and Q·up, i.e. how
    far the body axis that was vertical at t0 has tipped; a yaw about up contributes 0,
    and a camera mounted at a constant pitch contributes 0 too.

    Args:
        traj: ground truth.
        up: (3,) vertical.
        start_ns, end_ns: the trial window, both ends included; None = open.

    Raises:
        EvaluationError: no ground-truth sample in the window.
    """
    u = _unit(up, "up")
    mask = np.ones(len(traj), dtype=bool)
    if start_ns is not None:
        mask &= traj.stamp_ns >= start_ns
    if end_ns is not None:
        mask &= traj.stamp_ns <= end_ns
    if not np.any(mask):
        raise EvaluationError(
            f"{traj.source}: no ground-truth sample in the window [{start_ns}, {end_ns}] ns"
        )
    height = traj.position_m[mask] @ u
    quat = traj.quat_xyzw[mask]
    from scipy.spatial.transform import Rotation

    start_inv = Rotation.from_quat(quat[0]).inv()
    swing_deg = np.empty(quat.shape[0])
    for part in _chunks(quat.shape[0]):
        q = (Rotation.from_quat(quat[part]) * start_inv).as_quat()  # (k, 4) xyzw
        along = q[:, :3] @ u
        perp = np.linalg.norm(q[:, :3] - along[:, None] * u, axis=1)
        swing_deg[part] = np.degrees(2.0 * np.arctan2(perp, np.hypot(q[:, 3], along)))
    return Planarity(
        out_of_plane_range_m=float(np.ptp(height)),
        tilt_rms_deg=float(np.sqrt(np.mean(swing_deg**2))),
        tilt_max_deg=float(np.max(swing_deg)),
        n_samples=int(np.count_nonzero(mask)),
    )


def is_planar(result: Planarity, cfg: EvaluationConfig) -> tuple[bool, str]:
    """Whether a trial is planar enough for the paper's model.

    Returns:
        (planar, warning): the warning names each exceeded number and its threshold
        (``cfg.planar_max_out_of_plane_m``, ``cfg.planar_max_tilt_deg``); "" when planar.
    """
    problems = []
    if result.out_of_plane_range_m > cfg.planar_max_out_of_plane_m:
        problems.append(
            f"out-of-plane range {result.out_of_plane_range_m:.3g} m > "
            f"{cfg.planar_max_out_of_plane_m:.3g} m"
        )
    if result.tilt_rms_deg > cfg.planar_max_tilt_deg:
        problems.append(
            f"tilt RMS {result.tilt_rms_deg:.2f}° > {cfg.planar_max_tilt_deg:.3g}° "
            f"(max {result.tilt_max_deg:.2f}°)"
        )
    if problems:
        return False, "not planar: " + "; ".join(problems)
    return True, ""
