"""vo_eval/io/images.py: image sizes come from the header, a too-large or damaged image is
refused before OpenCV decodes it, for TUM frames and MCAP CompressedImage/compressedDepth."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import simplejpeg
from conftest import cut_sample
from test_mcap_reader import (
    DT,
    RGB,
    T0,
    H,
    W,
    camera_info_msg,
    compressed_msg,
    png,
    rgbd_log,
)

from vo_eval.config import Config
from vo_eval.errors import InputError
from vo_eval.io import images
from vo_eval.io.images import ImageLimit, decode_image, image_size
from vo_eval.io.ros.mcap_log import McapSource
from vo_eval.io.tum import TumSource

SIZES = [(1, 1), (17, 5), (640, 480), (3, 700)]


def _noise(w: int, h: int, channels: int = 3, dtype: Any = np.uint8) -> np.ndarray:
    top = 256 if dtype == np.uint8 else 65536
    return np.random.default_rng(w * 1000 + h).integers(0, top, (h, w, channels)).astype(dtype)


def _jpeg(w: int, h: int, progressive: bool = False) -> bytes:
    params = [cv2.IMWRITE_JPEG_PROGRESSIVE, 1] if progressive else []
    return bytes(cv2.imencode(".jpg", _noise(w, h), params)[1].tobytes())


def _forge_jpeg(data: bytes, w: int, h: int) -> bytes:
    """``data`` with its SOF segment claiming ``w`` × ``h``."""
    b = bytearray(data)
    pos = 2
    while b[pos + 1] not in (0xC0, 0xC2):
        pos += 2 + struct.unpack_from(">H", b, pos + 2)[0]
    struct.pack_into(">HH", b, pos + 5, h, w)
    return bytes(b)


@pytest.mark.parametrize(("w", "h"), SIZES)
def test_header_sizes_match_what_opencv_decodes(w: int, h: int) -> None:
    for data in (
        png(_noise(w, h)),
        bytes(cv2.imencode(".png", _noise(w, h, 1, np.uint16)[:, :, 0])[1].tobytes()),
        _jpeg(w, h),
        _jpeg(w, h, progressive=True),  # SOF2
    ):
        fmt, width, height = image_size(data)
        decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert (width, height) == (decoded.shape[1], decoded.shape[0]) == (w, h), fmt


@pytest.fixture
def no_decoder(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if OpenCV or simplejpeg is asked to decode."""

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a decoder was called")

    monkeypatch.setattr(cv2, "imdecode", refuse)
    monkeypatch.setattr(simplejpeg, "decode_jpeg", refuse)


def test_a_631_byte_jpeg_claiming_30000_squared_is_refused_unread(no_decoder: None) -> None:
    bomb = _forge_jpeg(_jpeg(8, 8), 30000, 30000)
    assert len(bomb) < 1000
    with pytest.raises(InputError, match=r"30000x30000 image: too large.*refused before decoding"):
        decode_image(bomb, cv2.IMREAD_COLOR, "f.jpg", ImageLimit(Config().input.max_image_pixels))


def test_the_camera_size_bounds_the_image_when_known(no_decoder: None) -> None:
    data = png(_noise(W + 1, H))
    with pytest.raises(InputError, match=f"too large for the camera's {W}x{H}"):
        decode_image(data, cv2.IMREAD_COLOR, "f.png", ImageLimit(1 << 24, W, H))


@pytest.mark.parametrize(
    ("damage", "fragment"),
    [
        (lambda d: d[: len(d) // 2], "cut short"),
        (lambda d: d[:60] + bytes([d[60] ^ 0x01]) + d[61:], "fails its CRC"),
        (lambda d: d[:8] + d[33:], "does not start with an IHDR chunk"),
        (lambda d: b"BM" + d[2:], "not a PNG or JPEG"),
    ],
)
def test_damaged_png_is_refused_before_libpng_sees_it(
    no_decoder: None, damage: Any, fragment: str
) -> None:
    data = damage(png(_noise(64, 48)))
    with pytest.raises(InputError, match=fragment):
        decode_image(data, cv2.IMREAD_COLOR, "f.png", ImageLimit(1 << 24))


def _idat_chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset of its data, length) of every IDAT chunk of a PNG."""
    out, pos = [], 8
    while pos < len(data):
        length, kind = struct.unpack_from(">I4s", data, pos)
        if kind == b"IDAT":
            out.append((pos + 8, length))
        pos += 12 + length
    return out


@pytest.mark.parametrize("where", ["first", "past 5 kB", "last"])
def test_a_flipped_byte_anywhere_in_a_large_chunk_fails_its_crc(
    no_decoder: None, where: str
) -> None:
    data = png(_noise(640, 480))
    start, length = _idat_chunks(data)[0]
    assert length > 5 * 1024  # the CRC runs over such a chunk in pieces
    at = start + {"first": 0, "past 5 kB": 5 * 1024 + 3, "last": length - 1}[where]
    damaged = data[:at] + bytes([data[at] ^ 0x40]) + data[at + 1 :]
    with pytest.raises(InputError, match="fails its CRC"):
        decode_image(damaged, cv2.IMREAD_COLOR, "f.png", ImageLimit(1 << 24))


def test_the_header_check_takes_each_chunks_crc_as_zlib_computes_it_keeping_the_gil(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Every chunk's CRC is taken once, in pieces of at most 5 kB: ISA-L's crc32, like
    CPython's zlib.crc32, lets the GIL go above that, and a decode thread coming back
    from it waits behind the VO's thread. It is zlib's CRC-32 at every length, a
    multi-megabyte chunk included."""
    import zlib

    from isal import isal_zlib

    import vo_eval.io.png as png_module

    sizes: list[int] = []

    class Recording:
        @staticmethod
        def crc32(data: Any, value: int = 0) -> int:
            sizes.append(len(data))
            return int(isal_zlib.crc32(data, value))

    rng = np.random.default_rng(7)
    for n in (0, 1, 5 * 1024, 5 * 1024 + 1, 3 << 20):
        piece = memoryview(rng.integers(0, 256, n, dtype=np.uint8).tobytes())
        assert png_module._crc32(piece) == zlib.crc32(piece), n
    monkeypatch.setattr(png_module, "isal_zlib", Recording)
    data = png(_noise(640, 480))
    assert image_size(data) == ("PNG", 640, 480)
    assert sizes and max(sizes) <= 5 * 1024
    assert sum(sizes) == sum(length + 4 for _, length in _idat_chunks(data)) + 17 + 4


def test_cut_jpeg_is_refused(no_decoder: None) -> None:
    data = _jpeg(64, 48)
    with pytest.raises(InputError, match="JPEG is cut short"):
        decode_image(data[: len(data) - 100], cv2.IMREAD_COLOR, "f.jpg", ImageLimit(1 << 24))


@pytest.mark.parametrize("grey", [False, True])
@pytest.mark.parametrize("progressive", [False, True])
def test_a_jpeg_decodes_to_the_pixels_opencv_gives(grey: bool, progressive: bool) -> None:
    image = _noise(64, 48)[:, :, 0] if grey else _noise(64, 48)
    params = [cv2.IMWRITE_JPEG_QUALITY, 80, cv2.IMWRITE_JPEG_PROGRESSIVE, int(progressive)]
    data = bytes(cv2.imencode(".jpg", image, params)[1].tobytes())
    for flags in (cv2.IMREAD_COLOR, cv2.IMREAD_UNCHANGED):
        ours = decode_image(data, flags, "f.jpg", ImageLimit(1 << 24))
        theirs = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
        assert ours.dtype == np.uint8 and ours.shape == theirs.shape
        assert np.array_equal(ours, theirs)


@pytest.mark.parametrize("name", ["sampling_4x2.jpg", "sampling_1x4.jpg"])
def test_a_jpeg_of_unusual_chroma_sampling_decodes_as_opencv_decodes_it(name: str) -> None:
    """4:1:0 (luma 4x2), which TurboJPEG's header reader cannot name, and 4:4:1 (1x4),
    which simplejpeg cannot (made with libjpeg-turbo's cjpeg -sample): both decode, with
    either flag, to OpenCV's pixels, not an error or a traceback."""
    data = (Path(__file__).parent / "data" / name).read_bytes()
    for flags in (cv2.IMREAD_COLOR, cv2.IMREAD_UNCHANGED):
        for lenient in (False, True):
            ours = decode_image(data, flags, name, ImageLimit(1 << 24, damaged_jpeg=lenient))
            theirs = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
            assert ours.shape == theirs.shape == (32, 48, 3)
            assert np.array_equal(ours, theirs)


@pytest.mark.parametrize("fmt", ["PNG", "JPEG"])
def test_an_exif_orientation_is_not_applied_to_either_format(fmt: str) -> None:
    """The pixels as the camera stored them (its intrinsics hold for those): OpenCV would
    turn a PNG's or a JPEG's image by an EXIF orientation of 6 (90°) by default."""
    import io

    from PIL import Image

    image = Image.fromarray(_noise(40, 20))
    exif = Image.Exif()
    exif[0x0112] = 6  # Orientation: rotate 90° clockwise to view
    buf = io.BytesIO()
    image.save(buf, fmt, exif=exif, **({"quality": 95} if fmt == "JPEG" else {}))
    data = buf.getvalue()
    assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR).shape == (40, 20, 3)
    for flags in (cv2.IMREAD_COLOR, cv2.IMREAD_UNCHANGED):
        assert decode_image(data, flags, "f", ImageLimit(1 << 24)).shape == (20, 40, 3)
        # the file as it came, to OpenCV: the way a JPEG of a sampling TurboJPEG does not
        # know and a PNG too large to store go (the stored PNG drops its eXIf chunk)
        assert images._decode_with_opencv(data, flags, "f", fmt).shape == (20, 40, 3)


@pytest.mark.parametrize("padding", [b"\x00" * 7, b"\xff" * 16, b"\x00\xff\x00"])
def test_bytes_after_the_end_marker_are_ignored(padding: bytes) -> None:
    data = _jpeg(64, 48)
    ours = decode_image(data + padding, cv2.IMREAD_COLOR, "f.jpg", ImageLimit(1 << 24))
    assert np.array_equal(ours, cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR))


def _scan_start(data: bytes) -> int:
    """Where a baseline JPEG's entropy-coded data begins (after its SOS segment)."""
    pos = data.index(b"\xff\xda")
    return pos + 2 + struct.unpack_from(">H", data, pos + 2)[0]


def _scan_changed(data: bytes) -> bytes:
    """``data`` with 200 bytes of its scan, from its start, replaced (still ending in EOI)."""
    start = _scan_start(data)
    return data[:start] + bytes(range(40, 240)) + data[start + 200 :]


@pytest.mark.parametrize(
    ("damage", "fragment"),
    [  # the file still ends with EOI, so the header check passes both
        (_scan_changed, "Corrupt JPEG data"),
        (lambda d: d[: (_scan_start(d) + len(d)) // 2] + b"\xff\xd9",
         "premature end of data segment"),
    ],
    ids=["bytes changed in the scan", "cut and closed with EOI"],
)
def test_a_jpeg_damaged_in_its_scan_is_refused_where_opencv_fills_it_grey(
    damage: Any, fragment: str
) -> None:
    good = _jpeg(320, 240)
    data = damage(good)
    assert image_size(data) == ("JPEG", 320, 240)
    grey = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert grey is not None and grey.shape == (240, 320, 3)  # OpenCV: an image, and a warning
    refused = f"^f.jpg: corrupt or unsupported image: JPEG: .*{fragment}.*accept_damaged_jpeg"
    with pytest.raises(InputError, match=refused):
        decode_image(data, cv2.IMREAD_COLOR, "f.jpg", ImageLimit(1 << 24))
    # input.accept_damaged_jpeg: used as libjpeg decodes it, as OpenCV would
    used = decode_image(data, cv2.IMREAD_COLOR, "f.jpg", ImageLimit(1 << 24, damaged_jpeg=True))
    assert np.array_equal(used, grey)


def test_a_jpeg_no_decoder_can_read_is_refused_without_the_hint() -> None:
    good = _jpeg(64, 48)
    start = _scan_start(good)
    data = good[: start - 30] + bytes(30) + good[start:]  # inside the SOS/DHT headers
    for lenient in (False, True):
        with pytest.raises(InputError, match=r"^f\.jpg: corrupt or unsupported image.*JPEG") as err:
            decode_image(data, cv2.IMREAD_COLOR, "f.jpg", ImageLimit(1 << 24, damaged_jpeg=lenient))
        assert "accept_damaged_jpeg" not in str(err.value)


def test_a_damaged_jpeg_frame_stops_a_run_in_one_line(tmp_path: Path) -> None:
    """libjpeg's own warning ("Corrupt JPEG data: ...", from C to the process's stderr)
    is not printed beside ours, and no result is written."""
    trial = cut_sample(tmp_path / "t", 6)
    lines = (trial / "rgb.txt").read_text().splitlines()
    stamp, name = lines[3].split()
    good = bytes(cv2.imencode(".jpg", cv2.imread(str(trial / name)))[1].tobytes())
    (trial / name).unlink()
    jpg = name.replace(".png", ".jpg")
    (trial / jpg).write_bytes(_scan_changed(good))
    lines[3] = f"{stamp} {jpg}"
    (trial / "rgb.txt").write_text("\n".join(lines) + "\n")
    exe = Path(sys.executable).parent / "vo-eval"
    proc = subprocess.run([str(exe), "run", str(trial), "--out", str(tmp_path / "r"),
                           "--no-figures"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("vo-eval: error: "), proc.stderr
    assert f"{jpg}: corrupt or unsupported image: JPEG: Corrupt JPEG data" in proc.stderr
    assert not (tmp_path / "r" / "run.json").exists()
    proc = subprocess.run([str(exe), "run", str(trial), "--out", str(tmp_path / "r"),
                           "--no-figures", "--set", "input.accept_damaged_jpeg=true"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Corrupt JPEG" not in proc.stderr  # libjpeg's warning is not printed either
    # converted so, the output cannot tell: convert says that it does not
    proc = subprocess.run([str(exe), "convert", "tum", str(trial), str(tmp_path / "c.mcap"),
                           "--set", "input.accept_damaged_jpeg=true"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "found damaged is written to" in proc.stderr and "nothing in it says so" in proc.stderr


def test_a_damaged_jpeg_in_a_log_is_refused_naming_its_message(tmp_path: Path) -> None:
    def colour(t: int, bgr: np.ndarray) -> Any:
        data = bytes(cv2.imencode(".jpg", bgr)[1].tobytes())
        if t == T0 + DT:
            data = _scan_changed(data)
        return RGB + "/compressed", "sensor_msgs/msg/CompressedImage", t + 10**6, \
            compressed_msg(t, "jpeg", data)

    log = rgbd_log(tmp_path / "jpeg.mcap", colour=colour)
    with McapSource(log, Config()) as src:
        frames = src.frames()
        assert next(frames).bgr.shape == (H, W, 3)
        with pytest.raises(InputError, match=r"/compressed.*: corrupt or unsupported image: "
                           r"JPEG: Corrupt JPEG data"):
            next(frames)


def test_tum_frame_bomb_is_refused_before_decoding(tmp_path: Path, no_decoder: None) -> None:
    trial = cut_sample(tmp_path / "t", 3)
    first = (trial / "rgb.txt").read_text().split()[1]
    (trial / first).write_bytes(_forge_jpeg(_jpeg(8, 8), 30000, 30000))
    with TumSource(trial, Config()) as src, pytest.raises(InputError, match="refused before"):
        next(iter(src.frames()))


@pytest.mark.parametrize("kind", ["jpeg", "png", "compressedDepth"])
def test_mcap_compressed_bomb_is_refused_against_camera_info(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kind: str
) -> None:
    decoded: list[tuple[int, ...]] = []
    imdecode = cv2.imdecode

    def recording(buf: Any, flags: int) -> Any:
        img = imdecode(buf, flags)
        decoded.append(img.shape)
        return img

    def recording_jpeg(data: bytes, *args: Any, **kwargs: Any) -> Any:
        img = decode_jpeg(data, *args, **kwargs)
        decoded.append(img.shape)
        return img

    decode_jpeg = simplejpeg.decode_jpeg
    monkeypatch.setattr(cv2, "imdecode", recording)
    monkeypatch.setattr(simplejpeg, "decode_jpeg", recording_jpeg)
    big = _forge_jpeg(_jpeg(8, 8), 30000, 30000) if kind == "jpeg" else png(_noise(W * 2, H))
    info = [("/camera/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", 1,
             camera_info_msg(0))]

    def colour(t: int, bgr: np.ndarray) -> Any:
        data = big if kind != "compressedDepth" else png(bgr)
        return RGB + "/compressed", "sensor_msgs/msg/CompressedImage", t + 10**6, \
            compressed_msg(t, kind if kind != "compressedDepth" else "png", data)

    def depth(t: int, mm: np.ndarray) -> Any:
        if kind != "compressedDepth":
            from test_mcap_reader import DEPTH, image_msg

            return DEPTH, "sensor_msgs/msg/Image", t + 10**6, image_msg(t, mm, "16UC1")
        data = struct.pack("<iff", 0, 0.0, 0.0) + png(np.zeros((H * 3, W), np.uint16))
        return ("/camera/depth/compressedDepth", "sensor_msgs/msg/CompressedImage", t + 10**6,
                compressed_msg(t, "16UC1; compressedDepth png", data))

    log = rgbd_log(tmp_path / "bomb.mcap", colour=colour, depth=depth, extra=info)
    with pytest.raises(InputError, match=f"too large for the camera's {W}x{H}"):
        McapSource(log, Config()).__enter__()
    assert all(shape[:2] == (H, W) for shape in decoded)  # only the colour of a good frame


def test_corrupt_png_in_a_run_prints_one_line_and_no_libpng_noise(tmp_path: Path) -> None:
    """libpng writes "libpng error: ..." to the process's stderr from C; the CRC check keeps
    a damaged frame away from it, so the only line is ours."""
    trial = cut_sample(tmp_path / "t", 4)
    name = [ln for ln in (trial / "rgb.txt").read_text().splitlines() if ln[0] != "#"][1].split()[1]
    png_path = trial / name
    data = bytearray(png_path.read_bytes())
    data[200:700] = bytes(500)  # inside the first IDAT chunk, its CRC now wrong
    png_path.write_bytes(bytes(data))
    exe = Path(sys.executable).parent / "vo-eval"
    proc = subprocess.run([str(exe), "run", str(trial), "--out", str(tmp_path / "r"),
                           "--no-figures"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("vo-eval: error: "), proc.stderr
    assert "libpng" not in proc.stderr and name in proc.stderr
