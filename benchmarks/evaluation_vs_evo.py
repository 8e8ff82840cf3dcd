"""Our trajectory evaluation against evo's on the same trajectory (time ratio).

The trajectory: planar ground truth at 100 Hz and a noisy, drifting VO estimate at
30 Hz over ``--seconds``. Timed, best of ``--repeat``:

- ours: ground truth → planar track, interpolation at the VO stamps (association),
  cumulative series and zero-intercept fits with bounds (regression), SE(2) alignment
  + ATE, RPE at Δ = 1 s (``vo_eval.eval.groundtruth``, ``vo_eval.eval.evaluation``);
- evo: ``sync.associate_trajectories`` (nearest stamp, no interpolation),
  ``align`` (Umeyama SE(3)) + APE translation RMSE, RPE translation and rotation at
  Δ = 1 s (30 frames). evo has no regression step: ours does more work.

    python benchmarks/evaluation_vs_evo.py [--seconds 600] [--repeat 5]
"""

from __future__ import annotations

import argparse
import copy
import time
from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from vo_eval.config import EvaluationConfig
from vo_eval.eval.evaluation import (
    align_se2,
    ate_rmse_m,
    cumulative_series,
    percent_errors,
    rpe,
    vo_pose_2d,
)
from vo_eval.eval.groundtruth import interpolate_track, planar_track
from vo_eval.trajectory import Trajectory3D
from vo_eval.vo.kinematics import integrate_poses


def scenario(seconds: float) -> tuple[Trajectory3D, np.ndarray, np.ndarray, np.ndarray]:
    """Ground truth (100 Hz) and VO at 30 Hz: n stamps, n − 1 steps θ12 and L."""
    rng = np.random.default_rng(1)
    t_gt = np.arange(0.0, seconds, 0.01)
    yaw = 0.3 * np.sin(0.2 * t_gt) + 0.05 * t_gt
    speed = 0.5 + 0.1 * np.sin(0.1 * t_gt)
    x = np.cumsum(speed * np.cos(yaw)) * 0.01
    y = np.cumsum(speed * np.sin(yaw)) * 0.01
    quat = Rotation.from_euler("z", yaw[:, None]).as_quat()
    gt = Trajectory3D(
        stamp_ns=np.round(t_gt * 1e9).astype(np.int64) + 10**9,
        position_m=np.column_stack([x, y, np.zeros_like(x)]),
        quat_xyzw=quat,
        source="synthetic",
    )
    t_vo = np.arange(0.05, seconds - 0.05, 1 / 30)
    stamps = np.round(t_vo * 1e9).astype(np.int64) + 10**9
    xy_vo = np.column_stack([np.interp(t_vo, t_gt, x), np.interp(t_vo, t_gt, y)])
    yaw_vo = np.interp(t_vo, t_gt, yaw)
    step = np.linalg.norm(np.diff(xy_vo, axis=0), axis=1)
    length = step * 1.02 + rng.normal(0, 1e-3, len(step))  # (n - 1,) per-frame steps
    theta = np.diff(yaw_vo) * 0.98 + rng.normal(0, 1e-3, len(step))
    return gt, stamps, theta, length


def ours(gt: Trajectory3D, stamps: np.ndarray, theta: np.ndarray, length: np.ndarray) -> float:
    cfg = EvaluationConfig()
    track = planar_track(gt, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    at, _ = interpolate_track(track, stamps, cfg.max_gap_s)
    series = cumulative_series(at, theta, length)
    percent_errors(series, 0.01, 0.01, cfg)
    est_xy, est_yaw = vo_pose_2d(integrate_poses(theta, length))
    align_se2(est_xy, at.xy_m)
    ate = ate_rmse_m(est_xy, at.xy_m)
    rpe(at.stamp_ns, est_xy, est_yaw, at.xy_m, at.yaw_rad, 1.0)
    return ate


def evo_trajectories(
    gt: Trajectory3D, stamps: np.ndarray, theta: np.ndarray, length: np.ndarray
) -> tuple[object, object]:
    from evo.core.trajectory import PoseTrajectory3D

    est_xy, est_yaw = vo_pose_2d(integrate_poses(theta, length))
    q = Rotation.from_euler("z", est_yaw[:, None]).as_quat()
    ref = PoseTrajectory3D(
        positions_xyz=gt.position_m, orientations_quat_wxyz=gt.quat_xyzw[:, [3, 0, 1, 2]],
        timestamps=gt.stamp_ns * 1e-9,
    )
    est = PoseTrajectory3D(
        positions_xyz=np.column_stack([est_xy, np.zeros(len(est_xy))]),
        orientations_quat_wxyz=q[:, [3, 0, 1, 2]], timestamps=stamps * 1e-9,
    )
    return ref, est


def evo_eval(ref: object, est: object) -> float:
    """evo's evaluation (``align`` works in place: pass copies)."""
    from evo.core import metrics, sync

    ref, est = sync.associate_trajectories(ref, est, max_diff=0.01)
    est.align(ref)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    relations = (metrics.PoseRelation.translation_part, metrics.PoseRelation.rotation_angle_deg)
    for relation in relations:
        r = metrics.RPE(relation, delta=30, delta_unit=metrics.Unit.frames, all_pairs=False)
        r.process_data((ref, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


def best_of(
    repeat: int, fn: Callable[..., object], make_args: Callable[[], tuple[object, ...]]
) -> float:
    """Smallest wall time of ``fn(*make_args())``; the arguments are made outside the timing."""
    times = []
    for _ in range(repeat):
        args = make_args()
        t = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=600.0)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    gt, stamps, theta, length = scenario(args.seconds)
    ref, est = evo_trajectories(gt, stamps, theta, length)
    ate_ours = ours(gt, stamps, theta, length)
    ate_evo = evo_eval(copy.deepcopy(ref), copy.deepcopy(est))
    t_ours = best_of(args.repeat, ours, lambda: (gt, stamps, theta, length))
    t_evo = best_of(args.repeat, evo_eval, lambda: (copy.deepcopy(ref), copy.deepcopy(est)))
    print(f"trajectory: {len(gt)} ground-truth poses (100 Hz), {len(stamps)} VO frames (30 Hz)")
    print(f"ATE RMSE: ours {ate_ours:.4f} m (SE(2) aligned), evo {ate_evo:.4f} m (SE(3) aligned)")
    print(f"ours: {1e3 * t_ours:8.1f} ms   evo: {1e3 * t_evo:8.1f} ms")
    print(f"ratio ours/evo: {t_ours / t_evo:.3f}x  (evo/ours: {t_evo / t_ours:.1f}x faster for us)")


if __name__ == "__main__":
    main()
