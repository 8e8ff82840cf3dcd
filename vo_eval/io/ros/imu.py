"""The accelerometer: ``linear_acceleration`` of a ``sensor_msgs/Imu`` topic as the
specific force in the colour camera's optical frame.
"""

from __future__ import annotations

import struct
from array import array

import numpy as np
from numpy.typing import NDArray

from vo_eval.errors import InputError
from vo_eval.io.ros.container import CDR, ROS1, TopicDecoder
from vo_eval.io.ros.fields import get_float, get_floats, get_stamp_ns, get_str
from vo_eval.io.ros.poses import frame_name


def seconds_from_ns(stamp_ns: NDArray[np.int64]) -> NDArray[np.float64]:
    """int ns → float s, split at the second so that a stamp written from float seconds
    (:func:`vo_eval.io.convert.ns_from_seconds`) reads back as the same float."""
    whole, frac = np.divmod(np.asarray(stamp_ns, np.int64), 1_000_000_000)
    return whole.astype(np.float64) + frac.astype(np.float64) / 1e9


_IMU_TAIL = struct.Struct("<200x3d d")  # after the header: ... linear_acceleration, cov[0]


def imu_fields(data: bytes) -> tuple[int, str, float, float, float, float] | None:
    """``header.stamp`` (ns), ``header.frame_id``, ``linear_acceleration`` and
    ``linear_acceleration_covariance[0]`` of a little-endian CDR ``sensor_msgs/Imu``,
    read in place (the generic decoder costs ~50 µs a message, too slow for a 400 Hz
    IMU over an hour); ``None`` for any other layout, which the decoder then reads.

    Offsets are from the end of the 4-byte encapsulation header: stamp at 0, frame_id
    (uint32 length with its NUL, then the bytes) at 8, then float64s aligned to 8:
    orientation (4) + covariance (9), angular_velocity (3) + covariance (9),
    linear_acceleration (3), its covariance (9).
    """
    if len(data) < 16 or data[:2] != b"\x00\x01":
        return None
    sec, nsec, length = struct.unpack_from("<iII", data, 4)
    start = 16 + length
    if length == 0 or start > len(data) or data[start - 1] != 0 or nsec >= 1_000_000_000:
        return None  # (a nanosec that is no time: the decoder reads it and says so)
    body = 4 + ((start - 4 + 7) & ~7)
    if body + _IMU_TAIL.size > len(data):
        return None
    try:
        frame = data[16 : start - 1].decode()
    except UnicodeDecodeError:
        return None
    x, y, z, cov0 = _IMU_TAIL.unpack_from(data, body)
    return sec * 1_000_000_000 + nsec, frame, x, y, z, cov0


def imu_fields_ros1(data: bytes) -> tuple[int, str, float, float, float, float] | None:
    """:func:`imu_fields` of a ROS 1 ``sensor_msgs/Imu`` (packed, little-endian): ``seq``,
    stamp ``secs``/``nsecs`` (uint32), frame_id (uint32 length, the bytes, no NUL), then
    the same float64s, unaligned; ``None`` for any other layout."""
    if len(data) < 16:
        return None
    _, sec, nsec, length = struct.unpack_from("<IIII", data)
    start = 16 + length
    if start + _IMU_TAIL.size > len(data) or nsec >= 1_000_000_000:
        return None
    try:
        frame = data[16:start].decode()
    except UnicodeDecodeError:
        return None
    x, y, z, cov0 = _IMU_TAIL.unpack_from(data, start)
    return sec * 1_000_000_000 + nsec, frame, x, y, z, cov0


class ImuCollector:
    """Gathers ``linear_acceleration`` of one ``sensor_msgs/Imu`` topic (compact arrays)."""

    def __init__(self, where: str, use_log_time: bool, decoder: TopicDecoder) -> None:
        self.where, self.use_log_time, self.decode = where, use_log_time, decoder.decode
        self.in_place = {CDR: imu_fields, ROS1: imu_fields_ros1}.get(decoder.encoding)
        self.stamps: array[int] = array("q")
        self.flat: array[float] = array("d")
        self.frames: set[str] = set()
        self.no_accel = 0  # messages flagged "no linear acceleration" (covariance[0] = -1)

    def add(self, data: bytes, log_time: int) -> None:
        fields = self.in_place(data) if self.in_place is not None else None
        if fields is None:
            msg, where = self.decode(data), self.where
            cov = get_floats(msg, "linear_acceleration_covariance", where)
            if not cov:
                raise InputError(f"{where}: Imu linear_acceleration_covariance is empty")
            fields = (
                log_time if self.use_log_time else get_stamp_ns(msg, "header.stamp", where),
                get_str(msg, "header.frame_id", where),
                get_float(msg, "linear_acceleration.x", where),
                get_float(msg, "linear_acceleration.y", where),
                get_float(msg, "linear_acceleration.z", where),
                cov[0],
            )
        stamp, frame, x, y, z, cov0 = fields
        if cov0 == -1.0:
            self.no_accel += 1
            return
        self.stamps.append(log_time if self.use_log_time else stamp)
        self.flat.extend((x, y, z))
        self.frames.add(frame)

    def accelerometer(self, colour_frame: str, notes: list[str]) -> NDArray[np.float64]:
        """(n, 4) ``t_s, fx, fy, fz`` in stamp order; checks the frame (see
        :meth:`vo_eval.io.ros.source.RosLogSource.accelerometer`)."""
        where = self.where
        if not self.stamps:
            why = f" ({self.no_accel} flag no linear acceleration)" if self.no_accel else ""
            raise InputError(f"{where}: no Imu messages with a linear acceleration{why}")
        if len(self.frames) > 1:
            raise InputError(f"{where}: Imu messages in several frames {sorted(self.frames)!r}")
        (frame,) = self.frames
        if frame_name(frame) != frame_name(colour_frame):
            if not frame_name(frame).endswith("optical_frame"):
                raise InputError(
                    f"{where}: Imu frame_id {frame!r} is neither the colour image's frame "
                    f"{colour_frame!r} nor an '*optical_frame'; vo-eval needs the specific force "
                    f"in the camera optical frame (x right, y down, z forward) and applies no TF: "
                    f"republish it in that frame, or level the camera from the config "
                    f"(camera.extrinsic.level_from_accelerometer = false, pitch_rad, roll_rad)"
                )
            notes.append(
                f"{where}: Imu frame {frame!r} taken as axis-aligned with the colour frame "
                f"{colour_frame!r} (no rotation between them applied)"
            )
        stamps = np.frombuffer(self.stamps, np.int64)
        force = np.frombuffer(self.flat, np.float64).reshape(-1, 3)
        good = np.all(np.isfinite(force), axis=1)
        if not np.any(good):
            raise InputError(f"{where}: no finite linear acceleration in {len(good)} Imu messages")
        if not np.all(good):
            notes.append(f"{where}: dropped {np.count_nonzero(~good)} non-finite Imu samples")
        order = np.argsort(stamps[good], kind="stable")
        return np.column_stack([seconds_from_ns(stamps[good][order]), force[good][order]])
