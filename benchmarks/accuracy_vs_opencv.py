"""Accuracy of our planar VO against OpenCV's RGB-D odometry on simulated wheeled-robot trials.

Usage:
    python benchmarks/accuracy_vs_opencv.py [TRIAL_FOLDER ...] [--frames N]
        [--sim configs/benchmarks/slalom.toml --sim configs/benchmarks/paper_oval.toml]

Without trial folders, each ``--sim`` config is simulated once into a temporary folder
(``vo-eval simulate CFG --out TMP --trials 1 --frames N``). On every trial, on the same
decoded frames, in one process, one core:

- ours: ``vo_eval.runner.evaluate_trial`` (the unweighted and error-weighted rows);
- ``cv2.Odometry`` RGB_DEPTH and DEPTH (OpenCV 5) frame to frame; the relative transforms
  are chained into camera poses, turned into level-base-frame poses with the trial's
  ``[camera.extrinsic]`` and projected onto the plane, then evaluated against the same
  ground truth at the same frames with the same functions (``vo_eval.evaluation``).

Per method × trial: SE(2) ATE, RPE at ``evaluation.rpe_delta_s``, distance and heading
errors (zero-intercept fits of the cumulative series), VO-stage time per frame (decode
excluded) and its ratio to ours measured in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np
from numpy.typing import NDArray

from vo_eval.config import (
    CameraConfig,
    Config,
    ExtrinsicConfig,
    SensorConfig,
    Weighting,
    load_config,
)
from vo_eval.evaluation import (
    ate_rmse_m,
    cumulative_series,
    percent_errors,
    rpe,
    sum_steps_between_valid,
    vo_pose_2d,
)
from vo_eval.features import camera_to_base_rotation
from vo_eval.frames import RGBDFrame
from vo_eval.io.tum import TumSource
from vo_eval.runner import TrialResult, evaluate_trial
from vo_eval.trajectory import Trajectory3D

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SIMS = (
    ROOT / "configs" / "benchmarks" / "slalom.toml",
    ROOT / "configs" / "benchmarks" / "paper_oval.toml",
)
CV2_KINDS = (("cv2 RGB_DEPTH", cv2.OdometryType_RGB_DEPTH), ("cv2 DEPTH", cv2.OdometryType_DEPTH))


@dataclass(frozen=True)
class Row:
    """One table row: a method on a trial."""

    trial: str
    method: str
    ate_m: float
    rpe_m_s: float
    rpe_deg_s: float
    distance_pct: float
    heading_pct: float
    s_per_frame: float  # VO stage, decode excluded, per frame pair
    failed_frames: int  # cv2.Odometry.compute returned False (ours: fallback frames)


class DecodedSource:
    """A TUM source whose frames were decoded beforehand, so that ``evaluate_trial`` times
    the VO stage only; ``vo_start_s`` is when ``frames()`` began to be consumed."""

    def __init__(self, src: TumSource, frames: list[RGBDFrame]) -> None:
        self._src = src
        self._frames = frames
        self.vo_start_s = math.nan

    def __len__(self) -> int:
        return len(self._frames)

    def frames(self) -> Iterator[RGBDFrame]:
        self.vo_start_s = time.perf_counter()
        yield from self._frames

    def ground_truth(self) -> Trajectory3D | None:
        return self._src.ground_truth()

    def odometry(self) -> Trajectory3D | None:
        return self._src.odometry()

    def accelerometer(self) -> NDArray[np.float64] | None:
        return self._src.accelerometer()

    def camera(self) -> CameraConfig | None:
        return self._src.camera()


def simulate(config: Path, out: Path, frames: int) -> Path:
    """One simulated trial of ``config`` with ``frames`` frames, written into ``out``."""
    exe = Path(sys.executable).with_name("vo-eval")
    cmd = [str(exe), "simulate", str(config), "--out", str(out), "--trials", "1"]
    done = subprocess.run([*cmd, "--frames", str(frames)], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr.strip()}")
    return out


def run_ours(name: str, source: DecodedSource, cfg: Config) -> tuple[TrialResult, float]:
    """``evaluate_trial`` on pre-decoded frames; returns it and the VO stage s/frame pair
    (from the first frame handed out to the end of the last odometry step)."""
    last = [math.nan]

    def progress(_: int) -> None:
        last[0] = time.perf_counter()

    result = evaluate_trial(name, source, cfg, progress)
    return result, (last[0] - source.vo_start_s) / (len(source) - 1)


def cv2_relative_motions(
    frames: list[RGBDFrame], camera: CameraConfig, sensor: SensorConfig, kind: int
) -> tuple[NDArray[np.float64], int, float]:
    """Frame-to-frame ``cv2.Odometry`` transforms, with our depth range (``sensor``)
    instead of OpenCV's default 0–4 m (the simulated rooms reach 5 m).

    Returns:
        (n − 1, 4, 4) Rt with Rt · p_prev = p_cur (OpenCV: "Rt * src = dst", points in the
        camera optical frame, m), identity where ``compute`` failed (as OpenCV's
        odometry_evaluation sample does); the number of failures; seconds per pair.
    """
    k = np.array(
        [[camera.fx, 0, camera.cx], [0, camera.fy, camera.cy], [0, 0, 1]], dtype=np.float32
    )
    settings = cv2.OdometrySettings()
    settings.setCameraMatrix(k)
    settings.setMinDepth(sensor.depth_min_m)
    settings.setMaxDepth(sensor.depth_max_m)
    odo = cv2.Odometry(kind, settings, cv2.OdometryAlgoType_COMMON)
    depths = [np.nan_to_num(f.depth_m, nan=0.0).astype(np.float32) for f in frames]
    out = np.tile(np.eye(4), (len(frames) - 1, 1, 1))
    failed = 0
    t = time.perf_counter()
    gray_prev = cv2.cvtColor(frames[0].bgr, cv2.COLOR_BGR2GRAY)
    for i in range(len(frames) - 1):
        gray = cv2.cvtColor(frames[i + 1].bgr, cv2.COLOR_BGR2GRAY)
        if kind == cv2.OdometryType_RGB_DEPTH:
            ok, rt = odo.compute(depths[i], gray_prev, depths[i + 1], gray)
        else:
            ok, rt = odo.compute(depths[i], depths[i + 1])
        if ok and rt is not None and bool(np.all(np.isfinite(rt))):
            out[i] = rt
        else:
            failed += 1
        gray_prev = gray
    return out, failed, (time.perf_counter() - t) / (len(frames) - 1)


def planar_poses(rel: NDArray[np.float64], extrinsic: ExtrinsicConfig) -> NDArray[np.float64]:
    """E15-style poses ``[Θ, X, Z]`` (n, 3) of the level base frame from chained camera
    motions ``rel`` (n − 1, 4, 4), the world being the first base frame.

    Camera pose C_k = C_{k−1} Rt_k⁻¹ (p_world = C_k p_cam); with E = [R(pitch, roll) |
    offset] (p_base = E p_cam) the base pose is B_k = E C_k E⁻¹. X, Z are its x (right)
    and z (forward) translation; Θ the heading of its forward axis f in the x–z plane,
    f = (−sin Θ, ·, cos Θ) as in E15 (left turn positive), unwrapped.
    """
    e = np.eye(4)
    e[:3, :3] = camera_to_base_rotation(extrinsic)
    e[:3, 3] = extrinsic.offset_m
    e_inv = np.linalg.inv(e)
    cam = np.eye(4)
    base = [np.eye(4)]
    for rt in rel:
        cam = cam @ np.linalg.inv(rt)
        base.append(e @ cam @ e_inv)
    b = np.stack(base)
    heading = np.unwrap(np.arctan2(-b[:, 0, 2], b[:, 2, 2]))
    return np.column_stack([heading, b[:, 0, 3], b[:, 2, 3]])


def evaluate_poses(
    poses: NDArray[np.float64], ours: TrialResult, cfg: Config
) -> tuple[float, float, float, float, float]:
    """ATE, RPE (m/s, deg/s), distance and heading error % of planar poses (n, 3), against
    the ground truth ``evaluate_trial`` used at the same frames (same valid frames)."""
    ev = cfg.evaluation
    idx = np.flatnonzero(ours.valid)
    gt_v = ours.gt_at_frames.take(idx)
    step = np.diff(poses, axis=0)
    length = np.hypot(step[:, 1], step[:, 2])  # chord of the planar step
    theta = step[:, 0]  # its heading change θ12
    ser = cumulative_series(
        gt_v,
        sum_steps_between_valid(theta, ours.valid),
        sum_steps_between_valid(length, ours.valid),
    )
    errs = percent_errors(ser, math.nan, math.nan, ev)  # no predicted bounds for cv2
    est_xy, est_yaw = vo_pose_2d(poses[idx])
    rpe_t, rpe_r = rpe(gt_v.stamp_ns, est_xy, est_yaw, gt_v.xy_m, gt_v.yaw_rad, ev.rpe_delta_s)
    return (
        ate_rmse_m(est_xy, gt_v.xy_m),
        rpe_t,
        rpe_r,
        errs.distance_error_pct,
        errs.heading_error_pct,
    )


def benchmark_trial(path: Path, frames: int) -> tuple[list[Row], list[str]]:
    """All methods on one trial folder (its first ``frames`` frames)."""
    cfg = load_config([], dataset_dir=path)
    cfg = dataclasses.replace(cfg, methods=(Weighting.UNWEIGHTED, Weighting.ERROR_WEIGHTED))
    extrinsic = cfg.camera.extrinsic
    if extrinsic.level_from_accelerometer:
        raise SystemExit(f"{path}: camera.extrinsic.level_from_accelerometer is not supported")
    name = path.name
    with TumSource(path, cfg) as src:
        decoded = [f for _, f in zip(range(frames), src.frames(), strict=False)]
        source = DecodedSource(src, decoded)
        ours, ours_s = run_ours(name, source, cfg)
    rows = [
        Row(
            trial=name,
            method=m.row.method,
            ate_m=m.row.ate_rmse_m,
            rpe_m_s=m.row.rpe_trans_m_s,
            rpe_deg_s=m.row.rpe_rot_deg_s,
            distance_pct=m.row.distance_error_pct,
            heading_pct=m.row.heading_error_pct,
            s_per_frame=ours_s,
            failed_frames=m.row.fallback_frames,
        )
        for m in ours.methods
    ]
    notes = [f"{name}: {n}" for n in ours.notes]
    camera = src.camera() or cfg.camera
    for label, kind in CV2_KINDS:
        rel, failed, sec = cv2_relative_motions(decoded, camera, cfg.sensor, kind)
        poses = planar_poses(rel, extrinsic)
        ate, rpe_t, rpe_r, dist, head = evaluate_poses(poses, ours, cfg)
        rows.append(Row(name, label, ate, rpe_t, rpe_r, dist, head, sec, failed))
    return rows, notes


def print_table(rows: list[Row]) -> None:
    header = (
        f"{'trial':<12} {'method':<15} {'ATE m':>7} {'RPE m/s':>8} {'RPE deg/s':>9} "
        f"{'dist %':>7} {'head %':>7} {'ms/frame':>9} {'cv2/ours':>8} {'failed':>6}"
    )
    print(header)
    print("-" * len(header))
    ours_s = {r.trial: r.s_per_frame for r in rows if r.method == Weighting.ERROR_WEIGHTED.value}
    for r in rows:
        ratio = f"{r.s_per_frame / ours_s[r.trial]:8.1f}" if r.method.startswith("cv2") else ""
        print(
            f"{r.trial:<12} {r.method:<15} {r.ate_m:7.3f} {r.rpe_m_s:8.4f} {r.rpe_deg_s:9.3f} "
            f"{r.distance_pct:7.2f} {r.heading_pct:7.2f} {r.s_per_frame * 1e3:9.2f} "
            f"{ratio:>8} {r.failed_frames:6d}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("trials", nargs="*", type=Path, help="existing trial folders")
    parser.add_argument("--frames", type=int, default=300, help="frames per trial")
    parser.add_argument(
        "--sim", type=Path, action="append", help="simulator configs (default: slalom, oval)"
    )
    args = parser.parse_args()
    cv2.setNumThreads(1)
    t0 = time.perf_counter()
    rows: list[Row] = []
    notes: list[str] = []
    with tempfile.TemporaryDirectory(prefix="accuracy_vs_opencv_") as tmp:
        trials = list(args.trials) or [
            simulate(c, Path(tmp) / c.stem, args.frames) for c in (args.sim or DEFAULT_SIMS)
        ]
        for path in trials:
            trial_rows, trial_notes = benchmark_trial(path, args.frames)
            rows += trial_rows
            notes += trial_notes
    print(
        f"{args.frames} frames per trial, OpenCV {cv2.__version__} ({cv2.getNumThreads()} "
        f"thread), load average {os.getloadavg()[0]:.1f}, total {time.perf_counter() - t0:.0f} s"
    )
    print_table(rows)
    print(
        "ms/frame: VO stage per frame pair, decode excluded (ours: features + matching + "
        "bounds + both weightings; cv2: grey conversion + compute); failed: ours = prior "
        "fallback frames, cv2 = compute() returned False (identity used)"
    )
    for note in notes:
        print(f"note: {note}")


if __name__ == "__main__":
    main()
