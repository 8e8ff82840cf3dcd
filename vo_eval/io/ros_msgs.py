"""ROS 2 message definitions (``ros2msg`` text) of the types vo-eval reads and writes.

Each text is the concatenated form rosbag2 stores in an MCAP schema record: the
top-level definition, then every nested type after a ``===`` line and ``MSG:``.
They are used to write MCAP files and to decode logs whose schema the ROS 2
decoder cannot parse (IDL), since the CDR layout of a standard type does not
depend on how its schema was written down.
"""

from __future__ import annotations

# What `vo-eval convert` writes: depth as Image (16UC1 mm, 32FC1 m) or compressedDepth,
# colour as a CompressedImage in this codec.
DEPTH_FORMATS = ("16UC1", "32FC1", "compressedDepth")
COLOUR_FORMATS = ("png", "jpeg")
# The metadata record vo-eval writes into an MCAP it converts, and its key saying that the
# source was cut (its value: the source's truncation note): read back as a truncation.
METADATA_NAME = "vo-eval"
CUT_SOURCE_KEY = "source_truncated"

_SEP = "=" * 80

_TIME = """int32 sec
uint32 nanosec"""

_HEADER = """builtin_interfaces/Time stamp
string frame_id"""

_POINT = """float64 x
float64 y
float64 z"""

_QUATERNION = """float64 x 0
float64 y 0
float64 z 0
float64 w 1"""

_POSE = """Point position
Quaternion orientation"""

_TRANSFORM = """Vector3 translation
Quaternion rotation"""

_TRANSFORM_STAMPED = """std_msgs/Header header
string child_frame_id
Transform transform"""

_ROI = """uint32 x_offset
uint32 y_offset
uint32 height
uint32 width
bool do_rectify"""

_TWIST = """Vector3 linear
Vector3 angular"""


def _concat(top: str, *deps: tuple[str, str]) -> str:
    parts = [top]
    for name, text in deps:
        parts.append(f"{_SEP}\nMSG: {name}\n{text}")
    return "\n".join(parts) + "\n"


_DEP_HEADER = (("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME))

IMAGE = _concat(
    """std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data""",
    *_DEP_HEADER,
)

COMPRESSED_IMAGE = _concat(
    """std_msgs/Header header
string format
uint8[] data""",
    *_DEP_HEADER,
)

CAMERA_INFO = _concat(
    """std_msgs/Header header
uint32 height
uint32 width
string distortion_model
float64[] d
float64[9] k
float64[9] r
float64[12] p
uint32 binning_x
uint32 binning_y
RegionOfInterest roi""",
    *_DEP_HEADER,
    ("sensor_msgs/RegionOfInterest", _ROI),
)

POSE_STAMPED = _concat(
    """std_msgs/Header header
Pose pose""",
    *_DEP_HEADER,
    ("geometry_msgs/Pose", _POSE),
    ("geometry_msgs/Point", _POINT),
    ("geometry_msgs/Quaternion", _QUATERNION),
)

TRANSFORM_STAMPED = _concat(
    _TRANSFORM_STAMPED,
    *_DEP_HEADER,
    ("geometry_msgs/Transform", _TRANSFORM),
    ("geometry_msgs/Vector3", _POINT),
    ("geometry_msgs/Quaternion", _QUATERNION),
)

TF_MESSAGE = _concat(
    "geometry_msgs/TransformStamped[] transforms",
    ("geometry_msgs/TransformStamped", _TRANSFORM_STAMPED),
    *_DEP_HEADER,
    ("geometry_msgs/Transform", _TRANSFORM),
    ("geometry_msgs/Vector3", _POINT),
    ("geometry_msgs/Quaternion", _QUATERNION),
)

ODOMETRY = _concat(
    """std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist""",
    *_DEP_HEADER,
    ("geometry_msgs/PoseWithCovariance", "Pose pose\nfloat64[36] covariance"),
    ("geometry_msgs/Pose", _POSE),
    ("geometry_msgs/Point", _POINT),
    ("geometry_msgs/Quaternion", _QUATERNION),
    ("geometry_msgs/TwistWithCovariance", "Twist twist\nfloat64[36] covariance"),
    ("geometry_msgs/Twist", _TWIST),
    ("geometry_msgs/Vector3", _POINT),
)

POSE_WITH_COVARIANCE_STAMPED = _concat(
    "std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose",
    *_DEP_HEADER,
    ("geometry_msgs/PoseWithCovariance", "Pose pose\nfloat64[36] covariance"),
    ("geometry_msgs/Pose", _POSE),
    ("geometry_msgs/Point", _POINT),
    ("geometry_msgs/Quaternion", _QUATERNION),
)

IMU = _concat(
    """std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance""",
    *_DEP_HEADER,
    ("geometry_msgs/Quaternion", _QUATERNION),
    ("geometry_msgs/Vector3", _POINT),
)

PATH = _concat(
    """std_msgs/Header header
geometry_msgs/PoseStamped[] poses""",
    *_DEP_HEADER,
    ("geometry_msgs/PoseStamped", "std_msgs/Header header\nPose pose"),
    ("geometry_msgs/Pose", _POSE),
    ("geometry_msgs/Point", _POINT),
    ("geometry_msgs/Quaternion", _QUATERNION),
)

# Canonical ROS 2 type name → definition.
SCHEMAS: dict[str, str] = {
    "sensor_msgs/msg/Image": IMAGE,
    "sensor_msgs/msg/CompressedImage": COMPRESSED_IMAGE,
    "sensor_msgs/msg/CameraInfo": CAMERA_INFO,
    "geometry_msgs/msg/PoseStamped": POSE_STAMPED,
    "geometry_msgs/msg/TransformStamped": TRANSFORM_STAMPED,
    "tf2_msgs/msg/TFMessage": TF_MESSAGE,
    "nav_msgs/msg/Odometry": ODOMETRY,
    "geometry_msgs/msg/PoseWithCovarianceStamped": POSE_WITH_COVARIANCE_STAMPED,
    "sensor_msgs/msg/Imu": IMU,
    "nav_msgs/msg/Path": PATH,
}


def canonical_type(name: str) -> str:
    """``sensor_msgs/Image`` or ``sensor_msgs/msg/Image`` → ``sensor_msgs/msg/Image``."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()
