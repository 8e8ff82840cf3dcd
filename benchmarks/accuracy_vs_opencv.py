"""Accuracy of our planar VO against OpenCV's RGB-D odometry on simulated wheeled-robot trials.

Usage:
    python benchmarks/accuracy_vs_opencv.py [TRIAL_FOLDER ...] [--frames N]
        [--sim configs/benchmarks/slalom.toml --sim configs/benchmarks/paper_oval.toml]

Without trial folders, each ``--sim`` config is simulated once into a temporary folder
(``vo-eval simulate CFG --out TMP --trials 1 --frames N``). On every trial, on the same
decoded frames, in one process, one core:

- ours: ``vo_eval.runner.evaluate_trial`` (the unweighted and error-weighted rows);
- ``cv2.Odometry`` RGB_DEPTH and DEPTH (OpenCV 5) frame to frame, by the library's
  ``vo_eval.eval.baselines.OpenCvOdometry`` (what ``baselines.opencv_rgbd = true`` adds to a
  run as the ``opencv_rgbd`` row): the relative transforms are chained into camera poses,
  turned into level-base-frame poses with the trial's ``[camera.extrinsic]`` and
  projected onto the plane, then scored by ``vo_eval.eval.evaluation.evaluate_method`` against
  the reference ``evaluate_trial`` used (the same ground truth at the same frames).

Per method × trial: SE(2) ATE, RPE at ``evaluation.rpe_delta_s``, distance and heading
errors (zero-intercept fits of the cumulative series), VO-stage CPU time per frame pair
(``time.process_time``, decode excluded, one thread) and its ratio to ours measured in
the same run.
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

from vo_eval.config import CameraConfig, Config, Weighting, load_config
from vo_eval.eval.baselines import OdometryKind, OpenCvOdometry
from vo_eval.eval.evaluation import MethodMetrics, evaluate_method
from vo_eval.frames import RGBDFrame
from vo_eval.io.tum import TumSource
from vo_eval.runner import TrialResult, evaluate_trial, logged_camera
from vo_eval.trajectory import Trajectory3D

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SIMS = (
    ROOT / "configs" / "benchmarks" / "slalom.toml",
    ROOT / "configs" / "benchmarks" / "paper_oval.toml",
)
CV2_KINDS = (("cv2 RGB_DEPTH", OdometryKind.RGB_DEPTH), ("cv2 DEPTH", OdometryKind.DEPTH))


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
    s_per_frame: float  # VO stage CPU time, decode excluded, per frame pair
    failed_frames: int  # cv2.Odometry.compute returned False (ours: fallback frames)


class DecodedSource:
    """A TUM source whose frames were decoded beforehand, so that ``evaluate_trial`` times
    the VO stage only; ``vo_start_s`` is the process CPU time when ``frames()`` began to
    be consumed."""

    def __init__(self, src: TumSource, frames: list[RGBDFrame]) -> None:
        self._src = src
        self._frames = frames
        self.vo_start_s = math.nan

    def __len__(self) -> int:
        return len(self._frames)

    def frames(self) -> Iterator[RGBDFrame]:
        self.vo_start_s = time.process_time()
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
    """``evaluate_trial`` on pre-decoded frames; returns it and the VO stage CPU s/frame
    pair (from the first frame handed out to the end of the last odometry step)."""
    last = [math.nan]

    def progress(_: int) -> None:
        last[0] = time.process_time()

    result = evaluate_trial(name, source, cfg, progress)
    return result, (last[0] - source.vo_start_s) / (len(source) - 1)


def opencv_on_frames(
    frames: list[RGBDFrame], ours: TrialResult, cfg: Config, kind: OdometryKind
) -> tuple[MethodMetrics, OpenCvOdometry]:
    """``cv2.Odometry`` of ``kind`` over ``frames`` (``vo_eval.eval.baselines``: chained, taken
    to the level base frame with the trial's extrinsic, on the plane), scored by
    ``evaluate_method`` against the reference ``evaluate_trial`` used on the same frames.
    ``cfg`` is the trial's config with the log's intrinsics (``logged_camera``)."""
    odo = OpenCvOdometry(cfg.camera, cfg.sensor, kind)
    for frame in frames:
        odo.add(frame)
    est = odo.estimate(cfg.camera.extrinsic)
    return evaluate_method(est, ours.reference, cfg.evaluation), odo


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
    cfg, _ = logged_camera(src, cfg)
    for label, kind in CV2_KINDS:
        mm, odo = opencv_on_frames(decoded, ours, cfg, kind)
        errs = mm.errors
        rows.append(Row(
            name, label, mm.ate_rmse_m, mm.rpe_trans_m_s, mm.rpe_rot_deg_s,
            errs.distance_error_pct, errs.heading_error_pct, odo.cpu_s / (len(decoded) - 1),
            sum(odo.failed),
        ))  # fmt: skip
        notes += [f"{name} {label}: {n}" for n in odo.notes()]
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
        "ms/frame: VO stage CPU time per frame pair, decode excluded (ours: features + matching + "
        "bounds + both weightings; cv2: grey conversion + compute); failed: ours = prior "
        "fallback frames, cv2 = compute() returned False (identity used)"
    )
    for note in notes:
        print(f"note: {note}")


if __name__ == "__main__":
    main()
