"""Figures like the paper's, drawn from a results folder (docs/ARCHITECTURE.md).

Every ``plot_*`` function draws into Axes it is given; the ``*_figure`` functions
build a :class:`matplotlib.figure.Figure` (no pyplot, rendered by Agg, laid out and
written as :mod:`vo_eval.report.figure_output` says) and :func:`write_figures` writes
them under ``<results>/figures/``:

- ``<trial>_cumulative`` — Fig. 5/7: cumulative distance ΣL and heading Σθ12 of
  every method against mocap, and the errors e_dt(S_gt), e_h(Ψ_gt) with their
  zero-intercept fit lines (the trial's percent error is the slope);
- ``<trial>_trajectory`` — top view, VO (SE(2)-aligned) against ground truth;
- ``<trial>_matches`` — matches per frame, frames that fell back to the prior marked;
- ``percent_errors`` — Fig. 6/8: per-trial percent errors of every method, their
  predicted bounds and the average over trials.

The fit lines use the slopes in ``summary.csv`` (the numbers the tables print),
so a figure never disagrees with its table.
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from vo_eval.errors import ReportError
from vo_eval.eval.evaluation import zero_intercept_fit
from vo_eval.io.summary import SUMMARY_CSV, read_summary_csv
from vo_eval.report.figure_output import DPI, figure_bytes, new_figure, save_figure, suptitle_y
from vo_eval.report.formats import FORMATS
from vo_eval.report.trial_tables import read_trial_tables
from vo_eval.schema import FAILED, OTHER_SOURCES, method_column, methods_with, ordered_methods

# Paper-like defaults: serif-free, legible at the written size (~10 cm wide per panel).
STYLE: dict[str, Any] = {
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.4,
    "savefig.dpi": DPI,
    # What savefig would take from a matplotlibrc, pinned: a PNG is rendered without it.
    "figure.facecolor": "white",
    "savefig.facecolor": "auto",
    "savefig.edgecolor": "auto",
    "savefig.transparent": False,
    "savefig.bbox": "standard",
    "svg.hashsalt": "vo-eval",  # fixed clip-path ids: an unchanged folder re-renders identically
}

MOCAP_COLOR = "black"
METHOD_COLORS: dict[str, str] = {
    "unweighted": "#1f77b4",
    "error_weighted": "#d62728",
    "inverse_variance": "#2ca02c",
}
_EXTRA_COLORS = ("#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
# Rows of other sources (wheel odometry, estimates) also get a marker, in the same order
# as their colours, so that lines stay apart where colours are close or lines overlap.
_EXTRA_MARKERS = ("o", "s", "^", "D", "v", "P")
# The axis labels with mathtext, named once so that warm_up parses these very strings
# (the parser keeps what it parsed, by string and font size).
_LABELS = {
    "S_vo": r"cumulative distance $\Sigma L$ (m)",
    "Theta_vo": r"cumulative heading $\Sigma\theta_{12}$ (rad)",
    "S_gt": r"mocap distance $S_{gt}$ (m)",
    "e_dt": r"distance error $e_{dt}$ (m)",
    "Psi_gt": r"mocap total turning $\Psi_{gt}$ (rad)",
    "e_h": r"heading error $e_h$ (rad)",
    "e_dt_pct": r"distance error $e_{dt}$ (% of distance)",
    "e_h_pct": r"heading error $e_h$ (% of total turning)",
}
# Legend entries per row beyond which a figure's legend goes below its panels.
_LEGEND_COLUMNS = 4

def _extra_index(method: str, methods: Sequence[str]) -> int:
    """Style slot of a method without a fixed colour: the tool's own other sources
    (:data:`OTHER_SOURCES`) have fixed slots, whichever rows a figure holds; the
    ``--estimate`` rows take the next ones in the order of ``methods``."""
    if method in OTHER_SOURCES:
        return OTHER_SOURCES.index(method)
    known = {*METHOD_COLORS, *OTHER_SOURCES}
    estimates = [m for m in methods if m not in known] or [method]
    return len(OTHER_SOURCES) + (estimates.index(method) if method in estimates else 0)


def method_color(method: str, methods: Sequence[str] = ()) -> str:
    """A fixed colour per method, so every figure of a run agrees: the paper's own, the
    others from a cycle in the order of ``methods`` (:func:`vo_eval.schema.ordered_methods`)."""
    if method in METHOD_COLORS:
        return METHOD_COLORS[method]
    return _EXTRA_COLORS[_extra_index(method, methods) % len(_EXTRA_COLORS)]


def method_style(method: str, methods: Sequence[str] = ()) -> dict[str, Any]:
    """Line keywords of a method: its colour, and for a row of another source a marker
    (hollow, about ten along the line) from a cycle keyed like the colours."""
    style: dict[str, Any] = {"color": method_color(method, methods)}
    if method not in METHOD_COLORS:
        marker = _EXTRA_MARKERS[_extra_index(method, methods) % len(_EXTRA_MARKERS)]
        style.update(marker=marker, markevery=0.1, ms=4.0, mfc="white", mew=1.0)
    return style


def method_label(method: str) -> str:
    """``error_weighted`` → ``error-weighted`` for legends."""
    return method.replace("_", "-")


@contextlib.contextmanager
def figure_style() -> Iterator[None]:
    """The house figure style, applied while figures are built and saved."""
    with mpl.rc_context(cast(Any, STYLE)):  # the stubs want literal keys
        yield


# --------------------------------------------------------------------------- inputs


def series_methods(series_df: pd.DataFrame) -> list[str]:
    """Methods with a cumulative VO distance column ``S_vo_m_<m>`` in ``series.csv``."""
    return ordered_methods(methods_with(map(str, series_df.columns), "S_vo_m"))


def _as_bool(values: pd.Series[Any]) -> np.ndarray[Any, np.dtype[np.bool_]]:
    """``true``/``false``, ``True``/``False``, 1/0 or booleans as a bool array (missing: False)."""
    if values.dtype == bool:
        return np.asarray(values, dtype=bool)
    text = values.astype(str).str.strip().str.lower()
    out: np.ndarray[Any, np.dtype[np.bool_]] = text.isin(("true", "1", "1.0", "yes")).to_numpy()
    return out


def _col(df: pd.DataFrame, name: str) -> np.ndarray[Any, np.dtype[np.float64]]:
    out: np.ndarray[Any, np.dtype[np.float64]] = pd.to_numeric(
        df[name], errors="coerce"
    ).to_numpy(dtype=np.float64, na_value=np.nan)
    return out


def _time_axis(df: pd.DataFrame) -> tuple[np.ndarray[Any, np.dtype[np.float64]], str]:
    if "t_s" in df.columns:
        t = _col(df, "t_s")
        return t - t[0] if t.size else t, "time (s)"
    return np.arange(len(df), dtype=np.float64), "frame"


# --------------------------------------------------------------------------- Fig. 5/7


def plot_cumulative(
    ax_dist: Axes,
    ax_head: Axes,
    series_df: pd.DataFrame,
    methods: Sequence[str],
    legend: bool = True,
) -> None:
    """Cumulative distance ΣL and heading Σθ12 of each method against mocap, over time.

    Args:
        ax_dist: gets ``S_vo_m_<m>`` and ``S_gt_m`` (m).
        ax_head: gets ``Theta_vo_rad_<m>`` and ``Theta_gt_rad`` (rad, signed).
        series_df: a trial's ``series.csv``.
        methods: which ``<m>`` to draw.
        legend: a legend in each Axes (a figure may draw one shared legend instead).
    """
    t, t_label = _time_axis(series_df)
    for ax, vo, gt, label in (
        (ax_dist, "S_vo_m", "S_gt_m", _LABELS["S_vo"]),
        (ax_head, "Theta_vo_rad", "Theta_gt_rad", _LABELS["Theta_vo"]),
    ):
        ax.plot(t, _col(series_df, gt), color=MOCAP_COLOR, lw=2.2, alpha=0.8, label="mocap")
        for m in methods:
            ax.plot(t, _col(series_df, method_column(vo, m)), **method_style(m, methods),
                    lw=1.1, label=method_label(m))
        ax.set_xlabel(t_label)
        ax.set_ylabel(label)
        if legend:
            ax.legend(loc="best")
    ax_dist.set_title("(a) distance travelled")
    ax_head.set_title("(b) change in heading")


def plot_cumulative_errors(
    ax_dist: Axes,
    ax_head: Axes,
    series_df: pd.DataFrame,
    methods: Sequence[str],
    slopes_pct: Mapping[str, tuple[float, float]] | None = None,
    legend: bool = True,
) -> dict[str, list[str]]:
    """Errors e_dt against S_gt and e_h against Ψ_gt with the zero-intercept fit lines.

    Args:
        ax_dist: gets ``e_dt_m_<m>`` (m) against ``S_gt_m`` (m).
        ax_head: gets ``e_h_rad_<m>`` (rad) against ``Psi_gt_rad`` (rad, Σ|Δψ|).
        series_df: a trial's ``series.csv``.
        methods: which ``<m>`` to draw.
        slopes_pct: per method ``(distance_error_pct, heading_error_pct)`` from
            ``summary.csv``; a method missing here gets Σxy/Σx² of the drawn data.
            A NaN slope (below the evaluation floor) draws no line and says so.
        legend: a legend in each Axes (a figure may draw one shared legend instead).

    Returns:
        Per method, its distance and heading fit as text (``+1.23 %`` or ``n/a``).
    """
    fits: dict[str, list[str]] = {m: [] for m in methods}
    s_gt = _col(series_df, "S_gt_m")
    psi_gt = _col(series_df, "Psi_gt_rad")
    for i, (ax, x, field, x_label, y_label) in enumerate(
        (
            (ax_dist, s_gt, "e_dt_m", _LABELS["S_gt"], _LABELS["e_dt"]),
            (ax_head, psi_gt, "e_h_rad", _LABELS["Psi_gt"], _LABELS["e_h"]),
        )
    ):
        finite_x = x[np.isfinite(x)]
        x_end = float(finite_x.max()) if finite_x.size else 1.0
        for m in methods:
            y = _col(series_df, method_column(field, m))
            style = method_style(m, methods)
            color = style["color"]
            ax.plot(x, y, lw=1.1, **style)
            if slopes_pct is not None and m in slopes_pct:
                slope = slopes_pct[m][i] / 100.0
            else:
                ok = np.isfinite(x) & np.isfinite(y)
                slope = zero_intercept_fit(x[ok], y[ok]).slope
            if math.isfinite(slope):
                ax.plot([0.0, x_end], [0.0, slope * x_end], color=color, ls="--", lw=1.2)
                fits[m].append(f"{100.0 * slope:+.2f} %")
                text = f"{method_label(m)}: fit {fits[m][-1]}"
            else:
                fits[m].append("n/a")
                text = f"{method_label(m)}: fit n/a (too little motion)"
            ax.plot([], [], **style, label=text)
        ax.axhline(0.0, color="0.4", lw=0.6)
        ax.set_xlim(left=0.0)
        ax.set_xlabel(x_label)
        ax.set_ylabel(y_label)
        handles, labels = ax.get_legend_handles_labels()
        handles.append(Line2D([], [], color="0.3", ls="--", lw=1.2))
        labels.append("zero-intercept fit")
        if legend:
            ax.legend(handles, labels, loc="best")
    ax_dist.set_title("(c) distance error, dashed: fit through the origin")
    ax_head.set_title("(d) heading error, dashed: fit through the origin")
    return fits


def cumulative_figure(
    series_df: pd.DataFrame,
    methods: Sequence[str],
    slopes_pct: Mapping[str, tuple[float, float]] | None = None,
    title: str = "",
) -> Figure:
    """Fig. 5/7 for one trial: 2×2, cumulative series on top, errors with fits below."""
    many = len(methods) > 3
    fig = new_figure(10.0, 8.4 if many else 7.6)
    axes = fig.subplots(2, 2)
    plot_cumulative(axes[0, 0], axes[0, 1], series_df, methods, legend=not many)
    fits = plot_cumulative_errors(axes[1, 0], axes[1, 1], series_df, methods, slopes_pct,
                                  legend=not many)  # fmt: skip
    if many:  # legends inside the panels would hide the data: one below them, in columns
        handles, labels = axes[0, 0].get_legend_handles_labels()
        labels = [labels[0]] + [
            f"{method_label(m)}: fit {fits[m][0]} distance, {fits[m][1]} heading"
            for m in methods
        ]
        handles.append(Line2D([], [], color="0.3", ls="--", lw=1.2))
        labels.append("zero-intercept fit")
        fig.legend(handles, labels, loc="lower center", ncols=3, frameon=False,
                   fontsize=7.5, columnspacing=1.0, handlelength=1.8)
    if title:
        fig.suptitle(title, y=suptitle_y(fig))
    return fig


# --------------------------------------------------------------------------- Fig. 6/8


_METRIC = {
    "distance": (
        "distance_error_pct",
        "distance_bound_pct",
        _LABELS["e_dt_pct"],
        "(a) distance travelled",
    ),
    "heading": (
        "heading_error_pct",
        "heading_bound_pct",
        _LABELS["e_h_pct"],
        "(b) heading",
    ),
}


def plot_percent_errors(
    ax: Axes, summary_df: pd.DataFrame, metric: str, legend: bool = True
) -> None:
    """Fig. 6/8: per-trial percent errors per method, their predicted bounds, the average.

    Bars are the signed percent errors (slopes of the zero-intercept fits); the
    black ticks are the predicted bounds ±d (E26/E27 over the trial's distance or
    turning); the last group is the mean over trials (error bar: sample std) with
    the mean bound. A trial whose percentage is n/a (too little motion) is labelled.
    When the bounds exceed 4× the largest error the axis follows the errors and the
    bounds off the scale become ▲/▼ at the edge with their value printed.

    Args:
        ax: target Axes.
        summary_df: ``summary.csv`` as :func:`read_summary_csv` returns it.
        metric: ``"distance"`` or ``"heading"``.
        legend: draw the legend above the Axes (a figure with several panels may
            draw one shared legend instead, see :func:`percent_error_legend`).
    """
    if metric not in _METRIC:
        raise ReportError(f"unknown metric {metric!r} (known: distance, heading)")
    err_col, bound_col, y_label, title = _METRIC[metric]
    trials = list(dict.fromkeys(str(t) for t in summary_df["trial"]))
    methods = ordered_methods(summary_df["method"])
    n_m = max(len(methods), 1)
    width = 0.8 / n_m
    groups = [*trials, f"mean of {len(trials)}"]
    # Per method: (x positions, values incl. the mean, std of the mean, bounds incl. the mean).
    data = []
    for j, m in enumerate(methods):
        sub = summary_df[summary_df["method"] == m].set_index("trial")
        err = np.array([_cell(sub, t, err_col) for t in trials], dtype=np.float64)
        bound = np.array([_cell(sub, t, bound_col) for t in trials], dtype=np.float64)
        fin, fin_b = err[np.isfinite(err)], bound[np.isfinite(bound)]
        mean = float(fin.mean()) if fin.size else math.nan
        std = float(fin.std(ddof=1)) if fin.size > 1 else math.nan
        mean_b = float(fin_b.mean()) if fin_b.size else math.nan
        x = np.arange(len(groups)) + (j - (n_m - 1) / 2.0) * width
        # A trial without this method's row (e.g. no wheel odometry there) shows nothing.
        has_row = np.array([t in sub.index for t in trials] + [True])
        data.append((m, x, np.append(err, mean), std, np.append(bound, mean_b), has_row))
    # Bounds far above the errors would flatten the bars to nothing: then the axis
    # follows the errors and the bounds off the scale are marked at the edge with
    # their value printed.
    extent = max(
        [abs(v) for _, _, vals, *_ in data for v in vals if math.isfinite(v)]
        + [abs(vals[-1]) + std for _, _, vals, std, *_ in data if math.isfinite(std + vals[-1])]
        + [0.0]
    )
    top_bound = max([b for *_, bs, _ in data for b in bs if math.isfinite(b)] + [0.0])
    clip = extent > 0.0 and top_bound > 4.0 * extent
    y_max = 1.35 * extent if clip else 1.1 * max(extent, top_bound, 1e-9)
    off_scale: dict[int, list[float]] = {}
    for m, x, values, std, bounds, has_row in data:
        color = method_color(m, methods)
        # Other sources' bars hatched as well: told apart without relying on colour.
        hatch = None if m in METHOD_COLORS else ("//", "..", "xx", "\\\\", "--", "++")[
            _extra_index(m, methods) % 6]
        ax.bar(x, np.nan_to_num(values), width=width * 0.92, color=color, hatch=hatch,
               edgecolor="white" if hatch else None, linewidth=0.0, label=method_label(m),
               zorder=2)
        ax.errorbar(x[-1:], values[-1:], yerr=[std] if math.isfinite(std) else None,
                    fmt="none", ecolor="black", elinewidth=1.0, capsize=3, zorder=3)
        shown = np.where(bounds <= y_max, bounds, np.nan)
        # ±d as one line of markers (a scatter per sign cost more to build and draw).
        ax.plot(np.concatenate([x, x]), np.concatenate([shown, -shown]), "_", ls="none",
                ms=72.0 * width * 2.2 / 2.0, mew=1.6, color="black", zorder=4)
        hidden = np.isfinite(bounds) & (bounds > y_max)
        if hidden.any():
            for sign, marker in ((1.0, "^"), (-1.0, "v")):
                ax.plot(x[hidden], np.full(int(hidden.sum()), sign * y_max), marker,
                        color="black", ms=5, ls="none", clip_on=False, zorder=5,
                        label="bound off scale (value printed)"
                        if sign > 0 and not off_scale else None)
            for k in np.flatnonzero(hidden):
                off_scale.setdefault(int(k), []).append(float(bounds[k]))
        for xi, v, row in zip(x, values, has_row, strict=True):
            if row and not math.isfinite(v):
                ax.text(xi, 0.0, "n/a", rotation=90, ha="center", va="bottom", fontsize=7,
                        color=color)
    for group, hidden_bounds in off_scale.items():
        text = "/".join(f"{v:.3g}" for v in dict.fromkeys(round(v, 3) for v in hidden_bounds))
        ax.text(float(group), 0.96 * y_max, f"±{text}", ha="center", va="top", fontsize=7)
    ax.set_ylim(-y_max, y_max)
    ax.axhline(0.0, color="0.3", lw=0.7, zorder=1)
    ax.axvline(len(trials) - 0.5, color="0.5", lw=0.8, ls=":")
    ax.set_xticks(np.arange(len(groups)))
    ax.set_xticklabels(groups, rotation=30 if len(groups) > 6 else 0, ha="right"
                       if len(groups) > 6 else "center")
    ax.set_xlim(-0.6, len(groups) - 0.4)
    ax.set_ylabel(y_label)
    ax.set_title(title)
    ax.grid(axis="x", visible=False)
    if legend:
        handles, labels = percent_error_legend(ax)
        ax.legend(handles, labels, loc="lower left", bbox_to_anchor=(0.0, 1.08),
                  ncols=min(len(labels), 4), frameon=False, borderaxespad=0.0)


def percent_error_legend(ax: Axes) -> tuple[list[Any], list[str]]:
    """Legend entries of a :func:`plot_percent_errors` panel: the methods and the bound tick."""
    handles, labels = ax.get_legend_handles_labels()
    pairs = list(zip(handles, labels, strict=True))
    bars = [p for p in pairs if not p[1].startswith("bound off scale")]
    extra = [p for p in pairs if p[1].startswith("bound off scale")]
    tick = Line2D([], [], color="black", marker="_", ls="none", markersize=12, markeredgewidth=1.6)
    ordered = [*bars, (tick, "predicted bound ±d"), *extra]
    return [h for h, _ in ordered], [label for _, label in ordered]


def _cell(sub: pd.DataFrame, trial: str, column: str) -> float:
    if trial not in sub.index:
        return math.nan
    value = sub.loc[trial, column]
    if isinstance(value, pd.Series):  # a trial listed twice for one method: take the first
        value = value.iloc[0]
    return math.nan if pd.isna(value) else float(cast(Any, value))


def percent_errors_figure(summary_df: pd.DataFrame, title: str = "") -> Figure:
    """Fig. 6/8 for a run: distance (top) and heading (bottom) percent errors."""
    n_trials = int(summary_df["trial"].nunique())
    width = max(8.5, min(16.0, 2.0 + 0.9 * (n_trials + 1)))
    fig = new_figure(width, 7.0)
    ax_d, ax_h = fig.subplots(2, 1)
    plot_percent_errors(ax_d, summary_df, "distance", legend=False)
    plot_percent_errors(ax_h, summary_df, "heading", legend=False)
    ax_h.set_xlabel("trial")
    if title:
        fig.suptitle(title, y=suptitle_y(fig))
    handles, labels = percent_error_legend(ax_d)
    fig.legend(handles, labels, loc="lower center",
               ncols=min(len(labels), _LEGEND_COLUMNS + 1), frameon=False, columnspacing=1.2)
    return fig


# --------------------------------------------------------------------------- trajectory, matches


def plot_trajectory(
    ax: Axes, series_df: pd.DataFrame, methods: Sequence[str] | None = None
) -> None:
    """Top view of the planar track: VO of each method (SE(2)-aligned) against ground truth.

    Args:
        ax: target Axes (equal aspect is set).
        series_df: a trial's ``series.csv`` (``gt_x_m``, ``gt_y_m``, ``vo_x_m_<m>``,
            ``vo_y_m_<m>``).
        methods: which ``<m>`` to draw; default all in the file.
    """
    methods = list(methods) if methods is not None else series_methods(series_df)
    gx, gy = _col(series_df, "gt_x_m"), _col(series_df, "gt_y_m")
    ax.plot(gx, gy, color=MOCAP_COLOR, lw=2.2, alpha=0.8, label="mocap")
    for m in methods:
        if method_column("vo_x_m", m) not in series_df.columns:
            continue
        ax.plot(_col(series_df, method_column("vo_x_m", m)),
                _col(series_df, method_column("vo_y_m", m)),
                **method_style(m, methods), lw=1.1, label=method_label(m))
    ok = np.isfinite(gx) & np.isfinite(gy)
    if ok.any():
        ax.plot(gx[ok][0], gy[ok][0], "o", color=MOCAP_COLOR, ms=6, label="start")
        ax.plot(gx[ok][-1], gy[ok][-1], "s", color=MOCAP_COLOR, ms=6, mfc="white", label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x in the ground plane (m)")
    ax.set_ylabel("y in the ground plane (m)")
    if len(methods) > 3:  # beside the plot: inside it would hide the track
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    else:
        ax.legend(loc="best")


def trajectory_figure(series_df: pd.DataFrame, title: str = "") -> Figure:
    """Top-view trajectory of one trial."""
    wide = len(series_methods(series_df)) > 3
    fig = new_figure(8.4 if wide else 6.4, 6.0)
    ax = fig.subplots()
    plot_trajectory(ax, series_df)
    ax.set_title(title or "top view, VO aligned to mocap by SE(2)")
    return fig


def plot_matches(ax: Axes, frames_df: pd.DataFrame) -> None:
    """Matches per frame; frames with no match (fell back to the prior) marked in red.

    Args:
        ax: target Axes.
        frames_df: a trial's ``frames.csv`` (``n_matches``, ``fallback``; ``t_s`` if present).
    """
    t, t_label = _time_axis(frames_df)
    n = _col(frames_df, "n_matches")
    # Frame 0 has no previous frame to match against: its 0 is not a measurement.
    ax.plot(t[1:], n[1:], color="#1f77b4", lw=0.9, drawstyle="steps-mid",
            label="matches per frame")
    steps = n[1:][np.isfinite(n[1:])]
    if steps.size:
        mean = float(steps.mean())
        ax.axhline(mean, color="#1f77b4", ls="--", lw=1.0, label=f"mean {mean:.1f}")
    fallback = _as_bool(frames_df["fallback"]) if "fallback" in frames_df.columns else None
    if fallback is not None and fallback.any():
        ax.vlines(t[fallback], 0.0, 1.0, transform=ax.get_xaxis_transform(), colors="#d62728",
                  lw=0.8, alpha=0.6, zorder=0)
        ax.plot(t[fallback], np.ones(n_fb := int(fallback.sum())), "v", color="#d62728", ms=5,
                transform=ax.get_xaxis_transform(), clip_on=False,
                label=f"no match: fell back to the prior ({n_fb} frame{'s' * (n_fb != 1)})")
    elif fallback is not None:
        ax.plot([], [], ls="none", label="no frame fell back to the prior")
    # Head room so the legend sits above the data rather than on it.
    top = float(np.nanmax(n)) if np.isfinite(n).any() else 1.0
    ax.set_ylim(0.0, max(top, 1.0) * 1.35)
    ax.set_xlabel(t_label)
    ax.set_ylabel("matched features per frame")
    ax.legend(loc="upper right", ncols=3)


def matches_figure(frames_df: pd.DataFrame, title: str = "") -> Figure:
    """Matches per frame of one trial."""
    fig = new_figure(10.0, 3.4)
    ax = fig.subplots()
    plot_matches(ax, frames_df)
    ax.set_title(title or "3-D spatial matches per frame")
    return fig


# --------------------------------------------------------------------------- writing


def warm_up() -> None:
    """Pay matplotlib's first-use costs now (the font files and their glyph caches, the
    mathtext of every axis label, the PNG writer), by rendering a small figure with what
    ours use: a run calls this on another thread while its VO runs, so that its figures do
    not pay them after the trial. Use inside :func:`figure_style`, like any drawing."""
    fig = new_figure(2.0, 1.5)
    ax = fig.subplots()
    ax.plot([0.0, 1.0], [0.0, 1.0], label="legend")
    ax.set_xlabel(_LABELS["S_vo"])
    for label in _LABELS.values():  # at the axis labels' size, placed off the figure
        fig.text(2.0, 2.0, label, fontsize=mpl.rcParams["axes.labelsize"])
    ax.set_title("(a) title")
    ax.legend(loc="best")
    fig.suptitle("warm-up", y=suptitle_y(fig))
    figure_bytes(fig)


_UNSAFE = re.compile(r"[^\w.+-]+")


def _stem(trial: str) -> str:
    return _UNSAFE.sub("_", trial).strip("_") or "trial"




def write_figures(
    results_dir: Path, fmt: str = "png", summary: pd.DataFrame | None = None
) -> list[Path]:
    """Write every figure of a results folder into ``<results_dir>/figures/``
    (``summary``: its ``summary.csv`` as read already).

    Per trial (in ``summary.csv`` order): ``<trial>_cumulative``, ``<trial>_trajectory``
    (both from ``series.csv``, skipped when it has no evaluated frame),
    ``<trial>_matches`` (from ``frames.csv``); then ``percent_errors`` for the run.

    Returns:
        The files written.

    Raises:
        ReportError: a file is missing or malformed, or ``fmt`` is unknown.
    """
    if fmt not in FORMATS:
        raise ReportError(f"unknown figure format {fmt!r} (known: {', '.join(FORMATS)})")
    results_dir = Path(results_dir)
    if summary is None:
        summary = read_summary_csv(results_dir / SUMMARY_CSV)
    out_dir = results_dir / "figures"
    written: list[Path] = []
    with figure_style():
        # A trial that failed has only a placeholder row and no trial folder.
        for trial in dict.fromkeys(str(t) for t in summary["trial"][summary["method"] != FAILED]):
            trial_dir = results_dir / "trials" / trial
            rows = summary[summary["trial"] == trial]
            series, frames = read_trial_tables(trial_dir, rows)
            for stem, fig in trial_figures(trial, series, frames, rows):
                written.append(save_figure(fig, out_dir / f"{stem}.{fmt}", fmt))
        for stem, fig in run_figures(summary):
            written.append(save_figure(fig, out_dir / f"{stem}.{fmt}", fmt))
    return written


def trial_figures(
    trial: str, series: pd.DataFrame, frames: pd.DataFrame, rows: pd.DataFrame
) -> Iterator[tuple[str, Figure]]:
    """One trial's figures (:func:`write_figures`) as ``(file stem, figure)``, one at a
    time, from its ``series.csv`` and ``frames.csv`` columns and its ``summary.csv``
    rows, read from files or as the run holds them; use inside :func:`figure_style`."""
    stem = _stem(trial)
    slopes = {
        str(r["method"]): (_number(r["distance_error_pct"]), _number(r["heading_error_pct"]))
        for _, r in rows.iterrows()
    }
    methods = [
        m for m in ordered_methods(rows["method"]) if method_column("S_vo_m", m) in series.columns
    ]
    if len(series):
        yield f"{stem}_cumulative", cumulative_figure(
            series, methods, slopes, title=f"{trial}: VO against mocap (cf. Fig. 5/7)"
        )
        yield f"{stem}_trajectory", trajectory_figure(
            series, title=f"{trial}: top view (VO aligned by SE(2))"
        )
    tracked = "correspondence" in rows and (rows["correspondence"] == "tracked").any()
    what = "tracked correspondences" if tracked else "3-D spatial matches"
    yield f"{stem}_matches", matches_figure(frames, title=f"{trial}: {what} per frame")


def run_figures(summary: pd.DataFrame) -> Iterator[tuple[str, Figure]]:
    """``percent_errors`` over the trials of ``summary`` (its ``failed`` rows left out),
    as ``(file stem, figure)``; use inside :func:`figure_style`."""
    summary = summary[summary["method"] != FAILED].reset_index(drop=True)
    if len(summary):
        yield "percent_errors", percent_errors_figure(
            summary, title="Percent errors against the predicted bounds (cf. Fig. 6/8)"
        )


def _number(value: Any) -> float:
    return math.nan if value is None or pd.isna(value) else float(value)


__all__ = [
    "FORMATS",
    "cumulative_figure",
    "figure_bytes",
    "matches_figure",
    "percent_errors_figure",
    "plot_cumulative",
    "plot_cumulative_errors",
    "plot_matches",
    "plot_percent_errors",
    "plot_trajectory",
    "run_figures",
    "save_figure",
    "trajectory_figure",
    "trial_figures",
    "write_figures",
]
