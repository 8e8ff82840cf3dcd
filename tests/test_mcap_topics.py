"""vo_eval/io/topics.py: presets, detection by type, explicit choices and ambiguity."""

from __future__ import annotations

import pytest

from vo_eval.errors import InputError
from vo_eval.io.topics import TopicOptions, select_topics

IMG = "sensor_msgs/msg/Image"
CIMG = "sensor_msgs/msg/CompressedImage"
INFO = "sensor_msgs/msg/CameraInfo"
POSE = "geometry_msgs/msg/PoseStamped"
ODOM = "nav_msgs/msg/Odometry"
TF = "tf2_msgs/msg/TFMessage"

REALSENSE_4 = {
    "/camera/camera/color/image_raw": IMG,
    "/camera/camera/color/image_raw/compressed": CIMG,
    "/camera/camera/color/camera_info": INFO,
    "/camera/camera/depth/image_rect_raw": IMG,
    "/camera/camera/aligned_depth_to_color/image_raw": IMG,
    "/camera/camera/aligned_depth_to_color/image_raw/compressedDepth": CIMG,
    "/camera/camera/infra1/image_rect_raw": IMG,
}


def pick(types: dict[str, str], **options: object) -> dict[str, str | None]:
    return dict(select_topics(types, TopicOptions(**options), "log.mcap").topics)  # type: ignore[arg-type]


def test_realsense_presets() -> None:
    got = pick(REALSENSE_4)
    assert got["rgb"] == "/camera/camera/color/image_raw"
    assert got["depth"] == "/camera/camera/aligned_depth_to_color/image_raw"
    assert got["camera_info"] == "/camera/camera/color/camera_info"
    v3 = {k.replace("/camera/camera/", "/camera/"): v for k, v in REALSENSE_4.items()}
    sel = select_topics(v3, TopicOptions(), "log.mcap")
    assert sel.get("rgb") == "/camera/color/image_raw"
    assert sel.how["rgb"] == "preset RealSense ROS wrapper 3.x"
    compressed_only = {
        k: v for k, v in REALSENSE_4.items() if k.endswith(("compressed", "compressedDepth"))
    }
    got = pick(compressed_only)
    assert got["rgb"] == "/camera/camera/color/image_raw/compressed"
    assert got["depth"] == "/camera/camera/aligned_depth_to_color/image_raw/compressedDepth"


def test_openni_preset_and_two_presets_are_ambiguous() -> None:
    kinect = {
        "/camera/rgb/image_color": IMG,
        "/camera/depth/image": IMG,
        "/camera/rgb/camera_info": INFO,
    }
    sel = select_topics(kinect, TopicOptions(), "log.mcap")
    assert (sel.get("rgb"), sel.get("depth"), sel.get("camera_info")) == (
        "/camera/rgb/image_color",
        "/camera/depth/image",
        "/camera/rgb/camera_info",
    )
    both = select_topics({**kinect, **REALSENSE_4}, TopicOptions(), "log.mcap")
    assert both.get("rgb") is None
    with pytest.raises(InputError, match=r"several candidate rgb topics .*--rgb-topic"):
        both.require("rgb", "log.mcap")
    explicit = pick(
        {**kinect, **REALSENSE_4},
        rgb_topic="/camera/rgb/image_color",
        depth_topic="/camera/depth/image",
    )
    assert explicit["rgb"] == "/camera/rgb/image_color"


def test_detection_by_type_and_its_ambiguity() -> None:
    types = {"/front/image": IMG, "/front/image/compressed": CIMG, "/front/depth": IMG}
    got = pick(types)
    assert (got["rgb"], got["depth"], got["camera_info"]) == ("/front/image", "/front/depth", None)
    two = select_topics({**types, "/rear/image": IMG}, TopicOptions(), "log.mcap")
    assert two.candidates["rgb"] == ("/front/image", "/rear/image")
    with pytest.raises(InputError, match=r"\['/front/image', '/rear/image'\]"):
        two.require("rgb", "log.mcap")
    with pytest.raises(InputError, match="no depth topic found"):
        select_topics({"/front/image": IMG}, TopicOptions(), "log.mcap").require(
            "depth", "log.mcap"
        )


def test_mocap_presets() -> None:
    base = {"/camera/rgb/image_color": IMG, "/camera/depth/image": IMG, "/goal_pose": POSE}
    assert pick({**base, "/vrpn_mocap/robot/pose": POSE, "/robot/pose": POSE})["gt"] == (
        "/vrpn_mocap/robot/pose"
    )
    sel = select_topics({**base, "/robot/pose": POSE}, TopicOptions(), "x")
    assert (sel.get("gt"), sel.how["gt"]) == ("/robot/pose", "preset mocap_optitrack")
    two = select_topics(
        {**base, "/vrpn_mocap/a/pose": POSE, "/vrpn_mocap/b/pose": POSE}, TopicOptions(), "x"
    )
    assert two.candidates["gt"] == ("/vrpn_mocap/a/pose", "/vrpn_mocap/b/pose")
    assert pick({**base, "/tf": TF, "/odom": ODOM}, gt_child_frame="robot")["gt"] == "/tf"
    assert pick({**base, "/odom": ODOM}, gt_is_odometry=True)["gt"] == "/odom"
    assert pick({**base, "/odom": ODOM, "/odometry/filtered": ODOM})["odom"] == "/odom"


def test_explicit_topic_checks() -> None:
    with pytest.raises(InputError, match=r"gt topic '/mocap' is not in the log"):
        pick(REALSENSE_4, gt_topic="/mocap")
    with pytest.raises(InputError, match=r"has type 'sensor_msgs/msg/CameraInfo'"):
        pick(REALSENSE_4, rgb_topic="/camera/camera/color/camera_info")
    # ROS 1 style type names are accepted
    assert (
        pick({"/c/image": "sensor_msgs/Image", "/c/depth": "sensor_msgs/Image"})["rgb"]
        == "/c/image"
    )


def test_imu_presets_and_detection() -> None:
    imu = "sensor_msgs/msg/Imu"
    rs4 = {
        **REALSENSE_4,
        "/camera/camera/imu": imu,
        "/camera/camera/accel/sample": imu,
        "/camera/camera/gyro/sample": imu,
    }
    sel = select_topics(rs4, TopicOptions(), "log.mcap")
    assert (sel.get("imu"), sel.how["imu"]) == (
        "/camera/camera/accel/sample",  # raw samples before the united topic
        "preset RealSense ROS wrapper 4.x",
    )
    assert pick({**REALSENSE_4, "/camera/imu": imu})["imu"] == "/camera/imu"
    assert pick({**REALSENSE_4, "/imu": imu})["imu"] == "/imu"  # TUM's bags
    both = select_topics({**rs4, "/imu": imu}, TopicOptions(), "log.mcap")
    assert both.get("imu") is None
    assert both.candidates["imu"] == ("/camera/camera/accel/sample", "/imu")
    by_type = select_topics(
        {**REALSENSE_4, "/robot/imu_gyro": imu, "/robot/accel": imu}, TopicOptions(), "x"
    )
    assert (by_type.get("imu"), by_type.how["imu"]) == ("/robot/accel", "by type")
    assert pick(rs4, imu_topic="/camera/camera/imu")["imu"] == "/camera/camera/imu"
    with pytest.raises(InputError, match=r"imu topic '/camera/camera/color/camera_info' has type"):
        pick(rs4, imu_topic="/camera/camera/color/camera_info")
    assert pick(REALSENSE_4)["imu"] is None


def test_tums_tf_layout_and_a_generic_pose_are_not_guessed_between() -> None:
    """TUM's camera topics with /tf (the Kinect's mocap pose, world -> kinect) and a
    SLAM's /orb_slam/pose: the generic /<body>/pose pattern used to win silently and the
    VO was scored against the SLAM. Now neither is guessed; --gt-topic picks, and
    --gt-topic /tf takes the layout's frames."""
    tum = {"/camera/rgb/image_color": IMG, "/camera/depth/image": IMG, "/tf": TF}
    sel = select_topics({**tum, "/orb_slam/pose": POSE}, TopicOptions(), "orb.bag")
    assert sel.get("gt") is None and sel.candidates["gt"] == ("/tf", "/orb_slam/pose")
    with pytest.raises(InputError, match=r"orb.bag: several candidate gt topics "
                       r"\['/tf', '/orb_slam/pose'\] \(the TUM RGB-D layout \(/tf world -> "
                       r"kinect\) and mocap_optitrack poses both match\); choose one with "
                       r"--gt-topic"):  # fmt: skip
        sel.require("gt", "orb.bag")
    chosen = select_topics({**tum, "/orb_slam/pose": POSE}, TopicOptions(gt_topic="/tf"), "x")
    assert (chosen.get("gt"), chosen.gt_frames) == ("/tf", ("world", "kinect"))
    assert chosen.how["gt"] == "explicit, TUM RGB-D layout (world -> kinect)"
    other = select_topics({**tum, "/orb_slam/pose": POSE},
                          TopicOptions(gt_topic="/orb_slam/pose"), "x")  # fmt: skip
    assert (other.get("gt"), other.gt_frames) == ("/orb_slam/pose", (None, None))
    # Named as an --estimate, the SLAM's topic is out of the detection: TUM's layout wins.
    est = TopicOptions(estimate_topics=(("/orb_slam/pose", None, None),))
    assert select_topics({**tum, "/orb_slam/pose": POSE}, est, "x").get("gt") == "/tf"
    # A driver's own layout is specific enough to win over TUM's.
    vrpn = select_topics({**tum, "/vrpn_mocap/robot/pose": POSE}, TopicOptions(), "x")
    assert vrpn.get("gt") == "/vrpn_mocap/robot/pose"
