"""Which topics of a robot log hold the colour, depth, intrinsics, ground truth, odometry
and accelerometer.

Explicit :class:`TopicOptions` win; otherwise the common driver layouts (presets) are
tried, then detection by message type. A required role with several equally good
candidates is an error that lists them, never a guess.
"""

from __future__ import annotations

import posixpath
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from vo_eval.errors import InputError
from vo_eval.io.ros_msgs import canonical_type

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_WITH_COVARIANCE_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
ODOMETRY = "nav_msgs/msg/Odometry"
IMU = "sensor_msgs/msg/Imu"

# ROS 1 types that ROS 2 renamed, read as their ROS 2 counterpart (the same fields).
ROS1_RENAMED = {"tf/msg/tfMessage": TF_MESSAGE}

IMAGE_TYPES = frozenset({IMAGE, COMPRESSED_IMAGE})
POSE_TYPES = frozenset({POSE_STAMPED, TRANSFORM_STAMPED, TF_MESSAGE, ODOMETRY})
# What an --estimate NAME=TOPIC may name.
ESTIMATE_TYPES = POSE_TYPES | {POSE_WITH_COVARIANCE_STAMPED}

ROLES = ("rgb", "depth", "camera_info", "gt", "odom", "imu")
_ALLOWED: dict[str, frozenset[str]] = {
    "rgb": IMAGE_TYPES,
    "depth": IMAGE_TYPES,
    "camera_info": frozenset({CAMERA_INFO}),
    "gt": POSE_TYPES,
    "odom": frozenset({ODOMETRY}),
    "imu": frozenset({IMU}),
}
# Role → the TopicOptions field (and CLI flag) that names its topic.
ROLE_OPTION = {
    "rgb": "rgb_topic",
    "depth": "depth_topic",
    "camera_info": "camera_info_topic",
    "gt": "gt_topic",
    "odom": "odom_topic",
    "imu": "imu_topic",
}


@dataclass(frozen=True)
class TopicOptions:
    """What the user asked for; ``None`` means "detect".

    Attributes:
        rgb_topic, depth_topic, camera_info_topic, gt_topic, odom_topic: topic names.
        imu_topic: a ``sensor_msgs/Imu`` topic whose ``linear_acceleration`` levels the
            camera (``camera.extrinsic.level_from_accelerometer``); see
            :meth:`vo_eval.io.ros.source.RosLogSource.accelerometer` for its frame.
        gt_child_frame, gt_parent_frame: the TF frames of the tracked body and of the
            mocap world, for a ``tf2_msgs/TFMessage`` (``tf/tfMessage``) or
            ``TransformStamped`` topic.
        use_log_time: stamp messages with the log (record) time instead of
            ``header.stamp``.
        gt_is_odometry: accept ``nav_msgs/Odometry`` as ground truth when detecting.
        estimate_topics: ``(topic, tf_parent, tf_child)`` of each ``--estimate NAME=TOPIC``
            (frames None but for a TF topic); these topics, TF ones apart, are left out
            of the detection of the ground truth and the wheel odometry.
    """

    rgb_topic: str | None = None
    depth_topic: str | None = None
    camera_info_topic: str | None = None
    gt_topic: str | None = None
    odom_topic: str | None = None
    imu_topic: str | None = None
    gt_child_frame: str | None = None
    gt_parent_frame: str | None = None
    use_log_time: bool = False
    gt_is_odometry: bool = False
    estimate_topics: tuple[tuple[str, str | None, str | None], ...] = ()


@dataclass(frozen=True)
class CameraPreset:
    """A driver's topic layout; each tuple lists candidates in order of preference."""

    name: str
    rgb: tuple[str, ...]
    depth: tuple[str, ...]
    camera_info: str


def _realsense(prefix: str, name: str) -> CameraPreset:
    color = f"{prefix}/color/image_raw"
    depth = f"{prefix}/aligned_depth_to_color/image_raw"
    return CameraPreset(
        name,
        (color, f"{color}/compressed"),
        (depth, f"{depth}/compressedDepth"),
        f"{prefix}/color/camera_info",
    )


def _with_codecs(topics: tuple[str, ...], suffix: str) -> tuple[str, ...]:
    return topics + tuple(f"{t}/{suffix}" for t in topics)


CAMERA_PRESETS: tuple[CameraPreset, ...] = (
    _realsense("/camera", "RealSense ROS wrapper 3.x"),
    _realsense("/camera/camera", "RealSense ROS wrapper 4.x"),
    CameraPreset(
        "OpenNI/Kinect",
        _with_codecs(
            ("/camera/rgb/image_color", "/camera/rgb/image_rect_color", "/camera/rgb/image_raw"),
            "compressed",
        ),
        _with_codecs(
            (
                "/camera/depth_registered/image_raw",
                "/camera/depth_registered/image",
                "/camera/depth/image",
                "/camera/depth/image_raw",
            ),
            "compressedDepth",
        ),
        "/camera/rgb/camera_info",
    ),
)

@dataclass(frozen=True)
class TfPreset:
    """Ground truth as one transform on a TF topic, in a layout recognised by its topics.

    Attributes:
        name: the layout.
        topic: the TF topic.
        parent, child: the mocap world and the tracked body.
        requires: topics the layout has (besides ``topic``).
    """

    name: str
    topic: str
    parent: str
    child: str
    requires: tuple[str, ...]


# TUM RGB-D's own bags: the Kinect's mocap pose on /tf (/world → /kinect), among the camera
# driver's own frames (/openni_camera, /openni_rgb_frame, ...).
TF_PRESETS: tuple[TfPreset, ...] = (
    TfPreset("TUM RGB-D", "/tf", "world", "kinect",
             ("/camera/rgb/image_color", "/camera/depth/image")),
)  # fmt: skip

# Motion-capture drivers publishing geometry_msgs/PoseStamped per rigid body.
MOCAP_PRESETS: tuple[tuple[str, re.Pattern[str]], ...] = (
    ("vrpn_mocap", re.compile(r"^/vrpn_mocap/[^/]+/pose$")),
    ("mocap_optitrack", re.compile(r"^/[^/]+/pose$")),
)

# Accelerometer topics of the drivers, in order of preference within a driver: the raw
# accelerometer samples before the combined IMU topic (which may resample them to the
# gyroscope's rate). TUM's own bags publish the Kinect accelerometer on /imu.
IMU_PRESETS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("RealSense ROS wrapper 3.x", ("/camera/accel/sample", "/camera/imu")),
    ("RealSense ROS wrapper 4.x", ("/camera/camera/accel/sample", "/camera/camera/imu")),
    ("TUM/OpenNI", ("/imu",)),
)

_NOT_ACCEL = re.compile(r"gyro", re.IGNORECASE)
_NOT_COLOUR = re.compile(r"depth|infra|disparity|confidence", re.IGNORECASE)


@dataclass(frozen=True)
class TopicSelection:
    """The topics a run would use, and why.

    Attributes:
        topics: role → topic or ``None`` (roles: rgb, depth, camera_info, gt, odom, imu).
        how: role → a short reason ("explicit", "preset RealSense 4.x", "by type", ...).
        candidates: role → the topics it could not choose between.
        types: topic → canonical message type, for every topic in the log (ROS 1 types
            that ROS 2 renamed under their ROS 2 name, :data:`ROS1_RENAMED`).
        gt_frames: the (parent, child) TF frames a preset chose for the ground truth
            (``None`` each: whatever the options say).
    """

    topics: Mapping[str, str | None]
    how: Mapping[str, str]
    candidates: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    types: Mapping[str, str] = field(default_factory=dict)
    gt_frames: tuple[str | None, str | None] = (None, None)

    def get(self, role: str) -> str | None:
        return self.topics.get(role)

    def require(self, role: str, source: str) -> str:
        """The topic for ``role``, or :class:`InputError` saying how to pick one."""
        topic = self.topics.get(role)
        if topic is not None:
            return topic
        flag = "--" + ROLE_OPTION[role].replace("_", "-")
        found = self.candidates.get(role, ())
        if found:
            why = f" ({self.how[role]})" if role in self.how else ""
            raise InputError(
                f"{source}: several candidate {role} topics {list(found)!r}{why}; "
                f"choose one with {flag}"
            )
        raise InputError(f"{source}: no {role} topic found ({self.how.get(role, '')}); use {flag}")


_ROLE_WORDS = {"rgb": "colour", "depth": "depth", "gt": "ground-truth"}


def check_several_types(
    several: Mapping[str, Sequence[str]], sel: TopicSelection, source: str
) -> tuple[list[str], str]:
    """Notes on the topics that carry several message types (no role reads such a topic;
    the type detection leaves them out), and the ground-truth problem they make: a pose
    topic of several types when no ground-truth topic was found (most likely it was that
    one; raised only if the run asks the log for its ground truth, not with a ground-truth
    file), else "".

    Raises:
        InputError: such a topic holds an image type while the colour or depth topic
            was not found.
    """
    notes, gt_problem = [], ""
    for topic, kinds in several.items():
        roles = [r for r in ("rgb", "depth", "gt") if sel.get(r) is None and any(
            message_kind(k) in _ALLOWED[r] for k in kinds)]
        notes.append(f"topic {topic!r} carries several message types {list(kinds)!r}: not read")
        if not roles:
            continue
        flag = "--" + ROLE_OPTION[roles[0]].replace("_", "-")
        problem = (
            f"{source}: topic {topic!r} carries several message types {list(kinds)!r}, so it "
            f"cannot be the {_ROLE_WORDS[roles[0]]} topic; record them on separate topics or "
            f"name another with {flag}"
        )
        if roles[0] != "gt":
            raise InputError(problem)
        gt_problem = gt_problem or problem
    return notes, gt_problem


def _strip_codec(topic: str) -> str:
    for suffix in ("/compressedDepth", "/compressed"):
        if topic.endswith(suffix):
            return topic[: -len(suffix)]
    return topic


def _collapse(candidates: list[str]) -> list[str]:
    """Drop ``X/compressed`` and ``X/compressedDepth`` when ``X`` itself is a candidate."""
    present = set(candidates)
    return [t for t in candidates if t == _strip_codec(t) or _strip_codec(t) not in present]


def _reason(label: str, chosen: str | None, found: list[str]) -> str:
    if chosen is not None:
        return label
    return f"{label}: none found" if not found else f"{label}: {len(found)} candidates"


def _one_of(
    found: list[str], prefer: re.Pattern[str] | None = None
) -> tuple[str | None, list[str]]:
    """Pick the only candidate, or the only preferred one; else report all of them."""
    if len(found) == 1:
        return found[0], []
    if prefer is not None:
        preferred = [t for t in found if prefer.search(t)]
        if len(preferred) == 1:
            return preferred[0], []
    return None, found


def message_kind(type_name: str) -> str:
    """The canonical ROS 2 name of a message type, ROS 1 renames mapped (:data:`ROS1_RENAMED`)."""
    name = canonical_type(type_name)
    return ROS1_RENAMED.get(name, name)


def select_topics(types: Mapping[str, str], options: TopicOptions, source: str) -> TopicSelection:
    """Choose the topic for each role.

    Args:
        types: topic → message type (any spelling, ``pkg/Type`` or ``pkg/msg/Type``).
        options: the explicit choices.
        source: the log's name, for messages.

    Raises:
        InputError: an explicit topic is missing or of the wrong type.
    """
    types = {t: message_kind(v) for t, v in types.items()}
    topics: dict[str, str | None] = dict.fromkeys(ROLES)
    how: dict[str, str] = {}
    candidates: dict[str, tuple[str, ...]] = {}

    for role in ROLES:
        topic = getattr(options, ROLE_OPTION[role])
        if topic is None:
            continue
        if topic not in types:
            near = sorted(t for t, v in types.items() if v in _ALLOWED[role])
            raise InputError(
                f"{source}: {role} topic {topic!r} is not in the log "
                f"(topics of a suitable type: {near!r})"
            )
        if types[topic] not in _ALLOWED[role]:
            raise InputError(
                f"{source}: {role} topic {topic!r} has type {types[topic]!r}, expected one of "
                f"{sorted(_ALLOWED[role])!r}"
            )
        topics[role] = topic
        how[role] = "explicit"

    images = sorted(t for t, v in types.items() if v in IMAGE_TYPES)
    if topics["rgb"] is None or topics["depth"] is None:
        matched = [
            p
            for p in CAMERA_PRESETS
            if any(t in types for t in p.rgb) and any(t in types for t in p.depth)
        ]
        if len(matched) == 1:
            preset = matched[0]
            for role, names in (("rgb", preset.rgb), ("depth", preset.depth)):
                if topics[role] is None:
                    topics[role] = next(t for t in names if t in types)
                    how[role] = f"preset {preset.name}"
        elif len(matched) > 1:
            for role, attr in (("rgb", "rgb"), ("depth", "depth")):
                if topics[role] is None:
                    found = [next(t for t in getattr(p, attr) if t in types) for p in matched]
                    candidates[role] = tuple(found)
                    how[role] = "several driver presets match: " + ", ".join(
                        p.name for p in matched
                    )
    if topics["rgb"] is None and "rgb" not in candidates:
        found = _collapse([t for t in images if not _NOT_COLOUR.search(t)])
        topics["rgb"], rest = _one_of(found)
        how["rgb"] = _reason("by type", topics["rgb"], found)
        candidates.update({"rgb": tuple(rest)} if rest else {})
    if topics["depth"] is None and "depth" not in candidates:
        found = _collapse([t for t in images if re.search("depth", t, re.IGNORECASE)])
        topics["depth"], rest = _one_of(found, re.compile("aligned|registered"))
        how["depth"] = _reason("by type", topics["depth"], found)
        candidates.update({"depth": tuple(rest)} if rest else {})

    if topics["camera_info"] is None:
        rgb = topics["rgb"]
        sibling = posixpath.join(posixpath.dirname(_strip_codec(rgb)), "camera_info") if rgb else ""
        if types.get(sibling) == CAMERA_INFO:
            topics["camera_info"] = sibling
            how["camera_info"] = "beside the colour topic"
        else:
            how["camera_info"] = "none beside the colour topic: intrinsics from the config"

    # An estimate's own topic is neither the ground truth nor the wheel odometry (a TF
    # topic carries other transforms too: the frames tell them apart).
    estimates = {t for t, _, _ in options.estimate_topics if types.get(t) != TF_MESSAGE}
    detectable = {t: v for t, v in types.items() if t not in estimates}
    gt_frames: tuple[str | None, str | None] = (None, None)
    if topics["gt"] is None:
        gt_frames = _select_gt(detectable, options, topics, how, candidates)
    elif options.gt_child_frame is None and (layout := _tf_preset(types)) is not None and (
        topics["gt"] == layout.topic
    ):
        gt_frames = (options.gt_parent_frame or layout.parent, layout.child)
        how["gt"] = f"explicit, {layout.name} layout ({gt_frames[0]} -> {layout.child})"

    if topics["odom"] is None:
        found = sorted(t for t, v in detectable.items() if v == ODOMETRY and t != topics["gt"])
        if "/odom" in found:
            found = ["/odom"]
        topics["odom"], rest = _one_of(found)
        how["odom"] = _reason("by type", topics["odom"], found)
        candidates.update({"odom": tuple(rest)} if rest else {})

    if topics["imu"] is None:
        _select_imu(types, topics, how, candidates)

    return TopicSelection(topics, how, candidates, types, gt_frames)


def _select_imu(
    types: Mapping[str, str],
    topics: dict[str, str | None],
    how: dict[str, str],
    candidates: dict[str, tuple[str, ...]],
) -> None:
    matched = [
        (name, next(t for t in names if types.get(t) == IMU))
        for name, names in IMU_PRESETS
        if any(types.get(t) == IMU for t in names)
    ]
    if len(matched) == 1:
        topics["imu"] = matched[0][1]
        how["imu"] = f"preset {matched[0][0]}"
        return
    if matched:
        candidates["imu"] = tuple(t for _, t in matched)
        how["imu"] = "several driver presets match: " + ", ".join(n for n, _ in matched)
        return
    found = sorted(t for t, v in types.items() if v == IMU and not _NOT_ACCEL.search(t))
    topics["imu"], rest = _one_of(found)
    how["imu"] = _reason("by type", topics["imu"], found)
    if rest:
        candidates["imu"] = tuple(rest)


def _select_gt(
    types: Mapping[str, str],
    options: TopicOptions,
    topics: dict[str, str | None],
    how: dict[str, str],
    candidates: dict[str, tuple[str, ...]],
) -> tuple[str | None, str | None]:
    """Choose the ground-truth topic; returns the (parent, child) TF frames a preset chose."""
    if options.gt_child_frame is not None:
        found = sorted(t for t, v in types.items() if v == TF_MESSAGE and t != "/tf_static")
        if "/tf" in found:
            found = ["/tf"]
        label = "TF (gt_child_frame given)"
    elif options.gt_is_odometry:
        found = sorted(t for t, v in types.items() if v == ODOMETRY)
        label = "by type (odometry as ground truth)"
    else:
        # A driver's own topic layout first (vrpn_mocap's), then TUM's /tf layout, then a
        # generic /<body>/pose; TUM's layout and a generic pose together are not guessed
        # between: a SLAM's /<name>/pose is a generic pose too.
        tf_preset = _tf_preset(types)
        found, label = [], "by type"
        for name, pattern in MOCAP_PRESETS:
            found = sorted(t for t, v in types.items() if v == POSE_STAMPED and pattern.match(t))
            if found:
                label = f"preset {name}"
                break
        if found and tf_preset is not None and label != f"preset {MOCAP_PRESETS[0][0]}":
            candidates["gt"] = (tf_preset.topic, *found)
            how["gt"] = (
                f"the {tf_preset.name} layout ({tf_preset.topic} {tf_preset.parent} -> "
                f"{tf_preset.child}) and {label.removeprefix('preset ')} poses both match"
            )
            return None, None
        if not found and tf_preset is not None:
            topics["gt"] = tf_preset.topic
            parent = options.gt_parent_frame or tf_preset.parent
            how["gt"] = f"preset {tf_preset.name} ({parent} -> {tf_preset.child})"
            return parent, tf_preset.child
        if not found:
            found = sorted(t for t, v in types.items() if v in {POSE_STAMPED, TRANSFORM_STAMPED})
    topics["gt"], rest = _one_of(found)
    how["gt"] = _reason(label, topics["gt"], found)
    if rest:
        candidates["gt"] = tuple(rest)
    return None, None


def _tf_preset(types: Mapping[str, str]) -> TfPreset | None:
    """The TF layout (:data:`TF_PRESETS`) whose topics the log has, if any."""
    for preset in TF_PRESETS:
        if types.get(preset.topic) == TF_MESSAGE and all(t in types for t in preset.requires):
            return preset
    return None
