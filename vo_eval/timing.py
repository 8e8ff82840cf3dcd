"""Wall time per stage of a run (``run.json`` ``timing_s``; ``vo-eval run --timing``)."""

from __future__ import annotations

import time


class Laps:
    """Seconds between successive :meth:`lap` calls, summed per stage name.

    Attributes:
        seconds: stage → wall time, s (``time.perf_counter``), in the order first lapped.
        thread_cpu: stage → CPU time of the thread that lapped it, s (``time.thread_time``;
            the laps of one object are taken on one thread).
    """

    def __init__(self, start: float | None = None) -> None:
        self.seconds: dict[str, float] = {}
        self.thread_cpu: dict[str, float] = {}
        self._last = time.perf_counter() if start is None else start
        self._last_cpu = time.thread_time()

    def lap(self, stage: str) -> float:
        """End ``stage`` now (it began at the previous lap); its wall time, s."""
        now, cpu = time.perf_counter(), time.thread_time()
        elapsed = now - self._last
        self.seconds[stage] = self.seconds.get(stage, 0.0) + elapsed
        self.thread_cpu[stage] = self.thread_cpu.get(stage, 0.0) + cpu - self._last_cpu
        self._last, self._last_cpu = now, cpu
        return elapsed
