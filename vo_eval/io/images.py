"""Encoded images (PNG, JPEG) → arrays, sized from their header before they are decoded.

A decoder allocates what the header claims before it reads a pixel: a 631-byte JPEG can
claim 30000 × 30000 (2.7 GB for its colour buffer). The width and height are read here
from the PNG ``IHDR`` chunk or the JPEG ``SOFn`` segment and refused above the limit
(:class:`ImageLimit`: the camera's size when the log states it, else
``input.max_image_pixels``) before OpenCV sees the data.

A PNG's chunks are also checked against their CRCs and its image data against their
zlib checksum and the header's size (``vo_eval.io.png``), and a JPEG must end with its EOI
marker: OpenCV's decoders leave libpng's and libjpeg's default message handlers in
place, which print ``libpng error: …`` or ``Corrupt JPEG data: …`` to stderr on damaged
data (from C, past Python's ``sys.stderr``, in the decode thread too), and libpng only
warns about a wrong zlib checksum, decoding the wrong pixels. A file cut short, changed
after it was written or written with corrupt image data fails these checks and is
refused with one message of ours, without calling the decoder.

A JPEG has no checksum, and libjpeg only warns about damaged scan data (bytes changed,
or a file cut and closed with an EOI again): OpenCV prints the warning and returns the
image with the rest of it grey, which the VO would track as if it were the scene. JPEGs
are therefore decoded by libjpeg-turbo through ``simplejpeg`` in strict mode, where each
such warning is an error; its pixels are libjpeg-turbo's, as OpenCV's (the same
library). One whose chroma sampling TurboJPEG's header reader cannot name (4:1:0, 3x1,
which libjpeg decodes) goes to OpenCV as before. Neither a JPEG's nor a PNG's EXIF
orientation, which OpenCV would apply, is: a camera's intrinsics hold for the pixels
as it stored them.

Both header readers are small loops over the bytes already in memory: no allocation
that depends on a field read from the file.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vo_eval.errors import InputError
from vo_eval.io.png import PNG_SIGNATURE, PngLayout, checked_png, png_layout

if TYPE_CHECKING:
    from vo_eval.config import InputConfig

_JPEG_SOI = b"\xff\xd8"
_JPEG_EOI = b"\xff\xd9"
# Start-of-frame markers (baseline, extended, progressive, lossless, arithmetic): the
# ones that carry the frame size. C4 (DHT), C8 (JPG) and CC (DAC) are not frames.
_SOF = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})
_STANDALONE = frozenset({0x01, *range(0xD0, 0xD8)})  # TEM, RST0-7: no length field


@dataclass(frozen=True)
class ImageLimit:
    """The largest image a source accepts.

    Attributes:
        max_pixels: width × height cap (``input.max_image_pixels``).
        width, height: the camera's image size when the log states it (CameraInfo);
            0 when unknown. An image wider or taller than that is refused.
        damaged_jpeg: a JPEG libjpeg decodes only with a warning is used as decoded
            (``input.accept_damaged_jpeg``), not refused.
    """

    max_pixels: int
    width: int = 0
    height: int = 0
    damaged_jpeg: bool = False  # input.accept_damaged_jpeg: decode as libjpeg can

    @classmethod
    def of(cls, cfg: InputConfig, width: int = 0, height: int = 0) -> ImageLimit:
        """The limit ``[input]`` sets, for a camera of ``width`` × ``height`` (0: unknown)."""
        return cls(cfg.max_image_pixels, max(width, 0), max(height, 0), cfg.accept_damaged_jpeg)

    def problem(self, width: int, height: int) -> str:
        """Why a ``width`` × ``height`` image is refused ("" when it is not)."""
        if width <= 0 or height <= 0:
            return "empty"
        if self.width and self.height and (width > self.width or height > self.height):
            return f"too large for the camera's {self.width}x{self.height}"
        if width * height > self.max_pixels:
            return f"too large (more than input.max_image_pixels = {self.max_pixels} pixels)"
        return ""


def _jpeg_size(data: bytes) -> tuple[int, int]:
    """Width and height from a JPEG's first SOFn segment (:func:`_jpeg_frame`)."""
    width, height, _ = _jpeg_frame(data)
    return width, height


def _jpeg_frame(data: bytes) -> tuple[int, int, int]:
    """Width, height and number of components from a JPEG's first SOFn segment; the data
    must end with EOI (what follows it, zero or 0xFF padding as some cameras write, is
    ignored as decoders ignore it)."""
    if not data.rstrip(b"\x00\xff").endswith(_JPEG_EOI):
        raise ValueError("JPEG is cut short (no end-of-image marker)")
    pos = len(_JPEG_SOI)
    while pos + 4 <= len(data):
        if data[pos] != 0xFF:
            raise ValueError(f"JPEG has no marker at byte {pos}")
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in _STANDALONE:
            pos += 2
            continue
        (length,) = struct.unpack_from(">H", data, pos + 2)
        if length < 2:
            raise ValueError(f"JPEG segment at byte {pos} has length {length}")
        if marker in _SOF:
            if pos + 10 > len(data):
                break
            height, width, components = struct.unpack_from(">HHB", data, pos + 5)
            return width, height, components
        if marker in (0xDA, 0xD9):  # start of scan or end of image before any frame
            raise ValueError("JPEG has no frame header before its data")
        pos += 2 + length
    raise ValueError("JPEG is cut short before its frame header")


def image_size(data: bytes) -> tuple[str, int, int]:
    """``(format, width, height)`` of PNG or JPEG data, from its header.

    Raises:
        ValueError: another format, or a damaged or cut header (the message says which).
    """
    fmt, width, height, _ = _header(data)
    return fmt, width, height


def _header(data: bytes) -> tuple[str, int, int, PngLayout | None]:
    """:func:`image_size`, with a PNG's layout (None for a JPEG)."""
    if data.startswith(PNG_SIGNATURE):
        layout = png_layout(data)
        return ("PNG", layout.width, layout.height, layout)
    if data.startswith(_JPEG_SOI):
        return ("JPEG", *_jpeg_size(data), None)
    raise ValueError(f"not a PNG or JPEG image (starts with {data[:8]!r})")


def decode_image(data: bytes, flags: int, where: str, limit: ImageLimit) -> NDArray[Any]:
    """Decode PNG ``data`` with OpenCV, JPEG with libjpeg-turbo in strict mode, after
    checking its header (module docstring).

    Args:
        flags: ``cv2.IMREAD_COLOR`` (→ (H, W, 3) BGR) or ``cv2.IMREAD_UNCHANGED``.
        where: the file or topic, for messages.

    Raises:
        InputError: not PNG/JPEG, damaged, larger than ``limit``, or undecodable.
    """
    if not data:
        raise InputError(f"{where}: empty image data")
    try:
        fmt, width, height, layout = _header(data)
    except ValueError as exc:
        raise InputError(f"{where}: corrupt or unsupported image: {exc}") from exc
    why = limit.problem(width, height)
    if why:
        raise InputError(
            f"{where}: {fmt} header claims a {width}x{height} image: {why}; refused before decoding"
        )
    if layout is None:
        return _decode_jpeg(data, flags, where, strict=not limit.damaged_jpeg)
    return _decode_png(data, layout, flags, where)


def _decode_png(data: bytes, layout: PngLayout, flags: int, where: str) -> NDArray[Any]:
    """A PNG decoded by OpenCV once its image data passed their zlib check
    (``vo_eval.io.png``). A 16-bit one is refused as colour: OpenCV would scale it to
    8 bits without a word, and it is a depth image listed as colour far more often than
    a colour camera's."""
    import cv2

    if flags == cv2.IMREAD_COLOR and layout.bit_depth == 16:
        raise InputError(
            f"{where}: a 16-bit PNG where a colour image is expected (8-bit PNG or JPEG): "
            "a depth image listed as colour?"
        )
    try:
        stored = checked_png(data, layout)
    except ValueError as exc:
        raise InputError(f"{where}: corrupt or unsupported image: {exc}") from exc
    return _decode_with_opencv(stored, flags, where, "PNG", len(data))


def _decode_with_opencv(
    data: bytes | bytearray, flags: int, where: str, fmt: str, size: int | None = None
) -> NDArray[Any]:
    """``data`` decoded by OpenCV; ``size``: the file's bytes (by default ``data``'s), for
    the message (``data`` may be the PNG rebuilt with its data stored)."""
    import cv2  # here, not at the top: reading a log's index decodes nothing

    if flags == cv2.IMREAD_COLOR:  # the pixels as stored, as a JPEG's (module docstring)
        flags |= cv2.IMREAD_IGNORE_ORIENTATION
    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    except cv2.error as exc:
        raise InputError(
            f"{where}: corrupt or unsupported image: {' '.join(str(exc).split())}"
        ) from exc
    if img is None:
        raise InputError(
            f"{where}: corrupt or unsupported image ({fmt}, "
            f"{len(data) if size is None else size} bytes)"
        )
    return np.asarray(img)


# simplejpeg reads a JPEG's header through TurboJPEG's API, which knows the usual chroma
# samplings only (4:4:4, 4:2:2, 4:2:0, 4:4:0, 4:1:1, 4:4:1, grey): it refuses 4:1:0 or
# 3x1, which libjpeg itself decodes, with this message (and a damaged table with it).
_UNKNOWN_SAMPLING = "Could not determine subsampling"


def _decode_jpeg(data: bytes, flags: int, where: str, strict: bool) -> NDArray[Any]:
    """A JPEG decoded (``strict``: libjpeg's warnings are errors; module docstring):
    (H, W, 3) BGR, or with ``cv2.IMREAD_UNCHANGED`` a greyscale JPEG as (H, W), as OpenCV
    gives them. One TurboJPEG cannot read the header of, or (not ``strict``) cannot
    decode, goes to OpenCV, which decodes what libjpeg can."""
    import cv2
    import simplejpeg

    grey = flags != cv2.IMREAD_COLOR and _jpeg_frame(data)[2] == 1
    try:
        img = simplejpeg.decode_jpeg(data, "GRAY" if grey else "BGR", strict=strict)
    except (ValueError, KeyError) as exc:  # KeyError: a sampling simplejpeg has no name for
        if not strict or _UNKNOWN_SAMPLING in str(exc):
            return _decode_with_opencv(data, flags, where, "JPEG")
        hint = ""
        if _decodes_leniently(data):
            hint = " (input.accept_damaged_jpeg = true uses it as decoded)"
        raise InputError(f"{where}: corrupt or unsupported image: JPEG: {exc}{hint}") from exc
    return np.asarray(img[:, :, 0] if grey else img)


def _decodes_leniently(data: bytes) -> bool:
    """Whether libjpeg decodes ``data`` when its warnings are not errors."""
    import simplejpeg

    try:
        simplejpeg.decode_jpeg(data, "BGR", strict=False)
    except (ValueError, KeyError):
        return False
    return True


__all__ = ["PNG_SIGNATURE", "ImageLimit", "decode_image", "image_size"]
