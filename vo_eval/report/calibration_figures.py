"""Figures of a noise calibration folder (``vo-eval calibrate-noise``), like the paper's Fig. 2.

Every ``plot_*`` function draws into Axes it is given; :func:`write_calibration_figures`
reads ``calibration.csv``, ``depth_pixels.csv`` and ``summary.json`` and writes

- ``figures/deviation`` — Fig. 2: per axis, each tracked feature's maximum deviation
  from its mean location against its depth, with the predicted bounds (E5, E6, E2) of
  the configured and of the calibrated model at that feature;
- ``figures/raw_depth`` — the raw depth per grid pixel: how many distinct values each
  takes, its range against depth with the E1 quantisation steps, and the pixel jitter.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from vo_eval.errors import ReportError
from vo_eval.report.figures import FORMATS, figure_style, save_figure

CM = 100.0  # the paper plots centimetres
MEASURED = "#1f77b4"
ALL_OBS = "#9ecae1"
CONFIGURED = "black"
CALIBRATED = "#d62728"

_PANEL = {"x": "(a) x (lateral)", "y": "(b) y (vertical)", "z": "(c) z (depth)"}
_EQ = {"x": "E5", "y": "E6", "z": "E2"}


def _arr(df: pd.DataFrame, col: str) -> np.ndarray[Any, np.dtype[np.float64]]:
    return np.asarray(pd.to_numeric(df[col], errors="coerce"), dtype=np.float64)


def _pct(v: float | None) -> str:
    return "n/a" if v is None else f"{100 * v:.0f} %"


def _curve_z(z_max: float) -> np.ndarray[Any, np.dtype[np.float64]]:
    return np.linspace(0.0, z_max * 1.04, 200)


def plot_deviation(ax: Axes, tracks: pd.DataFrame, axis: str, info: Mapping[str, Any]) -> None:
    """Fig. 2, one axis: measured maximum deviation (cm) against depth (m), with bounds.

    As in the paper, the x and y bounds are drawn per feature (they depend on its lateral
    position too), as open circles; the z bound is the E2 curve, dashed.
    """
    z = _arr(tracks, "z_m")
    dev = _arr(tracks, f"dev_{axis}_m") * CM
    conf = info["sensor_configured"]
    cal = info["sensor_calibrated"]
    k_conf = conf["depth_error_factor"] * conf["quantization_coeff"]
    k_cal = cal["depth_error_factor"] * cal["quantization_coeff"]
    if axis == "z":
        zz = _curve_z(float(np.nanmax(z)))
        fixed = _arr(tracks, "dev_z_fixed_m") * CM
        ax.scatter(z, dev, s=12, marker="x", color=ALL_OBS, linewidths=0.7,
                   label="measured, all observations", zorder=2)
        ax.scatter(z, fixed, s=8, color=MEASURED, label="measured, at a fixed pixel", zorder=3)
        ax.plot(zz, k_conf * zz**2 * CM, color=CONFIGURED, lw=1.3, ls="--",
                label=f"configured E2: {k_conf:.2g} z²", zorder=4)
        ax.plot(zz, k_cal * zz**2 * CM, color=CALIBRATED, lw=1.3, ls="-.",
                label=f"calibrated E2: {k_cal:.2g} z²", zorder=4)
        c_fit = info["fits"]["c_fit"]["value"]
        if c_fit is not None:
            ax.plot(zz, c_fit * zz**2 * CM, color=MEASURED, lw=1.0, ls=":",
                    label=f"fit of measured: {c_fit:.2g} z²", zorder=4)
        w_conf = info["within_configured"]["z_fixed"]
        w_cal = info["within_calibrated"]["z_fixed"]
        where = " (fixed pixel)"
    else:
        ax.scatter(z, _arr(tracks, f"bound_{axis}_m") * CM, s=18, facecolors="none",
                   edgecolors=CONFIGURED, linewidths=0.6, label=f"configured {_EQ[axis]}",
                   zorder=2)
        ax.scatter(z, _arr(tracks, f"bound_cal_{axis}_m") * CM, s=10, marker="+",
                   color=CALIBRATED, linewidths=0.6, label=f"calibrated {_EQ[axis]}", zorder=2)
        ax.scatter(z, dev, s=8, color=MEASURED, label="measured", zorder=3)
        w_conf = info["within_configured"][axis]
        w_cal = info["within_calibrated"][axis]
        where = ""
    note = f"within bound{where}:\nconfigured {_pct(w_conf)}, calibrated {_pct(w_cal)}"
    ax.set_title(_PANEL[axis])
    ax.set_xlabel("depth z (m)")
    ax.set_ylabel(f"max. deviation in {axis} (cm)")
    ax.set_xlim(0.0, float(np.nanmax(z)) * 1.05)
    top = float(np.nanmax(np.r_[dev, _arr(tracks, f"bound_{axis}_m") * CM]))
    ax.set_ylim(0.0, 1.2 * top if np.isfinite(top) and top > 0 else 1.0)
    ax.text(0.03, 0.97, note, transform=ax.transAxes, va="top", ha="left", fontsize=8)
    ax.legend(loc="center left", bbox_to_anchor=(0.0, 0.72), frameon=False, fontsize=7)


def deviation_figure(tracks: pd.DataFrame, info: Mapping[str, Any], title: str = "") -> Figure:
    """Fig. 2: the three axes side by side."""
    fig = Figure(figsize=(12.0, 4.0), layout="constrained")
    for ax, axis in zip(fig.subplots(1, 3), ("x", "y", "z"), strict=True):
        plot_deviation(ax, tracks, axis, info)
    if title:
        fig.suptitle(title)
    return fig


def plot_distinct_values(ax: Axes, pixels: pd.DataFrame) -> None:
    """Histogram: how many distinct raw depth values each grid pixel takes."""
    n = np.asarray(pixels["n_distinct"], dtype=np.int64)
    top = max(6, int(n.max()) if n.size else 1)
    counts = np.bincount(n, minlength=top + 1)[1:]
    levels = np.arange(1, top + 1)
    ax.bar(levels, counts, color=MEASURED, width=0.7)
    ax.set_xticks(levels)
    ax.set_xlabel("distinct raw values per pixel")
    ax.set_ylabel("grid pixels")
    ax.set_title("(a) raw depth levels per pixel")
    ax.grid(axis="x", visible=False)


def plot_raw_range(ax: Axes, pixels: pd.DataFrame, info: Mapping[str, Any]) -> None:
    """Range (max − min) of a pixel's raw depth (cm) against its depth, with E1 steps."""
    scale = float(info["raw_depth"]["depth_scale"])
    z = _arr(pixels, "z_m")
    rng = (_arr(pixels, "raw_max") - _arr(pixels, "raw_min")) / scale * CM
    q = info["sensor_configured"]["quantization_coeff"]
    ax.scatter(z, rng, s=5, color=MEASURED, alpha=0.6, label="measured range")
    zz = _curve_z(float(np.nanmax(z)) if z.size else 1.0)
    for k, ls in ((1, ":"), (2, "-."), (3, "--"), (4, "-")):
        ax.plot(zz, k * q * zz**2 * CM, color=CONFIGURED, lw=0.9, ls=ls, label=f"{k} Qz (E1)")
    ax.set_xlabel("depth z (m)")
    ax.set_ylabel("raw depth range (cm)")
    ax.set_title("(b) raw depth range per pixel")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    ax.legend(loc="upper left", frameon=False, fontsize=7)


def plot_pixel_jitter(ax: Axes, tracks: pd.DataFrame, info: Mapping[str, Any]) -> None:
    """Histogram of the per-feature pixel jitter du, dv (E5/E6 inverted), with the bounds."""
    du = _arr(tracks, "du_px")
    dv = _arr(tracks, "dv_px")
    top = float(np.nanmax(np.r_[du, dv, 1.0]))
    bins = np.linspace(0.0, top * 1.05 + 1e-9, 24).tolist()
    ax.hist([du, dv], bins=bins, color=[MEASURED, ALL_OBS], label=["du", "dv"])
    ax.axvline(info["sensor_configured"]["pixel_error_px"], color=CONFIGURED, lw=1.2,
               label="configured")
    ax.axvline(info["sensor_calibrated"]["pixel_error_px"], color=CALIBRATED, lw=1.2, ls="--",
               label="calibrated")
    ax.set_xlabel("max. pixel deviation (px)")
    ax.set_ylabel("features")
    ax.set_title("(c) feature localisation jitter")
    ax.legend(loc="upper right", frameon=False, fontsize=7)


def raw_depth_figure(tracks: pd.DataFrame, pixels: pd.DataFrame, info: Mapping[str, Any],
                     title: str = "") -> Figure:
    """Raw depth levels, range against depth, and pixel jitter."""
    fig = Figure(figsize=(12.0, 3.8), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    plot_distinct_values(a, pixels)
    plot_raw_range(b, pixels, info)
    plot_pixel_jitter(c, tracks, info)
    if title:
        fig.suptitle(title)
    return fig


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path)
    except FileNotFoundError as exc:
        raise ReportError(f"{path}: not found (not a calibrate-noise folder?)") from exc
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: cannot be read: {exc}") from exc


def write_calibration_figures(folder: Path, fmt: str = "png") -> list[Path]:
    """Write ``figures/deviation.<fmt>`` and ``figures/raw_depth.<fmt>`` of a calibration folder.

    Raises:
        ReportError: a file is missing or malformed, or ``fmt`` is unknown.
    """
    if fmt not in FORMATS:
        raise ReportError(f"unknown figure format {fmt!r} (known: {', '.join(FORMATS)})")
    folder = Path(folder)
    try:
        info = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ReportError(f"{folder / 'summary.json'}: cannot be read: {exc}") from exc
    tracks = _read_csv(folder / "calibration.csv")
    pixels = _read_csv(folder / "depth_pixels.csv")
    name = Path(str(info.get("input", folder))).name
    out = folder / "figures"
    with figure_style():
        fig = deviation_figure(
            tracks, info, title=f"{name}: deviation of {len(tracks)} stationary features "
            f"from their mean, against the predicted bounds (cf. Fig. 2)")
        written = [save_figure(fig, out / f"deviation.{fmt}", fmt)]
        fig = raw_depth_figure(tracks, pixels, info,
                               title=f"{name}: raw depth at {len(pixels)} grid pixels")
        written.append(save_figure(fig, out / f"raw_depth.{fmt}", fmt))
    return written
