"""A PNG's chunks and image data checked in full before OpenCV decodes it.

Two checks, both before libpng sees a byte:

- every chunk's CRC up to ``IEND`` (:func:`png_layout`), which refuses a file cut short
  or changed after it was written;
- the image data's zlib stream (:func:`checked_png`): inflated here, it must end, pass
  its Adler-32 checksum and hold exactly the bytes the header's size needs. A stream that
  was corrupt before its chunks' CRCs were computed (a writer's bug, or a forged file)
  passes the first check, and libpng treats a wrong checksum or extra image data as
  warnings: it prints "libpng warning: IDAT: incorrect data check" and decodes what the
  stream gives, which the VO would track as the scene.

Inflating twice would cost a frame twice the inflation. Instead, what is inflated here is
handed to OpenCV as the same PNG with its image data in stored (uncompressed) deflate
blocks: libpng copies them instead of inflating, and undoes the row filters as before,
so the pixels are the same. Of its other chunks it keeps those OpenCV's decoding reads
(:data:`_HANDED_ON`), so a malformed text or colour-profile chunk makes libpng print
nothing; and what libpng would fail on after these checks (:func:`_chunk_order`, an
undefined row filter) is refused here first, so no "libpng error" line is printed.
Inflating with ISA-L (``isal``), all that costs less than OpenCV's own decoding of the
original (``benchmarks/png_decode.py``).
"""

from __future__ import annotations

import re
import struct
from array import array
from dataclasses import dataclass
from typing import cast

import numpy as np
from isal import igzip_lib, isal_zlib

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# Channels per colour type, and the bit depths each allows (PNG spec, 11.2.2 IHDR).
_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
# Adam7's passes: (first column, first row, column step, row step).
_ADAM7 = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4),
          (1, 0, 2, 2), (0, 1, 1, 2))  # fmt: skip
# ISA-L's crc32 computes a buffer of at most this many bytes holding the GIL (as
# CPython's zlib.crc32 does): :func:`_crc32`.
_CRC_PIECE = 5 * 1024
_STORED_BLOCK = 0xFFFF  # the most bytes one stored deflate block holds
# A chunk holds at most 2^31 − 1 bytes: image data longer than this (a 16-bit RGBA image
# of over 268 Mpx, with input.max_image_pixels raised) go to OpenCV as they came, checked.
_MAX_STORED = (1 << 31) - (1 << 20)


@dataclass(frozen=True)
class PngLayout:
    """What :func:`png_layout` read of a PNG.

    Attributes:
        width, height: from ``IHDR``, pixels.
        bit_depth: bits per channel (1, 2, 4, 8 or 16).
        idat: ``start, end, start, end, ...`` of every IDAT chunk's data in the file, in
            order (empty chunks left out; 16 bytes a chunk however many there are).
        passes: ``(rows, bytes a row with its filter byte)`` of each pass that has rows
            (one, or Adam7's seven).
        kept: ``start, end, ...`` of what the stored PNG keeps of the file, in order: the
            signature and IHDR, then each chunk OpenCV's decoding reads
            (:data:`_HANDED_ON`); ``kept_before`` of those ranges come before the image
            data.
    """

    width: int
    height: int
    bit_depth: int
    passes: tuple[tuple[int, int], ...]
    idat: array[int]
    kept: array[int]
    kept_before: int

    @property
    def raw_size(self) -> int:
        """Bytes the image data inflate to (each row's filter byte included)."""
        return sum(rows * stride for rows, stride in self.passes)


def _crc32(chunk: memoryview) -> int:
    """The CRC-32 of ``chunk`` (PNG's, zlib's), by ISA-L, in pieces that keep the GIL.

    ISA-L's ``crc32``, like CPython's zlib's, lets the GIL go for a buffer over 5 kB
    (:data:`_CRC_PIECE`); coming back from each call a decode thread then waits for it
    behind the VO's thread, up to the switch interval, and a PNG's IDAT chunks are 8 kB,
    about 80 a frame. In 5 kB pieces it keeps it, and ISA-L's folding CRC is about 4 times
    faster than zlib's in such pieces (12 times on whole buffers; ``python
    benchmarks/gil_convoy.py``, "header and CRCs")."""
    crc = 0
    for start in range(0, len(chunk), _CRC_PIECE):
        crc = isal_zlib.crc32(chunk[start : start + _CRC_PIECE], crc)
    return int(crc)


def _passes(ihdr: bytes) -> tuple[tuple[int, int], ...]:
    """``(rows, bytes a row with its filter byte)`` of each pass of a PNG's image data
    that has rows, from its 13-byte ``IHDR`` data."""
    width, height, depth, colour, compression, filtering, interlace = struct.unpack(
        ">IIBBBBB", ihdr
    )
    if colour not in _CHANNELS or depth not in _DEPTHS[colour]:
        raise ValueError(f"PNG header is invalid: colour type {colour} at bit depth {depth}")
    if compression or filtering or interlace > 1:
        raise ValueError(
            f"PNG header is invalid: compression {compression}, filter {filtering}, "
            f"interlace {interlace}"
        )
    bits = _CHANNELS[colour] * depth  # per pixel
    out = []
    for x0, y0, dx, dy in _ADAM7 if interlace else ((0, 0, 1, 1),):
        cols, rows = -(-(width - x0) // dx), -(-(height - y0) // dy)
        if cols > 0 and rows > 0:  # an empty pass has no rows, not even filter bytes
            out.append((rows, 1 + (cols * bits + 7) // 8))
    return tuple(out)


# The critical chunks a decoder knows (PNG spec, 4.3); any other is an error to libpng.
_CRITICAL = ("IHDR", "PLTE", "IDAT", "IEND")
# The chunks the stored PNG hands on besides its image data: the critical ones, tRNS
# (OpenCV reads it for IMREAD_UNCHANGED's alpha) and APNG's. The others (gAMA, sRGB,
# iCCP, cHRM, sBIT, bKGD, pHYs, text, eXIf ...) leave OpenCV's pixels as they are with
# IMREAD_UNCHANGED and with IMREAD_COLOR | IMREAD_IGNORE_ORIENTATION, the two ways frames
# are read (checked on OpenCV 5.1: tests/test_png.py), and a malformed one would make
# libpng print a warning for every frame ("iCCP: known incorrect sRGB profile").
_HANDED_ON = frozenset(("PLTE", "tRNS", "acTL", "fcTL", "fdAT", "IEND"))


def _chunk_order(kind: str, length: int, ihdr: bytes, seen: set[str], last: str) -> None:
    """Refuse a chunk out of the order the PNG spec gives it (5.6), or one libpng fails
    on after our checks passed, printing its own "libpng error" line: a second IHDR,
    IDAT chunks apart, a palette after the image data or of a length that is not one,
    an unknown critical chunk. ``seen``: the kinds so far, ``last`` the one before."""
    if kind == "IHDR":
        raise ValueError("PNG has a second IHDR chunk")
    if kind == "IDAT" and "IDAT" in seen and last != "IDAT":
        raise ValueError(f"PNG's IDAT chunks are not consecutive (a {last!r} chunk between)")
    if kind == "PLTE" and ihdr[9] == 3:  # a palette image's: other images may suggest one
        if "IDAT" in seen or "PLTE" in seen:
            raise ValueError("PNG has a PLTE chunk after its image data or a second one")
        if length == 0 or length % 3 or length > 3 * 256:
            raise ValueError(f"PNG's PLTE chunk holds {length} bytes, not 1 to 256 colours")
    if kind == "IDAT" and ihdr[9] == 3 and "PLTE" not in seen:
        raise ValueError("PNG of palette colours has no PLTE chunk before its image data")
    if not ord(kind[0]) & 0x20 and kind not in _CRITICAL:  # upper case first: critical
        raise ValueError(f"PNG has an unknown critical chunk {kind!r}")


def _read_by_libpng(kind: str, length: int, ihdr: bytes, seen: set[str], colours: int) -> bool:
    """Whether libpng uses this chunk rather than warning and ignoring it: a PLTE in a
    non-palette image (a suggestion, or not allowed in grey), a tRNS out of place or of
    the wrong length for the colour type, longer than the palette's ``colours`` (those
    its bit depth indexes) in a palette image (PNG spec 11.3.2.1). Those are not handed
    on, so the pixels are the same and libpng prints nothing. ``seen``: the kinds
    before."""
    colour = ihdr[9]
    if kind == "PLTE":
        return colour == 3
    if kind == "tRNS":
        if "IDAT" in seen or "tRNS" in seen:
            return False
        if colour == 3:
            return "PLTE" in seen and 0 < length <= colours
        return {0: 2, 2: 6}.get(colour) == length
    return True


def png_layout(data: bytes) -> PngLayout:
    """The layout of a PNG, after checking every chunk's CRC up to ``IEND`` and their
    order (:func:`_chunk_order`).

    Raises:
        ValueError: a chunk cut short, failing its CRC or out of order, no ``IHDR`` first,
            an invalid header, or no image data (the message says which).
    """
    view = memoryview(data)  # slices without copies
    pos = len(PNG_SIGNATURE)
    ihdr: bytes | None = None
    idat, kept = array("q"), array("q")
    seen: set[str] = set()
    last = ""
    before = 0  # the kept ranges before the image data
    colours = 0  # the palette's
    while True:
        if pos + 8 > len(data):
            raise ValueError("PNG is cut short (no IEND chunk)")
        length, raw_kind = struct.unpack_from(">I4s", data, pos)
        kind = raw_kind.decode("latin-1")
        end = pos + 8 + length + 4
        if end > len(data):
            raise ValueError(f"PNG is cut short inside its {kind!r} chunk")
        (crc,) = struct.unpack_from(">I", data, end - 4)
        if _crc32(view[pos + 4 : end - 4]) != crc:
            raise ValueError(f"PNG {kind!r} chunk fails its CRC (damaged file)")
        if ihdr is None:
            if kind != "IHDR" or length != 13:
                raise ValueError("PNG does not start with an IHDR chunk")
            ihdr = data[pos + 8 : pos + 21]
            passes = _passes(ihdr)  # a valid header first: the order checks read it
            kept.extend((0, end))  # with the signature
        else:
            _chunk_order(kind, length, ihdr, seen, last)
        if kind == "IDAT":
            if "IDAT" not in seen:
                before = len(kept) // 2
            if length:
                idat.extend((pos + 8, pos + 8 + length))
        elif kind in _HANDED_ON and _read_by_libpng(kind, length, ihdr, seen, colours):
            kept.extend((pos, end))
            if kind == "PLTE":  # libpng keeps as many colours as the bit depth indexes
                colours = min(length // 3, 1 << ihdr[8])
        seen.add(kind)
        last = kind
        if kind == "IEND":
            break
        pos = end
    if "IDAT" not in seen:
        raise ValueError("PNG has no image data (no IDAT chunk)")
    width, height, depth = struct.unpack_from(">IIB", ihdr)
    return PngLayout(width, height, depth, passes, idat, kept, before)


def checked_png(data: bytes, layout: PngLayout) -> bytearray:
    """``data`` with its image data inflated, checked and stored (module docstring).

    Raises:
        ValueError: the zlib stream is damaged, ends early or not at all, or inflates to
            more or fewer bytes than the header's size needs (the message says which).
    """
    need = layout.raw_size
    view = memoryview(data)
    stream = _joined(view, layout.idat)  # one inflate call
    if stream and stream[0] >> 4 > 7:  # RFC 1950: CINFO above 7 is not allowed
        raise ValueError("PNG image data are damaged (zlib: a window over 32 kB declared)")
    # Given max_length, ISA-L's decompressor starts with an output buffer that size: one
    # inflate call, one release of the GIL (zlib's decompressobj, and ISA-L's, grow theirs
    # from 16 kB, about 7 calls for a 640 x 480 image, and each time a decode thread comes
    # back it waits for the GIL behind the VO's thread: benchmarks/gil_convoy.py).
    # With the largest window, whatever the header declares (CINFO): a stream that refers
    # back further than its declared window still means one thing. libpng's verdict on it
    # depends on how much room it gives zlib a call (a row: zlib allows a reference into
    # what the call itself wrote), so neither refusing it nor following the header here
    # would match libpng on every such file.
    inflater = igzip_lib.IgzipDecompressor(flag=igzip_lib.DECOMP_ZLIB)
    try:
        raw = inflater.decompress(stream, need + 1)  # no more than a byte past the need
        # the stream's Adler-32, checked by the inflater: the stored stream's too
        checksum = bytes(stream[len(stream) - len(inflater.unused_data) - 4 :][:4])
    except cast(type[Exception], igzip_lib.IsalError) as exc:  # its stubs: an instance
        why = re.sub(r"^Error -?\d+:?\s*", "", str(exc)) or type(exc).__name__
        raise ValueError(f"PNG image data are damaged (zlib: {why})") from exc
    del stream
    size = f"{layout.width}x{layout.height}"
    if len(raw) > need:
        raise ValueError(f"PNG image data are longer than its {size} header needs")
    if not inflater.eof:
        raise ValueError("PNG image data are cut short (their zlib stream does not end)")
    if len(raw) < need:
        raise ValueError(
            f"PNG image data are shorter than its {size} header needs ({len(raw)} of {need} bytes)"
        )
    # Bytes after the stream's end are ignored, as libpng ignores them (with a warning):
    # the stored stream handed to it has none.
    _check_filters(raw, layout.passes)
    if len(raw) > _MAX_STORED:
        return bytearray(data)
    return _stored_png(view, layout, raw, checksum)


def _joined(view: memoryview, ranges: array[int]) -> bytearray:
    """The bytes of ``ranges`` (``start, end, ...``), one after the other (copied piece by
    piece: no list of a slice a range, however many there are)."""
    out = bytearray(sum(ranges[1::2]) - sum(ranges[0::2]))
    pos = 0
    for k in range(0, len(ranges), 2):
        n = ranges[k + 1] - ranges[k]
        out[pos : pos + n] = view[ranges[k] : ranges[k + 1]]
        pos += n
    return out


def _check_filters(raw: bytes, passes: tuple[tuple[int, int], ...]) -> None:
    """Every row's filter type is one PNG defines (0–4; spec 9.2); libpng fails on any
    other, printing its own "libpng error" line."""
    rows = np.frombuffer(raw, np.uint8)
    start = 0
    for n, stride in passes:
        types = rows[start : start + n * stride : stride]
        if types.size and int(types.max()) > 4:
            k = int(np.argmax(types > 4))
            raise ValueError(
                f"PNG image data are damaged: row {k + 1} of {n}"
                + (" of its pass" if len(passes) > 1 else "")
                + f" has filter type {int(types[k])} (0 to 4 are defined)"
            )
        start += n * stride


def _stored_png(view: memoryview, layout: PngLayout, raw: bytes, checksum: bytes) -> bytearray:
    """The PNG of ``view``, the chunks it keeps (``layout.kept``), with one IDAT chunk
    holding ``raw`` in stored deflate blocks (RFC 1950/1951): a zlib header, blocks of at
    most 65535 bytes, raw's Adler-32 (``checksum``, as the original stream ends). Built
    holding the GIL (the chunk's CRC too, :func:`_crc32`): a decode thread that let it go
    would wait for it back behind the VO's thread each time, up to the switch interval."""
    split = 2 * layout.kept_before
    prefix, suffix = _joined(view, layout.kept[:split]), _joined(view, layout.kept[split:])
    head = len(prefix)
    blocks = max(1, -(-len(raw) // _STORED_BLOCK))
    body = 4 + 2 + 5 * blocks + len(raw) + 4  # IDAT's kind, then its data
    out = bytearray(head + 4 + body + 4 + len(suffix))
    out[:head] = prefix
    struct.pack_into(">I4s", out, head, body - 4, b"IDAT")
    pos = head + 8
    out[pos : pos + 2] = b"\x78\x01"  # deflate, 32 kB window, no dictionary
    pos += 2
    raw_view = memoryview(raw)
    for k in range(blocks):
        piece = raw_view[k * _STORED_BLOCK : (k + 1) * _STORED_BLOCK]
        struct.pack_into("<BHH", out, pos, k == blocks - 1, len(piece), len(piece) ^ 0xFFFF)
        out[pos + 5 : pos + 5 + len(piece)] = piece
        pos += 5 + len(piece)
    out[pos : pos + 4] = checksum
    pos += 4
    struct.pack_into(">I", out, pos, _crc32(memoryview(out)[head + 4 : pos]))
    out[pos + 4 :] = suffix
    return out
