"""``--estimate`` against exact values: a simulated trial's exact poses read ~0 %, the same
path scaled by 1.05 about its start +5 % distance and ~0 heading, the exact motion sampled
every 0.1 s (a third of the frame rate) ~0 through the interpolation; the wheel odometry
row reads the simulated wheel errors.

    .venv/bin/python benchmarks/estimates_vs_truth.py [--frames 90] [--out /tmp/est]

Mocap noise-free and not smoothed (``evaluation.smoothing = "none"``), so that the
reference is the exact motion too; the wheel radii and the wheel base are both 5 % long
(distance +5 %, heading exact).
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np

from vo_eval.sim.config import sim_config_from_table
from vo_eval.sim.simulate import frame_stamps_ns, simulate, trial_motion


def sim_table(frames: int) -> dict[str, dict[str, object]]:
    return {
        "simulation": {"name": "est", "seed": 5, "lead_in_s": 0.1, "max_frames": frames},
        "trajectory": {"kind": "oval", "oval_straight_m": 0.0, "length_m": 2.5,
                       "speed_m_s": 0.3},
        "camera": {"width_px": 160, "height_px": 120, "fx": 150.0, "fy": 148.0, "cx": 80.2,
                   "cy": 59.7},
        "groundtruth": {"position_noise_m": 0.0, "heading_noise_rad": 0.0},
        "odometry": {"slip_noise_frac": 0.0, "scale_error_frac": 0.05,
                     "wheel_base_error_frac": 0.05},
    }


def write_tum(path: Path, stamps_ns: np.ndarray, xyz: np.ndarray, yaw: np.ndarray) -> None:
    """Planar poses about +z; stamps written exactly (ns, as text)."""
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, p, a in zip(stamps_ns.tolist(), xyz, yaw, strict=True):
        q = (0.0, 0.0, np.sin(a / 2), np.cos(a / 2))
        lines.append(f"{t // 10**9}.{t % 10**9:09d} " + " ".join(f"{v:.9f}" for v in (*p, *q)))
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=90)
    parser.add_argument("--out", type=Path, default=Path("/tmp/vo-eval-estimates"))
    args = parser.parse_args()
    cfg = sim_config_from_table(sim_table(args.frames), "benchmark")
    trial = args.out / "trial"
    simulate(cfg, trial, force=True)
    motion = trial_motion(cfg)
    stamps = frame_stamps_ns(cfg, motion)
    exact = motion.frame_pose  # (n, 3) x, y, yaw at the frames
    xyz = np.column_stack([exact[:, :2], np.zeros(len(exact))])
    write_tum(args.out / "truth.txt", stamps, xyz, exact[:, 2])
    write_tum(args.out / "scaled.txt", stamps, xyz[0] + 1.05 * (xyz - xyz[0]), exact[:, 2])
    end = motion.frame_t_s[-1]  # the truncated motion stops here
    t_s = np.append(np.arange(motion.frame_t_s[0] - 0.013, end, 0.1), end)
    pose = motion.pose_at(t_s)
    sample_ns = stamps[0] + np.round((t_s - motion.frame_t_s[0]) * 1e9).astype(np.int64)
    write_tum(args.out / "resampled.txt", sample_ns,
              np.column_stack([pose[:, :2], np.zeros(len(t_s))]), pose[:, 2])
    results = args.out / "results"
    command = [
        str(Path(sys.executable).with_name("vo-eval")), "run", str(trial), "--out", str(results),
        "--force", "--no-figures", "--set", "evaluation.smoothing=none",
        "--estimate", f"truth={args.out / 'truth.txt'}",
        "--estimate", f"scaled={args.out / 'scaled.txt'}",
        "--estimate", f"resampled={args.out / 'resampled.txt'}",
    ]
    print("$", " ".join(command))
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    with open(results / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    print(f"{'method':<18} {'distance %':>11} {'heading %':>10} {'ATE m':>9}")
    for r in rows:
        print(f"{r['method']:<18} {float(r['distance_error_pct']):+11.4f} "
              f"{float(r['heading_error_pct']):+10.4f} {float(r['ate_rmse_m']):9.6f}")
    print(f"({rows[0]['frames_evaluated']} frames, {float(rows[0]['gt_distance_m']):.3f} m, "
          f"{float(rows[0]['gt_heading_rad']):.3f} rad)")


if __name__ == "__main__":
    main()
