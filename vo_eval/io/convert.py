"""RGB-D frames → a ROS 2 bag in MCAP (``vo-eval convert``): any input a reader of
:mod:`vo_eval.io.source` opens, its frames re-encoded.

Topics (an OpenNI/Kinect layout, so ``vo-eval run`` finds them without options):

- ``/camera/rgb/image_color/compressed`` — ``sensor_msgs/CompressedImage``, png (lossless)
  or jpeg;
- ``/camera/depth/image`` — ``sensor_msgs/Image`` 16UC1 (mm, REP 118) or 32FC1 (m), or
  ``/camera/depth/image/compressedDepth`` — image_transport's compressedDepth (16UC1 PNG);
- ``/camera/rgb/camera_info`` — ``sensor_msgs/CameraInfo`` from the config's camera;
- ``/groundtruth`` — ``geometry_msgs/PoseStamped`` in frame ``world``;
- ``/imu`` — ``sensor_msgs/Imu`` (TUM's own bags use this name) from ``accelerometer.txt``:
  ``linear_acceleration`` is the specific force in the colour optical frame, as
  :meth:`vo_eval.io.tum.TumSource.accelerometer` maps it, with
  ``header.frame_id = openni_rgb_optical_frame`` (the colour images' frame); no
  orientation or angular velocity (element 0 of their covariances is -1, REP 145).

Each frame is written at its colour stamp, depth included (the depth image of a frame
is the one the source associated with it), so the log reproduces the source's frames.
16UC1 rounds depth to whole millimetres; ``32FC1`` keeps the source's metres exactly.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import struct
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from mcap_ros2.writer import Writer
from numpy.typing import NDArray

from vo_eval.config import CameraConfig, Config
from vo_eval.errors import InputError
from vo_eval.frames import RGBDFrame
from vo_eval.io import ros_msgs
from vo_eval.io.mcap_writer import atomic_output, ros_header
from vo_eval.io.ros_msgs import COLOUR_FORMATS, CUT_SOURCE_KEY, DEPTH_FORMATS, METADATA_NAME
from vo_eval.io.source import open_source
from vo_eval.io.topics import TopicOptions
from vo_eval.trajectory import Trajectory3D

RGB_TOPIC = "/camera/rgb/image_color/compressed"
DEPTH_TOPIC = "/camera/depth/image"
CAMERA_INFO_TOPIC = "/camera/rgb/camera_info"
GT_TOPIC = "/groundtruth"
IMU_TOPIC = "/imu"
OPTICAL_FRAME = "openni_rgb_optical_frame"
WORLD_FRAME = "world"
_JPEG_QUALITY = 95
# compressed_depth_image_transport's ConfigHeader: format INV_DEPTH (0), depthQuantA/B
# (unused for 16UC1).
_DEPTH_HEADER = struct.pack("<iff", 0, 0.0, 0.0)


@dataclass(frozen=True)
class ConvertResult:
    """What a conversion wrote.

    Attributes:
        path: the MCAP file.
        frames: colour/depth pairs written.
        ground_truth_poses: poses on the ground-truth topic (0 if the source has none).
        topics: the topics written.
        imu_samples: messages on the Imu topic (0 if the source has no accelerometer).
        truncation: the source's cut (``FrameSource.truncation``), written into the
            file's metadata (:data:`CUT_SOURCE_KEY`); "" for a complete source.
    """

    path: Path
    frames: int
    ground_truth_poses: int
    topics: tuple[str, ...]
    imu_samples: int = 0
    truncation: str = ""


def ns_from_seconds(t_s: NDArray[np.float64]) -> NDArray[np.int64]:
    """float s → int ns, rounded at the second so that
    :func:`vo_eval.io.ros.imu.seconds_from_ns` gives back the same floats."""
    t = np.asarray(t_s, np.float64)
    whole = np.floor(t)
    return whole.astype(np.int64) * 1_000_000_000 + np.rint((t - whole) * 1e9).astype(np.int64)


def depth_to_mm(depth_m: NDArray[np.float32]) -> NDArray[np.uint16]:
    """Metres → 16-bit millimetres, 0 where invalid or out of the 16-bit range."""
    mm = np.rint(np.nan_to_num(depth_m, nan=0.0, posinf=0.0, neginf=0.0) * 1000.0)
    return np.where((mm > 0) & (mm <= 65535), mm, 0).astype(np.uint16)


def _encode(ext: str, img: NDArray[Any], params: list[int] | None = None) -> bytes:
    ok, buf = cv2.imencode(ext, img, params or [])
    if not ok:
        raise InputError(f"cannot encode a {img.dtype} {img.shape} image as {ext}")
    return bytes(buf.tobytes())


def _camera_info(camera: CameraConfig, stamp_ns: int, width: int, height: int) -> dict[str, Any]:
    fx, fy, cx, cy = camera.fx, camera.fy, camera.cx, camera.cy
    return {
        "header": ros_header(stamp_ns, OPTICAL_FRAME),
        "height": height,
        "width": width,
        "distortion_model": "rational_polynomial" if len(camera.distortion) > 5 else "plumb_bob",
        "d": [float(v) for v in camera.distortion],
        "k": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "p": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def write_rgbd_mcap(
    dst: Path,
    frames: Iterable[RGBDFrame],
    camera: CameraConfig,
    ground_truth: Trajectory3D | None,
    *,
    accelerometer: NDArray[np.float64] | None = None,
    depth_format: str = "16UC1",
    colour_format: str = "png",
    overwrite: bool = False,
    metadata: Mapping[str, str] | None = None,
) -> ConvertResult:
    """Write frames, intrinsics, ground truth and accelerometer as a ROS 2 bag (layout:
    module docstring). All topics are interleaved in time order.

    Args:
        accelerometer: (n, 4) ``t_s, fx, fy, fz``, the specific force in the colour
            optical frame (m/s²), as ``FrameSource.accelerometer()`` returns it.
        metadata: written as the file's ``vo-eval`` metadata record (:data:`METADATA_NAME`).

    Raises:
        InputError: a bad format or accelerometer array, ``dst`` exists without
            ``overwrite``, or cannot be written.
    """
    if depth_format not in DEPTH_FORMATS:
        raise InputError(f"depth format {depth_format!r} is not one of {', '.join(DEPTH_FORMATS)}")
    if colour_format not in COLOUR_FORMATS:
        raise InputError(
            f"colour format {colour_format!r} is not one of {', '.join(COLOUR_FORMATS)}"
        )
    acc = _accelerometer_rows(dst, accelerometer)
    depth_topic = DEPTH_TOPIC + ("/compressedDepth" if depth_format == "compressedDepth" else "")
    topics = [RGB_TOPIC, depth_topic, CAMERA_INFO_TOPIC]
    n = 0
    with atomic_output(Path(dst), overwrite=overwrite, error=InputError) as fh:
        writer = Writer(fh, chunk_size=4 * 1024 * 1024)
        if metadata:
            writer.add_metadata(METADATA_NAME, dict(metadata))
        compressed = writer.register_msgdef(
            "sensor_msgs/msg/CompressedImage", ros_msgs.COMPRESSED_IMAGE
        )
        image = writer.register_msgdef("sensor_msgs/msg/Image", ros_msgs.IMAGE)
        info = writer.register_msgdef("sensor_msgs/msg/CameraInfo", ros_msgs.CAMERA_INFO)
        pose = writer.register_msgdef("geometry_msgs/msg/PoseStamped", ros_msgs.POSE_STAMPED)
        imu = writer.register_msgdef("sensor_msgs/msg/Imu", ros_msgs.IMU)
        gt_rows = _pose_rows(ground_truth)
        # Ground truth and accelerometer merged by stamp, written up to each frame's stamp
        # so that the whole log is in time order.
        side: Iterator[tuple[int, int, dict[str, Any]]] = heapq.merge(
            ((t, 0, m) for t, m in gt_rows),
            ((t, 1, _imu_msg(t, f)) for t, f in acc),
            key=lambda row: (row[0], row[1]),
        )
        schema_topic = ((pose, GT_TOPIC), (imu, IMU_TOPIC))
        pending = next(side, None)

        def write_side(until_ns: float) -> None:
            nonlocal pending
            while pending is not None and pending[0] <= until_ns:
                schema, topic = schema_topic[pending[1]]
                writer.write_message(topic, schema, pending[2], pending[0], pending[0])
                pending = next(side, None)

        for frame in frames:
            t = frame.stamp_ns
            write_side(t)
            header = ros_header(t, OPTICAL_FRAME)
            if colour_format == "png":
                data = _encode(".png", frame.bgr)
            else:
                data = _encode(".jpg", frame.bgr, [cv2.IMWRITE_JPEG_QUALITY, _JPEG_QUALITY])
            colour = {"header": header, "format": colour_format, "data": data}
            writer.write_message(RGB_TOPIC, compressed, colour, t, t)
            h, w = frame.depth_m.shape
            if depth_format == "compressedDepth":
                png = _encode(".png", depth_to_mm(frame.depth_m))
                msg: dict[str, Any] = {"header": header, "format": "16UC1; compressedDepth png",
                       "data": _DEPTH_HEADER + png}  # fmt: skip
                writer.write_message(depth_topic, compressed, msg, t, t)
            else:
                raw: NDArray[Any] = (
                    depth_to_mm(frame.depth_m).astype("<u2")
                    if depth_format == "16UC1"
                    else frame.depth_m.astype("<f4")
                )
                msg = {"header": header, "height": h, "width": w, "encoding": depth_format,
                       "is_bigendian": 0, "step": w * raw.itemsize,
                       "data": np.ascontiguousarray(raw).tobytes()}  # fmt: skip
                writer.write_message(depth_topic, image, msg, t, t)
            writer.write_message(CAMERA_INFO_TOPIC, info, _camera_info(camera, t, w, h), t, t)
            n += 1
        write_side(math.inf)
        writer.finish()  # type: ignore[no-untyped-call]
    if gt_rows:
        topics.append(GT_TOPIC)
    if acc:
        topics.append(IMU_TOPIC)
    return ConvertResult(Path(dst), n, len(gt_rows), tuple(topics), len(acc))


def _accelerometer_rows(
    dst: Path, accelerometer: NDArray[np.float64] | None
) -> list[tuple[int, tuple[float, float, float]]]:
    """(stamp_ns, specific force) per sample, in the source's order."""
    if accelerometer is None:
        return []
    acc = np.asarray(accelerometer, np.float64)
    if acc.ndim != 2 or acc.shape[1] != 4 or not np.all(np.isfinite(acc)):
        raise InputError(
            f"{dst}: accelerometer must be a finite (n, 4) array t_s, fx, fy, fz, "
            f"got shape {acc.shape}"
        )
    stamps = ns_from_seconds(acc[:, 0]).tolist()
    return [(int(t), (f[0], f[1], f[2])) for t, f in zip(stamps, acc[:, 1:].tolist(), strict=True)]


def _imu_msg(stamp_ns: int, force: tuple[float, float, float]) -> dict[str, Any]:
    unknown = [-1.0] + [0.0] * 8  # REP 145: element 0 = -1 means "not provided"
    zero = {"x": 0.0, "y": 0.0, "z": 0.0}
    return {
        "header": ros_header(stamp_ns, OPTICAL_FRAME),
        "orientation": {**zero, "w": 0.0},
        "orientation_covariance": unknown,
        "angular_velocity": zero,
        "angular_velocity_covariance": unknown,
        "linear_acceleration": {"x": force[0], "y": force[1], "z": force[2]},
        "linear_acceleration_covariance": [0.0] * 9,  # unknown (TUM publishes none)
    }


def _pose_rows(traj: Trajectory3D | None) -> list[tuple[int, dict[str, Any]]]:
    if traj is None:
        return []
    rows = []
    for t, p, q in zip(
        traj.stamp_ns.tolist(), traj.position_m.tolist(), traj.quat_xyzw.tolist(), strict=True
    ):
        msg = {
            "header": ros_header(t, WORLD_FRAME),
            "pose": {
                "position": {"x": p[0], "y": p[1], "z": p[2]},
                "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
            },
        }
        rows.append((int(t), msg))
    return rows


def convert_to_mcap(
    src: Path,
    dst: Path,
    cfg: Config,
    depth_format: str = "16UC1",
    *,
    colour_format: str = "png",
    overwrite: bool = False,
    topics: TopicOptions | None = None,
    allow_truncated: bool = False,
    kinds: Sequence[str] = (),
) -> ConvertResult:
    """An input vo-eval reads (a TUM RGB-D folder, a log; ``kinds``: read as one of these,
    :func:`~vo_eval.io.source.reader_for`) → a ROS 2 bag (see the module docstring): its
    associated frames, ground truth and accelerometer.

    The intrinsics written are the input's (a log's CameraInfo), else ``cfg.camera``
    (TUM folders carry none); the Imu topic is written when the input has an
    accelerometer (``accelerometer.txt``, an Imu topic).

    Raises:
        InputError: among others, the source is cut and not ``allow_truncated``: the
            output would read as a complete log.
    """
    with open_source(Path(src), cfg, topics, kinds) as source:
        cut = source.truncation
        if cut and not allow_truncated:
            raise InputError(
                f"{cut}; converted, it would read as a complete log: --allow-truncated "
                "converts the frames before the cut and marks the output"
            )
        result = write_rgbd_mcap(
            dst,
            source.frames(),
            source.camera() or cfg.camera,
            source.ground_truth(),
            accelerometer=source.accelerometer(),
            depth_format=depth_format,
            colour_format=colour_format,
            overwrite=overwrite,
            metadata={CUT_SOURCE_KEY: cut} if cut else None,
        )
        return dataclasses.replace(result, truncation=cut)
