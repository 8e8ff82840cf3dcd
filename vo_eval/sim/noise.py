"""Kinect-v1-like depth noise and colour image degradation.

Depth (Section III of the paper): the sensor measures disparity in integer steps, so
depth is ``z = 1 / (c n)`` for integer ``n``, which makes the quantisation step
``Qz = z(n) − z(n+1) ≈ c z²`` (E1, ``c`` = ``quantization_coeff`` in 1/m). Each pixel
additionally fluctuates by a uniform offset of ``± fluctuation_raw_steps`` disparity
steps before rounding (±1.5 gives the up to four consecutive raw values the paper saw).
The largest error of a reading is therefore ``(fluctuation + ½) Qz``. Pixels have no
reading outside ``[depth_min, depth_max]``, where the incidence angle exceeds
``grazing_max_deg``, and next to depth discontinuities (object edges).
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np
from numpy.typing import NDArray

from vo_eval.sim.config import DepthNoiseConfig, ImageNoiseConfig

F32 = np.float32


def max_depth_error_factor(cfg: DepthNoiseConfig) -> float:
    """Largest |error| of a reading in units of Qz (the E2 factor the injected noise implies)."""
    return (0.5 if cfg.quantize else 0.0) + cfg.fluctuation_raw_steps


def noisy_depth(
    depth_m: NDArray[np.float32],
    cos_incidence: NDArray[np.float32],
    cfg: DepthNoiseConfig,
    rng: np.random.Generator,
) -> NDArray[np.float32]:
    """Measured depth (H, W) float32 in m, 0 where the sensor gives no reading."""
    z = depth_m
    if cfg.quantize or cfg.fluctuation_raw_steps > 0:
        steps = F32(1.0 / cfg.quantization_coeff) / z  # disparity in quantisation steps
        if cfg.fluctuation_raw_steps > 0:
            u = rng.random(z.shape, dtype=F32)
            steps = steps + F32(2.0 * cfg.fluctuation_raw_steps) * (u - F32(0.5))
        if cfg.quantize:
            steps = np.rint(steps)
        with np.errstate(divide="ignore"):
            z = F32(1.0 / cfg.quantization_coeff) / steps
    invalid = (z < cfg.depth_min_m) | (z > cfg.depth_max_m)  # also catches ±inf
    if cfg.grazing_max_deg < 90.0:
        invalid |= cos_incidence < F32(math.cos(math.radians(cfg.grazing_max_deg)))
    if cfg.edge_dropout_px > 0:
        invalid |= edge_mask(depth_m, cfg.edge_jump_rel, cfg.edge_dropout_px)
    return np.where(invalid, F32(0.0), z)


def edge_mask(depth_m: NDArray[np.float32], jump_rel: float, width_px: int) -> NDArray[np.bool_]:
    """(H, W) True within ``width_px`` of a jump larger than ``jump_rel · z`` between neighbours."""
    z = depth_m
    thr = F32(jump_rel)
    jump_x = np.abs(z[:, 1:] - z[:, :-1]) > thr * np.minimum(z[:, 1:], z[:, :-1])
    jump_y = np.abs(z[1:, :] - z[:-1, :]) > thr * np.minimum(z[1:, :], z[:-1, :])
    mask = np.zeros(z.shape, dtype=np.uint8)
    mask[:, 1:] |= jump_x
    mask[:, :-1] |= jump_x
    mask[1:, :] |= jump_y
    mask[:-1, :] |= jump_y
    if width_px > 1:
        k = 2 * width_px - 1
        mask = np.asarray(cv2.dilate(mask, np.ones((k, k), np.uint8)), dtype=np.uint8)
    return mask.astype(bool)


def to_raw(depth_m: NDArray[np.float32], scale: float) -> NDArray[np.uint16]:
    """16-bit PNG values ``round(z · scale)`` (0 = no reading)."""
    raw = np.rint(depth_m * F32(scale))
    return np.asarray(np.clip(raw, 0, 65535), dtype=np.uint16)


_TABLE_SIZE = 65536


@functools.lru_cache(maxsize=8)
def rounded_gaussian_table(sigma: float) -> NDArray[np.int16]:
    """Inverse CDF of ``round(σ n)``, n ~ N(0, 1), sampled at 2¹⁶ equal-probability steps.

    Adding Gaussian noise to an integer image and rounding equals adding ``round(σ n)``,
    so a uniform 16-bit index into this table draws the exact rounded noise (to 2⁻¹⁶),
    several times faster than drawing floats.
    """
    kmax = math.ceil(8 * sigma) + 1
    ks = np.arange(-kmax, kmax + 1)
    cdf = np.array([0.5 * (1 + math.erf((k + 0.5) / (sigma * math.sqrt(2)))) for k in ks])
    edges = np.rint(cdf * _TABLE_SIZE).astype(np.int64)
    counts = np.diff(np.concatenate([[0], edges]))
    counts[-1] += _TABLE_SIZE - counts.sum()
    return np.repeat(ks, counts).astype(np.int16)


def degrade_image(
    bgr: NDArray[np.uint8], cfg: ImageNoiseConfig, rng: np.random.Generator
) -> NDArray[np.uint8]:
    """Blur (Gaussian, σ px) then additive Gaussian noise (σ grey levels), rounded and saturated."""
    img = bgr
    if cfg.blur_sigma_px > 0:
        img = np.asarray(cv2.GaussianBlur(img, (0, 0), cfg.blur_sigma_px), dtype=np.uint8)
    if cfg.noise_sigma > 0:
        table = rounded_gaussian_table(cfg.noise_sigma)
        noise = np.take(table, rng.integers(0, _TABLE_SIZE, size=img.shape, dtype=np.uint16))
        img = np.asarray(cv2.add(img, noise, dtype=cv2.CV_8U), dtype=np.uint8)  # saturating
    return img
