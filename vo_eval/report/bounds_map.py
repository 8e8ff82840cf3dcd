"""Fig. 9: the predicted per-match errors over the camera's field of view.

For a previous-frame feature at ``(x, z)`` (in the level plane y = 0) and a robot
motion ``(L, θ12)`` that is also the prior, the feature's current location is E18
(:func:`~vo_eval.vo.kinematics.predict_features`); both locations get their errors from
the sensor model (:func:`~vo_eval.vo.sensor.location_errors_m`, E5/E2), the match its
1-pt solution (E12/E13), and then

- dL (E24) and dθ = dθ12 (E25) from :func:`~vo_eval.vo.bounds.correct_match_bounds`;
- the matching region (E22) from the prior box ``|δ| ≤ δ_max, |α| ≤ α_max``
  (:func:`~vo_eval.vo.matching.max_prior_displacement`,
  :func:`~vo_eval.vo.matching.matching_region`),
  and from it eL (E32) and eθ (E35, exact over the region's corners) from
  :func:`~vo_eval.vo.bounds.incorrect_match_bounds`.

No equation is restated here: this module only lays the core's functions over a grid.
The field of view is ``x ∈ [−z c_x/f_x, z (W − c_x)/f_x]``, W the image width in pixels
(the camera config has no width; 640 px, the Kinect's and TUM's, by default).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from vo_eval.config import CameraConfig, SensorConfig
from vo_eval.errors import ReportError
from vo_eval.report.bounds_map_params import BoundsMapParams
from vo_eval.report.figures import FORMATS, figure_style, save_figure
from vo_eval.vo.bounds import correct_match_bounds, incorrect_match_bounds
from vo_eval.vo.kinematics import predict_features, solve_one_point
from vo_eval.vo.matching import matching_region, max_prior_displacement
from vo_eval.vo.sensor import location_errors_m

FloatGrid = np.ndarray[Any, np.dtype[np.float64]]


@dataclass(frozen=True)
class BoundsMap:
    """Fig. 9 on a grid over the field of view; every array (n_z, n_x), rows at one depth.

    Attributes:
        x_m, z_m: previous-frame feature location in the level plane, m (columns are
            pixel columns 0…W, so the grid fills the view exactly).
        dL_m: E24, m.  eL_m: E32, m.  dtheta_rad: E25, rad.  etheta_rad: E35, rad.
        params: what was computed.
        camera_label: for the caption (focal length and principal point).
    """

    x_m: FloatGrid
    z_m: FloatGrid
    dL_m: FloatGrid
    eL_m: FloatGrid
    dtheta_rad: FloatGrid
    etheta_rad: FloatGrid
    params: BoundsMapParams
    camera_label: str


def compute_bounds_map(
    camera: CameraConfig, sensor: SensorConfig, params: BoundsMapParams | None = None
) -> BoundsMap:
    """Evaluate dL, eL, dθ, eθ over the field of view (module docstring).

    Raises:
        ReportError: a parameter is out of range.
    """
    p = params or BoundsMapParams()
    p.validate(camera.cx)
    # A grid over (pixel column, depth) so the view's edges are grid lines, not staircases.
    us = np.linspace(0.0, p.image_width_px, p.n_x)
    zs = np.linspace(p.z_min_m, p.z_max_m, p.n_z)
    u_grid, z_grid = np.meshgrid(us, zs)
    x_grid = z_grid * (u_grid - camera.cx) / camera.fx  # E3

    prev = np.column_stack([x_grid.ravel(), z_grid.ravel()])
    cur = predict_features(prev, p.L_m, p.theta12_rad)
    zeros = np.zeros(prev.shape[0])
    err_prev = location_errors_m(np.column_stack([prev[:, 0], zeros, prev[:, 1]]), camera, sensor)
    err_cur = location_errors_m(np.column_stack([cur[:, 0], zeros, cur[:, 1]]), camera, sensor)
    sol = solve_one_point(prev, cur)
    correct = correct_match_bounds(prev, cur, err_prev[:, [0, 2]], err_cur[:, [0, 2]], sol)
    disp = max_prior_displacement(prev, p.L_m, p.theta12_rad, p.delta_m, p.alpha_rad)
    eps = matching_region(err_prev, disp, p.k_b)
    wrong = incorrect_match_bounds(prev, cur, eps[:, 0], eps[:, 2], sol)

    def grid(values: np.ndarray[Any, Any]) -> FloatGrid:
        out: FloatGrid = values.reshape(x_grid.shape)
        return out

    return BoundsMap(
        x_m=x_grid,
        z_m=z_grid,
        dL_m=grid(correct.d_L_m),
        eL_m=grid(wrong.eL_e32),
        dtheta_rad=grid(correct.d_theta12),
        etheta_rad=grid(wrong.etheta_e35),
        params=p,
        camera_label=f"fx = {camera.fx:g} px, cx = {camera.cx:g} px, W = {p.image_width_px:g} px",
    )


_PANELS = (
    ("dL_m", 100.0, r"(a) $d_L$, correct matches (E24)", "cm"),
    ("eL_m", 100.0, r"(b) $e_L$, incorrect matches (E32)", "cm"),
    ("dtheta_rad", 1.0, r"(c) $d_\theta$, correct matches (E25)", "rad"),
    ("etheta_rad", 1.0, r"(d) $e_\theta$, incorrect matches (E35)", "rad"),
)


def plot_bounds_panel(ax: Axes, bmap: BoundsMap, quantity: str) -> None:
    """One Fig. 9 panel: filled contours of ``quantity`` over x (m) and z (m) with a colour bar.

    Args:
        ax: target Axes (its figure gets the colour bar).
        bmap: from :func:`compute_bounds_map`.
        quantity: ``dL_m``, ``eL_m``, ``dtheta_rad`` or ``etheta_rad``.
    """
    panel = next((pn for pn in _PANELS if pn[0] == quantity), None)
    if panel is None:
        known = ", ".join(pn[0] for pn in _PANELS)
        raise ReportError(f"unknown bounds-map quantity {quantity!r} (known: {known})")
    _, scale, title, unit = panel
    values = getattr(bmap, quantity) * scale
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        raise ReportError(f"bounds map: {quantity} is undefined everywhere in the view")
    lo, hi = float(finite.min()), float(finite.max())
    if hi <= lo:  # a constant field: give contourf a non-empty range
        lo, hi = lo - 0.5, hi + 0.5
    levels = MaxNLocator(nbins=12).tick_values(lo, hi)
    filled = ax.contourf(bmap.x_m, bmap.z_m, values, levels=levels, cmap="viridis")
    lines = ax.contour(bmap.x_m, bmap.z_m, values, levels=levels[1:-1:2], colors="white",
                       linewidths=0.5, alpha=0.8)
    ax.clabel(lines, fmt="%g", fontsize=7, colors="white")
    bar = ax.get_figure().colorbar(filled, ax=ax, pad=0.02)  # type: ignore[union-attr]
    bar.set_label(f"{title.split(',')[0][4:]} ({unit})")
    ax.set_title(title)
    ax.set_xlabel("lateral position x (m)")
    ax.set_ylabel("depth z (m)")
    ax.set_aspect("equal", adjustable="box")
    ax.grid(False)


def bounds_map_figure(bmap: BoundsMap) -> Figure:
    """Fig. 9: the four panels on one sheet, parameters in the title."""
    p = bmap.params
    fig = Figure(figsize=(10.0, 7.6), layout="constrained")
    axes = fig.subplots(2, 2)
    for ax, (quantity, *_rest) in zip(axes.ravel(), _PANELS, strict=True):
        plot_bounds_panel(ax, bmap, quantity)
    fig.suptitle(
        "Predicted per-match errors over the field of view (cf. Fig. 9)\n"
        rf"$L$ = {100 * p.L_m:g} cm, $\theta_{{12}}$ = {p.theta12_rad:g} rad, "
        rf"$\alpha$ = {p.alpha_rad:g} rad, $\delta$ = {100 * p.delta_m:g} cm, "
        rf"$K_B$ = {p.k_b:g}; {bmap.camera_label}"
    )
    return fig


def write_bounds_map(
    out: Path,
    camera: CameraConfig,
    sensor: SensorConfig,
    params: BoundsMapParams | None = None,
    fmt: str | None = None,
) -> Path:
    """Compute and write Fig. 9 to ``out``; the format is ``fmt`` or ``out``'s suffix.

    Raises:
        ReportError: unknown format, a parameter out of range, or the file cannot be written.
    """
    out = Path(out)
    named = out.suffix.lstrip(".").lower()
    if fmt and named in FORMATS and named != fmt:
        raise ReportError(
            f"{out}: --format {fmt} would write {fmt.upper()} into a .{named} file; "
            f"name it {out.with_suffix('.' + fmt).name} or leave --format out"
        )
    fmt = fmt or named
    if fmt not in FORMATS:
        raise ReportError(
            f"{out}: figure format {fmt or '(none)'!r} unknown (known: {', '.join(FORMATS)}); "
            "use --format or a .png/.svg/.pdf file name"
        )
    bmap = compute_bounds_map(camera, sensor, params)
    with figure_style():
        return save_figure(bounds_map_figure(bmap), out, fmt)
