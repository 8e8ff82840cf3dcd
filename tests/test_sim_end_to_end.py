"""Simulator → ``vo_eval.runner``: a noise-free circular trial comes back as the truth.

The runner's per-trial entry point is ``evaluate_trial`` (the brief named it
``run_trial``). Every noise source is off; the VO tracks each feature into the next frame
at sub-pixel precision and reads depth at both ends from the local plane (the default
``matching.correspondence = "tracked"``), so the conventions (heading sign, extrinsic,
depth scale, clocks) and the VO itself must land within a fraction of a percent of the
exact arc lengths and heading changes — every method, inside its own predicted bound.
With the paper's re-detection the same trial reads 7–8 % short for the weighted methods
(integer corners re-detected on a floor seen at a grazing angle: see the README).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import simulated_trial

from vo_eval.config import load_config
from vo_eval.io.tum import TumSource, read_tum_trajectory
from vo_eval.sim.trajectory import frame_steps

runner = pytest.importorskip("vo_eval.runner")
Clean = tuple[Any, np.ndarray, np.ndarray]  # runner result, true L (m), true θ12 (rad)

CLEAN = {
    "simulation": {"name": "clean_circle", "seed": 1, "lead_in_s": 0.2, "max_frames": 60},
    # A circle of radius 0.4 m at 0.3 m/s: constant curvature after the start.
    "trajectory": {"kind": "oval", "oval_straight_m": 0.0, "length_m": 2.5, "speed_m_s": 0.3},
    "depth_noise": {"quantize": False, "fluctuation_raw_steps": 0.0},
    "image_noise": {"noise_sigma": 0.0},
    "groundtruth": {"position_noise_m": 0.0, "heading_noise_rad": 0.0},
    "odometry": {"slip_noise_frac": 0.0},
}


def _steps(tmp_path: Path) -> Clean:
    out = simulated_trial(tmp_path / "clean", CLEAN)
    cfg = load_config(dataset_dir=out)
    with TumSource(out, cfg) as src:
        result = runner.evaluate_trial("clean", src, cfg)
    truth = read_tum_trajectory(out / "truth.txt")
    yaw = np.unwrap(2 * np.arctan2(truth.quat_xyzw[:, 2], truth.quat_xyzw[:, 3]))
    length_true, theta_true = frame_steps(np.column_stack([truth.position_m[:, :2], yaw]))
    return result, length_true, theta_true


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> Clean:
    return _steps(tmp_path_factory.mktemp("e2e"))


def test_noise_free_circle_heading_and_unweighted_distance(
    clean: Clean,
) -> None:
    result, length_true, theta_true = clean
    assert theta_true.sum() > 1.0  # it does turn (left: positive)
    for method in result.methods:
        length, theta = result.odometry.steps(method.method)
        assert length.shape == length_true.shape
        assert method.row.fallback_frames == 0
        assert abs(theta.sum() - theta_true.sum()) < 0.01 * theta_true.sum()
        assert np.sqrt(np.mean((theta - theta_true) ** 2)) < 1e-3  # rad per frame
        if method.method.value == "unweighted":
            assert abs(length.sum() - length_true.sum()) < 0.04 * length_true.sum()
            # The run config names base_link's x as the forward axis; with y (what "auto"
            # may pick for a base_link body) every absolute heading is off by 90° and the
            # RPE is about √2 × the speed (measured 0.34 m/s, against 0.0045 m/s).
            print(f"\nRPE translation {method.row.rpe_trans_m_s:.4f} m/s")
            assert method.row.rpe_trans_m_s < 0.02


def test_noise_free_circle_every_method_within_its_bound(clean: Clean) -> None:
    result, length_true, theta_true = clean
    for method in result.methods:
        row = method.row
        length, theta = result.odometry.steps(method.method)
        # Against the exact motion, frame by frame summed, and as the evaluation reports it.
        assert abs(length.sum() / length_true.sum() - 1) < 0.01, method.method
        assert abs(theta.sum() / theta_true.sum() - 1) < 0.002, method.method
        assert abs(row.distance_error_pct) < 1.0, method.method
        assert abs(row.heading_error_pct) < 0.2, method.method
        assert row.within_distance_bound is True and row.within_heading_bound is True
