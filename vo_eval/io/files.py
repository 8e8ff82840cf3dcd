"""Atomic file writes (a temp file in the target folder, then ``os.replace``) and the one
fixed cell format of every CSV vo-eval writes.

A reader (another command, CI) never sees a half-written table or figure, and a
failed write leaves the previous file in place.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pandas as pd

from vo_eval.errors import ReportError, VoEvalError


@contextlib.contextmanager
def atomic_file(
    path: Path, *, error: type[VoEvalError] = ReportError, make_parents: bool = True
) -> Iterator[BinaryIO]:
    """A binary temp file next to ``path`` that replaces ``path`` only if the block
    completes; on any exception the temp file is removed and ``path`` is untouched.

    Args:
        make_parents: create missing parent folders (else a missing folder is an error).

    Raises:
        error: the folder cannot be created or the file cannot be written.
    """
    path = Path(path)
    try:
        if make_parents:
            path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise error(f"{path}: cannot write: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
        os.replace(tmp, path)
    except OSError as exc:
        raise error(f"{path}: cannot write: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def atomic_write(path: Path, write: Callable[[BinaryIO], None]) -> None:
    """Call ``write`` on a temp file next to ``path`` and move it over ``path``
    (:func:`atomic_file`; parent folders are created).

    Raises:
        ReportError: the folder cannot be created or the file cannot be written.
    """
    with atomic_file(path) as fh:
        write(fh)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` as UTF-8 with the line endings it contains (no translation)."""
    data = text.encode("utf-8")

    def write(fh: BinaryIO) -> None:
        fh.write(data)

    atomic_write(path, write)


def is_missing(value: object) -> bool:
    """None, pandas NA/NaT or a float NaN: written as an empty CSV cell."""
    if value is None or value is pd.NA or value is pd.NaT:
        return True
    return isinstance(value, float | np.floating) and math.isnan(value)


def format_cell(value: object) -> str:
    """One CSV cell: missing → empty, booleans ``true``/``false``, integers in decimal,
    floats as ``repr`` (the shortest string that reads back to the same double), so a
    file read and written again is byte-identical."""
    if is_missing(value):
        return ""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)
