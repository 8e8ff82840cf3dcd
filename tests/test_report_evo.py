"""Interoperability: the per-trial TUM files of a results folder open in evo."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_report_synthetic import METHODS, TRIALS, make_results

file_interface = pytest.importorskip("evo.tools.file_interface")


def test_evo_reads_trajectories_and_ground_truth(tmp_path: Path) -> None:
    root = make_results(tmp_path / "res")
    for trial in TRIALS:
        d = root / "trials" / trial
        series = pd.read_csv(d / "series.csv")
        gt = file_interface.read_tum_trajectory_file(str(d / "groundtruth_planar.txt"))
        assert gt.num_poses == len(series)
        np.testing.assert_allclose(gt.positions_xyz[:, 0], series["gt_x_m"], atol=1e-8)
        np.testing.assert_allclose(gt.positions_xyz[:, 2], 0.0)
        for m in METHODS:
            traj = file_interface.read_tum_trajectory_file(str(d / f"traj_{m}.txt"))
            assert traj.num_poses == gt.num_poses
            np.testing.assert_allclose(traj.timestamps, gt.timestamps)
            # Planar: every orientation is a yaw about +z.
            q_wxyz = traj.orientations_quat_wxyz
            np.testing.assert_allclose(q_wxyz[:, 1:3], 0.0, atol=1e-12)
            assert traj.path_length > 0.5
