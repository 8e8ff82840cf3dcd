"""Configuration: TOML files validated into one frozen :class:`Config`.

Precedence, lowest first: the defaults below, a ``vo-eval.toml`` inside the
dataset folder, the ``--config`` files in order, a ``--sensor`` file, then
``--set section.key=value`` overrides. Every value is validated on load; an
invalid one raises :class:`ConfigError` naming the key and the value. A key that
was renamed (:data:`RENAMED_KEYS`) is still read under its old name, with a one-line
warning on stderr.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import sys
import tomllib
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vo_eval.errors import ConfigError
from vo_eval.paths import open_input, present


class Detector(enum.StrEnum):
    """Feature detectors available in opencv-python-headless."""

    GFTT = "gftt"
    FAST = "fast"
    ORB = "orb"
    SIFT = "sift"


class PriorKind(enum.StrEnum):
    """Where the per-frame motion prior (L̂, θ̂) comes from."""

    CONSTANT_VELOCITY = "constant_velocity"
    GROUND_TRUTH = "ground_truth"  # truth perturbed inside the prior box: the paper's setting
    ZERO = "zero"
    WHEEL_ODOMETRY = "wheel_odometry"


class Correspondence(enum.StrEnum):
    """How a previous frame's feature finds itself in the current frame (Section IV-C)."""

    # Pyramidal Lucas–Kanade from the previous frame's features into the current image,
    # started at the E18 prediction, depth at both ends from a local inverse-depth plane;
    # the E22 region is the gate. Sub-pixel: both ends are the same surface point.
    TRACKED = "tracked"
    # The paper: features detected anew in every frame, matched in 3-D (nearest in E22).
    REDETECT = "redetect"


class Weighting(enum.StrEnum):
    """How the per-match solutions of one frame are combined (Section VI)."""

    UNWEIGHTED = "unweighted"
    ERROR_WEIGHTED = "error_weighted"  # E44/E45
    INVERSE_VARIANCE = "inverse_variance"  # w = 1/d², a third scheme beside the paper's two


class Vertical(enum.StrEnum):
    """Which ground-truth world axis is vertical."""

    AUTO = "auto"
    X = "x"
    Y = "y"
    Z = "z"


class Smoothing(enum.StrEnum):
    """Ground-truth smoothing before differencing."""

    SAVGOL = "savgol"  # local quadratic polynomial, zero phase
    NONE = "none"


@dataclass(frozen=True)
class ExtrinsicConfig:
    """Camera pose relative to the level base frame on the axle midpoint.

    The base frame uses the camera optical axes convention (x right, y down,
    z forward) but is level. ``p_base = R(pitch, roll) @ p_cam + offset_m``.
    """

    pitch_rad: float = 0.0  # rotation about the camera x axis; positive tilts the view down
    roll_rad: float = 0.0  # rotation about the camera z axis
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    level_from_accelerometer: bool = False


@dataclass(frozen=True)
class CameraConfig:
    """Pinhole intrinsics (px) and OpenCV distortion (k1 k2 p1 p2 k3) of the colour camera."""

    fx: float = 517.3
    fy: float = 516.5
    cx: float = 318.6
    cy: float = 255.3
    distortion: tuple[float, ...] = (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
    depth_scale: float = 5000.0  # raw depth units per metre (TUM: 5000, ROS 16UC1: 1000)
    extrinsic: ExtrinsicConfig = field(default_factory=ExtrinsicConfig)


@dataclass(frozen=True)
class SensorConfig:
    """Sensor error model of Section III (E1, E2, E5, E6), in SI units.

    E1 ``Qz = quantization_coeff * z²`` with z in m (the paper's 1.4e-5 /cm is 1.4e-3 /m);
    E2 ``dz = depth_error_factor * Qz``. The calibration uncertainties are the
    paper's 3σ bounds in pixels.
    """

    quantization_coeff: float = 1.4e-3
    depth_error_factor: float = 4.0
    pixel_error_px: float = 1.0  # du = dv, feature localisation
    d_u0_px: float = 3.6
    d_v0_px: float = 4.5
    d_fx_px: float = 4.9
    d_fy_px: float = 7.7
    depth_min_m: float = 0.5
    depth_max_m: float = 5.0
    # Add the depth a pixel-localisation error moves on a sloped surface,
    # |∂z/∂u| du + |∂z/∂v| dv (local depth gradient), to E2's dz; false = the paper.
    slope_term: bool = False
    source: str = "default"  # where these numbers came from, shown in reports


@dataclass(frozen=True)
class FeatureConfig:
    """Feature detection on the colour image.

    GFTT is the default, chosen by measurement (README, "Default detector"): on the
    simulated planar trials (oval, slalom, straight) it gives the lowest ATE and RPE of
    the error-weighted VO; on the real handheld recordings FAST and ORB do better, but
    those trials break the planar model and test robustness, which GFTT also passes.
    """

    detector: Detector = Detector.GFTT
    max_features: int = 400
    quality_level: float = 0.01  # GFTT
    min_distance_px: float = 7.0  # GFTT
    fast_threshold: int = 20
    undistort: bool = True
    # cv2.cornerSubPix on the detected corners: doubles the VO-stage time and changed
    # neither real recording's ATE (benchmarks/vo_speed.py, tum_fr1_*), so off by default.
    subpixel: bool = False
    # Bilinear depth between 4 pixels that agree within this fraction, else the nearest
    # pixel; 0 = always the nearest pixel. Re-detection only (tracking fits a plane).
    depth_edge_rel: float = 0.02
    # Tracked correspondences (matching.correspondence = "tracked"): the Lucas–Kanade
    # window and pyramid levels above full resolution, and the window of the local
    # inverse-depth plane that gives the depth at a sub-pixel position (odd, px).
    track_window_px: int = 13
    track_levels: int = 2
    # Gaussian σ (px) of the grey images Lucas–Kanade compares: bilinear interpolation of
    # an image with detail at the pixel scale biases sub-pixel shifts toward whole pixels
    # ("pixel locking"); a band-limited image interpolates almost exactly.
    track_smoothing_px: float = 1.0
    plane_window_px: int = 7


@dataclass(frozen=True)
class MatchingConfig:
    """Prior error box (E19) and matching region (E22)."""

    k_b: float = 1.4
    delta_max_m: float = 0.008  # |δ| ≤ δ_max, distance error of the prior
    alpha_max_rad: float = 0.03  # |α| ≤ α_max, heading error of the prior
    # Tracked (sub-pixel, the default, chosen by measurement: README) or the paper's
    # re-detection in every frame.
    correspondence: Correspondence = Correspondence.TRACKED
    # A frame left with under a quarter of the recent frames' usual matches (at least
    # prior.min_matches) is matched again with the prior's heading moved by ±2 α_max,
    # ±4 α_max, … (this many steps each way; 0: off); the most-matched try is kept if it
    # has half the usual count: the box slides onto a motion the prior missed (a turn's
    # onset at a low frame rate).
    prior_search_steps: int = 3
    # With re-detection, a frame whose matches' median motion lies outside the box around
    # its prior is matched again around that median while more of the solutions agree
    # within the box, at most this many times (0, the default: off). The box then follows
    # a sudden start or stop the prior missed, but in fast turns it follows wrong matches
    # (README).
    prior_recentre_steps: int = 0


@dataclass(frozen=True)
class PriorConfig:
    """Motion prior selection."""

    kind: PriorKind = PriorKind.CONSTANT_VELOCITY
    seed: int = 0
    # Constant velocity (also the stand-in where a step source has a gap): total motion
    # over total time of the last window_frames frames with at least min_matches
    # matches, each frame's motion the median of its per-match solutions.
    window_frames: int = 1
    min_matches: int = 10


@dataclass(frozen=True)
class AssociationConfig:
    """Colour–depth association (TUM: nearest stamp)."""

    max_dt_s: float = 0.02


@dataclass(frozen=True)
class EvaluationConfig:
    """Ground-truth processing and the trial metrics (SPEC, evaluation section)."""

    vertical: Vertical = Vertical.AUTO
    max_gap_s: float = 0.05
    smoothing: Smoothing = Smoothing.SAVGOL
    smoothing_window_s: float = 0.15
    min_distance_m: float = 0.1
    min_heading_rad: float = 0.2
    # A distance (heading) percentage needs S_gt(n) (Ψ_gt(n)) at least this many times the
    # path the mocap noise alone gives after smoothing (gt_distance_noise_m); 0 = off.
    noise_factor: float = 10.0
    rpe_delta_s: float = 1.0
    planar_max_out_of_plane_m: float = 0.05
    planar_max_tilt_deg: float = 5.0
    time_offset_s: float = 0.0  # added to ground-truth stamps
    # Also add the offset estimated by aligning the VO and mocap yaw rates (it is always
    # estimated and written to run.json; this applies it when it is reliable). Formerly
    # ``estimate_time_offset`` (still read, see RENAMED_KEYS).
    apply_time_offset: bool = False
    # Body-frame axis of the ground-truth body that points forward (the VO heading):
    # (0, 0, 1) for a camera-optical-frame pose such as TUM's, (1, 0, 0) for a ROS
    # base_link. All zeros: the body axis most perpendicular to the vertical, which
    # gives the right heading *changes* but may offset absolute-heading metrics (RPE).
    gt_forward_axis: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Ground truth from a separate file instead of the log's: a TUM trajectory (.txt)
    # or a mocap CSV (generic time,x,y,z,qx,qy,qz,qw or an OptiTrack Motive export,
    # whose rigid body is gt_body). Empty: the log's own ground truth.
    gt_file: str = ""
    gt_body: str = ""
    # A summary row for the trial's wheel odometry (odometry.txt, an Odometry topic) beside
    # the paper's methods, whatever the prior; a trial without wheel odometry has none.
    wheel_odometry_row: bool = True
    # Wheel odometry and --estimate trajectories are interpolated at the frame stamps; a
    # frame whose two neighbouring samples are farther apart than this is not covered.
    estimate_max_gap_s: float = 0.5


@dataclass(frozen=True)
class InputConfig:
    """Limits on what the readers accept from a dataset or log."""

    # An image whose header claims more pixels is refused before it is decoded (a log's
    # CameraInfo size, when it has one, is the limit instead). 2^24: 4096 x 4096.
    max_image_pixels: int = 1 << 24
    # rgb.txt / depth.txt entries that are absolute or climb out of the dataset folder
    # with '..' are refused unless this is set (symlinks inside the folder are followed).
    allow_paths_outside: bool = False
    # A JPEG that libjpeg decodes only with a warning (damaged scan data: the rest of the
    # image grey; or bytes after the last block, as some webcams pad their frames) is
    # refused unless this is set; then it is used as decoded.
    accept_damaged_jpeg: bool = False
    # Frames decode on this many threads while the VO runs (PNG/JPEG decoding releases
    # the GIL); `--jobs N` worker processes decode in their VO thread instead.
    decode_threads: int = 2
    # At most this many frames are held between the decoding and the VO (the one it
    # works on included; 1: no look-ahead): the memory bound (640 x 480: 2.1 MB a frame).
    prefetch_frames: int = 4


@dataclass(frozen=True)
class BaselinesConfig:
    """Other odometry run on the same frames as the VO, each a row beside the methods."""

    # cv2.Odometry RGB_DEPTH frame to frame (vo_eval.eval.baselines), method "opencv_rgbd".
    opencv_rgbd: bool = False


@dataclass(frozen=True)
class Config:
    """Everything one trial needs, validated."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    matching: MatchingConfig = field(default_factory=MatchingConfig)
    prior: PriorConfig = field(default_factory=PriorConfig)
    association: AssociationConfig = field(default_factory=AssociationConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    input: InputConfig = field(default_factory=InputConfig)
    baselines: BaselinesConfig = field(default_factory=BaselinesConfig)
    methods: tuple[Weighting, ...] = (
        Weighting.UNWEIGHTED,
        Weighting.ERROR_WEIGHTED,
        Weighting.INVERSE_VARIANCE,
    )


# A dataset folder's own config, read first (below every --config).
DATASET_CONFIG = "vo-eval.toml"

# The physical range of every numeric key, by dotted key (each element of an array):
# (low, high, low end excluded). A value outside is a ConfigError naming the key; nothing
# downstream has to survive 1e300 s offsets or a million-pixel feature spacing.
# tests/test_config.py checks that every int and float field has an entry.
_DAY_S = 86400.0
_RANGES: dict[str, tuple[float, float, bool]] = {
    "camera.fx": (1, 1e5, False),  # px: below 1 px there is no image (and fx² underflows)
    "camera.fy": (1, 1e5, False),
    "camera.cx": (0, 1e5, False),
    "camera.cy": (0, 1e5, False),
    "camera.distortion": (-1e4, 1e4, False),
    # raw units per m; below 1e-3 a uint16 reading is beyond 6.5e7 m (and float32 0 at
    # 1e-300, every depth inf)
    "camera.depth_scale": (1e-3, 1e6, False),
    "camera.extrinsic.pitch_rad": (-math.pi, math.pi, False),
    "camera.extrinsic.roll_rad": (-math.pi, math.pi, False),
    "camera.extrinsic.offset_m": (-100, 100, False),
    "sensor.quantization_coeff": (0, 1, True),  # /m
    "sensor.depth_error_factor": (0, 1e3, True),
    "sensor.pixel_error_px": (0, 1e4, False),
    "sensor.d_u0_px": (0, 1e4, False),
    "sensor.d_v0_px": (0, 1e4, False),
    "sensor.d_fx_px": (0, 1e4, False),
    "sensor.d_fy_px": (0, 1e4, False),
    "sensor.depth_min_m": (0, 1e3, False),
    "sensor.depth_max_m": (0, 1e3, True),
    "features.max_features": (1, 1e6, False),
    "features.quality_level": (0, 1, True),  # OpenCV's GFTT asserts > 0
    "features.min_distance_px": (0, 1e4, False),
    "features.fast_threshold": (0, 255, False),  # grey levels
    "features.depth_edge_rel": (0, 1, False),
    "features.track_window_px": (3, 101, False),  # odd: a centred window (_ODD_WINDOWS)
    "features.track_levels": (0, 8, False),  # pyramid levels above the image
    "features.track_smoothing_px": (0, 20, False),  # Gaussian sigma before tracking
    "features.plane_window_px": (3, 101, False),
    "matching.k_b": (0, 100, True),
    "matching.delta_max_m": (0, 10, False),
    "matching.alpha_max_rad": (0, math.pi, False),
    "matching.prior_search_steps": (0, 50, False),
    "matching.prior_recentre_steps": (0, 50, False),
    "prior.seed": (0, 2**31 - 1, False),  # numpy's generators take no negative seed
    "prior.window_frames": (1, 10_000, False),
    "prior.min_matches": (0, 1e6, False),
    "association.max_dt_s": (0, 10, True),
    "evaluation.max_gap_s": (0, 3600, True),
    "evaluation.smoothing_window_s": (0, 3600, False),
    "evaluation.min_distance_m": (0, 1e6, False),
    "evaluation.min_heading_rad": (0, 1e6, False),
    "evaluation.noise_factor": (0, 1e3, False),  # multiples of the noise-only path
    "evaluation.rpe_delta_s": (0, _DAY_S, True),
    "evaluation.planar_max_out_of_plane_m": (0, 1e3, False),
    "evaluation.planar_max_tilt_deg": (0, 180, False),
    "evaluation.time_offset_s": (-_DAY_S, _DAY_S, False),
    "evaluation.gt_forward_axis": (-1, 1, False),
    "evaluation.estimate_max_gap_s": (0, 3600, True),
    "input.max_image_pixels": (1, 1 << 28, False),
    "input.decode_threads": (1, 64, False),
    "input.prefetch_frames": (1, 256, False),
}


def check_ranges(
    cfg: Any, ranges: Mapping[str, tuple[float, float, bool]], origin: str, prefix: str = ""
) -> None:
    """Raise :class:`ConfigError` unless every number of the config object ``cfg`` (each
    element of a numeric array too) lies in its ``ranges[key]`` (``_RANGES`` layout)."""
    for f in dataclasses.fields(cfg):
        key = f"{prefix}.{f.name}" if prefix else f.name
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            check_ranges(value, ranges, origin, key)
            continue
        if key not in ranges:
            continue
        low, high, above = ranges[key]
        for v in value if isinstance(value, tuple) else (value,):
            if (v <= low) if above else (v < low):
                sign = ">" if above else ">="
                raise ConfigError(f"{origin}: {key} must be {sign} {low:g}, got {v!r}")
            if v > high:
                raise ConfigError(f"{origin}: {key} must be <= {high:g}, got {v!r}")



# Renamed keys, old dotted name -> new one. A file or --set that uses the old name is
# read as if it used the new one, with a warning; giving both in one is an error.
RENAMED_KEYS: Mapping[str, str] = {
    # it always was estimated; the flag decides whether the estimate is applied
    "evaluation.estimate_time_offset": "evaluation.apply_time_offset",
}
# (origin, old key) pairs already warned about: a run loads its config once per trial.
_warned: set[tuple[str, str]] = set()

_ODD_WINDOWS = {"features.track_window_px", "features.plane_window_px"}  # centred windows
_INT_MIN, _INT_MAX = -(2**31), 2**31 - 1
# OpenCV's distortion models: none, or 4, 5, 8, 12 or 14 coefficients.
_DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)


def _coerce(value: Any, tp: Any, key: str, origin: str) -> Any:
    """Convert a TOML value to the annotated type ``tp`` or raise naming ``key``."""
    where = f"{origin}: {key}"
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} must be a table, got {value!r}")
        return _build(tp, value, key, origin)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in tp)
            raise ConfigError(f"{where} = {value!r} is not one of {allowed}") from None
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        if not _INT_MIN <= value <= _INT_MAX:  # OpenCV takes C ints
            raise ConfigError(f"{where} = {value!r} is out of range [{_INT_MIN}, {_INT_MAX}]")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where} must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
        return value
    origin_tp = typing.get_origin(tp)
    if origin_tp is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where} must be an array, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]", origin) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where} must have {len(args)} elements, got {value!r}")
        return tuple(
            _coerce(v, a, f"{key}[{i}]", origin)
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if isinstance(tp, types.UnionType):
        raise ConfigError(f"{where}: unsupported union type")  # not used by Config
    raise ConfigError(f"{where}: unsupported type {tp!r}")


_HINTS: dict[type[Any], dict[str, Any]] = {}


def _type_hints(cls: type[Any]) -> dict[str, Any]:
    """``typing.get_type_hints``, once per class: resolving the annotations is most of
    the cost of building a config."""
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _build(cls: type[Any], table: Mapping[str, Any], prefix: str, origin: str) -> Any:
    hints = _type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(
            f"{origin}: unknown key {where}{unknown[0]!r} (known: {', '.join(sorted(names))})"
        )
    kwargs = {}
    for name, value in table.items():
        key = f"{prefix}.{name}" if prefix else name
        kwargs[name] = _coerce(value, hints[name], key, origin)
        if key == "methods":
            if not kwargs[name]:
                raise ConfigError(f"{origin}: methods must name at least one method")
            if len(set(kwargs[name])) != len(kwargs[name]):
                raise ConfigError(f"{origin}: methods lists a method twice: {value!r}")
        if key in _ODD_WINDOWS and kwargs[name] % 2 != 1:
            raise ConfigError(f"{origin}: {key} must be an odd number, got {value!r}")
        if key == "camera.distortion" and len(kwargs[name]) not in _DISTORTION_LENGTHS:
            raise ConfigError(
                f"{origin}: {key} must have 0, 4, 5, 8, 12 or 14 coefficients, got {value!r}"
            )
    return cls(**kwargs)


def _merge(base: dict[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def read_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file or raise :class:`ConfigError` naming it."""
    try:
        with open_input(path, "rb", error=ConfigError) as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:
        raise ConfigError(f"{path}: config file not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from exc
    except RecursionError:  # tomllib recurses per nesting level; its ~1000 frames are noise
        raise ConfigError(f"{path}: invalid TOML: arrays or tables nested too deeply") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read config: {exc}") from exc


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``section.key=value`` with a TOML literal value (bare words become strings)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {text!r}: expected section.key=value")
    if any(c in raw for c in "\n\r"):  # TOML would read what follows as more keys
        raise ConfigError(f"--set {key}: the value holds a line break: one value per --set")
    try:
        table = tomllib.loads(f"v = {raw.strip()}")
    except tomllib.TOMLDecodeError:
        return key, raw.strip()
    except RecursionError:  # as in read_toml: the parser's frames are noise
        raise ConfigError(f"--set {key}: value nested too deeply") from None
    return key, table["v"]


def _nest(key: str, value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    node = out
    parts = key.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def _pop_dotted(table: Mapping[str, Any], key: str) -> tuple[dict[str, Any], Any] | None:
    """``table`` without the dotted ``key`` (copied along its path, the rest shared) and
    the value it had; None when ``key`` is not in ``table``."""
    head, _, rest = key.partition(".")
    if head not in table:
        return None
    out = dict(table)
    if not rest:
        return out, out.pop(head)
    sub = table[head]
    popped = _pop_dotted(sub, rest) if isinstance(sub, Mapping) else None
    if popped is None:
        return None
    out[head] = popped[0]
    return out, popped[1]


def _rename_deprecated(table: Mapping[str, Any], origin: str) -> Mapping[str, Any]:
    """``table`` with every old key of :data:`RENAMED_KEYS` moved to its new name; each
    one found warns once per ``origin`` on stderr.

    Raises:
        ConfigError: ``table`` has both the old and the new name of a key.
    """
    for old, new in RENAMED_KEYS.items():
        popped = _pop_dotted(table, old)
        if popped is None:
            continue
        if _pop_dotted(table, new) is not None:
            raise ConfigError(
                f"{origin}: both {old} and {new} are given; {old} is the old name of {new}: "
                f"keep only {new}"
            )
        rest, value = popped
        table = _merge(rest, _nest(new, value))
        if (origin, old) not in _warned:
            _warned.add((origin, old))
            print(f"vo-eval: warning: {origin}: {old} is deprecated, use {new}", file=sys.stderr)
    return table


Layer = tuple[str, Mapping[str, Any]]  # (origin for messages, TOML table)


def check_layer(layer: Layer) -> None:
    """Validate one layer on its own, so that an error names the file or ``--set`` it is in.

    Raises:
        ConfigError: an unknown key, a value of the wrong type or out of its range.
    """
    name, table = layer
    check_ranges(_build(Config, table, "", name), _RANGES, name)


def config_from_tables(tables: Sequence[Layer], checked: bool = False) -> Config:
    """Merge ``(origin, table)`` layers in order and validate the result (old key names
    are renamed when a layer is made, :func:`_rename_deprecated`).

    Args:
        checked: every layer already passed :func:`check_layer` (a sweep checks each
            layer once, not once per combination): only the merged config is built.
    """
    merged: dict[str, Any] = {}
    origin = "config"
    for layer in tables:
        merged = _merge(merged, layer[1])
        if not checked:
            check_layer(layer)
        origin = layer[0]
    cfg: Config = _build(Config, merged, "", origin)
    check_ranges(cfg, _RANGES, origin)
    if cfg.sensor.depth_min_m >= cfg.sensor.depth_max_m:
        # Every feature would be dropped: a run of fallback frames, not an error anywhere.
        raise ConfigError(
            f"{origin}: sensor.depth_min_m ({cfg.sensor.depth_min_m:g}) must be below "
            f"sensor.depth_max_m ({cfg.sensor.depth_max_m:g})"
        )
    return cfg


def config_layers(
    paths: Sequence[Path] = (),
    overrides: Sequence[str] = (),
    dataset_dir: Path | None = None,
    sensor: Path | None = None,
    origins: Sequence[str] = (),
) -> list[Layer]:
    """The layers of :func:`load_config`, lowest first, read and parsed (not validated).
    ``origins[i]``, where given, names ``overrides[i]`` in messages (a manifest's
    ``trial[0].set[1] = '…'``); the others are named ``--set TEXT``."""
    files: list[Path] = []
    if dataset_dir is not None and present(dataset_dir / DATASET_CONFIG):
        files.append(dataset_dir / DATASET_CONFIG)  # a FIFO or folder there is refused
    files.extend(paths)
    tables = [_file_layer(p) for p in files]
    if sensor is not None:
        table = read_toml(sensor)
        if "sensor" not in table:
            raise ConfigError(f"{sensor}: a sensor file needs a [sensor] table")
        tables.append((str(sensor), _rename_deprecated({"sensor": table["sensor"]}, str(sensor))))
    check_renamed_overrides(overrides, origins)
    tables.extend(
        override_layer(text, origins[i] if i < len(origins) else None)
        for i, text in enumerate(overrides)
    )
    return tables


def _file_layer(path: Path) -> Layer:
    return str(path), _rename_deprecated(read_toml(path), str(path))


def check_renamed_overrides(overrides: Sequence[str], origins: Sequence[str] = ()) -> None:
    """Refuse ``--set`` texts that give a key under both its old and its new name.

    Raises:
        ConfigError: naming both texts (``origins`` as in :func:`config_layers`).
    """
    given: dict[str, str] = {}  # key -> the first text's name
    for i, text in enumerate(overrides):
        given.setdefault(text.partition("=")[0].strip(),
                         origins[i] if i < len(origins) else f"--set {text}")
    for old, new in RENAMED_KEYS.items():
        if old in given and new in given:
            raise ConfigError(
                f"{given[old]} and {given[new]}: {old} is the old name of {new}: "
                f"keep only {new}"
            )


def override_layer(text: str, origin: str | None = None) -> Layer:
    """``--set section.key=value`` as a layer, named ``origin`` (default ``--set TEXT``)."""
    key, value = parse_override(text)
    origin = origin or f"--set {text}"
    return origin, _rename_deprecated(_nest(key, value), origin)


def load_config(
    paths: Sequence[Path] = (),
    overrides: Sequence[str] = (),
    dataset_dir: Path | None = None,
    sensor: Path | None = None,
) -> Config:
    """Load and validate a :class:`Config` (see the module docstring for precedence)."""
    return config_from_tables(config_layers(paths, overrides, dataset_dir, sensor))


def config_to_dict(cfg: Any) -> Any:
    """A TOML/JSON-ready view of a config object (enums as strings, tuples as lists)."""
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        return {f.name: config_to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, enum.Enum):
        return cfg.value
    if isinstance(cfg, tuple | list):
        return [config_to_dict(v) for v in cfg]
    return cfg
