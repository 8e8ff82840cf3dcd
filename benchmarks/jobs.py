"""``vo-eval run --jobs 2`` against ``--jobs 1`` on the same trials (speed-up on 2 cores).

The same real trial listed ``--copies`` times (each copy is a separate trial), run
through the library entry point of ``vo-eval run``; wall times include starting the
worker processes. The two summaries must be byte-identical.

    python benchmarks/jobs.py [TUM_FOLDER] [--copies 4] [--jobs 2]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from vo_eval.app.run import run

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "datasets" / "tum_fr1_xyz"
SAMPLE = ROOT / "datasets" / "tum_fr1_xyz_60"


def timed(inputs: list[Path], out: Path, jobs: int, config: Path) -> float:
    """Wall seconds of one run (worker CPU time is not ours to see: the workers are
    children of the fork server)."""
    t = time.perf_counter()
    run(inputs, out, [config], jobs=jobs, figures=False, argv=["jobs.py"])
    return time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("trial", nargs="?", type=Path,
                        default=DEFAULT if DEFAULT.is_dir() else SAMPLE)
    parser.add_argument("--config", type=Path, default=ROOT / "configs" / "tum_fr1.toml")
    parser.add_argument("--copies", type=int, default=4)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    inputs = [args.trial] * args.copies
    with tempfile.TemporaryDirectory() as tmp:
        load = os.getloadavg()[0]
        one = timed(inputs, Path(tmp) / "j1", 1, args.config)
        many = timed(inputs, Path(tmp) / f"j{args.jobs}", args.jobs, args.config)
        same = (Path(tmp) / "j1" / "summary.csv").read_bytes() == (
            Path(tmp) / f"j{args.jobs}" / "summary.csv"
        ).read_bytes()
    print(f"{args.copies} trials of {args.trial.name} on {os.cpu_count()} CPUs; load average "
          f"{load:.1f} before, {os.getloadavg()[0]:.1f} after (other work shares the cores)")
    print(f"--jobs 1: {one:6.1f} s   --jobs {args.jobs}: {many:6.1f} s   "
          f"speed-up {one / many:.2f}x   summaries identical: {same}")


if __name__ == "__main__":
    main()
