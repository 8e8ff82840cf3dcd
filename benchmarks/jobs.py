"""``vo-eval run --jobs 2`` against ``--jobs 1`` on the same trials (speed-up on 2 cores).

The same real trial listed ``--copies`` times (each copy is a separate trial), run
through the library entry point of ``vo-eval run``, each run in a fresh interpreter;
wall times include starting the fork server and the worker processes. A run of one
trial per worker gives that start-up cost, and the wall time per extra trial. Three
runs, each summary byte-identical to the first:

- ``--jobs 1`` as users run it: frames decode in a background thread while the VO
  runs, and OpenCV uses its thread pool, so one trial already keeps ~2 cores busy;
- ``--jobs 2``: two worker processes, each single-threaded (``use_one_thread``);
- ``--jobs 1`` single-threaded, the unit of work a worker does: the speed-up of
  ``--jobs 2`` over it is how well trials scale across processes.

    python benchmarks/jobs.py [TUM_FOLDER] [--copies 8] [--jobs 2]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "datasets" / "tum_fr1_xyz"
SAMPLE = ROOT / "datasets" / "tum_fr1_xyz_60"


_CHILD = """
import sys, time
from pathlib import Path
from vo_eval.app.run import run
from vo_eval.app.executors import use_one_thread
out, config, jobs, one_thread, *inputs = sys.argv[1:]
if one_thread == "1":
    use_one_thread()
t = time.perf_counter()
run([Path(p) for p in inputs], Path(out), [Path(config)], jobs=int(jobs), figures=False,
    argv=["jobs.py"])
print(time.perf_counter() - t)
"""


def timed(
    inputs: list[Path], out: Path, jobs: int, config: Path, one_thread: bool = False
) -> float:
    """Wall seconds of ``run`` in a fresh interpreter (as a user's ``vo-eval run``: each
    run starts its own fork server and workers), imports excluded."""
    args = [str(out), str(config), str(jobs), "1" if one_thread else "0", *map(str, inputs)]
    done = subprocess.run([sys.executable, "-c", _CHILD, *args], check=True,
                          capture_output=True, text=True)
    return float(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("trial", nargs="?", type=Path,
                        default=DEFAULT if DEFAULT.is_dir() else SAMPLE)
    parser.add_argument("--config", type=Path, default=ROOT / "configs" / "tum_fr1.toml")
    parser.add_argument("--copies", type=int, default=8)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    if args.copies <= args.jobs:
        parser.error(f"--copies must exceed --jobs ({args.jobs}): the extra trials give the "
                     "per-trial figure")
    inputs = [args.trial] * args.copies
    few = inputs[: args.jobs]  # one trial per worker: the cost of starting the workers
    with tempfile.TemporaryDirectory() as tmp:
        load = os.getloadavg()[0]
        one = timed(inputs, Path(tmp) / "j1", 1, args.config)
        many = timed(inputs, Path(tmp) / "jn", args.jobs, args.config)
        start = timed(few, Path(tmp) / "jn_few", args.jobs, args.config)
        serial = timed(inputs, Path(tmp) / "j1s", 1, args.config, one_thread=True)
        first = (Path(tmp) / "j1" / "summary.csv").read_bytes()
        same = all((Path(tmp) / d / "summary.csv").read_bytes() == first for d in ("jn", "j1s"))
    per_trial = serial / len(inputs)
    marginal = (many - start) / (len(inputs) - len(few))  # wall per extra trial
    print(f"{args.copies} trials of {args.trial.name} on {os.cpu_count()} CPUs; load average "
          f"{load:.1f} before, {os.getloadavg()[0]:.1f} after (other work shares the cores)")
    print(f"--jobs 1: {one:6.1f} s   --jobs 1 single-threaded: {serial:6.1f} s   "
          f"--jobs {args.jobs}: {many:6.1f} s ({len(few)} trials: {start:.1f} s)   "
          f"summaries identical: {same}")
    print(f"speed-up of --jobs {args.jobs}: {one / many:.2f}x over --jobs 1, "
          f"{serial / many:.2f}x over --jobs 1 single-threaded; per extra trial "
          f"{per_trial / marginal:.2f}x ({per_trial:.2f} s a trial single-threaded, "
          f"{marginal:.2f} s with {args.jobs} workers); starting the workers costs "
          f"{start - per_trial:.1f} s")

if __name__ == "__main__":
    main()
