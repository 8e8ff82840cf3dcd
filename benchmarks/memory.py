"""Peak memory of ``vo-eval run`` against trial length (1k, 5k, 20k frames).

Frames are read lazily, so the peak should hardly grow with the trial: what grows is
only the per-frame results the tables and figures need (odometry columns, error series,
the 90 Hz ground truth; about 1 KB a frame), not the images.

The trials are cheap synthetic TUM folders: a handful of small textured colour PNGs
and flat depth PNGs, each frame a link of its own to one of them (a folder listing
one image for two frames is refused), a straight 30 Hz ground truth. Each length runs
in a fresh subprocess; its peak RSS (``ru_maxrss``) is reported.

    python benchmarks/memory.py [--frames 1000 5000 20000] [--size 160x120]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from vo_eval.app.plan import split_sweep
from vo_eval.errors import ConfigError

DISTINCT_IMAGES = 8
RATE_HZ = 30.0


def synthetic_trial(folder: Path, frames: int, width: int = 160, height: int = 120) -> Path:
    """A TUM folder of ``frames`` frames moving 1 cm per frame along the optical axis."""
    rng = np.random.default_rng(0)
    (folder / "rgb").mkdir(parents=True)
    (folder / "depth").mkdir()
    for k in range(DISTINCT_IMAGES):
        noise = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
        cv2.imwrite(str(folder / "rgb" / f"image{k}.png"), cv2.GaussianBlur(noise, (5, 5), 1.5))
        depth = np.full((height, width), 2.0 * 5000, np.uint16)  # a wall 2 m away
        cv2.imwrite(str(folder / "depth" / f"image{k}.png"), depth)
    t0 = 1_000_000.0
    rgb, dep, gt = ["# rgb"], ["# depth"], ["# t tx ty tz qx qy qz qw"]
    for i in range(frames):
        t = t0 + i / RATE_HZ
        # A file of its own a frame (a link): a folder listing one image twice is refused.
        for kind in ("rgb", "depth"):
            (folder / kind / f"{i}.png").symlink_to(f"image{i % DISTINCT_IMAGES}.png")
        rgb.append(f"{t:.6f} rgb/{i}.png")
        dep.append(f"{t + 0.001:.6f} depth/{i}.png")
    for i in range(frames * 3 + 3):  # mocap at 90 Hz over the whole trial
        t = t0 + i / (3 * RATE_HZ) - 1 / (3 * RATE_HZ)
        gt.append(f"{t:.6f} 0 0 {0.01 * RATE_HZ * (t - t0):.6f} 0 0 0 1")
    (folder / "rgb.txt").write_text("\n".join(rgb) + "\n")
    (folder / "depth.txt").write_text("\n".join(dep) + "\n")
    (folder / "groundtruth.txt").write_text("\n".join(gt) + "\n")
    (folder / "vo-eval.toml").write_text(
        f"[camera]\nfx = {width * 0.8}\nfy = {width * 0.8}\ncx = {width / 2}\ncy = {height / 2}\n"
        "distortion = []\n[evaluation]\nvertical = \"y\"\n"
    )
    return folder


_CHILD = """
import json, resource, sys, time
from pathlib import Path
from vo_eval.app.run import run
t = time.perf_counter()
run([Path(sys.argv[1])], Path(sys.argv[2]), overrides=sys.argv[3:], figures=False,
    argv=["memory.py"])
print(json.dumps({"seconds": time.perf_counter() - t,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def measure(trial: Path, out: Path, overrides: list[str]) -> dict[str, float]:
    """Run one trial in a fresh interpreter (``--set`` ``overrides``); its wall time and
    peak RSS."""
    done = subprocess.run([sys.executable, "-c", _CHILD, str(trial), str(out), *overrides],
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode:
        last = (done.stderr.strip().splitlines() or ["(nothing on stderr)"])[-1]
        raise SystemExit(f"memory.py: the run on {trial} failed: {last}")
    result: dict[str, float] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[1000, 5000, 20000])
    parser.add_argument("--size", default="160x120", help="image width x height")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="a config override, as run --set")
    args = parser.parse_args()
    if len(set(args.frames)) < 2 or min(args.frames) < 2:
        parser.error("--frames: at least two different lengths, each of 2 frames or more")
    try:
        width, height = (int(v) for v in args.size.split("x"))
    except ValueError:
        parser.error(f"--size {args.size!r}: WIDTHxHEIGHT, e.g. 160x120")
    if min(width, height) < 16:
        parser.error(f"--size {args.size!r}: at least 16x16")
    args.frames = sorted(set(args.frames))
    for text in args.overrides:
        try:
            values = split_sweep(text)[1]
        except ConfigError as exc:
            parser.error(str(exc))
        if len(values) > 1:  # a sweep would measure several runs as one
            parser.error(f"--set {text!r}: one value, not a sweep")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.frames:
            trial = synthetic_trial(Path(tmp) / f"t{n}", n, width, height)
            t = time.perf_counter()
            got = measure(trial, Path(tmp) / f"r{n}", args.overrides)
            rows.append((n, got))
            print(f"{n:6d} frames: peak RSS {got['peak_rss_mb']:7.1f} MB, run "
                  f"{got['seconds']:6.1f} s (wall incl. start {time.perf_counter() - t:.1f} s)",
                  flush=True)
    (n0, r0), (n1, r1) = rows[0], rows[-1]
    slope_kb = (r1["peak_rss_mb"] - r0["peak_rss_mb"]) * 1024 / (n1 - n0)
    frame_kb = width * height * (3 + 4) / 1024  # one decoded colour + float depth frame
    print(f"peak RSS ratio {n1} / {n0} frames: {r1['peak_rss_mb'] / r0['peak_rss_mb']:.2f}x "
          f"({slope_kb:.2f} KB per extra frame; a decoded frame is {frame_kb:.0f} KB)")


if __name__ == "__main__":
    main()
