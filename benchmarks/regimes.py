"""Planar regimes against the simulator's exact poses: the default constant-velocity
prior (the last well-matched frame, ``prior.window_frames = 1``) against a 5-frame average.

Every ``configs/benchmarks/regimes/*.toml`` (2 trials each, no wheel odometry: other
cameras, heights, pitch, speeds, frame rates, paths and rooms) plus
``configs/benchmarks/fast_turns_15fps.toml`` and ``slalom_fast.toml`` is simulated into
``--work``, run with each window (``vo-eval run --jobs 2 --no-figures --prior
constant_velocity --set prior.window_frames=W``) and scored by
``benchmarks/vs_truth.py``'s summed distance and heading against ``truth.txt``. Printed:
per regime and paper method, the worst trial's error in each setting.

    python benchmarks/regimes.py [--work DIR] [--only NAME ...]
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
WINDOWS = (1, 5)


def configs(only: list[str]) -> list[Path]:
    bench = ROOT / "configs" / "benchmarks"
    found = [*sorted((bench / "regimes").glob("*.toml")), bench / "fast_turns_15fps.toml",
             bench / "slalom_fast.toml"]  # fmt: skip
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
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="regimes_"))
    heads = [f"{k} w{w}" for k in ("dist", "head") for w in WINDOWS]
    print(f"{'regime':<18} {'method':<17}" + "".join(f"{h:>9}" for h in heads))
    for cfg in configs(args.only):
        sims = work / "sims" / cfg.stem
        subprocess.run([VO_EVAL, "simulate", str(cfg), "-o", str(sims), "--jobs", "2",
                        "--force"], check=True, capture_output=True, cwd=ROOT)  # fmt: skip
        scores = {}
        for w in WINDOWS:
            res = work / "res" / f"{cfg.stem}_w{w}"
            subprocess.run([VO_EVAL, "run", str(sims), "--out", str(res), "--jobs", "2",
                            "--no-figures", "--prior", "constant_velocity", "--set",
                            f"prior.window_frames={w}", "--force"],
                           check=True, capture_output=True, cwd=ROOT)  # fmt: skip
            scores[w] = errors_vs_truth(res, sims)
        for method in dict.fromkeys(m for _, m, _, _ in scores[WINDOWS[0]]):
            cells = [worst([s[k] for s in scores[w] if s[1] == method])
                     for k in (2, 3) for w in WINDOWS]  # fmt: skip
            print(f"{cfg.stem:<18} {method:<17}" + " ".join(cells), flush=True)


if __name__ == "__main__":
    main()
