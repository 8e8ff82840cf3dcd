"""`vo-eval check`: the CI gate's verdicts, exit codes, JUnit XML and Markdown summary."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from click.testing import CliRunner, Result
from test_report_synthetic import METHODS, TRIALS, make_results
from vo_eval.cli import main

from vo_eval.errors import ReportError
from vo_eval.io.summary import read_summary_csv, summary_rows, write_summary_csv
from vo_eval.report.check import check_results, read_tolerances, write_baseline
from vo_eval.report.metrics import METRICS, Status

N_CASES = len(TRIALS) * len(METHODS) * len(METRICS)


def _run(*args: str) -> Result:
    return CliRunner().invoke(main, ["check", *args])


def _edit(root: Path, trial: str, method: str, **values: object) -> None:
    rows = summary_rows(read_summary_csv(root / "summary.csv"))
    for row in rows:
        if row["trial"] == trial and row["method"] == method:
            row.update(values)
    write_summary_csv(root / "summary.csv", rows)


def _drop(root: Path, trial: str, method: str) -> None:
    rows = summary_rows(read_summary_csv(root / "summary.csv"))
    rows = [r for r in rows if (r["trial"], r["method"]) != (trial, method)]
    write_summary_csv(root / "summary.csv", rows)


@pytest.fixture
def setup(tmp_path: Path) -> tuple[Path, Path]:
    root = make_results(tmp_path / "res")
    baseline = tmp_path / "baseline.json"
    result = _run(str(root), "--baseline", str(baseline), "--update-baseline")
    assert result.exit_code == 0, result.output
    return root, baseline


def _value(root: Path, trial: str, method: str, column: str) -> float:
    df = read_summary_csv(root / "summary.csv")
    row = df[(df["trial"] == trial) & (df["method"] == method)].iloc[0]
    return float(row[column])


def test_equal_results_pass(setup: tuple[Path, Path], tmp_path: Path) -> None:
    root, baseline = setup
    before = baseline.read_bytes()
    junit = tmp_path / "junit.xml"
    result = _run(str(root), "--baseline", str(baseline), "--junit", str(junit))
    assert result.exit_code == 0, result.output
    assert "check passed" in result.output
    assert baseline.read_bytes() == before  # only --update-baseline writes it
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite is not None and suite.get("failures") == "0"


def test_worse_fails_and_names_the_metric(setup: tuple[Path, Path]) -> None:
    root, baseline = setup
    ate = _value(root, "trial_01", "error_weighted", "ate_rmse_m")
    _edit(root, "trial_01", "error_weighted", ate_rmse_m=ate * 1.5)
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 1
    assert "WORSE: trial_01 / error_weighted / ate_rmse_m worse" in result.output
    assert "1 worse or missing" in result.output


def test_percent_errors_are_judged_by_magnitude(setup: tuple[Path, Path]) -> None:
    root, baseline = setup
    pct = _value(root, "trial_01", "unweighted", "distance_error_pct")
    _edit(root, "trial_01", "unweighted", distance_error_pct=-pct)  # same |error|: not worse
    assert _run(str(root), "--baseline", str(baseline)).exit_code == 0
    _edit(root, "trial_01", "unweighted", distance_error_pct=-1.2 * pct)
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 1 and "|distance_error_pct| worse" in result.output


def test_tolerances_absolute_and_relative(setup: tuple[Path, Path], tmp_path: Path) -> None:
    root, baseline = setup
    ate = _value(root, "trial_02", "unweighted", "ate_rmse_m")
    _edit(root, "trial_02", "unweighted", ate_rmse_m=ate * 1.08)
    tol = tmp_path / "tol.toml"
    tol.write_text("[metrics.ate_rmse_m]\nrel = 0.10\n")
    assert _run(str(root), "-b", str(baseline), "-t", str(tol)).exit_code == 0
    tol.write_text("[metrics.ate_rmse_m]\nrel = 0.05\n")
    assert _run(str(root), "-b", str(baseline), "-t", str(tol)).exit_code == 1
    tol.write_text(f"[default]\nabs = {ate * 0.09!r}\n")
    assert _run(str(root), "-b", str(baseline), "-t", str(tol)).exit_code == 0


def test_improvement_passes_and_is_reported(setup: tuple[Path, Path]) -> None:
    root, baseline = setup
    _edit(root, "trial_01", "unweighted", ate_rmse_m=0.0)
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 0
    assert "BETTER: trial_01 / unweighted / ate_rmse_m better" in result.output


def test_nan_rules(setup: tuple[Path, Path]) -> None:
    root, baseline = setup
    # trial_02's heading percentages are n/a in both: skipped, not failed.
    res = check_results(root, baseline)
    skipped = [c for c in res.cases if c.status is Status.SKIPPED]
    assert {(c.trial, c.metric.name) for c in skipped} == {("trial_02", "heading_error_pct")}
    # A value that disappears fails, and so does one that appears: n/a equals only n/a.
    _edit(root, "trial_01", "unweighted", rpe_rot_deg_s=math.nan)
    _edit(root, "trial_02", "unweighted", heading_error_pct=1.0)
    res = check_results(root, baseline)
    by = {(c.trial, c.method, c.metric.name): c.status for c in res.cases}
    assert by[("trial_01", "unweighted", "rpe_rot_deg_s")] is Status.MISSING
    assert by[("trial_02", "unweighted", "heading_error_pct")] is Status.CHANGED
    assert not res.ok


def test_missing_trial_fails(setup: tuple[Path, Path]) -> None:
    root, baseline = setup
    _drop(root, "trial_02", "inverse_variance")
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 1
    assert "MISSING: trial_02 / inverse_variance" in result.output


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("{not json", "not valid JSON"),
        ('{"format": "other"}', "not a vo-eval baseline"),
        ('{"format": "vo-eval-baseline", "version": 9}', "version 9"),
        (
            '{"format": "vo-eval-baseline", "version": 1, "metrics": ["speed"], "rows": []}',
            "unknown metric 'speed'",
        ),
        (
            '{"format": "vo-eval-baseline", "version": 1, "metrics": ["ate_rmse_m"], '
            '"rows": [{"trial": "t", "method": "m", "ate_rmse_m": "big"}]}',
            "must be a finite number",
        ),
    ],
)
def test_corrupt_baseline_exits_2_with_one_line(
    setup: tuple[Path, Path], content: str, needle: str
) -> None:
    root, baseline = setup
    baseline.write_text(content)
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 2
    assert result.output.count("\n") == 1
    assert result.output.startswith("vo-eval: error: ") and needle in result.output
    assert str(baseline) in result.output


def test_missing_baseline_and_bad_results_exit_2(setup: tuple[Path, Path], tmp_path: Path) -> None:
    root, _ = setup
    result = _run(str(root), "--baseline", str(tmp_path / "none.json"))
    assert result.exit_code == 2 and "baseline not found" in result.output
    (root / "summary.csv").write_text("trial,method\nx,y\n")
    result = _run(str(root), "--baseline", str(tmp_path / "none.json"), "--update-baseline")
    assert result.exit_code == 2 and "missing column(s)" in result.output


@pytest.mark.parametrize(
    ("toml", "needle"),
    [
        ("[metrics.speed]\nabs = 1\n", "unknown metric 'speed'"),
        ("[default]\nabs = -1\n", "must be >= 0"),
        ("[default]\nabsolute = 1\n", "unknown key 'absolute'"),
        ("[default\n", "invalid TOML"),
    ],
)
def test_bad_tolerances(tmp_path: Path, toml: str, needle: str) -> None:
    path = tmp_path / "tol.toml"
    path.write_text(toml)
    with pytest.raises(ReportError, match=needle):
        read_tolerances(path)


def test_junit_xml_structure(setup: tuple[Path, Path], tmp_path: Path) -> None:
    root, baseline = setup
    ate = _value(root, "trial_01", "unweighted", "ate_rmse_m")
    _edit(root, "trial_01", "unweighted", ate_rmse_m=2 * ate)
    junit = tmp_path / "out" / "junit.xml"
    assert _run(str(root), "-b", str(baseline), "--junit", str(junit)).exit_code == 1
    tree = ET.parse(junit)
    top = tree.getroot()
    assert top.tag == "testsuites"
    suites = top.findall("testsuite")
    assert len(suites) == 1
    suite = suites[0]
    cases = suite.findall("testcase")
    assert len(cases) == N_CASES == int(suite.get("tests", "0"))
    assert {(c.get("classname"), c.get("name")) for c in cases} == {
        (f"{t}.{m}", metric.name) for t in TRIALS for m in METHODS for metric in METRICS
    }
    failed = [c for c in cases if c.find("failure") is not None]
    assert [(c.get("classname"), c.get("name")) for c in failed] == [
        ("trial_01.unweighted", "ate_rmse_m")
    ]
    assert suite.get("failures") == "1"
    skipped = [c for c in cases if c.find("skipped") is not None]
    assert int(suite.get("skipped", "0")) == len(skipped)
    failure = failed[0].find("failure")
    assert failure is not None and "ate_rmse_m worse" in failure.get("message", "")


def test_markdown_summary_and_github_step_summary(
    setup: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root, baseline = setup
    step = tmp_path / "step.md"
    step.write_text("previous step\n")
    monkeypatch.setenv("GITHUB_STEP_SUMMARY", str(step))
    ate = _value(root, "trial_02", "error_weighted", "ate_rmse_m")
    _edit(root, "trial_02", "error_weighted", ate_rmse_m=3 * ate)
    summary = tmp_path / "summary.md"
    assert _run(str(root), "-b", str(baseline), "--summary", str(summary)).exit_code == 1
    text = summary.read_text()
    assert text.startswith("## ❌ vo-eval check: FAILED")
    assert "| trial_02 | error_weighted | ate_rmse_m (m) |" in text
    assert step.read_text() == "previous step\n" + text  # appended, not replaced


def test_baseline_file_is_reproducible(setup: tuple[Path, Path], tmp_path: Path) -> None:
    root, baseline = setup
    again = write_baseline(root, tmp_path / "again.json")
    doc = json.loads(again.read_text())
    assert doc["format"] == "vo-eval-baseline" and len(doc["rows"]) == 6
    assert doc["rows"][3]["heading_error_pct"] is None
    assert json.loads(baseline.read_text())["rows"] == doc["rows"]


def test_a_method_the_baseline_lacks_is_new_not_a_failure(
    setup: tuple[Path, Path]
) -> None:
    """A wheel_odometry or --estimate row the baseline has never seen passes as new."""
    root, baseline = setup
    rows = summary_rows(read_summary_csv(root / "summary.csv"))
    extra = {**rows[0], "method": "wheel_odometry", "prior": "", "mean_matches": None,
             "fallback_frames": None, "weight_fallback_frames": None,
             "fallback_fraction": None, "distance_bound_pct": None, "heading_bound_pct": None,
             "within_distance_bound": None, "within_heading_bound": None}
    write_summary_csv(root / "summary.csv", [*rows, extra])
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 0, result.output
    res = check_results(root, baseline)
    new = {(c.trial, c.method) for c in res.cases if c.status is Status.NEW}
    assert new == {(rows[0]["trial"], "wheel_odometry")}


def test_vo_only_columns_are_required_in_paper_rows_only(
    setup: tuple[Path, Path]
) -> None:
    root, _ = setup
    rows = summary_rows(read_summary_csv(root / "summary.csv"))
    rows[0]["mean_matches"] = None
    write_summary_csv(root / "summary.csv", rows)
    with pytest.raises(ReportError, match="'mean_matches': a value is required in a row of a "
                                          "paper method"):
        read_summary_csv(root / "summary.csv")


def _fail_trial(root: Path, trial: str, why: str) -> None:
    """``trial``'s rows replaced by the placeholder row ``run`` writes when it fails."""
    from vo_eval.schema import failed_row

    rows = [r for r in summary_rows(read_summary_csv(root / "summary.csv")) if r["trial"] != trial]
    rows.append({**dict.fromkeys(rows[0]), **failed_row(trial, why)})
    write_summary_csv(root / "summary.csv", rows)


def test_a_failed_trial_fails_the_gate_and_no_baseline_is_written_from_it(
    setup: tuple[Path, Path], tmp_path: Path
) -> None:
    """A failed trial used to be invisible: the gate passed, and --update-baseline wrote a
    baseline without it, after which anything passed."""
    root, baseline = setup
    _fail_trial(root, "trial_01", "x.png: PNG 'IDAT' chunk fails its CRC")
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 1, result.output
    assert "the trial failed (x.png: PNG 'IDAT' chunk fails its CRC)" in result.output
    # ... also when the baseline never had the trial
    other = make_results(tmp_path / "other")
    _fail_trial(other, "trial_02", "cut")
    fresh = tmp_path / "fresh.json"
    assert _run(str(make_results(tmp_path / "b")), "-b", str(fresh), "--update-baseline") \
        .exit_code == 0
    result = _run(str(other), "--baseline", str(fresh))
    assert result.exit_code == 1 and "trial_02" in result.output and "failed (cut)" in \
        result.output, result.output
    written = tmp_path / "from_failed.json"
    result = _run(str(root), "--baseline", str(written), "--update-baseline")
    assert result.exit_code == 2 and not written.exists()
    assert "trial 'trial_01' failed (x.png: PNG 'IDAT' chunk fails its CRC): a baseline is " \
        "written from results where every trial ran" in result.output


def test_a_failed_row_beside_the_trials_own_rows_fails_the_gate(
    setup: tuple[Path, Path],
) -> None:
    """Every baseline row present, plus a failed row for the same trial (an edited or
    merged summary): the gate passed it."""
    from vo_eval.schema import failed_row

    root, baseline = setup
    rows = summary_rows(read_summary_csv(root / "summary.csv"))
    rows.append({**dict.fromkeys(rows[0]), **failed_row("trial_01", "boom")})
    write_summary_csv(root / "summary.csv", rows)
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 1, result.output
    assert "trial_01" in result.output and "the trial failed (boom)" in result.output


def test_rows_of_a_log_cut_short_fail_the_gate_and_write_no_baseline(
    setup: tuple[Path, Path], tmp_path: Path
) -> None:
    """Numbers over the part of a log that was read passed the gate without a word."""
    root, baseline = setup
    _edit(root, "trial_01", "unweighted", truncated=True)
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 1, result.output
    assert "the trial's log was cut short (truncated)" in result.output
    written = tmp_path / "from_cut.json"
    result = _run(str(root), "--baseline", str(written), "--update-baseline")
    assert result.exit_code == 2 and not written.exists()
    assert "comes from a log cut short (truncated)" in result.output


def test_a_huge_integer_in_a_baseline_is_named_in_a_short_line(setup: tuple[Path, Path]) -> None:
    root, baseline = setup
    text = baseline.read_text()
    at = text.index('"ate_rmse_m": ') + len('"ate_rmse_m": ')
    baseline.write_text(text[:at] + "9" * 400 + text[text.index(",", at):])
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 2, result.output
    assert "got an integer of 400 digits" in result.output and len(result.output) < 300


def test_a_baseline_naming_a_key_twice_is_refused(setup: tuple[Path, Path]) -> None:
    """json.load keeps the last of two equal keys: one pasted line could loosen the gate."""
    root, baseline = setup
    text = baseline.read_text()
    key = '"ate_rmse_m": '
    at = text.index(key)
    end = text.index(",", at)
    baseline.write_text(text[:end] + ', "ate_rmse_m": 1000' + text[end:])
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 2, result.output
    assert "baseline is ambiguous: key 'ate_rmse_m' appears twice" in result.output


def test_a_baseline_without_rows_or_with_huge_numbers_is_refused(
    setup: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root, baseline = setup
    doc = json.loads(baseline.read_text())
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({**doc, "rows": []}))
    result = _run(str(root), "--baseline", str(empty))
    assert result.exit_code == 2 and "'rows' is empty: a baseline with no trial × method " \
        "passes everything" in result.output
    huge = tmp_path / "huge.json"
    doc["rows"][0]["ate_rmse_m"] = 10**400  # json writes the int whole; float() overflows
    huge.write_text(json.dumps(doc))
    result = _run(str(root), "--baseline", str(huge))
    assert result.exit_code == 2 and "must be a finite number" in result.output, result.output
    tol = tmp_path / "t.toml"
    tol.write_text("[default]\nabs = 1" + "0" * 400 + "\n")
    result = _run(str(root), "--baseline", str(baseline), "--tolerances", str(tol))
    assert result.exit_code == 2 and "default.abs must be a finite number" in result.output
    # the job summary is appended to: never to an input
    monkeypatch.setenv("GITHUB_STEP_SUMMARY", str(baseline))
    before = baseline.read_bytes()
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 2 and "$GITHUB_STEP_SUMMARY" in result.output
    assert baseline.read_bytes() == before
    # a header-only summary writes no baseline
    (tmp_path / "h").mkdir()
    (tmp_path / "h" / "summary.csv").write_text((root / "summary.csv").read_text().splitlines()[0]
                                                + "\n")  # fmt: skip
    monkeypatch.delenv("GITHUB_STEP_SUMMARY")
    result = _run(str(tmp_path / "h"), "-b", str(tmp_path / "e.json"), "--update-baseline")
    assert result.exit_code == 2 and "no trial × method ran: nothing to write" in result.output


def test_a_bug_exits_3_not_1(setup: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    """An exception vo-eval did not mean to raise keeps its traceback but exits 3: exit 1
    is check's "worse", which CI would read as a regression."""
    from vo_eval.report import check

    root, baseline = setup

    def broken(*args: object, **kwargs: object) -> None:
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(check, "check_results", broken)
    result = _run(str(root), "--baseline", str(baseline))
    assert result.exit_code == 3
    assert "Traceback" in result.output and "vo-eval: internal error (a bug" in result.output
    assert "ZeroDivisionError: boom" in result.output


def test_a_baseline_rows_keys_and_odd_summary_cells(
    setup: tuple[Path, Path], tmp_path: Path
) -> None:
    """A misspelt metric in a baseline row left the real one unchecked; "version": true
    read as 1; full-width or Arabic-Indic digits and padded cells are numbers to float();
    a BOM hid the header; a trailing blank line was a ragged row; the JUnit XML of a trial
    named with a control character was not XML."""
    root, baseline = setup
    doc = json.loads(baseline.read_text())
    typo = tmp_path / "typo.json"
    typo.write_text(json.dumps({**doc, "rows": [{**doc["rows"][0], "ATE_rmse_m": 9.0},
                                                *doc["rows"][1:]]}))  # fmt: skip
    result = _run(str(root), "--baseline", str(typo))
    assert result.exit_code == 2 and "unknown key 'ATE_rmse_m'" in result.output
    (tmp_path / "v.json").write_text(json.dumps({**doc, "version": True}))
    assert _run(str(root), "--baseline", str(tmp_path / "v.json")).exit_code == 2
    csv_text = (root / "summary.csv").read_text()
    assert _run(str(root), "--baseline", str(baseline)).exit_code == 0
    (root / "summary.csv").write_text("\ufeff" + csv_text + "\n\n")  # a BOM, blank lines
    assert _run(str(root), "--baseline", str(baseline)).exit_code == 0
    ate = _value(root, "trial_01", "error_weighted", "ate_rmse_m")
    for cell in ("\u0660", "\uff10.\uff10\uff11", f" {ate}"):
        (root / "summary.csv").write_text(csv_text)
        _edit(root, "trial_01", "error_weighted", ate_rmse_m="PLACEHOLDER")
        text = (root / "summary.csv").read_text().replace("PLACEHOLDER", cell)
        (root / "summary.csv").write_text(text)
        result = _run(str(root), "--baseline", str(baseline))
        assert result.exit_code == 2 and "expected a number" in result.output, (cell, result.output)
    (root / "summary.csv").write_text(csv_text.replace("trial_01", "trial\x01one"))
    junit = tmp_path / "j.xml"
    _run(str(root), "--baseline", str(baseline), "--junit", str(junit))
    assert ET.parse(junit).getroot() is not None and "trial\\x01one" in junit.read_text()
