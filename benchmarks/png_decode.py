"""PNG decoding as vo-eval does it (chunk CRCs, the image data inflated by ISA-L and
checked, then OpenCV on the PNG with its data stored) against ``cv2.imdecode`` alone on
the same bytes, which checks no zlib checksum.

The colour and depth PNGs of a TUM folder (default: the shipped sample), as stored, are
decoded by each in turn on one thread (``cv2.setNumThreads(1)``), ``--repeat`` times;
the medians (ms a frame: its colour and its depth image) and their ratio are printed,
with the two steps of ours, and the pixels are checked to be the same. CPU time
(``time.process_time``), so that another job on the machine moves it less. Usage::

    python benchmarks/png_decode.py [FOLDER] [--repeat 5]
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
from vo_eval.io.png import checked_png, png_layout

ROOT = Path(__file__).resolve().parents[1]


def _names(folder: Path, listing: str) -> list[str]:
    return [ln.split()[1] for ln in (folder / listing).read_text().splitlines()
            if ln.strip() and not ln.startswith("#")]  # fmt: skip


def ms_per_frame(decode: Callable[[bytes, int], object], frames: list[tuple[bytes, int]],
                 n_frames: int) -> float:  # fmt: skip
    start = time.process_time()
    for data, flags in frames:
        decode(data, flags)
    return (time.process_time() - start) / n_frames * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, nargs="?", default=ROOT / "datasets/tum_fr1_xyz_60")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    colour, depth = _names(args.folder, "rgb.txt"), _names(args.folder, "depth.txt")
    n = min(len(colour), len(depth))
    images = [((args.folder / c).read_bytes(), cv2.IMREAD_COLOR) for c in colour[:n]]
    images += [((args.folder / d).read_bytes(), cv2.IMREAD_UNCHANGED) for d in depth[:n]]
    limit = ImageLimit(1 << 24)

    def ours(data: bytes, flags: int) -> object:
        return decode_image(data, flags, "frame", limit)

    def opencv(data: bytes, flags: int) -> object:
        return cv2.imdecode(np.frombuffer(data, np.uint8), flags)

    def check_only(data: bytes, flags: int) -> object:
        return checked_png(data, png_layout(data))

    stored = [(bytes(checked_png(d, png_layout(d))), f) for d, f in images]
    same = all(np.array_equal(np.asarray(ours(d, f)), np.asarray(opencv(d, f)))
               for d, f in images)  # fmt: skip
    ours_name, cv_name = "vo-eval (checked)", "cv2.imdecode (unchecked)"
    steps = {
        ours_name: (ours, images),
        cv_name: (opencv, images),
        "  of ours: CRCs, inflate, store": (check_only, images),
        "  of ours: OpenCV on the stored": (opencv, stored),
    }
    times: dict[str, list[float]] = {k: [] for k in steps}
    for _ in range(args.repeat):
        for name, (fn, data) in steps.items():
            times[name].append(ms_per_frame(fn, data, n))
    print(f"{n} frames (colour + depth PNG) of {args.folder.name}, "
          f"{'the same pixels' if same else 'PIXELS DIFFER'}")
    medians = {k: statistics.median(v) for k, v in times.items()}
    for name, ms in medians.items():
        print(f"  {name:<32}: {ms:6.2f} ms/frame  ({', '.join(f'{x:.2f}' for x in times[name])})")
    print(f"  {'cv2.imdecode / vo-eval':<32}: {medians[cv_name] / medians[ours_name]:.2f}x")


if __name__ == "__main__":
    main()
