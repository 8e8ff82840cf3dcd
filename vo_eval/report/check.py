"""CI regression gate: a results folder's ``summary.csv`` against a committed baseline.

``summary.csv`` is the source of truth (the other tables derive from it). Each
trial × method × metric of the baseline is one check. The metrics and which way
is better are :data:`vo_eval.report.metrics.METRICS`; a check compares the
metric's *badness* ``b`` — ``|value|`` for the signed percent errors and the
drift, the value itself for ATE and RPE — with the baseline's ``b₀``:

- **worse** (fails) when ``b > b₀ + abs + rel·b₀`` (``abs``/``rel`` from the
  tolerance file, per metric, default 0: then only float noise, relative 1e-9,
  is tolerated);
- **better** (passes, reported so the baseline can be tightened) when
  ``b < b₀ − (abs + rel·b₀)``;
- otherwise **same** (passes).

(:func:`vo_eval.report.metrics.judge`, which ``compare`` uses too.)

Values follow one finite-value policy (:mod:`vo_eval.io.summary`): a number is
finite, or missing where the schema lets it be (a ``nullable`` column of
:mod:`vo_eval.schema`: NaN, an empty cell in the CSV, ``null`` in the baseline).
``inf``, ``-inf``, a ``NaN`` or ``Infinity`` literal in the baseline, or a missing value
where the schema wants one is bad input (exit 2, naming the file, the row and the
column), never a verdict. Missing values:

- n/a in both → skipped (e.g. a heading percentage below the evaluation floor): n/a
  compares equal only to n/a;
- n/a in the baseline only → **fails** as changed: the trial now evaluates what it did
  not, so the baseline must be updated on purpose;
- n/a in the results only → **fails**: a number that disappears hides whatever
  it measured (a trial that stopped evaluating, a method that broke);
- a baseline trial × method absent from the results (or a trial that failed) →
  every metric of it fails; a results row absent from the baseline passes as new.

Files: the baseline is JSON ``{"format": "vo-eval-baseline", "version": 1,
"source": {...}, "metrics": [...], "rows": [{"trial", "method", <metric>: float
| null}]}``, written only by :func:`write_baseline` (``--update-baseline``). The
tolerance file is TOML::

    [default]                      # every metric without its own table
    abs = 0.0
    rel = 0.0
    [metrics.distance_error_pct]   # percentage points, fraction of the baseline
    abs = 0.1
    rel = 0.05

Any unreadable or malformed input raises :class:`ReportError` (exit 2 in the CLI).
"""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vo_eval.errors import InputError, ReportError
from vo_eval.io.files import atomic_write_text
from vo_eval.io.summary import RUN_JSON, SUMMARY_CSV, read_run_json
from vo_eval.paths import Output, check_io, open_input
from vo_eval.report.metrics import (
    METRIC_BY_NAME,
    METRICS,
    Metric,
    Status,
    Tolerance,
    judge,
    read_metrics,
)
from vo_eval.schema import COLUMNS, FAILED

BASELINE_FORMAT = "vo-eval-baseline"
BASELINE_VERSION = 1


@dataclass(frozen=True)
class Tolerances:
    """Per-metric tolerances with a default."""

    default: Tolerance = field(default_factory=Tolerance)
    per_metric: Mapping[str, Tolerance] = field(default_factory=dict)
    source: str = "(none: zero tolerance)"

    def of(self, metric: str) -> Tolerance:
        return self.per_metric.get(metric, self.default)


@dataclass(frozen=True)
class Case:
    """One check: a trial × method × metric (values NaN when missing)."""

    trial: str
    method: str
    metric: Metric
    baseline: float
    value: float
    limit: float  # the largest badness that passes; NaN when there is nothing to compare
    status: Status
    message: str


@dataclass(frozen=True)
class CheckResult:
    """Every check of a results folder against a baseline."""

    results: Path
    baseline: Path
    tolerances: Tolerances
    cases: list[Case]

    @property
    def failures(self) -> list[Case]:
        return [c for c in self.cases if c.status.failed]

    @property
    def ok(self) -> bool:
        return not self.failures

    def count(self, status: Status) -> int:
        return sum(c.status is status for c in self.cases)


# --------------------------------------------------------------------------- files


def _finite(value: int | float) -> bool:
    """Finite as a float: a JSON or TOML integer beyond 1e308 is not (``math.isfinite``
    would raise OverflowError on it)."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _shown(value: Any) -> str:
    """``repr(value)``, its middle cut when long (a 400-digit integer is one line still)."""
    if isinstance(value, int) and abs(value) >= 10**60:
        try:
            return f"an integer of {len(str(abs(value)))} digits"
        except ValueError:  # beyond Python's 4300 digits for int → str
            return "an integer of more than 4300 digits"
    text = repr(value)
    return text if len(text) <= 80 else f"{text[:40]}…{text[-20:]}"


def _number(value: Any, metric: Metric, where: str) -> float:
    """A baseline value under the finite-value policy: a finite number, or null (NaN)
    where the summary schema lets the metric be n/a."""
    nullable = COLUMNS[metric.name].nullable
    if value is None:
        if not nullable:
            raise ReportError(f"{where}: null, but {metric.name} is never n/a in a summary")
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float) or not _finite(value):
        kind = "a finite number or null" if nullable else "a finite number"
        raise ReportError(f"{where} must be {kind}, got {_shown(value)}")
    if value < 0 and COLUMNS[metric.name].non_negative:
        raise ReportError(f"{where} must be >= 0, got {value!r}")
    return float(value)


def read_tolerances(path: Path | None) -> Tolerances:
    """Read a tolerance TOML file (module docstring); ``None`` → zero tolerance.

    Raises:
        ReportError: unreadable, invalid TOML, unknown metric or key, negative value.
    """
    if path is None:
        return Tolerances()
    path = Path(path)
    try:
        with open_input(path, "rb", error=ReportError) as fh:
            table = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise ReportError(f"{path}: tolerance file not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ReportError(f"{path}: invalid TOML: {exc}") from exc
    except RecursionError:  # the parser's ~1000 frames are noise
        raise ReportError(f"{path}: invalid TOML: nested too deeply") from None
    except OSError as exc:
        raise ReportError(f"{path}: cannot read tolerances: {exc}") from exc
    unknown = sorted(set(table) - {"default", "metrics"})
    if unknown:
        raise ReportError(f"{path}: unknown table {unknown[0]!r} (known: default, metrics)")

    def tolerance(entry: Any, where: str) -> Tolerance:
        if not isinstance(entry, Mapping):
            raise ReportError(f"{path}: {where} must be a table, got {entry!r}")
        bad = sorted(set(entry) - {"abs", "rel"})
        if bad:
            raise ReportError(f"{path}: {where}: unknown key {bad[0]!r} (known: abs, rel)")
        values = {}
        for key in ("abs", "rel"):
            v = entry.get(key, 0.0)
            if isinstance(v, bool) or not isinstance(v, int | float) or not _finite(v):
                raise ReportError(f"{path}: {where}.{key} must be a finite number, got {v!r}")
            if v < 0:
                raise ReportError(f"{path}: {where}.{key} must be >= 0, got {v!r}")
            values[key] = float(v)
        return Tolerance(abs=values["abs"], rel=values["rel"])

    default = tolerance(table.get("default", {}), "default")
    metrics = table.get("metrics", {})
    if not isinstance(metrics, Mapping):
        raise ReportError(f"{path}: metrics must be a table, got {metrics!r}")
    per_metric: dict[str, Tolerance] = {}
    for name, entry in metrics.items():
        if name not in METRIC_BY_NAME:
            known = ", ".join(METRIC_BY_NAME)
            raise ReportError(f"{path}: unknown metric {name!r} (known: {known})")
        per_metric[name] = tolerance(entry, f"metrics.{name}")
    return Tolerances(default=default, per_metric=per_metric, source=str(path))


@dataclass(frozen=True)
class Baseline:
    """A parsed baseline file."""

    path: Path
    metrics: tuple[Metric, ...]
    rows: dict[tuple[str, str], dict[str, float]]


class _DuplicateKey(Exception):
    """A JSON object naming one key twice (its text is the key, quoted)."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``json``'s object hook that refuses a key given twice, which ``json.load`` would
    read as its last value (a baseline loosened by a pasted line)."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(repr(key[:80]))
        out[key] = value
    return out


def read_baseline(path: Path) -> Baseline:
    """Read and validate a baseline JSON file (module docstring).

    Raises:
        ReportError: missing, not JSON, wrong format/version, malformed rows.
    """
    path = Path(path)
    try:
        with open_input(path, "r", encoding="utf-8", error=ReportError) as fh:
            doc = json.load(fh, object_pairs_hook=_unique_keys)
    except _DuplicateKey as exc:
        raise ReportError(f"{path}: baseline is ambiguous: key {exc} appears twice in one "
                          "object (JSON readers keep either)") from None  # fmt: skip
    except FileNotFoundError as exc:
        raise ReportError(f"{path}: baseline not found (write one: --update-baseline)") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: cannot read baseline: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise ReportError(f"{path}: baseline is not valid JSON: {exc}") from exc
    except RecursionError:  # the parser's ~1000 frames are noise
        raise ReportError(f"{path}: baseline is not valid JSON: nested too deeply") from None
    if not isinstance(doc, dict) or doc.get("format") != BASELINE_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ReportError(f"{path}: not a vo-eval baseline (format {got!r})")
    if isinstance(doc.get("version"), bool) or doc.get("version") != BASELINE_VERSION:
        raise ReportError(
            f"{path}: baseline version {doc.get('version')!r}, expected {BASELINE_VERSION}"
        )
    names = doc.get("metrics")
    if not isinstance(names, list) or not names:
        raise ReportError(f"{path}: 'metrics' must be a non-empty list, got {names!r}")
    metrics = []
    for name in names:
        if name not in METRIC_BY_NAME:
            raise ReportError(
                f"{path}: unknown metric {name!r} (known: {', '.join(METRIC_BY_NAME)})"
            )
        metrics.append(METRIC_BY_NAME[name])
    raw_rows = doc.get("rows")
    if not isinstance(raw_rows, list):
        raise ReportError(f"{path}: 'rows' must be a list, got {type(raw_rows).__name__}")
    rows: dict[tuple[str, str], dict[str, float]] = {}
    for i, row in enumerate(raw_rows):
        where = f"{path}: rows[{i}]"
        if not isinstance(row, dict):
            raise ReportError(f"{where} must be an object, got {row!r}")
        trial, method = row.get("trial"), row.get("method")
        if not isinstance(trial, str) or not isinstance(method, str):
            raise ReportError(f"{where} needs string 'trial' and 'method', got {row!r}")
        if (trial, method) in rows:
            raise ReportError(f"{where}: trial {trial!r} method {method!r} listed twice")
        unknown = sorted(set(row) - {"trial", "method", *(m.name for m in metrics)})
        if unknown:  # a misspelt metric would leave the real one unchecked
            raise ReportError(
                f"{where}: unknown key {unknown[0]!r} (the baseline's metrics: "
                f"{', '.join(m.name for m in metrics)})"
            )
        rows[(trial, method)] = {
            m.name: _number(row.get(m.name), m, f"{where}.{m.name}") for m in metrics
        }
    if not rows:
        raise ReportError(
            f"{path}: 'rows' is empty: a baseline with no trial × method passes everything "
            "(write one with --update-baseline from results that ran)"
        )
    return Baseline(path=path, metrics=tuple(metrics), rows=rows)


def baseline_document(results: Path, metrics: Sequence[Metric] = METRICS) -> dict[str, Any]:
    """The baseline JSON object for a results folder (no timestamps: reproducible)."""
    results = Path(results)
    got = read_metrics(results)
    rows, failed = got.rows, got.failed
    if failed:
        trial, why = next(iter(failed.items()))
        raise ReportError(
            f"{results / SUMMARY_CSV}: trial {trial!r} failed ({why}): a baseline is written "
            "from results where every trial ran"
        )
    if got.truncated:
        trial, method = min(got.truncated)
        raise ReportError(
            f"{results / SUMMARY_CSV}: trial {trial!r} ({method}) comes from a log cut short "
            "(truncated): a baseline is written from results of whole recordings"
        )
    if not rows:
        raise ReportError(f"{results / SUMMARY_CSV}: no trial × method ran: nothing to write")
    run = read_run_json(results)
    # No results path or time stamp: regenerating an unchanged baseline changes nothing.
    source: dict[str, Any] = {}
    for key in ("tool", "command"):
        if key in run:
            source[key] = run[key]
    return {
        "format": BASELINE_FORMAT,
        "version": BASELINE_VERSION,
        "source": source,
        "metrics": [m.name for m in metrics],
        "rows": [
            {
                "trial": trial,
                "method": method,
                **{
                    m.name: (None if math.isnan(v[m.name]) else v[m.name]) for m in metrics
                },
            }
            for (trial, method), v in rows.items()
        ],
    }


def _summary_inputs(results: Path) -> list[tuple[str, Path]]:
    """What ``check`` reads of a results folder: ``summary.csv`` and ``run.json``."""
    results = Path(results)
    found = [("RESULTS", results / SUMMARY_CSV)]
    if (results / RUN_JSON).exists():
        found.append(("RESULTS", results / RUN_JSON))
    return found


def check_command_io(
    results: Path,
    baseline: Path,
    tolerances: Path | None = None,
    junit: Path | None = None,
    summary: Path | None = None,
    update_baseline: bool = False,
    force: bool = False,
) -> None:
    """Refuse, before anything is read, a report or baseline that would overwrite what the
    check reads (:func:`vo_eval.paths.check_io`), or, without ``force``, a file already
    there: a report, or a baseline to update that is not a vo-eval baseline.

    Raises:
        InputError: an output that is, holds or lies inside an input, a file ``force``
            would replace, or an unusable input.
    """
    inputs = _summary_inputs(results)
    outputs = [Output(role, Path(p), replace=force)
               for role, p in (("--junit", junit), ("--summary", summary)) if p is not None]
    if update_baseline:
        outputs.append(Output("--baseline", Path(baseline)))
    elif os.path.lexists(baseline):  # a missing one: read_baseline says how to write one
        inputs.append(("--baseline", Path(baseline)))
    if tolerances is not None:
        inputs.append(("--tolerances", Path(tolerances)))
    step = os.environ.get("GITHUB_STEP_SUMMARY")
    if step:  # appended to (write_reports): never one of the inputs
        outputs.append(Output("$GITHUB_STEP_SUMMARY", Path(step)))
    check_io(inputs, outputs)
    if update_baseline and not force and os.path.lexists(baseline):
        try:  # updating one is what the flag is for; replacing another file is not
            read_baseline(Path(baseline))
        except ReportError as exc:
            why = str(exc).removeprefix(f"{baseline}: ")
            raise InputError(
                f"--baseline {baseline}: exists and is not a baseline to update ({why}); "
                "pass --force to replace it"
            ) from None


def write_baseline(results: Path, baseline: Path) -> Path:
    """Write ``baseline`` from the results folder's ``summary.csv`` (atomically).

    Raises:
        ReportError: the summary breaks the finite-value policy (so no value the baseline
            holds is inf or NaN), or the file cannot be written.
        InputError: ``baseline`` is the summary or ``run.json`` it is written from.
    """
    check_io(_summary_inputs(results), [Output("--baseline", Path(baseline))])
    doc = baseline_document(results)
    atomic_write_text(Path(baseline), json.dumps(doc, indent=2, allow_nan=False) + "\n")
    return Path(baseline)


# --------------------------------------------------------------------------- the check


def _fmt(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{x:.6g}"


def _message(metric: Metric, status: Status, base: float, value: float, limit: float) -> str:
    what = metric.describe()
    b0, b = metric.badness(base), metric.badness(value)
    return {
        Status.SKIPPED: f"{what}: n/a in baseline and results",
        Status.MISSING: f"{what}: n/a in results, baseline {_fmt(base)}",
        Status.CHANGED: (
            f"{what} changed: {_fmt(value)}, n/a in the baseline (update it on purpose)"
        ),
        Status.WORSE: f"{what} worse: {_fmt(b)} > limit {_fmt(limit)} (baseline {_fmt(b0)})",
        Status.BETTER: f"{what} better: {_fmt(b)} (baseline {_fmt(b0)})",
        Status.SAME: f"{what}: {_fmt(b)} within limit {_fmt(limit)}",
    }[status]


def check_results(results: Path, baseline: Path, tolerances: Path | None = None) -> CheckResult:
    """Check a results folder against a baseline (see the module docstring for the rules).

    Raises:
        ReportError: the summary, the baseline or the tolerance file is unusable.
    """
    results, baseline = Path(results), Path(baseline)
    base = read_baseline(baseline)
    tols = read_tolerances(tolerances)
    got = read_metrics(results)
    rows, failed = got.rows, got.failed
    cases: list[Case] = []
    nan = math.nan
    for trial, why in failed.items():
        # A failed trial the baseline has, with no rows in the results, is said below for
        # each of its rows; one with rows beside its failure would not be.
        in_base = any(t == trial for t, _ in base.rows)
        if not in_base or any(t == trial for t, _ in rows):
            cases.append(Case(trial, FAILED, base.metrics[0], nan, nan, nan, Status.MISSING,
                              f"the trial failed ({why})"))  # fmt: skip
    for trial, method in sorted(got.truncated):  # numbers of part of a log, passing or not
        cases.append(Case(trial, method, base.metrics[0], nan, nan, nan, Status.MISSING,
                          "the trial's log was cut short (truncated): its numbers cover only "
                          "the part that was read"))  # fmt: skip
    for key in dict.fromkeys([*base.rows, *rows]):
        trial, method = key
        for metric in base.metrics:
            if key not in rows:
                b = base.rows[key][metric.name]
                gone = (f"the trial failed ({failed[trial]})" if trial in failed else
                        "trial × method not in the results")  # fmt: skip
                cases.append(
                    Case(trial, method, metric, b, nan, nan, Status.MISSING,
                         f"{metric.describe()}: {gone} (baseline {_fmt(b)})")
                )
                continue
            value = rows[key][metric.name]
            if key not in base.rows:
                cases.append(
                    Case(trial, method, metric, nan, value, nan, Status.NEW,
                         f"{metric.describe()}: {_fmt(value)}, trial × method not in baseline")
                )
                continue
            b = base.rows[key][metric.name]
            status, limit = judge(metric, b, value, tols.of(metric.name))
            message = _message(metric, status, b, value, limit)
            cases.append(Case(trial, method, metric, b, value, limit, status, message))
    return CheckResult(results=results, baseline=baseline, tolerances=tols, cases=cases)


# --------------------------------------------------------------------------- reports


def console_lines(result: CheckResult) -> list[str]:
    """What the CLI prints: one line per failure and per improvement, then a verdict."""
    lines = [
        f"{c.status.value.upper()}: {c.trial} / {c.method} / {c.message}"
        for c in result.cases
        if c.status.failed or c.status is Status.BETTER
    ]
    lines.append(verdict(result))
    return lines


def counts(result: CheckResult) -> str:
    """How many checks there were and how they came out, e.g. ``24 checks: 11 worse or
    missing (1 changed from n/a), 2 better, 0 new, 2 n/a``."""
    n_fail, n_changed = len(result.failures), result.count(Status.CHANGED)
    return (
        f"{len(result.cases)} checks: {n_fail} worse or missing"
        + (f" ({n_changed} changed from n/a)" if n_changed else "")
        + ", "
        f"{result.count(Status.BETTER)} better, {result.count(Status.NEW)} new, "
        f"{result.count(Status.SKIPPED)} n/a"
    )


def verdict(result: CheckResult) -> str:
    """One line: pass/fail, the counts, the baseline and tolerances."""
    head = "check passed" if result.ok else "check FAILED"
    where = f"baseline {result.baseline}, tolerances {result.tolerances.source}"
    return f"{head}: {counts(result)} ({where})"


_XML_FORBIDDEN = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f]")


def junit_xml(result: CheckResult) -> str:
    """JUnit XML: one ``testcase`` per trial × method × metric, class ``<trial>.<method>``."""
    n_fail = len(result.failures)
    n_skip = result.count(Status.SKIPPED)
    attrs = {
        "name": "vo-eval check",
        "tests": str(len(result.cases)),
        "failures": str(n_fail),
        "errors": "0",
        "skipped": str(n_skip),
        "time": "0",
    }
    suites = ET.Element("testsuites", attrs)
    suite = ET.SubElement(suites, "testsuite", attrs)
    props = ET.SubElement(suite, "properties")
    for name, value in (
        ("results", str(result.results)),
        ("baseline", str(result.baseline)),
        ("tolerances", result.tolerances.source),
    ):
        ET.SubElement(props, "property", {"name": name, "value": value})
    for c in result.cases:
        case = ET.SubElement(
            suite,
            "testcase",
            {"classname": f"{c.trial}.{c.method}", "name": c.metric.name, "time": "0"},
        )
        detail = (
            f"baseline={_fmt(c.baseline)} value={_fmt(c.value)} limit={_fmt(c.limit)} "
            f"({c.metric.describe()}, {c.metric.unit})"
        )
        if c.status.failed:
            failure = ET.SubElement(
                case, "failure", {"message": c.message, "type": c.status.value}
            )
            failure.text = detail
        elif c.status is Status.SKIPPED:
            ET.SubElement(case, "skipped", {"message": c.message})
        else:
            out = ET.SubElement(case, "system-out")
            out.text = f"{c.status.value}: {detail}"
    ET.indent(suites)
    text = ET.tostring(suites, "unicode")
    # XML 1.0 has no control characters but tab and newlines, not even escaped: a folder
    # name may hold them (ElementTree writes them as they are, and no parser reads that).
    text = _XML_FORBIDDEN.sub(lambda m: f"\\x{ord(m.group()):02x}", text)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + text + "\n"


def summary_markdown(result: CheckResult) -> str:
    """A Markdown report for a CI job summary."""
    icon = "✅" if result.ok else "❌"
    lines = [
        f"## {icon} vo-eval check: {'passed' if result.ok else 'FAILED'}",
        "",
        f"Results `{result.results}` against baseline `{result.baseline}`, "
        f"tolerances `{result.tolerances.source}`.",
        "",
        counts(result) + ".",
        "",
    ]
    head = "| trial | method | metric | baseline | now | limit | status |"
    rule = "|---|---|---|---:|---:|---:|---|"

    def row(c: Case) -> str:
        return (
            f"| {c.trial} | {c.method} | {c.metric.describe()} ({c.metric.unit}) | "
            f"{_fmt(c.baseline)} | {_fmt(c.value)} | {_fmt(c.limit)} | {c.status.value} |"
        )

    if result.failures:
        lines += ["### Worse or missing", "", head, rule, *map(row, result.failures), ""]
    better = [c for c in result.cases if c.status is Status.BETTER]
    if better:
        lines += [
            "### Better than the baseline by more than the tolerance",
            "",
            "Consider `--update-baseline` to tighten the gate.",
            "",
            head,
            rule,
            *map(row, better),
            "",
        ]
    lines += ["<details><summary>All checks</summary>", "", head, rule]
    lines += [row(c) for c in result.cases]
    lines += ["", "</details>"]
    return "\n".join(lines) + "\n"


def write_reports(
    result: CheckResult, junit: Path | None = None, summary: Path | None = None
) -> list[Path]:
    """Write the JUnit XML and the Markdown summary where asked.

    The summary is also appended to ``$GITHUB_STEP_SUMMARY`` when that is set
    (GitHub Actions collects every step's appended Markdown).
    """
    written: list[Path] = []
    if junit is not None:
        atomic_write_text(Path(junit), junit_xml(result))
        written.append(Path(junit))
    text = summary_markdown(result)
    if summary is not None:
        atomic_write_text(Path(summary), text)
        written.append(Path(summary))
    step = os.environ.get("GITHUB_STEP_SUMMARY")
    if step:
        try:
            with open(step, "a", encoding="utf-8") as fh:
                fh.write(text)
        except OSError as exc:
            raise ReportError(f"{step}: cannot append the job summary: {exc}") from exc
        written.append(Path(step))
    return written


__all__ = [
    "BASELINE_FORMAT",
    "Baseline",
    "Case",
    "CheckResult",
    "Tolerances",
    "baseline_document",
    "check_results",
    "console_lines",
    "counts",
    "junit_xml",
    "read_baseline",
    "read_tolerances",
    "summary_markdown",
    "verdict",
    "write_baseline",
    "write_reports",
]
