"""The calibrated sensor model and how the features sit within the bounds
(the end of :mod:`vo_eval.calibration`): ``du = dv``, E2's factor, a :class:`SensorConfig`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from vo_eval.calibration.fits import (
    Estimate,
    coverage_quantile,
    fit_depth_coefficient,
    quantization_from_steps,
    robust_location,
)
from vo_eval.calibration.options import CalibrationOptions
from vo_eval.calibration.raw_depth import PixelStats
from vo_eval.calibration.stationarity import Window
from vo_eval.calibration.tracking import TrackStats
from vo_eval.config import CameraConfig, SensorConfig
from vo_eval.errors import EvaluationError
from vo_eval.vo.sensor import location_errors_m

FloatArray = NDArray[np.float64]

# A detector on the integer pixel grid (GFTT, FAST) rounds every location by up to
# ±0.5 px; a camera at rest shows none of that as jitter, so a calibrated pixel error
# never goes below it.
PIXEL_GRID_FLOOR_PX = 0.5


@dataclass(frozen=True)
class Within:
    """Fraction of tracked features within the bound: per axis, all three, and the depth
    at a fixed pixel (``z_fixed``, the sensor model's own claim)."""

    x: float
    y: float
    z: float
    all: float
    z_fixed: float

    @staticmethod
    def of(tracks: TrackStats, bound_m: FloatArray) -> Within:
        """Compare ``tracks`` with (M, 3) bounds ``[dx, dy, dz]``."""
        if len(tracks) == 0:
            return Within(math.nan, math.nan, math.nan, math.nan, math.nan)
        flags = tracks.max_dev_m <= bound_m
        f = flags.mean(axis=0)
        ok = np.isfinite(tracks.dev_z_fixed_m)
        fixed = float(np.mean(tracks.dev_z_fixed_m[ok] <= bound_m[ok, 2])) if ok.any() else math.nan
        return Within(float(f[0]), float(f[1]), float(f[2]), float(flags.all(axis=1).mean()), fixed)


def bounds_at(xyz_m: FloatArray, camera: CameraConfig, sensor: SensorConfig) -> FloatArray:
    """(M, 3) predicted bounds ``[dx, dy, dz]`` (E5, E6, E2) at the features' mean locations."""
    return location_errors_m(xyz_m, camera, sensor)


@dataclass(frozen=True)
class NoiseCalibration:
    """The result of a noise calibration.

    Attributes:
        tracks: per-feature statistics.
        pixels: raw depth statistics on the grid.
        windows: the stationary windows used.
        configured: the sensor model the capture was compared with.
        calibrated: the sensor model measured here (for ``sensor.toml``).
        c_fit: robust fit of the maximum depth deviation at a fixed pixel
            ``dev_z = c z²``, 1/m.
        c_bound: the ``coverage`` quantile of ``dev_z/z²`` — the E2 bound coefficient, 1/m.
        q_steps: E1's coefficient from the raw steps, 1/m.
        du_fit, du_bound: robust typical and ``coverage`` bound of the pooled du, dv, px.
        bound_configured, bound_calibrated: (M, 3) predicted bounds at each feature, m.
        within_configured, within_calibrated: fractions within those bounds.
        coverage: the coverage used.
        notes: remarks for the summary.
    """

    tracks: TrackStats
    pixels: PixelStats
    windows: tuple[Window, ...]
    configured: SensorConfig
    calibrated: SensorConfig
    c_fit: Estimate
    c_bound: Estimate
    q_steps: Estimate
    du_fit: Estimate
    du_bound: Estimate
    bound_configured: FloatArray
    bound_calibrated: FloatArray
    within_configured: Within
    within_calibrated: Within
    coverage: float
    notes: tuple[str, ...] = field(default=())

    @property
    def configured_depth_coeff(self) -> float:
        """E2 slope of the configured model, ``factor · q``, 1/m."""
        return self.configured.depth_error_factor * self.configured.quantization_coeff

    @property
    def calibrated_depth_coeff(self) -> float:
        """E2 slope of the calibrated model, 1/m."""
        return self.calibrated.depth_error_factor * self.calibrated.quantization_coeff


def summarise(
    tracks: TrackStats,
    pixels: PixelStats,
    windows: tuple[Window, ...],
    camera: CameraConfig,
    sensor: SensorConfig,
    opts: CalibrationOptions,
    source: str,
    min_tracks: int = 10,
) -> NoiseCalibration:
    """Fit the noise model to the statistics and build the calibrated sensor model.

    The calibrated E2 slope is ``c_bound`` (a bound, like the paper's ``4 Qz``, not the
    typical ``c_fit``): ``quantization_coeff`` is ``q_steps`` when the raw steps could
    be measured (else the configured one) and ``depth_error_factor = c_bound / q``.
    The pixel error is the ``coverage`` bound of du, dv, at least
    :data:`PIXEL_GRID_FLOOR_PX`. Everything a stationary capture cannot see is copied.

    Raises:
        EvaluationError: fewer than ``min_tracks`` features were tracked.
    """
    if len(tracks) < min_tracks:
        raise EvaluationError(
            f"{source}: only {len(tracks)} features were tracked through their stationary "
            f"window (need {min_tracks}); is the scene textured and inside the depth range "
            f"[{sensor.depth_min_m:g}, {sensor.depth_max_m:g}] m?"
        )
    notes: list[str] = []
    # E2 describes the depth of one pixel: fit the deviation at each track's modal pixel.
    z = tracks.xyz_m[:, 2]
    dev_z = tracks.dev_z_fixed_m
    c_fit = fit_depth_coefficient(z, dev_z, opts.bootstrap, opts.seed)
    c_bound = coverage_quantile(dev_z / z**2, opts.coverage, opts.bootstrap, opts.seed + 1)
    q_steps = quantization_from_steps(pixels, camera.depth_scale)
    pix = tracks.pixel_dev_px.ravel()
    du_fit = robust_location(pix, opts.bootstrap, opts.seed + 2)
    du_bound = coverage_quantile(pix, opts.coverage, opts.bootstrap, opts.seed + 3)
    measured_q = math.isfinite(q_steps.value) and q_steps.value > 0
    q = q_steps.value if measured_q else sensor.quantization_coeff
    if not measured_q:
        notes.append(
            "E1 quantisation could not be measured (no pixel with raw steps of 5 or more "
            "units); the configured quantization_coeff is kept."
        )
    pixel_error = du_bound.value if math.isfinite(du_bound.value) else sensor.pixel_error_px
    if pixel_error < PIXEL_GRID_FLOOR_PX:
        notes.append(
            f"Measured pixel jitter {pixel_error:.2f} px is below the ±{PIXEL_GRID_FLOOR_PX} px "
            f"rounding of an integer-grid detector, which a still camera cannot reveal; "
            f"pixel_error_px = {PIXEL_GRID_FLOOR_PX} is written."
        )
        pixel_error = PIXEL_GRID_FLOOR_PX
    factor = c_bound.value / q
    if not factor > 0:
        # Every tracked depth constant (an exact sensor): a bound of zero would divide by
        # zero in the weighting; 1e-6 Qz is "exact" as in the simulator's files.
        notes.append("No depth deviation was measured; depth_error_factor = 1e-6 is written.")
        factor = 1e-6
    calibrated = dataclasses.replace(
        sensor,
        quantization_coeff=float(q),
        depth_error_factor=float(factor),
        pixel_error_px=float(pixel_error),
        source=source,
    )
    b_conf = bounds_at(tracks.xyz_m, camera, sensor)
    b_cal = bounds_at(tracks.xyz_m, camera, calibrated)
    return NoiseCalibration(
        tracks=tracks,
        pixels=pixels,
        windows=windows,
        configured=sensor,
        calibrated=calibrated,
        c_fit=c_fit,
        c_bound=c_bound,
        q_steps=q_steps,
        du_fit=du_fit,
        du_bound=du_bound,
        bound_configured=b_conf,
        bound_calibrated=b_cal,
        within_configured=Within.of(tracks, b_conf),
        within_calibrated=Within.of(tracks, b_cal),
        coverage=opts.coverage,
        notes=tuple(notes),
    )
