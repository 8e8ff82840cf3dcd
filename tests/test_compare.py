"""`vo-eval compare`: per trial × method differences and which run is better."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_report_synthetic import METHODS, TRIALS, make_results
from vo_eval.cli import main

from vo_eval.errors import ReportError
from vo_eval.io.summary import read_summary_csv, summary_rows, write_summary_csv
from vo_eval.report.compare import compare_runs, write_comparison
from vo_eval.report.metrics import METRICS


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("cmp")
    a = make_results(base / "a", seed=0)
    b = make_results(base / "b", seed=0)
    rows = summary_rows(read_summary_csv(b / "summary.csv"))
    for row in rows:
        if row["trial"] == "trial_01" and row["method"] == "unweighted":
            row["ate_rmse_m"] = 0.5 * float(row["ate_rmse_m"])  # type: ignore[arg-type]
            row["distance_error_pct"] = -2.0 * float(row["distance_error_pct"])  # type: ignore[arg-type]
    rows = [r for r in rows if not (r["trial"] == "trial_02" and r["method"] == "inverse_variance")]
    write_summary_csv(b / "summary.csv", rows)
    return a, b


def test_compare_runs_verdicts(runs: tuple[Path, Path]) -> None:
    a, b = runs
    cmp = compare_runs(a, b)
    assert len(cmp.rows) == len(TRIALS) * len(METHODS) * len(METRICS)
    by = {(r.trial, r.method, r.metric): r for r in cmp.rows}
    ate = by[("trial_01", "unweighted", "ate_rmse_m")]
    assert ate.better == "B" and ate.delta == pytest.approx(-0.5 * ate.a)
    dist = by[("trial_01", "unweighted", "distance_error_pct")]
    assert dist.better == "A"  # |−2x| > |x| although the signed value went down
    assert by[("trial_01", "error_weighted", "ate_rmse_m")].better == "="
    assert by[("trial_02", "unweighted", "heading_error_pct")].better == "n/a"
    only = by[("trial_02", "inverse_variance", "ate_rmse_m")]
    assert only.better == "only A" and math.isnan(only.b)


def test_compare_cli_table_and_outputs(runs: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = runs
    out_csv = tmp_path / "cmp.csv"
    result = CliRunner().invoke(main, ["compare", str(a), str(b), "--out", str(out_csv)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0].split()[:3] == ["trial", "method", "metric"]
    line = next(ln for ln in lines if ln.split()[:3] == ["trial_01", "unweighted", "ate_rmse_m"])
    assert line.split()[-1] == "B"
    assert "better: A: 1, B: 1" in result.output
    with out_csv.open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(TRIALS) * len(METHODS) * len(METRICS)
    assert {r["better"] for r in rows} >= {"A", "B", "=", "n/a", "only A"}
    md = write_comparison(compare_runs(a, b), tmp_path / "cmp.md").read_text()
    assert md.count("\n| trial_01 | unweighted |") == len(METRICS)
    before = out_csv.read_bytes()  # written once: replaced only with --force
    again = CliRunner().invoke(main, ["compare", str(a), str(b), "--out", str(out_csv)])
    assert again.exit_code == 2 and "cmp.csv: exists; pass --force" in again.stderr
    out_csv.write_text("kept")
    forced = ["compare", str(a), str(b), "--out", str(out_csv), "--force"]
    assert CliRunner().invoke(main, forced).exit_code == 0 and out_csv.read_bytes() == before


def test_compare_errors(runs: tuple[Path, Path], tmp_path: Path) -> None:
    a, _ = runs
    with pytest.raises(ReportError, match="summary file not found"):
        compare_runs(a, tmp_path)
    with pytest.raises(ReportError, match=r"use \.csv or \.md"):
        write_comparison(compare_runs(a, a), tmp_path / "cmp.txt")
    result = CliRunner().invoke(main, ["compare", str(a), str(tmp_path)])
    assert result.exit_code == 2 and result.output.count("\n") == 1


def test_compare_warns_when_the_runs_share_nothing(tmp_path: Path) -> None:
    a = make_results(tmp_path / "a", seed=0)
    b = make_results(tmp_path / "b", seed=0)
    rows = summary_rows(read_summary_csv(b / "summary.csv"))
    write_summary_csv(b / "summary.csv", [{**r, "trial": f"other_{r['trial']}"} for r in rows])
    res = CliRunner().invoke(main, ["compare", str(a), str(b)])
    assert res.exit_code == 0
    assert "share no trial × method: nothing was compared" in res.stderr
    res = CliRunner().invoke(main, ["compare", str(a), str(a)])
    assert "share no" not in res.stderr
