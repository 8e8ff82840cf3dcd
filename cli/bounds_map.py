"""``vo-eval bounds-map``: Fig. 9, the predicted per-match errors over the field of view."""

from __future__ import annotations

from pathlib import Path

import click

from vo_eval.config import load_config
from vo_eval.paths import Output, check_io
from vo_eval.report.bounds_map_params import BoundsMapParams
from vo_eval.report.formats import FORMATS

from ._common import handle_errors

_DEFAULT = BoundsMapParams()


@click.command("bounds-map")
@click.option("--out", "-o", required=True, type=click.Path(path_type=Path),
              help="Figure file (.png, .svg or .pdf).")
@click.option("--format", "fmt", type=click.Choice(FORMATS),
              help="Figure format (default: from the --out suffix).")
@click.option("--L", "length_m", type=float, default=_DEFAULT.L_m, show_default=True,
              help="Chord length of the motion, m (paper: 1.2 cm).")
@click.option("--theta12", type=float, default=_DEFAULT.theta12_rad, show_default=True,
              help="Heading change, rad.")
@click.option("--alpha", type=float,
              help="Prior heading error α_max, rad [default: config matching.alpha_max_rad, 0.03].")
@click.option("--delta", type=float,
              help="Prior distance error δ_max, m [default: config matching.delta_max_m, 0.008].")
@click.option("--k-b", "k_b", type=float,
              help="Matching-region scale K_B [default: config matching.k_b, 1.4].")
@click.option("--config", "-c", "configs", multiple=True, type=click.Path(path_type=Path),
              help="TOML config for the camera, the sensor model and the defaults above.")
@click.option("--sensor", type=click.Path(path_type=Path), help="Sensor file (its [sensor] table).")
@click.option("--image-width", type=float, default=_DEFAULT.image_width_px, show_default=True,
              help="Image width, px (sets the horizontal field of view).")
@click.option("--z-min", type=float, default=_DEFAULT.z_min_m, show_default=True,
              help="Nearest depth, m.")
@click.option("--z-max", type=float, default=_DEFAULT.z_max_m, show_default=True,
              help="Farthest depth, m.")
@click.option("--force", is_flag=True, help="Replace OUT if it exists.")
@handle_errors
def bounds_map(
    out: Path,
    fmt: str | None,
    length_m: float,
    theta12: float,
    alpha: float | None,
    delta: float | None,
    k_b: float | None,
    configs: tuple[Path, ...],
    sensor: Path | None,
    image_width: float,
    z_min: float,
    z_max: float,
    force: bool,
) -> None:
    """Figure 9: the predicted per-match errors over the field of view.

    Writes dL (E24), eL (E32), dθ (E25), eθ (E35) over the camera's view.

    Defaults are the paper's caption: L = 1.2 cm, θ12 = 0.02 rad, α = 0.03 rad,
    δ = 0.8 cm, K_B = 1.4; the camera and sensor model come from the config.
    """
    check_io(
        [*(("--config", p) for p in configs), *([("--sensor", sensor)] if sensor else [])],
        [Output("--out", out, replace=force)],
    )
    cfg = load_config(configs, sensor=sensor)
    params = BoundsMapParams(
        L_m=length_m,
        theta12_rad=theta12,
        alpha_rad=cfg.matching.alpha_max_rad if alpha is None else alpha,
        delta_m=cfg.matching.delta_max_m if delta is None else delta,
        k_b=cfg.matching.k_b if k_b is None else k_b,
        z_min_m=z_min,
        z_max_m=z_max,
        image_width_px=image_width,
    )
    from vo_eval.report.bounds_map import write_bounds_map  # numpy, matplotlib: here

    path = write_bounds_map(out, cfg.camera, cfg.sensor, params, fmt)
    click.echo(f"wrote {path}")
