"""vo_eval/io/ros/rosbags_log.py: ROS 1 bags and rosbag2 folders written with rosbags'
writers in tmp_path, in TUM RGB-D's own layout, read as frame sources; damaged ones are
one-line errors naming the file."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from test_mcap_reader_damage import assert_one_line

from vo_eval.config import CameraConfig, Config, load_config
from vo_eval.errors import InputError
from vo_eval.frames import RGBDFrame
from vo_eval.io.convert import ns_from_seconds
from vo_eval.io.ros.mcap_log import McapSource
from vo_eval.io.ros.rosbags_log import BagSource, inspect_bag
from vo_eval.io.source import discover_trials, reader_for
from vo_eval.io.topics import TopicOptions
from vo_eval.io.tum import TumSource
from vo_eval.trajectory import Trajectory3D

RGB, DEPTH, INFO, TF, IMU, ODOM = (
    "/camera/rgb/image_color", "/camera/depth/image", "/camera/rgb/camera_info", "/tf", "/imu",
    "/pose",
)  # fmt: skip
OPTICAL = "/openni_rgb_optical_frame"
# The Kinect driver's own frames below the mocap body /kinect, as TUM's bags carry them.
STATIC = (("/kinect", "/openni_camera"), ("/openni_camera", "/openni_rgb_frame"),
          ("/openni_rgb_frame", OPTICAL))  # fmt: skip
SEP = "=" * 80
# ROS 1's tf/tfMessage, as a ROS 1 bag embeds it (ROS 2 renamed it tf2_msgs/TFMessage).
TF_MESSAGE_ROS1 = f"""geometry_msgs/TransformStamped[] transforms
{SEP}
MSG: geometry_msgs/TransformStamped
Header header
string child_frame_id
Transform transform
{SEP}
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
{SEP}
MSG: geometry_msgs/Transform
Vector3 translation
Quaternion rotation
{SEP}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
{SEP}
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
"""

Msg = tuple[str, str, int, Any]  # topic, type, log time, message object


def typestore(kind: str) -> Typestore:
    """ROS 1 Noetic (+ tf/tfMessage) or ROS 2 Humble."""
    if kind == "ros1":
        store = get_typestore(Stores.ROS1_NOETIC)
        store.register(get_types_from_msg(TF_MESSAGE_ROS1, "tf/msg/tfMessage"))
        return store
    return get_typestore(Stores.ROS2_HUMBLE)


class Builder:
    """Messages of the standard types, for a ROS 1 or a ROS 2 bag."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.store = typestore(kind)
        self.t = self.store.types
        self.tf_type = "tf/msg/tfMessage" if kind == "ros1" else "tf2_msgs/msg/TFMessage"

    def header(self, stamp_ns: int, frame: str) -> Any:
        stamp = self.t["builtin_interfaces/msg/Time"](
            sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9
        )
        if self.kind == "ros1":
            return self.t["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return self.t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def image(self, stamp_ns: int, arr: np.ndarray, encoding: str, frame: str = OPTICAL) -> Any:
        h, w = arr.shape[:2]
        data = np.ascontiguousarray(arr).view(np.uint8).reshape(-1)
        return self.t["sensor_msgs/msg/Image"](
            header=self.header(stamp_ns, frame), height=h, width=w, encoding=encoding,
            is_bigendian=0, step=data.size // h, data=data,
        )  # fmt: skip

    def compressed(self, stamp_ns: int, fmt: str, data: bytes) -> Any:
        return self.t["sensor_msgs/msg/CompressedImage"](
            header=self.header(stamp_ns, OPTICAL), format=fmt,
            data=np.frombuffer(data, np.uint8),
        )  # fmt: skip

    def camera_info(self, stamp_ns: int, cam: CameraConfig, w: int, h: int) -> Any:
        k = np.array([cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1], np.float64)
        p = np.array([cam.fx, 0, cam.cx, 0, 0, cam.fy, cam.cy, 0, 0, 0, 1, 0], np.float64)
        mats = {"d": np.array(cam.distortion, np.float64), "k": k, "r": np.eye(3).ravel(), "p": p}
        if self.kind == "ros1":  # ROS 1 spells them in capitals
            mats = {name.upper(): value for name, value in mats.items()}
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=self.header(stamp_ns, OPTICAL), height=h, width=w,
            distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi, **mats,
        )  # fmt: skip

    def transform(self, stamp_ns: int, parent: str, child: str, pose: Sequence[float]) -> Any:
        t = self.t
        return t["geometry_msgs/msg/TransformStamped"](
            header=self.header(stamp_ns, parent),
            child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=pose[0], y=pose[1], z=pose[2]),
                rotation=t["geometry_msgs/msg/Quaternion"](
                    x=pose[3], y=pose[4], z=pose[5], w=pose[6]
                ),
            ),
        )

    def tf(self, transforms: list[Any]) -> Any:
        return self.t[self.tf_type](transforms=transforms)

    def imu(self, stamp_ns: int, force: Sequence[float], frame: str = OPTICAL) -> Any:
        t = self.t
        vec = t["geometry_msgs/msg/Vector3"]
        unknown = np.array([-1.0] + [0.0] * 8)
        return t["sensor_msgs/msg/Imu"](
            header=self.header(stamp_ns, frame),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0),
            orientation_covariance=unknown,
            angular_velocity=vec(x=0.0, y=0.0, z=0.0),
            angular_velocity_covariance=unknown,
            linear_acceleration=vec(x=force[0], y=force[1], z=force[2]),
            linear_acceleration_covariance=np.zeros(9),
        )

    def odometry(self, stamp_ns: int, pose: Sequence[float]) -> Any:
        t = self.t
        vec = t["geometry_msgs/msg/Vector3"]
        p = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=pose[0], y=pose[1], z=pose[2]),
            orientation=t["geometry_msgs/msg/Quaternion"](
                x=pose[3], y=pose[4], z=pose[5], w=pose[6]
            ),
        )
        twist = t["geometry_msgs/msg/Twist"](linear=vec(x=0.0, y=0.0, z=0.0),
                                             angular=vec(x=0.0, y=0.0, z=0.0))  # fmt: skip
        return t["nav_msgs/msg/Odometry"](
            header=self.header(stamp_ns, "/odom"), child_frame_id="/base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=p, covariance=np.zeros(36)),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist,
                                                             covariance=np.zeros(36)),
        )  # fmt: skip


def write_bag(dst: Path, kind: str, messages: Sequence[Msg], storage: str = "sqlite3") -> Path:
    """``messages`` (in any order) as a ROS 1 ``.bag`` or a rosbag2 folder, by log time."""
    store = typestore(kind)
    serialize = store.serialize_ros1 if kind == "ros1" else store.serialize_cdr
    raw = [(topic, name, t, bytes(serialize(msg, name))) for topic, name, t, msg in messages]
    return write_raw(dst, kind, raw, storage)


def write_raw(
    dst: Path, kind: str, records: Sequence[tuple[str, str, int, bytes]], storage: str = "sqlite3"
) -> Path:
    """Serialised ``(topic, type, log time, payload)`` records as a bag, by log time."""
    store = typestore(kind)
    ordered = sorted(records, key=lambda m: m[2])
    writer: Ros1Writer | Ros2Writer
    if kind == "ros1":
        writer = Ros1Writer(dst)
    else:
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Ros2Writer(dst, version=9, storage_plugin=plugin)
    with writer:
        conns: dict[str, Any] = {}
        for topic, type_name, log_time, data in ordered:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, type_name, typestore=store)
            writer.write(conns[topic], log_time, data)
    return dst


def tum_messages(
    b: Builder,
    frames: Sequence[RGBDFrame],
    camera: CameraConfig,
    gt: Trajectory3D | None,
    accel: np.ndarray | None,
    odometry: Trajectory3D | None = None,
) -> list[Msg]:
    """TUM RGB-D's bag layout: rgb8 colour, 32FC1 depth in m (NaN: no reading), the
    CameraInfo, the mocap as /world → /kinect on /tf among the camera's static frames,
    the accelerometer on /imu (in the colour optical frame), wheel odometry on /pose."""
    msgs: list[Msg] = []
    for f in frames:
        t = f.stamp_ns
        h, w = f.depth_m.shape
        depth = np.where(f.depth_m > 0, f.depth_m, np.float32(np.nan)).astype("<f4")
        msgs.append((RGB, "sensor_msgs/msg/Image", t, b.image(t, f.bgr[:, :, ::-1], "rgb8")))
        msgs.append((DEPTH, "sensor_msgs/msg/Image", t, b.image(t, depth, "32FC1")))
        msgs.append((INFO, "sensor_msgs/msg/CameraInfo", t, b.camera_info(t, camera, w, h)))
    if gt is not None:
        poses = np.hstack([gt.position_m, gt.quat_xyzw]).tolist()
        for k, (t, pose) in enumerate(zip(gt.stamp_ns.tolist(), poses, strict=True)):
            transforms = [b.transform(t, "/world", "/kinect", pose)]
            if k % 10 == 0:  # the driver republishes its static frames now and then
                offset = [0.0, 0.02, -0.05, 0.5, -0.5, 0.5, 0.5]
                transforms += [b.transform(t, p, c, offset) for p, c in STATIC]
            msgs.append((TF, b.tf_type, t, b.tf(transforms)))
    if accel is not None:
        for t, force in zip(ns_from_seconds(accel[:, 0]).tolist(), accel[:, 1:].tolist(),
                            strict=True):  # fmt: skip
            msgs.append((IMU, "sensor_msgs/msg/Imu", int(t), b.imu(int(t), force)))
    if odometry is not None:
        poses = np.hstack([odometry.position_m, odometry.quat_xyzw]).tolist()
        for t, pose in zip(odometry.stamp_ns.tolist(), poses, strict=True):
            msgs.append((ODOM, "nav_msgs/msg/Odometry", t, b.odometry(t, pose)))
    return msgs


def tum_folder_bag(src: Path, dst: Path, kind: str, storage: str = "sqlite3") -> Path:
    """The TUM folder ``src`` written as a bag in TUM's own layout (:func:`tum_messages`),
    with its config's camera as CameraInfo and its ``odometry.txt`` (if any) on /pose."""
    cfg = load_config(dataset_dir=src)
    with TumSource(src, cfg) as source:
        frames = list(source.frames())
        msgs = tum_messages(Builder(kind), frames, cfg.camera, source.ground_truth(),
                            source.accelerometer(), source.odometry())  # fmt: skip
    return write_bag(dst, kind, msgs, storage)


def _scene(n: int = 3) -> list[RGBDFrame]:
    rng = np.random.default_rng(3)
    out = []
    for i in range(n):
        bgr = rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)
        depth = rng.uniform(0.5, 4.0, (12, 16)).astype(np.float32)
        depth[0, :2] = 0.0
        out.append(RGBDFrame(1_700_000_000 * 10**9 + i * 33_000_000, bgr, depth))
    return out


def small_bag(
    tmp_path: Path, kind: str, edit: Callable[[list[Msg], Builder], None] | None = None
) -> Path:
    """Three 16x12 frames in TUM's layout, with mocap on /tf and an Imu."""
    b = Builder(kind)
    frames = _scene()
    stamps = np.array([f.stamp_ns for f in frames], np.int64)
    gt = Trajectory3D(stamps, np.arange(9.0).reshape(3, 3), np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)))
    accel = np.column_stack([stamps / 1e9, np.tile([0.1, -9.8, 0.2], (3, 1))])
    msgs = tum_messages(b, frames, Config().camera, gt, accel)
    if edit is not None:
        edit(msgs, b)
    name = "small.bag" if kind == "ros1" else "small_ros2"
    return write_bag(tmp_path / name, kind, msgs)


KINDS = ["ros1", "ros2"]


@pytest.mark.parametrize("kind", KINDS)
def test_tum_layout_reads_without_topic_options(tmp_path: Path, kind: str) -> None:
    bag = small_bag(tmp_path, kind)
    with BagSource(bag, Config()) as src:
        frames = list(src.frames())
        sel = src.selection
        assert sel.how["gt"] == "preset TUM RGB-D (world -> kinect)"
        gt, acc, cam = src.ground_truth(), src.accelerometer(), src.camera()
    assert [sel.get(r) for r in ("rgb", "depth", "camera_info", "gt", "imu")] == [
        RGB, DEPTH, INFO, TF, IMU
    ]
    want = _scene()
    for got, exp in zip(frames, want, strict=True):
        assert got.stamp_ns == exp.stamp_ns
        np.testing.assert_array_equal(got.bgr, exp.bgr)  # rgb8 → BGR
        np.testing.assert_array_equal(np.nan_to_num(got.depth_m), exp.depth_m)  # 32FC1 m
    assert gt is not None  # only /world → /kinect, not the static frames
    np.testing.assert_array_equal(gt.position_m, np.arange(9.0).reshape(3, 3))
    assert acc is not None and acc.shape == (3, 4)
    np.testing.assert_allclose(acc[:, 1:], np.tile([0.1, -9.8, 0.2], (3, 1)))
    assert cam is not None and (cam.fx, cam.cx) == (Config().camera.fx, Config().camera.cx)
    assert cam.distortion == Config().camera.distortion  # CameraInfo D (ROS 1) / d (ROS 2)


@pytest.mark.parametrize("kind", KINDS)
def test_tf_frame_choice_and_missing_transform(tmp_path: Path, kind: str) -> None:
    bag = small_bag(tmp_path, kind)
    # A static frame's own transform, by naming its parent too: published once.
    opts = TopicOptions(gt_child_frame="openni_rgb_frame", gt_parent_frame="openni_camera")
    with BagSource(bag, Config(), opts) as src:
        gt = src.ground_truth()
    assert gt is not None and len(gt) == 1  # published once, on the first message
    # The child alone: its pose in the world, composed below the mocap (tests/test_tf_chain.py).
    with BagSource(bag, Config(), TopicOptions(gt_child_frame="openni_rgb_frame")) as src:
        gt = src.ground_truth()
    assert gt is not None and len(gt) == 3
    with pytest.raises(InputError, match=r"no transform with child frame 'nobody'"):
        BagSource(bag, Config(), TopicOptions(gt_child_frame="nobody")).open()


@pytest.mark.parametrize("kind", KINDS)
def test_colour_encodings_and_16uc1_depth(tmp_path: Path, kind: str) -> None:
    want = _scene()

    def recode(msgs: list[Msg], b: Builder) -> None:
        for i, (topic, type_name, t, _) in enumerate(msgs):
            k = [f.stamp_ns for f in want].index(t) if topic in (RGB, DEPTH) else -1
            if topic == RGB and k == 0:
                msgs[i] = (topic, type_name, t, b.image(t, want[k].bgr, "bgr8"))
            elif topic == RGB and k == 1:
                msgs[i] = (topic, type_name, t, b.image(t, want[k].bgr[:, :, 0], "mono8"))
            elif topic == DEPTH:
                mm = np.rint(want[k].depth_m * 1000).astype("<u2")
                msgs[i] = (topic, type_name, t, b.image(t, mm, "16UC1"))

    with BagSource(small_bag(tmp_path, kind, recode), Config()) as src:
        frames = list(src.frames())
    np.testing.assert_array_equal(frames[0].bgr, want[0].bgr)
    np.testing.assert_array_equal(frames[1].bgr, np.repeat(want[1].bgr[:, :, :1], 3, axis=2))
    np.testing.assert_array_equal(frames[2].bgr, want[2].bgr)
    mm = np.rint(want[0].depth_m * 1000).astype(np.uint16)
    np.testing.assert_array_equal(frames[0].depth_m, mm.astype(np.float32) / np.float32(1000))


@pytest.mark.parametrize("kind", KINDS)
def test_compressed_colour(tmp_path: Path, kind: str) -> None:
    import cv2

    want = _scene()

    def compress(msgs: list[Msg], b: Builder) -> None:
        for i, (topic, _, t, _) in enumerate(msgs):
            if topic == RGB:
                bgr = next(f.bgr for f in want if f.stamp_ns == t)
                png = bytes(cv2.imencode(".png", bgr)[1].tobytes())
                msgs[i] = (RGB + "/compressed", "sensor_msgs/msg/CompressedImage", t,
                           b.compressed(t, "png", png))  # fmt: skip

    bag = small_bag(tmp_path, kind, compress)
    with BagSource(bag, Config()) as src:
        assert src.selection.get("rgb") == RGB + "/compressed"
        frames = list(src.frames())
    for got, exp in zip(frames, want, strict=True):
        np.testing.assert_array_equal(got.bgr, exp.bgr)


def test_odometry_on_pose_is_wheel_odometry(tmp_path: Path) -> None:
    def add_odometry(msgs: list[Msg], b: Builder) -> None:
        for k in range(4):
            t = 1_700_000_000 * 10**9 + k * 20_000_000
            pose = [0.1 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
            msgs.append((ODOM, "nav_msgs/msg/Odometry", t, b.odometry(t, pose)))

    with BagSource(small_bag(tmp_path, "ros1", add_odometry), Config()) as src:
        odom = src.odometry()
        assert src.selection.get("odom") == ODOM
    assert odom is not None
    np.testing.assert_allclose(odom.position_m[:, 0], 0.1 * np.arange(4))


@pytest.mark.parametrize("kind", KINDS)
def test_inspect_lists_topics_and_what_run_uses(tmp_path: Path, kind: str) -> None:
    result = inspect_bag(small_bag(tmp_path, kind))
    counts = {s.topic: s.count for s in result.topics}
    assert counts == {RGB: 3, DEPTH: 3, INFO: 3, TF: 3, IMU: 3}
    types = {s.topic: s.type for s in result.topics}
    assert types[TF] == ("tf/msg/tfMessage" if kind == "ros1" else "tf2_msgs/msg/TFMessage")
    rgb = next(s for s in result.topics if s.topic == RGB)
    assert rgb.rate_hz == pytest.approx(1e9 / 33_000_000)
    assert result.selection.get("gt") == TF and result.selection.get("rgb") == RGB


# --- bad input ------------------------------------------------------------------------


def test_ros1_bag_cut_at_any_offset_isassert_one_line(tmp_path: Path) -> None:
    bag = small_bag(tmp_path, "ros1")
    data = bag.read_bytes()
    for cut in (0, 5, 13, 100, 4000, len(data) // 3, len(data) // 2, len(data) - 100,
                len(data) - 1):  # fmt: skip
        part = tmp_path / f"cut_{cut}.bag"
        part.write_bytes(data[:cut])
        with pytest.raises(InputError) as err:
            BagSource(part, Config()).open()
        assert_one_line(err, part)
        if cut > 4100:  # past the header: the index it points at is missing or cut
            assert "cut short: its index should start at byte" in str(
                err.value
            ) or "index looks damaged" in str(err.value)
        with pytest.raises(InputError):
            inspect_bag(part)


def test_rosbag2_cut_or_missing_storage_isassert_one_line(tmp_path: Path) -> None:
    bag = small_bag(tmp_path, "ros2")
    (db,) = bag.glob("*.db3")
    data = db.read_bytes()
    for cut in (0, 100, len(data) // 2, len(data) - 1000):
        db.write_bytes(data[:cut])
        with pytest.raises(InputError) as err:
            with BagSource(bag, Config()) as src:
                list(src.frames())
        assert_one_line(err, bag)
    db.unlink()
    with pytest.raises(InputError) as err:
        BagSource(bag, Config()).open()
    assert_one_line(err, bag, "missing")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [")
    with pytest.raises(InputError) as err:
        BagSource(bag, Config()).open()
    assert_one_line(err, bag, "YAML")


def test_rosbag2_files_that_are_no_regular_files_are_named_before_opening(
    tmp_path: Path,
) -> None:
    """A FIFO as the storage file or the metadata blocked ``run`` and ``inspect`` for
    ever (sqlite opens it and waits for a writer); a folder as the storage file read as
    "disk I/O error"."""
    import os

    bag = small_bag(tmp_path, "ros2")
    (db,) = bag.glob("*.db3")
    db.unlink()
    os.mkfifo(db)
    for attempt in (lambda: BagSource(bag, Config()).open(), lambda: inspect_bag(bag)):
        with pytest.raises(InputError) as err:
            attempt()
        assert_one_line(err, db, "not a regular file (a FIFO)")
    db.unlink()
    db.mkdir()
    with pytest.raises(InputError) as err:
        BagSource(bag, Config()).open()
    assert_one_line(err, db, "is a folder, not a file")
    db.rmdir()
    # metadata.yaml may list any name (`data`, `x.db3.zstd`): a FIFO of no suffix too
    os.mkfifo(bag / "data")
    with pytest.raises(InputError) as err:
        inspect_bag(bag)
    assert_one_line(err, bag / "data", "not a regular file (a FIFO)")
    (bag / "data").unlink()
    meta = bag / "metadata.yaml"
    meta.unlink()
    os.mkfifo(meta)
    with pytest.raises(InputError) as err:
        BagSource(bag, Config()).open()
    assert_one_line(err, meta, "not a regular file (a FIFO)")


@pytest.mark.parametrize("kind", KINDS)
def test_missing_topic_and_wrong_encoding(tmp_path: Path, kind: str) -> None:
    bag = small_bag(tmp_path, kind)
    with pytest.raises(InputError) as err:
        BagSource(bag, Config(), TopicOptions(depth_topic="/nope")).open()
    assert_one_line(err, bag, "'/nope' is not in the log")
    # an --estimate value that names nothing on disk is taken for a topic: say both
    opts = TopicOptions(estimate_topics=(("/no/such/orb_traj", None, None),))
    with pytest.raises(InputError) as err:
        BagSource(bag, Config(), opts).open()
    assert_one_line(err, bag, "'/no/such/orb_traj' is not in the log, nor a file or folder")

    def no_depth(msgs: list[Msg], b: Builder) -> None:
        msgs[:] = [m for m in msgs if m[0] != DEPTH]

    (tmp_path / "a").mkdir()
    lacking = small_bag(tmp_path / "a", kind, no_depth)
    with pytest.raises(InputError) as err:
        BagSource(lacking, Config()).open()
    assert_one_line(err, lacking, "no depth topic")

    def bayer(msgs: list[Msg], b: Builder) -> None:
        for i, (topic, type_name, t, msg) in enumerate(msgs):
            if topic == RGB:
                msg.encoding = "bayer_rggb8"
                msgs[i] = (topic, type_name, t, msg)

    (tmp_path / "b").mkdir()
    odd = small_bag(tmp_path / "b", kind, bayer)
    with pytest.raises(InputError) as err:
        BagSource(odd, Config()).open()
    assert_one_line(err, odd, RGB, "unsupported image encoding 'bayer_rggb8'")


@pytest.mark.parametrize("kind", KINDS)
def test_corrupt_message_isassert_one_line(tmp_path: Path, kind: str) -> None:
    """A CameraInfo whose payload is cut: the deserialiser's error, named."""
    bag = small_bag(tmp_path, kind)
    short = tmp_path / ("short.bag" if kind == "ros1" else "short_ros2")
    from rosbags.highlevel import AnyReader

    with AnyReader([bag], default_typestore=typestore(kind)) as reader:
        raw = [(c.topic, c.msgtype, t, bytes(d)[:20] if c.topic == INFO else bytes(d))
               for c, t, d in reader.messages()]  # fmt: skip
    write_raw(short, kind, raw)
    with pytest.raises(InputError) as err:
        BagSource(short, Config()).open()
    assert_one_line(
        err, short, INFO, "cannot decode a 'sensor_msgs/msg/CameraInfo' message (20 bytes)"
    )


def test_not_a_bag(tmp_path: Path) -> None:
    text = tmp_path / "x.bag"
    text.write_text("hello, not a bag\n")
    with pytest.raises(InputError) as err:
        BagSource(text, Config()).open()
    assert_one_line(err, text, "not a ROS 1 bag")
    with pytest.raises(InputError) as err:
        BagSource(tmp_path / "gone.bag", Config()).open()
    assert_one_line(err, tmp_path / "gone.bag", "no such file")


@pytest.mark.filterwarnings("error::RuntimeWarning")  # numpy noise would reach stderr
def test_quaternion_too_large_to_normalise_is_dropped(tmp_path: Path) -> None:
    """A damaged float (1e300) in a mocap quaternion: the sample is dropped with a note,
    without numpy's overflow warning."""

    def spoil(msgs: list[Msg], b: Builder) -> None:
        for topic, _, _, msg in msgs:
            if topic == TF and msg.transforms[0].header.stamp.nanosec % 2 == 0:
                msg.transforms[0].transform.rotation.x = 1e300
                return

    with BagSource(small_bag(tmp_path, "ros1", spoil), Config()) as src:
        gt = src.ground_truth()
        assert any("dropped 1 samples without a valid pose" in n for n in src.notes)
    assert gt is not None and len(gt) == 2


def test_ros1_imu_fields_read_in_place_match_the_decoder() -> None:
    from vo_eval.io.ros.imu import imu_fields_ros1

    b = Builder("ros1")
    for n in range(10):  # frame ids of every length mod 8: the float64s are unaligned
        frame = "f" * n
        msg = b.imu(1_700_000_000 * 10**9 + n, (0.25 * n, -9.5, 1.5), frame)
        if n == 3:
            msg.linear_acceleration_covariance[0] = -1.0
        raw = bytes(b.store.serialize_ros1(msg, "sensor_msgs/msg/Imu"))
        decoded = b.store.deserialize_ros1(raw, "sensor_msgs/msg/Imu")
        want = (
            decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec,
            decoded.header.frame_id,
            decoded.linear_acceleration.x,
            decoded.linear_acceleration.y,
            decoded.linear_acceleration.z,
            decoded.linear_acceleration_covariance[0],
        )
        assert imu_fields_ros1(raw) == want
        assert want[1:] == (frame, 0.25 * n, -9.5, 1.5, -1.0 if n == 3 else 0.0)
    assert imu_fields_ros1(raw[:40]) is None


def test_rosbag2_without_stored_definitions_uses_the_humble_types(tmp_path: Path) -> None:
    """A bag recorded before Iron stores no message definitions: decoded with rosbags'
    ROS 2 Humble type store."""
    import sqlite3

    bag = small_bag(tmp_path, "ros2")
    (db,) = bag.glob("*.db3")
    with contextlib.closing(sqlite3.connect(db)) as con:
        con.execute("DELETE FROM message_definitions")
        con.commit()
    assert {s.schema_encoding for s in inspect_bag(bag).topics} == {""}
    with BagSource(bag, Config()) as src:
        frames = list(src.frames())
        assert src.ground_truth() is not None and src.camera() is not None
    for got, exp in zip(frames, _scene(), strict=True):
        np.testing.assert_array_equal(got.bgr, exp.bgr)


def test_a_folder_both_tum_and_rosbag2_is_refused_not_read_as_either(tmp_path: Path) -> None:
    """A rosbag2 folder with a TUM layout beside it (rgb.txt): run, inspect and convert
    say so in one line instead of reading the TUM lists and leaving the bag unread."""
    import subprocess
    import sys

    from conftest import cut_sample

    both = tum_folder_bag(cut_sample(tmp_path / "tum", 3), tmp_path / "both", "ros2")
    for name in ("depth.txt", "rgb", "depth"):
        (both / name).symlink_to(tmp_path / "tum" / name)
    rgb = (tmp_path / "tum" / "rgb.txt").read_text().splitlines()
    (both / "rgb.txt").write_text("\n".join(rgb[:2]) + "\n")  # the folder: 2 frames, the bag 3
    assert discover_trials(both) == [both]  # a trial, of two kinds: opening it says so
    with pytest.raises(InputError) as err:
        reader_for(both)
    assert_one_line(err, both, "both a TUM RGB-D folder (rgb.txt) and a rosbag2 folder")
    exe = Path(sys.executable).parent / "vo-eval"
    for args in (["run", str(both), "--out", str(tmp_path / "r")], ["inspect", str(both)]):
        proc = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2, (args, proc.stderr)
        assert proc.stderr.count("\n") == 1 and "which one to read is not clear" in proc.stderr
    assert not (tmp_path / "r").exists()
    # convert names the kind: each subcommand reads the one it names
    for kind in ("tum", "bag"):
        dst = tmp_path / f"{kind}.mcap"
        proc = subprocess.run([str(exe), "convert", kind, str(both), str(dst)],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        with McapSource(dst, Config()) as src:
            assert len(src) == (2 if kind == "tum" else 3)
    # beside another trial in a folder, it is a failed row and the other one runs
    parent = tmp_path / "parent"
    parent.mkdir()
    (parent / "good").symlink_to(tmp_path / "tum")
    (parent / "both").symlink_to(both)
    proc = subprocess.run([str(exe), "run", str(parent), "--out", str(tmp_path / "p"),
                           "--no-figures"], capture_output=True, text=True, timeout=300)
    rows = pd.read_csv(tmp_path / "p" / "summary.csv")
    assert set(rows[rows.trial == "both"].method) == {"failed"}, proc.stderr
    assert "failed" not in set(rows[rows.trial == "good"].method)
    assert "which one to read is not clear" in proc.stderr
    (both / "metadata.yaml").unlink()  # then it is a TUM folder again
    assert discover_trials(both) == [both]


def test_convert_bag_names_what_it_reads_when_the_source_is_neither(tmp_path: Path) -> None:
    import subprocess
    import sys

    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "readme.txt").write_text("not a log\n")
    exe = Path(sys.executable).parent / "vo-eval"
    proc = subprocess.run([str(exe), "convert", "bag", str(tmp_path / "notes"),
                           str(tmp_path / "x.mcap")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr == (f"vo-eval: error: {tmp_path / 'notes'}: not an .mcap file, a ROS 1 "
                           ".bag file or a rosbag2 folder (metadata.yaml)\n")
