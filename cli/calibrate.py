"""``vo-eval calibrate-noise``: the sensor error model measured from a stationary capture."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import click

# The options' defaults; the module imports no library, so `--help` loads none.
from vo_eval.calibration.options import MAX_BOOTSTRAP, CalibrationOptions

from ._common import handle_errors

_DEFAULTS = CalibrationOptions()


@click.command("calibrate-noise")
@click.argument("capture", type=click.Path(path_type=Path))
@click.option("--out", "-o", required=True, type=click.Path(path_type=Path),
              help="Folder to write (calibration.csv, sensor.toml, summary.md, figures/).")
@click.option("--config", "-c", "configs", multiple=True, type=click.Path(path_type=Path),
              help="TOML config with the model to compare with; repeat to layer several.")
@click.option("--sensor", type=click.Path(path_type=Path),
              help="A sensor file ([sensor] table) to compare with instead of the config's.")
@click.option("--set", "overrides", multiple=True, metavar="SECTION.KEY=VALUE",
              help="Override one config value, e.g. --set features.detector=gftt")
@click.option("--stationary-windows", is_flag=True,
              help="Use only the stationary windows of a moving capture instead of refusing it.")
@click.option("--max-translation", type=click.FloatRange(min=0, min_open=True),
              default=_DEFAULTS.max_translation_m, show_default=True,
              help="Stationary while the ground truth stays within this distance (m).")
@click.option("--max-rotation-deg", type=click.FloatRange(min=0, min_open=True),
              default=round(math.degrees(_DEFAULTS.max_rotation_rad), 4), show_default=True,
              help="... and within this rotation (deg).")
@click.option("--max-image-change", type=click.FloatRange(min=0, min_open=True),
              default=_DEFAULTS.max_image_change, show_default=True,
              help="Without ground truth: mean grey-level change of blurred thumbnails.")
@click.option("--min-window-frames", type=click.IntRange(min=2),
              default=_DEFAULTS.min_window_frames, show_default=True,
              help="Shortest stationary window used (frames).")
@click.option("--coverage", type=click.FloatRange(0, 1, min_open=True),
              default=_DEFAULTS.coverage, show_default=True,
              help="Fraction of the tracked features the calibrated bounds hold.")
@click.option("--bootstrap", type=click.IntRange(2, MAX_BOOTSTRAP), default=_DEFAULTS.bootstrap,
              show_default=True, help="Bootstrap resamples for the uncertainties.")
@click.option("--seed", type=click.IntRange(min=0), default=_DEFAULTS.seed, show_default=True,
              help="Seed of the bootstrap.")
@click.option("--force", is_flag=True, help="Replace an existing non-empty --out.")
@click.option("--no-figures", is_flag=True, help="Write tables only.")
@handle_errors
def calibrate_noise(
    capture: Path,
    out: Path,
    configs: tuple[Path, ...],
    sensor: Path | None,
    overrides: tuple[str, ...],
    stationary_windows: bool,
    max_translation: float,
    max_rotation_deg: float,
    max_image_change: float,
    min_window_frames: int,
    coverage: float,
    bootstrap: int,
    seed: int,
    force: bool,
    no_figures: bool,
) -> None:
    """Measure the depth and feature noise of CAPTURE, recorded with the camera at rest.

    CAPTURE is a TUM RGB-D folder or a log (.mcap, .bag, rosbag2). Tracks features in 3-D, compares
    their deviations with the predicted bounds (E2/E5/E6, Fig. 2 of the paper), counts
    the raw depth values per pixel, fits dz = c z² and du = dv, and writes a sensor
    file for `vo-eval run --sensor OUT/sensor.toml`.
    """
    from vo_eval.app.calibrate import SENSOR_TOML, SUMMARY_JSON
    from vo_eval.app.calibrate import calibrate_noise as run_calibration

    opts = CalibrationOptions(
        max_translation_m=max_translation,
        max_rotation_rad=math.radians(max_rotation_deg),
        max_image_change=max_image_change,
        min_window_frames=min_window_frames,
        coverage=coverage,
        bootstrap=bootstrap,
        seed=seed,
    )
    outcome = run_calibration(
        capture, out, configs, overrides, sensor=sensor, stationary_windows=stationary_windows,
        force=force, options=opts, figures=not no_figures,
        progress=lambda m: click.echo(m, err=True), argv=sys.argv,
    )
    r = outcome.result
    cal = r.calibrated
    windows = ", ".join(f"{w.start}-{w.stop - 1}" for w in r.windows)
    click.echo(
        f"{len(r.tracks)} features tracked in {len(r.windows)} stationary window(s) "
        f"(frames {windows}; by {outcome.stationarity_by})"
    )
    tighter = json.loads((outcome.out / SUMMARY_JSON).read_text(encoding="utf-8"))["tighter"]
    click.echo(
        f"depth: c = {r.c_fit.value:.4g} ± {r.c_fit.std:.2g} /m (fit), "
        f"{100 * coverage:g} % bound {r.c_bound.value:.4g} /m; configured E2 "
        f"{r.configured_depth_coeff:.4g} /m; "
        + ("neither is tighter" if tighter == "neither" else f"{tighter} is tighter")
    )
    click.echo(
        f"within configured bounds: x {100 * r.within_configured.x:.1f} %, "
        f"y {100 * r.within_configured.y:.1f} %, z {100 * r.within_configured.z:.1f} % "
        f"(z at a fixed pixel {100 * r.within_configured.z_fixed:.1f} %)"
    )
    click.echo(
        f"sensor: quantization_coeff = {cal.quantization_coeff:.4g}, depth_error_factor = "
        f"{cal.depth_error_factor:.3g}, pixel_error_px = {cal.pixel_error_px:.3g}"
    )
    sensor_file = outcome.out / SENSOR_TOML
    click.echo(f"results: {outcome.out} (use: vo-eval run DATA --sensor {sensor_file})")
