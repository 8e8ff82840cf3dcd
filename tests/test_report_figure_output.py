"""How figures are laid out and written (`vo_eval/report/figure_output.py`): every label
inside the figure and clear of the other panels, titles clear of offset texts, and PNGs
that decode to the pixels Agg rendered, at the recorded resolution."""

from __future__ import annotations

import io
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from conftest import cut_sample
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox
from PIL import Image
from vo_eval.cli import main

from vo_eval.report.figure_output import DPI, figure_bytes, new_figure, png_bytes
from vo_eval.report.figures import (
    cumulative_figure,
    figure_style,
    matches_figure,
    percent_errors_figure,
    trajectory_figure,
)

# The paper's three, wheel odometry and two --estimate rows: more than three methods put
# the cumulative figure's legend below its panels and the trajectory's beside its Axes.
MANY = ("unweighted", "error_weighted", "inverse_variance", "wheel_odometry", "est_a", "est_b")


def _series(n: int, methods: tuple[str, ...], scale: float, offset_m: float = 0.0,
            heading_error_rad: float = 0.01) -> pd.DataFrame:
    """A trial's series.csv columns: distances and positions ``scale`` times a 1 m track
    at ``offset_m`` from the origin (wide tick labels), heading errors of
    ``heading_error_rad``."""
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 10.0, n)
    s_gt = scale * t / 10.0
    cols: dict[str, np.ndarray] = {
        "t_s": t, "S_gt_m": s_gt, "Theta_gt_rad": np.sin(t), "Psi_gt_rad": np.abs(np.sin(t)),
        "gt_x_m": offset_m + scale * np.cos(t / 3.0), "gt_y_m": offset_m + scale * np.sin(t / 3.0),
    }  # fmt: skip
    for k, m in enumerate(methods):
        err = (0.02 + 0.01 * k) * s_gt + scale * 0.001 * rng.standard_normal(n)
        cols |= {
            f"S_vo_m_{m}": s_gt + err, f"Theta_vo_rad_{m}": np.sin(t) * (1.0 + 0.01 * k),
            f"e_dt_m_{m}": err, f"e_h_rad_{m}": heading_error_rad * rng.standard_normal(n),
            f"vo_x_m_{m}": cols["gt_x_m"] + err, f"vo_y_m_{m}": cols["gt_y_m"] - err,
        }  # fmt: skip
    return pd.DataFrame(cols)


def _summary(trials: list[str], methods: tuple[str, ...]) -> pd.DataFrame:
    rng = np.random.default_rng(3)
    rows = [{"trial": t, "method": m, "distance_error_pct": rng.normal(0, 3),
             "distance_bound_pct": 4.0, "heading_error_pct": rng.normal(0, 2),
             "heading_bound_pct": 3.0} for t in trials for m in methods]  # fmt: skip
    return pd.DataFrame(rows)


def _hostile_figures() -> Iterator[Figure]:
    """Figures whose labels the layout has to make room for: five-digit tick labels, a
    legend below the panels, one beside the Axes, eight rotated long trial names."""
    wide = _series(80, MANY, scale=12000.0)
    yield cumulative_figure(wide, MANY, title="a long title: " + "VO against mocap " * 3)
    yield trajectory_figure(wide, title="top view")
    frames = pd.DataFrame({"t_s": np.arange(80) / 30.0, "n_matches": np.arange(80) * 1000,
                           "fallback": np.arange(80) % 17 == 0})  # fmt: skip
    yield matches_figure(frames)
    trials = [f"a_rather_long_trial_name_{k:02d}" for k in range(8)]
    yield percent_errors_figure(_summary(trials, MANY[:4]), title="percent errors")


def _tight(ax: Axes) -> Bbox:
    box = ax.get_tightbbox()
    assert box is not None
    return box


def _overlap(a: Bbox, b: Bbox) -> bool:
    return bool(a.x0 < b.x1 - 1 and b.x0 < a.x1 - 1 and a.y0 < b.y1 - 1 and b.y0 < a.y1 - 1)


def test_every_label_fits_inside_the_figure_and_panels_keep_apart() -> None:
    with figure_style():
        for fig in _hostile_figures():
            figure_bytes(fig)  # lays it out and renders it
            page = fig.bbox.padded(1.0)
            panels = [_tight(ax) for ax in fig.axes]
            extras = [lg.get_window_extent() for lg in fig.legends]
            extras += [t.get_window_extent() for t in fig.texts]  # the suptitle
            for box in panels + extras:
                assert page.count_contains(np.asarray(box.corners())) == 4, box
            for i, a in enumerate(panels):
                assert not any(_overlap(a, b) for b in panels[i + 1:] + extras), (i, a)


def test_a_title_over_an_offset_text_moves_clear_of_it() -> None:
    """Errors of 1e-7 get a '1e-7' above the y axis, where a title as wide as the panel
    starts: the title must clear it, as matplotlib's automatic placement moves it."""
    with figure_style():
        fig = new_figure(4.0, 3.0)
        ax = fig.subplots()
        ax.plot(np.arange(10.0), 1e-7 * np.sin(np.arange(10.0)))
        ax.set_title("a title nearly as wide as the panel that it heads")
        figure_bytes(fig)
    assert fig.bbox.padded(1.0).count_contains(np.asarray(_tight(ax).corners())) == 4
    offset = ax.yaxis.get_offset_text()
    assert offset.get_text()  # the premise: an offset text, under the title
    assert offset.get_window_extent().x1 > ax.title.get_window_extent().x0
    assert not _overlap(offset.get_window_extent(), ax.title.get_window_extent())
    # Where nothing is in the way the title stays at the top of its panel.
    with figure_style():
        fig = new_figure(4.0, 3.0)
        ax = fig.subplots()
        ax.plot(np.arange(10.0), np.sin(np.arange(10.0)))
        ax.set_title("a title nearly as wide as the panel that it heads")
        figure_bytes(fig)
    assert ax.title.get_position()[1] == 1.0


def test_a_png_decodes_to_the_rendered_pixels_at_the_recorded_dpi() -> None:
    with figure_style():
        fig = new_figure(3.0, 2.0)
        ax = fig.subplots()
        ax.plot([0.0, 1.0, 2.0], [1.0, -1.0, 0.5], label="a line")
        ax.set_xlabel(r"mocap distance $S_{gt}$ (m)")
        ax.legend()
        data = figure_bytes(fig)
    rendered = np.array(fig.canvas.buffer_rgba())  # type: ignore[attr-defined]
    with Image.open(io.BytesIO(data)) as img:
        assert img.size == (3 * DPI, 2 * DPI) and img.mode == "RGB"  # opaque: no alpha
        assert np.array_equal(np.asarray(img), rendered[..., :3])
        dpi = img.info["dpi"]
    saved = io.BytesIO()
    fig.savefig(saved, format="png", dpi=DPI)  # matplotlib's own writer, for its pHYs chunk
    with Image.open(saved) as reference:
        assert dpi == reference.info["dpi"] == pytest.approx((DPI, DPI), abs=0.02)


@pytest.mark.parametrize("alpha", [255, None])
def test_png_bytes_keep_every_channel(alpha: int | None) -> None:
    rng = np.random.default_rng(11)
    rgba = rng.integers(0, 256, (37, 53, 4), dtype=np.uint8)
    if alpha is not None:
        rgba[..., 3] = alpha
    with Image.open(io.BytesIO(png_bytes(rgba))) as img:
        decoded = np.asarray(img.convert("RGBA"))
        assert img.mode == ("RGB" if alpha == 255 else "RGBA")
    assert np.array_equal(decoded, rgba)


def test_a_runs_figures_are_the_bytes_report_draws_from_its_files(tmp_path: Path) -> None:
    """`run` draws from the arrays it holds, after warming matplotlib up on another thread;
    `report` draws from the CSV files, cold: the layout and the shared mathtext parser
    must not make the two differ."""
    trial = cut_sample(tmp_path / "t", 12)
    result = CliRunner().invoke(main, ["run", str(trial), "--out", str(tmp_path / "R")])
    assert result.exit_code == 0, result.output
    drawn = {p.name: p.read_bytes() for p in (tmp_path / "R" / "figures").iterdir()}
    shutil.copytree(tmp_path / "R", tmp_path / "again")
    result = CliRunner().invoke(main, ["report", str(tmp_path / "again"), "-q"])
    assert result.exit_code == 0, result.output
    again = {p.name: p.read_bytes() for p in (tmp_path / "again" / "figures").iterdir()}
    assert len(drawn) == 4 and again == drawn
