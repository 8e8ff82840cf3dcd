"""Ground truth from TF composed along the tree (vo_eval/io/ros/poses.py): a frame below
the mocap body through static transforms, in bags written with rosbags' writers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation
from test_rosbags_log import DEPTH, INFO, RGB, TF, Builder, Msg, _scene, write_bag
from vo_eval.cli import main

from vo_eval.config import Config
from vo_eval.errors import InputError
from vo_eval.io.ros.poses import TfTree, _trajectory, compose_chain
from vo_eval.io.ros.rosbags_log import BagSource, inspect_bag
from vo_eval.io.topics import TopicOptions

S = math.sqrt(0.5)
# The mocap body /kinect in /world at the three frames: at (1, 0, 0) facing +x, then at
# (1, 1, 0) turned 90° left (about +z), then at (0, 1, 0) turned 180°.
MOCAP = [(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0), (1.0, 1.0, 0.0, 0.0, 0.0, S, S),
         (0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0)]  # fmt: skip
# Static: the camera 0.1 m ahead of the body (+x), its optical frame 0.2 m above (+z) with
# the ROS optical rotation (z forward = body x, x right = body −y, y down = body −z).
CAMERA = ("/kinect", "/openni_camera", (0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
OPTICAL = ("/openni_camera", "/openni_rgb_optical_frame", (0.0, 0.0, 0.2, -0.5, 0.5, -0.5, 0.5))
# By hand: p = p_k + R_k (0.1, 0, 0) + R_k (0, 0, 0.2); the optical axes in the world are
# R_k applied to body (x, −y, −z) for optical (z, x, y).
WANT_POSITION = [(1.1, 0.0, 0.2), (1.0, 1.1, 0.2), (-0.1, 1.0, 0.2)]
WANT_FORWARD = [(1, 0, 0), (0, 1, 0), (-1, 0, 0)]  # optical z
WANT_RIGHT = [(0, -1, 0), (1, 0, 0), (0, 1, 0)]  # optical x


def _bag(tmp_path: Path, kind: str, moving_camera: bool = False) -> Path:
    """Three frames in TUM's layout with the mocap on /tf; the static frames on /tf with
    every message (ROS 1: no /tf_static) or once on /tf_static (ROS 2)."""
    b = Builder(kind)
    frames = _scene()
    msgs: list[Msg] = []
    for f in frames:
        t = f.stamp_ns
        msgs.append((RGB, "sensor_msgs/msg/Image", t, b.image(t, f.bgr[:, :, ::-1], "rgb8")))
        msgs.append((DEPTH, "sensor_msgs/msg/Image", t, b.image(t, f.depth_m, "32FC1")))
        msgs.append((INFO, "sensor_msgs/msg/CameraInfo", t, b.camera_info(t, Config().camera,
                                                                          16, 12)))  # fmt: skip
    statics = [CAMERA, OPTICAL]
    for k, f in enumerate(frames):
        t = f.stamp_ns
        transforms = [b.transform(t, "/world", "/kinect", MOCAP[k])]
        if kind == "ros1" or moving_camera:
            for parent, child, pose in statics:
                pose = (pose[0] + 0.01 * k, *pose[1:]) if moving_camera else pose
                transforms.append(b.transform(t, parent, child, pose))
        msgs.append((TF, b.tf_type, t, b.tf(transforms)))
    if kind == "ros2" and not moving_camera:
        t0 = frames[0].stamp_ns - 10**9
        static = [b.transform(t0, p, c, pose) for p, c, pose in statics]
        msgs.append(("/tf_static", b.tf_type, t0, b.tf(static)))
    return write_bag(tmp_path / ("tf.bag" if kind == "ros1" else "tf_ros2"), kind, msgs)


@pytest.mark.parametrize("kind", ["ros1", "ros2"])
def test_the_optical_frame_is_composed_below_the_mocap_body(tmp_path: Path, kind: str) -> None:
    bag = _bag(tmp_path, kind)
    with BagSource(bag, Config(), TopicOptions(gt_child_frame="openni_rgb_optical_frame")) as src:
        gt = src.ground_truth()
        notes = src.notes
    assert gt is not None and len(gt) == 3
    np.testing.assert_array_equal(gt.stamp_ns, [f.stamp_ns for f in _scene()])
    np.testing.assert_allclose(gt.position_m, WANT_POSITION, atol=1e-12)
    rot = Rotation.from_quat(gt.quat_xyzw).as_matrix()
    np.testing.assert_allclose(rot[:, :, 2], WANT_FORWARD, atol=1e-12)
    np.testing.assert_allclose(rot[:, :, 0], WANT_RIGHT, atol=1e-12)
    kinds = "moving, constant, constant" if kind == "ros1" else "moving, static, static"
    assert any(
        "ground truth world -> openni_rgb_optical_frame composed along the TF chain world -> "
        f"kinect -> openni_camera -> openni_rgb_optical_frame ({kinds})" in n
        for n in notes
    ), notes


@pytest.mark.parametrize("kind", ["ros1", "ros2"])
def test_default_is_the_mocap_body_and_a_parent_below_the_root(tmp_path: Path, kind: str) -> None:
    bag = _bag(tmp_path, kind)
    with BagSource(bag, Config()) as src:  # the TUM preset: /world -> /kinect, unchanged
        gt = src.ground_truth()
    assert gt is not None
    np.testing.assert_array_equal(gt.position_m, np.array(MOCAP)[:, :3])
    np.testing.assert_array_equal(gt.quat_xyzw, np.array(MOCAP)[:, 3:])
    # From the body down only: the two static transforms, at the body's stamps.
    opts = TopicOptions(gt_child_frame="openni_rgb_optical_frame", gt_parent_frame="kinect")
    with BagSource(bag, Config(), opts) as src:
        gt = src.ground_truth()
    assert gt is not None
    np.testing.assert_allclose(gt.position_m, np.tile([0.1, 0.0, 0.2], (3 if kind == "ros1"
                                                                        else 1, 1)))  # fmt: skip


def test_two_moving_transforms_on_the_chain_are_refused(tmp_path: Path) -> None:
    bag = _bag(tmp_path, "ros1", moving_camera=True)
    opts = TopicOptions(gt_child_frame="openni_rgb_optical_frame")
    with pytest.raises(InputError, match=r"has 3 moving transforms .*only one \(the mocap\)"):
        BagSource(bag, Config(), opts).open()
    with pytest.raises(InputError, match=r"frame 'openni_camera' is not above 'kinect'"):
        BagSource(bag, Config(), TopicOptions(gt_child_frame="kinect",
                                              gt_parent_frame="openni_camera")).open()  # fmt: skip


@pytest.mark.parametrize("kind", ["ros1", "ros2"])
def test_inspect_shows_the_tf_tree(tmp_path: Path, kind: str) -> None:
    bag = _bag(tmp_path, kind)
    result = inspect_bag(bag)
    static, n = ("constant", 3) if kind == "ros1" else ("static", 1)
    assert result.tf == (
        (0, "world", "kinect", "moving", 3),
        (1, "kinect", "openni_camera", static, n),
        (2, "openni_camera", "openni_rgb_optical_frame", static, n),
    )
    out = CliRunner().invoke(main, ["inspect", str(bag)])
    assert out.exit_code == 0, out.output
    assert f"    openni_camera -> openni_rgb_optical_frame  {static}  {n}" in out.output
    assert "ground truth frame: world -> kinect (moving)" in out.output  # the TUM preset
    opts = ["--gt-child-frame", "openni_rgb_optical_frame"]
    out = CliRunner().invoke(main, ["inspect", str(bag), *opts])
    assert (
        "ground truth frame: world -> kinect -> openni_camera -> openni_rgb_optical_frame "
        f"(moving, {static}, {static})"
    ) in out.output


def test_inspect_lists_the_moving_transforms_an_estimate_could_name(tmp_path: Path) -> None:
    bag = _bag(tmp_path, "ros1", moving_camera=True)
    out = CliRunner().invoke(main, ["inspect", str(bag)])
    assert out.exit_code == 0, out.output
    listed = out.output.split("--estimate NAME=TOPIC could name:\n", 1)[1].splitlines()
    # not world -> kinect: the ground truth's chain (the TUM preset)
    assert [line.split()[0] for line in listed] == ["/tf:kinect->openni_camera",
                           "/tf:openni_camera->openni_rgb_optical_frame"]  # fmt: skip
    key = ("/tf", "kinect", "openni_camera")  # as listed, it reads
    with BagSource(bag, Config(), TopicOptions(estimate_topics=(key,))) as src:
        est = src.estimate(*key)
    np.testing.assert_allclose(est.position_m, [[0.1 + 0.01 * k, 0.0, 0.0] for k in range(3)])


def test_tree_errors_name_the_frames() -> None:
    tree = TfTree()
    ident = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    for parent, child in (("a", "b"), ("b", "a"), ("w", "c"), ("odom", "c")):
        tree.add(parent, child, 1, ident, False)
    with pytest.raises(InputError, match=r"log: the TF frames above 'a' form a cycle"):
        tree.chain("a", None, "log")
    with pytest.raises(InputError, match=r"\['odom->c', 'w->c'\] all qualify; choose with"):
        tree.chain("c", None, "log")
    assert [(e.parent, e.child) for e in tree.chain("c", "w", "log")] == [("w", "c")]
    with pytest.raises(InputError, match=r"parent and child frame are both 'c'"):
        tree.chain("c", "c", "log")
    tree.add("c", "d", 1, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), False)  # no rotation
    tree.add("w", "c", 2, (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0), False)  # w -> c moves
    with pytest.raises(InputError, match=r"static transform c->d has no valid rotation"):
        compose_chain(tree.chain("d", "w", "log"), "log", [])


def test_repeated_stamps_are_noted_and_say_when_their_poses_disagree() -> None:
    """A driver that sends one stamp twice: the first sample is kept. Repeats of the same
    pose are only counted; repeats with another pose say so, and how far apart."""
    stamps = np.array([1, 2, 2, 3, 3, 3], np.int64)
    pose = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], (6, 1))
    pose[:, 0] = [0.0, 1.0, 1.0, 2.0, 2.0, 2.0]
    notes: list[str] = []
    traj = _trajectory(stamps, pose.copy(), "/gt", notes)
    assert traj.stamp_ns.tolist() == [1, 2, 3]
    assert notes == ["/gt: dropped 3 samples repeating a timestamp"]
    pose[2, 0] = 1.5  # half a metre from the first sample of its stamp
    pose[5, 3:] = [0.0, 0.0, math.sin(0.05), math.cos(0.05)]  # turned by 0.1 rad
    pose[4, 3:] = [0.0, 0.0, 0.0, -1.0]  # -q: the same rotation, not a disagreement
    notes = []
    traj = _trajectory(stamps, pose.copy(), "/gt", notes)
    assert traj.position_m[:, 0].tolist() == [0.0, 1.0, 2.0]  # the first of each stamp
    assert notes == [
        "/gt: dropped 3 samples repeating a timestamp (2 with another pose than the first "
        "sample of their stamp, which is kept: up to 0.5 m and 5.73° apart)"
    ]
