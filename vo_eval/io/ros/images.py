"""Colour and depth images and camera intrinsics from decoded ROS messages.

``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8, mono8, 8UC1, 8UC3; 16UC1 and mono16 in
mm, 32FC1 in m), ``sensor_msgs/CompressedImage`` (jpeg, png; 16-bit png depth and
image_transport's ``compressedDepth``) and ``sensor_msgs/CameraInfo``. Compressed data
is sized from its header against an :class:`~vo_eval.io.images.ImageLimit` before it is
decoded.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vo_eval.config import CameraConfig
from vo_eval.errors import InputError
from vo_eval.io import topics as tp
from vo_eval.io.images import PNG_SIGNATURE, ImageLimit, decode_image
from vo_eval.io.ros.container import CDR, ROS1
from vo_eval.io.ros.fields import get_bytes, get_floats, get_int, get_str
from vo_eval.io.ros_msgs import canonical_type

COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8", "8UC1", "8UC3")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
MM_PER_M = 1000.0  # REP 118: 16-bit depth images are millimetres
_DEPTH_HEADER = struct.Struct("<iff")  # compressed_depth_image_transport ConfigHeader


def _raw_image(msg: Any, where: str, allowed: tuple[str, ...]) -> NDArray[Any]:
    """A ``sensor_msgs/Image`` as an (H, W[, C]) array in native byte order, padding removed."""
    enc = get_str(msg, "encoding", where)
    layout = {
        "rgb8": ("u1", 3), "bgr8": ("u1", 3), "8UC3": ("u1", 3), "rgba8": ("u1", 4),
        "bgra8": ("u1", 4), "mono8": ("u1", 1), "8UC1": ("u1", 1), "16UC1": ("u2", 1),
        "mono16": ("u2", 1), "32FC1": ("f4", 1),
    }  # fmt: skip
    if enc not in allowed or enc not in layout:
        raise InputError(
            f"{where}: unsupported image encoding {enc!r} (supported: {', '.join(allowed)})"
        )
    kind, channels = layout[enc]
    dtype = np.dtype((">" if get_int(msg, "is_bigendian", where) else "<") + kind)
    h, w = get_int(msg, "height", where), get_int(msg, "width", where)
    step = get_int(msg, "step", where)
    row = w * channels * dtype.itemsize
    data = get_bytes(msg, "data", where)
    if h <= 0 or w <= 0 or step < row or len(data) < step * (h - 1) + row:
        raise InputError(
            f"{where}: {enc} image {w}x{h} with step {step} does not fit its {len(data)} data bytes"
        )
    # Rows in place (the check above keeps them inside the data, the last one may lack
    # its padding): padding the data to step * h would allocate whatever step claims.
    rows = np.lib.stride_tricks.as_strided(
        np.frombuffer(data, np.uint8), shape=(h, row), strides=(step, 1), writeable=False
    )
    out = np.ascontiguousarray(rows).view(dtype).reshape(h, w, channels)
    out = out.astype(dtype.newbyteorder("="), copy=False)
    return out[:, :, 0] if channels == 1 else out


def decode_colour(
    msg: Any, type_name: str, where: str, limit: ImageLimit
) -> NDArray[np.uint8]:
    """A colour ``Image`` or ``CompressedImage`` (jpeg, png) → (H, W, 3) uint8 BGR; a
    compressed image is sized from its header against ``limit`` before it is decoded."""
    import cv2  # here, not at the top: `vo-eval inspect` decodes no image

    if canonical_type(type_name) == tp.COMPRESSED_IMAGE:
        fmt = get_str(msg, "format", where)
        low = fmt.lower()
        if "compresseddepth" in low or not any(k in low for k in ("jpeg", "jpg", "png")):
            raise InputError(f"{where}: unsupported colour image format {fmt!r} (jpeg, png)")
        data = get_bytes(msg, "data", where)
        return decode_image(data, cv2.IMREAD_COLOR, where, limit).astype(np.uint8)
    img = _raw_image(msg, where, COLOUR_ENCODINGS)
    enc = get_str(msg, "encoding", where)
    if img.ndim == 2:
        return np.asarray(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), np.uint8)
    code = {"rgb8": cv2.COLOR_RGB2BGR, "rgba8": cv2.COLOR_RGBA2BGR, "bgra8": cv2.COLOR_BGRA2BGR}
    if enc in code:
        return np.asarray(cv2.cvtColor(img, code[enc]), np.uint8)
    return np.ascontiguousarray(img, np.uint8)


def _decode_compressed_depth(msg: Any, where: str, limit: ImageLimit) -> NDArray[np.float32]:
    """image_transport's ``compressedDepth``: ConfigHeader (int32, float32 A, float32 B) + PNG.

    16UC1 carries millimetres; 32FC1 carries quantised inverse depth ``q = A / d + B``,
    so ``d = A / (q - B)`` with ``q = 0`` meaning no reading.
    """
    import cv2  # here, not at the top: `vo-eval inspect` decodes no image

    fmt = get_str(msg, "format", where)
    encoding, _, codec = (s.strip() for s in fmt.partition(";"))
    if codec and codec not in ("compressedDepth", "compressedDepth png"):
        raise InputError(f"{where}: unsupported depth format {fmt!r} (compressedDepth png only)")
    data = get_bytes(msg, "data", where)
    a = b = 0.0
    if not data.startswith(PNG_SIGNATURE):  # no header: some re-encoders drop it
        png = data[_DEPTH_HEADER.size :]
        if len(data) <= _DEPTH_HEADER.size or not png.startswith(PNG_SIGNATURE):
            raise InputError(f"{where}: {fmt!r} data is not a compressedDepth header + PNG")
        _, a, b = _DEPTH_HEADER.unpack_from(data)
        data = data[_DEPTH_HEADER.size :]
    raw = decode_image(data, cv2.IMREAD_UNCHANGED, where, limit)
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise InputError(f"{where}: {fmt!r} PNG is {raw.dtype} with shape {raw.shape}, not 16-bit")
    if encoding in ("16UC1", "mono16"):
        return (raw.astype(np.float32) / np.float32(MM_PER_M)).astype(np.float32)
    if encoding == "32FC1":
        q = raw.astype(np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = np.float32(a) / (q - np.float32(b))
        return np.where((raw > 0) & (depth > 0), depth, np.float32(np.nan)).astype(np.float32)
    raise InputError(f"{where}: unsupported compressedDepth encoding {encoding!r} (16UC1, 32FC1)")


def decode_depth(
    msg: Any, type_name: str, where: str, limit: ImageLimit
) -> NDArray[np.float32]:
    """A depth ``Image`` (16UC1 mm, 32FC1 m), ``compressedDepth`` or 16-bit PNG → (H, W) m;
    a compressed image is sized from its header against ``limit`` before it is decoded."""
    import cv2  # here, not at the top: `vo-eval inspect` decodes no image

    if canonical_type(type_name) == tp.COMPRESSED_IMAGE:
        fmt = get_str(msg, "format", where)
        if "compresseddepth" in fmt.lower():
            return _decode_compressed_depth(msg, where, limit)
        if fmt.strip().lower() != "png" and not fmt.lower().endswith("png"):
            raise InputError(f"{where}: unsupported depth image format {fmt!r}")
        raw = decode_image(get_bytes(msg, "data", where), cv2.IMREAD_UNCHANGED, where, limit)
        if raw.dtype != np.uint16 or raw.ndim != 2:
            raise InputError(f"{where}: depth PNG is {raw.dtype} {raw.shape}, not 16-bit")
        return (raw.astype(np.float32) / np.float32(MM_PER_M)).astype(np.float32)
    img = _raw_image(msg, where, DEPTH_ENCODINGS)
    if img.dtype == np.uint16:
        return (img.astype(np.float32) / np.float32(MM_PER_M)).astype(np.float32)
    return np.ascontiguousarray(img, np.float32)


def camera_from_info(msg: Any, base: CameraConfig, where: str) -> CameraConfig:
    """``sensor_msgs/CameraInfo`` K and D → :class:`CameraConfig` (extrinsic kept from ``base``)."""
    # ROS 1 spells the matrices in capitals (K, D), ROS 2 in lower case (k, d)
    k_field, d_field = ("K", "D") if not hasattr(msg, "k") and hasattr(msg, "K") else ("k", "d")
    k = get_floats(msg, k_field, where)
    if len(k) != 9:
        raise InputError(f"{where}: CameraInfo K has {len(k)} values, not 9: {reprlib.repr(k)}")
    fx, fy, cx, cy = k[0], k[4], k[2], k[5]
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)) or fx <= 0 or fy <= 0:
        raise InputError(
            f"{where}: CameraInfo K has fx = {fx!r}, fy = {fy!r}: the camera is uncalibrated; "
            f"calibrate it or name another topic with --camera-info-topic"
        )
    model = get_str(msg, "distortion_model", where)
    d = tuple(get_floats(msg, d_field, where))
    if model not in ("", "plumb_bob", "rational_polynomial") and any(d):
        raise InputError(
            f"{where}: unsupported distortion model {model!r} (plumb_bob, rational_polynomial)"
        )
    if not d or not any(d):
        d = (0.0,) * 5
    if len(d) not in (4, 5, 8, 12, 14) or not all(math.isfinite(v) for v in d):
        raise InputError(f"{where}: distortion {d!r} is not an OpenCV coefficient vector")
    return dataclasses.replace(base, fx=fx, fy=fy, cx=cx, cy=cy, distortion=d, depth_scale=MM_PER_M)


def _intrinsics(msg: Any, where: str) -> dict[str, Any]:
    """What of a CameraInfo the VO uses: the image size, K, the distortion model and D."""
    k_field, d_field = ("K", "D") if not hasattr(msg, "k") and hasattr(msg, "K") else ("k", "d")
    return {
        "width": get_int(msg, "width", where),
        "height": get_int(msg, "height", where),
        "K": tuple(get_floats(msg, k_field, where)),
        "distortion model": get_str(msg, "distortion_model", where),
        "D": tuple(get_floats(msg, d_field, where)),
    }


class CameraInfos:
    """The first CameraInfo of a log, and every later one checked against it: one camera
    model holds for a trial, as one image size does (a driver that changes its resolution
    or calibration mid-log would have the frames after it read with the first model).

    A later message whose bytes after its header (stamp and frame) are those of the last
    one checked is the same camera, without decoding it.
    """

    def __init__(self, where: str) -> None:
        self.where = where
        self.first: Any = None  # the first message, decoded
        self._model: dict[str, Any] = {}
        self._tail: bytes | None = None
        self._count = 0

    def add(self, data: bytes, encoding: str, decode: Any) -> None:
        """One CameraInfo payload; ``decode`` turns it into a message.

        Raises:
            InputError: it gives other intrinsics (size, K, D) than the first one.
        """
        self._count += 1
        tail = _after_header(encoding, data)
        if self.first is not None and tail is not None and tail == self._tail:
            return
        msg = decode(data)
        model = _intrinsics(msg, self.where)
        self._tail = tail
        if self.first is None:
            self.first, self._model = msg, model
            return
        changed = [
            f"{name} {reprlib.repr(self._model[name])} → {reprlib.repr(value)}"
            for name, value in model.items() if value != self._model[name]
        ]
        if changed:
            raise InputError(
                f"{self.where}: CameraInfo {self._count} gives other intrinsics than the first "
                f"({'; '.join(changed)}): one camera model holds for a trial (cut the log "
                "where it changes)"
            )


def _after_header(encoding: str, data: bytes) -> bytes | None:
    """The payload after its ``std_msgs/Header`` (stamp, frame id), or None if it cannot be
    found without decoding: CDR (after the 4-byte encapsulation) and ROS 1 (after ``seq``)
    both put the stamp's 8 bytes at offset 4 and the frame id's length at offset 12."""
    if len(data) < 16 or encoding not in (CDR, ROS1):
        return None
    if encoding == CDR and not (data[0] == 0 and data[1] in (0, 1)):
        return None
    little = encoding == ROS1 or data[1] == 1
    (length,) = struct.unpack_from("<I" if little else ">I", data, 12)
    end = 16 + length
    return data[end:] if end <= len(data) else None
