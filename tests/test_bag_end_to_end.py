"""The same 12 frames as a TUM folder, as its MCAP conversion, as a ROS 1 bag and as a ROS 2
sqlite3 bag in TUM's own layout (written with rosbags' writers) give the same summary rows,
cell by cell (the trial's name aside); `inspect` lists the bags' topics and what `run`
uses; `convert bag` round-trips."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from test_rosbags_log import ODOM, RGB, TF, tum_folder_bag
from vo_eval.cli import main

from vo_eval.io.tum import read_tum_trajectory, write_tum_trajectory

OPTIONS = ["--no-figures"]


def _run(src: Path, out: Path, config: Path | None, *extra: str) -> list[dict[str, str]]:
    configs = ["--config", str(config)] if config is not None else []
    res = CliRunner().invoke(main, ["run", str(src), "--out", str(out), *configs, *OPTIONS, *extra])
    assert res.exit_code == 0, res.output
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and all(r["method"] != "failed" for r in rows)
    return rows


def _same_rows(a: list[dict[str, str]], b: list[dict[str, str]], what: str) -> None:
    assert len(a) == len(b), what
    for ra, rb in zip(a, b, strict=True):
        assert ra.keys() == rb.keys(), what
        for column in ra:
            if column != "trial":
                assert ra[column] == rb[column], f"{what}: {ra['method']} {column}"


def test_folder_mcap_ros1_and_ros2_bags_give_identical_summary_rows(
    sample_copy: Path, tmp_path: Path
) -> None:
    config = sample_copy / "vo-eval.toml"  # the bags carry the camera; the rest is config
    runner = CliRunner()
    mcap = tmp_path / "sample.mcap"
    conv = runner.invoke(main, ["convert", "tum", str(sample_copy), str(mcap),
                                "--depth-format", "32FC1"])  # fmt: skip
    assert conv.exit_code == 0, conv.output
    inputs = {
        "MCAP": mcap,
        "ROS 1 bag": tum_folder_bag(sample_copy, tmp_path / "sample.bag", "ros1"),
        "ROS 2 sqlite3 bag": tum_folder_bag(sample_copy, tmp_path / "sample_db3", "ros2"),
        "rosbag2 with MCAP storage": tum_folder_bag(
            sample_copy, tmp_path / "sample_mcap", "ros2", storage="mcap"
        ),
    }
    folder = _run(sample_copy, tmp_path / "folder", config)
    assert {r["method"] for r in folder} == {"unweighted", "error_weighted", "inverse_variance"}
    assert float(folder[0]["frames_evaluated"]) > 5
    _same_rows(folder, _run(mcap, tmp_path / "mcap", config), "MCAP")
    # the three bags through one manifest: a trial each, rows in manifest order
    manifest = tmp_path / "bags.toml"
    bags = [k for k in inputs if k != "MCAP"]
    manifest.write_text(f"config = [{str(config)!r}]\n" + "".join(
        f"[[trial]]\npath = {inputs[k].name!r}\nname = 't{i}'\n" for i, k in enumerate(bags)
    ))  # fmt: skip
    rows = _run(manifest, tmp_path / "bags", None)
    for i, what in enumerate(bags):
        _same_rows(folder, [r for r in rows if r["trial"] == f"t{i}"], what)
    # TUM's layout runs with no topic options: inspect says what it would use, and why
    info = runner.invoke(main, ["inspect", str(inputs["ROS 1 bag"])])
    assert info.exit_code == 0, info.output
    assert f"{RGB}  sensor_msgs/msg/Image" in info.output and "tf/msg/tfMessage" in info.output
    assert f"gt           {TF}  (preset TUM RGB-D (world -> kinect))" in info.output
    assert f"rgb          {RGB}  (preset OpenNI/Kinect)" in info.output
    # convert bag → MCAP keeps every frame, the ground truth and the accelerometer
    back = tmp_path / "back.mcap"
    conv = runner.invoke(main, ["convert", "bag", str(inputs["ROS 1 bag"]), str(back),
                                "--depth-format", "32FC1"])  # fmt: skip
    assert conv.exit_code == 0, conv.output
    assert "/imu" in conv.output and "/groundtruth" in conv.output
    _same_rows(folder, _run(back, tmp_path / "back", config), "ROS 1 bag → MCAP")


@pytest.mark.parametrize("kind", ["ros1", "ros2"])
def test_wheel_odometry_on_pose_gives_the_folders_rows(
    sample_copy: Path, tmp_path: Path, kind: str
) -> None:
    """The folder's odometry.txt as nav_msgs/Odometry on /pose (TUM's pioneer bags), used as
    the prior."""
    gt = read_tum_trajectory(sample_copy / "groundtruth.txt")
    rng = np.random.default_rng(7)  # wheel odometry: the track, scaled and a little noisy
    position = gt.position_m * 1.03 + rng.normal(0.0, 0.002, gt.position_m.shape)
    write_tum_trajectory(sample_copy / "odometry.txt", gt.stamp_ns, position, gt.quat_xyzw)
    config = sample_copy / "vo-eval.toml"
    prior = ("--prior", "wheel_odometry")
    folder = _run(sample_copy, tmp_path / "folder", config, *prior)
    # the paper's methods took the wheel prior; the wheel_odometry row is no VO: no prior
    assert {r["prior"] for r in folder if r["method"] != "wheel_odometry"} == {"wheel_odometry"}
    assert [r["prior"] for r in folder if r["method"] == "wheel_odometry"] == [""]
    bag = tum_folder_bag(sample_copy, tmp_path / ("s.bag" if kind == "ros1" else "s_ros2"), kind)
    info = CliRunner().invoke(main, ["inspect", str(bag)])
    assert f"odom         {ODOM}  (by type)" in info.output, info.output
    _same_rows(folder, _run(bag, tmp_path / "bag", config, *prior), kind)


@pytest.mark.parametrize("kind", ["ros1", "ros2"])
def test_estimate_topics_read_like_the_same_files(
    sample_copy: Path, tmp_path: Path, kind: str
) -> None:
    """``--estimate NAME=/topic`` (Odometry on /pose; the TF transform /world -> /kinect)
    gives the rows that the same poses as TUM files give in the folder."""
    gt = read_tum_trajectory(sample_copy / "groundtruth.txt")
    rng = np.random.default_rng(3)
    position = gt.position_m * 1.02 + rng.normal(0.0, 0.001, gt.position_m.shape)
    write_tum_trajectory(sample_copy / "odometry.txt", gt.stamp_ns, position, gt.quat_xyzw)
    config = sample_copy / "vo-eval.toml"
    files = ("--estimate", f"odo={sample_copy / 'odometry.txt'}",
             "--estimate", f"mocap={sample_copy / 'groundtruth.txt'}")
    folder = _run(sample_copy, tmp_path / "folder", config, *files)
    bag = tum_folder_bag(sample_copy, tmp_path / ("s.bag" if kind == "ros1" else "s_ros2"), kind)
    topics = ("--estimate", f"odo={ODOM}", "--estimate", f"mocap={TF}:/world->/kinect")
    rows = _run(bag, tmp_path / "bag", config, *topics)
    # /pose is the estimate's, so it is no wheel odometry here: no wheel_odometry row
    assert [r["method"] for r in rows][-2:] == ["odo", "mocap"]
    assert "wheel_odometry" in [r["method"] for r in folder]
    pick = [r for r in folder if r["method"] in ("odo", "mocap")]
    _same_rows(pick, [r for r in rows if r["method"] in ("odo", "mocap")], kind)
    # 12 frames travel too little for a percentage; the mocap itself lies on the smoothed
    # mocap within a millimetre, the noisy 1.02 × copy farther
    ate = {r["method"]: float(r["ate_rmse_m"]) for r in pick}
    assert ate["mocap"] < 1e-3 < ate["odo"]
