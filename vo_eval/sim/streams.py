"""Motion capture and wheel odometry derived from the exact motion.

Mocap: the base frame's pose at ``rate_hz`` on the mocap's own clock (a random phase
and ``time_offset_s`` relative to the camera clock), with Gaussian position noise per
axis and yaw noise. Wheel odometry: each wheel's distance per frame interval gets a
multiplicative slip error (plus optional systematic scale / wheel-base errors); the
noisy wheel distances are integrated as arcs from the identity (an ``odom`` frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vo_eval.sim.config import GroundTruthConfig, OdometryConfig
from vo_eval.sim.trajectory import Motion, chain


@dataclass(frozen=True)
class PlanarSeries:
    """Planar poses at times.

    Attributes:
        t_s: (n,) seconds on the stream's own clock, relative to the first frame.
        pose: (n, 3) ``x_m, y_m, yaw_rad``; ``z_m`` (n,) height of the base origin.
    """

    t_s: NDArray[np.float64]
    pose: NDArray[np.float64]
    z_m: NDArray[np.float64]


def mocap(motion: Motion, cfg: GroundTruthConfig, rng: np.random.Generator) -> PlanarSeries:
    """Noisy base poses sampled by the motion capture system."""
    period = 1.0 / cfg.rate_hz
    first = motion.frame_t_s[0] - cfg.margin_s + rng.uniform(0.0, period)
    n = int(np.floor((motion.frame_t_s[-1] + cfg.margin_s - first) / period)) + 1
    # Mocap stamps on a µs grid (they are written with 6 decimals).
    t_mocap = np.round((first + np.arange(n) * period + cfg.time_offset_s) * 1e6) / 1e6
    pose = motion.pose_at(t_mocap - cfg.time_offset_s)
    noise = rng.standard_normal((n, 4))
    pose[:, :2] += cfg.position_noise_m * noise[:, :2]
    pose[:, 2] += cfg.heading_noise_rad * noise[:, 3]
    return PlanarSeries(t_s=t_mocap, pose=pose, z_m=cfg.position_noise_m * noise[:, 2])


def wheel_distances(
    motion: Motion, wheel_base_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """True (right, left) wheel distances (m) per frame interval, (n−1,) each."""
    seg_dt = np.diff(motion.seg_t_s)
    arc = motion.v_m_s * seg_dt
    turn = motion.omega_rad_s * seg_dt
    # Segments belong to the frame interval they start in.
    k = np.clip(np.searchsorted(motion.frame_t_s, motion.seg_t_s[:-1], side="right") - 1, 0, None)
    n = max(len(motion.frame_t_s) - 1, 0)
    mask = k < n
    s = np.bincount(k[mask], weights=arc[mask], minlength=n)
    th = np.bincount(k[mask], weights=turn[mask], minlength=n)
    return s + 0.5 * wheel_base_m * th, s - 0.5 * wheel_base_m * th


def wheel_odometry(
    motion: Motion, cfg: OdometryConfig, wheel_base_m: float, rng: np.random.Generator
) -> PlanarSeries:
    """Wheel odometry poses (odom frame, starts at the identity) at the frame times."""
    d_r, d_l = wheel_distances(motion, wheel_base_m)
    noise = rng.standard_normal((len(d_r), 2))
    gain = 1.0 + cfg.scale_error_frac
    d_r = d_r * (gain + cfg.slip_noise_frac * noise[:, 0])
    d_l = d_l * (gain + cfg.slip_noise_frac * noise[:, 1])
    base = wheel_base_m * (1.0 + cfg.wheel_base_error_frac)
    dt = np.diff(motion.frame_t_s)
    # An arc of length s turning θ: chain() takes it as v = s/dt, ω = θ/dt over dt.
    pose = chain((0.0, 0.0, 0.0), 0.5 * (d_r + d_l) / dt, (d_r - d_l) / base / dt, dt)
    return PlanarSeries(t_s=motion.frame_t_s.copy(), pose=pose, z_m=np.zeros(len(pose)))
