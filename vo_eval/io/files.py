"""Atomic writes: a file (a temp file in the target folder, then ``os.replace``), a whole
results folder (:class:`ResultsFolder`: claimed, built under a hidden name, moved into
place when complete), and the one fixed cell format of every CSV vo-eval writes.

A reader (another command, CI) never sees a half-written table or figure, a failed
write leaves the previous file in place, and two runs never write one folder at once.
Files get the mode the umask gives (``0666 & ~umask``), like any other file we write.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import fcntl
import json
import math
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

import numpy as np

from vo_eval.errors import InputError, ReportError, VoEvalError
from vo_eval.paths import real_path


def _umask() -> int:
    """The process umask, read without changing it where the OS tells (Linux); else
    set and restored at once (no other thread of ours creates files meanwhile)."""
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _temp_beside(path: Path) -> tuple[int, str]:
    """A new hidden temp file in ``path``'s folder, open (its descriptor), with the mode
    the umask gives (mkstemp makes it private; the result is not)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
    except OSError:
        os.close(fd)
        os.unlink(tmp)
        raise
    return fd, tmp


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
        fd, tmp = _temp_beside(path)
    except OSError as exc:
        raise error(f"{path}: cannot write: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
        os.replace(tmp, path)
    except OSError as exc:
        raise error(f"{path}: cannot write: {exc.strerror or exc}") from exc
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


def atomic_write_together(files: Sequence[tuple[Path, bytes]]) -> None:
    """Write each ``(path, data)`` to a temp file beside its path and close them all, then
    move each over its path, in order: a file that cannot be written (a full disk) leaves
    every path as it was. Only a move that fails (an immutable file) can leave those
    before it replaced. Parent folders are created.

    Raises:
        ReportError: a folder cannot be created or a file cannot be written or moved.
    """
    temps: list[str] = []
    path = Path()
    try:
        for path, data in files:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = _temp_beside(path)
            temps.append(tmp)
            with os.fdopen(fd, "wb") as fh:  # closed here: a full disk fails here, not later
                fh.write(data)
        for (path, _), tmp in zip(files, temps, strict=True):
            os.replace(tmp, path)
    except OSError as exc:
        raise ReportError(f"{path}: cannot write: {exc.strerror or exc}") from exc
    finally:
        for tmp in temps:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` as UTF-8 with the line endings it contains (no translation)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` (:func:`atomic_write`)."""

    def write(fh: BinaryIO) -> None:
        fh.write(data)

    atomic_write(path, write)


_PANDAS_MISSING_TYPES = frozenset({"NAType", "NaTType"})


def is_missing(value: object) -> bool:
    """None, pandas NA/NaT or a float NaN: written as an empty CSV cell."""
    if value is None:
        return True
    if isinstance(value, float | np.floating):
        return math.isnan(value)
    # pandas' NA and NaT, known by their types so that pandas need not be imported (a
    # reader of logs never loads it) nor looked up in sys.modules, where another thread
    # may be importing it and it stands half-initialised.
    kind = type(value)
    return kind.__name__ in _PANDAS_MISSING_TYPES and kind.__module__.startswith("pandas.")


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


# --------------------------------------------------------------------------- results folders


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGTERM/SIGINT back while the old folder is swapped for the new one, so a
    kill between the two renames cannot leave neither in place."""
    main = threading.current_thread() is threading.main_thread()
    if not main or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    held = {signal.SIGTERM, signal.SIGINT}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class ResultsFolder:
    """A results folder written all or nothing, by one command at a time.

    ``out`` is resolved first (a symbolic link names its target, which is what gets
    replaced; the link stays). Entering the block claims it: an exclusive
    ``fcntl.flock`` on ``.<name>.lock`` beside it, holding the pid, host, start time
    and command line of the claimant. A second claim fails at once naming the first;
    the kernel drops the lock of a process that dies, so the file a killed run leaves
    is simply claimed again. Then what killed runs left (``.<name>.partial-PID``,
    ``.<name>.old-PID`` of dead pids) is tidied, ``out`` is checked (a non-empty folder
    only with ``force``) and the hidden folder :attr:`tmp` is made. :meth:`commit`
    checks the claim and ``out`` again and moves :attr:`tmp` into place; leaving the
    block removes :attr:`tmp` (if not committed) and the lock file.

    Usage::

        with ResultsFolder(out, force) as dest:
            write(dest.tmp / "summary.csv")
            dest.commit()
    """

    def __init__(self, out: Path, force: bool, role: str = "--out") -> None:
        self.out = Path(out)
        self.force = force
        self.role = role
        self.real = real_path(self.out)
        parent, name = self.real.parent, self.real.name
        self.lock = parent / f".{name}.lock"
        self.tmp = parent / f".{name}.partial-{os.getpid()}"
        self._fd: int | None = None

    # -- the claim -------------------------------------------------------------

    def _holder(self, fd: int) -> str:
        """Who holds the claim, from its lock file ("" if it has not written it yet)."""
        try:
            info = json.loads(os.pread(fd, 1 << 16, 0).decode("utf-8") or "{}")
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return ""
        if not isinstance(info, dict):
            return ""
        command = info.get("command")
        text = " ".join(map(str, command)) if isinstance(command, list) else ""
        return (
            f"pid {info.get('pid')} on {info.get('host')}, started {info.get('started')}"
            + (f": {text}" if text else "")
        )

    def _claim(self) -> None:
        record = json.dumps({
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
            "command": list(sys.argv),
        }).encode("utf-8")
        for _ in range(100):
            fd = os.open(self.lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:  # "resource temporarily unavailable": noise
                holder = self._holder(fd)
                os.close(fd)
                raise InputError(
                    f"{self.role} {self.out}: another vo-eval command is writing it"
                    + (f" ({holder})" if holder else "")
                    + f"; wait for it to finish (its claim is {self.lock})"
                ) from None
            if self._owns(fd):
                os.ftruncate(fd, 0)
                os.pwrite(fd, record, 0)
                self._fd = fd
                return
            os.close(fd)  # its holder removed the file as we opened it: claim the new one
        raise InputError(f"{self.role} {self.out}: cannot claim {self.lock}")

    @contextlib.contextmanager
    def claimed(self) -> Iterator[ResultsFolder]:
        """Hold the folder's claim without replacing the folder: for a command that writes
        inside an existing results folder (``report``), so that no ``run`` replaces it
        meanwhile and it does not write into one a ``run`` is replacing."""
        self._claim()
        try:
            yield self
        finally:
            self._release()

    def _owns(self, fd: int) -> bool:
        """The lock file at :attr:`lock` is the one open as ``fd``."""
        try:
            here = os.stat(self.lock)
        except FileNotFoundError:
            return False
        mine = os.fstat(fd)
        return (here.st_dev, here.st_ino) == (mine.st_dev, mine.st_ino)

    def _release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        if self._owns(fd):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.lock)  # still locked: a waiting claimant sees a removed file
        os.close(fd)

    # -- the folder ------------------------------------------------------------

    def _remove_stale(self) -> None:
        """Delete what earlier commands onto ``out`` left when killed outright: their
        partial folders, and replaced results they had not yet deleted."""
        parent, name = self.real.parent, self.real.name
        for kind in ("partial", "old"):
            for p in sorted(parent.glob(f".{name}.{kind}-*")):
                pid = p.name.rsplit("-", 1)[-1]
                if not pid.isdigit() or _pid_alive(int(pid)):
                    continue
                if kind == "old" and not self.real.exists():
                    os.replace(p, self.real)  # killed between the two renames: restore
                else:
                    shutil.rmtree(p, ignore_errors=True)

    def _check_target(self) -> None:
        if self.real.exists():
            if not self.real.is_dir():
                raise InputError(f"{self.out}: exists and is not a folder")
            if not self.force and any(self.real.iterdir()):
                raise InputError(
                    f"{self.out}: results folder exists and is not empty; "
                    "pass --force to replace it"
                )

    def __enter__(self) -> ResultsFolder:
        try:
            self.real.parent.mkdir(parents=True, exist_ok=True)
            self._claim()
        except OSError as exc:
            raise InputError(f"{self.out}: cannot create the results folder: {exc}") from exc
        try:
            try:
                self._remove_stale()
            except OSError as exc:
                raise InputError(
                    f"{self.out}: cannot tidy up after an earlier run: {exc}"
                ) from exc
            self._check_target()
            try:
                if self.tmp.exists():
                    shutil.rmtree(self.tmp)
                self.tmp.mkdir()
            except OSError as exc:
                raise InputError(f"{self.out}: cannot create the results folder: {exc}") from exc
        except BaseException:
            self._release()
            raise
        return self

    def commit(self) -> None:
        """Move the finished folder into place, replacing an old one only now.

        Raises:
            InputError: the claim was lost (its lock file was removed or replaced), or
                ``out`` filled up meanwhile and ``force`` is off.
        """
        if self._fd is None or not self._owns(self._fd):
            raise InputError(
                f"{self.out}: its claim {self.lock} was removed while this command ran; "
                "not replacing it"
            )
        self._check_target()
        old = self.real.parent / f".{self.real.name}.old-{os.getpid()}"
        try:
            with _signals_deferred():
                if self.real.exists():
                    os.replace(self.real, old)
                os.replace(self.tmp, self.real)
        except OSError as exc:
            if old.exists() and not self.real.exists():
                os.replace(old, self.real)  # put the earlier results back
            raise InputError(f"{self.out}: cannot move the results into place: {exc}") from exc
        if old.exists():
            shutil.rmtree(old, ignore_errors=True)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            if self.tmp.exists():
                shutil.rmtree(self.tmp, ignore_errors=True)
        finally:
            self._release()
