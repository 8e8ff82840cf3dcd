"""vo_eval/io/ros/ (MCAP container) on damaged and hostile MCAP files: real logs written with
mcap / mcap-ros2-support in tmp_path, then damaged in one specific way each. Every
failure is an InputError with a one-line message naming the file; nothing allocates
what a length field claims."""

from __future__ import annotations

import struct
import tracemalloc
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pytest
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema
from mcap.writer import CompressionType
from mcap.writer import Writer as RawWriter
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.writer import Writer
from test_mcap_reader import (
    DEPTH,
    DT,
    INFO,
    RGB,
    T0,
    Msg,
    camera_info_msg,
    image_msg,
    pose,
    read_all,
    rgbd_log,
    scene,
    tf_msg,
    write_log,
)

from vo_eval.config import Config
from vo_eval.errors import InputError
from vo_eval.io.ros.mcap_log import McapSource, inspect_mcap
from vo_eval.io.ros_msgs import SCHEMAS
from vo_eval.io.topics import TopicOptions

MAGIC = b"\x89MCAP0\r\n"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POSE = "geometry_msgs/msg/PoseStamped"
TF = "tf2_msgs/msg/TFMessage"


def frames_msgs(n: int = 2) -> list[Msg]:
    out: list[Msg] = []
    for i in range(n):
        bgr, mm = scene(i)
        t = T0 + i * DT
        out.append((RGB, IMAGE, t, image_msg(t, bgr, "bgr8")))
        out.append((DEPTH, IMAGE, t + 5_000_000, image_msg(t + 5_000_000, mm, "16UC1")))
    return out


def raw_log(path: Path, messages: Sequence[Msg], texts: Mapping[str, str] = {}) -> Path:
    """A log whose payloads are standard CDR but whose schema records hold ``texts``
    (type → damaged ros2msg text) instead of the standard definitions."""
    messages = sorted(messages, key=lambda m: m[2])
    with open(path, "wb") as fh:
        w = RawWriter(fh, chunk_size=4096)
        w.start(profile="ros2")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, type_name, log_time, msg in messages:
            if type_name not in schemas:
                text = texts.get(type_name, SCHEMAS[type_name])
                schemas[type_name] = w.register_schema(type_name, "ros2msg", text.encode())
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "cdr", schemas[type_name])
            data = serialize_dynamic(type_name, SCHEMAS[type_name])[type_name](msg)
            w.add_message(channels[topic], log_time, data, log_time)
        w.finish()  # type: ignore[no-untyped-call]
    return path


def assert_one_line(exc: pytest.ExceptionInfo[InputError], path: Path, *parts: str) -> None:
    message = str(exc.value)
    assert str(path) in message and "\n" not in message, message
    for part in parts:
        assert part in message, message


def read_everything(path: Path) -> None:
    inspect_mcap(path)
    with McapSource(path, Config()) as src:
        list(src.frames())
        src.ground_truth()
        src.camera()


def top_level_records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of each record outside chunks, in file order."""
    out, at = [], len(MAGIC)
    while at + 9 <= len(data) - len(MAGIC):
        opcode, length = struct.unpack_from("<BQ", data, at)
        out.append((at, opcode, length))
        at += 9 + length
    return out


# -- schema parsing -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("old", "new", "raised_by_mcap_ros2"),
    [
        ("uint32 nanosec", "uint32nosec", "InvalidFieldDefinition"),
        ("uint32 height", "unt32 height", "InvalidResourceName"),
        ("builtin_interfaces/Time", "builtin_in<erfaces/Time", "InvalidResourceName"),
        ("uint32 width", "uint32 Width", "NameError"),
        ("string frame_id", "string frame_id=x", "NameError"),
        ("uint32 width", "uint32 width do_rectify", "InvalidValue"),
        ("uint8[] data", "uint8[0] data", "TypeError"),
        ("uint32 step", "uint32 step\n ]", "IndexError"),
    ],
)
def test_unparsable_schema_is_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], old: str, new: str, raised_by_mcap_ros2: str
) -> None:
    text = SCHEMAS[IMAGE].replace(old, new, 1)
    log = raw_log(tmp_path / "log.mcap", frames_msgs(), {IMAGE: text})
    with pytest.raises(InputError) as exc:
        McapSource(log, Config()).open()
    assert_one_line(exc, log, f"topic {RGB!r}", f"cannot parse schema {IMAGE!r}")
    assert capsys.readouterr().err == ""  # the parser's own complaints are not printed


# -- fields of decoded messages -------------------------------------------------------


@pytest.mark.parametrize(
    ("type_name", "old", "new", "expected"),
    [
        (IMAGE, "string encoding", "string encodinx", "no field 'encoding'"),
        (IMAGE, "uint32 height", "uint32 heigth", "no field 'height'"),
        # a uint8[] read as uint32 gives its length; bytes(n) would allocate n bytes
        (IMAGE, "uint8[] data", "uint32 data", "field 'data' is 576, not a byte array"),
        (POSE, "builtin_interfaces/Time stamp", "builtin_interfaces/Time stamq", "'header.stamp"),
        (POSE, "float64 x\n", "string x\n", "field 'pose.position.x' is"),
        (CAMERA_INFO, "float64[9] k", "float64 k", "field 'k' is 500.0, not an array"),
        (CAMERA_INFO, "float64[9] k", "float64[3] k", "CameraInfo K has 3 values"),
        (TF, "TransformStamped[] transforms", "TransformStamped transforms", "'transforms' is"),
    ],
)
def test_missing_or_mistyped_field_is_one_line_error(
    tmp_path: Path, type_name: str, old: str, new: str, expected: str
) -> None:
    assert old in SCHEMAS[type_name]
    extra: list[Msg] = [(INFO, CAMERA_INFO, T0, camera_info_msg(T0))]
    extra += [("/mocap/pose", POSE, T0 + k * DT, pose(T0 + k * DT, 0.1 * k)) for k in range(2)]
    if type_name == TF:
        extra = [("/tf", TF, T0 + k * DT, tf_msg(T0 + k * DT, ("w", "b", 0.1 * k))) for k in (0, 1)]
    texts = {type_name: SCHEMAS[type_name].replace(old, new, 1)}
    log = raw_log(tmp_path / "log.mcap", frames_msgs() + extra, texts)
    with pytest.raises(InputError) as exc:
        McapSource(log, Config(), TopicOptions(gt_topic=extra[-1][0])).open()
    assert_one_line(exc, log, expected)


def test_schema_that_contains_itself_is_one_line_error(tmp_path: Path) -> None:
    recursive = SCHEMAS[CAMERA_INFO].replace(
        "uint32 x_offset", "sensor_msgs/RegionOfInterest inner\nuint32 x_offset"
    )
    extra: list[Msg] = [(INFO, CAMERA_INFO, T0, camera_info_msg(T0))]
    log = raw_log(tmp_path / "log.mcap", frames_msgs() + extra, {CAMERA_INFO: recursive})
    with pytest.raises(InputError) as exc:
        McapSource(log, Config()).open()
    assert_one_line(exc, log, f"topic {INFO!r}", f"cannot decode a {CAMERA_INFO!r} message")


# -- record framing: lengths ----------------------------------------------------------


def _uncompressed_log(path: Path) -> bytes:
    with open(path, "wb") as fh:
        writer = Writer(fh, chunk_size=2048, compression=CompressionType.NONE)
        schema = writer.register_msgdef(IMAGE, SCHEMAS[IMAGE])
        for topic, _, log_time, msg in sorted(frames_msgs(3), key=lambda m: m[2]):
            writer.write_message(topic, schema, msg, log_time, log_time)
        writer.finish()  # type: ignore[no-untyped-call]
    return path.read_bytes()


def _patched(data: bytes, at: int, fmt: str, value: int) -> bytes:
    buf = bytearray(data)
    struct.pack_into(fmt, buf, at, value)
    return bytes(buf)


def _within_memory(path: Path, limit_bytes: int = 64 << 20) -> InputError | None:
    """Read ``path`` fully; the InputError it raised, if any; fail on a large allocation."""
    tracemalloc.start()
    try:
        read_everything(path)
        error = None
    except InputError as exc:
        error = exc
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < limit_bytes, f"peak {peak} bytes"
    return error


@pytest.mark.parametrize("claim", [16 << 30, 1 << 40, (1 << 64) - 1])
def test_huge_lengths_are_refused_before_allocating(tmp_path: Path, claim: int) -> None:
    data = _uncompressed_log(tmp_path / "full.mcap")
    chunks = [(at, n) for at, op, n in top_level_records(data) if op == 0x06]
    at, _ = chunks[0]
    name_len = struct.unpack_from("<I", data, at + 9 + 28)[0]
    records_len_at = at + 9 + 32 + name_len  # Chunk: times, sizes, crc, compression, records
    first_inner_len_at = records_len_at + 8 + 1
    cases = {
        "chunk record": _patched(data, at + 1, "<Q", claim),  # mcap's own limit
        "chunk records field": _patched(data, records_len_at, "<Q", claim),
        "record in a chunk": _patched(data, first_inner_len_at, "<Q", claim),
    }
    for what, damaged in cases.items():
        path = tmp_path / f"{what.replace(' ', '_')}.mcap"
        path.write_bytes(damaged)
        error = _within_memory(path)
        if error is not None:
            assert str(path) in str(error) and "\n" not in str(error), (what, error)


def _zstd_log_without_content_size(
    path: Path, uncompressed_size: int | None, summary_start: int = 0
) -> Path:
    """An unindexed log of one chunk whose zstd frame does not record its size, so the
    chunk's ``uncompressed_size`` is what a decompressor would allocate; the footer's
    ``summary_start`` may be damaged to point into the data."""
    inner = RecordBuilder()
    Schema(id=1, name=IMAGE, encoding="ros2msg", data=SCHEMAS[IMAGE].encode()).write(inner)
    encode = serialize_dynamic(IMAGE, SCHEMAS[IMAGE])[IMAGE]
    for cid, topic in ((1, RGB), (2, DEPTH)):
        Channel(id=cid, topic=topic, message_encoding="cdr", schema_id=1, metadata={}).write(inner)
    for topic, _, log_time, msg in frames_msgs(1):
        cid = 1 if topic == RGB else 2
        Message(
            channel_id=cid, sequence=0, log_time=log_time, publish_time=log_time, data=encode(msg)
        ).write(inner)
    plain = inner.end()  # type: ignore[no-untyped-call]
    out = RecordBuilder()
    out.write(MAGIC)
    Header(profile="ros2", library="test").write(out)
    Chunk(
        compression="zstd",
        data=zstandard.ZstdCompressor(write_content_size=False).compress(plain),
        message_start_time=T0,
        message_end_time=T0 + DT,
        uncompressed_crc=0,
        uncompressed_size=len(plain) if uncompressed_size is None else uncompressed_size,
    ).write(out)
    DataEnd(data_section_crc=0).write(out)
    Footer(summary_start=summary_start, summary_offset_start=0, summary_crc=0).write(out)
    out.write(MAGIC)
    path.write_bytes(out.end())  # type: ignore[no-untyped-call]
    return path


def test_zstd_chunk_claiming_terabytes_is_refused(tmp_path: Path) -> None:
    good = _zstd_log_without_content_size(tmp_path / "good.mcap", None)
    (frame,) = read_all(good)
    np.testing.assert_array_equal(frame.bgr, scene(0)[0])
    for claim in (16 << 30, 1 << 40, (1 << 64) - 1):
        bad = _zstd_log_without_content_size(tmp_path / f"bad_{claim}.mcap", claim)
        error = _within_memory(bad)
        assert error is not None
        assert str(bad) in str(error) and "stops being readable at byte" in str(error)
    # a footer whose summary starts at the header: the summary reader meets the chunk too
    at_header = _zstd_log_without_content_size(tmp_path / "summary.mcap", 16 << 30, len(MAGIC))
    error = _within_memory(at_header)
    assert error is not None and str(at_header) in str(error)


# -- record framing: offsets and seeks ------------------------------------------------


def _summary_start(data: bytes) -> int:
    return int(struct.unpack_from("<Q", data, len(data) - len(MAGIC) - 20)[0])


def _chunk_index_fields(log: Path) -> tuple[int, int]:
    """The first chunk's start offset and its first message index offset."""
    from mcap.reader import SeekingReader

    with open(log, "rb") as fh:
        summary = SeekingReader(fh).get_summary()
    assert summary is not None
    first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    return first.chunk_start_offset, min(first.message_index_offsets.values())


@pytest.mark.parametrize("field", ["message index offset", "chunk start offset"])
@pytest.mark.parametrize("value", [1 << 62, (1 << 64) - 1])
def test_index_offset_outside_the_file_falls_back_to_scanning(
    tmp_path: Path, field: str, value: int
) -> None:
    log = rgbd_log(tmp_path / "log.mcap", n=3, chunk_size=2048)
    full = read_all(log)
    data = log.read_bytes()
    chunk_at, index_at = _chunk_index_fields(log)
    old = struct.pack("<Q", index_at if field == "message index offset" else chunk_at)
    at = data.index(old, _summary_start(data))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(_patched(data, at, "<Q", value))
    seen = inspect_mcap(bad)
    assert not seen.indexed and any("damaged summary" in n for n in seen.notes), seen.notes
    frames = read_all(bad)
    assert [f.stamp_ns for f in frames] == [f.stamp_ns for f in full]


def test_chunk_index_pointing_into_a_record_is_one_line_error(tmp_path: Path) -> None:
    log = rgbd_log(tmp_path / "log.mcap", n=3, chunk_size=2048)
    data = log.read_bytes()
    chunk_at, _ = _chunk_index_fields(log)
    at = data.index(struct.pack("<Q", chunk_at), _summary_start(data))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(_patched(data, at, "<Q", chunk_at + 3))
    with pytest.raises(InputError) as exc:
        read_all(bad)
    assert_one_line(exc, bad, f"damaged chunk at byte {chunk_at + 3}")


def test_a_chunk_whose_bytes_changed_is_refused_by_its_crc(tmp_path: Path) -> None:
    """One byte of an image changed inside an uncompressed chunk: the framing is intact,
    so only the chunk's CRC tells (the review's changed depth payload moved the ATE with
    no word); a chunk written with CRC 0 (none computed) is read as it is."""
    messages = sorted(frames_msgs(3), key=lambda m: m[2])
    path = tmp_path / "log.mcap"
    with open(path, "wb") as fh:
        w = RawWriter(fh, chunk_size=1 << 20, compression=CompressionType.NONE)
        w.start(profile="ros2")
        schema = w.register_schema(IMAGE, "ros2msg", SCHEMAS[IMAGE].encode())
        channels = {t: w.register_channel(t, "cdr", schema) for t in (RGB, DEPTH)}
        for topic, type_name, log_time, msg in messages:
            data = serialize_dynamic(type_name, SCHEMAS[type_name])[type_name](msg)
            w.add_message(channels[topic], log_time, data, log_time)
        w.finish()  # type: ignore[no-untyped-call]
    read_all(path)
    data = bytearray(path.read_bytes())
    (at, _, length), *_ = [r for r in top_level_records(bytes(data)) if r[1] == 0x06]
    crc_at = at + 9 + 8 + 8 + 8
    end = at + 9 + length - 1  # the chunk's last byte: the last image's last pixel
    data[end] ^= 0x40
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(InputError) as exc:
        read_all(bad)
    assert_one_line(exc, bad, f"damaged chunk at byte {at}", "do not match its CRC")
    scanned = bytearray(data)
    footer = len(scanned) - 8 - 29
    scanned[footer + 9:footer + 17] = bytes(8)  # no summary: read by scanning
    (tmp_path / "scanned.mcap").write_bytes(bytes(scanned))
    with pytest.raises(InputError) as exc:  # the scan stops there, saying why
        read_all(tmp_path / "scanned.mcap")
    assert "do not match its CRC" in str(exc.value) and "truncated?" not in str(exc.value)
    data[crc_at:crc_at + 4] = bytes(4)  # no CRC written: nothing to check against
    bad.write_bytes(bytes(data))
    read_all(bad)


def test_a_topic_of_two_message_types_is_named_not_read_as_one(tmp_path: Path) -> None:
    """Two channels on one topic with different schemas: mcap_ros2 would decode every
    message with the first one's (the review: "message has no field 'child_frame_id'",
    or "no ground truth" with the pose topic listed), as a bag's connections of two types
    are refused. The ground truth, which no other topic can give, names the topic; an
    unused one is a note."""
    messages = sorted(frames_msgs(3), key=lambda m: m[2])
    extra = [("/robot/pose", POSE, T0 + k * DT, pose(T0 + k * DT, 0.1 * k)) for k in range(3)]
    extra += [("/robot/pose", TF, T0 + k * DT + 1, tf_msg(T0 + k * DT + 1, ("w", "b", 5.0)))
              for k in range(3)]
    extra += [("/other", t, T0 + k, m) for k, (t, m) in enumerate(  # the pose channel last
        [(TF, tf_msg(T0, ("w", "b", 1.0))), (POSE, pose(T0 + 1, 0.0))])]

    def write(path: Path, msgs: Sequence[Msg]) -> Path:
        with open(path, "wb") as fh:
            w = RawWriter(fh)
            w.start(profile="ros2")
            schemas: dict[str, int] = {}
            channels: dict[tuple[str, str], int] = {}
            for topic, type_name, log_time, msg in sorted(msgs, key=lambda m: m[2]):
                if type_name not in schemas:
                    text = SCHEMAS[type_name].encode()
                    schemas[type_name] = w.register_schema(type_name, "ros2msg", text)
                if (topic, type_name) not in channels:
                    channels[topic, type_name] = w.register_channel(
                        topic, "cdr", schemas[type_name])
                data = serialize_dynamic(type_name, SCHEMAS[type_name])[type_name](msg)
                w.add_message(channels[topic, type_name], log_time, data, log_time)
            w.finish()  # type: ignore[no-untyped-call]
        return path

    bad = write(tmp_path / "gt.mcap", [*messages, *extra[:6]])
    with McapSource(bad, Config()) as src:  # frames read: a --gt-file run needs no more
        assert len(list(src.frames())) == 3
        with pytest.raises(InputError) as exc:
            src.ground_truth()
    assert_one_line(exc, bad, "topic '/robot/pose' carries several message types "
                    f"['{POSE}', '{TF}'], so it cannot be the ground-truth topic")
    other = write(tmp_path / "other.mcap", [*messages, *extra[:3], *extra[-2:]])
    with McapSource(other, Config()) as src:
        assert src.selection.get("gt") == "/robot/pose"
        assert f"topic '/other' carries several message types ['{POSE}', '{TF}']: not read" \
            in src.notes
        with pytest.raises(InputError, match="'/other': channels of several message types"):
            src._opened().decoder("/other")
    from click.testing import CliRunner
    from vo_eval.cli import main

    shown = CliRunner().invoke(main, ["inspect", str(other)])
    assert shown.exit_code == 0, shown.output
    could = shown.output.split("could name")[1]
    assert "/other" not in could  # run would refuse it as an estimate


def test_image_stamps_a_folder_would_refuse_are_refused(tmp_path: Path) -> None:
    """Two colour images with one stamp (pairing silently dropped one: 11 frames of 12
    evaluated) and a ``nanosec`` beyond 10^9 (4294967295 moved the frame by 4.3 s, seen
    only as a frame without matches): a TUM folder refuses its like."""
    messages = frames_msgs(3)
    twin = list(messages[2])
    twin[3] = {**twin[3], "header": messages[0][3]["header"]}
    path = write_log(tmp_path / "twin.mcap", [*messages[:2], tuple(twin), *messages[3:]])
    with pytest.raises(InputError) as exc:
        McapSource(path, Config()).open()
    assert_one_line(exc, path, f"topic '{RGB}': two images are stamped {T0} ns")
    wrapped = list(messages[2])
    stamp = {"sec": (T0 + DT) // 10**9, "nanosec": 2**32 - 1}
    wrapped[3] = {**wrapped[3], "header": {"stamp": stamp, "frame_id": "cam"}}
    path = write_log(tmp_path / "wrapped.mcap", [*messages[:2], tuple(wrapped), *messages[3:]])
    with pytest.raises(InputError) as exc:
        McapSource(path, Config()).open()
    assert_one_line(exc, path, "header.stamp.nanosec = 4294967295 is not a time")


@pytest.mark.parametrize("middle", [b"", b"\x00" * 5, b"\x02" * 20])
def test_tiny_file_with_magic_at_both_ends(tmp_path: Path, middle: bytes) -> None:
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(MAGIC + middle + MAGIC)
    with pytest.raises(InputError) as exc:
        McapSource(tiny, Config()).open()
    assert_one_line(exc, tiny)
    seen = inspect_mcap(tiny)
    assert seen.topics == () and seen.notes


def test_image_step_claiming_gigabytes_costs_no_memory(tmp_path: Path) -> None:
    """A one-row image may lack its row padding; a huge step must not be padded out."""
    bgr, mm = scene(0)
    colour = image_msg(T0, bgr[:1], "bgr8")
    depth = image_msg(T0, mm[:1], "16UC1")
    colour["step"] = depth["step"] = 1 << 31
    log = raw_log(tmp_path / "log.mcap", [(RGB, IMAGE, T0, colour), (DEPTH, IMAGE, T0, depth)])
    tracemalloc.start()
    try:
        (frame,) = read_all(log)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 << 20, f"peak {peak} bytes"
    np.testing.assert_array_equal(frame.bgr, bgr[:1])
    np.testing.assert_array_equal(frame.depth_m, mm[:1] / np.float32(1000.0))


@pytest.mark.parametrize(
    "compression", [CompressionType.NONE, CompressionType.LZ4, CompressionType.ZSTD]
)
@pytest.mark.parametrize("off_by", [-1, 1, 4096])
def test_a_chunk_whose_header_lies_about_its_size_is_refused(
    tmp_path: Path, compression: CompressionType, off_by: int
) -> None:
    """A chunk's ``uncompressed_size`` that its records do not have is damage (an error
    to ``mcap doctor`` too), not a field to ignore: one line naming the file and the
    chunk, whatever the compression; the same log with the true size reads, and an lz4
    chunk is decompressed into the size it claims, not into a buffer of the 1 GiB limit
    (within_memory's 64 MB)."""
    path = tmp_path / "log.mcap"
    with open(path, "wb") as fh:
        writer = Writer(fh, chunk_size=2048, compression=compression)
        schema = writer.register_msgdef(IMAGE, SCHEMAS[IMAGE])
        for topic, _, log_time, msg in sorted(frames_msgs(3), key=lambda m: m[2]):
            writer.write_message(topic, schema, msg, log_time, log_time)
        writer.finish()  # type: ignore[no-untyped-call]
    data = path.read_bytes()
    assert _within_memory(path) is None
    at = next(at for at, op, _ in top_level_records(data) if op == 0x06)
    size_at = at + 9 + 16  # Chunk: message start and end times, then uncompressed_size
    (size,) = struct.unpack_from("<Q", data, size_at)
    lying = tmp_path / "lying.mcap"
    lying.write_bytes(_patched(data, size_at, "<Q", size + off_by))
    error = _within_memory(lying)
    assert error is not None
    message = str(error)
    assert message.startswith(f"{lying}: damaged chunk at byte {at}") and "\n" not in message
    if compression is CompressionType.LZ4 and off_by < 0:  # lz4 stops at the claim
        assert f"holds more than the {size + off_by} uncompressed bytes its header" in message
    else:
        assert f"claims {size + off_by} uncompressed bytes, its data hold {size}" in message
