"""Other odometry on the same frames as the VO, to compare with: OpenCV's RGB-D odometry.

``cv2.Odometry`` (OpenCV 5, dense photometric + ICP) runs frame to frame on the decoded
frames the VO sees, fed one at a time (:meth:`OpenCvOdometry.add`, or
:meth:`OpenCvOdometry.tee` around the VO's frame iterator: only the previous frame is
kept). Its relative transforms are chained into camera poses, taken into the level base
frame with the VO's extrinsic and projected onto the plane (:func:`planar_poses`), and
become an :class:`~vo_eval.eval.evaluation.Estimate` without bounds, evaluated like any method.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Iterable, Iterator

import cv2
import numpy as np
from numpy.typing import NDArray

from vo_eval.config import CameraConfig, ExtrinsicConfig, SensorConfig
from vo_eval.eval.evaluation import Estimate, pose_estimate
from vo_eval.frames import RGBDFrame
from vo_eval.schema import OPENCV_RGBD
from vo_eval.vo.features import base_extrinsic, camera_matrix


class OdometryKind(enum.Enum):
    """Which images ``cv2.Odometry`` aligns."""

    RGB_DEPTH = cv2.OdometryType_RGB_DEPTH  # photometric + ICP (the method row)
    DEPTH = cv2.OdometryType_DEPTH  # ICP only (benchmarks/accuracy_vs_opencv.py)


def planar_poses(
    camera_poses: NDArray[np.float64], extrinsic: ExtrinsicConfig
) -> NDArray[np.float64]:
    """E15-style poses ``[Θ, X, Z]`` (n, 3) of the level base frame from camera poses.

    With C_k (n, 4, 4) the camera pose in the first camera's frame (p_first = C_k p_cam)
    and E from :func:`vo_eval.vo.features.base_extrinsic`, the base pose in the first base frame is
    B_k = E C_k E⁻¹. X, Z are its x (right) and z (forward) translation; Θ the heading
    of its forward axis f in the x–z plane, f = (−sin Θ, ·, cos Θ) as in E15 (left turn
    positive), unwrapped. Height and tilt are dropped (the projection onto the plane).
    """
    e = base_extrinsic(extrinsic)
    b = e @ np.asarray(camera_poses, dtype=np.float64) @ np.linalg.inv(e)
    heading = np.unwrap(np.arctan2(-b[:, 0, 2], b[:, 2, 2]))
    return np.column_stack([heading, b[:, 0, 3], b[:, 2, 3]])


class OpenCvOdometry:
    """Frame-to-frame ``cv2.Odometry`` over frames handed to it one at a time.

    The depth range is the sensor's (``sensor.depth_min_m``–``depth_max_m``) instead of
    OpenCV's default 0–4 m. A step whose ``compute`` returns False (or a non-finite Rt,
    or raises ``cv2.error``) holds the previous pose: identity motion, as OpenCV's
    ``odometry_evaluation`` sample does; such steps are counted (:attr:`failed`).
    ``cv2.Odometry`` is a pinhole model: lens distortion is not removed.

    Attributes:
        failed: (steps,) list of bools so far, True where the step held the pose.
        cpu_s: process CPU time spent in grey conversion and ``compute``, s.
    """

    def __init__(
        self,
        camera: CameraConfig,
        sensor: SensorConfig,
        kind: OdometryKind = OdometryKind.RGB_DEPTH,
    ) -> None:
        settings = cv2.OdometrySettings()
        settings.setCameraMatrix(camera_matrix(camera).astype(np.float32))
        settings.setMinDepth(sensor.depth_min_m)
        settings.setMaxDepth(sensor.depth_max_m)
        self.kind = kind
        self.distortion = any(camera.distortion)
        self._odometry = cv2.Odometry(kind.value, settings, cv2.OdometryAlgoType_COMMON)
        self._prev: tuple[NDArray[np.float32], NDArray[np.uint8]] | None = None
        self._pose = np.eye(4)
        self._poses: list[NDArray[np.float64]] = []
        self.failed: list[bool] = []
        self.cpu_s = 0.0

    def __len__(self) -> int:
        """Frames added so far."""
        return len(self._poses)

    def _motion(
        self, prev: tuple[NDArray[np.float32], NDArray[np.uint8]], depth: NDArray[np.float32],
        gray: NDArray[np.uint8],
    ) -> NDArray[np.float64] | None:
        """Rt with Rt · p_prev = p_cur (OpenCV: "Rt * src = dst"), or None on failure."""
        try:
            if self.kind is OdometryKind.RGB_DEPTH:
                ok, rt = self._odometry.compute(prev[0], prev[1], depth, gray)
            else:
                ok, rt = self._odometry.compute(prev[0], depth)
        except cv2.error:
            return None  # e.g. an image too small for its pyramid: a failed step
        if not ok or rt is None or not bool(np.all(np.isfinite(rt))):
            return None
        return np.asarray(rt, dtype=np.float64)

    def add(self, frame: RGBDFrame) -> None:
        """The next frame: its motion from the previous one, chained into its pose."""
        start = time.process_time()
        depth = np.nan_to_num(frame.depth_m, nan=0.0).astype(np.float32)
        gray = np.asarray(cv2.cvtColor(frame.bgr, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
        if self._prev is not None:
            rt = self._motion(self._prev, depth, gray)
            self.failed.append(rt is None)
            if rt is not None:
                self._pose = self._pose @ np.linalg.inv(rt)  # C_k = C_{k−1} Rt_k⁻¹
        self._poses.append(self._pose)
        self._prev = (depth, gray)
        self.cpu_s += time.process_time() - start

    def tee(self, frames: Iterable[RGBDFrame]) -> Iterator[RGBDFrame]:
        """``frames`` unchanged, each one added here on its way through."""
        for frame in frames:
            self.add(frame)
            yield frame

    def camera_poses(self) -> NDArray[np.float64]:
        """(n, 4, 4) C_k, the camera poses in the first camera's optical frame."""
        return np.stack(self._poses) if self._poses else np.zeros((0, 4, 4))

    def notes(self) -> tuple[str, ...]:
        """What the row's notes say: failed steps, distortion not modelled."""
        out = []
        n_failed, steps = sum(self.failed), len(self.failed)
        if n_failed:
            out.append(
                f"cv2.Odometry failed on {n_failed} of {steps} steps "
                f"({100 * n_failed / steps:.1f} %): the previous pose held there"
            )
        if self.distortion:
            out.append("cv2.Odometry is a pinhole model: the lens distortion was not removed")
        return tuple(out)

    def estimate(self, extrinsic: ExtrinsicConfig, name: str = OPENCV_RGBD) -> Estimate:
        """The planar trajectory (:func:`planar_poses`) as an estimate without bounds; the
        failed steps are its ``fallback`` steps."""
        poses = planar_poses(self.camera_poses(), extrinsic)
        return pose_estimate(name, poses, np.array(self.failed, dtype=bool), self.notes())
