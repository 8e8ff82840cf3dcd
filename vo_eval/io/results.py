"""Per-trial result files: ``frames.csv``, ``series.csv`` and TUM trajectories.

Layout: docs/ARCHITECTURE.md, "Results layout". Cells use the same fixed format as
``summary.csv`` (:func:`vo_eval.report.tables.format_cell`), so reruns are byte-identical.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from vo_eval.io.tum import write_tum_trajectory
from vo_eval.report._files import atomic_write_text
from vo_eval.report.tables import format_cell
from vo_eval.runner import TrialResult, vo_pose_2d


def table_csv_text(columns: Mapping[str, Sequence[Any] | np.ndarray[Any, Any]]) -> str:
    """CSV text of equal-length columns, header first."""
    names = list(columns)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    n = len(next(iter(columns.values()))) if names else 0
    cols = [list(np.asarray(columns[c]).tolist()) for c in names]
    for i in range(n):
        writer.writerow([format_cell(col[i]) for col in cols])
    return buf.getvalue()


def frames_columns(result: TrialResult) -> dict[str, list[Any]]:
    """The ``frames.csv`` columns of a trial (docs/ARCHITECTURE.md)."""
    recs = result.odometry.records
    stamps = [r.stamp_ns for r in recs]
    t0 = stamps[0]
    cols: dict[str, list[Any]] = {
        "stamp_ns": stamps,
        "t_s": [(s - t0) * 1e-9 for s in stamps],
        "n_features": [r.n_features for r in recs],
        "n_matches": [r.n_matches for r in recs],
        "fallback": [r.fallback for r in recs],
        "evaluated": [bool(v) for v in result.valid],
        "prior_L_m": [r.prior_L_m for r in recs],
        "prior_theta_rad": [r.prior_theta_rad for r in recs],
        "eL_max_m": [r.eL_max_m for r in recs],
        "etheta_max_rad": [r.etheta_max_rad for r in recs],
    }
    nan = float("nan")
    for m in result.odometry.methods:
        v = m.value
        cols[f"L_m_{v}"] = [r.L_m.get(m, nan) for r in recs]
        cols[f"theta12_rad_{v}"] = [r.theta12_rad.get(m, nan) for r in recs]
        cols[f"dL_m_{v}"] = [r.dL_m.get(m, nan) for r in recs]
        cols[f"dtheta12_rad_{v}"] = [r.dtheta12_rad.get(m, nan) for r in recs]
        cols[f"weight_fallback_{v}"] = [r.weight_fallback.get(m, False) for r in recs]
    return cols


def series_columns(result: TrialResult) -> dict[str, Any]:
    """The ``series.csv`` columns: stamps as int ns, a relative time, then the series."""
    stamps = result.series["stamp_ns"].astype(np.int64)
    t0 = int(result.odometry.records[0].stamp_ns)
    cols: dict[str, Any] = {"stamp_ns": stamps, "t_s": (stamps - t0) * 1e-9}
    cols.update({k: v for k, v in result.series.items() if k != "stamp_ns"})
    return cols


def _yaw_quat(yaw: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    return np.asarray(
        Rotation.from_euler("z", np.asarray(yaw)[:, None]).as_quat(), dtype=np.float64
    )  # xyzw


def write_trial(result: TrialResult, trial_dir: Path) -> list[Path]:
    """Write one trial's files into ``trial_dir`` (created)."""
    trial_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, cols in (
        ("frames.csv", frames_columns(result)),
        ("series.csv", series_columns(result)),
    ):
        atomic_write_text(trial_dir / name, table_csv_text(cols))
        written.append(trial_dir / name)
    stamps = result.odometry.stamps_ns
    for m in result.methods:
        # Planar VO pose as a 3-D TUM pose: (X, Z) in the plane, z = 0, body x forward.
        xy, yaw = vo_pose_2d(m.poses)
        xyz = np.column_stack([xy, np.zeros(len(stamps))])
        path = trial_dir / f"traj_{m.method.value}.txt"
        write_tum_trajectory(
            path,
            stamps,
            xyz,
            _yaw_quat(yaw),
            header=f"vo-eval {m.method.value} trajectory of {result.name} (planar, start frame)",
        )
        written.append(path)
    gt = result.gt_at_frames
    ok = result.valid
    xyz = np.column_stack([gt.xy_m[ok], np.zeros(int(ok.sum()))])
    path = trial_dir / "groundtruth_planar.txt"
    write_tum_trajectory(
        path,
        gt.stamp_ns[ok],
        xyz,
        _yaw_quat(gt.yaw_rad[ok]),
        header=f"planar ground truth of {result.name} at the evaluated frame times",
    )
    written.append(path)
    return written
