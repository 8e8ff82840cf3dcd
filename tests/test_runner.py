from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest

from vo_eval.errors import InputError
from vo_eval.runner import prefetch


def test_prefetch_keeps_order_and_bounds_lookahead() -> None:
    produced: list[int] = []

    def items() -> Iterator[int]:
        for i in range(50):
            produced.append(i)
            yield i

    it = prefetch(items(), depth=2)
    assert next(it) == 0
    threading.Event().wait(0.2)
    assert len(produced) <= 4  # one consumed, two queued, one waiting to be queued
    assert [0, *it] == list(range(50))


def test_prefetch_reraises_the_readers_error_in_order() -> None:
    def items() -> Iterator[int]:
        yield 1
        yield 2
        raise InputError("frame 3: corrupt")

    it = prefetch(items())
    assert next(it) == 1 and next(it) == 2
    with pytest.raises(InputError, match="frame 3: corrupt"):
        next(it)


def test_prefetch_stops_its_thread_when_abandoned() -> None:
    def items() -> Iterator[int]:
        yield from range(10_000)

    before = threading.active_count()
    it = prefetch(items(), depth=1)
    next(it)
    it.close()
    assert threading.active_count() == before
