"""MCAP files as ROS log containers (:class:`McapLog`), read defensively.

Messages are read lazily, topic by topic, through the MCAP index when the file has
one; a file without a usable summary (a recorder that died, a cut copy) is read by
scanning its records up to the first one that is incomplete, with a note saying
where the data stops. Every problem with the file is an :class:`InputError` naming
the file and the topic; nothing from the mcap library escapes raw. Lengths, sizes and
offsets read from the file are checked against it before anything of that size is
allocated. Payloads are ROS 2 CDR, decoded by mcap_ros2 from the channel's schema (or
vo-eval's copy of a standard type's, :mod:`vo_eval.io.ros_msgs`).
"""

from __future__ import annotations

import contextlib
import heapq
import io
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError, UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    Footer,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
)
from mcap.stream_reader import StreamReader
from mcap.summary import Summary
from mcap_ros2._vendor.rosidl_adapter.parser import InvalidSpecification, InvalidValue
from mcap_ros2.decoder import DecoderFactory

from vo_eval.config import Config
from vo_eval.errors import InputError
from vo_eval.io import topics as tp
from vo_eval.io.ros.container import (
    CDR,
    BoundedFile,
    RawMessage,
    TopicDecoder,
    TopicStats,
    reason,
)
from vo_eval.io.ros.inspect import LogInspection, inspect_log
from vo_eval.io.ros.source import RosLogSource
from vo_eval.io.ros_msgs import CUT_SOURCE_KEY, METADATA_NAME, SCHEMAS, canonical_type
from vo_eval.paths import file_problem

MAGIC = b"\x89MCAP0\r\n"
# A record or decompressed chunk longer than 1 GiB in a camera log is a corrupt length
# field; refused before anything that large is allocated.
_RECORD_LIMIT = 1 << 30
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary start, summary offset start, crc


class _Implausible(McapError):
    """A length, size or offset field that cannot be true (past the end of the file, or
    over ``_RECORD_LIMIT``), or a chunk whose data do not match its CRC or its size."""


# What the mcap library and the decompressors raise on damaged or cut data: McapError
# (EndOfFile, InvalidMagic, RecordLengthLimitExceeded, _Implausible, ...), struct.error
# from short fields, ValueError from names that are not UTF-8, ZstdError, and
# RuntimeError from lz4.frame.
_DATA_ERRORS: tuple[type[Exception], ...] = (
    McapError,
    zstandard.ZstdError,
    struct.error,
    ValueError,
    RuntimeError,
)
_INDEX_ERRORS: tuple[type[Exception], ...] = (*_DATA_ERRORS, StopIteration)
# What mcap_ros2 raises on a schema text it cannot parse: its vendored rosidl parser
# reports bad definitions as InvalidSpecification, InvalidValue, and also as NameError,
# TypeError, ValueError and IndexError; NotImplementedError for types it cannot decode.
_SCHEMA_ERRORS: tuple[type[Exception], ...] = (
    McapError,
    InvalidSpecification,
    InvalidValue,
    NameError,
    TypeError,
    ValueError,
    IndexError,
    NotImplementedError,
)
# What decoding CDR bytes with a parsed schema raises on a payload that does not fit it:
# struct.error past the end, ValueError (short payload, bad UTF-8), RuntimeError from
# CdrReader, RecursionError (a RuntimeError) from a schema that contains itself.
_CDR_ERRORS: tuple[type[Exception], ...] = (struct.error, ValueError, RuntimeError)


@dataclass
class _Scanned:
    """What scanning a log without its summary found: its channels and schemas, each
    channel's message count and log-time span, where and why its data stopped being
    readable (None: at its end) and a cut source's note from its ``vo-eval`` metadata."""

    channels: dict[int, Channel]
    schemas: dict[int, Schema]
    stats: dict[int, list[int]]
    end: tuple[int, str] | None
    cut: str


class _LogFile(BoundedFile):
    """A log opened for the mcap library, which trusts the lengths and offsets it reads
    (:class:`~vo_eval.io.ros.container.BoundedFile`; a seek outside the file raises
    :class:`_Implausible`, which the library's callers here treat as damage)."""

    outside = _Implausible


def _open_log(path: Path) -> _LogFile:
    why = file_problem(path)
    if why and why != "missing":  # opening a FIFO would block, /dev/zero never ends
        raise InputError(f"{path}: cannot read MCAP file: {why}")
    try:
        return _LogFile(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot read MCAP file: {exc.strerror or exc}") from exc


def _record_limit(fh: _LogFile) -> int:
    return min(fh.size, _RECORD_LIMIT)


def _chunk_records(chunk: Chunk) -> list[McapRecord]:
    """The schemas, channels and messages of a chunk, as mcap's ``breakup_chunk`` reads
    them, but decompressed and framed here so that a damaged size or length field is
    refused before a buffer of that size is allocated."""
    if chunk.compression == "zstd":
        # zstd allocates the frame's content size when the frame has one, else the size
        # it is given
        claimed = zstandard.get_frame_parameters(chunk.data).content_size
        if claimed == zstandard.CONTENTSIZE_UNKNOWN:
            claimed = chunk.uncompressed_size
        if claimed > _RECORD_LIMIT:
            raise _Implausible(f"zstd chunk claims {claimed} uncompressed bytes")
        data = zstandard.decompress(chunk.data, claimed)
    elif chunk.compression == "lz4":
        # lz4 allocates the most it is allowed to give: the size the chunk claims, not
        # the limit (1 GiB for every chunk)
        claimed = chunk.uncompressed_size
        if claimed > _RECORD_LIMIT:
            raise _Implausible(f"lz4 chunk claims {claimed} uncompressed bytes")
        lz4_frame = lz4.frame.LZ4FrameDecompressor()
        data = lz4_frame.decompress(chunk.data, max_length=claimed)
        if not lz4_frame.eof:
            raise _Implausible(
                f"lz4 chunk is cut or holds more than the {claimed} uncompressed bytes its "
                "header claims"
            )
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise UnsupportedCompressionError(chunk.compression)
    if len(data) != chunk.uncompressed_size:  # an error to `mcap doctor` too
        raise _Implausible(
            f"its header claims {chunk.uncompressed_size} uncompressed bytes, its data "
            f"hold {len(data)}"
        )
    # A writer that computes no CRC writes 0; any other value must match.
    crc = zlib.crc32(data) if chunk.uncompressed_crc else 0
    if crc != chunk.uncompressed_crc:
        raise _Implausible(
            f"its data do not match its CRC (0x{chunk.uncompressed_crc:08x} written, "
            f"0x{crc:08x} read): the bytes changed after it was written"
        )
    stream = ReadDataStream(io.BytesIO(data))
    records: list[McapRecord] = []
    while stream.count < len(data):
        opcode, length = stream.read1(), stream.read8()
        if length > len(data) - stream.count:
            raise _Implausible(
                f"a record in a chunk claims {length} bytes, {len(data) - stream.count} are left"
            )
        if opcode == Opcode.CHANNEL:
            records.append(Channel.read(stream))
        elif opcode == Opcode.MESSAGE:
            records.append(Message.read(stream, length))
        elif opcode == Opcode.SCHEMA:
            records.append(Schema.read(stream))
        else:
            stream.read(length)
    return records


def _read_summary(fh: _LogFile) -> Summary | None:
    """The summary section, as mcap's ``SeekingReader.get_summary`` reads it, except that
    chunks (which a summary never holds, but a damaged ``summary_start`` can point at)
    are skipped instead of decompressed."""
    fh.seek(fh.size - len(MAGIC) - _FOOTER_SIZE)
    limit = _record_limit(fh)
    footer = next(StreamReader(fh, skip_magic=True, record_size_limit=limit).records)
    if not isinstance(footer, Footer):
        raise _Implausible(f"the file ends with a {type(footer).__name__}, not a footer")
    if footer.summary_start == 0:
        return None
    fh.seek(footer.summary_start)
    summary = Summary()
    for record in StreamReader(
        fh, skip_magic=True, emit_chunks=True, record_size_limit=limit
    ).records:
        if isinstance(record, Schema):
            summary.schemas[record.id] = record
        elif isinstance(record, Channel):
            summary.channels[record.id] = record
        elif isinstance(record, ChunkIndex):
            summary.chunk_indexes.append(record)
        elif isinstance(record, MetadataIndex):
            summary.metadata_indexes.append(record)
        elif isinstance(record, Footer):
            break
    return summary


def _summary_damage(summary: Summary, size: int) -> str:
    """Why the summary of a ``size``-byte file cannot be used ("" if it can): a chunk
    index that points outside the file."""
    for chunk in summary.chunk_indexes:
        ends = [chunk.chunk_start_offset + chunk.chunk_length]
        ends += chunk.message_index_offsets.values()
        bad = [end for end in ends if not 0 < end <= size]
        if bad:
            return f" (a chunk index points to byte {bad[0]} of {size})"
    return ""


class McapLog:
    """An MCAP file opened for reading: its channels, and raw messages by topic
    (a :class:`~vo_eval.io.ros.container.LogContainer`). Holds no file open between
    calls: each read opens the file again, so there is nothing to close."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.notes: list[str] = []
        self.truncation = ""  # the note saying where a cut file's data stops, else ""
        with _open_log(path) as fh:
            size = fh.size
            head = fh.read(len(MAGIC))
            fh.seek(max(size - len(MAGIC), 0))
            tail = fh.read(len(MAGIC))
            if size == 0:
                raise InputError(f"{path}: empty file, not an MCAP log")
            if head != MAGIC:
                raise InputError(f"{path}: not an MCAP file (starts with {head!r})")
            self.size = size
            self._summary: Summary | None = None
            damage = ""
            if tail == MAGIC and size > 2 * len(MAGIC):
                try:
                    self._summary = _read_summary(fh)
                except _INDEX_ERRORS as exc:
                    damage = f" ({reason(exc)})"
                if self._summary is not None:
                    damage = _summary_damage(self._summary, size)
                    if damage:
                        self._summary = None
        if self._summary is not None and self._summary.chunk_indexes:
            self.indexed = True
            self.channels = dict(self._summary.channels)
            self.schemas = dict(self._summary.schemas)
            self._stats: dict[int, list[int]] | None = None
            cut = self._cut_source()
        else:
            self.indexed = False
            if damage:
                why = f"has a damaged summary{damage}"
            else:
                why = "has no summary" if tail == MAGIC else "does not end with the MCAP magic"
            scanned = self._scan_channels()
            self.channels, self.schemas, self._stats = (
                scanned.channels, scanned.schemas, scanned.stats)
            end = scanned.end
            if end is not None:
                # a file without its end is cut; one with it is damaged where it stops
                what = "truncated?" if tail != MAGIC else end[1]
                self.notes.append(
                    f"{path}: file {why} and its data stops being readable at byte {end[0]} "
                    f"of {size} ({what}); read by scanning, later messages are lost"
                )
            elif self._summary is None:
                self.notes.append(f"{path}: file {why}; read by scanning")
            if end is not None or tail != MAGIC:  # data lost, or the file's end is missing
                self.truncation = self.notes[-1]
            cut = scanned.cut
        if cut:  # converted from a cut log: complete as a file, maybe, not as a recording
            self.notes.append(f"{path}: converted from a cut log ({cut})")
            self.truncation = self.truncation or self.notes[-1]

    # -- channels ----------------------------------------------------------

    def _cut_source(self) -> str:
        """What ``vo-eval convert --allow-truncated`` wrote about its cut source into this
        file's metadata (:data:`~vo_eval.io.ros_msgs.CUT_SOURCE_KEY`), or ""."""
        assert self._summary is not None
        where = [m for m in self._summary.metadata_indexes if m.name == METADATA_NAME]
        if not where:  # nothing to open the file again for (every log but a converted one)
            return ""
        with _open_log(self.path) as fh:
            for index in where:
                try:
                    fh.seek(index.offset)
                    record = next(StreamReader(
                        fh, skip_magic=True, record_size_limit=_record_limit(fh)).records)
                except _INDEX_ERRORS as exc:
                    raise InputError(
                        f"{self.path}: damaged metadata record at byte {index.offset}: "
                        f"{reason(exc)}"
                    ) from exc
                if isinstance(record, Metadata) and record.metadata.get(CUT_SOURCE_KEY):
                    return record.metadata[CUT_SOURCE_KEY]
        return ""

    def _scan(
        self, fh: _LogFile
    ) -> Iterator[Schema | Channel | Message | Metadata | tuple[int, str]]:
        """Records in file order; on damage, yield ``(the byte offset reached, why)`` and
        stop."""
        records = StreamReader(
            fh, skip_magic=False, emit_chunks=True, record_size_limit=_record_limit(fh)
        ).records
        while True:
            try:
                record = next(records)
                found = _chunk_records(record) if isinstance(record, Chunk) else [record]
            except StopIteration:
                return
            except _DATA_ERRORS as exc:
                yield fh.tell(), reason(exc)
                return
            for r in found:
                if isinstance(r, Schema | Channel | Message | Metadata):
                    yield r

    def _scan_channels(self) -> _Scanned:
        channels: dict[int, Channel] = {}
        schemas: dict[int, Schema] = {}
        stats: dict[int, list[int]] = {}
        end: tuple[int, str] | None = None
        cut = ""
        with _open_log(self.path) as fh:
            for record in self._scan(fh):
                if isinstance(record, tuple):
                    end = record
                elif isinstance(record, Metadata):
                    if record.name == METADATA_NAME:
                        cut = cut or record.metadata.get(CUT_SOURCE_KEY, "")
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif record.channel_id in channels:
                    s = stats.setdefault(record.channel_id, [0, record.log_time, record.log_time])
                    s[0] += 1
                    s[1] = min(s[1], record.log_time)
                    s[2] = max(s[2], record.log_time)
        return _Scanned(channels, schemas, stats, end, cut)

    def close(self) -> None:
        """Nothing is held open (class docstring)."""

    def schema_of(self, channel: Channel) -> Schema | None:
        return self.schemas.get(channel.schema_id)

    def _topic_types(self) -> dict[str, set[str]]:
        """topic → the canonical types of its channels ("" for a channel without schema)."""
        kinds: dict[str, set[str]] = {}
        for ch in self.channels.values():
            schema = self.schema_of(ch)
            kinds.setdefault(ch.topic, set()).add(canonical_type(schema.name) if schema else "")
        return kinds

    def types(self) -> dict[str, str]:
        """topic → canonical message type ("" when a channel has no schema, or for a topic
        whose channels carry several types, as rosbags gives it)."""
        kinds = self._topic_types()
        return {topic: next(iter(k)) if len(k) == 1 else "" for topic, k in kinds.items()}

    def several_types(self) -> dict[str, list[str]]:
        return {
            topic: sorted(t or "(no schema)" for t in k)
            for topic, k in sorted(self._topic_types().items())
            if len(k) > 1
        }

    def channel(self, topic: str) -> Channel:
        return next(ch for ch in self.channels.values() if ch.topic == topic)

    def stats(self) -> list[TopicStats]:
        """Per-topic counts and log-time spans (from the message indexes when present)."""
        if self._stats is None:
            self._stats = self._index_stats()
        out = []
        for cid, ch in sorted(self.channels.items(), key=lambda kv: kv[1].topic):
            schema = self.schema_of(ch)
            count, first, last = self._stats.get(cid, [0, 0, 0])
            out.append(
                TopicStats(
                    ch.topic,
                    canonical_type(schema.name) if schema else "",
                    schema.encoding if schema else "",
                    ch.message_encoding,
                    count,
                    first,
                    last,
                )
            )
        return out

    def _index_stats(self) -> dict[int, list[int]]:
        assert self._summary is not None
        stats: dict[int, list[int]] = {}
        with _open_log(self.path) as fh:
            for chunk in self._summary.chunk_indexes:
                if not chunk.message_index_offsets:
                    return self._scan_channels().stats  # no per-chunk indexes: count by reading
                for cid, offset in chunk.message_index_offsets.items():
                    try:
                        fh.seek(offset)
                        record = next(
                            StreamReader(
                                fh, skip_magic=True, record_size_limit=_record_limit(fh)
                            ).records
                        )
                    except _INDEX_ERRORS as exc:
                        raise InputError(
                            f"{self.path}: damaged message index at byte {offset}: {reason(exc)}"
                        ) from exc
                    if not isinstance(record, MessageIndex) or not record.records:
                        continue
                    times = [t for t, _ in record.records]
                    s = stats.setdefault(cid, [0, min(times), max(times)])
                    s[0] += len(times)
                    s[1] = min(s[1], *times)
                    s[2] = max(s[2], *times)
        return stats

    # -- messages ----------------------------------------------------------

    def messages(self, topics: Iterable[str]) -> Iterator[RawMessage]:
        """Raw messages of ``topics``: log-time order when indexed, else file order."""
        wanted = set(topics)
        with _open_log(self.path) as fh:
            if self.indexed:
                for ch, message in self._indexed_messages(fh, wanted):
                    yield ch.topic, message.log_time, message.data
            else:
                channels: dict[int, Channel] = {}
                for record in self._scan(fh):
                    if isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message):
                        known = channels.get(record.channel_id)
                        if known is not None and known.topic in wanted:
                            yield known.topic, record.log_time, record.data

    def _indexed_messages(
        self, fh: _LogFile, wanted: set[str]
    ) -> Iterator[tuple[Channel, Message]]:
        """Through the chunk indexes, in mcap's ``log_time_order``: by log time, then by
        chunk offset and position in the chunk."""
        assert self._summary is not None
        ids = {cid for cid, ch in self.channels.items() if ch.topic in wanted}
        chunks = sorted(
            (
                c
                for c in self._summary.chunk_indexes
                if not c.message_index_offsets or ids.intersection(c.message_index_offsets)
            ),
            key=lambda c: (c.message_start_time, c.chunk_start_offset),
        )
        # (log time, chunk offset, position in chunk, message): read a chunk only once
        # every message queued before its start has been yielded
        queue: list[tuple[int, int, int, Message]] = []
        for index in chunks:
            while queue and queue[0][:2] < (index.message_start_time, index.chunk_start_offset):
                message = heapq.heappop(queue)[3]
                yield self.channels[message.channel_id], message
            for k, record in enumerate(self._chunk(fh, index)):
                if isinstance(record, Message) and record.channel_id in ids:
                    heapq.heappush(queue, (record.log_time, index.chunk_start_offset, k, record))
        while queue:
            message = heapq.heappop(queue)[3]
            yield self.channels[message.channel_id], message

    def _chunk(self, fh: _LogFile, index: ChunkIndex) -> list[McapRecord]:
        offset = index.chunk_start_offset
        where = f"{self.path}: damaged chunk at byte {offset}"
        try:
            fh.seek(offset)
            reader = StreamReader(
                fh, skip_magic=True, emit_chunks=True, record_size_limit=_record_limit(fh)
            )
            record = next(reader.records)
            records = _chunk_records(record) if isinstance(record, Chunk) else None
        except _INDEX_ERRORS as exc:
            raise InputError(f"{where}: {reason(exc)}") from exc
        if records is None:
            raise InputError(f"{where}: the chunk index points to a {type(record).__name__}")
        return records

    def decoder(self, topic: str) -> TopicDecoder:
        """A CDR decoder for ``topic``, from its own schema or vo-eval's copy of a standard
        type."""
        return TopicDecoder(CDR, _cdr_decoder(self, topic))


def _cdr_decoder(log: McapLog, topic: str) -> Callable[[bytes], Any]:
    ch = log.channel(topic)
    where = f"{log.path}: topic {topic!r}"
    kinds = log.several_types().get(topic)
    if kinds:  # each message would be decoded with the first channel's schema
        raise InputError(f"{where}: channels of several message types {kinds!r}")
    if ch.message_encoding != "cdr":
        raise InputError(f"{where}: message encoding {ch.message_encoding!r} is not ROS 2 CDR")
    schema = log.schema_of(ch)
    if schema is None:
        raise InputError(f"{where}: channel has no schema")
    name = canonical_type(schema.name)
    if schema.encoding != "ros2msg":
        if name not in SCHEMAS:
            raise InputError(
                f"{where}: schema {schema.name!r} is written in {schema.encoding!r}, which the "
                f"ROS 2 decoder cannot parse, and it is not a standard type vo-eval knows"
            )
        # The CDR layout of a standard type does not depend on how its schema is written.
        schema = Schema(
            id=schema.id, data=SCHEMAS[name].encode(), encoding="ros2msg", name=schema.name
        )
    try:
        # the vendored rosidl parser also prints each error to stderr; the InputError says it
        with contextlib.redirect_stderr(io.StringIO()):
            decoder = DecoderFactory().decoder_for("cdr", schema)
    except _SCHEMA_ERRORS as exc:
        raise InputError(f"{where}: cannot parse schema {schema.name!r}: {reason(exc)}") from exc
    if decoder is None:
        raise InputError(f"{where}: no decoder for schema {schema.name!r}")

    def decode(data: bytes) -> Any:
        try:
            return decoder(data)
        except _CDR_ERRORS as exc:
            raise InputError(
                f"{where}: cannot decode a {name!r} message ({len(data)} bytes): {reason(exc)}"
            ) from exc

    return decode


class McapSource(RosLogSource):
    """An MCAP log as a frame source (:class:`~vo_eval.io.ros.source.RosLogSource`)."""

    def __init__(self, path: Path, cfg: Config, topics: tp.TopicOptions | None = None) -> None:
        super().__init__(path, cfg, topics, McapLog)


def inspect_mcap(
    path: Path, topics: tp.TopicOptions | None = None, check: bool = False
) -> LogInspection:
    """:func:`~vo_eval.io.ros.inspect.inspect_log` of an MCAP file."""
    return inspect_log(McapLog, path, topics, check)

