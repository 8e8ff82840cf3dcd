"""End-to-end ``vo-eval run`` time against pure image decode of the same frames.

Decode = reading and decoding every associated colour and depth PNG (what any tool
must do); run = the whole command (reading, features, matching, bounds, the three
weightings, evaluation, every results file; figures off). Target: run ≤ 1.5× decode.
Both are timed in this process after a warm-up, best of ``--repeat``; wall and CPU
time are reported (CPU time is less disturbed by other load on the machine).

    python benchmarks/end_to_end.py [TUM_FOLDER] [--config configs/tum_fr1.toml]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import cv2

from vo_eval.app.run import run
from vo_eval.config import load_config
from vo_eval.io.tum import TumSource

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "datasets" / "tum_fr1_xyz"


def best_of(repeat: int, fn: Callable[[], object]) -> tuple[float, float]:
    """Smallest (wall, cpu) seconds of ``repeat`` calls."""
    walls, cpus = [], []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return min(walls), min(cpus)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    fallback = ROOT / "datasets" / "tum_fr1_xyz_60"
    parser.add_argument("trial", nargs="?", type=Path,
                        default=DEFAULT if DEFAULT.is_dir() else fallback)
    parser.add_argument("--config", type=Path, default=ROOT / "configs" / "tum_fr1.toml")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    cfg = load_config([args.config], dataset_dir=args.trial)
    with TumSource(args.trial, cfg) as src:
        n = len(src)
        pairs = list(zip(src._rgb, src._depth, strict=True))  # the associated files

    def decode() -> None:
        for rgb, depth in pairs:
            cv2.imread(str(rgb), cv2.IMREAD_COLOR)
            cv2.imread(str(depth), cv2.IMREAD_UNCHANGED)

    with tempfile.TemporaryDirectory() as tmp:
        count = iter(range(10**6))

        def whole_run() -> None:
            run([args.trial], Path(tmp) / f"r{next(count)}", [args.config], figures=False,
                argv=["end_to_end.py"])

        decode()
        whole_run()  # warm-up: imports, caches
        d_wall, d_cpu = best_of(args.repeat, decode)
        r_wall, r_cpu = best_of(args.repeat, whole_run)
    print(f"trial {args.trial.name}: {n} frames, load average {os.getloadavg()[0]:.1f}, "
          f"OpenCV threads {cv2.getNumThreads()}")
    print(f"decode  : {d_wall:6.2f} s wall ({1e3 * d_wall / n:5.1f} ms/frame), {d_cpu:6.2f} s CPU")
    print(f"run     : {r_wall:6.2f} s wall ({1e3 * r_wall / n:5.1f} ms/frame), {r_cpu:6.2f} s CPU")
    print(f"ratio run/decode: {r_wall / d_wall:.2f}x wall, {r_cpu / d_cpu:.2f}x CPU "
          "(target <= 1.5x)")


if __name__ == "__main__":
    main()
