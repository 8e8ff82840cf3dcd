"""The box follows a speed change the prior missed (vo_eval/vo/odometry.py).

A robot starting and stopping at 4 m/s² to and from 1.2 m/s, filmed at 10 frames/s
(320 × 240, no wheel odometry): its step changes by 40 mm a frame while it speeds up or
slows down, five times the prior's distance box (``delta_max_m`` = 8 mm). With the
paper's re-detected matches the constant-velocity prior then matches mostly wrong
features in those frames, and their median still leans towards the prior: the distance
read 13–14 % long against the exact poses. A frame whose matches' median lies outside the
box is matched again around it while that gains matches
(``matching.prior_recentre_steps = 3``; off by default). Measured against the
simulator's exact poses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import simulated_trial

from vo_eval.config import load_config
from vo_eval.io.tum import TumSource, read_tum_trajectory
from vo_eval.runner import TrialResult, evaluate_trial
from vo_eval.sim.trajectory import frame_steps

FAST_STRAIGHT = {
    "simulation": {"name": "fast_straight", "seed": 5, "fps": 10.0},
    "trajectory": {"kind": "straight", "length_m": 4.0, "speed_m_s": 1.2, "accel_m_s2": 4.0},
}  # fmt: skip


@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulated_trial(tmp_path_factory.mktemp("speed") / "trial", FAST_STRAIGHT)


def _run(trial: Path, *sets: str) -> TrialResult:
    cfg = load_config(dataset_dir=trial, overrides=["prior.kind=constant_velocity", *sets])
    with TumSource(trial, cfg) as src:
        return evaluate_trial("speed", src, cfg)


def _distance_error_pct(trial: Path, *sets: str) -> dict[str, float]:
    """Each paper method's summed distance against the exact one, in %."""
    result = _run(trial, "matching.correspondence=redetect", *sets)
    truth = read_tum_trajectory(trial / "truth.txt")
    yaw = np.unwrap(2 * np.arctan2(truth.quat_xyzw[:, 2], truth.quat_xyzw[:, 3]))
    length, _ = frame_steps(np.column_stack([truth.position_m[:, :2], yaw]))
    path = float(length.sum())
    return {m.method.value: 100.0 * (float(result.odometry.steps(m.method)[0].sum()) - path) / path
            for m in result.methods}  # fmt: skip


def test_the_box_follows_a_speed_change_the_prior_missed(trial: Path) -> None:
    """+0.8 … +1.1 % with the box recentred (one frame of a stop within 100 ms, whose
    wrong matches' median sits inside the box, is most of it), +13.0 … +14.5 % without
    (the default: in fast turns it follows wrong matches)."""
    followed = _distance_error_pct(trial, "matching.prior_recentre_steps=3")
    stayed = _distance_error_pct(trial)
    assert all(abs(e) < 1.5 for e in followed.values()), followed
    assert all(e > 10.0 for e in stayed.values()), stayed


def test_tracked_matches_are_not_recentred(trial: Path) -> None:
    """Lucas–Kanade follows the motion from the box's centre: with tracked matches the
    priors used, the match counts and so every step are the same with and without the
    recentring."""
    followed, stayed = _run(trial, "matching.prior_recentre_steps=3"), _run(trial)
    for name in ("prior_L_m", "prior_theta_rad", "n_matches"):
        assert np.array_equal(followed.odometry.column(name), stayed.odometry.column(name),
                              equal_nan=True)
    for a, b in zip(followed.methods, stayed.methods, strict=True):
        assert np.array_equal(followed.odometry.steps(a.method)[0],
                              stayed.odometry.steps(b.method)[0], equal_nan=True)  # fmt: skip
