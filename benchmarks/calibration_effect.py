"""What each simulated trial's calibration draw alone does to its distance and heading errors.

Usage:
    python benchmarks/calibration_effect.py SIM_FOLDER [--jobs N] [--set KEY=VALUE ...]

``SIM_FOLDER`` is the output of ``vo-eval simulate`` (e.g. ``configs/benchmarks/
paper_oval.toml``, which draws an error in f_x, f_y, c_x, c_y per trial within the
paper's bounds). Every trial is evaluated twice with ``vo_eval.runner.evaluate_trial``:

- as ``vo-eval run`` does, with the intrinsics its ``vo-eval.toml`` gives the VO (the
  drawn calibration error included);
- with the exact intrinsics of its ``simulation.toml`` and nothing else changed.

The same images, depth noise, prior and weighting go into both, so the difference is what
the calibration draw does, through whichever features are matched and however they are
weighted (the error the 1-pt solution makes from a calibration error depends on where the
features are, and f_y and c_y reach the level frame through the camera pitch); the exact
run is what is left after it. This costs one more VO run per trial, and needs no model of
the feature distribution or linearisation. ``--set`` applies to both runs (e.g.
``matching.correspondence=redetect``).
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from vo_eval.app.executors import use_one_thread
from vo_eval.config import Config, load_config
from vo_eval.io.tum import TumSource
from vo_eval.runner import evaluate_trial
from vo_eval.sim.config import load_sim_config

Row = tuple[str, dict[str, float], dict[str, tuple[float, float]], dict[str, tuple[float, float]]]


def _errors(folder: Path, cfg: Config) -> dict[str, tuple[float, float]]:
    with TumSource(folder, cfg) as src:
        result = evaluate_trial(folder.name, src, cfg)
    return {
        m.method.value: (m.row.distance_error_pct, m.row.heading_error_pct)
        for m in result.methods
    }


def evaluate(folder: Path, overrides: list[str]) -> Row:
    """One trial: the drawn calibration error (px) and both runs' errors per method."""
    use_one_thread()
    true_cam = load_sim_config(folder / "simulation.toml").camera
    drawn = load_config(overrides=overrides, dataset_dir=folder)
    exact = load_config(
        overrides=[
            *overrides,
            f"camera.fx={true_cam.fx!r}",
            f"camera.fy={true_cam.fy!r}",
            f"camera.cx={true_cam.cx!r}",
            f"camera.cy={true_cam.cy!r}",
        ],
        dataset_dir=folder,
    )
    draw = {
        "fx": drawn.camera.fx - true_cam.fx,
        "fy": drawn.camera.fy - true_cam.fy,
        "cx": drawn.camera.cx - true_cam.cx,
        "cy": drawn.camera.cy - true_cam.cy,
    }
    return folder.name, draw, _errors(folder, drawn), _errors(folder, exact)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("folder", type=Path)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    trials = sorted(p for p in args.folder.iterdir() if (p / "simulation.toml").is_file())
    if not trials and (args.folder / "simulation.toml").is_file():
        trials = [args.folder]
    if not trials:
        parser.error(f"{args.folder}: no simulated trial (simulation.toml) found")
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(evaluate, trials, [args.overrides] * len(trials)))

    methods = list(rows[0][2])
    print("distance and heading errors (%): as run (drawn calibration) | exact intrinsics |")
    print("the draw's effect = as run − exact")
    for method in methods:
        print(f"\n{method}")
        print(
            f"{'trial':<10} {'dfx':>6} {'dfy':>6} {'dcx':>6} {'dcy':>6} | "
            f"{'dist':>6} {'exact':>6} {'calib':>6} | {'head':>6} {'exact':>6} {'calib':>6}"
        )
        effect_d, effect_h, left_d, left_h, run_d, run_h = [], [], [], [], [], []
        for name, draw, as_run, exact in rows:
            (d, h), (de, he) = as_run[method], exact[method]
            run_d.append(d)
            run_h.append(h)
            left_d.append(de)
            left_h.append(he)
            effect_d.append(d - de)
            effect_h.append(h - he)
            print(
                f"{name:<10} {draw['fx']:+6.2f} {draw['fy']:+6.2f} {draw['cx']:+6.2f} "
                f"{draw['cy']:+6.2f} | {d:+6.2f} {de:+6.2f} {d - de:+6.2f} | "
                f"{h:+6.2f} {he:+6.2f} {h - he:+6.2f}"
            )
        print(
            f"{'mean |.|':<10} {'':>27} | {np.nanmean(np.abs(run_d)):6.2f} "
            f"{np.nanmean(np.abs(left_d)):6.2f} {np.nanmean(np.abs(effect_d)):6.2f} | "
            f"{np.nanmean(np.abs(run_h)):6.2f} {np.nanmean(np.abs(left_h)):6.2f} "
            f"{np.nanmean(np.abs(effect_h)):6.2f}"
        )


if __name__ == "__main__":
    main()
