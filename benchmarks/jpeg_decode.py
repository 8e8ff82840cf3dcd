"""JPEG decoding as vo-eval does it (libjpeg-turbo through ``simplejpeg``, strict) against
OpenCV's ``cv2.imdecode`` on the same bytes.

The colour frames of a TUM folder (default: the shipped sample), each encoded once as a
JPEG (OpenCV, quality ``--quality``, as a camera driver's ``CompressedImage``), are
decoded by both in turn on one thread (``cv2.setNumThreads(1)``), ``--repeat`` times;
the medians (ms a frame) and their ratio are printed, and the pixels are checked to be
the same. Usage::

    python benchmarks/jpeg_decode.py [FOLDER] [--repeat 5] [--quality 95]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from vo_eval.io.images import ImageLimit, decode_image

ROOT = Path(__file__).resolve().parents[1]


def ms_per_frame(decode: Callable[[bytes], object], frames: list[bytes]) -> float:
    start = time.perf_counter()
    for data in frames:
        decode(data)
    return (time.perf_counter() - start) / len(frames) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, nargs="?", default=ROOT / "datasets/tum_fr1_xyz_60")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--quality", type=int, default=95)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    names = [ln.split()[1] for ln in (args.folder / "rgb.txt").read_text().splitlines()
             if ln.strip() and not ln.startswith("#")]
    frames = [bytes(cv2.imencode(".jpg", cv2.imread(str(args.folder / n)),
                                 [cv2.IMWRITE_JPEG_QUALITY, args.quality])[1].tobytes())
              for n in names]
    limit = ImageLimit(1 << 24)

    def ours(data: bytes) -> object:
        return decode_image(data, cv2.IMREAD_COLOR, "frame", limit)

    def opencv(data: bytes) -> object:
        return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)

    same = all(np.array_equal(np.asarray(ours(d)), np.asarray(opencv(d))) for d in frames)
    times: dict[str, list[float]] = {"vo-eval (simplejpeg, strict)": [], "cv2.imdecode": []}
    for _ in range(args.repeat):
        times["vo-eval (simplejpeg, strict)"].append(ms_per_frame(ours, frames))
        times["cv2.imdecode"].append(ms_per_frame(opencv, frames))
    print(f"{len(frames)} frames of {args.folder.name}, JPEG quality {args.quality}, "
          f"{'the same pixels' if same else 'PIXELS DIFFER'}")
    medians = {k: statistics.median(v) for k, v in times.items()}
    for name, ms in medians.items():
        print(f"  {name:<30}: {ms:6.2f} ms/frame  ({', '.join(f'{x:.2f}' for x in times[name])})")
    ratio = medians["cv2.imdecode"] / medians["vo-eval (simplejpeg, strict)"]
    print(f"  {'cv2.imdecode / vo-eval':<30}: {ratio:.2f}x")


if __name__ == "__main__":
    main()
