"""The results schema (``vo_eval/schema.py``): what it derives, that the writers follow
it, that compare and check share its verdict, and that docs/ARCHITECTURE.md lists its
columns as they are.

The column lists in docs/ARCHITECTURE.md are generated from the schema; after changing
a column, rewrite them with

    .venv/bin/python tests/test_schema.py --write-docs
"""

from __future__ import annotations

import csv
import dataclasses
import math
import sys
from pathlib import Path

import pytest

from vo_eval.report.metrics import METRICS, Status, Tolerance, judge
from vo_eval.schema import (
    COLUMNS,
    FAILED,
    FRAMES_COLUMNS,
    FRAMES_METHOD_COLUMNS,
    REQUIRED_COLUMNS,
    SERIES_COLUMNS,
    SERIES_GT_COLUMNS,
    SERIES_METHOD_COLUMNS,
    SUMMARY_COLUMNS,
    WHEEL_ODOMETRY,
    Column,
    Goal,
    SummaryRow,
    failed_row,
    frames_header,
    method_column,
    methods_with,
    ordered_methods,
    series_header,
)

DOC = Path(__file__).resolve().parents[1] / "docs" / "ARCHITECTURE.md"
BEGIN = "<!-- BEGIN columns: generated from vo_eval/schema.py (tests/test_schema.py) -->"
END = "<!-- END columns -->"


def _names(columns: tuple[str, ...]) -> str:
    return ", ".join(columns)


def _per(columns: tuple[str, ...]) -> str:
    return ", ".join(method_column(c, "<m>") for c in columns)


def _yes(flag: bool) -> str:
    return "yes" if flag else ""


def _empty(c: Column) -> str:
    return "yes" if c.nullable else "not paper" if c.vo_only else ""


_BETTER = {Goal.SMALLER_MAGNITUDE: "smaller \\|value\\|", Goal.LOWER: "lower", None: ""}


def docs_columns() -> str:
    """The column lists of docs/ARCHITECTURE.md, from the schema (between the markers)."""
    lines = [
        f"`frames.csv`, per frame: `{_names(FRAMES_COLUMNS)}`, then per method `<m>`: "
        f"`{_per(FRAMES_METHOD_COLUMNS)}`.",
        "",
        f"`series.csv`, per evaluated frame: `{_names(SERIES_COLUMNS)}`, then per method "
        f"`<m>`: `{_per(SERIES_METHOD_COLUMNS)}`, then `{_names(SERIES_GT_COLUMNS)}`.",
        "",
        "`summary.csv`, one row per trial × method, in this order (columns a writer adds "
        "follow); *required*: every summary.csv has it; *empty*: a trial's row may leave it "
        "empty (*not paper*: empty in a row that is not a paper method's, wheel odometry "
        "or an estimate, required in the others); *≥ 0*: a magnitude; *better*: the "
        "metrics `compare` and `check` judge.",
        "",
        "| # | column | type | unit | required | empty | ≥ 0 | better |",
        "|---:|---|---|---|---|---|---|---|",
    ]
    for i, c in enumerate(COLUMNS.values(), start=1):
        lines.append(
            f"| {i} | `{c.name}` | {c.kind.__name__} | {c.unit} | {_yes(c.required)} | "
            f"{_empty(c)} | {_yes(c.non_negative)} | {_BETTER[c.goal]} |"
        )
    return "\n".join([BEGIN, *lines, END])


def _doc_block(text: str) -> str:
    start, end = text.index(BEGIN), text.index(END) + len(END)
    return text[start:end]


def test_the_architecture_lists_the_schema_columns_in_order() -> None:
    assert _doc_block(DOC.read_text(encoding="utf-8")) == docs_columns(), (
        "docs/ARCHITECTURE.md disagrees with vo_eval/schema.py: "
        "python tests/test_schema.py --write-docs"
    )
    table = [ln for ln in _doc_block(DOC.read_text()).splitlines() if ln.startswith("| ")][1:]
    assert [ln.split("`")[1] for ln in table] == list(SUMMARY_COLUMNS)


def test_summary_row_fields_are_the_columns_and_their_parse_types() -> None:
    fields = dataclasses.fields(SummaryRow)
    assert tuple(f.name for f in fields) == SUMMARY_COLUMNS
    assert len(SUMMARY_COLUMNS) == 38 and SUMMARY_COLUMNS[-1] == "notes"
    assert REQUIRED_COLUMNS == SUMMARY_COLUMNS[:19]  # the first summary.csv's columns
    kinds = {c.name: c.kind for c in COLUMNS.values()}
    assert kinds["frames"] is int and kinds["ate_rmse_m"] is float
    assert kinds["within_distance_bound"] is bool and kinds["trial"] is str  # `bool | None`
    assert COLUMNS["rpe_rot_deg_s"].unit == "deg/s" and COLUMNS["rpe_rot_deg_s"].nullable
    assert not COLUMNS["ate_rmse_m"].nullable and COLUMNS["ate_rmse_m"].non_negative
    # Signed quantities may be negative.
    for name in ("distance_error_pct", "heading_error_pct", "drift_pct", "distance_r2"):
        assert not COLUMNS[name].non_negative, name


def test_the_judged_metrics_are_the_schema_columns_with_a_goal() -> None:
    assert [(m.name, m.goal, m.unit) for m in METRICS] == [
        ("distance_error_pct", Goal.SMALLER_MAGNITUDE, "%"),
        ("heading_error_pct", Goal.SMALLER_MAGNITUDE, "%"),
        ("ate_rmse_m", Goal.LOWER, "m"),
        ("rpe_trans_m_s", Goal.LOWER, "m/s"),
        ("rpe_rot_deg_s", Goal.LOWER, "deg/s"),
        ("drift_pct", Goal.SMALLER_MAGNITUDE, "%"),
    ]


def test_the_one_verdict_by_hand() -> None:
    """|−3| % is worse than a baseline 2 % with tolerance 0.5 + 10 % (limit 2.7), better
    than 4 %; ATE 1.05 m is the same as 1 m within rel 0.1."""
    err, ate = METRICS[0], METRICS[2]
    assert judge(err, 2.0, -3.0, Tolerance(0.5, 0.1)) == (Status.WORSE, pytest.approx(2.7))
    assert judge(err, 4.0, -3.0)[0] is Status.BETTER
    assert judge(ate, 1.0, 1.05, Tolerance(rel=0.1))[0] is Status.SAME
    assert judge(ate, 1.0, 1.0 + 1e-12)[0] is Status.SAME  # float noise, no tolerance
    assert judge(ate, 1.0, 1.0 + 1e-6)[0] is Status.WORSE
    nan = math.nan
    assert judge(ate, nan, nan)[0] is Status.SKIPPED
    assert judge(ate, 1.0, nan)[0] is Status.MISSING
    assert judge(ate, nan, 1.0)[0] is Status.CHANGED


def test_names_of_per_method_columns() -> None:
    assert method_column("L_m", "unweighted") == "L_m_unweighted"
    cols = ["stamp_ns", "vo_x_m_inverse_variance", "vo_x_m_unweighted", "vo_y_m_unweighted"]
    assert methods_with(cols, "vo_x_m") == ["inverse_variance", "unweighted"]  # as written
    assert ordered_methods(["mine", "inverse_variance", FAILED, "unweighted", "mine"]) == [
        "unweighted", "inverse_variance", "mine",
    ]
    # Other sources after the paper's methods: wheel odometry, the OpenCV baseline, then
    # any other name (an external estimate) as it comes.
    assert ordered_methods(
        ["orb_slam", "opencv_rgbd", "error_weighted", "wheel_odometry", "aaa", "unweighted"]
    ) == ["unweighted", "error_weighted", "wheel_odometry", "opencv_rgbd", "orb_slam", "aaa"]
    assert failed_row("t", "boom") == {
        "trial": "t", "method": FAILED, "notes": "error: boom", "run_label": "",
    }


def test_a_run_writes_exactly_the_schema_columns() -> None:
    """The golden run's files (tests/golden) have the headers the schema gives."""
    golden = Path(__file__).resolve().parent / "golden"
    methods = ["unweighted", "error_weighted", "inverse_variance"]

    def header(name: str) -> list[str]:
        with open(golden / name, newline="", encoding="utf-8") as fh:
            return next(csv.reader(fh))

    assert header("summary.csv") == list(SUMMARY_COLUMNS)
    assert header("sim.frames.csv") == frames_header(methods)  # the VO's record only
    # The simulated trial has wheel odometry: its row's series follow the paper's.
    assert header("sim.series.csv") == series_header([*methods, WHEEL_ODOMETRY])
    assert header("sample.series.csv") == series_header(methods)  # no wheel odometry


def test_other_sources_order_after_the_paper_methods() -> None:
    """The paper's methods in its order, then wheel odometry, then estimates as given."""
    got = ordered_methods(["orb", WHEEL_ODOMETRY, "error_weighted", "vins", "unweighted"])
    assert got == ["unweighted", "error_weighted", WHEEL_ODOMETRY, "orb", "vins"]


def write_docs() -> None:
    text = DOC.read_text(encoding="utf-8")
    DOC.write_text(text.replace(_doc_block(text), docs_columns()), encoding="utf-8")
    print(f"rewrote the column lists of {DOC}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--write-docs"]:
        sys.exit(f"usage: {sys.argv[0]} --write-docs")
    write_docs()
