"""Planar regimes against the simulator's exact poses: the default constant-velocity
prior (the last well-matched frame, ``prior.window_frames = 1``, with the box's search on
a collapse, ``matching.prior_search_steps = 3``) against the earlier default (a 5-frame
average, no search) and against the box recentred on its matches' median too
(``matching.prior_recentre_steps = 3``, off by default).

Every ``configs/benchmarks/regimes/*.toml`` (2 trials each, no wheel odometry: other
cameras, heights, pitch, speeds, frame rates, paths and rooms) plus
``configs/benchmarks/fast_turns_15fps.toml``, ``fast_turns_10fps.toml`` and
``slalom_fast.toml`` is simulated into ``--work``, run in each setting (``vo-eval run
--jobs 2 --no-figures --prior constant_velocity [--set ...]``) and scored by
``benchmarks/vs_truth.py``'s summed distance and heading against ``truth.txt``. Printed:
per regime and paper method, the worst trial's error in each setting.

    python benchmarks/regimes.py [--work DIR] [--only NAME ...] [--settings NAME ...]
        [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from vs_truth import errors_vs_truth

ROOT = Path(__file__).resolve().parents[1]
VO_EVAL = str(Path(sys.executable).with_name("vo-eval"))
# Setting → its --set overrides.
SETTINGS = {
    "default": [],
    "before": ["prior.window_frames=5", "matching.prior_search_steps=0"],
    "recentred": ["matching.prior_recentre_steps=3"],
}


def vo_eval(*args: str) -> None:
    """``vo-eval ARGS`` from the repository; its own one-line error if it fails."""
    done = subprocess.run([VO_EVAL, *args], capture_output=True, text=True, cwd=ROOT)
    if done.returncode:
        last = (done.stderr.strip().splitlines() or ["(nothing on stderr)"])[-1]
        raise SystemExit(f"regimes.py: vo-eval {args[0]} failed: {last}")


def configs(only: list[str]) -> list[Path]:
    bench = ROOT / "configs" / "benchmarks"
    found = [*sorted((bench / "regimes").glob("*.toml")), bench / "fast_turns_15fps.toml",
             bench / "fast_turns_10fps.toml", bench / "slalom_fast.toml"]  # fmt: skip
    return [p for p in found if not only or p.stem in only]


def worst(values: list[float]) -> str:
    finite = [v for v in values if v == v]
    return f"{max(finite, key=abs):+8.2f}" if finite else "     nan"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--work", type=Path, default=None)
    parser.add_argument("--only", nargs="*", default=[])
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS),
                        help="the settings to run (default: all)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="an override for every setting, as run --set "
                        "(e.g. matching.correspondence=redetect); a setting's own come after")
    args = parser.parse_args()
    unknown = set(args.only) - {p.stem for p in configs([])}
    if unknown:
        parser.error(f"--only: no regime {', '.join(sorted(unknown))}")
    work = args.work or Path(tempfile.mkdtemp(prefix="regimes_"))
    settings = {name: SETTINGS[name] for name in args.settings}
    heads = [f"{k} {name}" for k in ("dist", "head") for name in settings]
    print(f"{'regime':<18} {'method':<17}" + " ".join(f"{h:>14}" for h in heads))
    for cfg in configs(args.only):
        sims = work / "sims" / cfg.stem
        vo_eval("simulate", str(cfg), "-o", str(sims), "--jobs", "2", "--force")
        scores = {}
        for name, sets in settings.items():
            res = work / "res" / f"{cfg.stem}_{name}"
            vo_eval("run", str(sims), "--out", str(res), "--jobs", "2", "--no-figures",
                    "--prior", "constant_velocity",
                    *(a for kv in [*args.overrides, *sets] for a in ("--set", kv)), "--force")
            scores[name] = errors_vs_truth(res, sims)
        for method in dict.fromkeys(m for score in scores.values() for _, m, _, _ in score):
            cells = [worst([s[k] for s in scores[name] if s[1] == method])
                     for k in (2, 3) for name in settings]  # fmt: skip
            print(f"{cfg.stem:<18} {method:<17}" + " ".join(f"{c:>14}" for c in cells),
                  flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
