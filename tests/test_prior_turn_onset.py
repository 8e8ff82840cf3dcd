"""The default constant-velocity prior follows a fast turn's onset (vo_eval/vo/odometry.py).

A robot at 0.9 m/s turning onto a half circle of 0.48 m at 15 frames/s (320 × 240, no
wheel odometry): its turn rate grows by ~25 mrad a frame, each frame, as the curvature
ramps in. The prior predicts a frame's heading change from the last well-matched frame;
with the last 5 averaged it lagged 2.5 frames behind, beyond the matching box
(``alpha_max_rad`` = 0.03), the matches collapsed to a few wrong ones and froze the prior
for the rest of the turn: the heading read 91 % short (0.27 of 3.14 rad), against
+0.03 % now. At 10 frames/s even the last frame's prediction misses the box; a frame
whose matches collapse is then matched again with the box slid along the heading.
Measured against the simulator's exact poses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import simulated_trial

from vo_eval.config import load_config
from vo_eval.io.tum import TumSource, read_tum_trajectory
from vo_eval.runner import evaluate_trial
from vo_eval.schema import SummaryRow
from vo_eval.sim.trajectory import frame_steps

FAST_TURN = {
    "simulation": {"name": "fast_turn", "seed": 33, "fps": 15.0, "lead_in_s": 0.1,
                   "max_frames": 58},
    "trajectory": {"kind": "oval", "length_m": 6.0, "oval_straight_m": 1.5,
                   "speed_m_s": 0.9, "accel_m_s2": 0.8, "max_turn_rate_rad_s": 2.0},
    "camera": {"width_px": 320, "height_px": 240, "fx": 260.0, "fy": 260.0, "cx": 160.0,
               "cy": 120.0},
    "groundtruth": {"position_noise_m": 0.0, "heading_noise_rad": 0.0},
}  # fmt: skip


@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulated_trial(tmp_path_factory.mktemp("turn") / "trial", FAST_TURN)


@pytest.fixture(scope="module")
def slow_camera(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same turn filmed at 10 frames/s: the rate grows ~56 mrad a frame, each frame,
    beyond even the last frame's prediction (the box is ±30 mrad)."""
    table = {**FAST_TURN, "simulation": {**FAST_TURN["simulation"], "fps": 10.0,
                                         "max_frames": 40}}  # fmt: skip
    return simulated_trial(tmp_path_factory.mktemp("turn10") / "trial", table)


def _heading(
    trial: Path, window_frames: int | None, *sets: str
) -> tuple[float, float, str]:
    """The error-weighted VO's total heading change, the exact one, and its notes."""
    turned, truth, row = _trial(trial, window_frames, *sets)
    return turned, truth, row.notes


def _trial(
    trial: Path, window_frames: int | None, *sets: str
) -> tuple[float, float, SummaryRow]:
    """The error-weighted VO's total heading change, the exact one, and its summary row."""
    overrides = ["prior.kind=constant_velocity", *sets]
    if window_frames is not None:
        overrides.append(f"prior.window_frames={window_frames}")
    cfg = load_config(dataset_dir=trial, overrides=overrides)
    with TumSource(trial, cfg) as src:
        result = evaluate_trial("turn", src, cfg)
    truth = read_tum_trajectory(trial / "truth.txt")
    yaw = np.unwrap(2 * np.arctan2(truth.quat_xyzw[:, 2], truth.quat_xyzw[:, 3]))
    _, theta_true = frame_steps(np.column_stack([truth.position_m[:, :2], yaw]))
    method = next(m for m in result.methods if m.method.value == "error_weighted")
    _, theta = result.odometry.steps(method.method)
    return float(theta.sum()), float(theta_true.sum()), method.row


def test_the_default_prior_keeps_lock_through_a_fast_turn_onset(trial: Path) -> None:
    turned, truth, notes = _heading(trial, None)
    assert truth > 1.5  # most of the half circle
    assert abs(turned - truth) < 0.01 * truth
    assert "had only 1–9 matches" not in notes


def test_a_five_frame_average_lags_the_onset_and_says_it_lost_lock(trial: Path) -> None:
    turned, truth, notes = _heading(trial, 5, "matching.prior_search_steps=0")
    assert turned < 0.5 * truth  # the turn read far short
    assert "the prior has probably missed the motion there" in notes
    # the search finds the turn even behind the lagging average
    searched, _, notes = _heading(trial, 5)
    assert abs(searched - truth) < 0.01 * truth and "had only 1–9 matches" not in notes


def test_a_lost_lock_claims_no_bound(trial: Path) -> None:
    """The bound predicts the error of right matches: a trial whose steps rest on a few,
    likely wrong, matches over more than 5 % of it claims neither within flag."""
    _, _, lost = _trial(trial, 5, "matching.prior_search_steps=0")
    assert lost.within_distance_bound is None and lost.within_heading_bound is None
    assert "on a few, likely wrong, matches: within-bound not claimed" in lost.notes
    _, _, kept = _trial(trial, None)
    assert kept.within_distance_bound is not None and kept.within_heading_bound is not None
    assert "within-bound not claimed" not in kept.notes


def test_at_10_frames_a_second_the_box_slides_onto_the_turn(slow_camera: Path) -> None:
    """The frames whose matches collapse are matched again with the prior's heading moved
    by ±2 α_max, ±4 α_max, ±6 α_max; without that search the turn reads far short."""
    turned, truth, notes = _heading(slow_camera, None)
    assert truth > 1.0
    assert abs(turned - truth) < 0.01 * truth
    assert "had only 1–9 matches" not in notes
    unsearched, _, _ = _heading(slow_camera, None, "matching.prior_search_steps=0")
    assert abs(unsearched - truth) > 0.05 * truth
