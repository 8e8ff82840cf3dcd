"""What a command reads and what it writes, checked before it does any work.

Every command declares its inputs (datasets, logs, ground-truth files, configs,
manifests and the paths inside them, summaries, baselines) and its outputs (``--out``,
``--mcap-out``, ``--junit``, a convert target, ``--update-baseline``) and calls
:func:`check_io` before the first frame is read:

- an input exists and is a regular file or a folder: a FIFO would block, a device
  such as ``/dev/zero`` never ends, a socket cannot be read ("not a regular file");
- an output is not, does not contain and does not sit inside an input, nor overlap
  another output, compared by real path (symbolic links resolved), so ``--force`` can
  never delete what the command reads;
- an output can be written in place: not the root folder or a mount point (results are
  built beside the target and renamed onto it), not a dangling symbolic link, not an
  existing device or FIFO, and its nearest existing ancestor is a folder (a missing
  parent is created, or must exist when the writer needs it to).

Readers open the files they find inside an input folder (``groundtruth.txt``, a listed
image, a dataset's ``vo-eval.toml``) with :func:`open_input`, which applies the same
"regular file" rule. Plain standard library: the core's config reader uses it too.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from vo_eval.errors import InputError, VoEvalError

_KINDS = (
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def _not_regular(mode: int) -> str:
    """Why a file of this mode cannot be read as data ("" for a regular file)."""
    if stat.S_ISREG(mode):
        return ""
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    kind = next((name for test, name in _KINDS if test(mode)), "a special file")
    return f"not a regular file ({kind})"


_NUL = "holds a NUL byte in its name, which no file name can"


def check_input(path: Path, role: str = "", error: type[VoEvalError] = InputError) -> None:
    """``path`` exists and is a regular file or a folder.

    Args:
        role: how the command names this input (``--config``, ``trial xyz``), for messages.

    Raises:
        error: missing (or a dangling symbolic link), unreadable, or not a regular file.
    """
    why = file_problem(path, folder=True)
    if why:
        why = "no such file or folder" if why == "missing" else why
        shown = repr(str(path)) if "\0" in str(path) else path  # a NUL byte printed is none
        raise error(f"{shown}: {why}" + (f" ({role})" if role else ""))


def file_problem(path: Path, folder: bool = False) -> str:
    """Why ``path`` cannot be read as a data file (``folder``: or as a folder): "" for a
    regular file, "missing" when nothing is there, else e.g. "not a regular file (a
    FIFO)", "is a folder, not a file" or "dangling symbolic link to '…'" (a link is not
    missing: its target is)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        if os.path.islink(path):
            return f"dangling symbolic link to {os.readlink(path)!r}"
        return "missing"
    except ValueError:  # os.stat's "embedded null byte"
        return _NUL
    except OSError as exc:
        return f"cannot be read: {exc.strerror or exc}"
    return "" if folder and stat.S_ISDIR(mode) else _not_regular(mode)


def present(path: Path) -> bool:
    """Whether anything is at ``path``, a dangling or looping symbolic link included
    (``Path.exists`` says False for those, so an optional file behind one would be
    skipped without a word; reading it says what is wrong)."""
    try:
        return os.path.lexists(path)
    except ValueError:  # a NUL byte in the name: something to refuse, not to skip
        return True


def open_input(
    path: Path,
    mode: str = "rb",
    *,
    encoding: str | None = None,
    newline: str | None = None,
    error: type[VoEvalError] = InputError,
) -> IO[Any]:
    """``open(path, mode)`` for reading, refusing a path that is not a regular file
    before opening it (opening a FIFO blocks until someone writes to it).

    A missing file raises the usual ``FileNotFoundError``, so callers keep their own
    "not found" messages.

    Raises:
        error: ``path`` is a folder, a FIFO, a socket or a device.
    """
    why = file_problem(path)
    if why not in ("", "missing"):
        raise error(f"{path}: {why}")
    return open(path, mode, encoding=encoding, newline=newline)


@dataclass(frozen=True)
class Output:
    """Something a command writes.

    Attributes:
        role: how the command names it (``--out``, ``--junit``, ``DST``).
        path: as given.
        folder: a folder the command replaces as a whole (else a file).
        parent_must_exist: the writer does not create missing parent folders.
        suffix: the name's required suffix (``.mcap``: a reader tells the file by it), or "".
        replace: a file already there may be replaced (the command's ``--force``, or a
            file the command owns); else it is refused, not overwritten.
    """

    role: str
    path: Path
    folder: bool = False
    parent_must_exist: bool = False
    suffix: str = ""
    replace: bool = True


def parse_float(text: str) -> float:
    """``float(text)`` of a number as a file or option writes it: the forms ``float``
    takes that no other tool reads as that number are refused (``1_0`` is 10 to it, and
    ``٠`` or ``０.０１`` are numbers; so is `` 1 `` with its spaces).

    Raises:
        ValueError: not a number.
    """
    if "_" in text or not text.isascii() or text != text.strip():
        raise ValueError(f"could not convert string to float: {text!r}")
    return float(text)


def real_path(path: Path) -> Path:
    """``path`` absolute with every symbolic link resolved (the part that exists)."""
    return Path(os.path.realpath(path))


def _check_output(out: Output) -> None:
    label = f"{out.role} {out.path}"
    path = Path(out.path)
    if os.path.islink(path) and not os.path.exists(path):
        raise InputError(
            f"{label}: dangling symbolic link to {os.readlink(path)!r}; "
            "create its target or remove the link"
        )
    real = real_path(path)
    if real.parent == real or os.path.ismount(real):
        raise InputError(
            f"{label}: is {'the root folder' if real.parent == real else 'a mount point'}; "
            "results are built beside their target and moved onto it, choose a folder below it"
        )
    if out.folder:
        _check_not_cwd(label, real)
    try:
        mode: int | None = os.stat(real).st_mode
    except (FileNotFoundError, NotADirectoryError):
        mode = None
    except OSError as exc:
        raise InputError(f"{label}: cannot use it: {exc.strerror or exc}") from exc
    if mode is not None:
        if out.folder and not stat.S_ISDIR(mode):
            raise InputError(f"{label}: exists and is not a folder")
        if not out.folder and _not_regular(mode):
            raise InputError(f"{label}: exists and {_not_regular(mode)}")
    parent = real.parent
    if out.parent_must_exist and not parent.is_dir():
        raise InputError(f"{label}: folder {str(parent)!r} does not exist")
    while not parent.exists():  # the nearest existing ancestor, where folders are created
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{label}: {str(parent)!r} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{label}: cannot write in {str(parent)!r} (permission denied)")


def _check_not_cwd(label: str, real: Path) -> None:
    """Refuse a folder output that is, or holds, the current folder: it is built beside
    its target and moved onto it whole, which would leave the command, and the shell it
    was typed in, inside the folder it replaced."""
    try:
        cwd = real_path(Path.cwd())
    except OSError:  # the current folder is gone already: nothing to protect
        return
    if cwd.is_relative_to(real):
        how = "is the current folder" if cwd == real else f"holds the current folder {cwd}"
        raise InputError(
            f"{label}: {how}; results are built beside their folder and moved onto it "
            "whole, so name a folder below it (e.g. --out results) or run from elsewhere"
        )


def _relation(a: Path, b: Path) -> str:
    """How real path ``a`` relates to real path ``b``: "is", "contains", "is inside" or ""."""
    if a == b:
        return "is the same as"
    if b.is_relative_to(a):
        return "contains"
    if a.is_relative_to(b):
        return "is inside"
    return ""


def check_io(inputs: Iterable[tuple[str, Path]], outputs: Iterable[Output]) -> None:
    """Check a command's inputs and outputs before it starts (module docstring).

    Args:
        inputs: ``(role, path)`` of everything the command reads (files or folders).
        outputs: everything it writes.

    Raises:
        InputError: the first problem, naming the output and the input it collides with.
    """
    seen: dict[Path, tuple[str, Path]] = {}
    for role, path in inputs:
        key = real_path(path)
        if key in seen:
            continue
        check_input(path, role)
        seen[key] = (role, Path(path))
    outs: list[tuple[Output, Path]] = []
    for out in outputs:
        _check_output(out)
        real = real_path(out.path)
        for key, (role, path) in seen.items():
            how = _relation(real, key)
            if how:
                via = "" if real == Path(os.path.abspath(out.path)) else f" (it resolves to {real})"
                raise InputError(
                    f"{out.role} {out.path}{via}: {how} the input {path} ({role}); "
                    "refusing to write over what the command reads"
                )
        for other, other_real in outs:
            how = _relation(real, other_real)
            if how:
                raise InputError(f"{out.role} {out.path}: {how} {other.role} {other.path}")
        outs.append((out, real))
    for out, _ in outs:  # after the overlaps: writing onto an input is the worse mistake
        if out.suffix and Path(out.path).suffix.lower() != out.suffix:
            raise InputError(
                f"{out.role} {out.path}: must be named *{out.suffix} (readers tell the file "
                "by it)"
            )
        if not out.folder and not out.replace and os.path.lexists(out.path):
            raise InputError(f"{out.role} {out.path}: exists; pass --force to replace it")


__all__ = [
    "Output", "check_input", "check_io", "file_problem", "open_input", "present", "real_path",
]
