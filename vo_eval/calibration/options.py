"""The thresholds and settings of a noise calibration."""

from __future__ import annotations

import math
from dataclasses import dataclass

from vo_eval.errors import ConfigError

# Bootstrap resamples at most: each holds an index per feature (10k × 1k features: 80 MB).
MAX_BOOTSTRAP = 10_000


@dataclass(frozen=True)
class CalibrationOptions:
    """Thresholds and settings of a noise calibration (CLI options override them).

    Attributes:
        max_translation_m: stationary while the ground-truth position stays within this
            distance of the window's first pose, m.
        max_rotation_rad: ... and its orientation within this angle, rad.
        gt_window_s: ground truth is averaged over this window around each frame, s.
        max_image_change: without ground truth, stationary while the mean absolute
            difference of blurred 1/8-size grey thumbnails stays below this, grey levels.
        min_window_frames: stationary windows shorter than this are not used.
        gate_factor: tracking gate = ``gate_factor`` × the predicted bound + ``gate_floor_m``.
        gate_floor_m: absolute part of the gate, m.
        min_track_fraction: a track must be seen in this fraction of its window's frames.
        grid_step_px: raw depth statistics on every ``grid_step_px``-th pixel.
        coverage: the calibrated bound holds this fraction of the tracked features.
        bootstrap: bootstrap resamples for the uncertainties.
        seed: seed of the bootstrap.
    """

    max_translation_m: float = 0.01
    max_rotation_rad: float = 0.01
    gt_window_s: float = 0.5
    max_image_change: float = 2.0
    min_window_frames: int = 20
    gate_factor: float = 3.0
    gate_floor_m: float = 0.002
    min_track_fraction: float = 0.8
    grid_step_px: int = 16
    coverage: float = 0.95
    bootstrap: int = 500
    seed: int = 0

    def __post_init__(self) -> None:
        positive = ("max_translation_m", "max_rotation_rad", "gt_window_s", "max_image_change",
                    "gate_factor", "min_window_frames", "grid_step_px", "bootstrap")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"calibration option {name} must be > 0, got {value!r}")
        if not self.gate_floor_m >= 0:
            raise ConfigError(
                f"calibration option gate_floor_m must be >= 0, got {self.gate_floor_m!r}"
            )
        if not 2 <= self.bootstrap <= MAX_BOOTSTRAP:  # each resample holds every feature
            raise ConfigError(
                f"calibration option bootstrap must be in [2, {MAX_BOOTSTRAP}], "
                f"got {self.bootstrap!r}"
            )
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ConfigError(f"calibration option seed must be an integer >= 0, got {self.seed!r}")
        for name in ("min_track_fraction", "coverage"):
            value = getattr(self, name)
            if not 0 < value <= 1:
                raise ConfigError(f"calibration option {name} must be in (0, 1], got {value!r}")
