"""ROS 1 bags and rosbag2 folders as ROS log containers, read through rosbags
(:class:`RosbagsLog`).

rosbags reads the container: a ROS 1 ``.bag`` through its index (one chunk decompressed
at a time), a rosbag2 folder (``metadata.yaml`` + its ``.db3`` or ``.mcap`` storage
files) through its metadata and storage. Messages come in log-time order, one at a time.
Message definitions come from the bag: a ROS 1 bag embeds them per connection, a rosbag2
bag stores them in its storage (rosbag2 since Iron); one without them (Humble and
before) is decoded with rosbags' ROS 2 Humble type store (the standard types vo-eval
reads have the same fields in every ROS 2 distro). ROS 1 types are read under their
ROS 2 names (``sensor_msgs/msg/Image``, ``time`` as ``sec``/``nanosec``).

Every problem is an :class:`InputError` naming the file: a ROS 1 bag cut short (its
index, written last, is missing: the header that points at it is checked before rosbags
opens the file), a damaged index, chunk or database, a missing storage file, a message
that does not fit its definition. Reads go through a
:class:`~vo_eval.io.ros.container.BoundedFile`, so a damaged length field costs nothing.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import apsw
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_typestore
from rosbags.typesys.store import Typestore

from vo_eval.config import Config
from vo_eval.errors import InputError
from vo_eval.io import topics as tp
from vo_eval.io.ros.container import (
    CDR,
    ROS1,
    BoundedFile,
    RawMessage,
    TopicDecoder,
    TopicStats,
    is_ros1_bag,
    is_rosbag2,
    reason,
)
from vo_eval.io.ros.inspect import LogInspection, inspect_log
from vo_eval.io.ros.source import RosLogSource
from vo_eval.paths import file_problem, open_input

_ROS1_MAGIC = b"#ROSBAG V2.0\n"
# What rosbags and what it calls raise on a damaged bag: its reader errors, struct.error
# and AssertionError from short or inconsistent index records, OSError from bz2 and
# RuntimeError from lz4 on a damaged chunk, ValueError from a seek outside the file
# (BoundedFile) or text that is not UTF-8, KeyError and IndexError from records that
# point nowhere, apsw.Error from a damaged sqlite3 database.
_BAG_ERRORS: tuple[type[Exception], ...] = (
    AnyReaderError,
    Ros1ReaderError,
    Ros2ReaderError,
    TypesysError,
    struct.error,
    AssertionError,
    OSError,
    RuntimeError,
    ValueError,
    KeyError,
    IndexError,
    EOFError,
    apsw.Error,
)
# What deserialising a payload that does not fit its definition raises.
_PAYLOAD_ERRORS: tuple[type[Exception], ...] = (
    SerdeError,
    struct.error,
    ValueError,
    IndexError,
    RuntimeError,
)


class _BoundedPath(type(Path())):  # type: ignore[misc]  # Path's concrete flavour
    """A path whose files open as :class:`BoundedFile` (what rosbags reads through)."""

    def open(self, mode: str = "r", *args: Any, **kwargs: Any) -> IO[Any]:
        if mode == "rb":
            return BoundedFile(Path(self))
        return super().open(mode, *args, **kwargs)  # type: ignore[no-any-return]


def _ros1_header_problem(path: Path) -> str:
    """Why the ROS 1 bag ``path`` cannot be opened through its index ("" if it can): not a
    bag, or its header points at an index the file does not have (cut short)."""
    why = file_problem(path)
    if why:
        return "no such file" if why == "missing" else why
    try:
        with open_input(path) as fh:
            size = os.fstat(fh.fileno()).st_size
            head = fh.read(4096 + len(_ROS1_MAGIC))  # the header record is padded to 4 KiB
    except OSError as exc:
        return f"cannot be read: {exc.strerror or exc}"
    if size == 0:
        return "empty file, not a ROS 1 bag"
    if not head.startswith(_ROS1_MAGIC):
        return f"not a ROS 1 bag version 2.0 (starts with {head[: len(_ROS1_MAGIC)]!r})"
    pos = len(_ROS1_MAGIC)
    fields: dict[bytes, bytes] = {}
    if pos + 4 <= len(head):
        (length,) = struct.unpack_from("<I", head, pos)
        at, end = pos + 4, min(pos + 4 + length, len(head))
        while at + 4 <= end:
            (n,) = struct.unpack_from("<I", head, at)
            name, _, value = head[at + 4 : at + 4 + n].partition(b"=")
            fields[name] = value
            at += 4 + n
    index = fields.get(b"index_pos", b"")
    if len(index) != 8:
        return f"cut short inside its header ({size} bytes; truncated?)"
    (index_pos,) = struct.unpack("<Q", index)
    if index_pos == 0:
        return "the bag has no index (a recording that did not finish?); `rosbag reindex` a copy"
    if index_pos >= size:
        return (
            f"cut short: its index should start at byte {index_pos} of a {size}-byte file "
            "(truncated?); `rosbag reindex` a copy to read what it holds"
        )
    return ""


# The storage files of a rosbag2 folder (sqlite3, mcap), as rosbag2 names them.
_ROSBAG2_STORAGE = (".db3", ".mcap")


def _check_rosbag2_files(folder: Path) -> None:
    """Refuse a rosbag2 folder whose metadata or any file in it is not a regular file
    (the storage files are whatever ``metadata.yaml`` lists: ``data``, ``x.db3.zstd``):
    opening a FIFO blocks until something writes to it; a folder named as a storage
    file reads as "disk I/O error"."""
    for path in [folder / "metadata.yaml", *sorted(folder.iterdir())]:
        why = file_problem(path)
        if not why or why == "missing" or (
            path.is_dir() and path.suffix.lower() not in _ROSBAG2_STORAGE
        ):
            continue
        raise InputError(f"{path}: {why}")


class RosbagsLog:
    """A ROS 1 bag or a rosbag2 folder opened for reading (a
    :class:`~vo_eval.io.ros.container.LogContainer`); holds the bag open until
    :meth:`close`.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.notes: list[str] = []
        self.truncation = ""  # a bag that cannot reach its index is refused, not scanned
        self.indexed = True
        self._ros1 = is_ros1_bag(self.path)
        what = "ROS 1 bag" if self._ros1 else "rosbag2 folder"
        if self._ros1:
            why = _ros1_header_problem(self.path)
            if why:
                raise InputError(f"{self.path}: {why}")
        elif not is_rosbag2(self.path):
            raise InputError(f"{self.path}: not a rosbag2 folder (no metadata.yaml)")
        else:
            _check_rosbag2_files(self.path)
        self._default: Typestore = get_typestore(
            Stores.ROS1_NOETIC if self._ros1 else Stores.ROS2_HUMBLE
        )
        try:
            reader = AnyReader([_BoundedPath(self.path)], default_typestore=self._default)
            reader.open()  # closes what it opened when a later step fails
        except _BAG_ERRORS as exc:
            raise InputError(f"{self.path}: cannot read {what}: {_damage(exc)}") from exc
        self._reader: AnyReader | None = reader
        self._stats: list[TopicStats] | None = None

    def close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()

    def _open(self) -> AnyReader:
        if self._reader is None:
            raise RuntimeError(f"{self.path}: bag used after close()")
        return self._reader

    def _connections(self, topic: str) -> list[Connection]:
        return [c for c in self._open().connections if c.topic == topic]

    def types(self) -> dict[str, str]:
        """topic → canonical message type ("" for a topic of several types)."""
        return {name: info.msgtype or "" for name, info in self._open().topics.items()}

    def several_types(self) -> dict[str, list[str]]:
        kinds: dict[str, set[str]] = {}
        for c in self._open().connections:
            kinds.setdefault(c.topic, set()).add(c.msgtype)
        return {topic: sorted(k) for topic, k in sorted(kinds.items()) if len(k) > 1}

    def stats(self) -> list[TopicStats]:
        """Per-topic counts and log-time spans: from the index of a ROS 1 bag, by reading
        every message of a rosbag2 bag (its metadata has counts, not spans)."""
        if self._stats is None:
            spans: dict[str, list[int]] = {}
            if self._ros1:
                for bag in self._open().readers:
                    assert isinstance(bag, Ros1Reader)
                    for conn in bag.connections:
                        times = [e.time for e in bag.indexes.get(conn.id, ())]
                        if times:
                            _span(spans, conn.topic, len(times), min(times), max(times))
            else:
                for topic, log_time, _ in self.messages(self.types()):
                    _span(spans, topic, 1, log_time, log_time)
            self._stats = [self._topic_stats(t, spans.get(t)) for t in sorted(self.types())]
        return self._stats

    def _topic_stats(self, topic: str, span: list[int] | None) -> TopicStats:
        conns = self._connections(topic)
        formats = {c.msgdef.format for c in conns}
        schema = "ros1msg" if self._ros1 else ""
        if not self._ros1 and formats == {MessageDefinitionFormat.MSG}:
            schema = "ros2msg"
        elif not self._ros1 and formats == {MessageDefinitionFormat.IDL}:
            schema = "ros2idl"
        count, first, last = span or [0, 0, 0]
        encoding = ROS1 if self._ros1 else CDR
        return TopicStats(topic, self.types()[topic], schema, encoding, count, first, last)

    def decoder(self, topic: str) -> TopicDecoder:
        """A deserialiser for ``topic`` from the bag's definitions (or the type store's)."""
        where = f"{self.path}: topic {topic!r}"
        name = self.types().get(topic, "")
        if not name:
            kinds = self.several_types().get(topic, [])
            raise InputError(f"{where}: connections of several message types {kinds!r}")
        reader = self._open()
        store = reader.typestore if name in reader.typestore.fielddefs else self._default
        if name not in store.fielddefs:
            raise InputError(
                f"{where}: the bag carries no definition of {name!r} and it is not a "
                "standard type rosbags knows"
            )
        encoding = ROS1 if self._ros1 else CDR
        deserialize = store.deserialize_ros1 if self._ros1 else store.deserialize_cdr

        def decode(data: bytes) -> Any:
            try:
                return deserialize(data, name)
            except _PAYLOAD_ERRORS as exc:
                raise InputError(
                    f"{where}: cannot decode a {name!r} message ({len(data)} bytes): "
                    f"{reason(exc)}"
                ) from exc

        return TopicDecoder(encoding, decode)

    def messages(self, topics: Iterable[str]) -> Iterator[RawMessage]:
        """Raw messages of ``topics`` in log-time order (rosbags reads them lazily)."""
        wanted = set(topics)
        reader = self._open()
        conns = [c for c in reader.connections if c.topic in wanted]
        if not conns:
            return
        records = reader.messages(connections=conns)
        while True:
            try:
                conn, log_time, data = next(records)
            except StopIteration:
                return
            except _BAG_ERRORS as exc:
                raise InputError(f"{self.path}: damaged bag data: {_damage(exc)}") from exc
            yield conn.topic, log_time, bytes(data)


def _damage(exc: Exception) -> str:
    """What rosbags said, and the likely cause unless it names one (a missing file, an
    unsupported feature)."""
    text = reason(exc)
    if isinstance(exc, FileNotFoundError) or any(w in text for w in ("missing", "supported")):
        return text
    return f"{text} (truncated or damaged?)"


def _span(spans: dict[str, list[int]], topic: str, count: int, first: int, last: int) -> None:
    s = spans.setdefault(topic, [0, first, last])
    s[0] += count
    s[1], s[2] = min(s[1], first), max(s[2], last)


class BagSource(RosLogSource):
    """A ROS 1 bag or a rosbag2 folder as a frame source
    (:class:`~vo_eval.io.ros.source.RosLogSource`)."""

    def __init__(self, path: Path, cfg: Config, topics: tp.TopicOptions | None = None) -> None:
        super().__init__(path, cfg, topics, RosbagsLog)


def inspect_bag(
    path: Path, topics: tp.TopicOptions | None = None, check: bool = False
) -> LogInspection:
    """:func:`~vo_eval.io.ros.inspect.inspect_log` of a ROS 1 bag or a rosbag2 folder."""
    return inspect_log(RosbagsLog, path, topics, check)
