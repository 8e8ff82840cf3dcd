"""Start-up time of ``vo-eval`` commands against a bare ``python -c "import click"``.

Every command runs in a fresh interpreter (the installed ``vo-eval`` script beside this
Python), best of ``--repeat``; wall time and the child's CPU time (user + system) are
reported, each as a ratio to ``import click`` measured in the same script. Target:
``vo-eval --help`` and ``vo-eval check --help`` within 4×. The ``check`` row gates a
results folder of the shipped sample (``vo-eval run datasets/tum_fr1_xyz_60
--no-figures``, made once in a temporary folder) against its own baseline.

    python benchmarks/startup.py [--repeat 10]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "datasets" / "tum_fr1_xyz_60"
VO_EVAL = Path(sys.executable).parent / "vo-eval"


def _child_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def best_of(repeat: int, argv: list[str]) -> tuple[float, float]:
    """Smallest (wall, cpu) seconds of ``repeat`` runs of ``argv``; it must exit 0."""
    walls, cpus = [], []
    for _ in range(repeat):
        cpu, wall = _child_cpu_s(), time.perf_counter()
        proc = subprocess.run(argv, capture_output=True, check=False)
        walls.append(time.perf_counter() - wall)
        cpus.append(_child_cpu_s() - cpu)
        if proc.returncode != 0:
            sys.exit(f"{' '.join(argv)} exited {proc.returncode}: {proc.stderr.decode()}")
    return min(walls), min(cpus)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=10)
    args = parser.parse_args()
    exe = str(VO_EVAL)
    with tempfile.TemporaryDirectory() as tmp:
        results, baseline = Path(tmp) / "results", Path(tmp) / "baseline.json"
        subprocess.run([exe, "run", str(SAMPLE), "--out", str(results), "--no-figures"],
                       capture_output=True, check=True)  # fmt: skip
        subprocess.run([exe, "check", str(results), "--baseline", str(baseline),
                        "--update-baseline"], capture_output=True, check=True)  # fmt: skip
        cases = {
            "python -c pass": [sys.executable, "-c", "pass"],
            'python -c "import click"': [sys.executable, "-c", "import click"],
            "vo-eval --help": [exe, "--help"],
            "vo-eval --version": [exe, "--version"],
            "vo-eval check --help": [exe, "check", "--help"],
            "vo-eval compare --help": [exe, "compare", "--help"],
            "vo-eval inspect --help": [exe, "inspect", "--help"],
            "vo-eval run --help": [exe, "run", "--help"],
            "vo-eval bounds-map --help": [exe, "bounds-map", "--help"],
            "vo-eval calibrate-noise --help": [exe, "calibrate-noise", "--help"],
            "vo-eval check RESULTS": [exe, "check", str(results), "--baseline", str(baseline)],
        }
        times = {name: best_of(args.repeat, argv) for name, argv in cases.items()}
    wall0, cpu0 = times['python -c "import click"']
    print(f"best of {args.repeat}, fresh interpreters; ratios against import click")
    print(f"{'command':<30} {'wall ms':>8} {'ratio':>6} {'cpu ms':>8} {'ratio':>6}")
    for name, (wall, cpu) in times.items():
        ms = f"{1e3 * wall:8.1f} {wall / wall0:6.2f} {1e3 * cpu:8.1f} {cpu / cpu0:6.2f}"
        print(f"{name:<30} {ms}")


if __name__ == "__main__":
    main()
