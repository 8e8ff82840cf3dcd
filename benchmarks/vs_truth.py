"""A run's VO on simulated trials against the simulator's exact poses, not the mocap.

Usage:
    python benchmarks/vs_truth.py RESULTS_FOLDER SIM_FOLDER

``RESULTS_FOLDER`` is the output of ``vo-eval run SIM_FOLDER``; ``SIM_FOLDER`` holds the
trials with their ``truth.txt`` (exact base poses at the frame times). Per trial and
method: the summed VO distance and heading change (``frames.csv``) against the summed
exact ones, in % — free of the ground truth's own noise (mocap noise lengthens a path),
which the tool's percentages include.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from vo_eval.io.tum import read_tum_trajectory
from vo_eval.schema import METHOD_ORDER, method_column
from vo_eval.sim.trajectory import frame_steps


def _column(path: Path, name: str) -> np.ndarray:
    header = path.open(encoding="utf-8").readline().rstrip("\n").split(",")
    data = np.genfromtxt(path, delimiter=",", skip_header=1, usecols=header.index(name))
    return np.atleast_1d(data)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("results", type=Path)
    parser.add_argument("sims", type=Path)
    args = parser.parse_args()
    print(f"{'trial':<12} {'method':<17} {'distance %':>10} {'heading %':>10}")
    for trial, method, dist, head in errors_vs_truth(args.results, args.sims):
        print(f"{trial:<12} {method:<17} {dist:+10.2f} {head:+10.2f}")


def errors_vs_truth(results: Path, sims: Path) -> list[tuple[str, str, float, float]]:
    """(trial, method, distance %, heading %) of every trial and paper method of a run's
    ``results`` against the exact poses of ``sims`` (NaN: under 0.1 m / 0.2 rad)."""
    out = []
    for trial in sorted((results / "trials").iterdir()):
        sim = sims / trial.name if (sims / trial.name).is_dir() else sims
        truth = read_tum_trajectory(sim / "truth.txt")
        yaw = np.unwrap(2 * np.arctan2(truth.quat_xyzw[:, 2], truth.quat_xyzw[:, 3]))
        length, theta = frame_steps(np.column_stack([truth.position_m[:, :2], yaw]))
        frames = trial / "frames.csv"
        for method in METHOD_ORDER:
            vo_l = _column(frames, method_column("L_m", method))[1:]
            vo_t = _column(frames, method_column("theta12_rad", method))[1:]
            path = length.sum()
            dist = 100 * (vo_l.sum() - path) / path if path > 0.1 else float("nan")
            turn = np.abs(theta).sum()
            head = 100 * (vo_t.sum() - theta.sum()) / turn if turn > 0.2 else float("nan")
            out.append((trial.name, method, float(dist), float(head)))
    return out


if __name__ == "__main__":
    main()
