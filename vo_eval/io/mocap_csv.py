"""Motion-capture exports in CSV → :class:`Trajectory3D`.

Two layouts:

- generic: one header row naming the columns, then one pose per row. The default
  names are ``time, x, y, z, qx, qy, qz, qw``; ``column_map`` maps those names to the
  file's own (``{"time": "t_s", "qw": "w"}``).
- OptiTrack Motive export (format 1.2x): a metadata row (``Format Version, …,
  Rotation Type, Quaternion, …, Length Units, Meters, …``), then rows ``Type``,
  ``Name``, ``ID``, the ``Rotation``/``Position`` row and the ``Frame, Time (Seconds),
  X, Y, Z, W, …`` row, then one frame per row. Empty cells mean the body was not
  tracked in that frame; such frames are skipped.

Stamps are ``time × unit + time_offset_ns`` in int ns; Motive times are seconds since
the start of the take, so a camera-clock offset is usually needed.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from vo_eval.errors import InputError
from vo_eval.paths import open_input, parse_float
from vo_eval.trajectory import Trajectory3D

FIELDS = ("time", "x", "y", "z", "qx", "qy", "qz", "qw")
TIME_UNITS_NS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
LENGTH_UNITS_M = {"m": 1.0, "meters": 1.0, "cm": 0.01, "centimeters": 0.01,
                  "mm": 0.001, "millimeters": 0.001}  # fmt: skip
_NUMBER = re.compile(r"^([+-]?)(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?$")
_INT64 = 2**63
_MAX_TIME_DIGITS = 40  # digits and exponent beyond these cannot give an int64 ns stamp


def _time_ns(text: str, unit_ns: int, where: str) -> int:
    """Exact int ns from a decimal string (no float rounding of epoch seconds).

    Raises:
        InputError: not a number, or outside int64 ns (``1e30``, ``-1e99999999``): refused
            from the digits and exponent, before any power of ten that large is computed.
    """
    m = _NUMBER.match(text.strip())
    if m is None or not (m.group(2) or m.group(3)):
        raise InputError(f"{where}: bad time {text[:40]!r}")
    sign, whole, frac, exp_text = m.group(1), m.group(2) or "0", m.group(3) or "", m.group(4)
    out_of_range = InputError(f"{where}: time {text[:40]!r} is out of range (int64 ns)")
    if len(exp_text or "") > 4 or len(whole.lstrip("0")) + len(frac) > _MAX_TIME_DIGITS:
        raise out_of_range
    exp = int(exp_text or 0)
    if not -_MAX_TIME_DIGITS <= exp <= _MAX_TIME_DIGITS:
        raise out_of_range
    digits = int(whole + frac) * unit_ns
    scale = len(frac) - exp  # value = digits / 10**scale
    value: int = digits // 10**scale if scale >= 0 else digits * 10 ** (-scale)
    if scale > 0 and (digits % 10**scale) * 2 >= 10**scale:
        value += 1  # round half up to the ns
    if value >= _INT64:
        raise out_of_range
    return -value if sign == "-" else value


def _read_rows(path: Path) -> list[list[str]]:
    try:
        with open_input(path, "r", newline="", encoding="utf-8-sig") as fh:
            return [[c.strip() for c in row] for row in csv.reader(fh)]
    except FileNotFoundError as exc:
        raise InputError(f"{path}: file not found") from exc
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file") from exc
    except csv.Error as exc:
        raise InputError(f"{path}: malformed CSV: {exc}") from exc
    except OSError as exc:
        raise InputError(f"{path}: cannot be read: {exc.strerror}") from exc


def _trajectory(
    path: Path,
    lines: Sequence[int],
    stamps: list[int],
    values: list[list[float]],
) -> Trajectory3D:
    if not stamps:
        raise InputError(f"{path}: no poses")
    s = np.asarray(stamps, np.int64)
    v = np.asarray(values, np.float64).reshape(-1, 7)
    bad = np.flatnonzero(np.diff(s) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(
            f"{path}:{lines[i]}: time {s[i]} ns does not increase (previous {s[i - 1]} ns)"
        )
    norms = np.linalg.norm(v[:, 3:], axis=1)
    off = np.flatnonzero(np.abs(norms - 1.0) > 1e-2)
    if off.size:
        i = int(off[0])
        raise InputError(f"{path}:{lines[i]}: quaternion norm {norms[i]:.4g} is not 1")
    return Trajectory3D(
        stamp_ns=s,
        position_m=v[:, :3].copy(),
        quat_xyzw=v[:, 3:] / norms[:, None],
        source=str(path),
    )


def _floats(cells: Sequence[str], where: str) -> list[float]:
    try:
        out = [parse_float(c) for c in cells]
    except ValueError as exc:
        raise InputError(f"{where}: non-numeric value in {list(cells)!r}") from exc
    if not all(np.isfinite(out)):
        raise InputError(f"{where}: non-finite value in {list(cells)!r}")
    return out


def read_pose_csv(
    path: Path,
    column_map: Mapping[str, str] | None = None,
    *,
    time_unit: str = "s",
    length_unit: str = "m",
    time_offset_ns: int = 0,
) -> Trajectory3D:
    """A generic pose CSV (see the module docstring).

    Args:
        path: the file; its first non-empty row names the columns.
        column_map: our field name (``time, x, y, z, qx, qy, qz, qw``) → the file's column.
        time_unit: ``s``, ``ms``, ``us`` or ``ns``.
        length_unit: ``m``, ``cm`` or ``mm``.
        time_offset_ns: added to every stamp.

    Raises:
        InputError: naming the file and line.
    """
    if time_unit not in TIME_UNITS_NS:
        raise InputError(f"{path}: time unit {time_unit!r} is not one of {list(TIME_UNITS_NS)}")
    if length_unit.lower() not in LENGTH_UNITS_M:
        raise InputError(
            f"{path}: length unit {length_unit!r} is not one of {list(LENGTH_UNITS_M)}"
        )
    unknown = sorted(set(column_map or {}) - set(FIELDS))
    if unknown:
        raise InputError(f"{path}: column map names unknown fields {unknown!r} (known: {FIELDS})")
    names = {f: (column_map or {}).get(f, f) for f in FIELDS}
    rows = _read_rows(path)
    numbered = [(i + 1, r) for i, r in enumerate(rows) if any(r)]
    if not numbered:
        raise InputError(f"{path}: empty file")
    head_line, head = numbered[0]
    twice = sorted({names[f] for f in FIELDS if head.count(names[f]) > 1})
    if twice:  # which of the two is the pose's? (summary.csv refuses the same)
        raise InputError(f"{path}:{head_line}: columns {twice!r} appear twice in the header")
    missing = [names[f] for f in FIELDS if names[f] not in head]
    if missing:
        raise InputError(f"{path}:{head_line}: columns {missing!r} not in header {head!r}")
    cols = [head.index(names[f]) for f in FIELDS]
    unit_ns, scale = TIME_UNITS_NS[time_unit], LENGTH_UNITS_M[length_unit.lower()]
    lines: list[int] = []
    stamps: list[int] = []
    values: list[list[float]] = []
    for lineno, row in numbered[1:]:
        where = f"{path}:{lineno}"
        if len(row) <= max(cols):
            raise InputError(f"{where}: {len(row)} columns, expected at least {max(cols) + 1}")
        stamps.append(_time_ns(row[cols[0]], unit_ns, where) + time_offset_ns)
        v = _floats([row[c] for c in cols[1:]], where)
        values.append([x * scale for x in v[:3]] + v[3:])
        lines.append(lineno)
    return _trajectory(path, lines, stamps, values)


def read_motive_csv(
    path: Path, body: str | None = None, *, time_offset_ns: int = 0
) -> Trajectory3D:
    """An OptiTrack Motive CSV export, one rigid body (see the module docstring).

    Args:
        path: the export.
        body: the rigid body's name; may be omitted when the file has only one.
        time_offset_ns: added to every stamp (Motive times start at the take's start).

    Raises:
        InputError: naming the file and line (unknown body, Euler rotations, bad cells).
    """
    rows = _read_rows(path)
    if not rows or not rows[0] or rows[0][0] != "Format Version":
        raise InputError(f"{path}:1: not a Motive export (no 'Format Version' metadata row)")
    meta = dict(zip(rows[0][0::2], rows[0][1::2], strict=False))
    rotation = meta.get("Rotation Type", "Quaternion")
    if rotation != "Quaternion":
        raise InputError(f"{path}:1: Rotation Type {rotation!r}; export quaternions from Motive")
    units = meta.get("Length Units", "Meters").lower()
    if units not in LENGTH_UNITS_M:
        raise InputError(f"{path}:1: Length Units {units!r} not one of {list(LENGTH_UNITS_M)}")
    scale = LENGTH_UNITS_M[units]

    def find(label: str) -> int:
        for i, row in enumerate(rows[1:20], start=1):
            if label in row[:2]:
                return i
        raise InputError(f"{path}: no {label!r} header row")

    i_type, i_name, i_cols = find("Type"), find("Name"), find("Frame")
    kind_row, types, names, axes = rows[i_cols - 1], rows[i_type], rows[i_name], rows[i_cols]
    bodies = sorted({n for t, n in zip(types, names, strict=False) if t == "Rigid Body"})
    if body is None:
        if len(bodies) != 1:
            raise InputError(f"{path}: choose a rigid body, the export has {bodies!r}")
        body = bodies[0]
    if body not in bodies:
        raise InputError(f"{path}: rigid body {body!r} not in the export (bodies: {bodies!r})")
    col: dict[str, int] = {}
    for j, (t, n) in enumerate(zip(types, names, strict=False)):
        if t == "Rigid Body" and n == body and j < len(kind_row) and j < len(axes):
            key = {"Rotation": "q", "Position": ""}.get(kind_row[j])
            if key is not None:
                col.setdefault(key + axes[j].lower(), j)
    need = ("x", "y", "z", "qx", "qy", "qz", "qw")
    missing = [k for k in need if k not in col]
    if missing:
        raise InputError(f"{path}:{i_cols + 1}: rigid body {body!r} lacks columns {missing!r}")
    t_col = next((j for j, a in enumerate(axes) if a.startswith("Time")), 1)
    lines: list[int] = []
    stamps: list[int] = []
    values: list[list[float]] = []
    for lineno, row in enumerate(rows[i_cols + 1 :], start=i_cols + 2):
        if not any(row):
            continue
        where = f"{path}:{lineno}"
        cells = [row[col[k]] if col[k] < len(row) else "" for k in need]
        if not all(cells):  # body not tracked in this frame
            continue
        if t_col >= len(row):
            raise InputError(f"{where}: no time cell")
        v = _floats(cells, where)
        stamps.append(_time_ns(row[t_col], TIME_UNITS_NS["s"], where) + time_offset_ns)
        values.append([x * scale for x in v[:3]] + v[3:])
        lines.append(lineno)
    return _trajectory(path, lines, stamps, values)


def read_mocap_csv(
    path: Path,
    *,
    body: str | None = None,
    column_map: Mapping[str, str] | None = None,
    time_unit: str = "s",
    length_unit: str = "m",
    time_offset_ns: int = 0,
) -> Trajectory3D:
    """Either layout, told apart by Motive's ``Format Version`` first cell."""
    path = Path(path)
    try:
        with open_input(path, "r", encoding="utf-8-sig") as fh:
            first = fh.readline()
    except (OSError, UnicodeDecodeError, InputError):
        first = ""  # the reader below reports the problem with its own message
    if first.startswith("Format Version"):
        return read_motive_csv(path, body, time_offset_ns=time_offset_ns)
    return read_pose_csv(
        path,
        column_map,
        time_unit=time_unit,
        length_unit=length_unit,
        time_offset_ns=time_offset_ns,
    )
