"""The summary metrics that ``compare`` and ``check`` judge, and which way is better.

Percent errors are signed (over- or under-estimation); what matters is their
magnitude, so a smaller ``|value|`` is better. ATE, RPE are non-negative and lower
is better. Drift is compared by magnitude like the percent errors.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class Goal(enum.StrEnum):
    """Which direction of a metric is better."""

    SMALLER_MAGNITUDE = "abs"  # |value| lower is better (signed errors)
    LOWER = "lower"  # value lower is better (non-negative errors)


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


METRICS: tuple[Metric, ...] = (
    Metric("distance_error_pct", Goal.SMALLER_MAGNITUDE, "%"),
    Metric("heading_error_pct", Goal.SMALLER_MAGNITUDE, "%"),
    Metric("ate_rmse_m", Goal.LOWER, "m"),
    Metric("rpe_trans_m_s", Goal.LOWER, "m/s"),
    Metric("rpe_rot_deg_s", Goal.LOWER, "deg/s"),
    Metric("drift_pct", Goal.SMALLER_MAGNITUDE, "%"),
)
METRIC_BY_NAME: dict[str, Metric] = {m.name: m for m in METRICS}


def same_value(a: float, b: float) -> bool:
    """Equal up to float noise (relative 1e-9, absolute 1e-12), or both NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
