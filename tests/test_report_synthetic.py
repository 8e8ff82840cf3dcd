"""A synthetic results folder laid out exactly as docs/ARCHITECTURE.md says ``run`` writes it.

The other report tests import :func:`make_results` from here; the tests in this
file pin the layout itself so a drift from the contract shows up in one place.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from vo_eval.io.summary import read_summary_csv, write_summary_csv
from vo_eval.schema import SUMMARY_COLUMNS

METHODS = ("unweighted", "error_weighted", "inverse_variance")
TRIALS = ("trial_01", "trial_02")
# Scale errors of L and θ12 per method: the error-weighted one is better in L (as in Fig. 8).
_SCALE = {
    "unweighted": (0.03, 0.02),
    "error_weighted": (0.012, 0.018),
    "inverse_variance": (0.01, 0.02),
}

RUN_JSON = {
    "version": "0.1.0",
    "created": "2026-12-13T16:00:00Z",
    "command": "vo-eval run datasets --out results",
    "config": {
        "prior": {"kind": "ground_truth", "seed": 0},
        "features": {"detector": "gftt", "undistort": True},
        "evaluation": {
            "vertical": "auto",
            "smoothing": "savgol",
            "smoothing_window_s": 0.15,
            "min_distance_m": 0.1,
            "min_heading_rad": 0.2,
        },
        "sensor": {"source": "default"},
    },
}


def _integrate(length: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, ...]:
    """E15: per-step (L, θ12) → world pose (Θ, X, Z), starting at the origin."""
    big_theta = np.concatenate([[0.0], np.cumsum(theta)])
    mid = big_theta[:-1] + theta / 2.0
    x = np.concatenate([[0.0], np.cumsum(-length * np.sin(mid))])
    z = np.concatenate([[0.0], np.cumsum(length * np.cos(mid))])
    return big_theta, x, z


def _quat_z(yaw: np.ndarray) -> np.ndarray:
    return np.column_stack(
        [np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)]
    )


def _write_tum(path: Path, t_s: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> None:
    q = _quat_z(yaw)
    data = np.column_stack([t_s, x, y, np.zeros_like(x), q])
    np.savetxt(path, data, fmt="%.9f", header="t tx ty tz qx qy qz qw")


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.sum(x * y) / np.sum(x * x))


def make_trial(
    trial_dir: Path, index: int, rng: np.random.Generator, n_frames: int = 300
) -> list[dict[str, object]]:
    """Write one trial's files; return its summary rows (one per method)."""
    trial_dir.mkdir(parents=True, exist_ok=True)
    fps = 30.0
    stamp_ns = (1_300_000_000_000_000_000 + np.arange(n_frames) * (1e9 / fps)).astype(np.int64)
    t_s = (stamp_ns - stamp_ns[0]) * 1e-9
    t_step = t_s[1:]
    # Drive at ~0.25 m/s while weaving; trial 2 turns harder.
    length_gt = np.full(n_frames - 1, 0.25 / fps)
    omega = (0.4 + 0.3 * index) * np.sin(2 * np.pi * t_step / 6.0) + 0.1
    theta_gt = omega / fps
    big_theta_gt, gx, gz = _integrate(length_gt, theta_gt)

    n_features = rng.integers(150, 260, size=n_frames)
    n_matches = np.clip(rng.normal(15, 5, size=n_frames).round(), 1, None).astype(int)
    n_matches[0] = 0
    fallback = np.zeros(n_frames, dtype=bool)
    drop = rng.choice(np.arange(1, n_frames), size=2 + index, replace=False)
    n_matches[drop] = 0
    fallback[drop] = True

    frames: dict[str, object] = {
        "stamp_ns": stamp_ns,
        "t_s": t_s,
        "n_features": n_features,
        "n_matches": n_matches,
        "fallback": np.where(fallback, "true", "false"),
        "prior_L_m": np.concatenate(
            [[np.nan], length_gt + rng.uniform(-0.008, 0.008, n_frames - 1)]
        ),
        "prior_theta_rad": np.concatenate(
            [[np.nan], theta_gt + rng.uniform(-0.03, 0.03, n_frames - 1)]
        ),
    }
    series: dict[str, object] = {
        "stamp_ns": stamp_ns,
        "t_s": t_s,
        "S_gt_m": np.concatenate([[0.0], np.cumsum(length_gt)]),
        "Psi_gt_rad": np.concatenate([[0.0], np.cumsum(np.abs(theta_gt))]),
        "Theta_gt_rad": big_theta_gt,
    }
    vo_cols: dict[str, object] = {}
    rows: list[dict[str, object]] = []
    s_gt = np.asarray(series["S_gt_m"])
    psi_gt = np.asarray(series["Psi_gt_rad"])
    for m in METHODS:
        sl, sh = _SCALE[m]
        length = length_gt * (1 + sl * (1 + 0.3 * index)) + rng.normal(0, 2e-4, n_frames - 1)
        theta = theta_gt * (1 + sh) + rng.normal(0, 1e-3, n_frames - 1)
        length[drop - 1] = frames["prior_L_m"][drop]  # type: ignore[index]
        big_theta, x, z = _integrate(length, theta)
        frames[f"L_m_{m}"] = np.concatenate([[np.nan], length])
        frames[f"theta12_rad_{m}"] = np.concatenate([[np.nan], theta])
        frames[f"dL_m_{m}"] = np.concatenate([[np.nan], np.full(n_frames - 1, 4e-4)])
        frames[f"dtheta12_rad_{m}"] = np.concatenate([[np.nan], np.full(n_frames - 1, 6e-4)])
        frames["eL_max_m"] = np.concatenate([[np.nan], np.full(n_frames - 1, 0.02)])
        frames["etheta_max_rad"] = np.concatenate([[np.nan], np.full(n_frames - 1, 0.05)])
        frames[f"weight_fallback_{m}"] = np.where(n_matches == 1, "true", "false")
        s_vo = np.concatenate([[0.0], np.cumsum(length)])
        e_dt = s_vo - s_gt
        e_h = big_theta - big_theta_gt
        series[f"S_vo_m_{m}"] = s_vo
        series[f"Theta_vo_rad_{m}"] = big_theta
        series[f"e_dt_m_{m}"] = e_dt
        series[f"e_h_rad_{m}"] = e_h
        vo_cols[f"vo_x_m_{m}"] = x
        vo_cols[f"vo_y_m_{m}"] = z
        vo_cols[f"vo_yaw_rad_{m}"] = big_theta
        _write_tum(trial_dir / f"traj_{m}.txt", t_s + stamp_ns[0] * 1e-9, x, z, big_theta)
        d_pct = 100 * _slope(s_gt, e_dt)
        h_pct = 100 * _slope(psi_gt, e_h)
        d_bound = 100 * 4e-4 * math.sqrt(n_frames - 1) / s_gt[-1]
        h_bound = 100 * 6e-4 * math.sqrt(n_frames - 1) / psi_gt[-1]
        ate = float(np.sqrt(np.mean((x - gx) ** 2 + (z - gz) ** 2)))
        rows.append(
            {
                "trial": trial_dir.name,
                "method": m,
                "prior": "ground_truth",
                "frames": n_frames,
                "frames_evaluated": n_frames,
                "fallback_frames": int(fallback.sum()),
                "fallback_fraction": float(fallback.sum() / (n_frames - 1)),
                "mean_matches": float(n_matches[1:].mean()),
                "gt_distance_m": float(s_gt[-1]),
                "gt_heading_rad": float(psi_gt[-1]),
                "distance_error_pct": d_pct,
                "heading_error_pct": h_pct if index == 0 else math.nan,
                "distance_bound_pct": d_bound,
                "heading_bound_pct": h_bound,
                "within_distance_bound": abs(d_pct) <= d_bound,
                "within_heading_bound": abs(h_pct) <= h_bound if index == 0 else None,
                "ate_rmse_m": ate,
                "rpe_trans_m_s": 0.002 + 0.001 * index,
                "rpe_rot_deg_s": 0.3,
                "planar_warning": index == 1,
                "distance_final_ratio_pct": 100 * e_dt[-1] / s_gt[-1],
                "heading_final_ratio_pct": 100 * e_h[-1] / psi_gt[-1],
                "distance_r2": 0.98,
                "heading_r2": 0.7,
                "drift_pct": 1.5,
                "weight_fallback_frames": int((n_matches == 1).sum()),
                "out_of_plane_m": 0.01,
                "tilt_rms_deg": 0.5,
                "detector": "gftt",
                "correspondence": "tracked",
                "vertical": "z",
                "run_label": "synthetic",
                "notes": "" if index == 0 else "heading n/a: synthetic floor, with a, comma",
            }
        )
    series.update({"gt_x_m": gx, "gt_y_m": gz, "gt_yaw_rad": big_theta_gt})
    series.update(vo_cols)
    pd.DataFrame(frames).to_csv(trial_dir / "frames.csv", index=False)
    pd.DataFrame(series).to_csv(trial_dir / "series.csv", index=False)
    _write_tum(trial_dir / "groundtruth_planar.txt", t_s + stamp_ns[0] * 1e-9, gx, gz, big_theta_gt)
    return rows


def make_results(root: Path, seed: int = 0, trials: tuple[str, ...] = TRIALS) -> Path:
    """A complete results folder (2 trials × 3 methods by default) under ``root``."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, object]] = []
    for i, trial in enumerate(trials):
        rows += make_trial(root / "trials" / trial, i, rng)
    write_summary_csv(root / "summary.csv", rows)
    (root / "run.json").write_text(json.dumps(RUN_JSON, indent=2) + "\n", encoding="utf-8")
    return root


def test_layout_follows_architecture(tmp_path: Path) -> None:
    root = make_results(tmp_path / "res")
    df = read_summary_csv(root / "summary.csv")
    assert tuple(df.columns) == SUMMARY_COLUMNS
    assert len(df) == len(TRIALS) * len(METHODS)
    for trial in TRIALS:
        d = root / "trials" / trial
        names = {p.name for p in d.iterdir()}
        assert names == {"frames.csv", "series.csv", "groundtruth_planar.txt"} | {
            f"traj_{m}.txt" for m in METHODS
        }
        frames = pd.read_csv(d / "frames.csv")
        assert list(frames.columns[:7]) == [
            "stamp_ns", "t_s", "n_features", "n_matches", "fallback", "prior_L_m",
            "prior_theta_rad",
        ]
        series = pd.read_csv(d / "series.csv")
        assert list(series.columns[:5]) == [
            "stamp_ns", "t_s", "S_gt_m", "Psi_gt_rad", "Theta_gt_rad",
        ]
        assert {f"e_dt_m_{m}" for m in METHODS} <= set(series.columns)
