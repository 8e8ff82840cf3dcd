"""vo_eval/io/ros/ (the MCAP container and the message interpretation) on real MCAP files
written with mcap / mcap-ros2-support."""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from mcap.writer import Writer as RawWriter
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.writer import Writer
from vo_eval.cli import main

from vo_eval.config import Config
from vo_eval.errors import InputError
from vo_eval.io.ros.images import CameraInfos
from vo_eval.io.ros.mcap_log import McapSource, inspect_mcap
from vo_eval.io.ros_msgs import SCHEMAS
from vo_eval.io.topics import TopicOptions

T0 = 1_700_000_000_000_000_000
DT = 33_000_000
H, W = 12, 16
RGB = "/camera/camera/color/image_raw"
DEPTH = "/camera/camera/aligned_depth_to_color/image_raw"
INFO = "/camera/camera/color/camera_info"

Msg = tuple[str, str, int, dict[str, Any]]  # topic, type, log time, message


def header(stamp_ns: int, frame: str = "cam") -> dict[str, Any]:
    return {"stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9}, "frame_id": frame}


def write_log(path: Path, messages: Sequence[Msg], chunk_size: int = 1 << 20) -> Path:
    with open(path, "wb") as fh:
        writer = Writer(fh, chunk_size=chunk_size)
        schemas: dict[str, Any] = {}
        for topic, type_name, log_time, msg in messages:
            if type_name not in schemas:
                schemas[type_name] = writer.register_msgdef(type_name, SCHEMAS[type_name])
            writer.write_message(topic, schemas[type_name], msg, log_time, log_time)
        writer.finish()  # type: ignore[no-untyped-call]
    return path


def image_msg(
    stamp: int, arr: np.ndarray, encoding: str, pad: int = 0, big: bool = False
) -> dict[str, Any]:
    h, w = arr.shape[:2]
    dtype = arr.dtype.newbyteorder(">" if big else "<")
    rows = np.ascontiguousarray(arr.astype(dtype)).reshape(h, -1).view(np.uint8)
    data = np.concatenate([rows, np.full((h, pad), 0xAB, np.uint8)], axis=1).tobytes()
    return {
        "header": header(stamp),
        "height": h,
        "width": w,
        "encoding": encoding,
        "is_bigendian": int(big),
        "step": rows.shape[1] + pad,
        "data": data,
    }


def compressed_msg(stamp: int, fmt: str, data: bytes) -> dict[str, Any]:
    return {"header": header(stamp), "format": fmt, "data": data}


def png(arr: np.ndarray) -> bytes:
    return bytes(cv2.imencode(".png", arr)[1].tobytes())


def scene(i: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(i)
    bgr = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    mm = rng.integers(400, 5000, (H, W)).astype(np.uint16)
    mm[0, :3] = 0  # no reading
    return bgr, mm


def camera_info_msg(stamp: int, fx: float = 500.0) -> dict[str, Any]:
    return {
        "header": header(stamp),
        "height": H,
        "width": W,
        "distortion_model": "plumb_bob",
        "d": [0.1, -0.2, 0.001, 0.002, 0.05],
        "k": [fx, 0, 8.0, 0, 501.0, 6.0, 0, 0, 1],
        "r": [1.0, 0, 0, 0, 1, 0, 0, 0, 1],
        "p": [fx, 0, 8.0, 0, 0, 501.0, 6.0, 0, 0, 0, 1, 0],
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def pose(stamp: int, x: float, frame: str = "world") -> dict[str, Any]:
    return {
        "header": header(stamp, frame),
        "pose": {
            "position": {"x": x, "y": 2.0, "z": 3.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
    }


def odom(stamp: int, x: float) -> dict[str, Any]:
    """A nav_msgs/Odometry message at (x, 2, 3), still."""
    p = pose(stamp, x)
    twist = {
        "linear": {"x": 0.0, "y": 0.0, "z": 0.0},
        "angular": {"x": 0.0, "y": 0.0, "z": 0.0},
    }
    return {
        "header": p["header"],
        "child_frame_id": "base_link",
        "pose": {"pose": p["pose"], "covariance": [0.0] * 36},
        "twist": {"twist": twist, "covariance": [0.0] * 36},
    }


def rgbd_log(
    path: Path,
    n: int = 3,
    colour: Callable[[int, np.ndarray], Msg] | None = None,
    depth: Callable[[int, np.ndarray], Msg] | None = None,
    extra: Sequence[Msg] = (),
    chunk_size: int = 1 << 20,
) -> Path:
    """n frames: colour at T0 + i·DT, depth 5 ms later, log time 1 ms after each stamp."""

    def default_colour(t: int, bgr: np.ndarray) -> Msg:
        return RGB, "sensor_msgs/msg/Image", t + 10**6, image_msg(t, bgr, "bgr8")

    def default_depth(t: int, mm: np.ndarray) -> Msg:
        return DEPTH, "sensor_msgs/msg/Image", t + 10**6, image_msg(t, mm, "16UC1")

    msgs: list[Msg] = []
    for i in range(n):
        bgr, mm = scene(i)
        t = T0 + i * DT
        msgs.append((colour or default_colour)(t, bgr))
        msgs.append((depth or default_depth)(t + 5_000_000, mm))
    msgs.extend(extra)
    msgs.sort(key=lambda m: m[2])
    return write_log(path, msgs, chunk_size)


def read_all(path: Path, cfg: Config | None = None, opts: TopicOptions | None = None) -> list[Any]:
    with McapSource(path, cfg or Config(), opts) as src:
        frames = list(src.frames())
        assert len(frames) == len(src)
        return frames


# --- colour and depth encodings --------------------------------------------------------


@pytest.mark.parametrize("encoding", ["bgr8", "rgb8", "mono8", "rgba8", "png", "jpeg"])
def test_colour_encodings_round_trip(tmp_path: Path, encoding: str) -> None:
    def colour(t: int, bgr: np.ndarray) -> Msg:
        if encoding in ("png", "jpeg"):
            ext = ".png" if encoding == "png" else ".jpg"
            data = bytes(cv2.imencode(ext, bgr, [cv2.IMWRITE_JPEG_QUALITY, 100])[1].tobytes())
            return (
                RGB + "/compressed",
                "sensor_msgs/msg/CompressedImage",
                t,
                compressed_msg(t, encoding, data),
            )
        arr = {
            "bgr8": bgr,
            "rgb8": bgr[:, :, ::-1],
            "mono8": bgr[:, :, 0],
            "rgba8": np.dstack([bgr[:, :, ::-1], np.full((H, W), 7, np.uint8)]),
        }[encoding]
        return RGB, "sensor_msgs/msg/Image", t, image_msg(t, arr, encoding, pad=3)

    frames = read_all(rgbd_log(tmp_path / "log.mcap", colour=colour))
    assert len(frames) == 3
    for i, frame in enumerate(frames):
        bgr, _ = scene(i)
        if encoding == "mono8":
            bgr = np.repeat(bgr[:, :, :1], 3, axis=2)
        assert frame.bgr.shape == (H, W, 3) and frame.bgr.dtype == np.uint8
        assert frame.stamp_ns == T0 + i * DT
        if encoding == "jpeg":  # lossy: the reader must give what the codec gives
            data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 100])[1]
            np.testing.assert_array_equal(frame.bgr, cv2.imdecode(data, cv2.IMREAD_COLOR))
        else:
            np.testing.assert_array_equal(frame.bgr, bgr)


def _inverse_depth(depth_m: np.ndarray, z0: float = 100.0, depth_max: float = 10.0) -> bytes:
    """compressed_depth_image_transport's 32FC1 encoder: q = A / d + B, header + PNG."""
    a = np.float32(z0 * (z0 + 1.0))
    b = np.float32(1.0 - a / depth_max)
    valid = np.isfinite(depth_m) & (depth_m < depth_max) & (depth_m > 0)
    q = np.where(valid, a / np.where(valid, depth_m, 1) + b, 0).astype(np.uint16)
    return struct.pack("<iff", 0, a, b) + png(q)


@pytest.mark.parametrize(
    "kind", ["16UC1", "16UC1-big-endian", "mono16", "32FC1", "cd-16UC1", "cd-32FC1", "png16"]
)
def test_depth_encodings_round_trip(tmp_path: Path, kind: str) -> None:
    def depth(t: int, mm: np.ndarray) -> Msg:
        metres = mm.astype(np.float32) / np.float32(1000)
        if kind == "32FC1":
            metres = np.where(mm == 0, np.float32(np.nan), metres).astype(np.float32)
            return DEPTH, "sensor_msgs/msg/Image", t, image_msg(t, metres, "32FC1", pad=4)
        if kind.startswith("cd-"):
            enc = kind[3:]
            data = (
                (struct.pack("<iff", 0, 0, 0) + png(mm))
                if enc == "16UC1"
                else _inverse_depth(metres)
            )
            msg = compressed_msg(t, f"{enc}; compressedDepth png", data)
            return DEPTH + "/compressedDepth", "sensor_msgs/msg/CompressedImage", t, msg
        if kind == "png16":
            return (
                DEPTH + "/compressed",
                "sensor_msgs/msg/CompressedImage",
                t,
                compressed_msg(t, "png", png(mm)),
            )
        enc = "mono16" if kind == "mono16" else "16UC1"
        return DEPTH, "sensor_msgs/msg/Image", t, image_msg(t, mm, enc, pad=2, big="big" in kind)

    frames = read_all(rgbd_log(tmp_path / "log.mcap", depth=depth))
    assert len(frames) == 3
    for i, frame in enumerate(frames):
        _, mm = scene(i)
        expected = mm.astype(np.float32) / np.float32(1000)
        assert frame.depth_m.dtype == np.float32 and frame.depth_m.shape == (H, W)
        got = np.nan_to_num(frame.depth_m, nan=0.0)
        if kind == "cd-32FC1":  # inverse-depth quantisation: error grows as d²/A
            np.testing.assert_allclose(got, expected, atol=0.003)
            assert np.all(np.isnan(frame.depth_m[mm == 0]))
        else:
            np.testing.assert_array_equal(got, expected)


def test_compressed_depth_without_header_and_with_rvl(tmp_path: Path) -> None:
    _, mm = scene(0)
    plain = rgbd_log(
        tmp_path / "a.mcap",
        depth=lambda t, mm: (
            DEPTH + "/compressedDepth",
            "sensor_msgs/msg/CompressedImage",
            t,
            compressed_msg(t, "16UC1; compressedDepth", png(mm)),
        ),
    )
    np.testing.assert_array_equal(read_all(plain)[0].depth_m, mm / np.float32(1000))
    rvl = rgbd_log(
        tmp_path / "b.mcap",
        depth=lambda t, mm: (
            DEPTH + "/compressedDepth",
            "sensor_msgs/msg/CompressedImage",
            t,
            compressed_msg(t, "16UC1; compressedDepth rvl", b"\0" * 40),
        ),
    )
    with pytest.raises(InputError, match="compressedDepth rvl"):
        McapSource(rvl, Config()).open()


# --- time and association --------------------------------------------------------------


def test_header_stamps_by_default_log_time_on_request(tmp_path: Path) -> None:
    log = rgbd_log(tmp_path / "log.mcap")
    assert [f.stamp_ns for f in read_all(log)] == [T0 + i * DT for i in range(3)]
    late = read_all(log, opts=TopicOptions(use_log_time=True))
    assert [f.stamp_ns for f in late] == [T0 + i * DT + 10**6 for i in range(3)]
    assert late[0].source == f"{log}:{RGB}"


def test_association_drops_colour_without_depth_in_tolerance(tmp_path: Path) -> None:
    def depth(t: int, mm: np.ndarray) -> Msg:
        shift = 30_000_000 if t == T0 + DT + 5_000_000 else 0  # frame 1's depth is 35 ms late
        return DEPTH, "sensor_msgs/msg/Image", t + shift, image_msg(t + shift, mm, "16UC1")

    log = rgbd_log(tmp_path / "log.mcap", n=4, depth=depth)
    frames = read_all(log)
    assert [f.stamp_ns for f in frames] == [T0, T0 + 2 * DT, T0 + 3 * DT]
    with pytest.raises(InputError, match="max_dt_s"):
        McapSource(log, Config(association=dataclass_replace_dt(0.001))).open()


def dataclass_replace_dt(max_dt_s: float) -> Any:
    from vo_eval.config import AssociationConfig

    return AssociationConfig(max_dt_s=max_dt_s)


# --- intrinsics ------------------------------------------------------------------------


def test_camera_info_overrides_intrinsics(tmp_path: Path) -> None:
    log = rgbd_log(
        tmp_path / "log.mcap", extra=[(INFO, "sensor_msgs/msg/CameraInfo", T0, camera_info_msg(T0))]
    )
    with McapSource(log, Config()) as src:
        cam = src.camera()
        assert src.selection.get("camera_info") == INFO
    assert cam is not None
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (500.0, 501.0, 8.0, 6.0)
    assert cam.distortion == (0.1, -0.2, 0.001, 0.002, 0.05)
    assert cam.depth_scale == 1000.0
    with McapSource(rgbd_log(tmp_path / "bare.mcap"), Config()) as src:
        assert src.camera() is None


def test_camera_info_with_zeros_is_one_line_error(tmp_path: Path) -> None:
    zero = camera_info_msg(T0, fx=0.0)
    log = rgbd_log(tmp_path / "log.mcap", extra=[(INFO, "sensor_msgs/msg/CameraInfo", T0, zero)])
    with pytest.raises(InputError) as err:
        McapSource(log, Config()).open()
    assert INFO in str(err.value) and "uncalibrated" in str(err.value)
    assert "\n" not in str(err.value)


# --- poses -----------------------------------------------------------------------------


def tf_msg(stamp: int, *pairs: tuple[str, str, float]) -> dict[str, Any]:
    return {
        "transforms": [
            {
                "header": header(stamp, parent),
                "child_frame_id": child,
                "transform": {
                    "translation": {"x": x, "y": 0.0, "z": 0.0},
                    "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                },
            }
            for parent, child, x in pairs
        ]
    }


def test_pose_stamped_ground_truth_via_vrpn_preset(tmp_path: Path) -> None:
    gt = [
        (
            "/vrpn_mocap/robot/pose",
            "geometry_msgs/msg/PoseStamped",
            T0 + k * 10**7,
            pose(T0 + k * 10**7, k * 0.1),
        )
        for k in range(10)
    ]
    other = [("/goal_pose", "geometry_msgs/msg/PoseStamped", T0, pose(T0, 9.0))]
    with McapSource(rgbd_log(tmp_path / "log.mcap", extra=gt + other), Config()) as src:
        traj = src.ground_truth()
        assert src.selection.how["gt"] == "preset vrpn_mocap"
    assert traj is not None and len(traj) == 10
    np.testing.assert_array_equal(traj.stamp_ns, T0 + np.arange(10) * 10**7)
    np.testing.assert_allclose(traj.position_m[:, 0], np.arange(10) * 0.1)


def test_ground_truth_without_time_overlap_is_returned_as_is(tmp_path: Path) -> None:
    far = T0 + 10**12  # 1000 s after the frames: the evaluation, not the reader, rejects it
    gt = [
        ("/mocap/pose", "geometry_msgs/msg/PoseStamped", far + k, pose(far + k * 10**7, 1.0))
        for k in range(3)
    ]
    with McapSource(rgbd_log(tmp_path / "log.mcap", extra=gt), Config()) as src:
        traj = src.ground_truth()
    assert traj is not None and int(traj.stamp_ns[0]) == far


def test_tf_child_and_parent_selection(tmp_path: Path) -> None:
    tf = [
        (
            "/tf",
            "tf2_msgs/msg/TFMessage",
            T0 + k * 10**7,
            tf_msg(
                T0 + k * 10**7,
                ("world", "robot", k * 1.0),
                ("odom", "robot", -1.0),
                ("world", "other", 5.0),
            ),
        )
        for k in range(5)
    ]
    log = rgbd_log(tmp_path / "log.mcap", extra=tf)
    opts = TopicOptions(gt_child_frame="robot", gt_parent_frame="world")
    with McapSource(log, Config(), opts) as src:
        traj = src.ground_truth()
        assert src.selection.get("gt") == "/tf"
    assert traj is not None
    np.testing.assert_allclose(traj.position_m[:, 0], np.arange(5.0))
    with pytest.raises(InputError, match=r"odom->robot.*world->robot|world->robot.*odom->robot"):
        McapSource(log, Config(), TopicOptions(gt_child_frame="robot")).open()
    with pytest.raises(InputError, match="'nobody'"):
        McapSource(log, Config(), TopicOptions(gt_child_frame="nobody")).open()
    with pytest.raises(InputError, match="--gt-child-frame"):
        McapSource(log, Config(), TopicOptions(gt_topic="/tf")).open()


def test_transform_stamped_and_odometry(tmp_path: Path) -> None:
    ts = tf_msg(T0, ("world", "robot", 4.0))["transforms"][0]
    extra = [("/mocap/tf", "geometry_msgs/msg/TransformStamped", T0, ts)] + [
        ("/odom", "nav_msgs/msg/Odometry", T0 + k, odom(T0 + k * 10**7, k * 0.5)) for k in range(4)
    ]
    log = rgbd_log(tmp_path / "log.mcap", extra=extra)
    with McapSource(log, Config()) as src:
        gt, wheel = src.ground_truth(), src.odometry()
    assert gt is not None and gt.position_m[0, 0] == 4.0
    assert wheel is not None and len(wheel) == 4 and wheel.position_m[3, 0] == 1.5
    with McapSource(log, Config(), TopicOptions(gt_is_odometry=True)) as src:
        gt = src.ground_truth()
        assert src.selection.get("gt") == "/odom" and src.odometry() is None
    assert gt is not None and len(gt) == 4


def test_lost_mocap_samples_are_dropped_with_a_note(tmp_path: Path) -> None:
    msgs = [pose(T0 + k * 10**7, float(k)) for k in range(4)]
    msgs[1]["pose"]["position"]["x"] = float("nan")
    msgs[2]["pose"]["orientation"]["w"] = 0.0
    gt = [("/mocap/pose", "geometry_msgs/msg/PoseStamped", T0 + k, m) for k, m in enumerate(msgs)]
    with McapSource(rgbd_log(tmp_path / "log.mcap", extra=gt), Config()) as src:
        traj = src.ground_truth()
        assert any("dropped 2 samples" in n for n in src.notes)
    assert traj is not None and list(traj.position_m[:, 0]) == [0.0, 3.0]


# --- accelerometer ---------------------------------------------------------------------

IMU = "sensor_msgs/msg/Imu"


def imu_msg(
    stamp: int, force: Sequence[float], frame: str = "cam", no_accel: bool = False
) -> dict[str, Any]:
    zero = {"x": 0.0, "y": 0.0, "z": 0.0}
    unknown = [-1.0] + [0.0] * 8
    return {
        "header": header(stamp, frame),
        "orientation": {**zero, "w": 0.0},
        "orientation_covariance": unknown,
        "angular_velocity": zero,
        "angular_velocity_covariance": unknown,
        "linear_acceleration": dict(zip("xyz", force, strict=True)),
        "linear_acceleration_covariance": unknown if no_accel else [0.0] * 9,
    }


def test_imu_preset_gives_time_ordered_specific_force(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    force = rng.normal([0.0, -9.8, 0.3], 0.05, size=(6, 3))
    stamps = T0 - 10**8 + np.arange(6) * 5_000_000 + 123  # sub-µs stamps survive
    order = [1, 0, 2, 3, 5, 4]  # header stamps out of log order
    imu = [
        ("/camera/camera/imu", IMU, T0 + k, imu_msg(int(stamps[i]), force[i], "cam"))
        for k, i in enumerate(order)
    ]
    imu.append(("/camera/camera/gyro/sample", IMU, T0, imu_msg(T0, (0, 0, 0), "cam", True)))
    log = rgbd_log(tmp_path / "log.mcap", extra=imu)
    with McapSource(log, Config()) as src:
        assert src.selection.how["imu"] == "preset RealSense ROS wrapper 4.x"
        acc = src.accelerometer()
    assert acc is not None and acc.shape == (6, 4)
    np.testing.assert_array_equal(acc[:, 1:], force)
    np.testing.assert_array_equal(acc[:, 0], (stamps // 10**9) + (stamps % 10**9) / 1e9)
    with McapSource(log, Config(), TopicOptions(use_log_time=True)) as src:
        by_log_time = src.accelerometer()
    assert by_log_time is not None
    np.testing.assert_array_equal(by_log_time[:, 1:], force[order])
    with McapSource(rgbd_log(tmp_path / "none.mcap"), Config()) as src:
        assert src.accelerometer() is None and src.selection.how["imu"] == "by type: none found"


@pytest.mark.parametrize("little_endian", [True, False])  # in place / by the decoder
def test_imu_serialised_by_rosbags_decodes(tmp_path: Path, little_endian: bool) -> None:
    stores = pytest.importorskip("rosbags.typesys")
    ts = stores.get_typestore(stores.Stores.ROS2_HUMBLE)
    t = ts.types
    vec = t["geometry_msgs/msg/Vector3"]
    cov = np.array([-1.0] + [0.0] * 8)
    msg = t["sensor_msgs/msg/Imu"](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=T0 // 10**9, nanosec=5), frame_id="cam"
        ),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=cov,
        angular_velocity=vec(x=0.1, y=0.2, z=0.3),
        angular_velocity_covariance=cov,
        linear_acceleration=vec(x=0.5, y=-9.75, z=1.25),
        linear_acceleration_covariance=np.zeros(9),
    )
    raw = bytes(ts.serialize_cdr(msg, IMU, little_endian=little_endian))
    encode = serialize_dynamic("sensor_msgs/msg/Image", SCHEMAS["sensor_msgs/msg/Image"])
    records: list[tuple[str, str, int, bytes]] = [("/imu", IMU, T0, raw)]
    for i in range(2):
        for topic, arr, enc in zip((RGB, DEPTH), scene(i), ("bgr8", "16UC1"), strict=True):
            image = encode["sensor_msgs/msg/Image"](image_msg(T0 + i * DT, arr, enc))
            records.append((topic, "sensor_msgs/msg/Image", T0 + i * DT, image))
    log = tmp_path / "log.mcap"
    with open(log, "wb") as fh:
        writer = RawWriter(fh)
        writer.start("ros2", "test")
        schemas = {
            name: writer.register_schema(name, "ros2msg", SCHEMAS[name].encode())
            for name in {r[1] for r in records}
        }
        channels = {
            topic: writer.register_channel(topic, "cdr", schemas[name])
            for topic, name, _, _ in records
        }
        for topic, _, log_time, data in records:
            writer.add_message(channels[topic], log_time, data, log_time)
        writer.finish()  # type: ignore[no-untyped-call]
    with McapSource(log, Config()) as src:
        acc = src.accelerometer()
    assert acc is not None
    np.testing.assert_array_equal(acc, [[T0 // 10**9 + 5e-9, 0.5, -9.75, 1.25]])


def test_imu_fields_read_in_place_match_the_decoder() -> None:
    from vo_eval.io.ros.imu import imu_fields as _imu_fields

    encode = serialize_dynamic(IMU, SCHEMAS[IMU])[IMU]
    for n in range(10):  # every alignment of the float64s after frame_id
        frame = "f" * n
        raw = encode(imu_msg(T0 + n, (0.25 * n, -9.5, 1.5), frame, no_accel=n == 3))
        assert _imu_fields(raw) == (T0 + n, frame, 0.25 * n, -9.5, 1.5, -1.0 if n == 3 else 0.0)
    assert _imu_fields(b"\x00\x00" + raw[2:]) is None  # big-endian: left to the decoder
    assert _imu_fields(raw[:40]) is None
    # a nanosec of 10^9 or more is no time: left to the decoder, which refuses it
    wrapped = raw[:8] + struct.pack("<I", 2**32 - 1) + raw[12:]
    assert _imu_fields(wrapped) is None
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    from vo_eval.io.ros.container import CDR, TopicDecoder
    from vo_eval.io.ros.imu import ImuCollector

    schema = Schema(id=1, name=IMU, encoding="ros2msg", data=SCHEMAS[IMU].encode())
    decode = DecoderFactory().decoder_for("cdr", schema)
    assert decode is not None
    decoder = TopicDecoder(CDR, decode)
    with pytest.raises(InputError, match=r"header\.stamp\.nanosec = 4294967295 is not a time"):
        ImuCollector("log: topic '/imu'", False, decoder).add(wrapped, T0)
    by_log = ImuCollector("log: topic '/imu'", True, decoder)  # the stamp is not used
    by_log.add(wrapped, T0 + 7)
    assert list(by_log.stamps) == [T0 + 7]


def test_imu_frame_must_be_the_camera_optical_frame(tmp_path: Path) -> None:
    def log_with(frame: str, name: str) -> Path:
        imu = [("/imu", IMU, T0 + i, imu_msg(T0 + i, (0.0, -9.8, 0.0), frame)) for i in range(3)]
        return rgbd_log(tmp_path / name, extra=imu)

    with McapSource(log_with("camera_imu_optical_frame", "a.mcap"), Config()) as src:
        assert src.accelerometer() is not None
        assert any("'camera_imu_optical_frame' taken as axis-aligned" in n for n in src.notes)
    body = log_with("imu_link", "b.mcap")
    with McapSource(body, Config()) as src:  # detected: a problem only once it is used
        assert src.frames() is not None and any("'imu_link'" in n for n in src.notes)
        with pytest.raises(InputError, match=r"Imu frame_id 'imu_link' is neither .* 'cam'"):
            src.accelerometer()
    with pytest.raises(InputError, match="level_from_accelerometer = false"):
        McapSource(body, Config(), TopicOptions(imu_topic="/imu")).open()  # named: at open


def test_imu_without_acceleration_and_ambiguous_imu_topics(tmp_path: Path) -> None:
    flagged = [("/imu", IMU, T0, imu_msg(T0, (0.0, 0.0, 0.0), no_accel=True))]
    with pytest.raises(InputError, match=r"no Imu messages with a linear acceleration \(1 flag"):
        McapSource(
            rgbd_log(tmp_path / "a.mcap", extra=flagged), Config(), TopicOptions(imu_topic="/imu")
        ).open()
    two = [(topic, IMU, T0, imu_msg(T0, (0.0, -9.8, 0.0))) for topic in ("/left/imu", "/right/imu")]
    with McapSource(rgbd_log(tmp_path / "b.mcap", extra=two), Config()) as src:
        with pytest.raises(InputError, match=r"\['/left/imu', '/right/imu'\].*--imu-topic"):
            src.accelerometer()
    chosen = McapSource(
        rgbd_log(tmp_path / "c.mcap", extra=two), Config(), TopicOptions(imu_topic="/right/imu")
    )
    with chosen as src:
        assert src.accelerometer() is not None
    with pytest.raises(InputError, match=r"imu topic '/imu' is not in the log"):
        McapSource(rgbd_log(tmp_path / "d.mcap"), Config(), TopicOptions(imu_topic="/imu")).open()


# --- bad input ------------------------------------------------------------------------


def test_truncated_mcap_is_read_by_scanning_or_fails_cleanly(tmp_path: Path) -> None:
    log = rgbd_log(tmp_path / "full.mcap", n=12, chunk_size=2048)
    full = read_all(log)
    data = log.read_bytes()
    cuts = sorted(
        {
            0,
            3,
            8,
            9,
            40,
            200,
            len(data) // 3,
            len(data) // 2,
            2 * len(data) // 3,
            len(data) - 200,
            len(data) - 30,
            len(data) - 9,
            len(data) - 1,
        }
    )
    read_some = 0
    for cut in cuts:
        part = tmp_path / f"cut_{cut}.mcap"
        part.write_bytes(data[:cut])
        try:
            with McapSource(part, Config()) as src:
                frames = list(src.frames())
                assert any("truncated" in n or "no summary" in n for n in src.notes)
        except InputError as exc:
            message = str(exc)
            assert str(part) in message and "\n" not in message
            continue
        read_some += 1
        assert 0 < len(frames) <= len(full)
        for got, want in zip(frames, full, strict=False):
            assert got.stamp_ns == want.stamp_ns
            np.testing.assert_array_equal(got.bgr, want.bgr)
    assert read_some >= 3  # cuts after the first chunks keep the frames before them


def test_missing_topic_and_no_depth(tmp_path: Path) -> None:
    log = rgbd_log(tmp_path / "log.mcap")
    with pytest.raises(InputError, match="'/nope'"):
        McapSource(log, Config(), TopicOptions(rgb_topic="/nope")).open()
    only_colour = write_log(
        tmp_path / "c.mcap",
        [(RGB, "sensor_msgs/msg/Image", T0, image_msg(T0, scene(0)[0], "bgr8"))],
    )
    with pytest.raises(InputError, match="no depth topic"):
        McapSource(only_colour, Config()).open()


def test_unsupported_encoding_names_topic_and_encoding(tmp_path: Path) -> None:
    def colour(t: int, bgr: np.ndarray) -> Msg:
        msg = image_msg(t, bgr[:, :, 0], "mono8")
        msg["encoding"] = "bayer_rggb8"
        return RGB, "sensor_msgs/msg/Image", t, msg

    with pytest.raises(InputError) as err:
        McapSource(rgbd_log(tmp_path / "log.mcap", colour=colour), Config()).open()
    assert RGB in str(err.value) and "'bayer_rggb8'" in str(err.value)


def test_not_an_mcap_file(tmp_path: Path) -> None:
    bogus = tmp_path / "x.mcap"
    bogus.write_text("hello")
    with pytest.raises(InputError, match="not an MCAP file"):
        McapSource(bogus, Config()).open()
    with pytest.raises(InputError, match="cannot read"):
        McapSource(tmp_path / "missing.mcap", Config()).open()


def _write_raw_channel(
    path: Path, schema_encoding: str, schema_name: str, schema_text: bytes
) -> None:
    """A colour+depth log whose schemas are recorded with ``schema_encoding`` (e.g. IDL)."""
    with open(path, "wb") as fh:
        w = RawWriter(fh)
        w.start(profile="ros2")
        enc = serialize_dynamic("sensor_msgs/msg/Image", SCHEMAS["sensor_msgs/msg/Image"])
        sid = w.register_schema(schema_name, schema_encoding, schema_text)
        for topic in (RGB, DEPTH):
            cid = w.register_channel(topic, "cdr", sid)
            bgr, mm = scene(0)
            msg = image_msg(T0, bgr, "bgr8") if topic == RGB else image_msg(T0, mm, "16UC1")
            w.add_message(cid, T0, enc["sensor_msgs/msg/Image"](msg), T0)
        w.finish()  # type: ignore[no-untyped-call]


def test_idl_schema_of_a_standard_type_is_decoded(tmp_path: Path) -> None:
    log = tmp_path / "idl.mcap"
    _write_raw_channel(log, "ros2idl", "sensor_msgs/msg/Image", b"module sensor_msgs { };")
    (frame,) = read_all(log)
    np.testing.assert_array_equal(frame.bgr, scene(0)[0])
    odd = tmp_path / "odd.mcap"
    _write_raw_channel(odd, "ros2idl", "my_msgs/msg/Image", b"module my_msgs { };")
    with pytest.raises(InputError, match=r"has type .my_msgs/msg/Image"):
        McapSource(odd, Config(), TopicOptions(rgb_topic=RGB, depth_topic=DEPTH)).open()


def test_schema_texts_match_ros2_layout() -> None:
    """Our ros2msg texts encode the same CDR bytes as rosbags' ROS 2 Humble type store."""
    stores = pytest.importorskip("rosbags.typesys")
    typestore = stores.get_typestore(stores.Stores.ROS2_HUMBLE)
    from mcap_ros2._dynamic import generate_dynamic

    Time = typestore.types["builtin_interfaces/msg/Time"]
    Header = typestore.types["std_msgs/msg/Header"]
    Image = typestore.types["sensor_msgs/msg/Image"]
    msg = Image(
        header=Header(stamp=Time(sec=5, nanosec=7), frame_id="f"),
        height=1,
        width=2,
        encoding="mono8",
        is_bigendian=0,
        step=2,
        data=np.array([1, 2], np.uint8),
    )
    raw = bytes(typestore.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    decoded = generate_dynamic("sensor_msgs/msg/Image", SCHEMAS["sensor_msgs/msg/Image"])[
        "sensor_msgs/msg/Image"
    ](raw)
    assert (decoded.header.stamp.sec, decoded.width, decoded.encoding, bytes(decoded.data)) == (
        5,
        2,
        "mono8",
        b"\x01\x02",
    )
    for name, text in SCHEMAS.items():
        ours = [line.split()[1] for line in text.split("=" * 80)[0].splitlines() if line.strip()]
        theirs = [f[0] for f in typestore.fielddefs[name][1]]
        assert ours == theirs, name


# --- inspect ---------------------------------------------------------------------------


def test_inspect_lists_topics_and_choice(tmp_path: Path) -> None:
    gt = [
        ("/vrpn_mocap/a/pose", "geometry_msgs/msg/PoseStamped", T0, pose(T0, 0.0)),
        ("/vrpn_mocap/b/pose", "geometry_msgs/msg/PoseStamped", T0, pose(T0, 0.0)),
        ("/odom", "nav_msgs/msg/Odometry", T0, odom(T0, 0.0)),
    ]
    log = rgbd_log(tmp_path / "log.mcap", n=5, extra=gt)
    result = inspect_mcap(log)
    counts = {s.topic: s.count for s in result.topics}
    assert counts[RGB] == 5 and counts["/vrpn_mocap/a/pose"] == 1
    rgb = next(s for s in result.topics if s.topic == RGB)
    assert rgb.rate_hz == pytest.approx(1e9 / DT)
    assert result.selection.candidates["gt"] == ("/vrpn_mocap/a/pose", "/vrpn_mocap/b/pose")
    out = CliRunner().invoke(main, ["inspect", str(log)])
    assert out.exit_code == 0, out.output
    assert RGB in out.output and "preset RealSense ROS wrapper 4.x" in out.output
    assert "ambiguous: /vrpn_mocap/a/pose, /vrpn_mocap/b/pose" in out.output
    chosen = CliRunner().invoke(main, ["inspect", str(log), "--gt-topic", "/vrpn_mocap/b/pose"])
    assert "gt           /vrpn_mocap/b/pose  (explicit)" in chosen.output
    # the other pose topic is what an --estimate could name; the ground truth's is not
    listed = chosen.output.split("--estimate NAME=TOPIC could name:\n", 1)[1].splitlines()
    assert listed == ["  /odom               nav_msgs/msg/Odometry  (also the wheel odometry)",
                      "  /vrpn_mocap/a/pose  geometry_msgs/msg/PoseStamped"]  # fmt: skip
    # ambiguity is an error for a run
    with pytest.raises(InputError, match="choose one with --gt-topic"):
        McapSource(log, Config()).open()


def test_inspect_bad_input_exit_2_one_line(tmp_path: Path) -> None:
    log = rgbd_log(tmp_path / "log.mcap")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[:5])
    for args in (
        ["inspect", str(cut)],
        ["inspect", str(tmp_path / "none.mcap")],
        ["inspect", str(log), "--rgb-topic", "/nope"],
    ):
        out = CliRunner().invoke(main, args)
        assert out.exit_code == 2, out.output
        lines = out.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("vo-eval: error: ")
        assert "Traceback" not in out.output
    truncated = tmp_path / "half.mcap"
    truncated.write_bytes(log.read_bytes()[: len(log.read_bytes()) - 50])
    out = CliRunner().invoke(main, ["inspect", str(truncated)])
    assert out.exit_code == 0 and "no index: scanned" in out.output and "note:" in out.output


def test_inspect_says_when_no_estimate_topic_is_there_and_frames_need_a_tf_topic(
    tmp_path: Path,
) -> None:
    """With the ground truth the only pose topic, inspect says an --estimate could name
    none; ':parent->child' on a pose topic (frames pick a TF transform only) is refused,
    not ignored."""
    gt = [("/vrpn_mocap/a/pose", "geometry_msgs/msg/PoseStamped", T0, pose(T0, 0.0)),
          ("/vrpn_mocap/a/pose", "geometry_msgs/msg/PoseStamped", T0 + DT, pose(T0 + DT, 0.1))]
    log = rgbd_log(tmp_path / "log.mcap", n=3, extra=gt)
    out = CliRunner().invoke(main, ["inspect", str(log)])
    assert out.exit_code == 0, out.output
    assert "--estimate NAME=TOPIC could name: none (no pose topic besides the ground" in out.output
    extra = [*gt, ("/slam/pose", "geometry_msgs/msg/PoseStamped", T0, pose(T0, 0.0))]
    log = rgbd_log(tmp_path / "two.mcap", n=3, extra=extra)
    opts = TopicOptions(gt_topic="/vrpn_mocap/a/pose",
                        estimate_topics=(("/slam/pose", "map", "base"),))  # fmt: skip
    with pytest.raises(InputError, match=r"estimate topic '/slam/pose' has type "
                       r"'geometry_msgs/msg/PoseStamped': ':map->base' picks a transform of a "
                       r"TF topic only"):  # fmt: skip
        McapSource(log, Config(), opts).open()


def test_a_camera_info_that_changes_mid_log_stops_the_trial(tmp_path: Path) -> None:
    """One camera model holds for a trial: later CameraInfos of the same intrinsics (another
    stamp, frame id or ROI) are fine; one with another K is refused, naming it (only the
    first was read: the frames after it were run with the first model)."""
    same = [camera_info_msg(T0 + i * DT) for i in range(3)]
    same[1]["header"]["frame_id"] = "a_much_longer_camera_frame"  # shifts the CDR padding
    same[2]["roi"]["width"] = 4
    infos = [(INFO, "sensor_msgs/msg/CameraInfo", m["header"]["stamp"]["sec"] * 10**9
              + m["header"]["stamp"]["nanosec"], m) for m in same]
    with McapSource(rgbd_log(tmp_path / "same.mcap", extra=infos), Config()) as src:
        assert src.camera() is not None and src.camera().fx == 500.0  # type: ignore[union-attr]
    changed = camera_info_msg(T0 + 2 * DT, fx=510.0)
    log = rgbd_log(tmp_path / "changed.mcap",
                   extra=[*infos[:2], (INFO, "sensor_msgs/msg/CameraInfo", T0 + 2 * DT, changed)])
    with pytest.raises(InputError) as err:
        McapSource(log, Config()).open()
    assert str(err.value).startswith(f"{log}: topic '{INFO}': CameraInfo 3 gives other "
                                     "intrinsics than the first (K (500.0, "), str(err.value)
    assert "→ (510.0, " in str(err.value) and "\n" not in str(err.value)


def test_camera_infos_decode_only_what_differs_after_the_header() -> None:
    """The bytes after a header (ROS 1: seq, stamp, frame id) decide whether a CameraInfo
    is decoded again; a change of stamp or frame id alone is not."""
    def payload(seq: int, frame: bytes, body: bytes) -> bytes:
        return struct.pack("<IIII", seq, 100 + seq, 0, len(frame)) + frame + body

    decoded: list[bytes] = []
    bodies = {b"A": 500.0, b"B": 500.0, b"C": 510.0}

    def decode(data: bytes) -> Any:
        decoded.append(data[-1:])
        fx = bodies[data[-1:]]
        return SimpleNamespace(width=W, height=H, K=[fx, 0, 8.0, 0, 501.0, 6.0, 0, 0, 1],
                               distortion_model="plumb_bob", D=[0.0] * 5)

    infos = CameraInfos("bag: topic '/info'")
    for seq, frame, body in [(1, b"cam", b"A"), (2, b"camera", b"A"), (3, b"cam", b"B"),
                             (4, b"cam", b"B")]:
        infos.add(payload(seq, frame, body), "ros1", decode)
    assert decoded == [b"A", b"B"]  # the first, and the one whose body changed (same K)
    with pytest.raises(InputError, match=r"CameraInfo 5 gives other intrinsics .*K \(500.0"):
        infos.add(payload(5, b"cam", b"C"), "ros1", decode)
