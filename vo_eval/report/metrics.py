"""The summary metrics that ``compare`` and ``check`` judge, and the one verdict on a pair.

The metrics are the :mod:`vo_eval.schema` columns with a ``goal``. Percent errors are
signed (over- or under-estimation); what matters is their magnitude, so a smaller
``|value|`` is better. ATE, RPE are non-negative and lower is better. Drift is compared
by magnitude like the percent errors.

Both commands read a results folder with :func:`read_metrics` and compare two values
with :func:`judge`: ``check`` a result with the baseline (within a tolerance),
``compare`` run B with run A (within float noise).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from pathlib import Path

from vo_eval.io.summary import SUMMARY_CSV, SummaryNumbers, read_numbers
from vo_eval.schema import COLUMNS, Goal


@dataclass(frozen=True)
class Metric:
    """A ``summary.csv`` column judged by ``compare`` and ``check``.

    Attributes:
        name: the column.
        goal: which direction is better.
        unit: for tables ("%", "m", "m/s", "deg/s").
    """

    name: str
    goal: Goal
    unit: str

    def badness(self, value: float) -> float:
        """The quantity that must not grow: ``|value|`` or ``value``; NaN stays NaN."""
        return abs(value) if self.goal is Goal.SMALLER_MAGNITUDE else value

    def describe(self) -> str:
        """``|distance_error_pct|`` or ``ate_rmse_m``: what is compared, for messages."""
        return f"|{self.name}|" if self.goal is Goal.SMALLER_MAGNITUDE else self.name


METRICS: tuple[Metric, ...] = tuple(
    Metric(c.name, c.goal, c.unit) for c in COLUMNS.values() if c.goal is not None
)
METRIC_BY_NAME: dict[str, Metric] = {m.name: m for m in METRICS}


def same_value(a: float, b: float) -> bool:
    """Equal up to float noise (relative 1e-9, absolute 1e-12), or both NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


def read_metrics(results: Path, metrics: tuple[Metric, ...] = METRICS) -> SummaryNumbers:
    """Each trial × method that ran in the results folder → its metric values (NaN for
    n/a), and the trials that failed, read under the finite-value policy
    (:mod:`vo_eval.io.summary`).

    Raises:
        ReportError: the summary is missing or malformed.
    """
    return read_numbers(Path(results) / SUMMARY_CSV, [m.name for m in metrics])


class Status(enum.StrEnum):
    """How a value compares with a reference value of the same metric."""

    SAME = "same"
    BETTER = "better"
    NEW = "new"  # (check) no reference: a trial × method the baseline lacks
    SKIPPED = "n/a"  # n/a in both
    WORSE = "worse"
    MISSING = "missing"  # n/a now, a number in the reference
    CHANGED = "changed"  # n/a in the reference, a number now

    @property
    def failed(self) -> bool:
        return self in (Status.WORSE, Status.MISSING, Status.CHANGED)


@dataclass(frozen=True)
class Tolerance:
    """Allowed growth of a metric's badness: ``abs + rel · reference``."""

    abs: float = 0.0
    rel: float = 0.0

    def margin(self, reference_badness: float) -> float:
        return self.abs + self.rel * abs(reference_badness)


def judge(
    metric: Metric, reference: float, value: float, tol: Tolerance = Tolerance()
) -> tuple[Status, float]:
    """How ``value`` compares with ``reference`` (NaN: n/a), and the largest badness that
    passes (NaN when there is nothing to compare).

    Worse when ``value``'s badness exceeds the reference's plus the tolerance margin,
    better when it is below by more than the margin, the same otherwise; values equal up
    to float noise (:func:`same_value`) are the same whatever the margin.
    """
    if math.isnan(reference) and math.isnan(value):
        return Status.SKIPPED, math.nan
    if math.isnan(value):
        return Status.MISSING, math.nan
    if math.isnan(reference):
        return Status.CHANGED, math.nan
    b0, b = metric.badness(reference), metric.badness(value)
    margin = tol.margin(b0)
    limit = b0 + margin
    if b > limit and not same_value(b, b0):
        return Status.WORSE, limit
    if b < b0 - margin and not same_value(b, b0):
        return Status.BETTER, limit
    return Status.SAME, limit
