"""summary.csv format, its reader, the derived tables, `vo-eval report` reproducing them."""

from __future__ import annotations

import json
import math
import sys
import types
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from click.testing import CliRunner
from test_report_synthetic import make_results
from vo_eval.cli import main

from vo_eval.errors import ReportError
from vo_eval.io.files import format_cell
from vo_eval.io.summary import (
    read_summary_csv,
    summary_csv_text,
    summary_rows,
    write_summary_csv,
)
from vo_eval.report.tables import aggregate, notes, render_console, write_derived_tables
from vo_eval.schema import REQUIRED_COLUMNS, SUMMARY_COLUMNS

DERIVED = ("summary.md", "summary.json", "summary.tex")


def test_columns_follow_architecture_order() -> None:
    assert SUMMARY_COLUMNS[:3] == ("trial", "method", "prior")
    assert SUMMARY_COLUMNS[18] == "planar_warning"
    assert SUMMARY_COLUMNS[19] == "gt_distance_noise_m"
    assert SUMMARY_COLUMNS[23] == "distance_final_ratio_pct"
    assert SUMMARY_COLUMNS[-1] == "notes"
    assert SUMMARY_COLUMNS[-2] == "truncated"
    assert len(SUMMARY_COLUMNS) == len(set(SUMMARY_COLUMNS)) == 38


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (None, ""),
        (math.nan, ""),
        (True, "true"),
        (False, "false"),
        (12, "12"),
        (0.1, "0.1"),
        (1e-5, "1e-05"),
        (-1.234567891234567, "-1.234567891234567"),
        ("a,b", "a,b"),
    ],
)
def test_format_cell(value: object, text: str) -> None:
    assert format_cell(value) == text


@pytest.mark.parametrize("value", [pd.NA, pd.NaT])
def test_pandas_missing_values_are_empty_cells(value: object) -> None:
    assert format_cell(value) == ""


def test_format_cell_while_another_thread_is_still_importing_pandas(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A trial's CSVs are written while the tables' import of pandas runs on a background
    # thread; sys.modules then holds a half-initialised pandas without NA or NaT.
    monkeypatch.setitem(sys.modules, "pandas", types.ModuleType("pandas"))
    assert [format_cell(v) for v in (1.5, "x", 3, None)] == ["1.5", "x", "3", ""]


def test_csv_round_trip_is_byte_identical(tmp_path: Path) -> None:
    root = make_results(tmp_path / "res")
    original = (root / "summary.csv").read_bytes()
    df = read_summary_csv(root / "summary.csv")
    assert summary_csv_text(summary_rows(df)).encode() == original
    write_summary_csv(tmp_path / "again.csv", summary_rows(df))
    assert (tmp_path / "again.csv").read_bytes() == original
    assert not list(tmp_path.glob(".*.tmp")), "temp files left behind"


def test_reader_types_and_missing(tmp_path: Path) -> None:
    root = make_results(tmp_path / "res")
    df = read_summary_csv(root / "summary.csv")
    assert str(df["frames"].dtype) == "Int64"
    assert str(df["within_heading_bound"].dtype) == "boolean"
    trial2 = df[df["trial"] == "trial_02"]
    assert trial2["heading_error_pct"].isna().all()
    assert trial2["within_heading_bound"].isna().all()
    assert (trial2["notes"].str.contains("comma")).all()


def test_unknown_keys_follow_the_known_columns(tmp_path: Path) -> None:
    write_summary_csv(tmp_path / "s.csv", [{"trial": "t", "method": "m", "zz_extra": 1}])
    header = (tmp_path / "s.csv").read_text().splitlines()[0].split(",")
    assert header[: len(SUMMARY_COLUMNS)] == list(SUMMARY_COLUMNS)
    assert header[-1] == "zz_extra"


@pytest.mark.parametrize(
    ("mutate", "needle"),
    [
        (lambda text: "", "empty"),
        (lambda text: text.replace("ate_rmse_m,", "", 1), "'ate_rmse_m'"),
        (lambda text: text.replace(",true,", ",maybe,", 1), "expected true or false"),
        (lambda text: text.replace(",300,", ",3x0,", 1), "expected an integer"),
        (lambda text: text + "only,three,fields\n", "fields"),
    ],
)
def test_reader_rejects_corrupt_files(tmp_path: Path, mutate: object, needle: str) -> None:
    root = make_results(tmp_path / "res")
    path = root / "summary.csv"
    path.write_text(mutate(path.read_text()))  # type: ignore[operator]
    with pytest.raises(ReportError, match=needle) as info:
        read_summary_csv(path)
    assert str(path) in str(info.value)


def test_reader_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ReportError, match="not found"):
        read_summary_csv(tmp_path / "nope.csv")


def test_required_columns_are_enough(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text(",".join(REQUIRED_COLUMNS) + "\n")
    assert list(read_summary_csv(tmp_path / "s.csv").columns) == list(REQUIRED_COLUMNS)


def test_derived_tables(tmp_path: Path) -> None:
    root = make_results(tmp_path / "res")
    written = write_derived_tables(root)
    assert [p.name for p in written] == list(DERIVED)
    md = (root / "summary.md").read_text()
    assert "| trial_01 | unweighted |" in md
    assert "Motion prior: ground_truth." in md
    assert "savgol, window 0.15 s" in md
    assert "trial trial_02 is not planar" in md
    # A note every method of a trial shares is listed once.
    assert md.count("synthetic floor") == 1
    doc = json.loads((root / "summary.json").read_text())
    assert doc["run"]["config"]["prior"]["kind"] == "ground_truth"
    assert len(doc["rows"]) == 6
    assert doc["rows"][3]["heading_error_pct"] is None
    assert list(doc["rows"][0]) == list(SUMMARY_COLUMNS)
    tex = (root / "summary.tex").read_text()
    assert "\\toprule" in tex and "\\bottomrule" in tex and "trial\\_01" in tex
    assert tex.count("\\\\\n") == 7  # header + 6 rows


def test_non_finite_provenance_becomes_null(tmp_path: Path) -> None:
    root = make_results(tmp_path / "res")
    (root / "run.json").write_text('{"tool": "vo-eval", "trials": [{"gap_s": NaN}]}')
    write_derived_tables(root)
    doc = json.loads((root / "summary.json").read_text())
    assert doc["run"]["trials"] == [{"gap_s": None}]
    (root / "run.json").write_text("[1, 2]")
    with pytest.raises(ReportError, match="expected a JSON object"):
        write_derived_tables(root)


def test_failed_trial_row_is_tolerated(tmp_path: Path) -> None:
    root = make_results(tmp_path / "res")
    rows = summary_rows(read_summary_csv(root / "summary.csv"))
    rows.append({"trial": "broken", "method": "failed", "notes": "error: no ground truth"})
    write_summary_csv(root / "summary.csv", rows)
    write_derived_tables(root)
    assert "broken: error: no ground truth" in (root / "summary.md").read_text()
    assert "failed" not in set(aggregate(read_summary_csv(root / "summary.csv"))["method"])


def test_aggregate_improvement(tmp_path: Path) -> None:
    df = read_summary_csv(make_results(tmp_path / "res") / "summary.csv")
    agg = aggregate(df).set_index("method")
    assert list(agg.index) == ["unweighted", "error_weighted", "inverse_variance"]
    u = df[df["method"] == "unweighted"]["distance_error_pct"].abs().mean()
    w = df[df["method"] == "error_weighted"]["distance_error_pct"].abs().mean()
    assert agg.loc["error_weighted", "distance_improvement_pct"] == pytest.approx(
        100 * (1 - w / u)
    )
    assert agg.loc["unweighted", "heading_evaluated"] == 1


def test_render_console(tmp_path: Path) -> None:
    df = read_summary_csv(make_results(tmp_path / "res") / "summary.csv")
    text = render_console(df)
    lines = text.splitlines()
    assert len(lines) == 2 + 6
    assert lines[0].split()[:3] == ["trial", "method", "dist%"]
    assert "✗" in text and "WARN" in text
    assert len({len(line) for line in lines[:2]}) == 1  # header and rule line up


def test_report_reproduces_tables_byte_for_byte(tmp_path: Path) -> None:
    root = make_results(tmp_path / "res")
    write_derived_tables(root)  # what `run` does
    before = {name: (root / name).read_bytes() for name in (*DERIVED, "summary.csv")}
    for name in DERIVED:
        (root / name).write_text("stale")
    result = CliRunner().invoke(main, ["report", str(root), "--no-figures"])
    assert result.exit_code == 0, result.output
    after = {name: (root / name).read_bytes() for name in before}
    assert after == before


def test_report_reads_summary_csv_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The tables, the figures and the printed table come from one reading of
    ``summary.csv``, taken while the folder is claimed: a file changed between readings
    could not give tables and figures of two different versions."""
    import vo_eval.io.summary as summary_io
    import vo_eval.report.figures as figures_mod
    import vo_eval.report.render as render_mod
    import vo_eval.report.tables as tables_mod

    root = make_results(tmp_path / "res")
    reads: list[Path] = []

    def counted(path: Path) -> pd.DataFrame:
        reads.append(Path(path))
        return summary_io.read_summary_csv(path)

    for module in (render_mod, tables_mod, figures_mod):
        monkeypatch.setattr(module, "read_summary_csv", counted)
    result = CliRunner().invoke(main, ["report", str(root)])
    assert result.exit_code == 0, result.output
    assert reads == [root / "summary.csv"]
    assert "dist%" in result.output  # the table printed, from that reading


def test_report_on_a_non_results_folder_is_one_line(tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert result.exit_code == 2
    assert result.output.count("\n") == 1 and "no summary.csv" in result.output
    (tmp_path / "summary.csv").symlink_to(tmp_path / "gone.csv")  # a link: not "no file"
    result = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert result.exit_code == 2 and result.output.count("\n") == 1
    assert "summary.csv: dangling symbolic link to" in result.output


def _rows(*trials: tuple[str, str]) -> pd.DataFrame:
    """Summary rows (trial, run_label), one method each, planar, without notes."""
    return pd.DataFrame(
        {
            "trial": [t for t, _ in trials],
            "method": ["unweighted"] * len(trials),
            "run_label": [label for _, label in trials],
            "planar_warning": pd.array([False] * len(trials), dtype="boolean"),
            "notes": [""] * len(trials),
        }
    )


def _trial(name: str, window_s: float, label: str = "") -> dict[str, object]:
    cfg = {"evaluation": {"smoothing": "savgol", "smoothing_window_s": window_s}}
    return {"name": name, "config": cfg, **({"run_label": label} if label else {})}


def test_notes_name_the_trials_whose_config_differs() -> None:
    """A manifest's trials with their own configs: the differing note once per value,
    naming its trials (even by a name the note's text holds); one every trial shares once,
    unlabelled."""
    df = _rows(("a", ""), ("s", ""), ("c", ""))
    run = {"trials": [_trial("a", 0.2), _trial("s", 0.4), _trial("c", 0.2)]}
    assert notes(df, run) == [
        "Ground-truth smoothing: savgol, window 0.2 s (a; c).",
        "Ground-truth smoothing: savgol, window 0.4 s (s).",
    ]
    same = {"trials": [_trial(n, 0.2) for n in "asc"]}
    assert notes(df, same) == ["Ground-truth smoothing: savgol, window 0.2 s."]


def test_notes_name_sweep_values_only_when_they_decide() -> None:
    k1, k2 = "evaluation.smoothing_window_s=0.2,x.y=1", "evaluation.smoothing_window_s=0.4,x.y=1"
    df = _rows(("a@1", k1), ("a@2", k2))
    run = {"trials": [_trial("a@1", 0.2, k1), _trial("a@2", 0.4, k2)]}
    assert notes(df, run) == [
        "Ground-truth smoothing: savgol, window 0.2 s (evaluation.smoothing_window_s=0.2).",
        "Ground-truth smoothing: savgol, window 0.4 s (evaluation.smoothing_window_s=0.4).",
    ]
    # Two trials in one sweep combination with different configs (a manifest's): the
    # sweep label does not tell them apart, their names do.
    df = _rows(("a@1", k1), ("b@1", k1))
    run = {"trials": [_trial("a@1", 0.2, k1), _trial("b@1", 0.4, k1)]}
    assert notes(df, run) == [
        "Ground-truth smoothing: savgol, window 0.2 s (a@1).",
        "Ground-truth smoothing: savgol, window 0.4 s (b@1).",
    ]


def test_a_note_that_names_its_trial_is_not_labelled_again() -> None:
    df = _rows(("trial_00", ""), ("trial_01", ""))
    run = {"trials": [
        {"name": n, "config": {"sensor": {"source": f"simulated: slalom/{n}"}}}
        for n in ("trial_00", "trial_01")
    ]}  # fmt: skip
    assert notes(df, run) == [
        "Sensor error model: simulated: slalom/trial_00.",
        "Sensor error model: simulated: slalom/trial_01.",
    ]


def test_a_trials_own_notes_reach_the_summary_once() -> None:
    """run.json's ``trials[].notes`` (levelling, ignored options, the planarity measure)
    are listed in summary.md's notes; one a row already carries is not repeated, and the
    planarity measure replaces the generic warning's words."""
    df = _rows(("a", ""), ("b", ""))
    df["planar_warning"] = pd.array([True, False], dtype="boolean")
    df["notes"] = ["steps back; short log", ""]
    run = {"trials": [
        {"name": "a", "config": {}, "notes": [
            "not planar: out-of-plane range 0.3 m > 0.05 m",
            "levelled from the accelerometer: pitch 3 deg",
            "short log",
        ]},
        {"name": "b", "config": {}, "notes": ["--rgb-topic ignored:\n a TUM folder"]},
        {"name": "c", "config": {}},  # failed: no notes
    ]}  # fmt: skip
    assert notes(df, run) == [
        "Warning: trial a is not planar: out-of-plane range 0.3 m > 0.05 m.",
        "a: steps back",
        "a: short log",
        "a: levelled from the accelerometer: pitch 3 deg",
        "b: --rgb-topic ignored: a TUM folder",
    ]
    # A run.json from before trials had notes: the generic warning, the rows' notes.
    assert notes(df, {"trials": [{"name": "a", "config": {}}]}) == [
        "Warning: trial a is not planar (out-of-plane motion or tilt above limit).",
        "a: steps back",
        "a: short log",
    ]


def test_a_note_every_row_of_a_trial_has_is_said_once_for_the_trial() -> None:
    """Rows' notes are parts joined with "; ": the parts every method of the trial has
    are the trial's, each once; each other part once with the methods that have it, an
    estimate's own name at its start dropped."""
    df = _rows(("t", ""), ("t", ""), ("t", ""), ("u", ""), ("u", ""), ("u", ""))
    df["method"] = ["unweighted", "error_weighted", "orb"] * 2
    df["notes"] = ["steps back; few matches", "steps back; few matches",
                   "steps back; orb: 40 poses interpolated; orb: tilted", "", "", "orb: 9 poses"]
    # run.json repeats an estimate's notes among its trial's: said already by the row
    run = {"trials": [{"name": "t", "config": {}, "notes": ["orb: tilted"]}]}
    assert notes(df, run)[-5:] == [
        "t: steps back",
        "t / unweighted, error_weighted: few matches",
        "t / orb: 40 poses interpolated",
        "t / orb: tilted",
        "u / orb: 9 poses",  # not every row has a note: nothing is the trial's
    ]


def test_a_failed_trials_error_is_one_note_and_not_said_twice_on_stderr() -> None:
    """An error's own "; " inside brackets does not split it into two notes; `run` says a
    failed trial's error on its own line, so its stderr notes leave the placeholder row out
    (summary.md keeps it)."""
    from vo_eval.report.tables import note_parts, watch_notes
    from vo_eval.schema import failed_row

    assert note_parts("a; b (c; d) [e; f]; g") == ["a", "b (c; d) [e; f]", "g"]
    assert note_parts("x (unclosed; y") == ["x (unclosed; y"]
    assert note_parts("") == [] and note_parts("k;l") == ["k;l"]
    message = "does not cover 55 of the frames (first at 1.2 s; it spans 0 to 1 s)"
    df = pd.concat([_rows(("a", "")), pd.DataFrame([failed_row("b", message, "")])],
                   ignore_index=True)  # fmt: skip
    df["planar_warning"] = pd.array([False, pd.NA], dtype="boolean")
    run = {"trials": [{"name": "a", "config": {}}]}
    assert watch_notes(df, run) == [f"b: error: {message}"]
    assert watch_notes(df, run, failures=False) == []


def test_report_replaces_the_three_tables_together_or_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A table that cannot be written leaves all three as they were: a folder named
    ``summary.tex`` (refused before anything is written: by ``report``'s checks, one
    line, exit 2, and by the function itself), and a full disk at the last table's
    write, or at the first table's close, its bytes buffered until then."""
    root = make_results(tmp_path / "res")
    for name in DERIVED:  # what the user has: old tables
        (root / name).write_text(f"old {name}\n")
    (root / "summary.tex").unlink()
    (root / "summary.tex").mkdir()
    res = CliRunner().invoke(main, ["report", str(root), "--no-figures"])
    assert res.exit_code == 2
    assert res.output.strip().splitlines()[-1] == (
        f"vo-eval: error: RESULTS_DIR {root / 'summary.tex'}: exists and is a folder, not a file"
    )
    with pytest.raises(ReportError, match=r"summary\.tex: is a folder, not a file: no table"):
        write_derived_tables(root)  # the library's callers too
    assert [(root / n).read_text() for n in DERIVED[:2]] == ["old summary.md\n",
                                                            "old summary.json\n"]
    (root / "summary.tex").rmdir()
    (root / "summary.tex").write_text("old summary.tex\n")

    import errno
    import os

    real_fdopen = os.fdopen

    class FullDisk:
        """A temp file whose bytes do not fit on the disk: at its write, or (buffered)
        only when it is closed."""

        def __init__(self, fh: Any, at: str) -> None:
            self.fh, self.at = fh, at

        def __enter__(self) -> FullDisk:
            return self

        def __exit__(self, *exc: object) -> None:
            self.fh.close()
            if self.at == "close":
                raise OSError(errno.ENOSPC, "No space left on device")

        def write(self, data: bytes) -> int:
            if self.at == "write":
                raise OSError(errno.ENOSPC, "No space left on device")
            return int(self.fh.write(data))

    # the last table at its write (after the others were written), the first at its
    # close (its bytes buffered until then)
    def full_at(failing: int, at: str) -> Any:
        opened: list[int] = []

        def fdopen(fd: int, *args: Any, **kwargs: Any) -> Any:
            opened.append(fd)
            fh = real_fdopen(fd, *args, **kwargs)
            return FullDisk(fh, at) if len(opened) == failing else fh

        return fdopen

    for failing, at, name in ((3, "write", "summary.tex"), (1, "close", "summary.md")):
        monkeypatch.setattr(os, "fdopen", full_at(failing, at))
        with pytest.raises(ReportError, match=rf"{name}: cannot write: No space left"):
            write_derived_tables(root)
        monkeypatch.undo()
        assert [(root / n).read_text() for n in DERIVED] == [f"old {n}\n" for n in DERIVED]
    assert sorted(p.name for p in root.iterdir() if p.name.startswith(".")) == []
    assert write_derived_tables(root) == [root / n for n in DERIVED]
    assert (root / "summary.md").read_text() != "old summary.md\n"
