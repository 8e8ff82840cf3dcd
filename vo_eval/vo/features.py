"""Features: detect on the colour image, undistort, back-project (E3), drop, level.

The paper uses SURF, which is not in OpenCV's free build; the detectors here are
the ones opencv-python-headless ships. Descriptors are not needed: matching is
purely spatial (Section IV-C).

Two ways to find a feature again in the next frame (``matching.correspondence``):
re-detection (the paper: features detected anew, depth read at the detected pixel,
matched in 3-D) and tracking (:meth:`FeatureExtractor.track`: pyramidal Lucas–Kanade
from the previous frame's features into the current image, depth at both ends from a
local inverse-depth plane at the exact sub-pixel position, :func:`plane_depth`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from vo_eval.config import (
    CameraConfig,
    Correspondence,
    Detector,
    ExtrinsicConfig,
    FeatureConfig,
    SensorConfig,
)
from vo_eval.errors import ConfigError
from vo_eval.malloc import retain_freed_memory
from vo_eval.vo.sensor import inverse_depth_error, location_errors_m, slope_depth_error_m


@dataclass(frozen=True)
class FrameImages:
    """What tracking needs of a frame: its grey image (H, W) uint8 smoothed by
    ``features.track_smoothing_px``, its registered depth (H, W) float32 in m, and the
    resolution of that depth (:func:`depth_step_m`)."""

    gray: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    depth_step_m: float = 0.0


def depth_step_m(depth_m: NDArray[np.float32]) -> float:
    """The resolution the depth image was stored with, m; 0 when it shows none.

    A 16-bit depth image holds whole raw units (TUM: 1/5000 m, ROS 16UC1: 1 mm) however
    its values reach us (PNG, a bag's 32FC1 copy of it): every difference between two
    readings is a whole number of units. The smaller of two such differences is taken:
    the smallest nonzero one between horizontal neighbours (every 8th row: surfaces
    seen nearly level step by one unit) and between the distinct values of a sample
    (every 8th pixel of every 8th row: a scene spans consecutive units). A sensor's float depth
    gives a negligible step. Read from the data, not from ``camera.depth_scale``, which a
    log's CameraInfo may state for another encoding.
    """
    rows = depth_m[::8]
    ok = (rows > 0) & (rows < np.inf)  # a positive finite reading
    with np.errstate(invalid="ignore"):  # inf − inf: a pair that ``ok`` leaves out anyway
        pair = np.abs(np.subtract(rows[:, 1:], rows[:, :-1], dtype=np.float64))
    pair = np.where((pair > 0) & ok[:, 1:] & ok[:, :-1], pair, np.inf)
    values = np.unique(np.asarray(rows[:, ::8][ok[:, ::8]], dtype=np.float64))
    step = min(float(pair.min(initial=np.inf)), float(np.min(np.diff(values), initial=np.inf)))
    return step if step < np.inf else 0.0


@dataclass(frozen=True)
class Features:
    """The usable features of one frame.

    Attributes:
        uv_px: (N, 2) pixel coordinates (as detected or tracked, distorted).
        xyz_m: (N, 3) locations in the level base frame (x right, y down, z forward), m.
        err_m: (N, 3) location error bounds [dx, dy, dz] in the base frame (E2/E5/E6), m.
        n_detected: features found by the detector before the drop rules.
        images: the frame's images when features are tracked, else None.
    """

    uv_px: NDArray[np.float64]
    xyz_m: NDArray[np.float64]
    err_m: NDArray[np.float64]
    n_detected: int
    images: FrameImages | None = None

    def __len__(self) -> int:
        return int(self.xyz_m.shape[0])


def make_detector(cfg: FeatureConfig) -> cv2.Feature2D | None:
    """An OpenCV detector object for ``cfg.detector`` (None for GFTT, which is a function)."""
    if cfg.detector is Detector.GFTT:
        return None
    if cfg.detector is Detector.FAST:
        return cv2.FastFeatureDetector.create(threshold=cfg.fast_threshold)
    if cfg.detector is Detector.ORB:
        return cv2.ORB.create(nfeatures=cfg.max_features)
    if cfg.detector is Detector.SIFT:
        return cv2.SIFT.create(nfeatures=cfg.max_features)
    raise ConfigError(f"features.detector = {cfg.detector!r} is not supported")


def detect_keypoints(
    gray: NDArray[np.uint8], cfg: FeatureConfig, detector: cv2.Feature2D | None = None
) -> NDArray[np.float64]:
    """Detect up to ``cfg.max_features`` keypoints, strongest first.

    Returns:
        (N, 2) pixel coordinates (u, v).
    """
    # The detector's temporaries stay mapped from one frame to the next, on whichever
    # thread detects (a process setting, made at the first call).
    retain_freed_memory()
    if cfg.detector is Detector.GFTT:
        pts = cv2.goodFeaturesToTrack(
            gray,
            maxCorners=cfg.max_features,
            qualityLevel=cfg.quality_level,
            minDistance=cfg.min_distance_px,
        )
        if pts is None:
            return np.zeros((0, 2))
        return np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    det = detector if detector is not None else make_detector(cfg)
    assert det is not None
    kps = det.detect(gray, None)
    if not kps:
        return np.zeros((0, 2))
    response = np.fromiter((k.response for k in kps), dtype=np.float64, count=len(kps))
    best = np.argsort(-response, kind="stable")[: cfg.max_features]
    chosen: NDArray[np.float64] = np.array([kps[i].pt for i in best.tolist()], dtype=np.float64)
    return chosen.reshape(-1, 2)


def camera_matrix(camera: CameraConfig) -> NDArray[np.float64]:
    """The 3×3 pinhole matrix K."""
    return np.array([[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0.0, 0.0, 1.0]])


def undistort_pixels(uv_px: NDArray[np.float64], camera: CameraConfig) -> NDArray[np.float64]:
    """Remove lens distortion from pixel coordinates (not from the image).

    Returns:
        (N, 2) ideal pinhole pixel coordinates with the same K.
    """
    if uv_px.shape[0] == 0 or not any(camera.distortion):
        return uv_px
    k = camera_matrix(camera)
    dist = np.asarray(camera.distortion, dtype=np.float64)
    out = cv2.undistortPoints(uv_px.reshape(-1, 1, 2), k, dist, P=k)
    ideal: NDArray[np.float64] = np.asarray(out, dtype=np.float64).reshape(-1, 2)
    return ideal


def back_project(
    uv_px: NDArray[np.float64], z_m: NDArray[np.float64], camera: CameraConfig
) -> NDArray[np.float64]:
    """E3: ``x = z (u − u0)/fx``, ``y = z (v − v0)/fy``.

    Returns:
        (N, 3) points in the camera optical frame, m.
    """
    x = z_m * (uv_px[:, 0] - camera.cx) / camera.fx  # E3
    y = z_m * (uv_px[:, 1] - camera.cy) / camera.fy  # E3
    return np.stack([x, y, z_m], axis=1)


def camera_to_base_rotation(extrinsic: ExtrinsicConfig) -> NDArray[np.float64]:
    """Rotation taking camera-optical coordinates into the level base frame.

    ``R = Rx(−pitch) · Rz(roll)``: a camera pitched down by φ has its optical axis at
    (0, sin φ, cos φ) in the base frame (y is down); roll turns the image clockwise
    as seen from behind the camera for positive values.
    """
    cp, sp = np.cos(extrinsic.pitch_rad), np.sin(extrinsic.pitch_rad)
    cr, sr = np.cos(extrinsic.roll_rad), np.sin(extrinsic.roll_rad)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cp, sp], [0.0, -sp, cp]])  # Rx(−pitch)
    rz = np.array([[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]])
    rot: NDArray[np.float64] = rx @ rz
    return rot


def base_extrinsic(extrinsic: ExtrinsicConfig) -> NDArray[np.float64]:
    """E (4, 4) with p_base = E p_cam: the rotation and offset the VO's features take
    (:class:`FeatureExtractor`)."""
    e = np.eye(4)
    e[:3, :3] = camera_to_base_rotation(extrinsic)
    e[:3, 3] = extrinsic.offset_m
    return e


def level_from_gravity(gravity_cam: NDArray[np.float64]) -> ExtrinsicConfig:
    """Pitch and roll that make ``gravity_cam`` (the down direction seen in the camera
    optical frame, any length) point along the base frame's +y (down)."""
    g = np.asarray(gravity_cam, dtype=np.float64)
    g = g / np.linalg.norm(g)
    # With R = Rx(−p)·Rz(r) and R g = (0, 1, 0): roll from the x–y components, then pitch.
    roll = float(np.arctan2(g[0], g[1]))
    pitch = float(np.arctan2(g[2], np.hypot(g[0], g[1])))
    return ExtrinsicConfig(pitch_rad=pitch, roll_rad=roll)


def refine_subpixel(gray: NDArray[np.uint8], uv_px: NDArray[np.float64]) -> NDArray[np.float64]:
    """Corner positions refined to sub-pixel accuracy (``cv2.cornerSubPix``, 5×5 window).

    Integer corners put a 3-D point up to half a pixel off the textured point it stands
    for; on a surface seen at a grazing angle (the floor) that is centimetres of depth.
    """
    pts = np.ascontiguousarray(uv_px, dtype=np.float32).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.01)
    refined = cv2.cornerSubPix(gray, pts, (2, 2), (-1, -1), criteria)
    out = np.asarray(refined, dtype=np.float64).reshape(-1, 2)
    # A refinement that wanders more than a pixel found a different corner: keep the
    # detection there.
    moved = np.linalg.norm(out - uv_px, axis=1) > 1.0
    out[moved] = uv_px[moved]
    return out


def sample_depth(
    depth_m: NDArray[np.float32], uv_px: NDArray[np.float64], edge_rel: float
) -> NDArray[np.float64]:
    """Depth at sub-pixel positions: bilinear between the 4 neighbouring pixels where
    they are all valid and agree within ``edge_rel`` (relative), else the nearest pixel
    (an object edge or a hole: interpolating across it would invent a surface).

    Returns:
        (N,) depth in m; 0 or NaN where the sensor has no reading.
    """
    h, w = depth_m.shape
    u = np.clip(uv_px[:, 0], 0.0, w - 1.0)
    v = np.clip(uv_px[:, 1], 0.0, h - 1.0)
    near = depth_m[np.rint(v).astype(np.intp), np.rint(u).astype(np.intp)].astype(np.float64)
    if edge_rel <= 0:
        return near
    c0 = np.minimum(np.floor(u).astype(np.intp), w - 2)
    r0 = np.minimum(np.floor(v).astype(np.intp), h - 2)
    fu, fv = u - c0, v - r0
    quad = np.stack(
        [depth_m[r0, c0], depth_m[r0, c0 + 1], depth_m[r0 + 1, c0], depth_m[r0 + 1, c0 + 1]],
        axis=1,
    ).astype(np.float64)
    lo, hi = np.min(quad, axis=1), np.max(quad, axis=1)
    smooth = np.all(np.isfinite(quad), axis=1) & (lo > 0) & (hi - lo <= edge_rel * lo)
    bilinear = (
        quad[:, 0] * (1 - fu) * (1 - fv)
        + quad[:, 1] * fu * (1 - fv)
        + quad[:, 2] * (1 - fu) * fv
        + quad[:, 3] * fu * fv
    )
    return np.where(smooth, bilinear, near)


@dataclass(frozen=True)
class LocalDepth:
    """Depth at sub-pixel positions from a local plane in inverse depth.

    Attributes:
        z_m: (N,) depth of the plane at the position, m; NaN where there is no fit.
        dz_du, dz_dv: (N,) the plane's depth gradient at the position, m/px.
        flat: (N,) the window is one plane within the sensor noise.
    """

    z_m: NDArray[np.float64]
    dz_du: NDArray[np.float64]
    dz_dv: NDArray[np.float64]
    flat: NDArray[np.bool_]


# A window is not one plane when its curvature is significant at this level (F-test).
CURVATURE_SIGNIFICANCE = 1e-3


@dataclass(frozen=True)
class _Design:
    """Least-squares operators of a full ``window²`` grid (offsets from its centre pixel,
    flattened row by row) and the thresholds of :func:`plane_depth`.

    Attributes:
        plane, quad: (n, 3) and (n, 6) bases ``1, u, v`` and ``1, u, v, u², uv, v²``.
        plane_pinv, quad_pinv: their pseudo-inverses, (3, n) and (6, n).
        quad_outer: (n, 36) ``quad[i] ⊗ quad[i]`` flattened: a window's normal matrix
            is ``mask @ quad_outer`` (small integers, so exact in any order); the plane's
            is its top-left 3 × 3 block.
        hat: ``max_i Σ_j |H_ij|`` of the plane's hat matrix: a fitted value is
            ``Σ_j H_ij w_j``, so readings each off by at most ``e`` from a true plane
            leave residuals of at most ``(1 + hat) e``.
        f_crit: (n + 1,) F(3, d) quantile at 1 − :data:`CURVATURE_SIGNIFICANCE` for
            d = 0 … n residual degrees of freedom (NaN below 1).
    """

    plane: NDArray[np.float64]
    quad: NDArray[np.float64]
    plane_pinv: NDArray[np.float64]
    quad_pinv: NDArray[np.float64]
    quad_outer: NDArray[np.float64]
    hat: float
    f_crit: NDArray[np.float64]


@functools.lru_cache(maxsize=8)
def _window_design(window: int) -> _Design:
    from scipy import special  # here: app.executors.HEAVY_MODULES

    off = np.arange(window, dtype=np.float64) - window // 2
    vv, uu = np.meshgrid(off, off, indexing="ij")
    u, v = uu.ravel(), vv.ravel()
    plane = np.column_stack([np.ones(u.size), u, v])
    quad = np.column_stack([plane, u * u, u * v, v * v])
    hat = plane @ np.linalg.solve(plane.T @ plane, plane.T)
    dof = np.arange(u.size + 1, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        # The F(3, dof) critical value: scipy.stats.f.ppf is this function, without the
        # 0.5 s import of scipy.stats.
        f_crit = special.fdtri(3, np.where(dof >= 1, dof, np.nan), 1.0 - CURVATURE_SIGNIFICANCE)
    return _Design(
        plane=plane,
        quad=quad,
        plane_pinv=np.asarray(np.linalg.pinv(plane), dtype=np.float64),
        quad_pinv=np.asarray(np.linalg.pinv(quad), dtype=np.float64),
        quad_outer=(quad[:, :, None] * quad[:, None, :]).reshape(u.size, -1),
        hat=float(np.max(np.sum(np.abs(hat), axis=1))),
        f_crit=np.asarray(f_crit, dtype=np.float64),
    )


def _masked_fit(
    basis: NDArray[np.float64],
    gram: NDArray[np.float64],
    rhs: NDArray[np.float64],
    w: NDArray[np.float64],
    m: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Least squares of ``w`` (k, n) on ``basis`` (n, p) over the readings ``m`` (k, n),
    given the normal equations ``gram`` (k, p, p) and ``rhs`` (k, p): coefficients (k, p)
    and residuals (k, n), 0 where there is no reading."""
    try:
        coef = np.asarray(np.linalg.solve(gram, rhs[..., None])[..., 0], dtype=np.float64)
    except np.linalg.LinAlgError:
        # A window whose readings leave the basis degenerate (all on a few rows): the
        # least-norm fits instead of an exception mid-frame.
        coef = np.asarray((np.linalg.pinv(gram) @ rhs[..., None])[..., 0], dtype=np.float64)
    return coef, (w - coef @ basis.T) * m


@dataclass(frozen=True)
class _WindowFits:
    """The least-squares fits of the windows of :func:`plane_depth` that have one.

    Attributes:
        rows: (f,) the windows fitted (all readings valid, or at least half and 12).
        n_valid: (f,) their valid readings.
        coef: (f, 3) the plane's coefficients ``a, b_u, b_v`` in ``w = a + b_u u + b_v v``.
        res_max: (f,) the plane's largest absolute residual.
        rss_plane, rss_quad: (f,) the residual sums of squares of the plane and the quadric.
    """

    rows: NDArray[np.intp]
    n_valid: NDArray[np.intp]
    coef: NDArray[np.float64]
    res_max: NDArray[np.float64]
    rss_plane: NDArray[np.float64]
    rss_quad: NDArray[np.float64]


def _fit_windows(
    inv: NDArray[np.float64], valid: NDArray[np.bool_], design: _Design
) -> _WindowFits:
    """Plane and quadric fits of the windows ``inv`` (k, n) over their ``valid`` readings."""
    plane, quad = design.plane, design.quad
    n_win = plane.shape[0]
    k = inv.shape[0]
    count = np.count_nonzero(valid, axis=1)
    coef = np.full((k, 3), np.nan)
    res_max, rss_p, rss_q = np.full(k, np.nan), np.full(k, np.nan), np.full(k, np.nan)
    enough = count >= max(0.5 * n_win, 12)
    full = np.flatnonzero(count == n_win)  # the common case: fixed operators for the grid
    if full.size:
        inv_f = inv[full]
        coef[full] = coef_f = inv_f @ design.plane_pinv.T
        res_f = inv_f - coef_f @ plane.T
        res_max[full], rss_p[full] = np.max(np.abs(res_f), axis=1), np.sum(res_f**2, axis=1)
        rss_q[full] = np.sum((inv_f - (inv_f @ design.quad_pinv.T) @ quad.T) ** 2, 1)
    part = np.flatnonzero(enough & (count < n_win))
    if part.size:
        inv_m, m = inv[part], valid[part].astype(np.float64)
        gram = (m @ design.quad_outer).reshape(part.size, 6, 6)
        rhs = np.einsum("np,kn->kp", quad, inv_m)
        coef[part], res_m = _masked_fit(plane, gram[:, :3, :3], rhs[:, :3], inv_m, m)
        res_max[part], rss_p[part] = np.max(np.abs(res_m), axis=1), np.sum(res_m**2, axis=1)
        rss_q[part] = np.sum(_masked_fit(quad, gram, rhs, inv_m, m)[1] ** 2, axis=1)
    rows = np.flatnonzero(enough | (count == n_win))
    return _WindowFits(rows, count[rows], coef[rows], res_max[rows], rss_p[rows], rss_q[rows])


def plane_depth(
    depth_m: NDArray[np.float32],
    uv_px: NDArray[np.float64],
    window_px: int,
    tolerance_w: Callable[[NDArray[np.float64]], NDArray[np.float64]],
) -> LocalDepth:
    """Depth at sub-pixel positions from the least-squares plane in inverse depth.

    ``w = 1/z`` is affine in the image across any plane (``n · X = c`` gives
    ``w = n · (u − u0, v − v0, f)/(c f)``), so a plane through the window's valid readings
    of ``w`` gives the depth at the exact position (``1/w``) and its gradient
    (``∂z/∂u = −z² ∂w/∂u``). The window counts as one surface when

    - every residual is within what the sensor's bound allows,
      ``(1 + max Σ|H|) · tolerance_w(z)`` (``H`` the fit's hat matrix): edges, holes;
    - and it is not curved: adding the quadratic terms does not reduce the residual
      significantly (F-test at :data:`CURVATURE_SIGNIFICANCE`, the noise taken from the
      window itself but not below ``tolerance_w / 3``, the σ of the sensor model).
      A crease (floor meets a wall or a box) is continuous in depth, and its bend can be
      well inside E2's bound for one reading, yet it is many standard deviations of the
      window's fit; the plane fitted across it reads the wrong depth near it.

    Windows with fewer than half their pixels valid, and windows that leave the image,
    have no fit.

    Args:
        depth_m: (H, W) depth image, m (0 or NaN: no reading).
        uv_px: (N, 2) positions (u, v), px.
        window_px: odd window size.
        tolerance_w: the largest error of one reading in inverse depth at depth z (1/m).

    Returns:
        The fitted depths; ``flat`` False and the depth NaN where there is no fit,
        ``flat`` False but the fit kept where it is not one plane.
    """
    n = uv_px.shape[0]
    h, w = depth_m.shape
    r = window_px // 2
    out = LocalDepth(
        np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan), np.zeros(n, dtype=bool)
    )
    if n == 0:
        return out
    finite = np.all(np.isfinite(uv_px), axis=1)
    cu = np.rint(np.where(finite, uv_px[:, 0], -1.0)).astype(np.intp)
    cv = np.rint(np.where(finite, uv_px[:, 1], -1.0)).astype(np.intp)
    inside = np.flatnonzero((cu >= r) & (cu < w - r) & (cv >= r) & (cv < h - r))
    if inside.size == 0:
        return out
    # Every window of the image as a strided view (no copy), gathered at the windows'
    # top-left corners (sliding_window_view, without its per-call checks).
    s_v, s_u = depth_m.strides
    windows = np.lib.stride_tricks.as_strided(
        depth_m, (h - 2 * r, w - 2 * r, window_px, window_px), (s_v, s_u, s_v, s_u),
        writeable=False,
    )
    patch = windows[cv[inside] - r, cu[inside] - r].reshape(inside.size, -1).astype(np.float64)
    valid = np.isfinite(patch) & (patch > 0.0)
    inv = np.divide(1.0, patch, out=np.zeros_like(patch), where=valid)
    design = _window_design(window_px)
    fits = _fit_windows(inv, valid, design)
    sel = inside[fits.rows]
    dof = fits.n_valid - 6
    a, bu, bv = fits.coef[:, 0], fits.coef[:, 1], fits.coef[:, 2]
    du = uv_px[sel, 0] - cu[sel]
    dv = uv_px[sel, 1] - cv[sel]
    w_at = a + bu * du + bv * dv  # the plane at the exact position
    pos = w_at > 0.0
    z = np.where(pos, 1.0 / np.where(pos, w_at, 1.0), np.nan)
    out.z_m[sel] = z
    out.dz_du[sel] = -bu * z**2
    out.dz_dv[sel] = -bv * z**2
    tol = tolerance_w(z)
    within = fits.res_max <= (1.0 + design.hat) * tol
    # The noise: the window's own, but not below the sensor model's σ (E2 is a ≈3σ bound),
    # so that a sensor noisier in structure than in spread does not count as curvature.
    noise = np.maximum(fits.rss_quad / dof, (tol / 3.0) ** 2)
    f_stat = (fits.rss_plane - fits.rss_quad) / 3.0 / noise
    crit = design.f_crit[dof]
    out.flat[sel] = pos & within & (f_stat <= crit)
    return out


@dataclass(frozen=True)
class Detection:
    """What :class:`FeatureExtractor` does with one frame alone, before any state of the
    frames before it is used: the keypoints and the images tracking needs
    (:func:`detect_frame`). Computing it beforehand, where the frame is decoded, gives the
    extractor's result bit for bit.

    Attributes:
        made_with: the feature config and whether features are tracked.
        uv_px: (N, 2) keypoints, strongest first (sub-pixel refined with
            ``features.subpixel`` when re-detecting), px.
        n_detected: N.
        gray: tracking: the grey image smoothed by ``features.track_smoothing_px``
            (H, W) uint8; re-detecting: the grey image.
        depth_step_m: tracking: the frame's depth resolution (:func:`depth_step_m`), m;
            re-detecting: 0.
    """

    made_with: tuple[FeatureConfig, bool]
    uv_px: NDArray[np.float64]
    n_detected: int
    gray: NDArray[np.uint8]
    depth_step_m: float = 0.0


def detect_frame(
    bgr: NDArray[np.uint8],
    depth_m: NDArray[np.float32],
    cfg: FeatureConfig,
    tracked: bool,
    detector: cv2.Feature2D | None = None,
) -> Detection:
    """The :class:`Detection` of one frame: grey image, keypoints and, when ``tracked``,
    the smoothed image and the depth resolution (``detector``: a reusable
    :func:`make_detector` of ``cfg``, else one is made)."""
    gray = np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if bgr.ndim == 3 else bgr, np.uint8)
    uv = detect_keypoints(gray, cfg, detector)
    n_detected = uv.shape[0]
    if tracked:
        sigma = cfg.track_smoothing_px
        smooth = np.asarray(gray if sigma == 0 else cv2.GaussianBlur(gray, (0, 0), sigma),
                            np.uint8)  # already uint8: no copy
        return Detection((cfg, True), uv, n_detected, smooth, depth_step_m(depth_m))
    if cfg.subpixel and n_detected:
        uv = refine_subpixel(gray, uv)
    return Detection((cfg, False), uv, n_detected, gray)


class FeatureExtractor:
    """Turns one RGB-D frame into :class:`Features` (detector built once), and tracks
    a previous frame's features into a new frame (:meth:`track`).

    ``correspondence`` says how the features will be followed: ``REDETECT`` (the default
    here: each feature's depth is one reading at its pixel, as the paper's error model
    E2 describes and noise calibration measures) or ``TRACKED`` (depth from the local
    plane, the images kept for :meth:`track`). The runner passes
    ``matching.correspondence``.
    """

    def __init__(
        self,
        features: FeatureConfig,
        camera: CameraConfig,
        sensor: SensorConfig,
        extrinsic: ExtrinsicConfig | None = None,
        correspondence: Correspondence = Correspondence.REDETECT,
    ) -> None:
        self.cfg = features
        self.camera = camera
        self.sensor = sensor
        self.tracked = correspondence is Correspondence.TRACKED
        ext = extrinsic if extrinsic is not None else camera.extrinsic
        self.rotation = camera_to_base_rotation(ext)
        self.offset = np.asarray(ext.offset_m, dtype=np.float64)
        self.detector = make_detector(features)
        self._depth_step = np.inf  # smallest depth step seen so far (tracking)
        self._k = camera_matrix(camera)
        self._dist = np.asarray(camera.distortion if features.undistort else (), np.float64)

    def _local_depth(
        self, depth_m: NDArray[np.float32], uv: NDArray[np.float64], step_m: float
    ) -> LocalDepth:
        def tolerance_w(z_m: NDArray[np.float64]) -> NDArray[np.float64]:
            return inverse_depth_error(z_m, self.sensor, step_m)

        return plane_depth(depth_m, uv, self.cfg.plane_window_px, tolerance_w)

    def __call__(
        self,
        bgr: NDArray[np.uint8],
        depth_m: NDArray[np.float32],
        detection: Detection | None = None,
    ) -> Features:
        """Detect, look up depth, drop invalid ones, back-project and level.

        Args:
            bgr: (H, W, 3) uint8 colour image.
            depth_m: (H, W) float32 depth registered to the colour image, m.
            detection: :func:`detect_frame` of this frame, done beforehand (e.g. on the
                thread that decoded it); used when made with this extractor's feature
                config and correspondence, else detected again here.
        """
        made = detection is not None and detection.made_with == (self.cfg, self.tracked)
        det = detection if made and detection is not None else detect_frame(
            bgr, depth_m, self.cfg, self.tracked, self.detector
        )
        uv = det.uv_px
        if self.tracked:
            # Both ends of a track read depth the same way: the local plane at the exact
            # position (a corner detected at a pixel centre is one such position).
            # The recording's depth resolution: the smallest step any frame has shown (a
            # frame of few distinct depths can show a multiple of it).
            if det.depth_step_m > 0:
                self._depth_step = min(self._depth_step, det.depth_step_m)
            step = self._depth_step if np.isfinite(self._depth_step) else 0.0
            fit = self._local_depth(depth_m, uv, step)
            keep, xyz, err = self._lift(uv, np.where(fit.flat, fit.z_m, np.nan), fit)
            images = FrameImages(det.gray, depth_m, step)
            return Features(uv[keep], xyz, err, det.n_detected, images)
        n_detected = det.n_detected
        # The depth image is registered to the (distorted) colour image: look depth up
        # at the detected pixel, back-project from the undistorted one.
        z = sample_depth(depth_m, uv, self.cfg.depth_edge_rel)
        # The slope needs the plane's gradient only, not its flatness: no depth step.
        local = self._local_depth(depth_m, uv, 0.0) if self.sensor.slope_term else None
        keep, xyz, err = self._lift(uv, z, local)
        return Features(uv_px=uv[keep], xyz_m=xyz, err_m=err, n_detected=n_detected)

    def _lift(
        self, uv: NDArray[np.float64], z: NDArray[np.float64], local: LocalDepth | None
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
        """The rows with a valid depth (and slope, if used), and their base-frame points
        and location bounds."""
        keep = np.isfinite(z) & (z >= self.sensor.depth_min_m) & (z <= self.sensor.depth_max_m)
        keep &= z > 0
        slope = np.zeros(uv.shape[0])
        if local is not None and self.sensor.slope_term:
            slope = slope_depth_error_m(local.dz_du, local.dz_dv, self.sensor)
            keep &= np.isfinite(slope)  # no gradient (too few readings around): no bound
        uv, z, slope = uv[keep], z[keep], slope[keep]
        uv_ideal = undistort_pixels(uv, self.camera) if self.cfg.undistort else uv
        xyz_cam = back_project(uv_ideal, z, self.camera)
        err_cam = location_errors_m(xyz_cam, self.camera, self.sensor, slope)
        xyz = xyz_cam @ self.rotation.T + self.offset
        # Per-axis bounds in the rotated frame: |R| applied to the bound vector covers
        # the worst case of independent per-axis errors.
        err = err_cam @ np.abs(self.rotation).T
        return keep, xyz, err

    def project(self, xyz_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 2) distorted pixels of base-frame points (the inverse of the lifting);
        NaN for points not in front of the camera."""
        cam = (np.asarray(xyz_m, dtype=np.float64).reshape(-1, 3) - self.offset) @ self.rotation
        ahead = cam[:, 2] > 1e-6
        out = np.full((cam.shape[0], 2), np.nan)
        if np.any(ahead):
            pts, _ = cv2.projectPoints(cam[ahead], np.zeros(3), np.zeros(3), self._k, self._dist)
            out[ahead] = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        return out

    def track(self, prev: Features, cur: Features, guess_uv: NDArray[np.float64]) -> Features:
        """Where ``prev``'s features are in ``cur``'s frame: row i of the result is
        feature i of ``prev`` (NaN where it was lost).

        Pyramidal Lucas–Kanade (``track_window_px``, ``track_levels``) from ``prev``'s
        image, started at ``guess_uv`` (the E18 prediction projected into the image);
        depth from the current depth image's local plane at the tracked sub-pixel
        position, kept only where that window is flat (:func:`plane_depth`).

        Args:
            prev, cur: features of frames k−1 and k, made with tracking on.
            guess_uv: (N, 2) start positions in frame k (NaN: start where it was).
        """
        if prev.images is None or cur.images is None:
            raise ConfigError(
                "matching.correspondence = 'tracked' needs features made with tracking on"
            )
        n = len(prev)
        start = np.where(np.isfinite(guess_uv), guess_uv, prev.uv_px)
        uv = np.full((n, 2), np.nan)
        # Frames of another size share no pixels: every track is lost (the frame falls
        # back to the prior).
        if n and prev.images.gray.shape == cur.images.gray.shape:
            win = self.cfg.track_window_px
            found, status, _ = cv2.calcOpticalFlowPyrLK(
                prev.images.gray,
                cur.images.gray,
                prev.uv_px.astype(np.float32).reshape(-1, 1, 2),
                start.astype(np.float32).reshape(-1, 1, 2),
                winSize=(win, win),
                maxLevel=self.cfg.track_levels,
                criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01),
                flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
            )
            ok = np.asarray(status).reshape(-1) == 1
            uv[ok] = np.asarray(found, dtype=np.float64).reshape(-1, 2)[ok]
        local = self._local_depth(cur.images.depth_m, uv, cur.images.depth_step_m)
        keep, lifted, lifted_err = self._lift(uv, np.where(local.flat, local.z_m, np.nan), local)
        xyz = np.full((n, 3), np.nan)
        err = np.full((n, 3), np.nan)
        xyz[keep], err[keep] = lifted, lifted_err
        return Features(uv_px=uv, xyz_m=xyz, err_m=err, n_detected=n, images=cur.images)
