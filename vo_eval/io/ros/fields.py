"""Checked access to the fields of a decoded ROS message.

The log's own schema decides which fields a message has and of what type, so a missing
or mistyped field is damage in the log: an :class:`InputError` naming the field, never an
AttributeError or TypeError from deep in the code that reads it. Works on any message
object with attribute access, whatever decoded it: mcap_ros2 gives lists and bytes for
arrays, rosbags numpy arrays.
"""

from __future__ import annotations

import reprlib
from typing import Any

import numpy as np

from vo_eval.errors import InputError


def get(msg: Any, path: str, where: str) -> Any:
    """``msg.<path>`` for a dotted ``path`` such as ``"header.stamp.sec"``."""
    value = msg
    for name in path.split("."):
        try:
            value = getattr(value, name)
        except AttributeError as exc:
            raise InputError(
                f"{where}: message has no field {path!r} (its schema is not the standard one)"
            ) from exc
    return value


def _mistyped(path: str, value: Any, what: str, where: str) -> InputError:
    return InputError(f"{where}: field {path!r} is {reprlib.repr(value)}, not {what}")


def get_int(msg: Any, path: str, where: str) -> int:
    value = get(msg, path, where)
    if not isinstance(value, int):  # bool is an int: ROS 2 bool and uint8 flags
        raise _mistyped(path, value, "an integer", where)
    return int(value)


def get_float(msg: Any, path: str, where: str) -> float:
    value = get(msg, path, where)
    if not isinstance(value, int | float):
        raise _mistyped(path, value, "a number", where)
    return float(value)


def get_floats(msg: Any, path: str, where: str) -> list[float]:
    value = get(msg, path, where)
    if isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype.kind in "fiu":
        return [float(v) for v in value.tolist()]
    if not isinstance(value, list | tuple) or not all(isinstance(v, int | float) for v in value):
        raise _mistyped(path, value, "an array of numbers", where)
    return [float(v) for v in value]


def get_str(msg: Any, path: str, where: str) -> str:
    value = get(msg, path, where)
    if not isinstance(value, str):
        raise _mistyped(path, value, "a string", where)
    return value


def get_bytes(msg: Any, path: str, where: str) -> bytes:
    value = get(msg, path, where)
    if isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype == np.uint8:
        return value.tobytes()
    if not isinstance(value, bytes | bytearray | memoryview):
        raise _mistyped(path, value, "a byte array", where)
    return bytes(value)


def get_items(msg: Any, path: str, where: str) -> list[Any]:
    value = get(msg, path, where)
    if not isinstance(value, list):
        raise _mistyped(path, value, "an array of messages", where)
    return value


def get_stamp_ns(msg: Any, path: str, where: str) -> int:
    """A ``builtin_interfaces/Time`` field as int ns (its ``nanosec`` below 10^9, as every
    ROS client library writes it: a larger one moved the frame by seconds)."""
    sec = get_int(msg, f"{path}.sec", where)
    nanosec = get_int(msg, f"{path}.nanosec", where)
    if not 0 <= nanosec < 1_000_000_000:
        raise InputError(f"{where}: {path}.nanosec = {nanosec} is not a time (0 to 999999999)")
    return sec * 1_000_000_000 + nanosec
