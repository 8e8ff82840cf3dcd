"""TUM RGB-D folders: ``rgb.txt``, ``depth.txt``, ``groundtruth.txt`` (+ optional
``odometry.txt``, ``accelerometer.txt``), and TUM-format trajectory files.

Layout (Sturm et al. 2012): colour PNGs, 16-bit depth PNGs with ``value / 5000`` m
(configurable: ``camera.depth_scale``), lists of ``timestamp path``, trajectories of
``timestamp tx ty tz qx qy qz qw``. Lines starting with ``#`` are comments.
"""

from __future__ import annotations

import functools
import io
import itertools
import math
import os
import re
from array import array
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType

import numpy as np
from numpy.typing import NDArray

from vo_eval.config import CameraConfig, Config
from vo_eval.errors import InputError, ReportError
from vo_eval.frames import FrameLoader, RGBDFrame, load_each
from vo_eval.io.files import atomic_file
from vo_eval.io.images import ImageLimit, decode_image
from vo_eval.paths import file_problem, open_input, parse_float, present
from vo_eval.trajectory import Trajectory3D

_STAMP = re.compile(r"^[+]?(\d+)(?:\.(\d*))?$")
_MAX_STAMP_NS = 2**63 - 1
_MAX_STAMP_DIGITS = 11  # whole seconds below 2^63 ns (year 2262) have at most 10 digits


def parse_stamp_ns(text: str, where: str) -> int:
    """Exact int ns from a decimal seconds string such as ``1305031102.175304``."""
    m = _STAMP.match(text)
    if m is None:
        raise InputError(f"{where}: bad timestamp {text!r}")
    whole = m.group(1).lstrip("0") or "0"
    if len(whole) > _MAX_STAMP_DIGITS:  # before int(): no 5000-digit ints
        raise InputError(f"{where}: timestamp {text[:40]!r}... is out of range (int64 ns)")
    frac = (m.group(2) or "")[:9].ljust(9, "0")
    stamp_ns = int(whole) * 1_000_000_000 + int(frac)
    if stamp_ns > _MAX_STAMP_NS:
        raise InputError(f"{where}: timestamp {text!r} is out of range (int64 ns)")
    return stamp_ns


def format_stamp(stamp_ns: int) -> str:
    """Seconds with 6 decimals (µs), as TUM writes them (rounded to the nearest µs)."""
    us = (int(stamp_ns) + 500) // 1000
    return f"{us // 1_000_000}.{us % 1_000_000:06d}"


# TUM's lists separate their fields by spaces (or tabs): str.split() would also split at
# Unicode spaces (a no-break space, U+2009 ...), which an image's name may hold.
_ASCII_SPACE = " \t\r\n\f\v"
_FIELD = re.compile(f"[^{_ASCII_SPACE}]+")


def _data_lines(path: Path) -> Iterator[tuple[int, list[str]]]:
    try:
        with open_input(path, "r", encoding="utf-8-sig") as fh:  # a BOM is no data
            for lineno, line in enumerate(fh, start=1):
                text = line.strip(_ASCII_SPACE)
                if text and not text.startswith("#"):
                    yield lineno, _FIELD.findall(text)
    except FileNotFoundError as exc:
        raise InputError(f"{path}: file not found") from exc
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file") from exc
    except OSError as exc:
        raise InputError(f"{path}: cannot be read: {exc.strerror}") from exc


def read_image_list(
    path: Path, allow_outside: bool = False
) -> tuple[NDArray[np.int64], list[str]]:
    """Read ``rgb.txt`` / ``depth.txt``: stamps (ns) and relative paths, sorted by time.

    Args:
        allow_outside: accept entries that are absolute or climb out of the list's folder
            with ``..`` (``input.allow_paths_outside``); a symbolic link inside the
            folder is always followed (datasets are often linked from elsewhere).
    """
    stamps = array("q")  # compact: no Python int kept per line
    files: list[str] = []
    first_line: dict[str, int] = {}  # each image once: two frames of one image are no motion
    for lineno, parts in _data_lines(path):
        if len(parts) < 2:
            raise InputError(f"{path}:{lineno}: expected 'timestamp path', got {' '.join(parts)!r}")
        stamps.append(parse_stamp_ns(parts[0], f"{path}:{lineno}"))
        rel = parts[1]
        if not allow_outside and (
            os.path.isabs(rel) or os.path.normpath(rel).split(os.sep)[0] == os.pardir
        ):
            raise InputError(
                f"{path}:{lineno}: image path {rel!r} is outside the dataset folder "
                "(set input.allow_paths_outside = true to read it)"
            )
        seen = first_line.setdefault(os.path.normpath(rel), lineno)
        if seen != lineno:
            raise InputError(f"{path}:{lineno}: image {rel!r} is listed twice (also line {seen})")
        files.append(rel)
    del first_line
    if not stamps:
        raise InputError(f"{path}: no entries")
    arr = np.frombuffer(stamps, dtype=np.int64)
    order = np.argsort(arr, kind="stable")
    if np.any(np.diff(arr[order]) == 0):
        i = int(np.argmax(np.diff(arr[order]) == 0))
        raise InputError(f"{path}: duplicate timestamp {files[order[i]]!r}")
    if np.all(order[1:] > order[:-1]):  # already in time order, as TUM writes them
        return arr.copy(), files
    return arr[order], [files[i] for i in order.tolist()]


def read_tum_trajectory(path: Path) -> Trajectory3D:
    """Read a TUM trajectory (``t tx ty tz qx qy qz qw``); quaternions are renormalised
    (TUM rounds them to 4 decimals) after checking they are close to unit length."""
    stamps = array("q")  # compact per-line storage: memory ~ 72 B a pose
    values = array("d")
    for lineno, parts in _data_lines(path):
        where = f"{path}:{lineno}"
        if len(parts) != 8:
            raise InputError(
                f"{where}: expected 8 values 't tx ty tz qx qy qz qw', got {len(parts)}"
            )
        stamps.append(parse_stamp_ns(parts[0], where))
        try:
            pose = [parse_float(v) for v in parts[1:]]
        except ValueError as exc:
            raise InputError(f"{where}: non-numeric pose value in {' '.join(parts)!r}") from exc
        if not all(map(math.isfinite, pose)):
            raise InputError(f"{where}: non-finite pose value in {' '.join(parts)!r}")
        norm = math.hypot(*pose[3:])
        if abs(norm - 1.0) > 1e-2:
            raise InputError(f"{where}: quaternion norm {norm:.4g} is not 1")
        values.extend(pose)
    if not stamps:
        raise InputError(f"{path}: no poses")
    data = np.frombuffer(values, dtype=np.float64).reshape(-1, 7)
    quat = data[:, 3:] / np.linalg.norm(data[:, 3:], axis=1, keepdims=True)
    return Trajectory3D(
        stamp_ns=np.frombuffer(stamps, dtype=np.int64).copy(),
        position_m=data[:, :3].copy(),
        quat_xyzw=quat,
        source=str(path),
    )


def write_tum_trajectory(
    path: Path,
    stamp_ns: NDArray[np.int64],
    position_m: NDArray[np.float64],
    quat_xyzw: NDArray[np.float64],
    header: str = "",
) -> None:
    """Write a TUM trajectory file (stamps in µs precision, values with 9 decimals),
    atomically (:func:`vo_eval.io.files.atomic_file`).

    Raises:
        ReportError: the file cannot be written (e.g. the disk is full).
    """
    with atomic_file(path, error=ReportError) as raw:
        fh = io.TextIOWrapper(raw, encoding="utf-8", newline="")
        for line in header.splitlines() if header else []:
            fh.write(f"# {line}\n")  # line by line: no copy of the whole file
        fh.write("# timestamp tx ty tz qx qy qz qw\n")
        for t, p, q in zip(stamp_ns, position_m, quat_xyzw, strict=True):
            vals = " ".join(f"{v:.9f}" for v in (*p.tolist(), *q.tolist()))
            fh.write(f"{format_stamp(int(t))} {vals}\n")
        fh.flush()
        fh.detach()


def associate(
    rgb_ns: NDArray[np.int64], depth_ns: NDArray[np.int64], max_dt_ns: int
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pair each colour stamp with the nearest depth stamp within ``max_dt_ns``.

    One-to-one, greedy by ascending |Δt| like TUM's ``associate.py``.

    Returns:
        Index arrays into ``rgb_ns`` and ``depth_ns``, in colour time order.
    """
    right = np.clip(np.searchsorted(depth_ns, rgb_ns), 0, len(depth_ns) - 1)
    left = np.clip(right - 1, 0, len(depth_ns) - 1)
    cand = np.stack([left, right], axis=1)
    dt = np.abs(depth_ns[cand] - rgb_ns[:, None])
    ri = np.repeat(np.arange(len(rgb_ns)), 2)
    di = cand.reshape(-1)
    d = dt.reshape(-1)
    order = np.lexsort((di, ri, d))
    used_d = np.zeros(len(depth_ns), dtype=bool)
    partner = np.full(len(rgb_ns), -1, dtype=np.intp)  # the depth index of each colour frame
    for k in order.tolist():  # ≤ 2 candidates per colour frame
        if d[k] > max_dt_ns:
            break
        r, q = int(ri[k]), int(di[k])
        if partner[r] < 0 and not used_d[q]:
            used_d[q] = True
            partner[r] = q
    (paired,) = np.nonzero(partner >= 0)
    return paired.astype(np.intp), partner[paired]


def read_accelerometer(path: Path) -> NDArray[np.float64]:
    """``accelerometer.txt`` as an (n, 4) array ``t_s, ax, ay, az`` (m/s²)."""
    cells = [parts[:4] for _, parts in _data_lines(path)]
    # numpy reads a number as float() does; what parse_float refuses has a "_" or a
    # character beyond ASCII, looked for in one pass. Anything else wrong (a short row,
    # a word, inf or nan) is found again line by line below, for its message.
    text = " ".join(itertools.chain.from_iterable(cells))
    if cells and text.isascii() and "_" not in text:
        try:
            values = np.array(cells, dtype=np.float64)
        except ValueError:
            values = np.empty((0, 0))
        if values.shape == (len(cells), 4) and np.all(np.isfinite(values)):
            return values
    return _read_accelerometer_lines(path)


def _read_accelerometer_lines(path: Path) -> NDArray[np.float64]:
    rows = []
    for lineno, parts in _data_lines(path):
        try:
            vals = [parse_float(v) for v in parts[:4]]
        except ValueError as exc:
            raise InputError(f"{path}:{lineno}: non-numeric accelerometer value") from exc
        if len(vals) != 4 or not all(np.isfinite(vals)):
            raise InputError(f"{path}:{lineno}: expected 't ax ay az'")
        rows.append(vals)
    if not rows:
        raise InputError(f"{path}: no samples")
    return np.asarray(rows, dtype=np.float64)


def read_depth_png(path: Path, scale: float, limit: ImageLimit) -> NDArray[np.float32]:
    """A 16-bit depth PNG as metres (0 = no reading)."""
    import cv2  # here, not at the top: `vo-eval inspect` decodes no image

    raw = read_image(path, cv2.IMREAD_UNCHANGED, limit)
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise InputError(
            f"{path}: depth image must be 16-bit single-channel, got {raw.dtype} "
            f"with shape {raw.shape}"
        )
    # One pass (uint16 → float32, divided in float32): the same values as converting first.
    metres: NDArray[np.float32] = np.divide(raw, np.float32(scale), dtype=np.float32)
    return metres


def read_image(path: Path, flags: int, limit: ImageLimit) -> NDArray[np.generic]:
    """An image file, sized from its header before it is decoded (:mod:`vo_eval.io.images`)."""
    why = file_problem(path)
    if why:
        raise InputError(f"{path}: image file {'not found' if why == 'missing' else why}")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read image: {exc.strerror}") from exc
    return decode_image(data, flags, str(path), limit)


def _load_frame(
    stamp_ns: int, rgb_path: Path, depth_path: Path, scale: float, limit: ImageLimit
) -> RGBDFrame:
    """One TUM frame: its colour and depth PNG read, checked and decoded."""
    import cv2  # here, not at the top: `vo-eval inspect` decodes no image

    bgr = read_image(rgb_path, cv2.IMREAD_COLOR, limit)
    depth = read_depth_png(depth_path, scale, limit)
    if depth.shape != bgr.shape[:2]:
        raise InputError(
            f"{depth_path}: depth size {depth.shape[::-1]} differs from colour "
            f"size {bgr.shape[1::-1]} of {rgb_path.name}"
        )
    return RGBDFrame(
        stamp_ns=stamp_ns, bgr=bgr.astype(np.uint8, copy=False), depth_m=depth,
        source=str(rgb_path),
    )


def is_tum_folder(path: Path) -> bool:
    """A folder with an ``rgb.txt``."""
    return path.is_dir() and present(path / "rgb.txt")


class NameList:
    """Many short strings in one: the names joined, and where each ends. A name costs its
    characters and 8 bytes, not a ~60-byte Python string object (a 20k-frame trial's two
    image lists: 1 MB instead of 3 MB)."""

    def __init__(self, names: Sequence[str]) -> None:
        self._text = "".join(names)
        self._ends = np.cumsum([len(n) for n in names], dtype=np.int64)

    def __len__(self) -> int:
        return int(self._ends.shape[0])

    def __iter__(self) -> Iterator[str]:
        start = 0
        for end in self._ends.tolist():
            yield self._text[start:end]
            start = end


class TumSource:
    """A TUM RGB-D folder as a frame source. Validates the lists in ``open()``."""

    def __init__(self, path: Path, cfg: Config) -> None:
        self.path = Path(path)
        self.cfg = cfg
        self.notes: list[str] = []
        self.truncation = ""  # a folder is never cut short
        # Relative names as listed, packed (a Path per frame costs ~5x a plain string).
        self._rgb = NameList([])
        self._depth = NameList([])
        self._stamps = np.zeros(0, dtype=np.int64)

    def __enter__(self) -> TumSource:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        return None

    def open(self) -> None:
        """Read and check both image lists and the existence of every listed image."""
        if not self.path.is_dir():
            raise InputError(f"{self.path}: not a folder")
        outside = self.cfg.input.allow_paths_outside
        rgb_ns, rgb_files = read_image_list(self.path / "rgb.txt", outside)
        depth_ns, depth_files = read_image_list(self.path / "depth.txt", outside)
        max_dt_ns = round(self.cfg.association.max_dt_s * 1e9)
        ri, di = associate(rgb_ns, depth_ns, max_dt_ns)
        if len(ri) == 0:
            raise InputError(
                f"{self.path}: no colour frame has a depth frame within "
                f"{self.cfg.association.max_dt_s} s (association.max_dt_s)"
            )
        self._stamps = rgb_ns[ri]
        self._rgb = NameList([rgb_files[i] for i in ri.tolist()])
        self._depth = NameList([depth_files[i] for i in di.tolist()])
        del rgb_files, depth_files
        for listed, name in ((self._rgb, "rgb.txt"), (self._depth, "depth.txt")):
            for rel in listed:
                why = file_problem(self.path / rel)
                if why:
                    raise InputError(
                        f"{self.path / name}: listed image {str(self.path / rel)!r} "
                        + ("is missing" if why == "missing" else why)
                    )

    def __len__(self) -> int:
        return len(self._rgb)

    @property
    def stamps_ns(self) -> NDArray[np.int64]:
        """(n,) colour stamps of the associated frames, ns."""
        return self._stamps

    def frames(self) -> Iterator[RGBDFrame]:
        """Decode the associated frames one at a time, in time order."""
        return load_each(self.frame_loaders())

    def frame_loaders(self) -> Iterator[FrameLoader]:
        """One loader per associated frame, in time order; each reads and decodes its
        colour and depth PNG (:class:`~vo_eval.frames.FrameSource`)."""
        scale = self.cfg.camera.depth_scale
        limit = ImageLimit.of(self.cfg.input)
        for stamp, rgb_rel, depth_rel in zip(
            self._stamps.tolist(), self._rgb, self._depth, strict=True
        ):
            yield functools.partial(
                _load_frame, int(stamp), self.path / rgb_rel, self.path / depth_rel, scale, limit
            )

    def ground_truth(self) -> Trajectory3D | None:
        """``groundtruth.txt`` if present (an empty or malformed one is an error)."""
        path = self.path / "groundtruth.txt"
        return read_tum_trajectory(path) if present(path) else None

    def odometry(self) -> Trajectory3D | None:
        """``odometry.txt`` (wheel odometry, TUM format) if present."""
        path = self.path / "odometry.txt"
        return read_tum_trajectory(path) if present(path) else None

    def accelerometer(self) -> NDArray[np.float64] | None:
        """``accelerometer.txt`` as (n, 4) ``t_s, fx, fy, fz``: the specific force (points
        up at rest, m/s²) in the colour camera's optical frame, or None.

        The Kinect's accelerometer axes map to the optical frame as (−ax, −ay, az): with
        that map the force, rotated by TUM's ground truth, is constant in the world.
        """
        path = self.path / "accelerometer.txt"
        if not present(path):
            return None
        acc = read_accelerometer(path)
        mapped: NDArray[np.float64] = acc * np.array([1.0, -1.0, -1.0, 1.0])
        return mapped

    def camera(self) -> CameraConfig | None:
        """TUM folders carry no calibration: the config states it."""
        return None
