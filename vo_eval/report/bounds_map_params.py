"""The parameters of Fig. 9 (:mod:`vo_eval.report.bounds_map`), apart from the module that
draws it so that ``vo-eval bounds-map --help`` shows their defaults without loading numpy
or matplotlib."""

from __future__ import annotations

import math
from dataclasses import dataclass

from vo_eval.errors import ReportError


@dataclass(frozen=True)
class BoundsMapParams:
    """The motion, prior box and grid of Fig. 9 (defaults: the paper's caption).

    Attributes:
        L_m: chord length of the motion (and the prior), m (caption: 1.2 cm).
        theta12_rad: heading change, rad (caption: 0.02).
        alpha_rad: prior heading error half-width α_max, rad (caption: 0.03).
        delta_m: prior distance error half-width δ_max, m (caption: 0.8 cm).
        k_b: matching-region scale K_B (caption: 1.4).
        z_min_m, z_max_m: depth range, m.
        image_width_px: image width for the horizontal field of view, px.
        n_x, n_z: grid samples across and along the view.
    """

    L_m: float = 0.012
    theta12_rad: float = 0.02
    alpha_rad: float = 0.03
    delta_m: float = 0.008
    k_b: float = 1.4
    z_min_m: float = 0.5
    z_max_m: float = 5.0
    image_width_px: float = 640.0
    n_x: int = 161
    n_z: int = 181

    def validate(self, cx_px: float | None = None) -> None:
        """Raise :class:`ReportError` naming the first unusable value and its range (a
        frame's motion, an indoor sensor's depths, an image a camera makes; with the
        camera's ``cx_px``, the principal point must lie inside the image)."""
        checks = (
            ("L", self.L_m, 0.0 <= self.L_m <= 1.0, "[0, 1] m"),
            ("delta", self.delta_m, 0.0 <= self.delta_m <= 1.0, "[0, 1] m"),
            ("alpha", self.alpha_rad, 0.0 <= self.alpha_rad < math.pi / 2, "[0, π/2) rad"),
            ("k_b", self.k_b, 0.0 < self.k_b <= 100.0, "(0, 100]"),
            ("z_min", self.z_min_m, 0.0 < self.z_min_m <= 100.0, "(0, 100] m"),
            ("z_max", self.z_max_m, self.z_min_m < self.z_max_m <= 100.0, "(z_min, 100] m"),
            ("image_width", self.image_width_px, 16.0 <= self.image_width_px <= 16384.0,
             "[16, 16384] px"),
            ("theta12", self.theta12_rad, abs(self.theta12_rad) < math.pi / 2,
             "(-π/2, π/2) rad"),
        )  # fmt: skip
        for name, value, ok, allowed in checks:
            if not (ok and math.isfinite(value)):
                raise ReportError(f"bounds map: {name} = {value!r} is out of range {allowed}")
        if cx_px is not None and not 0.0 < cx_px < self.image_width_px:
            raise ReportError(
                f"bounds map: the camera's cx = {cx_px:g} px is outside an image "
                f"{self.image_width_px:g} px wide (set --image-width to the camera's width)"
            )
        if self.n_x < 2 or self.n_z < 2:
            raise ReportError(f"bounds map: grid {self.n_x}×{self.n_z} needs ≥ 2 samples a side")
