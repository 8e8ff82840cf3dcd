"""Figures: each plot function's Axes and lines, the files `write_figures`, `bounds-map` write."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from matplotlib.figure import Figure
from test_report_synthetic import METHODS, TRIALS, make_results
from vo_eval.cli import main

from vo_eval.config import Config
from vo_eval.errors import ReportError
from vo_eval.io.summary import read_summary_csv
from vo_eval.report import figures
from vo_eval.report.bounds_map import (
    BoundsMapParams,
    bounds_map_figure,
    compute_bounds_map,
)
from vo_eval.report.figures import (
    cumulative_figure,
    figure_style,
    matches_figure,
    percent_errors_figure,
    plot_cumulative,
    plot_cumulative_errors,
    plot_matches,
    plot_percent_errors,
    plot_trajectory,
    save_figure,
    write_figures,
)
from vo_eval.report.trial_tables import read_trial_csv
from vo_eval.schema import SUMMARY_COLUMNS

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_results(tmp_path_factory.mktemp("figs") / "res")


def _series(results: Path, trial: str = "trial_01") -> pd.DataFrame:
    return pd.read_csv(results / "trials" / trial / "series.csv")


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=60)
    return buf.getvalue()


def test_plot_cumulative_lines(results: Path) -> None:
    fig = Figure()
    ax_d, ax_h = fig.subplots(1, 2)
    plot_cumulative(ax_d, ax_h, _series(results), METHODS)
    for ax in (ax_d, ax_h):
        assert len(ax.get_lines()) == 1 + len(METHODS)  # mocap + one per method
        assert ax.get_legend() is not None
        assert ax.get_xlabel() == "time (s)" and "(m)" in ax_d.get_ylabel()
    assert _png(fig).startswith(PNG_MAGIC)


def test_plot_cumulative_errors_fit_lines_use_summary_slopes(results: Path) -> None:
    fig = Figure()
    ax_d, ax_h = fig.subplots(1, 2)
    slopes = {"unweighted": (2.0, math.nan)}
    plot_cumulative_errors(ax_d, ax_h, _series(results), ["unweighted"], slopes)
    dashed = [ln for ln in ax_d.get_lines() if ln.get_linestyle() == "--"]
    assert len(dashed) == 1
    x, y = dashed[0].get_data()
    assert float(y[1]) == pytest.approx(0.02 * float(x[1]))  # slope from the table
    # A NaN slope (below the evaluation floor) draws no fit line and says so.
    assert not [ln for ln in ax_h.get_lines() if ln.get_linestyle() == "--"]
    labels = [t.get_text() for t in ax_h.get_legend().get_texts()]
    assert any("n/a" in text for text in labels)


def test_cumulative_figure_is_2x2(results: Path) -> None:
    fig = cumulative_figure(_series(results), METHODS)
    assert len(fig.axes) == 4
    bottom_left = fig.axes[2]
    # per method: data, dashed fit, legend proxy; plus the zero line
    assert len(bottom_left.get_lines()) == 3 * len(METHODS) + 1
    assert _png(fig).startswith(PNG_MAGIC)


def test_plot_percent_errors(results: Path) -> None:
    summary = read_summary_csv(results / "summary.csv")
    fig = Figure()
    ax = fig.subplots()
    plot_percent_errors(ax, summary, "distance")
    assert len(ax.patches) == len(METHODS) * (len(TRIALS) + 1)  # bars incl. the mean group
    # ± bound ticks: per method one line of "_" markers at +d and -d of each trial and the mean
    ticks = [ln for ln in ax.get_lines()
             if ln.get_marker() == "_" and len(ln.get_ydata()) > 1]  # not the error bar's caps
    assert len(ticks) == len(METHODS)
    for m, line in zip(METHODS, ticks, strict=True):
        bounds = summary.loc[summary["method"] == m, "distance_bound_pct"].to_numpy(float)
        bounds = np.append(bounds, bounds.mean())
        expected = np.concatenate([bounds, -bounds])
        assert np.asarray(line.get_ydata(), float) == pytest.approx(expected)
    assert [t.get_text() for t in ax.get_xticklabels()] == [*TRIALS, "mean of 2"]
    with pytest.raises(ReportError, match="unknown metric"):
        plot_percent_errors(ax, summary, "speed")
    fig = percent_errors_figure(summary)
    assert len(fig.axes) == 2 and len(fig.legends) == 1
    assert _png(fig).startswith(PNG_MAGIC)


def test_plot_trajectory_equal_aspect(results: Path) -> None:
    fig = Figure()
    ax = fig.subplots()
    plot_trajectory(ax, _series(results))
    assert len(ax.get_lines()) == 1 + len(METHODS) + 2  # mocap, methods, start, end
    assert ax.get_aspect() == 1.0
    assert "(m)" in ax.get_xlabel() and "(m)" in ax.get_ylabel()


def test_plot_matches_marks_fallback(results: Path) -> None:
    frames = pd.read_csv(results / "trials" / "trial_02" / "frames.csv")
    fig = Figure()
    ax = fig.subplots()
    plot_matches(ax, frames)
    n_fallback = int((frames["fallback"].astype(str) == "True").sum()) or int(
        frames["fallback"].astype(bool).sum()
    )
    markers = [ln for ln in ax.get_lines() if ln.get_marker() == "v"]
    assert len(markers) == 1 and len(markers[0].get_xdata()) == n_fallback == 3
    assert _png(matches_figure(frames)).startswith(PNG_MAGIC)


def test_report_cli_writes_every_figure(tmp_path: Path) -> None:
    root = make_results(tmp_path / "res")
    result = CliRunner().invoke(main, ["report", str(root), "-q"])
    assert result.exit_code == 0, result.output
    written = sorted((root / "figures").iterdir())
    expected = sorted(
        [f"{t}_{kind}.png" for t in TRIALS for kind in ("cumulative", "trajectory", "matches")]
        + ["percent_errors.png"]
    )
    assert [p.name for p in written] == expected
    for path in written:
        assert path.stat().st_size > 10_000 and path.read_bytes().startswith(PNG_MAGIC)


def test_report_writes_no_figures_through_a_symbolic_link(tmp_path: Path) -> None:
    """A ``figures`` link out of the results folder: the files where it points (here of
    the same names as the figures) are left as they are."""
    root = make_results(tmp_path / "res")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "percent_errors.png").write_bytes(b"mine")
    (root / "figures").symlink_to(elsewhere)
    result = CliRunner().invoke(main, ["report", str(root), "-q"])
    assert result.exit_code == 2
    assert "figures: a symbolic link (to " in result.stderr and "--no-figures" in result.stderr
    assert [p.name for p in elsewhere.iterdir()] == ["percent_errors.png"]
    assert (elsewhere / "percent_errors.png").read_bytes() == b"mine"
    tables = CliRunner().invoke(main, ["report", str(root), "-q", "--no-figures"])
    assert tables.exit_code == 0, tables.output


@pytest.mark.parametrize(("fmt", "magic"), [("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_vector_formats_are_reproducible(tmp_path: Path, results: Path, fmt: str,
                                         magic: bytes) -> None:
    summary = read_summary_csv(results / "summary.csv")
    paths = [tmp_path / f"a.{fmt}", tmp_path / f"b.{fmt}"]
    with figure_style():
        for path in paths:
            save_figure(percent_errors_figure(summary), path, fmt)
    data = [p.read_bytes() for p in paths]
    assert data[0].startswith(magic) and data[0] == data[1]  # no dates, fixed ids


def test_write_figures_missing_series_names_file(tmp_path: Path) -> None:
    root = make_results(tmp_path / "res")
    (root / "trials" / "trial_01" / "series.csv").unlink()
    with pytest.raises(ReportError, match=r"trial_01.*series\.csv: file not found"):
        write_figures(root)
    with pytest.raises(ReportError, match="unknown figure format"):
        write_figures(root, "jpg")


def test_trial_csv_stamps_must_be_integer_ns(tmp_path: Path) -> None:
    path = tmp_path / "series.csv"
    path.write_text("stamp_ns,t_s\n1305031102175304000,0.0\n1305031102211214000,0.03591\n")
    stamps = read_trial_csv(path, ["stamp_ns"])["stamp_ns"].to_numpy()
    assert stamps.dtype == np.int64 and stamps[1] == 1305031102211214000  # exact, not ±128 ns
    path.write_text("stamp_ns,t_s\n1.305031102175304e18,0.0\n")
    with pytest.raises(ReportError, match=r"series\.csv: column 'stamp_ns' must hold integer ns"):
        read_trial_csv(path, ["stamp_ns"])


def test_write_figures_skips_failed_trials(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root = make_results(tmp_path / "res", trials=("only",))
    with (root / "summary.csv").open("a") as fh:
        fh.write("broken,failed" + "," * (len(SUMMARY_COLUMNS) - 2) + "error: no frames\n")
    # Which figures, not how they look (rendering is tested above): skip the rendering.
    monkeypatch.setattr(figures, "save_figure", lambda fig, path, fmt: path)
    names = {p.name for p in write_figures(root)}
    assert names == {"only_cumulative.png", "only_trajectory.png", "only_matches.png",
                     "percent_errors.png"}


def test_bounds_map_values_and_figure() -> None:
    cfg = Config()
    params = BoundsMapParams(n_x=21, n_z=23)
    bmap = compute_bounds_map(cfg.camera, cfg.sensor, params)
    for name in ("dL_m", "eL_m", "dtheta_rad", "etheta_rad"):
        values = getattr(bmap, name)
        assert values.shape == (23, 21) and np.isfinite(values).all() and (values > 0).all()
    # The grid spans the view: pixel columns 0 and W at every depth.
    z = bmap.z_m[:, 0]
    assert np.allclose(bmap.x_m[:, 0], -z * cfg.camera.cx / cfg.camera.fx)
    # Fig. 9(a): dL grows steeply with depth (dz ∝ z²); 9(c): dθ hardly does on the axis.
    centre = params.n_x // 2
    assert bmap.dL_m[-1, centre] > 10 * bmap.dL_m[0, centre]
    assert bmap.dtheta_rad[-1, centre] < 2 * bmap.dtheta_rad[0, centre]
    fig = bounds_map_figure(bmap)
    assert len(fig.axes) == 8  # four panels, four colour bars
    assert all(ax.get_xlabel() == "lateral position x (m)" for ax in fig.axes[::2][:2])
    assert _png(fig).startswith(PNG_MAGIC)


def test_bounds_map_cli(tmp_path: Path) -> None:
    out = tmp_path / "fig9.png"
    result = CliRunner().invoke(
        main, ["bounds-map", "--out", str(out), "--L", "0.02", "--k-b", "2"]
    )
    assert result.exit_code == 0, result.output
    assert out.read_bytes().startswith(PNG_MAGIC)
    out.write_bytes(b"kept")  # a file already there is replaced only with --force
    again = CliRunner().invoke(main, ["bounds-map", "--out", str(out)])
    assert again.exit_code == 2 and "exists; pass --force" in again.stderr
    assert out.read_bytes() == b"kept"
    assert CliRunner().invoke(main, ["bounds-map", "--out", str(out), "--force"]).exit_code == 0
    assert out.read_bytes().startswith(PNG_MAGIC)
    bad = CliRunner().invoke(main, ["bounds-map", "--out", str(tmp_path / "fig9.jpg")])
    assert bad.exit_code == 2 and "figure format 'jpg' unknown" in bad.output
    bad = CliRunner().invoke(main, ["bounds-map", "--out", str(out), "--z-min", "0", "--force"])
    assert bad.exit_code == 2 and "z_min = 0.0 is out of range (0, 100] m" in bad.output
    # Values no camera or frame has: refused with their range, before any computation
    # (1e308 m overflowed with numpy warnings; a 1e9 px image collapsed the axes).
    for option, said in ((["--L", "1e308"], "L = 1e+308 is out of range [0, 1] m"),
                         (["--image-width", "1e9"], "out of range [16, 16384] px"),
                         (["--image-width", "100"], "the camera's cx = 318.6 px is outside an "
                                                    "image 100 px wide")):  # fmt: skip
        bad = CliRunner().invoke(main, ["bounds-map", "--out", str(tmp_path / "x.png"), *option])
        assert bad.exit_code == 2 and said in bad.stderr and "Warning" not in bad.stderr, bad.output
        assert not (tmp_path / "x.png").exists()
    # --format against a figure suffix: SVG bytes in a .png file no viewer opens.
    bad = CliRunner().invoke(main, ["bounds-map", "--out", str(tmp_path / "x.png"),
                                    "--format", "svg"])
    assert bad.exit_code == 2 and "--format svg would write SVG into a .png file; name " \
        "it x.svg" in bad.stderr and not (tmp_path / "x.png").exists()
    ok = CliRunner().invoke(main, ["bounds-map", "--out", str(tmp_path / "fig9"),
                                   "--format", "svg"])
    assert ok.exit_code == 0 and (tmp_path / "fig9").read_bytes().lstrip().startswith(b"<?xml")


def test_a_method_keeps_its_colour_and_marker_whichever_other_rows_a_figure_has() -> None:
    """Per-trial figures key styles on the trial's rows, ``percent_errors`` on the run's:
    wheel_odometry and opencv_rgbd must look the same in both (a trial without wheel
    odometry beside one with it), and so must an estimate."""
    paper = ["unweighted", "error_weighted", "inverse_variance"]
    run = [*paper, "wheel_odometry", "opencv_rgbd", "orb"]
    trial = [*paper, "opencv_rgbd", "orb"]  # this trial has no wheel odometry
    for m in ("opencv_rgbd", "orb"):
        assert figures.method_style(m, trial) == figures.method_style(m, run), m
    assert figures.method_color("wheel_odometry", ["wheel_odometry"]) == figures.method_color(
        "wheel_odometry", run)
    # distinct within one figure
    colours = [figures.method_color(m, run) for m in run]
    assert len(set(colours)) == len(run)


def test_percent_errors_mark_n_a_only_where_a_row_has_no_percentage() -> None:
    """A method a trial has no row for (no wheel odometry there) is absent, not "n/a";
    a row whose percentage is NaN (too little motion) is "n/a"."""
    nan = math.nan
    summary = pd.DataFrame({
        "trial": ["a", "a", "b", "b"],
        "method": ["unweighted", "orb", "unweighted", "wheel_odometry"],
        "distance_error_pct": [1.0, nan, 2.0, 3.0],
        "distance_bound_pct": [5.0, nan, 5.0, nan],
    })
    fig = Figure()
    ax = fig.subplots()
    figures.plot_percent_errors(ax, summary, "distance", legend=False)
    marks = [t for t in ax.texts if t.get_text() == "n/a"]
    # orb in a (its NaN row), and orb's mean (no finite value): not wheel_odometry in a,
    # nor orb in b
    assert len(marks) == 2, [(t.get_position(), t.get_text()) for t in marks]
