"""Per-trial result files: ``frames.csv``, ``series.csv`` and TUM trajectories.

Layout: docs/ARCHITECTURE.md, "Results layout"; the columns: :mod:`vo_eval.schema`. Cells
use the same fixed format as ``summary.csv`` (:func:`vo_eval.io.files.format_cell`), so
reruns are byte-identical.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from vo_eval.eval.evaluation import vo_pose_2d
from vo_eval.io.files import atomic_write, format_cell
from vo_eval.io.tum import write_tum_trajectory
from vo_eval.runner import TrialResult
from vo_eval.schema import FRAMES_COLUMNS, FRAMES_METHOD_COLUMNS, method_column, methods_with

_ROWS = 512  # rows converted to text at a time


def write_table_csv(path: Path, columns: Mapping[str, Any]) -> None:
    """Write equal-length columns as CSV, header first, row by row into a temp file that
    replaces ``path`` when complete (no whole-table string in memory)."""
    names = list(columns)
    cols = [np.asarray(columns[c]) for c in names]
    n = len(cols[0]) if cols else 0

    def write(fh: BinaryIO) -> None:
        text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
        writer = csv.writer(text, lineterminator="\n")
        writer.writerow(names)
        for start in range(0, n, _ROWS):  # convert in blocks: bounded extra memory
            block = [col[start : start + _ROWS].tolist() for col in cols]
            for row in zip(*block, strict=True):
                writer.writerow([format_cell(v) for v in row])
        text.flush()
        text.detach()

    atomic_write(path, write)


def frames_columns(result: TrialResult) -> dict[str, Any]:
    """The ``frames.csv`` columns of a trial: the odometry's record, the relative time and
    whether the frame was evaluated (:data:`vo_eval.schema.FRAMES_COLUMNS`)."""
    odo = result.odometry
    stamps = odo.stamps_ns
    derived = {"t_s": (stamps - stamps[0]) * 1e-9, "evaluated": result.valid}
    cols: dict[str, Any] = {
        name: derived[name] if name in derived else odo.column(name) for name in FRAMES_COLUMNS
    }
    for m in odo.methods:
        for field in FRAMES_METHOD_COLUMNS:
            cols[method_column(field, m.value)] = odo.of_method(field, m)
    return cols


def series_columns(result: TrialResult) -> dict[str, Any]:
    """The ``series.csv`` columns: stamps as int ns, a relative time, then the series."""
    stamps = result.series["stamp_ns"]
    if stamps.dtype != np.int64:  # float64 would round epoch ns (1.3e18) by up to 128 ns
        raise TypeError(f"series stamp_ns must be int64, got {stamps.dtype}")
    t0 = int(result.odometry.stamps_ns[0])
    cols: dict[str, Any] = {"stamp_ns": stamps, "t_s": (stamps - t0) * 1e-9}
    cols.update({k: v for k, v in result.series.items() if k != "stamp_ns"})
    return cols


def yaw_quat(yaw: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """(n,) yaw about +z → (n, 4) quaternions xyzw."""
    from scipy.spatial.transform import Rotation  # here: app.executors.HEAVY_MODULES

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
        write_table_csv(trial_dir / name, cols)
        written.append(trial_dir / name)
    stamps = result.odometry.stamps_ns
    for m in result.every_method:
        # Planar pose as a 3-D TUM pose: (X, Z) in the plane, z = 0, body x forward.
        xy, yaw = vo_pose_2d(m.poses)
        xyz = np.column_stack([xy, np.zeros(len(stamps))])
        path = trial_dir / f"traj_{m.name}.txt"
        frame = "start frame" if m.method is not None else "its own frame"
        write_tum_trajectory(
            path,
            stamps,
            xyz,
            yaw_quat(yaw),
            header=f"vo-eval {m.name} trajectory of {result.name} (planar, {frame})",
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
        yaw_quat(gt.yaw_rad[ok]),
        header=f"planar ground truth of {result.name} at the evaluated frame times",
    )
    written.append(path)
    return written


def write_results_mcap(results_dir: Path, path: Path, overwrite: bool) -> Path:
    """Every trial's ground truth and VO trajectories (aligned to it by SE(2), as in the
    figures) from ``results_dir/trials/*/series.csv`` as an MCAP for Foxglove: topics
    ``/vo_eval/<trial>_groundtruth/pose`` and ``/vo_eval/<trial>_<method>/pose``."""
    from vo_eval.io.mcap_writer import write_trajectories_mcap  # here: only --mcap-out needs mcap

    tracks: dict[str, tuple[Any, Any, Any]] = {}
    used: set[str] = set()  # the trials' cleaned names, each once
    for series_path in sorted(Path(results_dir).glob("trials/*/series.csv")):
        key = base = re.sub(r"[^A-Za-z0-9_]", "_", series_path.parent.name)
        k = 1
        while key in used:  # "fr1-xyz" and "fr1_xyz" clean to one name: keep both
            k += 1
            key = f"{base}_{k}"
        used.add(key)
        with open(series_path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        if not rows:
            continue

        def col(name: str, rows: list[dict[str, str]] = rows) -> np.ndarray[Any, Any]:
            return np.array([float(r[name]) if r[name] else np.nan for r in rows])

        stamps = np.array([int(r["stamp_ns"]) for r in rows], dtype=np.int64)
        zeros = np.zeros(len(rows))
        tracks[f"{key}_groundtruth"] = (
            stamps, np.column_stack([col("gt_x_m"), col("gt_y_m"), zeros]),
            yaw_quat(col("gt_yaw_rad")),
        )
        for m in methods_with(rows[0], "vo_x_m"):
            x, y = col(method_column("vo_x_m", m)), col(method_column("vo_y_m", m))
            yaw = col(method_column("vo_yaw_rad", m))
            tracks[f"{key}_{m}"] = (stamps, np.column_stack([x, y, zeros]), yaw_quat(yaw))
    return write_trajectories_mcap(path, tracks, overwrite=overwrite)
