"""Hostile TUM folders: every failure of the reader is a VoEvalError, quickly.

Hypothesis writes list files, trajectories and damaged PNGs; the reader must either
read them or raise :class:`VoEvalError` (no other exception, no hang, no huge
allocation for an image header that claims huge dimensions).
"""

from __future__ import annotations

import contextlib
import signal
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vo_eval.config import Config
from vo_eval.errors import VoEvalError
from vo_eval.io.tum import TumSource, read_tum_trajectory

FUZZ = settings(
    max_examples=150, deadline=None, derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
H, W = 6, 8


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Fail instead of hanging (SIGALRM; the tests run in the main thread)."""

    def fire(signum: int, frame: object) -> None:
        raise TimeoutError(f"took longer than {seconds} s")

    previous = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _png(arr: np.ndarray) -> bytes:
    return bytes(cv2.imencode(".png", arr)[1].tobytes())


RNG = np.random.default_rng(7)
COLOUR_PNG = _png(RNG.integers(0, 256, (H, W, 3), dtype=np.uint8))
DEPTH_PNG = _png(RNG.integers(0, 20000, (H, W)).astype(np.uint16))


def _with_ihdr(png: bytes, width: int, height: int) -> bytes:
    """``png`` with its IHDR chunk claiming ``width × height`` (and a valid CRC)."""
    ihdr = bytearray(png[8:33])
    ihdr[8:16] = struct.pack(">II", width, height)
    ihdr[21:25] = struct.pack(">I", zlib.crc32(bytes(ihdr[4:21])))
    return png[:8] + bytes(ihdr) + png[33:]


def read_everything(folder: Path) -> None:
    """What ``run`` asks of a source, bounded in time."""
    with time_limit(10), TumSource(folder, Config()) as src:
        for _ in src.frames():
            pass
        src.ground_truth()
        src.odometry()
        src.accelerometer()


def _write_trial(folder: Path, rgb: str, depth: str, gt: str | bytes) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "rgb.txt").write_text(rgb)
    (folder / "depth.txt").write_text(depth)
    if isinstance(gt, bytes):
        (folder / "groundtruth.txt").write_bytes(gt)
    else:
        (folder / "groundtruth.txt").write_text(gt)
    (folder / "c.png").write_bytes(COLOUR_PNG)
    (folder / "d.png").write_bytes(DEPTH_PNG)


stamps = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.decimals(allow_nan=True, allow_infinity=True).map(str),
    st.sampled_from(["1305031102.175304", "0", "-1.5", "+3.", "1e9", "0x10", "١٢٣", "", "."]),
    st.text(max_size=8),
)
paths = st.sampled_from(["c.png", "d.png", "missing.png", "../c.png", "/etc/passwd", ".", "",
                         "c.png d.png", "\x00", "depth.txt"])
values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["0", "1", "-0", "nan", "inf", "1e400", "x", ""]),
)


@st.composite
def list_file(draw: st.DrawFn) -> str:
    lines = draw(st.lists(st.tuples(stamps, paths), max_size=6))
    junk = draw(st.sampled_from(["", "# comment\n", "\n\n", "1 2 3 4\n", "\t\x0c\n"]))
    return junk + "".join(f"{s} {p}\n" for s, p in lines)


@st.composite
def trajectory_file(draw: st.DrawFn) -> str:
    rows = draw(st.lists(st.tuples(stamps, st.lists(values, min_size=0, max_size=9)), max_size=6))
    return "".join(f"{s} {' '.join(v)}\n" for s, v in rows)


@FUZZ
@given(rgb=list_file(), depth=list_file(), gt=trajectory_file())
def test_list_and_trajectory_files(tmp_path: Path, rgb: str, depth: str, gt: str) -> None:
    folder = tmp_path / "t"
    _write_trial(folder, rgb, depth, gt)
    with contextlib.suppress(VoEvalError):
        read_everything(folder)


@FUZZ
@given(data=st.binary(max_size=200))
def test_binary_garbage_as_a_trajectory(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "groundtruth.txt"
    path.write_bytes(data)
    with contextlib.suppress(VoEvalError):
        read_tum_trajectory(path)


@st.composite
def damaged(draw: st.DrawFn, png: bytes) -> bytes:
    data = bytearray(png)
    kind = draw(st.sampled_from(["truncate", "flip", "insert", "dims"]))
    if kind == "truncate":
        return bytes(data[: draw(st.integers(0, len(data) - 1))])
    if kind == "flip":
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= draw(st.integers(1, 255))
        return bytes(data)
    if kind == "insert":
        i = draw(st.integers(0, len(data)))
        return bytes(data[:i]) + draw(st.binary(min_size=1, max_size=16)) + bytes(data[i:])
    big = st.integers(0, 2**31 - 1) | st.sampled_from([0, 1, 16385, 100_000, 2**31 - 1])
    return _with_ihdr(png, draw(big), draw(big))


@FUZZ
@given(colour=damaged(COLOUR_PNG), depth=damaged(DEPTH_PNG))
def test_damaged_images(tmp_path: Path, colour: bytes, depth: bytes) -> None:
    folder = tmp_path / "t"
    _write_trial(folder, "1.0 c.png\n2.0 c.png\n", "1.0 d.png\n2.0 d.png\n", "")
    (folder / "groundtruth.txt").unlink()
    (folder / "c.png").write_bytes(colour)
    (folder / "d.png").write_bytes(depth)
    with contextlib.suppress(VoEvalError):
        read_everything(folder)


@pytest.mark.parametrize(("width", "height"), [(60000, 60000), (30000, 30000), (16384, 16384)])
def test_huge_dimensions_are_refused_before_decoding(
    tmp_path: Path, width: int, height: int
) -> None:
    folder = tmp_path / "t"
    _write_trial(folder, "1.0 c.png\n", "1.0 d.png\n", "")
    (folder / "c.png").write_bytes(_with_ihdr(COLOUR_PNG, width, height))
    with pytest.raises(VoEvalError, match="too large"):
        read_everything(folder)


@pytest.mark.parametrize(
    ("gt", "fragment"),
    [
        ("2.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", "not strictly increasing"),
        ("1.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", "not strictly increasing"),
        ("-1.0 0 0 0 0 0 0 1\n", "bad timestamp"),
        ("nan 0 0 0 0 0 0 1\n", "bad timestamp"),
        ("1.0 nan 0 0 0 0 0 1\n", "non-finite"),
        ("1.0 inf 0 0 0 0 0 1\n", "non-finite"),
        ("1.0 1e400 0 0 0 0 0 1\n", "non-finite"),
        ("99999999999999999999 0 0 0 0 0 0 1\n", "timestamp"),
        ("1.0 0 0 0 0 0 0 0\n", "quaternion norm"),
    ],
)
def test_bad_trajectories_name_the_problem(tmp_path: Path, gt: str, fragment: str) -> None:
    path = tmp_path / "groundtruth.txt"
    path.write_text(gt)
    with pytest.raises(VoEvalError, match=fragment):
        read_tum_trajectory(path)
