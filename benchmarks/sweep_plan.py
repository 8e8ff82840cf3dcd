"""CPU time to plan a large ``--set`` sweep: every combination's config, before any trial.

A 200 × 200 sweep (40 000 combinations) over the shipped sample, planned twice: once with
a bad value at the very end of the slowest-varying key (refused before any combination is
built), once with every value good (all 40 000 configs built). One thread, CPU time
(``time.process_time``). Usage::

    python benchmarks/sweep_plan.py [--values 200]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from vo_eval.app.plan import plan_trials
from vo_eval.errors import ConfigError

SAMPLE = Path(__file__).resolve().parents[1] / "datasets" / "tum_fr1_xyz_60"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--values", type=int, default=200, help="values per swept key")
    n = parser.parse_args().values
    k_b = [f"{1 + i / 1000:.3f}" for i in range(n)]
    features = ",".join(str(100 + i) for i in range(n))
    for label, values in (("last value bad", [*k_b[:-1], "-1"]), ("all good", k_b)):
        sweep = [f"matching.k_b={','.join(values)}", f"features.max_features={features}"]
        start = time.process_time()
        try:
            planned = len(plan_trials([SAMPLE], (), sweep))
        except ConfigError as exc:
            planned = 0
            print(f"  refused: {exc}")
        cpu_s = time.process_time() - start
        print(f"{n * n} combinations, {label}: {planned} planned in {cpu_s:.2f} s CPU")


if __name__ == "__main__":
    main()
