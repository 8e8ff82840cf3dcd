"""What a run's figures cost: CPU seconds against single-thread decoding of the same frames.

One fixed trial (the first ``--frames`` colour frames of a TUM recording, with
``--config``) is run once; then, alternated ``--repeat`` times in this process, one
thread:

- decode: reading and decoding every colour and depth PNG of the trial (cv2, one thread);
- figures: the trial's three figures and the run's ``percent_errors``, from the arrays
  the run holds, drawn and encoded as ``vo-eval run`` does (``report.figures``, after
  ``warm_up``, which a run does on a background thread during its VO);
- old path: the same figures as they were drawn before (the constrained layout, run by
  ``savefig`` in an extra draw without output, and matplotlib's PNG writer).

Medians of CPU (``time.process_time``) and wall seconds, per figure and in all, with
their ratio to the decode CPU and the old path's ratio to the new. The old path is
rebuilt on today's figures, so it is close to, not exactly, the old code; for the old
code itself run this script on an older tree (``git archive <commit> vo_eval | tar -x -C
/tmp/old`` and ``PYTHONPATH=/tmp/old``): its "new" column is then that tree's figures.

    python benchmarks/figures_speed.py [TUM_FOLDER] [--frames 200] [--repeat 5]
"""

from __future__ import annotations

import argparse
import io
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import pandas as pd
from end_to_end import DEFAULT, ROOT, decode, first_frames, frame_files
from matplotlib.figure import Figure

from vo_eval.app.plan import plan_trials
from vo_eval.app.run import run_trial
from vo_eval.io.results import frames_columns, series_columns
from vo_eval.report import figures as plots
from vo_eval.runner import TrialResult


def drawn(res: TrialResult) -> Iterator[tuple[str, Figure]]:
    """The figures of a run of this one trial, as ``run`` builds them."""
    rows = pd.DataFrame([m.row.cells() for m in res.every_method])
    yield from plots.trial_figures(res.name, pd.DataFrame(series_columns(res)),
                                   pd.DataFrame(frames_columns(res)), rows)  # fmt: skip
    yield from plots.run_figures(rows)


def old_png(fig: Figure) -> bytes:
    """``fig`` as the figures were saved before: constrained layout, ``savefig``."""
    fig.set_layout_engine("constrained")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=plots.DPI, metadata={"Software": None})
    return buffer.getvalue()


def timed(res: TrialResult, render: Callable[[Figure], bytes]) -> dict[str, tuple[float, float]]:
    """Per figure (and ``all``), CPU and wall seconds to build and render it."""
    out: dict[str, tuple[float, float]] = {}
    cpu, wall = time.process_time(), time.perf_counter()
    with plots.figure_style():
        figures = drawn(res)
        while True:
            c, w = time.process_time(), time.perf_counter()
            try:
                stem, fig = next(figures)
            except StopIteration:
                break
            render(fig)
            out[stem.split("_")[-1]] = (time.process_time() - c, time.perf_counter() - w)
    out["all"] = (time.process_time() - cpu, time.perf_counter() - wall)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("trial", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--config", type=Path, default=ROOT / "configs" / "tum_fr1.toml")
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    print(f"uptime: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    with tempfile.TemporaryDirectory() as tmp:
        trial = first_frames(args.trial, Path(tmp) / args.trial.name, args.frames)
        pairs = frame_files(trial, [args.config])
        spec = plan_trials([trial], [args.config])[0]
        res = run_trial(spec)
        with plots.figure_style():
            plots.warm_up()
        decodes: list[float] = []
        runs: dict[str, list[dict[str, tuple[float, float]]]] = {"new": [], "old": []}
        renders: dict[str, Callable[[Figure], bytes]] = {"new": plots.figure_bytes, "old": old_png}
        for k in range(args.repeat):
            decodes.append(decode(pairs)[1])
            for name in sorted(renders, reverse=k % 2 == 1):  # each goes first half the time
                runs[name].append(timed(res, renders[name]))
    dc = statistics.median(decodes)
    print(f"\n{args.trial.name}, first {args.frames} colour frames ({len(pairs)} pairs); "
          f"medians of {args.repeat}")
    print(f"  decode, one thread: {dc:.3f} s CPU")

    def med(name: str, key: str, i: int) -> float:
        return statistics.median(r[key][i] for r in runs[name])

    keys: list[str] = list(runs["new"][0])
    print(f"  {'figure':<12} {'CPU new':>8} {'CPU old':>8} {'old/new':>8} "
          f"{'wall new':>9} {'wall old':>9}")
    for key in keys:
        new, old = med("new", key, 0), med("old", key, 0)
        print(f"  {key:<12} {new:8.3f} {old:8.3f} {old / new:7.2f}x "
              f"{med('new', key, 1):9.3f} {med('old', key, 1):9.3f}")
    new, old = med("new", "all", 0), med("old", "all", 0)
    print(f"  figures / decode CPU: new {new / dc:.3f}, old {old / dc:.3f}; "
          f"CPU {100.0 * (1.0 - new / old):.0f}% less than the old path")
    print(f"uptime: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")


if __name__ == "__main__":
    main()
