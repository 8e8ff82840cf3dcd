"""What a ROS log container gives the frame source: topics and their types, per-topic
statistics, raw payloads in time order, and a decoder per topic.

A container knows the file format (MCAP, ROS 1 bag, rosbag2) and the serialisation
(ROS 2 CDR, ROS 1); nothing about images or poses. Payloads stay raw bytes until a
message is needed, so stamps can be read in place (:func:`header_stamp_ns`) and only the
frames actually used are decoded.
"""

from __future__ import annotations

import io
import math
import os
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

# (topic, log time int ns, payload) of one message
RawMessage = tuple[str, int, bytes]

CDR = "cdr"  # ROS 2: CDR with a 4-byte encapsulation header
ROS1 = "ros1"  # ROS 1: little-endian, packed, no header


@dataclass(frozen=True)
class TopicStats:
    """One channel of a log.

    Attributes:
        topic, type: topic name and canonical message type.
        schema_encoding, message_encoding: as recorded (``ros2msg`` / ``cdr`` for ROS 2).
        count: messages readable.
        first_ns, last_ns: log time of the first and last message, int ns (0 if none).
    """

    topic: str
    type: str
    schema_encoding: str
    message_encoding: str
    count: int
    first_ns: int
    last_ns: int

    @property
    def rate_hz(self) -> float:
        """Mean message rate over the topic's span, NaN with fewer than two messages."""
        if self.count < 2 or self.last_ns <= self.first_ns:
            return math.nan
        return (self.count - 1) * 1e9 / (self.last_ns - self.first_ns)


@dataclass(frozen=True)
class TopicDecoder:
    """How to read one topic's payloads.

    Attributes:
        encoding: the serialisation, :data:`CDR` or :data:`ROS1` (which in-place readers
            apply).
        decode: payload → message object with attribute access; raises
            :class:`~vo_eval.errors.InputError` naming the topic on a bad payload.
    """

    encoding: str
    decode: Callable[[bytes], Any]


class LogContainer(Protocol):
    """An opened log (the constructor validates the file and reads its index).

    Attributes:
        path: the log.
        notes: things the user should know (a missing index, a cut file).
        truncation: the note saying where a cut file's data stops, else "".
        indexed: the log was read through its index (else by scanning).
    """

    path: Path
    notes: list[str]
    truncation: str
    indexed: bool

    def types(self) -> dict[str, str]:
        """topic → canonical message type ("" when the topic has no type, or several)."""
        ...

    def several_types(self) -> dict[str, list[str]]:
        """topic → its message types, for the topics whose channels (or connections)
        carry more than one."""
        ...

    def stats(self) -> list[TopicStats]:
        """Per-topic counts and log-time spans, sorted by topic."""
        ...

    def decoder(self, topic: str) -> TopicDecoder:
        """The decoder of ``topic``; InputError if its encoding or type cannot be read."""
        ...

    def messages(self, topics: Iterable[str]) -> Iterator[RawMessage]:
        """Messages of ``topics``, by log time (file order when read by scanning)."""
        ...

    def close(self) -> None:
        """Release what the container holds open (idempotent)."""
        ...


class BoundedFile(io.BufferedReader):
    """A file opened for a parser that trusts the lengths and offsets it reads.

    Reads are clamped to the bytes the file has, so a length field claiming terabytes
    costs nothing and gives a short read (as at the end of any file, which the parser
    reports as damage); a seek outside the file raises :attr:`outside`.
    """

    outside: type[Exception] = ValueError

    def __init__(self, path: Path) -> None:
        super().__init__(io.FileIO(path, "rb"))
        self.size = os.fstat(self.fileno()).st_size

    def read(self, size: int | None = -1) -> bytes:
        left = max(self.size - self.tell(), 0)
        return super().read(left if size is None or size < 0 else min(size, left))

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self.tell(), io.SEEK_END: self.size}[whence]
        if not 0 <= base + offset <= self.size:
            raise self.outside(f"offset {base + offset} is outside the file ({self.size} bytes)")
        return super().seek(offset, whence)


def header_stamp_ns(encoding: str, data: bytes) -> int | None:
    """``header.stamp`` read straight from a payload whose type starts with a
    ``std_msgs/Header`` (every stamped type), without decoding it; None if the payload
    is too short or not plain (the decoder then reads it).

    CDR: after the 4-byte encapsulation header come ``int32 sec`` and ``uint32 nanosec``.
    ROS 1: ``uint32 seq``, then ``uint32 secs`` and ``uint32 nsecs``.
    """
    if len(data) < 12:
        return None
    if encoding == CDR and data[0] == 0 and data[1] in (0, 1):
        sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    elif encoding == ROS1:
        sec, nsec = struct.unpack_from("<II", data, 4)
    else:
        return None
    if nsec >= 1_000_000_000:
        return None  # not a time: the decoder reads it and says so
    return int(sec) * 1_000_000_000 + int(nsec)


# Which container a path is, by its name and file kind only (what it holds is checked on
# opening): the front end (vo_eval.io.source) picks a reader without importing them all.


def is_mcap(path: Path) -> bool:
    """A path named ``*.mcap`` that is not a folder."""
    return path.suffix.lower() == ".mcap" and not path.is_dir()


def is_ros1_bag(path: Path) -> bool:
    """A path named ``*.bag`` that is not a folder."""
    return path.suffix.lower() == ".bag" and not path.is_dir()


def is_rosbag2(path: Path) -> bool:
    """A folder with a ``metadata.yaml`` (of any kind: one that is no regular file is
    refused when the folder is opened, by name)."""
    return path.is_dir() and os.path.lexists(path / "metadata.yaml")


def reason(exc: BaseException) -> str:
    """An exception raised on damaged data, as text for a one-line message."""
    text = str(exc) or type(exc).__name__
    return text if text.isprintable() else repr(text)
