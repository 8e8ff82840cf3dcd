"""vo_eval/eval/baselines.py: cv2.Odometry on the VO's frames as the row ``opencv_rgbd``."""

from __future__ import annotations

import csv
import importlib.util
import itertools
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import simulated_trial
from vo_eval.cli import main

from vo_eval.config import CameraConfig, ExtrinsicConfig, SensorConfig, load_config
from vo_eval.eval.baselines import OdometryKind, OpenCvOdometry, planar_poses
from vo_eval.eval.evaluation import pose_estimate
from vo_eval.frames import RGBDFrame
from vo_eval.io.tum import TumSource
from vo_eval.runner import evaluate_trial, logged_camera

ROOT = Path(__file__).resolve().parents[1]
CAMERA = CameraConfig(fx=150.0, fy=150.0, cx=80.0, cy=60.0, distortion=())


def _ry(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _pose(rot: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rot, t
    return out


def test_a_left_turn_is_positive_heading_and_forward_is_z() -> None:
    # Optical frame: y down, so a left turn (counter-clockwise seen from above, about
    # up = −y) by ψ is the rotation Ry(−ψ); the camera then moved 0.2 m forward (+z) and
    # 0.05 m right (+x) in the first camera's frame.
    psi = 0.3
    cam = np.stack([np.eye(4), _pose(_ry(-psi), np.array([0.05, 0.01, 0.2]))])
    poses = planar_poses(cam, ExtrinsicConfig())
    np.testing.assert_allclose(poses, [[0, 0, 0], [psi, 0.05, 0.2]], atol=1e-12)


def test_a_pitched_offset_camera_gives_the_base_frame_motion() -> None:
    # The robot (level base frame: x right, y down, z forward) turns left by 0.4 rad and
    # ends at X = −0.1, Z = 0.3; the camera is pitched down 0.3 rad, rolled 0.05 rad and
    # mounted 0.2 m ahead of and 0.5 m above the axle. Its pose in the first camera's
    # frame is E⁻¹ B E, worked by hand from B; planar_poses must recover B's (Θ, X, Z).
    ext = ExtrinsicConfig(pitch_rad=0.3, roll_rad=0.05, offset_m=(0.0, -0.5, 0.2))
    cp, sp, cr, sr = math.cos(0.3), math.sin(0.3), math.cos(0.05), math.sin(0.05)
    rx = np.array([[1, 0, 0], [0, cp, sp], [0, -sp, cp]])  # Rx(−pitch)
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    e = _pose(rx @ rz, np.array([0.0, -0.5, 0.2]))
    base = _pose(_ry(-0.4), np.array([-0.1, 0.0, 0.3]))
    cam = np.linalg.inv(e) @ base @ e
    poses = planar_poses(np.stack([np.eye(4), cam]), ext)
    np.testing.assert_allclose(poses[1], [0.4, -0.1, 0.3], atol=1e-12)


def test_pose_estimate_steps_are_the_e15_motions() -> None:
    # A left turn of 0.2 rad while moving 0.05 m along the mid-heading 0.1 rad (forward
    # is (−sin, cos) in (X, Z), E15); then 0.03 m straight to the right, (cos, sin) at
    # heading 0.2, which no E15 step can make: nothing of it is along the heading.
    p1 = [0.2, -0.05 * math.sin(0.1), 0.05 * math.cos(0.1)]
    poses = np.array([[0.0, 0.0, 0.0], p1, [0.2, p1[1] + 0.03 * math.cos(0.2),
                                          p1[2] + 0.03 * math.sin(0.2)]])  # fmt: skip
    est = pose_estimate("x", poses)
    np.testing.assert_allclose(est.L_m, [0.05, 0.0], atol=1e-15)
    np.testing.assert_allclose(est.theta12_rad, [0.2, 0.0])
    assert est.d_L_m is None and est.d_theta12_rad is None


def _frames(depths: list[np.ndarray]) -> list[RGBDFrame]:
    rng = np.random.default_rng(7)
    img = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    return [RGBDFrame(i * 33_000_000, img, d) for i, d in enumerate(depths)]


def test_a_failed_step_holds_the_pose_and_is_counted() -> None:
    good = np.full((120, 160), 2.0, np.float32)
    # Identical frames: motion 0; no depth at all (0 or NaN): compute() returns False.
    frames = _frames([good, good, np.zeros_like(good), good, np.full_like(good, np.nan)])
    odo = OpenCvOdometry(CAMERA, SensorConfig())
    for f in frames:
        odo.add(f)
    assert odo.failed == [False, True, True, True]
    est = odo.estimate(ExtrinsicConfig())
    np.testing.assert_allclose(est.poses, 0.0, atol=1e-9)
    assert est.fallback is not None and est.fallback.tolist() == odo.failed
    assert est.notes == (
        "cv2.Odometry failed on 3 of 4 steps (75.0 %): the previous pose held there",
    )


def test_an_image_too_small_for_opencv_is_a_failed_step_not_a_crash() -> None:
    tiny = RGBDFrame(0, np.zeros((4, 4, 3), np.uint8), np.ones((4, 4), np.float32))
    odo = OpenCvOdometry(CAMERA, SensorConfig(), OdometryKind.DEPTH)
    odo.add(tiny)
    odo.add(tiny)
    assert odo.failed == [True]


def test_tee_feeds_the_frames_as_they_pass() -> None:
    frame = _frames([np.full((120, 160), 2.0, np.float32)])[0]

    def endless() -> Iterator[RGBDFrame]:
        while True:
            yield frame

    odo = OpenCvOdometry(CAMERA, SensorConfig())
    passed = list(itertools.islice(odo.tee(endless()), 3))
    assert passed == [frame] * 3 and len(odo) == 3  # lazy: an endless stream is fine


def test_distortion_is_noted() -> None:
    odo = OpenCvOdometry(CameraConfig(), SensorConfig())  # TUM fr1 defaults: k1 = 0.26
    assert odo.notes() == ("cv2.Odometry is a pinhole model: the lens distortion was not removed",)


# --- the row in a run -------------------------------------------------------------------

SMALL_TRIAL = {
    "simulation": {"name": "small", "seed": 5, "lead_in_s": 0.1, "max_frames": 30},
    "trajectory": {"kind": "oval", "oval_straight_m": 0.0, "length_m": 2.5, "speed_m_s": 0.3},
    "camera": {"width_px": 320, "height_px": 240, "fx": 295.0, "fy": 291.0, "cx": 160.2,
               "cy": 118.7},
}  # fmt: skip


@pytest.fixture(scope="module")
def small_trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulated_trial(tmp_path_factory.mktemp("baselines") / "small", SMALL_TRIAL)


def _benchmark() -> ModuleType:
    path = ROOT / "benchmarks" / "accuracy_vs_opencv.py"
    spec = importlib.util.spec_from_file_location("accuracy_vs_opencv", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _summary(out: Path) -> dict[str, dict[str, str]]:
    with open(out / "summary.csv", newline="", encoding="utf-8") as fh:
        return {r["method"]: r for r in csv.DictReader(fh)}


def test_the_row_agrees_with_the_benchmark_on_the_same_frames(
    small_trial: Path, tmp_path: Path
) -> None:
    runner = CliRunner()
    on, off = tmp_path / "on", tmp_path / "off"
    res = runner.invoke(main, ["run", str(small_trial), "--out", str(on), "--no-figures",
                               "--opencv-baseline"])  # fmt: skip
    assert res.exit_code == 0, res.output
    res = runner.invoke(main, ["run", str(small_trial), "--out", str(off), "--no-figures"])
    assert res.exit_code == 0, res.output
    rows, rows_off = _summary(on), _summary(off)
    # Off by default; on, one row after the paper's methods, which it leaves unchanged.
    assert list(rows_off) == ["unweighted", "error_weighted", "inverse_variance",
                              "wheel_odometry"]  # fmt: skip
    assert list(rows) == [*rows_off, "opencv_rgbd"]
    for m, row in rows_off.items():
        assert rows[m] == row, m
    cv = rows["opencv_rgbd"]
    for col in ("distance_bound_pct", "heading_bound_pct", "within_distance_bound",
                "within_heading_bound"):  # fmt: skip
        assert cv[col] == "", col
    assert math.isfinite(float(cv["ate_rmse_m"])) and float(cv["distance_error_pct"]) != 0.0
    assert (on / "trials" / "small" / "traj_opencv_rgbd.txt").is_file()

    # The benchmark's function over the same decoded frames, scored against the
    # reference of a run without the baseline.
    bench = _benchmark()
    cfg = load_config(dataset_dir=small_trial)
    with TumSource(small_trial, cfg) as src:
        frames = list(src.frames())
        ours = evaluate_trial("small", src, cfg)
        cfg, _ = logged_camera(src, cfg)
    metrics, odo = bench.opencv_on_frames(frames, ours, cfg, OdometryKind.RGB_DEPTH)
    assert float(cv["distance_error_pct"]) == pytest.approx(
        metrics.errors.distance_error_pct, rel=1e-9
    )
    assert float(cv["ate_rmse_m"]) == pytest.approx(metrics.ate_rmse_m, rel=1e-9)
    # Its failed steps are in its notes, not in the VO's own fallback columns.
    assert cv["fallback_frames"] == ""
    n_failed = sum(odo.failed)
    assert (f"failed on {n_failed} of" in cv["notes"]) == (n_failed > 0)
    # Not a mirror image or a unit slip: the heading within a few percent, the distance
    # (cv2 reads the first, slow second long) well within ±100 %.
    assert abs(metrics.errors.heading_error_pct) < 5.0
    assert 0.0 < metrics.errors.distance_error_pct < 50.0
