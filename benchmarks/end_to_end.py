"""The whole ``vo-eval run`` command against single-thread decoding of the same frames.

Decode = reading and decoding every associated colour and depth PNG on one thread (what
any tool must do); run = the command as a user types it, in a fresh interpreter (start-up
and imports, reading, features, matching, bounds, every weighting, evaluation, every
results file and the figures), its wall time from outside. Both in this script,
alternated ``--repeat`` times (the variants in turn, each going first in one repeat of
so many); the medians and their ratio are reported (target: run ≤ 1.5× decode; 1.2× is
the decode-bound limit on 2 cores), with the stages the run recorded in ``run.json``
``timing_s`` (medians too).

1. A real recording, its first ``--frames`` colour frames, with ``--config``; also with
   one decode thread (``--set input.decode_threads=1``, the background thread before the
   pool) for comparison.
2. The paper's 10-trial oval (``configs/benchmarks/paper_oval.toml``) simulated into a
   temporary folder with ``--oval-frames`` frames a trial, run with ``--jobs 2``.

The package's bytecode is compiled first, as ``pip install`` does; without it
(``--no-compile``) every run compiles vo-eval's modules again where bytecode is not
written (``PYTHONDONTWRITEBYTECODE``, as on our CI machines).

    python benchmarks/end_to_end.py [TUM_FOLDER] [--frames 200 | --frames 0 (skip)]
        [--repeat 3] [--oval-frames 120 | --oval-frames 0 (skip)] [--no-compile]
        [--figures-only] [--other OTHER_VENV/bin/vo-eval ...]
"""

from __future__ import annotations

import argparse
import compileall
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2

from vo_eval.config import load_config
from vo_eval.io.tum import TumSource

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "datasets" / "tum_fr1_xyz"
VO_EVAL = str(Path(sys.executable).with_name("vo-eval"))
RUN_STAGES = ("import", "plan", "trials", "writing", "figures", "total")
TRIAL_STAGES = ("open", "prepare", "decode_cpu", "decode_wait", "vo", "vo_cpu", "evaluation",
                "import", "figures")


_VERSIONS = ("import numpy, scipy, cv2, matplotlib; print(f'numpy {numpy.__version__}, scipy "
             "{scipy.__version__}, opencv {cv2.__version__}, matplotlib "
             "{matplotlib.__version__}')")


def first_frames(src: Path, dst: Path, frames: int) -> Path:
    """``src`` with only its first ``frames`` colour frames listed (files linked)."""
    dst.mkdir(parents=True)
    for entry in src.iterdir():
        if entry.name not in ("rgb.txt", "depth.txt"):
            (dst / entry.name).symlink_to(entry.resolve())
    rgb = [ln for ln in (src / "rgb.txt").read_text().splitlines() if not ln.startswith("#")]
    rgb = rgb[:frames]
    t_last = float(rgb[-1].split()[0])
    depth = [ln for ln in (src / "depth.txt").read_text().splitlines()
             if not ln.startswith("#") and float(ln.split()[0]) <= t_last + 0.05]
    (dst / "rgb.txt").write_text("\n".join(rgb) + "\n")
    (dst / "depth.txt").write_text("\n".join(depth) + "\n")
    return dst


def frame_files(trial: Path, config: Sequence[Path]) -> list[tuple[Path, Path]]:
    """The associated (colour, depth) files of a TUM folder, as ``run`` pairs them."""
    cfg = load_config(list(config), dataset_dir=trial)
    with TumSource(trial, cfg) as src:
        return [(trial / r, trial / d) for r, d in zip(src._rgb, src._depth, strict=True)]


def decode(pairs: Sequence[tuple[Path, Path]]) -> tuple[float, float]:
    """Wall and CPU seconds to read and decode every pair on this thread."""
    start, cpu = time.perf_counter(), time.thread_time()
    for rgb, depth in pairs:
        if cv2.imread(str(rgb), cv2.IMREAD_COLOR) is None or cv2.imread(
            str(depth), cv2.IMREAD_UNCHANGED
        ) is None:
            raise SystemExit(f"cannot decode {rgb} / {depth}")
    return time.perf_counter() - start, time.thread_time() - cpu


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_command(args: Sequence[str], out: Path) -> tuple[float, float, dict[str, Any]]:
    """Wall seconds of ``vo-eval run ARGS --out OUT`` in a fresh interpreter, its CPU
    seconds (every thread and worker process), and its ``run.json`` ``timing_s``
    (``ARGS`` may start with ``@EXECUTABLE``: another installation's ``vo-eval``)."""
    exe = VO_EVAL
    if args and args[0].startswith("@"):
        exe, args = args[0][1:], args[1:]
    start, cpu = time.perf_counter(), _children_cpu()
    subprocess.run([exe, "run", *args, "--out", str(out), "--force"], check=True,
                   capture_output=True, text=True)
    wall, cpu = time.perf_counter() - start, _children_cpu() - cpu
    timing: dict[str, Any] = json.loads((out / "run.json").read_text())["timing_s"]
    return wall, cpu, timing


def compare(label: str, pairs: Sequence[tuple[Path, Path]], variants: dict[str, list[str]],
            out: Path, repeat: int, cpu: bool = True) -> None:
    """Alternate decode and each run variant ``repeat`` times; print medians, ratios and
    the median stage times of each variant (``cpu``: and the run's CPU time, which only
    counts processes the run waits for, not ``--jobs`` workers of its fork server)."""
    decodes: list[float] = []
    decode_cpus: list[float] = []
    walls: dict[str, list[float]] = {v: [] for v in variants}
    cpus: dict[str, list[float]] = {v: [] for v in variants}
    timings: dict[str, list[dict[str, Any]]] = {v: [] for v in variants}
    loads = []
    for k in range(repeat):
        wall, cpu = decode(pairs)
        decodes.append(wall)
        decode_cpus.append(cpu)
        names = list(variants)
        for name in names[k % len(names):] + names[: k % len(names)]:  # each first in turn
            wall, cpu, timing = run_command(variants[name], out / f"{name}{k}")
            walls[name].append(wall)
            cpus[name].append(cpu)
            timings[name].append(timing)
        loads.append(os.getloadavg()[0])
    d, dc = statistics.median(decodes), statistics.median(decode_cpus)
    print(f"\n{label}: {len(pairs)} frames, load average {', '.join(f'{x:.1f}' for x in loads)}")
    print(f"  decode, one thread : {d:6.2f} s wall (median of {repeat}: "
          f"{', '.join(f'{x:.2f}' for x in decodes)}), {dc:.2f} s CPU")
    for name in variants:
        w, c = statistics.median(walls[name]), statistics.median(cpus[name])
        ratios = [r / x for r, x in zip(walls[name], decodes, strict=True)]
        print(f"  run {name:<16}: {w:6.2f} s = {w / d:.2f}x decode (per pair: "
              f"{', '.join(f'{r:.2f}' for r in ratios)}x)"
              + (f"; CPU {c:.2f} s = {c / dc:.2f}x decode CPU" if cpu else ""))
        run_t = {s: statistics.median(t["run"].get(s, 0.0) for t in timings[name])
                 for s in RUN_STAGES}
        print("    run stages (s)  : " + ", ".join(f"{s} {v:.2f}" for s, v in run_t.items())
              + f"; start-up outside them {w - run_t['total']:.2f}")
        trial_t = {s: statistics.median(sum(tt.get(s, 0.0) for tt in t["trials"].values())
                                        for t in timings[name]) for s in TRIAL_STAGES}
        print("    trial stages (s, summed over trials): "
              + ", ".join(f"{s} {v:.2f}" for s, v in trial_t.items()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("trial", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--config", type=Path, default=ROOT / "configs" / "tum_fr1.toml")
    parser.add_argument("--frames", type=int, default=200,
                        help="colour frames of TUM_FOLDER (0: skip the recording)")
    parser.add_argument("--oval-frames", type=int, default=120,
                        help="frames per simulated oval trial (0: skip the oval)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-compile", action="store_true",
                        help="leave vo-eval's bytecode as it is (see above)")
    parser.add_argument("--figures-only", action="store_true",
                        help="of the recording, only the run with figures (and --other's)")
    parser.add_argument("--other", type=Path, action="append", default=[],
                        help="another installation's vo-eval executable (e.g. a venv with "
                        "other library versions): its run with figures, alternated too")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    if not args.no_compile:
        for package in ("vo_eval", "cli"):
            compileall.compile_dir(ROOT / package, quiet=1)
    print(f"bytecode: {'as found' if args.no_compile else 'compiled first'}")
    print(f"uptime: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        if args.frames > 0:
            trial = first_frames(args.trial, tmp / args.trial.name, args.frames)
            pairs = frame_files(trial, [args.config])
            common = [str(trial), "--config", str(args.config)]
            variants = {"figures": common}
            if not args.figures_only:
                variants["one decode thread"] = [*common, "--set", "input.decode_threads=1"]
                variants["no figures"] = [*common, "--no-figures"]
            for k, exe in enumerate(args.other):
                variants[f"figures, other {k + 1}"] = [f"@{exe}", *common]
                print(f"other {k + 1}: {exe}: " + subprocess.run(
                    [str(exe.with_name("python")), "-c", _VERSIONS], capture_output=True,
                    text=True, check=True).stdout.strip())
            print("this one: " + subprocess.run([sys.executable, "-c", _VERSIONS],
                  capture_output=True, text=True, check=True).stdout.strip())
            compare(f"{args.trial.name} (first {args.frames} colour frames)", pairs, variants,
                    tmp / "r", args.repeat)
        if args.oval_frames > 0:
            oval = tmp / "oval"
            start = time.perf_counter()
            subprocess.run([VO_EVAL, "simulate", str(ROOT / "configs" / "benchmarks" /
                                                     "paper_oval.toml"), "--out", str(oval),
                            "--frames", str(args.oval_frames), "--jobs", "2"],
                           check=True, capture_output=True, text=True)
            print(f"\n(simulated the oval in {time.perf_counter() - start:.0f} s)")
            trials = sorted(p.parent for p in oval.glob("*/rgb.txt"))
            oval_pairs = [p for t in trials for p in frame_files(t, [])]
            compare(f"paper_oval, {len(trials)} trials x {args.oval_frames} frames, --jobs 2",
                    oval_pairs, {"jobs 2": [str(oval), "--jobs", "2"]}, tmp / "o",
                    args.repeat, cpu=False)
    print(f"\nuptime: {subprocess.run(['uptime'], capture_output=True, text=True).stdout}")


if __name__ == "__main__":
    main()
