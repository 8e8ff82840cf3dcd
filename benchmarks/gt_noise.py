"""Mocap noise estimated from a trial (`vo_eval.eval.groundtruth.ground_truth_noise`) on
synthetic truth with known σ, with and without motion, and what it does to S_gt and Ψ_gt.

Each case: 100 Hz mocap with Gaussian white noise (σ = 0.93 mm per axis, 2 mrad yaw:
the simulator's defaults), frames at 30 fps, the default smoothing (Savitzky–Golay,
0.15 s), ``--seeds`` noise draws. Printed per case: σ̂/σ (mean ± sd over draws) for
position and yaw; the true path and heading; the mean measured S_gt(n) and Ψ_gt(n)
(smoothed, interpolated, differenced: the evaluation's own); the predicted noise-only
path ``gt_distance_noise_m`` / ``gt_heading_noise_rad``; their ratio and whether the
percentages would be kept at ``evaluation.noise_factor`` = 10. The "at rest" row also
checks the prediction against the measured noise-only path (Monte Carlo).

    python benchmarks/gt_noise.py [--seeds 200] [--seconds 10]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from vo_eval.config import EvaluationConfig
from vo_eval.eval.groundtruth import (
    PlanarTrack,
    ground_truth_noise,
    interpolate_track,
    smooth_track,
)

SIGMA_M, SIGMA_RAD = 0.93e-3, 2e-3
Motion = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]


def _integrate(t: NDArray[np.float64], speed: NDArray[np.float64], yaw: NDArray[np.float64]
               ) -> NDArray[np.float64]:
    dt = np.diff(t, prepend=t[0])
    return np.column_stack([np.cumsum(speed * np.cos(yaw) * dt),
                            np.cumsum(speed * np.sin(yaw) * dt)])


def _ramp(t: NDArray[np.float64], rate: float, accel: float) -> NDArray[np.float64]:
    """Angle of a turn accelerating at ``accel`` to ``rate`` (piecewise quadratic)."""
    t_up = rate / accel
    return np.where(t < t_up, 0.5 * accel * t**2, 0.5 * accel * t_up**2 + rate * (t - t_up))


CASES: dict[str, Motion] = {
    "at rest": lambda t: (np.zeros((t.size, 2)), np.zeros(t.size)),
    "spin in place 0.5 rad/s": lambda t: (np.zeros((t.size, 2)), _ramp(t, 0.5, 1.0)),
    "slow creep 1 cm/s": lambda t: (np.column_stack([0.01 * t, 0 * t]), np.zeros(t.size)),
    "creep 5 cm/s": lambda t: (np.column_stack([0.05 * t, 0 * t]), np.zeros(t.size)),
    "circle 0.3 m/s, r 1.5 m": lambda t: (
        1.5 * np.column_stack([np.sin(0.2 * t), 1 - np.cos(0.2 * t)]), 0.2 * t),
    "slalom 0.3 m/s, ±0.5 rad at 0.25 Hz": lambda t: (
        _integrate(t, 0.3 + 0 * t, 0.5 * np.sin(0.5 * np.pi * t)), 0.5 * np.sin(0.5 * np.pi * t)),
    "straight 5 s, then 0.4 rad/s, 0.3 m/s": lambda t: (
        _integrate(t, 0.3 + 0 * t, np.maximum(0.4 * (t - 5.0), 0.0)),
        np.maximum(0.4 * (t - 5.0), 0.0)),
    "stop-and-go, ±2 m/s² steps": lambda t: (  # 0 → 0.3 m/s → 0 every 2 s
        _integrate(t, np.clip(np.minimum(2 * (t % 2.0), 2 * (1.8 - t % 2.0)), 0.0, 0.3), 0 * t),
        np.zeros(t.size)),
    "circle + 0.5 mm, 8 Hz wobble": lambda t: (
        1.5 * np.column_stack([np.sin(0.2 * t), 1 - np.cos(0.2 * t)])
        + 5e-4 * np.column_stack([np.sin(16 * np.pi * t), np.cos(16 * np.pi * t)]), 0.2 * t),
}


def _sums(track: PlanarTrack, frames: NDArray[np.int64], cfg: EvaluationConfig
          ) -> tuple[float, float]:
    """S_gt(n) and Ψ_gt(n) as the evaluation measures them."""
    at, valid = interpolate_track(smooth_track(track, cfg.smoothing_window_s, cfg.smoothing),
                                  frames, cfg.max_gap_s)
    assert valid.all()
    return (float(np.linalg.norm(np.diff(at.xy_m, axis=0), axis=1).sum()),
            float(np.abs(np.diff(at.yaw_rad)).sum()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=200)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    cfg = EvaluationConfig()
    stamps = np.int64(1_300_000_000_000_000_000) + np.round(
        np.arange(round(args.seconds * 100) + 1) * 1e7).astype(np.int64)
    t = (stamps - stamps[0]) * 1e-9
    frames = stamps[0] + np.round((0.05 + np.arange(int((args.seconds - 0.1) * 30))) / 30 * 1e9
                                  ).astype(np.int64)
    t_f = (frames - stamps[0]) * 1e-9
    print(f"σ = {SIGMA_M * 1e3:.2f} mm, {SIGMA_RAD * 1e3:.1f} mrad; {args.seconds:g} s; "
          f"{frames.size} frames; {args.seeds} draws; factor {cfg.noise_factor:g}")
    head = ("case", "σ̂/σ pos", "σ̂/σ yaw", "S true", "S_gt", "noise S", "ratio", "dist",
            "Ψ true", "Ψ_gt", "noise Ψ", "ratio", "head")
    print(" | ".join(head))
    rng = np.random.default_rng(11)
    for name, motion in CASES.items():
        xy, yaw = motion(t)
        xy_f = np.column_stack([np.interp(t_f, t, xy[:, 0]), np.interp(t_f, t, xy[:, 1])])
        s_true = float(np.linalg.norm(np.diff(xy_f, axis=0), axis=1).sum())
        psi_true = float(np.abs(np.diff(np.interp(t_f, t, yaw))).sum())
        pos, ang, s_gt, psi_gt, s_noise, psi_noise = ([] for _ in range(6))
        for _ in range(args.seeds):
            noisy = PlanarTrack(stamps, xy + rng.normal(0.0, SIGMA_M, xy.shape),
                                yaw + rng.normal(0.0, SIGMA_RAD, yaw.shape), np.zeros(t.size))
            est = ground_truth_noise(noisy, frames, cfg.smoothing_window_s, cfg.smoothing,
                                     cfg.max_gap_s)
            s, p = _sums(noisy, frames, cfg)
            pos.append(est.position_sigma_m / SIGMA_M)
            ang.append(est.yaw_sigma_rad / SIGMA_RAD)
            s_gt.append(s)
            psi_gt.append(p)
            s_noise.append(est.distance_m)
            psi_noise.append(est.heading_rad)
        ratio_s = np.array(s_gt) / np.array(s_noise)
        ratio_p = np.array(psi_gt) / np.array(psi_noise)
        kept_s = np.mean(ratio_s >= cfg.noise_factor)
        kept_p = np.mean(ratio_p >= cfg.noise_factor)
        print(" | ".join([
            name,
            f"{np.mean(pos):.4f} ± {np.std(pos):.4f}", f"{np.mean(ang):.4f} ± {np.std(ang):.4f}",
            f"{s_true:.4f}", f"{np.mean(s_gt):.4f}", f"{np.mean(s_noise):.4f}",
            f"{np.median(ratio_s):.1f}", f"kept {kept_s:.0%}",
            f"{psi_true:.4f}", f"{np.mean(psi_gt):.4f}", f"{np.mean(psi_noise):.4f}",
            f"{np.median(ratio_p):.1f}", f"kept {kept_p:.0%}",
        ]))
        if name == "at rest":
            # Prediction at the true σ against the measured noise-only sums (Monte Carlo).
            pred_s = np.mean(np.array(s_noise) / np.array(pos))
            pred_p = np.mean(np.array(psi_noise) / np.array(ang))
            se_s = np.std(s_gt) / np.sqrt(args.seeds)
            se_p = np.std(psi_gt) / np.sqrt(args.seeds)
            print(f"  at rest, noise-only sums: measured S {np.mean(s_gt):.5f} ± {se_s:.5f} m "
                  f"vs predicted {pred_s:.5f} m; Ψ {np.mean(psi_gt):.5f} ± {se_p:.5f} rad vs "
                  f"predicted {pred_p:.5f} rad")


if __name__ == "__main__":
    main()
