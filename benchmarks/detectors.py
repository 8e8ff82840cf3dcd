"""Which feature detector should be the default? Measured on the real recordings.

Usage:
    python benchmarks/detectors.py [TUM_FOLDER ...] [--config configs/tum_fr1.toml]

For every detector opencv-python-headless ships (GFTT, FAST, ORB, SIFT), runs the
full trial (features → VO → evaluation, error-weighted method) and prints matches
per frame, fallback frames, ATE, RPE, |distance error| and the VO-stage time per
frame relative to GFTT's, all measured in this one process.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from vo_eval.config import Detector, Weighting, load_config
from vo_eval.io.tum import TumSource
from vo_eval.runner import evaluate_trial

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "datasets"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "folders", nargs="*", type=Path, default=[SHARED / "tum_fr1_xyz", SHARED / "tum_fr1_rpy"]
    )
    parser.add_argument("--config", type=Path, default=ROOT / "configs" / "tum_fr1.toml")
    args = parser.parse_args()
    print(
        f"{'detector':<8} {'trial':<12} {'matches':>8} {'fallback':>8} {'ATE m':>8} "
        f"{'RPE m/s':>8} {'RPE deg/s':>9} {'|dist|%':>8} {'s/trial':>8}"
    )
    times: dict[str, float] = {}
    for det in Detector:
        total = 0.0
        for folder in args.folders:
            cfg = load_config([args.config], [f"features.detector={det.value}"])
            with TumSource(folder, cfg) as src:
                t = time.perf_counter()
                res = evaluate_trial(folder.name, src, cfg)
                dt = time.perf_counter() - t
            total += dt
            row = next(m.row for m in res.methods if m.method is Weighting.ERROR_WEIGHTED)
            print(
                f"{det.value:<8} {folder.name:<12} {row.mean_matches:8.1f} "
                f"{row.fallback_frames:8d} {row.ate_rmse_m:8.4f} {row.rpe_trans_m_s:8.4f} "
                f"{row.rpe_rot_deg_s:9.3f} {abs(row.distance_error_pct):8.2f} {dt:8.2f}"
            )
        times[det.value] = total
    base = times[Detector.GFTT.value]
    print(
        "time (decode included) relative to gftt: "
        + ", ".join(f"{k} {v / base:.2f}x" for k, v in times.items())
    )


if __name__ == "__main__":
    main()
