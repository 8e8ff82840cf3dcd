"""Where the tracked mode's Lucas–Kanade call spends its time: building the image pyramids.

``FeatureExtractor.track`` calls ``cv2.calcOpticalFlowPyrLK`` on two grey images, and
OpenCV then builds both images' pyramids (``features.track_levels`` levels above the
image, padded by the window) and the first image's Scharr derivatives at every level,
on every call: each frame's are built twice, once as the next image and once as the
previous one. OpenCV's C++ API takes pyramids built once (``buildOpticalFlowPyramid``);
its Python binding does not (the images must be arrays). On the frames of a real
recording, one core, CPU time a frame (median of ``--repeat`` passes), with the detector
and tracking settings of ``--config``:

- the call as the VO makes it (500 corners of the default detector, started where they
  were);
- ``buildOpticalFlowPyramid`` of one image with derivatives, and without: what a call
  builds for its previous and its next image.

    python benchmarks/lk_pyramids.py [TUM_FOLDER] [--frames 40] [--config TOML] [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from vo_eval.config import load_config
from vo_eval.io.tum import TumSource
from vo_eval.vo.features import detect_frame

ROOT = Path(__file__).resolve().parents[1]


def per_frame_ms(fn: Callable[[], object], frames: int, repeat: int) -> float:
    """Median CPU ms a frame of ``fn``, which does ``frames`` frames' work."""
    times = []
    for _ in range(repeat):
        start = time.process_time()
        fn()
        times.append(time.process_time() - start)
    return 1000.0 * statistics.median(times) / frames


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "folder", nargs="?", type=Path, default=ROOT / "datasets" / "tum_fr1_xyz_60"
    )
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--config", type=Path, action="append", default=[])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    if args.frames < 2 or args.repeat < 1:
        parser.error("--frames at least 2, --repeat at least 1")
    cv2.setNumThreads(1)
    cfg = load_config(args.config, dataset_dir=args.folder)
    with TumSource(args.folder, cfg) as src:
        frames = [f for _, f in zip(range(args.frames), src.frames(), strict=False)]
    found = [detect_frame(f.bgr, f.depth_m, cfg.features, True) for f in frames]
    grey = [d.gray for d in found]  # smoothed, as tracking compares them
    points = [d.uv_px.astype(np.float32).reshape(-1, 1, 2) for d in found]
    win, levels = cfg.features.track_window_px, cfg.features.track_levels
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
    steps = len(frames) - 1

    def track() -> None:
        for k in range(steps):
            cv2.calcOpticalFlowPyrLK(
                grey[k], grey[k + 1], points[k], points[k].copy(), winSize=(win, win),
                maxLevel=levels, criteria=criteria, flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
            )  # fmt: skip

    def pyramids(derivatives: bool) -> Callable[[], None]:
        def build() -> None:
            for image in grey[:steps]:
                cv2.buildOpticalFlowPyramid(image, (win, win), levels,
                                            withDerivatives=derivatives)
        return build

    call = per_frame_ms(track, steps, args.repeat)
    prev = per_frame_ms(pyramids(True), steps, args.repeat)
    nxt = per_frame_ms(pyramids(False), steps, args.repeat)
    shape = grey[0].shape
    print(f"{steps} steps of {shape[1]}x{shape[0]} frames, "
          f"{statistics.mean(len(p) for p in points):.0f} corners a frame, window {win}, "
          f"{levels} levels; CPU ms a frame, median of {args.repeat}")
    print(f"  calcOpticalFlowPyrLK as the VO calls it : {call:6.2f}")
    print(f"  previous image's pyramid + derivatives : {prev:6.2f}")
    print(f"  next image's pyramid                   : {nxt:6.2f}")
    print(f"  left for the tracking itself           : {call - prev - nxt:6.2f} "
          f"({100.0 * (prev + nxt) / call:.0f} % of the call builds pyramids)")


if __name__ == "__main__":
    main()
