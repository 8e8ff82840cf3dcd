"""VO stage time per frame against image decode and OpenCV's RGB-D odometry.

Usage:
    python benchmarks/vo_speed.py [TUM_FOLDER] [--frames N] [--config TOML] [--set K=V]

On the same real 640×480 frames, in one process, one core (CPU time, best of
``--repeat`` passes):
- decode: reading the colour and depth PNGs (``TumSource.frames``);
- vo-eval VO stage in each correspondence mode (``matching.correspondence``: the
  paper's re-detection and sub-pixel tracking): features → matching or tracking →
  1-pt solutions → bounds → all weightings (``FeatureExtractor`` + ``odometry_step``),
  excluding decode, and the ratio of each against re-detection;
- of that, the per-frame work ``detect_frame`` does alone (grey image, keypoints and,
  when tracking, the smoothed image and the depth resolution), which ``vo-eval run``
  does on the decode threads, and the rest, which it does on the main thread;
- ``cv2.Odometry`` RGB_DEPTH and DEPTH (OpenCV 5) on the same decoded frame pairs;
- with ``--beside-decoding``: each VO stage again while another process decodes the
  folder's PNGs on the other core (as the decode pool does in ``vo-eval run``), the two
  alternated: what sharing the machine's caches and memory costs the VO's thread.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import itertools
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from vo_eval.config import Correspondence, load_config
from vo_eval.io.tum import TumSource
from vo_eval.vo.features import FeatureExtractor, detect_frame
from vo_eval.vo.odometry import FrameRecord, make_prior, odometry_step

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "folder", nargs="?", type=Path, default=ROOT / "datasets" / "tum_fr1_xyz_60"
    )
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--config", type=Path, action="append", default=[])
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        help="config override, e.g. features.detector=orb",
    )
    parser.add_argument(
        "--repeat", type=int, default=3, help="passes over the frames; the best is kept"
    )
    parser.add_argument("--beside-decoding", action="store_true",
                        help="each VO stage also beside a process decoding PNGs")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    cfg = load_config(args.config, args.overrides, dataset_dir=args.folder)

    with TumSource(args.folder, cfg) as src:
        t0 = time.process_time()
        frames = [f for _, f in zip(range(args.frames), src.frames(), strict=False)]
        decode_s = (time.process_time() - t0) / len(frames)
    n = len(frames)

    def vo_pass(mode: Correspondence) -> tuple[float, float]:
        run_cfg = dataclasses.replace(
            cfg, matching=dataclasses.replace(cfg.matching, correspondence=mode)
        )
        extract = FeatureExtractor(run_cfg.features, run_cfg.camera, run_cfg.sensor, None, mode)
        prior = make_prior(run_cfg, None)
        t = time.process_time()
        prev = extract(frames[0].bgr, frames[0].depth_m)
        matches = 0
        for a, b in itertools.pairwise(frames):
            cur = extract(b.bgr, b.depth_m)
            rec = FrameRecord(stamp_ns=b.stamp_ns, n_features=len(cur))
            odometry_step(prev, cur, prior.predict(a.stamp_ns, b.stamp_ns), run_cfg, rec, extract)
            prior.observe(a.stamp_ns, b.stamp_ns, rec)
            matches += rec.n_matches
            prev = cur
        return (time.process_time() - t) / (n - 1), matches / (n - 1)

    def detect_pass(mode: Correspondence) -> float:
        tracked = mode is Correspondence.TRACKED
        detector = FeatureExtractor(cfg.features, cfg.camera, cfg.sensor, None, mode).detector
        t = time.process_time()
        for f in frames:
            detect_frame(f.bgr, f.depth_m, cfg.features, tracked, detector)
        return (time.process_time() - t) / n

    modes = {m: min(vo_pass(m) for _ in range(args.repeat)) for m in Correspondence}
    detect_s = {m: min(detect_pass(m) for _ in range(args.repeat)) for m in Correspondence}
    vo_s = modes[Correspondence.REDETECT][0]

    k = np.array(
        [[cfg.camera.fx, 0, cfg.camera.cx], [0, cfg.camera.fy, cfg.camera.cy], [0, 0, 1]],
        dtype=np.float32,
    )
    settings = cv2.OdometrySettings()
    settings.setCameraMatrix(k)
    grays = [cv2.cvtColor(f.bgr, cv2.COLOR_BGR2GRAY) for f in frames]
    depths = [np.nan_to_num(f.depth_m, nan=0.0) for f in frames]
    timings = {}
    for name, kind in (
        ("RGB_DEPTH", cv2.OdometryType_RGB_DEPTH),
        ("DEPTH", cv2.OdometryType_DEPTH),
    ):
        odo = cv2.Odometry(kind, settings, cv2.OdometryAlgoType_COMMON)
        t = time.process_time()
        for i in range(n - 1):
            if kind == cv2.OdometryType_RGB_DEPTH:
                odo.compute(depths[i], grays[i], depths[i + 1], grays[i + 1])
            else:
                odo.compute(depths[i], depths[i + 1])
        timings[name] = (time.process_time() - t) / (n - 1)

    print(
        f"frames: {n} from {args.folder} (detector {cfg.features.detector.value}, "
        f"max {cfg.features.max_features} features, prior {cfg.prior.kind.value})"
    )
    print(f"decode (colour + depth PNG)      {decode_s * 1e3:8.2f} ms/frame")
    for mode, (sec, mean_matches) in modes.items():
        print(
            f"VO stage, {mode.value:<9} (no decode) {sec * 1e3:8.2f} ms/frame   "
            f"= {sec / vo_s:5.2f}x re-detection, {mean_matches:.1f} matches a frame"
        )
    for mode, sec in detect_s.items():
        rest = modes[mode][0] - sec
        print(
            f"  of which detect_frame, {mode.value:<9} {sec * 1e3:8.2f} ms/frame   "
            f"(decode threads; the rest {rest * 1e3:.2f} ms/frame: main thread)"
        )
    for name, sec in timings.items():
        print(
            f"cv2.Odometry {name:<10}           {sec * 1e3:8.2f} ms/frame   "
            f"= {sec / vo_s:6.1f}x our re-detection VO stage"
        )
    for mode, (sec, _) in modes.items():
        print(f"VO stage {mode.value:<9} / decode       {sec / decode_s:8.2f}")
    if args.beside_decoding:
        for mode in Correspondence:
            alone, beside = [], []
            for _ in range(args.repeat):
                alone.append(vo_pass(mode)[0])
                with _decoding(args.folder):
                    beside.append(vo_pass(mode)[0])
            print(f"VO stage {mode.value:<9} alone {min(alone) * 1e3:6.2f} ms/frame, beside "
                  f"a decoding process {min(beside) * 1e3:6.2f} ms/frame "
                  f"({min(beside) / min(alone):.2f}x)")
    for mode, sec in detect_s.items():
        print(f"detect_frame {mode.value:<9} / decode   {sec / decode_s:8.2f}")


_DECODE_LOOP = """
import sys, cv2
from pathlib import Path
cv2.setNumThreads(1)
files = sorted(Path(sys.argv[1]).rglob("*.png"))
while True:
    for f in files:
        cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
"""


@contextlib.contextmanager
def _decoding(folder: Path) -> Iterator[None]:
    """Another process decoding ``folder``'s PNGs in a loop while the block runs."""
    proc = subprocess.Popen([sys.executable, "-c", _DECODE_LOOP, str(folder)])
    try:
        time.sleep(1.0)  # past its imports: decoding
        yield
    finally:
        proc.kill()
        proc.wait()


if __name__ == "__main__":
    main()
