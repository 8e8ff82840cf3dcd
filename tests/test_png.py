"""vo_eval/io/png.py: a PNG's zlib stream is checked before OpenCV decodes it, and the
stored form handed to OpenCV decodes to the original's pixels, for every PNG layout."""

from __future__ import annotations

import io
import re
import struct
import subprocess
import sys
import tracemalloc
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import cut_sample
from PIL import Image

from vo_eval.errors import InputError
from vo_eval.io.images import ImageLimit, decode_image
from vo_eval.io.png import checked_png, png_layout

LIMIT = ImageLimit(1 << 24)


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _with_stream(data: bytes, stream: bytes) -> bytes:
    """``data`` with its IDAT chunks replaced by one holding ``stream``, every CRC valid:
    what a writer that corrupted its own data before checksumming the chunks gives."""
    out, pos, placed = [data[:8]], 8, False
    while pos < len(data):
        length, kind = struct.unpack_from(">I4s", data, pos)
        end = pos + 12 + length
        if kind != b"IDAT":
            out.append(data[pos:end])
        elif not placed:
            out.append(_chunk(b"IDAT", stream))
            placed = True
        pos = end
    return b"".join(out)


def _stream(data: bytes) -> bytes:
    parts, pos = [], 8
    while pos < len(data):
        length, kind = struct.unpack_from(">I4s", data, pos)
        if kind == b"IDAT":
            parts.append(data[pos + 8 : pos + 8 + length])
        pos += 12 + length
    return b"".join(parts)


def _rng_image(shape: tuple[int, ...], dtype: type) -> np.ndarray:
    top = 256 if dtype is np.uint8 else 65536
    smooth = np.linspace(0, top - 1, shape[1], dtype=np.float64)[None, :]  # compresses
    noise = np.random.default_rng(sum(shape)).integers(0, top // 8, shape)
    base = np.broadcast_to(smooth if len(shape) == 2 else smooth[..., None], shape)
    return ((base + noise) % top).astype(dtype)


def _pil_png(img: Image.Image) -> bytes:
    buffer = io.BytesIO()
    img.save(buffer, format="PNG")
    return buffer.getvalue()


def _interlaced(grey: np.ndarray) -> bytes:
    """An 8-bit grey Adam7-interlaced PNG of ``grey``, written here (no encoder we have
    writes one): each pass's rows with filter byte 0."""
    h, w = grey.shape
    rows = []
    for x0, y0, dx, dy in ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4),
                           (0, 2, 2, 4), (1, 0, 2, 2), (0, 1, 1, 2)):  # fmt: skip
        sub = grey[y0::dy, x0::dx]
        if sub.size:
            rows += [b"\x00" + row.tobytes() for row in sub]
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 1)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr)
            + _chunk(b"IDAT", zlib.compress(b"".join(rows))) + _chunk(b"IEND", b""))  # fmt: skip


def _layouts() -> dict[str, bytes]:
    grey8 = _rng_image((37, 53), np.uint8)
    return {
        "grey 8": bytes(cv2.imencode(".png", grey8)[1]),
        "grey 16 (depth)": bytes(cv2.imencode(".png", _rng_image((48, 64), np.uint16))[1]),
        "BGR 8": bytes(cv2.imencode(".png", _rng_image((480, 640, 3), np.uint8))[1]),
        "BGR 16": bytes(cv2.imencode(".png", _rng_image((31, 29, 3), np.uint16))[1]),
        "BGRA 8": bytes(cv2.imencode(".png", _rng_image((20, 30, 4), np.uint8))[1]),
        "grey+alpha 8": _pil_png(Image.fromarray(_rng_image((9, 11, 2), np.uint8), "LA")),
        "palette": _pil_png(Image.fromarray(grey8).convert("P")),
        "1 bit": _pil_png(Image.fromarray(grey8 > 128)),
        "interlaced, 13x11": _interlaced(_rng_image((11, 13), np.uint8)),
        "interlaced, 1x1": _interlaced(np.array([[7]], dtype=np.uint8)),
        "1x1": bytes(cv2.imencode(".png", np.zeros((1, 1), np.uint8))[1]),
        "blocks of 65535 bytes": bytes(cv2.imencode(".png", _rng_image((300, 400), np.uint8))[1]),
    }


@pytest.mark.parametrize("name", list(_layouts()))
@pytest.mark.parametrize("flags", [cv2.IMREAD_COLOR, cv2.IMREAD_UNCHANGED])
def test_the_stored_png_decodes_to_the_originals_pixels(name: str, flags: int) -> None:
    data = _layouts()[name]
    expected = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    assert expected is not None
    if flags == cv2.IMREAD_COLOR and "16" in name:  # OpenCV scales it to 8 bits silently
        with pytest.raises(InputError, match="a 16-bit PNG where a colour image is expected"):
            decode_image(data, flags, "f.png", LIMIT)
        flags = cv2.IMREAD_UNCHANGED
        expected = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    stored = _stream(bytes(checked_png(data, png_layout(data))))
    # a zlib header, then a stored block (BTYPE 00): the data are not deflated again
    assert stored[:2] == b"\x78\x01" and stored[2] & 0b110 == 0
    assert zlib.decompress(stored) == zlib.decompress(_stream(data))
    got = decode_image(data, flags, "f.png", LIMIT)
    assert got.dtype == expected.dtype and np.array_equal(got, expected), name


def test_the_inflated_size_is_the_headers_for_every_layout() -> None:
    for name, data in _layouts().items():
        assert len(zlib.decompress(_stream(data))) == png_layout(data).raw_size, name


def _frame() -> bytes:
    return bytes(cv2.imencode(".png", _rng_image((48, 64, 3), np.uint8))[1])


def _flip(stream: bytes, at: int) -> bytes:
    return stream[:at] + bytes([stream[at] ^ 0x5A]) + stream[at + 1 :]


@pytest.mark.parametrize(
    ("forge", "fragment"),
    [
        # the last 4 bytes of the stream are its Adler-32: libpng only warns
        (lambda s: s[:-4] + bytes(4), "damaged"),
        (lambda s: s[:-9], "cut short"),  # libpng: "Not enough image data"
        (lambda s: zlib.compress(zlib.decompress(s) + bytes(200)), "longer than its 64x48"),
        (lambda s: zlib.compress(zlib.decompress(s)[:-200]), "shorter than its 64x48"),
        (lambda s: b"\x78\x9c" + bytes(40), "damaged"),
    ],
)
def test_a_zlib_stream_forged_with_valid_crcs_is_refused(forge: object, fragment: str) -> None:
    data = _frame()
    forged = _with_stream(data, forge(_stream(data)))  # type: ignore[operator]
    png_layout(forged)  # every chunk passes its CRC
    with pytest.raises(InputError, match=f"f.png: corrupt or unsupported image: PNG image data "
                       f"are .*{fragment}"):  # fmt: skip
        decode_image(forged, cv2.IMREAD_COLOR, "f.png", LIMIT)


def test_a_changed_byte_inside_the_stream_is_refused_wherever_it_is() -> None:
    """libpng decodes some of these with a warning only ("IDAT: incorrect data check"),
    giving wrong pixels; every one is refused here."""
    data = _frame()
    stream = _stream(data)
    for at in range(2, len(stream), max(1, len(stream) // 40)):
        with pytest.raises(InputError, match="PNG image data are"):
            decode_image(_with_stream(data, _flip(stream, at)), cv2.IMREAD_COLOR, "f.png", LIMIT)


def test_bytes_after_the_zlib_stream_are_ignored_as_libpng_ignores_them() -> None:
    data = _frame()
    padded = _with_stream(data, _stream(data) + b"\x00" * 7)
    assert np.array_equal(decode_image(padded, cv2.IMREAD_COLOR, "f.png", LIMIT),
                          decode_image(data, cv2.IMREAD_COLOR, "f.png", LIMIT))  # fmt: skip


def test_a_zlib_bomb_is_refused_without_inflating_it() -> None:
    """A 64x48 header over a stream of 64 MB of zeros (64 kB compressed): inflating stops
    a byte past the 9264 the header needs."""
    stream = zlib.compress(bytes(64 << 20), 9)
    forged = _with_stream(_frame(), stream)
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match="longer than its 64x48 header needs"):
            decode_image(forged, cv2.IMREAD_COLOR, "f.png", LIMIT)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20, f"peak {peak / 2**20:.1f} MB"


@pytest.mark.parametrize(
    ("ihdr", "fragment"),
    [((8, 1), "colour type 1 at bit depth 8"), ((16, 3), "colour type 3 at bit depth 16")],
)
def test_an_invalid_header_is_refused(ihdr: tuple[int, int], fragment: str) -> None:
    data = _frame()
    body = struct.pack(">IIBBBBB", 64, 48, *ihdr, 0, 0, 0)
    forged = data[:8] + _chunk(b"IHDR", body) + data[8 + 25 :]
    with pytest.raises(InputError, match=fragment):
        decode_image(forged, cv2.IMREAD_COLOR, "f.png", LIMIT)


def test_a_png_forged_with_valid_crcs_stops_a_run_in_one_line(tmp_path: Path) -> None:
    """Before, libpng printed "libpng warning: IDAT: incorrect data check", the run went
    on with the wrong pixels and exited 0. The input is left as it was."""
    trial = cut_sample(tmp_path / "t", 6)
    name = [ln for ln in (trial / "rgb.txt").read_text().splitlines() if ln[0] != "#"][3].split()[1]
    path = trial / name
    data = path.read_bytes()
    stream = _stream(data)
    forged = _with_stream(data, stream[:-4] + struct.pack(">I", ~zlib.adler32(b"") & 0xFFFFFFFF))
    path.write_bytes(forged)
    exe = Path(sys.executable).parent / "vo-eval"
    proc = subprocess.run([str(exe), "run", str(trial), "--out", str(tmp_path / "r"),
                           "--no-figures"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("vo-eval: error: "), proc.stderr
    assert f"{name}: corrupt or unsupported image: PNG image data are damaged" in proc.stderr
    assert "libpng" not in proc.stderr
    assert not (tmp_path / "r").exists()
    assert path.read_bytes() == forged


def test_image_data_too_long_for_one_chunk_go_to_opencv_as_they_came(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import vo_eval.io.png as png_module

    data = _frame()
    monkeypatch.setattr(png_module, "_MAX_STORED", 100)
    assert bytes(checked_png(data, png_layout(data))) == data  # checked, not stored
    forged = _with_stream(data, _stream(data)[:-4] + bytes(4))
    with pytest.raises(ValueError, match="damaged"):
        checked_png(forged, png_layout(forged))


def _chunks(data: bytes) -> list[bytes]:
    """A PNG's chunks, whole (length, kind, data, CRC), after its signature."""
    out, pos = [], 8
    while pos < len(data):
        (length,) = struct.unpack_from(">I", data, pos)
        out.append(data[pos : pos + 12 + length])
        pos += 12 + length
    return out


def _raw_rows(h: int, w: int, channels: int, filters: list[int]) -> bytes:
    """``h`` rows of 8-bit pixels, each after its filter byte (``filters``, cycled)."""
    pixels = np.arange(h * w * channels, dtype=np.uint32).astype(np.uint8).reshape(h, -1)
    return b"".join(bytes([filters[k % len(filters)]]) + pixels[k].tobytes() for k in range(h))


@pytest.mark.parametrize("kind", [5, 255])
def test_a_row_with_an_undefined_filter_type_is_refused_by_row(kind: int) -> None:
    """libpng fails on a filter type above 4 after our checks passed, printing its own
    "libpng error" line: refused here first, by row, in both layouts."""
    ihdr = _chunk(b"IHDR", struct.pack(">IIBBBBB", 4, 3, 8, 2, 0, 0, 0))
    good = b"\x89PNG\r\n\x1a\n" + ihdr + _chunk(
        b"IDAT", zlib.compress(_raw_rows(3, 4, 3, [0, 1, 4]))) + _chunk(b"IEND", b"")
    assert decode_image(good, cv2.IMREAD_COLOR, "f.png", LIMIT).shape == (3, 4, 3)
    bad = _with_stream(good, zlib.compress(_raw_rows(3, 4, 3, [0, 1, kind])))
    with pytest.raises(InputError, match=rf"^f\.png: .*row 3 of 3 has filter type {kind} "):
        decode_image(bad, cv2.IMREAD_COLOR, "f.png", LIMIT)
    interlaced = _interlaced(_rng_image((11, 13), np.uint8))
    raw = bytearray(zlib.decompress(_stream(interlaced)))
    raw[-(1 + 13) * 5] = kind  # the last pass: 5 rows of 13 pixels; its first row
    with pytest.raises(InputError, match=rf"row 1 of 5 of its pass has filter type {kind} "):
        decode_image(_with_stream(interlaced, zlib.compress(bytes(raw))), cv2.IMREAD_UNCHANGED,
                     "f.png", LIMIT)  # fmt: skip


def test_chunks_out_of_the_specs_order_are_refused_before_libpng_sees_them() -> None:
    """What libpng fails on after our checks passed, each with its own stderr line: a
    second IHDR, IDAT chunks apart, a palette image without its PLTE first, a PLTE of a
    length that is no palette, an unknown critical chunk; a zlib header declaring a
    window over 32 kB (RFC 1950). A PLTE in an RGB image is a suggestion: accepted."""
    data = _frame()
    head, *rest = _chunks(data)
    idat = [c for c in rest if c[4:8] == b"IDAT"]
    iend = rest[-1]
    assert len(idat) == 1 and iend[4:8] == b"IEND"
    stream = _stream(data)
    two = _chunk(b"IDAT", stream[:100]) + _chunk(b"IDAT", stream[100:])
    sig = data[:8]
    text = _chunk(b"tEXt", b"k\x00v")
    cases = {
        "a second IHDR chunk": sig + head + head + idat[0] + iend,
        "IDAT chunks are not consecutive (a 'tEXt' chunk between)":
            sig + head + two[: 12 + 100] + text + two[12 + 100 :] + iend,
        "unknown critical chunk 'ABCD'": sig + head + _chunk(b"ABCD", b"") + idat[0] + iend,
        "a window over 32 kB": sig + head + _chunk(b"IDAT", b"\x88" + stream[1:]) + iend,
    }
    grey = _layouts()["palette"]
    p_head, *p_rest = _chunks(grey)
    plte = next(c for c in p_rest if c[4:8] == b"PLTE")
    p_idat = b"".join(c for c in p_rest if c[4:8] == b"IDAT")
    cases["palette colours has no PLTE chunk before"] = sig + p_head + p_idat + iend
    cases["palette colours has no PLTE chunk before its image data"] = (
        sig + p_head + p_idat + plte + iend)
    cases["PLTE chunk holds 4 bytes"] = sig + p_head + _chunk(b"PLTE", bytes(4)) + p_idat + iend
    for why, forged in cases.items():
        pattern = rf"^f\.png: corrupt or unsupported image: .*{re.escape(why)}"
        with pytest.raises(InputError, match=pattern):
            decode_image(forged, cv2.IMREAD_UNCHANGED, "f.png", LIMIT)
    suggested = sig + head + _chunk(b"PLTE", bytes(6)) + idat[0] + iend
    assert np.array_equal(decode_image(suggested, cv2.IMREAD_COLOR, "f.png", LIMIT),
                          decode_image(data, cv2.IMREAD_COLOR, "f.png", LIMIT))  # fmt: skip


def _with_window(stream: bytes, cinfo: int) -> bytes:
    """``stream`` with its zlib header declaring a ``2 ** (cinfo + 8)``-byte window (its
    check bits made right), its deflate data unchanged."""
    cmf, flg = (cinfo << 4) | 8, stream[1] & 0xE0
    return bytes([cmf, flg | (31 - (cmf * 256 + flg) % 31) % 31]) + stream[2:]


def test_a_stream_referring_beyond_its_declared_window_means_its_data() -> None:
    """A zlib header declaring a 256-byte window over deflate data that copy from further
    back decodes to the data the stream holds, with the largest window. libpng's verdict
    depends on how it calls zlib, a row at a time (zlib allows a reference into what the
    call itself wrote): it refuses rows that copy from the row before (OpenCV's imdecode
    gives nothing) and decodes rows that copy only within themselves; following the
    header would refuse both."""
    rng = np.random.default_rng(1)
    image = np.stack([np.resize(rng.integers(0, 255, 300, dtype=np.uint8), 640 * 3)
                      for _ in range(8)]).reshape(8, 640, 3)  # fmt: skip
    within = bytes(cv2.imencode(".png", image)[1])
    raw = b"".join(b"\x00" + row.tobytes() for row in image.reshape(8, -1))
    within = _with_stream(within, _with_window(zlib.compress(raw, 9), 0))
    theirs = cv2.imdecode(np.frombuffer(within, np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(theirs, image[:, :, ::-1])  # the rows as stored: RGB, read BGR
    assert np.array_equal(decode_image(within, cv2.IMREAD_UNCHANGED, "f.png", LIMIT), theirs)
    repeated = np.tile(_rng_image((4, 700, 3), np.uint8)[:, :, :1], (12, 1, 3))  # rows repeat
    data = bytes(cv2.imencode(".png", repeated)[1])
    far = _with_stream(data, _with_window(zlib.compress(zlib.decompress(_stream(data)), 9), 1))
    assert cv2.imdecode(np.frombuffer(far, np.uint8), cv2.IMREAD_UNCHANGED) is None
    assert np.array_equal(decode_image(far, cv2.IMREAD_UNCHANGED, "f.png", LIMIT), repeated)
    # libpng narrows the window to a small image's data: OpenCV's own PNGs of them
    windows = set()
    for shape in ((1, 1, 3), (5, 7, 3), (16, 16, 3), (30, 40), (60, 80, 3)):
        small = bytes(cv2.imencode(".png", _rng_image(shape, np.uint8))[1])
        windows.add(_stream(small)[0] >> 4)
        assert np.array_equal(decode_image(small, cv2.IMREAD_UNCHANGED, "f.png", LIMIT),
                              cv2.imdecode(np.frombuffer(small, np.uint8), cv2.IMREAD_UNCHANGED))
    assert min(windows) < 7 and 0 in windows, windows


def test_a_flood_of_empty_idat_chunks_costs_no_memory_per_chunk() -> None:
    """200 000 empty IDAT chunks between two halves of the stream (2.4 MB): the layout
    keeps 16 bytes a non-empty chunk, and the stream is joined without a slice a chunk
    (a list of them cost 33 times the file)."""
    data = _frame()
    head, *rest = _chunks(data)
    stream = _stream(data)
    flood = (_chunk(b"IDAT", stream[:50]) + _chunk(b"IDAT", b"") * 200_000
             + _chunk(b"IDAT", stream[50:]))  # fmt: skip
    forged = data[:8] + head + flood + rest[-1]
    tracemalloc.start()
    try:
        got = decode_image(forged, cv2.IMREAD_COLOR, "f.png", LIMIT)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert np.array_equal(got, decode_image(data, cv2.IMREAD_COLOR, "f.png", LIMIT))
    assert len(png_layout(forged).idat) == 4
    assert peak < 2 << 20, f"peak {peak / 2**20:.1f} MB"


_QUIET_PROBE = """
import sys, cv2, numpy as np
from vo_eval.io.images import ImageLimit, decode_image
data = open(sys.argv[1], "rb").read()
for k, flags in enumerate((cv2.IMREAD_COLOR, cv2.IMREAD_UNCHANGED)):
    np.save(f"{sys.argv[2]}{k}.npy", decode_image(data, flags, "f.png", ImageLimit(1 << 24)))
"""


@pytest.mark.parametrize(
    ("name", "chunk", "colour"),
    [
        ("a damaged iCCP profile", _chunk(b"iCCP", b"p\x00\x00" + zlib.compress(b"x" * 40)), 2),
        ("an sRGB intent of 9", _chunk(b"sRGB", b"\x09"), 2),
        ("a zTXt of damaged zlib", _chunk(b"zTXt", b"k\x00\x00" + b"\xff" * 20), 2),
        ("a tRNS of the wrong length", _chunk(b"tRNS", bytes(4)), 2),
        ("a PLTE in a grey image", _chunk(b"PLTE", bytes(6)), 0),
        ("a gAMA of 0.1 and an sBIT of 3", _chunk(b"gAMA", struct.pack(">I", 10000))
         + _chunk(b"sBIT", b"\x03\x03\x03"), 2),
    ],
)
def test_an_ancillary_chunk_libpng_would_warn_about_is_not_handed_on(
    tmp_path: Path, name: str, chunk: bytes, colour: int
) -> None:
    """The stored PNG keeps only the chunks OpenCV's decoding reads (the critical ones, a
    valid tRNS, APNG's): a malformed other one made libpng print a warning for every
    frame. Nothing is printed now, and the pixels are the ones OpenCV gives for the
    original."""
    image = _rng_image((12, 16, 3), np.uint8) if colour == 2 else _rng_image((12, 16), np.uint8)
    head, *rest = _chunks(bytes(cv2.imencode(".png", image)[1]))
    path = tmp_path / "f.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + head + chunk + b"".join(rest))
    proc = subprocess.run([sys.executable, "-c", _QUIET_PROBE, str(path), str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 0 and proc.stderr == "", (name, proc.stderr)
    data = np.frombuffer(path.read_bytes(), np.uint8)
    for k, flags in enumerate((cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION,
                               cv2.IMREAD_UNCHANGED)):  # fmt: skip
        theirs = cv2.imdecode(data, flags)
        ours = np.load(tmp_path / f"o{k}.npy")
        assert ours.shape == theirs.shape and np.array_equal(ours, theirs), name


def test_a_trns_longer_than_the_palette_is_not_handed_on(tmp_path: Path) -> None:
    """A palette image of 4 colours whose tRNS gives 10 alphas: libpng warns ("tRNS:
    invalid") and ignores it. Nothing is printed, and the pixels are OpenCV's for the
    original: no alpha channel."""
    img = Image.fromarray(_rng_image((10, 14), np.uint8) // 64).convert("P")
    img.putpalette([0, 0, 0, 80, 80, 80, 160, 160, 160, 240, 240, 240])
    buffer = io.BytesIO()
    img.save(buffer, format="PNG", optimize=False)
    head, *rest = _chunks(buffer.getvalue())
    plte = next(k for k, c in enumerate(rest) if c[4:8] == b"PLTE")
    assert struct.unpack(">I", rest[plte][:4])[0] == 12
    rest.insert(plte + 1, _chunk(b"tRNS", bytes(range(0, 250, 25))))
    path = tmp_path / "f.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + head + b"".join(rest))
    proc = subprocess.run([sys.executable, "-c", _QUIET_PROBE, str(path), str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    theirs = cv2.imdecode(np.frombuffer(path.read_bytes(), np.uint8), cv2.IMREAD_UNCHANGED)
    ours = np.load(tmp_path / "o1.npy")
    assert theirs.shape == (10, 14, 3) and np.array_equal(ours, theirs)


def test_a_trns_longer_than_the_colours_a_bit_depth_indexes_is_not_handed_on(
    tmp_path: Path,
) -> None:
    """A 1-bit palette image whose PLTE lists 4 colours and whose tRNS gives 3 alphas:
    libpng keeps the 2 colours 1 bit indexes, then warns "tRNS: invalid" and ignores the
    tRNS. Nothing is printed, and the pixels are OpenCV's for the original."""
    rows = [b"\x00" + bytes([0b10110010, 0b01000000]) for _ in range(3)]  # 10 px a row
    path = tmp_path / "f.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n"
                     + _chunk(b"IHDR", struct.pack(">IIBBBBB", 10, 3, 1, 3, 0, 0, 0))
                     + _chunk(b"PLTE", bytes(range(12))) + _chunk(b"tRNS", b"\x00\x80\xff")
                     + _chunk(b"IDAT", zlib.compress(b"".join(rows)))
                     + _chunk(b"IEND", b""))  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", _QUIET_PROBE, str(path), str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    theirs = cv2.imdecode(np.frombuffer(path.read_bytes(), np.uint8), cv2.IMREAD_UNCHANGED)
    assert theirs.shape == (3, 10, 3) and np.array_equal(np.load(tmp_path / "o1.npy"), theirs)


def test_a_valid_trns_is_handed_on_for_opencvs_alpha() -> None:
    """tRNS is the one ancillary chunk OpenCV reads: with IMREAD_UNCHANGED a palette or
    RGB image with one decodes to BGRA, as OpenCV gives it for the original."""
    palette = Image.fromarray(_rng_image((10, 14), np.uint8)).convert("P")
    palette.info["transparency"] = bytes(range(0, 256, 4))
    rgb = Image.fromarray(_rng_image((10, 14, 3), np.uint8))
    rgb.info["transparency"] = (1, 2, 3)
    for img in (palette, rgb):
        buffer = io.BytesIO()
        img.save(buffer, format="PNG", transparency=img.info["transparency"])
        data = buffer.getvalue()
        assert b"tRNS" in data
        theirs = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        ours = decode_image(data, cv2.IMREAD_UNCHANGED, "f.png", LIMIT)
        assert theirs.shape == (10, 14, 4) and np.array_equal(ours, theirs)
