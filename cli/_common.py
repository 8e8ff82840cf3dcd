"""Shared CLI plumbing: errors become one line on stderr and a non-zero exit."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import click

from vo_eval.errors import VoEvalError

F = TypeVar("F", bound=Callable[..., Any])

EXIT_ERROR = 2  # bad input, config or environment (1 is reserved for "worse", see `check`)


def handle_errors(func: F) -> F:
    """Turn a :class:`VoEvalError` into ``vo-eval: error: <message>`` and exit code 2.

    Any other exception is a bug and keeps its traceback.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except VoEvalError as exc:
            message = " ".join(str(exc).split())  # always a single line
            click.echo(f"vo-eval: error: {message}", err=True)
            raise SystemExit(EXIT_ERROR) from None

    return wrapper  # type: ignore[return-value]
