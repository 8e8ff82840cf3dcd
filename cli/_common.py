"""Shared CLI plumbing: errors become one line on stderr and a non-zero exit."""

from __future__ import annotations

import contextlib
import errno
import functools
import os
import signal
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any, TypeVar

import click

from vo_eval.errors import VoEvalError

F = TypeVar("F", bound=Callable[..., Any])

EXIT_ERROR = 2  # bad input, config or environment (1 is reserved for "worse", see `check`)
EXIT_BUG = 3  # an exception vo-eval did not mean to raise: not to be read as "worse" in CI

# Errors of the machine, not of vo-eval: reported like bad input, as one line.
_ENVIRONMENT = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO})

DEBUG_ENV = "VO_EVAL_DEBUG"  # =1: as `vo-eval --debug`
_DEBUG_KEY = "vo-eval debug"  # in the root click context's `meta`


def set_debug(ctx: click.Context, debug: bool) -> None:
    """Remember the group's ``--debug`` for :func:`handle_errors` of the command it runs."""
    ctx.meta[_DEBUG_KEY] = debug


def _debugging() -> bool:
    ctx = click.get_current_context(silent=True)
    if ctx is not None and ctx.meta.get(_DEBUG_KEY):
        return True
    # Read here, not by click: a command run without the group honours it too, and a value
    # click could not parse as a boolean must not make every command fail.
    return os.environ.get(DEBUG_ENV, "").strip().lower() not in {"", "0", "false", "no", "off"}


def _raise_exit(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def sigterm_unwinds() -> Iterator[None]:
    """SIGTERM unwinds like Ctrl-C, so partial results and claims are removed and worker
    processes stopped (the default action would kill us on the spot)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_exit)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _fail(message: str, exc: BaseException) -> SystemExit:
    click.echo(f"vo-eval: error: {' '.join(message.split())}", err=True)  # always one line
    if _debugging():  # for a developer: where it was raised and the chained cause
        import traceback  # not at the top: a command that succeeds never needs it

        click.echo("".join(traceback.format_exception(exc)).rstrip("\n"), err=True)
    return SystemExit(EXIT_ERROR)


def _bug(exc: BaseException) -> SystemExit:
    import traceback  # not at the top: a command that succeeds never needs it

    click.echo("".join(traceback.format_exception(exc)).rstrip("\n"), err=True)
    click.echo(f"vo-eval: internal error (a bug, please report it with the traceback above): "
               f"{type(exc).__name__}: {' '.join(str(exc).split())}", err=True)  # fmt: skip
    return SystemExit(EXIT_BUG)


def handle_errors(func: F) -> F:
    """Turn a :class:`VoEvalError` into ``vo-eval: error: <message>`` and exit code 2, as
    well as an ``OSError`` of the machine (disk full, quota, read-only or failing disk).
    SIGTERM unwinds the command like Ctrl-C.

    Any other exception is a bug: it keeps its traceback and exits :data:`EXIT_BUG` (3),
    not Python's 1, which ``check`` means as "worse". Under ``vo-eval --debug`` (or
    ``VO_EVAL_DEBUG=1``) the one line is followed by the error's full traceback, with the
    library exception it was raised from (``raise ... from exc``); the exit code is the same.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            with sigterm_unwinds():
                return func(*args, **kwargs)
        except VoEvalError as exc:
            raise _fail(str(exc), exc) from None
        except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise
        except SystemExit as exc:
            if exc.code == 128 + signal.SIGTERM:  # unwound by sigterm_unwinds: say so
                click.echo("vo-eval: stopped by SIGTERM; what the command was writing was "
                           "removed, earlier results kept", err=True)  # fmt: skip
            raise
        except OSError as exc:
            if exc.errno in _ENVIRONMENT:
                where = f"{exc.filename}: " if exc.filename else ""
                raise _fail(f"{where}{exc.strerror or exc}", exc) from None
            raise _bug(exc) from None
        except Exception as exc:
            raise _bug(exc) from None

    return wrapper  # type: ignore[return-value]
