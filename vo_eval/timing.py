"""Wall time per stage of a run (``run.json`` ``timing_s``; ``vo-eval run --timing``)."""

from __future__ import annotations

import time


class Laps:
    """Seconds between successive :meth:`lap` calls, summed per stage name.

    Attributes:
        seconds: stage → wall time, s (``time.perf_counter``), in the order first lapped.
    """

    def __init__(self, start: float | None = None) -> None:
        self.seconds: dict[str, float] = {}
        self._last = time.perf_counter() if start is None else start

    def lap(self, stage: str) -> float:
        """End ``stage`` now (it began at the previous lap); its wall time, s."""
        now = time.perf_counter()
        elapsed = now - self._last
        self.seconds[stage] = self.seconds.get(stage, 0.0) + elapsed
        self._last = now
        return elapsed
