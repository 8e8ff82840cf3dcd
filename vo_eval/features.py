"""Features: detect on the colour image, undistort, back-project (E3), drop, level.

The paper uses SURF, which is not in OpenCV's free build; the detectors here are
the ones opencv-python-headless ships. Descriptors are not needed: matching is
purely spatial (Section IV-C).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from vo_eval.config import CameraConfig, Detector, ExtrinsicConfig, FeatureConfig, SensorConfig
from vo_eval.errors import ConfigError
from vo_eval.sensor import location_errors_m


@dataclass(frozen=True)
class Features:
    """The usable features of one frame.

    Attributes:
        uv_px: (N, 2) detected pixel coordinates (as detected, distorted).
        xyz_m: (N, 3) locations in the level base frame (x right, y down, z forward), m.
        err_m: (N, 3) location error bounds [dx, dy, dz] in the base frame (E2/E5/E6), m.
        n_detected: features found by the detector before the drop rules.
    """

    uv_px: NDArray[np.float64]
    xyz_m: NDArray[np.float64]
    err_m: NDArray[np.float64]
    n_detected: int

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


class FeatureExtractor:
    """Turns one RGB-D frame into :class:`Features` (detector built once)."""

    def __init__(
        self,
        features: FeatureConfig,
        camera: CameraConfig,
        sensor: SensorConfig,
        extrinsic: ExtrinsicConfig | None = None,
    ) -> None:
        self.cfg = features
        self.camera = camera
        self.sensor = sensor
        ext = extrinsic if extrinsic is not None else camera.extrinsic
        self.rotation = camera_to_base_rotation(ext)
        self.offset = np.asarray(ext.offset_m, dtype=np.float64)
        self.detector = make_detector(features)

    def __call__(self, bgr: NDArray[np.uint8], depth_m: NDArray[np.float32]) -> Features:
        """Detect, look up depth, drop invalid ones, back-project and level.

        Args:
            bgr: (H, W, 3) uint8 colour image.
            depth_m: (H, W) float32 depth registered to the colour image, m.
        """
        gray = np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if bgr.ndim == 3 else bgr, np.uint8)
        uv = detect_keypoints(gray, self.cfg, self.detector)
        n_detected = uv.shape[0]
        # The depth image is registered to the (distorted) colour image: look depth up
        # at the detected pixel, back-project from the undistorted one.
        if self.cfg.subpixel and uv.shape[0]:
            uv = refine_subpixel(gray, uv)
        z = sample_depth(depth_m, uv, self.cfg.depth_edge_rel)
        keep = np.isfinite(z) & (z >= self.sensor.depth_min_m) & (z <= self.sensor.depth_max_m)
        keep &= z > 0
        uv, z = uv[keep], z[keep]
        uv_ideal = undistort_pixels(uv, self.camera) if self.cfg.undistort else uv
        xyz_cam = back_project(uv_ideal, z, self.camera)
        err_cam = location_errors_m(xyz_cam, self.camera, self.sensor)
        xyz = xyz_cam @ self.rotation.T + self.offset
        # Per-axis bounds in the rotated frame: |R| applied to the bound vector covers
        # the worst case of independent per-axis errors.
        err = err_cam @ np.abs(self.rotation).T
        return Features(uv_px=uv, xyz_m=xyz, err_m=err, n_detected=n_detected)
