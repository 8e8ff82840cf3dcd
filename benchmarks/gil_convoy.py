"""The decode pool beside a thread that holds the GIL, at two GIL switch intervals.

OpenCV releases the GIL while it decodes an image or detects corners; each time a decode
thread comes back from it, it needs the GIL again, and while another thread is busy in
Python (the VO's numpy work, an import) it waits up to ``sys.getswitchinterval()`` for it
(Python's default: 5 ms), about ten times a frame. ``vo_eval.app.executors`` shortens the
interval to ``DECODE_SWITCH_INTERVAL_S`` while its pool decodes.

1. The pool alone, then beside a pure-Python busy thread (the worst case), at 5 ms and at
   ``DECODE_SWITCH_INTERVAL_S``: wall seconds for ``--frames`` frames of a real recording.
2. The whole trial (``app.run.run_and_draw`` with figures, in a fresh interpreter each
   time) at each interval: its wall time against single-thread decoding of the same
   frames, alternated ``--repeat`` times, medians.
3. Where a decode thread waits: each step of loading a frame, ms a frame, on its own and
   beside the busy thread at the pool's interval. A step that lets the GIL go (a file
   read, an OpenCV call, a numpy operation on a whole image) waits for it back each
   time; one that lets it go many times a frame shows it most. "(zlib's CRC)": the
   header check with CPython's zlib CRC in 5 kB pieces, as before ISA-L's (zlib's lets
   the GIL go for a longer buffer; before commit f086de5 each chunk was one call).

    python benchmarks/gil_convoy.py [TUM_FOLDER] [--frames 200] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from end_to_end import decode, first_frames, frame_files

from vo_eval.app import executors
from vo_eval.config import load_config
from vo_eval.io import png as png_module
from vo_eval.io.images import image_size
from vo_eval.io.png import checked_png, png_layout
from vo_eval.io.tum import TumSource
from vo_eval.paths import file_problem
from vo_eval.vo.features import detect_frame

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "datasets" / "tum_fr1_xyz"
CONFIG = ROOT / "configs" / "tum_fr1.toml"

_TRIAL = """
import sys, time
from pathlib import Path
start = time.perf_counter()
from vo_eval.app import executors
executors.DECODE_SWITCH_INTERVAL_S = float(sys.argv[2])
from vo_eval.app.run import TrialSpec, run_and_draw
from vo_eval.config import load_config
trial = Path(sys.argv[1])
cfg = load_config([Path(sys.argv[3])], dataset_dir=trial)
out = run_and_draw(TrialSpec(trial.name, trial, cfg), figures=True)
assert out.figures and len(out.result.odometry) > 1
print(time.perf_counter() - start)
"""


def busy(stop: threading.Event) -> None:
    """Pure Python until ``stop``: holds the GIL whenever it may."""
    total = 0
    while not stop.is_set():
        for i in range(1000):
            total += i * i


def pool_seconds(trial: Path, interval_s: float, beside_busy: bool) -> float:
    """Wall seconds for the decode pool (with the per-frame detection) to hand over every
    frame of ``trial`` to a reader that does nothing else."""
    executors.DECODE_SWITCH_INTERVAL_S = interval_s
    cfg = load_config([CONFIG], dataset_dir=trial)
    stop = threading.Event()
    hog = threading.Thread(target=busy, args=(stop,), daemon=True)
    if beside_busy:
        hog.start()
    start = time.perf_counter()
    with TumSource(trial, cfg) as src:
        frames = executors.decoded_frames(src, cfg.input, None,
                                          executors.detecting(cfg.features, True))
        count = sum(1 for _ in frames)
    wall = time.perf_counter() - start
    stop.set()
    if beside_busy:
        hog.join()
    assert count > 1
    return wall


def zlib_crc32(chunk: memoryview) -> int:
    """The CRC-32 as vo_eval.io.png computed it before ISA-L's: CPython's zlib, in 5 kB
    pieces (it lets the GIL go for a longer buffer)."""
    crc = 0
    for start in range(0, len(chunk), 5 * 1024):
        crc = zlib.crc32(chunk[start : start + 5 * 1024], crc)
    return crc


def step_seconds(pairs: list[tuple[Path, Path]], beside_busy: bool) -> dict[str, float]:
    """Seconds a frame spends in each step of its loading, on this thread, per frame."""
    cfg = load_config([CONFIG], dataset_dir=pairs[0][0].parent.parent)
    scale = np.float32(cfg.camera.depth_scale)  # uint16 ÷ float32: float32, as read_depth_png
    stop = threading.Event()
    hog = threading.Thread(target=busy, args=(stop,), daemon=True)
    before = sys.getswitchinterval()
    sys.setswitchinterval(executors.DECODE_SWITCH_INTERVAL_S)
    if beside_busy:
        hog.start()
    spent: dict[str, float] = {}
    isal_crc = png_module._crc32

    def timed(step: str, fn: Any, *args: Any) -> Any:
        start = time.perf_counter()
        value = fn(*args)
        spent[step] = spent.get(step, 0.0) + time.perf_counter() - start
        return value

    def decoded(data: bytes | bytearray, flags: int) -> Any:
        return cv2.imdecode(np.frombuffer(data, np.uint8), flags)

    for rgb, depth in pairs:
        timed("check the files", file_problem, rgb)
        timed("check the files", file_problem, depth)
        rgb_b = timed("read the bytes", rgb.read_bytes)
        depth_b = timed("read the bytes", depth.read_bytes)
        timed("header and CRCs", image_size, rgb_b)
        timed("header and CRCs", image_size, depth_b)
        png_module._crc32 = zlib_crc32  # zlib's CRC in 5 kB pieces, as before
        timed("  (zlib's CRC)", image_size, rgb_b)
        timed("  (zlib's CRC)", image_size, depth_b)
        png_module._crc32 = isal_crc
        rgb_s = timed("inflate, check, store", checked_png, rgb_b, png_layout(rgb_b))
        depth_s = timed("inflate, check, store", checked_png, depth_b, png_layout(depth_b))
        bgr = timed("decode colour", decoded, rgb_s, cv2.IMREAD_COLOR)
        raw = timed("decode depth", decoded, depth_s, cv2.IMREAD_UNCHANGED)
        depth_m = timed("depth to metres", np.divide, raw, scale)
        timed("detection", detect_frame, bgr, depth_m, cfg.features, True)
    stop.set()
    if beside_busy:
        hog.join()
    sys.setswitchinterval(before)
    return {step: s / len(pairs) for step, s in spent.items()}


def trial_seconds(trial: Path, interval_s: float) -> float:
    proc = subprocess.run([sys.executable, "-c", _TRIAL, str(trial), str(interval_s),
                           str(CONFIG)], check=True, capture_output=True, text=True)
    return float(proc.stdout.split()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("trial", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    short = executors.DECODE_SWITCH_INTERVAL_S
    intervals = {"5 ms (Python's default)": 0.005, f"{short * 1e3:g} ms (the pool's)": short}
    print(f"uptime: {subprocess.run(['uptime'], capture_output=True, text=True).stdout}")
    with tempfile.TemporaryDirectory() as tmp:
        trial = first_frames(args.trial, Path(tmp) / args.trial.name, args.frames)
        pairs = frame_files(trial, [CONFIG])
        print(f"{len(pairs)} frames of {args.trial.name}; medians of {args.repeat}")
        pool: dict[tuple[str, bool], list[float]] = {}
        whole: dict[str, list[float]] = {name: [] for name in intervals}
        decodes = []
        for _ in range(args.repeat):
            decodes.append(decode(pairs)[0])
            for name, interval in intervals.items():
                for hog in (False, True):
                    pool.setdefault((name, hog), []).append(pool_seconds(trial, interval, hog))
                whole[name].append(trial_seconds(trial, interval))
        d = statistics.median(decodes)
        print(f"decode, one thread: {d:.2f} s")
        for (name, hog), walls in pool.items():
            print(f"  pool at {name:<24} {'beside a busy thread' if hog else 'alone':<21}: "
                  f"{statistics.median(walls):6.2f} s")
        for name, walls in whole.items():
            ratios = [w / x for w, x in zip(walls, decodes, strict=True)]
            print(f"  whole trial at {name:<24}: {statistics.median(walls):6.2f} s = "
                  f"{statistics.median(ratios):.2f}x decode")
        alone, beside = step_seconds(pairs, False), step_seconds(pairs, True)
        print(f"a frame's loading, step by step (ms a frame; beside a busy thread at "
              f"{short * 1e3:g} ms):")
        for step, s in alone.items():
            print(f"  {step:<16}: {s * 1e3:6.2f} alone, {beside[step] * 1e3:6.2f} beside")


if __name__ == "__main__":
    main()
