"""Two results folders side by side: per trial × method, each metric's difference, the better run.

``better`` is ``A`` or ``B`` by the metric's goal (:mod:`vo_eval.report.metrics`:
smaller ``|percent error|``, lower ATE/RPE), ``=`` when the values agree up to float
noise, ``n/a`` when either is missing: :func:`vo_eval.report.metrics.judge` of B against
A with no tolerance, the verdict ``check`` gives a result against its baseline. Rows
present in only one run are listed with ``only A`` / ``only B``. ``delta`` is ``B − A`` of
the values as written (signed).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vo_eval.errors import ReportError
from vo_eval.io.files import atomic_write_text
from vo_eval.io.summary import SUMMARY_CSV
from vo_eval.paths import Output, check_io
from vo_eval.report.metrics import METRICS, Metric, Status, judge, read_metrics
from vo_eval.report.tables import fixed_width

COMPARE_COLUMNS = ("trial", "method", "metric", "unit", "a", "b", "delta", "better")


@dataclass(frozen=True)
class ComparisonRow:
    """One trial × method × metric of a comparison (values NaN when missing)."""

    trial: str
    method: str
    metric: str
    unit: str
    a: float
    b: float
    delta: float
    better: str


@dataclass(frozen=True)
class Comparison:
    """The comparison of run ``a`` and run ``b`` (folders as given)."""

    a: Path
    b: Path
    rows: list[ComparisonRow]

    def tally(self) -> dict[str, int]:
        """How many rows each verdict got (``A``, ``B``, ``=``, ``n/a``, ``only A``, ``only B``)."""
        out: dict[str, int] = {}
        for r in self.rows:
            out[r.better] = out.get(r.better, 0) + 1
        return out


# B against A: B worse means A is the better run.
_BETTER_RUN = {Status.SAME: "=", Status.WORSE: "A", Status.BETTER: "B"}


def _verdict(metric: Metric, a: float, b: float) -> str:
    return _BETTER_RUN.get(judge(metric, a, b)[0], "n/a")


def compare_runs(a: Path, b: Path, metrics: Sequence[Metric] = METRICS) -> Comparison:
    """Compare the ``summary.csv`` of results folders ``a`` and ``b``.

    Raises:
        ReportError: a summary is missing or malformed.
    """
    a, b = Path(a), Path(b)
    ta, tb = read_metrics(a, tuple(metrics)).rows, read_metrics(b, tuple(metrics)).rows
    rows: list[ComparisonRow] = []
    nan = {m.name: math.nan for m in metrics}
    for key in dict.fromkeys([*ta, *tb]):
        trial, method = key
        in_a, in_b = key in ta, key in tb
        for m in metrics:
            va, vb = ta.get(key, nan)[m.name], tb.get(key, nan)[m.name]
            if in_a and in_b:
                better = _verdict(m, va, vb)
            else:
                better = "only A" if in_a else "only B"
            rows.append(
                ComparisonRow(trial, method, m.name, m.unit, va, vb, vb - va, better)
            )
    return Comparison(a=a, b=b, rows=rows)


def _num(x: float) -> str:
    return "" if math.isnan(x) else f"{x:.6g}"


def _signed(x: float) -> str:
    return "" if math.isnan(x) else f"{x:+.4g}"


def render_comparison(cmp: Comparison) -> str:
    """A fixed-width table for the terminal, then the tally (no trailing newline)."""
    header = ("trial", "method", "metric", "A", "B", "B − A", "better")
    body = [
        (r.trial, r.method, f"{r.metric} ({r.unit})", _num(r.a) or "-", _num(r.b) or "-",
         _signed(r.delta) or "-", r.better)
        for r in cmp.rows
    ]
    right = (False, False, False, True, True, True, False)
    tally = cmp.tally()
    order = ("A", "B", "=", "n/a", "only A", "only B")
    counts = ", ".join(f"{k}: {tally[k]}" for k in order if k in tally)
    legend = f"A = {cmp.a}, B = {cmp.b}; better: {counts}"
    return fixed_width(header, body, right) + "\n" + legend


def comparison_csv(cmp: Comparison) -> str:
    """CSV text: :data:`COMPARE_COLUMNS`, NaN as an empty field."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COMPARE_COLUMNS)
    for r in cmp.rows:
        writer.writerow(
            [r.trial, r.method, r.metric, r.unit, *(("" if math.isnan(v) else repr(v))
             for v in (r.a, r.b, r.delta)), r.better]
        )
    return buf.getvalue()


def comparison_markdown(cmp: Comparison) -> str:
    """A Markdown table of the comparison with a one-line legend."""
    lines = [
        f"A = `{cmp.a}`, B = `{cmp.b}`. Better: smaller |percent error|, lower ATE/RPE.",
        "",
        "| trial | method | metric | A | B | B − A | better |",
        "|---|---|---|---:|---:|---:|---|",
    ]
    for r in cmp.rows:
        lines.append(
            f"| {r.trial} | {r.method} | {r.metric} ({r.unit}) | {_num(r.a) or 'n/a'} | "
            f"{_num(r.b) or 'n/a'} | {_signed(r.delta) or 'n/a'} | {r.better} |"
        )
    return "\n".join(lines) + "\n"


def write_comparison(cmp: Comparison, out: Path, force: bool = False) -> Path:
    """Write the comparison as CSV (``.csv``) or Markdown (``.md``), chosen by suffix;
    an existing ``out`` only with ``force``.

    Raises:
        ReportError: another suffix, or the file cannot be written.
        InputError: ``out`` exists (without ``force``) or is an input.
    """
    out = Path(out)
    check_io(
        [("A", Path(cmp.a) / SUMMARY_CSV), ("B", Path(cmp.b) / SUMMARY_CSV)],
        [Output("--out", out, replace=force)],
    )
    suffix = out.suffix.lower()
    if suffix == ".csv":
        atomic_write_text(out, comparison_csv(cmp))
    elif suffix in (".md", ".markdown"):
        atomic_write_text(out, comparison_markdown(cmp))
    else:
        raise ReportError(f"{out}: unknown output format {out.suffix!r} (use .csv or .md)")
    return out
